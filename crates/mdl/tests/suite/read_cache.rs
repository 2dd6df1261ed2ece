//! The read-only cache: every remote read returns the owner's element
//! exactly, and the statistics count what was fetched.

use std::collections::BTreeSet;
use std::time::{Duration, Instant};

use benzine_mdl::{CacheStats, Mdl, MdlExt, Rank, ReadCache};
use bytemuck::{Pod, Zeroable};
use rand::Rng;
use rayon::prelude::*;

use crate::{Check, Outcome, check, ensure, rng};

pub fn checks() -> Vec<Check> {
    vec![
        check!(random_reads_return_the_owners_data),
        check!(reads_from_rayon_tasks),
        check!(skewed_ranks_keep_serving),
        check!(a_late_rank_reads_in_parallel_from_finished_ranks),
        check!(own_reads_bypass_the_cache),
        check!(prefetched_lines_are_hits_with_the_owners_data),
        check!(try_reads_never_wait_and_count_once),
        check!(lines_hold_the_owners_data_from_their_first_element),
        check!(a_scope_with_nothing_anywhere_opens_and_closes),
    ]
}

/// An element that says whose it is.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Tagged {
    pub rank: u32,
    pub index: u32,
    pub value: f64,
}

pub fn tagged(rank: usize, index: usize) -> Tagged {
    Tagged {
        rank: rank as u32,
        index: index as u32,
        value: (rank as f64 + 1.0).sqrt() * index as f64 - 0.25,
    }
}

/// Rank `r`'s number of elements: seeded random, and rank 2 exposes none.
pub fn len_of(r: usize) -> usize {
    if r == 2 {
        0
    } else {
        rng(&[10, r as u64]).random_range(1..4000)
    }
}

pub fn local_data(r: usize) -> Vec<Tagged> {
    (0..len_of(r)).map(|i| tagged(r, i)).collect()
}

/// The `k`-th of rank `me`'s seeded random reads: a (rank, index) with data.
pub fn read_target(me: usize, p: usize, k: u64) -> (usize, usize) {
    let mut g = rng(&[11, me as u64, k]);
    loop {
        let r = g.random_range(0..p);
        if len_of(r) > 0 {
            return (r, g.random_range(0..len_of(r)));
        }
    }
}

/// The statistics a set of reads must produce: one request per remote
/// read, one miss (and one clipped line of bytes) per distinct remote line.
pub fn expected_stats(
    me: usize,
    line_len: usize,
    reads: &[(usize, usize)],
    len_of: impl Fn(usize) -> usize,
    elem_bytes: usize,
) -> CacheStats {
    let remote: Vec<_> = reads.iter().filter(|(r, _)| *r != me).collect();
    let lines: BTreeSet<(usize, usize)> = remote.iter().map(|&&(r, i)| (r, i / line_len)).collect();
    let bytes: usize = lines
        .iter()
        .map(|&(r, l)| ((l + 1) * line_len).min(len_of(r)) - l * line_len)
        .sum::<usize>()
        * elem_bytes;
    CacheStats {
        requests: remote.len() as u64,
        hits: (remote.len() - lines.len()) as u64,
        misses: lines.len() as u64,
        bytes: bytes as u64,
        ..CacheStats::default()
    }
}

/// Whether `stats` count what `try_` reads must, given `want`, the plain
/// reads' statistics of the same reads: every read once, every line's
/// bytes once, and at most the plain reads' misses (a line may have
/// arrived by the time its first reader asked again).
fn counted_as_tries(stats: &CacheStats, want: &CacheStats) -> bool {
    stats.requests == want.requests
        && stats.bytes == want.bytes
        && stats.hits + stats.misses == stats.requests
        && stats.misses <= want.misses
}

const READS: u64 = 10_000;

pub fn random_reads_return_the_owners_data<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let local = local_data(me);
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    for line_len in [1, 7, 64] {
        let (got, stats) = mdl.with_read_cache(&local, line_len, |cache| {
            let lens: Vec<usize> = (0..p).map(|r| cache.len_of(Rank(r))).collect();
            let wrong = reads
                .iter()
                .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
                .count();
            (lens, wrong)
        });
        let (lens, wrong) = got;
        ensure!(
            lens == (0..p).map(len_of).collect::<Vec<_>>(),
            "line {line_len}: len_of gave {lens:?}"
        );
        ensure!(wrong == 0, "line {line_len}: {wrong} wrong reads");
        // Serial reads fetch every distinct line exactly once.
        let want = expected_stats(me, line_len, &reads, len_of, size_of::<Tagged>());
        ensure!(
            stats.without_waits() == want,
            "line {line_len}: stats {stats:?}, want {want:?}"
        );
        // Serial reads wait only on their own misses: a hit's line came
        // with the earlier read that waited for it.
        ensure!(
            stats.blocked <= stats.misses && (stats.blocked_ns == 0 || stats.blocked > 0),
            "line {line_len}: waits {stats:?}"
        );
        if p == 1 {
            ensure!(stats == CacheStats::default(), "own reads are counted");
        }
    }
    Ok(())
}

pub fn reads_from_rayon_tasks<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let line_len = 16;
    let local = local_data(me);
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    // Read everything twice in parallel so that tasks race on the same
    // lines.
    let (wrong, stats) = mdl.with_read_cache(&local, line_len, |cache| {
        reads
            .par_iter()
            .chain(reads.par_iter())
            .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
            .count()
    });
    ensure!(wrong == 0, "{wrong} wrong reads");
    let twice: Vec<_> = reads.iter().chain(&reads).copied().collect();
    // The first task to miss a line fetches it and later readers wait for
    // it, so even racing tasks fetch each line once.
    let want = expected_stats(me, line_len, &twice, len_of, size_of::<Tagged>());
    ensure!(
        stats.hits + stats.misses == stats.requests,
        "hits + misses {stats:?}"
    );
    ensure!(
        stats.without_waits() == want,
        "stats {stats:?}, want {want:?}"
    );
    ensure!(stats.blocked <= stats.requests, "waits {stats:?}");
    Ok(())
}

/// Prefetch hints from rayon tasks, then reads: every read returns the
/// owner's element, every line is fetched once, a read of a prefetched
/// line is a hit, and the bytes are those of every distinct line hinted or
/// read (the same model on both backends). Hints of own elements and of
/// indices out of range do nothing.
pub fn prefetched_lines_are_hits_with_the_owners_data<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let line_len = 16;
    let local = local_data(me);
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    let (hinted, rest) = reads.split_at(reads.len() / 2);
    let (wrong, stats) = mdl.with_read_cache(&local, line_len, |cache| {
        hinted
            .par_iter()
            .for_each(|&(r, i)| cache.prefetch(Rank(r), i));
        cache.prefetch(Rank(me), 0);
        cache.prefetch(Rank((me + 1) % p), usize::MAX);
        cache.prefetch(Rank(p), 0);
        let after_hints = cache.stats();
        let wrong = reads
            .par_iter()
            .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
            .count();
        (wrong, after_hints)
    });
    let (wrong, after_hints) = wrong;
    ensure!(wrong == 0, "{wrong} wrong reads");
    // Hints alone: no request, no miss; the hinted lines' bytes.
    let hint_model = expected_stats(me, line_len, hinted, len_of, size_of::<Tagged>());
    ensure!(
        after_hints
            == CacheStats {
                bytes: hint_model.bytes,
                ..CacheStats::default()
            },
        "after the hints: {after_hints:?}, hinted lines {hint_model:?}"
    );
    // Then the reads: misses only on lines never hinted.
    let all = expected_stats(me, line_len, &reads, len_of, size_of::<Tagged>());
    let hinted_lines: BTreeSet<(usize, usize)> = hinted
        .iter()
        .filter(|(r, _)| *r != me)
        .map(|&(r, i)| (r, i / line_len))
        .collect();
    let fresh: BTreeSet<(usize, usize)> = rest
        .iter()
        .filter(|(r, _)| *r != me)
        .map(|&(r, i)| (r, i / line_len))
        .filter(|l| !hinted_lines.contains(l))
        .collect();
    let want = CacheStats {
        requests: all.requests,
        hits: all.requests - fresh.len() as u64,
        misses: fresh.len() as u64,
        bytes: all.bytes,
        ..CacheStats::default()
    };
    ensure!(
        stats.without_waits() == want,
        "stats {stats:?}, want {want:?}"
    );
    Ok(())
}

/// Reads by `try_get`, asked again until they succeed: every one returns
/// the owner's element, none waits, and each counts as one read: the
/// requests and bytes are those of plain reads, and a line's miss is
/// counted only if its first ask found it (the MPI backend's first ask
/// returns `None`, counted as a prefetch, and the read that succeeds is a
/// hit; the threads backend never returns `None`).
pub fn try_reads_never_wait_and_count_once<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let line_len = 16;
    let local = local_data(me);
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    let ((wrong, own_nones), stats) = mdl.with_read_cache(&local, line_len, |cache| {
        let (mut wrong, mut own_nones) = (0, 0);
        for &(r, i) in &reads {
            let v = loop {
                match cache.try_get(Rank(r), i) {
                    Some(v) => break v,
                    None if r == me => own_nones += 1,
                    None => std::thread::yield_now(),
                }
            };
            if v != tagged(r, i) {
                wrong += 1;
            }
        }
        (wrong, own_nones)
    });
    ensure!(wrong == 0, "{wrong} wrong reads");
    ensure!(own_nones == 0, "{own_nones} own reads were not there");
    let want = expected_stats(me, line_len, &reads, len_of, size_of::<Tagged>());
    ensure!(
        counted_as_tries(&stats, &want),
        "stats {stats:?}, plain reads' {want:?}"
    );
    ensure!(
        stats.blocked == 0 && stats.blocked_ns == 0,
        "try_get waited: {stats:?}"
    );
    if p == 1 {
        ensure!(stats == CacheStats::default(), "own reads are counted");
    }
    Ok(())
}

/// `line` and `try_line` give the whole line of an element: it starts at
/// the line's first element (a multiple of `line_len`, which the cache
/// reports), holds the owner's data to the line's end (clipped at the
/// rank's last element), and is counted as `get` and `try_get` are.
pub fn lines_hold_the_owners_data_from_their_first_element<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let local = local_data(me);
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    for line_len in [1, 7, 64] {
        for tried in [false, true] {
            let (bad, stats) = mdl.with_read_cache(&local, line_len, |cache| {
                let mut bad = Vec::new();
                if cache.line_len() != line_len {
                    bad.push(format!("line_len {}", cache.line_len()));
                }
                for &(r, i) in &reads {
                    let line = if tried {
                        loop {
                            match cache.try_line(Rank(r), i) {
                                Some(line) => break line,
                                None if r == me => bad.push(format!("own line {i} not there")),
                                None => std::thread::yield_now(),
                            }
                        }
                    } else {
                        cache.line(Rank(r), i)
                    };
                    let first = i / line_len * line_len;
                    let end = (first + line_len).min(len_of(r));
                    let want: Vec<Tagged> = (first..end).map(|k| tagged(r, k)).collect();
                    if line.first() != first
                        || line.as_slice() != want.as_slice()
                        || line.get(i) != Some(&tagged(r, i))
                        || line.get(end).is_some()
                        || (first > 0 && line.get(first - 1).is_some())
                    {
                        bad.push(format!("rank {r} element {i}: line from {}", line.first()));
                    }
                }
                bad
            });
            ensure!(
                bad.is_empty(),
                "line {line_len}, try {tried}: {} bad lines, first {:?}",
                bad.len(),
                bad.first()
            );
            let want = expected_stats(me, line_len, &reads, len_of, size_of::<Tagged>());
            ensure!(
                counted_as_tries(&stats, &want),
                "line {line_len}, try {tried}: stats {stats:?}, plain reads' {want:?}"
            );
            if !tried {
                ensure!(
                    stats.without_waits() == want,
                    "line {line_len}: stats {stats:?}, want {want:?}"
                );
            }
        }
    }
    Ok(())
}

/// A scope in which no rank exposes anything (so the MPI backend opens no
/// communication thread) still opens, runs its closure and closes on every
/// rank, with nothing counted.
pub fn a_scope_with_nothing_anywhere_opens_and_closes<M: Mdl>(mdl: &M) -> Outcome {
    let p = mdl.size();
    let nothing: [Tagged; 0] = [];
    let (lens, stats) = mdl.with_read_cache(&nothing, 8, |cache| {
        cache.prefetch(Rank(0), 0);
        (0..p).map(|r| cache.len_of(Rank(r))).collect::<Vec<_>>()
    });
    ensure!(lens == vec![0; p], "lengths {lens:?}");
    ensure!(stats == CacheStats::default(), "stats {stats:?}");
    // A collective right after must still match on every rank.
    let n = mdl.sum_u64(1);
    ensure!(n == p as u64, "sum after the scope: {n}");
    Ok(())
}

pub fn skewed_ranks_keep_serving<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let local = local_data(me);
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    let start = Instant::now();
    let (wrong, _) = mdl.with_read_cache(&local, 32, |cache| {
        std::thread::sleep(Duration::from_millis(20 * me as u64));
        let mut wrong = 0;
        // The last rank keeps reading well after the others have finished
        // their closures and wait at the exit.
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
    ensure!(total == 0, "{total} wrong reads over all ranks");
    // Nobody leaves before the slowest rank (which slept 20 (P - 1) ms)
    // has finished its closure.
    ensure!(
        waited >= Duration::from_millis(20 * (p as u64 - 1)),
        "left the scope after {waited:?}"
    );
    Ok(())
}

/// Every rank but the last finishes its closure at once; the last starts
/// late and reads everyone's data from many rayon tasks, so only the
/// finished ranks' serving keeps it going.
pub fn a_late_rank_reads_in_parallel_from_finished_ranks<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let local = local_data(me);
    let late = me + 1 == p;
    let reads: Vec<_> = (0..READS).map(|k| read_target(me, p, k)).collect();
    let (wrong, stats) = mdl.with_read_cache(&local, 8, |cache| {
        if !late {
            return 0;
        }
        std::thread::sleep(Duration::from_millis(30));
        reads
            .par_iter()
            .filter(|&&(r, i)| cache.get(Rank(r), i) != tagged(r, i))
            .count()
    });
    ensure!(wrong == 0, "{wrong} wrong reads");
    let want = if late {
        expected_stats(me, 8, &reads, len_of, size_of::<Tagged>())
    } else {
        CacheStats::default()
    };
    ensure!(
        stats.without_waits() == want,
        "stats {stats:?}, want {want:?}"
    );
    Ok(())
}

pub fn own_reads_bypass_the_cache<M: Mdl>(mdl: &M) -> Outcome {
    let me = mdl.rank();
    let local = local_data(me.0);
    let (sum, stats) = mdl.with_read_cache(&local, 8, |cache: &dyn ReadCache<Tagged>| {
        (0..local.len())
            .map(|i| cache.get(me, i).value)
            .sum::<f64>()
    });
    let want: f64 = local.iter().map(|t| t.value).sum();
    ensure!(sum == want, "sum {sum} vs {want}");
    ensure!(
        stats == CacheStats::default(),
        "own reads counted: {stats:?}"
    );
    Ok(())
}
