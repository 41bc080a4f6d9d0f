//! Times one actor+critic forward+backward (296→64→64→2 each, tanh) at a given batch, the
//! measurement docs/design.md §2 quotes, run one after the other and with actor and critic on two
//! threads. Reports the fastest of 30 rounds of 20 passes (robust on a shared machine).
//!
//! Run: `MATMUL_NUM_THREADS=1 cargo run --release -p se-nn --example actor_critic_pass [batch]`

use std::time::Instant;

use rand::SeedableRng;
use se_nn::{Activation, Mlp, MlpCache, Rows};

/// One network's forward and backward on `x`.
fn pass(
    net: &Mlp,
    x: &[f32],
    batch: usize,
    cache: &mut MlpCache,
    grad_out: &[f32],
    grads: &mut [f32],
) {
    net.forward(x, batch, cache);
    net.backward(Rows::dense(x, net.in_dim()), cache, grad_out, grads);
}

/// Fastest mean seconds per call of `work` over 30 rounds of 20 calls.
fn best_seconds(mut work: impl FnMut()) -> f64 {
    work();
    (0..30)
        .map(|_| {
            let start = Instant::now();
            for _ in 0..20 {
                work();
            }
            start.elapsed().as_secs_f64() / 20.0
        })
        .fold(f64::INFINITY, f64::min)
}

fn main() {
    let batch: usize = std::env::args()
        .nth(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(512);
    let mut rng = rand::rngs::StdRng::seed_from_u64(1);
    let gain = std::f32::consts::SQRT_2;
    let actor = Mlp::new(&[296, 64, 64, 2], Activation::Tanh, gain, 0.01, &mut rng);
    let critic = Mlp::new(&[296, 64, 64, 2], Activation::Tanh, gain, 1.0, &mut rng);
    let x: Vec<f32> = (0..batch * 296)
        .map(|i| ((i * 7919) % 1000) as f32 / 500.0 - 1.0)
        .collect();
    let grad_out = vec![0.01f32; batch * 2];
    let (mut actor_cache, mut critic_cache) = (MlpCache::new(), MlpCache::new());
    let mut actor_grads = vec![0.0; actor.num_params()];
    let mut critic_grads = vec![0.0; critic.num_params()];

    let run = |mlp: &Mlp, cache: &mut MlpCache, grads: &mut [f32]| {
        pass(mlp, &x, batch, cache, &grad_out, grads)
    };
    let sequential = best_seconds(|| {
        run(&actor, &mut actor_cache, &mut actor_grads);
        run(&critic, &mut critic_cache, &mut critic_grads);
    });
    let parallel = best_seconds(|| {
        std::thread::scope(|scope| {
            scope.spawn(|| run(&actor, &mut actor_cache, &mut actor_grads));
            run(&critic, &mut critic_cache, &mut critic_grads);
        });
    });
    println!(
        "actor+critic forward+backward, batch {batch}: sequential {:.3} ms, actor ∥ critic {:.3} ms",
        sequential * 1e3,
        parallel * 1e3
    );
}
