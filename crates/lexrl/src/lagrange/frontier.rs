//! The frontier rule (`signal = "frontier"`, the presets' rule): *measure the trade-off, then
//! embed it*. Every finished episode's return vector goes into an archive of the non-dominated
//! ones. The archive's threshold weights ([`super::pareto::frontier_thresholds`], the same
//! computation as `se_toys`' proved `w*`, applied to what the learner has seen) are the
//! steepest rate at which an observed behaviour gains on the lower objectives per unit of
//! objective `j` given up, against the lexicographically best observed episode. Each `λ_j`
//! moves a fraction `η` of the way to the value whose weight is
//! `max(floor_j, (1 + margin)·ŵ_j)` (worked from the bottom up). Returns closer than
//! `resolution` count as equal — with `scale_free` a fraction of the spread of each
//! objective's archived returns.
//!
//! The estimate is a lower bound until the competing behaviour has been *seen*, so a probe
//! comes first ([`super::probe`]): for the first `explore_frac` of training the multipliers
//! stay at the floor and the policy learns what the base coefficients `β` prefer — in the hard
//! regime the task-greedy route, which is exactly the competitor `w*` is about. Then
//! (`restart`) the networks are re-initialised, since a policy settled on the hazard route
//! would not leave it, and the multipliers start at `restart_boost` times their targets and
//! relax towards them, so the fresh policy learns the higher priorities first. Without
//! `restart` the multipliers start at `lambda_init` and hold there while exploring. With no
//! new information (empty archive) a multiplier stays where it is.
//!
//! The rule is exact on deterministic discrete toys but reads single episodes, which is
//! optimistic on noisy ones.

use crate::lagrange::LppoConfig;

use super::pareto::{dominates, frontier_thresholds};
use super::probe::Probe;
use super::{Coefficients, Evidence, Moment, Rule, SavedMultipliers};

/// The frontier rule: its settings and the archive.
#[derive(Clone, Debug, PartialEq)]
pub struct Frontier {
    probe: Probe,
    margin: f64,
    resolution: f64,
    scale_free: bool,
    restart_boost: f64,
    /// The non-dominated episode return vectors seen so far (priority order).
    archive: Vec<Vec<f64>>,
}

impl Frontier {
    /// The non-dominated episode return vectors seen so far (priority order).
    pub fn archive(&self) -> &[Vec<f64>] {
        &self.archive
    }

    /// Adds episode return vectors of `m` objectives to the archive, keeping only
    /// non-dominated ones.
    fn remember(&mut self, returns: &[Vec<f64>], m: usize) {
        for r in returns {
            if r.len() != m || r.iter().any(|x| !x.is_finite()) {
                continue;
            }
            if self.archive.iter().any(|a| dominates(a, r)) {
                continue;
            }
            self.archive.retain(|a| !dominates(r, a));
            self.archive.push(r.clone());
        }
    }

    /// The threshold weights of the archive (see [`frontier_thresholds`]), lower objectives at
    /// their *target* weights. `None` while the archive is empty.
    fn thresholds(&self, c: &Coefficients) -> Option<Vec<f64>> {
        if self.archive.is_empty() {
            return None;
        }
        let m = c.objectives();
        let resolution: Vec<f64> = (0..m)
            .map(|j| {
                if self.scale_free {
                    let (lo, hi) = self
                        .archive
                        .iter()
                        .fold((f64::INFINITY, f64::NEG_INFINITY), |(lo, hi), r| {
                            (lo.min(r[j]), hi.max(r[j]))
                        });
                    self.resolution * (hi - lo)
                } else {
                    self.resolution
                }
            })
            .collect();
        let floor = c.floor();
        Some(frontier_thresholds(
            &self.archive,
            &resolution,
            |j, w: f64| (w * (1.0 + self.margin)).max(floor[j]),
        ))
    }
}

impl Rule for Frontier {
    fn new(cfg: &LppoConfig, coefficients: &mut Coefficients) -> Self {
        let probe = Probe::new(cfg);
        // With the restart, the probe explores on the floor coefficients.
        if probe.restarts() {
            coefficients.lower_to_floor();
        }
        Frontier {
            probe,
            margin: cfg.margin,
            resolution: cfg.resolution,
            scale_free: cfg.scale_free,
            restart_boost: cfg.restart_boost,
            archive: Vec::new(),
        }
    }

    fn update(&mut self, c: &mut Coefficients, evidence: &Evidence, now: Moment) -> Vec<f64> {
        self.remember(&evidence.episode_returns, c.objectives());
        let thresholds = self.thresholds(c);
        if now.progress >= self.probe.explore_frac {
            if let Some(t) = &thresholds {
                c.track(now.eta, self.margin, t);
            }
        }
        thresholds.unwrap_or_else(|| vec![f64::NAN; c.lambdas().len()])
    }

    /// At the probe's end (with `restart`): each multiplier to the value whose weight is
    /// `restart_boost` times its target, so that the fresh policy learns the higher
    /// priorities first and then relaxes towards the measured thresholds (the archive is
    /// kept).
    fn restart(&mut self, c: &mut Coefficients, before: f64, after: f64) -> bool {
        if !self.probe.restarts_between(before, after) {
            return false;
        }
        let thresholds = self
            .thresholds(c)
            .unwrap_or_else(|| vec![0.0; c.lambdas().len()]);
        for (j, lambda) in c.target_lambdas(self.margin, &thresholds, self.restart_boost) {
            c.set_lambda(j, lambda);
        }
        true
    }

    fn threshold_estimates(&self, c: &Coefficients) -> Option<Vec<f64>> {
        self.thresholds(c)
    }

    fn save(&self, saved: &mut SavedMultipliers) {
        saved.archive = self.archive.clone();
    }

    fn restore(&mut self, saved: &SavedMultipliers) -> Result<(), String> {
        let m = saved.beta.len();
        if let Some(bad) = saved.archive.iter().find(|r| r.len() != m) {
            return Err(format!(
                "the checkpoint's archive holds a return vector of {} objectives; this run has {m}",
                bad.len()
            ));
        }
        self.archive = saved.archive.clone();
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::lagrange::{Multipliers, Signal};

    fn frontier_cfg() -> LppoConfig {
        LppoConfig {
            signal: Signal::Frontier,
            scale_free: false,
            resolution: 1e-6,
            margin: 0.2,
            eta: 1.0,
            explore_frac: 0.0,
            ..LppoConfig::default()
        }
    }

    fn episodes(returns: &[[f64; 2]]) -> Evidence {
        Evidence {
            episode_returns: returns.iter().map(|r| r.to_vec()).collect(),
            ..Evidence::default()
        }
    }

    #[test]
    fn frontier_tracks_the_threshold_times_one_plus_margin_never_below_beta() {
        let cfg = frontier_cfg();
        let mut mult = Multipliers::new(2, &cfg); // β = [2, 1]
        mult.update(&episodes(&[[0.0, -2.0], [-0.1, -1.0]]), 0.5, 0.51);
        // target c = 1.2 · 10 · 1 = 12 → λ = (12 − 2) / 1 = 10 with η = 1.
        assert!(
            (mult.coefficients()[0] - 12.0).abs() < 1e-9,
            "{:?}",
            mult.lambdas()
        );
        // Easy regime: a threshold below β₁/β₂ leaves the coefficient at β.
        let mut easy = Multipliers::new(2, &cfg);
        easy.update(&episodes(&[[0.0, -2.0], [-2.0, -1.0]]), 0.5, 0.51);
        assert_eq!(easy.coefficients(), vec![2.0, 1.0]);
    }

    #[test]
    fn frontier_keeps_lambda_without_evidence_and_archives_only_non_dominated_returns() {
        let cfg = LppoConfig {
            lambda_init: 4.0,
            restart: false,
            ..frontier_cfg()
        };
        let mut rule = Frontier::new(&cfg, &mut Coefficients::new(2, &cfg));
        let mut c = Coefficients::new(2, &cfg);
        let now = Moment {
            progress: 0.5,
            eta: 1.0,
            tau: 0.0,
        };
        rule.update(&mut c, &Evidence::default(), now);
        assert_eq!(c.lambdas(), &[4.0], "no episode yet: no information");
        let evidence = episodes(&[[0.0, -3.0], [0.0, -2.0], [-0.1, -1.0], [-0.2, -1.0]]);
        rule.update(&mut c, &evidence, now);
        assert_eq!(rule.archive(), &[vec![0.0, -2.0], vec![-0.1, -1.0]]);
    }

    #[test]
    fn exploration_holds_the_base_coefficients_and_the_restart_boosts_the_target() {
        let cfg = LppoConfig {
            explore_frac: 0.2,
            restart: true,
            restart_boost: 3.0,
            ..frontier_cfg()
        };
        let mut mult = Multipliers::new(2, &cfg);
        assert_eq!(mult.lambdas(), &[0.0], "the probe explores on β");
        let step = mult.update(&episodes(&[[0.0, -2.0], [-0.1, -1.0]]), 0.1, 0.15);
        assert!(!step.restart);
        assert_eq!(mult.lambdas(), &[0.0], "still exploring");
        let step = mult.update(&Evidence::default(), 0.15, 0.2);
        assert!(step.restart, "the probe ends: fresh networks");
        assert_eq!(step.coefficients, vec![2.0, 1.0], "before the boost");
        assert!((mult.coefficients()[0] - 36.0).abs() < 1e-9, "3 × 12");
        let step = mult.update(&Evidence::default(), 0.3, 0.35);
        assert!(!step.restart);
        assert!(
            (mult.coefficients()[0] - 12.0).abs() < 1e-9,
            "η = 1: straight to the target"
        );
    }
}
