//! The env families: every kind of environment a run can name, one entry each.
//!
//! An env name belongs to exactly one family: the native toys by name (`pendulum`,
//! `lex-grid`, …), the driving simulator as `drive:<scenario>`, the Python bridge as
//! `gym:<id>`. A family's entry says everything the rest of the workspace needs to know about
//! it: which names it makes, how it builds `num_envs` copies from the run's `[env_config]`
//! section, which of those settings are training aids left out when a policy is evaluated,
//! the tuned hyperparameters (a preset) it ships for some of its envs, the simulator its
//! stages are costed under, whether its envs run in worker processes, the driving scenario
//! an env drives (which gives it the scripted driver as a baseline and a track figure), and
//! how `safe-embed bench env` measures it.
//!
//! Each family's entry, with the code only it needs, is one file: `families/toys.rs`,
//! `families/drive.rs`, `families/gym.rs`. **Adding a family** (the next simulator) is one
//! more file `families/<name>.rs` holding `pub static FAMILY: EnvFamily`, and its name in the
//! `families!` line of this file. Nothing else in the workspace matches on env-name prefixes;
//! the rest asks through [`family_of`], [`simulator_of`], [`runs_in_workers`],
//! [`scenario_of`], [`adopted_env_config`] and [`bench_env`].

use anyhow::{anyhow, Result};
use se_env::{Env, NativeVecEnv, VecEnv};
use serde::de::DeserializeOwned;
use serde::Serialize;
use toml::Table;

/// What a family is asked to build.
pub struct EnvRequest<'a> {
    /// The full env name (`drive:turns`).
    pub name: &'a str,
    pub num_envs: usize,
    /// The run's `[env_config]`, for this family to read.
    pub env_config: &'a Table,
    /// New objective names (families with `renames_objectives` only); empty = the env's own.
    pub objectives: &'a [String],
    /// Step native envs on the rayon pool.
    pub parallel: bool,
}

/// What `safe-embed bench env` asks a family to measure.
pub struct BenchRequest<'a> {
    /// The full env name (`drive:turns`).
    pub name: &'a str,
    /// Threads for a native vector env.
    pub threads: usize,
    /// Envs per worker process (families whose envs run in workers).
    pub envs_per_worker: usize,
    /// Seconds per measurement (a family that cannot know its speed in advance reads it as
    /// a length instead, and says how).
    pub seconds: f64,
}

/// A benchmark's result, as the text table and as the JSON its report type gives.
pub struct BenchResult {
    pub text: String,
    pub json: String,
}

impl BenchResult {
    fn of(report: &(impl Serialize + std::fmt::Display)) -> Result<BenchResult> {
        Ok(BenchResult {
            text: report.to_string(),
            json: serde_json::to_string_pretty(report)?,
        })
    }
}

/// One kind of environment.
pub struct EnvFamily {
    /// The family's name in messages (`drive`).
    pub name: &'static str,
    /// How its env names are written, for help texts (`drive:<scenario>`).
    pub pattern: &'static str,
    /// Is `env` one of this family's names?
    pub claims: fn(env: &str) -> bool,
    /// Its concrete env names, for listings and suggestions (may be empty).
    pub names: fn() -> Vec<String>,
    /// `num_envs` copies of the env, configured by `[env_config]`.
    pub make: fn(&EnvRequest<'_>) -> Result<Box<dyn VecEnv>>,
    /// Checks `[env_config]` as this family reads it, without building anything.
    pub check_env_config: fn(&Table) -> Result<()>,
    /// `[env_config]` keys that only help training (removed for evaluation envs).
    pub training_only: &'static [&'static str],
    /// Tuned hyperparameters for `env` (a run-config fragment in TOML), applied between the
    /// defaults and the user's layers; its `[env_config]` is what this family's envs start from.
    pub preset: fn(env: &str) -> Option<&'static str>,
    /// Whether a run may rename this family's objectives (`objectives = […]`).
    pub renames_objectives: bool,
    /// The simulator `env` runs in, the name the cost accounting sums stages under.
    pub simulator: fn(env: &str) -> String,
    /// Do its envs step in worker processes (Python)? Such an env is slow to open, so a config
    /// check does not build one, and it keeps a core busy per env.
    pub runs_in_workers: bool,
    /// The driving scenario `env` drives, if it drives one: such an env gets the scripted
    /// driver as a baseline and a track figure in reports.
    pub scenario: fn(env: &str) -> Option<&str>,
    /// How `safe-embed bench env` measures this family's envs, if it can.
    pub bench: Option<fn(&BenchRequest<'_>) -> Result<BenchResult>>,
    /// What `env` takes of the `[env_config]` of a run of another family (its policy
    /// evaluated or fine-tuned here), written into `env_config`.
    pub adopt: fn(env: &str, other: &Table, env_config: &mut Table),
}

/// The family table: each name is a module `families/<name>.rs` whose `FAMILY` is the
/// family's entry. It declares the modules and writes [`FAMILIES`].
macro_rules! families {
    ($($family:ident),* $(,)?) => {
        $(mod $family;)*

        /// Every family, in the order names are matched.
        pub static FAMILIES: &[&EnvFamily] = &[$(&$family::FAMILY),*];
    };
}

families![toys, drive, gym];

/// RL-Zoo's PPO Pendulum-v1 settings (γ 0.9, lr 1e-3, 4 × 1024 steps, 10 epochs), with a larger
/// minibatch and a smaller initial action noise instead of gSDE.
const PENDULUM_PRESET: &str = "[ppo]\nnum_envs = 4\nn_steps = 1024\ngamma = 0.9\ngae_lambda = 0.95\n\
    learning_rate = 1e-3\nminibatch_size = 256\nepochs = 10\nent_coef = 0.0\nparallel_envs = false\n";

/// The family `env` belongs to.
pub fn family_of(env: &str) -> Result<&'static EnvFamily> {
    FAMILIES
        .iter()
        .find(|f| (f.claims)(env))
        .copied()
        .ok_or_else(|| unknown_env(env))
}

/// Every env name a run accepts, for help texts and suggestions.
pub fn known_env_names() -> Vec<String> {
    FAMILIES
        .iter()
        .flat_map(|f| {
            let names = (f.names)();
            if names.is_empty() {
                vec![f.pattern.to_string()]
            } else {
                names
            }
        })
        .collect()
}

/// The simulator `env` runs in (`toys`, `drive`, `gym:safe_embed.metadrive`, …); an unknown
/// name is its own.
pub fn simulator_of(env: &str) -> String {
    family_of(env).map_or_else(|_| env.to_string(), |f| (f.simulator)(env))
}

/// Does `env` step in worker processes (see [`EnvFamily::runs_in_workers`])? No for an
/// unknown name.
pub fn runs_in_workers(env: &str) -> bool {
    family_of(env).is_ok_and(|f| f.runs_in_workers)
}

/// The driving scenario `env` drives, if any (see [`EnvFamily::scenario`]).
pub fn scenario_of(env: &str) -> Option<&str> {
    family_of(env).ok().and_then(|f| (f.scenario)(env))
}

/// `safe-embed bench env`: the measurement of `req.name` by its family.
pub fn bench_env(req: &BenchRequest<'_>) -> Result<BenchResult> {
    match family_of(req.name).ok().and_then(|f| f.bench) {
        Some(bench) => bench(req),
        None => {
            let patterns: Vec<&str> = FAMILIES
                .iter()
                .filter(|f| f.bench.is_some())
                .map(|f| f.pattern)
                .collect();
            Err(anyhow!(
                "bench env measures {}, not `{}`",
                patterns.join(" or "),
                req.name
            ))
        }
    }
}

/// The `[env_config]` a run of another family hands `env` (see [`EnvFamily::adopt`]); empty for
/// an unknown env.
pub fn adopted_env_config(env: &str, other: &Table) -> Table {
    let mut env_config = Table::new();
    if let Ok(f) = family_of(env) {
        (f.adopt)(env, other, &mut env_config);
    }
    env_config
}

/// The preset `env` ships, if any (unknown envs have none).
pub fn preset(env: &str) -> Option<&'static str> {
    family_of(env).ok().and_then(|f| (f.preset)(env))
}

/// `[env_config]` read as the settings type `T` of `family`.
pub fn read_env_config<T: DeserializeOwned>(env_config: &Table, family: &str) -> Result<T> {
    toml::Value::Table(env_config.clone())
        .try_into()
        .map_err(|e: toml::de::Error| anyhow!("env_config ({family}): {}", e.message().trim()))
}

fn native(envs: Vec<Box<dyn Env>>, parallel: bool) -> Box<dyn VecEnv> {
    Box::new(NativeVecEnv::new(envs, parallel))
}

fn unknown_env(name: &str) -> anyhow::Error {
    let names = se_toys::names();
    let patterns: Vec<&str> = FAMILIES.iter().skip(1).map(|f| f.pattern).collect();
    anyhow!(
        "unknown env `{name}`{}; known: {}, {}",
        crate::hints::did_you_mean(name, names),
        names.join(", "),
        patterns.join(", ")
    )
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_name_has_exactly_one_family() {
        for name in ["pendulum", "lex-grid", "drive:turns", "gym:Pendulum-v1"] {
            let n = FAMILIES.iter().filter(|f| (f.claims)(name)).count();
            assert_eq!(n, 1, "{name}");
        }
        assert_eq!(family_of("drive:turns").unwrap().name, "drive");
        let err = family_of("pendulm").err().unwrap().to_string();
        assert!(err.contains("did you mean `pendulum`"), "{err}");
        assert!(err.contains("drive:<scenario>"), "{err}");
    }

    #[test]
    fn presets_parse_and_name_only_known_sections() {
        for env in [
            "pendulum",
            "gym:Pendulum-v1",
            "gym:safe_embed.metadrive:Turns-v0",
        ] {
            let text = preset(env).unwrap_or_else(|| panic!("{env} ships a preset"));
            let t: Table = toml::from_str(text).unwrap();
            for key in t.keys() {
                assert!(
                    ["ppo", "eval", "selection", "env_config"].contains(&key.as_str()),
                    "{key}"
                );
            }
        }
        assert!(preset("drive:turns").is_none());
    }

    #[test]
    fn the_hooks_answer_for_each_family() {
        assert_eq!(simulator_of("lex-grid"), "toys");
        assert_eq!(simulator_of("drive:turns-wide"), "drive");
        assert_eq!(simulator_of("gym:Pendulum-v1"), "gym");
        assert_eq!(
            simulator_of("gym:safe_embed.metadrive:Turns-v0"),
            "gym:safe_embed.metadrive"
        );
        assert_eq!(simulator_of(""), "");
        assert!(runs_in_workers("gym:Pendulum-v1"));
        assert!(!runs_in_workers("drive:turns") && !runs_in_workers("pendulum"));
        assert_eq!(scenario_of("drive:turns"), Some("turns"));
        assert_eq!(scenario_of("gym:safe_embed.metadrive:Turns-v0"), None);
        assert_eq!(scenario_of("pendulum"), None);
        let req = |name| BenchRequest {
            name,
            threads: 1,
            envs_per_worker: 1,
            seconds: 0.01,
        };
        let err = bench_env(&req("pendulum")).err().unwrap().to_string();
        assert_eq!(
            err,
            "bench env measures drive:<scenario> or gym:<gymnasium id>, not `pendulum`"
        );
        let drive = bench_env(&req("drive:turns")).unwrap();
        assert!(
            drive.text.starts_with("drive:turns (observation"),
            "{}",
            drive.text
        );
        let json: serde_json::Value = serde_json::from_str(&drive.json).unwrap();
        assert_eq!(json["env"], "drive:turns");
    }

    #[test]
    fn the_metadrive_preset_asks_for_no_more_envs_than_its_two_workers() {
        // MetaDrive allows one simulator per process: training, evaluation and selection
        // (a fine-tune with `[selection]`) each run on the two workers.
        let t: Table =
            toml::from_str(preset("gym:safe_embed.metadrive:Turns-v0").unwrap()).unwrap();
        for section in ["ppo", "eval", "selection"] {
            let n = t[section]["num_envs"].as_integer();
            assert_eq!(n, Some(2), "[{section}] num_envs");
        }
        assert_eq!(t["env_config"]["envs_per_worker"].as_integer(), Some(1));
    }
}
