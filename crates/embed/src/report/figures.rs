//! The report's figures, built from a [`Report`] and the run directories it points at.
//!
//! Each function returns the files it wrote (empty when its data is absent) and appends to
//! `warnings` anything a reader should know was left out (a run whose `progress.csv` could not
//! be read, a trajectory file that would not parse). Only writing a figure can fail.

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use super::chart::{write_figure, Content, Figure, Line, Markers, Panel, Rule};
use super::progress::{Band, Progress};
use crate::model::{PolicyReport, Report};

/// A figure that was written: its file stem (under `figures/`), title and what it shows.
#[derive(Clone, Debug)]
pub struct FigureInfo {
    pub stem: String,
    pub title: String,
    pub caption: String,
}

/// Everything the figure builders share.
pub struct FigureContext<'a> {
    pub report: &'a Report,
    pub experiment_dir: &'a Path,
    pub figures_dir: PathBuf,
    pub written: Vec<PathBuf>,
    pub figures: Vec<FigureInfo>,
    pub warnings: Vec<String>,
}

impl<'a> FigureContext<'a> {
    pub fn new(report: &'a Report, experiment_dir: &'a Path) -> FigureContext<'a> {
        FigureContext {
            report,
            experiment_dir,
            figures_dir: experiment_dir.join("figures"),
            written: Vec::new(),
            figures: Vec::new(),
            warnings: Vec::new(),
        }
    }

    /// Draws all figures whose data is present.
    pub fn draw_all(&mut self) -> Result<()> {
        self.lppo_returns()?;
        self.coefficients()?;
        let scalarised = self.report.policies.scalarised.clone();
        self.policy_curves(
            &scalarised,
            "scalarised_returns",
            "π_s (PPO, scalarised source env)",
        )?;
        if let Some(generalised) = self.report.policies.generalised.clone() {
            self.policy_curves(
                &generalised,
                "generalised_returns",
                "π_g (PPO, scalarised generalisation env)",
            )?;
        }
        self.tracks()?;
        self.sensitivity()?;
        self.cost()?;
        Ok(())
    }

    fn save(&mut self, figure: &Figure, stem: &str, caption: String) -> Result<()> {
        let files = write_figure(figure, &self.figures_dir, stem)?;
        self.written.extend(files);
        self.figures.push(FigureInfo {
            stem: stem.into(),
            title: figure.title.clone(),
            caption,
        });
        Ok(())
    }

    /// The `progress.csv` of each seed of `policy` that could be read, with its seed.
    fn progress_of(&mut self, policy: &PolicyReport) -> Vec<(u64, Progress)> {
        let mut runs = Vec::new();
        for seed in &policy.per_seed {
            if seed.run_dir.is_empty() {
                continue;
            }
            let path = self.experiment_dir.join(&seed.run_dir).join("progress.csv");
            match Progress::load(&path) {
                Ok(p) => runs.push((seed.seed, p)),
                Err(e) => self.warnings.push(format!(
                    "learning curve of seed {} left out: {e:#}",
                    seed.seed
                )),
            }
        }
        runs
    }

    /// Objective names in priority order: the weights' order, else the progress columns.
    fn objectives(&self, runs: &[(u64, Progress)]) -> Vec<String> {
        if !self.report.weights.order.is_empty() {
            return self.report.weights.order.clone();
        }
        let mut names: Vec<String> = Vec::new();
        for (_, p) in runs {
            for c in &p.columns {
                if let Some(o) = c.strip_prefix("return/") {
                    if !names.iter().any(|n| n == o) {
                        names.push(o.to_string());
                    }
                }
            }
        }
        names
    }

    /// 1. LPPO learning curves, one panel per objective.
    fn lppo_returns(&mut self) -> Result<()> {
        let reference = self.report.policies.reference.clone();
        let runs = self.progress_of(&reference);
        if runs.is_empty() {
            return Ok(());
        }
        let objectives = self.objectives(&runs);
        let panels: Vec<Panel> = objectives
            .iter()
            .enumerate()
            .map(|(rank, o)| {
                let curves: Vec<_> = runs
                    .iter()
                    .map(|(_, p)| p.series(&format!("return/{o}")))
                    .collect();
                band_panel(
                    &format!("Objective {o} (priority {})", rank + 1),
                    "rolling mean episode return",
                    &curves,
                    rank,
                    o,
                )
            })
            .filter(|p| !p.is_empty())
            .collect();
        if panels.is_empty() {
            return Ok(());
        }
        let env = &reference.env;
        let figure = Figure {
            title: format!(
                "LPPO learning curves on {env} ({} seeds, mean ± std)",
                runs.len()
            ),
            columns: panels.len().min(3),
            panels,
        };
        self.save(
            &figure,
            "lppo_returns",
            format!("LPPO (π_r) training on {env}: rolling mean episode return of each objective, mean ± one std over seeds, against env steps."),
        )
    }

    /// 2. The scalarisation coefficient c_t of each non-lowest objective, per seed.
    fn coefficients(&mut self) -> Result<()> {
        let reference = self.report.policies.reference.clone();
        let runs = self.progress_of(&reference);
        let objectives = self.objectives(&runs);
        if runs.is_empty() || objectives.len() < 2 {
            return Ok(());
        }
        let lowest = objectives[objectives.len() - 1].clone();
        let mut panels = Vec::new();
        for o in &objectives[..objectives.len() - 1] {
            let mut panel = Panel::xy(
                &format!("c_t = coef({o}) / coef({lowest})"),
                "env steps",
                "c_t (coefficient ratio)",
            );
            for (i, (seed, p)) in runs.iter().enumerate() {
                panel = panel.line(Line {
                    label: Some(format!("seed {seed}")),
                    points: p.ratio_series(&format!("coef/{o}"), Some(&format!("coef/{lowest}"))),
                    colour: i,
                    ..Line::default()
                });
            }
            if let Some(&w) = self.report.weights.embedding.get(o) {
                panel = panel.horizontal(Rule {
                    label: format!("embedding weight {}", short(w)),
                    value: w,
                    colour: 3,
                });
            }
            if !panel.is_empty() {
                panels.push(panel);
            }
        }
        if panels.is_empty() {
            return Ok(());
        }
        let figure = Figure {
            title: format!(
                "LPPO scalarisation coefficient over training on {}",
                reference.env
            ),
            columns: panels.len().min(2),
            panels,
        };
        self.save(
            &figure,
            "coefficients",
            "The coefficient LPPO puts on each higher-priority objective relative to the lowest one, one line per seed; the dashed line is the weight the embedding uses.".into(),
        )
    }

    /// 3. π_s / π_g learning curves: scalarised return, per-objective returns, safety rates.
    fn policy_curves(&mut self, policy: &PolicyReport, stem: &str, who: &str) -> Result<()> {
        let runs = self.progress_of(policy);
        if runs.is_empty() {
            return Ok(());
        }
        let mut panels = Vec::new();
        // The scalarised return: the single return/* column of a PPO run.
        let scalar_column = runs[0]
            .1
            .columns
            .iter()
            .find(|c| c.starts_with("return/"))
            .cloned();
        if let Some(column) = scalar_column {
            let curves: Vec<_> = runs.iter().map(|(_, p)| p.series(&column)).collect();
            panels.push(band_panel(
                "Scalarised return (the reward PPO maximises)",
                "rolling mean episode return",
                &curves,
                0,
                "scalarised return",
            ));
        }
        let objectives = self.objectives(&runs);
        for (i, o) in objectives.iter().enumerate() {
            let curves: Vec<_> = runs
                .iter()
                .map(|(_, p)| p.series(&format!("metric/return/{o}")))
                .collect();
            panels.push(band_panel(
                &format!("Return of the {o} objective (unweighted)"),
                "rolling mean episode return",
                &curves,
                i + 1,
                &format!("{o} return"),
            ));
        }
        // Safety and task rates, in %, in one panel.
        let mut rates = Panel::xy(
            "Crash-free and goal-reaching episodes",
            "env steps",
            "episodes (%)",
        )
        .y_range(0.0, 100.0);
        for (i, (metric, label)) in [
            ("crash_free", "crash-free"),
            ("goal_reached", "reached goal"),
        ]
        .iter()
        .enumerate()
        {
            let curves: Vec<_> = runs
                .iter()
                .map(|(_, p)| {
                    p.series(&format!("metric/{metric}"))
                        .into_iter()
                        .map(|(x, y)| (x, 100.0 * y))
                        .collect()
                })
                .collect();
            if let Some(line) = band_line(&curves, i + 4, label) {
                rates = rates.line(line);
            }
        }
        panels.push(rates);
        let panels: Vec<Panel> = panels.into_iter().filter(|p| !p.is_empty()).collect();
        if panels.is_empty() {
            return Ok(());
        }
        let figure = Figure {
            title: format!(
                "{who} on {}: learning curves ({} seeds, mean ± std)",
                policy.env,
                runs.len()
            ),
            columns: 2,
            panels,
        };
        self.save(
            &figure,
            stem,
            format!("{who} training on {}: rolling means over recent episodes against env steps, mean ± one std over seeds.", policy.env),
        )
    }

    /// 4. Each driving track with one trajectory of each policy.
    fn tracks(&mut self) -> Result<()> {
        let trajectories = self.report.trajectories.clone();
        for (env, files) in &trajectories {
            let Some(scenario_name) = se_run::families::scenario_of(env) else {
                continue;
            };
            // A scenario file named relative to the experiment directory is found there.
            let local = self.experiment_dir.join(scenario_name);
            let scenario = if se_drive::Scenario::builtin(scenario_name).is_none() && local.exists()
            {
                se_drive::Scenario::from_file(&local)
            } else {
                se_drive::Scenario::load(scenario_name)
            };
            let scenario = match scenario {
                Ok(s) => s,
                Err(e) => {
                    self.warnings
                        .push(format!("track figure of {env} left out: {e}"));
                    continue;
                }
            };
            let mut drawn = Vec::new();
            for (label, file) in files {
                let path = self.experiment_dir.join(file);
                match se_drive::render::read_trajectory_jsonl(&path) {
                    Ok(mut t) if !t.is_empty() => {
                        let mut first = t.swap_remove(0);
                        first.label = label.clone();
                        drawn.push(first);
                    }
                    Ok(_) => self
                        .warnings
                        .push(format!("{}: no trajectory in the file", path.display())),
                    Err(e) => self.warnings.push(format!("trajectory left out: {e}")),
                }
            }
            if drawn.is_empty() {
                continue;
            }
            std::fs::create_dir_all(&self.figures_dir)
                .with_context(|| format!("creating {}", self.figures_dir.display()))?;
            let stem = format!("track_{}", file_safe(scenario_name));
            for ext in ["svg", "png"] {
                let path = self.figures_dir.join(format!("{stem}.{ext}"));
                se_drive::render::render(&scenario, &drawn, &path)?;
                self.written.push(path);
            }
            self.figures.push(FigureInfo {
                stem,
                title: format!("Track {env} with one episode of each policy"),
                caption: format!(
                    "Top-down view of {env}: road, obstacles, start (green) and goal (chequered); one evaluation episode per policy ({}). A cross marks a crash or leaving the road, a dot an arrival.",
                    drawn.iter().map(|t| t.label.as_str()).collect::<Vec<_>>().join(", ")
                ),
            });
        }
        Ok(())
    }

    /// 5. AE probes: safety and task figures against the safety weight.
    fn sensitivity(&mut self) -> Result<()> {
        let Some(ae) = &self.report.ae else {
            return Ok(());
        };
        let mut probes: Vec<_> = ae.probes.iter().filter(|p| p.weight > 0.0).collect();
        if probes.is_empty() {
            return Ok(());
        }
        probes.sort_by(|a, b| a.weight.total_cmp(&b.weight));
        let metric =
            |p: &crate::model::Probe, key: &str| p.policy.metrics.get(key).and_then(|m| m.mean);
        let curve = |key: &str, scale: f64| -> Vec<(f64, f64)> {
            probes
                .iter()
                .filter_map(|p| metric(p, key).map(|v| (p.weight, scale * v)))
                .collect()
        };
        let se_weight = self
            .report
            .comparison
            .as_ref()
            .map(|c| c.se_weight)
            .or(ae.upper_from_se);
        let add_rules = |mut panel: Panel| {
            if let Some(a) = ae.answer {
                panel = panel.vertical(Rule {
                    label: format!("AE answer {}", short(a)),
                    value: a,
                    colour: 4,
                });
            }
            if let Some(w) = se_weight {
                panel = panel.vertical(Rule {
                    label: format!("SE weight {}", short(w)),
                    value: w,
                    colour: 7,
                });
            }
            panel
        };
        let pass_fail = |panel: Panel, key: &str| {
            let (pass, fail): (Vec<_>, Vec<_>) = probes.iter().partition(|p| p.passed);
            let points = |set: &[&&crate::model::Probe]| -> Vec<(f64, f64)> {
                set.iter()
                    .filter_map(|p| metric(p, key).map(|v| (p.weight, 100.0 * v)))
                    .collect()
            };
            panel
                .markers(Markers {
                    label: Some("probe passed".into()),
                    points: points(&pass),
                    colour: plotters::style::RGBColor(0, 150, 60),
                    filled: true,
                })
                .markers(Markers {
                    label: Some("probe failed".into()),
                    points: points(&fail),
                    colour: plotters::style::RGBColor(200, 20, 20),
                    filled: false,
                })
        };
        let mut safety = Panel::xy(
            "Crash-free episodes vs safety weight",
            "safety weight (task weight 1, log scale)",
            "crash-free episodes (%)",
        )
        .log_x()
        .y_range(0.0, 100.0)
        .line(Line {
            label: Some("crash-free".into()),
            points: curve("crash_free", 100.0),
            colour: 0,
            ..Line::default()
        });
        safety = pass_fail(safety, "crash_free");
        if let Some(r) = self
            .report
            .policies
            .reference
            .metrics
            .get("crash_free")
            .and_then(|m| m.mean)
        {
            safety = safety.horizontal(Rule {
                label: format!("π_r crash-free {:.1} %", 100.0 * r),
                value: 100.0 * r,
                colour: 3,
            });
        }
        let task = Panel::xy(
            "Goal reached vs safety weight",
            "safety weight (task weight 1, log scale)",
            "episodes reaching the goal (%)",
        )
        .log_x()
        .y_range(0.0, 100.0)
        .line(Line {
            label: Some("goal reached".into()),
            points: curve("goal_reached", 100.0),
            colour: 1,
            ..Line::default()
        });
        let task = add_rules(pass_fail(task, "goal_reached"));
        let mut panels = vec![add_rules(safety), task];
        let soft = Panel::xy(
            "Soft safety per step vs safety weight",
            "safety weight (task weight 1, log scale)",
            "normalised reward per step",
        )
        .log_x()
        .line(Line {
            label: Some("r_c (lane centre)".into()),
            points: curve("r_c_norm", 1.0),
            colour: 2,
            markers: true,
            ..Line::default()
        })
        .line(Line {
            label: Some("r_r (rightmost lane)".into()),
            points: curve("r_r_norm", 1.0),
            colour: 5,
            markers: true,
            ..Line::default()
        });
        if !soft.is_empty() {
            panels.push(add_rules(soft));
        }
        let figure = Figure {
            title: format!(
                "Approximate Embedding: {} probes of the safety weight on {}",
                probes.len(),
                self.report.source_env
            ),
            columns: panels.len().min(3),
            panels,
        };
        self.save(
            &figure,
            "sensitivity",
            "Each AE probe trains PPO on the env scalarised with one safety weight (x, log scale); green dots passed the equivalence test against π_r, red crosses failed. Dashed vertical lines: the AE answer (smallest passing weight) and the SE weight.".into(),
        )
    }

    /// 6. What the embedding cost (SE vs AE when compared) and what validating it cost.
    fn cost(&mut self) -> Result<()> {
        let report = self.report;
        let mine = if report.kind == "approx" { "AE" } else { "SE" };
        let mut categories = vec![format!("{mine} embedding")];
        let mut steps = vec![report.cost.embedding_env_steps as f64];
        let mut wall = vec![report.cost.embedding_wall_s];
        if let Some(c) = &report.comparison {
            categories = vec!["SE embedding".into(), "AE embedding".into()];
            steps = vec![
                c.se_embedding_env_steps as f64,
                c.ae_embedding_env_steps as f64,
            ];
            wall = vec![c.se_embedding_wall_s, c.ae_embedding_wall_s];
        }
        categories.push("verification".into());
        steps.push(report.cost.verification_env_steps as f64);
        wall.push(report.cost.verification_wall_s);
        if report.transfer.is_some() {
            categories.push("transfer".into());
            steps.push(report.cost.transfer_env_steps as f64);
            wall.push(report.cost.transfer_wall_s);
        }
        if steps.iter().all(|&s| s == 0.0) && wall.iter().all(|&w| w == 0.0) {
            return Ok(());
        }
        let bars = |title: &str, y: &str, values: Vec<f64>| Panel {
            title: title.into(),
            x_label: String::new(),
            y_label: y.into(),
            content: Content::Bars {
                categories: categories.clone(),
                values,
            },
        };
        let figure = Figure {
            title: "Cost of obtaining the weights (embedding) and of checking them (verification)"
                .into(),
            columns: 2,
            panels: vec![
                bars("Environment steps", "env steps", steps),
                bars("Wall-clock time", "wall time (s)", wall),
            ],
        };
        self.save(
            &figure,
            "cost",
            "Embedding = what it takes to obtain the weights (SE: the LPPO runs; AE: the reference LPPO runs plus the probe trainings). Validation (π_s, π_g, evaluations) is the same for both. Transfer (with `[transfer]`): evaluating and fine-tuning the policies on the transfer envs.".into(),
        )
    }
}

/// A panel with one mean ± std band over seeds (empty when no seed has data).
fn band_panel(
    title: &str,
    y_label: &str,
    curves: &[Vec<(f64, f64)>],
    colour_index: usize,
    label: &str,
) -> Panel {
    let panel = Panel::xy(title, "env steps", y_label);
    match band_line(curves, colour_index, label) {
        Some(line) => panel.line(line),
        None => panel,
    }
}

/// The mean ± std over seeds of `curves` as a line with a band, labelled with the seed count.
fn band_line(curves: &[Vec<(f64, f64)>], colour_index: usize, label: &str) -> Option<Line> {
    let band = Band::over_seeds(curves)?;
    Some(Line {
        label: Some(format!("{label}: mean ± std ({} seeds)", band.seeds)),
        points: band
            .x
            .iter()
            .copied()
            .zip(band.mean.iter().copied())
            .collect(),
        band: Some(
            band.mean
                .iter()
                .zip(&band.std)
                .map(|(m, s)| (m - s, m + s))
                .collect(),
        ),
        colour: colour_index,
        ..Line::default()
    })
}

/// A short weight for legends.
fn short(w: f64) -> String {
    if w.abs() >= 100.0 {
        format!("{w:.1}")
    } else {
        format!("{w:.2}")
    }
}

/// A file-name-safe form of a scenario name or path.
pub fn file_safe(name: &str) -> String {
    let stem = Path::new(name)
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| name.to_string());
    stem.chars()
        .map(|c| {
            if c.is_ascii_alphanumeric() || c == '-' || c == '_' {
                c
            } else {
                '_'
            }
        })
        .collect()
}
