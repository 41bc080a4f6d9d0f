//! The experiment report: `report.json`, `report.md`, a self-contained `report.html` and
//! `figures/*.svg|png`, written from a [`Report`] and the run directories it names.
//!
//! * [`progress`] reads learning curves from `progress.csv` and averages seeds;
//! * [`chart`] describes and draws figures with plotters;
//! * [`figures`] builds the report's figures from the data;
//! * [`content`] says what the report says (the weights, Table 1, probes, cost, …);
//! * [`approx`] says what AE's search probed and found;
//! * [`baselines`] adds `[baselines]`' columns to Table 1 and sets π_s beside them;
//! * [`document`] renders that content as Markdown and as HTML;
//! * [`summary`] is the few lines the CLI prints when an experiment finishes.

mod approx;
pub mod baselines;
pub mod chart;
pub mod content;
pub mod document;
mod equivalence;
pub mod figures;
pub mod progress;
pub mod summary;

use std::path::{Path, PathBuf};

use anyhow::{Context, Result};

use crate::model::Report;

/// Writes `report.json`, `figures/*`, `report.md` and `report.html` into `experiment_dir`
/// and returns the paths written. Run directories and trajectory files named in `report`
/// are read relative to `experiment_dir`; one that cannot be read leaves its curve or track
/// out (said in the report's notes) rather than failing the report.
pub fn write_report(report: &Report, experiment_dir: &Path) -> Result<Vec<PathBuf>> {
    std::fs::create_dir_all(experiment_dir)
        .with_context(|| format!("creating {}", experiment_dir.display()))?;
    let mut written = Vec::new();

    let json = experiment_dir.join("report.json");
    se_runlog::write_json_atomic(&json, report)
        .with_context(|| format!("writing {}", json.display()))?;
    written.push(json);

    let mut figures = figures::FigureContext::new(report, experiment_dir);
    figures.draw_all()?;
    written.append(&mut figures.written);

    let blocks = content::blocks(report, &figures.figures, &figures.warnings);
    let markdown = experiment_dir.join("report.md");
    se_runlog::write_text_atomic(&markdown, &document::to_markdown(&blocks))
        .with_context(|| format!("writing {}", markdown.display()))?;
    written.push(markdown);

    let html_text = document::to_html(&content::title(report), &blocks, &figures.figures_dir)?;
    let html = experiment_dir.join("report.html");
    se_runlog::write_text_atomic(&html, &html_text)
        .with_context(|| format!("writing {}", html.display()))?;
    written.push(html);
    Ok(written)
}
