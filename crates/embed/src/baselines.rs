//! `[baselines]`: the constrained-RL baselines a Safety Embedding is compared with, trained
//! per seed on the source env with the PPO stages' budget and evaluated as every policy is.
//!
//! * **PPO on the task alone** (`baseline-task-alone/seed-<s>/`): what ignoring the costs gives;
//! * **PPO-Lagrangian** (`baseline-lagrangian/seed-<s>/`): the most task reward at a mean
//!   episode cost of at most `cost_limit` (`lppo.signal = "lagrangian"`).
//!
//! Neither needs anything the embedding makes, so their jobs start at once and share the
//! cores with LPPO. Their costs count under the purpose `baseline`, apart from the
//! embedding's and the verification's.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::Result;

use crate::evaluation::{policy_report, seed_eval};
use crate::executor::StageContext;
use crate::executor::{train_task, TrainJob};
use crate::experiment::ExperimentConfig;
use crate::model::{BaselinesReport, PolicyReport, StageCost};
use crate::schedule::{Finished, Schedule, Task};
use crate::stage::{stage_dir, StageRun};

/// The stage names (and directories) of the two baselines.
pub const TASK_ALONE: &str = "baseline-task-alone";
pub const LAGRANGIAN: &str = "baseline-lagrangian";

/// The planned baseline trainings, per seed.
pub struct BaselineTasks {
    pub task_alone: Option<Vec<Task<StageRun>>>,
    pub lagrangian: Option<Vec<Task<StageRun>>>,
}

/// Plans the baselines `[baselines]` asks for (none without the section).
pub fn plan_baselines<'a>(
    plan: &mut Schedule<'a>,
    cfg: &'a ExperimentConfig,
    dir: &'a Path,
    ctx: &'a StageContext,
) -> Option<BaselineTasks> {
    let b = cfg.baselines.as_ref()?;
    let stage = |plan: &mut Schedule<'a>, name: &'a str, lagrangian: bool| {
        let seeds = &cfg.seeds;
        seeds
            .iter()
            .enumerate()
            .map(|(k, &seed)| {
                train_task(plan, &[], ctx, move |_| {
                    Ok(TrainJob {
                        dir: stage_dir(dir, name, seed),
                        cfg: if lagrangian {
                            cfg.lagrangian_run(seed)?
                        } else {
                            cfg.task_alone_run(seed)?
                        },
                        label: format!(
                            "[{name} {}/{}] {} seed {seed}",
                            k + 1,
                            seeds.len(),
                            cfg.source
                        ),
                        init_from: None,
                    })
                })
            })
            .collect::<Vec<_>>()
    };
    Some(BaselineTasks {
        task_alone: b.task_alone.then(|| stage(plan, TASK_ALONE, false)),
        lagrangian: b.lagrangian.then(|| stage(plan, LAGRANGIAN, true)),
    })
}

/// The baselines' report and costs, from their finished trainings.
pub fn baseline_results(
    cfg: &ExperimentConfig,
    dir: &Path,
    tasks: BaselineTasks,
    done: &mut Finished,
) -> (BaselinesReport, Vec<StageCost>) {
    let mut cost = Vec::new();
    let mut report = |name: &str, runs: &[StageRun], trained_on| -> PolicyReport {
        cost.extend(
            runs.iter()
                .flat_map(|run| run.costs(name, "baseline", "baseline")),
        );
        let per_seed = runs
            .iter()
            .map(|r| seed_eval(&r.summary, &r.dir, dir))
            .collect();
        policy_report(&cfg.source, trained_on, per_seed)
    };
    // The task alone's weights, as its run config holds them (the Lagrangian's move).
    let task_weights = cfg.task_alone_run(cfg.seeds[0]).ok().map(|run| {
        run.weights
            .entries()
            .iter()
            .map(|(k, w)| (k.clone(), f64::from(*w)))
            .collect::<BTreeMap<String, f64>>()
    });
    let task_alone = tasks
        .task_alone
        .map(|t| report(TASK_ALONE, &done.take_all(&t), task_weights));
    let mut multipliers = Vec::new();
    let lagrangian = tasks.lagrangian.map(|t| {
        let runs = done.take_all(&t);
        multipliers = runs
            .iter()
            .map(|r| r.summary.weights.clone().unwrap_or_default())
            .collect();
        report(LAGRANGIAN, &runs, None)
    });
    let report = BaselinesReport {
        cost_limit: cfg.baselines.as_ref().map_or(f64::NAN, |b| b.cost_limit),
        task_alone,
        lagrangian,
        multipliers,
    };
    (report, cost)
}

/// Env steps the baselines will train for (for the overall progress bar).
pub fn planned_steps(cfg: &ExperimentConfig) -> Result<u64> {
    let Some(b) = &cfg.baselines else {
        return Ok(0);
    };
    let mut total = 0;
    for &seed in &cfg.seeds {
        if b.task_alone {
            total += cfg.task_alone_run(seed)?.steps;
        }
        if b.lagrangian {
            total += cfg.lagrangian_run(seed)?.steps;
        }
    }
    Ok(total)
}
