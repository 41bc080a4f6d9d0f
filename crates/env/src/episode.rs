//! The record of one finished episode.

/// What a vector env reports when one of its environments finishes an episode.
#[derive(Clone, Debug, PartialEq)]
pub struct Episode {
    /// Which of the vector env's environments it was.
    pub env_index: usize,
    /// Undiscounted return of each objective, in the env's objective order.
    pub returns: Vec<f64>,
    /// Number of steps.
    pub length: usize,
    /// The env's per-episode metrics, in the order of `EnvSpec::metrics` (NaN = not applicable).
    pub metrics: Vec<f64>,
    /// Whether it ended by the time limit rather than a terminal state.
    pub truncated: bool,
}
