//! The multi-layer perceptron: dense layers with a shared hidden activation and a linear output.
//!
//! All weights and biases live in one contiguous `Vec<f32>` so that the optimiser, gradient
//! clipping and checkpointing see a single flat buffer. Layer `l` occupies
//! `[weight (fan_out × fan_in, row-major, PyTorch's layout) | bias (fan_out)]`, layers in order.
//!
//! Forward, per layer: one sgemm `Y = X·Wᵀ`, then one fused pass adding the bias and applying the
//! activation. Backward, per layer (δ = dL/d pre-activation): `dW += δᵀ·X`, `db += Σ_rows δ`,
//! and, except for the first layer, `dX = δ·W` followed by multiplication with the activation's
//! derivative. Everything the backward pass needs is kept in an [`MlpCache`], whose buffers are
//! reused across calls, so a warmed-up cache does no allocation.

use crate::activation::Activation;
use crate::error::NnError;
use crate::gemm::{sgemm, MatRef};
use crate::init::orthogonal;
use crate::kernels;
use crate::TensorMap;

/// Where one dense layer lives inside the flat parameter buffer.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
struct LayerSlot {
    fan_in: usize,
    fan_out: usize,
    /// Offset of the `fan_out × fan_in` weight matrix.
    weight: usize,
    /// Offset of the `fan_out` bias vector (right after the weights).
    bias: usize,
}

impl LayerSlot {
    fn end(&self) -> usize {
        self.bias + self.fan_out
    }
}

/// A dense feed-forward network `in → h1 → … → out` (hidden layers activated, output linear).
#[derive(Clone, Debug, PartialEq)]
pub struct Mlp {
    sizes: Vec<usize>,
    activation: Activation,
    layers: Vec<LayerSlot>,
    params: Vec<f32>,
}

/// Checks `sizes` describes a network: at least an input and an output, no empty layer.
fn validate_sizes(sizes: &[usize]) -> Result<(), NnError> {
    if sizes.len() < 2 || sizes.contains(&0) {
        return Err(NnError::BadSizes {
            sizes: sizes.to_vec(),
        });
    }
    Ok(())
}

fn layer_slots(sizes: &[usize]) -> Vec<LayerSlot> {
    let mut offset = 0;
    sizes
        .windows(2)
        .map(|pair| {
            let slot = LayerSlot {
                fan_in: pair[0],
                fan_out: pair[1],
                weight: offset,
                bias: offset + pair[0] * pair[1],
            };
            offset = slot.end();
            slot
        })
        .collect()
}

impl Mlp {
    /// A freshly initialised network with layer widths `sizes = [in, h1, …, out]`.
    ///
    /// Weights are orthogonal (drawn from `rng`), scaled by `hidden_gain` for hidden layers
    /// (use √2) and by `out_gain` for the output layer (0.01 for policy means, 1.0 for critics);
    /// biases are zero. Panics if `sizes` has fewer than two entries or a zero width.
    pub fn new(
        sizes: &[usize],
        act: Activation,
        hidden_gain: f32,
        out_gain: f32,
        rng: &mut impl rand::Rng,
    ) -> Mlp {
        if let Err(e) = validate_sizes(sizes) {
            panic!("Mlp::new: {e}");
        }
        let layers = layer_slots(sizes);
        let mut params = vec![0.0; layers.last().map_or(0, LayerSlot::end)];
        for (index, slot) in layers.iter().enumerate() {
            let gain = if index + 1 == layers.len() {
                out_gain
            } else {
                hidden_gain
            };
            let weight = &mut params[slot.weight..slot.bias];
            orthogonal(slot.fan_out, slot.fan_in, gain, rng, weight);
        }
        Mlp {
            sizes: sizes.to_vec(),
            activation: act,
            layers,
            params,
        }
    }

    /// Layer widths `[in, h1, …, out]`.
    pub fn sizes(&self) -> &[usize] {
        &self.sizes
    }

    /// The hidden-layer activation.
    pub fn activation(&self) -> Activation {
        self.activation
    }

    /// Width of the input.
    pub fn in_dim(&self) -> usize {
        self.sizes[0]
    }

    /// Width of the output.
    pub fn out_dim(&self) -> usize {
        self.sizes[self.sizes.len() - 1]
    }

    /// Number of weights and biases.
    pub fn num_params(&self) -> usize {
        self.params.len()
    }

    /// All weights and biases, in the layout described in the module documentation.
    pub fn params(&self) -> &[f32] {
        &self.params
    }

    /// Mutable access to all weights and biases (for the optimiser).
    pub fn params_mut(&mut self) -> &mut [f32] {
        &mut self.params
    }

    /// Runs the network on `batch` row-major rows of `x` (`batch × in_dim`).
    ///
    /// Keeps what [`Mlp::backward`] needs in `cache` and returns the output (`batch × out_dim`),
    /// which stays readable as [`MlpCache::output`]. Panics if `x.len() != batch * in_dim`.
    pub fn forward<'c>(&self, x: &[f32], batch: usize, cache: &'c mut MlpCache) -> &'c [f32] {
        assert_eq!(
            x.len(),
            batch * self.in_dim(),
            "Mlp::forward: input has {} values, expected batch {batch} × in_dim {}",
            x.len(),
            self.in_dim()
        );
        cache.prepare(&self.sizes, batch);
        cache.activations[0].copy_from_slice(x);
        let last = self.layers.len() - 1;
        for (index, slot) in self.layers.iter().enumerate() {
            let (before, after) = cache.activations.split_at_mut(index + 1);
            let input = &before[index];
            let output = &mut after[0];
            // Y (batch × fan_out) = X (batch × fan_in) · Wᵀ (fan_in × fan_out).
            sgemm(
                batch,
                slot.fan_in,
                slot.fan_out,
                1.0,
                MatRef::row_major(input, slot.fan_in),
                MatRef::transposed(&self.params[slot.weight..slot.bias], slot.fan_in),
                0.0,
                output,
            );
            let bias = &self.params[slot.bias..slot.end()];
            if index == last {
                kernels::add_bias(output, bias);
            } else {
                match self.activation {
                    Activation::Tanh => kernels::add_bias_tanh(output, bias),
                    Activation::Relu => kernels::add_bias_relu(output, bias),
                }
            }
        }
        cache.output()
    }

    /// Backward pass of the last [`Mlp::forward`] made through `cache`.
    ///
    /// `grad_out` is dL/d output (`batch × out_dim`). ACCUMULATES (`+=`) dL/d params into `grads`
    /// (length [`Mlp::num_params`], same layout as [`Mlp::params`]). Panics if the cache holds no
    /// forward of this network's shape or the buffer lengths disagree.
    pub fn backward(&self, cache: &mut MlpCache, grad_out: &[f32], grads: &mut [f32]) {
        assert!(
            cache.sizes == self.sizes,
            "Mlp::backward: cache holds a forward of sizes {:?}, this network has {:?}",
            cache.sizes,
            self.sizes
        );
        let batch = cache.batch;
        assert_eq!(
            grad_out.len(),
            batch * self.out_dim(),
            "Mlp::backward: grad_out has {} values, expected batch {batch} × out_dim {}",
            grad_out.len(),
            self.out_dim()
        );
        assert_eq!(
            grads.len(),
            self.num_params(),
            "Mlp::backward: grads has {} values, expected num_params {}",
            grads.len(),
            self.num_params()
        );
        // δ of the output layer is grad_out itself (the output is linear).
        let [current, next] = &mut cache.deltas;
        current.clear();
        current.extend_from_slice(grad_out);
        for (index, slot) in self.layers.iter().enumerate().rev() {
            let input = &cache.activations[index];
            let (grad_weight, grad_bias) =
                grads[slot.weight..slot.end()].split_at_mut(slot.bias - slot.weight);
            // dW (fan_out × fan_in) += δᵀ (fan_out × batch) · X (batch × fan_in).
            sgemm(
                slot.fan_out,
                batch,
                slot.fan_in,
                1.0,
                MatRef::transposed(current, slot.fan_out),
                MatRef::row_major(input, slot.fan_in),
                1.0,
                grad_weight,
            );
            kernels::add_column_sums(current, grad_bias);
            if index == 0 {
                break;
            }
            // dX (batch × fan_in) = δ (batch × fan_out) · W (fan_out × fan_in), then through the
            // previous layer's activation, whose output is `input`.
            next.resize(batch * slot.fan_in, 0.0);
            sgemm(
                batch,
                slot.fan_out,
                slot.fan_in,
                1.0,
                MatRef::row_major(current, slot.fan_out),
                MatRef::row_major(&self.params[slot.weight..slot.bias], slot.fan_in),
                0.0,
                next,
            );
            match self.activation {
                Activation::Tanh => kernels::times_tanh_derivative(next, input),
                Activation::Relu => kernels::times_relu_derivative(next, input),
            }
            std::mem::swap(current, next);
        }
    }

    /// Named tensors for checkpoints, PyTorch-style: `layers.{i}.weight` (`[out, in]`) and
    /// `layers.{i}.bias` (`[out]`) for each layer `i`.
    pub fn tensors(&self) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        self.tensors_with_prefix("")
    }

    /// [`Mlp::tensors`] with `prefix` prepended to every name (e.g. `"actor."`).
    pub fn tensors_with_prefix(&self, prefix: &str) -> Vec<(String, Vec<usize>, Vec<f32>)> {
        let mut out = Vec::with_capacity(2 * self.layers.len());
        for (index, slot) in self.layers.iter().enumerate() {
            out.push((
                format!("{prefix}layers.{index}.weight"),
                vec![slot.fan_out, slot.fan_in],
                self.params[slot.weight..slot.bias].to_vec(),
            ));
            out.push((
                format!("{prefix}layers.{index}.bias"),
                vec![slot.fan_out],
                self.params[slot.bias..slot.end()].to_vec(),
            ));
        }
        out
    }

    /// Rebuilds a network of widths `sizes` from tensors named as by [`Mlp::tensors`] with
    /// `prefix` in front (`{prefix}layers.0.weight`, …). A missing tensor or a wrong shape is an
    /// error naming the tensor and the expected shape.
    pub fn from_tensors(
        sizes: &[usize],
        act: Activation,
        tensors: &TensorMap,
        prefix: &str,
    ) -> Result<Mlp, NnError> {
        validate_sizes(sizes)?;
        let layers = layer_slots(sizes);
        let mut params = vec![0.0; layers.last().map_or(0, LayerSlot::end)];
        for (index, slot) in layers.iter().enumerate() {
            let weight = fetch(
                tensors,
                &format!("{prefix}layers.{index}.weight"),
                &[slot.fan_out, slot.fan_in],
            )?;
            params[slot.weight..slot.bias].copy_from_slice(weight);
            let bias = fetch(
                tensors,
                &format!("{prefix}layers.{index}.bias"),
                &[slot.fan_out],
            )?;
            params[slot.bias..slot.end()].copy_from_slice(bias);
        }
        Ok(Mlp {
            sizes: sizes.to_vec(),
            activation: act,
            layers,
            params,
        })
    }
}

/// Looks a tensor up by full name and checks its shape.
pub(crate) fn fetch<'t>(
    tensors: &'t TensorMap,
    name: &str,
    shape: &[usize],
) -> Result<&'t [f32], NnError> {
    let (found_shape, data) = tensors.get(name).ok_or_else(|| NnError::MissingTensor {
        name: name.to_string(),
        expected: shape.to_vec(),
    })?;
    let elements: usize = shape.iter().product();
    if found_shape.as_slice() != shape || data.len() != elements {
        return Err(NnError::ShapeMismatch {
            name: name.to_string(),
            expected: shape.to_vec(),
            found: found_shape.clone(),
        });
    }
    Ok(data)
}

/// What a forward pass keeps for the backward pass: the input and each layer's output, plus
/// scratch space for the backward pass. Buffers grow to the largest batch seen and are reused.
#[derive(Clone, Debug, Default)]
pub struct MlpCache {
    /// Layer widths of the network that last ran through this cache.
    sizes: Vec<usize>,
    /// Rows in the last forward.
    batch: usize,
    /// `activations[0]` is the input, `activations[l + 1]` the output of layer `l`.
    activations: Vec<Vec<f32>>,
    /// Two ping-pong buffers for dL/d(pre-activation) during backward.
    deltas: [Vec<f32>; 2],
}

impl MlpCache {
    /// An empty cache; it sizes itself on the first forward.
    pub fn new() -> Self {
        Self::default()
    }

    /// The output (`batch × out_dim`) of the last forward made through this cache.
    pub fn output(&self) -> &[f32] {
        self.activations.last().map_or(&[], Vec::as_slice)
    }

    /// Rows in the last forward.
    pub fn batch(&self) -> usize {
        self.batch
    }

    /// Sizes the buffers for a forward of `batch` rows through a network of widths `sizes`,
    /// reusing existing allocations.
    fn prepare(&mut self, sizes: &[usize], batch: usize) {
        if self.sizes != sizes {
            self.sizes.clear();
            self.sizes.extend_from_slice(sizes);
        }
        self.batch = batch;
        self.activations.resize_with(sizes.len(), Vec::new);
        for (buffer, width) in self.activations.iter_mut().zip(sizes) {
            buffer.resize(batch * width, 0.0);
        }
    }
}
