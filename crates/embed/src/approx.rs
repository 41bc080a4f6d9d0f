//! `safe-embed approx`: Approximate Embedding, the search baseline (docs/design.md §5).
//!
//! After the reference LPPO runs (π_r, shared with SE: the same stage directories), search the
//! safety weight `w` (task weight 1) in log space over `[lo, hi]` ([`crate::search`]): each
//! round trains `ae.parallel` probes at once, spaced evenly inside the bracket (1: the
//! bisection, one probe at `√(lo·hi)`), for as many rounds as narrow the bracket as far as
//! `ae.probes` bisection probes would. Each probe trains PPO on `w·R_safety + R_task` with
//! the same budget as π_s and is *equivalent* when its safety figures, averaged over the
//! probe's seeds, are no worse than π_r's within the tolerances; the bracket then shrinks to
//! the part just below the lowest passing probe. The answer is the smallest probed weight
//! that passed — never an untested bound. `--upper-from SE_DIR` starts from `hi = w_SE`.
//! Probe directories are named by their weight, so a probe is reused by any search that
//! tries it.
//!
//! A round's probes and seeds train side by side ([`crate::schedule`]). The first round's
//! weights are known before any training, so its probes train beside the reference LPPO runs
//! (waiting only for the first of them, whose summary names the objectives); only their
//! verdicts wait for π_r.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};
use se_run::Weights;

use crate::evaluation::equivalent_mean;
use crate::executor::StageContext;
use crate::experiment::ExperimentConfig;
use crate::model::{
    AeReport, CostReport, Equivalence, Policies, PolicyReport, Probe, Report, WeightsReport,
};
use crate::pipeline::{plan_reference, plan_scalarised, reference_results, scalarised_results};
use crate::schedule::{Schedule, TaskId};
use crate::search::{rounds_for, Bracket};
use crate::stage::StageRun;

/// The SE weight of the highest-priority objective in an `embed` experiment directory.
pub fn se_weight(se_dir: &Path) -> Result<f64> {
    let path = se_dir.join("report.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("--upper-from: cannot read {}", path.display()))?;
    let report: Report =
        serde_json::from_str(&text).with_context(|| format!("{}: not a report", path.display()))?;
    let highest = report
        .weights
        .order
        .first()
        .context("the report has no objective order")?;
    report
        .weights
        .embedding
        .get(highest)
        .copied()
        .context("the report has no embedding weight")
}

/// Total env steps the search will train for (for the overall progress bar).
pub fn planned_steps(cfg: &ExperimentConfig) -> Result<u64> {
    let probe = cfg.ppo_run(&cfg.source, cfg.seeds[0], &se_run::Weights::default())?;
    let per_probe = probe.steps * cfg.ae_seeds().len() as u64;
    let reference = cfg
        .seeds
        .iter()
        .map(|&s| cfg.lppo_run(s).map(|c| c.steps))
        .sum::<Result<u64>>()?;
    let parallel = cfg.ae_parallel(cfg.jobs());
    let probes = rounds_for(cfg.ae.probes, parallel) * parallel;
    Ok(reference + per_probe * probes as u64)
}

/// A probe's weights: `w` on the highest priority and 1 on the lowest, named after the
/// priorities of `run` (an LPPO run), and in its env's objective order.
fn probe_weights(run: &StageRun, w: f64, env: &str) -> Result<(Weights, BTreeMap<String, f64>)> {
    let order = &run.summary.order;
    if order.len() != 2 {
        bail!(
            "Approximate Embedding searches one safety weight: it needs 2 objectives, {env} has {}",
            order.len()
        );
    }
    let map = BTreeMap::from([(order[0].clone(), w), (order[1].clone(), 1.0)]);
    Ok((Weights::from_map(&map, &run.summary.objectives), map))
}

/// Runs AE in `dir` and writes its report.
pub fn run_approx(
    cfg: &ExperimentConfig,
    cfg_text: &str,
    dir: &Path,
    ctx: &StageContext,
    upper_from: Option<&Path>,
) -> Result<Report> {
    crate::pipeline::guard_report_kind(dir, "approx")?;
    // Read before any training: a wrong path fails now, not after the LPPO stage.
    let upper = upper_from.map(se_weight).transpose()?;
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    se_runlog::write_text_atomic(&dir.join("experiment.toml"), cfg_text)?;
    let hi = upper.unwrap_or(cfg.ae.hi);
    let mut lo = cfg.ae.lo;
    if lo >= hi {
        lo = hi / 1000.0;
    }
    let (initial_lo, initial_hi) = (lo, hi);
    let seeds = cfg.ae_seeds();
    let tol = &cfg.equivalence;
    let parallel = cfg.ae_parallel(ctx.job_limit(cfg.jobs()));
    let rounds = rounds_for(cfg.ae.probes, parallel);
    let mut bracket = Bracket { lo, hi };
    let mut lppo: Option<(Vec<StageRun>, PolicyReport, WeightsReport)> = None;
    let mut cost = Vec::new();
    let mut probes = Vec::new();
    let mut probe_env_steps = 0;
    // Round r's plan; the first one's also holds the LPPO runs (alone when there is no probe).
    for round in 0..rounds.max(1) {
        let weights = if round < rounds {
            bracket.probes(parallel)
        } else {
            Vec::new()
        };
        let stages: Vec<String> = weights.iter().map(|w| format!("probe-w{w:.6}")).collect();
        if let Some(twice) = stages
            .iter()
            .enumerate()
            .find(|(i, s)| stages[..*i].contains(s))
        {
            bail!(
                "AE round {round}: two probes of [{}, {}] share the directory {} (their weights agree to 6 decimals); use fewer `ae.parallel` or a wider bracket",
                bracket.lo,
                bracket.hi,
                twice.1
            );
        }
        let mut plan = Schedule::new();
        let lppo_tasks = lppo
            .is_none()
            .then(|| plan_reference(&mut plan, cfg, dir, ctx));
        // The probes' weights are named after the first LPPO run's priorities.
        let first = lppo_tasks.as_ref().map(|tasks| tasks[0]);
        let known = lppo.as_ref().map(|(runs, _, _)| &runs[0]);
        let after: Vec<TaskId> = first.iter().map(|t| t.id()).collect();
        let probe_tasks: Vec<_> = weights
            .iter()
            .zip(&stages)
            .map(|(&w, stage)| {
                plan_scalarised(
                    &mut plan,
                    cfg,
                    dir,
                    ctx,
                    stage,
                    &cfg.source,
                    &seeds,
                    &after,
                    move |done| {
                        let run = first.map_or_else(|| known.expect("LPPO ran"), |t| done.get(t));
                        Ok(probe_weights(run, w, &cfg.source)?.0)
                    },
                )
            })
            .collect();
        let mut done = plan.run(ctx.job_limit(cfg.jobs()), ctx.interrupt_flag())?;
        if let Some(tasks) = &lppo_tasks {
            let runs = done.take_all(tasks);
            let (reference, weights, c) = reference_results(cfg, dir, &runs)?;
            // Checked here too when there is no probe.
            probe_weights(&runs[0], 1.0, &cfg.source)?;
            cost.extend(c);
            lppo = Some((runs, reference, weights));
        }
        if probe_tasks.is_empty() {
            break;
        }
        let (runs, reference, lppo_weights) = lppo.as_ref().expect("LPPO ran");
        let highest = &lppo_weights.order[0];
        let mut verdicts = Vec::new();
        for ((&w, stage), tasks) in weights.iter().zip(&stages).zip(&probe_tasks) {
            let (_, weights_map) = probe_weights(&runs[0], w, &cfg.source)?;
            let probe_runs = done.take_all(tasks);
            probe_env_steps += probe_runs.iter().map(|r| r.summary.env_steps).sum::<u64>();
            let (policy, c) = scalarised_results(
                dir,
                stage,
                &cfg.source,
                &weights_map,
                "embedding",
                &probe_runs,
            );
            cost.extend(c);
            let (passed, detail) = equivalent_mean(
                &policy.per_seed,
                &reference.per_seed,
                highest,
                tol.crash_tolerance,
                tol.soft_tolerance,
            );
            verdicts.push((w, passed));
            probes.push(Probe {
                index: probes.len(),
                round: Some(round),
                weight: w,
                lo: bracket.lo,
                hi: bracket.hi,
                policy,
                passed,
                detail,
            });
        }
        bracket = bracket.narrowed(&verdicts);
    }
    let (_, reference, weights) = lppo.expect("LPPO ran");
    let best = probes
        .iter()
        .filter(|p| p.passed)
        .min_by(|a, b| a.weight.total_cmp(&b.weight));
    let answer = best.map(|p| p.weight);
    let answer_policy = best.map(|p| p.policy.clone());
    let mut notes = Vec::new();
    if answer.is_none() {
        notes.push(format!("no probe in [{initial_lo}, {initial_hi}] was equivalent to the reference: AE has no answer"));
    }
    let report = Report {
        kind: "approx".into(),
        name: cfg.name.clone(),
        created_unix: std::time::SystemTime::now()
            .duration_since(std::time::UNIX_EPOCH)
            .map_or(0, |d| d.as_secs()),
        source_env: cfg.source.clone(),
        generalisation_env: None,
        seeds: cfg.seeds.clone(),
        config_toml: cfg_text.to_string(),
        weights,
        policies: Policies {
            reference,
            scalarised: answer_policy.clone().unwrap_or_default(),
            generalised: None,
            scripted: BTreeMap::new(),
        },
        equivalence: Equivalence {
            crash_tolerance: tol.crash_tolerance,
            soft_tolerance: tol.soft_tolerance,
            per_seed: Vec::new(),
        },
        cost: CostReport::from_stages(cost),
        ae: Some(AeReport {
            initial_lo,
            initial_hi,
            upper_from_se: upper,
            parallel,
            rounds: Some(rounds),
            probe_env_steps: Some(probe_env_steps),
            final_lo: Some(bracket.lo),
            final_hi: Some(bracket.hi),
            probes,
            answer,
            answer_policy,
        }),
        comparison: None,
        trajectories: BTreeMap::new(),
        notes,
        transfer: None,
        baselines: None,
    };
    crate::report::write_report(&report, dir)?;
    Ok(report)
}
