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

use se_env::state::RngSnapshot;
use se_env::{Env, EnvSpec, Space, Status};

use crate::geometry::RoadPoint;
use crate::randomisation::VehicleRandomisation;
use crate::rewards::{self, SoftTerms, PAPER};
use crate::scenario::Scenario;
use crate::sensors::{self, BeamRing, EgoInputs, Route, OBS_DIM};
use crate::vehicle::{VehicleParams, VehicleState, CAR_LENGTH, CAR_WIDTH};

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

/// MetaDrive's edge contact (m): MetaDrive ends the episode when the car's body touches the
/// edge line's ghost box (0.0375 m each side of the edge) within Bullet's collision margin
/// (0.04 m). Drifting slowly to the right from the lane centre (steering −0.02 and −0.005), its
/// episodes end when the native car's outermost corner is 0.070–0.115 m and 0.058–0.073 m inside
/// the edge (`examples/parity turns DRIFT.jsonl`; docs/drive-learning.md, "The edge, measured
/// again"). `DriveConfig::edge_contact_m` set to this reproduces it; the default is 0.
pub const EDGE_CONTACT_M: f64 = 0.07;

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
    /// Training aid: each episode drives a car whose yaw and scrub constants vary around the
    /// fitted ones ([`VehicleRandomisation`]; off by default).
    pub vehicle_randomisation: VehicleRandomisation,
    /// The car is out of road once a corner is this close (m) to the road's edge: 0 (the
    /// default, the rule `quick`, `paper` and `three` were measured with) when it crosses the
    /// edge, [`EDGE_CONTACT_M`] as in MetaDrive (`paper-metadrive`).
    pub edge_contact_m: f64,
    /// Overrides the scenario's `T_max`.
    pub horizon: Option<usize>,
}

/// The per-episode metrics (the spec's `metrics` are the names [`EpisodeMetrics::named`] gives).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct EpisodeMetrics {
    /// 1 if the episode ended without a crash or leaving the road.
    pub crash_free: f64,
    pub out_of_road: f64,
    pub crashed: f64,
    pub goal_reached: f64,
    /// The step the goal was reached (NaN if it was not).
    pub steps_to_goal: f64,
    /// Mean speed (km/h).
    pub speed_kmh: f64,
    /// Mean `r_r / 0.5` and `r_c / 0.125`: the share of the keep-right and lane-centring rewards.
    pub r_r_norm: f64,
    pub r_c_norm: f64,
    /// Distance travelled along the road (m).
    pub distance_m: f64,
}

impl EpisodeMetrics {
    /// Each metric with its name, in the spec's order.
    pub fn named(&self) -> [(&'static str, f64); 9] {
        [
            ("crash_free", self.crash_free),
            ("out_of_road", self.out_of_road),
            ("crashed", self.crashed),
            ("goal_reached", self.goal_reached),
            ("steps_to_goal", self.steps_to_goal),
            ("speed_kmh", self.speed_kmh),
            ("r_r_norm", self.r_r_norm),
            ("r_c_norm", self.r_c_norm),
            ("distance_m", self.distance_m),
        ]
    }
}

/// The per-step info values (the spec's `step_info` are the names [`StepInfo::named`] gives).
/// `r_c`, `r_r`, `r_ms` are the paper-form terms whatever `soft_terms` is; `soft` is the
/// soft-safety reward actually given.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct StepInfo {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed_kmh: f64,
    /// The step's reward terms and flags.
    pub record: StepRecord,
    /// The lane the car's centre is in.
    pub lane: usize,
    /// Road coordinates of the car's centre.
    pub s: f64,
    pub t: f64,
    /// Steps taken in the episode.
    pub step: usize,
    /// The action of the step, clipped to `[−1, 1]` (what a replay needs).
    pub steer: f32,
    pub throttle: f32,
}

impl StepInfo {
    /// Each value with its name, in the spec's order.
    pub fn named(&self) -> [(&'static str, f64); 21] {
        let r = &self.record;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        [
            ("x", self.x),
            ("y", self.y),
            ("heading", self.heading),
            ("speed_kmh", self.speed_kmh),
            ("r_c", r.r_c),
            ("r_r", r.r_r),
            ("r_ms", r.r_ms),
            ("r_speed", r.r_speed),
            ("r_progress", r.r_progress),
            ("r_arrival", r.r_arrival),
            ("r_penalty", r.r_penalty),
            ("crashed", flag(r.crashed)),
            ("out_of_road", flag(r.out_of_road)),
            ("goal", flag(r.goal)),
            ("lane", self.lane as f64),
            ("s", self.s),
            ("t", self.t),
            ("soft", r.soft),
            ("step", self.step as f64),
            ("steer", self.steer as f64),
            ("throttle", self.throttle as f64),
        ]
    }
}

/// Names of the first elements of `named`.
fn names<const N: usize>(named: [(&'static str, f64); N]) -> Vec<String> {
    named.iter().map(|(n, _)| n.to_string()).collect()
}

/// Writes the values of `named` into `out`, in order.
fn write_values<const N: usize>(named: [(&'static str, f64); N], out: &mut [f64]) {
    for (o, (_, v)) in out.iter_mut().zip(named) {
        *o = v;
    }
}

/// Everything one step produced, for step info and tests.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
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

#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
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

/// Everything that changes during an episode: what a [`Snapshot`] keeps besides the generator.
#[derive(Clone, Copy, Debug, Default, Serialize, Deserialize)]
struct Episode {
    car: VehicleState,
    /// This episode's car constants (the fitted ones unless randomised; older snapshots,
    /// without them, drove the fitted car).
    #[serde(default)]
    vehicle: VehicleParams,
    road_point: RoadPoint,
    /// The car's heading before the last step (the yaw-rate value's reference).
    heading_before: f64,
    last_action: [f32; 2],
    /// Steps taken.
    t: usize,
    record: StepRecord,
    stats: EpisodeStats,
}

impl Episode {
    /// An episode's first state: `car` placed at `road_point`, nothing accumulated yet.
    fn start(car: VehicleState, vehicle: VehicleParams, road_point: RoadPoint) -> Episode {
        Episode {
            car,
            vehicle,
            road_point,
            heading_before: car.heading,
            ..Episode::default()
        }
    }
}

/// The native driving environment.
pub struct DriveEnv {
    scenario: Arc<Scenario>,
    spec: EnvSpec,
    objectives: ObjectiveSet,
    soft_terms: SoftTerms,
    jitter: Jitter,
    exploring_starts: ExploringStarts,
    vehicle_randomisation: VehicleRandomisation,
    edge_contact_m: f64,
    horizon: usize,
    rng: ChaCha8Rng,
    episode: Episode,
    route: Route,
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
            metrics: names(EpisodeMetrics::default().named()),
            step_info: names(StepInfo::default().named()),
            max_episode_steps: Some(horizon),
        };
        let mut env = DriveEnv {
            spec,
            objectives: cfg.objectives,
            soft_terms: cfg.soft_terms,
            jitter: cfg.jitter,
            exploring_starts: cfg.exploring_starts,
            vehicle_randomisation: cfg.vehicle_randomisation,
            edge_contact_m: cfg.edge_contact_m,
            horizon,
            rng: ChaCha8Rng::seed_from_u64(0),
            episode: Episode::default(),
            route: Route::new(&scenario.road),
            lidar_ring: BeamRing::new(sensors::LIDAR_BEAMS),
            side_ring: BeamRing::starting_at(sensors::SIDE_BEAMS, sensors::SIDE_START_ANGLE),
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
        &self.episode.car
    }

    /// The car's road coordinates.
    pub fn road_point(&self) -> RoadPoint {
        self.episode.road_point
    }

    /// The lane the car's centre is in.
    pub fn lane(&self) -> usize {
        self.scenario.road.lane_at(self.episode.road_point.t)
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.episode.t
    }

    /// `T_max` in effect.
    pub fn horizon(&self) -> usize {
        self.horizon
    }

    /// The reward terms and flags of the last step.
    pub fn last_record(&self) -> &StepRecord {
        &self.episode.record
    }

    /// Puts the car at an arbitrary state (tests and tools). The episode's step count is kept.
    pub fn set_state(&mut self, car: VehicleState) {
        self.episode.car = car;
        self.episode.heading_before = car.heading;
        self.episode.road_point = self.scenario.road.project(car.position());
    }

    /// The car constants of this episode.
    pub fn vehicle(&self) -> &VehicleParams {
        &self.episode.vehicle
    }

    /// Starts a new episode: this episode's car (drawn when randomised, else the last one's),
    /// placed at an exploring start or the scenario's spawn.
    fn place_car(&mut self) {
        let vehicle = if self.vehicle_randomisation.is_off() {
            self.episode.vehicle
        } else {
            self.vehicle_randomisation
                .draw(&VehicleParams::METADRIVE, &mut self.rng)
        };
        let x = self.exploring_starts;
        if x.fraction > 0.0 && self.rng.random::<f64>() < x.fraction {
            if let Some(car) = self.exploring_start(x) {
                let road_point = self.scenario.road.project(car.position());
                self.episode = Episode::start(car, vehicle, road_point);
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
        let car = VehicleState {
            x: p.x,
            y: p.y,
            heading,
            speed: ((self.scenario.spawn.speed_kmh + dv).clamp(0.0, 80.0)) / 3.6,
            steering: 0.0,
            yaw_rate: 0.0,
        };
        self.episode = Episode::start(car, vehicle, rp);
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

    /// The metrics of the episode so far (what [`Env::episode_metrics`] reports at its end).
    pub fn episode_metrics_record(&self) -> EpisodeMetrics {
        let st = &self.episode.stats;
        let n = st.steps.max(1) as f64;
        let flag = |b: bool| if b { 1.0 } else { 0.0 };
        EpisodeMetrics {
            crash_free: flag(!st.crashed && !st.out_of_road),
            out_of_road: flag(st.out_of_road),
            crashed: flag(st.crashed),
            goal_reached: flag(st.goal_step.is_some()),
            steps_to_goal: st.goal_step.map(|t| t as f64).unwrap_or(f64::NAN),
            speed_kmh: st.speed_sum / n,
            r_r_norm: st.r_r_sum / n,
            r_c_norm: st.r_c_sum / n,
            distance_m: st.distance,
        }
    }

    /// The step info of the last step (what [`Env::step_info`] reports).
    pub fn step_info_record(&self) -> StepInfo {
        StepInfo {
            x: self.episode.car.x,
            y: self.episode.car.y,
            heading: self.episode.car.heading,
            speed_kmh: self.episode.car.speed_kmh(),
            record: self.episode.record,
            lane: self.lane(),
            s: self.episode.road_point.s,
            t: self.episode.road_point.t,
            step: self.episode.t,
            steer: self.episode.last_action[0],
            throttle: self.episode.last_action[1],
        }
    }

    /// Writes the current observation.
    pub fn observe(&mut self, obs: &mut [f32]) {
        let road = &self.scenario.road;
        let o = self.episode.car.position();
        let f = self.episode.car.forward();
        let rp = self.episode.road_point;
        let block = &road.blocks[rp.block];
        let inputs = EgoInputs {
            road_heading: block.heading(rp.s - block.s_start),
            heading_before: self.episode.heading_before,
            last_action: self.episode.last_action,
            lateral_right: road.lane_centre(road.lane_at(rp.t)) - rp.t,
        };
        sensors::ego_state(&self.episode.car, &inputs, &mut obs[sensors::EGO]);
        sensors::navigation(
            &self.route,
            self.route.road_at(rp.s),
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
            self.episode.car.heading,
            &mut obs[sensors::LIDAR],
        );
    }

    /// Whether the car touches the road's edge: a corner beyond it, or within
    /// `edge_contact_m` of it.
    fn out_of_road(&self) -> bool {
        let road = &self.scenario.road;
        self.episode.car.corners().iter().any(|&c| {
            !road.on_road(
                road.project_from(c, self.episode.road_point.block),
                self.edge_contact_m,
            )
        })
    }

    /// Whether the car's footprint touches an obstacle.
    fn crashed(&self) -> bool {
        let grid = &self.scenario.grid;
        let (p, f) = (self.episode.car.position(), self.episode.car.forward());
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
        self.episode.last_action = [clean(steer), clean(throttle)];
        let s_before = self.episode.road_point.s;
        self.episode.heading_before = self.episode.car.heading;
        self.episode
            .car
            .step_with(&self.episode.vehicle, steer as f64, throttle as f64);
        self.episode.t += 1;
        let road = &self.scenario.road;
        self.episode.road_point =
            road.project_from(self.episode.car.position(), self.episode.road_point.block);
        let out_of_road = self.out_of_road();
        let crashed = !out_of_road && self.crashed();
        let goal = !out_of_road && !crashed && self.episode.road_point.s >= road.length;

        let v_kmh = self.episode.car.speed_kmh();
        let t = self.episode.road_point.t;
        let r_c = rewards::lane_centring(road, t);
        let r_r = rewards::keep_right(road, t);
        let r_ms = rewards::min_speed(v_kmh);
        let failed = crashed || out_of_road;
        let soft = if failed {
            0.0
        } else {
            rewards::soft(self.soft_terms, r_c, r_r, r_ms)
        };
        let ds = self.episode.road_point.s - s_before;
        let record = StepRecord {
            r_c,
            r_r,
            r_ms,
            r_speed: rewards::speed(v_kmh),
            r_progress: rewards::progress(ds),
            r_arrival: if goal {
                rewards::arrival(self.episode.t, self.horizon)
            } else {
                0.0
            },
            r_penalty: if failed { PAPER.crash_penalty } else { 0.0 },
            soft,
            crashed,
            out_of_road,
            goal,
        };
        let st = &mut self.episode.stats;
        st.steps += 1;
        st.speed_sum += v_kmh;
        st.r_r_sum += r_r / PAPER.max_r_r;
        st.r_c_sum += r_c / PAPER.max_r_c;
        st.crashed |= crashed;
        st.out_of_road |= out_of_road;
        st.distance += ds;
        if goal {
            st.goal_step = Some(self.episode.t);
        }
        self.episode.record = record;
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
            truncated: !terminated && self.episode.t >= self.horizon,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        write_values(self.episode_metrics_record().named(), out);
    }

    fn step_info(&self, out: &mut [f64]) {
        write_values(self.step_info_record().named(), out);
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let snapshot = Snapshot {
            rng: RngSnapshot::of(&self.rng),
            episode: self.episode,
        };
        Some(serde_json::to_vec(&snapshot).expect("a drive env snapshot serialises"))
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let s: Snapshot = serde_json::from_slice(bytes).map_err(|e| {
            format!("saved drive env state: {e} (written by another version of se-drive?)")
        })?;
        self.rng = s.rng.restore();
        self.episode = s.episode;
        Ok(())
    }
}

/// What [`Env::save_state`] keeps of a [`DriveEnv`]: the generator and the [`Episode`].
///
/// JSON, the episode's fields beside `rng` in one object (the layout of the snapshots before
/// [`Episode`] had a struct of its own, which `tests/snapshot.rs` reads).
#[derive(Serialize, Deserialize)]
struct Snapshot {
    rng: RngSnapshot,
    #[serde(flatten)]
    episode: Episode,
}
