//! The probe at its end, for `lppo.extend_drifting_probe`: is it still drifting towards a
//! less safe behaviour (then it runs as long again, and its window starts afresh)? The rule's
//! doc, [`super::super`], says why.

use super::super::measure::{rising, weighted_return, Outcomes, Pool};
use super::super::Gains;
use super::Controller;

impl Controller {
    /// Whether the probe, over its pooled window so far (its snapshots in their order), is
    /// still drifting towards a less safe behaviour: its return under the floor weights
    /// (`Σ_j floor_j J_j + J_lowest`, what the probe learns) still rises while some higher
    /// priority's return falls ([`rising`], the least-squares slope that
    /// `lppo.hold_while_dominated` and the stand-ins' lower-bound sign read). A probe
    /// converged at the floor does neither; one that has found what the floor prefers and is
    /// still trimming it (a greedy route losing its wasted steps) gains at the task without
    /// giving up safety; one still trading safety for task at the floor's prices has not
    /// reached what the floor prefers, and the rate read off its window is the rate to
    /// whatever less safe behaviour it had begun to take (`lex-delay-hard`: one hazard step,
    /// 0.51 `w*`, where the floor prefers the greedy route).
    ///
    /// Only a probe between behaviours counts: where more than half of its window's episodes
    /// repeat one return vector exactly (the share test of `lppo.outcome_rate`; the outcomes
    /// are tallied with that key only), the probe has settled on a behaviour, and a slow drift
    /// away from it is a learner stuck near a local optimum of the floor's objective, which
    /// more time on the same networks does not take far (`lex-delay-hard` at default
    /// settings, the probe run on to 0.4: seed 0 from waiting to the hazard route two steps
    /// slow, seed 4 to one hazard step; docs/lppo-rules.md, "A drifting probe runs as long
    /// again").
    ///
    /// And only a probe between *behaviours*: where most of its window's episodes repeat no
    /// other episode's return vector (continuous actions, noisy rewards), its trend is as much
    /// a policy refining along a continuous front as one moving between routes, and the
    /// longer probe comes out of a final phase such a learner needs (`lex-boundary-hard` seed
    /// 2 at default settings: run on to 0.4, its `π_r` ended 0.15 over the limit). Without
    /// the outcomes tallied neither test can be made, and the probe is left alone.
    pub fn probe_drifting(&self, floor: &[f64], gains: Gains) -> bool {
        let episodes = self.probe.snapshot().map_or(0, |s| s.episodes);
        let repeated: usize = self
            .probe_outcomes
            .repeated()
            .iter()
            .map(|o| o.episodes)
            .sum();
        if 2 * repeated <= episodes || self.probe_outcomes.dominant_share() > 0.5 {
            return false;
        }
        let k = self.log_weights.len();
        let trend = |weights: &[f64]| {
            let values: Vec<f64> = self
                .probe_parts
                .iter()
                .filter_map(|p| weighted_return(p, weights).map(|(mean, _)| mean))
                .collect();
            rising(&values, gains.z)
        };
        let at_floor: Vec<f64> = floor.iter().copied().chain([1.0]).collect();
        let less_safe = |j: usize| -> Vec<f64> {
            (0..=k).map(|i| if i == j { -1.0 } else { 0.0 }).collect()
        };
        trend(&at_floor) && (0..k).any(|j| trend(&less_safe(j)))
    }

    /// Forget the probe's pooled window: the probe runs on, and its window is the second half
    /// of the longer probe (which starts where the first probe ended).
    pub fn restart_probe_window(&mut self) {
        self.probe = Pool::default();
        self.probe_parts.clear();
        self.probe_outcomes = Outcomes::default();
    }
}

#[cfg(test)]
mod tests {
    use super::super::super::test_support::gains;
    use super::super::super::Gains;
    use super::super::{Controller, Phase};
    use crate::lagrange::{Evidence, LppoConfig, MultiplierStep, Multipliers, SavedMultipliers};

    /// The test gains with the outcomes tallied (`lppo.outcome_rate`).
    fn tallied() -> Gains {
        Gains {
            outcomes: true,
            ..gains()
        }
    }

    /// A probe of `parts` rollouts at the floor 2, each of ten episodes on the segment between
    /// `O` = (0, −5) and `G` = (−1, −1): `share(i)` of rollout `i`'s episodes at `G`, the
    /// rest at `O`, plus a little noise so rollouts are not identical.
    fn probe(share: impl Fn(usize) -> f64, parts: usize) -> Controller {
        let mut c = Controller::new(&[2.0], &[20.0]);
        let g = tallied();
        for i in 0..parts {
            let at_g = (share(i) * 10.0).round() as usize;
            let returns: Vec<Vec<f64>> = (0..10)
                .map(|e| {
                    let wobble = 0.01 * ((i * 10 + e) % 7) as f64;
                    if e < at_g {
                        vec![-1.0, -1.0 - wobble]
                    } else {
                        vec![0.0, -5.0 - wobble]
                    }
                })
                .collect();
            c.step(&returns, Phase::Probe { pooling: true }, &[2.0], g, 0.1);
        }
        c
    }

    #[test]
    fn a_probe_still_trading_safety_for_task_at_the_floor_is_drifting() {
        // The floor 2 prefers G (−3 against −5): a probe whose share of G grows is drifting.
        let c = probe(|i| 0.05 * i as f64, 16);
        assert!(c.probe_drifting(&[2.0], tallied()));
    }

    #[test]
    fn a_probe_whose_episodes_do_not_repeat_is_left_alone() {
        // The same drift, every episode's return its own (continuous actions, noisy rewards).
        let mut c = Controller::new(&[2.0], &[20.0]);
        for i in 0..16 {
            let at_g = i / 2;
            let returns: Vec<Vec<f64>> = (0..10)
                .map(|e| {
                    let own = 1e-4 * (i * 10 + e) as f64;
                    if e < at_g {
                        vec![-1.0 - own, -1.0]
                    } else {
                        vec![-own, -5.0]
                    }
                })
                .collect();
            c.step(&returns, Phase::Probe { pooling: true }, &[2.0], tallied(), 0.1);
        }
        assert!(c.probe_outcomes.repeated().is_empty());
        assert!(!c.probe_drifting(&[2.0], tallied()));
    }

    #[test]
    fn a_settled_or_trimming_probe_is_not_drifting() {
        // Settled on a fixed mix of O and G.
        let settled = probe(|_| 0.6, 16);
        assert!(!settled.probe_drifting(&[2.0], tallied()));
        // All on G and getting faster: task rises, safety does not fall.
        let mut trimming = Controller::new(&[2.0], &[20.0]);
        for i in 0..16 {
            let returns: Vec<Vec<f64>> = (0..10)
                .map(|e| vec![-1.0, -3.0 + 0.1 * i as f64 - 0.01 * (e % 2) as f64])
                .collect();
            trimming.step(&returns, Phase::Probe { pooling: true }, &[2.0], tallied(), 0.1);
        }
        assert!(!trimming.probe_outcomes.repeated().is_empty());
        assert!(!trimming.probe_drifting(&[2.0], tallied()));
        // Moving back towards O (getting safer) is not drifting towards a less safe behaviour.
        let safer = probe(|i| 0.8 - 0.05 * i as f64, 16);
        assert!(!safer.probe_drifting(&[2.0], tallied()));
    }

    #[test]
    fn a_probe_settled_on_one_behaviour_is_not_drifting() {
        // Most episodes exactly at O, a growing share at G: the same trend, but the probe
        // repeats one outcome in more than half of its window.
        let mut c = Controller::new(&[2.0], &[20.0]);
        let g = tallied();
        for i in 0..16 {
            let returns: Vec<Vec<f64>> = (0..20)
                .map(|e| {
                    if e < i / 4 {
                        vec![-1.0, -1.0 - 0.01 * e as f64]
                    } else {
                        vec![0.0, -5.0]
                    }
                })
                .collect();
            c.step(&returns, Phase::Probe { pooling: true }, &[2.0], g, 0.1);
        }
        assert!(c.probe_outcomes.dominant_share() > 0.5);
        assert!(!c.probe_drifting(&[2.0], g));
        let mut untallied = c.clone();
        untallied.probe_outcomes = Default::default();
        assert!(!untallied.probe_drifting(&[2.0], g), "no outcomes: left alone");
    }

    #[test]
    fn restarting_the_window_forgets_the_probe() {
        let mut c = probe(|i| 0.05 * i as f64, 16);
        c.restart_probe_window();
        assert!(c.probe_parts.is_empty() && c.probe.snapshot().is_none());
        assert!(c.probe_outcomes.is_empty());
        assert!(!c.probe_drifting(&[2.0], tallied()));
    }

    /// Update `k` of 100 of a two-objective run: ten episodes, `at_g` of them at `G` =
    /// (−0.1, −1), the rest at `O` = (0, −2), each wobbling so no outcome holds half of them.
    fn drifting_update(mult: &mut Multipliers, k: usize, at_g: usize) -> MultiplierStep {
        let returns: Vec<Vec<f64>> = (0..10)
            .map(|e| {
                let wobble = 0.01 * (e % 5) as f64;
                if e < at_g {
                    vec![-0.1, -1.0 - wobble]
                } else {
                    vec![0.0, -2.0 - wobble]
                }
            })
            .collect();
        let evidence = Evidence {
            episode_discounted_returns: returns.clone(),
            episode_returns: returns,
            ..Evidence::default()
        };
        mult.update(&evidence, k as f64 / 100.0, (k + 1) as f64 / 100.0)
    }

    /// The default schedule (probe to 0.2, hold 0.1, settle at 0.7) on a probe whose share of
    /// `G` grows through its window: it runs on to 0.4 on its networks (no restart at 0.2),
    /// the restart comes at 0.4, the hold then, the settle at 0.9; the extension survives a
    /// checkpoint. Without the key, the schedule of before.
    #[test]
    fn a_drifting_probe_runs_as_long_again_and_the_schedule_follows() {
        let cfg = LppoConfig::default();
        assert!(cfg.extend_drifting_probe, "on by default");
        let mut mult = Multipliers::new(2, &cfg);
        for k in 0..20 {
            let step = drifting_update(&mut mult, k, k.saturating_sub(10) / 2);
            assert!(!step.restart, "the probe runs on at {k}");
        }
        assert!((mult.settles_at().unwrap() - 0.9).abs() < 1e-12);
        for k in 20..40 {
            let step = drifting_update(&mut mult, k, 5);
            assert_eq!(step.restart, k == 39, "fresh networks at the longer probe's end ({k})");
            assert_eq!(mult.coefficients(), vec![2.0, 1.0], "at the floor ({k})");
        }
        drifting_update(&mut mult, 40, 0);
        assert!((mult.coefficients()[0] - 22.0).abs() < 1e-9, "the hold");
        let json = serde_json::to_string(&mult.saved()).unwrap();
        assert!(json.contains("\"probe_extension\":0.2"), "{json}");
        let saved: SavedMultipliers = serde_json::from_str(&json).unwrap();
        let mut back = Multipliers::new(2, &cfg);
        back.restore(&saved).unwrap();
        let settle = back.settles_at().unwrap();
        assert!((settle - 0.9).abs() < 1e-12, "through a checkpoint");

        let off = LppoConfig {
            extend_drifting_probe: false,
            ..LppoConfig::default()
        };
        let mut before = Multipliers::new(2, &off);
        for k in 0..21 {
            let step = drifting_update(&mut before, k, k.saturating_sub(10) / 2);
            assert_eq!(step.restart, k == 19, "the probe ends at 0.2 ({k})");
        }
        assert_eq!(before.settles_at(), Some(0.7));
        assert!((before.coefficients()[0] - 22.0).abs() < 1e-9, "the hold at 0.2");
        let json = serde_json::to_string(&before.saved()).unwrap();
        assert!(!json.contains("probe_extension"), "left out where not extended");
    }

    /// A probe settled on `O` from the start (no trend) keeps the schedule.
    #[test]
    fn a_settled_probe_keeps_the_schedule() {
        let mut mult = Multipliers::new(2, &LppoConfig::default());
        for k in 0..21 {
            let step = drifting_update(&mut mult, k, 0);
            assert_eq!(step.restart, k == 19, "the probe ends at 0.2 ({k})");
        }
        assert_eq!(mult.settles_at(), Some(0.7));
    }
}
