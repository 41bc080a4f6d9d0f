//! Resolving a run's config from its layers, and reading a run directory's `config.toml`.
//!
//! Resolution order (later wins): built-in defaults → the env's tuned preset (its family
//! ships it, see [`crate::families`]) → the config file → each `--set key=value` → the
//! command-line flags ([`crate::flags`]). The fully resolved document is what the run
//! directory's `config.toml` holds, so a run can always be repeated. Unknown keys are errors
//! that name the key and the nearest valid one ([`crate::hints`]).

use std::path::Path;

use anyhow::{anyhow, Context, Result};
use toml::{Table, Value};

use crate::config::{check, RunConfig, SelectionConfig};
use crate::{families, hints};

/// The layers a run is resolved from, above the defaults and the env's preset.
#[derive(Default)]
pub struct ConfigLayers<'a> {
    pub file: Option<&'a Path>,
    pub sets: &'a [String],
    /// The command-line flags, as a TOML table ([`crate::flags::RunFlags::layer`]).
    pub flags: Table,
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
        check_keys(&table, &format!("{}", path.display()))?;
        merge_tables(&mut user, table);
    }
    for set in layers.sets {
        let (key, value) = set.split_once('=').ok_or_else(|| {
            anyhow!("--set {set}: expected key=value, e.g. --set ppo.learning_rate=1e-3")
        })?;
        let value = parse_value(value.trim());
        let mut t = Table::new();
        insert_path(&mut t, key.trim(), value).with_context(|| format!("--set {set}"))?;
        check_keys(&t, &format!("--set {set}"))?;
        merge_tables(&mut user, t);
    }
    merge_tables(&mut user, layers.flags.clone());
    finish(user, "config")
}

/// Resolves a config given as one TOML table (the user's layers already merged), as
/// [`resolve`] does after reading its layers; `origin` names it in errors.
pub fn resolve_table(user: Table, origin: &str) -> Result<RunConfig> {
    check_keys(&user, origin)?;
    finish(user, origin)
}

/// Parses a saved `config.toml` (a run directory's) exactly, without presets. One written
/// with the spellings of before the renames in [`RENAMED`] is read with the new ones (and means
/// the same run).
pub fn load_resolved(path: &Path) -> Result<RunConfig> {
    let text =
        std::fs::read_to_string(path).with_context(|| format!("cannot read {}", path.display()))?;
    let describe = |e: toml::de::Error| {
        anyhow!(
            "{}",
            describe_toml_error(&path.display().to_string(), &text, &e)
        )
    };
    let mut table: Table = toml::from_str(&text).map_err(describe)?;
    upgrade_saved(&mut table);
    let cfg: RunConfig = Value::Table(table).try_into().map_err(describe)?;
    check(&cfg)?;
    Ok(cfg)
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
    if let Some(preset) = families::preset(&env) {
        merge_tables(
            &mut full,
            toml::from_str(preset).expect("built-in presets parse"),
        );
    }
    merge_tables(&mut full, user);
    // Deserialise from text so a type error has a position, which names the key.
    let text = toml::to_string(&full).expect("merged config serialises");
    let mut cfg: RunConfig =
        toml::from_str(&text).map_err(|e| anyhow!("{origin}: {}", key_of_error(&text, &e)))?;
    cfg.lppo = cfg.lppo.without_unread_keys();
    check(&cfg)?;
    (families::family_of(&cfg.env)?.check_env_config)(&cfg.env_config)?;
    Ok(cfg)
}

/// Deep merge of TOML tables: tables merge key by key, everything else is replaced.
pub fn merge_tables(base: &mut Table, over: Table) {
    for (k, v) in over {
        match (base.get_mut(&k), v) {
            (Some(Value::Table(b)), Value::Table(o)) => merge_tables(b, o),
            (_, v) => {
                base.insert(k, v);
            }
        }
    }
}

/// Sets `dotted` (`ppo.gamma`) in `table`, creating sections on the way.
pub fn insert_path(table: &mut Table, dotted: &str, value: Value) -> Result<()> {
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
            _ => anyhow::bail!("`{p}` is not a section"),
        };
    }
    t.insert(last.to_string(), value);
    Ok(())
}

/// The defaults as a TOML table: the reference every user key is checked against.
fn default_table() -> Table {
    let Value::Table(mut t) = Value::try_from(RunConfig::default()).expect("defaults serialise")
    else {
        unreachable!()
    };
    // Serialised only when on, but always a valid section.
    let selection = Value::try_from(SelectionConfig::default()).expect("defaults serialise");
    t.insert("selection".into(), selection);
    t
}

/// Keys that are valid although their default is absent from the serialised defaults
/// (optional values), per section.
fn optional_keys(section: &str) -> &'static [&'static str] {
    match section {
        "" => &["allow_negative_weights"],
        "ppo" => &["clip_range_vf", "target_kl", "ent_coef_final"],
        "selection" => &["training_env"],
        "lppo" => &["cost_limit", "mean_action_envs"],
        _ => &[],
    }
}

/// Keys renamed since earlier versions, `(old, new)`: `[validation]` is best-policy
/// selection, and the two warm-ups (PPO's `[weight_warmup]`, LPPO's `lppo.warmup_hold` and
/// `lppo.warmup_ramp`) are one `[warmup]`. A run directory's `config.toml` with an old spelling
/// is read with the new one ([`load_resolved`]); a config the user writes with one is an error
/// that names the new spelling.
pub const RENAMED: &[(&str, &str)] = &[
    ("validation", "selection"),
    ("weight_warmup", "warmup"),
    ("lppo.warmup_hold", "warmup.hold"),
    ("lppo.warmup_ramp", "warmup.ramp"),
];

fn lookup<'a>(table: &'a Table, dotted: &str) -> Option<&'a Value> {
    let (head, rest) = match dotted.split_once('.') {
        Some((h, r)) => (h, Some(r)),
        None => (dotted, None),
    };
    let v = table.get(head)?;
    match rest {
        None => Some(v),
        Some(r) => lookup(v.as_table()?, r),
    }
}

/// Rewrites a saved config's old spellings ([`RENAMED`]) into the new ones. The warm-up a
/// saved run used is the one its algorithm read: `[lppo]`'s for LPPO, `[weight_warmup]` for
/// PPO (each algorithm ignored the other's).
fn upgrade_saved(t: &mut Table) {
    if let Some(v) = t.remove("validation") {
        t.entry("selection").or_insert(v);
    }
    let ppo_warmup = t.remove("weight_warmup");
    let mut lppo_warmup = Table::new();
    if let Some(Value::Table(lppo)) = t.get_mut("lppo") {
        for (old, new) in [("warmup_hold", "hold"), ("warmup_ramp", "ramp")] {
            if let Some(v) = lppo.remove(old) {
                lppo_warmup.insert(new.into(), v);
            }
        }
    }
    if t.contains_key("warmup") {
        return;
    }
    let warmup = if t.get("algo").and_then(Value::as_str) == Some("lppo") {
        Some(Value::Table(lppo_warmup))
    } else {
        ppo_warmup
    };
    if let Some(w) = warmup {
        t.insert("warmup".into(), w);
    }
}

/// Every key of `user` is a known one (an old spelling names its new one); `[env_config]` is
/// checked by the env's family.
fn check_keys(user: &Table, origin: &str) -> Result<()> {
    for (old, new) in RENAMED {
        if lookup(user, old).is_some() {
            anyhow::bail!("{origin}: `{old}` is now called `{new}`; rename it");
        }
    }
    hints::check_keys(
        user,
        &default_table(),
        optional_keys,
        &["env_config"],
        origin,
    )
}

/// A `--set` value: TOML if it parses as a value, otherwise a plain string.
fn parse_value(text: &str) -> Value {
    toml::from_str::<Table>(&format!("v = {text}"))
        .ok()
        .and_then(|mut t| t.remove("v"))
        .unwrap_or_else(|| Value::String(text.to_string()))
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
    use crate::config::{config_hash, to_toml};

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

    /// The constraint rule's newer keys are in a constraint-rule run's `config.toml`; another
    /// rule's leaves them out (they change nothing there), so its config and hash are what
    /// they were before the keys existed.
    #[test]
    fn keys_only_the_constraint_rule_reads_are_left_out_for_other_rules() {
        let constraint = to_toml(&resolve_sets(&["algo=\"lppo\"", "env=\"lex-grid\""]).unwrap());
        assert!(
            constraint.contains("discounted_estimate = true"),
            "{constraint}"
        );
        assert!(constraint.contains("interval_from_batches = true"));
        assert!(constraint.contains("runaway_restart = true"));
        assert!(constraint.contains("task_avoiding_check = true"));
        assert!(constraint.contains("fresh_lr_restart = true"));
        assert!(constraint.contains("hold_while_dominated = true"));
        assert!(constraint.contains("unsettled_interval = true"));
        assert!(constraint.contains("no_restart_when_dominated = true"));
        assert!(constraint.contains("report_unconverged = true"));
        assert!(constraint.contains("unconverged_lr_restart = true"));
        assert!(constraint.contains("outcome_rate = true"));
        assert!(constraint.contains("unfinished_probe_bound = true"));
        assert!(constraint.contains("noise_margin = true"));
        assert!(constraint.contains("extend_drifting_probe = true"));
        assert!(constraint.contains("mean_action_estimate = true"));
        assert!(constraint.contains("hold_while_no_better = true"));
        assert!(constraint.contains("unfinished_lr_budget = true"));
        assert!(constraint.contains("mean_action_narrower = true"));
        assert!(constraint.contains("mean_action_dominant_floor = true"));
        assert!(constraint.contains("mean_action_preferred_floor = true"));
        assert!(constraint.contains("mean_action_slow_s_bound = true"));
        assert!(constraint.contains("mean_action_few_episodes_floor = true"));
        assert!(constraint.contains("floored_lr_budget = true"));
        assert!(constraint.contains("floored_from_probe = true"));
        let frontier = resolve_sets(&[
            "algo=\"lppo\"",
            "env=\"lex-grid\"",
            "lppo.signal=\"frontier\"",
        ])
        .unwrap();
        assert!(!frontier.lppo.discounted_estimate && !frontier.lppo.interval_from_batches);
        assert!(!frontier.lppo.runaway_restart && !frontier.lppo.task_avoiding_check);
        assert!(!frontier.lppo.fresh_lr_restart && !frontier.lppo.hold_while_dominated);
        assert!(!frontier.lppo.unsettled_interval);
        assert!(!frontier.lppo.no_restart_when_dominated && !frontier.lppo.report_unconverged);
        assert!(!frontier.lppo.unconverged_lr_restart);
        assert!(!frontier.lppo.unsettled_interval && !frontier.lppo.outcome_rate);
        assert!(!frontier.lppo.unfinished_probe_bound && !frontier.lppo.noise_margin);
        assert!(!frontier.lppo.extend_drifting_probe);
        assert!(!frontier.lppo.mean_action_estimate);
        assert!(!frontier.lppo.hold_while_no_better);
        assert!(!frontier.lppo.unfinished_lr_budget);
        assert!(!frontier.lppo.mean_action_narrower);
        assert!(!frontier.lppo.mean_action_dominant_floor);
        assert!(!frontier.lppo.mean_action_preferred_floor);
        assert!(!frontier.lppo.mean_action_slow_s_bound);
        assert!(!frontier.lppo.mean_action_few_episodes_floor);
        assert!(!frontier.lppo.floored_lr_budget);
        assert!(!frontier.lppo.floored_from_probe);
        let text = to_toml(&frontier);
        assert!(!text.contains("discounted_estimate") && !text.contains("interval_from_batches"));
        assert!(!text.contains("runaway_restart") && !text.contains("task_avoiding_check"));
        assert!(!text.contains("fresh_lr_restart") && !text.contains("hold_while_dominated"));
        assert!(!text.contains("unsettled_interval"));
        assert!(
            !text.contains("no_restart_when_dominated") && !text.contains("report_unconverged")
        );
        assert!(!text.contains("unconverged_lr_restart"));
        assert!(!text.contains("unsettled_interval") && !text.contains("outcome_rate"));
        assert!(!text.contains("unfinished_probe_bound") && !text.contains("noise_margin"));
        assert!(!text.contains("extend_drifting_probe"));
        assert!(!text.contains("mean_action_estimate"));
        assert!(!text.contains("hold_while_no_better"));
        assert!(!text.contains("unfinished_lr_budget"));
        assert!(!text.contains("mean_action_narrower"));
        assert!(!text.contains("mean_action_dominant_floor"));
        assert!(!text.contains("mean_action_preferred_floor"));
        assert!(!text.contains("mean_action_slow_s_bound"));
        assert!(!text.contains("mean_action_few_episodes_floor"));
        assert!(!text.contains("floored_lr_budget"));
        assert!(!text.contains("floored_from_probe"));
    }

    /// `lppo.mean_action_envs` (experimental, 0 by default) is a valid key although its
    /// default is left out of `config.toml`, and a set value is written.
    #[test]
    fn mean_action_envs_is_written_only_when_set() {
        let default = to_toml(&resolve_sets(&["algo=\"lppo\"", "env=\"lex-grid\""]).unwrap());
        assert!(!default.contains("mean_action_envs"), "{default}");
        let set = resolve_sets(&[
            "algo=\"lppo\"",
            "env=\"lex-grid\"",
            "lppo.mean_action_envs=1",
        ])
        .unwrap();
        assert_eq!(set.lppo.mean_action_envs, 1);
        assert!(to_toml(&set).contains("mean_action_envs = 1"));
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
        let err = resolve_sets(&["selection.every=5", "selection.start=1.5"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("selection.start = 1.5"), "{err}");
        let err = resolve_sets(&["selection.every=5", "selection.episodes=0"])
            .unwrap_err()
            .to_string();
        assert!(err.contains("selection.episodes"), "{err}");
    }

    #[test]
    fn selection_is_a_section_that_stays_out_of_config_toml_while_off() {
        let off = resolve_sets(&[]).unwrap();
        assert!(!to_toml(&off).contains("[selection]"));
        let err = resolve_sets(&["selection.evry=5"]).unwrap_err().to_string();
        assert!(err.contains("did you mean `selection.every`"), "{err}");
        let on = resolve_sets(&["selection.every=5"]).unwrap();
        assert_eq!(on.selection.every, 5);
        assert!(to_toml(&on).contains("[selection]"));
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

    #[test]
    fn old_spellings_are_refused_with_their_new_name() {
        for (set, new) in [
            (
                "validation.every=2",
                "`validation` is now called `selection`",
            ),
            (
                "weight_warmup.hold=0.2",
                "`weight_warmup` is now called `warmup`",
            ),
            (
                "lppo.warmup_ramp=0.2",
                "`lppo.warmup_ramp` is now called `warmup.ramp`",
            ),
        ] {
            let err = resolve_sets(&[set]).unwrap_err().to_string();
            assert!(err.contains(new), "{set}: {err}");
        }
    }

    #[test]
    fn run_directories_written_with_the_old_spellings_still_load() {
        let dir = std::env::temp_dir().join(format!("se-legacy-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("config.toml");
        // An LPPO run used `[lppo]`'s warm-up and ignored `[weight_warmup]`; PPO the other way.
        let lppo = resolve_sets(&[
            "algo=\"lppo\"",
            "env=\"lex-grid\"",
            "selection.every=3",
            "warmup.hold=0.2",
            "warmup.ramp=0.3",
        ])
        .unwrap();
        let old = to_toml(&lppo)
            .replace("[selection]", "[validation]")
            .replace(
                "[warmup]\nhold = 0.2\nramp = 0.3\n",
                "[weight_warmup]\nhold = 0.5\nramp = 0.5\n",
            )
            .replace("[lppo]\n", "[lppo]\nwarmup_hold = 0.2\nwarmup_ramp = 0.3\n");
        assert!(
            old.contains("[validation]") && old.contains("warmup_hold"),
            "{old}"
        );
        std::fs::write(&path, &old).unwrap();
        assert_eq!(load_resolved(&path).unwrap(), lppo);
        let ppo = resolve_sets(&[
            "env=\"lex-grid\"",
            "weights=\"safety=2,task=1\"",
            "warmup.hold=0.1",
        ])
        .unwrap();
        let old = to_toml(&ppo)
            .replace("[warmup]", "[weight_warmup]")
            .replace("[lppo]\n", "[lppo]\nwarmup_hold = 0.7\nwarmup_ramp = 0.0\n");
        std::fs::write(&path, &old).unwrap();
        assert_eq!(load_resolved(&path).unwrap(), ppo);
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
