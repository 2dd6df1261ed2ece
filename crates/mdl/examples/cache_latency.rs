//! Measure what the MDL's communication costs on this machine: the time of
//! a small reduction, of a read-cache miss (one line fetched by one
//! reader), and of misses fetched by many rayon tasks at once.
//!
//! ```text
//! cargo run --release -p benzine-mdl --example cache_latency            # threads, P = 2
//! cargo build --release -p benzine-mdl --features mpi --example cache_latency
//! mpirun -np 2 target/release/examples/cache_latency                    # MPI
//! ```
//!
//! Rank 0 prints one line per measurement. Nothing is asserted: this is a
//! measurement, not a test.

use std::time::Instant;

use benzine_mdl::harness::{AnyMdl, Backend, run_ranks};
use benzine_mdl::{Mdl, MdlExt, Rank};
use rayon::prelude::*;

/// Elements each rank exposes, and line lengths of the miss measurements.
const N: usize = 200_000;

fn job(mdl: &AnyMdl<'_>) {
    let (p, me) = (mdl.size(), mdl.rank().0);
    let say = |what: &str, secs: f64, count: usize| {
        if me == 0 {
            println!(
                "{:<52} {:>9.2} us each ({count} in {secs:.3} s)",
                what,
                1e6 * secs / count as f64
            );
        }
    };
    if me == 0 {
        let on = match mdl.backend() {
            Backend::Threads => "threads",
            Backend::Mpi => "MPI",
        };
        println!(
            "{on}, P = {p}, rayon threads per rank = {}",
            rayon::current_num_threads()
        );
    }
    mdl.barrier();
    let rounds = 2000;
    let t = Instant::now();
    for i in 0..rounds {
        mdl.sum_f64(i as f64);
    }
    say(
        "sum_f64 (all_reduce of one f64)",
        t.elapsed().as_secs_f64(),
        rounds,
    );

    let local: Vec<[f64; 4]> = (0..N).map(|i| [(me * N + i) as f64; 4]).collect();
    let next = Rank((me + 1) % p);
    // One reader, every read a miss (line of 1): the round trip.
    let misses = 5000.min(N);
    let ((), stats) = mdl.with_read_cache(&local, 1, |cache| {
        let t = Instant::now();
        let mut sum = 0.0;
        for i in 0..misses {
            sum += cache.get(next, i)[0];
        }
        std::hint::black_box(sum);
        let secs = mdl.max_f64(t.elapsed().as_secs_f64());
        say("miss, one reader, line of 1 (32 B)", secs, misses);
    });
    assert!(p == 1 || stats.misses == misses as u64);
    // Many rayon readers, lines of 32 elements (1 KiB): throughput.
    let ((), stats) = mdl.with_read_cache(&local, 32, |cache| {
        let t = Instant::now();
        let sum: f64 = (0..N).into_par_iter().map(|i| cache.get(next, i)[0]).sum();
        std::hint::black_box(sum);
        let secs = mdl.max_f64(t.elapsed().as_secs_f64());
        say(
            "read, rayon readers, line of 32 (1 KiB), per line",
            secs,
            N / 32,
        );
    });
    if me == 0 {
        println!(
            "  rank 0 stats: {} requests, {} misses, {} bytes",
            stats.requests, stats.misses, stats.bytes
        );
    }
}

fn main() {
    run_ranks(2, job);
}
