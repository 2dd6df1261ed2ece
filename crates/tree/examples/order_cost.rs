//! What accuracy costs: one periodic force calculation at theta 0.7 and
//! orders 4, 5 and 6, at theta 0.5 order 4, and at theta 0.7 order 4 with
//! the relative criterion at 0.01 and 0.002 (its previous accelerations from a
//! theta 0.7 calculation done beforehand, as in a run after its first
//! step), run in turn (alternating, so the machine's load drifts over all
//! alike) and reported as medians and ratios to theta 0.7 order 4:
//! `cargo run --release -p benzine-tree --example order_cost [N] [clustered] [reps]`
//! (default 2*10^5 uniform particles in the unit box, 3 repetitions).

use benzine_mdl::threads::ThreadsMdl;
mod common;

use benzine_tree::ewald::ewald_direct_rows;
use benzine_tree::gravity::{GravityOptions, gravity, gravity_collective_from};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let clustered = args.iter().any(|a| a == "clustered");
    let reps: usize = args.get(3).and_then(|s| s.parse().ok()).unwrap_or(3);
    let p = common::periodic_box(n, clustered);
    let eps = vec![0.0; n];
    let configs = [
        (0.7, 4u8, None),
        (0.7, 5, None),
        (0.7, 6, None),
        (0.5, 4, None),
        (0.7, 4, Some(0.01)),
        (0.7, 4, Some(0.002)),
    ];
    let periodic = GravityOptions {
        periodic: Some(1.0),
        ..GravityOptions::default()
    };
    let prev = gravity(&p.pos, &p.mass, &eps, &periodic).unwrap().acc;
    let mdl = ThreadsMdl::single();
    // The Ewald reference on 200 sampled particles.
    let rows: Vec<usize> = (0..n).step_by((n / 200).max(1)).collect();
    let (acc_ref, _) = ewald_direct_rows(&rows, &p.pos, &p.mass, 1.0);
    let mut rms = vec![0.0; configs.len()];
    let mut times = vec![Vec::new(); configs.len()];
    let mut counts = vec![(0.0, 0.0); configs.len()];
    for _ in 0..reps {
        for (k, &(theta, order, rel_tol)) in configs.iter().enumerate() {
            let opts = GravityOptions {
                theta,
                order,
                rel_tol,
                ..periodic
            };
            let t = Instant::now();
            let r = gravity_collective_from(&mdl, &p.pos, &p.mass, &eps, None, Some(&prev), &opts)
                .unwrap();
            times[k].push(t.elapsed().as_secs_f64());
            let m = r.stats.targets as f64;
            rms[k] = common::rms_error(&r.acc, &rows, &acc_ref);
            counts[k] = (r.stats.pp as f64 / m, r.stats.pc as f64 / m);
        }
    }
    let base = common::median(&mut times[0].clone());
    println!(
        "N = {n}{}, {} threads, {reps} runs each, periodic:",
        if clustered { " clustered" } else { " uniform" },
        rayon::current_num_threads()
    );
    for (k, &(theta, order, rel_tol)) in configs.iter().enumerate() {
        let t = common::median(&mut times[k]);
        println!(
            "  theta {theta} order {order} rel_tol {rel_tol:?}: median {t:.3} s, {:.2} x theta 0.7 order 4; per particle {:.0} pp + {:.0} pc; rms {:.2e} (200 particles)",
            t / base,
            counts[k].0,
            counts[k].1,
            rms[k]
        );
    }
}
