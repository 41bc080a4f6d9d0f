//! The search of Approximate Embedding ([`crate::approx`]): a k-ary search for the smallest
//! passing weight over a bracket `[lo, hi]`, in log space.
//!
//! Each round probes `parallel` weights at once, spaced evenly in log space inside the bracket
//! (so `k = parallel + 1` equal parts); their verdicts shrink the bracket to the part between
//! the lowest passing probe and the probe (or bound) below it — the highest failing probe when
//! passing is monotone in the weight. With `parallel = 1` this is the bisection: one probe at
//! `√(lo·hi)`, a pass lowers `hi` to it, a failure raises `lo`. Every round divides the
//! bracket's log width by `k`, so `rounds` is the fewest rounds whose bracket is no wider than
//! bisection's after `probes` probes ([`rounds_for`]). The search never decides an answer: the
//! caller's is the smallest probed weight that passed.

/// The bracket a round probes inside.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Bracket {
    pub lo: f64,
    pub hi: f64,
}

impl Bracket {
    /// `parallel` weights spaced evenly in log space strictly inside the bracket, ascending;
    /// the middle one of an even split is `√(lo·hi)`, exactly as the bisection computes it.
    pub fn probes(&self, parallel: usize) -> Vec<f64> {
        let k = parallel + 1;
        let (a, b) = (self.lo.ln(), self.hi.ln());
        (1..k)
            .map(|i| {
                if 2 * i == k {
                    (self.lo * self.hi).sqrt()
                } else {
                    ((a * (k - i) as f64 + b * i as f64) / k as f64).exp()
                }
            })
            .collect()
    }

    /// The bracket after a round: `verdicts` are the round's probes (ascending, as
    /// [`Self::probes`] gave them) with whether each passed. The new upper bound is the lowest
    /// passing probe (none passed: `hi` stays), the new lower bound the probe just below it
    /// (or `lo`), which failed: the part where the smallest passing weight is still unknown.
    pub fn narrowed(&self, verdicts: &[(f64, bool)]) -> Bracket {
        let first_pass = verdicts.iter().position(|&(_, passed)| passed);
        let below = |i: usize| if i == 0 { self.lo } else { verdicts[i - 1].0 };
        match first_pass {
            Some(i) => Bracket {
                lo: below(i),
                hi: verdicts[i].0,
            },
            None => Bracket {
                lo: below(verdicts.len()),
                hi: self.hi,
            },
        }
    }

    /// `ln(hi / lo)`: the width the rounds divide.
    pub fn log_width(&self) -> f64 {
        (self.hi / self.lo).ln()
    }
}

/// The fewest rounds of `parallel` probes each whose bracket is no wider than the bisection's
/// after `probes` probes: the smallest `r` with `(parallel + 1)^r ≥ 2^probes` (`probes` for
/// the bisection itself).
pub fn rounds_for(probes: usize, parallel: usize) -> usize {
    let k = (parallel + 1) as u128;
    let target = 2u128.saturating_pow(probes as u32);
    let (mut rounds, mut parts) = (0, 1u128);
    while parts < target {
        parts = parts.saturating_mul(k);
        rounds += 1;
    }
    rounds
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Today's bisection as it was written: `probes` probes at `√(lo·hi)`, the answer the
    /// smallest that passed, and the final bracket.
    fn bisection(
        mut lo: f64,
        mut hi: f64,
        probes: usize,
        pass: impl Fn(f64) -> bool,
    ) -> (Vec<f64>, Bracket) {
        let mut tried = Vec::new();
        for _ in 0..probes {
            let w = (lo * hi).sqrt();
            tried.push(w);
            if pass(w) {
                hi = w;
            } else {
                lo = w;
            }
        }
        (tried, Bracket { lo, hi })
    }

    /// The k-ary search: each round's weights, and the final bracket.
    fn search(
        start: Bracket,
        probes: usize,
        parallel: usize,
        pass: impl Fn(f64) -> bool,
    ) -> (Vec<Vec<f64>>, Bracket) {
        let mut bracket = start;
        let mut rounds = Vec::new();
        for _ in 0..rounds_for(probes, parallel) {
            let weights = bracket.probes(parallel);
            let verdicts: Vec<(f64, bool)> = weights.iter().map(|&w| (w, pass(w))).collect();
            bracket = bracket.narrowed(&verdicts);
            rounds.push(weights);
        }
        (rounds, bracket)
    }

    fn smallest_pass(weights: impl IntoIterator<Item = f64>, pass: impl Fn(f64) -> bool) -> f64 {
        weights
            .into_iter()
            .filter(|&w| pass(w))
            .fold(f64::INFINITY, f64::min)
    }

    #[test]
    fn one_probe_per_round_is_todays_bisection_weight_for_weight() {
        for threshold in [0.13, 0.9, 3.7, 42.0, 99.0, 1000.0] {
            let pass = |w: f64| w >= threshold;
            let (old, old_bracket) = bisection(0.1, 100.0, 6, pass);
            let (rounds, bracket) = search(Bracket { lo: 0.1, hi: 100.0 }, 6, 1, pass);
            let new: Vec<f64> = rounds.into_iter().flatten().collect();
            // Bit for bit: the same probe directories, the same trainings.
            assert_eq!(new, old, "threshold {threshold}");
            assert_eq!(bracket, old_bracket);
        }
    }

    #[test]
    fn a_four_way_search_brackets_the_threshold_as_tightly_in_half_the_rounds() {
        let start = Bracket { lo: 0.1, hi: 100.0 };
        assert_eq!(rounds_for(6, 1), 6);
        assert_eq!(rounds_for(6, 3), 3, "4^3 = 2^6");
        for threshold in [0.13, 0.9, 3.7, 42.0, 99.0] {
            let pass = |w: f64| w >= threshold;
            let (old, old_bracket) = bisection(0.1, 100.0, 6, pass);
            let (rounds, bracket) = search(start, 6, 3, pass);
            assert_eq!(rounds.len(), 3);
            assert!(rounds.iter().all(|r| r.len() == 3));
            // Same width: 1/64 of the start's in log space.
            let expected = start.log_width() / 64.0;
            assert!((bracket.log_width() - expected).abs() < 1e-9);
            assert!((old_bracket.log_width() - expected).abs() < 1e-9);
            // The threshold is inside it: lo failed (or is the start), hi passed.
            assert!(
                bracket.lo < threshold && threshold <= bracket.hi,
                "{bracket:?}"
            );
            // The answers are the smallest probed weights that passed: both the upper bound
            // of a bracket of the same width around the threshold — or, when no probe passed
            // (threshold 99), none, the bracket's top the untested start.
            for (ans, b) in [
                (smallest_pass(rounds.into_iter().flatten(), pass), bracket),
                (smallest_pass(old, pass), old_bracket),
            ] {
                if ans.is_finite() {
                    assert_eq!(ans, b.hi);
                } else {
                    assert_eq!((threshold, b.hi), (99.0, start.hi));
                }
            }
        }
    }

    #[test]
    fn more_probes_per_round_need_fewer_rounds_for_a_bracket_as_narrow() {
        let start = Bracket { lo: 0.1, hi: 100.0 };
        let pass = |w: f64| w >= 2.5;
        let (_, bisected) = bisection(0.1, 100.0, 6, pass);
        let mut last_rounds = usize::MAX;
        for parallel in [1, 2, 3, 7, 15, 63] {
            let (rounds, bracket) = search(start, 6, parallel, pass);
            assert!(rounds.len() <= last_rounds);
            last_rounds = rounds.len();
            assert!(
                bracket.log_width() <= bisected.log_width() * (1.0 + 1e-12),
                "parallel {parallel}: {bracket:?} wider than {bisected:?}"
            );
            assert!(bracket.lo < 2.5 && 2.5 <= bracket.hi);
        }
        assert_eq!(last_rounds, 1, "64 parts at once: one round");
        assert_eq!(rounds_for(6, 2), 4, "3^3 = 27 < 64 ≤ 81 = 3^4");
        assert_eq!(rounds_for(0, 3), 0);
    }

    #[test]
    fn a_round_that_passes_out_of_order_keeps_the_part_below_the_lowest_pass() {
        let b = Bracket { lo: 1.0, hi: 16.0 };
        let w = b.probes(3);
        assert!((w[0] - 2.0).abs() < 1e-12 && w[1] == 4.0 && (w[2] - 8.0).abs() < 1e-12);
        // 2 fails, 4 passes, 8 fails (noise): the smallest passing weight is in [2, 4].
        let n = b.narrowed(&[(w[0], false), (w[1], true), (w[2], false)]);
        assert_eq!((n.lo, n.hi), (w[0], w[1]));
        // Nothing passes: the top part. Everything passes: the bottom part.
        let none = b.narrowed(&[(w[0], false), (w[1], false), (w[2], false)]);
        assert_eq!((none.lo, none.hi), (w[2], 16.0));
        let all = b.narrowed(&[(w[0], true), (w[1], true), (w[2], true)]);
        assert_eq!((all.lo, all.hi), (1.0, w[0]));
    }
}
