//! The constraint rule ([`super::Signal::Constraint`]): a Lagrangian on
//! `J_j ≥ best J_j − ε_j` whose evidence is policy-level returns with error bars, checked
//! against the exchange rate between two measured policies.
//!
//! Training runs in four phases (fractions of training):
//!
//! 1. **probe** (`explore_frac`) at the floor weights: the policy learns what the floor
//!    prefers — in the hard regime the task-greedy behaviour `G` that `w*` is about. Its
//!    returns over the probe's second half are pooled, one rollout's snapshot at a time.
//! 2. **hold** (`hold_frac`, after a network restart, or on the probe's networks without
//!    `restart`): the weights sit at their start
//!    (`lambda_init`: 22 for two objectives), so the fresh policy learns the higher
//!    priorities first; `best J_j` is measured. A fresh learner can still take the greedy
//!    route first and keep it (on `lex-corridor-hard` the near exit is found before the far
//!    one); then `S` would be `G` and the weight floored. So at the end of the hold, when the
//!    held policy is no safer than `G` on any higher priority (beyond the error bars and
//!    `ε_j`) while some episode seen was safer than `G` by more than `ε_j`, the rule asks
//!    for fresh networks once more ([`Controller::take_restart_request`]) and holds again
//!    for `hold_frac` at `restart_boost` (3) times the start, where the greedy route no
//!    longer pays even against wandering (if there is room for that hold and a controller
//!    after it before `settle_frac`).
//! 3. **control** (until `settle_frac`): the Lagrangian below moves the weights; the
//!    snapshots of its second half that meet every constraint are pooled as the constrained
//!    policy `S`.
//! 4. **settle**: `ŵ_j` is the exchange rate between `S` and `G` with its interval
//!    ([`exchange_rate`]); the weights stay at `max(floor_j, (1 + settle_margin)·ŵ_hi)` for
//!    the rest of training, or at the floor where `G` was not less safe than `S` by more
//!    than the error bars and the slack `ε_j` (the floor already gave a safe learner). The
//!    policy carries on from the controlled one, which is already close to the optimum —
//!    except after a second hold that ends on the floor with a policy no safer than `G` and
//!    worse at the lowest priority: that hold found nothing safer (on noisy rewards a lucky
//!    episode can ask for it), its boosted learner learned to avoid the task, and fresh
//!    networks at the floor take the rest of training.
//!
//! The pools are measurements of one behaviour each, not of a run's history: `G` is pooled
//! from the probe's snapshots whose return under the floor weights reaches the best one's
//! (within error bars and a slack of `tolerance` times their spread) — a probe that
//! collapses for a few rollouts is left out, which would otherwise make `G` look less safe
//! *and* slower and the rate too shallow (`lex-grid-hard`: 4.9 instead of 10) — and `S`
//! from the constraint-meeting snapshots whose lowest-priority return reaches the best
//! one's: the cheapest safe behaviour, not a safe policy still wandering (which makes the
//! rate too steep) nor one that flipped to the greedy route under a weight below `w*`.
//! The slack `ε_j` is fixed once the controller starts, so a policy collapsing under it
//! does not loosen its constraint.
//!
//! Why a controller *and* a rate: the weight at which the constraint just holds is the
//! exchange rate of the trade-off at the optimum, so the controller brings `S` to the
//! cheapest safe behaviour (a policy held at a high weight over-insures: on a speed limit it
//! drives well below it, and its rate to `G` would be too steep); but a policy that has
//! settled on a safe route keeps it as its weight falls, so the controller alone cannot see
//! a competing route and its weight would fall to the floor. The rate between the two
//! measured policies sees exactly that competitor. It is exact on a front that is a segment
//! (two routes and their mixtures, or a linear penalty) and a lower bound where the front
//! is curved; the controller's own estimate (the geometric mean of its weights over its
//! second half) is reported beside it as a cross-check.
//!
//! * **Evidence.** The episodes that finish in one rollout were collected by (nearly) one
//!   policy; their mean return vector and its standard error ([`Snapshot`]) are a measurement
//!   of that policy, not of one lucky or unlucky episode.
//! * **Constraint.** `best_j` is the best lower confidence bound `mean − z·se` of objective
//!   `j` over the snapshots so far (for `j > 0`, over those that met the constraints above
//!   `j`); `ε_j` is `tolerance` times the spread of objective `j`'s snapshot means. The error
//!   `e_j = ((best_j − ε_j) − (mean_j + z·se_j)) / ε_j`, clipped to ±1, is positive when the
//!   current policy is significantly below the constraint.
//! * **Controller.** The weight `w_j` (relative to the lowest priority) moves in log space,
//!   PID-style (Stooke et al. 2020): `I_j += η e_j`, `log w_j = I_j + k_p e_j + k_d Δe_j`,
//!   never below `log floor_j` (the integral is clamped there too, against wind-up). Working
//!   in log space makes one gain fit thresholds of 0.1 and of 10.
//! * **Estimate.** The Lagrangian settles where the policy just meets the constraint, and the
//!   weight there is the exchange rate of the trade-off at the optimum — `w*`, whether the
//!   front is a segment (mixtures of two routes) or a curve. At `settle_frac` the estimate
//!   `ŵ_j` is the geometric mean of the weights over the second half of the controller's
//!   run, with a t-interval `[ŵ_lo, ŵ_hi]` from batch means (five consecutive batches), and
//!   the weight is fixed at `max(floor_j, (1 + margin)·ŵ_hi)` so the policy settles on the
//!   optimum.

use serde::{Deserialize, Serialize};

use super::MIN_WEIGHT;

/// The largest weight the controller moves to (the smallest is [`MIN_WEIGHT`]).
const MAX_WEIGHT: f64 = 1e6;
/// Batches of the estimation window (the t-interval has `BATCHES − 1` degrees of freedom).
const BATCHES: usize = 5;

/// One policy's measured returns: the episodes that finished in one rollout.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub episodes: usize,
    /// Mean return per objective (priority order).
    pub mean: Vec<f64>,
    /// Standard error of each mean.
    pub se: Vec<f64>,
}

impl Snapshot {
    /// The snapshot of `returns` (one vector per episode, `m` objectives); `None` with fewer
    /// than two episodes (no error bar) or a non-finite return.
    pub fn of(returns: &[Vec<f64>], m: usize) -> Option<Snapshot> {
        let n = returns.len();
        if n < 2
            || returns
                .iter()
                .any(|r| r.len() != m || r.iter().any(|x| !x.is_finite()))
        {
            return None;
        }
        let mean: Vec<f64> = (0..m)
            .map(|j| returns.iter().map(|r| r[j]).sum::<f64>() / n as f64)
            .collect();
        let se = (0..m)
            .map(|j| {
                let var = returns
                    .iter()
                    .map(|r| (r[j] - mean[j]).powi(2))
                    .sum::<f64>()
                    / (n - 1) as f64;
                (var / n as f64).sqrt()
            })
            .collect();
        Some(Snapshot {
            episodes: n,
            mean,
            se,
        })
    }
}

/// A threshold estimate with its interval, in weight units (lowest priority = 1); NaN
/// (`null` in JSON) where there is none.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    #[serde(with = "nullable")]
    pub estimate: f64,
    #[serde(with = "nullable")]
    pub low: f64,
    #[serde(with = "nullable")]
    pub high: f64,
}

/// `f64` fields that may be NaN, written as `null` (JSON has no NaN) and read back as NaN.
pub(crate) mod nullable {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

/// Where in training the controller is.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Phase {
    /// Weights at the floor; returns are pooled into `G` when `pooling`.
    Probe { pooling: bool },
    /// Weights at their start; `best` is measured once `measuring`; returns are pooled into
    /// `S` when `pooling`.
    Hold { measuring: bool, pooling: bool },
    /// The controller moves the weights; returns are pooled into `S` when `pooling`. On the
    /// first control step, when `can_retry`, a held policy no safer than the probe asks for
    /// a second restart and hold ([`Controller::take_restart_request`]).
    /// The second hold starts the weights at `boost` times their first start.
    Control {
        pooling: bool,
        can_retry: bool,
        boost: f64,
    },
    /// Weights fixed at the estimate.
    Settled,
}

/// Running sums of episode return vectors: their mean and its standard error.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pool {
    pub episodes: usize,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl Pool {
    pub fn add(&mut self, returns: &[Vec<f64>]) {
        for r in returns {
            if r.iter().any(|x| !x.is_finite()) {
                continue;
            }
            if self.sum.len() != r.len() {
                self.sum = vec![0.0; r.len()];
                self.sum_sq = vec![0.0; r.len()];
                self.episodes = 0;
            }
            for (j, x) in r.iter().enumerate() {
                self.sum[j] += x;
                self.sum_sq[j] += x * x;
            }
            self.episodes += 1;
        }
    }

    /// The pool of one rollout's episodes; `None` with fewer than two.
    pub fn part(returns: &[Vec<f64>]) -> Option<Pool> {
        let mut pool = Pool::default();
        pool.add(returns);
        (pool.episodes >= 2).then_some(pool)
    }

    /// Adds every episode of `other`.
    pub fn merge(&mut self, other: &Pool) {
        if other.episodes == 0 {
            return;
        }
        if self.sum.len() != other.sum.len() {
            *self = other.clone();
            return;
        }
        for j in 0..self.sum.len() {
            self.sum[j] += other.sum[j];
            self.sum_sq[j] += other.sum_sq[j];
        }
        self.episodes += other.episodes;
    }

    /// The pooled snapshot; `None` with fewer than two episodes.
    pub fn snapshot(&self) -> Option<Snapshot> {
        let n = self.episodes as f64;
        if self.episodes < 2 {
            return None;
        }
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let se = self
            .sum_sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / n - m * m).max(0.0) * n / (n - 1.0) / n).sqrt())
            .collect();
        Some(Snapshot {
            episodes: self.episodes,
            mean,
            se,
        })
    }
}

/// The controller's state, one entry per multiplier (priority order; saved in checkpoints).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Controller {
    /// The weights the ramp ends at.
    start: Vec<f64>,
    /// Returns of the probe (`G`) and of the controlled policy (`S`; only snapshots that
    /// meet every constraint).
    probe: Pool,
    constrained: Pool,
    /// The probe's and the constrained policy's pooled snapshots one by one: at the settle
    /// `G` is pooled from those the floor weights prefer (a transient collapse of the probe
    /// is left out) and `S` from those best at the lowest priority (the cheapest safe
    /// behaviour, not a safe policy still wandering).
    #[serde(default)]
    probe_parts: Vec<Pool>,
    #[serde(default)]
    constrained_parts: Vec<Pool>,

    /// The best single-episode return of each objective seen (evidence that a behaviour
    /// better on it than the probe exists).
    #[serde(default)]
    episode_best: Vec<f64>,
    /// The progress at which a second restart and hold began, if one did.
    #[serde(default)]
    retried_at: Option<f64>,
    /// Set by the step that asks for the second restart; the trainer takes it.
    #[serde(default)]
    restart_requested: bool,
    /// The exchange rate between `S` and `G`, once settled.
    rate: Option<Vec<Estimate>>,
    integral: Vec<f64>,
    log_weights: Vec<f64>,
    prev_error: Vec<f64>,
    best: Vec<Option<f64>>,
    spread: Vec<Option<(f64, f64)>>,
    /// Applied log weights, one row per update of the control phase.
    history: Vec<Vec<f64>>,
    /// The controller's own estimate (geometric mean weight of its second half), a
    /// cross-check reported beside the rate.
    controller_estimates: Option<Vec<Estimate>>,
    estimates: Option<Vec<Estimate>>,
}

/// What one step of the controller saw, for logging.
#[derive(Clone, Debug, PartialEq)]
pub struct ControlStep {
    /// The weights to apply now (lowest priority = 1).
    pub weights: Vec<f64>,
    /// The constraint errors `e_j` (NaN where there was no evidence).
    pub errors: Vec<f64>,
}

impl Controller {
    /// A controller whose weights start at `initial` and whose ramp ends at `start` (one
    /// per multiplier).
    pub fn new(initial: &[f64], start: &[f64]) -> Self {
        let k = initial.len();
        let log: Vec<f64> = initial
            .iter()
            .map(|w| w.clamp(MIN_WEIGHT, MAX_WEIGHT).ln())
            .collect();
        Controller {
            start: start.to_vec(),
            probe: Pool::default(),
            constrained: Pool::default(),
            probe_parts: Vec::new(),
            constrained_parts: Vec::new(),
            episode_best: Vec::new(),
            retried_at: None,
            restart_requested: false,
            rate: None,
            integral: log.clone(),
            log_weights: log,
            prev_error: vec![0.0; k],
            best: vec![None; k],
            spread: vec![None; k],
            history: Vec::new(),
            controller_estimates: None,
            estimates: None,
        }
    }

    /// The weights applied now.
    pub fn weights(&self) -> Vec<f64> {
        self.log_weights.iter().map(|l| l.exp()).collect()
    }

    /// The progress at which the second restart and hold began, if there was one.
    pub fn retried_at(&self) -> Option<f64> {
        self.retried_at
    }

    /// Whether the last step asked for fresh networks (the second restart); clears the
    /// request.
    pub fn take_restart_request(&mut self) -> bool {
        std::mem::take(&mut self.restart_requested)
    }

    /// The estimates `ŵ_j` with intervals, once settled.
    pub fn estimates(&self) -> Option<&[Estimate]> {
        self.estimates.as_deref()
    }

    /// The controller's own estimate (its geometric mean weight over its second half), once
    /// settled.
    pub fn controller_estimates(&self) -> Option<&[Estimate]> {
        self.controller_estimates.as_deref()
    }

    /// The exchange rate between the constrained policy `S` and the probe `G`, once settled
    /// (NaN entries where the two did not differ significantly or one is missing).
    pub fn rate(&self) -> Option<&[Estimate]> {
        self.rate.as_deref()
    }

    /// One step at `progress` ∈ [0, 1] of training. `returns` (priority order, all `m`
    /// objectives) are the episodes that finished in this rollout; `floor` the weight
    /// floors; the gains as in [`super::LppoConfig`].
    pub fn step(
        &mut self,
        returns: &[Vec<f64>],
        mut phase: Phase,
        floor: &[f64],
        gains: Gains,
        progress: f64,
    ) -> ControlStep {
        let k = self.log_weights.len();
        let snapshot = Snapshot::of(returns, k + 1);
        if let Some(s) = snapshot.as_ref() {
            self.remember_episodes(returns);
            if let Phase::Control {
                can_retry: true,
                boost,
                ..
            } = phase
            {
                if self.history.is_empty()
                    && self.retried_at.is_none()
                    && self.fell_to_probe(s, gains)
                {
                    // The safety-first policy learned what the floor prefers: fresh networks
                    // and a second hold.
                    self.retried_at = Some(progress);
                    self.restart_requested = true;
                    for w in self.start.iter_mut() {
                        *w *= boost;
                    }
                    self.constrained = Pool::default();
                    self.constrained_parts.clear();
                    phase = Phase::Hold {
                        measuring: true,
                        pooling: false,
                    };
                }
            }
        }
        let mut errors = vec![f64::NAN; k];
        let measuring = matches!(
            phase,
            Phase::Hold {
                measuring: true,
                ..
            } | Phase::Control { .. }
        );
        if let Some(s) = snapshot.as_ref() {
            match phase {
                // The spread (and so the slack ε_j) covers every policy seen up to the end of
                // the hold, the probe's first, untrained ones included; it is fixed while the
                // controller runs (a policy collapsing under it does not loosen the constraint).
                Phase::Probe { .. }
                | Phase::Hold {
                    measuring: true, ..
                } => self.widen(s),
                _ => {}
            }
            if measuring {
                self.measure(s, gains);
                errors = self.errors(s, gains);
            }
        }
        let meets_all = snapshot
            .as_ref()
            .is_some_and(|s| (0..k).all(|j| self.meets(j, s, gains)));
        match phase {
            Phase::Probe { pooling } => {
                if pooling {
                    self.probe.add(returns);
                    if let Some(part) = Pool::part(returns) {
                        self.probe_parts.push(part);
                    }
                }
                self.log_weights = floor.iter().map(|f| f.max(MIN_WEIGHT).ln()).collect();
            }
            Phase::Hold { pooling, .. } => {
                if pooling && meets_all {
                    self.constrained.add(returns);
                    if let Some(part) = Pool::part(returns) {
                        self.constrained_parts.push(part);
                    }
                }
                self.log_weights = (0..k)
                    .map(|j| self.start[j].max(floor[j]).max(MIN_WEIGHT).ln())
                    .collect();
                self.integral = self.log_weights.clone();
            }
            Phase::Control { pooling, .. } => {
                if pooling && meets_all {
                    self.constrained.add(returns);
                    if let Some(part) = Pool::part(returns) {
                        self.constrained_parts.push(part);
                    }
                }
                for (j, &e) in errors.iter().enumerate() {
                    if !e.is_finite() {
                        continue;
                    }
                    let lowest = floor[j].max(MIN_WEIGHT).ln();
                    self.integral[j] =
                        (self.integral[j] + gains.eta * e).clamp(lowest, MAX_WEIGHT.ln());
                    let pid = self.integral[j] + gains.kp * e + gains.kd * (e - self.prev_error[j]);
                    self.log_weights[j] = pid.clamp(lowest, MAX_WEIGHT.ln());
                    self.prev_error[j] = e;
                }
                self.history.push(self.log_weights.clone());
            }
            Phase::Settled => {
                if self.estimates.is_none() {
                    self.settle(floor, gains, snapshot.as_ref());
                }
            }
        }
        ControlStep {
            weights: self.weights(),
            errors,
        }
    }

    /// Widens the spread of each objective's snapshot means by `s`.
    fn widen(&mut self, s: &Snapshot) {
        for (j, spread) in self.spread.iter_mut().enumerate() {
            let mean = s.mean[j];
            let (lo, hi) = spread.unwrap_or((mean, mean));
            *spread = Some((lo.min(mean), hi.max(mean)));
        }
    }

    /// Updates `best_j`.
    fn measure(&mut self, s: &Snapshot, gains: Gains) {
        let k = self.log_weights.len();
        let mut meets_above = true;
        for j in 0..k {
            let lcb = s.mean[j] - gains.z * s.se[j];
            if meets_above {
                self.best[j] = Some(self.best[j].map_or(lcb, |b| b.max(lcb)));
            }
            meets_above &= self.meets(j, s, gains);
        }
    }

    /// Keeps the best single-episode return of each objective.
    fn remember_episodes(&mut self, returns: &[Vec<f64>]) {
        remember_best(&mut self.episode_best, returns);
    }

    /// Did the held policy `s` learn what the floor prefers? It is no better than the probe
    /// `G` on any higher priority (by more than the error bars and the slack), while some
    /// episode seen was better than `G` on one of them by more than the slack — a behaviour
    /// better on it may exist, and a fresh safety-first learner may find it. (On noisy
    /// rewards a lucky episode is enough: the second hold is then a waste of budget, and
    /// the settle hands a policy that learned to avoid the task to a fresh learner at the
    /// floor.)
    fn fell_to_probe(&self, s: &Snapshot, gains: Gains) -> bool {
        let Some(g) = self.probe.snapshot() else {
            return false;
        };
        let k = self.log_weights.len();
        let margin = |j: usize, se: f64| (gains.z * se.hypot(g.se[j])).max(self.slack(j, gains));
        let safer = (0..k).any(|j| s.mean[j] - g.mean[j] > margin(j, s.se[j]));
        let room = (0..k).any(|j| {
            self.episode_best
                .get(j)
                .is_some_and(|best| best - g.mean[j] > margin(j, 0.0))
        });
        !safer && room
    }

    /// `ε_j`: the tolerance times the spread of objective `j`'s snapshot means.
    fn slack(&self, j: usize, gains: Gains) -> f64 {
        let (lo, hi) = self.spread[j].unwrap_or((0.0, 0.0));
        let scale = self.best[j].map_or(1.0, |b| b.abs()).max(1.0);
        (gains.tolerance * (hi - lo)).max(1e-9 * scale)
    }

    /// Does snapshot `s` meet objective `j`'s constraint (its upper bound reaches it)?
    fn meets(&self, j: usize, s: &Snapshot, gains: Gains) -> bool {
        match self.best[j] {
            Some(best) => s.mean[j] + gains.z * s.se[j] >= best - self.slack(j, gains),
            None => true,
        }
    }

    fn errors(&self, s: &Snapshot, gains: Gains) -> Vec<f64> {
        (0..self.log_weights.len())
            .map(|j| match self.best[j] {
                Some(best) => {
                    let eps = self.slack(j, gains);
                    (((best - eps) - (s.mean[j] + gains.z * s.se[j])) / eps).clamp(-1.0, 1.0)
                }
                None => f64::NAN,
            })
            .collect()
    }

    /// Reads the estimates off the second half of the control phase and the two pooled
    /// policies, and fixes the weights.
    fn settle(&mut self, floor: &[f64], gains: Gains, now: Option<&Snapshot>) {
        let k = self.log_weights.len();
        let window = &self.history[self.history.len() / 2..];
        let controller: Vec<Estimate> = (0..k)
            .map(|j| {
                let logs: Vec<f64> = window.iter().map(|row| row[j]).collect();
                log_mean_interval(&logs).unwrap_or_else(|| {
                    let w = self.log_weights[j].exp();
                    Estimate {
                        estimate: w,
                        low: f64::NAN,
                        high: f64::NAN,
                    }
                })
            })
            .collect();
        let slack: Vec<f64> = (0..k).map(|j| self.slack(j, gains)).collect();
        let probe = self.preferred_probe(floor, gains);
        let constrained = self.cheapest_constrained(gains);
        let rate = match (constrained.snapshot(), probe.snapshot()) {
            (Some(s), Some(g)) => exchange_rate(&s, &g, floor, &slack, gains),
            _ => vec![NO_ESTIMATE; k],
        };
        // The exchange rate between the two measured policies is the estimate; where the
        // probe was not significantly less safe than the constrained policy (NaN: no
        // trade-off seen), the floor weight already gave a safe learner and the floor stands.
        let estimates = rate.clone();
        for (j, e) in estimates.iter().enumerate() {
            let on_floor = !e.estimate.is_finite() || e.estimate <= floor[j];
            // The upper end of the interval: the weight at which the threshold is covered.
            let high = if e.high.is_finite() {
                e.high
            } else {
                e.estimate
            };
            let w = if on_floor {
                floor[j]
            } else {
                (high * (1.0 + gains.settle_margin)).max(floor[j])
            };
            self.log_weights[j] = w.max(MIN_WEIGHT).ln();
        }
        // After a second hold that found nothing safer than the probe either, a policy that
        // is no safer than the probe and worse at the lowest priority (at the boosted weight
        // it may have learned to avoid the task altogether) is of no use: a fresh learner at
        // the floor takes the rest of training, as the probe did.
        let floored = estimates
            .iter()
            .zip(floor)
            .all(|(e, f)| !e.estimate.is_finite() || e.estimate <= *f);
        if self.retried_at.is_some() && floored {
            if let (Some(s), Some(g)) = (now, self.probe.snapshot()) {
                let apart = |j: usize| gains.z * s.se[j].hypot(g.se[j]);
                let safer = (0..k).any(|j| s.mean[j] - g.mean[j] > apart(j).max(slack[j]));
                let slower = g.mean[k] - s.mean[k] > apart(k);
                self.restart_requested = !safer && slower;
            }
        }
        self.rate = Some(rate);
        self.controller_estimates = Some(controller);
        self.estimates = Some(estimates);
    }
}

impl Controller {
    /// `G`: the probe's pooled snapshots whose return under the floor weights
    /// (`Σ_j floor_j J_j + J_lowest`) reaches, within its error bar and the slack, the best
    /// such lower bound among them — what the floor weights prefer, without the snapshots of
    /// a policy that collapsed for a while. The slack is `tolerance` times the spread of
    /// those returns over the parts. Without parts (a checkpoint of an older run): every
    /// pooled episode.
    fn preferred_probe(&self, floor: &[f64], gains: Gains) -> Pool {
        let weights: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        best_parts(&self.probe_parts, &weights, gains).unwrap_or_else(|| self.probe.clone())
    }

    /// `S`: the constrained policy's pooled snapshots (all met the constraints) whose
    /// lowest-priority return reaches, within its error bar and the slack, the best lower
    /// bound among them; without parts, every pooled episode.
    fn cheapest_constrained(&self, gains: Gains) -> Pool {
        let k = self.log_weights.len();
        let weights: Vec<f64> = (0..=k).map(|j| if j == k { 1.0 } else { 0.0 }).collect();
        best_parts(&self.constrained_parts, &weights, gains)
            .unwrap_or_else(|| self.constrained.clone())
    }
}

/// Keeps the best single-episode return of each objective of `returns` in `best`.
fn remember_best(best: &mut Vec<f64>, returns: &[Vec<f64>]) {
    for r in returns {
        if best.len() != r.len() {
            *best = vec![f64::NEG_INFINITY; r.len()];
        }
        for (b, x) in best.iter_mut().zip(r) {
            *b = b.max(*x);
        }
    }
}

/// The pool of those `parts` whose return under `weights` (`Σ_j weights_j J_j`), plus `z`
/// standard errors, reaches the best such lower bound among them less the slack
/// (`tolerance` times the spread of the parts' weighted means); `None` without parts.
fn best_parts(parts: &[Pool], weights: &[f64], gains: Gains) -> Option<Pool> {
    let scalar = |p: &Pool| -> Option<(f64, f64)> {
        let s = p.snapshot()?;
        let mean = weights.iter().zip(&s.mean).map(|(w, m)| w * m).sum::<f64>();
        let var = weights
            .iter()
            .zip(&s.se)
            .map(|(w, e)| (w * e).powi(2))
            .sum::<f64>();
        Some((mean, var.sqrt()))
    };
    let scored: Vec<(&Pool, f64, f64)> = parts
        .iter()
        .filter_map(|p| scalar(p).map(|(m, se)| (p, m, se)))
        .collect();
    if scored.is_empty() {
        return None;
    }
    let best = scored
        .iter()
        .map(|(_, m, se)| m - gains.z * se)
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = scored
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, m, _)| {
            (lo.min(*m), hi.max(*m))
        });
    let slack = gains.tolerance * (hi - lo);
    let mut pool = Pool::default();
    for (p, m, se) in scored {
        if m + gains.z * se >= best - slack {
            pool.merge(p);
        }
    }
    Some(pool)
}

const NO_ESTIMATE: Estimate = Estimate {
    estimate: f64::NAN,
    low: f64::NAN,
    high: f64::NAN,
};

/// The thresholds between two measured policies — the constrained `s` and the probe `g` —
/// with intervals: `super::frontier_thresholds` of the two mean return vectors, and of the
/// vectors moved `z` standard errors towards (low end) and away from (high end) each other.
/// Two means closer than `z` standard errors of their difference count as equal; an
/// objective on which `g` is not worse than `s` by more than that and by more than its
/// slack `ε_j` (the constraint's own tolerance) gets NaN: no trade-off seen.
pub fn exchange_rate(
    s: &Snapshot,
    g: &Snapshot,
    floor: &[f64],
    slack: &[f64],
    gains: Gains,
) -> Vec<Estimate> {
    let m = s.mean.len();
    let k = m - 1;
    let diff_se: Vec<f64> = (0..m).map(|j| s.se[j].hypot(g.se[j])).collect();
    let resolution: Vec<f64> = diff_se.iter().map(|d| gains.z * d).collect();
    let weight_of = |j: usize, w: f64| (w * (1.0 + gains.margin)).max(floor[j]);
    let rate = |s: &[f64], g: &[f64]| {
        super::frontier_thresholds(&[s.to_vec(), g.to_vec()], &resolution, weight_of)
    };
    let shifted = |sign: f64| -> (Vec<f64>, Vec<f64>) {
        // sign = +1: g better on everything, s worse (steeper rate); −1: the reverse.
        let s2 = (0..m)
            .map(|j| s.mean[j] - sign * gains.z * s.se[j])
            .collect();
        let g2 = (0..m)
            .map(|j| g.mean[j] + sign * gains.z * g.se[j])
            .collect();
        (s2, g2)
    };
    let mid = rate(&s.mean, &g.mean);
    let (sh, gh) = shifted(1.0);
    let (sl, gl) = shifted(-1.0);
    let (high, low) = (rate(&sh, &gh), rate(&sl, &gl));
    (0..k)
        .map(|j| {
            let significant = s.mean[j] - g.mean[j] > resolution[j].max(slack[j]);
            if !significant || mid.len() != k {
                return NO_ESTIMATE;
            }
            Estimate {
                estimate: mid[j],
                low: low.get(j).copied().unwrap_or(f64::NAN).min(mid[j]),
                high: high.get(j).copied().unwrap_or(f64::NAN).max(mid[j]),
            }
        })
        .collect()
}

/// The controller's settings (from [`super::LppoConfig`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Gains {
    pub eta: f64,
    pub kp: f64,
    pub kd: f64,
    pub tolerance: f64,
    pub z: f64,
    pub margin: f64,
    pub settle_margin: f64,
}

/// The geometric mean of `exp(logs)` with a 95 % t-interval from [`BATCHES`] batch means
/// (fewer when `logs` is short); `None` for fewer than two values.
pub fn log_mean_interval(logs: &[f64]) -> Option<Estimate> {
    let n = logs.len();
    if n < 2 {
        return None;
    }
    let batches = BATCHES.min(n);
    let means: Vec<f64> = (0..batches)
        .map(|b| {
            let part = &logs[b * n / batches..(b + 1) * n / batches];
            part.iter().sum::<f64>() / part.len() as f64
        })
        .collect();
    let mean = means.iter().sum::<f64>() / batches as f64;
    let var = means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (batches - 1) as f64;
    let half = t975(batches - 1) * (var / batches as f64).sqrt();
    Some(Estimate {
        estimate: mean.exp(),
        low: (mean - half).exp(),
        high: (mean + half).exp(),
    })
}

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom (1 ≤ dof; ≥ 10 ≈ 2.23).
fn t975(dof: usize) -> f64 {
    const T: [f64; 10] = [12.71, 4.30, 3.18, 2.78, 2.57, 2.45, 2.36, 2.31, 2.26, 2.23];
    T[dof.clamp(1, 10) - 1]
}

#[cfg(test)]
mod tests {
    use super::*;

    fn gains() -> Gains {
        Gains {
            eta: 0.1,
            kp: 0.0,
            kd: 0.0,
            tolerance: 0.05,
            z: 2.0,
            margin: 0.2,
            settle_margin: 0.5,
        }
    }

    /// Two episodes whose mean is `mean` and whose standard error is `se` (per objective).
    fn episodes(mean: &[f64], se: &[f64]) -> Vec<Vec<f64>> {
        let lo = mean.iter().zip(se).map(|(m, s)| m - s).collect();
        let hi = mean.iter().zip(se).map(|(m, s)| m + s).collect();
        vec![lo, hi]
    }

    const HOLD: Phase = Phase::Hold {
        measuring: true,
        pooling: false,
    };
    const CONTROL: Phase = Phase::Control {
        pooling: false,
        can_retry: false,
        boost: 3.0,
    };

    #[test]
    fn snapshot_means_and_standard_errors_match_hand_values() {
        let s = Snapshot::of(&[vec![0.0, -2.0], vec![-1.0, -1.0], vec![-2.0, -3.0]], 2).unwrap();
        assert_eq!(s.mean, vec![-1.0, -2.0]);
        // sample variance 1 → se = 1/√3
        assert!((s.se[0] - 1.0 / 3f64.sqrt()).abs() < 1e-12);
        assert!(
            Snapshot::of(&[vec![0.0, 1.0]], 2).is_none(),
            "one episode: no error bar"
        );
        assert!(Snapshot::of(&[vec![0.0, f64::NAN], vec![0.0, 1.0]], 2).is_none());
        let e = episodes(&[1.0, -3.0], &[0.5, 0.25]);
        let s = Snapshot::of(&e, 2).unwrap();
        assert!((s.se[0] - 0.5).abs() < 1e-12 && (s.mean[1] + 3.0).abs() < 1e-12);
        let mut pool = Pool::default();
        pool.add(&e[..1]);
        pool.add(&e[1..]);
        assert_eq!(pool.snapshot(), Some(s), "pooled = all at once");
    }

    #[test]
    fn weight_falls_while_the_constraint_holds_and_rises_when_it_breaks() {
        let mut c = Controller::new(&[20.0], &[20.0]);
        let floor = [0.0];
        // Hold: the safe policy at 0 ± 0.01 and an early policy at −10 set best and spread.
        c.step(
            &episodes(&[-10.0, -5.0], &[0.1, 0.1]),
            HOLD,
            &floor,
            gains(),
            0.5,
        );
        c.step(
            &episodes(&[0.0, -5.0], &[0.01, 0.1]),
            HOLD,
            &floor,
            gains(),
            0.5,
        );
        assert!((c.weights()[0] - 20.0).abs() < 1e-9, "held");
        // best = −0.02, ε = 0.5: a policy at 0 is well inside → e = −1, log w falls by η.
        let step = c.step(
            &episodes(&[0.0, -5.0], &[0.01, 0.1]),
            CONTROL,
            &floor,
            gains(),
            0.5,
        );
        assert_eq!(step.errors, vec![-1.0]);
        assert!((c.weights()[0] - 20.0 * (-0.1f64).exp()).abs() < 1e-9);
        // A policy at −2 is far below best − ε = −0.52: e = +1, back up.
        c.step(
            &episodes(&[-2.0, -3.0], &[0.01, 0.1]),
            CONTROL,
            &floor,
            gains(),
            0.5,
        );
        assert!((c.weights()[0] - 20.0).abs() < 1e-9);
        // A policy just at the constraint moves it little: e = (−0.52 − (−0.5 + 0.02))/0.5.
        let step = c.step(
            &episodes(&[-0.5, -3.0], &[0.01, 0.1]),
            CONTROL,
            &floor,
            gains(),
            0.5,
        );
        assert!(
            (step.errors[0] - (-0.04 / 0.5)).abs() < 1e-9,
            "{:?}",
            step.errors
        );
    }

    #[test]
    fn the_weight_never_goes_below_its_floor_and_no_evidence_changes_nothing() {
        let mut c = Controller::new(&[3.0], &[3.0]);
        let floor = [2.0];
        c.step(
            &episodes(&[-1.0, 0.0], &[0.0, 0.0]),
            HOLD,
            &floor,
            gains(),
            0.5,
        );
        for _ in 0..50 {
            c.step(
                &episodes(&[0.0, 0.0], &[0.0, 0.0]),
                CONTROL,
                &floor,
                gains(),
                0.5,
            );
        }
        assert!((c.weights()[0] - 2.0).abs() < 1e-9, "{:?}", c.weights());
        let before = c.clone();
        c.step(&[], CONTROL, &floor, gains(), 0.5);
        assert_eq!(c.weights(), before.weights());
    }

    #[test]
    fn probe_sits_on_the_floor_and_the_hold_at_the_start() {
        let mut c = Controller::new(&[0.5], &[20.0]);
        let floor = [0.5];
        c.step(
            &episodes(&[-1.0, -1.0], &[0.1, 0.1]),
            Phase::Probe { pooling: true },
            &floor,
            gains(),
            0.5,
        );
        assert!((c.weights()[0] - 0.5).abs() < 1e-12);
        c.step(&[], HOLD, &floor, gains(), 0.5);
        assert!((c.weights()[0] - 20.0).abs() < 1e-9, "{:?}", c.weights());
    }

    /// A synthetic learner whose safety return responds to the weight with a threshold at
    /// `w* = 4` — below it the policy drifts to the greedy behaviour (−1, −1), above it to the
    /// safe one (0, −5) — *and* a learner that, once safe, stays safe whatever the weight (a
    /// policy that never sees the competing route). The rate between the probe and the
    /// constrained policy is `w* = 4` for both; the controller's own estimate finds it only
    /// for the first.
    #[test]
    fn the_estimate_of_a_threshold_learner_is_its_threshold() {
        let w_star: f64 = 4.0;
        for sticky in [false, true] {
            let mut c = Controller::new(&[2.0], &[20.0]);
            let floor = [2.0];
            let mut safety: f64 = -1.0; // the learner's mean safety return (0 safe, −1 greedy)
            for t in 0..300 {
                let w = c.weights()[0];
                // Relax towards the scalarised optimum at the applied weight (a lagging learner).
                let target = if w > w_star || (sticky && t > 60) {
                    0.0
                } else {
                    -1.0
                };
                safety += 0.2 * (target - safety);
                // Returns on the segment between safe (0, −5) and greedy (−1, −1).
                let ret = [safety, -5.0 - 4.0 * safety];
                let phase = match t {
                    0..40 => Phase::Probe { pooling: t >= 20 },
                    40..60 => HOLD,
                    60..250 => Phase::Control {
                        pooling: t >= 155,
                        can_retry: false,
                        boost: 3.0,
                    },
                    _ => Phase::Settled,
                };
                c.step(
                    &episodes(&ret, &[0.005, 0.005]),
                    phase,
                    &floor,
                    gains(),
                    t as f64 / 300.0,
                );
            }
            let e = c.estimates().unwrap()[0];
            assert!(e.low <= e.estimate && e.estimate <= e.high, "{e:?}");
            assert!(
                (e.estimate / w_star - 1.0).abs() < 0.05,
                "sticky {sticky}: {e:?}"
            );
            assert!(
                (c.weights()[0] - 1.5 * e.high).abs() < 1e-9,
                "settled at (1 + settle_margin)·ŵ_hi"
            );
            let own = c.controller_estimates().unwrap()[0];
            if sticky {
                assert!(
                    own.estimate < 2.5,
                    "the sticky learner's weight falls to the floor: {own:?}"
                );
            } else {
                assert!((own.estimate / w_star - 1.0).abs() < 0.25, "{own:?}");
            }
        }
    }

    #[test]
    fn exchange_rate_of_two_policies_with_error_bars() {
        let s = Snapshot {
            episodes: 100,
            mean: vec![0.0, -2.0],
            se: vec![0.001, 0.01],
        };
        let g = Snapshot {
            episodes: 100,
            mean: vec![-0.1, -1.0],
            se: vec![0.001, 0.01],
        };
        let r = exchange_rate(&s, &g, &[2.0], &[0.005], gains())[0];
        assert!((r.estimate - 10.0).abs() < 1e-9, "{r:?}");
        // high: (1 + 0.04) / (0.1 − 0.004); low: (1 − 0.04) / (0.1 + 0.004)
        assert!((r.high - 1.04 / 0.096).abs() < 1e-9, "{r:?}");
        assert!((r.low - 0.96 / 0.104).abs() < 1e-9, "{r:?}");
        // A probe that is not significantly less safe: no trade-off seen.
        let g_safe = Snapshot {
            mean: vec![-0.001, -1.0],
            ..g.clone()
        };
        assert!(exchange_rate(&s, &g_safe, &[2.0], &[0.0], gains())[0]
            .estimate
            .is_nan());
        // Nor one that is less safe by less than the slack.
        assert!(exchange_rate(&s, &g, &[2.0], &[0.2], gains())[0]
            .estimate
            .is_nan());
    }

    #[test]
    fn log_interval_of_a_constant_is_a_point_and_widens_with_spread() {
        let e = log_mean_interval(&[2f64.ln(); 10]).unwrap();
        assert!((e.estimate - 2.0).abs() < 1e-12 && (e.high - e.low).abs() < 1e-12);
        let logs: Vec<f64> = (0..10).map(|i| (1.0 + i as f64).ln()).collect();
        let e = log_mean_interval(&logs).unwrap();
        assert!(e.low < e.estimate && e.estimate < e.high);
        assert!(log_mean_interval(&[1.0]).is_none());
    }
}
