//! The subcommands, one module each: its arguments (a clap `Args` struct) beside the function
//! that runs it. What they share lives here.

pub mod bench;
pub mod cluster;
pub mod eval;
pub mod experiment;
pub mod export;
pub mod render;
pub mod sweep;
pub mod train;

/// Sets the worker thread count for rayon and matrixmultiply (0 = all cores).
pub fn set_threads(threads: usize) {
    let n = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    one_sgemm_thread();
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
}

/// The learner's matrices (64 wide) are too small for threaded sgemm to pay off: measured no
/// faster on 2 cores and up to 2× slower under load (crates/nn bench), so matrixmultiply gets
/// one thread unless `MATMUL_NUM_THREADS` says otherwise. Envs use rayon.
pub fn one_sgemm_thread() {
    if std::env::var_os("MATMUL_NUM_THREADS").is_none() {
        std::env::set_var("MATMUL_NUM_THREADS", "1");
    }
}
