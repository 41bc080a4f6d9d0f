//! Parity with MetaDrive 0.4.3: the same action sequence replayed in the native simulator and
//! in MetaDrive, and how far the two drift apart.
//!
//! MetaDrive runs in a Python subprocess (`python -m safe_embed.md_replay`, from the
//! repository's `python/` folder) that builds the paper's MetaDrive env of the same scenario,
//! replays the actions open loop and answers with the state after the reset and after each
//! action ([`Frame`]), and on request a description of its map ([`MdMap`]). [`compare`] lines
//! the two traces up step by step and reports, per observation group and per window of steps,
//! the mean and largest absolute difference, and at the end of each window the divergence of
//! position, heading and speed ([`Comparison`], printed as a table).
//!
//! Frames: MetaDrive places the rightmost lane's centre line on `y = 0`, the native simulator
//! the carriageway's centre line, so MetaDrive's `y` is the native `y` plus
//! [`metadrive_y_offset`]; `x` and headings agree.
//!
//! Action sequences: [`scripted_actions`] (the native scripted driver, closed loop on the
//! native simulator), [`noisy_scripted_actions`] (the same with Gaussian steering noise, a
//! noisy policy's steering), [`random_actions`] (uniform in `[−1, 1]²`) and [`trajectory_actions`]
//! (the `steer`/`throttle` step info of a trajectory file, e.g. a trained policy's from
//! `safe-embed eval RUN --trajectories FILE`).

use std::fmt;
use std::io::Write;
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::Arc;

use rand::{Rng, SeedableRng};
use rand_chacha::ChaCha8Rng;
use serde::Deserialize;

use se_env::Env;

use crate::env::{DriveConfig, DriveEnv};
use crate::scenario::Scenario;
use crate::scripted::ScriptedDriver;
use crate::sensors::{self, OBS_DIM};

/// The observation groups compared, with their index ranges.
pub const GROUPS: [(&str, std::ops::Range<usize>); 4] = [
    ("side detector", sensors::SIDE),
    ("ego state", sensors::EGO),
    ("navigation", sensors::NAVIGATION),
    ("lidar", sensors::LIDAR),
];

/// Names of the ego-state values, in order (reported one by one under the ego group).
pub const EGO_NAMES: [&str; 7] = [
    "heading diff",
    "speed",
    "steering",
    "last steer",
    "last throttle",
    "yaw rate",
    "lateral",
];

/// The state of one simulator after a reset or a step.
#[derive(Clone, Debug, Default, PartialEq, Deserialize)]
pub struct Frame {
    pub obs: Vec<f32>,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub speed_kmh: f64,
    pub crashed: bool,
    pub out_of_road: bool,
    pub arrived: bool,
}

/// One lane of a MetaDrive road, as `md_replay` describes it.
#[derive(Clone, Debug, Deserialize)]
pub struct MdLane {
    pub kind: String,
    pub length: f64,
    pub width: f64,
    pub start: [f64; 2],
    pub end: [f64; 2],
    pub radius: Option<f64>,
    pub direction: Option<i32>,
    pub centre_line: Vec<[f64; 2]>,
    pub left_edge: Vec<[f64; 2]>,
    pub right_edge: Vec<[f64; 2]>,
}

/// One MetaDrive road of the route (lanes from the leftmost).
#[derive(Clone, Debug, Deserialize)]
pub struct MdRoad {
    pub from: String,
    pub to: String,
    pub lanes: Vec<MdLane>,
}

/// A pose in MetaDrive's frame.
#[derive(Clone, Copy, Debug, Deserialize)]
pub struct MdPose {
    pub x: f64,
    pub y: f64,
    pub heading: f64,
}

/// A static obstacle in MetaDrive: a cone (`radius`) or a box (its extent `along` its heading
/// and `across` it).
#[derive(Clone, Debug, Deserialize)]
pub struct MdObstacle {
    pub kind: String,
    pub x: f64,
    pub y: f64,
    pub heading: f64,
    pub radius: Option<f64>,
    pub along: Option<f64>,
    pub across: Option<f64>,
}

/// MetaDrive's map of a scenario: the route's roads, the spawn, the obstacles.
#[derive(Clone, Debug, Deserialize)]
pub struct MdMap {
    pub roads: Vec<MdRoad>,
    pub spawn: MdPose,
    pub obstacles: Vec<MdObstacle>,
    pub max_lane_width: f64,
}

/// What MetaDrive answered.
#[derive(Clone, Debug, Deserialize)]
pub struct MdReplay {
    pub steps: Vec<Frame>,
    pub map: Option<MdMap>,
}

/// Why MetaDrive could not be asked.
#[derive(Debug, thiserror::Error)]
pub enum ParityError {
    #[error("could not start `{python}`: {source}")]
    Spawn {
        python: String,
        source: std::io::Error,
    },
    #[error("MetaDrive replay with `{python}` failed: {message}")]
    Failed { python: String, message: String },
    #[error("reading actions from {path}: {message}")]
    Actions { path: PathBuf, message: String },
}

/// MetaDrive behind a Python interpreter that has `metadrive-simulator` installed.
#[derive(Clone, Debug)]
pub struct MetaDrive {
    pub python: String,
}

/// The repository's `python/` folder (the `safe_embed` package).
pub fn python_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../python")
}

/// `$SAFE_EMBED_PYTHON`, if it is set and can import `module` (Python syntax: `a, b` for two);
/// `Err` says why not, naming `install` (what to `pip install`).
pub fn python_importing(module: &str, install: &str) -> Result<String, String> {
    let python = std::env::var("SAFE_EMBED_PYTHON")
        .map_err(|_| "SAFE_EMBED_PYTHON is not set".to_string())?;
    let ok = Command::new(&python)
        .args(["-c", &format!("import {module}")])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status()
        .map(|s| s.success())
        .unwrap_or(false);
    if ok {
        Ok(python)
    } else {
        Err(format!(
            "`{python}` cannot import {module} (pip install {install})"
        ))
    }
}

/// `python`, to be run with the repository's `safe_embed` package importable (its `python/`
/// folder first on `PYTHONPATH`).
pub fn python_with_package(python: &str) -> Command {
    let mut pythonpath = python_dir().display().to_string();
    if let Ok(existing) = std::env::var("PYTHONPATH") {
        pythonpath = format!("{pythonpath}:{existing}");
    }
    let mut command = Command::new(python);
    command.env("PYTHONPATH", pythonpath);
    command
}

impl MetaDrive {
    /// `$SAFE_EMBED_PYTHON`, if it is set and can import MetaDrive; `Err` says why not.
    pub fn from_env() -> Result<MetaDrive, String> {
        python_importing("metadrive", "metadrive-simulator==0.4.3")
            .map(|python| MetaDrive { python })
    }

    /// Replays `actions` on `scenario` (a built-in name or a `.toml` path) from the spawn.
    pub fn replay(
        &self,
        scenario: &str,
        actions: &[[f32; 2]],
        want_map: bool,
    ) -> Result<MdReplay, ParityError> {
        let fail = |message: String| ParityError::Failed {
            python: self.python.clone(),
            message,
        };
        let mut child = python_with_package(&self.python)
            .args(["-m", "safe_embed.md_replay"])
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .map_err(|source| ParityError::Spawn {
                python: self.python.clone(),
                source,
            })?;
        let request = serde_json::json!({
            "scenario": scenario,
            "actions": actions,
            "map": want_map,
        });
        child
            .stdin
            .take()
            .expect("piped stdin")
            .write_all(request.to_string().as_bytes())
            .map_err(|e| fail(format!("writing the request: {e}")))?;
        let out = child
            .wait_with_output()
            .map_err(|e| fail(format!("waiting for it: {e}")))?;
        let stdout = String::from_utf8_lossy(&out.stdout);
        if !out.status.success() {
            let stderr = String::from_utf8_lossy(&out.stderr);
            let tail: Vec<&str> = stderr.lines().rev().take(8).collect();
            let tail: Vec<&str> = tail.into_iter().rev().collect();
            return Err(fail(format!("{}\n{}", out.status, tail.join("\n"))));
        }
        let last = stdout
            .lines()
            .rev()
            .find(|l| !l.trim().is_empty())
            .unwrap_or("");
        serde_json::from_str(last).map_err(|e| fail(format!("unreadable answer: {e}")))
    }
}

/// MetaDrive's `y` minus the native `y` of the same point: the native reference line is the
/// carriageway's centre, MetaDrive's the rightmost lane's centre.
pub fn metadrive_y_offset(scenario: &Scenario) -> f64 {
    let road = &scenario.road;
    -road.lane_centre(road.lanes - 1)
}

/// The native frames of `actions` replayed from the spawn (`reset(Some(0))`), stopping at
/// the end of the episode; the car leaves the road as MetaDrive's does
/// ([`crate::env::EDGE_CONTACT_M`]).
pub fn native_trace(scenario: &Arc<Scenario>, actions: &[[f32; 2]]) -> Vec<Frame> {
    let cfg = DriveConfig {
        edge_contact_m: crate::env::EDGE_CONTACT_M,
        ..DriveConfig::default()
    };
    let mut env = DriveEnv::new(scenario.clone(), &cfg);
    let mut obs = vec![0.0f32; OBS_DIM];
    let mut reward = vec![0.0f32; env.spec().objectives.len()];
    env.reset(Some(0), &mut obs);
    let mut frames = vec![native_frame(&env, &obs)];
    for a in actions {
        let status = env.step(a, &mut obs, &mut reward);
        frames.push(native_frame(&env, &obs));
        if status.terminated || status.truncated {
            break;
        }
    }
    frames
}

fn native_frame(env: &DriveEnv, obs: &[f32]) -> Frame {
    let (car, r) = (env.state(), env.last_record());
    Frame {
        obs: obs.to_vec(),
        x: car.x,
        y: car.y,
        heading: car.heading,
        speed_kmh: car.speed_kmh(),
        crashed: r.crashed,
        out_of_road: r.out_of_road,
        arrived: r.goal,
    }
}

/// The scripted driver's actions over at most `steps` steps from the spawn (closed loop on
/// the native simulator).
pub fn scripted_actions(scenario: &Arc<Scenario>, steps: usize) -> Vec<[f32; 2]> {
    noisy_scripted_actions(scenario, steps, 0.0, 0)
}

/// The scripted driver's actions with Gaussian noise of std `steer_std` added to its steering
/// (clipped to `[−1, 1]`), closed loop on the native simulator: the steering of a noisy policy
/// (the presets' policies sample with σ ≈ 0.5–1), which scrubs speed off the tyres.
pub fn noisy_scripted_actions(
    scenario: &Arc<Scenario>,
    steps: usize,
    steer_std: f32,
    seed: u64,
) -> Vec<[f32; 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    let mut env = DriveEnv::new(scenario.clone(), &DriveConfig::default());
    let mut driver = ScriptedDriver::new(scenario);
    let mut obs = vec![0.0f32; OBS_DIM];
    let mut reward = vec![0.0f32; env.spec().objectives.len()];
    env.reset(Some(0), &mut obs);
    let mut actions = Vec::with_capacity(steps);
    for _ in 0..steps {
        let mut a = driver.act(&env);
        if steer_std > 0.0 {
            // Box–Muller: a standard normal from two uniforms.
            let (u1, u2): (f32, f32) = (rng.random_range(f32::EPSILON..1.0), rng.random());
            let noise = (-2.0 * u1.ln()).sqrt() * (std::f32::consts::TAU * u2).cos();
            a[0] = (a[0] + steer_std * noise).clamp(-1.0, 1.0);
        }
        actions.push(a);
        let status = env.step(&a, &mut obs, &mut reward);
        if status.terminated || status.truncated {
            break;
        }
    }
    actions
}

/// `steps` actions uniform in `[−1, 1]²`.
pub fn random_actions(seed: u64, steps: usize) -> Vec<[f32; 2]> {
    let mut rng = ChaCha8Rng::seed_from_u64(seed);
    (0..steps)
        .map(|_| [rng.random_range(-1.0..=1.0), rng.random_range(-1.0..=1.0)])
        .collect()
}

/// The `steer`/`throttle` values of the first episode in a trajectory file (JSON lines, one
/// object per step with those keys, as `safe-embed eval RUN --trajectories FILE` writes for
/// `drive:` envs).
pub fn trajectory_actions(path: &Path) -> Result<Vec<[f32; 2]>, ParityError> {
    let err = |message: String| ParityError::Actions {
        path: path.to_path_buf(),
        message,
    };
    let text = std::fs::read_to_string(path).map_err(|e| err(e.to_string()))?;
    let mut actions = Vec::new();
    let mut first_episode = None;
    for (n, line) in text
        .lines()
        .enumerate()
        .filter(|(_, l)| !l.trim().is_empty())
    {
        let v: serde_json::Value =
            serde_json::from_str(line).map_err(|e| err(format!("line {}: {e}", n + 1)))?;
        let episode = v.get("episode").and_then(|e| e.as_i64()).unwrap_or(0);
        if *first_episode.get_or_insert(episode) != episode {
            break;
        }
        let get = |k: &str| {
            v.get(k).and_then(|x| x.as_f64()).ok_or_else(|| {
                err(format!(
                    "line {}: no number `{k}` (record the trajectory with a drive: env, whose step info has steer and throttle)",
                    n + 1
                ))
            })
        };
        actions.push([get("steer")? as f32, get("throttle")? as f32]);
    }
    if actions.is_empty() {
        return Err(err("no steps".into()));
    }
    Ok(actions)
}

/// Mean and largest absolute difference of one group over a window of steps.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Diff {
    pub mean: f64,
    pub max: f64,
}

/// Divergence of the car's state between the two simulators at one step.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Divergence {
    pub step: usize,
    pub position_m: f64,
    pub heading_rad: f64,
    pub speed_kmh: f64,
}

/// One window of steps `[start, end)` (frame indices: 0 is the state after the reset).
#[derive(Clone, Debug, PartialEq)]
pub struct Window {
    pub start: usize,
    pub end: usize,
    /// Per [`GROUPS`] entry.
    pub groups: Vec<Diff>,
    /// Per [`EGO_NAMES`] entry.
    pub ego: Vec<Diff>,
    /// At the window's last frame.
    pub divergence: Divergence,
}

/// The comparison of two traces of the same actions.
#[derive(Clone, Debug, PartialEq)]
pub struct Comparison {
    pub label: String,
    /// Frames compared (both traces have them).
    pub frames: usize,
    pub native_frames: usize,
    pub metadrive_frames: usize,
    /// How each episode ended, if it did.
    pub native_end: String,
    pub metadrive_end: String,
    pub windows: Vec<Window>,
    /// Over all compared frames.
    pub total: Window,
}

fn diffs(native: &[Frame], md: &[Frame], range: std::ops::Range<usize>) -> Diff {
    let (mut sum, mut max, mut n) = (0.0, 0.0f64, 0usize);
    for (a, b) in native.iter().zip(md) {
        for i in range.clone() {
            let d = (a.obs[i] as f64 - b.obs[i] as f64).abs();
            sum += d;
            max = max.max(d);
            n += 1;
        }
    }
    Diff {
        mean: if n > 0 { sum / n as f64 } else { 0.0 },
        max,
    }
}

fn window(native: &[Frame], md: &[Frame], start: usize, end: usize, dy: f64) -> Window {
    let (a, b) = (&native[start..end], &md[start..end]);
    let (na, nb) = (&native[end - 1], &md[end - 1]);
    Window {
        start,
        end,
        groups: GROUPS.iter().map(|(_, r)| diffs(a, b, r.clone())).collect(),
        ego: (0..EGO_NAMES.len())
            .map(|k| diffs(a, b, sensors::EGO.start + k..sensors::EGO.start + k + 1))
            .collect(),
        divergence: Divergence {
            step: end - 1,
            position_m: (na.x - nb.x).hypot(na.y + dy - nb.y),
            heading_rad: crate::geometry::wrap_angle(na.heading - nb.heading).abs(),
            speed_kmh: (na.speed_kmh - nb.speed_kmh).abs(),
        },
    }
}

fn ending(frames: &[Frame]) -> String {
    let last = frames.last().cloned().unwrap_or_default();
    let why = if last.crashed {
        "crashed"
    } else if last.out_of_road {
        "out of road"
    } else if last.arrived {
        "arrived"
    } else {
        "running"
    };
    format!("{why} after {} steps", frames.len().saturating_sub(1))
}

/// Compares two traces frame by frame in windows of `window_len` frames.
pub fn compare(
    label: &str,
    scenario: &Scenario,
    native: &[Frame],
    md: &[Frame],
    window_len: usize,
) -> Comparison {
    let n = native.len().min(md.len());
    let dy = metadrive_y_offset(scenario);
    let window_len = window_len.max(1);
    let windows = (0..n)
        .step_by(window_len)
        .map(|s| window(native, md, s, (s + window_len).min(n), dy))
        .collect();
    Comparison {
        label: label.to_string(),
        frames: n,
        native_frames: native.len(),
        metadrive_frames: md.len(),
        native_end: ending(native),
        metadrive_end: ending(md),
        windows,
        total: window(native, md, 0, n.max(1), dy),
    }
}

impl Comparison {
    /// The mean absolute difference of group `g` (a [`GROUPS`] index) over all frames.
    pub fn group_mean(&self, g: usize) -> f64 {
        self.total.groups[g].mean
    }

    /// The divergence at frame `step` (the end of the window containing it), if compared.
    pub fn divergence_at(&self, step: usize) -> Option<Divergence> {
        self.windows
            .iter()
            .find(|w| w.start <= step && step < w.end)
            .map(|w| w.divergence)
    }
}

impl fmt::Display for Comparison {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        writeln!(
            f,
            "{}: {} frames compared (native: {}; MetaDrive: {})",
            self.label, self.frames, self.native_end, self.metadrive_end
        )?;
        write!(f, "{:<16}", "steps")?;
        for w in self.windows.iter().chain(std::iter::once(&self.total)) {
            let head = if std::ptr::eq(w, &self.total) {
                "all".to_string()
            } else {
                format!("{}–{}", w.start, w.end - 1)
            };
            write!(f, " {head:>13}")?;
        }
        writeln!(f, "\n{:<16} (mean / max |native − MetaDrive|)", "")?;
        let cell = |d: &Diff| format!("{:.3}/{:.3}", d.mean, d.max);
        let all: Vec<&Window> = self
            .windows
            .iter()
            .chain(std::iter::once(&self.total))
            .collect();
        for (g, (name, _)) in GROUPS.iter().enumerate() {
            write!(f, "{name:<16}")?;
            for w in &all {
                write!(f, " {:>13}", cell(&w.groups[g]))?;
            }
            writeln!(f)?;
            if g == 1 {
                for (k, name) in EGO_NAMES.iter().enumerate() {
                    write!(f, "  {name:<14}")?;
                    for w in &all {
                        write!(f, " {:>13}", cell(&w.ego[k]))?;
                    }
                    writeln!(f)?;
                }
            }
        }
        type Show = fn(&Divergence) -> String;
        let rows: [(&str, Show); 3] = [
            ("position (m)", |d| format!("{:.2}", d.position_m)),
            ("heading (rad)", |d| format!("{:.3}", d.heading_rad)),
            ("speed (km/h)", |d| format!("{:.2}", d.speed_kmh)),
        ];
        writeln!(f, "divergence at the window's last step:")?;
        for (name, show) in rows {
            write!(f, "  {name:<14}")?;
            for w in &all {
                write!(f, " {:>13}", show(&w.divergence))?;
            }
            writeln!(f)?;
        }
        Ok(())
    }
}
