//! The report's section on Approximate Embedding: the search (bisection or k-ary), its
//! probes round by round with their verdicts, and its answer.

use super::content::{mean_std, number, pass, thousands};
use super::document::Block;
use crate::model::Report;

/// The AE section (nothing for an `embed` report).
pub(super) fn section(report: &Report, b: &mut Vec<Block>) {
    let Some(ae) = &report.ae else {
        return;
    };
    b.push(Block::Heading(2, "Approximate Embedding probes".into()));
    let search = if ae.parallel <= 1 {
        "Bisection".to_string()
    } else {
        format!(
            "A {}-ary search ({} probes per round, spaced evenly)",
            ae.parallel + 1,
            ae.parallel
        )
    };
    let mut text = format!(
        "{search} in log space over the safety weight (task weight 1), starting from [{}, {}]",
        number(ae.initial_lo, 3),
        number(ae.initial_hi, 3)
    );
    if let Some(w) = ae.upper_from_se {
        text += &format!(", upper bound seeded with the SE weight {}", number(w, 3));
    }
    let plural = |n: usize, what: &str| format!("{n} {what}{}", if n == 1 { "" } else { "s" });
    text += &format!(
        "; {} in {}",
        plural(ae.probes.len(), "probe"),
        plural(ae.rounds(), "round")
    );
    if let Some(steps) = ae.probe_env_steps {
        text += &format!(", {} env steps of probe training", thousands(steps));
    }
    if let (Some(lo), Some(hi)) = (ae.final_lo, ae.final_hi) {
        text += &format!("; final bracket [{}, {}]", number(lo, 3), number(hi, 3));
    }
    text += ". A probe passes when it is equivalent to π_r on safety; a round's lowest passing probe becomes the upper bound and the probe below it the lower one.";
    b.push(Block::Paragraph(text));
    let rows = ae
        .probes
        .iter()
        .map(|p| {
            vec![
                p.index.to_string(),
                p.round().to_string(),
                number(p.weight, 3),
                number(p.lo, 3),
                number(p.hi, 3),
                mean_std(p.policy.metrics.get("crash_free"), 100.0, Some(1)),
                mean_std(p.policy.metrics.get("goal_reached"), 100.0, Some(1)),
                pass(p.passed),
                p.detail.clone(),
            ]
        })
        .collect();
    b.push(Block::Table {
        header: [
            "Probe",
            "Round",
            "Weight",
            "lo",
            "hi",
            "Crash-free (%)",
            "Reached goal (%)",
            "Result",
            "Detail",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    });
    b.push(Block::Paragraph(match ae.answer {
        Some(w) => format!(
            "Answer: safety weight {} (the smallest probed weight that passed).",
            number(w, 3)
        ),
        None => "Answer: none — no probe passed the equivalence test.".into(),
    }));
}
