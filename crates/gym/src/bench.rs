//! How much the bridge costs: its steps/s next to a plain Python loop over the same envs.
//!
//! Both are measured in the same run, in alternating short rounds, and the fastest round of
//! each counts (the machine may be shared; the minimum is the least disturbed figure): the bridge steps a [`GymVecEnv`] laid out as the config says; the Python loop is a
//! worker's BENCH request over all `num_envs` envs in one process, calling `env.step` and
//! `env.reset` directly. Both give every env the same fixed action each step (spread over the
//! action space), so both sides follow the same trajectories. The overhead is
//! `(bridge time − python time) / python time` for the same number of env steps.

use std::time::Instant;

use serde::Serialize;

use se_env::{Space, VecEnv};

use crate::{GymConfig, GymError, GymVecEnv};

/// Both sides are timed in this many alternating rounds; the fastest round of each counts.
const ROUNDS: usize = 20;

/// The result of [`bench_bridge`].
#[derive(Clone, Debug, Serialize)]
pub struct BridgeBenchReport {
    pub env: String,
    pub num_envs: usize,
    /// Envs per worker of the bridge.
    pub worker_sizes: Vec<usize>,
    /// Vector steps timed on each side (each steps every env once), in `rounds` rounds.
    pub steps: usize,
    pub rounds: usize,
    /// Time of one vector step through the bridge (fastest round), microseconds.
    pub bridge_step_us: f64,
    /// Time the plain Python loop takes for the same envs (fastest round), microseconds.
    pub python_step_us: f64,
    /// Env steps per second through the bridge.
    pub bridge_steps_per_s: f64,
    /// Env steps per second of the plain Python loop.
    pub python_steps_per_s: f64,
    /// `(bridge time − python time) / python time`.
    pub overhead: f64,
}

/// Times `steps` vector steps of `num_envs` copies of `id` through the bridge and a plain
/// Python loop over the same envs in one worker process.
pub fn bench_bridge(
    id: &str,
    cfg: &GymConfig,
    num_envs: usize,
    steps: usize,
) -> Result<BridgeBenchReport, GymError> {
    let mut bridge = GymVecEnv::new(id, num_envs, cfg)?;
    let single = GymConfig {
        workers: 1,
        envs_per_worker: num_envs,
        ..cfg.clone()
    };
    let mut python = GymVecEnv::new(id, num_envs, &single)?;
    let actions = fixed_actions(&bridge.spec().action, num_envs);
    let per_round = (steps / ROUNDS).max(1);
    let per_round_u32 = u32::try_from(per_round).map_err(|_| GymError::Config {
        env_id: id.to_string(),
        message: format!("bench steps {steps} is too many"),
    })?;

    bridge.reset(0)?;
    python.reset(0)?;
    // Warm-up: first steps of a Python env are slower (checkers, caches).
    for _ in 0..per_round {
        bridge.step(&actions)?;
    }
    python.python_loop_seconds(0, per_round_u32, &actions)?;
    let (mut bridge_best, mut python_best) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..ROUNDS {
        let start = Instant::now();
        for _ in 0..per_round {
            bridge.step(&actions)?;
        }
        bridge_best = bridge_best.min(start.elapsed().as_secs_f64());
        let (seconds, _) = python.python_loop_seconds(0, per_round_u32, &actions)?;
        python_best = python_best.min(seconds);
    }
    let (bridge_step, python_step) = (
        bridge_best / per_round as f64,
        python_best / per_round as f64,
    );
    Ok(BridgeBenchReport {
        env: format!("gym:{id}"),
        num_envs,
        worker_sizes: bridge.worker_sizes(),
        steps: per_round * ROUNDS,
        rounds: ROUNDS,
        bridge_step_us: bridge_step * 1e6,
        python_step_us: python_step * 1e6,
        bridge_steps_per_s: num_envs as f64 / bridge_step,
        python_steps_per_s: num_envs as f64 / python_step,
        overhead: (bridge_step - python_step) / python_step,
    })
}
/// One action per env, spread over the action space (finite bounds are used, infinite ones
/// replaced by ±1), repeated every step on both sides.
fn fixed_actions(space: &Space, num_envs: usize) -> Vec<f32> {
    let mut out = Vec::new();
    for i in 0..num_envs {
        let fraction = (i as f32 + 0.5) / num_envs as f32;
        match space {
            Space::Box { low, high } => {
                for (lo, hi) in low.iter().zip(high) {
                    let lo = if lo.is_finite() { *lo } else { -1.0 };
                    let hi = if hi.is_finite() { *hi } else { 1.0 };
                    out.push(lo + fraction * (hi - lo));
                }
            }
            Space::Discrete { n } => out.push((i % n) as f32),
        }
    }
    out
}
