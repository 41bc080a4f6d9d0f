//! The controller on a learner that was unfinished when it took it over: a held policy that the
//! probe dominates is not restarted (`lppo.no_restart_when_dominated`), an extended hold that runs
//! out on a learner still learning leaves an estimate reported as not converged
//! (`lppo.report_unconverged`), and either asks for the learning-rate schedule afresh in the final
//! phase (`lppo.unconverged_lr_restart`, read by the trainer); and whether the probe says the
//! learner is slower than the schedule assumes (`lppo.hold_while_dominated`'s first test). The
//! rule's doc, [`super::super`], says why.

use super::super::measure::{rising, Pool, Snapshot};
use super::super::Gains;
use super::{on_floor, Controller};
use crate::lagrange::Estimate;

impl Controller {
    /// Was the probe still learning at its end, and learning the lowest priority only: its
    /// return under the floor weights rising over its pooled snapshots (the second half of its
    /// phase), none of its higher-priority returns rising ([`rising`])? A learner that had not
    /// converged at the floor within the probe's phase is slower than the schedule's fractions
    /// assume; one whose probe was still getting safer at the floor is learning the higher
    /// priorities at the floor itself (the floor may be enough), and its held policy is a
    /// slower learner of the same thing, which the hold's end judges as before.
    pub(super) fn probe_was_learning(&self, floor: &[f64], gains: Gains) -> bool {
        let k = self.log_weights.len();
        let snapshots: Vec<Snapshot> = self.probe_parts.iter().filter_map(Pool::snapshot).collect();
        let trend = |weights: &[f64]| {
            let values: Vec<f64> = snapshots
                .iter()
                .map(|s| weights.iter().zip(&s.mean).map(|(w, m)| w * m).sum())
                .collect();
            rising(&values, gains.z)
        };
        let unit = |j: usize| -> Vec<f64> { (0..=k).map(|i| f64::from(u8::from(i == j))).collect() };
        let at_floor: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        trend(&at_floor) && !(0..k).any(|j| trend(&unit(j)))
    }

    /// Whether the settle's measured estimate is of a learner that had not converged: the
    /// extended hold ran out while it was still learning (`lppo.report_unconverged`).
    pub fn unconverged(&self) -> bool {
        self.unconverged
    }

    /// Whether the learner was unfinished when the controller took it over, once settled: the
    /// extended hold ran out while it was still learning (`lppo.report_unconverged`), or the
    /// controller started on a held policy the probe dominated instead of the second restart
    /// (`lppo.no_restart_when_dominated`). Its final phase needs the learning rate a run from
    /// the start at the settled weights has (`lppo.unconverged_lr_restart`).
    pub fn unfinished_at_settle(&self) -> bool {
        self.estimates.is_some() && (self.hold_ran_out || self.started_unfinished)
    }

    /// Widens the spread of the lowest priority's snapshot means by `s` (for
    /// [`Self::unfinished_not_fallen`]'s slack, at the first hold's end; cleared once the
    /// controller has run).
    pub(super) fn widen_lowest(&mut self, s: &Snapshot) {
        let mean = s.mean[self.log_weights.len()];
        let (lo, hi) = self.lowest_spread.unwrap_or((mean, mean));
        self.lowest_spread = Some((lo.min(mean), hi.max(mean)));
    }

    /// With `lppo.no_restart_when_dominated`: is the held policy `s`, which
    /// [`Self::fell_to_probe`] would restart, dominated by the probe
    /// ([`Self::dominated_by_probe`]) and slower than it by more than the lowest priority's
    /// slack too (`tolerance` times the spread of its snapshot means so far, as `ε_j` is for
    /// the higher priorities: a policy on `G`'s route a hair slower is on `G`'s route)? Then
    /// it has not taken `G`'s behaviour — a policy that did is as good as `G` at the lowest
    /// priority — it has not finished learning (on `lex-boundary` with a new user's settings
    /// the probe was still getting safer at the floor, so the hold was not extended, and the
    /// restart at 66 gave a learner that over-insured until the settle). Fresh networks at a
    /// boosted weight would start it over, slower still; the controller starts instead.
    pub(super) fn unfinished_not_fallen(&self, s: &Snapshot, gains: Gains) -> bool {
        let (Some(g), Some((lo, hi))) = (self.probe.snapshot(), self.lowest_spread) else {
            return false;
        };
        let k = self.log_weights.len();
        self.dominated_by_probe(s, gains) == Some(true)
            && g.mean[k] - s.mean[k] > gains.tolerance * (hi - lo)
    }

    /// With `lppo.report_unconverged`, on the step at which the extended hold reaches
    /// `hold_on_until`: would it have gone on — the held policy `s` still dominated by the
    /// probe (or no better than it, [`Self::held_unfinished`]), or the learner's own objective
    /// still rising over the hold's window ([`Self::holds_on`]'s test)? A step without a
    /// snapshot counts as still learning (the hold was on).
    pub(super) fn still_learning_when_cut(
        &self,
        s: Option<&Snapshot>,
        floor: &[f64],
        gains: Gains,
    ) -> bool {
        let from = self.held_values.len().saturating_sub(self.hold_steps);
        s.is_none_or(|s| {
            self.held_unfinished(s, floor, gains)
                || rising(&self.held_values[from..], gains.z)
        })
    }

    /// With `lppo.report_unconverged`, at the settle: where the extended hold ran out with the
    /// learner still learning ([`Self::still_learning_when_cut`]), a measured `S` is a learner
    /// that had not converged — the controller had only `hold_frac` of training after the hold
    /// to bring it to the cheapest safe behaviour — so the rate off it is no threshold yet:
    /// each measured estimate's interval reaches down to the floor ("not measured") and the run
    /// says "not converged". The estimate, the upper end and the weight stay as they are.
    pub(super) fn mark_unconverged(&mut self, estimates: &mut [Estimate], floor: &[f64]) {
        if !self.hold_ran_out || on_floor(estimates, floor) {
            return;
        }
        self.unconverged = true;
        for (j, e) in estimates.iter_mut().enumerate() {
            if e.estimate.is_finite() && e.estimate > floor[j] {
                e.low = e.low.min(floor[j]);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::test_support::{episodes, gains};
    use super::super::tests::{phase_with_retries, slow_learner_run};
    use super::super::Controller;
    use super::super::super::Gains;

    /// A dominated held policy is not taken for one that took the probe's behaviour. On the
    /// segment between the safe behaviour (0, −5) and the greedy one (−1, −1): a probe at the
    /// floor still getting safer *and* faster over its pooled half (so `hold_while_dominated`
    /// does not hold on: the floor may be enough), and a held learner that at the hold's end
    /// is as unsafe as the probe's start and slower than `G`, after an untrained episode that
    /// was safe (room for a safer behaviour). Without `no_restart_when_dominated` the hold's
    /// end asks for the second restart at 3 × 20; with it the controller starts at 20 and
    /// moves. A held policy as fast as `G` and as unsafe (it took `G`'s behaviour) still gets
    /// the restart with the key.
    #[test]
    fn a_dominated_held_policy_is_not_restarted() {
        for (no_restart, slower) in [(false, 2.0), (true, 2.0), (true, 0.0)] {
            let gains = Gains {
                runaway: true,
                hold_on_until: 230.0 / 300.0,
                no_restart_dominated: no_restart,
                ..gains()
            };
            let mut c = Controller::new(&[2.0], &[20.0]);
            let floor = [2.0];
            let mut restarted_at = None;
            for t in 0..62 {
                let (s, slow) = if t < 5 {
                    (0.0, 7.0)
                } else if t < 40 {
                    // Getting safer and faster along the segment at the floor.
                    let p = (t as f64 - 5.0) / 35.0;
                    (-1.0 + 0.3 * p, 2.0 * (1.0 - p))
                } else {
                    // Dominated: as unsafe as the probe's start, slower than `G`; or on `G`'s
                    // route, a little greedier.
                    if slower > 0.0 {
                        (-1.0, slower)
                    } else {
                        (-0.75, 0.0)
                    }
                };
                let scatter = ((t * 7919) % 13) as f64 / 13.0 - 0.5;
                let s = s + 0.01 * scatter;
                let episodes = episodes(&[s, -5.0 - 4.0 * s - slow], &[0.005, 0.005]);
                let hold_start = c.retried_at().map_or(40.0, |p| (p * 300.0).round());
                let phase = phase_with_retries(t, hold_start);
                c.step(&episodes, phase, &floor, gains, t as f64 / 300.0);
                if c.take_restart_request() && restarted_at.is_none() {
                    restarted_at = Some(t);
                }
            }
            assert!(!c.holding_on, "the probe was getting safer: not held on");
            if no_restart && slower > 0.0 {
                assert_eq!(restarted_at, None, "dominated: no second restart");
                assert!(c.retried_at().is_none());
                assert!(!c.history.is_empty(), "the controller started");
                assert!(c.weights()[0] < 20.0, "and moves: {:?}", c.weights());
                assert!(c.started_unfinished, "on an unfinished learner");
            } else {
                assert_eq!(restarted_at, Some(60), "no_restart {no_restart}, slower {slower}");
                assert!((c.weights()[0] - 60.0).abs() < 1e-9, "held at 3 × 20");
                assert!(!c.started_unfinished);
            }
        }
    }

    /// An extended hold that runs out while the learner is still learning leaves an estimate
    /// that says so. The learner of the controller's test
    /// `a_learner_still_learning_at_the_end_of_the_hold_is_held_on` (segment (0, −5) to
    /// (−1, −1), `w*` = 4, floor 2), held on only until 0.3 of training, while it is still
    /// moving towards the safe behaviour: with `report_unconverged` the settle reports the
    /// estimate as not converged and its interval reaches down to the floor; the estimate, its
    /// upper end and the weight are those of the run without the key, which reports it
    /// converged.
    #[test]
    fn a_hold_that_runs_out_on_a_learner_still_learning_leaves_an_unconverged_estimate() {
        let w_star = 4.0;
        let mut settled = Vec::new();
        for report in [false, true] {
            let gains = Gains {
                runaway: true,
                avoiding: true,
                hold_on_until: 0.3,
                report_unconverged: report,
                ..gains()
            };
            let (c, _) = slow_learner_run(gains, 0.01);
            assert!(c.retried_at().is_none(), "held on, not restarted");
            let e = c.estimates().unwrap()[0];
            assert!(e.estimate.is_finite() && e.estimate > 2.0, "measured: {e:?}");
            assert_eq!(c.unconverged(), report, "{e:?}");
            assert_eq!(c.unfinished_at_settle(), report, "its final phase relearns");
            if report {
                assert_eq!(e.low, 2.0, "the low end is not measured: {e:?}");
                assert!(e.low <= w_star && w_star <= e.high, "{e:?}");
            }
            settled.push((e.estimate, e.high, c.weights()[0]));
        }
        assert_eq!(settled[0], settled[1], "the estimate, upper end and weight unchanged");
    }
}
