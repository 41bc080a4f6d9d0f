//! Ctrl-C (SIGINT) and SIGTERM — what a terminal, Slurm and container runtimes send to stop a
//! program: the first asks the running work to stop after its current update, with a
//! checkpoint; a second one, of either kind, ends the process at once.
//!
//! Exit status follows the shell convention of 128 + the signal number: **130** after SIGINT,
//! **143** after SIGTERM — for a clean stop (the status of the first signal) and for the
//! immediate exit (the status of the second). Python workers never outlive the process on
//! either path (`se_gym::spawn`), and a worker hanging in `step()` is given up on
//! `se_gym::INTERRUPT_GRACE` after the first signal, so a stop is prompt even then.
//!
//! The handler does only what is safe in a signal handler: atomic stores, `write(2)` of a fixed
//! message, and `_exit(2)`.

use std::process::ExitCode;
use std::sync::atomic::{AtomicBool, AtomicI32, Ordering};
use std::sync::{Arc, OnceLock};

/// The stop flag the handler raises; the training loop polls it.
static STOP: OnceLock<Arc<AtomicBool>> = OnceLock::new();
/// The first signal received (0: none yet).
static FIRST: AtomicI32 = AtomicI32::new(0);

/// Installs the handler for SIGINT and SIGTERM (once; later calls return the same flag) and
/// returns the flag it raises. The flag is also registered with the Gymnasium bridge.
pub fn install() -> std::io::Result<Arc<AtomicBool>> {
    let mut result = Ok(());
    let flag = STOP.get_or_init(|| {
        let flag = Arc::new(AtomicBool::new(false));
        for signal in [libc::SIGINT, libc::SIGTERM] {
            // SAFETY: a zeroed sigaction with a valid handler and an empty mask is a valid
            // argument; `on_signal` is async-signal-safe.
            let installed = unsafe {
                let mut action: libc::sigaction = std::mem::zeroed();
                action.sa_sigaction = on_signal as extern "C" fn(libc::c_int) as usize;
                action.sa_flags = libc::SA_RESTART;
                libc::sigemptyset(&mut action.sa_mask);
                libc::sigaction(signal, &action, std::ptr::null_mut())
            };
            if installed != 0 {
                result = Err(std::io::Error::last_os_error());
            }
        }
        se_gym::set_interrupt_flag(flag.clone());
        flag
    });
    result.map(|()| flag.clone())
}

/// Whether SIGINT or SIGTERM has been received.
pub fn stop_requested() -> bool {
    FIRST.load(Ordering::SeqCst) != 0
}

/// The exit status for a run stopped by a signal: 128 + the first signal's number (130 if
/// none was received).
pub fn stopped_status() -> ExitCode {
    match FIRST.load(Ordering::SeqCst) {
        0 => ExitCode::from(130),
        signal => ExitCode::from((128 + signal) as u8),
    }
}

extern "C" fn on_signal(signal: libc::c_int) {
    if FIRST
        .compare_exchange(0, signal, Ordering::SeqCst, Ordering::SeqCst)
        .is_err()
    {
        say(b"\nsecond signal: exiting at once, without a checkpoint\n");
        // SAFETY: _exit is async-signal-safe; Python workers die with this process.
        unsafe { libc::_exit(128 + signal) };
    }
    if let Some(flag) = STOP.get() {
        flag.store(true, Ordering::SeqCst);
    }
    say(if signal == libc::SIGTERM {
        b"\nSIGTERM: finishing this update, writing a checkpoint (again to exit at once)\n"
    } else {
        b"\nCtrl-C: finishing this update, writing a checkpoint (again to exit at once)\n"
    });
}

/// Writes `message` to stderr with one `write(2)`.
fn say(message: &[u8]) {
    // SAFETY: a valid buffer of the given length; write is async-signal-safe.
    let _ = unsafe { libc::write(2, message.as_ptr().cast(), message.len()) };
}
