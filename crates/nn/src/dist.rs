//! Policy heads: diagonal Gaussians with a state-independent `log_std` (continuous actions) and
//! categoricals over logits (discrete actions). Every function works on row-major batches:
//! a batch of `B` rows of `d`-dimensional means is a `B·d` slice, one value per row is a `B` slice.
//! The batch size is taken from the per-row output slice. Categorical actions are stored as the
//! index in an `f32`, so both heads share one action buffer type.

use crate::random::standard_normal;

/// `ln(2π) / 2`.
const HALF_LN_TAU: f32 = 0.918_938_5;

/// `log N(a | mean, exp(log_std))` summed over the `d = log_std.len()` dimensions, one value per
/// row into `out` (length = batch).
pub fn gaussian_log_prob(mean: &[f32], log_std: &[f32], actions: &[f32], out: &mut [f32]) {
    let d = log_std.len();
    check_rows("gaussian_log_prob", mean, actions, d, out.len());
    let log_norm: f32 = log_std.iter().sum::<f32>() + d as f32 * HALF_LN_TAU;
    for ((m, a), o) in mean
        .chunks_exact(d)
        .zip(actions.chunks_exact(d))
        .zip(out.iter_mut())
    {
        let mut square = 0.0;
        for ((mi, ai), ls) in m.iter().zip(a).zip(log_std) {
            let z = (ai - mi) * (-ls).exp();
            square += z * z;
        }
        *o = -0.5 * square - log_norm;
    }
}

/// Backward of [`gaussian_log_prob`]. Given `grad_logp[b] = dL/dlogp[b]`, writes dL/dmean
/// (`batch × d`) into `grad_mean` (overwriting) and ACCUMULATES dL/dlog_std (`d`) into
/// `grad_log_std`.
pub fn gaussian_log_prob_backward(
    mean: &[f32],
    log_std: &[f32],
    actions: &[f32],
    grad_logp: &[f32],
    grad_mean: &mut [f32],
    grad_log_std: &mut [f32],
) {
    let d = log_std.len();
    check_rows(
        "gaussian_log_prob_backward",
        mean,
        actions,
        d,
        grad_logp.len(),
    );
    assert_eq!(
        grad_mean.len(),
        mean.len(),
        "gaussian_log_prob_backward: grad_mean length"
    );
    assert_eq!(
        grad_log_std.len(),
        d,
        "gaussian_log_prob_backward: grad_log_std length"
    );
    for (((m, a), g), gm) in mean
        .chunks_exact(d)
        .zip(actions.chunks_exact(d))
        .zip(grad_logp)
        .zip(grad_mean.chunks_exact_mut(d))
    {
        for i in 0..d {
            let diff = a[i] - m[i];
            let inv_var = (-2.0 * log_std[i]).exp();
            // d logp / d mean = (a − μ)/σ²;  d logp / d log σ = ((a − μ)/σ)² − 1.
            gm[i] = g * diff * inv_var;
            grad_log_std[i] += g * (diff * diff * inv_var - 1.0);
        }
    }
}

/// Entropy of the diagonal Gaussian, per sample: `Σ_i (½ + ½ln 2π + log_std_i)`.
/// Its derivative with respect to each `log_std_i` is 1.
pub fn gaussian_entropy(log_std: &[f32]) -> f32 {
    log_std.iter().map(|ls| 0.5 + HALF_LN_TAU + ls).sum()
}

/// Samples `out = mean + exp(log_std) · ε`, `ε ~ N(0, I)` by Box–Muller, row by row.
pub fn sample_gaussian(mean: &[f32], log_std: &[f32], rng: &mut impl rand::Rng, out: &mut [f32]) {
    let d = log_std.len();
    assert_eq!(out.len(), mean.len(), "sample_gaussian: out length");
    assert!(
        d > 0 && mean.len().is_multiple_of(d),
        "sample_gaussian: mean is not batch × d"
    );
    for (m, o) in mean.chunks_exact(d).zip(out.chunks_exact_mut(d)) {
        for i in 0..d {
            o[i] = m[i] + log_std[i].exp() * standard_normal(rng) as f32;
        }
    }
}

/// `mean + exp(log_std) · noise`, row by row (`noise` is standard normal, `batch × d`).
pub fn gaussian_from_noise(mean: &[f32], log_std: &[f32], noise: &[f32], out: &mut [f32]) {
    let d = log_std.len();
    assert!(
        out.len() == mean.len() && noise.len() == mean.len(),
        "gaussian_from_noise: lengths"
    );
    for ((m, e), o) in mean
        .chunks_exact(d)
        .zip(noise.chunks_exact(d))
        .zip(out.chunks_exact_mut(d))
    {
        for i in 0..d {
            o[i] = m[i] + log_std[i].exp() * e[i];
        }
    }
}

/// `log softmax(logits)[action]` per row (`n` logits per row; the action is its index as f32).
pub fn categorical_log_prob(logits: &[f32], n: usize, actions: &[f32], out: &mut [f32]) {
    check_categorical("categorical_log_prob", logits, n, out.len());
    assert_eq!(
        actions.len(),
        out.len(),
        "categorical_log_prob: one action per row"
    );
    for ((row, a), o) in logits.chunks_exact(n).zip(actions).zip(out.iter_mut()) {
        let index = action_index(*a, n);
        *o = row[index] - log_sum_exp(row);
    }
}

/// Entropy `−Σ p log p` of each row's softmax.
pub fn categorical_entropy(logits: &[f32], n: usize, out: &mut [f32]) {
    check_categorical("categorical_entropy", logits, n, out.len());
    for (row, o) in logits.chunks_exact(n).zip(out.iter_mut()) {
        let lse = log_sum_exp(row);
        *o = -row.iter().map(|z| p_log_p(z - lse)).sum::<f32>();
    }
}

/// dL/dlogits (overwriting `grad_logits`) given dL/dlogp and dL/dentropy per row.
///
/// `d logp_a / d z_k = 1[k = a] − p_k` and `d H / d z_k = −p_k (log p_k + H)`.
pub fn categorical_backward(
    logits: &[f32],
    n: usize,
    actions: &[f32],
    grad_logp: &[f32],
    grad_entropy: &[f32],
    grad_logits: &mut [f32],
) {
    let rows = grad_logp.len();
    check_categorical("categorical_backward", logits, n, rows);
    assert_eq!(
        actions.len(),
        rows,
        "categorical_backward: one action per row"
    );
    assert_eq!(
        grad_entropy.len(),
        rows,
        "categorical_backward: grad_entropy length"
    );
    assert_eq!(
        grad_logits.len(),
        logits.len(),
        "categorical_backward: grad_logits length"
    );
    for (b, (row, grad_row)) in logits
        .chunks_exact(n)
        .zip(grad_logits.chunks_exact_mut(n))
        .enumerate()
    {
        let index = action_index(actions[b], n);
        let lse = log_sum_exp(row);
        let entropy: f32 = -row.iter().map(|z| p_log_p(z - lse)).sum::<f32>();
        for (k, (z, g)) in row.iter().zip(grad_row.iter_mut()).enumerate() {
            let log_p = z - lse;
            let p = log_p.exp();
            let indicator = if k == index { 1.0 } else { 0.0 };
            // p·(log p + H) → 0 as p → 0 (a −∞ logit), written out so it is 0, not NaN.
            let entropy_term = if p > 0.0 { p * (log_p + entropy) } else { 0.0 };
            *g = grad_logp[b] * (indicator - p) - grad_entropy[b] * entropy_term;
        }
    }
}

/// Samples one index per row from `softmax(logits)` by inverting the CDF with one uniform.
pub fn sample_categorical(logits: &[f32], n: usize, rng: &mut impl rand::Rng, out: &mut [f32]) {
    check_categorical("sample_categorical", logits, n, out.len());
    for (row, o) in logits.chunks_exact(n).zip(out.iter_mut()) {
        let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
        let total: f64 = row.iter().map(|z| ((z - max) as f64).exp()).sum();
        let target = rng.random::<f64>() * total;
        let mut cumulative = 0.0;
        let mut chosen = n - 1;
        for (k, z) in row.iter().enumerate() {
            cumulative += ((z - max) as f64).exp();
            if target < cumulative {
                chosen = k;
                break;
            }
        }
        *o = chosen as f32;
    }
}

/// The most likely index per row (the first one on ties).
pub fn categorical_argmax(logits: &[f32], n: usize, out: &mut [f32]) {
    check_categorical("categorical_argmax", logits, n, out.len());
    for (row, o) in logits.chunks_exact(n).zip(out.iter_mut()) {
        let mut best = 0;
        for (k, z) in row.iter().enumerate() {
            if *z > row[best] {
                best = k;
            }
        }
        *o = best as f32;
    }
}

/// `p·log p` from `log p`, with its limit 0 at `p = 0` (a logit of −∞) instead of NaN.
fn p_log_p(log_p: f32) -> f32 {
    let p = log_p.exp();
    if p > 0.0 {
        p * log_p
    } else {
        0.0
    }
}

/// `log Σ exp(z)`, shifted by the maximum for stability.
fn log_sum_exp(row: &[f32]) -> f32 {
    let max = row.iter().copied().fold(f32::NEG_INFINITY, f32::max);
    max + row.iter().map(|z| (z - max).exp()).sum::<f32>().ln()
}

/// The action index stored in an f32; panics with a clear message when it is not one.
fn action_index(action: f32, n: usize) -> usize {
    assert!(
        action >= 0.0 && action < n as f32 && action.fract() == 0.0,
        "categorical action {action} is not an index in 0..{n}"
    );
    action as usize
}

fn check_rows(what: &str, mean: &[f32], actions: &[f32], d: usize, rows: usize) {
    assert_eq!(
        mean.len(),
        rows * d,
        "{what}: mean is not batch {rows} × d {d}"
    );
    assert_eq!(
        actions.len(),
        rows * d,
        "{what}: actions is not batch {rows} × d {d}"
    );
}

fn check_categorical(what: &str, logits: &[f32], n: usize, rows: usize) {
    assert!(n > 0, "{what}: need at least one category");
    assert_eq!(
        logits.len(),
        rows * n,
        "{what}: logits is not batch {rows} × n {n}"
    );
}
