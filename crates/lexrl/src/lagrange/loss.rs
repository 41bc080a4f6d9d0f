//! The paper's rule (`signal = "loss"`): objective `j`'s signal is its clipped surrogate loss
//! `K_j`, and `λ_j ← max(λ_floor, λ_j + η_t (K_j − k̄_j − τ_t))`, `k̄_j` the mean of its last
//! `buffer_size` losses ([`super::signal_buffer`]; with `scale_free` the difference and `τ` are
//! in units of the buffer's standard deviation). Multipliers start at `lambda_init`.

use crate::lagrange::LppoConfig;

use super::signal_buffer::SignalBuffers;
use super::{Coefficients, Evidence, Moment, Rule, SavedMultipliers};

/// The loss rule: its signal buffers.
#[derive(Clone, Debug, PartialEq)]
pub struct Loss {
    buffers: SignalBuffers,
}

impl Rule for Loss {
    fn new(cfg: &LppoConfig, coefficients: &mut Coefficients) -> Self {
        Loss {
            buffers: SignalBuffers::new(cfg, coefficients.lambdas().len()),
        }
    }

    fn update(&mut self, c: &mut Coefficients, evidence: &Evidence, now: Moment) -> Vec<f64> {
        let signals = &evidence.surrogates;
        self.buffers.step(c, signals, |_, signal, buffer, lambda| {
            let step = (signal - buffer.mean) / buffer.scale - now.tau;
            lambda + now.eta * step
        });
        signals.to_vec()
    }

    fn save(&self, saved: &mut SavedMultipliers) {
        self.buffers.save(saved);
    }

    fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        self.buffers.restore(saved)
    }
}

#[cfg(test)]
mod tests {
    use crate::lagrange::signal_buffer::test_config;
    use crate::lagrange::LppoConfig;
    use crate::lagrange::{Evidence, Multipliers, Signal};

    fn loss_cfg() -> LppoConfig {
        test_config(Signal::Loss)
    }

    /// One update on surrogate loss `k` at `progress`.
    fn update(mult: &mut Multipliers, k: f64, progress: f64) {
        let evidence = Evidence {
            surrogates: vec![k],
            ..Evidence::default()
        };
        mult.update(&evidence, progress, progress);
    }

    #[test]
    fn warm_up_holds_until_buffer_half_full() {
        let cfg = loss_cfg();
        let mut mult = Multipliers::new(2, &cfg);
        update(&mut mult, 10.0, 0.0);
        assert_eq!(
            mult.lambdas(),
            &[0.0],
            "one value in a buffer of 4: still warming up"
        );
        update(&mut mult, 12.0, 0.0); // buffer [10, 12], mean 11, step 12 − 11 = 1
        assert!((mult.lambdas()[0] - 0.1).abs() < 1e-12);
    }

    #[test]
    fn multiplier_is_clamped_at_zero() {
        let cfg = loss_cfg();
        let mut mult = Multipliers::new(2, &cfg);
        for k in [10.0, 5.0, 1.0, 0.0] {
            update(&mut mult, k, 0.0);
        }
        assert_eq!(
            mult.lambdas(),
            &[0.0],
            "falling losses push λ below 0: clamped"
        );
    }

    #[test]
    fn tolerance_anneals_linearly_and_blocks_small_rises() {
        let cfg = LppoConfig {
            tau0: 2.0,
            tau_anneal_frac: 0.5,
            ..loss_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        let taus: Vec<f64> = [0.0, 0.25, 0.5, 0.9]
            .iter()
            .map(|&p| mult.clone().update(&Evidence::default(), p, p).tau)
            .collect();
        assert_eq!(taus, vec![2.0, 1.0, 0.0, 0.0]);
        update(&mut mult, 0.0, 0.0);
        update(&mut mult, 2.0, 0.0); // excess 1 < τ = 2 → no rise
        assert_eq!(mult.lambdas(), &[0.0]);
        update(&mut mult, 6.0, 0.5); // mean 8/3, excess 10/3, τ = 0
        assert!((mult.lambdas()[0] - 0.1 * (6.0 - 8.0 / 3.0)).abs() < 1e-12);
    }

    #[test]
    fn scale_free_step_is_in_buffer_std_units() {
        let cfg = LppoConfig {
            scale_free: true,
            ..loss_cfg()
        };
        let mut a = Multipliers::new(2, &cfg);
        let mut b = Multipliers::new(2, &cfg);
        for k in [1.0, 3.0, 2.0, 5.0] {
            update(&mut a, k, 0.0);
            update(&mut b, 1000.0 * k, 0.0);
        }
        assert!(a.lambdas()[0] > 0.0);
        assert!(
            (a.lambdas()[0] - b.lambdas()[0]).abs() < 1e-9,
            "same λ whatever the reward scale"
        );
    }
}
