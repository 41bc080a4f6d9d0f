//! The wire protocol between the bridge and its Python workers.
//!
//! Each worker process reads requests on its stdin and writes replies on its stdout; every
//! request gets exactly one reply, in order. There is no pickle: the one request that carries
//! free-form data (INIT) is UTF-8 JSON, everything else is packed little-endian numbers.
//!
//! # Framing
//!
//! ```text
//! u32 length        number of bytes that follow (kind + body), little-endian
//! u8  kind          message kind, below
//! ... body          length − 1 bytes
//! ```
//!
//! # Requests (bridge → worker)
//!
//! | kind | name  | body |
//! |------|-------|------|
//! | 1    | INIT  | UTF-8 JSON `{"env_id": str, "num_envs": n, "kwargs": {…}, "objectives_from": str, "worker": w}` |
//! | 2    | RESET | `u64 seed[n]`: env `i` of the worker is reset with `seed[i]` |
//! | 3    | STEP  | `f32 action[n × a]`, row-major (a discrete action is one value holding the index) |
//! | 4    | BENCH | `u32 steps`, `f32 action[n × a]`: time a plain Python loop of `steps` steps over the worker's envs, env `i` always given action `i` |
//! | 5    | CLOSE | empty; the worker exits (so does it at end of input) |
//!
//! # Replies (worker → bridge)
//!
//! | kind | name    | body |
//! |------|---------|------|
//! | 0x81 | SPEC    | see below; reply to INIT |
//! | 0x82 | OBS     | `f32 obs[n × d]`; reply to RESET |
//! | 0x83 | STEPPED | `f32 obs[n × d]`, `f32 final_obs[n × d]`, `f32 reward[n × m]`, `u8 flags[n]`, `f64 metrics[n × k]`, `f64 step_info[n × j]`; reply to STEP |
//! | 0x84 | BENCHED | `f64 seconds`, `u64 env_steps`; reply to BENCH |
//! | 0xFF | ERROR   | UTF-8 text: the Python traceback, naming the worker and env id; reply to any request that raised |
//!
//! SPEC body:
//!
//! ```text
//! u32 d; f32 obs_low[d]; f32 obs_high[d]         observation box (after flattening Dict/Tuple)
//! u8 action_kind                                  0 = Box, 1 = Discrete
//!   Box:      u32 a; f32 low[a]; f32 high[a]
//!   Discrete: u32 n_choices
//! u32 m; m × (u32 len; u8 utf8[len])              objective names
//! i64 max_episode_steps                           −1 = none
//! u32 len; u8 utf8[len]                           how rewards are read ("vector reward", …)
//! u32 k; k × (u32 len; u8 utf8[len])              episode metric names
//! u32 j; j × (u32 len; u8 utf8[len])              step info names
//! ```
//!
//! STEPPED `flags[i]`: bit 0 = terminated, bit 1 = truncated. A worker auto-resets an env whose
//! episode ended: `obs[i]` is then the first observation of the new episode and `final_obs[i]`
//! the one the old episode ended on (`final_obs[i]` is meaningless where `flags[i] == 0`).
//! `metrics[i]` are the finished episode's metrics, where `flags[i] != 0`: an env declares
//! their names in an `episode_metric_names` attribute and reports them in
//! `info["episode_metrics"]` (a dict) on the step that ends the episode; missing ones are NaN.
//! `step_info[i]` describe env `i`'s last step (for an episode that ended, its final step, before
//! the reset): an env declares their names in a `step_info_names` attribute and reports them in
//! `info["step_info"]` (a dict) on every step; missing ones are NaN. Trajectories
//! (`eval --trajectories`) record them.
//!
//! An ERROR reply leaves the worker alive but the bridge treats it as fatal for the vector env.

use se_env::Space;

/// Request kinds.
pub const INIT: u8 = 1;
pub const RESET: u8 = 2;
pub const STEP: u8 = 3;
pub const BENCH: u8 = 4;
pub const CLOSE: u8 = 5;

/// Reply kinds.
pub const SPEC: u8 = 0x81;
pub const OBS: u8 = 0x82;
pub const STEPPED: u8 = 0x83;
pub const BENCHED: u8 = 0x84;
pub const ERROR: u8 = 0xFF;

/// STEPPED flag bits.
pub const TERMINATED: u8 = 1;
pub const TRUNCATED: u8 = 2;

/// The human name of a message kind, for error messages.
pub fn kind_name(kind: u8) -> &'static str {
    match kind {
        INIT => "INIT",
        RESET => "RESET",
        STEP => "STEP",
        BENCH => "BENCH",
        CLOSE => "CLOSE",
        SPEC => "SPEC",
        OBS => "OBS",
        STEPPED => "STEPPED",
        BENCHED => "BENCHED",
        ERROR => "ERROR",
        _ => "unknown",
    }
}

/// Starts a frame of `kind` in `out` (cleared first); finish it with [`finish_frame`].
pub fn begin_frame(out: &mut Vec<u8>, kind: u8) {
    out.clear();
    out.extend_from_slice(&[0, 0, 0, 0, kind]);
}

/// Writes the length prefix of a frame built with [`begin_frame`].
pub fn finish_frame(out: &mut [u8]) {
    let length = (out.len() - 4) as u32;
    out[..4].copy_from_slice(&length.to_le_bytes());
}

/// Appends `values` as little-endian `f32`s.
pub fn put_f32s(out: &mut Vec<u8>, values: &[f32]) {
    out.reserve(values.len() * 4);
    for v in values {
        out.extend_from_slice(&v.to_le_bytes());
    }
}

/// Decodes little-endian `f64`s from `bytes` (whose length is `8 × out.len()`) into `out`.
pub fn get_f64s(bytes: &[u8], out: &mut [f64]) {
    debug_assert_eq!(bytes.len(), out.len() * 8);
    for (v, b) in out.iter_mut().zip(bytes.chunks_exact(8)) {
        *v = f64::from_le_bytes(b.try_into().expect("8 bytes"));
    }
}

/// Decodes little-endian `f32`s from `bytes` (whose length is `4 × out.len()`) into `out`.
pub fn get_f32s(bytes: &[u8], out: &mut [f32]) {
    debug_assert_eq!(bytes.len(), out.len() * 4);
    for (v, b) in out.iter_mut().zip(bytes.chunks_exact(4)) {
        *v = f32::from_le_bytes([b[0], b[1], b[2], b[3]]);
    }
}

/// What a worker says about its environments in its SPEC reply.
#[derive(Clone, Debug, PartialEq)]
pub struct WorkerSpec {
    pub observation: Space,
    pub action: Space,
    pub objectives: Vec<String>,
    pub max_episode_steps: Option<usize>,
    /// How the worker reads rewards ("vector reward", "6-tuple step …", …).
    pub reward_source: String,
    /// Names of the per-episode metrics the env reports.
    pub metrics: Vec<String>,
    /// Names of the per-step values the env reports (for trajectories).
    pub step_info: Vec<String>,
}

impl WorkerSpec {
    /// Encodes a SPEC body (the worker's side; used by tests of the decoder).
    pub fn encode(&self) -> Vec<u8> {
        let mut out = Vec::new();
        let put_box = |out: &mut Vec<u8>, space: &Space| {
            if let Space::Box { low, high } = space {
                out.extend_from_slice(&(low.len() as u32).to_le_bytes());
                put_f32s(out, low);
                put_f32s(out, high);
            }
        };
        put_box(&mut out, &self.observation);
        match &self.action {
            Space::Box { .. } => {
                out.push(0);
                put_box(&mut out, &self.action);
            }
            Space::Discrete { n } => {
                out.push(1);
                out.extend_from_slice(&(*n as u32).to_le_bytes());
            }
        }
        out.extend_from_slice(&(self.objectives.len() as u32).to_le_bytes());
        for name in &self.objectives {
            put_str(&mut out, name);
        }
        let limit = self.max_episode_steps.map_or(-1, |s| s as i64);
        out.extend_from_slice(&limit.to_le_bytes());
        put_str(&mut out, &self.reward_source);
        out.extend_from_slice(&(self.metrics.len() as u32).to_le_bytes());
        for name in &self.metrics {
            put_str(&mut out, name);
        }
        out.extend_from_slice(&(self.step_info.len() as u32).to_le_bytes());
        for name in &self.step_info {
            put_str(&mut out, name);
        }
        out
    }

    /// Decodes a SPEC body; the error says which field was malformed.
    pub fn decode(body: &[u8]) -> Result<WorkerSpec, String> {
        let mut r = Reader { bytes: body, at: 0 };
        let observation = r.boxed("observation space")?;
        let action = match r.u8("action kind")? {
            0 => r.boxed("action space")?,
            1 => Space::Discrete {
                n: r.u32("discrete action count")? as usize,
            },
            other => return Err(format!("action kind {other} is neither 0 (Box) nor 1")),
        };
        let m = r.u32("objective count")? as usize;
        let objectives = (0..m)
            .map(|_| r.string("objective name"))
            .collect::<Result<Vec<_>, _>>()?;
        let limit = r.i64("max_episode_steps")?;
        let reward_source = r.string("reward source")?;
        let k = r.u32("metric count")? as usize;
        let metrics = (0..k)
            .map(|_| r.string("metric name"))
            .collect::<Result<Vec<_>, _>>()?;
        let j = r.u32("step info count")? as usize;
        let step_info = (0..j)
            .map(|_| r.string("step info name"))
            .collect::<Result<Vec<_>, _>>()?;
        if r.at != body.len() {
            return Err(format!(
                "{} trailing bytes after the SPEC body",
                body.len() - r.at
            ));
        }
        Ok(WorkerSpec {
            observation,
            action,
            objectives,
            max_episode_steps: usize::try_from(limit).ok(),
            reward_source,
            metrics,
            step_info,
        })
    }
}

fn put_str(out: &mut Vec<u8>, s: &str) {
    out.extend_from_slice(&(s.len() as u32).to_le_bytes());
    out.extend_from_slice(s.as_bytes());
}

/// A cursor over a message body that names the field it ran out on.
struct Reader<'a> {
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], String> {
        if self.bytes.len() - self.at < n {
            return Err(format!("message ends inside the {what}"));
        }
        let slice = &self.bytes[self.at..self.at + n];
        self.at += n;
        Ok(slice)
    }

    fn u8(&mut self, what: &str) -> Result<u8, String> {
        Ok(self.take(1, what)?[0])
    }

    fn u32(&mut self, what: &str) -> Result<u32, String> {
        let b = self.take(4, what)?;
        Ok(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }

    fn i64(&mut self, what: &str) -> Result<i64, String> {
        let b = self.take(8, what)?;
        Ok(i64::from_le_bytes(b.try_into().expect("8 bytes")))
    }

    fn f32s(&mut self, n: usize, what: &str) -> Result<Vec<f32>, String> {
        let b = self.take(n.checked_mul(4).ok_or("size overflow")?, what)?;
        let mut out = vec![0.0; n];
        get_f32s(b, &mut out);
        Ok(out)
    }

    fn boxed(&mut self, what: &str) -> Result<Space, String> {
        let d = self.u32(what)? as usize;
        let low = self.f32s(d, what)?;
        let high = self.f32s(d, what)?;
        Ok(Space::Box { low, high })
    }

    fn string(&mut self, what: &str) -> Result<String, String> {
        let n = self.u32(what)? as usize;
        let b = self.take(n, what)?;
        String::from_utf8(b.to_vec()).map_err(|_| format!("the {what} is not UTF-8"))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn spec_round_trips_with_infinite_bounds() {
        let spec = WorkerSpec {
            observation: Space::Box {
                low: vec![f32::NEG_INFINITY, -1.0],
                high: vec![f32::INFINITY, 1.0],
            },
            action: Space::Discrete { n: 3 },
            objectives: vec!["safety".into(), "task".into()],
            max_episode_steps: Some(200),
            reward_source: "vector reward".into(),
            metrics: vec!["crash_free".into()],
            step_info: vec!["x".into(), "speed_kmh".into()],
        };
        assert_eq!(WorkerSpec::decode(&spec.encode()).unwrap(), spec);
        let boxed = WorkerSpec {
            action: Space::uniform_box(2, -2.0, 2.0),
            max_episode_steps: None,
            ..spec
        };
        assert_eq!(WorkerSpec::decode(&boxed.encode()).unwrap(), boxed);
    }

    #[test]
    fn truncated_spec_names_the_field() {
        let spec = WorkerSpec {
            observation: Space::uniform_box(3, 0.0, 1.0),
            action: Space::uniform_box(1, -1.0, 1.0),
            objectives: vec!["reward".into()],
            max_episode_steps: None,
            reward_source: "scalar reward".into(),
            metrics: Vec::new(),
            step_info: Vec::new(),
        };
        let bytes = spec.encode();
        let err = WorkerSpec::decode(&bytes[..bytes.len() - 28]).unwrap_err();
        assert!(err.contains("max_episode_steps"), "{err}");
    }

    #[test]
    fn frames_carry_their_length() {
        let mut out = Vec::new();
        begin_frame(&mut out, STEP);
        put_f32s(&mut out, &[1.5, -2.0]);
        finish_frame(&mut out);
        assert_eq!(u32::from_le_bytes([out[0], out[1], out[2], out[3]]), 9);
        assert_eq!(out[4], STEP);
        let mut back = [0.0; 2];
        get_f32s(&out[5..], &mut back);
        assert_eq!(back, [1.5, -2.0]);
    }
}
