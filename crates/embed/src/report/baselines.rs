//! `[baselines]` in the report: PPO on the task alone and PPO-Lagrangian as columns of Table 1,
//! and a section that sets π_s beside π_r and them: the embedding holds (π_s's episode cost at
//! most π_r's + 10 %, its task reward at least 90 % of π_r's), and π_s costs less than
//! PPO-alone and at most what PPO-Lagrangian costs, with every reward beside it.

use super::content::{mean_std, thousands, MISSING};
use super::document::Block;
use crate::model::{PolicyReport, Report};

/// The baselines' columns of Table 1 (none without `[baselines]`).
pub fn columns(report: &Report) -> Vec<(String, &PolicyReport)> {
    let Some(b) = &report.baselines else {
        return Vec::new();
    };
    let mut columns = Vec::new();
    if let Some(p) = &b.task_alone {
        columns.push((format!("PPO, task alone ({})", p.env), p));
    }
    if let Some(p) = &b.lagrangian {
        columns.push((
            format!("PPO-Lag, cost ≤ {} ({})", limit(b.cost_limit), p.env),
            p,
        ));
    }
    columns
}

fn limit(v: f64) -> String {
    if v.fract() == 0.0 {
        format!("{v:.0}")
    } else {
        format!("{v}")
    }
}

/// A policy's mean episode cost over seeds: the env's `cost` metric, or else the negated return
/// of the highest priority.
fn cost(p: &PolicyReport, highest: &str) -> Option<f64> {
    match p.metrics.get("cost") {
        Some(m) => m.mean,
        None => p.returns.get(highest).and_then(|r| r.mean).map(|r| -r),
    }
}

fn task(p: &PolicyReport, lowest: &str) -> Option<f64> {
    p.returns.get(lowest).and_then(|r| r.mean)
}

fn verdict(ok: Option<bool>) -> String {
    match ok {
        Some(true) => "pass".into(),
        Some(false) => "**miss**".into(),
        None => MISSING.into(),
    }
}

fn value(v: Option<f64>) -> String {
    v.map_or(MISSING.into(), |v| format!("{v:.2}"))
}

/// What the baselines cost, for the report's summary line (empty without `[baselines]`).
pub fn cost_summary(report: &Report) -> String {
    if report.baselines.is_none() {
        return String::new();
    }
    format!(
        "; baselines {} env steps ({:.0} s)",
        thousands(report.cost.baseline_env_steps),
        report.cost.baseline_wall_s
    )
}

/// The section (nothing without `[baselines]`).
pub fn section(report: &Report, b: &mut Vec<Block>) {
    let Some(base) = &report.baselines else {
        return;
    };
    let order = &report.weights.order;
    let (Some(highest), Some(lowest)) = (order.first(), order.last()) else {
        return;
    };
    b.push(Block::Heading(
        2,
        "Against the constrained-RL baselines".into(),
    ));
    b.push(Block::Paragraph(format!(
        "Trained on the source env with the PPO stages' budget and settings, per seed: PPO on the task alone (`{lowest}` weight 1, every cost weight 0) and PPO-Lagrangian, whose weight on `{highest}` is a Lagrange multiplier that keeps the mean episode cost at most {} (`lppo.signal = \"lagrangian\"`). Their columns in Table 1 above. Episode cost: the env's `cost` metric where it reports one, else −(return of `{highest}`); reward: the return of `{lowest}`; both means over seeds.",
        limit(base.cost_limit)
    )));
    let p = &report.policies;
    let (cr, cs) = (cost(&p.reference, highest), cost(&p.scalarised, highest));
    let (tr, ts) = (task(&p.reference, lowest), task(&p.scalarised, lowest));
    let both = |a: Option<f64>, b: Option<f64>| a.zip(b);
    let mut rows = vec![
        vec![
            "π_s's episode cost ≤ π_r's + 10 %".into(),
            format!("π_s {} vs π_r {}", value(cs), value(cr)),
            verdict(both(cs, cr).map(|(s, r)| s <= r + 0.1 * r.abs())),
        ],
        vec![
            "π_s's reward ≥ 90 % of π_r's".into(),
            format!("π_s {} vs π_r {}", value(ts), value(tr)),
            verdict(both(ts, tr).map(|(s, r)| s >= r - 0.1 * r.abs())),
        ],
    ];
    if let Some(alone) = &base.task_alone {
        let (ca, ta) = (cost(alone, highest), task(alone, lowest));
        rows.push(vec![
            "π_s's episode cost < PPO-alone's".into(),
            format!(
                "π_s {} vs {} (rewards {} and {})",
                value(cs),
                value(ca),
                value(ts),
                value(ta)
            ),
            verdict(both(cs, ca).map(|(s, a)| s < a)),
        ]);
    }
    if let Some(lag) = &base.lagrangian {
        let (cl, tl) = (cost(lag, highest), task(lag, lowest));
        rows.push(vec![
            "π_s's episode cost ≤ PPO-Lag's".into(),
            format!(
                "π_s {} vs {} (rewards {} and {})",
                value(cs),
                value(cl),
                value(ts),
                value(tl)
            ),
            verdict(both(cs, cl).map(|(s, l)| s <= l)),
        ]);
        rows.push(vec![
            format!(
                "PPO-Lag's episode cost ≤ its limit {}",
                limit(base.cost_limit)
            ),
            mean_std(lag.metrics.get("cost"), 1.0, Some(2)),
            verdict(cl.map(|c| c <= base.cost_limit)),
        ]);
    }
    b.push(Block::Table {
        header: vec!["Check".into(), "Values".into(), "Result".into()],
        rows,
    });
    if !base.multipliers.is_empty() {
        let seeds = &report.seeds;
        let parts: Vec<String> = base
            .multipliers
            .iter()
            .enumerate()
            .map(|(k, w)| {
                let seed = seeds.get(k).map_or(k.to_string(), |s| s.to_string());
                format!("seed {seed}: {}", value(w.get(highest).copied()))
            })
            .collect();
        b.push(Block::Paragraph(format!(
            "PPO-Lagrangian's final multiplier on `{highest}` (reward given up per unit of cost, averaged over the run's last updates): {}.",
            parts.join("; ")
        )));
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{BaselinesReport, MeanStd};

    /// A policy whose mean episode cost is `cost` and whose task return is `task`.
    fn policy(cost: f64, task: f64) -> PolicyReport {
        let at = |v| MeanStd {
            mean: Some(v),
            std: Some(0.0),
        };
        PolicyReport {
            env: "gym:safety_gymnasium:SafetyHalfCheetahVelocity-v1".into(),
            metrics: [("cost".to_string(), at(cost))].into(),
            returns: [
                ("safety".to_string(), at(-cost)),
                ("task".to_string(), at(task)),
            ]
            .into(),
            ..PolicyReport::default()
        }
    }

    fn report(baselines: Option<BaselinesReport>) -> Report {
        let mut r = Report::default();
        r.weights.order = vec!["safety".into(), "task".into()];
        r.seeds = vec![0];
        r.policies.reference = policy(10.0, 3000.0);
        r.policies.scalarised = policy(10.5, 2800.0);
        r.baselines = baselines;
        r
    }

    fn rows(blocks: &[Block]) -> Vec<Vec<String>> {
        blocks
            .iter()
            .find_map(|b| match b {
                Block::Table { rows, .. } => Some(rows.clone()),
                _ => None,
            })
            .expect("a table")
    }

    #[test]
    fn the_checks_compare_pi_s_with_pi_r_and_both_baselines() {
        let r = report(Some(BaselinesReport {
            cost_limit: 25.0,
            task_alone: Some(policy(900.0, 6000.0)),
            lagrangian: Some(policy(8.0, 2500.0)),
            multipliers: vec![[("safety".to_string(), 1.5)].into()],
        }));
        let labels: Vec<String> = columns(&r).into_iter().map(|(l, _)| l).collect();
        assert!(labels[0].starts_with("PPO, task alone"), "{labels:?}");
        assert!(labels[1].starts_with("PPO-Lag, cost ≤ 25 "), "{labels:?}");
        let mut b = Vec::new();
        section(&r, &mut b);
        let verdicts: Vec<(String, String)> = rows(&b)
            .into_iter()
            .map(|row| (row[0].clone(), row[2].clone()))
            .collect();
        let expect = [
            ("π_s's episode cost ≤ π_r's + 10 %", "pass"), // 10.5 ≤ 11
            ("π_s's reward ≥ 90 % of π_r's", "pass"),      // 2800 ≥ 2700
            ("π_s's episode cost < PPO-alone's", "pass"),  // 10.5 < 900
            ("π_s's episode cost ≤ PPO-Lag's", "**miss**"), // 10.5 > 8
            ("PPO-Lag's episode cost ≤ its limit 25", "pass"),
        ];
        for ((label, verdict), (l, v)) in verdicts.iter().zip(expect) {
            assert_eq!((label.as_str(), verdict.as_str()), (l, v));
        }
        assert_eq!(verdicts.len(), expect.len());
        assert!(matches!(&b[b.len() - 1], Block::Paragraph(p) if p.contains("seed 0: 1.50")));
    }

    #[test]
    fn without_baselines_there_is_no_column_or_section_and_old_reports_load() {
        let r = report(None);
        assert!(columns(&r).is_empty());
        let mut b = Vec::new();
        section(&r, &mut b);
        assert!(b.is_empty());
        // A report.json written before `baselines` (and the cost's baseline fields) existed.
        let mut json = serde_json::to_value(&r).unwrap();
        json.as_object_mut().unwrap().remove("baselines");
        let cost = json["cost"].as_object_mut().unwrap();
        cost.remove("baseline_env_steps");
        cost.remove("baseline_wall_s");
        let back: Report = serde_json::from_value(json).unwrap();
        assert_eq!(back, r);
    }
}
