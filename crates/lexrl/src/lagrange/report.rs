//! What a run reports about each higher priority's weight: the rule's threshold estimate with
//! its interval, the weight used, its floor, and whether the floor set it.

use serde::{Deserialize, Serialize};

/// What the multiplier rule says about one higher-priority objective's weight.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct ThresholdReport {
    /// Priority index (0 = highest).
    pub priority: usize,
    /// The threshold estimate `ŵ_j` (lowest priority = 1) with its interval, NaN (`null`)
    /// where the rule gives none; in JSON its three keys `estimate`, `low`, `high` stand
    /// beside the others.
    #[serde(flatten)]
    pub threshold: Estimate,
    /// The weight the rule uses now.
    pub weight: f64,
    /// The lowest weight the rule may use.
    pub floor: f64,
    /// Set by the floor, not measured ([`set_by_floor`]).
    pub floored: bool,
    /// [`super::Signal::Constraint`], once settled: the controller's own estimate (a
    /// cross-check; `None` otherwise).
    #[serde(default)]
    pub controller: Option<Estimate>,
    /// Whether the estimate is on returns discounted with PPO's `γ` from each episode's start
    /// (the constraint rule's `lppo.discounted_estimate`: the threshold of the objective the
    /// downstream PPO optimises) rather than undiscounted (`false` in summaries written
    /// before the key).
    #[serde(default)]
    pub discounted: bool,
    /// [`super::Signal::Constraint`], once settled: the rate was read off stand-ins — the
    /// policies that missed the constraint for a probe that had not found what the floor
    /// prefers, and the probe for a constrained policy that never met the constraint
    /// (`lppo.runaway_restart`). Left out of `summary.json` when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub stood_in: bool,
    /// [`super::Signal::Constraint`], once settled: the settle gave the policy fresh networks
    /// for the rest of training (a stuck policy, or one that avoided the task). Left out of
    /// `summary.json` when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub fresh_at_settle: bool,
    /// [`super::Signal::Constraint`] with `lppo.floored_from_probe`, once settled on the
    /// floor: the final phase started from the probe's networks (PPO at the floor weights).
    /// Left out of `summary.json` when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub from_probe: bool,
    /// [`super::Signal::Constraint`], once settled: the estimate is of a learner that had not
    /// converged — the hold extended for a slow learner ran out while it was still learning —
    /// so its interval reaches down to the floor (`lppo.report_unconverged`). Left out of
    /// `summary.json` when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub unconverged: bool,
    /// [`super::Signal::Constraint`], once settled: the estimate is a lower bound on the
    /// threshold — the probe had not finished learning what the floor prefers — and its
    /// interval's upper end is the hold's weight (`lppo.unfinished_probe_bound`). Left out of
    /// `summary.json` when `false`.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub lower_bound: bool,
    /// [`super::Signal::Constraint`] with `lppo.mean_action_estimate` on a continuous action
    /// space, once settled: which episodes the estimate was read off — `"mean_action"` (the
    /// envs that acted on the policy's mean) or `"sampled"` (the mean-action episodes were no
    /// valid measurement, or the sampled estimate was one they do not replace). Left out of
    /// `summary.json` elsewhere.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub measured_on: Option<super::Measurement>,
    /// With [`Self::measured_on`] `"sampled"`: why not the mean action.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub sampled_because: Option<String>,
}

impl ThresholdReport {
    /// Whether the weight was set by its floor, by today's [`set_by_floor`] (a run's stored
    /// `floored` is the answer of the code that trained it).
    pub fn set_by_floor(&self) -> bool {
        set_by_floor(self.weight, self.threshold.estimate, self.floor)
    }

    /// How the weight came about, in words: "floored", "measured", "measured, not
    /// converged" (the constraint rule's estimate of a learner still learning when its
    /// extended hold ran out), or "measured, lower bound" (its estimate off a probe that had
    /// not found what the floor prefers); with [`Self::measured_on`], ", mean action" or
    /// ", sampled" after it.
    pub fn measured_note(&self) -> String {
        let how = match (self.set_by_floor(), self.unconverged, self.lower_bound) {
            (true, _, _) => "floored",
            (false, true, _) => "measured, not converged",
            (false, false, true) => "measured, lower bound",
            (false, false, false) => "measured",
        };
        match self.measured_on {
            Some(super::Measurement::MeanAction) => format!("{how}, mean action"),
            Some(super::Measurement::Sampled) => format!("{how}, sampled"),
            None => how.to_string(),
        }
    }
}

/// The smallest weight a multiplier rule uses: a floor of 0 (`lppo.floor = [0.0]`) means this.
pub const MIN_WEIGHT: f64 = 1e-6;

/// Whether a weight was set by its floor rather than measured: it sits on the floor (within
/// 1 %: a rule's final average may sit a hair above it; a floor of 0 is [`MIN_WEIGHT`]), or the
/// rule's own threshold estimate is at or below the floor — then the floor is the rule's
/// target, and whatever the weight still carries above it (a multiplier relaxing towards the
/// floor) is not a measurement.
pub fn set_by_floor(weight: f64, estimate: f64, floor: f64) -> bool {
    weight <= floor.max(MIN_WEIGHT) * 1.01 || estimate <= floor
}

/// A threshold estimate with its interval, in weight units (lowest priority = 1); NaN
/// (`null` in JSON) where there is none.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct Estimate {
    #[serde(with = "nullable")]
    pub estimate: f64,
    #[serde(with = "nullable")]
    pub low: f64,
    #[serde(with = "nullable")]
    pub high: f64,
}

impl Estimate {
    /// An estimate without interval.
    pub fn point(estimate: f64) -> Self {
        Estimate {
            estimate,
            low: f64::NAN,
            high: f64::NAN,
        }
    }
}

/// `f64` fields that may be NaN, written as `null` (JSON has no NaN) and read back as NaN.
pub(crate) mod nullable {
    use serde::{Deserialize, Deserializer, Serializer};

    pub fn serialize<S: Serializer>(v: &f64, s: S) -> Result<S::Ok, S::Error> {
        if v.is_finite() {
            s.serialize_f64(*v)
        } else {
            s.serialize_none()
        }
    }

    pub fn deserialize<'de, D: Deserializer<'de>>(d: D) -> Result<f64, D::Error> {
        Ok(Option::<f64>::deserialize(d)?.unwrap_or(f64::NAN))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_weight_is_floored_when_it_or_its_estimate_sits_on_the_floor() {
        // On the floor (within 1 %), whatever the estimate.
        assert!(set_by_floor(2.01, 5.0, 2.0));
        // Above the floor, but the rule's estimate says the floor suffices (drive:turns'
        // frontier runs: ŵ ≈ 0.6, weight 2.2 while relaxing to the floor 2).
        assert!(set_by_floor(2.19, 0.61, 2.0));
        // Above the floor because the estimate is: measured.
        assert!(!set_by_floor(12.19, 8.03, 2.0));
        // No estimate (NaN) and above the floor: not set by it.
        assert!(!set_by_floor(3.0, f64::NAN, 2.0));
        // A floor of 0 is the smallest weight the rules use: a weight there with no estimate
        // (the probe was no less safe: no trade-off seen) was set by the floor.
        assert!(set_by_floor(MIN_WEIGHT, f64::NAN, 0.0));
        assert!(!set_by_floor(0.05, f64::NAN, 0.0));
    }
}
