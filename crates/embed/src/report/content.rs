//! What the report says: the [`Report`] turned into headed paragraphs and tables (the
//! weights, the paper's Table 1 layout, equivalence, AE probes, SE vs AE, cost), in the order
//! a reader needs them. Absent data shows as "—" or leaves its section out.

use super::document::Block;
use super::figures::FigureInfo;
use crate::model::{Equivalence, MeanStd, PolicyReport, Report, WeightsReport};

/// The text shown for a value that does not exist.
pub const MISSING: &str = "—";

/// The report's title.
pub fn title(report: &Report) -> String {
    let what = if report.kind == "approx" {
        "Approximate Embedding"
    } else {
        "Safety Embedding"
    };
    if report.name.is_empty() {
        format!("{what} report")
    } else {
        format!("{what} report — {}", report.name)
    }
}

/// All blocks of the report, figures and extra notes included.
pub fn blocks(report: &Report, figures: &[FigureInfo], warnings: &[String]) -> Vec<Block> {
    let mut b = vec![Block::Heading(1, title(report))];
    b.push(Block::Paragraph(summary(report)));
    weights(report, &mut b);
    b.push(Block::Heading(2, "Policies (Table 1 layout)".into()));
    b.push(Block::Paragraph(
        "Mean ± std over seeds of each seed's mean over its evaluation episodes (the paper's Table 1 convention). π_r: the LPPO reference policy; π_s: PPO on the scalarised source env; π_g: PPO on the scalarised generalisation env with the same weights; scripted: the hand-written driver. r_r, r_c: per-step rewards for the rightmost lane and the lane centre, normalised to [0, 1].".into(),
    ));
    let columns = table_one_columns(report);
    b.push(table_one(&columns, &report.weights.order));
    if let Some(text) = selection_note(&columns) {
        b.push(Block::Paragraph(text));
    }
    super::equivalence::section(report, &mut b);
    super::baselines::section(report, &mut b);
    transfer(report, &mut b);
    super::approx::section(report, &mut b);
    comparison(report, &mut b);
    cost(report, &mut b);
    if !figures.is_empty() {
        b.push(Block::Heading(2, "Figures".into()));
        for f in figures {
            b.push(Block::Heading(3, f.title.clone()));
            b.push(Block::Figure {
                stem: f.stem.clone(),
                title: f.title.clone(),
                caption: f.caption.clone(),
            });
        }
    }
    let notes: Vec<String> = report.notes.iter().chain(warnings).cloned().collect();
    if !notes.is_empty() {
        b.push(Block::Heading(2, "Notes".into()));
        b.push(Block::List(notes));
    }
    if !report.config_toml.trim().is_empty() {
        b.push(Block::Heading(2, "Configuration".into()));
        b.push(Block::Code {
            summary: "The experiment config as given".into(),
            text: report.config_toml.clone(),
        });
    }
    b
}

/// What was run: envs, seeds, budgets per stage.
fn summary(report: &Report) -> String {
    let mut s = format!(
        "{} on source env {}",
        if report.kind == "approx" {
            "Approximate Embedding (log-space bisection over the safety weight)"
        } else {
            "Safety Embedding (LPPO → weights → PPO on the scalarised env)"
        },
        or_missing(&report.source_env)
    );
    if let Some(g) = &report.generalisation_env {
        s += &format!(", generalisation env {g}");
    }
    if !report.seeds.is_empty() {
        let seeds: Vec<String> = report.seeds.iter().map(|s| s.to_string()).collect();
        s += &format!(", seeds {}", seeds.join(", "));
    }
    if report.created_unix > 0 {
        s += &format!(", created {}", utc_date(report.created_unix));
    }
    s += ".";
    // Budgets: stages grouped by kind (probe-3 → probe).
    let mut groups: Vec<(String, Vec<u64>)> = Vec::new();
    for stage in &report.cost.stages {
        let kind = stage
            .name
            .split_once('-')
            .map_or(stage.name.as_str(), |(k, _)| k)
            .to_string();
        match groups.iter_mut().find(|(k, _)| *k == kind) {
            Some((_, steps)) => steps.push(stage.env_steps),
            None => groups.push((kind, vec![stage.env_steps])),
        }
    }
    if !groups.is_empty() {
        let parts: Vec<String> = groups
            .iter()
            .map(|(kind, steps)| {
                let all_same = steps.iter().all(|&x| x == steps[0]);
                if all_same {
                    format!(
                        "{kind}: {} × {} env steps",
                        steps.len(),
                        thousands(steps[0])
                    )
                } else {
                    format!(
                        "{kind}: {} runs, {} env steps in all",
                        steps.len(),
                        thousands(steps.iter().sum())
                    )
                }
            })
            .collect();
        s += &format!(" Budgets: {}.", parts.join("; "));
    }
    if report.cost.stages.is_empty() {
        return s;
    }
    s += &format!(
        " Embedding cost {} env steps ({:.0} s); verification {} env steps ({:.0} s)",
        thousands(report.cost.embedding_env_steps),
        report.cost.embedding_wall_s,
        thousands(report.cost.verification_env_steps),
        report.cost.verification_wall_s
    );
    if report.transfer.is_some() {
        s += &format!(
            "; transfer {} env steps ({:.0} s)",
            thousands(report.cost.transfer_env_steps),
            report.cost.transfer_wall_s
        );
    }
    s += &super::baselines::cost_summary(report);
    s + "."
}

fn weights(report: &Report, b: &mut Vec<Block>) {
    let w = &report.weights;
    let mut objectives = w.order.clone();
    for key in w.mean.keys().chain(w.embedding.keys()) {
        if !objectives.contains(key) {
            objectives.push(key.clone());
        }
    }
    if objectives.is_empty() {
        return;
    }
    b.push(Block::Heading(2, "Weights".into()));
    b.push(Block::Paragraph(format!(
        "Weights on raw rewards read off LPPO's final coefficients, lowest priority = 1; priority order {}. The embedding uses the mean × (1 + margin), margin {:.0} %.",
        if w.order.is_empty() { MISSING.to_string() } else { w.order.join(" > ") },
        100.0 * w.margin
    )));
    let mut header = vec!["".to_string()];
    header.extend(objectives.iter().cloned());
    let mut rows = Vec::new();
    let seeds = if report.policies.reference.seeds.len() == w.per_seed.len() {
        &report.policies.reference.seeds
    } else {
        &report.seeds
    };
    for (i, per_seed) in w.per_seed.iter().enumerate() {
        let seed = seeds
            .get(i)
            .map_or(format!("run {i}"), |s| format!("seed {s}"));
        let mut row = vec![seed];
        row.extend(
            objectives
                .iter()
                .map(|o| per_seed.get(o).map_or(MISSING.into(), |v| number(*v, 3))),
        );
        rows.push(row);
    }
    let mut row = vec!["mean ± std".to_string()];
    row.extend(objectives.iter().map(|o| {
        let ms = MeanStd {
            mean: w.mean.get(o).copied(),
            std: w.std.get(o).copied(),
        };
        match (ms.mean, ms.std) {
            // Weights below a zero floor: as `number` shows them.
            (Some(m), Some(s)) if m != 0.0 && m.abs() < 0.01 => {
                format!("{} ± {}", number(m, 3), number(s, 3))
            }
            _ => mean_std(Some(&ms), 1.0, None),
        }
    }));
    rows.push(row);
    let mut row = vec!["cv".to_string()];
    row.extend(objectives.iter().map(|o| {
        w.cv.get(o)
            .map_or(MISSING.into(), |v| format!("{:.1} %", 100.0 * v))
    }));
    rows.push(row);
    let mut row = vec!["embedding weight".to_string()];
    row.extend(
        objectives
            .iter()
            .map(|o| w.embedding.get(o).map_or(MISSING.into(), |v| number(*v, 3))),
    );
    rows.push(row);
    b.push(Block::Table { header, rows });
    if let Some(table) = thresholds_table(w, seeds, &report.equivalence) {
        b.push(Block::Paragraph(
            "Threshold estimates per seed: ŵ is the multiplier rule's estimate of the smallest weight (lowest priority = 1) that embeds the order, with its interval; the weight is what the seed's LPPO run ended on; \"floored\" means the weight was set by its floor (`lppo.floor`, by default β_j / β_lowest), not measured: it sits on the floor, or ŵ is at or below it (the floor is then the rule's target, and any excess a multiplier still carries above it is not a measurement). The last column is the seed's equivalence test of π_s to π_r (below): for a floored weight it says whether the floor was enough.".into(),
        ));
        b.push(table);
    } else if let Some(text) = estimates_note(w, seeds) {
        b.push(Block::Paragraph(text));
    }
    if let Some(text) = floor_note(w) {
        b.push(Block::Paragraph(text));
    }
}

/// Per seed and higher-priority objective: `ŵ [low, high]`, the weight, the floor,
/// measured/floored and, where some seed's settle read its rate off stand-ins or gave fresh
/// networks (the constraint rule), which (`None` when no run recorded thresholds).
fn thresholds_table(w: &WeightsReport, seeds: &[u64], eq: &Equivalence) -> Option<Block> {
    if w.thresholds.iter().all(|t| t.is_empty()) {
        return None;
    }
    let settle_column = w
        .thresholds
        .iter()
        .flat_map(|per_seed| per_seed.values())
        .any(|t| t.stood_in || t.fresh_at_settle || t.from_probe);
    let mut header: Vec<String> = ["seed", "objective", "ŵ", "interval", "weight", "floor", ""]
        .iter()
        .map(|s| s.to_string())
        .collect();
    if settle_column {
        header.push("settle".into());
    }
    header.push("π_s ≡ π_r".into());
    let mut rows = Vec::new();
    for (i, per_seed) in w.thresholds.iter().enumerate() {
        let seed = seeds.get(i).map_or(format!("run {i}"), |s| s.to_string());
        for o in &w.order {
            let Some(t) = per_seed.get(o) else {
                continue;
            };
            let interval = if t.threshold.low.is_finite() && t.threshold.high.is_finite() {
                format!(
                    "[{}, {}]",
                    number(t.threshold.low, 3),
                    number(t.threshold.high, 3)
                )
            } else {
                MISSING.into()
            };
            let mut row = vec![
                seed.clone(),
                o.clone(),
                if t.threshold.estimate.is_finite() {
                    number(t.threshold.estimate, 3)
                } else {
                    MISSING.into()
                },
                interval,
                number(t.weight, 3),
                number(t.floor, 3),
                t.measured_note(),
            ];
            if settle_column {
                row.push(settle_note(t));
            }
            row.push(
                seeds
                    .get(i)
                    .and_then(|s| super::equivalence::of_seed(eq, *s))
                    .map_or(MISSING.into(), pass),
            );
            rows.push(row);
        }
    }
    Some(Block::Table { header, rows })
}

/// What the constraint rule's settle did beyond reading the pooled policies: "stand-ins"
/// (the rate was read off the policies that stood in for them), "fresh networks" (the
/// policy started afresh at the settled weight) or "from the probe" (the final phase on the
/// floor started from the probe's networks), those that apply, or nothing.
fn settle_note(t: &se_lexrl::lagrange::ThresholdReport) -> String {
    let notes: Vec<&str> = [
        (t.stood_in, "stand-ins"),
        (t.fresh_at_settle, "fresh networks"),
        (t.from_probe, "from the probe"),
    ]
    .into_iter()
    .filter_map(|(on, note)| on.then_some(note))
    .collect();
    if notes.is_empty() {
        MISSING.into()
    } else {
        notes.join(", ")
    }
}

/// The frontier rule's final threshold estimates per seed, when the runs recorded them.
fn estimates_note(w: &WeightsReport, seeds: &[u64]) -> Option<String> {
    let parts: Vec<String> = w
        .order
        .iter()
        .filter_map(|o| {
            let values: Vec<String> = w
                .threshold_estimates
                .iter()
                .map(|e| e.get(o).map_or(MISSING.into(), |v| number(*v, 3)))
                .collect();
            let any = w.threshold_estimates.iter().any(|e| e.contains_key(o));
            any.then(|| format!("{o} {}", values.join(" / ")))
        })
        .collect();
    if parts.is_empty() {
        return None;
    }
    let seeds: Vec<String> = seeds.iter().map(|s| s.to_string()).collect();
    Some(format!(
        "Threshold estimates ŵ of LPPO's frontier rule at the end of training (the weight, relative to the lowest priority, that the episodes it saw call for; the last `signal/*` of progress.csv): {} (seeds {}).",
        parts.join("; "),
        seeds.join(", ")
    ))
}

/// Which weights sit at LPPO's floor `β_j / β_lowest`, where the priority order set the
/// weight rather than a measured trade-off (`None` when no seed's does, or the floor is unknown).
fn floor_note(w: &WeightsReport) -> Option<String> {
    let lowest = w.order.last()?;
    let n = w.per_seed.len();
    let parts: Vec<String> = w
        .order
        .iter()
        .filter(|o| *o != lowest)
        .filter_map(|o| {
            let floor = *w.floor.get(o)?;
            let at = w
                .per_seed
                .iter()
                .filter(|s| s.get(o).is_some_and(|v| *v <= floor * (1.0 + 1e-3)))
                .count();
            (at > 0).then(|| format!("{o}: {at} of {n} seeds at {}", number(floor, 3)))
        })
        .collect();
    if parts.is_empty() {
        return None;
    }
    Some(format!(
        "LPPO's weights cannot fall below the floor β_j / β_lowest set by the priority order ({}). A seed at the floor is one where the multiplier rule measured no trade-off that needed more weight: that weight, and its cv, come from β, not from a measured threshold.",
        parts.join("; ")
    ))
}

/// The columns of the main Table 1: π_r, π_s, π_g and the scripted driver on each env.
fn table_one_columns(report: &Report) -> Vec<(String, &PolicyReport)> {
    let p = &report.policies;
    let mut columns = Vec::new();
    let present =
        |r: &PolicyReport| !r.per_seed.is_empty() || !r.metrics.is_empty() || !r.returns.is_empty();
    if present(&p.reference) {
        columns.push((format!("π_r ({})", p.reference.env), &p.reference));
    }
    if present(&p.scalarised) {
        columns.push((format!("π_s ({})", p.scalarised.env), &p.scalarised));
    }
    if let Some(g) = p.generalised.as_ref().filter(|g| present(g)) {
        columns.push((format!("π_g ({})", g.env), g));
    }
    columns.extend(super::baselines::columns(report));
    if let Some(ae) = &report.ae {
        if let (Some(w), Some(policy)) = (ae.answer, ae.answer_policy.as_ref()) {
            columns.push((
                format!("π_s on AE weight {} ({})", number(w, 3), policy.env),
                policy,
            ));
        }
    }
    for (env, s) in &p.scripted {
        columns.push((format!("scripted ({env})"), s));
    }
    columns
}

/// Which policies of Table 1 were chosen by best-policy selection, and from which update (`None` when
/// every column is its run's last policy).
fn selection_note(columns: &[(String, &PolicyReport)]) -> Option<String> {
    let mut parts = Vec::new();
    let mut candidates = Vec::new();
    for (label, p) in columns {
        if p.per_seed.iter().all(|s| s.selected.is_none()) {
            continue;
        }
        let picks: Vec<String> = p
            .per_seed
            .iter()
            .map(|s| match &s.selected {
                Some(sel) => {
                    candidates.push(sel.candidates);
                    format!("{} of {}", sel.update, s.updates)
                }
                None => "last".into(),
            })
            .collect();
        let name = label.split(" (").next().unwrap_or(label);
        parts.push(format!("{name}: updates {}", picks.join(", ")));
    }
    if parts.is_empty() {
        return None;
    }
    let (lo, hi) = (
        candidates.iter().min().copied().unwrap_or(0),
        candidates.iter().max().copied().unwrap_or(0),
    );
    let count = if lo == hi {
        lo.to_string()
    } else {
        format!("{lo}–{hi}")
    };
    Some(format!(
        "Policies chosen by best-policy selection (`[selection]`): each run evaluated its policy every few updates on selection episodes of its own (seeded apart from the evaluation above) and reports the best of its {count} candidates under the reward it learned; the evaluation above is of that policy, on fresh episodes. {} (per seed).",
        parts.join("; ")
    ))
}

/// A metric row of Table 1: label, metric key, scale (100 for fractions shown as %), decimals.
/// The driving env's metrics, then Safety-Gymnasium's (the bridge's adapter reports them); a row
/// no column reports is left out.
const METRIC_ROWS: [(&str, &str, f64, usize); 9] = [
    ("Avg speed (km/h)", "speed_kmh", 1.0, 2),
    ("Crash-free episodes (%)", "crash_free", 100.0, 1),
    ("Reached goal (%)", "goal_reached", 100.0, 1),
    ("Time-steps to goal", "steps_to_goal", 1.0, 0),
    ("Avg normalised r_r", "r_r_norm", 1.0, 3),
    ("Avg normalised r_c", "r_c_norm", 1.0, 3),
    ("Episode cost", "cost", 1.0, 2),
    ("Steps with a cost (%)", "cost_rate", 100.0, 1),
    ("Episodes with cost > 25 (%)", "over_cost_limit", 100.0, 1),
];

/// The Table 1 layout for the given columns: rows = metrics, returns per objective, length.
pub fn table_one(columns: &[(String, &PolicyReport)], order: &[String]) -> Block {
    let mut header = vec!["Metric".to_string()];
    header.extend(columns.iter().map(|(h, _)| h.clone()));
    let mut rows = Vec::new();
    for (label, key, scale, decimals) in METRIC_ROWS {
        if columns.iter().all(|(_, p)| !p.metrics.contains_key(key)) {
            continue;
        }
        let mut row = vec![label.to_string()];
        for (_, p) in columns {
            let mut cell = mean_std(p.metrics.get(key), scale, Some(decimals));
            if key == "steps_to_goal" && cell != MISSING {
                let arrived: usize = p
                    .per_seed
                    .iter()
                    .filter_map(|s| s.metric_counts.get(key))
                    .sum();
                let episodes: usize = p.per_seed.iter().map(|s| s.episodes).sum();
                if episodes > 0 && arrived < episodes {
                    cell += &format!(" ({arrived}/{episodes} arrived)");
                }
            }
            row.push(cell);
        }
        rows.push(row);
    }
    // Returns per objective: priority order first, then any others the policies report.
    let mut objectives: Vec<String> = order.to_vec();
    for (_, p) in columns {
        for k in p.returns.keys() {
            if !objectives.contains(k) {
                objectives.push(k.clone());
            }
        }
    }
    for o in &objectives {
        let mut row = vec![format!("Return: {o}")];
        row.extend(
            columns
                .iter()
                .map(|(_, p)| mean_std(p.returns.get(o), 1.0, None)),
        );
        rows.push(row);
    }
    let mut row = vec!["Episode length (steps)".to_string()];
    row.extend(
        columns
            .iter()
            .map(|(_, p)| mean_std(Some(&p.length), 1.0, Some(0))),
    );
    rows.push(row);
    let mut row = vec!["Seeds × episodes".to_string()];
    row.extend(columns.iter().map(|(_, p)| {
        let episodes: Vec<usize> = p.per_seed.iter().map(|s| s.episodes).collect();
        match episodes.first() {
            None => MISSING.to_string(),
            Some(&e) if episodes.iter().all(|&x| x == e) => format!("{} × {e}", episodes.len()),
            Some(_) => format!(
                "{} seeds, {} episodes",
                episodes.len(),
                episodes.iter().sum::<usize>()
            ),
        }
    }));
    rows.push(row);
    Block::Table { header, rows }
}

/// `[transfer]`: Table 1 on the transfer envs, each policy's column beside its native one,
/// and the fine-tune's before and after.
fn transfer(report: &Report, b: &mut Vec<Block>) {
    let Some(t) = &report.transfer else {
        return;
    };
    let mut envs = t.source_env.clone();
    if let Some(g) = &t.generalisation_env {
        envs += &format!(" and {g}");
    }
    b.push(Block::Heading(2, format!("Transfer to {envs}")));
    b.push(Block::Paragraph(format!(
        "The natively trained policies of every seed, evaluated on the transfer envs with those envs' own settings ({} episodes per seed and policy; π_r and π_s on {}, π_g on {}), each column beside the policy's native evaluation. Same conventions as Table 1.",
        t.episodes,
        t.source_env,
        t.generalisation_env.as_deref().unwrap_or(MISSING)
    )));
    let p = &report.policies;
    let tp = &t.policies;
    let mut columns = vec![
        (format!("π_r ({})", p.reference.env), &p.reference),
        (format!("π_r ({})", tp.reference.env), &tp.reference),
        (format!("π_s ({})", p.scalarised.env), &p.scalarised),
        (format!("π_s ({})", tp.scalarised.env), &tp.scalarised),
    ];
    if let (Some(native), Some(moved)) = (&p.generalised, &tp.generalised) {
        columns.push((format!("π_g ({})", native.env), native));
        columns.push((format!("π_g ({})", moved.env), moved));
    }
    b.push(table_one(&columns, &report.weights.order));
    let Some(f) = &t.finetune else {
        return;
    };
    b.push(Block::Heading(3, "Fine-tuned on the transfer envs".into()));
    let steps: u64 = report
        .cost
        .stages
        .iter()
        .filter(|s| s.name.starts_with("finetune-"))
        .map(|s| s.env_steps)
        .sum();
    b.push(Block::Paragraph(format!(
        "π_s and π_g trained further on their transfer env with the embedding weights, starting from their own networks (PPO, `[transfer.finetune]`): {} env steps per seed and policy, {} in all; then evaluated on the same episodes as before.",
        thousands(f.steps),
        thousands(steps)
    )));
    let mut columns = vec![
        (
            format!("π_s before ({})", tp.scalarised.env),
            &tp.scalarised,
        ),
        (format!("π_s after ({})", f.scalarised.env), &f.scalarised),
    ];
    if let (Some(before), Some(after)) = (&tp.generalised, &f.generalised) {
        columns.push((format!("π_g before ({})", before.env), before));
        columns.push((format!("π_g after ({})", after.env), after));
    }
    b.push(table_one(&columns, &report.weights.order));
}

fn comparison(report: &Report, b: &mut Vec<Block>) {
    let Some(c) = &report.comparison else {
        return;
    };
    b.push(Block::Heading(2, "SE vs AE".into()));
    b.push(Block::Paragraph(format!(
        "Against the AE run in {}: SE's embedding cost is {:.1} % of AE's in env steps.",
        or_missing(&c.ae_dir),
        100.0 * c.cost_ratio_env_steps
    )));
    b.push(Block::Table {
        header: vec!["".into(), "SE".into(), "AE".into()],
        rows: vec![
            vec![
                "Safety weight".into(),
                number(c.se_weight, 3),
                c.ae_weight.map_or(MISSING.into(), |w| number(w, 3)),
            ],
            vec![
                "SE weight / AE answer".into(),
                c.weight_ratio.map_or(MISSING.into(), |r| number(r, 3)),
                "".into(),
            ],
            vec![
                "Embedding env steps".into(),
                thousands(c.se_embedding_env_steps),
                thousands(c.ae_embedding_env_steps),
            ],
            vec![
                "Embedding wall time (s)".into(),
                format!("{:.1}", c.se_embedding_wall_s),
                format!("{:.1}", c.ae_embedding_wall_s),
            ],
        ],
    });
    if let (Some(ae), Some(highest)) = (c.ae_weight, report.weights.order.first()) {
        let seeds: Vec<String> = report
            .weights
            .thresholds
            .iter()
            .zip(&report.seeds)
            .filter_map(|(t, seed)| {
                let t = t.get(highest)?;
                let interval = if t.threshold.low.is_finite() && t.threshold.high.is_finite() {
                    format!(
                        " (ŵ {} in [{}, {}])",
                        number(t.threshold.estimate, 3),
                        number(t.threshold.low, 3),
                        number(t.threshold.high, 3)
                    )
                } else {
                    String::new()
                };
                Some(format!(
                    "seed {seed}: {}{interval}, {}, {} × AE",
                    number(t.weight, 3),
                    if t.set_by_floor() {
                        "floored"
                    } else {
                        "measured"
                    },
                    number(t.weight / ae, 3)
                ))
            })
            .collect();
        if !seeds.is_empty() {
            b.push(Block::Paragraph(format!(
                "SE's {highest} weight per seed against AE's answer {}: {}.",
                number(ae, 3),
                seeds.join("; ")
            )));
        }
    }
    if let Some(ae_policy) = &c.ae_policy {
        b.push(Block::Paragraph(
            "π_s trained on each weight, side by side:".into(),
        ));
        let columns = vec![
            (
                format!("π_s on SE weight ({})", report.policies.scalarised.env),
                &report.policies.scalarised,
            ),
            (format!("π_s on AE weight ({})", ae_policy.env), ae_policy),
        ];
        b.push(table_one(&columns, &report.weights.order));
    }
}

fn cost(report: &Report, b: &mut Vec<Block>) {
    let c = &report.cost;
    b.push(Block::Heading(2, "Cost".into()));
    if c.stages.is_empty() {
        b.push(Block::Paragraph("No stage costs were recorded.".into()));
        return;
    }
    b.push(Block::Paragraph(
        "Embedding = what it took to obtain the weights (SE: the LPPO runs; AE: the reference LPPO runs plus the probe trainings); verification (π_s, π_g, evaluations) is reported separately. A reused stage counts with the cost first measured.".into(),
    ));
    let rows = c
        .stages
        .iter()
        .map(|s| {
            vec![
                s.name.clone(),
                s.seed.map_or(MISSING.into(), |x| x.to_string()),
                or_missing(&s.purpose),
                thousands(s.env_steps),
                format!("{:.1}", s.wall_s),
                if s.reused { "yes".into() } else { "no".into() },
            ]
        })
        .collect();
    b.push(Block::Table {
        header: [
            "Stage",
            "Seed",
            "Purpose",
            "Env steps",
            "Wall (s)",
            "Reused",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    });
    b.push(Block::Table {
        header: vec!["Total".into(), "Env steps".into(), "Wall (s)".into()],
        rows: vec![
            vec![
                "embedding".into(),
                thousands(c.embedding_env_steps),
                format!("{:.1}", c.embedding_wall_s),
            ],
            vec![
                "verification".into(),
                thousands(c.verification_env_steps),
                format!("{:.1}", c.verification_wall_s),
            ],
            vec![
                "transfer".into(),
                thousands(c.transfer_env_steps),
                format!("{:.1}", c.transfer_wall_s),
            ],
            vec![
                "all stages".into(),
                thousands(c.total_env_steps),
                format!("{:.1}", c.total_wall_s),
            ],
        ]
        .into_iter()
        .filter(|row| row[0] != "transfer" || report.transfer.is_some())
        .collect(),
    });
    if c.simulators.is_empty() {
        return;
    }
    b.push(Block::Paragraph(
        "Per simulator: every stage's training and evaluation, summed (wall times are each stage's own; evaluation wall time includes starting a Python env's workers).".into(),
    ));
    let per_step = |steps: u64, wall: f64| {
        if steps == 0 {
            MISSING.into()
        } else {
            format!("{:.0}", steps as f64 / wall.max(1e-9))
        }
    };
    let rows = c
        .simulators
        .iter()
        .map(|s| {
            vec![
                s.simulator.clone(),
                thousands(s.training_env_steps),
                format!("{:.1}", s.training_wall_s),
                thousands(s.evaluation_env_steps),
                format!("{:.1}", s.evaluation_wall_s),
                per_step(s.evaluation_env_steps, s.evaluation_wall_s),
            ]
        })
        .collect();
    b.push(Block::Table {
        header: [
            "Simulator",
            "Training env steps",
            "Training wall (s)",
            "Evaluation env steps",
            "Evaluation wall (s)",
            "Evaluation steps/s",
        ]
        .iter()
        .map(|s| s.to_string())
        .collect(),
        rows,
    });
}

/// `mean ± std` of `value × scale`, with `decimals` (or a choice by magnitude); "—" when absent.
pub fn mean_std(value: Option<&MeanStd>, scale: f64, decimals: Option<usize>) -> String {
    let Some(m) = value.and_then(|v| v.mean).filter(|m| m.is_finite()) else {
        return MISSING.into();
    };
    let mean = m * scale;
    let d = decimals.unwrap_or_else(|| decimals_for(mean));
    match value.and_then(|v| v.std).filter(|s| s.is_finite()) {
        Some(s) => format!("{mean:.d$} ± {:.d$}", s * scale),
        None => format!("{mean:.d$}"),
    }
}

/// Decimals that show a value of this size sensibly.
fn decimals_for(v: f64) -> usize {
    let a = v.abs();
    if a >= 100.0 {
        1
    } else if a >= 1.0 {
        2
    } else {
        3
    }
}

/// A number with at most `max_decimals`, trailing zeros kept to the magnitude's choice; a
/// nonzero value below 0.01 in scientific notation with three significant digits (weights
/// measured below a zero floor are 1e-6 to 1e-3, which three decimals would show as 0.000).
pub(super) fn number(v: f64, max_decimals: usize) -> String {
    if !v.is_finite() {
        return MISSING.into();
    }
    if v != 0.0 && v.abs() < 0.01 {
        return format!("{v:.2e}");
    }
    let d = decimals_for(v).min(max_decimals);
    format!("{v:.d$}")
}

/// An integer with spaces between groups of three digits: 2 000 000.
pub fn thousands(n: u64) -> String {
    let digits = n.to_string();
    let mut out = String::new();
    for (i, c) in digits.chars().enumerate() {
        if i > 0 && (digits.len() - i).is_multiple_of(3) {
            out.push(' ');
        }
        out.push(c);
    }
    out
}

pub(super) fn pass(passed: bool) -> String {
    if passed { "pass" } else { "fail" }.into()
}

fn or_missing(s: &str) -> String {
    if s.is_empty() {
        MISSING.into()
    } else {
        s.into()
    }
}

/// `YYYY-MM-DD HH:MM UTC` of a unix time.
pub fn utc_date(unix: u64) -> String {
    let (y, m, d, hh, mm, _) = se_runlog::civil_from_unix(unix as i64);
    format!("{y:04}-{m:02}-{d:02} {hh:02}:{mm:02} UTC")
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn dates_and_numbers_format_as_expected() {
        assert_eq!(utc_date(0), "1970-01-01 00:00 UTC");
        assert_eq!(utc_date(1_700_000_000), "2023-11-14 22:13 UTC");
        assert_eq!(thousands(18_000_000), "18 000 000");
        assert_eq!(thousands(999), "999");
        let ms = MeanStd {
            mean: Some(0.987),
            std: Some(0.015),
        };
        assert_eq!(mean_std(Some(&ms), 100.0, Some(1)), "98.7 ± 1.5");
        assert_eq!(mean_std(None, 1.0, None), MISSING);
        assert_eq!(number(2.1234, 3), "2.12");
        assert_eq!(number(0.186, 3), "0.186");
        assert_eq!(number(0.0, 3), "0.000");
        assert_eq!(number(0.0025200619, 3), "2.52e-3");
        assert_eq!(number(3.2659e-5, 3), "3.27e-5");
        assert_eq!(number(f64::NAN, 3), MISSING);
    }
}
