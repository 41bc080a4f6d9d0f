//! Prints the learner benchmark (actor 296→64→64→2, critic 296→64→64→2).
//!
//! Run: `cargo run --release -p se-nn --example learner_bench [seconds_each] [minibatch ...]`
//! (defaults: 1 second, minibatches 64 256 1024). `MATMUL_NUM_THREADS` sets sgemm threads.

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
    let rows = se_nn::bench::learner_bench(&minibatches, 2, 2, seconds_each);
    println!(
        "{:>9} {:>13} {:>13} {:>13} {:>7} {:>10}",
        "minibatch", "samples/s", "update GF/s", "sgemm GF/s", "ratio", "ms/update"
    );
    for row in &rows {
        println!(
            "{:>9} {:>13.0} {:>13.1} {:>13.1} {:>7.2} {:>10.3}",
            row.minibatch,
            row.samples_per_s,
            row.update_gflops,
            row.sgemm_gflops,
            row.ratio,
            row.ms_per_update
        );
    }
}
