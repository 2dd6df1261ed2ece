//! Quiet SPH initial conditions from GASOLINE's 16^3 glass
//! (`flatiron-tests/glass16/glass16.std`): tiling it into a periodic box,
//! a Sedov-Taylor blast in it, and a uniform gas box for an
//! Einstein-de Sitter expansion.
//!
//! The tiling and the Sedov set-up are `benzine_ic`'s (`glass`,
//! `setups`); this module reads the file and checks them on it.
//!
//! The glass, as read from the file: 4,096 gas particles of mass 1/4,096
//! in the periodic unit box [-0.5, 0.5)^3 (extent measured: -0.49999 to
//! 0.49994), SPH densities 0.95 to 1.02 (mean 1.0015), T = 1, residual
//! velocities up to 0.01 (discarded here), `hsmooth` (softening) 0.1. Its
//! particles sit as uniformly across the box's faces as inside it (tested:
//! `glass_is_periodic`), so copies tile without seams.
//!
//! Invariants of the set-ups: ids 0..N in tile order; positions wrapped
//! into the box [-L/2, L/2)^3; every particle the same mass
//! `rho0 L^3 / N`; velocities zero.

use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_particles::{Kind, Particles};

/// Positions of the glass file at `path` (code length, box [-0.5, 0.5)^3).
pub fn read_glass(path: &std::path::Path) -> Vec<[f64; 3]> {
    read_tipsy(path, &TipsyReadOptions::default())
        .unwrap()
        .particles
        .pos
}

pub use benzine_ic::glass::{h_for_neighbours, tile_glass};
pub use benzine_ic::setups::SedovSetup;

/// A Sedov-Taylor blast on `n^3` tiles of `glass` in the periodic box of
/// side `box_size`: [`benzine_ic::setups::Sedov`] (the set-up these tests
/// built themselves before it moved into the library, unchanged: same
/// particles, same bits).
#[allow(clippy::too_many_arguments)]
pub fn sedov_blast(
    glass: &[[f64; 3]],
    n: usize,
    box_size: f64,
    rho0: f64,
    p0: f64,
    gamma: f64,
    e: f64,
    n_heated: usize,
    n_smooth: usize,
) -> SedovSetup {
    benzine_ic::setups::Sedov {
        tiles: n,
        box_size,
        rho0,
        p0,
        gamma,
        energy: e,
        n_heated,
        n_smooth,
    }
    .generate(glass)
    .unwrap()
}

/// A uniform adiabatic gas at rest in the comoving periodic unit box
/// [-0.5, 0.5)^3 of an Einstein-de Sitter universe in GASOLINE's box units
/// (G = 1, `dHubble0` = sqrt(8 pi / 3) so the critical density is 1; total
/// mass Omega_m = 1; see `../shared/reference/README.md`): `n^3` tiles of
/// `glass`, comoving coordinate velocity zero (pure Hubble flow), specific
/// internal energy `u0` (physical) at the start, gravitational softening
/// `eps` (comoving), `h` for `n_smooth` neighbours.
///
/// Adiabatic expansion then takes u along [`adiabatic_u`].
pub fn eds_gas_box(glass: &[[f64; 3]], n: usize, u0: f64, eps: f64, n_smooth: usize) -> Particles {
    let pos = tile_glass(glass, n, 1.0);
    let count = pos.len();
    let m = 1.0 / count as f64;
    let h = h_for_neighbours(n_smooth, count as f64);
    let mut p = Particles::with_capacity(count);
    for (i, x) in pos.iter().enumerate() {
        p.push(Kind::Gas, i as u64, *x, [0.0; 3], m, eps);
    }
    let g = p.gas.as_mut().unwrap();
    for i in 0..count {
        g.u[i] = u0;
        g.u_pred[i] = u0;
        g.rho[i] = 1.0;
        g.h[i] = h;
    }
    p
}

/// The physical specific internal energy of adiabatically expanding
/// uniform gas: `u0 (a / a0)^(-3 (gamma - 1))` (p V^gamma constant with
/// the physical volume V ~ a^3, u ~ p V).
pub fn adiabatic_u(u0: f64, a0: f64, a: f64, gamma: f64) -> f64 {
    u0 * (a / a0).powf(-3.0 * (gamma - 1.0))
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::reference;
    use crate::sedov::{SedovSolution, SmoothedSedov, front_estimate_of, sedov_radius};

    fn glass() -> Option<Vec<[f64; 3]>> {
        Some(read_glass(&reference(
            "flatiron-tests/glass16/glass16.std",
        )?))
    }

    /// Distance from each point to its nearest other point, periodic with
    /// `box_size` (brute force: the oracle for small sets).
    fn nearest_distances(pos: &[[f64; 3]], box_size: f64) -> Vec<f64> {
        use rayon::prelude::*;
        (0..pos.len())
            .into_par_iter()
            .map(|i| {
                let mut best = f64::INFINITY;
                for j in 0..pos.len() {
                    if j == i {
                        continue;
                    }
                    let mut r2 = 0.0;
                    for c in 0..3 {
                        let mut d = pos[i][c] - pos[j][c];
                        d -= box_size * (d / box_size).round();
                        r2 += d * d;
                    }
                    best = best.min(r2);
                }
                best.sqrt()
            })
            .collect()
    }

    #[test]
    fn glass_extent_and_mass() {
        let Some(path) = reference("flatiron-tests/glass16/glass16.std") else {
            return;
        };
        let s = read_tipsy(path, &TipsyReadOptions::default()).unwrap();
        let p = &s.particles;
        assert_eq!(p.len(), 4096);
        assert_eq!(p.count(Kind::Gas), 4096);
        // The unit box [-0.5, 0.5)^3: the extremes within a fifth of a
        // mean spacing (1/16) of the faces on all six sides.
        for c in 0..3 {
            let lo = p.pos.iter().map(|x| x[c]).fold(f64::INFINITY, f64::min);
            let hi = p.pos.iter().map(|x| x[c]).fold(f64::NEG_INFINITY, f64::max);
            assert!(lo >= -0.5 && hi < 0.5, "axis {c}: {lo} {hi}");
            assert!(
                lo < -0.5 + 0.0125 && hi > 0.5 - 0.0125,
                "axis {c}: {lo} {hi}"
            );
        }
        // Total mass 1 in a unit volume: rho = 1, as the file's SPH
        // densities say (mean 1.0015).
        let m: f64 = p.mass.iter().sum();
        assert!((m - 1.0).abs() < 1e-6);
        let rho = &p.gas.as_ref().unwrap().rho;
        let mean = rho.iter().sum::<f64>() / rho.len() as f64;
        assert!((mean - 1.0).abs() < 0.005, "{mean}");
    }

    #[test]
    fn glass_is_periodic() {
        // If the glass was relaxed in a periodic box, the periodic nearest-
        // neighbour distances of particles near a face look like those
        // inside; a non-periodic glass would have gaps or close pairs
        // across the faces. Spacing 1/16 = 0.0625.
        let Some(g) = glass() else { return };
        let d = nearest_distances(&g, 1.0);
        let near_face = |x: &[f64; 3]| x.iter().any(|v| v.abs() > 0.5 - 0.0625);
        let (mut face, mut inner) = (Vec::new(), Vec::new());
        for (x, &di) in g.iter().zip(&d) {
            if near_face(x) {
                face.push(di)
            } else {
                inner.push(di)
            }
        }
        let mean = |v: &[f64]| v.iter().sum::<f64>() / v.len() as f64;
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        eprintln!(
            "glass16 nearest neighbours: near faces mean {:.4} min {:.4} ({}), inside mean {:.4} min {:.4} ({})",
            mean(&face),
            min(&face),
            face.len(),
            mean(&inner),
            min(&inner),
            inner.len()
        );
        // Means within 2 percent, the smallest within 20 percent: a seam
        // (the faces unrelaxed) would show as a close pair or a gap of a
        // sizable fraction of the spacing.
        assert!((mean(&face) / mean(&inner) - 1.0).abs() < 0.02);
        assert!(min(&face) > 0.8 * min(&inner));
        // And a glass, not a lattice or random: the smallest distance is a
        // large fraction of the mean (random points give ~0.1 of it).
        assert!(min(&inner) > 0.5 * mean(&inner));
    }

    #[test]
    fn glass_maker_against_glass16() {
        // The density scatter (SPH rho rms / mean, fixed h of 32
        // neighbours, benzine_ic::glass::density_scatter) of GASOLINE's
        // glass16 and of benzine's glass maker at the same size: measured
        // 0.0097 and 0.0060 (docs/ic.md). The maker's must not be worse.
        let Some(g) = glass() else { return };
        let theirs = benzine_ic::glass::density_scatter(&g, 32).unwrap();
        let ours = benzine_ic::glass::make_glass(&Default::default()).unwrap();
        eprintln!(
            "density scatter: glass16 {theirs:.5}, benzine's glass {:.5} ({} steps)",
            ours.final_scatter(),
            ours.scatter.len() - 1
        );
        // glass16 measured 0.00974 (bound 1.2 times that, either way).
        assert!((theirs / 0.00974 - 1.0).abs() < 0.2, "{theirs}");
        assert!(ours.final_scatter() < theirs);
    }

    #[test]
    fn tiling_keeps_the_glass_and_the_box() {
        let Some(g) = glass() else { return };
        let t = tile_glass(&g, 2, 3.0);
        assert_eq!(t.len(), 8 * 4096);
        assert!(
            t.iter()
                .all(|x| x.iter().all(|&v| (-1.5..1.5).contains(&v)))
        );
        // Tile (1, 0, 0) is tile (0, 0, 0) shifted by L/n = 1.5 in x.
        for i in 0..4096 {
            let (a, b) = (t[i], t[4096 + i]);
            assert!((b[0] - a[0] - 1.5).abs() < 1e-12 && b[1] == a[1] && b[2] == a[2]);
        }
        // Nearest-neighbour distances scale with the tile size: the tiled
        // box's smallest is the glass's times 1.5 (periodicity: no seam).
        let d = nearest_distances(&t, 3.0);
        let d0 = nearest_distances(&g, 1.0);
        let min = |v: &[f64]| v.iter().cloned().fold(f64::INFINITY, f64::min);
        assert!(
            (min(&d) / (1.5 * min(&d0)) - 1.0).abs() < 1e-9,
            "{} {}",
            min(&d),
            min(&d0)
        );
    }

    #[test]
    fn sedov_blast_on_the_glass() {
        let Some(g) = glass() else { return };
        // 32^3 particles in a unit box, E = 1 in the nearest 32, P0 = 1e-5
        // (Mach number of the shock at R = 0.4 is still ~70, strong).
        let s = sedov_blast(&g, 2, 1.0, 1.0, 1e-5, 5.0 / 3.0, 1.0, 32, 64);
        let p = &s.particles;
        p.validate().unwrap();
        assert_eq!(p.len(), 32_768);
        assert_eq!(p.count(Kind::Gas), p.len());
        let gas = p.gas.as_ref().unwrap();
        // Energy: the blast's E (to rounding of 32 terms), the ambient
        // thermal energy P0 L^3 / (gamma - 1) = 1.5e-5.
        assert!((s.energy - 1.0).abs() < 1e-12, "{}", s.energy);
        let thermal: f64 = (0..p.len()).map(|i| p.mass[i] * gas.u[i]).sum();
        assert!((thermal - 1.0 - 1.5e-5).abs() < 1e-10, "{thermal}");
        // Mass rho0 L^3 = 1, u positive everywhere, u_ambient 1.5e-5.
        assert!((p.mass.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(gas.u.iter().all(|&u| u >= s.u_ambient && u > 0.0));
        assert!((s.u_ambient - 1.5e-5).abs() < 1e-18);
        // The heated particles are the 32 nearest the centre, the hottest
        // nearest (weights fall with r), and none lies beyond 2 h_dep.
        assert_eq!(s.heated.len(), 32);
        let r = |i: usize| {
            let x = p.pos[i];
            (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
        };
        let r_max_heated = s.heated.iter().map(|&i| r(i)).fold(0.0, f64::max);
        let closer_unheated = (0..p.len())
            .filter(|i| !s.heated.contains(i))
            .any(|i| r(i) < r_max_heated);
        assert!(!closer_unheated);
        let hottest = *s
            .heated
            .iter()
            .max_by(|&&a, &&b| gas.u[a].total_cmp(&gas.u[b]))
            .unwrap();
        assert_eq!(hottest, s.heated[0]);
        // h: 64 neighbours at n = 32768: 2h = (3 * 64 / (4 pi 32768))^(1/3).
        assert!(
            (gas.h[0] - 0.5 * (3.0 * 64.0 / (4.0 * std::f64::consts::PI * 32768.0)).cbrt()).abs()
                < 1e-15
        );
        // The front estimator on this set-up with the analytic density of
        // the blast at t = 0.05 (R = 0.347) painted on: what a benzine run
        // will be judged by, periodic box and all; bins of a third of the
        // spacing 1/32. The sharp exact profile: its halfway point within
        // 1 percent (the peak of a sharp jump sits in the bin inside it, a
        // bin = 3 percent of R here, so the mean of the two is 1.4 percent
        // low, measured). The profile smoothed with the set-up's h (h / R
        // = 0.11, what SPH sees): the recommended mean within 1 percent.
        let sol = SedovSolution::new(5.0 / 3.0);
        let r_shock = sedov_radius(1.0, 1.0, 0.05);
        let bin = 1.0 / 96.0;
        let mut q = p.clone();
        for i in 0..q.len() {
            q.gas.as_mut().unwrap().rho[i] = sol.density(r(i), r_shock, 1.0);
        }
        let e = front_estimate_of(&q, s.centre, Some(1.0), bin, 1.0);
        eprintln!("Sedov on glass, exact: R {r_shock:.5}, {e:?}");
        assert!((e.half / r_shock - 1.0).abs() < 0.01);
        let smooth = SmoothedSedov::new(&sol, r_shock, 1.0, gas.h[0], 0.8);
        for i in 0..q.len() {
            q.gas.as_mut().unwrap().rho[i] = smooth.density(r(i));
        }
        let e = front_estimate_of(&q, s.centre, Some(1.0), bin, 1.0);
        eprintln!(
            "Sedov on glass, smoothed with h / R = {:.3}: estimated {:.5} ({e:?})",
            gas.h[0] / r_shock,
            e.radius()
        );
        assert!((e.radius() / r_shock - 1.0).abs() < 0.01);
        assert!(s.box_size == 1.0);
    }

    #[test]
    fn eds_box_and_adiabatic_law() {
        let Some(g) = glass() else { return };
        let p = eds_gas_box(&g, 1, 1e-3, 0.01, 32);
        p.validate().unwrap();
        assert_eq!(p.len(), 4096);
        // Omega_m = 1 in the unit box: total mass 1, at rest.
        assert!((p.mass.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert!(p.vel.iter().all(|v| *v == [0.0; 3]));
        assert!(p.gas.as_ref().unwrap().u.iter().all(|&u| u == 1e-3));
        // u ~ a^-2 for gamma 5/3: a factor 100 in a is 1e4 in u; and
        // for gamma 1.4, a^-1.2.
        assert!((adiabatic_u(1.0, 0.01, 1.0, 5.0 / 3.0) - 1e-4).abs() < 1e-16);
        assert!((adiabatic_u(1.0, 0.5, 1.0, 1.4) - 2f64.powf(-1.2)).abs() < 1e-15);
        // Against the adiabat p V^gamma = const by hand: V ~ a^3, p = (gamma -
        // 1) rho u, rho ~ a^-3: u(a) / u0 = (V / V0)^(1 - gamma).
        let (a0, a): (f64, f64) = (0.03, 0.7);
        let v_ratio: f64 = (a / a0).powi(3);
        assert!(
            (adiabatic_u(2.0, a0, a, 5.0 / 3.0) / 2.0 - v_ratio.powf(-2.0 / 3.0)).abs() < 1e-14
        );
    }
}
