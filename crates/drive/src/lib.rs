//! `se-drive`: a native, deterministic, MetaDrive-like driving simulator.
//!
//! A scenario ([`Scenario`]) is a road made of straight and curved blocks with any number of
//! lanes, static obstacles (broken-down vehicles, cone groups, barriers) and a spawn pose. The
//! environment ([`DriveEnv`]) drives a bicycle-model car on it ([`vehicle`]), observes it
//! through a 240-beam lidar, a 40-beam side detector, ego state and navigation features
//! ([`sensors`], 297 values in `[0, 1]`, MetaDrive's own layout), and rewards it with the paper's task and safety
//! rewards ([`rewards`]) as 2 objectives (`safety`, `task`) or 3 (`hard`, `soft`, `task`).
//! It implements [`se_env::Env`] and knows nothing of neural networks.
//!
//! * [`scripted`] — a lane-keeping, obstacle-avoiding scripted driver (a baseline and a test
//!   that each track can be finished);
//! * [`render`] — top-down SVG/PNG pictures of a track with trajectories, and the JSON-lines
//!   trajectory format;
//! * [`mod@bench`] — env steps per second, single-threaded and vectorised;
//! * [`parity`] — the same actions replayed in MetaDrive 0.4.3 and natively, compared;
//! * [`randomisation`] — a training world whose car varies around the fitted one.

pub mod bench;
pub mod env;
pub mod geometry;
pub mod obstacles;
pub mod parity;
pub mod randomisation;
pub mod render;
pub mod rewards;
pub mod scenario;
pub mod scripted;
pub mod sensors;
pub mod vehicle;

pub use env::{
    DriveConfig, DriveEnv, EpisodeMetrics, ExploringStarts, Jitter, ObjectiveSet, StepInfo,
    StepRecord,
};
pub use randomisation::VehicleRandomisation;
pub use rewards::SoftTerms;
pub use scenario::{Obstacle, ObstacleKind, Scenario, ScenarioError, Spawn};
pub use vehicle::{VehicleParams, VehicleState};
