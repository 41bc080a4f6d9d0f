//! [`GymVecEnv`]: Python Gymnasium environments behind the [`VecEnv`] contract.
//!
//! `N` envs are spread over `W` worker processes in contiguous blocks (worker 0 hosts envs
//! `0..n₀`, worker 1 the next `n₁`, …). A step sends every worker its block of actions first and
//! then collects the replies in worker order, so the workers step in parallel and the results
//! land in env order whatever their timing.

use std::collections::VecDeque;
use std::ops::Range;
use std::time::{Duration, Instant};

use se_env::{seed_for_env, EnvError, EnvSpec, Episode, StepBuffers, VecEnv};

use crate::protocol::{self, WorkerSpec};
use crate::worker::Worker;
use crate::{GymConfig, GymError};

/// The least time a worker gets to start (import, build its envs, answer INIT), seconds.
const STARTUP_TIMEOUT_S: u64 = 30;

/// A vector of Python Gymnasium environments driven through worker processes.
///
/// Auto-resets like every [`VecEnv`]: the worker resets an env whose episode ended (unseeded,
/// continuing its random stream) and reports the observation the old episode ended on, which
/// [`VecEnv::final_observation`] returns. Episode metrics are those the env declares in an
/// `episode_metric_names` attribute and reports in `info["episode_metrics"]` (none otherwise);
/// step info (what trajectories record) is what it declares in `step_info_names` and reports
/// in `info["step_info"]` on every step.
///
/// After any error (a worker raised, died, timed out, or returned a non-finite value) the env
/// is unusable: later calls return an error saying so. Dropping it ends every worker.
pub struct GymVecEnv {
    id: String,
    spec: EnvSpec,
    reward_source: String,
    workers: Vec<Worker>,
    /// The envs of each worker.
    blocks: Vec<Range<usize>>,
    timeout: Duration,
    buf: StepBuffers,
    /// Running per-objective returns and lengths of each env's episode.
    returns: Vec<f64>,
    /// The metrics of the episodes that ended at the last step (`num_envs × metrics`).
    metrics: Vec<f64>,
    lengths: Vec<usize>,
    /// Finished episodes not yet drained, per env.
    finished: Vec<VecDeque<Episode>>,
    /// Steps since the last reset (reported with non-finite values).
    steps: u64,
    broken: Option<String>,
}

impl GymVecEnv {
    /// Starts the workers and makes `num_envs` copies of the env `id` (what follows `gym:`:
    /// `Pendulum-v1`, or `module:Id-v0`, which imports `module` first, as `gymnasium.make`
    /// does). The envs still need a [`VecEnv::reset`].
    pub fn new(id: &str, num_envs: usize, cfg: &GymConfig) -> Result<GymVecEnv, GymError> {
        let config_error = |message: String| GymError::Config {
            env_id: id.to_string(),
            message,
        };
        if num_envs == 0 {
            return Err(config_error("num_envs must be at least 1".into()));
        }
        if !(cfg.timeout_s > 0.0 && cfg.timeout_s.is_finite()) {
            return Err(config_error(format!(
                "timeout_s must be a positive number of seconds, got {}",
                cfg.timeout_s
            )));
        }
        let python = cfg.interpreter();
        let sizes = cfg.layout(num_envs);
        let mut blocks = Vec::with_capacity(sizes.len());
        let mut start = 0;
        for size in &sizes {
            blocks.push(start..start + size);
            start += size;
        }

        let mut workers = Vec::with_capacity(sizes.len());
        for index in 0..sizes.len() {
            workers.push(Worker::spawn(&python, &cfg.pythonpath, id, index)?);
        }
        let objectives_from = cfg.objectives_from.as_deref().unwrap_or("auto");
        for (worker, size) in workers.iter_mut().zip(&sizes) {
            let request = serde_json::json!({
                "env_id": id,
                "num_envs": size,
                "kwargs": cfg.env_kwargs,
                "objectives_from": objectives_from,
                "worker": worker.index,
            });
            worker.send(protocol::INIT, |out| {
                out.extend_from_slice(request.to_string().as_bytes())
            })?;
        }
        let timeout = Duration::from_secs_f64(cfg.timeout_s);
        // Starting a worker imports Python packages and builds its envs, which takes seconds on
        // a loaded machine (MetaDrive: several); a short step timeout does not apply to it.
        let init_timeout = timeout.max(Duration::from_secs(STARTUP_TIMEOUT_S));
        let deadline = Instant::now() + init_timeout;
        let mut first: Option<WorkerSpec> = None;
        for worker in &mut workers {
            let body = worker.receive(
                protocol::INIT,
                protocol::SPEC,
                deadline,
                init_timeout.as_secs_f64(),
            )?;
            let spec = WorkerSpec::decode(body)
                .map_err(|detail| worker.protocol_error("answering INIT", detail))?;
            match &first {
                None => first = Some(spec),
                Some(f) if *f != spec => {
                    return Err(config_error(format!(
                        "worker {} made an env whose spaces or objectives differ from worker 0's \
                         ({spec:?} vs {f:?})",
                        worker.index
                    )))
                }
                Some(_) => {}
            }
        }
        let spec = first.expect("at least one worker");
        let mut objectives = spec.objectives;
        if let Some(names) = &cfg.objective_names {
            if names.len() != objectives.len() {
                return Err(config_error(format!(
                    "objective_names gives {} names ({}) but the env has {} objectives ({})",
                    names.len(),
                    names.join(","),
                    objectives.len(),
                    objectives.join(",")
                )));
            }
            objectives = names.clone();
        }
        let env_spec = EnvSpec {
            name: format!("gym:{id}"),
            observation: spec.observation,
            action: spec.action,
            objectives,
            metrics: spec.metrics,
            step_info: spec.step_info,
            max_episode_steps: spec.max_episode_steps,
        };
        let m = env_spec.num_objectives();
        let k = env_spec.metrics.len();
        Ok(GymVecEnv {
            id: id.to_string(),
            reward_source: spec.reward_source,
            workers,
            blocks,
            timeout,
            buf: StepBuffers::new(&env_spec, num_envs),
            returns: vec![0.0; num_envs * m],
            metrics: vec![0.0; num_envs * k],
            lengths: vec![0; num_envs],
            finished: (0..num_envs).map(|_| VecDeque::new()).collect(),
            steps: 0,
            broken: None,
            spec: env_spec,
        })
    }

    /// The env id this was made from (without `gym:`).
    pub fn id(&self) -> &str {
        &self.id
    }

    /// How the workers read the reward vector ("vector reward", "info keys cost,speed", …).
    pub fn reward_source(&self) -> &str {
        &self.reward_source
    }

    /// The number of envs each worker hosts.
    pub fn worker_sizes(&self) -> Vec<usize> {
        self.blocks.iter().map(|b| b.len()).collect()
    }

    /// The process ids of the workers (for tests that check none outlives the env).
    pub fn worker_pids(&self) -> Vec<u32> {
        self.workers.iter().map(Worker::pid).collect()
    }

    /// Runs a plain Python loop of `steps` steps over the envs of worker `w` (no bridge in the
    /// way), each env always stepped with its row of `actions` (one row per env of that
    /// worker), and returns `(seconds, env_steps)`. Leaves those envs in an unspecified state:
    /// reset before stepping again.
    pub fn python_loop_seconds(
        &mut self,
        w: usize,
        steps: u32,
        actions: &[f32],
    ) -> Result<(f64, u64), GymError> {
        self.check_usable()?;
        let result = self.python_loop_inner(w, steps, actions);
        self.poison_on_error(result)
    }

    fn python_loop_inner(
        &mut self,
        w: usize,
        steps: u32,
        actions: &[f32],
    ) -> Result<(f64, u64), GymError> {
        let expected = self.blocks.get(w).map(|b| b.len() * self.spec.action_dim());
        if expected != Some(actions.len()) {
            return Err(GymError::Config {
                env_id: self.id.clone(),
                message: format!(
                    "python loop on worker {w} of {}: got {} action values, expected {expected:?}",
                    self.workers.len(),
                    actions.len()
                ),
            });
        }
        let worker = &mut self.workers[w];
        worker.send(protocol::BENCH, |out| {
            out.extend_from_slice(&steps.to_le_bytes());
            protocol::put_f32s(out, actions);
        })?;
        // The loop itself may take a while: allow the timeout on top of a generous estimate.
        let deadline = Instant::now() + self.timeout * 10;
        let body = worker.receive(
            protocol::BENCH,
            protocol::BENCHED,
            deadline,
            self.timeout.as_secs_f64() * 10.0,
        )?;
        if body.len() != 16 {
            let detail = format!("BENCHED body has {} bytes, expected 16", body.len());
            return Err(worker.protocol_error("answering BENCH", detail));
        }
        let seconds = f64::from_le_bytes(body[..8].try_into().expect("8 bytes"));
        let env_steps = u64::from_le_bytes(body[8..].try_into().expect("8 bytes"));
        Ok((seconds, env_steps))
    }

    fn check_usable(&self) -> Result<(), GymError> {
        match &self.broken {
            Some(first_error) => Err(GymError::Broken {
                env_id: self.id.clone(),
                first_error: first_error.clone(),
            }),
            None => Ok(()),
        }
    }

    /// Remembers the first error: after it the env refuses to continue.
    fn poison_on_error<T>(&mut self, result: Result<T, GymError>) -> Result<T, GymError> {
        if let Err(e) = &result {
            self.broken = Some(e.to_string());
        }
        result
    }

    fn reset_inner(&mut self, seed: u64) -> Result<(), GymError> {
        for (worker, block) in self.workers.iter_mut().zip(&self.blocks) {
            worker.send(protocol::RESET, |out| {
                for i in block.clone() {
                    out.extend_from_slice(&seed_for_env(seed, i).to_le_bytes());
                }
            })?;
        }
        let d = self.spec.obs_dim();
        let deadline = Instant::now() + self.timeout;
        let timeout_s = self.timeout.as_secs_f64();
        for (worker, block) in self.workers.iter_mut().zip(&self.blocks) {
            let body = worker.receive(protocol::RESET, protocol::OBS, deadline, timeout_s)?;
            let rows = &mut self.buf.obs[block.start * d..block.end * d];
            if body.len() != rows.len() * 4 {
                let detail = format!(
                    "OBS body has {} bytes, expected {}",
                    body.len(),
                    rows.len() * 4
                );
                return Err(worker.protocol_error("answering RESET", detail));
            }
            protocol::get_f32s(body, rows);
        }
        self.steps = 0;
        self.check_finite(&self.buf.obs, d, "observation", None)?;
        self.buf.clear_flags();
        self.returns.iter_mut().for_each(|r| *r = 0.0);
        self.lengths.iter_mut().for_each(|l| *l = 0);
        self.finished.iter_mut().for_each(VecDeque::clear);
        Ok(())
    }

    fn step_inner(&mut self, actions: &[f32]) -> Result<(), GymError> {
        let (d, m, a) = (
            self.spec.obs_dim(),
            self.spec.num_objectives(),
            self.spec.action_dim(),
        );
        let n = self.buf.num_envs();
        let n_metrics = self.spec.metrics.len();
        let n_info = self.spec.step_info.len();
        if actions.len() != n * a {
            return Err(GymError::Config {
                env_id: self.id.clone(),
                message: format!(
                    "step got {} action values; {n} envs × {a} action values = {} expected",
                    actions.len(),
                    n * a
                ),
            });
        }
        for (worker, block) in self.workers.iter_mut().zip(&self.blocks) {
            let rows = &actions[block.start * a..block.end * a];
            worker.send(protocol::STEP, |out| protocol::put_f32s(out, rows))?;
        }
        self.steps += 1;
        let deadline = Instant::now() + self.timeout;
        let timeout_s = self.timeout.as_secs_f64();
        for (worker, block) in self.workers.iter_mut().zip(&self.blocks) {
            let body = worker.receive(protocol::STEP, protocol::STEPPED, deadline, timeout_s)?;
            let k = block.len();
            let expected = k * (8 * d + 4 * m + 1 + 8 * n_metrics + 8 * n_info);
            if body.len() != expected {
                let detail = format!("STEPPED body has {} bytes, expected {expected}", body.len());
                return Err(worker.protocol_error("answering STEP", detail));
            }
            let (obs, rest) = body.split_at(4 * k * d);
            let (final_obs, rest) = rest.split_at(4 * k * d);
            let (rewards, rest) = rest.split_at(4 * k * m);
            let (flags, rest) = rest.split_at(k);
            let (metrics, step_info) = rest.split_at(8 * k * n_metrics);
            let buf = &mut self.buf;
            protocol::get_f32s(obs, &mut buf.obs[block.start * d..block.end * d]);
            protocol::get_f32s(
                final_obs,
                &mut buf.final_obs[block.start * d..block.end * d],
            );
            protocol::get_f32s(rewards, &mut buf.rewards[block.start * m..block.end * m]);
            protocol::get_f64s(
                metrics,
                &mut self.metrics[block.start * n_metrics..block.end * n_metrics],
            );
            protocol::get_f64s(
                step_info,
                &mut buf.info[block.start * n_info..block.end * n_info],
            );
            for (i, &flag) in block.clone().zip(flags) {
                buf.terminated[i] = flag & protocol::TERMINATED != 0;
                buf.truncated[i] = flag & protocol::TRUNCATED != 0 && !buf.terminated[i];
            }
        }
        let step = Some(self.steps);
        let buf = &self.buf;
        self.check_finite(&buf.obs, d, "observation", step)?;
        self.check_finite(&buf.rewards, m, "reward", step)?;
        let bad_final = (0..n).find(|&i| {
            (buf.terminated[i] || buf.truncated[i])
                && buf.final_observation(i).iter().any(|v| !v.is_finite())
        });
        if let Some(env) = bad_final {
            return Err(GymError::Env(EnvError::NonFinite {
                env,
                what: "final observation",
                step: self.steps,
            }));
        }
        self.account_episodes(m, n_metrics);
        Ok(())
    }

    /// Adds the last rewards to the running returns and records the episodes that ended.
    fn account_episodes(&mut self, m: usize, n_metrics: usize) {
        let buf = &self.buf;
        for i in 0..buf.num_envs() {
            let returns = &mut self.returns[i * m..(i + 1) * m];
            for (acc, r) in returns.iter_mut().zip(&buf.rewards[i * m..(i + 1) * m]) {
                *acc += *r as f64;
            }
            self.lengths[i] += 1;
            if buf.terminated[i] || buf.truncated[i] {
                self.finished[i].push_back(Episode {
                    env_index: i,
                    returns: returns.to_vec(),
                    length: self.lengths[i],
                    metrics: self.metrics[i * n_metrics..(i + 1) * n_metrics].to_vec(),
                    truncated: buf.truncated[i],
                });
                returns.iter_mut().for_each(|r| *r = 0.0);
                self.lengths[i] = 0;
            }
        }
    }

    /// A [`EnvError::NonFinite`] for the first env whose row of `values` has a NaN or infinity.
    fn check_finite(
        &self,
        values: &[f32],
        width: usize,
        what: &'static str,
        step: Option<u64>,
    ) -> Result<(), GymError> {
        if width == 0 || values.iter().all(|v| v.is_finite()) {
            return Ok(());
        }
        let env = values
            .chunks(width)
            .position(|row| row.iter().any(|v| !v.is_finite()))
            .unwrap_or(0);
        Err(GymError::Env(EnvError::NonFinite {
            env,
            what,
            step: step.unwrap_or(0),
        }))
    }
}

impl VecEnv for GymVecEnv {
    fn spec(&self) -> &EnvSpec {
        &self.spec
    }

    fn num_envs(&self) -> usize {
        self.buf.num_envs()
    }

    fn reset(&mut self, seed: u64) -> Result<(), EnvError> {
        self.check_usable()?;
        let result = self.reset_inner(seed);
        Ok(self.poison_on_error(result)?)
    }

    fn step(&mut self, actions: &[f32]) -> Result<(), EnvError> {
        self.check_usable()?;
        let result = self.step_inner(actions);
        Ok(self.poison_on_error(result)?)
    }

    se_env::step_buffer_accessors!(buf);

    fn drain_episodes(&mut self, out: &mut Vec<Episode>) {
        for queue in &mut self.finished {
            out.extend(queue.drain(..));
        }
    }

    /// The workers always send the step info their envs declare (none for most envs).
    fn record_step_info(&mut self, _on: bool) {}
}

impl Drop for GymVecEnv {
    /// Closes every worker's input first, so they all shut down at once, then reaps each
    /// (killing any that does not exit promptly).
    fn drop(&mut self) {
        for worker in &mut self.workers {
            worker.close_input();
        }
        for worker in &mut self.workers {
            worker.reap_within(Duration::from_millis(1000));
        }
    }
}
