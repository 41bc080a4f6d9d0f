//! One evaluation stage (a `[transfer]` evaluation, `crate::transfer`): the policy of a finished
//! run evaluated on an env, with that env's own preset, into `evaluation.json` in its
//! directory. Like a training stage ([`crate::stage`]) it is reused when it is already there:
//! its record is keyed on what decides its result, the env, its evaluation settings and the
//! policy's bytes.

use std::path::Path;
use std::time::Instant;

use anyhow::{Context, Result};
use se_lexrl::eval::EvalSummary;
use se_run::config::parts_hash;
use se_run::evaluate::{evaluate_run, EvalRequest};
use se_run::layers::load_resolved;
use se_run::registry::config_for_env;
use serde::{Deserialize, Serialize};

/// The file an evaluation stage writes.
pub const EVALUATION_FILE: &str = "evaluation.json";

/// One policy of one seed evaluated on a transfer env (`evaluation.json`).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct EvaluationRecord {
    /// Hash of everything the result depends on ([`evaluation_key`]).
    pub key: String,
    pub env: String,
    /// The run directory the policy came from (relative to the experiment directory).
    pub policy_run: String,
    /// The evaluation envs' seed.
    pub eval_seed: u64,
    pub num_envs: usize,
    /// Env steps the evaluation took (the episodes' lengths summed).
    pub env_steps: u64,
    /// Its wall time, Python workers' start included.
    pub wall_s: f64,
    pub eval: EvalSummary,
}

/// A fingerprint of the policy a run reports (`policy/`'s files).
pub fn policy_fingerprint(run_dir: &Path) -> Result<String> {
    let policy = run_dir.join("policy");
    let read = |name: &str| {
        let p = policy.join(name);
        std::fs::read(&p).with_context(|| format!("cannot read {}", p.display()))
    };
    Ok(parts_hash(&[
        &read("policy.json")?,
        &read("policy.safetensors")?,
    ]))
}

/// What decides an evaluation's result: the env and its settings, the episodes, sampled or
/// mean actions, the seed, and the policy.
fn evaluation_key(
    target: &se_run::RunConfig,
    episodes: usize,
    deterministic: bool,
    eval_seed: u64,
    policy: &str,
) -> String {
    let settings = format!(
        "env = {:?}\nepisodes = {episodes}\ndeterministic = {deterministic}\nseed = {eval_seed}\nnum_envs = {}\n[env_config]\n{}",
        target.env,
        target.eval.num_envs,
        toml::to_string(&target.env_config).unwrap_or_default()
    );
    parts_hash(&[settings.as_bytes(), policy.as_bytes()])
}

/// The run config the policy of `run_dir` is evaluated with on `env` (that env's preset
/// across families, `se_run::registry::config_for_env`).
pub fn evaluation_target(run_dir: &Path, env: &str) -> Result<se_run::RunConfig> {
    config_for_env(&load_resolved(&run_dir.join("config.toml"))?, env)
}

/// Evaluates the policy of the run in `run_dir` on `env` into `out/evaluation.json`, or reuses
/// the record there when its key matches. Returns the record and whether it was reused.
pub fn evaluate_stage(
    run_dir: &Path,
    env: &str,
    episodes: usize,
    deterministic: bool,
    out: &Path,
    experiment_dir: &Path,
) -> Result<(EvaluationRecord, bool)> {
    let cfg = load_resolved(&run_dir.join("config.toml"))?;
    let target = config_for_env(&cfg, env)?;
    let eval_seed = cfg.seed.wrapping_add(target.eval.seed_offset);
    let key = evaluation_key(
        &target,
        episodes,
        deterministic,
        eval_seed,
        &policy_fingerprint(run_dir)?,
    );
    let path = out.join(EVALUATION_FILE);
    if let Some(record) = std::fs::read_to_string(&path)
        .ok()
        .and_then(|t| serde_json::from_str::<EvaluationRecord>(&t).ok())
        .filter(|r| r.key == key)
    {
        return Ok((record, true));
    }
    let start = Instant::now();
    let (_, eval, outcome) = evaluate_run(&EvalRequest {
        run_dir: run_dir.to_path_buf(),
        env: Some(env.to_string()),
        episodes: Some(episodes),
        deterministic: Some(deterministic),
        seed: Some(eval_seed),
        ..EvalRequest::default()
    })?;
    let record = EvaluationRecord {
        key,
        env: env.to_string(),
        policy_run: relative(run_dir, experiment_dir),
        eval_seed,
        num_envs: target.eval.num_envs,
        env_steps: outcome.episodes.iter().map(|e| e.length as u64).sum(),
        wall_s: start.elapsed().as_secs_f64(),
        eval,
    };
    std::fs::create_dir_all(out).with_context(|| format!("cannot create {}", out.display()))?;
    se_runlog::write_json_atomic(&path, &record)
        .with_context(|| format!("cannot write {}", path.display()))?;
    Ok((record, false))
}

/// `path` relative to `base` (as it is when not below it).
pub fn relative(path: &Path, base: &Path) -> String {
    path.strip_prefix(base)
        .unwrap_or(path)
        .display()
        .to_string()
}
