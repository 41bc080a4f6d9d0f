//! Running mean and variance of vectors, for observation (or return) normalisation, as
//! Stable-Baselines3's `RunningMeanStd`: f64 statistics, batch updates combined with the
//! parallel Welford formula (Chan et al.), an initial pseudo-count of 1e-4 at mean 0, variance 1.

use serde::{Deserialize, Serialize};

use crate::error::NnError;
use crate::mlp::fetch;
use crate::TensorMap;

/// Added to the variance before the square root in [`RunningNorm::normalize`].
const VARIANCE_EPS: f64 = 1e-8;

/// Per-dimension running mean/variance with clipping of normalised values to `±clip`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct RunningNorm {
    mean: Vec<f64>,
    var: Vec<f64>,
    count: f64,
    clip: f32,
}

impl RunningNorm {
    /// Statistics for `dim`-dimensional vectors (mean 0, variance 1, count 1e-4), clipping
    /// normalised values to `±clip`.
    pub fn new(dim: usize, clip: f32) -> Self {
        RunningNorm {
            mean: vec![0.0; dim],
            var: vec![1.0; dim],
            count: 1e-4,
            clip,
        }
    }

    /// Vector width.
    pub fn dim(&self) -> usize {
        self.mean.len()
    }

    /// Current per-dimension mean.
    pub fn mean(&self) -> &[f64] {
        &self.mean
    }

    /// Current per-dimension (population) variance.
    pub fn var(&self) -> &[f64] {
        &self.var
    }

    /// Number of rows seen, plus the initial 1e-4.
    pub fn count(&self) -> f64 {
        self.count
    }

    /// The clipping bound.
    pub fn clip(&self) -> f32 {
        self.clip
    }

    /// Folds in `rows` row-major rows of `x` (`rows × dim`). Empty batches are ignored.
    pub fn update(&mut self, x: &[f32], rows: usize) {
        let dim = self.dim();
        assert_eq!(
            x.len(),
            rows * dim,
            "RunningNorm::update: x is not rows {rows} × dim {dim}"
        );
        if rows == 0 {
            return;
        }
        let batch_count = rows as f64;
        let total = self.count + batch_count;
        for i in 0..dim {
            // Two-pass mean and variance of the batch in this dimension.
            let batch_mean = x
                .iter()
                .skip(i)
                .step_by(dim)
                .map(|v| *v as f64)
                .sum::<f64>()
                / batch_count;
            let batch_var = x
                .iter()
                .skip(i)
                .step_by(dim)
                .map(|v| (*v as f64 - batch_mean).powi(2))
                .sum::<f64>()
                / batch_count;
            let delta = batch_mean - self.mean[i];
            let m2 = self.var[i] * self.count
                + batch_var * batch_count
                + delta * delta * self.count * batch_count / total;
            self.mean[i] += delta * batch_count / total;
            self.var[i] = m2 / total;
        }
        self.count = total;
    }

    /// Writes `(x − mean) / √(var + 1e-8)`, clipped to `±clip`, for any number of rows.
    pub fn normalize(&self, x: &[f32], out: &mut [f32]) {
        let dim = self.dim();
        assert_eq!(
            x.len(),
            out.len(),
            "RunningNorm::normalize: x and out lengths differ"
        );
        assert!(
            dim > 0 && x.len().is_multiple_of(dim),
            "RunningNorm::normalize: x is not rows × dim {dim}"
        );
        for (row, out_row) in x.chunks_exact(dim).zip(out.chunks_exact_mut(dim)) {
            for i in 0..dim {
                let z = (row[i] as f64 - self.mean[i]) / (self.var[i] + VARIANCE_EPS).sqrt();
                out_row[i] = (z as f32).clamp(-self.clip, self.clip);
            }
        }
    }

    /// The statistics as f32 tensors `{prefix}mean`, `{prefix}var` (`[dim]`) and
    /// `{prefix}count` (`[1]`), for storing next to a policy. f32 loses precision: use serde for
    /// bit-exact resumption.
    pub fn tensors(&self, prefix: &str) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let dim = self.dim();
        let to_f32 = |v: &[f64]| v.iter().map(|x| *x as f32).collect::<Vec<f32>>();
        vec![
            (format!("{prefix}mean"), vec![dim], to_f32(&self.mean)),
            (format!("{prefix}var"), vec![dim], to_f32(&self.var)),
            (format!("{prefix}count"), vec![1], vec![self.count as f32]),
        ]
    }

    /// Restores statistics written by [`RunningNorm::tensors`] (keeping `clip`).
    pub fn load(&mut self, tensors: &TensorMap, prefix: &str) -> Result<(), NnError> {
        let dim = self.dim();
        let mean = fetch(tensors, &format!("{prefix}mean"), &[dim])?;
        let var = fetch(tensors, &format!("{prefix}var"), &[dim])?;
        let count_name = format!("{prefix}count");
        let count = fetch(tensors, &count_name, &[1])?[0];
        let plausible = count > 0.0 && count.is_finite() && var.iter().all(|v| *v >= 0.0);
        if !plausible {
            return Err(NnError::InvalidValue {
                name: count_name,
                reason: "count must be positive and every variance non-negative".into(),
            });
        }
        self.mean = mean.iter().map(|v| *v as f64).collect();
        self.var = var.iter().map(|v| *v as f64).collect();
        self.count = count as f64;
        Ok(())
    }
}
