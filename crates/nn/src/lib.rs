//! `se-nn`: a small, fast MLP engine for the PPO/LPPO learner. It knows nothing about RL.
//!
//! * [`Mlp`] — dense layers over the kernels of `dense` (bias and activation fused into each
//!   product, weights packed once per optimiser step), one flat parameter buffer,
//!   forward/backward with a reusable [`MlpCache`]; the input is any [`Rows`], so a minibatch is
//!   read by index straight out of the rollout buffer.
//! * [`Isa`] — the instruction set the kernels run on (portable, AVX2+FMA, AVX-512), the widest
//!   the CPU has unless a cache is made with [`MlpCache::with_isa`].
//! * [`dist`] — Gaussian and categorical policy heads (log-probabilities, entropies, their
//!   gradients, sampling).
//! * [`Adam`], [`clip_grad_norm`] — the optimiser and global gradient-norm clipping.
//! * [`RunningNorm`] — running mean/variance observation normaliser.
//! * [`io`] — atomic safetensors save/load of named f32 tensors.
//! * [`bench`](mod@bench) — the learner benchmark (update rate against this core's FMA peak,
//!   `matrixmultiply`'s sgemm and the learner path before these kernels).
//!
//! Determinism: every result is a pure function of the inputs and the instruction set. Each
//! output element of a product is one accumulator summed in a fixed order (`dense`), so a row's
//! result does not depend on the other rows of its batch or on tiling, and the AVX2 and AVX-512
//! builds agree bit for bit; the portable build (no fused multiply-add) differs from them in the
//! last bits. The kernels are single-threaded; a split across threads must go along output rows
//! or columns, never the summed dimension, to keep that property. The elementwise loops of
//! `kernels` are compiled for AVX2+FMA and for the baseline target and are bit-identical.
//!
//! Unsafe code: `microkernel` (the register tile's unchecked reads, after one check of every
//! length per tile, and the calls into `#[target_feature]` builds), the `kernels` dispatch and
//! `gemm` (the benchmark's `matrixmultiply` reference), each with its SAFETY argument.

mod activation;
mod adam;
pub mod bench;
mod clip;
mod dense;
pub mod dist;
mod error;
mod gemm;
mod init;
pub mod io;
mod kernels;
mod microkernel;
mod mlp;
mod norm;
mod random;
mod rows;

pub use activation::{fast_tanh, Activation};
pub use adam::Adam;
pub use clip::clip_grad_norm;
pub use error::NnError;
pub use init::orthogonal;
pub use microkernel::Isa;
pub use mlp::{Mlp, MlpCache, ParamsMut};
pub use norm::RunningNorm;
pub use random::standard_normal;
pub use rows::Rows;

/// Named tensors: name → (shape, row-major f32 data).
pub type TensorMap = std::collections::BTreeMap<String, (Vec<usize>, Vec<f32>)>;
