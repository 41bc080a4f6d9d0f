//! Exploring starts: off by default, and when on, episodes start anywhere on the track with
//! free road ahead.

use std::sync::Arc;

use se_drive::{DriveConfig, DriveEnv, ExploringStarts, Scenario};
use se_env::Env;

/// Resets `env` `n` times and returns the car's `(s, lateral t, speed km/h)` after each.
fn starts(env: &mut DriveEnv, n: usize) -> Vec<(f64, f64, f64)> {
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    env.reset(Some(3), &mut obs);
    (0..n)
        .map(|_| {
            env.reset(None, &mut obs);
            let rp = env.road_point();
            (rp.s, rp.t, env.state().speed_kmh())
        })
        .collect()
}

fn turns(cfg: &DriveConfig) -> DriveEnv {
    DriveEnv::new(Arc::new(Scenario::load("turns").unwrap()), cfg)
}

#[test]
fn off_by_default_every_episode_starts_at_the_spawn() {
    let mut env = turns(&DriveConfig::default());
    let spawn = env.scenario().spawn;
    for (s, _, v) in starts(&mut env, 50) {
        assert!((s - spawn.s).abs() < 1e-9);
        assert_eq!(v, spawn.speed_kmh);
    }
}

#[test]
fn all_episodes_start_along_the_track_in_any_lane_with_free_road_ahead() {
    let cfg = DriveConfig {
        exploring_starts: ExploringStarts {
            fraction: 1.0,
            max_speed_kmh: 30.0,
            lateral_m: 2.0,
            heading_rad: 0.2,
        },
        ..Default::default()
    };
    let mut env = turns(&cfg);
    let road = env.scenario().road.clone();
    let obstacles = env.scenario().obstacles.clone();
    let all = starts(&mut env, 400);
    let (s_lo, s_hi) = (
        env.scenario().spawn.s,
        road.length - ExploringStarts::GOAL_MARGIN_M,
    );
    let mut lanes = [0usize; 2];
    for &(s, t, v) in &all {
        assert!(s >= s_lo - 1e-6 && s <= s_hi + 1e-6, "s = {s}");
        assert!((0.0..=30.0 + 1e-9).contains(&v), "speed {v}");
        let lane = road.lane_at(t);
        lanes[lane] += 1;
        // The whole car is on the carriageway (half the road minus half the car).
        assert!(
            t.abs() <= road.lane_width - 1.852 / 2.0 - 0.2 + 1e-6,
            "t = {t}"
        );
        // Never starts right behind (or on) an obstacle in its own lane.
        for o in &obstacles {
            if o.lane == lane {
                let gap = o.s_min - (s + 2.26);
                assert!(
                    gap > ExploringStarts::clearance_m(v) - 0.5 || s - 2.26 > o.s_max,
                    "start s={s} lane {lane} v={v} is {gap} m behind an obstacle"
                );
            }
        }
    }
    // Uniform over the track: both halves and both lanes are visited.
    let mid = (s_lo + s_hi) / 2.0;
    assert!(all.iter().filter(|a| a.0 < mid).count() > 100);
    assert!(all.iter().filter(|a| a.0 >= mid).count() > 100);
    assert!(lanes[0] > 100 && lanes[1] > 100, "lanes {lanes:?}");
    // Lateral offsets: some starts are off the lane centres (half-done lane changes).
    let off_centre = all
        .iter()
        .filter(|a| (a.1 - road.lane_centre(road.lane_at(a.1))).abs() > 0.5)
        .count();
    assert!(off_centre > 100, "{off_centre} of 400 off the lane centres");
}

#[test]
fn a_fraction_of_episodes_start_at_the_spawn() {
    let cfg = DriveConfig {
        exploring_starts: ExploringStarts {
            fraction: 0.5,
            ..Default::default()
        },
        ..Default::default()
    };
    let mut env = turns(&cfg);
    let spawn_s = env.scenario().spawn.s;
    let all = starts(&mut env, 400);
    let at_spawn = all.iter().filter(|a| (a.0 - spawn_s).abs() < 1e-9).count();
    // Binomial(400, 0.5): 200 ± 10 (one std); the bounds are 5 std wide.
    assert!(
        (150..=250).contains(&at_spawn),
        "{at_spawn} of 400 at the spawn"
    );
    assert!(all.iter().all(|a| a.2 == 0.0));
}
