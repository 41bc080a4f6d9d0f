//! Checkpoints: everything a [`Trainer`] needs to continue exactly where it stopped.
//!
//! A checkpoint is a directory `checkpoints/update-<n>/` holding
//! `policy.safetensors` + `policy.json` (the policy and its normalisers — all that evaluation
//! needs), `optimizer.safetensors` (Adam moments), `trainer.json` (counters, random generator,
//! multipliers, recent episodes) and `env.bin` (the environments' state, when they can save
//! it); between an LPPO probe's end and the settle, with `lppo.floored_from_probe`, `probe/`
//! holds the probe's networks as the top level holds the current ones. It is written under a
//! temporary name and renamed into place, then `checkpoints/latest` (written atomically) is
//! pointed at it: a crash at any moment leaves the previous checkpoint intact.

use std::path::{Path, PathBuf};

use se_env::state::RngSnapshot;
use se_env::{Episode, VecEnv};
use se_nn::io::{load_safetensors, save_safetensors, write_atomic};
use serde::{Deserialize, Serialize};

use crate::discounted::DiscountedReturns;
use crate::lagrange::SavedMultipliers;
use crate::mean_action::{MeanActionEnv, MeanActionProgress};
use crate::optimise::Optimisers;
use crate::policy::Policy;
use crate::rollout::HeldNoise;
use crate::state::{Networks, TrainerState};
use crate::trainer::{TrainConfig, Trainer};
use crate::TrainError;

const FORMAT: u32 = 1;

/// JSON form of an episode (NaN metrics become `null`).
#[derive(Serialize, Deserialize)]
struct SavedEpisode {
    env_index: usize,
    returns: Vec<f64>,
    length: usize,
    metrics: Vec<Option<f64>>,
    truncated: bool,
}

/// `trainer.json`: the [`TrainerState`] besides the networks and their optimisers, and what
/// the checkpoint is for.
#[derive(Serialize, Deserialize)]
struct TrainerJson {
    format: u32,
    env: String,
    seed: u64,
    updates: u64,
    env_steps: u64,
    episodes_total: u64,
    wall_s: f64,
    /// The trainer's random generator, an [`RngSnapshot`] (the word position as a decimal
    /// string, as JSON numbers cannot hold 128 bits).
    rng_seed: Vec<u8>,
    rng_stream: u64,
    rng_word_pos: String,
    window: Vec<SavedEpisode>,
    /// LPPO's multipliers (`null` for PPO).
    multipliers: Option<SavedMultipliers>,
    coefficient_history: Vec<Vec<f64>>,
    env_state_saved: bool,
    /// Held exploration noise (`ppo.noise_repeat > 1`).
    #[serde(default)]
    noise: HeldNoise,
    /// LPPO: each env's discounted return of its current episode so far (absent for PPO and
    /// in checkpoints written before it was kept).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    discounted: Option<DiscountedReturns>,
    /// With `lppo.mean_action_estimate` on a continuous action space: the returns of the
    /// mean-action env's episode under way (its state is `mean_env.bin`).
    #[serde(default, skip_serializing_if = "Option::is_none")]
    mean_action_env: Option<MeanActionProgress>,
    /// With `lppo.floored_from_probe`, between the probe's end and the settle: the probe's
    /// networks are kept in `probe/` (policy and optimiser files as at the top level).
    #[serde(default, skip_serializing_if = "std::ops::Not::not")]
    probe_networks_saved: bool,
}

impl SavedEpisode {
    fn new(e: &Episode) -> Self {
        SavedEpisode {
            env_index: e.env_index,
            returns: e.returns.clone(),
            length: e.length,
            metrics: e
                .metrics
                .iter()
                .map(|m| m.is_finite().then_some(*m))
                .collect(),
            truncated: e.truncated,
        }
    }

    fn into_episode(self) -> Episode {
        Episode {
            env_index: self.env_index,
            returns: self.returns,
            length: self.length,
            metrics: self
                .metrics
                .into_iter()
                .map(|m| m.unwrap_or(f64::NAN))
                .collect(),
            truncated: self.truncated,
        }
    }
}

fn io_err(path: &Path, e: impl std::fmt::Display) -> TrainError {
    TrainError::Checkpoint(format!("{}: {e}", path.display()))
}

/// Saves the policy alone (what `eval` needs) into `dir`.
pub fn save_policy(policy: &Policy, dir: &Path) -> Result<(), TrainError> {
    std::fs::create_dir_all(dir).map_err(|e| io_err(dir, e))?;
    let (tensors, meta) = policy.to_parts();
    let p = dir.join("policy.safetensors");
    save_safetensors(&p, &tensors).map_err(|e| io_err(&p, e))?;
    let p = dir.join("policy.json");
    write_atomic(&p, meta.as_bytes()).map_err(|e| io_err(&p, e))
}

/// Loads a policy saved by [`save_policy`] (or a checkpoint directory).
pub fn load_policy(dir: &Path) -> Result<Policy, TrainError> {
    let p = dir.join("policy.safetensors");
    let tensors = load_safetensors(&p).map_err(|e| io_err(&p, e))?;
    let p = dir.join("policy.json");
    let meta = std::fs::read_to_string(&p).map_err(|e| io_err(&p, e))?;
    Policy::from_parts(&tensors, &meta).map_err(|e| io_err(&p, e))
}

/// Saves `policy` (see [`save_policy`]) and its optimisers' state into `dir`.
fn save_networks(policy: &Policy, optimisers: &Optimisers, dir: &Path) -> Result<(), TrainError> {
    save_policy(policy, dir)?;
    let p = dir.join("optimizer.safetensors");
    save_safetensors(&p, &optimisers.tensors()).map_err(|e| io_err(&p, e))
}

/// Reads the optimisers' state [`save_networks`] wrote into `dir` into `optimisers`.
fn load_optimisers(optimisers: &mut Optimisers, dir: &Path) -> Result<(), TrainError> {
    let p = dir.join("optimizer.safetensors");
    let tensors = load_safetensors(&p).map_err(|e| io_err(&p, e))?;
    optimisers.load(&tensors).map_err(|e| io_err(&p, e))
}

/// The directory `checkpoints/latest` points at, if any.
pub fn latest_checkpoint(run_dir: &Path) -> Result<Option<PathBuf>, TrainError> {
    let pointer = run_dir.join("checkpoints").join("latest");
    if !pointer.exists() {
        return Ok(None);
    }
    let name = std::fs::read_to_string(&pointer).map_err(|e| io_err(&pointer, e))?;
    let dir = run_dir.join("checkpoints").join(name.trim());
    if !dir.is_dir() {
        return Err(io_err(
            &pointer,
            format!("points at `{}`, which does not exist", name.trim()),
        ));
    }
    Ok(Some(dir))
}

impl Trainer {
    /// Writes a checkpoint under `run_dir/checkpoints/` and points `latest` at it. Keeps the
    /// previous checkpoint and removes older ones.
    pub fn save_checkpoint(&self, run_dir: &Path) -> Result<PathBuf, TrainError> {
        let state: &TrainerState = self.state();
        let root = run_dir.join("checkpoints");
        let name = format!("update-{:06}", state.updates);
        let tmp = root.join(format!("{name}.tmp"));
        let dir = root.join(&name);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        }
        save_networks(&state.policy, &state.optimisers, &tmp)?;
        if let Some(kept) = &state.probe_networks {
            save_networks(&kept.policy, &kept.optimisers, &tmp.join("probe"))?;
        }
        let env_state = self.env().save_state();
        if let Some(bytes) = &env_state {
            let p = tmp.join("env.bin");
            write_atomic(&p, bytes).map_err(|e| io_err(&p, e))?;
        }
        let mean_action = self.mean_action_env().and_then(MeanActionEnv::save);
        if let Some((bytes, _)) = &mean_action {
            let p = tmp.join("mean_env.bin");
            write_atomic(&p, bytes).map_err(|e| io_err(&p, e))?;
        }
        let rng = RngSnapshot::of(&state.rng);
        let json = TrainerJson {
            format: FORMAT,
            env: self.spec().name.clone(),
            seed: self.config().seed,
            updates: state.updates,
            env_steps: state.env_steps,
            episodes_total: state.window.total,
            wall_s: state.wall_s,
            rng_seed: rng.seed.to_vec(),
            rng_stream: rng.stream,
            rng_word_pos: rng.word_pos.to_string(),
            window: state.window.episodes().map(SavedEpisode::new).collect(),
            multipliers: state.multipliers.as_ref().map(|m| m.saved()),
            coefficient_history: state.coefficient_history.clone(),
            env_state_saved: env_state.is_some(),
            noise: state.noise.clone(),
            discounted: state.discounted.clone(),
            mean_action_env: mean_action.map(|(_, progress)| progress),
            probe_networks_saved: state.probe_networks.is_some(),
        };
        let p = tmp.join("trainer.json");
        let text = serde_json::to_vec_pretty(&json).map_err(|e| io_err(&p, e))?;
        write_atomic(&p, &text).map_err(|e| io_err(&p, e))?;
        if dir.exists() {
            std::fs::remove_dir_all(&dir).map_err(|e| io_err(&dir, e))?;
        }
        std::fs::rename(&tmp, &dir).map_err(|e| io_err(&dir, e))?;
        let previous = latest_checkpoint(run_dir).ok().flatten();
        let pointer = root.join("latest");
        write_atomic(&pointer, name.as_bytes()).map_err(|e| io_err(&pointer, e))?;
        // Keep the new checkpoint and the one before it.
        if let Ok(entries) = std::fs::read_dir(&root) {
            for entry in entries.flatten() {
                let path = entry.path();
                let keep = path == dir || Some(&path) == previous.as_ref();
                let is_ckpt = entry.file_name().to_string_lossy().starts_with("update-");
                if is_ckpt && !keep && path.is_dir() {
                    let _ = std::fs::remove_dir_all(&path);
                }
            }
        }
        Ok(dir)
    }

    /// Fine-tuning: replaces this fresh trainer's policy — actor, critics and observation and
    /// value normalisers — with the one saved in `dir` (a checkpoint or a run's `policy/`), on
    /// any env with the same observation and action spaces and number of objectives. With
    /// `optimiser`, the Adam moments of `dir/optimizer.safetensors` (a checkpoint) come too;
    /// without, the optimisers start afresh. Counters, generator and multipliers stay new.
    pub fn init_from(&mut self, dir: &Path, optimiser: bool) -> Result<(), TrainError> {
        let policy = load_policy(dir)?;
        let spec = self.spec();
        if policy.obs_dim() != spec.obs_dim()
            || policy.action_space != spec.action
            || policy.objectives() != spec.num_objectives()
        {
            return Err(io_err(
                dir,
                format!(
                    "the policy (obs {} values, actions {:?}, {} objectives) does not fit {} (obs {} values, actions {:?}, {} objectives)",
                    policy.obs_dim(),
                    policy.action_space,
                    policy.objectives(),
                    spec.name,
                    spec.obs_dim(),
                    spec.action,
                    spec.num_objectives()
                ),
            ));
        }
        let state = self.state_mut();
        state.optimisers = Optimisers::for_policy(&policy);
        if optimiser {
            load_optimisers(&mut state.optimisers, dir)?;
        }
        state.policy = policy;
        Ok(())
    }

    /// Rebuilds a trainer from the checkpoint in `dir`. The envs are restored exactly when
    /// they saved their state; otherwise they are reset (and `exact_env` in the result is false).
    pub fn resume(
        cfg: TrainConfig,
        env: Box<dyn VecEnv>,
        dir: &Path,
    ) -> Result<(Trainer, bool), TrainError> {
        let p = dir.join("trainer.json");
        let text = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
        let saved: TrainerJson = serde_json::from_slice(&text)
            .map_err(|e| io_err(&p, format!("corrupt checkpoint: {e}")))?;
        if saved.format != FORMAT {
            return Err(io_err(
                &p,
                format!("checkpoint format {} is not {FORMAT}", saved.format),
            ));
        }
        if saved.env != env.spec().name {
            return Err(io_err(
                &p,
                format!(
                    "checkpoint is for env `{}`, not `{}`",
                    saved.env,
                    env.spec().name
                ),
            ));
        }
        let mut t = Trainer::new(cfg, env)?;
        let policy = load_policy(dir)?;
        if policy.obs_dim() != t.spec().obs_dim()
            || policy.objectives() != t.spec().num_objectives()
        {
            return Err(io_err(
                dir,
                "checkpoint policy does not fit this env's spaces",
            ));
        }
        let seed = t.config().seed;
        let num_envs = t.config().ppo.num_envs;
        let state = t.state_mut();
        state.policy = policy;
        load_optimisers(&mut state.optimisers, dir)?;
        if saved.probe_networks_saved {
            let probe = dir.join("probe");
            let policy = load_policy(&probe)?;
            let mut optimisers = Optimisers::for_policy(&policy);
            load_optimisers(&mut optimisers, &probe)?;
            state.probe_networks = Some(Box::new(Networks { policy, optimisers }));
        }
        let rng = RngSnapshot {
            seed: saved
                .rng_seed
                .as_slice()
                .try_into()
                .map_err(|_| io_err(&p, "random generator seed must be 32 bytes"))?,
            stream: saved.rng_stream,
            word_pos: saved.rng_word_pos.parse().map_err(|e| io_err(&p, e))?,
        };
        state.rng = rng.restore();
        state.updates = saved.updates;
        state.env_steps = saved.env_steps;
        state.wall_s = saved.wall_s;
        for e in saved.window {
            state.window.push(e.into_episode());
        }
        state.window.total = saved.episodes_total;
        if let Some(multipliers) = state.multipliers.as_mut() {
            let record = saved
                .multipliers
                .ok_or_else(|| io_err(dir, "checkpoint has no multipliers (was it a PPO run?)"))?;
            multipliers
                .restore(&record)
                .map_err(|e| io_err(&dir.join("trainer.json"), e))?;
            state.coefficient_history = saved.coefficient_history;
        }
        if let Some(d) = state.discounted.as_mut() {
            let (n, m) = (num_envs, state.policy.objectives());
            *d = match saved.discounted {
                Some(s) if s.fits(n, m) => s,
                // Episodes under way began before any record of their sums.
                _ => DiscountedReturns::mid_episode(n, m),
            };
        }
        if saved.noise.values.len() == state.noise.values.len()
            && saved.noise.age.len() == state.noise.age.len()
        {
            state.noise = saved.noise;
        }
        if let Some(progress) = saved.mean_action_env {
            let p = dir.join("mean_env.bin");
            let bytes = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
            t.mean_action_saved = Some((bytes, progress));
        }
        let state = t.state_mut();
        let updates = state.updates;
        let mut exact = false;
        if saved.env_state_saved {
            let p = dir.join("env.bin");
            let bytes = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
            t.env_mut().load_state(&bytes).map_err(|e| io_err(&p, e))?;
            exact = true;
        } else {
            t.env_mut()
                .reset(seed.wrapping_add(updates))
                .map_err(TrainError::Env)?;
            // Fresh episodes draw fresh noise and start their discounted sums.
            let state = t.state_mut();
            state.noise.age.iter_mut().for_each(|a| *a = 0);
            let m = state.policy.objectives();
            if let Some(d) = state.discounted.as_mut() {
                *d = DiscountedReturns::new(num_envs, m);
            }
        }
        Ok((t, exact))
    }
}
