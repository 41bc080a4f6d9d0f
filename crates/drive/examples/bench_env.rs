//! Prints the driving env's throughput as JSON.
//!
//! `cargo run --release -p se-drive --example bench_env -- [scenario] [threads] [seconds]`
//! (defaults: turns, 2, 3).

use se_drive::bench::bench_env;
use se_drive::{DriveConfig, Scenario};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let name = args.first().map(String::as_str).unwrap_or("turns");
    let threads = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(2);
    let seconds = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3.0);
    let scenario = match Scenario::load(name) {
        Ok(s) => s,
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let report = bench_env(&scenario, &DriveConfig::default(), threads, seconds);
    println!(
        "{}",
        serde_json::to_string_pretty(&report).expect("serialisable")
    );
}
