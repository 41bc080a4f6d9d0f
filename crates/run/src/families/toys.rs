//! The native toys (`se_toys`), named by their names (`pendulum`, `lex-grid`, …): no settings.

use anyhow::{anyhow, Result};
use se_env::VecEnv;

use super::{native, unknown_env, EnvFamily, EnvRequest, PENDULUM_PRESET};

pub static FAMILY: EnvFamily = EnvFamily {
    name: "toys",
    pattern: "a toy name",
    claims: |env| se_toys::names().contains(&env),
    names: || se_toys::names().iter().map(|s| s.to_string()).collect(),
    make: make_toy,
    check_env_config: |t| {
        if let Some(key) = t.keys().next() {
            return Err(anyhow!(
                "env_config (toys): unknown field `{key}`; the toys take no settings"
            ));
        }
        Ok(())
    },
    training_only: &[],
    preset: |env| (env == "pendulum").then_some(PENDULUM_PRESET),
    renames_objectives: false,
    simulator: |_| "toys".into(),
    runs_in_workers: false,
    scenario: |_| None,
    bench: None,
    adopt: |_, _, _| {},
};

fn make_toy(req: &EnvRequest<'_>) -> Result<Box<dyn VecEnv>> {
    let envs = (0..req.num_envs)
        .map(|_| se_toys::make(req.name).ok_or_else(|| unknown_env(req.name)))
        .collect::<Result<Vec<_>>>()?;
    Ok(native(envs, req.parallel))
}
