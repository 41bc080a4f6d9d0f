//! A bounds-checked safe wrapper over `matrixmultiply::sgemm`, used only by the learner benchmark
//! (its reference rate and the learner path before the kernels of `dense`).
//!
//! Matrices are described by a slice plus row and column strides (in elements), exactly as
//! `matrixmultiply` takes them, so transposes cost nothing: `Aᵀ` is `A` with the strides swapped.

/// A read-only strided matrix view: element `(i, j)` is `data[i * row_stride + j * col_stride]`.
#[derive(Clone, Copy)]
pub struct MatRef<'a> {
    pub data: &'a [f32],
    pub row_stride: usize,
    pub col_stride: usize,
}

impl<'a> MatRef<'a> {
    /// A row-major `rows × cols` matrix.
    pub fn row_major(data: &'a [f32], cols: usize) -> Self {
        MatRef {
            data,
            row_stride: cols,
            col_stride: 1,
        }
    }

    /// The transpose of a row-major `rows × cols` matrix (so a `cols × rows` view).
    pub fn transposed(data: &'a [f32], cols: usize) -> Self {
        MatRef {
            data,
            row_stride: 1,
            col_stride: cols,
        }
    }

    fn fits(&self, rows: usize, cols: usize) -> bool {
        rows == 0
            || cols == 0
            || (rows - 1) * self.row_stride + (cols - 1) * self.col_stride < self.data.len()
    }
}

/// `C ← alpha·A·B + beta·C` with `A: m × k`, `B: k × n` and `C` row-major `m × n`.
///
/// With `beta = 0` the old contents of `C` are ignored (NaNs included), as BLAS specifies.
#[allow(clippy::too_many_arguments)]
pub fn sgemm(
    m: usize,
    k: usize,
    n: usize,
    alpha: f32,
    a: MatRef<'_>,
    b: MatRef<'_>,
    beta: f32,
    c: &mut [f32],
) {
    assert!(a.fits(m, k), "sgemm: A does not hold {m}×{k}");
    assert!(b.fits(k, n), "sgemm: B does not hold {k}×{n}");
    assert!(c.len() >= m * n, "sgemm: C does not hold {m}×{n}");
    // SAFETY: the asserts above guarantee every index matrixmultiply touches is inside the
    // slices; `c` is borrowed mutably so it cannot alias `a` or `b`.
    unsafe {
        matrixmultiply::sgemm(
            m,
            k,
            n,
            alpha,
            a.data.as_ptr(),
            a.row_stride as isize,
            a.col_stride as isize,
            b.data.as_ptr(),
            b.row_stride as isize,
            b.col_stride as isize,
            beta,
            c.as_mut_ptr(),
            n as isize,
            1,
        );
    }
}
