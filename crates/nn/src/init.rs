//! Orthogonal weight initialisation, as `torch.nn.init.orthogonal_` does it: draw a Gaussian
//! matrix, orthonormalise it (QR with a positive diagonal, here by modified Gram–Schmidt in f64),
//! scale by a gain. A `rows × cols` matrix gets orthonormal columns when `rows ≥ cols` and
//! orthonormal rows otherwise, so `WᵀW = gain²·I` (tall) or `WWᵀ = gain²·I` (wide).

use crate::random::standard_normal;

/// Fills `out` (row-major `rows × cols`) with a scaled orthogonal matrix drawn from `rng`.
pub fn orthogonal(rows: usize, cols: usize, gain: f32, rng: &mut impl rand::Rng, out: &mut [f32]) {
    assert_eq!(
        out.len(),
        rows * cols,
        "orthogonal: buffer is not rows × cols"
    );
    if rows == 0 || cols == 0 {
        return;
    }
    // Work on the tall orientation: `long × short`, orthonormalising its `short` columns.
    let (long, short) = (rows.max(cols), rows.min(cols));
    // Column-major storage of the tall matrix: column j is q[j*long .. (j+1)*long].
    let mut q: Vec<f64> = (0..long * short).map(|_| standard_normal(rng)).collect();
    for j in 0..short {
        for i in 0..j {
            let (done, rest) = q.split_at_mut(j * long);
            let qi = &done[i * long..(i + 1) * long];
            let qj = &mut rest[..long];
            let dot: f64 = qi.iter().zip(qj.iter()).map(|(a, b)| a * b).sum();
            for (b, a) in qj.iter_mut().zip(qi) {
                *b -= dot * a;
            }
        }
        let qj = &mut q[j * long..(j + 1) * long];
        let norm = qj.iter().map(|v| v * v).sum::<f64>().sqrt();
        // A Gaussian matrix is full rank with probability one; guard anyway.
        let norm = if norm > 0.0 { norm } else { 1.0 };
        for v in qj.iter_mut() {
            *v /= norm;
        }
    }
    for r in 0..rows {
        for c in 0..cols {
            // Tall case: element (r, c) is row r of column c. Wide case: the transpose.
            let value = if rows >= cols {
                q[c * long + r]
            } else {
                q[r * long + c]
            };
            out[r * cols + c] = (value * gain as f64) as f32;
        }
    }
}
