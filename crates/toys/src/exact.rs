//! Exact answers by exhaustive search: the Pareto front of a deterministic environment.
//!
//! The lexicographic toys start from a fixed state and step deterministically, so a
//! deterministic policy is just a sequence of actions and every achievable return vector is
//! the return of some path. [`pareto_front`] enumerates all paths over a finite action set by
//! dynamic programming over the environment's states (memoised on a state key), keeping at
//! each state only the non-dominated return vectors of its continuations. Linear
//! scalarisation and the lexicographic order are both monotone, so their optima always lie on
//! this front, and so do the thresholds [`threshold_weights`] computes.
//!
//! The search drives the real environment (cloned at every branch), so the answers it gives
//! are about the code under test, not about a separate model of it.

use std::collections::HashMap;
use std::hash::Hash;

use se_env::Env;

/// Two returns closer than this are treated as equal.
pub const EPS: f64 = 1e-9;

/// All non-dominated return vectors (discount `gamma`) of the paths from `env`'s current
/// state, choosing each step from `actions`. `key` must identify the state completely,
/// including the step count when the episode has a time limit.
pub fn pareto_front<E, K>(
    env: &E,
    actions: &[Vec<f32>],
    gamma: f64,
    key: &impl Fn(&E) -> K,
) -> Vec<Vec<f64>>
where
    E: Env + Clone,
    K: Hash + Eq,
{
    let mut memo = HashMap::new();
    front_from(env, actions, gamma, key, &mut memo)
}

fn front_from<E, K>(
    env: &E,
    actions: &[Vec<f32>],
    gamma: f64,
    key: &impl Fn(&E) -> K,
    memo: &mut HashMap<K, Vec<Vec<f64>>>,
) -> Vec<Vec<f64>>
where
    E: Env + Clone,
    K: Hash + Eq,
{
    let k = key(env);
    if let Some(front) = memo.get(&k) {
        return front.clone();
    }
    let spec = env.spec();
    let mut obs = vec![0.0f32; spec.obs_dim()];
    let mut reward = vec![0.0f32; spec.num_objectives()];
    let mut candidates = Vec::new();
    for action in actions {
        let mut next = env.clone();
        let status = next.step(action, &mut obs, &mut reward);
        let r: Vec<f64> = reward.iter().map(|&x| x as f64).collect();
        if status.done() {
            candidates.push(r);
        } else {
            for tail in front_from(&next, actions, gamma, key, memo) {
                candidates.push(r.iter().zip(&tail).map(|(a, b)| a + gamma * b).collect());
            }
        }
    }
    let front = non_dominated(candidates);
    memo.insert(k, front.clone());
    front
}

/// `a` is at least as good as `b` in every objective and better in one.
fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| *x >= y - EPS) && a.iter().zip(b).any(|(x, y)| *x > y + EPS)
}

fn same(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| (x - y).abs() <= EPS)
}

/// The non-dominated points of `points`, duplicates removed.
pub fn non_dominated(points: Vec<Vec<f64>>) -> Vec<Vec<f64>> {
    let mut kept: Vec<Vec<f64>> = Vec::new();
    for p in points {
        if kept.iter().any(|q| dominates(q, &p) || same(q, &p)) {
            continue;
        }
        kept.retain(|q| !dominates(&p, q));
        kept.push(p);
    }
    kept
}

/// Is `a` lexicographically greater than `b` (objective 0 ranks first)?
fn lex_greater(a: &[f64], b: &[f64]) -> bool {
    for (x, y) in a.iter().zip(b) {
        if *x > y + EPS {
            return true;
        }
        if *x < y - EPS {
            return false;
        }
    }
    false
}

/// The lexicographically best point, objective 0 ranking first.
pub fn lex_best(front: &[Vec<f64>]) -> Vec<f64> {
    let mut best = front[0].clone();
    for p in &front[1..] {
        if lex_greater(p, &best) {
            best = p.clone();
        }
    }
    best
}

/// The best point when objective `first` ranks above all others (then the rest in order):
/// with `first` = the last objective, the task-greedy behaviour with ties broken by safety.
pub fn lex_best_with_first(front: &[Vec<f64>], first: usize) -> Vec<f64> {
    let reorder = |p: &Vec<f64>| {
        let mut q = vec![p[first]];
        q.extend(
            p.iter()
                .enumerate()
                .filter(|(i, _)| *i != first)
                .map(|(_, v)| *v),
        );
        q
    };
    let mut best = &front[0];
    for p in &front[1..] {
        if lex_greater(&reorder(p), &reorder(best)) {
            best = p;
        }
    }
    best.clone()
}

/// Every point that maximises `Σ_j w_j R_j` (several when there is a tie).
pub fn scalarised_optima(front: &[Vec<f64>], weights: &[f64]) -> Vec<Vec<f64>> {
    let value = |p: &Vec<f64>| p.iter().zip(weights).map(|(r, w)| r * w).sum::<f64>();
    let best = front.iter().map(value).fold(f64::NEG_INFINITY, f64::max);
    front
        .iter()
        .filter(|p| value(p) >= best - 1e-7)
        .cloned()
        .collect()
}

/// The smallest weights `w` (one per objective, the last fixed at 1) for which the
/// lexicographic optimum `L` maximises `Σ_j w_j R_j`, found from the lowest priority up:
/// `w_j = max(0, max_P Σ_{k>j} w_k (P_k − L_k) / (L_j − P_j))` over the points `P` that tie
/// with `L` on objectives `0..j` and are worse on `j`. Any `w` strictly above these,
/// component by component, makes `L` the unique scalarised optimum provided `L` is also best
/// on every lower objective among the points worse above it (true for the toys here: their
/// lexicographic optima incur no cost at all on the higher objectives).
pub fn threshold_weights(front: &[Vec<f64>]) -> Vec<f64> {
    let best = lex_best(front);
    let m = best.len();
    let mut w = vec![0.0; m];
    w[m - 1] = 1.0;
    for j in (0..m - 1).rev() {
        let mut wj: f64 = 0.0;
        for p in front {
            let ties_above = (0..j).all(|i| (p[i] - best[i]).abs() <= EPS);
            if ties_above && p[j] < best[j] - EPS {
                let gain: f64 = (j + 1..m).map(|k| w[k] * (p[k] - best[k])).sum();
                wj = wj.max(gain / (best[j] - p[j]));
            }
        }
        w[j] = wj;
    }
    w
}

/// `Σ_{k<n} γ^k`: the discounted value of `n` unit rewards from the first step on.
pub fn geometric(gamma: f64, n: usize) -> f64 {
    (0..n).map(|k| gamma.powi(k as i32)).sum()
}

/// `Σ_{k∈steps} γ^k`: the discounted value of unit rewards at the given (0-based) steps.
pub fn at_steps(gamma: f64, steps: impl IntoIterator<Item = usize>) -> f64 {
    steps.into_iter().map(|k| gamma.powi(k as i32)).sum()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn pruning_keeps_exactly_the_non_dominated_points() {
        let pts = vec![
            vec![0.0, -2.0],
            vec![-1.0, -1.0],
            vec![-1.0, -1.5],
            vec![0.0, -2.0],
            vec![-2.0, -1.0],
        ];
        let front = non_dominated(pts);
        assert_eq!(front, vec![vec![0.0, -2.0], vec![-1.0, -1.0]]);
    }

    #[test]
    fn threshold_of_two_points_is_their_exchange_rate() {
        // Safe (0, −2) vs unsafe (−2, −1): one unit of task for two of safety → w* = 0.5.
        let front = vec![vec![0.0, -2.0], vec![-2.0, -1.0]];
        assert_eq!(lex_best(&front), vec![0.0, -2.0]);
        assert_eq!(lex_best_with_first(&front, 1), vec![-2.0, -1.0]);
        assert_eq!(threshold_weights(&front), vec![0.5, 1.0]);
        assert_eq!(
            scalarised_optima(&front, &[0.6, 1.0]),
            vec![vec![0.0, -2.0]]
        );
        assert_eq!(
            scalarised_optima(&front, &[0.4, 1.0]),
            vec![vec![-2.0, -1.0]]
        );
    }

    #[test]
    fn geometric_sums() {
        assert_eq!(geometric(1.0, 8), 8.0);
        assert!((geometric(0.5, 3) - 1.75).abs() < 1e-15);
        assert!((at_steps(0.5, [1, 2]) - 0.75).abs() < 1e-15);
    }
}
