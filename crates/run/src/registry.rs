//! Environment names → vector environments (docs/design.md §3): native toys by name,
//! `drive:<scenario>` for the driving simulator, `gym:<id>` for the Python bridge.

use anyhow::{anyhow, bail, Result};
use std::sync::Arc;

use se_drive::{DriveConfig, DriveEnv, Scenario};
use se_env::{parse_weights, Env, NativeVecEnv, Scalarised, VecEnv};
use se_gym::{GymConfig, GymVecEnv};

use crate::config::{nearest, RunConfig};

/// Every name `make_vec_env` accepts, for help texts and suggestions.
pub fn known_env_names() -> Vec<String> {
    let mut names: Vec<String> = se_toys::names().iter().map(|s| s.to_string()).collect();
    names.extend(
        Scenario::builtin_names()
            .iter()
            .map(|s| format!("drive:{s}")),
    );
    names.push("gym:<id>".into());
    names
}

/// `num_envs` copies of the env `name`, configured by `cfg.env_config` — not scalarised.
pub fn make_raw_vec_env(
    name: &str,
    num_envs: usize,
    cfg: &RunConfig,
    parallel: bool,
) -> Result<Box<dyn VecEnv>> {
    if !cfg.objectives.is_empty() && !name.starts_with("gym:") {
        bail!("`objectives` renames a Python env's objectives; `{name}` names its own");
    }
    let env: Box<dyn VecEnv> = if let Some(scenario) = name.strip_prefix("drive:") {
        let drive_cfg = drive_config(cfg)?;
        let scenario = Arc::new(Scenario::load(scenario).map_err(|e| anyhow!("{e}"))?);
        let envs = (0..num_envs)
            .map(|_| Box::new(DriveEnv::new(scenario.clone(), &drive_cfg)) as Box<dyn Env>)
            .collect();
        Box::new(NativeVecEnv::new(envs, parallel))
    } else if let Some(id) = name.strip_prefix("gym:") {
        let mut gym_cfg = gym_config(cfg)?;
        if !cfg.objectives.is_empty() {
            gym_cfg.objective_names = Some(cfg.objectives.clone());
        }
        Box::new(GymVecEnv::new(id, num_envs, &gym_cfg).map_err(|e| anyhow!("{e}"))?)
    } else {
        let envs = (0..num_envs)
            .map(|_| se_toys::make(name).ok_or_else(|| unknown_env(name)))
            .collect::<Result<Vec<Box<dyn Env>>>>()?;
        Box::new(NativeVecEnv::new(envs, parallel))
    };
    Ok(env)
}

/// The env a policy is *evaluated* on: `name` as configured, minus training aids (the driving
/// simulator's exploring starts), so that evaluation measures the task itself.
pub fn make_eval_vec_env(name: &str, num_envs: usize, cfg: &RunConfig) -> Result<Box<dyn VecEnv>> {
    let mut cfg = cfg.clone();
    if name.starts_with("drive:") {
        cfg.env_config.remove("exploring_starts");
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
    if cfg.weights.trim().is_empty() {
        return Ok(env);
    }
    let weights =
        parse_weights(&cfg.weights, &env.spec().objectives).map_err(|e| anyhow!("{e}"))?;
    let steps = |frac: f64| (frac * cfg.steps as f64) as u64;
    let (hold, ramp) = (steps(cfg.weight_warmup.hold), steps(cfg.weight_warmup.ramp));
    Ok(Box::new(
        Scalarised::new(env, weights).with_warmup(hold, ramp),
    ))
}

/// The `[env_config]` table read as the Gymnasium bridge's settings.
pub fn gym_config(cfg: &RunConfig) -> Result<GymConfig> {
    toml::Value::Table(cfg.env_config.clone())
        .try_into()
        .map_err(|e: toml::de::Error| anyhow!("env_config (gym): {}", e.message().trim()))
}

/// The `[env_config]` table read as the driving simulator's settings.
pub fn drive_config(cfg: &RunConfig) -> Result<DriveConfig> {
    toml::Value::Table(cfg.env_config.clone())
        .try_into()
        .map_err(|e: toml::de::Error| anyhow!("env_config (drive): {}", e.message().trim()))
}

fn unknown_env(name: &str) -> anyhow::Error {
    let names = se_toys::names();
    let hint = nearest(name, names)
        .map(|n| format!(" (did you mean `{n}`?)"))
        .unwrap_or_default();
    anyhow!(
        "unknown env `{name}`{hint}; known: {}, drive:<scenario>, gym:<gymnasium id>",
        names.join(", ")
    )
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
