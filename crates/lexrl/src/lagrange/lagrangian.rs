//! The Lagrangian rule (`signal = "lagrangian"`): PPO-Lagrangian, the constrained-RL baseline
//! Safety Embedding is compared with, not a way to design weights.
//!
//! Constrained RL asks for the most reward at an episode cost of at most a limit `d`
//! (`lppo.cost_limit`; OmniSafe's Safety-Gymnasium benchmark uses 25). With the cost as a
//! higher-priority objective whose per-step reward is `−cost` (the bridge's `safety`), the
//! episode cost is `J_c = −J_j` and the problem is `max J_task s.t. J_c ≤ d`. Its Lagrangian
//! `J_task − λ (J_c − d)` is what the policy climbs for a fixed `λ ≥ 0`, which is PPO on the
//! reward `task − λ·cost` — here the combined advantage with the weight `w_j = λ` on objective
//! `j` (task weight 1). The multiplier climbs the dual:
//!
//! ```text
//! e_j = clamp((J_c − d) / max(d, 1), −1, 1)      J_c: the mean cost of the rollout's episodes
//! λ_j ← max(0, λ_j + η_t · e_j)
//! ```
//!
//! so `λ` grows while the episodes cost more than the limit and shrinks back to 0 while they
//! cost less. Only episodes that finished in the rollout count; a rollout without one leaves
//! `λ` where it is (its signal is NaN). The error is clipped because OmniSafe moves `λ` with
//! Adam, whose step is about its learning rate (0.035) whatever the size of `J_c − d`: a
//! cheetah 900 over the limit and one 1 over it move `λ` by the same step, and a plain
//! gradient step on the raw excess would throw `λ` to hundreds on the first rollout.
//!
//! **Normalisation.** OmniSafe divides `A_r − λ A_c` by `1 + λ` so the step size does not grow
//! with `λ`. The actor here divides the combined advantage by its own batch standard deviation
//! (`ppo.normalize_advantage`, on by default), which removes any common factor such as
//! `1 + λ`; with it off, the scale grows with `λ`. Unlike OmniSafe, which standardises the
//! reward and cost advantages separately before combining them, the advantages are combined
//! in raw units, so `λ` is the textbook multiplier: reward given up per unit of cost.
//!
//! **Settings.** `cost_limit` (required), `lambda_init` (the start; OmniSafe: 0.001), `eta`
//! (the multiplier's learning rate per update; OmniSafe: 0.035 per epoch of 20 000 steps), and
//! `floor = [0.0, …]`, which this rule requires: its weight is the multiplier itself and must be
//! free to reach 0. No probe, no restart, no threshold estimate: the run's result is its policy.
//! The state is `λ` alone, which the checkpoint's coefficients already hold.

use crate::lagrange::LppoConfig;

use super::{Coefficients, Evidence, Moment, Rule};

/// The Lagrangian rule: its cost limit (the multipliers live in the coefficients).
#[derive(Clone, Debug, PartialEq)]
pub struct Lagrangian {
    limit: f64,
}

impl Lagrangian {
    /// Priority `j`'s clipped constraint error over `episodes` (return vectors in priority
    /// order); NaN without episodes.
    fn error(&self, episodes: &[Vec<f64>], j: usize) -> f64 {
        if episodes.is_empty() {
            return f64::NAN;
        }
        let cost = -episodes.iter().map(|e| e[j]).sum::<f64>() / episodes.len() as f64;
        ((cost - self.limit) / self.limit.max(1.0)).clamp(-1.0, 1.0)
    }
}

impl Rule for Lagrangian {
    fn check(cfg: &LppoConfig) -> Result<(), String> {
        let Some(limit) = cfg.cost_limit else {
            return Err(
                "signal = \"lagrangian\" needs lppo.cost_limit: the largest mean episode cost allowed (e.g. 25, OmniSafe's limit on Safety-Gymnasium)".into(),
            );
        };
        if !(limit.is_finite() && limit >= 0.0) {
            return Err(format!(
                "lppo.cost_limit = {limit} must be a finite episode cost ≥ 0"
            ));
        }
        if cfg.floor.is_empty() || cfg.floor.iter().any(|&f| f != 0.0) {
            return Err(format!(
                "signal = \"lagrangian\" needs lppo.floor = [0.0] (one 0 per higher priority; got {:?}): its weight is the Lagrange multiplier itself, which must be free to fall to 0",
                cfg.floor
            ));
        }
        Ok(())
    }

    /// Every weight starts at `lambda_init` (the multiplier, not the lexicographic `λ`).
    fn new(cfg: &LppoConfig, coefficients: &mut Coefficients) -> Self {
        let k = coefficients.lambdas().len();
        coefficients.set_weights(&vec![cfg.lambda_init; k]);
        Lagrangian {
            limit: cfg.cost_limit.unwrap_or(0.0),
        }
    }

    /// One dual step on the rollout's finished episodes; returns the constraint errors.
    fn update(&mut self, c: &mut Coefficients, evidence: &Evidence, now: Moment) -> Vec<f64> {
        let mut weights = c.weights();
        let errors: Vec<f64> = (0..weights.len())
            .map(|j| self.error(&evidence.episode_returns, j))
            .collect();
        for (w, e) in weights.iter_mut().zip(&errors) {
            if e.is_finite() {
                *w = (*w + now.eta * e).max(0.0);
            }
        }
        c.set_weights(&weights);
        errors
    }
}

#[cfg(test)]
mod tests {
    use crate::lagrange::LppoConfig;
    use crate::lagrange::{Evidence, Multipliers, Signal};

    fn lagrangian_cfg() -> LppoConfig {
        LppoConfig {
            signal: Signal::Lagrangian,
            cost_limit: Some(25.0),
            floor: vec![0.0],
            lambda_init: 0.001,
            eta: 0.035,
            ..LppoConfig::default()
        }
    }

    /// One update on episodes that cost `costs` (safety return `−cost`, task 1).
    fn update(mult: &mut Multipliers, costs: &[f64]) -> Vec<f64> {
        let evidence = Evidence {
            episode_returns: costs.iter().map(|c| vec![-c, 1.0]).collect(),
            ..Evidence::default()
        };
        mult.update(&evidence, 0.0, 0.0).signals
    }

    fn weight(mult: &Multipliers) -> f64 {
        let c = mult.coefficients();
        c[0] / c[1]
    }

    #[test]
    fn the_multiplier_starts_at_lambda_init_rises_over_the_limit_and_falls_to_zero_under_it() {
        let mut mult = Multipliers::new(2, &lagrangian_cfg());
        assert!((weight(&mult) - 0.001).abs() < 1e-12);
        // Mean cost 900: far over the limit, one clipped step up.
        let e = update(&mut mult, &[800.0, 1000.0]);
        assert_eq!(e, vec![1.0]);
        assert!((weight(&mult) - 0.036).abs() < 1e-12, "{}", weight(&mult));
        // 30: over the limit by a fifth of it.
        update(&mut mult, &[30.0]);
        assert!((weight(&mult) - (0.036 + 0.035 * 0.2)).abs() < 1e-12);
        // No finished episode: no evidence, no move.
        let before = weight(&mult);
        assert!(update(&mut mult, &[])[0].is_nan());
        assert_eq!(weight(&mult), before);
        // Free of cost: one step down at a time, never below 0.
        for _ in 0..5 {
            update(&mut mult, &[0.0]);
        }
        assert_eq!(weight(&mult), 0.0);
    }

    #[test]
    fn the_rule_needs_a_cost_limit_and_a_zero_floor() {
        let no_limit = LppoConfig {
            cost_limit: None,
            ..lagrangian_cfg()
        };
        assert!(no_limit
            .validate(2)
            .unwrap_err()
            .contains("lppo.cost_limit"));
        let default_floor = LppoConfig {
            floor: vec![],
            ..lagrangian_cfg()
        };
        assert!(default_floor
            .validate(2)
            .unwrap_err()
            .contains("lppo.floor = [0.0]"));
        let negative = LppoConfig {
            cost_limit: Some(-1.0),
            ..lagrangian_cfg()
        };
        assert!(negative.validate(2).unwrap_err().contains("-1"));
        lagrangian_cfg().validate(2).unwrap();
    }
}
