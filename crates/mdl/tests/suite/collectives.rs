//! Collectives against serial answers computed from the same seeded data.

use benzine_mdl::{Mdl, MdlExt, Rank, ReduceOp};
use rand::Rng;

use crate::{Check, Outcome, check, ensure, rng};

pub fn checks() -> Vec<Check> {
    vec![
        check!(all_reduce_f64_is_the_rank_order_fold),
        check!(all_reduce_integers_and_ext_helpers),
        check!(all_gather_variable_lengths),
        check!(broadcast_from_every_root),
        check!(all_to_all_v_delivers_every_element),
        check!(empty_and_zero_sized_data),
        check!(repeated_collectives_have_no_races),
        check!(single_rank_collectives_are_copies, single),
    ]
}

fn bits(v: &[f64]) -> Vec<u64> {
    v.iter().map(|x| x.to_bits()).collect()
}

/// Rank `r`'s vector for the reduction tests: values spread over many
/// binades, so that a different fold order changes the bits.
fn reduce_input(r: usize, n: usize) -> Vec<f64> {
    let mut g = rng(&[1, r as u64]);
    (0..n)
        .map(|_| {
            let sign = if g.random::<bool>() { 1.0 } else { -1.0 };
            sign * g.random::<f64>() * 10f64.powi(g.random_range(-8..8))
        })
        .collect()
}

pub fn all_reduce_f64_is_the_rank_order_fold<M: Mdl>(mdl: &M) -> Outcome {
    const N: usize = 257;
    let (p, me) = (mdl.size(), mdl.rank().0);
    // Serial answers: fold in rank order, element by element.
    let inputs: Vec<Vec<f64>> = (0..p).map(|r| reduce_input(r, N)).collect();
    let fold = |op: fn(f64, f64) -> f64| -> Vec<f64> {
        (0..N)
            .map(|i| (1..p).fold(inputs[0][i], |acc, r| op(acc, inputs[r][i])))
            .collect()
    };
    let mut sum = inputs[me].clone();
    mdl.all_reduce(&mut sum, ReduceOp::Sum);
    let mut min = inputs[me].clone();
    mdl.all_reduce(&mut min, ReduceOp::Min);
    let mut max = inputs[me].clone();
    mdl.all_reduce(&mut max, ReduceOp::Max);
    ensure!(
        bits(&sum) == bits(&fold(|a, b| a + b)),
        "sum is not the rank-order fold"
    );
    ensure!(bits(&min) == bits(&fold(f64::min)), "min");
    ensure!(bits(&max) == bits(&fold(f64::max)), "max");
    if p > 2 {
        // The data is chosen so that order matters: a reverse fold must
        // differ somewhere, or the bit test above proves nothing.
        let reverse: Vec<f64> = (0..N)
            .map(|i| {
                (0..p - 1)
                    .rev()
                    .fold(inputs[p - 1][i], |acc, r| acc + inputs[r][i])
            })
            .collect();
        ensure!(
            bits(&reverse) != bits(&sum),
            "the data does not make the fold order matter"
        );
    }
    Ok(())
}

pub fn all_reduce_integers_and_ext_helpers<M: Mdl>(mdl: &M) -> Outcome {
    let p = mdl.size();
    let r = mdl.rank().0 as u64;
    let mut v = [r * 1_000_003 + 7, 100 - r, r * r];
    let mut w = v;
    let mut x = v;
    mdl.all_reduce(&mut v, ReduceOp::Sum);
    mdl.all_reduce(&mut w, ReduceOp::Min);
    mdl.all_reduce(&mut x, ReduceOp::Max);
    let mut i = [r as i32 - 2];
    mdl.all_reduce(&mut i, ReduceOp::Min);
    let pu = p as u64;
    // Serial answers by closed forms over r = 0..p.
    let sum_r: u64 = (0..pu).sum();
    let sum_r2: u64 = (0..pu).map(|r| r * r).sum();
    ensure!(
        v == [sum_r * 1_000_003 + 7 * pu, 100 * pu - sum_r, sum_r2],
        "u64 sum {v:?}"
    );
    ensure!(w == [7, 100 - (pu - 1), 0], "u64 min {w:?}");
    ensure!(
        x == [(pu - 1) * 1_000_003 + 7, 100, (pu - 1) * (pu - 1)],
        "u64 max {x:?}"
    );
    ensure!(i == [-2], "i32 min {i:?}");
    ensure!(mdl.sum_u64(r + 1) == pu * (pu + 1) / 2, "sum_u64");
    ensure!(mdl.sum_f64(0.5 * r as f64) == 0.5 * sum_r as f64, "sum_f64");
    ensure!(mdl.min_f64(-(r as f64)) == -((pu - 1) as f64), "min_f64");
    ensure!(
        mdl.max_f64(r as f64 * 3.0) == (pu - 1) as f64 * 3.0,
        "max_f64"
    );
    ensure!(mdl.all_ok(true), "all_ok(true) on every rank");
    ensure!(
        !mdl.all_ok(r + 1 != pu),
        "all_ok must see the last rank's false"
    );
    Ok(())
}

/// The length rank `r` gathers: rank 0 sends nothing.
fn gather_len(r: usize) -> usize {
    [0, 5, 1, 9][r % 4]
}

pub fn all_gather_variable_lengths<M: Mdl>(mdl: &M) -> Outcome {
    let p = mdl.size();
    let r = mdl.rank().0 as u32;
    let mine: Vec<[u32; 2]> = (0..gather_len(r as usize) as u32).map(|i| [r, i]).collect();
    let gathered = mdl.all_gather(&mine);
    ensure!(
        gathered.len() == p,
        "{} parts for {p} ranks",
        gathered.len()
    );
    for (r, part) in gathered.iter().enumerate() {
        let want: Vec<[u32; 2]> = (0..gather_len(r) as u32).map(|i| [r as u32, i]).collect();
        ensure!(part == &want, "part of rank {r}: {part:?}");
    }
    Ok(())
}

pub fn broadcast_from_every_root<M: Mdl>(mdl: &M) -> Outcome {
    let r = mdl.rank().0;
    for root in 0..mdl.size() {
        // Every rank starts with a different length; only the root's data
        // may survive.
        let mut data: Vec<f64> = (0..r * 3 + 1).map(|i| (r * 100 + i) as f64).collect();
        mdl.broadcast(Rank(root), &mut data);
        let want: Vec<f64> = (0..root * 3 + 1).map(|i| (root * 100 + i) as f64).collect();
        ensure!(data == want, "root {root}: {data:?}");
    }
    Ok(())
}

/// What rank `src` sends rank `dst` in the all-to-all tests: a seeded
/// random length in 0..12 (often 0), elements tagged with (src, dst, k).
fn a2a_payload(src: usize, dst: usize, round: u64) -> Vec<[u32; 3]> {
    let mut g = rng(&[2, src as u64, dst as u64, round]);
    let n = if g.random_range(0..4) == 0 {
        0
    } else {
        g.random_range(0..12)
    };
    (0..n).map(|k| [src as u32, dst as u32, k]).collect()
}

pub fn all_to_all_v_delivers_every_element<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let send: Vec<Vec<[u32; 3]>> = (0..p).map(|dst| a2a_payload(me, dst, 0)).collect();
    let recv = mdl.all_to_all_v(&send);
    ensure!(recv.len() == p, "{} parts for {p} ranks", recv.len());
    for (src, part) in recv.iter().enumerate() {
        ensure!(part == &a2a_payload(src, me, 0), "{src} -> {me}: {part:?}");
    }
    Ok(())
}

/// Zero-length vectors everywhere, and a zero-sized element type, which
/// has no bytes to send but still has lengths.
pub fn empty_and_zero_sized_data<M: Mdl>(mdl: &M) -> Outcome {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let mut nothing: [f64; 0] = [];
    mdl.all_reduce(&mut nothing, ReduceOp::Sum);
    let g = mdl.all_gather::<u64>(&[]);
    ensure!(g == vec![Vec::<u64>::new(); p], "empty all_gather: {g:?}");
    let a = mdl.all_to_all_v::<u16>(&vec![Vec::new(); p]);
    ensure!(a == vec![Vec::<u16>::new(); p], "empty all_to_all_v: {a:?}");
    let mut b: Vec<u32> = if me == 0 {
        Vec::new()
    } else {
        vec![me as u32; me]
    };
    mdl.broadcast(Rank(0), &mut b);
    ensure!(b.is_empty(), "empty broadcast left {b:?}");
    // Zero-sized elements: only the lengths travel.
    let units = mdl.all_gather(&vec![(); me + 2]);
    for (r, u) in units.iter().enumerate() {
        ensure!(
            u.len() == r + 2,
            "all_gather of (): rank {r} gave {}",
            u.len()
        );
    }
    let send: Vec<Vec<()>> = (0..p).map(|dst| vec![(); me * 10 + dst]).collect();
    let recv = mdl.all_to_all_v(&send);
    for (src, u) in recv.iter().enumerate() {
        ensure!(
            u.len() == src * 10 + me,
            "all_to_all_v of (): {src} -> {me} gave {}",
            u.len()
        );
    }
    let mut bu = vec![(); 3 + me];
    mdl.broadcast(Rank(p - 1), &mut bu);
    ensure!(bu.len() == 3 + p - 1, "broadcast of (): {}", bu.len());
    Ok(())
}

pub fn repeated_collectives_have_no_races<M: Mdl>(mdl: &M) -> Outcome {
    const ROUNDS: u64 = 1000;
    let (p, me) = (mdl.size(), mdl.rank().0);
    let mut failures = 0u64;
    for round in 0..ROUNDS {
        // Skew the ranks' arrival a little so that fast ranks enter the
        // next collective while slow ones still read the last.
        if (round as usize + me).is_multiple_of(7) {
            std::thread::yield_now();
        }
        let x = mdl.sum_u64(round * 10 + me as u64);
        let want: u64 = (0..p as u64).map(|r| round * 10 + r).sum();
        failures += u64::from(x != want);

        let g = mdl.all_gather(&[round as u32, me as u32]);
        failures += u64::from(
            g.iter()
                .enumerate()
                .any(|(r, v)| v != &[round as u32, r as u32]),
        );

        let root = (round as usize) % p;
        let mut b = if me == root {
            vec![round; 3]
        } else {
            Vec::new()
        };
        mdl.broadcast(Rank(root), &mut b);
        failures += u64::from(b != vec![round; 3]);

        let send: Vec<Vec<[u32; 3]>> = (0..p).map(|dst| a2a_payload(me, dst, round % 16)).collect();
        let recv = mdl.all_to_all_v(&send);
        failures += u64::from(
            recv.iter()
                .enumerate()
                .any(|(src, v)| v != &a2a_payload(src, me, round % 16)),
        );
        mdl.barrier();
    }
    ensure!(
        failures == 0,
        "{failures} of {} collectives failed",
        ROUNDS * 4
    );
    Ok(())
}

pub fn single_rank_collectives_are_copies<M: Mdl>(mdl: &M) -> Outcome {
    ensure!(
        (mdl.rank(), mdl.size()) == (Rank(0), 1),
        "not a one-rank world"
    );
    mdl.barrier();
    let mut v = [1.5, -2.0];
    mdl.all_reduce(&mut v, ReduceOp::Sum);
    ensure!(v == [1.5, -2.0], "all_reduce {v:?}");
    ensure!(
        mdl.all_gather(&[3u8, 4]) == vec![vec![3u8, 4]],
        "all_gather"
    );
    let mut b = vec![7i64];
    mdl.broadcast(Rank(0), &mut b);
    ensure!(b == vec![7], "broadcast {b:?}");
    ensure!(
        mdl.all_to_all_v(&[vec![1u32, 2]]) == vec![vec![1u32, 2]],
        "all_to_all_v"
    );
    Ok(())
}
