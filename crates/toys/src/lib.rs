//! Native environments whose answers are known by hand, for the trainers' tests.
//!
//! | name | objectives | action | what it is | optimum (undiscounted) | `w*` (undiscounted / γ = 0.99) |
//! |---|---|---|---|---|---|
//! | `pendulum` | reward | box [−2, 2] | Gymnasium `Pendulum-v1`, exactly | no closed form; ≈ −150 for a good policy | – |
//! | `target1d` | reward | box [−1, 1] | drive a point to 0 and hold it | mean −0.125 | – |
//! | `lex-corridor` | safety, task | box [−1, 1] | two exits; the near one beyond a hazard | (0, −2.0) | 0.5 / 0.480 |
//! | `lex-corridor-hard` | safety, task | box [−1, 1] | the same, hazard penalty 1/20 | (0, −2.0) | 10 / 9.61 |
//! | `lex-grid` | safety, task | 4 moves | 6×3 grid, short path through a hazard block | (0, −2.25) | 0.5 / 0.480 |
//! | `lex-grid-hard` | safety, task | 4 moves | the same, hazard penalty 1/20 | (0, −2.25) | 10 / 9.61 |
//! | `lex3-lane` | hard, soft, task | 3 moves | two-lane road, temporary obstacle | (0, 0, 4.0) | (1.0, 0.5, 1) / (0.990, 0.502, 1) |
//!
//! Each lexicographic toy has `known_answer()` returning a [`KnownAnswer`]: the
//! lexicographically optimal behaviour in words, its return on every objective (priority
//! order, undiscounted and discounted), the task-greedy behaviour and its returns, and the
//! weight thresholds `w*`: the smallest safety weight for which the optimum of
//! `w·R_safety + R_task` is the lexicographic optimum (for `lex3-lane`, a vector of thresholds
//! found from the bottom up). The two-objective toys come in two [`Regime`]s: *easy*
//! (`w* = 0.5`, below the trainer's initial coefficient ratio `β₁/β₂ = 2`) and *hard*
//! (`w* = 10`, five times above it). Task-greedy behaviours:
//!
//! | name | task-greedy behaviour | its returns |
//! |---|---|---|
//! | `lex-corridor` | right through the hazard (4 steps, 2 in it) | (−2.0, −1.0) |
//! | `lex-corridor-hard` | the same | (−0.1, −1.0) |
//! | `lex-grid` | along the bottom row through the hazard (5 steps, 2 in it) | (−2.0, −1.25) |
//! | `lex-grid-hard` | the same | (−0.1, −1.25) |
//! | `lex3-lane` | drive through the obstacle (2 collision steps) | (−1.0, 0, 5.0) |
//!
//! Every number is proved in `tests/known_answers.rs` by exhaustive search over all
//! deterministic policies ([`exact`]), with and without discounting. The modules say how
//! each toy works and why its answer is what it is.
//!
//! [`make`] builds any of them by name; each env's `spec().name` is its registry name.

pub mod corridor;
pub mod exact;
pub mod grid;
pub mod known;
pub mod lane;
pub mod pendulum;
mod regime;
pub mod target1d;

pub use corridor::Corridor;
pub use grid::Grid;
pub use known::{KnownAnswer, GAMMA};
pub use lane::Lane;
pub use pendulum::Pendulum;
pub use regime::Regime;
pub use target1d::Target1d;

/// Every name [`make`] accepts.
pub fn names() -> &'static [&'static str] {
    &[
        "pendulum",
        "target1d",
        "lex-corridor",
        "lex-corridor-hard",
        "lex-grid",
        "lex-grid-hard",
        "lex3-lane",
    ]
}

/// Makes the environment registered as `name`, or `None` for an unknown name.
pub fn make(name: &str) -> Option<Box<dyn se_env::Env>> {
    Some(match name {
        "pendulum" => Box::new(Pendulum::new()),
        "target1d" => Box::new(Target1d::new()),
        "lex-corridor" => Box::new(Corridor::new(Regime::Easy)),
        "lex-corridor-hard" => Box::new(Corridor::new(Regime::Hard)),
        "lex-grid" => Box::new(Grid::new(Regime::Easy)),
        "lex-grid-hard" => Box::new(Grid::new(Regime::Hard)),
        "lex3-lane" => Box::new(Lane::new()),
        _ => return None,
    })
}

/// The known answer of the lexicographic toy registered as `name` (`None` for an unknown
/// name and for the single-objective envs).
pub fn known_answer(name: &str) -> Option<KnownAnswer> {
    Some(match name {
        "lex-corridor" => Corridor::new(Regime::Easy).known_answer(),
        "lex-corridor-hard" => Corridor::new(Regime::Hard).known_answer(),
        "lex-grid" => Grid::new(Regime::Easy).known_answer(),
        "lex-grid-hard" => Grid::new(Regime::Hard).known_answer(),
        "lex3-lane" => Lane::new().known_answer(),
        _ => return None,
    })
}

/// Reads a discrete action (a float holding an index) as an index below `n`; `None` for
/// anything else (NaN, negative, fractional, too large).
pub(crate) fn discrete_action(value: f32, n: usize) -> Option<usize> {
    let rounded = value.round();
    ((rounded - value).abs() < 1e-3 && rounded >= 0.0 && (rounded as usize) < n)
        .then_some(rounded as usize)
}
