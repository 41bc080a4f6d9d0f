//! PPO's optimisation phase (Stable-Baselines3's `PPO.train`): `epochs` passes of shuffled
//! minibatch gradient steps over one rollout — the loss of [`crate::loss`], one global
//! gradient-norm clip, Adam on every parameter buffer — stopping early past `target_kl`.
//! Also the per-update statistics it reports.

use rand::Rng;
use rand_chacha::ChaCha8Rng;

use se_nn::{clip_grad_norm, Adam, NnError, Rows, TensorMap};

use crate::buffer::RolloutBuffer;
use crate::lagrange::Combine;
use crate::loss::{mean_std, policy_loss, value_loss, Grads, LossInputs, Minibatch, PolicyLoss};
use crate::policy::{ActionHead, Policy, PolicyWorkspace};
use crate::progress::Records;
use crate::{PpoConfig, TrainError};

/// Optimiser state: one Adam per parameter buffer.
#[derive(Clone)]
pub(crate) struct Optimisers {
    pub actor: Adam,
    pub log_std: Adam,
    pub critics: Vec<Adam>,
}

impl Optimisers {
    /// Fresh Adam states for every parameter buffer of `policy`.
    pub fn for_policy(policy: &Policy) -> Self {
        Optimisers {
            actor: Adam::new(policy.actor.num_params()),
            log_std: Adam::new(match &policy.head {
                ActionHead::Gaussian { log_std } => log_std.len(),
                ActionHead::Categorical { .. } => 0,
            }),
            critics: policy
                .critic
                .nets
                .iter()
                .map(|n| Adam::new(n.num_params()))
                .collect(),
        }
    }

    /// The Adam moments as named tensors (`actor.…`, `log_std.…`, `critic<k>.…`).
    pub fn tensors(&self) -> Vec<crate::policy::NamedTensor> {
        let mut t = self.actor.tensors("actor.");
        t.extend(self.log_std.tensors("log_std."));
        for (k, a) in self.critics.iter().enumerate() {
            t.extend(a.tensors(&format!("critic{k}.")));
        }
        t
    }

    /// Loads moments saved by [`Optimisers::tensors`] into optimisers of the same shapes.
    pub fn load(&mut self, tensors: &TensorMap) -> Result<(), NnError> {
        self.actor.load(tensors, "actor.")?;
        self.log_std.load(tensors, "log_std.")?;
        for (k, a) in self.critics.iter_mut().enumerate() {
            a.load(tensors, &format!("critic{k}."))?;
        }
        Ok(())
    }
}

/// What one update's optimisation uses besides the networks.
pub(crate) struct LearnSettings<'a> {
    /// PPO settings with this point of training's entropy coefficient.
    pub cfg: &'a PpoConfig,
    pub learning_rate: f32,
    /// Objective coefficients `c_j` the actor learns with (env order; `[1]` for PPO).
    pub coefs: &'a [f64],
    pub combine: Combine,
    /// The update's number (from 1), for error messages.
    pub update: u64,
    /// The rollout's first envs that acted on the mean (`lppo.mean_action_envs`): their rows
    /// are no samples of the policy, so they are left out of every minibatch.
    pub mean_envs: usize,
}

/// Per-update learning statistics.
#[derive(Default)]
pub(crate) struct LearnStats {
    pub policy_loss: f64,
    pub value_loss: f64,
    pub entropy: f64,
    pub approx_kl: f64,
    pub clip_fraction: f64,
    pub grad_norm: f64,
    pub epochs: usize,
    /// Per-objective clipped surrogate losses `K_j` (raw units, first epoch, no entropy).
    pub surrogates: Vec<f64>,
    pub explained_variance: Vec<f64>,
    /// `E[A_j A_k]` over the rollout, raw GAE advantages (env order).
    pub advantage_moments: Vec<Vec<f64>>,
}

impl LearnStats {
    /// Records the losses and diagnostics (`loss/…`, `entropy`, …, `explained_variance/<objective>`).
    pub fn record(&self, rec: &mut Records, objectives: &[String]) {
        rec.record("loss/policy", self.policy_loss);
        rec.record("loss/value", self.value_loss);
        rec.record("entropy", self.entropy);
        rec.record("approx_kl", self.approx_kl);
        rec.record("clip_fraction", self.clip_fraction);
        rec.record("grad_norm", self.grad_norm);
        rec.record("epochs", self.epochs as f64);
        rec.record_each(
            "explained_variance",
            objectives,
            self.explained_variance.iter().copied(),
        );
    }
}

/// `step.cfg.epochs` passes of minibatch gradient steps over the rollout in `buffer`.
pub(crate) fn learn(
    policy: &mut Policy,
    opt: &mut Optimisers,
    ws: &mut PolicyWorkspace,
    rng: &mut ChaCha8Rng,
    buffer: &RolloutBuffer,
    step: &LearnSettings,
) -> Result<LearnStats, TrainError> {
    let cfg = step.cfg;
    let (d, a, m) = (buffer.obs_dim, buffer.act_dim, buffer.objectives);
    let total = buffer.len();
    let mb = cfg.minibatch_size.min(total);

    // Combined advantages in raw units, normalised critic targets and old values.
    let combined: Vec<f32> = buffer
        .advantages
        .chunks(m)
        .map(|aj| aj.iter().zip(step.coefs).map(|(x, c)| x * *c as f32).sum())
        .collect();
    let mut targets = buffer.returns.clone();
    policy.normalize_values(&mut targets);
    let mut old_values = buffer.values.clone();
    policy.normalize_values(&mut old_values);
    let explained_variance = explained_variance(&buffer.returns, &buffer.values, m);
    let advantage_moments = second_moments(&buffer.advantages, m);

    let mut grads = Grads::for_policy(policy);
    let n = buffer.num_envs.max(1);
    let mut perm: Vec<usize> = (0..total).filter(|r| r % n >= step.mean_envs).collect();
    let mut mbuf = Minibatch::new(mb, a, m, policy.actor.out_dim());
    let mut stats = LearnStats {
        surrogates: vec![0.0; m],
        ..Default::default()
    };
    let (mut n_mb, mut first_epoch_mb) = (0usize, 0usize);
    let mut epochs_run = 0;
    'epochs: for epoch in 0..cfg.epochs {
        shuffle(&mut perm, rng);
        epochs_run = epoch + 1;
        for chunk in perm.chunks(mb) {
            mbuf.gather(chunk, buffer, &combined, &targets, &old_values);
            // The observations are read in place, by index, by every pass of this step.
            let obs = Rows::gathered(&buffer.obs, d, chunk);
            let out = minibatch_step(policy, opt, ws, obs, &mut mbuf, &mut grads, step)?;
            n_mb += 1;
            stats.policy_loss += out.policy.loss;
            stats.value_loss += out.value_loss;
            stats.entropy += out.policy.entropy;
            stats.approx_kl += out.policy.approx_kl;
            stats.clip_fraction += out.policy.clip_fraction;
            stats.grad_norm += out.grad_norm;
            if epoch == 0 {
                first_epoch_mb += 1;
                stats
                    .surrogates
                    .iter_mut()
                    .zip(&out.policy.surrogates)
                    .for_each(|(s, k)| *s += k);
            }
            if let Some(kl) = cfg.target_kl {
                if out.policy.approx_kl > 1.5 * kl as f64 {
                    break 'epochs;
                }
            }
        }
    }
    let k = n_mb.max(1) as f64;
    stats.policy_loss /= k;
    stats.value_loss /= k;
    stats.entropy /= k;
    stats.approx_kl /= k;
    stats.clip_fraction /= k;
    stats.grad_norm /= k;
    stats
        .surrogates
        .iter_mut()
        .for_each(|s| *s /= first_epoch_mb.max(1) as f64);
    stats.epochs = epochs_run;
    stats.explained_variance = explained_variance;
    stats.advantage_moments = advantage_moments;
    check_parameters(policy, step.update)?;
    Ok(stats)
}

/// What one minibatch step reports.
struct MinibatchStats {
    policy: PolicyLoss,
    value_loss: f64,
    grad_norm: f64,
}

/// One gradient step on one minibatch (its observations `obs`, the rest in `mb`): both losses,
/// one global gradient-norm clip, then Adam on every parameter buffer (which re-packs the
/// networks' weights for the next step's kernels).
fn minibatch_step(
    policy: &mut Policy,
    opt: &mut Optimisers,
    ws: &mut PolicyWorkspace,
    obs: Rows<'_>,
    mb: &mut Minibatch,
    grads: &mut Grads,
    step: &LearnSettings,
) -> Result<MinibatchStats, TrainError> {
    let non_finite = |what: &str| TrainError::NonFinite {
        what: what.into(),
        update: step.update,
    };
    let cfg = step.cfg;
    let mut inputs = LossInputs {
        policy,
        ws,
        obs,
        mb,
        grads,
        cfg,
    };
    let pl = policy_loss(&mut inputs, step.coefs, step.combine);
    if !pl.loss.is_finite() {
        return Err(non_finite("policy loss"));
    }
    let vl = value_loss(&mut inputs);
    if !vl.is_finite() {
        return Err(non_finite("value loss"));
    }

    let mut all: Vec<&mut [f32]> = vec![&mut grads.actor, &mut grads.log_std];
    all.extend(grads.critics.iter_mut().map(|g| g.as_mut_slice()));
    let grad_norm = clip_grad_norm(&mut all, cfg.max_grad_norm) as f64;
    if !grad_norm.is_finite() {
        return Err(non_finite("gradient"));
    }
    let lr = step.learning_rate;
    opt.actor
        .step(&mut policy.actor.params_mut(), &grads.actor, lr);
    if let ActionHead::Gaussian { log_std } = &mut policy.head {
        opt.log_std.step(log_std, &grads.log_std, lr);
    }
    for ((net, adam), g) in policy
        .critic
        .nets
        .iter_mut()
        .zip(&mut opt.critics)
        .zip(&grads.critics)
    {
        adam.step(&mut net.params_mut(), g, lr);
    }
    Ok(MinibatchStats {
        policy: pl,
        value_loss: vl,
        grad_norm,
    })
}

fn check_parameters(policy: &Policy, update: u64) -> Result<(), TrainError> {
    let finite = |p: &[f32]| p.iter().all(|x| x.is_finite());
    let mut ok =
        finite(policy.actor.params()) && policy.critic.nets.iter().all(|n| finite(n.params()));
    if let ActionHead::Gaussian { log_std } = &policy.head {
        ok &= finite(log_std);
    }
    if ok {
        Ok(())
    } else {
        Err(TrainError::NonFinite {
            what: "network parameters".into(),
            update,
        })
    }
}

/// Fisher–Yates shuffle driven by the trainer's generator (reproducible).
fn shuffle(v: &mut [usize], rng: &mut ChaCha8Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

/// `E[A_j A_k]` over the rows of an `n × m` advantage buffer.
fn second_moments(advantages: &[f32], m: usize) -> Vec<Vec<f64>> {
    let mut s = vec![vec![0.0; m]; m];
    let rows = (advantages.len() / m).max(1) as f64;
    for a in advantages.chunks(m) {
        for j in 0..m {
            for k in 0..m {
                s[j][k] += a[j] as f64 * a[k] as f64;
            }
        }
    }
    s.iter_mut().flatten().for_each(|x| *x /= rows);
    s
}

/// `1 − Var(G − V) / Var(G)` per objective (NaN when the returns do not vary).
fn explained_variance(returns: &[f32], values: &[f32], m: usize) -> Vec<f64> {
    (0..m)
        .map(|j| {
            let g: Vec<f32> = returns.iter().skip(j).step_by(m).copied().collect();
            let r: Vec<f32> = returns
                .iter()
                .zip(values)
                .skip(j)
                .step_by(m)
                .map(|(g, v)| g - v)
                .collect();
            let (_, sg) = mean_std(&g);
            let (_, sr) = mean_std(&r);
            if sg == 0.0 {
                f64::NAN
            } else {
                1.0 - (sr as f64 / sg as f64).powi(2)
            }
        })
        .collect()
}
