//! The command-line flags of a run (`safe-embed train`), each defined once, here.
//!
//! A flag is a field of [`RunFlags`] (its help text is the doc comment) and one line of
//! [`RunFlags::layer`], which says which config key it sets. The flags become the top layer of
//! the config ([`crate::layers`]): flags → layers → [`RunConfig`], with no TOML written by hand
//! anywhere else.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use toml::{Table, Value};

use crate::config::RunConfig;
use crate::layers::{insert_path, resolve, ConfigLayers};
use crate::weights::Weights;

/// The flags that configure a run.
#[derive(clap::Args, Clone, Debug, Default)]
pub struct RunFlags {
    /// ppo | lppo
    #[arg(long)]
    pub algo: Option<String>,
    /// Environment: pendulum, a toy, drive:<scenario>, gym:<id>
    #[arg(long)]
    pub env: Option<String>,
    /// Total environment steps.
    #[arg(long, allow_hyphen_values = true)]
    pub steps: Option<String>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// TOML config file.
    #[arg(long)]
    pub config: Option<PathBuf>,
    /// Override one config key: --set ppo.learning_rate=1e-3 (repeatable).
    #[arg(long = "set", value_name = "KEY=VALUE")]
    pub sets: Vec<String>,
    /// Scalarise the env: --weights safety=5.7,task=1
    #[arg(long)]
    pub weights: Option<String>,
    /// Take the weights from an exported reward.json (instead of --weights).
    #[arg(long, conflicts_with = "weights")]
    pub weights_from: Option<PathBuf>,
    /// Rename a Python env's objectives: --objectives safety,task
    #[arg(long, value_delimiter = ',')]
    pub objectives: Vec<String>,
    /// Python interpreter for gym: envs (default $SAFE_EMBED_PYTHON, else python3).
    #[arg(long)]
    pub python: Option<String>,
    /// Python worker processes for gym: envs (0 = one per core).
    #[arg(long)]
    pub workers: Option<usize>,
    /// Envs one Python worker hosts (when there are enough workers; MetaDrive needs 1).
    #[arg(long)]
    pub envs_per_worker: Option<usize>,
    /// Where a gym: env's objectives come from: auto, reward, vector, cost, info:key1,key2
    #[arg(long)]
    pub objectives_from: Option<String>,
    /// Root directory for the run (default runs/).
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// Threads for envs and matrix products (0 = all cores).
    #[arg(long)]
    pub threads: Option<usize>,
}

/// Builds the flags' layer: each `set` is one flag's config key.
#[derive(Default)]
struct Layer(Table);

impl Layer {
    fn set(&mut self, key: &str, value: Option<Value>) -> Result<()> {
        match value {
            Some(v) => insert_path(&mut self.0, key, v),
            None => Ok(()),
        }
    }
}

fn text(v: &Option<String>) -> Option<Value> {
    v.as_ref().map(|s| Value::String(s.clone()))
}

fn int(v: Option<usize>) -> Option<Value> {
    v.map(|n| Value::Integer(i64::try_from(n).unwrap_or(i64::MAX)))
}

impl RunFlags {
    /// The flags as a config layer (a TOML table of the keys they set).
    pub fn layer(&self) -> Result<Table> {
        let mut l = Layer::default();
        l.set("algo", text(&self.algo))?;
        l.set("env", text(&self.env))?;
        l.set("steps", self.steps.as_deref().map(steps_value).transpose()?)?;
        l.set("seed", self.seed.map(seed_value).transpose()?)?;
        l.set("weights", text(&self.weights))?;
        let from = self.weights_from.as_deref().map(weights_from_file);
        l.set("weights", from.transpose()?.map(Value::String))?;
        let objectives = self.objectives.iter().map(|o| Value::String(o.clone()));
        let objectives = Value::Array(objectives.collect());
        l.set(
            "objectives",
            (!self.objectives.is_empty()).then_some(objectives),
        )?;
        l.set("env_config.python", text(&self.python))?;
        l.set("env_config.workers", int(self.workers))?;
        l.set("env_config.envs_per_worker", int(self.envs_per_worker))?;
        l.set("env_config.objectives_from", text(&self.objectives_from))?;
        let out = self.out.as_ref().map(|p| p.to_string_lossy().into_owned());
        l.set("run.out", text(&out))?;
        l.set("threads", int(self.threads))?;
        Ok(l.0)
    }

    /// The run config these flags describe (defaults → preset → file → `--set` → flags).
    pub fn resolve(&self) -> Result<RunConfig> {
        resolve(&ConfigLayers {
            file: self.config.as_deref(),
            sets: &self.sets,
            flags: self.layer()?,
        })
    }

    /// The flags that change a run's config (all but `--threads`), as written on the command
    /// line: a resumed run keeps its saved config, so these are refused with `--resume`.
    pub fn config_changing(&self) -> Vec<&'static str> {
        let given = [
            ("--algo", self.algo.is_some()),
            ("--env", self.env.is_some()),
            ("--steps", self.steps.is_some()),
            ("--seed", self.seed.is_some()),
            ("--config", self.config.is_some()),
            ("--set", !self.sets.is_empty()),
            ("--weights", self.weights.is_some()),
            ("--weights-from", self.weights_from.is_some()),
            ("--objectives", !self.objectives.is_empty()),
            ("--python", self.python.is_some()),
            ("--workers", self.workers.is_some()),
            ("--envs-per-worker", self.envs_per_worker.is_some()),
            ("--objectives-from", self.objectives_from.is_some()),
            ("--out", self.out.is_some()),
        ];
        given
            .into_iter()
            .filter_map(|(flag, on)| on.then_some(flag))
            .collect()
    }
}

/// `--steps N`: a whole number of env steps that TOML can hold.
fn steps_value(text: &str) -> Result<Value> {
    let n: u64 =
        text.trim().replace('_', "").parse().map_err(|_| {
            anyhow!("--steps {text}: expected a positive whole number of env steps")
        })?;
    let n =
        i64::try_from(n).map_err(|_| anyhow!("--steps {text}: at most {} env steps", i64::MAX))?;
    Ok(Value::Integer(n))
}

fn seed_value(seed: u64) -> Result<Value> {
    i64::try_from(seed)
        .map(Value::Integer)
        .map_err(|_| anyhow!("--seed {seed}: at most {}", i64::MAX))
}

/// `safety=5.7,task=1` from a `reward.json` written by `safe-embed export`.
pub fn weights_from_file(path: &Path) -> Result<String> {
    let text = std::fs::read_to_string(path)
        .with_context(|| format!("--weights-from: cannot read {}", path.display()))?;
    let json: serde_json::Value = serde_json::from_str(&text)
        .with_context(|| format!("--weights-from {}: not JSON", path.display()))?;
    let Some(weights) = json.get("weights").and_then(|w| w.as_object()) else {
        bail!(
            "{}: no \"weights\" object (expected a reward.json from `safe-embed export`)",
            path.display()
        );
    };
    let mut pairs = Vec::new();
    for (name, w) in weights {
        let Some(w) = w.as_f64() else {
            bail!("{}: weight of `{name}` is not a number", path.display());
        };
        pairs.push(format!("{name}={w}"));
    }
    let joined = pairs.join(",");
    Weights::parse(&joined).with_context(|| format!("{}", path.display()))?;
    Ok(joined)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn each_flag_sets_its_key_above_the_other_layers() {
        let flags = RunFlags {
            env: Some("lex-grid".into()),
            steps: Some("4096".into()),
            seed: Some(7),
            sets: vec!["seed=3".into(), "ppo.gamma=0.95".into()],
            weights: Some("safety=2,task=1".into()),
            threads: Some(1),
            ..Default::default()
        };
        let cfg = flags.resolve().unwrap();
        assert_eq!(cfg.env, "lex-grid");
        assert_eq!(
            (cfg.steps, cfg.seed, cfg.threads),
            (4096, 7, 1),
            "flags win over --set"
        );
        assert_eq!(cfg.ppo.gamma, 0.95);
        assert_eq!(cfg.weights.as_text(), "safety=2,task=1");
        assert_eq!(
            flags.config_changing(),
            vec!["--env", "--steps", "--seed", "--set", "--weights"]
        );
    }

    #[test]
    fn bad_flag_values_are_one_line_errors() {
        let err = steps_value("18446744073709551615").unwrap_err().to_string();
        assert!(err.contains("at most 9223372036854775807"), "{err}");
        let err = steps_value("-5").unwrap_err().to_string();
        assert!(err.contains("--steps -5"), "{err}");
        let flags = RunFlags {
            weights: Some("safety=".into()),
            ..Default::default()
        };
        let err = flags.resolve().unwrap_err().to_string();
        assert!(err.contains("not a finite number"), "{err}");
        let err = weights_from_file(Path::new("/nonexistent/reward.json"))
            .unwrap_err()
            .to_string();
        assert!(err.contains("/nonexistent/reward.json"), "{err}");
    }
}
