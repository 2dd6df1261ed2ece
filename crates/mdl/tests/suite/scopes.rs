//! Scopes one after another and one inside another, collectives inside
//! scopes, and the error-agreement collective: what the tree walk and the
//! step loop do.

use std::time::Duration;

use benzine_mdl::harness::{RankError, first_error};
use benzine_mdl::{Mdl, MdlExt, Rank, ReadCache};
use rand::Rng;
use rayon::prelude::*;

use crate::read_cache::{Tagged, expected_stats, len_of, local_data, tagged};
use crate::{Check, Outcome, check, ensure, rng};

pub fn checks() -> Vec<Check> {
    vec![
        check!(repeated_scopes_never_cross_talk),
        check!(nested_scopes_with_collectives_inside),
        check!(first_error_names_the_lowest_failing_rank),
    ]
}

/// Element `i` of rank `r` in round `round` of the repeated-scope check:
/// the value names all three, so a line from another scope shows.
fn stamp(round: u64, r: usize, i: usize) -> u64 {
    (round << 40) | ((r as u64) << 24) | i as u64
}

/// Rank `r`'s number of elements in round `round` (some ranks empty).
fn round_len(round: u64, r: usize) -> usize {
    let n = rng(&[30, round, r as u64]).random_range(0..300);
    if n < 30 { 0 } else { n }
}

pub fn repeated_scopes_never_cross_talk<M: Mdl>(mdl: &M) -> Outcome {
    const ROUNDS: u64 = 40;
    const READS: u64 = 400;
    let (p, me) = (mdl.size(), mdl.rank().0);
    for round in 0..ROUNDS {
        let line_len = 1 + (round as usize % 9);
        let reads: Vec<(usize, usize)> = {
            let mut g = rng(&[31, round, me as u64]);
            let owners: Vec<usize> = (0..p).filter(|&r| round_len(round, r) > 0).collect();
            if owners.is_empty() {
                Vec::new()
            } else {
                (0..READS)
                    .map(|_| {
                        let r = owners[g.random_range(0..owners.len())];
                        (r, g.random_range(0..round_len(round, r)))
                    })
                    .collect()
            }
        };
        let want = expected_stats(me, line_len, &reads, |r| round_len(round, r), 8);
        // Alternate element types and serial/parallel readers.
        let (wrong, stats) = if round % 2 == 0 {
            let local: Vec<u64> = (0..round_len(round, me))
                .map(|i| stamp(round, me, i))
                .collect();
            mdl.with_read_cache(&local, line_len, |cache| {
                reads
                    .par_iter()
                    .filter(|&&(r, i)| cache.get(Rank(r), i) != stamp(round, r, i))
                    .count()
            })
        } else {
            let local: Vec<[u32; 2]> = (0..round_len(round, me))
                .map(|i| {
                    let s = stamp(round, me, i);
                    [s as u32, (s >> 32) as u32]
                })
                .collect();
            mdl.with_read_cache(&local, line_len, |cache| {
                reads
                    .iter()
                    .filter(|&&(r, i)| {
                        let s = stamp(round, r, i);
                        cache.get(Rank(r), i) != [s as u32, (s >> 32) as u32]
                    })
                    .count()
            })
        };
        ensure!(wrong == 0, "round {round}: {wrong} wrong reads");
        ensure!(
            stats.without_waits() == want,
            "round {round}: stats {stats:?}, want {want:?}"
        );
        if round % 5 == 4 {
            // A combiner scope and a collective between read scopes.
            let mut counts = vec![0u64; p];
            let ((), _) = mdl.with_combiner(
                &mut counts,
                |a: &mut u64, b: &u64| *a += *b,
                |c| {
                    for r in 0..p {
                        c.add(Rank(r), me, round + 1);
                    }
                },
            );
            ensure!(
                counts == vec![round + 1; p],
                "round {round}: combiner gave {counts:?}"
            );
            let total = mdl.sum_u64(wrong as u64);
            ensure!(total == 0, "round {round}: {total} wrong reads in all");
        }
    }
    Ok(())
}

/// Cells of the nested check: a `u64` that names its owner and index.
fn cell(r: usize, i: usize) -> u64 {
    ((r as u64) << 32) | (i as u64 * 3 + 1)
}

fn cells_len(r: usize) -> usize {
    rng(&[40, r as u64]).random_range(100..1500)
}

/// As the gravity walk: an outer cache of cells and an inner cache of
/// particles, read together from rayon tasks, with a collective inside
/// the inner closure that fast ranks enter while slow ones still read
/// their data, and more reads of the outer cache after the inner closes.
pub fn nested_scopes_with_collectives_inside<M: Mdl>(mdl: &M) -> Outcome {
    const READS: u64 = 3000;
    let (p, me) = (mdl.size(), mdl.rank().0);
    let cells: Vec<u64> = (0..cells_len(me)).map(|i| cell(me, i)).collect();
    let sources = local_data(me);
    let cell_reads: Vec<(usize, usize)> = {
        let mut g = rng(&[41, me as u64]);
        (0..READS)
            .map(|_| {
                let r = g.random_range(0..p);
                (r, g.random_range(0..cells_len(r)))
            })
            .collect()
    };
    let (split, after) = cell_reads.split_at(cell_reads.len() / 2);
    // One particle read beside each cell read of the inner scope.
    let source_reads: Vec<(usize, usize)> = (0..split.len() as u64)
        .map(|k| crate::read_cache::read_target(me, p, k + 77_000))
        .collect();

    let ((inner_ok, after_wrong, inner_stats), outer_stats) =
        mdl.with_read_cache(&cells, 8, |cell_cache| {
            let ((wrong, total), inner_stats) =
                mdl.with_read_cache(&sources, 32, |src_cache: &dyn ReadCache<Tagged>| {
                    // Low ranks start late, so high ranks reach the
                    // collective first and must still serve them.
                    std::thread::sleep(Duration::from_millis(10 * (p - 1 - me) as u64));
                    let wrong = split
                        .par_iter()
                        .zip(source_reads.par_iter())
                        .filter(|&(&(cr, ci), &(sr, si))| {
                            // Both reads always happen (`|`), so the
                            // statistics are those of every read.
                            (cell_cache.get(Rank(cr), ci) != cell(cr, ci))
                                | (src_cache.get(Rank(sr), si) != tagged(sr, si))
                        })
                        .count();
                    let total = mdl.sum_u64(wrong as u64);
                    (wrong, total)
                });
            // The inner scope has closed on every rank; the outer one is
            // still served.
            let after_wrong = after
                .iter()
                .filter(|&&(r, i)| cell_cache.get(Rank(r), i) != cell(r, i))
                .count();
            mdl.barrier();
            ((wrong, total), after_wrong, inner_stats)
        });
    let (wrong, total) = inner_ok;
    ensure!(
        wrong == 0 && total == 0,
        "{wrong} wrong reads here, {total} in all"
    );
    ensure!(
        after_wrong == 0,
        "{after_wrong} wrong reads after the inner scope"
    );
    let want_inner = expected_stats(me, 32, &source_reads, len_of, size_of::<Tagged>());
    let want_outer = expected_stats(me, 8, &cell_reads, cells_len, 8);
    ensure!(
        inner_stats.without_waits() == want_inner,
        "inner stats {inner_stats:?}, want {want_inner:?}"
    );
    ensure!(
        outer_stats.without_waits() == want_outer,
        "outer stats {outer_stats:?}, want {want_outer:?}"
    );
    Ok(())
}

pub fn first_error_names_the_lowest_failing_rank<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let ok: Result<usize, String> = Ok(me * 2);
    ensure!(
        first_error(mdl, ok) == Ok(me * 2),
        "all Ok must pass through"
    );
    // The last rank fails, then the last two (when there are two).
    let last: Result<(), String> = if me + 1 == p {
        Err(format!("particle 42 on rank {me} has a negative mass"))
    } else {
        Ok(())
    };
    let want = RankError {
        rank: Rank(p - 1),
        message: format!("particle 42 on rank {} has a negative mass", p - 1),
        failed: 1,
    };
    ensure!(
        first_error(mdl, last) == Err(want.clone()),
        "one failing rank"
    );
    let two: Result<(), &str> = if me + 2 >= p { Err("") } else { Ok(()) };
    let got = first_error(mdl, two);
    let low = p.saturating_sub(2);
    ensure!(
        got == Err(RankError {
            rank: Rank(low),
            message: String::new(),
            failed: p - low,
        }),
        "empty messages from the last two ranks: {got:?}"
    );
    ensure!(
        want.to_string() == format!("error on rank {}: {}", p - 1, want.message),
        "display: {want}"
    );
    Ok(())
}
