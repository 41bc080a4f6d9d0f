//! The env that acts on the policy's mean beside the rollout (`lppo.mean_action_estimate`, on
//! a continuous action space): one env of the same problem, stepped as many steps per update
//! as each env of the rollout, on the policy's mean action, with the observation normaliser
//! read but not updated and no random draw. Its episodes are what the policy does without its
//! exploration noise — a second measurement for the constraint rule's settle — and nothing of
//! it reaches the rollout, the PPO update or the random stream: the sampled run is the one it
//! would be without it.

use se_env::VecEnv;

use crate::policy::{Policy, PolicyWorkspace};
use crate::TrainError;

/// The mean-action env and the returns of the episode under way in it.
pub(crate) struct MeanActionEnv {
    env: Box<dyn VecEnv>,
    undiscounted: Vec<f64>,
    discounted: Vec<f64>,
    /// `γ^t` at the episode's current step.
    discount: f64,
    /// Scratch: the normalised observation, the action and its log-probability.
    obs: Vec<f32>,
    action: Vec<f32>,
    env_action: Vec<f32>,
    log_prob: [f32; 1],
}

/// What a checkpoint keeps of the mean-action env besides the env's own state (`mean_env.bin`):
/// the returns of the episode under way, so a resumed run measures what an uninterrupted one
/// would.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct MeanActionProgress {
    pub undiscounted: Vec<f64>,
    pub discounted: Vec<f64>,
    pub discount: f64,
}

/// The episodes that finished in one update's steps of the mean-action env: their return
/// vectors (env objective order), undiscounted and discounted with `γ` from their first step.
#[derive(Clone, Debug, Default, PartialEq)]
pub(crate) struct MeanActionEpisodes {
    pub undiscounted: Vec<Vec<f64>>,
    pub discounted: Vec<Vec<f64>>,
}

impl MeanActionEnv {
    /// `env` (one env; refused otherwise), reset with `seed`.
    pub fn new(mut env: Box<dyn VecEnv>, seed: u64) -> Result<Self, TrainError> {
        if env.num_envs() != 1 {
            return Err(TrainError::Config(format!(
                "the mean-action env must be one env; it has {}",
                env.num_envs()
            )));
        }
        env.reset(seed).map_err(TrainError::Env)?;
        let (m, a) = (env.spec().num_objectives(), env.spec().action_dim());
        Ok(MeanActionEnv {
            env,
            undiscounted: vec![0.0; m],
            discounted: vec![0.0; m],
            discount: 1.0,
            obs: Vec::new(),
            action: vec![0.0; a],
            env_action: vec![0.0; a],
            log_prob: [0.0],
        })
    }

    /// The env's state and the episode under way, for a checkpoint; `None` where the env
    /// cannot save its state (a resumed run then starts it afresh).
    pub fn save(&self) -> Option<(Vec<u8>, MeanActionProgress)> {
        let bytes = self.env.save_state()?;
        Some((
            bytes,
            MeanActionProgress {
                undiscounted: self.undiscounted.clone(),
                discounted: self.discounted.clone(),
                discount: self.discount,
            },
        ))
    }

    /// Restores what [`Self::save`] kept.
    pub fn restore(
        &mut self,
        bytes: &[u8],
        progress: &MeanActionProgress,
    ) -> Result<(), TrainError> {
        if progress.undiscounted.len() != self.undiscounted.len()
            || progress.discounted.len() != self.discounted.len()
        {
            return Err(TrainError::Config(
                "the checkpoint's mean-action returns do not fit this env's objectives".into(),
            ));
        }
        self.env.load_state(bytes).map_err(TrainError::Env)?;
        self.undiscounted.clone_from(&progress.undiscounted);
        self.discounted.clone_from(&progress.discounted);
        self.discount = progress.discount;
        Ok(())
    }

    /// `steps` steps on `policy`'s mean action; the episodes that finished.
    pub fn run(
        &mut self,
        policy: &Policy,
        ws: &mut PolicyWorkspace,
        steps: usize,
        gamma: f64,
    ) -> Result<MeanActionEpisodes, TrainError> {
        let mut out = MeanActionEpisodes::default();
        let mut drained = Vec::new();
        for _ in 0..steps {
            policy.normalize_obs(self.env.observations(), &mut self.obs);
            policy.act(&self.obs, 1, ws, None, &mut self.action, &mut self.log_prob);
            policy.env_action(&self.action, &mut self.env_action);
            self.env.step(&self.env_action).map_err(TrainError::Env)?;
            let rewards = self.env.rewards();
            if rewards.iter().any(|r| !r.is_finite()) {
                return Err(TrainError::NonFinite {
                    what: "reward from the mean-action env".into(),
                    update: 0,
                });
            }
            for (j, &r) in rewards.iter().enumerate() {
                self.undiscounted[j] += f64::from(r);
                self.discounted[j] += self.discount * f64::from(r);
            }
            self.discount *= gamma;
            self.env.drain_episodes(&mut drained);
            drained.clear();
            if self.env.terminated()[0] || self.env.truncated()[0] {
                let m = self.undiscounted.len();
                out.undiscounted
                    .push(std::mem::replace(&mut self.undiscounted, vec![0.0; m]));
                out.discounted
                    .push(std::mem::replace(&mut self.discounted, vec![0.0; m]));
                self.discount = 1.0;
            }
        }
        Ok(out)
    }
}
