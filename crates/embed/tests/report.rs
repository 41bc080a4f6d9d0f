//! The report writer on a synthetic experiment directory: fake `progress.csv` files for three
//! LPPO seeds and PPO seeds, real scripted-driver trajectories on `drive:turns`, and a
//! hand-filled `Report` (with and without AE).

use std::collections::BTreeMap;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use se_drive::render::{write_trajectory_jsonl, Trajectory};
use se_drive::Scenario;
use se_embed::model::*;
use se_embed::report::write_report;
use se_run::selection::Selection;

/// A fresh, empty directory under the system temp dir.
fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-report-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

fn ms(mean: f64, std: f64) -> MeanStd {
    MeanStd {
        mean: Some(mean),
        std: Some(std),
    }
}

fn cell(v: f64) -> String {
    if v.is_finite() {
        format!("{v}")
    } else {
        String::new()
    }
}

/// A fake LPPO `progress.csv`: returns rise, c_t climbs towards `5.6 + 0.1 seed`.
fn write_lppo_progress(dir: &Path, seed: u64) {
    std::fs::create_dir_all(dir).unwrap();
    let mut text = "update,env_steps,episodes,return/safety,return/task,metric/crash_free,metric/goal_reached,metric/speed_kmh,coef/safety,coef/task,lambda/safety,tau\n".to_string();
    let s = seed as f64;
    for i in 0..60 {
        let t = i as f64 / 59.0;
        let steps = 2048 * (i + 1) + 100 * seed;
        let first = i == 0;
        let safety = if first {
            f64::NAN
        } else {
            -2000.0 * (-5.0 * t).exp() - 60.0 * s
        };
        let task = if first {
            f64::NAN
        } else {
            300.0 * t + 15.0 * s * t
        };
        let coef_task = 0.5; // c_t is a ratio: coef/safety over coef/task.
        let c = (1.0 + (4.6 + 0.1 * s) * (1.0 - (-6.0 * t).exp())) * coef_task;
        text += &format!(
            "{},{steps},{},{},{},{},{},{},{c},{coef_task},{},1\n",
            i + 1,
            3 * i,
            cell(safety),
            cell(task),
            t.min(0.99),
            (t * 1.1).min(0.98),
            10.0 + 10.0 * t,
            c - 1.0
        );
    }
    std::fs::write(dir.join("progress.csv"), text).unwrap();
}

/// A fake PPO `progress.csv` on a scalarised env.
fn write_ppo_progress(dir: &Path, seed: u64) {
    std::fs::create_dir_all(dir).unwrap();
    let mut text = "update,env_steps,return/reward,metric/crash_free,metric/goal_reached,metric/return/safety,metric/return/task\n".to_string();
    let s = seed as f64;
    for i in 0..40 {
        let t = i as f64 / 39.0;
        text += &format!(
            "{},{},{},{},{},{},{}\n",
            i + 1,
            4096 * (i + 1),
            -12000.0 * (-4.0 * t).exp() + 400.0 * s * t,
            (t + 0.05 * s).min(1.0),
            (1.2 * t - 0.2 - 0.05 * s).clamp(0.0, 1.0),
            -2000.0 * (-4.0 * t).exp(),
            280.0 * t
        );
    }
    std::fs::write(dir.join("progress.csv"), text).unwrap();
}

fn seed_eval(seed: u64, run_dir: &str, goal: Option<f64>) -> SeedEval {
    let mut metrics = BTreeMap::new();
    metrics.insert("crash_free".to_string(), Some(0.99));
    metrics.insert("goal_reached".to_string(), Some(goal.unwrap_or(0.0)));
    metrics.insert("steps_to_goal".to_string(), goal.map(|_| 998.0));
    let mut metric_counts = BTreeMap::new();
    metric_counts.insert(
        "steps_to_goal".to_string(),
        if goal.is_some() { 99 } else { 0 },
    );
    SeedEval {
        seed,
        episodes: 100,
        returns: [("safety".to_string(), -12.0), ("task".to_string(), 310.0)].into(),
        length: 998.0,
        metrics,
        metric_counts,
        run_dir: run_dir.into(),
        ..SeedEval::default()
    }
}

fn policy(env: &str, dir: &str, metrics: &[(&str, MeanStd)], goal: Option<f64>) -> PolicyReport {
    PolicyReport {
        env: env.into(),
        seeds: vec![0, 1, 2],
        trained_on: None,
        per_seed: (0..3)
            .map(|s| seed_eval(s, &format!("{dir}/seed-{s}"), goal))
            .collect(),
        returns: [
            ("safety".to_string(), ms(-12.0, 3.1)),
            ("task".to_string(), ms(310.2, 9.9)),
        ]
        .into(),
        length: ms(998.0, 26.0),
        metrics: metrics.iter().map(|(k, v)| (k.to_string(), *v)).collect(),
    }
}

/// Writes the fake runs and trajectories into `dir` and returns a `Report` pointing at them.
fn synthetic_experiment(dir: &Path, with_ae: bool) -> Report {
    for s in 0..3 {
        write_lppo_progress(&dir.join(format!("lppo/seed-{s}")), s);
        write_ppo_progress(&dir.join(format!("scalarised/seed-{s}")), s);
        write_ppo_progress(&dir.join(format!("generalised/seed-{s}")), s + 3);
    }
    // Real scripted trajectories, shifted sideways so each policy's line is visible.
    let mut trajectories = BTreeMap::new();
    for (env, name) in [("drive:turns", "turns"), ("drive:turns-wide", "turns-wide")] {
        let scenario = Arc::new(Scenario::builtin(name).unwrap());
        let (trajectory, _) = se_drive::scripted::drive_episode(&scenario, &Default::default(), 0);
        let mut files = BTreeMap::new();
        std::fs::create_dir_all(dir.join("trajectories")).unwrap();
        for (k, label) in ["reference (seed 0)", "scalarised (seed 0)", "scripted"]
            .iter()
            .enumerate()
        {
            let mut t = Trajectory {
                label: label.to_string(),
                points: trajectory.points.clone(),
            };
            for p in &mut t.points {
                p.y += k as f64 * 0.8;
            }
            let file = format!("trajectories/{name}-{k}.jsonl");
            write_trajectory_jsonl(&dir.join(&file), &[t]).unwrap();
            files.insert(label.to_string(), file);
        }
        trajectories.insert(env.to_string(), files);
    }
    // A non-driving env has no track figure.
    trajectories.insert(
        "gym:CartPole-v1".to_string(),
        [("reference".to_string(), "nowhere.jsonl".to_string())].into(),
    );

    let reference = policy(
        "drive:turns",
        "lppo",
        &[
            ("speed_kmh", ms(20.82, 0.239)),
            ("crash_free", ms(0.987, 0.015)),
            ("goal_reached", ms(0.987, 0.015)),
            ("steps_to_goal", ms(998.0, 26.0)),
            ("r_r_norm", ms(0.44, 0.019)),
            ("r_c_norm", ms(0.7, 0.019)),
        ],
        Some(0.987),
    );
    let scalarised = policy(
        "drive:turns",
        "scalarised",
        &[
            ("speed_kmh", ms(7.53, 0.06)),
            ("crash_free", ms(1.0, 0.0)),
            ("goal_reached", ms(0.0, 0.0)),
            ("steps_to_goal", MeanStd::default()),
            ("r_r_norm", ms(0.83, 0.05)),
            ("r_c_norm", ms(0.915, 0.017)),
        ],
        None,
    );
    let generalised = policy(
        "drive:turns-wide",
        "generalised",
        &[
            ("speed_kmh", ms(33.43, 2.44)),
            ("crash_free", ms(0.98, 0.016)),
            ("goal_reached", ms(0.98, 0.016)),
            ("steps_to_goal", ms(651.0, 49.0)),
            ("r_r_norm", ms(0.0, 0.0)),
            ("r_c_norm", ms(0.65, 0.01)),
        ],
        Some(0.98),
    );
    let mut scripted = policy(
        "drive:turns",
        "scripted",
        &[("speed_kmh", ms(30.0, 0.0)), ("crash_free", ms(1.0, 0.0))],
        Some(1.0),
    );
    for s in &mut scripted.per_seed {
        s.run_dir.clear();
    }
    let per_seed_weights: Vec<BTreeMap<String, f64>> = [5.6, 5.7, 5.8]
        .iter()
        .map(|&w| [("safety".to_string(), w), ("task".to_string(), 1.0)].into())
        .collect();
    let mut stages = Vec::new();
    for s in 0..3 {
        for (name, purpose, steps, wall) in [
            ("lppo", "embedding", 2_000_000, 95.0),
            ("scalarised", "verification", 2_000_000, 90.0),
            ("generalised", "verification", 2_000_000, 88.0),
        ] {
            stages.push(StageCost {
                name: name.into(),
                seed: Some(s),
                env_steps: steps,
                wall_s: wall,
                purpose: purpose.into(),
                reused: s == 0,
                env: "drive:turns".into(),
            });
        }
    }
    let (ae, comparison) = if with_ae {
        let weights = [
            (10.0, false),
            (31.6, true),
            (17.8, true),
            (13.3, false),
            (15.4, true),
            (14.3, false),
        ];
        let probes = weights
            .iter()
            .enumerate()
            .map(|(i, &(w, passed))| Probe {
                index: i,
                round: Some(i),
                weight: w,
                lo: 0.1,
                hi: 100.0,
                policy: policy(
                    "drive:turns",
                    &format!("probe-{i}"),
                    &[
                        ("crash_free", ms(if passed { 0.99 } else { 0.9 }, 0.01)),
                        ("goal_reached", ms(1.0 - w / 40.0, 0.05)),
                        ("r_c_norm", ms(0.6 + w / 100.0, 0.01)),
                        ("r_r_norm", ms(0.3 + w / 100.0, 0.01)),
                    ],
                    Some(0.9),
                ),
                passed,
                detail: if passed {
                    "within tolerance".into()
                } else {
                    "crash-free 0.90 < 0.967".into()
                },
            })
            .collect();
        (
            Some(AeReport {
                initial_lo: 0.1,
                initial_hi: 100.0,
                upper_from_se: None,
                parallel: 1,
                rounds: Some(6),
                probe_env_steps: Some(36_000_000),
                final_lo: Some(14.3),
                final_hi: Some(15.4),
                probes,
                answer: Some(15.4),
                answer_policy: None,
            }),
            Some(Comparison {
                se_weight: 5.7,
                ae_weight: Some(15.4),
                se_embedding_env_steps: 6_000_000,
                ae_embedding_env_steps: 24_000_000,
                se_embedding_wall_s: 285.0,
                ae_embedding_wall_s: 1200.0,
                cost_ratio_env_steps: 0.25,
                weight_ratio: Some(5.7 / 15.4),
                ae_dir: "runs/ae".into(),
                ae_policy: Some(scalarised.clone()),
            }),
        )
    } else {
        (None, None)
    };
    Report {
        kind: "embed".into(),
        name: "paper".into(),
        created_unix: 1_700_000_000,
        source_env: "drive:turns".into(),
        generalisation_env: Some("drive:turns-wide".into()),
        seeds: vec![0, 1, 2],
        config_toml: "[lppo]\ntotal_steps = 2000000\n".into(),
        weights: WeightsReport {
            order: vec!["safety".into(), "task".into()],
            per_seed: per_seed_weights,
            mean: [("safety".to_string(), 5.7), ("task".to_string(), 1.0)].into(),
            std: [("safety".to_string(), 0.0816), ("task".to_string(), 0.0)].into(),
            cv: [("safety".to_string(), 0.0143)].into(),
            margin: 0.0,
            embedding: [("safety".to_string(), 5.7), ("task".to_string(), 1.0)].into(),
            floor: [("safety".to_string(), 2.0), ("task".to_string(), 1.0)].into(),
            threshold_estimates: Vec::new(),
            thresholds: (0..3)
                .map(|s| {
                    let t = se_lexrl::lagrange::ThresholdReport {
                        priority: 0,
                        threshold: se_lexrl::lagrange::Estimate {
                            estimate: 3.6 + 0.1 * s as f64,
                            low: 3.2,
                            high: 3.8 + 0.1 * s as f64,
                        },
                        weight: 5.7,
                        floor: 2.0,
                        floored: false,
                        controller: None,
                        discounted: true,
                        stood_in: false,
                        fresh_at_settle: false,
                        from_probe: false,
                        unconverged: false,
                        lower_bound: false,
                        measured_on: None,
                        sampled_because: None,
                    };
                    [("safety".to_string(), t)].into()
                })
                .collect(),
        },
        policies: Policies {
            reference,
            scalarised,
            generalised: Some(generalised),
            scripted: [("drive:turns".to_string(), scripted)].into(),
        },
        equivalence: Equivalence {
            crash_tolerance: 0.02,
            soft_tolerance: 0.05,
            per_seed: (0..3)
                .map(|s| EquivalenceSeed {
                    seed: s,
                    passed: s != 2,
                    detail: format!("crash-free Δ = {}", s as f64 * 0.01),
                })
                .collect(),
        },
        cost: CostReport::from_stages(stages),
        ae,
        comparison,
        trajectories,
        notes: vec!["synthetic data for the report test".into()],
        transfer: None,
        baselines: None,
    }
}

fn assert_non_empty(path: &Path) {
    let len = std::fs::metadata(path)
        .unwrap_or_else(|e| panic!("{}: {e}", path.display()))
        .len();
    assert!(len > 0, "{} is empty", path.display());
}

/// `a` and `b` are equal JSON trees, numbers within a relative 1e-12.
fn assert_json_close(a: &serde_json::Value, b: &serde_json::Value, at: &str) {
    use serde_json::Value;
    match (a, b) {
        (Value::Number(x), Value::Number(y)) => {
            let (x, y) = (x.as_f64().unwrap(), y.as_f64().unwrap());
            assert!(
                (x - y).abs() <= 1e-12 * x.abs().max(y.abs()),
                "{at}: {x} != {y}"
            );
        }
        (Value::Array(x), Value::Array(y)) => {
            assert_eq!(x.len(), y.len(), "{at}: lengths differ");
            for (i, (x, y)) in x.iter().zip(y).enumerate() {
                assert_json_close(x, y, &format!("{at}[{i}]"));
            }
        }
        (Value::Object(x), Value::Object(y)) => {
            assert_eq!(
                x.keys().collect::<Vec<_>>(),
                y.keys().collect::<Vec<_>>(),
                "{at}: keys differ"
            );
            for (k, v) in x {
                assert_json_close(v, &y[k], &format!("{at}.{k}"));
            }
        }
        _ => assert_eq!(a, b, "{at}"),
    }
}

/// The Markdown table row whose first cell is `label`.
fn md_row<'a>(md: &'a str, label: &str) -> &'a str {
    md.lines()
        .find(|l| l.starts_with(&format!("| {label} |")))
        .unwrap_or_else(|| panic!("no row `{label}` in report.md"))
}

#[test]
fn full_report_has_every_file_table_one_and_figure() {
    let dir = temp_dir("full");
    let report = synthetic_experiment(&dir, true);
    let written = write_report(&report, &dir).unwrap();
    // Weights 5.6–5.8 are above the floor 2: no floor note.
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(!md.contains("cannot fall below the floor"));
    assert!(!md.contains("Threshold estimates ŵ of LPPO's frontier rule"));
    assert!(!md.contains("chosen by best-policy selection"));
    for p in &written {
        assert_non_empty(p);
    }
    let figures = [
        "lppo_returns",
        "coefficients",
        "scalarised_returns",
        "generalised_returns",
        "track_turns",
        "track_turns-wide",
        "sensitivity",
        "cost",
    ];
    for stem in figures {
        for ext in ["svg", "png"] {
            let p = dir.join("figures").join(format!("{stem}.{ext}"));
            assert!(
                written.contains(&p),
                "{} not reported as written",
                p.display()
            );
            assert_non_empty(&p);
        }
    }
    assert!(!dir.join("figures/track_CartPole-v1.svg").exists());
    for f in ["report.json", "report.md", "report.html"] {
        assert!(written.contains(&dir.join(f)));
    }

    // report.json parses back into the same Report (up to the last bit of a float: serde_json
    // without its `float_roundtrip` feature may parse a float one ulp off).
    let back: Report =
        serde_json::from_str(&std::fs::read_to_string(dir.join("report.json")).unwrap()).unwrap();
    assert_json_close(
        &serde_json::to_value(&back).unwrap(),
        &serde_json::to_value(&report).unwrap(),
        "report",
    );
    assert_eq!(back.weights, report.weights);
    assert_eq!(back.cost, report.cost);

    // Table 1 rows with the paper's numbers; π_s never arrived → "—".
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md_row(&md, "Metric").contains(
        "π_r (drive:turns) | π_s (drive:turns) | π_g (drive:turns-wide) | scripted (drive:turns)"
    ));
    assert!(md_row(&md, "Avg speed (km/h)")
        .contains("| 20.82 ± 0.24 | 7.53 ± 0.06 | 33.43 ± 2.44 | 30.00 ± 0.00 |"));
    assert!(md_row(&md, "Crash-free episodes (%)")
        .contains("| 98.7 ± 1.5 | 100.0 ± 0.0 | 98.0 ± 1.6 | 100.0 ± 0.0 |"));
    assert!(md_row(&md, "Reached goal (%)").contains("| 98.7 ± 1.5 | 0.0 ± 0.0 | 98.0 ± 1.6 | — |"));
    assert!(md_row(&md, "Time-steps to goal")
        .contains("| 998 ± 26 (297/300 arrived) | — | 651 ± 49 (297/300 arrived) | — |"));
    assert!(md_row(&md, "Avg normalised r_r")
        .contains("| 0.440 ± 0.019 | 0.830 ± 0.050 | 0.000 ± 0.000 |"));
    assert!(md_row(&md, "Avg normalised r_c")
        .contains("| 0.700 ± 0.019 | 0.915 ± 0.017 | 0.650 ± 0.010 |"));
    assert!(md_row(&md, "Return: safety").contains("| -12.00 ± 3.10 |"));
    assert!(md_row(&md, "Return: task").contains("| 310.2 ± 9.9 |"));
    // Weights, equivalence, AE, comparison, cost, figures.
    assert!(md_row(&md, "mean ± std").contains("| 5.70 ± 0.08 | 1.00 ± 0.00 |"));
    assert!(md_row(&md, "cv").contains("| 1.4 % |"));
    // Per seed: the estimate with its interval, the weight, floor, measured/floored.
    assert!(
        md.contains("| 1 | safety | 3.70 | [3.20, 3.90] | 5.70 | 2.00 | measured | pass |"),
        "{md}"
    );
    assert!(
        !md.contains("whose weight was set by the floor"),
        "no seed floored"
    );
    // SE next to AE with the ratio, per seed too.
    assert!(
        md_row(&md, "SE weight / AE answer").contains("| 0.370 |"),
        "{md}"
    );
    assert!(
        md.contains("seed 2: 5.70 (ŵ 3.80 in [3.20, 4.00]), measured, 0.370 × AE"),
        "{md}"
    );
    assert!(md.contains("2 of 3 seeds pass"));
    assert!(md.contains("Answer: safety weight 15.40"));
    assert!(md.contains("SE's embedding cost is 25.0 % of AE's"));
    assert!(md_row(&md, "embedding").contains("| 6 000 000 | 285.0 |"));
    assert!(md_row(&md, "verification").contains("| 12 000 000 | 534.0 |"));
    for stem in figures {
        assert!(
            md.contains(&format!("(figures/{stem}.svg)")),
            "{stem} not embedded"
        );
    }
    assert!(md.contains("synthetic data for the report test"));

    // HTML: self-contained, every figure inline.
    let html = std::fs::read_to_string(dir.join("report.html")).unwrap();
    assert_eq!(html.matches("<svg").count(), figures.len());
    for bad in ["src=\"http", "href=\"http", "<img", "<link", "<script src"] {
        assert!(!html.contains(bad), "report.html contains `{bad}`");
    }
    assert!(html.contains("20.82 ± 0.24"));
    // SE_REPORT_KEEP=1 keeps the output to look at.
    if std::env::var_os("SE_REPORT_KEEP").is_none() {
        std::fs::remove_dir_all(&dir).ok();
    } else {
        eprintln!("report kept in {}", dir.display());
    }
}

/// For a seed whose weight was set by the floor, the thresholds table and the equivalence
/// section say whether π_s at the floor passes the equivalence test.
#[test]
fn a_floored_seed_says_whether_its_policy_passes_the_equivalence_test() {
    let dir = temp_dir("floored");
    let mut report = synthetic_experiment(&dir, false);
    // Seeds 1 and 2 floored (ŵ below the floor 2; weight on it); seed 2 fails the test.
    for s in [1, 2] {
        let t = report.weights.thresholds[s].get_mut("safety").unwrap();
        t.threshold.estimate = 1.5;
        t.weight = 2.0;
        t.floored = true;
    }
    write_report(&report, &dir).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("| 2.00 | 2.00 | floored | fail |"), "{md}");
    assert!(md.contains("| 2.00 | 2.00 | floored | pass |"), "{md}");
    assert!(
        md.contains("Of the 2 seeds whose weight was set by the floor, 1 pass"),
        "{md}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// The equivalence table gives each seed's crash-free difference with its standard error and
/// says which verdicts the evaluation's episodes resolve: with 300 episodes a 3-point shortfall
/// against a 2-point tolerance is within noise, a 10-point one is not, and a pass by 2 points
/// at 99 % against 99 % is.
#[test]
fn the_equivalence_table_says_which_crash_free_verdicts_the_episodes_resolve() {
    let dir = temp_dir("resolution");
    let mut report = synthetic_experiment(&dir, false);
    let rates = [(0.99, 0.99), (0.96, 0.99), (0.89, 0.99)];
    for (s, (pi_s, pi_r)) in rates.iter().enumerate() {
        for (policy, rate) in [
            (&mut report.policies.scalarised, *pi_s),
            (&mut report.policies.reference, *pi_r),
        ] {
            let e = &mut policy.per_seed[s];
            e.metrics.insert("crash_free".into(), Some(rate));
            e.metric_counts.insert("crash_free".into(), 300);
        }
    }
    write_report(&report, &dir).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains(
            "| Seed | Result | Crash-free difference (points ± 1 SE) | Resolved | Detail |"
        ),
        "{md}"
    );
    // Seed 0: difference 0, SE √(2·q(1−q)/300) with q = 298/302: 0.0 ± 0.9, 2.1 SE from −2.
    assert!(md.contains("| 0 | pass | +0.0 ± 0.9 | yes |"), "{md}");
    // Seed 1: −3 points, SE ≈ 1.3: 0.8 SE beyond the tolerance.
    assert!(md.contains("| 1 | pass | -3.0 ± 1.3 | no |"), "{md}");
    // Seed 2: −10 points, SE ≈ 1.9: 4 SE beyond it.
    assert!(md.contains("| 2 | fail | -10.0 ± 1.9 | yes |"), "{md}");
    assert!(
        md.contains("1 of 3 is not: they depend on which episodes were drawn"),
        "{md}"
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// A seed whose settle read the rate off stand-ins and gave fresh networks, or started the
/// final phase from the probe, says so in the thresholds table (a column only when some seed
/// did); `summary.json`'s entry leaves those keys out when they are false.
#[test]
fn a_settle_on_stand_ins_with_fresh_networks_is_shown_per_seed() {
    let dir = temp_dir("stood-in");
    let mut report = synthetic_experiment(&dir, false);
    let t = report.weights.thresholds[1].get_mut("safety").unwrap();
    (t.stood_in, t.fresh_at_settle) = (true, true);
    report.weights.thresholds[2]
        .get_mut("safety")
        .unwrap()
        .from_probe = true;
    write_report(&report, &dir).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(
        md.contains("| floor |  | settle | π_s ≡ π_r |"),
        "a settle column: {md}"
    );
    assert!(
        md.contains("| 2.00 | measured | stand-ins, fresh networks | pass |"),
        "{md}"
    );
    assert!(
        md.contains("| 2.00 | measured | from the probe | fail |"),
        "{md}"
    );
    assert!(md.contains("| 2.00 | measured | — | pass |"), "{md}");
    let json = |t: &se_lexrl::lagrange::ThresholdReport| serde_json::to_value(t).unwrap();
    let used = json(&report.weights.thresholds[1]["safety"]);
    assert_eq!(used["stood_in"], true);
    assert_eq!(used["fresh_at_settle"], true);
    let unused = json(&report.weights.thresholds[0]["safety"]);
    assert!(unused.get("stood_in").is_none() && unused.get("fresh_at_settle").is_none());
    assert!(unused.get("from_probe").is_none());
    assert_eq!(
        json(&report.weights.thresholds[2]["safety"])["from_probe"],
        true
    );
    std::fs::remove_dir_all(&dir).ok();
}

/// Seed `seed`'s measured estimate flagged by `flag` says `label` beside "measured" in
/// `report.md` (once), and `summary.json`'s entry has `key = true` there and leaves `key` out
/// where it is false (seed 0).
fn a_flagged_estimate_is_shown_per_seed(
    name: &str,
    seed: usize,
    flag: fn(&mut se_lexrl::lagrange::ThresholdReport),
    label: &str,
    key: &str,
) {
    let dir = temp_dir(name);
    let mut report = synthetic_experiment(&dir, false);
    flag(report.weights.thresholds[seed].get_mut("safety").unwrap());
    write_report(&report, &dir).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert_eq!(md.matches(&format!("| {label} |")).count(), 1, "{md}");
    let json = |t: &se_lexrl::lagrange::ThresholdReport| serde_json::to_value(t).unwrap();
    assert_eq!(json(&report.weights.thresholds[seed]["safety"])[key], true);
    assert!(json(&report.weights.thresholds[0]["safety"])
        .get(key)
        .is_none());
    std::fs::remove_dir_all(&dir).ok();
}

/// A seed whose measured estimate is of a learner that had not converged says so beside
/// "measured"; `summary.json`'s entry leaves the key out when it is false.
#[test]
fn an_unconverged_estimate_is_shown_per_seed() {
    a_flagged_estimate_is_shown_per_seed(
        "unconverged",
        1,
        |t| t.unconverged = true,
        "measured, not converged",
        "unconverged",
    );
}

/// A seed whose measured estimate is a lower bound (read off a probe that had not found what
/// the floor prefers) says so beside "measured"; `summary.json`'s entry leaves the key out when
/// it is false.
#[test]
fn a_lower_bound_estimate_is_shown_per_seed() {
    a_flagged_estimate_is_shown_per_seed(
        "lower-bound",
        2,
        |t| t.lower_bound = true,
        "measured, lower bound",
        "lower_bound",
    );
}

#[test]
fn an_approx_report_written_before_rounds_were_counted_still_loads_and_writes() {
    let dir = temp_dir("old-approx");
    let report = synthetic_experiment(&dir, true);
    let mut v = serde_json::to_value(&report).unwrap();
    let ae = v["ae"].as_object_mut().unwrap();
    for key in [
        "parallel",
        "rounds",
        "probe_env_steps",
        "final_lo",
        "final_hi",
    ] {
        assert!(ae.remove(key).is_some(), "{key}");
    }
    for probe in ae["probes"].as_array_mut().unwrap() {
        probe.as_object_mut().unwrap().remove("round").unwrap();
    }
    let old: Report = serde_json::from_value(v).unwrap();
    let ae = old.ae.as_ref().unwrap();
    assert_eq!(
        (ae.parallel, ae.rounds, ae.probe_env_steps),
        (1, None, None)
    );
    assert_eq!(ae.rounds(), 6, "one probe per round");
    assert_eq!(ae.probes[4].round(), 4);
    write_report(&old, &dir).unwrap();
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("Bisection in log space"), "{md}");
    assert!(md.contains("6 probes in 6 rounds"), "{md}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn report_without_optional_data_still_writes() {
    let dir = temp_dir("sparse");
    let mut report = synthetic_experiment(&dir, false);
    report.policies.generalised = None;
    report.generalisation_env = None;
    report.trajectories.clear();
    // A run directory that does not exist: its curve is left out and said so.
    report.policies.scalarised.per_seed[1].run_dir = "scalarised/missing".into();
    write_report(&report, &dir).unwrap();
    let fig = |s: &str| dir.join("figures").join(s);
    assert!(fig("lppo_returns.png").exists());
    assert!(fig("scalarised_returns.svg").exists());
    assert!(!fig("generalised_returns.svg").exists());
    assert!(!fig("sensitivity.svg").exists());
    assert!(!fig("track_turns.svg").exists());
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(!md.contains("Approximate Embedding probes"));
    assert!(!md.contains("π_g ("));
    assert!(md.contains("scalarised/missing/progress.csv"));
    std::fs::remove_dir_all(&dir).ok();

    // An entirely empty report.
    let dir = temp_dir("empty");
    let written = write_report(&Report::default(), &dir).unwrap();
    assert_eq!(
        written.len(),
        3,
        "only report.json, .md and .html: {written:?}"
    );
    for p in &written {
        assert_non_empty(p);
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md_row(&md, "Metric").trim_end().ends_with("| Metric |"));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn unwritable_directory_is_an_error_naming_it() {
    let dir = temp_dir("blocked");
    let file = dir.join("not-a-dir");
    std::fs::write(&file, "x").unwrap();
    let err = write_report(&Report::default(), &file).unwrap_err();
    assert!(format!("{err:#}").contains("not-a-dir"), "{err:#}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn three_objectives_give_a_coefficient_panel_per_higher_priority() {
    let dir = temp_dir("three");
    let order = ["hard", "soft", "task"];
    for seed in 0..2u64 {
        let run = dir.join(format!("lppo/seed-{seed}"));
        std::fs::create_dir_all(&run).unwrap();
        let mut text =
            "update,env_steps,return/hard,return/soft,return/task,coef/hard,coef/soft,coef/task\n"
                .to_string();
        for i in 0..30 {
            let t = i as f64 / 29.0;
            let s = seed as f64;
            text += &format!(
                "{},{},{},{},{},{},{},1\n",
                i + 1,
                1000 * (i + 1),
                -100.0 * (1.0 - t),
                50.0 * t + s,
                200.0 * t,
                1.0 + 9.0 * t + s,
                1.0 + 2.0 * t
            );
        }
        std::fs::write(run.join("progress.csv"), text).unwrap();
    }
    let weights = |h: f64, s: f64| -> BTreeMap<String, f64> {
        [("hard".into(), h), ("soft".into(), s), ("task".into(), 1.0)].into()
    };
    let report = Report {
        kind: "embed".into(),
        source_env: "drive:turns".into(),
        seeds: vec![0, 1],
        weights: WeightsReport {
            order: order.iter().map(|s| s.to_string()).collect(),
            per_seed: vec![weights(10.0, 3.0), weights(11.0, 3.0)],
            mean: weights(10.5, 3.0),
            std: [
                ("hard".into(), 0.5),
                ("soft".into(), 0.0),
                ("task".into(), 0.0),
            ]
            .into(),
            cv: [("hard".to_string(), 0.0476), ("soft".to_string(), 0.0)].into(),
            margin: 0.1,
            embedding: weights(11.55, 3.3),
            // β = (3, 3, 1): the soft weights sit at their floor, the hard ones above it.
            floor: weights(3.0, 3.0),
            threshold_estimates: vec![
                [("hard".into(), 8.5), ("soft".into(), 1.2)].into(),
                [("hard".into(), 9.1)].into(),
            ],
            thresholds: Vec::new(),
        },
        policies: Policies {
            reference: PolicyReport {
                env: "drive:turns".into(),
                seeds: vec![0, 1],
                // Seed 1's policy was chosen by best-policy selection, seed 0's is its last.
                per_seed: (0..2)
                    .map(|s| SeedEval {
                        seed: s,
                        run_dir: format!("lppo/seed-{s}"),
                        updates: 300,
                        selected: (s == 1).then(|| Selection {
                            update: 240,
                            env_steps: 240_000,
                            score: 1.0,
                            weights: weights(10.0, 3.0),
                            candidates: 13,
                            last_score: 0.5,
                        }),
                        ..SeedEval::default()
                    })
                    .collect(),
                ..PolicyReport::default()
            },
            ..Policies::default()
        },
        ..Report::default()
    };
    write_report(&report, &dir).unwrap();
    for stem in ["lppo_returns", "coefficients"] {
        assert_non_empty(&dir.join("figures").join(format!("{stem}.png")));
    }
    let svg = std::fs::read_to_string(dir.join("figures/coefficients.svg")).unwrap();
    assert!(svg.contains("coef(hard) / coef(task)") && svg.contains("coef(soft) / coef(task)"));
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md_row(&md, "cv").contains("| 4.8 % | 0.0 % | — |"));
    assert!(md_row(&md, "embedding weight").contains("| 11.55 | 3.30 | 1.00 |"));
    assert!(md.contains("margin 10 %"));
    assert!(md_row(&md, "mean ± std").contains("| 10.50 ± 0.50 | 3.00 ± 0.00 | 1.00 ± 0.00 |"));
    assert!(md.contains("No stage costs were recorded."));
    // The soft weights equal their floor and the report says so; the hard ones do not.
    assert!(md.contains("(soft: 2 of 2 seeds at 3.00)"), "{md}");
    assert!(
        md.contains("hard 8.50 / 9.10; soft 1.20 / — (seeds 0, 1)"),
        "{md}"
    );
    assert!(!md.contains("hard: "));
    assert!(
        md.contains("best of its 13 candidates") && md.contains("π_r: updates last, 240 of 300"),
        "{md}"
    );
    if std::env::var_os("SE_REPORT_KEEP").is_none() {
        std::fs::remove_dir_all(&dir).ok();
    }
}
