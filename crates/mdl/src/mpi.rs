//! The MPI backend of [`Mdl`]: one rank per MPI process (cargo feature
//! `mpi`, rsmpi 0.8 over the system MPI library).
//!
//! [`MpiMdl::init`] initialises MPI once per process and returns the
//! process's rank handle; MPI is finalised when the process exits. Physics
//! code sees only the [`Mdl`] trait, so the same driver runs over the
//! threads backend and under `mpirun`; [`crate::harness`] picks the backend
//! from the environment.
//!
//! The design follows the MDL of PKDGRAV/GASOLINE (Stadel 2001, PhD thesis,
//! University of Washington): remote data is read through a software cache
//! of *lines* of consecutive elements, fetched by request/reply messages
//! that a communication thread services while the rank computes, and a
//! combiner cache whose contributions are merged at the owner at close.
//! The flush order is fixed so that the bits match the threads backend.
//!
//! # Threading: `MPI_THREAD_MULTIPLE`
//!
//! MPI is initialised with `MPI_THREAD_MULTIPLE`, and [`MpiMdl::init`]
//! refuses a library that provides less (OpenMPI 4.1.4 as packaged by
//! Debian provides it: `ompi_info` reports `MPI_THREAD_MULTIPLE: yes`).
//! Serialised MPI is not enough because a read cache must be served *while*
//! the rank's own thread waits in a collective: the tree walk nests two
//! caches (cells and particles), and a closure may call `sum_f64` or a
//! barrier while another rank still reads its data. Funnelling every call
//! through one thread would instead need every collective to be driven by
//! that thread too. Which threads call MPI:
//!
//! - the rank's own thread: collectives, opening and closing scopes;
//! - the tasks (rayon workers) that read a scope's cache: each scope's
//!   communication is an engine behind a mutex, on a communicator of its
//!   own, and a task that flushes the cache or waits for a line advances
//!   it (sends the queued requests, answers what other ranks asked,
//!   receives replies) if no other thread holds it, with nonblocking calls
//!   only (`MPI_Isend`, `MPI_Improbe`, `MPI_Test`);
//! - one backstop thread per open read-cache scope (so two during the
//!   nested gravity walk), which advances the engine when the tasks have
//!   not for a while and serves alone once the rank's closure has ended. A
//!   scope in which every rank exposed nothing (the walk's cache of
//!   order-5 and order-6 moments at order 4) has neither.
//!
//! Why the tasks advance the engine themselves: with a communication
//! thread doing all of it (until stop 34), every request from another rank
//! and every reply waited for that thread to be scheduled, on a core that
//! the rank's walk was using; on 2 ranks x 1 thread on 2 cores the
//! threads took 0.12-0.19 CPU-s per rank per 10^6 force calculation and a
//! blocked read waited 0.2-0.9 ms. With the walk advancing the engine
//! after each sweep of its groups in flight: 0.04-0.08 CPU-s and 60-210 us
//! (docs/parallel.md, "The walk serves its own cache").

//! # Waiting without spinning
//!
//! Collectives are started nonblocking (`MPI_Iallgather`, `MPI_Ibarrier`,
//! ...) and the rank's thread tests them, yielding at first and then
//! sleeping in growing steps up to `MAX_WAIT_SLEEP` (100 us). OpenMPI's
//! blocking calls instead busy-poll whenever it does not count the node as
//! oversubscribed, and it counts processes, not threads: a rank waiting for
//! a slower one would spin a core that the ranks' communication threads
//! and rayon workers need. Measured on this 2-core machine at `-np 2`,
//! forty back-to-back cache scopes (the suite's
//! `repeated_scopes_never_cross_talk`) took 1.0–1.7 s with blocking
//! collectives and 0.04–0.23 s with these waits, on a machine shared with
//! other builds. A collective whose
//! partners are already there completes within the first polls.
//!
//! # Collectives
//!
//! Data travels as bytes (`bytemuck::cast_slice`), so no MPI datatype is
//! needed for a [`Pod`] type. Reductions gather every rank's vector
//! (`MPI_Allgather`) and fold locally in rank order `((r0 op r1) op r2)
//! ...`, exactly as the threads backend does, so the two backends give the
//! same bits. `all_gather` and `all_to_all_v` exchange element counts first
//! and then the data (`MPI_Allgatherv`, `MPI_Alltoallv`); `broadcast` sends
//! the root's length, then its data. Byte counts and displacements are MPI
//! `int`s: one collective moves less than 2 GiB into any rank, or panics
//! saying so. An empty Rust byte slice has the dangling address 1, which is
//! OpenMPI's `MPI_IN_PLACE`; empty buffers are therefore handed to MPI with
//! a real address (`wire`), or `MPI_Allgatherv` fails with `MPI_ERR_ARG`.
//!
//! # Read cache: protocol and termination
//!
//! At entry the ranks exchange their element counts and a fingerprint of
//! the element type, and duplicate the world communicator
//! (`MPI_Comm_dup`): each scope talks on a communicator of its own, so
//! scopes (nested, or back to back) and collectives never match each
//! other's messages. Tags name the kind of message: `REQUEST` (16 bytes:
//! the first and one-past-last element of a line), `REPLY` (the line's
//! bytes) and `DONE` (one byte).
//!
//! - A read of another rank's element looks its line up in a cache
//!   sharded over 64 mutexes; the first reader of a line inserts an empty
//!   slot (a miss) and queues the fetch (sent 32 at a time, or at a
//!   [`ReadCache::flush`], a blocking read, a repeated `try_` read of a
//!   missing line, or the scope's end); later readers (hits) wait on the
//!   same slot, so each line is fetched once per scope and `hits + misses
//!   == requests` exactly. A filled slot holds the line as an `Arc<[T]>`
//!   that [`ReadCache::line`] shares.
//! - Advancing the engine (under its mutex; a task that only polls or
//!   waits uses `try_lock`, so it never queues behind another): send
//!   queued requests, probe for incoming
//!   messages (`MPI_Improbe`), answer requests from the owner's slice
//!   (`MPI_Isend` of a copy), fill slots from replies, and test the
//!   outstanding sends. Replies from one owner arrive in the order of the
//!   requests sent to it (MPI's non-overtaking rule on one communicator),
//!   so a per-owner FIFO pairs replies with slots; the byte count is
//!   checked. A task waiting for a line advances the engine between
//!   yields, then between sleeps growing to `MAX_WAIT_SLEEP`; the backstop
//!   thread, when it finds nothing to do, yields for a few polls, then
//!   sleeps in growing steps up to `MAX_BACKSTOP_SLEEP` while the closure
//!   runs and `MAX_IDLE_SLEEP` after.
//! - Why nothing blocks in `MPI_Mprobe` or `MPI_Wait` for a message:
//!   OpenMPI 4.1's blocking calls spin. Measured on this machine, a rank
//!   blocked 3 s in `MPI_Mprobe` used 2.7 CPU-s (2.1 CPU-s with
//!   `mpi_yield_when_idle`, which only turns the spin into `sched_yield`
//!   calls), so a blocking thread would take a core from the walk on a
//!   node with as many threads as cores. The walk also asks for lines
//!   ahead of need ([`ReadCache::prefetch`]: a fetch whose slot nobody
//!   waits for yet), so most round trips overlap work (docs/parallel.md,
//!   "Scaling on this machine").
//! - When the closure returns (or unwinds), the rank's own thread sends
//!   `DONE` to every other rank.
//!   All of a rank's requests are answered before its closure returns, and
//!   its requests precede its `DONE` on the same communicator, so a rank
//!   that holds `DONE` from every rank will receive no further request: its
//!   backstop thread completes its sends and ends, and the rank leaves
//!   the scope. Until then it keeps serving, however early its own closure
//!   finished. No final barrier is needed; every rank still leaves only
//!   after every rank has finished its closure.
//!
//! # Combiner
//!
//! Contributions are merged per target `(rank, index)` in a `BTreeMap` in
//! add order; at close they are packed per owner in index order (8-byte
//! index, then the element's bytes), shipped with `MPI_Alltoallv`, and
//! applied by source rank `0..P`, then element index: the threads
//! backend's order, so the same bits.
//!
//! # Failure
//!
//! [`MpiMdl::init`] installs a panic hook: the first panic in the process
//! prints its message once, with the rank, and calls `MPI_Abort` with exit
//! code 101, which ends every rank of the job. So a panic anywhere (an
//! assertion in physics code, a rayon task, the communication thread) ends
//! the job instead of leaving the other ranks in a collective; there is no
//! unwinding across ranks. Errors that a rank can report as values go
//! through [`crate::harness::first_error`] (a collective, like
//! [`crate::MdlExt::all_ok`]) before they propagate, or through
//! [`MpiMdl::exit_on_error`], which prints the lowest failing rank's error
//! once and exits every rank with code 1.
//!
//! Builds with debug assertions (tests) also check, before each
//! collective, that every rank called the same collective with the same
//! element type and arguments (one extra `MPI_Allgather` of 16 bytes), and
//! that no rank ends the process while others wait in a collective; a
//! mismatch is reported once by rank 0 and aborts the job. Release builds
//! skip the check: a mismatched sequence of collectives is a bug that hangs
//! or aborts there.
//!
//! # Soundness
//!
//! The `unsafe` here is: the `Send`/`Sync` impls of [`MpiMdl`] and of a
//! scope's communicator (sound because MPI runs with
//! `MPI_THREAD_MULTIPLE` and two collectives never overlap on one
//! communicator); `OwnedSend`, an `MPI_Isend` that owns its buffer (a
//! `Box`, freed only after `MPI_Test`/`MPI_Wait` report completion, and
//! leaked with the request if the struct ever is, so MPI never reads freed
//! memory); and the registration of `MPI_Finalize` with the C library's
//! `atexit`.
//!
//! # Memory cost
//!
//! As in the threads backend, plus: `all_reduce` of `n` elements holds `P
//! n` elements transiently; `all_gather` and `all_to_all_v` hold one
//! flattened copy of what is sent and what is received; the read cache
//! holds one copy of every remote line it touched and, at the owner, a
//! copy of each line until its reply has been sent.

use std::any::type_name;
use std::collections::VecDeque;
use std::fmt::Display;
use std::io::Write;
use std::mem::size_of;
use std::os::raw::{c_int, c_void};
use std::panic;
use std::sync::atomic::{AtomicBool, AtomicU64, Ordering};
use std::sync::{Arc, Mutex, OnceLock, PoisonError};
use std::time::{Duration, Instant};

use ::mpi::Threading;
use ::mpi::datatype::{Partition, PartitionMut};
use ::mpi::environment::Universe;
use ::mpi::ffi;
use ::mpi::request::{Request, Scope, scope};
use ::mpi::topology::SimpleCommunicator;
use ::mpi::traits::*;

use crate::pending::PendingCombiner;
use crate::{CacheStats, Combiner, Line, Mdl, Pod, Rank, ReadCache, ReduceOp, Reducible};

/// Why MPI could not be set up.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum MpiError {
    /// MPI had been initialised before [`MpiMdl::init`] ran, by code that
    /// did not go through it (benzine must choose the thread level).
    AlreadyInitialized,
    /// The MPI library cannot provide `MPI_THREAD_MULTIPLE`.
    ThreadLevel {
        /// The level the library provided, as rsmpi names it.
        provided: String,
    },
}

impl Display for MpiError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        match self {
            MpiError::AlreadyInitialized => write!(
                f,
                "benzine-mdl: MPI was initialised before MpiMdl::init (outside benzine), \
                 so benzine cannot choose its thread level"
            ),
            MpiError::ThreadLevel { provided } => write!(
                f,
                "benzine-mdl: the MPI library provides thread level {provided}, but the MPI \
                 backend needs MPI_THREAD_MULTIPLE (a rank serves its read caches while it \
                 waits in collectives); rebuild MPI with thread support"
            ),
        }
    }
}

impl std::error::Error for MpiError {}

/// The process's MPI rank handle, made once by [`MpiMdl::init`].
static WORLD: OnceLock<Result<MpiMdl, MpiError>> = OnceLock::new();

/// The rsmpi universe, dropped (so `MPI_Finalize`d) at process exit.
static UNIVERSE: Mutex<Option<Universe>> = Mutex::new(None);

/// Set once the first panic of this process has been reported.
static PANICKED: AtomicBool = AtomicBool::new(false);

/// Exit code of a job ended by a panic (that of a panicking Rust program).
const PANIC_EXIT_CODE: c_int = 101;

/// Tag of a line request, on a read-cache scope's own communicator.
const TAG_REQUEST: i32 = 1;
/// Tag of a reply carrying a line's bytes.
const TAG_REPLY: i32 = 2;
/// Tag of "this rank has finished its closure".
const TAG_DONE: i32 = 3;

/// Bytes of a line request: first and one-past-last element, `u64` LE.
const REQUEST_BYTES: usize = 16;

/// Idle polls of a communication thread that only yield before it starts
/// sleeping.
const IDLE_SPINS: u32 = 16;

/// The first sleep of an idle communication thread (or waiting
/// collective); sleeps double from here.
const MIN_IDLE_SLEEP: Duration = Duration::from_micros(5);
/// The longest sleep of an idle backstop thread while its rank's closure
/// runs (the rank's tasks also advance the engine as they flush and wait).
/// Timed wake-ups are dear on this VM (about 30 us of CPU each, measured
/// from a thread that woke every 250 us: 0.3 CPU-s per rank per 10^6
/// force calculation); at up to 1 ms, 0.04-0.08 CPU-s.
const MAX_BACKSTOP_SLEEP: Duration = Duration::from_millis(1);
/// The longest sleep of an idle communication thread: it bounds the
/// latency a finished rank adds to others' misses, and keeps an idle
/// rank's polling to a few thousand wake-ups a second.
const MAX_IDLE_SLEEP: Duration = Duration::from_micros(200);

/// Polls of a waiting collective that only yield before it sleeps: a rank
/// that waits for slower ranks leaves the cores to its communication
/// threads and rayon workers (see the module doc).
const WAIT_SPINS: u32 = 64;
/// The longest sleep of a waiting collective: the most it adds to a
/// collective that was already waiting for a slower rank.
const MAX_WAIT_SLEEP: Duration = Duration::from_micros(100);

/// Number of lock shards of a read cache (as in the threads backend).
const SHARDS: usize = 64;

/// Fetches a read cache holds before it hands them to its communication
/// thread together (see [`ReadCache::flush`]), so that a burst of misses
/// is one burst of sends on the channel (docs/parallel.md, "Lines, not
/// elements, in the walk's memo": the thread's wake-ups are mostly its own
/// idle sleeps, and did not fall).
const FETCH_BATCH: usize = 32;

// The C library's `atexit`, which runs MPI_Finalize when the process ends.
unsafe extern "C" {
    fn atexit(callback: extern "C" fn()) -> c_int;
}

/// One rank's handle to the MPI world: rank `r` of `P` MPI processes.
///
/// Get it with [`MpiMdl::init`]. Collectives must be called from the
/// rank's own thread (the one that runs the step loop), never from rayon
/// tasks; a second collective entered while one is running panics.
pub struct MpiMdl {
    world: SimpleCommunicator,
    rank: usize,
    size: usize,
    provided: Threading,
    /// Set while this rank is inside a collective.
    busy: AtomicBool,
}

// SAFETY: `MpiMdl` holds `MPI_COMM_WORLD`, a handle that is never modified,
// and MPI was initialised with MPI_THREAD_MULTIPLE (`init` refuses less), so
// MPI may be called on it from any thread. Two collectives on one
// communicator must not run at once: `busy` makes a second one panic.
unsafe impl Sync for MpiMdl {}
// SAFETY: as above; the handle is process-global, not tied to a thread.
unsafe impl Send for MpiMdl {}

impl std::fmt::Debug for MpiMdl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("MpiMdl")
            .field("rank", &self.rank)
            .field("size", &self.size)
            .field("threading", &self.provided)
            .finish()
    }
}

impl MpiMdl {
    /// This process's rank handle. The first call initialises MPI with
    /// `MPI_THREAD_MULTIPLE`, installs the panic hook (a panic prints its
    /// message once and calls `MPI_Abort`, ending every rank) and arranges
    /// for `MPI_Finalize` at process exit; later calls return the same
    /// handle. Not collective, but every rank must call it.
    ///
    /// Fails if MPI was initialised elsewhere first, or cannot give
    /// `MPI_THREAD_MULTIPLE`.
    pub fn init() -> Result<&'static MpiMdl, MpiError> {
        WORLD.get_or_init(init_world).as_ref().map_err(Clone::clone)
    }

    /// The thread level MPI provided (always `Multiple`).
    pub fn threading(&self) -> Threading {
        self.provided
    }

    /// End every rank of the job now with exit `code`, without a message
    /// (`MPI_Abort` on the world communicator).
    pub fn abort(&self, code: i32) -> ! {
        let _ = std::io::stderr().flush();
        self.world.abort(code)
    }

    /// Collective: `result`'s value if every rank's `result` is `Ok`;
    /// otherwise the error of the lowest failing rank is printed once to
    /// standard error (by that rank, naming it and the number of ranks that
    /// failed), and every rank exits with code 1 after MPI is finalised.
    /// For drivers (`main`), where an error ends the run.
    pub fn exit_on_error<T, E: Display>(&self, result: Result<T, E>) -> T {
        match crate::harness::first_error(self, result) {
            Ok(value) => value,
            Err(e) => {
                if e.rank.0 == self.rank {
                    eprintln!("{e}");
                }
                std::process::exit(1)
            }
        }
    }

    /// Enter a collective: mark this rank busy (panics if it already is)
    /// and, in debug builds, check that every rank entered the same one.
    fn enter(&self, kind: Kind, detail: u64, what: &dyn Fn() -> String) -> BusyGuard<'_> {
        if self.busy.swap(true, Ordering::Acquire) {
            panic!(
                "benzine-mdl: {} entered {} while already in a collective (collectives must be \
                 called from the rank's own thread, never from rayon tasks)",
                Rank(self.rank),
                kind.name()
            );
        }
        let guard = BusyGuard(&self.busy);
        if cfg!(debug_assertions) && self.size > 1 {
            self.check_signature(kind, detail, what);
        }
        guard
    }

    /// Every rank's `(kind, detail)`; if any differs from this rank's, rank
    /// 0 reports it (every rank sees the same gathered table).
    fn check_signature(&self, kind: Kind, detail: u64, what: &dyn Fn() -> String) {
        let mine = [kind as u64, detail];
        let mut all = vec![0u64; 2 * self.size];
        scope(|sc| {
            wait(
                self.world
                    .immediate_all_gather_into(sc, &mine[..], &mut all[..]),
            )
        });
        let table: Vec<(u64, u64)> = all.chunks_exact(2).map(|c| (c[0], c[1])).collect();
        let Some(other) = table.iter().position(|&s| s != table[0]) else {
            return;
        };
        let (k0, k1) = (Kind::from_code(table[0].0), Kind::from_code(table[other].0));
        let message = if k0 != k1 {
            format!(
                "benzine-mdl: mismatched collectives: rank 0 called {} while {} called {}{}",
                k0.name(),
                Rank(other),
                k1.name(),
                if k0 == Kind::Finalize || k1 == Kind::Finalize {
                    " (a rank ended while others wait in a collective: the ranks called \
                     different sequences of collectives)"
                } else {
                    ""
                }
            )
        } else if self.rank == 0 {
            format!(
                "benzine-mdl: mismatched arguments to {}: rank 0 passed {} but {} passed \
                 something else (element type, length, operator or root)",
                k0.name(),
                what(),
                Rank(other)
            )
        } else {
            String::new()
        };
        self.fail_once(message)
    }

    /// Report `message` once for the whole job: rank 0 panics (so the hook
    /// prints it and aborts every rank); the others wait to be ended.
    fn fail_once(&self, message: String) -> ! {
        if self.rank == 0 {
            panic!("{message}");
        }
        // Rank 0's MPI_Abort ends this process; the timeout is a backstop.
        std::thread::sleep(Duration::from_secs(60));
        self.abort(PANIC_EXIT_CODE)
    }

    /// Every rank's `value`, by rank (fixed size: `MPI_Allgather`).
    fn gather_u64(&self, value: u64) -> Vec<u64> {
        let mut all = vec![0u64; self.size];
        let mine = [value];
        scope(|sc| {
            wait(
                self.world
                    .immediate_all_gather_into(sc, &mine[..], &mut all[..]),
            )
        });
        all
    }
}

/// Wait until `done` returns true: call it, yielding between calls at
/// first, then sleeping in growing steps up to [`MAX_WAIT_SLEEP`] (a
/// thread on a core that another rank needs gives it up).
fn wait_until(mut done: impl FnMut() -> bool) {
    let mut polls = 0u32;
    let mut sleep = MIN_IDLE_SLEEP;
    while !done() {
        polls += 1;
        if polls < WAIT_SPINS {
            std::thread::yield_now();
        } else {
            std::thread::sleep(sleep);
            sleep = (sleep * 2).min(MAX_WAIT_SLEEP);
        }
    }
}

/// Wait for a nonblocking collective, testing it as [`wait_until`] does.
fn wait<'a, D: ?Sized, S: Scope<'a>>(request: Request<'a, D, S>) {
    let mut pending = Some(request);
    wait_until(|| {
        let request = pending.take().expect("a request still pending");
        match request.test() {
            Ok(_) => true,
            Err(request) => {
                pending = Some(request);
                false
            }
        }
    });
}

/// Clears the rank's busy flag when a collective ends.
struct BusyGuard<'a>(&'a AtomicBool);

impl Drop for BusyGuard<'_> {
    fn drop(&mut self) {
        self.0.store(false, Ordering::Release);
    }
}

/// The collectives, for the debug-build signature check.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
#[repr(u64)]
enum Kind {
    Barrier = 1,
    AllReduce,
    AllGather,
    Broadcast,
    AllToAllV,
    ReadCache,
    Combiner,
    Finalize,
    Unknown,
}

impl Kind {
    fn name(self) -> &'static str {
        match self {
            Kind::Barrier => "barrier",
            Kind::AllReduce => "all_reduce",
            Kind::AllGather => "all_gather",
            Kind::Broadcast => "broadcast",
            Kind::AllToAllV => "all_to_all_v",
            Kind::ReadCache => "with_read_cache",
            Kind::Combiner => "with_combiner",
            Kind::Finalize => "the end of the process (MPI_Finalize)",
            Kind::Unknown => "an unknown collective",
        }
    }

    fn from_code(code: u64) -> Kind {
        [
            Kind::Barrier,
            Kind::AllReduce,
            Kind::AllGather,
            Kind::Broadcast,
            Kind::AllToAllV,
            Kind::ReadCache,
            Kind::Combiner,
            Kind::Finalize,
        ]
        .into_iter()
        .find(|k| *k as u64 == code)
        .unwrap_or(Kind::Unknown)
    }
}

/// FNV-1a over `words`: a fingerprint for the signature check.
fn fingerprint(words: &[u64]) -> u64 {
    let mut h = 0xcbf2_9ce4_8422_2325_u64;
    for w in words {
        for b in w.to_le_bytes() {
            h = (h ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    }
    h
}

/// A fingerprint of `T`: its name and size (the same on every rank of one
/// SPMD binary).
fn type_print<T>() -> u64 {
    let name = type_name::<T>();
    let mut words: Vec<u64> = name.bytes().map(u64::from).collect();
    words.push(size_of::<T>() as u64);
    fingerprint(&words)
}

/// The bytes of `s` (empty for a zero-sized `T`, which bytemuck refuses).
fn as_bytes<T: Pod>(s: &[T]) -> &[u8] {
    if size_of::<T>() == 0 {
        &[]
    } else {
        bytemuck::cast_slice(s)
    }
}

/// The bytes of `s`, writable (empty for a zero-sized `T`).
fn as_bytes_mut<T: Pod>(s: &mut [T]) -> &mut [u8] {
    if size_of::<T>() == 0 {
        &mut []
    } else {
        bytemuck::cast_slice_mut(s)
    }
}

/// A real address for empty buffers (see [`wire`]).
static ANCHOR: [u8; 1] = [0];

/// `bytes` as a buffer to hand MPI. An empty Rust slice of bytes has the
/// dangling address 1, which is OpenMPI's `MPI_IN_PLACE`: passed as the
/// send buffer of `MPI_Allgatherv` it would mean "in place", and as a
/// receive buffer it is refused (`MPI_ERR_ARG`). So empty buffers are
/// given a real address.
fn wire(bytes: &[u8]) -> &[u8] {
    if bytes.is_empty() {
        &ANCHOR[..0]
    } else {
        bytes
    }
}

/// As [`wire`], for receive buffers: an empty `bytes` becomes an empty
/// slice of the caller's `anchor`.
fn wire_mut<'a>(bytes: &'a mut [u8], anchor: &'a mut [u8; 1]) -> &'a mut [u8] {
    if bytes.is_empty() {
        &mut anchor[..0]
    } else {
        bytes
    }
}

/// `bytes` as an MPI count, or a panic naming the collective.
fn count(bytes: usize, what: &str) -> i32 {
    i32::try_from(bytes).unwrap_or_else(|_| {
        panic!(
            "benzine-mdl: {what} moves {bytes} bytes in one piece; MPI counts and displacements \
             are ints, so one collective must move less than 2 GiB into any rank"
        )
    })
}

/// Byte counts and displacements of consecutive pieces of `lens` elements.
fn counts_and_displs<T>(lens: &[usize], what: &str) -> (Vec<i32>, Vec<i32>) {
    let mut counts = Vec::with_capacity(lens.len());
    let mut displs = Vec::with_capacity(lens.len());
    let mut at = 0usize;
    for &n in lens {
        displs.push(count(at, what));
        let bytes = n * size_of::<T>();
        counts.push(count(bytes, what));
        at += bytes;
    }
    count(at, what);
    (counts, displs)
}

/// Split `flat` into consecutive pieces of `lens` elements.
fn split<T: Pod>(flat: &[T], lens: &[usize]) -> Vec<Vec<T>> {
    let mut out = Vec::with_capacity(lens.len());
    let mut at = 0;
    for &n in lens {
        out.push(flat[at..at + n].to_vec());
        at += n;
    }
    out
}

fn init_world() -> Result<MpiMdl, MpiError> {
    let (universe, provided) = ::mpi::initialize_with_threading(Threading::Multiple)
        .ok_or(MpiError::AlreadyInitialized)?;
    let world = universe.world();
    *UNIVERSE.lock().unwrap_or_else(PoisonError::into_inner) = Some(universe);
    // SAFETY: `finalize_at_exit` is an `extern "C" fn()` with no
    // preconditions; registering it has no other effect.
    let registered = unsafe { atexit(finalize_at_exit) };
    assert!(
        registered == 0,
        "benzine-mdl: cannot register MPI_Finalize to run at exit"
    );
    if provided < Threading::Multiple {
        return Err(MpiError::ThreadLevel {
            provided: format!("{provided:?}"),
        });
    }
    let rank = world.rank() as usize;
    let size = world.size() as usize;
    install_panic_hook(rank, size);
    Ok(MpiMdl {
        world,
        rank,
        size,
        provided,
        busy: AtomicBool::new(false),
    })
}

/// Run at process exit: in debug builds, check that no rank is still in a
/// collective; then finalise MPI.
extern "C" fn finalize_at_exit() {
    if ::mpi::environment::is_finalized() {
        return;
    }
    if let Some(Ok(mdl)) = WORLD.get()
        && cfg!(debug_assertions)
        && mdl.size > 1
        && !mdl.busy.load(Ordering::Acquire)
    {
        mdl.check_signature(Kind::Finalize, 0, &String::new);
    }
    let universe = UNIVERSE
        .lock()
        .unwrap_or_else(PoisonError::into_inner)
        .take();
    drop(universe);
}

/// A panic anywhere in the process prints once and ends every rank.
fn install_panic_hook(rank: usize, size: usize) {
    let previous = panic::take_hook();
    panic::set_hook(Box::new(move |info| {
        if ::mpi::environment::is_finalized() {
            previous(info);
            return;
        }
        if PANICKED.swap(true, Ordering::AcqRel) {
            // Another thread of this rank is already reporting and
            // aborting; stay out of its way until the job ends.
            loop {
                std::thread::sleep(Duration::from_secs(1));
            }
        }
        eprintln!(
            "benzine-mdl: {} of {size} panicked; aborting every rank",
            Rank(rank)
        );
        previous(info);
        let _ = std::io::stderr().flush();
        SimpleCommunicator::world().abort(PANIC_EXIT_CODE);
    }));
}

impl Mdl for MpiMdl {
    fn rank(&self) -> Rank {
        Rank(self.rank)
    }

    fn size(&self) -> usize {
        self.size
    }

    fn barrier(&self) {
        let _busy = self.enter(Kind::Barrier, 0, &String::new);
        if self.size > 1 {
            wait(self.world.immediate_barrier());
        }
    }

    fn all_reduce<T: Reducible>(&self, data: &mut [T], op: ReduceOp) {
        let op_code = match op {
            ReduceOp::Sum => 1,
            ReduceOp::Min => 2,
            ReduceOp::Max => 3,
        };
        let detail = fingerprint(&[op_code, data.len() as u64, type_print::<T>()]);
        let what = || {
            format!(
                "{op:?} over {} elements of {}",
                data.len(),
                type_name::<T>()
            )
        };
        let _busy = self.enter(Kind::AllReduce, detail, &what);
        let p = self.size;
        let n = data.len();
        if p == 1 || n == 0 {
            return;
        }
        count(p * n * size_of::<T>(), "all_reduce");
        let mut all = vec![T::zeroed(); p * n];
        scope(|sc| {
            let send = wire(as_bytes(data));
            wait(
                self.world
                    .immediate_all_gather_into(sc, send, as_bytes_mut(&mut all)),
            )
        });
        // The threads backend's fold: ((r0 op r1) op r2) ..., per element.
        for (i, out) in data.iter_mut().enumerate() {
            let mut acc = all[i];
            for r in 1..p {
                acc = T::reduce(acc, all[r * n + i], op);
            }
            *out = acc;
        }
    }

    fn all_gather<T: Pod + Send + Sync>(&self, send: &[T]) -> Vec<Vec<T>> {
        let what = || format!("elements of {}", type_name::<T>());
        let _busy = self.enter(Kind::AllGather, type_print::<T>(), &what);
        if self.size == 1 {
            return vec![send.to_vec()];
        }
        let lens: Vec<usize> = self
            .gather_u64(send.len() as u64)
            .into_iter()
            .map(|n| n as usize)
            .collect();
        let (counts, displs) = counts_and_displs::<T>(&lens, "all_gather");
        let mut flat = vec![T::zeroed(); lens.iter().sum()];
        {
            let mut anchor = [0u8; 1];
            let bytes = wire_mut(as_bytes_mut(&mut flat), &mut anchor);
            let mut recv = PartitionMut::new(bytes, &counts[..], &displs[..]);
            scope(|sc| {
                let send = wire(as_bytes(send));
                wait(
                    self.world
                        .immediate_all_gather_varcount_into(sc, send, &mut recv),
                )
            });
        }
        split(&flat, &lens)
    }

    fn broadcast<T: Pod + Send + Sync>(&self, root: Rank, data: &mut Vec<T>) {
        let p = self.size;
        assert!(
            root.0 < p,
            "benzine-mdl: broadcast from {root} in a world of {p} ranks"
        );
        let what = || format!("root {root} and elements of {}", type_name::<T>());
        let detail = fingerprint(&[root.0 as u64, type_print::<T>()]);
        let _busy = self.enter(Kind::Broadcast, detail, &what);
        if p == 1 {
            return;
        }
        let from = self.world.process_at_rank(root.0 as i32);
        let mut n = [data.len() as u64];
        scope(|sc| wait(from.immediate_broadcast_into(sc, &mut n[..])));
        if root.0 != self.rank {
            data.clear();
            data.resize(n[0] as usize, T::zeroed());
        }
        count(data.len() * size_of::<T>(), "broadcast");
        let mut anchor = [0u8; 1];
        let bytes = wire_mut(as_bytes_mut(data), &mut anchor);
        scope(|sc| wait(from.immediate_broadcast_into(sc, bytes)));
    }

    fn all_to_all_v<T: Pod + Send + Sync>(&self, send: &[Vec<T>]) -> Vec<Vec<T>> {
        let p = self.size;
        assert!(
            send.len() == p,
            "benzine-mdl: all_to_all_v on {} was given {} send buffers for {p} ranks",
            Rank(self.rank),
            send.len()
        );
        let what = || format!("elements of {}", type_name::<T>());
        let _busy = self.enter(Kind::AllToAllV, type_print::<T>(), &what);
        if p == 1 {
            return send.to_vec();
        }
        let send_lens: Vec<u64> = send.iter().map(|v| v.len() as u64).collect();
        let mut recv_lens = vec![0u64; p];
        scope(|sc| {
            wait(
                self.world
                    .immediate_all_to_all_into(sc, &send_lens[..], &mut recv_lens[..]),
            )
        });
        let send_lens: Vec<usize> = send_lens.into_iter().map(|n| n as usize).collect();
        let recv_lens: Vec<usize> = recv_lens.into_iter().map(|n| n as usize).collect();
        let flat_send: Vec<T> = send.concat();
        let mut flat_recv = vec![T::zeroed(); recv_lens.iter().sum()];
        let (scounts, sdispls) = counts_and_displs::<T>(&send_lens, "all_to_all_v");
        let (rcounts, rdispls) = counts_and_displs::<T>(&recv_lens, "all_to_all_v");
        {
            let out = Partition::new(wire(as_bytes(&flat_send)), &scounts[..], &sdispls[..]);
            let mut anchor = [0u8; 1];
            let bytes = wire_mut(as_bytes_mut(&mut flat_recv), &mut anchor);
            let mut inp = PartitionMut::new(bytes, &rcounts[..], &rdispls[..]);
            scope(|sc| {
                wait(
                    self.world
                        .immediate_all_to_all_varcount_into(sc, &out, &mut inp),
                )
            });
        }
        split(&flat_recv, &recv_lens)
    }

    fn with_read_cache<T, R, F>(&self, local: &[T], line_len: usize, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        F: FnOnce(&dyn ReadCache<T>) -> R,
    {
        assert!(
            line_len >= 1,
            "benzine-mdl: with_read_cache on {} with a line length of 0",
            Rank(self.rank)
        );
        let p = self.size;
        let what = || format!("elements of {}", type_name::<T>());
        let busy = self.enter(Kind::ReadCache, type_print::<T>(), &what);
        if p == 1 {
            drop(busy);
            let cache = MpiReadCache::new(0, vec![local.len()], local, line_len, None);
            let out = f(&cache);
            return (out, cache.stats());
        }
        let lens: Vec<usize> = self
            .gather_u64(local.len() as u64)
            .into_iter()
            .map(|n| n as usize)
            .collect();
        if lens.iter().all(|&n| n == 0) {
            // Nothing on any rank to read (every rank sees the same
            // lengths, so all agree): no communicator and no communication
            // thread,
            // whose polling would only take CPU from the walk (the gravity
            // walk's cache of order-5 and order-6 moments is empty at
            // order 4).
            drop(busy);
            let cache = MpiReadCache::new(self.rank, lens, local, line_len, None);
            let out = f(&cache);
            return (out, cache.stats());
        }
        let engine = Engine::new(self.world.duplicate(), local, self.rank, p);
        drop(busy);

        let cache = MpiReadCache::new(self.rank, lens, local, line_len, Some(&engine));
        let me = self.rank;
        let out = std::thread::scope(|s| {
            let eng = &engine;
            let server = std::thread::Builder::new()
                .name(format!("benzine-cache-{me}"))
                .spawn_scoped(s, move || backstop(eng))
                .unwrap_or_else(|e| {
                    panic!(
                        "benzine-mdl: cannot start the read-cache thread of {}: {e}",
                        Rank(me)
                    )
                });
            // Sends DONE when the closure returns or unwinds, so the
            // backstop thread (which this scope joins) can end.
            let close = CloseOnDrop(&engine, server.thread().clone());
            let out = f(&cache);
            // Fetches asked for and never waited on still arrive (their
            // bytes were counted).
            cache.flush_queued(true);
            drop(close);
            if server.join().is_err() {
                // Unreachable with the hook installed (a panic aborts).
                panic!(
                    "benzine-mdl: the read-cache thread of {} panicked",
                    Rank(me)
                );
            }
            out
        });
        (out, cache.stats())
    }

    fn with_combiner<T, R, F, C>(&self, local: &mut [T], combine: C, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        C: Fn(&mut T, &T) + Sync,
        F: FnOnce(&mut dyn Combiner<T>) -> R,
    {
        let p = self.size;
        let what = || format!("elements of {}", type_name::<T>());
        let lens: Vec<usize> = {
            let _busy = self.enter(Kind::Combiner, type_print::<T>(), &what);
            if p == 1 {
                vec![local.len()]
            } else {
                self.gather_u64(local.len() as u64)
                    .into_iter()
                    .map(|n| n as usize)
                    .collect()
            }
        };
        let mut combiner = PendingCombiner::new(self.rank, lens, &combine);
        let out = f(&mut combiner);
        let PendingCombiner {
            pending, mut stats, ..
        } = combiner;

        // Pack per owner in index order (the map's own order): an 8-byte
        // little-endian index, then the element's bytes.
        let record = size_of::<u64>() + size_of::<T>();
        let mut send: Vec<Vec<u8>> = (0..p).map(|_| Vec::new()).collect();
        for ((r, i), v) in &pending {
            send[*r].extend_from_slice(&(*i as u64).to_le_bytes());
            send[*r].extend_from_slice(as_bytes(std::slice::from_ref(v)));
        }
        drop(pending);
        let shipped: usize = send
            .iter()
            .enumerate()
            .filter(|&(r, _)| r != self.rank)
            .map(|(_, bytes)| bytes.len())
            .sum();
        stats.bytes += shipped as u64;
        let recv = if p == 1 {
            send
        } else {
            self.all_to_all_v(&send)
        };
        for bytes in &recv {
            for rec in bytes.chunks_exact(record) {
                let (head, value) = rec.split_at(size_of::<u64>());
                let i = u64::from_le_bytes(head.try_into().expect("8-byte index")) as usize;
                let v: T = if size_of::<T>() == 0 {
                    T::zeroed()
                } else {
                    bytemuck::pod_read_unaligned(value)
                };
                combine(&mut local[i], &v);
            }
        }
        (out, stats)
    }
}

/// A line slot: filled once by whichever thread receives the reply, read
/// by every task that asked for the line.
type Slot<T> = Arc<OnceLock<Arc<[T]>>>;

/// Line slots of one shard of a read cache, keyed by (rank, line number).
type LineMap<T> = crate::linehash::LineHashMap<Slot<T>>;

/// A fetch of elements `start..end` of rank `owner` into `slot`.
struct Fetch<T> {
    owner: usize,
    start: usize,
    end: usize,
    slot: Slot<T>,
}

/// The communication of one read-cache scope on one rank: it serves other
/// ranks' requests from `local`, sends this rank's fetches and fills their
/// slots from the replies. It is advanced ([`Engine::poll`]) by whichever
/// thread holds its lock: the rank's tasks as they flush and while they
/// wait for a line, and the scope's backstop thread ([`backstop`]) when
/// the tasks are busy elsewhere and after the closure has ended.
struct Engine<'s, T> {
    local: &'s [T],
    me: usize,
    p: usize,
    state: Mutex<EngineState<T>>,
}

/// What an [`Engine`]'s lock guards.
struct EngineState<T> {
    /// The scope's own communicator.
    comm: SimpleCommunicator,
    /// Per owner, the lines asked of it in request order: (elements, slot).
    asked: Vec<VecDeque<(usize, Slot<T>)>>,
    /// Lines asked for whose replies have not arrived.
    outstanding: usize,
    /// Ranks (this one included) known to have finished their closure.
    done_ranks: usize,
    /// Whether this rank's closure has ended (its DONE sent).
    closed: bool,
    /// Sends (requests, replies, DONE) not known to have completed.
    sends: Vec<OwnedSend>,
}

// SAFETY: MPI runs with MPI_THREAD_MULTIPLE, so a communicator may be used
// and a request tested or waited on from any thread; the state is only
// ever touched by one thread at a time, under the engine's mutex, and the
// communicator and requests are freed only when the engine is dropped,
// after every thread of the scope has stopped using it.
unsafe impl<T: Send> Send for EngineState<T> {}

impl<'s, T: Pod + Send + Sync> Engine<'s, T> {
    fn new(comm: SimpleCommunicator, local: &'s [T], me: usize, p: usize) -> Self {
        Engine {
            local,
            me,
            p,
            state: Mutex::new(EngineState {
                comm,
                asked: (0..p).map(|_| VecDeque::new()).collect(),
                outstanding: 0,
                done_ranks: 0,
                closed: false,
                sends: Vec::new(),
            }),
        }
    }

    /// The state, waiting for the lock.
    fn lock(&self) -> std::sync::MutexGuard<'_, EngineState<T>> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// The state if no other thread is advancing it now.
    fn try_lock(&self) -> Option<std::sync::MutexGuard<'_, EngineState<T>>> {
        match self.state.try_lock() {
            Ok(st) => Some(st),
            Err(std::sync::TryLockError::Poisoned(e)) => Some(e.into_inner()),
            Err(std::sync::TryLockError::WouldBlock) => None,
        }
    }

    /// Send the request of `fetch` to its owner.
    fn post(&self, st: &mut EngineState<T>, fetch: Fetch<T>) {
        let Fetch {
            owner,
            start,
            end,
            slot,
        } = fetch;
        let mut req = [0u8; REQUEST_BYTES];
        req[..8].copy_from_slice(&(start as u64).to_le_bytes());
        req[8..].copy_from_slice(&(end as u64).to_le_bytes());
        let send = OwnedSend::start(&st.comm, owner, TAG_REQUEST, Box::new(req));
        st.sends.push(send);
        st.asked[owner].push_back((end - start, slot));
        st.outstanding += 1;
    }

    /// Mark this rank's closure as ended and tell every other rank.
    fn close(&self) {
        let mut st = self.lock();
        if st.closed {
            return;
        }
        st.closed = true;
        st.done_ranks += 1;
        for r in (0..self.p).filter(|&r| r != self.me) {
            let send = OwnedSend::start(&st.comm, r, TAG_DONE, Box::new([1]));
            st.sends.push(send);
        }
    }

    /// Whether the scope can end on this rank: its closure has ended,
    /// every rank's has, and every line it asked for has arrived.
    fn finished(&self, st: &EngineState<T>) -> bool {
        st.closed && st.done_ranks == self.p && st.outstanding == 0
    }

    /// Handle every message that has arrived (answer requests, fill slots
    /// from replies, count DONEs) and drop completed sends; whether there
    /// was any message.
    fn poll(&self, st: &mut EngineState<T>) -> bool {
        let (me, elem) = (self.me, size_of::<T>());
        let mut active = false;
        while let Some((msg, status)) = st.comm.any_process().immediate_matched_probe() {
            active = true;
            let src = status.source_rank() as usize;
            let bytes = status.count(u8::equivalent_datatype()) as usize;
            match status.tag() {
                TAG_REQUEST => {
                    let mut req = [0u8; REQUEST_BYTES];
                    assert!(
                        bytes == REQUEST_BYTES,
                        "benzine-mdl: read cache of {}: a request of {bytes} bytes from {}",
                        Rank(me),
                        Rank(src)
                    );
                    msg.matched_receive_into(&mut req[..]);
                    let start = u64::from_le_bytes(req[..8].try_into().expect("8 bytes")) as usize;
                    let end = u64::from_le_bytes(req[8..].try_into().expect("8 bytes")) as usize;
                    assert!(
                        start <= end && end <= self.local.len(),
                        "benzine-mdl: read cache of {}: {} asked for elements {start}..{end} of {}",
                        Rank(me),
                        Rank(src),
                        self.local.len()
                    );
                    let line: Box<[u8]> = as_bytes(&self.local[start..end]).into();
                    let send = OwnedSend::start(&st.comm, src, TAG_REPLY, line);
                    st.sends.push(send);
                }
                TAG_REPLY => {
                    let (n, slot) = st.asked[src].pop_front().unwrap_or_else(|| {
                        panic!(
                            "benzine-mdl: read cache of {}: a reply from {} that nobody asked for",
                            Rank(me),
                            Rank(src)
                        )
                    });
                    assert!(
                        bytes == n * elem,
                        "benzine-mdl: read cache of {}: a reply of {bytes} bytes from {} for a \
                         line of {n} elements of {elem} bytes",
                        Rank(me),
                        Rank(src)
                    );
                    // Made in place as the `Arc` the walk's lines share.
                    let mut line: Arc<[T]> = std::iter::repeat_n(T::zeroed(), n).collect();
                    let buf = Arc::get_mut(&mut line).expect("a line nobody else holds yet");
                    msg.matched_receive_into(as_bytes_mut(buf));
                    assert!(
                        slot.set(line).is_ok(),
                        "benzine-mdl: read cache of {}: a line filled twice",
                        Rank(me)
                    );
                    st.outstanding -= 1;
                }
                TAG_DONE => {
                    let mut one = [0u8; 1];
                    msg.matched_receive_into(&mut one[..]);
                    st.done_ranks += 1;
                }
                tag => panic!(
                    "benzine-mdl: read cache of {}: a message with unknown tag {tag} from {}",
                    Rank(me),
                    Rank(src)
                ),
            }
        }
        st.sends.retain_mut(|s| !s.test());
        active
    }
}

/// Closes the engine when dropped (also when the closure unwinds), so
/// that the backstop thread, which the scope joins, can end.
struct CloseOnDrop<'a, 's, T: Pod + Send + Sync>(&'a Engine<'s, T>, std::thread::Thread);

impl<T: Pod + Send + Sync> Drop for CloseOnDrop<'_, '_, T> {
    fn drop(&mut self) {
        self.0.close();
        self.1.unpark();
    }
}

/// A nonblocking send that owns its buffer (`MPI_Isend`).
///
/// The buffer is a `Box` whose heap block never moves while the struct
/// moves; dropping an unfinished send waits for it (`MPI_Wait`), and if
/// the struct were leaked instead, the buffer would leak with it, so MPI
/// never reads freed memory either way.
struct OwnedSend {
    request: ffi::MPI_Request,
    _buf: Box<[u8]>,
}

impl OwnedSend {
    /// Start sending `buf` to rank `dest` of `comm` with `tag`.
    fn start(comm: &SimpleCommunicator, dest: usize, tag: i32, buf: Box<[u8]>) -> OwnedSend {
        let len = count(buf.len(), "a read-cache reply");
        let mut request = std::mem::MaybeUninit::<ffi::MPI_Request>::uninit();
        // SAFETY: `buf` points at `len` initialised bytes that stay valid
        // and unmodified until the request completes (see the type's doc);
        // the datatype is MPI_UINT8_T; `comm` is a live communicator;
        // `request` is written by MPI_Isend before it is read (MPI's
        // default error handler aborts instead of returning an error).
        unsafe {
            ffi::MPI_Isend(
                buf.as_ptr().cast::<c_void>(),
                len,
                u8::equivalent_datatype().as_raw(),
                dest as c_int,
                tag,
                comm.as_raw(),
                request.as_mut_ptr(),
            );
            OwnedSend {
                request: request.assume_init(),
                _buf: buf,
            }
        }
    }

    /// Whether the send has completed (`MPI_Test`).
    fn test(&mut self) -> bool {
        // SAFETY: `MPI_REQUEST_NULL` is a constant of the MPI library.
        if self.request == unsafe { ffi::RSMPI_REQUEST_NULL } {
            return true;
        }
        let mut flag: c_int = 0;
        // SAFETY: `self.request` is an active request from MPI_Isend (or
        // the null request once completed, which MPI_Test accepts);
        // MPI_STATUS_IGNORE is allowed for the status.
        unsafe {
            ffi::MPI_Test(&mut self.request, &mut flag, ffi::RSMPI_STATUS_IGNORE);
        }
        flag != 0
    }
}

impl Drop for OwnedSend {
    fn drop(&mut self) {
        if !self.test() {
            // SAFETY: as in `test`; MPI_Wait completes the request before
            // the buffer is freed.
            unsafe {
                ffi::MPI_Wait(&mut self.request, ffi::RSMPI_STATUS_IGNORE);
            }
        }
    }
}

// SAFETY: MPI runs with MPI_THREAD_MULTIPLE, so a request may be tested,
// waited on and freed from any thread, not only the one that started it;
// the buffer is owned (see the type's doc).
unsafe impl Send for OwnedSend {}

/// The backstop thread of one read-cache scope on one rank. While the
/// closure runs, the rank's tasks advance the engine as they flush and
/// wait; this thread advances it too, so that a rank whose tasks are busy
/// between flushes still answers other ranks' requests at once: after it
/// found work it yields for a few polls, and when idle it sleeps in
/// growing steps up to [`MAX_BACKSTOP_SLEEP`]. Once the closure has ended
/// it serves alone, sleeping up to [`MAX_IDLE_SLEEP`], until every rank's
/// closure has ended and every line this rank asked for has arrived.
fn backstop<T: Pod + Send + Sync>(engine: &Engine<'_, T>) {
    let mut idle = 0u32;
    let mut sleep = MIN_IDLE_SLEEP;
    let sends = loop {
        let (active, closed) = {
            let mut st = engine.lock();
            let active = engine.poll(&mut st);
            if engine.finished(&st) {
                break std::mem::take(&mut st.sends);
            }
            (active, st.closed)
        };
        if active {
            idle = 0;
            sleep = MIN_IDLE_SLEEP;
            continue;
        }
        idle += 1;
        if idle < IDLE_SPINS {
            // Work was just seen: stay responsive for a few polls (a yield
            // costs far less than a timed wake-up on this VM). Then sleep
            // even while a reply is due: on a machine with fewer cores
            // than threads, yielding in a loop takes the core from the
            // ranks' own workers (measured: 2 ranks on 2 cores ran a
            // 10^6-particle walk at the speed of one).
            std::thread::yield_now();
        } else {
            let max = if closed {
                MAX_IDLE_SLEEP
            } else {
                MAX_BACKSTOP_SLEEP
            };
            std::thread::park_timeout(sleep);
            sleep = (sleep * 2).min(max);
        }
    };
    // Dropping the sends waits for the ones still in flight; their
    // receivers are still serving (they await these replies, or DONE).
    drop(sends);
}

/// The read cache of one rank during [`MpiMdl::with_read_cache`].
struct MpiReadCache<'s, T> {
    me: usize,
    /// Every rank's number of elements, by rank.
    lens: Vec<usize>,
    local: &'s [T],
    line_len: usize,
    /// Lines keyed by (rank, line number), sharded to limit contention
    /// between rayon tasks. Never iterated.
    shards: Box<[Mutex<LineMap<T>>]>,
    /// The scope's communication (`None` in a one-rank world, or when no
    /// rank exposed anything).
    engine: Option<&'s Engine<'s, T>>,
    /// Fetches not yet sent (at most [`FETCH_BATCH`]).
    queued: Mutex<Vec<Fetch<T>>>,
    requests: AtomicU64,
    hits: AtomicU64,
    misses: AtomicU64,
    bytes: AtomicU64,
    /// Reads that waited for their line, and the nanoseconds they waited.
    blocked: AtomicU64,
    blocked_ns: AtomicU64,
}

impl<'s, T: Pod> MpiReadCache<'s, T> {
    fn new(
        me: usize,
        lens: Vec<usize>,
        local: &'s [T],
        line_len: usize,
        engine: Option<&'s Engine<'s, T>>,
    ) -> Self {
        MpiReadCache {
            me,
            lens,
            local,
            line_len,
            shards: (0..SHARDS)
                .map(|_| Mutex::new(LineMap::default()))
                .collect(),
            engine,
            queued: Mutex::new(Vec::new()),
            requests: AtomicU64::new(0),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            bytes: AtomicU64::new(0),
            blocked: AtomicU64::new(0),
            blocked_ns: AtomicU64::new(0),
        }
    }
}

impl<T: Pod + Send + Sync> MpiReadCache<'_, T> {
    /// The slot of the line holding element `index` of remote rank `rank`
    /// (of `len` elements), and its first element; if the line was neither
    /// cached nor asked for, it is asked for now (its bytes counted) and
    /// `true` is returned with it.
    fn slot_of(&self, rank: Rank, index: usize, len: usize) -> (Slot<T>, usize, bool) {
        let line = index / self.line_len;
        let start = line * self.line_len;
        let shard = line.wrapping_mul(self.lens.len()).wrapping_add(rank.0) % SHARDS;
        let (slot, first) = {
            let mut map = self.shards[shard]
                .lock()
                .unwrap_or_else(PoisonError::into_inner);
            match map.entry((rank.0, line)) {
                std::collections::hash_map::Entry::Occupied(e) => (Arc::clone(e.get()), false),
                std::collections::hash_map::Entry::Vacant(e) => {
                    (Arc::clone(e.insert(Arc::new(OnceLock::new()))), true)
                }
            }
        };
        if first {
            let end = (start + self.line_len).min(len);
            self.bytes
                .fetch_add(((end - start) * size_of::<T>()) as u64, Ordering::Relaxed);
            let mut queued = self.queued.lock().unwrap_or_else(PoisonError::into_inner);
            queued.push(Fetch {
                owner: rank.0,
                start,
                end,
                slot: Arc::clone(&slot),
            });
            if queued.len() >= FETCH_BATCH {
                self.send_queued(&mut queued, true);
            }
        }
        (slot, start, first)
    }

    /// Send the queued fetches, then handle what has arrived; unless
    /// `wait`, only if no other thread is advancing the engine (the
    /// fetches then stay queued for the next flush or wait).
    fn send_queued(&self, queued: &mut Vec<Fetch<T>>, wait: bool) {
        let engine = self
            .engine
            .expect("a scope with remote elements has an engine");
        let Some(mut st) = (if wait {
            Some(engine.lock())
        } else {
            engine.try_lock()
        }) else {
            return;
        };
        for fetch in queued.drain(..) {
            engine.post(&mut st, fetch);
        }
        engine.poll(&mut st);
    }

    /// [`ReadCache::flush`], and if `wait`, send the queued fetches even
    /// if that means waiting for the engine's lock.
    fn flush_queued(&self, wait: bool) {
        {
            let mut queued = self.queued.lock().unwrap_or_else(PoisonError::into_inner);
            if !queued.is_empty() {
                self.send_queued(&mut queued, wait);
                return;
            }
        }
        // Nothing to send: answer what has arrived, unless another thread
        // is doing so.
        if let Some(engine) = self.engine
            && let Some(mut st) = engine.try_lock()
        {
            engine.poll(&mut st);
        }
    }

    /// Wait until `slot` is filled ([`wait_until`]), advancing the engine
    /// meanwhile if no other thread is.
    fn wait_for(&self, slot: &Slot<T>) {
        wait_until(|| {
            slot.get().is_some() || {
                // Also sends the line's fetch if it is still queued.
                self.flush_queued(false);
                slot.get().is_some()
            }
        });
    }
}

impl<T: Pod + Send + Sync> MpiReadCache<'_, T> {
    /// The length `rank` exposed, after checking that `index` is below it
    /// (a read out of range is a bug in the caller: it panics, naming both
    /// ranks and the length).
    fn checked_len(&self, rank: Rank, index: usize) -> usize {
        let len = self.len_of(rank);
        assert!(
            index < len,
            "benzine-mdl: read cache of {}: index {index} out of range for {rank}, which exposed {len} elements",
            Rank(self.me)
        );
        len
    }

    /// The filled slot of the line holding remote element `index` of
    /// `rank` (of `len` elements) and the line's first index, waiting for
    /// it if it is on its way; counted as a request, a miss if this call
    /// asked for it.
    fn fetched(&self, rank: Rank, index: usize, len: usize) -> (Slot<T>, usize) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        let (slot, start, first) = self.slot_of(rank, index, len);
        if first {
            self.misses.fetch_add(1, Ordering::Relaxed);
        } else {
            self.hits.fetch_add(1, Ordering::Relaxed);
        }
        if slot.get().is_some() {
            return (slot, start);
        }
        self.flush();
        // Not arrived yet: timed, so that a profile can tell waiting on
        // the network from walking (docs/parallel.md).
        let t = Instant::now();
        self.wait_for(&slot);
        self.blocked.fetch_add(1, Ordering::Relaxed);
        self.blocked_ns
            .fetch_add(t.elapsed().as_nanos() as u64, Ordering::Relaxed);
        (slot, start)
    }

    /// As [`MpiReadCache::fetched`] if the line has arrived; otherwise
    /// `None`, the line asked for if it was not (a `None` is not counted
    /// as a request, as a prefetch is not).
    fn try_fetched(&self, rank: Rank, index: usize, len: usize) -> Option<(Slot<T>, usize)> {
        let (slot, start, first) = self.slot_of(rank, index, len);
        if slot.get().is_none() {
            if !first {
                // Asked for before and still missing: make sure it is on
                // its way (a caller may be polling for it).
                self.flush();
            }
            return None;
        }
        // Arrived: counted as a read that did not wait (a miss only if
        // this call asked for the line and it came at once).
        self.requests.fetch_add(1, Ordering::Relaxed);
        if first {
            self.misses.fetch_add(1, Ordering::Relaxed);
        } else {
            self.hits.fetch_add(1, Ordering::Relaxed);
        }
        Some((slot, start))
    }
}

/// The line a filled slot holds ([`MpiReadCache::fetched`] and
/// [`MpiReadCache::try_fetched`] return only filled ones).
fn filled<T>(slot: &Slot<T>) -> &Arc<[T]> {
    slot.get().expect("a fetched slot is filled")
}

impl<T: Pod + Send + Sync> ReadCache<T> for MpiReadCache<'_, T> {
    fn get(&self, rank: Rank, index: usize) -> T {
        let len = self.checked_len(rank, index);
        if rank.0 == self.me {
            return self.local[index];
        }
        let (slot, start) = self.fetched(rank, index, len);
        filled(&slot)[index - start]
    }

    fn try_get(&self, rank: Rank, index: usize) -> Option<T> {
        let len = self.checked_len(rank, index);
        if rank.0 == self.me {
            return Some(self.local[index]);
        }
        let (slot, start) = self.try_fetched(rank, index, len)?;
        Some(filled(&slot)[index - start])
    }

    fn line_len(&self) -> usize {
        self.line_len
    }

    fn line(&self, rank: Rank, index: usize) -> Line<'_, T> {
        let len = self.checked_len(rank, index);
        if rank.0 == self.me {
            return Line::within(self.local, index, self.line_len);
        }
        let (slot, start) = self.fetched(rank, index, len);
        Line::shared(start, Arc::clone(filled(&slot)))
    }

    fn try_line(&self, rank: Rank, index: usize) -> Option<Line<'_, T>> {
        let len = self.checked_len(rank, index);
        if rank.0 == self.me {
            return Some(Line::within(self.local, index, self.line_len));
        }
        let (slot, start) = self.try_fetched(rank, index, len)?;
        Some(Line::shared(start, Arc::clone(filled(&slot))))
    }

    fn prefetch(&self, rank: Rank, index: usize) {
        let Some(&len) = self.lens.get(rank.0) else {
            return;
        };
        if rank.0 != self.me && index < len {
            self.slot_of(rank, index, len);
        }
    }

    fn flush(&self) {
        self.flush_queued(true);
    }

    fn len_of(&self, rank: Rank) -> usize {
        *self.lens.get(rank.0).unwrap_or_else(|| {
            panic!(
                "benzine-mdl: read cache of {}: no {rank} in a world of {} ranks",
                Rank(self.me),
                self.lens.len()
            )
        })
    }

    fn stats(&self) -> CacheStats {
        CacheStats {
            requests: self.requests.load(Ordering::Relaxed),
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            bytes: self.bytes.load(Ordering::Relaxed),
            blocked: self.blocked.load(Ordering::Relaxed),
            blocked_ns: self.blocked_ns.load(Ordering::Relaxed),
        }
    }
}
