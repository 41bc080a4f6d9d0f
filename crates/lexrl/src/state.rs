//! [`TrainerState`]: everything about a trainer that changes as it trains — the networks,
//! their optimisers, the random generator, the counters, the recent episodes, the held
//! exploration noise and (LPPO) the multipliers, with the probe's networks where they are kept
//! for the final phase. A checkpoint is this plus the envs' state;
//! everything else a trainer holds is rebuilt from its [`crate::TrainConfig`].

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use se_env::EnvSpec;

use crate::discounted::DiscountedReturns;
use crate::episodes::EpisodeWindow;
use crate::lagrange::Multipliers;
use crate::optimise::Optimisers;
use crate::policy::Policy;
use crate::rollout::HeldNoise;
use crate::{PpoConfig, TrainConfig};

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
    /// LPPO: each env's discounted return of its current episode so far (`None` for PPO).
    pub discounted: Option<DiscountedReturns>,
    /// LPPO with `lppo.floored_from_probe`: the probe's networks, kept from its end until the
    /// settle, for a final phase on the floor to start from.
    pub probe_networks: Option<Box<Networks>>,
}

/// A policy with its optimisers, as kept aside for later.
#[derive(Clone)]
pub(crate) struct Networks {
    pub policy: Policy,
    pub optimisers: Optimisers,
}

impl TrainerState {
    /// The state at the start of a run: networks initialised from the run's seed, no
    /// updates yet, and `multipliers` (LPPO) as given.
    pub fn new(cfg: &TrainConfig, spec: &EnvSpec, multipliers: Option<Multipliers>) -> Self {
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let policy = new_policy(spec, &cfg.ppo, &mut rng);
        TrainerState {
            optimisers: Optimisers::for_policy(&policy),
            noise: HeldNoise::new(cfg.ppo.num_envs, policy.action_dim()),
            policy,
            rng,
            updates: 0,
            env_steps: 0,
            wall_s: 0.0,
            window: EpisodeWindow::new(20),
            discounted: multipliers
                .as_ref()
                .map(|_| DiscountedReturns::new(cfg.ppo.num_envs, spec.num_objectives())),
            multipliers,
            coefficient_history: Vec::new(),
            probe_networks: None,
        }
    }

    /// Fresh networks and optimisers, drawn from the run's generator (LPPO's restart, when the
    /// multiplier rule calls for one: `crate::lagrange::Rule::restart`); everything else is
    /// kept.
    pub fn restart_networks(&mut self, spec: &EnvSpec, ppo: &PpoConfig) {
        self.policy = new_policy(spec, ppo, &mut self.rng);
        self.optimisers = Optimisers::for_policy(&self.policy);
    }

    /// Keeps a copy of the networks as they are now (the probe's, at its end).
    pub fn keep_probe_networks(&mut self) {
        self.probe_networks = Some(Box::new(Networks {
            policy: self.policy.clone(),
            optimisers: self.optimisers.clone(),
        }));
    }

    /// The kept probe networks take over (`lppo.floored_from_probe`); whether there were any.
    pub fn resume_probe_networks(&mut self) -> bool {
        match self.probe_networks.take() {
            Some(kept) => {
                self.policy = kept.policy;
                self.optimisers = kept.optimisers;
                true
            }
            None => false,
        }
    }
}

fn new_policy(spec: &EnvSpec, ppo: &PpoConfig, rng: &mut ChaCha8Rng) -> Policy {
    Policy::new(
        spec.obs_dim(),
        &spec.action,
        spec.num_objectives(),
        ppo,
        rng,
    )
}
