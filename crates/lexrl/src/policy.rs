//! The actor-critic: an MLP actor with a Gaussian or categorical head, and a critic with one
//! value head per objective, plus the running statistics that normalise their inputs and
//! targets. Everything here is saved with the policy.

use rand::Rng;
use se_env::Space;
use se_nn::{dist, Activation, Mlp, MlpCache, NnError, Rows, RunningNorm, TensorMap};
use serde::{Deserialize, Serialize};

use crate::PpoConfig;

/// A tensor as checkpoints store it: name, shape, row-major data.
pub type NamedTensor = (String, Vec<usize>, Vec<f32>);

/// The distribution the actor's output parameterises.
#[derive(Clone, Debug, PartialEq)]
pub enum ActionHead {
    /// Diagonal Gaussian with state-independent log standard deviations.
    Gaussian { log_std: Vec<f32> },
    /// Categorical over `n` logits.
    Categorical { n: usize },
}

/// The value function: one MLP with `m` outputs, or `m` MLPs with one output each.
#[derive(Clone, Debug)]
pub struct Critic {
    pub nets: Vec<Mlp>,
    pub objectives: usize,
}

/// Per-call scratch space of a [`Policy`], reused to avoid allocation.
#[derive(Default)]
pub struct PolicyWorkspace {
    pub actor: MlpCache,
    pub critics: Vec<MlpCache>,
    pub dist_out: Vec<f32>,
    pub normalized: Vec<f32>,
}

/// Actor, critic and their normalisers.
#[derive(Clone, Debug)]
pub struct Policy {
    pub actor: Mlp,
    pub head: ActionHead,
    pub critic: Critic,
    pub obs_norm: Option<RunningNorm>,
    /// Running statistics of the returns of each objective; critics regress normalised targets.
    pub value_norm: Option<RunningNorm>,
    pub action_space: Space,
    pub activation: Activation,
}

/// The non-tensor part of a saved policy (its JSON sidecar).
#[derive(Serialize, Deserialize)]
struct PolicyMeta {
    actor_sizes: Vec<usize>,
    critic_sizes: Vec<Vec<usize>>,
    activation: Activation,
    action_space: Space,
    objectives: usize,
    obs_norm: Option<RunningNorm>,
    value_norm: Option<RunningNorm>,
}

impl Critic {
    fn new(obs_dim: usize, m: usize, cfg: &PpoConfig, rng: &mut impl Rng) -> Critic {
        let sizes = |out: usize| [&[obs_dim][..], &cfg.hidden, &[out]].concat();
        let gain = std::f32::consts::SQRT_2;
        let nets = if cfg.separate_critics {
            (0..m)
                .map(|_| Mlp::new(&sizes(1), cfg.activation, gain, 1.0, rng))
                .collect()
        } else {
            vec![Mlp::new(&sizes(m), cfg.activation, gain, 1.0, rng)]
        };
        Critic {
            nets,
            objectives: m,
        }
    }

    /// Writes `input.len() × m` outputs (in normalised units) into `out`.
    pub fn forward(&self, input: Rows<'_>, caches: &mut Vec<MlpCache>, out: &mut [f32]) {
        caches.resize_with(self.nets.len(), MlpCache::new);
        let (m, batch) = (self.objectives, input.len());
        if self.nets.len() == 1 {
            out[..batch * m].copy_from_slice(self.nets[0].forward_rows(input, &mut caches[0]));
        } else {
            for (j, (net, cache)) in self.nets.iter().zip(caches.iter_mut()).enumerate() {
                let y = net.forward_rows(input, cache);
                for b in 0..batch {
                    out[b * m + j] = y[b];
                }
            }
        }
    }

    /// Accumulates parameter gradients of the last [`Critic::forward`] on `input`; `grad_out` is
    /// `batch × m`; `grads[k]` belongs to net `k`.
    pub fn backward(
        &self,
        input: Rows<'_>,
        caches: &mut [MlpCache],
        grad_out: &[f32],
        grads: &mut [Vec<f32>],
    ) {
        let m = self.objectives;
        if self.nets.len() == 1 {
            self.nets[0].backward(input, &mut caches[0], grad_out, &mut grads[0]);
        } else {
            let batch = grad_out.len() / m;
            let mut g = vec![0.0; batch];
            for (j, net) in self.nets.iter().enumerate() {
                for b in 0..batch {
                    g[b] = grad_out[b * m + j];
                }
                net.backward(input, &mut caches[j], &g, &mut grads[j]);
            }
        }
    }
}

impl Policy {
    pub fn new(
        obs_dim: usize,
        action_space: &Space,
        objectives: usize,
        cfg: &PpoConfig,
        rng: &mut impl Rng,
    ) -> Policy {
        let out = match action_space {
            Space::Box { low, .. } => low.len(),
            Space::Discrete { n } => *n,
        };
        let sizes = [&[obs_dim][..], &cfg.hidden, &[out]].concat();
        let actor = Mlp::new(&sizes, cfg.activation, std::f32::consts::SQRT_2, 0.01, rng);
        let critic = Critic::new(obs_dim, objectives, cfg, rng);
        let head = match action_space {
            Space::Box { low, .. } => ActionHead::Gaussian {
                log_std: vec![cfg.log_std_init; low.len()],
            },
            Space::Discrete { n } => ActionHead::Categorical { n: *n },
        };
        Policy {
            actor,
            head,
            critic,
            obs_norm: cfg
                .normalize_obs
                .then(|| RunningNorm::new(obs_dim, cfg.obs_clip)),
            value_norm: cfg
                .normalize_value_targets
                .then(|| RunningNorm::new(objectives, f32::MAX)),
            action_space: action_space.clone(),
            activation: cfg.activation,
        }
    }

    pub fn obs_dim(&self) -> usize {
        self.actor.in_dim()
    }

    pub fn objectives(&self) -> usize {
        self.critic.objectives
    }

    /// Number of values one action occupies (1 for a discrete action).
    pub fn action_dim(&self) -> usize {
        self.action_space.flat_dim()
    }

    /// Normalises raw observations with the running statistics (a copy if there are none).
    pub fn normalize_obs(&self, raw: &[f32], out: &mut Vec<f32>) {
        out.resize(raw.len(), 0.0);
        match &self.obs_norm {
            Some(norm) => norm.normalize(raw, out),
            None => out.copy_from_slice(raw),
        }
    }

    /// Chooses actions for `batch` normalised observations: sampled when `rng` is given, the
    /// mode otherwise. Writes actions (as sampled, unclipped) and their log-probabilities.
    pub fn act(
        &self,
        obs: &[f32],
        batch: usize,
        ws: &mut PolicyWorkspace,
        rng: Option<&mut rand_chacha::ChaCha8Rng>,
        actions: &mut [f32],
        log_probs: &mut [f32],
    ) {
        let out = self.actor.forward(obs, batch, &mut ws.actor);
        match &self.head {
            ActionHead::Gaussian { log_std } => {
                match rng {
                    Some(rng) => dist::sample_gaussian(out, log_std, rng, actions),
                    None => actions.copy_from_slice(out),
                }
                dist::gaussian_log_prob(out, log_std, actions, log_probs);
            }
            ActionHead::Categorical { n } => {
                match rng {
                    Some(rng) => dist::sample_categorical(out, *n, rng, actions),
                    None => dist::categorical_argmax(out, *n, actions),
                }
                dist::categorical_log_prob(out, *n, actions, log_probs);
            }
        }
    }

    /// Like [`Policy::act`] with sampling, but the Gaussian noise is given: actions are
    /// `μ + σ·noise` (`noise` standard normal, `batch × action_dim`). Returns `false` (and
    /// writes nothing) for a categorical policy, which has no such noise.
    pub fn act_with_noise(
        &self,
        obs: &[f32],
        batch: usize,
        ws: &mut PolicyWorkspace,
        noise: &[f32],
        actions: &mut [f32],
        log_probs: &mut [f32],
    ) -> bool {
        let ActionHead::Gaussian { log_std } = &self.head else {
            return false;
        };
        let out = self.actor.forward(obs, batch, &mut ws.actor);
        dist::gaussian_from_noise(out, log_std, noise, actions);
        dist::gaussian_log_prob(out, log_std, actions, log_probs);
        true
    }

    /// Value estimates in raw reward units (`batch × m`).
    pub fn values(&self, obs: &[f32], batch: usize, ws: &mut PolicyWorkspace, out: &mut [f32]) {
        let input = Rows::dense(&obs[..batch * self.obs_dim()], self.obs_dim());
        self.critic.forward(input, &mut ws.critics, out);
        self.denormalize_values(&mut out[..batch * self.objectives()]);
    }

    /// Critic units → raw reward units, in place.
    pub fn denormalize_values(&self, v: &mut [f32]) {
        if let Some(norm) = &self.value_norm {
            let m = self.objectives();
            for row in v.chunks_mut(m) {
                for (j, x) in row.iter_mut().enumerate() {
                    *x = (*x as f64 * (norm.var()[j] + 1e-8).sqrt() + norm.mean()[j]) as f32;
                }
            }
        }
    }

    /// Raw reward units → critic units, in place.
    pub fn normalize_values(&self, v: &mut [f32]) {
        if let Some(norm) = &self.value_norm {
            let m = self.objectives();
            for row in v.chunks_mut(m) {
                for (j, x) in row.iter_mut().enumerate() {
                    *x = ((*x as f64 - norm.mean()[j]) / (norm.var()[j] + 1e-8).sqrt()) as f32;
                }
            }
        }
    }

    /// Action to send to the environment: clipped into the box (discrete actions unchanged).
    pub fn env_action(&self, sampled: &[f32], out: &mut [f32]) {
        out.copy_from_slice(sampled);
        self.action_space.clip(out);
    }

    /// Named tensors and the JSON sidecar describing the rest.
    pub fn to_parts(&self) -> (Vec<NamedTensor>, String) {
        let mut tensors: Vec<_> = self
            .actor
            .tensors()
            .into_iter()
            .map(|(n, s, d)| (format!("actor.{n}"), s, d))
            .collect();
        for (k, net) in self.critic.nets.iter().enumerate() {
            tensors.extend(
                net.tensors()
                    .into_iter()
                    .map(|(n, s, d)| (format!("critic{k}.{n}"), s, d)),
            );
        }
        if let ActionHead::Gaussian { log_std } = &self.head {
            tensors.push(("log_std".into(), vec![log_std.len()], log_std.clone()));
        }
        let meta = PolicyMeta {
            actor_sizes: self.actor.sizes().to_vec(),
            critic_sizes: self
                .critic
                .nets
                .iter()
                .map(|n| n.sizes().to_vec())
                .collect(),
            activation: self.activation,
            action_space: self.action_space.clone(),
            objectives: self.critic.objectives,
            obs_norm: self.obs_norm.clone(),
            value_norm: self.value_norm.clone(),
        };
        (
            tensors,
            serde_json::to_string_pretty(&meta).expect("policy metadata serialises"),
        )
    }

    /// Rebuilds a policy from [`Policy::to_parts`]'s output.
    pub fn from_parts(tensors: &TensorMap, meta_json: &str) -> Result<Policy, String> {
        let meta: PolicyMeta =
            serde_json::from_str(meta_json).map_err(|e| format!("policy metadata: {e}"))?;
        let nn = |e: NnError| e.to_string();
        let actor =
            Mlp::from_tensors(&meta.actor_sizes, meta.activation, tensors, "actor.").map_err(nn)?;
        let nets = meta
            .critic_sizes
            .iter()
            .enumerate()
            .map(|(k, s)| Mlp::from_tensors(s, meta.activation, tensors, &format!("critic{k}.")))
            .collect::<Result<Vec<_>, _>>()
            .map_err(nn)?;
        let head = match &meta.action_space {
            Space::Box { low, .. } => {
                let (shape, data) = tensors
                    .get("log_std")
                    .ok_or("policy tensors lack `log_std`")?;
                if shape != &[low.len()] {
                    return Err(format!(
                        "log_std has shape {shape:?}, expected [{}]",
                        low.len()
                    ));
                }
                ActionHead::Gaussian {
                    log_std: data.clone(),
                }
            }
            Space::Discrete { n } => ActionHead::Categorical { n: *n },
        };
        Ok(Policy {
            actor,
            head,
            critic: Critic {
                nets,
                objectives: meta.objectives,
            },
            obs_norm: meta.obs_norm,
            value_norm: meta.value_norm,
            action_space: meta.action_space,
            activation: meta.activation,
        })
    }
}
