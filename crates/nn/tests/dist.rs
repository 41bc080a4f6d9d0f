//! Policy heads against f64 references and central differences, sampling statistics, and a
//! PPO clipped-surrogate loss checked end to end through Mlp + Gaussian head.

mod common;

use common::{assert_close, rng, uniform, ReferenceMlp};
use se_nn::{dist, Activation, Mlp, MlpCache, Rows};

fn gaussian_log_prob_f64(mean: &[f64], log_std: &[f64], actions: &[f64]) -> Vec<f64> {
    let d = log_std.len();
    mean.chunks(d)
        .zip(actions.chunks(d))
        .map(|(m, a)| {
            (0..d)
                .map(|i| {
                    let z = (a[i] - m[i]) / log_std[i].exp();
                    -0.5 * z * z - log_std[i] - 0.5 * (2.0 * std::f64::consts::PI).ln()
                })
                .sum()
        })
        .collect()
}

fn widen(v: &[f32]) -> Vec<f64> {
    v.iter().map(|x| *x as f64).collect()
}

#[test]
fn gaussian_log_prob_and_entropy_match_formulas() {
    let mut r = rng(1);
    let (batch, d) = (7, 3);
    let mean = uniform(batch * d, 1.0, &mut r);
    let log_std = vec![-0.5, 0.0, 0.7];
    let actions = uniform(batch * d, 2.0, &mut r);
    let mut out = vec![0.0; batch];
    dist::gaussian_log_prob(&mean, &log_std, &actions, &mut out);
    let reference = gaussian_log_prob_f64(&widen(&mean), &widen(&log_std), &widen(&actions));
    for (a, b) in out.iter().zip(&reference) {
        assert!((*a as f64 - b).abs() < 1e-5, "{a} vs {b}");
    }
    // Entropy of N(μ, σ²) is ½ ln(2πeσ²) per dimension.
    let expected: f64 = log_std
        .iter()
        .map(|ls| 0.5 * (2.0 * std::f64::consts::PI * std::f64::consts::E).ln() + *ls as f64)
        .sum();
    assert!((dist::gaussian_entropy(&log_std) as f64 - expected).abs() < 1e-6);
}

#[test]
fn gaussian_backward_matches_finite_differences() {
    let mut r = rng(2);
    let (batch, d) = (6, 2);
    let mean = uniform(batch * d, 1.0, &mut r);
    let log_std = vec![-0.3, 0.4];
    let actions = uniform(batch * d, 2.0, &mut r);
    let grad_logp = uniform(batch, 1.0, &mut r);
    let mut grad_mean = vec![f32::NAN; batch * d]; // overwritten
    let mut grad_log_std = vec![0.25, -0.5]; // accumulated onto
    dist::gaussian_log_prob_backward(
        &mean,
        &log_std,
        &actions,
        &grad_logp,
        &mut grad_mean,
        &mut grad_log_std,
    );

    let loss = |m: &[f64], ls: &[f64]| -> f64 {
        gaussian_log_prob_f64(m, ls, &widen(&actions))
            .iter()
            .zip(&grad_logp)
            .map(|(l, g)| l * *g as f64)
            .sum()
    };
    let (m0, ls0) = (widen(&mean), widen(&log_std));
    let h = 1e-6;
    let numeric_mean: Vec<f64> = (0..m0.len())
        .map(|i| {
            let (mut up, mut down) = (m0.clone(), m0.clone());
            up[i] += h;
            down[i] -= h;
            (loss(&up, &ls0) - loss(&down, &ls0)) / (2.0 * h)
        })
        .collect();
    let numeric_log_std: Vec<f64> = (0..d)
        .map(|i| {
            let (mut up, mut down) = (ls0.clone(), ls0.clone());
            up[i] += h;
            down[i] -= h;
            (loss(&m0, &up) - loss(&m0, &down)) / (2.0 * h)
        })
        .collect();
    assert_close("dmean", &grad_mean, &numeric_mean, 1e-5, 1e-4);
    let accumulated: Vec<f32> = grad_log_std
        .iter()
        .zip([0.25, -0.5])
        .map(|(g, s)| g - s)
        .collect();
    assert_close("dlog_std", &accumulated, &numeric_log_std, 1e-5, 1e-4);
}

fn log_softmax_f64(row: &[f64]) -> Vec<f64> {
    let max = row.iter().copied().fold(f64::NEG_INFINITY, f64::max);
    let lse = max + row.iter().map(|z| (z - max).exp()).sum::<f64>().ln();
    row.iter().map(|z| z - lse).collect()
}

#[test]
fn categorical_log_prob_entropy_and_backward() {
    let mut r = rng(3);
    let (batch, n) = (5, 4);
    let logits = uniform(batch * n, 2.0, &mut r);
    let actions: Vec<f32> = vec![0.0, 3.0, 1.0, 2.0, 3.0];
    let grad_logp = uniform(batch, 1.0, &mut r);
    let grad_entropy = uniform(batch, 1.0, &mut r);

    let mut logp = vec![0.0; batch];
    let mut entropy = vec![0.0; batch];
    dist::categorical_log_prob(&logits, n, &actions, &mut logp);
    dist::categorical_entropy(&logits, n, &mut entropy);
    let per_row = |z: &[f64]| -> Vec<(f64, f64)> {
        z.chunks(n)
            .zip(&actions)
            .map(|(row, a)| {
                let lp = log_softmax_f64(row);
                let h = -lp.iter().map(|l| l.exp() * l).sum::<f64>();
                (lp[*a as usize], h)
            })
            .collect()
    };
    let z0 = widen(&logits);
    for (b, (lp, h)) in per_row(&z0).into_iter().enumerate() {
        assert!((logp[b] as f64 - lp).abs() < 1e-5);
        assert!((entropy[b] as f64 - h).abs() < 1e-5);
    }

    let loss = |z: &[f64]| -> f64 {
        per_row(z)
            .iter()
            .enumerate()
            .map(|(b, (lp, h))| grad_logp[b] as f64 * lp + grad_entropy[b] as f64 * h)
            .sum()
    };
    let h = 1e-6;
    let numeric: Vec<f64> = (0..z0.len())
        .map(|i| {
            let (mut up, mut down) = (z0.clone(), z0.clone());
            up[i] += h;
            down[i] -= h;
            (loss(&up) - loss(&down)) / (2.0 * h)
        })
        .collect();
    let mut grad_logits = vec![f32::NAN; batch * n];
    dist::categorical_backward(
        &logits,
        n,
        &actions,
        &grad_logp,
        &grad_entropy,
        &mut grad_logits,
    );
    assert_close("dlogits", &grad_logits, &numeric, 1e-5, 1e-4);

    // Each part alone, too (the logp part with zero entropy weight and vice versa).
    let zeros = vec![0.0; batch];
    let mut only_logp = vec![0.0; batch * n];
    dist::categorical_backward(&logits, n, &actions, &grad_logp, &zeros, &mut only_logp);
    let mut only_entropy = vec![0.0; batch * n];
    dist::categorical_backward(
        &logits,
        n,
        &actions,
        &zeros,
        &grad_entropy,
        &mut only_entropy,
    );
    for i in 0..grad_logits.len() {
        assert!((only_logp[i] + only_entropy[i] - grad_logits[i]).abs() < 1e-6);
    }
    // Softmax gradients sum to zero over each row.
    for row in only_logp.chunks(n).chain(only_entropy.chunks(n)) {
        assert!(row.iter().sum::<f32>().abs() < 1e-6);
    }
}

#[test]
fn gaussian_samples_have_the_right_moments() {
    let mut r = rng(4);
    let rows = 20_000;
    let mean: Vec<f32> = (0..rows).flat_map(|_| [1.5f32, -2.0]).collect();
    let log_std = [0.0f32, (0.5f32).ln()];
    let mut out = vec![0.0; rows * 2];
    dist::sample_gaussian(&mean, &log_std, &mut r, &mut out);
    for (dim, (mu, sigma)) in [(1.5f64, 1.0f64), (-2.0, 0.5)].into_iter().enumerate() {
        let xs: Vec<f64> = out.iter().skip(dim).step_by(2).map(|v| *v as f64).collect();
        let m = xs.iter().sum::<f64>() / rows as f64;
        let s = (xs.iter().map(|x| (x - m).powi(2)).sum::<f64>() / rows as f64).sqrt();
        // Standard errors: σ/√n ≈ 0.007 and σ/√(2n) ≈ 0.005; allow 5 of them.
        assert!(
            (m - mu).abs() < 5.0 * sigma / (rows as f64).sqrt(),
            "mean {m} vs {mu}"
        );
        assert!(
            (s - sigma).abs() < 5.0 * sigma / (2.0 * rows as f64).sqrt(),
            "std {s} vs {sigma}"
        );
    }
}

#[test]
fn categorical_sampling_frequencies_and_argmax() {
    let mut r = rng(5);
    let rows = 30_000;
    let row_logits = [0.0f32, 1.0, -1.0];
    let logits: Vec<f32> = (0..rows).flat_map(|_| row_logits).collect();
    let mut samples = vec![0.0; rows];
    dist::sample_categorical(&logits, 3, &mut r, &mut samples);
    let probs = log_softmax_f64(&widen(&row_logits))
        .iter()
        .map(|l| l.exp())
        .collect::<Vec<_>>();
    for (k, p) in probs.iter().enumerate() {
        let freq = samples.iter().filter(|s| **s == k as f32).count() as f64 / rows as f64;
        let se = (p * (1.0 - p) / rows as f64).sqrt();
        assert!((freq - p).abs() < 5.0 * se, "category {k}: {freq} vs {p}");
    }
    let mut best = vec![0.0; 2];
    dist::categorical_argmax(&[0.1, 0.3, 0.2, 5.0, 5.0, -1.0], 3, &mut best);
    assert_eq!(best, vec![1.0, 0.0]);
}

/// PPO clipped surrogate with entropy bonus, computed in f64 from a mean network and log_std.
fn ppo_loss(
    means: &[f64],
    log_std: &[f64],
    actions: &[f32],
    old_logp: &[f32],
    advantages: &[f32],
    clip: f64,
    ent_coef: f64,
) -> f64 {
    let logp = gaussian_log_prob_f64(means, log_std, &widen(actions));
    let batch = logp.len() as f64;
    let surrogate: f64 = logp
        .iter()
        .zip(old_logp)
        .zip(advantages)
        .map(|((lp, old), a)| {
            let ratio = (lp - *old as f64).exp();
            let a = *a as f64;
            (ratio * a).min(ratio.clamp(1.0 - clip, 1.0 + clip) * a)
        })
        .sum::<f64>()
        / batch;
    let entropy: f64 = log_std
        .iter()
        .map(|ls| 0.5 + 0.5 * (2.0 * std::f64::consts::PI).ln() + ls)
        .sum();
    -surrogate - ent_coef * entropy
}

#[test]
fn ppo_surrogate_gradient_through_mlp_and_gaussian_head() {
    let (obs_dim, act_dim, batch) = (5, 2, 8);
    let (clip, ent_coef) = (0.2f32, 0.01f32);
    let mut r = rng(6);
    let mut actor = Mlp::new(
        &[obs_dim, 16, 16, act_dim],
        Activation::Tanh,
        2f32.sqrt(),
        1.0,
        &mut r,
    );
    for p in actor.params_mut().iter_mut() {
        *p += 0.05; // non-zero biases
    }
    let log_std = vec![-0.2f32, 0.3];
    let obs = uniform(batch * obs_dim, 1.0, &mut r);
    let actions = uniform(batch * act_dim, 1.0, &mut r);
    let advantages = vec![1.3f32, -0.7, -0.9, 1.1, -1.2, 0.8, 0.5, -0.6];

    // Old log-probs shifted so ratios cycle through 0.6, 1.0, 1.1 and 1.6: with the advantages'
    // signs, rows 3 and 4 sit on the clipped branch, the rest on the unclipped one, none near a
    // clip boundary.
    let mut cache = MlpCache::new();
    let mean = actor.forward(&obs, batch, &mut cache).to_vec();
    let mut logp = vec![0.0; batch];
    dist::gaussian_log_prob(&mean, &log_std, &actions, &mut logp);
    let log_ratios = [0.6f32.ln(), 0.0, 1.1f32.ln(), 1.6f32.ln()];
    let old_logp: Vec<f32> = (0..batch).map(|b| logp[b] - log_ratios[b % 4]).collect();

    // Analytic gradient through the crate.
    let mut grad_logp = vec![0.0; batch];
    for b in 0..batch {
        let ratio = (logp[b] - old_logp[b]).exp();
        let a = advantages[b];
        let unclipped_is_min = ratio * a <= ratio.clamp(1.0 - clip, 1.0 + clip) * a;
        grad_logp[b] = if unclipped_is_min {
            -a * ratio / batch as f32
        } else {
            0.0
        };
    }
    let on_clipped_branch: Vec<usize> = (0..batch).filter(|b| grad_logp[*b] == 0.0).collect();
    assert_eq!(on_clipped_branch, vec![3, 4]);
    let mut grad_mean = vec![0.0; batch * act_dim];
    let mut grad_log_std = vec![-ent_coef; act_dim]; // d(−ent_coef·H)/dlog_std
    dist::gaussian_log_prob_backward(
        cache.output(),
        &log_std,
        &actions,
        &grad_logp,
        &mut grad_mean,
        &mut grad_log_std,
    );
    let mut grads = vec![0.0; actor.num_params()];
    actor.backward(
        Rows::dense(&obs, obs_dim),
        &mut cache,
        &grad_mean,
        &mut grads,
    );

    // Numeric gradient of the f64 loss.
    let reference = ReferenceMlp::of(&actor);
    let ls64 = widen(&log_std);
    let loss_of_means = |m: &[f64]| {
        ppo_loss(
            m,
            &ls64,
            &actions,
            &old_logp,
            &advantages,
            clip as f64,
            ent_coef as f64,
        )
    };
    let numeric = reference.numeric_gradient(&obs, batch, 1e-6, loss_of_means);
    assert_close("ppo dparams", &grads, &numeric, 1e-5, 1e-3);

    let means = reference.forward(&obs, batch);
    let h = 1e-6;
    let numeric_log_std: Vec<f64> = (0..act_dim)
        .map(|i| {
            let (mut up, mut down) = (ls64.clone(), ls64.clone());
            up[i] += h;
            down[i] -= h;
            let f = |ls: &[f64]| {
                ppo_loss(
                    &means,
                    ls,
                    &actions,
                    &old_logp,
                    &advantages,
                    clip as f64,
                    ent_coef as f64,
                )
            };
            (f(&up) - f(&down)) / (2.0 * h)
        })
        .collect();
    assert_close("ppo dlog_std", &grad_log_std, &numeric_log_std, 1e-5, 1e-3);
}

#[test]
fn categorical_with_an_impossible_action_stays_finite() {
    // A −∞ logit (a masked action) has probability 0: entropy and gradients must not be NaN.
    let logits = [0.5f32, f32::NEG_INFINITY, -0.5];
    let mut entropy = [0.0];
    dist::categorical_entropy(&logits, 3, &mut entropy);
    let p0 = 1.0 / (1.0 + (-1.0f64).exp());
    let expected = -(p0 * p0.ln() + (1.0 - p0) * (1.0 - p0).ln());
    assert!(
        (entropy[0] as f64 - expected).abs() < 1e-6,
        "{entropy:?} vs {expected}"
    );
    let mut grad = [0.0; 3];
    dist::categorical_backward(&logits, 3, &[0.0], &[1.0], &[1.0], &mut grad);
    assert!(grad.iter().all(|g| g.is_finite()), "{grad:?}");
    assert_eq!(grad[1], 0.0);
}
