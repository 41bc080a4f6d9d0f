//! `safe-embed export`: the designed reward as a product — `reward.json` with the weights and
//! their provenance, readable by `train --weights-from` and by the Python `DesignedReward`
//! wrapper (python/safe_embed/reward.py).

use std::collections::BTreeMap;
use std::path::Path;

use anyhow::{Context, Result};
use se_run::config::text_hash;
use serde::{Deserialize, Serialize};

use crate::model::Report;

/// Where a designed reward came from.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Provenance {
    pub tool: String,
    /// `embed` (Safety Embedding) or `approx` (Approximate Embedding).
    pub method: String,
    pub experiment: String,
    pub env: String,
    pub seeds: Vec<u64>,
    /// FNV-1a hash of the experiment config the weights came from.
    pub config_hash: String,
    pub created_unix: u64,
    pub weights_per_seed: Vec<BTreeMap<String, f64>>,
    pub margin: f64,
}

/// `reward.json`.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct DesignedReward {
    /// Objective names in priority order (highest first).
    pub order: Vec<String>,
    /// `R = Σ_j weights[j] · R_j`, on the env's raw rewards.
    pub weights: BTreeMap<String, f64>,
    pub provenance: Provenance,
}

/// The designed reward of an `embed` or `approx` experiment directory.
pub fn designed_reward(dir: &Path) -> Result<DesignedReward> {
    let path = dir.join("report.json");
    let text = std::fs::read_to_string(&path)
        .with_context(|| format!("cannot read {}", path.display()))?;
    let report: Report = serde_json::from_str(&text)
        .with_context(|| format!("{}: not a safe-embed report", path.display()))?;
    let weights = match &report.ae {
        Some(ae) => {
            let w = ae.answer.with_context(|| {
                format!("{}: the AE search found no weight to export", dir.display())
            })?;
            let order = &report.weights.order;
            BTreeMap::from([(order[0].clone(), w), (order[1].clone(), 1.0)])
        }
        None => report.weights.embedding.clone(),
    };
    Ok(DesignedReward {
        order: report.weights.order.clone(),
        weights,
        provenance: Provenance {
            tool: format!("safe-embed {}", env!("CARGO_PKG_VERSION")),
            method: report.kind.clone(),
            experiment: report.name.clone(),
            env: report.source_env.clone(),
            seeds: report.seeds.clone(),
            config_hash: text_hash(&report.config_toml),
            created_unix: report.created_unix,
            weights_per_seed: report.weights.per_seed.clone(),
            margin: report.weights.margin,
        },
    })
}
