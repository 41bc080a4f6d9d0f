//! The LPPO experiment on the lexicographic toys (issues 4 and 11; the table is in
//! `docs/lppo-rules.md`).
//!
//! For every toy and seed it trains
//!
//! * `lppo` — LPPO with the default multiplier rule ([`LppoConfig::default`], the
//!   constraint rule);
//! * `lppo-frontier`, `lppo-alignment` — the frontier rule, the alignment rule (`λ` from 0);
//! * `lppo-paper` — LPPO with the paper's rule (surrogate-loss signal, `λ` from 0, `τ → 0`);
//! * `ppo-task` — PPO on the task objective alone;
//! * `ppo-3w*` — PPO on `Σ_j w_j R_j` with `w = 3·w*` (lowest priority 1);
//! * `ppo-designed` — π_s: PPO on `Σ_j w_j R_j` at the weights the `lppo` run of the same
//!   toy and seed designed (`lppo` must come before it in `--methods`);
//! * `ppo-w` — PPO on `Σ_j w_j R_j` at the higher priorities' weights given by
//!   `--ppo-weights w1,...` (lowest priority 1): how the downstream PPO fares at any weight
//!   (only with `--methods`);
//!
//! where `w*` is the threshold of the discounted objective (`γ = 0.99`, what PPO optimises:
//! `KnownAnswer::w_star_discounted`);
//!
//! evaluates each final policy on the toy's evaluation twin (`se_toys::evaluation_twin`)
//! with mean actions and with sampled actions, and prints, per toy and method, how many
//! seeds reached the lexicographic optimum (`se_toys::KnownAnswer::is_lex_optimal`) both
//! ways, the final weights over seeds (mean ± std, coefficient of variation), how many seeds'
//! weights are in `(w*, 3·max(w*, floor)]` and how many sit on the floor, over the seeds whose
//! weight was measured (not floored) the range of `ŵ / w*` and how many intervals cover `w*`,
//! env steps and wall
//! seconds per run, and the wall time per env step of LPPO relative to PPO. Per seed (on
//! stderr) it prints the rule's threshold estimate with its interval and "measured" or
//! "floored"; with `--verbose` also, where a continuous toy's mean-action measurement was
//! refused, why (`summary.json`'s `sampled_because`), and every 20 updates the coefficients
//! and recent returns.
//!
//! ```text
//! cargo run --release -p se-lexrl --example lppo_toys -- \
//!     [--steps 200000] [--seeds 0-4] [--toys lex-corridor,...] [--methods lppo,ppo-task,...] \
//!     [--lppo key=value]... [--ppo key=value]... [--ppo-weights w1,...] [--verbose] \
//!     [--bench N] [--progress DIR]
//! ```
//!
//! `--progress DIR` writes each run's update records (the columns of a run directory's
//! `progress.csv`) to `DIR/<toy>-<method>-seed<s>.csv`.
//!
//! `--bench N` instead times LPPO against PPO (interleaved, `N` repetitions, first seed).
//!
//! `--lppo` / `--ppo` override fields of the `lppo` / `ppo` config sections for the LPPO
//! methods / every method (values parsed as JSON, else taken as strings), e.g.
//! `--lppo signal=alignment --lppo margin=0.5`.

use std::time::Instant;

use se_env::{Scalarised, VecEnv};
use se_lexrl::eval::evaluate;
use se_lexrl::{LppoConfig, Signal, TrainConfig, Trainer};

/// The toys' setup, shared with the LPPO tests.
#[path = "../tests/common/mod.rs"]
mod common;
use common::{one_env, toy_ppo, vec_env};
use serde_json::Value;

/// Every lexicographic toy: the registered envs with a known answer.
fn lexicographic_toys() -> Vec<String> {
    se_toys::names()
        .iter()
        .filter(|n| se_toys::known_answer(n).is_some())
        .map(|n| n.to_string())
        .collect()
}

const METHODS: [&str; 8] = [
    "lppo",
    "lppo-frontier",
    "lppo-alignment",
    "lppo-paper",
    "ppo-task",
    "ppo-3w*",
    "ppo-designed",
    "ppo-w",
];
const EVAL_EPISODES: usize = 20;

struct Args {
    steps: u64,
    seeds: Vec<u64>,
    toys: Vec<String>,
    methods: Vec<String>,
    lppo: Vec<(String, Value)>,
    ppo: Vec<(String, Value)>,
    /// The higher priorities' weights of `ppo-w` (`--ppo-weights`).
    ppo_weights: Vec<f64>,
    verbose: bool,
    /// Where each run's progress records go (`--progress DIR`), if anywhere.
    progress: Option<std::path::PathBuf>,
    /// Repetitions of the LPPO-vs-PPO timing benchmark (0 = the table instead).
    bench: usize,
}

fn parse_args() -> Result<Args, String> {
    let mut args = Args {
        steps: 200_000,
        seeds: (0..5).collect(),
        toys: lexicographic_toys(),
        // `ppo-w` needs its weights, so it runs only when asked for.
        methods: METHODS
            .iter()
            .filter(|m| **m != "ppo-w")
            .map(|s| s.to_string())
            .collect(),
        lppo: Vec::new(),
        ppo: Vec::new(),
        ppo_weights: Vec::new(),
        verbose: false,
        progress: None,
        bench: 0,
    };
    let mut it = std::env::args().skip(1);
    while let Some(flag) = it.next() {
        if flag == "--verbose" {
            args.verbose = true;
            continue;
        }
        let value = it.next().ok_or_else(|| format!("{flag} needs a value"))?;
        let list = || value.split(',').map(str::to_string).collect::<Vec<_>>();
        match flag.as_str() {
            "--steps" => {
                args.steps = value
                    .parse()
                    .map_err(|_| format!("--steps {value}: expected a whole number"))?
            }
            "--seeds" => args.seeds = parse_seeds(&value)?,
            "--bench" => {
                args.bench = value
                    .parse()
                    .map_err(|_| format!("--bench {value}: expected a whole number"))?
            }
            "--progress" => args.progress = Some(value.into()),
            "--toys" => args.toys = list(),
            "--methods" => args.methods = list(),
            "--lppo" => args.lppo.push(parse_override(&value)?),
            "--ppo" => args.ppo.push(parse_override(&value)?),
            "--ppo-weights" => {
                args.ppo_weights = value
                    .split(',')
                    .map(|w| w.parse::<f64>().ok().filter(|w| w.is_finite() && *w >= 0.0))
                    .collect::<Option<_>>()
                    .ok_or_else(|| {
                        format!("--ppo-weights {value}: expected weights ≥ 0, e.g. 2.4 or 3,2")
                    })?
            }
            _ => return Err(format!("unknown flag {flag}")),
        }
    }
    for t in &args.toys {
        if se_toys::known_answer(t).is_none() {
            return Err(format!(
                "--toys: {t} is not a lexicographic toy ({:?})",
                lexicographic_toys()
            ));
        }
    }
    for m in &args.methods {
        if !METHODS.contains(&m.as_str()) {
            return Err(format!("--methods: unknown method {m} ({METHODS:?})"));
        }
    }
    if args.methods.iter().any(|m| m == "ppo-w") && args.ppo_weights.is_empty() {
        return Err(
            "--methods ppo-w needs --ppo-weights w1,... (the higher priorities' weights)".into(),
        );
    }
    Ok(args)
}

/// `0-4` or `0,2,3`.
fn parse_seeds(s: &str) -> Result<Vec<u64>, String> {
    let bad = || format!("--seeds {s}: expected e.g. 0-4 or 0,2,3");
    if let Some((a, b)) = s.split_once('-') {
        let (a, b): (u64, u64) = (a.parse().map_err(|_| bad())?, b.parse().map_err(|_| bad())?);
        return Ok((a..=b).collect());
    }
    s.split(',').map(|x| x.parse().map_err(|_| bad())).collect()
}

fn parse_override(s: &str) -> Result<(String, Value), String> {
    let (k, v) = s
        .split_once('=')
        .ok_or_else(|| format!("{s}: expected key=value"))?;
    let value = serde_json::from_str(v).unwrap_or_else(|_| Value::String(v.to_string()));
    Ok((k.to_string(), value))
}

/// `base` with `overrides` applied through its serde form.
fn with_overrides<T>(base: &T, overrides: &[(String, Value)]) -> Result<T, String>
where
    T: serde::Serialize + serde::de::DeserializeOwned,
{
    let mut json = serde_json::to_value(base).map_err(|e| e.to_string())?;
    for (k, v) in overrides {
        json[k.as_str()] = v.clone();
    }
    serde_json::from_value(json).map_err(|e| format!("override: {e}"))
}

/// What one training run produced.
struct RunResult {
    /// At the lexicographic optimum with mean actions, and with sampled actions.
    optimal: bool,
    optimal_sampled: bool,
    /// Per higher priority: the rule's report (LPPO only).
    reports: Vec<se_lexrl::lagrange::ThresholdReport>,
    /// Weight floors (priority order; PPO: none).
    floor: Vec<f64>,
    /// Final weights (priority order, lowest = 1); the scalarisation weights for PPO.
    weights: Vec<f64>,
    returns: Vec<f64>,
    env_steps: u64,
    wall_s: f64,
    /// CPU seconds of this thread spent training (NaN where `/proc` is unavailable).
    cpu_s: f64,
}

/// CPU time of the calling thread (user + system) from `/proc/thread-self/stat`, in
/// seconds; NaN off Linux. Less disturbed than wall time by other load on the machine.
fn thread_cpu_s() -> f64 {
    let Ok(stat) = std::fs::read_to_string("/proc/thread-self/stat") else {
        return f64::NAN;
    };
    // Fields after the parenthesised command name; utime and stime are fields 14 and 15.
    let Some(rest) = stat.rsplit_once(')').map(|(_, r)| r) else {
        return f64::NAN;
    };
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok());
    match (ticks(11), ticks(12)) {
        (Some(u), Some(s)) => (u + s) / 100.0,
        _ => f64::NAN,
    }
}

/// Trains `method` on `toy` with `seed`; `designed` holds the weights the `lppo` run of the
/// same toy and seed ended at (what `ppo-designed` trains at), if it has run.
fn run(
    toy: &str,
    method: &str,
    seed: u64,
    args: &Args,
    designed: Option<&[f64]>,
) -> Result<RunResult, String> {
    let known = se_toys::known_answer(toy).expect("checked");
    let m = known.objectives.len();
    let ppo = with_overrides(&toy_ppo(), &args.ppo)?;
    let default_lppo = with_overrides(&LppoConfig::default(), &args.lppo)?;
    let rule = |base: LppoConfig| with_overrides(&base, &args.lppo);
    let (lppo, env, fixed_weights) = match method {
        "lppo" => (Some(default_lppo), vec_env(toy), None),
        "lppo-frontier" => {
            let frontier = rule(LppoConfig {
                signal: Signal::Frontier,
                ..LppoConfig::default()
            })?;
            (Some(frontier), vec_env(toy), None)
        }
        "lppo-alignment" => {
            let alignment = rule(LppoConfig {
                signal: Signal::Alignment,
                lambda_init: 0.0,
                ..LppoConfig::default()
            })?;
            (Some(alignment), vec_env(toy), None)
        }
        "lppo-paper" => {
            let paper = rule(LppoConfig {
                signal: Signal::Loss,
                lambda_init: 0.0,
                tau_final: 0.0,
                ..LppoConfig::default()
            })?;
            (Some(paper), vec_env(toy), None)
        }
        "ppo-task" | "ppo-3w*" | "ppo-designed" | "ppo-w" => {
            let w: Vec<f64> = if method == "ppo-w" {
                if args.ppo_weights.len() + 1 != m {
                    return Err(format!(
                        "--ppo-weights has {} weights; {toy} has {} higher priorities",
                        args.ppo_weights.len(),
                        m - 1
                    ));
                }
                args.ppo_weights.iter().copied().chain([1.0]).collect()
            } else if method == "ppo-designed" {
                designed
                    .ok_or("ppo-designed: no lppo run of this toy and seed before it (list lppo first in --methods)")?
                    .to_vec()
            } else if method == "ppo-task" {
                (0..m).map(|j| if j + 1 == m { 1.0 } else { 0.0 }).collect()
            } else {
                // Lowest priority stays at 1.
                (0..m)
                    .map(|j| {
                        if j + 1 == m {
                            1.0
                        } else {
                            3.0 * known.w_star_discounted[j]
                        }
                    })
                    .collect()
            };
            let w32 = w.iter().map(|&x| x as f32).collect();
            let env: Box<dyn VecEnv> = Box::new(Scalarised::new(vec_env(toy), w32));
            (None, env, Some(w))
        }
        _ => unreachable!("checked"),
    };
    let cfg = TrainConfig {
        seed,
        total_steps: args.steps,
        ppo,
        lppo,
    };
    let start = Instant::now();
    let cpu_start = thread_cpu_s();
    let mut trainer = Trainer::new(cfg, env).map_err(|e| e.to_string())?;
    if trainer.wants_mean_action_env() {
        trainer
            .set_mean_action_env(one_env(toy))
            .map_err(|e| e.to_string())?;
    }
    let mut csv = String::new();
    while !trainer.is_done() {
        let records = trainer.update().map_err(|e| e.to_string())?;
        if args.progress.is_some() {
            if csv.is_empty() {
                csv = records.keys().collect::<Vec<_>>().join(",") + "\n";
            }
            let row: Vec<String> = records
                .values()
                .map(|v| {
                    if v.is_finite() {
                        v.to_string()
                    } else {
                        String::new()
                    }
                })
                .collect();
            csv += &(row.join(",") + "\n");
        }
        if args.verbose && trainer.updates() % 20 == 0 {
            let c = trainer.coefficients();
            let names = trainer.spec().objectives.clone();
            let ret: Vec<String> = (0..trainer.spec().num_objectives())
                .map(|j| format!("{:.2}", trainer.recent_episodes().mean_return(j)))
                .collect();
            eprintln!(
                "  {toy} {method} s{seed} u{} coef {:?} returns {:?} ({names:?}) entropy {:.3}",
                trainer.updates(),
                c.iter()
                    .map(|x| (x * 100.0).round() / 100.0)
                    .collect::<Vec<_>>(),
                ret,
                records.get("entropy").unwrap_or(f64::NAN),
            );
        }
    }
    let wall_s = start.elapsed().as_secs_f64();
    let cpu_s = thread_cpu_s() - cpu_start;
    if let Some(dir) = &args.progress {
        let path = dir.join(format!("{toy}-{method}-seed{seed}.csv"));
        std::fs::create_dir_all(dir)
            .and_then(|_| std::fs::write(&path, &csv))
            .map_err(|e| format!("--progress: writing {}: {e}", path.display()))?;
    }
    let twin = se_toys::evaluation_twin(toy);
    let mean_returns = |deterministic: bool| -> Result<Vec<f64>, String> {
        let mut eval_env = vec_env(twin);
        let out = evaluate(
            trainer.policy(),
            eval_env.as_mut(),
            EVAL_EPISODES,
            deterministic,
            seed + 1000,
            0,
        )
        .map_err(|e| e.to_string())?;
        let n = out.episodes.len().max(1) as f64;
        Ok((0..m)
            .map(|j| out.episodes.iter().map(|e| e.returns[j]).sum::<f64>() / n)
            .collect())
    };
    let returns = mean_returns(true)?;
    let sampled = mean_returns(false)?;
    let weights = match fixed_weights {
        Some(w) => w,
        None => trainer.weights().expect("an LPPO trainer has weights"),
    };
    let reports: Vec<_> = trainer
        .threshold_report()
        .map(|r| r.into_iter().map(|(_, r)| r).collect())
        .unwrap_or_default();
    let floor = reports.iter().map(|r| r.floor).collect();
    Ok(RunResult {
        optimal: known.is_lex_optimal(&returns),
        optimal_sampled: known.is_lex_optimal(&sampled),
        reports,
        floor,
        weights,
        returns,
        env_steps: trainer.env_steps(),
        wall_s,
        cpu_s,
    })
}

/// Wall time per env step of LPPO (default rule) and of PPO on the scalarised env, same
/// toy, seed, network and budget, runs interleaved; the minimum over repetitions is the
/// figure least disturbed by other load on the machine.
fn bench(args: &Args) {
    println!("| toy | LPPO µs/step (wall, cpu) | PPO µs/step (wall, cpu) | ratio (wall, cpu) |");
    println!("|---|---|---|---|");
    for toy in &args.toys {
        let mut best = [[f64::INFINITY; 2]; 2];
        for _ in 0..args.bench {
            for (k, method) in ["lppo", "ppo-3w*"].into_iter().enumerate() {
                match run(toy, method, args.seeds[0], args, None) {
                    Ok(r) => {
                        let steps = r.env_steps.max(1) as f64;
                        best[k][0] = best[k][0].min(r.wall_s / steps);
                        best[k][1] = best[k][1].min(r.cpu_s / steps);
                    }
                    Err(e) => eprintln!("{toy} {method}: failed: {e}"),
                }
            }
        }
        let [l, p] = best;
        println!(
            "| {toy} | {:.2}, {:.2} | {:.2}, {:.2} | {:.3}, {:.3} |",
            l[0] * 1e6,
            l[1] * 1e6,
            p[0] * 1e6,
            p[1] * 1e6,
            l[0] / p[0],
            l[1] / p[1]
        );
    }
}

fn mean_std(x: &[f64]) -> (f64, f64) {
    let n = x.len().max(1) as f64;
    let mean = x.iter().sum::<f64>() / n;
    let var = x.iter().map(|v| (v - mean).powi(2)).sum::<f64>() / n;
    (mean, var.sqrt())
}

fn main() {
    let args = match parse_args() {
        Ok(a) => a,
        Err(e) => {
            eprintln!("lppo_toys: {e}");
            std::process::exit(2);
        }
    };
    if args.bench > 0 {
        bench(&args);
        return;
    }
    println!(
        "| toy | method | optimal seeds, mean actions (sampled) | weights mean ± std (priority order) | w* (γ) | cv | w in (w*, 3·max(w*, floor)] | floored | ŵ / w*, measured seeds | interval covers w* | env steps | wall s / run |"
    );
    println!("|---|---|---|---|---|---|---|---|---|---|---|---|");
    let mut per_step = std::collections::BTreeMap::<String, Vec<f64>>::new();
    // The weights each lppo run designed, by (toy, seed), for ppo-designed.
    let mut designed = std::collections::BTreeMap::<(String, u64), Vec<f64>>::new();
    for toy in &args.toys {
        let known = se_toys::known_answer(toy).expect("checked");
        for method in &args.methods {
            let mut results = Vec::new();
            for &seed in &args.seeds {
                let at = designed.get(&(toy.clone(), seed)).map(Vec::as_slice);
                match run(toy, method, seed, &args, at) {
                    Ok(r) => {
                        if method == "lppo" {
                            designed.insert((toy.clone(), seed), r.weights.clone());
                        }
                        let estimates: Vec<String> = r
                            .reports
                            .iter()
                            .map(|e| {
                                let own = e.controller.map_or(String::new(), |c| {
                                    format!(
                                        " controller {:.3} [{:.3}, {:.3}]",
                                        c.estimate, c.low, c.high
                                    )
                                });
                                let settle = match (e.fresh_at_settle, e.from_probe) {
                                    (true, _) => ", fresh networks",
                                    (_, true) => ", from the probe",
                                    _ => "",
                                };
                                format!(
                                    "ŵ {:.3} [{:.3}, {:.3}] → {:.3} ({}{settle}){own}",
                                    e.threshold.estimate,
                                    e.threshold.low,
                                    e.threshold.high,
                                    e.weight,
                                    e.measured_note()
                                )
                            })
                            .collect();
                        eprintln!(
                            "{toy} {method} seed {seed}: optimal {} (sampled {}) returns {:?} weights {:?} {} ({:.1} s)",
                            r.optimal,
                            r.optimal_sampled,
                            r.returns.iter().map(|x| (x * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
                            r.weights.iter().map(|x| (x * 1000.0).round() / 1000.0).collect::<Vec<_>>(),
                            estimates.join("; "),
                            r.wall_s
                        );
                        if args.verbose {
                            // Where the mean-action measurement was refused: why.
                            for e in r.reports.iter().filter_map(|e| e.sampled_because.as_ref()) {
                                eprintln!("  {toy} {method} seed {seed}: sampled because {e}");
                            }
                        }
                        results.push(r);
                    }
                    Err(e) => eprintln!("{toy} {method} seed {seed}: failed: {e}"),
                }
            }
            if results.is_empty() {
                continue;
            }
            let m = known.objectives.len();
            let mut weights = Vec::new();
            let mut cvs = Vec::new();
            for j in 0..m - 1 {
                let w: Vec<f64> = results.iter().map(|r| r.weights[j]).collect();
                let (mean, std) = mean_std(&w);
                weights.push(format!("{mean:.2} ± {std:.2}"));
                cvs.push(if mean.abs() > 0.0 {
                    format!("{:.1} %", 100.0 * std / mean.abs())
                } else {
                    "–".into()
                });
            }
            let optimal = results.iter().filter(|r| r.optimal).count();
            let optimal_sampled = results.iter().filter(|r| r.optimal_sampled).count();
            // w* < w ≤ 3·max(w*, floor) on every higher priority.
            let in_bounds = results
                .iter()
                .filter(|r| {
                    (0..m - 1).all(|j| {
                        let floor = r.floor.get(j).copied().unwrap_or(0.0);
                        let w = r.weights[j];
                        let w_star = known.w_star_discounted[j];
                        w > w_star && w <= 3.0 * w_star.max(floor) + 1e-9
                    })
                })
                .count();
            let floored = results
                .iter()
                .filter(|r| r.reports.iter().any(|e| e.floored))
                .count();
            // Over the measured (not floored) seeds' higher priorities: ŵ / w* and whether
            // the interval covers w*.
            let measured: Vec<(f64, bool)> = results
                .iter()
                .flat_map(|r| r.reports.iter())
                .filter(|e| !e.floored && e.threshold.estimate.is_finite())
                .map(|e| {
                    let w_star = known.w_star_discounted[e.priority];
                    (
                        e.threshold.estimate / w_star,
                        e.threshold.low <= w_star && w_star <= e.threshold.high,
                    )
                })
                .collect();
            let unconverged = results
                .iter()
                .flat_map(|r| r.reports.iter())
                .filter(|e| !e.floored && e.unconverged)
                .count();
            let lower_bounds = results
                .iter()
                .flat_map(|r| r.reports.iter())
                .filter(|e| !e.floored && e.lower_bound)
                .count();
            let (ratio, covers) = if measured.is_empty() {
                ("–".to_string(), "–".to_string())
            } else {
                let lo = measured.iter().map(|m| m.0).fold(f64::INFINITY, f64::min);
                let hi = measured
                    .iter()
                    .map(|m| m.0)
                    .fold(f64::NEG_INFINITY, f64::max);
                let k = measured.iter().filter(|m| m.1).count();
                let note = match (unconverged, lower_bounds) {
                    (0, 0) => String::new(),
                    (u, 0) => format!(" ({u} not converged)"),
                    (0, b) => format!(" ({b} lower bounds)"),
                    (u, b) => format!(" ({u} not converged, {b} lower bounds)"),
                };
                (
                    format!("{lo:.3}–{hi:.3}{note}"),
                    format!("{k}/{}", measured.len()),
                )
            };
            let steps = results.iter().map(|r| r.env_steps).max().unwrap_or(0);
            let (wall, _) = mean_std(&results.iter().map(|r| r.wall_s).collect::<Vec<_>>());
            per_step
                .entry(method.clone())
                .or_default()
                .extend(results.iter().map(|r| r.wall_s / r.env_steps.max(1) as f64));
            let n = results.len();
            let w_star: Vec<String> = known.w_star_discounted[..m - 1]
                .iter()
                .map(|w| format!("{w:.3}"))
                .collect();
            println!(
                "| {toy} | {method} | {optimal}/{n} ({optimal_sampled}/{n}) | {} | {} | {} | {in_bounds}/{n} | {floored}/{n} | {ratio} | {covers} | {steps} | {wall:.1} |",
                weights.join(", "),
                w_star.join(", "),
                cvs.join(", "),
            );
        }
    }
    println!();
    for (method, v) in &per_step {
        let (mean, _) = mean_std(v);
        println!("{method}: {:.2} µs of wall time per env step", mean * 1e6);
    }
    if let (Some(l), Some(p)) = (per_step.get("lppo"), per_step.get("ppo-3w*")) {
        let (l, p) = (mean_std(l).0, mean_std(p).0);
        println!(
            "LPPO (default rule) / PPO (scalarised) wall time per env step: {:.3}",
            l / p
        );
    }
}
