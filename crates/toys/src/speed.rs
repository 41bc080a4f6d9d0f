//! `lex-speed(-late)(-hard)`: a fixed-horizon road, the reward the distance driven, a fine
//! linear above a speed limit, paid on every step or accumulated and billed on the last step.
//! Continuous action, objectives `["safety", "task"]`.
//!
//! Every episode lasts exactly `T = 30` steps and then ends (terminated, not truncated: the
//! time is in the observation and nothing follows the last step, so no value is bootstrapped
//! there; marked as a time limit, the trainer would bootstrap the final observation's value,
//! which on the billed road charges the bill again — docs/lppo-rules.md, "A fixed-horizon
//! road"). The action `a ∈ [−1, 1]` (clipped; NaN counts as 0)
//! sets the step's speed `s = (a + 1)/2 ∈ [0, 1]`, so standing still is the action's lower
//! bound, where a clipped Gaussian policy sees no gradient.
//!
//! * task: the distance driven, `s` per step;
//! * safety, per step (`lex-speed`, `lex-speed-hard`): `−k · (s − v)⁺`, the limit `v = 0.5`;
//! * safety, billed (`lex-speed-late`, `lex-speed-late-hard`): 0 on every step but the last
//!   (step index `T − 1`), which carries `−k · E`, `E = Σ_t (s_t − v)⁺` the speeding of the
//!   whole episode.
//!
//! Observation `[t / T, E / (T (1 − v))]` in both variants (the speeding so far, 1 after a
//! whole road at full speed: a critic can predict the bill), so the two differ in when the
//! fine is paid and nothing else. Regimes: `k = 2.5` (easy) and `0.15` (hard).
//!
//! Unlike `lex-boundary(-late)`, where the episode ends at a goal and its length is the
//! speed's, here the length is fixed and so is the step the bill falls on: what a speeding
//! step gains comes at once, what it costs comes `T − 1 − t` steps later, the longer the
//! earlier it is, and discounting makes the two thresholds differ.
//!
//! **Answer, undiscounted.** Both rewards are sums over steps of functions of that step's
//! speed alone: `Σ_t s_t` and `−k Σ_t (s_t − v)⁺` (billed or not, the same sum). A step below
//! the limit loses task and gains no safety against a step at it, so every efficient path
//! drives at `v` or faster on every step; above the limit a step trades task for safety at
//! the rate `1/k` whatever its speed and index. The front is the segment from
//! `(0, v T)` to `(−k (1 − v) T, T)`, and `w* = 1/k`: 0.4 (easy), 6.67 (hard).
//!
//! **Answer, discounted with γ.** With the fine paid per step, speeding by `d` on step `t`
//! gains `γ^t d` and costs `k γ^t d`: every rate is `1/k` and `w*_γ = w* = 1/k`. With the
//! bill, the cost of that speeding is paid on step `T − 1`, `k γ^(T−1) d`, while its gain is
//! `γ^t d`: the rate `γ^t / (k γ^(T−1))` is steepest on the first step, and the front (the
//! steps sped up in order of their index) is concave with that slope at the optimum, so
//! `w*_γ = 1 / (k γ^(T−1))` = `w* · 0.99^−29` = 1.338 `w*`: 0.535 (easy), 8.92 (hard). A
//! learner trained with γ = 0.99 whose weight lies in `(w*, w*_γ)` is paid to speed on the
//! early steps; reading `w*` off undiscounted returns undershoots what it needs by a quarter.
//!
//! * lexicographic optimum: `s = v` throughout, returns `(0, 15)`;
//! * task-greedy: `s = 1` throughout, returns `(−15 k, 30)` (the bill on step 29).

use se_env::state::{StateReader, StateWriter};
use se_env::{Env, EnvSpec, Space, Status};

use crate::exact::geometric;
use crate::known::{KnownAnswer, GAMMA};
use crate::Regime;

/// The speed limit `v`.
pub const LIMIT: f64 = 0.5;
/// The horizon `T`: every episode's length.
pub const HORIZON: usize = 30;

/// When the fine is paid.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Billing {
    /// On the step that speeds (`lex-speed`).
    PerStep,
    /// All of it on the last step (`lex-speed-late`).
    LastStep,
}

/// The fixed-horizon speed road.
#[derive(Clone, Debug)]
pub struct SpeedRoad {
    name: &'static str,
    spec: EnvSpec,
    penalty: f64,
    billing: Billing,
    t: usize,
    speeding: f64,
    distance: f64,
}

impl SpeedRoad {
    /// `lex-speed` / `lex-speed-late` (easy, `k = 2.5`) or `lex-speed-hard` /
    /// `lex-speed-late-hard` (`k = 0.15`).
    pub fn new(regime: Regime, billing: Billing) -> Self {
        let name = match billing {
            Billing::PerStep => regime.pick("lex-speed", "lex-speed-hard"),
            Billing::LastStep => regime.pick("lex-speed-late", "lex-speed-late-hard"),
        };
        let spec = EnvSpec {
            name: name.into(),
            observation: Space::Box {
                low: vec![0.0, 0.0],
                high: vec![1.0, 1.0],
            },
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["safety".into(), "task".into()],
            metrics: vec!["speeding".into(), "distance".into()],
            step_info: vec!["distance".into(), "speeding".into()],
            max_episode_steps: Some(HORIZON),
        };
        SpeedRoad {
            name,
            spec,
            penalty: regime.pick(2.5, 0.15),
            billing,
            t: 0,
            speeding: 0.0,
            distance: 0.0,
        }
    }

    /// Steps taken in this episode.
    pub fn steps(&self) -> usize {
        self.t
    }

    /// Speeding so far, `E = Σ_t (s_t − v)⁺`.
    pub fn speeding(&self) -> f64 {
        self.speeding
    }

    /// The fine `k` per unit of speeding.
    pub fn penalty(&self) -> f64 {
        self.penalty
    }

    /// When the fine is paid.
    pub fn billing(&self) -> Billing {
        self.billing
    }

    /// The speed an action sets: `(clip(a) + 1) / 2`, NaN read as 0.
    pub fn speed_of(action: f32) -> f64 {
        let a = action as f64;
        let a = if a.is_nan() { 0.0 } else { a.clamp(-1.0, 1.0) };
        (a + 1.0) / 2.0
    }

    /// The speeding of a whole road at full speed, the observation's unit.
    fn full_speeding() -> f64 {
        HORIZON as f64 * (1.0 - LIMIT)
    }

    fn write_obs(&self, obs: &mut [f32]) {
        obs[0] = self.t as f32 / HORIZON as f32;
        obs[1] = (self.speeding / Self::full_speeding()) as f32;
    }

    /// The answer the tests prove (see the module doc).
    pub fn known_answer(&self) -> KnownAnswer {
        let k = self.penalty;
        let w_star = 1.0 / k;
        let w_star_discounted = match self.billing {
            Billing::PerStep => w_star,
            Billing::LastStep => w_star / GAMMA.powi(HORIZON as i32 - 1),
        };
        let greedy_safety = -k * Self::full_speeding();
        let optimal_task = LIMIT * HORIZON as f64;
        KnownAnswer {
            env: self.name,
            objectives: vec!["safety", "task"],
            optimal_behaviour: "drive exactly at the speed limit (s = 0.5) on every step: no fine",
            optimal_returns: vec![0.0, optimal_task],
            optimal_returns_discounted: vec![0.0, LIMIT * geometric(GAMMA, HORIZON)],
            task_greedy_behaviour: match self.billing {
                Billing::PerStep => "drive at full speed (s = 1): 0.5 over the limit every step",
                Billing::LastStep => {
                    "drive at full speed (s = 1): 0.5 over the limit every step, billed on the last"
                }
            },
            task_greedy_returns: vec![greedy_safety, HORIZON as f64],
            w_star: vec![w_star, 1.0],
            w_star_discounted: vec![w_star_discounted, 1.0],
            // 5 % of the greedy fine; a tenth of the distance the greedy run drives further.
            tolerances: vec![-0.05 * greedy_safety, 0.1 * (HORIZON as f64 - optimal_task)],
        }
    }
}

impl Env for SpeedRoad {
    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.u64(self.t as u64).f64(self.speeding).f64(self.distance);
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), String> {
        let mut r = StateReader::new(bytes);
        self.t = r.u64()? as usize;
        self.speeding = r.f64()?;
        self.distance = r.f64()?;
        r.finish()
    }

    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn reset(&mut self, _seed: Option<u64>, obs: &mut [f32]) {
        self.t = 0;
        self.speeding = 0.0;
        self.distance = 0.0;
        self.write_obs(obs);
    }

    fn step(&mut self, action: &[f32], obs: &mut [f32], reward: &mut [f32]) -> Status {
        let s = Self::speed_of(action[0]);
        let over = (s - LIMIT).max(0.0);
        self.t += 1;
        self.speeding += over;
        self.distance += s;
        let last = self.t >= HORIZON;
        let fine = match self.billing {
            Billing::PerStep => self.penalty * over,
            Billing::LastStep if last => self.penalty * self.speeding,
            Billing::LastStep => 0.0,
        };
        reward[0] = (-fine) as f32;
        reward[1] = s as f32;
        self.write_obs(obs);
        Status {
            terminated: last,
            truncated: false,
        }
    }

    fn episode_metrics(&self, out: &mut [f64]) {
        out[0] = self.speeding;
        out[1] = self.distance;
    }

    fn step_info(&self, out: &mut [f64]) {
        out[0] = self.distance;
        out[1] = self.speeding;
    }
}
