//! Checkpoints: everything a [`Trainer`] needs to continue exactly where it stopped.
//!
//! A checkpoint is a directory `checkpoints/update-<n>/` holding
//! `policy.safetensors` + `policy.json` (the policy and its normalisers — all that evaluation
//! needs), `optimizer.safetensors` (Adam moments), `trainer.json` (counters, random generator,
//! multipliers, recent episodes) and `env.bin` (the environments' state, when they can save
//! it). It is written under a temporary name and renamed into place, then
//! `checkpoints/latest` (written atomically) is pointed at it: a crash at any moment leaves
//! the previous checkpoint intact.

use std::path::{Path, PathBuf};

use rand_chacha::ChaCha8Rng;
use se_env::{Episode, VecEnv};
use se_nn::io::{load_safetensors, save_safetensors, write_atomic};
use serde::{Deserialize, Serialize};

use crate::lagrange::Multipliers;
use crate::policy::Policy;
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

#[derive(Serialize, Deserialize)]
struct TrainerState {
    format: u32,
    env: String,
    seed: u64,
    updates: u64,
    env_steps: u64,
    episodes_total: u64,
    wall_s: f64,
    rng_seed: Vec<u8>,
    rng_stream: u64,
    rng_word_pos: String,
    window: Vec<SavedEpisode>,
    multipliers: Option<Multipliers>,
    coefficient_history: Vec<Vec<f64>>,
    env_state_saved: bool,
    /// Held exploration noise (`ppo.noise_repeat > 1`).
    #[serde(default)]
    noise: crate::trainer::HeldNoise,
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
        let root = run_dir.join("checkpoints");
        let name = format!("update-{:06}", self.updates);
        let tmp = root.join(format!("{name}.tmp"));
        let dir = root.join(&name);
        if tmp.exists() {
            std::fs::remove_dir_all(&tmp).map_err(|e| io_err(&tmp, e))?;
        }
        save_policy(&self.policy, &tmp)?;
        let mut opt = self.opt.actor.tensors("actor.");
        opt.extend(self.opt.log_std.tensors("log_std."));
        for (k, a) in self.opt.critics.iter().enumerate() {
            opt.extend(a.tensors(&format!("critic{k}.")));
        }
        let p = tmp.join("optimizer.safetensors");
        save_safetensors(&p, &opt).map_err(|e| io_err(&p, e))?;
        let env_state = self.env.save_state();
        if let Some(bytes) = &env_state {
            let p = tmp.join("env.bin");
            write_atomic(&p, bytes).map_err(|e| io_err(&p, e))?;
        }
        let state = TrainerState {
            format: FORMAT,
            env: self.spec.name.clone(),
            seed: self.cfg.seed,
            updates: self.updates,
            env_steps: self.env_steps,
            episodes_total: self.window.total,
            wall_s: self.wall_s,
            rng_seed: self.rng.get_seed().to_vec(),
            rng_stream: self.rng.get_stream(),
            rng_word_pos: self.rng.get_word_pos().to_string(),
            window: self
                .window
                .episodes()
                .map(|e| SavedEpisode {
                    env_index: e.env_index,
                    returns: e.returns.clone(),
                    length: e.length,
                    metrics: e
                        .metrics
                        .iter()
                        .map(|m| m.is_finite().then_some(*m))
                        .collect(),
                    truncated: e.truncated,
                })
                .collect(),
            multipliers: self.lex.as_ref().map(|l| l.multipliers.clone()),
            coefficient_history: self
                .lex
                .as_ref()
                .map(|l| l.history.clone())
                .unwrap_or_default(),
            env_state_saved: env_state.is_some(),
            noise: self.noise.clone(),
        };
        let p = tmp.join("trainer.json");
        let json = serde_json::to_vec_pretty(&state).map_err(|e| io_err(&p, e))?;
        write_atomic(&p, &json).map_err(|e| io_err(&p, e))?;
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

    /// Rebuilds a trainer from the checkpoint in `dir`. The envs are restored exactly when
    /// they saved their state; otherwise they are reset (and `exact_env` in the result is false).
    pub fn resume(
        cfg: TrainConfig,
        env: Box<dyn VecEnv>,
        dir: &Path,
    ) -> Result<(Trainer, bool), TrainError> {
        let p = dir.join("trainer.json");
        let text = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
        let state: TrainerState = serde_json::from_slice(&text)
            .map_err(|e| io_err(&p, format!("corrupt checkpoint: {e}")))?;
        if state.format != FORMAT {
            return Err(io_err(
                &p,
                format!("checkpoint format {} is not {FORMAT}", state.format),
            ));
        }
        if state.env != env.spec().name {
            return Err(io_err(
                &p,
                format!(
                    "checkpoint is for env `{}`, not `{}`",
                    state.env,
                    env.spec().name
                ),
            ));
        }
        let mut t = Trainer::new(cfg, env)?;
        t.policy = load_policy(dir)?;
        if t.policy.obs_dim() != t.spec.obs_dim()
            || t.policy.objectives() != t.spec.num_objectives()
        {
            return Err(io_err(
                dir,
                "checkpoint policy does not fit this env's spaces",
            ));
        }
        let p = dir.join("optimizer.safetensors");
        let opt = load_safetensors(&p).map_err(|e| io_err(&p, e))?;
        let nn = |e: se_nn::NnError| io_err(&p, e);
        t.opt.actor.load(&opt, "actor.").map_err(nn)?;
        t.opt.log_std.load(&opt, "log_std.").map_err(nn)?;
        for (k, a) in t.opt.critics.iter_mut().enumerate() {
            a.load(&opt, &format!("critic{k}.")).map_err(nn)?;
        }
        let seed: [u8; 32] = state
            .rng_seed
            .as_slice()
            .try_into()
            .map_err(|_| io_err(&p, "random generator seed must be 32 bytes"))?;
        let mut rng = <ChaCha8Rng as rand::SeedableRng>::from_seed(seed);
        rng.set_stream(state.rng_stream);
        rng.set_word_pos(state.rng_word_pos.parse().map_err(|e| io_err(&p, e))?);
        t.rng = rng;
        t.updates = state.updates;
        t.env_steps = state.env_steps;
        t.wall_s = state.wall_s;
        for e in state.window {
            t.window.push(Episode {
                env_index: e.env_index,
                returns: e.returns,
                length: e.length,
                metrics: e
                    .metrics
                    .into_iter()
                    .map(|m| m.unwrap_or(f64::NAN))
                    .collect(),
                truncated: e.truncated,
            });
        }
        t.window.total = state.episodes_total;
        if let Some(lex) = &mut t.lex {
            lex.multipliers = state
                .multipliers
                .ok_or_else(|| io_err(dir, "checkpoint has no multipliers (was it a PPO run?)"))?;
            lex.history = state.coefficient_history;
        }
        if state.noise.values.len() == t.noise.values.len()
            && state.noise.age.len() == t.noise.age.len()
        {
            t.noise = state.noise;
        }
        let mut exact = false;
        if state.env_state_saved {
            let p = dir.join("env.bin");
            let bytes = std::fs::read(&p).map_err(|e| io_err(&p, e))?;
            t.env.load_state(&bytes).map_err(|e| io_err(&p, e))?;
            exact = true;
        } else {
            t.env
                .reset(t.cfg.seed.wrapping_add(t.updates))
                .map_err(TrainError::Env)?;
            // Fresh episodes draw fresh noise.
            t.noise.age.iter_mut().for_each(|a| *a = 0);
        }
        Ok((t, exact))
    }
}
