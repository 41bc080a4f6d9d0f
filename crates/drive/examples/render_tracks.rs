//! Drives the scripted driver on both built-in tracks and draws each with its trajectory:
//! writes `docs/<track>.svg` and `docs/<track>.png` (relative to the workspace root).
//!
//! `cargo run --release -p se-drive --example render_tracks [-- OUT_DIR]`

use std::path::PathBuf;
use std::sync::Arc;

use se_drive::render::render;
use se_drive::scripted::drive_episode;
use se_drive::{DriveConfig, Scenario};

fn main() {
    let out = std::env::args()
        .nth(1)
        .map(PathBuf::from)
        .unwrap_or_else(|| PathBuf::from(env!("CARGO_MANIFEST_DIR")).join("../../docs"));
    for name in Scenario::builtin_names() {
        let scenario = Arc::new(Scenario::builtin(name).expect("built-in"));
        let (trajectory, metrics) = drive_episode(&scenario, &DriveConfig::default(), 0);
        println!(
            "{name}: {:.0} m, {} steps, crash_free {}, goal_reached {}, mean speed {:.1} km/h",
            scenario.length_m(),
            trajectory.points.len(),
            metrics[0],
            metrics[3],
            metrics[5]
        );
        for ext in ["svg", "png"] {
            let path = out.join(format!("{name}.{ext}"));
            if let Err(e) = render(&scenario, std::slice::from_ref(&trajectory), &path) {
                eprintln!("{e}");
                std::process::exit(1);
            }
            println!("  wrote {}", path.display());
        }
    }
}
