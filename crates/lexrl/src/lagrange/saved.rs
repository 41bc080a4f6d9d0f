//! The multipliers as a checkpoint's `trainer.json` holds them: one flat record with a field
//! for each rule's state, the format of the checkpoints written before the rules had files of
//! their own. Keeping it lets those checkpoints resume, and keeps `trainer.json` the same
//! bytes for the same run. A rule writes its own fields ([`super::Rule::save`]) and leaves the
//! others empty.

use std::collections::VecDeque;

use serde::{Deserialize, Serialize};

use super::constraint::controller::mean_action::MeanActionPools;
use super::constraint::controller::Controller;
use super::Coefficients;

/// The multipliers' state in a checkpoint (priority order throughout).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct SavedMultipliers {
    pub beta: Vec<f64>,
    pub lambdas: Vec<f64>,
    /// The loss and return rules: each multiplier's recent signals.
    pub buffers: Vec<VecDeque<f64>>,
    /// The return rule: each multiplier's best signal so far.
    pub best: Vec<Option<f64>>,
    /// Multiplier updates so far (the `η` decay counts them).
    pub updates: u64,
    /// The frontier rule: the non-dominated episode return vectors seen so far.
    #[serde(default)]
    pub archive: Vec<Vec<f64>>,
    /// The weight floors (`m − 1` values; empty in checkpoints from before they were saved).
    #[serde(default)]
    pub floor: Vec<f64>,
    /// The constraint rule: its controller.
    #[serde(default)]
    pub controller: Option<Controller>,
    /// The constraint rule: how much longer its probe ran (`lppo.extend_drifting_probe`); left
    /// out where it did not.
    #[serde(default, skip_serializing_if = "not_extended")]
    pub probe_extension: f64,
    /// The constraint rule with `lppo.mean_action_estimate` on a continuous action space: the
    /// mean-action episodes beside its pools.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub mean_action: Option<MeanActionPools>,
    /// With `lppo.floored_from_probe`: where the probe's networks were kept (the checkpoint
    /// holds them in `probe/` until the settle), and whether the final phase started from
    /// them. Left out where not.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub probe_kept_at: Option<f64>,
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub from_probe: bool,
}

/// Whether the probe ran its scheduled length (the field is then left out of checkpoints).
fn not_extended(extension: &f64) -> bool {
    *extension == 0.0
}

impl SavedMultipliers {
    /// The record of `coefficients` after `updates` updates, every rule's fields empty.
    pub fn of(coefficients: &Coefficients, updates: u64) -> Self {
        let k = coefficients.lambdas().len();
        SavedMultipliers {
            beta: coefficients.beta().to_vec(),
            lambdas: coefficients.lambdas().to_vec(),
            buffers: vec![VecDeque::new(); k],
            best: vec![None; k],
            updates,
            archive: Vec::new(),
            floor: coefficients.saved_floor().to_vec(),
            controller: None,
            probe_extension: 0.0,
            mean_action: None,
            probe_kept_at: None,
            from_probe: false,
        }
    }
}
