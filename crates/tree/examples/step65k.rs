//! Time one all-active force calculation of the Plummer sphere
//! (65,536 particles, G = M = a = 1, eps 0.005, order 4, theta 0.7) and
//! report the interaction counts: `cargo run --release -p benzine-tree
//! --example step65k`.
//!
//! Environment: `WALK=fmm` for the cell-cell walk (default the
//! particle-cell walk), `THETA` and `ORDER` to change those, `NB` the
//! bucket size, `RMS=1` to also print the RMS and maximum relative
//! acceleration error against a direct sum over every source at 4096 of
//! the particles (every 16th).

use benzine_particles::plummer::plummer;
use benzine_tree::gravity::{GravityOptions, Walk, gravity};
use benzine_tree::kdtree::Tree;
use benzine_tree::softening::{p2p, pair_eps};
use std::time::Instant;

fn main() {
    let p = plummer(65_536, 1.0, 1.0, 0.005, 1);
    let opts = GravityOptions {
        n_bucket: std::env::var("NB")
            .ok()
            .and_then(|s| s.parse().ok())
            .unwrap_or(8),
        theta: env_or("THETA", 0.7),
        order: env_or("ORDER", 4),
        walk: if std::env::var("WALK").is_ok_and(|w| w == "fmm") {
            Walk::CellCell
        } else {
            Walk::ParticleCell
        },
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
        "N = 65536, {:?} theta {} order {}, {} threads: build {:.4} s, build + moments + walk {:.4} s; per particle {:.1} pp + {:.1} pc interactions",
        opts.walk,
        opts.theta,
        opts.order,
        rayon::current_num_threads(),
        build,
        total,
        r.stats.pp as f64 / n,
        r.stats.pc as f64 / n
    );
    if std::env::var("RMS").is_ok_and(|v| v == "1") {
        let (mut s2, mut mx) = (0.0f64, 0.0f64);
        let sample: Vec<usize> = (0..p.pos.len()).step_by(16).collect();
        for &i in &sample {
            let mut a = [0.0; 3];
            for j in 0..p.pos.len() {
                if j == i {
                    continue;
                }
                let dx = [0, 1, 2].map(|k| p.pos[i][k] - p.pos[j][k]);
                let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
                let (_, g) = p2p(r2, p.mass[j], pair_eps(p.eps[i], p.eps[j]));
                for k in 0..3 {
                    a[k] -= g * dx[k];
                }
            }
            let d = [0, 1, 2].map(|k| r.acc[i][k] - a[k]);
            let e = ((d[0] * d[0] + d[1] * d[1] + d[2] * d[2])
                / (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]))
                .sqrt();
            s2 += e * e;
            mx = mx.max(e);
        }
        println!(
            "against direct summation at {} particles: rms {:.3e}, max {:.3e}",
            sample.len(),
            (s2 / sample.len() as f64).sqrt(),
            mx
        );
    }
}

fn env_or<T: std::str::FromStr>(name: &str, default: T) -> T {
    std::env::var(name)
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(default)
}
