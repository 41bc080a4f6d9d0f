//! `target1d`: drive a point on a line to the origin and hold it there. One objective,
//! continuous action; the fast sanity check for PPO.
//!
//! Reset draws `x₀ ~ U(−1, 1)` from the env's ChaCha8 generator. Each step the action
//! `a ∈ [−1, 1]` moves the point by `0.5·a` (`x ← clip(x + 0.5·a, −2, 2)`) and the reward is
//! `−|x|` at the new position. Episodes are truncated after 20 steps. Observation `[x]`.
//!
//! **Optimum.** After `t` steps `|x_t| ≥ max(0, |x₀| − 0.5·t)`, and the controller
//! `a = clip(−2x, −1, 1)` meets every one of these bounds at once, so it is optimal: with
//! `|x₀| ≤ 1` it is at 0 from step 2 on and its return is `−max(0, |x₀| − 0.5)`
//! ([`optimal_return`]). Averaged over `x₀ ~ U(−1, 1)` the optimal return is
//! [`OPTIMAL_MEAN_RETURN`] = −0.125; doing nothing scores `−20·E|x₀| = −10`.

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

/// How far one step can move the point.
pub const MAX_MOVE: f64 = 0.5;
/// Time limit.
pub const MAX_STEPS: usize = 20;
/// Expected return of the optimal policy over the start distribution.
pub const OPTIMAL_MEAN_RETURN: f64 = -0.125;
/// Expected return of the policy that never moves.
pub const STANDING_STILL_MEAN_RETURN: f64 = -10.0;

/// The optimal episode return from start `x0` (`|x0| ≤ 1`, as reset draws it).
pub fn optimal_return(x0: f64) -> f64 {
    -(x0.abs() - MAX_MOVE).max(0.0)
}

/// The optimal action at position `x`.
pub fn optimal_action(x: f64) -> f32 {
    (-x / MAX_MOVE).clamp(-1.0, 1.0) as f32
}

/// The point-to-target task, objective `reward`.
#[derive(Clone, Debug)]
pub struct Target1d {
    spec: EnvSpec,
    x: f64,
    t: usize,
    rng: ChaCha8Rng,
}

impl Target1d {
    pub fn new() -> Self {
        let spec = EnvSpec {
            name: "target1d".into(),
            observation: Space::uniform_box(1, -2.0, 2.0),
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["reward".into()],
            metrics: vec!["final_distance".into()],
            step_info: vec!["x".into()],
            max_episode_steps: Some(MAX_STEPS),
        };
        Target1d {
            spec,
            x: 0.0,
            t: 0,
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The point's position.
    pub fn position(&self) -> f64 {
        self.x
    }
}

impl Default for Target1d {
    fn default() -> Self {
        Self::new()
    }
}

impl Env for Target1d {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.f64(self.x).u64(self.t as u64);
        w.rng(&self.rng);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.x = r.f64()?;
        self.t = r.u64()? as usize;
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
        self.x = self.rng.random_range(-1.0..1.0);
        self.t = 0;
        obs[0] = self.x as f32;
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let a = action[0] as f64;
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        self.x = (self.x + MAX_MOVE * a).clamp(-2.0, 2.0);
        self.t += 1;
        obs[0] = self.x as f32;
        reward[0] = -self.x.abs() as f32;
        Status {
            terminated: false,
            truncated: self.t >= MAX_STEPS,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.x.abs();
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.x;
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn episode(env: &mut Target1d, seed: u64, policy: impl Fn(f64, usize) -> f32) -> (f64, f64) {
        let mut obs = [0.0f32];
        let mut r = [0.0f32];
        env.reset(Some(seed), &mut obs);
        let x0 = env.position();
        let mut total = 0.0;
        for t in 0..MAX_STEPS {
            let s = env.step(&[policy(env.position(), t)], &mut obs, &mut r);
            total += r[0] as f64;
            assert_eq!(s.truncated, t + 1 == MAX_STEPS);
            assert!(!s.terminated);
        }
        (x0, total)
    }

    #[test]
    fn optimal_controller_scores_the_closed_form() {
        let mut env = Target1d::new();
        let mut mean = 0.0;
        let n = 4000;
        for seed in 0..n {
            let (x0, g) = episode(&mut env, seed, |x, _| optimal_action(x));
            assert!((g - optimal_return(x0)).abs() < 1e-6, "x0 {x0}: {g}");
            mean += g / n as f64;
        }
        // Sample mean of −max(0, |U| − 0.5): mean −0.125, std of the mean ≈ 0.003.
        assert!((mean - OPTIMAL_MEAN_RETURN).abs() < 0.015, "mean {mean}");
    }

    #[test]
    fn no_other_controller_beats_the_optimum() {
        let mut env = Target1d::new();
        // Slower, overshooting and open-loop controllers all score less, start by start.
        let others: [&dyn Fn(f64, usize) -> f32; 4] = [
            &|x, _| (-x) as f32,
            &|x, _| (-4.0 * x).clamp(-1.0, 1.0) as f32,
            &|_, t| if t == 0 { 1.0 } else { 0.0 },
            &|_, _| 0.0,
        ];
        for seed in 0..200 {
            let (x0, best) = episode(&mut env, seed, |x, _| optimal_action(x));
            for policy in others {
                let (_, g) = episode(&mut env, seed, policy);
                assert!(g <= best + 1e-6, "x0 {x0}: {g} > {best}");
            }
        }
    }
}
