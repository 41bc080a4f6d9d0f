//! Saving a toy's random generator in an environment snapshot (`Env::save_state`).

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use se_env::state::{StateReader, StateWriter};

pub fn write_rng(w: &mut StateWriter, rng: &ChaCha8Rng) {
    let pos = rng.get_word_pos();
    w.bytes(&rng.get_seed())
        .u64(rng.get_stream())
        .u64(pos as u64)
        .u64((pos >> 64) as u64);
}

pub fn read_rng(r: &mut StateReader<'_>) -> Result<ChaCha8Rng, String> {
    let seed: [u8; 32] = r
        .bytes()?
        .try_into()
        .map_err(|_| "bad generator seed".to_string())?;
    let mut rng = ChaCha8Rng::from_seed(seed);
    rng.set_stream(r.u64()?);
    let (lo, hi) = (r.u64()? as u128, r.u64()? as u128);
    rng.set_word_pos(lo | (hi << 64));
    Ok(rng)
}
