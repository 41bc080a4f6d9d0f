//! The alignment rule (`signal = "alignment"`): under compatible function approximation the
//! natural gradients of objectives `j` and `k` have Fisher inner product `E[A_j A_k]`, so the
//! combined step does not lower objective `j` at first order when
//! `c_j E[A_j²] + Σ_{k>j} c_k E[A_j A_k] ≥ 0`. Each `λ_j` moves a fraction `η` of the way to the
//! weight `(1 + margin)·max(0, −Σ_{k>j} w_k E[A_j A_k] / E[A_j²])` (never below the floor; lower
//! objectives at their target weights, worked from the bottom up), from the whole batch's raw
//! GAE advantages; there is no information when `E[A_j²] = 0`. The multipliers hold at
//! `lambda_init` for the first `explore_frac`.
//!
//! This is a *local* trade-off rate: it cannot see a route change that no single-step
//! deviation reveals.

use crate::lagrange::LppoConfig;

use super::{Coefficients, Evidence, Moment, Rule};

/// The alignment rule: its settings (it keeps no state beyond the multipliers).
#[derive(Clone, Debug, PartialEq)]
pub struct Alignment {
    margin: f64,
    explore_frac: f64,
}

impl Alignment {
    /// Per objective `j`, the smallest weight `c_j` (relative to the lowest priority) for
    /// which `c_j E[A_j²] + Σ_{k>j} c_k E[A_j A_k] ≥ 0`, lower objectives at their target
    /// weights; NaN when `E[A_j²]` is zero (no information).
    fn thresholds(&self, c: &Coefficients, moments: &[Vec<f64>]) -> Vec<f64> {
        let m = c.objectives();
        let mut out = vec![f64::NAN; m - 1];
        if moments.len() != m || moments.iter().any(|row| row.len() != m) {
            return out;
        }
        let floor = c.floor();
        let mut weights = vec![0.0; m];
        weights[m - 1] = 1.0;
        for j in (0..m - 1).rev() {
            let own = moments[j][j];
            let cross: f64 = (j + 1..m).map(|k| weights[k] * moments[j][k]).sum();
            let scale = moments
                .iter()
                .map(|r| r.iter().map(|x| x.abs()).fold(0.0, f64::max))
                .fold(0.0, f64::max);
            if own > 1e-12 * scale.max(1e-30) && own.is_finite() && cross.is_finite() {
                out[j] = (-cross / own).max(0.0);
            }
            let w = if out[j].is_finite() { out[j] } else { 0.0 };
            weights[j] = (w * (1.0 + self.margin)).max(floor[j]);
        }
        out
    }
}

impl Rule for Alignment {
    fn new(cfg: &LppoConfig, _coefficients: &mut Coefficients) -> Self {
        Alignment {
            margin: cfg.margin,
            explore_frac: cfg.explore_frac,
        }
    }

    fn update(&mut self, c: &mut Coefficients, evidence: &Evidence, now: Moment) -> Vec<f64> {
        let required = self.thresholds(c, &evidence.advantage_moments);
        if now.progress >= self.explore_frac {
            c.track(now.eta, self.margin, &required);
        }
        required
    }
}

#[cfg(test)]
mod tests {
    use crate::lagrange::LppoConfig;
    use crate::lagrange::{Evidence, Multipliers, Signal};

    #[test]
    fn alignment_requires_the_weight_that_cancels_the_cross_moment() {
        let cfg = LppoConfig {
            signal: Signal::Alignment,
            scale_free: false,
            eta: 1.0,
            explore_frac: 0.0,
            ..LppoConfig::default()
        };
        let mut mult = Multipliers::new(2, &cfg);
        // E[A_s²] = 0.01, E[A_s A_t] = −0.05: c_s ≥ 5, target 1.2 · 5 = 6.
        let evidence = Evidence {
            advantage_moments: vec![vec![0.01, -0.05], vec![-0.05, 1.0]],
            ..Evidence::default()
        };
        let step = mult.update(&evidence, 0.5, 0.51);
        assert!((step.signals[0] - 5.0).abs() < 1e-9, "{:?}", step.signals);
        assert!((mult.coefficients()[0] - 6.0).abs() < 1e-9);
        // No safety advantage at all: no information, λ stays.
        let evidence = Evidence {
            advantage_moments: vec![vec![0.0, 0.0], vec![0.0, 1.0]],
            ..Evidence::default()
        };
        mult.update(&evidence, 0.5, 0.51);
        assert!((mult.coefficients()[0] - 6.0).abs() < 1e-9);
        assert!(
            mult.threshold_estimates().is_none(),
            "the frontier rule's alone"
        );
    }
}
