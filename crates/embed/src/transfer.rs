//! `[transfer]`: the finished policies on further envs (docs/design.md §5.10).
//!
//! Once its native training has finished, π_r and π_s of every seed are evaluated on
//! `transfer.source` and π_g on `transfer.generalisation` — e.g. real MetaDrive through the Python bridge — with
//! the target env's own preset (cross-family evaluation, `se_run::registry::config_for_env`).
//! Each evaluation is a stage of its own (`crate::eval_stage`), `DIR/transfer/<policy>/seed-<s>/evaluation.json`,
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

use anyhow::{bail, Context, Result};
use se_run::registry::{config_for_env, make_eval_vec_env, make_raw_vec_env};
use se_run::{InitFrom, Weights};
use serde::{Deserialize, Serialize};

use crate::embedding::Embedding;
use crate::eval_stage::{policy_fingerprint, relative, EvaluationRecord, EVALUATION_FILE};
use crate::evaluation::{policy_report, seed_eval_of};
use crate::executor::StageContext;
use crate::executor::{run_evaluate, train_task, EvaluateJob, TrainJob};
use crate::experiment::ExperimentConfig;
use crate::model::{
    FinetuneReport, PolicyReport, SeedEval, StageCost, TransferPolicies, TransferReport,
};
use crate::schedule::{Finished, Job, Schedule, Task};
use crate::stage::StageRun;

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
