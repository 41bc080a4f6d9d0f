//! Vehicle randomisation: a training world whose car differs a little from episode to episode.
//!
//! The native car is fitted to MetaDrive's ([`crate::vehicle`]), but not exactly: MetaDrive's
//! Bullet car turns in faster under small steering and corners harder at high speed than the
//! fitted model, and a policy trained on one exact car learns to rely on its exact response.
//! Training on a family of cars around the fitted one (*domain randomisation*, Tobin et al.,
//! 2017; Peng et al., 2018) asks the policy to drive every member of the family, so a car
//! inside the family — MetaDrive's, if the spread covers the fit's errors — is one it can
//! drive. Each episode draws its own [`VehicleParams`]: every constant is the fitted one times
//! a factor uniform in `[1 − s, 1 + s]` for its spread `s`, and the turn-in delay is uniform
//! in `d ± k` substeps. A training aid like exploring starts: evaluation envs drive the fitted
//! car (`vehicle_randomisation` is a training-only key).

use rand::Rng;
use serde::{Deserialize, Serialize};

use crate::vehicle::{VehicleParams, SUBSTEPS};

/// Spreads of the per-episode vehicle constants (all 0 = off, the default).
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct VehicleRandomisation {
    /// Relative spread of the yaw response time `τ`.
    pub yaw_response: f64,
    /// Relative spread of the steady yaw gain (how hard a given steering turns the car).
    pub yaw_gain: f64,
    /// Relative spread of the lateral-acceleration limit.
    pub lateral_limit: f64,
    /// Relative spread of the front tyres' scrub stiffness and grip (drawn independently).
    pub scrub: f64,
    /// The turn-in delay is uniform in `d ± steer_delay_substeps` substeps, kept in
    /// `0..=SUBSTEPS`.
    pub steer_delay_substeps: usize,
}

/// The largest relative spread accepted: a factor must stay positive.
pub const MAX_SPREAD: f64 = 0.9;

impl VehicleRandomisation {
    /// Whether every spread is 0 (the fitted car in every episode; no random numbers drawn).
    pub fn is_off(&self) -> bool {
        self.yaw_response == 0.0
            && self.yaw_gain == 0.0
            && self.lateral_limit == 0.0
            && self.scrub == 0.0
            && self.steer_delay_substeps == 0
    }

    /// The first invalid setting, as `(key, message)`.
    pub fn check(&self) -> Result<(), (String, String)> {
        for (key, s) in [
            ("yaw_response", self.yaw_response),
            ("yaw_gain", self.yaw_gain),
            ("lateral_limit", self.lateral_limit),
            ("scrub", self.scrub),
        ] {
            if !(0.0..=MAX_SPREAD).contains(&s) {
                return Err((
                    key.to_string(),
                    format!("{s}: expected a relative spread in [0, {MAX_SPREAD}]"),
                ));
            }
        }
        if self.steer_delay_substeps > SUBSTEPS {
            return Err((
                "steer_delay_substeps".to_string(),
                format!(
                    "{}: expected at most {SUBSTEPS} (the substeps of one env step)",
                    self.steer_delay_substeps
                ),
            ));
        }
        Ok(())
    }

    /// One car of the family around `fitted`.
    pub fn draw(&self, fitted: &VehicleParams, rng: &mut impl Rng) -> VehicleParams {
        let mut factor = |s: f64| {
            if s > 0.0 {
                rng.random_range(1.0 - s..=1.0 + s)
            } else {
                1.0
            }
        };
        let yaw_response_s = fitted.yaw_response_s * factor(self.yaw_response);
        let yaw_gain = fitted.yaw_gain * factor(self.yaw_gain);
        let lateral_limit = fitted.lateral_limit * factor(self.lateral_limit);
        let scrub_stiffness = fitted.scrub_stiffness * factor(self.scrub);
        let front_grip = fitted.front_grip * factor(self.scrub);
        let k = self.steer_delay_substeps;
        let steer_delay_substeps = if k > 0 {
            let d = fitted.steer_delay_substeps;
            rng.random_range(d.saturating_sub(k)..=(d + k).min(SUBSTEPS))
        } else {
            fitted.steer_delay_substeps
        };
        VehicleParams {
            yaw_response_s,
            steer_delay_substeps,
            yaw_gain,
            lateral_limit,
            scrub_stiffness,
            front_grip,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::SeedableRng;
    use rand_chacha::ChaCha8Rng;

    #[test]
    fn draws_stay_inside_their_spreads_and_cover_them() {
        let r = VehicleRandomisation {
            yaw_response: 0.5,
            yaw_gain: 0.1,
            lateral_limit: 0.2,
            scrub: 0.3,
            steer_delay_substeps: 1,
        };
        let fitted = VehicleParams::METADRIVE;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        let (mut lo, mut hi) = (f64::INFINITY, f64::NEG_INFINITY);
        let mut delays = [0usize; SUBSTEPS + 1];
        for _ in 0..2000 {
            let p = r.draw(&fitted, &mut rng);
            let f = p.yaw_response_s / fitted.yaw_response_s;
            lo = lo.min(f);
            hi = hi.max(f);
            assert!((p.yaw_gain / fitted.yaw_gain - 1.0).abs() <= 0.1 + 1e-12);
            assert!((p.lateral_limit / fitted.lateral_limit - 1.0).abs() <= 0.2 + 1e-12);
            assert!((p.front_grip / fitted.front_grip - 1.0).abs() <= 0.3 + 1e-12);
            delays[p.steer_delay_substeps] += 1;
        }
        assert!(
            (0.5..0.52).contains(&lo) && hi <= 1.5 && hi > 1.48,
            "{lo} {hi}"
        );
        let d = fitted.steer_delay_substeps;
        for (i, n) in delays.iter().enumerate() {
            let inside = i + 1 >= d && i <= d + 1;
            assert_eq!(*n > 0, inside, "delay {i} drawn {n} times");
        }
    }

    #[test]
    fn off_draws_the_fitted_car_and_bad_spreads_are_named() {
        let mut rng = ChaCha8Rng::seed_from_u64(0);
        let off = VehicleRandomisation::default();
        assert!(off.is_off());
        assert_eq!(
            off.draw(&VehicleParams::METADRIVE, &mut rng),
            VehicleParams::METADRIVE
        );
        let bad = VehicleRandomisation {
            scrub: 1.5,
            ..Default::default()
        };
        let (key, msg) = bad.check().unwrap_err();
        assert_eq!(key, "scrub");
        assert!(msg.contains("[0, 0.9]"), "{msg}");
        let bad = VehicleRandomisation {
            steer_delay_substeps: 9,
            ..Default::default()
        };
        assert_eq!(bad.check().unwrap_err().0, "steer_delay_substeps");
    }
}
