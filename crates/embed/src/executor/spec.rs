//! A stage job as a file: what `safe-embed job` reads on a node of a cluster, and what it
//! answers.
//!
//! A [`JobSpec`] is a [`TrainJob`] or an [`EvaluateJob`] in JSON: the run config travels as
//! the TOML of `config.toml` with its hash (TOML reads a config back exactly, and the hash
//! proves it: a node whose binary resolves configs differently refuses the job), and the
//! binary's version, which must be the node's. [`run_spec`] runs it with [`Local`] — exactly
//! what the experiment would have run in its own process — and returns a [`JobOutput`], the
//! values the pipeline reads back.

use std::path::PathBuf;

use anyhow::{bail, Context, Result};
use se_run::config::{config_hash, to_toml};
use se_run::{InitFrom, RunConfig, Summary};
use serde::{Deserialize, Serialize};

use crate::eval_stage::EvaluationRecord;
use crate::executor::{EvaluateJob, Executor, Local, StageContext, TrainJob};

/// The version of this binary (a spec made by another is refused).
pub const VERSION: &str = env!("CARGO_PKG_VERSION");

/// One job, as `safe-embed job` reads it.
#[derive(Clone, Debug, Serialize, Deserialize)]
pub struct JobSpec {
    pub version: String,
    pub job: JobKind,
}

/// The job's own fields.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobKind {
    Train {
        dir: PathBuf,
        /// The resolved run config, as `config.toml` holds it.
        config: String,
        config_hash: String,
        label: String,
        init_from: Option<InitFrom>,
    },
    Evaluate {
        run_dir: PathBuf,
        env: String,
        episodes: usize,
        deterministic: bool,
        out: PathBuf,
        experiment_dir: PathBuf,
    },
}

/// What a job gives back.
#[derive(Clone, Debug, Serialize, Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum JobOutput {
    Train {
        summary: Box<Summary>,
        reused: bool,
        reevaluated: bool,
    },
    Evaluate {
        record: Box<EvaluationRecord>,
        reused: bool,
    },
}

impl JobSpec {
    /// The spec of `job`.
    pub fn train(job: &TrainJob) -> JobSpec {
        JobSpec {
            version: VERSION.into(),
            job: JobKind::Train {
                dir: job.dir.clone(),
                config: to_toml(&job.cfg),
                config_hash: config_hash(&job.cfg),
                label: job.label.clone(),
                init_from: job.init_from.clone(),
            },
        }
    }

    /// The spec of `job`.
    pub fn evaluate(job: &EvaluateJob) -> JobSpec {
        JobSpec {
            version: VERSION.into(),
            job: JobKind::Evaluate {
                run_dir: job.run_dir.clone(),
                env: job.env.clone(),
                episodes: job.episodes,
                deterministic: job.deterministic,
                out: job.out.clone(),
                experiment_dir: job.experiment_dir.clone(),
            },
        }
    }

    /// Every path the job names, for a node that sees the experiment under other names
    /// (`map` gives each one's name there).
    pub fn map_paths(&mut self, map: impl Fn(&PathBuf) -> PathBuf) {
        match &mut self.job {
            JobKind::Train { dir, init_from, .. } => {
                *dir = map(dir);
                if let Some(init) = init_from {
                    init.run_dir = map(&init.run_dir);
                }
            }
            JobKind::Evaluate {
                run_dir,
                out,
                experiment_dir,
                ..
            } => {
                *run_dir = map(run_dir);
                *out = map(out);
                *experiment_dir = map(experiment_dir);
            }
        }
    }
}

/// Runs `spec` in this process ([`Local`]).
pub fn run_spec(spec: &JobSpec, ctx: &StageContext) -> Result<JobOutput> {
    if spec.version != VERSION {
        bail!(
            "this job was made by safe-embed {} but this node runs {VERSION}: give every node the same binary",
            spec.version
        );
    }
    match &spec.job {
        JobKind::Train {
            dir,
            config,
            config_hash: hash,
            label,
            init_from,
        } => {
            let cfg: RunConfig =
                toml::from_str(config).with_context(|| format!("{label}: the job's config"))?;
            if config_hash(&cfg) != *hash {
                bail!("{label}: the job's config does not read back as it was written (hash {} ≠ {hash})", config_hash(&cfg));
            }
            let job = TrainJob {
                dir: dir.clone(),
                cfg,
                label: label.clone(),
                init_from: init_from.clone(),
            };
            let run = Local.train(&job, ctx)?;
            Ok(JobOutput::Train {
                summary: Box::new(run.summary),
                reused: run.reused,
                reevaluated: run.reevaluated,
            })
        }
        JobKind::Evaluate {
            run_dir,
            env,
            episodes,
            deterministic,
            out,
            experiment_dir,
        } => {
            let job = EvaluateJob {
                run_dir: run_dir.clone(),
                env: env.clone(),
                episodes: *episodes,
                deterministic: *deterministic,
                out: out.clone(),
                experiment_dir: experiment_dir.clone(),
            };
            let (record, reused) = Local.evaluate(&job, ctx)?;
            Ok(JobOutput::Evaluate {
                record: Box::new(record),
                reused,
            })
        }
    }
}
