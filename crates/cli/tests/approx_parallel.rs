//! `safe-embed approx --parallel K` is `[ae] parallel = K`: the same search, probe for probe,
//! and the flag wins over the config's key.

mod common;

use std::path::Path;

use common::{bin, stderr, temp_dir};

/// A tiny AE experiment of one seed; `ae` is the `[ae]` table's extra lines.
fn tiny(ae: &str) -> String {
    format!(
        "name = \"tiny-parallel\"\nsource = \"drive:turns\"\nseeds = [0]\n[eval]\nepisodes = 2\n\
         [ae]\nprobes = 2\n{ae}\
         [lppo]\nsteps = 1024\n[lppo.ppo]\nnum_envs = 4\nn_steps = 256\nminibatch_size = 256\n\
         [lppo.run]\ntensorboard = false\n\
         [ppo]\nsteps = 1024\n[ppo.ppo]\nnum_envs = 4\nn_steps = 256\nminibatch_size = 256\n\
         [ppo.run]\ntensorboard = false\n"
    )
}

/// `approx` on `config` (written to `root/NAME.toml`) into `root/NAME`; returns report.json's
/// `ae` section.
fn approx(root: &Path, name: &str, config: &str, extra: &[&str]) -> serde_json::Value {
    std::fs::write(root.join(format!("{name}.toml")), config).unwrap();
    let out = bin()
        .current_dir(root)
        .args(["approx", "--quiet", "--config", &format!("{name}.toml")])
        .args(["--out", name])
        .args(extra)
        .output()
        .unwrap();
    assert!(out.status.success(), "{name}: {}", stderr(&out));
    let text = std::fs::read_to_string(root.join(name).join("report.json")).unwrap();
    let report: serde_json::Value = serde_json::from_str(&text).unwrap();
    report["ae"].clone()
}

/// What the search did: its width, rounds and every probe's weight, bracket and verdict.
fn search(ae: &serde_json::Value) -> serde_json::Value {
    let probes: Vec<serde_json::Value> = ae["probes"]
        .as_array()
        .expect("probes")
        .iter()
        .map(|p| {
            serde_json::json!([
                p["round"],
                p["weight"],
                p["lo"],
                p["hi"],
                p["passed"],
                p["detail"]
            ])
        })
        .collect();
    serde_json::json!({
        "parallel": ae["parallel"],
        "rounds": ae["rounds"],
        "probes": probes,
        "answer": ae["answer"],
        "final": [ae["final_lo"], ae["final_hi"]],
    })
}

#[test]
fn the_parallel_flag_searches_as_the_config_key_does_and_wins_over_it() {
    let root = temp_dir("approx-parallel");
    let by_key = search(&approx(&root, "key", &tiny("parallel = 3\n"), &[]));
    // The config says the bisection; the flag says 3 probes a round.
    let by_flag = search(&approx(
        &root,
        "flag",
        &tiny("parallel = 1\n"),
        &["--parallel", "3"],
    ));
    assert_eq!(by_key["parallel"], 3, "{by_key}");
    // Two bisection probes' precision in one round of three (4^1 ≥ 2^2).
    assert_eq!(by_key["rounds"], 1, "{by_key}");
    assert_eq!(by_key["probes"].as_array().unwrap().len(), 3, "{by_key}");
    assert_eq!(by_flag, by_key);
    // experiment.toml records the flag.
    let recorded = std::fs::read_to_string(root.join("flag/experiment.toml")).unwrap();
    assert!(recorded.contains("# --parallel 3"), "{recorded}");
    std::fs::remove_dir_all(&root).ok();
}
