//! A saved environment state restores the episode exactly (what exact `--resume` relies on).

use std::sync::Arc;

use se_drive::{DriveConfig, DriveEnv, Scenario};
use se_env::Env;

fn actions(k: usize) -> [f32; 2] {
    [
        ((k * 37) % 11) as f32 / 10.0 - 0.5,
        ((k * 13) % 7) as f32 / 6.0,
    ]
}

#[test]
fn restored_state_continues_bit_for_bit() {
    let scenario = Arc::new(Scenario::builtin("turns").unwrap());
    let cfg = DriveConfig {
        jitter: se_drive::Jitter {
            position_m: 0.5,
            heading_rad: 0.05,
            speed_kmh: 3.0,
        },
        ..Default::default()
    };
    let mut env = DriveEnv::new(scenario.clone(), &cfg);
    let (mut obs, mut rew) = (vec![0.0f32; se_drive::sensors::OBS_DIM], vec![0.0f32; 2]);
    env.reset(Some(11), &mut obs);
    for k in 0..40 {
        env.step(&actions(k), &mut obs, &mut rew);
    }
    let saved = env.save_state().expect("drive envs save their state");
    let mut copy = DriveEnv::new(scenario, &cfg);
    let mut obs2 = vec![0.0f32; se_drive::sensors::OBS_DIM];
    copy.reset(Some(999), &mut obs2);
    copy.load_state(&saved).unwrap();
    let (mut m1, mut m2) = (
        vec![0.0; env.spec().metrics.len()],
        vec![0.0; env.spec().metrics.len()],
    );
    for k in 40..400 {
        let (mut r1, mut r2) = (vec![0.0f32; 2], vec![0.0f32; 2]);
        let s1 = env.step(&actions(k), &mut obs, &mut r1);
        let s2 = copy.step(&actions(k), &mut obs2, &mut r2);
        assert_eq!((s1, &obs, &r1), (s2, &obs2, &r2), "diverged at step {k}");
        if s1.done() {
            env.episode_metrics(&mut m1);
            copy.episode_metrics(&mut m2);
            assert_eq!(
                m1.iter().map(|x| x.to_bits()).collect::<Vec<_>>(),
                m2.iter().map(|x| x.to_bits()).collect::<Vec<_>>()
            );
            env.reset(None, &mut obs);
            copy.reset(None, &mut obs2);
            assert_eq!(
                obs, obs2,
                "the generator continues identically after a reset"
            );
        }
    }
    assert!(copy.load_state(&saved[..saved.len() - 3]).is_err());
}

/// The config of the run whose checkpoint `fixtures/snapshot-b29c289.json` comes from.
fn fixture_config() -> DriveConfig {
    toml::from_str(
        "soft_terms = \"penalty\"\n\
         jitter = { speed_kmh = 3.0 }\n\
         vehicle_randomisation = { yaw_gain = 0.2 }",
    )
    .unwrap()
}

/// A snapshot written by the `safe-embed` binary of commit b29c289 (one env of a checkpoint's
/// `env.bin`, `fixtures/README.md`) loads, and saving it again writes the same bytes: the
/// format is unchanged and every field is read back into its place.
#[test]
fn snapshot_of_b29c289_loads_and_saves_to_the_same_bytes() {
    let saved = include_bytes!("fixtures/snapshot-b29c289.json");
    let scenario = Arc::new(Scenario::builtin("turns").unwrap());
    let mut env = DriveEnv::new(scenario, &fixture_config());
    let mut obs = vec![0.0f32; se_drive::sensors::OBS_DIM];
    env.reset(Some(5), &mut obs);
    env.load_state(saved).unwrap();
    assert_eq!(env.steps(), 373);
    assert_eq!(env.vehicle().yaw_gain, 0.9394806115150703);
    assert_eq!(env.save_state().unwrap(), saved.to_vec());
}

/// A snapshot from before the episode's car constants were saved drives the fitted car.
#[test]
fn snapshot_without_vehicle_drives_the_fitted_car() {
    let mut saved: serde_json::Value =
        serde_json::from_slice(include_bytes!("fixtures/snapshot-b29c289.json")).unwrap();
    saved.as_object_mut().unwrap().remove("vehicle");
    let scenario = Arc::new(Scenario::builtin("turns").unwrap());
    let mut env = DriveEnv::new(scenario, &fixture_config());
    env.load_state(&serde_json::to_vec(&saved).unwrap())
        .unwrap();
    assert_eq!(*env.vehicle(), se_drive::VehicleParams::METADRIVE);
    assert_eq!(env.steps(), 373);
}
