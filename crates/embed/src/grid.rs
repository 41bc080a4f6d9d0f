//! The sweep file (`safe-embed sweep FILE`, [`crate::sweep`]) and the grid it spans.
//!
//! A sweep file names the command each run is (`train` or `embed`), a base config (a run
//! config for `train`, an experiment config or preset for `embed`; a path relative to the
//! sweep file, or an inline `[base]` table), the `envs` and `seeds` to run it on, a `[grid]`
//! of config keys each with a list of values (dotted paths into the base document:
//! `"ppo.learning_rate" = [3e-4, 1e-3]` for `train`, `"lppo.lppo.signal" = [...]` for
//! `embed`, whose `[lppo]` is a run-config fragment), and the `figures` to tabulate (dotted
//! paths into each run's `summary.json` or `report.json`). The grid is every env × every
//! combination of the `[grid]` values (keys in sorted order); each point runs once per seed.
//! Every point's config is resolved when the file is read, so an unknown key or a bad value
//! is an error naming the file, the point and the key before anything trains.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, bail, Context, Result};
use se_run::layers::{insert_path, resolve_table};
use se_run::RunConfig;
use toml::{Table, Value};

use crate::experiment::ExperimentConfig;

/// What each run of the sweep is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Command {
    /// One training (`safe-embed train`): the run directory's `summary.json` has the figures.
    Train,
    /// One `safe-embed embed` on one seed: its `report.json` has the figures.
    Embed,
}

impl Command {
    /// The file of a run's directory the figures are read from.
    pub fn results_file(self) -> &'static str {
        match self {
            Command::Train => "summary.json",
            Command::Embed => "report.json",
        }
    }
}

/// One run's config, resolved.
#[derive(Clone, Debug)]
pub enum RunSpec {
    Train(Box<RunConfig>),
    /// The experiment config and its text (written as the run's `experiment.toml`).
    Embed(Box<ExperimentConfig>, String),
}

/// One run: a grid point on one seed.
#[derive(Clone, Debug)]
pub struct Run {
    /// Its point's index in [`Sweep::points`].
    pub point: usize,
    pub seed: u64,
    /// `<point>/seed-<s>`, relative to the sweep's directory.
    pub dir: PathBuf,
    pub spec: RunSpec,
}

/// One grid point: an env and a value of every `[grid]` key.
#[derive(Clone, Debug, PartialEq)]
pub struct Point {
    /// The directory name: `<env>__<key>=<value>__…` (`:` and `/` as `-`).
    pub name: String,
    pub env: String,
    /// `(key, value)` in the grid's key order, values as written in the table.
    pub settings: Vec<(String, String)>,
}

/// A sweep file, read and expanded.
#[derive(Clone, Debug)]
pub struct Sweep {
    /// The file it came from (errors and the results name it).
    pub file: PathBuf,
    pub command: Command,
    /// The `[grid]` keys, sorted.
    pub keys: Vec<String>,
    pub seeds: Vec<u64>,
    pub figures: Vec<String>,
    /// `out` (relative to the working directory, as `--out` is), if set.
    pub out: Option<PathBuf>,
    /// Trainings run at once (`jobs`, 0 = one per core) for a `train` sweep.
    pub jobs: usize,
    pub points: Vec<Point>,
    /// Every point on every seed, point by point.
    pub runs: Vec<Run>,
}

const KEYS: &[&str] = &[
    "command", "base", "envs", "seeds", "grid", "figures", "out", "jobs",
];

impl Sweep {
    /// Reads and expands the sweep file at `path`.
    pub fn load(path: &Path) -> Result<Sweep> {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read sweep file {}", path.display()))?;
        let file = path.display().to_string();
        let doc: Table = toml::from_str(&text).map_err(|e| anyhow!("{file}: {}", e.message()))?;
        Self::from_table(doc, path).map_err(|e| anyhow!("{file}: {e:#}"))
    }

    fn from_table(mut doc: Table, path: &Path) -> Result<Sweep> {
        if let Some(k) = doc.keys().find(|k| !KEYS.contains(&k.as_str())) {
            bail!("unknown key `{k}` (a sweep file has {})", KEYS.join(", "));
        }
        let command = match doc.remove("command").as_ref().map(Value::as_str) {
            Some(Some("train")) => Command::Train,
            Some(Some("embed")) => Command::Embed,
            Some(_) => bail!("`command` must be \"train\" or \"embed\""),
            None => bail!("`command` is missing: \"train\" or \"embed\""),
        };
        let here = path.parent().unwrap_or(Path::new(""));
        let base = match doc.remove("base") {
            Some(Value::Table(t)) => t,
            Some(Value::String(s)) => read_base(here, &s, command)?,
            Some(_) => bail!("`base` must be a path (a string) or an inline `[base]` table"),
            None => bail!("`base` is missing: a config file's path or an inline `[base]` table"),
        };
        let list = |doc: &mut Table, key: &str| -> Result<Option<Vec<Value>>> {
            match doc.remove(key) {
                None => Ok(None),
                Some(Value::Array(a)) if !a.is_empty() => Ok(Some(a)),
                Some(Value::Array(_)) => bail!("`{key}` is an empty list"),
                Some(v) => bail!("`{key}` must be a list, not {}", v.type_str()),
            }
        };
        let strings = |key: &str, values: Vec<Value>| -> Result<Vec<String>> {
            values
                .into_iter()
                .map(|v| match v {
                    Value::String(s) => Ok(s),
                    v => Err(anyhow!("`{key}` lists strings; {v} is not one")),
                })
                .collect()
        };
        let envs = list(&mut doc, "envs")?
            .map(|v| strings("envs", v))
            .transpose()?;
        let seeds = list(&mut doc, "seeds")?
            .map(|values| {
                values
                    .into_iter()
                    .map(|v| match v {
                        Value::Integer(i) if i >= 0 => Ok(i as u64),
                        v => Err(anyhow!("`seeds` lists integers ≥ 0; {v} is not one")),
                    })
                    .collect::<Result<Vec<u64>>>()
            })
            .transpose()?;
        let figures = match list(&mut doc, "figures")? {
            Some(v) => strings("figures", v)?,
            None => bail!("`figures` is missing: the summary/report keys to tabulate, e.g. [\"eval.return.safety\"]"),
        };
        let out = match doc.remove("out") {
            None => None,
            Some(Value::String(s)) => Some(PathBuf::from(s)),
            Some(_) => bail!("`out` must be a path (a string)"),
        };
        let jobs = match doc.remove("jobs") {
            None => 0,
            Some(Value::Integer(i)) if i >= 0 => i as usize,
            Some(v) => bail!("`jobs` must be an integer ≥ 0, not {v}"),
        };
        let grid = match doc.remove("grid") {
            None => Table::new(),
            Some(Value::Table(t)) => t,
            Some(_) => bail!("`grid` must be a table of `\"key\" = [values]`"),
        };
        let mut axes = Vec::new();
        for (key, values) in grid {
            let reserved = match command {
                Command::Train => ["env", "seed"],
                Command::Embed => ["source", "seeds"],
            };
            if reserved.contains(&key.as_str()) {
                bail!("`grid.{key}`: the sweep's own `envs` and `seeds` set it");
            }
            match values {
                Value::Array(a) if !a.is_empty() => axes.push((key, a)),
                Value::Array(_) => bail!("`grid.\"{key}\"` is an empty list"),
                Value::Table(_) => bail!(
                    "`grid.{key}` is a table: write each key with its section in quotes, `\"{key}.<key>\" = [values]`"
                ),
                v => bail!(
                    "`grid.\"{key}\"` must be a list of values, e.g. [{v}]; one value belongs in `base`"
                ),
            }
        }
        let (base_env, base_seeds) = base_env_and_seeds(&base, command);
        let envs = match envs.or_else(|| base_env.map(|e| vec![e])) {
            Some(e) => e,
            None => bail!("`envs` is missing and `base` names no env"),
        };
        let seeds = seeds.unwrap_or(base_seeds);
        let keys: Vec<String> = axes.iter().map(|(k, _)| k.clone()).collect();
        let file = path.to_path_buf();
        let mut points = Vec::new();
        let mut runs = Vec::new();
        for env in &envs {
            for combo in combinations(&axes) {
                let settings: Vec<(String, String)> = keys
                    .iter()
                    .zip(&combo)
                    .map(|(k, v)| (k.clone(), display(v)))
                    .collect();
                let point = Point {
                    name: point_name(env, &settings),
                    env: env.clone(),
                    settings,
                };
                if let Some(other) = points.iter().find(|p: &&Point| p.name == point.name) {
                    bail!(
                        "two grid points share the directory `{}` ({:?} and {:?}): give the values distinct spellings",
                        point.name,
                        other.settings,
                        point.settings
                    );
                }
                for &seed in &seeds {
                    let origin = format!("grid point {} seed {seed}", point.name);
                    let mut t = base.clone();
                    for (key, value) in keys.iter().zip(&combo) {
                        insert_path(&mut t, key, (*value).clone())
                            .with_context(|| format!("{origin}: `grid.\"{key}\"`"))?;
                    }
                    let spec = resolve_run(t, command, env, seed, &origin)?;
                    runs.push(Run {
                        point: points.len(),
                        seed,
                        dir: Path::new(&point.name).join(format!("seed-{seed}")),
                        spec,
                    });
                }
                points.push(point);
            }
        }
        Ok(Sweep {
            file,
            command,
            keys,
            seeds,
            figures,
            out,
            jobs,
            points,
            runs,
        })
    }
}

/// The base config `name` refers to: a file relative to the sweep file (or as given), or for
/// `embed` a preset.
fn read_base(here: &Path, name: &str, command: Command) -> Result<Table> {
    let candidates = [here.join(name), PathBuf::from(name)];
    let text = match candidates.iter().find(|p| p.is_file()) {
        Some(p) => std::fs::read_to_string(p)
            .with_context(|| format!("`base`: cannot read {}", p.display()))?,
        None => match (command, crate::experiment::builtin(name)) {
            (Command::Embed, Some(text)) => text.to_string(),
            _ => bail!(
                "`base` = \"{name}\": no such file (looked in {} and the working directory){}",
                here.display(),
                if command == Command::Embed {
                    format!(
                        ", and not a preset ({})",
                        crate::experiment::PRESETS.join(", ")
                    )
                } else {
                    String::new()
                }
            ),
        },
    };
    toml::from_str(&text).map_err(|e| anyhow!("`base` = \"{name}\": {}", e.message()))
}

/// The env and seeds of the base config, for a sweep that does not list its own.
fn base_env_and_seeds(base: &Table, command: Command) -> (Option<String>, Vec<u64>) {
    let (env_key, seeds) = match command {
        Command::Train => (
            "env",
            vec![base
                .get("seed")
                .and_then(Value::as_integer)
                .map_or(0, |s| s as u64)],
        ),
        Command::Embed => (
            "source",
            base.get("seeds")
                .and_then(Value::as_array)
                .map(|a| {
                    a.iter()
                        .filter_map(Value::as_integer)
                        .map(|s| s as u64)
                        .collect()
                })
                .unwrap_or_default(),
        ),
    };
    let env = base
        .get(env_key)
        .and_then(Value::as_str)
        .map(str::to_string);
    (env, if seeds.is_empty() { vec![0] } else { seeds })
}

/// The run config (or experiment config) of `table` on `env` and `seed`.
fn resolve_run(
    mut t: Table,
    command: Command,
    env: &str,
    seed: u64,
    origin: &str,
) -> Result<RunSpec> {
    match command {
        Command::Train => {
            t.insert("env".into(), Value::String(env.into()));
            t.insert("seed".into(), Value::Integer(seed as i64));
            Ok(RunSpec::Train(Box::new(resolve_table(t, origin)?)))
        }
        Command::Embed => {
            t.insert("source".into(), Value::String(env.into()));
            t.insert(
                "seeds".into(),
                Value::Array(vec![Value::Integer(seed as i64)]),
            );
            let text = toml::to_string(&t).expect("a TOML table serialises");
            let cfg: ExperimentConfig =
                toml::from_str(&text).map_err(|e| anyhow!("{origin}: {}", e.message().trim()))?;
            cfg.check().map_err(|e| anyhow!("{origin}: {e:#}"))?;
            Ok(RunSpec::Embed(Box::new(cfg), text))
        }
    }
}

/// Every combination of one value per axis, the last axis varying fastest.
fn combinations(axes: &[(String, Vec<Value>)]) -> Vec<Vec<&Value>> {
    let mut out: Vec<Vec<&Value>> = vec![Vec::new()];
    for (_, values) in axes {
        out = out
            .into_iter()
            .flat_map(|prefix| {
                values.iter().map(move |v| {
                    let mut p = prefix.clone();
                    p.push(v);
                    p
                })
            })
            .collect();
    }
    out
}

/// A value as a table cell and in a directory name: a string without its quotes.
fn display(v: &Value) -> String {
    match v {
        Value::String(s) => s.clone(),
        v => v.to_string(),
    }
}

/// `<env>__<key>=<value>__…`, with what a file name cannot hold replaced by `-`.
fn point_name(env: &str, settings: &[(String, String)]) -> String {
    let safe = |s: &str| {
        s.chars()
            .map(|c| {
                if c.is_ascii_alphanumeric() || "._+-=".contains(c) {
                    c
                } else {
                    '-'
                }
            })
            .collect::<String>()
    };
    std::iter::once(safe(env))
        .chain(
            settings
                .iter()
                .map(|(k, v)| format!("{}={}", safe(k), safe(v))),
        )
        .collect::<Vec<_>>()
        .join("__")
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Writes `text` as a sweep file of its own and loads it; the error text if refused.
    fn load(name: &str, text: &str) -> Result<Sweep, String> {
        let dir = std::env::temp_dir().join(format!("se-grid-{name}-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("sweep.toml");
        std::fs::write(&path, text).unwrap();
        let result = Sweep::load(&path).map_err(|e| format!("{e:#}"));
        std::fs::remove_dir_all(&dir).ok();
        result
    }

    const TRAIN: &str = "command = \"train\"\nenvs = [\"lex-grid\", \"lex-corridor\"]\n\
        seeds = [0, 1]\nfigures = [\"eval.length\"]\n\
        [base]\nalgo = \"lppo\"\nsteps = 1024\n";

    #[test]
    fn a_grid_expands_into_every_env_and_value_on_every_seed() {
        let sweep = load(
            "expand",
            &format!(
                "{TRAIN}[grid]\n\"ppo.learning_rate\" = [3e-4, 1e-3]\n\"lppo.eta\" = [0.1, 0.2]\n"
            ),
        )
        .unwrap();
        assert_eq!(sweep.command, Command::Train);
        assert_eq!(sweep.keys, ["lppo.eta", "ppo.learning_rate"]);
        assert_eq!(sweep.points.len(), 2 * 2 * 2);
        assert_eq!(sweep.runs.len(), 8 * 2);
        assert_eq!(
            sweep.points[1].name,
            "lex-grid__lppo.eta=0.1__ppo.learning_rate=0.001"
        );
        let run = &sweep.runs[3];
        assert_eq!((run.point, run.seed), (1, 1));
        assert_eq!(
            run.dir,
            Path::new("lex-grid__lppo.eta=0.1__ppo.learning_rate=0.001/seed-1")
        );
        let RunSpec::Train(cfg) = &run.spec else {
            panic!("a train sweep")
        };
        assert_eq!(
            (cfg.env.as_str(), cfg.seed, cfg.steps),
            ("lex-grid", 1, 1024)
        );
        assert_eq!((cfg.ppo.learning_rate, cfg.lppo.eta), (1e-3, 0.1));
        assert_eq!(sweep.points[7].env, "lex-corridor");
    }

    #[test]
    fn bad_keys_and_values_are_errors_naming_the_file_and_the_key() {
        let cases = [
            (
                "unknown-grid-key",
                format!("{TRAIN}[grid]\n\"ppo.learnin_rate\" = [1e-3]\n"),
                "learnin_rate",
            ),
            (
                "bad-value",
                format!("{TRAIN}[grid]\n\"ppo.learning_rate\" = [\"fast\"]\n"),
                "ppo.learning_rate",
            ),
            (
                "not-a-list",
                format!("{TRAIN}[grid]\n\"ppo.learning_rate\" = 1e-3\n"),
                "must be a list",
            ),
            (
                "empty",
                format!("{TRAIN}[grid]\n\"ppo.learning_rate\" = []\n"),
                "empty list",
            ),
            (
                "section",
                format!("{TRAIN}[grid.ppo]\nlearning_rate = [1e-3]\n"),
                "\"ppo.<key>\"",
            ),
            (
                "env-in-grid",
                format!("{TRAIN}[grid]\nenv = [\"lex-grid\"]\n"),
                "`envs`",
            ),
            (
                "top-level",
                format!("{TRAIN}learning_rate = [1e-3]\n"),
                "unknown key `learning_rate`",
            ),
            (
                "no-command",
                TRAIN.replace("command = \"train\"\n", ""),
                "`command` is missing",
            ),
            (
                "no-figures",
                TRAIN.replace("figures = [\"eval.length\"]\n", ""),
                "`figures`",
            ),
            (
                "bad-env",
                TRAIN.replace("lex-corridor", "lex-corridr"),
                "lex-corridr",
            ),
            (
                "missing-base",
                TRAIN.replace(
                    "[base]\nalgo = \"lppo\"\nsteps = 1024\n",
                    "base = \"nowhere.toml\"\n",
                ),
                "nowhere.toml",
            ),
        ];
        for (name, text, needle) in cases {
            let err = load(name, &text).expect_err(name);
            assert!(
                err.contains("sweep.toml"),
                "{name}: the file is named: {err}"
            );
            assert!(err.contains(needle), "{name}: `{needle}` not in: {err}");
        }
    }

    #[test]
    fn the_example_sweep_file_expands_into_its_24_runs() {
        let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweep-example.toml");
        let sweep = Sweep::load(&path).unwrap();
        assert_eq!((sweep.points.len(), sweep.runs.len()), (8, 24));
        assert_eq!(
            sweep.points[1].name,
            "drive-turns__lppo.signal=frontier__ppo.learning_rate=0.001"
        );
    }

    /// `configs/sweep-paper-weights.toml` brackets the `paper` preset's PPO stage: each of its
    /// runs is the config `embed --config paper` trains π_s with, at the run's weight.
    #[test]
    fn the_paper_weights_sweep_trains_the_paper_presets_ppo_stage() {
        let path =
            Path::new(env!("CARGO_MANIFEST_DIR")).join("../../configs/sweep-paper-weights.toml");
        let sweep = Sweep::load(&path).unwrap();
        assert_eq!((sweep.points.len(), sweep.runs.len()), (4, 24));
        let (paper, _) = crate::experiment::ExperimentConfig::load("paper").unwrap();
        for run in &sweep.runs {
            let RunSpec::Train(cfg) = &run.spec else {
                panic!("a train sweep")
            };
            let stage = paper
                .ppo_run(&paper.source, cfg.seed, &cfg.weights)
                .unwrap();
            assert_eq!(**cfg, stage, "{}", run.dir.display());
        }
    }

    #[test]
    fn an_embed_sweep_runs_the_experiment_once_per_seed_on_each_source() {
        let sweep = load(
            "embed",
            "command = \"embed\"\nbase = \"quick\"\nenvs = [\"drive:turns\"]\n\
             figures = [\"weights.embedding.safety\"]\n[grid]\nmargin = [0.0, 0.1]\n",
        )
        .unwrap();
        assert_eq!(sweep.seeds, [0, 1, 2], "the preset's seeds");
        assert_eq!(sweep.runs.len(), 2 * 3);
        let RunSpec::Embed(cfg, text) = &sweep.runs[4].spec else {
            panic!("an embed sweep")
        };
        assert_eq!((cfg.seeds.as_slice(), cfg.margin), (&[1][..], 0.1));
        assert!(text.contains("margin = 0.1"));
        assert_eq!(sweep.points[0].name, "drive-turns__margin=0.0");
        let err = load(
            "embed-bad",
            "command = \"embed\"\nbase = \"quick\"\nfigures = [\"x\"]\n[grid]\n\"lppo.lppo.sigal\" = [\"loss\"]\n",
        )
        .expect_err("an unknown key");
        assert!(err.contains("sigal") && err.contains("sweep.toml"), "{err}");
    }
}
