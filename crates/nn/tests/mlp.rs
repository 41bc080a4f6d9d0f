//! Mlp forward/backward against an independent f64 reference and its finite differences,
//! accumulation semantics, cache reuse, determinism, orthogonal init and tensor round trips.

mod common;

use common::{assert_close, rng, uniform, ReferenceMlp};
use se_nn::{orthogonal, Activation, Isa, Mlp, MlpCache, NnError, Rows, TensorMap};

const SHAPES: &[(&[usize], usize)] = &[
    (&[3, 5, 2], 4),
    (&[7, 6, 6, 3], 5),
    (&[4, 1], 3),
    (&[2, 8, 8, 8, 1], 6),
    // Widths past one kernel panel (16) and a batch past one register tile (6).
    (&[19, 17, 33, 2], 13),
];

/// Random network with non-zero biases and larger weights so every layer matters.
fn random_mlp(sizes: &[usize], act: Activation, seed: u64) -> Mlp {
    let mut r = rng(seed);
    let mut mlp = Mlp::new(sizes, act, 1.2, 0.8, &mut r);
    let biases = uniform(mlp.num_params(), 0.3, &mut r);
    // Perturb everything (weights and biases) a little so biases are not all zero.
    for (p, b) in mlp.params_mut().iter_mut().zip(biases) {
        *p += b;
    }
    mlp
}

#[test]
fn forward_matches_f64_reference() {
    for act in [Activation::Tanh, Activation::Relu] {
        for (index, (sizes, batch)) in SHAPES.iter().enumerate() {
            let mlp = random_mlp(sizes, act, 10 + index as u64);
            let x = uniform(batch * sizes[0], 1.5, &mut rng(99));
            let mut cache = MlpCache::new();
            let y = mlp.forward(&x, *batch, &mut cache).to_vec();
            let reference = ReferenceMlp::of(&mlp).forward(&x, *batch);
            assert_eq!(y.len(), batch * sizes[sizes.len() - 1]);
            assert_eq!(cache.output(), y.as_slice());
            for (a, b) in y.iter().zip(&reference) {
                assert!(
                    (*a as f64 - b).abs() < 1e-5,
                    "{act:?} {sizes:?}: {a} vs {b}"
                );
            }
        }
    }
}

/// Loss `Σ c·y` with fixed random `c`, so dL/dy = c.
fn linear_loss(weights: &[f32]) -> impl Fn(&[f64]) -> f64 + '_ {
    move |y: &[f64]| y.iter().zip(weights).map(|(y, c)| y * *c as f64).sum()
}

#[test]
fn backward_matches_finite_differences_on_every_instruction_set() {
    for isa in Isa::supported() {
        for act in [Activation::Tanh, Activation::Relu] {
            for (index, (sizes, batch)) in SHAPES.iter().enumerate() {
                let mlp = random_mlp(sizes, act, 20 + index as u64);
                let mut r = rng(200 + index as u64);
                let x = uniform(batch * sizes[0], 1.5, &mut r);
                let grad_out = uniform(batch * sizes[sizes.len() - 1], 1.0, &mut r);
                let mut cache = MlpCache::with_isa(isa).unwrap();
                mlp.forward(&x, *batch, &mut cache);
                let mut grads = vec![0.0; mlp.num_params()];
                mlp.backward(Rows::dense(&x, sizes[0]), &mut cache, &grad_out, &mut grads);
                let numeric = ReferenceMlp::of(&mlp).numeric_gradient(
                    &x,
                    *batch,
                    1e-6,
                    linear_loss(&grad_out),
                );
                let what = format!("{isa:?} {act:?} {sizes:?}");
                assert_close(&what, &grads, &numeric, 1e-4, 1e-3);
            }
        }
    }
}

#[test]
fn rows_read_by_index_give_the_gathered_copy_s_results() {
    let sizes = [19, 17, 33, 2];
    let mlp = random_mlp(&sizes, Activation::Tanh, 50);
    let mut r = rng(51);
    let buffer = uniform(40 * 19, 1.0, &mut r);
    let indices = [3usize, 39, 0, 17, 17, 8, 21, 5, 30];
    let picked = Rows::gathered(&buffer, 19, &indices);
    let copy = picked.to_dense();
    let g = uniform(indices.len() * 2, 1.0, &mut r);
    let run = |input: Rows<'_>| {
        let mut cache = MlpCache::new();
        let y = mlp.forward_rows(input, &mut cache).to_vec();
        let mut grads = vec![0.0; mlp.num_params()];
        mlp.backward(input, &mut cache, &g, &mut grads);
        (y, grads)
    };
    assert_eq!(run(picked), run(Rows::dense(&copy, 19)));
}

#[test]
fn changed_parameters_reach_the_packed_weights() {
    // Forward, change every parameter through params_mut, forward again: the second forward
    // must use the new weights (the kernels read a packed copy made when the guard drops).
    let sizes = [19, 17, 33, 2];
    let mut mlp = random_mlp(&sizes, Activation::Tanh, 60);
    let x = uniform(7 * 19, 1.0, &mut rng(61));
    let mut cache = MlpCache::new();
    let before = mlp.forward(&x, 7, &mut cache).to_vec();
    let shift = uniform(mlp.num_params(), 0.2, &mut rng(62));
    mlp.params_mut()
        .iter_mut()
        .zip(&shift)
        .for_each(|(p, s)| *p += s);
    let after = mlp.forward(&x, 7, &mut cache).to_vec();
    let reference = ReferenceMlp::of(&mlp).forward(&x, 7);
    assert_ne!(before, after);
    for (a, b) in after.iter().zip(&reference) {
        assert!((*a as f64 - b).abs() < 1e-5, "{a} vs {b}");
    }
    // A single weight changed makes its way through too (its output moves).
    let first_weight_output = |mlp: &Mlp, cache: &mut MlpCache| mlp.forward(&x, 7, cache)[0];
    let y0 = first_weight_output(&mlp, &mut cache);
    mlp.params_mut()[0] += 1.0;
    assert_ne!(first_weight_output(&mlp, &mut cache), y0);
}

#[test]
fn an_instruction_set_this_cpu_lacks_is_an_error() {
    for isa in Isa::ALL {
        assert_eq!(MlpCache::with_isa(isa).is_ok(), isa.is_supported());
    }
    assert!(Isa::best().is_supported());
}

#[test]
fn backward_accumulates_into_grads() {
    let sizes = [5, 7, 4, 3];
    let mlp = random_mlp(&sizes, Activation::Tanh, 3);
    let mut r = rng(4);
    let (batch_a, batch_b) = (6, 9);
    let x_a = uniform(batch_a * 5, 1.0, &mut r);
    let x_b = uniform(batch_b * 5, 1.0, &mut r);
    let g_a = uniform(batch_a * 3, 1.0, &mut r);
    let g_b = uniform(batch_b * 3, 1.0, &mut r);
    let start = uniform(mlp.num_params(), 1.0, &mut r);

    let alone = |x: &[f32], g: &[f32], batch: usize| {
        let mut cache = MlpCache::new();
        mlp.forward(x, batch, &mut cache);
        let mut grads = vec![0.0; mlp.num_params()];
        mlp.backward(Rows::dense(x, 5), &mut cache, g, &mut grads);
        grads
    };
    let grad_a = alone(&x_a, &g_a, batch_a);
    let grad_b = alone(&x_b, &g_b, batch_b);

    // Two backward calls through one (reused) cache onto a non-zero buffer.
    let mut cache = MlpCache::new();
    let mut grads = start.clone();
    mlp.forward(&x_a, batch_a, &mut cache);
    mlp.backward(Rows::dense(&x_a, 5), &mut cache, &g_a, &mut grads);
    mlp.forward(&x_b, batch_b, &mut cache);
    mlp.backward(Rows::dense(&x_b, 5), &mut cache, &g_b, &mut grads);
    for i in 0..grads.len() {
        let expected = start[i] + grad_a[i] + grad_b[i];
        assert!(
            (grads[i] - expected).abs() < 1e-5,
            "param {i}: {} vs {expected}",
            grads[i]
        );
    }

    // And the gradient of the concatenated batch is the sum of the parts.
    let x_ab = [x_a.clone(), x_b.clone()].concat();
    let g_ab = [g_a.clone(), g_b.clone()].concat();
    let grad_ab = alone(&x_ab, &g_ab, batch_a + batch_b);
    for i in 0..grad_ab.len() {
        assert!(
            (grad_ab[i] - grad_a[i] - grad_b[i]).abs() < 1e-5,
            "param {i}"
        );
    }
}

#[test]
fn results_are_bit_identical_and_cache_reuse_is_transparent() {
    // Large enough that matrixmultiply may split work across threads.
    let sizes = [296, 64, 64, 2];
    let mlp = Mlp::new(&sizes, Activation::Tanh, 2f32.sqrt(), 1.0, &mut rng(5));
    let mut r = rng(6);
    let x_big = uniform(512 * 296, 1.0, &mut r);
    let x = uniform(300 * 296, 1.0, &mut r);
    let g = uniform(300 * 2, 1.0, &mut r);
    let run = |cache: &mut MlpCache| {
        let y = mlp.forward(&x, 300, cache).to_vec();
        let mut grads = vec![0.0; mlp.num_params()];
        mlp.backward(Rows::dense(&x, 296), cache, &g, &mut grads);
        (y, grads)
    };
    let fresh = run(&mut MlpCache::new());
    let mut warmed = MlpCache::new();
    mlp.forward(&x_big, 512, &mut warmed);
    let reused = run(&mut warmed);
    let again = run(&mut warmed);
    assert_eq!(warmed.output().len(), 300 * 2);
    for other in [&reused, &again] {
        assert!(fresh
            .0
            .iter()
            .zip(&other.0)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
        assert!(fresh
            .1
            .iter()
            .zip(&other.1)
            .all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}

/// `MᵀM` for row-major `rows × cols` M (a `cols × cols` matrix), in f64.
fn gram_of_columns(m: &[f32], rows: usize, cols: usize) -> Vec<f64> {
    let mut gram = vec![0.0; cols * cols];
    for i in 0..cols {
        for j in 0..cols {
            gram[i * cols + j] = (0..rows)
                .map(|r| m[r * cols + i] as f64 * m[r * cols + j] as f64)
                .sum();
        }
    }
    gram
}

fn assert_scaled_identity(gram: &[f64], n: usize, gain: f32) {
    let g2 = (gain as f64).powi(2);
    for i in 0..n {
        for j in 0..n {
            let expected = if i == j { g2 } else { 0.0 };
            let v = gram[i * n + j];
            assert!(
                (v - expected).abs() < 1e-5 * g2.max(1.0),
                "({i},{j}): {v} vs {expected}"
            );
        }
    }
}

#[test]
fn orthogonal_init_is_orthogonal_with_gain() {
    let mut r = rng(8);
    for (rows, cols, gain) in [(64, 64, 2f32.sqrt()), (128, 16, 1.0), (9, 3, 0.01)] {
        let mut w = vec![0.0; rows * cols];
        orthogonal(rows, cols, gain, &mut r, &mut w);
        assert_scaled_identity(&gram_of_columns(&w, rows, cols), cols, gain);
    }
    // Wide: rows are orthonormal, W Wᵀ = gain² I, i.e. the Gram of the transpose's columns.
    let (rows, cols, gain) = (2, 64, 0.5f32);
    let mut w = vec![0.0; rows * cols];
    orthogonal(rows, cols, gain, &mut r, &mut w);
    let transposed: Vec<f32> = (0..cols * rows)
        .map(|k| w[(k % rows) * cols + k / rows])
        .collect();
    assert_scaled_identity(&gram_of_columns(&transposed, cols, rows), rows, gain);

    // Through Mlp::new: square hidden layer gets hidden_gain, biases are zero.
    let mlp = Mlp::new(&[8, 32, 32, 1], Activation::Tanh, 2f32.sqrt(), 0.01, &mut r);
    let tensors = mlp.tensors();
    let (_, shape, hidden) = &tensors[2];
    assert_eq!(shape, &vec![32, 32]);
    assert_scaled_identity(&gram_of_columns(hidden, 32, 32), 32, 2f32.sqrt());
    let (_, _, out_w) = &tensors[4];
    let norm: f64 = out_w
        .iter()
        .map(|v| (*v as f64).powi(2))
        .sum::<f64>()
        .sqrt();
    assert!((norm - 0.01).abs() < 1e-6, "output row has norm {norm}");
    assert!(tensors
        .iter()
        .filter(|t| t.0.ends_with("bias"))
        .all(|t| t.2.iter().all(|v| *v == 0.0)));
}

#[test]
fn init_depends_only_on_the_seed() {
    let a = Mlp::new(&[10, 20, 3], Activation::Relu, 1.0, 1.0, &mut rng(1));
    let b = Mlp::new(&[10, 20, 3], Activation::Relu, 1.0, 1.0, &mut rng(1));
    let c = Mlp::new(&[10, 20, 3], Activation::Relu, 1.0, 1.0, &mut rng(2));
    assert_eq!(a.params(), b.params());
    assert_ne!(a.params(), c.params());
    assert_eq!(a.num_params(), 10 * 20 + 20 + 20 * 3 + 3);
    assert_eq!((a.in_dim(), a.out_dim()), (10, 3));
}

fn to_map(tensors: Vec<(String, Vec<usize>, Vec<f32>)>, prefix: &str) -> TensorMap {
    tensors
        .into_iter()
        .map(|(name, shape, data)| (format!("{prefix}{name}"), (shape, data)))
        .collect()
}

#[test]
fn tensors_round_trip_and_errors_name_the_tensor() {
    let sizes = [6, 5, 4];
    let mlp = random_mlp(&sizes, Activation::Relu, 11);
    let map = to_map(mlp.tensors(), "actor.");
    let rebuilt = Mlp::from_tensors(&sizes, Activation::Relu, &map, "actor.").unwrap();
    assert_eq!(rebuilt, mlp);
    let with_prefix = to_map(mlp.tensors_with_prefix("actor."), "");
    assert_eq!(with_prefix, map);

    let missing = Mlp::from_tensors(&sizes, Activation::Relu, &map, "critic.").unwrap_err();
    assert!(matches!(&missing, NnError::MissingTensor { name, expected }
        if name == "critic.layers.0.weight" && expected == &vec![5, 6]));
    assert!(missing.to_string().contains("critic.layers.0.weight"));

    let wrong = Mlp::from_tensors(&[6, 5, 3], Activation::Relu, &map, "actor.").unwrap_err();
    assert!(
        matches!(&wrong, NnError::ShapeMismatch { name, expected, found }
        if name == "actor.layers.1.weight" && expected == &vec![3, 5] && found == &vec![4, 5])
    );

    let bad = Mlp::from_tensors(&[6], Activation::Relu, &map, "actor.").unwrap_err();
    assert!(matches!(bad, NnError::BadSizes { .. }));
}

#[test]
fn one_cache_serves_networks_of_different_shapes_and_empty_batches() {
    let small = random_mlp(&[3, 4, 2], Activation::Tanh, 30);
    let big = random_mlp(&[5, 9, 9, 1], Activation::Relu, 31);
    let mut r = rng(32);
    let x_small = uniform(6 * 3, 1.0, &mut r);
    let x_big = uniform(4 * 5, 1.0, &mut r);
    let mut shared = MlpCache::new();
    let mut own = MlpCache::new();
    big.forward(&x_big, 4, &mut shared);
    let y = small.forward(&x_small, 6, &mut shared).to_vec();
    assert_eq!(y, small.forward(&x_small, 6, &mut own).to_vec());
    let g = uniform(6 * 2, 1.0, &mut r);
    let (mut g_shared, mut g_own) = (vec![0.0; small.num_params()], vec![0.0; small.num_params()]);
    small.backward(Rows::dense(&x_small, 3), &mut shared, &g, &mut g_shared);
    small.backward(Rows::dense(&x_small, 3), &mut own, &g, &mut g_own);
    assert_eq!(g_shared, g_own);

    // A batch of zero rows: empty output, gradients untouched.
    assert!(big.forward(&[], 0, &mut shared).is_empty());
    let mut grads = vec![1.5; big.num_params()];
    big.backward(Rows::dense(&[], 5), &mut shared, &[], &mut grads);
    assert!(grads.iter().all(|g| *g == 1.5));
}

#[test]
#[should_panic(expected = "cache holds a forward of sizes")]
fn backward_through_a_cache_of_another_network_panics() {
    let a = random_mlp(&[3, 4, 2], Activation::Tanh, 40);
    let b = random_mlp(&[3, 5, 2], Activation::Tanh, 41);
    let mut cache = MlpCache::new();
    a.forward(&[0.0; 3], 1, &mut cache);
    let mut grads = vec![0.0; b.num_params()];
    b.backward(Rows::dense(&[0.0; 3], 3), &mut cache, &[0.0; 2], &mut grads);
}
