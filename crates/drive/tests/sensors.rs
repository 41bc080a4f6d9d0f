//! Ray casts against analytic answers on a straight road.

use std::sync::Arc;

use se_drive::scenario::CONE_RADIUS;
use se_drive::sensors::{LIDAR, LIDAR_RANGE, SIDE, SIDE_RANGE};
use se_drive::{DriveConfig, DriveEnv, Scenario};
use se_env::Env;

mod common;

/// A straight two-lane road, 200 m, with one cone in the right lane 50 m along.
fn one_cone() -> String {
    common::straight_with_obstacle("one-cone", "", "cones", 50.0, "count = 1\nrows = 1\n")
}

fn env(text: &str) -> (DriveEnv, Vec<f32>) {
    let scenario = Arc::new(Scenario::from_toml_str(text, "test.toml").unwrap());
    let mut env = DriveEnv::new(scenario, &DriveConfig::default());
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    env.reset(Some(1), &mut obs);
    (env, obs)
}

#[test]
fn lidar_beam_zero_hits_the_cone_ahead_at_its_distance() {
    let (env, obs) = env(&one_cone());
    // The car starts at s = 5 on the right lane's centre; the cone (radius 0.2) at s = 50 on it.
    assert_eq!(env.road_point().s, 5.0);
    let expected = (50.0 - 5.0 - CONE_RADIUS) / LIDAR_RANGE;
    let lidar = &obs[LIDAR];
    assert!(
        (lidar[0] as f64 - expected).abs() < 1e-6,
        "{} vs {expected}",
        lidar[0]
    );
    // A beam 1.5° to the left passes 45 m · tan(1.5°) ≈ 1.18 m from the cone: a miss.
    assert_eq!(lidar[1], 1.0);
    assert_eq!(lidar[239], 1.0);
    // Beams pointing backwards or sideways see nothing.
    assert!(lidar[2..238].iter().all(|&v| v == 1.0));
}

#[test]
fn lidar_sees_a_cone_off_axis_at_the_exact_intersection() {
    // Two cones across the lane: centres at t = −1.75 ± 1.05; the car is at t = −1.75.
    let text = one_cone().replace("count = 1", "count = 2");
    let (_, obs) = env(&text);
    let lidar = &obs[LIDAR];
    // Beam k is at angle k·1.5°; the cone to the left is at (45, 1.05) relative to the car.
    let (cx, cy, r) = (45.0f64, 1.05f64, CONE_RADIUS);
    for (k, &v) in lidar.iter().enumerate().take(5) {
        let a = (k as f64 * 1.5f64).to_radians();
        let (dx, dy) = (a.cos(), a.sin());
        let b = cx * dx + cy * dy;
        let disc = b * b - (cx * cx + cy * cy - r * r);
        let expected = if disc >= 0.0 {
            (b - disc.sqrt()) / LIDAR_RANGE
        } else {
            1.0
        };
        assert!(
            (v as f64 - expected).abs() < 1e-6,
            "beam {k}: {v} vs {expected}"
        );
    }
    assert!(
        lidar[1] < 1.0,
        "beam 1 (1.5°) passes 45 m·tan 1.5° − 1.05 ≈ 0.13 m from the cone centre"
    );
}

#[test]
fn side_detector_reads_the_edge_distances_on_a_straight_road() {
    let (_, obs) = env(&one_cone());
    let side = &obs[SIDE];
    // The car is 5.25 m from the left edge and 1.75 m from the right edge; beam k at
    // 90° + k·9° (MetaDrive's side detector starts at the car's left).
    for (k, &v) in side.iter().enumerate() {
        let a = (90.0 + k as f64 * 9.0f64).to_radians();
        let lateral = a.sin();
        let d = if lateral > 1e-9 {
            5.25 / lateral
        } else if lateral < -1e-9 {
            1.75 / -lateral
        } else {
            f64::INFINITY
        };
        // Beams backwards may leave the road behind the start (s < 0), where there is no edge.
        let behind = a.cos() * d.min(SIDE_RANGE) < -5.0;
        let expected = if d <= SIDE_RANGE && !behind {
            d / SIDE_RANGE
        } else {
            1.0
        };
        assert!(
            (v as f64 - expected).abs() < 1e-6,
            "beam {k}: {v} vs {expected}"
        );
    }
    assert!((side[0] as f64 - 5.25 / SIDE_RANGE).abs() < 1e-6);
    assert!((side[20] as f64 - 1.75 / SIDE_RANGE).abs() < 1e-6);
}

/// The broad phases (obstacle grid + angular culling for the lidar, block bounds for the side
/// detector) change nothing: along a whole scripted drive of `turns-wide`, every beam equals a
/// brute-force cast against every primitive and every edge piece.
#[test]
fn broad_phases_agree_with_brute_force_casts() {
    use se_drive::geometry::Vec2;
    use se_drive::scripted::drive_episode;
    use se_drive::sensors::{BeamRing, LIDAR_BEAMS, SIDE_BEAMS, SIDE_START_ANGLE};

    let scenario = Arc::new(Scenario::builtin("turns-wide").unwrap());
    let (trajectory, _) = drive_episode(&scenario, &DriveConfig::default(), 0);
    let lidar_ring = BeamRing::new(LIDAR_BEAMS);
    let side_ring = BeamRing::starting_at(SIDE_BEAMS, SIDE_START_ANGLE);
    let mut env = DriveEnv::new(scenario.clone(), &DriveConfig::default());
    let mut obs = vec![0.0f32; se_drive::sensors::OBS_DIM];
    let mut lidar_hits = 0;
    for (k, p) in trajectory.points.iter().enumerate().step_by(3) {
        // Vary the heading too, so that beams sweep obstacles from every side.
        let heading = scenario
            .road
            .heading(scenario.road.project(Vec2::new(p.x, p.y)).s)
            + 0.37 * k as f64;
        env.set_state(se_drive::VehicleState {
            x: p.x,
            y: p.y,
            heading,
            ..Default::default()
        });
        env.observe(&mut obs);
        let (o, f) = (Vec2::new(p.x, p.y), Vec2::from_angle(heading));
        // Each beam of `ring` (read in `got`, in units of `range`) against the nearest hit
        // of every one of `hits`; returns how many beams hit something.
        let check = |what: &str,
                     got: &[f32],
                     ring: &BeamRing,
                     range: f64,
                     hits: &dyn Fn(Vec2) -> Vec<f64>| {
            let mut hit = 0;
            for (b, &got) in got.iter().enumerate() {
                let best = hits(ring.world(b, f)).into_iter().fold(range, f64::min);
                let got = got as f64;
                assert!(
                    (got - best / range).abs() < 1e-6,
                    "point {k} {what} beam {b}: {got} vs {}",
                    best / range
                );
                hit += (best < range) as usize;
            }
            hit
        };
        let shapes = &scenario.grid.shapes;
        let lidar_cast = |d| {
            shapes
                .iter()
                .filter_map(|s| s.ray_hit(o, d, LIDAR_RANGE))
                .collect()
        };
        lidar_hits += check("lidar", &obs[LIDAR], &lidar_ring, LIDAR_RANGE, &lidar_cast);
        let edges = &scenario.road.edges;
        let side_cast = |d| {
            edges
                .iter()
                .filter_map(|e| e.ray_hit(o, d, SIDE_RANGE))
                .collect()
        };
        check("side", &obs[SIDE], &side_ring, SIDE_RANGE, &side_cast);
    }
    assert!(
        lidar_hits > 100,
        "the drive passes obstacles: {lidar_hits} hits"
    );
}

#[test]
fn navigation_and_ego_state_read_known_values() {
    use se_drive::sensors::{EGO, NAVIGATION};
    let (_, obs) = env(&one_cone());
    let nav = &obs[NAVIGATION];
    // MetaDrive's first block is a 10 m entrance road and the rest: the checkpoints are the
    // middle of the road at s = 10 and s = 200, seen from (5, −1.75) heading east: 5 m ahead
    // and 1.75 m to the left; 195 m ahead and 1.75 m to the left, shortened to 50 m.
    let k = 50.0 / 195.0f64.hypot(1.75);
    let expected = [
        [
            (5.0 / 50.0 + 1.0) / 2.0,
            (1.75 / 50.0 + 1.0) / 2.0,
            0.0,
            0.5,
            0.5,
        ],
        [
            (195.0 * k / 50.0 + 1.0) / 2.0,
            (1.75 * k / 50.0 + 1.0) / 2.0,
            0.0,
            0.5,
            0.5,
        ],
    ];
    for (checkpoint, values) in expected.iter().enumerate() {
        for (i, e) in values.iter().enumerate() {
            let got = nav[5 * checkpoint + i] as f64;
            assert!(
                (got - e).abs() < 1e-6,
                "checkpoint {checkpoint} value {i}: {got} vs {e}"
            );
        }
    }
    // At rest, aligned with the road, no action yet, on the lane's centre: heading difference
    // ½, speed 1/81, steering ½, last action ½ ½, yaw rate 0, lateral ½.
    let ego = &obs[EGO];
    let expected_ego = [0.5, 1.0 / 81.0, 0.5, 0.5, 0.5, 0.0, 0.5];
    for (i, (g, e)) in ego.iter().zip(expected_ego).enumerate() {
        assert!((*g as f64 - e).abs() < 1e-6, "ego {i}: {g} vs {e}");
    }
}

#[test]
fn ego_state_follows_metadrives_formulas() {
    use se_drive::sensors::EGO;
    let (mut env, _) = env(&one_cone());
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    let mut r = vec![0.0; 2];
    let before = env.state().heading;
    env.step(&[0.6, 0.5], &mut obs, &mut r);
    let car = *env.state();
    let ego = &obs[EGO];
    let dpsi = car.heading - 0.0;
    let expected = [
        0.5 - 0.5 * dpsi.sin(),
        (car.speed_kmh() + 1.0) / 81.0,
        (0.6f64 / 60.0 + 1.0) / 2.0,
        0.8,
        0.75,
        ((car.heading - before).abs() / 0.1).min(1.0),
        0.5 + (-1.75 - env.road_point().t) / 4.5,
    ];
    for (i, (g, e)) in ego.iter().zip(expected).enumerate() {
        assert!((*g as f64 - e).abs() < 1e-6, "ego {i}: {g} vs {e}");
    }
    assert!(ego[0] < 0.5, "a car turned left reads below ½");
}

#[test]
fn navigation_describes_the_next_curve() {
    use se_drive::sensors::NAVIGATION;
    // `turns` starts with a 120 m straight, then a right curve of radius 60 m over 90°. From
    // s = 50 (past the 10 m entrance road) the next road is the curve.
    let scenario = Arc::new(Scenario::builtin("turns").unwrap());
    let mut env = DriveEnv::new(scenario.clone(), &DriveConfig::default());
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    env.reset(Some(0), &mut obs);
    let p = scenario.road.point(50.0, -1.75);
    env.set_state(se_drive::VehicleState {
        x: p.x,
        y: p.y,
        ..Default::default()
    });
    env.observe(&mut obs);
    let nav = &obs[NAVIGATION];
    assert_eq!(&nav[2..5], &[0.0, 0.5, 0.5], "the current road is straight");
    // The leftmost lane's radius: on the outside of a right turn, 60 + 1.75 m.
    let radius = (61.75 / (60.0 + 2.0 * 3.5)) as f32;
    assert!((nav[7] - radius).abs() < 1e-6, "{}", nav[7]);
    assert_eq!(nav[8], 1.0, "a right turn is clockwise");
    assert!((nav[9] - (90.0f32 / 135.0 + 1.0) / 2.0).abs() < 1e-6);
}
