//! Top-down pictures of a scenario with trajectories, and the trajectory file format.
//!
//! [`render`] draws the road surface, the outer edges (solid), the lane separators (dashed),
//! the obstacles' exact footprints, the start (green) and goal (chequered line) markers and any
//! number of trajectories in distinct colours with a legend; a crash or out-of-road end is
//! marked with a cross, an arrival with a dot. The format follows the file extension: `.svg`
//! or `.png`. Text uses the DejaVu Sans font embedded in the crate, so no system fonts are
//! needed.
//!
//! # Trajectory files (JSON lines)
//!
//! One JSON object per env step, in step order, with the env's step-info fields
//! (`se_env::EnvSpec::step_info`: `x`, `y`, `heading`, `speed_kmh`, the reward terms, the flags
//! `crashed`, `out_of_road`, `goal` as 0/1, `lane`, …) plus `"episode"` (an integer numbering
//! the episodes of the file) and optionally `"label"` (a string naming the policy). Non-finite
//! numbers are written as `null`. For example:
//!
//! ```json
//! {"episode":0,"label":"scripted","x":5.12,"y":-1.75,"speed_kmh":1.0,"crashed":0,"out_of_road":0,"goal":0}
//! ```
//!
//! [`write_step_jsonl`] writes one such line (what `eval --trajectories FILE` calls per step);
//! [`write_trajectory_jsonl`] writes whole [`Trajectory`]s; [`read_trajectory_jsonl`] reads a
//! file back into one [`Trajectory`] per (label, episode), labelled `"<label> ep <n>"` (or the
//! file's stem when lines carry no label; episode 0 of a one-episode file keeps the bare label).

use std::io::{BufRead, Write};
use std::path::Path;
use std::sync::Once;

use plotters::coord::Shift;
use plotters::prelude::*;
use serde::{Deserialize, Serialize};

use crate::geometry::Vec2;
use crate::obstacles::Shape;
use crate::scenario::{ObstacleKind, Scenario};

/// One recorded step of a trajectory.
#[derive(Clone, Copy, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct TrajectoryPoint {
    pub x: f64,
    pub y: f64,
    #[serde(default)]
    pub speed_kmh: f64,
    #[serde(default)]
    pub crashed: bool,
    #[serde(default)]
    pub out_of_road: bool,
    #[serde(default)]
    pub goal: bool,
}

/// A labelled sequence of points (one episode).
#[derive(Clone, Debug, Default, PartialEq, Serialize, Deserialize)]
pub struct Trajectory {
    pub label: String,
    pub points: Vec<TrajectoryPoint>,
}

/// What can go wrong rendering or reading trajectories.
#[derive(Debug, thiserror::Error)]
pub enum RenderError {
    #[error("{path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{path}: unsupported picture format `{ext}`; use .svg or .png")]
    Format { path: String, ext: String },
    #[error("{path}:{line}: {reason}")]
    Trajectory {
        path: String,
        line: usize,
        reason: String,
    },
    #[error("{path}: drawing failed: {reason}")]
    Draw { path: String, reason: String },
}

/// The font family name text is drawn with (the embedded DejaVu Sans, once
/// [`register_font`] ran); the report's charts use it too.
pub const FONT: &str = "sans-serif";
static FONT_BYTES: &[u8] = include_bytes!("../assets/DejaVuSans.ttf");

/// Registers the embedded font under [`FONT`] (once per process).
pub fn register_font() {
    static ONCE: Once = Once::new();
    ONCE.call_once(|| {
        // The embedded font is valid; a failure would only mean text is not drawn.
        let _ = plotters::style::register_font(FONT, FontStyle::Normal, FONT_BYTES);
    });
}

/// Distinct colours for trajectories and chart series (Tableau 10).
pub const PALETTE: [RGBColor; 10] = [
    RGBColor(31, 119, 180),
    RGBColor(255, 127, 14),
    RGBColor(44, 160, 44),
    RGBColor(214, 39, 40),
    RGBColor(148, 103, 189),
    RGBColor(140, 86, 75),
    RGBColor(227, 119, 194),
    RGBColor(127, 127, 127),
    RGBColor(188, 189, 34),
    RGBColor(23, 190, 207),
];

/// Draws `scenario` with `trajectories` to `path` (`.svg` or `.png`).
pub fn render(
    scenario: &Scenario,
    trajectories: &[Trajectory],
    path: &Path,
) -> Result<(), RenderError> {
    register_font();
    let ext = path
        .extension()
        .map(|e| e.to_string_lossy().to_lowercase())
        .unwrap_or_default();
    let shown = path.display().to_string();
    let (lo, hi) = scenario.bounds;
    let pad = 12.0;
    let (x0, x1, y0, y1) = (lo.x - pad, hi.x + pad, lo.y - pad, hi.y + pad);
    // Equal scale on both axes: fix the width, derive the height.
    let width = 1600u32;
    let height = ((width as f64) * (y1 - y0) / (x1 - x0)).clamp(300.0, 2400.0) as u32 + 40;
    let draw_err = |e: String| RenderError::Draw {
        path: shown.clone(),
        reason: e,
    };
    if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
        std::fs::create_dir_all(dir).map_err(|source| RenderError::Io {
            path: dir.display().to_string(),
            source,
        })?;
    }
    match ext.as_str() {
        "svg" => {
            let root = SVGBackend::new(path, (width, height)).into_drawing_area();
            draw(&root, scenario, trajectories, (x0, x1, y0, y1))
                .map_err(|e| draw_err(e.to_string()))?;
            root.present().map_err(|e| draw_err(e.to_string()))
        }
        "png" => {
            let root = BitMapBackend::new(path, (width, height)).into_drawing_area();
            draw(&root, scenario, trajectories, (x0, x1, y0, y1))
                .map_err(|e| draw_err(e.to_string()))?;
            root.present().map_err(|e| draw_err(e.to_string()))
        }
        _ => Err(RenderError::Format { path: shown, ext }),
    }
}

/// Points along road line `t` from `s0` to `s1`, about every metre.
fn road_line(scenario: &Scenario, t: f64, s0: f64, s1: f64) -> Vec<(f64, f64)> {
    let n = (((s1 - s0).abs() / 2.0).ceil() as usize).max(1);
    (0..=n)
        .map(|i| {
            let p = scenario.road.point(s0 + (s1 - s0) * i as f64 / n as f64, t);
            (p.x, p.y)
        })
        .collect()
}

fn shape_outline(shape: &Shape) -> Vec<(f64, f64)> {
    match *shape {
        Shape::Circle { centre, radius } => (0..16)
            .map(|i| {
                let p =
                    centre + Vec2::from_angle(i as f64 * std::f64::consts::PI / 8.0).scale(radius);
                (p.x, p.y)
            })
            .collect(),
        Shape::Rect { .. } => shape
            .corners()
            .unwrap_or_default()
            .iter()
            .map(|p| (p.x, p.y))
            .collect(),
    }
}

type DrawResult<DB> = Result<(), DrawingAreaErrorKind<<DB as DrawingBackend>::ErrorType>>;

fn draw<DB: DrawingBackend>(
    root: &DrawingArea<DB, Shift>,
    scenario: &Scenario,
    trajectories: &[Trajectory],
    (x0, x1, y0, y1): (f64, f64, f64, f64),
) -> DrawResult<DB> {
    root.fill(&RGBColor(236, 240, 232))?;
    let caption = format!(
        "{} — {} lanes, {:.0} m, {} obstacles",
        scenario.name(),
        scenario.road.lanes,
        scenario.length_m(),
        scenario.obstacles.len()
    );
    let mut chart = ChartBuilder::on(root)
        .margin(8)
        .caption(caption, (FONT, 24).into_font())
        .build_cartesian_2d(x0..x1, y0..y1)?;
    let road = &scenario.road;
    let half = road.half_width();
    let len = road.length;
    let metres_per_px = (x1 - x0) / root.dim_in_pixel().0 as f64;

    // Road surface, one polygon per block.
    for b in &road.blocks {
        let mut poly = road_line(scenario, half, b.s_start, b.s_start + b.length);
        poly.extend(road_line(scenario, -half, b.s_start + b.length, b.s_start));
        chart.draw_series(std::iter::once(Polygon::new(
            poly,
            RGBColor(96, 96, 100).filled(),
        )))?;
    }
    // Outer edges.
    for t in [half, -half] {
        chart.draw_series(std::iter::once(PathElement::new(
            road_line(scenario, t, 0.0, len),
            WHITE.stroke_width(2),
        )))?;
    }
    // Dashed lane separators: 3 m painted, 3 m gap.
    for k in 1..road.lanes {
        let t = half - k as f64 * road.lane_width;
        let mut s = 0.0;
        while s < len {
            let e = (s + 3.0).min(len);
            chart.draw_series(std::iter::once(PathElement::new(
                road_line(scenario, t, s, e),
                RGBColor(250, 250, 250).stroke_width(2),
            )))?;
            s += 6.0;
        }
    }
    // Goal: a chequered band across the road at the end.
    let cells = (2.0 * half / 1.0).ceil() as usize;
    for i in 0..cells {
        for j in 0..2 {
            let (t0, t1) = (-half + i as f64, (-half + i as f64 + 1.0).min(half));
            let (s0, s1) = (len - 2.0 + j as f64, len - 1.0 + j as f64);
            let colour = if (i + j) % 2 == 0 { BLACK } else { WHITE };
            let poly: Vec<(f64, f64)> = [(s0, t0), (s1, t0), (s1, t1), (s0, t1)]
                .iter()
                .map(|&(s, t)| {
                    let p = road.point(s, t);
                    (p.x, p.y)
                })
                .collect();
            chart.draw_series(std::iter::once(Polygon::new(poly, colour.filled())))?;
        }
    }
    // Obstacles.
    for o in &scenario.obstacles {
        let colour = match o.kind {
            ObstacleKind::Vehicle => RGBColor(200, 30, 30),
            ObstacleKind::Cones => RGBColor(255, 140, 0),
            ObstacleKind::Barrier => RGBColor(250, 210, 0),
        };
        // A translucent halo makes small obstacles visible at track scale; the footprint is exact.
        let centre = road.point(o.s, o.t);
        chart.draw_series(std::iter::once(Circle::new(
            (centre.x, centre.y),
            11,
            colour.mix(0.35).filled(),
        )))?;
        for shape in &scenario.grid.shapes[o.shapes.clone()] {
            chart.draw_series(std::iter::once(Polygon::new(
                shape_outline(shape),
                colour.filled(),
            )))?;
        }
        let name = match o.kind {
            ObstacleKind::Vehicle => "broken-down car",
            ObstacleKind::Cones => "cones",
            ObstacleKind::Barrier => "barrier",
        };
        // Beside the road on the right; text runs eastwards from its anchor, so where the
        // right-hand side faces west, move the anchor back by the text's width.
        let mut p = road.point(o.s, -half - 3.0);
        if (p - centre).x < 0.0 && (p - centre).x.abs() > (p - centre).y.abs() {
            p.x -= name.len() as f64 * 8.5 * metres_per_px;
        }
        chart.draw_series(std::iter::once(Text::new(
            name,
            (p.x, p.y),
            (FONT, 16).into_font(),
        )))?;
    }
    // Start and goal labels.
    let (start, _, heading) = scenario.spawn_pose(0.0, 0.0, 0.0);
    let car = crate::obstacles::rect_corners(
        start,
        Vec2::from_angle(heading),
        crate::vehicle::CAR_LENGTH / 2.0,
        crate::vehicle::CAR_WIDTH / 2.0,
    );
    chart.draw_series(std::iter::once(Polygon::new(
        car.iter().map(|p| (p.x, p.y)).collect::<Vec<_>>(),
        RGBColor(0, 170, 70).filled(),
    )))?;
    let label_at = |s: f64| {
        let p = road.point(s, half + 4.0);
        (p.x, p.y)
    };
    let font = (FONT, 18).into_font();
    chart.draw_series(std::iter::once(Text::new(
        "start",
        label_at(scenario.spawn.s),
        font.clone(),
    )))?;
    chart.draw_series(std::iter::once(Text::new(
        "goal",
        label_at(len - 2.0),
        font.clone(),
    )))?;

    // Trajectories.
    for (k, tr) in trajectories.iter().enumerate() {
        let colour = PALETTE[k % PALETTE.len()];
        let pts: Vec<(f64, f64)> = tr.points.iter().map(|p| (p.x, p.y)).collect();
        chart
            .draw_series(std::iter::once(PathElement::new(
                pts,
                colour.stroke_width(2),
            )))?
            .label(tr.label.clone())
            .legend(move |(x, y)| {
                PathElement::new(vec![(x, y), (x + 24, y)], colour.stroke_width(4))
            });
        if let Some(last) = tr.points.last() {
            if last.crashed || last.out_of_road {
                chart.draw_series(std::iter::once(Cross::new(
                    (last.x, last.y),
                    9,
                    colour.stroke_width(4),
                )))?;
            } else if last.goal {
                chart.draw_series(std::iter::once(Circle::new(
                    (last.x, last.y),
                    6,
                    colour.filled(),
                )))?;
            }
        }
    }
    if !trajectories.is_empty() {
        chart
            .configure_series_labels()
            .label_font((FONT, 18).into_font())
            .background_style(WHITE.mix(0.85))
            .border_style(BLACK)
            .position(SeriesLabelPosition::UpperRight)
            .draw()?;
    }
    Ok(())
}

/// Writes one step as a JSON line: `episode`, optional `label`, then `names[i]: values[i]`.
pub fn write_step_jsonl<W: Write>(
    out: &mut W,
    episode: usize,
    label: Option<&str>,
    names: &[String],
    values: &[f64],
) -> std::io::Result<()> {
    let mut obj = serde_json::Map::new();
    obj.insert("episode".into(), episode.into());
    if let Some(l) = label {
        obj.insert("label".into(), l.into());
    }
    for (n, &v) in names.iter().zip(values) {
        let value = serde_json::Number::from_f64(v)
            .map(serde_json::Value::Number)
            .unwrap_or(serde_json::Value::Null);
        obj.insert(n.clone(), value);
    }
    serde_json::to_writer(&mut *out, &serde_json::Value::Object(obj))?;
    out.write_all(b"\n")
}

/// Writes whole trajectories (each as its own episode, with its label) to `path`.
pub fn write_trajectory_jsonl(path: &Path, trajectories: &[Trajectory]) -> Result<(), RenderError> {
    let io = |source| RenderError::Io {
        path: path.display().to_string(),
        source,
    };
    let mut out = std::io::BufWriter::new(std::fs::File::create(path).map_err(io)?);
    let names: Vec<String> = ["x", "y", "speed_kmh", "crashed", "out_of_road", "goal"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let flag = |b: bool| if b { 1.0 } else { 0.0 };
    for (e, tr) in trajectories.iter().enumerate() {
        for p in &tr.points {
            let values = [
                p.x,
                p.y,
                p.speed_kmh,
                flag(p.crashed),
                flag(p.out_of_road),
                flag(p.goal),
            ];
            write_step_jsonl(&mut out, e, Some(&tr.label), &names, &values).map_err(io)?;
        }
    }
    out.flush().map_err(io)
}

/// Reads a JSON-lines trajectory file into one trajectory per (label, episode), in order of
/// first appearance.
pub fn read_trajectory_jsonl(path: &Path) -> Result<Vec<Trajectory>, RenderError> {
    let shown = path.display().to_string();
    let file = std::fs::File::open(path).map_err(|source| RenderError::Io {
        path: shown.clone(),
        source,
    })?;
    let stem = path
        .file_stem()
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "trajectory".into());
    let mut keys: Vec<(String, i64)> = Vec::new();
    let mut groups: Vec<Vec<TrajectoryPoint>> = Vec::new();
    for (i, line) in std::io::BufReader::new(file).lines().enumerate() {
        let line = line.map_err(|source| RenderError::Io {
            path: shown.clone(),
            source,
        })?;
        if line.trim().is_empty() {
            continue;
        }
        let bad = |reason: String| RenderError::Trajectory {
            path: shown.clone(),
            line: i + 1,
            reason,
        };
        let v: serde_json::Value =
            serde_json::from_str(&line).map_err(|e| bad(format!("not JSON: {e}")))?;
        let obj = v
            .as_object()
            .ok_or_else(|| bad("expected a JSON object per line".into()))?;
        let num = |k: &str| -> Option<f64> {
            match obj.get(k)? {
                serde_json::Value::Number(n) => n.as_f64(),
                serde_json::Value::Bool(b) => Some(if *b { 1.0 } else { 0.0 }),
                _ => None,
            }
        };
        let (x, y) = match (num("x"), num("y")) {
            (Some(x), Some(y)) => (x, y),
            _ => return Err(bad("each line needs numeric `x` and `y`".into())),
        };
        let flag = |k: &str| num(k).map(|v| v != 0.0).unwrap_or(false);
        let point = TrajectoryPoint {
            x,
            y,
            speed_kmh: num("speed_kmh").unwrap_or(0.0),
            crashed: flag("crashed"),
            out_of_road: flag("out_of_road"),
            goal: flag("goal"),
        };
        let label = obj
            .get("label")
            .and_then(|l| l.as_str())
            .map(str::to_string)
            .unwrap_or_else(|| stem.clone());
        let key = (label, num("episode").unwrap_or(0.0) as i64);
        match keys.iter().position(|k| *k == key) {
            Some(g) => groups[g].push(point),
            None => {
                keys.push(key);
                groups.push(vec![point]);
            }
        }
    }
    let single: Vec<bool> = keys
        .iter()
        .map(|(l, _)| keys.iter().filter(|(m, _)| m == l).count() == 1)
        .collect();
    Ok(keys
        .into_iter()
        .zip(groups)
        .zip(single)
        .map(|(((label, ep), points), alone)| Trajectory {
            label: if alone {
                label
            } else {
                format!("{label} ep {ep}")
            },
            points,
        })
        .collect())
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn trajectories_round_trip_through_jsonl() {
        let dir = std::env::temp_dir().join(format!("se-drive-render-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let path = dir.join("t.jsonl");
        let a = Trajectory {
            label: "a".into(),
            points: vec![
                TrajectoryPoint {
                    x: 1.0,
                    y: 2.0,
                    speed_kmh: 3.0,
                    ..Default::default()
                },
                TrajectoryPoint {
                    x: 1.5,
                    y: 2.5,
                    speed_kmh: 4.0,
                    crashed: true,
                    ..Default::default()
                },
            ],
        };
        let b = Trajectory {
            label: "b".into(),
            points: vec![TrajectoryPoint {
                x: -1.0,
                y: 0.0,
                goal: true,
                ..Default::default()
            }],
        };
        write_trajectory_jsonl(&path, &[a.clone(), b.clone()]).unwrap();
        let back = read_trajectory_jsonl(&path).unwrap();
        assert_eq!(back, vec![a, b]);
        std::fs::write(&path, "{\"x\": 1}\n").unwrap();
        let err = read_trajectory_jsonl(&path).unwrap_err().to_string();
        assert!(err.contains(":1:") && err.contains("`y`"), "{err}");
        std::fs::remove_dir_all(&dir).ok();
    }
}
