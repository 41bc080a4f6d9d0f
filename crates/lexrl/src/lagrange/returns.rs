//! The return rule (`signal = "return"`), *safety first, then relax*: multipliers start high
//! (`lambda_init`), so the policy first learns the highest-priority objectives; objective `j`'s
//! signal is its recent mean episode return, compared with the best recent mean seen so far.
//! While it is within `τ` of its best, `λ_j` shrinks by a factor `(1 − η)`; when it falls
//! further below, `λ_j` grows in proportion to the shortfall:
//! `λ_j ← max(λ_floor, λ_j + η_t (λ_j + 1) · clamp(shortfall − τ_t, −1, 4))`, the shortfall in
//! units of the signal buffer's standard deviation with `scale_free`
//! ([`super::signal_buffer`], the loss rule's buffers).

use crate::lagrange::LppoConfig;

use super::signal_buffer::SignalBuffers;
use super::{Coefficients, Evidence, Moment, Rule, SavedMultipliers};

/// The return rule: its signal buffers (of the negated mean returns) and each multiplier's
/// best (smallest) signal so far.
#[derive(Clone, Debug, PartialEq)]
pub struct Return {
    buffers: SignalBuffers,
    best: Vec<Option<f64>>,
}

impl Rule for Return {
    fn new(cfg: &LppoConfig, coefficients: &mut Coefficients) -> Self {
        let k = coefficients.lambdas().len();
        Return {
            buffers: SignalBuffers::new(cfg, k),
            best: vec![None; k],
        }
    }

    fn update(&mut self, c: &mut Coefficients, evidence: &Evidence, now: Moment) -> Vec<f64> {
        // The signal is "how bad objective j is doing": the negated recent mean return.
        let signals: Vec<f64> = evidence.mean_returns.iter().map(|r| -r).collect();
        let best_seen = &mut self.best;
        self.buffers.step(c, &signals, |j, signal, buffer, lambda| {
            // The best is the smallest signal seen so far.
            let best = best_seen[j].map_or(signal, |b: f64| b.min(signal));
            best_seen[j] = Some(best);
            let shortfall = (signal - best) / buffer.scale;
            let step = (shortfall - now.tau).clamp(-1.0, 4.0);
            lambda + now.eta * (lambda + 1.0) * step
        });
        signals
    }

    fn save(&self, saved: &mut SavedMultipliers) {
        self.buffers.save(saved);
        saved.best = self.best.clone();
    }

    fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        if saved.best.len() != self.best.len() {
            return Err(format!(
                "the checkpoint has {} best returns; this run has {} multipliers",
                saved.best.len(),
                self.best.len()
            ));
        }
        self.buffers.restore(saved)?;
        self.best = saved.best.clone();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use crate::lagrange::signal_buffer::test_config;
    use crate::lagrange::LppoConfig;
    use crate::lagrange::{Evidence, Multipliers, Signal};

    fn return_cfg() -> LppoConfig {
        test_config(Signal::Return)
    }

    /// One update on a recent mean return `r` (NaN: none yet).
    fn update(mult: &mut Multipliers, r: f64) {
        let evidence = Evidence {
            mean_returns: vec![r],
            ..Evidence::default()
        };
        mult.update(&evidence, 0.0, 0.0);
    }

    #[test]
    fn return_signal_rises_while_below_best_and_ignores_missing_values() {
        let cfg = return_cfg();
        let mut mult = Multipliers::new(2, &cfg);
        update(&mut mult, 5.0);
        update(&mut mult, f64::NAN);
        update(&mut mult, 5.0);
        assert_eq!(mult.lambdas(), &[0.0], "at its best: no rise");
        update(&mut mult, 3.0);
        assert!(
            (mult.lambdas()[0] - 0.1 * 2.0).abs() < 1e-12,
            "2 below its best"
        );
    }

    #[test]
    fn return_signal_relaxes_a_high_multiplier_while_the_objective_holds() {
        let cfg = LppoConfig {
            lambda_init: 10.0,
            tau0: 1.0,
            tau_final: 1.0,
            ..return_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        update(&mut mult, 5.0); // warm-up
        update(&mut mult, 5.0); // at its best: step −τ = −1 → λ·(1 − η) − η
        assert!(
            (mult.lambdas()[0] - (10.0 - 0.1 * 11.0)).abs() < 1e-12,
            "{:?}",
            mult.lambdas()
        );
        update(&mut mult, 1.0); // 4 below its best: step clamp(4 − 1) = 3
        assert!(
            (mult.lambdas()[0] - (8.9 + 0.1 * 9.9 * 3.0)).abs() < 1e-12,
            "{:?}",
            mult.lambdas()
        );
    }
}
