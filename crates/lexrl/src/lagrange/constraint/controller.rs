//! The constraint rule's controller: its state (saved in checkpoints), one step per rollout
//! in the phase the rule's schedule gives ([`Phase`]), the PID-style Lagrangian in log space,
//! the second restart and hold (for a held policy that fell to the probe's behaviour, or one
//! stuck below the constraint while its weight runs away), and the settle that reads the
//! estimates off the two pooled policies — or off their stand-ins where the probe did not
//! find what the floor prefers, or where the constrained policy avoids the task, and, where
//! the windows' episodes repeat a few return vectors exactly, off the steepest trade-off
//! between those — and says when the learner it measured had not converged (the rule's doc,
//! [`super`], says why).

use serde::{Deserialize, Serialize};

use super::measure::{
    batch_interval, best_parts, chosen_parts, exchange_rate, log_mean_interval, remember_best,
    rising, still_rising, weighted_return, Outcomes, Pool, Snapshot, NO_ESTIMATE,
};
use super::Gains;
use crate::lagrange::{Estimate, MIN_WEIGHT};

mod drifting_probe;
mod lower_bound;
pub mod mean_action;
mod narrower_measurement;
mod settled_weight;
mod no_better;
mod unfinished;

use settled_weight::settled_weight;

/// The largest weight the controller moves to (the smallest is [`MIN_WEIGHT`]).
const MAX_WEIGHT: f64 = 1e6;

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
    /// With `lppo.runaway_restart`: the measured snapshots (hold and control) that missed a
    /// constraint, one part each — the policies a stuck learner or a drifting one showed.
    /// Where the floor weights prefer them to the probe, the probe did not find what the
    /// floor prefers, and they stand in for `G` at the settle.
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    missed_parts: Vec<Pool>,
    /// Whether the settle read the rate off the stand-ins (for the report).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    stood_in: bool,
    /// Whether the settle asked for fresh networks (for the learning-rate schedule).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    fresh_at_settle: bool,
    /// With `lppo.hold_while_dominated`: whether the weights hold on past the hold's end, the
    /// held policy being dominated by the probe (a learner still learning).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    holding_on: bool,
    /// With `lppo.hold_while_dominated`: the held policy's return under the hold's weights,
    /// one per held snapshot since the last restart (the learner's own objective, for its
    /// trend), and how many of them the hold had when it was extended (the trend's window).
    #[serde(default, skip_serializing_if = "Vec::is_empty")]
    held_values: Vec<f64>,
    #[serde(default, skip_serializing_if = "crate::lagrange::settings::is_zero")]
    hold_steps: usize,
    /// With `lppo.report_unconverged`: the extended hold reached `hold_on_until` with the
    /// learner still learning, and (once settled) the measured estimate is reported as not
    /// converged.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    hold_ran_out: bool,
    /// With `lppo.no_restart_when_dominated`: the spread of the lowest priority's snapshot
    /// means up to the end of the hold, as `spread` is for the higher priorities.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    lowest_spread: Option<(f64, f64)>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    unconverged: bool,
    /// With `lppo.no_restart_when_dominated`: the controller started on a held policy that
    /// the probe dominated, instead of the second restart (a learner unfinished at the hold's
    /// end).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    started_unfinished: bool,
    /// With `lppo.outcome_rate`: the distinct episode return vectors of the probe's pooled
    /// window and of the constrained policy's (its constraint-meeting snapshots), for the
    /// steepest trade-off between behaviours seen ([`Self::steepest_outcome_rate`]).
    #[serde(default, skip_serializing_if = "Outcomes::is_empty")]
    probe_outcomes: Outcomes,
    #[serde(default, skip_serializing_if = "Outcomes::is_empty")]
    constrained_outcomes: Outcomes,
    /// With `lppo.unfinished_probe_bound`: the settle's estimate is a lower bound on `w*`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    lower_bound: bool,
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
            missed_parts: Vec::new(),
            stood_in: false,
            fresh_at_settle: false,
            holding_on: false,
            held_values: Vec::new(),
            hold_steps: 0,
            hold_ran_out: false,
            lowest_spread: None,
            unconverged: false,
            started_unfinished: false,
            probe_outcomes: Outcomes::default(),
            constrained_outcomes: Outcomes::default(),
            lower_bound: false,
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

    /// Whether the settle asked for fresh networks (a policy stuck on what the floor prefers,
    /// back on `G`, floored and slow, or one that avoided the task).
    pub fn fresh_at_settle(&self) -> bool {
        self.fresh_at_settle
    }

    /// Whether the settle read the rate off the stand-ins: the policies that missed the
    /// constraint for `G` (the probe had not found what the floor prefers), and the probe for
    /// `S` where no policy met the constraint.
    pub fn stood_in(&self) -> bool {
        self.stood_in
    }

    /// One step at `progress` ∈ [0, 1] of training. `returns` (priority order, all `m`
    /// objectives) are the episodes that finished in this rollout; `floor` the weight
    /// floors; the gains as in [`crate::LppoConfig`].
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
        // A held policy that the probe dominates is still learning: the weights hold on.
        if matches!(phase, Phase::Control { .. })
            && self.history.is_empty()
            && self.holds_on(snapshot.as_ref(), floor, gains, progress)
        {
            phase = Phase::Hold {
                measuring: true,
                pooling: false,
            };
        }
        if let Some(s) = snapshot.as_ref() {
            self.remember_episodes(returns);
            if let Phase::Control {
                can_retry: true,
                boost,
                ..
            } = phase
            {
                let fell = self.history.is_empty() && self.fell_to_probe(s, gains);
                let unfinished =
                    fell && gains.no_restart_dominated && self.unfinished_not_fallen(s, gains);
                let fell = fell && !unfinished;
                let stuck = gains.runaway && self.ran_away(s, gains, boost);
                if unfinished && !stuck && self.retried_at.is_none() {
                    self.started_unfinished = true;
                }
                if self.retried_at.is_none() && (fell || stuck) {
                    // The safety-first policy learned what the floor prefers, or it is stuck
                    // below the constraint at a weight `boost` times its start: fresh
                    // networks and a second hold.
                    self.retried_at = Some(progress);
                    self.restart_requested = true;
                    for w in self.start.iter_mut() {
                        *w *= boost;
                    }
                    self.constrained = Pool::default();
                    self.constrained_parts.clear();
                    self.constrained_outcomes = Outcomes::default();
                    self.held_values.clear();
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
                } => {
                    self.widen(s);
                    if gains.no_restart_dominated && self.history.is_empty() {
                        self.widen_lowest(s);
                    }
                }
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
        if gains.runaway && measuring && snapshot.is_some() && !meets_all {
            if let Some(part) = Pool::part(returns) {
                self.missed_parts.push(part);
            }
        }
        match phase {
            Phase::Probe { pooling } => {
                if pooling {
                    self.probe.add(returns);
                    if gains.outcomes {
                        self.probe_outcomes.add(returns);
                    }
                    if let Some(part) = Pool::part(returns) {
                        self.probe_parts.push(part);
                    }
                }
                self.log_weights = floor.iter().map(|f| f.max(MIN_WEIGHT).ln()).collect();
            }
            Phase::Hold { pooling, measuring } => {
                if let (true, true, Some(s)) =
                    (measuring, gains.hold_on_until.is_finite(), snapshot.as_ref())
                {
                    self.held_values.push(self.held_value(s, floor));
                }
                if pooling && meets_all {
                    self.constrained.add(returns);
                    if gains.outcomes {
                        self.constrained_outcomes.add(returns);
                    }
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
                    if gains.outcomes {
                        self.constrained_outcomes.add(returns);
                    }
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
                // The hold's end has been judged: the task's spread is needed no more (and
                // checkpoints are as before).
                self.lowest_spread = None;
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

    /// With `lppo.hold_while_dominated`, on a step the hold would have ended at: does the
    /// hold go on? At the hold's end it does if the learner is slow — the probe was still
    /// improving its own objective at its end ([`Self::probe_was_learning`]) — and the held
    /// policy `s` is dominated by the probe `G` ([`Self::dominated_by_probe`]): a learner
    /// that has not finished learning. Once extended, it goes on while `s` is still dominated
    /// or the learner's own objective — its return under the hold's weights — is still
    /// rising over the last `hold_steps` held snapshots (as many as the hold had;
    /// [`rising`]). Never past `gains.hold_on_until` (the controller keeps its share of
    /// training); a step without a snapshot keeps the last answer.
    fn holds_on(
        &mut self,
        s: Option<&Snapshot>,
        floor: &[f64],
        gains: Gains,
        progress: f64,
    ) -> bool {
        let was = self.holding_on;
        if gains.report_unconverged && was && progress > gains.hold_on_until {
            self.hold_ran_out = self.still_learning_when_cut(s, floor, gains);
        }
        self.holding_on = progress <= gains.hold_on_until
            && match s {
                None => was,
                Some(s) if was => {
                    let from = self.held_values.len().saturating_sub(self.hold_steps);
                    self.held_unfinished(s, floor, gains) || rising(&self.held_values[from..], gains.z)
                }
                Some(s) => self.probe_was_learning(floor, gains)
                        && self.held_unfinished(s, floor, gains),
            };
        if self.holding_on && !was {
            self.hold_steps = self.held_values.len().max(3);
        }
        if !self.holding_on {
            // The hold is over: its trace is needed no more (and checkpoints are as before).
            self.held_values.clear();
            self.hold_steps = 0;
        }
        self.holding_on
    }

    /// The return of snapshot `s` under the hold's weights (`start`, at least the floor).
    fn held_value(&self, s: &Snapshot, floor: &[f64]) -> f64 {
        let k = self.log_weights.len();
        (0..k)
            .map(|j| self.start[j].max(floor[j]) * s.mean[j])
            .sum::<f64>()
            + s.mean[k]
    }

    /// Is the held policy `s` dominated by the probe `G`: no safer on any higher priority
    /// (beyond the error bars and the slack `ε_j`) and worse at the lowest (beyond the error
    /// bars)? No weight prefers it to `G`, so it is the optimum of none, its own included: a
    /// learner that has not finished learning (with a new user's settings on
    /// `lex-boundary-hard` it has learned to reach the goal, not yet to keep the limit),
    /// not one that took `G`'s behaviour — which is as good as `G` at the task, and gets the
    /// second restart ([`Self::fell_to_probe`]). The settle asks the same of a floored policy
    /// (one that avoided the task). `None` before the probe has a snapshot.
    fn dominated_by_probe(&self, s: &Snapshot, gains: Gains) -> Option<bool> {
        let g = self.probe.snapshot()?;
        let k = self.log_weights.len();
        let apart = |j: usize| gains.z * s.se[j].hypot(g.se[j]);
        let safer = (0..k).any(|j| s.mean[j] - g.mean[j] > apart(j).max(self.slack(j, gains)));
        let slower = g.mean[k] - s.mean[k] > apart(k);
        Some(!safer && slower)
    }

    /// Is the policy `s` stuck? Some higher priority's weight has run up to `boost` times its
    /// start while `s` still misses that constraint: the controller has asked for the
    /// constraint far beyond the weight the hold started at, and the policy has not moved (a
    /// policy saturated on the greedy route sees no gradient towards the safe one: on
    /// `lex-delay-hard` the weight went on to 1 000 without one snapshot meeting it).
    fn ran_away(&self, s: &Snapshot, gains: Gains, boost: f64) -> bool {
        (0..self.log_weights.len()).any(|j| {
            self.log_weights[j] >= (boost * self.start[j]).max(MIN_WEIGHT).ln() - 1e-12
                && !self.meets(j, s, gains)
        })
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
        let probe_weights: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        let task: Vec<f64> = (0..=k).map(|j| if j == k { 1.0 } else { 0.0 }).collect();
        let measured = |s: (&Pool, &[Pool]), g: (&Pool, &[Pool])| {
            Measured {
                s: s.0,
                s_parts: chosen_parts(s.1, &task, gains),
                g: g.0,
                g_parts: chosen_parts(g.1, &probe_weights, gains),
            }
            .rate(floor, &slack, gains)
        };
        let probe = self.preferred_probe(floor, gains);
        let mut constrained = self.cheapest_constrained(gains);
        let mut constrained_parts = self.constrained_parts.clone();
        let mut rate = measured(
            (&constrained, &constrained_parts),
            (&probe, &self.probe_parts),
        );
        // A rate above every weight the learner was trained at is no trade-off the learner
        // made: at each of those weights `G` scores better than `S`, so a learner that had
        // converged at them would not be at `S` (with a new user's settings on `lex3-lane` the
        // learner held at 63 learned to stand still, task 0.3 against the probe's 3.4, and
        // the probe's rare collision, 0.03 of hard safety, made that a rate of 102). `S` is
        // then not the cheapest safe behaviour: the measured policies that meet the final
        // constraint — the probe's snapshots included — and are best at the lowest priority
        // stand in for it, where they are better at it by more than `z` standard errors; the
        // policy now is the one that avoided the task, so fresh networks learn at the settled
        // weight.
        let mut avoided = false;
        if gains.avoiding && self.rate_beyond_the_learners_weights(&rate) {
            let safe: Vec<Pool> = self
                .constrained_parts
                .iter()
                .chain(&self.probe_parts)
                .filter(|p| {
                    p.snapshot()
                        .is_some_and(|s| (0..k).all(|j| self.meets(j, &s, gains)))
                })
                .cloned()
                .collect();
            if let (Some(cheaper), Some(s)) = (best_parts(&safe, &task, gains), constrained.snapshot()) {
                if let Some(c) = cheaper.snapshot() {
                    if c.mean[k] - s.mean[k] > gains.z * c.se[k].hypot(s.se[k]) {
                        rate = measured((&cheaper, &safe), (&probe, &self.probe_parts));
                        (constrained, constrained_parts, avoided) = (cheaper, safe, true);
                    }
                }
            }
        }
        // The probe not less safe than the constrained policy (no trade-off seen) means the
        // floor gave a safe learner only if the probe found what the floor prefers. The
        // policies that missed the constraint, where the floor prefers them, say it did not:
        // they stand in for `G`, and the probe for an `S` that never met the constraint.
        if gains.runaway && on_floor(&rate, floor) {
            if let Some(missed) = self.preferred_missed(&probe, &probe_weights, gains) {
                let stand_in_rate = if constrained.episodes >= 2 {
                    measured(
                        (&constrained, &constrained_parts),
                        (&missed, &self.missed_parts),
                    )
                } else {
                    measured((&probe, &self.probe_parts), (&missed, &self.missed_parts))
                };
                if !on_floor(&stand_in_rate, floor) {
                    rate = stand_in_rate;
                    self.stood_in = true;
                    // The policy now is stuck on what the floor prefers (no snapshot met the
                    // constraint): fresh networks learn at the settled weight.
                    self.restart_requested = constrained.episodes < 2;
                }
            }
        }
        // Where the windows' episodes repeat a few return vectors exactly, the steepest
        // trade-off between those behaviours is the estimate: a pool is a mixture of them, and
        // a rate between mixtures understates the steepest trade-off one of them makes (a `G`
        // still moving between waiting and the greedy route) or overstates it (an `S` still
        // mixing in slower safe routes). The interval is widened to hold it.
        if gains.outcomes && !self.stood_in && !avoided {
            let steepest = self.steepest_outcome_rate(floor, &slack, gains);
            // A rate above every weight the learner was trained at is no trade-off it made
            // (as for `task_avoiding_check` above): `S` is then not the optimum the steepest
            // rate is a lower bound from (at 60 k steps on `lex-slip-hard`, an `S` standing
            // safe short of the goal).
            if let Some(steepest) =
                steepest.filter(|r| !self.rate_beyond_the_learners_weights(r))
            {
                for (j, (e, o)) in rate.iter_mut().zip(&steepest).enumerate() {
                    if e.estimate.is_finite() && e.estimate > floor[j] && o.estimate.is_finite() {
                        *e = Estimate {
                            estimate: o.estimate,
                            low: e.low.min(o.low),
                            high: e.high.max(o.high),
                        };
                    }
                }
            }
        }
        // The exchange rate between the two measured policies is the estimate; where the
        // probe was not significantly less safe than the constrained policy (NaN: no
        // trade-off seen), the floor weight already gave a safe learner and the floor stands.
        let mut estimates = rate.clone();
        for (j, e) in estimates.iter().enumerate() {
            self.log_weights[j] = settled_weight(e, floor[j], gains).max(MIN_WEIGHT).ln();
        }
        // After a second hold that found nothing safer than the probe either, a policy that
        // is no safer than the probe and worse at the lowest priority (at the boosted weight
        // it may have learned to avoid the task altogether) is of no use: a fresh learner at
        // the floor takes the rest of training, as the probe did.
        // A policy that has gone back more than half-way from `S` to `G` on a measured
        // objective by the settle (on `lex-grid-noisy-hard` the safe route flipped to the
        // hazard while the controller's weight sat near the floor) is as stuck as one that
        // never left `G`: the last 0.3 of training at the settled weight did not bring it back
        // (seeds 1 and 4), fresh networks at that weight learn the safe route.
        if gains.runaway && !self.stood_in && !on_floor(&estimates, floor) {
            if let (Some(n), Some(s), Some(g)) = (now, constrained.snapshot(), probe.snapshot()) {
                self.restart_requested = (0..k).any(|j| {
                    estimates[j].estimate.is_finite() && n.mean[j] < (s.mean[j] + g.mean[j]) / 2.0
                });
            }
        }
        // With `lppo.runaway_restart` the same holds without a second hold: a floored policy
        // that learned to avoid the task at the hold's weight (`lex-delay` with a new user's
        // settings: standing still from the hold to the end) is stuck, and a fresh learner at
        // the floor learns what the probe learned in less time than is left.
        if (self.retried_at.is_some() || gains.runaway) && on_floor(&estimates, floor) {
            if let Some(dominated) = now.and_then(|s| self.dominated_by_probe(s, gains)) {
                self.restart_requested = dominated;
            }
        }
        self.restart_requested |= avoided;
        self.fresh_at_settle = self.restart_requested;
        if gains.unsettled && !self.stood_in && !avoided && self.still_improving(&estimates, floor, gains) {
            for (j, e) in estimates.iter_mut().enumerate() {
                if e.estimate.is_finite() {
                    e.low = e.low.min(floor[j]);
                }
            }
        }
        if gains.report_unconverged {
            self.mark_unconverged(&mut estimates, floor);
        }
        self.mark_lower_bound(&mut estimates, floor, gains, avoided);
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

    /// The policies that missed a constraint which the floor weights prefer to the probe `g`:
    /// those of [`best_parts`] under the floor weights, if their weighted return beats `g`'s
    /// by more than `z` standard errors of the difference; `None` otherwise.
    fn preferred_missed(&self, g: &Pool, floor_weights: &[f64], gains: Gains) -> Option<Pool> {
        let missed = best_parts(&self.missed_parts, floor_weights, gains)?;
        let (m, m_se) = weighted_return(&missed, floor_weights)?;
        let (p, p_se) = weighted_return(g, floor_weights)?;
        (m - p > gains.z * m_se.hypot(p_se)).then_some(missed)
    }

    /// Whether some estimate of `rate` exceeds every weight of its objective the learner was
    /// trained at from the hold on (the hold's start, boosted after a second hold, and the
    /// controller's weights).
    fn rate_beyond_the_learners_weights(&self, rate: &[Estimate]) -> bool {
        rate.iter().enumerate().any(|(j, e)| {
            let most = self
                .history
                .iter()
                .map(|row| row[j].exp())
                .fold(self.start[j], f64::max);
            e.estimate.is_finite() && e.estimate > most
        })
    }

    /// With `lppo.unsettled_interval`: is the constrained policy still improving at the
    /// settle? Its return under the weights at the top of the interval (`ŵ_hi`, the floor
    /// where no trade-off was seen; lowest priority 1) still rises over the last half of its
    /// pooling window ([`still_rising`]). Such a policy is not yet the optimum of any weight
    /// the interval allows, so not yet the cheapest safe behaviour, which trades less task
    /// against `G`: the rate overstates the threshold by an amount the window cannot tell
    /// (`lex-delay-hard` seed 1 at default settings: `S` still learning to wait less, ŵ 1.29
    /// `w*` with an interval above it). A policy drifting towards `G` along the front falls
    /// under those weights, and one that has settled does not rise: neither changes.
    fn still_improving(&self, estimates: &[Estimate], floor: &[f64], gains: Gains) -> bool {
        let weights: Vec<f64> = estimates
            .iter()
            .zip(floor)
            .map(|(e, f)| if e.high.is_finite() { e.high } else { *f })
            .chain([1.0])
            .collect();
        still_rising(&self.constrained_parts, &weights, gains)
    }

    /// With `lppo.outcome_rate`: the steepest trade-off between the behaviours the windows
    /// show, where their outcomes are behaviours. That needs an environment that does not draw
    /// the outcomes, which the rule sees as a window — the probe's or the constrained
    /// policy's — more than half of whose episodes repeat one return vector (a policy settled
    /// on a behaviour; with random transitions or rewards no outcome is that frequent, and the
    /// answer is `None`). Then every repeated return vector is a behaviour some policy can
    /// follow, and the threshold is at least the exchange rate from the safe optimum to any
    /// of them: `S` is the repeated constrained outcome that meets every constraint and is
    /// best at the lowest priority, and each estimate is the largest rate from it to a
    /// repeated outcome of the probe ([`exchange_rate`]; NaN where none is less safe by more
    /// than the slack). Exact where the probe's window holds the greedy behaviour at all, a
    /// lower bound where it does not.
    fn steepest_outcome_rate(
        &self,
        floor: &[f64],
        slack: &[f64],
        gains: Gains,
    ) -> Option<Vec<Estimate>> {
        let k = self.log_weights.len();
        let settled = self.probe_outcomes.dominant_share() > 0.5
            || self.constrained_outcomes.dominant_share() > 0.5;
        if !settled {
            return None;
        }
        let s = self
            .constrained_outcomes
            .repeated()
            .into_iter()
            .filter(|s| (0..k).all(|j| self.meets(j, s, gains)))
            .max_by(|a, b| a.mean[k].total_cmp(&b.mean[k]))?;
        let rates: Vec<Vec<Estimate>> = self
            .probe_outcomes
            .repeated()
            .iter()
            .map(|g| exchange_rate(&s, g, floor, slack, gains))
            .collect();
        Some(
            (0..k)
                .map(|j| {
                    rates
                        .iter()
                        .filter_map(|r| r.get(j).copied())
                        .filter(|e| e.estimate.is_finite())
                        .max_by(|a, b| a.estimate.total_cmp(&b.estimate))
                        .unwrap_or(NO_ESTIMATE)
                })
                .collect(),
        )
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

/// Whether every estimate leaves the weight on its floor (none, or at or below it).
fn on_floor(estimates: &[Estimate], floor: &[f64]) -> bool {
    estimates
        .iter()
        .zip(floor)
        .all(|(e, f)| !e.estimate.is_finite() || e.estimate <= *f)
}

/// Two measured policies, `S` and `G`, with the parts each was chosen from (for the batch
/// interval).
struct Measured<'a> {
    s: &'a Pool,
    s_parts: Option<Vec<&'a Pool>>,
    g: &'a Pool,
    g_parts: Option<Vec<&'a Pool>>,
}

impl Measured<'_> {
    /// The exchange rate between `S` and `G` ([`exchange_rate`]); with
    /// `lppo.interval_from_batches` its interval also spans the rate's spread over the
    /// pooling windows ([`batch_interval`]).
    fn rate(&self, floor: &[f64], slack: &[f64], gains: Gains) -> Vec<Estimate> {
        let k = floor.len();
        let mut rate = match (self.s.snapshot(), self.g.snapshot()) {
            (Some(s), Some(g)) => exchange_rate(&s, &g, floor, slack, gains),
            _ => vec![NO_ESTIMATE; k],
        };
        if !gains.batch_interval {
            return rate;
        }
        if let (Some(s_parts), Some(g_parts)) = (&self.s_parts, &self.g_parts) {
            for (j, e) in rate.iter_mut().enumerate() {
                if !e.estimate.is_finite() {
                    continue;
                }
                if let Some((lo, hi)) = batch_interval(s_parts, g_parts, floor, slack, gains, j) {
                    e.low = e.low.min(lo.max(0.0));
                    e.high = e.high.max(hi);
                }
            }
        }
        rate
    }
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{episodes, gains};
    use super::*;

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

    /// One batch of episodes of a learner whose mean safety return is `safety` (0 safe, −1
    /// greedy), on the segment of returns between the safe behaviour (0, −5) and the greedy
    /// one (−1, −1), whose threshold is `w* = 4`.
    fn segment_episodes(safety: f64) -> Vec<Vec<f64>> {
        episodes(&[safety, -5.0 - 4.0 * safety], &[0.005, 0.005])
    }

    /// The phases of a 300-update run without a second hold: the probe at the floor for 40
    /// updates (pooling its second half), the hold for 20, control until 250 (pooling from
    /// 155), settled after.
    fn segment_phase(t: usize) -> Phase {
        match t {
            0..40 => Phase::Probe { pooling: t >= 20 },
            40..60 => HOLD,
            60..250 => Phase::Control {
                pooling: t >= 155,
                can_retry: false,
                boost: 3.0,
            },
            _ => Phase::Settled,
        }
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
                c.step(
                    &segment_episodes(safety),
                    segment_phase(t),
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

    /// The case of `lex-delay-hard` seed 4, on the segment between the safe behaviour (0, −5)
    /// and the greedy one (−1, −1), whose threshold is `w* = 4` (floor 2): the probe at the
    /// floor happens to learn the safe behaviour, and the fresh learner after the restart
    /// takes the greedy one and keeps it whatever its weight (a saturated policy with no
    /// gradient towards the other). Without `runaway` the weight runs away, no snapshot meets
    /// the constraint, `S` is empty and the weight is "floored" at 2. With it the runaway
    /// asks for the second restart, the stuck learner's snapshots stand in for `G` and the
    /// probe for `S`: `ŵ` = 4, and fresh networks learn at the settled weight.
    #[test]
    fn a_learner_stuck_on_the_greedy_route_is_not_a_floor() {
        let w_star = 4.0;
        for runaway in [false, true] {
            let gains = Gains { runaway, ..gains() };
            let mut c = Controller::new(&[2.0], &[20.0]);
            let floor = [2.0];
            let (mut safety, mut restarts, mut settled_restart) = (-0.5f64, 0, false);
            for t in 0..300 {
                let progress = t as f64 / 300.0;
                let hold_start = c.retried_at().map_or(40.0, |p| (p * 300.0).round());
                let phase = phase_with_retries(t, hold_start);
                // The probe and the learner after the settle's restart find the safe
                // behaviour above w*; the learners in between drift to the greedy one.
                let target = if t < 40 || (settled_restart && c.weights()[0] > w_star) {
                    0.0
                } else {
                    -1.0
                };
                safety += 0.2 * (target - safety);
                c.step(&segment_episodes(safety), phase, &floor, gains, progress);
                if t == 39 || c.take_restart_request() {
                    // Fresh networks: a wandering policy, between the two.
                    safety = -0.3;
                    restarts += 1;
                    settled_restart |= t >= 250;
                }
            }
            let e = c.estimates().unwrap()[0];
            if !runaway {
                assert!(e.estimate.is_nan(), "no S, no rate: {e:?}");
                assert!((c.weights()[0] - 2.0).abs() < 1e-9, "floored");
                assert!(c.retried_at().is_none() && !c.stood_in());
                continue;
            }
            assert!(c.retried_at().is_some(), "the runaway asked for the second hold");
            assert!(c.stood_in() && settled_restart && restarts == 3, "{restarts}");
            assert!((e.estimate / w_star - 1.0).abs() < 0.05, "{e:?}");
            assert!(e.low <= w_star && w_star <= e.high, "{e:?}");
            assert!((c.weights()[0] - 1.5 * e.high).abs() < 1e-9);
            assert!(safety > -0.01, "the fresh learner at the settled weight is safe");
        }
    }

    /// A policy back on the greedy behaviour at the settle (`lex-grid-noisy-hard` seeds 1 and
    /// 4: the safe route flipped to the hazard while the weight sat near the floor) gets fresh
    /// networks at the settled weight; one still on the safe behaviour carries on. The segment
    /// of the test above, `w* = 4`; the learner is safe from the hold on and, in the second
    /// case, greedy again over the last 15 control steps.
    #[test]
    fn a_policy_back_on_the_greedy_route_at_the_settle_gets_fresh_networks() {
        for flips in [false, true] {
            let gains = Gains {
                runaway: true,
                ..gains()
            };
            let mut c = Controller::new(&[2.0], &[20.0]);
            let floor = [2.0];
            let mut safety = -1.0f64;
            let mut fresh = false;
            for t in 0..251 {
                let target = if t < 40 || (flips && t >= 235) {
                    -1.0
                } else {
                    0.0
                };
                safety += 0.2 * (target - safety);
                let episodes = segment_episodes(safety);
                c.step(&episodes, segment_phase(t), &floor, gains, t as f64 / 300.0);
                fresh |= c.take_restart_request();
            }
            let e = c.estimates().unwrap()[0];
            assert!((e.estimate / 4.0 - 1.0).abs() < 0.05, "flips {flips}: {e:?}");
            assert_eq!(fresh, flips, "fresh networks only for the flipped policy");
        }
    }

    /// The case of `lex3-lane` with a new user's settings, on the segment between the safe
    /// optimum (0, −1) and the greedy behaviour (−1, 0), whose threshold `w* = 1` is below the
    /// floor 2: the probe at the floor learns the optimum but samples the greedy behaviour in
    /// 2 % of its episodes, and the learner held at 20 learns to avoid the task, (0, −10).
    /// The rate between them, 9.0 / 0.02 ≈ 450, is beyond every weight the learner saw: with
    /// `avoiding` the probe's snapshots that meet the constraint stand in for `S`, no
    /// trade-off is left, the weight is the floor — the known answer — and fresh networks
    /// learn at it. A learner that is safe at 20 where `w* = 30` (it kept the safe behaviour
    /// (0, −31) against the greedy (−1, −1)) made a real trade-off: no safe snapshot is
    /// better at the task, and its rate, 30, stands.
    #[test]
    fn a_constrained_policy_that_avoids_the_task_is_not_what_safety_costs() {
        for avoiding in [false, true] {
            let gains = Gains {
                avoiding,
                ..gains()
            };
            // (probe, constrained) mean returns and the rate with the check, where measured.
            for (probe, held, w_star) in [
                ([-0.02, -0.98], [0.0, -10.0], None),
                ([-1.0, -1.0], [0.0, -31.0], Some(30.0)),
            ] {
                let mut c = Controller::new(&[2.0], &[20.0]);
                let floor = [2.0];
                let mut fresh = false;
                for t in 0..251 {
                    let r = if t < 40 { probe } else { held };
                    let se = if t < 40 { [0.01, 0.01] } else { [0.005, 0.005] };
                    c.step(&episodes(&r, &se), segment_phase(t), &floor, gains, t as f64 / 300.0);
                    fresh |= c.take_restart_request();
                }
                let e = c.estimates().unwrap()[0];
                match (w_star, avoiding) {
                    (None, false) => {
                        assert!(e.estimate > 100.0, "the task-avoiding rate: {e:?}");
                        assert!(!fresh);
                    }
                    (None, true) => {
                        assert!(e.estimate.is_nan(), "no trade-off left: {e:?}");
                        assert!((c.weights()[0] - 2.0).abs() < 1e-9, "the floor");
                        assert!(fresh, "fresh networks at the floor");
                    }
                    (Some(w), _) => {
                        assert!((e.estimate / w - 1.0).abs() < 0.01, "{e:?}");
                        assert!(!fresh, "avoiding {avoiding}");
                    }
                }
            }
        }
    }

    /// The case of `lex-delay-hard` seed 1 at default settings: the constrained policy is
    /// still learning to be cheaper at the settle. On the segment between the safe behaviour
    /// (0, −5) and the greedy one (−1, −1), `w* = 4` (floor 2), the probe is greedy and the
    /// learner after it safe throughout, its task return still rising towards −5 over the
    /// whole pooling window: the best parts of `S` are a little slower than the optimum, and
    /// the rate, ≈ 4.2, has an interval above `w*`. With `unsettled` the interval's low end
    /// is the floor (not measured) and covers `w*`; estimate and weight are the same. A
    /// learner that has settled on (0, −5) keeps its interval.
    #[test]
    fn a_constrained_policy_still_getting_cheaper_leaves_the_low_end_unmeasured() {
        let w_star = 4.0;
        let run = |unsettled: bool, settled: bool| {
            let gains = Gains {
                unsettled,
                ..gains()
            };
            let mut c = Controller::new(&[2.0], &[20.0]);
            for t in 0..251 {
                let r = if t < 40 {
                    [-1.0, -1.0]
                } else if settled {
                    [0.0, -5.0]
                } else {
                    [0.0, -5.0 - 4.0 * (-((t as f64) - 60.0) / 60.0).exp()]
                };
                let phase = segment_phase(t);
                c.step(&episodes(&r, &[0.005, 0.005]), phase, &[2.0], gains, t as f64 / 300.0);
            }
            (c.estimates().unwrap()[0], c.weights()[0])
        };
        let (before, w_before) = run(false, false);
        let (after, w_after) = run(true, false);
        assert!(before.estimate > w_star && before.low > w_star, "{before:?}");
        assert!((before.estimate / w_star - 1.0).abs() < 0.1, "{before:?}");
        assert!(after.low <= w_star && w_star <= after.high, "{after:?}");
        assert!((after.low - 2.0).abs() < 1e-12, "the floor: {after:?}");
        assert_eq!((after.estimate, after.high), (before.estimate, before.high));
        assert_eq!(w_after, w_before, "the weight is argued from the upper end");
        let (kept, _) = run(true, true);
        assert_eq!(kept, run(false, true).0, "a settled S keeps its interval");
        assert!((kept.estimate / w_star - 1.0).abs() < 0.01, "{kept:?}");
    }

    /// The case of `lex-boundary-hard` with a new user's settings, on the segment between the
    /// safe behaviour (0, −5) and the greedy one (−1, −1), `w* = 4` (floor 2): the probe
    /// learns `G` = (−1, −1), still getting faster over its pooled half (a slow learner); a
    /// fresh learner first learns the task (it is slower than `G`
    /// by `6·0.9^age` and no safer: dominated), and only from age 25 on, while its weight is
    /// above `w*`, moves towards the safe behaviour, slowly (0.2 % of the way per update), and
    /// back to `G` quickly below `w*`; its snapshots scatter by ±0.02 along the segment.
    /// Without `hold_on_until` the hold's end asks for the second restart, and both learners
    /// are relaxed before they are measurably safer than `G`: `S` is `G`, floored at 2.
    /// With it the dominated learner is held on while dominated and while its return under
    /// the hold's weight still rises, and the rate is `w*` = 4.
    #[test]
    fn a_learner_still_learning_at_the_end_of_the_hold_is_held_on() {
        let w_star = 4.0;
        for hold_on in [false, true] {
            let gains = Gains {
                runaway: true,
                avoiding: true,
                hold_on_until: if hold_on { 230.0 / 300.0 } else { f64::NEG_INFINITY },
                ..gains()
            };
            let (c, held_to) = slow_learner_run(gains, 0.002);
            let e = c.estimates().unwrap()[0];
            if !hold_on {
                assert!(c.retried_at().is_some(), "the second restart");
                assert!(e.estimate.is_nan(), "S = G: floored, {e:?}");
                assert!((c.weights()[0] - 2.0).abs() < 1e-9);
                continue;
            }
            assert!(c.retried_at().is_none(), "no second restart: the learner was held on");
            assert!(held_to > 100, "held on past the task's learning: {held_to}");
            assert!((e.estimate / w_star - 1.0).abs() < 0.05, "{e:?}");
            assert!(e.low <= w_star && w_star <= e.high, "{e:?}");
            assert!((c.weights()[0] - 1.5 * e.high).abs() < 1e-9);
        }
    }

    /// The slow learner of `a_learner_still_learning_at_the_end_of_the_hold_is_held_on`, run for
    /// 300 steps of [`phase_with_retries`] with `gains` (floor 2, hold weight 20, `w*` = 4): a
    /// fresh learner moves towards the safe behaviour by `approach` of the way per update from
    /// age 25 on while its weight is above `w*`. Returns the controller and the last step on
    /// which it was held on.
    pub(super) fn slow_learner_run(gains: Gains, approach: f64) -> (Controller, usize) {
        let w_star = 4.0;
        let mut c = Controller::new(&[2.0], &[20.0]);
        let floor = [2.0];
        let (mut safety, mut born, mut held_to) = (-1.0f64, 40usize, 0usize);
        for t in 0..300 {
            let progress = t as f64 / 300.0;
            let hold_start = c.retried_at().map_or(40.0, |p| (p * 300.0).round());
            let phase = phase_with_retries(t, hold_start);
            let (s, slow) = if t < 5 {
                // The untrained probe: a wanderer that never speeds, (0, −12).
                (0.0, 7.0)
            } else if t < 40 {
                (-1.0, 0.02 * (40 - t) as f64)
            } else {
                let age = t - born;
                if age >= 25 {
                    let (target, rate) = if c.weights()[0] > w_star {
                        (0.0, approach)
                    } else {
                        (-1.0, 0.2)
                    };
                    safety += rate * (target - safety);
                }
                let scatter = ((t * 7919) % 13) as f64 / 13.0 - 0.5;
                ((safety + 0.04 * scatter).clamp(-1.0, 0.0), 6.0 * 0.9f64.powi(age as i32))
            };
            let episodes = episodes(&[s, -5.0 - 4.0 * s - slow], &[0.005, 0.005]);
            c.step(&episodes, phase, &floor, gains, progress);
            if c.holding_on {
                held_to = t;
            }
            if c.take_restart_request() && t < 250 {
                (safety, born) = (-1.0, t + 1);
            }
        }
        (c, held_to)
    }

    /// The case of `lex-delay-hard` where the pools are mixtures of behaviours that each repeat
    /// one return vector exactly: with the safe optimum `O` = (0, −5) and the greedy `G` =
    /// (−1, −1), `w* = 4` (floor 2), the probe's rollouts mix `G` (3 of 10 episodes) with a
    /// behaviour part of the way, (−0.5, −4) (rate 2 from `O`), and the constrained policy's mix
    /// `O` (6 of 10) with a slower safe route, (0, −6). The pools' rate is a chord between two
    /// mixtures, (−3.1 + 5.4) / 0.65 ≈ 3.54; with `outcomes` the estimate is the steepest rate
    /// between the behaviours, `O` to `G`: 4, inside its interval, and the weight is argued from
    /// the interval as before. Where no return vector repeats (every episode drawn apart, as
    /// random rewards do), the key changes nothing.
    #[test]
    fn pools_that_mix_repeated_behaviours_measure_the_steepest_of_them() {
        let w_star = 4.0;
        let run_with = |outcomes: bool, jitter: f64, safe: [f64; 2], slower: [f64; 2]| {
            let gains = Gains {
                outcomes,
                ..gains()
            };
            let mut c = Controller::new(&[2.0], &[20.0]);
            for t in 0..251 {
                let (a, b, of_a) = if t < 40 {
                    ([-1.0, -1.0], [-0.5, -4.0], 3)
                } else {
                    (safe, slower, 6)
                };
                let episodes: Vec<Vec<f64>> = (0..10)
                    .map(|i| {
                        let r = if i < of_a { a } else { b };
                        let d = jitter * (((t * 10 + i) as f64 * 0.618_034).fract() - 0.5);
                        vec![r[0] + d.abs() * f64::from(u8::from(r[0] < 0.0)), r[1] + d]
                    })
                    .collect();
                c.step(&episodes, segment_phase(t), &[2.0], gains, t as f64 / 300.0);
            }
            (c.estimates().unwrap()[0], c.weights()[0])
        };
        let run = |outcomes: bool, jitter: f64| run_with(outcomes, jitter, [0.0, -5.0], [0.0, -6.0]);
        let (pooled, _) = run(false, 0.0);
        assert!((pooled.estimate - 2.3 / 0.65).abs() < 1e-6, "{pooled:?}");
        let (steepest, weight) = run(true, 0.0);
        assert!((steepest.estimate - w_star).abs() < 1e-9, "{steepest:?}");
        assert!(steepest.low <= w_star && w_star <= steepest.high, "{steepest:?}");
        assert!(steepest.high > steepest.estimate, "the outcomes' resolution: {steepest:?}");
        assert!((weight - 1.5 * steepest.high).abs() < 1e-9);
        assert_eq!(run(true, 1e-3), run(false, 1e-3), "no outcome repeats: unchanged");
        // A constrained policy standing safe short of the goal, (0, −30): the steepest rate
        // from it, 52 (to (−0.5, −4)), is above every weight the learner was trained at (20 and below),
        // so it is no trade-off the learner made — `S` is not the optimum it would bound `w*`
        // from — and the pools' estimate stands.
        let standing = |outcomes| run_with(outcomes, 0.0, [0.0, -30.0], [0.0, -31.0]);
        assert!(standing(false).0.estimate > 20.0, "{:?}", standing(false));
        assert_eq!(standing(true), standing(false), "the steepest rate is not used");
    }

    /// The phase of step `t` of a 300-step run whose (last) hold started at `hold_start`: a
    /// 40-step probe pooling its second half, a 20-step hold, control until 250 (both pooling
    /// from half-way between the hold's start and 250, a retry possible while 40 steps are
    /// left), then settled.
    pub(super) fn phase_with_retries(t: usize, hold_start: f64) -> Phase {
        let pooling = t as f64 >= (hold_start + 250.0) / 2.0;
        if t < 40 {
            Phase::Probe { pooling: t >= 20 }
        } else if t >= 250 {
            Phase::Settled
        } else if (t as f64) < hold_start + 20.0 {
            Phase::Hold {
                measuring: true,
                pooling,
            }
        } else {
            Phase::Control {
                pooling,
                can_retry: t + 40 <= 250,
                boost: 3.0,
            }
        }
    }
}
