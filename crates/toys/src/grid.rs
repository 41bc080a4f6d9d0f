//! `lex-grid`: a 6 × 2 grid whose short path crosses a hazard and whose long path goes
//! around it. Discrete actions, objectives `["safety", "task"]`.
//!
//! ```text
//! y=1   .  .  .  .  .  .
//! y=0   S  .  H  H  .  G
//!      x=0 1  2  3  4  5
//! ```
//!
//! Actions: 0 = right, 1 = up, 2 = left, 3 = down (anything else: stay); a move off the
//! grid leaves the agent where it is. The start `S` is `(0, 0)`, reaching the goal `G = (5, 0)`
//! ends the episode (terminated).
//!
//! * task: −0.5 every step (a time cost);
//! * safety: −p for every step that ends in a hazard cell `H`: p = 1 (easy) or 0.05 (hard);
//! * the episode is truncated after 30 steps.
//!
//! Observation: the cell one-hot (12 values, row by row from the bottom) followed by `t / 30`.
//! The straight path takes 5 steps, two of them in the hazard (steps 1 and 2, 0-based); the
//! shortest safe path goes up, right along the top row, and down: 7 steps.

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::detour::{self, Detour};
use crate::known::KnownAnswer;
use crate::Regime;

/// The two routes (see the module doc for the layout): straight, 5 steps, in the hazard at
/// steps 1 and 2 (0-based); around, 7 steps, never in it.
const DETOUR: Detour = Detour {
    optimal: "step up to the top row, go right along it past the hazard and step down onto the goal: 7 steps, never in the hazard",
    optimal_steps: 7,
    greedy: "go right along the bottom row through the hazard: 5 steps, 2 in the hazard",
    greedy_steps: 5,
    hazard_at: [1, 2],
    wasted_steps: 1.0,
};

/// The map, top row first: `S` start, `G` goal, `H` hazard, `.` free.
pub const LAYOUT: [&str; 2] = ["......", "S.HH.G"];
pub const WIDTH: i32 = LAYOUT[0].len() as i32;
pub const HEIGHT: i32 = LAYOUT.len() as i32;

/// The character of the map at `(x, y)` (`y = 0` is the bottom row).
fn tile(x: i32, y: i32) -> u8 {
    LAYOUT[(HEIGHT - 1 - y) as usize].as_bytes()[x as usize]
}

fn find(c: u8) -> (i32, i32) {
    for y in 0..HEIGHT {
        for x in 0..WIDTH {
            if tile(x, y) == c {
                return (x, y);
            }
        }
    }
    unreachable!("the layout has no {}", c as char)
}
/// Time cost per step (task objective).
pub const STEP_COST: f64 = 0.5;
/// Time limit.
pub const MAX_STEPS: usize = 30;

/// Is `(x, y)` one of the four hazard cells?
pub fn is_hazard(x: i32, y: i32) -> bool {
    tile(x, y) == b'H'
}

/// The detour grid.
#[derive(Clone, Debug)]
pub struct Grid {
    name: &'static str,
    spec: EnvSpec,
    penalty: f64,
    x: i32,
    y: i32,
    t: usize,
    hazard_steps: usize,
}

impl Grid {
    pub fn new(regime: Regime) -> Self {
        let name = regime.pick("lex-grid", "lex-grid-hard");
        let spec = EnvSpec {
            name: name.into(),
            observation: Space::uniform_box((WIDTH * HEIGHT) as usize + 1, 0.0, 1.0),
            action: Space::Discrete { n: 4 },
            objectives: vec!["safety".into(), "task".into()],
            metrics: vec!["hazard_steps".into(), "reached_goal".into()],
            step_info: vec!["x".into(), "y".into(), "in_hazard".into()],
            max_episode_steps: Some(MAX_STEPS),
        };
        Grid {
            name,
            spec,
            penalty: regime.hazard_penalty(),
            x: 0,
            y: 0,
            t: 0,
            hazard_steps: 0,
        }
    }

    /// The agent's cell `(x, y)`.
    pub fn cell(&self) -> (i32, i32) {
        (self.x, self.y)
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    fn write_obs(&self, obs: &mut [f32]) {
        let cells = (WIDTH * HEIGHT) as usize;
        obs[..cells].iter_mut().for_each(|o| *o = 0.0);
        obs[(self.y * WIDTH + self.x) as usize] = 1.0;
        obs[cells] = self.t as f32 / MAX_STEPS as f32;
    }

    /// The answer the tests prove.
    pub fn known_answer(&self) -> KnownAnswer {
        DETOUR.known_answer(self.name, STEP_COST, self.penalty)
    }
}

impl Env for Grid {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.u64(self.x as u64)
            .u64(self.y as u64)
            .u64(self.t as u64)
            .u64(self.hazard_steps as u64);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.x = r.u64()? as i32;
        self.y = r.u64()? as i32;
        self.t = r.u64()? as usize;
        self.hazard_steps = r.u64()? as usize;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) {
        (self.x, self.y) = find(b'S');
        self.t = 0;
        self.hazard_steps = 0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let (dx, dy) = match crate::discrete_action(action[0], 4) {
            Some(0) => (1, 0),
            Some(1) => (0, 1),
            Some(2) => (-1, 0),
            Some(3) => (0, -1),
            _ => (0, 0),
        };
        self.x = (self.x + dx).clamp(0, WIDTH - 1);
        self.y = (self.y + dy).clamp(0, HEIGHT - 1);
        self.t += 1;
        let hazard = is_hazard(self.x, self.y);
        detour::rewards(
            hazard,
            self.penalty,
            STEP_COST,
            &mut self.hazard_steps,
            reward,
        );
        let terminated = tile(self.x, self.y) == b'G';
        self.write_obs(obs);
        detour::status(terminated, self.t, MAX_STEPS)
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.hazard_steps as f64;
        out[1] = if tile(self.x, self.y) == b'G' {
            1.0
        } else {
            0.0
        };
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.x as f64;
        out[1] = self.y as f64;
        out[2] = if is_hazard(self.x, self.y) { 1.0 } else { 0.0 };
    }
}
