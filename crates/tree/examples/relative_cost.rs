//! What the relative opening criterion buys: a Plummer sphere's forces at
//! theta 0.7 and 0.5 (theta alone) and with GADGET's relative criterion
//! (`rel_tol` 0.001 and 0.0005 at theta 1.0, previous accelerations from a
//! theta 0.7 calculation, as on any step after a run's first), run in turn
//! and reported as median times, ratios to theta 0.7, interactions and
//! RMS errors against direct summation on a sample:
//! `cargo run --release -p benzine-tree --example relative_cost [N] [reps]`
//! (default 2*10^5 particles, 3 repetitions).

use benzine_mdl::threads::ThreadsMdl;
mod common;

use benzine_particles::plummer::plummer;
use benzine_tree::direct::direct_gravity_rows;
use benzine_tree::gravity::{GravityOptions, gravity, gravity_collective_from};
use std::time::Instant;

fn main() {
    let args: Vec<String> = std::env::args().collect();
    let n: usize = args.get(1).and_then(|s| s.parse().ok()).unwrap_or(200_000);
    let reps: usize = args.get(2).and_then(|s| s.parse().ok()).unwrap_or(3);
    let p = plummer(n, 1.0, 1.0, 0.001, 3);
    let rows: Vec<usize> = (0..n).step_by((n / 2000).max(1)).collect();
    let (acc_d, _) = direct_gravity_rows(&rows, &p.pos, &p.mass, &p.eps, 1.0);
    let prev = gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default())
        .unwrap()
        .acc;
    let configs: [(f64, Option<f64>); 4] = [
        (0.7, None),
        (0.5, None),
        (1.0, Some(0.001)),
        (1.0, Some(0.0005)),
    ];
    let mut times = vec![Vec::new(); configs.len()];
    let mut info = vec![(0.0, 0.0, 0.0); configs.len()];
    let mdl = ThreadsMdl::single();
    for _ in 0..reps {
        for (k, &(theta, rel_tol)) in configs.iter().enumerate() {
            let opts = GravityOptions {
                theta,
                rel_tol,
                ..GravityOptions::default()
            };
            let t = Instant::now();
            let r =
                gravity_collective_from(&mdl, &p.pos, &p.mass, &p.eps, None, Some(&prev), &opts)
                    .unwrap();
            times[k].push(t.elapsed().as_secs_f64());
            let m = r.stats.targets as f64;
            info[k] = (
                r.stats.pp as f64 / m,
                r.stats.pc as f64 / m,
                common::rms_error(&r.acc, &rows, &acc_d),
            );
        }
    }
    let base = common::median(&mut times[0].clone());
    println!(
        "Plummer N = {n}, eps 0.001, {} threads, {reps} runs each:",
        rayon::current_num_threads()
    );
    for (k, &(theta, rel_tol)) in configs.iter().enumerate() {
        let t = common::median(&mut times[k]);
        println!(
            "  theta {theta} rel_tol {rel_tol:?}: median {t:.3} s, {:.2} x theta 0.7; {:.0} pp + {:.0} pc per particle; rms {:.2e}",
            t / base,
            info[k].0,
            info[k].1,
            info[k].2
        );
    }
}
