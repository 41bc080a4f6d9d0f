//! The PPO loss on one minibatch and its gradients, written straight into gradient buffers
//! (our MLP engine has no autograd): the clipped surrogate with an entropy bonus for the actor
//! ([`policy_loss`]) and the optionally clipped squared error for the critics
//! ([`value_loss`]). They read the minibatch's observations in place in the rollout buffer
//! ([`Rows`]) and the rest from a [`Minibatch`]: the other per-row values, gathered.
//!
//! With several objectives the actor's advantage is the combined `Â = Σ_j c_j A_j / Z`
//! ([`Combine::Advantage`]), `Z` one shared scale; [`Combine::Surrogate`] instead clips each
//! objective's surrogate separately and sums their gradients with weights `c_j`.

use se_nn::{dist, Rows};

use crate::buffer::RolloutBuffer;
use crate::lagrange::Combine;
use crate::policy::{ActionHead, Policy, PolicyWorkspace};
use crate::PpoConfig;

/// Gradient buffers, one per parameter buffer of the policy, reused across minibatches.
pub(crate) struct Grads {
    pub actor: Vec<f32>,
    pub log_std: Vec<f32>,
    pub critics: Vec<Vec<f32>>,
}

impl Grads {
    pub fn for_policy(policy: &Policy) -> Self {
        Grads {
            actor: vec![0.0; policy.actor.num_params()],
            log_std: match &policy.head {
                ActionHead::Gaussian { log_std } => vec![0.0; log_std.len()],
                ActionHead::Categorical { .. } => Vec::new(),
            },
            critics: policy
                .critic
                .nets
                .iter()
                .map(|n| vec![0.0; n.num_params()])
                .collect(),
        }
    }
}

/// What both losses of one minibatch read and write: the policy and its workspace, the
/// minibatch (its observations `obs` in place, the rest gathered in `mb`), the gradient
/// buffers and PPO's settings.
pub(crate) struct LossInputs<'a> {
    pub policy: &'a Policy,
    pub ws: &'a mut PolicyWorkspace,
    pub obs: Rows<'a>,
    pub mb: &'a mut Minibatch,
    pub grads: &'a mut Grads,
    pub cfg: &'a PpoConfig,
}

impl LossInputs<'_> {
    /// Every field, the mutable ones reborrowed.
    #[allow(clippy::type_complexity)]
    fn reborrow(
        &mut self,
    ) -> (
        &Policy,
        &mut PolicyWorkspace,
        Rows<'_>,
        &mut Minibatch,
        &mut Grads,
        &PpoConfig,
    ) {
        (
            self.policy,
            &mut *self.ws,
            self.obs,
            &mut *self.mb,
            &mut *self.grads,
            self.cfg,
        )
    }
}

/// The actor's part of the loss on one minibatch (means over its rows).
pub(crate) struct PolicyLoss {
    /// `−mean min(r Â, clip(r) Â)` on the combined, scaled advantage.
    pub loss: f64,
    pub entropy: f64,
    /// `mean (r − 1) − log r`.
    pub approx_kl: f64,
    /// Share of rows with `|r − 1| > clip_range`.
    pub clip_fraction: f64,
    /// Per-objective clipped surrogate losses `K_j`, raw advantage units.
    pub surrogates: Vec<f64>,
}

/// The clipped surrogate of `mb` under `policy`, and its gradient (with the entropy bonus
/// `cfg.ent_coef`) accumulated into `grads.actor` and `grads.log_std`, which it zeroes first.
/// Leaves the actor's forward pass in `ws.actor`. `obs` are the minibatch's observations.
pub(crate) fn policy_loss(
    inputs: &mut LossInputs<'_>,
    coefs: &[f64],
    combine: Combine,
) -> PolicyLoss {
    let (policy, ws, obs, mb, grads, cfg) = inputs.reborrow();
    let (b, m) = (mb.len, mb.m);
    let eps = cfg.clip_range;
    let inv_b = 1.0 / b as f32;

    // The shared advantage scale Z (and optional centring) of the combined advantage.
    let (mean, std) = mean_std(&mb.combined[..b]);
    let shift = if cfg.center_advantage { mean } else { 0.0 };
    let z = if cfg.normalize_advantage {
        std + 1e-8
    } else {
        1.0
    };

    // Forward: log-probabilities of the taken actions and the entropy.
    let out = policy.actor.forward_rows(obs, &mut ws.actor);
    let logp = &mut mb.new_log_probs;
    let entropy = match &policy.head {
        ActionHead::Gaussian { log_std } => {
            dist::gaussian_log_prob(out, log_std, &mb.actions[..b * mb.a], &mut logp[..b]);
            dist::gaussian_entropy(log_std) as f64
        }
        ActionHead::Categorical { n } => {
            dist::categorical_log_prob(out, *n, &mb.actions[..b], &mut logp[..b]);
            dist::categorical_entropy(out, *n, &mut mb.entropies[..b]);
            mb.entropies[..b].iter().map(|&x| x as f64).sum::<f64>() / b as f64
        }
    };

    // Clipped surrogate and its gradient with respect to each log-probability.
    let mut st = PolicyLoss {
        loss: 0.0,
        entropy,
        approx_kl: 0.0,
        clip_fraction: 0.0,
        surrogates: vec![0.0; m],
    };
    for (i, &lp) in logp[..b].iter().enumerate() {
        let log_ratio = lp - mb.log_probs[i];
        let ratio = log_ratio.exp();
        let clipped = ratio.clamp(1.0 - eps, 1.0 + eps);
        let adv = (mb.combined[i] - shift) / z;
        let (s1, s2) = (ratio * adv, clipped * adv);
        st.loss -= s1.min(s2) as f64;
        mb.grad_logp[i] = match combine {
            Combine::Advantage => {
                if s1 <= s2 {
                    -ratio * adv * inv_b
                } else {
                    0.0
                }
            }
            Combine::Surrogate => (0..m)
                .map(|j| {
                    let aj = mb.advantages[i * m + j] / z;
                    let active = ratio * aj <= clipped * aj;
                    if active {
                        -(coefs[j] as f32) * ratio * aj * inv_b
                    } else {
                        0.0
                    }
                })
                .sum(),
        };
        for j in 0..m {
            let aj = mb.advantages[i * m + j];
            st.surrogates[j] -= (ratio * aj).min(clipped * aj) as f64;
        }
        st.approx_kl += ((ratio - 1.0) - log_ratio) as f64;
        if (ratio - 1.0).abs() > eps {
            st.clip_fraction += 1.0;
        }
    }
    st.loss /= b as f64;
    st.approx_kl /= b as f64;
    st.clip_fraction /= b as f64;
    st.surrogates.iter_mut().for_each(|s| *s /= b as f64);

    // Backward: policy gradient plus entropy bonus, through the head and the actor network.
    grads.actor.iter_mut().for_each(|g| *g = 0.0);
    grads.log_std.iter_mut().for_each(|g| *g = 0.0);
    let out = ws.actor.output();
    match &policy.head {
        ActionHead::Gaussian { log_std } => {
            dist::gaussian_log_prob_backward(
                out,
                log_std,
                &mb.actions[..b * mb.a],
                &mb.grad_logp[..b],
                &mut mb.grad_out[..b * mb.a],
                &mut grads.log_std,
            );
            grads.log_std.iter_mut().for_each(|g| *g -= cfg.ent_coef);
        }
        ActionHead::Categorical { n } => {
            let ge = vec![-cfg.ent_coef * inv_b; b];
            dist::categorical_backward(
                out,
                *n,
                &mb.actions[..b],
                &mb.grad_logp[..b],
                &ge,
                &mut mb.grad_out[..b * n],
            );
        }
    }
    let out_dim = policy.actor.out_dim();
    policy.actor.backward(
        obs,
        &mut ws.actor,
        &mb.grad_out[..b * out_dim],
        &mut grads.actor,
    );
    st
}

/// The critics' loss on `mb`: `vf_coef`-weighted squared error against the normalised return
/// targets, summed over objectives and averaged over rows (with `clip_range_vf`, the larger of
/// the plain and the clipped error, as in PPO2). Its gradient goes into `grads.critics`, which
/// it zeroes first. Returns the unweighted mean squared error.
pub(crate) fn value_loss(inputs: &mut LossInputs<'_>) -> f64 {
    let (policy, ws, obs, mb, grads, cfg) = inputs.reborrow();
    let (b, m) = (mb.len, mb.m);
    let inv_b = 1.0 / b as f32;
    policy.critic.forward(obs, &mut ws.critics, &mut mb.values);
    let mut loss = 0.0f64;
    for k in 0..b * m {
        let (v, t, old) = (mb.values[k], mb.targets[k], mb.old_values[k]);
        let (mut err, mut pass) = (v - t, 1.0);
        if let Some(c) = cfg.clip_range_vf {
            let vc = old + (v - old).clamp(-c, c);
            if (vc - t).powi(2) > err.powi(2) {
                pass = if (v - old).abs() < c { 1.0 } else { 0.0 };
                err = vc - t;
            }
        }
        loss += (err * err) as f64;
        mb.grad_values[k] = cfg.vf_coef * 2.0 * err * pass * inv_b;
    }
    grads
        .critics
        .iter_mut()
        .for_each(|g| g.iter_mut().for_each(|x| *x = 0.0));
    policy.critic.backward(
        obs,
        &mut ws.critics,
        &mb.grad_values[..b * m],
        &mut grads.critics,
    );
    loss / b as f64
}

/// A minibatch's per-row values gathered from the rollout buffer (all but the observations,
/// which the networks read in place), with its scratch buffers.
pub(crate) struct Minibatch {
    len: usize,
    a: usize,
    m: usize,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
    /// Combined advantage `Σ_j c_j A_j` (raw units) per row.
    combined: Vec<f32>,
    advantages: Vec<f32>,
    targets: Vec<f32>,
    old_values: Vec<f32>,
    new_log_probs: Vec<f32>,
    entropies: Vec<f32>,
    grad_logp: Vec<f32>,
    grad_out: Vec<f32>,
    values: Vec<f32>,
    grad_values: Vec<f32>,
}

impl Minibatch {
    /// Room for `cap` rows of `a`-dim actions, `m` objectives and an actor with `actor_out`
    /// outputs.
    pub fn new(cap: usize, a: usize, m: usize, actor_out: usize) -> Self {
        Minibatch {
            len: 0,
            a,
            m,
            actions: vec![0.0; cap * a],
            log_probs: vec![0.0; cap],
            combined: vec![0.0; cap],
            advantages: vec![0.0; cap * m],
            targets: vec![0.0; cap * m],
            old_values: vec![0.0; cap * m],
            new_log_probs: vec![0.0; cap],
            entropies: vec![0.0; cap],
            grad_logp: vec![0.0; cap],
            grad_out: vec![0.0; cap * actor_out],
            values: vec![0.0; cap * m],
            grad_values: vec![0.0; cap * m],
        }
    }

    /// Copies rows `idx` of the buffer, observations excepted (and of the per-row `combined` advantages, normalised
    /// `targets` and normalised `old` values) into the minibatch.
    pub fn gather(
        &mut self,
        idx: &[usize],
        buf: &RolloutBuffer,
        combined: &[f32],
        targets: &[f32],
        old: &[f32],
    ) {
        let (a, m) = (self.a, self.m);
        self.len = idx.len();
        for (k, &i) in idx.iter().enumerate() {
            self.actions[k * a..(k + 1) * a].copy_from_slice(&buf.actions[i * a..(i + 1) * a]);
            self.log_probs[k] = buf.log_probs[i];
            self.combined[k] = combined[i];
            self.advantages[k * m..(k + 1) * m]
                .copy_from_slice(&buf.advantages[i * m..(i + 1) * m]);
            self.targets[k * m..(k + 1) * m].copy_from_slice(&targets[i * m..(i + 1) * m]);
            self.old_values[k * m..(k + 1) * m].copy_from_slice(&old[i * m..(i + 1) * m]);
        }
    }
}

/// Mean and (population) standard deviation, accumulated in `f64`.
pub(crate) fn mean_std(x: &[f32]) -> (f32, f32) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    (mean as f32, var.sqrt() as f32)
}
