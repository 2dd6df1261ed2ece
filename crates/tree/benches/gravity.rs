//! Criterion benches of tree build and the gravity walk (Plummer and
//! uniform, N = 10^5 and 10^6), and the 65,536-particle Plummer step.
//!
//! `cargo bench -p benzine-tree --bench gravity -- --quick`

use benzine_particles::Particles;
use benzine_particles::plummer::{plummer, uniform_cube};
use benzine_tree::gravity::{GravityOptions, gravity};
use benzine_tree::kdtree::Tree;
use criterion::{Criterion, criterion_group, criterion_main};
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

criterion_group!(benches, bench);
criterion_main!(benches);
