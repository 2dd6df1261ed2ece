//! The MDL semantic suite: one set of checks, generic over [`Mdl`], run on
//! whichever backend the process was started for (see
//! `benzine_mdl::harness`).
//!
//! - `cargo test -p benzine-mdl --test suite` runs every check on the
//!   threads backend for P = 1, 2, 3, 4;
//! - `mpirun -np P <this binary>` (built with `--features mpi`) runs every
//!   check once on P MPI processes (`scripts/mpi-tests.sh` does np 1..4).
//!
//! Each check runs on every rank and compares what that rank got with a
//! serial answer it computes itself from the same seeded data, so no rank
//! needs another's results; the ranks then agree on the verdict with a
//! collective, and rank 0 prints it. The last line is `N passed, M failed`;
//! the exit code is non-zero if any check failed.
//!
//! `<binary> --fail CASE` instead runs one deliberately failing job (a
//! panic, an error, a mismatched collective) for the script to check that
//! the job ends on every rank, with the message printed once; see
//! [`failures`].
//!
//! `<binary> WORD` runs only the checks whose name contains `WORD`.

mod collectives;
mod combiner;
mod failures;
mod read_cache;
mod scopes;

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::process::ExitCode;
use std::time::Instant;

use benzine_mdl::harness::{self, AnyMdl, Backend};
use benzine_mdl::{Mdl, MdlExt};
use rand::SeedableRng;
use rand_pcg::Pcg64;

/// What a check returns on one rank: `Err` says what was wrong there.
pub type Outcome = Result<(), String>;

/// Return `Err(format!(...))` from the enclosing check unless `cond`.
#[macro_export]
macro_rules! ensure {
    ($cond:expr, $($msg:tt)+) => {
        let holds: bool = $cond;
        if !holds {
            return Err(format!($($msg)+));
        }
    };
}

/// A generator seeded from a check's constant and a few integers, so that
/// each rank can regenerate any other rank's data independently.
pub fn rng(parts: &[u64]) -> Pcg64 {
    let mut seed = 0x2545_f491_4f6c_dd1d_u64;
    for &p in parts {
        seed = seed.rotate_left(17) ^ p.wrapping_mul(0x9e37_79b9_7f4a_7c15);
    }
    Pcg64::seed_from_u64(seed)
}

/// One check of the suite.
pub struct Check {
    /// Its name, as printed.
    pub name: &'static str,
    /// The per-rank body.
    pub run: fn(&AnyMdl<'_>) -> Outcome,
    /// Whether it only means something in a one-rank world.
    pub single_only: bool,
}

/// A check that runs at every world size.
#[macro_export]
macro_rules! check {
    ($f:path) => {
        $crate::Check {
            name: stringify!($f),
            run: |mdl| $f(mdl),
            single_only: false,
        }
    };
    ($f:path, single) => {
        $crate::Check {
            name: stringify!($f),
            run: |mdl| $f(mdl),
            single_only: true,
        }
    };
}

fn checks() -> Vec<Check> {
    let mut all = Vec::new();
    all.extend(collectives::checks());
    all.extend(combiner::checks());
    all.extend(read_cache::checks());
    all.extend(scopes::checks());
    all
}

/// What the ranks agreed about one run of a check.
struct Verdict {
    rank: usize,
    size: usize,
    skipped: bool,
    /// (rank, message) of every rank that failed, by rank.
    failures: Vec<(usize, String)>,
    /// Wall time of the slowest rank, seconds.
    secs: f64,
}

/// Run `check` on this rank and agree on the verdict with the others.
fn run_check(mdl: &AnyMdl<'_>, check: &Check) -> Verdict {
    let (rank, size) = (mdl.rank().0, mdl.size());
    if check.single_only && size != 1 {
        return Verdict {
            rank,
            size,
            skipped: true,
            failures: Vec::new(),
            secs: 0.0,
        };
    }
    let start = Instant::now();
    let outcome = (check.run)(mdl);
    let secs = mdl.max_f64(start.elapsed().as_secs_f64());
    // A marker byte, so that an empty message still counts as a failure.
    let mine: Vec<u8> = match outcome {
        Ok(()) => Vec::new(),
        Err(m) => std::iter::once(b'!').chain(m.into_bytes()).collect(),
    };
    let failures = mdl
        .all_gather(&mine)
        .into_iter()
        .enumerate()
        .filter(|(_, m)| !m.is_empty())
        .map(|(r, m)| (r, String::from_utf8_lossy(&m[1..]).into_owned()))
        .collect();
    Verdict {
        rank,
        size,
        skipped: false,
        failures,
        secs,
    }
}

fn main() -> ExitCode {
    let args: Vec<String> = std::env::args().skip(1).collect();
    if let Some(i) = args.iter().position(|a| a == "--fail") {
        failures::run(args.get(i + 1).map(String::as_str).unwrap_or(""));
        return ExitCode::SUCCESS;
    }
    let filter = args.iter().find(|a| !a.starts_with('-'));
    let backend = harness::backend();
    // Under MPI the world size comes from mpirun; the number is ignored.
    let sizes: &[usize] = match backend {
        Backend::Threads => &[1, 2, 3, 4],
        Backend::Mpi => &[0],
    };
    let (mut passed, mut failed) = (0usize, 0usize);
    let mut printer = true;
    for check in checks() {
        if filter.is_some_and(|f| !check.name.contains(f.as_str())) {
            continue;
        }
        for &p in sizes {
            let verdicts = match backend {
                Backend::Threads => catch_unwind(AssertUnwindSafe(|| {
                    harness::run_ranks(p, |mdl| run_check(mdl, &check))
                })),
                // A panic under MPI aborts the job (the backend's hook).
                Backend::Mpi => Ok(harness::run_ranks(p, |mdl| run_check(mdl, &check))),
            };
            let Ok(verdicts) = verdicts else {
                println!("FAIL {} (P = {p}): a rank panicked", check.name);
                failed += 1;
                continue;
            };
            let v = &verdicts[0];
            printer = v.rank == 0;
            if v.skipped {
                continue;
            }
            if v.failures.is_empty() {
                passed += 1;
                if printer {
                    println!("ok   {} (P = {}, {:.3} s)", check.name, v.size, v.secs);
                }
            } else {
                failed += 1;
                if printer {
                    println!("FAIL {} (P = {}, {:.3} s)", check.name, v.size, v.secs);
                    for (r, m) in &v.failures {
                        println!("     rank {r}: {m}");
                    }
                }
            }
        }
    }
    if printer {
        let on = match backend {
            Backend::Threads => "threads, P = 1..4".to_string(),
            Backend::Mpi => "MPI".to_string(),
        };
        println!("mdl suite ({on}): {passed} passed, {failed} failed");
    }
    if failed == 0 {
        ExitCode::SUCCESS
    } else {
        ExitCode::FAILURE
    }
}
