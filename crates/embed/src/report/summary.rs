//! The few lines `safe-embed embed` and `approx` print when an experiment finishes: the
//! weights (or AE's probes), the policies' crash-free rate, goal rate and speed on every env,
//! the cost, and where the full report is.

use std::collections::BTreeMap;
use std::fmt;
use std::path::Path;

use crate::model::{PolicyReport, Report};

/// A [`Report`] and its experiment directory, shown as text by its `Display`.
pub struct Summary<'a> {
    report: &'a Report,
    dir: &'a Path,
}

impl<'a> Summary<'a> {
    pub fn new(report: &'a Report, dir: &'a Path) -> Self {
        Summary { report, dir }
    }
}

impl fmt::Display for Summary<'_> {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let report = self.report;
        let w = &report.weights;
        writeln!(f, "experiment directory: {}", self.dir.display())?;
        if let Some(ae) = &report.ae {
            for p in &ae.probes {
                writeln!(
                    f,
                    "  probe {}: w = {:.4}  {}  ({})",
                    p.index,
                    p.weight,
                    if p.passed { "pass" } else { "fail" },
                    p.detail
                )?;
            }
            match ae.answer {
                Some(a) => writeln!(f, "AE weight: {}={a:.4},{}=1", w.order[0], w.order[1])?,
                None => writeln!(f, "AE found no equivalent weight")?,
            }
        } else {
            let weights = |m: &BTreeMap<String, f64>| {
                w.order
                    .iter()
                    .map(|o| format!("{o}={:.3}", m.get(o).copied().unwrap_or(f64::NAN)))
                    .collect::<Vec<_>>()
                    .join(",")
            };
            for (k, per) in w.per_seed.iter().enumerate() {
                let seed = report.seeds.get(k).copied().unwrap_or(0);
                writeln!(f, "  seed {seed}: {}", weights(per))?;
            }
            writeln!(f, "embedding weights: {}", weights(&w.embedding))?;
        }
        let p = &report.policies;
        policy_line(f, "π_r (LPPO)", &p.reference)?;
        policy_line(f, "π_s (PPO)", &p.scalarised)?;
        if let Some(g) = &p.generalised {
            policy_line(f, "π_g (PPO)", g)?;
        }
        if let Some(t) = &report.transfer {
            writeln!(f, "transfer ({} episodes per seed):", t.episodes)?;
            policy_line(f, "π_r (LPPO)", &t.policies.reference)?;
            policy_line(f, "π_s (PPO)", &t.policies.scalarised)?;
            if let Some(g) = &t.policies.generalised {
                policy_line(f, "π_g (PPO)", g)?;
            }
            if let Some(ft) = &t.finetune {
                writeln!(f, "fine-tuned ({} env steps per seed):", ft.steps)?;
                policy_line(f, "π_s (PPO)", &ft.scalarised)?;
                if let Some(g) = &ft.generalised {
                    policy_line(f, "π_g (PPO)", g)?;
                }
            }
        }
        let c = &report.cost;
        writeln!(
            f,
            "cost: embedding {} env steps / {:.0} s; verification {} env steps / {:.0} s",
            c.embedding_env_steps,
            c.embedding_wall_s,
            c.verification_env_steps,
            c.verification_wall_s
        )?;
        if report.transfer.is_some() {
            for s in &c.simulators {
                writeln!(
                    f,
                    "  {}: training {} env steps / {:.0} s; evaluation {} env steps / {:.0} s",
                    s.simulator,
                    s.training_env_steps,
                    s.training_wall_s,
                    s.evaluation_env_steps,
                    s.evaluation_wall_s
                )?;
            }
        }
        writeln!(f, "report: {}", self.dir.join("report.html").display())
    }
}

/// One policy's line (nothing for a policy no seed has): its env, crash-free rate, goal rate
/// and speed.
fn policy_line(f: &mut fmt::Formatter<'_>, name: &str, p: &PolicyReport) -> fmt::Result {
    if p.per_seed.is_empty() {
        return Ok(());
    }
    let mean = |k: &str| {
        p.metrics
            .get(k)
            .and_then(|s| s.mean)
            .map_or("—".to_string(), |v| format!("{v:.3}"))
    };
    writeln!(
        f,
        "  {name:<12} {:<18} crash-free {}  goal {}  speed {} km/h",
        p.env,
        mean("crash_free"),
        mean("goal_reached"),
        mean("speed_kmh")
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::model::{MeanStd, SeedEval};

    #[test]
    fn shows_the_weights_and_only_the_policies_that_were_evaluated() {
        let mut report = Report {
            seeds: vec![4],
            ..Report::default()
        };
        report.weights.order = vec!["safety".into(), "task".into()];
        let weights: BTreeMap<String, f64> = [("safety".into(), 5.7), ("task".into(), 1.0)].into();
        report.weights.per_seed = vec![weights.clone()];
        report.weights.embedding = weights;
        let reference = &mut report.policies.reference;
        reference.env = "drive:turns".into();
        reference.per_seed = vec![SeedEval::default()];
        let half = MeanStd {
            mean: Some(0.5),
            std: Some(0.0),
        };
        reference.metrics = [("crash_free".to_string(), half)].into();
        let text = Summary::new(&report, Path::new("runs/x")).to_string();
        let lines: Vec<&str> = text.lines().collect();
        assert_eq!(lines[0], "experiment directory: runs/x");
        assert_eq!(lines[1], "  seed 4: safety=5.700,task=1.000");
        assert_eq!(lines[2], "embedding weights: safety=5.700,task=1.000");
        assert_eq!(
            lines[3],
            "  π_r (LPPO)   drive:turns        crash-free 0.500  goal —  speed — km/h"
        );
        // π_s has no seeds: no line for it.
        assert!(
            lines[4].starts_with("cost: embedding 0 env steps"),
            "{text}"
        );
        assert_eq!(lines[5], "report: runs/x/report.html");
        assert_eq!(lines.len(), 6);
    }
}
