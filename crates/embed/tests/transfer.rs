//! `[transfer]` end to end on native envs (no Python): a tiny experiment whose policies are
//! evaluated and fine-tuned on another track; a second run reuses every transfer stage, a
//! changed episode count redoes the evaluations but not the trainings, and retrained policies
//! redo the transfer stages that start from them.

use std::path::PathBuf;

use se_embed::eval_stage::EVALUATION_FILE;
use se_embed::executor::StageContext;
use se_embed::experiment::ExperimentConfig;
use se_embed::pipeline::run_embed;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-transfer-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A tiny experiment: 2 seeds, 2 updates per stage, transfer to `drive:turns-wide` (π_r, π_s)
/// and back to `drive:turns` (π_g), with a one-update fine-tune.
fn tiny(episodes: usize) -> (ExperimentConfig, String) {
    tiny_with(episodes, 4096)
}

/// [`tiny`] with `ppo_steps` for π_s and π_g.
fn tiny_with(episodes: usize, ppo_steps: u64) -> (ExperimentConfig, String) {
    let text = format!(
        "name = \"tiny-transfer\"\nsource = \"drive:turns\"\ngeneralisation = \"drive:turns-wide\"\n\
         seeds = [0, 1]\njobs = 1\n[eval]\nepisodes = 2\n\
         [lppo]\nsteps = 4096\n[lppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [lppo.run]\ntensorboard = false\n\
         [ppo]\nsteps = {ppo_steps}\n[ppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [ppo.run]\ntensorboard = false\n\
         [transfer]\nsource = \"drive:turns-wide\"\ngeneralisation = \"drive:turns\"\nepisodes = {episodes}\n\
         [transfer.finetune]\nsteps = 2048\n[transfer.finetune.ppo]\nnum_envs = 4\nn_steps = 512\n\
         [transfer.finetune.run]\ntensorboard = false\n"
    );
    let cfg: ExperimentConfig = toml::from_str(&text).unwrap();
    cfg.check().unwrap();
    (cfg, text)
}

#[test]
fn transfer_stages_are_reported_reused_and_redone_when_their_settings_change() {
    let dir = temp_dir("native");
    let ctx = StageContext {
        quiet: true,
        ..StageContext::default()
    };
    let (cfg, text) = tiny(3);
    let report = run_embed(&cfg, &text, &dir, &ctx, None).unwrap();
    let t = report.transfer.as_ref().expect("a transfer section");
    assert_eq!(t.source_env, "drive:turns-wide");
    assert_eq!(t.generalisation_env.as_deref(), Some("drive:turns"));
    for (name, p, env) in [
        ("π_r", &t.policies.reference, "drive:turns-wide"),
        ("π_s", &t.policies.scalarised, "drive:turns-wide"),
        (
            "π_g",
            t.policies.generalised.as_ref().unwrap(),
            "drive:turns",
        ),
    ] {
        assert_eq!(p.env, env, "{name}");
        assert_eq!(p.seeds, vec![0, 1], "{name}");
        assert!(p.per_seed.iter().all(|s| s.episodes == 3), "{name}");
        assert!(p.metrics["crash_free"].mean.is_some(), "{name}");
    }
    // π_r on turns-wide is π_r's policy, not π_g's (which trained there).
    assert!(t.policies.reference.per_seed[0]
        .run_dir
        .starts_with("lppo/"));
    let f = t.finetune.as_ref().expect("a fine-tune");
    assert_eq!(f.steps, 2048);
    assert!(f.scalarised.per_seed.iter().all(|s| s.episodes == 3));
    assert!(f.scalarised.per_seed[0]
        .run_dir
        .starts_with("transfer/finetune-scalarised/"));
    let init: serde_json::Value = serde_json::from_str(
        &std::fs::read_to_string(dir.join("transfer/finetune-scalarised/seed-0/init-from.json"))
            .unwrap(),
    )
    .unwrap();
    assert!(
        init["run_dir"]
            .as_str()
            .unwrap()
            .ends_with("scalarised/seed-0"),
        "{init}"
    );

    // Cost: transfer stages are their own purpose; the simulator table splits by env family.
    let c = &report.cost;
    let transfer: Vec<_> = c
        .stages
        .iter()
        .filter(|s| s.purpose == "transfer")
        .collect();
    // 3 policies × 2 seeds evaluated, 2 policies × 2 seeds fine-tuned (training + evaluation).
    assert_eq!(transfer.len(), 6 + 8, "{transfer:#?}");
    assert_eq!(
        c.transfer_env_steps,
        transfer.iter().map(|s| s.env_steps).sum::<u64>()
    );
    assert_eq!(
        c.total_env_steps,
        c.embedding_env_steps + c.verification_env_steps + c.transfer_env_steps
    );
    assert_eq!(
        c.simulators.len(),
        1,
        "both tracks are the native drive simulator"
    );
    let sim = &c.simulators[0];
    assert_eq!(sim.simulator, "drive");
    assert_eq!(
        sim.training_env_steps + sim.evaluation_env_steps,
        c.total_env_steps
    );
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains("## Transfer to drive:turns-wide and drive:turns"),
        "{md}"
    );
    assert!(md.contains("π_s after (drive:turns-wide)"), "{md}");
    assert!(md.contains("| Simulator |"), "{md}");

    // Again: nothing is redone.
    let record = dir.join("transfer/scalarised/seed-1").join(EVALUATION_FILE);
    let written = std::fs::read_to_string(&record).unwrap();
    let again = run_embed(&cfg, &text, &dir, &ctx, None).unwrap();
    assert!(
        again.cost.stages.iter().all(|s| s.reused),
        "{:#?}",
        again
            .cost
            .stages
            .iter()
            .filter(|s| !s.reused)
            .collect::<Vec<_>>()
    );
    assert_eq!(again.transfer, report.transfer);
    assert_eq!(std::fs::read_to_string(&record).unwrap(), written);

    // More transfer episodes: the evaluations and the fine-tunes' evaluations are redone,
    // no training is.
    let (more, text) = tiny(4);
    let redone = run_embed(&more, &text, &dir, &ctx, None).unwrap();
    for s in &redone.cost.stages {
        let evaluation_of_transfer = s.purpose == "transfer" && s.is_evaluation();
        assert_eq!(!s.reused, evaluation_of_transfer, "{s:?}");
    }
    let t = redone.transfer.unwrap();
    assert!(t
        .policies
        .scalarised
        .per_seed
        .iter()
        .all(|s| s.episodes == 4));
    assert!(t
        .finetune
        .unwrap()
        .scalarised
        .per_seed
        .iter()
        .all(|s| s.episodes == 4));
    std::fs::remove_dir_all(&dir).ok();
}
