//! `safe-embed sweep FILE`: reads the sweep file, runs (or reuses) its grid of runs and
//! prints where the results table is (the work is `se_embed::sweep`'s).

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::Result;
use clap::Args;
use se_embed::executor::StageContext;
use se_embed::grid::Sweep;
use se_embed::stage::Interrupted;

#[derive(Args)]
pub struct SweepArgs {
    /// The sweep file (TOML): `command`, `base`, `envs`, `seeds`, `[grid]`, `figures`
    /// (configs/sweep-example.toml).
    file: PathBuf,
    /// The sweep's directory (default: the file's `out`, else runs/sweep-<file name>).
    /// Re-running on it reuses finished runs.
    #[arg(long)]
    out: Option<PathBuf>,
    /// No progress display.
    #[arg(long)]
    quiet: bool,
    #[command(flatten)]
    executor: super::cluster::ExecutorArgs,
}

pub fn cmd_sweep(args: SweepArgs) -> Result<ExitCode> {
    super::set_threads(0);
    let sweep = Sweep::load(&args.file)?;
    let dir = args
        .out
        .clone()
        .or_else(|| sweep.out.clone())
        .unwrap_or_else(|| {
            let stem = args.file.file_stem().unwrap_or_default().to_string_lossy();
            PathBuf::from("runs").join(format!("sweep-{stem}"))
        });
    let multi = indicatif::MultiProgress::new();
    let ctx = StageContext {
        quiet: args.quiet,
        multi: (!args.quiet).then_some(multi),
        overall: None,
        interrupt: Some(crate::signals::install()?),
        // A sweep's runs are independent: as many at once as the cluster has CPUs.
        executor: super::cluster::executor(None, &args.executor, &dir, args.quiet, 1)?,
    };
    let results = match se_embed::sweep::run_sweep(&sweep, &dir, &ctx) {
        Ok(r) => r,
        Err(e) if e.chain().any(|c| c.is::<Interrupted>()) => {
            eprintln!(
                "interrupted; run the same command again to continue from {}",
                dir.display()
            );
            return Ok(crate::signals::stopped_status());
        }
        Err(e) => return Err(e),
    };
    let reused = results.runs.iter().filter(|r| r.reused).count();
    println!("sweep directory: {}", dir.display());
    println!(
        "{} grid points × {} seeds: {} runs ({reused} reused)",
        sweep.points.len(),
        sweep.seeds.len(),
        results.runs.len()
    );
    println!(
        "results: {}, {}, {}",
        dir.join("results.md").display(),
        dir.join("results.csv").display(),
        dir.join("results.svg").display()
    );
    Ok(ExitCode::SUCCESS)
}
