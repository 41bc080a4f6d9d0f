//! The PPO / LPPO trainer: collect a rollout, compute per-objective GAE, take clipped
//! policy-gradient steps on the combined advantage, move the multipliers.
//!
//! PPO is this loop with one objective and `c = [1]`. With `m ≥ 2` objectives the actor's
//! advantage is `Â = Σ_j c_j A_j / Z` (docs/design.md §4), `Z` one shared scale, so an LPPO update
//! *is* a PPO update on the reward `Σ_j c_j R_j` — which is why the final `c` can be read as
//! reward weights.

use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_env::{EnvSpec, Episode, VecEnv};
use se_nn::{clip_grad_norm, dist, Adam};

use crate::buffer::RolloutBuffer;
use crate::episodes::EpisodeWindow;
use crate::lagrange::{Combine, Evidence, LppoConfig, Multipliers, Signal};
use crate::policy::{ActionHead, Policy, PolicyWorkspace};
use crate::{PpoConfig, TrainError};

/// Everything that decides a training run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    pub seed: u64,
    pub total_steps: u64,
    pub ppo: PpoConfig,
    /// `Some` for LPPO (`m ≥ 2`), `None` for PPO (`m = 1`).
    pub lppo: Option<LppoConfig>,
}

/// The lexicographic part of the trainer's state.
pub(crate) struct Lexicographic {
    pub cfg: LppoConfig,
    /// `order[k]` = env objective index of priority `k`.
    pub order: Vec<usize>,
    pub multipliers: Multipliers,
    /// Coefficients (env objective order) after each update, for the final average.
    pub history: Vec<Vec<f64>>,
    /// Return vectors (env order) of the episodes finished in the current rollout.
    pub fresh_returns: Vec<Vec<f64>>,
}

/// One row of `progress.csv`: values in the order of [`Trainer::columns`].
pub type ProgressRow = Vec<f64>;

/// Optimiser state: one Adam per parameter buffer.
pub(crate) struct Optimisers {
    pub actor: Adam,
    pub log_std: Adam,
    pub critics: Vec<Adam>,
}

impl Optimisers {
    /// Fresh Adam states for every parameter buffer of `policy`.
    fn for_policy(policy: &Policy) -> Self {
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
}

/// Gradient buffers, reused across minibatches.
struct Grads {
    actor: Vec<f32>,
    log_std: Vec<f32>,
    critics: Vec<Vec<f32>>,
}

/// The PPO/LPPO training loop over one vector env.
pub struct Trainer {
    pub(crate) cfg: TrainConfig,
    pub(crate) env: Box<dyn VecEnv>,
    pub(crate) spec: EnvSpec,
    pub(crate) policy: Policy,
    pub(crate) opt: Optimisers,
    pub(crate) rng: ChaCha8Rng,
    pub(crate) lex: Option<Lexicographic>,
    pub(crate) env_steps: u64,
    pub(crate) updates: u64,
    pub(crate) window: EpisodeWindow,
    pub(crate) wall_s: f64,
    /// Held exploration noise (`num_envs × action_dim`) when `ppo.noise_repeat > 1`.
    pub(crate) noise: HeldNoise,
    buffer: RolloutBuffer,
    ws: PolicyWorkspace,
    episodes: Vec<Episode>,
}

/// Each env's standard-normal exploration noise and how many steps it has been held
/// (see `PpoConfig::noise_repeat`).
#[derive(Clone, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub(crate) struct HeldNoise {
    pub values: Vec<f32>,
    pub age: Vec<usize>,
}

impl HeldNoise {
    fn new(num_envs: usize, action_dim: usize) -> Self {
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

impl Trainer {
    /// A fresh trainer; resets `env` with the run's seed.
    pub fn new(cfg: TrainConfig, mut env: Box<dyn VecEnv>) -> Result<Trainer, TrainError> {
        let spec = env.spec().clone();
        cfg.ppo.validate().map_err(TrainError::Config)?;
        if env.num_envs() != cfg.ppo.num_envs {
            return Err(TrainError::Config(format!(
                "the vector env has {} envs but ppo.num_envs = {}",
                env.num_envs(),
                cfg.ppo.num_envs
            )));
        }
        let m = spec.num_objectives();
        let lex = match &cfg.lppo {
            None if m != 1 => {
                return Err(TrainError::Config(format!(
                    "{} has {m} objectives ({}); PPO trains on one: pass --weights (e.g. {}) or use --algo lppo",
                    spec.name,
                    spec.objectives.join(", "),
                    spec.objectives.iter().map(|o| format!("{o}=1")).collect::<Vec<_>>().join(",")
                )))
            }
            None => None,
            Some(l) => {
                if m < 2 {
                    return Err(TrainError::Config(format!(
                        "LPPO needs at least 2 objectives; {} has {m}",
                        spec.name
                    )));
                }
                l.validate(m).map_err(TrainError::Config)?;
                Some(Lexicographic {
                    order: resolve_order(&l.order, &spec)?,
                    multipliers: Multipliers::new(m, l),
                    history: Vec::new(),
                    fresh_returns: Vec::new(),
                    cfg: l.clone(),
                })
            }
        };
        let mut rng = ChaCha8Rng::seed_from_u64(cfg.seed);
        let policy = Policy::new(spec.obs_dim(), &spec.action, m, &cfg.ppo, &mut rng);
        let opt = Optimisers::for_policy(&policy);
        let noise = HeldNoise::new(cfg.ppo.num_envs, policy.action_dim());
        env.reset(cfg.seed).map_err(TrainError::Env)?;
        let buffer = RolloutBuffer::new(
            cfg.ppo.num_envs,
            cfg.ppo.n_steps,
            spec.obs_dim(),
            spec.action_dim(),
            m,
        );
        Ok(Trainer {
            cfg,
            env,
            spec,
            policy,
            opt,
            rng,
            lex,
            env_steps: 0,
            updates: 0,
            window: EpisodeWindow::new(20),
            wall_s: 0.0,
            noise,
            buffer,
            ws: PolicyWorkspace::default(),
            episodes: Vec::new(),
        })
    }

    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    pub fn policy(&self) -> &Policy {
        &self.policy
    }
    pub fn env_steps(&self) -> u64 {
        self.env_steps
    }
    pub fn updates(&self) -> u64 {
        self.updates
    }
    pub fn wall_s(&self) -> f64 {
        self.wall_s
    }
    pub fn episodes_seen(&self) -> u64 {
        self.window.total
    }
    pub fn recent_episodes(&self) -> &EpisodeWindow {
        &self.window
    }

    /// Env steps per update.
    pub fn steps_per_update(&self) -> u64 {
        (self.cfg.ppo.num_envs * self.cfg.ppo.n_steps) as u64
    }

    /// Updates the run will make in total.
    pub fn total_updates(&self) -> u64 {
        self.cfg
            .total_steps
            .div_ceil(self.steps_per_update())
            .max(1)
    }

    pub fn is_done(&self) -> bool {
        self.updates >= self.total_updates()
    }

    /// Current coefficients in the env's objective order (`[1]` for PPO).
    pub fn coefficients(&self) -> Vec<f64> {
        match &self.lex {
            None => vec![1.0],
            Some(lex) => to_env_order(&lex.multipliers.coefficients(), &lex.order),
        }
    }

    /// The coefficients the actor learns with at `progress`: [`Trainer::coefficients`] with
    /// the warm-up factor (`LppoConfig::warmup_factor`) on every priority but the lowest.
    fn learning_coefficients(&self, progress: f64) -> Vec<f64> {
        let mut coefs = self.coefficients();
        if let Some(lex) = &self.lex {
            let factor = lex.cfg.warmup_factor(progress);
            for &j in &lex.order[..lex.order.len() - 1] {
                coefs[j] *= factor;
            }
        }
        coefs
    }

    /// The coefficients averaged over the last `final_average_frac` of updates (env order).
    pub fn final_coefficients(&self) -> Option<Vec<f64>> {
        let lex = self.lex.as_ref()?;
        let n = lex.history.len();
        if n == 0 {
            return Some(self.coefficients());
        }
        let k = ((n as f64 * lex.cfg.final_average_frac).ceil() as usize).clamp(1, n);
        let m = self.spec.num_objectives();
        let mut mean = vec![0.0; m];
        for c in &lex.history[n - k..] {
            mean.iter_mut().zip(c).for_each(|(a, b)| *a += b / k as f64);
        }
        Some(mean)
    }

    /// The final coefficients as weights on raw rewards, lowest priority = 1 (env order).
    /// Advantages reach the actor in raw reward units (only a shared scale is applied), so no
    /// per-objective scaling needs folding in.
    pub fn weights(&self) -> Option<Vec<f64>> {
        let c = self.final_coefficients()?;
        let lowest = *self.lex.as_ref()?.order.last()?;
        Some(c.iter().map(|x| x / c[lowest]).collect())
    }

    /// The lowest weights LPPO can report (env order): `λ ≥ 0` keeps `c_j ≥ β_j`, so objective
    /// `j`'s weight is at least `β_j / β_lowest`. A weight at this floor was set by the priority
    /// order, not by a trade-off the multiplier rule measured.
    pub fn weight_floor(&self) -> Option<Vec<f64>> {
        let lex = self.lex.as_ref()?;
        let beta = &lex.multipliers.beta;
        let lowest = *beta.last()?;
        let mut floor = vec![0.0; self.spec.num_objectives()];
        for (k, &j) in lex.order.iter().enumerate() {
            floor[j] = beta[k] / lowest;
        }
        Some(floor)
    }

    /// The frontier rule's threshold estimates `ŵ_j` now, as `(objective index, ŵ_j)` for
    /// every priority but the lowest (see `Multipliers::threshold_estimates`); `None` for
    /// PPO, other multiplier rules, or before any episode has finished.
    pub fn threshold_estimates(&self) -> Option<Vec<(usize, f64)>> {
        let lex = self.lex.as_ref()?;
        let w = lex.multipliers.threshold_estimates(&lex.cfg)?;
        Some(lex.order.iter().copied().zip(w).collect())
    }

    /// Objective names in priority order (env order for PPO).
    pub fn priority_names(&self) -> Vec<String> {
        match &self.lex {
            None => self.spec.objectives.clone(),
            Some(lex) => lex
                .order
                .iter()
                .map(|&j| self.spec.objectives[j].clone())
                .collect(),
        }
    }

    /// Names of the `progress.csv` columns. Wall-clock columns come last and start `time/`.
    pub fn columns(&self) -> Vec<String> {
        let obj = &self.spec.objectives;
        let mut c: Vec<String> = ["update", "env_steps", "episodes", "learning_rate"]
            .iter()
            .map(|s| s.to_string())
            .collect();
        c.extend(obj.iter().map(|o| format!("return/{o}")));
        c.push("episode_length".into());
        c.extend(self.spec.metrics.iter().map(|m| format!("metric/{m}")));
        c.extend(
            [
                "loss/policy",
                "loss/value",
                "entropy",
                "approx_kl",
                "clip_fraction",
                "grad_norm",
                "epochs",
            ]
            .iter()
            .map(|s| s.to_string()),
        );
        c.extend(obj.iter().map(|o| format!("explained_variance/{o}")));
        if self.lex.is_some() {
            c.extend(obj.iter().map(|o| format!("coef/{o}")));
            c.extend(
                self.priority_names()
                    .iter()
                    .take(obj.len() - 1)
                    .map(|o| format!("lambda/{o}")),
            );
            c.push("tau".into());
            c.push("warmup".into());
            c.extend(obj.iter().map(|o| format!("surrogate/{o}")));
            // What the multiplier rule saw (frontier: the threshold estimate ŵ_j).
            c.extend(
                self.priority_names()
                    .iter()
                    .take(obj.len() - 1)
                    .map(|o| format!("signal/{o}")),
            );
        }
        c.extend(
            ["time/steps_per_s", "time/wall_s"]
                .iter()
                .map(|s| s.to_string()),
        );
        c
    }

    /// Collects one rollout and learns from it. Returns the progress row.
    pub fn update(&mut self) -> Result<ProgressRow, TrainError> {
        let start = Instant::now();
        let progress = self.updates as f64 / self.total_updates() as f64;
        let coefs = self.learning_coefficients(progress);
        self.collect_rollout()?;
        let lr = self.cfg.ppo.learning_rate_at(progress);
        let ent_coef = self.cfg.ppo.ent_coef_at(progress);
        let stats = self.learn(&coefs, lr, ent_coef)?;
        self.updates += 1;
        let step = self.lex.as_mut().map(|lex| {
            let order = &lex.order;
            let signals: Vec<f64> = order[..order.len() - 1]
                .iter()
                .map(|&j| match lex.cfg.signal {
                    Signal::Loss => stats.surrogates[j],
                    Signal::Return => -self.window.mean_return(j),
                    Signal::Frontier | Signal::Alignment => f64::NAN,
                })
                .collect();
            let evidence = Evidence {
                signals,
                episode_returns: lex
                    .fresh_returns
                    .drain(..)
                    .map(|r| order.iter().map(|&j| r[j]).collect())
                    .collect(),
                advantage_moments: order
                    .iter()
                    .map(|&j| {
                        order
                            .iter()
                            .map(|&k| stats.advantage_moments[j][k])
                            .collect()
                    })
                    .collect(),
            };
            let step = lex.multipliers.update_with(&lex.cfg, &evidence, progress);
            lex.history
                .push(to_env_order(&lex.multipliers.coefficients(), &lex.order));
            step
        });
        let after = self.updates as f64 / self.total_updates() as f64;
        if let Some(lex) = &mut self.lex {
            if lex.cfg.restarts_after_exploring()
                && progress < lex.cfg.explore_frac
                && after >= lex.cfg.explore_frac
            {
                // The probe is over: learn again from scratch with the measured weights.
                let m = self.spec.num_objectives();
                self.policy = Policy::new(
                    self.spec.obs_dim(),
                    &self.spec.action,
                    m,
                    &self.cfg.ppo,
                    &mut self.rng,
                );
                self.opt = Optimisers::for_policy(&self.policy);
                lex.multipliers.restart(&lex.cfg);
            }
        }
        let elapsed = start.elapsed().as_secs_f64();
        self.wall_s += elapsed;

        let mut row = vec![
            self.updates as f64,
            self.env_steps as f64,
            self.window.total as f64,
            lr as f64,
        ];
        let m = self.spec.num_objectives();
        row.extend((0..m).map(|j| self.window.mean_return(j)));
        row.push(self.window.mean_length());
        row.extend((0..self.spec.metrics.len()).map(|k| self.window.mean_metric(k)));
        row.extend([
            stats.policy_loss,
            stats.value_loss,
            stats.entropy,
            stats.approx_kl,
            stats.clip_fraction,
            stats.grad_norm,
            stats.epochs as f64,
        ]);
        row.extend(stats.explained_variance.iter().copied());
        if let (Some(lex), Some(step)) = (&self.lex, step) {
            row.extend(to_env_order(&lex.multipliers.coefficients(), &lex.order));
            row.extend(lex.multipliers.lambdas.iter().copied());
            row.push(step.tau);
            row.push(lex.cfg.warmup_factor(progress));
            row.extend(stats.surrogates.iter().copied());
            row.extend(step.signals.iter().copied());
        }
        row.push(self.steps_per_update() as f64 / elapsed);
        row.push(self.wall_s);
        Ok(row)
    }

    /// Runs the policy in the envs for `n_steps`, filling the rollout buffer.
    fn collect_rollout(&mut self) -> Result<(), TrainError> {
        self.env.set_training_progress(self.env_steps);
        let (n, d, a, m) = (
            self.cfg.ppo.num_envs,
            self.spec.obs_dim(),
            self.spec.action_dim(),
            self.spec.num_objectives(),
        );
        let gamma = self.cfg.ppo.gamma as f32;
        let mut norm_obs = Vec::new();
        let mut env_actions = vec![0.0f32; n * a];
        let mut final_value = vec![0.0f32; m];
        for t in 0..self.cfg.ppo.n_steps {
            let raw = self.env.observations();
            check_finite(raw, "observation", self.env_steps)?;
            if let Some(norm) = &mut self.policy.obs_norm {
                norm.update(raw, n);
            }
            self.policy.normalize_obs(raw, &mut norm_obs);
            let rows = t * n..(t + 1) * n;
            self.buffer.obs[rows.start * d..rows.end * d].copy_from_slice(&norm_obs);
            let repeat = self.cfg.ppo.noise_repeat;
            let actions = &mut self.buffer.actions[rows.start * a..rows.end * a];
            let log_probs = &mut self.buffer.log_probs[rows.clone()];
            let gaussian = matches!(self.policy.head, ActionHead::Gaussian { .. });
            let held = repeat > 1 && gaussian && {
                self.noise.refresh(repeat, &mut self.rng);
                let noise = &self.noise.values;
                self.policy
                    .act_with_noise(&norm_obs, n, &mut self.ws, noise, actions, log_probs)
            };
            if !held {
                let rng = Some(&mut self.rng);
                self.policy
                    .act(&norm_obs, n, &mut self.ws, rng, actions, log_probs);
            }
            self.policy.values(
                &norm_obs,
                n,
                &mut self.ws,
                &mut self.buffer.values[rows.start * m..rows.end * m],
            );
            self.policy.env_action(
                &self.buffer.actions[rows.start * a..rows.end * a],
                &mut env_actions,
            );
            self.env.step(&env_actions).map_err(TrainError::Env)?;
            self.env_steps += n as u64;
            let rewards = self.env.rewards();
            check_finite(rewards, "reward", self.env_steps)?;
            self.buffer.rewards[rows.start * m..rows.end * m].copy_from_slice(rewards);
            for i in 0..n {
                let (term, trunc) = (self.env.terminated()[i], self.env.truncated()[i]);
                self.buffer.dones[rows.start + i] = term || trunc;
                if trunc {
                    // Time limit: the episode goes on in principle; bootstrap its value.
                    let mut fo = Vec::new();
                    self.policy
                        .normalize_obs(self.env.final_observation(i), &mut fo);
                    self.policy.values(&fo, 1, &mut self.ws, &mut final_value);
                    let row = (rows.start + i) * m;
                    for (r, v) in self.buffer.rewards[row..row + m]
                        .iter_mut()
                        .zip(&final_value)
                    {
                        *r += gamma * v;
                    }
                }
            }
            if repeat > 1 {
                let (term, trunc) = (self.env.terminated(), self.env.truncated());
                self.noise.advance((0..n).map(|i| term[i] || trunc[i]));
            }
            self.env.drain_episodes(&mut self.episodes);
            for ep in self.episodes.drain(..) {
                if let Some(lex) = &mut self.lex {
                    lex.fresh_returns.push(ep.returns.clone());
                }
                self.window.push(ep);
            }
        }
        self.policy
            .normalize_obs(self.env.observations(), &mut norm_obs);
        let mut last_values = vec![0.0; n * m];
        self.policy
            .values(&norm_obs, n, &mut self.ws, &mut last_values);
        self.buffer
            .compute_gae(&last_values, self.cfg.ppo.gamma, self.cfg.ppo.gae_lambda);
        if let Some(norm) = &mut self.policy.value_norm {
            norm.update(&self.buffer.returns, self.buffer.len());
        }
        Ok(())
    }

    /// `epochs` passes of minibatch gradient steps over the rollout buffer.
    fn learn(&mut self, coefs: &[f64], lr: f32, ent_coef: f32) -> Result<LearnStats, TrainError> {
        let cfg = PpoConfig {
            ent_coef,
            ..self.cfg.ppo.clone()
        };
        let (d, a, m) = (
            self.spec.obs_dim(),
            self.spec.action_dim(),
            self.spec.num_objectives(),
        );
        let total = self.buffer.len();
        let mb = cfg.minibatch_size.min(total);
        let combine = self
            .lex
            .as_ref()
            .map_or(Combine::Advantage, |l| l.cfg.combine);

        // Combined advantages in raw units, normalised critic targets and old values.
        let combined: Vec<f32> = self
            .buffer
            .advantages
            .chunks(m)
            .map(|aj| aj.iter().zip(coefs).map(|(x, c)| x * *c as f32).sum())
            .collect();
        let mut targets = self.buffer.returns.clone();
        self.policy.normalize_values(&mut targets);
        let mut old_values = self.buffer.values.clone();
        self.policy.normalize_values(&mut old_values);
        let explained_variance = explained_variance(&self.buffer.returns, &self.buffer.values, m);
        let advantage_moments = second_moments(&self.buffer.advantages, m);

        let mut grads = Grads {
            actor: vec![0.0; self.policy.actor.num_params()],
            log_std: match &self.policy.head {
                ActionHead::Gaussian { log_std } => vec![0.0; log_std.len()],
                ActionHead::Categorical { .. } => Vec::new(),
            },
            critics: self
                .policy
                .critic
                .nets
                .iter()
                .map(|n| vec![0.0; n.num_params()])
                .collect(),
        };
        let mut perm: Vec<usize> = (0..total).collect();
        let mut mbuf = Minibatch::new(mb, d, a, m, self.policy.actor.out_dim());
        let mut stats = LearnStats {
            surrogates: vec![0.0; m],
            ..Default::default()
        };
        let (mut n_mb, mut first_epoch_mb) = (0usize, 0usize);
        let mut epochs_run = 0;
        'epochs: for epoch in 0..cfg.epochs {
            shuffle(&mut perm, &mut self.rng);
            epochs_run = epoch + 1;
            for chunk in perm.chunks(mb) {
                mbuf.gather(chunk, &self.buffer, &combined, &targets, &old_values);
                let out = self.minibatch_step(&mut mbuf, &mut grads, coefs, combine, lr, &cfg)?;
                n_mb += 1;
                stats.policy_loss += out.policy_loss;
                stats.value_loss += out.value_loss;
                stats.entropy += out.entropy;
                stats.approx_kl += out.approx_kl;
                stats.clip_fraction += out.clip_fraction;
                stats.grad_norm += out.grad_norm;
                if epoch == 0 {
                    first_epoch_mb += 1;
                    stats
                        .surrogates
                        .iter_mut()
                        .zip(&out.surrogates)
                        .for_each(|(s, k)| *s += k);
                }
                if let Some(kl) = cfg.target_kl {
                    if out.approx_kl > 1.5 * kl as f64 {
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
        self.check_parameters()?;
        Ok(stats)
    }

    fn minibatch_step(
        &mut self,
        mbuf: &mut Minibatch,
        grads: &mut Grads,
        coefs: &[f64],
        combine: Combine,
        lr: f32,
        cfg: &PpoConfig,
    ) -> Result<MinibatchStats, TrainError> {
        let (b, m) = (mbuf.len, mbuf.m);
        let eps = cfg.clip_range;
        let inv_b = 1.0 / b as f32;

        // The shared advantage scale Z (and optional centring) of the combined advantage.
        let (mean, std) = mean_std(&mbuf.combined[..b]);
        let shift = if cfg.center_advantage { mean } else { 0.0 };
        let z = if cfg.normalize_advantage {
            std + 1e-8
        } else {
            1.0
        };

        // Actor forward.
        let policy = &self.policy;
        let out = policy
            .actor
            .forward(&mbuf.obs[..b * mbuf.d], b, &mut self.ws.actor);
        let logp = &mut mbuf.new_log_probs;
        let entropy = match &policy.head {
            ActionHead::Gaussian { log_std } => {
                dist::gaussian_log_prob(out, log_std, &mbuf.actions[..b * mbuf.a], &mut logp[..b]);
                dist::gaussian_entropy(log_std) as f64
            }
            ActionHead::Categorical { n } => {
                dist::categorical_log_prob(out, *n, &mbuf.actions[..b], &mut logp[..b]);
                dist::categorical_entropy(out, *n, &mut mbuf.entropies[..b]);
                mbuf.entropies[..b].iter().map(|&x| x as f64).sum::<f64>() / b as f64
            }
        };

        // Clipped surrogate and its gradient with respect to each log-probability.
        let mut st = MinibatchStats {
            surrogates: vec![0.0; m],
            entropy,
            ..Default::default()
        };
        for (i, &lp) in logp[..b].iter().enumerate() {
            let log_ratio = lp - mbuf.log_probs[i];
            let ratio = log_ratio.exp();
            let clipped = ratio.clamp(1.0 - eps, 1.0 + eps);
            let adv = (mbuf.combined[i] - shift) / z;
            let (s1, s2) = (ratio * adv, clipped * adv);
            st.policy_loss -= s1.min(s2) as f64;
            mbuf.grad_logp[i] = match combine {
                Combine::Advantage => {
                    if s1 <= s2 {
                        -ratio * adv * inv_b
                    } else {
                        0.0
                    }
                }
                Combine::Surrogate => (0..m)
                    .map(|j| {
                        let aj = mbuf.advantages[i * m + j] / z;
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
                let aj = mbuf.advantages[i * m + j];
                st.surrogates[j] -= (ratio * aj).min(clipped * aj) as f64;
            }
            st.approx_kl += ((ratio - 1.0) - log_ratio) as f64;
            if (ratio - 1.0).abs() > eps {
                st.clip_fraction += 1.0;
            }
        }
        st.policy_loss /= b as f64;
        st.approx_kl /= b as f64;
        st.clip_fraction /= b as f64;
        st.surrogates.iter_mut().for_each(|s| *s /= b as f64);
        if !st.policy_loss.is_finite() {
            return Err(TrainError::NonFinite {
                what: "policy loss".into(),
                update: self.updates + 1,
            });
        }

        // Actor backward (policy gradient + entropy bonus).
        grads.actor.iter_mut().for_each(|g| *g = 0.0);
        grads.log_std.iter_mut().for_each(|g| *g = 0.0);
        let out = self.ws.actor.output();
        match &policy.head {
            ActionHead::Gaussian { log_std } => {
                dist::gaussian_log_prob_backward(
                    out,
                    log_std,
                    &mbuf.actions[..b * mbuf.a],
                    &mbuf.grad_logp[..b],
                    &mut mbuf.grad_out[..b * mbuf.a],
                    &mut grads.log_std,
                );
                grads.log_std.iter_mut().for_each(|g| *g -= cfg.ent_coef);
            }
            ActionHead::Categorical { n } => {
                let ge = vec![-cfg.ent_coef * inv_b; b];
                dist::categorical_backward(
                    out,
                    *n,
                    &mbuf.actions[..b],
                    &mbuf.grad_logp[..b],
                    &ge,
                    &mut mbuf.grad_out[..b * n],
                );
            }
        }
        let out_dim = policy.actor.out_dim();
        policy.actor.backward(
            &mut self.ws.actor,
            &mbuf.grad_out[..b * out_dim],
            &mut grads.actor,
        );

        // Critic forward and backward: squared error on normalised targets, optionally clipped.
        policy.critic.forward(
            &mbuf.obs[..b * mbuf.d],
            b,
            &mut self.ws.critics,
            &mut mbuf.values,
        );
        let mut value_loss = 0.0f64;
        for k in 0..b * m {
            let (v, t, old) = (mbuf.values[k], mbuf.targets[k], mbuf.old_values[k]);
            let (mut err, mut pass) = (v - t, 1.0);
            if let Some(c) = cfg.clip_range_vf {
                let vc = old + (v - old).clamp(-c, c);
                if (vc - t).powi(2) > err.powi(2) {
                    pass = if (v - old).abs() < c { 1.0 } else { 0.0 };
                    err = vc - t;
                }
            }
            value_loss += (err * err) as f64;
            mbuf.grad_values[k] = cfg.vf_coef * 2.0 * err * pass * inv_b;
        }
        st.value_loss = value_loss / b as f64;
        if !st.value_loss.is_finite() {
            return Err(TrainError::NonFinite {
                what: "value loss".into(),
                update: self.updates + 1,
            });
        }
        grads
            .critics
            .iter_mut()
            .for_each(|g| g.iter_mut().for_each(|x| *x = 0.0));
        policy.critic.backward(
            &mut self.ws.critics,
            &mbuf.grad_values[..b * m],
            &mut grads.critics,
        );

        // One global gradient-norm clip, then Adam on every buffer.
        let mut all: Vec<&mut [f32]> = vec![&mut grads.actor, &mut grads.log_std];
        all.extend(grads.critics.iter_mut().map(|g| g.as_mut_slice()));
        st.grad_norm = clip_grad_norm(&mut all, cfg.max_grad_norm) as f64;
        if !st.grad_norm.is_finite() {
            return Err(TrainError::NonFinite {
                what: "gradient".into(),
                update: self.updates + 1,
            });
        }
        self.opt
            .actor
            .step(self.policy.actor.params_mut(), &grads.actor, lr);
        if let ActionHead::Gaussian { log_std } = &mut self.policy.head {
            self.opt.log_std.step(log_std, &grads.log_std, lr);
        }
        for ((net, adam), g) in self
            .policy
            .critic
            .nets
            .iter_mut()
            .zip(&mut self.opt.critics)
            .zip(&grads.critics)
        {
            adam.step(net.params_mut(), g, lr);
        }
        Ok(st)
    }

    fn check_parameters(&self) -> Result<(), TrainError> {
        let finite = |p: &[f32]| p.iter().all(|x| x.is_finite());
        let mut ok = finite(self.policy.actor.params())
            && self.policy.critic.nets.iter().all(|n| finite(n.params()));
        if let ActionHead::Gaussian { log_std } = &self.policy.head {
            ok &= finite(log_std);
        }
        if ok {
            Ok(())
        } else {
            Err(TrainError::NonFinite {
                what: "network parameters".into(),
                update: self.updates + 1,
            })
        }
    }
}

/// Per-update learning statistics.
#[derive(Default)]
struct LearnStats {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
    grad_norm: f64,
    epochs: usize,
    /// Per-objective clipped surrogate losses `K_j` (raw units, first epoch, no entropy).
    surrogates: Vec<f64>,
    explained_variance: Vec<f64>,
    /// `E[A_j A_k]` over the rollout, raw GAE advantages (env order).
    advantage_moments: Vec<Vec<f64>>,
}

#[derive(Default)]
struct MinibatchStats {
    policy_loss: f64,
    value_loss: f64,
    entropy: f64,
    approx_kl: f64,
    clip_fraction: f64,
    grad_norm: f64,
    surrogates: Vec<f64>,
}

/// A minibatch gathered from the rollout buffer, with its scratch buffers.
struct Minibatch {
    len: usize,
    d: usize,
    a: usize,
    m: usize,
    obs: Vec<f32>,
    actions: Vec<f32>,
    log_probs: Vec<f32>,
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
    fn new(cap: usize, d: usize, a: usize, m: usize, actor_out: usize) -> Self {
        Minibatch {
            len: 0,
            d,
            a,
            m,
            obs: vec![0.0; cap * d],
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

    fn gather(
        &mut self,
        idx: &[usize],
        buf: &RolloutBuffer,
        combined: &[f32],
        targets: &[f32],
        old: &[f32],
    ) {
        let (d, a, m) = (self.d, self.a, self.m);
        self.len = idx.len();
        for (k, &i) in idx.iter().enumerate() {
            self.obs[k * d..(k + 1) * d].copy_from_slice(&buf.obs[i * d..(i + 1) * d]);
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

/// Fisher–Yates shuffle driven by the trainer's generator (reproducible).
fn shuffle(v: &mut [usize], rng: &mut ChaCha8Rng) {
    for i in (1..v.len()).rev() {
        let j = rng.random_range(0..=i);
        v.swap(i, j);
    }
}

fn mean_std(x: &[f32]) -> (f32, f32) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().map(|&v| v as f64).sum::<f64>() / n;
    let var = x.iter().map(|&v| (v as f64 - mean).powi(2)).sum::<f64>() / n;
    (mean as f32, var.sqrt() as f32)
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

/// Priority order (names) → env objective indices; empty = env order.
fn resolve_order(order: &[String], spec: &EnvSpec) -> Result<Vec<usize>, TrainError> {
    let m = spec.num_objectives();
    if order.is_empty() {
        return Ok((0..m).collect());
    }
    let idx = order
        .iter()
        .map(|name| {
            spec.objective_index(name).ok_or_else(|| {
                TrainError::Config(format!(
                    "lppo.order names `{name}`, which is not an objective of {} ({})",
                    spec.name,
                    spec.objectives.join(", ")
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut sorted = idx.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != m || idx.len() != m {
        return Err(TrainError::Config(format!(
            "lppo.order must list each of {}'s objectives ({}) exactly once",
            spec.name,
            spec.objectives.join(", ")
        )));
    }
    Ok(idx)
}

/// Priority-order values → env objective order.
fn to_env_order(prio: &[f64], order: &[usize]) -> Vec<f64> {
    let mut out = vec![0.0; prio.len()];
    for (k, &j) in order.iter().enumerate() {
        out[j] = prio[k];
    }
    out
}

#[cfg(test)]
mod held_noise_tests {
    use super::*;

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
