//! `safe-embed eval`: the policy of a run directory evaluated on its env or a compatible one.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use se_run::evaluate::{evaluate_run, EvalRequest};

use super::set_threads;

#[derive(Args)]
pub struct EvalArgs {
    run_dir: PathBuf,
    #[arg(long)]
    episodes: Option<usize>,
    /// Evaluate on another (compatible) env.
    #[arg(long)]
    env: Option<String>,
    /// Mean actions instead of sampled ones.
    #[arg(long)]
    deterministic: bool,
    #[arg(long)]
    seed: Option<u64>,
    /// Write per-step trajectories (JSON lines) of the first episodes here.
    #[arg(long)]
    trajectories: Option<PathBuf>,
    /// How many episodes to record with --trajectories.
    #[arg(long, default_value_t = 1)]
    record: usize,
    #[arg(long)]
    json: bool,
}

pub fn run(args: EvalArgs) -> Result<ExitCode> {
    set_threads(0);
    let req = EvalRequest {
        run_dir: args.run_dir,
        env: args.env,
        episodes: args.episodes,
        deterministic: args.deterministic.then_some(true),
        seed: args.seed,
        trajectories: args.trajectories,
        record: args.record,
    };
    let (_, summary, _) = evaluate_run(&req)?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&summary)?);
    } else {
        print!("{summary}");
    }
    Ok(ExitCode::SUCCESS)
}
