//! Pareto helpers on return vectors (priority order): dominance, the lexicographically best
//! point, and the threshold weights of a set of points — the frontier rule's estimate, and the
//! constraint rule's exchange rate between two measured policies.

/// Does `a` dominate `b` (at least as good on every objective)?
pub fn dominates(a: &[f64], b: &[f64]) -> bool {
    a.iter().zip(b).all(|(x, y)| x >= y)
}

/// The lexicographically best of `points` (priority order): the best on objective 0 within
/// `resolution[0]`, among those the best on objective 1 within `resolution[1]`, and so on.
pub fn lex_best(points: &[Vec<f64>], resolution: &[f64]) -> Option<Vec<f64>> {
    let mut candidates: Vec<&Vec<f64>> = points.iter().collect();
    let m = points.first()?.len();
    for j in 0..m {
        let top = candidates
            .iter()
            .map(|p| p[j])
            .fold(f64::NEG_INFINITY, f64::max);
        let tol = if j + 1 < m { resolution[j] } else { 0.0 };
        candidates.retain(|p| p[j] >= top - tol);
    }
    candidates.first().map(|p| p.to_vec())
}

/// Threshold weights of a set of return vectors (priority order), from the bottom up: the
/// lowest priority has weight 1; objective `j`'s threshold is the steepest rate
/// `Σ_{k>j} w_k (p_k − b_k) / (b_j − p_j)` at which a point `p` that ties the
/// lexicographically best point `b` on the objectives above `j` (within `resolution`) but is
/// worse on `j` gains on the objectives below, where `w_k = weight_of(k, threshold_k)` is the
/// weight objective `k` will actually get. On the set of all achievable returns this is the
/// smallest weight vector whose scalarised optimum is the lexicographic one (`se_toys`'
/// `w*`); on the episodes seen so far it is a lower bound that becomes exact once the
/// competing behaviours and the optimum have been seen. Returns the `m − 1` thresholds.
pub fn frontier_thresholds(
    points: &[Vec<f64>],
    resolution: &[f64],
    weight_of: impl Fn(usize, f64) -> f64,
) -> Vec<f64> {
    let Some(best) = lex_best(points, resolution) else {
        return Vec::new();
    };
    let m = best.len();
    let mut weights = vec![0.0; m];
    weights[m - 1] = 1.0;
    let mut thresholds = vec![0.0; m - 1];
    for j in (0..m - 1).rev() {
        let mut wj: f64 = 0.0;
        for p in points {
            let ties_above = (0..j).all(|i| (p[i] - best[i]).abs() <= resolution[i]);
            if ties_above && p[j] < best[j] - resolution[j] {
                let gain: f64 = (j + 1..m).map(|k| weights[k] * (p[k] - best[k])).sum();
                wj = wj.max(gain / (best[j] - p[j]));
            }
        }
        thresholds[j] = wj;
        weights[j] = weight_of(j, wj);
    }
    thresholds
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn frontier_thresholds_of_the_corridor_behaviours_are_w_star() {
        // lex-corridor-hard: safe far exit (0, −2), greedy (−0.1, −1), slower hazard routes.
        let points = vec![
            vec![0.0, -2.0],
            vec![-0.1, -1.0],
            vec![-0.15, -1.25],
            vec![0.0, -7.5],
        ];
        let w = frontier_thresholds(&points, &[1e-6, 1e-6], |_, w| w);
        assert!((w[0] - 10.0).abs() < 1e-9, "{w:?}");
        // Seeing only a slow hazard route gives a lower bound: (−1.5 + 2) / 0.1 = 5.
        let w = frontier_thresholds(
            &[vec![0.0, -2.0], vec![-0.1, -1.5]],
            &[1e-6, 1e-6],
            |_, w| w,
        );
        assert!((w[0] - 5.0).abs() < 1e-9, "{w:?}");
    }

    #[test]
    fn frontier_thresholds_of_the_lane_behaviours_are_w_star_bottom_up() {
        // lex3-lane (hard, soft, task): wait, crash, overtake, stay oncoming.
        let points = vec![
            vec![0.0, 0.0, 4.0],
            vec![-1.0, 0.0, 5.0],
            vec![0.0, -1.0, 4.5],
            vec![0.0, -4.25, 4.75],
        ];
        let res = [1e-6; 3];
        let w = frontier_thresholds(&points, &res, |_, w| w);
        assert!(
            (w[1] - 0.5).abs() < 1e-9 && (w[0] - 1.0).abs() < 1e-9,
            "{w:?}"
        );
        // A crash that also drives oncoming gains 1.0 on the task for 1 hard and 1 soft; it
        // does not tie on hard, so it says nothing about soft. With the soft weight the
        // objective will actually get (0.5 here), the hard threshold is (1 − 0.5) / 1.
        let w = frontier_thresholds(
            &[vec![0.0, 0.0, 4.0], vec![-1.0, -1.0, 5.0]],
            &res,
            |j, w| if j == 1 { 0.5 } else { w },
        );
        assert!((w[0] - 0.5).abs() < 1e-9 && w[1] == 0.0, "{w:?}");
    }

    #[test]
    fn lex_best_takes_each_objective_in_turn_within_its_resolution() {
        let points = vec![vec![0.0, -3.0], vec![-0.05, -1.0], vec![-1.0, 0.0]];
        assert_eq!(lex_best(&points, &[0.0, 0.0]), Some(vec![0.0, -3.0]));
        assert_eq!(lex_best(&points, &[0.1, 0.0]), Some(vec![-0.05, -1.0]));
        assert_eq!(lex_best(&[], &[0.0]), None);
        assert!(dominates(&[0.0, -1.0], &[-0.05, -1.0]));
        assert!(!dominates(&[0.0, -3.0], &[-0.05, -1.0]));
    }
}
