//! Prints the observation at a scenario's spawn (after `reset(Some(0))`) as a JSON array, for
//! inspecting what a policy sees at the start: `cargo run --example spawn_obs -- turns`.

use std::sync::Arc;

use se_drive::{DriveConfig, DriveEnv, Scenario};
use se_env::Env;

fn main() {
    let name = std::env::args().nth(1).unwrap_or_else(|| "turns".into());
    let scenario = match Scenario::load(&name) {
        Ok(s) => Arc::new(s),
        Err(e) => {
            eprintln!("{e}");
            std::process::exit(2);
        }
    };
    let mut env = DriveEnv::new(scenario, &DriveConfig::default());
    let mut obs = vec![0.0f32; env.spec().obs_dim()];
    env.reset(Some(0), &mut obs);
    let text: Vec<String> = obs.iter().map(|v| format!("{v}")).collect();
    println!("[{}]", text.join(","));
}
