//! The constraint rule's statistics: a policy's measured returns ([`Snapshot`]), pools of
//! them ([`Pool`]) and the choice of the parts that measure one behaviour, the tally of the
//! distinct return vectors a window's episodes had ([`Outcomes`]), the exchange rate
//! between two measured policies with its interval ([`exchange_rate`]), and the geometric mean
//! of a run of weights with a t-interval ([`log_mean_interval`]).

use serde::{Deserialize, Serialize};

use super::Gains;
use crate::lagrange::pareto::frontier_thresholds;
use crate::lagrange::Estimate;

/// Batches of the estimation window (the t-interval has `BATCHES − 1` degrees of freedom).
pub(crate) const BATCHES: usize = 5;

/// One policy's measured returns: the episodes that finished in one rollout.
#[derive(Clone, Debug, PartialEq)]
pub struct Snapshot {
    pub episodes: usize,
    /// Mean return per objective (priority order).
    pub mean: Vec<f64>,
    /// Standard error of each mean.
    pub se: Vec<f64>,
}

impl Snapshot {
    /// The snapshot of `returns` (one vector per episode, `m` objectives); `None` with fewer
    /// than two episodes (no error bar) or a non-finite return.
    pub fn of(returns: &[Vec<f64>], m: usize) -> Option<Snapshot> {
        let n = returns.len();
        if n < 2
            || returns
                .iter()
                .any(|r| r.len() != m || r.iter().any(|x| !x.is_finite()))
        {
            return None;
        }
        let mean: Vec<f64> = (0..m)
            .map(|j| returns.iter().map(|r| r[j]).sum::<f64>() / n as f64)
            .collect();
        let se = (0..m)
            .map(|j| {
                let var = returns
                    .iter()
                    .map(|r| (r[j] - mean[j]).powi(2))
                    .sum::<f64>()
                    / (n - 1) as f64;
                (var / n as f64).sqrt()
            })
            .collect();
        Some(Snapshot {
            episodes: n,
            mean,
            se,
        })
    }
}

/// Running sums of episode return vectors: their mean and its standard error.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Pool {
    pub episodes: usize,
    sum: Vec<f64>,
    sum_sq: Vec<f64>,
}

impl Pool {
    pub fn add(&mut self, returns: &[Vec<f64>]) {
        for r in returns {
            if r.iter().any(|x| !x.is_finite()) {
                continue;
            }
            if self.sum.len() != r.len() {
                self.sum = vec![0.0; r.len()];
                self.sum_sq = vec![0.0; r.len()];
                self.episodes = 0;
            }
            for (j, x) in r.iter().enumerate() {
                self.sum[j] += x;
                self.sum_sq[j] += x * x;
            }
            self.episodes += 1;
        }
    }

    /// The pool of one rollout's episodes; `None` with fewer than two.
    pub fn part(returns: &[Vec<f64>]) -> Option<Pool> {
        let mut pool = Pool::default();
        pool.add(returns);
        (pool.episodes >= 2).then_some(pool)
    }

    /// The pool of every episode of `parts`.
    pub fn merged<'a>(parts: impl IntoIterator<Item = &'a Pool>) -> Pool {
        let mut pool = Pool::default();
        for p in parts {
            pool.merge(p);
        }
        pool
    }

    /// Adds every episode of `other`.
    pub fn merge(&mut self, other: &Pool) {
        if other.episodes == 0 {
            return;
        }
        if self.sum.len() != other.sum.len() {
            *self = other.clone();
            return;
        }
        for j in 0..self.sum.len() {
            self.sum[j] += other.sum[j];
            self.sum_sq[j] += other.sum_sq[j];
        }
        self.episodes += other.episodes;
    }

    /// The pooled snapshot; `None` with fewer than two episodes.
    pub fn snapshot(&self) -> Option<Snapshot> {
        let n = self.episodes as f64;
        if self.episodes < 2 {
            return None;
        }
        let mean: Vec<f64> = self.sum.iter().map(|s| s / n).collect();
        let se = self
            .sum_sq
            .iter()
            .zip(&mean)
            .map(|(q, m)| ((q / n - m * m).max(0.0) * n / (n - 1.0) / n).sqrt())
            .collect();
        Some(Snapshot {
            episodes: self.episodes,
            mean,
            se,
        })
    }
}

/// The most distinct return vectors an [`Outcomes`] tally keeps (episodes with a new one
/// beyond it are counted but not kept: on continuous returns every episode is new).
const MAX_OUTCOMES: usize = 512;

/// Two return vectors are the same outcome when every entry agrees to within this fraction of
/// its size (at least 1): the rounding of the sums that made them, not a difference of
/// behaviour.
const SAME_OUTCOME: f64 = 1e-9;

/// The distinct episode return vectors of a window, each with the number of episodes that had
/// it (two vectors are the same when every entry agrees to within [`SAME_OUTCOME`]). Where
/// the environment does not draw the outcomes, a return vector is one behaviour's — a policy
/// that samples its actions shows the behaviours it mixes, each exactly — and the share of
/// the most frequent one says how settled the window's policy was.
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Outcomes {
    episodes: usize,
    seen: Vec<(Vec<f64>, usize)>,
}

impl Outcomes {
    pub fn add(&mut self, returns: &[Vec<f64>]) {
        let same = |a: &[f64], b: &[f64]| {
            a.len() == b.len()
                && a.iter()
                    .zip(b)
                    .all(|(x, y)| (x - y).abs() <= SAME_OUTCOME * x.abs().max(y.abs()).max(1.0))
        };
        for r in returns {
            if r.iter().any(|x| !x.is_finite()) {
                continue;
            }
            self.episodes += 1;
            if let Some(o) = self.seen.iter_mut().find(|(v, _)| same(v, r)) {
                o.1 += 1;
            } else if self.seen.len() < MAX_OUTCOMES {
                self.seen.push((r.clone(), 1));
            }
        }
    }

    pub fn is_empty(&self) -> bool {
        self.episodes == 0
    }

    /// The share of the window's episodes that had its most frequent return vector (0 for an
    /// empty window).
    pub fn dominant_share(&self) -> f64 {
        let most = self.seen.iter().map(|(_, n)| *n).max().unwrap_or(0);
        most as f64 / self.episodes.max(1) as f64
    }

    /// The return vectors seen in at least two episodes, each as a snapshot of those episodes:
    /// its mean the vector, its standard error the resolution at which outcomes are the same
    /// ([`SAME_OUTCOME`] of each entry's size), so a rate between two of them has an interval
    /// as wide as their rounding.
    pub fn repeated(&self) -> Vec<Snapshot> {
        self.seen
            .iter()
            .filter(|(_, n)| *n >= 2)
            .map(|(v, n)| Snapshot {
                episodes: *n,
                mean: v.clone(),
                se: v.iter().map(|x| SAME_OUTCOME * x.abs().max(1.0)).collect(),
            })
            .collect()
    }
}

/// Keeps the best single-episode return of each objective of `returns` in `best`.
pub(crate) fn remember_best(best: &mut Vec<f64>, returns: &[Vec<f64>]) {
    for r in returns {
        if best.len() != r.len() {
            *best = vec![f64::NEG_INFINITY; r.len()];
        }
        for (b, x) in best.iter_mut().zip(r) {
            *b = b.max(*x);
        }
    }
}

/// A pool's return under `weights`, `Σ_j weights_j J_j`, with its standard error; `None` for
/// an empty pool.
pub(crate) fn weighted_return(pool: &Pool, weights: &[f64]) -> Option<(f64, f64)> {
    let s = pool.snapshot()?;
    let mean = weights.iter().zip(&s.mean).map(|(w, m)| w * m).sum::<f64>();
    let var = weights
        .iter()
        .zip(&s.se)
        .map(|(w, e)| (w * e).powi(2))
        .sum::<f64>();
    Some((mean, var.sqrt()))
}

/// The pool of [`chosen_parts`]; `None` without parts.
pub(crate) fn best_parts(parts: &[Pool], weights: &[f64], gains: Gains) -> Option<Pool> {
    Some(Pool::merged(chosen_parts(parts, weights, gains)?))
}

/// Those `parts` (in their order) whose return under `weights` (`Σ_j weights_j J_j`), plus
/// `z` standard errors, reaches the best such lower bound among them less the slack
/// (`tolerance` times the spread of the parts' weighted means); `None` without parts.
pub(crate) fn chosen_parts<'a>(
    parts: &'a [Pool],
    weights: &[f64],
    gains: Gains,
) -> Option<Vec<&'a Pool>> {
    let scored: Vec<(&Pool, f64, f64)> = parts
        .iter()
        .filter_map(|p| weighted_return(p, weights).map(|(m, se)| (p, m, se)))
        .collect();
    if scored.is_empty() {
        return None;
    }
    let best = scored
        .iter()
        .map(|(_, m, se)| m - gains.z * se)
        .fold(f64::NEG_INFINITY, f64::max);
    let (lo, hi) = scored
        .iter()
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (_, m, _)| {
            (lo.min(*m), hi.max(*m))
        });
    let slack = gains.tolerance * (hi - lo);
    Some(
        scored
            .into_iter()
            .filter(|(_, m, se)| m + gains.z * se >= best - slack)
            .map(|(p, _, _)| p)
            .collect(),
    )
}

/// Whether the return under `weights` of a run of `parts` (in their order) is still rising at
/// its end: of the run's last half, the second half's pooled return exceeds the first half's
/// by more than `z` standard errors of the difference and by more than `tolerance` times the
/// spread of the last half's part returns — a learner still moving towards what `weights`
/// prefer, not one that has settled on it (the run's first half may hold the learning that
/// led there, and does not count). `false` with fewer than eight parts.
pub fn still_rising(parts: &[Pool], weights: &[f64], gains: Gains) -> bool {
    if parts.len() < 8 {
        return false;
    }
    let recent = &parts[parts.len() / 2..];
    let half = recent.len() / 2;
    let pooled = |ps: &[Pool]| weighted_return(&Pool::merged(ps), weights);
    let (Some((first, first_se)), Some((second, second_se))) =
        (pooled(&recent[..half]), pooled(&recent[half..]))
    else {
        return false;
    };
    let (lo, hi) = recent
        .iter()
        .filter_map(|p| weighted_return(p, weights))
        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), (m, _)| {
            (lo.min(m), hi.max(m))
        });
    let slack = gains.tolerance * (hi - lo);
    second - first > (gains.z * first_se.hypot(second_se)).max(slack)
}

/// The exchange rate's spread over the pooling windows: `S`'s and `G`'s chosen parts are cut,
/// each in its order, into `BATCHES` (5) consecutive batches (fewer with fewer parts, at least
/// two), batch `b` of `S` is rated against batch `b` of `G` ([`exchange_rate`]'s estimate),
/// and the result is the 95 % t-interval of the mean of those rates — `None` with fewer than
/// two finite ones. Where a pooled standard error treats each window as one policy, this sees
/// a policy still moving within it: an `S` that alternates between two waiting times, say.
pub fn batch_interval(
    s_parts: &[&Pool],
    g_parts: &[&Pool],
    floor: &[f64],
    slack: &[f64],
    gains: Gains,
    j: usize,
) -> Option<(f64, f64)> {
    let batches = BATCHES.min(s_parts.len()).min(g_parts.len());
    if batches < 2 {
        return None;
    }
    let batch = |parts: &[&Pool], b: usize| -> Option<Snapshot> {
        let n = parts.len();
        Pool::merged(parts[b * n / batches..(b + 1) * n / batches].iter().copied()).snapshot()
    };
    let rates: Vec<f64> = (0..batches)
        .filter_map(|b| {
            let (s, g) = (batch(s_parts, b)?, batch(g_parts, b)?);
            let e = exchange_rate(&s, &g, floor, slack, gains).get(j)?.estimate;
            e.is_finite().then_some(e)
        })
        .collect();
    let n = rates.len();
    if n < 2 {
        return None;
    }
    let mean = rates.iter().sum::<f64>() / n as f64;
    let var = rates.iter().map(|r| (r - mean).powi(2)).sum::<f64>() / (n - 1) as f64;
    let half = t975(n - 1) * (var / n as f64).sqrt();
    Some((mean - half, mean + half))
}

/// Whether `values` (one per update, in order) still rise: the least-squares slope over
/// their index is positive by more than `z` of its standard errors (from the residuals
/// about the line, so a learner whose snapshots scatter needs a clearer rise). `false` with
/// fewer than three values.
pub fn rising(values: &[f64], z: f64) -> bool {
    let n = values.len();
    if n < 3 {
        return false;
    }
    let nf = n as f64;
    let t_mean = (nf - 1.0) / 2.0;
    let y_mean = values.iter().sum::<f64>() / nf;
    let sxx: f64 = (0..n).map(|t| (t as f64 - t_mean).powi(2)).sum();
    let sxy: f64 = values
        .iter()
        .enumerate()
        .map(|(t, y)| (t as f64 - t_mean) * (y - y_mean))
        .sum();
    let slope = sxy / sxx;
    let residual: f64 = values
        .iter()
        .enumerate()
        .map(|(t, y)| (y - y_mean - slope * (t as f64 - t_mean)).powi(2))
        .sum();
    let se = (residual / (nf - 2.0) / sxx).sqrt();
    slope > z * se && slope > 0.0
}

pub(crate) const NO_ESTIMATE: Estimate = Estimate {
    estimate: f64::NAN,
    low: f64::NAN,
    high: f64::NAN,
};

/// The thresholds between two measured policies — the constrained `s` and the probe `g` —
/// with intervals: [`frontier_thresholds`] of the two mean return vectors, and of the
/// vectors moved `z` standard errors towards (low end) and away from (high end) each other.
/// Two means closer than `z` standard errors of their difference count as equal; an
/// objective on which `g` is not worse than `s` by more than that and by more than its
/// slack `ε_j` (the constraint's own tolerance) gets NaN: no trade-off seen.
pub fn exchange_rate(
    s: &Snapshot,
    g: &Snapshot,
    floor: &[f64],
    slack: &[f64],
    gains: Gains,
) -> Vec<Estimate> {
    let m = s.mean.len();
    let k = m - 1;
    let diff_se: Vec<f64> = (0..m).map(|j| s.se[j].hypot(g.se[j])).collect();
    let resolution: Vec<f64> = diff_se.iter().map(|d| gains.z * d).collect();
    let weight_of = |j: usize, w: f64| (w * (1.0 + gains.margin)).max(floor[j]);
    let rate = |s: &[f64], g: &[f64]| {
        frontier_thresholds(&[s.to_vec(), g.to_vec()], &resolution, weight_of)
    };
    let shifted = |sign: f64| -> (Vec<f64>, Vec<f64>) {
        // sign = +1: g better on everything, s worse (steeper rate); −1: the reverse.
        let s2 = (0..m)
            .map(|j| s.mean[j] - sign * gains.z * s.se[j])
            .collect();
        let g2 = (0..m)
            .map(|j| g.mean[j] + sign * gains.z * g.se[j])
            .collect();
        (s2, g2)
    };
    let mid = rate(&s.mean, &g.mean);
    let (sh, gh) = shifted(1.0);
    let (sl, gl) = shifted(-1.0);
    let (high, low) = (rate(&sh, &gh), rate(&sl, &gl));
    (0..k)
        .map(|j| {
            let significant = s.mean[j] - g.mean[j] > resolution[j].max(slack[j]);
            if !significant || mid.len() != k {
                return NO_ESTIMATE;
            }
            Estimate {
                estimate: mid[j],
                low: low.get(j).copied().unwrap_or(f64::NAN).min(mid[j]),
                high: high.get(j).copied().unwrap_or(f64::NAN).max(mid[j]),
            }
        })
        .collect()
}

/// The geometric mean of `exp(logs)` with a 95 % t-interval from `BATCHES` (5) batch means
/// (fewer when `logs` is short); `None` for fewer than two values.
pub fn log_mean_interval(logs: &[f64]) -> Option<Estimate> {
    let n = logs.len();
    if n < 2 {
        return None;
    }
    let batches = BATCHES.min(n);
    let means: Vec<f64> = (0..batches)
        .map(|b| {
            let part = &logs[b * n / batches..(b + 1) * n / batches];
            part.iter().sum::<f64>() / part.len() as f64
        })
        .collect();
    let mean = means.iter().sum::<f64>() / batches as f64;
    let var = means.iter().map(|m| (m - mean).powi(2)).sum::<f64>() / (batches - 1) as f64;
    let half = t975(batches - 1) * (var / batches as f64).sqrt();
    Some(Estimate {
        estimate: mean.exp(),
        low: (mean - half).exp(),
        high: (mean + half).exp(),
    })
}

/// The 97.5 % quantile of Student's t with `dof` degrees of freedom (1 ≤ dof; ≥ 10 ≈ 2.23).
fn t975(dof: usize) -> f64 {
    const T: [f64; 10] = [12.71, 4.30, 3.18, 2.78, 2.57, 2.45, 2.36, 2.31, 2.26, 2.23];
    T[dof.clamp(1, 10) - 1]
}

#[cfg(test)]
mod tests {
    use super::super::test_support::{episodes, gains};
    use super::*;

    #[test]
    fn snapshot_means_and_standard_errors_match_hand_values() {
        let s = Snapshot::of(&[vec![0.0, -2.0], vec![-1.0, -1.0], vec![-2.0, -3.0]], 2).unwrap();
        assert_eq!(s.mean, vec![-1.0, -2.0]);
        // sample variance 1 → se = 1/√3
        assert!((s.se[0] - 1.0 / 3f64.sqrt()).abs() < 1e-12);
        assert!(
            Snapshot::of(&[vec![0.0, 1.0]], 2).is_none(),
            "one episode: no error bar"
        );
        assert!(Snapshot::of(&[vec![0.0, f64::NAN], vec![0.0, 1.0]], 2).is_none());
        let e = episodes(&[1.0, -3.0], &[0.5, 0.25]);
        let s = Snapshot::of(&e, 2).unwrap();
        assert!((s.se[0] - 0.5).abs() < 1e-12 && (s.mean[1] + 3.0).abs() < 1e-12);
        let mut pool = Pool::default();
        pool.add(&e[..1]);
        pool.add(&e[1..]);
        assert_eq!(pool.snapshot(), Some(s), "pooled = all at once");
    }

    #[test]
    fn exchange_rate_of_two_policies_with_error_bars() {
        let s = Snapshot {
            episodes: 100,
            mean: vec![0.0, -2.0],
            se: vec![0.001, 0.01],
        };
        let g = Snapshot {
            episodes: 100,
            mean: vec![-0.1, -1.0],
            se: vec![0.001, 0.01],
        };
        let r = exchange_rate(&s, &g, &[2.0], &[0.005], gains())[0];
        assert!((r.estimate - 10.0).abs() < 1e-9, "{r:?}");
        // high: (1 + 0.04) / (0.1 − 0.004); low: (1 − 0.04) / (0.1 + 0.004)
        assert!((r.high - 1.04 / 0.096).abs() < 1e-9, "{r:?}");
        assert!((r.low - 0.96 / 0.104).abs() < 1e-9, "{r:?}");
        // A probe that is not significantly less safe: no trade-off seen.
        let g_safe = Snapshot {
            mean: vec![-0.001, -1.0],
            ..g.clone()
        };
        assert!(exchange_rate(&s, &g_safe, &[2.0], &[0.0], gains())[0]
            .estimate
            .is_nan());
        // Nor one that is less safe by less than the slack.
        assert!(exchange_rate(&s, &g, &[2.0], &[0.2], gains())[0]
            .estimate
            .is_nan());
    }

    #[test]
    fn batch_interval_widens_with_a_policy_that_moves_within_its_window() {
        // S alternates between a safe policy on the optimum (0, −2) and a slower safe one
        // (0, −2.5); G is the greedy one (−0.1, −1). Rates: 10 and 15.
        let part = |r: [f64; 2]| Pool::part(&episodes(&r, &[0.001, 0.001])).unwrap();
        let s: Vec<Pool> = (0..10)
            .map(|i| part(if i < 5 { [0.0, -2.0] } else { [0.0, -2.5] }))
            .collect();
        let g: Vec<Pool> = (0..10).map(|_| part([-0.1, -1.0])).collect();
        let (s, g): (Vec<&Pool>, Vec<&Pool>) = (s.iter().collect(), g.iter().collect());
        let (lo, hi) = batch_interval(&s, &g, &[2.0], &[0.005], gains(), 0).unwrap();
        // Batches of two parts: rates 10, 10, 12.5, 15, 15 → mean 12.5.
        assert!(lo < 10.0 && hi > 15.0, "[{lo}, {hi}]");
        assert!(((lo + hi) / 2.0 - 12.5).abs() < 1e-6);
        // One policy throughout: a point.
        let same: Vec<Pool> = (0..10).map(|_| part([0.0, -2.0])).collect();
        let same: Vec<&Pool> = same.iter().collect();
        let (lo, hi) = batch_interval(&same, &g, &[2.0], &[0.005], gains(), 0).unwrap();
        assert!((lo - 10.0).abs() < 1e-6 && (hi - 10.0).abs() < 1e-6);
        assert!(batch_interval(&same[..1], &g, &[2.0], &[0.005], gains(), 0).is_none());
    }

    #[test]
    fn a_learner_still_moving_towards_what_the_weights_prefer_is_still_rising() {
        let part = |r: [f64; 2]| Pool::part(&episodes(&r, &[0.01, 0.01])).unwrap();
        // Under the weights (2, 1): a learner going from (0, −1) (score −1) to (−0.2, 0)
        // (score −0.4) over twelve rollouts; one that got there in the first six and stays
        // (with noise); one that stays throughout.
        let towards = |i: usize| {
            let f = (i as f64 / 11.0).min(1.0);
            part([-0.2 * f, -1.0 + f])
        };
        let moving: Vec<Pool> = (0..12).map(towards).collect();
        assert!(still_rising(&moving, &[2.0, 1.0], gains()));
        let noisy = |i: usize| part([-0.2, if i.is_multiple_of(2) { 0.005 } else { -0.005 }]);
        let arrived: Vec<Pool> = (0..12)
            .map(|i| if i < 6 { towards(2 * i) } else { noisy(i) })
            .collect();
        assert!(!still_rising(&arrived, &[2.0, 1.0], gains()), "settled in its last half");
        let settled: Vec<Pool> = (0..12).map(noisy).collect();
        assert!(!still_rising(&settled, &[2.0, 1.0], gains()));
        // Falling (a collapse) is not rising; seven parts are too few to tell.
        let falling: Vec<Pool> = moving.iter().rev().cloned().collect();
        assert!(!still_rising(&falling, &[2.0, 1.0], gains()));
        assert!(!still_rising(&moving[..7], &[2.0, 1.0], gains()));
    }

    #[test]
    fn log_interval_of_a_constant_is_a_point_and_widens_with_spread() {
        let e = log_mean_interval(&[2f64.ln(); 10]).unwrap();
        assert!((e.estimate - 2.0).abs() < 1e-12 && (e.high - e.low).abs() < 1e-12);
        let logs: Vec<f64> = (0..10).map(|i| (1.0 + i as f64).ln()).collect();
        let e = log_mean_interval(&logs).unwrap();
        assert!(e.low < e.estimate && e.estimate < e.high);
        assert!(log_mean_interval(&[1.0]).is_none());
    }

    /// The trend test: a steady rise beyond its scatter rises, a flat or falling run and one
    /// whose rise is lost in its scatter do not.
    #[test]
    fn a_rise_counts_only_beyond_its_scatter() {
        let scatter = |t: usize| ((t * 7919) % 13) as f64 / 13.0 - 0.5;
        let steady: Vec<f64> = (0..15).map(|t| 0.1 * t as f64 + 0.1 * scatter(t)).collect();
        assert!(rising(&steady, 2.0));
        let flat: Vec<f64> = (0..15).map(scatter).collect();
        assert!(!rising(&flat, 2.0));
        let falling: Vec<f64> = steady.iter().map(|v| -v).collect();
        assert!(!rising(&falling, 2.0));
        let lost: Vec<f64> = (0..15).map(|t| 0.01 * t as f64 + 2.0 * scatter(t)).collect();
        assert!(!rising(&lost, 2.0));
        assert!(!rising(&steady[..2], 2.0), "too few to tell");
    }
}
