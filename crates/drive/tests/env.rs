//! Rewards, terminations and determinism of the driving env at hand-placed states.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_drive::rewards;
use se_drive::{DriveConfig, DriveEnv, Jitter, ObjectiveSet, Scenario, SoftTerms, VehicleState};
use se_env::{Env, Status};

mod common;

/// A broken-down car in the right lane 60 m along a straight road.
fn straight() -> String {
    common::straight_with_obstacle("straight", "", "vehicle", 60.0, "")
}

fn make(text: &str, cfg: DriveConfig) -> DriveEnv {
    let scenario = Arc::new(Scenario::from_toml_str(text, "test.toml").unwrap());
    let mut env = DriveEnv::new(scenario, &cfg);
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    env.reset(Some(0), &mut obs);
    env
}

/// [`straight`] with two objectives and with three, each with its objective set.
fn straight_under_each_objective_set() -> impl Iterator<Item = (ObjectiveSet, DriveEnv)> {
    [ObjectiveSet::Two, ObjectiveSet::Three]
        .map(|objectives| {
            let cfg = DriveConfig {
                objectives,
                ..Default::default()
            };
            (objectives, make(&straight(), cfg))
        })
        .into_iter()
}

fn step(env: &mut DriveEnv, a: [f32; 2]) -> (Status, Vec<f32>) {
    let mut obs = vec![0.0; se_drive::sensors::OBS_DIM];
    let mut r = vec![0.0; env.spec().num_objectives()];
    let status = env.step(&a, &mut obs, &mut r);
    (status, r)
}

/// A car at road position (s, t), heading along the road, at `kmh`.
fn place(env: &mut DriveEnv, s: f64, t: f64, kmh: f64) {
    let p = env.scenario().road.point(s, t);
    env.set_state(VehicleState {
        x: p.x,
        y: p.y,
        heading: env.scenario().road.heading(s),
        speed: kmh / 3.6,
        ..Default::default()
    });
}

#[test]
fn reward_terms_match_the_papers_formulas() {
    assert!((rewards::min_speed(10.0) + 0.35).abs() < 1e-12);
    assert_eq!(rewards::min_speed(0.0), -0.7);
    assert_eq!(rewards::min_speed(25.0), 0.0);
    let scenario = Scenario::from_toml_str(&straight(), "t.toml").unwrap();
    let road = &scenario.road;
    let right = road.lane_centre(1);
    assert_eq!(rewards::keep_right(road, right), 0.5);
    assert_eq!(rewards::lane_centring(road, right), 0.125);
    assert_eq!(rewards::keep_right(road, road.lane_centre(0)), 0.0);
    assert_eq!(rewards::lane_centring(road, road.lane_centre(0)), 0.125);
    // Half-way to the lane edge: half the centring reward.
    assert!((rewards::lane_centring(road, right + 0.875) - 0.0625).abs() < 1e-12);
    assert!((rewards::speed(40.0) - 0.1).abs() < 1e-12);
    assert!((rewards::arrival(550, 1100) - 300.0 * (1.0 - 0.45)).abs() < 1e-12);
}

#[test]
fn a_step_at_the_right_lane_centre_at_10_kmh_earns_the_formula_values() {
    let mut env = make(&straight(), DriveConfig::default());
    let right = env.scenario().road.lane_centre(1);
    place(&mut env, 10.0, right, 10.0);
    let (status, r) = step(&mut env, [0.0, 0.0]);
    assert_eq!(status, Status::RUNNING);
    let rec = *env.last_record();
    // Straight ahead on a straight road: the lateral offset is unchanged.
    assert!(
        (rec.r_c - 0.125).abs() < 1e-9 && (rec.r_r - 0.5).abs() < 1e-9,
        "{rec:?}"
    );
    // Coasting for 0.1 s loses ~0.05 km/h to rolling resistance.
    assert!((rec.r_ms + 0.35).abs() < 0.005, "{rec:?}");
    let v = env.state().speed_kmh();
    assert!((rec.r_ms - rewards::min_speed(v)).abs() < 1e-12);
    assert!((r[0] as f64 - (rec.r_c + rec.r_r + rec.r_ms)).abs() < 1e-6);
    assert!((r[1] as f64 - (0.2 * v / 80.0 + rec.r_progress)).abs() < 1e-6);
    // Progress is 0.3 × metres travelled (about 0.28 m at 10 km/h).
    assert!((rec.r_progress - 0.3 * (env.road_point().s - 10.0)).abs() < 1e-9);
}

#[test]
fn a_crash_terminates_with_minus_2000_on_safety_and_on_hard() {
    for (objectives, mut env) in straight_under_each_objective_set() {
        let right = env.scenario().road.lane_centre(1);
        // 5 m behind the broken-down car's rear bumper at 30 km/h, no braking.
        place(&mut env, 60.0 - 4.515 - 5.0, right, 30.0);
        let mut last = None;
        for _ in 0..20 {
            let (status, r) = step(&mut env, [0.0, 0.0]);
            if status.done() {
                last = Some((status, r));
                break;
            }
        }
        let (status, r) = last.expect("the car must hit the obstacle");
        assert!(status.terminated && !status.truncated);
        assert!(env.last_record().crashed && !env.last_record().out_of_road);
        assert_eq!(r[0], -2000.0);
        if objectives == ObjectiveSet::Three {
            assert_eq!(r[1], 0.0, "no soft terms on the crash step");
        }
        let mut m = vec![0.0; env.spec().metrics.len()];
        env.episode_metrics(&mut m);
        assert_eq!((m[0], m[2], m[3]), (0.0, 1.0, 0.0));
        assert!(
            m[4].is_nan(),
            "steps_to_goal is NaN when the goal was not reached"
        );
    }
}

#[test]
fn with_metadrives_edge_contact_a_corner_within_7_cm_of_the_edge_is_out_of_road() {
    use se_drive::env::EDGE_CONTACT_M;
    use se_drive::vehicle::CAR_WIDTH;
    assert_eq!(EDGE_CONTACT_M, 0.07);
    let cases = [
        (0.0, [(0.02, false), (-0.01, true)]),
        (EDGE_CONTACT_M, [(0.075, false), (0.065, true)]),
    ];
    for (contact, gaps) in cases {
        for (gap, out) in gaps {
            let cfg = DriveConfig {
                edge_contact_m: contact,
                ..Default::default()
            };
            let mut env = make(&straight(), cfg);
            let edge = env.scenario().road.half_width();
            // Standing, straight, its right side `gap` inside the right edge.
            place(&mut env, 100.0, -(edge - CAR_WIDTH / 2.0 - gap), 0.0);
            let (status, _) = step(&mut env, [0.0, 0.0]);
            let what = format!("edge contact {contact}, gap {gap} m");
            assert_eq!(env.last_record().out_of_road, out, "{what}");
            assert_eq!(status.terminated, out, "{what}");
        }
    }
}

#[test]
fn leaving_the_road_terminates_with_minus_2000() {
    for (_, mut env) in straight_under_each_objective_set() {
        place(&mut env, 100.0, 0.0, 30.0);
        let mut steps = 0;
        let (status, r) = loop {
            steps += 1;
            let out = step(&mut env, [1.0, 0.0]);
            if out.0.done() || steps > 50 {
                break out;
            }
        };
        assert!(status.terminated, "hard left at 30 km/h leaves the road");
        assert!(env.last_record().out_of_road);
        assert_eq!(r[0], -2000.0);
        let mut m = vec![0.0; env.spec().metrics.len()];
        env.episode_metrics(&mut m);
        assert_eq!((m[0], m[1], m[2]), (0.0, 1.0, 0.0));
    }
}

#[test]
fn arrival_at_step_t_pays_300_times_one_minus_0_9_t_over_t_max() {
    let text = "lanes = 2\n[[block]]\ntype = \"straight\"\nlength = 40.0\n";
    for horizon in [None, Some(500)] {
        let mut env = make(
            text,
            DriveConfig {
                horizon,
                ..Default::default()
            },
        );
        let t_max = horizon.unwrap_or(1100) as f64;
        let mut t = 0;
        let (status, r) = loop {
            t += 1;
            let out = step(&mut env, [0.0, 1.0]);
            if out.0.done() {
                break out;
            }
        };
        assert!(status.terminated && env.last_record().goal);
        let expected = 300.0 * (1.0 - 0.9 * t as f64 / t_max);
        let rec = env.last_record();
        assert!(
            (rec.r_arrival - expected).abs() < 1e-9,
            "{} vs {expected}",
            rec.r_arrival
        );
        assert!((r[1] as f64 - (rec.r_speed + rec.r_progress + expected)).abs() < 1e-3);
        let mut m = vec![0.0; env.spec().metrics.len()];
        env.episode_metrics(&mut m);
        assert_eq!((m[0], m[3], m[4]), (1.0, 1.0, t as f64));
    }
}

#[test]
fn the_horizon_truncates_and_does_not_terminate() {
    let text = common::straight_with_obstacle("straight", "horizon = 7", "vehicle", 60.0, "");
    let mut env = make(&text, DriveConfig::default());
    for i in 1..=7 {
        let (status, _) = step(&mut env, [0.0, 0.0]);
        assert_eq!(status.truncated, i == 7);
        assert!(!status.terminated);
    }
    assert_eq!(env.spec().max_episode_steps, Some(7));
    let env = make(
        &straight(),
        DriveConfig {
            horizon: Some(3),
            ..Default::default()
        },
    );
    assert_eq!(env.horizon(), 3);
}

/// Runs `n` steps of seeded random actions; returns every observation and reward, resets included.
fn rollout(cfg: &DriveConfig, seed: u64, n: usize) -> (Vec<f32>, Vec<f32>) {
    let scenario = Arc::new(Scenario::builtin("turns").unwrap());
    let mut env = DriveEnv::new(scenario, cfg);
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let m = env.spec().num_objectives();
    let (mut obs, mut rew) = (vec![0.0; se_drive::sensors::OBS_DIM], vec![0.0; m]);
    let (mut all_obs, mut all_rew) = (vec![], vec![]);
    env.reset(Some(seed), &mut obs);
    all_obs.extend_from_slice(&obs);
    for _ in 0..n {
        let a = [rng.random_range(-0.3..0.3), rng.random_range(-0.2..1.0)];
        let status = env.step(&a, &mut obs, &mut rew);
        all_obs.extend_from_slice(&obs);
        all_rew.extend_from_slice(&rew);
        if status.done() {
            env.reset(None, &mut obs);
            all_obs.extend_from_slice(&obs);
        }
    }
    (all_obs, all_rew)
}

#[test]
fn same_actions_give_bit_identical_observations() {
    let cfg = DriveConfig {
        jitter: Jitter {
            position_m: 0.5,
            heading_rad: 0.05,
            speed_kmh: 3.0,
        },
        ..Default::default()
    };
    let (o1, r1) = rollout(&cfg, 7, 1500);
    let (o2, r2) = rollout(&cfg, 7, 1500);
    let bits = |v: &[f32]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&o1), bits(&o2));
    assert_eq!(bits(&r1), bits(&r2));
    // A different seed moves the jittered spawn.
    let (o3, _) = rollout(&cfg, 8, 10);
    assert_ne!(bits(&o1[..296]), bits(&o3[..296]));
}

#[test]
fn penalty_soft_terms_are_non_positive_and_shifted_by_the_constants() {
    let three = |soft_terms| DriveConfig {
        objectives: ObjectiveSet::Three,
        soft_terms,
        ..Default::default()
    };
    let (_, paper) = rollout(&three(SoftTerms::Paper), 3, 800);
    let (_, penalty) = rollout(&three(SoftTerms::Penalty), 3, 800);
    let mut compared = 0;
    for (p, q) in paper.chunks(3).zip(penalty.chunks(3)) {
        assert_eq!(p[0], q[0], "hard term is the same");
        assert_eq!(p[2], q[2], "task term is the same");
        assert!(q[1] <= 0.0, "penalty soft term {} > 0", q[1]);
        if p[0] == 0.0 {
            assert!((q[1] - (p[1] - 0.625)).abs() < 1e-5, "{} vs {}", q[1], p[1]);
            compared += 1;
        }
    }
    assert!(compared > 700);
}

#[test]
fn step_info_and_metrics_carry_each_value_under_its_name() {
    let mut env = make(&straight(), DriveConfig::default());
    let spec = env.spec().clone();
    assert_eq!(spec.name, "drive:straight");
    assert_eq!(spec.obs_dim(), 297);
    assert_eq!(spec.action_dim(), 2);
    assert_eq!(spec.objectives, ["safety", "task"]);
    for _ in 0..30 {
        step(&mut env, [0.05, 0.7]);
    }
    let mut info = vec![0.0; spec.step_info.len()];
    env.step_info(&mut info);
    let value = |names: &[String], values: &[f64], k: &str| {
        let i = names
            .iter()
            .position(|n| n == k)
            .unwrap_or_else(|| panic!("no `{k}`"));
        values[i]
    };
    let car = *env.state();
    let rp = env.road_point();
    for (k, expected) in [
        ("x", car.x),
        ("y", car.y),
        ("heading", car.heading),
        ("speed_kmh", car.speed_kmh()),
        ("s", rp.s),
        ("t", rp.t),
        ("step", 30.0),
        ("lane", env.lane() as f64),
        ("r_c", env.last_record().r_c),
        ("soft", env.last_record().soft),
        ("steer", 0.05f32 as f64),
        ("throttle", 0.7f32 as f64),
    ] {
        assert_eq!(value(&spec.step_info, &info, k), expected, "{k}");
    }
    let mut metrics = vec![0.0; spec.metrics.len()];
    env.episode_metrics(&mut metrics);
    let m = |k: &str| value(&spec.metrics, &metrics, k);
    assert_eq!(m("crash_free"), 1.0);
    assert_eq!(
        (m("crashed"), m("out_of_road"), m("goal_reached")),
        (0.0, 0.0, 0.0)
    );
    assert!(m("steps_to_goal").is_nan());
    assert!(
        (m("distance_m") - (rp.s - 5.0)).abs() < 1e-9,
        "{}",
        m("distance_m")
    );
    assert!(m("speed_kmh") > 0.0 && m("speed_kmh") < car.speed_kmh());
}

#[test]
fn drive_config_reads_from_toml_and_rejects_unknown_keys() {
    let cfg: DriveConfig = toml::from_str(
        "objectives = \"three\"\nsoft_terms = \"penalty\"\nhorizon = 900\n[jitter]\nposition_m = 0.5\n",
    )
    .unwrap();
    assert_eq!(cfg.objectives, ObjectiveSet::Three);
    assert_eq!(cfg.soft_terms, SoftTerms::Penalty);
    assert_eq!(cfg.horizon, Some(900));
    assert_eq!(cfg.jitter.position_m, 0.5);
    assert_eq!(cfg.jitter.speed_kmh, 0.0);
    assert_eq!(
        toml::from_str::<DriveConfig>("").unwrap(),
        DriveConfig::default()
    );
    assert!(toml::from_str::<DriveConfig>("objective = \"two\"").is_err());
    assert!(toml::from_str::<DriveConfig>("soft_terms = \"other\"").is_err());
}

#[test]
fn vector_env_results_do_not_depend_on_threads() {
    use se_env::{NativeVecEnv, VecEnv};
    let scenario = Arc::new(Scenario::builtin("turns-wide").unwrap());
    let run = |parallel: bool| {
        let envs: Vec<Box<dyn Env>> = (0..6)
            .map(|_| {
                Box::new(DriveEnv::new(scenario.clone(), &DriveConfig::default())) as Box<dyn Env>
            })
            .collect();
        let mut v = NativeVecEnv::new(envs, parallel);
        v.reset(11).unwrap();
        let mut rng = ChaCha8Rng::seed_from_u64(5);
        let mut trace = vec![];
        let mut episodes = vec![];
        for _ in 0..400 {
            let actions: Vec<f32> = (0..12)
                .map(|i| {
                    if i % 2 == 0 {
                        rng.random_range(-0.4..0.4)
                    } else {
                        rng.random_range(-0.2..1.0)
                    }
                })
                .collect();
            v.step(&actions).unwrap();
            trace.extend(v.observations().iter().map(|x| x.to_bits()));
            trace.extend(v.rewards().iter().map(|x| x.to_bits()));
        }
        v.drain_episodes(&mut episodes);
        (trace, episodes.len())
    };
    let (a, na) = run(false);
    let (b, nb) = run(true);
    assert!(na > 0, "random driving ends some episodes");
    assert_eq!(na, nb);
    assert!(a == b, "parallel and sequential stepping differ");
}
