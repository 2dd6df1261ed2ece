//! The threads backend of [`Mdl`]: P ranks as OS threads of one process.
//!
//! [`ThreadsMdl::run`] starts P ranks as scoped OS threads
//! (`std::thread::scope`), never rayon tasks, so a rank blocked in a
//! collective never holds a rayon worker; rayon gives data parallelism
//! *inside* a rank. [`ThreadsMdl::single`] is a one-rank world on the
//! caller's own thread, for the everyday P = 1 case: its collectives are
//! copies and its caches read the local slice directly.
//!
//! The design follows the MDL of PKDGRAV/GASOLINE (Stadel 2001, PhD thesis,
//! University of Washington: a software cache of remote "lines" of consecutive elements, and a
//! combiner cache whose contributions are merged at the owner when the cache
//! is flushed), with the flush order fixed so that results are bitwise
//! reproducible.
//!
//! # Design
//!
//! - **Mailbox exchange.** Every collective is one *exchange*: each rank
//!   deposits a typed value into its slot of a shared mailbox (a `Mutex`
//!   with a `Condvar`); the last rank to arrive moves all P deposits into
//!   one shared, immutable `Arc`, bumps the *generation* and wakes the
//!   others, who each take a reference and build their answer from it.
//!   Generation counting makes the exchange reusable back to back: a rank
//!   waits until the generation it arrived in has completed, and the next
//!   generation cannot complete (and so cannot overwrite the shared result)
//!   before every rank, including the slowest reader, has arrived in it.
//!   The mailbox drops its reference as soon as the last rank has taken
//!   one. Each deposit carries the collective's name and its Rust type, so
//!   ranks calling different collectives, or the same one with different
//!   element types, panic with a message instead of corrupting data.
//! - **Reductions** gather every rank's vector and every rank folds them
//!   itself in rank order `((r0 op r1) op r2) ...`, so all ranks get the
//!   same bits.
//! - **Read cache.** At entry the ranks exchange the address, length and
//!   element type of their local slices; after that, a read of rank `r`'s
//!   element fetches (copies) the whole line of `line_len` consecutive
//!   elements containing it, clipped at the end of the slice, into a
//!   cache sharded over 64 `Mutex<HashMap>`s (a multiply-rotate hash)
//!   keyed by `(rank, line)`, and later reads of that line are served
//!   from the copy. The miss is filled
//!   under the shard's lock, so every line is fetched at most once and
//!   `hits + misses == requests` exactly once the readers have joined.
//!   Reads of the calling rank's own elements go straight to its slice.
//!   `prefetch` copies a line in the same way without a request, so the
//!   statistics match the MPI backend's for the same reads and hints. At
//!   exit a *latch* holds every rank in the scope until all have finished
//!   their closures, so a rank that finishes early "keeps serving" simply by
//!   keeping its slice alive.
//! - **Combiner.** Contributions are merged per target `(rank, index)` in a
//!   `BTreeMap` in the order they were added. At close the map is split by
//!   owner in index order (the map's own order), shipped with the same
//!   exchange as [`Mdl::all_to_all_v`], and every owner applies what it
//!   received by source rank `0..P`, then element index ascending. Nothing
//!   depends on thread timing, so the bits are reproducible.
//!
//! # Panics
//!
//! A panic on one rank *poisons* the world: every rank waiting in, or later
//! entering, a collective panics too (with a message naming the rank that
//! panicked first), and [`ThreadsMdl::run`] re-raises the first rank's own
//! panic once all ranks have ended. A rank that returns from its closure
//! while others wait in a collective it will never join (the ranks called
//! different sequences of collectives) is reported the same way instead of
//! deadlocking.
//!
//! # Soundness
//!
//! The only `unsafe` is in [`ThreadsMdl::with_read_cache`], which turns the
//! other ranks' published `(address, length)` back into slices. It holds
//! because
//!
//! 1. each address came from a live `&[T]` of the same type `T` (checked
//!    through `TypeId` before any slice is made);
//! 2. the owner holds that shared borrow for its whole call of
//!    `with_read_cache`, so the data is neither freed nor mutated (and `T:
//!    Pod` forbids interior mutability);
//! 3. the exchange publishes every address before anyone reads one, and the
//!    exit latch keeps every owner inside its call until every rank has
//!    dropped its view of the slices. A panic inside a closure is caught,
//!    poisons the world (so ranks blocked in a nested collective unwind to
//!    their own latch), waits at the latch like a normal exit, and is then
//!    re-raised: an unwinding rank never frees data another rank still reads;
//! 4. the mutexes of the exchange and the latch order the owner's writes
//!    before the readers' reads, and the readers' reads before the owner's
//!    return.
//!
//! # Memory cost
//!
//! - Collectives hold one copy of every rank's contribution in the mailbox
//!   until the last rank has built its answer: `all_reduce` of `n` elements
//!   costs `P n size_of::<T>()` bytes transiently, `all_gather` and
//!   `all_to_all_v` one copy of the data sent.
//! - The read cache does not copy the ranks' data at entry: remote reads go
//!   through pointers to the owners' slices. Each rank's cache holds one
//!   copy of every remote line it touched (the `bytes` statistic) plus a
//!   hash-map entry per line, freed when the scope closes.
//! - The combiner holds one `BTreeMap` entry per distinct target element
//!   (own rank included), then the same data once more in transit at close.

use std::any::{Any, TypeId, type_name};
use std::mem::size_of;
use std::panic::{self, AssertUnwindSafe};
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};

use crate::pending::PendingCombiner;
use crate::{CacheStats, Combiner, Line, Mdl, Pod, Rank, ReadCache, ReduceOp, Reducible};

/// One rank's typed contribution to an exchange.
type Item = Box<dyn Any + Send + Sync>;

/// A deposit in the mailbox: which collective it belongs to, and its value.
struct Deposit {
    tag: &'static str,
    item: Item,
}

/// The mailbox state, guarded by [`World::state`].
struct State {
    /// Number of completed exchanges.
    generation: u64,
    /// Ranks that have deposited in the current generation.
    arrived: usize,
    /// The current generation's deposits, by rank.
    slots: Vec<Option<Deposit>>,
    /// The last completed generation's deposits, until every rank took them.
    result: Option<Arc<Vec<Deposit>>>,
    /// Ranks that have yet to take `result`.
    readers_left: usize,
    /// The first rank that panicked, if any: the world is poisoned.
    panicked: Option<usize>,
    /// The first rank that returned from its closure in [`ThreadsMdl::run`].
    returned: Option<usize>,
}

/// What the ranks of one world share.
struct World {
    size: usize,
    state: Mutex<State>,
    cv: Condvar,
}

impl World {
    fn new(size: usize) -> Self {
        World {
            size,
            state: Mutex::new(State {
                generation: 0,
                arrived: 0,
                slots: (0..size).map(|_| None).collect(),
                result: None,
                readers_left: 0,
                panicked: None,
                returned: None,
            }),
            cv: Condvar::new(),
        }
    }

    /// Lock the state. A std mutex is only poisoned if our own bookkeeping
    /// panicked while holding it; the world's own poison flag is what tells
    /// ranks to stop, so std's flag is ignored.
    fn lock(&self) -> MutexGuard<'_, State> {
        self.state.lock().unwrap_or_else(PoisonError::into_inner)
    }

    /// Mark the world poisoned by a panic on `rank` and wake every waiter.
    fn poison(&self, rank: usize) {
        let mut s = self.lock();
        s.panicked.get_or_insert(rank);
        drop(s);
        self.cv.notify_all();
    }

    /// Record that `rank` returned from its closure, and wake every waiter.
    fn mark_returned(&self, rank: usize) {
        let mut s = self.lock();
        s.returned.get_or_insert(rank);
        drop(s);
        self.cv.notify_all();
    }

    /// Deposit `item` for rank `me` and wait until every rank has deposited;
    /// returns all deposits, indexed by rank. Panics if the world is
    /// poisoned, or can never complete the exchange.
    fn exchange(&self, me: usize, tag: &'static str, item: Item) -> Arc<Vec<Deposit>> {
        let mut s = self.lock();
        if let Some(r) = s.panicked {
            drop(s);
            panic!(
                "benzine-mdl: {} panicked, so {} cannot enter {tag}",
                Rank(r),
                Rank(me)
            );
        }
        assert!(
            s.slots[me].is_none(),
            "benzine-mdl: {} entered {tag} twice at once (collectives must be called from the rank's own thread)",
            Rank(me)
        );
        s.slots[me] = Some(Deposit { tag, item });
        s.arrived += 1;
        if s.arrived == self.size {
            let all: Vec<Deposit> = s
                .slots
                .iter_mut()
                .map(|d| d.take().expect("every rank has deposited"))
                .collect();
            let all = Arc::new(all);
            s.arrived = 0;
            s.generation += 1;
            // The previous generation's result was taken by every rank before
            // any of them could arrive in this one.
            debug_assert!(s.result.is_none());
            if self.size > 1 {
                s.result = Some(Arc::clone(&all));
                s.readers_left = self.size - 1;
            }
            drop(s);
            self.cv.notify_all();
            return all;
        }
        let my_generation = s.generation;
        loop {
            // Completion is checked first: an exchange that completed is
            // delivered even if the world was poisoned just after, so all or
            // none of the ranks get its result.
            if s.generation != my_generation {
                let all = Arc::clone(s.result.as_ref().expect("result kept for every reader"));
                s.readers_left -= 1;
                if s.readers_left == 0 {
                    s.result = None;
                }
                return all;
            }
            if let Some(r) = s.panicked {
                drop(s);
                panic!(
                    "benzine-mdl: {} panicked, so the {tag} that {} waits in cannot complete",
                    Rank(r),
                    Rank(me)
                );
            }
            if let Some(r) = s.returned {
                drop(s);
                panic!(
                    "benzine-mdl: {} returned from its closure while {} waits in {tag}: \
                     the ranks called different sequences of collectives",
                    Rank(r),
                    Rank(me)
                );
            }
            s = self.cv.wait(s).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// The deposits of one exchange as values of type `V`, by rank. Panics if
/// any rank deposited for another collective or another type.
fn typed<'a, V: Any>(all: &'a [Deposit], me: usize, tag: &'static str) -> Vec<&'a V> {
    all.iter()
        .enumerate()
        .map(|(r, d)| {
            assert!(
                d.tag == tag,
                "benzine-mdl: mismatched collectives: {} called {tag} while {} called {}",
                Rank(me),
                Rank(r),
                d.tag
            );
            d.item.downcast_ref::<V>().unwrap_or_else(|| {
                panic!(
                    "benzine-mdl: {} called {tag} with type {} but {} with another type",
                    Rank(me),
                    type_name::<V>(),
                    Rank(r)
                )
            })
        })
        .collect()
}

/// A count-down latch: each of `n` parties arrives once and waits until all
/// have. It ignores the world's poison on purpose, because it is what keeps
/// an unwinding rank's data alive while others may still read it.
struct Latch {
    left: Mutex<usize>,
    cv: Condvar,
}

impl Latch {
    fn new(n: usize) -> Self {
        Latch {
            left: Mutex::new(n),
            cv: Condvar::new(),
        }
    }

    fn arrive_and_wait(&self) {
        let mut left = self.left.lock().unwrap_or_else(PoisonError::into_inner);
        *left -= 1;
        if *left == 0 {
            drop(left);
            self.cv.notify_all();
            return;
        }
        while *left > 0 {
            left = self.cv.wait(left).unwrap_or_else(PoisonError::into_inner);
        }
    }
}

/// What a rank publishes when it opens a read cache.
struct Exposed {
    /// Address of the first element of the rank's local slice.
    addr: usize,
    /// Number of elements of the slice.
    len: usize,
    /// The element type, checked before any address is used.
    ty: TypeId,
    /// The scope's exit latch; rank 0 provides it for everyone.
    latch: Option<Arc<Latch>>,
}

/// Number of lock shards of a read cache: enough that rayon tasks of one
/// rank rarely contend on this 2–16 core scale.
const SHARDS: usize = 64;

/// Stack size of a rank's thread, bytes: that of a typical main thread,
/// since a rank runs what would be `main` under MPI (recursive tree walks).
const RANK_STACK_BYTES: usize = 8 << 20;

/// One rank's handle to a world of ranks running as threads of this process.
///
/// Obtain it from [`ThreadsMdl::run`] (P ranks) or [`ThreadsMdl::single`]
/// (one rank on the calling thread). Collectives must be called from the
/// rank's own thread, never from rayon tasks inside it.
pub struct ThreadsMdl {
    rank: usize,
    world: Arc<World>,
}

impl std::fmt::Debug for ThreadsMdl {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("ThreadsMdl")
            .field("rank", &self.rank)
            .field("size", &self.world.size)
            .finish()
    }
}

impl ThreadsMdl {
    /// A one-rank world on the calling thread: collectives are copies, the
    /// caches read the local slice. No thread is started.
    pub fn single() -> Self {
        ThreadsMdl {
            rank: 0,
            world: Arc::new(World::new(1)),
        }
    }

    /// Run `f` on `p` ranks, each an OS thread, and return the results
    /// indexed by rank. With `p == 1`, `f` runs on the calling thread with a
    /// [`ThreadsMdl::single`] handle.
    ///
    /// If any rank panics, every rank blocked in (or later entering) a
    /// collective panics too, and once all ranks have ended the first rank's
    /// panic is re-raised here. Panics if `p == 0` or a thread cannot be
    /// started.
    ///
    /// Each rank's thread has an 8 MiB stack, named `benzine-rank-<r>`.
    pub fn run<R: Send, F: Fn(&ThreadsMdl) -> R + Sync>(p: usize, f: F) -> Vec<R> {
        assert!(
            p >= 1,
            "benzine-mdl: ThreadsMdl::run needs at least one rank"
        );
        if p == 1 {
            return vec![f(&ThreadsMdl::single())];
        }
        let world = Arc::new(World::new(p));
        let mut spawn_error = None;
        let outcomes: Vec<std::thread::Result<R>> = std::thread::scope(|s| {
            let mut handles = Vec::with_capacity(p);
            for rank in 0..p {
                let mdl = ThreadsMdl {
                    rank,
                    world: Arc::clone(&world),
                };
                let f = &f;
                let spawned = std::thread::Builder::new()
                    .name(format!("benzine-rank-{rank}"))
                    .stack_size(RANK_STACK_BYTES)
                    .spawn_scoped(s, move || {
                        let out = panic::catch_unwind(AssertUnwindSafe(|| f(&mdl)));
                        match &out {
                            Ok(_) => mdl.world.mark_returned(rank),
                            Err(_) => mdl.world.poison(rank),
                        }
                        out
                    });
                match spawned {
                    Ok(h) => handles.push(h),
                    Err(e) => {
                        // The ranks already running will panic in their next
                        // collective, so the scope still ends.
                        world.poison(rank);
                        spawn_error = Some((rank, e));
                        break;
                    }
                }
            }
            handles
                .into_iter()
                .map(|h| h.join().and_then(|out| out))
                .collect()
        });
        if let Some((rank, e)) = spawn_error {
            panic!(
                "benzine-mdl: cannot start the thread of {}: {e}",
                Rank(rank)
            );
        }
        if outcomes.iter().any(Result::is_err) {
            let first = world.lock().panicked.unwrap_or(0);
            let mut payloads: Vec<_> = outcomes.into_iter().map(Result::err).collect();
            let payload = payloads[first]
                .take()
                .or_else(|| payloads.into_iter().flatten().next())
                .expect("some rank panicked");
            panic::resume_unwind(payload);
        }
        outcomes
            .into_iter()
            .map(|out| out.unwrap_or_else(|_| unreachable!("no rank panicked")))
            .collect()
    }

    /// Exchange owned per-destination vectors: `send[r]` goes to rank `r`;
    /// returns what each rank sent here, by source rank.
    fn exchange_vecs<V: Send + 'static>(
        &self,
        tag: &'static str,
        send: Vec<Vec<V>>,
    ) -> Vec<Vec<V>> {
        let p = self.world.size;
        assert!(
            send.len() == p,
            "benzine-mdl: {tag} on {} was given {} send buffers for {p} ranks",
            Rank(self.rank),
            send.len()
        );
        if p == 1 {
            return send;
        }
        let boxes: Vec<Mutex<Vec<V>>> = send.into_iter().map(Mutex::new).collect();
        let all = self.world.exchange(self.rank, tag, Box::new(boxes));
        typed::<Vec<Mutex<Vec<V>>>>(&all, self.rank, tag)
            .into_iter()
            .map(|from| {
                // Only this rank ever takes its own piece of each sender's list.
                let mut piece = from[self.rank]
                    .lock()
                    .unwrap_or_else(PoisonError::into_inner);
                std::mem::take(&mut *piece)
            })
            .collect()
    }
}

impl Mdl for ThreadsMdl {
    fn rank(&self) -> Rank {
        Rank(self.rank)
    }

    fn size(&self) -> usize {
        self.world.size
    }

    fn barrier(&self) {
        if self.world.size == 1 {
            return;
        }
        let all = self.world.exchange(self.rank, "barrier", Box::new(()));
        typed::<()>(&all, self.rank, "barrier");
    }

    fn all_reduce<T: Reducible>(&self, data: &mut [T], op: ReduceOp) {
        if self.world.size == 1 {
            return;
        }
        const TAG: &str = "all_reduce";
        let all = self
            .world
            .exchange(self.rank, TAG, Box::new((op, data.to_vec())));
        let parts = typed::<(ReduceOp, Vec<T>)>(&all, self.rank, TAG);
        for (r, (their_op, part)) in parts.iter().enumerate() {
            assert!(
                *their_op == op && part.len() == data.len(),
                "benzine-mdl: all_reduce: {} passed {op:?} over {} elements but {} passed {their_op:?} over {}",
                Rank(self.rank),
                data.len(),
                Rank(r),
                part.len()
            );
        }
        for (i, out) in data.iter_mut().enumerate() {
            let mut acc = parts[0].1[i];
            for (_, part) in &parts[1..] {
                acc = T::reduce(acc, part[i], op);
            }
            *out = acc;
        }
    }

    fn all_gather<T: Pod + Send + Sync>(&self, send: &[T]) -> Vec<Vec<T>> {
        if self.world.size == 1 {
            return vec![send.to_vec()];
        }
        const TAG: &str = "all_gather";
        let all = self.world.exchange(self.rank, TAG, Box::new(send.to_vec()));
        typed::<Vec<T>>(&all, self.rank, TAG)
            .into_iter()
            .cloned()
            .collect()
    }

    fn broadcast<T: Pod + Send + Sync>(&self, root: Rank, data: &mut Vec<T>) {
        let p = self.world.size;
        assert!(
            root.0 < p,
            "benzine-mdl: broadcast from {root} in a world of {p} ranks"
        );
        if p == 1 {
            return;
        }
        const TAG: &str = "broadcast";
        let mine = (root, (root.0 == self.rank).then(|| data.clone()));
        let all = self.world.exchange(self.rank, TAG, Box::new(mine));
        let parts = typed::<(Rank, Option<Vec<T>>)>(&all, self.rank, TAG);
        for (r, (their_root, _)) in parts.iter().enumerate() {
            assert!(
                *their_root == root,
                "benzine-mdl: broadcast: {} names root {root} but {} names {their_root}",
                Rank(self.rank),
                Rank(r)
            );
        }
        if root.0 != self.rank {
            data.clone_from(parts[root.0].1.as_ref().expect("the root sent its data"));
        }
    }

    fn all_to_all_v<T: Pod + Send + Sync>(&self, send: &[Vec<T>]) -> Vec<Vec<T>> {
        self.exchange_vecs("all_to_all_v", send.to_vec())
    }

    fn with_read_cache<T, R, F>(&self, local: &[T], line_len: usize, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        F: FnOnce(&dyn ReadCache<T>) -> R,
    {
        const TAG: &str = "with_read_cache";
        assert!(
            line_len >= 1,
            "benzine-mdl: with_read_cache on {} with a line length of 0",
            Rank(self.rank)
        );
        let p = self.world.size;
        if p == 1 {
            let cache = ThreadsReadCache::new(0, vec![local], line_len);
            let out = f(&cache);
            return (out, cache.stats());
        }
        let mine = Exposed {
            addr: local.as_ptr() as usize,
            len: local.len(),
            ty: TypeId::of::<T>(),
            latch: (self.rank == 0).then(|| Arc::new(Latch::new(p))),
        };
        let all = self.world.exchange(self.rank, TAG, Box::new(mine));
        let exposed = typed::<Exposed>(&all, self.rank, TAG);
        // From here on every rank holds the published addresses, so every
        // rank must reach the latch before leaving, even when unwinding.
        let latch = Arc::clone(exposed[0].latch.as_ref().expect("rank 0 sends the latch"));
        let type_ok = exposed.iter().all(|e| e.ty == TypeId::of::<T>());
        let slices: Vec<&[T]> = if type_ok {
            exposed
                .iter()
                .enumerate()
                .map(|(r, e)| {
                    if r == self.rank {
                        local
                    } else {
                        // SAFETY: `e.addr` and `e.len` are `as_ptr()` and
                        // `len()` of a `&[T]` that rank `r` holds for its
                        // whole call of `with_read_cache`, with the same `T`
                        // (checked above through `TypeId`), so the memory is
                        // a valid, aligned (or, if empty, dangling but
                        // aligned and non-null) initialised `[T]`. Rank `r`
                        // cannot return, and so cannot end that borrow or
                        // free the data, before this rank arrives at the
                        // latch below, which happens after `cache` (the only
                        // holder of these slices) is dropped, also when `f`
                        // panics. The shared borrow and `T: Pod` (no
                        // interior mutability) mean nobody writes the data
                        // meanwhile, and the exchange's mutex orders the
                        // owner's earlier writes before these reads.
                        unsafe { std::slice::from_raw_parts(e.addr as *const T, e.len) }
                    }
                })
                .collect()
        } else {
            Vec::new()
        };
        drop(all);
        let out = if type_ok {
            let cache = ThreadsReadCache::new(self.rank, slices, line_len);
            let out = panic::catch_unwind(AssertUnwindSafe(|| f(&cache)));
            let stats = cache.stats();
            drop(cache);
            out.map(|r| (r, stats))
        } else {
            Err(Box::new(format!(
                "benzine-mdl: with_read_cache: the ranks exposed different element types ({} has {})",
                Rank(self.rank),
                type_name::<T>()
            )) as Box<dyn Any + Send>)
        };
        if out.is_err() {
            // Wake ranks blocked in collectives inside their closures, so
            // that they unwind to this latch too.
            self.world.poison(self.rank);
        }
        latch.arrive_and_wait();
        match out {
            Ok(done) => done,
            Err(payload) => panic::resume_unwind(payload),
        }
    }

    fn with_combiner<T, R, F, C>(&self, local: &mut [T], combine: C, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        C: Fn(&mut T, &T) + Sync,
        F: FnOnce(&mut dyn Combiner<T>) -> R,
    {
        const TAG: &str = "with_combiner";
        let p = self.world.size;
        let lens = if p == 1 {
            vec![local.len()]
        } else {
            let all = self.world.exchange(self.rank, TAG, Box::new(local.len()));
            typed::<usize>(&all, self.rank, TAG)
                .into_iter()
                .copied()
                .collect()
        };
        let mut combiner = PendingCombiner::new(self.rank, lens, &combine);
        let out = f(&mut combiner);
        let PendingCombiner {
            pending, mut stats, ..
        } = combiner;

        // The map iterates by (rank, index), so each list is index-ascending.
        let mut send: Vec<Vec<(usize, T)>> = (0..p).map(|_| Vec::new()).collect();
        for ((r, i), v) in pending {
            send[r].push((i, v));
        }
        let shipped: usize = send
            .iter()
            .enumerate()
            .filter(|&(r, _)| r != self.rank)
            .map(|(_, list)| list.len())
            .sum();
        stats.bytes += (shipped * (size_of::<u64>() + size_of::<T>())) as u64;
        let recv = self.exchange_vecs(TAG, send);
        for list in &recv {
            for (i, v) in list {
                combine(&mut local[*i], v);
            }
        }
        (out, stats)
    }
}

/// Lines fetched by one shard of a read cache, keyed by (rank, line number).
type LineMap<T> = crate::linehash::LineHashMap<Arc<[T]>>;

/// The read cache of one rank during [`ThreadsMdl::with_read_cache`].
struct ThreadsReadCache<'s, T> {
    me: usize,
    /// Every rank's exposed slice, by rank.
    slices: Vec<&'s [T]>,
    line_len: usize,
    /// Fetched lines keyed by (rank, line number), sharded to limit
    /// contention between rayon tasks. Never iterated.
    shards: Box<[Mutex<LineMap<T>>]>,
    requests: AtomicU64,
    hits: AtomicU64,
    misses: AtomicU64,
    bytes: AtomicU64,
}

impl<'s, T: Pod> ThreadsReadCache<'s, T> {
    fn new(me: usize, slices: Vec<&'s [T]>, line_len: usize) -> Self {
        ThreadsReadCache {
            me,
            slices,
            line_len,
            shards: (0..SHARDS)
                .map(|_| Mutex::new(LineMap::default()))
                .collect(),
            requests: AtomicU64::new(0),
            hits: AtomicU64::new(0),
            misses: AtomicU64::new(0),
            bytes: AtomicU64::new(0),
        }
    }

    fn slice(&self, rank: Rank) -> &'s [T] {
        self.slices.get(rank.0).copied().unwrap_or_else(|| {
            panic!(
                "benzine-mdl: read cache of {}: no {rank} in a world of {} ranks",
                Rank(self.me),
                self.slices.len()
            )
        })
    }
}

impl<T: Pod + Send + Sync> ThreadsReadCache<'_, T> {
    /// Rank `rank`'s slice, after checking that `index` is in it (a read
    /// out of range is a bug in the caller: it panics, naming both ranks).
    fn checked_slice(&self, rank: Rank, index: usize) -> &[T] {
        let slice = self.slice(rank);
        assert!(
            index < slice.len(),
            "benzine-mdl: read cache of {}: index {index} out of range for {rank}, which exposed {} elements",
            Rank(self.me),
            slice.len()
        );
        slice
    }

    /// The cached copy of the line holding remote element `index` of
    /// `rank` (`slice`), and the line's first index: copied in and counted
    /// as a miss if absent, a hit if present.
    fn cached_line(&self, rank: Rank, slice: &[T], index: usize) -> (Arc<[T]>, usize) {
        self.requests.fetch_add(1, Ordering::Relaxed);
        let line = index / self.line_len;
        let start = line * self.line_len;
        // Neighbouring lines of one rank land in different shards.
        let shard = line.wrapping_mul(self.slices.len()).wrapping_add(rank.0) % SHARDS;
        let mut map = self.shards[shard]
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if let Some(cached) = map.get(&(rank.0, line)) {
            self.hits.fetch_add(1, Ordering::Relaxed);
            return (Arc::clone(cached), start);
        }
        let end = (start + self.line_len).min(slice.len());
        let fetched: Arc<[T]> = slice[start..end].into();
        map.insert((rank.0, line), Arc::clone(&fetched));
        drop(map);
        self.misses.fetch_add(1, Ordering::Relaxed);
        self.bytes
            .fetch_add(((end - start) * size_of::<T>()) as u64, Ordering::Relaxed);
        (fetched, start)
    }
}

impl<T: Pod + Send + Sync> ReadCache<T> for ThreadsReadCache<'_, T> {
    fn get(&self, rank: Rank, index: usize) -> T {
        let slice = self.checked_slice(rank, index);
        if rank.0 == self.me {
            return slice[index];
        }
        let (line, start) = self.cached_line(rank, slice, index);
        line[index - start]
    }

    fn line_len(&self) -> usize {
        self.line_len
    }

    fn line(&self, rank: Rank, index: usize) -> Line<'_, T> {
        let slice = self.checked_slice(rank, index);
        if rank.0 == self.me {
            return Line::within(slice, index, self.line_len);
        }
        let (line, start) = self.cached_line(rank, slice, index);
        Line::shared(start, line)
    }

    fn try_line(&self, rank: Rank, index: usize) -> Option<Line<'_, T>> {
        Some(self.line(rank, index))
    }

    fn prefetch(&self, rank: Rank, index: usize) {
        // The MPI backend's accounting: the line is copied in (and its
        // bytes counted) if absent; no request, no miss.
        let Some(slice) = self.slices.get(rank.0).copied() else {
            return;
        };
        if rank.0 == self.me || index >= slice.len() {
            return;
        }
        let line = index / self.line_len;
        let start = line * self.line_len;
        let shard = line.wrapping_mul(self.slices.len()).wrapping_add(rank.0) % SHARDS;
        let mut map = self.shards[shard]
            .lock()
            .unwrap_or_else(PoisonError::into_inner);
        if let std::collections::hash_map::Entry::Vacant(e) = map.entry((rank.0, line)) {
            let end = (start + self.line_len).min(slice.len());
            e.insert(slice[start..end].into());
            drop(map);
            self.bytes
                .fetch_add(((end - start) * size_of::<T>()) as u64, Ordering::Relaxed);
        }
    }

    fn len_of(&self, rank: Rank) -> usize {
        self.slice(rank).len()
    }

    fn stats(&self) -> CacheStats {
        CacheStats {
            requests: self.requests.load(Ordering::Relaxed),
            hits: self.hits.load(Ordering::Relaxed),
            misses: self.misses.load(Ordering::Relaxed),
            bytes: self.bytes.load(Ordering::Relaxed),
            ..CacheStats::default()
        }
    }
}
