//! The multi-layer perceptron: dense layers with a shared hidden activation and a linear output.
//!
//! All weights and biases live in one contiguous `Vec<f32>` so that the optimiser, gradient
//! clipping and checkpointing see a single flat buffer. Layer `l` occupies
//! `[weight (fan_out × fan_in, row-major, PyTorch's layout) | bias (fan_out)]`, layers in order.
//! Next to it the network keeps each layer's weights packed for the kernels of [`crate::dense`]
//! (`Wᵀ` for the forward product, `W` for the input gradient); [`Mlp::params_mut`] hands out the
//! flat buffer through a guard that re-packs when it is dropped, so the packed form always
//! matches the parameters and is built once per optimiser step, not once per product.
//!
//! Forward, per layer: one product `Y = act(X·Wᵀ + b)` with bias and activation fused in.
//! Backward, per layer (δ = dL/d pre-activation): `dW += δᵀ·X` and `db += Σ_rows δ` in one
//! product, and, except for the first layer, `dX = (δ·W) ⊙ act′` in another. The input is read
//! where it lies ([`Rows`], possibly rows picked by index out of a larger buffer), by the forward
//! and again by the backward pass, so it is never copied; everything else the backward pass needs
//! is kept in an [`MlpCache`], whose buffers are reused across calls, so a warmed-up cache does no
//! allocation.

use std::ops::{Deref, DerefMut};

use crate::activation::Activation;
use crate::dense::{self, panel_index, panels_len, PackedLayer};
use crate::error::NnError;
use crate::init::orthogonal;
use crate::microkernel::Isa;
use crate::rows::Rows;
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
    /// Each layer's weights packed for the kernels; always derived from `params`.
    packed: Vec<PackedLayer>,
}

/// Mutable access to an [`Mlp`]'s flat parameters (see [`Mlp::params_mut`]); re-packs the
/// weights for the kernels when dropped.
pub struct ParamsMut<'a> {
    mlp: &'a mut Mlp,
}

impl Deref for ParamsMut<'_> {
    type Target = [f32];
    fn deref(&self) -> &[f32] {
        &self.mlp.params
    }
}

impl DerefMut for ParamsMut<'_> {
    fn deref_mut(&mut self) -> &mut [f32] {
        &mut self.mlp.params
    }
}

impl Drop for ParamsMut<'_> {
    fn drop(&mut self) {
        self.mlp.repack();
    }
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
        Mlp::assemble(sizes, act, layers, params)
    }

    /// A network around `params` (laid out as `layers` says), its weights packed.
    fn assemble(sizes: &[usize], act: Activation, layers: Vec<LayerSlot>, params: Vec<f32>) -> Mlp {
        let mut mlp = Mlp {
            sizes: sizes.to_vec(),
            activation: act,
            layers,
            params,
            packed: Vec::new(),
        };
        mlp.repack();
        mlp
    }

    /// Re-packs every layer's weights from `params` (no allocation once sized).
    fn repack(&mut self) {
        self.packed
            .resize_with(self.layers.len(), PackedLayer::default);
        for (index, (slot, packed)) in self.layers.iter().zip(&mut self.packed).enumerate() {
            let weight = &self.params[slot.weight..slot.bias];
            packed.repack(weight, slot.fan_in, slot.fan_out, index > 0);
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

    /// Mutable access to all weights and biases (for the optimiser), through a guard that
    /// re-packs the weights for the kernels when it is dropped: hold it for a whole update
    /// (`adam.step(&mut mlp.params_mut(), …)`), not per element.
    pub fn params_mut(&mut self) -> ParamsMut<'_> {
        ParamsMut { mlp: self }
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
        self.forward_rows(Rows::dense(x, self.in_dim()), cache)
    }

    /// [`Mlp::forward`] on `input`'s rows, read where they lie. Panics if the rows are not
    /// `in_dim` wide.
    pub fn forward_rows<'c>(&self, input: Rows<'_>, cache: &'c mut MlpCache) -> &'c [f32] {
        assert_eq!(
            input.width(),
            self.in_dim(),
            "Mlp::forward: input rows have {} values, in_dim is {}",
            input.width(),
            self.in_dim()
        );
        let batch = input.len();
        cache.prepare(&self.sizes, batch);
        let last = self.layers.len() - 1;
        for (index, (slot, packed)) in self.layers.iter().zip(&self.packed).enumerate() {
            let (before, after) = cache.outputs.split_at_mut(index);
            let layer_input = match index {
                0 => input,
                _ => Rows::dense(&before[index - 1], slot.fan_in),
            };
            let activation = (index < last).then_some(self.activation);
            let bias = &self.params[slot.bias..slot.end()];
            dense::forward(
                cache.isa,
                layer_input,
                packed,
                bias,
                activation,
                &mut after[0],
            );
        }
        cache.output()
    }

    /// Backward pass of the last forward made through `cache`, whose input was `input` (the
    /// same rows again: the cache does not copy them).
    ///
    /// `grad_out` is dL/d output (`batch × out_dim`). ACCUMULATES (`+=`) dL/d params into `grads`
    /// (length [`Mlp::num_params`], same layout as [`Mlp::params`]). Panics if the cache holds no
    /// forward of this network's shape on as many rows as `input`, or the buffer lengths disagree.
    pub fn backward(
        &self,
        input: Rows<'_>,
        cache: &mut MlpCache,
        grad_out: &[f32],
        grads: &mut [f32],
    ) {
        assert!(
            cache.sizes == self.sizes,
            "Mlp::backward: cache holds a forward of sizes {:?}, this network has {:?}",
            cache.sizes,
            self.sizes
        );
        let batch = cache.batch;
        assert!(
            input.len() == batch && input.width() == self.in_dim(),
            "Mlp::backward: input is {} × {}, the forward was {batch} × {}",
            input.len(),
            input.width(),
            self.in_dim()
        );
        let out_dim = self.out_dim();
        assert_eq!(
            grad_out.len(),
            batch * out_dim,
            "Mlp::backward: grad_out has {} values, expected batch {batch} × out_dim {out_dim}",
            grad_out.len(),
        );
        assert_eq!(
            grads.len(),
            self.num_params(),
            "Mlp::backward: grads has {} values, expected num_params {}",
            grads.len(),
            self.num_params()
        );
        // δ of the output layer is grad_out itself (the output is linear), in column panels.
        let [current, next] = &mut cache.deltas;
        current.resize(panels_len(batch, out_dim), 0.0);
        for (b, g) in grad_out.chunks_exact(out_dim).enumerate() {
            for (o, g) in g.iter().enumerate() {
                current[panel_index(batch, b, o)] = *g;
            }
        }
        for (index, (slot, packed)) in self.layers.iter().zip(&self.packed).enumerate().rev() {
            let layer_input = match index {
                0 => input,
                _ => Rows::dense(&cache.outputs[index - 1], slot.fan_in),
            };
            let (grad_weight, grad_bias) =
                grads[slot.weight..slot.end()].split_at_mut(slot.bias - slot.weight);
            dense::backward_weights(
                cache.isa,
                layer_input,
                current,
                &mut cache.weight_sum,
                grad_weight,
                grad_bias,
            );
            if index == 0 {
                break;
            }
            // dX through the previous layer's activation, whose output is this layer's input.
            next.resize(panels_len(batch, slot.fan_in), 0.0);
            dense::backward_input(
                cache.isa,
                current,
                packed,
                slot.fan_out,
                self.activation,
                layer_input,
                next,
            );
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
        Ok(Mlp::assemble(sizes, act, layers, params))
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

/// What a forward pass keeps for the backward pass: each layer's output, plus scratch space for
/// the backward pass, and the instruction set the kernels run on. Buffers grow to the largest
/// batch seen and are reused.
#[derive(Clone, Debug)]
pub struct MlpCache {
    /// Instruction set of the kernels ([`Isa::best`] unless chosen with [`MlpCache::with_isa`]).
    isa: Isa,
    /// Layer widths of the network that last ran through this cache.
    sizes: Vec<usize>,
    /// Rows in the last forward.
    batch: usize,
    /// `outputs[l]` is the output of layer `l` (`batch × fan_out`).
    outputs: Vec<Vec<f32>>,
    /// Two ping-pong buffers for dL/d(pre-activation) during backward, in the kernels' column
    /// panels.
    deltas: [Vec<f32>; 2],
    /// Scratch sum of a layer's weight gradient.
    weight_sum: Vec<f32>,
}

impl Default for MlpCache {
    fn default() -> Self {
        MlpCache {
            isa: Isa::best(),
            sizes: Vec::new(),
            batch: 0,
            outputs: Vec::new(),
            deltas: Default::default(),
            weight_sum: Vec::new(),
        }
    }
}

impl MlpCache {
    /// An empty cache running the widest kernels this CPU supports; it sizes itself on the
    /// first forward.
    pub fn new() -> Self {
        Self::default()
    }

    /// An empty cache whose passes run the kernels built for `isa`; an error if this CPU does
    /// not support it.
    pub fn with_isa(isa: Isa) -> Result<Self, NnError> {
        if !isa.is_supported() {
            return Err(NnError::UnsupportedIsa { isa: isa.name() });
        }
        Ok(MlpCache {
            isa,
            ..Self::default()
        })
    }

    /// The instruction set this cache's passes run on.
    pub fn isa(&self) -> Isa {
        self.isa
    }

    /// The output (`batch × out_dim`) of the last forward made through this cache.
    pub fn output(&self) -> &[f32] {
        self.outputs.last().map_or(&[], Vec::as_slice)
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
        self.outputs.resize_with(sizes.len() - 1, Vec::new);
        for (buffer, width) in self.outputs.iter_mut().zip(&sizes[1..]) {
            buffer.resize(batch * width, 0.0);
        }
    }
}
