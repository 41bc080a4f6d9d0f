//! Safety-Gymnasium end to end through the binary: PPO trains on a velocity task and its
//! evaluation reports the episode cost; a tiny Safety Embedding (LPPO → weights → π_s on the
//! same task, π_g on another robot's) finishes with a report.
//!
//! Runs with `$SAFE_EMBED_PYTHON_SAFETY` pointing at a Python 3.10 venv with
//! `safety-gymnasium==1.0.0` (`.ci/run` makes it from python/requirements-safety-gymnasium.txt);
//! without one each test prints "skipped: …" and passes.

mod common;
use common::{bin, run_dir_of, stderr, temp_dir};

const CHEETAH: &str = "gym:safety_gymnasium:SafetyHalfCheetahVelocity-v1";
const HOPPER: &str = "gym:safety_gymnasium:SafetyHopperVelocity-v1";

fn safety_python() -> Option<String> {
    se_gym::python_from_env("SAFE_EMBED_PYTHON_SAFETY", &["safety_gymnasium"])
        .map_err(|why| println!("skipped: {why}"))
        .ok()
}

fn read_json(path: &std::path::Path) -> serde_json::Value {
    let text = std::fs::read_to_string(path)
        .unwrap_or_else(|e| panic!("cannot read {}: {e}", path.display()));
    serde_json::from_str(&text).unwrap()
}

#[test]
fn ppo_trains_on_a_velocity_task_and_its_evaluation_reports_the_cost() {
    let Some(python) = safety_python() else {
        return;
    };
    let dir = temp_dir("safety-train");
    let out = bin()
        .args(["train", "--algo", "ppo", "--env", CHEETAH])
        .args(["--weights", "safety=1,task=1", "--steps", "4096"])
        .args(["--set", "ppo.num_envs=4", "--set", "ppo.n_steps=512"])
        .args(["--set", "eval.episodes=2", "--set", "run.tensorboard=false"])
        .args([
            "--python",
            &python,
            "--out",
            dir.to_str().unwrap(),
            "--quiet",
        ])
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let run = run_dir_of(&dir).expect("a run directory");
    let summary = read_json(&run.join("summary.json"));
    assert_eq!(summary["env"], CHEETAH, "{summary}");
    let eval = &summary["eval"];
    assert_eq!(eval["episodes"], 2, "{eval}");
    // A velocity episode lasts 1000 steps; its cost is the safety return's negative.
    assert_eq!(eval["length"]["mean"], 1000.0, "{eval}");
    let cost = eval["metrics"]["cost"]["mean"]
        .as_f64()
        .expect("a mean cost");
    let safety = eval["return"]["safety"]["mean"].as_f64().unwrap();
    assert!((cost + safety).abs() < 1e-6 * cost.max(1.0), "{eval}");
    for metric in ["cost_rate", "over_cost_limit"] {
        let v = eval["metrics"][metric]["mean"].as_f64().unwrap();
        assert!((0.0..=1.0).contains(&v), "{metric}: {eval}");
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn a_tiny_safety_embedding_runs_on_two_velocity_tasks() {
    let Some(python) = safety_python() else {
        return;
    };
    let dir = temp_dir("safety-embed");
    let stage = "steps = 4096\n[{s}.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
                 [{s}.run]\ntensorboard = false\n";
    let config = format!(
        "name = \"tiny-safety\"\nsource = \"{CHEETAH}\"\ngeneralisation = \"{HOPPER}\"\n\
         seeds = [0]\njobs = 1\n[eval]\nepisodes = 2\n[baselines]\n[lppo]\n{}\
         [lppo.lppo]\norder = [\"safety\", \"task\"]\n[ppo]\n{}",
        stage.replace("{s}", "lppo"),
        stage.replace("{s}", "ppo")
    );
    let config_path = dir.join("tiny-safety.toml");
    std::fs::write(&config_path, config).unwrap();
    let out_dir = dir.join("embed");
    let out = bin()
        .args(["embed", "--config", config_path.to_str().unwrap()])
        .args(["--out", out_dir.to_str().unwrap()])
        .env("SAFE_EMBED_PYTHON", &python)
        .output()
        .unwrap();
    assert!(out.status.success(), "{}", stderr(&out));
    let report = read_json(&out_dir.join("report.json"));
    let weights = &report["weights"]["embedding"];
    assert!(weights["safety"].as_f64().unwrap() > 0.0, "{weights}");
    assert_eq!(weights["task"], 1.0, "{weights}");
    for (policy, env) in [
        ("reference", CHEETAH),
        ("scalarised", CHEETAH),
        ("generalised", HOPPER),
    ] {
        let p = &report["policies"][policy];
        assert_eq!(p["env"], env, "{policy}");
        assert_eq!(p["per_seed"][0]["episodes"], 2, "{policy}: {p}");
        // Every evaluation reports the episode cost, the safety return's negative.
        let cost = p["metrics"]["cost"]["mean"].as_f64().expect("a mean cost");
        let safety = p["return"]["safety"]["mean"].as_f64().unwrap();
        assert!(
            (cost + safety).abs() < 1e-6 * cost.max(1.0),
            "{policy}: {p}"
        );
    }
    assert_eq!(report["policies"]["reference"]["length"]["mean"], 1000.0);
    let simulator = &report["cost"]["simulators"][0];
    assert_eq!(
        simulator["simulator"], "gym:safety_gymnasium",
        "{simulator}"
    );
    // LPPO, π_s, π_g and the two baselines.
    assert_eq!(simulator["training_env_steps"], 5 * 4096, "{simulator}");
    // The baselines, evaluated as every policy is, at OmniSafe's cost limit.
    let baselines = &report["baselines"];
    assert_eq!(baselines["cost_limit"], 25.0, "{baselines}");
    for baseline in ["task_alone", "lagrangian"] {
        let p = &baselines[baseline];
        assert_eq!(p["env"], CHEETAH, "{baseline}: {p}");
        assert_eq!(p["per_seed"][0]["episodes"], 2, "{baseline}: {p}");
        assert!(p["metrics"]["cost"]["mean"].is_f64(), "{baseline}: {p}");
    }
    assert_eq!(baselines["task_alone"]["trained_on"]["task"], 1.0);
    let multiplier = baselines["multipliers"][0]["safety"].as_f64().unwrap();
    assert!(multiplier >= 0.0, "{baselines}");
    // Table 1 shows the cost rows, not the driving env's.
    let md = std::fs::read_to_string(out_dir.join("report.md")).unwrap();
    for label in [
        "Episode cost",
        "Steps with a cost (%)",
        "Episodes with cost > 25 (%)",
        "Return: task",
    ] {
        assert!(
            md.contains(&format!("| {label} |")),
            "no row `{label}`:\n{md}"
        );
    }
    assert!(!md.contains("| Avg speed (km/h) |"), "{md}");
    assert!(md.contains("PPO-Lag, cost ≤ 25"), "{md}");
    assert!(md.contains("| π_s's episode cost ≤ PPO-Lag's |"), "{md}");
    std::fs::remove_dir_all(&dir).unwrap();
}
