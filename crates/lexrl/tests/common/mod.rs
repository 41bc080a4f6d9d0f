//! The toys' training setup (se_toys' doc) that the LPPO tests and the `lppo_toys` example
//! share: 8 native envs of a toy, 8 × 128 steps per rollout.

// Each user takes part of this.
#![allow(dead_code)]

use se_env::{Env, NativeVecEnv, VecEnv};
use se_lexrl::PpoConfig;

/// Envs per rollout.
pub const NUM_ENVS: usize = 8;

/// [`NUM_ENVS`] copies of the toy `name`, stepped on this thread.
pub fn vec_env(name: &str) -> Box<dyn VecEnv> {
    let envs: Vec<Box<dyn Env>> = (0..NUM_ENVS)
        .map(|_| se_toys::make(name).unwrap())
        .collect();
    Box::new(NativeVecEnv::new(envs, false))
}

/// One copy of the toy `name`: the env that acts on the policy's mean beside a rollout
/// (`Trainer::set_mean_action_env`).
pub fn one_env(name: &str) -> Box<dyn VecEnv> {
    Box::new(NativeVecEnv::new(vec![se_toys::make(name).unwrap()], false))
}

/// The PPO settings of the toys' measurements: 8 × 128 steps per rollout.
pub fn toy_ppo() -> PpoConfig {
    PpoConfig {
        num_envs: NUM_ENVS,
        n_steps: 128,
        minibatch_size: 64,
        learning_rate: 1e-3,
        parallel_envs: false,
        ..PpoConfig::default()
    }
}
