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

/// Approximate Embedding's search (`[ae]`, [`crate::search`]).
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct AeConfig {
    /// The precision: the search narrows the bracket as far as a bisection of this many
    /// probes would (with `parallel = 1` it is that bisection).
    pub probes: usize,
    pub lo: f64,
    pub hi: f64,
    /// Seeds each probe trains with; empty = the experiment's seeds.
    pub seeds: Vec<u64>,
    /// Probes trained at once in each round of the search (`parallel + 1`-ary): 1 = the
    /// bisection; 0 = as many as `jobs` has room for (`jobs / probe seeds`, at least 1), so
    /// the answer then depends on the machine unless `jobs` is set.
    pub parallel: usize,
}

impl Default for AeConfig {
    fn default() -> Self {
        AeConfig {
            probes: 6,
            lo: 0.1,
            hi: 100.0,
            seeds: Vec::new(),
            parallel: 1,
        }
    }
}

/// Transfer of the finished policies to further envs (`[transfer]`): π_r and π_s are
/// evaluated on `source`, π_g on `generalisation`, each per seed, beside their native
/// evaluation; with `[transfer.finetune]` π_s and π_g then train a little on those envs
/// (PPO with the embedding weights, starting from their networks) and are evaluated again.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct TransferConfig {
    /// Where π_r and π_s are evaluated (e.g. `gym:safe_embed.metadrive:Turns-v0`).
    pub source: String,
    /// Where π_g is evaluated; none = π_g is not transferred.
    #[serde(default)]
    pub generalisation: Option<String>,
    /// Episodes per seed and policy on each transfer env; none = `[eval] episodes`.
    #[serde(default)]
    pub episodes: Option<usize>,
    /// A run-config fragment for the fine-tunes (any key of a run config, `steps` required),
    /// layered over the transfer env's preset and `[ppo]`; absent = no fine-tune.
    #[serde(default)]
    pub finetune: Option<Table>,
}

impl TransferConfig {
    /// `(policy, env)` of every transfer evaluation: `reference` and `scalarised` on `source`,
    /// `generalised` on `generalisation` when both it and the experiment's own exist.
    pub fn targets(&self, has_generalisation: bool) -> Vec<(&'static str, &str)> {
        let mut t = vec![
            ("reference", self.source.as_str()),
            ("scalarised", self.source.as_str()),
        ];
        if let (true, Some(g)) = (has_generalisation, &self.generalisation) {
            t.push(("generalised", g.as_str()));
        }
        t
    }
}

/// Constrained-RL baselines (`[baselines]`), trained per seed on the source env with the PPO
/// stages' fragment (`[ppo]`: the same budget and settings as π_s) and evaluated beside π_r,
/// π_s and π_g: PPO on the task alone, and PPO-Lagrangian (`lppo.signal = "lagrangian"`,
/// `crates/lexrl/src/lagrange/lagrangian.rs`) keeping every higher priority's episode cost
/// (its negated return) under `cost_limit`. The task is the lowest priority of `[lppo.lppo]
/// order`, which the section needs.
#[derive(Clone, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields, default)]
pub struct BaselinesConfig {
    /// PPO on the task alone (every higher priority weighted 0).
    pub task_alone: bool,
    /// PPO-Lagrangian at `cost_limit`.
    pub lagrangian: bool,
    /// The largest mean episode cost PPO-Lagrangian allows (OmniSafe: 25).
    pub cost_limit: f64,
    /// The multiplier PPO-Lagrangian starts from (OmniSafe: 0.001).
    pub lambda_init: f64,
    /// The multiplier's learning rate per update (OmniSafe: 0.035 per epoch).
    pub lambda_lr: f64,
}

impl Default for BaselinesConfig {
    fn default() -> Self {
        BaselinesConfig {
            task_alone: true,
            lagrangian: true,
            cost_limit: 25.0,
            lambda_init: 0.001,
            lambda_lr: 0.035,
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
    /// Cores' worth of jobs (trainings, evaluations) run at once; 0 = [`Self::jobs`]'s
    /// default. Each job is deterministic on its own, so this changes wall time only; stage
    /// wall times in the cost table are each run's own.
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
    /// Evaluation (and an optional fine-tune) of the finished policies on further envs.
    #[serde(default)]
    pub transfer: Option<TransferConfig>,
    /// Constrained-RL baselines on the source env (absent: none).
    #[serde(default)]
    pub baselines: Option<BaselinesConfig>,
    /// Where the jobs run (`crate::executor::settings`); none: this process.
    #[serde(default)]
    pub executor: Option<crate::executor::settings::ExecutorConfig>,
}

/// The names of the built-in presets.
pub const PRESETS: &[&str] = &[
    "quick",
    "paper",
    "three",
    "paper-metadrive",
    "safety-velocity",
];

/// The presets shipped in `configs/`, built into the binary.
pub fn builtin(name: &str) -> Option<&'static str> {
    match name {
        "quick" => Some(include_str!("../../../configs/quick.toml")),
        "paper" => Some(include_str!("../../../configs/paper.toml")),
        "three" => Some(include_str!("../../../configs/three.toml")),
        "paper-metadrive" => Some(include_str!("../../../configs/paper-metadrive.toml")),
        "safety-velocity" => Some(include_str!("../../../configs/safety-velocity.toml")),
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
    /// Replace `[ae] parallel`, the probes per round of AE's search (`approx --parallel`).
    pub ae_parallel: Option<usize>,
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
        if let Some(k) = overrides.ae_parallel {
            cfg.ae.parallel = k;
            text.push_str(&format!("# --parallel {k}\n"));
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
            bail!(
                "experiment config `{name_or_path}`: no such file, and not a preset ({})",
                PRESETS.join(", ")
            );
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
        if let Some(b) = &self.baselines {
            let context = |e: anyhow::Error| anyhow!("`[baselines]`: {e:#}");
            if b.task_alone {
                self.task_alone_run(seed).map_err(context)?;
            }
            if b.lagrangian {
                self.lagrangian_run(seed).map_err(context)?;
            }
        }
        self.check_transfer()
    }

    /// The priority order `[baselines]` reads its task and costs from: `[lppo.lppo] order`.
    fn baseline_order(&self) -> Result<Vec<String>> {
        let order: Vec<String> = self.lppo_run(self.seeds[0])?.lppo.order;
        if order.len() < 2 {
            bail!(
                "`[baselines]` needs `[lppo.lppo] order` to name the costs and the task (the lowest priority), e.g. order = [\"safety\", \"task\"]"
            );
        }
        Ok(order)
    }

    /// The PPO-on-the-task-alone baseline's run config for `seed`: `[ppo]` on the source env
    /// with weight 1 on the lowest priority and 0 on the others.
    pub fn task_alone_run(&self, seed: u64) -> Result<RunConfig> {
        let order = self.baseline_order()?;
        let task = order.last().expect("two objectives or more");
        let weights = Weights::parse(&format!("{task}=1"))
            .map_err(|e| anyhow!("`[lppo.lppo] order`'s task `{task}`: {e}"))?;
        self.ppo_run(&self.source, seed, &weights)
    }

    /// The PPO-Lagrangian baseline's run config for `seed`: `[ppo]` on the source env, trained
    /// by LPPO with the Lagrangian rule at `[baselines]`' cost limit.
    pub fn lagrangian_run(&self, seed: u64) -> Result<RunConfig> {
        let b = self
            .baselines
            .clone()
            .ok_or_else(|| anyhow!("no `[baselines]` section"))?;
        let order = self.baseline_order()?;
        let mut lppo = Table::new();
        lppo.insert("signal".into(), Value::String("lagrangian".into()));
        lppo.insert("cost_limit".into(), Value::Float(b.cost_limit));
        lppo.insert("lambda_init".into(), Value::Float(b.lambda_init));
        lppo.insert("eta".into(), Value::Float(b.lambda_lr));
        lppo.insert(
            "floor".into(),
            Value::Array(vec![Value::Float(0.0); order.len() - 1]),
        );
        lppo.insert(
            "order".into(),
            Value::Array(order.into_iter().map(Value::String).collect()),
        );
        let mut fragment = self.ppo.clone();
        let mut over = Table::new();
        over.insert("lppo".into(), Value::Table(lppo));
        merge_tables(&mut fragment, over);
        self.run(&fragment, "lppo", &self.source, seed, None)
    }

    /// `[transfer]`: its envs resolve (a native one is built once), its episodes are within
    /// bounds, and its fine-tune fragment resolves on each env it trains on.
    fn check_transfer(&self) -> Result<()> {
        let Some(t) = &self.transfer else {
            return Ok(());
        };
        if t.episodes == Some(0) {
            bail!("`transfer.episodes` must be at least 1");
        }
        let seed = self.seeds[0];
        let lppo = self.lppo_run(seed)?;
        for (_, env) in t.targets(true) {
            let context = |e: anyhow::Error| anyhow!("`[transfer]` env `{env}`: {e:#}");
            let target = se_run::registry::config_for_env(&lppo, env).map_err(context)?;
            let mut probe = target.clone();
            probe.eval.episodes = self.transfer_episodes();
            se_run::config::check(&probe).map_err(context)?;
            // A native env is cheap to build: a scenario that does not exist fails now. A
            // Python env is opened once before any training (`pipeline::probe_transfer_envs`).
            if !se_run::families::runs_in_workers(env) {
                se_run::registry::make_eval_vec_env(env, 1, &target).map_err(context)?;
            }
        }
        if t.finetune.is_some() {
            for (policy, env) in t.targets(true).into_iter().skip(1) {
                self.finetune_run(env, seed, &Weights::default())
                    .map_err(|e| anyhow!("`[transfer.finetune]` of {policy} on `{env}`: {e:#}"))?;
            }
        }
        Ok(())
    }

    /// Episodes per seed and policy on a transfer env.
    pub fn transfer_episodes(&self) -> usize {
        self.transfer
            .as_ref()
            .and_then(|t| t.episodes)
            .unwrap_or(self.eval.episodes)
    }

    /// The fine-tune's run config on the transfer env `env`: PPO scalarised with `weights`, the
    /// env's preset, then `[transfer.finetune]` (the native `[ppo]` fragment does not apply: its
    /// sizes are the native simulator's); evaluated on `transfer.episodes`. The experiment's
    /// `[env_config]` carries over only to an env of the source's family.
    pub fn finetune_run(&self, env: &str, seed: u64, weights: &Weights) -> Result<RunConfig> {
        let fragment = self
            .transfer
            .as_ref()
            .and_then(|t| t.finetune.clone())
            .ok_or_else(|| anyhow!("no `[transfer.finetune]` section"))?;
        if !fragment.contains_key("steps") {
            bail!("`[transfer.finetune]` must set `steps` (the fine-tune's env steps per seed)");
        }
        let family = |e: &str| se_run::families::family_of(e).map(|f| f.name);
        let env_config = if family(env)? == family(&self.source)? {
            self.env_config.clone()
        } else {
            se_run::families::adopted_env_config(env, &self.env_config)
        };
        let mut t = Table::new();
        t.insert("env_config".into(), Value::Table(env_config));
        merge_tables(&mut t, fragment);
        let origin = format!("experiment `{}`, [transfer.finetune]", self.name);
        let mut cfg = self.stage_table(t, "ppo", env, seed, Some(weights), &origin)?;
        cfg.eval.episodes = self.transfer_episodes();
        Ok(cfg)
    }

    /// Cores' worth of jobs run at once: `jobs`, or by default as many as a stage has seeds and
    /// at least one per core. A stage's seeds then run together (the OS shares the cores among
    /// them when there are more seeds than cores) and finish together, so no core waits at the
    /// step after the stage that needs all of them (the weights, a probe's verdict) while a
    /// last seed trains alone.
    /// On a Ray cluster the same rule runs on the cluster's CPUs (`executor::ray::CpuShare`,
    /// from [`Self::side_by_side`]; `jobs` describes this machine and is not used there).
    pub fn jobs(&self) -> usize {
        if self.jobs != 0 {
            return self.jobs;
        }
        let cores = std::thread::available_parallelism().map_or(1, |n| n.get());
        cores.max(self.side_by_side())
    }

    /// The jobs a stage wants at once: its seeds (the LPPO and PPO stages', or AE's probes').
    pub fn side_by_side(&self) -> usize {
        self.seeds.len().max(self.ae_seeds().len())
    }

    /// Probes per round of the AE search: `[ae] parallel`, or for 0 as many as `job_limit`
    /// cores have room for (`jobs` locally; on Ray the same rule on the cluster's CPUs:
    /// `StageContext::job_limit`).
    pub fn ae_parallel(&self, job_limit: usize) -> usize {
        match self.ae.parallel {
            0 => (job_limit / self.ae_seeds().len().max(1)).max(1),
            n => n,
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
        t.insert("env_config".into(), Value::Table(self.env_config.clone()));
        merge_tables(&mut t, fragment.clone());
        let origin = format!("experiment `{}`, [{algo}] stage", self.name);
        self.stage_table(t, algo, env, seed, weights, &origin)
    }

    /// `fragment` with the experiment's `[eval]` under it and the stage's algorithm, env, seed
    /// and weights over it, resolved.
    fn stage_table(
        &self,
        fragment: Table,
        algo: &str,
        env: &str,
        seed: u64,
        weights: Option<&Weights>,
        origin: &str,
    ) -> Result<RunConfig> {
        let mut t = Table::new();
        let mut eval = Table::new();
        eval.insert("episodes".into(), Value::Integer(self.eval.episodes as i64));
        eval.insert(
            "deterministic".into(),
            Value::Boolean(self.eval.deterministic),
        );
        t.insert("eval".into(), Value::Table(eval));
        merge_tables(&mut t, fragment);
        // The stage decides these, whatever the fragment says.
        t.insert("algo".into(), Value::String(algo.into()));
        t.insert("env".into(), Value::String(env.into()));
        t.insert("seed".into(), Value::Integer(seed as i64));
        t.insert(
            "weights".into(),
            Value::String(weights.map_or("", Weights::as_text).into()),
        );
        resolve_table(t, origin)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small valid experiment with `extra` appended (a `[transfer]` section).
    fn with(extra: &str) -> String {
        format!(
            "name = \"t\"\nsource = \"drive:turns\"\ngeneralisation = \"drive:turns-wide\"\n\
             seeds = [0]\n[lppo]\nsteps = 4096\n[ppo]\nsteps = 4096\n{extra}"
        )
    }

    /// Loads `text` from a file of its own; the error text if it is refused.
    fn load_err(name: &str, text: &str) -> String {
        let path =
            std::env::temp_dir().join(format!("se-experiment-{name}-{}.toml", std::process::id()));
        std::fs::write(&path, text).unwrap();
        let result = ExperimentConfig::load(path.to_str().unwrap());
        std::fs::remove_file(&path).ok();
        match result {
            Ok(_) => panic!("{name}: accepted"),
            Err(e) => format!("{e:#}"),
        }
    }

    #[test]
    fn a_transfer_section_is_checked_before_anything_runs() {
        let ok = with(
            "[transfer]\nsource = \"gym:safe_embed.metadrive:Turns-v0\"\n\
             generalisation = \"drive:turns-wide\"\nepisodes = 3\n",
        );
        let cfg: ExperimentConfig = toml::from_str(&ok).unwrap();
        cfg.check().unwrap();
        assert_eq!(cfg.transfer_episodes(), 3);
        let cases = [
            (
                "unknown-key",
                "[transfer]\nsource = \"drive:turns\"\nepisdes = 3\n",
                "episdes",
            ),
            (
                "no-source",
                "[transfer]\ngeneralisation = \"drive:turns\"\n",
                "source",
            ),
            (
                "bad-family",
                "[transfer]\nsource = \"gmy:Turns-v0\"\n",
                "unknown env `gmy:Turns-v0`",
            ),
            (
                "bad-scenario",
                "[transfer]\nsource = \"drive:turnz\"\n",
                "turnz",
            ),
            (
                "zero-episodes",
                "[transfer]\nsource = \"drive:turns\"\nepisodes = 0\n",
                "transfer.episodes",
            ),
            (
                "finetune-without-steps",
                "[transfer]\nsource = \"drive:turns\"\n[transfer.finetune]\nppo.epochs = 2\n",
                "`[transfer.finetune]` must set `steps`",
            ),
            (
                "finetune-bad-key",
                "[transfer]\nsource = \"drive:turns\"\n[transfer.finetune]\nsteps = 2048\n\
                 [transfer.finetune.ppo]\nlearning_rat = 1e-4\n",
                "ppo.learning_rate",
            ),
        ];
        for (name, extra, needle) in cases {
            let err = load_err(name, &with(extra));
            assert!(err.contains(needle), "{name}: `{needle}` not in: {err}");
            assert_eq!(err.lines().count(), 1, "{name}: one line: {err}");
        }
    }

    #[test]
    fn baselines_need_the_priority_order_and_train_with_the_ppo_stages_budget() {
        let err = load_err("baselines-no-order", &with("[baselines]\n"));
        assert!(
            err.contains("`[baselines]` needs `[lppo.lppo] order`"),
            "{err}"
        );
        let cfg: ExperimentConfig = toml::from_str(&with(
            "[baselines]\ncost_limit = 10.0\n[lppo.lppo]\norder = [\"safety\", \"task\"]\n",
        ))
        .unwrap();
        cfg.check().unwrap();
        let alone = cfg.task_alone_run(3).unwrap();
        assert_eq!(
            (alone.algo.name(), alone.steps, alone.seed),
            ("ppo", 4096, 3)
        );
        assert_eq!(alone.weights.as_text(), "task=1");
        let lag = cfg.lagrangian_run(3).unwrap();
        assert_eq!((lag.algo.name(), lag.steps, lag.seed), ("lppo", 4096, 3));
        assert_eq!(lag.lppo.signal, se_lexrl::Signal::Lagrangian);
        assert_eq!(lag.lppo.cost_limit, Some(10.0));
        assert_eq!(lag.lppo.floor, vec![0.0]);
        assert_eq!((lag.lppo.lambda_init, lag.lppo.eta), (0.001, 0.035));
        assert!(lag.weights.is_empty());
    }

    #[test]
    fn the_unknown_key_error_names_its_line() {
        let err = load_err(
            "line",
            &with("[transfer]\nsource = \"drive:turns\"\nepisdes = 3\n"),
        );
        assert!(err.contains("line 11"), "{err}");
        assert!(
            err.contains("`episodes`"),
            "the valid keys are listed: {err}"
        );
    }

    #[test]
    fn a_finetune_runs_on_the_transfer_envs_preset_not_the_native_stages_sizes() {
        let cfg: ExperimentConfig = toml::from_str(&with(
            "[env_config]\nsoft_terms = \"paper\"\n[ppo.ppo]\nnum_envs = 16\n\
             [transfer]\nsource = \"gym:safe_embed.metadrive:Turns-v0\"\nepisodes = 5\n\
             [transfer.finetune]\nsteps = 2048\n[transfer.finetune.ppo]\nlearning_rate = 1e-4\n",
        ))
        .unwrap();
        cfg.check().unwrap();
        let w = Weights::parse("safety=2,task=1").unwrap();
        let run = cfg
            .finetune_run("gym:safe_embed.metadrive:Turns-v0", 3, &w)
            .unwrap();
        assert_eq!((run.steps, run.seed, run.eval.episodes), (2048, 3, 5));
        assert_eq!(run.ppo.num_envs, 2, "the MetaDrive preset's envs");
        assert_eq!(run.ppo.learning_rate, 1e-4);
        assert_eq!(run.weights.as_text(), w.as_text());
        assert!(
            !run.env_config.contains_key("soft_terms"),
            "{:?}",
            run.env_config
        );
        // On a native env of the source's family the shared settings carry over.
        let native = cfg.finetune_run("drive:turns-wide", 3, &w).unwrap();
        assert!(native.env_config.contains_key("soft_terms"));
        // The penalty form of the soft terms reaches MetaDrive as its adapter's keyword.
        let penalty: ExperimentConfig = toml::from_str(&with(
            "[env_config]\nsoft_terms = \"penalty\"\n\
             [transfer]\nsource = \"gym:safe_embed.metadrive:Turns-v0\"\n\
             [transfer.finetune]\nsteps = 2048\n",
        ))
        .unwrap();
        let run = penalty
            .finetune_run("gym:safe_embed.metadrive:Turns-v0", 3, &w)
            .unwrap();
        assert_eq!(
            run.env_config["env_kwargs"]["soft_terms"].as_str(),
            Some("penalty")
        );
        assert_eq!(run.env_config["envs_per_worker"].as_integer(), Some(1));
    }

    #[test]
    fn paper_metadrive_is_paper_with_transfer_a_randomised_car_metadrives_edge_no_entropy_bonus_and_robust_selection(
    ) {
        let (paper, _) = ExperimentConfig::load("paper").unwrap();
        let (md, _) = ExperimentConfig::load("paper-metadrive").unwrap();
        let t = md.transfer.clone().expect("a [transfer] section");
        assert_eq!(t.source, "gym:safe_embed.metadrive:Turns-v0");
        assert_eq!(
            t.generalisation.as_deref(),
            Some("gym:safe_embed.metadrive:TurnsWide-v0")
        );
        assert_eq!(md.transfer_episodes(), 100);
        assert_eq!(md.name, "paper-metadrive");
        let mut env_config = md.env_config.clone();
        assert!(
            env_config.remove("vehicle_randomisation").is_some(),
            "paper-metadrive trains on a randomised car"
        );
        assert_eq!(
            env_config.remove("edge_contact_m"),
            Some(toml::Value::Float(se_drive::env::EDGE_CONTACT_M)),
            "MetaDrive's edge"
        );
        // No entropy bonus in either stage (paper's is 0.01), and selection candidates drive
        // the randomised car (paper's the fitted one).
        let without_bonus = |stage: &Table, paper_stage: &Table| {
            let mut stage = stage.clone();
            let ppo = stage["ppo"].as_table_mut().unwrap();
            assert_eq!(ppo["ent_coef"].as_float(), Some(0.0));
            ppo.insert("ent_coef".into(), paper_stage["ppo"]["ent_coef"].clone());
            let selection = stage["selection"].as_table_mut().unwrap();
            assert_eq!(
                selection.remove("training_env").and_then(|v| v.as_bool()),
                Some(true)
            );
            stage
        };
        let stripped = ExperimentConfig {
            name: paper.name.clone(),
            transfer: None,
            env_config,
            lppo: without_bonus(&md.lppo, &paper.lppo),
            ppo: without_bonus(&md.ppo, &paper.ppo),
            ..md
        };
        assert_eq!(stripped, paper);
        for name in PRESETS {
            assert!(builtin(name).is_some(), "{name}");
        }
    }
}
