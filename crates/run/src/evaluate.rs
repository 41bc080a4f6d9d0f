//! Evaluating a saved policy, on its own env or on any compatible one.

use std::io::Write;
use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use se_lexrl::checkpoint::{latest_checkpoint, load_policy};
use se_lexrl::eval::{evaluate, EvalOutcome, EvalSummary};
use se_lexrl::Policy;

use crate::config::RunConfig;
use crate::layers::load_resolved;
use crate::registry::{config_for_env, make_eval_vec_env};

/// What to evaluate and how.
#[derive(Clone, Debug, Default)]
pub struct EvalRequest {
    pub run_dir: PathBuf,
    /// Evaluate on this env instead of the run's own.
    pub env: Option<String>,
    pub episodes: Option<usize>,
    pub deterministic: Option<bool>,
    pub seed: Option<u64>,
    /// Write the first `record` episodes' steps here as JSON lines.
    pub trajectories: Option<PathBuf>,
    pub record: usize,
}

/// The policy a run directory holds: its final policy, else its latest checkpoint.
pub fn load_run_policy(run_dir: &Path) -> Result<Policy> {
    let final_dir = run_dir.join("policy");
    if final_dir.join("policy.json").exists() {
        return Ok(load_policy(&final_dir)?);
    }
    match latest_checkpoint(run_dir)? {
        Some(dir) => Ok(load_policy(&dir)?),
        None => bail!(
            "{}: no policy (neither policy/ nor a checkpoint)",
            run_dir.display()
        ),
    }
}

/// Runs the evaluation; returns the run's config, the summary and the raw outcome.
pub fn evaluate_run(req: &EvalRequest) -> Result<(RunConfig, EvalSummary, EvalOutcome)> {
    let cfg_path = req.run_dir.join("config.toml");
    let cfg = load_resolved(&cfg_path)
        .with_context(|| format!("{} is not a run directory", req.run_dir.display()))?;
    let policy = load_run_policy(&req.run_dir)?;
    let env_name = req.env.clone().unwrap_or_else(|| cfg.env.clone());
    let target = config_for_env(&cfg, &env_name)?;
    let mut env = make_eval_vec_env(&env_name, target.eval.num_envs, &target)?;
    let spec = env.spec().clone();
    if spec.obs_dim() != policy.obs_dim() || spec.action != policy.action_space {
        bail!(
            "the policy in {} (obs {} values, actions {:?}) does not fit {env_name} (obs {} values, actions {:?})",
            req.run_dir.display(),
            policy.obs_dim(),
            policy.action_space,
            spec.obs_dim(),
            spec.action
        );
    }
    let episodes = req.episodes.unwrap_or(target.eval.episodes);
    let deterministic = req.deterministic.unwrap_or(target.eval.deterministic);
    let seed = req
        .seed
        .unwrap_or(cfg.seed.wrapping_add(target.eval.seed_offset));
    let record = if req.trajectories.is_some() {
        req.record.max(1)
    } else {
        0
    };
    let outcome = evaluate(&policy, env.as_mut(), episodes, deterministic, seed, record)?;
    if let Some(path) = &req.trajectories {
        write_trajectories(path, &spec.step_info, &outcome)?;
    }
    let summary = EvalSummary::new(&spec, &outcome.episodes, deterministic);
    Ok((cfg, summary, outcome))
}

/// JSON lines: one object per step, `{"episode": k, "step": t, <step_info name>: value, …}`.
pub fn write_trajectories(path: &Path, names: &[String], outcome: &EvalOutcome) -> Result<()> {
    let mut out = std::io::BufWriter::new(
        std::fs::File::create(path).with_context(|| format!("cannot write {}", path.display()))?,
    );
    for (k, rec) in outcome.recorded.iter().enumerate() {
        for (t, row) in rec.steps.iter().enumerate() {
            let mut obj = serde_json::Map::new();
            obj.insert("episode".into(), k.into());
            obj.insert("step".into(), t.into());
            for (name, v) in names.iter().zip(row) {
                obj.insert(
                    name.clone(),
                    serde_json::Number::from_f64(*v).map_or(serde_json::Value::Null, Into::into),
                );
            }
            writeln!(out, "{}", serde_json::Value::Object(obj))
                .with_context(|| format!("cannot write {}", path.display()))?;
        }
    }
    out.flush()
        .with_context(|| format!("cannot write {}", path.display()))
}
