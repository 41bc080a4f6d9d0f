//! The run-directory lock: one process at a time trains or resumes in a run directory.
//!
//! The lock is an advisory `flock(2)` on `<run dir>/run.lock`, held for as long as the
//! [`RunLock`] lives. The kernel drops it when the process ends in any way (`kill -9`
//! included), so a crashed run never leaves a stale lock behind. The holder writes its PID into
//! the file, so a refused process can say who holds the directory. The file itself is left in
//! place: removing a lock file while another process waits on it would let two holders in.

use std::fs::{File, OpenOptions};
use std::io::{Read, Seek, SeekFrom, Write};
use std::os::unix::io::AsRawFd;
use std::path::{Path, PathBuf};

use crate::with_path;

/// The name of the lock file inside a run directory.
pub const LOCK_FILE: &str = "run.lock";

/// Exclusive use of a run directory, until dropped.
#[derive(Debug)]
pub struct RunLock {
    _file: File,
    path: PathBuf,
}

impl RunLock {
    /// Takes the lock on `run_dir` (which must exist), or fails at once if another process
    /// holds it: the error (kind [`std::io::ErrorKind::WouldBlock`]) names the directory and
    /// the holder's PID when it is known.
    pub fn acquire(run_dir: &Path) -> std::io::Result<RunLock> {
        let path = run_dir.join(LOCK_FILE);
        let mut file = OpenOptions::new()
            .read(true)
            .write(true)
            .create(true)
            .truncate(false)
            .open(&path)
            .map_err(|e| with_path(&path, e))?;
        // SAFETY: `file` is an open descriptor for the duration of the call.
        if unsafe { libc::flock(file.as_raw_fd(), libc::LOCK_EX | libc::LOCK_NB) } != 0 {
            let error = std::io::Error::last_os_error();
            if error.kind() != std::io::ErrorKind::WouldBlock {
                return Err(with_path(&path, error));
            }
            let mut text = String::new();
            let _ = file.read_to_string(&mut text);
            let holder = match text.trim().parse::<u32>() {
                Ok(pid) => format!("process {pid}"),
                Err(_) => "another process".to_string(),
            };
            return Err(std::io::Error::new(
                std::io::ErrorKind::WouldBlock,
                format!(
                    "{} is in use: {holder} is training or resuming in it (it holds {}); \
                     wait for it to finish or stop it first",
                    run_dir.display(),
                    path.display()
                ),
            ));
        }
        file.set_len(0)
            .and_then(|()| file.seek(SeekFrom::Start(0)))
            .and_then(|_| writeln!(file, "{}", std::process::id()))
            .and_then(|()| file.flush())
            .map_err(|e| with_path(&path, e))?;
        Ok(RunLock { _file: file, path })
    }

    /// The lock file.
    pub fn path(&self) -> &Path {
        &self.path
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_second_holder_is_refused_with_the_directory_and_pid_until_the_first_lets_go() {
        let dir = std::env::temp_dir().join(format!("se-lock-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let first = RunLock::acquire(&dir).unwrap();
        // flock locks belong to the open file description, so a second open in this process
        // is refused just as another process would be.
        let err = RunLock::acquire(&dir).unwrap_err();
        assert_eq!(err.kind(), std::io::ErrorKind::WouldBlock);
        let message = err.to_string();
        assert!(message.contains(&dir.display().to_string()), "{message}");
        assert!(
            message.contains(&format!("process {}", std::process::id())),
            "{message}"
        );
        drop(first);
        let again = RunLock::acquire(&dir).unwrap();
        assert_eq!(
            std::fs::read_to_string(again.path()).unwrap().trim(),
            std::process::id().to_string()
        );
        drop(again);
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_missing_directory_is_an_error_naming_the_lock_file() {
        let dir = std::env::temp_dir().join(format!("se-lock-missing-{}", std::process::id()));
        let err = RunLock::acquire(&dir).unwrap_err().to_string();
        assert!(
            err.contains(LOCK_FILE) && err.contains(&dir.display().to_string()),
            "{err}"
        );
    }
}
