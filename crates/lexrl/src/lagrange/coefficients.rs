//! The lexicographic coefficient formula and what every rule moves: the base weights `β`, the
//! multipliers `λ` and the weight floors, with the conversions between a multiplier and the
//! weight it gives (relative to the lowest priority), all in priority order.

use crate::lagrange::LppoConfig;

use super::SavedMultipliers;

/// The lexicographic coefficient formula, in priority order.
pub fn coefficients(beta: &[f64], lambdas: &[f64]) -> Vec<f64> {
    let m = beta.len();
    (0..m)
        .map(|j| {
            if j + 1 < m {
                beta[j] + lambdas[j] * beta[j + 1..].iter().sum::<f64>()
            } else {
                beta[j]
            }
        })
        .collect()
}

/// `β`, `λ` and the floors of a run with `m` objectives (`m − 1` multipliers).
#[derive(Clone, Debug, PartialEq)]
pub struct Coefficients {
    beta: Vec<f64>,
    lambdas: Vec<f64>,
    /// The weight floors as configured (`m − 1` values), or empty in a checkpoint written
    /// before floors were saved (then the base ratios `β_j / β_{m−1}`; see
    /// [`Coefficients::floor`]).
    floor: Vec<f64>,
}

impl Coefficients {
    /// The coefficients a run starts from: `β` and the floors from `cfg` (or their defaults),
    /// every `λ_j = lambda_init`, raised to its floor.
    pub fn new(m: usize, cfg: &LppoConfig) -> Self {
        let beta = if cfg.beta.is_empty() {
            (0..m).map(|j| (m - j) as f64).collect()
        } else {
            cfg.beta.clone()
        };
        let k = m.saturating_sub(1);
        let floor = if cfg.floor.len() == k {
            cfg.floor.clone()
        } else {
            (0..k).map(|j| beta[j] / beta[m - 1]).collect()
        };
        let mut c = Coefficients {
            beta,
            lambdas: vec![cfg.lambda_init; k],
            floor,
        };
        // Never start below the floor.
        for j in 0..k {
            c.lambdas[j] = c.lambdas[j].max(c.lambda_min(j));
        }
        c
    }

    /// The coefficients `c` (priority order).
    pub fn values(&self) -> Vec<f64> {
        coefficients(&self.beta, &self.lambdas)
    }

    /// The number of objectives `m`.
    pub fn objectives(&self) -> usize {
        self.beta.len()
    }

    pub fn beta(&self) -> &[f64] {
        &self.beta
    }

    /// The multipliers `λ_j`, `j < m−1`.
    pub fn lambdas(&self) -> &[f64] {
        &self.lambdas
    }

    pub fn lambda(&self, j: usize) -> f64 {
        self.lambdas[j]
    }

    pub fn set_lambda(&mut self, j: usize, lambda: f64) {
        self.lambdas[j] = lambda;
    }

    /// The weight floors (priority order, relative to the lowest priority).
    pub fn floor(&self) -> Vec<f64> {
        let m = self.beta.len();
        if self.floor.len() + 1 == m {
            self.floor.clone()
        } else {
            (0..m - 1)
                .map(|j| self.beta[j] / self.beta[m - 1])
                .collect()
        }
    }

    /// The smallest `λ_j`: the one whose weight is objective `j`'s floor (negative when the
    /// floor is below `β_j / β_{m−1}`).
    pub fn lambda_min(&self, j: usize) -> f64 {
        let m = self.beta.len();
        (self.floor()[j] * self.beta[m - 1] - self.beta[j]) / self.beta[j + 1..].iter().sum::<f64>()
    }

    /// Every multiplier at its floor (where a probe runs).
    pub fn lower_to_floor(&mut self) {
        for j in 0..self.lambdas.len() {
            self.lambdas[j] = self.lambda_min(j);
        }
    }

    /// The current weights of the higher priorities (relative to the lowest priority).
    pub fn weights(&self) -> Vec<f64> {
        let c = self.values();
        let lowest = c[c.len() - 1];
        c[..c.len() - 1].iter().map(|x| x / lowest).collect()
    }

    /// Sets every `λ_j` so that objective `j`'s weight is `weights[j]`.
    pub fn set_weights(&mut self, weights: &[f64]) {
        let m = self.beta.len();
        for (j, w) in weights.iter().enumerate() {
            self.lambdas[j] =
                (w * self.beta[m - 1] - self.beta[j]) / self.beta[j + 1..].iter().sum::<f64>();
        }
    }

    /// Moves every multiplier a fraction `eta` of the way to the value whose coefficient
    /// makes objective `j`'s weight (relative to the lowest priority) `(1 + margin)` times
    /// its estimated threshold `thresholds[j]`, never below its floor. A NaN threshold (no
    /// information) leaves its multiplier where it is. (The frontier and alignment rules.)
    pub fn track(&mut self, eta: f64, margin: f64, thresholds: &[f64]) {
        for (j, target) in self.target_lambdas(margin, thresholds, 1.0) {
            let lowest = self.lambda_min(j);
            let lambda = &mut self.lambdas[j];
            *lambda = (*lambda + eta * (target - *lambda)).max(lowest);
        }
    }

    /// `(j, λ_j)` for the coefficient `c_j = boost · max(floor_j, (1 + margin) · w_j) · c_{m−1}`,
    /// for every objective with a finite threshold `w_j`.
    pub fn target_lambdas(&self, margin: f64, thresholds: &[f64], boost: f64) -> Vec<(usize, f64)> {
        let m = self.beta.len();
        let lowest = self.beta[m - 1];
        let floor = self.floor();
        (0..m - 1)
            .filter(|&j| thresholds[j].is_finite())
            .map(|j| {
                let c = boost * (thresholds[j] * (1.0 + margin) * lowest).max(floor[j] * lowest);
                (
                    j,
                    ((c - self.beta[j]) / self.beta[j + 1..].iter().sum::<f64>())
                        .max(self.lambda_min(j)),
                )
            })
            .collect()
    }

    /// `β`, `λ` and the floors of a checkpoint, which must have as many objectives.
    pub fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        let m = self.beta.len();
        if saved.beta.len() != m || saved.lambdas.len() + 1 != m {
            return Err(format!(
                "the checkpoint's multipliers are for {} objectives ({} multipliers); this run has {m}",
                saved.beta.len(),
                saved.lambdas.len()
            ));
        }
        if !saved.floor.is_empty() && saved.floor.len() + 1 != m {
            return Err(format!(
                "the checkpoint's multipliers have {} floors; this run has {} higher priorities",
                saved.floor.len(),
                m - 1
            ));
        }
        self.beta = saved.beta.clone();
        self.lambdas = saved.lambdas.clone();
        self.floor = saved.floor.clone();
        Ok(())
    }

    /// The raw floors, as [`SavedMultipliers::floor`] holds them.
    pub(crate) fn saved_floor(&self) -> &[f64] {
        &self.floor
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn coefficient_formula_matches_hand_values() {
        assert_eq!(coefficients(&[2.0, 1.0], &[0.0]), vec![2.0, 1.0]);
        assert_eq!(coefficients(&[2.0, 1.0], &[3.5]), vec![5.5, 1.0]);
        // m = 3: c0 = 3 + λ0·(2+1), c1 = 2 + λ1·1, c2 = 1
        assert_eq!(
            coefficients(&[3.0, 2.0, 1.0], &[1.0, 0.5]),
            vec![6.0, 2.5, 1.0]
        );
    }

    #[test]
    fn multipliers_start_at_lambda_init_raised_to_the_floor_and_convert_to_weights() {
        let cfg = LppoConfig {
            lambda_init: 1.0,
            floor: vec![10.0, 1.0],
            ..LppoConfig::default()
        };
        let mut c = Coefficients::new(3, &cfg); // β = [3, 2, 1]
        assert_eq!(c.beta(), &[3.0, 2.0, 1.0]);
        // λ₀ = 1 gives weight 3 + 3 = 6 < 10: raised to (10 − 3)/3; λ₁ = 1 gives 3 ≥ 1.
        assert!((c.lambda(0) - 7.0 / 3.0).abs() < 1e-12 && c.lambda(1) == 1.0);
        assert!((c.weights()[0] - 10.0).abs() < 1e-12);
        c.set_weights(&[12.0, 4.0]);
        assert!((c.weights()[0] - 12.0).abs() < 1e-12 && (c.weights()[1] - 4.0).abs() < 1e-12);
        c.lower_to_floor();
        assert!((c.weights()[0] - 10.0).abs() < 1e-12 && (c.weights()[1] - 1.0).abs() < 1e-12);
        assert!(c.lambda(1) < 0.0, "a floor below β₁/β₂ = 2 needs λ < 0");
    }
}
