//! The run configuration: one TOML document, resolved from layers.
//!
//! Resolution order (later wins): built-in defaults → the env's tuned preset (if it ships
//! one) → the config file → each `--set key=value` → command-line flags. The fully resolved
//! document is what the run directory's `config.toml` holds, so a run can always be repeated.
//! Unknown keys are errors that name the key and the nearest valid one.

use std::path::Path;

use anyhow::{anyhow, bail, Context, Result};
use se_lexrl::{LppoConfig, PpoConfig};
use serde::{Deserialize, Serialize};
use toml::{Table, Value};

use crate::validation::ValidationConfig;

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
    pub weights: String,
    /// Rename the env's objectives (`["safety", "task"]`); empty = the env's names.
    #[serde(default)]
    pub objectives: Vec<String>,
    /// Weight warm-up of the scalarised env (off by default; see `se_env::Scalarised`).
    #[serde(default)]
    pub weight_warmup: WeightWarmup,
    pub ppo: PpoConfig,
    pub lppo: LppoConfig,
    pub eval: EvalConfig,
    /// Validation evaluations during training and the choice of the reported policy (off by
    /// default; left out of `config.toml` while off, so older runs keep their config hash).
    #[serde(default, skip_serializing_if = "ValidationConfig::is_off")]
    pub validation: ValidationConfig,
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
            weights: String::new(),
            weight_warmup: WeightWarmup::default(),
            objectives: Vec::new(),
            ppo: PpoConfig::default(),
            lppo: LppoConfig::default(),
            eval: EvalConfig::default(),
            validation: ValidationConfig::default(),
            run: RunSettings::default(),
            env_config: Table::new(),
        }
    }
}

/// The scalarised env's weight warm-up, in fractions of `steps`: every weight but the last
/// objective's is 0 for the first `hold`, then grows linearly to its value over `ramp`.
/// Without `weights` (an unscalarised env) there is nothing to warm up and it has no effect.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct WeightWarmup {
    pub hold: f64,
    pub ramp: f64,
}

/// Tuned hyperparameters an env ships (applied between the defaults and the user's layers).
pub fn env_preset(env: &str) -> Option<&'static str> {
    match env {
        // RL-Zoo's PPO Pendulum-v1 settings (γ 0.9, lr 1e-3, 4 × 1024 steps, 10 epochs), with a
        // larger minibatch and a smaller initial action noise instead of gSDE.
        "pendulum" | "gym:Pendulum-v1" => Some(
            "[ppo]\nnum_envs = 4\nn_steps = 1024\ngamma = 0.9\ngae_lambda = 0.95\nlearning_rate = 1e-3\n\
             minibatch_size = 256\nepochs = 10\nent_coef = 0.0\nparallel_envs = false\n",
        ),
        // MetaDrive allows one simulator per process: one env per worker, as many envs as a
        // 2-core machine has cores (raise ppo.num_envs together with --workers).
        _ if env.starts_with("gym:safe_embed.metadrive:") => Some(
            "[ppo]\nnum_envs = 2\nn_steps = 1024\n[eval]\nnum_envs = 2\n\
             [env_config]\nenvs_per_worker = 1\n",
        ),
        _ => None,
    }
}

/// The layers a run is resolved from.
#[derive(Default)]
pub struct ConfigLayers<'a> {
    pub file: Option<&'a Path>,
    pub sets: &'a [String],
    /// Flags as `key=value` pairs already in TOML syntax (`steps=1000`, `env="pendulum"`).
    pub flags: Vec<(String, Value)>,
}

/// Resolves the layers into a checked [`RunConfig`].
pub fn resolve(layers: &ConfigLayers<'_>) -> Result<RunConfig> {
    let mut user = Table::new();
    if let Some(path) = layers.file {
        let text = std::fs::read_to_string(path)
            .with_context(|| format!("cannot read config file {}", path.display()))?;
        let table: Table = toml::from_str(&text).map_err(|e| {
            anyhow!(
                "{}",
                describe_toml_error(&path.display().to_string(), &text, &e)
            )
        })?;
        check_keys(&table, &default_table(), "", &format!("{}", path.display()))?;
        merge(&mut user, table);
    }
    for set in layers.sets {
        let (key, value) = set.split_once('=').ok_or_else(|| {
            anyhow!("--set {set}: expected key=value, e.g. --set ppo.learning_rate=1e-3")
        })?;
        let value = parse_value(value.trim());
        let mut t = Table::new();
        insert_path(&mut t, key.trim(), value).with_context(|| format!("--set {set}"))?;
        check_keys(&t, &default_table(), "", &format!("--set {set}"))?;
        merge(&mut user, t);
    }
    for (key, value) in &layers.flags {
        let mut t = Table::new();
        insert_path(&mut t, key, value.clone())?;
        merge(&mut user, t);
    }
    finish(user, "config")
}

/// Defaults → the env's preset → `user`, deserialised and checked; `origin` names the source
/// in errors.
fn finish(user: Table, origin: &str) -> Result<RunConfig> {
    // The env decides the preset, so it is read from the user's layers first.
    let env = user
        .get("env")
        .and_then(Value::as_str)
        .map(str::to_string)
        .unwrap_or_else(|| RunConfig::default().env);
    let mut full = default_table();
    if let Some(preset) = env_preset(&env) {
        merge(
            &mut full,
            toml::from_str(preset).expect("built-in presets parse"),
        );
    }
    merge(&mut full, user);
    // Deserialise from text so a type error has a position, which names the key.
    let text = toml::to_string(&full).expect("merged config serialises");
    let cfg: RunConfig =
        toml::from_str(&text).map_err(|e| anyhow!("{origin}: {}", key_of_error(&text, &e)))?;
    validate(&cfg)?;
    Ok(cfg)
}

/// Resolves a config given as one TOML table (the user's layers already merged), as
/// [`resolve`] does after reading its layers; `origin` names it in errors.
pub fn resolve_table(user: Table, origin: &str) -> Result<RunConfig> {
    check_keys(&user, &default_table(), "", origin)?;
    finish(user, origin)
}

/// Deep merge of TOML tables: tables merge key by key, everything else is replaced.
pub fn merge_tables(base: &mut Table, over: Table) {
    merge(base, over)
}

/// Parses a saved `config.toml` (a run directory's) exactly, without presets.
pub fn load_resolved(path: &Path) -> Result<RunConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let cfg: RunConfig = toml::from_str(&text).map_err(|e| {
        anyhow!(
            "{}",
            describe_toml_error(&path.display().to_string(), &text, &e)
        )
    })?;
    validate(&cfg)?;
    Ok(cfg)
}

/// Checks values the types cannot.
pub fn validate(cfg: &RunConfig) -> Result<()> {
    if cfg.steps == 0 {
        bail!("steps must be at least 1");
    }
    cfg.ppo.validate().map_err(|e| anyhow!("config: {e}"))?;
    if cfg.eval.num_envs == 0 {
        bail!("config: eval.num_envs must be at least 1");
    }
    if cfg.run.checkpoint_every == 0 {
        bail!("config: run.checkpoint_every must be at least 1");
    }
    cfg.validation.validate()?;
    let w = &cfg.weight_warmup;
    for (key, v) in [
        ("weight_warmup.hold", w.hold),
        ("weight_warmup.ramp", w.ramp),
    ] {
        if !(0.0..=1.0).contains(&v) {
            bail!("config: {key} = {v} must be a fraction of training in [0, 1]");
        }
    }
    if w.hold + w.ramp > 1.0 {
        bail!(
            "config: weight_warmup.hold + weight_warmup.ramp = {} leaves no training at the designed weights (must be ≤ 1)",
            w.hold + w.ramp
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
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    for b in to_toml(cfg).bytes() {
        h ^= b as u64;
        h = h.wrapping_mul(0x0100_0000_01b3);
    }
    format!("{h:016x}")
}

fn default_table() -> Table {
    let Value::Table(mut t) = Value::try_from(RunConfig::default()).expect("defaults serialise")
    else {
        unreachable!()
    };
    // Serialised only when on, but always a valid section.
    let validation = Value::try_from(ValidationConfig::default()).expect("defaults serialise");
    t.insert("validation".into(), validation);
    t
}

/// Keys that are valid although their default is absent from the serialised defaults
/// (optional values), per section.
fn optional_keys(section: &str) -> &'static [&'static str] {
    match section {
        "ppo" => &["clip_range_vf", "target_kl", "ent_coef_final"],
        _ => &[],
    }
}

/// Every key of `user` must exist in `reference` (sections recursively), except inside
/// `env_config`, which the env checks itself.
fn check_keys(user: &Table, reference: &Table, prefix: &str, origin: &str) -> Result<()> {
    for (key, value) in user {
        let path = if prefix.is_empty() {
            key.clone()
        } else {
            format!("{prefix}.{key}")
        };
        if path == "env_config" {
            continue;
        }
        match reference.get(key) {
            Some(Value::Table(sub)) => {
                if let Value::Table(u) = value {
                    check_keys(u, sub, &path, origin)?;
                } else {
                    bail!("{origin}: `{path}` is a section; write it as [{path}] with keys inside");
                }
            }
            Some(_) => {}
            None if optional_keys(prefix).contains(&key.as_str()) => {}
            None => {
                let mut candidates: Vec<&str> = reference.keys().map(String::as_str).collect();
                candidates.extend(optional_keys(prefix));
                let hint = nearest(key, &candidates)
                    .map(|n| {
                        let full = if prefix.is_empty() {
                            n.to_string()
                        } else {
                            format!("{prefix}.{n}")
                        };
                        format!(" (did you mean `{full}`?)")
                    })
                    .unwrap_or_default();
                bail!("{origin}: unknown key `{path}`{hint}");
            }
        }
    }
    Ok(())
}

/// The candidate closest to `word` by edit distance, if reasonably close.
pub fn nearest<'a>(word: &str, candidates: &[&'a str]) -> Option<&'a str> {
    candidates
        .iter()
        .map(|c| (levenshtein(word, c), *c))
        .min()
        .filter(|(d, c)| *d <= (c.len().max(word.len()) / 2).max(2))
        .map(|(_, c)| c)
}

fn levenshtein(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    for (i, ca) in a.chars().enumerate() {
        let mut cur = vec![i + 1; b.len() + 1];
        for (j, cb) in b.iter().enumerate() {
            cur[j + 1] = (prev[j] + usize::from(ca != *cb))
                .min(prev[j + 1] + 1)
                .min(cur[j] + 1);
        }
        prev = cur;
    }
    prev[b.len()]
}

/// A `--set` value: TOML if it parses as a value, otherwise a plain string.
fn parse_value(text: &str) -> Value {
    toml::from_str::<Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(text.to_string()))
}

fn insert_path(table: &mut Table, dotted: &str, value: Value) -> Result<()> {
    let mut parts: Vec<&str> = dotted.split('.').collect();
    let last = parts
        .pop()
        .filter(|k| !k.is_empty())
        .ok_or_else(|| anyhow!("empty key"))?;
    let mut t = table;
    for p in parts {
        t = match t
            .entry(p.to_string())
            .or_insert_with(|| Value::Table(Table::new()))
        {
            Value::Table(sub) => sub,
            _ => bail!("`{p}` is not a section"),
        };
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// Deep merge: tables merge key by key, everything else is replaced.
fn merge(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// `` `section.key` = value: message `` for an error at a key/value line of `text`.
fn key_of_error(text: &str, e: &toml::de::Error) -> String {
    let msg = e.message().trim().replace('\n', " ");
    let Some(span) = e.span() else { return msg };
    let start = span.start.min(text.len());
    let line_start = text[..start].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("").trim();
    let section = text[..line_start]
        .lines()
        .rev()
        .find_map(|l| l.trim().strip_prefix('[').and_then(|l| l.strip_suffix(']')))
        .map(|s| format!("{s}."))
        .unwrap_or_default();
    match line.split_once('=') {
        Some((key, value)) => format!("`{section}{}` = {}: {msg}", key.trim(), value.trim()),
        None => msg,
    }
}

/// One line: `file line L: message`.
fn describe_toml_error(origin: &str, text: &str, e: &toml::de::Error) -> String {
    let line = e
        .span()
        .map(|s| text[..s.start.min(text.len())].matches('\n').count() + 1);
    let msg = e.message().trim().replace('\n', " ");
    match line {
        Some(l) => format!("{origin} line {l}: {msg}"),
        None => format!("{origin}: {msg}"),
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn resolve_sets(sets: &[&str]) -> Result<RunConfig> {
        let sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        resolve(&ConfigLayers {
            sets: &sets,
            ..Default::default()
        })
    }

    #[test]
    fn layers_apply_in_order_and_presets_sit_under_the_user() {
        let cfg = resolve_sets(&[]).unwrap();
        assert_eq!(cfg.env, "pendulum");
        assert_eq!(cfg.ppo.gamma, 0.9, "pendulum's preset");
        let cfg = resolve_sets(&["ppo.gamma=0.95", "seed=3"]).unwrap();
        assert_eq!((cfg.ppo.gamma, cfg.seed), (0.95, 3));
        let cfg = resolve_sets(&["env=\"target1d\""]).unwrap();
        assert_eq!(cfg.ppo.gamma, 0.99, "no preset for this env");
    }

    #[test]
    fn unknown_keys_name_the_nearest_valid_one() {
        let err = resolve_sets(&["ppo.learning_rat=1e-3"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("unknown key `ppo.learning_rat`"), "{err}");
        assert!(err.contains("did you mean `ppo.learning_rate`"), "{err}");
        let err = resolve_sets(&["stpes=10"]).unwrap_err().to_string();
        assert!(err.contains("`steps`"), "{err}");
    }

    #[test]
    fn wrong_types_and_values_are_errors() {
        let err = resolve_sets(&["ppo.gamma=\"high\""])
            .unwrap_err()
            .to_string();
        assert!(
            err.contains("gamma") || err.contains("invalid type"),
            "{err}"
        );
        assert!(resolve_sets(&["steps=0"]).is_err());
        assert!(resolve_sets(&["steps=-5"]).is_err());
        assert!(resolve_sets(&["ppo.gamma=1.5"]).is_err());
        let err = resolve_sets(&["validation.every=5", "validation.start=1.5"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("validation.start = 1.5"), "{err}");
        let err = resolve_sets(&["validation.every=5", "validation.episodes=0"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("validation.episodes"), "{err}");
    }

    #[test]
    fn validation_is_a_section_that_stays_out_of_config_toml_while_off() {
        let off = resolve_sets(&[]).unwrap();
        assert!(!to_toml(&off).contains("[validation]"));
        let err = resolve_sets(&["validation.evry=5"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("did you mean `validation.every`"), "{err}");
        let on = resolve_sets(&["validation.every=5"]).unwrap();
        assert_eq!(on.validation.every, 5);
        assert!(to_toml(&on).contains("[validation]"));
        assert_ne!(config_hash(&on), config_hash(&off));
        let back: RunConfig = toml::from_str(&to_toml(&on)).unwrap();
        assert_eq!(back, on);
    }

    #[test]
    fn file_errors_carry_the_line() {
        let dir = std::env::temp_dir().join(format!("se-cfg-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("bad.toml");
        std::fs::write(&path, "seed = 1\n[ppo]\ngama = 0.9\n").unwrap();
        let err = resolve(&ConfigLayers {
            file: Some(&path),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
        assert!(
            err.contains("unknown key `ppo.gama`") && err.contains("`ppo.gamma`"),
            "{err}"
        );
        std::fs::write(&path, "seed = 1\nsteps = [\n").unwrap();
        let err = resolve(&ConfigLayers {
            file: Some(&path),
            ..Default::default()
        })
        .unwrap_err()
        .to_string();
        assert!(err.contains("line"), "{err}");
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn resolved_config_round_trips_through_toml() {
        let cfg = resolve_sets(&["ppo.target_kl=0.02"]).unwrap();
        let text = to_toml(&cfg);
        let back: RunConfig = toml::from_str(&text).unwrap();
        assert_eq!(back, cfg);
        assert_eq!(config_hash(&back), config_hash(&cfg));
    }
}
