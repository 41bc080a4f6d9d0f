//! The signal buffers of the loss and return rules: each multiplier keeps its last
//! `buffer_size` signals and does not move until its buffer is half full. With `scale_free`, a
//! step is measured in units of the buffer's standard deviation (floored at 1 % of its mean
//! magnitude and at 1e-8), so one setting fits rewards near 1 and a −2000 crash penalty alike.

use std::collections::VecDeque;

use crate::lagrange::LppoConfig;

use super::{Coefficients, SavedMultipliers};

/// One buffer per multiplier, with `buffer_size` and `scale_free` of `[lppo]`.
#[derive(Clone, Debug, PartialEq)]
pub struct SignalBuffers {
    size: usize,
    scale_free: bool,
    buffers: Vec<VecDeque<f64>>,
}

/// A full-enough buffer's mean and the unit its steps are measured in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct BufferStats {
    pub mean: f64,
    pub scale: f64,
}

impl SignalBuffers {
    /// Empty buffers for `multipliers` multipliers.
    pub fn new(cfg: &LppoConfig, multipliers: usize) -> Self {
        SignalBuffers {
            size: cfg.buffer_size,
            scale_free: cfg.scale_free,
            buffers: vec![VecDeque::new(); multipliers],
        }
    }

    /// Adds `signal` to multiplier `j`'s buffer (dropping the oldest beyond `buffer_size`);
    /// `None` while the buffer is less than half full (warm-up).
    pub fn push(&mut self, j: usize, signal: f64) -> Option<BufferStats> {
        let buf = &mut self.buffers[j];
        buf.push_back(signal);
        if buf.len() > self.size {
            buf.pop_front();
        }
        if buf.len() * 2 < self.size {
            return None;
        }
        let mean = buf.iter().sum::<f64>() / buf.len() as f64;
        let var = buf.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / buf.len() as f64;
        let scale = if self.scale_free {
            let magnitude = buf.iter().map(|x| x.abs()).sum::<f64>() / buf.len() as f64;
            var.sqrt().max(0.01 * magnitude).max(1e-8)
        } else {
            1.0
        };
        Some(BufferStats { mean, scale })
    }

    /// One update of every multiplier from its signal: a non-finite signal is skipped, a
    /// buffer still warming up holds its multiplier, and otherwise
    /// `λ_j ← max(λ_floor, rule(j, signal, buffer stats, λ_j))`.
    pub fn step(
        &mut self,
        c: &mut Coefficients,
        signals: &[f64],
        mut rule: impl FnMut(usize, f64, BufferStats, f64) -> f64,
    ) {
        for (j, &signal) in signals.iter().enumerate().take(c.lambdas().len()) {
            if !signal.is_finite() {
                continue;
            }
            let Some(buffer) = self.push(j, signal) else {
                continue; // warm-up
            };
            let lowest = c.lambda_min(j);
            let lambda = rule(j, signal, buffer, c.lambda(j));
            c.set_lambda(j, lambda.max(lowest));
        }
    }

    pub fn save(&self, saved: &mut SavedMultipliers) {
        saved.buffers = self.buffers.clone();
    }

    pub fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        if saved.buffers.len() != self.buffers.len() {
            return Err(format!(
                "the checkpoint has {} signal buffers; this run has {} multipliers",
                saved.buffers.len(),
                self.buffers.len()
            ));
        }
        self.buffers = saved.buffers.clone();
        Ok(())
    }
}

/// The settings the tests of the two buffered rules (loss and return) start from: `signal`
/// with a 4-entry buffer, raw units, `η = 0.1`, no tolerance and multipliers starting at 0.
#[cfg(test)]
pub(super) fn test_config(signal: super::Signal) -> LppoConfig {
    LppoConfig {
        signal,
        scale_free: false,
        eta: 0.1,
        buffer_size: 4,
        tau0: 0.0,
        tau_final: 0.0,
        lambda_init: 0.0,
        ..LppoConfig::default()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_buffer_answers_once_half_full_and_keeps_its_last_values() {
        let cfg = LppoConfig {
            buffer_size: 4,
            scale_free: false,
            ..LppoConfig::default()
        };
        let mut b = SignalBuffers::new(&cfg, 1);
        assert_eq!(b.push(0, 10.0), None, "one value in a buffer of 4");
        let s = b.push(0, 12.0).unwrap();
        assert_eq!((s.mean, s.scale), (11.0, 1.0));
        for x in [0.0, 0.0, 0.0] {
            b.push(0, x);
        }
        assert_eq!(
            b.push(0, 4.0).unwrap().mean,
            1.0,
            "the last four: 0, 0, 0, 4"
        );
    }
}
