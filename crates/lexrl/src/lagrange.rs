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
//! Once per rollout each multiplier moves, driven by one of six rules (`lppo.signal`), each in
//! a file of its own that holds its settings, its state and its doc:
//!
//! | `signal` | the rule | file |
//! |---|---|---|
//! | `constraint` (default) | measure two policies, then embed the trade-off: a probe at the floor, a safety-first policy relaxed by a Lagrangian on `J_j ≥ best J_j − ε_j`, the exchange rate between the two | [`constraint`] (its controller and statistics in `constraint/`) |
//! | `frontier` | the threshold weights of the archive of non-dominated episode returns, after a probe | [`frontier`] |
//! | `loss` | the paper's rule on the surrogate losses `K_j` | [`loss`] |
//! | `return` | recent mean returns against their best, safety first | [`returns`] |
//! | `alignment` | the weight that keeps the natural-gradient step from lowering objective `j` | [`alignment`] |
//! | `lagrangian` | PPO-Lagrangian, a baseline: the weight is a multiplier that keeps the episode cost `−J_j` under `cost_limit` | [`lagrangian`] |
//!
//! What they share has a module each: the coefficient formula and the conversions between
//! multipliers and weights ([`mod@coefficients`]), the Pareto helpers ([`pareto`]), the probe at the
//! floor and the network restart after it ([`probe`], frontier and constraint), the signal
//! buffers ([`signal_buffer`], loss and return), what a run reports ([`report`]) and the
//! multipliers as a checkpoint holds them ([`saved`]). The `[lppo]` keys are
//! [`LppoConfig`]'s ([`settings`]).
//!
//! **One rule, one type.** Every rule is a type implementing [`Rule`]; [`Multipliers`] holds
//! the state every rule shares (the coefficients, the update count, the `η` and `τ` schedules)
//! and one boxed rule. The rules are a trait and not an enum because an enum spreads each rule
//! over every method (one match arm per rule in each), where a trait keeps a rule's settings,
//! state and behaviour in its file; the dispatch costs one virtual call per update. `signal` is
//! matched in one place, the `rules!` table below, which builds the rule and runs its own
//! config checks. **A sixth rule** is one new file `lagrange/<name>.rs` implementing [`Rule`]
//! and one row in the table (the table declares the rule's module).
//!
//! **Restarts** are the rule's call: after each update [`Rule::restart`] says whether the
//! networks start again from scratch (the end of a probe, or the constraint rule's request)
//! and moves the multipliers for it; the trainer only re-initialises the networks.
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
//! **Schedules.** `τ_t` moves linearly from `tau0` to `tau_final` over the first
//! `tau_anneal_frac` of training (the loss and return rules read it; it is logged for all);
//! `η_t = η / (1 + t/η_decay_updates)` when a decay is set (every rule).

use std::fmt;

use serde::{Deserialize, Serialize};

pub mod coefficients;
pub mod pareto;
pub mod probe;
pub mod report;
pub mod saved;
pub mod settings;
pub mod signal_buffer;

pub use coefficients::{coefficients, Coefficients};
pub use constraint::controller::mean_action::Measurement;
pub use pareto::{frontier_thresholds, lex_best};
pub use report::{set_by_floor, Estimate, ThresholdReport, MIN_WEIGHT};
pub use saved::SavedMultipliers;
pub use settings::{Combine, LppoConfig};

/// The rule table: each row is one `lppo.signal` value (a [`Signal`] variant, its doc, and
/// `module::Type`: the rule's file `lagrange/<module>.rs` and the type in it implementing
/// [`Rule`]). It declares the rules' modules and writes the [`Signal`] enum and the one place
/// that matches on it, which builds the rule and runs its config checks.
macro_rules! rules {
    ($($(#[$doc:meta])* $variant:ident => $module:ident :: $rule:ident,)*) => {
        $(pub mod $module;)*

        /// Which rule moves the multipliers (`lppo.signal`; see the module doc).
        #[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
        #[serde(rename_all = "lowercase")]
        pub enum Signal {
            $($(#[$doc])* $variant,)*
        }

        impl Signal {
            /// The rule's own checks of the `[lppo]` section (after the shared ones).
            pub(crate) fn check(self, cfg: &LppoConfig) -> Result<(), String> {
                match self {
                    $(Signal::$variant => <$module::$rule as Rule>::check(cfg),)*
                }
            }

            /// The rule, with its settings from `cfg`, on the coefficients a run starts from.
            fn build(self, cfg: &LppoConfig, coefficients: &mut Coefficients) -> Box<dyn Rule> {
                match self {
                    $(Signal::$variant => {
                        Box::new(<$module::$rule as Rule>::new(cfg, coefficients))
                    })*
                }
            }
        }
    };
}

rules! {
    /// A Lagrangian on `J_j ≥ best J_j − ε_j`, policy-level returns with error bars, the
    /// weight moved in log space by a PID-style controller (the default).
    Constraint => constraint::Constraint,
    /// The paper's surrogate-loss rule.
    Loss => loss::Loss,
    /// Recent episode returns against their running best.
    Return => returns::Return,
    /// The steepest trade-off rate seen between the lexicographically best episode and the
    /// episodes that gave objective `j` up.
    Frontier => frontier::Frontier,
    /// The weight that keeps the combined natural-gradient step from lowering objective `j`
    /// at first order, from the batch's advantage second moments.
    Alignment => alignment::Alignment,
    /// PPO-Lagrangian, the constrained-RL baseline: the weight on each higher priority is a
    /// Lagrange multiplier keeping its episode cost under `cost_limit`.
    Lagrangian => lagrangian::Lagrangian,
}

/// A multiplier rule: its settings (read from `[lppo]` when it is built) and its state, and
/// how it moves the multipliers. Every vector is in priority order.
pub trait Rule: fmt::Debug + Send + Sync + CloneRule {
    /// The rule's checks of the `[lppo]` section beyond the ones every rule shares
    /// ([`LppoConfig::validate`]), naming the key.
    fn check(cfg: &LppoConfig) -> Result<(), String>
    where
        Self: Sized,
    {
        let _ = cfg;
        Ok(())
    }

    /// The rule with its settings from `cfg`. `coefficients` hold the multipliers a run starts
    /// from — `lambda_init`, raised to the floor — which a rule that probes first lowers to
    /// the floor.
    fn new(cfg: &LppoConfig, coefficients: &mut Coefficients) -> Self
    where
        Self: Sized;

    /// One update, once per rollout: moves the multipliers in `coefficients` on `evidence`.
    /// Returns the signal each multiplier received (`signal/*` in `progress.csv`; NaN where
    /// there was none).
    fn update(
        &mut self,
        coefficients: &mut Coefficients,
        evidence: &Evidence,
        now: Moment,
    ) -> Vec<f64>;

    /// After the update that took training from `before` to `after` (fractions of the run):
    /// whether the networks start again from freshly initialised ones now, with the
    /// multipliers' part in that (e.g. the frontier rule's boost). Never, by default.
    fn restart(&mut self, coefficients: &mut Coefficients, before: f64, after: f64) -> bool {
        let _ = (coefficients, before, after);
        false
    }

    /// After the update from `before` to `after` (its [`Rule::restart`] taken into account):
    /// whether the networks, before any restart now, are the probe's at its end, for a final
    /// phase to start from ([`Rule::floored_from_probe`]). Never, by default.
    fn keeps_probe(&self, before: f64, after: f64) -> bool {
        let _ = (before, after);
        false
    }

    /// Whether a settle that puts every weight on its floor and gives the learner new networks
    /// gives it the ones [`Rule::keeps_probe`] kept instead of fresh ones (the constraint rule
    /// with `lppo.floored_from_probe`); never, by default.
    fn floored_from_probe(&self) -> bool {
        false
    }

    /// The fraction of training from which the rule keeps the multipliers fixed (the
    /// constraint rule's `settle_frac`); `None` for a rule that moves them to the end.
    fn settles_at(&self) -> Option<f64> {
        None
    }

    /// Whether the rule has fixed the multipliers (the constraint rule's settle has run:
    /// [`Rule::settles_at`] says when it will); never, by default.
    fn settled(&self) -> bool {
        false
    }

    /// Whether the networks started afresh when the multipliers were fixed (the constraint
    /// rule's settle, for a stuck policy); never, by default.
    fn fresh_at_settle(&self) -> bool {
        false
    }

    /// Whether the settle read the threshold off stand-ins for the pooled policies (the
    /// constraint rule with `lppo.runaway_restart`); never, by default.
    fn stood_in(&self) -> bool {
        false
    }

    /// Whether the settle's measured estimate is of a learner that had not converged (the
    /// constraint rule with `lppo.report_unconverged`); never, by default.
    fn unconverged(&self) -> bool {
        false
    }

    /// Whether the settle's measured estimate is a lower bound on the threshold, read off a
    /// probe that had not found what the floor prefers (the constraint rule with
    /// `lppo.unfinished_probe_bound`); never, by default.
    fn lower_bound(&self) -> bool {
        false
    }

    /// Once settled, which episodes the estimate was read off, and why not the mean action
    /// where it was not (the constraint rule with `lppo.mean_action_estimate` on a continuous
    /// action space); `None` by default.
    fn measured_on(&self) -> Option<(Measurement, Option<String>)> {
        None
    }

    /// Whether the learner was unfinished when the rule's controller took it over (the
    /// constraint rule: an extended hold that ran out on a learner still learning, or a
    /// dominated held policy not restarted), once settled; never, by default.
    fn unfinished_at_settle(&self) -> bool {
        false
    }

    /// The fraction of training at which the networks the final phase carries on last
    /// started (the constraint rule's probe restart, or its second restart); 0 by default.
    fn networks_started_at(&self) -> f64 {
        0.0
    }

    /// Whether the rule's estimates are on returns discounted with PPO's `γ` (the
    /// constraint rule with `lppo.discounted_estimate`); undiscounted by default.
    fn measures_discounted(&self) -> bool {
        false
    }

    /// The frontier rule's threshold estimates `ŵ_j` now (`summary.json`'s
    /// `threshold_estimates`); `None` for the other rules or without evidence yet.
    fn threshold_estimates(&self, coefficients: &Coefficients) -> Option<Vec<f64>> {
        let _ = coefficients;
        None
    }

    /// Per higher priority, the rule's threshold estimate with its interval for the run's
    /// report; by default [`Rule::threshold_estimates`] without interval (NaN without one).
    fn estimates(&self, coefficients: &Coefficients) -> Vec<Estimate> {
        let k = coefficients.lambdas().len();
        let w = self
            .threshold_estimates(coefficients)
            .unwrap_or_else(|| vec![f64::NAN; k]);
        w.iter().map(|&w| Estimate::point(w)).collect()
    }

    /// A second estimate reported beside [`Rule::estimates`] as a cross-check (the
    /// constraint rule's controller's own); `None` by default.
    fn cross_check(&self) -> Option<Vec<Estimate>> {
        None
    }

    /// Writes the rule's state into the checkpoint's record of the multipliers.
    fn save(&self, saved: &mut SavedMultipliers) {
        let _ = saved;
    }

    /// Reads the rule's state back from a checkpoint's record (one [`Rule::save`] wrote, or a
    /// checkpoint of the same rule written before the rules had files of their own).
    fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        let _ = saved;
        Ok(())
    }
}

/// Cloning a boxed [`Rule`] (a [`Multipliers`] is cloned with its rule); every `Clone` rule
/// has it.
pub trait CloneRule {
    fn clone_rule(&self) -> Box<dyn Rule>;
}

impl<R: Rule + Clone + 'static> CloneRule for R {
    fn clone_rule(&self) -> Box<dyn Rule> {
        Box::new(self.clone())
    }
}

impl Clone for Box<dyn Rule> {
    fn clone(&self) -> Self {
        self.clone_rule()
    }
}

/// What one rollout tells the multipliers, every vector in **priority order**; each rule reads
/// what it needs.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Evidence {
    /// Per multiplier (`j < m−1`), objective `j`'s clipped surrogate loss `K_j` (the loss
    /// rule's signal).
    pub surrogates: Vec<f64>,
    /// Per multiplier, objective `j`'s mean return over the recent episodes (the return
    /// rule's signal); NaN before any episode has finished.
    pub mean_returns: Vec<f64>,
    /// Undiscounted return vectors of the episodes that finished in this rollout.
    pub episode_returns: Vec<Vec<f64>>,
    /// The same episodes' returns discounted with PPO's `γ` from their first step (NaN
    /// where unknown: an episode begun before a resume from a checkpoint without the sums).
    pub episode_discounted_returns: Vec<Vec<f64>>,
    /// `m × m` batch means `E[A_j A_k]` of the raw GAE advantages (empty when not computed).
    pub advantage_moments: Vec<Vec<f64>>,
    /// With `lppo.mean_action_estimate` on a continuous action space: the episodes that
    /// finished in this update's steps of the env beside the rollout that acts on the policy's
    /// mean (undiscounted and discounted, priority order) — none of them in the fields above;
    /// `None` where there is no such env (a discrete action space, the key off).
    pub mean_action_returns: Option<MeanActionReturns>,
}

/// The episodes of one rollout's mean-action envs, as [`Evidence`] holds them (priority order).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MeanActionReturns {
    pub undiscounted: Vec<Vec<f64>>,
    /// NaN where unknown, as [`Evidence::episode_discounted_returns`].
    pub discounted: Vec<Vec<f64>>,
}

/// Where training is when the multipliers move, and the shared rates there.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Moment {
    /// The fraction of the run's updates done before this one.
    pub progress: f64,
    /// The multiplier learning rate `η_t`.
    pub eta: f64,
    /// The tolerance `τ_t`.
    pub tau: f64,
}

/// What one multiplier update did, for logging.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct MultiplierStep {
    pub tau: f64,
    pub eta: f64,
    /// The signal each multiplier received (NaN where none was available).
    pub signals: Vec<f64>,
    /// The coefficients the update moved to (before any restart's move; what the final
    /// average is taken over).
    pub coefficients: Vec<f64>,
    /// Whether the networks start again from freshly initialised ones now ([`Rule::restart`]).
    pub restart: bool,
    /// Whether the networks, before any restart now, are the probe's at its end: the trainer
    /// keeps a copy for a final phase on the floor ([`Rule::keeps_probe`]).
    pub keep_probe: bool,
    /// Whether the final phase starts now from the kept probe networks, instead of the
    /// current ones or fresh ones ([`Multipliers::final_from_probe`]).
    pub from_probe: bool,
}

/// The `η` and `τ` schedules every rule shares (from `[lppo]`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Rates {
    eta: f64,
    eta_decay_updates: f64,
    tau0: f64,
    tau_final: f64,
    tau_anneal_frac: f64,
}

impl Rates {
    pub fn new(cfg: &LppoConfig) -> Self {
        Rates {
            eta: cfg.eta,
            eta_decay_updates: cfg.eta_decay_updates,
            tau0: cfg.tau0,
            tau_final: cfg.tau_final,
            tau_anneal_frac: cfg.tau_anneal_frac,
        }
    }

    /// `η_t` after `updates` multiplier updates.
    pub fn eta(&self, updates: u64) -> f64 {
        if self.eta_decay_updates > 0.0 {
            self.eta / (1.0 + updates as f64 / self.eta_decay_updates)
        } else {
            self.eta
        }
    }

    /// The tolerance at `progress` ∈ [0, 1] of training.
    pub fn tau(&self, progress: f64) -> f64 {
        let done = if self.tau_anneal_frac <= 0.0 {
            1.0
        } else {
            (progress / self.tau_anneal_frac).min(1.0)
        };
        self.tau0 + (self.tau_final - self.tau0) * done
    }
}

/// The multipliers of a run: the coefficients, the shared schedules and the rule that moves
/// them (its state saved in checkpoints through [`SavedMultipliers`]).
#[derive(Clone, Debug)]
pub struct Multipliers {
    coefficients: Coefficients,
    rates: Rates,
    updates: u64,
    rule: Box<dyn Rule>,
    /// With [`Rule::keeps_probe`]: the fraction of training at which the probe's networks
    /// were kept.
    probe_kept_at: Option<f64>,
    /// Whether the settle put every weight on its floor and the final phase started from the
    /// probe's networks ([`Rule::floored_from_probe`]).
    from_probe: bool,
}

impl Multipliers {
    /// The multipliers a run with `m` objectives starts from, moved by the rule `cfg.signal`.
    pub fn new(m: usize, cfg: &LppoConfig) -> Self {
        let mut coefficients = Coefficients::new(m, cfg);
        let rule = cfg.signal.build(cfg, &mut coefficients);
        Multipliers {
            coefficients,
            rates: Rates::new(cfg),
            updates: 0,
            rule,
            probe_kept_at: None,
            from_probe: false,
        }
    }

    /// Current coefficients in priority order.
    pub fn coefficients(&self) -> Vec<f64> {
        self.coefficients.values()
    }

    /// The multipliers `λ_j` (priority order, all but the lowest priority).
    pub fn lambdas(&self) -> &[f64] {
        self.coefficients.lambdas()
    }

    /// The weight floors (priority order, relative to the lowest priority).
    pub fn floor(&self) -> Vec<f64> {
        self.coefficients.floor()
    }

    /// One update, once per rollout, that takes training from `progress` to `after`
    /// (fractions of the run's updates): the rule moves the multipliers on `evidence`, then
    /// says whether the networks restart, and whether they are the probe's to keep or the
    /// final phase starts from the kept ones.
    pub fn update(&mut self, evidence: &Evidence, progress: f64, after: f64) -> MultiplierStep {
        let now = Moment {
            progress,
            eta: self.rates.eta(self.updates),
            tau: self.rates.tau(progress),
        };
        self.updates += 1;
        let was_settled = self.rule.settled();
        let signals = self.rule.update(&mut self.coefficients, evidence, now);
        let coefficients = self.coefficients.values();
        let restart = self.rule.restart(&mut self.coefficients, progress, after);
        let keep_probe = self.rule.keeps_probe(progress, after);
        if keep_probe {
            self.probe_kept_at = Some(after);
        }
        // A settle on the floor that gives the learner new networks (one the probe dominates,
        // or one that avoided the task) gives it the probe's.
        let from_probe = restart
            && !was_settled
            && self.rule.settled()
            && self.rule.fresh_at_settle()
            && self.rule.floored_from_probe()
            && self.probe_kept_at.is_some()
            && self.settled_on_floor();
        self.from_probe |= from_probe;
        MultiplierStep {
            tau: now.tau,
            eta: now.eta,
            signals,
            coefficients,
            restart,
            keep_probe,
            from_probe,
        }
    }

    /// Per higher priority: the rule's threshold estimate with its interval (the constraint
    /// rule: once settled; before, the current weight without interval; the frontier rule:
    /// the archive's estimate), the weight used now, its floor, and whether it sits there.
    pub fn threshold_report(&self) -> Vec<ThresholdReport> {
        let weights = self.coefficients.weights();
        let floor = self.floor();
        let estimates = self.rule.estimates(&self.coefficients);
        let cross_check = self.rule.cross_check();
        let measured_on = self.rule.measured_on();
        (0..weights.len())
            .map(|j| ThresholdReport {
                priority: j,
                threshold: estimates[j],
                weight: weights[j],
                floor: floor[j],
                floored: set_by_floor(weights[j], estimates[j].estimate, floor[j]),
                controller: cross_check.as_ref().map(|e| e[j]),
                discounted: self.rule.measures_discounted(),
                stood_in: self.rule.stood_in(),
                fresh_at_settle: self.rule.fresh_at_settle() && !self.from_probe,
                from_probe: self.from_probe,
                unconverged: self.rule.unconverged(),
                lower_bound: self.rule.lower_bound(),
                measured_on: measured_on.as_ref().map(|m| m.0),
                sampled_because: measured_on.as_ref().and_then(|m| m.1.clone()),
            })
            .collect()
    }

    /// The fraction of training from which the multipliers stay fixed, if the rule fixes
    /// them before the end ([`Rule::settles_at`]).
    pub fn settles_at(&self) -> Option<f64> {
        self.rule.settles_at()
    }

    /// Whether the networks started afresh when the multipliers were fixed
    /// ([`Rule::fresh_at_settle`]).
    pub fn fresh_at_settle(&self) -> bool {
        self.rule.fresh_at_settle()
    }

    /// Whether the learner was unfinished when the rule's controller took it over
    /// ([`Rule::unfinished_at_settle`]).
    pub fn unfinished_at_settle(&self) -> bool {
        self.rule.unfinished_at_settle()
    }

    /// Whether the rule has fixed the multipliers ([`Rule::settled`]).
    pub fn settled(&self) -> bool {
        self.rule.settled()
    }

    /// Whether the rule has settled and put every weight on its floor
    /// (`ThresholdReport::floored`); false before the settle, whatever the weights are then.
    pub fn settled_on_floor(&self) -> bool {
        self.rule.settled() && self.threshold_report().iter().all(|r| r.floored)
    }

    /// The fraction of training at which the networks last started
    /// ([`Rule::networks_started_at`]).
    pub fn networks_started_at(&self) -> f64 {
        self.rule.networks_started_at()
    }

    /// Where the final phase started from the probe's networks ([`Rule::floored_from_probe`]):
    /// the fraction of training at which the probe ended and they were kept.
    pub fn final_from_probe(&self) -> Option<f64> {
        self.probe_kept_at.filter(|_| self.from_probe)
    }

    /// The frontier rule's threshold estimates `ŵ_j` now (priority order, one per multiplier;
    /// what `signal/*` logs). `None` for the other rules or while the archive is empty.
    pub fn threshold_estimates(&self) -> Option<Vec<f64>> {
        self.rule.threshold_estimates(&self.coefficients)
    }

    /// The multipliers as a checkpoint holds them.
    pub fn saved(&self) -> SavedMultipliers {
        let mut saved = SavedMultipliers::of(&self.coefficients, self.updates);
        saved.probe_kept_at = self.probe_kept_at;
        saved.from_probe = self.from_probe;
        self.rule.save(&mut saved);
        saved
    }

    /// Continues from a checkpoint's multipliers (of a run with this rule and as many
    /// objectives); the settings stay this run's.
    pub fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        self.coefficients.restore(saved)?;
        self.rule.restore(saved)?;
        self.updates = saved.updates;
        self.probe_kept_at = saved.probe_kept_at;
        self.from_probe = saved.from_probe;
        Ok(())
    }
}

#[cfg(test)]
mod tests;
