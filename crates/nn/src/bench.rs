//! The learner benchmark: how fast a full PPO-style actor+critic update runs, and how that
//! compares with the raw sgemm rate of the very same matrix shapes, measured in the same run.
//!
//! One update on a minibatch of `B` rows is: actor `296→64→64→act_dim` (tanh) forward, Gaussian
//! log-probability, clipped-surrogate and entropy gradient, actor backward; critic
//! `296→64→64→heads` (tanh) forward, squared-error gradient, critic backward; global grad-norm
//! clip over all gradients; Adam on actor, log-std and critic.
//!
//! FLOPs are counted as `2·M·N·K` per GEMM and only GEMMs count (bias, activations, heads and
//! Adam are treated as free), so `update_gflops` is directly comparable with `sgemm_gflops`,
//! which times just those GEMMs (every forward `X·Wᵀ`, every `dW = δᵀ·X`, every `dX = δ·W`
//! except the first layer's) on buffers of the same shapes and strides. `ratio` is
//! `update_gflops / sgemm_gflops`: the share of the raw GEMM rate the whole update achieves.
//!
//! Both are timed in interleaved rounds and the fastest round of each is reported, which keeps
//! the figures meaningful on a machine shared with other work. `matrixmultiply` reads
//! `MATMUL_NUM_THREADS` once per process, so compare thread counts across separate runs.

use std::time::Instant;

use rand::SeedableRng;
use serde::Serialize;

use crate::activation::Activation;
use crate::dist;
use crate::gemm::{sgemm, MatRef};
use crate::random::standard_normal;
use crate::{clip_grad_norm, Adam, Mlp, MlpCache};

/// Observation width of the benchmark networks (the driving task's).
pub const BENCH_OBS_DIM: usize = 296;
/// Hidden width of the benchmark networks.
pub const BENCH_HIDDEN: usize = 64;

/// One minibatch size's result.
#[derive(Clone, Debug, Serialize)]
pub struct LearnerBenchRow {
    /// Rows per update.
    pub minibatch: usize,
    /// Minibatch rows processed per second by full updates.
    pub samples_per_s: f64,
    /// GEMM FLOPs of one update divided by the time of one full update, in GFLOP/s.
    pub update_gflops: f64,
    /// Rate of the same GEMMs run back to back, in GFLOP/s.
    pub sgemm_gflops: f64,
    /// `update_gflops / sgemm_gflops`.
    pub ratio: f64,
    /// Milliseconds per full update.
    pub ms_per_update: f64,
}

/// One GEMM of the update: `C (m × n) = A (m × k) · B (k × n)`, with A and B transposed or not.
#[derive(Clone, Copy, Debug)]
struct GemmShape {
    m: usize,
    k: usize,
    n: usize,
    a_transposed: bool,
    b_transposed: bool,
}

impl GemmShape {
    fn flops(&self) -> f64 {
        2.0 * (self.m * self.k * self.n) as f64
    }
}

/// All GEMMs of one forward + backward of an MLP of widths `sizes` on `batch` rows.
fn mlp_gemms(sizes: &[usize], batch: usize) -> Vec<GemmShape> {
    let mut shapes = Vec::new();
    for (index, pair) in sizes.windows(2).enumerate() {
        let (fan_in, fan_out) = (pair[0], pair[1]);
        // forward: X · Wᵀ
        shapes.push(GemmShape {
            m: batch,
            k: fan_in,
            n: fan_out,
            a_transposed: false,
            b_transposed: true,
        });
        // dW = δᵀ · X
        shapes.push(GemmShape {
            m: fan_out,
            k: batch,
            n: fan_in,
            a_transposed: true,
            b_transposed: false,
        });
        if index > 0 {
            // dX = δ · W
            shapes.push(GemmShape {
                m: batch,
                k: fan_out,
                n: fan_in,
                a_transposed: false,
                b_transposed: false,
            });
        }
    }
    shapes
}

/// The fixed inputs of one benchmark update.
struct Minibatch {
    rows: usize,
    observations: Vec<f32>,
    actions: Vec<f32>,
    old_log_prob: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
}

/// Networks, optimisers and every scratch buffer, allocated once.
struct Learner {
    actor: Mlp,
    log_std: Vec<f32>,
    critic: Mlp,
    actor_cache: MlpCache,
    critic_cache: MlpCache,
    actor_grads: Vec<f32>,
    log_std_grads: Vec<f32>,
    critic_grads: Vec<f32>,
    actor_adam: Adam,
    log_std_adam: Adam,
    critic_adam: Adam,
    log_prob: Vec<f32>,
    grad_log_prob: Vec<f32>,
    grad_mean: Vec<f32>,
    grad_values: Vec<f32>,
}

impl Learner {
    fn new(act_dim: usize, heads: usize, rng: &mut impl rand::Rng) -> Self {
        let gain = std::f32::consts::SQRT_2;
        let actor = Mlp::new(
            &[BENCH_OBS_DIM, BENCH_HIDDEN, BENCH_HIDDEN, act_dim],
            Activation::Tanh,
            gain,
            0.01,
            rng,
        );
        let critic = Mlp::new(
            &[BENCH_OBS_DIM, BENCH_HIDDEN, BENCH_HIDDEN, heads],
            Activation::Tanh,
            gain,
            1.0,
            rng,
        );
        Learner {
            actor_grads: vec![0.0; actor.num_params()],
            critic_grads: vec![0.0; critic.num_params()],
            actor_adam: Adam::new(actor.num_params()),
            critic_adam: Adam::new(critic.num_params()),
            log_std: vec![0.0; act_dim],
            log_std_grads: vec![0.0; act_dim],
            log_std_adam: Adam::new(act_dim),
            actor,
            critic,
            actor_cache: MlpCache::new(),
            critic_cache: MlpCache::new(),
            log_prob: Vec::new(),
            grad_log_prob: Vec::new(),
            grad_mean: Vec::new(),
            grad_values: Vec::new(),
        }
    }

    /// One full PPO update on `batch` (clip 0.2, entropy coefficient 0.01, value coefficient 0.5,
    /// grad-norm clip 0.5, lr 3e-4).
    fn update(&mut self, batch: &Minibatch) {
        let rows = batch.rows;
        let act_dim = self.log_std.len();
        let heads = self.critic.out_dim();
        let (clip, ent_coef, vf_coef) = (0.2f32, 0.01f32, 0.5f32);
        self.actor_grads.fill(0.0);
        self.log_std_grads.fill(0.0);
        self.critic_grads.fill(0.0);

        let mean = self
            .actor
            .forward(&batch.observations, rows, &mut self.actor_cache);
        self.log_prob.resize(rows, 0.0);
        dist::gaussian_log_prob(mean, &self.log_std, &batch.actions, &mut self.log_prob);
        self.grad_log_prob.resize(rows, 0.0);
        for b in 0..rows {
            let ratio = (self.log_prob[b] - batch.old_log_prob[b]).exp();
            let advantage = batch.advantages[b];
            let clipped = ratio.clamp(1.0 - clip, 1.0 + clip);
            // The unclipped branch is the active minimum: gradient −A·ρ/B; otherwise zero.
            self.grad_log_prob[b] = if ratio * advantage <= clipped * advantage {
                -advantage * ratio / rows as f32
            } else {
                0.0
            };
        }
        self.grad_mean.resize(rows * act_dim, 0.0);
        dist::gaussian_log_prob_backward(
            self.actor_cache.output(),
            &self.log_std,
            &batch.actions,
            &self.grad_log_prob,
            &mut self.grad_mean,
            &mut self.log_std_grads,
        );
        for g in self.log_std_grads.iter_mut() {
            *g -= ent_coef;
        }
        self.actor.backward(
            &mut self.actor_cache,
            &self.grad_mean,
            &mut self.actor_grads,
        );

        let values = self
            .critic
            .forward(&batch.observations, rows, &mut self.critic_cache);
        self.grad_values.resize(rows * heads, 0.0);
        let scale = 2.0 * vf_coef / (rows * heads) as f32;
        for ((g, v), target) in self.grad_values.iter_mut().zip(values).zip(&batch.returns) {
            *g = scale * (v - target);
        }
        self.critic.backward(
            &mut self.critic_cache,
            &self.grad_values,
            &mut self.critic_grads,
        );

        clip_grad_norm(
            &mut [
                &mut self.actor_grads,
                &mut self.log_std_grads,
                &mut self.critic_grads,
            ],
            0.5,
        );
        let lr = 3e-4;
        self.actor_adam
            .step(self.actor.params_mut(), &self.actor_grads, lr);
        self.log_std_adam
            .step(&mut self.log_std, &self.log_std_grads, lr);
        self.critic_adam
            .step(self.critic.params_mut(), &self.critic_grads, lr);
    }
}

fn random_vec(len: usize, rng: &mut impl rand::Rng) -> Vec<f32> {
    (0..len).map(|_| standard_normal(rng) as f32).collect()
}

/// Timing rounds per measurement; the fastest round is reported (see [`interleaved_best`]).
const ROUNDS: usize = 10;

/// Runs `work` repeatedly for about `seconds`; returns the mean seconds per call.
fn seconds_per_call(seconds: f64, work: &mut impl FnMut()) -> f64 {
    let start = Instant::now();
    let mut calls = 0u64;
    loop {
        work();
        calls += 1;
        let elapsed = start.elapsed().as_secs_f64();
        if elapsed >= seconds {
            return elapsed / calls as f64;
        }
    }
}

/// Times `first` and `second` for about `seconds` each, interleaved in [`ROUNDS`] rounds, and
/// returns the fastest round's seconds per call for each. On a shared machine, other processes
/// only ever slow a round down, so the fastest round is the best estimate of the undisturbed
/// rate, and interleaving exposes both measurements to the same load.
fn interleaved_best(seconds: f64, mut first: impl FnMut(), mut second: impl FnMut()) -> (f64, f64) {
    first();
    second();
    let per_round = seconds / ROUNDS as f64;
    let (mut best_first, mut best_second) = (f64::INFINITY, f64::INFINITY);
    for _ in 0..ROUNDS {
        best_first = best_first.min(seconds_per_call(per_round, &mut first));
        best_second = best_second.min(seconds_per_call(per_round, &mut second));
    }
    (best_first, best_second)
}

/// Times a full actor+critic update at each minibatch size for about `seconds_each`, and the
/// raw sgemm rate of the same GEMM shapes for about `seconds_each` more, interleaved in rounds
/// and reporting the fastest round of each (see the module docs).
pub fn learner_bench(
    minibatches: &[usize],
    act_dim: usize,
    heads: usize,
    seconds_each: f64,
) -> Vec<LearnerBenchRow> {
    let mut rng = rand::rngs::StdRng::seed_from_u64(7);
    let mut learner = Learner::new(act_dim, heads, &mut rng);
    let mut rows = Vec::with_capacity(minibatches.len());
    for &minibatch in minibatches {
        let batch = Minibatch {
            rows: minibatch,
            observations: random_vec(minibatch * BENCH_OBS_DIM, &mut rng),
            actions: random_vec(minibatch * act_dim, &mut rng),
            old_log_prob: vec![-(act_dim as f32) * 1.42; minibatch],
            advantages: random_vec(minibatch, &mut rng),
            returns: random_vec(minibatch * heads, &mut rng),
        };
        let mut shapes = mlp_gemms(learner.actor.sizes(), minibatch);
        shapes.extend(mlp_gemms(learner.critic.sizes(), minibatch));
        let flops: f64 = shapes.iter().map(GemmShape::flops).sum();
        let buffers: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = shapes
            .iter()
            .map(|s| {
                (
                    random_vec(s.m * s.k, &mut rng),
                    random_vec(s.k * s.n, &mut rng),
                    vec![0.0; s.m * s.n],
                )
            })
            .collect();
        let mut buffers = buffers;
        let raw_gemms = || {
            for (shape, (a, b, c)) in shapes.iter().zip(buffers.iter_mut()) {
                let a = if shape.a_transposed {
                    MatRef::transposed(a, shape.m)
                } else {
                    MatRef::row_major(a, shape.k)
                };
                let b = if shape.b_transposed {
                    MatRef::transposed(b, shape.k)
                } else {
                    MatRef::row_major(b, shape.n)
                };
                // dW accumulates (beta 1) in the update; forward and dX overwrite (beta 0).
                let beta = if shape.a_transposed { 1.0 } else { 0.0 };
                sgemm(shape.m, shape.k, shape.n, 1.0, a, b, beta, c);
            }
        };
        let (update_seconds, sgemm_seconds) =
            interleaved_best(seconds_each, || learner.update(&batch), raw_gemms);

        let update_gflops = flops / update_seconds / 1e9;
        let sgemm_gflops = flops / sgemm_seconds / 1e9;
        rows.push(LearnerBenchRow {
            minibatch,
            samples_per_s: minibatch as f64 / update_seconds,
            update_gflops,
            sgemm_gflops,
            ratio: update_gflops / sgemm_gflops,
            ms_per_update: update_seconds * 1e3,
        });
    }
    rows
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gemm_list_counts_the_flops_of_one_update() {
        // 296→64→2 on 10 rows: layer 0 forward + dW, layer 1 forward + dW + dX.
        let shapes = mlp_gemms(&[296, 64, 2], 10);
        assert_eq!(shapes.len(), 5);
        let flops: f64 = shapes.iter().map(GemmShape::flops).sum();
        assert_eq!(flops, 2.0 * 10.0 * (2.0 * 296.0 * 64.0 + 3.0 * 64.0 * 2.0));
    }

    #[test]
    fn bench_produces_consistent_rows() {
        let rows = learner_bench(&[8, 16], 2, 3, 0.01);
        assert_eq!(
            rows.iter().map(|r| r.minibatch).collect::<Vec<_>>(),
            vec![8, 16]
        );
        for row in &rows {
            assert!(row.samples_per_s > 0.0 && row.update_gflops > 0.0 && row.sgemm_gflops > 0.0);
            let ms_from_rate = 1e3 * row.minibatch as f64 / row.samples_per_s;
            assert!((ms_from_rate - row.ms_per_update).abs() < 1e-9 * row.ms_per_update.max(1.0));
            assert!((row.ratio - row.update_gflops / row.sgemm_gflops).abs() < 1e-12);
        }
    }
}
