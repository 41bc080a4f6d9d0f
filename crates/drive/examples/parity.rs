//! The parity check against MetaDrive 0.4.3 (see `se_drive::parity`): replays an action
//! sequence in both simulators and prints, per observation group and window of steps, the mean
//! and largest absolute difference, and the divergence of position, heading and speed.
//!
//! `SAFE_EMBED_PYTHON=/path/to/venv/bin/python cargo run --release -p se-drive --example parity
//! -- [turns|turns-wide|PATH.toml] [scripted|noisy[-STD]|random|TRAJECTORY.jsonl] [STEPS] [WINDOW]`
//! (defaults: turns, scripted, 200 steps, windows of 50). `scripts/parity.sh` runs the table
//! of both tracks.

use std::path::Path;
use std::sync::Arc;

use se_drive::parity::{self, MetaDrive};
use se_drive::Scenario;

fn main() {
    let args: Vec<String> = std::env::args().skip(1).collect();
    let scenario_name = args.first().map(String::as_str).unwrap_or("turns");
    let source = args.get(1).map(String::as_str).unwrap_or("scripted");
    let number = |i: usize, default: usize| match args.get(i) {
        None => default,
        Some(v) => v.parse().unwrap_or_else(|_| {
            eprintln!("argument {} `{v}`: expected a whole number", i + 1);
            std::process::exit(2)
        }),
    };
    let (steps, window) = (number(2, 200), number(3, 50));
    let scenario = Arc::new(Scenario::load(scenario_name).unwrap_or_else(|e| {
        eprintln!("{e}");
        std::process::exit(2)
    }));
    let md = MetaDrive::from_env().unwrap_or_else(|e| {
        eprintln!("parity needs MetaDrive: {e}");
        std::process::exit(2)
    });
    let actions = match source {
        "scripted" => parity::scripted_actions(&scenario, steps),
        "random" => parity::random_actions(0, steps),
        noisy if noisy.starts_with("noisy") => {
            let std = noisy["noisy".len()..].trim_start_matches('-');
            let std = if std.is_empty() { "0.5" } else { std };
            let std: f32 = std.parse().unwrap_or_else(|_| {
                eprintln!("`{noisy}`: expected noisy or noisy-STD (e.g. noisy-0.5)");
                std::process::exit(2)
            });
            parity::noisy_scripted_actions(&scenario, steps, std, 0)
        }
        path => match parity::trajectory_actions(Path::new(path)) {
            Ok(mut a) => {
                a.truncate(steps);
                a
            }
            Err(e) => {
                eprintln!("{e}");
                std::process::exit(2)
            }
        },
    };
    let native = parity::native_trace(&scenario, &actions);
    let replay = md
        .replay(scenario_name, &actions, false)
        .unwrap_or_else(|e| {
            eprintln!("{e}");
            std::process::exit(1)
        });
    let label = format!("{scenario_name}, {source} actions");
    print!(
        "{}",
        parity::compare(&label, &scenario, &native, &replay.steps, window)
    );
}
