//! The Ray executor: every stage job a task of a Ray cluster (docs/cluster.md).
//!
//! [`Ray::connect`] starts the driver, `python/safe_embed/ray_driver.py` (compiled into this
//! binary and run as `python -c`), one per experiment, and talks to it in JSON lines over its
//! stdin and stdout, as the Gymnasium bridge talks to its workers. The driver joins the
//! cluster, says how many CPUs it has and whether every node sees the experiment directory,
//! then runs each submitted job as a task asking for [`CpuShare`] of the job's cores. A task
//! runs `safe-embed job` — this same binary, shipped
//! to the nodes through Ray's object store unless `[executor] binary` names its path there —
//! on the job's [`JobSpec`], so a job does on a node exactly what [`super::Local`] does here.
//!
//! * Shared directory: the task works in the experiment directory in place.
//! * No shared directory: the driver packs what the job reads (its run directory as it is —
//!   a checkpoint to resume from, a finished run to reuse — and the run it evaluates or starts
//!   from) into the task; the task works in a scratch directory and returns the job's
//!   directory packed; the driver puts it in place (a run the job moved aside is moved aside
//!   here too). Paths are the same relative ones on both sides.
//! * Ctrl-C / SIGTERM: the first `stop` asks every task to stop its training at a checkpoint
//!   (shipped back without a shared directory) and the job ends with
//!   [`crate::stage::Interrupted`]; queued tasks return at once. A second signal ends this
//!   process, the driver dies with it (`se_gym::spawn`), and Ray ends the tasks of a driver
//!   that is gone; the binary a task started dies with its task.
//! * A task whose worker or node dies is retried by Ray (`max_retries`), and resumes from the
//!   last checkpoint it can see. A job that fails is reported with its node and directory.

use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::path::{Component, Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::mpsc::{self, RecvTimeoutError};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

use anyhow::{anyhow, bail, Context, Result};
use serde::Deserialize;
use serde_json::{json, Value};

use super::settings::RaySettings;
use super::spec::{JobOutput, JobSpec};
use super::{EvaluateJob, Executor, StageContext, TrainJob};
use crate::eval_stage::EvaluationRecord;
use crate::stage::{Interrupted, StageRun};

/// The driver's source.
pub const DRIVER_SOURCE: &str = include_str!("../../../../python/safe_embed/ray_driver.py");

/// How long joining the cluster may take.
const CONNECT_TIMEOUT: Duration = Duration::from_secs(180);

/// How many jobs run at once on the cluster and what each asks Ray for: the local pool's rule
/// (`ExperimentConfig::jobs`: as many as there are cores, and never fewer than the jobs the
/// experiment wants side by side — a stage's seeds, which then finish together) applied to
/// the cluster's CPUs.
///
/// With at least as many CPUs as that, each job asks for its cores. With fewer (a small
/// cluster, e.g. two 1-CPU nodes and three seeds), the schedule still starts them side by side
/// and each asks for `share` = 1 / ⌈limit / CPUs⌉ of a CPU per core — a whole fraction, so a
/// node of c CPUs takes c / share jobs and the cluster has room for every one the schedule
/// starts; Ray still picks the node of each. Ray's CPUs are a count for placing tasks, not a
/// pinning: the jobs of a node share its cores as the threads of the local pool share this
/// machine's.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CpuShare {
    /// Cores' worth of jobs the schedule runs at once.
    pub limit: usize,
    /// CPUs a job asks for per core it keeps busy (1, or 1/k).
    pub share: f64,
}

impl CpuShare {
    /// For a cluster of `cpus` CPUs and an experiment that wants `side_by_side` jobs at once.
    pub fn new(cpus: usize, side_by_side: usize) -> CpuShare {
        let cpus = cpus.max(1);
        let limit = cpus.max(side_by_side);
        CpuShare {
            limit,
            share: 1.0 / limit.div_ceil(cpus) as f64,
        }
    }

    /// Ray's `num_cpus` for a job of `cores` cores: below 1 a fraction (Ray counts them to
    /// 1e-4), from 1 on a whole number (Ray refuses fractions above 1).
    pub fn request(&self, cores: usize) -> f64 {
        let r = cores as f64 * self.share;
        if r <= 1.0 {
            r
        } else {
            r.ceil()
        }
    }
}

/// A node of the cluster, as the driver saw it at the start.
#[derive(Clone, Debug, Deserialize)]
pub struct Node {
    pub name: String,
    pub cpus: f64,
    /// Whether it sees the experiment directory (None: not asked).
    pub sees_dir: Option<bool>,
}

/// What the driver says.
#[derive(Debug, Deserialize)]
#[serde(tag = "event", rename_all = "snake_case")]
enum Event {
    Ready {
        cpus: f64,
        nodes: Vec<Node>,
        ray: String,
    },
    Error {
        error: String,
    },
    Done {
        id: u64,
        node: String,
        output: Value,
    },
    Stopped {
        id: u64,
        node: String,
    },
    Failed {
        id: u64,
        node: String,
        error: String,
    },
    Note {
        message: String,
    },
}

type Waiting = Arc<Mutex<HashMap<u64, mpsc::Sender<Event>>>>;

/// Runs jobs as tasks of a Ray cluster (see the module doc).
pub struct Ray {
    stdin: Mutex<Option<ChildStdin>>,
    child: Mutex<Child>,
    waiting: Waiting,
    /// Set when the driver's output ended: every job still waiting is told.
    gone: Arc<AtomicBool>,
    next_id: AtomicU64,
    stop_sent: AtomicBool,
    cpus: usize,
    cpu_share: CpuShare,
    largest_node: f64,
    ship: bool,
    cwd: PathBuf,
    pub nodes: Vec<Node>,
    pub ray_version: String,
}

impl Ray {
    /// Starts the driver, joins the cluster of `settings` and decides whether the nodes share
    /// `experiment_dir` (which must exist: its own nodes are asked whether they see it).
    /// `side_by_side` is how many jobs the experiment wants at once (its seeds; [`CpuShare`]).
    pub fn connect(
        settings: &RaySettings,
        experiment_dir: &Path,
        side_by_side: usize,
    ) -> Result<Ray> {
        let cwd = std::env::current_dir().context("the current directory")?;
        let binary = match &settings.binary {
            Some(path) => path.clone(),
            None => std::env::current_exe()
                .context("this binary's path (to ship it to the nodes)")?
                .display()
                .to_string(),
        };
        let probe = cwd.join(experiment_dir);
        let mut command = Command::new(&settings.python);
        command
            .arg("-c")
            .arg(DRIVER_SOURCE)
            .arg("--address")
            .arg(&settings.address)
            .arg("--binary")
            .arg(&binary)
            .arg("--max-retries")
            .arg(settings.max_retries.to_string())
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::inherit());
        if settings.binary.is_none() {
            command.arg("--ship-binary");
        }
        if settings.shared_dir != Some(false) {
            command.arg("--probe-dir").arg(&probe);
        }
        let mut child = se_gym::spawn::spawn_tied(command).with_context(|| {
            format!(
                "cannot start `{}` for the Ray driver (set SAFE_EMBED_RAY_PYTHON or `[executor] python` to a Python with ray)",
                settings.python
            )
        })?;
        let stdin = child.stdin.take().expect("piped stdin");
        let stdout = child.stdout.take().expect("piped stdout");
        let waiting: Waiting = Arc::default();
        let gone = Arc::new(AtomicBool::new(false));
        let (first_tx, first_rx) = mpsc::channel();
        {
            let waiting = waiting.clone();
            let gone = gone.clone();
            std::thread::Builder::new()
                .name("se-ray-driver".into())
                .spawn(move || read_events(stdout, first_tx, waiting, gone))
                .context("cannot start the Ray driver's reader")?;
        }
        let ready = match first_rx.recv_timeout(CONNECT_TIMEOUT) {
            Ok(event) => event,
            Err(_) => {
                let _ = child.kill();
                bail!(
                    "the Ray driver did not join the cluster at `{}` within {} s",
                    settings.address,
                    CONNECT_TIMEOUT.as_secs()
                );
            }
        };
        let (cpus, nodes, ray) = match ready {
            Event::Ready { cpus, nodes, ray } => (cpus, nodes, ray),
            Event::Error { error } => {
                let _ = child.wait();
                bail!("the Ray executor: {error}");
            }
            other => bail!("the Ray driver began with {other:?} instead of `ready`"),
        };
        let blind: Vec<&str> = nodes
            .iter()
            .filter(|n| n.sees_dir == Some(false))
            .map(|n| n.name.as_str())
            .collect();
        let ship = match settings.shared_dir {
            Some(false) => true,
            Some(true) if !blind.is_empty() => bail!(
                "shared_dir = true, but node(s) {} do not see {}: use a directory every node mounts, or --ray-shared-dir no",
                blind.join(", "),
                probe.display()
            ),
            Some(true) => false,
            None => !blind.is_empty(),
        };
        let largest_node = nodes.iter().map(|n| n.cpus).fold(0.0, f64::max);
        let cpus = (cpus.floor() as usize).max(1);
        Ok(Ray {
            stdin: Mutex::new(Some(stdin)),
            child: Mutex::new(child),
            waiting,
            gone,
            next_id: AtomicU64::new(0),
            stop_sent: AtomicBool::new(false),
            cpus,
            cpu_share: CpuShare::new(cpus, side_by_side),
            largest_node,
            ship,
            cwd,
            nodes,
            ray_version: ray,
        })
    }

    /// Whether run directories travel with the tasks (no shared directory).
    pub fn ships_directories(&self) -> bool {
        self.ship
    }

    /// One line about the cluster, for the user.
    pub fn describe(&self) -> String {
        let at_once = if self.cpu_share.share < 1.0 {
            format!(
                "{} jobs at once, {} CPU each",
                self.cpu_share.limit, self.cpu_share.share
            )
        } else {
            format!("{} jobs at once", self.cpu_share.limit)
        };
        format!(
            "Ray {}: {} node(s), {} CPUs, {at_once}; {}",
            self.ray_version,
            self.nodes.len(),
            self.cpus,
            if self.ship {
                "run directories travel with the tasks (no shared directory)"
            } else {
                "the experiment directory is shared"
            }
        )
    }

    fn send(&self, message: &Value) -> Result<()> {
        let mut stdin = self.stdin.lock().expect("the driver's stdin");
        let pipe = stdin
            .as_mut()
            .ok_or_else(|| anyhow!("the Ray driver is closed"))?;
        writeln!(pipe, "{message}")
            .and_then(|()| pipe.flush())
            .context("the Ray driver has stopped")
    }

    /// Runs `spec` as a task of `cores` cores (asking Ray for [`CpuShare::request`] CPUs);
    /// `reads` and `writes` are the directories it reads and writes (shipped when there is no
    /// shared directory).
    fn run(
        &self,
        mut spec: JobSpec,
        cores: usize,
        label: &str,
        reads: &[&Path],
        writes: &Path,
        ctx: &StageContext,
    ) -> Result<JobOutput> {
        let cpus = self.cpu_share.request(cores);
        if cpus > self.largest_node {
            bail!(
                "{label} needs {cpus} CPUs, but the largest node of the Ray cluster has {}",
                self.largest_node
            );
        }
        let ship = if self.ship {
            spec.map_paths(|p| remote_path(p));
            let pair = |p: &Path| json!([self.cwd.join(p), remote_path(p)]);
            json!({
                "reads": reads.iter().filter(|p| p.exists()).map(|p| pair(p)).collect::<Vec<_>>(),
                "writes": pair(writes),
            })
        } else {
            Value::Null
        };
        let id = self.next_id.fetch_add(1, Ordering::SeqCst);
        let (tx, rx) = mpsc::channel();
        self.waiting.lock().expect("waiting jobs").insert(id, tx);
        let start = Instant::now();
        self.send(&json!({
            "op": "submit",
            "id": id,
            "cpus": cpus,
            "label": label,
            "dir": writes,
            "spec": spec,
            "cwd": self.cwd,
            "ship": ship,
        }))?;
        loop {
            if ctx
                .interrupt_flag()
                .is_some_and(|f| f.load(Ordering::SeqCst))
                && !self.stop_sent.swap(true, Ordering::SeqCst)
            {
                let _ = self.send(&json!({"op": "stop"}));
            }
            match rx.recv_timeout(Duration::from_millis(200)) {
                Ok(Event::Done { node, output, .. }) => {
                    let output: JobOutput = serde_json::from_value(output)
                        .with_context(|| format!("{label}: the job's answer from {node}"))?;
                    ctx.say(&format!(
                        "{label}: done on {node} in {:.0} s",
                        start.elapsed().as_secs_f64()
                    ));
                    return Ok(output);
                }
                Ok(Event::Stopped { node, .. }) => {
                    ctx.say(&format!("{label}: stopped on {node}"));
                    return Err(anyhow!(Interrupted));
                }
                Ok(Event::Failed { node, error, .. }) => bail!(
                    "{label} failed on {node} (run directory {}): {error}",
                    writes.display()
                ),
                Ok(Event::Note { message }) => ctx.say(&format!("{label}: {message}")),
                Ok(other) => bail!("{label}: unexpected answer from the Ray driver: {other:?}"),
                Err(RecvTimeoutError::Timeout) => {
                    if self.gone.load(Ordering::SeqCst)
                        && !self.waiting.lock().expect("waiting").contains_key(&id)
                    {
                        bail!("{label}: the Ray driver ended before the job did");
                    }
                }
                Err(RecvTimeoutError::Disconnected) => {
                    bail!(
                        "{label}: the Ray driver ended before the job did (run directory {})",
                        writes.display()
                    )
                }
            }
        }
    }
}

/// A path as the task sees it in its scratch directory: the same relative path, an absolute
/// one under the scratch directory's `root/`.
fn remote_path(p: &Path) -> PathBuf {
    if p.is_relative() {
        return p.to_path_buf();
    }
    let mut r = PathBuf::from("root");
    r.extend(p.components().filter(|c| matches!(c, Component::Normal(_))));
    r
}

/// Hands the driver's events to the jobs waiting for them; the first one (`ready` or
/// `error`) to `first`. When the driver's output ends, every waiting job is let go.
fn read_events(
    stdout: std::process::ChildStdout,
    first: mpsc::Sender<Event>,
    waiting: Waiting,
    gone: Arc<AtomicBool>,
) {
    let mut first = Some(first);
    for line in BufReader::new(stdout).lines() {
        let Ok(line) = line else { break };
        let event = match serde_json::from_str::<Event>(&line) {
            Ok(e) => e,
            Err(e) => {
                eprintln!("ray driver: unreadable line ({e}): {line}");
                continue;
            }
        };
        let id = match &event {
            Event::Done { id, .. } | Event::Stopped { id, .. } | Event::Failed { id, .. } => {
                Some(*id)
            }
            _ => None,
        };
        match (id, &event) {
            (Some(id), _) => {
                if let Some(tx) = waiting.lock().expect("waiting").remove(&id) {
                    let _ = tx.send(event);
                }
            }
            (None, Event::Note { message }) => eprintln!("ray: {message}"),
            (None, _) => {
                if let Some(tx) = first.take() {
                    let _ = tx.send(event);
                }
            }
        }
    }
    gone.store(true, Ordering::SeqCst);
    // Dropping the senders wakes every waiting job with `Disconnected`.
    waiting.lock().expect("waiting").clear();
}

impl Executor for Ray {
    fn train(&self, job: &TrainJob, ctx: &StageContext) -> Result<StageRun> {
        let mut reads = vec![job.dir.as_path()];
        if let Some(init) = &job.init_from {
            reads.push(&init.run_dir);
        }
        let output = self.run(
            JobSpec::train(job),
            job.cores(),
            &job.label,
            &reads,
            &job.dir,
            ctx,
        )?;
        match output {
            JobOutput::Train {
                summary,
                reused,
                reevaluated,
            } => {
                if let Some(overall) = &ctx.overall {
                    overall.inc(summary.env_steps);
                }
                Ok(StageRun {
                    dir: job.dir.clone(),
                    summary: *summary,
                    reused,
                    reevaluated,
                })
            }
            other => bail!("{}: a training answered {other:?}", job.label),
        }
    }

    fn evaluate(&self, job: &EvaluateJob, ctx: &StageContext) -> Result<(EvaluationRecord, bool)> {
        let label = format!("evaluation of {} on {}", job.run_dir.display(), job.env);
        let output = self.run(
            JobSpec::evaluate(job),
            job.cores()?,
            &label,
            &[job.run_dir.as_path(), job.out.as_path()],
            &job.out,
            ctx,
        )?;
        match output {
            JobOutput::Evaluate { record, reused } => Ok((*record, reused)),
            other => bail!("{label}: an evaluation answered {other:?}"),
        }
    }

    fn capacity(&self) -> Option<usize> {
        Some(self.cpu_share.limit)
    }
}

impl Drop for Ray {
    /// Closing the driver's stdin cancels whatever is still running; the driver then exits.
    fn drop(&mut self) {
        self.stdin.lock().expect("stdin").take();
        let mut child = self.child.lock().expect("child");
        let deadline = Instant::now() + Duration::from_secs(30);
        while Instant::now() < deadline {
            if let Ok(Some(_)) = child.try_wait() {
                return;
            }
            std::thread::sleep(Duration::from_millis(50));
        }
        let _ = child.kill();
        let _ = child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::CpuShare;

    #[test]
    fn a_small_cluster_runs_a_stages_seeds_side_by_side_as_the_local_pool_does() {
        // Two 1-CPU nodes, three seeds: three at once, half a CPU each, so both nodes have
        // room (2 + 1) for the three the schedule starts.
        let two_nodes = CpuShare::new(2, 3);
        assert_eq!(
            two_nodes,
            CpuShare {
                limit: 3,
                share: 0.5
            }
        );
        assert_eq!(two_nodes.request(1), 0.5);
        assert!(two_nodes.limit as f64 * two_nodes.request(1) <= 2.0);
        // A 4-env Python job asks for whole CPUs above one.
        assert_eq!(two_nodes.request(4), 2.0);
        assert_eq!(CpuShare::new(2, 3).request(3), 2.0);
        // Five seeds on two CPUs: a third of a CPU each; room for 6 ≥ 5.
        let five = CpuShare::new(2, 5);
        assert_eq!(five.limit, 5);
        assert!((five.request(1) - 1.0 / 3.0).abs() < 1e-12);
        // A cluster with a CPU for every seed: a CPU per core, as many at once as CPUs.
        for (cpus, seeds) in [(3, 3), (64, 3), (4, 1)] {
            let s = CpuShare::new(cpus, seeds);
            assert_eq!((s.limit, s.share, s.request(2)), (cpus, 1.0, 2.0));
        }
        // No CPU reported (a cluster still starting): one at a time rather than none.
        assert_eq!(CpuShare::new(0, 1).limit, 1);
    }
}
