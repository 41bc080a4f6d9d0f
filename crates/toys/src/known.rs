//! What the tests know about a lexicographic toy before any training: [`KnownAnswer`].

/// The discount factor the trainer optimises; every toy states its answers for it too.
pub const GAMMA: f64 = 0.99;

/// The hand-computed answer of a lexicographic toy, proved by the exhaustive search in the
/// crate's tests. All vectors are in **priority order** (highest first), which for the toys
/// is also the env's objective order.
#[derive(Clone, Debug, PartialEq)]
pub struct KnownAnswer {
    /// Registry name of the env.
    pub env: &'static str,
    /// Objective names, highest priority first.
    pub objectives: Vec<&'static str>,
    /// The lexicographically optimal behaviour, in words.
    pub optimal_behaviour: &'static str,
    /// Undiscounted episode return of every objective under the lexicographic optimum.
    pub optimal_returns: Vec<f64>,
    /// The same, discounted with [`GAMMA`] (the discounted lexicographic optimum, which is
    /// the same behaviour).
    pub optimal_returns_discounted: Vec<f64>,
    /// What a policy that maximises the lowest-priority objective alone does.
    pub task_greedy_behaviour: &'static str,
    /// Undiscounted returns of the task-greedy behaviour (ties on the task broken by the
    /// higher objectives).
    pub task_greedy_returns: Vec<f64>,
    /// The smallest weights (lowest-priority weight 1) for which the scalarised optimum
    /// `Σ_j w_j R_j` is the lexicographic one, on undiscounted returns: any weights strictly
    /// above these, component by component, embed the order. For `m = 2` this is
    /// `[w*, 1]`; for `m = 3` the thresholds are found from the bottom up (see
    /// [`crate::exact::threshold_weights`]).
    pub w_star: Vec<f64>,
    /// The same thresholds on returns discounted with [`GAMMA`].
    pub w_star_discounted: Vec<f64>,
    /// Per objective, how far below the optimal undiscounted return a mean evaluation
    /// return may fall and still count as optimal (see [`KnownAnswer::is_lex_optimal`]).
    pub tolerances: Vec<f64>,
}

impl KnownAnswer {
    /// Did a policy whose mean undiscounted episode returns (priority order) are `returns`
    /// reach the lexicographic optimum? True when every objective is within its tolerance
    /// of the optimal return: `returns[j] ≥ optimal_returns[j] − tolerances[j]` for all `j`.
    /// The optimum is the best achievable on the first objective, so this checks the
    /// objectives in priority order: a policy that trades safety for task fails on safety.
    pub fn is_lex_optimal(&self, returns: &[f64]) -> bool {
        returns.len() == self.optimal_returns.len()
            && returns
                .iter()
                .zip(&self.optimal_returns)
                .zip(&self.tolerances)
                .all(|((r, best), tol)| *r >= best - tol)
    }

    /// `w_star[0]`: the safety weight threshold of a two-objective toy.
    pub fn w_star_safety(&self) -> f64 {
        self.w_star[0]
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn lex_check_applies_tolerances_in_order() {
        let k = KnownAnswer {
            env: "t",
            objectives: vec!["safety", "task"],
            optimal_behaviour: "",
            optimal_returns: vec![0.0, -2.0],
            optimal_returns_discounted: vec![0.0, -2.0],
            task_greedy_behaviour: "",
            task_greedy_returns: vec![-2.0, -1.0],
            w_star: vec![0.5, 1.0],
            w_star_discounted: vec![0.5, 1.0],
            tolerances: vec![0.5, 0.5],
        };
        assert!(k.is_lex_optimal(&[0.0, -2.0]));
        assert!(k.is_lex_optimal(&[-0.4, -2.4]));
        assert!(
            !k.is_lex_optimal(&[-2.0, -1.0]),
            "the greedy return is not optimal"
        );
        assert!(!k.is_lex_optimal(&[0.0, -2.6]), "safe but too slow");
        assert!(!k.is_lex_optimal(&[0.0]), "wrong length");
    }
}
