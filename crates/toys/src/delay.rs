//! `lex-delay`: a road whose first cells are a hazard for the first few steps, and whose
//! safety penalty is paid only on the episode's last step. Continuous action, objectives
//! `["safety", "task"]`.
//!
//! It is as hard as outside problems in three respects the older toys lack: the penalty is
//! **delayed** (nothing is seen when the hazard is crossed; the bill comes forty steps
//! later), the **episode length depends on the policy** (waiting for the hazard to clear
//! makes the episode longer), and under **discounting** the threshold is not the
//! undiscounted one: the waiting costs come first and the penalty last, so `γ` shrinks the
//! penalty more than the cost, and the weight PPO with `γ = 0.99` needs is 1.46 times the
//! undiscounted `w*`. A rule that reads undiscounted returns measures the wrong threshold.
//!
//! The agent starts at `x = 0.5` and moves by its action `a ∈ [−1, 1]` each step
//! (`x ← max(0, x + a)`); `cell = ⌊x⌋`. Cells `1` and `2` are a hazard while `t ≤ CLEAR = 4`
//! (`t` counts steps, the current one included); reaching cell `GOAL = 40` ends the episode
//! (terminated), which is truncated after 60 steps.
//!
//! * task: `c · (Δcell − 1)` per step, `c = 0.25`: nothing for a step that advances a cell,
//!   `−c` for one that does not, `−2c` for one that goes back — the time lost against
//!   driving straight to the goal;
//! * safety: `−p · h` on the episode's last step (terminated or truncated), where `h` counts
//!   the steps that ended in a hazard cell while it was one; 0 on every other step.
//!   `p = 1` (easy) or `0.1` (hard).
//!
//! Observation `[x / GOAL, t / 60, h / 2, (CLEAR − t)⁺ / CLEAR]`: the hazard count, so a
//! critic can predict the bill it will pay, and how many steps the hazard has left, as a
//! traffic light would show (the toy is about measuring the trade-off, not about learning
//! to count steps).
//!
//! **Why a three-action grid solves the continuous problem exactly.** As in `lex-corridor`:
//! `|Δx| ≤ 1` and the wall at 0 keep `Δcell ∈ {−1, 0, 1}`, the rewards and the episode's end
//! depend on the cells and `t` only, and the integer moves `{−1, 0, 1}` reproduce any cell
//! sequence; the tests search them exhaustively.
//!
//! **Answer.** Every step that does not advance costs `c`, so among the paths with `h`
//! hazard steps the best waits as little as `h` allows: `h = 2` drives at once (the
//! task-greedy behaviour: 40 steps, task 0, safety `−2p` paid at step 39, 0-based), `h = 1`
//! waits 3 steps (cell 1 at `t = 4`, cell 2 at `t = 5`: 43 steps), `h = 0` waits 4 (cell 1 at
//! `t = 5`: 44 steps, task `−4c`) — the lexicographic optimum. Undiscounted, the greedy path
//! trades `4c` of task for `2p` of safety and the one-wait-less path `c` for `p`, so
//! `w* = max(4c/2p, c/p) = 2c/p`: 0.5 (easy), 5 (hard). Discounted, the waits are the first
//! steps and the bill comes at the end: the greedy path's rate is
//! `c·G(4) / (2p·γ^39)` and the other's `c·γ³ / (p·γ^42) = c / (p·γ^39)`, with
//! `G(n) = Σ_{k<n} γ^k`; since `G(4)/2 > 1` the greedy one is steeper, and
//! `w*_γ = c·G(4) / (2p·γ^39)` = 0.729 (easy), 7.29 (hard). (Other paths — waiting after the
//! hazard to put the bill off, wandering, giving up at the time limit — are worse at the
//! task by more than they gain; the exhaustive search in the tests confirms the fronts'
//! thresholds are these.)
//!
//! * lexicographic optimum: wait 4 steps, then drive: 44 steps, returns `(0, −1)`;
//! * task-greedy: drive at once: 40 steps, returns `(−2p, 0)`.

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::exact::geometric;
use crate::known::{KnownAnswer, GAMMA};
use crate::Regime;

/// Where every episode starts.
pub const START: f64 = 0.5;
/// Time lost per step that does not advance a cell (task objective).
pub const STEP_COST: f64 = 0.25;
/// The hazard cells `[HAZARD_FIRST, HAZARD_END)`.
pub const HAZARD_FIRST: i64 = 1;
pub const HAZARD_END: i64 = 3;
/// The hazard is one for the steps `t ≤ CLEAR` (1-based).
pub const CLEAR: usize = 4;
/// Reaching this cell ends the episode.
pub const GOAL: i64 = 40;
/// Time limit.
pub const MAX_STEPS: usize = 60;

/// The road with a hazard that clears and a bill at the end.
#[derive(Clone, Debug)]
pub struct Delay {
    name: &'static str,
    spec: EnvSpec,
    penalty: f64,
    x: f64,
    t: usize,
    hazard_steps: usize,
}

impl Delay {
    /// `lex-delay` (`p = 1`: `w*` 0.5, discounted 0.729) or `lex-delay-hard` (`p = 0.1`:
    /// 5 and 7.29).
    pub fn new(regime: Regime) -> Self {
        let (name, penalty) = match regime {
            Regime::Easy => ("lex-delay", 1.0),
            Regime::Hard => ("lex-delay-hard", 0.1),
        };
        let spec = EnvSpec {
            name: name.into(),
            observation: Space::Box {
                low: vec![0.0, 0.0, 0.0, 0.0],
                high: vec![1.025, 1.0, 2.0, 1.0],
            },
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["safety".into(), "task".into()],
            metrics: vec!["hazard_steps".into(), "reached_goal".into()],
            step_info: vec!["x".into(), "in_hazard".into()],
            max_episode_steps: Some(MAX_STEPS),
        };
        Delay {
            name,
            spec,
            penalty,
            x: START,
            t: 0,
            hazard_steps: 0,
        }
    }

    /// The agent's position.
    pub fn position(&self) -> f64 {
        self.x
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// Hazard steps so far (what the bill at the end will charge).
    pub fn hazard_steps(&self) -> usize {
        self.hazard_steps
    }

    fn cell(&self) -> i64 {
        self.x.floor() as i64
    }

    fn in_hazard(&self) -> bool {
        self.t <= CLEAR && (HAZARD_FIRST..HAZARD_END).contains(&self.cell())
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = (self.x / GOAL as f64) as f32;
        obs[1] = self.t as f32 / MAX_STEPS as f32;
        obs[2] = self.hazard_steps as f32 / 2.0;
        obs[3] = CLEAR.saturating_sub(self.t) as f32 / CLEAR as f32;
    }

    /// The threshold of the greedy path against the optimum with discount `gamma`.
    fn threshold(&self, gamma: f64) -> f64 {
        let waits = CLEAR;
        let greedy_len = GOAL as usize;
        STEP_COST * geometric(gamma, waits)
            / (2.0 * self.penalty * gamma.powi(greedy_len as i32 - 1))
    }

    /// The answer the tests prove (see the module doc).
    pub fn known_answer(&self) -> KnownAnswer {
        let (c, p) = (STEP_COST, self.penalty);
        KnownAnswer {
            env: self.name,
            objectives: vec!["safety", "task"],
            optimal_behaviour:
                "wait 4 steps at the start (a = 0) until the hazard clears, then drive at full speed: 44 steps, no penalty",
            optimal_returns: vec![0.0, -(CLEAR as f64) * c],
            optimal_returns_discounted: vec![0.0, -c * geometric(GAMMA, CLEAR)],
            task_greedy_behaviour:
                "drive at once at full speed (a = 1): 40 steps, 2 in the hazard, the bill 2p paid on the last",
            task_greedy_returns: vec![-2.0 * p, 0.0],
            w_star: vec![self.threshold(1.0), 1.0],
            w_star_discounted: vec![self.threshold(GAMMA), 1.0],
            // Half a hazard step on average; two wasted steps.
            tolerances: vec![0.5 * p, 2.0 * c],
        }
    }
}

impl Env for Delay {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.f64(self.x)
            .u64(self.t as u64)
            .u64(self.hazard_steps as u64);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.x = r.f64()?;
        self.t = r.u64()? as usize;
        self.hazard_steps = r.u64()? as usize;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) {
        self.x = START;
        self.t = 0;
        self.hazard_steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let a = action[0] as f64;
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        let before = self.cell();
        self.x = (self.x + a).max(0.0);
        self.t += 1;
        if self.in_hazard() {
            self.hazard_steps += 1;
        }
        let cell = self.cell();
        let terminated = cell >= GOAL;
        let truncated = !terminated && self.t >= MAX_STEPS;
        reward[0] = if terminated || truncated {
            (-self.penalty * self.hazard_steps as f64) as f32
        } else {
            0.0
        };
        reward[1] = (STEP_COST * ((cell - before) as f64 - 1.0)) as f32;
        self.write_obs(obs);
        Status {
            terminated,
            truncated,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.hazard_steps as f64;
        out[1] = if self.cell() >= GOAL { 1.0 } else { 0.0 };
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.x;
        out[1] = if self.in_hazard() { 1.0 } else { 0.0 };
    }
}
