//! The `safe-embed` binary end to end: bad input gets one-line errors, runs are reproducible
//! whatever the thread count, and Ctrl-C + `--resume` continues a run exactly.

use std::path::{Path, PathBuf};
use std::process::{Command, Output, Stdio};
use std::time::{Duration, Instant};

mod common;
use common::{bin, csv_without_time, python_with_gym, run_dir_of, stderr, temp_dir};

/// The run directory a finished `train --out root` made.
fn expect_run_dir(root: &Path) -> PathBuf {
    run_dir_of(root).expect("a run directory")
}

/// Runs `train` with extra args; returns the output.
fn train(args: &[&str]) -> Output {
    bin()
        .arg("train")
        .args(args)
        .arg("--quiet")
        .output()
        .unwrap()
}

fn assert_clean_error(out: &Output, needle: &str) {
    let err = stderr(out);
    assert!(
        !out.status.success(),
        "expected failure, got success; stderr: {err}"
    );
    assert!(
        !err.contains("panicked"),
        "panic instead of an error: {err}"
    );
    assert_eq!(
        err.trim().lines().count(),
        1,
        "one-line error expected: {err}"
    );
    assert!(
        err.contains(needle),
        "error should mention `{needle}`: {err}"
    );
}

#[test]
fn bad_sizes_and_nonsense_values_are_refused_before_a_run_directory_exists() {
    let dir = temp_dir("sizes");
    let out = dir.join("runs");
    let out = out.to_str().unwrap();
    let drive = ["--env", "drive:turns"];
    let cases: &[(&[&str], &str)] = &[
        (
            &["--set", "ppo.hidden=[100000,100000]"],
            "ppo.hidden has a layer of 100000 units, above the limit",
        ),
        (
            &["--set", "ppo.hidden=[16384,16384,16384,16384]"],
            "of memory",
        ),
        (
            &["--set", "ppo.num_envs=1000000000"],
            "ppo.num_envs = 1000000000 is above the limit 16384",
        ),
        (
            &["--threads", "100000"],
            "threads = 100000 is above the limit 1024",
        ),
        (
            &["--steps", "18446744073709551615"],
            "--steps 18446744073709551615: at most",
        ),
        (
            &["--set", "ppo.minibatch_size=100000"],
            "is above the batch",
        ),
        (&["--set", "ppo.obs_clip=0"], "ppo.obs_clip = 0 must be > 0"),
        (
            &["--set", "ppo.clip_range=0"],
            "ppo.clip_range = 0 must be > 0",
        ),
        (
            &["--set", "eval.episodes=0"],
            "eval.episodes must be at least 1",
        ),
        (
            &["--set", "ppo.log_std_init=1e10"],
            "ppo.log_std_init = 10000000000 must be in [-20, 5]",
        ),
        (
            &[drive[0], drive[1], "--weights", "safety=-5,task=1"],
            "set allow_negative_weights = true",
        ),
        (
            &[drive[0], drive[1], "--weights", "safety=0,task=0"],
            "are all 0",
        ),
        (
            &[
                drive[0],
                drive[1],
                "--algo",
                "lppo",
                "--weights",
                "safety=5,task=1",
            ],
            "LPPO learns its weights",
        ),
        (
            &[
                drive[0],
                drive[1],
                "--set",
                "env_config.horizon=99999999999",
            ],
            "expected 1 to 100000",
        ),
        (&["--env", "lex-grid"], "PPO trains on one"),
    ];
    for (args, needle) in cases {
        let mut all = args.to_vec();
        all.extend(["--out", out]);
        assert_clean_error(&train(&all), needle);
        assert!(!Path::new(out).exists(), "{args:?} left a run directory");
    }
    // `approx --upper-from` is read before any stage trains (and before its directory exists).
    let ae_dir = dir.join("ae");
    let ae = bin()
        .args(["approx", "--upper-from", "/nonexistent", "--quiet", "--out"])
        .arg(&ae_dir)
        .output()
        .unwrap();
    assert_clean_error(&ae, "/nonexistent/report.json");
    assert!(!ae_dir.exists());
    // An experiment whose stage fragment is out of bounds fails before its directory exists.
    let exp_file = dir.join("too-many-envs.toml");
    let quick = std::fs::read_to_string(concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../configs/quick.toml"
    ))
    .unwrap();
    let (lppo_part, ppo_part) = quick.split_at(quick.find("[ppo.ppo]").unwrap());
    let quick = format!(
        "{lppo_part}{}",
        ppo_part.replacen("num_envs = 16", "num_envs = 1000000000", 1)
    );
    std::fs::write(&exp_file, quick).unwrap();
    let exp_dir = dir.join("exp");
    let exp = bin()
        .args(["embed", "--quiet", "--config"])
        .arg(&exp_file)
        .arg("--out")
        .arg(&exp_dir)
        .output()
        .unwrap();
    assert_clean_error(&exp, "ppo.num_envs");
    assert!(!exp_dir.exists(), "a refused experiment left its directory");
    // A negative weight is allowed when asked for.
    let ok = train(&[
        "--env",
        "lex-grid",
        "--weights",
        "safety=-1,task=1",
        "--set",
        "allow_negative_weights=true",
        "--steps",
        "1024",
        "--set",
        "ppo.n_steps=64",
        "--set",
        "eval.episodes=1",
        "--out",
        out,
    ]);
    assert!(ok.status.success(), "{}", stderr(&ok));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn bad_input_gets_one_line_errors() {
    let dir = temp_dir("bad");
    let out = dir.to_str().unwrap();
    assert_clean_error(
        &train(&["--env", "pendulm", "--out", out]),
        "did you mean `pendulum`",
    );
    assert_clean_error(
        &train(&["--set", "ppo.learning_rat=1e-3", "--out", out]),
        "ppo.learning_rate",
    );
    assert_clean_error(&train(&["--set", "ppo.gamma=\"x\"", "--out", out]), "gamma");
    assert_clean_error(&train(&["--steps", "-5", "--out", out]), "--steps");
    assert_clean_error(&train(&["--steps", "0", "--out", out]), "steps");
    assert_clean_error(
        &train(&["--env", "lex-corridor", "--out", out]),
        "--weights",
    );
    assert_clean_error(
        &train(&[
            "--env",
            "lex-corridor",
            "--weights",
            "speed=1",
            "--out",
            out,
        ]),
        "speed",
    );
    let cfg = dir.join("bad.toml");
    std::fs::write(&cfg, "seed = 1\n[ppo]\ngama = 0.9\n").unwrap();
    assert_clean_error(
        &train(&["--config", cfg.to_str().unwrap(), "--out", out]),
        "ppo.gamma",
    );
    assert_clean_error(
        &train(&["--resume", dir.join("nothing").to_str().unwrap()]),
        "config.toml",
    );
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn same_seed_gives_identical_progress_with_one_or_two_threads() {
    let mut csvs = Vec::new();
    for threads in ["1", "2"] {
        let dir = temp_dir(&format!("det{threads}"));
        let out = train(&[
            "--env",
            "pendulum",
            "--steps",
            "16384",
            "--seed",
            "5",
            "--threads",
            threads,
            "--set",
            "ppo.parallel_envs=true",
            "--out",
            dir.to_str().unwrap(),
        ]);
        assert!(out.status.success(), "{}", stderr(&out));
        csvs.push(csv_without_time(&expect_run_dir(&dir).join("progress.csv")));
        std::fs::remove_dir_all(&dir).unwrap();
    }
    assert_eq!(csvs[0].len(), 5, "header + 4 updates");
    assert_eq!(csvs[0], csvs[1]);
}

#[test]
fn ctrl_c_checkpoints_and_resume_matches_an_uninterrupted_run() {
    let args = |out: &Path| {
        vec![
            "train".to_string(),
            "--env".into(),
            "pendulum".into(),
            "--steps".into(),
            "163840".into(),
            "--seed".into(),
            "2".into(),
            "--quiet".into(),
            "--out".into(),
            out.to_string_lossy().into_owned(),
            "--set".into(),
            "run.tensorboard=false".into(),
        ]
    };
    // The uninterrupted reference.
    let full = temp_dir("full");
    let st = bin().args(args(&full)).output().unwrap();
    assert!(st.status.success(), "{}", stderr(&st));
    let reference = csv_without_time(&expect_run_dir(&full).join("progress.csv"));

    // Interrupt a second run once it has written a few rows.
    let part = temp_dir("part");
    let child = bin()
        .args(args(&part))
        .stdout(Stdio::null())
        .stderr(Stdio::piped())
        .spawn()
        .unwrap();
    let start = Instant::now();
    loop {
        std::thread::sleep(Duration::from_millis(20));
        let rows = std::fs::read_dir(&part)
            .ok()
            .and_then(|mut d| d.next())
            .map(|_| expect_run_dir(&part).join("progress.csv"))
            .and_then(|p| std::fs::read_to_string(p).ok())
            .map_or(0, |t| t.lines().count());
        if rows >= 4 {
            break;
        }
        assert!(
            start.elapsed() < Duration::from_secs(60),
            "run never produced rows"
        );
    }
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert_eq!(out.status.code(), Some(130), "{}", stderr(&out));
    let run_dir = expect_run_dir(&part);
    assert!(run_dir.join("checkpoints/latest").exists());
    let rows_before = csv_without_time(&run_dir.join("progress.csv")).len();
    assert!(rows_before < reference.len(), "interrupted before the end");

    let resumed = bin()
        .args(["train", "--quiet", "--resume", run_dir.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(resumed.status.success(), "{}", stderr(&resumed));
    assert_eq!(csv_without_time(&run_dir.join("progress.csv")), reference);
    assert!(run_dir.join("summary.json").exists());
    std::fs::remove_dir_all(&full).unwrap();
    std::fs::remove_dir_all(&part).unwrap();
}

#[test]
fn eval_reads_a_run_directory_and_prints_json() {
    let dir = temp_dir("eval");
    let out = train(&[
        "--env",
        "target1d",
        "--steps",
        "4096",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let run = expect_run_dir(&dir);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    for key in [
        "algo",
        "env",
        "seed",
        "env_steps",
        "wall_s",
        "steps_per_s",
        "objectives",
        "order",
        "eval",
    ] {
        assert!(summary.get(key).is_some(), "summary.json lacks `{key}`");
    }
    let out = bin()
        .args(["eval", run.to_str().unwrap(), "--episodes", "7", "--json"])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(eval["episodes"], 7);
    assert!(eval["return"]["reward"]["mean"].as_f64().unwrap() < 0.0);
    std::fs::remove_dir_all(&dir).unwrap();
}

/// A Gymnasium env with the driving simulator's spaces (observation size from the environment
/// variable `TWIN_OBS_DIM`): five steps of zeros, reward 1 per step.
const TWIN_ENV: &str = r#"
import os
import gymnasium as gym
import numpy as np


class Twin(gym.Env):
    def __init__(self):
        n = int(os.environ["TWIN_OBS_DIM"])
        self.observation_space = gym.spaces.Box(-np.inf, np.inf, (n,), np.float32)
        self.action_space = gym.spaces.Box(-1.0, 1.0, (2,), np.float32)
        self.t = 0

    def reset(self, seed=None, options=None):
        super().reset(seed=seed)
        self.t = 0
        return np.zeros(self.observation_space.shape, np.float32), {}

    def step(self, action):
        self.t += 1
        obs = np.zeros(self.observation_space.shape, np.float32)
        return obs, 1.0, False, self.t >= 5, {}


gym.register(id="Twin-v0", entry_point=Twin)
"#;

#[test]
fn a_drive_run_evaluates_on_a_python_env_without_its_drive_settings() {
    let Some(python) = python_with_gym() else {
        return;
    };
    let dir = temp_dir("cross");
    let out = train(&[
        "--algo",
        "ppo",
        "--env",
        "drive:turns",
        "--weights",
        "safety=1,task=1",
        "--steps",
        "512",
        "--threads",
        "1",
        "--set",
        "ppo.num_envs=2",
        "--set",
        "ppo.n_steps=256",
        "--set",
        "eval.episodes=2",
        "--set",
        "env_config.soft_terms=\"paper\"",
        "--out",
        dir.to_str().unwrap(),
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let run = expect_run_dir(&dir);
    let policy: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("policy/policy.json")).unwrap())
            .unwrap();
    let obs_dim = policy["actor_sizes"][0].as_u64().unwrap().to_string();
    std::fs::write(dir.join("twin_env.py"), TWIN_ENV).unwrap();
    let out = bin()
        .args([
            "eval",
            run.to_str().unwrap(),
            "--env",
            "gym:twin_env:Twin-v0",
        ])
        .args(["--episodes", "3", "--json"])
        .env("TWIN_OBS_DIM", &obs_dim)
        .env("PYTHONPATH", &dir)
        .env("SAFE_EMBED_PYTHON", &python)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let eval: serde_json::Value = serde_json::from_slice(&out.stdout).unwrap();
    assert_eq!(eval["episodes"], 3);
    assert_eq!(eval["length"]["mean"], 5.0);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn trains_a_python_env_through_the_bridge() {
    let Some(python) = python_with_gym() else {
        return;
    };
    let dir = temp_dir("gym");
    let out = train(&[
        "--env",
        "gym:Pendulum-v1",
        "--steps",
        "4096",
        "--out",
        dir.to_str().unwrap(),
        "--python",
        &python,
    ]);
    assert!(out.status.success(), "{}", stderr(&out));
    let run = expect_run_dir(&dir);
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(run.join("summary.json")).unwrap()).unwrap();
    assert_eq!(summary["env"], "gym:Pendulum-v1");
    assert_eq!(summary["eval"]["episodes"], 10);
    // A Python env cannot save its state: resume continues with freshly reset envs and says so.
    let resume = bin()
        .args(["train", "--resume", run.to_str().unwrap()])
        .output()
        .unwrap();
    assert!(resume.status.success(), "{}", stderr(&resume));
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn selection_leaves_training_alone_and_reports_the_best_candidate() {
    let run = |name: &str, extra: &[&str]| {
        let dir = temp_dir(name);
        let mut args = vec![
            "--env",
            "pendulum",
            "--steps",
            "16384",
            "--seed",
            "3",
            "--set",
            "run.tensorboard=false",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = train(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        (dir.clone(), expect_run_dir(&dir))
    };
    let (plain_root, plain) = run("val-off", &[]);
    let (root, dir) = run(
        "val-on",
        &[
            "--set",
            "selection.every=2",
            "--set",
            "selection.start=0.25",
            "--set",
            "selection.episodes=3",
        ],
    );
    // Validation only reads the policy: training is bit for bit the same.
    assert_eq!(
        csv_without_time(&plain.join("progress.csv")),
        csv_without_time(&dir.join("progress.csv"))
    );
    // 4 updates, first selection at update 1, every 2, and the last: updates 1, 3, 4.
    let mut scores = Vec::new();
    for update in [1, 3, 4] {
        let cand = dir.join(format!("selection/update-{update:06}"));
        let rec: serde_json::Value =
            serde_json::from_str(&std::fs::read_to_string(cand.join("returns.json")).unwrap())
                .unwrap();
        assert_eq!(rec["episodes"], 3);
        scores.push((update, rec["returns"]["reward"].as_f64().unwrap()));
    }
    assert_eq!(std::fs::read_dir(dir.join("selection")).unwrap().count(), 3);
    let best = scores
        .iter()
        .fold(scores[0], |b, &s| if s.1 >= b.1 { s } else { b });
    let summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap()).unwrap();
    let sel = &summary["selected"];
    assert_eq!(sel["update"], best.0, "{sel}");
    assert_eq!(sel["candidates"], 3);
    assert!((sel["score"].as_f64().unwrap() - best.1).abs() < 1e-9);
    assert!((sel["last_score"].as_f64().unwrap() - scores[2].1).abs() < 1e-9);
    let bytes = |p: PathBuf| std::fs::read(p).unwrap();
    assert_eq!(
        bytes(dir.join("policy/policy.safetensors")),
        bytes(dir.join(format!("selection/update-{:06}/policy.safetensors", best.0)))
    );
    // The last update's policy is kept, and is what a run without selection reports.
    assert_eq!(
        bytes(dir.join("policy-last/policy.safetensors")),
        bytes(plain.join("policy/policy.safetensors"))
    );
    let plain_summary: serde_json::Value =
        serde_json::from_str(&std::fs::read_to_string(plain.join("summary.json")).unwrap())
            .unwrap();
    assert!(plain_summary.get("selected").is_none());
    std::fs::remove_dir_all(&plain_root).unwrap();
    std::fs::remove_dir_all(&root).unwrap();
}

#[test]
fn selection_on_the_training_env_drives_the_randomised_car_and_training_stays_the_same() {
    // Two updates of a drive:turns run, a candidate after each; what a candidate records
    // depends on which car selection drives, nothing else does.
    let run = |name: &str, extra: &[&str]| {
        let dir = temp_dir(name);
        let mut args = vec![
            "--env",
            "drive:turns",
            "--weights",
            "safety=2,task=1",
            "--steps",
            "256",
            "--seed",
            "5",
            "--set",
            "ppo.num_envs=2",
            "--set",
            "ppo.n_steps=64",
            "--set",
            "ppo.minibatch_size=64",
            "--set",
            "run.tensorboard=false",
            "--set",
            "eval.episodes=2",
            "--set",
            "selection.every=1",
            "--set",
            "selection.episodes=3",
            "--set",
            "selection.num_envs=3",
            "--out",
            dir.to_str().unwrap(),
        ];
        args.extend_from_slice(extra);
        let out = train(&args);
        assert!(out.status.success(), "{}", stderr(&out));
        let run = expect_run_dir(&dir);
        let returns = |update: u32| -> String {
            let file = run.join(format!("selection/update-{update:06}/returns.json"));
            let rec: serde_json::Value =
                serde_json::from_str(&std::fs::read_to_string(file).unwrap()).unwrap();
            rec["returns"].to_string()
        };
        let out = (
            csv_without_time(&run.join("progress.csv")),
            [returns(1), returns(2)],
        );
        std::fs::remove_dir_all(&dir).unwrap();
        out
    };
    let randomised = ["--set", "env_config.vehicle_randomisation.yaw_gain=0.3"];
    let on_training = ["--set", "selection.training_env=true"];
    let (fitted_progress, fitted) = run("sel-fitted", &randomised);
    let both: Vec<&str> = randomised.iter().chain(&on_training).copied().collect();
    let (training_progress, training) = run("sel-training", &both);
    assert_eq!(
        fitted_progress, training_progress,
        "selection only reads the policy"
    );
    for (a, b) in fitted.iter().zip(&training) {
        assert_ne!(
            a, b,
            "the randomised car drives differently from the fitted one"
        );
    }
    // Without randomisation the training env is the evaluation env: the same candidates.
    let (_, plain) = run("sel-plain", &on_training);
    let (_, plain_eval) = run("sel-plain-eval", &[]);
    assert_eq!(plain, plain_eval);
}
