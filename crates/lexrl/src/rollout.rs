//! Rollout collection: run the policy in the vector env for `n_steps`, store what happened in
//! the [`RolloutBuffer`], and finish it with per-objective GAE (Stable-Baselines3's
//! `collect_rollouts`). Also the held exploration noise of `ppo.noise_repeat`.

use rand_chacha::ChaCha8Rng;
use se_env::{Episode, VecEnv};

use crate::buffer::RolloutBuffer;
use crate::discounted::{self, DiscountedReturns};
use crate::policy::{ActionHead, Policy, PolicyWorkspace};
use crate::{PpoConfig, TrainError};

/// The vector env and the buffer a rollout fills.
pub(crate) struct Collector {
    pub env: Box<dyn VecEnv>,
    pub buffer: RolloutBuffer,
    /// Scratch for episodes drained from the env each step.
    finished: Vec<Episode>,
}

impl Collector {
    pub fn new(env: Box<dyn VecEnv>, buffer: RolloutBuffer) -> Self {
        Collector {
            env,
            buffer,
            finished: Vec::new(),
        }
    }

    /// Runs the actor's policy in the envs for `cfg.n_steps`, filling the buffer (observations
    /// as the policy saw them, sampled actions, log-probabilities, values, rewards with
    /// time-limit bootstraps, dones) and its GAE advantages and returns. Updates the observation
    /// and value normalisers and advances the actor's sampling state and env-step count.
    pub fn collect(&mut self, actor: Actor<'_>, cfg: &PpoConfig) -> Result<Rollout, TrainError> {
        let Actor {
            policy,
            ws,
            rng,
            noise,
            env_steps,
            mut discounted,
            mean_envs,
        } = actor;
        let mut discounted_out = Vec::new();
        let (env, buffer) = (&mut self.env, &mut self.buffer);
        env.set_training_progress(*env_steps);
        let spec = env.spec();
        let (n, d, a, m) = (
            cfg.num_envs,
            spec.obs_dim(),
            spec.action_dim(),
            spec.num_objectives(),
        );
        let gamma = cfg.gamma as f32;
        let mut episodes = Vec::new();
        let mut norm_obs = Vec::new();
        let mut env_actions = vec![0.0f32; n * a];
        let mut final_value = vec![0.0f32; m];
        let mut ended = vec![Vec::new(); n];
        let mut done = vec![false; n];
        for t in 0..cfg.n_steps {
            let raw = env.observations();
            check_finite(raw, "observation", *env_steps)?;
            if let Some(norm) = &mut policy.obs_norm {
                norm.update(raw, n);
            }
            policy.normalize_obs(raw, &mut norm_obs);
            let rows = t * n..(t + 1) * n;
            buffer.obs[rows.start * d..rows.end * d].copy_from_slice(&norm_obs);
            let repeat = cfg.noise_repeat;
            let actions = &mut buffer.actions[rows.start * a..rows.end * a];
            let log_probs = &mut buffer.log_probs[rows.clone()];
            let gaussian = matches!(policy.head, ActionHead::Gaussian { .. });
            let held = repeat > 1 && gaussian && {
                noise.refresh(repeat, rng);
                policy.act_with_noise(&norm_obs, n, ws, &noise.values, actions, log_probs)
            };
            if !held {
                policy.act(&norm_obs, n, ws, Some(&mut *rng), actions, log_probs);
            }
            // The first `mean_envs` envs act on the mean (their samples, drawn above, keep the
            // random stream the same); the learner leaves their rows out.
            for i in 0..mean_envs.min(n) {
                policy.act(
                    &norm_obs[i * d..(i + 1) * d],
                    1,
                    ws,
                    None,
                    &mut actions[i * a..(i + 1) * a],
                    &mut log_probs[i..i + 1],
                );
            }
            policy.values(
                &norm_obs,
                n,
                ws,
                &mut buffer.values[rows.start * m..rows.end * m],
            );
            policy.env_action(
                &buffer.actions[rows.start * a..rows.end * a],
                &mut env_actions,
            );
            env.step(&env_actions).map_err(TrainError::Env)?;
            *env_steps += n as u64;
            let rewards = env.rewards();
            check_finite(rewards, "reward", *env_steps)?;
            buffer.rewards[rows.start * m..rows.end * m].copy_from_slice(rewards);
            if let Some(d) = discounted.as_deref_mut() {
                for (i, done) in done.iter_mut().enumerate() {
                    *done = env.terminated()[i] || env.truncated()[i];
                }
                d.step(rewards, &done, cfg.gamma, &mut ended);
            }
            for i in 0..n {
                let (term, trunc) = (env.terminated()[i], env.truncated()[i]);
                buffer.dones[rows.start + i] = term || trunc;
                if trunc {
                    // Time limit: the episode goes on in principle; bootstrap its value.
                    let mut fo = Vec::new();
                    policy.normalize_obs(env.final_observation(i), &mut fo);
                    policy.values(&fo, 1, ws, &mut final_value);
                    let row = (rows.start + i) * m;
                    for (r, v) in buffer.rewards[row..row + m].iter_mut().zip(&final_value) {
                        *r += gamma * v;
                    }
                }
            }
            if repeat > 1 {
                let (term, trunc) = (env.terminated(), env.truncated());
                noise.advance((0..n).map(|i| term[i] || trunc[i]));
            }
            env.drain_episodes(&mut self.finished);
            if discounted.is_some() {
                discounted_out.extend(discounted::of_episodes(&self.finished, &mut ended, m));
            }
            episodes.append(&mut self.finished);
        }
        policy.normalize_obs(env.observations(), &mut norm_obs);
        let mut last_values = vec![0.0; n * m];
        policy.values(&norm_obs, n, ws, &mut last_values);
        buffer.compute_gae(&last_values, cfg.gamma, cfg.gae_lambda);
        if let Some(norm) = &mut policy.value_norm {
            norm.update(&buffer.returns, buffer.len());
        }
        Ok(Rollout {
            episodes,
            discounted: discounted_out,
        })
    }
}

/// What a rollout runs and advances: the policy (its normalisers learn from the rollout) and
/// its workspace, the sampling state, the run's env-step count and, for LPPO, the discounted
/// returns of the episodes under way (see [`crate::discounted`]).
pub(crate) struct Actor<'a> {
    pub policy: &'a mut Policy,
    pub ws: &'a mut PolicyWorkspace,
    pub rng: &'a mut ChaCha8Rng,
    pub noise: &'a mut HeldNoise,
    pub env_steps: &'a mut u64,
    pub discounted: Option<&'a mut DiscountedReturns>,
    /// How many of the first envs act on the policy's mean instead of a sample
    /// (`lppo.mean_action_envs`; 0 for PPO).
    pub mean_envs: usize,
}

/// What a rollout gives besides its buffer: the episodes that finished, in the order they
/// finished, and (with [`Actor::discounted`]) their discounted returns from their first step in
/// the same order.
pub(crate) struct Rollout {
    pub episodes: Vec<Episode>,
    pub discounted: Vec<Vec<f64>>,
}

/// Each env's standard-normal exploration noise and how many steps it has been held
/// (see `PpoConfig::noise_repeat`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct HeldNoise {
    pub values: Vec<f32>,
    pub age: Vec<usize>,
}

impl HeldNoise {
    pub fn new(num_envs: usize, action_dim: usize) -> Self {
        HeldNoise {
            values: vec![0.0; num_envs * action_dim],
            age: vec![0; num_envs],
        }
    }

    /// Redraws the noise of every env whose draw is `repeat` steps old (or new).
    fn refresh(&mut self, repeat: usize, rng: &mut ChaCha8Rng) {
        let a = self.values.len() / self.age.len().max(1);
        for (i, age) in self.age.iter().enumerate() {
            if age % repeat == 0 {
                for e in &mut self.values[i * a..(i + 1) * a] {
                    *e = se_nn::standard_normal(rng) as f32;
                }
            }
        }
    }

    /// One step later; an env whose episode ended draws afresh next step.
    fn advance(&mut self, dones: impl Iterator<Item = bool>) {
        for (age, done) in self.age.iter_mut().zip(dones) {
            *age = if done { 0 } else { *age + 1 };
        }
    }
}

fn check_finite(x: &[f32], what: &str, step: u64) -> Result<(), TrainError> {
    if x.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(TrainError::NonFinite {
            what: format!("{what} from the environment (env step {step})"),
            update: 0,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;

    #[test]
    fn noise_is_held_for_repeat_steps_and_redrawn_after_an_episode_ends() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let mut noise = HeldNoise::new(2, 3);
        let mut seen = Vec::new();
        for t in 0..7 {
            noise.refresh(3, &mut rng);
            seen.push(noise.values.clone());
            // Env 1's episode ends after step 1.
            noise.advance([false, t == 1].into_iter());
        }
        let env = |k: usize, t: usize| seen[t][k * 3..(k + 1) * 3].to_vec();
        // Env 0: draws at steps 0, 3, 6.
        assert_eq!(env(0, 0), env(0, 2));
        assert_ne!(env(0, 2), env(0, 3));
        assert_eq!(env(0, 3), env(0, 5));
        assert_ne!(env(0, 5), env(0, 6));
        // Env 1: draws at 0, then at 2 (new episode), then at 5.
        assert_eq!(env(1, 0), env(1, 1));
        assert_ne!(env(1, 1), env(1, 2));
        assert_eq!(env(1, 2), env(1, 4));
        assert_ne!(env(1, 4), env(1, 5));
    }
}
