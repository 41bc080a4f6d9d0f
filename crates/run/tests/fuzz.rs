//! Property tests over config and scenario text: whatever the sizes and values, reading and
//! checking them never panics, never aborts and never allocates much; a config that passes the
//! checks needs no more memory than its estimate says.
//!
//! The case counts are `CONFIG_CASES` and `SCENARIO_CASES` below (override with
//! `PROPTEST_CASES`); a global allocator that records the peak of live bytes measures the
//! allocations.

use std::alloc::{GlobalAlloc, Layout, System};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Mutex;

use proptest::prelude::*;
use se_drive::{DriveConfig, DriveEnv, Scenario};
use se_env::Env;
use se_run::families::family_of;
use se_run::layers::{resolve, ConfigLayers};
use se_run::limits::estimate_bytes;
use se_run::registry::make_vec_env;
use se_run::RunConfig;

const CONFIG_CASES: u32 = 10_000;
const SCENARIO_CASES: u32 = 10_000;

/// Checking a config or parsing a scenario must stay below this (the built-in scenarios and
/// the defaults need a few MB).
const CHECK_BUDGET: usize = 64 << 20;

struct Counting;

static LIVE: AtomicUsize = AtomicUsize::new(0);
static PEAK: AtomicUsize = AtomicUsize::new(0);

unsafe impl GlobalAlloc for Counting {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        let p = unsafe { System.alloc(layout) };
        if !p.is_null() {
            let live = LIVE.fetch_add(layout.size(), Ordering::Relaxed) + layout.size();
            PEAK.fetch_max(live, Ordering::Relaxed);
        }
        p
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        unsafe { System.dealloc(ptr, layout) };
        LIVE.fetch_sub(layout.size(), Ordering::Relaxed);
    }
}

#[global_allocator]
static ALLOCATOR: Counting = Counting;

/// Tests measure one at a time (the counter is process-wide).
static MEASURING: Mutex<()> = Mutex::new(());

/// Runs `f` and returns its result and the peak of bytes allocated above the start.
fn peak_during<T>(f: impl FnOnce() -> T) -> (T, usize) {
    let start = LIVE.load(Ordering::Relaxed);
    PEAK.store(start, Ordering::Relaxed);
    let out = f();
    (out, PEAK.load(Ordering::Relaxed).saturating_sub(start))
}

fn cases(default: u32) -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|v| v.parse().ok())
        .unwrap_or(default)
}

/// Integers around every boundary that matters: small, huge, negative, the type limits.
fn any_int() -> impl Strategy<Value = String> {
    prop_oneof![
        (0i64..20).prop_map(|v| v.to_string()),
        (-5i64..100_000).prop_map(|v| v.to_string()),
        any::<i64>().prop_map(|v| v.to_string()),
        Just("18446744073709551615".to_string()),
        Just("9223372036854775807".to_string()),
        Just("1000000000".to_string()),
        Just("16384".to_string()),
        Just("16385".to_string()),
    ]
}

fn any_float() -> impl Strategy<Value = String> {
    prop_oneof![
        (-2.0f64..2.0).prop_map(|v| format!("{v:?}")),
        any::<f64>().prop_map(|v| format!("{v:?}")),
        Just("nan".to_string()),
        Just("inf".to_string()),
        Just("-inf".to_string()),
        Just("0.0".to_string()),
        Just("1e10".to_string()),
        Just("-1e-30".to_string()),
    ]
}

fn any_value() -> impl Strategy<Value = String> {
    prop_oneof![
        3 => any_int(),
        3 => any_float(),
        1 => Just("true".to_string()),
        1 => Just("\"x\"".to_string()),
        1 => "[a-z=,.0-9\\-]{0,12}".prop_map(|s| format!("\"{s}\"")),
        2 => prop::collection::vec(any_int(), 0..4).prop_map(|v| format!("[{}]", v.join(","))),
        1 => "[^\\n]{0,10}",
    ]
}

/// Keys of the config (and a few that are not), each with a value.
fn any_set() -> impl Strategy<Value = String> {
    let keys = prop::sample::select(vec![
        "steps",
        "seed",
        "threads",
        "weights",
        "allow_negative_weights",
        "objectives",
        "algo",
        "warmup.hold",
        "warmup.ramp",
        "ppo.num_envs",
        "ppo.n_steps",
        "ppo.epochs",
        "ppo.minibatch_size",
        "ppo.gamma",
        "ppo.gae_lambda",
        "ppo.clip_range",
        "ppo.clip_range_vf",
        "ppo.ent_coef",
        "ppo.learning_rate",
        "ppo.target_kl",
        "ppo.hidden",
        "ppo.log_std_init",
        "ppo.noise_repeat",
        "ppo.obs_clip",
        "ppo.anneal_start",
        "lppo.eta",
        "lppo.buffer_size",
        "lppo.beta",
        "lppo.tau0",
        "lppo.margin",
        "lppo.explore_frac",
        "eval.episodes",
        "eval.num_envs",
        "selection.every",
        "selection.start",
        "selection.episodes",
        "selection.num_envs",
        "run.checkpoint_every",
        "env_config.horizon",
        "env_config.soft_terms",
        "validation.every",
        "ppo",
        "nonsense.key",
    ]);
    let weights = prop_oneof![
        (any_float(), any_float()).prop_map(|(a, b)| format!("weights=\"safety={a},task={b}\"")),
        "[a-z=,.0-9\\-]{0,16}".prop_map(|s| format!("weights=\"{s}\"")),
    ];
    let env = prop::sample::select(vec![
        "pendulum",
        "lex-grid",
        "target1d",
        "drive:turns",
        "drive:x",
        "nope",
    ])
    .prop_map(|e| format!("env=\"{e}\""));
    let algo =
        prop::sample::select(vec!["ppo", "lppo", "sac"]).prop_map(|a| format!("algo=\"{a}\""));
    prop_oneof![
        6 => (keys, any_value()).prop_map(|(k, v)| format!("{k}={v}")),
        1 => weights,
        1 => env,
        1 => algo,
        1 => "[^\\n]{0,20}",
    ]
}

#[test]
fn config_text_never_panics_and_checking_it_allocates_little() {
    let _guard = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: cases(CONFIG_CASES),
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let (accepted, refused) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let result = runner.run(&prop::collection::vec(any_set(), 0..8), |sets| {
        let (outcome, peak) = peak_during(|| {
            resolve(&ConfigLayers {
                sets: &sets,
                ..Default::default()
            })
        });
        prop_assert!(
            peak < CHECK_BUDGET,
            "{sets:?}: checking allocated {peak} bytes"
        );
        match outcome {
            Ok(cfg) => {
                accepted.set(accepted.get() + 1);
                // An accepted config's sizes are within their bounds, so its estimate is
                // finite and its env name is known.
                prop_assert!(cfg.ppo.num_envs <= se_run::config::MAX_NUM_ENVS);
                prop_assert!(family_of(&cfg.env).is_ok());
            }
            Err(e) => {
                refused.set(refused.get() + 1);
                let msg = format!("{e:#}");
                prop_assert!(!msg.is_empty() && !msg.contains("panicked"), "{msg}");
            }
        }
        Ok(())
    });
    let (accepted, refused) = (accepted.get(), refused.get());
    println!("config cases: {accepted} accepted, {refused} refused");
    result.unwrap();
    assert!(accepted > 0 && refused > 0, "both kinds of case occur");
}

/// Scenario text: half of it wild (any sizes), half of it tame (mostly valid roads).
fn any_scenario() -> impl Strategy<Value = String> {
    prop_oneof![wild_scenario(), tame_scenario()]
}

fn tame_scenario() -> impl Strategy<Value = String> {
    let block = prop_oneof![
        (20.0f64..400.0).prop_map(|l| format!("[[block]]\ntype = \"straight\"\nlength = {l}\n")),
        (
            20.0f64..200.0,
            5.0f64..120.0,
            prop::sample::select(vec!["left", "right"])
        )
            .prop_map(|(r, a, d)| format!(
                "[[block]]\ntype = \"curve\"\nradius = {r}\nangle = {a}\ndirection = \"{d}\"\n"
            )),
    ];
    let obstacle = (
        prop::sample::select(vec!["vehicle", "cones", "barrier"]),
        1i64..3,
        0.0f64..20.0,
        0i64..2,
    )
        .prop_map(|(kind, block, s, lane)| {
            format!("[[obstacle]]\nkind = \"{kind}\"\nblock = {block}\ns = {s}\nlane = {lane}\n")
        });
    (
        2i64..4,
        prop_oneof![(1i64..2000).prop_map(|v| v.to_string()), any_int()],
        prop::collection::vec(block, 3..8),
        prop::collection::vec(obstacle, 0..4),
    )
        .prop_map(|(lanes, horizon, blocks, obstacles)| {
            let mut t = format!("lanes = {lanes}\nhorizon = {horizon}\n");
            t.push_str("[[block]]\ntype = \"straight\"\nlength = 60.0\n");
            t.extend(blocks);
            t.extend(obstacles);
            t
        })
}

/// Road, obstacles and horizon of any size.
fn wild_scenario() -> impl Strategy<Value = String> {
    let block = prop_oneof![
        any_float().prop_map(|l| format!("[[block]]\ntype = \"straight\"\nlength = {l}\n")),
        (
            any_float(),
            any_float(),
            prop::sample::select(vec!["left", "right", "up"])
        )
            .prop_map(|(r, a, d)| format!(
                "[[block]]\ntype = \"curve\"\nradius = {r}\nangle = {a}\ndirection = \"{d}\"\n"
            )),
        (20.0f64..400.0).prop_map(|l| format!("[[block]]\ntype = \"straight\"\nlength = {l}\n")),
        (10.0f64..200.0, 5.0f64..180.0).prop_map(|(r, a)| format!(
            "[[block]]\ntype = \"curve\"\nradius = {r}\nangle = {a}\ndirection = \"left\"\n"
        )),
    ];
    let obstacle = (
        prop::sample::select(vec!["vehicle", "cones", "barrier", "tree"]),
        prop_oneof![(0i64..4).prop_map(|v| v.to_string()), any_int()],
        prop_oneof![(0.0f64..300.0).prop_map(|v| format!("{v:?}")), any_float()],
        prop_oneof![(0i64..3).prop_map(|v| v.to_string()), any_int()],
        prop::option::of(any_int()),
        prop::option::of(any_int()),
    )
        .prop_map(|(kind, block, s, lane, count, rows)| {
            let mut t = format!(
                "[[obstacle]]\nkind = \"{kind}\"\nblock = {block}\ns = {s}\nlane = {lane}\n"
            );
            if let Some(c) = count {
                t.push_str(&format!("count = {c}\n"));
            }
            if let Some(r) = rows {
                t.push_str(&format!("rows = {r}\n"));
            }
            t
        });
    (
        prop_oneof![(1i64..4).prop_map(|v| v.to_string()), any_int()],
        prop::option::of(any_float()),
        prop::option::of(prop_oneof![
            (1i64..2000).prop_map(|v| v.to_string()),
            any_int()
        ]),
        prop::collection::vec(block, 0..12),
        prop::collection::vec(obstacle, 0..12),
        prop::option::of("[^\\n]{0,20}"),
    )
        .prop_map(|(lanes, width, horizon, blocks, obstacles, junk)| {
            let mut t = format!("lanes = {lanes}\n");
            if let Some(w) = width {
                t.push_str(&format!("lane_width = {w}\n"));
            }
            if let Some(h) = horizon {
                t.push_str(&format!("horizon = {h}\n"));
            }
            if let Some(j) = junk {
                t.push_str(&j);
                t.push('\n');
            }
            t.extend(blocks);
            t.extend(obstacles);
            t
        })
}

#[test]
fn scenario_text_never_panics_and_an_accepted_one_drives() {
    let _guard = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let mut runner = proptest::test_runner::TestRunner::new(ProptestConfig {
        cases: cases(SCENARIO_CASES),
        failure_persistence: None,
        ..ProptestConfig::default()
    });
    let (accepted, refused) = (std::cell::Cell::new(0u32), std::cell::Cell::new(0u32));
    let result = runner.run(&any_scenario(), |text| {
        let (outcome, peak) = peak_during(|| {
            let scenario = Scenario::from_toml_str(&text, "fuzz.toml").map(std::sync::Arc::new);
            // An accepted scenario makes an env that resets and steps.
            scenario.map(|s| {
                let mut env = DriveEnv::new(s, &DriveConfig::default());
                let spec = env.spec().clone();
                let mut obs = vec![0.0f32; spec.obs_dim()];
                let mut reward = vec![0.0f32; spec.num_objectives()];
                env.reset(Some(1), &mut obs);
                for _ in 0..3 {
                    env.step(&[0.5, 0.0], &mut obs, &mut reward);
                }
                obs.iter().all(|v| v.is_finite())
            })
        });
        prop_assert!(
            peak < CHECK_BUDGET,
            "parsing allocated {peak} bytes:\n{text}"
        );
        match outcome {
            Ok(finite) => {
                accepted.set(accepted.get() + 1);
                prop_assert!(finite, "non-finite observation:\n{text}");
            }
            Err(e) => {
                refused.set(refused.get() + 1);
                prop_assert!(!e.to_string().is_empty());
            }
        }
        Ok(())
    });
    let (accepted, refused) = (accepted.get(), refused.get());
    println!("scenario cases: {accepted} accepted, {refused} refused");
    result.unwrap();
    assert!(accepted > 0 && refused > 0, "both kinds of case occur");
}

#[test]
fn the_memory_estimate_bounds_what_a_run_allocates() {
    let _guard = MEASURING.lock().unwrap_or_else(|e| e.into_inner());
    let cases: [(&str, &[&str]); 5] = [
        ("lex-grid", &["ppo.num_envs=8", "ppo.n_steps=64"]),
        (
            "pendulum",
            &["ppo.hidden=[256,256]", "ppo.minibatch_size=1024"],
        ),
        (
            "drive:turns",
            &[
                "ppo.num_envs=4",
                "ppo.n_steps=256",
                "ppo.minibatch_size=1024",
            ],
        ),
        (
            "drive:turns",
            &[
                "ppo.num_envs=64",
                "ppo.n_steps=64",
                "ppo.separate_critics=true",
            ],
        ),
        (
            "target1d",
            &["ppo.hidden=[1024,1024,1024]", "ppo.n_steps=32"],
        ),
    ];
    for (env, sets) in cases {
        let mut sets: Vec<String> = sets.iter().map(|s| s.to_string()).collect();
        sets.push(format!("env=\"{env}\""));
        if env == "lex-grid" || env.starts_with("drive:") {
            sets.push("weights=\"safety=2,task=1\"".into());
        }
        let cfg: RunConfig = resolve(&ConfigLayers {
            sets: &sets,
            ..Default::default()
        })
        .unwrap();
        let (estimate, peak) = peak_during(|| {
            let env = make_vec_env(&cfg.env, cfg.ppo.num_envs, &cfg, false).unwrap();
            let estimate = estimate_bytes(&cfg, env.spec());
            let train = se_run::train::train_config(&cfg);
            let mut trainer = se_lexrl::Trainer::new(train, env).unwrap();
            trainer.update().unwrap();
            estimate
        });
        assert!(
            peak as u64 <= estimate,
            "{env} {sets:?}: allocated {peak} bytes, estimate {estimate}"
        );
    }
}
