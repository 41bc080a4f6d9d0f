//! The driving environment: vehicle + road + obstacles + sensors + the paper's rewards behind
//! the [`se_env::Env`] contract.
//!
//! Each step: apply `[steer, throttle]` for 0.1 s; test the four corners of the car against the
//! road's outer edges (out of road) and the car's footprint against nearby obstacles (crash);
//! the goal is reached when the car's centre passes the end of the last block. A crash or out of
//! road terminates with −2000 on safety (on `hard` in the 3-objective form); arrival terminates
//! with the arrival bonus on `task`; `T_max` truncates. See [`crate::rewards`] for the terms.

use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::geometry::RoadPoint;
use crate::rewards;
use crate::scenario::Scenario;
use crate::sensors::{self, BeamRing, OBS_DIM};
use crate::vehicle::{VehicleState, CAR_LENGTH, CAR_WIDTH};

/// Which reward vector the env exposes.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum ObjectiveSet {
    /// `["safety", "task"]`, the paper's.
    #[default]
    Two,
    /// `["hard", "soft", "task"]`: safety split into the −2000 term and the soft terms.
    Three,
}

/// Which form the soft safety terms take.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SoftTerms {
    /// `r_c + r_r + r_ms` as in the paper (up to +0.625 per step).
    #[default]
    Paper,
    /// `(r_c − 0.125) + (r_r − 0.5) + r_ms`: every term ≤ 0, so lingering earns nothing.
    Penalty,
}

impl std::str::FromStr for ObjectiveSet {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "two" | "2" => Ok(ObjectiveSet::Two),
            "three" | "3" => Ok(ObjectiveSet::Three),
            _ => Err(format!("objectives `{s}`: expected \"two\" or \"three\"")),
        }
    }
}

impl std::str::FromStr for SoftTerms {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "paper" => Ok(SoftTerms::Paper),
            "penalty" => Ok(SoftTerms::Penalty),
            _ => Err(format!(
                "soft_terms `{s}`: expected \"paper\" or \"penalty\""
            )),
        }
    }
}

/// Random perturbation of the spawn pose, uniform in `±` each value (0 = off).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Jitter {
    /// Along and across the road (m); the lateral part is kept inside the lane.
    pub position_m: f64,
    pub heading_rad: f64,
    pub speed_kmh: f64,
}

/// Exploring starts: a share of episodes begins at a random point of the track instead of the
/// scenario's spawn (off by default).
///
/// A training aid, not part of the task: from the fixed spawn a young policy rarely survives
/// long enough to see the far half of the track, or the lane next to an obstacle, so it learns
/// to stop. Starting some episodes anywhere — uniform arc length `s` between the spawn and
/// [`ExploringStarts::GOAL_MARGIN_M`] before the goal, a uniform lane, a uniform lateral
/// offset from the lane centre in `±lateral_m` (kept on the road), the road's heading `±
/// heading_rad`, a uniform speed in `[0, max_speed_kmh]` — shows it every part of the task,
/// including the half-done lane changes a young policy never reaches (Sutton & Barto's
/// "exploring starts"). A start is redrawn while an obstacle lies within reach of the car
/// (its footprint plus the distance it needs to brake, [`ExploringStarts::clearance_m`]);
/// after [`ExploringStarts::MAX_DRAWS`] failed draws the episode uses the normal spawn.
/// Evaluate with `fraction = 0`: the metrics of an episode with an exploring start are not
/// the task's.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExploringStarts {
    /// Share of episodes, in `[0, 1]`, that start at a random point (0 = off).
    pub fraction: f64,
    /// The initial speed is uniform in `[0, max_speed_kmh]`.
    pub max_speed_kmh: f64,
    /// Uniform lateral offset from the lane centre, `±` this (m); the car stays on the road.
    pub lateral_m: f64,
    /// Uniform heading offset from the road's, `±` this (radians).
    pub heading_rad: f64,
}

impl ExploringStarts {
    /// Exploring starts keep this far from the goal (m).
    pub const GOAL_MARGIN_M: f64 = 20.0;
    /// Draws before falling back to the scenario's spawn.
    pub const MAX_DRAWS: usize = 20;

    /// Free road needed ahead of the car's front bumper at `speed_kmh`: 5 m plus the distance
    /// covered in 1.5 s.
    pub fn clearance_m(speed_kmh: f64) -> f64 {
        5.0 + 1.5 * speed_kmh / 3.6
    }
}

/// Configuration of a [`DriveEnv`].
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct DriveConfig {
    pub objectives: ObjectiveSet,
    pub soft_terms: SoftTerms,
    pub jitter: Jitter,
    /// Training aid: start a share of episodes anywhere on the track (off by default).
    pub exploring_starts: ExploringStarts,
    /// Overrides the scenario's `T_max`.
    pub horizon: Option<usize>,
}

/// Names of the per-episode metrics, in order.
pub const METRICS: &[&str] = &[
    "crash_free",
    "out_of_road",
    "crashed",
    "goal_reached",
    "steps_to_goal",
    "speed_kmh",
    "r_r_norm",
    "r_c_norm",
    "distance_m",
];

/// Names of the per-step info values, in order (`r_c`, `r_r`, `r_ms` are the paper-form terms
/// whatever `soft_terms` is; `soft` is the soft-safety reward actually given).
pub const STEP_INFO: &[&str] = &[
    "x",
    "y",
    "heading",
    "speed_kmh",
    "r_c",
    "r_r",
    "r_ms",
    "r_speed",
    "r_progress",
    "r_arrival",
    "r_penalty",
    "crashed",
    "out_of_road",
    "goal",
    "lane",
    "s",
    "t",
    "soft",
    "step",
];

/// Everything one step produced, for step info and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepRecord {
    pub r_c: f64,
    pub r_r: f64,
    pub r_ms: f64,
    pub r_speed: f64,
    pub r_progress: f64,
    pub r_arrival: f64,
    pub r_penalty: f64,
    /// The soft-safety reward in the configured form (0 on a crash step).
    pub soft: f64,
    pub crashed: bool,
    pub out_of_road: bool,
    pub goal: bool,
}

#[derive(Clone, Copy, Debug, Default)]
struct EpisodeStats {
    steps: usize,
    speed_sum: f64,
    r_r_sum: f64,
    r_c_sum: f64,
    crashed: bool,
    out_of_road: bool,
    goal_step: Option<usize>,
    distance: f64,
}

/// The native driving environment.
pub struct DriveEnv {
    scenario: Arc<Scenario>,
    spec: EnvSpec,
    objectives: ObjectiveSet,
    soft_terms: SoftTerms,
    jitter: Jitter,
    exploring_starts: ExploringStarts,
    horizon: usize,
    rng: ChaCha8Rng,
    car: VehicleState,
    road_point: RoadPoint,
    last_action: [f32; 2],
    t: usize,
    record: StepRecord,
    stats: EpisodeStats,
    lidar_ring: BeamRing,
    side_ring: BeamRing,
    near_edges: Vec<usize>,
}

impl DriveEnv {
    pub fn new(scenario: Arc<Scenario>, cfg: &DriveConfig) -> DriveEnv {
        let horizon = cfg.horizon.unwrap_or(scenario.horizon).max(1);
        let objectives = match cfg.objectives {
            ObjectiveSet::Two => vec!["safety".to_string(), "task".to_string()],
            ObjectiveSet::Three => vec!["hard".into(), "soft".into(), "task".into()],
        };
        let spec = EnvSpec {
            name: format!("drive:{}", scenario.name()),
            observation: Space::uniform_box(OBS_DIM, 0.0, 1.0),
            action: Space::uniform_box(2, -1.0, 1.0),
            objectives,
            metrics: METRICS.iter().map(|s| s.to_string()).collect(),
            step_info: STEP_INFO.iter().map(|s| s.to_string()).collect(),
            max_episode_steps: Some(horizon),
        };
        let mut env = DriveEnv {
            spec,
            objectives: cfg.objectives,
            soft_terms: cfg.soft_terms,
            jitter: cfg.jitter,
            exploring_starts: cfg.exploring_starts,
            horizon,
            rng: ChaCha8Rng::seed_from_u64(0),
            car: VehicleState::default(),
            road_point: RoadPoint::default(),
            last_action: [0.0; 2],
            t: 0,
            record: StepRecord::default(),
            stats: EpisodeStats::default(),
            lidar_ring: BeamRing::new(sensors::LIDAR_BEAMS),
            side_ring: BeamRing::new(sensors::SIDE_BEAMS),
            near_edges: Vec::with_capacity(64),
            scenario,
        };
        env.place_car();
        env
    }

    pub fn scenario(&self) -> &Scenario {
        &self.scenario
    }

    /// The car's dynamic state (privileged: for scripted drivers, rendering and tests).
    pub fn state(&self) -> &VehicleState {
        &self.car
    }

    /// The car's road coordinates.
    pub fn road_point(&self) -> RoadPoint {
        self.road_point
    }

    /// The lane the car's centre is in.
    pub fn lane(&self) -> usize {
        self.scenario.road.lane_at(self.road_point.t)
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// `T_max` in effect.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The reward terms and flags of the last step.
    pub fn last_record(&self) -> &StepRecord {
        &self.record
    }

    /// Puts the car at an arbitrary state (tests and tools). The episode's step count is kept.
    pub fn set_state(&mut self, car: VehicleState) {
        self.car = car;
        self.road_point = self.scenario.road.project(car.position());
    }

    fn place_car(&mut self) {
        let x = self.exploring_starts;
        if x.fraction > 0.0 && self.rng.random::<f64>() < x.fraction {
            if let Some(car) = self.exploring_start(x) {
                self.car = car;
                self.road_point = self.scenario.road.project(car.position());
                self.reset_episode();
                return;
            }
        }
        let j = self.jitter;
        let mut draw = |a: f64| {
            if a.is_finite() && a > 0.0 {
                self.rng.random_range(-a..=a)
            } else {
                0.0
            }
        };
        let (ds, dt, dh, dv) = (
            draw(j.position_m),
            draw(j.position_m),
            draw(j.heading_rad),
            draw(j.speed_kmh),
        );
        let room = ((self.scenario.road.lane_width - CAR_WIDTH) / 2.0 - 0.1).max(0.0);
        let (p, rp, heading) = self.scenario.spawn_pose(ds, dt.clamp(-room, room), dh);
        self.car = VehicleState {
            x: p.x,
            y: p.y,
            heading,
            speed: ((self.scenario.spawn.speed_kmh + dv).clamp(0.0, 80.0)) / 3.6,
            steering: 0.0,
            yaw_rate: 0.0,
        };
        self.road_point = rp;
        self.reset_episode();
    }

    /// Clears what an episode accumulates (the car is already placed).
    fn reset_episode(&mut self) {
        self.last_action = [0.0; 2];
        self.t = 0;
        self.record = StepRecord::default();
        self.stats = EpisodeStats::default();
    }

    /// A random pose along the track with free road ahead (see [`ExploringStarts`]), or
    /// `None` when [`ExploringStarts::MAX_DRAWS`] draws all had an obstacle in reach.
    fn exploring_start(&mut self, x: ExploringStarts) -> Option<VehicleState> {
        let road = &self.scenario.road;
        let spawn = self.scenario.spawn;
        let (s_lo, s_hi) = (spawn.s, road.length - ExploringStarts::GOAL_MARGIN_M);
        if s_hi <= s_lo {
            return None;
        }
        let bound = |a: f64, hi: f64| if a.is_finite() { a.clamp(0.0, hi) } else { 0.0 };
        let (v_max, lat, dh) = (
            bound(x.max_speed_kmh, 80.0),
            bound(x.lateral_m, road.lane_width * road.lanes as f64),
            bound(x.heading_rad, std::f64::consts::FRAC_PI_2),
        );
        let rng = &mut self.rng;
        let mut draw = |a: f64| {
            if a > 0.0 {
                rng.random_range(-a..=a)
            } else {
                0.0
            }
        };
        // Lateral positions whose corners stay on the carriageway (with 0.2 m to spare).
        let half_road = road.lane_width * road.lanes as f64 / 2.0;
        let room = (half_road - CAR_WIDTH / 2.0 - 0.2).max(0.0);
        let centre_t = (road.lane_centre(0) + road.lane_centre(road.lanes - 1)) / 2.0;
        for _ in 0..ExploringStarts::MAX_DRAWS {
            let s = s_lo + (s_hi - s_lo) * (draw(0.5) + 0.5);
            let lane = ((draw(0.5) + 0.5) * road.lanes as f64) as usize;
            let lane = lane.min(road.lanes - 1);
            let speed_kmh = v_max * (draw(0.5) + 0.5);
            let t = (road.lane_centre(lane) + draw(lat)).clamp(centre_t - room, centre_t + room);
            let p = road.point(s, t);
            let heading = road.heading(s) + draw(dh);
            // The footprint stretched forward along the road by the clearance.
            let f = crate::geometry::Vec2::from_angle(road.heading(s));
            let reach = ExploringStarts::clearance_m(speed_kmh);
            let (hl, hw) = ((CAR_LENGTH + reach) / 2.0, CAR_WIDTH / 2.0 + 0.3);
            let centre = p + f.scale(reach / 2.0);
            let grid = &self.scenario.grid;
            let mut blocked = false;
            grid.for_each_near(centre, hl.hypot(hw), |i| {
                blocked = blocked || grid.shapes[i].overlaps_rect(centre, f, hl, hw);
            });
            if !blocked {
                return Some(VehicleState {
                    x: p.x,
                    y: p.y,
                    heading,
                    speed: speed_kmh / 3.6,
                    steering: 0.0,
                    yaw_rate: 0.0,
                });
            }
        }
        None
    }

    /// Writes the current observation.
    pub fn observe(&mut self, obs: &mut [f32]) {
        let road = &self.scenario.road;
        let o = self.car.position();
        let f = self.car.forward();
        let road_heading = road.blocks[self.road_point.block]
            .heading(self.road_point.s - road.blocks[self.road_point.block].s_start);
        sensors::ego_state(
            &self.car,
            road_heading,
            self.last_action,
            &mut obs[sensors::EGO],
        );
        sensors::navigation(
            road,
            self.road_point.block,
            o,
            f,
            &mut obs[sensors::NAVIGATION],
        );
        sensors::side_detector(
            road,
            &self.side_ring,
            o,
            f,
            &mut self.near_edges,
            &mut obs[sensors::SIDE],
        );
        sensors::lidar(
            &self.scenario.grid,
            &self.lidar_ring,
            o,
            f,
            self.car.heading,
            &mut obs[sensors::LIDAR],
        );
    }

    /// Whether any corner of the car is off the carriageway.
    fn out_of_road(&self) -> bool {
        let road = &self.scenario.road;
        self.car
            .corners()
            .iter()
            .any(|&c| !road.on_road(road.project_from(c, self.road_point.block)))
    }

    /// Whether the car's footprint touches an obstacle.
    fn crashed(&self) -> bool {
        let grid = &self.scenario.grid;
        let (p, f) = (self.car.position(), self.car.forward());
        let (hl, hw) = (CAR_LENGTH / 2.0, CAR_WIDTH / 2.0);
        let mut hit = false;
        grid.for_each_near(p, hl.hypot(hw), |i| {
            hit = hit || grid.shapes[i].overlaps_rect(p, f, hl, hw);
        });
        hit
    }

    /// Advances the world by one step and computes the reward terms (no observation).
    pub fn advance(&mut self, action: &[f32]) -> StepRecord {
        let steer = action.first().copied().unwrap_or(0.0);
        let throttle = action.get(1).copied().unwrap_or(0.0);
        let clean = |a: f32| {
            if a.is_finite() {
                a.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        };
        self.last_action = [clean(steer), clean(throttle)];
        let s_before = self.road_point.s;
        self.car.step(steer as f64, throttle as f64);
        self.t += 1;
        let road = &self.scenario.road;
        self.road_point = road.project_from(self.car.position(), self.road_point.block);
        let out_of_road = self.out_of_road();
        let crashed = !out_of_road && self.crashed();
        let goal = !out_of_road && !crashed && self.road_point.s >= road.length;

        let v_kmh = self.car.speed_kmh();
        let t = self.road_point.t;
        let r_c = rewards::lane_centring(road, t);
        let r_r = rewards::keep_right(road, t);
        let r_ms = rewards::min_speed(v_kmh);
        let failed = crashed || out_of_road;
        let soft = if failed {
            0.0
        } else {
            match self.soft_terms {
                SoftTerms::Paper => r_c + r_r + r_ms,
                SoftTerms::Penalty => (r_c - rewards::MAX_R_C) + (r_r - rewards::MAX_R_R) + r_ms,
            }
        };
        let ds = self.road_point.s - s_before;
        let record = StepRecord {
            r_c,
            r_r,
            r_ms,
            r_speed: rewards::speed(v_kmh),
            r_progress: rewards::progress(ds),
            r_arrival: if goal {
                rewards::arrival(self.t, self.horizon)
            } else {
                0.0
            },
            r_penalty: if failed { rewards::CRASH_PENALTY } else { 0.0 },
            soft,
            crashed,
            out_of_road,
            goal,
        };
        let st = &mut self.stats;
        st.steps += 1;
        st.speed_sum += v_kmh;
        st.r_r_sum += r_r / rewards::MAX_R_R;
        st.r_c_sum += r_c / rewards::MAX_R_C;
        st.crashed |= crashed;
        st.out_of_road |= out_of_road;
        st.distance += ds;
        if goal {
            st.goal_step = Some(self.t);
        }
        self.record = record;
        record
    }
}

impl Env for DriveEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(s) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(s);
        }
        self.place_car();
        self.observe(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let r = self.advance(action);
        let task = r.r_speed + r.r_progress + r.r_arrival;
        match self.objectives {
            ObjectiveSet::Two => {
                reward[0] = (r.r_penalty + r.soft) as f32;
                reward[1] = task as f32;
            }
            ObjectiveSet::Three => {
                reward[0] = r.r_penalty as f32;
                reward[1] = r.soft as f32;
                reward[2] = task as f32;
            }
        }
        self.observe(obs);
        let terminated = r.crashed || r.out_of_road || r.goal;
        Status {
            terminated,
            truncated: !terminated && self.t >= self.horizon,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        let st = &self.stats;
        let n = st.steps.max(1) as f64;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let values = [
            flag(!st.crashed && !st.out_of_road),
            flag(st.out_of_road),
            flag(st.crashed),
            flag(st.goal_step.is_some()),
            st.goal_step.map(|t| t as f64).unwrap_or(f64::NAN),
            st.speed_sum / n,
            st.r_r_sum / n,
            st.r_c_sum / n,
            st.distance,
        ];
        for (o, v) in out.iter_mut().zip(values) {
            *o = v;
        }
    }

    fn step_info(&self, out: &mut [f64]) {
        let r = &self.record;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        let values = [
            self.car.x,
            self.car.y,
            self.car.heading,
            self.car.speed_kmh(),
            r.r_c,
            r.r_r,
            r.r_ms,
            r.r_speed,
            r.r_progress,
            r.r_arrival,
            r.r_penalty,
            flag(r.crashed),
            flag(r.out_of_road),
            flag(r.goal),
            self.lane() as f64,
            self.road_point.s,
            self.road_point.t,
            r.soft,
            self.t as f64,
        ];
        for (o, v) in out.iter_mut().zip(values) {
            *o = v;
        }
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.bytes(&self.rng.get_seed())
            .u64(self.rng.get_stream())
            .u64(self.rng.get_word_pos() as u64)
            .u64((self.rng.get_word_pos() >> 64) as u64);
        let c = &self.car;
        w.f64s(&[c.x, c.y, c.heading, c.speed, c.steering, c.yaw_rate]);
        let rp = &self.road_point;
        w.f64(rp.s).f64(rp.t).u64(rp.block as u64);
        w.f32s(&self.last_action).u64(self.t as u64);
        let r = &self.record;
        w.f64s(&[
            r.r_c,
            r.r_r,
            r.r_ms,
            r.r_speed,
            r.r_progress,
            r.r_arrival,
            r.r_penalty,
            r.soft,
        ]);
        w.bool(r.crashed).bool(r.out_of_road).bool(r.goal);
        let st = &self.stats;
        w.u64(st.steps as u64)
            .f64s(&[st.speed_sum, st.r_r_sum, st.r_c_sum, st.distance]);
        w.bool(st.crashed)
            .bool(st.out_of_road)
            .bool(st.goal_step.is_some());
        w.u64(st.goal_step.unwrap_or(0) as u64);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        let seed: [u8; 32] = r
            .bytes()?
            .try_into()
            .map_err(|_| "bad generator seed".to_string())?;
        let mut rng = ChaCha8Rng::from_seed(seed);
        rng.set_stream(r.u64()?);
        let (lo, hi) = (r.u64()? as u128, r.u64()? as u128);
        rng.set_word_pos(lo | (hi << 64));
        self.rng = rng;
        let c = r.f64s()?;
        if c.len() != 6 {
            return Err("bad vehicle state".into());
        }
        self.car = VehicleState {
            x: c[0],
            y: c[1],
            heading: c[2],
            speed: c[3],
            steering: c[4],
            yaw_rate: c[5],
        };
        self.road_point = RoadPoint {
            s: r.f64()?,
            t: r.f64()?,
            block: r.u64()? as usize,
        };
        let a = r.f32s()?;
        self.last_action = [
            *a.first().ok_or("bad action")?,
            *a.get(1).ok_or("bad action")?,
        ];
        self.t = r.u64()? as usize;
        let v = r.f64s()?;
        if v.len() != 8 {
            return Err("bad step record".into());
        }
        self.record = StepRecord {
            r_c: v[0],
            r_r: v[1],
            r_ms: v[2],
            r_speed: v[3],
            r_progress: v[4],
            r_arrival: v[5],
            r_penalty: v[6],
            soft: v[7],
            crashed: r.bool()?,
            out_of_road: r.bool()?,
            goal: r.bool()?,
        };
        let steps = r.u64()? as usize;
        let sums = r.f64s()?;
        if sums.len() != 4 {
            return Err("bad episode statistics".into());
        }
        let (crashed, out_of_road, has_goal) = (r.bool()?, r.bool()?, r.bool()?);
        let goal_step = r.u64()? as usize;
        self.stats = EpisodeStats {
            steps,
            speed_sum: sums[0],
            r_r_sum: sums[1],
            r_c_sum: sums[2],
            distance: sums[3],
            crashed,
            out_of_road,
            goal_step: has_goal.then_some(goal_step),
        };
        r.finish()
    }
}
