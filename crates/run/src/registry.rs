//! Env names → vector environments, built by the env's family ([`crate::families`]): the raw
//! env, the evaluation env (training aids removed) and the training env (scalarised when the
//! run has weights).

use anyhow::{anyhow, bail, Context, Result};
use se_env::{Scalarised, VecEnv};
use serde::Deserialize;
use toml::{Table, Value};

use crate::config::{EvalConfig, RunConfig};
use crate::families::{family_of, EnvRequest};
use crate::layers::merge_tables;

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

/// A run's config pointed at another env `env` (evaluating its policy there). Within one
/// family the run's env settings carry over; across families they mean nothing to the target,
/// so `env` starts from its own preset: its `[env_config]` (or none) and its `[eval]` settings
/// over the run's, and the run's objective names are dropped; what the target's family adopts
/// of the run's settings (`EnvFamily::adopt`: MetaDrive's soft-term form) is added.
pub fn config_for_env(cfg: &RunConfig, env: &str) -> Result<RunConfig> {
    let (from, to) = (family_of(&cfg.env)?, family_of(env)?);
    let mut out = cfg.clone();
    out.env = env.to_string();
    if std::ptr::eq(from, to) {
        return Ok(out);
    }
    out.env_config = Table::new();
    out.objectives.clear();
    if let Some(preset) = (to.preset)(env) {
        let mut preset: Table = toml::from_str(preset).expect("built-in presets parse");
        if let Some(Value::Table(env_config)) = preset.remove("env_config") {
            out.env_config = env_config;
        }
        if let Some(Value::Table(eval)) = preset.remove("eval") {
            let Value::Table(mut t) = Value::try_from(&out.eval).expect("[eval] serialises") else {
                unreachable!("a section serialises to a table")
            };
            merge_tables(&mut t, eval);
            out.eval =
                EvalConfig::deserialize(Value::Table(t)).context("the preset's [eval] section")?;
        }
    }
    (to.adopt)(env, &cfg.env_config, &mut out.env_config);
    (to.check_env_config)(&out.env_config)?;
    Ok(out)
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

    /// `observe` on `drive:turns` envs: training envs without settings, training envs with
    /// `env_config`, evaluation envs with it.
    fn plain_training_eval(
        env_config: &str,
        observe: fn(&mut dyn VecEnv) -> Vec<f32>,
    ) -> [Vec<f32>; 3] {
        let mut cfg = RunConfig::default();
        let training = |cfg: &RunConfig| {
            observe(
                make_raw_vec_env("drive:turns", 2, cfg, false)
                    .unwrap()
                    .as_mut(),
            )
        };
        let plain = training(&cfg);
        cfg.env_config = toml::from_str(env_config).unwrap();
        let with = training(&cfg);
        let eval = observe(make_eval_vec_env("drive:turns", 2, &cfg).unwrap().as_mut());
        [plain, with, eval]
    }

    #[test]
    fn evaluation_envs_start_at_the_spawn_even_with_exploring_starts() {
        let [plain, training, eval] = plain_training_eval(
            "[exploring_starts]\nfraction = 1.0\nmax_speed_kmh = 30.0",
            first_observation,
        );
        assert_ne!(
            plain, training,
            "exploring starts move the training env's start"
        );
        assert_eq!(plain, eval, "evaluation starts where the task does");
    }

    /// The observations along a steady left turn at full throttle.
    fn turning_observations(env: &mut dyn VecEnv) -> Vec<f32> {
        env.reset(3).unwrap();
        let n = env.num_envs();
        for _ in 0..15 {
            env.step(&[0.3, 1.0].repeat(n)).unwrap();
        }
        env.observations().to_vec()
    }

    #[test]
    fn evaluation_envs_drive_the_fitted_car_even_with_vehicle_randomisation() {
        let [plain, training, eval] = plain_training_eval(
            "[vehicle_randomisation]\nyaw_gain = 0.2\nlateral_limit = 0.2",
            turning_observations,
        );
        assert_ne!(plain, training, "the training envs drive other cars");
        assert_eq!(plain, eval, "evaluation drives the fitted car");
        let err = drive_config_error("[vehicle_randomisation]\nscrub = 2.0");
        assert!(
            err.contains("env_config.vehicle_randomisation.scrub = 2") && err.contains("[0, 0.9]"),
            "{err}"
        );
    }

    /// The error a `drive:turns` env with `env_config` is refused with.
    fn drive_config_error(env_config: &str) -> String {
        let cfg = RunConfig {
            env_config: toml::from_str(env_config).unwrap(),
            ..RunConfig::default()
        };
        make_raw_vec_env("drive:turns", 1, &cfg, false)
            .err()
            .expect("the setting is refused")
            .to_string()
    }

    #[test]
    fn an_edge_contact_outside_half_a_metre_is_refused_by_name() {
        let err = drive_config_error("edge_contact_m = 0.9");
        assert!(
            err.contains("env_config.edge_contact_m = 0.9") && err.contains("0.07"),
            "{err}"
        );
        let cfg = RunConfig {
            env_config: toml::from_str("edge_contact_m = 0.07").unwrap(),
            ..RunConfig::default()
        };
        make_raw_vec_env("drive:turns", 1, &cfg, false).unwrap();
    }

    #[test]
    fn env_settings_do_not_cross_families_and_the_targets_preset_applies() {
        let mut cfg = RunConfig {
            env: "drive:turns".into(),
            ..RunConfig::default()
        };
        cfg.env_config =
            toml::from_str("soft_terms = \"paper\"\n[exploring_starts]\nfraction = 0.5").unwrap();
        cfg.eval.episodes = 7;
        // Same family: the run's settings stay.
        let same = config_for_env(&cfg, "drive:turns-wide").unwrap();
        assert_eq!(same.env_config, cfg.env_config);
        // The MetaDrive adapter: its own preset's env settings and evaluation envs.
        let md = config_for_env(&cfg, "gym:safe_embed.metadrive:Turns-v0").unwrap();
        assert_eq!(md.env, "gym:safe_embed.metadrive:Turns-v0");
        assert_eq!(
            md.env_config,
            toml::from_str("envs_per_worker = 1").unwrap()
        );
        assert_eq!((md.eval.num_envs, md.eval.episodes), (2, 7));
        // Any other Python env, and back to a native one: no settings at all.
        assert!(config_for_env(&cfg, "gym:CartPole-v1")
            .unwrap()
            .env_config
            .is_empty());
        let mut gym = md.clone();
        gym.objectives = vec!["safety".into(), "task".into()];
        let back = config_for_env(&gym, "drive:turns").unwrap();
        assert!(back.env_config.is_empty() && back.objectives.is_empty());
        make_eval_vec_env("drive:turns", 1, &back).unwrap();
        // The penalty form of the soft terms reaches MetaDrive, as its adapter's keyword;
        // no other Python env gets it.
        cfg.env_config.insert("soft_terms".into(), "penalty".into());
        let md = config_for_env(&cfg, "gym:safe_embed.metadrive:Turns-v0").unwrap();
        assert_eq!(
            md.env_config,
            toml::from_str("envs_per_worker = 1\nenv_kwargs = { soft_terms = \"penalty\" }")
                .unwrap()
        );
        assert!(config_for_env(&cfg, "gym:CartPole-v1")
            .unwrap()
            .env_config
            .is_empty());
    }
}
