//! `se-nn`: a small, fast MLP engine for the PPO/LPPO learner. It knows nothing about RL.
//!
//! * [`Mlp`] — dense layers over `matrixmultiply` sgemm with a fused bias+activation pass, one
//!   flat parameter buffer, forward/backward with a reusable [`MlpCache`].
//! * [`dist`] — Gaussian and categorical policy heads (log-probabilities, entropies, their
//!   gradients, sampling).
//! * [`Adam`], [`clip_grad_norm`] — the optimiser and global gradient-norm clipping.
//! * [`RunningNorm`] — running mean/variance observation normaliser.
//! * [`io`] — atomic safetensors save/load of named f32 tensors.
//! * [`bench`](mod@bench) — the learner benchmark (update rate against raw sgemm rate).
//!
//! Determinism: every result is a pure function of the inputs. `matrixmultiply` splits work
//! across threads only along the rows and columns of the output, never along the summed
//! dimension, so the summation order of each output element, and hence every bit of the result,
//! is the same whatever `MATMUL_NUM_THREADS` says (a test checks repeat runs; 1–4 threads were
//! checked to agree bit for bit). The elementwise loops are compiled for AVX2+FMA and for the
//! baseline target and chosen at run time; the two builds are bit-identical too.
//!
//! Threads: `matrixmultiply` reads `MATMUL_NUM_THREADS` once per process (default: the number of
//! physical cores). At the learner's sizes (hidden width 64, minibatches of a few hundred rows)
//! one thread was as fast as or faster than two on the 2-core development machine (measured
//! while it was shared with other jobs, so two threads may do better on an idle one); binaries
//! should set `MATMUL_NUM_THREADS=1` unless the user chose otherwise, and use the second core at
//! a coarser grain (e.g. actor and critic passes in parallel).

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
mod microkernel;
mod kernels;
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
