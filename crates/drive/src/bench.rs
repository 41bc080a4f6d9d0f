//! Throughput of the driving env: env steps per second with the full observation, on one
//! thread (random and scripted actions, resets included) and as a [`se_env::NativeVecEnv`] on
//! a given number of threads.

use std::sync::Arc;
use std::time::Instant;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Serialize;

use se_env::{Env, NativeVecEnv, VecEnv};

use crate::scripted::ScriptedDriver;
use crate::{DriveConfig, DriveEnv, Scenario};

/// What [`bench_env`] measured.
#[derive(Clone, Debug, Serialize)]
pub struct EnvBenchReport {
    pub env: String,
    pub obs_dim: usize,
    /// Wall time spent in each of the three measurements (s).
    pub seconds_each: f64,
    /// One env, one thread, random actions (steer ±0.3, throttle −0.2…1), resets included.
    pub single_thread_random_steps_per_s: f64,
    /// One env, one thread, the scripted driver (which drives the whole track), resets included.
    pub single_thread_scripted_steps_per_s: f64,
    /// Episodes the scripted run finished.
    pub scripted_episodes: usize,
    pub vec_threads: usize,
    pub vec_num_envs: usize,
    /// Env steps per second summed over the vector env, random actions.
    pub vec_steps_per_s: f64,
}

/// The report as `safe-embed bench env --env drive:…` prints it, with MetaDrive's speed beside.
impl std::fmt::Display for EnvBenchReport {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} (observation {} values), {:.1} s per measurement",
            self.env, self.obs_dim, self.seconds_each
        )?;
        writeln!(
            f,
            "  1 thread, random actions:   {:>12.0} steps/s",
            self.single_thread_random_steps_per_s
        )?;
        writeln!(
            f,
            "  1 thread, scripted driver:  {:>12.0} steps/s",
            self.single_thread_scripted_steps_per_s
        )?;
        writeln!(
            f,
            "  {} envs on {} threads:      {:>12.0} steps/s",
            self.vec_num_envs, self.vec_threads, self.vec_steps_per_s
        )?;
        writeln!(
            f,
            "  vs MetaDrive's ~700-1100 steps/s per core headless: {:.0}x (scripted, 1 thread)",
            self.single_thread_scripted_steps_per_s / 900.0
        )
    }
}

/// Random actions that make the car move: steer in ±0.3, throttle in −0.2…1.
fn random_action(rng: &mut ChaCha8Rng) -> [f32; 2] {
    [rng.random_range(-0.3..0.3), rng.random_range(-0.2..1.0)]
}

/// Runs `f` (which does 256 steps per call and returns how many it did) for about `seconds`.
fn timed(seconds: f64, mut f: impl FnMut() -> usize) -> f64 {
    let start = Instant::now();
    let mut steps = 0usize;
    loop {
        steps += f();
        let dt = start.elapsed().as_secs_f64();
        if dt >= seconds {
            return steps as f64 / dt;
        }
    }
}

/// Measures throughput; each of the three measurements runs for about `seconds`.
pub fn bench_env(
    scenario: &Scenario,
    cfg: &DriveConfig,
    threads: usize,
    seconds: f64,
) -> EnvBenchReport {
    let scenario = Arc::new(scenario.clone());
    let mut env = DriveEnv::new(scenario.clone(), cfg);
    let m = env.spec().num_objectives();
    let (mut obs, mut rew) = (vec![0.0f32; crate::sensors::OBS_DIM], vec![0.0f32; m]);
    let mut rng = ChaCha8Rng::seed_from_u64(0);

    env.reset(Some(0), &mut obs);
    let random = timed(seconds, || {
        for _ in 0..256 {
            let a = random_action(&mut rng);
            if env.step(&a, &mut obs, &mut rew).done() {
                env.reset(None, &mut obs);
            }
        }
        256
    });

    env.reset(Some(0), &mut obs);
    let mut driver = ScriptedDriver::new(&scenario);
    let mut episodes = 0;
    let scripted = timed(seconds, || {
        for _ in 0..256 {
            let a = driver.act(&env);
            if env.step(&a, &mut obs, &mut rew).done() {
                env.reset(None, &mut obs);
                episodes += 1;
            }
        }
        256
    });

    let threads = threads.max(1);
    let num_envs = 16 * threads;
    let envs: Vec<Box<dyn Env>> = (0..num_envs)
        .map(|_| Box::new(DriveEnv::new(scenario.clone(), cfg)) as Box<dyn Env>)
        .collect();
    let mut vec_env = NativeVecEnv::new(envs, threads > 1);
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .expect("a thread pool");
    let mut actions = vec![0.0f32; 2 * num_envs];
    let vec_rate = pool.install(|| {
        vec_env.reset(0).expect("native envs do not fail");
        timed(seconds, || {
            for _ in 0..16 {
                for a in actions.chunks_mut(2) {
                    a.copy_from_slice(&random_action(&mut rng));
                }
                vec_env.step(&actions).expect("native envs do not fail");
            }
            16 * num_envs
        })
    });

    EnvBenchReport {
        env: env.spec().name.clone(),
        obs_dim: env.spec().obs_dim(),
        seconds_each: seconds,
        single_thread_random_steps_per_s: random,
        single_thread_scripted_steps_per_s: scripted,
        scripted_episodes: episodes,
        vec_threads: threads,
        vec_num_envs: num_envs,
        vec_steps_per_s: vec_rate,
    }
}
