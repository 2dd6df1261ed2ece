//! Run one job on ranks, over whichever backend the process was started
//! for: MPI processes when launched by `mpirun` (and built with the `mpi`
//! feature), OS threads of this process otherwise.
//!
//! A test or driver writes its per-rank job once, as a closure over
//! [`AnyMdl`] (which implements [`Mdl`] by forwarding to the backend), and
//! [`run_ranks`] runs it: `cargo test` runs it on `P` threads, and the same
//! binary under `mpirun -np P` runs it on `P` processes. So a physics test
//! binary with `harness = false` runs under MPI with no other change. (With
//! the libtest harness, run it with `--test-threads=1` under `mpirun`, so
//! that every process runs the tests in the same order, one at a time.)
//!
//! The backend is chosen from the environment: `OMPI_COMM_WORLD_SIZE`
//! (OpenMPI's `mpirun`), `PMI_SIZE` (MPICH's Hydra) or `PMIX_RANK` (PMIx
//! launchers such as Slurm's `srun`) mean MPI.
//!
//! [`first_error`] is the collective that turns a per-rank `Result` into
//! the same answer on every rank, so an error on one rank ends every rank
//! cleanly instead of leaving the others in a collective.
//!
//! ```
//! use benzine_mdl::MdlExt;
//! use benzine_mdl::harness::run_ranks;
//! // Threads here; under `mpirun -np 3` one rank per process.
//! let sums = run_ranks(3, |mdl| mdl.sum_u64(1));
//! assert!(sums.iter().all(|&s| s == 3));
//! ```

use std::fmt::Display;

use crate::threads::ThreadsMdl;
use crate::{CacheStats, Combiner, Mdl, Pod, Rank, ReadCache, ReduceOp, Reducible};

#[cfg(feature = "mpi")]
use crate::mpi::MpiMdl;

/// The backends a process can run its ranks on.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Backend {
    /// P ranks as threads of this process ([`ThreadsMdl`]).
    Threads,
    /// One rank per MPI process (`benzine_mdl::mpi::MpiMdl`, feature `mpi`).
    Mpi,
}

/// Environment variables whose presence means an MPI launcher started us.
const LAUNCHER_VARS: [&str; 3] = ["OMPI_COMM_WORLD_SIZE", "PMI_SIZE", "PMIX_RANK"];

/// Whether an MPI launcher (`mpirun`, `mpiexec`, `srun`) started this
/// process, judged by the launcher's environment variables.
pub fn launched_by_mpirun() -> bool {
    LAUNCHER_VARS.iter().any(|v| std::env::var_os(v).is_some())
}

/// The backend [`run_ranks`] uses: MPI when launched by an MPI launcher,
/// threads otherwise. Panics when launched by an MPI launcher in a build
/// without the `mpi` feature, where every process would otherwise run the
/// whole job on its own.
pub fn backend() -> Backend {
    if !launched_by_mpirun() {
        return Backend::Threads;
    }
    if cfg!(feature = "mpi") {
        Backend::Mpi
    } else {
        panic!(
            "benzine-mdl: this process was started by an MPI launcher, but benzine-mdl was built \
             without its `mpi` feature (build with `--features mpi`)"
        )
    }
}

/// Run `f` on every rank and return the results of the ranks that ran in
/// this process, in rank order: all `threads` of them on the threads
/// backend, this process's one rank under MPI (where `threads` is ignored:
/// `mpirun -np` sets the number of ranks). Panics as
/// [`ThreadsMdl::run`] does, or if MPI cannot be initialised.
pub fn run_ranks<R, F>(threads: usize, f: F) -> Vec<R>
where
    R: Send,
    F: Fn(&AnyMdl<'_>) -> R + Sync,
{
    match backend() {
        Backend::Threads => ThreadsMdl::run(threads, |mdl| f(&AnyMdl::Threads(mdl))),
        #[cfg(feature = "mpi")]
        Backend::Mpi => {
            let mdl = MpiMdl::init().unwrap_or_else(|e| panic!("{e}"));
            vec![f(&AnyMdl::Mpi(mdl))]
        }
        #[cfg(not(feature = "mpi"))]
        Backend::Mpi => unreachable!("backend() panics without the mpi feature"),
    }
}

/// One rank of either backend: an [`Mdl`] that forwards to the backend, so
/// a job written once over `AnyMdl` runs on both.
#[derive(Clone, Copy, Debug)]
pub enum AnyMdl<'a> {
    /// A rank of the threads backend.
    Threads(&'a ThreadsMdl),
    /// A rank of the MPI backend.
    #[cfg(feature = "mpi")]
    Mpi(&'a MpiMdl),
}

impl AnyMdl<'_> {
    /// Which backend this rank runs on.
    pub fn backend(&self) -> Backend {
        match self {
            AnyMdl::Threads(_) => Backend::Threads,
            #[cfg(feature = "mpi")]
            AnyMdl::Mpi(_) => Backend::Mpi,
        }
    }
}

/// Forward a call to whichever backend `$self` holds.
macro_rules! forward {
    ($self:ident, $m:ident => $call:expr) => {
        match $self {
            AnyMdl::Threads($m) => $call,
            #[cfg(feature = "mpi")]
            AnyMdl::Mpi($m) => $call,
        }
    };
}

impl Mdl for AnyMdl<'_> {
    fn rank(&self) -> Rank {
        forward!(self, m => m.rank())
    }

    fn size(&self) -> usize {
        forward!(self, m => m.size())
    }

    fn barrier(&self) {
        forward!(self, m => m.barrier())
    }

    fn all_reduce<T: Reducible>(&self, data: &mut [T], op: ReduceOp) {
        forward!(self, m => m.all_reduce(data, op))
    }

    fn all_gather<T: Pod + Send + Sync>(&self, send: &[T]) -> Vec<Vec<T>> {
        forward!(self, m => m.all_gather(send))
    }

    fn broadcast<T: Pod + Send + Sync>(&self, root: Rank, data: &mut Vec<T>) {
        forward!(self, m => m.broadcast(root, data))
    }

    fn all_to_all_v<T: Pod + Send + Sync>(&self, send: &[Vec<T>]) -> Vec<Vec<T>> {
        forward!(self, m => m.all_to_all_v(send))
    }

    fn with_read_cache<T, R, F>(&self, local: &[T], line_len: usize, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        F: FnOnce(&dyn ReadCache<T>) -> R,
    {
        forward!(self, m => m.with_read_cache(local, line_len, f))
    }

    fn with_combiner<T, R, F, C>(&self, local: &mut [T], combine: C, f: F) -> (R, CacheStats)
    where
        T: Pod + Send + Sync,
        C: Fn(&mut T, &T) + Sync,
        F: FnOnce(&mut dyn Combiner<T>) -> R,
    {
        forward!(self, m => m.with_combiner(local, combine, f))
    }
}

/// The error that [`first_error`] hands every rank.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct RankError {
    /// The lowest rank whose result was an error.
    pub rank: Rank,
    /// That rank's error, as its `Display` wrote it.
    pub message: String,
    /// How many ranks failed.
    pub failed: usize,
}

impl Display for RankError {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "error on {}: {}", self.rank, self.message)?;
        if self.failed > 1 {
            write!(f, " ({} other ranks failed too)", self.failed - 1)?;
        }
        Ok(())
    }
}

impl std::error::Error for RankError {}

/// Collective: `Ok` with this rank's value if every rank's `result` is
/// `Ok`; otherwise the same [`RankError`] on every rank, naming the lowest
/// failing rank and carrying its message. One `all_gather` of the error
/// messages (nothing from ranks that succeeded). Call it where an error
/// found on one rank must end every rank, before the next collective.
pub fn first_error<M: Mdl, T, E: Display>(mdl: &M, result: Result<T, E>) -> Result<T, RankError> {
    // A failing rank sends a marker byte and then its message, so even an
    // empty message is seen.
    let mine: Vec<u8> = match &result {
        Ok(_) => Vec::new(),
        Err(e) => std::iter::once(1u8)
            .chain(e.to_string().into_bytes())
            .collect(),
    };
    let all = mdl.all_gather(&mine);
    let failed = all.iter().filter(|m| !m.is_empty()).count();
    match all.iter().position(|m| !m.is_empty()) {
        None => Ok(result.unwrap_or_else(|_| unreachable!("this rank sent no error"))),
        Some(r) => Err(RankError {
            rank: Rank(r),
            message: String::from_utf8_lossy(&all[r][1..]).into_owned(),
            failed,
        }),
    }
}
