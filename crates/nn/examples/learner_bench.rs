//! Prints the learner benchmark (actor 296→64→64→2, critic 296→64→64→2).
//!
//! Run: `cargo run --release -p se-nn --example learner_bench [seconds_each] [minibatch ...]`
//! (defaults: 1 second, minibatches 64 256 1024). `MATMUL_NUM_THREADS` sets the threads of the
//! `matrixmultiply` reference (the CLI's `safe-embed bench learner` sets 1).

fn main() {
    let mut args = std::env::args().skip(1);
    let seconds_each = args
        .next()
        .and_then(|s| s.parse::<f64>().ok())
        .unwrap_or(1.0);
    let mut minibatches: Vec<usize> = args.filter_map(|s| s.parse().ok()).collect();
    if minibatches.is_empty() {
        minibatches = vec![64, 256, 1024];
    }
    let bench = se_nn::bench::learner_bench(&minibatches, 2, 2, seconds_each);
    println!(
        "{} kernels, FMA peak {:.1} GFLOP/s",
        bench.isa, bench.fma_peak_gflops
    );
    println!(
        "{:>9} {:>11} {:>8} {:>7} {:>11} {:>11} {:>8}",
        "minibatch", "samples/s", "GFLOP/s", "peak", "sgemm GF/s", "old samp/s", "new/old"
    );
    for row in &bench.rows {
        println!(
            "{:>9} {:>11.0} {:>8.1} {:>6.0}% {:>11.1} {:>11.0} {:>7.2}x",
            row.minibatch,
            row.samples_per_s,
            row.update_gflops,
            100.0 * row.peak_fraction,
            row.sgemm_gflops,
            row.old_samples_per_s,
            row.speedup
        );
    }
}
