//! Checkpoints written by an older binary resume to the progress rows that binary wrote.
//!
//! `tests/fixtures/resume-<rule>/` holds, for the constraint and the frontier rule, a run's
//! `config.toml`, its checkpoint after update 12 of 20 and `expected.csv`: the progress rows
//! of updates 13–20 (without the wall-clock `time/…` columns) that the binary of commit
//! b29c289 — before the multiplier rules had files of their own — wrote when it resumed from
//! that checkpoint. The fixtures' README says how they were made. Resuming the checkpoint here
//! must give the same rows, value for value: the multipliers' state (the constraint rule's
//! controller mid-control, the frontier rule's archive), the networks, the generator and the
//! envs all come back as that binary left them.

use std::path::{Path, PathBuf};

use se_env::{Env, NativeVecEnv, VecEnv};
use se_lexrl::{LppoConfig, PpoConfig, TrainConfig, Trainer};

fn fixture(rule: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/fixtures")
        .join(format!("resume-{rule}"))
}

/// The trainer's config from a run's resolved `config.toml`, as `se_run::train` builds it
/// (the `[warmup]` section sets LPPO's warm-up), and the env's name.
fn train_config(path: &Path) -> (TrainConfig, String) {
    let text = std::fs::read_to_string(path).unwrap();
    let doc: toml::Table = toml::from_str(&text).unwrap();
    let section = |name: &str| doc[name].clone();
    let warmup = doc["warmup"].as_table().unwrap();
    let lppo: LppoConfig = section("lppo").try_into().unwrap();
    let cfg = TrainConfig {
        seed: doc["seed"].as_integer().unwrap() as u64,
        total_steps: doc["steps"].as_integer().unwrap() as u64,
        ppo: section("ppo").try_into().unwrap(),
        lppo: Some(LppoConfig {
            warmup_hold: warmup["hold"].as_float().unwrap(),
            warmup_ramp: warmup["ramp"].as_float().unwrap(),
            ..lppo
        }),
    };
    (cfg, doc["env"].as_str().unwrap().to_string())
}

fn vec_env(name: &str, ppo: &PpoConfig) -> Box<dyn VecEnv> {
    let envs: Vec<Box<dyn Env>> = (0..ppo.num_envs)
        .map(|_| se_toys::make(name).unwrap())
        .collect();
    Box::new(NativeVecEnv::new(envs, ppo.parallel_envs))
}

/// `expected.csv`: its header and rows, an empty cell read as NaN.
fn expected_rows(path: &Path) -> (Vec<String>, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap();
    let mut lines = text.lines();
    let header = lines.next().unwrap().split(',').map(String::from).collect();
    let rows = lines
        .map(|line| {
            line.split(',')
                .map(|cell| {
                    if cell.is_empty() {
                        f64::NAN
                    } else {
                        cell.parse().unwrap()
                    }
                })
                .collect()
        })
        .collect();
    (header, rows)
}

/// The rows written by a resume of the fixture of `rule`, against the expected ones. The CSV
/// writes every value so that it reads back as the same `f64`, so comparing the numbers is
/// comparing the text.
fn resumes_to_the_old_binarys_rows(rule: &str) {
    let dir = fixture(rule);
    let (cfg, env) = train_config(&dir.join("config.toml"));
    assert_eq!(
        format!("{:?}", cfg.lppo.as_ref().unwrap().signal).to_lowercase(),
        rule
    );
    let env = vec_env(&env, &cfg.ppo);
    let (mut trainer, exact) = Trainer::resume(cfg, env, &dir.join("checkpoint")).unwrap();
    assert!(exact, "the toys' state is in the checkpoint");
    assert_eq!(trainer.updates(), 12);
    let (header, expected) = expected_rows(&dir.join("expected.csv"));
    let mut rows = Vec::new();
    while !trainer.is_done() {
        let records = trainer.update().unwrap();
        let keys: Vec<&str> = records.deterministic().map(|(k, _)| k).collect();
        assert_eq!(keys, header, "{rule}: the columns");
        rows.push(
            records
                .deterministic()
                .map(|(_, v)| v)
                .collect::<Vec<f64>>(),
        );
    }
    assert_eq!(rows.len(), expected.len(), "{rule}: updates 13–20");
    for (row, want) in rows.iter().zip(&expected) {
        for ((key, got), want) in header.iter().zip(row).zip(want) {
            assert!(
                got == want || (got.is_nan() && want.is_nan()),
                "{rule}: update {}, {key} = {got}, the old binary wrote {want}",
                row[0]
            );
        }
    }
}

#[test]
fn a_constraint_rule_checkpoint_of_the_old_binary_resumes_to_its_rows() {
    resumes_to_the_old_binarys_rows("constraint");
}

#[test]
fn a_frontier_rule_checkpoint_of_the_old_binary_resumes_to_its_rows() {
    resumes_to_the_old_binarys_rows("frontier");
}
