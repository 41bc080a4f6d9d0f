//! `safe-embed render`: a driving scenario drawn top-down, with trajectories.

use std::path::PathBuf;
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::Result;
use clap::Args;

#[derive(Args)]
pub struct RenderArgs {
    /// Built-in scenario name (turns, turns-wide) or a scenario TOML file.
    #[arg(long)]
    scenario: String,
    /// Trajectory files (JSON lines, as written by `eval --trajectories`); repeatable.
    #[arg(long = "trajectory")]
    trajectories: Vec<PathBuf>,
    /// Also draw the scripted driver's trajectory.
    #[arg(long)]
    scripted: bool,
    /// Output picture: .svg or .png.
    #[arg(short = 'o', long)]
    output: PathBuf,
}

pub fn run(args: RenderArgs) -> Result<ExitCode> {
    let scenario = Arc::new(se_drive::Scenario::load(&args.scenario)?);
    let mut trajectories = Vec::new();
    if args.scripted {
        let (mut t, _) =
            se_drive::scripted::drive_episode(&scenario, &se_drive::DriveConfig::default(), 0);
        t.label = "scripted driver".into();
        trajectories.push(t);
    }
    for file in &args.trajectories {
        trajectories.extend(se_drive::render::read_trajectory_jsonl(file)?);
    }
    se_drive::render::render(&scenario, &trajectories, &args.output)?;
    println!("wrote {}", args.output.display());
    Ok(ExitCode::SUCCESS)
}
