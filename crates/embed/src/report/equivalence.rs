//! The report's section on the equivalence of π_s to π_r, per seed, and what it says of the
//! seeds whose weight was set by the floor (was the floor enough?).

use super::content::{number, pass};
use super::document::Block;
use crate::model::{Equivalence, Report};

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
    let rows = e
        .per_seed
        .iter()
        .map(|s| vec![s.seed.to_string(), pass(s.passed), s.detail.clone()])
        .collect();
    b.push(Block::Table {
        header: vec!["Seed".into(), "Result".into(), "Detail".into()],
        rows,
    });
}
