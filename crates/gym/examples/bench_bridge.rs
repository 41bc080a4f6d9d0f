//! Prints the bridge's steps/s next to a plain Python loop over the same envs.
//!
//! `cargo run --release -p se-gym --example bench_bridge -- [ENV_ID] [NUM_ENVS] [STEPS] [WORKERS]`
//! (defaults: Pendulum-v1, 8, 5000, 1). The interpreter is `$SAFE_EMBED_PYTHON` or `python3`.

use std::io::Write;

use se_gym::{bench_bridge, GymConfig};

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let id = args.first().map_or("Pendulum-v1", String::as_str);
    let number = |i: usize, default: usize| -> usize {
        match args.get(i) {
            None => default,
            Some(text) => text.parse().unwrap_or_else(|_| {
                eprintln!("argument {} must be a whole number, got `{text}`", i + 1);
                std::process::exit(2)
            }),
        }
    };
    let (num_envs, steps, workers) = (number(1, 8), number(2, 5000), number(3, 1));
    let cfg = GymConfig {
        workers,
        ..GymConfig::default()
    };
    match bench_bridge(id, &cfg, num_envs, steps) {
        Ok(report) => {
            // Printing may fail when the output is piped into `head`; that is not an error here.
            let mut out = std::io::stdout();
            let _ = writeln!(
                out,
                "{}: {} envs {:?}, {} steps: bridge {:.1} us/step ({:.0} env steps/s), \
                 python loop {:.1} us/step ({:.0} env steps/s), overhead {:.1} %",
                report.env,
                report.num_envs,
                report.worker_sizes,
                report.steps,
                report.bridge_step_us,
                report.bridge_steps_per_s,
                report.python_step_us,
                report.python_steps_per_s,
                100.0 * report.overhead
            );
            println!(
                "{}",
                serde_json::to_string(&report).expect("report serialises")
            );
        }
        Err(e) => {
            eprintln!("error: {e}");
            std::process::exit(1);
        }
    }
}
