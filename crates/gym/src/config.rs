//! How the bridge is configured: interpreter, worker layout, objective source, timeouts.

use std::process::{Command, Stdio};

use serde::{Deserialize, Serialize};

use crate::GymError;

/// Configuration of a [`crate::GymVecEnv`]. Every field has a default, so `GymConfig::default()`
/// runs `python3` (or `$SAFE_EMBED_PYTHON`) with one worker per core and 8 envs per worker.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct GymConfig {
    /// The Python interpreter; else the env var `SAFE_EMBED_PYTHON`; else `python3`.
    pub python: Option<String>,
    /// The most worker processes to start; 0 = one per core.
    pub workers: usize,
    /// How many envs one worker hosts, when there are enough workers (see
    /// [`GymConfig::layout`]).
    pub envs_per_worker: usize,
    /// Where the reward vector comes from. `None` (or `"auto"`): an array reward is a vector of
    /// objectives (MO-Gymnasium); a Safety-Gymnasium 6-tuple step or `info["cost"]` gives
    /// `safety = −cost`, `task = reward`; otherwise the scalar reward is the one objective.
    /// `"info:key1,key2"` reads the named info keys. `"reward"`, `"vector"`, `"cost"` force a
    /// kind.
    pub objectives_from: Option<String>,
    /// Renames the objectives (the CLI's `--objectives a,b`); must have one name per objective.
    pub objective_names: Option<Vec<String>>,
    /// A worker that does not answer a request within this many seconds is an error.
    pub timeout_s: f64,
    /// Keyword arguments for the env's make (`gymnasium.make`, or its package's: see the
    /// worker's adapter table).
    pub env_kwargs: serde_json::Map<String, serde_json::Value>,
    /// Directories prepended to the workers' `PYTHONPATH` (e.g. a checkout's `python/`).
    pub pythonpath: Vec<String>,
}

impl Default for GymConfig {
    fn default() -> Self {
        GymConfig {
            python: None,
            workers: 0,
            envs_per_worker: 8,
            objectives_from: None,
            objective_names: None,
            timeout_s: 60.0,
            env_kwargs: serde_json::Map::new(),
            pythonpath: Vec::new(),
        }
    }
}

impl GymConfig {
    /// The interpreter to run: `python`, else `$SAFE_EMBED_PYTHON`, else `python3`.
    pub fn interpreter(&self) -> String {
        self.python
            .clone()
            .or_else(|| std::env::var("SAFE_EMBED_PYTHON").ok())
            .filter(|p| !p.is_empty())
            .unwrap_or_else(|| "python3".to_string())
    }

    /// Sets `env_kwargs` from a JSON object given as text (as on a command line).
    pub fn set_env_kwargs_json(&mut self, json: &str) -> Result<(), GymError> {
        let value: serde_json::Value =
            serde_json::from_str(json).map_err(|e| GymError::Config {
                env_id: String::new(),
                message: format!("env_kwargs `{json}` is not valid JSON: {e}"),
            })?;
        match value {
            serde_json::Value::Object(map) => {
                self.env_kwargs = map;
                Ok(())
            }
            other => Err(GymError::Config {
                env_id: String::new(),
                message: format!(
                    "env_kwargs must be a JSON object like {{\"key\": 1}}, got `{other}`"
                ),
            }),
        }
    }

    /// How `num_envs` envs are spread over workers: the number of envs of each worker.
    ///
    /// As many workers as `envs_per_worker` asks for (`ceil(num_envs / envs_per_worker)`), but
    /// at most `workers` (0 = one per core); envs are split as evenly as possible, in
    /// contiguous blocks, the first workers taking one more when it does not divide.
    pub fn layout(&self, num_envs: usize) -> Vec<usize> {
        let max_workers = if self.workers == 0 {
            std::thread::available_parallelism().map_or(1, |n| n.get())
        } else {
            self.workers
        };
        let per = self.envs_per_worker.max(1);
        let count = num_envs
            .div_ceil(per)
            .min(max_workers)
            .clamp(1, num_envs.max(1));
        (0..count)
            .map(|w| num_envs / count + usize::from(w < num_envs % count))
            .collect()
    }
}

/// Whether `python` runs and can import `module` (tests use it to skip cleanly).
pub fn python_has(python: &str, module: &str) -> bool {
    Command::new(python)
        .arg("-c")
        .arg(format!("import {module}"))
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .is_ok_and(|s| s.success())
}

/// The interpreter named by the environment variable `var`, if it is set and imports every one of
/// `modules`; `Err` says why not. Tests of an optional Python domain use it to run only where
/// CI made its interpreter (e.g. `SAFE_EMBED_PYTHON_SAFETY` for Safety-Gymnasium) and print
/// `skipped: <reason>` elsewhere.
pub fn python_from_env(var: &str, modules: &[&str]) -> Result<String, String> {
    let python = std::env::var(var)
        .ok()
        .filter(|p| !p.is_empty())
        .ok_or_else(|| format!("{var} is not set"))?;
    match modules.iter().find(|m| !python_has(&python, m)) {
        Some(missing) => Err(format!("`{python}` ({var}) cannot import {missing}")),
        None => Ok(python),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn layout_fills_workers_then_spreads() {
        let cfg = GymConfig {
            workers: 2,
            ..GymConfig::default()
        };
        assert_eq!(cfg.layout(8), vec![8]);
        assert_eq!(cfg.layout(16), vec![8, 8]);
        assert_eq!(cfg.layout(9), vec![5, 4]);
        assert_eq!(cfg.layout(64), vec![32, 32]);
        assert_eq!(cfg.layout(1), vec![1]);
        let one_each = GymConfig {
            workers: 4,
            envs_per_worker: 1,
            ..GymConfig::default()
        };
        assert_eq!(one_each.layout(3), vec![1, 1, 1]);
    }

    #[test]
    fn config_parses_from_json_and_rejects_unknown_keys() {
        let cfg: GymConfig =
            serde_json::from_str(r#"{"workers": 3, "env_kwargs": {"g": 9.81}}"#).unwrap();
        assert_eq!(cfg.workers, 3);
        assert_eq!(cfg.envs_per_worker, 8);
        assert_eq!(cfg.env_kwargs["g"], serde_json::json!(9.81));
        assert!(serde_json::from_str::<GymConfig>(r#"{"wrokers": 3}"#).is_err());
    }

    #[test]
    fn config_parses_from_toml_with_nested_kwargs() {
        let cfg: GymConfig = toml::from_str(
            "python = \"/opt/py\"\nobjectives_from = \"info:cost,speed\"\n\
             [env_kwargs]\ng = 9.81\nrender_mode = \"rgb_array\"\n[env_kwargs.config]\nlanes = 3\n",
        )
        .unwrap();
        assert_eq!(cfg.interpreter(), "/opt/py");
        assert_eq!(cfg.objectives_from.as_deref(), Some("info:cost,speed"));
        assert_eq!(cfg.env_kwargs["g"], serde_json::json!(9.81));
        assert_eq!(cfg.env_kwargs["config"]["lanes"], serde_json::json!(3));
        assert_eq!(cfg.timeout_s, 60.0);
        // The resolved config is written back into a run's config.toml.
        let back: GymConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
        assert_eq!(back, cfg);
        let defaults = toml::to_string(&GymConfig::default()).unwrap();
        assert_eq!(
            toml::from_str::<GymConfig>(&defaults).unwrap(),
            GymConfig::default()
        );
    }

    #[test]
    fn python_from_env_says_why_an_interpreter_is_not_there() {
        let unset = python_from_env("SE_GYM_TEST_NO_SUCH_VARIABLE", &["sys"]).unwrap_err();
        assert!(
            unset.contains("SE_GYM_TEST_NO_SUCH_VARIABLE is not set"),
            "{unset}"
        );
    }

    #[test]
    fn env_kwargs_must_be_an_object() {
        let mut cfg = GymConfig::default();
        cfg.set_env_kwargs_json(r#"{"render_mode": null}"#).unwrap();
        assert!(cfg.env_kwargs.contains_key("render_mode"));
        let err = cfg.set_env_kwargs_json("[1, 2]").unwrap_err().to_string();
        assert!(err.contains("JSON object"), "{err}");
    }
}
