//! The controller's settle on a probe that had not found what the floor prefers
//! (`lppo.unfinished_probe_bound`): its `G` is then not the behaviour whose rate is the
//! threshold, so the estimate is reported as a lower bound on `w*`, its interval's upper end is
//! the weight at which a fresh learner was measured meeting the constraint, and the weight is
//! argued from that interval. The rule's doc, [`super::super`], says why.

use super::super::measure::{chosen_parts, rising, weighted_return, Snapshot};
use super::super::Gains;
use super::{on_floor, Controller};
use crate::lagrange::{Estimate, MIN_WEIGHT};

/// How far above the threshold a weight may be and still be no over-insurance: the rule's
/// purpose is a weight with `w* < w ≤ 3·max(w*, floor)` (docs/lppo-rules.md, the first
/// paragraph). For an estimate known only to be a lower bound `L ≤ w*`, `3·L` is the largest
/// weight that stays within it whatever `w*` is.
const MOST_ABOVE_THRESHOLD: f64 = 3.0;

impl Controller {
    /// Whether the settle's estimate is a lower bound on `w*` (`lppo.unfinished_probe_bound`):
    /// the probe had not finished learning what the floor prefers, so `G` is not yet the
    /// floor's optimum.
    pub fn lower_bound(&self) -> bool {
        self.lower_bound
    }

    /// Had the policies `G` was read off not finished learning what the floor weights prefer?
    /// Where outcomes are behaviours (the share test of [`Self::steepest_outcome_rate`]) and
    /// `G` is the probe's, the outcomes say it: the probe repeated an outcome that the floor
    /// weights (`Σ_j floor_j J_j + J_lowest`) score better than its most frequent one, by more
    /// than the outcomes' resolution — a behaviour the floor prefers, seen and not yet taken
    /// (a probe whose most frequent outcome is the best it saw has taken it; the share of it
    /// still rising does not matter to a rate read off the outcomes). Elsewhere — outcomes
    /// drawn by the environment, or stand-ins, whose outcomes are not tallied — the trend
    /// says it: over the snapshots `G` was pooled from ([`chosen_parts`] of the probe's, or
    /// of the stand-ins'), in their order, the return under the floor weights still rises
    /// while some higher priority's return falls ([`rising`], the least-squares slope, the
    /// test `lppo.hold_while_dominated` makes of the probe): a policy still trading safety
    /// for task at a rate the floor accepts, on its way to a less safe behaviour than the one
    /// pooled — not a greedy policy still trimming wasted steps, whose safety holds.
    pub(super) fn probe_unfinished(&self, floor: &[f64], gains: Gains) -> bool {
        let k = self.log_weights.len();
        let at_floor: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        let behaviours = self.probe_outcomes.dominant_share() > 0.5
            || self.constrained_outcomes.dominant_share() > 0.5;
        if self.stood_in || !behaviours {
            let parts = if self.stood_in {
                &self.missed_parts
            } else {
                &self.probe_parts
            };
            let Some(pooled) = chosen_parts(parts, &at_floor, gains) else {
                return false;
            };
            let trend = |weights: &[f64]| {
                let values: Vec<f64> = pooled
                    .iter()
                    .filter_map(|p| weighted_return(p, weights).map(|(mean, _)| mean))
                    .collect();
                rising(&values, gains.z)
            };
            let less_safe = |j: usize| -> Vec<f64> {
                (0..=k).map(|i| if i == j { -1.0 } else { 0.0 }).collect()
            };
            return trend(&at_floor) && (0..k).any(|j| trend(&less_safe(j)));
        }
        let score = |s: &Snapshot| -> (f64, f64) {
            let mean = at_floor.iter().zip(&s.mean).map(|(w, m)| w * m).sum();
            let se = at_floor
                .iter()
                .zip(&s.se)
                .map(|(w, e)| (w * e).powi(2))
                .sum::<f64>()
                .sqrt();
            (mean, se)
        };
        let repeated = self.probe_outcomes.repeated();
        let Some(most) = repeated.iter().max_by_key(|s| s.episodes) else {
            return false;
        };
        let (most_score, most_se) = score(most);
        repeated.iter().any(|o| {
            let (o_score, o_se) = score(o);
            o_score - most_score > gains.z * o_se.hypot(most_se)
        })
    }

    /// With `lppo.unfinished_probe_bound`, at the settle: where a measured estimate was read
    /// off a `G` that had not finished learning what the floor prefers
    /// ([`Self::probe_unfinished`]) and off an `S` that is the cheapest safe behaviour (not
    /// reported unconverged, not still improving, not a task-avoiding stand-in —
    /// `s_not_optimum`), the estimate is a rate from the safe optimum to some behaviour,
    /// which is at most `w*` (the steepest such rate), and not the one that equals it. Then:
    /// the run says "lower bound"; the interval's upper end is at least the hold's weight
    /// (`start`: fresh networks trained at it met the constraint, and a learner converged at
    /// a weight below `w*` would not); and the weight is that upper end `U` where it is within
    /// [`MOST_ABOVE_THRESHOLD`] times the estimate `L`, else `3·L` — above `w*` for any
    /// `w* < 3·L`, and never more than `3·max(w*, floor)` since `L ≤ w*`.
    pub(super) fn mark_lower_bound(
        &mut self,
        estimates: &mut [Estimate],
        floor: &[f64],
        gains: Gains,
        s_not_optimum: bool,
    ) {
        if self.unconverged
            || s_not_optimum
            || on_floor(estimates, floor)
            || self.still_improving(estimates, floor, gains)
            || !self.probe_unfinished(floor, gains)
        {
            return;
        }
        self.lower_bound = true;
        for (j, e) in estimates.iter_mut().enumerate() {
            if !(e.estimate.is_finite() && e.estimate > floor[j]) {
                continue;
            }
            e.high = e.high.max(self.start[j].max(floor[j]));
            let w = e
                .high
                .min(MOST_ABOVE_THRESHOLD * e.estimate.max(floor[j]))
                .max(floor[j]);
            self.log_weights[j] = w.max(MIN_WEIGHT).ln();
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::test_support::gains;
    use super::super::super::Gains;
    use super::super::tests::phase_with_retries;
    use super::super::Controller;

    /// One 251-step run (floor 2, hold weight 20) on the front of the safe optimum `O` =
    /// (0, −5), a behaviour part of the way `P` = (−0.5, −3.5) (rate 3 from `O`) and the
    /// greedy `G` = (−1, −1) (rate 4: `w* = 4`). The probe's ten episodes per rollout are `O`
    /// until its window and then, with `drifting`, `O` with a growing share of `P` (0 to 9 of
    /// 10: a probe still moving towards what the floor prefers, `P` and `G` both scoring better
    /// than `O` at the floor), else `G` (settled on the floor's optimum); the constrained
    /// policy is `O`. `jitter` draws every episode apart (no outcome repeats). Returns the
    /// estimate, the weight and the lower-bound flag.
    fn run(bound: bool, drifting: bool, jitter: f64) -> (crate::lagrange::Estimate, f64, bool) {
        let gains = Gains {
            outcomes: true,
            probe_bound: bound,
            ..gains()
        };
        let (o, p, g) = ([0.0, -5.0], [-0.5, -3.5], [-1.0, -1.0]);
        let mut c = Controller::new(&[2.0], &[20.0]);
        for t in 0..251_usize {
            let of_p = t.saturating_sub(20) / 2;
            let episodes: Vec<Vec<f64>> = (0..10)
                .map(|i| {
                    let r = match (t < 40, drifting) {
                        (true, true) if i < of_p => p,
                        (true, false) if t >= 20 => g,
                        _ => o,
                    };
                    let d = jitter * (((t * 10 + i) as f64 * 0.618_034).fract() - 0.5);
                    vec![r[0] - d.abs() * f64::from(u8::from(r[0] < 0.0)), r[1] + d]
                })
                .collect();
            c.step(&episodes, phase_with_retries(t, 40.0), &[2.0], gains, t as f64 / 300.0);
        }
        (c.estimates().unwrap()[0], c.weights()[0], c.lower_bound())
    }

    /// A probe still drifting towards what the floor prefers leaves a rate to `P`, 3, below
    /// `w* = 4`: without the key the weight is 1.5 × the top of the pools' interval, as if 3
    /// were the threshold; with it the estimate is the same and says it is a lower bound, the interval reaches the
    /// hold's weight 20 (covering 4), and the weight is 3 × 3 = 9: `w* < 9 ≤ 3·w*`. Both signs
    /// find it: the outcome the floor prefers to the probe's most frequent one (episodes that
    /// repeat), and the probe's floor-weighted return still rising (every episode drawn apart).
    #[test]
    fn a_probe_that_has_not_found_what_the_floor_prefers_leaves_a_lower_bound() {
        let w_star = 4.0;
        for jitter in [0.0, 1e-3] {
            let (without, weight_without, flagged) = run(false, true, jitter);
            assert!(!flagged);
            assert!((without.estimate - 3.0).abs() < 0.05, "{without:?}");
            assert!((weight_without - 1.5 * without.high).abs() < 1e-9, "{weight_without}");
            let (with, weight, flagged) = run(true, true, jitter);
            assert!(flagged, "jitter {jitter}: a lower bound");
            assert_eq!(with.estimate, without.estimate, "the estimate is the same");
            assert_eq!(with.high, 20.0, "the hold's weight: {with:?}");
            assert!(with.low <= w_star && w_star <= with.high, "{with:?}");
            assert!((weight - 3.0 * with.estimate).abs() < 1e-9, "{weight}");
            assert!(w_star < weight && weight <= 3.0 * w_star);
        }
    }

    /// A probe settled on the floor's optimum `G` is what the floor prefers: with the key
    /// nothing changes (estimate 4, no flag, the same weight), with repeated outcomes or not.
    #[test]
    fn a_probe_settled_on_what_the_floor_prefers_is_left_alone() {
        for jitter in [0.0, 1e-3] {
            let (with, weight, flagged) = run(true, false, jitter);
            assert!(!flagged, "jitter {jitter}");
            assert!((with.estimate - 4.0).abs() < 0.05, "{with:?}");
            assert_eq!(run(false, false, jitter), (with, weight, false));
        }
    }
}
