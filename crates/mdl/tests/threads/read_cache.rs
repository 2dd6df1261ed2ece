//! The read-only cache: every remote read returns the owner's element
//! exactly, and the statistics count what was fetched.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{CacheStats, Mdl, MdlExt, Rank, ReadCache};
use bytemuck::{Pod, Zeroable};
use rand::Rng;
use rayon::prelude::*;

use crate::{PS, rng, within};

/// An element that says whose it is.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct Tagged {
    rank: u32,
    index: u32,
    value: f64,
}

fn tagged(rank: usize, index: usize) -> Tagged {
    Tagged {
        rank: rank as u32,
        index: index as u32,
        value: (rank as f64 + 1.0).sqrt() * index as f64 - 0.25,
    }
}

/// Rank `r`'s number of elements: seeded random, and rank 2 exposes none.
fn len_of(r: usize) -> usize {
    if r == 2 {
        0
    } else {
        rng(&[10, r as u64]).random_range(1..4000)
    }
}

fn local_data(r: usize) -> Vec<Tagged> {
    (0..len_of(r)).map(|i| tagged(r, i)).collect()
}

/// The `k`-th of rank `me`'s seeded random reads: a (rank, index) with data.
fn read_target(me: usize, p: usize, k: u64) -> (usize, usize) {
    let mut g = rng(&[11, me as u64, k]);
    loop {
        let r = g.random_range(0..p);
        if len_of(r) > 0 {
            return (r, g.random_range(0..len_of(r)));
        }
    }
}

/// The statistics a sequence of reads must produce: one request per remote
/// read, one miss (and one clipped line of bytes) per distinct remote line.
fn expected_stats(me: usize, line_len: usize, reads: &[(usize, usize)]) -> CacheStats {
    let remote: Vec<_> = reads.iter().filter(|(r, _)| *r != me).collect();
    let lines: BTreeSet<(usize, usize)> = remote.iter().map(|&&(r, i)| (r, i / line_len)).collect();
    let bytes: usize = lines
        .iter()
        .map(|&(r, l)| ((l + 1) * line_len).min(len_of(r)) - l * line_len)
        .sum::<usize>()
        * size_of::<Tagged>();
    CacheStats {
        requests: remote.len() as u64,
        hits: (remote.len() - lines.len()) as u64,
        misses: lines.len() as u64,
        bytes: bytes as u64,
    }
}

const READS: u64 = 10_000;

#[test]
fn random_reads_return_the_owners_data() {
    for p in PS {
        for line_len in [1, 7, 64] {
            let got = ThreadsMdl::run(p, |mdl| {
                let me = mdl.rank().0;
                let local = local_data(me);
                let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
                let (wrong, stats) = mdl.with_read_cache(&local, line_len, |cache| {
                    for r in 0..p {
                        assert_eq!(cache.len_of(Rank(r)), len_of(r));
                    }
                    reads
                        .iter()
                        .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
                        .count()
                });
                (wrong, stats, expected_stats(me, line_len, &reads))
            });
            for (me, (wrong, stats, want)) in got.into_iter().enumerate() {
                assert_eq!(wrong, 0, "P = {p}, line {line_len}, rank {me}: wrong reads");
                assert_eq!(stats.hits + stats.misses, stats.requests);
                // Serial reads fetch every distinct line exactly once.
                assert_eq!(stats, want, "P = {p}, line {line_len}, rank {me}");
                if p == 1 {
                    assert_eq!(stats, CacheStats::default(), "own reads are not counted");
                }
            }
        }
    }
}

#[test]
fn reads_from_rayon_tasks() {
    for p in PS {
        let line_len = 16;
        let got = ThreadsMdl::run(p, |mdl| {
            let me = mdl.rank().0;
            let local = local_data(me);
            let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
            // Read everything twice in parallel so that tasks race on the
            // same lines.
            let (wrong, stats) = mdl.with_read_cache(&local, line_len, |cache| {
                reads
                    .par_iter()
                    .chain(reads.par_iter())
                    .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
                    .count()
            });
            let twice: Vec<_> = reads.iter().chain(&reads).copied().collect();
            (wrong, stats, expected_stats(me, line_len, &twice))
        });
        for (me, (wrong, stats, want)) in got.into_iter().enumerate() {
            assert_eq!(wrong, 0, "P = {p}, rank {me}: wrong reads");
            assert_eq!(stats.hits + stats.misses, stats.requests);
            assert_eq!(stats.requests, want.requests);
            // Lines are filled under their shard's lock, so even racing
            // tasks fetch each line once; the brief's bound is `<=`.
            assert!(stats.misses <= want.misses);
            assert_eq!(stats, want, "P = {p}, rank {me}");
        }
    }
}

#[test]
fn skewed_ranks_neither_deadlock_nor_read_freed_data() {
    for p in PS {
        let got = within(Duration::from_secs(30), move || {
            ThreadsMdl::run(p, move |mdl| {
                let me = mdl.rank().0;
                let local = local_data(me);
                let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
                let start = Instant::now();
                let (wrong, _) = mdl.with_read_cache(&local, 32, |cache| {
                    std::thread::sleep(Duration::from_millis(20 * me as u64));
                    let mut wrong = 0;
                    // The last rank keeps reading well after the others have
                    // finished their closures and wait at the exit.
                    let passes = if me + 1 == p { 20 } else { 1 };
                    for _ in 0..passes {
                        wrong += reads
                            .iter()
                            .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
                            .count();
                    }
                    wrong
                });
                let waited = start.elapsed();
                // The world still works after the scope.
                let total = mdl.sum_u64(wrong as u64);
                drop(local);
                (total, waited)
            })
        });
        for (me, (wrong, waited)) in got.into_iter().enumerate() {
            assert_eq!(wrong, 0, "P = {p}: wrong reads");
            // Nobody leaves before the slowest rank (which slept
            // 20 (P - 1) ms) has finished its closure.
            assert!(
                waited >= Duration::from_millis(20 * (p as u64 - 1)),
                "P = {p}, rank {me} left after {waited:?}"
            );
        }
    }
}

#[test]
fn own_reads_bypass_the_cache() {
    let mdl = ThreadsMdl::single();
    let local = local_data(0);
    let (sum, stats) = mdl.with_read_cache(&local, 8, |cache: &dyn ReadCache<Tagged>| {
        (0..local.len())
            .map(|i| cache.get(Rank(0), i).value)
            .sum::<f64>()
    });
    let want: f64 = local.iter().map(|t| t.value).sum();
    assert_eq!(sum, want);
    assert_eq!(stats, CacheStats::default());
}
