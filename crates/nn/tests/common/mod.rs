//! Shared test helpers: seeded RNGs, random data, and an independent f64 reference MLP that
//! reads its weights through `Mlp::tensors` (so it also pins the checkpoint layout).

#![allow(dead_code)]

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_nn::{Activation, Mlp};

pub fn rng(seed: u64) -> ChaCha8Rng {
    ChaCha8Rng::seed_from_u64(seed)
}

/// Uniform values in [-scale, scale].
pub fn uniform(len: usize, scale: f32, rng: &mut impl Rng) -> Vec<f32> {
    (0..len).map(|_| rng.random_range(-scale..=scale)).collect()
}

/// A plain f64 MLP: weights[l] is `out × in` row-major, biases[l] is `out`.
#[derive(Clone, Debug)]
pub struct ReferenceMlp {
    pub sizes: Vec<usize>,
    pub activation: Activation,
    pub weights: Vec<Vec<f64>>,
    pub biases: Vec<Vec<f64>>,
}

impl ReferenceMlp {
    pub fn of(mlp: &Mlp) -> Self {
        let tensors = mlp.tensors();
        let layers = mlp.sizes().len() - 1;
        let mut weights = Vec::new();
        let mut biases = Vec::new();
        for l in 0..layers {
            let (name, shape, data) = &tensors[2 * l];
            assert_eq!(name, &format!("layers.{l}.weight"));
            assert_eq!(shape, &vec![mlp.sizes()[l + 1], mlp.sizes()[l]]);
            weights.push(data.iter().map(|v| *v as f64).collect());
            let (name, shape, data) = &tensors[2 * l + 1];
            assert_eq!(name, &format!("layers.{l}.bias"));
            assert_eq!(shape, &vec![mlp.sizes()[l + 1]]);
            biases.push(data.iter().map(|v| *v as f64).collect());
        }
        ReferenceMlp {
            sizes: mlp.sizes().to_vec(),
            activation: mlp.activation(),
            weights,
            biases,
        }
    }

    /// Number of parameters, counted in the flat layout of `Mlp::params`.
    pub fn num_params(&self) -> usize {
        self.weights.iter().chain(&self.biases).map(Vec::len).sum()
    }

    /// Mutable access to flat parameter `index` (same layout as `Mlp::params`).
    pub fn param_mut(&mut self, mut index: usize) -> &mut f64 {
        for l in 0..self.weights.len() {
            if index < self.weights[l].len() {
                return &mut self.weights[l][index];
            }
            index -= self.weights[l].len();
            if index < self.biases[l].len() {
                return &mut self.biases[l][index];
            }
            index -= self.biases[l].len();
        }
        panic!("parameter index out of range");
    }

    pub fn forward(&self, x: &[f32], batch: usize) -> Vec<f64> {
        let mut current: Vec<f64> = x.iter().map(|v| *v as f64).collect();
        let layers = self.weights.len();
        for l in 0..layers {
            let (fan_in, fan_out) = (self.sizes[l], self.sizes[l + 1]);
            let mut next = vec![0.0; batch * fan_out];
            for b in 0..batch {
                for o in 0..fan_out {
                    let mut sum = self.biases[l][o];
                    for i in 0..fan_in {
                        sum += self.weights[l][o * fan_in + i] * current[b * fan_in + i];
                    }
                    next[b * fan_out + o] = if l + 1 == layers {
                        sum
                    } else {
                        match self.activation {
                            Activation::Tanh => sum.tanh(),
                            Activation::Relu => sum.max(0.0),
                        }
                    };
                }
            }
            current = next;
        }
        current
    }

    /// Central-difference gradient of `loss(forward(x))` with respect to every parameter.
    pub fn numeric_gradient(
        &self,
        x: &[f32],
        batch: usize,
        step: f64,
        loss: impl Fn(&[f64]) -> f64,
    ) -> Vec<f64> {
        let mut probe = self.clone();
        (0..self.num_params())
            .map(|p| {
                let original = *probe.param_mut(p);
                *probe.param_mut(p) = original + step;
                let up = loss(&probe.forward(x, batch));
                *probe.param_mut(p) = original - step;
                let down = loss(&probe.forward(x, batch));
                *probe.param_mut(p) = original;
                (up - down) / (2.0 * step)
            })
            .collect()
    }
}

/// Asserts `analytic ≈ numeric` elementwise within `atol + rtol·|numeric|`, naming the worst index.
pub fn assert_close(what: &str, analytic: &[f32], numeric: &[f64], atol: f64, rtol: f64) {
    assert_eq!(analytic.len(), numeric.len(), "{what}: lengths differ");
    for (i, (a, n)) in analytic.iter().zip(numeric).enumerate() {
        let error = (*a as f64 - n).abs();
        assert!(
            error <= atol + rtol * n.abs(),
            "{what}[{i}]: analytic {a} vs numeric {n} (error {error})"
        );
    }
    // Guard against a vacuous check (everything zero).
    assert!(
        numeric.iter().any(|n| n.abs() > 1e-3),
        "{what}: gradient is all ~0"
    );
}
