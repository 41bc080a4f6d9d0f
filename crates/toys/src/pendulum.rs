//! Gymnasium's `Pendulum-v1`, reproduced exactly: dynamics, reward, limits and time limit.
//!
//! State `(θ, θ̇)` with θ = 0 upright. One step with torque `u` (clipped to `[-2, 2]`):
//!
//! ```text
//! cost     = angle_normalize(θ)² + 0.1·θ̇² + 0.001·u²      (from the state *before* the step)
//! θ̇'       = clip(θ̇ + (3g/(2l)·sin θ + 3/(m l²)·u)·dt, −8, 8)
//! θ'       = θ + θ̇'·dt                                     (uses the new, clipped velocity)
//! reward   = −cost
//! ```
//!
//! with `g = 10`, `m = l = 1`, `dt = 0.05`. Observation `[cos θ, sin θ, θ̇]`. Reset draws
//! `θ ~ U(−π, π)` then `θ̇ ~ U(−1, 1)` from the env's own ChaCha8 generator; episodes are
//! truncated (never terminated) after 200 steps. The state is kept in `f64`, as NumPy does.
//! Before the first seeded reset the generator is seeded with 0 (Gymnasium would use OS
//! entropy); the random stream differs from NumPy's, the distributions do not.

use std::f64::consts::PI;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

/// Largest angular velocity (rad/s); the velocity is clipped to `±MAX_SPEED`.
pub const MAX_SPEED: f64 = 8.0;
/// Largest torque; actions are clipped to `±MAX_TORQUE`.
pub const MAX_TORQUE: f64 = 2.0;
/// Integration step (s).
pub const DT: f64 = 0.05;
/// Gymnasium's default gravity.
pub const DEFAULT_GRAVITY: f64 = 10.0;
/// Episodes are truncated after this many steps (Gymnasium's `TimeLimit`).
pub const MAX_EPISODE_STEPS: usize = 200;

const MASS: f64 = 1.0;
const LENGTH: f64 = 1.0;

/// Maps an angle into `[−π, π)`, as Gymnasium's `angle_normalize` (floor modulo).
pub fn angle_normalize(x: f64) -> f64 {
    (x + PI).rem_euclid(2.0 * PI) - PI
}

/// The inverted-pendulum swing-up task, objective `reward`.
#[derive(Clone, Debug)]
pub struct Pendulum {
    spec: EnvSpec,
    gravity: f64,
    theta: f64,
    theta_dot: f64,
    steps: usize,
    rng: ChaCha8Rng,
}

impl Pendulum {
    /// The registry's `pendulum`: Gymnasium's defaults (`g = 10`).
    pub fn new() -> Self {
        Self::with_gravity(DEFAULT_GRAVITY)
    }

    /// `gym.make("Pendulum-v1", g=…)`.
    pub fn with_gravity(gravity: f64) -> Self {
        let high = [1.0, 1.0, MAX_SPEED as f32];
        let spec = EnvSpec {
            name: "pendulum".into(),
            observation: Space::Box {
                low: high.iter().map(|h| -h).collect(),
                high: high.to_vec(),
            },
            action: Space::uniform_box(1, -MAX_TORQUE as f32, MAX_TORQUE as f32),
            objectives: vec!["reward".into()],
            metrics: vec![],
            step_info: vec!["theta".into(), "theta_dot".into()],
            max_episode_steps: Some(MAX_EPISODE_STEPS),
        };
        Pendulum {
            spec,
            gravity,
            theta: 0.0,
            theta_dot: 0.0,
            steps: 0,
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The current state `(θ, θ̇)`.
    pub fn state(&self) -> (f64, f64) {
        (self.theta, self.theta_dot)
    }

    /// Puts the pendulum in state `(θ, θ̇)` (tests and demonstrations), keeping the step count.
    pub fn set_state(&mut self, theta: f64, theta_dot: f64) {
        self.theta = theta;
        self.theta_dot = theta_dot;
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = self.theta.cos() as f32;
        obs[1] = self.theta.sin() as f32;
        obs[2] = self.theta_dot as f32;
    }
}

impl Default for Pendulum {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for Pendulum {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.f64(self.theta).f64(self.theta_dot).u64(self.steps as u64);
        w.rng(&self.rng);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.theta = r.f64()?;
        self.theta_dot = r.f64()?;
        self.steps = r.u64()? as usize;
        self.rng = r.rng()?;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
        if let Some(seed) = seed {
            self.rng = ChaCha8Rng::seed_from_u64(seed);
        }
        self.theta = self.rng.random_range(-PI..PI);
        self.theta_dot = self.rng.random_range(-1.0..1.0);
        self.steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        // NaN torque would poison the state for the rest of the episode: treat it as 0.
        let raw = action[0] as f64;
        let u = if raw.is_nan() {
            0.0
        } else {
            raw.clamp(-MAX_TORQUE, MAX_TORQUE)
        };
        let (th, thdot) = (self.theta, self.theta_dot);
        let cost = angle_normalize(th).powi(2) + 0.1 * thdot * thdot + 0.001 * u * u;

        let accel =
            3.0 * self.gravity / (2.0 * LENGTH) * th.sin() + 3.0 / (MASS * LENGTH * LENGTH) * u;
        let new_thdot = (thdot + accel * DT).clamp(-MAX_SPEED, MAX_SPEED);
        let new_th = th + new_thdot * DT;
        self.theta = new_th;
        self.theta_dot = new_thdot;
        self.steps += 1;

        self.write_obs(obs);
        reward[0] = -cost as f32;
        Status {
            terminated: false,
            truncated: self.steps >= MAX_EPISODE_STEPS,
        }
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.theta;
        out[1] = self.theta_dot;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn angle_normalize_matches_floor_modulo() {
        assert!((angle_normalize(0.5) - 0.5).abs() < 1e-15);
        assert!((angle_normalize(-0.5) + 0.5).abs() < 1e-15);
        assert!((angle_normalize(3.0 * PI / 2.0) + PI / 2.0).abs() < 1e-12);
        assert!((angle_normalize(-3.0 * PI / 2.0) - PI / 2.0).abs() < 1e-12);
        // π maps to −π (Python: (π + π) % 2π − π = −π).
        assert!((angle_normalize(PI) + PI).abs() < 1e-12);
    }

    /// θ = 1, θ̇ = 0.5, u = 1.5 by hand:
    /// cost = 1 + 0.1·0.25 + 0.001·2.25 = 1.02725;
    /// θ̇' = 0.5 + (15·sin 1 + 3·1.5)·0.05 = 0.5 + 0.75·sin 1 + 0.225;
    /// θ' = 1 + θ̇'·0.05.
    #[test]
    fn one_step_matches_hand_computation() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        env.reset(Some(3), &mut obs);
        env.set_state(1.0, 0.5);
        let mut reward = [0.0f32];
        let status = env.step(&[1.5], &mut obs, &mut reward);
        let new_thdot = 0.5 + 0.75 * 1f64.sin() + 0.225;
        let new_th = 1.0 + new_thdot * 0.05;
        assert!((reward[0] as f64 + 1.02725).abs() < 1e-6);
        let (th, thd) = env.state();
        assert!(
            (thd - new_thdot).abs() < 1e-12,
            "θ̇' = {thd}, want {new_thdot}"
        );
        assert!((th - new_th).abs() < 1e-12, "θ' = {th}, want {new_th}");
        assert_eq!(
            obs,
            [new_th.cos() as f32, new_th.sin() as f32, new_thdot as f32]
        );
        assert_eq!(status, Status::RUNNING);
    }

    /// Torque is clipped before the cost; velocity is clipped before the angle update.
    #[test]
    fn clips_torque_and_speed_in_gymnasium_order() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        let mut reward = [0.0f32];
        env.reset(Some(0), &mut obs);
        // θ = π/2 (sin = 1), θ̇ = 7.9, u = 5 → clipped to 2:
        // θ̇ + (15 + 6)·0.05 = 8.95 → clipped to 8; θ' = π/2 + 8·0.05 = π/2 + 0.4.
        env.set_state(PI / 2.0, 7.9);
        env.step(&[5.0], &mut obs, &mut reward);
        let cost = (PI / 2.0).powi(2) + 0.1 * 7.9 * 7.9 + 0.001 * 4.0;
        assert!((reward[0] as f64 + cost).abs() < 1e-5);
        let (th, thd) = env.state();
        assert_eq!(thd, 8.0);
        assert!((th - (PI / 2.0 + 0.4)).abs() < 1e-12);
    }

    #[test]
    fn truncates_after_200_steps_and_never_terminates() {
        let mut env = Pendulum::new();
        let mut obs = [0.0f32; 3];
        let mut reward = [0.0f32];
        env.reset(Some(1), &mut obs);
        for t in 1..=MAX_EPISODE_STEPS {
            let s = env.step(&[0.3], &mut obs, &mut reward);
            assert!(!s.terminated);
            assert_eq!(s.truncated, t == MAX_EPISODE_STEPS, "step {t}");
            assert!(reward[0] <= 0.0 && reward[0] >= -16.273_605);
            assert!(obs[2].abs() <= 8.0);
        }
    }

    #[test]
    fn reset_is_seeded_and_in_range() {
        let mut a = Pendulum::new();
        let mut b = Pendulum::new();
        let (mut oa, mut ob) = ([0.0f32; 3], [0.0f32; 3]);
        a.reset(Some(42), &mut oa);
        b.reset(Some(42), &mut ob);
        assert_eq!(oa, ob);
        a.reset(None, &mut oa);
        b.reset(Some(43), &mut ob);
        assert_ne!(oa, ob, "a new seed gives a new start");
        for seed in 0..100 {
            a.reset(Some(seed), &mut oa);
            let (th, thd) = a.state();
            assert!((-PI..PI).contains(&th) && (-1.0..1.0).contains(&thd));
        }
    }
}
