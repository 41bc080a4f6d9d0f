//! The road the driving tests (and the `glancing` example) place things on: a straight
//! two-lane road of 200 m with one obstacle in the right lane.

// Each user takes part of this.
#![allow(dead_code)]

/// The scenario TOML of that road, named `name`, with `keys` (further top-level keys and
/// tables, may be empty) and one obstacle of `kind` (`"vehicle"`, `"cones"`) in the right lane
/// (lane 1) of its only block, `s` metres along, `fields` its further keys.
pub fn straight_with_obstacle(name: &str, keys: &str, kind: &str, s: f64, fields: &str) -> String {
    format!(
        "name = \"{name}\"\nlanes = 2\n{keys}\n\n[[block]]\ntype = \"straight\"\nlength = 200.0\n\n\
         [[obstacle]]\nkind = \"{kind}\"\nblock = 0\ns = {s:?}\nlane = 1\n{fields}"
    )
}
