//! Two measurements of one rate that agree: the narrower one (`lppo.mean_action_narrower`).
//!
//! At the settle the mean-action rate ([`super::mean_action`]) and the sampled one measure
//! the trade-off between the same snapshots of `S` and `G`. Where their intervals are
//! disjoint the exploration noise moved the sampled rate, and the mean action's stands.
//! Where they overlap, both are consistent with one rate, and without this key the sampled
//! one stands — right where it is the more precise (the sampled pools have several times the
//! episodes, and where the noise is the environment's, as on `lex-slip-hard`, their interval
//! is the narrower). But a sampled interval can be the wider by far: read off a few chosen
//! parts (two batches: a t-quantile of 12.7) with the noise of the samples on top, it is
//! [5.06, 15.46] on new-user `lex-boundary-hard` seed 1, where the mean action's, off the
//! same snapshots, is [6.40, 7.37]. Of two consistent measurements of one quantity the one
//! with the narrower interval is the better estimate; keeping the wider one because it has
//! the more episodes reads an interval's width the wrong way round. So where they overlap
//! and the mean-action interval is strictly narrower, the mean action's rate is used; where
//! it is as wide or wider, the sampled one stands as before.

use crate::lagrange::Estimate;

/// Whether the mean-action rate `mean` stands where its interval overlaps the sampled rate's
/// `[sampled_low, sampled_high]`: its interval is strictly the narrower (both finite).
pub(super) fn narrower_than_sampled(mean: &Estimate, sampled_low: f64, sampled_high: f64) -> bool {
    let width = mean.high - mean.low;
    let sampled_width = sampled_high - sampled_low;
    width.is_finite() && sampled_width.is_finite() && width < sampled_width
}

#[cfg(test)]
mod tests {
    use super::narrower_than_sampled;
    use crate::lagrange::{
        Evidence, LppoConfig, MeanActionReturns, Measurement, Multipliers, ThresholdReport,
    };
    use crate::lagrange::Estimate;

    #[test]
    fn only_a_strictly_narrower_finite_interval_stands() {
        let e = |low, high| Estimate { estimate: (low + high) / 2.0, low, high };
        assert!(narrower_than_sampled(&e(6.4, 7.4), 5.0, 15.5));
        assert!(!narrower_than_sampled(&e(4.8, 8.2), 7.0, 8.7), "wider: lex-slip-hard seed 0");
        assert!(!narrower_than_sampled(&e(9.6, 9.6), 9.6, 9.6), "as wide");
        assert!(!narrower_than_sampled(&e(6.4, 7.4), 5.0, f64::INFINITY));
    }

    /// Four episodes at `r`, the entries ±`spread` in turn (the mean exactly `r`).
    fn episodes(r: [f64; 2], spread: f64) -> Vec<Vec<f64>> {
        [spread, -spread, spread, -spread]
            .iter()
            .map(|d| vec![r[0] + d, r[1] - d])
            .collect()
    }

    /// The probe then the constrained policy (probe 0–19, hold 20–29, controller 30–69,
    /// settled from 70): sampled episodes at `g` then `s`, trading at 5, and mean-action ones
    /// at `gm` then `sm`, trading at 4.5, each rollout's four ±`spread` about them.
    fn run(key: bool, sampled_spread: f64, mean_spread: f64) -> ThresholdReport {
        let cfg = LppoConfig {
            mean_action_narrower: key,
            ..LppoConfig::default()
        };
        let (g, s) = ([-1.1, -1.0], [-0.3, -5.0]);
        let (gm, sm) = ([-1.0, -1.0], [-0.2, -4.6]);
        let mut mult = Multipliers::new(2, &cfg);
        for k in 0..71 {
            let (sampled, mean) = if k < 20 { (g, gm) } else { (s, sm) };
            let noisy = episodes(sampled, sampled_spread);
            let means = episodes(mean, mean_spread);
            let evidence = Evidence {
                episode_discounted_returns: noisy.clone(),
                episode_returns: noisy,
                mean_action_returns: Some(MeanActionReturns {
                    undiscounted: means.clone(),
                    discounted: means,
                }),
                ..Evidence::default()
            };
            mult.update(&evidence, k as f64 / 100.0, (k + 1) as f64 / 100.0);
        }
        mult.threshold_report().remove(0)
    }

    /// Sampled episodes trading at 5 with a wide interval (their spread 0.5), mean-action
    /// ones at 4.5 with a narrow one inside it (0.01): with the key the mean action's rate,
    /// its interval holding the sampled one's and the weight not below the sampled settle's;
    /// without it the sampled rate, the reason the overlap. Where the sampled interval is the
    /// narrower (the spreads the other way round), it stands with the key too.
    #[test]
    fn an_agreeing_mean_action_rate_with_the_narrower_interval_stands() {
        let without = run(false, 0.5, 0.01);
        assert!((without.threshold.estimate - 5.0).abs() < 0.05, "{without:?}");
        assert_eq!(without.measured_on, Some(Measurement::Sampled));
        let why = without.sampled_because.clone().unwrap();
        assert!(why.contains("overlaps the sampled one"), "{why}");
        let with = run(true, 0.5, 0.01);
        assert_eq!(with.measured_on, Some(Measurement::MeanAction), "{with:?}");
        assert!((with.threshold.estimate - 4.5).abs() < 0.05, "{with:?}");
        assert!(with.threshold.low <= without.threshold.low + 1e-9, "{with:?}");
        assert!(with.threshold.high >= without.threshold.high - 1e-9, "{with:?}");
        assert!(with.weight >= without.weight - 1e-9, "{with:?} against {without:?}");
        let precise = run(true, 0.01, 0.5);
        assert_eq!(precise.measured_on, Some(Measurement::Sampled), "{precise:?}");
        let why = precise.sampled_because.clone().unwrap();
        assert!(why.contains("overlaps the sampled one"), "{why}");
    }
}
