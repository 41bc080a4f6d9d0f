//! `safe-embed sweep FILE`: every run of a grid ([`crate::grid`]), then one results table.
//!
//! Each run lives in `DIR/<point>/seed-<s>/` and follows the stage rules of [`crate::stage`]:
//! a finished run of the same resolved config is reused, an interrupted one resumed, a changed
//! one moved aside and run again — so re-running a sweep runs only what is missing. A `train`
//! sweep's runs are jobs of one [`crate::schedule`] plan (on the [`crate::executor`] of the
//! [`StageContext`], at most `jobs` cores' worth at once); an `embed` sweep runs its
//! experiments one after another, each planning its own stages on the same executor.
//!
//! The results: `results.csv` and `results.md`, one row per run and one per grid point (mean
//! ± sd over its seeds, population sd as in the reports), each figure read from the run's
//! `summary.json` (`train`) or `report.json` (`embed`) by its dotted path (a `{mean, …}`
//! object counts as its mean), and `results.svg`/`.png`, each figure per grid point.

use std::path::{Path, PathBuf};

use anyhow::{bail, Context, Result};
use serde_json::Value;

use crate::executor::StageContext;
use crate::executor::{train_task, TrainJob};
use crate::grid::{Command, RunSpec, Sweep};
use crate::model::MeanStd;
use crate::report::chart::{colour, write_figure, Content, Figure, Markers, Panel};
use crate::schedule::Schedule;

/// One finished run's figures.
#[derive(Clone, Debug)]
pub struct RunResult {
    pub point: usize,
    pub seed: u64,
    /// Relative to the sweep's directory.
    pub dir: PathBuf,
    /// Found finished on disk (a `train` run; an `embed` run: every stage of it).
    pub reused: bool,
    /// Per figure: its value, `None` when the run's file does not have it.
    pub values: Vec<Option<f64>>,
}

/// What a sweep left: every run's figures, in the grid's order.
#[derive(Clone, Debug)]
pub struct SweepResults {
    pub runs: Vec<RunResult>,
    /// Per point, per figure: mean ± sd over its seeds.
    pub points: Vec<Vec<MeanStd>>,
}

/// Runs (or reuses) every run of `sweep` in `dir` and writes the results there.
pub fn run_sweep(sweep: &Sweep, dir: &Path, ctx: &StageContext) -> Result<SweepResults> {
    std::fs::create_dir_all(dir).with_context(|| format!("cannot create {}", dir.display()))?;
    let reused = match sweep.command {
        Command::Train => run_trainings(sweep, dir, ctx),
        Command::Embed => run_experiments(sweep, dir, ctx),
    }
    .with_context(|| format!("sweep {}", sweep.file.display()))?;
    let mut runs = Vec::new();
    for (run, reused) in sweep.runs.iter().zip(reused) {
        let file = dir.join(&run.dir).join(sweep.command.results_file());
        let text = std::fs::read_to_string(&file)
            .with_context(|| format!("cannot read {}", file.display()))?;
        let doc: Value =
            serde_json::from_str(&text).with_context(|| format!("{}: not JSON", file.display()))?;
        runs.push(RunResult {
            point: run.point,
            seed: run.seed,
            dir: run.dir.clone(),
            reused,
            values: sweep.figures.iter().map(|f| figure(&doc, f)).collect(),
        });
    }
    for (k, f) in sweep.figures.iter().enumerate() {
        if runs.iter().all(|r| r.values[k].is_none()) {
            let example = dir.join(&runs[0].dir).join(sweep.command.results_file());
            bail!(
                "{}: figure `{f}` is in no run's {} (a dotted path to a number, e.g. `eval.return.<objective>`; see {})",
                sweep.file.display(),
                sweep.command.results_file(),
                example.display()
            );
        }
    }
    let points = (0..sweep.points.len())
        .map(|p| {
            (0..sweep.figures.len())
                .map(|k| {
                    MeanStd::of(
                        runs.iter()
                            .filter(|r| r.point == p)
                            .filter_map(|r| r.values[k]),
                    )
                })
                .collect()
        })
        .collect();
    let results = SweepResults { runs, points };
    se_runlog::write_text_atomic(&dir.join("results.csv"), &csv(sweep, &results))?;
    se_runlog::write_text_atomic(&dir.join("results.md"), &markdown(sweep, &results))?;
    plot(sweep, &results, dir)?;
    Ok(results)
}

/// A `train` sweep: every run a job of one plan. Returns whether each was reused.
fn run_trainings(sweep: &Sweep, dir: &Path, ctx: &StageContext) -> Result<Vec<bool>> {
    let mut plan = Schedule::new();
    let total = sweep.runs.len();
    let tasks: Vec<_> = sweep
        .runs
        .iter()
        .enumerate()
        .map(|(k, run)| {
            let RunSpec::Train(cfg) = &run.spec else {
                unreachable!("a train sweep's runs are trainings")
            };
            let job = TrainJob {
                dir: dir.join(&run.dir),
                cfg: (**cfg).clone(),
                label: format!("[sweep {}/{total}] {}", k + 1, run.dir.display()),
                init_from: None,
            };
            train_task(&mut plan, &[], ctx, move |_| Ok(job))
        })
        .collect();
    let jobs = match sweep.jobs {
        0 => std::thread::available_parallelism().map_or(1, |n| n.get()),
        n => n,
    };
    let mut done = plan.run(ctx.job_limit(jobs), ctx.interrupt_flag())?;
    Ok(tasks.into_iter().map(|t| done.take(t).reused).collect())
}

/// An `embed` sweep: one experiment after another. Returns whether each was reused whole.
fn run_experiments(sweep: &Sweep, dir: &Path, ctx: &StageContext) -> Result<Vec<bool>> {
    let mut reused = Vec::new();
    for run in &sweep.runs {
        let RunSpec::Embed(cfg, text) = &run.spec else {
            unreachable!("an embed sweep's runs are experiments")
        };
        let report = crate::pipeline::run_embed(cfg, text, &dir.join(&run.dir), ctx, None)
            .with_context(|| format!("sweep run {}", run.dir.display()))?;
        reused.push(
            report
                .cost
                .stages
                .iter()
                .all(|s| s.reused || s.name.starts_with("eval-")),
        );
    }
    Ok(reused)
}

/// The number at the dotted `path` of `doc`; an object with a `mean` counts as its mean.
pub fn figure(doc: &Value, path: &str) -> Option<f64> {
    let mut v = doc;
    for part in path.split('.') {
        v = match v {
            Value::Object(map) => map.get(part)?,
            Value::Array(items) => items.get(part.parse::<usize>().ok()?)?,
            _ => return None,
        };
    }
    match v {
        Value::Object(map) => map.get("mean").and_then(Value::as_f64),
        Value::Bool(b) => Some(f64::from(u8::from(*b))),
        v => v.as_f64(),
    }
}

/// A CSV field, quoted when it holds a comma or a quote.
fn field(s: &str) -> String {
    if s.contains([',', '"', '\n']) {
        format!("\"{}\"", s.replace('"', "\"\""))
    } else {
        s.to_string()
    }
}

fn value(v: Option<f64>) -> String {
    v.map_or(String::new(), |x| format!("{x}"))
}

/// `results.csv`: per run, then per point (`seed` = `mean`, each figure's sd beside it).
fn csv(sweep: &Sweep, results: &SweepResults) -> String {
    let mut header = vec!["point".to_string(), "env".to_string()];
    header.extend(sweep.keys.iter().cloned());
    header.push("seed".into());
    for f in &sweep.figures {
        header.push(f.clone());
        header.push(format!("{f} sd"));
    }
    header.push("dir".into());
    let mut out = header
        .iter()
        .map(|h| field(h))
        .collect::<Vec<_>>()
        .join(",")
        + "\n";
    let point_cells = |p: usize| {
        let point = &sweep.points[p];
        let mut cells = vec![point.name.clone(), point.env.clone()];
        cells.extend(point.settings.iter().map(|(_, v)| v.clone()));
        cells
    };
    for r in &results.runs {
        let mut cells = point_cells(r.point);
        cells.push(r.seed.to_string());
        for v in &r.values {
            cells.push(value(*v));
            cells.push(String::new());
        }
        cells.push(r.dir.display().to_string());
        out += &(cells.iter().map(|c| field(c)).collect::<Vec<_>>().join(",") + "\n");
    }
    for (p, stats) in results.points.iter().enumerate() {
        let mut cells = point_cells(p);
        cells.push("mean".into());
        for s in stats {
            cells.push(value(s.mean));
            cells.push(value(s.std));
        }
        cells.push(sweep.points[p].name.clone());
        out += &(cells.iter().map(|c| field(c)).collect::<Vec<_>>().join(",") + "\n");
    }
    out
}

/// A figure's value in a table: a whole number as it is, else 4 significant digits.
fn cell(v: Option<f64>) -> String {
    match v {
        None => "—".into(),
        Some(x) if x.fract() == 0.0 && x.abs() < 1e9 => format!("{x}"),
        Some(x) if x != 0.0 && (x.abs() >= 1e5 || x.abs() < 1e-3) => format!("{x:.3e}"),
        Some(x) => {
            let digits = (3 - x.abs().log10().floor() as i32).clamp(0, 6) as usize;
            format!("{x:.digits$}")
        }
    }
}

/// `results.md`: the per-point table, then the per-run one.
fn markdown(sweep: &Sweep, results: &SweepResults) -> String {
    let row = |cells: Vec<String>| format!("| {} |\n", cells.join(" | "));
    let rule = |n: usize| format!("|{}\n", "---|".repeat(n));
    let mut head = vec!["#".to_string(), "env".to_string()];
    head.extend(sweep.keys.iter().map(|k| format!("`{k}`")));
    let settings = |p: usize| {
        let point = &sweep.points[p];
        let mut cells = vec![(p + 1).to_string(), format!("`{}`", point.env)];
        cells.extend(point.settings.iter().map(|(_, v)| v.clone()));
        cells
    };
    let mut md = format!(
        "# Sweep {}\n\n`{}` runs: {} grid points × {} seeds = {} runs ({} reused from an earlier invocation). Figures from each run's `{}`.\n\n## Per grid point (mean ± sd over seeds)\n\n",
        sweep.file.display(),
        match sweep.command {
            Command::Train => "train",
            Command::Embed => "embed",
        },
        sweep.points.len(),
        sweep.seeds.len(),
        results.runs.len(),
        results.runs.iter().filter(|r| r.reused).count(),
        sweep.command.results_file()
    );
    let mut h = head.clone();
    h.extend(sweep.figures.iter().map(|f| format!("`{f}`")));
    md += &row(h.clone());
    md += &rule(h.len());
    for (p, stats) in results.points.iter().enumerate() {
        let mut cells = settings(p);
        cells.extend(stats.iter().map(|s| match (s.mean, s.std) {
            (Some(m), Some(sd)) => format!("{} ± {}", cell(Some(m)), cell(Some(sd))),
            _ => "—".into(),
        }));
        md += &row(cells);
    }
    md += "\n## Per run\n\n";
    let mut h = head;
    h.push("seed".into());
    h.extend(sweep.figures.iter().map(|f| format!("`{f}`")));
    h.push("directory".into());
    md += &row(h.clone());
    md += &rule(h.len());
    for r in &results.runs {
        let mut cells = settings(r.point);
        cells.push(r.seed.to_string());
        cells.extend(r.values.iter().map(|v| cell(*v)));
        cells.push(format!("`{}`", r.dir.display()));
        md += &row(cells);
    }
    md += "\n![Each figure per grid point](results.svg)\n\nx: the grid point's number (# above); crosses: each seed, filled circles: the mean over seeds; one colour per env.\n";
    md
}

/// `results.svg`/`.png`: a panel per figure, its values per grid point.
fn plot(sweep: &Sweep, results: &SweepResults, dir: &Path) -> Result<()> {
    let envs: Vec<&str> = sweep.points.iter().fold(Vec::new(), |mut v, p| {
        if !v.contains(&p.env.as_str()) {
            v.push(&p.env);
        }
        v
    });
    let panels = sweep
        .figures
        .iter()
        .enumerate()
        .map(|(k, f)| {
            let mut panel = Panel::xy(f, "grid point", f);
            for (e, env) in envs.iter().enumerate() {
                let on_env = |p: usize| sweep.points[p].env == *env;
                let seeds: Vec<(f64, f64)> = results
                    .runs
                    .iter()
                    .filter(|r| on_env(r.point))
                    .filter_map(|r| r.values[k].map(|v| ((r.point + 1) as f64, v)))
                    .collect();
                let means: Vec<(f64, f64)> = results
                    .points
                    .iter()
                    .enumerate()
                    .filter(|(p, _)| on_env(*p))
                    .filter_map(|(p, s)| s[k].mean.map(|m| ((p + 1) as f64, m)))
                    .collect();
                panel = panel
                    .markers(Markers {
                        label: Some(format!("{env}, per seed")),
                        points: seeds,
                        colour: colour(e),
                        filled: false,
                    })
                    .markers(Markers {
                        label: Some(format!("{env}, mean")),
                        points: means,
                        colour: colour(e),
                        filled: true,
                    });
            }
            panel
        })
        .filter(|p| !matches!(&p.content, Content::XY { markers, .. } if markers.iter().all(|m| m.points.is_empty())))
        .collect();
    let figure = Figure {
        title: format!("Sweep {}", sweep.file.display()),
        panels,
        columns: sweep.figures.len().min(2),
    };
    write_figure(&figure, dir, "results")?;
    Ok(())
}
