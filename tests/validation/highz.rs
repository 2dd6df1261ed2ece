//! The opening criterion of comoving runs at high redshift (issue 13,
//! item 3): on a 16^3 lattice, where every true force cancels, the tree's
//! spurious forces must stay below 1e-3 of one neighbour's pull `G m /
//! d^2` with the default parameters of a comoving run as `benzine ic
//! cosmo` writes them; and the scan of candidate criteria behind the
//! choice (docs/gravity.md, "High redshift").

use crate::common::{relative_errors, summary};
use benzine_ic::cosmo::CosmologicalIc;
use benzine_integrate::params::Params;
use benzine_integrate::{Simulation, Start};
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::{Kind, Particles};
use benzine_tree::ewald::ewald_direct_rows;
use benzine_tree::gravity::{GravityOptions, gravity_collective_from};
use std::time::Instant;

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

/// The parameters `benzine ic cosmo` writes for a box (its TOML, read
/// back), for the default cosmology from z = 49.
fn ic_cosmo_params() -> Params {
    let ic = CosmologicalIc {
        n_grid: 8,
        ..CosmologicalIc::default()
    };
    let toml = ic.generate().unwrap().params_toml("box.tipsy", "out");
    Params::from_toml_str(&toml, "benzine ic cosmo's TOML")
        .unwrap()
        .0
}

/// An `n`^3 lattice of total mass `m_total` in the unit box `[-1/2,
/// 1/2)^3`, at rest, offset by `offset` spacings from the corner.
fn lattice(n: usize, m_total: f64, offset: f64, eps: f64) -> Particles {
    let mut p = Particles::new();
    let d = 1.0 / n as f64;
    for i in 0..n * n * n {
        let c = |k: usize| (k as f64 + offset) * d - 0.5;
        p.push(
            Kind::Dark,
            i as u64,
            [c(i % n), c((i / n) % n), c(i / (n * n))],
            [0.0; 3],
            m_total / (n * n * n) as f64,
            eps,
        );
    }
    p
}

/// The default comoving run (as `benzine ic cosmo` writes its parameter
/// file, z = 49 to 0) on a 16^3 lattice at rest: the spurious forces of
/// its first force calculation stay below the 1e-3 of one
/// neighbour's pull. With theta 0.7 alone (the default before) they were
/// 0.12 (`periodic_forces.rs`). (The next steps, whose previous
/// accelerations are these tiny residuals, open nearly every cell:
/// docs/gravity.md, "High redshift"; too dear for CI.)
#[test]
fn default_comoving_run_keeps_the_lattice_force_free() {
    let params = ic_cosmo_params();
    assert!(params.cosmology.comoving && params.gravity.periodic == Some(1.0));
    let n = 16;
    let p = lattice(
        n,
        params.cosmology.omega_matter,
        0.5,
        1.0 / (30.0 * n as f64),
    );
    let d = 1.0 / n as f64;
    let pull = p.mass[0] / (d * d);
    let out = ThreadsMdl::run(1, |mdl| {
        let mut sim =
            Simulation::new_at(params.clone(), p.clone(), Start::Expansion(0.02)).unwrap();
        sim.start(mdl).unwrap();
        let q = sim.particles();
        let worst = q.acc.iter().map(|a| norm(*a)).fold(0.0, f64::max) / pull;
        (worst, q.work.iter().sum::<f64>() / q.len() as f64)
    });
    let (worst, work) = out[0];
    eprintln!(
        "default comoving run on the 16^3 lattice: max |a| {worst:.3e} G m / d^2, \
         {work:.0} interactions per particle"
    );
    // Measured 2.332e-4 (the relative criterion at 0.01 on theta 0.7's
    // first pass; 5.6e-4 at 0.02, 8.9e-4 at 0.03, 9.2e-4 at 0.04); bound
    // 1.2 times that, the 1e-3 beside it.
    assert!(
        worst < 2.8e-4,
        "lattice force {worst:e} of a neighbour's pull"
    );
}

/// Candidates for the comoving default, on the 16^3 lattice (largest
/// spurious force / `G m / d^2`) and on the default run's 32^3 2LPT box at
/// z = 49 (100 Mpc/h, Omega_m 0.31) and a Zel'dovich box moved to z = 0
/// (clustered): RMS error against the Ewald sum on 256 particles, and the
/// cost (pp + pc interactions per particle; time relative to theta 0.7).
/// The relative criterion's previous accelerations are those of the same
/// criterion one calculation before, as in a run. Figures:
/// docs/gravity.md, "High redshift".
#[test]
#[ignore = "a measurement (about 2 minutes on a loaded machine); its figures are in docs/gravity.md"]
fn opening_criteria_at_high_redshift() {
    let ic = |z: f64, lpt: u8| {
        let b = CosmologicalIc {
            z_start: z,
            lpt,
            ..CosmologicalIc::default()
        }
        .generate()
        .unwrap()
        .to_code_units();
        (b.pos, b.mass)
    };
    let lat = lattice(16, 1.0, 0.5, 0.0);
    let boxes = [
        ("lattice 16^3", lat.pos, lat.mass),
        {
            let (p, m) = ic(49.0, 2);
            ("2LPT z = 49", p, m)
        },
        {
            let (p, m) = ic(0.0, 1);
            ("Zel'dovich z = 0", p, m)
        },
    ];
    let candidates: [(f64, u8, Option<f64>); 9] = [
        (0.7, 4, None),
        (0.5, 4, None),
        (0.4, 4, None),
        (0.3, 4, None),
        (0.4, 6, None),
        (0.7, 4, Some(0.02)),
        (0.7, 4, Some(0.01)),
        (0.7, 4, Some(0.005)),
        (1.0, 4, Some(0.005)),
    ];
    let mdl = ThreadsMdl::single();
    // (box, candidate, error: max |a| / pull on the lattice, RMS
    // relative error otherwise; interactions per particle)
    let mut found = Vec::new();
    for (bi, (name, pos, mass)) in boxes.iter().enumerate() {
        let n = pos.len();
        let d = 1.0 / (n as f64).cbrt();
        let pull = mass[0] / (d * d);
        let rows: Vec<usize> = (0..n).step_by(n / 256).collect();
        let exact = if n == 4096 {
            vec![[0.0; 3]; rows.len()]
        } else {
            ewald_direct_rows(&rows, pos, mass, 1.0).0
        };
        let eps = vec![0.0; n];
        let mut t_ref = None;
        for (ci, &(theta, order, rel_tol)) in candidates.iter().enumerate() {
            let opts = GravityOptions {
                theta,
                order,
                periodic: Some(1.0),
                rel_tol,
                ..GravityOptions::default()
            };
            // A run's previous accelerations: the same criterion's
            // (its own first pass at theta first).
            let first = gravity_collective_from(&mdl, pos, mass, &eps, None, None, &opts).unwrap();
            let t0 = Instant::now();
            let r = gravity_collective_from(&mdl, pos, mass, &eps, None, Some(&first.acc), &opts)
                .unwrap();
            let t = t0.elapsed().as_secs_f64();
            let t_ref = *t_ref.get_or_insert(t);
            let got: Vec<[f64; 3]> = rows.iter().map(|&i| r.acc[i]).collect();
            let per = |x: u64| x as f64 / r.stats.targets as f64;
            let worst = r.acc.iter().map(|a| norm(*a)).fold(0.0, f64::max) / pull;
            let cost = per(r.stats.pp) + per(r.stats.pc);
            let err = if n == 4096 {
                found.push((bi, ci, worst, cost));
                format!("max |a| {worst:.2e} G m/d^2")
            } else {
                let rel = summary(&relative_errors(&got, &exact));
                found.push((bi, ci, rel.0, cost));
                let dmax = got
                    .iter()
                    .zip(&exact)
                    .map(|(a, b)| norm([a[0] - b[0], a[1] - b[1], a[2] - b[2]]))
                    .fold(0.0, f64::max)
                    / pull;
                format!(
                    "RMS {:.2e}, max {:.2e}; max |da| {dmax:.2e} G m/d^2",
                    rel.0, rel.2
                )
            };
            eprintln!(
                "{name}: theta {theta} order {order} rel_tol {rel_tol:?}: {err}; {:.0} pp + {:.0} pc; time {:.2}",
                per(r.stats.pp),
                per(r.stats.pc),
                t / t_ref
            );
        }
    }
    // The claims of docs/gravity.md behind the default (candidate 6,
    // rel_tol 0.01; 0 theta 0.7, 3 theta 0.3, 4 theta 0.4 at order 6):
    // theta 0.7 alone fails the lattice's 1e-3 and the relative criterion
    // meets it (after its own second pass), and on both boxes of real
    // particles it costs fewer interactions than either theta-only
    // candidate that meets the lattice bound, for a smaller error than
    // theta 0.7's.
    let at = |b: usize, c: usize| found.iter().find(|f| f.0 == b && f.1 == c).unwrap();
    assert!(at(0, 0).2 > 1e-3 && at(0, 6).2 < 1e-3);
    for b in [1, 2] {
        assert!(at(b, 6).3 < at(b, 3).3.min(at(b, 4).3), "box {b}");
        assert!(at(b, 6).2 < at(b, 0).2, "box {b}");
    }
}
