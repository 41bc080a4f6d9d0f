//! What holds for every rule: floors, the checkpoint record's layout, and a checkpoint's
//! continuation. Each rule's own tests are in its file.

use super::*;

const SIGNALS: [Signal; 5] = [
    Signal::Constraint,
    Signal::Loss,
    Signal::Return,
    Signal::Frontier,
    Signal::Alignment,
];

/// Rollout `k`'s evidence for every rule: surrogates, recent returns, two episodes (the
/// corridor's safe and greedy behaviours, wobbling) and advantage moments.
fn evidence(k: usize) -> Evidence {
    let wobble = 0.01 * (k % 3) as f64;
    let episodes = vec![
        vec![0.0, -2.0 - wobble],
        vec![0.0, -2.0 + wobble],
        vec![-0.1, -1.0 - wobble],
    ];
    Evidence {
        surrogates: vec![0.1 * (k % 4) as f64],
        mean_returns: vec![-0.05 * (k % 5) as f64],
        episode_discounted_returns: episodes.clone(),
        episode_returns: episodes,
        advantage_moments: vec![vec![0.01, -0.05 + wobble], vec![-0.05 + wobble, 1.0]],
        mean_action_returns: None,
    }
}

/// Runs updates `from..to` of 50 on `mult`; returns every step.
fn run(mult: &mut Multipliers, from: usize, to: usize) -> Vec<MultiplierStep> {
    (from..to)
        .map(|k| mult.update(&evidence(k), k as f64 / 50.0, (k + 1) as f64 / 50.0))
        .collect()
}

/// `mult` through a checkpoint: its record as JSON, restored into fresh multipliers.
fn through_checkpoint(mult: &Multipliers, cfg: &LppoConfig) -> Multipliers {
    let json = serde_json::to_string(&mult.saved()).unwrap();
    let saved: SavedMultipliers = serde_json::from_str(&json).unwrap();
    let mut back = Multipliers::new(2, cfg);
    back.restore(&saved).unwrap();
    back
}

/// Steps and records compared through their debug form, so that NaN signals compare equal.
fn same(a: &[MultiplierStep], b: &[MultiplierStep]) -> bool {
    format!("{a:?}") == format!("{b:?}")
}

#[test]
fn every_rule_continues_from_a_checkpoint_exactly_as_without_one() {
    for signal in SIGNALS {
        let cfg = LppoConfig {
            signal,
            buffer_size: 4,
            ..LppoConfig::default()
        };
        let mut straight = Multipliers::new(2, &cfg);
        let steps = run(&mut straight, 0, 50);
        let mut first = Multipliers::new(2, &cfg);
        let mut resumed = run(&mut first, 0, 23);
        let mut second = through_checkpoint(&first, &cfg);
        resumed.extend(run(&mut second, 23, 50));
        assert!(same(&steps, &resumed), "{signal:?}");
        assert_eq!(
            format!("{:?}", straight.saved()),
            format!("{:?}", second.saved()),
            "{signal:?}"
        );
        assert_eq!(
            format!("{:?}", straight.threshold_report()),
            format!("{:?}", second.threshold_report()),
            "{signal:?}"
        );
    }
}

/// The fields of the checkpoint record, in order.
const FIELDS: [&str; 8] = [
    "beta",
    "lambdas",
    "buffers",
    "best",
    "updates",
    "archive",
    "floor",
    "controller",
];

/// The fields a rule writes only where it has state for them (left out otherwise).
const OPTIONAL: [&str; 4] = [
    "probe_extension",
    "mean_action",
    "probe_kept_at",
    "from_probe",
];

/// The record keeps the layout of the checkpoints written before the rules had files of
/// their own: every field for every rule, the unused ones empty (besides [`OPTIONAL`]).
#[test]
fn the_checkpoint_record_has_the_same_fields_for_every_rule() {
    for signal in SIGNALS {
        let cfg = LppoConfig {
            signal,
            ..LppoConfig::default()
        };
        let mut mult = Multipliers::new(2, &cfg);
        run(&mut mult, 0, 12);
        let text = serde_json::to_string(&mult.saved()).unwrap();
        let json: serde_json::Value = serde_json::from_str(&text).unwrap();
        let fields = json.as_object().unwrap().keys();
        let always = fields.filter(|k| !OPTIONAL.contains(&k.as_str())).count();
        assert_eq!(always, FIELDS.len(), "{signal:?}");
        let at: Vec<usize> = FIELDS
            .iter()
            .map(|f| text.find(&format!("\"{f}\":")).unwrap())
            .collect();
        assert!(at.windows(2).all(|w| w[0] < w[1]), "{signal:?}: {text}");
        assert_eq!(json["updates"], 12);
        assert_eq!(json["controller"].is_null(), signal != Signal::Constraint);
        assert_eq!(
            json["archive"].as_array().unwrap().is_empty(),
            signal != Signal::Frontier
        );
        let buffered = matches!(signal, Signal::Loss | Signal::Return);
        assert_eq!(json["buffers"][0].as_array().unwrap().is_empty(), !buffered);
        assert_eq!(json["best"][0].is_null(), signal != Signal::Return);
    }
}

#[test]
fn a_floor_below_beta_lets_the_weight_go_below_the_base_ratio() {
    let cfg = LppoConfig {
        floor: vec![0.0],
        ..LppoConfig::default()
    };
    let mult = Multipliers::new(2, &cfg);
    assert_eq!(mult.floor(), vec![0.0]);
    assert_eq!(
        mult.coefficients()[0],
        0.0,
        "the probe runs at weight 0: the task alone"
    );
    assert!(cfg.validate(2).is_ok());
    let bad = LppoConfig {
        floor: vec![-1.0],
        ..LppoConfig::default()
    };
    assert!(bad.validate(2).unwrap_err().contains("lppo.floor"));
    assert!(cfg
        .validate(3)
        .unwrap_err()
        .contains("lppo.floor has 1 values"));
    // The frontier rule's target respects the lowered floor too.
    let frontier = LppoConfig {
        signal: Signal::Frontier,
        scale_free: false,
        resolution: 1e-6,
        eta: 1.0,
        explore_frac: 0.0,
        floor: vec![0.0],
        ..LppoConfig::default()
    };
    let mut mult = Multipliers::new(2, &frontier);
    let evidence = Evidence {
        episode_returns: vec![vec![0.0, -2.0], vec![-2.0, -1.0]],
        ..Evidence::default()
    };
    mult.update(&evidence, 0.5, 0.51);
    assert!(
        (mult.coefficients()[0] - 0.6).abs() < 1e-9,
        "1.2 × 0.5: {:?}",
        mult.coefficients()
    );
}
