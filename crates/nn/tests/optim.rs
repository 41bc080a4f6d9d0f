//! Adam against a hand-computed example, gradient-norm clipping, and the running normaliser
//! against two-pass statistics.

mod common;

use common::{rng, uniform};
use se_nn::{clip_grad_norm, Adam, NnError, RunningNorm, TensorMap};

fn to_map(tensors: Vec<(String, Vec<usize>, Vec<f32>)>) -> TensorMap {
    tensors.into_iter().map(|(n, s, d)| (n, (s, d))).collect()
}

#[test]
fn adam_matches_hand_computed_two_steps() {
    // β₁ 0.9, β₂ 0.999, ε 1e-5, lr 0.1. Step 1: m̂ = g, v̂ = g², so each parameter moves by
    // lr·g/(|g| + ε). Step 2 (g = [0.1, 0.2]): m = [0.055, −0.07], v = [2.5975e-4, 1.039e-3],
    // bias corrections 0.19 and 0.001999. Values below computed in f64 by hand from these.
    let mut adam = Adam::new(2);
    let mut params = [1.0f32, -2.0];
    adam.step(&mut params, &[0.5, -1.0], 0.1);
    assert!((params[0] as f64 - 0.900_002_0).abs() < 1e-6, "{params:?}");
    assert!((params[1] as f64 - -1.900_001_0).abs() < 1e-6, "{params:?}");
    adam.step(&mut params, &[0.1, 0.2], 0.1);
    assert!((params[0] as f64 - 0.819_700_13).abs() < 1e-6, "{params:?}");
    assert!((params[1] as f64 - -1.848_899_1).abs() < 1e-6, "{params:?}");
    assert_eq!(adam.steps(), 2);
}

#[test]
fn adam_state_round_trips_through_tensors_and_serde() {
    let mut r = rng(1);
    let mut adam = Adam::new(5);
    let mut params = uniform(5, 1.0, &mut r);
    for _ in 0..3 {
        adam.step(&mut params, &uniform(5, 1.0, &mut r), 0.01);
    }
    let map = to_map(adam.tensors("opt."));
    let mut restored = Adam::new(5);
    restored.load(&map, "opt.").unwrap();
    assert_eq!(restored, adam);
    let json = serde_json::to_string(&adam).unwrap();
    assert_eq!(serde_json::from_str::<Adam>(&json).unwrap(), adam);

    // The same next step from both.
    let g = uniform(5, 1.0, &mut r);
    let (mut p1, mut p2) = (params.clone(), params.clone());
    adam.step(&mut p1, &g, 0.01);
    restored.step(&mut p2, &g, 0.01);
    assert_eq!(p1, p2);

    let err = Adam::new(6).load(&map, "opt.").unwrap_err();
    assert!(
        matches!(err, NnError::ShapeMismatch { ref name, .. } if name == "opt.m"),
        "{err}"
    );
    let err = Adam::new(5).load(&map, "critic_opt.").unwrap_err();
    assert!(matches!(err, NnError::MissingTensor { .. }), "{err}");
    let mut bad = map.clone();
    bad.get_mut("opt.step").unwrap().1[0] = 1.5;
    let err = Adam::new(5).load(&bad, "opt.").unwrap_err();
    assert!(matches!(err, NnError::InvalidValue { .. }), "{err}");
}

#[test]
fn large_step_counts_survive_f32_storage() {
    let mut adam = Adam::new(1);
    let mut p = [0.0f32];
    adam.step(&mut p, &[1.0], 0.0);
    let mut map = to_map(adam.tensors(""));
    // 2^24 + 3 steps is not representable in one f32.
    map.insert("step".into(), (vec![2], vec![3.0, 1.0]));
    adam.load(&map, "").unwrap();
    assert_eq!(adam.steps(), (1 << 24) + 3);
    let again = to_map(adam.tensors(""));
    assert_eq!(again["step"].1, vec![3.0, 1.0]);
}

#[test]
fn clip_grad_norm_scales_all_buffers_jointly() {
    let mut a = vec![3.0f32, 4.0];
    let mut b = vec![12.0f32];
    let norm = clip_grad_norm(&mut [&mut a, &mut b], 6.5);
    assert!((norm - 13.0).abs() < 1e-6);
    let expected_scale = 6.5 / (13.0 + 1e-6);
    for (got, original) in a.iter().chain(&b).zip([3.0, 4.0, 12.0]) {
        assert!((*got as f64 - original * expected_scale).abs() < 1e-5);
    }
    let after: f32 = a.iter().chain(&b).map(|v| v * v).sum::<f32>().sqrt();
    assert!(after <= 6.5 + 1e-5);

    // Below the limit: untouched, norm still reported.
    let mut c = vec![0.3f32, -0.4];
    let norm = clip_grad_norm(&mut [&mut c], 1.0);
    assert!((norm - 0.5).abs() < 1e-6);
    assert_eq!(c, vec![0.3, -0.4]);
}

#[test]
fn running_norm_matches_two_pass_statistics() {
    let mut r = rng(2);
    let (rows, dim) = (1000, 3);
    let offsets = [5.0f32, -3.0, 0.0];
    let scales = [2.0f32, 0.1, 10.0];
    let x: Vec<f32> = (0..rows)
        .flat_map(|_| {
            (0..dim)
                .map(|i| offsets[i] + scales[i] * uniform(1, 1.0, &mut r)[0])
                .collect::<Vec<_>>()
        })
        .collect();
    let mut norm = RunningNorm::new(dim, 5.0);
    let mut start = 0;
    for batch in [1, 7, 100, 392, 500] {
        norm.update(&x[start * dim..(start + batch) * dim], batch);
        start += batch;
    }
    assert_eq!(start, rows);
    for i in 0..dim {
        let column: Vec<f64> = x.iter().skip(i).step_by(dim).map(|v| *v as f64).collect();
        let mean = column.iter().sum::<f64>() / rows as f64;
        let var = column.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / rows as f64;
        // The 1e-4 pseudo-count moves the statistics by ~1e-7 relative.
        assert!(
            (norm.mean()[i] - mean).abs() < 1e-6 * (1.0 + mean.abs()),
            "mean {i}"
        );
        assert!(
            (norm.var()[i] - var).abs() < 1e-5 * var.max(1.0),
            "var {i}: {} vs {var}",
            norm.var()[i]
        );
    }
    assert!((norm.count() - (rows as f64 + 1e-4)).abs() < 1e-9);

    // Normalised data has mean ≈ 0 and variance ≈ 1; outliers clip to ±5.
    let mut out = vec![0.0; x.len()];
    norm.normalize(&x, &mut out);
    for i in 0..dim {
        let z: Vec<f64> = out.iter().skip(i).step_by(dim).map(|v| *v as f64).collect();
        let m = z.iter().sum::<f64>() / rows as f64;
        let v = z.iter().map(|a| (a - m).powi(2)).sum::<f64>() / rows as f64;
        assert!(
            m.abs() < 1e-4 && (v - 1.0).abs() < 1e-3,
            "dim {i}: mean {m} var {v}"
        );
    }
    let mut far = vec![0.0; dim];
    norm.normalize(&[1e6, -1e6, 0.0], &mut far);
    assert_eq!(&far[..2], &[5.0, -5.0]);

    let json = serde_json::to_string(&norm).unwrap();
    assert_eq!(serde_json::from_str::<RunningNorm>(&json).unwrap(), norm);
    let mut restored = RunningNorm::new(dim, 5.0);
    restored
        .load(&to_map(norm.tensors("obs.")), "obs.")
        .unwrap();
    for i in 0..dim {
        assert!((restored.mean()[i] - norm.mean()[i]).abs() < 1e-5 * (1.0 + norm.mean()[i].abs()));
    }
}

#[test]
fn clip_grad_norm_on_long_buffers_matches_a_plain_f64_sum() {
    let mut r = rng(3);
    let mut a = uniform(1003, 2.0, &mut r);
    let mut b = uniform(17, 2.0, &mut r);
    let expected = a
        .iter()
        .chain(&b)
        .map(|v| (*v as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    let norm = clip_grad_norm(&mut [&mut a, &mut b], 1.0);
    assert!(((norm as f64) - expected).abs() < 1e-6 * expected);
    let after = a
        .iter()
        .chain(&b)
        .map(|v| (*v as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!((after - 1.0).abs() < 1e-5, "norm after clipping {after}");
}
