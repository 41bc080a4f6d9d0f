//! What an environment tells its users about itself.

use crate::Space;

/// The static description of an environment.
#[derive(Clone, Debug, PartialEq)]
pub struct EnvSpec {
    /// The name it was made from, e.g. `drive:turns` or `pendulum`.
    pub name: String,
    /// Always a box: observations are flat vectors of `f32`.
    pub observation: Space,
    pub action: Space,
    /// One name per reward component; a 1-objective env calls its objective `reward`.
    pub objectives: Vec<String>,
    /// Names of the per-episode metrics the env reports (see [`crate::Env::episode_metrics`]).
    pub metrics: Vec<String>,
    /// Names of the per-step quantities the env reports (see [`crate::Env::step_info`]).
    pub step_info: Vec<String>,
    /// The time limit after which episodes are truncated, if any.
    pub max_episode_steps: Option<usize>,
}

impl EnvSpec {
    pub fn obs_dim(&self) -> usize {
        self.observation.flat_dim()
    }

    pub fn action_dim(&self) -> usize {
        self.action.flat_dim()
    }

    pub fn num_objectives(&self) -> usize {
        self.objectives.len()
    }

    /// Index of the objective called `name`.
    pub fn objective_index(&self, name: &str) -> Option<usize> {
        self.objectives.iter().position(|o| o == name)
    }

    /// Index of the episode metric called `name`.
    pub fn metric_index(&self, name: &str) -> Option<usize> {
        self.metrics.iter().position(|o| o == name)
    }
}
