//! The vehicle: a kinematic bicycle model with friction-limited lateral acceleration.
//!
//! State: position `(x, y)` of the centre of the car, heading `ψ`, speed `v ≥ 0`, steering
//! angle `δ`. Action `[steer, throttle] ∈ [−1, 1]²`; each environment step of `DT = 0.1 s` is
//! integrated in `SUBSTEPS = 5` substeps of `h = 0.02 s` (MetaDrive's physics step):
//!
//! ```text
//! δ      = steer · δ_max                                  (positive steers left; set directly,
//!                                                          as MetaDrive does)
//! a      = throttle · F_engine / m          if throttle ≥ 0 and v < v_max   (no effect above v_max)
//!        = throttle · a_brake               if throttle < 0  (no reverse: v stops at 0)
//!        − (C_rr · g + c_drag · v² / m)     rolling resistance and air drag, while moving
//! β      = atan(½ · tan δ)                  slip angle at the centre (l_r = L/2)
//! ψ̇      = v · cos β · tan δ / L,  clamped to |v · ψ̇| ≤ μ·g   (friction limit)
//! x     += v · cos(ψ + β) · h,   y += v · sin(ψ + β) · h,   ψ += ψ̇ · h,   v += a · h
//! ```
//!
//! Constants (MetaDrive's defaults where it has one): length 4.515 m, width 1.852 m, wheelbase
//! L = 2.469 m, mass 1100 kg, δ_max = 40°, v_max = 80 km/h, engine 800 N per wheel on 4 wheels,
//! μ = 0.9. MetaDrive's brake value (150 per wheel) is a Bullet impulse bound per 0.02 s
//! substep — about 7.5 kN per wheel — so its braking is limited by tyre friction, not by the
//! brake: here full braking decelerates at `a_brake = 0.8·μ·g ≈ 7.1 m/s²`.

use crate::geometry::Vec2;

/// Vehicle length (m).
pub const CAR_LENGTH: f64 = 4.515;
/// Vehicle width (m).
pub const CAR_WIDTH: f64 = 1.852;
/// Wheelbase (m).
pub const WHEELBASE: f64 = 2.469;
/// Mass (kg).
pub const MASS: f64 = 1100.0;
/// Largest steering angle (rad): 40°.
pub const MAX_STEER: f64 = 40.0 * std::f64::consts::PI / 180.0;
/// Speed above which the throttle has no effect (m/s): 80 km/h.
pub const MAX_SPEED: f64 = 80.0 / 3.6;
/// Total engine force at full throttle (N): 800 N on each of 4 wheels.
pub const ENGINE_FORCE: f64 = 4.0 * 800.0;
/// Tyre–road friction coefficient.
pub const MU: f64 = 0.9;
/// Gravity (m/s²).
pub const G: f64 = 9.81;
/// Deceleration at full braking (m/s²).
pub const BRAKE_DECEL: f64 = 0.8 * MU * G;
/// Rolling-resistance coefficient.
pub const ROLLING_RESISTANCE: f64 = 0.015;
/// Air drag `½ ρ C_d A` (kg/m).
pub const DRAG: f64 = 0.5 * 1.2 * 0.35 * 2.0;
/// Environment step (s).
pub const DT: f64 = 0.1;
/// Physics substeps per environment step.
pub const SUBSTEPS: usize = 5;

/// The car's dynamic state.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct VehicleState {
    pub x: f64,
    pub y: f64,
    /// Heading (rad, counter-clockwise from +x).
    pub heading: f64,
    /// Speed (m/s), never negative.
    pub speed: f64,
    /// Steering angle (rad), positive to the left.
    pub steering: f64,
    /// Yaw rate of the last substep (rad/s).
    pub yaw_rate: f64,
}

impl VehicleState {
    pub fn position(&self) -> Vec2 {
        Vec2::new(self.x, self.y)
    }

    pub fn speed_kmh(&self) -> f64 {
        self.speed * 3.6
    }

    /// Unit vector along the car's heading.
    pub fn forward(&self) -> Vec2 {
        Vec2::from_angle(self.heading)
    }

    /// Advances the state by one environment step under `[steer, throttle]` (each clamped to
    /// `[−1, 1]`; non-finite values count as 0).
    pub fn step(&mut self, steer: f64, throttle: f64) {
        let clean = |a: f64| {
            if a.is_finite() {
                a.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        };
        let (steer, throttle) = (clean(steer), clean(throttle));
        self.steering = steer * MAX_STEER;
        let tan_d = self.steering.tan();
        let beta0 = (0.5 * tan_d).atan();
        let cos_b0 = beta0.cos();
        let h = DT / SUBSTEPS as f64;
        for _ in 0..SUBSTEPS {
            let v = self.speed;
            let mut accel = if throttle >= 0.0 {
                if v < MAX_SPEED {
                    throttle * ENGINE_FORCE / MASS
                } else {
                    0.0
                }
            } else {
                throttle * BRAKE_DECEL
            };
            if v > 0.0 {
                accel -= ROLLING_RESISTANCE * G + DRAG * v * v / MASS;
            }
            let mut yaw_rate = v * cos_b0 * tan_d / WHEELBASE;
            let mut beta = beta0;
            let lat = v * yaw_rate.abs();
            if lat > MU * G {
                // Friction limit: the tyres cannot turn the car harder; scale the slip with it.
                let k = MU * G / lat;
                yaw_rate *= k;
                beta *= k;
            }
            let dir = self.heading + beta;
            self.x += v * dir.cos() * h;
            self.y += v * dir.sin() * h;
            self.heading += yaw_rate * h;
            self.speed = (v + accel * h).max(0.0);
            self.yaw_rate = yaw_rate;
        }
        self.heading = crate::geometry::wrap_angle(self.heading);
    }

    /// The four corners of the car's footprint.
    pub fn corners(&self) -> [Vec2; 4] {
        crate::obstacles::rect_corners(
            self.position(),
            self.forward(),
            CAR_LENGTH / 2.0,
            CAR_WIDTH / 2.0,
        )
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn full_throttle_accelerates_at_engine_force_over_mass() {
        let mut v = VehicleState::default();
        v.step(0.0, 1.0);
        // 0.1 s at ≈ 2.91 m/s² minus rolling resistance (drag is negligible at this speed).
        let expected = 0.1 * (ENGINE_FORCE / MASS - ROLLING_RESISTANCE * G);
        assert!((v.speed - expected).abs() < 0.01, "{}", v.speed);
        assert!(v.y.abs() < 1e-12 && v.x > 0.0);
    }

    #[test]
    fn full_lock_at_speed_is_friction_limited() {
        let mut v = VehicleState {
            speed: 20.0,
            ..Default::default()
        };
        v.step(1.0, 0.0);
        assert!(
            (v.speed * v.yaw_rate - MU * G).abs() < 0.2,
            "{}",
            v.speed * v.yaw_rate
        );
        assert!(v.heading > 0.0, "positive steer turns left");
    }

    #[test]
    fn braking_stops_without_reversing() {
        let mut v = VehicleState {
            speed: 5.0,
            ..Default::default()
        };
        for _ in 0..20 {
            v.step(0.0, -1.0);
        }
        assert_eq!(v.speed, 0.0);
    }
}
