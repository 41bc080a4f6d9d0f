//! `safe-embed embed` and `safe-embed approx`: an experiment from its config to its report,
//! resumable stage by stage, with one progress bar over all stages.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use se_embed::executor::StageContext;
use se_embed::experiment::{ExperimentConfig, Overrides};
use se_embed::report::summary::Summary;
use se_embed::stage::Interrupted;

use super::set_threads;
use crate::signals;

/// The flags `embed` and `approx` share.
#[derive(Args)]
pub struct ExperimentArgs {
    /// Experiment config: a preset (quick, paper, three, paper-metadrive, safety-velocity) or a TOML file.
    #[arg(long, default_value = "quick")]
    config: String,
    /// Experiment directory (default runs/<command>-<name>). Re-running on it reuses finished stages.
    #[arg(long)]
    out: Option<PathBuf>,
    /// Override the config's seeds: --seeds 0,1,2
    #[arg(long, value_delimiter = ',')]
    seeds: Vec<u64>,
    /// Override the evaluation episodes per seed.
    #[arg(long)]
    episodes: Option<usize>,
    /// Evaluate mean actions instead of sampled ones.
    #[arg(long)]
    deterministic: bool,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
    /// Print report.json to stdout.
    #[arg(long)]
    json: bool,
    #[command(flatten)]
    executor: super::cluster::ExecutorArgs,
}

#[derive(Args)]
pub struct EmbedArgs {
    #[command(flatten)]
    common: ExperimentArgs,
    /// An `approx` directory to compare costs and weights with.
    #[arg(long)]
    compare: Option<PathBuf>,
}

#[derive(Args)]
pub struct ApproxArgs {
    #[command(flatten)]
    common: ExperimentArgs,
    /// Start the bisection's upper bound at the weight of this `embed` directory.
    #[arg(long)]
    upper_from: Option<PathBuf>,
    /// Probes trained at once in each round of the search (a K+1-ary search; 1 = the
    /// bisection; 0 = as many as the jobs at once have room for, locally or on Ray). Wins
    /// over the config's `[ae] parallel`.
    #[arg(long, value_name = "K")]
    parallel: Option<usize>,
}

/// Which experiment, with its own argument.
enum Experiment {
    Embed {
        compare: Option<PathBuf>,
    },
    Approx {
        upper_from: Option<PathBuf>,
        parallel: Option<usize>,
    },
}

impl Experiment {
    fn command(&self) -> &'static str {
        match self {
            Experiment::Embed { .. } => "embed",
            Experiment::Approx { .. } => "approx",
        }
    }
}

pub fn embed(args: EmbedArgs) -> Result<ExitCode> {
    run(
        args.common,
        Experiment::Embed {
            compare: args.compare,
        },
    )
}

pub fn approx(args: ApproxArgs) -> Result<ExitCode> {
    run(
        args.common,
        Experiment::Approx {
            upper_from: args.upper_from,
            parallel: args.parallel,
        },
    )
}

fn run(args: ExperimentArgs, which: Experiment) -> Result<ExitCode> {
    set_threads(0);
    let overrides = Overrides {
        seeds: args.seeds.clone(),
        episodes: args.episodes,
        deterministic: args.deterministic,
        ae_parallel: match which {
            Experiment::Approx { parallel, .. } => parallel,
            Experiment::Embed { .. } => None,
        },
    };
    let (cfg, text) = ExperimentConfig::load_with(&args.config, &overrides)?;
    let command = which.command();
    let dir = args
        .out
        .clone()
        .unwrap_or_else(|| PathBuf::from("runs").join(format!("{command}-{}", cfg.name)));
    let quiet = args.quiet || args.json;
    let multi = indicatif::MultiProgress::new();
    let overall = if quiet {
        indicatif::ProgressBar::hidden()
    } else {
        let planned = match which {
            Experiment::Embed { .. } => se_embed::pipeline::planned_steps(&cfg)?,
            Experiment::Approx { .. } => se_embed::approx::planned_steps(&cfg)?,
        };
        let bar = multi.add(indicatif::ProgressBar::new(planned));
        bar.set_style(se_run::train::progress_style());
        bar.set_prefix(format!("{command} {} (all stages)", cfg.name));
        bar
    };
    let ctx = StageContext {
        quiet,
        multi: Some(multi),
        overall: Some(overall.clone()),
        interrupt: Some(signals::install()?),
        executor: super::cluster::executor(
            cfg.executor.as_ref(),
            &args.executor,
            &dir,
            quiet,
            cfg.side_by_side(),
        )?,
    };
    let result = match &which {
        Experiment::Embed { compare } => {
            se_embed::pipeline::run_embed(&cfg, &text, &dir, &ctx, compare.as_deref())
        }
        Experiment::Approx { upper_from, .. } => {
            se_embed::approx::run_approx(&cfg, &text, &dir, &ctx, upper_from.as_deref())
        }
    };
    overall.finish_and_clear();
    let report = match result {
        Ok(r) => r,
        Err(e)
            if e.downcast_ref::<Interrupted>().is_some()
                || e.chain().any(|c| c.is::<Interrupted>()) =>
        {
            eprintln!(
                "interrupted; run the same command again to continue from the checkpoints in {}",
                dir.display()
            );
            return Ok(signals::stopped_status());
        }
        Err(e) => return Err(e),
    };
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", Summary::new(&report, &dir));
    }
    Ok(ExitCode::SUCCESS)
}
