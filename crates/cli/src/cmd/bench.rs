//! `safe-embed bench`: the learner's speed, and an env's steps per second.

use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::Args;
use serde::Serialize;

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
            show(&bench, args.json)
        }
        "env" => bench_env(&args),
        other => bail!("unknown benchmark `{other}`; available: learner, env"),
    }
}

fn bench_env(args: &BenchArgs) -> Result<ExitCode> {
    if let Some(id) = args.env.strip_prefix("gym:") {
        // The bridge's steps/s with 1, 2 and 4 workers next to a plain Python loop over the
        // same envs, in the same run.
        let steps = (args.seconds * 2000.0).max(200.0) as usize;
        let report = se_gym::bench_bridge(
            id,
            &se_gym::GymConfig::default(),
            args.envs,
            &[1, 2, 4],
            steps,
        )?;
        return show(&report, args.json);
    }
    let Some(scenario) = args.env.strip_prefix("drive:") else {
        bail!(
            "bench env measures drive:<scenario> or gym:<id>, not `{}`",
            args.env
        );
    };
    let scenario = se_drive::Scenario::load(scenario)?;
    let report = se_drive::bench::bench_env(
        &scenario,
        &se_drive::DriveConfig::default(),
        args.threads,
        args.seconds,
    );
    show(&report, args.json)
}

/// Prints a benchmark's result as JSON or as its text table.
fn show(report: &(impl Serialize + std::fmt::Display), json: bool) -> Result<ExitCode> {
    if json {
        println!("{}", serde_json::to_string_pretty(report)?);
    } else {
        print!("{report}");
    }
    Ok(ExitCode::SUCCESS)
}
