//! One training run, start to finish, as the `safe-embed` commands and the embedding pipeline
//! use it: [`config`] resolves the run's TOML from its layers, [`registry`] turns env names into
//! vector envs, [`train`] drives a run (logs, checkpoints, Ctrl-C, summary), [`evaluate`]
//! evaluates a saved policy, [`validation`] chooses the policy a run reports.

pub mod config;
pub mod evaluate;
pub mod registry;
pub mod train;
pub mod validation;

pub use config::{Algo, RunConfig};
pub use train::{train, Summary, TrainOptions, TrainOutcome};
