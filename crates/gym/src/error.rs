//! What can go wrong when Python environments are driven from Rust.

use se_env::EnvError;

/// An error of the Gymnasium bridge. Every variant names the env id; worker failures carry
/// what the worker left behind (its Python traceback, or the tail of its stderr).
#[derive(Debug, thiserror::Error)]
pub enum GymError {
    #[error(
        "gym:{env_id}: could not start the Python interpreter `{python}`: {source} \
         (set --python or SAFE_EMBED_PYTHON to an interpreter that has gymnasium installed)"
    )]
    Spawn {
        env_id: String,
        python: String,
        source: std::io::Error,
    },
    #[error("gym:{env_id}: worker {worker} raised an exception while {during}:\n{traceback}")]
    Raised {
        env_id: String,
        worker: usize,
        during: String,
        traceback: String,
    },
    #[error("gym:{env_id}: worker {worker} exited ({status}) while {during}; its stderr ended with:\n{stderr}")]
    Died {
        env_id: String,
        worker: usize,
        during: String,
        status: String,
        stderr: String,
    },
    #[error(
        "gym:{env_id}: worker {worker} did not answer within {seconds} s while {during} and was \
         killed (raise timeout_s if the env is slow); its stderr ended with:\n{stderr}"
    )]
    Timeout {
        env_id: String,
        worker: usize,
        during: String,
        seconds: f64,
        stderr: String,
    },
    #[error(
        "gym:{env_id}: worker {worker} had still not answered {seconds} s after the program was \
         asked to stop, while {during}, and was killed; its stderr ended with:\n{stderr}"
    )]
    Interrupted {
        env_id: String,
        worker: usize,
        during: String,
        seconds: f64,
        stderr: String,
    },
    #[error("gym:{env_id}: worker {worker} broke the protocol while {during}: {detail}")]
    Protocol {
        env_id: String,
        worker: usize,
        during: String,
        detail: String,
    },
    #[error("gym:{env_id}: I/O error talking to worker {worker}: {source}")]
    Io {
        env_id: String,
        worker: usize,
        source: std::io::Error,
    },
    #[error("gym:{env_id}: {message}")]
    Config { env_id: String, message: String },
    #[error("gym:{env_id} is unusable after an earlier error: {first_error}")]
    Broken { env_id: String, first_error: String },
    #[error(transparent)]
    Env(#[from] EnvError),
}

impl From<GymError> for EnvError {
    fn from(e: GymError) -> EnvError {
        match e {
            GymError::Env(inner) => inner,
            other => EnvError::Backend(other.to_string()),
        }
    }
}
