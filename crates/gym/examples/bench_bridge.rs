//! Prints the bridge's steps/s with several worker counts next to a plain Python loop over the
//! same envs.
//!
//! `cargo run --release -p se-gym --example bench_bridge -- [ENV_ID] [ENVS_PER_WORKER] [STEPS]
//! [WORKERS,…]` (defaults: Pendulum-v1, 8, 5000, 1,2,4). The interpreter is `$SAFE_EMBED_PYTHON`
//! or `python3`.

use std::io::Write;

use se_gym::{bench_bridge, GymConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let id = args.first().map_or("Pendulum-v1", String::as_str);
    let whole = |i: usize, text: &str| -> usize {
        text.parse().unwrap_or_else(|_| {
            eprintln!("argument {} must be whole numbers, got `{text}`", i + 1);
            std::process::exit(2)
        })
    };
    let number = |i: usize, default: usize| args.get(i).map_or(default, |t| whole(i, t));
    let (envs_per_worker, steps) = (number(1, 8), number(2, 5000));
    let workers: Vec<usize> = match args.get(3) {
        None => vec![1, 2, 4],
        Some(list) => list.split(',').map(|t| whole(3, t)).collect(),
    };
    match bench_bridge(id, &GymConfig::default(), envs_per_worker, &workers, steps) {
        Ok(report) => {
            // Printing may fail when the output is piped into `head`; that is not an error here.
            let mut out = std::io::stdout();
            let _ = write!(out, "{}", report);
            let json = serde_json::to_string(&report).expect("report serialises");
            let _ = writeln!(out, "{json}");
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
