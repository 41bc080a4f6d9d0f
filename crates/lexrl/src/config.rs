//! PPO's training hyperparameters (`[ppo]`); LPPO's (`[lppo]`) are
//! `crate::lagrange::settings`, beside the rules that read them.
//!
//! Every field has a default that follows common PPO practice (Stable-Baselines3 / CleanRL);
//! every field can be set from a config file or `--set section.key=value`.

use serde::{Deserialize, Serialize};

/// Hidden-layer activation of the actor and critic.
pub use se_nn::Activation;

/// How the learning rate evolves over training.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum LrSchedule {
    Constant,
    /// Linear decay to 0 at the end of training (starting at `anneal_start`).
    Linear,
}

/// PPO hyperparameters (shared by LPPO).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct PpoConfig {
    /// Parallel environments.
    pub num_envs: usize,
    /// Steps per environment per rollout.
    pub n_steps: usize,
    /// Passes over each rollout.
    pub epochs: usize,
    pub minibatch_size: usize,
    pub gamma: f64,
    pub gae_lambda: f64,
    pub clip_range: f32,
    /// Clip value predictions around the old ones by this much (in normalised units); off if absent.
    pub clip_range_vf: Option<f32>,
    pub ent_coef: f32,
    /// When set, the entropy coefficient moves linearly from `ent_coef` to this value, over
    /// the part of training after `anneal_start`.
    pub ent_coef_final: Option<f32>,
    pub vf_coef: f32,
    pub max_grad_norm: f32,
    pub learning_rate: f32,
    pub lr_schedule: LrSchedule,
    /// Fraction of training after which the annealed settings (a `linear` learning rate,
    /// `ent_coef_final`) move linearly to their final values; before it they stay at their
    /// initial ones. 0 = anneal over all of training (CleanRL's learning-rate anneal).
    pub anneal_start: f64,
    /// Stop the epochs of an update early once the approximate KL exceeds this.
    pub target_kl: Option<f32>,
    pub hidden: Vec<usize>,
    pub activation: Activation,
    /// Initial log standard deviation of the Gaussian policy.
    pub log_std_init: f32,
    /// Gaussian policies: each env's standard-normal exploration noise is redrawn every
    /// `noise_repeat` steps and at every episode start, and held in between (1 = a fresh draw
    /// every step, ordinary PPO). The action is still `μ(s) + σ·ε`, and PPO's ratios use the
    /// per-step Gaussian, as in gSDE with constant features (Raffin et al. 2022,
    /// `sde_sample_freq`): exploration becomes temporally coherent (a steer held for a
    /// second, not a second of jitter that averages out).
    pub noise_repeat: usize,
    /// Normalise observations with running statistics (saved with the policy).
    pub normalize_obs: bool,
    pub obs_clip: f32,
    /// Subtract the minibatch mean from the combined advantage before scaling it.
    pub center_advantage: bool,
    /// Scale the combined advantage by its minibatch standard deviation (the shared scale `Z`).
    pub normalize_advantage: bool,
    /// Critics regress returns normalised by running per-objective statistics; advantages
    /// handed to the actor stay in raw reward units.
    pub normalize_value_targets: bool,
    /// One critic MLP per objective instead of one MLP with a head per objective.
    pub separate_critics: bool,
    /// Step environments on rayon's threads (worth it when a step costs more than ~1 µs).
    pub parallel_envs: bool,
}

impl Default for PpoConfig {
    fn default() -> Self {
        PpoConfig {
            num_envs: 8,
            n_steps: 256,
            epochs: 10,
            minibatch_size: 256,
            gamma: 0.99,
            gae_lambda: 0.95,
            clip_range: 0.2,
            clip_range_vf: None,
            ent_coef: 0.0,
            ent_coef_final: None,
            vf_coef: 0.5,
            max_grad_norm: 0.5,
            learning_rate: 3e-4,
            lr_schedule: LrSchedule::Linear,
            anneal_start: 0.0,
            target_kl: None,
            hidden: vec![64, 64],
            activation: Activation::Tanh,
            log_std_init: 0.0,
            noise_repeat: 1,
            normalize_obs: true,
            obs_clip: 10.0,
            center_advantage: true,
            normalize_advantage: true,
            normalize_value_targets: true,
            separate_critics: false,
            parallel_envs: true,
        }
    }
}

impl PpoConfig {
    /// How far the annealed settings have moved at training `progress` (0 → 1): 0 until
    /// `anneal_start`, then linearly to 1 at the end.
    pub fn anneal_fraction(&self, progress: f64) -> f64 {
        ((progress - self.anneal_start) / (1.0 - self.anneal_start)).clamp(0.0, 1.0)
    }

    /// The learning rate at training `progress`.
    pub fn learning_rate_at(&self, progress: f64) -> f32 {
        match self.lr_schedule {
            LrSchedule::Constant => self.learning_rate,
            LrSchedule::Linear => {
                self.learning_rate * (1.0 - self.anneal_fraction(progress)) as f32
            }
        }
    }

    /// The entropy coefficient at training `progress`.
    pub fn ent_coef_at(&self, progress: f64) -> f32 {
        match self.ent_coef_final {
            None => self.ent_coef,
            Some(end) => {
                let f = self.anneal_fraction(progress) as f32;
                self.ent_coef + (end - self.ent_coef) * f
            }
        }
    }

    /// Checks values that would make training meaningless, naming the key.
    pub fn validate(&self) -> Result<(), String> {
        let positive = [
            ("ppo.num_envs", self.num_envs),
            ("ppo.n_steps", self.n_steps),
            ("ppo.epochs", self.epochs),
            ("ppo.minibatch_size", self.minibatch_size),
            ("ppo.noise_repeat", self.noise_repeat),
        ];
        for (key, v) in positive {
            if v == 0 {
                return Err(format!("{key} must be at least 1"));
            }
        }
        let unit = |key: &str, v: f64| {
            if (0.0..=1.0).contains(&v) {
                Ok(())
            } else {
                Err(format!("{key} = {v} is outside [0, 1]"))
            }
        };
        unit("ppo.gamma", self.gamma)?;
        unit("ppo.gae_lambda", self.gae_lambda)?;
        if !(0.0..1.0).contains(&self.anneal_start) {
            return Err(format!(
                "ppo.anneal_start = {} must be in [0, 1) (the fraction of training before annealing starts)",
                self.anneal_start
            ));
        }
        let nonneg = [
            ("ppo.clip_range", self.clip_range),
            ("ppo.ent_coef", self.ent_coef),
            ("ppo.ent_coef_final", self.ent_coef_final.unwrap_or(0.0)),
            ("ppo.vf_coef", self.vf_coef),
            ("ppo.max_grad_norm", self.max_grad_norm),
            ("ppo.learning_rate", self.learning_rate),
            ("ppo.obs_clip", self.obs_clip),
        ];
        for (key, v) in nonneg {
            if !(v.is_finite() && v >= 0.0) {
                return Err(format!("{key} = {v} must be a finite number ≥ 0"));
            }
        }
        if self.hidden.is_empty() || self.hidden.contains(&0) {
            return Err("ppo.hidden must list at least one layer size, each ≥ 1".into());
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn annealing_waits_for_anneal_start_then_is_linear_to_the_end() {
        let cfg = PpoConfig {
            learning_rate: 1e-3,
            lr_schedule: LrSchedule::Linear,
            ent_coef: 0.01,
            ent_coef_final: Some(0.002),
            anneal_start: 0.6,
            ..PpoConfig::default()
        };
        let close = |a: f32, b: f32| (a - b).abs() < 1e-9;
        for p in [0.0, 0.3, 0.6] {
            assert!(close(cfg.learning_rate_at(p), 1e-3));
            assert!(close(cfg.ent_coef_at(p), 0.01));
        }
        // Halfway through the annealed part (0.6 → 1.0).
        assert!(close(cfg.learning_rate_at(0.8), 5e-4));
        assert!(close(cfg.ent_coef_at(0.8), 0.006));
        assert!(close(cfg.learning_rate_at(1.0), 0.0));
        assert!(close(cfg.ent_coef_at(1.0), 0.002));
    }

    #[test]
    fn defaults_anneal_the_learning_rate_from_the_start_and_keep_the_entropy_coefficient() {
        let cfg = PpoConfig {
            ent_coef: 0.01,
            ..PpoConfig::default()
        };
        assert!((cfg.learning_rate_at(0.25) - 0.75 * cfg.learning_rate).abs() < 1e-9);
        assert_eq!(cfg.ent_coef_at(0.9), 0.01);
        let constant = PpoConfig {
            lr_schedule: LrSchedule::Constant,
            anneal_start: 0.5,
            ..cfg
        };
        assert_eq!(constant.learning_rate_at(0.99), constant.learning_rate);
    }

    #[test]
    fn anneal_start_outside_zero_one_is_rejected_by_name() {
        for bad in [-0.1, 1.0, f64::NAN] {
            let cfg = PpoConfig {
                anneal_start: bad,
                ..PpoConfig::default()
            };
            let err = cfg.validate().unwrap_err();
            assert!(err.contains("ppo.anneal_start"), "{err}");
        }
    }
}
