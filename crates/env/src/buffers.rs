//! The buffers a vector env's step writes and its reader reads: one row per env of
//! observations, final observations, rewards, the two end flags and step info. Every back end
//! ([`crate::NativeVecEnv`], the Python bridge) keeps one [`StepBuffers`] and answers the
//! [`crate::VecEnv`] accessors from it ([`step_buffer_accessors!`](crate::step_buffer_accessors)).

use crate::EnvSpec;

/// The [`crate::VecEnv`] accessors of a back end that keeps its step's results in the
/// [`StepBuffers`] field `$buf`: `observations`, `rewards`, `terminated`, `truncated`,
/// `final_observation` and `step_info`, written inside the back end's `impl VecEnv` block.
#[macro_export]
macro_rules! step_buffer_accessors {
    ($buf:ident) => {
        fn observations(&self) -> &[f32] {
            &self.$buf.obs
        }

        fn rewards(&self) -> &[f32] {
            &self.$buf.rewards
        }

        fn terminated(&self) -> &[bool] {
            &self.$buf.terminated
        }

        fn truncated(&self) -> &[bool] {
            &self.$buf.truncated
        }

        fn final_observation(&self, i: usize) -> &[f32] {
            self.$buf.final_observation(i)
        }

        fn step_info(&self) -> &[f64] {
            self.$buf.step_info()
        }
    };
}

/// One step's results for `num_envs` envs, each buffer `num_envs` rows wide.
#[derive(Clone, Debug)]
pub struct StepBuffers {
    /// `num_envs × obs_dim` current observations.
    pub obs: Vec<f32>,
    /// `num_envs × obs_dim`: the observation each env's episode ended on at the last step.
    pub final_obs: Vec<f32>,
    /// `num_envs × num_objectives` rewards of the last step.
    pub rewards: Vec<f32>,
    pub terminated: Vec<bool>,
    pub truncated: Vec<bool>,
    /// `num_envs` rows of [`StepBuffers::info_stride`] values: the step info of the last step
    /// (the first `step_info` of each row; a row has at least one value, so that the buffer
    /// can be cut into per-env chunks even when the env reports none).
    pub info: Vec<f64>,
    obs_dim: usize,
    step_info: usize,
}

impl StepBuffers {
    /// Zeroed buffers for `num_envs` envs of `spec`.
    pub fn new(spec: &EnvSpec, num_envs: usize) -> StepBuffers {
        let (d, m, k) = (spec.obs_dim(), spec.num_objectives(), spec.step_info.len());
        StepBuffers {
            obs: vec![0.0; num_envs * d],
            final_obs: vec![0.0; num_envs * d],
            rewards: vec![0.0; num_envs * m],
            terminated: vec![false; num_envs],
            truncated: vec![false; num_envs],
            info: vec![0.0; num_envs * k.max(1)],
            obs_dim: d,
            step_info: k,
        }
    }

    pub fn num_envs(&self) -> usize {
        self.terminated.len()
    }

    /// Values per row of [`StepBuffers::info`]: the step-info width, at least one.
    pub fn info_stride(&self) -> usize {
        self.step_info.max(1)
    }

    /// Env `i`'s final observation (meaningful where `terminated[i] || truncated[i]`).
    pub fn final_observation(&self, i: usize) -> &[f32] {
        &self.final_obs[i * self.obs_dim..(i + 1) * self.obs_dim]
    }

    /// `num_envs × step_info` values of the last step, rows packed.
    pub fn step_info(&self) -> &[f64] {
        &self.info[..self.num_envs() * self.step_info]
    }

    /// After a reset: no env has ended.
    pub fn clear_flags(&mut self) {
        self.terminated.iter_mut().for_each(|t| *t = false);
        self.truncated.iter_mut().for_each(|t| *t = false);
    }
}
