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
    /// A measured estimate above the floor says the floor weights (`Σ_j floor_j J_j +
    /// J_lowest`) prefer a less safe behaviour to `S`, so a probe converged at the floor is
    /// less safe than `S`. Where `G` is the probe's and outcomes are behaviours (the share
    /// test of [`Self::steepest_outcome_rate`]), the outcomes say whether it is: the probe's
    /// most frequent outcome meets every constraint (at the floor it mostly still did what
    /// `S` does) while it repeated another that the floor weights score better, by more than
    /// the outcomes' resolution — a trade the floor prefers, seen and not yet taken (on
    /// `lex-delay-hard` seed 0 the optimum in 240 episodes, one hazard step in 117, the greedy
    /// route in none). A probe mixing two variants of a less safe route (`lex-corridor-hard`
    /// seed 0: the greedy route and one a step slower, half and half) has made the trade and
    /// is left alone. Where `G` is the stand-ins' (whose outcomes are not tallied), the trend
    /// says it: over the stand-ins `G` was pooled from ([`chosen_parts`]), in their order,
    /// the return under the floor weights still rises while some higher priority's return
    /// falls ([`rising`], the least-squares slope, the test `lppo.hold_while_dominated` makes
    /// of the probe) — a policy still drifting towards a less safe behaviour
    /// (`lex-delay-hard` seed 3), not one stuck on a behaviour (seed 4: the greedy route).
    pub(super) fn probe_unfinished(&self, floor: &[f64], gains: Gains) -> bool {
        let k = self.log_weights.len();
        let at_floor: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        if self.stood_in {
            let Some(pooled) = chosen_parts(&self.missed_parts, &at_floor, gains) else {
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
        let behaviours = self.probe_outcomes.dominant_share() > 0.5
            || self.constrained_outcomes.dominant_share() > 0.5;
        if !behaviours {
            return false;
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
        if !(0..k).all(|j| self.meets(j, most, gains)) {
            return false;
        }
        let (most_score, most_se) = score(most);
        repeated.iter().any(|o| {
            let (o_score, o_se) = score(o);
            o_score - most_score > gains.z * o_se.hypot(most_se)
        })
    }

    /// With `lppo.unfinished_probe_bound` (`gains.probe_bound`), at the settle: where a measured estimate was read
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
        if !gains.probe_bound
            || self.unconverged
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
    use crate::lagrange::Estimate;

    /// One 251-step run (floor 2, hold weight 20) on the front of the safe optimum `O` =
    /// (0, −5), a behaviour part of the way `P` = (−0.5, −3.5) (rate 3 from `O`) and the
    /// greedy `G` = (−1, −1) (rate 4: `w* = 4`). The probe's ten episodes per rollout are
    /// `first` until its pooled window and then `first` with a growing share of `then` (0 to 9
    /// of 10 by its end, `first` the most frequent); the constrained policy is `O`. `jitter`
    /// draws every episode apart (no outcome repeats). Returns the estimate, the weight and
    /// the lower-bound flag.
    fn run(bound: bool, first: [f64; 2], then: [f64; 2], jitter: f64) -> (Estimate, f64, bool) {
        let gains = Gains {
            outcomes: true,
            probe_bound: bound,
            ..gains()
        };
        let mut c = Controller::new(&[2.0], &[20.0]);
        for t in 0..251_usize {
            let of_then = t.saturating_sub(20) * 6 / 20;
            let episodes: Vec<Vec<f64>> = (0..10)
                .map(|i| {
                    let r = match t {
                        0..40 if i < of_then => then,
                        0..40 => first,
                        _ => [0.0, -5.0],
                    };
                    let d = jitter * (((t * 10 + i) as f64 * 0.618_034).fract() - 0.5);
                    vec![r[0] - d.abs() * f64::from(u8::from(r[0] < 0.0)), r[1] + d]
                })
                .collect();
            c.step(&episodes, phase_with_retries(t, 40.0), &[2.0], gains, t as f64 / 300.0);
        }
        (c.estimates().unwrap()[0], c.weights()[0], c.lower_bound())
    }

    const O: [f64; 2] = [0.0, -5.0];
    const P: [f64; 2] = [-0.5, -3.5];
    const G: [f64; 2] = [-1.0, -1.0];

    /// A probe at the floor that mostly still does what `S` does (`O`) and has begun to take
    /// a trade the floor prefers (`P`) leaves the rate to `P`, 3, below `w* = 4`: without the
    /// key the weight is 1.5 × the top of the interval, as if 3 were the threshold; with it
    /// the estimate is the same and says it is a lower bound, the interval reaches the hold's
    /// weight 20 (covering 4), and the weight is 3 × 3 = 9: `w* < 9 ≤ 3·w*`. With every
    /// episode drawn apart the outcomes are no behaviours and the rule cannot tell: unchanged.
    #[test]
    fn a_probe_that_has_not_found_what_the_floor_prefers_leaves_a_lower_bound() {
        let w_star = 4.0;
        let (without, weight_without, flagged) = run(false, O, P, 0.0);
        assert!(!flagged);
        assert!((without.estimate - 3.0).abs() < 1e-6, "{without:?}");
        assert!((weight_without - 1.5 * without.high).abs() < 1e-9, "{weight_without}");
        let (with, weight, flagged) = run(true, O, P, 0.0);
        assert!(flagged, "a lower bound: {with:?}");
        assert_eq!(with.estimate, without.estimate, "the estimate is the same");
        assert_eq!(with.high, 20.0, "the hold's weight: {with:?}");
        assert!(with.low <= w_star && w_star <= with.high, "{with:?}");
        assert!((weight - 3.0 * with.estimate).abs() < 1e-9, "{weight}");
        assert!(w_star < weight && weight <= 3.0 * w_star);
        assert_eq!(run(true, O, P, 1e-3), run(false, O, P, 1e-3));
    }

    /// A probe that has made the trade is left alone: one mixing the greedy route with a
    /// variant of it a little slower (most often the slower one, which the floor likes less,
    /// but which does not meet the constraint), and one settled on `G`, with repeated
    /// outcomes or not. The key changes nothing, and the estimate is the greedy route's, 4.
    #[test]
    fn a_probe_that_has_made_the_trade_is_left_alone() {
        let slower_greedy = [-1.0, -1.5];
        for (first, then, jitter) in [(slower_greedy, G, 0.0), (G, G, 0.0), (G, G, 1e-3)] {
            let (with, weight, flagged) = run(true, first, then, jitter);
            assert!(!flagged, "{first:?} then {then:?}, jitter {jitter}");
            assert!((with.estimate - 4.0).abs() < 0.05, "{with:?}");
            assert_eq!(run(false, first, then, jitter), (with, weight, false));
        }
    }

    /// Stand-ins still drifting leave a lower bound; a stuck one does not. The probe and the
    /// held learner are at `O` (the probe never took the trade the floor prefers), and the
    /// controlled policy, from 0.5 of training, mixes in a growing share of `P` (`drifting`,
    /// 1 to 9 of 10 by the settle) or is at once and for good at `P` x 6 of 10 (a policy stuck
    /// on a behaviour). Its snapshots miss the constraint and the floor prefers them to the
    /// probe, so they stand in for `G` and the rate is 3 either way (every mixture of `O` and
    /// `P` is at rate 3 from `O`, `w* = 4`). Only the drifting ones still rise under the floor
    /// weights while their safety falls: flagged, the interval reaching the hold's weight and
    /// the weight 3 × 3 = 9; the stuck ones are left as they were.
    #[test]
    fn stand_ins_still_drifting_leave_a_lower_bound() {
        let run = |bound: bool, drifting: bool| {
            let gains = Gains {
                runaway: true,
                outcomes: true,
                probe_bound: bound,
                ..gains()
            };
            let mut c = Controller::new(&[2.0], &[20.0]);
            for t in 0..251_usize {
                let of_p = match (t, drifting) {
                    (0..150, _) => 0,
                    (_, true) => 1 + (t - 150) * 9 / 100,
                    (_, false) => 6,
                };
                let episodes: Vec<Vec<f64>> = (0..10)
                    .map(|i| if i < of_p { P.to_vec() } else { O.to_vec() })
                    .collect();
                c.step(&episodes, phase_with_retries(t, 40.0), &[2.0], gains, t as f64 / 300.0);
            }
            (c.estimates().unwrap()[0], c.weights()[0], c.lower_bound(), c.stood_in())
        };
        for drifting in [true, false] {
            let (without, weight_without, flagged, stood_in) = run(false, drifting);
            assert!(stood_in && !flagged, "drifting {drifting}");
            assert!((without.estimate - 3.0).abs() < 1e-6, "{without:?}");
            let (with, weight, flagged, _) = run(true, drifting);
            assert_eq!(flagged, drifting, "{with:?}");
            if drifting {
                assert_eq!(with.estimate, without.estimate);
                assert_eq!(with.high, 20.0, "{with:?}");
                assert!((weight - 9.0).abs() < 1e-9, "{weight}");
            } else {
                assert_eq!((with, weight), (without, weight_without));
            }
        }
    }
}
