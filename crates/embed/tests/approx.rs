//! `approx` with several probes per round on a tiny experiment: one round of three probes
//! narrows the bracket as far as two bisection probes, the report counts its rounds, probes
//! and env steps, the answer is the smallest passing probe, and the bisection's first probe
//! (the middle of the 4-way split) is the same directory, reused.

use std::path::PathBuf;

use se_embed::executor::StageContext;
use se_embed::experiment::ExperimentConfig;

fn temp_dir(name: &str) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("se-approx-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    dir
}

/// A tiny experiment over 2 seeds with `[ae]` = `ae`.
fn tiny(ae: &str) -> (ExperimentConfig, String) {
    let text = format!(
        "name = \"tiny-approx\"\nsource = \"drive:turns\"\nseeds = [0, 1]\n[eval]\nepisodes = 2\n\
         [lppo]\nsteps = 2048\n[lppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [lppo.run]\ntensorboard = false\n\
         [ppo]\nsteps = 2048\n[ppo.ppo]\nnum_envs = 4\nn_steps = 512\nminibatch_size = 512\n\
         [ppo.run]\ntensorboard = false\n[ae]\n{ae}"
    );
    let cfg: ExperimentConfig = toml::from_str(&text).unwrap();
    cfg.check().unwrap();
    (cfg, text)
}

#[test]
fn a_round_of_three_probes_does_the_work_of_two_bisection_steps() {
    let ctx = StageContext {
        quiet: true,
        ..StageContext::default()
    };
    let dir = temp_dir("four-way");
    let (cfg, text) = tiny("probes = 2\nparallel = 3\n");
    let report = se_embed::approx::run_approx(&cfg, &text, &dir, &ctx, None).unwrap();
    let ae = report.ae.as_ref().unwrap();
    assert_eq!((ae.parallel, ae.rounds, ae.probes.len()), (3, Some(1), 3));
    assert!(ae.probes.iter().all(|p| p.round == Some(0)));
    let weights: Vec<f64> = ae.probes.iter().map(|p| p.weight).collect();
    for (w, expected) in weights.iter().zip(
        [
            0.1f64.powf(0.25) * 100f64.powf(0.75),
            10f64.sqrt(),
            0.1f64.powf(0.75) * 100f64.powf(0.25),
        ]
        .iter()
        .rev(),
    ) {
        assert!((w / expected - 1.0).abs() < 1e-12, "{weights:?}");
    }
    // 2 seeds × 3 probes × 2 048 steps of probe training.
    assert_eq!(ae.probe_env_steps, Some(3 * 2 * 2048));
    // The final bracket is a quarter of the start's in log space (bisection's after 2
    // probes) and its upper bound, if a probe passed, is the answer.
    let (lo, hi) = (ae.final_lo.unwrap(), ae.final_hi.unwrap());
    let width = (hi / lo).ln();
    assert!(
        (width - (100.0f64 / 0.1).ln() / 4.0).abs() < 1e-9,
        "[{lo}, {hi}]"
    );
    let smallest_pass = ae
        .probes
        .iter()
        .filter(|p| p.passed)
        .map(|p| p.weight)
        .reduce(f64::min);
    assert_eq!(ae.answer, smallest_pass);
    if let Some(a) = ae.answer {
        assert_eq!(a, hi);
    }
    let md = std::fs::read_to_string(dir.join("report.md")).unwrap();
    assert!(md.contains("4-ary search"), "{md}");
    assert!(md.contains("3 probes in 1 round"), "{md}");

    // The bisection's first probe is √(lo·hi): the 4-way round's middle probe, reused.
    let (cfg, text) = tiny("probes = 1\n");
    let report = se_embed::approx::run_approx(&cfg, &text, &dir, &ctx, None).unwrap();
    let bisection = report.ae.as_ref().unwrap();
    assert_eq!((bisection.parallel, bisection.rounds), (1, Some(1)));
    assert_eq!(bisection.probes[0].weight, weights[1]);
    assert_eq!(bisection.probes[0].passed, ae.probes[1].passed);
    let probe_costs: Vec<_> = report
        .cost
        .stages
        .iter()
        .filter(|s| s.name.starts_with("probe-"))
        .collect();
    assert!(!probe_costs.is_empty() && probe_costs.iter().all(|s| s.reused));
    std::fs::remove_dir_all(&dir).ok();
}
