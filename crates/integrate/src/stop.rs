//! A graceful stop on SIGINT or SIGTERM: a flag the signal handler sets and
//! the step loop polls once per base step, so an interrupted run writes a
//! checkpoint at the end of the current step and returns cleanly.
//!
//! The handler does nothing but store `true` in an `AtomicBool` (signal-safe;
//! the `signal-hook` crate installs it). A second SIGINT or SIGTERM while
//! the flag is already set ends the process at once (exit status 130), for
//! a user whose run is stuck.
//!
//! Each [`StopFlag`] has its own flag: a flag made by [`StopFlag::new`] is
//! set only by [`StopFlag::set`], so runs that did not ask for signals are
//! never stopped by one. Dropping an installed flag removes its handlers.

use std::sync::Arc;
use std::sync::atomic::{AtomicBool, Ordering};

use signal_hook::SigId;
use signal_hook::consts::{SIGINT, SIGTERM};

/// A stop request, set by a signal handler or by hand.
#[derive(Debug, Default)]
pub struct StopFlag {
    flag: Arc<AtomicBool>,
    handlers: Vec<SigId>,
}

impl StopFlag {
    /// A flag that only [`StopFlag::set`] sets.
    pub fn new() -> StopFlag {
        StopFlag::default()
    }

    /// A flag set by SIGINT and SIGTERM (until it is dropped).
    pub fn install() -> std::io::Result<StopFlag> {
        let mut s = StopFlag::new();
        for sig in [SIGINT, SIGTERM] {
            // The shutdown must be registered before the setter: on the
            // first signal it sees the flag still clear, then the setter
            // arms it for the second.
            s.handlers
                .push(signal_hook::flag::register_conditional_shutdown(
                    sig,
                    130,
                    Arc::clone(&s.flag),
                )?);
            s.handlers
                .push(signal_hook::flag::register(sig, Arc::clone(&s.flag))?);
        }
        Ok(s)
    }

    /// Whether a stop was requested.
    pub fn is_set(&self) -> bool {
        self.flag.load(Ordering::SeqCst)
    }

    /// Request a stop.
    pub fn set(&self) {
        self.flag.store(true, Ordering::SeqCst);
    }
}

impl Drop for StopFlag {
    fn drop(&mut self) {
        for id in self.handlers.drain(..) {
            signal_hook::low_level::unregister(id);
        }
    }
}
