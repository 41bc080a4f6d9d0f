//! The pipelines' results do not depend on how many jobs run at once: a tiny `embed` (with
//! transfer evaluations and fine-tunes) and a tiny `approx`, each run with one job at a time
//! and with more jobs than the machine has cores, write the same `report.json` apart from
//! wall-clock figures, and the same training rows; after Ctrl-C no job starts.

use std::path::{Path, PathBuf};

use se_embed::executor::StageContext;
use se_embed::experiment::ExperimentConfig;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-schedule-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A tiny experiment over 3 seeds with `jobs` and `extra` appended.
fn tiny(jobs: usize, extra: &str) -> (ExperimentConfig, String) {
    let text = format!(
        "name = \"tiny-schedule\"\nsource = \"drive:turns\"\ngeneralisation = \"drive:turns-wide\"\n\
         seeds = [0, 1, 2]\njobs = {jobs}\n[eval]\nepisodes = 2\n\
         [lppo]\nsteps = 2048\n[lppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [lppo.run]\ntensorboard = false\n\
         [ppo]\nsteps = 2048\n[ppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [ppo.run]\ntensorboard = false\n{extra}"
    );
    let cfg: ExperimentConfig = toml::from_str(&text).unwrap();
    cfg.check().unwrap();
    (cfg, text)
}

/// `report.json` without what the clock decides (wall times, the creation time) and without
/// the config text (which names `jobs`).
fn timeless_report(dir: &Path) -> serde_json::Value {
    fn strip(v: &mut serde_json::Value) {
        match v {
            serde_json::Value::Object(map) => {
                map.retain(|k, _| {
                    !(k.contains("wall") || k == "created_unix" || k == "config_toml")
                });
                map.values_mut().for_each(strip);
            }
            serde_json::Value::Array(items) => items.iter_mut().for_each(strip),
            _ => {}
        }
    }
    let text = std::fs::read_to_string(dir.join("report.json")).unwrap();
    let mut v: serde_json::Value = serde_json::from_str(&text).unwrap();
    strip(&mut v);
    v
}

/// `progress.csv` without its wall-clock columns (`time/…`, the last ones).
fn rows_without_time(path: &Path) -> Vec<String> {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header: Vec<&str> = lines.next().unwrap().split(',').collect();
    let keep = header
        .iter()
        .take_while(|h| !h.starts_with("time/"))
        .count();
    std::iter::once(header[..keep].join(","))
        .chain(lines.map(|l| l.split(',').take(keep).collect::<Vec<_>>().join(",")))
        .collect()
}

#[test]
fn embed_gives_the_same_report_with_one_job_or_many() {
    let transfer = "[transfer]\nsource = \"drive:turns-wide\"\ngeneralisation = \"drive:turns\"\n\
                    episodes = 2\n[transfer.finetune]\nsteps = 2048\n\
                    [transfer.finetune.ppo]\nnum_envs = 4\nn_steps = 512\n\
                    [transfer.finetune.run]\ntensorboard = false\n";
    let ctx = StageContext {
        quiet: true,
        ..StageContext::default()
    };
    let mut dirs = Vec::new();
    for jobs in [1, 5] {
        let dir = temp_dir(&format!("embed-{jobs}"));
        let (cfg, text) = tiny(jobs, transfer);
        se_embed::pipeline::run_embed(&cfg, &text, &dir, &ctx, None).unwrap();
        dirs.push(dir);
    }
    assert_eq!(timeless_report(&dirs[0]), timeless_report(&dirs[1]));
    for stage in [
        "lppo/seed-2",
        "scalarised/seed-1",
        "generalised/seed-0",
        "transfer/finetune-generalised/seed-2",
    ] {
        assert_eq!(
            rows_without_time(&dirs[0].join(stage).join("progress.csv")),
            rows_without_time(&dirs[1].join(stage).join("progress.csv")),
            "{stage}"
        );
    }
    for dir in dirs {
        std::fs::remove_dir_all(dir).ok();
    }
}

#[test]
fn approx_gives_the_same_report_with_one_job_or_many() {
    let ctx = StageContext {
        quiet: true,
        ..StageContext::default()
    };
    let mut dirs = Vec::new();
    for jobs in [1, 4] {
        let dir = temp_dir(&format!("approx-{jobs}"));
        let (cfg, text) = tiny(jobs, "[ae]\nprobes = 2\n");
        let report = se_embed::approx::run_approx(&cfg, &text, &dir, &ctx, None).unwrap();
        assert_eq!(report.ae.as_ref().unwrap().probes.len(), 2);
        dirs.push(dir);
    }
    assert_eq!(timeless_report(&dirs[0]), timeless_report(&dirs[1]));
    for dir in dirs {
        std::fs::remove_dir_all(dir).ok();
    }
}

#[test]
fn after_ctrl_c_embed_starts_no_job_and_reports_the_interruption() {
    let dir = temp_dir("interrupted");
    let flag = std::sync::Arc::new(std::sync::atomic::AtomicBool::new(true));
    let ctx = StageContext {
        quiet: true,
        interrupt: Some(flag),
        ..StageContext::default()
    };
    let (cfg, text) = tiny(0, "");
    let err =
        se_embed::pipeline::run_embed(&cfg, &text, &dir, &ctx, None).expect_err("interrupted");
    assert!(
        err.downcast_ref::<se_embed::stage::Interrupted>().is_some(),
        "{err:#}"
    );
    assert!(!dir.join("lppo").exists(), "no stage started");
    std::fs::remove_dir_all(dir).ok();
}
