//! Threads-backend-only tests of the MDL: panics on one rank end every
//! rank (the semantic checks of every method, on P = 1, 2, 3, 4, are the
//! shared suite in `tests/suite`, which runs on both backends).

mod panics;

use std::sync::mpsc;
use std::time::Duration;

/// The world sizes every test covers.
pub const PS: [usize; 4] = [1, 2, 3, 4];

/// Run `f` on another thread and fail the test if it has not finished
/// within `limit` (a deadlock would otherwise hang the suite forever).
pub fn within<R: Send + 'static>(limit: Duration, f: impl FnOnce() -> R + Send + 'static) -> R {
    let (tx, rx) = mpsc::channel();
    let handle = std::thread::spawn(move || {
        let out = f();
        let _ = tx.send(());
        out
    });
    match rx.recv_timeout(limit) {
        Ok(()) | Err(mpsc::RecvTimeoutError::Disconnected) => match handle.join() {
            Ok(out) => out,
            Err(payload) => std::panic::resume_unwind(payload),
        },
        Err(mpsc::RecvTimeoutError::Timeout) => panic!("deadlock: not finished within {limit:?}"),
    }
}
