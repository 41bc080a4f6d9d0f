//! Running experiments on a cluster: the executor flags of `embed`, `approx` and `sweep`, and the
//! hidden `safe-embed job` that a Ray task runs on a node (`se_embed::executor::ray`).

use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::ExitCode;
use std::sync::Arc;

use anyhow::{Context, Result};
use clap::Args;
use se_embed::executor::ray::Ray;
use se_embed::executor::settings::{self, ExecutorConfig, ExecutorFlags, ExecutorKind};
use se_embed::executor::spec::{run_spec, JobSpec};
use se_embed::executor::Executor;
use se_embed::executor::StageContext;
use se_embed::stage::Interrupted;

/// Where an experiment's jobs run.
#[derive(Args, Clone, Debug, Default)]
pub struct ExecutorArgs {
    /// `local` (threads of this process; the default) or `ray` (tasks of a Ray cluster).
    /// Wins over the config's `[executor] kind`.
    #[arg(long, value_parser = |s: &str| s.parse::<ExecutorKind>().map_err(|e| e.to_string()))]
    executor: Option<ExecutorKind>,
    /// The Ray cluster's address (HOST:PORT, or `auto`: the cluster this machine is in).
    #[arg(long, value_name = "ADDR")]
    ray_address: Option<String>,
    /// Whether every node sees the experiment directory: `yes`, `no` (run directories
    /// travel with the tasks) or `auto` (ask the nodes; the default).
    #[arg(long, value_name = "yes|no|auto")]
    ray_shared_dir: Option<String>,
}

/// The executor `args` and a config's `[executor]` (`config`) choose for the experiment in
/// `dir` (None: this process); `side_by_side` is how many jobs it wants at once (a stage's
/// seeds: `ExperimentConfig::side_by_side`).
pub fn executor(
    config: Option<&ExecutorConfig>,
    args: &ExecutorArgs,
    dir: &Path,
    quiet: bool,
    side_by_side: usize,
) -> Result<Option<Arc<dyn Executor>>> {
    let flags = ExecutorFlags {
        kind: args.executor,
        ray_address: args.ray_address.clone(),
        shared_dir: args
            .ray_shared_dir
            .as_deref()
            .map(settings::parse_shared_dir)
            .transpose()?,
    };
    let Some(ray) = settings::resolve(config, &flags)? else {
        return Ok(None);
    };
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let ray = Ray::connect(&ray, dir, side_by_side)?;
    if !quiet {
        eprintln!("{}", ray.describe());
    }
    Ok(Some(Arc::new(ray)))
}

/// `safe-embed job`: one stage job, as a Ray task runs it.
#[derive(Args)]
pub struct JobArgs {
    /// The job (JSON, `se_embed::executor::spec::JobSpec`); `-` reads it from stdin.
    #[arg(long, default_value = "-")]
    spec: PathBuf,
}

/// Runs the job and prints its output (JSON) on stdout; a stop by SIGINT or SIGTERM exits
/// 130 or 143 after the training's checkpoint.
pub fn cmd_job(args: JobArgs) -> Result<ExitCode> {
    let text = if args.spec.as_os_str() == "-" {
        let mut text = String::new();
        std::io::stdin()
            .read_to_string(&mut text)
            .context("cannot read the job from stdin")?;
        text
    } else {
        std::fs::read_to_string(&args.spec)
            .with_context(|| format!("cannot read {}", args.spec.display()))?
    };
    let spec: JobSpec = serde_json::from_str(&text).context("the job spec")?;
    super::set_threads(1);
    let ctx = StageContext {
        quiet: true,
        interrupt: Some(crate::signals::install()?),
        ..StageContext::default()
    };
    match run_spec(&spec, &ctx) {
        Ok(output) => {
            println!("{}", serde_json::to_string(&output)?);
            Ok(ExitCode::SUCCESS)
        }
        Err(e) if e.chain().any(|c| c.is::<Interrupted>()) => Ok(crate::signals::stopped_status()),
        Err(e) => Err(e),
    }
}
