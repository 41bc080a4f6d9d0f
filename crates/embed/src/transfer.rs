//! `[transfer]`: the finished policies on further envs (docs/design.md §5.10).
//!
//! After the native stages, π_r and π_s of every seed are evaluated on `transfer.source` and
//! π_g on `transfer.generalisation` — e.g. real MetaDrive through the Python bridge — with
//! the target env's own preset (cross-family evaluation, `se_run::registry::config_for_env`).
//! Each evaluation is a stage of its own, `DIR/transfer/<policy>/seed-<s>/evaluation.json`,
//! keyed on what decides its result: the env, its evaluation settings and the policy's bytes.
//! A finished experiment re-run reuses them; a retrained policy or new settings redo them.
//!
//! With `[transfer.finetune]`, π_s and π_g then train on their transfer env with the
//! embedding weights, starting from their own networks (`train --init-from`), in
//! `DIR/transfer/finetune-<policy>/seed-<s>/` (run directories, reused like every training
//! stage, and also redone when the policy they start from changed: `seed-<s>.from.json`
//! records its fingerprint), and their final evaluation is the "after" beside the "before".

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::Ordering;
use std::time::Instant;

use anyhow::{anyhow, bail, Context, Result};
use se_lexrl::eval::EvalSummary;
use se_run::config::parts_hash;
use se_run::evaluate::{evaluate_run, EvalRequest};
use se_run::layers::load_resolved;
use se_run::registry::{config_for_env, make_eval_vec_env, make_raw_vec_env};
use se_run::{InitFrom, Weights};
use serde::{Deserialize, Serialize};

use crate::evaluation::{policy_report, seed_eval_of};
use crate::experiment::ExperimentConfig;
use crate::model::{
    FinetuneReport, PolicyReport, SeedEval, StageCost, TransferPolicies, TransferReport,
};
use crate::stage::{for_each_seed, run_stage_from, Interrupted, StageContext, StageRun};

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

/// The natively trained runs of every seed the transfer stages read.
pub struct NativeRuns<'a> {
    pub reference: &'a [StageRun],
    pub scalarised: &'a [StageRun],
    pub generalised: Option<&'a [StageRun]>,
    /// The embedding weights (fine-tunes train on them), named after `objectives`.
    pub weights: &'a BTreeMap<String, f64>,
    pub objectives: &'a [String],
}

impl NativeRuns<'_> {
    fn of(&self, policy: &str) -> Option<&[StageRun]> {
        match policy {
            "reference" => Some(self.reference),
            "scalarised" => Some(self.scalarised),
            "generalised" => self.generalised,
            _ => None,
        }
    }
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

/// Evaluates `run`'s policy on `env` into `out/evaluation.json`, or reuses the record there
/// when its key matches. Returns the record and whether it was reused.
pub fn evaluate_stage(
    run: &StageRun,
    env: &str,
    episodes: usize,
    deterministic: bool,
    out: &Path,
    experiment_dir: &Path,
) -> Result<(EvaluationRecord, bool)> {
    let cfg = load_resolved(&run.dir.join("config.toml"))?;
    let target = config_for_env(&cfg, env)?;
    let eval_seed = cfg.seed.wrapping_add(target.eval.seed_offset);
    let key = evaluation_key(
        &target,
        episodes,
        deterministic,
        eval_seed,
        &policy_fingerprint(&run.dir)?,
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
        run_dir: run.dir.clone(),
        env: Some(env.to_string()),
        episodes: Some(episodes),
        deterministic: Some(deterministic),
        seed: Some(eval_seed),
        ..EvalRequest::default()
    })?;
    let record = EvaluationRecord {
        key,
        env: env.to_string(),
        policy_run: relative(&run.dir, experiment_dir),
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

fn relative(path: &Path, base: &Path) -> String {
    path.strip_prefix(base)
        .unwrap_or(path)
        .display()
        .to_string()
}

/// `DIR/transfer/<name>/seed-<s>`.
pub fn transfer_dir(dir: &Path, name: &str, seed: u64) -> PathBuf {
    dir.join("transfer").join(name).join(format!("seed-{seed}"))
}

/// Prints a progress line unless quiet.
fn say(ctx: &StageContext, line: &str) {
    if ctx.quiet {
        return;
    }
    match &ctx.multi {
        Some(m) => {
            let _ = m.println(line);
        }
        None => eprintln!("{line}"),
    }
}

/// An error of a step Ctrl-C cut short (its Python workers got the signal too) is the
/// interruption, not a failure.
fn interrupted_or(ctx: &StageContext, e: anyhow::Error) -> anyhow::Error {
    if ctx
        .interrupt
        .as_ref()
        .is_some_and(|f| f.load(Ordering::SeqCst))
    {
        anyhow!(Interrupted)
    } else {
        e
    }
}

/// Whether every transfer stage of `cfg` already has its result on disk (then the transfer
/// envs need not be opened before the native stages).
fn all_recorded(cfg: &ExperimentConfig, dir: &Path) -> bool {
    let Some(t) = &cfg.transfer else {
        return true;
    };
    let targets = t.targets(cfg.generalisation.is_some());
    cfg.seeds.iter().all(|&seed| {
        targets.iter().all(|(policy, _)| {
            transfer_dir(dir, policy, seed)
                .join(EVALUATION_FILE)
                .exists()
                && (t.finetune.is_none()
                    || *policy == "reference"
                    || transfer_dir(dir, &format!("finetune-{policy}"), seed)
                        .join("summary.json")
                        .exists())
        })
    })
}

/// Opens every Python transfer env once and checks that the source env's policies fit it
/// (observation size, action space), so that a missing interpreter or package fails before
/// any training rather than after it. Skipped when every transfer stage is already recorded.
pub fn probe_transfer_envs(cfg: &ExperimentConfig, dir: &Path) -> Result<()> {
    let Some(t) = &cfg.transfer else {
        return Ok(());
    };
    if all_recorded(cfg, dir) {
        return Ok(());
    }
    let lppo = cfg.lppo_run(cfg.seeds[0])?;
    let source = make_raw_vec_env(&cfg.source, 1, &lppo, false)?
        .spec()
        .clone();
    let mut envs: Vec<&str> = t
        .targets(cfg.generalisation.is_some())
        .into_iter()
        .map(|(_, e)| e)
        .collect();
    envs.dedup();
    for env in envs {
        let target = config_for_env(&lppo, env)?;
        let spec = make_eval_vec_env(env, 1, &target)
            .with_context(|| format!("`[transfer]` env `{env}` cannot be opened"))?
            .spec()
            .clone();
        if spec.obs_dim() != source.obs_dim() || spec.action != source.action {
            bail!(
                "`[transfer]` env `{env}` (obs {} values, actions {:?}) does not fit policies of {} (obs {} values, actions {:?})",
                spec.obs_dim(),
                spec.action,
                cfg.source,
                source.obs_dim(),
                source.action
            );
        }
    }
    Ok(())
}

/// Env steps the fine-tunes will train for (for the overall progress bar).
pub fn planned_steps(cfg: &ExperimentConfig) -> Result<u64> {
    let Some(t) = cfg.transfer.as_ref().filter(|t| t.finetune.is_some()) else {
        return Ok(0);
    };
    let mut total = 0;
    for &seed in &cfg.seeds {
        for (_, env) in t.targets(cfg.generalisation.is_some()).into_iter().skip(1) {
            total += cfg.finetune_run(env, seed, &Weights::default())?.steps;
        }
    }
    Ok(total)
}

/// Every transfer stage: the evaluations, then the fine-tunes. Returns the report section and
/// the stages' costs (`purpose` `transfer`).
pub fn transfer_stages(
    cfg: &ExperimentConfig,
    dir: &Path,
    native: &NativeRuns<'_>,
    ctx: &StageContext,
) -> Result<Option<(TransferReport, Vec<StageCost>)>> {
    let Some(t) = &cfg.transfer else {
        return Ok(None);
    };
    let episodes = cfg.transfer_episodes();
    let deterministic = cfg.eval.deterministic;
    let targets = t.targets(native.generalised.is_some());
    let mut cost = Vec::new();
    let mut reports: BTreeMap<&str, PolicyReport> = BTreeMap::new();
    let total = targets.len() * cfg.seeds.len();
    for (i, (policy, env)) in targets.iter().enumerate() {
        let runs = native.of(policy).expect("a native policy of every target");
        // One at a time: a Python env's workers take the machine's cores.
        let evaluated = for_each_seed(&cfg.seeds, 1, ctx, |k, seed| {
            let run = &runs[k];
            let out = transfer_dir(dir, policy, seed);
            let n = i * cfg.seeds.len() + k + 1;
            let (record, reused) = evaluate_stage(run, env, episodes, deterministic, &out, dir)
                .map_err(|e| interrupted_or(ctx, e))
                .with_context(|| format!("transfer: {policy} seed {seed} on {env}"))?;
            say(
                ctx,
                &format!(
                    "[transfer {n}/{total}] {policy} seed {seed} on {env}: {} episodes, {} env steps, {:.0} s{}",
                    record.eval.episodes,
                    record.env_steps,
                    record.wall_s,
                    if reused { " (reused)" } else { "" }
                ),
            );
            Ok((record, reused))
        })?;
        let per_seed: Vec<SeedEval> = evaluated
            .iter()
            .zip(runs)
            .map(|((record, _), run)| SeedEval {
                updates: run.summary.updates,
                selected: run.summary.selected.clone(),
                ..seed_eval_of(&record.eval, run.summary.seed, &run.dir, dir)
            })
            .collect();
        for ((record, reused), run) in evaluated.iter().zip(runs) {
            cost.push(StageCost {
                name: format!("eval-transfer-{policy}"),
                seed: Some(run.summary.seed),
                env_steps: record.env_steps,
                wall_s: record.wall_s,
                purpose: "transfer".into(),
                reused: *reused,
                env: env.to_string(),
            });
        }
        let trained_on = (*policy != "reference").then(|| native.weights.clone());
        reports.insert(policy, policy_report(env, trained_on, per_seed));
    }
    let finetune = match &t.finetune {
        Some(_) => Some(finetune_stages(cfg, dir, native, &targets, ctx, &mut cost)?),
        None => None,
    };
    let report = TransferReport {
        source_env: t.source.clone(),
        generalisation_env: targets
            .iter()
            .find(|(p, _)| *p == "generalised")
            .map(|(_, e)| e.to_string()),
        episodes,
        policies: TransferPolicies {
            reference: reports.remove("reference").unwrap_or_default(),
            scalarised: reports.remove("scalarised").unwrap_or_default(),
            generalised: reports.remove("generalised"),
        },
        finetune,
    };
    Ok(Some((report, cost)))
}

/// What a fine-tune started from (`seed-<s>.from.json` beside its run directory).
#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct FinetuneOrigin {
    policy_run: String,
    policy: String,
}

/// π_s and π_g fine-tuned on their transfer envs, per seed, one at a time.
fn finetune_stages(
    cfg: &ExperimentConfig,
    dir: &Path,
    native: &NativeRuns<'_>,
    targets: &[(&'static str, &str)],
    ctx: &StageContext,
    cost: &mut Vec<StageCost>,
) -> Result<FinetuneReport> {
    let weights = Weights::from_map(native.weights, native.objectives);
    let mut steps = 0;
    let mut reports: BTreeMap<&str, PolicyReport> = BTreeMap::new();
    for (policy, env) in targets.iter().filter(|(p, _)| *p != "reference") {
        let runs = native.of(policy).expect("a native policy of every target");
        let name = format!("finetune-{policy}");
        let tuned = for_each_seed(&cfg.seeds, 1, ctx, |k, seed| {
            let run_cfg = cfg.finetune_run(env, seed, &weights)?;
            let stage_dir = transfer_dir(dir, &name, seed);
            let origin = FinetuneOrigin {
                policy_run: relative(&runs[k].dir, dir),
                policy: policy_fingerprint(&runs[k].dir)?,
            };
            let origin_path = stage_dir.with_file_name(format!("seed-{seed}.from.json"));
            let recorded = std::fs::read_to_string(&origin_path)
                .ok()
                .and_then(|t| serde_json::from_str::<FinetuneOrigin>(&t).ok());
            if stage_dir.exists() && recorded.as_ref() != Some(&origin) {
                let stale = se_runlog::move_aside(&stage_dir)
                    .with_context(|| format!("cannot move {} aside", stage_dir.display()))?;
                say(
                    ctx,
                    &format!(
                        "[{name}] seed {seed}: the policy it starts from changed; previous run kept as {}",
                        stale.display()
                    ),
                );
            }
            std::fs::create_dir_all(dir.join("transfer").join(&name))?;
            se_runlog::write_json_atomic(&origin_path, &origin)
                .with_context(|| format!("cannot write {}", origin_path.display()))?;
            let label = format!("[{name} {}/{}] {env} seed {seed}", k + 1, cfg.seeds.len());
            let init = InitFrom {
                run_dir: runs[k].dir.clone(),
                optimiser: false,
            };
            run_stage_from(&stage_dir, &run_cfg, &label, ctx, Some(init))
                .map_err(|e| interrupted_or(ctx, e))
        })?;
        for run in &tuned {
            steps = run.summary.env_steps;
            cost.extend(crate::pipeline::costs(&name, run, "transfer", "transfer"));
        }
        let per_seed = tuned
            .iter()
            .map(|r| crate::evaluation::seed_eval(&r.summary, &r.dir, dir))
            .collect();
        reports.insert(
            policy,
            policy_report(env, Some(native.weights.clone()), per_seed),
        );
    }
    Ok(FinetuneReport {
        steps,
        scalarised: reports.remove("scalarised").unwrap_or_default(),
        generalised: reports.remove("generalised"),
    })
}
