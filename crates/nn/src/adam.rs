//! The Adam optimiser (Kingma & Ba 2015) with bias correction, in PyTorch's formulation:
//! `m ← β₁m + (1−β₁)g`, `v ← β₂v + (1−β₂)g²`,
//! `p ← p − lr · (m / (1−β₁ᵗ)) / (√v / √(1−β₂ᵗ) + ε)`.
//! Defaults follow PPO practice: β₁ 0.9, β₂ 0.999, ε 1e-5.

use serde::{Deserialize, Serialize};

use crate::error::NnError;
use crate::kernels::{adam_update, AdamCoefficients};
use crate::mlp::fetch;
use crate::TensorMap;

/// Step counts are stored in checkpoints as two f32 "digits" base 2²⁴, both exact in f32.
const STEP_DIGIT: u64 = 1 << 24;

/// Adam state for one flat parameter buffer: first and second moments and the step count.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Adam {
    /// Exponential decay of the first moment.
    pub beta1: f32,
    /// Exponential decay of the second moment.
    pub beta2: f32,
    /// Added to the denominator for numerical stability.
    pub eps: f32,
    first_moment: Vec<f32>,
    second_moment: Vec<f32>,
    steps: u64,
}

impl Adam {
    /// Fresh state for `num_params` parameters (β₁ 0.9, β₂ 0.999, ε 1e-5).
    pub fn new(num_params: usize) -> Adam {
        Adam {
            beta1: 0.9,
            beta2: 0.999,
            eps: 1e-5,
            first_moment: vec![0.0; num_params],
            second_moment: vec![0.0; num_params],
            steps: 0,
        }
    }

    /// Number of parameters this state is for.
    pub fn num_params(&self) -> usize {
        self.first_moment.len()
    }

    /// Number of steps taken so far.
    pub fn steps(&self) -> u64 {
        self.steps
    }

    /// One bias-corrected Adam step with learning rate `lr`. Panics if the lengths of
    /// `params` or `grads` differ from [`Adam::num_params`].
    pub fn step(&mut self, params: &mut [f32], grads: &[f32], lr: f32) {
        assert_eq!(params.len(), self.num_params(), "Adam::step: params length");
        assert_eq!(grads.len(), self.num_params(), "Adam::step: grads length");
        self.steps += 1;
        let t = self.steps as f64;
        let correction1 = 1.0 - (self.beta1 as f64).powf(t);
        let correction2 = 1.0 - (self.beta2 as f64).powf(t);
        let coefficients = AdamCoefficients {
            beta1: self.beta1,
            beta2: self.beta2,
            eps: self.eps,
            step_size: (lr as f64 / correction1) as f32,
            inv_sqrt_correction2: (1.0 / correction2.sqrt()) as f32,
        };
        adam_update(
            params,
            grads,
            &mut self.first_moment,
            &mut self.second_moment,
            &coefficients,
        );
    }

    /// The state as named tensors: `{prefix}m`, `{prefix}v` (`[num_params]`) and `{prefix}step`
    /// (`[2]`: the step count as `low + high·2²⁴`, so it is exact in f32).
    pub fn tensors(&self, prefix: &str) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let n = self.num_params();
        let step = vec![
            (self.steps % STEP_DIGIT) as f32,
            (self.steps / STEP_DIGIT) as f32,
        ];
        vec![
            (format!("{prefix}m"), vec![n], self.first_moment.clone()),
            (format!("{prefix}v"), vec![n], self.second_moment.clone()),
            (format!("{prefix}step"), vec![2], step),
        ]
    }

    /// Restores the state written by [`Adam::tensors`] with the same `prefix`. The moment
    /// tensors must have this optimiser's parameter count. On error the state is unchanged.
    pub fn load(&mut self, tensors: &TensorMap, prefix: &str) -> Result<(), NnError> {
        let n = self.num_params();
        let first = fetch(tensors, &format!("{prefix}m"), &[n])?;
        let second = fetch(tensors, &format!("{prefix}v"), &[n])?;
        let step_name = format!("{prefix}step");
        let step = fetch(tensors, &step_name, &[2])?;
        let digit_ok = |d: f32| d >= 0.0 && d.fract() == 0.0 && (d as u64) < STEP_DIGIT;
        if !digit_ok(step[0]) || !digit_ok(step[1]) {
            return Err(NnError::InvalidValue {
                name: step_name,
                reason: format!("step digits {:?} are not whole numbers in [0, 2^24)", step),
            });
        }
        self.first_moment.copy_from_slice(first);
        self.second_moment.copy_from_slice(second);
        self.steps = step[0] as u64 + step[1] as u64 * STEP_DIGIT;
        Ok(())
    }
}
