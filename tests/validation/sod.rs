//! GASOLINE's 3-D Sod shock tube (`flatiron-tests/sod_shocktube`) and the
//! error metric of issue 17: mean absolute errors of density, x-velocity
//! and pressure against the exact Riemann solution ([`crate::riemann`]).
//!
//! # The problem, as read from the files
//!
//! `shocktube.std` holds 25,764 equal-mass gas particles in the periodic
//! box 30 x 2 x 2 (`dxPeriod` etc. of `shocktube.param`), positions in
//! [-15, 15) x [-1, 1) x [-1, 1). The dense gas (rho 1, T 2.5) fills
//! -15 < x < 0 and the thin gas (rho 0.25, T 1.795) 0 < x < 15, so the
//! periodic tube has two interfaces: at x = 0 with the dense gas on the
//! left (the Sod problem proper, shock moving to +x) and at x = +-15 with
//! the dense gas on the right (its mirror image, shock moving to -x). The
//! IC's temperature and density are smoothed across each interface over
//! about half a length unit.
//!
//! Temperatures convert to u with GASOLINE's `dTuFac`:
//! `u = T dGasConst / ((gamma - 1) mu)` = T with `dGasConst = 0.4`,
//! `gamma = 1.4`, `mu = 1`; then `P = (gamma - 1) rho u`, so the left state
//! is P = 0.4 * 1 * 2.5 = 1 and the right P = 0.4 * 0.25 * 1.795 = 0.1795.
//!
//! Times: the Tipsy header holds -16 in the IC and -12 after 400 steps of
//! `dDelta = 0.01`: the elapsed time, 4, is what the exact solution needs.
//!
//! # The metric
//!
//! [`sod_errors`]: over the gas particles with -8 < x < 8 (x measured from
//! the x = 0 interface, which is the box coordinate itself), the plain
//! particle average (every particle weighs the same; they have equal
//! masses) of |rho - rho_exact(x/t)|, |v_x - u_exact(x/t)| and
//! |P - P_exact(x/t)|, absolute, not relative. At t = 4 the window holds
//! every wave of the x = 0 interface (rarefaction head at -4.73, shock at
//! +5.94) and none of the mirror interface's (its rarefaction reaches
//! -10.27, its shock 9.06), which `window_isolates_the_x0_interface`
//! checks.
//!
//! GASOLINE's `shocktube.000400` of the reference folder gives
//! (0.0150, 0.0289, 0.0192) with this metric. Issue 17 quotes
//! (0.0150, 0.0259, 0.0189) for "GASOLINE rebuilt and rerun": the density
//! figure is reproduced to the digit, the velocity and pressure are not,
//! and no other reading of the definition tried reproduces all three:
//!
//! | reading | rho | v | P |
//! | --- | --- | --- | --- |
//! | per particle, -8 < x < 8 (this metric) | 0.0150 | 0.0289 | 0.0192 |
//! | volume-weighted (m / rho) | 0.0153 | 0.0330 | 0.0186 |
//! | the mirror interface at x = 15 | 0.0146 | 0.0294 | 0.0189 |
//! | x from the measured interface -0.148 | 0.0156 | 0.0290 | 0.0191 |
//! | particles that started in -8 < x < 8 | 0.0150 | 0.0289 | 0.0192 |
//! | bins of the local spacing (m/rho)^(1/3), as `shocktube.py` of flatiron-tests plots them | 0.0133 | 0.0206 | 0.0148 |
//! | t = 3.99 or 4.01 instead of 4 | 0.0151, 0.0150 | 0.0289, 0.0288 | 0.0192, 0.0190 |
//!
//! (the first five are printed by `gasoline_shocktube_000400_errors`; the
//! last two were measured while writing this module). No shift of the
//! origin between -0.2 and 0.2 brings v below 0.0283 (its least,
//! 0.02839, is at x0 = -0.07, scanned in steps of 0.005).
//!
//! By the issue's own words its figures are those of GASOLINE "rebuilt and
//! rerun on this kind of machine", whose output overwrites
//! `shocktube.000400` in the copy it runs in (`bOverwrite = 1`) and is not
//! in the reference folder. The stored file is a different run: against
//! the figures, the same density error, a velocity error 12
//! percent larger and a pressure error 1.5 percent larger. A benzine run held to "no larger than GASOLINE's" should
//! be held to the stored file's figures, which the test suite can
//! recompute, or to the where they are smaller.

use benzine_io::tipsy::{TemperatureUnits, TipsyReadOptions, read_tipsy};
use benzine_particles::{Kind, Particles};

use crate::riemann::{Primitive, Riemann, Wave};

/// Adiabatic index of the tube (`dConstGamma`).
pub const SOD_GAMMA: f64 = 1.4;
/// The dense state (x < 0 at t = 0): rho 1, at rest, P 1.
pub const SOD_LEFT: Primitive = Primitive::new(1.0, 0.0, 1.0);
/// The thin state (x > 0 at t = 0): rho 0.25, at rest, P 0.1795.
pub const SOD_RIGHT: Primitive = Primitive::new(0.25, 0.0, 0.1795);
/// The x range of the metric (issue 17): -8 < x < 8, open.
pub const SOD_WINDOW: (f64, f64) = (-8.0, 8.0);
/// Length of the periodic box along x (`dxPeriod`).
pub const SOD_BOX_X: f64 = 30.0;

/// GASOLINE's temperature units of the tube: `dGasConst = 0.4`,
/// `dMeanMolWeight = 1`, `dConstGamma = 1.4`, so u = T.
pub fn sod_temperature_units() -> TemperatureUnits {
    TemperatureUnits {
        gas_const: 0.4,
        mean_molecular_weight: 1.0,
        gamma: SOD_GAMMA,
    }
}

/// The exact solution of the x = 0 interface.
pub fn sod_exact() -> Riemann {
    Riemann::solve(SOD_LEFT, SOD_RIGHT, SOD_GAMMA)
}

/// Mean absolute errors of a Sod tube snapshot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SodErrors {
    /// Mean |rho - rho_exact| (code density).
    pub rho: f64,
    /// Mean |v_x - u_exact| (code velocity).
    pub v: f64,
    /// Mean |P - P_exact| (code pressure).
    pub p: f64,
    /// Particles in the window.
    pub n: usize,
}

/// The metric of issue 17 on plain arrays: positions `x` (box coordinate,
/// the interface at 0), densities, x-velocities and pressures of the gas
/// particles, at elapsed time `t` (> 0); only particles with
/// `SOD_WINDOW.0 < x < SOD_WINDOW.1` count, each with equal weight.
///
/// # Panics
/// If the arrays differ in length, `t <= 0`, or no particle is in the
/// window.
pub fn sod_errors_of_fields(x: &[f64], rho: &[f64], vx: &[f64], p: &[f64], t: f64) -> SodErrors {
    assert!(rho.len() == x.len() && vx.len() == x.len() && p.len() == x.len());
    assert!(t > 0.0, "t = {t}");
    let exact = sod_exact();
    let (mut e, mut n) = ([0.0f64; 3], 0usize);
    for i in 0..x.len() {
        if !(x[i] > SOD_WINDOW.0 && x[i] < SOD_WINDOW.1) {
            continue;
        }
        let q = exact.sample(x[i] / t);
        e[0] += (rho[i] - q.rho).abs();
        e[1] += (vx[i] - q.u).abs();
        e[2] += (p[i] - q.p).abs();
        n += 1;
    }
    assert!(n > 0, "no particle in the window {SOD_WINDOW:?}");
    let n_f = n as f64;
    SodErrors {
        rho: e[0] / n_f,
        v: e[1] / n_f,
        p: e[2] / n_f,
        n,
    }
}

/// The metric of issue 17 on a snapshot: the gas particles of
/// `particles` (positions in GASOLINE's box [-15, 15) along x, density in
/// `gas.rho`, specific internal energy in `gas.u`) at elapsed time `t`,
/// with `P = (gamma - 1) rho u`. Returns `(rho_err, v_err, p_err)`.
///
/// Positions outside [-15, 15) are wrapped into it first (period 30), so a
/// snapshot written without wrapping is judged the same.
pub fn sod_errors(particles: &Particles, t: f64) -> (f64, f64, f64) {
    let e = sod_errors_detailed(particles, t);
    (e.rho, e.v, e.p)
}

/// [`sod_errors`] with the particle count.
pub fn sod_errors_detailed(particles: &Particles, t: f64) -> SodErrors {
    let g = particles.gas.as_ref().expect("the snapshot has gas");
    let (mut x, mut rho, mut vx, mut p) = (vec![], vec![], vec![], vec![]);
    for i in 0..particles.len() {
        if particles.kind[i] != Kind::Gas {
            continue;
        }
        x.push(wrap(particles.pos[i][0]));
        rho.push(g.rho[i]);
        vx.push(particles.vel[i][0]);
        p.push((SOD_GAMMA - 1.0) * g.rho[i] * g.u[i]);
    }
    sod_errors_of_fields(&x, &rho, &vx, &p, t)
}

/// `x` wrapped into [-15, 15).
fn wrap(x: f64) -> f64 {
    let h = 0.5 * SOD_BOX_X;
    (x + h).rem_euclid(SOD_BOX_X) - h
}

/// Read a Tipsy snapshot of the tube with GASOLINE's temperature units.
pub fn read_sod(path: &std::path::Path) -> (f64, Particles) {
    let opts = TipsyReadOptions {
        temperature: sod_temperature_units(),
        ..TipsyReadOptions::default()
    };
    let s = read_tipsy(path, &opts).unwrap();
    (s.time, s.particles)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::reference;

    /// Where the bin means of `f` (bins of width `bin` over `[a, b)`)
    /// cross halfway between the first and the last bin's, linearly
    /// interpolated between bin centres.
    fn midpoint_crossing(x: &[f64], f: &[f64], a: f64, b: f64, bin: f64) -> f64 {
        let nb = ((b - a) / bin).round() as usize;
        let mut sum = vec![(0.0, 0usize); nb];
        for (x, f) in x.iter().zip(f) {
            if *x >= a && *x < b {
                let k = (((x - a) / bin) as usize).min(nb - 1);
                sum[k].0 += f;
                sum[k].1 += 1;
            }
        }
        let mean: Vec<f64> = sum.iter().map(|(s, n)| s / *n as f64).collect();
        let level = 0.5 * (mean[0] + mean[nb - 1]);
        for k in 0..nb - 1 {
            let (f0, f1) = (mean[k] - level, mean[k + 1] - level);
            if f0 * f1 <= 0.0 {
                return a + bin * (k as f64 + 0.5 + f0 / (f0 - f1));
            }
        }
        panic!("no crossing in [{a}, {b})");
    }

    #[test]
    fn initial_conditions_geometry() {
        let Some(path) = reference("flatiron-tests/sod_shocktube/shocktube.std") else {
            return;
        };
        let (t0, p) = read_sod(&path);
        let g = p.gas.as_ref().unwrap();
        assert_eq!(p.len(), 25_764);
        // The box: every particle within [-15, 15) x [-1, 1)^2.
        for q in &p.pos {
            assert!(q[0] >= -15.0 && q[0] < 15.0 && q[1].abs() <= 1.0 && q[2].abs() <= 1.0);
        }
        // The states away from the interfaces: beyond 1.5 of either (the
        // IC's T is exactly uniform from 0.8 away, measured in bins of 0.1).
        for i in 0..p.len() {
            let x = p.pos[i][0];
            let u = g.u[i];
            if x < -1.5 && x > -13.5 {
                // T = 2.5 stored in f32: u = 2.5 to 1e-7.
                assert!((u - 2.5).abs() < 1e-6, "particle {i} x {x} u {u}");
            } else if x > 1.5 && x < 13.5 {
                assert!((u - 1.795).abs() < 1e-6, "particle {i} x {x} u {u}");
            }
        }
        // Pressures of the two states: P = 0.4 rho u with rho the glass's
        // (within 1 percent of 1 and 0.25: the IC bins above show <= 0.7%).
        let mean = |a: f64, b: f64| {
            let s: Vec<f64> = (0..p.len())
                .filter(|&i| p.pos[i][0] > a && p.pos[i][0] < b)
                .map(|i| 0.4 * g.rho[i] * g.u[i])
                .collect();
            s.iter().sum::<f64>() / s.len() as f64
        };
        assert!((mean(-12.0, -3.0) - 1.0).abs() < 0.01);
        assert!((mean(3.0, 12.0) - 0.1795).abs() < 0.01 * 0.1795);
        // Both interfaces, located where the pressure (the Riemann
        // problem's defining jump) crosses halfway between the two states
        // in bins of 0.1: x = 0 with the dense gas to the left, x = +-15
        // with the dense gas to the right (the box wraps). Measured -0.148
        // and 15.153: the IC's smoothing is centred a little inside the
        // dense gas at both; within 0.25 (the thin side's interparticle
        // spacing (m / rho)^(1/3) = 0.226, rounded up) of 0 and 15.
        let x: Vec<f64> = p.pos.iter().map(|q| q[0]).collect();
        let pr: Vec<f64> = (0..p.len()).map(|i| 0.4 * g.rho[i] * g.u[i]).collect();
        let x0 = midpoint_crossing(&x, &pr, -1.5, 1.5, 0.1);
        let shifted: Vec<f64> = x.iter().map(|&v| wrap(v - 15.0) + 15.0).collect();
        let x15 = midpoint_crossing(&shifted, &pr, 13.5, 16.5, 0.1);
        eprintln!("Sod IC: interfaces at x = {x0:.4} (dense left) and {x15:.4} (dense right)");
        assert!(x0.abs() < 0.25, "{x0}");
        assert!((x15 - 15.0).abs() < 0.25, "{x15}");
        // Which side is which: dense (P = 1) just left of x0, thin right,
        // and the reverse at x15.
        let side = |a: f64, b: f64, c: &[f64]| {
            let v: Vec<f64> = (0..p.len())
                .filter(|&i| c[i] > a && c[i] < b)
                .map(|i| pr[i])
                .collect();
            v.iter().sum::<f64>() / v.len() as f64
        };
        assert!(side(x0 - 1.5, x0 - 0.7, &x) > 0.99 && side(x0 + 0.7, x0 + 1.5, &x) < 0.185);
        assert!(side(x15 - 1.5, x15 - 0.7, &shifted) < 0.185);
        assert!(side(x15 + 0.7, x15 + 1.5, &shifted) > 0.98);
        // The header time: -16 (GASOLINE's clock), 400 steps of 0.01 later -12.
        assert!((t0 + 16.0).abs() < 1e-9, "{t0}");
    }

    #[test]
    fn window_isolates_the_x0_interface() {
        let s = sod_exact();
        let t = 4.0;
        let Wave::Rarefaction { head, .. } = s.left_wave() else {
            panic!()
        };
        let Wave::Shock { speed } = s.right_wave() else {
            panic!()
        };
        // Every wave of x = 0 inside the window...
        assert!(head * t > SOD_WINDOW.0 && speed * t < SOD_WINDOW.1);
        // ...and the mirror interface's waves (the same speeds, reversed,
        // from x = +-15) outside it, with half a length unit (two smoothing
        // lengths of the dense side) to spare.
        assert!(
            -15.0 - head * t < SOD_WINDOW.0 - 0.5,
            "{}",
            -15.0 - head * t
        );
        assert!(
            15.0 - speed * t > SOD_WINDOW.1 + 0.5,
            "{}",
            15.0 - speed * t
        );
    }

    #[test]
    fn metric_is_zero_on_the_exact_solution_and_sees_errors() {
        // Particles sampled from the exact solution score zero; a 1 percent
        // density error everywhere scores 1 percent of the mean density.
        let s = sod_exact();
        let t = 4.0;
        let x: Vec<f64> = (0..4000)
            .map(|i| -9.0 + 18.0 * (i as f64 + 0.5) / 4000.0)
            .collect();
        let q: Vec<Primitive> = x.iter().map(|&v| s.sample(v / t)).collect();
        let rho: Vec<f64> = q.iter().map(|q| q.rho).collect();
        let vx: Vec<f64> = q.iter().map(|q| q.u).collect();
        let p: Vec<f64> = q.iter().map(|q| q.p).collect();
        let e = sod_errors_of_fields(&x, &rho, &vx, &p, t);
        assert_eq!((e.rho, e.v, e.p), (0.0, 0.0, 0.0));
        assert_eq!(e.n, x.iter().filter(|v| v.abs() < 8.0).count());
        let rho2: Vec<f64> = rho.iter().map(|r| 1.01 * r).collect();
        let e2 = sod_errors_of_fields(&x, &rho2, &vx, &p, t);
        let inside: Vec<f64> = x
            .iter()
            .zip(&rho)
            .filter(|(x, _)| x.abs() < 8.0)
            .map(|(_, r)| *r)
            .collect();
        let want = 0.01 * inside.iter().sum::<f64>() / inside.len() as f64;
        assert!((e2.rho - want).abs() < 1e-12, "{} vs {want}", e2.rho);
        // The same snapshot judged at the wrong time is worse.
        let e3 = sod_errors_of_fields(&x, &rho, &vx, &p, 4.4);
        assert!(e3.rho > 1e-3 && e3.v > 1e-3 && e3.p > 1e-3, "{e3:?}");
    }

    #[test]
    fn gasoline_shocktube_000400_errors() {
        let Some(path) = reference("flatiron-tests/sod_shocktube/shocktube.000400") else {
            return;
        };
        let Some(ic) = reference("flatiron-tests/sod_shocktube/shocktube.std") else {
            return;
        };
        let (time, p) = read_sod(&path);
        let (time0, _) = read_sod(&ic);
        // Elapsed time: 400 steps of dDelta = 0.01, and what the headers say
        // (f64 header times; GASOLINE's clock accumulates rounding: 1e-9).
        let t = 4.0;
        assert!((time - time0 - t).abs() < 1e-9, "{time} - {time0}");
        let e = sod_errors_detailed(&p, t);
        assert_eq!(sod_errors(&p, t), (e.rho, e.v, e.p));
        eprintln!(
            "GASOLINE shocktube.000400, -8 < x < 8, per particle: rho {:.5} v {:.5} P {:.5} ({} particles)",
            e.rho, e.v, e.p, e.n
        );
        // The stored file's figures to the 3 digits of the quote:
        // half a unit of the 4th decimal.
        let digits = |got: f64, want: f64| (got - want).abs() <= 5e-5;
        // Density: the 0.0150, reproduced.
        assert!(digits(e.rho, 0.0150), "{e:?}");
        // Velocity and pressure: this file gives 0.0289 and 0.0192, not the
        // issue's 0.0259 and 0.0189 (GASOLINE's rerun, not stored; see the
        // module doc). Asserted so that a change of metric shows.
        assert!(digits(e.v, 0.0289), "{e:?}");
        assert!(digits(e.p, 0.0192), "{e:?}");
        assert_eq!(e.n, 13_778);

        // Other readings of the definition, for the record (module doc):
        // none gives (0.0150, 0.0259, 0.0189).
        let g = p.gas.as_ref().unwrap();
        let exact = sod_exact();
        let x: Vec<f64> = p.pos.iter().map(|q| q[0]).collect();
        let inside: Vec<usize> = (0..p.len()).filter(|&i| x[i].abs() < 8.0).collect();
        // Volume weighting m / rho.
        let (mut w, mut ev) = (0.0, [0.0; 3]);
        for &i in &inside {
            let q = exact.sample(x[i] / t);
            let wi = p.mass[i] / g.rho[i];
            w += wi;
            ev[0] += wi * (g.rho[i] - q.rho).abs();
            ev[1] += wi * (p.vel[i][0] - q.u).abs();
            ev[2] += wi * (0.4 * g.rho[i] * g.u[i] - q.p).abs();
        }
        eprintln!(
            "  volume-weighted: rho {:.5} v {:.5} P {:.5}",
            ev[0] / w,
            ev[1] / w,
            ev[2] / w
        );
        // The mirror interface at x = 15, the same window about it.
        let mirrored: Vec<f64> = x.iter().map(|&v| -wrap(v - 15.0)).collect();
        let rho: Vec<f64> = g.rho.clone();
        let vx: Vec<f64> = p.vel.iter().map(|v| -v[0]).collect();
        let pr: Vec<f64> = (0..p.len()).map(|i| 0.4 * g.rho[i] * g.u[i]).collect();
        let m = sod_errors_of_fields(&mirrored, &rho, &vx, &pr, t);
        eprintln!(
            "  mirror interface x = 15: rho {:.5} v {:.5} P {:.5}",
            m.rho, m.v, m.p
        );
        let vx0: Vec<f64> = p.vel.iter().map(|v| v[0]).collect();
        // x measured from the IC's measured interface (-0.148, see
        // initial_conditions_geometry) instead of from 0.
        let from_x0: Vec<f64> = x.iter().map(|v| v + 0.148).collect();
        let s0 = sod_errors_of_fields(&from_x0, &rho, &vx0, &pr, t);
        eprintln!(
            "  x from the measured interface -0.148: rho {:.5} v {:.5} P {:.5}",
            s0.rho, s0.v, s0.p
        );
        // Lagrangian window: the particles that started in -8 < x < 8.
        let (_, p0) = read_sod(&ic);
        let lag: Vec<usize> = (0..p.len()).filter(|&i| p0.pos[i][0].abs() < 8.0).collect();
        let pick = |a: &[f64]| lag.iter().map(|&i| a[i]).collect::<Vec<f64>>();
        // Judged at their current x, whether or not still in the window.
        let xl = pick(&x);
        let ql: Vec<Primitive> = xl.iter().map(|&v| exact.sample(v / t)).collect();
        let (rl, vl, pl) = (pick(&rho), pick(&vx0), pick(&pr));
        let n = ql.len() as f64;
        let lerr = [
            (0..ql.len())
                .map(|k| (rl[k] - ql[k].rho).abs())
                .sum::<f64>()
                / n,
            (0..ql.len()).map(|k| (vl[k] - ql[k].u).abs()).sum::<f64>() / n,
            (0..ql.len()).map(|k| (pl[k] - ql[k].p).abs()).sum::<f64>() / n,
        ];
        eprintln!(
            "  Lagrangian window (started in -8 < x < 8): rho {:.5} v {:.5} P {:.5}",
            lerr[0], lerr[1], lerr[2]
        );
    }
}
