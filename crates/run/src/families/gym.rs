//! Any Gymnasium env through the Python bridge (`se_gym`), as `gym:<id>` or `gym:<module>:<id>`:
//! `[env_config]` is its `GymConfig`; its envs run in worker processes; the MetaDrive adapter
//! has a preset and takes the driving simulator's soft-term form.

use anyhow::{anyhow, Result};
use se_env::VecEnv;
use se_gym::{GymConfig, GymVecEnv};
use toml::Table;

use super::{read_env_config, BenchRequest, BenchResult, EnvFamily, EnvRequest, PENDULUM_PRESET};

pub static FAMILY: EnvFamily = EnvFamily {
    name: "gym",
    pattern: "gym:<gymnasium id>",
    claims: |env| gym_id(env).is_some(),
    names: Vec::new,
    make: make_gym,
    check_env_config: |t| read_env_config::<GymConfig>(t, "gym").map(drop),
    training_only: &[],
    preset: |env| match env {
        "gym:Pendulum-v1" => Some(PENDULUM_PRESET),
        // MetaDrive allows one simulator per process: one env per worker, as many envs as
        // a 2-core machine has cores (raise ppo.num_envs together with --workers).
        _ if env.starts_with("gym:safe_embed.metadrive:") => Some(
            "[ppo]\nnum_envs = 2\nn_steps = 1024\n[eval]\nnum_envs = 2\n\
             [selection]\nnum_envs = 2\n[env_config]\nenvs_per_worker = 1\n",
        ),
        _ => None,
    },
    renames_objectives: true,
    // The module that registers the env (`gym:safe_embed.metadrive:Turns-v0` →
    // `gym:safe_embed.metadrive`), or `gym` for an env gymnasium itself registers.
    simulator: |env| match gym_id(env).and_then(|id| id.rsplit_once(':')) {
        Some((module, _)) => format!("gym:{module}"),
        None => "gym".into(),
    },
    runs_in_workers: true,
    scenario: |_| None,
    bench: Some(bench_gym),
    adopt: adopt_soft_terms,
};

/// The MetaDrive adapter takes the driving simulator's `soft_terms` as a keyword of its env
/// (`env_kwargs.soft_terms`), so a policy trained on the penalty form is evaluated and
/// fine-tuned on the same form there. The paper's form is the adapter's default and is not
/// written (a transfer stage of such a run resolves as before).
fn adopt_soft_terms(env: &str, other: &Table, env_config: &mut Table) {
    let Some(form) = other.get("soft_terms") else {
        return;
    };
    if !env.starts_with("gym:safe_embed.metadrive:") || form.as_str() == Some("paper") {
        return;
    }
    let kwargs = env_config
        .entry("env_kwargs")
        .or_insert_with(|| toml::Value::Table(Table::new()));
    if let toml::Value::Table(kwargs) = kwargs {
        kwargs.entry("soft_terms").or_insert_with(|| form.clone());
    }
}

/// `gym:<id>` → the gymnasium id.
fn gym_id(env: &str) -> Option<&str> {
    env.strip_prefix("gym:")
}

fn make_gym(req: &EnvRequest<'_>) -> Result<Box<dyn VecEnv>> {
    let mut gym_cfg: GymConfig = read_env_config(req.env_config, "gym")?;
    if !req.objectives.is_empty() {
        gym_cfg.objective_names = Some(req.objectives.to_vec());
    }
    let id = gym_id(req.name).unwrap_or(req.name);
    Ok(Box::new(
        GymVecEnv::new(id, req.num_envs, &gym_cfg).map_err(|e| anyhow!("{e}"))?,
    ))
}

/// The bridge's steps/s with 1, 2 and 4 workers next to a plain Python loop over the same
/// envs, in the same run. Its speed is not known in advance, so `req.seconds` sets the length:
/// 2000 vector steps per second asked for.
fn bench_gym(req: &BenchRequest<'_>) -> Result<BenchResult> {
    let steps = (req.seconds * 2000.0).max(200.0) as usize;
    let id = gym_id(req.name).unwrap_or(req.name);
    let report = se_gym::bench_bridge(
        id,
        &GymConfig::default(),
        req.envs_per_worker,
        &[1, 2, 4],
        steps,
    )?;
    BenchResult::of(&report)
}
