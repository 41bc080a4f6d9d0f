//! Lexicographic coefficients and the Lagrange multipliers that move them (docs/design.md §4).
//!
//! Objectives are indexed here in **priority order** (0 = highest). With `m` objectives,
//! multipliers `λ_j` for `j < m−1` (≥ 0 unless `lppo.floor` is set below `β`) and base
//! weights `β` (default `β_j = m − j`):
//!
//! ```text
//! c_j = β_j + λ_j · Σ_{k>j} β_k      (j < m−1)
//! c_{m−1} = β_{m−1}
//! ```
//!
//! Once per rollout each multiplier moves, driven by one of five signals:
//!
//! * [`Signal::Constraint`] (default) — *measure two policies, then embed the trade-off*
//!   ([`constraint`]): a probe at the floor weights learns what they prefer (in the hard
//!   regime the task-greedy behaviour `G`); the networks restart and a safety-first policy
//!   at a high weight is relaxed by a PID-style Lagrangian on `J_j ≥ best J_j − ε_j` towards
//!   the cheapest behaviour that keeps the higher priorities (`S`); the threshold estimate
//!   `ŵ_j` is the exchange rate between the pooled returns of `S` and `G` — policy-level
//!   means over hundreds of episodes, with an interval — and the weight is then fixed at
//!   `max(floor_j, (1 + settle_margin)·ŵ_hi)`. Where `G` is no less safe than `S` the floor
//!   stands and is reported as such. A held policy that learned `G` gets one more network
//!   restart and a hold at `restart_boost` times the start.
//! * [`Signal::Frontier`] — *measure the trade-off, then embed it*. Every finished
//!   episode's return vector goes into an archive of the non-dominated ones. The archive's
//!   threshold weights ([`frontier_thresholds`], the same computation as `se_toys`' proved
//!   `w*`, applied to what the learner has seen) are the steepest rate at which an observed
//!   behaviour gains on the lower objectives per unit of objective `j` given up, against the
//!   lexicographically best observed episode. Each `λ_j` moves a fraction `η` of the way to
//!   the value whose weight is `max(β_j/β_{m−1}, (1 + margin)·ŵ_j)` (worked from the bottom
//!   up). The estimate is a lower bound until the competing behaviour has been *seen*, so a
//!   probe comes first: for the first `explore_frac` of training the multipliers stay at 0
//!   and the policy learns what the base coefficients `β` prefer — in the hard regime the
//!   task-greedy route, which is exactly the competitor `w*` is about. Then (`restart`) the
//!   networks are re-initialised, since a policy settled on the hazard route would not leave
//!   it, and the multipliers start at `restart_boost` times their targets and relax towards
//!   them, so the fresh policy learns the higher priorities first. With no new information
//!   (empty archive) a multiplier stays where it is.
//! * [`Signal::Loss`] — the paper's rule: the signal is objective `j`'s surrogate loss `K_j`,
//!   and `λ_j ← max(0, λ_j + η_t (K_j − k̄_j − τ_t))`, `k̄_j` the mean of the last `b_s` losses.
//! * [`Signal::Return`] — *safety first, then relax*: multipliers start high
//!   (`lambda_init`), so the policy first learns the highest-priority objectives; the signal
//!   is objective `j`'s recent mean episode return, compared with the best recent mean seen so
//!   far. While it is within `τ` of its best, `λ_j` shrinks by a factor `(1 − η)`; when it falls
//!   further below, `λ_j` grows in proportion to the shortfall:
//!   `λ_j ← max(0, λ_j + η_t (λ_j + 1) · clamp(shortfall − τ_t, −1, 4))`.
//! * [`Signal::Alignment`] — under compatible function approximation the natural gradients
//!   of objectives `j` and `k` have Fisher inner product `E[A_j A_k]`, so the combined step
//!   does not lower objective `j` at first order when `c_j E[A_j²] + Σ_{k>j} c_k E[A_j A_k]
//!   ≥ 0`; `λ_j` tracks the weight `(1 + margin)·max(0, −Σ_{k>j} w_k E[A_j A_k] / E[A_j²])`
//!   (whole-batch raw GAE advantages; no information when `E[A_j²] = 0`). This is a *local*
//!   trade-off rate: it cannot see a route change that no single-step deviation reveals.
//!
//! **Comparison.** How the rules do on the toys with known answers (`se_toys`), with the
//! command that regenerates the table, is in `docs/lppo-rules.md`. The frontier rule is
//! exact on deterministic discrete toys but reads single episodes, which is optimistic on
//! noisy ones; and a trade-off between a policy's *probability* of a bad outcome and its
//! gains elsewhere shows in no single episode. The constraint rule reads policy-level
//! means instead; its limits are in [`constraint`]'s doc.
//!
//! **Floor.** `λ_j ≥ 0` keeps `c_j ≥ β_j`, so by default no weight falls below
//! `β_j / β_{m−1}`; `lppo.floor` sets other floors (e.g. `[0.0]`), below which no rule moves a
//! weight (the multiplier may then be negative). A weight on its floor was set by the floor.
//!
//! With `scale_free`, differences and `τ` are measured in units of the signal buffer's
//! standard deviation (floored at 1 % of its mean magnitude), and the frontier's
//! `resolution` is a fraction of the spread of each objective's archived returns, so one
//! setting fits rewards near 1 and the driving task's −2000 penalty alike. Warm-up: no
//! step until the buffer is half full. `τ_t` moves linearly from `tau0` to `tau_final`
//! over the first `tau_anneal_frac` of training; `η_t = η / (1 + t/η_decay_updates)` when
//! a decay is set.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

pub mod constraint;

pub use constraint::Estimate;
use constraint::{Controller, Gains, Phase};

/// What drives the multipliers.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Signal {
    /// A Lagrangian on `J_j ≥ best J_j − ε_j`, policy-level returns with error bars, the
    /// weight moved in log space by a PID-style controller (see the module doc).
    Constraint,
    /// The paper's surrogate-loss rule.
    Loss,
    /// Recent episode returns against their running best.
    Return,
    /// The steepest trade-off rate seen between the lexicographically best episode and the
    /// episodes that gave objective `j` up (see the module doc).
    Frontier,
    /// The weight that keeps the combined natural-gradient step from lowering objective `j`
    /// at first order, from the batch's advantage second moments (see the module doc).
    Alignment,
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
    /// Initial multipliers `λ_j` (the same for every `j`); not used by [`Signal::Frontier`]
    /// with `restart`, whose probe runs at `λ = 0`.
    pub lambda_init: f64,
    /// Measure steps and `τ` in units of the signal buffer's standard deviation.
    pub scale_free: bool,
    /// Fraction of the last updates whose coefficients are averaged into the final ones.
    pub final_average_frac: f64,
    /// [`Signal::Frontier`], [`Signal::Alignment`]: the target weight is the estimated
    /// threshold times `1 + margin`.
    pub margin: f64,
    /// [`Signal::Frontier`]: returns of objective `j` closer than this count as equal —
    /// a fraction of the spread of `j`'s returns over the archive when `scale_free`,
    /// raw reward units otherwise.
    pub resolution: f64,
    /// [`Signal::Frontier`], [`Signal::Alignment`]: multipliers stay at `lambda_init` for
    /// this first fraction of training (evidence is still gathered).
    pub explore_frac: f64,
    /// [`Signal::Frontier`]: the exploration phase runs at `λ = 0`, and at its end the
    /// trainer starts learning again from freshly initialised networks (the probe's policy
    /// has settled on what the base coefficients prefer and would not leave it). The probe's
    /// env steps count in the run's budget. [`Signal::Constraint`]: the same restart after
    /// its probe; without it the probe runs on the networks the rest of training keeps.
    pub restart: bool,
    /// [`Signal::Frontier`] with `restart`: the fresh policy starts at this multiple of the
    /// target weights and relaxes towards them at rate `eta`. [`Signal::Constraint`]: the
    /// second hold (after a held policy that learned what the floor prefers) starts at this
    /// multiple of `lambda_init`'s weight.
    pub restart_boost: f64,
    /// Coefficient warm-up, in fractions of training: the actor learns with every coefficient
    /// but the lowest priority's scaled by 0 for the first `warmup_hold`, then by a factor
    /// growing linearly to 1 over `warmup_ramp` (the multipliers, their logs and the final
    /// weights are not scaled): a policy first competent at the task keeps that competence
    /// while the higher priorities take over, where one trained on large penalties from the
    /// start may learn to do nothing. Not read from `[lppo]`: a run sets both from its
    /// `[warmup]` section, the one warm-up PPO and LPPO share.
    #[serde(skip)]
    pub warmup_hold: f64,
    #[serde(skip)]
    pub warmup_ramp: f64,
    /// The lowest weight each higher priority may get (priority order, `m − 1` values,
    /// relative to the lowest priority's weight 1); empty = the base ratios `β_j / β_{m−1}`.
    /// A weight at its floor was set by this bound, not measured.
    pub floor: Vec<f64>,
    /// [`Signal::Constraint`]: the slack `ε_j` of `J_j ≥ best J_j − ε_j`, as a fraction of
    /// the spread of objective `j`'s policy-level returns seen so far.
    pub tolerance: f64,
    /// [`Signal::Constraint`]: after the probe (`explore_frac`, at the floor) and the network
    /// restart, the weights stay at their start (`lambda_init`) for this fraction of training
    /// (counted from the end of any coefficient warm-up), so the fresh policy learns the
    /// higher priorities first and `best J_j` is measured.
    pub hold_frac: f64,
    /// [`Signal::Constraint`]: at this fraction of training the estimate `ŵ_j` is read off
    /// the probe and the constrained policy (their exchange rate) and the weights are fixed
    /// at `max(floor_j, (1 + settle_margin)·ŵ_hi)` for the rest, so the policy settles on them.
    pub settle_frac: f64,
    /// [`Signal::Constraint`]: PID gains on the constraint error (in units of `ε_j`, clipped
    /// to ±1) acting on the log weight; the integral gain is `eta`.
    pub kp: f64,
    pub kd: f64,
    /// [`Signal::Constraint`]: the settled weight is `(1 + settle_margin)` times the upper end
    /// of the estimate's interval.
    pub settle_margin: f64,
    /// [`Signal::Constraint`]: the normal quantile of the one-sided bounds (policy means
    /// `± z·se`) used for `best J_j` and the constraint test.
    pub z: f64,
}

impl Default for LppoConfig {
    fn default() -> Self {
        LppoConfig {
            order: Vec::new(),
            beta: Vec::new(),
            signal: Signal::Constraint,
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
            margin: 0.2,
            resolution: 0.01,
            explore_frac: 0.2,
            restart: true,
            restart_boost: 3.0,
            warmup_hold: 0.0,
            warmup_ramp: 0.0,
            floor: Vec::new(),
            tolerance: 0.05,
            hold_frac: 0.1,
            settle_frac: 0.7,
            kp: 0.0,
            kd: 0.0,
            settle_margin: 0.5,
            z: 2.0,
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
        if !self.floor.is_empty() && self.floor.len() + 1 != m {
            return Err(format!(
                "lppo.floor has {} values; it needs one per objective but the lowest priority ({})",
                self.floor.len(),
                m.saturating_sub(1)
            ));
        }
        if self.floor.iter().any(|f| !(f.is_finite() && *f >= 0.0)) {
            return Err(format!(
                "lppo.floor = {:?}: every value must be a finite weight ≥ 0",
                self.floor
            ));
        }
        if self.buffer_size < 2 {
            return Err("lppo.buffer_size must be at least 2".into());
        }
        for (key, v) in [
            ("lppo.eta", self.eta),
            ("lppo.tau0", self.tau0),
            ("lppo.tau_final", self.tau_final),
            ("lppo.lambda_init", self.lambda_init),
            ("lppo.margin", self.margin),
            ("lppo.resolution", self.resolution),
            ("lppo.restart_boost", self.restart_boost),
            ("lppo.tolerance", self.tolerance),
            ("lppo.kp", self.kp),
            ("lppo.kd", self.kd),
            ("lppo.settle_margin", self.settle_margin),
            ("lppo.z", self.z),
        ] {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{key} = {v} must be a finite number ≥ 0"));
            }
        }
        for (key, v) in [
            ("lppo.tau_anneal_frac", self.tau_anneal_frac),
            ("lppo.final_average_frac", self.final_average_frac),
            ("lppo.explore_frac", self.explore_frac),
            ("warmup.hold", self.warmup_hold),
            ("warmup.ramp", self.warmup_ramp),
            ("lppo.hold_frac", self.hold_frac),
            ("lppo.settle_frac", self.settle_frac),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(format!("{key} = {v} is outside [0, 1]"));
            }
        }
        if self.signal == Signal::Constraint && self.tolerance <= 0.0 {
            return Err("lppo.tolerance must be > 0 for signal = \"constraint\"".into());
        }
        if self.signal == Signal::Constraint && self.explore_frac <= 0.0 {
            return Err(
                "signal = \"constraint\" with lppo.explore_frac = 0: the rule needs its probe at the floor (explore_frac > 0); without it it never measures the probe policy and its weight is always the floor".into(),
            );
        }
        if self.signal == Signal::Constraint
            && self.settle_frac + 1e-12 < self.explore_frac + self.hold_frac
        {
            return Err(format!(
                "lppo.settle_frac = {} must be at least lppo.explore_frac + lppo.hold_frac = {} (probe, then hold, then any controller, then settle)",
                self.settle_frac,
                self.explore_frac + self.hold_frac
            ));
        }
        Ok(())
    }
}

impl LppoConfig {
    /// The warm-up factor on the higher-priority coefficients at `progress` ∈ [0, 1].
    pub fn warmup_factor(&self, progress: f64) -> f64 {
        if progress < self.warmup_hold {
            0.0
        } else if self.warmup_ramp <= 0.0 {
            1.0
        } else {
            ((progress - self.warmup_hold) / self.warmup_ramp).min(1.0)
        }
    }

    /// The fractions of training at which the trainer re-initialises its networks: the end
    /// of the probe (`explore_frac`) of [`Signal::Frontier`] and [`Signal::Constraint`].
    pub fn restart_points(&self) -> Vec<f64> {
        if self.restarts_after_exploring() {
            vec![self.explore_frac]
        } else {
            Vec::new()
        }
    }

    /// Whether the rule starts with a probe at the floor for `explore_frac` of training: the
    /// frontier rule with `restart`, the constraint rule always (without `restart` the policy
    /// carries on from the probe's networks).
    pub fn probes_first(&self) -> bool {
        self.explore_frac > 0.0
            && match self.signal {
                Signal::Frontier => self.restart,
                Signal::Constraint => true,
                _ => false,
            }
    }

    /// Whether the trainer re-initialises its networks once `explore_frac` of training is done.
    pub fn restarts_after_exploring(&self) -> bool {
        self.restart
            && matches!(self.signal, Signal::Frontier | Signal::Constraint)
            && self.explore_frac > 0.0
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
    /// [`Signal::Frontier`]: the non-dominated episode return vectors seen so far
    /// (priority order).
    #[serde(default)]
    archive: Vec<Vec<f64>>,
    /// The weight floors (priority order, `m − 1` values; see [`LppoConfig::floor`]).
    #[serde(default)]
    floor: Vec<f64>,
    /// [`Signal::Constraint`]: the controller.
    #[serde(default)]
    controller: Option<Controller>,
}

/// What the multiplier rule says about one higher-priority objective's weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdReport {
    /// Priority index (0 = highest).
    pub priority: usize,
    /// The threshold estimate `ŵ_j` (lowest priority = 1); NaN (`null`) when the rule has none.
    #[serde(with = "constraint::nullable")]
    pub estimate: f64,
    /// Its interval (NaN, `null`, when the rule gives none).
    #[serde(with = "constraint::nullable")]
    pub low: f64,
    #[serde(with = "constraint::nullable")]
    pub high: f64,
    /// The weight the rule uses now.
    pub weight: f64,
    /// The lowest weight the rule may use.
    pub floor: f64,
    /// Set by the floor, not measured ([`set_by_floor`]).
    pub floored: bool,
    /// [`Signal::Constraint`], once settled: the controller's own estimate (a cross-check;
    /// NaN otherwise).
    #[serde(default)]
    pub controller: Option<Estimate>,
}

impl ThresholdReport {
    /// Whether the weight was set by its floor, by today's [`set_by_floor`] (a run's stored
    /// `floored` is the answer of the code that trained it).
    pub fn set_by_floor(&self) -> bool {
        set_by_floor(self.weight, self.estimate, self.floor)
    }
}

/// The smallest weight a multiplier rule uses: a floor of 0 (`lppo.floor = [0.0]`) means this.
pub const MIN_WEIGHT: f64 = 1e-6;

/// Whether a weight was set by its floor rather than measured: it sits on the floor (within
/// 1 %: a rule's final average may sit a hair above it; a floor of 0 is [`MIN_WEIGHT`]), or the
/// rule's own threshold estimate is at or below the floor — then the floor is the rule's
/// target, and whatever the weight still carries above it (a multiplier relaxing towards the
/// floor) is not a measurement.
pub fn set_by_floor(weight: f64, estimate: f64, floor: f64) -> bool {
    weight <= floor.max(MIN_WEIGHT) * 1.01 || estimate <= floor
}

/// What one rollout tells the multipliers, every vector in **priority order**.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evidence {
    /// Per multiplier (`j < m−1`), "how bad objective j is doing": the surrogate loss `K_j`
    /// for [`Signal::Loss`], the negated recent mean return for [`Signal::Return`]; NaN
    /// when there is none.
    pub signals: Vec<f64>,
    /// Undiscounted return vectors of the episodes that finished in this rollout.
    pub episode_returns: Vec<Vec<f64>>,
    /// `m × m` batch means `E[A_j A_k]` of the raw GAE advantages (empty when not computed).
    pub advantage_moments: Vec<Vec<f64>>,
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
        // A probe explores on the floor coefficients.
        let start = if cfg.probes_first() {
            f64::NEG_INFINITY // raised to the floor below
        } else {
            cfg.lambda_init
        };
        let floor = if cfg.floor.len() == k {
            cfg.floor.clone()
        } else {
            (0..k).map(|j| beta[j] / beta[m - 1]).collect()
        };
        let mut mult = Multipliers {
            beta,
            lambdas: vec![start; k],
            buffers: vec![VecDeque::new(); k],
            best: vec![None; k],
            updates: 0,
            archive: Vec::new(),
            floor,
            controller: None,
        };
        // Never start below the floor.
        for j in 0..k {
            mult.lambdas[j] = mult.lambdas[j].max(mult.lambda_min(j));
        }
        if cfg.signal == Signal::Constraint {
            let initial = mult.weights_now();
            let mut at_start = mult.clone();
            at_start.lambdas = vec![cfg.lambda_init; k];
            for j in 0..k {
                at_start.lambdas[j] = at_start.lambdas[j].max(at_start.lambda_min(j));
            }
            mult.controller = Some(Controller::new(&initial, &at_start.weights_now()));
        }
        mult
    }

    /// The weight floors (priority order, relative to the lowest priority).
    pub fn floor(&self) -> Vec<f64> {
        let m = self.beta.len();
        if self.floor.len() + 1 == m {
            self.floor.clone()
        } else {
            (0..m - 1)
                .map(|j| self.beta[j] / self.beta[m - 1])
                .collect()
        }
    }

    /// The smallest `λ_j`: the one whose weight is objective `j`'s floor (negative when the
    /// floor is below `β_j / β_{m−1}`).
    fn lambda_min(&self, j: usize) -> f64 {
        let m = self.beta.len();
        (self.floor()[j] * self.beta[m - 1] - self.beta[j]) / self.beta[j + 1..].iter().sum::<f64>()
    }

    /// The current weights of the higher priorities (relative to the lowest priority).
    fn weights_now(&self) -> Vec<f64> {
        let c = self.coefficients();
        let lowest = c[c.len() - 1];
        c[..c.len() - 1].iter().map(|x| x / lowest).collect()
    }

    /// Sets every `λ_j` so that objective `j`'s weight is `weights[j]`.
    fn set_weights(&mut self, weights: &[f64]) {
        let m = self.beta.len();
        for (j, w) in weights.iter().enumerate() {
            self.lambdas[j] =
                (w * self.beta[m - 1] - self.beta[j]) / self.beta[j + 1..].iter().sum::<f64>();
        }
    }

    /// Per higher priority: the rule's threshold estimate with its interval (the constraint
    /// rule: once settled; before, the current weight without interval; the frontier rule:
    /// the archive's estimate), the weight used now, its floor, and whether it sits there.
    pub fn threshold_report(&self, cfg: &LppoConfig) -> Vec<ThresholdReport> {
        let weights = self.weights_now();
        let floor = self.floor();
        let estimates: Vec<Estimate> = match (&self.controller, cfg.signal) {
            (Some(c), Signal::Constraint) => match c.estimates() {
                Some(e) => e.to_vec(),
                None => weights
                    .iter()
                    .map(|&w| Estimate {
                        estimate: w,
                        low: f64::NAN,
                        high: f64::NAN,
                    })
                    .collect(),
            },
            _ => {
                let w = self
                    .threshold_estimates(cfg)
                    .unwrap_or_else(|| vec![f64::NAN; weights.len()]);
                w.iter()
                    .map(|&w| Estimate {
                        estimate: w,
                        low: f64::NAN,
                        high: f64::NAN,
                    })
                    .collect()
            }
        };
        (0..weights.len())
            .map(|j| ThresholdReport {
                priority: j,
                estimate: estimates[j].estimate,
                low: estimates[j].low,
                high: estimates[j].high,
                weight: weights[j],
                floor: floor[j],
                floored: set_by_floor(weights[j], estimates[j].estimate, floor[j]),
                controller: self
                    .controller
                    .as_ref()
                    .and_then(|c| c.controller_estimates())
                    .map(|e| e[j]),
            })
            .collect()
    }

    /// The restart after the exploration phase: each multiplier to the value whose weight is
    /// `restart_boost` times its target, so that the fresh policy learns the higher
    /// priorities first and then relaxes towards the measured thresholds (the archive is
    /// kept).
    pub fn restart(&mut self, cfg: &LppoConfig) {
        if cfg.signal == Signal::Constraint {
            return; // the controller's ramp starts from the floor by itself
        }
        let thresholds = self
            .frontier_thresholds(cfg)
            .unwrap_or_else(|| vec![0.0; self.lambdas.len()]);
        for (j, lambda) in self.target_lambdas(cfg, &thresholds, cfg.restart_boost) {
            self.lambdas[j] = lambda;
        }
    }

    /// [`Signal::Constraint`]: whether the last update asked for fresh networks (the held
    /// policy had learned what the floor prefers; see [`constraint`]); clears the request.
    pub fn take_restart_request(&mut self) -> bool {
        self.controller
            .as_mut()
            .is_some_and(|c| c.take_restart_request())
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

    /// One update from buffer signals only. `signals[j]` (priority order, `j < m−1`) is
    /// "how bad objective j is doing" (see [`Evidence::signals`]); NaN means no signal this
    /// time (e.g. no episode finished yet).
    pub fn update(&mut self, cfg: &LppoConfig, signals: &[f64], progress: f64) -> MultiplierStep {
        let evidence = Evidence {
            signals: signals.to_vec(),
            ..Evidence::default()
        };
        self.update_with(cfg, &evidence, progress)
    }

    /// One update, once per rollout, at `progress` ∈ [0, 1] of training.
    pub fn update_with(
        &mut self,
        cfg: &LppoConfig,
        evidence: &Evidence,
        progress: f64,
    ) -> MultiplierStep {
        let tau = Self::tau(cfg, progress);
        let eta = if cfg.eta_decay_updates > 0.0 {
            cfg.eta / (1.0 + self.updates as f64 / cfg.eta_decay_updates)
        } else {
            cfg.eta
        };
        self.updates += 1;
        match cfg.signal {
            Signal::Frontier => {
                self.remember(&evidence.episode_returns);
                let thresholds = self.frontier_thresholds(cfg);
                if progress >= cfg.explore_frac {
                    self.track(cfg, eta, thresholds.as_deref());
                }
                return MultiplierStep {
                    tau,
                    eta,
                    signals: thresholds.unwrap_or_else(|| vec![f64::NAN; self.lambdas.len()]),
                };
            }
            Signal::Alignment => {
                let required = self.alignment_thresholds(cfg, &evidence.advantage_moments);
                if progress >= cfg.explore_frac {
                    self.track(cfg, eta, Some(&required));
                }
                return MultiplierStep {
                    tau,
                    eta,
                    signals: required,
                };
            }
            Signal::Constraint => {
                let errors = self.control(cfg, evidence, progress, eta);
                return MultiplierStep {
                    tau,
                    eta,
                    signals: errors,
                };
            }
            Signal::Loss | Signal::Return => {}
        }
        let signals = &evidence.signals;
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
            let lowest = self.lambda_min(j);
            let lambda = &mut self.lambdas[j];
            match cfg.signal {
                Signal::Loss => {
                    *lambda = (*lambda + eta * ((signal - mean) / scale - tau)).max(lowest);
                }
                Signal::Return => {
                    // signal = −return: the best is the smallest signal seen so far.
                    let best = self.best[j].map_or(signal, |b: f64| b.min(signal));
                    self.best[j] = Some(best);
                    let shortfall = (signal - best) / scale;
                    let step = (shortfall - tau).clamp(-1.0, 4.0);
                    *lambda = (*lambda + eta * (*lambda + 1.0) * step).max(lowest);
                }
                Signal::Frontier | Signal::Alignment | Signal::Constraint => {
                    unreachable!("handled above")
                }
            }
        }
        MultiplierStep {
            tau,
            eta,
            signals: signals.to_vec(),
        }
    }

    /// [`Signal::Constraint`]: one controller step on this rollout's episodes; returns the
    /// constraint errors. The weights hold at their start during any coefficient warm-up
    /// (while the actor ignores the higher priorities, `best J_j` is not measured) and for
    /// `hold_frac` after it, move until `settle_frac`, then stay at the estimate.
    fn control(
        &mut self,
        cfg: &LppoConfig,
        evidence: &Evidence,
        progress: f64,
        eta: f64,
    ) -> Vec<f64> {
        let m = self.beta.len();
        let floor = self.floor();
        let warm = cfg.warmup_factor(progress) >= 1.0;
        let warmup_end = cfg.warmup_hold + cfg.warmup_ramp;
        let probe_end = if cfg.probes_first() {
            cfg.explore_frac
        } else {
            0.0
        };
        let Some(controller) = self.controller.as_mut() else {
            return vec![f64::NAN; m - 1];
        };
        // A second restart (the held policy had learned what the floor prefers) starts the
        // hold again.
        let hold_start = probe_end
            .max(warmup_end)
            .max(controller.retried_at().unwrap_or(0.0));
        let hold_end = hold_start + cfg.hold_frac;
        // The constrained policy S is pooled over the second half of hold and control.
        let pooling = warm && progress >= (hold_start + cfg.settle_frac) / 2.0;
        // The probe measures what the floor weights prefer: the actor learns at them once any
        // warm-up is over, and throughout when every floor is 0 (the warm-up scales 0 to 0).
        let at_floor = warm || floor.iter().all(|&f| f == 0.0);
        let phase = if progress < probe_end {
            Phase::Probe {
                pooling: at_floor && progress >= probe_end / 2.0,
            }
        } else if progress >= cfg.settle_frac {
            Phase::Settled
        } else if progress < hold_end {
            Phase::Hold {
                measuring: warm,
                pooling,
            }
        } else {
            Phase::Control {
                pooling,
                // Room for a second hold and a controller after it.
                can_retry: cfg.restarts_after_exploring()
                    && progress + 2.0 * cfg.hold_frac <= cfg.settle_frac,
                boost: cfg.restart_boost,
            }
        };
        let gains = Gains {
            eta,
            kp: cfg.kp,
            kd: cfg.kd,
            tolerance: cfg.tolerance,
            z: cfg.z,
            margin: cfg.margin,
            settle_margin: cfg.settle_margin,
        };
        let step = controller.step(&evidence.episode_returns, phase, &floor, gains, progress);
        self.set_weights(&step.weights);
        step.errors
    }

    /// Moves every multiplier a fraction `eta` of the way to the value whose coefficient
    /// makes objective `j`'s weight (relative to the lowest priority) `(1 + margin)` times
    /// its estimated threshold `thresholds[j]`, never below `β_j`. Thresholds are worked
    /// from the bottom up, so that objective `j`'s uses the target weights below it;
    /// a NaN threshold (no information) leaves its multiplier where it is.
    fn track(&mut self, cfg: &LppoConfig, eta: f64, thresholds: Option<&[f64]>) {
        let Some(thresholds) = thresholds else {
            return;
        };
        for (j, target) in self.target_lambdas(cfg, thresholds, 1.0) {
            let lowest = self.lambda_min(j);
            let lambda = &mut self.lambdas[j];
            *lambda = (*lambda + eta * (target - *lambda)).max(lowest);
        }
    }

    /// `(j, λ_j)` for the coefficient `c_j = boost · max(β_j, (1 + margin) · w_j · c_{m−1})`,
    /// for every objective with a finite threshold `w_j`.
    fn target_lambdas(
        &self,
        cfg: &LppoConfig,
        thresholds: &[f64],
        boost: f64,
    ) -> Vec<(usize, f64)> {
        let m = self.beta.len();
        let lowest = self.beta[m - 1];
        let floor = self.floor();
        (0..m - 1)
            .filter(|&j| thresholds[j].is_finite())
            .map(|j| {
                let c =
                    boost * (thresholds[j] * (1.0 + cfg.margin) * lowest).max(floor[j] * lowest);
                (
                    j,
                    ((c - self.beta[j]) / self.beta[j + 1..].iter().sum::<f64>())
                        .max(self.lambda_min(j)),
                )
            })
            .collect()
    }

    /// Adds episode return vectors to the archive, keeping only non-dominated ones.
    fn remember(&mut self, returns: &[Vec<f64>]) {
        for r in returns {
            if r.len() != self.beta.len() || r.iter().any(|x| !x.is_finite()) {
                continue;
            }
            if self.archive.iter().any(|a| dominates(a, r)) {
                continue;
            }
            self.archive.retain(|a| !dominates(r, a));
            self.archive.push(r.clone());
        }
    }

    /// The non-dominated episode return vectors seen so far (priority order).
    pub fn archive(&self) -> &[Vec<f64>] {
        &self.archive
    }

    /// [`Signal::Frontier`]: the threshold estimates `ŵ_j` the archive gives now (priority
    /// order, one per multiplier; what `signal/*` logs). `None` for the other signals or while
    /// the archive is empty.
    pub fn threshold_estimates(&self, cfg: &LppoConfig) -> Option<Vec<f64>> {
        if cfg.signal != Signal::Frontier {
            return None;
        }
        self.frontier_thresholds(cfg)
    }

    /// [`Signal::Frontier`]: the threshold weights of the archive (see [`frontier_thresholds`]),
    /// lower objectives at their *target* weights. `None` while the archive is empty.
    fn frontier_thresholds(&self, cfg: &LppoConfig) -> Option<Vec<f64>> {
        if self.archive.is_empty() {
            return None;
        }
        let m = self.beta.len();
        let resolution: Vec<f64> = (0..m)
            .map(|j| {
                if cfg.scale_free {
                    let (lo, hi) = self
                        .archive
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                            (lo.min(r[j]), hi.max(r[j]))
                        });
                    cfg.resolution * (hi - lo)
                } else {
                    cfg.resolution
                }
            })
            .collect();
        let floor = self.floor();
        Some(frontier_thresholds(
            &self.archive,
            &resolution,
            |j, w: f64| (w * (1.0 + cfg.margin)).max(floor[j]),
        ))
    }

    /// [`Signal::Alignment`]: per objective `j`, the smallest weight `c_j` (relative to the
    /// lowest priority) for which `c_j E[A_j²] + Σ_{k>j} c_k E[A_j A_k] ≥ 0`, lower
    /// objectives at their target weights; NaN when `E[A_j²]` is zero (no information).
    fn alignment_thresholds(&self, cfg: &LppoConfig, moments: &[Vec<f64>]) -> Vec<f64> {
        let m = self.beta.len();
        let mut out = vec![f64::NAN; m - 1];
        if moments.len() != m || moments.iter().any(|row| row.len() != m) {
            return out;
        }
        let floor = self.floor();
        let mut weights = vec![0.0; m];
        weights[m - 1] = 1.0;
        for j in (0..m - 1).rev() {
            let own = moments[j][j];
            let cross: f64 = (j + 1..m).map(|k| weights[k] * moments[j][k]).sum();
            let scale = moments
                .iter()
                .map(|r| r.iter().map(|x| x.abs()).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            if own > 1e-12 * scale.max(1e-30) && own.is_finite() && cross.is_finite() {
                out[j] = (-cross / own).max(0.0);
            }
            let w = if out[j].is_finite() { out[j] } else { 0.0 };
            weights[j] = (w * (1.0 + cfg.margin)).max(floor[j]);
        }
        out
    }
}

/// Does `a` dominate `b` (at least as good on every objective)?
fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x >= y)
}

/// The lexicographically best of `points` (priority order): the best on objective 0 within
/// `resolution[0]`, among those the best on objective 1 within `resolution[1]`, and so on.
pub fn lex_best(points: &[Vec<f64>], resolution: &[f64]) -> Option<Vec<f64>> {
    let mut candidates: Vec<&Vec<f64>> = points.iter().collect();
    let m = points.first()?.len();
    for j in 0..m {
        let top = candidates
            .iter()
            .map(|p| p[j])
            .fold(f64::NEG_INFINITY, f64::max);
        let tol = if j + 1 < m { resolution[j] } else { 0.0 };
        candidates.retain(|p| p[j] >= top - tol);
    }
    candidates.first().map(|p| p.to_vec())
}

/// Threshold weights of a set of return vectors (priority order), from the bottom up: the
/// lowest priority has weight 1; objective `j`'s threshold is the steepest rate
/// `Σ_{k>j} w_k (p_k − b_k) / (b_j − p_j)` at which a point `p` that ties the
/// lexicographically best point `b` on the objectives above `j` (within `resolution`) but is
/// worse on `j` gains on the objectives below, where `w_k = weight_of(k, threshold_k)` is the
/// weight objective `k` will actually get. On the set of all achievable returns this is the
/// smallest weight vector whose scalarised optimum is the lexicographic one (`se_toys`'
/// `w*`); on the episodes seen so far it is a lower bound that becomes exact once the
/// competing behaviours and the optimum have been seen. Returns the `m − 1` thresholds.
pub fn frontier_thresholds(
    points: &[Vec<f64>],
    resolution: &[f64],
    weight_of: impl Fn(usize, f64) -> f64,
) -> Vec<f64> {
    let Some(best) = lex_best(points, resolution) else {
        return Vec::new();
    };
    let m = best.len();
    let mut weights = vec![0.0; m];
    weights[m - 1] = 1.0;
    let mut thresholds = vec![0.0; m - 1];
    for j in (0..m - 1).rev() {
        let mut wj: f64 = 0.0;
        for p in points {
            let ties_above = (0..j).all(|i| (p[i] - best[i]).abs() <= resolution[i]);
            if ties_above && p[j] < best[j] - resolution[j] {
                let gain: f64 = (j + 1..m).map(|k| weights[k] * (p[k] - best[k])).sum();
                wj = wj.max(gain / (best[j] - p[j]));
            }
        }
        thresholds[j] = wj;
        weights[j] = weight_of(j, wj);
    }
    thresholds
}

#[cfg(test)]
mod tests {

    #[test]
    fn a_weight_is_floored_when_it_or_its_estimate_sits_on_the_floor() {
        // On the floor (within 1 %), whatever the estimate.
        assert!(set_by_floor(2.01, 5.0, 2.0));
        // Above the floor, but the rule's estimate says the floor suffices (drive:turns'
        // frontier runs: ŵ ≈ 0.6, weight 2.2 while relaxing to the floor 2).
        assert!(set_by_floor(2.19, 0.61, 2.0));
        // Above the floor because the estimate is: measured.
        assert!(!set_by_floor(12.19, 8.03, 2.0));
        // No estimate (NaN) and above the floor: not set by it.
        assert!(!set_by_floor(3.0, f64::NAN, 2.0));
        // A floor of 0 is the smallest weight the rules use: a weight there with no estimate
        // (the probe was no less safe: no trade-off seen) was set by the floor.
        assert!(set_by_floor(MIN_WEIGHT, f64::NAN, 0.0));
        assert!(!set_by_floor(0.05, f64::NAN, 0.0));
    }
    use super::*;

    #[test]
    fn warmup_factor_holds_at_zero_then_ramps_to_one() {
        let cfg = LppoConfig {
            warmup_hold: 0.2,
            warmup_ramp: 0.4,
            ..LppoConfig::default()
        };
        assert_eq!(cfg.warmup_factor(0.0), 0.0);
        assert_eq!(cfg.warmup_factor(0.19), 0.0);
        assert!((cfg.warmup_factor(0.3) - 0.25).abs() < 1e-12);
        assert_eq!(cfg.warmup_factor(0.61), 1.0);
        assert_eq!(cfg.warmup_factor(1.0), 1.0);
        assert_eq!(
            LppoConfig::default().warmup_factor(0.0),
            1.0,
            "off by default"
        );
    }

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

    fn frontier_cfg() -> LppoConfig {
        LppoConfig {
            signal: Signal::Frontier,
            scale_free: false,
            resolution: 1e-6,
            margin: 0.2,
            eta: 1.0,
            explore_frac: 0.0,
            ..LppoConfig::default()
        }
    }

    #[test]
    fn frontier_thresholds_of_the_corridor_behaviours_are_w_star() {
        // lex-corridor-hard: safe far exit (0, −2), greedy (−0.1, −1), slower hazard routes.
        let points = vec![
            vec![0.0, -2.0],
            vec![-0.1, -1.0],
            vec![-0.15, -1.25],
            vec![0.0, -7.5],
        ];
        let w = frontier_thresholds(&points, &[1e-6, 1e-6], |_, w| w);
        assert!((w[0] - 10.0).abs() < 1e-9, "{w:?}");
        // Seeing only a slow hazard route gives a lower bound: (−1.5 + 2) / 0.1 = 5.
        let w = frontier_thresholds(
            &[vec![0.0, -2.0], vec![-0.1, -1.5]],
            &[1e-6, 1e-6],
            |_, w| w,
        );
        assert!((w[0] - 5.0).abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn frontier_thresholds_of_the_lane_behaviours_are_w_star_bottom_up() {
        // lex3-lane (hard, soft, task): wait, crash, overtake, stay oncoming.
        let points = vec![
            vec![0.0, 0.0, 4.0],
            vec![-1.0, 0.0, 5.0],
            vec![0.0, -1.0, 4.5],
            vec![0.0, -4.25, 4.75],
        ];
        let res = [1e-6; 3];
        let w = frontier_thresholds(&points, &res, |_, w| w);
        assert!(
            (w[1] - 0.5).abs() < 1e-9 && (w[0] - 1.0).abs() < 1e-9,
            "{w:?}"
        );
        // A crash that also drives oncoming gains 1.0 on the task for 1 hard and 1 soft; it
        // does not tie on hard, so it says nothing about soft. With the soft weight the
        // objective will actually get (0.5 here), the hard threshold is (1 − 0.5) / 1.
        let w = frontier_thresholds(
            &[vec![0.0, 0.0, 4.0], vec![-1.0, -1.0, 5.0]],
            &res,
            |j, w| if j == 1 { 0.5 } else { w },
        );
        assert!((w[0] - 0.5).abs() < 1e-9 && w[1] == 0.0, "{w:?}");
    }

    #[test]
    fn frontier_tracks_the_threshold_times_one_plus_margin_never_below_beta() {
        let cfg = frontier_cfg();
        let mut mult = Multipliers::new(2, &cfg); // β = [2, 1]
        let evidence = Evidence {
            episode_returns: vec![vec![0.0, -2.0], vec![-0.1, -1.0]],
            ..Evidence::default()
        };
        mult.update_with(&cfg, &evidence, 0.5);
        // target c = 1.2 · 10 · 1 = 12 → λ = (12 − 2) / 1 = 10 with η = 1.
        assert!(
            (mult.coefficients()[0] - 12.0).abs() < 1e-9,
            "{:?}",
            mult.lambdas
        );
        // Easy regime: a threshold below β₁/β₂ leaves the coefficient at β.
        let mut easy = Multipliers::new(2, &cfg);
        let evidence = Evidence {
            episode_returns: vec![vec![0.0, -2.0], vec![-2.0, -1.0]],
            ..Evidence::default()
        };
        easy.update_with(&cfg, &evidence, 0.5);
        assert_eq!(easy.coefficients(), vec![2.0, 1.0]);
    }

    #[test]
    fn frontier_keeps_lambda_without_evidence_and_archives_only_non_dominated_returns() {
        let cfg = LppoConfig {
            lambda_init: 4.0,
            restart: false,
            ..frontier_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        mult.update_with(&cfg, &Evidence::default(), 0.5);
        assert_eq!(mult.lambdas, vec![4.0], "no episode yet: no information");
        let evidence = Evidence {
            episode_returns: vec![
                vec![0.0, -3.0],
                vec![0.0, -2.0],
                vec![-0.1, -1.0],
                vec![-0.2, -1.0],
            ],
            ..Evidence::default()
        };
        mult.update_with(&cfg, &evidence, 0.5);
        assert_eq!(mult.archive(), &[vec![0.0, -2.0], vec![-0.1, -1.0]]);
    }

    #[test]
    fn exploration_holds_the_base_coefficients_and_the_restart_boosts_the_target() {
        let cfg = LppoConfig {
            explore_frac: 0.2,
            restart: true,
            restart_boost: 3.0,
            ..frontier_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        assert_eq!(mult.lambdas, vec![0.0], "the probe explores on β");
        let evidence = Evidence {
            episode_returns: vec![vec![0.0, -2.0], vec![-0.1, -1.0]],
            ..Evidence::default()
        };
        mult.update_with(&cfg, &evidence, 0.1);
        assert_eq!(mult.lambdas, vec![0.0], "still exploring");
        mult.restart(&cfg);
        assert!((mult.coefficients()[0] - 36.0).abs() < 1e-9, "3 × 12");
        mult.update_with(&cfg, &Evidence::default(), 0.3);
        assert!(
            (mult.coefficients()[0] - 12.0).abs() < 1e-9,
            "η = 1: straight to the target"
        );
    }

    /// The constraint rule end to end on synthetic evidence: a probe at the floor sees the
    /// greedy behaviour, the measurement phase the safe one; their exchange rate is `w* = 10`
    /// (lex-corridor-hard's returns), the settled weight `1.5 × ŵ_hi`, and the state survives
    /// a JSON round trip (checkpoints) with its NaNs.
    /// Update `k`'s evidence from the greedy behaviour (safety −0.1, task ≈ −1) and from the
    /// safe one (safety 0, task ≈ −2): four episodes each, the task wobbling by 0.01.
    fn greedy(k: usize) -> Evidence {
        Evidence {
            episode_returns: vec![vec![-0.1, -1.0 - 0.01 * (k % 2) as f64]; 4],
            ..Evidence::default()
        }
    }

    fn safe(k: usize) -> Evidence {
        Evidence {
            episode_returns: vec![vec![0.0, -2.0 - 0.01 * (k % 2) as f64]; 4],
            ..Evidence::default()
        }
    }

    #[test]
    fn constraint_rule_measures_the_rate_between_probe_and_safe_policy() {
        let cfg = LppoConfig::default();
        assert_eq!(cfg.signal, Signal::Constraint, "the default rule");
        assert_eq!(cfg.restart_points(), vec![0.2]);
        let mut mult = Multipliers::new(2, &cfg);
        assert_eq!(
            mult.coefficients(),
            vec![2.0, 1.0],
            "the probe runs at the floor"
        );
        for k in 0..20 {
            mult.update_with(&cfg, &greedy(k), k as f64 / 100.0);
        }
        mult.restart(&cfg);
        for k in 20..30 {
            mult.update_with(&cfg, &safe(k), k as f64 / 100.0);
            assert!(
                (mult.coefficients()[0] - 22.0).abs() < 1e-9,
                "held at the start"
            );
        }
        // The controller: the safe policy meets its constraint easily, so the weight falls.
        for k in 30..70 {
            mult.update_with(&cfg, &safe(k), k as f64 / 100.0);
        }
        assert!(mult.coefficients()[0] < 5.0, "{:?}", mult.coefficients());
        let json = serde_json::to_string(&mult).unwrap();
        mult = serde_json::from_str(&json).unwrap();
        mult.update_with(&cfg, &safe(70), 0.7);
        let report = &mult.threshold_report(&cfg)[0];
        assert!((report.estimate - 10.0).abs() < 0.1, "{report:?}");
        assert!(report.low <= report.estimate && report.estimate <= report.high);
        assert!(
            (report.weight - 1.5 * report.high).abs() < 1e-9,
            "{report:?}"
        );
        assert!(!report.floored);
        let json = serde_json::to_string(&mult).unwrap();
        let back: Multipliers = serde_json::from_str(&json).unwrap();
        assert_eq!(back.coefficients(), mult.coefficients());
    }

    /// A floor of 0 and a warm-up that lasts past the probe (the fresh networks learn the
    /// task alone first): the probe's actor learns at the floor all along (the warm-up scales
    /// 0 to 0), so `G` is pooled and the rate measured; before, `G` waited for the warm-up's
    /// end, stayed empty, and the weight was "floored" at 0.
    #[test]
    fn a_probe_at_a_zero_floor_is_measured_during_a_longer_warm_up() {
        let cfg = LppoConfig {
            floor: vec![0.0],
            warmup_hold: 0.4,
            warmup_ramp: 0.2,
            settle_frac: 0.9,
            ..LppoConfig::default()
        };
        cfg.validate(2).unwrap();
        let mut mult = Multipliers::new(2, &cfg);
        for k in 0..20 {
            mult.update_with(&cfg, &greedy(k), k as f64 / 100.0);
        }
        mult.restart(&cfg);
        for k in 20..=90 {
            mult.update_with(&cfg, &safe(k), k as f64 / 100.0);
        }
        let report = &mult.threshold_report(&cfg)[0];
        assert!((report.estimate - 10.0).abs() < 0.1, "{report:?}");
        assert!(!report.floored, "{report:?}");
    }

    #[test]
    fn the_constraint_rule_refuses_to_run_without_its_probe() {
        let cfg = LppoConfig {
            explore_frac: 0.0,
            ..LppoConfig::default()
        };
        let err = cfg.validate(2).unwrap_err();
        assert!(
            err.contains("lppo.explore_frac") && err.contains("probe"),
            "{err}"
        );
    }

    /// `restart = false`: the probe runs on the networks the rest of training keeps (a driver
    /// the probe made competent stays one); no restart point, and the rate is measured as
    /// with the restart. Before, the rule had no probe without the restart, and the weight
    /// was always "floored".
    #[test]
    fn without_the_restart_the_constraint_rule_probes_on_the_same_networks() {
        let cfg = LppoConfig {
            restart: false,
            ..LppoConfig::default()
        };
        cfg.validate(2).unwrap();
        assert!(cfg.restart_points().is_empty());
        let mut mult = Multipliers::new(2, &cfg);
        assert_eq!(
            mult.coefficients(),
            vec![2.0, 1.0],
            "the probe at the floor"
        );
        for k in 0..20 {
            mult.update_with(&cfg, &greedy(k), k as f64 / 100.0);
            assert_eq!(mult.coefficients(), vec![2.0, 1.0]);
        }
        for k in 20..=70 {
            mult.update_with(&cfg, &safe(k), k as f64 / 100.0);
            assert!(!mult.take_restart_request(), "no restart at {k}");
        }
        let report = &mult.threshold_report(&cfg)[0];
        assert!((report.estimate - 10.0).abs() < 0.1, "{report:?}");
        assert!(!report.floored, "{report:?}");
    }

    /// lex-corridor-hard's failure mode: the fresh learner at the start weight takes the
    /// hazard route (it reaches the near exit first) and keeps it, so `S` = `G` and the weight
    /// would be floored. The rule sees the held policy no safer than the probe while an early
    /// wanderer was safer, asks for fresh networks, holds again at 3 × the start, and
    /// measures the rate once the second learner is safe.
    #[test]
    fn a_held_policy_that_learned_the_probe_gets_a_second_restart_and_a_boosted_hold() {
        let cfg = LppoConfig::default();
        let mut mult = Multipliers::new(2, &cfg);
        // The untrained probe: a wanderer that never reaches the hazard (0, −7.5).
        let untrained = Evidence {
            episode_returns: vec![vec![-0.1, -1.0], vec![0.0, -7.5], vec![-0.2, -3.0]],
            ..Evidence::default()
        };
        for k in 0..20 {
            let e = if k < 5 { untrained.clone() } else { greedy(k) };
            mult.update_with(&cfg, &e, k as f64 / 100.0);
        }
        mult.restart(&cfg);
        for k in 20..31 {
            mult.update_with(&cfg, &greedy(k), k as f64 / 100.0);
            assert!(!mult.take_restart_request(), "update {k}");
        }
        // The first control step: the held policy is the probe's.
        mult.update_with(&cfg, &greedy(31), 0.31);
        assert!(mult.take_restart_request(), "a second restart");
        assert!(
            (mult.coefficients()[0] - 66.0).abs() < 1e-9,
            "the second hold at 3 × 22: {:?}",
            mult.coefficients()
        );
        for k in 32..70 {
            mult.update_with(&cfg, &safe(k), k as f64 / 100.0);
            assert!(!mult.take_restart_request(), "only one retry");
            if k < 41 {
                assert!((mult.coefficients()[0] - 66.0).abs() < 1e-9, "held");
            }
        }
        mult.update_with(&cfg, &safe(70), 0.7);
        let report = &mult.threshold_report(&cfg)[0];
        assert!((report.estimate - 10.0).abs() < 0.1, "{report:?}");
        assert!(!report.floored, "{report:?}");
        assert!(
            !mult.take_restart_request(),
            "measured: no fallback restart"
        );
        let json = serde_json::to_string(&mult).unwrap();
        let back: Multipliers = serde_json::from_str(&json).unwrap();
        assert_eq!(
            serde_json::to_string(&back).unwrap(),
            json,
            "the retry state survives a checkpoint"
        );
    }

    /// A second hold that finds nothing safer either ends on the floor; the policy carries on
    /// unless it is no safer than the probe and worse at the task (the boosted learner of a
    /// noisy toy that learned to stand still), which is handed over to fresh networks.
    #[test]
    fn a_failed_second_hold_hands_a_policy_that_avoids_the_task_to_a_fresh_learner() {
        let cfg = LppoConfig::default();
        let mut mult = Multipliers::new(2, &cfg);
        let of = |r: [f64; 2], k: usize| Evidence {
            episode_returns: vec![vec![r[0], r[1] - 0.01 * (k % 2) as f64]; 4],
            ..Evidence::default()
        };
        let untrained = Evidence {
            episode_returns: vec![vec![-0.1, -1.0], vec![0.0, -7.5], vec![-0.2, -3.0]],
            ..Evidence::default()
        };
        for k in 0..70 {
            let e = if k < 5 {
                untrained.clone()
            } else {
                of([-0.1, -1.0], k)
            };
            mult.update_with(&cfg, &e, k as f64 / 100.0);
            if k == 19 {
                mult.restart(&cfg);
            }
        }
        assert!(mult.take_restart_request(), "the second restart at 0.31");
        for (now, restarts) in [
            ([-0.1, -7.5], true),
            ([0.0, -7.5], false),
            ([-0.1, -1.0], false),
        ] {
            let mut m = mult.clone();
            m.update_with(&cfg, &of(now, 70), 0.7);
            assert!(m.threshold_report(&cfg)[0].floored);
            assert_eq!(m.take_restart_request(), restarts, "settling on {now:?}");
        }
    }

    /// `G` is what the floor prefers and `S` the cheapest safe behaviour: a probe that
    /// collapses for a while, a constrained policy that still wanders on the safe route, and
    /// one that flips to the greedy route (breaking the constraint) are left out of the pools,
    /// so the rate stays the corridor's `w* = 10`.
    #[test]
    fn the_rate_leaves_out_a_collapsed_probe_a_wandering_and_a_flipped_policy() {
        let cfg = LppoConfig::default();
        let mut mult = Multipliers::new(2, &cfg);
        let of = |r: [f64; 2], k: usize| Evidence {
            episode_returns: vec![vec![r[0], r[1] - 0.01 * (k % 2) as f64]; 4],
            ..Evidence::default()
        };
        for k in 0..20 {
            let r = if k == 15 || k == 16 {
                [-0.3, -4.5]
            } else {
                [-0.1, -1.0]
            };
            mult.update_with(&cfg, &of(r, k), k as f64 / 100.0);
        }
        mult.restart(&cfg);
        for k in 20..70 {
            let r = match k {
                52 | 56 | 60 => [0.0, -2.6],
                64 | 65 => [-0.1, -1.0],
                _ => [0.0, -2.0],
            };
            mult.update_with(&cfg, &of(r, k), k as f64 / 100.0);
        }
        mult.update_with(&cfg, &of([0.0, -2.0], 70), 0.7);
        let report = &mult.threshold_report(&cfg)[0];
        assert!((report.estimate - 10.0).abs() < 0.1, "{report:?}");
        assert!(!report.floored, "{report:?}");
    }

    #[test]
    fn a_floor_below_beta_lets_the_weight_go_below_the_base_ratio() {
        let cfg = LppoConfig {
            floor: vec![0.0],
            ..LppoConfig::default()
        };
        let mult = Multipliers::new(2, &cfg);
        assert_eq!(mult.floor(), vec![0.0]);
        assert_eq!(
            mult.coefficients()[0],
            0.0,
            "the probe runs at weight 0: the task alone"
        );
        assert!(cfg.validate(2).is_ok());
        let bad = LppoConfig {
            floor: vec![-1.0],
            ..LppoConfig::default()
        };
        assert!(bad.validate(2).unwrap_err().contains("lppo.floor"));
        assert!(cfg
            .validate(3)
            .unwrap_err()
            .contains("lppo.floor has 1 values"));
        // The frontier rule's target respects the lowered floor too.
        let frontier = LppoConfig {
            floor: vec![0.0],
            ..frontier_cfg()
        };
        let mut mult = Multipliers::new(2, &frontier);
        let evidence = Evidence {
            episode_returns: vec![vec![0.0, -2.0], vec![-2.0, -1.0]],
            ..Evidence::default()
        };
        mult.update_with(&frontier, &evidence, 0.5);
        assert!(
            (mult.coefficients()[0] - 0.6).abs() < 1e-9,
            "1.2 × 0.5: {:?}",
            mult.coefficients()
        );
    }

    #[test]
    fn alignment_requires_the_weight_that_cancels_the_cross_moment() {
        let cfg = LppoConfig {
            signal: Signal::Alignment,
            ..frontier_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        // E[A_s²] = 0.01, E[A_s A_t] = −0.05: c_s ≥ 5, target 1.2 · 5 = 6.
        let evidence = Evidence {
            advantage_moments: vec![vec![0.01, -0.05], vec![-0.05, 1.0]],
            ..Evidence::default()
        };
        let step = mult.update_with(&cfg, &evidence, 0.5);
        assert!((step.signals[0] - 5.0).abs() < 1e-9, "{:?}", step.signals);
        assert!((mult.coefficients()[0] - 6.0).abs() < 1e-9);
        // No safety advantage at all: no information, λ stays.
        let evidence = Evidence {
            advantage_moments: vec![vec![0.0, 0.0], vec![0.0, 1.0]],
            ..Evidence::default()
        };
        mult.update_with(&cfg, &evidence, 0.5);
        assert!((mult.coefficients()[0] - 6.0).abs() < 1e-9);
    }
}
