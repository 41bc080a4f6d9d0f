//! Parity with MetaDrive 0.4.3 on both built-in tracks: the map (road edges, lane centres,
//! checkpoints, spawn, obstacle footprints) at sampled points, and the observation and the
//! car's state along the scripted driver's first 200 steps and 50 random actions.
//!
//! Runs MetaDrive through `$SAFE_EMBED_PYTHON` (a venv with `metadrive-simulator==0.4.3`);
//! without one each test prints "skipped: …" and passes.

use std::sync::Arc;

use se_drive::obstacles::Shape;
use se_drive::parity::{self, MdMap, MetaDrive, GROUPS};
use se_drive::sensors::Route;
use se_drive::Scenario;

fn metadrive(test: &str) -> Option<MetaDrive> {
    match MetaDrive::from_env() {
        Ok(md) => Some(md),
        Err(why) => {
            eprintln!("skipped: {test} ({why})");
            None
        }
    }
}

fn scenario(name: &str) -> Arc<Scenario> {
    Arc::new(Scenario::load(name).unwrap())
}

/// Checks MetaDrive's map of `name` against the native road, at every sampled point.
fn check_map(name: &str, map: &MdMap) {
    let sc = scenario(name);
    let road = &sc.road;
    let dy = parity::metadrive_y_offset(&sc);
    let native = |p: [f64; 2]| se_drive::geometry::Vec2::new(p[0], p[1] - dy);
    let close = |a: f64, b: f64, tol: f64, what: &str| {
        assert!(
            (a - b).abs() <= tol,
            "{name}: {what}: native {b}, MetaDrive {a}"
        );
    };
    // Spawn.
    let (p, _, heading) = sc.spawn_pose(0.0, 0.0, 0.0);
    let spawn = native([map.spawn.x, map.spawn.y]);
    close(spawn.x, p.x, 1e-3, "spawn x");
    close(spawn.y, p.y, 1e-3, "spawn y");
    close(map.spawn.heading, heading, 1e-3, "spawn heading");
    // Lane centres and the carriageway's outer edges.
    assert_eq!(map.roads[0].lanes.len(), road.lanes);
    let half = road.half_width();
    let mut samples = 0;
    for r in &map.roads {
        for (i, lane) in r.lanes.iter().enumerate() {
            close(lane.width, road.lane_width, 1e-9, "lane width");
            for q in &lane.centre_line {
                let rp = road.project(native(*q));
                close(
                    rp.t,
                    road.lane_centre(i),
                    0.02,
                    &format!("lane {i} centre ({q:?})"),
                );
                samples += 1;
            }
            if i == 0 {
                for q in &lane.left_edge {
                    close(road.project(native(*q)).t, half, 0.02, "left edge");
                }
            }
            if i + 1 == road.lanes {
                for q in &lane.right_edge {
                    close(road.project(native(*q)).t, -half, 0.02, "right edge");
                }
            }
        }
    }
    assert!(samples >= 9 * road.lanes * map.roads.len());
    // Checkpoints: the ends of MetaDrive's roads, on the middle of the carriageway.
    let route = Route::new(road);
    assert_eq!(route.roads.len(), map.roads.len(), "{name}: roads");
    for (r, md) in route.roads.iter().zip(&map.roads) {
        let lanes = &md.lanes;
        let (a, b) = (lanes[0].end, lanes[lanes.len() - 1].end);
        let mid = native([(a[0] + b[0]) / 2.0, (a[1] + b[1]) / 2.0]);
        close(mid.x, r.checkpoint.x, 0.01, "checkpoint x");
        close(mid.y, r.checkpoint.y, 0.01, "checkpoint y");
        let radius = lanes[0].radius.unwrap_or(0.0);
        let scale = se_drive::sensors::MAX_CURVE_RADIUS + road.lanes as f64 * road.lane_width;
        close(
            (radius / scale).min(1.0),
            r.shape[0] as f64,
            1e-6,
            "leftmost lane radius",
        );
    }
    // Obstacles: every MetaDrive obstacle is a native primitive of the same place and size.
    let shapes = &sc.grid.shapes;
    assert_eq!(
        map.obstacles.len(),
        shapes.len(),
        "{name}: obstacle primitives"
    );
    for o in &map.obstacles {
        let c = native([o.x, o.y]);
        let shape = shapes
            .iter()
            .min_by(|a, b| (a.centre() - c).norm().total_cmp(&(b.centre() - c).norm()))
            .unwrap();
        assert!(
            (shape.centre() - c).norm() < 0.01,
            "{name}: {} at {c:?}",
            o.kind
        );
        match *shape {
            Shape::Circle { radius, .. } => close(o.radius.unwrap(), radius, 1e-6, "cone radius"),
            Shape::Rect {
                axis,
                half_length,
                half_width,
                ..
            } => {
                close(o.along.unwrap(), 2.0 * half_length, 1e-6, "length along");
                close(o.across.unwrap(), 2.0 * half_width, 1e-6, "width across");
                let h = axis.y.atan2(axis.x);
                let dh = se_drive::geometry::wrap_angle(o.heading - h);
                close(dh, 0.0, 1e-3, "heading");
            }
        }
    }
}

#[test]
fn map_and_scripted_driver_agree_with_metadrive() {
    let Some(md) = metadrive("map_and_scripted_driver_agree_with_metadrive") else {
        return;
    };
    for name in ["turns", "turns-wide"] {
        let sc = scenario(name);
        let actions = parity::scripted_actions(&sc, 200);
        let native = parity::native_trace(&sc, &actions);
        let replay = md.replay(name, &actions, true).unwrap();
        check_map(name, replay.map.as_ref().expect("a map"));
        let c = parity::compare(name, &sc, &native, &replay.steps, 50);
        eprintln!("{c}");
        assert!(
            c.frames >= 190,
            "{name}: MetaDrive's episode ended early\n{c}"
        );
        for (g, (group, _)) in GROUPS.iter().enumerate() {
            assert!(c.group_mean(g) <= 0.02, "{name} scripted, {group}\n{c}");
        }
        let d = c.divergence_at(100).unwrap();
        assert!(
            d.position_m <= 1.0 && d.speed_kmh <= 2.0,
            "{name} at 10 s: {d:?}\n{c}"
        );
    }
}

#[test]
fn random_actions_agree_with_metadrive() {
    let Some(md) = metadrive("random_actions_agree_with_metadrive") else {
        return;
    };
    for name in ["turns", "turns-wide"] {
        let sc = scenario(name);
        let actions = parity::random_actions(0, 50);
        let native = parity::native_trace(&sc, &actions);
        let theirs = md.replay(name, &actions, false).unwrap().steps;
        let c = parity::compare(name, &sc, &native, &theirs, 25);
        eprintln!("{c}");
        assert_eq!(c.frames, 51, "{name}: random actions ended an episode\n{c}");
        for (g, (group, _)) in GROUPS.iter().enumerate() {
            assert!(c.group_mean(g) <= 0.05, "{name} random, {group}\n{c}");
        }
    }
}

#[test]
fn drifting_off_the_road_ends_the_episode_on_the_same_step_as_metadrive() {
    let Some(md) =
        metadrive("drifting_off_the_road_ends_the_episode_on_the_same_step_as_metadrive")
    else {
        return;
    };
    // 40 steps at throttle ½ from the spawn, then coasting with a slight right steering until
    // the car leaves the road on the right: MetaDrive ends the episode when the body touches
    // the edge line, about 7 cm before a corner reaches the edge (before that was modelled
    // the native car left 2 and 4 steps later).
    let sc = scenario("turns");
    for steer in [-0.02, -0.005] {
        let actions: Vec<[f32; 2]> = (0..200)
            .map(|i| if i < 40 { [0.0, 0.5] } else { [steer, 0.0] })
            .collect();
        let native = parity::native_trace(&sc, &actions);
        let theirs = md.replay("turns", &actions, false).unwrap().steps;
        let (a, b) = (native.last().unwrap(), theirs.last().unwrap());
        assert!(
            a.out_of_road && b.out_of_road,
            "steer {steer}: both leave the road"
        );
        let (n, m) = (native.len() as i64, theirs.len() as i64);
        assert!(
            (n - m).abs() <= 1,
            "steer {steer}: native {n} frames, MetaDrive {m}"
        );
    }
}
