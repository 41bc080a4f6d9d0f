//! The paper's two reward functions (§5.1), term by term.
//!
//! Task `R_p` per step: `r_speed + r_progress`, plus `r_arrival` on reaching the goal.
//! * `r_speed = 0.2 · v / v_max`, `v_max = 80 km/h`;
//! * `r_progress = 0.3 · Δs`, the metres travelled along the road since the last step (the
//!   reduction of the distance to the next checkpoint measured along the route);
//! * `r_arrival = 300 · (1 − 0.9 · t / T_max)` at step `t` (1-based) when the goal is reached.
//!
//! Safety `R_s` per step: `r_c + r_r + r_ms` (the "paper" form), or in the "penalty" form
//! `(r_c − 0.125) + (r_r − 0.5) + r_ms`, every term ≤ 0:
//! * `r_c = 0.125 · max(0, 1 − |t − t_lane| / (w/2))`: lane centring, `t_lane` the centre of the
//!   lane the car is in, `w` the lane width;
//! * `r_r = 0.5 · max(0, 1 − |t − t_right| / w)`: keeping right, `t_right` the centre of the
//!   rightmost lane (0.5 there, 0 one lane width or more away);
//! * `r_ms = −0.7 · (1 − v / 20 km/h)` below 20 km/h, else 0.
//!
//! A crash or leaving the road ends the episode; that step's safety reward is exactly
//! `r_penalty = −2000` (no soft terms). In the 3-objective form `hard` gets `r_penalty` and
//! `soft` the soft terms, so `hard + soft` is the 2-objective `safety`.
//!
//! The constants ([`PAPER`]) are written once, in `scenarios/paper-rewards.toml`, embedded in
//! the binary; the MetaDrive adapter (`python/safe_embed/metadrive.py`) reads the same file and
//! computes the same terms in both forms (`crates/drive/tests/metadrive_rewards.rs` checks it).

use std::sync::LazyLock;

use serde::{Deserialize, Serialize};

use crate::geometry::Road;

/// `scenarios/paper-rewards.toml`, the one place the paper's reward constants are written.
pub const PAPER_FILE: &str = include_str!("../../../scenarios/paper-rewards.toml");

/// The paper's reward constants (the keys of [`PAPER_FILE`]).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RewardConstants {
    pub speed_coef: f64,
    pub v_max_kmh: f64,
    pub progress_coef: f64,
    pub arrival_reward: f64,
    pub arrival_decay: f64,
    pub max_r_c: f64,
    pub max_r_r: f64,
    pub min_speed_penalty: f64,
    pub min_speed_kmh: f64,
    pub crash_penalty: f64,
}

/// The paper's constants, read from [`PAPER_FILE`] on first use.
pub static PAPER: LazyLock<RewardConstants> = LazyLock::new(|| {
    toml::from_str(PAPER_FILE).expect("scenarios/paper-rewards.toml is valid (tested)")
});

/// Which form the soft safety terms take.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum SoftTerms {
    /// `r_c + r_r + r_ms` as in the paper (up to +0.625 per step).
    #[default]
    Paper,
    /// `(r_c − 0.125) + (r_r − 0.5) + r_ms`: every term ≤ 0, so lingering earns nothing.
    Penalty,
}

impl std::str::FromStr for SoftTerms {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        match s {
            "paper" => Ok(SoftTerms::Paper),
            "penalty" => Ok(SoftTerms::Penalty),
            _ => Err(format!(
                "soft_terms `{s}`: expected \"paper\" or \"penalty\""
            )),
        }
    }
}

/// The soft-safety reward of a step that did not crash, from its paper-form terms.
pub fn soft(form: SoftTerms, r_c: f64, r_r: f64, r_ms: f64) -> f64 {
    match form {
        SoftTerms::Paper => r_c + r_r + r_ms,
        SoftTerms::Penalty => (r_c - PAPER.max_r_c) + (r_r - PAPER.max_r_r) + r_ms,
    }
}

/// Lane-centring reward `r_c ∈ [0, 0.125]` at lateral offset `t`.
pub fn lane_centring(road: &Road, t: f64) -> f64 {
    let centre = road.lane_centre(road.lane_at(t));
    PAPER.max_r_c * (1.0 - (t - centre).abs() / (road.lane_width / 2.0)).max(0.0)
}

/// Keep-right reward `r_r ∈ [0, 0.5]` at lateral offset `t`.
pub fn keep_right(road: &Road, t: f64) -> f64 {
    let right = road.lane_centre(road.lanes - 1);
    PAPER.max_r_r * (1.0 - (t - right).abs() / road.lane_width).max(0.0)
}

/// Minimum-speed term `r_ms ∈ [−0.7, 0]`.
pub fn min_speed(speed_kmh: f64) -> f64 {
    let p = &*PAPER;
    if speed_kmh < p.min_speed_kmh {
        p.min_speed_penalty * (1.0 - speed_kmh / p.min_speed_kmh)
    } else {
        0.0
    }
}

/// Speed reward `0.2 · v / v_max`.
pub fn speed(speed_kmh: f64) -> f64 {
    PAPER.speed_coef * speed_kmh / PAPER.v_max_kmh
}

/// Progress reward for `ds` metres along the road.
pub fn progress(ds: f64) -> f64 {
    PAPER.progress_coef * ds
}

/// Arrival reward at step `t` of an episode limited to `t_max` steps.
pub fn arrival(t: usize, t_max: usize) -> f64 {
    PAPER.arrival_reward * (1.0 - PAPER.arrival_decay * t as f64 / t_max as f64)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_file_holds_the_papers_constants() {
        let p = *PAPER;
        assert_eq!(
            (p.speed_coef, p.v_max_kmh, p.progress_coef),
            (0.2, 80.0, 0.3)
        );
        assert_eq!((p.arrival_reward, p.arrival_decay), (300.0, 0.9));
        assert_eq!((p.max_r_c, p.max_r_r), (0.125, 0.5));
        assert_eq!((p.min_speed_penalty, p.min_speed_kmh), (-0.7, 20.0));
        assert_eq!(p.crash_penalty, -2000.0);
    }

    #[test]
    fn the_penalty_form_shifts_the_positive_terms_by_their_maxima() {
        assert_eq!(
            soft(SoftTerms::Paper, 0.125, 0.5, -0.35),
            0.125 + 0.5 - 0.35
        );
        assert_eq!(soft(SoftTerms::Penalty, 0.125, 0.5, -0.35), -0.35);
        assert_eq!(soft(SoftTerms::Penalty, 0.0, 0.0, 0.0), -0.625);
    }
}
