//! [`Rows`]: the input of a forward or backward pass, either a dense row-major batch or rows
//! picked by index out of a larger buffer (a minibatch out of a rollout), read in place.
//!
//! Reading the picked rows where they lie, instead of first copying them into a minibatch
//! buffer and then again into the network's cache, is what lets the learner skip both copies:
//! the kernels read `A` one row (or one row segment) at a time anyway.

/// A batch of equally wide `f32` rows: `data` read row-major, all of it or the rows `indices`
/// names (in that order; an index may repeat).
#[derive(Clone, Copy, Debug)]
pub struct Rows<'a> {
    data: &'a [f32],
    width: usize,
    indices: Option<&'a [usize]>,
}

impl<'a> Rows<'a> {
    /// All of `data` as rows of `width` values. Panics if `width` is zero or does not divide
    /// `data.len()`.
    pub fn dense(data: &'a [f32], width: usize) -> Self {
        assert!(
            width > 0 && data.len().is_multiple_of(width),
            "Rows::dense: {} values are not whole rows of {width}",
            data.len()
        );
        Rows {
            data,
            width,
            indices: None,
        }
    }

    /// Rows `indices` of `data` (rows of `width` values). Panics if `width` is zero or an
    /// index names a row `data` does not hold.
    pub fn gathered(data: &'a [f32], width: usize, indices: &'a [usize]) -> Self {
        assert!(width > 0, "Rows::gathered: rows of width 0");
        let available = data.len() / width;
        if let Some(bad) = indices.iter().find(|&&i| i >= available) {
            panic!("Rows::gathered: row {bad} asked for, the data holds {available} rows");
        }
        Rows {
            data,
            width,
            indices: Some(indices),
        }
    }

    /// Number of rows.
    pub fn len(&self) -> usize {
        match self.indices {
            Some(indices) => indices.len(),
            None => self.data.len() / self.width,
        }
    }

    /// Whether there are no rows.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// Values per row.
    pub fn width(&self) -> usize {
        self.width
    }

    /// Row `index` of the batch.
    #[inline(always)]
    pub fn row(&self, index: usize) -> &'a [f32] {
        let start = self.start_of(index);
        &self.data[start..start + self.width]
    }

    /// Where row `index` of the batch starts in [`Rows::data`].
    #[inline(always)]
    pub(crate) fn start_of(&self, index: usize) -> usize {
        match self.indices {
            Some(indices) => indices[index] * self.width,
            None => index * self.width,
        }
    }

    /// The buffer the rows are read from.
    pub(crate) fn data(&self) -> &'a [f32] {
        self.data
    }

    /// The rows as one dense row-major vector (for tests and references).
    pub fn to_dense(&self) -> Vec<f32> {
        (0..self.len()).flat_map(|b| self.row(b)).copied().collect()
    }
}
