//! What the two detour toys share (`lex-corridor` and `lex-grid`: the optimum goes the long way
//! round a hazard that the task-greedy route crosses): the form of their known answer, and a
//! step's rewards and end.

use se_env::Status;

use crate::exact::{at_steps, geometric};
use crate::known::{KnownAnswer, GAMMA};

/// The two routes of a detour toy, in words and in steps: the optimum round the hazard and
/// the task-greedy one through it (in the hazard at its 0-based steps `hazard_at`); and how
/// many steps an optimal policy may waste.
pub(crate) struct Detour {
    pub optimal: &'static str,
    pub optimal_steps: usize,
    pub greedy: &'static str,
    pub greedy_steps: usize,
    pub hazard_at: [usize; 2],
    pub wasted_steps: f64,
}

impl Detour {
    /// The answer of the toy `env` (safety, task) with these routes, where every step costs
    /// `step_cost` on the task and every step in the hazard `penalty` on safety. `w*` is the
    /// safety weight at which the two routes tie; the tolerances are half a hazard step and
    /// `wasted_steps` steps.
    pub(crate) fn known_answer(
        &self,
        env: &'static str,
        step_cost: f64,
        penalty: f64,
    ) -> KnownAnswer {
        let (c, p) = (step_cost, penalty);
        let (long, short, hazard) = (self.optimal_steps, self.greedy_steps, self.hazard_at);
        let w = |gamma: f64| {
            c * (geometric(gamma, long) - geometric(gamma, short)) / (p * at_steps(gamma, hazard))
        };
        KnownAnswer {
            env,
            objectives: vec!["safety", "task"],
            optimal_behaviour: self.optimal,
            optimal_returns: vec![0.0, -(long as f64) * c],
            optimal_returns_discounted: vec![0.0, -c * geometric(GAMMA, long)],
            task_greedy_behaviour: self.greedy,
            task_greedy_returns: vec![-(hazard.len() as f64) * p, -(short as f64) * c],
            w_star: vec![w(1.0), 1.0],
            w_star_discounted: vec![w(GAMMA), 1.0],
            tolerances: vec![0.5 * p, self.wasted_steps * c],
        }
    }
}

/// A step's rewards after the move: `−penalty` on safety in the hazard (counted in
/// `hazard_steps`), `−step_cost` on the task.
pub(crate) fn rewards(
    in_hazard: bool,
    penalty: f64,
    step_cost: f64,
    hazard_steps: &mut usize,
    reward: &mut [f32],
) {
    if in_hazard {
        *hazard_steps += 1;
    }
    reward[0] = if in_hazard { -penalty as f32 } else { 0.0 };
    reward[1] = -step_cost as f32;
}

/// How step `t` ends: `terminated`, else truncated once `t` reaches `max_steps`.
pub(crate) fn status(terminated: bool, t: usize, max_steps: usize) -> Status {
    Status {
        terminated,
        truncated: !terminated && t >= max_steps,
    }
}
