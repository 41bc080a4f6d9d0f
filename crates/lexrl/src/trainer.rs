//! The PPO / LPPO trainer. One [`Trainer::update`] is one PPO iteration, read top to bottom
//! like Stable-Baselines3's `learn()`: collect a rollout ([`crate::rollout`]), take clipped
//! policy-gradient steps on it ([`crate::optimise`], the loss in [`crate::loss`]), move the
//! multipliers ([`crate::lexicographic`]), and return the update's named records
//! ([`crate::progress`]).
//!
//! PPO is this loop with one objective and `c = [1]`. With `m ≥ 2` objectives the actor's
//! advantage is `Â = Σ_j c_j A_j / Z` (docs/design.md §4), `Z` one shared scale, so an LPPO update
//! *is* a PPO update on the reward `Σ_j c_j R_j` — which is why the final `c` can be read as
//! reward weights.

use std::time::Instant;

use se_env::{EnvSpec, VecEnv};

use crate::buffer::RolloutBuffer;
use crate::episodes::EpisodeWindow;
use crate::lagrange::{Combine, LppoConfig, Multipliers, ThresholdReport};
use crate::lexicographic::Lexicographic;
use crate::mean_action::{MeanActionEnv, MeanActionProgress};
use crate::optimise::{self, LearnSettings};
use crate::policy::{ActionHead, Policy, PolicyWorkspace};
use crate::progress::Records;
use crate::rollout::{Actor, Collector, Rollout};
use crate::state::TrainerState;
use crate::Signal;
use crate::{PpoConfig, TrainError};

mod lr_budget;

/// Everything that decides a training run.
#[derive(Clone, Debug, PartialEq)]
pub struct TrainConfig {
    pub seed: u64,
    pub total_steps: u64,
    pub ppo: PpoConfig,
    /// `Some` for LPPO (`m ≥ 2`), `None` for PPO (`m = 1`).
    pub lppo: Option<LppoConfig>,
}

/// The PPO/LPPO training loop over one vector env.
pub struct Trainer {
    cfg: TrainConfig,
    spec: EnvSpec,
    /// LPPO's settings and priority order (`None` for PPO).
    lex: Option<Lexicographic>,
    state: TrainerState,
    collector: Collector,
    ws: PolicyWorkspace,
    /// With `lppo.mean_action_estimate` on a continuous action space: the env beside the
    /// rollout that acts on the policy's mean ([`Trainer::set_mean_action_env`]).
    mean_action_env: Option<MeanActionEnv>,
    /// A resumed run's saved mean-action env, restored when the env is given.
    pub(crate) mean_action_saved: Option<(Vec<u8>, MeanActionProgress)>,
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
        if let Some(l) = cfg
            .lppo
            .as_ref()
            .filter(|l| l.mean_action_envs >= cfg.ppo.num_envs)
        {
            return Err(TrainError::Config(format!(
                "lppo.mean_action_envs = {} leaves no env to learn from: it must be below ppo.num_envs = {}",
                l.mean_action_envs, cfg.ppo.num_envs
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
            Some(l) => Some(Lexicographic::new(l, &spec)?),
        };
        let multipliers = lex.as_ref().map(Lexicographic::initial_multipliers);
        let state = TrainerState::new(&cfg, &spec, multipliers);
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
            spec,
            lex,
            state,
            collector: Collector::new(env, buffer),
            ws: PolicyWorkspace::default(),
            mean_action_env: None,
            mean_action_saved: None,
        })
    }

    /// Whether the run measures its policies on their mean action beside the rollout: LPPO
    /// with `lppo.mean_action_estimate` on a continuous (Gaussian) action space. A discrete
    /// policy's argmax can loop where its samples do not, so discrete runs keep their sampled
    /// measurement alone.
    pub fn wants_mean_action_env(&self) -> bool {
        self.lex
            .as_ref()
            .is_some_and(|l| l.cfg.mean_action_estimate && l.cfg.signal == Signal::Constraint)
            && matches!(self.state.policy.head, ActionHead::Gaussian { .. })
    }

    /// Gives the run its mean-action env: one env of the same problem (refused otherwise),
    /// reset with a seed of its own, stepped `ppo.n_steps` steps per update on the policy's
    /// mean ([`crate::mean_action`]). Ignored where [`Trainer::wants_mean_action_env`] is
    /// false. Nothing of it reaches the rollout or the update.
    pub fn set_mean_action_env(&mut self, env: Box<dyn VecEnv>) -> Result<(), TrainError> {
        if !self.wants_mean_action_env() {
            return Ok(());
        }
        if env.spec() != &self.spec {
            return Err(TrainError::Config(format!(
                "the mean-action env is {}, the run's env {}",
                env.spec().name,
                self.spec.name
            )));
        }
        let seed = se_env::seed_for_env(self.cfg.seed, self.cfg.ppo.num_envs);
        let mut env = MeanActionEnv::new(env, seed)?;
        if let Some((bytes, progress)) = self.mean_action_saved.take() {
            env.restore(&bytes, &progress)?;
        }
        self.mean_action_env = Some(env);
        Ok(())
    }

    /// The mean-action env, if the run has one (for checkpoints).
    pub(crate) fn mean_action_env(&self) -> Option<&MeanActionEnv> {
        self.mean_action_env.as_ref()
    }

    /// Collects one rollout and learns from it. Returns the update's progress records.
    pub fn update(&mut self) -> Result<Records, TrainError> {
        let start = Instant::now();
        let progress = self.progress();
        let coefs = self.learning_coefficients(progress);
        let schedule_progress = self.lr_schedule_progress(progress);
        let (total_updates, steps_per_update) = (self.total_updates(), self.steps_per_update());
        let mean_envs = self.lex.as_ref().map_or(0, |l| l.cfg.mean_action_envs);
        let s = &mut self.state;

        // Rollout: n_steps in every env, then GAE per objective.
        let actor = Actor {
            policy: &mut s.policy,
            ws: &mut self.ws,
            rng: &mut s.rng,
            noise: &mut s.noise,
            env_steps: &mut s.env_steps,
            discounted: s.discounted.as_mut(),
            mean_envs,
        };
        let Rollout {
            episodes: finished,
            discounted,
        } = self.collector.collect(actor, &self.cfg.ppo)?;
        for ep in &finished {
            s.window.push(ep.clone());
        }
        // The mean-action env: the policy that collected the rollout, on its mean.
        let mean_action = match &mut self.mean_action_env {
            Some(env) if self.lex.is_some() => Some(env.run(
                &s.policy,
                &mut self.ws,
                self.cfg.ppo.n_steps,
                self.cfg.ppo.gamma,
            )?),
            _ => None,
        };

        // Optimisation: epochs of minibatch steps on the combined advantage.
        let learning_rate = self.cfg.ppo.learning_rate_at(schedule_progress);
        let ppo = PpoConfig {
            ent_coef: self.cfg.ppo.ent_coef_at(progress),
            ..self.cfg.ppo.clone()
        };
        let settings = LearnSettings {
            cfg: &ppo,
            learning_rate,
            coefs: &coefs,
            combine: self
                .lex
                .as_ref()
                .map_or(Combine::Advantage, |l| l.cfg.combine),
            update: s.updates + 1,
            mean_envs,
        };
        let stats = optimise::learn(
            &mut s.policy,
            &mut s.optimisers,
            &mut self.ws,
            &mut s.rng,
            &self.collector.buffer,
            &settings,
        )?;
        s.updates += 1;
        let after = s.updates as f64 / total_updates as f64;

        // Lexicographic bookkeeping: the multipliers move on this update's evidence, and when
        // the rule says so (the end of a probe, the constraint rule's second hold, …) the
        // networks start again.
        let mut multiplier_step = None;
        if let (Some(lex), Some(multipliers)) = (&self.lex, &mut s.multipliers) {
            let evidence = lex.evidence(
                &stats,
                &s.window,
                &finished,
                &discounted,
                mean_envs,
                mean_action.as_ref(),
            );
            let step = multipliers.update(&evidence, progress, after);
            let settled = multipliers.settled();
            s.coefficient_history
                .push(lex.to_env_order(&step.coefficients));
            if step.keep_probe {
                s.keep_probe_networks();
            }
            let from_probe = step.from_probe && s.resume_probe_networks();
            if step.restart && !from_probe {
                s.restart_networks(&self.spec, &self.cfg.ppo);
            }
            if settled {
                s.probe_networks = None; // nothing starts from them after the settle
            }
            multiplier_step = Some(step);
        }
        let elapsed = start.elapsed().as_secs_f64();
        s.wall_s += elapsed;

        // Progress records.
        let mut rec = Records::new();
        rec.record("update", s.updates as f64);
        rec.record("env_steps", s.env_steps as f64);
        rec.record("episodes", s.window.total as f64);
        rec.record("learning_rate", learning_rate as f64);
        s.window.record(&mut rec, &self.spec);
        stats.record(&mut rec, &self.spec.objectives);
        if let (Some(lex), Some(multipliers), Some(moved)) =
            (&self.lex, &s.multipliers, &multiplier_step)
        {
            lex.record(&mut rec, &self.spec, multipliers, moved, &stats, progress);
        }
        rec.record("time/steps_per_s", steps_per_update as f64 / elapsed);
        rec.record("time/wall_s", s.wall_s);
        Ok(rec)
    }

    pub fn config(&self) -> &TrainConfig {
        &self.cfg
    }
    pub fn spec(&self) -> &EnvSpec {
        &self.spec
    }
    pub fn policy(&self) -> &Policy {
        &self.state.policy
    }
    pub fn env_steps(&self) -> u64 {
        self.state.env_steps
    }
    pub fn updates(&self) -> u64 {
        self.state.updates
    }
    pub fn wall_s(&self) -> f64 {
        self.state.wall_s
    }
    pub fn episodes_seen(&self) -> u64 {
        self.state.window.total
    }
    pub fn recent_episodes(&self) -> &EpisodeWindow {
        &self.state.window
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
        self.state.updates >= self.total_updates()
    }

    /// The fraction of the run's updates made so far.
    fn progress(&self) -> f64 {
        self.state.updates as f64 / self.total_updates() as f64
    }

    /// The lexicographic settings with the current multipliers (`None` for PPO).
    fn lexicographic(&self) -> Option<(&Lexicographic, &Multipliers)> {
        Some((self.lex.as_ref()?, self.state.multipliers.as_ref()?))
    }

    /// Current coefficients in the env's objective order (`[1]` for PPO).
    pub fn coefficients(&self) -> Vec<f64> {
        match self.lexicographic() {
            None => vec![1.0],
            Some((lex, multipliers)) => lex.coefficients(multipliers),
        }
    }

    /// The coefficients the actor learns with at `progress`: [`Trainer::coefficients`] with
    /// LPPO's warm-up factor on every priority but the lowest.
    fn learning_coefficients(&self, progress: f64) -> Vec<f64> {
        match self.lexicographic() {
            None => vec![1.0],
            Some((lex, multipliers)) => lex.learning_coefficients(multipliers, progress),
        }
    }

    /// Where in `ppo.lr_schedule` the learning rate is at `progress`: `progress` itself, but
    /// in an LPPO run whose rule fixes the multipliers at some point `s` and with
    /// `lppo.settled_lr_restart` (or `lppo.fresh_lr_restart` where the networks started
    /// afresh there, or `lppo.unconverged_lr_restart` where the learner was unfinished when the
    /// controller took it over), the final phase follows the schedule afresh: `(progress − s) /
    /// (1 − s)` from `s` on — for an unfinished learner with `lppo.unfinished_lr_budget`, or a
    /// settle on the floor with `lppo.floored_lr_budget`, after holding the schedule's start
    /// long enough to sum a run's learning ([`lr_budget`]). New networks at the settle, fresh
    /// or the probe's (`lppo.floored_from_probe`), count as fresh here.
    fn lr_schedule_progress(&self, progress: f64) -> f64 {
        let Some((lex, multipliers)) = self.lexicographic() else {
            return progress;
        };
        let owed_a_run = |s: f64| {
            progress >= s
                && !multipliers.fresh_at_settle()
                && ((lex.cfg.unconverged_lr_restart
                    && lex.cfg.unfinished_lr_budget
                    && multipliers.unfinished_at_settle())
                    || (lex.cfg.floored_lr_budget && multipliers.settled_on_floor()))
        };
        match multipliers.settles_at() {
            Some(s)
                if (lex.cfg.settled_lr_restart
                    || (lex.cfg.fresh_lr_restart && multipliers.fresh_at_settle())
                    || (lex.cfg.unconverged_lr_restart && multipliers.unfinished_at_settle())
                    || owed_a_run(s))
                    && progress >= s
                    && s < 1.0 =>
            {
                if owed_a_run(s) {
                    let started = multipliers.networks_started_at();
                    let held = lr_budget::held_at_start(&self.cfg.ppo, started, s);
                    return lr_budget::final_schedule_progress(progress, s, held);
                }
                (progress - s) / (1.0 - s)
            }
            _ => progress,
        }
    }

    /// The coefficients averaged over the last `final_average_frac` of updates (env order).
    pub fn final_coefficients(&self) -> Option<Vec<f64>> {
        let (lex, multipliers) = self.lexicographic()?;
        Some(lex.final_coefficients(multipliers, &self.state.coefficient_history))
    }

    /// The final coefficients as weights on raw rewards, lowest priority = 1 (env order).
    /// Advantages reach the actor in raw reward units (only a shared scale is applied), so no
    /// per-objective scaling needs folding in.
    pub fn weights(&self) -> Option<Vec<f64>> {
        let (lex, _) = self.lexicographic()?;
        Some(lex.as_weights(&self.final_coefficients()?))
    }

    /// The lowest weights LPPO can report (env order): `lppo.floor`, by default `β_j / β_lowest`
    /// (`λ ≥ 0`). A weight at this floor was set by the bound, not by a trade-off the
    /// multiplier rule measured.
    pub fn weight_floor(&self) -> Option<Vec<f64>> {
        let (lex, multipliers) = self.lexicographic()?;
        Some(lex.weight_floor(multipliers))
    }

    /// Per higher priority `(objective index, report)`: the rule's threshold estimate with
    /// its interval, the weight used, the floor and whether the weight sits on it (see
    /// `Multipliers::threshold_report`); `None` for PPO.
    pub fn threshold_report(&self) -> Option<Vec<(usize, ThresholdReport)>> {
        let (lex, multipliers) = self.lexicographic()?;
        Some(lex.threshold_report(multipliers))
    }

    /// The frontier rule's threshold estimates `ŵ_j` now, as `(objective index, ŵ_j)` for
    /// every priority but the lowest (see `Multipliers::threshold_estimates`); `None` for
    /// PPO, other multiplier rules, or before any episode has finished.
    pub fn threshold_estimates(&self) -> Option<Vec<(usize, f64)>> {
        let (lex, multipliers) = self.lexicographic()?;
        lex.threshold_estimates(multipliers)
    }

    /// Objective names in priority order (env order for PPO).
    pub fn priority_names(&self) -> Vec<String> {
        match &self.lex {
            None => self.spec.objectives.clone(),
            Some(lex) => lex.priority_names(&self.spec),
        }
    }

    /// What a checkpoint saves (with the envs' state).
    pub(crate) fn state(&self) -> &TrainerState {
        &self.state
    }

    /// The state a resume restores into (see [`crate::checkpoint`]).
    pub(crate) fn state_mut(&mut self) -> &mut TrainerState {
        &mut self.state
    }

    pub(crate) fn env(&self) -> &dyn VecEnv {
        self.collector.env.as_ref()
    }

    pub(crate) fn env_mut(&mut self) -> &mut dyn VecEnv {
        self.collector.env.as_mut()
    }
}
