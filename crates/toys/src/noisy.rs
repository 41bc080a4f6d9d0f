//! `lex-grid-noisy`: the detour grid ([`crate::grid`]) with noise on every reward, so the
//! returns of one policy differ from episode to episode even though its path does not.
//! Discrete actions, objectives `["safety", "task"]`.
//!
//! Each step adds independent zero-mean uniform noise to both rewards, drawn from the env's
//! seeded ChaCha8 generator: standard deviation 0.5 on the task (as large as the time cost)
//! and the hazard penalty `p` on safety (1 easy, 0.05 hard) — on *every* step, so even the
//! safe path's safety return scatters by `p·√7` around 0.
//!
//! **Answer.** The noise does not depend on the state or the action and has mean 0, so every
//! policy's expected returns are the grid's, and so are the optimum, the task-greedy
//! behaviour and `w*` (0.5 easy, 10 hard): [`NoisyGrid::known_answer`] is the grid's under
//! this env's name. A policy's quality is its expected return, so a learner on this env is
//! judged on the noise-free grid ([`crate::evaluation_twin`]).

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use se_env::{Env, EnvSpec, Status};

use crate::grid::{Grid, STEP_COST};
use crate::known::KnownAnswer;
use crate::{perturbed, Regime};

/// The grid with noisy rewards.
#[derive(Clone, Debug)]
pub struct NoisyGrid {
    name: &'static str,
    spec: EnvSpec,
    inner: Grid,
    /// Noise standard deviation per objective (safety, task).
    noise_std: [f64; 2],
    rng: ChaCha8Rng,
}

impl NoisyGrid {
    pub fn new(regime: Regime) -> Self {
        let name = regime.pick("lex-grid-noisy", "lex-grid-noisy-hard");
        let inner = Grid::new(regime);
        let mut spec = inner.spec().clone();
        spec.name = name.into();
        NoisyGrid {
            name,
            spec,
            inner,
            noise_std: [regime.hazard_penalty(), STEP_COST],
            rng: ChaCha8Rng::seed_from_u64(0),
        }
    }

    /// The noise standard deviation of each objective's per-step reward.
    pub fn noise_std(&self) -> [f64; 2] {
        self.noise_std
    }

    /// The grid's answer: zero-mean noise changes no expected return (module doc).
    pub fn known_answer(&self) -> KnownAnswer {
        KnownAnswer {
            env: self.name,
            ..self.inner.known_answer()
        }
    }
}

impl Env for NoisyGrid {
    perturbed::delegate_to_inner!();

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let status = self.inner.step(action, obs, reward);
        for (r, std) in reward.iter_mut().zip(self.noise_std) {
            // Uniform on [−√3 σ, √3 σ]: mean 0, standard deviation σ.
            let half_width = 3f64.sqrt() * std;
            *r += self.rng.random_range(-half_width..half_width) as f32;
        }
        status
    }
}
