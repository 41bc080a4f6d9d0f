//! Lexicographic coefficients and the Lagrange multipliers that move them (DESIGN.md §4).
//!
//! Objectives are indexed here in **priority order** (0 = highest). With `m` objectives,
//! multipliers `λ_j ≥ 0` for `j < m−1` and base weights `β` (default `β_j = m − j`):
//!
//! ```text
//! c_j = β_j + λ_j · Σ_{k>j} β_k      (j < m−1)
//! c_{m−1} = β_{m−1}
//! ```
//!
//! Once per rollout each multiplier receives a *signal* that says how objective `j` is doing:
//!
//! * [`Signal::Loss`] — the paper's rule: the signal is objective `j`'s surrogate loss `K_j`,
//!   and `λ_j ← max(0, λ_j + η_t (K_j − k̄_j − τ_t))`, `k̄_j` the mean of the last `b_s` losses.
//! * [`Signal::Return`] (default) — *safety first, then relax*: multipliers start high
//!   (`lambda_init`), so the policy first learns the highest-priority objectives; the signal
//!   is objective `j`'s recent mean episode return, compared with the best recent mean seen so
//!   far. While it is within `τ` of its best, `λ_j` shrinks by a factor `(1 − η)`; when it falls
//!   further below, `λ_j` grows in proportion to the shortfall:
//!   `λ_j ← max(0, λ_j + η_t (λ_j + 1) · clamp(shortfall − τ_t, −1, 4))`. It settles where
//!   relaxing further would start to cost objective `j` — just above the smallest weight that
//!   still protects it, which is what an embedding needs (and what the binary search of
//!   Approximate Embedding looks for).
//!
//! With `scale_free`, differences and `τ` are measured in units of the signal buffer's
//! standard deviation (floored at 1 % of its mean magnitude), so one `η` fits rewards near 1
//! and the driving task's −2000 penalty alike. Warm-up: no step until the buffer is half
//! full. `τ_t` moves linearly from `tau0` to `tau_final` over the first `tau_anneal_frac` of
//! training; `η_t = η / (1 + t/η_decay_updates)` when a decay is set.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

/// What drives the multipliers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Signal {
    /// The paper's surrogate-loss rule.
    Loss,
    /// Recent episode returns against their running best.
    Return,
}

/// How the per-objective advantages become the actor's loss.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Combine {
    /// One clipped surrogate on `Σ_j c_j A_j / Z` — exactly PPO on the scalarised reward.
    Advantage,
    /// The paper's Eq. 1: `Σ_j c_j K_j`, each objective clipped on its own.
    Surrogate,
}

/// LPPO settings (the `[lppo]` config section).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct LppoConfig {
    /// Objective names, highest priority first; empty = the env's own order.
    pub order: Vec<String>,
    /// Base weights in priority order; empty = `β_j = m − j`.
    pub beta: Vec<f64>,
    pub signal: Signal,
    pub combine: Combine,
    /// Multiplier learning rate `η`.
    pub eta: f64,
    /// If > 0, `η_t = η / (1 + t / eta_decay_updates)` (two-timescale schedule).
    pub eta_decay_updates: f64,
    /// Signal buffer length `b_s`.
    pub buffer_size: usize,
    /// Initial tolerance `τ_0`.
    pub tau0: f64,
    /// Tolerance once annealed (the paper anneals to 0).
    pub tau_final: f64,
    /// Fraction of training over which `τ` moves from `tau0` to `tau_final`.
    pub tau_anneal_frac: f64,
    /// Initial multipliers `λ_j` (the same for every `j`).
    pub lambda_init: f64,
    /// Measure steps and `τ` in units of the signal buffer's standard deviation.
    pub scale_free: bool,
    /// Fraction of the last updates whose coefficients are averaged into the final ones.
    pub final_average_frac: f64,
}

impl Default for LppoConfig {
    fn default() -> Self {
        LppoConfig {
            order: Vec::new(),
            beta: Vec::new(),
            signal: Signal::Return,
            combine: Combine::Advantage,
            eta: 0.05,
            eta_decay_updates: 0.0,
            buffer_size: 20,
            tau0: 1.0,
            tau_final: 1.0,
            tau_anneal_frac: 0.5,
            lambda_init: 20.0,
            scale_free: true,
            final_average_frac: 0.05,
        }
    }
}

impl LppoConfig {
    pub fn validate(&self, m: usize) -> Result<(), String> {
        if !self.beta.is_empty() && self.beta.len() != m {
            return Err(format!(
                "lppo.beta has {} values; this env has {m} objectives",
                self.beta.len()
            ));
        }
        if self.beta.iter().any(|b| !(b.is_finite() && *b > 0.0)) {
            return Err("lppo.beta values must be finite and > 0".into());
        }
        if self.buffer_size < 2 {
            return Err("lppo.buffer_size must be at least 2".into());
        }
        for (key, v) in [
            ("lppo.eta", self.eta),
            ("lppo.tau0", self.tau0),
            ("lppo.tau_final", self.tau_final),
            ("lppo.lambda_init", self.lambda_init),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{key} = {v} must be a finite number ≥ 0"));
            }
        }
        for (key, v) in [
            ("lppo.tau_anneal_frac", self.tau_anneal_frac),
            ("lppo.final_average_frac", self.final_average_frac),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{key} = {v} is outside [0, 1]"));
            }
        }
        Ok(())
    }
}

/// The lexicographic coefficient formula, in priority order.
pub fn coefficients(beta: &[f64], lambdas: &[f64]) -> Vec<f64> {
    let m = beta.len();
    (0..m)
        .map(|j| {
            if j + 1 < m {
                beta[j] + lambdas[j] * beta[j + 1..].iter().sum::<f64>()
            } else {
                beta[j]
            }
        })
        .collect()
}

/// The multipliers' state (saved in checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Multipliers {
    pub beta: Vec<f64>,
    pub lambdas: Vec<f64>,
    buffers: Vec<VecDeque<f64>>,
    best: Vec<Option<f64>>,
    updates: u64,
}

/// What one multiplier update did, for logging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MultiplierStep {
    pub tau: f64,
    pub eta: f64,
    /// The signal each multiplier received (NaN where none was available).
    pub signals: Vec<f64>,
}

impl Multipliers {
    pub fn new(m: usize, cfg: &LppoConfig) -> Self {
        let beta = if cfg.beta.is_empty() {
            (0..m).map(|j| (m - j) as f64).collect()
        } else {
            cfg.beta.clone()
        };
        let k = m.saturating_sub(1);
        Multipliers {
            beta,
            lambdas: vec![cfg.lambda_init; k],
            buffers: vec![VecDeque::new(); k],
            best: vec![None; k],
            updates: 0,
        }
    }

    /// Current coefficients in priority order.
    pub fn coefficients(&self) -> Vec<f64> {
        coefficients(&self.beta, &self.lambdas)
    }

    /// The tolerance at `progress` ∈ [0, 1] of training.
    pub fn tau(cfg: &LppoConfig, progress: f64) -> f64 {
        let done = if cfg.tau_anneal_frac <= 0.0 {
            1.0
        } else {
            (progress / cfg.tau_anneal_frac).min(1.0)
        };
        cfg.tau0 + (cfg.tau_final - cfg.tau0) * done
    }

    /// One update. `signals[j]` (priority order, `j < m−1`) is "how bad objective j is doing":
    /// the surrogate loss `K_j` for [`Signal::Loss`], the negated recent mean return for
    /// [`Signal::Return`]; NaN means no signal this time (e.g. no episode finished yet).
    pub fn update(&mut self, cfg: &LppoConfig, signals: &[f64], progress: f64) -> MultiplierStep {
        let tau = Self::tau(cfg, progress);
        let eta = if cfg.eta_decay_updates > 0.0 {
            cfg.eta / (1.0 + self.updates as f64 / cfg.eta_decay_updates)
        } else {
            cfg.eta
        };
        self.updates += 1;
        for (j, &signal) in signals.iter().enumerate().take(self.lambdas.len()) {
            if !signal.is_finite() {
                continue;
            }
            let buf = &mut self.buffers[j];
            buf.push_back(signal);
            if buf.len() > cfg.buffer_size {
                buf.pop_front();
            }
            if buf.len() * 2 < cfg.buffer_size {
                continue; // warm-up
            }
            let mean = buf.iter().sum::<f64>() / buf.len() as f64;
            let var = buf.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / buf.len() as f64;
            let scale = if cfg.scale_free {
                let magnitude = buf.iter().map(|x| x.abs()).sum::<f64>() / buf.len() as f64;
                var.sqrt().max(0.01 * magnitude).max(1e-8)
            } else {
                1.0
            };
            let lambda = &mut self.lambdas[j];
            match cfg.signal {
                Signal::Loss => {
                    *lambda = (*lambda + eta * ((signal - mean) / scale - tau)).max(0.0);
                }
                Signal::Return => {
                    // signal = −return: the best is the smallest signal seen so far.
                    let best = self.best[j].map_or(signal, |b: f64| b.min(signal));
                    self.best[j] = Some(best);
                    let shortfall = (signal - best) / scale;
                    let step = (shortfall - tau).clamp(-1.0, 4.0);
                    *lambda = (*lambda + eta * (*lambda + 1.0) * step).max(0.0);
                }
            }
        }
        MultiplierStep {
            tau,
            eta,
            signals: signals.to_vec(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficient_formula_matches_hand_values() {
        assert_eq!(coefficients(&[2.0, 1.0], &[0.0]), vec![2.0, 1.0]);
        assert_eq!(coefficients(&[2.0, 1.0], &[3.5]), vec![5.5, 1.0]);
        // m = 3: c0 = 3 + λ0·(2+1), c1 = 2 + λ1·1, c2 = 1
        assert_eq!(
            coefficients(&[3.0, 2.0, 1.0], &[1.0, 0.5]),
            vec![6.0, 2.5, 1.0]
        );
    }

    fn loss_cfg() -> LppoConfig {
        LppoConfig {
            signal: Signal::Loss,
            scale_free: false,
            eta: 0.1,
            buffer_size: 4,
            tau0: 0.0,
            tau_final: 0.0,
            lambda_init: 0.0,
            ..LppoConfig::default()
        }
    }

    #[test]
    fn warm_up_holds_until_buffer_half_full() {
        let cfg = loss_cfg();
        let mut mult = Multipliers::new(2, &cfg);
        mult.update(&cfg, &[10.0], 0.0);
        assert_eq!(
            mult.lambdas,
            vec![0.0],
            "one value in a buffer of 4: still warming up"
        );
        mult.update(&cfg, &[12.0], 0.0); // buffer [10, 12], mean 11, step 12 − 11 = 1
        assert!((mult.lambdas[0] - 0.1).abs() < 1e-12);
    }

    #[test]
    fn multiplier_is_clamped_at_zero() {
        let cfg = loss_cfg();
        let mut mult = Multipliers::new(2, &cfg);
        for k in [10.0, 5.0, 1.0, 0.0] {
            mult.update(&cfg, &[k], 0.0);
        }
        assert_eq!(
            mult.lambdas,
            vec![0.0],
            "falling losses push λ below 0: clamped"
        );
    }

    #[test]
    fn tolerance_anneals_linearly_and_blocks_small_rises() {
        let cfg = LppoConfig {
            tau0: 2.0,
            tau_anneal_frac: 0.5,
            ..loss_cfg()
        };
        assert_eq!(Multipliers::tau(&cfg, 0.0), 2.0);
        assert_eq!(Multipliers::tau(&cfg, 0.25), 1.0);
        assert_eq!(Multipliers::tau(&cfg, 0.5), 0.0);
        assert_eq!(Multipliers::tau(&cfg, 0.9), 0.0);
        let mut mult = Multipliers::new(2, &cfg);
        mult.update(&cfg, &[0.0], 0.0);
        mult.update(&cfg, &[2.0], 0.0); // excess 1 < τ = 2 → no rise
        assert_eq!(mult.lambdas, vec![0.0]);
        mult.update(&cfg, &[6.0], 0.5); // mean 8/3, excess 10/3, τ = 0
        assert!((mult.lambdas[0] - 0.1 * (6.0 - 8.0 / 3.0)).abs() < 1e-12);
    }

    #[test]
    fn return_signal_rises_while_below_best_and_ignores_missing_values() {
        let cfg = LppoConfig {
            signal: Signal::Return,
            ..loss_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        // signal = −return: returns 5, 5, 3 → signals −5, −5, −3
        mult.update(&cfg, &[-5.0], 0.0);
        mult.update(&cfg, &[f64::NAN], 0.0);
        mult.update(&cfg, &[-5.0], 0.0);
        assert_eq!(mult.lambdas, vec![0.0], "at its best: no rise");
        mult.update(&cfg, &[-3.0], 0.0);
        assert!(
            (mult.lambdas[0] - 0.1 * 2.0).abs() < 1e-12,
            "2 below its best"
        );
    }

    #[test]
    fn scale_free_step_is_in_buffer_std_units() {
        let cfg = LppoConfig {
            scale_free: true,
            ..loss_cfg()
        };
        let mut a = Multipliers::new(2, &cfg);
        let mut b = Multipliers::new(2, &cfg);
        for k in [1.0, 3.0, 2.0, 5.0] {
            a.update(&cfg, &[k], 0.0);
            b.update(&cfg, &[1000.0 * k], 0.0);
        }
        assert!(a.lambdas[0] > 0.0);
        assert!(
            (a.lambdas[0] - b.lambdas[0]).abs() < 1e-9,
            "same λ whatever the reward scale"
        );
    }

    #[test]
    fn return_signal_relaxes_a_high_multiplier_while_the_objective_holds() {
        let cfg = LppoConfig {
            signal: Signal::Return,
            lambda_init: 10.0,
            tau0: 1.0,
            tau_final: 1.0,
            ..loss_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        mult.update(&cfg, &[-5.0], 0.0); // warm-up
        mult.update(&cfg, &[-5.0], 0.0); // at its best: step −τ = −1 → λ·(1 − η) − η
        assert!(
            (mult.lambdas[0] - (10.0 - 0.1 * 11.0)).abs() < 1e-12,
            "{:?}",
            mult.lambdas
        );
        mult.update(&cfg, &[-1.0], 0.0); // 4 below its best: step clamp(4 − 1) = 3
        assert!(
            (mult.lambdas[0] - (8.9 + 0.1 * 9.9 * 3.0)).abs() < 1e-12,
            "{:?}",
            mult.lambdas
        );
    }
}
