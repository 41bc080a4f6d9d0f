//! Giving up on a worker that hangs after the user asked the program to stop.
//!
//! The trainer finishes its current update after Ctrl-C or SIGTERM, and that update may be
//! waiting on a worker stuck in `env.step()`, which would otherwise hold the program for the
//! whole `timeout_s`. The program registers its stop flag here ([`set_interrupt_flag`]); once
//! the flag is up, a worker that has not answered within [`INTERRUPT_GRACE`] is taken to hang:
//! it is killed and the request fails with [`crate::GymError::Interrupted`]. Workers that do
//! answer carry on as usual, so a healthy update still completes and is checkpointed.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::{Arc, Mutex};
use std::time::Duration;

/// How long a worker may still take to answer once the stop flag is up.
pub const INTERRUPT_GRACE: Duration = Duration::from_secs(3);

static FLAG: Mutex<Option<Arc<AtomicBool>>> = Mutex::new(None);

/// Registers the process's stop flag (replacing any earlier one); see the module documentation.
pub fn set_interrupt_flag(flag: Arc<AtomicBool>) {
    *FLAG.lock().unwrap_or_else(|p| p.into_inner()) = Some(flag);
}

/// The registered stop flag, if any.
pub(crate) fn interrupt_flag() -> Option<Arc<AtomicBool>> {
    FLAG.lock().unwrap_or_else(|p| p.into_inner()).clone()
}

/// Whether `flag` is up.
pub(crate) fn raised(flag: &AtomicBool) -> bool {
    flag.load(Ordering::SeqCst)
}
