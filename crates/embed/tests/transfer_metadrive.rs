//! `[transfer]` on real MetaDrive: a tiny native experiment whose π_r and π_s are evaluated on
//! `gym:safe_embed.metadrive:Turns-v0` through the Python bridge, reported beside their native
//! evaluation with MetaDrive's cost of its own; a second run reuses the evaluations without
//! opening MetaDrive. Runs with `$SAFE_EMBED_PYTHON` pointing at a venv with
//! `metadrive-simulator==0.4.3`; without one it prints "skipped: …" and passes.

use std::time::Instant;

use se_embed::executor::StageContext;
use se_embed::experiment::ExperimentConfig;
use se_embed::pipeline::run_embed;

#[test]
fn natively_trained_policies_are_evaluated_on_metadrive_and_reported() {
    // The same check as the parity tests: `$SAFE_EMBED_PYTHON` must import metadrive.
    if let Err(why) = se_drive::parity::MetaDrive::from_env() {
        println!("skipped: {why}");
        return;
    }
    // The adapter's package, from this checkout (`pip install -e python/` does the same). The
    // only test of this binary, so setting the variable races with nothing.
    let python_dir = se_drive::parity::python_dir();
    let path = match std::env::var("PYTHONPATH") {
        Ok(p) if !p.is_empty() => format!("{}:{p}", python_dir.display()),
        _ => python_dir.display().to_string(),
    };
    std::env::set_var("PYTHONPATH", path);

    let dir = std::env::temp_dir().join(format!("se-transfer-md-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let text = "name = \"tiny-metadrive\"\nsource = \"drive:turns\"\nseeds = [0]\n\
        [eval]\nepisodes = 2\n\
        [lppo]\nsteps = 4096\n[lppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
        [lppo.run]\ntensorboard = false\n\
        [ppo]\nsteps = 4096\n[ppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
        [ppo.run]\ntensorboard = false\n\
        [transfer]\nsource = \"gym:safe_embed.metadrive:Turns-v0\"\nepisodes = 2\n";
    let cfg: ExperimentConfig = toml::from_str(text).unwrap();
    cfg.check().unwrap();
    let ctx = StageContext {
        quiet: true,
        ..StageContext::default()
    };
    let report = run_embed(&cfg, text, &dir, &ctx, None).unwrap();
    let t = report.transfer.as_ref().expect("a transfer section");
    assert!(
        t.policies.generalised.is_none(),
        "no π_g without a native one"
    );
    for p in [&t.policies.reference, &t.policies.scalarised] {
        assert_eq!(p.env, "gym:safe_embed.metadrive:Turns-v0");
        assert_eq!(p.per_seed[0].episodes, 2);
        for metric in ["crash_free", "goal_reached", "speed_kmh"] {
            assert!(p.metrics[metric].mean.is_some(), "{metric}: {p:?}");
        }
    }
    let md = report
        .cost
        .simulators
        .iter()
        .find(|s| s.simulator == "gym:safe_embed.metadrive")
        .expect("MetaDrive's cost");
    assert!(
        md.evaluation_env_steps > 0 && md.evaluation_wall_s > 0.0,
        "{md:?}"
    );
    assert_eq!(md.training_env_steps, 0);
    let native = report
        .cost
        .simulators
        .iter()
        .find(|s| s.simulator == "drive")
        .expect("the native simulator's cost");
    assert_eq!(native.training_env_steps, 2 * 4096);
    println!(
        "MetaDrive evaluation: {} episodes, {} env steps, {:.1} s ({:.1} s per episode, {:.0} steps/s, workers' start included)",
        4,
        md.evaluation_env_steps,
        md.evaluation_wall_s,
        md.evaluation_wall_s / 4.0,
        md.evaluation_env_steps as f64 / md.evaluation_wall_s
    );
    let report_md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        report_md.contains("π_s (gym:safe_embed.metadrive:Turns-v0)"),
        "{report_md}"
    );

    // Finished: a second run opens no Python env and redoes nothing.
    let start = Instant::now();
    let again = run_embed(&cfg, text, &dir, &ctx, None).unwrap();
    assert!(again.cost.stages.iter().all(|s| s.reused));
    assert_eq!(again.transfer, report.transfer);
    assert!(
        start.elapsed().as_secs_f64() < md.evaluation_wall_s / 2.0,
        "the re-run took {:?}",
        start.elapsed()
    );
    std::fs::remove_dir_all(&dir).ok();
}
