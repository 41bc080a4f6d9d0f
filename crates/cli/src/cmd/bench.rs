//! `safe-embed bench`: the learner's speed, and an env's steps per second.

use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::Args;
use se_run::families::BenchRequest;

use super::one_sgemm_thread;

#[derive(Args)]
pub struct BenchArgs {
    /// learner | env
    what: String,
    /// The env for `bench env`.
    #[arg(long, default_value = "drive:turns")]
    env: String,
    /// Envs per worker for `bench env --env gym:<id>` (measured with 1, 2 and 4 workers).
    #[arg(long, default_value_t = 8)]
    envs: usize,
    /// Threads for the vector-env measurement of `bench env`.
    #[arg(long, default_value_t = 2)]
    threads: usize,
    #[arg(long)]
    json: bool,
    /// Seconds per measurement (for gym: envs, whose speed is not known in advance, it sets the
    /// length instead: 2000 vector steps per second asked for, each timed twice).
    #[arg(long, default_value_t = 2.0)]
    seconds: f64,
}

pub fn run(args: BenchArgs) -> Result<ExitCode> {
    match args.what.as_str() {
        "learner" => {
            // One thread for the matrixmultiply reference, as for training, so every figure
            // is one core's.
            one_sgemm_thread();
            let bench = se_nn::bench::learner_bench(&[64, 256, 1024], 2, 2, args.seconds);
            if args.json {
                println!("{}", serde_json::to_string_pretty(&bench)?);
            } else {
                print!("{bench}");
            }
            Ok(ExitCode::SUCCESS)
        }
        "env" => bench_env(&args),
        other => bail!("unknown benchmark `{other}`; available: learner, env"),
    }
}

/// The env's steps/s, measured as its family measures it.
fn bench_env(args: &BenchArgs) -> Result<ExitCode> {
    let result = se_run::families::bench_env(&BenchRequest {
        name: &args.env,
        threads: args.threads,
        envs_per_worker: args.envs,
        seconds: args.seconds,
    })?;
    if args.json {
        println!("{}", result.json);
    } else {
        print!("{}", result.text);
    }
    Ok(ExitCode::SUCCESS)
}
