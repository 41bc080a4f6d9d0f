//! Side contact with a cone, native against MetaDrive 0.4.3: how close beside a cone does a
//! car pass before it touches it?
//!
//! A straight two-lane road with one cone 75 m ahead in the right lane, moved sideways by
//! `offset` from the lane's centre (the scenario's obstacle `offset`, positive to the left).
//! The car starts in that lane and drives straight along its centre at a steady throttle
//! (steering 0: the same straight line in both simulators), so it passes the cone with its
//! centre `|offset|` beside the cone's. For each simulator and each side a bisection over the
//! offset finds where contact stops; the footprints alone give `CAR_WIDTH / 2 + CONE_RADIUS`.
//! The head-on thresholds (how far ahead a car stops short) are `examples/parity`'s; this is
//! the sideways one, for a car squeezing past a cone group.
//!
//! `SAFE_EMBED_PYTHON=/path/to/venv/bin/python cargo run --release -p se-drive --example
//! glancing -- [THROTTLE] [STEPS]` (defaults 0.5 and 12 bisection steps).

use std::sync::Arc;

use se_drive::parity::{self, MetaDrive};
use se_drive::scenario::CONE_RADIUS;
use se_drive::vehicle::CAR_WIDTH;
use se_drive::Scenario;

/// The straight road of the driving tests.
#[path = "../tests/common/mod.rs"]
mod common;

fn scenario_text(offset: f64) -> String {
    let keys = "lane_width = 3.5\nhorizon = 300\n\n[spawn]\nlane = 1\ns = 5.0\nspeed_kmh = 0.0";
    let cone = format!("offset = {offset}\ncount = 1\nrows = 1\n");
    common::straight_with_obstacle("glancing", keys, "cones", 75.0, &cone)
}

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let throttle: f32 = args.first().map_or(0.5, |v| {
        v.parse().unwrap_or_else(|_| {
            eprintln!("THROTTLE `{v}`: expected a number in [0, 1]");
            std::process::exit(2)
        })
    });
    let steps: usize = args.get(1).map_or(12, |v| {
        v.parse().unwrap_or_else(|_| {
            eprintln!("STEPS `{v}`: expected a whole number");
            std::process::exit(2)
        })
    });
    let md = MetaDrive::from_env().unwrap_or_else(|e| {
        eprintln!("glancing needs MetaDrive: {e}");
        std::process::exit(2)
    });
    let dir = std::env::temp_dir().join(format!("se-glancing-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary directory");
    // 150 steps at throttle 0.5 pass the cone (75 m) well before the end of the road.
    let actions = vec![[0.0f32, throttle]; 150];
    let write = |offset: f64| -> String {
        let path = dir.join(format!("glancing-{offset:.6}.toml"));
        std::fs::write(&path, scenario_text(offset)).expect("the scenario file");
        path.display().to_string()
    };
    let native = |offset: f64| -> bool {
        let path = write(offset);
        let scenario = Arc::new(Scenario::load(&path).unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(2)
        }));
        let frames = parity::native_trace(&scenario, &actions);
        frames.iter().any(|f| f.crashed)
    };
    let metadrive = |offset: f64| -> bool {
        let path = write(offset);
        let replay = md.replay(&path, &actions, false).unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(1)
        });
        replay.steps.iter().any(|f| f.crashed)
    };
    println!(
        "throttle {throttle}; footprints: car half-width {:.3} + cone radius {:.3} = {:.3} m",
        CAR_WIDTH / 2.0,
        CONE_RADIUS,
        CAR_WIDTH / 2.0 + CONE_RADIUS
    );
    for (name, touches) in [
        ("native", &native as &dyn Fn(f64) -> bool),
        ("MetaDrive", &metadrive),
    ] {
        for side in [1.0, -1.0] {
            // Offset 0 is head-on; 1.4 m is clear on either side (and keeps the cone on the road).
            let (mut lo, mut hi) = (0.0, 1.4);
            if !touches(side * lo) || touches(side * hi) {
                println!(
                    "{name}: the offsets 0 and {} do not straddle contact",
                    side * hi
                );
                continue;
            }
            for _ in 0..steps {
                let mid = 0.5 * (lo + hi);
                if touches(side * mid) {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            let which = if side > 0.0 { "left" } else { "right" };
            println!("{name}, cone on the car's {which}: touched at {lo:.4} m, clear at {hi:.4} m");
        }
    }
    let _ = std::fs::remove_dir_all(&dir);
}
