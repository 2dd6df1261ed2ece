//! Collectives against serial answers computed from the same seeded data.

use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{Mdl, MdlExt, Rank, ReduceOp};
use rand::Rng;

use crate::{PS, rng};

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

#[test]
fn all_reduce_f64_is_the_rank_order_fold() {
    const N: usize = 257;
    for p in PS {
        // Serial answers: fold in rank order, element by element.
        let inputs: Vec<Vec<f64>> = (0..p).map(|r| reduce_input(r, N)).collect();
        let fold = |op: fn(f64, f64) -> f64| -> Vec<f64> {
            (0..N)
                .map(|i| (1..p).fold(inputs[0][i], |acc, r| op(acc, inputs[r][i])))
                .collect()
        };
        let want_sum = fold(|a, b| a + b);
        let want_min = fold(f64::min);
        let want_max = fold(f64::max);

        let got = ThreadsMdl::run(p, |mdl| {
            let mine = reduce_input(mdl.rank().0, N);
            let mut sum = mine.clone();
            mdl.all_reduce(&mut sum, ReduceOp::Sum);
            let mut min = mine.clone();
            mdl.all_reduce(&mut min, ReduceOp::Min);
            let mut max = mine;
            mdl.all_reduce(&mut max, ReduceOp::Max);
            (sum, min, max)
        });
        assert_eq!(got.len(), p);
        for (r, (sum, min, max)) in got.iter().enumerate() {
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(bits(sum), bits(&want_sum), "P = {p}, rank {r}: sum");
            assert_eq!(bits(min), bits(&want_min), "P = {p}, rank {r}: min");
            assert_eq!(bits(max), bits(&want_max), "P = {p}, rank {r}: max");
        }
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
            assert!(reverse.iter().zip(&want_sum).any(|(a, b)| a != b));
        }
    }
}

#[test]
fn all_reduce_integers_and_ext_helpers() {
    for p in PS {
        let got = ThreadsMdl::run(p, |mdl| {
            let r = mdl.rank().0 as u64;
            let mut v = [r * 1_000_003 + 7, 100 - r, r * r];
            let mut w = v;
            let mut x = v;
            mdl.all_reduce(&mut v, ReduceOp::Sum);
            mdl.all_reduce(&mut w, ReduceOp::Min);
            mdl.all_reduce(&mut x, ReduceOp::Max);
            let mut i = [r as i32 - 2];
            mdl.all_reduce(&mut i, ReduceOp::Min);
            let ext = (
                mdl.sum_u64(r + 1),
                mdl.sum_f64(0.5 * r as f64),
                mdl.min_f64(-(r as f64)),
                mdl.max_f64(r as f64 * 3.0),
                mdl.all_ok(true),
                mdl.all_ok(r + 1 != p as u64),
            );
            (v, w, x, i, ext)
        });
        let pu = p as u64;
        // Serial answers by closed forms over r = 0..p.
        let sum_r: u64 = (0..pu).sum();
        let sum_r2: u64 = (0..pu).map(|r| r * r).sum();
        for (v, w, x, i, ext) in got {
            assert_eq!(v, [sum_r * 1_000_003 + 7 * pu, 100 * pu - sum_r, sum_r2]);
            assert_eq!(w, [7, 100 - (pu - 1), 0]);
            assert_eq!(x, [(pu - 1) * 1_000_003 + 7, 100, (pu - 1) * (pu - 1)]);
            assert_eq!(i, [-2]);
            assert_eq!(ext.0, pu * (pu + 1) / 2);
            assert_eq!(ext.1, 0.5 * sum_r as f64);
            assert_eq!(ext.2, -((pu - 1) as f64));
            assert_eq!(ext.3, (pu - 1) as f64 * 3.0);
            assert!(ext.4);
            assert!(!ext.5, "all_ok must see the last rank's false");
        }
    }
}

/// The length rank `r` gathers: rank 0 sends nothing.
fn gather_len(r: usize) -> usize {
    [0, 5, 1, 9][r]
}

#[test]
fn all_gather_variable_lengths() {
    for p in PS {
        let got = ThreadsMdl::run(p, |mdl| {
            let r = mdl.rank().0 as u32;
            let mine: Vec<[u32; 2]> = (0..gather_len(r as usize) as u32).map(|i| [r, i]).collect();
            mdl.all_gather(&mine)
        });
        for gathered in got {
            assert_eq!(gathered.len(), p);
            for (r, part) in gathered.iter().enumerate() {
                let want: Vec<[u32; 2]> =
                    (0..gather_len(r) as u32).map(|i| [r as u32, i]).collect();
                assert_eq!(part, &want);
            }
        }
    }
}

#[test]
fn broadcast_from_every_root() {
    for p in PS {
        for root in 0..p {
            let got = ThreadsMdl::run(p, |mdl| {
                let r = mdl.rank().0;
                // Every rank starts with a different length; only the root's
                // data may survive.
                let mut data: Vec<f64> = (0..r * 3 + 1).map(|i| (r * 100 + i) as f64).collect();
                mdl.broadcast(Rank(root), &mut data);
                data
            });
            let want: Vec<f64> = (0..root * 3 + 1).map(|i| (root * 100 + i) as f64).collect();
            for data in got {
                assert_eq!(data, want, "P = {p}, root {root}");
            }
        }
    }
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

#[test]
fn all_to_all_v_delivers_every_element() {
    for p in PS {
        let got = ThreadsMdl::run(p, |mdl| {
            let me = mdl.rank().0;
            let send: Vec<Vec<[u32; 3]>> = (0..p).map(|dst| a2a_payload(me, dst, 0)).collect();
            mdl.all_to_all_v(&send)
        });
        for (me, recv) in got.iter().enumerate() {
            assert_eq!(recv.len(), p);
            for (src, part) in recv.iter().enumerate() {
                assert_eq!(part, &a2a_payload(src, me, 0), "P = {p}: {src} -> {me}");
            }
        }
    }
}

#[test]
fn repeated_collectives_have_no_generation_races() {
    const ROUNDS: u64 = 1500;
    for p in PS {
        let got = ThreadsMdl::run(p, |mdl| {
            let me = mdl.rank().0;
            let mut failures = 0u64;
            for round in 0..ROUNDS {
                // Skew the ranks' arrival a little so that fast ranks enter
                // the next collective while slow ones still read the last.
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

                let send: Vec<Vec<[u32; 3]>> =
                    (0..p).map(|dst| a2a_payload(me, dst, round % 16)).collect();
                let recv = mdl.all_to_all_v(&send);
                failures += u64::from(
                    recv.iter()
                        .enumerate()
                        .any(|(src, v)| v != &a2a_payload(src, me, round % 16)),
                );
                mdl.barrier();
            }
            failures
        });
        assert_eq!(got, vec![0; p], "P = {p}: failed collectives per rank");
    }
}

#[test]
fn single_rank_collectives_are_copies() {
    let mdl = ThreadsMdl::single();
    assert_eq!((mdl.rank(), mdl.size()), (Rank(0), 1));
    mdl.barrier();
    let mut v = [1.5, -2.0];
    mdl.all_reduce(&mut v, ReduceOp::Sum);
    assert_eq!(v, [1.5, -2.0]);
    assert_eq!(mdl.all_gather(&[3u8, 4]), vec![vec![3u8, 4]]);
    let mut b = vec![7i64];
    mdl.broadcast(Rank(0), &mut b);
    assert_eq!(b, vec![7]);
    assert_eq!(mdl.all_to_all_v(&[vec![1u32, 2]]), vec![vec![1u32, 2]]);
}
