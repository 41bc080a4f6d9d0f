//! A tiny sweep, 2 envs × 2 learning rates × 2 seeds of short toy trainings: its table holds
//! what each run's `summary.json` says (and each point's mean ± sd over its seeds), and a
//! second invocation reuses every run.

use std::path::{Path, PathBuf};

use se_embed::executor::StageContext;
use se_embed::grid::Sweep;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-sweep-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

const SWEEP: &str = r#"
command = "train"
envs = ["lex-grid", "lex-corridor"]
seeds = [0, 1]
figures = ["eval.length", "updates", "eval.return.safety", "env_steps"]
jobs = 3

[base]
algo = "ppo"
weights = "safety=1,task=1"
steps = 512
ppo.num_envs = 4
ppo.n_steps = 64
ppo.minibatch_size = 128
eval.episodes = 4
run.tensorboard = false

[grid]
"ppo.learning_rate" = [3e-4, 1e-3]
"#;

/// Stages that print nothing.
fn quiet() -> StageContext {
    StageContext {
        quiet: true,
        ..StageContext::default()
    }
}

/// `results.csv` as rows of fields (no field of this sweep holds a comma).
fn csv_rows(path: &Path) -> Vec<Vec<String>> {
    std::fs::read_to_string(path)
        .unwrap()
        .lines()
        .map(|l| l.split(',').map(str::to_string).collect())
        .collect()
}

#[test]
fn a_sweeps_table_is_its_runs_summaries_and_a_rerun_trains_nothing() {
    let root = temp_dir("tiny");
    let file = root.join("tiny.toml");
    std::fs::write(&file, SWEEP).unwrap();
    let sweep = Sweep::load(&file).unwrap();
    assert_eq!((sweep.points.len(), sweep.runs.len()), (4, 8));
    let out = root.join("out");
    let ctx = quiet();
    let first = se_embed::sweep::run_sweep(&sweep, &out, &ctx).unwrap();
    assert!(first.runs.iter().all(|r| !r.reused));

    let rows = csv_rows(&out.join("results.csv"));
    let header = &rows[0];
    let col = |name: &str| header.iter().position(|h| h == name).unwrap();
    assert_eq!(rows.len(), 1 + 8 + 4, "a row per run and per grid point");
    let figures = ["eval.length", "updates", "eval.return.safety", "env_steps"];
    for row in &rows[1..9] {
        let dir = out.join(&row[col("dir")]);
        let summary: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(row[col("seed")], summary["seed"].to_string());
        assert_eq!(row[col("env")], summary["env"].as_str().unwrap());
        let lr = &row[col("ppo.learning_rate")];
        assert!(row[col("point")].ends_with(&format!("ppo.learning_rate={lr}")));
        let cfg = std::fs::read_to_string(dir.join("config.toml")).unwrap();
        assert!(cfg.contains(&format!("learning_rate = {lr}")), "{cfg}");
        let expected = [
            summary["eval"]["length"]["mean"].as_f64().unwrap(),
            summary["updates"].as_f64().unwrap(),
            summary["eval"]["return"]["safety"]["mean"]
                .as_f64()
                .unwrap(),
            summary["env_steps"].as_f64().unwrap(),
        ];
        for (name, want) in figures.iter().zip(expected) {
            assert_eq!(row[col(name)].parse::<f64>().unwrap(), want, "{name}");
        }
    }
    // Each point's row: mean and population sd over its two seeds.
    for point in &rows[9..] {
        assert_eq!(point[col("seed")], "mean");
        let seeds: Vec<f64> = rows[1..9]
            .iter()
            .filter(|r| r[col("point")] == point[col("point")])
            .map(|r| r[col("eval.length")].parse().unwrap())
            .collect();
        assert_eq!(seeds.len(), 2);
        let mean = (seeds[0] + seeds[1]) / 2.0;
        let sd = (seeds[0] - seeds[1]).abs() / 2.0;
        let got: f64 = point[col("eval.length")].parse().unwrap();
        let got_sd: f64 = point[col("eval.length sd")].parse().unwrap();
        assert!((got - mean).abs() < 1e-12 && (got_sd - sd).abs() < 1e-12);
    }
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(
        md.contains("4 grid points × 2 seeds = 8 runs (0 reused"),
        "{md}"
    );
    assert!(out.join("results.svg").exists() && out.join("results.png").exists());

    // Again: every run is reused, nothing trains, the table is the same.
    let progress = out.join(&first.runs[5].dir).join("progress.csv");
    let before = std::fs::read(&progress).unwrap();
    let again = se_embed::sweep::run_sweep(&sweep, &out, &ctx).unwrap();
    assert!(again.runs.iter().all(|r| r.reused));
    assert_eq!(std::fs::read(&progress).unwrap(), before);
    assert_eq!(csv_rows(&out.join("results.csv")), rows);
    let md = std::fs::read_to_string(out.join("results.md")).unwrap();
    assert!(md.contains("8 runs (8 reused"), "{md}");
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn a_figure_no_run_has_is_an_error_naming_the_file_and_the_figure() {
    let root = temp_dir("no-figure");
    let file = root.join("one.toml");
    let text = SWEEP
        .replace(
            "envs = [\"lex-grid\", \"lex-corridor\"]",
            "envs = [\"lex-grid\"]",
        )
        .replace("seeds = [0, 1]", "seeds = [0]")
        .replace("\"ppo.learning_rate\" = [3e-4, 1e-3]", "")
        .replace(
            "figures = [\"eval.length\", \"updates\", \"eval.return.safety\", \"env_steps\"]",
            "figures = [\"eval.lenght\"]",
        );
    std::fs::write(&file, text).unwrap();
    let sweep = Sweep::load(&file).unwrap();
    let ctx = quiet();
    let err = se_embed::sweep::run_sweep(&sweep, &root.join("out"), &ctx).unwrap_err();
    let err = format!("{err:#}");
    assert!(
        err.contains("one.toml") && err.contains("`eval.lenght`"),
        "{err}"
    );
    std::fs::remove_dir_all(&root).ok();
}

#[test]
fn an_embed_sweep_tabulates_each_points_weights_and_reuses_them() {
    let root = temp_dir("embed");
    let file = root.join("margins.toml");
    std::fs::write(
        &file,
        r#"
command = "embed"
envs = ["drive:turns"]
seeds = [0]
figures = ["weights.embedding.safety", "weights.mean.safety"]

[base]
name = "tiny-sweep"
source = "drive:turns"
seeds = [0]
eval.episodes = 2
lppo.steps = 2048
lppo.ppo = { num_envs = 4, n_steps = 512, minibatch_size = 512 }
lppo.run.tensorboard = false
ppo.steps = 2048
ppo.ppo = { num_envs = 4, n_steps = 512, minibatch_size = 512 }
ppo.run.tensorboard = false

[grid]
margin = [0.0, 0.5]
"#,
    )
    .unwrap();
    let sweep = Sweep::load(&file).unwrap();
    let out = root.join("out");
    let ctx = quiet();
    let first = se_embed::sweep::run_sweep(&sweep, &out, &ctx).unwrap();
    assert!(first.runs.iter().all(|r| !r.reused));
    // The same LPPO runs (the margin does not enter them): the same mean weight, and the
    // embedding weight is it × (1 + margin).
    let [a, b] = [&first.runs[0].values, &first.runs[1].values];
    assert_eq!(a[1], b[1]);
    assert_eq!(a[0], a[1]);
    let (mean, with_margin) = (b[1].unwrap(), b[0].unwrap());
    assert!((with_margin - mean * 1.5).abs() <= 1e-12 * mean.abs());
    assert!(out
        .join("drive-turns__margin=0.5/seed-0/report.json")
        .exists());
    let again = se_embed::sweep::run_sweep(&sweep, &out, &ctx).unwrap();
    assert!(again.runs.iter().all(|r| r.reused));
    assert_eq!(again.runs[1].values, first.runs[1].values);
    std::fs::remove_dir_all(&root).ok();
}
