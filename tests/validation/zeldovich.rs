//! The Zel'dovich pancake (Zel'dovich 1970; Efstathiou et al. 1985, sec.
//! 5): one plane wave in a periodic Einstein–de Sitter box of dark matter,
//! run with the comoving driver at its default opening criterion, against
//! the analytic solution before shell crossing.
//!
//! Along `x`, a particle of Lagrangian coordinate `q` sits at
//!
//! ```text
//! x(q, a) = q + a s(q),   s(q) = -sin(k q) / (k a_cross),
//! dx/dt   = a H(a) s(q),
//! ```
//!
//! with `k = 2 pi / L`, the growing mode `D = a` of EdS and `H = H0
//! a^(-3/2)`. In one dimension this is the exact solution of the full
//! equations until the planes cross at `a = a_cross`, where the density
//! `1 / (1 - (a / a_cross) cos kq)` diverges at `q = 0`. The ICs are
//! written here from these formulas, in benzine's comoving code units
//! (docs/ic.md): unit box `[-1/2, 1/2)`, G = 1, critical density 1 (`H0 =
//! sqrt(8 pi / 3)`), total mass `Omega_m = 1`, velocities `dx/dt`.

use benzine_integrate::cosmology::BOX_UNITS_HUBBLE0;
use benzine_integrate::params::Params;
use benzine_integrate::{Simulation, Start};
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::{Kind, Particles};
use std::f64::consts::PI;

/// The pancake's particles: an `nx * nt * nt` lattice (spacing `1 / nx`
/// along the wave, `1 / nt` across) displaced and moving as the
/// Zel'dovich solution at expansion factor `a` (shell crossing at `a =
/// 1`), with their Lagrangian `q` along `x`.
fn pancake(nx: usize, nt: usize, a: f64, eps: f64) -> (Particles, Vec<f64>) {
    let k = 2.0 * PI;
    let h = BOX_UNITS_HUBBLE0 * a.powf(-1.5);
    let mut p = Particles::new();
    let mut q = Vec::new();
    let m = 1.0 / (nx * nt * nt) as f64;
    for i in 0..nx {
        let qx = (i as f64 + 0.5) / nx as f64 - 0.5;
        let s = -(k * qx).sin() / k;
        for j in 0..nt {
            for l in 0..nt {
                let y = (j as f64 + 0.5) / nt as f64 - 0.5;
                let z = (l as f64 + 0.5) / nt as f64 - 0.5;
                p.push(
                    Kind::Dark,
                    q.len() as u64,
                    [qx + a * s, y, z],
                    [a * h * s, 0.0, 0.0],
                    m,
                    eps,
                );
                q.push(qx);
            }
        }
    }
    (p, q)
}

/// Largest position and velocity errors against the Zel'dovich solution,
/// in units of the wave's amplitudes `a / k` and `a H / k` (all three
/// components; across the wave the solution is at rest on the lattice).
fn pancake_errors(p: &Particles, q: &[f64], a: f64, nt: usize) -> (f64, f64) {
    let k = 2.0 * PI;
    let h = BOX_UNITS_HUBBLE0 * a.powf(-1.5);
    let (mut dx, mut dv) = (0.0f64, 0.0f64);
    for i in 0..p.len() {
        let id = p.id[i] as usize;
        let s = -(k * q[id]).sin() / k;
        let j = (id / nt) % nt;
        let l = id % nt;
        let want = [
            q[id] + a * s,
            (j as f64 + 0.5) / nt as f64 - 0.5,
            (l as f64 + 0.5) / nt as f64 - 0.5,
        ];
        let want_v = [a * h * s, 0.0, 0.0];
        for c in 0..3 {
            let mut d = p.pos[i][c] - want[c];
            d -= d.round();
            dx = dx.max(d.abs());
            dv = dv.max((p.vel[i][c] - want_v[c]).abs());
        }
    }
    (dx / (a / k), dv / (a * h / k))
}

/// A comoving EdS run with the default gravity parameters (those of a
/// comoving run as `benzine ic cosmo` writes it: only `periodic` set).
fn eds_params(a_end: f64, n_steps: u64) -> Params {
    let mut p = Params::default();
    p.cosmology.comoving = true;
    p.cosmology.hubble0 = BOX_UNITS_HUBBLE0;
    p.cosmology.omega_matter = 1.0;
    p.cosmology.omega_lambda = 0.0;
    p.cosmology.redshift_final = Some(1.0 / a_end - 1.0);
    p.gravity.periodic = Some(1.0);
    p.run.n_steps = n_steps;
    p
}

/// Runs the pancake on `nx * nt * nt` particles from `a_start` to
/// `a_end` in `n_steps` base steps, after `edit` of the default
/// parameters; returns the position and velocity errors and the mean
/// interactions per particle at the ends of the steps.
fn run_pancake(
    nx: usize,
    nt: usize,
    a_start: f64,
    a_end: f64,
    n_steps: u64,
    edit: impl Fn(&mut Params),
) -> (f64, f64, f64) {
    let eps = 1.0 / (30.0 * nx as f64);
    let (p, q) = pancake(nx, nt, a_start, eps);
    let mut params = eds_params(a_end, n_steps);
    edit(&mut params);
    let out = ThreadsMdl::run(1, |mdl| {
        let mut sim =
            Simulation::new_at(params.clone(), p.clone(), Start::Expansion(a_start)).unwrap();
        sim.start(mdl).unwrap();
        let mut work = 0.0;
        for _ in 0..n_steps {
            sim.step(mdl).unwrap();
            let s = sim.particles();
            work += s.work.iter().sum::<f64>() / s.len() as f64;
        }
        let a = sim.expansion().unwrap();
        (sim.particles_dx_dt().unwrap(), a, work / n_steps as f64)
    });
    let (end, a, work) = &out[0];
    assert!((a - a_end).abs() < 1e-12, "ended at a = {a}");
    let (dx, dv) = pancake_errors(end, &q, *a, nt);
    eprintln!(
        "Zel'dovich pancake {nx} x {nt}^2, a {a_start} -> {a} (a_cross 1), {n_steps} steps: \
         max position error {dx:.3e}, velocity error {dv:.3e} of the amplitudes; \
         {work:.0} interactions per particle per step"
    );
    (dx, dv, *work)
}

/// The judged test: 8 x 16 x 16 particles (spacing 1/8 along the wave,
/// 1/16 across) from a = 0.1 (z = 9) to a_cross / 2, where the densest
/// plane is compressed twofold, in 16 base steps on one rung (the
/// errors below do not change with more steps: 64 steps of the 16^3
/// lattice gave the same as 16), default opening criterion.
///
/// Measured: positions 2.34e-3 and velocities 4.40e-3 of the wave's
/// amplitudes. Most of it is the lattice's graininess across the wave
/// (the planes are grids of particles, not sheets): with spacing 1/16
/// across 16 planes (16^3) it is 6.4e-3 and 1.74e-2 whatever the
/// criterion or the number of steps, with 1/32 (16 x 32^2,
/// [`zeldovich_pancake_finer`]) 3.1e-3 and 5.5e-3. Theta 0.7 alone (the
/// default before, `rel_tol = 0`) gives 8.5e-3 and 1.37e-2: over the
/// issue's bound; `rel_tol` 0.02 gives 3.5e-3 and 6.3e-3 (16 x 32^2:
/// 4.3e-3 and 7.9e-3). Eight steps give 3.6e-3 and 7.3e-3.
#[test]
fn zeldovich_pancake_follows_the_analytic_solution() {
    let (dx, dv, _) = run_pancake(8, 16, 0.1, 0.5, 16, |p| p.run.max_rung = 0);
    // 1.2 times the measurements; the issue's bound is 1e-2 for both.
    assert!(dx < 2.8e-3, "position error {dx:e} of the amplitude");
    assert!(dv < 5.3e-3, "velocity error {dv:e} of the amplitude");
}

/// The pancake on 16 x 32 x 32 particles (16 s on a loaded machine):
/// measured positions 3.09e-3, velocities 5.54e-3 of the amplitudes.
#[test]
#[ignore = "16,384 particles, 16 s: the CI version is zeldovich_pancake_follows_the_analytic_solution"]
fn zeldovich_pancake_finer() {
    let (dx, dv, _) = run_pancake(16, 32, 0.1, 0.5, 16, |p| p.run.max_rung = 0);
    // 1.2 times the measurements; the issue's bound is 1e-2 for both.
    assert!(dx < 3.7e-3, "position error {dx:e} of the amplitude");
    assert!(dv < 6.7e-3, "velocity error {dv:e} of the amplitude");
}
