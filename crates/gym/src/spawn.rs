//! Starting worker processes so that none can outlive this process, however it ends.
//!
//! A worker that is told nothing keeps running when its parent dies: `kill -9` of the trainer,
//! or an exit while the worker hangs inside `env.step()`, would leave it under PID 1 for good.
//! On Linux each worker therefore asks the kernel, between `fork` and `exec`, to be sent
//! `SIGKILL` when its parent dies (`prctl(PR_SET_PDEATHSIG)`), then checks that its parent is
//! still the process that started it — had the parent died before the `prctl`, no signal
//! would ever come, so the worker does not start.
//!
//! The kernel's "parent" here is the *thread* that forked, not the process: a worker started
//! from a short-lived thread would be killed when that thread ends. So every worker is forked
//! by one spawner thread that lives as long as the process. The worker also gets this
//! process's PID in `SAFE_EMBED_PARENT_PID` and, as a second line on systems without
//! `PR_SET_PDEATHSIG`, exits by itself when its parent changes (`worker.py`).

use std::process::{Child, Command};
use std::sync::mpsc;
use std::sync::OnceLock;
use std::thread;

/// What the spawner thread is asked to do: start `command` and send back the child.
struct Request {
    command: Command,
    reply: mpsc::Sender<std::io::Result<Child>>,
}

/// Starts `command` as a process that dies with this one (see the module documentation).
pub fn spawn_tied(mut command: Command) -> std::io::Result<Child> {
    command.env("SAFE_EMBED_PARENT_PID", std::process::id().to_string());
    die_with_parent(&mut command);
    static SPAWNER: OnceLock<mpsc::Sender<Request>> = OnceLock::new();
    let spawner = SPAWNER.get_or_init(|| {
        let (requests, incoming) = mpsc::channel::<Request>();
        thread::Builder::new()
            .name("se-gym-spawner".into())
            .spawn(move || {
                for mut request in incoming {
                    let _ = request.reply.send(request.command.spawn());
                }
            })
            .expect("the worker spawner thread starts");
        requests
    });
    let gone = || std::io::Error::other("the worker spawner thread has stopped");
    let (reply, answer) = mpsc::channel();
    spawner
        .send(Request { command, reply })
        .map_err(|_| gone())?;
    answer.recv().map_err(|_| gone())?
}

#[cfg(target_os = "linux")]
fn die_with_parent(command: &mut Command) {
    use std::os::unix::process::CommandExt;
    let parent = std::process::id() as libc::pid_t;
    // SAFETY: the closure runs in the child between fork and exec and calls only
    // async-signal-safe functions (prctl, getppid); it allocates nothing.
    unsafe {
        command.pre_exec(move || {
            if libc::prctl(libc::PR_SET_PDEATHSIG, libc::SIGKILL as libc::c_ulong) != 0 {
                return Err(std::io::Error::last_os_error());
            }
            if libc::getppid() != parent {
                // The parent died before the prctl took effect: nobody would kill us.
                return Err(std::io::Error::from_raw_os_error(libc::ESRCH));
            }
            Ok(())
        });
    }
}

#[cfg(not(target_os = "linux"))]
fn die_with_parent(_command: &mut Command) {}

#[cfg(test)]
mod tests {
    use super::*;
    use std::process::Stdio;

    #[test]
    fn a_child_started_from_a_thread_that_ends_keeps_running() {
        // The spawner thread, not the caller's thread, is the child's parent thread.
        let child = thread::spawn(|| {
            let mut command = Command::new("sleep");
            command.arg("30").stdin(Stdio::null());
            spawn_tied(command).unwrap()
        })
        .join()
        .unwrap();
        let mut child = child;
        thread::sleep(std::time::Duration::from_millis(200));
        assert!(
            child.try_wait().unwrap().is_none(),
            "child died with its caller's thread"
        );
        child.kill().unwrap();
        child.wait().unwrap();
    }

    #[test]
    fn the_child_learns_its_parents_pid() {
        let mut command = Command::new("sh");
        command
            .args(["-c", "echo $SAFE_EMBED_PARENT_PID"])
            .stdout(Stdio::piped());
        let out = spawn_tied(command).unwrap().wait_with_output().unwrap();
        assert_eq!(
            String::from_utf8_lossy(&out.stdout).trim(),
            std::process::id().to_string()
        );
    }
}
