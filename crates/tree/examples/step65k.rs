//! Time one all-active force calculation of the Plummer sphere
//! (65,536 particles, G = M = a = 1, eps 0.005, order 4, theta 0.7) and
//! report the interaction counts: `cargo run --release -p benzine-tree
//! --example step65k`.

use benzine_particles::plummer::plummer;
use benzine_tree::gravity::{GravityOptions, gravity};
use benzine_tree::kdtree::Tree;
use std::time::Instant;

fn main() {
    let p = plummer(65_536, 1.0, 1.0, 0.005, 1);
    let opts = GravityOptions {
        n_bucket: std::env::var("NB")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(8),
        ..GravityOptions::default()
    };
    let _ = gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap();
    let reps = 5;
    let t = Instant::now();
    for _ in 0..reps {
        std::hint::black_box(Tree::build(&p.pos, &p.mass, &p.eps, opts.n_bucket));
    }
    let build = t.elapsed().as_secs_f64() / reps as f64;
    let t = Instant::now();
    let mut r = None;
    for _ in 0..reps {
        r = Some(gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap());
    }
    let total = t.elapsed().as_secs_f64() / reps as f64;
    let r = r.unwrap();
    let n = r.stats.targets as f64;
    println!(
        "N = 65536, {} threads: build {:.4} s, build + moments + walk {:.4} s; per particle {:.1} pp + {:.1} pc interactions",
        rayon::current_num_threads(),
        build,
        total,
        r.stats.pp as f64 / n,
        r.stats.pc as f64 / n
    );
}
