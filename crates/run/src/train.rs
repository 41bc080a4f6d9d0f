//! One training run, start to finish: run directory (locked while the run is in it), logs,
//! checkpoints, Ctrl-C and SIGTERM, the final evaluation and `summary.json`.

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
    RunLock,
};
use serde::{Deserialize, Serialize};

use crate::config::{config_hash, to_toml, Algo, RunConfig};
use crate::horizon;
use crate::limits::{available_bytes, check_memory};
use crate::registry::{make_eval_vec_env, make_vec_env};
use crate::resume::{candidates, set_aside_newer};
use crate::selection::{
    choose, scoring_weights, Selection, Selector, CANDIDATES_DIR, LEGACY_CANDIDATES_DIR,
};

/// How a run is driven (not part of its config).
#[derive(Clone, Default)]
pub struct TrainOptions {
    /// Continue the run in this directory from its newest checkpoint that loads.
    pub resume: Option<PathBuf>,
    /// With `resume`: continue from this checkpoint (`update-<n>`) instead.
    pub resume_from: Option<String>,
    /// Use exactly this directory for a new run (instead of `runs/<algo>-<env>/seed-…`).
    pub run_dir: Option<PathBuf>,
    /// Start a new run's networks from another run's (fine-tuning).
    pub init_from: Option<InitFrom>,
    pub quiet: bool,
    /// Set by the Ctrl-C / SIGTERM handler: checkpoint after the current update, then stop.
    pub interrupt: Option<Arc<AtomicBool>>,
    /// Draw the progress bar inside this multi-bar display (a pipeline's), with this prefix.
    pub multi: Option<(MultiProgress, String)>,
    /// A pipeline-wide bar advanced by every env step this run takes.
    pub overall: Option<ProgressBar>,
}

/// Where a new run's networks start (`train --init-from RUN_DIR [--init-optimizer]`): the policy
/// another run reports (`policy/`: actor, critics, normalisers), or with `optimiser` its latest
/// checkpoint's policy and Adam moments. The env may be any with the same spaces and number of
/// objectives — another track, or MetaDrive through the bridge. The run records it in
/// `init-from.json`.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct InitFrom {
    pub run_dir: PathBuf,
    pub optimiser: bool,
}

impl InitFrom {
    /// The directory the networks are read from.
    pub fn source(&self) -> Result<PathBuf> {
        let policy = self.run_dir.join("policy");
        if !self.optimiser && policy.join("policy.json").exists() {
            return Ok(policy);
        }
        latest_checkpoint(&self.run_dir)?.ok_or_else(|| {
            anyhow!(
                "--init-from {}: no {} to start from",
                self.run_dir.display(),
                if self.optimiser {
                    "checkpoint (--init-optimizer reads the latest checkpoint's optimiser)"
                } else {
                    "policy/ or checkpoint"
                }
            )
        })
    }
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

/// What `safe-embed train` prints when a run finishes: its speed, the weights it reports
/// and its final evaluation.
impl std::fmt::Display for Summary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        writeln!(
            f,
            "{} env steps in {:.1} s ({:.0} steps/s)",
            self.env_steps, self.wall_s, self.steps_per_s
        )?;
        if let Some(w) = &self.weights {
            let w: Vec<String> = w.iter().map(|(k, v)| format!("{k}={v:.3}")).collect();
            writeln!(f, "weights: {}", w.join(","))?;
        }
        write!(f, "{}", self.eval)
    }
}

/// How a run ended.
pub enum TrainOutcome {
    Finished {
        run_dir: PathBuf,
        summary: Box<Summary>,
    },
    /// Stopped by Ctrl-C or SIGTERM: after writing a checkpoint, or — when the update could
    /// not finish (a Python env that hangs) — with the last checkpoint written before.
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

/// Trains (or resumes) a run and evaluates its final policy. The run directory is locked for
/// the whole call: a second process training or resuming in it is refused.
pub fn train(cfg: &RunConfig, opts: &TrainOptions) -> Result<TrainOutcome> {
    let (mut trainer, run_dir, append, _lock) = match &opts.resume {
        Some(dir) => {
            let lock = RunLock::acquire(dir)?;
            let trainer = resume_trainer(cfg, dir, opts)?;
            // Candidates of a run written before `[validation]` became `[selection]`.
            let legacy = dir.join(LEGACY_CANDIDATES_DIR);
            if legacy.exists() && !dir.join(CANDIDATES_DIR).exists() {
                std::fs::rename(&legacy, dir.join(CANDIDATES_DIR))
                    .with_context(|| format!("cannot rename {}", legacy.display()))?;
            }
            let csv = dir.join("progress.csv");
            if csv.exists() {
                let updates = trainer.updates() as usize;
                let kept = truncate_rows(&csv, updates)?;
                if kept < updates {
                    eprintln!(
                        "warning: {} has only {kept} whole rows for the checkpoint's {updates} \
                         updates; the missing rows cannot be recovered",
                        csv.display()
                    );
                }
            }
            (trainer, dir.clone(), true, lock)
        }
        None => {
            let env = make_vec_env(&cfg.env, cfg.ppo.num_envs, cfg, cfg.ppo.parallel_envs)?;
            // Checked before the learner is built, and the learner is built before the run
            // directory is made: a refused config leaves no directory behind.
            check_memory(cfg, env.spec(), available_bytes())?;
            let mut trainer = Trainer::new(train_config(cfg), env)?;
            add_mean_action_env(&mut trainer, cfg)?;
            if let Some(init) = &opts.init_from {
                let source = init.source()?;
                trainer
                    .init_from(&source, init.optimiser)
                    .with_context(|| format!("--init-from {}", init.run_dir.display()))?;
            }
            let dir = match &opts.run_dir {
                Some(d) => {
                    std::fs::create_dir_all(d)
                        .with_context(|| format!("cannot create {}", d.display()))?;
                    d.clone()
                }
                None => new_run_dir(Path::new(&cfg.run.out), cfg.algo.name(), &cfg.env, cfg.seed)?,
            };
            let lock = RunLock::acquire(&dir)?;
            // Candidates of an earlier attempt that left no checkpoint must not be chosen
            // from: they are kept, under another name.
            let old = dir.join(CANDIDATES_DIR);
            if old.exists() {
                move_aside(&old).with_context(|| format!("cannot move {} aside", old.display()))?;
            }
            write_text_atomic(&dir.join("config.toml"), &to_toml(cfg))?;
            if let Some(init) = &opts.init_from {
                write_json_atomic(&dir.join("init-from.json"), init)?;
            }
            (trainer, dir, false, lock)
        }
    };
    let bar = progress_bar(cfg, &trainer, opts);
    let mut selector = Selector::new(cfg, &run_dir, &trainer)?;
    let stop_requested = || {
        opts.interrupt
            .as_ref()
            .is_some_and(|f| f.load(Ordering::SeqCst))
    };
    // Opened at the first update: its columns are that update's record keys.
    let mut log: Option<ProgressLog> = None;
    while !trainer.is_done() {
        let records = match trainer.update() {
            Ok(records) => records,
            // The stop request came while the update could not finish (a hanging Python env
            // is given up on after the stop): the last checkpoint stands.
            Err(e) if stop_requested() => {
                eprintln!(
                    "stopped during update {} ({e}); no checkpoint for it: a resume continues \
                     from the last one",
                    trainer.updates() + 1
                );
                bar.abandon_with_message("interrupted: last checkpoint kept");
                return Ok(TrainOutcome::Interrupted { run_dir });
            }
            Err(e) => {
                let kept = match latest_checkpoint(&run_dir) {
                    Ok(Some(c)) => format!("the last checkpoint, {}, is kept", c.display()),
                    _ => "no checkpoint was written yet".to_string(),
                };
                return Err(anyhow!("{e}; {kept} (run directory {})", run_dir.display()));
            }
        };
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
        let interrupted = stop_requested();
        if interrupted || trainer.updates() % cfg.run.checkpoint_every == 0 {
            trainer.save_checkpoint(&run_dir)?;
        }
        if interrupted {
            bar.abandon_with_message("interrupted: checkpoint written");
            return Ok(TrainOutcome::Interrupted { run_dir });
        }
    }
    trainer.save_checkpoint(&run_dir)?;
    let recent = trainer.recent_episodes();
    let declared = trainer.spec().max_episode_steps;
    if let Some(length) = horizon::undeclared_horizon(recent.episodes(), declared) {
        bar.suspend(|| {
            eprintln!(
                "{}",
                horizon::warning(&cfg.env, recent.episodes().count(), length)
            )
        });
    }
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

/// Gives `trainer` the one env it measures its policy's mean action on, where it wants one
/// (`lppo.mean_action_estimate` on a continuous action space).
fn add_mean_action_env(trainer: &mut Trainer, cfg: &RunConfig) -> Result<()> {
    if trainer.wants_mean_action_env() {
        trainer.set_mean_action_env(make_vec_env(&cfg.env, 1, cfg, false)?)?;
    }
    Ok(())
}

/// The trainer from the newest checkpoint of `dir` that loads — warning about each newer one
/// that does not — or from the one `opts.resume_from` names. Checkpoints newer than the one
/// loaded are set aside (see [`crate::resume`]).
fn resume_trainer(cfg: &RunConfig, dir: &Path, opts: &TrainOptions) -> Result<Trainer> {
    let name = |p: &Path| {
        p.file_name()
            .unwrap_or_default()
            .to_string_lossy()
            .into_owned()
    };
    let mut skipped: Vec<(String, String)> = Vec::new();
    for ckpt in candidates(dir, opts.resume_from.as_deref())? {
        let env = make_vec_env(&cfg.env, cfg.ppo.num_envs, cfg, cfg.ppo.parallel_envs)?;
        match Trainer::resume(train_config(cfg), env, &ckpt) {
            Ok((mut trainer, exact)) => {
                add_mean_action_env(&mut trainer, cfg)?;
                for (bad, why) in &skipped {
                    eprintln!(
                        "warning: checkpoint {bad} cannot be loaded ({why}); resuming from {} \
                         instead",
                        name(&ckpt)
                    );
                }
                for aside in set_aside_newer(dir, &ckpt)? {
                    eprintln!("note: newer checkpoint moved to {}", aside.display());
                }
                if !exact && !opts.quiet {
                    eprintln!(
                        "note: {} cannot save its state; resumed with freshly reset envs",
                        cfg.env
                    );
                }
                return Ok(trainer);
            }
            Err(e) if opts.resume_from.is_some() => {
                return Err(anyhow!("cannot resume from {}: {e}", ckpt.display()))
            }
            Err(e) => skipped.push((name(&ckpt), e.to_string())),
        }
    }
    let reasons: Vec<String> = skipped
        .iter()
        .map(|(n, why)| format!("{n}: {why}"))
        .collect();
    Err(anyhow!(
        "{}: no checkpoint can be loaded ({})",
        dir.display(),
        reasons.join("; ")
    ))
}

/// The one progress-bar style of the project: a run's bar, and the CLI's bar over all the
/// stages of an experiment.
pub fn progress_style() -> ProgressStyle {
    ProgressStyle::with_template(
        "{prefix} [{bar:30}] {human_pos}/{human_len} steps  {per_sec}  ETA {eta}  {msg}",
    )
    .expect("valid template")
    .progress_chars("=> ")
}

fn progress_bar(cfg: &RunConfig, trainer: &Trainer, opts: &TrainOptions) -> ProgressBar {
    if opts.quiet {
        return ProgressBar::hidden();
    }
    let mut bar = ProgressBar::new(trainer.total_updates() * trainer.steps_per_update());
    if let Some((multi, _)) = &opts.multi {
        bar = multi.add(bar);
    }
    bar.set_style(progress_style());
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

/// Do `a` and `b` describe the same training, whatever their `[eval]` sections say and, for
/// PPO, whatever their `[lppo]` sections say (PPO does not read them, see [`train_config`]: a
/// key added to LPPO must not make every finished PPO run train again)?
pub fn same_training(a: &RunConfig, b: &RunConfig) -> bool {
    let strip = |c: &RunConfig| RunConfig {
        eval: Default::default(),
        lppo: match c.algo {
            Algo::Ppo => Default::default(),
            Algo::Lppo => c.lppo.clone(),
        },
        ..c.clone()
    };
    config_hash(&strip(a)) == config_hash(&strip(b))
}

/// A finished run evaluated again with `cfg`'s `[eval]` settings (`cfg` must describe the
/// same training, see [`same_training`]): the final policy is evaluated, and `summary.json`,
/// then `config.toml`, are rewritten atomically (interrupted in between, the directory still
/// reads as "evaluated the old way" and a second call redoes it). Training is not touched.
pub fn reevaluate(run_dir: &Path, cfg: &RunConfig) -> Result<Summary> {
    let _lock = RunLock::acquire(run_dir)?;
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
