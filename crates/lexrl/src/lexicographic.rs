//! The lexicographic bookkeeping of an LPPO run around the multiplier rules of
//! [`crate::lagrange`]: the priority order (env objective index ↔ priority), the evidence one
//! update hands the multipliers, the coefficients the actor learns with (warm-up included),
//! and the weights a run reports at its end. (Whether the networks restart is the rule's
//! call: [`crate::lagrange::Rule::restart`].)
//!
//! [`crate::lagrange`] works in priority order; the rest of the trainer in the env's objective
//! order. The conversions between the two live here.

use se_env::{EnvSpec, Episode};

use crate::episodes::EpisodeWindow;
use crate::lagrange::{
    Evidence, LppoConfig, MeanActionReturns, MultiplierStep, Multipliers, ThresholdReport,
};
use crate::mean_action::MeanActionEpisodes;
use crate::optimise::LearnStats;
use crate::progress::Records;
use crate::TrainError;

/// An LPPO run's settings and priority order (fixed for the run; the multipliers, which
/// change, are in [`crate::state::TrainerState`]).
#[derive(Clone, Debug)]
pub(crate) struct Lexicographic {
    pub cfg: LppoConfig,
    /// `order[k]` = env objective index of priority `k`.
    pub order: Vec<usize>,
}

impl Lexicographic {
    /// Checks `cfg` against `spec` and resolves its priority order.
    pub fn new(cfg: &LppoConfig, spec: &EnvSpec) -> Result<Self, TrainError> {
        let m = spec.num_objectives();
        if m < 2 {
            return Err(TrainError::Config(format!(
                "LPPO needs at least 2 objectives; {} has {m}",
                spec.name
            )));
        }
        cfg.validate(m).map_err(TrainError::Config)?;
        Ok(Lexicographic {
            order: resolve_order(&cfg.order, spec)?,
            cfg: cfg.clone(),
        })
    }

    /// The multipliers a run starts from.
    pub fn initial_multipliers(&self) -> Multipliers {
        Multipliers::new(self.order.len(), &self.cfg)
    }

    /// The multipliers' coefficients in env order.
    pub fn coefficients(&self, multipliers: &Multipliers) -> Vec<f64> {
        self.to_env_order(&multipliers.coefficients())
    }

    /// The coefficients the actor learns with at `progress`: [`Lexicographic::coefficients`]
    /// with the warm-up factor (`LppoConfig::warmup_factor`) on every priority but the lowest.
    pub fn learning_coefficients(&self, multipliers: &Multipliers, progress: f64) -> Vec<f64> {
        let mut coefs = self.coefficients(multipliers);
        let factor = self.cfg.warmup_factor(progress);
        for &j in &self.order[..self.order.len() - 1] {
            coefs[j] *= factor;
        }
        coefs
    }

    /// What one update tells the multipliers (priority order): the surrogate losses `K_j`
    /// and recent mean returns of the higher priorities, the return vectors of the episodes
    /// that finished in the rollout, undiscounted and discounted (`discounted`, env order,
    /// one per finished episode), and the advantages' second moments. Each rule reads what
    /// it needs. With `mean_envs > 0` (`lppo.mean_action_envs`) the episodes are only those
    /// of the first `mean_envs` envs, which acted on the policy's mean. `mean_action` are the
    /// episodes of the env beside the rollout that acted on the mean
    /// (`lppo.mean_action_estimate`), handed over apart ([`Evidence::mean_action_returns`]).
    pub fn evidence(
        &self,
        stats: &LearnStats,
        window: &EpisodeWindow,
        finished: &[Episode],
        discounted: &[Vec<f64>],
        mean_envs: usize,
        mean_action: Option<&MeanActionEpisodes>,
    ) -> Evidence {
        let keep = |e: &Episode| mean_envs == 0 || e.env_index < mean_envs;
        let discounted: Vec<&Vec<f64>> = if discounted.len() == finished.len() {
            finished
                .iter()
                .zip(discounted)
                .filter(|(e, _)| keep(e))
                .map(|(_, d)| d)
                .collect()
        } else {
            discounted.iter().collect()
        };
        let finished: Vec<&Episode> = finished.iter().filter(|e| keep(e)).collect();
        let order = &self.order;
        let ranked = &order[..order.len() - 1];
        let by_priority = |rs: &[Vec<f64>]| -> Vec<Vec<f64>> {
            rs.iter()
                .map(|r| order.iter().map(|&j| r[j]).collect())
                .collect()
        };
        let mean_action_returns = mean_action.map(|e| MeanActionReturns {
            undiscounted: by_priority(&e.undiscounted),
            discounted: by_priority(&e.discounted),
        });
        Evidence {
            surrogates: ranked.iter().map(|&j| stats.surrogates[j]).collect(),
            mean_returns: ranked.iter().map(|&j| window.mean_return(j)).collect(),
            episode_returns: finished
                .iter()
                .map(|e| order.iter().map(|&j| e.returns[j]).collect())
                .collect(),
            episode_discounted_returns: discounted
                .iter()
                .map(|d| order.iter().map(|&j| d[j]).collect())
                .collect(),
            advantage_moments: order
                .iter()
                .map(|&j| {
                    order
                        .iter()
                        .map(|&k| stats.advantage_moments[j][k])
                        .collect()
                })
                .collect(),
            mean_action_returns,
        }
    }

    /// The coefficients averaged over the last `final_average_frac` of `history` (env order;
    /// the current ones when there is no history yet).
    pub fn final_coefficients(&self, multipliers: &Multipliers, history: &[Vec<f64>]) -> Vec<f64> {
        let n = history.len();
        if n == 0 {
            return self.coefficients(multipliers);
        }
        let k = ((n as f64 * self.cfg.final_average_frac).ceil() as usize).clamp(1, n);
        let mut mean = vec![0.0; self.order.len()];
        for c in &history[n - k..] {
            mean.iter_mut().zip(c).for_each(|(a, b)| *a += b / k as f64);
        }
        mean
    }

    /// Coefficients as weights on raw rewards, lowest priority = 1 (env order).
    pub fn as_weights(&self, coefficients: &[f64]) -> Vec<f64> {
        let lowest = coefficients[*self.order.last().expect("m ≥ 2")];
        coefficients.iter().map(|x| x / lowest).collect()
    }

    /// The lowest weights LPPO can report (env order): `lppo.floor`, by default
    /// `β_j / β_lowest`; the lowest priority's is 1.
    pub fn weight_floor(&self, multipliers: &Multipliers) -> Vec<f64> {
        let mut floor = vec![1.0; self.order.len()];
        for (k, f) in multipliers.floor().into_iter().enumerate() {
            floor[self.order[k]] = f;
        }
        floor
    }

    /// The rule's threshold report per higher priority, as `(objective index, report)`.
    pub fn threshold_report(&self, multipliers: &Multipliers) -> Vec<(usize, ThresholdReport)> {
        let r = multipliers.threshold_report();
        self.order.iter().copied().zip(r).collect()
    }

    /// The frontier rule's threshold estimates as `(objective index, ŵ_j)`.
    pub fn threshold_estimates(&self, multipliers: &Multipliers) -> Option<Vec<(usize, f64)>> {
        let w = multipliers.threshold_estimates()?;
        Some(self.order.iter().copied().zip(w).collect())
    }

    /// Objective names in priority order.
    pub fn priority_names(&self, spec: &EnvSpec) -> Vec<String> {
        self.order
            .iter()
            .map(|&j| spec.objectives[j].clone())
            .collect()
    }

    /// Records the multipliers after an update: `coef/<objective>` (env order),
    /// `lambda/<objective>` (priority order, all but the lowest), the tolerance `tau`, the
    /// `warmup` factor, the surrogate losses `surrogate/<objective>` and the signal each
    /// multiplier received, `signal/<objective>` (frontier: the threshold estimate `ŵ_j`).
    pub fn record(
        &self,
        rec: &mut Records,
        spec: &EnvSpec,
        multipliers: &Multipliers,
        step: &MultiplierStep,
        stats: &LearnStats,
        progress: f64,
    ) {
        let objectives = &spec.objectives;
        let by_priority = self.priority_names(spec);
        let ranked = &by_priority[..by_priority.len() - 1];
        rec.record_each("coef", objectives, self.coefficients(multipliers));
        rec.record_each("lambda", ranked, multipliers.lambdas().iter().copied());
        rec.record("tau", step.tau);
        rec.record("warmup", self.cfg.warmup_factor(progress));
        rec.record_each("surrogate", objectives, stats.surrogates.iter().copied());
        rec.record_each("signal", ranked, step.signals.iter().copied());
    }

    /// Priority-order values → env objective order.
    pub fn to_env_order(&self, prio: &[f64]) -> Vec<f64> {
        let mut out = vec![0.0; prio.len()];
        for (k, &j) in self.order.iter().enumerate() {
            out[j] = prio[k];
        }
        out
    }
}

/// Priority order (names) → env objective indices; empty = env order.
fn resolve_order(order: &[String], spec: &EnvSpec) -> Result<Vec<usize>, TrainError> {
    let m = spec.num_objectives();
    if order.is_empty() {
        return Ok((0..m).collect());
    }
    let idx = order
        .iter()
        .map(|name| {
            spec.objective_index(name).ok_or_else(|| {
                TrainError::Config(format!(
                    "lppo.order names `{name}`, which is not an objective of {} ({})",
                    spec.name,
                    spec.objectives.join(", ")
                ))
            })
        })
        .collect::<Result<Vec<_>, _>>()?;
    let mut sorted = idx.clone();
    sorted.sort_unstable();
    sorted.dedup();
    if sorted.len() != m || idx.len() != m {
        return Err(TrainError::Config(format!(
            "lppo.order must list each of {}'s objectives ({}) exactly once",
            spec.name,
            spec.objectives.join(", ")
        )));
    }
    Ok(idx)
}
