//! `safe-embed approx`: Approximate Embedding, the binary-search baseline (docs/design.md §5).
//!
//! After the reference LPPO runs (π_r, shared with SE: the same stage directories), bisect the
//! safety weight `w` (task weight 1) in log space over `[lo, hi]` for `k` probes. Each probe
//! trains PPO on `w·R_safety + R_task` with the same budget as π_s and is *equivalent* when its
//! safety figures, averaged over the probe's seeds, are no worse than π_r's within the
//! tolerances: then `hi = w`, else `lo = w`. The answer is the smallest probed weight that
//! passed — never an untested bound. `--upper-from SE_DIR` starts from `hi = w_SE`. Probe
//! directories are named by their weight, so a probe is reused by any search that tries it.

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{bail, Context, Result};

use crate::evaluation::equivalent_mean;
use crate::experiment::ExperimentConfig;
use crate::model::{AeReport, CostReport, Equivalence, Policies, Probe, Report};
use crate::pipeline::{reference_stage, scalarised_stage, PpoStage};

use crate::stage::StageContext;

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
    Ok(reference + per_probe * cfg.ae.probes as u64)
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
    let (lppo_runs, reference, weights, mut cost) = reference_stage(cfg, dir, ctx)?;
    let objectives = lppo_runs[0].summary.objectives.clone();
    if weights.order.len() != 2 {
        bail!(
            "Approximate Embedding searches one safety weight: it needs 2 objectives, {} has {}",
            cfg.source,
            weights.order.len()
        );
    }
    let (highest, lowest) = (weights.order[0].clone(), weights.order[1].clone());
    let (mut lo, mut hi) = (cfg.ae.lo, upper.unwrap_or(cfg.ae.hi));
    if lo >= hi {
        lo = hi / 1000.0;
    }
    let (initial_lo, initial_hi) = (lo, hi);
    let seeds = cfg.ae_seeds();
    let reference_seeds: Vec<_> = reference.per_seed.clone();
    let tol = &cfg.equivalence;
    let mut probes = Vec::new();
    for k in 0..cfg.ae.probes {
        let w = (lo * hi).sqrt();
        let weights_map = BTreeMap::from([(highest.clone(), w), (lowest.clone(), 1.0)]);
        let stage = format!("probe-w{w:.6}");
        let (_, policy, c) = scalarised_stage(
            cfg,
            dir,
            &PpoStage {
                name: &stage,
                env: &cfg.source,
                weights: &weights_map,
                objectives: &objectives,
                seeds: &seeds,
                purpose: "embedding",
            },
            ctx,
        )?;
        cost.extend(c);
        let (passed, detail) = equivalent_mean(
            &policy.per_seed,
            &reference_seeds,
            &highest,
            tol.crash_tolerance,
            tol.soft_tolerance,
        );
        probes.push(Probe {
            index: k,
            weight: w,
            lo,
            hi,
            policy,
            passed,
            detail,
        });
        if passed {
            hi = w;
        } else {
            lo = w;
        }
    }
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
            probes,
            answer,
            answer_policy,
        }),
        comparison: None,
        trajectories: BTreeMap::new(),
        notes,
        transfer: None,
    };
    crate::report::write_report(&report, dir)?;
    Ok(report)
}
