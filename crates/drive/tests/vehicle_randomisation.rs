//! Vehicle randomisation: off by default; when on, each episode drives its own car, drawn
//! reproducibly from the env's seed, and a saved mid-episode state keeps that car.

use std::sync::Arc;

use se_drive::{DriveConfig, DriveEnv, Scenario, VehicleParams, VehicleRandomisation};
use se_env::Env;

fn turns(cfg: &DriveConfig) -> DriveEnv {
    DriveEnv::new(Arc::new(Scenario::load("turns").unwrap()), cfg)
}

fn randomised() -> DriveConfig {
    DriveConfig {
        vehicle_randomisation: VehicleRandomisation {
            yaw_response: 0.5,
            yaw_gain: 0.1,
            lateral_limit: 0.2,
            scrub: 0.3,
            steer_delay_substeps: 1,
        },
        ..Default::default()
    }
}

/// The cars of `n` episodes after a reset with `seed`.
fn cars(env: &mut DriveEnv, seed: u64, n: usize) -> Vec<VehicleParams> {
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    env.reset(Some(seed), &mut obs);
    let mut out = vec![*env.vehicle()];
    for _ in 1..n {
        env.reset(None, &mut obs);
        out.push(*env.vehicle());
    }
    out
}

#[test]
fn off_by_default_every_episode_drives_the_fitted_car() {
    let mut env = turns(&DriveConfig::default());
    assert!(cars(&mut env, 1, 20)
        .iter()
        .all(|c| *c == VehicleParams::METADRIVE));
}

#[test]
fn each_episode_draws_its_car_from_the_seed() {
    let mut env = turns(&randomised());
    let a = cars(&mut env, 7, 20);
    let b = cars(&mut env, 7, 20);
    assert_eq!(a, b, "same seed, same cars");
    assert!(a.windows(2).all(|w| w[0] != w[1]), "a new car each episode");
    assert!(a.iter().all(|c| *c != VehicleParams::METADRIVE));
    assert_ne!(a, cars(&mut env, 8, 20));
}

#[test]
fn the_car_changes_the_drive_and_a_saved_state_keeps_it() {
    let mut env = turns(&randomised());
    let mut fitted = turns(&DriveConfig::default());
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    let mut reward = vec![0.0; 2];
    env.reset(Some(5), &mut obs);
    fitted.reset(Some(5), &mut obs);
    let action = [0.3, 1.0];
    for _ in 0..10 {
        env.step(&action, &mut obs, &mut reward);
        fitted.step(&action, &mut obs, &mut reward);
    }
    assert!(
        (env.state().heading - fitted.state().heading).abs() > 1e-3,
        "another car turns differently"
    );
    let saved = env.save_state().unwrap();
    let car = *env.vehicle();
    let mut other = turns(&randomised());
    other.reset(Some(99), &mut obs);
    other.load_state(&saved).unwrap();
    assert_eq!(*other.vehicle(), car);
    let (mut o1, mut o2) = (obs.clone(), obs.clone());
    env.step(&action, &mut o1, &mut reward);
    other.step(&action, &mut o2, &mut reward);
    assert_eq!(env.state(), other.state());
}
