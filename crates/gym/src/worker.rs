//! One Python worker process: starting it, exchanging frames with a deadline, and ending it.
//!
//! The worker's stdout is read with `poll(2)` and a deadline, so a worker that stops answering
//! is an error after the timeout rather than a hang. Its stderr is drained by a thread into a
//! bounded tail buffer (a chatty env can never block on a full pipe), and that tail goes into
//! every error about the worker. Dropping a [`Worker`] closes its stdin, waits briefly for it to
//! exit, then kills it, and always reaps it: no zombie processes on any path. Workers are
//! started by [`crate::spawn::spawn_tied`], so they die with this process however it ends, and
//! a wait gives up early on a hanging worker once the program is asked to stop
//! ([`crate::interrupt`]).

use std::io::{Read, Write};
use std::os::unix::io::AsRawFd;
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::thread;
use std::time::{Duration, Instant};

use crate::interrupt::{interrupt_flag, raised, INTERRUPT_GRACE};
use crate::protocol::{self, ERROR};
use crate::spawn::spawn_tied;
use crate::GymError;

/// The worker's Python source, compiled into the binary so the worker always speaks this
/// binary's protocol version.
pub const WORKER_SOURCE: &str = include_str!("../../../python/safe_embed/worker.py");

/// How much of a worker's stderr is kept for error messages.
const STDERR_TAIL_BYTES: usize = 8 * 1024;
/// How long a dropped worker gets to exit on its own before it is killed.
const EXIT_GRACE: Duration = Duration::from_millis(1000);
/// How often a wait looks at the stop flag.
const INTERRUPT_POLL: Duration = Duration::from_millis(50);

/// How a wait for the worker's output ended.
enum Wait {
    Readable,
    TimedOut,
    /// The stop flag was up and the worker still had not answered after [`INTERRUPT_GRACE`].
    Interrupted,
}

/// The last bytes a worker wrote to stderr, and whether the stream has ended.
#[derive(Default)]
struct StderrTail {
    bytes: Vec<u8>,
    closed: bool,
}

/// A running Python worker.
pub struct Worker {
    /// Position of this worker in its vector env (for messages).
    pub index: usize,
    env_id: String,
    child: Child,
    stdin: Option<ChildStdin>,
    stdout: ChildStdout,
    /// Bytes read from stdout: `inbox[consumed..]` is not yet handed out.
    inbox: Vec<u8>,
    consumed: usize,
    /// The outgoing frame under construction.
    outbox: Vec<u8>,
    stderr: Arc<Mutex<StderrTail>>,
    reaped: bool,
}

impl Worker {
    /// Starts `python -c <worker source>` with `pythonpath` prepended to `PYTHONPATH`.
    pub fn spawn(
        python: &str,
        pythonpath: &[String],
        env_id: &str,
        index: usize,
    ) -> Result<Worker, GymError> {
        let mut command = Command::new(python);
        command
            .arg("-c")
            .arg(WORKER_SOURCE)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .env("PYTHONUNBUFFERED", "1");
        if !pythonpath.is_empty() {
            let mut paths: Vec<String> = pythonpath.to_vec();
            if let Ok(existing) = std::env::var("PYTHONPATH") {
                if !existing.is_empty() {
                    paths.push(existing);
                }
            }
            command.env("PYTHONPATH", paths.join(":"));
        }
        let mut child = spawn_tied(command).map_err(|source| GymError::Spawn {
            env_id: env_id.to_string(),
            python: python.to_string(),
            source,
        })?;
        let stdin = child.stdin.take().expect("stdin is piped");
        let stdout = child.stdout.take().expect("stdout is piped");
        let mut stderr_pipe = child.stderr.take().expect("stderr is piped");
        let stderr = Arc::new(Mutex::new(StderrTail::default()));
        let tail = Arc::clone(&stderr);
        thread::spawn(move || {
            let mut chunk = [0u8; 4096];
            loop {
                match stderr_pipe.read(&mut chunk) {
                    Ok(0) | Err(_) => break,
                    Ok(n) => {
                        let mut t = tail.lock().unwrap_or_else(|p| p.into_inner());
                        t.bytes.extend_from_slice(&chunk[..n]);
                        let excess = t.bytes.len().saturating_sub(STDERR_TAIL_BYTES);
                        t.bytes.drain(..excess);
                    }
                }
            }
            tail.lock().unwrap_or_else(|p| p.into_inner()).closed = true;
        });
        Ok(Worker {
            index,
            env_id: env_id.to_string(),
            child,
            stdin: Some(stdin),
            stdout,
            inbox: Vec::new(),
            consumed: 0,
            outbox: Vec::new(),
            stderr,
            reaped: false,
        })
    }

    /// The operating-system process id (tests check it is gone after drop).
    pub fn pid(&self) -> u32 {
        self.child.id()
    }

    /// Sends a frame of `kind` whose body `fill` appends to the buffer it is given.
    pub fn send(&mut self, kind: u8, fill: impl FnOnce(&mut Vec<u8>)) -> Result<(), GymError> {
        protocol::begin_frame(&mut self.outbox, kind);
        fill(&mut self.outbox);
        protocol::finish_frame(&mut self.outbox);
        let during = format!("receiving {}", protocol::kind_name(kind));
        let Some(stdin) = self.stdin.as_mut() else {
            return Err(self.died(&during));
        };
        match stdin.write_all(&self.outbox) {
            Ok(()) => Ok(()),
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Err(self.died(&during)),
            Err(source) => Err(GymError::Io {
                env_id: self.env_id.clone(),
                worker: self.index,
                source,
            }),
        }
    }

    /// Waits until `deadline` for the reply to a request of `request` kind and returns its
    /// body, checking that it is of `expected` kind. An ERROR reply becomes
    /// [`GymError::Raised`]; end of output [`GymError::Died`]; the deadline
    /// [`GymError::Timeout`] (and the worker is killed).
    pub fn receive(
        &mut self,
        request: u8,
        expected: u8,
        deadline: Instant,
        timeout_s: f64,
    ) -> Result<&[u8], GymError> {
        let during = format!("answering {}", protocol::kind_name(request));
        // Hand back the bytes of the previous frame.
        self.inbox.drain(..self.consumed);
        self.consumed = 0;
        self.fill_to(4, deadline, timeout_s, &during)?;
        let length = u32::from_le_bytes(self.inbox[..4].try_into().expect("4 bytes")) as usize;
        if length == 0 {
            return Err(self.protocol_error(&during, "empty frame".into()));
        }
        self.fill_to(4 + length, deadline, timeout_s, &during)?;
        self.consumed = 4 + length;
        let kind = self.inbox[4];
        if kind == ERROR {
            let traceback = String::from_utf8_lossy(&self.inbox[5..4 + length]).into_owned();
            return Err(GymError::Raised {
                env_id: self.env_id.clone(),
                worker: self.index,
                during,
                traceback,
            });
        }
        if kind != expected {
            let detail = format!(
                "expected a {} reply, got kind {kind:#x} ({})",
                protocol::kind_name(expected),
                protocol::kind_name(kind)
            );
            return Err(self.protocol_error(&during, detail));
        }
        Ok(&self.inbox[5..4 + length])
    }

    /// A protocol error about this worker.
    pub fn protocol_error(&self, during: &str, detail: String) -> GymError {
        GymError::Protocol {
            env_id: self.env_id.clone(),
            worker: self.index,
            during: during.to_string(),
            detail,
        }
    }

    /// Reads from stdout until the inbox holds at least `want` bytes.
    fn fill_to(
        &mut self,
        want: usize,
        deadline: Instant,
        timeout_s: f64,
        during: &str,
    ) -> Result<(), GymError> {
        while self.inbox.len() < want {
            match self.wait_readable(deadline)? {
                Wait::Readable => {}
                Wait::TimedOut => {
                    self.kill_and_reap();
                    return Err(GymError::Timeout {
                        env_id: self.env_id.clone(),
                        worker: self.index,
                        during: during.to_string(),
                        seconds: timeout_s,
                        stderr: self.stderr_tail(),
                    });
                }
                Wait::Interrupted => {
                    self.kill_and_reap();
                    return Err(GymError::Interrupted {
                        env_id: self.env_id.clone(),
                        worker: self.index,
                        during: during.to_string(),
                        seconds: INTERRUPT_GRACE.as_secs_f64(),
                        stderr: self.stderr_tail(),
                    });
                }
            }
            let start = self.inbox.len();
            // Room for the rest of the frame, at least a page: a STEPPED reply usually comes in
            // one read. (Not 64 KiB: growing the inbox zero-fills it on every read.)
            let room = (want - start).max(4096);
            self.inbox.resize(start + room, 0);
            let read = loop {
                match self.stdout.read(&mut self.inbox[start..]) {
                    Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                    other => break other,
                }
            };
            match read {
                Ok(0) => {
                    self.inbox.truncate(start);
                    return Err(self.died(during));
                }
                Ok(n) => self.inbox.truncate(start + n),
                Err(source) => {
                    self.inbox.truncate(start);
                    return Err(GymError::Io {
                        env_id: self.env_id.clone(),
                        worker: self.index,
                        source,
                    });
                }
            }
        }
        Ok(())
    }

    /// Blocks until stdout is readable, the deadline passes, or — once the stop flag is up —
    /// [`INTERRUPT_GRACE`] has passed without an answer.
    fn wait_readable(&self, deadline: Instant) -> Result<Wait, GymError> {
        let mut poll_fd = libc::pollfd {
            fd: self.stdout.as_raw_fd(),
            events: libc::POLLIN,
            revents: 0,
        };
        let flag = interrupt_flag();
        let mut give_up_at: Option<Instant> = None;
        loop {
            let now = Instant::now();
            if flag.as_deref().is_some_and(raised) {
                let cut = *give_up_at.get_or_insert(now + INTERRUPT_GRACE);
                if now >= cut {
                    return Ok(Wait::Interrupted);
                }
            }
            if now >= deadline {
                return Ok(Wait::TimedOut);
            }
            // With a stop flag to watch, wake up regularly to look at it.
            let until = match (&flag, give_up_at) {
                (None, _) => deadline,
                (Some(_), None) => deadline.min(now + INTERRUPT_POLL),
                (Some(_), Some(cut)) => deadline.min(cut),
            };
            let millis = (until - now).as_millis().clamp(1, i32::MAX as u128) as i32;
            // SAFETY: `poll_fd` is a valid pollfd for the duration of the call, count 1.
            let ready = unsafe { libc::poll(&mut poll_fd, 1, millis) };
            if ready > 0 {
                return Ok(Wait::Readable);
            }
            if ready < 0 {
                let error = std::io::Error::last_os_error();
                if error.kind() != std::io::ErrorKind::Interrupted {
                    return Err(GymError::Io {
                        env_id: self.env_id.clone(),
                        worker: self.index,
                        source: error,
                    });
                }
            }
        }
    }

    /// The error for a worker whose output ended: waits briefly for its exit status.
    fn died(&mut self, during: &str) -> GymError {
        self.stdin = None;
        let status = self.reap_within(EXIT_GRACE);
        // The stderr thread finishes once the process is gone; give it a moment to flush.
        let until = Instant::now() + Duration::from_millis(200);
        while !self.stderr.lock().unwrap_or_else(|p| p.into_inner()).closed
            && Instant::now() < until
        {
            thread::sleep(Duration::from_millis(5));
        }
        GymError::Died {
            env_id: self.env_id.clone(),
            worker: self.index,
            during: during.to_string(),
            status,
            stderr: self.stderr_tail(),
        }
    }

    /// The last lines the worker wrote to stderr.
    pub fn stderr_tail(&self) -> String {
        let tail = self.stderr.lock().unwrap_or_else(|p| p.into_inner());
        let text = String::from_utf8_lossy(&tail.bytes).trim_end().to_string();
        if text.is_empty() {
            "(nothing)".to_string()
        } else {
            text
        }
    }

    /// Closes the worker's stdin: a healthy worker exits when its input ends.
    pub fn close_input(&mut self) {
        self.stdin = None;
    }

    /// Waits up to `grace` for the process to exit, kills it if it has not, and reaps it.
    /// Returns a description of how it ended.
    pub fn reap_within(&mut self, grace: Duration) -> String {
        if self.reaped {
            return "already reaped".to_string();
        }
        let until = Instant::now() + grace;
        loop {
            match self.child.try_wait() {
                Ok(Some(status)) => {
                    self.reaped = true;
                    return status.to_string();
                }
                Ok(None) if Instant::now() < until => thread::sleep(Duration::from_millis(2)),
                _ => break,
            }
        }
        self.kill_and_reap();
        "killed after it did not exit".to_string()
    }

    /// Kills the process (if still running) and waits for it.
    fn kill_and_reap(&mut self) {
        if !self.reaped {
            let _ = self.child.kill();
            let _ = self.child.wait();
            self.reaped = true;
        }
        self.stdin = None;
    }
}

impl Drop for Worker {
    fn drop(&mut self) {
        self.close_input();
        self.reap_within(EXIT_GRACE);
    }
}
