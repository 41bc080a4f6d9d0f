//! The threshold read off the mean action (`lppo.mean_action_estimate`): on a continuous
//! action space an env acting on the policy's mean runs beside the sampled ones, and its
//! episodes are a second measurement of the same policies. The sampled pools do everything
//! they do without it; at the settle the mean-action episodes of the snapshots that the
//! sampled pools chose for `S` and `G` give the rate — or the floor, where the probe's mean is
//! not less safe than the constrained policy's — wherever they are a valid measurement. The
//! rule's doc, [`super::super`], says why.
//!
//! A floor the means show (`lppo.mean_action_dominant_floor`): where `G`'s mean is as safe
//! as `S`'s mean and as `S`'s samples (within the slack `ε_j`) and earns at least the task
//! return of both, the floor stands even where a mean earns less task return than its own
//! samples. That guard asks whether a mean is a copy of the behaviour the sampled pools
//! judged, from Jensen on rewards concave in the action; the floor needs less. It says the
//! higher weight bought nothing: the probe's deterministic policy, trained at the floor, is
//! already no worse on any objective than what the constraint accepted (`S`'s samples) or its
//! mean, and that is read directly off the episodes, not inferred through Jensen. And the
//! premise fails where the guard refused it on the fixed-horizon road: at the action's lower
//! bound (standing still) the clip is convex, so a mean at or below it is beaten on task by
//! its samples however converged it is. The guards on safety stay (a mean less safe than its
//! samples on a hinge cost is no copy of them, and a `G` mean less safe than `S`'s shows no
//! floor anyway), and where the probe's mean is less safe than `S`'s or slower than either of
//! `S`'s behaviours the task guards refuse as before.
//!
//! A safe mean the floor prefers (`lppo.mean_action_preferred_floor`): where the probe's own
//! objective at the floor weights, `Σ_j floor_j J_j + J_lowest`, scores `S`'s mean above `G`'s
//! mean and above `G`'s samples, the probe had not found what the floor prefers: a behaviour
//! the learner has, and one that meets the constraint, is already the better one at the
//! floor's prices. The rate between the two means is then below the floor, and the floor
//! stands, even where `G`'s mean is no copy of its samples (it sits past the action's upper
//! bound, full speed, where its clipped samples are slower and safer) or `S`'s mean earns a
//! little less task return than its samples: both behaviours of `G` lose to `S`'s mean, so
//! which of them is the probe's does not matter, and `S`'s mean is judged as the behaviour it
//! is. The guard that `S`'s mean is as safe as its samples stays: the constraint accepted
//! `S` on its samples' safety.
//!
//! A slower safe mean bounds the rate (`lppo.mean_action_slow_s_bound`): where `S`'s mean earns
//! less task return than its samples (and is as safe as them), the rate between the two means
//! is steeper than the one a mean earning its samples' task would give — a weight must pay for
//! more task to prefer `S` — so it is an upper bound on that rate. Where it is below the sampled
//! rate, the sampled rate overstated, and the mean-action rate stands; elsewhere the task guard
//! refuses as before. A measured weight never falls below the sampled settle's (a rate below
//! the floor floors it, as any mean-action rate does). The same does not hold for `G`: a
//! slower `G` mean makes the rate shallower, so its task guard stays.
//!
//! A floor from fewer episodes (`lppo.mean_action_few_episodes_floor`): a pool needs 10
//! mean-action episodes to be a measurement, two for each batch of the interval. A floor has no
//! interval, so where a pool has fewer (at least 2 each) the floor the means show
//! (`lppo.mean_action_dominant_floor`) still stands if it holds beyond `z` standard errors of
//! each difference: the probe's mean as safe as each of `S`'s behaviours within the slack even
//! at the far ends of the error bars, and faster. On a fixed-horizon road an `S` whose chosen
//! rollout holds only 7 or 8 mean-action episodes of 30 steps is then floored as the other
//! seeds are. A rate is still never read off fewer than 10.

use serde::{Deserialize, Serialize};

use super::super::measure::{
    chosen_parts, exchange_rate, weighted_return, Pool, Snapshot, BATCHES, NO_ESTIMATE,
};
use super::super::Gains;
use super::narrower_measurement::narrower_than_sampled;
use super::settled_weight::settled_weight;
use super::{on_floor, Controller, Measured};
use crate::lagrange::{Estimate, MIN_WEIGHT};

/// The fewest mean-action episodes a pool needs to be a measurement: two per batch of the
/// interval from consecutive batches ([`super::super::measure::batch_interval`]), the least
/// with which each batch has an error bar — the sampled pools' interval is read the same way.
const MIN_EPISODES: usize = 2 * BATCHES;

/// Which episodes the settle's estimate was read off (`summary.json`'s `"measured_on"`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum Measurement {
    /// The mean-action episodes: the rate between the policies without their exploration
    /// noise, or the floor where the probe's mean was not less safe.
    MeanAction,
    /// The sampled episodes: the mean-action ones were no valid measurement, or the sampled
    /// estimate was one they do not replace (the floor, stand-ins, a lower bound).
    Sampled,
}

/// The mean-action episodes beside the sampled pools: one pool per part of the probe's and of
/// the constrained policy's sampled windows, in the same order (saved in checkpoints).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeanActionPools {
    /// Whether envs acted on the mean for the rule (a continuous action space with the key).
    pub active: bool,
    probe_parts: Vec<Pool>,
    constrained_parts: Vec<Pool>,
    /// Once settled: which measurement the estimate came from, and why not the mean action
    /// where it did not.
    pub measured_on: Option<Measurement>,
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampled_because: Option<String>,
}

impl Controller {
    /// How many parts the probe's and the constrained policy's windows have (before a step,
    /// for [`Self::follow_mean_action`]).
    pub fn pooled_parts(&self) -> (usize, usize) {
        (self.probe_parts.len(), self.constrained_parts.len())
    }

    /// After a step that began with `before` parts ([`Self::pooled_parts`]): the rollout's
    /// mean-action episodes `returns` join `pools` as a part of each window the step added a
    /// sampled part to (an empty one where none finished); where the probe's window started
    /// afresh (a drifting probe that runs as long again) or the step emptied `S`'s window (a
    /// second restart), theirs is emptied too.
    pub fn follow_mean_action(
        &self,
        pools: &mut MeanActionPools,
        before: (usize, usize),
        returns: &[Vec<f64>],
    ) {
        pools.active = true;
        let mut part = Pool::default();
        part.add(returns);
        // A probe window that started afresh (`lppo.extend_drifting_probe`) has fewer parts
        // than were followed: its old parts measure the first half of the longer probe.
        if self.probe_parts.len() < pools.probe_parts.len() {
            pools.probe_parts.clear();
        }
        if self.probe_parts.len() > before.0 {
            pools.probe_parts.push(part.clone());
        }
        if self.constrained_parts.len() < pools.constrained_parts.len() {
            pools.constrained_parts.clear();
        }
        if self.constrained_parts.len() > before.1 {
            pools.constrained_parts.push(part);
        }
    }

    /// Right after the settle: where the mean-action episodes are a valid measurement of the
    /// policies the sampled settle measured ([`Self::mean_action_rate`]), their rate replaces
    /// the estimate — its interval the union of both, so the weight `(1 + settle_margin)·ŵ_hi`
    /// keeps the margin the sampled learner needed — or, where the probe's mean was not less
    /// safe than `S`'s, the floor stands; the weights follow. Records which measurement was
    /// used in `pools`.
    pub fn settle_on_mean_action(
        &mut self,
        pools: &mut MeanActionPools,
        floor: &[f64],
        gains: Gains,
    ) {
        if !pools.active {
            return;
        }
        let Some(sampled) = self.estimates.clone() else {
            return;
        };
        match self.mean_action_rate(pools, &sampled, floor, gains) {
            Err(why) => {
                pools.measured_on = Some(Measurement::Sampled);
                pools.sampled_because = Some(why);
            }
            Ok(mean) => {
                let estimates: Vec<Estimate> = mean
                    .iter()
                    .zip(&sampled)
                    .enumerate()
                    .map(|(j, (m, s))| {
                        if m.estimate.is_finite() && m.estimate > floor[j] {
                            Estimate {
                                estimate: m.estimate,
                                low: m.low.min(s.low),
                                high: m.high.max(s.high),
                            }
                        } else {
                            *m
                        }
                    })
                    .collect();
                // A measured weight is argued from the union interval as the sampled one was
                // from its own, and never falls below the sampled settle's: its `2·ŵ` is the
                // margin the noisy learner's own samples ask for (`lppo.noise_margin`), which a
                // rate read off the mean, nearer `w*`, would take away.
                for (j, e) in estimates.iter().enumerate() {
                    let w = if on_floor(std::slice::from_ref(e), &floor[j..=j]) {
                        floor[j]
                    } else {
                        settled_weight(e, floor[j], gains).max(self.log_weights[j].exp())
                    };
                    self.log_weights[j] = w.max(MIN_WEIGHT).ln();
                }
                self.estimates = Some(estimates);
                pools.measured_on = Some(Measurement::MeanAction);
            }
        }
    }

    /// The exchange rate between the mean-action episodes of the snapshots the sampled settle
    /// chose for `S` (best at the lowest priority among those meeting the constraints) and for
    /// `G` (what the floor weights prefer), with its interval as the sampled rate's; or why
    /// they are no valid measurement: the sampled estimate is one they do not replace (the
    /// floor — the probe's samples, noise and all, were no less safe than `S`'s —, stand-ins,
    /// a lower bound, an `S` that avoided the task), the parts are not aligned (a run resumed
    /// from a checkpoint without them), a pool has fewer than [`MIN_EPISODES`] episodes (an
    /// `S` whose mean does not finish its episodes), a mean that is worse than its own samples
    /// on some objective (beyond `z` standard errors, and the slack `ε_j` on a higher
    /// priority), a rate above every weight the learner was trained at (no trade-off it
    /// made), an interval that does not hold its estimate, one that overlaps the sampled
    /// rate's interval (two measurements of one rate that agree: nothing says the noise moved
    /// the sampled one, which has several times the episodes) unless, with
    /// `lppo.mean_action_narrower`, it is strictly the narrower
    /// ([`super::narrower_measurement`]), or — for the floor — a probe
    /// whose mean is less safe than `S`'s by more than the slack `ε_j` but not resolved (no
    /// evidence that the floor's learner is as safe as `S`).
    ///
    /// Why a mean worse than its samples is no measurement: where each objective's reward is
    /// concave in the action (a hinge cost, a task linear or saturating in it) the mean action
    /// earns at least the samples' expected reward at every state (Jensen), so the mean of a
    /// policy the samples are a noisy copy of is at least as good on every objective. A mean
    /// that is worse — that stands still where its samples move, sits beyond the action's
    /// bound where the samples inside it are slower, or crosses a limit its samples keep —
    /// is not the behaviour the constraint judged on the samples — except, with
    /// `lppo.mean_action_dominant_floor`, on task where the means show the floor
    /// ([`dominant_floor`]), and, with `lppo.mean_action_preferred_floor`, on `G`'s safety and
    /// on both tasks where the floor's objective prefers `S`'s mean to both of `G`'s behaviours
    /// ([`preferred_floor`]), and, with `lppo.mean_action_slow_s_bound`, on `S`'s task where
    /// the rate comes out below the sampled one (the module doc says why).
    fn mean_action_rate(
        &self,
        pools: &MeanActionPools,
        sampled: &[Estimate],
        floor: &[f64],
        gains: Gains,
    ) -> Result<Vec<Estimate>, String> {
        // A refusal after the `S` task guard was held (`lppo.mean_action_slow_s_bound`) gives
        // that guard's reason, the one it would have given at once without the key.
        let mut slow_s = None;
        let rate = self.mean_action_rate_holding(pools, sampled, floor, gains, &mut slow_s);
        match (rate, slow_s) {
            (Err(_), Some(why)) => Err(why),
            (rate, _) => rate,
        }
    }

    /// [`Self::mean_action_rate`], with the `S` task guard's refusal held in `slow_s` where
    /// `lppo.mean_action_slow_s_bound` asks for it.
    fn mean_action_rate_holding(
        &self,
        pools: &MeanActionPools,
        sampled: &[Estimate],
        floor: &[f64],
        gains: Gains,
        slow_s: &mut Option<String>,
    ) -> Result<Vec<Estimate>, String> {
        let k = self.log_weights.len();
        if on_floor(sampled, floor) {
            return Err("the sampled estimate is the floor".into());
        }
        if self.stood_in || self.lower_bound {
            return Err("the sampled estimate was read off stand-ins or is a lower bound".into());
        }
        let slack: Vec<f64> = (0..k).map(|j| self.slack(j, gains)).collect();
        let probe_weights: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        let task: Vec<f64> = (0..=k).map(|j| if j == k { 1.0 } else { 0.0 }).collect();
        let (s, g) = (self.cheapest_constrained(gains), self.preferred_probe(floor, gains));
        if let (true, Some(s), Some(g)) = (gains.avoiding, s.snapshot(), g.snapshot()) {
            if self.rate_beyond_the_learners_weights(&exchange_rate(&s, &g, floor, &slack, gains)) {
                return Err("the constrained policy avoided the task".into());
            }
        }
        if pools.probe_parts.len() != self.probe_parts.len()
            || pools.constrained_parts.len() != self.constrained_parts.len()
        {
            return Err("the mean-action parts are not those of the sampled windows".into());
        }
        // The mean-action parts of the sampled parts chosen for `S` and `G`.
        let chosen = |sampled: &[Pool], mean: &'_ [Pool], weights: &[f64]| -> Vec<Pool> {
            let picked = chosen_parts(sampled, weights, gains).unwrap_or_default();
            sampled
                .iter()
                .zip(mean)
                .filter(|(p, _)| picked.iter().any(|q| std::ptr::eq(*p, *q)))
                .map(|(_, m)| m.clone())
                .collect()
        };
        let s_parts = chosen(&self.constrained_parts, &pools.constrained_parts, &task);
        let g_parts = chosen(&self.probe_parts, &pools.probe_parts, &probe_weights);
        let (s_mean, g_mean) = (Pool::merged(&s_parts), Pool::merged(&g_parts));
        let (s_snap, g_snap) = (s_mean.snapshot(), g_mean.snapshot());
        // Whether the means show the floor, with `z` standard errors of each difference
        // counted against the comparisons (0 for the plain test).
        let s_samples = s.snapshot();
        let means_show_floor = |z: f64| {
            matches!(
                (&g_snap, &s_snap, &s_samples),
                (Some(gm), Some(sm), Some(sx)) if dominant_floor(gm, &[sm, sx], &slack, z)
            )
        };
        let floor_shown = gains.dominant_floor && means_show_floor(0.0);
        let floor_preferred =
            gains.preferred_floor && preferred_floor(&s_mean, &[&g_mean, &g], &probe_weights, gains.z);
        // `lppo.mean_action_few_episodes_floor`: the floor shown beyond the noise needs no
        // interval, so not the episodes one does.
        let few_enough = gains.few_episodes_floor
            && gains.dominant_floor
            && s_mean.episodes.min(g_mean.episodes) >= 2
            && means_show_floor(gains.z);
        for (name, mean, samples) in [("S", &s_mean, &s), ("G", &g_mean, &g)] {
            if mean.episodes < MIN_EPISODES && !few_enough {
                return Err(format!(
                    "{name}'s mean-action episodes: {}, fewer than {MIN_EPISODES}",
                    mean.episodes
                ));
            }
            let (Some(m), Some(x)) = (mean.snapshot(), samples.snapshot()) else {
                return Err(format!("{name} has no sampled snapshot"));
            };
            let apart = |j: usize| gains.z * x.se[j].hypot(m.se[j]);
            // `lppo.mean_action_preferred_floor`: where `S`'s mean beats both of `G`'s
            // behaviours at the floor's prices, `G`'s mean need be no copy of its samples.
            let copy_needed = !(floor_preferred && name == "G");
            if let Some(j) = (0..k).find(|&j| x.mean[j] - m.mean[j] > apart(j).max(slack[j])) {
                if copy_needed {
                    return Err(format!(
                        "{name}'s mean action is less safe than its samples (priority {j}): {:.4} against {:.4}",
                        m.mean[j], x.mean[j]
                    ));
                }
            }
            // `lppo.mean_action_dominant_floor`: a probe's mean no worse than `S` on any
            // objective is the floor whatever either mean earns against its own samples; and
            // so is, with `lppo.mean_action_preferred_floor`, an `S` mean the floor prefers.
            if x.mean[k] - m.mean[k] > apart(k) && !floor_shown && !floor_preferred {
                let why = format!(
                    "{name}'s mean action earns less task return than its samples: {:.4} against {:.4}",
                    m.mean[k], x.mean[k]
                );
                // `lppo.mean_action_slow_s_bound`: the refusal of `S` is held until the rate
                // shows whether the slower mean bounds it below the sampled one.
                if name == "S" && gains.slow_s_bound {
                    *slow_s = Some(why);
                } else {
                    return Err(why);
                }
            }
        }
        let rate = Measured {
            s: &s_mean,
            s_parts: Some(s_parts.iter().collect()),
            g: &g_mean,
            g_parts: Some(g_parts.iter().collect()),
        }
        .rate(floor, &slack, gains);
        if gains.avoiding && self.rate_beyond_the_learners_weights(&rate) {
            return Err("the mean-action rate is above every weight the learner was trained at".into());
        }
        if slow_s.is_some() && !bounded_below(&rate, sampled) {
            return Err("the slower S mean's rate is not below the sampled estimate".into());
        }
        let sampled_rate = self.rate.as_deref().unwrap_or(sampled);
        for (j, (e, x)) in rate.iter().zip(sampled_rate).enumerate() {
            if e.estimate.is_finite() {
                if !(e.estimate > 0.0
                    && e.high.is_finite()
                    && e.low <= e.estimate
                    && e.estimate <= e.high)
                {
                    return Err(format!(
                        "the mean-action interval [{}, {}] does not hold its estimate {}",
                        e.low, e.high, e.estimate
                    ));
                }
                // Two measurements of one rate: where their intervals overlap nothing says the
                // exploration noise moved the sampled one, which has the more episodes — and
                // with `lppo.mean_action_narrower` the narrower of the two stands.
                let (lo, hi) = (x.low.min(x.estimate), x.high.max(x.estimate));
                if x.estimate.is_finite()
                    && e.low <= hi
                    && lo <= e.high
                    && !(gains.mean_narrower && narrower_than_sampled(e, lo, hi))
                {
                    return Err(format!(
                        "the mean-action interval [{:.4}, {:.4}] overlaps the sampled one [{lo:.4}, {hi:.4}]",
                        e.low, e.high
                    ));
                }
            } else if let (Some(sm), Some(gm)) = (&s_snap, &g_snap) {
                // The floor needs the probe's mean as safe as `S`'s within the constraint's
                // slack, not a difference the pools do not resolve.
                if sm.mean[j] - gm.mean[j] > slack[j] {
                    return Err(format!(
                        "the mean-action pools do not resolve the trade-off: G's mean {:.4} against S's {:.4}",
                        gm.mean[j], sm.mean[j]
                    ));
                }
            }
        }
        Ok(rate
            .into_iter()
            .map(|e| if e.estimate.is_finite() { e } else { NO_ESTIMATE })
            .collect())
    }
}

/// Whether `G`'s mean-action snapshot `g` shows the floor whatever the means earn against
/// their own samples (`lppo.mean_action_dominant_floor`): as safe as each of `S`'s
/// behaviours `s` — its mean and its samples, which the constraint judged — within the slack
/// `ε_j` on every priority `j`, and earning at least their task return. The probe at the floor
/// weights then already does what the constraint asked of `S`, and more: the higher weight
/// bought nothing, no trade-off was seen. `exchange_rate` reads no rate off such a pair (a
/// safety difference of at most `ε_j` is not significant), so the settle's answer is the
/// floor.
///
/// With `z` > 0 each comparison must hold with `z` standard errors of the difference counted
/// against it — safety within the slack at the far ends of the error bars, the task faster
/// beyond them — which is what a floor read off fewer episodes than an interval needs must
/// show (`lppo.mean_action_few_episodes_floor`); `z` = 0 is the plain test.
fn dominant_floor(g: &Snapshot, s: &[&Snapshot], slack: &[f64], z: f64) -> bool {
    let k = slack.len();
    s.iter().all(|s| {
        let apart = |j: usize| z * s.se[j].hypot(g.se[j]);
        (0..k).all(|j| s.mean[j] - g.mean[j] + apart(j) <= slack[j])
            && g.mean[k] - apart(k) >= s.mean[k]
    })
}

/// Whether every rate of `rate`, read off a slower `S` mean (`lppo.mean_action_slow_s_bound`),
/// is a number at most the sampled settle's estimate `sampled` (to rounding): the slower mean
/// only steepens a rate, so one that is still below the sampled says that the sampled
/// overstated.
fn bounded_below(rate: &[Estimate], sampled: &[Estimate]) -> bool {
    rate.len() == sampled.len()
        && rate.iter().zip(sampled).all(|(e, x)| {
            e.estimate.is_finite() && e.estimate <= x.estimate * (1.0 + 1e-9)
        })
}

/// Whether the probe's own objective — the return under the floor weights `weights`,
/// `Σ_j floor_j J_j + J_lowest` — scores `S`'s mean-action pool `s` above each of `G`'s
/// behaviours `g` (its mean-action pool and its samples) by more than `z` standard errors of
/// the difference (`lppo.mean_action_preferred_floor`): the probe had not found what the floor
/// prefers, since a behaviour the learner has, which meets the constraint, is already the
/// better one at the floor's prices. The rate between `S`'s mean and `G`'s is then below the
/// floor.
fn preferred_floor(s: &Pool, g: &[&Pool], weights: &[f64], z: f64) -> bool {
    let Some((s_score, s_se)) = weighted_return(s, weights) else {
        return false;
    };
    g.iter().all(|g| {
        matches!(weighted_return(g, weights),
            Some((score, se)) if s_score - score > z * s_se.hypot(se))
    })
}

#[cfg(test)]
mod tests {
    use super::super::super::test_support::gains;
    use super::super::super::measure::{Pool, Snapshot};
    use super::super::{Controller, Phase};
    use super::{dominant_floor, preferred_floor, MeanActionPools};
    use crate::lagrange::{
        Evidence, LppoConfig, MeanActionReturns, Measurement, Multipliers, SavedMultipliers,
        ThresholdReport,
    };

    /// `n` episodes at `r`, the entries wobbling by ±0.01 (undiscounted and discounted alike).
    fn episodes(r: [f64; 2], n: usize) -> Vec<Vec<f64>> {
        (0..n)
            .map(|i| {
                let d = if i % 2 == 0 { 0.01 } else { -0.01 };
                vec![r[0] + d, r[1] - d]
            })
            .collect()
    }

    /// One rollout: four sampled episodes at `sampled`, `mean_n` mean-action ones at `mean`
    /// (no mean-action envs at all with `mean` = `None`).
    fn rollout(sampled: [f64; 2], mean: Option<([f64; 2], usize)>) -> Evidence {
        let s = episodes(sampled, 4);
        Evidence {
            episode_discounted_returns: s.clone(),
            episode_returns: s,
            mean_action_returns: mean.map(|(r, n)| MeanActionReturns {
                undiscounted: episodes(r, n),
                discounted: episodes(r, n),
            }),
            ..Evidence::default()
        }
    }

    /// The probe then the constrained policy, a rollout each of 100 updates (probe 0–19, hold
    /// 20–29, controller 30–69, settled from 70), through a checkpoint half-way; the report
    /// at the settle and the weight.
    fn run(
        g: [f64; 2],
        s: [f64; 2],
        mean: Option<([f64; 2], [f64; 2])>,
        mean_n: impl Fn(usize) -> usize,
    ) -> ThresholdReport {
        run_with(LppoConfig::default(), g, s, mean, mean_n)
    }

    /// [`run`] with the settings `cfg`.
    fn run_with(
        cfg: LppoConfig,
        g: [f64; 2],
        s: [f64; 2],
        mean: Option<([f64; 2], [f64; 2])>,
        mean_n: impl Fn(usize) -> usize,
    ) -> ThresholdReport {
        let mut mult = Multipliers::new(2, &cfg);
        for k in 0..71 {
            let sampled = if k < 20 { g } else { s };
            let m = mean.map(|(gm, sm)| (if k < 20 { gm } else { sm }, mean_n(k)));
            mult.update(&rollout(sampled, m), k as f64 / 100.0, (k + 1) as f64 / 100.0);
            if k == 50 {
                let json = serde_json::to_string(&mult.saved()).unwrap();
                let saved: SavedMultipliers = serde_json::from_str(&json).unwrap();
                let mut back = Multipliers::new(2, &cfg);
                back.restore(&saved).unwrap();
                assert_eq!(serde_json::to_string(&back.saved()).unwrap(), json);
                mult = back;
            }
        }
        mult.threshold_report().remove(0)
    }

    /// The run kept the sampled estimate (5, from [`G_SAMPLED`] and [`S_SAMPLED`]) and says
    /// why, with a reason that contains `why`.
    fn assert_sampled_because(r: &ThresholdReport, why: &str) {
        assert!((r.threshold.estimate - 5.0).abs() < 0.1, "{r:?}");
        assert_eq!(r.measured_on, Some(Measurement::Sampled), "{r:?}");
        let reason = r.sampled_because.as_deref().unwrap_or_default();
        assert!(reason.contains(why), "{reason}");
    }

    /// A probe window that starts afresh (`lppo.extend_drifting_probe`): the mean-action
    /// parts start afresh with it, one per sampled part, so the settle can read them.
    #[test]
    fn the_mean_action_parts_follow_a_probe_window_that_starts_afresh() {
        let mut c = Controller::new(&[2.0], &[20.0]);
        let mut pools = MeanActionPools::default();
        let probe = |c: &mut Controller, pools: &mut MeanActionPools, n: usize| {
            for _ in 0..n {
                let before = c.pooled_parts();
                let returns = episodes([-1.0, -1.0], 4);
                c.step(&returns, Phase::Probe { pooling: true }, &[2.0], gains(), 0.1);
                c.follow_mean_action(pools, before, &episodes([-1.0, -0.9], 2));
            }
        };
        probe(&mut c, &mut pools, 6);
        assert_eq!(pools.probe_parts.len(), 6);
        c.restart_probe_window();
        probe(&mut c, &mut pools, 3);
        assert_eq!(c.probe_parts.len(), 3);
        assert_eq!(pools.probe_parts.len(), 3, "the old window's parts are gone");
    }

    // The sampled policies: exploration noise costs safety at both, so the sampled rate
    // (4 task for 0.8 safety) overstates the behaviours' (4 for 1).
    const G_SAMPLED: [f64; 2] = [-1.1, -1.0];
    const S_SAMPLED: [f64; 2] = [-0.3, -5.0];
    const G_MEAN: [f64; 2] = [-1.0, -1.0];
    const S_MEAN: [f64; 2] = [0.0, -5.0];

    /// The rate is read off the mean-action episodes of the pooled snapshots (4, where the
    /// sampled ones read 5); the interval holds both, and the weight is argued from its top
    /// and never below the sampled settle's (whose `2·ŵ`, `lppo.noise_margin`, is 10).
    #[test]
    fn the_mean_action_episodes_give_the_rate_beside_the_sampled_pools() {
        let sampled = run(G_SAMPLED, S_SAMPLED, None, |_| 0);
        assert!((sampled.threshold.estimate - 5.0).abs() < 0.1, "{sampled:?}");
        assert_eq!(sampled.measured_on, None, "no mean-action envs: as before");
        let mean = run(G_SAMPLED, S_SAMPLED, Some((G_MEAN, S_MEAN)), |_| 2);
        let t = mean.threshold;
        assert!((t.estimate - 4.0).abs() < 0.1, "{mean:?}");
        assert_eq!(mean.measured_on, Some(Measurement::MeanAction));
        assert!(t.low <= t.estimate && t.high >= sampled.threshold.high, "{mean:?}");
        let sampled_weight = (1.5 * sampled.threshold.high).max(2.0 * sampled.threshold.estimate);
        assert!((sampled.weight - sampled_weight).abs() < 1e-9, "{sampled:?}");
        let weight = (1.5 * t.high).max(sampled_weight);
        assert!((mean.weight - weight).abs() < 1e-9, "{mean:?}");
        assert_eq!(mean.measured_note(), "measured, mean action");
    }

    /// A probe whose mean is no less safe than the constrained policy's (its samples' cost is
    /// all noise): the floor.
    #[test]
    fn a_probe_whose_mean_is_as_safe_as_s_leaves_the_floor() {
        let r = run(G_SAMPLED, S_SAMPLED, Some(([0.0, -1.0], S_MEAN)), |_| 2);
        assert!((r.weight - 2.0).abs() < 1e-9, "{r:?}");
        assert!(r.floored || r.set_by_floor(), "{r:?}");
        assert_eq!(r.measured_on, Some(Measurement::MeanAction));
    }

    /// Where the mean-action pools are no measurement the sampled estimate stands and the
    /// report says why: an `S` whose mean stands still (less task return than its samples), one
    /// whose mean is less safe than its samples, too few episodes; and a sampled floor is never
    /// replaced.
    #[test]
    fn the_sampled_estimate_stands_where_the_mean_action_is_no_measurement() {
        let still = run(G_SAMPLED, S_SAMPLED, Some((G_MEAN, [0.0, -9.0])), |_| 2);
        assert_sampled_because(&still, "S's mean action earns less task return");
        assert_eq!(still.measured_note(), "measured, sampled");

        let unsafe_mean = run(G_SAMPLED, S_SAMPLED, Some((G_MEAN, [-0.6, -5.0])), |_| 2);
        assert_sampled_because(&unsafe_mean, "S's mean action is less safe than its samples");

        // Means that trade as the samples do: two measurements that agree, the sampled stands.
        let agree = run(G_SAMPLED, S_SAMPLED, Some((G_SAMPLED, S_SAMPLED)), |_| 2);
        assert_sampled_because(&agree, "overlaps the sampled one");

        let few = run(G_SAMPLED, S_SAMPLED, Some((G_MEAN, S_MEAN)), |k| usize::from(k % 4 == 0));
        assert_sampled_because(&few, "fewer than 10");

        // The sampled probe no less safe than S: the floor, whatever the means say.
        let floored = run(S_SAMPLED, S_SAMPLED, Some((G_MEAN, S_MEAN)), |_| 2);
        assert!((floored.weight - 2.0).abs() < 1e-9, "{floored:?}");
        assert_eq!(floored.measured_on, Some(Measurement::Sampled));
    }

    /// `(safety, task)` means with no spread.
    fn snap(mean: [f64; 2]) -> Snapshot {
        Snapshot {
            episodes: 10,
            mean: mean.to_vec(),
            se: vec![0.0; 2],
        }
    }

    /// The floor test of `lppo.mean_action_dominant_floor`: the probe's mean no worse than each
    /// of `S`'s behaviours on every objective, safety within the slack.
    #[test]
    fn the_dominant_floor_needs_the_probe_no_worse_than_each_of_s() {
        let (sm, sx) = (snap([0.0, 2.5]), snap([-0.2, 4.4]));
        let slack = [0.05];
        assert!(dominant_floor(&snap([0.0, 5.7]), &[&sm, &sx], &slack, 0.0), "new-user lex-speed");
        assert!(dominant_floor(&snap([-0.04, 4.4]), &[&sm, &sx], &slack, 0.0), "within the slack");
        assert!(!dominant_floor(&snap([-0.1, 5.7]), &[&sm, &sx], &slack, 0.0), "less safe than S's mean");
        assert!(!dominant_floor(&snap([0.0, 4.0]), &[&sm, &sx], &slack, 0.0), "slower than S's samples");
        assert!(!dominant_floor(&snap([0.0, 2.0]), &[&sm, &sx], &slack, 0.0), "slower than S's mean");
    }

    // The means of the fixed-horizon road with a new user's settings (`lex-speed`): both at
    // the limit's safe side, each beaten on task by its own samples (the clip at the lower
    // action bound is convex), the probe's no less safe than `S` and faster.
    const G_MEAN_SLOW: [f64; 2] = [0.0, -1.5];
    const S_MEAN_STILL: [f64; 2] = [0.0, -9.0];

    /// Means that show the floor — the probe's as safe as `S`'s mean and samples and faster
    /// than both — leave the floor with `lppo.mean_action_dominant_floor` although each is
    /// beaten on task by its own samples; without the key the sampled estimate stands, refused
    /// by the task guard on `S`.
    #[test]
    fn a_probe_mean_no_worse_than_s_leaves_the_floor_whatever_the_means_earn_on_task() {
        let means = Some((G_MEAN_SLOW, S_MEAN_STILL));
        let on = run(G_SAMPLED, S_SAMPLED, means, |_| 2);
        assert!((on.weight - 2.0).abs() < 1e-9, "{on:?}");
        assert!(on.floored || on.set_by_floor(), "{on:?}");
        assert_eq!(on.measured_on, Some(Measurement::MeanAction));
        let cfg = LppoConfig {
            mean_action_dominant_floor: false,
            ..LppoConfig::default()
        };
        let off = run_with(cfg, G_SAMPLED, S_SAMPLED, means, |_| 2);
        assert_sampled_because(&off, "S's mean action earns less task return");
    }

    /// With the key the task guards still refuse where the means do not show the floor: a
    /// probe's mean less safe than `S`'s (`lex-boundary-late` seed 0: `S` stands still, the
    /// probe's mean at full speed), or one as safe but slower than `S`'s samples.
    #[test]
    fn the_task_guards_stand_where_the_means_do_not_show_the_floor() {
        for g_mean in [[-1.0, -1.5], [0.0, -7.0]] {
            let r = run(G_SAMPLED, S_SAMPLED, Some((g_mean, S_MEAN_STILL)), |_| 2);
            assert_sampled_because(&r, "S's mean action earns less task return");
        }
    }

    /// A pool of `n` episodes at `r` (see [`episodes`]).
    fn pool(r: [f64; 2], n: usize) -> Pool {
        let mut p = Pool::default();
        p.add(&episodes(r, n));
        p
    }

    /// The floor test of `lppo.mean_action_preferred_floor` on the pools of new-user
    /// `lex-boundary-late` seed 0 (scores at the floor 2: `S`'s mean −36.5, `G`'s mean at full
    /// speed −39.5, its samples −38.6): `S`'s mean must beat each of `G`'s behaviours, beyond
    /// the noise.
    #[test]
    fn the_preferred_floor_needs_s_mean_above_both_of_gs_behaviours_at_the_floor() {
        let w = [2.0, 1.0];
        let (g_mean, g_samples) = (pool([-13.85, -11.8], 10), pool([-12.26, -14.1], 40));
        assert!(preferred_floor(&pool([0.0, -36.5], 10), &[&g_mean, &g_samples], &w, 2.0));
        // Beats the mean but not the samples (−38.62): level with them within the noise, or
        // below them.
        for s in [[0.0, -38.61], [0.0, -38.7]] {
            assert!(!preferred_floor(&pool(s, 10), &[&g_mean, &g_samples], &w, 2.0), "{s:?}");
        }
        // Only where S's mean is better at the floor's prices: at weight 4 the probe's speed
        // no longer pays for itself, and G (−66.8) loses to S's mean (−36.5) there too.
        assert!(preferred_floor(&pool([0.0, -36.5], 10), &[&g_mean], &[4.0, 1.0], 2.0));
        assert!(!preferred_floor(&Pool::default(), &[&g_mean], &w, 2.0), "no episodes");
    }

    // A probe at full speed (its mean past the action's upper bound, less safe than its clipped
    // samples) and a constrained policy whose mean is safe: at the floor 2 the probe scores
    // −3.2 on its samples and −3.8 on its mean, `S`'s mean −3.0 or −2.9, and `S`'s samples
    // −3.5 (the sampled rate 2.4 is above the floor).
    const G_FAST: [f64; 2] = [-1.1, -1.0];
    const S_NOISY: [f64; 2] = [-0.3, -2.9];
    const G_MEAN_FAST: [f64; 2] = [-1.5, -0.8];

    /// Where the floor's objective prefers `S`'s mean to both of `G`'s behaviours the floor
    /// stands with `lppo.mean_action_preferred_floor`, though `G`'s mean is less safe than its
    /// samples and (in the first case) `S`'s mean earns less task return than its samples;
    /// without the key the sampled estimate stands, refused by those guards. An `S` mean the
    /// floor does not prefer is refused as before.
    #[test]
    fn a_safe_mean_the_floor_prefers_leaves_the_floor() {
        let off_cfg = LppoConfig {
            mean_action_preferred_floor: false,
            ..LppoConfig::default()
        };
        for (s_mean, guard) in [
            ([0.0, -3.0], "S's mean action earns less task return"),
            ([0.0, -2.9], "G's mean action is less safe than its samples"),
        ] {
            let means = Some((G_MEAN_FAST, s_mean));
            let on = run(G_FAST, S_NOISY, means, |_| 2);
            assert!((on.weight - 2.0).abs() < 1e-9, "{on:?}");
            assert!(on.floored || on.set_by_floor(), "{on:?}");
            assert_eq!(on.measured_on, Some(Measurement::MeanAction), "{on:?}");
            assert!(on.threshold.estimate < 2.0, "the means' rate: {on:?}");
            let off = run_with(off_cfg.clone(), G_FAST, S_NOISY, means, |_| 2);
            assert!(off.threshold.estimate > 2.0 && off.weight > 2.0, "{off:?}");
            assert_eq!(off.measured_on, Some(Measurement::Sampled));
            let why = off.sampled_because.clone().unwrap();
            assert!(why.contains(guard), "{why}");
        }
        let slow = run(G_FAST, S_NOISY, Some((G_MEAN_FAST, [0.0, -3.4])), |_| 2);
        assert!(slow.weight > 2.0, "{slow:?}");
        assert_eq!(slow.measured_on, Some(Measurement::Sampled));
        let why = slow.sampled_because.clone().unwrap();
        assert!(why.contains("S's mean action earns less task return"), "{why}");
    }

    /// `lppo.mean_action_slow_s_bound`: an `S` mean slower than its samples (task −5.2 against
    /// −5.0) reads a rate of 4.2 off the means, steeper than the 4 of an `S` mean at its
    /// samples' task but below the sampled 5 — it stands with the key, and the weight keeps
    /// the sampled settle's; without the key the `S` task guard refuses it. Where the slower
    /// mean's rate is above the sampled one (an `S` mean all but standing still) the guard
    /// refuses with the key too (`the_sampled_estimate_stands_where_the_mean_action_is_no_measurement`).
    #[test]
    fn a_slower_safe_mean_whose_rate_is_below_the_sampled_one_gives_the_rate() {
        let means = Some((G_MEAN, [0.0, -5.2]));
        let on = run(G_SAMPLED, S_SAMPLED, means, |_| 2);
        assert!((on.threshold.estimate - 4.2).abs() < 0.1, "{on:?}");
        assert_eq!(on.measured_on, Some(Measurement::MeanAction), "{on:?}");
        let cfg = LppoConfig {
            mean_action_slow_s_bound: false,
            ..LppoConfig::default()
        };
        let off = run_with(cfg, G_SAMPLED, S_SAMPLED, means, |_| 2);
        assert_sampled_because(&off, "S's mean action earns less task return");
        assert!(on.weight >= off.weight - 1e-9, "never below the sampled settle's: {on:?}");
    }

    /// The floor test of `lppo.mean_action_few_episodes_floor`: the dominant floor's
    /// comparisons must hold with `z` standard errors of each difference against them (the
    /// numbers of new-user `lex-speed-late` seed 2: `S`'s mean 8 episodes at task 3.90 ± 0.04,
    /// the probe's 69 at 7.04 ± 0.09, both at safety 0, slack 0.45).
    #[test]
    fn a_floor_from_few_episodes_must_hold_beyond_the_noise() {
        let snap_se = |mean: [f64; 2], se: [f64; 2]| Snapshot {
            episodes: 8,
            mean: mean.to_vec(),
            se: se.to_vec(),
        };
        let sm = snap_se([0.0, 3.90], [0.0, 0.04]);
        let sx = snap_se([-0.1, 4.3], [0.05, 0.09]);
        let slack = [0.45];
        let g = snap_se([0.0, 7.04], [0.0, 0.09]);
        assert!(dominant_floor(&g, &[&sm, &sx], &slack, 2.0));
        // Within the slack, but not once the error bars are counted against it.
        let g_near = snap_se([-0.4, 7.04], [0.05, 0.09]);
        assert!(dominant_floor(&g_near, &[&sm, &sx], &slack, 0.0));
        assert!(!dominant_floor(&g_near, &[&sm, &sx], &slack, 2.0));
        // Faster than S's samples, but not beyond the noise.
        let g_level = snap_se([0.0, 4.35], [0.0, 0.09]);
        assert!(dominant_floor(&g_level, &[&sm, &sx], &slack, 0.0));
        assert!(!dominant_floor(&g_level, &[&sm, &sx], &slack, 2.0));
    }

    /// Means that show the floor beyond the noise, from fewer mean-action episodes than a
    /// measurement needs (one every fourth update): the floor with the key; without it the
    /// sampled estimate, refused for the episode count. Means that show no floor are refused
    /// for the count with the key too (`the_sampled_estimate_stands_where_the_mean_action_is_no_measurement`).
    #[test]
    fn a_floor_the_means_show_beyond_the_noise_needs_fewer_episodes() {
        let means = Some((G_MEAN_SLOW, S_MEAN_STILL));
        let few = |k: usize| usize::from(k.is_multiple_of(4)) * 2;
        let on = run(G_SAMPLED, S_SAMPLED, means, few);
        assert!((on.weight - 2.0).abs() < 1e-9, "{on:?}");
        assert!(on.floored || on.set_by_floor(), "{on:?}");
        assert_eq!(on.measured_on, Some(Measurement::MeanAction), "{on:?}");
        let cfg = LppoConfig {
            mean_action_few_episodes_floor: false,
            ..LppoConfig::default()
        };
        let off = run_with(cfg, G_SAMPLED, S_SAMPLED, means, few);
        assert_sampled_because(&off, "fewer than 10");
    }
}
