//! Times one SPH force calculation on GASOLINE's Sod tube (25,764 gas
//! particles, periodic 30 x 2 x 2, n_smooth 64), pass by pass:
//! `cargo run --release -p benzine-sph --example sod_step [repeats]`.
//! Each line ends with a checksum of the bits of every particle's `h`,
//! density, acceleration, `du/dt`, time step and pair count, so two builds
//! can be compared for identical results.

use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_mdl::threads::ThreadsMdl;
use benzine_sph::{Expansion, GasInput, SphOptions, sph_forces};
use benzine_tree::global::{FrameOrigin, GlobalTree, TreeOptions};

fn main() {
    let repeats: usize = std::env::args().nth(1).map_or(5, |s| s.parse().unwrap());
    let path = concat!(
        env!("CARGO_MANIFEST_DIR"),
        "/../../../shared/reference/flatiron-tests/sod_shocktube/shocktube.std"
    );
    let p = read_tipsy(path, &TipsyReadOptions::default())
        .expect("the Sod tube in ../shared/reference")
        .particles;
    let n = p.len();
    let l = [30.0, 2.0, 2.0];
    let mdl = ThreadsMdl::single();
    let g = p.gas.as_ref().unwrap();
    let is_gas = vec![true; n];
    let opts = SphOptions {
        n_smooth: 64,
        gamma: 1.4,
        alpha: 2.0,
        ..SphOptions::default()
    };
    let mut h_old: Option<Vec<f64>> = None;
    for _ in 0..repeats {
        let t0 = std::time::Instant::now();
        let tree_opts = TreeOptions {
            periodic: Some(l),
            origin: FrameOrigin::At([-15.0, -1.0, -1.0]),
            moments: false,
            ..TreeOptions::default()
        };
        let tree = GlobalTree::build(&mdl, &p.pos, &p.mass, &p.eps, &tree_opts).unwrap();
        let t_tree = t0.elapsed().as_secs_f64();
        let input = GasInput {
            pos: &p.pos,
            mass: &p.mass,
            eps: &p.eps,
            is_gas: &is_gas,
            vel: &p.vel,
            u: &g.u,
            dt: None,
            h_old: h_old.as_deref(),
            rho_old: None,
            metals: None,
        };
        let r = sph_forces(&mdl, &tree, &input, &is_gas, &opts, &Expansion::PHYSICAL).unwrap();
        let t = r.timings;
        h_old = Some(r.h.clone());
        let pairs: u64 = r.pairs.iter().map(|&x| u64::from(x)).sum();
        println!(
            "tree {t_tree:.3} s, neighbours {:.3} s, density {:.3} s, forces {:.3} s, total {:.3} s; pairs per particle {:.1}",
            t.neighbours,
            t.density,
            t.forces,
            t0.elapsed().as_secs_f64(),
            pairs as f64 / n as f64 / 2.0
        );
        println!("  checksum {:016x}", checksum(&r));
        println!("  {:?}", r.neighbour_stats);
    }
}

/// FNV-1a over the bits of the results (not cryptographic: it only has to
/// change when any bit does).
fn checksum(r: &benzine_sph::SphResult) -> u64 {
    let mut hash: u64 = 0xcbf2_9ce4_8422_2325;
    let mut eat = |x: u64| {
        for b in x.to_le_bytes() {
            hash = (hash ^ u64::from(b)).wrapping_mul(0x0100_0000_01b3);
        }
    };
    for i in 0..r.h.len() {
        for x in [
            r.h[i],
            r.rho[i],
            r.du_dt[i],
            r.dt[i],
            r.div_v[i],
            r.mu_max[i],
        ] {
            eat(x.to_bits());
        }
        for x in r.acc[i] {
            eat(x.to_bits());
        }
        eat(u64::from(r.pairs[i]));
    }
    hash
}
