//! The Gymnasium bridge: Python environments as [`se_env::VecEnv`]s.
//!
//! `gym:<id>` on the command line becomes a [`GymVecEnv`]: `W` Python worker processes, each
//! hosting `n` Gymnasium envs, driven over a length-prefixed little-endian binary protocol on
//! their stdin/stdout ([`protocol`] documents every message). The worker is the Python file
//! `python/safe_embed/worker.py`, compiled into the binary, so it needs nothing installed but
//! gymnasium and numpy.
//!
//! * Making envs: `gymnasium.make`, or a package's own adapter from the worker's one table
//!   (`ADAPTERS`, keyed by module): Safety-Gymnasium's envs are made with
//!   `safety_gymnasium.make`, read from its 6-tuple step and report their episode cost.
//! * Objectives: an array reward (MO-Gymnasium) is a vector of objectives; Safety-Gymnasium's
//!   6-tuple step and `info["cost"]` give `safety = −cost`, `task = reward`; `info:key1,key2`
//!   reads named info keys ([`GymConfig::objectives_from`]). Names come from the env's
//!   `objective_names` attribute when it has one, else `obj0, obj1, …` (vector rewards) or
//!   `reward` (scalar ones); [`GymConfig::objective_names`] renames them.
//! * Episode metrics: an env may name them in an `episode_metric_names` attribute and report
//!   them in `info["episode_metrics"]` on the step that ends an episode (the MetaDrive adapter
//!   reports the native `drive:` metrics); otherwise there are none.
//! * Step info (what `eval --trajectories` records per step): names in a `step_info_names`
//!   attribute, values in `info["step_info"]` on every step (the MetaDrive adapter reports the
//!   native simulator's pose, road coordinates, soft terms, flags and action, in its frame).
//! * Spaces: Box and Discrete actions; Box observations (Dict, Tuple and Discrete observations
//!   are flattened with `gymnasium.spaces.flatten`).
//! * Failures: a worker that raises, dies or stops answering for [`GymConfig::timeout_s`] is a
//!   [`GymError`] carrying its traceback or stderr and the env id; NaN/inf observations or
//!   rewards are [`se_env::EnvError::NonFinite`] with the env index and step. Workers never
//!   outlive their [`GymVecEnv`], nor this process however it ends (`kill -9` included: see
//!   [`spawn`]). After [`set_interrupt_flag`]'s flag goes up, a worker that does not answer
//!   within [`INTERRUPT_GRACE`] is killed ([`GymError::Interrupted`]), so Ctrl-C or SIGTERM
//!   during a hang ends the program promptly.
//! * State: a Python env cannot be checkpointed; resuming a run means freshly reset envs.
//! * [`bench_bridge`] measures the bridge with 1, 2, 4, … workers against a plain Python loop
//!   over the same envs.

mod bench;
mod config;
mod error;
mod interrupt;
pub mod protocol;
pub mod spawn;
mod vec_env;
mod worker;

pub use bench::{bench_bridge, BridgeBenchReport};
pub use config::{python_from_env, python_has, GymConfig};
pub use error::GymError;
pub use interrupt::{set_interrupt_flag, INTERRUPT_GRACE};
pub use vec_env::GymVecEnv;
pub use worker::WORKER_SOURCE;
