//! The weight the constraint rule settles on, from the estimate `ŵ` and its interval.
//!
//! Two arguments set it, and the weight is the larger:
//!
//! * **the interval**: its upper end `ŵ_hi` covers the threshold `w*`, and `1 +
//!   settle_margin` times it leaves the learner a gap to find;
//! * **the learner's noise** (`lppo.noise_margin`): a learner whose actions scatter
//!   symmetrically about its mean, trained at weight `w` on a penalty that grows linearly past a
//!   limit (a speed limit fined per unit of excess), ends with its mean where the chance of a
//!   sample past the limit is `w*/w` — the task gained by a little more speed against the fine
//!   on the samples beyond it. Its mean is past the limit for every `w < 2·w*`, whatever the
//!   spread, and the policy the embedding hands on is judged on its mean; so the weight is at
//!   least `2·ŵ` ([`NOISE_FACTOR`]). Twice the point estimate, not the upper end: on a wide
//!   interval (`lex-delay-hard`'s `[2.0, 11.4]` about `ŵ` = `w*` = 7.29) twice the upper end
//!   would break the product's bound `w ≤ 3·max(w*, floor)`, which `2·ŵ` keeps wherever `ŵ`
//!   is within 50 % of `w*`.
//!
//! A weight on the floor (no trade-off seen) stays there.

use super::super::Gains;
use crate::lagrange::Estimate;

/// How many times the threshold a learner with symmetric exploration noise needs for its mean
/// to meet a constraint whose penalty is linear past a limit (the module doc).
pub(super) const NOISE_FACTOR: f64 = 2.0;

/// The settled weight of one objective: its floor where the estimate is not above it, else the
/// larger of `(1 + settle_margin)·ŵ_hi` and, with `gains.noise_margin`, `2·ŵ`.
pub(super) fn settled_weight(e: &Estimate, floor: f64, gains: Gains) -> f64 {
    if !e.estimate.is_finite() || e.estimate <= floor {
        return floor;
    }
    let high = if e.high.is_finite() {
        e.high
    } else {
        e.estimate
    };
    let interval = high * (1.0 + gains.settle_margin);
    let noise = if gains.noise_margin {
        NOISE_FACTOR * e.estimate
    } else {
        0.0
    };
    interval.max(noise).max(floor)
}

#[cfg(test)]
mod tests {
    use super::super::super::test_support::gains;
    use super::*;

    fn estimate(estimate: f64, low: f64, high: f64) -> Estimate {
        Estimate {
            estimate,
            low,
            high,
        }
    }

    /// A tight interval about `ŵ` = 8 (`lex-boundary-hard` at the example's settings): 1.5
    /// times the upper end is 12.15, below the 16 the noise law asks; a wide one (`[2, 11.4]`
    /// about 7.29) already gives more than `2·ŵ`, and keeps its weight.
    #[test]
    fn the_weight_is_the_larger_of_the_interval_and_the_noise_arguments() {
        let with = Gains {
            noise_margin: true,
            ..gains()
        };
        let tight = estimate(8.0, 7.9, 8.1);
        assert!((settled_weight(&tight, 2.0, gains()) - 12.15).abs() < 1e-9);
        assert!((settled_weight(&tight, 2.0, with) - 16.0).abs() < 1e-9);
        let wide = estimate(7.289, 2.0, 11.368);
        let w = settled_weight(&wide, 2.0, with);
        assert!((w - 1.5 * 11.368).abs() < 1e-9, "{w}");
        assert!(w <= 3.0 * 7.289, "within the product's bound: {w}");
        // On the floor, or no trade-off seen: the floor.
        assert_eq!(settled_weight(&estimate(1.5, 1.0, 2.5), 2.0, with), 2.0);
        let none = estimate(f64::NAN, f64::NAN, f64::NAN);
        assert_eq!(settled_weight(&none, 2.0, with), 2.0);
    }

    /// The law the factor 2 rests on, computed: for a Gaussian learner of spread `σ` on
    /// reward `s − w·k·(s − v)⁺` (threshold `w* = 1/k`), the mean that maximises its expected
    /// objective is past the limit `v` below `2·w*` and short of it above, for any `σ`.
    #[test]
    fn a_gaussian_learners_best_mean_meets_a_linear_limit_only_from_twice_the_threshold() {
        let (v, k) = (0.6, 0.13);
        let w_star = 1.0 / k;
        for sigma in [0.05, 0.16, 0.3] {
            for (factor, past) in [(1.2, true), (1.5, true), (1.84, true), (2.2, false), (3.0, false)] {
                let mean = best_mean(v, k, factor * w_star, sigma);
                assert_eq!(mean > v, past, "σ {sigma}, w = {factor} w*: best mean {mean}");
            }
            let at_two = best_mean(v, k, 2.0 * w_star, sigma);
            assert!((at_two - v).abs() < 0.01 * sigma, "σ {sigma}: {at_two}");
        }
    }

    /// The mean on a fine grid about the limit that maximises `E[s] − w·k·E[(s − v)⁺]` for
    /// `s ~ N(mean, σ²)`, the expectation by the midpoint rule over ±8 σ.
    fn best_mean(v: f64, k: f64, w: f64, sigma: f64) -> f64 {
        let objective = |mean: f64| {
            let n = 4000;
            let h = 16.0 * sigma / n as f64;
            let penalty: f64 = (0..n)
                .map(|i| {
                    let s = mean - 8.0 * sigma + (i as f64 + 0.5) * h;
                    let z = (s - mean) / sigma;
                    let density = (-0.5 * z * z).exp() / (sigma * (2.0 * std::f64::consts::PI).sqrt());
                    (s - v).max(0.0) * density * h
                })
                .sum();
            mean - w * k * penalty
        };
        (-400..=400)
            .map(|i| v + i as f64 * sigma / 200.0)
            .max_by(|a, b| objective(*a).total_cmp(&objective(*b)))
            .unwrap()
    }
}
