//! The env that acts on the policy's mean beside the rollout (`lppo.mean_action_estimate`, on
//! a continuous action space): one env of the same problem, stepped as many steps per update
//! as each env of the rollout, on the policy's mean action, with the observation normaliser
//! read but not updated and no random draw. Its episodes are what the policy does without its
//! exploration noise — a second measurement for the constraint rule's settle — and nothing of
//! it reaches the rollout, the PPO update or the random stream: the sampled run is the one it
//! would be without it.

use se_env::{Episode, VecEnv};

use crate::discounted::{self, DiscountedReturns};
use crate::policy::{Policy, PolicyWorkspace};
use crate::TrainError;

/// The mean-action env and the discounted returns of the episode under way in it (its
/// undiscounted returns are the vector env's own episode records).
pub(crate) struct MeanActionEnv {
    env: Box<dyn VecEnv>,
    progress: MeanActionProgress,
    /// Scratch: the normalised observation, the action and its log-probability, the ended
    /// episode's discounted sums and the drained episode records.
    obs: Vec<f32>,
    action: Vec<f32>,
    env_action: Vec<f32>,
    log_prob: [f32; 1],
    ended: Vec<Vec<f64>>,
    drained: Vec<Episode>,
}

/// What a checkpoint keeps of the mean-action env besides the env's own state (`mean_env.bin`,
/// which holds the undiscounted returns of the episode under way): its discounted returns, so
/// a resumed run measures what an uninterrupted one would.
#[derive(Clone, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct MeanActionProgress {
    pub discounted: DiscountedReturns,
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
            progress: MeanActionProgress {
                discounted: DiscountedReturns::new(1, m),
            },
            obs: Vec::new(),
            action: vec![0.0; a],
            env_action: vec![0.0; a],
            log_prob: [0.0],
            ended: vec![Vec::new()],
            drained: Vec::new(),
        })
    }

    /// The env's state and the episode under way, for a checkpoint; `None` where the env
    /// cannot save its state (a resumed run then starts it afresh).
    pub fn save(&self) -> Option<(Vec<u8>, MeanActionProgress)> {
        Some((self.env.save_state()?, self.progress.clone()))
    }

    /// Restores what [`Self::save`] kept.
    pub fn restore(
        &mut self,
        bytes: &[u8],
        progress: &MeanActionProgress,
    ) -> Result<(), TrainError> {
        if !progress
            .discounted
            .fits(1, self.env.spec().num_objectives())
        {
            return Err(TrainError::Config(
                "the checkpoint's mean-action returns do not fit this env's objectives".into(),
            ));
        }
        self.env.load_state(bytes).map_err(TrainError::Env)?;
        self.progress = progress.clone();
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
        let m = self.env.spec().num_objectives();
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
            let done = self.env.terminated()[0] || self.env.truncated()[0];
            self.progress
                .discounted
                .step(rewards, &[done], gamma, &mut self.ended);
            self.env.drain_episodes(&mut self.drained);
            out.undiscounted
                .extend(self.drained.iter().map(|e| e.returns.clone()));
            out.discounted
                .extend(discounted::of_episodes(&self.drained, &mut self.ended, m));
            self.drained.clear();
        }
        Ok(out)
    }
}
