//! Step 2 of Safety Embedding: the weights each seed's LPPO run settled on, averaged over
//! seeds into the embedding (× `1 + margin` on all but the lowest priority), as the report
//! shows them and as the scalarised stages train on them.

use std::collections::BTreeMap;

use anyhow::{Context, Result};
use se_run::Weights;

use crate::model::WeightsReport;
use crate::schedule::{Job, Schedule, Task, TaskId};
use crate::stage::StageRun;

/// The embedding weights, named, and the env's objectives (the order a run config takes them
/// in).
pub struct Embedding {
    pub weights: BTreeMap<String, f64>,
    pub objectives: Vec<String>,
}

impl Embedding {
    /// The weights as a run config takes them.
    pub fn in_order(&self) -> Weights {
        Weights::from_map(&self.weights, &self.objectives)
    }
}

/// Plans the embedding: the weights, once every LPPO run (`reference`) finished.
pub fn plan_embedding(
    plan: &mut Schedule<'_>,
    reference: &[Task<StageRun>],
    margin: f64,
) -> Task<Embedding> {
    let ids: Vec<TaskId> = reference.iter().map(|t| t.id()).collect();
    let reference = reference.to_vec();
    plan.add(&ids, move |done| {
        let runs: Vec<&StageRun> = reference.iter().map(|t| done.get(*t)).collect();
        Ok(Job::done(Embedding {
            weights: weights_report(&runs, margin)?.embedding,
            objectives: runs[0].summary.objectives.clone(),
        }))
    })
}

/// The weights report of the LPPO runs: per seed, their mean, std and coefficient of
/// variation, and the embedding with `margin` applied.
pub(crate) fn weights_report(runs: &[&StageRun], margin: f64) -> Result<WeightsReport> {
    let order = runs[0].summary.order.clone();
    let per_seed: Vec<BTreeMap<String, f64>> = runs
        .iter()
        .map(|r| {
            r.summary
                .weights
                .clone()
                .with_context(|| format!("{}: summary has no weights", r.dir.display()))
        })
        .collect::<Result<_>>()?;
    let mut mean = BTreeMap::new();
    let mut std = BTreeMap::new();
    let mut cv = BTreeMap::new();
    let mut embedding = BTreeMap::new();
    let lowest = order.last().cloned().unwrap_or_default();
    for o in &order {
        let v: Vec<f64> = per_seed.iter().map(|w| w[o]).collect();
        let m = v.iter().sum::<f64>() / v.len() as f64;
        let s = (v.iter().map(|x| (x - m).powi(2)).sum::<f64>() / v.len() as f64).sqrt();
        mean.insert(o.clone(), m);
        std.insert(o.clone(), s);
        if *o != lowest {
            cv.insert(o.clone(), if m != 0.0 { s / m } else { f64::NAN });
            embedding.insert(o.clone(), m * (1.0 + margin));
        } else {
            embedding.insert(o.clone(), m);
        }
    }
    Ok(WeightsReport {
        order,
        per_seed,
        mean,
        std,
        cv,
        margin,
        embedding,
        floor: runs[0].summary.weight_floor.clone().unwrap_or_default(),
        threshold_estimates: runs
            .iter()
            .map(|r| r.summary.threshold_estimates.clone().unwrap_or_default())
            .collect(),
        thresholds: runs
            .iter()
            .map(|r| r.summary.thresholds.clone().unwrap_or_default())
            .collect(),
    })
}
