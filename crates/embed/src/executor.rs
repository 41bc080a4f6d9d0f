//! Where a pipeline's jobs run: the seam between planning an experiment and running its stages.
//!
//! A stage job is plain data: [`TrainJob`], "train this stage's run config into this run
//! directory" (or reuse, re-evaluate or resume what the directory holds, by the rules of
//! [`crate::stage`]), and [`EvaluateJob`], "evaluate the policy of this run directory on this
//! env into this directory" (a `[transfer]` evaluation, by the rules of [`crate::eval_stage`]).
//! An [`Executor`] runs one job to its end and returns what it left in the directory. The pipelines
//! ([`crate::pipeline`], [`crate::approx`]) plan their jobs with their dependencies on a
//! [`crate::schedule::Schedule`], which gives each job a thread and decides how many run at
//! once (`jobs` cores' worth); each job's thread hands it to the executor of the
//! [`StageContext`], which is the context every job runs in (its progress bars, the Ctrl-C
//! flag, the executor). The jobs' bodies, `crate::stage` and `crate::eval_stage`, know
//! nothing of executors: the dependency points one way, executor → stage bodies.
//!
//! [`Local`], the default, runs the job in this process on the calling thread. [`ray::Ray`]
//! sends each job to a node of a Ray cluster as a task that runs this same binary on the job
//! ([`spec`]): a job's fields are everything it needs, a stage's reuse and resume are decided
//! by its directory's contents, so they hold wherever the job ran, and its outputs come back
//! as the values `Local` returns. Its capacity — the local pool's rule (as many jobs as
//! cores, never fewer than a stage's seeds) on the cluster's CPUs, [`ray::CpuShare`] —
//! replaces the local `jobs` as the schedule's limit, so both executors run the same jobs side
//! by side on the same number of cores. [`settings`] chooses between them.

use std::path::PathBuf;
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;

use anyhow::{anyhow, Result};
use indicatif::{MultiProgress, ProgressBar};
use se_run::{InitFrom, RunConfig, TrainOptions};

use crate::eval_stage::{evaluate_stage, evaluation_target, EvaluationRecord};
use crate::schedule::{Finished, Job, Schedule, Task, TaskId};
use crate::stage::{run_stage, Interrupted, StageRun};

pub mod ray;
pub mod settings;
pub mod spec;

/// Train (or reuse, re-evaluate, resume) `cfg` in `dir`.
#[derive(Clone, Debug)]
pub struct TrainJob {
    pub dir: PathBuf,
    pub cfg: RunConfig,
    /// The progress bar's prefix (`[lppo 1/3] drive:turns seed 0`).
    pub label: String,
    /// A fine-tune's starting networks.
    pub init_from: Option<InitFrom>,
}

impl TrainJob {
    /// The cores it keeps busy: one for a native env (its learner and simulator share a
    /// thread), one per env for a Python env (each worker process steps its own).
    pub fn cores(&self) -> usize {
        env_cores(&self.cfg.env, self.cfg.ppo.num_envs)
    }
}

/// Evaluate the policy of `run_dir` on `env` into `out/evaluation.json`, or reuse the record
/// there when its key matches.
#[derive(Clone, Debug)]
pub struct EvaluateJob {
    pub run_dir: PathBuf,
    pub env: String,
    pub episodes: usize,
    pub deterministic: bool,
    pub out: PathBuf,
    /// The experiment directory (the record names the run relative to it).
    pub experiment_dir: PathBuf,
}

impl EvaluateJob {
    /// The cores it keeps busy, as for [`TrainJob::cores`] with the evaluation's envs.
    pub fn cores(&self) -> Result<usize> {
        let target = evaluation_target(&self.run_dir, &self.env)?;
        Ok(env_cores(&self.env, target.eval.num_envs))
    }
}

/// One core for a native env, one per env for one whose envs run in worker processes (Python;
/// at most one worker per env).
fn env_cores(env: &str, num_envs: usize) -> usize {
    if se_run::families::runs_in_workers(env) {
        num_envs.max(1)
    } else {
        1
    }
}

/// How stages report progress, learn about Ctrl-C, and where they run.
#[derive(Clone, Default)]
pub struct StageContext {
    pub quiet: bool,
    pub multi: Option<MultiProgress>,
    pub overall: Option<ProgressBar>,
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Where jobs run (none: in this process, [`Local`]).
    pub executor: Option<Arc<dyn Executor>>,
}

impl StageContext {
    /// The executor jobs run on.
    pub fn executor(&self) -> &dyn Executor {
        self.executor.as_deref().unwrap_or(&Local)
    }

    /// Cores' worth of jobs run at once: the executor's capacity, else `local` (the
    /// experiment's `jobs`).
    pub fn job_limit(&self, local: usize) -> usize {
        self.executor().capacity().unwrap_or(local)
    }

    /// Prints a progress line unless quiet (above the progress bars, if any).
    pub fn say(&self, line: &str) {
        if self.quiet {
            return;
        }
        match &self.multi {
            Some(m) => {
                let _ = m.println(line);
            }
            None => eprintln!("{line}"),
        }
    }

    /// The Ctrl-C flag, if any.
    pub fn interrupt_flag(&self) -> Option<&AtomicBool> {
        self.interrupt.as_deref()
    }

    /// How a training stage labelled `label` runs here ([`crate::stage::run_stage`]): quiet or
    /// not, its bar among the progress bars, the overall bar, the Ctrl-C flag, and where a
    /// fine-tune's networks start.
    pub fn train_options(&self, label: &str, init_from: Option<InitFrom>) -> TrainOptions {
        TrainOptions {
            quiet: self.quiet,
            interrupt: self.interrupt.clone(),
            multi: self.multi.clone().map(|m| (m, label.to_string())),
            overall: self.overall.clone(),
            init_from,
            ..TrainOptions::default()
        }
    }
}

/// Runs stage jobs.
pub trait Executor: Send + Sync {
    /// Runs `job` to its end; Ctrl-C (`ctx.interrupt`) stops a training after its current
    /// update with [`Interrupted`].
    fn train(&self, job: &TrainJob, ctx: &StageContext) -> Result<StageRun>;
    /// Runs `job` to its end; returns the record and whether it was reused.
    fn evaluate(&self, job: &EvaluateJob, ctx: &StageContext) -> Result<(EvaluationRecord, bool)>;
    /// Cores' worth of jobs it runs at once, when it knows better than the experiment's
    /// `jobs` (a cluster's: [`ray::CpuShare`]); None for this machine's.
    fn capacity(&self) -> Option<usize> {
        None
    }
}

/// Runs jobs in this process, on the calling thread.
pub struct Local;

impl Executor for Local {
    fn train(&self, job: &TrainJob, ctx: &StageContext) -> Result<StageRun> {
        let opts = ctx.train_options(&job.label, job.init_from.clone());
        run_stage(&job.dir, &job.cfg, &job.label, &opts)
    }

    fn evaluate(&self, job: &EvaluateJob, _ctx: &StageContext) -> Result<(EvaluationRecord, bool)> {
        evaluate_stage(
            &job.run_dir,
            &job.env,
            job.episodes,
            job.deterministic,
            &job.out,
            &job.experiment_dir,
        )
    }
}

/// Runs `job` on `ctx`'s executor; an error Ctrl-C caused (a Python worker got the signal
/// too) is reported as the interruption.
pub fn run_train(job: &TrainJob, ctx: &StageContext) -> Result<StageRun> {
    ctx.executor()
        .train(job, ctx)
        .map_err(|e| interrupted_or(ctx, e))
}

/// [`run_train`] for an evaluation.
pub fn run_evaluate(job: &EvaluateJob, ctx: &StageContext) -> Result<(EvaluationRecord, bool)> {
    ctx.executor()
        .evaluate(job, ctx)
        .map_err(|e| interrupted_or(ctx, e))
}

/// An error of a job Ctrl-C cut short is the interruption, not a failure.
fn interrupted_or(ctx: &StageContext, e: anyhow::Error) -> anyhow::Error {
    if ctx
        .interrupt_flag()
        .is_some_and(|f| f.load(Ordering::SeqCst))
    {
        anyhow!(Interrupted)
    } else {
        e
    }
}

/// Plans a training: once `after` finished, `make` (reading their outputs) gives the job,
/// which then runs ([`run_train`]) on the cores it needs.
pub fn train_task<'a>(
    plan: &mut Schedule<'a>,
    after: &[TaskId],
    ctx: &'a StageContext,
    make: impl FnOnce(&Finished) -> Result<TrainJob> + 'a,
) -> Task<StageRun> {
    plan.add(after, move |done| {
        let job = make(done)?;
        Ok(Job::new(job.cores(), move || run_train(&job, ctx)))
    })
}
