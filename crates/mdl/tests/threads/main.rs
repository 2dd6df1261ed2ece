//! Tests of the threads backend of the MDL against serial answers, for
//! P = 1, 2, 3, 4 ranks. One test binary (the house rule); the modules
//! split it by feature.

mod collectives;
mod combiner;
mod panics;
mod read_cache;

use std::sync::mpsc;
use std::time::Duration;

use rand::SeedableRng;
use rand_pcg::Pcg64;

/// The world sizes every test covers.
pub const PS: [usize; 4] = [1, 2, 3, 4];

/// A generator seeded from a test's name-like constant and a few integers,
/// so that each rank can regenerate any other rank's data independently.
pub fn rng(parts: &[u64]) -> Pcg64 {
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    for &p in parts {
        seed = seed.rotate_left(17) ^ p.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
    Pcg64::seed_from_u64(seed)
}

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
