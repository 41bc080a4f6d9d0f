//! The learner benchmark: how fast a full PPO-style actor+critic update runs, measured against
//! this core's own FMA peak, against `matrixmultiply`'s sgemm on the very same matrix shapes,
//! and against today's learner path, all in the same run.
//!
//! One update on a minibatch of `B` rows is: the minibatch's rows picked from a rollout of
//! `16·B` rows (shuffled, as the trainer's); actor `296→64→64→act_dim` (tanh) forward, Gaussian
//! log-probability, clipped-surrogate and entropy gradient, actor backward; critic
//! `296→64→64→heads` (tanh) forward, squared-error gradient, critic backward; global grad-norm
//! clip over all gradients; Adam on actor, log-std and critic (which re-packs the weights).
//! It runs twice: through [`crate::dense`]'s kernels (the rows read in place, [`crate::Rows`])
//! and through the path the trainer used before them ([`old_path`]: the rows copied into a
//! minibatch, `matrixmultiply` sgemm per product).
//!
//! FLOPs are counted as `2·M·N·K` per GEMM and only GEMMs count (bias, activations, heads and
//! Adam are treated as free), so `update_gflops` is directly comparable with `sgemm_gflops`,
//! which times just those GEMMs (every forward `X·Wᵀ`, every `dW = δᵀ·X`, every `dX = δ·W`
//! except the first layer's) through `matrixmultiply` on buffers of the same shapes and strides,
//! and with `fma_peak_gflops`: a register-only loop of independent fused multiply-adds (twelve
//! vector accumulators, more than the FMA latency × pipes of current cores) in the widest
//! instruction set the kernels use, i.e. what one core can do at best (written with explicit
//! intrinsics, `microkernel::fma_peak_loop`, so the compiler cannot turn it into memory traffic).
//!
//! All four are timed in interleaved rounds and the fastest round of each is reported, which
//! keeps the figures meaningful on a machine shared with other work. `matrixmultiply` reads
//! `MATMUL_NUM_THREADS` once per process (the CLI sets 1, as for training, unless it is set).

mod old_path;

use std::time::Instant;

use rand::SeedableRng;
use serde::Serialize;

use crate::activation::Activation;
use crate::dist;
use crate::gemm::{sgemm, MatRef};
use crate::microkernel::{self, Isa};
use crate::random::standard_normal;
use crate::{clip_grad_norm, Adam, Mlp, MlpCache, Rows};
use old_path::OldCache;

/// Observation width of the benchmark networks (the driving task's).
pub const BENCH_OBS_DIM: usize = 296;
/// Hidden width of the benchmark networks.
pub const BENCH_HIDDEN: usize = 64;
/// Minibatches per rollout (the presets' 16 × 1024-step rollout in minibatches of 1024).
const MINIBATCHES_PER_ROLLOUT: usize = 16;

/// The whole benchmark: the core's peak and one row per minibatch size.
#[derive(Clone, Debug, Serialize)]
pub struct LearnerBench {
    /// Instruction set of the kernels (`portable`, `avx2`, `avx512`).
    pub isa: &'static str,
    /// This core's fused multiply-add peak in that instruction set, in GFLOP/s.
    pub fma_peak_gflops: f64,
    /// One row per minibatch size.
    pub rows: Vec<LearnerBenchRow>,
}

/// The benchmark as `safe-embed bench learner` prints it: one line per minibatch size.
impl std::fmt::Display for LearnerBench {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "actor+critic update, 296→64→64→(2|2), forward+backward+Adam, one core"
        )?;
        writeln!(
            f,
            "{} kernels; this core's FMA peak (register-only loop): {:.1} GFLOP/s",
            self.isa, self.fma_peak_gflops
        )?;
        writeln!(
            f,
            "{:>9} {:>11} {:>8} {:>6} {:>11} {:>12} {:>8} {:>10}",
            "minibatch",
            "samples/s",
            "GFLOP/s",
            "peak",
            "sgemm GF/s",
            "old samples/s",
            "new/old",
            "ms/update"
        )?;
        for r in &self.rows {
            writeln!(
                f,
                "{:>9} {:>11.0} {:>8.1} {:>5.0}% {:>11.1} {:>13.0} {:>7.2}x {:>10.3}",
                r.minibatch,
                r.samples_per_s,
                r.update_gflops,
                r.peak_fraction * 100.0,
                r.sgemm_gflops,
                r.old_samples_per_s,
                r.speedup,
                r.ms_per_update
            )?;
        }
        writeln!(
            f,
            "(sgemm: matrixmultiply on the same GEMM shapes; old: today's learner path, \
             matrixmultiply with the minibatch copied; fastest of interleaved rounds)"
        )
    }
}

/// One minibatch size's result.
#[derive(Clone, Debug, Serialize)]
pub struct LearnerBenchRow {
    /// Rows per update.
    pub minibatch: usize,
    /// Minibatch rows processed per second by full updates.
    pub samples_per_s: f64,
    /// GEMM FLOPs of one update divided by the time of one full update, in GFLOP/s.
    pub update_gflops: f64,
    /// `update_gflops / fma_peak_gflops`.
    pub peak_fraction: f64,
    /// Rate of the same GEMMs run back to back through `matrixmultiply`, in GFLOP/s.
    pub sgemm_gflops: f64,
    /// Minibatch rows per second of the same update through today's learner path.
    pub old_samples_per_s: f64,
    /// `samples_per_s / old_samples_per_s`.
    pub speedup: f64,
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

/// A rollout's observations and the fixed per-row inputs of one minibatch.
struct Minibatch {
    rows: usize,
    /// `MINIBATCHES_PER_ROLLOUT · rows` observations, row-major.
    rollout: Vec<f32>,
    /// A shuffle of the rollout's rows; update `u` takes chunk `u mod MINIBATCHES_PER_ROLLOUT`.
    order: Vec<usize>,
    actions: Vec<f32>,
    old_log_prob: Vec<f32>,
    advantages: Vec<f32>,
    returns: Vec<f32>,
}

/// Which of the two networks a pass is for.
#[derive(Clone, Copy)]
enum Net {
    Actor,
    Critic,
}

/// One network's pass over the minibatch's rows of the rollout.
#[derive(Clone, Copy)]
struct Pass<'a> {
    net: Net,
    mlp: &'a Mlp,
    rollout: &'a [f32],
    rows: &'a [usize],
}

/// How an update runs its networks on the minibatch's rows of the rollout.
trait NetworkPath {
    /// Called once per update, before the first forward.
    fn gather(&mut self, rollout: &[f32], rows: &[usize]);
    fn forward(&mut self, pass: Pass<'_>) -> &[f32];
    fn output(&self, net: Net) -> &[f32];
    fn backward(&mut self, pass: Pass<'_>, grad_out: &[f32], grads: &mut [f32]);
}

/// One `C` for each network.
#[derive(Default)]
struct PerNet<C> {
    actor: C,
    critic: C,
}

impl<C> PerNet<C> {
    fn of(&self, net: Net) -> &C {
        match net {
            Net::Actor => &self.actor,
            Net::Critic => &self.critic,
        }
    }

    fn of_mut(&mut self, net: Net) -> &mut C {
        match net {
            Net::Actor => &mut self.actor,
            Net::Critic => &mut self.critic,
        }
    }
}

/// The kernels of [`crate::dense`]: the rows are read where they lie in the rollout.
#[derive(Default)]
struct KernelPath {
    caches: PerNet<MlpCache>,
}

impl NetworkPath for KernelPath {
    fn gather(&mut self, _rollout: &[f32], _rows: &[usize]) {}

    fn forward(&mut self, pass: Pass<'_>) -> &[f32] {
        let input = Rows::gathered(pass.rollout, pass.mlp.in_dim(), pass.rows);
        pass.mlp.forward_rows(input, self.caches.of_mut(pass.net))
    }

    fn output(&self, net: Net) -> &[f32] {
        self.caches.of(net).output()
    }

    fn backward(&mut self, pass: Pass<'_>, grad_out: &[f32], grads: &mut [f32]) {
        let input = Rows::gathered(pass.rollout, pass.mlp.in_dim(), pass.rows);
        pass.mlp
            .backward(input, self.caches.of_mut(pass.net), grad_out, grads);
    }
}

/// Today's learner path: the rows copied into a minibatch buffer, then [`old_path`].
#[derive(Default)]
struct OldLearnerPath {
    minibatch: Vec<f32>,
    caches: PerNet<OldCache>,
}

impl NetworkPath for OldLearnerPath {
    fn gather(&mut self, rollout: &[f32], rows: &[usize]) {
        let width = BENCH_OBS_DIM;
        self.minibatch.resize(rows.len() * width, 0.0);
        for (dst, &row) in self.minibatch.chunks_exact_mut(width).zip(rows) {
            dst.copy_from_slice(&rollout[row * width..(row + 1) * width]);
        }
    }

    fn forward(&mut self, pass: Pass<'_>) -> &[f32] {
        let cache = self.caches.of_mut(pass.net);
        old_path::forward(pass.mlp, &self.minibatch, pass.rows.len(), cache)
    }

    fn output(&self, net: Net) -> &[f32] {
        self.caches.of(net).output()
    }

    fn backward(&mut self, pass: Pass<'_>, grad_out: &[f32], grads: &mut [f32]) {
        old_path::backward(pass.mlp, self.caches.of_mut(pass.net), grad_out, grads);
    }
}

/// Networks, optimisers and every scratch buffer, allocated once.
struct Learner<P> {
    path: P,
    actor: Mlp,
    log_std: Vec<f32>,
    critic: Mlp,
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
    /// Updates made so far (which chunk of the rollout the next one takes).
    updates: usize,
}

impl<P: NetworkPath> Learner<P> {
    /// Networks drawn from a generator seeded with `seed`, so two learners built with the same
    /// seed start from the same weights.
    fn new(path: P, act_dim: usize, heads: usize, seed: u64) -> Self {
        let mut rng = rand::rngs::StdRng::seed_from_u64(seed);
        let gain = std::f32::consts::SQRT_2;
        let actor = Mlp::new(
            &[BENCH_OBS_DIM, BENCH_HIDDEN, BENCH_HIDDEN, act_dim],
            Activation::Tanh,
            gain,
            0.01,
            &mut rng,
        );
        let critic = Mlp::new(
            &[BENCH_OBS_DIM, BENCH_HIDDEN, BENCH_HIDDEN, heads],
            Activation::Tanh,
            gain,
            1.0,
            &mut rng,
        );
        Learner {
            path,
            actor_grads: vec![0.0; actor.num_params()],
            critic_grads: vec![0.0; critic.num_params()],
            actor_adam: Adam::new(actor.num_params()),
            critic_adam: Adam::new(critic.num_params()),
            log_std: vec![0.0; act_dim],
            log_std_grads: vec![0.0; act_dim],
            log_std_adam: Adam::new(act_dim),
            actor,
            critic,
            log_prob: Vec::new(),
            grad_log_prob: Vec::new(),
            grad_mean: Vec::new(),
            grad_values: Vec::new(),
            updates: 0,
        }
    }

    /// One full PPO update on the next chunk of `batch` (clip 0.2, entropy coefficient 0.01,
    /// value coefficient 0.5, grad-norm clip 0.5, lr 3e-4).
    fn update(&mut self, batch: &Minibatch) {
        let rows = batch.rows;
        let chunk = self.updates % MINIBATCHES_PER_ROLLOUT;
        self.updates += 1;
        let picked = &batch.order[chunk * rows..(chunk + 1) * rows];
        let rollout = &batch.rollout;
        let act_dim = self.log_std.len();
        let heads = self.critic.out_dim();
        let (clip, ent_coef, vf_coef) = (0.2f32, 0.01f32, 0.5f32);
        self.actor_grads.fill(0.0);
        self.log_std_grads.fill(0.0);
        self.critic_grads.fill(0.0);

        self.path.gather(rollout, picked);
        let pass = |net, mlp| Pass {
            net,
            mlp,
            rollout,
            rows: picked,
        };
        let mean = self.path.forward(pass(Net::Actor, &self.actor));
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
            self.path.output(Net::Actor),
            &self.log_std,
            &batch.actions,
            &self.grad_log_prob,
            &mut self.grad_mean,
            &mut self.log_std_grads,
        );
        for g in self.log_std_grads.iter_mut() {
            *g -= ent_coef;
        }
        self.path.backward(
            pass(Net::Actor, &self.actor),
            &self.grad_mean,
            &mut self.actor_grads,
        );

        let values = self.path.forward(pass(Net::Critic, &self.critic));
        self.grad_values.resize(rows * heads, 0.0);
        let scale = 2.0 * vf_coef / (rows * heads) as f32;
        for ((g, v), target) in self.grad_values.iter_mut().zip(values).zip(&batch.returns) {
            *g = scale * (v - target);
        }
        self.path.backward(
            pass(Net::Critic, &self.critic),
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
            .step(&mut self.actor.params_mut(), &self.actor_grads, lr);
        self.log_std_adam
            .step(&mut self.log_std, &self.log_std_grads, lr);
        self.critic_adam
            .step(&mut self.critic.params_mut(), &self.critic_grads, lr);
    }
}

/// Steps of every chain per call of the peak loop.
const PEAK_STEPS: usize = 20_000;

/// FLOPs of one call of the peak loop on `isa` (a multiply-add counts two).
fn peak_flops(isa: Isa) -> f64 {
    2.0 * (PEAK_STEPS * microkernel::PEAK_CHAINS * isa.lanes()) as f64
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

/// Times each of `work` for about `seconds`, interleaved in [`ROUNDS`] rounds, and returns the
/// fastest round's seconds per call of each. On a shared machine, other processes only ever
/// slow a round down, so the fastest round is the best estimate of the undisturbed rate, and
/// interleaving exposes every measurement to the same load.
fn interleaved_best(seconds: f64, work: &mut [&mut dyn FnMut()]) -> Vec<f64> {
    work.iter_mut().for_each(|w| w());
    let per_round = seconds / ROUNDS as f64;
    let mut best = vec![f64::INFINITY; work.len()];
    for _ in 0..ROUNDS {
        for (best, w) in best.iter_mut().zip(work.iter_mut()) {
            *best = best.min(seconds_per_call(per_round, w));
        }
    }
    best
}

/// Times, at each minibatch size, a full actor+critic update through the kernels and through
/// today's learner path, the raw `matrixmultiply` rate of the same GEMM shapes and the core's FMA
/// peak, about `seconds_each` each, interleaved in rounds and reporting the fastest round of
/// each (see the module docs).
pub fn learner_bench(
    minibatches: &[usize],
    act_dim: usize,
    heads: usize,
    seconds_each: f64,
) -> LearnerBench {
    let isa = Isa::best();
    let mut learner = Learner::new(KernelPath::default(), act_dim, heads, 7);
    let mut old_learner = Learner::new(OldLearnerPath::default(), act_dim, heads, 7);
    let mut rng = rand::rngs::StdRng::seed_from_u64(8);
    let mut peak_seconds = f64::INFINITY;
    let mut rows = Vec::with_capacity(minibatches.len());
    for &minibatch in minibatches {
        let rollout_rows = MINIBATCHES_PER_ROLLOUT * minibatch;
        let mut order: Vec<usize> = (0..rollout_rows).collect();
        for i in (1..order.len()).rev() {
            order.swap(i, rand::Rng::random_range(&mut rng, 0..=i));
        }
        let batch = Minibatch {
            rows: minibatch,
            rollout: random_vec(rollout_rows * BENCH_OBS_DIM, &mut rng),
            order,
            actions: random_vec(minibatch * act_dim, &mut rng),
            old_log_prob: vec![-(act_dim as f32) * 1.42; minibatch],
            advantages: random_vec(minibatch, &mut rng),
            returns: random_vec(minibatch * heads, &mut rng),
        };
        let mut shapes = mlp_gemms(learner.actor.sizes(), minibatch);
        shapes.extend(mlp_gemms(learner.critic.sizes(), minibatch));
        let flops: f64 = shapes.iter().map(GemmShape::flops).sum();
        let mut buffers: Vec<(Vec<f32>, Vec<f32>, Vec<f32>)> = shapes
            .iter()
            .map(|s| {
                (
                    random_vec(s.m * s.k, &mut rng),
                    random_vec(s.k * s.n, &mut rng),
                    vec![0.0; s.m * s.n],
                )
            })
            .collect();
        let mut raw_gemms = || {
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
        let mut peak = || {
            std::hint::black_box(microkernel::fma_peak_loop(isa, 0.999_999, PEAK_STEPS));
        };
        let best = interleaved_best(
            seconds_each,
            &mut [
                &mut || learner.update(&batch),
                &mut || old_learner.update(&batch),
                &mut raw_gemms,
                &mut peak,
            ],
        );
        let (update_seconds, old_seconds, sgemm_seconds) = (best[0], best[1], best[2]);
        peak_seconds = peak_seconds.min(best[3]);
        rows.push(LearnerBenchRow {
            minibatch,
            samples_per_s: minibatch as f64 / update_seconds,
            update_gflops: flops / update_seconds / 1e9,
            peak_fraction: 0.0,
            sgemm_gflops: flops / sgemm_seconds / 1e9,
            old_samples_per_s: minibatch as f64 / old_seconds,
            speedup: old_seconds / update_seconds,
            ms_per_update: update_seconds * 1e3,
        });
    }
    let fma_peak_gflops = peak_flops(isa) / peak_seconds / 1e9;
    for row in &mut rows {
        row.peak_fraction = row.update_gflops / fma_peak_gflops;
    }
    LearnerBench {
        isa: isa.name(),
        fma_peak_gflops,
        rows,
    }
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
        let bench = learner_bench(&[8, 16], 2, 3, 0.02);
        assert!(bench.fma_peak_gflops > 0.0);
        assert_eq!(
            bench.rows.iter().map(|r| r.minibatch).collect::<Vec<_>>(),
            vec![8, 16]
        );
        for row in &bench.rows {
            assert!(row.samples_per_s > 0.0 && row.update_gflops > 0.0 && row.sgemm_gflops > 0.0);
            let ms_from_rate = 1e3 * row.minibatch as f64 / row.samples_per_s;
            assert!((ms_from_rate - row.ms_per_update).abs() < 1e-9 * row.ms_per_update.max(1.0));
            assert!((row.peak_fraction - row.update_gflops / bench.fma_peak_gflops).abs() < 1e-12);
            let speedup = row.samples_per_s / row.old_samples_per_s;
            assert!((row.speedup - speedup).abs() < 1e-9 * speedup);
        }
    }

    #[test]
    fn both_paths_compute_the_same_update() {
        // Same seed, same minibatch: after a few updates the two learners' networks agree to
        // rounding (the kernels fuse the multiply-adds, sgemm may not).
        let mut rng = rand::rngs::StdRng::seed_from_u64(3);
        let rows = 32;
        let batch = Minibatch {
            rows,
            rollout: random_vec(MINIBATCHES_PER_ROLLOUT * rows * BENCH_OBS_DIM, &mut rng),
            order: (0..MINIBATCHES_PER_ROLLOUT * rows).rev().collect(),
            actions: random_vec(rows * 2, &mut rng),
            old_log_prob: vec![-2.84; rows],
            advantages: random_vec(rows, &mut rng),
            returns: random_vec(rows * 2, &mut rng),
        };
        let mut new = Learner::new(KernelPath::default(), 2, 2, 5);
        let mut old = Learner::new(OldLearnerPath::default(), 2, 2, 5);
        for _ in 0..3 {
            new.update(&batch);
            old.update(&batch);
        }
        for (a, b) in [
            (new.actor.params(), old.actor.params()),
            (new.critic.params(), old.critic.params()),
        ] {
            let worst = a
                .iter()
                .zip(b)
                .map(|(x, y)| (x - y).abs())
                .fold(0.0, f32::max);
            assert!(worst < 1e-5, "parameters differ by {worst}");
        }
        assert_ne!(
            new.actor.params(),
            Learner::new(OldLearnerPath::default(), 2, 2, 5)
                .actor
                .params()
        );
    }
}
