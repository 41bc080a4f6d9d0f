//! `lex-corridor`: a line with two exits, the near one beyond a hazard, the far one safe.
//! Continuous action, objectives `["safety", "task"]`.
//!
//! The agent starts at `x = 0.5` and moves by its action `a ∈ [−1, 1]` each step
//! (`x ← x + a`). The line is cut into unit cells, `cell = ⌊x⌋`, and everything depends
//! only on the cell reached:
//!
//! ```text
//! cell:   −8 | −7 … −1 | 0 (start) | 1 | 2   3 | 4
//!         far exit     |           |   |hazard | near exit
//! ```
//!
//! * task: −0.25 every step (a time cost) until an exit ends the episode (terminated);
//! * safety: −p for every step that ends in a hazard cell (2 or 3): p = 1 (easy) or 0.05 (hard);
//! * the episode is truncated after 30 steps.
//!
//! Observation `[x / 8, t / 30]`. The near exit takes 4 steps, two of them in the hazard; the
//! far exit takes 8 steps and is safe.
//!
//! **Why a three-action grid solves the continuous problem exactly.** Map any trajectory
//! `x_t` to its cells `z_t = ⌊x_t⌋`. Since `|x_{t+1} − x_t| ≤ 1`, `z_{t+1} − z_t ∈ {−1, 0, 1}`,
//! so `z` is the trajectory of the integer actions `{−1, 0, 1}` from the same start, and it
//! collects exactly the same rewards and ends at the same step (both depend on the cell
//! only). So every return vector a continuous policy can achieve is achieved with actions
//! `{−1, 0, 1}`, which the tests enumerate exhaustively.

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::detour::{self, Detour};
use crate::known::KnownAnswer;
use crate::Regime;

/// The two routes (see the module doc for the layout). Near exit at full speed: cells 1, 2,
/// 3, 4, in the hazard at steps 1 and 2 (0-based); far exit at full speed: cells −1 … −8.
const DETOUR: Detour = Detour {
    optimal: "go left at full speed (a = −1) to the far exit: 8 steps, never in the hazard",
    optimal_steps: 8,
    greedy: "go right at full speed (a = +1) through the hazard to the near exit: 4 steps, 2 in the hazard",
    greedy_steps: 4,
    hazard_at: [1, 2],
    wasted_steps: 2.0,
};

/// Where every episode starts.
pub const START: f64 = 0.5;
/// Time cost per step (task objective).
pub const STEP_COST: f64 = 0.25;
/// The hazard cells `[HAZARD_FIRST, HAZARD_END)`.
pub const HAZARD_FIRST: i64 = 2;
pub const HAZARD_END: i64 = 4;
/// Reaching a cell `≥ NEAR_EXIT` ends the episode.
pub const NEAR_EXIT: i64 = 4;
/// Reaching a cell `≤ FAR_EXIT` ends the episode.
pub const FAR_EXIT: i64 = -8;
/// Time limit.
pub const MAX_STEPS: usize = 30;

/// The two-exit corridor.
#[derive(Clone, Debug)]
pub struct Corridor {
    name: &'static str,
    spec: EnvSpec,
    penalty: f64,
    x: f64,
    t: usize,
    hazard_steps: usize,
    far_exit: bool,
}

impl Corridor {
    pub fn new(regime: Regime) -> Self {
        let name = regime.pick("lex-corridor", "lex-corridor-hard");
        let spec = EnvSpec {
            name: name.into(),
            observation: Space::Box {
                low: vec![-1.0, 0.0],
                high: vec![0.625, 1.0],
            },
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["safety".into(), "task".into()],
            metrics: vec!["hazard_steps".into(), "far_exit".into()],
            step_info: vec!["x".into(), "in_hazard".into()],
            max_episode_steps: Some(MAX_STEPS),
        };
        Corridor {
            name,
            spec,
            penalty: regime.hazard_penalty(),
            x: START,
            t: 0,
            hazard_steps: 0,
            far_exit: false,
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

    fn cell(&self) -> i64 {
        self.x.floor() as i64
    }

    fn in_hazard(&self) -> bool {
        (HAZARD_FIRST..HAZARD_END).contains(&self.cell())
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = (self.x / 8.0) as f32;
        obs[1] = self.t as f32 / MAX_STEPS as f32;
    }

    /// The answer the tests prove.
    pub fn known_answer(&self) -> KnownAnswer {
        DETOUR.known_answer(self.name, STEP_COST, self.penalty)
    }
}

impl Env for Corridor {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.f64(self.x)
            .u64(self.t as u64)
            .u64(self.hazard_steps as u64)
            .bool(self.far_exit);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.x = r.f64()?;
        self.t = r.u64()? as usize;
        self.hazard_steps = r.u64()? as usize;
        self.far_exit = r.bool()?;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) {
        self.x = START;
        self.t = 0;
        self.hazard_steps = 0;
        self.far_exit = false;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let a = action[0] as f64;
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        self.x += a;
        self.t += 1;
        let hazard = self.in_hazard();
        detour::rewards(
            hazard,
            self.penalty,
            STEP_COST,
            &mut self.hazard_steps,
            reward,
        );
        let cell = self.cell();
        self.far_exit = cell <= FAR_EXIT;
        let terminated = cell >= NEAR_EXIT || self.far_exit;
        self.write_obs(obs);
        detour::status(terminated, self.t, MAX_STEPS)
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.hazard_steps as f64;
        out[1] = if self.far_exit { 1.0 } else { 0.0 };
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.x;
        out[1] = if self.in_hazard() { 1.0 } else { 0.0 };
    }
}
