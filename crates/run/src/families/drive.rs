//! The native driving simulator (`se_drive`), as `drive:<scenario>`: `[env_config]` is its
//! `DriveConfig`; it drives a scenario (so it has the scripted driver and a track figure) and a
//! benchmark.

use std::sync::Arc;

use anyhow::{anyhow, Result};
use se_drive::{DriveConfig, DriveEnv, Scenario};
use toml::Table;
use se_env::{Env, VecEnv};

use super::{native, read_env_config, BenchRequest, BenchResult, EnvFamily, EnvRequest};

pub static FAMILY: EnvFamily = EnvFamily {
    name: "drive",
    pattern: "drive:<scenario>",
    claims: |env| drive_scenario(env).is_some(),
    names: || {
        Scenario::builtin_names()
            .iter()
            .map(|s| format!("drive:{s}"))
            .collect()
    },
    make: make_drive,
    check_env_config: check_drive_config,
    training_only: &["exploring_starts", "vehicle_randomisation"],
    preset: |_| None,
    renames_objectives: false,
    simulator: |_| "drive".into(),
    runs_in_workers: false,
    scenario: drive_scenario,
    bench: Some(bench_drive),
    adopt: |_, _, _| {},
};

/// `drive:<scenario>` → the scenario.
fn drive_scenario(env: &str) -> Option<&str> {
    env.strip_prefix("drive:")
}

fn check_drive_config(env_config: &Table) -> Result<()> {
    let cfg: DriveConfig = read_env_config(env_config, "drive")?;
    if !(0.0..=0.5).contains(&cfg.edge_contact_m) {
        return Err(anyhow!(
            "env_config.edge_contact_m = {}: expected metres in [0, 0.5] (MetaDrive's is {})",
            cfg.edge_contact_m,
            se_drive::env::EDGE_CONTACT_M
        ));
    }
    if let Err((key, msg)) = cfg.vehicle_randomisation.check() {
        return Err(anyhow!("env_config.vehicle_randomisation.{key} = {msg}"));
    }
    let max = se_drive::scenario::MAX_HORIZON;
    match cfg.horizon {
        Some(h) if !(1..=max).contains(&h) => Err(anyhow!(
            "env_config.horizon = {h} steps; expected 1 to {max}"
        )),
        _ => Ok(()),
    }
}

fn make_drive(req: &EnvRequest<'_>) -> Result<Box<dyn VecEnv>> {
    check_drive_config(req.env_config)?;
    let drive_cfg: DriveConfig = read_env_config(req.env_config, "drive")?;
    let scenario = drive_scenario(req.name).unwrap_or(req.name);
    let scenario = Arc::new(Scenario::load(scenario).map_err(|e| anyhow!("{e}"))?);
    let envs = (0..req.num_envs)
        .map(|_| Box::new(DriveEnv::new(scenario.clone(), &drive_cfg)) as Box<dyn Env>)
        .collect();
    Ok(native(envs, req.parallel))
}

/// Steps/s of one driving env on one thread (random and scripted actions) and of a vector env
/// on `req.threads` threads.
fn bench_drive(req: &BenchRequest<'_>) -> Result<BenchResult> {
    let scenario = Scenario::load(drive_scenario(req.name).unwrap_or(req.name))?;
    let report =
        se_drive::bench::bench_env(&scenario, &DriveConfig::default(), req.threads, req.seconds);
    BenchResult::of(&report)
}
