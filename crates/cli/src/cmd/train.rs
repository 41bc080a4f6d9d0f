//! `safe-embed train`: one PPO or LPPO run, fresh, resumed or started from another run's policy.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{bail, Result};
use clap::Args;
use se_run::layers::load_resolved;
use se_run::{train, InitFrom, RunFlags, TrainOptions, TrainOutcome};

use super::set_threads;
use crate::signals;

#[derive(Args)]
pub struct TrainArgs {
    #[command(flatten)]
    flags: RunFlags,
    /// Continue the run in this directory from its newest checkpoint that loads.
    #[arg(long, conflicts_with = "init_from")]
    resume: Option<PathBuf>,
    /// With --resume: continue from this checkpoint (update-N) instead.
    #[arg(long, requires = "resume")]
    resume_from: Option<String>,
    /// Start from another run's policy and observation normaliser (fine-tuning; any env with
    /// the same spaces).
    #[arg(long, value_name = "RUN_DIR")]
    init_from: Option<PathBuf>,
    /// With --init-from: also its optimiser state (from its latest checkpoint).
    #[arg(long, requires = "init_from")]
    init_optimizer: bool,
    /// No progress bar.
    #[arg(long)]
    quiet: bool,
    /// Print the summary as JSON.
    #[arg(long)]
    json: bool,
}

pub fn run(args: TrainArgs) -> Result<ExitCode> {
    let cfg = match &args.resume {
        Some(dir) => {
            let refused = args.flags.config_changing();
            if !refused.is_empty() {
                bail!(
                    "--resume continues a run with its saved config.toml; drop {}",
                    refused.join(", ")
                );
            }
            load_resolved(&dir.join("config.toml"))?
        }
        None => args.flags.resolve()?,
    };
    set_threads(args.flags.threads.unwrap_or(cfg.threads));
    let opts = TrainOptions {
        resume: args.resume.clone(),
        resume_from: args.resume_from.clone(),
        init_from: args.init_from.clone().map(|run_dir| InitFrom {
            run_dir,
            optimiser: args.init_optimizer,
        }),
        quiet: args.quiet || args.json,
        interrupt: Some(signals::install()?),
        ..Default::default()
    };
    match train(&cfg, &opts)? {
        TrainOutcome::Interrupted { run_dir } => {
            if run_dir.join("checkpoints").join("latest").exists() {
                eprintln!(
                    "interrupted; resume with: safe-embed train --resume {}",
                    run_dir.display()
                );
            } else {
                eprintln!(
                    "interrupted before the first checkpoint; nothing in {} to resume from",
                    run_dir.display()
                );
            }
            Ok(signals::stopped_status())
        }
        TrainOutcome::Finished { run_dir, summary } => {
            if args.json {
                println!("{}", serde_json::to_string_pretty(&summary)?);
            } else {
                println!("run directory: {}", run_dir.display());
                print!("{summary}");
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}
