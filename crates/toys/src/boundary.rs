//! `lex-boundary`: drive to a goal as fast as a speed limit allows; the lexicographic optimum
//! lies exactly on the edge of the safe set. Continuous action, objectives `["safety", "task"]`.
//!
//! The agent starts at `x = 0` and moves by its action `a ∈ [−1, 1]` each step
//! (`x ← x + a`); reaching `x ≥ D = 12.5` ends the episode (terminated), and it is truncated
//! after 100 steps.
//!
//! * task: −1 per step (a time cost);
//! * safety: `−k · max(0, |a| − v)` per step, the speed limit `v = 0.5`: no penalty up to the
//!   limit, linear beyond it;
//! * on the step that reaches the goal both rewards are scaled by the fraction
//!   `f = (D − x)/a` of the step that was needed, so time and penalty are charged per unit of
//!   distance and no speed gains from rounding.
//!
//! Observation `[x / D, t / 100]`. Regimes: `k = 2.5` (easy), `0.25` (hard), and `20` for
//! `lex-boundary-low`, whose threshold lies far below the trainer's floor `β₁/β₂ = 2`.
//!
//! **Answer.** An episode that reaches the goal covers distance `D` with steps of progress
//! `a_t`; one of speed `a > 0` costs, under the weights `(w, 1)`, `g(a) = (1 + w k (a − v)⁺)/a`
//! per unit of distance (the final step's fraction scales cost and progress alike), and
//! steps with `a ≤ 0` cost time without progress. So the scalarised return is at most
//! `−D · min_a g(a)`, reached by driving at the minimising speed throughout. Below the limit
//! `g = 1/a` falls with `a`, and above it `g(a) = w k + (1 − w k v)/a` is monotone, so the
//! minimum is at `a = v` (`g = 1/v = 2`) or `a = 1` (`g = 1 + w k (1 − v)`): the limit wins iff
//! `w > w* = 1 / (k v) = 2/k`, i.e. `w* = 0.8` (easy), `8` (hard), `0.1` (low). Not reaching
//! the goal costs at least 100 > 25. Every constant speed in `[v, 1]` gives returns on the
//! straight line through the two answers (both are affine in `1/a`), so the front is that
//! segment and every exchange rate along it is `w*`. Discounted with γ the segment bends, and
//! the steepest rate is the local one at the optimum (a faster last step), again `1/(k v)`.
//!
//! * lexicographic optimum: `a = v` throughout, 25 steps, returns `(0, −25)`;
//! * task-greedy: `a = 1`, 12.5 steps, returns `(−6.25 k, −12.5)`.
//!
//! A Gaussian policy whose mean sits at the limit crosses it with half its samples, so a
//! noisy learner near the optimum always pays some penalty: the difficulty the toy is for.

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::exact::geometric;
use crate::known::{KnownAnswer, GAMMA};
use crate::Regime;

/// The speed limit `v`.
pub const LIMIT: f64 = 0.5;
/// Distance to the goal.
pub const DISTANCE: f64 = 12.5;
/// Time cost per step (task objective).
pub const STEP_COST: f64 = 1.0;
/// Time limit.
pub const MAX_STEPS: usize = 100;

/// The speed-limit road.
#[derive(Clone, Debug)]
pub struct Boundary {
    name: &'static str,
    spec: EnvSpec,
    penalty: f64,
    x: f64,
    t: usize,
    excess: f64,
}

impl Boundary {
    /// `lex-boundary` (easy, `w* = 0.8`) or `lex-boundary-hard` (`w* = 8`).
    pub fn new(regime: Regime) -> Self {
        match regime {
            Regime::Easy => Self::with_penalty("lex-boundary", 2.5),
            Regime::Hard => Self::with_penalty("lex-boundary-hard", 0.25),
        }
    }

    /// `lex-boundary-low`: `w* = 0.1`, far below the trainer's floor.
    pub fn low() -> Self {
        Self::with_penalty("lex-boundary-low", 20.0)
    }

    fn with_penalty(name: &'static str, penalty: f64) -> Self {
        let spec = EnvSpec {
            name: name.into(),
            observation: Space::Box {
                low: vec![-8.0, 0.0],
                high: vec![1.0, 1.0],
            },
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["safety".into(), "task".into()],
            metrics: vec!["excess_speed".into(), "reached_goal".into()],
            step_info: vec!["x".into(), "excess_speed".into()],
            max_episode_steps: Some(MAX_STEPS),
        };
        Boundary {
            name,
            spec,
            penalty,
            x: 0.0,
            t: 0,
            excess: 0.0,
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

    /// Speeding so far in this episode, `Σ_t (|a_t| − v)⁺` (the last step's by its fraction).
    pub fn excess(&self) -> f64 {
        self.excess
    }

    /// The fine `k` per unit of speeding.
    pub fn penalty(&self) -> f64 {
        self.penalty
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = (self.x / DISTANCE) as f32;
        obs[1] = self.t as f32 / MAX_STEPS as f32;
    }

    /// The answer the tests prove (see the module doc).
    pub fn known_answer(&self) -> KnownAnswer {
        let k = self.penalty;
        // With discounting the front bends, and its steepest rate is the local one at the
        // optimum (speeding up over the last step), which is again 1/(k v).
        let w_star = 1.0 / (k * LIMIT);
        let greedy_safety = -k * (1.0 - LIMIT) * DISTANCE;
        KnownAnswer {
            env: self.name,
            objectives: vec!["safety", "task"],
            optimal_behaviour: "drive exactly at the speed limit (a = 0.5): 25 steps, no penalty",
            optimal_returns: vec![0.0, -DISTANCE / LIMIT * STEP_COST],
            optimal_returns_discounted: vec![0.0, -STEP_COST * geometric(GAMMA, 25)],
            task_greedy_behaviour:
                "drive at full speed (a = 1): 12.5 steps, 0.5 over the limit each",
            task_greedy_returns: vec![greedy_safety, -DISTANCE * STEP_COST],
            w_star: vec![w_star, 1.0],
            w_star_discounted: vec![w_star, 1.0],
            // 5 % of the greedy penalty (a mean excess of 0.025 at the limit); two steps.
            tolerances: vec![-0.05 * greedy_safety, 2.0 * STEP_COST],
        }
    }
}

impl Env for Boundary {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.f64(self.x).u64(self.t as u64).f64(self.excess);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.x = r.f64()?;
        self.t = r.u64()? as usize;
        self.excess = r.f64()?;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) {
        self.x = 0.0;
        self.t = 0;
        self.excess = 0.0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let a = action[0] as f64;
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        let terminated = self.x + a >= DISTANCE;
        // The fraction of this step needed to reach the goal.
        let fraction = if terminated {
            ((DISTANCE - self.x) / a).clamp(0.0, 1.0)
        } else {
            1.0
        };
        let excess = (a.abs() - LIMIT).max(0.0) * fraction;
        self.x += a;
        self.t += 1;
        self.excess += excess;
        reward[0] = (-self.penalty * excess) as f32;
        reward[1] = (-STEP_COST * fraction) as f32;
        self.write_obs(obs);
        Status {
            terminated,
            truncated: !terminated && self.t >= MAX_STEPS,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.excess;
        out[1] = if self.x >= DISTANCE { 1.0 } else { 0.0 };
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.x;
        out[1] = self.excess;
    }
}
