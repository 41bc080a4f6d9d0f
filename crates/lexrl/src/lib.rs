//! Reinforcement learning with ranked objectives: PPO and its lexicographic extension LPPO,
//! evaluation and checkpoints. One update ([`Trainer::update`]) reads top to bottom like
//! Stable-Baselines3's `learn()`: rollout → optimisation → multipliers → records.
//!
//! * [`trainer`] — the training loop and its public API (PPO is LPPO with one objective).
//! * `rollout` — collecting a rollout from the vector env (and held exploration noise).
//! * [`buffer`] — what a rollout holds, and GAE per objective.
//! * `optimise` — the epochs of minibatch steps: gradient clip, Adam, early stop on KL.
//! * `loss` — the PPO loss on one minibatch and its gradients (clipped surrogate, entropy,
//!   value error).
//! * `lexicographic` — LPPO's bookkeeping: priority order, the evidence handed to the
//!   multipliers, the warm-up, the reported weights.
//! * `config` — PPO's hyperparameters (`[ppo]`).
//! * [`lagrange`] — lexicographic coefficients and the multiplier rules (one file each in
//!   `lagrange/`), and LPPO's settings (`[lppo]`, `lagrange::settings`).
//! * [`progress`] — an update's named `(key, value)` records (`progress.csv`'s columns).
//! * `state` — `TrainerState`, what a checkpoint saves besides the envs.
//! * [`checkpoint`] — saving and resuming.
//! * [`policy`] — the actor-critic and its normalisers.
//! * [`episodes`] — statistics over the most recent episodes.
//! * [`eval`] — evaluation episodes and their summary.

pub mod buffer;
pub mod checkpoint;
mod config;
mod discounted;
pub mod episodes;
pub mod eval;
pub mod lagrange;
mod lexicographic;
mod loss;
mod mean_action;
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
    #[error("non-finite {what} at update {update}: training stopped")]
    NonFinite { what: String, update: u64 },
    #[error("checkpoint {0}")]
    Checkpoint(String),
}
