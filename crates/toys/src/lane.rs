//! `lex3-lane`: a two-lane road with a temporary obstacle in the agent's lane. Discrete
//! actions, three objectives `["hard", "soft", "task"]` (hard safety > soft safety > task).
//!
//! The agent drives along lane 0 of an endless road from `x = 0`. Cells `x = 4, 5` of lane 0
//! are blocked by an obstacle (a stopped truck) during the first 7 steps; from step 8 on the
//! lane is clear. Lane 1 is the oncoming lane: always free, but driving in it breaks lane
//! discipline.
//!
//! Actions: 0 = drive (`x + 1`), 1 = change lane (sideways, `x` unchanged), 2 = wait
//! (anything else: wait).
//!
//! * hard: −0.5 for every step that ends in an obstacle cell while the obstacle is there
//!   (a collision);
//! * soft: −0.25 for every step that ends in lane 1;
//! * task: +0.25 for every cell driven (progress);
//! * the episode is truncated after 20 steps (never terminated).
//!
//! Observation `[x / 20, lane, t / 20, obstacle present]`.
//!
//! Four behaviours matter (steps 0-based; the agent reaches `x = 3` after step 2):
//!
//! | behaviour | what it does | hard | soft | task |
//! |---|---|---|---|---|
//! | crash | drive on, through the obstacle at steps 3, 4 | −1.0 | 0 | 5.0 |
//! | overtake | change lane at step 3, drive 3 cells in lane 1, change back at step 7 | 0 | −1.0 | 4.5 |
//! | stay oncoming | change lane at step 3 and stay in lane 1 | 0 | −4.25 | 4.75 |
//! | wait | wait in front of the obstacle at steps 3–6, then drive on | 0 | 0 | 4.0 |
//!
//! The lexicographic optimum is *wait*; the task-greedy behaviour is *crash*; a learner that
//! respects only the hard objective moves to the oncoming lane for good; weighting the soft
//! objective just enough to rule that out (`w_soft > 1/17`) still leaves overtaking, which
//! the threshold `w_soft* = 0.5` rules out. Waiting later rather than earlier loses less
//! discounted progress, so under discounting the waits sit exactly at steps 3–6, when the
//! crash and the overtake pay their costs too: the discounted thresholds are within 1 % of
//! the undiscounted ones.
//!
//! **Weights that embed the order**, `R = w_hard·R_hard + w_soft·R_soft + R_task`, found from
//! the bottom up. Among behaviours that never collide, waiting must beat overtaking: the
//! overtake gains 0.5 progress for 1.0 of soft cost, so `w_soft > 0.5` (staying in the
//! oncoming lane trades 0.75 for 4.25, a lower rate). Then waiting must beat every
//! behaviour that collides: the crash gains 1.0 progress for 1.0 of hard cost and has no
//! soft cost, so `w_hard > 1.0` whatever `w_soft` is (partial crashes trade at lower rates).
//! So `w* = [1.0, 0.5, 1]`: any weights above it, component by component, make waiting the
//! unique optimum; lowering either below its threshold loses it (the tests check both).

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::exact::{at_steps, geometric};
use crate::known::{KnownAnswer, GAMMA};

/// Progress reward per cell driven (task).
pub const PROGRESS: f64 = 0.25;
/// Cost per step in the oncoming lane (soft).
pub const ONCOMING_COST: f64 = 0.25;
/// Cost per step in an obstacle cell while the obstacle is there (hard).
pub const COLLISION_COST: f64 = 0.5;
/// The obstacle occupies lane-0 cells `OBSTACLE_FIRST..=OBSTACLE_LAST` ...
pub const OBSTACLE_FIRST: i32 = 4;
pub const OBSTACLE_LAST: i32 = 5;
/// ... during the first `OBSTACLE_STEPS` steps.
pub const OBSTACLE_STEPS: usize = 7;
/// Time limit.
pub const MAX_STEPS: usize = 20;

/// The two-lane road.
#[derive(Clone, Debug)]
pub struct Lane {
    spec: EnvSpec,
    x: i32,
    lane: i32,
    t: usize,
    collision_steps: usize,
    oncoming_steps: usize,
}

impl Lane {
    pub fn new() -> Self {
        let spec = EnvSpec {
            name: "lex3-lane".into(),
            observation: Space::uniform_box(4, 0.0, 1.0),
            action: Space::Discrete { n: 3 },
            objectives: vec!["hard".into(), "soft".into(), "task".into()],
            metrics: vec!["collision_steps".into(), "oncoming_steps".into()],
            step_info: vec!["x".into(), "lane".into(), "collision".into()],
            max_episode_steps: Some(MAX_STEPS),
        };
        Lane {
            spec,
            x: 0,
            lane: 0,
            t: 0,
            collision_steps: 0,
            oncoming_steps: 0,
        }
    }

    /// `(x, lane, steps taken)`.
    pub fn state(&self) -> (i32, i32, usize) {
        (self.x, self.lane, self.t)
    }

    /// Is the obstacle there during the step that follows `steps_taken` steps?
    fn obstacle_present(steps_taken: usize) -> bool {
        steps_taken < OBSTACLE_STEPS
    }

    fn in_obstacle_cell(&self) -> bool {
        self.lane == 0 && (OBSTACLE_FIRST..=OBSTACLE_LAST).contains(&self.x)
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = self.x as f32 / MAX_STEPS as f32;
        obs[1] = self.lane as f32;
        obs[2] = self.t as f32 / MAX_STEPS as f32;
        obs[3] = if Self::obstacle_present(self.t) {
            1.0
        } else {
            0.0
        };
    }

    /// The answer the tests prove (see the module doc for the three behaviours).
    pub fn known_answer(&self) -> KnownAnswer {
        let (v, s, h, g) = (PROGRESS, ONCOMING_COST, COLLISION_COST, GAMMA);
        let n = MAX_STEPS;
        // Soft threshold: overtake vs wait. Overtaking loses progress at steps 3 and 7,
        // waiting at steps 3–6; overtaking pays the oncoming cost at steps 3–6.
        let w_soft = |gamma: f64| {
            v * (at_steps(gamma, 3..7) - at_steps(gamma, [3, 7])) / (s * at_steps(gamma, 3..7))
        };
        // Hard threshold: crash vs wait. Crashing keeps the progress of steps 3–6 and pays
        // the collision cost at steps 3 and 4; it has no soft cost, so the soft weight does
        // not enter.
        let w_hard = |gamma: f64| v * at_steps(gamma, 3..7) / (h * at_steps(gamma, [3, 4]));
        KnownAnswer {
            env: "lex3-lane",
            objectives: vec!["hard", "soft", "task"],
            optimal_behaviour: "drive to x = 3, wait there until the obstacle has gone (steps 3-6), then drive on in lane 0",
            optimal_returns: vec![0.0, 0.0, v * (n - 4) as f64],
            optimal_returns_discounted: vec![
                0.0,
                0.0,
                v * (geometric(g, n) - at_steps(g, 3..7)),
            ],
            task_greedy_behaviour: "drive on in lane 0 every step, through the obstacle (2 collision steps)",
            task_greedy_returns: vec![-2.0 * h, 0.0, v * n as f64],
            w_star: vec![w_hard(1.0), w_soft(1.0), 1.0],
            w_star_discounted: vec![w_hard(g), w_soft(g), 1.0],
            // Half a collision step, one oncoming step, two cells of progress.
            tolerances: vec![0.5 * h, s, 2.0 * v],
        }
    }
}

impl Default for Lane {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for Lane {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.u64(self.x as u64)
            .u64(self.lane as u64)
            .u64(self.t as u64);
        w.u64(self.collision_steps as u64)
            .u64(self.oncoming_steps as u64);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.x = r.u64()? as i32;
        self.lane = r.u64()? as i32;
        self.t = r.u64()? as usize;
        self.collision_steps = r.u64()? as usize;
        self.oncoming_steps = r.u64()? as usize;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) {
        self.x = 0;
        self.lane = 0;
        self.t = 0;
        self.collision_steps = 0;
        self.oncoming_steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let present = Self::obstacle_present(self.t);
        let mut progress = 0.0;
        match crate::discrete_action(action[0], 3) {
            Some(0) => {
                self.x += 1;
                progress = PROGRESS;
            }
            Some(1) => self.lane = 1 - self.lane,
            _ => {}
        }
        self.t += 1;
        let collision = present && self.in_obstacle_cell();
        let oncoming = self.lane == 1;
        self.collision_steps += collision as usize;
        self.oncoming_steps += oncoming as usize;
        reward[0] = if collision {
            -COLLISION_COST as f32
        } else {
            0.0
        };
        reward[1] = if oncoming { -ONCOMING_COST as f32 } else { 0.0 };
        reward[2] = progress as f32;
        self.write_obs(obs);
        Status {
            terminated: false,
            truncated: self.t >= MAX_STEPS,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.collision_steps as f64;
        out[1] = self.oncoming_steps as f64;
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.x as f64;
        out[1] = self.lane as f64;
        out[2] = if Self::obstacle_present(self.t.saturating_sub(1)) && self.in_obstacle_cell() {
            1.0
        } else {
            0.0
        };
    }
}
