//! Pictures are written in both formats, with text, and the trajectory files round-trip.

use std::sync::Arc;

use se_drive::render::{read_trajectory_jsonl, render, write_step_jsonl, RenderError};
use se_drive::scripted::drive_episode;
use se_drive::{DriveConfig, Scenario};

#[test]
fn renders_svg_and_png_with_a_trajectory_and_rejects_other_formats() {
    let dir = std::env::temp_dir().join(format!("se-drive-render-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let scenario = Arc::new(Scenario::builtin("turns").unwrap());
    let (trajectory, _) = drive_episode(&scenario, &DriveConfig::default(), 0);
    let svg = dir.join("t.svg");
    render(&scenario, std::slice::from_ref(&trajectory), &svg).unwrap();
    let text = std::fs::read_to_string(&svg).unwrap();
    assert!(text.starts_with("<svg"));
    assert!(
        text.contains("scripted driver") && text.contains("goal"),
        "legend and labels are drawn"
    );
    let png = dir.join("t.png");
    render(&scenario, &[trajectory], &png).unwrap();
    let bytes = std::fs::read(&png).unwrap();
    assert_eq!(&bytes[1..4], b"PNG");
    assert!(matches!(
        render(&scenario, &[], &dir.join("t.gif")),
        Err(RenderError::Format { .. })
    ));
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn step_lines_group_into_episodes() {
    let dir = std::env::temp_dir().join(format!("se-drive-jsonl-test-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let path = dir.join("policy.jsonl");
    let names: Vec<String> = ["x", "y", "speed_kmh", "crashed", "goal"]
        .iter()
        .map(|s| s.to_string())
        .collect();
    let mut out = Vec::new();
    for ep in 0..2 {
        for k in 0..3 {
            let crashed = if ep == 1 && k == 2 { 1.0 } else { 0.0 };
            write_step_jsonl(
                &mut out,
                ep,
                None,
                &names,
                &[k as f64, ep as f64, f64::NAN, crashed, 0.0],
            )
            .unwrap();
        }
    }
    std::fs::write(&path, &out).unwrap();
    let back = read_trajectory_jsonl(&path).unwrap();
    assert_eq!(back.len(), 2);
    assert_eq!(back[0].label, "policy ep 0");
    assert_eq!(back[1].points.len(), 3);
    assert!(back[1].points[2].crashed && !back[0].points[2].crashed);
    assert_eq!(back[1].points[1].x, 1.0);
    assert_eq!(back[0].points[0].speed_kmh, 0.0, "null (NaN) reads as 0");
    std::fs::remove_dir_all(&dir).ok();
}
