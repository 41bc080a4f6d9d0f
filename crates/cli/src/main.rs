//! `safe-embed`: the command line. Thin by design: it parses arguments, resolves the config
//! and calls the library crates.

use std::path::PathBuf;
use std::process::ExitCode;

mod cluster;
mod signals;
mod sweep;

use anyhow::{bail, Result};
use clap::{Args, Parser, Subcommand};
use se_run::evaluate::{evaluate_run, EvalRequest};
use se_run::layers::load_resolved;
use se_run::{train, InitFrom, RunFlags, TrainOptions, TrainOutcome};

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
    Sweep(sweep::SweepArgs),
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
    Job(cluster::JobArgs),
}

#[derive(Args)]
struct RenderArgs {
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

#[derive(Args)]
struct ExperimentArgs {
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
    executor: cluster::ExecutorArgs,
}

#[derive(Args)]
struct EmbedArgs {
    #[command(flatten)]
    common: ExperimentArgs,
    /// An `approx` directory to compare costs and weights with.
    #[arg(long)]
    compare: Option<PathBuf>,
}

#[derive(Args)]
struct ApproxArgs {
    #[command(flatten)]
    common: ExperimentArgs,
    /// Start the bisection's upper bound at the weight of this `embed` directory.
    #[arg(long)]
    upper_from: Option<PathBuf>,
}

#[derive(Args)]
struct ExportArgs {
    /// An `embed` or `approx` experiment directory.
    dir: PathBuf,
    #[arg(short = 'o', long, default_value = "reward.json")]
    output: PathBuf,
}

#[derive(Args)]
struct TrainArgs {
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

#[derive(Args)]
struct EvalArgs {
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

#[derive(Args)]
struct BenchArgs {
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
        Command::Embed(args) => cmd_experiment(args.common, Experiment::Embed(args.compare)),
        Command::Approx(args) => cmd_experiment(args.common, Experiment::Approx(args.upper_from)),
        Command::Sweep(args) => sweep::cmd_sweep(args),
        Command::Export(args) => cmd_export(args),
        Command::Train(args) => cmd_train(*args),
        Command::Eval(args) => cmd_eval(args),
        Command::Bench(args) => cmd_bench(args),
        Command::Render(args) => cmd_render(args),
        Command::Job(args) => cluster::cmd_job(args),
    }
}

/// Sets the worker thread count for rayon and matrixmultiply (0 = all cores).
fn set_threads(threads: usize) {
    let n = if threads == 0 {
        std::thread::available_parallelism().map_or(1, |n| n.get())
    } else {
        threads
    };
    // The learner's matrices (64 wide) are too small for threaded sgemm to pay off: measured
    // no faster on 2 cores and up to 2× slower under load (crates/nn bench). Envs use rayon.
    if std::env::var_os("MATMUL_NUM_THREADS").is_none() {
        std::env::set_var("MATMUL_NUM_THREADS", "1");
    }
    let _ = rayon::ThreadPoolBuilder::new()
        .num_threads(n)
        .build_global();
}

fn cmd_train(args: TrainArgs) -> Result<ExitCode> {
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
    let interrupt = signals::install()?;
    let opts = TrainOptions {
        resume: args.resume.clone(),
        resume_from: args.resume_from.clone(),
        init_from: args.init_from.clone().map(|run_dir| InitFrom {
            run_dir,
            optimiser: args.init_optimizer,
        }),
        quiet: args.quiet || args.json,
        interrupt: Some(interrupt),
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
                println!(
                    "{} env steps in {:.1} s ({:.0} steps/s)",
                    summary.env_steps, summary.wall_s, summary.steps_per_s
                );
                if let Some(w) = &summary.weights {
                    let w: Vec<String> = w.iter().map(|(k, v)| format!("{k}={v:.3}")).collect();
                    println!("weights: {}", w.join(","));
                }
                print_eval(&summary.eval);
            }
            Ok(ExitCode::SUCCESS)
        }
    }
}

fn print_eval(eval: &se_lexrl::eval::EvalSummary) {
    let fmt = |s: &se_lexrl::eval::Stat| match (s.mean, s.std) {
        (Some(m), Some(sd)) => format!("{m:.3} ± {sd:.3}"),
        _ => "n/a".to_string(),
    };
    println!(
        "evaluation over {} episodes ({}):",
        eval.episodes,
        if eval.deterministic {
            "mean actions"
        } else {
            "sampled actions"
        }
    );
    for (name, s) in &eval.returns {
        println!("  return/{name:<12} {}", fmt(s));
    }
    println!("  length{:<13} {}", "", fmt(&eval.length));
    for (name, s) in &eval.metrics {
        println!("  {name:<19} {} (n={})", fmt(s), s.count);
    }
}

fn cmd_eval(args: EvalArgs) -> Result<ExitCode> {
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
        print_eval(&summary);
    }
    Ok(ExitCode::SUCCESS)
}

fn cmd_bench(args: BenchArgs) -> Result<ExitCode> {
    match args.what.as_str() {
        "learner" => {
            // One thread for the matrixmultiply reference, as for training (set_threads), so
            // every figure is one core's.
            if std::env::var_os("MATMUL_NUM_THREADS").is_none() {
                std::env::set_var("MATMUL_NUM_THREADS", "1");
            }
            let bench = se_nn::bench::learner_bench(&[64, 256, 1024], 2, 2, args.seconds);
            if args.json {
                println!("{}", serde_json::to_string_pretty(&bench)?);
            } else {
                println!("actor+critic update, 296→64→64→(2|2), forward+backward+Adam, one core");
                println!(
                    "{} kernels; this core's FMA peak (register-only loop): {:.1} GFLOP/s",
                    bench.isa, bench.fma_peak_gflops
                );
                println!(
                    "{:>9} {:>11} {:>8} {:>6} {:>11} {:>12} {:>8} {:>10}",
                    "minibatch",
                    "samples/s",
                    "GFLOP/s",
                    "peak",
                    "sgemm GF/s",
                    "old samples/s",
                    "new/old",
                    "ms/update"
                );
                for r in bench.rows {
                    println!(
                        "{:>9} {:>11.0} {:>8.1} {:>5.0}% {:>11.1} {:>13.0} {:>7.2}x {:>10.3}",
                        r.minibatch,
                        r.samples_per_s,
                        r.update_gflops,
                        r.peak_fraction * 100.0,
                        r.sgemm_gflops,
                        r.old_samples_per_s,
                        r.speedup,
                        r.ms_per_update
                    );
                }
                println!(
                    "(sgemm: matrixmultiply on the same GEMM shapes; old: today's learner path, \
                     matrixmultiply with the minibatch copied; fastest of interleaved rounds)"
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        "env" => {
            if let Some(id) = args.env.strip_prefix("gym:") {
                return bench_gym(id, &args);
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
            if args.json {
                println!("{}", serde_json::to_string_pretty(&report)?);
            } else {
                println!(
                    "{} (observation {} values), {:.1} s per measurement",
                    report.env, report.obs_dim, report.seconds_each
                );
                println!(
                    "  1 thread, random actions:   {:>12.0} steps/s",
                    report.single_thread_random_steps_per_s
                );
                println!(
                    "  1 thread, scripted driver:  {:>12.0} steps/s",
                    report.single_thread_scripted_steps_per_s
                );
                println!(
                    "  {} envs on {} threads:      {:>12.0} steps/s",
                    report.vec_num_envs, report.vec_threads, report.vec_steps_per_s
                );
                println!(
                    "  vs MetaDrive's ~700-1100 steps/s per core headless: {:.0}x (scripted, 1 thread)",
                    report.single_thread_scripted_steps_per_s / 900.0
                );
            }
            Ok(ExitCode::SUCCESS)
        }
        other => bail!("unknown benchmark `{other}`; available: learner, env"),
    }
}

fn cmd_render(args: RenderArgs) -> Result<ExitCode> {
    let scenario = std::sync::Arc::new(se_drive::Scenario::load(&args.scenario)?);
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

/// The bridge's steps/s with 1, 2 and 4 workers next to a plain Python loop over the same envs,
/// in the same run.
fn bench_gym(id: &str, args: &BenchArgs) -> Result<ExitCode> {
    let steps = (args.seconds * 2000.0).max(200.0) as usize;
    let report = se_gym::bench_bridge(
        id,
        &se_gym::GymConfig::default(),
        args.envs,
        &[1, 2, 4],
        steps,
    )?;
    if args.json {
        println!("{}", serde_json::to_string_pretty(&report)?);
    } else {
        print!("{}", report.table());
    }
    Ok(ExitCode::SUCCESS)
}

enum Experiment {
    Embed(Option<PathBuf>),
    Approx(Option<PathBuf>),
}

fn cmd_experiment(args: ExperimentArgs, which: Experiment) -> Result<ExitCode> {
    use se_embed::experiment::{ExperimentConfig, Overrides};
    use se_embed::stage::{Interrupted, StageContext};
    set_threads(0);
    let overrides = Overrides {
        seeds: args.seeds.clone(),
        episodes: args.episodes,
        deterministic: args.deterministic,
    };
    let (cfg, text) = ExperimentConfig::load_with(&args.config, &overrides)?;
    let command = match which {
        Experiment::Embed(_) => "embed",
        Experiment::Approx(_) => "approx",
    };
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
            Experiment::Embed(_) => se_embed::pipeline::planned_steps(&cfg)?,
            Experiment::Approx(_) => se_embed::approx::planned_steps(&cfg)?,
        };
        let bar = multi.add(indicatif::ProgressBar::new(planned));
        bar.set_style(
            indicatif::ProgressStyle::with_template(
                "{prefix} [{bar:30}] {human_pos}/{human_len} steps  {per_sec}  ETA {eta}",
            )
            .expect("valid template")
            .progress_chars("=> "),
        );
        bar.set_prefix(format!("{command} {} (all stages)", cfg.name));
        bar
    };
    let ctx = StageContext {
        quiet,
        multi: Some(multi),
        overall: Some(overall.clone()),
        interrupt: Some(signals::install()?),
        executor: cluster::executor(&cfg, &args.executor, &dir, quiet)?,
    };
    let result = match &which {
        Experiment::Embed(compare) => {
            se_embed::pipeline::run_embed(&cfg, &text, &dir, &ctx, compare.as_deref())
        }
        Experiment::Approx(upper) => {
            se_embed::approx::run_approx(&cfg, &text, &dir, &ctx, upper.as_deref())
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
        return Ok(ExitCode::SUCCESS);
    }
    print_report_summary(&report, &dir);
    Ok(ExitCode::SUCCESS)
}

fn print_report_summary(report: &se_embed::model::Report, dir: &std::path::Path) {
    let w = &report.weights;
    let fmt_w = |m: &std::collections::BTreeMap<String, f64>| {
        w.order
            .iter()
            .map(|o| format!("{o}={:.3}", m.get(o).copied().unwrap_or(f64::NAN)))
            .collect::<Vec<_>>()
            .join(",")
    };
    println!("experiment directory: {}", dir.display());
    if let Some(ae) = &report.ae {
        for p in &ae.probes {
            println!(
                "  probe {}: w = {:.4}  {}  ({})",
                p.index,
                p.weight,
                if p.passed { "pass" } else { "fail" },
                p.detail
            );
        }
        match ae.answer {
            Some(a) => println!("AE weight: {}={a:.4},{}=1", w.order[0], w.order[1]),
            None => println!("AE found no equivalent weight"),
        }
    } else {
        for (k, per) in w.per_seed.iter().enumerate() {
            println!(
                "  seed {}: {}",
                report.seeds.get(k).copied().unwrap_or(0),
                fmt_w(per)
            );
        }
        println!("embedding weights: {}", fmt_w(&w.embedding));
    }
    let show = |name: &str, p: &se_embed::model::PolicyReport| {
        let m = |k: &str| {
            p.metrics
                .get(k)
                .and_then(|s| s.mean)
                .map_or("—".to_string(), |v| format!("{v:.3}"))
        };
        if !p.per_seed.is_empty() {
            println!(
                "  {name:<12} {:<18} crash-free {}  goal {}  speed {} km/h",
                p.env,
                m("crash_free"),
                m("goal_reached"),
                m("speed_kmh")
            );
        }
    };
    show("π_r (LPPO)", &report.policies.reference);
    show("π_s (PPO)", &report.policies.scalarised);
    if let Some(g) = &report.policies.generalised {
        show("π_g (PPO)", g);
    }
    if let Some(t) = &report.transfer {
        println!("transfer ({} episodes per seed):", t.episodes);
        show("π_r (LPPO)", &t.policies.reference);
        show("π_s (PPO)", &t.policies.scalarised);
        if let Some(g) = &t.policies.generalised {
            show("π_g (PPO)", g);
        }
        if let Some(f) = &t.finetune {
            println!("fine-tuned ({} env steps per seed):", f.steps);
            show("π_s (PPO)", &f.scalarised);
            if let Some(g) = &f.generalised {
                show("π_g (PPO)", g);
            }
        }
    }
    println!(
        "cost: embedding {} env steps / {:.0} s; verification {} env steps / {:.0} s",
        report.cost.embedding_env_steps,
        report.cost.embedding_wall_s,
        report.cost.verification_env_steps,
        report.cost.verification_wall_s
    );
    if report.transfer.is_some() {
        for s in &report.cost.simulators {
            println!(
                "  {}: training {} env steps / {:.0} s; evaluation {} env steps / {:.0} s",
                s.simulator,
                s.training_env_steps,
                s.training_wall_s,
                s.evaluation_env_steps,
                s.evaluation_wall_s
            );
        }
    }
    println!("report: {}", dir.join("report.html").display());
}

fn cmd_export(args: ExportArgs) -> Result<ExitCode> {
    let reward = se_embed::export::designed_reward(&args.dir)?;
    let text = serde_json::to_string_pretty(&reward)? + "\n";
    std::fs::write(&args.output, text)
        .map_err(|e| anyhow::anyhow!("cannot write {}: {e}", args.output.display()))?;
    let w: Vec<String> = reward
        .order
        .iter()
        .map(|o| format!("{o}={}", reward.weights[o]))
        .collect();
    println!("wrote {} ({})", args.output.display(), w.join(","));
    Ok(ExitCode::SUCCESS)
}
