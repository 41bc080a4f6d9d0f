//! What the toys that perturb another toy share (`lex-slip*` perturbs the corridor's moves,
//! `lex-grid-noisy*` the grid's rewards): their state is the inner toy's state followed by
//! their own random generator, and a seed given to `reset` seeds that generator, not the
//! deterministic inner toy. [`delegate_to_inner!`] writes the [`Env`] methods they share.

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use se_env::state::{StateReader, StateWriter};
use se_env::Env;

/// The inner toy's state, then the generator.
pub(crate) fn save_state(inner: &dyn Env, rng: &ChaCha8Rng) -> Option<Vec<u8>> {
    let mut w = StateWriter::new();
    w.bytes(&inner.save_state()?);
    w.rng(rng);
    Some(w.finish())
}

/// Restores what [`save_state`] wrote.
pub(crate) fn load_state(
    inner: &mut dyn Env,
    rng: &mut ChaCha8Rng,
    bytes: &[u8],
) -> Result<(), String> {
    let mut r = StateReader::new(bytes);
    inner.load_state(r.bytes()?)?;
    *rng = r.rng()?;
    r.finish()
}

/// Reseeds the generator (when a seed is given) and resets the inner toy.
pub(crate) fn reset(inner: &mut dyn Env, rng: &mut ChaCha8Rng, seed: Option<u64>, obs: &mut [f32]) {
    if let Some(seed) = seed {
        *rng = ChaCha8Rng::seed_from_u64(seed);
    }
    inner.reset(None, obs);
}

/// The [`Env`] methods of a perturbing toy other than `step`, inside its `impl Env` block: its
/// state and `reset` as above, its `spec` field, and the inner toy's metrics and step info. The
/// toy has the fields `inner` (the perturbed toy), `rng` (a [`ChaCha8Rng`]) and `spec`.
macro_rules! delegate_to_inner {
    () => {
        fn save_state(&self) -> Option<Vec<u8>> {
            $crate::perturbed::save_state(&self.inner, &self.rng)
        }

        fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
            $crate::perturbed::load_state(&mut self.inner, &mut self.rng, bytes)
        }

        fn spec(&self) -> &EnvSpec {
            &self.spec
        }

        fn reset(&mut self, seed: Option<u64>, obs: &mut [f32]) {
            $crate::perturbed::reset(&mut self.inner, &mut self.rng, seed, obs);
        }

        fn episode_metrics(&self, out: &mut [f64]) {
            self.inner.episode_metrics(out);
        }

        fn step_info(&self, out: &mut [f64]) {
            self.inner.step_info(out);
        }
    };
}
pub(crate) use delegate_to_inner;
