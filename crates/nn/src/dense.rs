//! The learner's three matrix products per dense layer, written for its shapes (a few hundred
//! inputs, hidden width 64, minibatches of 16 to a few thousand rows), with what surrounds each
//! product fused into it:
//!
//! | product | `A` (broadcast) | `B` (vector loads, column panels) | summed over | epilogue |
//! |---|---|---|---|---|
//! | [`forward`]: `Y = act(X·Wᵀ + b)` | rows of `X` | `Wᵀ`, packed | `fan_in` | bias, activation |
//! | [`backward_input`]: `δₓ = (δ·W) ⊙ act′` | rows of `δ` | `W`, packed | `fan_out` | × derivative |
//! | [`backward_weights`]: `dW += (Xᵀ·δ)ᵀ` | columns of `X` | `δ` | batch | `db`; added to `dW` |
//!
//! **Why this shape of kernel.** Profiles of the learner over `matrixmultiply` (`perf record -e
//! cpu-clock` of `safe-embed bench learner --seconds 1` at commit b29c289 on the development
//! machine, a 2-core AMD Zen 3: its register kernel 60 %, packing 18 %, thread hand-off 8 %,
//! bias + tanh 2 %; on an AVX-512 machine, a PPO training on `drive:turns`: kernel 38 %, packing
//! 32 %, `memmove` 10 %, bias + tanh 5 %) say the
//! time not spent multiplying goes to packing both operands into a freshly allocated buffer on
//! every call, to copies around the products (the minibatch gather, the input copied into the
//! cache) and to a separate pass for bias and activation. All of it goes away here:
//!
//! * **Nothing is packed per call.** Every `B` operand is stored in column panels of [`PANEL`]
//!   (16) columns, each panel its rows one after the other, so a tile's `B` is one contiguous
//!   stream. `Wᵀ` and `W` are packed so once whenever the parameters change ([`PackedLayer`],
//!   kept by the [`crate::Mlp`] and shared by every forward and backward until the next optimiser
//!   step, the rollout's thousands of small forwards included); `δ` is written in that layout by
//!   the backward pass itself. `A` is read in place, one broadcast value per tile row per step
//!   of the sum, so its rows may lie anywhere: the input's rows are read straight out of the
//!   rollout buffer by index ([`crate::Rows`]), never copied. (A first version read `B` from
//!   plain row-major buffers 64 floats wide: the 256-byte stride maps a tile's 297 rows onto a
//!   quarter of L1's sets, which hold only 128 lines, so the tile's `B` conflict-missed; in
//!   panels a tile's `B` is contiguous.)
//! * **One register tile, `6 × (2 vectors)`.** Six broadcasts and two vector loads feed twelve
//!   independent accumulators (twelve of AVX2's sixteen registers), enough to keep both FMA
//!   pipes of a Zen 3 or Skylake core busy; `fan_out = 64` is four such tiles, and an output
//!   narrower than two vectors (the 2-unit action or value layer) uses a one-vector tile.
//! * **The summed dimension is never split** in the forward product: a panel of `Wᵀ` (297 × 16
//!   floats, 19 KB) stays in L1 while every row of the batch goes past it, each row's 297 inputs
//!   summed in one go. The weight gradient sums over the batch, so it walks the batch in blocks
//!   of [`BATCH_BLOCK`] rows to keep its panel of `δ` and the input rows it meets in L1,
//!   reloading the accumulators between blocks from a scratch sum kept in column panels (whole
//!   vectors): each element's sum is still one chain over the batch in order, added to `dW` at
//!   the end.
//! * **Epilogues are fused**: bias and activation, or the activation's derivative, are applied to
//!   the accumulators before they are stored, so `Y` and `δ` are written once and not re-read.
//!
//! **Determinism.** Every output element is a single accumulator that goes through the summed
//! index in increasing order, starting from zero, whatever tile it falls in (the weight
//! gradient's sum is then added to the old `dW` once). So a row's result does not depend on
//! which other rows share its batch, on the tile sizes of the instruction set ([`crate::Isa`]:
//! the AVX2 and AVX-512 builds agree bit for bit), or on how the work would be split across
//! threads (by output rows or columns, never the sum).
//!
//! The code here is safe; the register tile, its unchecked reads and the per-instruction-set
//! builds are in [`crate::microkernel`].

use crate::activation::{fast_tanh, Activation};
use crate::microkernel::{self, tile_columns, tile_rows, Arith, CheckedRows, Isa, Job, PANEL};
use crate::rows::Rows;

/// Rows of a register tile.
const TILE_ROWS: usize = 6;
/// Batch rows per block of the weight gradient: the block's panel of `δ` (8 KB) and the input
/// rows it meets (8 KB) stay in L1 while every input feature goes past them.
const BATCH_BLOCK: usize = 128;

/// `n` rounded up to whole panels.
pub(crate) fn padded(n: usize) -> usize {
    n.div_ceil(PANEL) * PANEL
}

/// Length of a buffer holding a `depth × cols` matrix in column panels: whole panels, plus one
/// panel of slack so that a tile starting mid-panel may read its last row as a full panel row.
pub(crate) fn panels_len(depth: usize, cols: usize) -> usize {
    depth * padded(cols) + PANEL
}

/// Index of element `(row, col)` of a `depth`-row matrix stored as column panels: panel
/// `col / PANEL` holds `depth` rows of `PANEL` values, one after the other.
#[inline(always)]
pub(crate) fn panel_index(depth: usize, row: usize, col: usize) -> usize {
    (col / PANEL) * depth * PANEL + row * PANEL + col % PANEL
}

/// One layer's weights `W` (`fan_out × fan_in`, row-major) in the two layouts the kernels read.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct PackedLayer {
    /// `Wᵀ` (`fan_in × fan_out`) in column panels, padding zero: the forward product's `B`.
    transposed: Vec<f32>,
    /// `W` (`fan_out × fan_in`) in column panels, padding zero: the input gradient's `B`;
    /// empty for the first layer, whose input gradient nobody needs.
    rows: Vec<f32>,
}

impl PackedLayer {
    /// Packs `weight` (`fan_out × fan_in`); `with_rows` also keeps `W` for the input gradient.
    #[cfg(test)]
    pub fn pack(weight: &[f32], fan_in: usize, fan_out: usize, with_rows: bool) -> PackedLayer {
        let mut packed = PackedLayer::default();
        packed.repack(weight, fan_in, fan_out, with_rows);
        packed
    }

    /// Re-packs in place (no allocation once sized).
    pub fn repack(&mut self, weight: &[f32], fan_in: usize, fan_out: usize, with_rows: bool) {
        assert_eq!(weight.len(), fan_in * fan_out);
        self.transposed.clear();
        self.transposed.resize(panels_len(fan_in, fan_out), 0.0);
        self.rows.clear();
        if with_rows {
            self.rows.resize(panels_len(fan_out, fan_in), 0.0);
        }
        for (o, w_row) in weight.chunks_exact(fan_in).enumerate() {
            for (i, w) in w_row.iter().enumerate() {
                self.transposed[panel_index(fan_in, i, o)] = *w;
                if with_rows {
                    self.rows[panel_index(fan_out, o, i)] = *w;
                }
            }
        }
    }
}

/// A product computed one column tile of its output at a time, each in blocks of `R`
/// consecutive rows.
trait ColumnTiled {
    /// The column tile being computed: first column, wide or not.
    fn tile(&mut self) -> &mut (usize, bool);
    /// The tile of rows `first..first + R` at the current column tile, `NR` columns wide.
    fn tile_at<A: Arith, const R: usize, const NR: usize>(&mut self, first: usize);
}

/// Runs `work` over the column tiles of `cols` columns, outside, and in each over rows
/// `0..rows` in blocks of [`TILE_ROWS`], then one block of the remainder: the tile's panel of
/// `B` stays in L1 while every row goes past it.
#[inline(always)]
fn by_tiles<A: Arith, const WIDE: usize, const NARROW: usize>(
    cols: usize,
    rows: usize,
    work: &mut impl ColumnTiled,
) {
    for tile in column_tiles::<WIDE, NARROW>(cols) {
        *work.tile() = tile;
        let mut first = 0;
        while first + TILE_ROWS <= rows {
            block::<A, TILE_ROWS, WIDE, NARROW>(work, first);
            first += TILE_ROWS;
        }
        match rows - first {
            0 => {}
            1 => block::<A, 1, WIDE, NARROW>(work, first),
            2 => block::<A, 2, WIDE, NARROW>(work, first),
            3 => block::<A, 3, WIDE, NARROW>(work, first),
            4 => block::<A, 4, WIDE, NARROW>(work, first),
            5 => block::<A, 5, WIDE, NARROW>(work, first),
            _ => unreachable!("fewer than TILE_ROWS rows remain"),
        }
    }
}

/// The block of rows `first..first + R` at `work`'s column tile, in that tile's width.
#[inline(always)]
fn block<A: Arith, const R: usize, const WIDE: usize, const NARROW: usize>(
    work: &mut impl ColumnTiled,
    first: usize,
) {
    if work.tile().1 {
        work.tile_at::<A, R, WIDE>(first);
    } else {
        work.tile_at::<A, R, NARROW>(first);
    }
}

/// The column tiles of `cols` columns: `(first column, wide?)`. A tile never straddles a
/// panel boundary unless it is two whole panels; the wide tile is used wherever it fits the
/// padded width and is worth more than the narrow one.
#[inline(always)]
fn column_tiles<const WIDE: usize, const NARROW: usize>(
    cols: usize,
) -> impl Iterator<Item = (usize, bool)> {
    let ld = padded(cols);
    let mut col = 0;
    std::iter::from_fn(move || {
        if col >= cols {
            return None;
        }
        let wide = col + WIDE <= ld && cols - col > NARROW;
        let tile = (col, wide);
        col += if wide { WIDE } else { NARROW };
        Some(tile)
    })
}

/// What is applied to `acc + bias` before the forward product stores it.
#[derive(Clone, Copy)]
enum Epilogue {
    Linear,
    Tanh,
    Relu,
}

/// `out = act(X·Wᵀ + bias)` for the rows of `input` (`batch × fan_in`), `out` row-major
/// `batch × fan_out`; `act` is `None` for the linear output layer.
pub(crate) fn forward(
    isa: Isa,
    input: Rows<'_>,
    weights: &PackedLayer,
    bias: &[f32],
    activation: Option<Activation>,
    out: &mut [f32],
) {
    let fan_out = bias.len();
    let fan_in = input.width();
    assert_eq!(weights.transposed.len(), panels_len(fan_in, fan_out));
    assert!(out.len() >= input.len() * fan_out);
    let epilogue = match activation {
        None => Epilogue::Linear,
        Some(Activation::Tanh) => Epilogue::Tanh,
        Some(Activation::Relu) => Epilogue::Relu,
    };
    microkernel::run(
        isa,
        Forward {
            input,
            weights: &weights.transposed,
            bias,
            epilogue,
            out,
            tile: (0, false),
        },
    );
}

struct Forward<'a> {
    input: Rows<'a>,
    weights: &'a [f32],
    bias: &'a [f32],
    epilogue: Epilogue,
    out: &'a mut [f32],
    /// The column tile being computed: first column, wide or not.
    tile: (usize, bool),
}

impl Job for Forward<'_> {
    type Output = ();
    #[inline(always)]
    fn run<A: Arith, const WIDE: usize, const NARROW: usize>(mut self) {
        by_tiles::<A, WIDE, NARROW>(self.bias.len(), self.input.len(), &mut self);
    }
}

impl ColumnTiled for Forward<'_> {
    #[inline(always)]
    fn tile(&mut self) -> &mut (usize, bool) {
        &mut self.tile
    }

    /// The tile of rows `first..first + R` at the current column tile.
    #[inline(always)]
    fn tile_at<A: Arith, const R: usize, const NR: usize>(&mut self, first: usize) {
        let (fan_in, fan_out) = (self.input.width(), self.bias.len());
        let col = self.tile.0;
        let x: [&[f32]; R] = std::array::from_fn(|r| self.input.row(first + r));
        let b = &self.weights[panel_index(fan_in, 0, col)..];
        let acc = tile_rows::<A, R, NR>(fan_in, x, b, fan_in * PANEL, [[0.0; NR]; R]);
        let width = (fan_out - col).min(NR);
        let bias = &self.bias[col..col + width];
        for (r, values) in acc.iter().enumerate() {
            let out = &mut self.out[(first + r) * fan_out + col..][..width];
            let lanes = out.iter_mut().zip(values.iter().zip(bias));
            match self.epilogue {
                Epilogue::Linear => lanes.for_each(|(y, (v, b))| *y = v + b),
                Epilogue::Tanh => lanes.for_each(|(y, (v, b))| *y = fast_tanh(v + b)),
                Epilogue::Relu => lanes.for_each(|(y, (v, b))| *y = (v + b).max(0.0)),
            }
        }
    }
}

/// The input gradient of a layer: `next = (δ·W) ⊙ act′(y)`, where `δ` (`batch × fan_out`, in
/// column panels) is dL/d(this layer's pre-activation), `y` (`batch × fan_in`) the previous
/// layer's output, and `next` (`batch × fan_in`, in column panels) dL/d(the previous layer's
/// pre-activation).
pub(crate) fn backward_input(
    isa: Isa,
    delta: &[f32],
    weights: &PackedLayer,
    fan_out: usize,
    activation: Activation,
    y: Rows<'_>,
    next: &mut [f32],
) {
    let (batch, fan_in) = (y.len(), y.width());
    assert_eq!(weights.rows.len(), panels_len(fan_out, fan_in));
    assert!(delta.len() >= panels_len(batch, fan_out) && next.len() >= panels_len(batch, fan_in));
    microkernel::run(
        isa,
        BackwardInput {
            delta,
            weights: &weights.rows,
            fan_out,
            activation,
            y,
            next,
            tile: (0, false),
        },
    );
}

struct BackwardInput<'a> {
    delta: &'a [f32],
    weights: &'a [f32],
    fan_out: usize,
    activation: Activation,
    y: Rows<'a>,
    next: &'a mut [f32],
    /// The column tile being computed: first column, wide or not.
    tile: (usize, bool),
}

impl Job for BackwardInput<'_> {
    type Output = ();
    #[inline(always)]
    fn run<A: Arith, const WIDE: usize, const NARROW: usize>(mut self) {
        by_tiles::<A, WIDE, NARROW>(self.y.width(), self.y.len(), &mut self);
    }
}

impl ColumnTiled for BackwardInput<'_> {
    #[inline(always)]
    fn tile(&mut self) -> &mut (usize, bool) {
        &mut self.tile
    }

    /// The tile of rows `first..first + R` at the current column tile.
    #[inline(always)]
    fn tile_at<A: Arith, const R: usize, const NR: usize>(&mut self, first: usize) {
        let (batch, fan_in, fan_out) = (self.y.len(), self.y.width(), self.fan_out);
        let col = self.tile.0;
        // δ's rows are split across its panels: sum panel by panel, in order, into one tile.
        let mut acc = [[0.0; NR]; R];
        for k0 in (0..fan_out).step_by(PANEL) {
            let depth = PANEL.min(fan_out - k0);
            let d: [&[f32]; R] =
                std::array::from_fn(|r| &self.delta[panel_index(batch, first + r, k0)..][..depth]);
            let b = &self.weights[panel_index(fan_out, k0, col)..];
            acc = tile_rows::<A, R, NR>(depth, d, b, fan_out * PANEL, acc);
        }
        let width = (fan_in - col).min(NR);
        for (r, values) in acc.iter().enumerate() {
            let row = first + r;
            let y = &self.y.row(row)[col..col + width];
            // A wide tile may cover two panels of `next`.
            for (part, (values, y)) in values[..width]
                .chunks(PANEL)
                .zip(y.chunks(PANEL))
                .enumerate()
            {
                let start = panel_index(batch, row, col + part * PANEL);
                let out = &mut self.next[start..start + values.len()];
                let lanes = out.iter_mut().zip(values.iter().zip(y));
                match self.activation {
                    Activation::Tanh => lanes.for_each(|(o, (v, y))| *o = v * (1.0 - y * y)),
                    Activation::Relu => {
                        lanes.for_each(|(o, (v, y))| *o = if *y > 0.0 { *v } else { 0.0 })
                    }
                }
            }
        }
    }
}

/// The parameter gradient of a layer, accumulated: `dW += δᵀ·X` (`dW` is `fan_out × fan_in`,
/// row-major) and `db += Σ_rows δ`, where `δ` is `batch × fan_out` in column panels and `X` the
/// layer's input. `sum` is scratch space (resized here): the product is summed into it as
/// `Xᵀ·δ` in column panels, so that the tiles load and store their accumulators as whole
/// vectors, and then added to `dW`.
pub(crate) fn backward_weights(
    isa: Isa,
    input: Rows<'_>,
    delta: &[f32],
    sum: &mut Vec<f32>,
    grad_weight: &mut [f32],
    grad_bias: &mut [f32],
) {
    let (fan_in, fan_out) = (input.width(), grad_bias.len());
    assert_eq!(grad_weight.len(), fan_out * fan_in);
    assert!(delta.len() >= panels_len(input.len(), fan_out));
    sum.clear();
    sum.resize(panels_len(fan_in, fan_out), 0.0);
    microkernel::run(
        isa,
        BackwardWeights {
            input,
            delta,
            sum,
            grad_bias,
        },
    );
    for (o, grad_row) in grad_weight.chunks_exact_mut(fan_in).enumerate() {
        for (i, g) in grad_row.iter_mut().enumerate() {
            *g += sum[panel_index(fan_in, i, o)];
        }
    }
}

struct BackwardWeights<'a> {
    input: Rows<'a>,
    delta: &'a [f32],
    sum: &'a mut [f32],
    grad_bias: &'a mut [f32],
}

impl Job for BackwardWeights<'_> {
    type Output = ();
    #[inline(always)]
    fn run<A: Arith, const WIDE: usize, const NARROW: usize>(self) {
        let (batch, fan_in, fan_out) = (self.input.len(), self.input.width(), self.grad_bias.len());
        let mut starts = [0usize; BATCH_BLOCK];
        for block_start in (0..batch).step_by(BATCH_BLOCK) {
            let len = BATCH_BLOCK.min(batch - block_start);
            for (k, start) in starts[..len].iter_mut().enumerate() {
                *start = self.input.start_of(block_start + k);
            }
            let mut block = WeightBlock {
                rows: CheckedRows::new(self.input.data(), &starts[..len], fan_in),
                delta: &self.delta[panel_index(batch, block_start, 0)..],
                panel_stride: batch * PANEL,
                sum: &mut *self.sum,
                tile: (0, false),
            };
            // The tile's rows are the input features, its columns the layer's outputs (`Xᵀ·δ`).
            by_tiles::<A, WIDE, NARROW>(fan_out, fan_in, &mut block);
        }
        for col in (0..fan_out).step_by(PANEL) {
            let sums = &mut self.grad_bias[col..(col + PANEL).min(fan_out)];
            let panel = &self.delta[panel_index(batch, 0, col)..][..batch * PANEL];
            for row in panel.chunks_exact(PANEL) {
                sums.iter_mut().zip(row).for_each(|(s, d)| *s += d);
            }
        }
    }
}

/// One batch block of the weight gradient: its input rows, checked once, and its part of `δ`.
struct WeightBlock<'a> {
    rows: CheckedRows<'a>,
    /// `δ` from the block's first row on (column panels `panel_stride` apart).
    delta: &'a [f32],
    panel_stride: usize,
    /// `Xᵀ·δ` so far (`fan_in × fan_out`, column panels).
    sum: &'a mut [f32],
    /// The column tile (the layer's outputs) being computed: first column, wide or not.
    tile: (usize, bool),
}

impl ColumnTiled for WeightBlock<'_> {
    #[inline(always)]
    fn tile(&mut self) -> &mut (usize, bool) {
        &mut self.tile
    }

    /// The tile of input features `first..first + R` at the current column tile: loaded from
    /// the sum so far, the block's terms added in order, stored back.
    #[inline(always)]
    fn tile_at<A: Arith, const R: usize, const NR: usize>(&mut self, first: usize) {
        let fan_in = self.rows.width();
        let col = self.tile.0;
        // Row `first + r` of the sum, columns `col..col + NR`, lies in one or two panels.
        let part = |r: usize, half: usize| panel_index(fan_in, first + r, col + half * PANEL);
        let mut acc = [[0.0; NR]; R];
        for (r, row) in acc.iter_mut().enumerate() {
            for (half, values) in row.chunks_mut(PANEL).enumerate() {
                let start = part(r, half);
                values.copy_from_slice(&self.sum[start..start + values.len()]);
            }
        }
        let b = &self.delta[(col / PANEL) * self.panel_stride + col % PANEL..];
        let acc = tile_columns::<A, R, NR>(&self.rows, first, b, self.panel_stride, acc);
        for (r, row) in acc.iter().enumerate() {
            for (half, values) in row.chunks(PANEL).enumerate() {
                let start = part(r, half);
                self.sum[start..start + values.len()].copy_from_slice(values);
            }
        }
    }
}

#[cfg(test)]
mod tests {
    //! Each product against a plain f64 triple loop, on odd shapes and edge tiles, through every
    //! instruction set this CPU supports (forced one by one).

    use super::*;
    use rand::{Rng, SeedableRng};

    /// `(batch, fan_in, fan_out)`: the presets' layers at rollout (16) and learner (1000)
    /// batches and a single row, the summed dimension at 1, 297 and 513, and widths that leave
    /// partial tiles and panels.
    const SHAPES: &[(usize, usize, usize)] = &[
        (1, 297, 64),
        (16, 297, 64),
        (1000, 297, 64),
        (1000, 64, 2),
        (7, 1, 3),
        (5, 513, 17),
        (13, 33, 40),
        (11, 20, 1),
    ];

    fn random(len: usize, rng: &mut impl Rng) -> Vec<f32> {
        (0..len).map(|_| rng.random_range(-1.0..1.0)).collect()
    }

    /// A `depth × cols` row-major matrix in column panels.
    fn to_panels(rows: &[f32], depth: usize, cols: usize) -> Vec<f32> {
        let mut panels = vec![f32::NAN; panels_len(depth, cols)];
        for (r, row) in rows.chunks_exact(cols).enumerate() {
            for (c, v) in row.iter().enumerate() {
                panels[panel_index(depth, r, c)] = *v;
            }
        }
        panels
    }

    fn assert_close(what: &str, got: &[f32], want: &[f64], tolerance: f64) {
        assert_eq!(got.len(), want.len(), "{what}: length");
        for (i, (g, w)) in got.iter().zip(want).enumerate() {
            let scale = 1.0 + w.abs();
            assert!(
                ((*g as f64) - w).abs() <= tolerance * scale,
                "{what}: element {i} is {g}, expected {w}"
            );
        }
    }

    /// A shuffled gather of `batch` rows (one repeated) out of a buffer of `batch + 3` rows.
    fn gather(batch: usize, rng: &mut impl Rng) -> Vec<usize> {
        let mut indices: Vec<usize> = (0..batch).map(|b| (b * 7 + 3) % (batch + 3)).collect();
        if batch > 1 {
            indices[batch - 1] = indices[0];
        }
        for i in (1..indices.len()).rev() {
            indices.swap(i, rng.random_range(0..=i));
        }
        indices
    }

    #[test]
    fn forward_matches_a_triple_loop() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(1);
        for &(batch, fan_in, fan_out) in SHAPES {
            let weight = random(fan_out * fan_in, &mut rng);
            let bias = random(fan_out, &mut rng);
            let data = random((batch + 3) * fan_in, &mut rng);
            let indices = gather(batch, &mut rng);
            let input = Rows::gathered(&data, fan_in, &indices);
            let packed = PackedLayer::pack(&weight, fan_in, fan_out, false);
            for (activation, apply) in [
                (None, (|v: f64| v) as fn(f64) -> f64),
                (Some(Activation::Tanh), f64::tanh),
                (Some(Activation::Relu), |v: f64| v.max(0.0)),
            ] {
                let want: Vec<f64> = (0..batch * fan_out)
                    .map(|e| {
                        let (b, o) = (e / fan_out, e % fan_out);
                        let row = input.row(b);
                        let dot: f64 = (0..fan_in)
                            .map(|i| row[i] as f64 * weight[o * fan_in + i] as f64)
                            .sum();
                        apply(dot + bias[o] as f64)
                    })
                    .collect();
                for isa in Isa::supported() {
                    let mut out = vec![f32::NAN; batch * fan_out];
                    forward(isa, input, &packed, &bias, activation, &mut out);
                    let what = format!("{isa:?} {activation:?} {batch}×{fan_in}→{fan_out}");
                    assert_close(&what, &out, &want, 2e-5 * (fan_in as f64).sqrt());
                }
            }
        }
    }

    #[test]
    fn backward_input_matches_a_triple_loop() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(2);
        for &(batch, fan_in, fan_out) in SHAPES {
            let weight = random(fan_out * fan_in, &mut rng);
            let delta = random(batch * fan_out, &mut rng);
            let y = random(batch * fan_in, &mut rng);
            let packed = PackedLayer::pack(&weight, fan_in, fan_out, true);
            let delta_panels = to_panels(&delta, batch, fan_out);
            for activation in [Activation::Tanh, Activation::Relu] {
                let want: Vec<f64> = (0..batch * fan_in)
                    .map(|e| {
                        let (b, i) = (e / fan_in, e % fan_in);
                        let dot: f64 = (0..fan_out)
                            .map(|o| delta[b * fan_out + o] as f64 * weight[o * fan_in + i] as f64)
                            .sum();
                        let y = y[e] as f64;
                        dot * match activation {
                            Activation::Tanh => 1.0 - y * y,
                            Activation::Relu => f64::from(y > 0.0),
                        }
                    })
                    .collect();
                for isa in Isa::supported() {
                    let mut next = vec![f32::NAN; panels_len(batch, fan_in)];
                    let ys = Rows::dense(&y, fan_in);
                    backward_input(
                        isa,
                        &delta_panels,
                        &packed,
                        fan_out,
                        activation,
                        ys,
                        &mut next,
                    );
                    let got: Vec<f32> = (0..batch * fan_in)
                        .map(|e| next[panel_index(batch, e / fan_in, e % fan_in)])
                        .collect();
                    let what = format!("{isa:?} {activation:?} {batch}×{fan_out}→{fan_in}");
                    assert_close(&what, &got, &want, 2e-5 * (fan_out as f64).sqrt());
                }
            }
        }
    }

    #[test]
    fn backward_weights_accumulates_a_triple_loop() {
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        for &(batch, fan_in, fan_out) in SHAPES {
            let data = random((batch + 3) * fan_in, &mut rng);
            let indices = gather(batch, &mut rng);
            let input = Rows::gathered(&data, fan_in, &indices);
            let delta = random(batch * fan_out, &mut rng);
            let delta_panels = to_panels(&delta, batch, fan_out);
            let start_weight = random(fan_out * fan_in, &mut rng);
            let start_bias = random(fan_out, &mut rng);
            let want_weight: Vec<f64> = (0..fan_out * fan_in)
                .map(|e| {
                    let (o, i) = (e / fan_in, e % fan_in);
                    let sum: f64 = (0..batch)
                        .map(|b| delta[b * fan_out + o] as f64 * input.row(b)[i] as f64)
                        .sum();
                    start_weight[e] as f64 + sum
                })
                .collect();
            let want_bias: Vec<f64> = (0..fan_out)
                .map(|o| {
                    let sum: f64 = (0..batch).map(|b| delta[b * fan_out + o] as f64).sum();
                    start_bias[o] as f64 + sum
                })
                .collect();
            for isa in Isa::supported() {
                let (mut grad_weight, mut grad_bias) = (start_weight.clone(), start_bias.clone());
                let mut sum = Vec::new();
                backward_weights(
                    isa,
                    input,
                    &delta_panels,
                    &mut sum,
                    &mut grad_weight,
                    &mut grad_bias,
                );
                let what = format!("{isa:?} {batch}×{fan_in}→{fan_out}");
                let tolerance = 2e-5 * (batch as f64).sqrt();
                assert_close(&format!("{what} dW"), &grad_weight, &want_weight, tolerance);
                assert_close(&format!("{what} db"), &grad_bias, &want_bias, tolerance);
            }
        }
    }

    #[test]
    fn a_row_does_not_depend_on_its_batch_and_fused_paths_agree_bit_for_bit() {
        // Rows 0..1000 at once, and row by row in batches of 1, 5 and 16 out of the same data:
        // bit-identical, on every instruction set. And AVX2 agrees with AVX-512 where both run.
        let mut rng = rand::rngs::StdRng::seed_from_u64(4);
        let (batch, fan_in, fan_out) = (1000, 297, 64);
        let weight = random(fan_out * fan_in, &mut rng);
        let bias = random(fan_out, &mut rng);
        let data = random(batch * fan_in, &mut rng);
        let packed = PackedLayer::pack(&weight, fan_in, fan_out, false);
        let tanh = Some(Activation::Tanh);
        let mut results = Vec::new();
        for isa in Isa::supported() {
            let mut whole = vec![0.0; batch * fan_out];
            forward(
                isa,
                Rows::dense(&data, fan_in),
                &packed,
                &bias,
                tanh,
                &mut whole,
            );
            for chunk in [1, 5, 16] {
                let indices: Vec<usize> = (0..batch).collect();
                for part in indices.chunks(chunk) {
                    let mut out = vec![0.0; part.len() * fan_out];
                    let rows = Rows::gathered(&data, fan_in, part);
                    forward(isa, rows, &packed, &bias, tanh, &mut out);
                    let first = part[0] * fan_out;
                    let same = whole[first..first + out.len()]
                        .iter()
                        .zip(&out)
                        .all(|(a, b)| a.to_bits() == b.to_bits());
                    assert!(same, "{isa:?}: rows {part:?} differ from the whole batch's");
                }
            }
            results.push((isa, whole));
        }
        let fused: Vec<_> = results
            .iter()
            .filter(|(isa, _)| *isa != Isa::Portable)
            .collect();
        for pair in fused.windows(2) {
            assert!(
                pair[0]
                    .1
                    .iter()
                    .zip(&pair[1].1)
                    .all(|(a, b)| a.to_bits() == b.to_bits()),
                "{:?} and {:?} differ",
                pair[0].0,
                pair[1].0
            );
        }
    }
}
