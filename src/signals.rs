//! SIGINT and SIGTERM during a render: the first one sets the render's
//! [`Cancel`] flag, so the backend stops after its current tile, keeps the
//! whole passes done, and the CLI writes them (atomically) and exits with
//! 128 + the signal number. A second one exits at once with the same status,
//! writing nothing more (an image being written at that moment is left as a
//! `.hemi-*.tmp` file, never as a partial image).
//!
//! The handlers come from `signal-hook`; they only store to atomics, which is
//! all a signal handler may safely do.

use crate::render::Cancel;
use signal_hook::consts::signal::{SIGINT, SIGTERM};
use signal_hook::flag;
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::Arc;

/// Which termination signal arrived, if any.
#[derive(Clone, Debug)]
pub struct Interrupts {
    last: Arc<AtomicUsize>,
}

/// Installs the handlers for SIGINT and SIGTERM, tied to `cancel`.
pub fn install(cancel: &Cancel) -> std::io::Result<Interrupts> {
    let last = Arc::new(AtomicUsize::new(0));
    for sig in [SIGINT, SIGTERM] {
        // Registration order is the order the actions run. The shutdown is
        // armed only once the flag is set, i.e. from the second signal on.
        flag::register_conditional_shutdown(sig, 128 + sig, cancel.flag())?;
        flag::register_usize(sig, Arc::clone(&last), sig as usize)?;
        flag::register(sig, cancel.flag())?;
    }
    Ok(Interrupts { last })
}

impl Interrupts {
    /// The signal number of the last SIGINT or SIGTERM received.
    pub fn signal(&self) -> Option<i32> {
        match self.last.load(Ordering::SeqCst) {
            0 => None,
            s => i32::try_from(s).ok(),
        }
    }

    /// `SIGINT` or `SIGTERM`.
    pub fn name(&self) -> &'static str {
        match self.signal() {
            Some(SIGINT) => "SIGINT",
            Some(SIGTERM) => "SIGTERM",
            _ => "a signal",
        }
    }

    /// The shell's status for death by that signal: 128 + its number (130 for
    /// SIGINT, 143 for SIGTERM); 130 if the cancel came from elsewhere.
    pub fn exit_status(&self) -> u8 {
        self.signal()
            .and_then(|s| u8::try_from(128 + s).ok())
            .unwrap_or(130)
    }
}
