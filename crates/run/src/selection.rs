//! Best-policy selection: the policy a run reports is chosen from candidates evaluated during
//! training (`[selection]`, off by default).
//!
//! PPO's policy does not settle: on the driving task its crash rate drifts between updates by
//! more than the differences the experiment is about (training-episode crash-free per tenth of
//! training swings 0.85–0.997, and the final policy's rate is whichever phase the run ended
//! in; docs/drive-learning.md). The standard remedy (Stable-Baselines3's `EvalCallback` and
//! its `best_model`) is to evaluate the policy every few updates on separate episodes and keep
//! the best. Here every `every` updates from `start` (a fraction of training) on, and once more
//! after the last update, the current policy runs `episodes` episodes on the raw env with
//! their own seeds (never the final evaluation's) — the evaluation env, or with
//! `training_env` the env as trained (a randomised car, so the kept candidate is the one
//! that holds across cars); it is saved with its mean return per objective as a
//! *candidate* in `selection/update-<n>/`. After training the candidate with
//! the highest score — the mean return under the reward the run learns: the scalarisation's
//! weights, LPPO's final weights, or the single objective — becomes `policy/`; the last
//! update's policy is kept in `policy-last/`. Candidates are files, so a resumed run chooses
//! among all of them (a fresh run moves any it finds aside, as `selection.stale-<k>/`), and
//! the final evaluation, on its own seeds, measures the chosen policy without the selection's
//! optimism.

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use se_env::VecEnv;
use se_lexrl::checkpoint::{load_policy, save_policy};
use se_lexrl::eval::{evaluate, EvalSummary};
use se_lexrl::{Policy, Trainer};
use se_runlog::write_json_atomic;
use serde::{Deserialize, Serialize};

use crate::config::{Algo, RunConfig};
use crate::registry::{make_eval_vec_env, make_raw_vec_env};

/// The directory of a run that holds its candidates.
pub const CANDIDATES_DIR: &str = "selection";

/// Where runs written before the `[selection]` rename kept their candidates.
pub const LEGACY_CANDIDATES_DIR: &str = "validation";

/// `selection/update-<n>/returns.json`: what one candidate did.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct Candidate {
    pub update: u64,
    pub env_steps: u64,
    pub episodes: usize,
    /// Mean return per objective of the raw env.
    pub returns: BTreeMap<String, f64>,
}

/// Which candidate a run reports (`summary.json`'s `selected`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
pub struct Selection {
    pub update: u64,
    pub env_steps: u64,
    /// Its selection score (mean return under the scoring weights).
    pub score: f64,
    /// The weights the score used, per objective.
    pub weights: BTreeMap<String, f64>,
    /// How many candidates there were.
    pub candidates: usize,
    /// The last update's candidate score, for comparison.
    pub last_score: f64,
}

/// Runs the selection evaluations of one training run.
pub struct Selector {
    cfg: RunConfig,
    dir: PathBuf,
    env: Box<dyn VecEnv>,
    first: u64,
}

impl Selector {
    /// `None` when selection is off.
    pub fn new(cfg: &RunConfig, run_dir: &Path, trainer: &Trainer) -> Result<Option<Self>> {
        let v = &cfg.selection;
        if v.is_off() {
            return Ok(None);
        }
        let env = if v.training_env {
            make_raw_vec_env(&cfg.env, v.num_envs, cfg, true)?
        } else {
            make_eval_vec_env(&cfg.env, v.num_envs, cfg)?
        };
        let first = (v.start * trainer.total_updates() as f64).ceil() as u64;
        Ok(Some(Selector {
            cfg: cfg.clone(),
            dir: run_dir.join(CANDIDATES_DIR),
            env,
            first,
        }))
    }

    /// The raw env's objectives (what candidates record returns of).
    pub fn objectives(&self) -> &[String] {
        &self.env.spec().objectives
    }

    /// Evaluates and saves the trainer's policy as a candidate if this update is one to (or `last`).
    pub fn after_update(&mut self, trainer: &Trainer, last: bool) -> Result<()> {
        let n = trainer.updates();
        let due = n >= self.first && (n - self.first).is_multiple_of(self.cfg.selection.every);
        if !(due || last) {
            return Ok(());
        }
        let v = &self.cfg.selection;
        let outcome = evaluate(
            trainer.policy(),
            self.env.as_mut(),
            v.episodes,
            v.deterministic,
            self.cfg.seed.wrapping_add(v.seed_offset),
            0,
        )?;
        let summary = EvalSummary::new(self.env.spec(), &outcome.episodes, v.deterministic);
        let returns = summary
            .returns
            .into_iter()
            .map(|(name, stat)| (name, stat.mean.unwrap_or(f64::NAN)))
            .collect();
        let candidate = Candidate {
            update: n,
            env_steps: trainer.env_steps(),
            episodes: outcome.episodes.len(),
            returns,
        };
        let dir = self.dir.join(format!("update-{n:06}"));
        save_policy(trainer.policy(), &dir)?;
        write_json_atomic(&dir.join("returns.json"), &candidate)?;
        Ok(())
    }
}

/// Every candidate saved in `run_dir/selection/`, by update.
pub fn candidates(run_dir: &Path) -> Result<Vec<(PathBuf, Candidate)>> {
    let dir = run_dir.join(CANDIDATES_DIR);
    let mut found = Vec::new();
    let entries =
        std::fs::read_dir(&dir).with_context(|| format!("cannot read {}", dir.display()))?;
    for entry in entries {
        let path = entry?.path();
        let file = path.join("returns.json");
        if !file.exists() {
            continue; // not a candidate (or one whose write was cut short)
        }
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let c: Candidate = serde_json::from_str(&text)
            .with_context(|| format!("{} is not a selection record", file.display()))?;
        found.push((path, c));
    }
    found.sort_by_key(|(_, c)| c.update);
    Ok(found)
}

/// The weights selection scores with, in the order of `objectives` (the raw env's, on which
/// candidates are evaluated; a scalarised run's trainer sees one objective): the run's
/// scalarisation, LPPO's final weights, or 1 for a single-objective run.
pub fn scoring_weights(
    cfg: &RunConfig,
    trainer: &Trainer,
    objectives: &[String],
) -> Result<Vec<f64>> {
    if !cfg.weights.is_empty() {
        let w = cfg
            .weights
            .for_objectives(objectives)
            .map_err(|e| anyhow!("{e}"))?;
        return Ok(w.into_iter().map(f64::from).collect());
    }
    if cfg.algo == Algo::Lppo {
        return trainer
            .weights()
            .ok_or_else(|| anyhow!("LPPO run without final weights"));
    }
    if objectives.len() == 1 {
        return Ok(vec![1.0]);
    }
    bail!(
        "selection: a PPO run on the {}-objective env {} has no single reward to score \
         candidates with; set `weights` or turn selection off (`selection.every = 0`)",
        objectives.len(),
        cfg.env
    )
}

/// Chooses the best candidate under `weights` (objective names as the raw env has them, in
/// `objectives` order); ties go to the later update. Returns its policy and the record.
pub fn choose(
    run_dir: &Path,
    objectives: &[String],
    weights: &[f64],
) -> Result<(Policy, Selection)> {
    let all = candidates(run_dir)?;
    let score = |c: &Candidate| -> Result<f64> {
        objectives
            .iter()
            .zip(weights)
            .map(|(name, w)| {
                c.returns.get(name).map(|r| w * r).ok_or_else(|| {
                    anyhow!("selection record of update {} lacks `{name}`", c.update)
                })
            })
            .sum()
    };
    let mut best: Option<(usize, f64)> = None;
    for (i, (_, c)) in all.iter().enumerate() {
        let s = score(c)?;
        if !s.is_finite() {
            bail!("selection score of update {} is {s}", c.update);
        }
        if best.is_none_or(|(_, b)| s >= b) {
            best = Some((i, s));
        }
    }
    let (i, s) = best.ok_or_else(|| anyhow!("{}: no selection candidates", run_dir.display()))?;
    let (dir, c) = &all[i];
    let policy = load_policy(dir)?;
    let last = &all[all.len() - 1].1;
    Ok((
        policy,
        Selection {
            update: c.update,
            env_steps: c.env_steps,
            score: s,
            weights: objectives
                .iter()
                .cloned()
                .zip(weights.iter().copied())
                .collect(),
            candidates: all.len(),
            last_score: score(last)?,
        },
    ))
}
