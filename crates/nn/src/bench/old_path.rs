//! The learner's MLP passes as they were before [`crate::dense`] (the benchmark's reference):
//! `matrixmultiply` sgemm per product, which packs both operands on every call, the input copied
//! into the cache, bias and activation in a second pass. Tanh networks only, as the benchmark's.
//!
//! It reads an [`Mlp`]'s flat parameters, so both paths train the very same networks.

use crate::gemm::{sgemm, MatRef};
use crate::kernels;
use crate::Mlp;

/// `(fan_in, fan_out, weight offset, bias offset)` of each layer of `mlp`'s flat parameters.
fn layers(mlp: &Mlp) -> Vec<(usize, usize, usize, usize)> {
    let mut offset = 0;
    mlp.sizes()
        .windows(2)
        .map(|pair| {
            let (fan_in, fan_out) = (pair[0], pair[1]);
            let layer = (fan_in, fan_out, offset, offset + fan_in * fan_out);
            offset += fan_in * fan_out + fan_out;
            layer
        })
        .collect()
}

/// The old `MlpCache`: the input and every layer's output, and two δ buffers.
#[derive(Default)]
pub(super) struct OldCache {
    activations: Vec<Vec<f32>>,
    deltas: [Vec<f32>; 2],
    batch: usize,
}

impl OldCache {
    /// The output of the last forward.
    pub fn output(&self) -> &[f32] {
        self.activations.last().map_or(&[], Vec::as_slice)
    }
}

/// The old `Mlp::forward` (tanh hidden layers) on `batch` rows of `x`.
pub(super) fn forward<'c>(
    mlp: &Mlp,
    x: &[f32],
    batch: usize,
    cache: &'c mut OldCache,
) -> &'c [f32] {
    let sizes = mlp.sizes();
    cache.batch = batch;
    cache.activations.resize_with(sizes.len(), Vec::new);
    for (buffer, width) in cache.activations.iter_mut().zip(sizes) {
        buffer.resize(batch * width, 0.0);
    }
    cache.activations[0].copy_from_slice(x);
    let layers = layers(mlp);
    let params = mlp.params();
    for (index, &(fan_in, fan_out, weight, bias)) in layers.iter().enumerate() {
        let (before, after) = cache.activations.split_at_mut(index + 1);
        let output = &mut after[0];
        sgemm(
            batch,
            fan_in,
            fan_out,
            1.0,
            MatRef::row_major(&before[index], fan_in),
            MatRef::transposed(&params[weight..bias], fan_in),
            0.0,
            output,
        );
        let bias = &params[bias..bias + fan_out];
        if index + 1 == layers.len() {
            kernels::add_bias(output, bias);
        } else {
            kernels::add_bias_tanh(output, bias);
        }
    }
    cache.output()
}

/// The old `Mlp::backward` of the last [`forward`] through `cache`; accumulates into `grads`.
pub(super) fn backward(mlp: &Mlp, cache: &mut OldCache, grad_out: &[f32], grads: &mut [f32]) {
    let batch = cache.batch;
    let params = mlp.params();
    let [current, next] = &mut cache.deltas;
    current.clear();
    current.extend_from_slice(grad_out);
    for (index, &(fan_in, fan_out, weight, bias)) in layers(mlp).iter().enumerate().rev() {
        let input = &cache.activations[index];
        let (grad_weight, grad_bias) = grads[weight..bias + fan_out].split_at_mut(bias - weight);
        sgemm(
            fan_out,
            batch,
            fan_in,
            1.0,
            MatRef::transposed(current, fan_out),
            MatRef::row_major(input, fan_in),
            1.0,
            grad_weight,
        );
        kernels::add_column_sums(current, grad_bias);
        if index == 0 {
            break;
        }
        next.resize(batch * fan_in, 0.0);
        sgemm(
            batch,
            fan_out,
            fan_in,
            1.0,
            MatRef::row_major(current, fan_out),
            MatRef::row_major(&params[weight..bias], fan_in),
            0.0,
            next,
        );
        kernels::times_tanh_derivative(next, input);
        std::mem::swap(current, next);
    }
}
