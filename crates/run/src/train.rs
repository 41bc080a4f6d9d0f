//! One training run, start to finish: run directory, logs, checkpoints, Ctrl-C, the final
//! evaluation and `summary.json`.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Arc;
use std::time::Instant;

use anyhow::{anyhow, Context, Result};
use indicatif::{MultiProgress, ProgressBar, ProgressStyle};
use se_lexrl::checkpoint::{latest_checkpoint, load_policy, save_policy};
use se_lexrl::eval::{evaluate, EvalSummary};
use se_lexrl::{LppoConfig, Policy, TrainConfig, Trainer};
use se_runlog::{
    move_aside, new_run_dir, truncate_rows, write_json_atomic, write_text_atomic, ProgressLog,
};
use serde::{Deserialize, Serialize};

use crate::config::{config_hash, to_toml, Algo, RunConfig};
use crate::registry::{make_eval_vec_env, make_vec_env};
use crate::selection::{
    choose, scoring_weights, Selection, Selector, CANDIDATES_DIR, LEGACY_CANDIDATES_DIR,
};

/// How a run is driven (not part of its config).
#[derive(Clone, Default)]
pub struct TrainOptions {
    /// Continue the run in this directory from its latest checkpoint.
    pub resume: Option<PathBuf>,
    /// Use exactly this directory for a new run (instead of `runs/<algo>-<env>/seed-…`).
    pub run_dir: Option<PathBuf>,
    pub quiet: bool,
    /// Set by the Ctrl-C handler: checkpoint after the current update, then stop.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Draw the progress bar inside this multi-bar display (a pipeline's), with this prefix.
    pub multi: Option<(MultiProgress, String)>,
    /// A pipeline-wide bar advanced by every env step this run takes.
    pub overall: Option<ProgressBar>,
}

/// `summary.json` (docs/design.md §8).
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Summary {
    pub algo: String,
    pub env: String,
    pub seed: u64,
    pub env_steps: u64,
    pub wall_s: f64,
    pub steps_per_s: f64,
    pub objectives: Vec<String>,
    pub order: Vec<String>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub final_coefficients: Option<BTreeMap<String, f64>>,
    #[serde(skip_serializing_if = "Option::is_none")]
    pub weights: Option<BTreeMap<String, f64>>,
    /// LPPO: the lowest weights it can report, `lppo.floor` or `β_j / β_lowest` (see
    /// `Trainer::weight_floor`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub weight_floor: Option<BTreeMap<String, f64>>,
    /// LPPO with the frontier rule: its final threshold estimates `ŵ_j` (the last `signal/*`),
    /// for every objective but the lowest priority.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub threshold_estimates: Option<BTreeMap<String, f64>>,
    /// LPPO: per objective but the lowest priority, the rule's threshold estimate `ŵ` with
    /// its interval, the weight used, the floor and whether the weight is measured or
    /// floored (see `se_lexrl::lagrange::ThresholdReport`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub thresholds: Option<BTreeMap<String, se_lexrl::lagrange::ThresholdReport>>,
    /// The scalarisation the run trained on, if any.
    #[serde(skip_serializing_if = "Option::is_none")]
    pub trained_on_weights: Option<String>,
    pub updates: u64,
    pub config_hash: String,
    /// With `[selection]` on: which candidate `policy/` is (the evaluation below is of it).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selected: Option<Selection>,
    pub eval: EvalSummary,
    pub eval_wall_s: f64,
}

/// How a run ended.
pub enum TrainOutcome {
    Finished {
        run_dir: PathBuf,
        summary: Box<Summary>,
    },
    /// Stopped by Ctrl-C after writing a checkpoint.
    Interrupted { run_dir: PathBuf },
}

/// The trainer's config from a run config.
pub fn train_config(cfg: &RunConfig) -> TrainConfig {
    TrainConfig {
        seed: cfg.seed,
        total_steps: cfg.steps,
        ppo: cfg.ppo.clone(),
        lppo: (cfg.algo == Algo::Lppo).then(|| LppoConfig {
            warmup_hold: cfg.warmup.hold,
            warmup_ramp: cfg.warmup.ramp,
            ..cfg.lppo.clone()
        }),
    }
}

/// Trains (or resumes) a run and evaluates its final policy.
pub fn train(cfg: &RunConfig, opts: &TrainOptions) -> Result<TrainOutcome> {
    let env = make_vec_env(&cfg.env, cfg.ppo.num_envs, cfg, cfg.ppo.parallel_envs)?;
    let (mut trainer, run_dir, append) = match &opts.resume {
        Some(dir) => {
            let ckpt = latest_checkpoint(dir)?
                .ok_or_else(|| anyhow!("{}: no checkpoint to resume from", dir.display()))?;
            let (trainer, exact) = Trainer::resume(train_config(cfg), env, &ckpt)?;
            if !exact && !opts.quiet {
                eprintln!(
                    "note: {} cannot save its state; resumed with freshly reset envs",
                    cfg.env
                );
            }
            // Candidates of a run written before `[validation]` became `[selection]`.
            let legacy = dir.join(LEGACY_CANDIDATES_DIR);
            if legacy.exists() && !dir.join(CANDIDATES_DIR).exists() {
                std::fs::rename(&legacy, dir.join(CANDIDATES_DIR))
                    .with_context(|| format!("cannot rename {}", legacy.display()))?;
            }
            let csv = dir.join("progress.csv");
            if csv.exists() {
                truncate_rows(&csv, trainer.updates() as usize)?;
            }
            (trainer, dir.clone(), true)
        }
        None => {
            let dir = match &opts.run_dir {
                Some(d) => {
                    std::fs::create_dir_all(d)
                        .with_context(|| format!("cannot create {}", d.display()))?;
                    d.clone()
                }
                None => new_run_dir(Path::new(&cfg.run.out), cfg.algo.name(), &cfg.env, cfg.seed)?,
            };
            // Candidates of an earlier attempt that left no checkpoint must not be chosen
            // from: they are kept, under another name.
            let old = dir.join(CANDIDATES_DIR);
            if old.exists() {
                move_aside(&old).with_context(|| format!("cannot move {} aside", old.display()))?;
            }
            write_text_atomic(&dir.join("config.toml"), &to_toml(cfg))?;
            (Trainer::new(train_config(cfg), env)?, dir, false)
        }
    };
    let bar = progress_bar(cfg, &trainer, opts);
    let mut selector = Selector::new(cfg, &run_dir, &trainer)?;
    // Opened at the first update: its columns are that update's record keys.
    let mut log: Option<ProgressLog> = None;
    while !trainer.is_done() {
        let records = trainer
            .update()
            .map_err(|e| anyhow!("{e} (run directory {})", run_dir.display()))?;
        if log.is_none() {
            let columns = records.keys().map(String::from).collect();
            log = Some(
                ProgressLog::open(&run_dir, columns, cfg.run.tensorboard, append)
                    .with_context(|| format!("cannot write logs in {}", run_dir.display()))?,
            );
        }
        if let Some(log) = &mut log {
            log.write(&records.values().collect::<Vec<_>>())?;
        }
        if let Some(v) = selector.as_mut() {
            v.after_update(&trainer, trainer.is_done())?;
        }
        bar.set_position(trainer.env_steps());
        if let Some(overall) = &opts.overall {
            overall.inc(trainer.steps_per_update());
        }
        let first_return = records.iter().find(|(k, _)| k.starts_with("return/"));
        if let Some((_, r)) = first_return.filter(|(_, r)| r.is_finite()) {
            bar.set_message(format!("return {r:.1}"));
        }
        let interrupted = opts
            .interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst));
        if interrupted || trainer.updates() % cfg.run.checkpoint_every == 0 {
            trainer.save_checkpoint(&run_dir)?;
        }
        if interrupted {
            bar.abandon_with_message("interrupted: checkpoint written");
            return Ok(TrainOutcome::Interrupted { run_dir });
        }
    }
    trainer.save_checkpoint(&run_dir)?;
    let (policy, selected) = match &selector {
        None => (trainer.policy().clone(), None),
        Some(v) => {
            save_policy(trainer.policy(), &run_dir.join("policy-last"))?;
            let weights = scoring_weights(cfg, &trainer, v.objectives())?;
            let (policy, selection) = choose(&run_dir, v.objectives(), &weights)?;
            (policy, Some(selection))
        }
    };
    save_policy(&policy, &run_dir.join("policy"))?;
    bar.finish_and_clear();
    let summary = summarise(cfg, &trainer, &policy, selected)?;
    write_json_atomic(&run_dir.join("summary.json"), &summary)?;
    Ok(TrainOutcome::Finished {
        run_dir,
        summary: Box::new(summary),
    })
}

fn progress_bar(cfg: &RunConfig, trainer: &Trainer, opts: &TrainOptions) -> ProgressBar {
    if opts.quiet {
        return ProgressBar::hidden();
    }
    let mut bar = ProgressBar::new(trainer.total_updates() * trainer.steps_per_update());
    if let Some((multi, _)) = &opts.multi {
        bar = multi.add(bar);
    }
    bar.set_style(
        ProgressStyle::with_template(
            "{prefix} [{bar:30}] {human_pos}/{human_len} steps  {per_sec}  ETA {eta}  {msg}",
        )
        .expect("valid template")
        .progress_chars("=> "),
    );
    match &opts.multi {
        Some((_, prefix)) => bar.set_prefix(prefix.clone()),
        None => bar.set_prefix(format!("{} {} seed {}", cfg.algo.name(), cfg.env, cfg.seed)),
    }
    bar.set_position(trainer.env_steps());
    bar
}

/// The final evaluation of `policy` as `cfg.eval` asks, on the raw (unscalarised) env; with
/// that env's objective names.
fn final_evaluation(cfg: &RunConfig, policy: &Policy) -> Result<(EvalSummary, Vec<String>)> {
    let mut env = make_eval_vec_env(&cfg.env, cfg.eval.num_envs, cfg)?;
    let outcome = evaluate(
        policy,
        env.as_mut(),
        cfg.eval.episodes,
        cfg.eval.deterministic,
        cfg.seed.wrapping_add(cfg.eval.seed_offset),
        0,
    )?;
    let summary = EvalSummary::new(env.spec(), &outcome.episodes, cfg.eval.deterministic);
    Ok((summary, env.spec().objectives.clone()))
}

/// Do `a` and `b` describe the same training, whatever their `[eval]` sections say?
pub fn same_training(a: &RunConfig, b: &RunConfig) -> bool {
    let strip = |c: &RunConfig| RunConfig {
        eval: Default::default(),
        ..c.clone()
    };
    config_hash(&strip(a)) == config_hash(&strip(b))
}

/// A finished run evaluated again with `cfg`'s `[eval]` settings (`cfg` must describe the
/// same training, see [`same_training`]): the final policy is evaluated, and `summary.json`,
/// then `config.toml`, are rewritten atomically (interrupted in between, the directory still
/// reads as "evaluated the old way" and a second call redoes it). Training is not touched.
pub fn reevaluate(run_dir: &Path, cfg: &RunConfig) -> Result<Summary> {
    let summary_path = run_dir.join("summary.json");
    let text = std::fs::read_to_string(&summary_path)
        .with_context(|| format!("cannot read {}", summary_path.display()))?;
    let mut summary: Summary = serde_json::from_str(&text)
        .with_context(|| format!("{} is not a run summary", summary_path.display()))?;
    let policy = load_policy(&run_dir.join("policy"))
        .with_context(|| format!("{}: no final policy to evaluate", run_dir.display()))?;
    let start = Instant::now();
    summary.eval = final_evaluation(cfg, &policy)?.0;
    summary.eval_wall_s = start.elapsed().as_secs_f64();
    summary.config_hash = config_hash(cfg);
    write_json_atomic(&summary_path, &summary)?;
    write_text_atomic(&run_dir.join("config.toml"), &to_toml(cfg))?;
    Ok(summary)
}

/// Evaluates the reported policy (the last one, or selection's choice) on the raw
/// (unscalarised) env and assembles the summary.
fn summarise(
    cfg: &RunConfig,
    trainer: &Trainer,
    policy: &Policy,
    selected: Option<Selection>,
) -> Result<Summary> {
    let start = Instant::now();
    let (eval, objectives) = final_evaluation(cfg, policy)?;
    let names = &trainer.spec().objectives;
    let named = |v: Vec<f64>| names.iter().cloned().zip(v).collect::<BTreeMap<_, _>>();
    Ok(Summary {
        algo: cfg.algo.name().into(),
        env: cfg.env.clone(),
        seed: cfg.seed,
        env_steps: trainer.env_steps(),
        wall_s: trainer.wall_s(),
        steps_per_s: trainer.env_steps() as f64 / trainer.wall_s().max(1e-9),
        objectives,
        order: trainer.priority_names(),
        final_coefficients: trainer.final_coefficients().map(named),
        weights: trainer.weights().map(named),
        weight_floor: trainer.weight_floor().map(named),
        threshold_estimates: trainer
            .threshold_estimates()
            .map(|w| w.into_iter().map(|(j, v)| (names[j].clone(), v)).collect()),
        thresholds: trainer
            .threshold_report()
            .map(|r| r.into_iter().map(|(j, v)| (names[j].clone(), v)).collect()),
        trained_on_weights: (!cfg.weights.is_empty()).then(|| cfg.weights.to_string()),
        updates: trainer.updates(),
        config_hash: config_hash(cfg),
        selected,
        eval,
        eval_wall_s: start.elapsed().as_secs_f64(),
    })
}
