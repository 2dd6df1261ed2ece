//! What accuracy costs: one periodic force calculation at theta 0.7 and
//! orders 4, 5 and 6, and at theta 0.5 order 4, run in turn (alternating,
//! so the machine's load drifts over all alike) and reported as medians
//! and ratios to theta 0.7 order 4:
//! `cargo run --release -p benzine-tree --example order_cost [N] [clustered] [reps]`
//! (default 2*10^5 uniform particles in the unit box, 3 repetitions).

use benzine_particles::plummer::{plummer, uniform_cube};
use benzine_tree::gravity::{GravityOptions, gravity};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let clustered = args.iter().any(|a| a == "clustered");
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let mut p = uniform_cube(n, 1.0, 0.0, 1.0, 0.0, 1);
    if clustered {
        let c = plummer(n / 3, 1.0, 0.02, 0.0, 2);
        for (k, x) in c.pos.iter().enumerate() {
            p.pos[k] = [0, 1, 2].map(|a| (0.3 + x[a]).rem_euclid(1.0));
        }
    }
    let eps = vec![0.0; n];
    let configs = [(0.7, 4u8), (0.7, 5), (0.7, 6), (0.5, 4)];
    let mut times = vec![Vec::new(); configs.len()];
    let mut counts = vec![(0.0, 0.0); configs.len()];
    for _ in 0..reps {
        for (k, &(theta, order)) in configs.iter().enumerate() {
            let opts = GravityOptions {
                theta,
                order,
                periodic: Some(1.0),
                ..GravityOptions::default()
            };
            let t = Instant::now();
            let r = gravity(&p.pos, &p.mass, &eps, &opts).unwrap();
            times[k].push(t.elapsed().as_secs_f64());
            let m = r.stats.targets as f64;
            counts[k] = (r.stats.pp as f64 / m, r.stats.pc as f64 / m);
        }
    }
    let median = |v: &mut Vec<f64>| {
        v.sort_by(f64::total_cmp);
        v[v.len() / 2]
    };
    let base = median(&mut times[0].clone());
    println!(
        "N = {n}{}, {} threads, {reps} runs each, periodic:",
        if clustered { " clustered" } else { " uniform" },
        rayon::current_num_threads()
    );
    for (k, &(theta, order)) in configs.iter().enumerate() {
        let t = median(&mut times[k]);
        println!(
            "  theta {theta} order {order}: median {t:.3} s, {:.2} x theta 0.7 order 4; per particle {:.0} pp + {:.0} pc",
            t / base,
            counts[k].0,
            counts[k].1
        );
    }
}
