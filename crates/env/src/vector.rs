//! Vector environments: `N` copies stepped together, with auto-reset.

use rayon::prelude::*;

use crate::state::{StateReader, StateWriter};
use crate::{Env, EnvError, EnvSpec, Episode, StepBuffers};

/// `N` environments stepped in lock-step. After every [`VecEnv::step`], an environment whose
/// episode ended has already been reset: [`VecEnv::observations`] holds the first observation
/// of its new episode and [`VecEnv::final_observation`] the one its old episode ended on.
pub trait VecEnv: Send {
    fn spec(&self) -> &EnvSpec;
    fn num_envs(&self) -> usize;

    /// Resets every environment; environment `i` is seeded with [`seed_for_env`]`(seed, i)`.
    fn reset(&mut self, seed: u64) -> Result<(), EnvError>;

    /// Steps every environment; `actions` holds `num_envs × action_dim` values.
    fn step(&mut self, actions: &[f32]) -> Result<(), EnvError>;

    /// `num_envs × obs_dim` current observations.
    fn observations(&self) -> &[f32];
    /// `num_envs × num_objectives` rewards of the last step.
    fn rewards(&self) -> &[f32];
    fn terminated(&self) -> &[bool];
    fn truncated(&self) -> &[bool];
    /// The observation environment `i`'s episode ended on at the last step (meaningful only
    /// where `terminated[i] || truncated[i]`).
    fn final_observation(&self, i: usize) -> &[f32];

    /// Moves the episodes finished since the last call into `out`, in environment order.
    fn drain_episodes(&mut self, out: &mut Vec<Episode>);

    /// Turns per-step info recording on or off (off by default: it costs time).
    fn record_step_info(&mut self, on: bool);
    /// `num_envs × spec().step_info.len()` values of the last step, when recording is on.
    fn step_info(&self) -> &[f64];

    /// Everything needed to continue bit for bit after a restart (see [`Env::save_state`]);
    /// `None` when some environment cannot save its state.
    fn save_state(&self) -> Option<Vec<u8>> {
        None
    }

    /// The trainer's env steps so far, told before every rollout, for wrappers whose reward
    /// follows a schedule (the scalarising wrapper's weight warm-up). Ignored by default.
    fn set_training_progress(&mut self, _env_steps: u64) {}

    /// Restores what [`VecEnv::save_state`] wrote.
    fn load_state(&mut self, _bytes: &[u8]) -> Result<(), EnvError> {
        Err(EnvError::Backend(format!(
            "{} cannot restore a saved state",
            self.spec().name
        )))
    }
}

/// The seed environment `index` of a vector env gets when the vector env is reset with `seed`.
/// Distinct, well-mixed seeds for neighbouring indices (SplitMix64 finaliser).
pub fn seed_for_env(seed: u64, index: usize) -> u64 {
    let mut z = seed
        ^ (index as u64)
            .wrapping_add(1)
            .wrapping_mul(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// One environment of a [`NativeVecEnv`] with its running episode statistics.
struct Slot {
    env: Box<dyn Env>,
    returns: Vec<f64>,
    length: usize,
    finished: Option<Episode>,
}

/// Native [`Env`]s stepped in parallel with rayon (or sequentially for cheap envs). Results are
/// written to per-environment slices and episodes gathered in index order, so the outcome does
/// not depend on the number of threads.
pub struct NativeVecEnv {
    spec: EnvSpec,
    slots: Vec<Slot>,
    parallel: bool,
    buf: StepBuffers,
    record_info: bool,
}

impl NativeVecEnv {
    /// `parallel = false` steps the envs on the calling thread: right for envs whose step costs
    /// less than a thread hand-off (pendulum, toys).
    pub fn new(envs: Vec<Box<dyn Env>>, parallel: bool) -> Self {
        assert!(
            !envs.is_empty(),
            "a vector env needs at least one environment"
        );
        let spec = envs[0].spec().clone();
        let buf = StepBuffers::new(&spec, envs.len());
        let m = spec.num_objectives();
        let slots = envs
            .into_iter()
            .map(|env| Slot {
                env,
                returns: vec![0.0; m],
                length: 0,
                finished: None,
            })
            .collect();
        NativeVecEnv {
            buf,
            slots,
            parallel,
            record_info: false,
            spec,
        }
    }

    /// Direct access to environment `i` (for evaluation tools that need the concrete env).
    pub fn env(&self, i: usize) -> &dyn Env {
        self.slots[i].env.as_ref()
    }
}

/// Everything one environment writes during a vector step.
struct StepTarget<'a> {
    slot: &'a mut Slot,
    action: &'a [f32],
    obs: &'a mut [f32],
    final_obs: &'a mut [f32],
    reward: &'a mut [f32],
    terminated: &'a mut bool,
    truncated: &'a mut bool,
    info: &'a mut [f64],
}

fn step_one(t: StepTarget<'_>, index: usize, record_info: bool, n_metrics: usize) {
    let status = t.slot.env.step(t.action, t.obs, t.reward);
    if record_info {
        t.slot.env.step_info(t.info);
    }
    for (acc, r) in t.slot.returns.iter_mut().zip(t.reward.iter()) {
        *acc += *r as f64;
    }
    t.slot.length += 1;
    *t.terminated = status.terminated;
    *t.truncated = status.truncated && !status.terminated;
    if status.done() {
        let mut metrics = vec![0.0; n_metrics];
        t.slot.env.episode_metrics(&mut metrics);
        t.slot.finished = Some(Episode {
            env_index: index,
            returns: std::mem::replace(&mut t.slot.returns, vec![0.0; t.reward.len()]),
            length: std::mem::take(&mut t.slot.length),
            metrics,
            truncated: *t.truncated,
        });
        t.final_obs.copy_from_slice(t.obs);
        t.slot.env.reset(None, t.obs);
    }
}

impl VecEnv for NativeVecEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.slots.len()
    }

    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        let d = self.spec.obs_dim();
        for (i, (slot, obs)) in self
            .slots
            .iter_mut()
            .zip(self.buf.obs.chunks_mut(d))
            .enumerate()
        {
            slot.env.reset(Some(seed_for_env(seed, i)), obs);
            slot.returns.iter_mut().for_each(|r| *r = 0.0);
            slot.length = 0;
            slot.finished = None;
        }
        self.buf.clear_flags();
        Ok(())
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        let (d, m, a) = (
            self.spec.obs_dim(),
            self.spec.num_objectives(),
            self.spec.action_dim(),
        );
        let k = self.spec.step_info.len();
        let n_metrics = self.spec.metrics.len();
        assert_eq!(
            actions.len(),
            self.slots.len() * a,
            "actions buffer has the wrong length"
        );
        let record = self.record_info;
        // Every per-environment buffer is cut into one slice per environment.
        let kk = self.buf.info_stride();
        let buf = &mut self.buf;
        let targets = self
            .slots
            .iter_mut()
            .zip(actions.chunks(a))
            .zip(buf.obs.chunks_mut(d))
            .zip(buf.final_obs.chunks_mut(d))
            .zip(buf.rewards.chunks_mut(m))
            .zip(buf.terminated.iter_mut())
            .zip(buf.truncated.iter_mut())
            .zip(buf.info.chunks_mut(kk))
            .map(
                |(
                    ((((((slot, action), obs), final_obs), reward), terminated), truncated),
                    info,
                )| {
                    StepTarget {
                        slot,
                        action,
                        obs,
                        final_obs,
                        reward,
                        terminated,
                        truncated,
                        info: &mut info[..k],
                    }
                },
            );
        if self.parallel {
            let targets: Vec<StepTarget<'_>> = targets.collect();
            targets
                .into_par_iter()
                .enumerate()
                .for_each(|(i, t)| step_one(t, i, record, n_metrics));
        } else {
            targets
                .enumerate()
                .for_each(|(i, t)| step_one(t, i, record, n_metrics));
        }
        Ok(())
    }

    crate::step_buffer_accessors!(buf);

    fn drain_episodes(&mut self, out: &mut Vec<Episode>) {
        out.extend(self.slots.iter_mut().filter_map(|s| s.finished.take()));
    }

    fn record_step_info(&mut self, on: bool) {
        self.record_info = on;
    }

    fn save_state(&self) -> Option<Vec<u8>> {
        let mut w = StateWriter::new();
        w.f32s(&self.buf.obs);
        for slot in &self.slots {
            w.bytes(&slot.env.save_state()?)
                .f64s(&slot.returns)
                .u64(slot.length as u64);
        }
        Some(w.finish())
    }

    fn load_state(&mut self, bytes: &[u8]) -> Result<(), EnvError> {
        let fail = |e: String| EnvError::Backend(format!("{}: {e}", self.spec.name));
        let mut r = StateReader::new(bytes);
        let obs = r.f32s().map_err(fail)?;
        if obs.len() != self.buf.obs.len() {
            return Err(fail("saved state is for a different number of envs".into()));
        }
        self.buf.obs = obs;
        for slot in &mut self.slots {
            let env_bytes = r.bytes().map_err(fail)?;
            slot.env.load_state(env_bytes).map_err(fail)?;
            slot.returns = r.f64s().map_err(fail)?;
            slot.length = r.u64().map_err(fail)? as usize;
            slot.finished = None;
        }
        r.finish().map_err(fail)
    }
}
