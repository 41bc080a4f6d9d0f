//! From stage summaries to the report's policy tables, and the safety-equivalence rule.

use std::collections::BTreeMap;
use std::path::Path;
use std::sync::Arc;

use anyhow::{anyhow, Result};
use se_env::Env;
use se_lexrl::eval::EvalSummary;
use se_run::{RunConfig, Summary};

use crate::model::{MeanStd, PolicyReport, SeedEval};

/// One seed's evaluation, from its training summary.
pub fn seed_eval(summary: &Summary, run_dir: &Path, experiment_dir: &Path) -> SeedEval {
    SeedEval {
        updates: summary.updates,
        selected: summary.selected.clone(),
        ..seed_eval_of(&summary.eval, summary.seed, run_dir, experiment_dir)
    }
}

/// One seed's evaluation `e` of the policy in `run_dir` (a run's own or one on another env).
pub fn seed_eval_of(e: &EvalSummary, seed: u64, run_dir: &Path, experiment_dir: &Path) -> SeedEval {
    SeedEval {
        seed,
        episodes: e.episodes,
        returns: e
            .returns
            .iter()
            .map(|(k, s)| (k.clone(), s.mean.unwrap_or(f64::NAN)))
            .collect(),
        length: e.length.mean.unwrap_or(f64::NAN),
        metrics: e.metrics.iter().map(|(k, s)| (k.clone(), s.mean)).collect(),
        metric_counts: e
            .metrics
            .iter()
            .map(|(k, s)| (k.clone(), s.count))
            .collect(),
        run_dir: run_dir
            .strip_prefix(experiment_dir)
            .unwrap_or(run_dir)
            .display()
            .to_string(),
        updates: 0,
        selected: None,
    }
}

/// Mean ± std over seeds of the per-seed means.
pub fn policy_report(
    env: &str,
    trained_on: Option<BTreeMap<String, f64>>,
    per_seed: Vec<SeedEval>,
) -> PolicyReport {
    let mut returns = BTreeMap::new();
    let mut metrics = BTreeMap::new();
    for s in &per_seed {
        for k in s.returns.keys() {
            returns.entry(k.clone()).or_insert_with(|| {
                MeanStd::of(per_seed.iter().filter_map(|p| p.returns.get(k).copied()))
            });
        }
        for k in s.metrics.keys() {
            metrics.entry(k.clone()).or_insert_with(|| {
                MeanStd::of(
                    per_seed
                        .iter()
                        .filter_map(|p| p.metrics.get(k).copied().flatten()),
                )
            });
        }
    }
    PolicyReport {
        env: env.to_string(),
        seeds: per_seed.iter().map(|s| s.seed).collect(),
        trained_on,
        length: MeanStd::of(per_seed.iter().map(|s| s.length)),
        returns,
        metrics,
        per_seed,
    }
}

/// Crash-free rate of a seed (1 for envs that do not report crashes).
pub fn crash_free(s: &SeedEval) -> f64 {
    s.metrics
        .get("crash_free")
        .copied()
        .flatten()
        .unwrap_or(1.0)
}

/// Mean per-step soft-safety reward: the `soft` objective per step when the env has one;
/// for the driving env's 2-objective form the safety return without its terminal −2000
/// penalty (which carries no soft terms), per step; otherwise the highest-priority return per
/// step. A ratio of episode means.
pub fn soft_per_step(s: &SeedEval, highest: &str) -> f64 {
    let len = s.length.max(1.0);
    if let Some(soft) = s.returns.get("soft") {
        return soft / len;
    }
    let r = s.returns.get(highest).copied().unwrap_or(f64::NAN);
    match s.metrics.get("crash_free").copied().flatten() {
        Some(cf) if highest == "safety" => (r + 2000.0 * (1.0 - cf)) / len,
        _ => r / len,
    }
}

/// docs/design.md §5's rule: `candidate` is equivalent to `reference` when its crash-free rate is
/// within `crash_tol` below the reference's and its per-step soft safety within `soft_tol`.
pub fn equivalent(
    candidate: &SeedEval,
    reference: &SeedEval,
    highest: &str,
    crash_tol: f64,
    soft_tol: f64,
) -> (bool, String) {
    let (c, r) = (crash_free(candidate), crash_free(reference));
    let (cs, rs) = (
        soft_per_step(candidate, highest),
        soft_per_step(reference, highest),
    );
    let ok = c >= r - crash_tol && cs >= rs - soft_tol;
    let detail = format!("crash-free {c:.3} vs {r:.3} (tol {crash_tol}), soft/step {cs:.4} vs {rs:.4} (tol {soft_tol})");
    (ok, detail)
}

/// The same rule on seed averages (what an AE probe is judged by).
pub fn equivalent_mean(
    candidate: &[SeedEval],
    reference: &[SeedEval],
    highest: &str,
    crash_tol: f64,
    soft_tol: f64,
) -> (bool, String) {
    let avg = |v: &[SeedEval], f: &dyn Fn(&SeedEval) -> f64| {
        v.iter().map(f).sum::<f64>() / v.len().max(1) as f64
    };
    let (c, r) = (avg(candidate, &crash_free), avg(reference, &crash_free));
    let (cs, rs) = (
        avg(candidate, &|s| soft_per_step(s, highest)),
        avg(reference, &|s| soft_per_step(s, highest)),
    );
    let ok = c >= r - crash_tol && cs >= rs - soft_tol;
    (
        ok,
        format!("crash-free {c:.3} vs {r:.3}, soft/step {cs:.4} vs {rs:.4}"),
    )
}

/// The scripted driver on an env that drives a scenario (`drive:…`, see
/// [`se_run::families::scenario_of`]; `None` for any other), one episode per seed (the env is deterministic
/// unless spawn jitter is on). Returns the report and the first episode's trajectory.
pub fn scripted_driver(
    env: &str,
    cfg: &RunConfig,
    seeds: &[u64],
) -> Result<Option<(PolicyReport, se_drive::render::Trajectory)>> {
    let Some(scenario) = se_run::families::scenario_of(env) else {
        return Ok(None);
    };
    let drive_cfg: se_drive::DriveConfig =
        se_run::families::read_env_config(&cfg.env_config, "drive")?;
    let scenario = Arc::new(se_drive::Scenario::load(scenario).map_err(|e| anyhow!("{e}"))?);
    let names = se_drive::DriveEnv::new(scenario.clone(), &drive_cfg)
        .spec()
        .metrics
        .clone();
    let mut first = None;
    let per_seed = seeds
        .iter()
        .map(|&seed| {
            let (traj, metrics) = se_drive::scripted::drive_episode(&scenario, &drive_cfg, seed);
            let length = traj.points.len() as f64;
            first.get_or_insert(traj);
            let metrics: BTreeMap<String, Option<f64>> = names
                .iter()
                .cloned()
                .zip(metrics.iter().map(|m| m.is_finite().then_some(*m)))
                .collect();
            SeedEval {
                seed,
                episodes: 1,
                returns: BTreeMap::new(),
                length,
                metric_counts: metrics
                    .iter()
                    .map(|(k, v)| (k.clone(), usize::from(v.is_some())))
                    .collect(),
                metrics,
                ..SeedEval::default()
            }
        })
        .collect();
    Ok(Some((
        policy_report(env, None, per_seed),
        first.expect("at least one seed"),
    )))
}
