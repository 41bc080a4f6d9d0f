//! The scalarising wrapper: an `m`-objective vector env seen as a 1-objective one.

use crate::{EnvError, EnvSpec, Episode, VecEnv};

/// Wraps an `m`-objective [`VecEnv`] and rewards `R = Σ_j w_j R_j`.
///
/// The wrapped env's per-objective episode returns are kept: they are appended to each
/// episode's metrics as `return/<objective>`, so an evaluation of an agent trained on the
/// scalarised env still reports every objective.
pub struct Scalarised {
    inner: Box<dyn VecEnv>,
    weights: Vec<f32>,
    spec: EnvSpec,
    rewards: Vec<f32>,
    episodes: Vec<Episode>,
}

impl Scalarised {
    /// `weights` has one entry per objective of `inner`, in its objective order.
    pub fn new(inner: Box<dyn VecEnv>, weights: Vec<f32>) -> Self {
        let inner_spec = inner.spec();
        assert_eq!(
            weights.len(),
            inner_spec.num_objectives(),
            "one weight per objective"
        );
        let mut spec = inner_spec.clone();
        spec.objectives = vec!["reward".to_string()];
        spec.metrics
            .extend(inner_spec.objectives.iter().map(|o| format!("return/{o}")));
        let n = inner.num_envs();
        Scalarised {
            inner,
            weights,
            spec,
            rewards: vec![0.0; n],
            episodes: Vec::new(),
        }
    }

    pub fn weights(&self) -> &[f32] {
        &self.weights
    }
}

impl VecEnv for Scalarised {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.inner.num_envs()
    }

    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        self.inner.reset(seed)
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        self.inner.step(actions)?;
        let m = self.weights.len();
        for (r, raw) in self.rewards.iter_mut().zip(self.inner.rewards().chunks(m)) {
            *r = raw.iter().zip(&self.weights).map(|(x, w)| x * w).sum();
        }
        Ok(())
    }

    fn observations(&self) -> &[f32] {
        self.inner.observations()
    }

    fn rewards(&self) -> &[f32] {
        &self.rewards
    }

    fn terminated(&self) -> &[bool] {
        self.inner.terminated()
    }

    fn truncated(&self) -> &[bool] {
        self.inner.truncated()
    }

    fn final_observation(&self, i: usize) -> &[f32] {
        self.inner.final_observation(i)
    }

    fn drain_episodes(&mut self, out: &mut Vec<Episode>) {
        self.episodes.clear();
        self.inner.drain_episodes(&mut self.episodes);
        for mut ep in self.episodes.drain(..) {
            // The undiscounted return is linear in the rewards.
            let scalar = ep
                .returns
                .iter()
                .zip(&self.weights)
                .map(|(g, w)| g * *w as f64)
                .sum();
            ep.metrics.extend(ep.returns.iter().copied());
            ep.returns = vec![scalar];
            out.push(ep);
        }
    }

    fn record_step_info(&mut self, on: bool) {
        self.inner.record_step_info(on)
    }

    fn step_info(&self) -> &[f64] {
        self.inner.step_info()
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        self.inner.save_state()
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        self.inner.load_state(bytes)
    }
}
