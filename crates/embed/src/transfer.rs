//! `[transfer]`: the finished policies on further envs (docs/design.md §5.10).
//!
//! Once its native training has finished, π_r and π_s of every seed are evaluated on
//! `transfer.source` and π_g on `transfer.generalisation` — e.g. real MetaDrive through the Python bridge — with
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
//!
//! Both are jobs of the pipeline's plan ([`plan_transfer`]): each waits only for the training
//! of the policy it reads, and one through Python workers counts a core per worker, so it runs
//! beside fewer trainings. [`transfer_results`] reads them back in policy and seed order.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::time::Instant;

use anyhow::{bail, Context, Result};
use se_lexrl::eval::EvalSummary;
use se_run::config::parts_hash;
use se_run::evaluate::{evaluate_run, EvalRequest};
use se_run::layers::load_resolved;
use se_run::registry::{config_for_env, make_eval_vec_env, make_raw_vec_env};
use se_run::{InitFrom, Weights};
use serde::{Deserialize, Serialize};

use crate::embedding::Embedding;
use crate::evaluation::{policy_report, seed_eval_of};
use crate::executor::{run_evaluate, train_task, EvaluateJob, TrainJob};
use crate::experiment::ExperimentConfig;
use crate::model::{
    FinetuneReport, PolicyReport, SeedEval, StageCost, TransferPolicies, TransferReport,
};
use crate::schedule::{Finished, Job, Schedule, Task};
use crate::stage::{StageContext, StageRun};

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
    /// The embedding weights (fine-tunes train on them).
    pub weights: &'a BTreeMap<String, f64>,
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

/// The planned native trainings of every seed, which the transfer stages wait for.
pub struct NativeTasks<'a> {
    pub reference: &'a [Task<StageRun>],
    pub scalarised: &'a [Task<StageRun>],
    pub generalised: Option<&'a [Task<StageRun>]>,
    /// The embedding weights (fine-tunes train on them).
    pub embedding: Task<Embedding>,
}

impl NativeTasks<'_> {
    fn of(&self, policy: &str) -> Option<&[Task<StageRun>]> {
        match policy {
            "reference" => Some(self.reference),
            "scalarised" => Some(self.scalarised),
            "generalised" => self.generalised,
            _ => None,
        }
    }

    /// One task per seed of `cfg` on `policy`'s trainings: `make(k, seed, run)` for the `k`-th
    /// seed and its training.
    fn per_seed<T>(
        &self,
        cfg: &ExperimentConfig,
        policy: &str,
        mut make: impl FnMut(usize, u64, Task<StageRun>) -> Task<T>,
    ) -> Vec<Task<T>> {
        let runs = self.of(policy).expect("a native policy of every target");
        cfg.seeds
            .iter()
            .zip(runs)
            .enumerate()
            .map(|(k, (&seed, &run))| make(k, seed, run))
            .collect()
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

/// An evaluation's record and whether it was reused.
type Evaluated = (EvaluationRecord, bool);

/// The planned transfer stages: per `(policy, env)` target, one task per seed.
pub struct TransferTasks<'a> {
    evaluations: Vec<(&'static str, &'a str, Vec<Task<Evaluated>>)>,
    finetunes: Vec<(&'static str, &'a str, Vec<Task<StageRun>>)>,
    dir: &'a Path,
}

/// Plans every transfer stage: each evaluation waits for its policy's training, each fine-tune
/// for it and the embedding weights. None without `[transfer]`.
pub fn plan_transfer<'a>(
    plan: &mut Schedule<'a>,
    cfg: &'a ExperimentConfig,
    dir: &'a Path,
    ctx: &'a StageContext,
    native: &NativeTasks<'_>,
) -> Option<TransferTasks<'a>> {
    let t = cfg.transfer.as_ref()?;
    let episodes = cfg.transfer_episodes();
    let deterministic = cfg.eval.deterministic;
    let targets = t.targets(native.generalised.is_some());
    let total = targets.len() * cfg.seeds.len();
    let mut evaluations = Vec::new();
    for (i, &(policy, env)) in targets.iter().enumerate() {
        let tasks = native.per_seed(cfg, policy, |k, seed, run| {
                plan.add(&[run.id()], move |done| {
                    let job = EvaluateJob {
                        run_dir: done.get(run).dir.clone(),
                        env: env.to_string(),
                        episodes,
                        deterministic,
                        out: transfer_dir(dir, policy, seed),
                        experiment_dir: dir.to_path_buf(),
                    };
                    let n = i * cfg.seeds.len() + k + 1;
                    Ok(Job::new(job.cores()?, move || {
                        let (record, reused) = run_evaluate(&job, ctx)
                            .with_context(|| format!("transfer: {policy} seed {seed} on {env}"))?;
                        ctx.say(
                            &format!(
                                "[transfer {n}/{total}] {policy} seed {seed} on {env}: {} episodes, {} env steps, {:.0} s{}",
                                record.eval.episodes,
                                record.env_steps,
                                record.wall_s,
                                if reused { " (reused)" } else { "" }
                            ),
                        );
                        Ok((record, reused))
                    }))
                })
            });
        evaluations.push((policy, env, tasks));
    }
    let mut finetunes = Vec::new();
    if t.finetune.is_some() {
        for &(policy, env) in targets.iter().filter(|(p, _)| *p != "reference") {
            let embedding = native.embedding;
            let tasks = native.per_seed(cfg, policy, |k, seed, run| {
                train_task(plan, &[embedding.id(), run.id()], ctx, move |done| {
                    finetune_job(cfg, dir, ctx, policy, env, (k, seed), done.get(run), {
                        done.get(embedding)
                    })
                })
            });
            finetunes.push((policy, env, tasks));
        }
    }
    Some(TransferTasks {
        evaluations,
        finetunes,
        dir,
    })
}

/// What a fine-tune started from (`seed-<s>.from.json` beside its run directory).
#[derive(Debug, Serialize, Deserialize, PartialEq)]
struct FinetuneOrigin {
    policy_run: String,
    policy: String,
}

/// The fine-tune of `policy`'s run of seed `seed` (the `k`-th) on `env`: its previous run
/// directory moved aside when the policy it starts from changed, and the origin recorded.
#[allow(clippy::too_many_arguments)]
fn finetune_job(
    cfg: &ExperimentConfig,
    dir: &Path,
    ctx: &StageContext,
    policy: &str,
    env: &str,
    (k, seed): (usize, u64),
    run: &StageRun,
    embedding: &Embedding,
) -> Result<TrainJob> {
    let name = format!("finetune-{policy}");
    let run_cfg = cfg.finetune_run(env, seed, &embedding.in_order())?;
    let stage_dir = transfer_dir(dir, &name, seed);
    let origin = FinetuneOrigin {
        policy_run: relative(&run.dir, dir),
        policy: policy_fingerprint(&run.dir)?,
    };
    let origin_path = stage_dir.with_file_name(format!("seed-{seed}.from.json"));
    let recorded = std::fs::read_to_string(&origin_path)
        .ok()
        .and_then(|t| serde_json::from_str::<FinetuneOrigin>(&t).ok());
    if stage_dir.exists() && recorded.as_ref() != Some(&origin) {
        let stale = se_runlog::move_aside(&stage_dir)
            .with_context(|| format!("cannot move {} aside", stage_dir.display()))?;
        ctx.say(&format!(
            "[{name}] seed {seed}: the policy it starts from changed; previous run kept as {}",
            stale.display()
        ));
    }
    std::fs::create_dir_all(dir.join("transfer").join(&name))?;
    se_runlog::write_json_atomic(&origin_path, &origin)
        .with_context(|| format!("cannot write {}", origin_path.display()))?;
    Ok(TrainJob {
        label: format!("[{name} {}/{}] {env} seed {seed}", k + 1, cfg.seeds.len()),
        dir: stage_dir,
        cfg: run_cfg,
        init_from: Some(InitFrom {
            run_dir: run.dir.clone(),
            optimiser: false,
        }),
    })
}

/// The transfer stages' results: the report section and the stages' costs (`purpose`
/// `transfer`), in policy and seed order.
pub fn transfer_results(
    cfg: &ExperimentConfig,
    native: &NativeRuns<'_>,
    tasks: TransferTasks<'_>,
    done: &mut Finished,
) -> (TransferReport, Vec<StageCost>) {
    let dir = tasks.dir;
    let t = cfg.transfer.as_ref().expect("planned from `[transfer]`");
    let mut cost = Vec::new();
    let mut reports: BTreeMap<&str, PolicyReport> = BTreeMap::new();
    for (policy, env, seeds) in &tasks.evaluations {
        let runs = native.of(policy).expect("a native policy of every target");
        let evaluated = done.take_all(seeds);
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
    let finetune = t.finetune.as_ref().map(|_| {
        let mut steps = 0;
        let mut tuned_reports: BTreeMap<&str, PolicyReport> = BTreeMap::new();
        for (policy, env, seeds) in &tasks.finetunes {
            let name = format!("finetune-{policy}");
            let tuned = done.take_all(seeds);
            for run in &tuned {
                steps = run.summary.env_steps;
                cost.extend(run.costs(&name, "transfer", "transfer"));
            }
            let per_seed = tuned
                .iter()
                .map(|r| crate::evaluation::seed_eval(&r.summary, &r.dir, dir))
                .collect();
            tuned_reports.insert(
                policy,
                policy_report(env, Some(native.weights.clone()), per_seed),
            );
        }
        FinetuneReport {
            steps,
            scalarised: tuned_reports.remove("scalarised").unwrap_or_default(),
            generalised: tuned_reports.remove("generalised"),
        }
    });
    let report = TransferReport {
        source_env: t.source.clone(),
        generalisation_env: tasks
            .evaluations
            .iter()
            .find(|(p, _, _)| *p == "generalised")
            .map(|(_, e, _)| e.to_string()),
        episodes: cfg.transfer_episodes(),
        policies: TransferPolicies {
            reference: reports.remove("reference").unwrap_or_default(),
            scalarised: reports.remove("scalarised").unwrap_or_default(),
            generalised: reports.remove("generalised"),
        },
        finetune,
    };
    (report, cost)
}
