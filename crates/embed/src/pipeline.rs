//! `safe-embed embed`: Safety Embedding end to end.
//!
//! 1. LPPO on the source env, one run per seed → π_r and the weights each seed settles on.
//! 2. The embedding: the mean weights over seeds (× `1 + margin` on all but the lowest
//!    priority), normalised so the lowest-priority weight is 1.
//! 3. PPO on the scalarised source env, per seed → π_s; on the scalarised generalisation env
//!    with the same weights → π_g.
//! 4. Every policy evaluated on `eval.episodes` episodes per seed; π_s checked against π_r for
//!    safety equivalence seed by seed; one trajectory of each drawn on its track.
//! 5. With `[transfer]`: π_r, π_s and π_g evaluated on further envs (and, with
//!    `[transfer.finetune]`, π_s and π_g fine-tuned there and evaluated again; see
//!    [`crate::transfer`]).
//! 6. With `[baselines]`: PPO on the task alone and PPO-Lagrangian on the source env, per seed
//!    with the PPO stages' budget, evaluated beside them ([`crate::baselines`]).
//! 7. The report.
//!
//! Each stage lives in `DIR/<stage>/seed-<s>/` and is reused when its resolved config is
//! unchanged (see [`crate::stage`]), so re-running after a crash or Ctrl-C continues.
//!
//! Steps 1, 3 and 5 are one plan of jobs ([`crate::schedule`]), each job one seed of one stage:
//! a PPO job waits only for the weights (π_s and π_g of every seed share one pool), a transfer
//! evaluation or fine-tune only for the training of its policy, so every core is busy while
//! some job can run; `jobs` bounds how many cores' worth run at once. The results are read
//! back in stage and seed order, so the report is the same whatever order the jobs finish in.
//! Where the jobs run is the [`crate::executor`]'s business.

use std::collections::BTreeMap;
use std::path::Path;
use std::time::{SystemTime, UNIX_EPOCH};

use anyhow::{bail, Context, Result};
use se_run::evaluate::{evaluate_run, EvalRequest};
use se_run::{RunConfig, Weights};

use crate::embedding::{plan_embedding, weights_report};
use crate::evaluation::{equivalent, policy_report, scripted_driver, seed_eval};
use crate::executor::StageContext;
use crate::executor::{train_task, TrainJob};
use crate::experiment::ExperimentConfig;
use crate::model::{
    Comparison, CostReport, Equivalence, EquivalenceSeed, Policies, PolicyReport, Report, SeedEval,
    StageCost, WeightsReport,
};
use crate::schedule::{Finished, Schedule, Task, TaskId};
use crate::stage::{stage_dir, StageRun};
use crate::transfer::{plan_transfer, transfer_results, NativeRuns, NativeTasks};

/// Plans one training stage, `name`, over `seeds` on `env`: per seed a task that waits for
/// `after` and trains the run config `run_cfg(done, seed)` gives in `DIR/<name>/seed-<s>/`.
#[allow(clippy::too_many_arguments)]
fn plan_stage<'a>(
    plan: &mut Schedule<'a>,
    ctx: &'a StageContext,
    dir: &'a Path,
    name: &'a str,
    env: &'a str,
    seeds: &'a [u64],
    after: &[TaskId],
    run_cfg: impl Fn(&Finished, u64) -> Result<RunConfig> + Clone + 'a,
) -> Vec<Task<StageRun>> {
    seeds
        .iter()
        .enumerate()
        .map(|(k, &seed)| {
            let run_cfg = run_cfg.clone();
            train_task(plan, after, ctx, move |done| {
                Ok(TrainJob {
                    dir: stage_dir(dir, name, seed),
                    cfg: run_cfg(done, seed)?,
                    label: format!("[{name} {}/{}] {env} seed {seed}", k + 1, seeds.len()),
                    init_from: None,
                })
            })
        })
        .collect()
}

/// Plans LPPO over the seeds: the reference policies.
pub fn plan_reference<'a>(
    plan: &mut Schedule<'a>,
    cfg: &'a ExperimentConfig,
    dir: &'a Path,
    ctx: &'a StageContext,
) -> Vec<Task<StageRun>> {
    plan_stage(
        plan,
        ctx,
        dir,
        "lppo",
        &cfg.source,
        &cfg.seeds,
        &[],
        move |_, seed| cfg.lppo_run(seed),
    )
}

/// What the LPPO runs give: π_r's report, the weights and the stages' costs.
pub fn reference_results(
    cfg: &ExperimentConfig,
    dir: &Path,
    runs: &[StageRun],
) -> Result<(PolicyReport, WeightsReport, Vec<StageCost>)> {
    let cost = runs
        .iter()
        .flat_map(|run| run.costs("lppo", "embedding", "verification"))
        .collect();
    let per_seed: Vec<SeedEval> = runs
        .iter()
        .map(|r| seed_eval(&r.summary, &r.dir, dir))
        .collect();
    let reference = policy_report(&cfg.source, None, per_seed);
    let weights = weights_report(&runs.iter().collect::<Vec<_>>(), cfg.margin)?;
    Ok((reference, weights, cost))
}

/// Plans PPO over `seeds` on `env` (stage `name`), scalarised with the weights `weights` reads
/// from the outputs of `after`.
#[allow(clippy::too_many_arguments)]
pub fn plan_scalarised<'a>(
    plan: &mut Schedule<'a>,
    cfg: &'a ExperimentConfig,
    dir: &'a Path,
    ctx: &'a StageContext,
    name: &'a str,
    env: &'a str,
    seeds: &'a [u64],
    after: &[TaskId],
    weights: impl Fn(&Finished) -> Result<Weights> + Clone + 'a,
) -> Vec<Task<StageRun>> {
    plan_stage(
        plan,
        ctx,
        dir,
        name,
        env,
        seeds,
        after,
        move |done, seed| cfg.ppo_run(env, seed, &weights(done)?),
    )
}

/// What a PPO stage's runs give: its policy's report (on `env`, scalarised with `weights`)
/// and its costs (training: `purpose`, `embedding` or `verification`; evaluation:
/// verification).
pub fn scalarised_results(
    dir: &Path,
    name: &str,
    env: &str,
    weights: &BTreeMap<String, f64>,
    purpose: &str,
    runs: &[StageRun],
) -> (PolicyReport, Vec<StageCost>) {
    let cost = runs
        .iter()
        .flat_map(|run| run.costs(name, purpose, "verification"))
        .collect();
    let per_seed = runs
        .iter()
        .map(|r| seed_eval(&r.summary, &r.dir, dir))
        .collect();
    (policy_report(env, Some(weights.clone()), per_seed), cost)
}

/// Records one episode of `run`'s policy on `env` into `dir/trajectories/<name>.jsonl`.
fn record_trajectory(dir: &Path, run: &StageRun, env: &str, name: &str) -> Result<String> {
    let rel = format!("trajectories/{name}.jsonl");
    let trajectories = dir.join("trajectories");
    std::fs::create_dir_all(&trajectories)
        .with_context(|| format!("cannot create {}", trajectories.display()))?;
    let req = EvalRequest {
        run_dir: run.dir.clone(),
        env: Some(env.to_string()),
        episodes: Some(1),
        trajectories: Some(dir.join(&rel)),
        record: 1,
        ..Default::default()
    };
    evaluate_run(&req)?;
    Ok(rel)
}

/// Total env steps the pipeline will train for (for the overall progress bar).
pub fn planned_steps(cfg: &ExperimentConfig) -> Result<u64> {
    let mut total = 0;
    for &seed in &cfg.seeds {
        total += cfg.lppo_run(seed)?.steps;
        let ppo = cfg.ppo_run(&cfg.source, seed, &Weights::default())?.steps;
        total += ppo * if cfg.generalisation.is_some() { 2 } else { 1 };
    }
    Ok(total + crate::transfer::planned_steps(cfg)? + crate::baselines::planned_steps(cfg)?)
}

fn now_unix() -> u64 {
    SystemTime::now()
        .duration_since(UNIX_EPOCH)
        .map_or(0, |d| d.as_secs())
}

/// Refuses to write a `kind` report over a report of another kind in `dir`.
pub fn guard_report_kind(dir: &Path, kind: &str) -> Result<()> {
    let Ok(text) = std::fs::read_to_string(dir.join("report.json")) else {
        return Ok(());
    };
    if let Ok(existing) = serde_json::from_str::<serde_json::Value>(&text) {
        let other = existing.get("kind").and_then(|k| k.as_str()).unwrap_or("");
        if !other.is_empty() && other != kind {
            bail!(
                "{} holds an `{other}` experiment; give `{kind}` its own --out directory (its report would overwrite the other's)",
                dir.display()
            );
        }
    }
    Ok(())
}

/// Runs the whole SE experiment in `dir` and writes its report.
pub fn run_embed<'a>(
    cfg: &'a ExperimentConfig,
    cfg_text: &str,
    dir: &'a Path,
    ctx: &'a StageContext,
    compare: Option<&Path>,
) -> Result<Report> {
    guard_report_kind(dir, "embed")?;
    // Read before any training: a wrong path fails now, not after every stage.
    let ae_report = compare.map(load_ae_report).transpose()?;
    // A transfer env that cannot be opened fails now, not after every native stage.
    crate::transfer::probe_transfer_envs(cfg, dir)?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    se_runlog::write_text_atomic(&dir.join("experiment.toml"), cfg_text)?;

    // Every training and transfer stage, in one plan.
    let mut plan = Schedule::new();
    let lppo = plan_reference(&mut plan, cfg, dir, ctx);
    let embedding = plan_embedding(&mut plan, &lppo, cfg.margin);
    let weights = move |done: &Finished| Ok(done.get(embedding).in_order());
    let s = plan_scalarised(
        &mut plan,
        cfg,
        dir,
        ctx,
        "scalarised",
        &cfg.source,
        &cfg.seeds,
        &[embedding.id()],
        weights,
    );
    let g = cfg.generalisation.as_deref().map(|env| {
        plan_scalarised(
            &mut plan,
            cfg,
            dir,
            ctx,
            "generalised",
            env,
            &cfg.seeds,
            &[embedding.id()],
            weights,
        )
    });
    let native_tasks = NativeTasks {
        reference: &lppo,
        scalarised: &s,
        generalised: g.as_deref(),
        embedding,
    };
    let transfer_tasks = plan_transfer(&mut plan, cfg, dir, ctx, &native_tasks);
    let baseline_tasks = crate::baselines::plan_baselines(&mut plan, cfg, dir, ctx);
    let mut done = plan.run(ctx.job_limit(cfg.jobs()), ctx.interrupt_flag())?;

    // The results, stage by stage and seed by seed.
    let lppo_runs = done.take_all(&lppo);
    let (reference, weights, mut cost) = reference_results(cfg, dir, &lppo_runs)?;
    let highest = weights.order.first().cloned().unwrap_or_default();
    let s_runs = done.take_all(&s);
    let (scalarised, c) = scalarised_results(
        dir,
        "scalarised",
        &cfg.source,
        &weights.embedding,
        "verification",
        &s_runs,
    );
    cost.extend(c);
    let generalised = match (&cfg.generalisation, &g) {
        (Some(env), Some(g)) => {
            let g_runs = done.take_all(g);
            let (report, c) = scalarised_results(
                dir,
                "generalised",
                env,
                &weights.embedding,
                "verification",
                &g_runs,
            );
            cost.extend(c);
            Some((g_runs, report))
        }
        _ => None,
    };

    // The finished policies on the `[transfer]` envs.
    let native = NativeRuns {
        reference: &lppo_runs,
        scalarised: &s_runs,
        generalised: generalised.as_ref().map(|(runs, _)| runs.as_slice()),
        weights: &weights.embedding,
    };
    let transfer = match transfer_tasks {
        Some(tasks) => {
            let (report, c) = transfer_results(cfg, &native, tasks, &mut done);
            cost.extend(c);
            Some(report)
        }
        None => None,
    };
    let baselines = baseline_tasks.map(|tasks| {
        let (report, c) = crate::baselines::baseline_results(cfg, dir, tasks, &mut done);
        cost.extend(c);
        report
    });

    // Equivalence of π_s and π_r, seed by seed.
    let tol = &cfg.equivalence;
    let per_seed = reference
        .per_seed
        .iter()
        .zip(&scalarised.per_seed)
        .map(|(r, s)| {
            let (passed, detail) =
                equivalent(s, r, &highest, tol.crash_tolerance, tol.soft_tolerance);
            EquivalenceSeed {
                seed: s.seed,
                passed,
                detail,
            }
        })
        .collect();
    let equivalence = Equivalence {
        crash_tolerance: tol.crash_tolerance,
        soft_tolerance: tol.soft_tolerance,
        per_seed,
    };

    // One trajectory per policy and the scripted driver, per driving env.
    let mut trajectories: BTreeMap<String, BTreeMap<String, String>> = BTreeMap::new();
    let seed0 = cfg.seeds[0];
    let src = trajectories.entry(cfg.source.clone()).or_default();
    src.insert(
        format!("π_r LPPO (seed {seed0})"),
        record_trajectory(dir, &lppo_runs[0], &cfg.source, "reference")?,
    );
    src.insert(
        format!("π_s PPO (seed {seed0})"),
        record_trajectory(dir, &s_runs[0], &cfg.source, "scalarised")?,
    );
    if let (Some(env), Some((g_runs, _))) = (&cfg.generalisation, &generalised) {
        let gen = trajectories.entry(env.clone()).or_default();
        gen.insert(
            format!("π_g PPO (seed {seed0})"),
            record_trajectory(dir, &g_runs[0], env, "generalised")?,
        );
    }
    let mut scripted = BTreeMap::new();
    let envs: Vec<String> = std::iter::once(cfg.source.clone())
        .chain(cfg.generalisation.clone())
        .collect();
    for env in &envs {
        let run_cfg = cfg.ppo_run(env, seed0, &Weights::default())?;
        if let Some((report, traj)) = scripted_driver(env, &run_cfg, &cfg.seeds)? {
            let rel = format!(
                "trajectories/scripted-{}.jsonl",
                env.replace([':', '/'], "-")
            );
            se_drive::render::write_trajectory_jsonl(&dir.join(&rel), &[traj])?;
            trajectories
                .entry(env.clone())
                .or_default()
                .insert("scripted driver".into(), rel);
            scripted.insert(env.clone(), report);
        }
    }

    let mut notes = Vec::new();
    if let Some(cv) = weights.cv.get(&highest) {
        notes.push(format!(
            "coefficient of variation of the {highest} weight over {} seeds: {:.1} %",
            cfg.seeds.len(),
            cv * 100.0
        ));
    }
    let mut report = Report {
        kind: "embed".into(),
        name: cfg.name.clone(),
        created_unix: now_unix(),
        source_env: cfg.source.clone(),
        generalisation_env: cfg.generalisation.clone(),
        seeds: cfg.seeds.clone(),
        config_toml: cfg_text.to_string(),
        weights,
        policies: Policies {
            reference,
            scalarised,
            generalised: generalised.map(|(_, g)| g),
            scripted,
        },
        equivalence,
        cost: CostReport::from_stages(cost),
        ae: None,
        comparison: None,
        trajectories,
        notes,
        transfer,
        baselines,
    };
    if let (Some(ae_dir), Some(ae)) = (compare, &ae_report) {
        report.comparison = Some(compare_with(&report, ae, ae_dir)?);
    }
    crate::report::write_report(&report, dir)?;
    Ok(report)
}

/// The report of the AE experiment directory `--compare` names.
fn load_ae_report(ae_dir: &Path) -> Result<Report> {
    let path = ae_dir.join("report.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--compare: cannot read {}", path.display()))?;
    let ae: Report =
        serde_json::from_str(&text).with_context(|| format!("{}: not a report", path.display()))?;
    if ae.ae.is_none() {
        bail!(
            "--compare {}: that report is not an Approximate Embedding run",
            ae_dir.display()
        );
    }
    Ok(ae)
}

/// SE against an AE experiment (its report, read from `ae_dir`).
fn compare_with(se: &Report, ae: &Report, ae_dir: &Path) -> Result<Comparison> {
    let Some(ae_result) = &ae.ae else {
        bail!(
            "--compare {}: not an Approximate Embedding run",
            ae_dir.display()
        );
    };
    let highest = se.weights.order.first().cloned().unwrap_or_default();
    let se_weight = se
        .weights
        .embedding
        .get(&highest)
        .copied()
        .unwrap_or(f64::NAN);
    Ok(Comparison {
        se_weight,
        ae_weight: ae_result.answer,
        weight_ratio: ae_result
            .answer
            .filter(|a| *a > 0.0 && se_weight.is_finite())
            .map(|a| se_weight / a),
        se_embedding_env_steps: se.cost.embedding_env_steps,
        ae_embedding_env_steps: ae.cost.embedding_env_steps,
        se_embedding_wall_s: se.cost.embedding_wall_s,
        ae_embedding_wall_s: ae.cost.embedding_wall_s,
        cost_ratio_env_steps: se.cost.embedding_env_steps as f64
            / ae.cost.embedding_env_steps.max(1) as f64,
        ae_dir: ae_dir.display().to_string(),
        ae_policy: ae_result.answer_policy.clone(),
    })
}
