//! Time a periodic force calculation and its Ewald part: `cargo run
//! --release -p benzine-tree --example periodic1e6 [N]` (default 10^6
//! uniform particles in the unit box plus, with `clustered`, a Plummer
//! clump of a third of them).

mod common;

use benzine_tree::ewald::{Ewald, EwaldParams};
use benzine_tree::gravity::{GravityOptions, gravity};
use rayon::prelude::*;
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args
        .get(1)
        .and_then(|s| s.parse().ok())
        .unwrap_or(1_000_000);
    let clustered = args.iter().any(|a| a == "clustered");
    let p = common::periodic_box(n, clustered);
    let eps = vec![0.0; n];
    let opts = GravityOptions {
        periodic: Some(1.0),
        ..GravityOptions::default()
    };
    let t = Instant::now();
    let r = gravity(&p.pos, &p.mass, &eps, &opts).unwrap();
    let total = t.elapsed().as_secs_f64();
    // The Ewald part alone: moments, the cube-pair step and one evaluation
    // per particle (the same work gravity does for it).
    let t = Instant::now();
    let ew = Ewald::new(&EwaldParams::new(1.0), &p.pos, &p.mass).unwrap();
    let s: f64 = p.pos.par_iter().map(|&x| ew.correction(x).1[0]).sum();
    std::hint::black_box(s);
    let ewald = t.elapsed().as_secs_f64();
    let k = r.stats.targets as f64;
    println!(
        "N = {n}{}, {} threads: periodic force {total:.2} s, of which Ewald {ewald:.2} s ({:.1} %); per particle {:.1} pp + {:.1} pc",
        if clustered { " clustered" } else { "" },
        rayon::current_num_threads(),
        100.0 * ewald / total,
        r.stats.pp as f64 / k,
        r.stats.pc as f64 / k
    );
}
