//! `train --init-from RUN_DIR`: a new run starts from another run's policy and normalisers.

use std::path::{Path, PathBuf};

mod common;
use common::{bin, run_dir_of};

/// Trains `target1d` for `steps` into `out` (plus `extra` flags); returns the run directory and
/// its evaluation's mean return.
fn train(out: &Path, steps: &str, extra: &[&str]) -> (PathBuf, f64) {
    let o = bin()
        .args([
            "train", "--env", "target1d", "--steps", steps, "--quiet", "--json",
        ])
        .args(["--out", out.to_str().unwrap()])
        .args(extra)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let summary: serde_json::Value = serde_json::from_slice(&o.stdout).unwrap();
    let run = run_dir_of(out).expect("a run directory");
    (
        run,
        summary["eval"]["return"]["reward"]["mean"]
            .as_f64()
            .unwrap(),
    )
}

#[test]
fn a_run_started_from_a_trained_one_keeps_its_skill() {
    let dir = std::env::temp_dir().join(format!("se-cli-init-from-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let (trained, trained_return) = train(&dir.join("a"), "20000", &[]);
    let from = trained.to_str().unwrap();
    // One update from scratch is far from the trained policy; one update from it is not.
    let (_, fresh) = train(&dir.join("b"), "2048", &[]);
    let (tuned, tuned_return) = train(&dir.join("c"), "2048", &["--init-from", from]);
    assert!(
        (tuned_return - trained_return).abs() < 0.5 * (fresh - trained_return).abs(),
        "trained {trained_return}, fine-tuned {tuned_return}, fresh {fresh}"
    );
    let record = std::fs::read_to_string(tuned.join("init-from.json")).unwrap();
    assert!(record.contains(from), "{record}");
    // With the optimiser state too (from the latest checkpoint).
    train(
        &dir.join("d"),
        "2048",
        &["--init-from", from, "--init-optimizer"],
    );
    // A policy that does not fit the env is a one-line error naming both.
    let o = bin()
        .args(["train", "--env", "pendulum", "--steps", "2048", "--quiet"])
        .args([
            "--out",
            dir.join("e").to_str().unwrap(),
            "--init-from",
            from,
        ])
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && !err.contains("panicked"), "{err}");
    assert!(err.contains("does not fit pendulum"), "{err}");
    std::fs::remove_dir_all(&dir).unwrap();
}
