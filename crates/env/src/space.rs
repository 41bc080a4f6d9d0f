//! Observation and action spaces.

use serde::{Deserialize, Serialize};

/// A space of observations or actions.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(tag = "kind", rename_all = "lowercase")]
pub enum Space {
    /// A box of `low.len()` real values, each in `[low[i], high[i]]` (bounds may be infinite).
    Box { low: Vec<f32>, high: Vec<f32> },
    /// One of `n` choices, passed as a single value holding the index.
    Discrete { n: usize },
}

impl Space {
    /// A box with the same bounds on every coordinate.
    pub fn uniform_box(dim: usize, low: f32, high: f32) -> Space {
        Space::Box {
            low: vec![low; dim],
            high: vec![high; dim],
        }
    }

    /// How many `f32`s one element occupies in a flat buffer (1 for a discrete choice).
    pub fn flat_dim(&self) -> usize {
        match self {
            Space::Box { low, .. } => low.len(),
            Space::Discrete { .. } => 1,
        }
    }

    /// Clips `x` — one element or a batch of them, row after row — into the box in place; a
    /// discrete space is left as it is.
    pub fn clip(&self, x: &mut [f32]) {
        if let Space::Box { low, high } = self {
            for row in x.chunks_mut(low.len().max(1)) {
                for ((v, lo), hi) in row.iter_mut().zip(low).zip(high) {
                    *v = v.clamp(*lo, *hi);
                }
            }
        }
    }

    pub fn is_discrete(&self) -> bool {
        matches!(self, Space::Discrete { .. })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn clip_keeps_values_in_box() {
        let s = Space::Box {
            low: vec![-1.0, 0.0],
            high: vec![1.0, 2.0],
        };
        let mut x = [3.0, -5.0];
        s.clip(&mut x);
        assert_eq!(x, [1.0, 0.0]);
        assert_eq!(s.flat_dim(), 2);
        assert_eq!(Space::Discrete { n: 4 }.flat_dim(), 1);
    }

    #[test]
    fn clip_treats_a_batch_row_by_row() {
        let s = Space::Box {
            low: vec![-1.0, 0.0],
            high: vec![1.0, 2.0],
        };
        let mut batch = [3.0, -5.0, -4.0, 7.0, 0.5, 1.5];
        s.clip(&mut batch);
        assert_eq!(batch, [1.0, 0.0, -1.0, 2.0, 0.5, 1.5]);
    }
}
