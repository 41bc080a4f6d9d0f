//! A scripted driver: keeps to the rightmost free lane at a steady speed, changes lane around
//! obstacles and comes back to the right once they are passed.
//!
//! It reads privileged state (the car's road coordinates and the scenario's obstacle list), so
//! it is a baseline and a test that a track can be finished, not a policy to compare with
//! learnt ones on equal terms.
//!
//! * Lane choice: a lane is *blocked* by an obstacle whose lateral footprint comes within
//!   `CAR_WIDTH/2 + 0.5 m` of the lane's centre, from `lookahead` metres before the obstacle
//!   until the car's centre is `CAR_LENGTH/2 + 4 m` past it. The driver takes the rightmost
//!   unblocked lane, or, if every lane is blocked somewhere ahead, the one blocked farthest
//!   away.
//! * Steering: pure pursuit of the point `L_d = 5 m + 0.9 s · v` ahead on the target lane's
//!   centre line, `δ = atan(2·L·sin α / L_d)`.
//! * Speed: proportional control of throttle towards `target_kmh` (30 km/h by default).

use crate::env::DriveEnv;
use crate::geometry::Vec2;
use crate::scenario::Scenario;
use crate::vehicle::{CAR_LENGTH, CAR_WIDTH, MAX_STEER, WHEELBASE};

/// An obstacle's footprint in road coordinates: `(s_min, s_max, t_min, t_max)`.
type Footprint = (f64, f64, f64, f64);

/// The scripted driver; one per episode (it keeps no state that matters across episodes).
#[derive(Clone, Debug)]
pub struct ScriptedDriver {
    footprints: Vec<Footprint>,
    /// Cruising speed (km/h).
    pub target_kmh: f64,
    /// How far ahead an obstacle makes the driver leave its lane (m).
    pub lookahead_m: f64,
}

impl ScriptedDriver {
    pub fn new(scenario: &Scenario) -> Self {
        ScriptedDriver {
            footprints: scenario
                .obstacles
                .iter()
                .map(|o| (o.s_min, o.s_max, o.t_min, o.t_max))
                .collect(),
            target_kmh: 30.0,
            lookahead_m: 40.0,
        }
    }

    /// Distance ahead of `s` to the first obstacle blocking lane centre `c`, if any within reach.
    fn first_blocker(&self, s: f64, c: f64) -> Option<f64> {
        let reach = CAR_WIDTH / 2.0 + 0.5;
        self.footprints
            .iter()
            .filter(|f| f.2 < c + reach && f.3 > c - reach)
            .filter(|f| f.1 + CAR_LENGTH / 2.0 + 4.0 > s && f.0 - self.lookahead_m < s)
            .map(|f| (f.0 - s).max(0.0))
            .min_by(f64::total_cmp)
    }

    /// The lane the driver wants to be in at road position `s`.
    pub fn target_lane(&self, scenario: &Scenario, s: f64) -> usize {
        let road = &scenario.road;
        let mut best = (road.lanes - 1, f64::MIN);
        for lane in (0..road.lanes).rev() {
            match self.first_blocker(s, road.lane_centre(lane)) {
                None => return lane,
                Some(d) if d > best.1 => best = (lane, d),
                Some(_) => {}
            }
        }
        best.0
    }

    /// `[steer, throttle]` for the env's current state.
    pub fn act(&mut self, env: &DriveEnv) -> [f32; 2] {
        let scenario = env.scenario();
        let road = &scenario.road;
        let car = env.state();
        let rp = env.road_point();
        let lane = self.target_lane(scenario, rp.s);
        let lookahead = 5.0 + 0.9 * car.speed;
        let goal = road.point(rp.s + lookahead, road.lane_centre(lane));
        let rel = goal - car.position();
        let f = car.forward();
        let local = Vec2::new(rel.dot(f), rel.dot(f.perp()));
        let alpha = local.y.atan2(local.x);
        let delta = (2.0 * WHEELBASE * alpha.sin() / local.norm().max(1.0)).atan();
        let steer = (delta / MAX_STEER).clamp(-1.0, 1.0);
        let speed_error = self.target_kmh / 3.6 - car.speed;
        let throttle = (0.6 * speed_error).clamp(-1.0, 1.0);
        [steer as f32, throttle as f32]
    }
}

/// Drives one episode of `scenario` with the scripted driver from `reset(Some(seed))`;
/// returns the trajectory (one point per step) and the episode metrics (in
/// `spec().metrics` order).
pub fn drive_episode(
    scenario: &std::sync::Arc<Scenario>,
    cfg: &crate::DriveConfig,
    seed: u64,
) -> (crate::render::Trajectory, Vec<f64>) {
    use se_env::Env;
    let mut env = DriveEnv::new(scenario.clone(), cfg);
    let mut driver = ScriptedDriver::new(scenario);
    let mut obs = vec![0.0; env.spec().obs_dim()];
    let mut reward = vec![0.0; env.spec().num_objectives()];
    env.reset(Some(seed), &mut obs);
    let mut points = Vec::with_capacity(env.horizon());
    loop {
        let action = driver.act(&env);
        let status = env.step(&action, &mut obs, &mut reward);
        let (car, rec) = (env.state(), env.last_record());
        points.push(crate::render::TrajectoryPoint {
            x: car.x,
            y: car.y,
            speed_kmh: car.speed_kmh(),
            crashed: rec.crashed,
            out_of_road: rec.out_of_road,
            goal: rec.goal,
        });
        if status.done() {
            break;
        }
    }
    let mut metrics = vec![0.0; env.spec().metrics.len()];
    env.episode_metrics(&mut metrics);
    let trajectory = crate::render::Trajectory {
        label: "scripted driver".into(),
        points,
    };
    (trajectory, metrics)
}
