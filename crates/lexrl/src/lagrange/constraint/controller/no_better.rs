//! A held policy no better than the probe under its own weights is still learning
//! (`lppo.hold_while_no_better`): the hold's end treats it as a dominated one.
//!
//! A learner that has converged at the hold's weights `w_h` either took the probe's
//! behaviour `G` (then it is as fast as `G`, and gets the second restart) or scores better
//! than `G` under `w_h` — `G` is a policy it could be, so its optimum is at least as good.
//! One that is slower than `G` and scores no better under `w_h` is neither: it has not
//! finished learning, whether or not it is a little safer than `G`. The dominance test
//! (`lppo.hold_while_dominated`) asks for "no safer" beyond the slack `ε_j`, a fraction of
//! the spread of the policies seen; that spread includes the untrained ones, and where a
//! penalty is billed at the episode's end their long episodes discount it away
//! (`lex-boundary-late-hard`: the slack 0.046 against `lex-boundary-hard`'s 0.118), so a
//! held learner 0.09 safer than `G` and slower, as unfinished on both, counts as safer on
//! one and ends its hold with the schedule's tail of learning rate. This test needs no slack:
//! it compares the two policies under the weights the learner is trained at.

use super::super::measure::Snapshot;
use super::super::Gains;
use super::Controller;

impl Controller {
    /// Is the held policy `s` unfinished: dominated by the probe
    /// ([`Self::dominated_by_probe`]), or, with `lppo.hold_while_no_better`, slower than the
    /// probe and no better than it under the hold's weights ([`Self::no_better_than_probe`])?
    pub(super) fn held_unfinished(&self, s: &Snapshot, floor: &[f64], gains: Gains) -> bool {
        self.dominated_by_probe(s, gains) == Some(true)
            || (gains.hold_no_better && self.no_better_than_probe(s, floor, gains))
    }

    /// Is `s` slower than the probe `G` (beyond the error bars) and its return under the
    /// hold's weights (`start`, at least the floor; lowest priority 1) not above `G`'s by
    /// more than `z` standard errors of the difference? `false` before the probe has a
    /// snapshot.
    fn no_better_than_probe(&self, s: &Snapshot, floor: &[f64], gains: Gains) -> bool {
        let Some(g) = self.probe.snapshot() else {
            return false;
        };
        let k = self.log_weights.len();
        let slower = g.mean[k] - s.mean[k] > gains.z * s.se[k].hypot(g.se[k]);
        let weights: Vec<f64> = (0..k)
            .map(|j| self.start[j].max(floor[j]))
            .chain([1.0])
            .collect();
        let se = weights
            .iter()
            .enumerate()
            .map(|(j, w)| (w * s.se[j]).powi(2) + (w * g.se[j]).powi(2))
            .sum::<f64>()
            .sqrt();
        let gain = self.held_value(s, floor) - self.held_value(&g, floor);
        slower && gain <= gains.z * se
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::test_support::{episodes, gains};
    use super::super::tests::phase_with_retries;
    use super::super::Controller;
    use super::super::super::Gains;

    /// On the segment between the safe behaviour (0, −5) and the greedy one (−1, −1): a probe
    /// at the floor still getting faster, as unsafe throughout (so `hold_while_dominated`
    /// would hold a dominated learner on), and a held learner at the hold's end 0.1 safer
    /// than `G` — beyond the slack, 0.05 of the spread [−1, 0] — and slower: by 3.4 of task,
    /// no better than `G` under the hold's weights (20, 1) (−22.4 against −21), so held on
    /// with the key and not without; by 0.9, better under them (−19.9), so not held on
    /// either way.
    #[test]
    fn a_held_policy_no_better_than_the_probe_under_its_weights_is_held_on() {
        for (key, slow, held_on) in [(false, 3.0, false), (true, 3.0, true), (true, 0.5, false)] {
            let gains = Gains {
                hold_on_until: 230.0 / 300.0,
                hold_no_better: key,
                ..gains()
            };
            let mut c = Controller::new(&[2.0], &[20.0]);
            let floor = [2.0];
            for t in 0..62 {
                let (s, slower) = if t < 5 {
                    (0.0, 7.0)
                } else if t < 40 {
                    (-1.0, 2.0 * (1.0 - (t as f64 - 5.0) / 35.0))
                } else {
                    (-0.9, slow)
                };
                let scatter = ((t * 7919) % 13) as f64 / 13.0 - 0.5;
                let task = -5.0 - 4.0 * s - slower + 0.01 * scatter;
                let episodes = episodes(&[s, task], &[0.005, 0.005]);
                c.step(&episodes, phase_with_retries(t, 40.0), &floor, gains, t as f64 / 300.0);
            }
            assert_eq!(c.holding_on, held_on, "key {key}, slower by {slow}");
            assert!(c.retried_at().is_none(), "no restart");
        }
    }
}
