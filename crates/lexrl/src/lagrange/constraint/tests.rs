//! The constraint rule end to end on synthetic evidence, through [`Multipliers`]: a probe at
//! the floor sees the greedy behaviour, the measurement phase the safe one; their exchange
//! rate is lex-corridor-hard's `w* = 10`.

use crate::lagrange::LppoConfig;
use crate::lagrange::{Evidence, MultiplierStep, Multipliers, SavedMultipliers, Signal};

/// Update `k`'s evidence from the greedy behaviour (safety −0.1, task ≈ −1) and from the
/// safe one (safety 0, task ≈ −2): four episodes each, the task wobbling by 0.01.
fn greedy(k: usize) -> Evidence {
    of([-0.1, -1.0], k)
}

fn safe(k: usize) -> Evidence {
    of([0.0, -2.0], k)
}

/// Four episodes at `r`, the task wobbling by 0.01 with `k`.
fn of(r: [f64; 2], k: usize) -> Evidence {
    both(vec![vec![r[0], r[1] - 0.01 * (k % 2) as f64]; 4])
}

/// Evidence whose episodes have `returns`, undiscounted and discounted alike.
fn both(returns: Vec<Vec<f64>>) -> Evidence {
    Evidence {
        episode_discounted_returns: returns.clone(),
        episode_returns: returns,
        ..Evidence::default()
    }
}

/// The untrained probe: a wanderer that never reaches the hazard (0, −7.5).
fn untrained() -> Evidence {
    both(vec![vec![-0.1, -1.0], vec![0.0, -7.5], vec![-0.2, -3.0]])
}

/// Update `k` of 100 (progress `k/100` to `(k+1)/100`).
fn update(mult: &mut Multipliers, evidence: &Evidence, k: usize) -> MultiplierStep {
    mult.update(evidence, k as f64 / 100.0, (k + 1) as f64 / 100.0)
}

/// `mult` through a checkpoint: its saved form as JSON, restored into fresh multipliers.
fn round_trip(mult: &Multipliers, cfg: &LppoConfig) -> Multipliers {
    let json = serde_json::to_string(&mult.saved()).unwrap();
    let saved: SavedMultipliers = serde_json::from_str(&json).unwrap();
    let mut back = Multipliers::new(2, cfg);
    back.restore(&saved).unwrap();
    assert_eq!(
        serde_json::to_string(&back.saved()).unwrap(),
        json,
        "the state survives a checkpoint"
    );
    back
}

/// The settled weight is the larger of `1.5 × ŵ_hi` and `2·ŵ` (`lppo.noise_margin`), and
/// the state survives a JSON round trip (checkpoints) with its NaNs.
#[test]
fn constraint_rule_measures_the_rate_between_probe_and_safe_policy() {
    let cfg = LppoConfig::default();
    assert_eq!(cfg.signal, Signal::Constraint, "the default rule");
    let mut mult = Multipliers::new(2, &cfg);
    assert_eq!(
        mult.coefficients(),
        vec![2.0, 1.0],
        "the probe runs at the floor"
    );
    for k in 0..20 {
        let step = update(&mut mult, &greedy(k), k);
        assert_eq!(
            step.restart,
            k == 19,
            "fresh networks after the probe ({k})"
        );
    }
    for k in 20..30 {
        update(&mut mult, &safe(k), k);
        assert!(
            (mult.coefficients()[0] - 22.0).abs() < 1e-9,
            "held at the start"
        );
    }
    // The controller: the safe policy meets its constraint easily, so the weight falls.
    for k in 30..70 {
        update(&mut mult, &safe(k), k);
    }
    assert!(mult.coefficients()[0] < 5.0, "{:?}", mult.coefficients());
    mult = round_trip(&mult, &cfg);
    update(&mut mult, &safe(70), 70);
    let report = &mult.threshold_report()[0];
    assert!((report.threshold.estimate - 10.0).abs() < 0.1, "{report:?}");
    assert!(report.threshold.low <= report.threshold.estimate && report.threshold.estimate <= report.threshold.high);
    let t = &report.threshold;
    assert!(
        (report.weight - (1.5 * t.high).max(2.0 * t.estimate)).abs() < 1e-9,
        "{report:?}"
    );
    assert!(!report.floored);
    assert!(report.controller.is_some(), "the controller's cross-check");
    let back = round_trip(&mult, &cfg);
    assert_eq!(back.coefficients(), mult.coefficients());
}

/// A floor of 0 and a warm-up that lasts past the probe (the fresh networks learn the
/// task alone first): the probe's actor learns at the floor all along (the warm-up scales
/// 0 to 0), so `G` is pooled and the rate measured; before, `G` waited for the warm-up's
/// end, stayed empty, and the weight was "floored" at 0.
#[test]
fn a_probe_at_a_zero_floor_is_measured_during_a_longer_warm_up() {
    let cfg = LppoConfig {
        floor: vec![0.0],
        warmup_hold: 0.4,
        warmup_ramp: 0.2,
        settle_frac: 0.9,
        ..LppoConfig::default()
    };
    cfg.validate(2).unwrap();
    let mut mult = Multipliers::new(2, &cfg);
    for k in 0..20 {
        update(&mut mult, &greedy(k), k);
    }
    for k in 20..=90 {
        update(&mut mult, &safe(k), k);
    }
    let report = &mult.threshold_report()[0];
    assert!((report.threshold.estimate - 10.0).abs() < 0.1, "{report:?}");
    assert!(!report.floored, "{report:?}");
}

#[test]
fn the_constraint_rule_refuses_to_run_without_its_probe() {
    let cfg = LppoConfig {
        explore_frac: 0.0,
        ..LppoConfig::default()
    };
    let err = cfg.validate(2).unwrap_err();
    assert!(
        err.contains("lppo.explore_frac") && err.contains("probe"),
        "{err}"
    );
    let cfg = LppoConfig {
        tolerance: 0.0,
        ..LppoConfig::default()
    };
    assert!(cfg.validate(2).unwrap_err().contains("lppo.tolerance"));
    let cfg = LppoConfig {
        settle_frac: 0.25,
        ..LppoConfig::default()
    };
    assert!(cfg.validate(2).unwrap_err().contains("lppo.settle_frac"));
    let other_rule = LppoConfig {
        signal: Signal::Frontier,
        explore_frac: 0.0,
        tolerance: 0.0,
        ..LppoConfig::default()
    };
    assert!(
        other_rule.validate(2).is_ok(),
        "the constraint rule's checks"
    );
}

/// `restart = false`: the probe runs on the networks the rest of training keeps (a driver
/// the probe made competent stays one); no restart, and the rate is measured as with the
/// restart. Before, the rule had no probe without the restart, and the weight was always
/// "floored".
#[test]
fn without_the_restart_the_constraint_rule_probes_on_the_same_networks() {
    let cfg = LppoConfig {
        restart: false,
        ..LppoConfig::default()
    };
    cfg.validate(2).unwrap();
    let mut mult = Multipliers::new(2, &cfg);
    assert_eq!(
        mult.coefficients(),
        vec![2.0, 1.0],
        "the probe at the floor"
    );
    for k in 0..20 {
        assert!(
            !update(&mut mult, &greedy(k), k).restart,
            "no restart at {k}"
        );
        assert_eq!(mult.coefficients(), vec![2.0, 1.0]);
    }
    for k in 20..=70 {
        assert!(!update(&mut mult, &safe(k), k).restart, "no restart at {k}");
    }
    let report = &mult.threshold_report()[0];
    assert!((report.threshold.estimate - 10.0).abs() < 0.1, "{report:?}");
    assert!(!report.floored, "{report:?}");
}

/// lex-corridor-hard's failure mode: the fresh learner at the start weight takes the
/// hazard route (it reaches the near exit first) and keeps it, so `S` = `G` and the weight
/// would be floored. The rule sees the held policy no safer than the probe while an early
/// wanderer was safer, asks for fresh networks, holds again at 3 × the start, and
/// measures the rate once the second learner is safe.
#[test]
fn a_held_policy_that_learned_the_probe_gets_a_second_restart_and_a_boosted_hold() {
    let cfg = LppoConfig::default();
    let mut mult = Multipliers::new(2, &cfg);
    for k in 0..20 {
        let e = if k < 5 { untrained() } else { greedy(k) };
        update(&mut mult, &e, k);
    }
    for k in 20..31 {
        assert!(!update(&mut mult, &greedy(k), k).restart, "update {k}");
    }
    // The first control step: the held policy is the probe's.
    assert!(
        update(&mut mult, &greedy(31), 31).restart,
        "a second restart"
    );
    assert!(
        (mult.coefficients()[0] - 66.0).abs() < 1e-9,
        "the second hold at 3 × 22: {:?}",
        mult.coefficients()
    );
    for k in 32..70 {
        assert!(!update(&mut mult, &safe(k), k).restart, "only one retry");
        if k < 41 {
            assert!((mult.coefficients()[0] - 66.0).abs() < 1e-9, "held");
        }
    }
    let step = update(&mut mult, &safe(70), 70);
    let report = &mult.threshold_report()[0];
    assert!((report.threshold.estimate - 10.0).abs() < 0.1, "{report:?}");
    assert!(!report.floored, "{report:?}");
    assert!(!step.restart, "measured: no fallback restart");
    round_trip(&mult, &cfg);
}

/// A second hold that finds nothing safer either ends on the floor; the policy carries on
/// unless it is no safer than the probe and worse at the task (the boosted learner of a
/// noisy toy that learned to stand still), which is handed over to fresh networks.
#[test]
fn a_failed_second_hold_hands_a_policy_that_avoids_the_task_to_a_fresh_learner() {
    let cfg = LppoConfig::default();
    let mut mult = Multipliers::new(2, &cfg);
    let mut restarts = Vec::new();
    for k in 0..70 {
        let e = if k < 5 {
            untrained()
        } else {
            of([-0.1, -1.0], k)
        };
        if update(&mut mult, &e, k).restart {
            restarts.push(k);
        }
    }
    assert_eq!(
        restarts,
        vec![19, 31],
        "the probe's end, the second restart"
    );
    for (now, restarts) in [
        ([-0.1, -7.5], true),
        ([0.0, -7.5], false),
        ([-0.1, -1.0], false),
    ] {
        let mut m = mult.clone();
        let step = update(&mut m, &of(now, 70), 70);
        assert!(m.threshold_report()[0].floored);
        assert_eq!(step.restart, restarts, "settling on {now:?}");
    }
}

/// A floored run without a second hold (probe and held policy both safe: the floor is
/// enough) whose policy at the settle has learned to avoid the task (as safe as `G`, slower)
/// gets a fresh learner at the floor with `runaway_restart`, not without; a policy as good as
/// `G` carries on either way.
#[test]
fn a_floored_policy_that_avoids_the_task_gets_a_fresh_learner_with_runaway_restart() {
    for runaway in [false, true] {
        let cfg = LppoConfig {
            runaway_restart: runaway,
            ..LppoConfig::default()
        };
        let mut mult = Multipliers::new(2, &cfg);
        let mut restarts = Vec::new();
        for k in 0..70 {
            if update(&mut mult, &of([0.0, -1.0], k), k).restart {
                restarts.push(k);
            }
        }
        assert_eq!(restarts, vec![19], "the probe's end only: no second hold");
        for (now, fresh) in [([0.0, -7.5], runaway), ([0.0, -1.0], false)] {
            let mut m = mult.clone();
            let step = update(&mut m, &of(now, 70), 70);
            assert!(m.threshold_report()[0].floored);
            assert_eq!(step.restart, fresh, "runaway {runaway}, settling on {now:?}");
        }
    }
}

/// `G` is what the floor prefers and `S` the cheapest safe behaviour: a probe that
/// collapses for a while, a constrained policy that still wanders on the safe route, and
/// one that flips to the greedy route (breaking the constraint) are left out of the pools,
/// so the rate stays the corridor's `w* = 10`.
#[test]
fn the_rate_leaves_out_a_collapsed_probe_a_wandering_and_a_flipped_policy() {
    let cfg = LppoConfig::default();
    let mut mult = Multipliers::new(2, &cfg);
    for k in 0..20 {
        let r = if k == 15 || k == 16 {
            [-0.3, -4.5]
        } else {
            [-0.1, -1.0]
        };
        update(&mut mult, &of(r, k), k);
    }
    for k in 20..70 {
        let r = match k {
            52 | 56 | 60 => [0.0, -2.6],
            64 | 65 => [-0.1, -1.0],
            _ => [0.0, -2.0],
        };
        update(&mut mult, &of(r, k), k);
    }
    update(&mut mult, &of([0.0, -2.0], 70), 70);
    let report = &mult.threshold_report()[0];
    assert!((report.threshold.estimate - 10.0).abs() < 0.1, "{report:?}");
    assert!(!report.floored, "{report:?}");
}

#[test]
fn a_checkpoint_of_another_rule_is_refused_with_a_reason() {
    let frontier = LppoConfig {
        signal: Signal::Frontier,
        ..LppoConfig::default()
    };
    let saved = Multipliers::new(2, &frontier).saved();
    let err = Multipliers::new(2, &LppoConfig::default())
        .restore(&saved)
        .unwrap_err();
    assert!(err.contains("controller"), "{err}");
    let three = Multipliers::new(3, &LppoConfig::default()).saved();
    let err = Multipliers::new(2, &LppoConfig::default())
        .restore(&three)
        .unwrap_err();
    assert!(err.contains("3 objectives"), "{err}");
}

/// What `lppo.floored_lr_budget` reads ([`Multipliers::settled_on_floor`]): false before the
/// settle, also where the weight sits on the floor then (the probe's updates; on the toys also
/// a controller that has relaxed the weight to the floor); true once the settle floors it (a
/// learner always safe at the task's best: nothing to trade); false after a settle that
/// measures a rate (the greedy probe and the safe policy: `w* = 10`).
#[test]
fn only_a_settle_that_floors_the_weight_counts_as_settled_on_the_floor() {
    let cfg = LppoConfig::default();
    let mut mult = Multipliers::new(2, &cfg);
    for k in 0..70 {
        update(&mut mult, &of([0.0, -1.0], k), k);
        if k < 19 {
            assert!(mult.threshold_report()[0].floored, "the probe at the floor");
        }
        assert!(!mult.settled_on_floor(), "update {k}: not settled");
    }
    update(&mut mult, &of([0.0, -1.0], 70), 70);
    assert!(mult.settled_on_floor());
    assert!(round_trip(&mult, &cfg).settled_on_floor(), "through a checkpoint");

    let mut measured = Multipliers::new(2, &cfg);
    for k in 0..71 {
        let evidence = if k < 20 { greedy(k) } else { safe(k) };
        update(&mut measured, &evidence, k);
    }
    assert!(!measured.threshold_report()[0].floored);
    assert!(!measured.settled_on_floor());
}

/// `lppo.floored_from_probe`: the update that ends the probe (the 20th of 100) asks the
/// trainer to keep its networks. A learner that falls behind the probe at the task (safe at
/// −2 against the probe's −1) is floored and, dominated by the probe, gets new networks at the
/// settle: the probe's, kept, instead of fresh ones — on that update only;
/// `final_from_probe` then says where the probe ended, and that survives a checkpoint. A
/// floored learner as good as the probe carries on with its own networks, a settle that
/// measures a rate starts nothing from the probe, and without the key nothing is kept.
#[test]
fn a_floored_learner_the_probe_dominates_starts_again_from_the_probe() {
    let cfg = LppoConfig::default();
    assert!(cfg.floored_from_probe, "default on");
    let behind = |k: usize| if k < 20 { of([0.0, -1.0], k) } else { of([0.0, -2.0], k) };
    let mut mult = Multipliers::new(2, &cfg);
    let mut from_probe = Vec::new();
    for k in 0..100 {
        let was_settled = mult.settled();
        let step = update(&mut mult, &behind(k), k);
        assert_eq!(step.keep_probe, k == 19, "update {k}");
        if step.from_probe {
            assert!(step.restart, "new networks at {k}");
            assert!(!was_settled && mult.settled(), "on the settle's update ({k})");
            from_probe.push(k);
        }
    }
    assert_eq!(from_probe.len(), 1, "{from_probe:?}");
    assert!(mult.settled_on_floor());
    assert_eq!(mult.final_from_probe(), Some(0.2));
    let report = &mult.threshold_report()[0];
    assert!(report.from_probe && !report.fresh_at_settle, "{report:?}");
    assert_eq!(round_trip(&mult, &cfg).final_from_probe(), Some(0.2));

    let mut as_good = Multipliers::new(2, &cfg);
    for k in 0..100 {
        let step = update(&mut as_good, &of([0.0, -1.0], k), k);
        assert!(!step.from_probe && (k == 19 || !step.restart), "update {k}");
    }
    assert!(as_good.settled_on_floor() && as_good.final_from_probe().is_none());

    let mut measured = Multipliers::new(2, &cfg);
    for k in 0..100 {
        let evidence = if k < 20 { greedy(k) } else { safe(k) };
        assert!(!update(&mut measured, &evidence, k).from_probe);
    }
    assert_eq!(measured.final_from_probe(), None);

    let off = LppoConfig {
        floored_from_probe: false,
        ..LppoConfig::default()
    };
    let mut without = Multipliers::new(2, &off);
    for k in 0..100 {
        let step = update(&mut without, &behind(k), k);
        assert!(!step.keep_probe && !step.from_probe, "update {k}");
    }
    assert!(without.settled_on_floor() && without.final_from_probe().is_none());
    assert!(without.threshold_report()[0].fresh_at_settle, "fresh networks without the key");
}
