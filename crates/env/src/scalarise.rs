//! The scalarising wrapper: an `m`-objective vector env seen as a 1-objective one, optionally
//! with a warm-up of its weights.

use crate::{EnvError, EnvSpec, Episode, VecEnv};

/// Wraps an `m`-objective [`VecEnv`] and rewards `R = Σ_j w_j R_j`.
///
/// The wrapped env's per-objective episode returns are kept: they are appended to each
/// episode's metrics as `return/<objective>`, so an evaluation of an agent trained on the
/// scalarised env still reports every objective.
///
/// **Weight warm-up** ([`Scalarised::with_warmup`]): for the first `hold` env steps of training
/// the weight of every objective but the last (in a ranked env, the task) is 0, over the next
/// `ramp` steps it grows linearly to its value, and from then on the reward is `Σ_j w_j R_j`
/// exactly. A continuation
/// method for rewards whose penalties are so large that a young, noisy policy learns to do
/// nothing (the driving env's −2000 crash term): the policy first becomes competent at the
/// task, then the penalties reach their designed size. Episode returns are always reported
/// with the designed weights, so logs measure the designed reward. The schedule follows the
/// trainer's step count ([`VecEnv::set_training_progress`], told before every rollout), so it
/// survives a resume.
pub struct Scalarised {
    inner: Box<dyn VecEnv>,
    weights: Vec<f32>,
    /// The weights in force now (equal to `weights` unless warming up).
    current: Vec<f32>,
    /// Warm-up: env steps at weight 0, then env steps of linear growth.
    hold: u64,
    ramp: u64,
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
            current: weights.clone(),
            weights,
            hold: 0,
            ramp: 0,
            spec,
            rewards: vec![0.0; n],
            episodes: Vec::new(),
        }
    }

    /// Holds every weight but the last at 0 for `hold` env steps, then grows them linearly to
    /// their values over `ramp` env steps (see the type's doc).
    pub fn with_warmup(mut self, hold: u64, ramp: u64) -> Self {
        self.hold = hold;
        self.ramp = ramp;
        self.set_training_progress(0);
        self
    }

    /// The designed weights.
    pub fn weights(&self) -> &[f32] {
        &self.weights
    }

    /// The weights in force now.
    pub fn current_weights(&self) -> &[f32] {
        &self.current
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
            *r = raw.iter().zip(&self.current).map(|(x, w)| x * w).sum();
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

    fn set_training_progress(&mut self, env_steps: u64) {
        self.inner.set_training_progress(env_steps);
        let ramp = if env_steps < self.hold {
            0.0
        } else if self.ramp == 0 {
            1.0
        } else {
            ((env_steps - self.hold) as f64 / self.ramp as f64).min(1.0) as f32
        };
        let last = self.weights.len().saturating_sub(1);
        for (j, (c, w)) in self.current.iter_mut().zip(&self.weights).enumerate() {
            *c = if j == last { *w } else { w * ramp };
        }
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        self.inner.load_state(bytes)
    }
}
