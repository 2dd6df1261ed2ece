//! Criterion benches of tree build and the gravity walk (Plummer and
//! uniform, N = 10^5 and 10^6), the 65,536-particle Plummer step,
//! a periodic force calculation at N = 10^6 beside its Ewald part alone
//! (the periodic group), and what accuracy costs on a uniform periodic
//! box: theta 0.7 at orders 4 and 6 against theta 0.5 at order 4 (the
//! orders group; the example `order_cost` runs the same in alternation).
//!
//! `cargo bench -p benzine-tree --bench gravity -- --quick`
//! (`-- periodic` or `-- orders` for one group only).

// The particle sets the timing examples use.
#[path = "../examples/common/mod.rs"]
mod common;

use benzine_particles::Particles;
use benzine_particles::plummer::{plummer, uniform_cube};
use benzine_tree::ewald::{Ewald, EwaldParams};
use benzine_tree::gravity::{GravityOptions, gravity};
use benzine_tree::kdtree::Tree;
use criterion::{Criterion, criterion_group, criterion_main};
use rayon::prelude::*;
use std::hint::black_box;

fn cases() -> Vec<(&'static str, Particles)> {
    vec![
        (
            "plummer_65536_eps0.005",
            plummer(65_536, 1.0, 1.0, 0.005, 1),
        ),
        ("plummer_1e5", plummer(100_000, 1.0, 1.0, 0.01, 1)),
        (
            "uniform_1e5",
            uniform_cube(100_000, 1.0, 0.0, 1.0, 0.001, 1),
        ),
        ("plummer_1e6", plummer(1_000_000, 1.0, 1.0, 0.01, 1)),
        (
            "uniform_1e6",
            uniform_cube(1_000_000, 1.0, 0.0, 1.0, 0.0005, 1),
        ),
    ]
}

fn bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("gravity");
    group.sample_size(10);
    for (name, p) in cases() {
        group.bench_function(format!("build/{name}"), |b| {
            b.iter(|| black_box(Tree::build(&p.pos, &p.mass, &p.eps, 8)))
        });
        group.bench_function(format!("build+walk/{name}"), |b| {
            b.iter(|| {
                black_box(gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default()).unwrap())
            })
        });
    }
    group.finish();
}

/// A periodic force calculation on 10^6 particles in the unit box (uniform,
/// and a third of them in a Plummer clump), and the Ewald part of it alone:
/// the box moments, the cube-pair step and one correction per particle,
/// the work gravity does for the correction. The ratio of the two is the
/// Ewald share of the periodic calculation.
fn bench_periodic(c: &mut Criterion) {
    let mut group = c.benchmark_group("periodic");
    group.sample_size(10);
    let n = 1_000_000;
    let uniform = common::periodic_box(n, false);
    let clustered = common::periodic_box(n, true);
    let opts = GravityOptions {
        periodic: Some(1.0),
        ..GravityOptions::default()
    };
    for (name, p) in [("uniform_1e6", &uniform), ("clustered_1e6", &clustered)] {
        let eps = vec![0.0; p.len()];
        group.bench_function(format!("force/{name}"), |b| {
            b.iter(|| black_box(gravity(&p.pos, &p.mass, &eps, &opts).unwrap()))
        });
        group.bench_function(format!("ewald_part/{name}"), |b| {
            b.iter(|| {
                let ew = Ewald::new(&EwaldParams::new(1.0), &p.pos, &p.mass).unwrap();
                let acc: Vec<[f64; 3]> = p.pos.par_iter().map(|&x| ew.correction(x).1).collect();
                black_box(acc)
            })
        });
    }
    group.finish();
}

/// 2 x 10^5 uniform particles in a periodic unit box at theta 0.7, orders
/// 4 and 6, and theta 0.5, order 4: the two ways to the same accuracy
/// (RMS 1.5e-3 on the uniform test box, against 7.2e-3 at theta 0.7,
/// order 4; docs/gravity.md).
fn bench_orders(c: &mut Criterion) {
    let mut group = c.benchmark_group("orders");
    group.sample_size(10);
    let p = common::periodic_box(200_000, false);
    let eps = vec![0.0; p.len()];
    for (theta, order) in [(0.7, 4), (0.7, 6), (0.5, 4)] {
        let opts = GravityOptions {
            theta,
            order,
            periodic: Some(1.0),
            ..GravityOptions::default()
        };
        group.bench_function(format!("uniform_2e5/theta{theta}_order{order}"), |b| {
            b.iter(|| black_box(gravity(&p.pos, &p.mass, &eps, &opts).unwrap()))
        });
    }
    group.finish();
}

criterion_group!(benches, bench, bench_periodic, bench_orders);
criterion_main!(benches);
