//! Transfer smoke test: a policy trained on the native `drive:turns` evaluates on real
//! MetaDrive (`gym:safe_embed.metadrive:Turns-v0`) — same observation, same actions, the
//! native simulator's episode metrics. Runs with `$SAFE_EMBED_PYTHON` pointing at a venv with
//! `metadrive-simulator==0.4.3`; without one it prints "skipped: …" and passes.

use std::path::PathBuf;

mod common;
use common::{bin, run_dir_of, stderr};

#[test]
fn a_natively_trained_policy_evaluates_on_metadrive() {
    // The same check as the parity tests: `$SAFE_EMBED_PYTHON` must import metadrive.
    if let Err(why) = se_drive::parity::MetaDrive::from_env() {
        println!("skipped: {why}");
        return;
    }
    // The adapter's package, from this checkout (`pip install -e python/` does the same).
    let python_dir = se_drive::parity::python_dir();
    let dir: PathBuf =
        std::env::temp_dir().join(format!("se-cli-md-transfer-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = bin()
        .args([
            "train",
            "--algo",
            "ppo",
            "--env",
            "drive:turns",
            "--steps",
            "4096",
        ])
        .args(["--weights", "safety=1,task=1"])
        .args(["--out", dir.to_str().unwrap(), "--quiet"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let run = run_dir_of(&dir).expect("a run directory");
    let out = bin()
        .args(["eval", run.to_str().unwrap()])
        .args([
            "--env",
            "gym:safe_embed.metadrive:Turns-v0",
            "--episodes",
            "2",
            "--json",
        ])
        .env("PYTHONPATH", python_dir)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(eval["episodes"], 2, "{eval}");
    let text = eval.to_string();
    for metric in ["crash_free", "goal_reached", "speed_kmh"] {
        assert!(
            text.contains(metric),
            "MetaDrive's evaluation lacks `{metric}`: {eval}"
        );
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
