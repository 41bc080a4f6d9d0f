//! The one contract every environment implements and every trainer consumes.
//!
//! An environment here is *multi-objective*: each step returns a reward **vector** with one entry
//! per named objective (`["safety", "task"]`, say). Which objective ranks above which is training
//! configuration, not a property of the environment.
//!
//! * [`Env`] — a single environment, stepped by one thread, writing into caller-owned buffers so
//!   that the hot loop allocates nothing.
//! * [`VecEnv`] — `N` copies stepped together with auto-reset; [`NativeVecEnv`] runs native
//!   [`Env`]s in parallel with rayon and gathers results in a fixed order, so runs are
//!   bit-for-bit reproducible whatever the thread count. Other back ends (the Python bridge)
//!   implement [`VecEnv`] directly; every back end keeps its step results in one
//!   [`StepBuffers`].
//! * [`Scalarised`] — turns an `m`-objective vector env into a 1-objective one with
//!   `R = Σ_j w_j R_j`, keeping each objective's episode return as an episode metric.

mod buffers;
mod episode;
mod scalarise;
mod space;
mod spec;
pub mod state;
mod vector;

pub use buffers::StepBuffers;
pub use episode::Episode;
pub use scalarise::Scalarised;
pub use space::Space;
pub use spec::EnvSpec;
pub use vector::{seed_for_env, NativeVecEnv, VecEnv};

/// How a step ended, in Gymnasium's sense.
///
/// `terminated`: the episode reached a terminal state (crash, goal); its value beyond is zero.
/// `truncated`: the episode was cut by a time limit; the value of the last state is bootstrapped.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct Status {
    pub terminated: bool,
    pub truncated: bool,
}

impl Status {
    pub const RUNNING: Status = Status {
        terminated: false,
        truncated: false,
    };

    pub fn done(self) -> bool {
        self.terminated || self.truncated
    }
}

/// A single multi-objective environment.
///
/// Buffers are owned by the caller: `obs` has `spec().obs_dim()` entries, `reward` has
/// `spec().num_objectives()`, `action` has `spec().action.flat_dim()` (a discrete action is one
/// value holding the index). Continuous actions arrive already clipped to the action box, but an
/// implementation must not misbehave on values outside it.
pub trait Env: Send {
    fn spec(&self) -> &EnvSpec;

    /// Starts a new episode. `Some(seed)` re-seeds the environment's random generator
    /// (Gymnasium's `reset(seed=…)`); `None` continues its stream.
    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]);

    /// Applies `action`, writes the next observation and the reward vector.
    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status;

    /// Per-episode metrics (`spec().metrics` names them) of the episode the last step ended.
    /// Called once per finished episode, before the next reset. Use `f64::NAN` for "not
    /// applicable" (e.g. steps to goal when the goal was not reached): aggregators skip NaNs.
    fn episode_metrics(&self, out: &mut [f64]) {
        debug_assert!(
            out.is_empty(),
            "env declares metrics but does not report them"
        );
    }

    /// Per-step quantities (`spec().step_info` names them) of the last step: positions, reward
    /// components, flags. Only called when someone records them (evaluation, trajectories).
    fn step_info(&self, out: &mut [f64]) {
        debug_assert!(
            out.is_empty(),
            "env declares step info but does not report it"
        );
    }

    /// The env's whole dynamic state (including its random generator), for exact resume of a
    /// training run. `None` if the env cannot save it; then a resumed run resets its envs.
    fn save_state(&self) -> Option<Vec<u8>> {
        None
    }

    /// Restores what [`Env::save_state`] wrote.
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), String> {
        Err(format!(
            "environment {} cannot restore a saved state",
            self.spec().name
        ))
    }
}

/// Errors a vector environment can raise. Native environments never fail; a bridged one
/// (a Python worker) can.
#[derive(Debug, thiserror::Error)]
pub enum EnvError {
    #[error("{0}")]
    Backend(String),
    #[error("environment {env} returned a non-finite {what} at step {step}")]
    NonFinite {
        env: usize,
        what: &'static str,
        step: u64,
    },
}
