//! The experiment configuration (`configs/quick.toml`, `configs/paper.toml`, …) and the run
//! configurations it expands into, one per stage and seed.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use se_run::layers::{merge_tables, resolve_table};
use se_run::{RunConfig, Weights};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

/// Evaluation of every policy of the experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct ExperimentEval {
    /// Episodes per seed and policy (the paper: 100).
    pub episodes: usize,
    /// Mean actions instead of sampled ones (docs/design.md §5 explains the default).
    pub deterministic: bool,
}

impl Default for ExperimentEval {
    fn default() -> Self {
        ExperimentEval {
            episodes: 100,
            deterministic: false,
        }
    }
}

/// When π_s (or an AE probe) counts as equivalent to π_r on safety (docs/design.md §5).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct EquivalenceConfig {
    /// Crash-free rate may be at most this much lower than the reference's.
    pub crash_tolerance: f64,
    /// Mean per-step soft-safety reward may be at most this much lower.
    pub soft_tolerance: f64,
}

impl Default for EquivalenceConfig {
    fn default() -> Self {
        EquivalenceConfig {
            crash_tolerance: 0.02,
            soft_tolerance: 0.05,
        }
    }
}

/// Approximate Embedding's bisection (`[ae]`).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AeConfig {
    pub probes: usize,
    pub lo: f64,
    pub hi: f64,
    /// Seeds each probe trains with; empty = the experiment's seeds.
    pub seeds: Vec<u64>,
}

impl Default for AeConfig {
    fn default() -> Self {
        AeConfig {
            probes: 6,
            lo: 0.1,
            hi: 100.0,
            seeds: Vec::new(),
        }
    }
}

/// The whole experiment.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ExperimentConfig {
    pub name: String,
    /// The multi-objective env LPPO trains on (and π_s, scalarised).
    pub source: String,
    /// The unseen env π_g trains on with the same weights; none = skip that stage.
    #[serde(default)]
    pub generalisation: Option<String>,
    pub seeds: Vec<u64>,
    /// Relative safety margin on every weight but the lowest-priority one.
    #[serde(default)]
    pub margin: f64,
    /// Seeds trained side by side (0 = one per core). Each training is deterministic on its
    /// own, so this changes wall time only; stage wall times in the cost table are each
    /// run's own.
    #[serde(default)]
    pub jobs: usize,
    #[serde(default)]
    pub eval: ExperimentEval,
    #[serde(default)]
    pub equivalence: EquivalenceConfig,
    #[serde(default)]
    pub ae: AeConfig,
    /// Env settings shared by every stage (`[env_config]` of each run).
    #[serde(default)]
    pub env_config: Table,
    /// Run-config fragment for the LPPO stage (`steps`, `[ppo]`, `[lppo]`, …).
    #[serde(default)]
    pub lppo: Table,
    /// Run-config fragment for the PPO stages (π_s, π_g, AE probes).
    #[serde(default)]
    pub ppo: Table,
}

/// The presets shipped in `configs/`, built into the binary.
pub fn builtin(name: &str) -> Option<&'static str> {
    match name {
        "quick" => Some(include_str!("../../../configs/quick.toml")),
        "paper" => Some(include_str!("../../../configs/paper.toml")),
        "three" => Some(include_str!("../../../configs/three.toml")),
        _ => None,
    }
}

/// Command-line overrides of an experiment config (`--seeds`, `--episodes`, `--deterministic`).
#[derive(Clone, Debug, Default)]
pub struct Overrides {
    /// Replace the config's seeds (empty = keep them).
    pub seeds: Vec<u64>,
    pub episodes: Option<usize>,
    /// Evaluate mean actions (false = keep the config's choice).
    pub deterministic: bool,
}

impl ExperimentConfig {
    /// [`load`](Self::load) with `overrides` applied; each override is appended to the text as a
    /// comment, so the experiment directory's `experiment.toml` records it.
    pub fn load_with(
        name_or_path: &str,
        overrides: &Overrides,
    ) -> Result<(ExperimentConfig, String)> {
        let (mut cfg, mut text) = Self::load(name_or_path)?;
        if !overrides.seeds.is_empty() {
            cfg.seeds = overrides.seeds.clone();
            text.push_str(&format!("\n# --seeds {:?}\n", cfg.seeds));
        }
        if let Some(e) = overrides.episodes {
            cfg.eval.episodes = e;
            text.push_str(&format!("# --episodes {e}\n"));
        }
        if overrides.deterministic {
            cfg.eval.deterministic = true;
            text.push_str("# --deterministic\n");
        }
        cfg.check()?;
        Ok((cfg, text))
    }

    /// A preset name (`quick`, `paper`, `three`) or a TOML file. Returns the config and its text.
    pub fn load(name_or_path: &str) -> Result<(ExperimentConfig, String)> {
        let path = Path::new(name_or_path);
        let (text, origin) = if path.exists() {
            let text = std::fs::read_to_string(path)
                .with_context(|| format!("cannot read {}", path.display()))?;
            (text, path.display().to_string())
        } else if let Some(text) = builtin(
            name_or_path
                .trim_end_matches(".toml")
                .rsplit('/')
                .next()
                .unwrap_or(""),
        ) {
            (text.to_string(), format!("built-in preset {name_or_path}"))
        } else {
            bail!("experiment config `{name_or_path}`: no such file, and not a preset (quick, paper, three)");
        };
        let cfg: ExperimentConfig = toml::from_str(&text).map_err(|e| {
            let line = e
                .span()
                .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
            anyhow!(
                "{origin}{}: {}",
                line.map(|l| format!(" line {l}")).unwrap_or_default(),
                e.message().trim()
            )
        })?;
        cfg.check().map_err(|e| anyhow!("{origin}: {e}"))?;
        Ok((cfg, text))
    }

    /// Checks the values the types cannot.
    pub fn check(&self) -> Result<()> {
        if self.seeds.is_empty() {
            bail!("`seeds` must list at least one seed");
        }
        if !(self.margin.is_finite() && self.margin >= 0.0) {
            bail!("`margin` = {} must be a finite number ≥ 0", self.margin);
        }
        if self.eval.episodes == 0 {
            bail!("`eval.episodes` must be at least 1");
        }
        if !(self.ae.lo > 0.0 && self.ae.hi > self.ae.lo && self.ae.hi.is_finite()) {
            bail!(
                "`ae.lo` and `ae.hi` must satisfy 0 < lo < hi (got {} and {})",
                self.ae.lo,
                self.ae.hi
            );
        }
        // Every stage's run config resolves now (sizes, bounds, unknown keys of the `[lppo]`
        // and `[ppo]` fragments), so a bad fragment fails before the experiment directory is
        // made. The weights PPO stages train with are not known yet; none stands in for them.
        let seed = self.seeds[0];
        self.lppo_run(seed)?;
        for env in std::iter::once(&self.source).chain(&self.generalisation) {
            self.run(&self.ppo, "ppo", env, seed, None)?;
        }
        Ok(())
    }

    /// Trainings run side by side.
    pub fn jobs(&self) -> usize {
        if self.jobs == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.jobs
        }
    }

    /// The seeds AE probes train with.
    pub fn ae_seeds(&self) -> Vec<u64> {
        if self.ae.seeds.is_empty() {
            self.seeds.clone()
        } else {
            self.ae.seeds.clone()
        }
    }

    /// The LPPO stage's run config for `seed`.
    pub fn lppo_run(&self, seed: u64) -> Result<RunConfig> {
        self.run(&self.lppo, "lppo", &self.source, seed, None)
    }

    /// A PPO stage's run config on `env` scalarised with `weights` (none: unscalarised).
    pub fn ppo_run(&self, env: &str, seed: u64, weights: &Weights) -> Result<RunConfig> {
        self.run(&self.ppo, "ppo", env, seed, Some(weights))
    }

    fn run(
        &self,
        fragment: &Table,
        algo: &str,
        env: &str,
        seed: u64,
        weights: Option<&Weights>,
    ) -> Result<RunConfig> {
        let mut t = Table::new();
        t.insert("algo".into(), Value::String(algo.into()));
        t.insert("env".into(), Value::String(env.into()));
        t.insert("seed".into(), Value::Integer(seed as i64));
        let mut eval = Table::new();
        eval.insert("episodes".into(), Value::Integer(self.eval.episodes as i64));
        eval.insert(
            "deterministic".into(),
            Value::Boolean(self.eval.deterministic),
        );
        t.insert("eval".into(), Value::Table(eval));
        t.insert("env_config".into(), Value::Table(self.env_config.clone()));
        merge_tables(&mut t, fragment.clone());
        // The stage decides these, whatever the fragment says.
        t.insert("algo".into(), Value::String(algo.into()));
        t.insert("env".into(), Value::String(env.into()));
        t.insert("seed".into(), Value::Integer(seed as i64));
        t.insert(
            "weights".into(),
            Value::String(weights.map_or("", Weights::as_text).into()),
        );
        resolve_table(t, &format!("experiment `{}`, [{algo}] stage", self.name))
    }
}
