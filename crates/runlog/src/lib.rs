//! What a training run leaves on disk (docs/design.md §8): the run directory, `progress.csv` (one
//! row per update), TensorBoard event files with the same scalars, atomic writes, and the lock
//! that keeps a second process out of a run directory.
//!
//! Every I/O error these functions return names the file or directory it is about.

mod csv;
mod lock;
mod rundir;
pub mod tensorboard;

use std::path::Path;

pub use csv::{truncate_rows, ProgressCsv};
pub use lock::{RunLock, LOCK_FILE};
pub use rundir::{civil_from_unix, move_aside, new_run_dir, write_json_atomic, write_text_atomic};
pub use tensorboard::EventWriter;

/// `error` with `path` in front of its message (its kind kept), so that "No space left on
/// device" says where.
pub fn with_path(path: &Path, error: std::io::Error) -> std::io::Error {
    std::io::Error::new(error.kind(), format!("{}: {error}", path.display()))
}

/// Writes every progress row to both `progress.csv` and TensorBoard.
pub struct ProgressLog {
    csv: ProgressCsv,
    tb: Option<EventWriter>,
    columns: Vec<String>,
}

impl ProgressLog {
    /// Opens (or, when `append`, continues) the logs in `run_dir`.
    pub fn open(
        run_dir: &std::path::Path,
        columns: Vec<String>,
        tensorboard: bool,
        append: bool,
    ) -> std::io::Result<Self> {
        let csv = ProgressCsv::open(&run_dir.join("progress.csv"), &columns, append)?;
        let tb = if tensorboard {
            Some(EventWriter::create(run_dir)?)
        } else {
            None
        };
        Ok(ProgressLog { csv, tb, columns })
    }

    /// Appends one row; the TensorBoard step is the row's `env_steps` column if present.
    pub fn write(&mut self, row: &[f64]) -> std::io::Result<()> {
        self.csv.write(row)?;
        if let Some(tb) = &mut self.tb {
            let step = self
                .columns
                .iter()
                .position(|c| c == "env_steps")
                .map_or(0, |i| row[i] as i64);
            tb.scalars(
                step,
                self.columns
                    .iter()
                    .map(String::as_str)
                    .zip(row.iter().copied()),
            )?;
        }
        Ok(())
    }
}
