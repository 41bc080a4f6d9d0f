//! Scenarios: a track (blocks, lanes), its static obstacles, the spawn pose and the horizon,
//! read from TOML and validated, with errors that name the file, the line, the key and what is
//! wrong.
//!
//! ```toml
//! name = "turns"
//! lanes = 2              # lane 0 leftmost, lanes-1 rightmost
//! lane_width = 3.5       # metres (default 3.5)
//! horizon = 1100         # T_max, steps of 0.1 s (default 1100)
//!
//! [spawn]                # all optional
//! lane = 1               # default: the rightmost lane
//! s = 5.0                # metres from the start of the road (default 5)
//! heading_deg = 0.0      # relative to the road (default 0)
//! speed_kmh = 0.0        # default 0
//!
//! [[block]]
//! type = "straight"      # "straight" | "curve"
//! length = 120.0
//!
//! [[block]]
//! type = "curve"
//! direction = "right"    # "left" | "right"
//! radius = 60.0          # of the road's centre line, metres
//! angle = 90.0           # degrees, in (0, 180]
//!
//! [[obstacle]]
//! kind = "vehicle"       # "vehicle" (broken down, 4.515 × 1.852 m) | "cones" | "barrier"
//! block = 0              # 0-based block index
//! s = 80.0               # metres along that block's centre line
//! lane = 1
//! offset = 0.0           # lateral, metres, positive to the left (default 0)
//! # cones only: count = 3 (across the lane), rows = 2 (along the road, 2 m apart)
//! ```

use std::ops::Range;
use std::path::Path;

use serde::Deserialize;
use toml::Spanned;

use crate::geometry::{BlockSpec, Road, RoadPoint, Vec2};
use crate::obstacles::{ObstacleGrid, Shape};
use crate::vehicle::{CAR_LENGTH, CAR_WIDTH};

/// The built-in scenarios, embedded in the binary.
const BUILTINS: &[(&str, &str)] = &[
    ("turns", include_str!("../../../scenarios/turns.toml")),
    (
        "turns-wide",
        include_str!("../../../scenarios/turns-wide.toml"),
    ),
];

/// Radius of a traffic cone's footprint (m): MetaDrive's cone cylinder.
pub const CONE_RADIUS: f64 = 0.2;
/// Depth of a barrier along the road (m): MetaDrive's barrier box.
pub const BARRIER_DEPTH: f64 = 0.3;
/// Width of a barrier across the road (m): MetaDrive's barrier box.
pub const BARRIER_WIDTH: f64 = 2.0;
/// Longitudinal spacing of rows in a cone group (m).
pub const CONE_ROW_SPACING: f64 = 2.0;

/// What went wrong reading a scenario.
#[derive(Debug, thiserror::Error)]
pub enum ScenarioError {
    #[error("cannot read scenario {path}: {source}")]
    Io {
        path: String,
        source: std::io::Error,
    },
    #[error("{origin}:{line}: {key}: {reason}")]
    Invalid {
        origin: String,
        line: usize,
        key: String,
        reason: String,
    },
    #[error("unknown scenario `{0}`: not a built-in ({1}) and not a .toml file")]
    Unknown(String, String),
}

/// The kinds of static obstacle.
#[derive(Clone, Copy, Debug, PartialEq, Eq, serde::Serialize)]
#[serde(rename_all = "lowercase")]
pub enum ObstacleKind {
    Vehicle,
    Cones,
    Barrier,
}

/// One placed obstacle with its footprint summarised in road coordinates.
#[derive(Clone, Debug, PartialEq)]
pub struct Obstacle {
    pub kind: ObstacleKind,
    /// Road coordinates of its centre.
    pub s: f64,
    pub t: f64,
    pub lane: usize,
    /// Its primitives in [`Scenario::grid`]'s shape list.
    pub shapes: Range<usize>,
    /// Extent of the footprint in road coordinates.
    pub s_min: f64,
    pub s_max: f64,
    pub t_min: f64,
    pub t_max: f64,
}

/// Where and how the car starts an episode.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Spawn {
    pub lane: usize,
    pub s: f64,
    /// Relative to the road's heading (radians).
    pub heading: f64,
    pub speed_kmh: f64,
}

/// A parsed, validated track.
#[derive(Clone, Debug, PartialEq)]
pub struct Scenario {
    name: String,
    pub road: Road,
    pub obstacles: Vec<Obstacle>,
    /// All obstacle primitives, bucketed for near queries.
    pub grid: ObstacleGrid,
    pub spawn: Spawn,
    /// `T_max`: episodes are truncated after this many steps.
    pub horizon: usize,
    /// World-frame bounding box of the road.
    pub bounds: (Vec2, Vec2),
}

/// The largest sizes a scenario may ask for: far above any track worth driving (the built-in
/// ones have a 1 100-step horizon, 9 blocks and 11 obstacles), low enough that a typo cannot
/// exhaust memory when an episode or the obstacle grid is allocated.
pub const MAX_HORIZON: usize = 100_000;
pub const MAX_BLOCKS: usize = 1_000;
pub const MAX_OBSTACLES: usize = 10_000;
/// Largest curve radius (m); a straight's length is at most 10 km as well.
pub const MAX_RADIUS: f64 = 10_000.0;

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawScenario {
    name: Option<Spanned<String>>,
    lanes: Spanned<i64>,
    lane_width: Option<Spanned<f64>>,
    horizon: Option<Spanned<i64>>,
    spawn: Option<RawSpawn>,
    #[serde(default)]
    block: Vec<RawBlock>,
    #[serde(default)]
    obstacle: Vec<RawObstacle>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawSpawn {
    lane: Option<Spanned<i64>>,
    s: Option<Spanned<f64>>,
    heading_deg: Option<Spanned<f64>>,
    speed_kmh: Option<Spanned<f64>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawBlock {
    #[serde(rename = "type")]
    kind: Spanned<String>,
    length: Option<Spanned<f64>>,
    radius: Option<Spanned<f64>>,
    angle: Option<Spanned<f64>>,
    direction: Option<Spanned<String>>,
}

#[derive(Deserialize)]
#[serde(deny_unknown_fields)]
struct RawObstacle {
    kind: Spanned<String>,
    block: Spanned<i64>,
    s: Spanned<f64>,
    lane: Spanned<i64>,
    offset: Option<Spanned<f64>>,
    count: Option<Spanned<i64>>,
    rows: Option<Spanned<i64>>,
}

/// Builds errors pointing into one source text.
struct Source<'a> {
    text: &'a str,
    origin: &'a str,
}

impl Source<'_> {
    fn line_of(&self, offset: usize) -> usize {
        let end = offset.min(self.text.len());
        self.text[..end].bytes().filter(|&b| b == b'\n').count() + 1
    }

    fn err(&self, span: Range<usize>, key: &str, reason: impl Into<String>) -> ScenarioError {
        ScenarioError::Invalid {
            origin: self.origin.to_string(),
            line: self.line_of(span.start),
            key: key.to_string(),
            reason: reason.into(),
        }
    }
}

impl Scenario {
    /// A built-in scenario by name.
    pub fn builtin(name: &str) -> Option<Scenario> {
        BUILTINS.iter().find(|(n, _)| *n == name).map(|(n, text)| {
            Scenario::from_toml_str(text, &format!("<builtin {n}>"))
                .expect("built-in scenarios are valid (tested)")
        })
    }

    /// Names of the built-in scenarios.
    pub fn builtin_names() -> &'static [&'static str] {
        &["turns", "turns-wide"]
    }

    /// Reads a scenario file.
    pub fn from_file(path: &Path) -> Result<Scenario, ScenarioError> {
        let text = std::fs::read_to_string(path).map_err(|source| ScenarioError::Io {
            path: path.display().to_string(),
            source,
        })?;
        Scenario::from_toml_str(&text, &path.display().to_string())
    }

    /// A built-in name (`turns`) or otherwise a path to a `.toml` file.
    pub fn load(name_or_path: &str) -> Result<Scenario, ScenarioError> {
        if let Some(s) = Scenario::builtin(name_or_path) {
            return Ok(s);
        }
        let path = Path::new(name_or_path);
        if path.exists() || name_or_path.ends_with(".toml") {
            return Scenario::from_file(path);
        }
        Err(ScenarioError::Unknown(
            name_or_path.to_string(),
            Scenario::builtin_names().join(", "),
        ))
    }

    pub fn name(&self) -> &str {
        &self.name
    }

    /// Length of the road's centre line (m): the goal is at its end.
    pub fn length_m(&self) -> f64 {
        self.road.length
    }

    /// Parses and validates TOML text; `origin` (a file name) is used in error messages.
    pub fn from_toml_str(text: &str, origin: &str) -> Result<Scenario, ScenarioError> {
        let src = Source { text, origin };
        let raw: RawScenario = toml::from_str(text).map_err(|e| {
            let span = e.span().unwrap_or(0..0);
            let key = match e.message().split('`').nth(1) {
                Some(k) if e.message().contains("field") => k.to_string(),
                _ => "toml".to_string(),
            };
            src.err(span, &key, e.message().trim().to_string())
        })?;

        let lanes = *raw.lanes.get_ref();
        if !(1..=8).contains(&lanes) {
            return Err(src.err(
                raw.lanes.span(),
                "lanes",
                format!("{lanes} lanes; expected 1 to 8"),
            ));
        }
        let lanes = lanes as usize;
        let lane_width = match &raw.lane_width {
            Some(w) if !(*w.get_ref() >= 2.0 && *w.get_ref() <= 10.0) => {
                return Err(src.err(
                    w.span(),
                    "lane_width",
                    format!("{} m; expected 2 to 10", w.get_ref()),
                ))
            }
            Some(w) => *w.get_ref(),
            None => 3.5,
        };
        let half = lanes as f64 * lane_width / 2.0;
        let horizon = match &raw.horizon {
            Some(h) if !(1..=MAX_HORIZON as i64).contains(h.get_ref()) => {
                return Err(src.err(
                    h.span(),
                    "horizon",
                    format!("{} steps; expected 1 to {MAX_HORIZON}", h.get_ref()),
                ))
            }
            Some(h) => *h.get_ref() as usize,
            None => 1100,
        };
        let name = raw
            .name
            .as_ref()
            .map(|n| n.get_ref().clone())
            .unwrap_or_else(|| {
                Path::new(origin)
                    .file_stem()
                    .map(|s| s.to_string_lossy().into_owned())
                    .unwrap_or_else(|| "scenario".into())
            });

        if raw.block.is_empty() {
            return Err(src.err(
                0..0,
                "block",
                "no [[block]] given; a road needs at least one",
            ));
        }
        if raw.block.len() > MAX_BLOCKS {
            return Err(src.err(
                0..0,
                "block",
                format!("{} blocks; at most {MAX_BLOCKS}", raw.block.len()),
            ));
        }
        if raw.obstacle.len() > MAX_OBSTACLES {
            return Err(src.err(
                0..0,
                "obstacle",
                format!("{} obstacles; at most {MAX_OBSTACLES}", raw.obstacle.len()),
            ));
        }
        let mut specs = Vec::with_capacity(raw.block.len());
        for b in &raw.block {
            specs.push(parse_block(&src, b, half)?);
        }
        let road = Road::new(&specs, lanes, lane_width, Vec2::new(0.0, 0.0), 0.0);
        let mut lo = Vec2::new(f64::MAX, f64::MAX);
        let mut hi = Vec2::new(f64::MIN, f64::MIN);
        for b in &road.blocks {
            lo = Vec2::new(lo.x.min(b.bounds.0.x), lo.y.min(b.bounds.0.y));
            hi = Vec2::new(hi.x.max(b.bounds.1.x), hi.y.max(b.bounds.1.y));
        }

        // Obstacles.
        let mut obstacles = Vec::new();
        let mut shapes = Vec::new();
        let mut owner = Vec::new();
        let mut lines = Vec::new();
        for (k, o) in raw.obstacle.iter().enumerate() {
            let first = shapes.len();
            let ob = parse_obstacle(&src, o, &road, &mut shapes)?;
            owner.extend(std::iter::repeat_n(k, shapes.len() - first));
            lines.push(o.kind.span());
            obstacles.push(Obstacle {
                shapes: first..shapes.len(),
                ..ob
            });
        }
        check_passable(&src, &road, &obstacles, &lines)?;
        let grid = ObstacleGrid::new(shapes, owner, lo, hi);

        // Spawn.
        let spawn = parse_spawn(&src, raw.spawn.as_ref(), &road)?;
        let scenario = Scenario {
            name,
            road,
            obstacles,
            grid,
            spawn,
            horizon,
            bounds: (lo, hi),
        };
        let pose = scenario.spawn_pose(0.0, 0.0, 0.0);
        let axis = Vec2::from_angle(pose.2);
        let span = raw
            .spawn
            .as_ref()
            .and_then(|s| s.s.as_ref().map(|v| v.span()))
            .unwrap_or(0..0);
        if scenario
            .grid
            .shapes
            .iter()
            .any(|sh| sh.overlaps_rect(pose.0, axis, CAR_LENGTH / 2.0 + 1.0, CAR_WIDTH / 2.0 + 0.3))
        {
            return Err(src.err(span, "spawn", "the car would start touching an obstacle"));
        }
        Ok(scenario)
    }

    /// World position, road point and heading of the spawn pose moved by `ds` along the road,
    /// `dt` sideways and turned by `dheading`.
    pub fn spawn_pose(&self, ds: f64, dt: f64, dheading: f64) -> (Vec2, RoadPoint, f64) {
        let s = (self.spawn.s + ds)
            .min(self.road.length - CAR_LENGTH)
            .max(CAR_LENGTH / 2.0);
        let t = self.road.lane_centre(self.spawn.lane) + dt;
        let p = self.road.point(s, t);
        let rp = self.road.project(p);
        (p, rp, self.road.heading(s) + self.spawn.heading + dheading)
    }
}

fn parse_block(src: &Source, b: &RawBlock, half: f64) -> Result<BlockSpec, ScenarioError> {
    let need =
        |v: &Option<Spanned<f64>>, key: &str| -> Result<(f64, Range<usize>), ScenarioError> {
            match v {
                Some(v) => Ok((*v.get_ref(), v.span())),
                None => Err(src.err(
                    b.kind.span(),
                    key,
                    format!("a {} block needs `{key}`", b.kind.get_ref()),
                )),
            }
        };
    match b.kind.get_ref().as_str() {
        "straight" => {
            let (length, span) = need(&b.length, "length")?;
            if !(length > 0.0 && length <= 10_000.0) {
                return Err(src.err(
                    span,
                    "length",
                    format!("{length} m; expected a positive length up to 10 km"),
                ));
            }
            for (extra, key) in [(&b.radius, "radius"), (&b.angle, "angle")] {
                if let Some(v) = extra {
                    return Err(src.err(v.span(), key, "a straight block has no radius or angle"));
                }
            }
            Ok(BlockSpec::Straight { length })
        }
        "curve" => {
            let (radius, rspan) = need(&b.radius, "radius")?;
            if !(radius > 0.0 && radius <= MAX_RADIUS) {
                return Err(src.err(
                    rspan,
                    "radius",
                    format!("{radius} m; expected a positive radius up to {MAX_RADIUS} m"),
                ));
            }
            if radius < half + 2.0 {
                return Err(src.err(rspan, "radius", format!(
                    "{radius} m is too tight for a road {:.1} m wide; the inner edge needs a radius of at least 2 m (radius ≥ {:.1})",
                    2.0 * half, half + 2.0
                )));
            }
            let (angle, aspan) = need(&b.angle, "angle")?;
            if !(angle > 0.0 && angle <= 180.0) {
                return Err(src.err(
                    aspan,
                    "angle",
                    format!("{angle}°; expected (0, 180] degrees"),
                ));
            }
            let turn = match &b.direction {
                Some(d) => match d.get_ref().as_str() {
                    "left" => 1.0,
                    "right" => -1.0,
                    other => {
                        return Err(src.err(
                            d.span(),
                            "direction",
                            format!("`{other}`; expected \"left\" or \"right\""),
                        ))
                    }
                },
                None => {
                    return Err(src.err(
                        b.kind.span(),
                        "direction",
                        "a curve needs `direction` (\"left\" or \"right\")",
                    ))
                }
            };
            if let Some(v) = &b.length {
                return Err(src.err(
                    v.span(),
                    "length",
                    "a curve's length follows from radius × angle; remove `length`",
                ));
            }
            Ok(BlockSpec::Curve {
                radius,
                angle: angle.to_radians(),
                turn,
            })
        }
        other => Err(src.err(
            b.kind.span(),
            "type",
            format!("unknown block type `{other}`; expected \"straight\" or \"curve\""),
        )),
    }
}

fn parse_obstacle(
    src: &Source,
    o: &RawObstacle,
    road: &Road,
    shapes: &mut Vec<Shape>,
) -> Result<Obstacle, ScenarioError> {
    let kind = match o.kind.get_ref().as_str() {
        "vehicle" => ObstacleKind::Vehicle,
        "cones" => ObstacleKind::Cones,
        "barrier" => ObstacleKind::Barrier,
        other => {
            return Err(src.err(
                o.kind.span(),
                "kind",
                format!(
                "unknown obstacle kind `{other}`; expected \"vehicle\", \"cones\" or \"barrier\""
            ),
            ))
        }
    };
    let bi = *o.block.get_ref();
    if bi < 0 || bi as usize >= road.blocks.len() {
        return Err(src.err(
            o.block.span(),
            "block",
            format!(
                "block {bi} does not exist; blocks are numbered 0 to {}",
                road.blocks.len() - 1
            ),
        ));
    }
    let block = &road.blocks[bi as usize];
    let u = *o.s.get_ref();
    if !(0.0..=block.length).contains(&u) {
        return Err(src.err(
            o.s.span(),
            "s",
            format!(
                "{u} m is outside block {bi}, which is {:.1} m long",
                block.length
            ),
        ));
    }
    let lane = *o.lane.get_ref();
    if lane < 0 || lane as usize >= road.lanes {
        return Err(src.err(
            o.lane.span(),
            "lane",
            format!(
                "lane {lane} does not exist; lanes are 0 (leftmost) to {}",
                road.lanes - 1
            ),
        ));
    }
    let lane = lane as usize;
    let offset = o.offset.as_ref().map(|v| *v.get_ref()).unwrap_or(0.0);
    if let Some(v) = o.offset.as_ref().filter(|v| !v.get_ref().is_finite()) {
        return Err(src.err(
            v.span(),
            "offset",
            format!("{} m; expected a finite lateral offset", v.get_ref()),
        ));
    }
    let s = block.s_start + u;
    let t = road.lane_centre(lane) + offset;
    let heading = road.heading(s);
    let axis = Vec2::from_angle(heading);
    let w = road.lane_width;
    if kind != ObstacleKind::Cones {
        for (v, key) in [(&o.count, "count"), (&o.rows, "rows")] {
            if let Some(v) = v {
                return Err(src.err(v.span(), key, "only cone groups take `count` and `rows`"));
            }
        }
    }
    let first = shapes.len();
    match kind {
        ObstacleKind::Vehicle => shapes.push(Shape::Rect {
            centre: road.point(s, t),
            axis,
            half_length: CAR_LENGTH / 2.0,
            half_width: CAR_WIDTH / 2.0,
        }),
        ObstacleKind::Barrier => shapes.push(Shape::Rect {
            centre: road.point(s, t),
            axis,
            half_length: BARRIER_DEPTH / 2.0,
            half_width: BARRIER_WIDTH / 2.0,
        }),
        ObstacleKind::Cones => {
            let count = o
                .count
                .as_ref()
                .map(|v| (*v.get_ref(), v.span()))
                .unwrap_or((3, 0..0));
            let rows = o
                .rows
                .as_ref()
                .map(|v| (*v.get_ref(), v.span()))
                .unwrap_or((2, 0..0));
            if !(1..=8).contains(&count.0) {
                return Err(src.err(
                    count.1,
                    "count",
                    format!("{} cones across; expected 1 to 8", count.0),
                ));
            }
            if !(1..=20).contains(&rows.0) {
                return Err(src.err(rows.1, "rows", format!("{} rows; expected 1 to 20", rows.0)));
            }
            // `count` cones spread over 60 % of the lane width, `rows` rows 2 m apart.
            let span = 0.6 * w;
            for r in 0..rows.0 {
                let sr = s + (r as f64 - (rows.0 - 1) as f64 / 2.0) * CONE_ROW_SPACING;
                for c in 0..count.0 {
                    let tc = if count.0 == 1 {
                        t
                    } else {
                        t - span / 2.0 + span * c as f64 / (count.0 - 1) as f64
                    };
                    shapes.push(Shape::Circle {
                        centre: road.point(sr, tc),
                        radius: CONE_RADIUS,
                    });
                }
            }
        }
    }
    // Footprint in road coordinates, from the primitives' extreme points.
    let (mut s_min, mut s_max, mut t_min, mut t_max) = (f64::MAX, f64::MIN, f64::MAX, f64::MIN);
    for sh in &shapes[first..] {
        let pts: Vec<(Vec2, f64)> = match sh.corners() {
            Some(c) => c.iter().map(|&p| (p, 0.0)).collect(),
            None => vec![(sh.centre(), sh.bounding_radius())],
        };
        for (p, r) in pts {
            let rp = road.project_from(p, bi as usize);
            s_min = s_min.min(rp.s - r);
            s_max = s_max.max(rp.s + r);
            t_min = t_min.min(rp.t - r);
            t_max = t_max.max(rp.t + r);
        }
    }
    let half = road.half_width();
    if t_min < -half || t_max > half || s_min < 0.0 || s_max > road.length {
        let span = o.offset.as_ref().map(|v| v.span()).unwrap_or(o.lane.span());
        return Err(src.err(span, "offset", format!(
            "the {} reaches {:.2} to {:.2} m from the centre line, off the road (which spans ±{half:.2} m)",
            o.kind.get_ref(), t_min, t_max
        )));
    }
    Ok(Obstacle {
        kind,
        s,
        t,
        lane,
        shapes: 0..0,
        s_min,
        s_max,
        t_min,
        t_max,
    })
}

/// Rejects obstacles that, together with their neighbours within a car length, leave no gap
/// wide enough for the car anywhere across the road.
fn check_passable(
    src: &Source,
    road: &Road,
    obs: &[Obstacle],
    spans: &[Range<usize>],
) -> Result<(), ScenarioError> {
    let need = CAR_WIDTH + 0.6;
    let half = road.half_width();
    for (i, o) in obs.iter().enumerate() {
        let mut intervals: Vec<(f64, f64)> = obs
            .iter()
            .filter(|p| p.s_min < o.s_max + CAR_LENGTH && p.s_max > o.s_min - CAR_LENGTH)
            .map(|p| (p.t_min, p.t_max))
            .collect();
        intervals.sort_by(|a, b| a.0.total_cmp(&b.0));
        let mut edge = -half;
        let mut widest = 0.0f64;
        for (lo, hi) in intervals {
            widest = widest.max(lo - edge);
            edge = edge.max(hi);
        }
        widest = widest.max(half - edge);
        if widest < need {
            return Err(src.err(spans[i].clone(), "obstacle", format!(
                "this obstacle and its neighbours block every lane near s = {:.1} m: the widest gap is {widest:.2} m, the car needs {need:.2} m",
                o.s
            )));
        }
    }
    Ok(())
}

fn parse_spawn(src: &Source, raw: Option<&RawSpawn>, road: &Road) -> Result<Spawn, ScenarioError> {
    let mut spawn = Spawn {
        lane: road.lanes - 1,
        s: 5.0,
        heading: 0.0,
        speed_kmh: 0.0,
    };
    let Some(raw) = raw else {
        return fits(src, road, spawn, 0..0);
    };
    if let Some(l) = &raw.lane {
        let v = *l.get_ref();
        if v < 0 || v as usize >= road.lanes {
            return Err(src.err(
                l.span(),
                "spawn.lane",
                format!("lane {v} does not exist; lanes are 0 to {}", road.lanes - 1),
            ));
        }
        spawn.lane = v as usize;
    }
    if let Some(s) = &raw.s {
        let v = *s.get_ref();
        if !(v >= CAR_LENGTH / 2.0 && v < road.length - CAR_LENGTH) {
            return Err(src.err(
                s.span(),
                "spawn.s",
                format!(
                    "{v} m; expected {:.2} to {:.1} m (on the road, before the goal)",
                    CAR_LENGTH / 2.0,
                    road.length - CAR_LENGTH
                ),
            ));
        }
        spawn.s = v;
    }
    if let Some(h) = &raw.heading_deg {
        let v = *h.get_ref();
        if v.is_nan() || v.abs() > 45.0 {
            return Err(src.err(
                h.span(),
                "spawn.heading_deg",
                format!("{v}°; expected within ±45°"),
            ));
        }
        spawn.heading = v.to_radians();
    }
    if let Some(v) = &raw.speed_kmh {
        let x = *v.get_ref();
        if !(0.0..=80.0).contains(&x) {
            return Err(src.err(
                v.span(),
                "spawn.speed_kmh",
                format!("{x} km/h; expected 0 to 80"),
            ));
        }
        spawn.speed_kmh = x;
    }
    let span = raw.s.as_ref().map(|v| v.span()).unwrap_or(0..0);
    fits(src, road, spawn, span)
}

/// Checks that the road is long enough for the car to start at `spawn`.
fn fits(
    src: &Source,
    road: &Road,
    spawn: Spawn,
    span: Range<usize>,
) -> Result<Spawn, ScenarioError> {
    let need = spawn.s + CAR_LENGTH + 1.0;
    if road.length < need {
        return Err(src.err(
            span,
            "block",
            format!(
                "the road is {:.1} m long; starting at s = {} m needs at least {need:.1} m",
                road.length, spawn.s
            ),
        ));
    }
    Ok(spawn)
}
