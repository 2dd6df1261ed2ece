//! Where ranks lose time in one all-active force calculation of the 10^6
//! Plummer sphere (G = M = a = 1, eps 0.005, theta 0.7, order 4):
//! per rank the particles, interactions, gravity wall time, the CPU time
//! of the walking threads and of the rest of the process (the read caches'
//! communication threads), and the cache traffic. docs/parallel.md,
//! "Scaling on this machine", has the figures and the commands:
//!
//! ```sh
//! cargo build --release -p benzine-tree --features benzine-mdl/mpi --example mpi_scale
//! RAYON_NUM_THREADS=2 target/release/examples/mpi_scale            # 1 rank x 2 threads
//! mpirun -np 2 --bind-to none -x RAYON_NUM_THREADS=1 target/release/examples/mpi_scale
//! ```
//!
//! `N` sets the particle count (default 10^6); `RANKS` (default 1) runs
//! that many thread-ranks of the threads backend (sharing the process's
//! rayon pool) when not under `mpirun`. The sphere is made on rank
//! 0 and spread by ORB over the particle counts; a second calculation
//! follows on domains cut by the first one's interactions (the run's ORB
//! weight), and both are reported. `REPS` (default 1) repeats each
//! calculation, so that the later ones show the steady state of a run (the
//! large arrays kept from the call before; the first call also pays for
//! fresh pages).

use benzine_mdl::harness::{AnyMdl, run_ranks};
use benzine_mdl::{Mdl, MdlExt, Rank};
use benzine_particles::Particles;
use benzine_particles::plummer::plummer;
use benzine_tree::domain::{OrbOptions, decompose};
use benzine_tree::gravity::{GravityOptions, gravity_collective};
use std::time::Instant;

/// CPU seconds (user + system) in a `/proc` `stat` file's fields 14 and 15.
fn stat_cpu(path: &str) -> f64 {
    let s = std::fs::read_to_string(path).unwrap_or_default();
    // The name field (2) is in parentheses and may hold spaces.
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    let f: Vec<&str> = rest.split_whitespace().collect();
    let ticks = |i: usize| f.get(i).and_then(|x| x.parse::<f64>().ok()).unwrap_or(0.0);
    // Fields 14 and 15 of the file are 12 and 13 after the name (3 is 0).
    (ticks(11) + ticks(12)) / 100.0
}

/// Minor page faults of the whole process so far (`/proc/self/stat` field
/// 10): fresh pages the kernel had to zero.
fn minor_faults() -> f64 {
    let s = std::fs::read_to_string("/proc/self/stat").unwrap_or_default();
    let rest = s.rsplit_once(')').map_or("", |(_, r)| r);
    rest.split_whitespace()
        .nth(7)
        .and_then(|x| x.parse().ok())
        .unwrap_or(0.0)
}

/// CPU seconds of the whole process (its ended threads included), and of
/// its live threads other than the communication threads (the rank's own
/// thread and the rayon workers), by name.
fn cpu_now() -> (f64, f64) {
    let process = stat_cpu("/proc/self/stat");
    let mut compute = 0.0;
    if let Ok(dir) = std::fs::read_dir("/proc/self/task") {
        for t in dir.flatten() {
            let base = t.path();
            let name = std::fs::read_to_string(base.join("comm")).unwrap_or_default();
            if !name.starts_with("benzine-cache") {
                compute += stat_cpu(&base.join("stat").to_string_lossy());
            }
        }
    }
    (process, compute)
}

/// One measured force calculation on this rank's particles.
fn measure(mdl: &AnyMdl<'_>, p: &Particles, opts: &GravityOptions, label: &str) -> Vec<f64> {
    mdl.barrier();
    let (proc0, comp0) = cpu_now();
    let faults0 = minor_faults();
    let t0 = Instant::now();
    let r = gravity_collective(mdl, &p.pos, &p.mass, &p.eps, None, opts).expect("gravity");
    let wall = t0.elapsed().as_secs_f64();
    let (proc1, comp1) = cpu_now();
    let faults = minor_faults() - faults0;
    let (cpu_compute, cpu_comm) = (comp1 - comp0, (proc1 - proc0) - (comp1 - comp0));
    let inter: f64 = r.interactions.iter().sum();
    let st = mdl.all_gather(&[
        r.stats.pp as f64,
        r.stats.pp_far as f64,
        r.stats.pc as f64,
        r.stats.cells_opened as f64,
    ]);
    if mdl.rank() == Rank(0) {
        let sum = |k: usize| st.iter().map(|v| v[k]).sum::<f64>();
        println!(
            "{label}: walk: pp {:.4e}, pp far {:.4e}, pc {:.4e}, nodes visited {:.4e} (all ranks)",
            sum(0),
            sum(1),
            sum(2),
            sum(3)
        );
    }
    let n_total = mdl.sum_u64(p.len() as u64) as f64;
    let wall_max = mdl.max_f64(wall);
    let c = &r.cache;
    let mine = [
        p.len() as f64,
        inter,
        wall,
        cpu_compute,
        cpu_comm,
        c.requests as f64,
        c.misses as f64,
        c.bytes as f64,
        c.blocked as f64,
        c.blocked_ns as f64 * 1e-9,
        faults,
    ];
    let all = mdl.all_gather(&mine);
    if mdl.rank() == Rank(0) {
        println!(
            "{label}: N = {n_total}, {} ranks x {} threads: gravity {wall_max:.3} s (slowest rank)",
            mdl.size(),
            rayon::current_num_threads()
        );
        for (k, v) in all.iter().enumerate() {
            println!(
                "  rank {k}: {:.0} particles, {:.3e} interactions, wall {:.3} s, CPU walk+own {:.2} s, CPU comm threads {:.2} s, wait fraction {:.3}, remote reads {:.3e}, misses {:.0}, {:.2} MB ({:.1} B/particle), blocked reads {:.0} for {:.3} s ({:.0} us each), page faults {:.0}",
                v[0],
                v[1],
                v[2],
                v[3],
                v[4],
                1.0 - v[3] / (v[2] * rayon::current_num_threads() as f64),
                v[5],
                v[6],
                v[7] / 1e6,
                v[7] / v[0].max(1.0),
                v[8],
                v[9],
                1e6 * v[9] / v[8].max(1.0),
                v[10]
            );
            // The balance of the work itself, apart from its time.
            println!(
                "    rank {k} walk: pp {:.4e}, pp far {:.4e}, pc {:.4e}, visits {:.4e}",
                st[k][0], st[k][1], st[k][2], st[k][3]
            );
        }
    }
    r.interactions
}

fn main() {
    let n: usize = std::env::var("N")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let reps: usize = std::env::var("REPS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
        .max(1);
    // Thread-ranks (the threads backend, sharing one rayon pool) when not
    // under mpirun: the distributed walk without MPI.
    let ranks: usize = std::env::var("RANKS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
        .max(1);
    run_ranks(ranks, |mdl| {
        let mut p = if mdl.rank() == Rank(0) {
            plummer(n, 1.0, 1.0, 0.005, 1)
        } else {
            Particles::new()
        };
        let opts = GravityOptions::default();
        if mdl.size() > 1 {
            decompose(mdl, &mut p, &OrbOptions::default()).expect("domains");
        }
        let mut work = Vec::new();
        for _ in 0..reps {
            work = measure(mdl, &p, &opts, "domains by count");
        }
        if mdl.size() > 1 {
            p.work = work;
            let t = Instant::now();
            decompose(mdl, &mut p, &OrbOptions::default()).expect("domains");
            let dt = mdl.max_f64(t.elapsed().as_secs_f64());
            if mdl.rank() == Rank(0) {
                println!("ORB by the interactions: {dt:.3} s");
            }
            for _ in 0..reps {
                measure(mdl, &p, &opts, "domains by interactions");
            }
        }
    });
}
