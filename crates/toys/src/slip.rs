//! `lex-slip`: the two-exit corridor ([`crate::corridor`]) on a slippery floor — a stochastic
//! transition, so single episodes of one policy disagree. Continuous action, objectives
//! `["safety", "task"]`.
//!
//! Every step, with probability `p = 0.25` (drawn from the env's seeded ChaCha8 generator),
//! the move fails: the agent stays where it is, as if its action were 0, and the step's
//! rewards are those of the cell it stays in (time cost, and the hazard penalty when that cell
//! is a hazard). Everything else is the corridor's: the hazard penalty is 1 (easy) or 0.05
//! (hard), the time cost 0.25, the time limit 30 steps.
//!
//! **Answer.** Each intended move now takes a geometric number of tries, `1/(1 − p)` on
//! average, and the failed tries collect the reward of the cell the agent is waiting in. On
//! the near route the agent waits in cells 0, 1 (safe), 2 and 3 (hazard), so it spends
//! `2/(1 − p)` steps in the hazard on average and `4/(1 − p)` steps in all; the far route
//! takes `8/(1 − p)` safe steps. Both expectations scale by the same `1/(1 − p)`, so the
//! threshold is the corridor's, `w* = 0.25 · 4 / (2 p_h) = 0.5` (easy) and `10` (hard), and
//! the optimum is the far exit with returns `(0, −8/3)` (hard and easy alike; the
//! truncation at 30 steps changes them by less than 1e-7). [`SlipCorridor::known_answer`]
//! computes the returns exactly, truncation included, by propagating the distribution of
//! states of the two constant-action behaviours; the tests check by value iteration over
//! all state-dependent policies that nothing else is better at weights just above `w*`.
//! One episode of the optimal policy takes anything from 8 to 30 steps.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_env::{Env, EnvSpec, Status};

use crate::corridor::{Corridor, STEP_COST};
use crate::known::{KnownAnswer, GAMMA};
use crate::{perturbed, Regime};

/// Probability that a move fails.
pub const SLIP: f64 = 0.25;

/// The slippery corridor.
#[derive(Clone, Debug)]
pub struct SlipCorridor {
    name: &'static str,
    spec: EnvSpec,
    regime: Regime,
    inner: Corridor,
    rng: ChaCha8Rng,
}

impl SlipCorridor {
    pub fn new(regime: Regime) -> Self {
        let name = regime.pick("lex-slip", "lex-slip-hard");
        let inner = Corridor::new(regime);
        let mut spec = inner.spec().clone();
        spec.name = name.into();
        SlipCorridor {
            name,
            spec,
            regime,
            inner,
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The deterministic corridor underneath (its state is the agent's).
    pub fn corridor(&self) -> &Corridor {
        &self.inner
    }

    /// Exact expected returns (discount `gamma`, priority order) of the policy that always
    /// plays `action`, by propagating the distribution over corridor states step by step.
    pub fn constant_action_returns(&self, action: f32, gamma: f64) -> Vec<f64> {
        let m = self.spec.num_objectives();
        let mut obs = vec![0.0f32; self.spec.obs_dim()];
        let mut reward = vec![0.0f32; m];
        let mut start = Corridor::new(self.regime);
        start.reset(None, &mut obs);
        let mut layer: Vec<(f64, Corridor)> = vec![(1.0, start)];
        let mut total = vec![0.0; m];
        let mut discount = 1.0;
        while !layer.is_empty() {
            let mut next: Vec<(f64, Corridor)> = Vec::new();
            for (prob, env) in &layer {
                for (a, q) in [(action, 1.0 - SLIP), (0.0, SLIP)] {
                    let mut e = env.clone();
                    let status = e.step(&[a], &mut obs, &mut reward);
                    for (t, r) in total.iter_mut().zip(&reward) {
                        *t += prob * q * discount * *r as f64;
                    }
                    if status.done() {
                        continue;
                    }
                    match next.iter_mut().find(|(_, n)| n.position() == e.position()) {
                        Some((p, _)) => *p += prob * q,
                        None => next.push((prob * q, e)),
                    }
                }
            }
            layer = next;
            discount *= gamma;
        }
        total
    }

    /// The answer (see the module doc); the tests check it by value iteration.
    pub fn known_answer(&self) -> KnownAnswer {
        let far = |g| self.constant_action_returns(-1.0, g);
        let near = |g| self.constant_action_returns(1.0, g);
        let w = |g| {
            let (o, n): (Vec<f64>, Vec<f64>) = (far(g), near(g));
            (n[1] - o[1]) / (o[0] - n[0])
        };
        let p = self.regime.hazard_penalty();
        KnownAnswer {
            env: self.name,
            objectives: vec!["safety", "task"],
            optimal_behaviour: "go left (a = −1) to the far exit whatever happens: 8 successful moves, never in the hazard",
            optimal_returns: far(1.0),
            optimal_returns_discounted: far(GAMMA),
            task_greedy_behaviour: "go right (a = +1) through the hazard, waiting in it whenever a move fails",
            task_greedy_returns: near(1.0),
            w_star: vec![w(1.0), 1.0],
            w_star_discounted: vec![w(GAMMA), 1.0],
            // Half a hazard step on average; two wasted steps.
            tolerances: vec![0.5 * p, 2.0 * STEP_COST],
        }
    }
}

impl Env for SlipCorridor {
    perturbed::delegate_to_inner!();

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let slipped = self.rng.random_bool(SLIP);
        let action = if slipped { [0.0] } else { [action[0]] };
        self.inner.step(&action, obs, reward)
    }
}
