//! The machine-dependent layer (MDL) of benzine.
//!
//! A computation is split over `size()` *ranks*; each rank owns a domain of
//! particles and runs the same step loop (SPMD). Ranks meet in collectives
//! and read or update one another's data through caches. This crate holds
//! the [`Mdl`] trait that physics code is written against, and its
//! backends:
//!
//! - [`threads`]: P ranks as OS threads of one process (P = 1 is the
//!   everyday case). Ranks are never rayon tasks, so a rank blocked in a
//!   collective never holds a rayon worker; rayon provides data parallelism
//!   *inside* a rank.
//! - `mpi` (cargo feature `mpi`): one rank per MPI process, over rsmpi;
//! - `harness`: run a job on whichever backend the process was started
//!   for (`mpirun` or not), so one test or driver serves both.
//!
//! # Determinism
//!
//! Every reduction gathers the contributions of all ranks and folds them in
//! rank order, so every backend and every thread count gives the same bits.
//! The combiner cache merges contributions at the owner in a fixed order
//! (source rank, then the order in which the source added them).
//!
//! # Rules for callers
//!
//! - Collectives and cache scopes are *collective*: every rank must call the
//!   same sequence of them, from the rank's own thread (never from inside a
//!   rayon task).
//! - While a read cache is open the owner's data must not change; the scope
//!   API enforces this by borrowing the local data for the closure's life.
//!
//! # Example
//!
//! ```
//! use benzine_mdl::{Mdl, ReduceOp, threads::ThreadsMdl};
//! let sums = ThreadsMdl::run(3, |mdl| {
//!     let mut x = [mdl.rank().0 as f64 + 1.0];
//!     mdl.all_reduce(&mut x, ReduceOp::Sum);
//!     x[0]
//! });
//! assert_eq!(sums, vec![6.0, 6.0, 6.0]);
//! ```

pub use bytemuck::{Pod, Zeroable};

use std::sync::Arc;

/// The index of a rank, `0..size`.
#[derive(Clone, Copy, Debug, PartialEq, Eq, PartialOrd, Ord, Hash, Default)]
pub struct Rank(pub usize);

impl std::fmt::Display for Rank {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "rank {}", self.0)
    }
}

/// A reduction operator for [`Mdl::all_reduce`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum ReduceOp {
    /// Sum, folded in rank order 0, 1, ..., P-1.
    Sum,
    /// Minimum.
    Min,
    /// Maximum.
    Max,
}

/// Plain numeric types that [`Mdl::all_reduce`] can fold.
pub trait Reducible: Pod + Send + Sync {
    /// Combine `a` and `b` with `op` (for floats, `Min`/`Max` ignore NaN as
    /// `f64::min` does).
    fn reduce(a: Self, b: Self, op: ReduceOp) -> Self;
}

macro_rules! reducible {
    ($($t:ty),*) => {$(
        impl Reducible for $t {
            #[inline]
            fn reduce(a: Self, b: Self, op: ReduceOp) -> Self {
                match op {
                    ReduceOp::Sum => a + b,
                    ReduceOp::Min => a.min(b),
                    ReduceOp::Max => a.max(b),
                }
            }
        }
    )*};
}
reducible!(f64, f32, i64, u64, i32, u32, usize, isize, u8);

/// Communication statistics of one cache scope.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct CacheStats {
    /// Reads (or contributions) that named an element of another rank.
    pub requests: u64,
    /// Requests answered from a line already in the cache.
    pub hits: u64,
    /// Requests that fetched (or, for a combiner, created) a line. A
    /// [`ReadCache::try_get`] that found its line missing asked for it as
    /// a prefetch does, so the try that later reads it is a hit.
    pub misses: u64,
    /// Bytes moved between ranks (lines fetched, or contributions shipped).
    pub bytes: u64,
    /// Reads that found their line requested (by a miss or a prefetch) but
    /// not yet arrived, and waited for it: where a rank's walk stalls on
    /// the network. Timing-dependent, unlike the fields above; always 0 on
    /// the threads backend, whose reads never wait.
    pub blocked: u64,
    /// Nanoseconds those reads waited, summed over the threads that read.
    pub blocked_ns: u64,
}

impl CacheStats {
    /// Fraction of requests served from the cache (1 when there were none).
    pub fn hit_rate(&self) -> f64 {
        if self.requests == 0 {
            1.0
        } else {
            self.hits as f64 / self.requests as f64
        }
    }

    /// Add another scope's statistics to these.
    pub fn merge(&mut self, other: &CacheStats) {
        self.requests += other.requests;
        self.hits += other.hits;
        self.misses += other.misses;
        self.bytes += other.bytes;
        self.blocked += other.blocked;
        self.blocked_ns += other.blocked_ns;
    }

    /// These statistics without the waits ([`CacheStats::blocked`] and
    /// [`CacheStats::blocked_ns`] zero): the part that depends only on what
    /// was read, the same on every backend and every run.
    #[must_use]
    pub fn without_waits(&self) -> CacheStats {
        CacheStats {
            blocked: 0,
            blocked_ns: 0,
            ..*self
        }
    }
}

/// A run of consecutive elements of one rank, as a read cache holds it:
/// borrowed in place (the rank's own elements, or another thread-rank's in
/// shared memory) or shared with the cache (a line fetched from another
/// process). A caller that reads many elements of one line keeps the
/// `Line` instead of copying each element out of the cache
/// (docs/parallel.md, "Lines, not elements, in the walk's memo").
pub struct Line<'a, T> {
    first: usize,
    data: LineData<'a, T>,
}

/// Where a [`Line`]'s elements are.
enum LineData<'a, T> {
    Borrowed(&'a [T]),
    Shared(Arc<[T]>),
}

impl<T> Clone for Line<'_, T> {
    fn clone(&self) -> Self {
        Line {
            first: self.first,
            data: match &self.data {
                LineData::Borrowed(s) => LineData::Borrowed(s),
                LineData::Shared(a) => LineData::Shared(Arc::clone(a)),
            },
        }
    }
}

impl<'a, T> Line<'a, T> {
    /// The elements `first..first + data.len()` of a rank, read in place.
    pub fn borrowed(first: usize, data: &'a [T]) -> Self {
        Line {
            first,
            data: LineData::Borrowed(data),
        }
    }

    /// The elements `first..first + data.len()` of a rank, held by the
    /// cache (and by this line, for as long as it lives).
    pub fn shared(first: usize, data: Arc<[T]>) -> Self {
        Line {
            first,
            data: LineData::Shared(data),
        }
    }

    /// The line of `line_len` elements of `data` (a rank's whole slice)
    /// that holds element `index`, read in place: it starts at the
    /// multiple of `line_len` at or below `index` and is clipped at the
    /// slice's end.
    pub fn within(data: &'a [T], index: usize, line_len: usize) -> Self {
        let start = index / line_len * line_len;
        let end = (start + line_len).min(data.len());
        Line::borrowed(start, &data[start..end])
    }

    /// The rank's index of the line's first element.
    pub fn first(&self) -> usize {
        self.first
    }

    /// The line's elements, the first being the rank's element
    /// [`Line::first`].
    pub fn as_slice(&self) -> &[T] {
        match &self.data {
            LineData::Borrowed(s) => s,
            LineData::Shared(a) => a,
        }
    }

    /// The rank's element `index`, if the line holds it.
    #[inline]
    pub fn get(&self, index: usize) -> Option<&T> {
        index
            .checked_sub(self.first)
            .and_then(|k| self.as_slice().get(k))
    }
}

/// A read-only view of every rank's elements during a cache scope.
///
/// `get` may be called concurrently from rayon tasks inside the rank.
/// Reads of the calling rank's own elements go straight to its slice and
/// are not counted as requests.
pub trait ReadCache<T: Pod>: Sync {
    /// The element `index` of rank `rank`. Panics only on an index out of
    /// range, which is a bug in the caller, not bad input.
    fn get(&self, rank: Rank, index: usize) -> T;
    /// A hint that element `index` of rank `rank` will be read soon: if its
    /// line is neither cached nor on its way, start fetching it and return
    /// at once (the MPI backend sends the request, with the others asked
    /// for since the last [`ReadCache::flush`] once it holds a few dozen;
    /// the read that needs it later waits only for what is left of the
    /// round trip). Not counted as
    /// a request; the line's bytes are counted when it is fetched, and a
    /// later [`ReadCache::get`] of it is a hit. Own elements and indices
    /// out of range are ignored. The default does nothing.
    fn prefetch(&self, rank: Rank, index: usize) {
        let _ = (rank, index);
    }
    /// The element `index` of rank `rank` if it can be read without
    /// waiting; otherwise `None`, having started to fetch its line as
    /// [`ReadCache::prefetch`] does. A `None` is counted as a prefetch is
    /// (the line's bytes, when this call asked for it); a `Some` as a
    /// [`ReadCache::get`] that did not wait. A caller with other work can
    /// do it and ask again, instead of blocking on the round trip (the
    /// gravity walk keeps several groups in flight this way). The default
    /// always reads, as the backends that never wait do.
    fn try_get(&self, rank: Rank, index: usize) -> Option<T> {
        Some(self.get(rank, index))
    }
    /// Start the fetches asked for so far ([`ReadCache::prefetch`], and
    /// the `try_` reads that returned `None`) that the cache still holds,
    /// and answer what other ranks have asked of this one: the MPI backend
    /// keeps up to a few dozen fetches to send them together, and is
    /// advanced by the tasks that call it (a thread of its own does so
    /// only when they have not for a while). A caller that asks for
    /// several lines and then does other work calls this when it has asked
    /// for them all, and a long loop over the cache calls it regularly.
    /// Without it nothing is lost: a blocking read, a `try_` read that
    /// finds an earlier-asked line still missing, and the end of the scope
    /// send them too. The default does nothing.
    fn flush(&self) {}
    /// The number of consecutive elements the cache fetches and keeps as
    /// one line: element `index` is in line `index / line_len()`, which
    /// holds elements `line * line_len()` up to the next line's first (or
    /// the rank's last). The default, 1, goes with the default
    /// [`ReadCache::line`] and [`ReadCache::try_line`].
    fn line_len(&self) -> usize {
        1
    }
    /// The whole line holding element `index` of rank `rank` (see
    /// [`ReadCache::line_len`]), waiting for it as [`ReadCache::get`]
    /// would, and counted as one `get`. The default is a line of the one
    /// element.
    fn line(&self, rank: Rank, index: usize) -> Line<'_, T> {
        Line::shared(index, Arc::from([self.get(rank, index)]))
    }
    /// As [`ReadCache::line`] if the line can be read without waiting;
    /// otherwise `None`, having started to fetch it. Counted as
    /// [`ReadCache::try_get`] is. The default is a line of the one element.
    fn try_line(&self, rank: Rank, index: usize) -> Option<Line<'_, T>> {
        self.try_get(rank, index)
            .map(|v| Line::shared(index, Arc::from([v])))
    }
    /// The number of elements rank `rank` exposed.
    fn len_of(&self, rank: Rank) -> usize;
    /// Statistics so far.
    fn stats(&self) -> CacheStats;
}

/// Contributions to any rank's elements during a combiner scope.
///
/// Contributions are kept per target element (merged locally with the
/// scope's combine function, in the order they were added) and merged at the
/// owner when the scope closes: by source rank, then element index. The
/// handle is `&mut` so the order of additions, and hence the bits, is the
/// caller's to fix; parallel producers collect in a deterministic order
/// first and then add.
pub trait Combiner<T: Pod> {
    /// Contribute `value` to element `index` of rank `rank`.
    fn add(&mut self, rank: Rank, index: usize, value: T);
    /// Statistics so far (bytes are counted when the scope closes).
    fn stats(&self) -> CacheStats;
}

/// The machine-dependent layer: ranks, collectives and caches.
///
/// All methods are collective unless said otherwise: every rank calls them
/// in the same order.
pub trait Mdl: Sync {
    /// This rank (not collective).
    fn rank(&self) -> Rank;

    /// The number of ranks (not collective).
    fn size(&self) -> usize;

    /// Wait until every rank has arrived.
    fn barrier(&self);

    /// Element-wise reduction of `data` over all ranks, in place. The fold is
    /// done in rank order (((r0 op r1) op r2) ...) on every rank, so every
    /// rank and every backend gets the same bits. `data` must have the same
    /// length on every rank.
    fn all_reduce<T: Reducible>(&self, data: &mut [T], op: ReduceOp);

    /// Every rank's `send`, indexed by rank. Lengths may differ per rank.
    fn all_gather<T: Pod + Send + Sync>(&self, send: &[T]) -> Vec<Vec<T>>;

    /// Rank `root`'s `data` copied to every rank (other ranks' `data` is
    /// replaced, whatever its length).
    fn broadcast<T: Pod + Send + Sync>(&self, root: Rank, data: &mut Vec<T>);

    /// Personalised all-to-all: `send[r]` goes to rank `r`; returns
    /// `recv` with `recv[r]` what rank `r` sent here. `send.len()` must be
    /// `size()`.
    fn all_to_all_v<T: Pod + Send + Sync>(&self, send: &[Vec<T>]) -> Vec<Vec<T>>;

    /// Open a read-only cache over every rank's `local` elements for the
    /// life of `f`. Remote elements are fetched in lines of `line_len`
    /// consecutive elements and kept, so repeated reads are local. No rank
    /// leaves the scope until every rank has finished `f` (so none reads
    /// data that is gone); a rank that finishes early keeps serving.
    fn with_read_cache<T, R, F>(&self, local: &[T], line_len: usize, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        F: FnOnce(&dyn ReadCache<T>) -> R;

    /// Open a combiner cache over every rank's `local` elements for the life
    /// of `f`. When `f` returns, every rank's contributions are applied to
    /// their owners with `combine(&mut owner_element, &contribution)`, by
    /// source rank then element index; `combine` must be associative and
    /// commutative in exact arithmetic.
    fn with_combiner<T, R, F, C>(&self, local: &mut [T], combine: C, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        C: Fn(&mut T, &T) + Sync,
        F: FnOnce(&mut dyn Combiner<T>) -> R;
}

/// Convenience collectives built on [`Mdl`].
pub trait MdlExt: Mdl {
    /// Sum of one `f64` over all ranks (rank order).
    fn sum_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.all_reduce(&mut v, ReduceOp::Sum);
        v[0]
    }
    /// Sum of one `u64` over all ranks.
    fn sum_u64(&self, x: u64) -> u64 {
        let mut v = [x];
        self.all_reduce(&mut v, ReduceOp::Sum);
        v[0]
    }
    /// Minimum of one `f64` over all ranks.
    fn min_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.all_reduce(&mut v, ReduceOp::Min);
        v[0]
    }
    /// Maximum of one `f64` over all ranks.
    fn max_f64(&self, x: f64) -> f64 {
        let mut v = [x];
        self.all_reduce(&mut v, ReduceOp::Max);
        v[0]
    }
    /// Whether `ok` holds on every rank: used so that an error found on one
    /// rank ends every rank instead of leaving the others in a collective.
    fn all_ok(&self, ok: bool) -> bool {
        let mut v = [u8::from(!ok)];
        self.all_reduce(&mut v, ReduceOp::Max);
        v[0] == 0
    }
}

impl<M: Mdl + ?Sized> MdlExt for M {}

/// Run `f` in a new rayon pool of `threads` worker threads and return its
/// result: how tests and examples check that results do not depend on the
/// thread count. Panics if the pool cannot start.
pub fn on_threads<R: Send>(threads: usize, f: impl FnOnce() -> R + Send) -> R {
    rayon::ThreadPoolBuilder::new()
        .num_threads(threads)
        .build()
        .unwrap_or_else(|e| panic!("cannot start a pool of {threads} threads: {e}"))
        .install(f)
}

pub mod harness;
mod linehash;
pub mod memory;
#[cfg(feature = "mpi")]
pub mod mpi;
mod pending;
pub mod threads;
