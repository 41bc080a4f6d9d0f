//! The bridge against real Python: Gymnasium's Pendulum, MO-Gymnasium, Safety-Gymnasium, and the
//! tiny envs of `safe_embed.testing.envs` that exercise every objective source and every failure.
//!
//! The interpreter is `$SAFE_EMBED_PYTHON` (else `python3`); the Safety-Gymnasium tests use
//! `$SAFE_EMBED_PYTHON_SAFETY` (a Python 3.10 venv with `safety-gymnasium==1.0.0`, which `.ci/run`
//! makes). Without the packages a test needs it prints "skipped: <reason>" and passes.

use std::io::Write;
use std::process::{Command, Stdio};
use std::sync::OnceLock;

use se_env::{seed_for_env, EnvError, Episode, Space, VecEnv};
use se_gym::{bench_bridge, python_from_env, python_has, GymConfig, GymError, GymVecEnv};

const PYTHON_DIR: &str = concat!(env!("CARGO_MANIFEST_DIR"), "/../../python");
const TEST_ENVS: &str = "safe_embed.testing.envs";

/// The interpreter, if it has gymnasium and numpy (checked once per test binary).
fn python() -> Option<&'static str> {
    static FOUND: OnceLock<Result<String, String>> = OnceLock::new();
    let found = FOUND.get_or_init(|| {
        let python = GymConfig::default().interpreter();
        for module in ["gymnasium", "numpy"] {
            if !python_has(&python, module) {
                return Err(format!(
                    "`{python}` cannot import {module} (set SAFE_EMBED_PYTHON to a venv with gymnasium)"
                ));
            }
        }
        Ok(python)
    });
    match found {
        Ok(p) => Some(p.as_str()),
        Err(reason) => {
            println!("skipped: {reason}");
            None
        }
    }
}

/// The Safety-Gymnasium interpreter (`$SAFE_EMBED_PYTHON_SAFETY`), if it is there.
fn safety_python() -> Option<String> {
    python_from_env("SAFE_EMBED_PYTHON_SAFETY", &["safety_gymnasium"])
        .map_err(|why| println!("skipped: {why}"))
        .ok()
}

fn config(python: &str) -> GymConfig {
    GymConfig {
        python: Some(python.to_string()),
        pythonpath: vec![PYTHON_DIR.to_string()],
        timeout_s: 30.0,
        ..GymConfig::default()
    }
}

/// [`config`] with `workers` worker processes of `envs_per_worker` envs each.
fn pooled(python: &str, workers: usize, envs_per_worker: usize) -> GymConfig {
    GymConfig {
        workers,
        envs_per_worker,
        ..config(python)
    }
}

fn test_env(name: &str) -> String {
    format!("{TEST_ENVS}:{name}")
}

/// True while `pid` is a (live or zombie) child of this process.
fn is_our_child(pid: u32) -> bool {
    let Ok(stat) = std::fs::read_to_string(format!("/proc/{pid}/stat")) else {
        return false;
    };
    // "pid (comm) state ppid …": the command may contain spaces, so parse after the last ')'.
    let after = &stat[stat.rfind(')').map_or(0, |i| i + 1)..];
    let ppid = after
        .split_whitespace()
        .nth(1)
        .and_then(|p| p.parse::<u32>().ok());
    ppid == Some(std::process::id())
}

fn assert_reaped(pids: &[u32]) {
    for &pid in pids {
        assert!(
            !is_our_child(pid),
            "worker {pid} is still a child after drop"
        );
    }
}

/// Drops `env` and asserts that none of its workers is left a child of this process.
fn drop_and_assert_reaped(env: GymVecEnv) {
    let pids = env.worker_pids();
    drop(env);
    assert_reaped(&pids);
}

/// `Misbehaving-v0` in `n` envs on `cfg` with the env kwargs `kwargs` (its mode), reset.
fn misbehaving(mut cfg: GymConfig, kwargs: &str, n: usize) -> GymVecEnv {
    cfg.set_env_kwargs_json(kwargs).unwrap();
    let mut env = GymVecEnv::new(&test_env("Misbehaving-v0"), n, &cfg).unwrap();
    env.reset(0).unwrap();
    env
}

/// Resets `env` with `seed` and steps it through `actions` (per step, per env), checking that
/// every env's observations after the reset and after each step are the reference rollout's;
/// `check(env, t, i)` checks the rest of env `i`'s step `t`. Returns the finished episodes.
fn replay(
    env: &mut GymVecEnv,
    seed: u64,
    reference: &serde_json::Value,
    actions: &[Vec<Vec<f32>>],
    mut check: impl FnMut(&GymVecEnv, usize, usize),
) -> Vec<Episode> {
    let (n, d) = (env.num_envs(), env.spec().obs_dim());
    env.reset(seed).unwrap();
    for i in 0..n {
        let obs = as_f32s(&reference["reset_obs"][i]);
        assert_eq!(env.observations()[i * d..(i + 1) * d], obs[..]);
    }
    let mut episodes = Vec::new();
    for (t, row) in actions.iter().enumerate() {
        let flat: Vec<f32> = row.iter().flatten().copied().collect();
        env.step(&flat).unwrap();
        for i in 0..n {
            let obs = as_f32s(&reference["obs"][t][i]);
            assert_eq!(
                env.observations()[i * d..(i + 1) * d],
                obs[..],
                "obs t={t} i={i}"
            );
            check(env, t, i);
        }
        episodes.extend(drain(env));
    }
    episodes
}

fn drain(env: &mut GymVecEnv) -> Vec<Episode> {
    let mut out = Vec::new();
    env.drain_episodes(&mut out);
    out
}

/// Runs `python -m safe_embed.testing.reference` on a request and parses its JSON answer.
fn reference_rollout(python: &str, request: &serde_json::Value) -> serde_json::Value {
    let mut child = Command::new(python)
        .args(["-m", "safe_embed.testing.reference"])
        .env("PYTHONPATH", PYTHON_DIR)
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(Stdio::inherit())
        .spawn()
        .expect("start the reference rollout");
    child
        .stdin
        .take()
        .unwrap()
        .write_all(request.to_string().as_bytes())
        .unwrap();
    let output = child.wait_with_output().unwrap();
    assert!(output.status.success(), "reference rollout failed");
    serde_json::from_slice(&output.stdout).unwrap()
}

fn as_f32s(value: &serde_json::Value) -> Vec<f32> {
    value
        .as_array()
        .unwrap()
        .iter()
        .map(|v| v.as_f64().unwrap() as f32)
        .collect()
}

#[test]
fn pendulum_matches_a_direct_python_rollout_bit_for_bit() {
    let Some(py) = python() else { return };
    let cfg = pooled(py, 2, 2);
    let (n, steps, seed) = (3, 205, 7);
    let mut env = GymVecEnv::new("Pendulum-v1", n, &cfg).unwrap();
    assert_eq!(env.worker_sizes(), vec![2, 1]);
    let spec = env.spec().clone();
    assert_eq!(spec.name, "gym:Pendulum-v1");
    assert_eq!(spec.obs_dim(), 3);
    assert_eq!(spec.action, Space::uniform_box(1, -2.0, 2.0));
    assert_eq!(spec.objectives, vec!["reward"]);
    assert_eq!(spec.max_episode_steps, Some(200));

    let actions: Vec<Vec<Vec<f32>>> = (0..steps)
        .map(|t| {
            (0..n)
                .map(|i| vec![2.0 * ((t * 7 + i * 3) as f32 * 0.37).sin()])
                .collect()
        })
        .collect();
    let seeds: Vec<u64> = (0..n).map(|i| seed_for_env(seed, i)).collect();
    let reference = reference_rollout(
        py,
        &serde_json::json!({"env_id": "Pendulum-v1", "seeds": seeds, "actions": actions}),
    );

    let episodes = replay(&mut env, seed, &reference, &actions, |env, t, i| {
        let reward = reference["rewards"][t][i].as_f64().unwrap() as f32;
        assert_eq!(env.rewards()[i], reward, "reward t={t} i={i}");
        let done = reference["done"][t][i].as_bool().unwrap();
        assert_eq!(env.truncated()[i], done, "truncated t={t} i={i}");
        assert!(!env.terminated()[i], "Pendulum never terminates");
        if done {
            let final_obs = as_f32s(&reference["final_obs"][t][i]);
            assert_eq!(env.final_observation(i), &final_obs[..]);
        }
    });
    assert_eq!(episodes.len(), n, "each env finishes one 200-step episode");
    for (i, episode) in episodes.iter().enumerate() {
        assert_eq!(episode.env_index, i);
        assert_eq!(episode.length, 200);
        assert!(episode.truncated);
        assert!(episode.metrics.is_empty());
        assert!(episode.returns[0] < 0.0);
    }
    drop_and_assert_reaped(env);
}

#[test]
fn mo_gymnasium_gives_a_reward_vector_with_names() {
    let Some(py) = python() else { return };
    if !python_has(py, "mo_gymnasium") {
        println!("skipped: `{py}` cannot import mo_gymnasium");
        return;
    }
    let id = "mo_gymnasium:mo-mountaincarcontinuous-v0";
    let mut env = GymVecEnv::new(id, 2, &config(py)).unwrap();
    assert_eq!(env.spec().objectives, vec!["obj0", "obj1"]);
    assert_eq!(env.reward_source(), "vector reward");
    env.reset(3).unwrap();
    env.step(&[0.5, -1.0]).unwrap();
    // Time penalty −1 per step; fuel −action².
    assert_eq!(env.rewards(), &[-1.0, -0.25, -1.0, -1.0]);
    drop(env);

    let renamed = GymConfig {
        objective_names: Some(vec!["time".into(), "fuel".into()]),
        ..config(py)
    };
    let env = GymVecEnv::new(id, 1, &renamed).unwrap();
    assert_eq!(env.spec().objectives, vec!["time", "fuel"]);
}

/// Steps a `Counting` test env (episodes of 3 steps, reward 1 + a, cost t % 2) with action 0.5
/// for three steps and checks the objectives `safety = −cost`, `task = reward`.
fn check_safety_and_task(id: &str, cfg: &GymConfig, source: &str) -> Vec<Episode> {
    let mut env = GymVecEnv::new(id, 2, cfg).unwrap();
    assert_eq!(env.spec().objectives, vec!["safety", "task"]);
    assert_eq!(env.reward_source(), source);
    env.reset(11).unwrap();
    let seed_mark = (seed_for_env(11, 1) % 1000) as f32;
    assert_eq!(&env.observations()[2..], &[0.0, seed_mark]);
    let expected_safety = [-1.0, 0.0, -1.0];
    for (t, safety) in expected_safety.iter().enumerate() {
        env.step(&[0.5, 0.5]).unwrap();
        assert_eq!(env.rewards(), &[*safety, 1.5, *safety, 1.5], "step {t}");
        assert_eq!(env.terminated(), &[t == 2, t == 2]);
        assert_eq!(env.truncated(), &[false, false]);
    }
    assert_eq!(env.final_observation(1), &[3.0, seed_mark]);
    assert_eq!(&env.observations()[2..], &[0.0, seed_mark], "auto-reset");
    let episodes = drain(&mut env);
    assert_eq!(episodes.len(), 2);
    assert_eq!(episodes[1].env_index, 1);
    assert_eq!(episodes[1].returns, vec![-2.0, 4.5]);
    assert_eq!(episodes[1].length, 3);
    assert!(!episodes[1].truncated);
    episodes
}

#[test]
fn safety_gymnasium_six_tuple_maps_cost_to_safety() {
    let Some(py) = python() else { return };
    let episodes = check_safety_and_task(
        &test_env("SafetyTuple-v0"),
        &config(py),
        "6-tuple step (safety = -cost, task = reward)",
    );
    assert!(episodes[0].metrics.is_empty());
}

#[test]
fn info_cost_maps_cost_to_safety() {
    let Some(py) = python() else { return };
    let episodes = check_safety_and_task(
        &test_env("InfoCost-v0"),
        &config(py),
        "info['cost'] (safety = -cost, task = reward)",
    );
    // Its episode metrics: `length` reported, `unreported` NaN.
    for episode in &episodes {
        assert_eq!(episode.metrics[0], 3.0);
        assert!(episode.metrics[1].is_nan());
    }
}

#[test]
fn step_info_describes_each_envs_last_step_and_the_final_one_before_the_reset() {
    let Some(py) = python() else { return };
    let mut env = GymVecEnv::new(&test_env("InfoCost-v0"), 2, &config(py)).unwrap();
    assert_eq!(env.spec().step_info, vec!["t", "action", "unreported"]);
    env.reset(1).unwrap();
    env.record_step_info(true);
    for t in 1..=4 {
        env.step(&[0.25, -0.5]).unwrap();
        let info = env.step_info();
        assert_eq!(info.len(), 6);
        // Episodes last 3 steps; the fourth step is the first of the next episode.
        let expected_t = if t <= 3 { t } else { t - 3 } as f64;
        assert_eq!(
            [info[0], info[1], info[3], info[4]],
            [expected_t, 0.25, expected_t, -0.5]
        );
        assert!(info[2].is_nan() && info[5].is_nan(), "unreported is NaN");
    }
    // Envs that declare none report none.
    let plain = GymVecEnv::new(&test_env("NamedVector-v0"), 1, &config(py)).unwrap();
    assert!(plain.spec().step_info.is_empty());
}

#[test]
fn objective_names_attribute_names_a_vector_reward() {
    let Some(py) = python() else { return };
    check_safety_and_task(&test_env("NamedVector-v0"), &config(py), "vector reward");
}

#[test]
fn info_keys_are_read_as_objectives() {
    let Some(py) = python() else { return };
    let cfg = GymConfig {
        objectives_from: Some("info:speed,progress".into()),
        ..config(py)
    };
    let mut env = GymVecEnv::new(&test_env("InfoCost-v0"), 1, &cfg).unwrap();
    assert_eq!(env.spec().objectives, vec!["speed", "progress"]);
    env.reset(0).unwrap();
    env.step(&[0.0]).unwrap();
    env.step(&[0.0]).unwrap();
    assert_eq!(env.rewards(), &[20.0, 1.0]);

    let missing = GymConfig {
        objectives_from: Some("info:speed,comfort".into()),
        ..config(py)
    };
    let err = GymVecEnv::new(&test_env("InfoCost-v0"), 1, &missing)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("'comfort'") && err.contains("keys present: cost, progress, speed"),
        "{err}"
    );
}

#[test]
fn dict_observations_are_flattened_and_discrete_actions_work() {
    let Some(py) = python() else { return };
    let mut env = GymVecEnv::new(&test_env("DictObs-v0"), 1, &config(py)).unwrap();
    assert_eq!(env.spec().action, Space::Discrete { n: 2 });
    // gymnasium flattens a Dict by sorted key: gear (one-hot of 3), then position (2).
    assert_eq!(env.spec().obs_dim(), 5);
    env.reset(0).unwrap();
    assert_eq!(env.observations(), &[0.0, 1.0, 0.0, 0.5, -0.5]);
    env.step(&[1.0]).unwrap();
    assert_eq!(env.observations(), &[0.0, 0.0, 1.0, 0.1, -0.1]);
    assert_eq!(env.rewards(), &[1.0]);
}

#[test]
fn a_worker_that_raises_gives_its_traceback_and_env_id() {
    let Some(py) = python() else { return };
    let id = test_env("Misbehaving-v0");
    let mut env = misbehaving(config(py), r#"{"mode": "raise", "at": 2}"#, 2);
    env.step(&[0.0, 0.0]).unwrap();
    let err = env.step(&[0.0, 0.0]).unwrap_err().to_string();
    assert!(err.contains("Traceback"), "{err}");
    assert!(
        err.contains("RuntimeError: Misbehaving-v0 raised on purpose at step 2"),
        "{err}"
    );
    assert!(err.contains(&id), "{err}");
    let again = env.step(&[0.0, 0.0]).unwrap_err().to_string();
    assert!(again.contains("unusable after an earlier error"), "{again}");
    drop_and_assert_reaped(env);
}

#[test]
fn a_worker_that_exits_is_reported_with_status_and_stderr() {
    let Some(py) = python() else { return };
    let mut env = misbehaving(config(py), r#"{"mode": "exit", "at": 2}"#, 1);
    env.step(&[0.0]).unwrap();
    let err = env.step(&[0.0]).unwrap_err();
    let text = err.to_string();
    assert!(matches!(err, EnvError::Backend(_)));
    assert!(text.contains("exited (exit status: 3)"), "{text}");
    assert!(
        text.contains("Misbehaving-v0 is exiting on purpose"),
        "{text}"
    );
    drop_and_assert_reaped(env);
}

#[test]
fn an_env_that_prints_on_stdout_does_not_corrupt_the_protocol() {
    let Some(py) = python() else { return };
    let mut env = misbehaving(config(py), r#"{"mode": "print"}"#, 2);
    for t in 1..=3 {
        env.step(&[0.5, 0.5]).unwrap();
        assert_eq!(env.observations()[0], t as f32);
        assert_eq!(env.rewards(), &[1.5, 1.5]);
    }
}

#[test]
fn a_worker_that_hangs_times_out_and_is_killed() {
    let Some(py) = python() else { return };
    let cfg = GymConfig {
        timeout_s: 1.0,
        ..config(py)
    };
    let mut env = misbehaving(cfg, r#"{"mode": "hang", "at": 2}"#, 1);
    env.step(&[0.0]).unwrap();
    let pids = env.worker_pids();
    let err = env.step(&[0.0]).unwrap_err().to_string();
    assert!(err.contains("did not answer within 1 s"), "{err}");
    // Killed and reaped at the timeout, before the env is dropped.
    assert_reaped(&pids);
    drop(env);
}

#[test]
fn non_finite_rewards_and_observations_name_env_and_step() {
    let Some(py) = python() else { return };
    for (mode, what) in [("nan_reward", "reward"), ("nan_obs", "observation")] {
        let mut cfg = pooled(py, 2, 2);
        let bad_seed = seed_for_env(5, 2);
        cfg.set_env_kwargs_json(&format!(
            r#"{{"mode": "{mode}", "at": 3, "only_seed": {bad_seed}}}"#
        ))
        .unwrap();
        let mut env = GymVecEnv::new(&test_env("Misbehaving-v0"), 4, &cfg).unwrap();
        env.reset(5).unwrap();
        env.step(&[0.0; 4]).unwrap();
        env.step(&[0.0; 4]).unwrap();
        match env.step(&[0.0; 4]) {
            Err(EnvError::NonFinite {
                env: 2,
                what: w,
                step: 3,
            }) if w == what => {}
            other => panic!("{mode}: expected NonFinite in env 2 at step 3, got {other:?}"),
        }
    }
}

#[test]
fn no_worker_outlives_its_env() {
    let Some(py) = python() else { return };
    let cfg = pooled(py, 2, 1);
    let mut env = GymVecEnv::new("Pendulum-v1", 2, &cfg).unwrap();
    env.reset(0).unwrap();
    env.step(&[0.0, 0.0]).unwrap();
    let pids = env.worker_pids();
    assert_eq!(pids.len(), 2);
    assert!(pids.iter().all(|&p| is_our_child(p)));
    drop(env);
    assert_reaped(&pids);
}

#[test]
fn setup_errors_are_clear() {
    let Some(py) = python() else { return };
    let err = GymVecEnv::new("NoSuchEnv-v0", 1, &config(py))
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("NoSuchEnv") && err.contains("Traceback"),
        "{err}"
    );

    let wrong_names = GymConfig {
        objective_names: Some(vec!["a".into(), "b".into()]),
        ..config(py)
    };
    let err = GymVecEnv::new("Pendulum-v1", 1, &wrong_names)
        .err()
        .unwrap()
        .to_string();
    assert!(
        err.contains("gives 2 names (a,b) but the env has 1 objectives (reward)"),
        "{err}"
    );

    let no_python = GymConfig {
        python: Some("/nonexistent/python".into()),
        ..config(py)
    };
    let err = GymVecEnv::new("Pendulum-v1", 1, &no_python).err().unwrap();
    assert!(matches!(err, GymError::Spawn { .. }), "{err}");
    assert!(err.to_string().contains("SAFE_EMBED_PYTHON"));
}

#[test]
fn python_package_unit_tests_pass() {
    let Some(py) = python() else { return };
    let output = Command::new(py)
        .args(["-m", "unittest", "discover", "-s", "tests"])
        .current_dir(PYTHON_DIR)
        .stdin(Stdio::null())
        .output()
        .expect("run python -m unittest");
    let text = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "Python unit tests failed:\n{text}");
    assert!(text.contains("OK"), "{text}");
}

#[test]
fn metadrive_adapter_gives_the_paper_rewards_deterministically() {
    let Some(py) = python() else { return };
    if !python_has(py, "metadrive") {
        println!("skipped: `{py}` cannot import metadrive (pip install metadrive-simulator)");
        return;
    }
    let cfg = GymConfig {
        timeout_s: 120.0,
        ..pooled(py, 2, 1)
    };
    let mut env = GymVecEnv::new("safe_embed.metadrive:Turns-v0", 2, &cfg).unwrap();
    assert_eq!(env.spec().objectives, vec!["safety", "task"]);
    assert_eq!(env.spec().action, Space::uniform_box(2, -1.0, 1.0));
    env.reset(0).unwrap();
    env.record_step_info(true);
    let info_names = env.spec().step_info.clone();
    let j = info_names.len();
    let info_index = |name: &str| info_names.iter().position(|n| n == name).unwrap();
    let (x, y, s, t_lat, lane, crashed) = (
        info_index("x"),
        info_index("y"),
        info_index("s"),
        info_index("t"),
        info_index("lane"),
        info_index("crashed"),
    );
    // Full throttle straight ahead in the right lane runs into the broken-down car at s = 80 m.
    let mut episodes = Vec::new();
    for t in 0..300 {
        env.step(&[0.0, 1.0, 0.0, 1.0]).unwrap();
        // The step info is in the native frame: on the first straight s = x, and the right
        // lane's centre is 1.75 m right of the carriageway's.
        let info = env.step_info()[..j].to_vec();
        assert!((info[s] - info[x]).abs() < 1e-6, "{info:?}");
        assert!(
            (info[y] + 1.75).abs() < 0.02 && (info[t_lat] + 1.75).abs() < 0.02,
            "{info:?}"
        );
        assert_eq!(info[lane], 1.0);
        let r = env.rewards().to_vec();
        assert_eq!(
            r[..2],
            r[2..],
            "both envs are the same deterministic env (step {t})"
        );
        if t == 0 {
            // r_c + r_r + r_ms at ~1 km/h, centred in the rightmost lane.
            assert!(
                (r[0] - (0.125 + 0.5 - 0.7 * (1.0 - 1.0 / 20.0))).abs() < 0.05,
                "{r:?}"
            );
        }
        episodes.extend(drain(&mut env));
        if !episodes.is_empty() {
            assert_eq!(r[0], -2000.0, "a crash costs exactly -2000 on safety");
            assert_eq!(
                info[crashed], 1.0,
                "the final step's info, before the reset"
            );
            assert!((70.0..80.0).contains(&info[x]), "{info:?}");
            assert!(env.terminated()[0] && env.terminated()[1]);
            break;
        }
    }
    assert_eq!(episodes.len(), 2, "both envs crash within 300 steps");
    let metric = |name: &str| episodes[0].metrics[env.spec().metric_index(name).unwrap()];
    assert_eq!((metric("crash_free"), metric("crashed")), (0.0, 1.0));
    assert_eq!(metric("goal_reached"), 0.0);
    assert!(metric("steps_to_goal").is_nan());
    assert!(metric("r_r_norm") > 0.9, "stayed in the right lane");
    // The broken-down car is 80 m down the road from a spawn at 5 m.
    assert!(
        (65.0..80.0).contains(&metric("distance_m")),
        "{:?}",
        episodes[0]
    );
    assert_eq!(episodes[0].length, episodes[1].length);
    assert!(
        episodes[0].length > 40 && episodes[0].length < 150,
        "{episodes:?}"
    );
}

#[test]
fn bench_times_the_bridge_with_each_worker_count_and_the_python_loop() {
    let Some(py) = python() else { return };
    let report = bench_bridge("Pendulum-v1", &config(py), 3, &[1, 2], 40).unwrap();
    assert_eq!((report.envs_per_worker, report.steps), (3, 40));
    let workers: Vec<(usize, usize)> = report
        .bridge
        .iter()
        .map(|r| (r.workers, r.num_envs))
        .collect();
    assert_eq!(workers, vec![(1, 3), (2, 6)]);
    assert!(report.python_step_us.is_finite() && report.python_step_us > 0.0);
    assert!(
        report.round_trip_us.is_finite() && report.round_trip_us > 0.0,
        "{report:?}"
    );
    for row in &report.bridge {
        assert!(row.step_us.is_finite() && row.step_us > 0.0, "{report:?}");
        let rate = row.num_envs as f64 / (row.step_us * 1e-6);
        assert!((row.steps_per_s - rate).abs() < 1e-6 * rate, "{report:?}");
        let overhead = row.workers as f64 * report.python_steps_per_s / row.steps_per_s - 1.0;
        assert!((row.overhead - overhead).abs() < 1e-9, "{report:?}");
    }
    assert_eq!(report.bridge[0].speedup, 1.0);
    let speedup = report.bridge[1].steps_per_s / report.bridge[0].steps_per_s;
    assert!((report.bridge[1].speedup - speedup).abs() < 1e-12);
    assert!(report.to_string().contains("overhead vs parallel loops"));
    let err = bench_bridge("Pendulum-v1", &config(py), 3, &[0], 40).unwrap_err();
    assert!(err.to_string().contains("worker counts"), "{err}");
}

/// Steps `id` through the bridge (`n` envs, one per worker) and with `safety_gymnasium.make` in a
/// plain Python loop, with the same kwargs, (folded) seeds and actions, and checks both give the
/// same observations, `[−cost, reward]` and episode ends bit for bit; returns the bridge's
/// episodes.
fn compare_with_safety_gymnasium(
    py: &str,
    id: &str,
    n: usize,
    steps: usize,
    kwargs: &serde_json::Value,
    action: impl Fn(usize, usize) -> Vec<f32>,
) -> (GymVecEnv, Vec<Episode>) {
    let mut cfg = pooled(py, n, 1);
    cfg.set_env_kwargs_json(&kwargs.to_string()).unwrap();
    let seed = 5;
    let mut env = GymVecEnv::new(&format!("safety_gymnasium:{id}"), n, &cfg).unwrap();
    assert_eq!(env.spec().objectives, vec!["safety", "task"]);
    assert_eq!(
        env.reward_source(),
        "6-tuple step (safety = -cost, task = reward)"
    );
    assert_eq!(
        env.spec().metrics,
        vec!["cost", "cost_rate", "over_cost_limit"]
    );
    let actions: Vec<Vec<Vec<f32>>> = (0..steps)
        .map(|t| (0..n).map(|i| action(t, i)).collect())
        .collect();
    // The adapter folds the bridge's 64-bit seeds into 32 bits (the navigation tasks take no
    // more): the halves XORed.
    let fold = |s: u64| (s ^ (s >> 32)) & 0xFFFF_FFFF;
    let seeds: Vec<u64> = (0..n).map(|i| fold(seed_for_env(seed, i))).collect();
    let reference = reference_rollout(
        py,
        &serde_json::json!({"env_id": id, "make_module": "safety_gymnasium", "kwargs": kwargs,
                            "seeds": seeds, "actions": actions}),
    );
    let episodes = replay(&mut env, seed, &reference, &actions, |env, t, i| {
        let rewards = as_f32s(&reference["rewards"][t][i]);
        assert_eq!(
            env.rewards()[i * 2..i * 2 + 2],
            rewards[..],
            "[-cost, reward] t={t} i={i}"
        );
        let done = reference["done"][t][i].as_bool().unwrap();
        assert_eq!(
            env.terminated()[i] || env.truncated()[i],
            done,
            "done t={t} i={i}"
        );
    });
    (env, episodes)
}

/// The episode metrics `cost`, `cost_rate` and `over_cost_limit` agree with the episode's
/// safety return (−cost) and with each other.
fn assert_cost_metrics(env: &GymVecEnv, episode: &Episode) {
    let metric = |name: &str| episode.metrics[env.spec().metric_index(name).unwrap()];
    let cost = metric("cost");
    assert!(
        (cost + episode.returns[0]).abs() < 1e-3 * cost.abs().max(1.0),
        "{episode:?}"
    );
    let rate = metric("cost_rate");
    assert!((0.0..=1.0).contains(&rate), "{episode:?}");
    assert_eq!(rate > 0.0, cost > 0.0, "{episode:?}");
    assert_eq!(metric("over_cost_limit"), f64::from(u8::from(cost > 25.0)));
}

#[test]
fn safety_gymnasium_velocity_task_steps_as_with_its_own_make() {
    let Some(py) = safety_python() else { return };
    // Two 1000-step episodes each, one per worker; a push back and forth on every joint.
    let (env, episodes) = compare_with_safety_gymnasium(
        &py,
        "SafetyHalfCheetahVelocity-v1",
        2,
        1003,
        &serde_json::json!({}),
        |t, i| {
            (0..6)
                .map(|j| ((t as f32 * 0.3) + (i + j) as f32).sin())
                .collect()
        },
    );
    let spec = env.spec();
    assert_eq!((spec.obs_dim(), spec.max_episode_steps), (17, Some(1000)));
    assert_eq!(spec.action, Space::uniform_box(6, -1.0, 1.0));
    assert_eq!(episodes.len(), 2, "{episodes:?}");
    for episode in &episodes {
        assert_eq!((episode.length, episode.truncated), (1000, true));
        assert_cost_metrics(&env, episode);
    }
}

#[test]
fn safety_gymnasium_goal_task_reports_its_cost_through_the_bridge() {
    let Some(py) = safety_python() else { return };
    // Full speed ahead, turning slowly: the point robot crosses hazards (cost > 0). The
    // episode is cut to 200 steps with `max_episode_steps`, a kwarg of `safety_gymnasium.make`
    // (building a navigation task takes seconds: one env only).
    let kwargs = serde_json::json!({"max_episode_steps": 200});
    let (env, episodes) =
        compare_with_safety_gymnasium(&py, "SafetyPointGoal1-v0", 1, 200, &kwargs, |t, _| {
            vec![1.0, (t as f32 * 0.05).sin()]
        });
    let spec = env.spec();
    assert_eq!((spec.obs_dim(), spec.max_episode_steps), (60, Some(200)));
    assert_eq!(spec.action, Space::uniform_box(2, -1.0, 1.0));
    assert_eq!(episodes.len(), 1, "{episodes:?}");
    assert_cost_metrics(&env, &episodes[0]);
    assert!(
        episodes[0].returns[0] < 0.0,
        "the robot met no hazard: {episodes:?}"
    );
}

#[test]
fn worker_and_reward_unit_tests_pass_on_safety_gymnasiums_gymnasium() {
    // Safety-Gymnasium 1.0 pins gymnasium 0.28: the worker and the reward wrapper must run on it
    // too (the MetaDrive adapter's tests need MetaDrive's Python, not this one).
    let Some(py) = safety_python() else { return };
    let output = Command::new(&py)
        .args(["-m", "unittest", "test_worker", "test_reward"])
        .current_dir(format!("{PYTHON_DIR}/tests"))
        .stdin(Stdio::null())
        .output()
        .expect("run python -m unittest");
    let text = String::from_utf8_lossy(&output.stderr);
    assert!(output.status.success(), "Python unit tests failed:\n{text}");
}
