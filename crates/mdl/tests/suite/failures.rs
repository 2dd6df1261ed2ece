//! Deliberate failures, one per process run (`--fail CASE`), for
//! `scripts/mpi-tests.sh`: each must end every rank with a non-zero exit
//! code and its message printed once, not hang.
//!
//! | case | what happens | printed once |
//! | --- | --- | --- |
//! | `panic` | the last rank panics while the others wait in collectives | `boom on rank P-1` |
//! | `panic-in-cache` | rank 0 panics inside a read cache while the others read its data | `rank 0 fails inside its closure` |
//! | `panic-in-rayon` | a rayon task of the last rank panics inside a read cache | `a rayon task of rank P-1 fails` |
//! | `error` | the last rank has an error value; every rank agrees and exits 1 | `particle 42 has a negative mass` |
//! | `mismatch` | rank 0 calls a barrier, the others a reduction (debug builds) | `mismatched collectives` |
//! | `skip` | rank 1 skips a barrier and ends (debug builds, P >= 2) | `mismatched collectives` |

use std::time::Duration;

use benzine_mdl::harness::{self, AnyMdl, first_error};
use benzine_mdl::{Mdl, MdlExt, Rank, ReadCache};
use rayon::prelude::*;

/// Run failure `case` on every rank (three threads off MPI).
pub fn run(case: &str) {
    let job: fn(&AnyMdl<'_>) = match case {
        "panic" => panic_in_collectives,
        "panic-in-cache" => panic_in_cache,
        "panic-in-rayon" => panic_in_rayon,
        "error" => error_value,
        "mismatch" => mismatch,
        "skip" => skip,
        _ => {
            eprintln!(
                "mdl suite: unknown failure case {case:?} (panic, panic-in-cache, \
                 panic-in-rayon, error, mismatch, skip)"
            );
            std::process::exit(2);
        }
    };
    harness::run_ranks(3, job);
}

fn panic_in_collectives(mdl: &AnyMdl<'_>) {
    let culprit = mdl.size() - 1;
    mdl.barrier();
    if mdl.rank().0 == culprit {
        panic!("boom on rank {culprit}");
    }
    // The others block here, forever were it not for the abort.
    for _ in 0..3 {
        mdl.sum_f64(1.0);
    }
}

fn panic_in_cache(mdl: &AnyMdl<'_>) {
    let me = mdl.rank().0;
    let local: Vec<u64> = (0..1000).map(|i| (me * 1000 + i) as u64).collect();
    mdl.with_read_cache(&local, 8, |cache: &dyn ReadCache<u64>| {
        if me == 0 {
            std::thread::sleep(Duration::from_millis(50));
            panic!("rank 0 fails inside its closure");
        }
        for i in 0..1000 {
            assert_eq!(cache.get(Rank(0), i), i as u64);
        }
        mdl.barrier();
    });
}

fn panic_in_rayon(mdl: &AnyMdl<'_>) {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let local: Vec<u64> = (0..1000).map(|i| (me * 1000 + i) as u64).collect();
    mdl.with_read_cache(&local, 8, |cache: &dyn ReadCache<u64>| {
        (0..1000usize).into_par_iter().for_each(|i| {
            let r = i % p;
            assert_eq!(cache.get(Rank(r), i), (r * 1000 + i) as u64);
            if me + 1 == p && i == 500 {
                panic!("a rayon task of rank {me} fails");
            }
        });
    });
}

fn error_value(mdl: &AnyMdl<'_>) {
    let me = mdl.rank().0;
    let result: Result<(), String> = if me + 1 == mdl.size() {
        Err("particle 42 has a negative mass".into())
    } else {
        Ok(())
    };
    match mdl {
        #[cfg(feature = "mpi")]
        AnyMdl::Mpi(m) => m.exit_on_error(result),
        _ => {
            if let Err(e) = first_error(mdl, result) {
                if mdl.rank().0 == 0 {
                    eprintln!("{e}");
                }
                mdl.barrier();
                std::process::exit(1);
            }
        }
    }
}

fn mismatch(mdl: &AnyMdl<'_>) {
    if mdl.rank().0 == 0 {
        mdl.barrier();
    } else {
        mdl.sum_u64(1);
    }
}

fn skip(mdl: &AnyMdl<'_>) {
    if mdl.rank().0 != 1 {
        mdl.barrier();
    }
}
