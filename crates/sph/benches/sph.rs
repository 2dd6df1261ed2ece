//! Criterion benches of one SPH force calculation's loops on a uniform
//! random periodic box of gas at N = 10^5 and 10^6, n_smooth 64: the
//! neighbour search (smoothing lengths and symmetric pair lists, guessed
//! from the previous calculation's h, as in a run) and the whole
//! calculation (search, density and velocity gradients, pressure forces
//! and viscosity, Courant steps).
//! The tree build is outside the timed part (gravity's, shared in a run).
//!
//! `cargo bench -p benzine-sph --bench sph -- --quick`

use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::uniform_cube;
use benzine_sph::{Expansion, GasInput, SphOptions, sph_forces};
use benzine_tree::global::{FrameOrigin, GlobalTree, TreeOptions};
use benzine_tree::pairs::{PairLists, PairOptions};
use criterion::{Criterion, criterion_group, criterion_main};
use std::hint::black_box;

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("sph");
    group.sample_size(10);
    let mdl = ThreadsMdl::single();
    for (name, n) in [("uniform_1e5", 100_000), ("uniform_1e6", 1_000_000)] {
        let p = uniform_cube(n, 1.0, 0.0, 1.0, 0.0, 7);
        let vel: Vec<[f64; 3]> = (0..n)
            .map(|i| [((i * 7919) % 101) as f64 * 1e-3, 0.0, 0.0])
            .collect();
        let u = vec![1.0; n];
        let is_gas = vec![true; n];
        let opts = SphOptions::default();
        let tree_opts = TreeOptions {
            periodic: Some([1.0; 3]),
            origin: FrameOrigin::At([0.0; 3]),
            moments: false,
            ..TreeOptions::default()
        };
        let tree = GlobalTree::build(&mdl, &p.pos, &p.mass, &p.eps, &tree_opts).unwrap();
        let mut input = GasInput {
            pos: &p.pos,
            mass: &p.mass,
            eps: &p.eps,
            is_gas: &is_gas,
            vel: &vel,
            u: &u,
            dt: None,
            h_old: None,
            rho_old: None,
            metals: None,
        };
        let first = sph_forces(&mdl, &tree, &input, &is_gas, &opts, &Expansion::PHYSICAL).unwrap();
        let h_old = first.h.clone();
        input.h_old = Some(&h_old);
        let zeros = vec![0.0; n];
        let popts = PairOptions {
            n_smooth: opts.n_smooth,
            ..PairOptions::default()
        };
        group.bench_function(format!("neighbours/{name}"), |b| {
            b.iter(|| {
                black_box(
                    PairLists::build(
                        &mdl, &tree, &p.mass, &is_gas, &is_gas, &h_old, &zeros, &popts,
                    )
                    .unwrap(),
                )
            })
        });
        group.bench_function(format!("forces/{name}"), |b| {
            b.iter(|| {
                black_box(
                    sph_forces(&mdl, &tree, &input, &is_gas, &opts, &Expansion::PHYSICAL).unwrap(),
                )
            })
        });
    }
    group.finish();
}

criterion_group!(benches, bench);
criterion_main!(benches);
