//! `safe-embed export`: the designed reward of an `embed`/`approx` directory as `reward.json`.

use std::path::PathBuf;
use std::process::ExitCode;

use anyhow::{anyhow, Result};
use clap::Args;

#[derive(Args)]
pub struct ExportArgs {
    /// An `embed` or `approx` experiment directory.
    dir: PathBuf,
    #[arg(short = 'o', long, default_value = "reward.json")]
    output: PathBuf,
}

pub fn run(args: ExportArgs) -> Result<ExitCode> {
    let reward = se_embed::export::designed_reward(&args.dir)?;
    let text = serde_json::to_string_pretty(&reward)? + "\n";
    std::fs::write(&args.output, text)
        .map_err(|e| anyhow!("cannot write {}: {e}", args.output.display()))?;
    let w: Vec<String> = reward
        .order
        .iter()
        .map(|o| format!("{o}={}", reward.weights[o]))
        .collect();
    println!("wrote {} ({})", args.output.display(), w.join(","));
    Ok(ExitCode::SUCCESS)
}
