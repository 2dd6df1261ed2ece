//! The combiner cache against a serial computation that applies the same
//! contributions in the documented order: per source, merged per target in
//! add order; at the owner, by source rank, then element index.

use std::collections::BTreeMap;

use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{CacheStats, Mdl, Rank};
use bytemuck::{Pod, Zeroable};
use rand::Rng;

use crate::{PS, rng};

/// A sum with a running maximum, as SPH accumulates e.g. du/dt and a
/// signal velocity.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct SumMax {
    sum: f64,
    max: f64,
}

fn sum_max(a: &mut SumMax, b: &SumMax) {
    a.sum += b.sum;
    a.max = a.max.max(b.max);
}

fn len_of(r: usize) -> usize {
    rng(&[20, r as u64]).random_range(50..400)
}

/// Rank `r`'s elements before any contribution.
fn initial(r: usize) -> Vec<f64> {
    let mut g = rng(&[21, r as u64]);
    (0..len_of(r)).map(|_| g.random_range(0.0..1.0)).collect()
}

const ADDS: u64 = 5000;

/// Rank `src`'s contributions in add order: (target rank, index, value).
/// Values are positive and spread over three decades, so the order of the
/// sums changes their bits but the condition number stays near 1.
fn contributions(src: usize, p: usize) -> Vec<(usize, usize, f64)> {
    let mut g = rng(&[22, src as u64, p as u64]);
    (0..ADDS)
        .map(|_| {
            let r = g.random_range(0..p);
            let i = g.random_range(0..len_of(r));
            (r, i, 10f64.powf(g.random_range(-1.0..2.0)))
        })
        .collect()
}

/// The serial reference in the documented order, for any element type.
fn serial_documented<T: Copy>(
    p: usize,
    init: impl Fn(usize) -> Vec<T>,
    value: impl Fn(f64) -> T,
    combine: impl Fn(&mut T, &T),
) -> Vec<Vec<T>> {
    let mut out: Vec<Vec<T>> = (0..p).map(&init).collect();
    let merged: Vec<BTreeMap<(usize, usize), T>> = (0..p)
        .map(|src| {
            let mut m = BTreeMap::new();
            for (r, i, v) in contributions(src, p) {
                m.entry((r, i))
                    .and_modify(|acc| combine(acc, &value(v)))
                    .or_insert_with(|| value(v));
            }
            m
        })
        .collect();
    for (owner, elems) in out.iter_mut().enumerate() {
        for m in &merged {
            for (&(_, i), v) in m.range((owner, 0)..(owner + 1, 0)) {
                combine(&mut elems[i], v);
            }
        }
    }
    out
}

/// The combiner statistics rank `me` must report.
fn expected_stats(me: usize, p: usize, elem_bytes: usize) -> CacheStats {
    let remote: Vec<_> = contributions(me, p)
        .into_iter()
        .filter(|&(r, _, _)| r != me)
        .map(|(r, i, _)| (r, i))
        .collect();
    let distinct = remote
        .iter()
        .collect::<std::collections::BTreeSet<_>>()
        .len();
    CacheStats {
        requests: remote.len() as u64,
        hits: (remote.len() - distinct) as u64,
        misses: distinct as u64,
        bytes: (distinct * (8 + elem_bytes)) as u64,
    }
}

fn run_f64(p: usize) -> Vec<(Vec<f64>, CacheStats)> {
    ThreadsMdl::run(p, |mdl| {
        let me = mdl.rank().0;
        let mut local = initial(me);
        let ((), stats) = mdl.with_combiner(
            &mut local,
            |a: &mut f64, b: &f64| *a += *b,
            |c| {
                for (r, i, v) in contributions(me, p) {
                    c.add(Rank(r), i, v);
                }
                // The handle's statistics are live during the scope.
                assert_eq!(c.stats().requests, expected_stats(me, p, 8).requests);
            },
        );
        (local, stats)
    })
}

#[test]
fn f64_sums_follow_the_documented_order() {
    for p in PS {
        let got = run_f64(p);
        let want = serial_documented(p, initial, |v| v, |a: &mut f64, b: &f64| *a += *b);
        // Plain serial sum in the order the contributions were generated.
        let mut plain: Vec<Vec<f64>> = (0..p).map(initial).collect();
        for src in 0..p {
            for (r, i, v) in contributions(src, p) {
                plain[r][i] += v;
            }
        }
        for (me, (local, stats)) in got.iter().enumerate() {
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(local), bits(&want[me]), "P = {p}, rank {me}");
            for (i, (a, b)) in local.iter().zip(&plain[me]).enumerate() {
                // Positive terms: the relative error of either order is at
                // most (terms per element) * eps < 100 * 2.2e-16.
                assert!(
                    (a - b).abs() <= 1e-12 * b.abs(),
                    "P = {p}, rank {me}, element {i}: {a} vs {b}"
                );
            }
            assert_eq!(*stats, expected_stats(me, p, 8), "P = {p}, rank {me}");
            assert_eq!(stats.hits + stats.misses, stats.requests);
        }
        // Running again gives the same bits, whatever the thread timing.
        let again = run_f64(p);
        for ((a, _), (b, _)) in got.iter().zip(&again) {
            assert!(a.iter().zip(b).all(|(x, y)| x.to_bits() == y.to_bits()));
        }
        if p > 1 {
            // The documented order differs in bits from the plain order
            // somewhere, or the bitwise comparison above proves little.
            assert!(
                got.iter()
                    .zip(&plain)
                    .any(|((l, _), q)| l.iter().zip(q).any(|(x, y)| x != y))
            );
        }
    }
}

#[test]
fn struct_sum_and_max_follow_the_documented_order() {
    let init = |r: usize| -> Vec<SumMax> {
        initial(r)
            .into_iter()
            .map(|x| SumMax { sum: x, max: x })
            .collect()
    };
    let value = |v: f64| SumMax { sum: v, max: v };
    for p in PS {
        let got = ThreadsMdl::run(p, |mdl| {
            let me = mdl.rank().0;
            let mut local = init(me);
            let ((), stats) = mdl.with_combiner(&mut local, sum_max, |c| {
                for (r, i, v) in contributions(me, p) {
                    c.add(Rank(r), i, value(v));
                }
            });
            (local, stats)
        });
        let want = serial_documented(p, init, value, sum_max);
        let mut plain = init_all(p, init);
        for src in 0..p {
            for (r, i, v) in contributions(src, p) {
                sum_max(&mut plain[r][i], &value(v));
            }
        }
        for (me, (local, stats)) in got.iter().enumerate() {
            for (i, ((a, w), q)) in local.iter().zip(&want[me]).zip(&plain[me]).enumerate() {
                assert_eq!(
                    a.sum.to_bits(),
                    w.sum.to_bits(),
                    "P = {p}, rank {me}, element {i}"
                );
                assert_eq!(a.max.to_bits(), w.max.to_bits());
                // Max is exact in any order; the sum as in the f64 test.
                assert_eq!(a.max, q.max);
                assert!((a.sum - q.sum).abs() <= 1e-12 * q.sum.abs());
            }
            assert_eq!(*stats, expected_stats(me, p, size_of::<SumMax>()));
        }
    }
}

fn init_all<T>(p: usize, init: impl Fn(usize) -> Vec<T>) -> Vec<Vec<T>> {
    (0..p).map(init).collect()
}

#[test]
fn single_rank_combiner_applies_at_close() {
    let mdl = ThreadsMdl::single();
    let mut local = vec![1.0, 2.0, 3.0];
    let (n, stats) = mdl.with_combiner(
        &mut local,
        |a: &mut f64, b: &f64| *a += *b,
        |c| {
            c.add(Rank(0), 2, 0.5);
            c.add(Rank(0), 0, 4.0);
            c.add(Rank(0), 2, 0.25);
            3
        },
    );
    assert_eq!(n, 3);
    assert_eq!(local, vec![5.0, 2.0, 3.75]);
    assert_eq!(
        stats,
        CacheStats::default(),
        "own contributions are not counted"
    );
}
