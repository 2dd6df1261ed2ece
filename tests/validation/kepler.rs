//! The KDK leapfrog of the step driver on a Kepler orbit (two point masses,
//! eps = 0, one rung, fixed step): bounded energy error without drift,
//! an orbit that closes to the leapfrog's second-order phase error, and
//! time reversibility to round-off.

use benzine_integrate::Simulation;
use benzine_integrate::params::Params;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::{Kind, Particles};

const PERIOD: f64 = 2.0 * std::f64::consts::PI;
/// Exact energy -G m1 m2 / (2 a) for m1 = m2 = 1/2, a = 1.
const ENERGY: f64 = -0.125;

/// Two bodies of mass 1/2 on an e = 0.5, a = 1 orbit (G = M = 1, period
/// 2 pi), at apocentre, centre of mass at rest at the origin.
fn binary() -> Particles {
    let e: f64 = 0.5;
    let r = 1.0 + e;
    let v = ((1.0 - e) / (1.0 + e)).sqrt();
    let mut p = Particles::new();
    p.push(
        Kind::Dark,
        0,
        [0.5 * r, 0.0, 0.0],
        [0.0, 0.5 * v, 0.0],
        0.5,
        0.0,
    );
    p.push(
        Kind::Dark,
        1,
        [-0.5 * r, 0.0, 0.0],
        [0.0, -0.5 * v, 0.0],
        0.5,
        0.0,
    );
    p
}

fn params(steps_per_orbit: u64) -> Params {
    let mut p = Params::default();
    p.run.dt = PERIOD / steps_per_orbit as f64;
    p.run.max_rung = 0;
    p.run.eps_acc_step = false;
    p
}

/// Relative energy errors after every step, the separation vector after
/// each whole orbit, and the largest relative change of the angular
/// momentum.
fn orbit(steps_per_orbit: u64, orbits: u64) -> (Vec<f64>, Vec<[f64; 3]>, f64) {
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params(steps_per_orbit), binary()).unwrap();
    sim.start(&mdl).unwrap();
    let l0 = sim.record(&mdl).unwrap().angular_momentum;
    let mut de = Vec::new();
    let mut dl = 0.0f64;
    let mut sep = vec![separation(sim.particles())];
    for _ in 0..orbits {
        for _ in 0..steps_per_orbit {
            let r = sim.step(&mdl).unwrap();
            de.push((r.total - ENERGY) / ENERGY.abs());
            dl = dl.max(dist(r.angular_momentum, l0) / dist(l0, [0.0; 3]));
        }
        sep.push(separation(sim.particles()));
    }
    (de, sep, dl)
}

fn separation(p: &Particles) -> [f64; 3] {
    let (a, b) = if p.id[0] == 0 { (0, 1) } else { (1, 0) };
    [
        p.pos[a][0] - p.pos[b][0],
        p.pos[a][1] - p.pos[b][1],
        p.pos[a][2] - p.pos[b][2],
    ]
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

#[test]
fn kepler_energy_bounded_and_orbit_closes() {
    let n = 1000;
    let orbits = 100;
    let (de, sep, dl) = orbit(n, orbits);
    let per_orbit = n as usize;
    let max_abs = |s: &[f64]| s.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let first = max_abs(&de[..10 * per_orbit]);
    let last = max_abs(&de[de.len() - 10 * per_orbit..]);
    let closing: Vec<f64> = sep.iter().map(|s| dist(*s, sep[0])).collect();
    eprintln!(
        "kepler dt = P/{n}: max |dE/E| first 10 orbits {first:.4e}, last 10 {last:.4e}; \
         closing error after 1 orbit {:.4e}, after {orbits} {:.4e}; max |dL/L| {dl:.3e}",
        closing[1], closing[orbits as usize]
    );
    // A kick by central pair forces and a drift along p both leave
    // x cross p unchanged, so KDK conserves angular momentum exactly: only
    // round-off remains, a random walk of ~1e-16 per step over 1e5 steps
    // (measured 4e-14).
    assert!(dl < 2e-13, "angular momentum changed by {dl:e}");
    // Symplectic: the energy error oscillates within a band set by the
    // step (a modified Hamiltonian is conserved); it does not grow. The
    // largest error of the last ten orbits must lie within that of the
    // first ten, up to 2 percent for where the pericentre passages fall
    // on the step grid as the orbit precesses.
    assert!(
        last <= 1.02 * first,
        "energy error grows: {first:e} -> {last:e}"
    );
    // The band itself is second order: of order (dt / t_peri)^2 with
    // t_peri = sqrt(r_p^3 / GM) = 0.35 at pericentre r_p = 0.5, i.e. 3e-4;
    // measured 1.05e-4, which must not grow by more than 15 percent.
    assert!(first < 1.2e-4, "energy error band {first:e}");

    // The orbit closes up to the leapfrog's phase error: O(dt^2) per orbit,
    // accumulating linearly (the modified Hamiltonian's orbit has a
    // slightly different period and precesses, both at a constant rate). So
    // the error after 100 orbits is at most 100 times that after one (the
    // chord |2 sin(100 phi / 2)| never exceeds 100 phi), and at least 95
    // times while 100 phi is small (here 100 phi ~ 0.015 rad: sin(x)/x =
    // 0.99996).
    let one = closing[1];
    let hundred = closing[orbits as usize];
    assert!(
        hundred <= 100.0 * one * 1.001,
        "phase error grows faster than linearly"
    );
    assert!(
        hundred >= 95.0 * one,
        "phase error {hundred:e} vs {one:e} per orbit"
    );
}

#[test]
fn kepler_phase_error_is_second_order() {
    // Ten orbits at dt and dt/2: the closing error of a second-order method
    // falls by 4 (the next term, O(dt^4), changes the ratio by ~(dt/P)^2 ~
    // 1e-5 relative, so [3.9, 4.1] is generous).
    let (_, coarse, _) = orbit(500, 10);
    let (_, fine, _) = orbit(1000, 10);
    let ec = dist(coarse[10], coarse[0]);
    let ef = dist(fine[10], fine[0]);
    eprintln!(
        "closing error after 10 orbits: dt = P/500 {ec:.4e}, P/1000 {ef:.4e}, ratio {:.4}",
        ec / ef
    );
    assert!((3.9..4.1).contains(&(ec / ef)), "ratio {}", ec / ef);
}

#[test]
fn kdk_is_time_reversible() {
    // Forward one orbit, flip the velocities, one orbit back: KDK is
    // exactly reversible in exact arithmetic, so only round-off remains:
    // ~1e-16 per operation, grown by the orbit's shear over 2000 steps, a
    // few 1e-13 at most.
    let mdl = ThreadsMdl::single();
    let n = 1000;
    let start = binary();
    let mut fwd = Simulation::new(params(n), start.clone()).unwrap();
    for _ in 0..n {
        fwd.step(&mdl).unwrap();
    }
    let mut back = fwd.particles_dx_dt().unwrap();
    for v in &mut back.vel {
        for x in v.iter_mut() {
            *x = -*x;
        }
    }
    let mut rev = Simulation::new(params(n), back).unwrap();
    for _ in 0..n {
        rev.step(&mdl).unwrap();
    }
    let p = rev.particles();
    let mut worst = 0.0f64;
    for i in 0..2 {
        let j = p.id.iter().position(|&id| id == start.id[i]).unwrap();
        worst = worst.max(dist(p.pos[j], start.pos[i]));
        let v = [-p.vel[j][0], -p.vel[j][1], -p.vel[j][2]];
        worst = worst.max(dist(v, start.vel[i]));
    }
    eprintln!("time reversal: largest position/velocity error {worst:.3e}");
    assert!(worst < 1e-12, "not reversible: {worst:e}");
}
