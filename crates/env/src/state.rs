//! A minimal byte encoding for environment snapshots ([`crate::Env::save_state`]).
//!
//! Little-endian, no framing beyond what the writer puts in: an env writes its fields in a
//! fixed order and reads them back in the same order. Floats round-trip bit for bit.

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
}
