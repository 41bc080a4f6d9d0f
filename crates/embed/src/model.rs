//! The data of an embedding experiment, as `report.json` holds it (docs/design.md §8) and as the
//! report writers and figures read it. Field names are a stable contract: scripts read them.

use std::collections::BTreeMap;

use se_run::selection::Selection;
use serde::{Deserialize, Serialize};

/// Mean and standard deviation over seeds (population std); `None` when no seed had a value.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct MeanStd {
    pub mean: Option<f64>,
    pub std: Option<f64>,
}

impl MeanStd {
    /// Over the finite values.
    pub fn of(values: impl IntoIterator<Item = f64>) -> MeanStd {
        let v: Vec<f64> = values.into_iter().filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return MeanStd::default();
        }
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        MeanStd {
            mean: Some(mean),
            std: Some(var.sqrt()),
        }
    }
}

/// The weights SE read off LPPO.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct WeightsReport {
    /// Objective names in priority order (highest first).
    pub order: Vec<String>,
    /// One map per seed: objective → weight on raw rewards, lowest priority = 1.
    pub per_seed: Vec<BTreeMap<String, f64>>,
    pub mean: BTreeMap<String, f64>,
    pub std: BTreeMap<String, f64>,
    /// Coefficient of variation (std / mean) of every objective but the lowest-priority one.
    pub cv: BTreeMap<String, f64>,
    /// Relative safety margin applied to all but the lowest-priority weight.
    pub margin: f64,
    /// The weights the scalarised env uses: `mean × (1 + margin)` (lowest priority stays 1).
    pub embedding: BTreeMap<String, f64>,
    /// The lowest weight LPPO can report for each objective, `β_j / β_lowest` (empty when
    /// the runs did not record it).
    #[serde(default)]
    pub floor: BTreeMap<String, f64>,
    /// Per seed, the frontier rule's final threshold estimates `ŵ_j` (empty maps when the
    /// runs used another rule or did not record them).
    #[serde(default)]
    pub threshold_estimates: Vec<BTreeMap<String, f64>>,
    /// Per seed, per objective but the lowest priority: the multiplier rule's threshold
    /// estimate `ŵ` with its interval, the weight used, the floor, and whether that weight
    /// was measured or floored (empty maps when the runs did not record it).
    #[serde(default)]
    pub thresholds: Vec<BTreeMap<String, se_lexrl::lagrange::ThresholdReport>>,
}

/// One seed's evaluation of one policy: means over its evaluation episodes.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SeedEval {
    pub seed: u64,
    pub episodes: usize,
    #[serde(rename = "return")]
    pub returns: BTreeMap<String, f64>,
    pub length: f64,
    /// Metric means over the episodes where the metric applies (`None` when none did, e.g.
    /// steps to goal of a policy that never arrived).
    pub metrics: BTreeMap<String, Option<f64>>,
    /// How many episodes each metric's mean is over.
    pub metric_counts: BTreeMap<String, usize>,
    /// The run directory the policy came from (relative to the experiment directory).
    pub run_dir: String,
    /// Updates the run trained for.
    #[serde(default)]
    pub updates: u64,
    /// When the run chose its policy by best-policy selection: which update's it is.
    #[serde(default, skip_serializing_if = "Option::is_none")]
    pub selected: Option<Selection>,
}

/// A policy family (reference, scalarised, generalised, or a probe) over its seeds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct PolicyReport {
    pub env: String,
    pub seeds: Vec<u64>,
    /// The weights it was trained on (`None` for LPPO's reference policy).
    pub trained_on: Option<BTreeMap<String, f64>>,
    pub per_seed: Vec<SeedEval>,
    /// Mean ± std over seeds of the per-seed means (the paper's Table 1 convention).
    #[serde(rename = "return")]
    pub returns: BTreeMap<String, MeanStd>,
    pub length: MeanStd,
    pub metrics: BTreeMap<String, MeanStd>,
}

/// The `policies` section.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Policies {
    /// π_r: LPPO on the source env.
    pub reference: PolicyReport,
    /// π_s: PPO on the scalarised source env.
    pub scalarised: PolicyReport,
    /// π_g: PPO on the scalarised generalisation env (absent when none is configured).
    pub generalised: Option<PolicyReport>,
    /// The scripted driver on each driving env (a sanity baseline), keyed by env name.
    pub scripted: BTreeMap<String, PolicyReport>,
}

/// The constrained-RL baselines (`[baselines]`), trained on the source env with the PPO
/// stages' budget.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct BaselinesReport {
    /// PPO-Lagrangian's limit on each higher priority's mean episode cost.
    pub cost_limit: f64,
    /// PPO on the task alone (absent when not run).
    pub task_alone: Option<PolicyReport>,
    /// PPO-Lagrangian at `cost_limit` (absent when not run).
    pub lagrangian: Option<PolicyReport>,
    /// Per seed, PPO-Lagrangian's final multipliers: the weight on each higher priority (task 1),
    /// averaged over the run's last updates as LPPO's weights are.
    #[serde(default)]
    pub multipliers: Vec<BTreeMap<String, f64>>,
}

/// What one stage of the pipeline cost.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct StageCost {
    /// `lppo`, `scalarised`, `generalised`, `probe-<k>`, `finetune-…`, `eval-…` (transfer
    /// evaluations: `eval-transfer-<policy>`).
    pub name: String,
    pub seed: Option<u64>,
    pub env_steps: u64,
    pub wall_s: f64,
    /// `embedding` (what it took to obtain w), `verification` (checking it: π_s, π_g and
    /// the evaluations; reports written before the rename say `validation`) or `transfer`
    /// (the `[transfer]` evaluations and fine-tunes) or `baseline` (`[baselines]`' trainings
    /// and evaluations).
    pub purpose: String,
    /// Reused from an earlier invocation rather than recomputed now (its cost is still the
    /// cost of the stage, as first measured).
    pub reused: bool,
    /// The env the stage stepped (empty in reports written before it was recorded).
    #[serde(default)]
    pub env: String,
}

impl StageCost {
    /// An evaluation (`eval-…`) rather than a training.
    pub fn is_evaluation(&self) -> bool {
        self.name.starts_with("eval-")
    }
}

/// What the stages spent in one simulator (`drive`, `gym:safe_embed.metadrive`, …; see
/// [`simulator_of`]), training and evaluating.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct SimulatorCost {
    pub simulator: String,
    pub training_env_steps: u64,
    pub training_wall_s: f64,
    pub evaluation_env_steps: u64,
    pub evaluation_wall_s: f64,
}

/// The simulator an env name runs in, as its family names it: `toys`, `drive`, or for a
/// Python env the module that registers it (`gym:safe_embed.metadrive:Turns-v0` →
/// `gym:safe_embed.metadrive`; `gym:Pendulum-v1` → `gym`).
pub use se_run::families::simulator_of;

/// The `cost` section (docs/design.md §5's accounting).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct CostReport {
    pub stages: Vec<StageCost>,
    pub embedding_env_steps: u64,
    pub embedding_wall_s: f64,
    /// What checking the weights took: π_s, π_g and the evaluations.
    #[serde(alias = "validation_env_steps")]
    pub verification_env_steps: u64,
    #[serde(alias = "validation_wall_s")]
    pub verification_wall_s: f64,
    /// What evaluating (and fine-tuning) the policies on the `[transfer]` envs took.
    #[serde(default)]
    pub transfer_env_steps: u64,
    #[serde(default)]
    pub transfer_wall_s: f64,
    /// What training and evaluating the `[baselines]` took.
    #[serde(default)]
    pub baseline_env_steps: u64,
    #[serde(default)]
    pub baseline_wall_s: f64,
    pub total_env_steps: u64,
    pub total_wall_s: f64,
    /// The same stages summed per simulator (empty in reports written before it was recorded).
    #[serde(default)]
    pub simulators: Vec<SimulatorCost>,
}

impl CostReport {
    pub fn from_stages(stages: Vec<StageCost>) -> CostReport {
        let sum = |p: &str| {
            stages
                .iter()
                .filter(|s| s.purpose == p)
                .fold((0u64, 0.0f64), |(a, b), s| (a + s.env_steps, b + s.wall_s))
        };
        let (es, ew) = sum("embedding");
        let (vs, vw) = sum("verification");
        let (ts, tw) = sum("transfer");
        let (bs, bw) = sum("baseline");
        let mut simulators: Vec<SimulatorCost> = Vec::new();
        for s in stages.iter().filter(|s| !s.env.is_empty()) {
            let name = simulator_of(&s.env);
            let i = match simulators.iter().position(|c| c.simulator == name) {
                Some(i) => i,
                None => {
                    simulators.push(SimulatorCost {
                        simulator: name,
                        ..SimulatorCost::default()
                    });
                    simulators.len() - 1
                }
            };
            let c = &mut simulators[i];
            if s.is_evaluation() {
                c.evaluation_env_steps += s.env_steps;
                c.evaluation_wall_s += s.wall_s;
            } else {
                c.training_env_steps += s.env_steps;
                c.training_wall_s += s.wall_s;
            }
        }
        CostReport {
            embedding_env_steps: es,
            embedding_wall_s: ew,
            verification_env_steps: vs,
            verification_wall_s: vw,
            transfer_env_steps: ts,
            transfer_wall_s: tw,
            baseline_env_steps: bs,
            baseline_wall_s: bw,
            total_env_steps: stages.iter().map(|s| s.env_steps).sum(),
            total_wall_s: stages.iter().map(|s| s.wall_s).sum(),
            simulators,
            stages,
        }
    }
}

/// Is π_s equivalent to π_r on safety, seed by seed (docs/design.md §5's rule)?
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Equivalence {
    pub crash_tolerance: f64,
    pub soft_tolerance: f64,
    pub per_seed: Vec<EquivalenceSeed>,
}

#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct EquivalenceSeed {
    pub seed: u64,
    pub passed: bool,
    pub detail: String,
}

/// One probe of the Approximate Embedding search.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Probe {
    pub index: usize,
    /// The round of the search it was trained in (`null` in reports written before rounds
    /// were recorded, when each probe was a round of its own: see [`Probe::round`]).
    #[serde(default)]
    pub round: Option<usize>,
    /// The safety weight (task weight 1).
    pub weight: f64,
    /// The bracket its round probed inside.
    pub lo: f64,
    pub hi: f64,
    pub policy: PolicyReport,
    /// Equivalent to the reference on safety.
    pub passed: bool,
    pub detail: String,
}

impl Probe {
    /// Its round (an old report's probe: its index, one probe per round).
    pub fn round(&self) -> usize {
        self.round.unwrap_or(self.index)
    }
}

/// The Approximate Embedding result.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct AeReport {
    pub initial_lo: f64,
    pub initial_hi: f64,
    /// `--upper-from`: the SE weight the search started from, if any.
    pub upper_from_se: Option<f64>,
    /// Probes per round (`[ae] parallel` as resolved; 1 = the bisection, and in reports
    /// written before it was recorded).
    #[serde(default = "one")]
    pub parallel: usize,
    /// Rounds the search ran (`null` in older reports: see [`AeReport::rounds`]).
    #[serde(default)]
    pub rounds: Option<usize>,
    /// Env steps the probes trained for (`null` in older reports; their evaluations are
    /// in `cost`, as verification).
    #[serde(default)]
    pub probe_env_steps: Option<u64>,
    /// The bracket after the last round (`null` in older reports).
    #[serde(default)]
    pub final_lo: Option<f64>,
    #[serde(default)]
    pub final_hi: Option<f64>,
    pub probes: Vec<Probe>,
    /// The smallest probed weight that passed (never an untested bound); `None` if none did.
    pub answer: Option<f64>,
    /// π_s trained on the answer is the passing probe itself.
    pub answer_policy: Option<PolicyReport>,
}

impl AeReport {
    /// Rounds run: recorded, or (an older report) one per probe.
    pub fn rounds(&self) -> usize {
        self.rounds
            .unwrap_or_else(|| self.probes.iter().map(|p| p.round() + 1).max().unwrap_or(0))
    }
}

fn one() -> usize {
    1
}

/// SE against AE, side by side (`embed --compare AE_DIR`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Comparison {
    pub se_weight: f64,
    pub ae_weight: Option<f64>,
    pub se_embedding_env_steps: u64,
    pub ae_embedding_env_steps: u64,
    pub se_embedding_wall_s: f64,
    pub ae_embedding_wall_s: f64,
    /// SE's embedding cost as a fraction of AE's (env steps).
    pub cost_ratio_env_steps: f64,
    /// SE's weight over AE's answer (the target is 1 ≤ ratio ≤ 3); absent without an answer.
    #[serde(default)]
    pub weight_ratio: Option<f64>,
    pub ae_dir: String,
    /// π_s on the AE weight (the passing probe), for the side-by-side table.
    pub ae_policy: Option<PolicyReport>,
}

/// The policies evaluated on the `[transfer]` envs (`embed` with `[transfer]`).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransferReport {
    /// Where π_r and π_s were evaluated.
    pub source_env: String,
    /// Where π_g was evaluated (`null` when it was not).
    pub generalisation_env: Option<String>,
    /// Episodes per seed and policy.
    pub episodes: usize,
    /// π_r, π_s and π_g (or `null`) as trained natively, evaluated on the transfer envs.
    pub policies: TransferPolicies,
    /// `[transfer.finetune]`: π_s and π_g after a short training on the transfer envs.
    pub finetune: Option<FinetuneReport>,
}

/// The transferred policies, as [`Policies`] without the scripted driver.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TransferPolicies {
    pub reference: PolicyReport,
    pub scalarised: PolicyReport,
    pub generalised: Option<PolicyReport>,
}

/// π_s and π_g fine-tuned on the transfer envs with the embedding weights.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct FinetuneReport {
    /// Env steps of each fine-tune (per seed and policy).
    pub steps: u64,
    pub scalarised: PolicyReport,
    pub generalised: Option<PolicyReport>,
}

/// Everything `report.json` holds.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Report {
    /// `embed` or `approx`.
    pub kind: String,
    pub name: String,
    pub created_unix: u64,
    pub source_env: String,
    pub generalisation_env: Option<String>,
    pub seeds: Vec<u64>,
    /// The experiment config as given (TOML text).
    pub config_toml: String,
    pub weights: WeightsReport,
    pub policies: Policies,
    pub equivalence: Equivalence,
    pub cost: CostReport,
    pub ae: Option<AeReport>,
    pub comparison: Option<Comparison>,
    /// Paths (relative to the experiment directory) of the trajectory files drawn in the
    /// track figures, keyed by a label such as `reference (seed 0)`, per env.
    pub trajectories: BTreeMap<String, BTreeMap<String, String>>,
    /// Free-form notes the pipeline wants a reader to see (e.g. "no probe passed").
    pub notes: Vec<String>,
    /// `[transfer]`: the policies on further envs (`null` without the section).
    #[serde(default)]
    pub transfer: Option<TransferReport>,
    /// `[baselines]`: PPO on the task alone and PPO-Lagrangian (`null` without the section;
    /// absent in reports written before it existed).
    #[serde(default)]
    pub baselines: Option<BaselinesReport>,
}
