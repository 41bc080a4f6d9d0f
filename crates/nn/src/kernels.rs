//! The elementwise loops of Adam, gradient clipping and the benchmark's reference learner path
//! (`bench::old_path`), compiled twice: once for the baseline x86-64 target (SSE2) and once
//! with AVX2+FMA enabled, chosen at run time.
//!
//! Both versions are the same Rust code, and Rust never contracts `a * b + c` into a fused
//! multiply-add on its own, so they produce bit-identical results; the AVX2 build only processes
//! eight lanes at a time instead of four.

use crate::activation::fast_tanh;

/// Runs `$body` (an expression using only safe code) through an AVX2+FMA-compiled function when
/// the CPU supports it, and through the baseline build otherwise.
macro_rules! dispatch {
    ($name:ident($($arg:ident: $ty:ty),*) $body:block) => {
        dispatch!($name($($arg: $ty),*) -> () $body);
    };
    ($name:ident($($arg:ident: $ty:ty),*) -> $ret:ty $body:block) => {
        pub fn $name($($arg: $ty),*) -> $ret {
            #[inline(always)]
            fn generic($($arg: $ty),*) -> $ret $body

            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2,fma")]
                unsafe fn wide($($arg: $ty),*) -> $ret {
                    generic($($arg),*)
                }
                if std::is_x86_feature_detected!("avx2") && std::is_x86_feature_detected!("fma") {
                    // SAFETY: the CPU supports the features `wide` was compiled for.
                    return unsafe { wide($($arg),*) };
                }
            }
            generic($($arg),*)
        }
    };
}

dispatch!(add_bias(rows: &mut [f32], bias: &[f32]) {
    for row in rows.chunks_exact_mut(bias.len()) {
        for (v, b) in row.iter_mut().zip(bias) {
            *v += b;
        }
    }
});

dispatch!(add_bias_tanh(rows: &mut [f32], bias: &[f32]) {
    for row in rows.chunks_exact_mut(bias.len()) {
        for (v, b) in row.iter_mut().zip(bias) {
            *v = fast_tanh(*v + b);
        }
    }
});

dispatch!(add_column_sums(rows: &[f32], sums: &mut [f32]) {
    for row in rows.chunks_exact(sums.len()) {
        for (s, v) in sums.iter_mut().zip(row) {
            *s += v;
        }
    }
});

dispatch!(times_tanh_derivative(delta: &mut [f32], output: &[f32]) {
    for (d, y) in delta.iter_mut().zip(output) {
        *d *= 1.0 - y * y;
    }
});

/// The per-step constants of an Adam update (see [`crate::Adam`] for the formula).
pub struct AdamCoefficients {
    pub beta1: f32,
    pub beta2: f32,
    pub eps: f32,
    /// `lr / (1 − β₁ᵗ)`.
    pub step_size: f32,
    /// `1 / √(1 − β₂ᵗ)`.
    pub inv_sqrt_correction2: f32,
}

dispatch!(adam_update(params: &mut [f32], grads: &[f32], first: &mut [f32], second: &mut [f32], c: &AdamCoefficients) {
    for (((p, g), m), v) in params.iter_mut().zip(grads).zip(first.iter_mut()).zip(second.iter_mut()) {
        *m = c.beta1 * *m + (1.0 - c.beta1) * g;
        *v = c.beta2 * *v + (1.0 - c.beta2) * g * g;
        *p -= c.step_size * *m / (v.sqrt() * c.inv_sqrt_correction2 + c.eps);
    }
});

/// Lanes of the f64 accumulator in [`sum_of_squares`].
const LANES: usize = 8;

// `Σ v²` in f64 with eight interleaved partial sums (a fixed order, so still deterministic) so
// that the loop vectorises; a single running sum would serialise on the addition latency.
dispatch!(sum_of_squares(values: &[f32]) -> f64 {
    let mut partial = [0.0f64; LANES];
    let chunks = values.chunks_exact(LANES);
    let tail = chunks.remainder();
    for chunk in chunks {
        for (p, v) in partial.iter_mut().zip(chunk) {
            *p += (*v as f64) * (*v as f64);
        }
    }
    let tail_sum: f64 = tail.iter().map(|v| (*v as f64) * (*v as f64)).sum();
    partial.iter().sum::<f64>() + tail_sum
});

dispatch!(scale(values: &mut [f32], factor: f32) {
    for v in values.iter_mut() {
        *v *= factor;
    }
});
