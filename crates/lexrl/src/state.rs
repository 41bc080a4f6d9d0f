//! [`TrainerState`]: everything about a trainer that changes as it trains — the networks,
//! their optimisers, the random generator, the counters, the recent episodes, the held
//! exploration noise and (LPPO) the multipliers. A checkpoint is this plus the envs' state;
//! everything else a trainer holds is rebuilt from its [`crate::TrainConfig`].

use rand_chacha::ChaCha8Rng;

use crate::episodes::EpisodeWindow;
use crate::lagrange::Multipliers;
use crate::optimise::Optimisers;
use crate::policy::Policy;
use crate::rollout::HeldNoise;

/// What a checkpoint saves and a resume restores (besides the envs).
pub(crate) struct TrainerState {
    pub policy: Policy,
    pub optimisers: Optimisers,
    /// The one generator of the run: initialisation, action sampling, minibatch shuffles.
    pub rng: ChaCha8Rng,
    pub updates: u64,
    pub env_steps: u64,
    /// Wall-clock seconds spent in updates, over every session of the run.
    pub wall_s: f64,
    pub window: EpisodeWindow,
    /// Held exploration noise (`ppo.noise_repeat > 1`).
    pub noise: HeldNoise,
    /// LPPO's multipliers (`None` for PPO).
    pub multipliers: Option<Multipliers>,
    /// LPPO's coefficients (env order) after each update, for the final average.
    pub coefficient_history: Vec<Vec<f64>>,
}
