//! The report's section on the equivalence of π_s to π_r, per seed, and what it says of the
//! seeds whose weight was set by the floor (was the floor enough?) and of verdicts that the
//! evaluation's episode count cannot resolve (how far each crash-free difference is from the
//! tolerance, in standard errors).

use super::content::{number, pass};
use super::document::Block;
use crate::model::{Equivalence, Report, SeedEval};

/// One standard error of the difference of two crash-free rates, each the mean of a binomial
/// outcome over its own evaluation episodes. Each rate is Laplace-smoothed (`(k + 1)/(n + 2)`),
/// so a rate of 0 or 1 still carries the spread its episode count allows. `None` when either
/// has no crash-free rate (an env without crashes).
fn crash_free_difference_se(candidate: &SeedEval, reference: &SeedEval) -> Option<f64> {
    let variance = |s: &SeedEval| {
        let p = s.metrics.get("crash_free").copied().flatten()?;
        let n = s
            .metric_counts
            .get("crash_free")
            .copied()
            .unwrap_or(s.episodes) as f64;
        let q = (p * n + 1.0) / (n + 2.0);
        (n > 0.0).then(|| q * (1.0 - q) / n)
    };
    Some((variance(candidate)? + variance(reference)?).sqrt())
}

/// The evaluation of `seed` among a policy's seeds.
fn of_seed_eval(per_seed: &[SeedEval], seed: u64) -> Option<&SeedEval> {
    per_seed.iter().find(|s| s.seed == seed)
}

/// Per seed: π_s's crash-free rate minus π_r's, with one standard error, and whether the
/// verdict on it is resolved (the difference at least two standard errors from `-tolerance`).
/// `None` unless every tested seed has both policies' crash-free rates.
fn crash_free_resolution(report: &Report) -> Option<Vec<(f64, f64, bool)>> {
    let eq = &report.equivalence;
    eq.per_seed
        .iter()
        .map(|e| {
            let s = of_seed_eval(&report.policies.scalarised.per_seed, e.seed)?;
            let r = of_seed_eval(&report.policies.reference.per_seed, e.seed)?;
            let rate = |p: &SeedEval| p.metrics.get("crash_free").copied().flatten();
            let (diff, se) = (rate(s)? - rate(r)?, crash_free_difference_se(s, r)?);
            Some((diff, se, (diff + eq.crash_tolerance).abs() >= 2.0 * se))
        })
        .collect()
}

/// Whether π_s passed the equivalence test on `seed` (`None` when it was not tested).
pub(super) fn of_seed(eq: &Equivalence, seed: u64) -> Option<bool> {
    eq.per_seed
        .iter()
        .find(|s| s.seed == seed)
        .map(|s| s.passed)
}

/// Of the seeds whose weight was floored on some objective, how many passed the
/// equivalence test, and how many were tested: `None` when no tested seed was floored.
fn floored_equivalence(report: &Report) -> Option<(usize, usize)> {
    let w = &report.weights;
    let seeds = if report.policies.reference.seeds.len() == w.thresholds.len() {
        &report.policies.reference.seeds
    } else {
        &report.seeds
    };
    let tested: Vec<bool> = w
        .thresholds
        .iter()
        .zip(seeds)
        .filter(|(t, _)| t.values().any(|r| r.set_by_floor()))
        .filter_map(|(_, s)| of_seed(&report.equivalence, *s))
        .collect();
    (!tested.is_empty()).then(|| (tested.iter().filter(|p| **p).count(), tested.len()))
}

/// The section: the test's rule, how many seeds pass, the floored seeds' count, per seed.
pub(super) fn section(report: &Report, b: &mut Vec<Block>) {
    let e = &report.equivalence;
    if e.per_seed.is_empty() {
        return;
    }
    b.push(Block::Heading(
        2,
        "Equivalence of π_s to π_r (per seed)".into(),
    ));
    let passed = e.per_seed.iter().filter(|s| s.passed).count();
    b.push(Block::Paragraph(format!(
        "π_s is equivalent to π_r on safety when its crash-free rate is within {} and its per-step soft-safety reward within {} of π_r's. {passed} of {} seeds pass.",
        number(e.crash_tolerance, 3),
        number(e.soft_tolerance, 3),
        e.per_seed.len()
    )));
    if let Some((passed, floored)) = floored_equivalence(report) {
        b.push(Block::Paragraph(format!(
            "Of the {floored} seeds whose weight was set by the floor, {passed} pass: there π_s at the floor weight is as safe as π_r{}.",
            if passed < floored {
                "; where it fails, the floor was not enough and the seed's weight is no measurement of what is"
            } else {
                ""
            }
        )));
    }
    let resolution = crash_free_resolution(report);
    if let Some(res) = &resolution {
        let unresolved = res.iter().filter(|(_, _, resolved)| !resolved).count();
        b.push(Block::Paragraph(format!(
            "Each crash-free rate is a mean over its evaluation episodes, so the test compares two estimates: the table gives π_s's rate minus π_r's in points with one standard error (binomial, per seed), and whether the crash-free verdict is resolved, i.e. the difference lies at least two standard errors from the tolerance. {}",
            if unresolved == 0 {
                "Every seed's crash-free verdict is.".to_string()
            } else {
                let verb = if unresolved == 1 { "is" } else { "are" };
                format!("{unresolved} of {} {verb} not: they depend on which episodes were drawn, and more evaluation episodes (`[eval] episodes`) would decide them.", res.len())
            }
        )));
    }
    let rows = e
        .per_seed
        .iter()
        .enumerate()
        .map(|(i, s)| {
            let mut row = vec![s.seed.to_string(), pass(s.passed)];
            if let Some(res) = &resolution {
                let (diff, se, resolved) = res[i];
                row.push(format!("{:+.1} ± {:.1}", 100.0 * diff, 100.0 * se));
                row.push(if resolved { "yes" } else { "no" }.into());
            }
            row.push(s.detail.clone());
            row
        })
        .collect();
    let mut header = vec!["Seed".into(), "Result".into()];
    if resolution.is_some() {
        header.push("Crash-free difference (points ± 1 SE)".into());
        header.push("Resolved".into());
    }
    header.push("Detail".into());
    b.push(Block::Table { header, rows });
}
