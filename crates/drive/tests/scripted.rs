//! The scripted driver finishes both built-in tracks without a crash or leaving the road.

use std::sync::Arc;

use se_drive::scripted::ScriptedDriver;
use se_drive::{DriveConfig, DriveEnv, Scenario};
use se_env::Env;

/// Runs one scripted episode; returns (steps, metrics).
fn drive(name: &str) -> (usize, Vec<f64>) {
    let scenario = Arc::new(Scenario::builtin(name).unwrap());
    let mut env = DriveEnv::new(scenario.clone(), &DriveConfig::default());
    let mut driver = ScriptedDriver::new(&scenario);
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    let mut reward = vec![0.0; 2];
    env.reset(Some(0), &mut obs);
    let mut steps = 0;
    loop {
        let a = driver.act(&env);
        let status = env.step(&a, &mut obs, &mut reward);
        steps += 1;
        assert!(
            obs.iter().all(|v| (0.0..=1.0).contains(v)),
            "observation out of [0, 1]"
        );
        if status.done() {
            break;
        }
    }
    let mut m = vec![0.0; env.spec().metrics.len()];
    env.episode_metrics(&mut m);
    (steps, m)
}

#[test]
fn scripted_driver_finishes_both_tracks() {
    for name in Scenario::builtin_names() {
        let (steps, m) = drive(name);
        eprintln!("{name}: {steps} steps, metrics {m:?}");
        assert_eq!(m[0], 1.0, "{name}: crash or out of road: {m:?}");
        assert_eq!(m[3], 1.0, "{name}: goal not reached: {m:?}");
        assert!(m[4] < 1100.0);
    }
}

#[test]
fn scripted_driver_copes_with_spawn_jitter() {
    use se_drive::scripted::drive_episode;
    use se_drive::Jitter;
    let cfg = DriveConfig {
        jitter: Jitter {
            position_m: 0.5,
            heading_rad: 0.05,
            speed_kmh: 5.0,
        },
        ..Default::default()
    };
    for name in Scenario::builtin_names() {
        let scenario = Arc::new(Scenario::builtin(name).unwrap());
        for seed in 0..4 {
            let (_, m) = drive_episode(&scenario, &cfg, seed);
            assert_eq!((m[0], m[3]), (1.0, 1.0), "{name} seed {seed}: {m:?}");
        }
    }
}
