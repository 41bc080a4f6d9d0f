//! Env names → vector environments, built by the env's family ([`crate::families`]): the raw
//! env, the evaluation env (training aids removed) and the training env (scalarised when the
//! run has weights).

use anyhow::{anyhow, bail, Result};
use se_env::{Scalarised, VecEnv};

use crate::config::RunConfig;
use crate::families::{family_of, EnvRequest};

pub use crate::families::known_env_names;

/// `num_envs` copies of the env `name`, configured by `cfg.env_config` — not scalarised.
pub fn make_raw_vec_env(
    name: &str,
    num_envs: usize,
    cfg: &RunConfig,
    parallel: bool,
) -> Result<Box<dyn VecEnv>> {
    let family = family_of(name)?;
    if !cfg.objectives.is_empty() && !family.renames_objectives {
        bail!("`objectives` renames a Python env's objectives; `{name}` names its own");
    }
    (family.make)(&EnvRequest {
        name,
        num_envs,
        env_config: &cfg.env_config,
        objectives: &cfg.objectives,
        parallel,
    })
}

/// The env a policy is *evaluated* on: `name` as configured, minus training aids (the driving
/// simulator's exploring starts), so that evaluation measures the task itself.
pub fn make_eval_vec_env(name: &str, num_envs: usize, cfg: &RunConfig) -> Result<Box<dyn VecEnv>> {
    let mut cfg = cfg.clone();
    for key in family_of(name)?.training_only {
        cfg.env_config.remove(*key);
    }
    make_raw_vec_env(name, num_envs, &cfg, true)
}

/// The training env: the raw env, scalarised when `cfg.weights` is set.
pub fn make_vec_env(
    name: &str,
    num_envs: usize,
    cfg: &RunConfig,
    parallel: bool,
) -> Result<Box<dyn VecEnv>> {
    let env = make_raw_vec_env(name, num_envs, cfg, parallel)?;
    if cfg.weights.is_empty() {
        return Ok(env);
    }
    let weights = cfg
        .weights
        .for_objectives(&env.spec().objectives)
        .map_err(|e| anyhow!("{e}"))?;
    let steps = |frac: f64| (frac * cfg.steps as f64) as u64;
    let (hold, ramp) = (steps(cfg.warmup.hold), steps(cfg.warmup.ramp));
    Ok(Box::new(
        Scalarised::new(env, weights).with_warmup(hold, ramp),
    ))
}

#[cfg(test)]
mod tests {
    use super::*;

    fn first_observation(env: &mut dyn VecEnv) -> Vec<f32> {
        env.reset(3).unwrap();
        env.observations().to_vec()
    }

    #[test]
    fn evaluation_envs_start_at_the_spawn_even_with_exploring_starts() {
        let mut cfg = RunConfig::default();
        let plain = first_observation(
            make_raw_vec_env("drive:turns", 4, &cfg, false)
                .unwrap()
                .as_mut(),
        );
        cfg.env_config =
            toml::from_str("[exploring_starts]\nfraction = 1.0\nmax_speed_kmh = 30.0").unwrap();
        let training = first_observation(
            make_raw_vec_env("drive:turns", 4, &cfg, false)
                .unwrap()
                .as_mut(),
        );
        assert_ne!(
            plain, training,
            "exploring starts move the training env's start"
        );
        let eval = first_observation(make_eval_vec_env("drive:turns", 4, &cfg).unwrap().as_mut());
        assert_eq!(plain, eval, "evaluation starts where the task does");
    }
}
