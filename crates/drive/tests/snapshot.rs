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
