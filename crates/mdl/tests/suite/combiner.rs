//! The combiner cache against a serial computation that applies the same
//! contributions in the documented order: per source, merged per target in
//! add order; at the owner, by source rank, then element index.

use std::collections::{BTreeMap, BTreeSet};

use benzine_mdl::{CacheStats, Mdl, Rank};
use bytemuck::{Pod, Zeroable};
use rand::Rng;

use crate::{Check, Outcome, check, ensure, rng};

pub fn checks() -> Vec<Check> {
    vec![
        check!(f64_sums_follow_the_documented_order),
        check!(struct_sum_and_max_follow_the_documented_order),
        check!(own_contributions_apply_at_close_uncounted),
    ]
}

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

fn add_f64(a: &mut f64, b: &f64) {
    *a += *b;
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

/// The serial reference in the documented order, for rank `owner`.
fn serial_documented<T: Copy>(
    owner: usize,
    p: usize,
    init: impl Fn(usize) -> Vec<T>,
    value: impl Fn(f64) -> T,
    combine: impl Fn(&mut T, &T),
) -> Vec<T> {
    let mut out = init(owner);
    for src in 0..p {
        let mut merged: BTreeMap<usize, T> = BTreeMap::new();
        for (r, i, v) in contributions(src, p) {
            if r == owner {
                merged
                    .entry(i)
                    .and_modify(|acc| combine(acc, &value(v)))
                    .or_insert_with(|| value(v));
            }
        }
        for (i, v) in &merged {
            combine(&mut out[*i], v);
        }
    }
    out
}

/// Rank `owner`'s elements with every contribution added in the order the
/// sources generated them (not the documented order).
fn serial_plain<T: Copy>(
    owner: usize,
    p: usize,
    init: impl Fn(usize) -> Vec<T>,
    value: impl Fn(f64) -> T,
    combine: impl Fn(&mut T, &T),
) -> Vec<T> {
    let mut out = init(owner);
    for src in 0..p {
        for (r, i, v) in contributions(src, p) {
            if r == owner {
                combine(&mut out[i], &value(v));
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
    let distinct = remote.iter().collect::<BTreeSet<_>>().len();
    CacheStats {
        requests: remote.len() as u64,
        hits: (remote.len() - distinct) as u64,
        misses: distinct as u64,
        bytes: (distinct * (8 + elem_bytes)) as u64,
        ..CacheStats::default()
    }
}

fn run_f64<M: Mdl>(mdl: &M) -> Result<(Vec<f64>, CacheStats), String> {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let mut local = initial(me);
    let (live, stats) = mdl.with_combiner(&mut local, add_f64, |c| {
        for (r, i, v) in contributions(me, p) {
            c.add(Rank(r), i, v);
        }
        c.stats()
    });
    // The handle's statistics are live during the scope.
    ensure!(
        live.requests == expected_stats(me, p, 8).requests,
        "live stats {live:?}"
    );
    Ok((local, stats))
}

pub fn f64_sums_follow_the_documented_order<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let (local, stats) = run_f64(mdl)?;
    let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
    let want = serial_documented(me, p, initial, |v| v, add_f64);
    let plain = serial_plain(me, p, initial, |v| v, add_f64);
    ensure!(
        bits(&local) == bits(&want),
        "not the documented order's bits"
    );
    for (i, (a, b)) in local.iter().zip(&plain).enumerate() {
        // Positive terms: the relative error of either order is at most
        // (terms per element) * eps < 100 * 2.2e-16.
        ensure!(
            (a - b).abs() <= 1e-12 * b.abs(),
            "element {i}: {a} vs plain order {b}"
        );
    }
    ensure!(
        stats == expected_stats(me, p, 8),
        "stats {stats:?}, want {:?}",
        expected_stats(me, p, 8)
    );
    ensure!(stats.hits + stats.misses == stats.requests, "hits + misses");
    // Running again gives the same bits, whatever the message timing.
    let (again, _) = run_f64(mdl)?;
    ensure!(bits(&again) == bits(&local), "a second run differs");
    if p > 1 {
        // The documented order differs in bits from the plain order on
        // some rank, or the bitwise comparison above proves little.
        let differs = (0..p).any(|r| {
            bits(&serial_documented(r, p, initial, |v| v, add_f64))
                != bits(&serial_plain(r, p, initial, |v| v, add_f64))
        });
        ensure!(differs, "the data does not make the order matter");
    }
    Ok(())
}

pub fn struct_sum_and_max_follow_the_documented_order<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let init = |r: usize| -> Vec<SumMax> {
        initial(r)
            .into_iter()
            .map(|x| SumMax { sum: x, max: x })
            .collect()
    };
    let value = |v: f64| SumMax { sum: v, max: v };
    let mut local = init(me);
    let ((), stats) = mdl.with_combiner(&mut local, sum_max, |c| {
        for (r, i, v) in contributions(me, p) {
            c.add(Rank(r), i, value(v));
        }
    });
    let want = serial_documented(me, p, init, value, sum_max);
    let plain = serial_plain(me, p, init, value, sum_max);
    for (i, ((a, w), q)) in local.iter().zip(&want).zip(&plain).enumerate() {
        ensure!(
            a.sum.to_bits() == w.sum.to_bits() && a.max.to_bits() == w.max.to_bits(),
            "element {i}: {a:?} vs documented {w:?}"
        );
        // Max is exact in any order; the sum as in the f64 check.
        ensure!(a.max == q.max, "element {i}: max {} vs {}", a.max, q.max);
        ensure!(
            (a.sum - q.sum).abs() <= 1e-12 * q.sum.abs(),
            "element {i}: sum {} vs {}",
            a.sum,
            q.sum
        );
    }
    let want_stats = expected_stats(me, p, size_of::<SumMax>());
    ensure!(stats == want_stats, "stats {stats:?}, want {want_stats:?}");
    Ok(())
}

pub fn own_contributions_apply_at_close_uncounted<M: Mdl>(mdl: &M) -> Outcome {
    let me = mdl.rank().0 as f64;
    let mut local = vec![1.0, 2.0, 3.0];
    let (n, stats) = mdl.with_combiner(&mut local, add_f64, |c| {
        c.add(mdl.rank(), 2, 0.5 + me);
        c.add(mdl.rank(), 0, 4.0);
        c.add(mdl.rank(), 2, 0.25);
        3
    });
    ensure!(n == 3, "closure result {n}");
    // Merged first (0.5 + me + 0.25), then applied: exact in binary.
    ensure!(
        local == vec![5.0, 2.0, 3.0 + (0.5 + me + 0.25)],
        "elements {local:?}"
    );
    ensure!(
        stats == CacheStats::default(),
        "own contributions are not counted: {stats:?}"
    );
    Ok(())
}
