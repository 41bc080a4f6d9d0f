//! Evaluation: run a policy for a number of episodes and summarise what happened.

use std::collections::BTreeMap;

use rand::SeedableRng;
use rand_chacha::ChaCha8Rng;
use se_env::{EnvError, EnvSpec, Episode, VecEnv};
use serde::{Deserialize, Serialize};

use crate::episodes::nan_mean;
use crate::policy::{Policy, PolicyWorkspace};

/// The recorded steps of one episode: one row of `spec.step_info` values per step.
#[derive(Clone, Debug, Default)]
pub struct RecordedEpisode {
    pub env_index: usize,
    pub steps: Vec<Vec<f64>>,
}

/// Episodes and optional recordings from [`evaluate`].
#[derive(Clone, Debug, Default)]
pub struct EvalOutcome {
    pub episodes: Vec<Episode>,
    /// The first `record` episodes in slot order (when recording was asked for): episode `j`
    /// of env `i` has slot `i + j·n`, so which episodes are kept does not depend on how they
    /// went (recording the first to *finish* would favour short, failed episodes).
    pub recorded: Vec<RecordedEpisode>,
}

/// Runs `episodes` episodes of `policy` on `env` (reset with `seed`). Actions are sampled
/// unless `deterministic`. Each env contributes a fixed share of episodes, so short episodes
/// are not over-represented. Step info of the first `record` episodes in slot order is kept
/// (see [`EvalOutcome::recorded`]).
pub fn evaluate(
    policy: &Policy,
    env: &mut dyn VecEnv,
    episodes: usize,
    deterministic: bool,
    seed: u64,
    record: usize,
) -> Result<EvalOutcome, EnvError> {
    let n = env.num_envs();
    let a = env.spec().action_dim();
    let k = env.spec().step_info.len();
    let quota: Vec<usize> = (0..n)
        .map(|i| episodes / n + usize::from(i < episodes % n))
        .collect();
    let mut got = vec![0usize; n];
    let record = record.min(episodes);
    let slot = |env_index: usize, ordinal: usize| env_index + ordinal * n;
    env.record_step_info(record > 0);
    env.reset(seed)?;
    let mut rng = ChaCha8Rng::seed_from_u64(seed ^ 0x5EED_E7A1);
    let mut ws = PolicyWorkspace::default();
    let (mut norm, mut actions, mut env_actions, mut logp) =
        (Vec::new(), vec![0.0; n * a], vec![0.0; n * a], vec![0.0; n]);
    let mut outcome = EvalOutcome::default();
    // The running episode of each env, while its slot is one to keep.
    let mut running: Vec<Vec<Vec<f64>>> = vec![Vec::new(); n];
    let mut recorded: Vec<(usize, RecordedEpisode)> = Vec::new();
    let mut finished = Vec::new();
    while got.iter().zip(&quota).any(|(g, q)| g < q) {
        policy.normalize_obs(env.observations(), &mut norm);
        let rng_opt = if deterministic { None } else { Some(&mut rng) };
        policy.act(&norm, n, &mut ws, rng_opt, &mut actions, &mut logp);
        policy.env_action(&actions, &mut env_actions);
        env.step(&env_actions)?;
        if record > 0 {
            let info = env.step_info();
            for (i, steps) in running.iter_mut().enumerate() {
                if got[i] < quota[i] && slot(i, got[i]) < record {
                    steps.push(info[i * k..(i + 1) * k].to_vec());
                }
            }
        }
        env.drain_episodes(&mut finished);
        for ep in finished.drain(..) {
            let i = ep.env_index;
            if got[i] < quota[i] {
                if slot(i, got[i]) < record {
                    let steps = std::mem::take(&mut running[i]);
                    recorded.push((
                        slot(i, got[i]),
                        RecordedEpisode {
                            env_index: i,
                            steps,
                        },
                    ));
                }
                got[i] += 1;
                outcome.episodes.push(ep);
            }
        }
    }
    recorded.sort_by_key(|(s, _)| *s);
    outcome.recorded = recorded.into_iter().map(|(_, r)| r).collect();
    env.record_step_info(false);
    Ok(outcome)
}

/// Mean and standard deviation (population) of a set of values; `count` says how many
/// values there were (metrics such as steps-to-goal apply to some episodes only).
#[derive(Clone, Copy, Debug, Serialize, Deserialize, PartialEq)]
pub struct Stat {
    pub mean: Option<f64>,
    pub std: Option<f64>,
    pub count: usize,
}

impl Stat {
    /// Over the finite values; `None` mean/std when there are none.
    pub fn of(values: impl Iterator<Item = f64>) -> Stat {
        let v: Vec<f64> = values.filter(|x| x.is_finite()).collect();
        if v.is_empty() {
            return Stat {
                mean: None,
                std: None,
                count: 0,
            };
        }
        let mean = nan_mean(v.iter().copied());
        let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
        Stat {
            mean: Some(mean),
            std: Some(var.sqrt()),
            count: v.len(),
        }
    }
}

/// What `summary.json`'s `eval` section holds (docs/design.md §8).
#[derive(Clone, Debug, Serialize, Deserialize, PartialEq)]
pub struct EvalSummary {
    pub episodes: usize,
    pub deterministic: bool,
    #[serde(rename = "return")]
    pub returns: BTreeMap<String, Stat>,
    pub length: Stat,
    pub metrics: BTreeMap<String, Stat>,
}

/// The summary as `safe-embed train` and `eval` print it: one line per return, the length
/// and one line per metric, each `mean ± std`.
impl std::fmt::Display for EvalSummary {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        let stat = |s: &Stat| match (s.mean, s.std) {
            (Some(m), Some(sd)) => format!("{m:.3} ± {sd:.3}"),
            _ => "n/a".to_string(),
        };
        let actions = if self.deterministic {
            "mean actions"
        } else {
            "sampled actions"
        };
        writeln!(f, "evaluation over {} episodes ({actions}):", self.episodes)?;
        for (name, s) in &self.returns {
            writeln!(f, "  return/{name:<12} {}", stat(s))?;
        }
        writeln!(f, "  length{:<13} {}", "", stat(&self.length))?;
        for (name, s) in &self.metrics {
            writeln!(f, "  {name:<19} {} (n={})", stat(s), s.count)?;
        }
        Ok(())
    }
}

impl EvalSummary {
    pub fn new(spec: &EnvSpec, episodes: &[Episode], deterministic: bool) -> Self {
        let returns = spec
            .objectives
            .iter()
            .enumerate()
            .map(|(j, o)| (o.clone(), Stat::of(episodes.iter().map(|e| e.returns[j]))))
            .collect();
        let metrics = spec
            .metrics
            .iter()
            .enumerate()
            .map(|(k, m)| (m.clone(), Stat::of(episodes.iter().map(|e| e.metrics[k]))))
            .collect();
        EvalSummary {
            episodes: episodes.len(),
            deterministic,
            returns,
            length: Stat::of(episodes.iter().map(|e| e.length as f64)),
            metrics,
        }
    }
}
