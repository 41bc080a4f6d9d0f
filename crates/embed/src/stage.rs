//! One stage run (a training of one seed) with reuse: a stage whose directory already holds a
//! finished run of the *same resolved config* is reused; one whose config differs only in
//! `[eval]` keeps its training and is evaluated again; one that was interrupted is resumed;
//! one whose config changed otherwise is moved aside (never deleted) and recomputed.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Context, Result};
use se_run::config::{config_hash, text_hash};
use se_run::layers::load_resolved;
use se_run::train::{reevaluate, same_training};
use se_run::{train, RunConfig, Summary, TrainOptions, TrainOutcome};
use se_runlog::move_aside;

use crate::model::StageCost;

/// The directory of the training stage `stage` for `seed` in the experiment directory `dir`:
/// `DIR/<stage>/seed-<s>`.
pub fn stage_dir(dir: &Path, stage: &str, seed: u64) -> PathBuf {
    dir.join(stage).join(format!("seed-{seed}"))
}

/// A finished stage.
pub struct StageRun {
    pub dir: PathBuf,
    pub summary: Summary,
    /// Found finished on disk with the same training config (its evaluation may have been
    /// redone for new `[eval]` settings).
    pub reused: bool,
    /// Its evaluation was run again because only `[eval]` changed.
    pub reevaluated: bool,
}

impl StageRun {
    /// What the stage cost: its training (`purpose`) and the evaluation folded into it
    /// (`eval_purpose`), as the report's `cost` section counts them.
    pub fn costs(&self, name: &str, purpose: &str, eval_purpose: &str) -> [StageCost; 2] {
        let s = &self.summary;
        let eval_steps =
            (s.eval.episodes as f64 * s.eval.length.mean.unwrap_or(0.0)).round() as u64;
        [
            StageCost {
                name: name.to_string(),
                seed: Some(s.seed),
                env_steps: s.env_steps,
                wall_s: s.wall_s,
                purpose: purpose.to_string(),
                reused: self.reused,
                env: s.env.clone(),
            },
            StageCost {
                name: format!("eval-{name}"),
                seed: Some(s.seed),
                env_steps: eval_steps,
                wall_s: s.eval_wall_s,
                purpose: eval_purpose.to_string(),
                reused: self.reused && !self.reevaluated,
                env: s.env.clone(),
            },
        ]
    }
}

/// The error a stage returns when Ctrl-C stopped it (after its checkpoint was written).
#[derive(Debug)]
pub struct Interrupted;

impl std::fmt::Display for Interrupted {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "interrupted")
    }
}

impl std::error::Error for Interrupted {}

/// Runs (or reuses, or resumes) the training `cfg` in `dir`, labelled `label` in its messages.
/// `opts` says how it reports (`quiet`, its progress bars, the pipeline's overall bar), its
/// Ctrl-C flag and, with `init_from`, where a fresh training's networks start (a fine-tune:
/// the caller keys the stage on the policy it starts from, which the config does not name,
/// see `crate::transfer`); the stage itself sets where it runs and whether it resumes.
pub fn run_stage(
    dir: &Path,
    cfg: &RunConfig,
    label: &str,
    opts: &TrainOptions,
) -> Result<StageRun> {
    let hash = config_hash(cfg);
    let stored = load_resolved(&dir.join("config.toml")).ok();
    // The hash of `config.toml` as written: a run directory of an older version (old
    // spellings, read as the new ones) records this one in its summary.
    let stored_text_hash = std::fs::read_to_string(dir.join("config.toml"))
        .map(|t| text_hash(&t))
        .ok();
    let same_config = stored.as_ref().is_some_and(|c| config_hash(c) == hash);
    let reused = |summary: Summary, reevaluated: bool| {
        if let Some(overall) = &opts.overall {
            overall.inc(summary.env_steps);
        }
        StageRun {
            dir: dir.to_path_buf(),
            summary,
            reused: true,
            reevaluated,
        }
    };
    let summary = std::fs::read_to_string(dir.join("summary.json"))
        .ok()
        .and_then(|text| serde_json::from_str::<Summary>(&text).ok());
    // Reused only when the summary is of this very config (it records the hash it was made
    // with): a re-evaluation cut short between its two writes leaves them disagreeing.
    let of_this_config =
        |s: &Summary| s.config_hash == hash || Some(&s.config_hash) == stored_text_hash.as_ref();
    if let Some(summary) = summary.clone().filter(|s| same_config && of_this_config(s)) {
        return Ok(reused(summary, false));
    }
    // Only `[eval]` changed (`--deterministic`, `--episodes`) on a finished stage: evaluate
    // its policy again instead of training it again.
    let finished = summary.is_some() && dir.join("policy").exists();
    if finished && stored.as_ref().is_some_and(|c| same_training(c, cfg)) {
        let summary = reevaluate(dir, cfg).with_context(|| format!("stage {label}"))?;
        return Ok(reused(summary, true));
    }
    if !same_config && dir.exists() {
        let stale =
            move_aside(dir).with_context(|| format!("cannot move {} aside", dir.display()))?;
        eprintln!(
            "{label}: config changed; previous run kept as {}",
            stale.display()
        );
    }
    let resume = same_config && dir.join("checkpoints").join("latest").exists();
    let opts = TrainOptions {
        resume: resume.then(|| dir.to_path_buf()),
        resume_from: None,
        run_dir: Some(dir.to_path_buf()),
        init_from: if resume { None } else { opts.init_from.clone() },
        ..opts.clone()
    };
    match train(cfg, &opts).with_context(|| format!("stage {label}"))? {
        TrainOutcome::Finished { run_dir, summary } => Ok(StageRun {
            dir: run_dir,
            summary: *summary,
            reused: false,
            reevaluated: false,
        }),
        TrainOutcome::Interrupted { .. } => Err(anyhow!(Interrupted)),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small LPPO run on a toy, quiet, in its own temporary directory.
    fn toy_stage(name: &str) -> (PathBuf, RunConfig) {
        let root = std::env::temp_dir().join(format!("se-stage-{name}-{}", std::process::id()));
        std::fs::remove_dir_all(&root).ok();
        let mut cfg = RunConfig {
            algo: se_run::Algo::Lppo,
            env: "lex-grid".into(),
            steps: 2 * 8 * 64,
            threads: 1,
            ..RunConfig::default()
        };
        cfg.ppo.n_steps = 64;
        cfg.ppo.minibatch_size = 128;
        cfg.eval.episodes = 4;
        cfg.run.tensorboard = false;
        (root, cfg)
    }

    #[test]
    fn a_stage_is_reused_reevaluated_or_recomputed_by_what_changed() {
        let (root, cfg) = toy_stage("reuse");
        let dir = root.join("lppo").join("seed-0");
        let opts = TrainOptions {
            quiet: true,
            ..TrainOptions::default()
        };
        let first = run_stage(&dir, &cfg, "toy", &opts).unwrap();
        assert!(!first.reused);
        let progress = std::fs::read(dir.join("progress.csv")).unwrap();

        // Same config: nothing runs.
        let again = run_stage(&dir, &cfg, "toy", &opts).unwrap();
        assert!(again.reused && !again.reevaluated);
        assert_eq!(again.summary.eval, first.summary.eval);

        // Only [eval] changed: the same training, evaluated again with the new settings.
        let mut det = cfg.clone();
        det.eval.deterministic = true;
        det.eval.episodes = 6;
        let re = run_stage(&dir, &det, "toy", &opts).unwrap();
        assert!(re.reused && re.reevaluated);
        assert!(re.summary.eval.deterministic);
        assert_eq!(re.summary.eval.episodes, 6);
        assert_eq!(re.summary.env_steps, first.summary.env_steps);
        assert_eq!(std::fs::read(dir.join("progress.csv")).unwrap(), progress);
        assert!(!dir.with_file_name("seed-0.stale-1").exists());
        // …and the directory now records the new settings: a second call just reuses it.
        let stored: se_run::Summary =
            serde_json::from_str(&std::fs::read_to_string(dir.join("summary.json")).unwrap())
                .unwrap();
        assert_eq!(stored.eval.episodes, 6);
        let reused = run_stage(&dir, &det, "toy", &opts).unwrap();
        assert!(reused.reused && !reused.reevaluated);
        // A summary that disagrees with config.toml (a re-evaluation cut short between its
        // two writes) is evaluated again, not trusted.
        se_runlog::write_text_atomic(&dir.join("config.toml"), &se_run::config::to_toml(&cfg))
            .unwrap();
        let back = run_stage(&dir, &cfg, "toy", &opts).unwrap();
        assert!(back.reevaluated && !back.summary.eval.deterministic);
        assert_eq!(back.summary.eval, first.summary.eval);

        // A training setting changed: the old run is moved aside and the stage recomputed.
        let mut longer = det.clone();
        longer.steps *= 2;
        let fresh = run_stage(&dir, &longer, "toy", &opts).unwrap();
        assert!(!fresh.reused);
        assert!(dir
            .with_file_name("seed-0.stale-1")
            .join("summary.json")
            .exists());
        assert!(fresh.summary.env_steps > first.summary.env_steps);
        std::fs::remove_dir_all(&root).ok();
    }

    /// PPO does not read `[lppo]`: a finished PPO stage whose config differs from the new one
    /// only there (a key added to LPPO since) is evaluated again, not trained again; an LPPO
    /// stage with the same change is recomputed.
    #[test]
    fn a_ppo_stage_is_not_trained_again_for_a_change_in_lppo_keys() {
        let (root, mut cfg) = toy_stage("ppo-lppo-keys");
        let opts = TrainOptions {
            quiet: true,
            ..TrainOptions::default()
        };
        cfg.algo = se_run::Algo::Ppo;
        cfg.weights = se_run::Weights::parse("safety=2,task=1").unwrap();
        let dir = root.join("scalarised").join("seed-0");
        let first = run_stage(&dir, &cfg, "toy", &opts).unwrap();
        let progress = std::fs::read(dir.join("progress.csv")).unwrap();
        let mut changed = cfg.clone();
        changed.lppo.hold_frac += 0.05;
        let re = run_stage(&dir, &changed, "toy", &opts).unwrap();
        assert!(re.reused && re.reevaluated);
        assert_eq!(re.summary.eval, first.summary.eval);
        assert_eq!(std::fs::read(dir.join("progress.csv")).unwrap(), progress);
        assert!(!dir.with_file_name("seed-0.stale-1").exists());

        let (mut lppo, dir) = (cfg.clone(), root.join("lppo").join("seed-0"));
        lppo.algo = se_run::Algo::Lppo;
        lppo.weights = se_run::Weights::default();
        run_stage(&dir, &lppo, "toy", &opts).unwrap();
        lppo.lppo.hold_frac += 0.05;
        assert!(!run_stage(&dir, &lppo, "toy", &opts).unwrap().reused);
        assert!(dir.with_file_name("seed-0.stale-1").exists());
        std::fs::remove_dir_all(&root).ok();
    }

    #[test]
    fn a_stage_written_with_the_old_spellings_is_reused_as_it_is() {
        let (root, mut cfg) = toy_stage("legacy");
        cfg.warmup.hold = 0.25;
        cfg.selection.every = 1;
        cfg.selection.episodes = 2;
        let dir = root.join("lppo").join("seed-0");
        let opts = TrainOptions {
            quiet: true,
            ..TrainOptions::default()
        };
        let first = run_stage(&dir, &cfg, "toy", &opts).unwrap();
        // What the previous version wrote for this config: `[validation]`, LPPO's warm-up in
        // `[lppo]`, an unused `[weight_warmup]`, candidates in `validation/`, and the hash of
        // that text in the summary.
        let new_text = se_run::config::to_toml(&cfg);
        let old_text = new_text
            .replace("[selection]", "[validation]")
            .replace(
                "[warmup]\nhold = 0.25\nramp = 0.0\n",
                "[weight_warmup]\nhold = 0.0\nramp = 0.0\n",
            )
            .replace(
                "[lppo]\n",
                "[lppo]\nwarmup_hold = 0.25\nwarmup_ramp = 0.0\n",
            );
        assert_ne!(old_text, new_text);
        std::fs::write(dir.join("config.toml"), &old_text).unwrap();
        let mut summary = first.summary.clone();
        summary.config_hash = text_hash(&old_text);
        se_runlog::write_json_atomic(&dir.join("summary.json"), &summary).unwrap();
        let again = run_stage(&dir, &cfg, "toy", &opts).unwrap();
        assert!(
            again.reused && !again.reevaluated,
            "reused without evaluating again"
        );
        assert_eq!(again.summary.eval, first.summary.eval);
        std::fs::remove_dir_all(&root).ok();
    }
}
