//! Where the Rust compute runs: detached from the Python interpreter (the
//! GIL released, so other Python threads run meanwhile) on a rayon pool
//! of the requested size.
//!
//! `threads = None` uses rayon's global pool: every core, or
//! `RAYON_NUM_THREADS` if that is set when the first call starts it. A
//! given `threads = k` uses a pool of `k` threads built on first use and
//! kept for the life of the process, so repeated calls pay no thread start
//! cost. Results never depend on the thread count (the Rust crates
//! guarantee it bit for bit; the Python tests check it).
//!
//! Interruption: the interpreter's signal handlers (Ctrl-C) run when
//! [`run_detached`] returns to Python, and before it starts; a computation
//! already running is not stopped halfway but finishes first, after which
//! `KeyboardInterrupt` is raised and its result dropped. Long loops that
//! can be cut into independent pieces (direct summation) call
//! [`check_signals`] between pieces instead.

use std::collections::BTreeMap;
use std::sync::{Arc, Mutex};

use pyo3::prelude::*;
use rayon::{ThreadPool, ThreadPoolBuilder};

use crate::errors::{Class, error, parameter_error};

/// The most threads a pool may have (a guard against typos like
/// `threads=10**6`, which would try to start a million threads).
pub const MAX_THREADS: usize = 4096;

/// Pools by thread count. A `BTreeMap` only because nothing needs hashing;
/// it is never iterated.
static POOLS: Mutex<BTreeMap<usize, Arc<ThreadPool>>> = Mutex::new(BTreeMap::new());

/// The pool for `threads` (`None`: rayon's global pool).
pub fn pool(py: Python<'_>, threads: Option<i64>) -> PyResult<Option<Arc<ThreadPool>>> {
    let Some(t) = threads else {
        return Ok(None);
    };
    let t = usize::try_from(t)
        .ok()
        .filter(|t| (1..=MAX_THREADS).contains(t))
        .ok_or_else(|| {
            parameter_error(
                py,
                format!(
                    "option threads = {t} is out of range: it must be between 1 and {MAX_THREADS}"
                ),
            )
        })?;
    // A poisoned lock only means another thread panicked while holding
    // it; the map itself is always consistent.
    let mut pools = POOLS.lock().unwrap_or_else(|e| e.into_inner());
    if let Some(p) = pools.get(&t) {
        return Ok(Some(Arc::clone(p)));
    }
    let p = ThreadPoolBuilder::new()
        .num_threads(t)
        .thread_name(|i| format!("benzine-{i}"))
        .build()
        .map_err(|e| error(py, Class::Benzine, format!("cannot start {t} threads: {e}")))?;
    let p = Arc::new(p);
    pools.insert(t, Arc::clone(&p));
    Ok(Some(p))
}

/// Run `f` inside `pool` (or the global pool), detached from Python.
pub fn detached<T: Send>(
    py: Python<'_>,
    pool: Option<&ThreadPool>,
    f: impl FnOnce() -> T + Send,
) -> T {
    py.detach(move || match pool {
        Some(p) => p.install(f),
        None => f(),
    })
}

/// Run pending signal handlers (raising `KeyboardInterrupt` after Ctrl-C).
pub fn check_signals(py: Python<'_>) -> PyResult<()> {
    py.check_signals()
}

/// Check signals, run `f` detached on the pool for `threads`, check
/// signals again.
pub fn run_detached<T: Send>(
    py: Python<'_>,
    threads: Option<i64>,
    f: impl FnOnce() -> T + Send,
) -> PyResult<T> {
    let pool = pool(py, threads)?;
    check_signals(py)?;
    let out = detached(py, pool.as_deref(), f);
    check_signals(py)?;
    Ok(out)
}

/// The number of threads a call with `threads` would use.
pub fn thread_count(py: Python<'_>, threads: Option<i64>) -> PyResult<usize> {
    Ok(match pool(py, threads)? {
        Some(p) => p.current_num_threads(),
        None => rayon::current_num_threads(),
    })
}
