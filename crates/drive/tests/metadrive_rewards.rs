//! The MetaDrive adapter (`python/safe_embed/metadrive.py`) computes the native rewards: its
//! constants are the native ones (both read `scenarios/paper-rewards.toml`), and its terms,
//! soft reward and safety equal [`se_drive::rewards`]'s on a grid of states, in both forms of
//! the soft terms.
//!
//! Runs the adapter's `paper_rewards` through `$SAFE_EMBED_PYTHON` (it needs gymnasium and
//! numpy, not MetaDrive); without one the test prints "skipped: …" and passes.

use std::io::Write;
use std::process::Stdio;

use se_drive::parity::{python_importing, python_with_package};
use se_drive::rewards::{self, RewardConstants, SoftTerms, PAPER};
use se_drive::Scenario;
use serde_json::{json, Value};

/// Reads states from stdin, answers with the adapter's constants and its rewards of each.
const SCRIPT: &str = "import json, sys\n\
from safe_embed.metadrive import PAPER, paper_rewards\n\
states = json.load(sys.stdin)\n\
print(json.dumps({'constants': PAPER, 'rewards': [paper_rewards(**s) for s in states]}))\n";

#[test]
fn the_metadrive_adapter_gives_the_native_rewards_in_both_forms() {
    let python = match python_importing("gymnasium, numpy", "gymnasium numpy") {
        Ok(python) => python,
        Err(why) => {
            println!("skipped: {why}");
            return;
        }
    };
    let scenario = Scenario::builtin("turns").unwrap();
    let road = &scenario.road;
    let t_max = scenario.horizon;
    let mut states = Vec::new();
    let mut native = Vec::new();
    for form in [SoftTerms::Paper, SoftTerms::Penalty] {
        for k in 0..=20 {
            // Lateral offsets across the carriageway and beyond, speeds below and above 20 km/h.
            let t = -road.half_width() - 0.5 + (road.half_width() + 0.5) * k as f64 / 10.0;
            let v = 3.0 * k as f64;
            let (step, ds) = (50 * k + 1, 0.1 * k as f64);
            let (arrived, failed) = (k % 7 == 3, k % 5 == 4);
            let centre = road.lane_centre(road.lane_at(t));
            states.push(json!({
                "speed_kmh": v, "progress_m": ds,
                "lateral_in_lane": t - centre,
                "lateral_to_rightmost": t - road.lane_centre(road.lanes - 1),
                "lane_width": road.lane_width, "t": step, "t_max": t_max,
                "arrived": arrived, "crashed": failed, "out_of_road": false,
                "soft_terms": if form == SoftTerms::Paper { "paper" } else { "penalty" },
            }));
            let (r_c, r_r, r_ms) = (
                rewards::lane_centring(road, t),
                rewards::keep_right(road, t),
                rewards::min_speed(v),
            );
            let soft = if failed {
                0.0
            } else {
                rewards::soft(form, r_c, r_r, r_ms)
            };
            let hard = if failed { PAPER.crash_penalty } else { 0.0 };
            let arrival = if arrived {
                rewards::arrival(step, t_max)
            } else {
                0.0
            };
            native.push([
                ("r_c", r_c),
                ("r_r", r_r),
                ("r_ms", r_ms),
                ("r_speed", rewards::speed(v)),
                ("r_progress", rewards::progress(ds)),
                ("r_arrival", arrival),
                ("soft", soft),
                ("hard", hard),
                ("safety", hard + soft),
                ("task", rewards::speed(v) + rewards::progress(ds) + arrival),
            ]);
        }
    }
    let mut child = python_with_package(&python)
        .args(["-c", SCRIPT])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start python");
    let request = serde_json::to_vec(&states).unwrap();
    child.stdin.take().unwrap().write_all(&request).unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(out.status.success(), "the adapter's paper_rewards failed");
    let answer: Value = serde_json::from_slice(&out.stdout).unwrap();
    let constants: RewardConstants = serde_json::from_value(answer["constants"].clone()).unwrap();
    assert_eq!(constants, *PAPER);
    let adapter = answer["rewards"].as_array().unwrap();
    assert_eq!(adapter.len(), native.len());
    for (i, (md, terms)) in adapter.iter().zip(&native).enumerate() {
        for (name, value) in terms {
            let got = md[name].as_f64().unwrap();
            assert!(
                (got - value).abs() <= 1e-12,
                "state {i} ({}): {name} is {got} in the adapter, {value} natively",
                states[i]
            );
        }
    }
    assert!(
        native.iter().any(|t| t[6].1 < -0.5) && native.iter().any(|t| t[6].1 > 0.5),
        "the grid covers both forms' ranges"
    );
}
