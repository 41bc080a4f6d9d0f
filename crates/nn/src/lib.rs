//! `se-nn`: a small, fast MLP engine for the PPO/LPPO learner. It knows nothing about RL.
//!
//! * [`Mlp`] — dense layers over `matrixmultiply` sgemm with a fused bias+activation pass, one
//!   flat parameter buffer, forward/backward with a reusable [`MlpCache`].
//! * [`dist`] — Gaussian and categorical policy heads (log-probabilities, entropies, their
//!   gradients, sampling).
//! * [`Adam`], [`clip_grad_norm`] — the optimiser and global gradient-norm clipping.
//! * [`RunningNorm`] — running mean/variance observation normaliser.
//! * [`io`] — atomic safetensors save/load of named f32 tensors.
//! * [`bench`] — the learner benchmark (update rate against raw sgemm rate).

mod activation;
mod adam;
pub mod bench;
mod clip;
pub mod dist;
mod error;
mod gemm;
mod init;
pub mod io;
mod mlp;
mod norm;
mod random;

pub use activation::{fast_tanh, Activation};
pub use adam::Adam;
pub use clip::clip_grad_norm;
pub use error::NnError;
pub use init::orthogonal;
pub use mlp::{Mlp, MlpCache};
pub use norm::RunningNorm;

/// Named tensors: name → (shape, row-major f32 data).
pub type TensorMap = std::collections::BTreeMap<String, (Vec<usize>, Vec<f32>)>;
