//! One training run, start to finish, as the `safe-embed` commands and the embedding pipeline
//! use it. The modules depend on each other one way, in this order:
//!
//! * [`weights`] — reward weights (`safety=5.7,task=1`), parsed once;
//! * [`hints`] — "did you mean …?" for unknown keys and env names;
//! * [`config`] — the run config's sections as types, and the checks on their values (every
//!   count within its bound among them);
//! * [`limits`] — the memory a run of a config needs, against the machine's;
//! * [`families`] — the env families (toys, `drive:`, `gym:`): one file each in `families/`,
//!   and the hooks through which the rest of the workspace asks about an env name;
//! * [`layers`] — defaults → the env's preset → file → `--set` → flags, resolved into a config;
//! * [`flags`] — the command-line flags of a run, each defined once;
//! * [`registry`] — env names → vector envs (raw, evaluation, training);
//! * [`selection`] — choosing the policy a run reports from candidates saved during training;
//! * [`resume`] — which checkpoint a resumed run continues from (the newest that loads);
//! * [`horizon`] — the warning for a run whose episodes were all cut by a time limit at one
//!   step (a horizon that should have ended them);
//! * [`train`] — a run: logs, checkpoints, Ctrl-C and SIGTERM, the run-directory lock, the
//!   final evaluation, the summary;
//! * [`evaluate`] — evaluating a saved policy on its own env or a compatible one.

pub mod config;
pub mod evaluate;
pub mod families;
pub mod flags;
pub mod hints;
pub mod horizon;
pub mod layers;
pub mod limits;
pub mod registry;
pub mod resume;
pub mod selection;
pub mod train;
pub mod weights;

pub use config::{Algo, RunConfig};
pub use flags::RunFlags;
pub use train::{train, InitFrom, Summary, TrainOptions, TrainOutcome};
pub use weights::Weights;
