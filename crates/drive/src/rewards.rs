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

use crate::geometry::Road;

pub const SPEED_COEF: f64 = 0.2;
pub const PROGRESS_COEF: f64 = 0.3;
pub const ARRIVAL_REWARD: f64 = 300.0;
pub const CRASH_PENALTY: f64 = -2000.0;
pub const MAX_R_C: f64 = 0.125;
pub const MAX_R_R: f64 = 0.5;
pub const MIN_SPEED_PENALTY: f64 = -0.7;
pub const MIN_SPEED_KMH: f64 = 20.0;
pub const V_MAX_KMH: f64 = 80.0;

/// Lane-centring reward `r_c ∈ [0, 0.125]` at lateral offset `t`.
pub fn lane_centring(road: &Road, t: f64) -> f64 {
    let centre = road.lane_centre(road.lane_at(t));
    MAX_R_C * (1.0 - (t - centre).abs() / (road.lane_width / 2.0)).max(0.0)
}

/// Keep-right reward `r_r ∈ [0, 0.5]` at lateral offset `t`.
pub fn keep_right(road: &Road, t: f64) -> f64 {
    let right = road.lane_centre(road.lanes - 1);
    MAX_R_R * (1.0 - (t - right).abs() / road.lane_width).max(0.0)
}

/// Minimum-speed term `r_ms ∈ [−0.7, 0]`.
pub fn min_speed(speed_kmh: f64) -> f64 {
    if speed_kmh < MIN_SPEED_KMH {
        MIN_SPEED_PENALTY * (1.0 - speed_kmh / MIN_SPEED_KMH)
    } else {
        0.0
    }
}

/// Speed reward `0.2 · v / v_max`.
pub fn speed(speed_kmh: f64) -> f64 {
    SPEED_COEF * speed_kmh / V_MAX_KMH
}

/// Progress reward for `ds` metres along the road.
pub fn progress(ds: f64) -> f64 {
    PROGRESS_COEF * ds
}

/// Arrival reward at step `t` of an episode limited to `t_max` steps.
pub fn arrival(t: usize, t_max: usize) -> f64 {
    ARRIVAL_REWARD * (1.0 - 0.9 * t as f64 / t_max as f64)
}
