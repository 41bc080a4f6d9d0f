//! Reinforcement learning with ranked objectives: the rollout buffer, per-objective GAE, the
//! PPO trainer and its lexicographic extension LPPO, evaluation and checkpoints.
//!
//! * [`buffer`] — what a rollout holds, and GAE per objective.
//! * [`policy`] — the actor-critic and its normalisers.
//! * [`lagrange`] — lexicographic coefficients and multiplier updates.
//! * [`trainer`] — the training loop (PPO is LPPO with one objective).
//! * [`eval`] — evaluation episodes and their summary.
//! * [`checkpoint`] — saving and resuming.

pub mod buffer;
pub mod checkpoint;
mod config;
pub mod episodes;
pub mod eval;
pub mod lagrange;
mod lexicographic;
mod loss;
mod optimise;
pub mod policy;
pub mod progress;
mod rollout;
mod state;
pub mod trainer;

pub use config::{Activation, LrSchedule, PpoConfig};
pub use lagrange::{Combine, LppoConfig, Signal};
pub use policy::Policy;
pub use progress::Records;
pub use trainer::{TrainConfig, Trainer};

/// Why training stopped early.
#[derive(Debug, thiserror::Error)]
pub enum TrainError {
    #[error("configuration: {0}")]
    Config(String),
    #[error("environment: {0}")]
    Env(#[from] se_env::EnvError),
    #[error("non-finite {what} at update {update}: training stopped; the last checkpoint is kept")]
    NonFinite { what: String, update: u64 },
    #[error("checkpoint {0}")]
    Checkpoint(String),
}
