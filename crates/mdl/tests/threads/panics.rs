//! A panic on one rank ends every rank instead of deadlocking them, and
//! `run` re-raises the first rank's own panic.

use std::panic::{AssertUnwindSafe, catch_unwind};
use std::time::Duration;

use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{Mdl, MdlExt, Rank, ReadCache};

use crate::{PS, within};

/// Run `f` on `p` ranks expecting a panic; returns its message.
fn panic_message(p: usize, f: impl Fn(&ThreadsMdl) + Sync + Send + 'static) -> String {
    within(Duration::from_secs(10), move || {
        let payload = catch_unwind(AssertUnwindSafe(|| ThreadsMdl::run(p, f)))
            .expect_err("a rank panicked, so run must panic");
        payload
            .downcast_ref::<String>()
            .cloned()
            .or_else(|| payload.downcast_ref::<&str>().map(|s| s.to_string()))
            .unwrap_or_default()
    })
}

#[test]
fn panic_in_one_rank_ends_the_others_blocked_in_collectives() {
    for p in PS {
        let culprit = p - 1;
        let msg = panic_message(p, move |mdl| {
            mdl.barrier();
            if mdl.rank().0 == culprit {
                panic!("boom on rank {culprit}");
            }
            // The others block here, forever were it not for the poison.
            for _ in 0..3 {
                mdl.sum_f64(1.0);
            }
        });
        assert_eq!(msg, format!("boom on rank {culprit}"), "P = {p}");
    }
}

#[test]
fn panic_inside_a_read_cache_while_others_read_and_reduce() {
    for p in PS {
        let msg = panic_message(p, move |mdl| {
            let me = mdl.rank().0;
            let local: Vec<u64> = (0..1000).map(|i| (me * 1000 + i) as u64).collect();
            mdl.with_read_cache(&local, 8, |cache: &dyn ReadCache<u64>| {
                if me == 0 {
                    panic!("rank 0 fails inside its closure");
                }
                // The others keep reading rank 0's data (still alive: rank 0
                // waits at the exit latch), then block in a collective.
                for i in 0..1000 {
                    assert_eq!(cache.get(Rank(0), i), i as u64);
                }
                mdl.barrier();
            });
        });
        assert_eq!(msg, "rank 0 fails inside its closure", "P = {p}");
    }
}

#[test]
fn panic_inside_a_combiner() {
    for p in PS {
        let msg = panic_message(p, move |mdl| {
            let mut local = vec![0.0f64; 10];
            mdl.with_combiner(
                &mut local,
                |a: &mut f64, b: &f64| *a += *b,
                |c| {
                    c.add(Rank(0), 1, 1.0);
                    if mdl.rank().0 + 1 == p {
                        // Out of range: a caller bug, reported by the handle.
                        c.add(Rank(0), 10, 1.0);
                    }
                },
            );
        });
        assert!(
            msg.contains("index 10 out of range for rank 0"),
            "P = {p}: {msg}"
        );
    }
}

#[test]
fn a_rank_that_skips_a_collective_is_reported() {
    // A rank that returns while the others wait in a barrier it will never
    // join: a mismatched sequence of collectives, reported, not a hang.
    for p in [2, 3, 4] {
        let msg = panic_message(p, |mdl| {
            if mdl.rank().0 != 1 {
                mdl.barrier();
            }
        });
        assert!(
            msg.contains("rank 1 returned from its closure"),
            "P = {p}: {msg}"
        );
    }
}

#[test]
fn mismatched_collectives_are_reported() {
    for p in [2, 3, 4] {
        let msg = panic_message(p, |mdl| {
            if mdl.rank().0 == 0 {
                mdl.barrier();
            } else {
                mdl.sum_u64(1);
            }
        });
        assert!(msg.contains("mismatched collectives"), "P = {p}: {msg}");
    }
}
