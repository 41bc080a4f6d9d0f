//! The run configuration: every section of a run's TOML document, as types.
//!
//! A [`RunConfig`] is what a run directory's `config.toml` holds; [`crate::layers`] resolves
//! one from defaults, the env's preset, a file, `--set` and flags. This module knows the
//! sections and the checks on their values that the types cannot express, the bound on every
//! count among them (the memory a whole run needs is [`crate::limits`]'s, it needs the env).

use anyhow::{anyhow, bail, Result};
use se_lexrl::{LppoConfig, PpoConfig};
use serde::{Deserialize, Serialize};
use toml::Table;

use crate::weights::Weights;

/// Which algorithm trains.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Algo {
    Ppo,
    Lppo,
}

impl Algo {
    pub fn name(self) -> &'static str {
        match self {
            Algo::Ppo => "ppo",
            Algo::Lppo => "lppo",
        }
    }
}

/// Evaluation settings (`[eval]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EvalConfig {
    pub episodes: usize,
    /// Evaluate the mean action instead of sampling (docs/design.md §5).
    pub deterministic: bool,
    /// Evaluation envs are seeded with `seed + seed_offset`, away from training seeds.
    pub seed_offset: u64,
    /// Parallel evaluation envs.
    pub num_envs: usize,
}

impl Default for EvalConfig {
    fn default() -> Self {
        EvalConfig {
            episodes: 10,
            deterministic: false,
            seed_offset: 1_000_000,
            num_envs: 10,
        }
    }
}

/// Logging and checkpoint settings (`[run]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct RunSettings {
    /// Updates between checkpoints (a checkpoint is also written at the end and on Ctrl-C).
    pub checkpoint_every: u64,
    pub tensorboard: bool,
    /// Root of the run directories.
    pub out: String,
}

impl Default for RunSettings {
    fn default() -> Self {
        RunSettings {
            checkpoint_every: 50,
            tensorboard: true,
            out: "runs".into(),
        }
    }
}

/// The whole configuration of a training run.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RunConfig {
    pub algo: Algo,
    pub env: String,
    pub seed: u64,
    /// Total env steps.
    pub steps: u64,
    /// Worker threads for envs and matrix products (0 = all cores).
    pub threads: usize,
    /// Scalarise the env with these weights (`safety=5.7,task=1`); empty = not scalarised.
    #[serde(default)]
    pub weights: Weights,
    /// Allow negative `weights` (a reward that pays for what an objective penalises); off, a
    /// negative weight is an error. Left out of `config.toml` while off.
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    pub allow_negative_weights: bool,
    /// Rename the env's objectives (`["safety", "task"]`); empty = the env's names.
    #[serde(default)]
    pub objectives: Vec<String>,
    /// Warm-up of the higher priorities, PPO's weights or LPPO's coefficients (off by default).
    #[serde(default)]
    pub warmup: Warmup,
    pub ppo: PpoConfig,
    pub lppo: LppoConfig,
    pub eval: EvalConfig,
    /// Best-policy selection: candidates evaluated during training, the best reported (off by
    /// default; left out of `config.toml` while off, so older runs keep their config hash).
    #[serde(default, skip_serializing_if = "SelectionConfig::is_off")]
    pub selection: SelectionConfig,
    pub run: RunSettings,
    /// Env-family settings (`[env_config]`), checked by the env that reads them.
    #[serde(default)]
    pub env_config: Table,
}

impl Default for RunConfig {
    fn default() -> Self {
        RunConfig {
            algo: Algo::Ppo,
            env: "pendulum".into(),
            seed: 0,
            steps: 200_000,
            threads: 0,
            weights: Weights::default(),
            allow_negative_weights: false,
            warmup: Warmup::default(),
            objectives: Vec::new(),
            ppo: PpoConfig::default(),
            lppo: LppoConfig::default(),
            eval: EvalConfig::default(),
            selection: SelectionConfig::default(),
            run: RunSettings::default(),
            env_config: Table::new(),
        }
    }
}

/// The warm-up of the higher priorities (`[warmup]`), in fractions of `steps`: the reward the
/// policy learns counts every objective but the lowest-priority one at 0 for the first `hold`,
/// then at a share growing linearly to full over `ramp`. PPO warms up the scalarisation's
/// weights (without `weights` there is nothing to warm up); LPPO its coefficients (the
/// multipliers and the weights it reports are not scaled). A policy first competent at the task
/// keeps that competence while the higher priorities take over.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct Warmup {
    pub hold: f64,
    pub ramp: f64,
}

/// The `[selection]` config section: best-policy selection (see [`crate::selection`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct SelectionConfig {
    /// Updates between selection evaluations; 0 = off (the run reports its last policy).
    pub every: u64,
    /// Fraction of training before the first selection evaluation (e.g. the end of a weight warm-up,
    /// before which the policy learns a different reward).
    pub start: f64,
    /// Episodes per selection evaluation.
    pub episodes: usize,
    /// Evaluate the mean action instead of sampling.
    pub deterministic: bool,
    /// Selection envs are seeded with `seed + seed_offset` (away from training seeds and from
    /// the final evaluation's `eval.seed_offset`).
    pub seed_offset: u64,
    /// Parallel selection envs.
    pub num_envs: usize,
    /// Score candidates on the env as it is trained, its training-only settings kept (the
    /// driving simulator's randomised car and exploring starts), instead of on the evaluation
    /// env: a run whose policy must hold on other dynamics then keeps the candidate that holds
    /// across the cars it trained on, not the one that suits the fitted car best. Written
    /// only when on, so the config hash of runs without it stays what it was.
    #[serde(skip_serializing_if = "std::ops::Not::not")]
    pub training_env: bool,
}

impl Default for SelectionConfig {
    fn default() -> Self {
        SelectionConfig {
            every: 0,
            start: 0.0,
            episodes: 50,
            deterministic: false,
            seed_offset: 2_000_000,
            num_envs: 10,
            training_env: false,
        }
    }
}

impl SelectionConfig {
    pub fn is_off(&self) -> bool {
        self.every == 0
    }

    /// Checks the values the types cannot.
    pub fn check(&self) -> Result<()> {
        if self.is_off() {
            return Ok(());
        }
        if !(0.0..=1.0).contains(&self.start) {
            bail!(
                "config: selection.start = {} must be a fraction of training in [0, 1]",
                self.start
            );
        }
        if self.episodes == 0 || self.num_envs == 0 {
            bail!("config: selection.episodes and selection.num_envs must be at least 1");
        }
        Ok(())
    }
}

/// Checks values the types cannot: every count within its bound ([`check_bounds`]), and no
/// nonsense (a minibatch larger than the batch, nothing to clip to, weights that reward
/// nothing, an evaluation of no episodes).
pub fn check(cfg: &RunConfig) -> Result<()> {
    if cfg.steps == 0 {
        bail!("config: steps must be at least 1");
    }
    cfg.ppo.validate().map_err(|e| anyhow!("config: {e}"))?;
    check_bounds(cfg)?;
    let p = &cfg.ppo;
    if p.clip_range <= 0.0 {
        bail!(
            "config: ppo.clip_range = {} must be > 0 (the policy ratio is clipped to 1 ± clip_range)",
            p.clip_range
        );
    }
    if p.normalize_obs && p.obs_clip <= 0.0 {
        bail!(
            "config: ppo.obs_clip = {} must be > 0 (normalised observations are clipped to ± obs_clip)",
            p.obs_clip
        );
    }
    if !(-20.0..=5.0).contains(&p.log_std_init) {
        bail!(
            "config: ppo.log_std_init = {} must be in [-20, 5] (an initial action noise between 2e-9 and 148)",
            p.log_std_init
        );
    }
    check_weights(cfg)?;
    if cfg.eval.episodes == 0 {
        bail!("config: eval.episodes must be at least 1");
    }
    if cfg.eval.num_envs == 0 {
        bail!("config: eval.num_envs must be at least 1");
    }
    if cfg.run.checkpoint_every == 0 {
        bail!("config: run.checkpoint_every must be at least 1");
    }
    cfg.selection.check()?;
    let w = &cfg.warmup;
    for (key, v) in [("warmup.hold", w.hold), ("warmup.ramp", w.ramp)] {
        if !(0.0..=1.0).contains(&v) {
            bail!("config: {key} = {v} must be a fraction of training in [0, 1]");
        }
    }
    if w.hold + w.ramp > 1.0 {
        bail!(
            "config: warmup.hold + warmup.ramp = {} leaves no training at the full reward (must be ≤ 1)",
            w.hold + w.ramp
        );
    }
    Ok(())
}

/// The largest value each count of a config may take.
///
/// The bounds are far above any sensible run (the paper's uses 16 envs, 1 100-step episodes,
/// 64-wide layers); they exist so that a typo (`num_envs = 1000000000`, `hidden = [100000,
/// 100000]`, `--threads 100000`) is a one-line error naming the key, the value and the limit
/// instead of an abort or a machine that swaps for minutes.
pub const MAX_THREADS: usize = 1024;
pub const MAX_NUM_ENVS: usize = 16_384;
pub const MAX_N_STEPS: usize = 1 << 20;
/// Env steps of one run (10¹², a million seconds at a million steps per second).
pub const MAX_STEPS: u64 = 1_000_000_000_000;
pub const MAX_EPOCHS: usize = 10_000;
pub const MAX_LAYER_WIDTH: usize = 16_384;
pub const MAX_LAYERS: usize = 64;
pub const MAX_EPISODES: usize = 1_000_000;
pub const MAX_NOISE_REPEAT: usize = 1_000_000;
pub const MAX_LPPO_BUFFER: usize = 1_000_000;

/// Checks every count of `cfg` against its bound (no env needed).
fn check_bounds(cfg: &RunConfig) -> Result<()> {
    let p = &cfg.ppo;
    // `(key, value, limit)`, counts of every integer type as u64.
    let count = |key: &'static str, value: usize, limit: usize| (key, value as u64, limit as u64);
    let counts: [(&str, u64, u64); 13] = [
        count("threads", cfg.threads, MAX_THREADS),
        ("steps", cfg.steps, MAX_STEPS),
        count("ppo.num_envs", p.num_envs, MAX_NUM_ENVS),
        count("ppo.n_steps", p.n_steps, MAX_N_STEPS),
        count("ppo.epochs", p.epochs, MAX_EPOCHS),
        count("ppo.noise_repeat", p.noise_repeat, MAX_NOISE_REPEAT),
        count("ppo.hidden (layers)", p.hidden.len(), MAX_LAYERS),
        count("eval.episodes", cfg.eval.episodes, MAX_EPISODES),
        count("eval.num_envs", cfg.eval.num_envs, MAX_NUM_ENVS),
        count("selection.episodes", cfg.selection.episodes, MAX_EPISODES),
        count("selection.num_envs", cfg.selection.num_envs, MAX_NUM_ENVS),
        count("lppo.buffer_size", cfg.lppo.buffer_size, MAX_LPPO_BUFFER),
        (
            "ppo.minibatch_size",
            p.minibatch_size as u64,
            (p.num_envs as u64).saturating_mul(p.n_steps as u64),
        ),
    ];
    for (key, value, limit) in counts {
        if value > limit {
            let what = if key == "ppo.minibatch_size" {
                format!("the batch, ppo.num_envs × ppo.n_steps = {limit}")
            } else {
                format!("the limit {limit}")
            };
            bail!("config: {key} = {value} is above {what}");
        }
    }
    for &width in &p.hidden {
        if width > MAX_LAYER_WIDTH {
            bail!("config: ppo.hidden has a layer of {width} units, above the limit {MAX_LAYER_WIDTH}");
        }
    }
    Ok(())
}

/// Weights are PPO's: LPPO learns its own; they must weigh something, and negative ones need
/// `allow_negative_weights`.
fn check_weights(cfg: &RunConfig) -> Result<()> {
    if cfg.weights.is_empty() {
        return Ok(());
    }
    if cfg.algo == Algo::Lppo {
        bail!(
            "config: weights `{}` scalarise the env for PPO; LPPO learns its weights from the \
             objectives' order — drop weights, or train with algo = \"ppo\"",
            cfg.weights
        );
    }
    let entries = cfg.weights.entries();
    if let Some((name, w)) = entries.iter().find(|(_, w)| *w < 0.0) {
        if !cfg.allow_negative_weights {
            bail!(
                "config: weights: {name} = {w} is negative (a reward for what `{name}` penalises); \
                 set allow_negative_weights = true if that is meant"
            );
        }
    }
    if entries.iter().all(|(_, w)| *w == 0.0) {
        bail!(
            "config: weights `{}` are all 0: the reward would be 0 everywhere",
            cfg.weights
        );
    }
    Ok(())
}

/// The resolved config as TOML (what `config.toml` holds).
pub fn to_toml(cfg: &RunConfig) -> String {
    toml::to_string_pretty(cfg).expect("a resolved config serialises")
}

/// A short stable hash of the resolved config (FNV-1a over its TOML), for stage reuse.
pub fn config_hash(cfg: &RunConfig) -> String {
    text_hash(&to_toml(cfg))
}

/// [`config_hash`] of a config's TOML text as it is (a `config.toml` file's).
pub fn text_hash(text: &str) -> String {
    format!("{:016x}", fnv1a(FNV_OFFSET, text.as_bytes()))
}

/// A short stable hash of several byte strings (FNV-1a, each part followed by a separator byte
/// so that moving bytes between parts changes it), e.g. a stage key from settings and files.
pub fn parts_hash(parts: &[&[u8]]) -> String {
    let h = parts
        .iter()
        .fold(FNV_OFFSET, |h, part| fnv1a(fnv1a(h, part), &[0xff]));
    format!("{h:016x}")
}

const FNV_OFFSET: u64 = 0xcbf2_9ce4_8422_2325;

/// FNV-1a: `h` continued over `bytes`.
fn fnv1a(h: u64, bytes: &[u8]) -> u64 {
    bytes
        .iter()
        .fold(h, |h, &b| (h ^ b as u64).wrapping_mul(0x0100_0000_01b3))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn bounds_name_the_key_the_value_and_the_limit() {
        let mut cfg = RunConfig::default();
        cfg.ppo.num_envs = 1_000_000_000;
        let err = check_bounds(&cfg).unwrap_err().to_string();
        assert_eq!(
            err,
            "config: ppo.num_envs = 1000000000 is above the limit 16384"
        );
        let mut cfg = RunConfig::default();
        cfg.ppo.minibatch_size = cfg.ppo.num_envs * cfg.ppo.n_steps + 1;
        let err = check_bounds(&cfg).unwrap_err().to_string();
        assert!(err.contains("above the batch"), "{err}");
        let mut cfg = RunConfig::default();
        cfg.ppo.hidden = vec![100_000, 100_000];
        let err = check_bounds(&cfg).unwrap_err().to_string();
        assert!(
            err.contains("100000 units") && err.contains("16384"),
            "{err}"
        );
    }

    #[test]
    fn the_hashes_are_fnv1a() {
        // The published FNV-1a 64-bit test vectors.
        assert_eq!(text_hash(""), "cbf29ce484222325");
        assert_eq!(text_hash("a"), "af63dc4c8601ec8c");
        assert_eq!(text_hash("foobar"), "85944171f73967e8");
        // Parts are separated: moving a byte from one part to the next changes the hash.
        assert_ne!(parts_hash(&[b"ab", b"c"]), parts_hash(&[b"a", b"bc"]));
    }

    #[test]
    fn selection_on_the_training_env_is_written_only_when_on() {
        // Runs from before the key keep their config hash (and an embed its finished stages).
        let mut cfg = RunConfig {
            selection: SelectionConfig {
                every: 4,
                ..SelectionConfig::default()
            },
            ..RunConfig::default()
        };
        assert!(!to_toml(&cfg).contains("training_env"));
        cfg.selection.training_env = true;
        let text = to_toml(&cfg);
        assert!(text.contains("training_env = true"), "{text}");
        let back: RunConfig = toml::from_str(&text).unwrap();
        assert!(back.selection.training_env);
    }
}
