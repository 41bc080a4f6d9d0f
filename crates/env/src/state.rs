//! Snapshots of environment state ([`crate::Env::save_state`]): a minimal byte encoding, and
//! [`RngSnapshot`], the one way a ChaCha random generator is saved and restored (by envs and by
//! training checkpoints alike).
//!
//! The byte encoding is little-endian with no framing beyond what the writer puts in: an env
//! writes its fields in a fixed order and reads them back in the same order. Floats round-trip
//! bit for bit.

use rand_chacha::rand_core::SeedableRng;
use rand_chacha::ChaCha8Rng;
use serde::{Deserialize, Serialize};

/// Everything needed to continue a [`ChaCha8Rng`] exactly where it was: its seed, stream and
/// position in the stream. Serialisable (serde) and writable to a [`StateWriter`].
#[derive(Clone, Debug, PartialEq, Eq, Serialize, Deserialize)]
pub struct RngSnapshot {
    pub seed: [u8; 32],
    pub stream: u64,
    /// Position in the stream (in 32-bit words).
    pub word_pos: u128,
}

impl RngSnapshot {
    pub fn of(rng: &ChaCha8Rng) -> RngSnapshot {
        RngSnapshot {
            seed: rng.get_seed(),
            stream: rng.get_stream(),
            word_pos: rng.get_word_pos(),
        }
    }

    /// The generator, positioned where the snapshot was taken.
    pub fn restore(&self) -> ChaCha8Rng {
        let mut rng = ChaCha8Rng::from_seed(self.seed);
        rng.set_stream(self.stream);
        rng.set_word_pos(self.word_pos);
        rng
    }
}

/// Appends fields to a byte buffer.
#[derive(Default)]
pub struct StateWriter {
    bytes: Vec<u8>,
}

impl StateWriter {
    pub fn new() -> Self {
        Self::default()
    }
    pub fn u64(&mut self, v: u64) -> &mut Self {
        self.bytes.extend_from_slice(&v.to_le_bytes());
        self
    }
    pub fn f64(&mut self, v: f64) -> &mut Self {
        self.u64(v.to_bits())
    }
    pub fn f32s(&mut self, v: &[f32]) -> &mut Self {
        self.u64(v.len() as u64);
        v.iter()
            .for_each(|x| self.bytes.extend_from_slice(&x.to_le_bytes()));
        self
    }
    pub fn f64s(&mut self, v: &[f64]) -> &mut Self {
        self.u64(v.len() as u64);
        v.iter().for_each(|x| {
            self.f64(*x);
        });
        self
    }
    pub fn bool(&mut self, v: bool) -> &mut Self {
        self.bytes.push(v as u8);
        self
    }
    pub fn bytes(&mut self, v: &[u8]) -> &mut Self {
        self.u64(v.len() as u64);
        self.bytes.extend_from_slice(v);
        self
    }
    /// A random generator: seed bytes, stream, then the word position's low and high halves.
    pub fn rng(&mut self, rng: &ChaCha8Rng) -> &mut Self {
        let snap = RngSnapshot::of(rng);
        self.bytes(&snap.seed)
            .u64(snap.stream)
            .u64(snap.word_pos as u64)
            .u64((snap.word_pos >> 64) as u64)
    }
    pub fn finish(self) -> Vec<u8> {
        self.bytes
    }
}

/// Reads fields back in the order they were written.
pub struct StateReader<'a> {
    bytes: &'a [u8],
}

impl<'a> StateReader<'a> {
    pub fn new(bytes: &'a [u8]) -> Self {
        StateReader { bytes }
    }
    fn take(&mut self, n: usize) -> Result<&'a [u8], String> {
        if self.bytes.len() < n {
            return Err("saved environment state is truncated".to_string());
        }
        let (head, tail) = self.bytes.split_at(n);
        self.bytes = tail;
        Ok(head)
    }
    pub fn u64(&mut self) -> Result<u64, String> {
        Ok(u64::from_le_bytes(self.take(8)?.try_into().unwrap()))
    }
    pub fn f64(&mut self) -> Result<f64, String> {
        Ok(f64::from_bits(self.u64()?))
    }
    pub fn f32s(&mut self) -> Result<Vec<f32>, String> {
        let n = self.len()?;
        let raw = self.take(n * 4)?;
        Ok(raw
            .chunks(4)
            .map(|c| f32::from_le_bytes(c.try_into().unwrap()))
            .collect())
    }
    pub fn f64s(&mut self) -> Result<Vec<f64>, String> {
        let n = self.len()?;
        (0..n).map(|_| self.f64()).collect()
    }
    pub fn bool(&mut self) -> Result<bool, String> {
        Ok(self.take(1)?[0] != 0)
    }
    pub fn bytes(&mut self) -> Result<&'a [u8], String> {
        let n = self.len()?;
        self.take(n)
    }
    /// A random generator written by [`StateWriter::rng`].
    pub fn rng(&mut self) -> Result<ChaCha8Rng, String> {
        let seed: [u8; 32] = self
            .bytes()?
            .try_into()
            .map_err(|_| "saved random generator seed is not 32 bytes".to_string())?;
        let stream = self.u64()?;
        let (lo, hi) = (self.u64()? as u128, self.u64()? as u128);
        let snap = RngSnapshot {
            seed,
            stream,
            word_pos: lo | (hi << 64),
        };
        Ok(snap.restore())
    }
    fn len(&mut self) -> Result<usize, String> {
        let n = self.u64()? as usize;
        if n > self.bytes.len() {
            return Err("saved environment state is corrupt (length past the end)".to_string());
        }
        Ok(n)
    }
    /// Fails unless every byte was read (a state from a different env layout).
    pub fn finish(self) -> Result<(), String> {
        if self.bytes.is_empty() {
            Ok(())
        } else {
            Err("saved environment state has trailing bytes (written by another version?)".into())
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn round_trips_every_field_type() {
        let mut w = StateWriter::new();
        w.u64(7)
            .f64(-0.1)
            .f32s(&[1.5, f32::MIN_POSITIVE])
            .f64s(&[2.0])
            .bool(true)
            .bytes(b"ab");
        let bytes = w.finish();
        let mut r = StateReader::new(&bytes);
        assert_eq!(r.u64().unwrap(), 7);
        assert_eq!(r.f64().unwrap().to_bits(), (-0.1f64).to_bits());
        assert_eq!(r.f32s().unwrap(), vec![1.5, f32::MIN_POSITIVE]);
        assert_eq!(r.f64s().unwrap(), vec![2.0]);
        assert!(r.bool().unwrap());
        assert_eq!(r.bytes().unwrap(), b"ab");
        r.finish().unwrap();
        assert!(StateReader::new(&bytes[..5]).u64().is_err());
    }

    #[test]
    fn a_restored_generator_continues_the_same_stream() {
        use rand::Rng;
        let mut rng = ChaCha8Rng::seed_from_u64(3);
        rng.set_stream(5);
        let _: [u64; 7] = rng.random();
        let snap = RngSnapshot::of(&rng);
        let mut w = StateWriter::new();
        w.rng(&rng);
        let bytes = w.finish();
        let mut from_bytes = StateReader::new(&bytes).rng().unwrap();
        let mut from_snap = snap.restore();
        let next: u64 = rng.random();
        assert_eq!(from_bytes.random::<u64>(), next);
        assert_eq!(from_snap.random::<u64>(), next);
        let json = serde_json::to_string(&snap).unwrap();
        assert_eq!(serde_json::from_str::<RngSnapshot>(&json).unwrap(), snap);
    }
}
