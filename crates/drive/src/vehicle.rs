//! The vehicle: a kinematic bicycle model calibrated to MetaDrive 0.4.3's default car.
//!
//! State: position `(x, y)` of the centre of the car, heading `ψ`, speed `v ≥ 0`, steering
//! angle `δ`, yaw rate `ψ̇`. Action `[steer, throttle] ∈ [−1, 1]²`; each environment step of
//! `DT = 0.1 s` is integrated in `SUBSTEPS = 5` substeps of `h = 0.02 s` (MetaDrive's physics
//! step):
//!
//! ```text
//! δ      = steer · δ_max                      (positive steers left; set directly, as MetaDrive does)
//! a      = throttle · A                       if throttle > 0 and v ≤ v_max
//!        = −a_coast                           if throttle = 0, or throttle > 0 above v_max
//!        = −a_brake(−throttle)                if throttle < 0  (no reverse: v stops at 0)
//! δ'     = the previous step's δ for the first d = 2 substeps, then δ   (the car turns in late)
//! ψ̇*     = g · v · cos β(δ') · tan δ' / (L · (1 + K v²)),  clamped to |v · ψ̇*| ≤ a_lat
//! ψ̇     += (ψ̇* − ψ̇) · (1 − e^(−h/τ))        the yaw rate follows with time constant τ
//! δ_eff  = the steering whose steady yaw rate is the current ψ̇   (δ' while standing)
//! β      = atan(½ · tan δ_eff)                slip angle at the centre (l_r = L/2): the body
//!                                             slips as the car turns, not as the wheels turn
//! x     += v · cos(ψ + β) · h,   y += v · sin(ψ + β) · h,   ψ += ψ̇ · h,   v += (a − a_scrub) · h
//! ```
//!
//! The delay `d` and the lag `τ` reproduce MetaDrive's turn-in: after a step of steering the
//! heading has moved by 23 % of its steady rate in the first step and 78 % in the second, so a
//! steering that flips every step turns the car with the *previous* step's sign.
//!
//! **Tyre scrub.** A steering angle the car's rotation has not caught up with makes the front
//! tyres slide sideways, and a sliding tyre both brakes the car and loses grip for the engine.
//! MetaDrive's Bullet vehicle does this; without it a policy whose steering flips from side to
//! side every step keeps 80 km/h natively but only ~30 km/h in MetaDrive. The front slip angle
//! is `α = δ − δ_eff`, where `δ_eff` is the steering whose steady yaw rate is the current `ψ̇`;
//! the tyres ask for a lateral force (per unit mass) `F = C_s · v · |sin α|`, and deliver at most
//! the front grip `μ_f`:
//!
//! ```text
//! a_scrub = sign(α) · min(F, μ_f) · sin δ                 the delivered force's component against the motion
//!         + s_f · (1 − μ_f / F) · throttle · A            if F > μ_f and throttle > 0 (the sliding
//!                                                         front wheels' share s_f of the engine is lost)
//! ```
//!
//! `τ`, `C_s`, `μ_f` and `s_f` are fitted together to MetaDrive's speed, heading and position
//! under zigzag and random steering (±0.1…1, held 1 or 3 steps, at 30 and 60 km/h, throttle 0,
//! ½ and 1) and steady steering: RMS errors over the 4 s protocols of 0.56 km/h, 0.041 rad and
//! 0.67 m, against 15.9 km/h and 7.3 m without the scrub. Replaying a noisy trained policy's
//! actions (steering changing by 0.63 per step on average; `examples/parity`), the yaw-rate
//! entry of the observation, the per-step heading change, differs from MetaDrive's by 0.12 on
//! average, against 0.18 without the delay and the refit.
//!
//! MetaDrive's car is a Bullet ray-cast vehicle (here its static default: 800 N engine force and
//! brake 150 per wheel, 1100 kg). Its engine force has no drag or rolling resistance against
//! it, so the acceleration is proportional to the throttle at any speed (`A = 4·800 N / 1100 kg`);
//! at throttle 0 (and above `v_max`, where it cuts the engine) its brake value 2 becomes a
//! rolling-friction bound that slows the car by `a_coast`; braking grows linearly with the
//! brake and saturates near the tyres' limit ([`BRAKE_TABLE`]). The constants come from
//! `scripts/calibrate_dynamics.py`, which records MetaDrive's responses (throttle, coasting,
//! braking at 30 and 60 km/h, steering at 15–50 km/h, in `scripts/data/`) and fits them; the
//! geometry is MetaDrive's: length 4.515 m, width 1.852 m, wheelbase L = 2.469 m, δ_max = 40°,
//! v_max = 80 km/h.
//!
//! The yaw and scrub constants are also gathered in [`VehicleParams`]: [`VehicleState::step`]
//! drives the fitted car ([`VehicleParams::METADRIVE`]), [`VehicleState::step_with`] any other
//! (a training world with a randomised car, [`crate::randomisation`]).

use crate::geometry::Vec2;

/// Vehicle length (m).
pub const CAR_LENGTH: f64 = 4.515;
/// Vehicle width (m).
pub const CAR_WIDTH: f64 = 1.852;
/// Wheelbase (m).
pub const WHEELBASE: f64 = 2.469;
/// Largest steering angle (rad): 40°.
pub const MAX_STEER: f64 = 40.0 * std::f64::consts::PI / 180.0;
/// Speed above which the engine is cut (m/s): 80 km/h.
pub const MAX_SPEED: f64 = 80.0 / 3.6;
/// Acceleration per unit throttle (m/s²).
pub const ACCEL_PER_THROTTLE: f64 = 2.9091;
/// Deceleration at throttle 0 while moving (m/s²).
pub const COAST_DECEL: f64 = 0.3636;
/// Deceleration (m/s²) at brake levels `−throttle`, linear in between (and 0 at 0).
pub const BRAKE_TABLE: [(f64, f64); 9] = [
    (0.0, 0.0),
    (0.02, 0.546),
    (0.05, 1.364),
    (0.10, 2.727),
    (0.20, 5.455),
    (0.35, 8.780),
    (0.50, 10.215),
    (0.75, 12.526),
    (1.00, 14.944),
];
/// Steady yaw rate over the kinematic one at low speed.
pub const YAW_GAIN: f64 = 0.9857;
/// Understeer coefficient `K` (s²/m²).
pub const UNDERSTEER: f64 = 0.000119;
/// Largest lateral acceleration `v · ψ̇` (m/s²).
pub const LATERAL_LIMIT: f64 = 8.564;
/// Substeps (of 0.02 s) before the yaw dynamics see a new steering angle: MetaDrive's car
/// turns in late, so a steering that flips every step turns it in step with the previous one.
pub const STEER_DELAY_SUBSTEPS: usize = 2;
/// Time constant of the yaw rate's response to steering (s).
pub const YAW_RESPONSE_S: f64 = 0.1557;
/// Front lateral-force demand per unit of slip speed `v · |sin α|` (1/s) — the scrub model.
pub const SCRUB_STIFFNESS: f64 = 7.067;
/// Largest lateral force (per unit mass, m/s²) the front tyres deliver.
pub const FRONT_GRIP: f64 = 5.000;
/// Share of the engine force on the front wheels, lost while they slide.
pub const FRONT_DRIVE_SHARE: f64 = 0.516;
/// Environment step (s).
pub const DT: f64 = 0.1;
/// Physics substeps per environment step.
pub const SUBSTEPS: usize = 5;

/// The constants of the yaw and scrub model that a randomised training world varies
/// (`DriveConfig::vehicle_randomisation`); [`VehicleParams::METADRIVE`] holds the fitted ones.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VehicleParams {
    /// Time constant of the yaw rate's response to steering (s).
    pub yaw_response_s: f64,
    /// Substeps before the yaw dynamics see a new steering angle.
    pub steer_delay_substeps: usize,
    /// Steady yaw rate over the kinematic one at low speed.
    pub yaw_gain: f64,
    /// Largest lateral acceleration `v · ψ̇` (m/s²).
    pub lateral_limit: f64,
    /// Front lateral-force demand per unit of slip speed (1/s).
    pub scrub_stiffness: f64,
    /// Largest lateral force (per unit mass, m/s²) the front tyres deliver.
    pub front_grip: f64,
}

impl VehicleParams {
    /// The constants fitted to MetaDrive 0.4.3 (the module doc).
    pub const METADRIVE: VehicleParams = VehicleParams {
        yaw_response_s: YAW_RESPONSE_S,
        steer_delay_substeps: STEER_DELAY_SUBSTEPS,
        yaw_gain: YAW_GAIN,
        lateral_limit: LATERAL_LIMIT,
        scrub_stiffness: SCRUB_STIFFNESS,
        front_grip: FRONT_GRIP,
    };
}

impl Default for VehicleParams {
    fn default() -> Self {
        VehicleParams::METADRIVE
    }
}

/// Braking deceleration (m/s²) at brake level `b ∈ [0, 1]`, from [`BRAKE_TABLE`].
pub fn brake_decel(b: f64) -> f64 {
    let b = b.clamp(0.0, 1.0);
    for w in BRAKE_TABLE.windows(2) {
        let ((b0, d0), (b1, d1)) = (w[0], w[1]);
        if b <= b1 {
            return d0 + (d1 - d0) * (b - b0) / (b1 - b0);
        }
    }
    BRAKE_TABLE[BRAKE_TABLE.len() - 1].1
}

/// Below this speed (m/s) the car counts as standing: no scrub, and the body slip follows the
/// steering.
const MOVING_SPEED: f64 = 0.5;

/// `tan δ_eff`: the tangent of the steering angle whose steady yaw rate is `yaw_rate` at speed
/// `v`. The steady yaw rate is `ψ̇ = g · v · t / (L · (1 + K v²) · √(1 + t²/4))` with `t = tan δ`,
/// so `t = k / √(1 − k²/4)` for `k = ψ̇ · L · (1 + K v²) / (g · v)`.
fn effective_steer_tan(p: &VehicleParams, v: f64, yaw_rate: f64) -> f64 {
    let k = (yaw_rate * WHEELBASE * (1.0 + UNDERSTEER * v * v) / (p.yaw_gain * v)).clamp(-1.9, 1.9);
    k / (1.0 - 0.25 * k * k).sqrt()
}

/// The tyre scrub's deceleration `a_scrub` (m/s², see the module doc) at speed `v`, steering
/// angle `δ` (given as its sine and cosine) and `tan δ_eff`.
fn front_scrub(
    p: &VehicleParams,
    v: f64,
    sin_d: f64,
    cos_d: f64,
    tan_eff: f64,
    throttle: f64,
) -> f64 {
    let norm = (1.0 + tan_eff * tan_eff).sqrt();
    let sin_alpha = sin_d / norm - cos_d * tan_eff / norm; // sin(δ − δ_eff)
    let demand = p.scrub_stiffness * v * sin_alpha.abs();
    let force = demand.min(p.front_grip).copysign(sin_alpha);
    let mut scrub = force * sin_d;
    if demand > p.front_grip && throttle > 0.0 {
        scrub += FRONT_DRIVE_SHARE * (1.0 - p.front_grip / demand) * throttle * ACCEL_PER_THROTTLE;
    }
    scrub
}

/// The car's dynamic state.
#[derive(Clone, Copy, Debug, Default, PartialEq, serde::Serialize, serde::Deserialize)]
pub struct VehicleState {
    pub x: f64,
    pub y: f64,
    /// Heading (rad, counter-clockwise from +x).
    pub heading: f64,
    /// Speed (m/s), never negative.
    pub speed: f64,
    /// Steering angle (rad), positive to the left.
    pub steering: f64,
    /// Yaw rate (rad/s): it follows the steering with time constant [`YAW_RESPONSE_S`].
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
    /// `[−1, 1]`; non-finite values count as 0), with the car fitted to MetaDrive.
    pub fn step(&mut self, steer: f64, throttle: f64) {
        self.step_with(&VehicleParams::METADRIVE, steer, throttle);
    }

    /// [`VehicleState::step`] for a car with other yaw and scrub constants.
    pub fn step_with(&mut self, p: &VehicleParams, steer: f64, throttle: f64) {
        let clean = |a: f64| {
            if a.is_finite() {
                a.clamp(-1.0, 1.0)
            } else {
                0.0
            }
        };
        let (steer, throttle) = (clean(steer), clean(throttle));
        let previous = self.steering;
        self.steering = steer * MAX_STEER;
        let (sin_d, cos_d) = self.steering.sin_cos();
        // What the yaw dynamics see: tan δ and cos β₀ of the previous step's steering for the
        // first STEER_DELAY_SUBSTEPS substeps, then of this step's.
        let yaw_input = |d: f64| {
            let t = d.tan();
            (t, (0.5 * t).atan().cos())
        };
        let (delayed, current) = (yaw_input(previous), yaw_input(self.steering));
        let h = DT / SUBSTEPS as f64;
        let follow = 1.0 - (-h / p.yaw_response_s).exp();
        let brake = if throttle < 0.0 {
            brake_decel(-throttle)
        } else {
            0.0
        };
        for i in 0..SUBSTEPS {
            let (tan_d, cos_b0) = if i < p.steer_delay_substeps {
                delayed
            } else {
                current
            };
            let v = self.speed;
            let accel = if throttle > 0.0 && v <= MAX_SPEED {
                throttle * ACCEL_PER_THROTTLE
            } else if throttle >= 0.0 {
                if v > 0.0 {
                    -COAST_DECEL
                } else {
                    0.0
                }
            } else {
                -brake
            };
            // The body slips as the car turns, not as the wheels turn: β from δ_eff.
            let (tan_eff, scrub) = if v >= MOVING_SPEED {
                let tan_eff = effective_steer_tan(p, v, self.yaw_rate);
                (tan_eff, front_scrub(p, v, sin_d, cos_d, tan_eff, throttle))
            } else {
                (tan_d, 0.0)
            };
            let mut target =
                p.yaw_gain * v * cos_b0 * tan_d / (WHEELBASE * (1.0 + UNDERSTEER * v * v));
            let lat = v * target.abs();
            if lat > p.lateral_limit {
                // Friction limit: the tyres cannot turn the car harder.
                target *= p.lateral_limit / lat;
            }
            self.yaw_rate += (target - self.yaw_rate) * follow;
            let dir = self.heading + (0.5 * tan_eff).atan();
            self.x += v * dir.cos() * h;
            self.y += v * dir.sin() * h;
            self.heading += self.yaw_rate * h;
            self.speed = (v + (accel - scrub) * h).max(0.0);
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
    fn acceleration_is_proportional_to_throttle_at_any_speed() {
        for (v0, a) in [(0.0, 1.0), (10.0, 0.3), (20.0, 0.05)] {
            let mut v = VehicleState {
                speed: v0,
                ..Default::default()
            };
            v.step(0.0, a);
            let expected = v0 + 0.1 * a * ACCEL_PER_THROTTLE;
            assert!((v.speed - expected).abs() < 1e-9, "{v0} {a}: {}", v.speed);
        }
    }

    #[test]
    fn coasting_and_braking_decelerate_as_calibrated() {
        let mut v = VehicleState {
            speed: 15.0,
            ..Default::default()
        };
        v.step(0.0, 0.0);
        assert!((v.speed - (15.0 - 0.1 * COAST_DECEL)).abs() < 1e-9);
        let mut v = VehicleState {
            speed: 15.0,
            ..Default::default()
        };
        v.step(0.0, -0.5);
        assert!((v.speed - (15.0 - 0.1 * 10.215)).abs() < 1e-9);
        assert!((brake_decel(0.15) - (2.727 + 5.455) / 2.0).abs() < 1e-9);
        assert_eq!(brake_decel(0.0), 0.0);
    }

    #[test]
    fn full_lock_at_speed_is_friction_limited() {
        let mut v = VehicleState {
            speed: 20.0,
            ..Default::default()
        };
        let mut largest: f64 = 0.0;
        for _ in 0..10 {
            v.step(1.0, 0.0);
            largest = largest.max(v.speed * v.yaw_rate);
        }
        // The tyres' limit caps the lateral acceleration, and a full lock reaches it.
        assert!(largest <= LATERAL_LIMIT + 1e-9, "{largest}");
        assert!(
            v.speed * v.yaw_rate > 0.9 * LATERAL_LIMIT,
            "{}",
            v.speed * v.yaw_rate
        );
        assert!(v.heading > 0.0, "positive steer turns left");
    }

    #[test]
    fn the_car_turns_in_late_as_metadrive_does() {
        // MetaDrive 0.4.3 (scripts/data, steer-0.1-30): steering 0.1 from a straight at
        // 30.4 km/h moves the heading by 23 % of its steady per-step change in the first step
        // and by 78 % in the second. The joint fit (delay + lag, the value that matters on a
        // noisy policy's steering) turns in slower still, 13 % and 52 %; without the delay the
        // first step was 36 %.
        let mut v = VehicleState {
            speed: 30.4 / 3.6,
            ..Default::default()
        };
        let mut turns = Vec::new();
        for _ in 0..15 {
            let before = v.heading;
            v.step(0.1, 0.05);
            turns.push(v.heading - before);
        }
        let steady = turns[14];
        let (first, second) = (turns[0] / steady, turns[1] / steady);
        assert!((0.1..0.3).contains(&first), "{first}");
        assert!((0.45..0.9).contains(&second), "{second}");
    }

    #[test]
    fn a_steering_that_flips_every_step_turns_the_car_with_the_previous_sign() {
        // MetaDrive (zigzag-1-1-60-1): from the third step on, the heading moves the way the
        // previous step steered.
        let mut v = VehicleState {
            speed: 60.0 / 3.6,
            ..Default::default()
        };
        for i in 0..12 {
            let steer = if i % 2 == 0 { 1.0 } else { -1.0 };
            let before = v.heading;
            v.step(steer, 1.0);
            if i >= 2 {
                assert!((v.heading - before) * -steer > 0.0, "step {}", i + 1);
            }
        }
    }

    #[test]
    fn steering_that_flips_every_step_scrubs_speed_off_as_metadrive_does() {
        // MetaDrive 0.4.3 (scripts/data, protocol zigzag-1-1-60-0): full lock left and right in
        // turn, coasting from 60.7 km/h, is at 7.4 km/h after 40 steps; straight coasting loses
        // only 5.2 km/h in the same time.
        let start = VehicleState {
            speed: 60.7 / 3.6,
            ..Default::default()
        };
        let (mut zigzag, mut straight) = (start, start);
        for i in 0..40 {
            zigzag.step(if i % 2 == 0 { 1.0 } else { -1.0 }, 0.0);
            straight.step(0.0, 0.0);
        }
        assert!(
            (zigzag.speed_kmh() - 7.4).abs() < 3.0,
            "{}",
            zigzag.speed_kmh()
        );
        assert!(
            (straight.speed_kmh() - 55.5).abs() < 0.1,
            "{}",
            straight.speed_kmh()
        );
    }

    #[test]
    fn a_steady_gentle_turn_does_not_scrub() {
        // Once the yaw rate has caught up with the steering, the tyres roll: speed is the
        // throttle's alone (MetaDrive, steer-0.03-30: 30.4 → 31.1 km/h in 15 steps at throttle 0.05).
        let mut v = VehicleState {
            speed: 30.4 / 3.6,
            ..Default::default()
        };
        for _ in 0..15 {
            v.step(0.03, 0.05);
        }
        let throttle_only = 30.4 + 15.0 * 0.1 * 0.05 * ACCEL_PER_THROTTLE * 3.6;
        assert!(
            (v.speed_kmh() - throttle_only).abs() < 0.05,
            "{}",
            v.speed_kmh()
        );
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
