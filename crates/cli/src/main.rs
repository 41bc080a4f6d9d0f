//! `safe-embed`: the command line. Thin by design: it parses arguments, resolves the config
//! and calls the library crates. Each subcommand is one module of [`cmd`] (its arguments and
//! the function that runs it); what a command prints is the `Display` of the library type it
//! prints (`EvalSummary`, `Summary`, the report's summary, the bench reports).
//!
//! A new subcommand is one module holding its `Args` struct and a `run` function, one variant
//! of [`Command`] and one arm of [`run`].

use std::process::ExitCode;

mod cmd;
mod signals;

use anyhow::Result;
use clap::{Parser, Subcommand};

use cmd::bench::BenchArgs;
use cmd::cluster::JobArgs;
use cmd::eval::EvalArgs;
use cmd::experiment::{ApproxArgs, EmbedArgs};
use cmd::export::ExportArgs;
use cmd::render::RenderArgs;
use cmd::sweep::SweepArgs;
use cmd::train::TrainArgs;

#[derive(Parser)]
#[command(
    name = "safe-embed",
    version,
    about = "Design safe reward functions with Lexicographic PPO (Safety Embedding)"
)]
struct Cli {
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Safety Embedding end to end: LPPO → weights → PPO on the scalarised envs → report.
    Embed(EmbedArgs),
    /// Approximate Embedding: bisection over the safety weight (the baseline).
    Approx(ApproxArgs),
    /// A grid of train or embed runs (envs × seeds × config values) and one results table.
    Sweep(SweepArgs),
    /// Write the designed reward of an embed/approx directory as reward.json.
    Export(ExportArgs),
    /// Train PPO or LPPO on an environment.
    Train(Box<TrainArgs>),
    /// Evaluate the policy of a run directory.
    Eval(EvalArgs),
    /// Benchmarks: `bench learner`, `bench env --env drive:turns`.
    Bench(BenchArgs),
    /// Draw a driving scenario top-down, with trajectories.
    Render(RenderArgs),
    /// One stage job from a JSON spec (what a Ray task runs on a node).
    #[command(hide = true)]
    Job(JobArgs),
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    match run(cli) {
        Ok(code) => code,
        Err(e) => {
            let chain: Vec<String> = e.chain().map(|c| c.to_string()).collect();
            eprintln!("error: {}", chain.join(": "));
            // Work that failed because it was asked to stop exits as stopped.
            if signals::stop_requested() {
                signals::stopped_status()
            } else {
                ExitCode::from(2)
            }
        }
    }
}

fn run(cli: Cli) -> Result<ExitCode> {
    match cli.command {
        Command::Embed(args) => cmd::experiment::embed(args),
        Command::Approx(args) => cmd::experiment::approx(args),
        Command::Sweep(args) => cmd::sweep::cmd_sweep(args),
        Command::Export(args) => cmd::export::run(args),
        Command::Train(args) => cmd::train::run(*args),
        Command::Eval(args) => cmd::eval::run(args),
        Command::Bench(args) => cmd::bench::run(args),
        Command::Render(args) => cmd::render::run(args),
        Command::Job(args) => cmd::cluster::cmd_job(args),
    }
}
