//! A small description language for the report's charts, and its drawing with plotters.
//!
//! A [`Figure`] is a title and a grid of [`Panel`]s. A panel is either an x–y chart (lines
//! with optional ± std bands, point markers, horizontal and vertical reference rules; x may be
//! logarithmic) or a bar chart. [`write_figure`] draws the figure twice, as `<stem>.svg` and
//! `<stem>.png`. Every panel has a title and axis labels; every line, marker set and rule that
//! has a label appears in the legend, which sits in headroom reserved above the data so it
//! never hides a curve. Text uses the DejaVu Sans font embedded in the binary.

use std::path::{Path, PathBuf};

use anyhow::{anyhow, Result};
use plotters::coord::ranged1d::{DefaultFormatting, KeyPointHint};
use plotters::coord::types::RangedCoordf64;
use plotters::coord::Shift;
use plotters::prelude::*;
use plotters::style::text_anchor::{HPos, Pos, VPos};
// Text and colours are the track pictures' (se_drive::render): one embedded font, one palette.
use se_drive::render::{register_font, FONT, PALETTE};

/// The `i`-th palette colour.
pub fn colour(i: usize) -> RGBColor {
    PALETTE[i % PALETTE.len()]
}

/// A curve, optionally with a band (`lo`, `hi` at each of its x).
#[derive(Clone, Debug, Default)]
pub struct Line {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub band: Option<Vec<(f64, f64)>>,
    pub colour: usize,
    pub dashed: bool,
    /// Draw a marker at every point too (for short, sparse curves such as probe sequences).
    pub markers: bool,
}

/// Point markers: filled circles, or crosses when `filled` is false.
#[derive(Clone, Debug, Default)]
pub struct Markers {
    pub label: Option<String>,
    pub points: Vec<(f64, f64)>,
    pub colour: RGBColor,
    pub filled: bool,
}

/// A dashed reference line across the whole panel at one value.
#[derive(Clone, Debug, Default)]
pub struct Rule {
    pub label: String,
    pub value: f64,
    pub colour: usize,
}

/// What a panel shows.
#[derive(Clone, Debug)]
pub enum Content {
    XY {
        lines: Vec<Line>,
        markers: Vec<Markers>,
        horizontal: Vec<Rule>,
        vertical: Vec<Rule>,
        log_x: bool,
        /// Fixed y range (e.g. 0–100 % for rates); derived from the data when `None`.
        y_range: Option<(f64, f64)>,
    },
    /// One bar per category, each labelled under the axis and with its value above it.
    Bars {
        categories: Vec<String>,
        values: Vec<f64>,
    },
}

/// One chart of a figure.
#[derive(Clone, Debug)]
pub struct Panel {
    pub title: String,
    pub x_label: String,
    pub y_label: String,
    pub content: Content,
}

impl Panel {
    /// An empty x–y panel with linear axes.
    pub fn xy(title: &str, x_label: &str, y_label: &str) -> Panel {
        Panel {
            title: title.into(),
            x_label: x_label.into(),
            y_label: y_label.into(),
            content: Content::XY {
                lines: Vec::new(),
                markers: Vec::new(),
                horizontal: Vec::new(),
                vertical: Vec::new(),
                log_x: false,
                y_range: None,
            },
        }
    }

    /// Adds a line (no-op on a bar panel).
    pub fn line(mut self, line: Line) -> Panel {
        if let Content::XY { lines, .. } = &mut self.content {
            lines.push(line);
        }
        self
    }

    pub fn markers(mut self, m: Markers) -> Panel {
        if let Content::XY { markers, .. } = &mut self.content {
            markers.push(m);
        }
        self
    }

    pub fn horizontal(mut self, rule: Rule) -> Panel {
        if let Content::XY { horizontal, .. } = &mut self.content {
            horizontal.push(rule);
        }
        self
    }

    pub fn vertical(mut self, rule: Rule) -> Panel {
        if let Content::XY { vertical, .. } = &mut self.content {
            vertical.push(rule);
        }
        self
    }

    pub fn log_x(mut self) -> Panel {
        if let Content::XY { log_x, .. } = &mut self.content {
            *log_x = true;
        }
        self
    }

    pub fn y_range(mut self, lo: f64, hi: f64) -> Panel {
        if let Content::XY { y_range, .. } = &mut self.content {
            *y_range = Some((lo, hi));
        }
        self
    }

    /// Whether the panel has anything to draw.
    pub fn is_empty(&self) -> bool {
        match &self.content {
            Content::XY { lines, markers, .. } => {
                lines.iter().all(|l| l.points.is_empty())
                    && markers.iter().all(|m| m.points.is_empty())
            }
            Content::Bars { values, .. } => values.is_empty(),
        }
    }
}

/// A titled grid of panels.
#[derive(Clone, Debug)]
pub struct Figure {
    pub title: String,
    pub panels: Vec<Panel>,
    pub columns: usize,
}

const PANEL_WIDTH: u32 = 720;
const PANEL_HEIGHT: u32 = 470;
const TITLE_HEIGHT: u32 = 56;

/// Draws `figure` to `<dir>/<stem>.svg` and `<dir>/<stem>.png`; returns both paths.
pub fn write_figure(figure: &Figure, dir: &Path, stem: &str) -> Result<Vec<PathBuf>> {
    register_font();
    std::fs::create_dir_all(dir).map_err(|e| anyhow!("creating {}: {e}", dir.display()))?;
    let columns = figure.columns.clamp(1, figure.panels.len().max(1));
    let rows = figure.panels.len().max(1).div_ceil(columns);
    let size = (
        PANEL_WIDTH * columns as u32,
        PANEL_HEIGHT * rows as u32 + TITLE_HEIGHT,
    );
    let svg = dir.join(format!("{stem}.svg"));
    let png = dir.join(format!("{stem}.png"));
    {
        let root = SVGBackend::new(&svg, size).into_drawing_area();
        draw_figure(&root, figure, rows, columns)
            .and_then(|_| root.present())
            .map_err(|e| anyhow!("drawing {}: {e}", svg.display()))?;
    }
    {
        let root = BitMapBackend::new(&png, size).into_drawing_area();
        draw_figure(&root, figure, rows, columns)
            .and_then(|_| root.present())
            .map_err(|e| anyhow!("drawing {}: {e}", png.display()))?;
    }
    Ok(vec![svg, png])
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw_figure<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    figure: &Figure,
    rows: usize,
    columns: usize,
) -> DrawResult<DB> {
    root.fill(&WHITE)?;
    let (title_area, body) = root.split_vertically(TITLE_HEIGHT);
    // Shrink a long title to the figure's width (a glyph averages ~0.45 of the nominal size).
    let width = root.dim_in_pixel().0 as f64 - 32.0;
    let glyphs = figure.title.chars().count().max(1) as f64;
    let title_size = (width / (glyphs * 0.45)).clamp(14.0, 28.0);
    title_area.draw(&Text::new(
        figure.title.clone(),
        (16, 14),
        (FONT, title_size).into_font().color(&BLACK),
    ))?;
    let cells = body.split_evenly((rows, columns));
    for (panel, area) in figure.panels.iter().zip(cells.iter()) {
        match &panel.content {
            Content::XY { .. } => draw_xy(area, panel)?,
            Content::Bars { categories, values } => draw_bars(area, panel, categories, values)?,
        }
    }
    Ok(())
}

/// Human-readable tick labels: 1.5M, 250k, 2.5k, 0.25.
pub fn short_number(v: f64) -> String {
    let a = v.abs();
    if a >= 1e6 {
        trim(format!("{:.2}", v / 1e6)) + "M"
    } else if a >= 1e3 {
        trim(format!("{:.1}", v / 1e3)) + "k"
    } else if a >= 100.0 || v == v.round() {
        format!("{v:.0}")
    } else if a >= 1.0 {
        trim(format!("{v:.2}"))
    } else {
        trim(format!("{v:.3}"))
    }
}

fn trim(s: String) -> String {
    if s.contains('.') {
        s.trim_end_matches('0').trim_end_matches('.').to_string()
    } else {
        s
    }
}

/// The x value a panel plots for a data x (log10 on a log axis); `None` for a non-finite x
/// or, on a log axis, a non-positive one.
fn plot_x(x: f64, log_x: bool) -> Option<f64> {
    if !x.is_finite() {
        None
    } else if !log_x {
        Some(x)
    } else if x > 0.0 {
        Some(x.log10())
    } else {
        None
    }
}

/// The plotted point for a data point; `None` when either coordinate cannot be drawn.
fn plot_point((x, y): (f64, f64), log_x: bool) -> Option<(f64, f64)> {
    plot_x(x, log_x).filter(|_| y.is_finite()).map(|x| (x, y))
}

fn draw_no_data<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
) -> DrawResult<DB> {
    let (w, h) = area.dim_in_pixel();
    area.draw(&Text::new(
        panel.title.clone(),
        (20, 12),
        (FONT, 20).into_font(),
    ))?;
    area.draw(&Text::new(
        "(no data)",
        (w as i32 / 2 - 40, h as i32 / 2),
        (FONT, 18).into_font().color(&RGBColor(120, 120, 120)),
    ))
}

fn draw_xy<DB: DrawingBackend>(area: &DrawingArea<DB, Shift>, panel: &Panel) -> DrawResult<DB> {
    let Content::XY {
        lines,
        markers,
        horizontal,
        vertical,
        log_x,
        y_range,
    } = &panel.content
    else {
        return Ok(());
    };
    let log_x = *log_x;
    if panel.is_empty() {
        return draw_no_data(area, panel);
    }
    // Data ranges.
    let mut xs: Vec<f64> = Vec::new();
    let mut ys: Vec<f64> = Vec::new();
    for l in lines {
        for &(x, y) in &l.points {
            xs.extend(plot_x(x, log_x));
            ys.push(y);
        }
        for &(lo, hi) in l.band.iter().flatten() {
            ys.push(lo);
            ys.push(hi);
        }
    }
    for m in markers {
        for &(x, y) in &m.points {
            xs.extend(plot_x(x, log_x));
            ys.push(y);
        }
    }
    xs.extend(vertical.iter().filter_map(|r| plot_x(r.value, log_x)));
    ys.extend(horizontal.iter().map(|r| r.value));
    let finite = |v: &Vec<f64>| {
        v.iter()
            .copied()
            .filter(|x| x.is_finite())
            .collect::<Vec<_>>()
    };
    let (xs, ys) = (finite(&xs), finite(&ys));
    let (mut x0, mut x1) = min_max(&xs);
    let (mut y0, mut y1) = match y_range {
        Some(r) => *r,
        None => min_max(&ys),
    };
    if x1 <= x0 {
        x0 -= 0.5;
        x1 += 0.5;
    }
    if y1 <= y0 {
        let d = if y0 == 0.0 { 1.0 } else { y0.abs() * 0.1 };
        y0 -= d;
        y1 += d;
    }
    let x_pad = (x1 - x0) * if log_x { 0.06 } else { 0.02 };
    let (x0, x1) = (x0 - x_pad, x1 + x_pad);
    if y_range.is_none() {
        let pad = (y1 - y0) * 0.05;
        y0 -= pad;
        y1 += pad;
    }
    if ![x0, x1, y0, y1].iter().all(|v| v.is_finite()) {
        return draw_no_data(area, panel);
    }
    // The legend goes in a corner the data leaves free; failing that, in headroom added above
    // the data (its height as a share of the plotting area).
    let labels: Vec<&str> = lines
        .iter()
        .filter_map(|l| l.label.as_deref())
        .chain(markers.iter().filter_map(|m| m.label.as_deref()))
        .chain(horizontal.iter().map(|r| r.label.as_str()))
        .chain(vertical.iter().map(|r| r.label.as_str()))
        .collect();
    let (width_px, height_px) = area.dim_in_pixel();
    let plot_w = (width_px as f64 - 78.0 - 24.0).max(100.0);
    let plot_h = (height_px as f64 - 52.0 - 24.0 - 32.0).max(100.0);
    let longest = labels.iter().map(|l| l.chars().count()).max().unwrap_or(0);
    let legend_w = ((longest as f64 * 8.6 + 70.0) / plot_w).min(1.0);
    let legend_h = ((labels.len() as f64 * 22.0 + 30.0) / plot_h).min(1.0);
    let mut corner = SeriesLabelPosition::UpperLeft;
    if !labels.is_empty() {
        let occupied = occupied_points(panel, log_x, (x0, x1, y0, y1));
        match free_corner(&occupied, legend_w, legend_h) {
            Some(c) => corner = c,
            None => {
                let share = legend_h.min(0.6);
                y1 += (y1 - y0) * share / (1.0 - share);
            }
        }
    }

    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .caption(panel.title.clone(), (FONT, 21).into_font())
        .x_label_area_size(52)
        .y_label_area_size(78)
        .build_cartesian_2d(x_axis(x0, x1, log_x), y0..y1)?;
    let x_formatter = |v: &f64| {
        if log_x {
            short_number(10f64.powf(*v))
        } else {
            short_number(*v)
        }
    };
    chart
        .configure_mesh()
        .x_desc(panel.x_label.clone())
        .y_desc(panel.y_label.clone())
        .axis_desc_style((FONT, 17).into_font())
        .label_style((FONT, 15).into_font())
        .x_labels(7)
        .y_labels(7)
        .x_label_formatter(&x_formatter)
        .y_label_formatter(&|v: &f64| short_number(*v))
        .light_line_style(RGBColor(244, 244, 244))
        .bold_line_style(RGBColor(215, 215, 215))
        .draw()?;

    for l in lines {
        let colour = colour(l.colour);
        let points: Vec<(f64, f64)> = l
            .points
            .iter()
            .filter_map(|&p| plot_point(p, log_x))
            .collect();
        if let Some(band) = &l.band {
            let mut poly: Vec<(f64, f64)> = l
                .points
                .iter()
                .zip(band)
                .filter_map(|(&(x, _), &(_, hi))| plot_point((x, hi), log_x))
                .collect();
            poly.extend(
                l.points
                    .iter()
                    .zip(band)
                    .rev()
                    .filter_map(|(&(x, _), &(lo, _))| plot_point((x, lo), log_x)),
            );
            chart.draw_series(std::iter::once(Polygon::new(
                poly,
                colour.mix(0.2).filled(),
            )))?;
        }
        let style = colour.stroke_width(3);
        let series = if l.dashed {
            chart.draw_series(DashedLineSeries::new(points.clone(), 10, 6, style))?
        } else {
            chart.draw_series(LineSeries::new(points.clone(), style))?
        };
        if let Some(label) = &l.label {
            series.label(label.clone()).legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 22, y)], colour.stroke_width(3))
            });
        }
        if l.markers {
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 4, colour.filled())))?;
        }
    }
    for m in markers {
        let c = m.colour;
        let points: Vec<(f64, f64)> = m
            .points
            .iter()
            .filter_map(|&p| plot_point(p, log_x))
            .collect();
        let series = if m.filled {
            chart.draw_series(points.iter().map(|&p| Circle::new(p, 7, c.filled())))?
        } else {
            chart.draw_series(points.iter().map(|&p| Cross::new(p, 7, c.stroke_width(3))))?
        };
        if let Some(label) = &m.label {
            let series = series.label(label.clone());
            if m.filled {
                series.legend(move |(x, y)| Circle::new((x + 11, y), 6, c.filled()));
            } else {
                series.legend(move |(x, y)| Cross::new((x + 11, y), 6, c.stroke_width(3)));
            }
        }
    }
    for r in horizontal {
        let c = colour(r.colour);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(x0, r.value), (x1, r.value)],
                12,
                8,
                c.stroke_width(2),
            ))?
            .label(r.label.clone())
            .legend(move |(x, y)| PathElement::new(vec![(x, y), (x + 8, y)], c.stroke_width(2)));
    }
    for r in vertical {
        let Some(v) = plot_x(r.value, log_x) else {
            continue;
        };
        let c = colour(r.colour);
        chart
            .draw_series(DashedLineSeries::new(
                vec![(v, y0), (v, y1)],
                12,
                8,
                c.stroke_width(2),
            ))?
            .label(r.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x + 10, y - 8), (x + 10, y + 8)], c.stroke_width(2))
            });
    }
    if !labels.is_empty() {
        chart
            .configure_series_labels()
            .position(corner)
            .margin(10)
            .label_font((FONT, 15).into_font())
            .background_style(WHITE.mix(0.9))
            .border_style(RGBColor(190, 190, 190))
            .draw()?;
    }
    Ok(())
}

/// The x axis with its tick positions: plotters' choice on a linear axis; on a log axis
/// (values are log10 of the data) bold ticks at 1, 2, 5 × 10^k (or more, or fewer, to get
/// three to ten) and light lines at every integer multiple of a power of ten.
fn x_axis(x0: f64, x1: f64, log_x: bool) -> TickedAxis {
    if !log_x {
        let linear = RangedCoordf64::from(x0..x1);
        let (bold, light) = (linear.key_points(7), linear.key_points(30));
        return TickedAxis {
            inner: linear,
            bold,
            light,
        };
    }
    let decades = (x0.floor() as i32)..=(x1.ceil() as i32);
    let at = |mantissas: &[f64]| -> Vec<f64> {
        decades
            .clone()
            .flat_map(|k| mantissas.iter().map(move |m| (m * 10f64.powi(k)).log10()))
            .filter(|t| *t >= x0 && *t <= x1)
            .collect()
    };
    let mut bold = at(&[1.0, 2.0, 5.0]);
    if bold.len() > 10 {
        bold = at(&[1.0]);
    } else if bold.len() < 3 {
        bold = at(&[1.0, 1.5, 2.0, 3.0, 5.0, 7.0]);
    }
    let light = at(&[1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0, 9.0]);
    TickedAxis {
        inner: RangedCoordf64::from(x0..x1),
        bold,
        light,
    }
}

/// A linear f64 axis with given tick positions (bold ones labelled, light ones grid only).
struct TickedAxis {
    inner: RangedCoordf64,
    bold: Vec<f64>,
    light: Vec<f64>,
}

impl Ranged for TickedAxis {
    type FormatOption = DefaultFormatting;
    type ValueType = f64;

    fn map(&self, value: &f64, limit: (i32, i32)) -> i32 {
        self.inner.map(value, limit)
    }

    fn key_points<Hint: KeyPointHint>(&self, hint: Hint) -> Vec<f64> {
        if hint.weight().allow_light_points() {
            self.light.clone()
        } else {
            self.bold.clone()
        }
    }

    fn range(&self) -> std::ops::Range<f64> {
        self.inner.range()
    }
}

/// Where the panel draws, as fractions of the plotting area (0..1 on both axes, y up):
/// line vertices and points between them, band edges, markers, and points along each rule.
fn occupied_points(
    panel: &Panel,
    log_x: bool,
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> Vec<(f64, f64)> {
    let Content::XY {
        lines,
        markers,
        horizontal,
        vertical,
        ..
    } = &panel.content
    else {
        return Vec::new();
    };
    let norm = |(x, y): (f64, f64)| ((x - x0) / (x1 - x0), (y - y0) / (y1 - y0));
    let mut out = Vec::new();
    let mut add_path = |path: Vec<(f64, f64)>| {
        for pair in path.windows(2) {
            let (a, b) = (norm(pair[0]), norm(pair[1]));
            for k in 0..=16 {
                let t = k as f64 / 16.0;
                out.push((a.0 + (b.0 - a.0) * t, a.1 + (b.1 - a.1) * t));
            }
        }
        if let [only] = path.as_slice() {
            out.push(norm(*only));
        }
    };
    for l in lines {
        add_path(
            l.points
                .iter()
                .filter_map(|&p| plot_point(p, log_x))
                .collect(),
        );
        if let Some(band) = &l.band {
            let xs = l.points.iter().map(|p| p.0);
            let edge = |hi: bool| -> Vec<(f64, f64)> {
                xs.clone()
                    .zip(band)
                    .filter_map(|(x, &(lo, h))| plot_point((x, if hi { h } else { lo }), log_x))
                    .collect()
            };
            add_path(edge(true));
            add_path(edge(false));
        }
    }
    for m in markers {
        for &p in &m.points {
            if let Some(p) = plot_point(p, log_x) {
                out.push(norm(p));
            }
        }
    }
    for k in 0..=20 {
        let t = k as f64 / 20.0;
        for r in horizontal {
            out.push((t, norm((x0, r.value)).1));
        }
        for r in vertical.iter().filter_map(|r| plot_x(r.value, log_x)) {
            out.push((norm((r, y0)).0, t));
        }
    }
    out
}

/// The first corner (upper left, upper right, lower right, lower left) where a legend of
/// `w` × `h` (fractions of the plotting area) covers none of `occupied`.
fn free_corner(occupied: &[(f64, f64)], w: f64, h: f64) -> Option<SeriesLabelPosition> {
    let corners = [
        (SeriesLabelPosition::UpperLeft, (0.0, w), (1.0 - h, 1.0)),
        (
            SeriesLabelPosition::UpperRight,
            (1.0 - w, 1.0),
            (1.0 - h, 1.0),
        ),
        (SeriesLabelPosition::LowerRight, (1.0 - w, 1.0), (0.0, h)),
        (SeriesLabelPosition::LowerLeft, (0.0, w), (0.0, h)),
    ];
    corners
        .into_iter()
        .find(|(_, (xa, xb), (ya, yb))| {
            !occupied
                .iter()
                .any(|&(x, y)| x >= *xa && x <= *xb && y >= *ya && y <= *yb)
        })
        .map(|(c, _, _)| c)
}

fn min_max(v: &[f64]) -> (f64, f64) {
    if v.is_empty() {
        return (0.0, 1.0);
    }
    v.iter()
        .fold((f64::MAX, f64::MIN), |(lo, hi), &x| (lo.min(x), hi.max(x)))
}

fn draw_bars<DB: DrawingBackend>(
    area: &DrawingArea<DB, Shift>,
    panel: &Panel,
    categories: &[String],
    values: &[f64],
) -> DrawResult<DB> {
    if values.is_empty() || categories.is_empty() {
        return draw_no_data(area, panel);
    }
    let n = categories.len().min(values.len());
    let top = values[..n]
        .iter()
        .copied()
        .filter(|v| v.is_finite())
        .fold(0.0f64, f64::max);
    let top = if top > 0.0 { top * 1.18 } else { 1.0 };
    let mut chart = ChartBuilder::on(area)
        .margin(12)
        .caption(panel.title.clone(), (FONT, 21).into_font())
        .x_label_area_size(52)
        .y_label_area_size(78)
        .build_cartesian_2d((0..n as i32 - 1).into_segmented(), 0.0..top)?;
    let labels = categories.to_vec();
    chart
        .configure_mesh()
        .disable_x_mesh()
        .x_desc(panel.x_label.clone())
        .y_desc(panel.y_label.clone())
        .axis_desc_style((FONT, 17).into_font())
        .label_style((FONT, 15).into_font())
        .x_labels(n)
        .x_label_formatter(&|v: &SegmentValue<i32>| match v {
            SegmentValue::CenterOf(i) | SegmentValue::Exact(i) => {
                labels.get(*i as usize).cloned().unwrap_or_default()
            }
            SegmentValue::Last => String::new(),
        })
        .y_label_formatter(&|v: &f64| short_number(*v))
        .bold_line_style(RGBColor(215, 215, 215))
        .light_line_style(RGBColor(244, 244, 244))
        .draw()?;
    for (i, &v) in values[..n].iter().enumerate() {
        if !v.is_finite() {
            continue;
        }
        let i = i as i32;
        let c = colour(i as usize);
        let mut bar = Rectangle::new(
            [
                (SegmentValue::Exact(i), 0.0),
                (SegmentValue::Exact(i + 1), v),
            ],
            c.filled(),
        );
        bar.set_margin(0, 0, 30, 30);
        chart.draw_series(std::iter::once(bar))?;
        chart.draw_series(std::iter::once(Text::new(
            short_number(v),
            (SegmentValue::CenterOf(i), v + top * 0.02),
            TextStyle::from((FONT, 16).into_font()).pos(Pos::new(HPos::Center, VPos::Bottom)),
        )))?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn tick_labels_are_short() {
        assert_eq!(short_number(2_000_000.0), "2M");
        assert_eq!(short_number(1_250_000.0), "1.25M");
        assert_eq!(short_number(5000.0), "5k");
        assert_eq!(short_number(-1500.0), "-1.5k");
        assert_eq!(short_number(250.0), "250");
        assert_eq!(short_number(2.5), "2.5");
        assert_eq!(short_number(0.125), "0.125");
    }

    #[test]
    fn log_axis_ticks_at_one_two_five() {
        let axis = x_axis(-1.0, 2.0, true);
        let ticks: Vec<String> = axis
            .bold
            .iter()
            .map(|t| short_number(10f64.powf(*t)))
            .collect();
        assert_eq!(
            ticks,
            ["0.1", "0.2", "0.5", "1", "2", "5", "10", "20", "50", "100"]
        );
        // A narrow range gets more ticks per decade.
        let axis = x_axis(12f64.log10(), 40f64.log10(), true);
        let ticks: Vec<String> = axis
            .bold
            .iter()
            .map(|t| short_number(10f64.powf(*t)))
            .collect();
        assert_eq!(ticks, ["15", "20", "30"]);
    }
}
