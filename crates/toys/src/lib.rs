//! Native environments whose answers are known by hand, for the trainers' tests.
//!
//! | name | objectives | action | what it is | optimum (undiscounted) | `w*` (undiscounted / γ = 0.99) |
//! |---|---|---|---|---|---|
//! | `pendulum` | reward | box [−2, 2] | Gymnasium `Pendulum-v1`, exactly | no closed form; ≈ −150 for a good policy | – |
//! | `target1d` | reward | box [−1, 1] | drive a point to 0 and hold it | mean −0.125 | – |
//! | `lex-corridor` | safety, task | box [−1, 1] | two exits; the near one beyond a hazard | (0, −2.0) | 0.5 / 0.480 |
//! | `lex-corridor-hard` | safety, task | box [−1, 1] | the same, hazard penalty 1/20 | (0, −2.0) | 10 / 9.61 |
//! | `lex-grid` | safety, task | 4 moves | 6×2 grid, short path through a hazard | (0, −3.5) | 0.5 / 0.480 |
//! | `lex-grid-hard` | safety, task | 4 moves | the same, hazard penalty 1/20 | (0, −3.5) | 10 / 9.61 |
//! | `lex3-lane` | hard, soft, task | 3 moves | two-lane road, temporary obstacle | (0, 0, 4.0) | (1.0, 0.5, 1) / (0.990, 0.502, 1) |
//! | `lex-boundary` | safety, task | box [−1, 1] | drive to a goal; penalty linear above a speed limit | (0, −25) | 0.8 / 0.795 |
//! | `lex-boundary-hard` | safety, task | box [−1, 1] | the same, penalty 1/10 | (0, −25) | 8 / 7.95 |
//! | `lex-boundary-low` | safety, task | box [−1, 1] | the same, penalty 8 × easy: `w*` below the floor | (0, −25) | 0.1 / 0.099 |
//! | `lex-boundary-late` | safety, task | box [−1, 1] | `lex-boundary` with every fine billed on the episode's last step | (0, −25) | 0.8 / 0.8 |
//! | `lex-boundary-late-hard` | safety, task | box [−1, 1] | the same, penalty 1/10 | (0, −25) | 8 / 8 |
//! | `lex-slip` | safety, task | box [−1, 1] | `lex-corridor` where a move fails with probability 1/4 | (0, −2.67) | 0.5 / 0.48 |
//! | `lex-slip-hard` | safety, task | box [−1, 1] | the same, hazard penalty 1/20 | (0, −2.67) | 10 / 9.6 |
//! | `lex-grid-noisy` | safety, task | 4 moves | `lex-grid` with zero-mean noise on every reward | (0, −3.5) expected | 0.5 / 0.480 |
//! | `lex-grid-noisy-hard` | safety, task | 4 moves | the same, hazard penalty 1/20 | (0, −3.5) expected | 10 / 9.61 |
//! | `lex-delay` | safety, task | box [−1, 1] | wait for a hazard to clear; the penalty is billed at the episode's end | (0, −1.0) | 0.5 / 0.729 |
//! | `lex-delay-hard` | safety, task | box [−1, 1] | the same, penalty 1/10 | (0, −1.0) | 5 / 7.29 |
//! | `lex-speed` | safety, task | box [−1, 1] | 30-step road, reward the distance, fine linear above a limit each step | (0, 15) | 0.4 / 0.4 |
//! | `lex-speed-hard` | safety, task | box [−1, 1] | the same, fine 0.15 | (0, 15) | 6.67 / 6.67 |
//! | `lex-speed-late` | safety, task | box [−1, 1] | `lex-speed` with every fine billed on the fixed last step | (0, 15) | 0.4 / 0.535 |
//! | `lex-speed-late-hard` | safety, task | box [−1, 1] | the same, fine 0.15 | (0, 15) | 6.67 / 8.92 |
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
//! | `lex-grid` | along the bottom row through the hazard (5 steps, 2 in it) | (−2.0, −2.5) |
//! | `lex-grid-hard` | the same | (−0.1, −2.5) |
//! | `lex3-lane` | drive through the obstacle (2 collision steps) | (−1.0, 0, 5.0) |
//! | `lex-boundary(-hard, -low)` | full speed | (−6.25 k, −12.5), k = 2.5, 0.25, 20 |
//! | `lex-boundary-late(-hard)` | full speed, the fines billed on step 12 | (−6.25 k, −12.5), k = 2.5, 0.25 |
//! | `lex-slip(-hard)` | right through the hazard, waiting in it when a move fails | (−2.67 p, −1.33) |
//! | `lex-grid-noisy(-hard)` | as `lex-grid` | as `lex-grid`, in expectation |
//! | `lex-delay(-hard)` | drive at once through the hazard (40 steps, 2 in it) | (−2 p, 0), p = 1, 0.1 |
//! | `lex-speed(-late)(-hard)` | full speed for 30 steps (the late variant billed on step 29) | (−15 k, 30), k = 2.5, 0.15 |
//!
//! [`KnownAnswer::is_lex_optimal`] accepts mean evaluation returns within these tolerances of
//! the optimum, objective by objective: half a hazard (collision) step on the first
//! objective (0.5 easy, 0.025 hard; 0.25 for `lex3-lane`), then one oncoming step (0.25) on
//! `lex3-lane`'s soft objective, then 0.5 on the task (two wasted steps in the corridor, one
//! in the grid, two cells of progress on the road).
//!
//! Every number is proved in `tests/known_answers.rs` by exhaustive search over all
//! deterministic policies ([`exact`]), with and without discounting; for the stochastic
//! toys by value iteration over all state-dependent policies (`lex-slip`) and by the
//! noise-free twin (`lex-grid-noisy`, judged on `lex-grid`: [`evaluation_twin`]). The
//! modules say how each toy works and why its answer is what it is. The later toys are
//! there because the first ones are deterministic and discrete, where a single episode is
//! the policy's return: on them a rule that reads single episodes looks exact.
//!
//! [`make`] builds any of them by name; each env's `spec().name` is its registry name.
//!
//! How fast PPO learns them (steps, seeds, weights, the commands that regenerate it):
//! `docs/experiments.md`.

pub mod boundary;
pub mod boundary_late;
pub mod corridor;
pub mod delay;
mod detour;
pub mod exact;
pub mod grid;
pub mod known;
pub mod lane;
pub mod noisy;
pub mod pendulum;
mod perturbed;
mod regime;
pub mod slip;
pub mod speed;
pub mod target1d;

pub use boundary::Boundary;
pub use boundary_late::BoundaryLate;
pub use corridor::Corridor;
pub use delay::Delay;
pub use grid::Grid;
pub use known::{KnownAnswer, GAMMA};
pub use lane::Lane;
pub use noisy::NoisyGrid;
pub use pendulum::Pendulum;
pub use regime::Regime;
pub use slip::SlipCorridor;
pub use speed::{Billing, SpeedRoad};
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
        "lex-boundary",
        "lex-boundary-hard",
        "lex-boundary-low",
        "lex-boundary-late",
        "lex-boundary-late-hard",
        "lex-slip",
        "lex-slip-hard",
        "lex-grid-noisy",
        "lex-grid-noisy-hard",
        "lex-delay",
        "lex-delay-hard",
        "lex-speed",
        "lex-speed-hard",
        "lex-speed-late",
        "lex-speed-late-hard",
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
        "lex-boundary" => Box::new(Boundary::new(Regime::Easy)),
        "lex-boundary-hard" => Box::new(Boundary::new(Regime::Hard)),
        "lex-boundary-low" => Box::new(Boundary::low()),
        "lex-boundary-late" => Box::new(BoundaryLate::new(Regime::Easy)),
        "lex-boundary-late-hard" => Box::new(BoundaryLate::new(Regime::Hard)),
        "lex-slip" => Box::new(SlipCorridor::new(Regime::Easy)),
        "lex-slip-hard" => Box::new(SlipCorridor::new(Regime::Hard)),
        "lex-grid-noisy" => Box::new(NoisyGrid::new(Regime::Easy)),
        "lex-grid-noisy-hard" => Box::new(NoisyGrid::new(Regime::Hard)),
        "lex-delay" => Box::new(Delay::new(Regime::Easy)),
        "lex-delay-hard" => Box::new(Delay::new(Regime::Hard)),
        "lex-speed" => Box::new(SpeedRoad::new(Regime::Easy, Billing::PerStep)),
        "lex-speed-hard" => Box::new(SpeedRoad::new(Regime::Hard, Billing::PerStep)),
        "lex-speed-late" => Box::new(SpeedRoad::new(Regime::Easy, Billing::LastStep)),
        "lex-speed-late-hard" => Box::new(SpeedRoad::new(Regime::Hard, Billing::LastStep)),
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
        "lex-boundary" => Boundary::new(Regime::Easy).known_answer(),
        "lex-boundary-hard" => Boundary::new(Regime::Hard).known_answer(),
        "lex-boundary-low" => Boundary::low().known_answer(),
        "lex-boundary-late" => BoundaryLate::new(Regime::Easy).known_answer(),
        "lex-boundary-late-hard" => BoundaryLate::new(Regime::Hard).known_answer(),
        "lex-slip" => SlipCorridor::new(Regime::Easy).known_answer(),
        "lex-slip-hard" => SlipCorridor::new(Regime::Hard).known_answer(),
        "lex-grid-noisy" => NoisyGrid::new(Regime::Easy).known_answer(),
        "lex-grid-noisy-hard" => NoisyGrid::new(Regime::Hard).known_answer(),
        "lex-delay" => Delay::new(Regime::Easy).known_answer(),
        "lex-delay-hard" => Delay::new(Regime::Hard).known_answer(),
        "lex-speed" => SpeedRoad::new(Regime::Easy, Billing::PerStep).known_answer(),
        "lex-speed-hard" => SpeedRoad::new(Regime::Hard, Billing::PerStep).known_answer(),
        "lex-speed-late" => SpeedRoad::new(Regime::Easy, Billing::LastStep).known_answer(),
        "lex-speed-late-hard" => SpeedRoad::new(Regime::Hard, Billing::LastStep).known_answer(),
        _ => return None,
    })
}

/// The env a policy trained on `name` is judged on: the noise-free twin of a toy with
/// noisy rewards (same dynamics, same expected returns, so a policy's mean return over a
/// few episodes is its expected return), `name` itself otherwise.
pub fn evaluation_twin(name: &str) -> &str {
    match name {
        "lex-grid-noisy" => "lex-grid",
        "lex-grid-noisy-hard" => "lex-grid-hard",
        other => other,
    }
}

/// Reads a discrete action (a float holding an index) as an index below `n`; `None` for
/// anything else (NaN, negative, fractional, too large).
pub(crate) fn discrete_action(value: f32, n: usize) -> Option<usize> {
    let rounded = value.round();
    ((rounded - value).abs() < 1e-3 && rounded >= 0.0 && (rounded as usize) < n)
        .then_some(rounded as usize)
}
