//! Scenario files: the built-ins load with the intended sizes; bad files get errors naming the
//! origin, the line, the key and the reason.

use se_drive::{Scenario, ScenarioError};

fn error(text: &str) -> (usize, String, String) {
    match Scenario::from_toml_str(text, "bad.toml") {
        Err(ScenarioError::Invalid {
            origin,
            line,
            key,
            reason,
        }) => {
            assert_eq!(origin, "bad.toml");
            (line, key, reason)
        }
        Err(e) => panic!("unexpected error kind: {e}"),
        Ok(_) => panic!("accepted a bad scenario"),
    }
}

const HEAD: &str = "name = \"x\"\nlanes = 2\n[[block]]\ntype = \"straight\"\nlength = 100.0\n";

#[test]
fn builtins_have_the_intended_lengths_and_lanes() {
    let turns = Scenario::builtin("turns").unwrap();
    assert_eq!(turns.name(), "turns");
    assert_eq!(turns.road.lanes, 2);
    assert!(
        (560.0..600.0).contains(&turns.length_m()),
        "{}",
        turns.length_m()
    );
    assert_eq!(turns.horizon, 1100);
    let wide = Scenario::builtin("turns-wide").unwrap();
    assert_eq!(wide.road.lanes, 3);
    assert!(
        (585.0..620.0).contains(&wide.length_m()),
        "{}",
        wide.length_m()
    );
    assert_eq!(wide.obstacles.len(), turns.obstacles.len() + 1);
    assert!(Scenario::builtin("nope").is_none());
    assert!(Scenario::load("turns").is_ok());
    assert!(matches!(
        Scenario::load("nope"),
        Err(ScenarioError::Unknown(..))
    ));
}

#[test]
fn unknown_block_type_names_its_line() {
    let text = format!("{HEAD}[[block]]\ntype = \"spiral\"\nlength = 3.0\n");
    let (line, key, reason) = error(&text);
    assert_eq!((line, key.as_str()), (7, "type"));
    assert!(reason.contains("spiral"), "{reason}");
}

#[test]
fn negative_radius_is_rejected_at_its_line() {
    let text = format!(
        "{HEAD}[[block]]\ntype = \"curve\"\ndirection = \"left\"\nradius = -40.0\nangle = 90.0\n"
    );
    let (line, key, reason) = error(&text);
    assert_eq!((line, key.as_str()), (9, "radius"));
    assert!(reason.contains("positive"), "{reason}");
}

#[test]
fn obstacle_off_the_road_is_rejected() {
    let text = format!(
        "{HEAD}[[obstacle]]\nkind = \"vehicle\"\nblock = 0\ns = 50.0\nlane = 1\noffset = -1.5\n"
    );
    let (line, key, reason) = error(&text);
    assert_eq!((line, key.as_str()), (11, "offset"));
    assert!(reason.contains("off the road"), "{reason}");
}

#[test]
fn obstacles_blocking_every_lane_are_rejected() {
    let text = format!(
        "{HEAD}[[obstacle]]\nkind = \"vehicle\"\nblock = 0\ns = 50.0\nlane = 1\n\n[[obstacle]]\nkind = \"barrier\"\nblock = 0\ns = 52.0\nlane = 0\n"
    );
    let (line, key, reason) = error(&text);
    assert_eq!(key, "obstacle");
    assert!(line == 7 || line == 13, "{line}");
    assert!(reason.contains("block every lane"), "{reason}");
}

#[test]
fn unknown_keys_and_bad_values_name_the_line() {
    let (line, key, reason) = error(&format!("{HEAD}colour = \"red\"\n"));
    assert_eq!(line, 6);
    assert!(reason.contains("colour"), "{key}: {reason}");
    let (line, key, _) = error("lanes = 0\n[[block]]\ntype = \"straight\"\nlength = 1.0\n");
    assert_eq!((line, key.as_str()), (1, "lanes"));
    let (line, key, _) = error(&format!(
        "{HEAD}[[obstacle]]\nkind = \"cones\"\nblock = 3\ns = 5.0\nlane = 0\n"
    ));
    assert_eq!((line, key.as_str()), (8, "block"));
    let (line, key, _) = error(&format!(
        "{HEAD}[[obstacle]]\nkind = \"tree\"\nblock = 0\ns = 5.0\nlane = 0\n"
    ));
    assert_eq!((line, key.as_str()), (7, "kind"));
    // Error messages render as file:line: key: reason.
    let e = Scenario::from_toml_str(
        "lanes = 0\n[[block]]\ntype = \"straight\"\nlength = 1.0\n",
        "f.toml",
    )
    .unwrap_err();
    assert!(e.to_string().starts_with("f.toml:1: lanes:"), "{e}");
}

#[test]
fn non_finite_numbers_are_rejected() {
    for (text, key) in [
        (format!("{HEAD}[[obstacle]]\nkind = \"vehicle\"\nblock = 0\ns = 50.0\nlane = 1\noffset = nan\n"), "offset"),
        (format!("{HEAD}[[obstacle]]\nkind = \"vehicle\"\nblock = 0\ns = nan\nlane = 1\n"), "s"),
        ("lanes = 2\n[[block]]\ntype = \"straight\"\nlength = inf\n".to_string(), "length"),
        (format!("{HEAD}[[block]]\ntype = \"curve\"\ndirection = \"left\"\nradius = nan\nangle = 90.0\n"), "radius"),
    ] {
        let (_, k, _) = error(&text);
        assert_eq!(k, key, "{text}");
    }
}

#[test]
fn a_road_too_short_for_the_start_is_rejected() {
    let (_, key, reason) = error("lanes = 1\n[[block]]\ntype = \"straight\"\nlength = 6.0\n");
    assert_eq!(key, "block");
    assert!(reason.contains("6.0 m long"), "{reason}");
}
