//! How much the bridge costs and how it scales: its steps/s with 1, 2, 4, … workers next to a
//! plain Python loop over the same envs.
//!
//! Every worker hosts `envs_per_worker` envs; the plain loop is a worker's BENCH request over
//! `envs_per_worker` envs in one process, calling `env.step` and `env.reset` directly (what one
//! worker would do without the bridge). All are measured in the same run, in alternating short
//! rounds (the plain loop, then each worker count), and the fastest round of each counts (the
//! machine may be shared; the minimum is the least disturbed figure). Every env is given a
//! fixed action each step (spread over the action space; worker `w`'s env `i` the same as the
//! loop's env `i`), so all follow the same kind of trajectory.
//!
//! Beside them, the bare round trip: a BENCH request of no steps, which the worker answers
//! without stepping — what one vector step pays at least for its request and reply (two pipe
//! writes, two reads and the wake-ups of both processes), with nothing to compute in between.
//!
//! For `W` workers: `speedup = steps/s(W) / steps/s(first row)` (the CLI's first row is one
//! worker), and `overhead = W × loop steps/s /
//! steps/s(W) − 1`, the bridge's time per env step against `W` plain loops running side by
//! side with nothing in between (for one worker: `(bridge time − loop time) / loop time`). With
//! more workers than cores the overhead includes the cores' sharing, not only the bridge's.

use std::time::Instant;

use serde::Serialize;

use se_env::{Space, VecEnv};

use crate::{GymConfig, GymError, GymVecEnv};

/// Every side is timed in this many alternating rounds; the fastest round of each counts.
const ROUNDS: usize = 20;

/// The bridge with one number of workers.
#[derive(Clone, Debug, Serialize)]
pub struct WorkersBench {
    pub workers: usize,
    /// `workers × envs_per_worker`.
    pub num_envs: usize,
    /// Time of one vector step (fastest round), microseconds.
    pub step_us: f64,
    /// Env steps per second through the bridge.
    pub steps_per_s: f64,
    /// `steps_per_s` over the first row's (one worker, as the CLI asks).
    pub speedup: f64,
    /// `workers × loop steps/s / steps_per_s − 1`.
    pub overhead: f64,
}

/// The result of [`bench_bridge`].
#[derive(Clone, Debug, Serialize)]
pub struct BridgeBenchReport {
    pub env: String,
    pub envs_per_worker: usize,
    /// Vector steps timed on each side, in `rounds` rounds.
    pub steps: usize,
    pub rounds: usize,
    /// Time the plain Python loop takes for one step of its `envs_per_worker` envs (fastest
    /// round), microseconds.
    pub python_step_us: f64,
    /// Env steps per second of the plain Python loop (one process).
    pub python_steps_per_s: f64,
    /// The fastest bare round trip (a request the worker answers without stepping),
    /// microseconds.
    pub round_trip_us: f64,
    /// The bridge with each number of workers asked for, in that order.
    pub bridge: Vec<WorkersBench>,
}

/// The report as a small text table (what `safe-embed bench env --env gym:ID` prints).
impl std::fmt::Display for BridgeBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{}, {} envs per worker, {} vector steps per side in {} rounds (fastest round counts)",
            self.env, self.envs_per_worker, self.steps, self.rounds
        )?;
        writeln!(
            f,
            "  plain Python loop, 1 process: {:>9.0} env steps/s ({:.1} µs per step of its {} envs)",
            self.python_steps_per_s, self.python_step_us, self.envs_per_worker
        )?;
        writeln!(
            f,
            "  bare round trip (a request answered without stepping): {:.1} µs, {:.1} % of the loop's step",
            self.round_trip_us,
            100.0 * self.round_trip_us / self.python_step_us
        )?;
        writeln!(
            f,
            "  {:>7} {:>6} {:>16} {:>9} {:>28}",
            "workers", "envs", "env steps/s", "speedup", "overhead vs parallel loops"
        )?;
        for row in &self.bridge {
            writeln!(
                f,
                "  {:>7} {:>6} {:>16.0} {:>8.2}× {:>27.1} %",
                row.workers,
                row.num_envs,
                row.steps_per_s,
                row.speedup,
                row.overhead * 100.0
            )?;
        }
        Ok(())
    }
}

/// Times `steps` vector steps of the bridge with each of `worker_counts` workers (each hosting
/// `envs_per_worker` copies of `id`) and of a plain Python loop over `envs_per_worker` copies
/// in one worker process. `cfg` gives the interpreter, kwargs and objective source; its layout
/// fields are replaced.
pub fn bench_bridge(
    id: &str,
    cfg: &GymConfig,
    envs_per_worker: usize,
    worker_counts: &[usize],
    steps: usize,
) -> Result<BridgeBenchReport, GymError> {
    let config_error = |message: String| GymError::Config {
        env_id: id.to_string(),
        message,
    };
    if worker_counts.is_empty() || worker_counts.contains(&0) || envs_per_worker == 0 {
        return Err(config_error(format!(
            "bench needs at least one env per worker and worker counts ≥ 1, got \
             {envs_per_worker} envs per worker and workers {worker_counts:?}"
        )));
    }
    let layout = |workers: usize| GymConfig {
        workers,
        envs_per_worker,
        ..cfg.clone()
    };
    let mut python = GymVecEnv::new(id, envs_per_worker, &layout(1))?;
    let mut bridges = worker_counts
        .iter()
        .map(|&w| GymVecEnv::new(id, w * envs_per_worker, &layout(w)))
        .collect::<Result<Vec<_>, _>>()?;
    let actions = fixed_actions(&python.spec().action, envs_per_worker);
    let per_round = (steps / ROUNDS).max(1);
    let per_round_u32 = u32::try_from(per_round)
        .map_err(|_| config_error(format!("bench steps {steps} is too many")))?;
    let tiled: Vec<Vec<f32>> = worker_counts.iter().map(|&w| actions.repeat(w)).collect();

    python.reset(0)?;
    for bridge in &mut bridges {
        bridge.reset(0)?;
    }
    // Warm-up: first steps of a Python env are slower (checkers, caches).
    python.python_loop_seconds(0, per_round_u32, &actions)?;
    for (bridge, actions) in bridges.iter_mut().zip(&tiled) {
        time_steps(bridge, actions, per_round)?;
    }
    let mut python_best = f64::INFINITY;
    let mut round_trip_best = f64::INFINITY;
    let mut bridge_best = vec![f64::INFINITY; bridges.len()];
    for _ in 0..ROUNDS {
        let (seconds, _) = python.python_loop_seconds(0, per_round_u32, &actions)?;
        python_best = python_best.min(seconds);
        let start = Instant::now();
        for _ in 0..per_round {
            python.python_loop_seconds(0, 0, &actions)?;
        }
        round_trip_best = round_trip_best.min(start.elapsed().as_secs_f64() / per_round as f64);
        for ((bridge, actions), best) in bridges.iter_mut().zip(&tiled).zip(&mut bridge_best) {
            *best = best.min(time_steps(bridge, actions, per_round)?);
        }
    }
    let python_step = python_best / per_round as f64;
    let python_steps_per_s = envs_per_worker as f64 / python_step;
    let rate = |w: usize, best: f64| (w * envs_per_worker) as f64 * per_round as f64 / best;
    let first = rate(worker_counts[0], bridge_best[0]);
    let bridge = worker_counts
        .iter()
        .zip(&bridge_best)
        .map(|(&w, &best)| {
            let steps_per_s = rate(w, best);
            WorkersBench {
                workers: w,
                num_envs: w * envs_per_worker,
                step_us: best / per_round as f64 * 1e6,
                steps_per_s,
                speedup: steps_per_s / first,
                overhead: w as f64 * python_steps_per_s / steps_per_s - 1.0,
            }
        })
        .collect();
    Ok(BridgeBenchReport {
        env: format!("gym:{id}"),
        envs_per_worker,
        steps: per_round * ROUNDS,
        rounds: ROUNDS,
        python_step_us: python_step * 1e6,
        python_steps_per_s,
        round_trip_us: round_trip_best * 1e6,
        bridge,
    })
}

/// Seconds `steps` vector steps of `env` take with `actions` every step.
fn time_steps(env: &mut GymVecEnv, actions: &[f32], steps: usize) -> Result<f64, GymError> {
    let start = Instant::now();
    for _ in 0..steps {
        env.step(actions)?;
    }
    Ok(start.elapsed().as_secs_f64())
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
