//! Learning curves read from a run's `progress.csv`, and their mean ± std over seeds.
//!
//! A `progress.csv` has a header of column names and one row of numbers per update; an empty
//! cell means "no value yet" (e.g. the rolling return before the first episode ended). Seeds
//! log at different env-step counts, so [`Band::over_seeds`] interpolates every seed onto one
//! common grid of env steps before averaging.

use std::path::Path;

use anyhow::{Context, Result};

/// The columns of one `progress.csv`.
#[derive(Clone, Debug, Default)]
pub struct Progress {
    pub columns: Vec<String>,
    /// One row per update; `NaN` for an empty or unreadable cell.
    pub rows: Vec<Vec<f64>>,
}

impl Progress {
    /// Reads `path`. A missing header is an error naming the file; odd cells become `NaN`.
    pub fn load(path: &Path) -> Result<Progress> {
        let text =
            std::fs::read_to_string(path).with_context(|| format!("reading {}", path.display()))?;
        Progress::parse(&text).with_context(|| format!("parsing {}", path.display()))
    }

    /// Parses the text of a `progress.csv`.
    pub fn parse(text: &str) -> Result<Progress> {
        let mut lines = text.lines().filter(|l| !l.trim().is_empty());
        let header = lines
            .next()
            .context("the file is empty; expected a header row of column names")?;
        let columns: Vec<String> = header.split(',').map(|c| c.trim().to_string()).collect();
        let rows = lines
            .map(|line| {
                line.split(',')
                    .map(|cell| cell.trim().parse::<f64>().unwrap_or(f64::NAN))
                    .collect()
            })
            .collect();
        Ok(Progress { columns, rows })
    }

    /// Whether the file has `column`.
    pub fn has(&self, column: &str) -> bool {
        self.columns.iter().any(|c| c == column)
    }

    /// `(env_steps, value)` pairs of `column`, skipping rows where either is missing.
    /// Empty when the column is absent.
    pub fn series(&self, column: &str) -> Vec<(f64, f64)> {
        self.ratio_series(column, None)
    }

    /// `(env_steps, numerator / denominator)` pairs (or just the numerator without a
    /// denominator), skipping rows where any value is missing or the ratio is not finite.
    pub fn ratio_series(&self, numerator: &str, denominator: Option<&str>) -> Vec<(f64, f64)> {
        let index = |name: &str| self.columns.iter().position(|c| c == name);
        let (Some(x), Some(n)) = (index("env_steps"), index(numerator)) else {
            return Vec::new();
        };
        let d = match denominator {
            Some(name) => match index(name) {
                Some(d) => Some(d),
                None => return Vec::new(),
            },
            None => None,
        };
        let cell = |row: &Vec<f64>, i: usize| row.get(i).copied().unwrap_or(f64::NAN);
        self.rows
            .iter()
            .map(|row| {
                let value = match d {
                    Some(d) => cell(row, n) / cell(row, d),
                    None => cell(row, n),
                };
                (cell(row, x), value)
            })
            .filter(|(x, y)| x.is_finite() && y.is_finite())
            .collect()
    }
}

/// A mean curve with a ± one-std band, over seeds, on a common x grid.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct Band {
    pub x: Vec<f64>,
    pub mean: Vec<f64>,
    pub std: Vec<f64>,
    /// How many seeds contributed.
    pub seeds: usize,
}

/// Points on the common grid.
const GRID_POINTS: usize = 200;

impl Band {
    /// Interpolates every non-empty seed curve onto `GRID_POINTS` env-step values spanning the
    /// range all of them cover (from the largest first x to the smallest last x), then takes
    /// the mean and population std at each. `None` when no seed has at least one point.
    pub fn over_seeds(curves: &[Vec<(f64, f64)>]) -> Option<Band> {
        let curves: Vec<&Vec<(f64, f64)>> = curves.iter().filter(|c| !c.is_empty()).collect();
        if curves.is_empty() {
            return None;
        }
        let start = curves.iter().map(|c| c[0].0).fold(f64::MIN, f64::max);
        let end = curves
            .iter()
            .map(|c| c[c.len() - 1].0)
            .fold(f64::MAX, f64::min);
        let n = if end > start { GRID_POINTS } else { 1 };
        let x: Vec<f64> = (0..n)
            .map(|i| {
                if n == 1 {
                    end.max(start)
                } else {
                    start + (end - start) * i as f64 / (n - 1) as f64
                }
            })
            .collect();
        let mut mean = Vec::with_capacity(n);
        let mut std = Vec::with_capacity(n);
        for &xi in &x {
            let values: Vec<f64> = curves.iter().map(|c| interpolate(c, xi)).collect();
            let m = values.iter().sum::<f64>() / values.len() as f64;
            let var = values.iter().map(|v| (v - m).powi(2)).sum::<f64>() / values.len() as f64;
            mean.push(m);
            std.push(var.sqrt());
        }
        Some(Band {
            x,
            mean,
            std,
            seeds: curves.len(),
        })
    }
}

/// Linear interpolation of a curve sorted by x; clamps outside its range.
pub fn interpolate(curve: &[(f64, f64)], x: f64) -> f64 {
    match curve.iter().position(|&(cx, _)| cx >= x) {
        None => curve.last().map_or(f64::NAN, |p| p.1),
        Some(0) => curve[0].1,
        Some(i) => {
            let (x0, y0) = curve[i - 1];
            let (x1, y1) = curve[i];
            if x1 > x0 {
                y0 + (y1 - y0) * (x - x0) / (x1 - x0)
            } else {
                y1
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn empty_cells_are_skipped_and_ratios_taken() {
        let p = Progress::parse("env_steps,return/a,coef/a,coef/b\n1,,4,2\n2,3,6,2\n").unwrap();
        assert_eq!(p.series("return/a"), vec![(2.0, 3.0)]);
        assert_eq!(
            p.ratio_series("coef/a", Some("coef/b")),
            vec![(1.0, 2.0), (2.0, 3.0)]
        );
        assert!(p.series("missing").is_empty());
    }

    #[test]
    fn band_averages_seeds_on_a_common_grid() {
        let a = vec![(0.0, 0.0), (10.0, 10.0)];
        let b = vec![(0.0, 2.0), (5.0, 7.0), (10.0, 12.0)];
        let band = Band::over_seeds(&[a, b, Vec::new()]).unwrap();
        assert_eq!(band.seeds, 2);
        assert_eq!(band.x.len(), GRID_POINTS);
        let last = band.x.len() - 1;
        assert!((band.mean[last] - 11.0).abs() < 1e-9);
        assert!((band.std[last] - 1.0).abs() < 1e-9);
        assert!((interpolate(&[(0.0, 0.0), (10.0, 10.0)], 2.5) - 2.5).abs() < 1e-12);
    }
}
