//! References for GASOLINE's Evrard collapse (`flatiron-tests/evrardcollapse`,
//! Evrard 1988, MNRAS 235, 911): total energy by direct summation and the
//! median radial density profile, with GASOLINE's own step-30 output as
//! the peer.
//!
//! # The problem, as read from the files
//!
//! `evrardcollapse_28721.std`: 28,721 gas particles of equal mass
//! (1/28,721, total M = 1) in a sphere of radius R = 1 with
//! rho = M / (2 pi R^2 r), at rest, T = 0.05 (u = T dGasConst /
//! ((gamma - 1) mu) = 0.05 with dGasConst = 0.66667, gamma = 1.66667,
//! mu = 1: u = 0.05 G M / R, Evrard's value), softening 0.01 for every
//! particle (the Tipsy `hsmooth` field, GASOLINE's gas softening), `rho`
//! and `phi` zero or placeholder (rho = 1 for all: the IC's densities are
//! not SPH densities). `evrardcollapse_cheat.000030`: GASOLINE after 30
//! steps of 0.0258, t = 0.774, with SPH densities and the potential.
//!
//! # Energy
//!
//! E = sum m v^2 / 2 + sum m u + W, W = sum over pairs -G m_i m_j
//! k(r_ij) with G = 1 and k the softened inverse distance. GASOLINE softens
//! with the M4 cubic spline of support 2 eps (Hernquist & Katz 1989, eq.
//! A2; PKDGRAV's kernel), pair softening (eps_i + eps_j)/2: here 0.01 for
//! every pair. [`potential_energy`] sums it directly in f64 (rayon over
//! rows, rows summed in order so the result does not depend on the thread
//! count). The file's `phi` of step 30 is GASOLINE's potential per unit
//! mass without a self term: W = sum m phi / 2 agrees with the direct sum
//! to the tree's error (`gasoline_phi_is_per_unit_mass_without_self_term`).
//!
//! How much the softening matters, measured on the two files
//! (`gasoline_energy_conservation`): at t = 0 hardly (Plummer
//! and unsoftened sums differ from the spline's by 4.5e-4 and 5e-8 of |E|),
//! at step 30, with the core collapsed, a lot (1.8e-2 and 1.5e-3 of |E|,
//! above the 1e-3 criterion). So the energy uses the spline, and the
//! file's `phi` confirms it is GASOLINE's softening: it matches the spline
//! direct sum to 3e-6 RMS and misses the Plummer sum by far more.
//!
//! GASOLINE's own conservation from the two stored files, W by this direct
//! sum: E0 = -0.615825, E30 = -0.615598, (E30 - E0)/|E0| = 3.69e-4
//! (issue 17 quotes 3.9e-4 for its rerun; W30 from the file's `phi`
//! instead changes the figure by 1.6e-6, so the difference is not the
//! potential's evaluation but, as for the Sod tube, a different run, or
//! GASOLINE's own log whose W at t = 0 comes from its tree).
//!
//! # Density profile
//!
//! [`median_density_profile`]: bins uniform in log10 r about the centre of
//! mass of the gas (the sphere's symmetry centre: it does not move under
//! the momentum-conserving forces of GASOLINE or benzine), the median of
//! log10 rho of the particles in each bin. [`profile_max_difference`]:
//! the largest |difference| in dex over bins where both profiles have at
//! least `min_count` particles. The default bins, [`EVRARD_BINS`], are 20
//! of 0.1 dex from r = 0.01 (the softening) to r = 1 (the initial radius).

use benzine_io::tipsy::{TemperatureUnits, TipsyReadOptions, read_tipsy};
use benzine_particles::Particles;
use rayon::prelude::*;

/// Softened inverse distance of the Newtonian pair potential.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Softening {
    /// The M4 cubic-spline kernel of support `2 eps` (GASOLINE, PKDGRAV).
    Spline,
    /// Plummer: `1 / sqrt(r^2 + eps^2)`.
    Plummer,
    /// None: `1 / r`.
    Newtonian,
}

/// The potential per unit mass of a unit mass, `-k(r)`, at distance `r`
/// with softening `eps` (G = 1; any length unit, `r` and `eps` alike).
///
/// The spline is the potential of the M4 density `(1/(pi eps^3))
/// (1 - 3/2 q^2 + 3/4 q^3)` for `q = r/eps < 1`, `(1/(4 pi eps^3)) (2 - q)^3`
/// for `1 <= q < 2`, integrated once for the enclosed mass and again for
/// the potential; it is Newtonian from `r = 2 eps`, and `-7/(5 eps)` at 0.
#[inline]
pub fn pair_potential(r: f64, eps: f64, softening: Softening) -> f64 {
    match softening {
        Softening::Newtonian => -1.0 / r,
        Softening::Plummer => -1.0 / (r * r + eps * eps).sqrt(),
        Softening::Spline => {
            let q = r / eps;
            if q >= 2.0 {
                -1.0 / r
            } else if q >= 1.0 {
                let q2 = q * q;
                -(-1.0 / (15.0 * q) + 1.6 - 4.0 / 3.0 * q2 + q2 * q - 0.3 * q2 * q2
                    + q2 * q2 * q / 30.0)
                    / eps
            } else {
                let q2 = q * q;
                -(1.4 - 2.0 / 3.0 * q2 + 0.3 * q2 * q2 - 0.1 * q2 * q2 * q) / eps
            }
        }
    }
}

/// Potential per unit mass at every particle by direct summation, self
/// excluded, pair softening `(eps_i + eps_j) / 2`, G = 1. O(N^2) in f64;
/// bit-identical for any rayon thread count (each row is summed in index
/// order by one thread).
pub fn direct_potentials(pos: &[[f64; 3]], mass: &[f64], eps: &[f64], s: Softening) -> Vec<f64> {
    assert!(mass.len() == pos.len() && eps.len() == pos.len());
    (0..pos.len())
        .into_par_iter()
        .map(|i| {
            let mut phi = 0.0;
            for j in 0..pos.len() {
                if j == i {
                    continue;
                }
                let d = [
                    pos[i][0] - pos[j][0],
                    pos[i][1] - pos[j][1],
                    pos[i][2] - pos[j][2],
                ];
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                phi += mass[j] * pair_potential(r, 0.5 * (eps[i] + eps[j]), s);
            }
            phi
        })
        .collect()
}

/// W = sum over pairs i < j of m_i m_j (-k(r_ij)), pair softening
/// `(eps_i + eps_j) / 2`, G = 1: each row `j > i` summed in index order by
/// one thread and the rows summed in order, so the result does not depend
/// on the thread count. Equals (1/2) sum_i m_i phi_i of
/// [`direct_potentials`] to rounding.
pub fn potential_energy(p: &Particles, s: Softening) -> f64 {
    let (pos, mass, eps) = (&p.pos, &p.mass, &p.eps);
    let rows: Vec<f64> = (0..pos.len())
        .into_par_iter()
        .map(|i| {
            let mut w = 0.0;
            for j in i + 1..pos.len() {
                let d = [
                    pos[i][0] - pos[j][0],
                    pos[i][1] - pos[j][1],
                    pos[i][2] - pos[j][2],
                ];
                let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                w += mass[j] * pair_potential(r, 0.5 * (eps[i] + eps[j]), s);
            }
            mass[i] * w
        })
        .collect();
    rows.iter().sum()
}

/// The energies of a snapshot (code units, G = 1).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Energies {
    /// sum m v^2 / 2.
    pub kinetic: f64,
    /// sum m u over the gas.
    pub thermal: f64,
    /// W, the pair sum of the softened potential.
    pub potential: f64,
}

impl Energies {
    /// kinetic + thermal + potential.
    pub fn total(&self) -> f64 {
        self.kinetic + self.thermal + self.potential
    }
}

/// Kinetic and thermal energy of `p`, and W by direct summation with
/// softening `s` and each particle's `eps`.
pub fn energies(p: &Particles, s: Softening) -> Energies {
    let kinetic = p
        .mass
        .iter()
        .zip(&p.vel)
        .map(|(m, v)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
        .sum();
    let thermal = match &p.gas {
        Some(g) => (0..p.len())
            .filter(|&i| p.kind[i] == benzine_particles::Kind::Gas)
            .map(|i| p.mass[i] * g.u[i])
            .sum(),
        None => 0.0,
    };
    Energies {
        kinetic,
        thermal,
        potential: potential_energy(p, s),
    }
}

/// GASOLINE's temperature units of the collapse: `dGasConst = 0.66667`,
/// `dConstGamma = 1.66667`, `dMeanMolWeight = 1` (so u = T).
pub fn evrard_temperature_units() -> TemperatureUnits {
    TemperatureUnits {
        gas_const: 0.66667,
        mean_molecular_weight: 1.0,
        gamma: 1.66667,
    }
}

/// Read an Evrard snapshot with GASOLINE's units: `(header time, particles)`.
pub fn read_evrard(path: &std::path::Path) -> (f64, Particles) {
    let opts = TipsyReadOptions {
        temperature: evrard_temperature_units(),
        ..TipsyReadOptions::default()
    };
    let s = read_tipsy(path, &opts).unwrap();
    (s.time, s.particles)
}

/// Mass-weighted centre of `p`.
pub fn centre_of_mass(p: &Particles) -> [f64; 3] {
    let mut c = [0.0; 3];
    let mut m = 0.0;
    for (x, mi) in p.pos.iter().zip(&p.mass) {
        for k in 0..3 {
            c[k] += mi * x[k];
        }
        m += mi;
    }
    c.map(|v| v / m)
}

/// Bins uniform in log10 r from `r_min` to `r_max`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LogBins {
    /// Inner edge of the first bin (code length).
    pub r_min: f64,
    /// Outer edge of the last bin (code length).
    pub r_max: f64,
    /// Number of bins.
    pub n: usize,
}

/// The Evrard profile's bins: 20 of 0.1 dex from the softening length
/// (0.01) to the initial radius (1).
pub const EVRARD_BINS: LogBins = LogBins {
    r_min: 0.01,
    r_max: 1.0,
    n: 20,
};

/// One radial bin of a profile.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct ProfileBin {
    /// Inner edge (code length).
    pub r_lo: f64,
    /// Outer edge (code length).
    pub r_hi: f64,
    /// Particles in the bin.
    pub count: usize,
    /// Median of log10 rho of those particles (NaN when empty).
    pub median_log_rho: f64,
}

/// The median of `v` (sorted in place); NaN when empty.
fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return f64::NAN;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The median log10 density of the gas of `p` in `bins` of radius about
/// `centre`, from the densities `rho` (one per particle of `p`, so a
/// caller may pass `gas.rho` or any other estimate).
pub fn median_profile_of(
    p: &Particles,
    rho: &[f64],
    centre: [f64; 3],
    bins: LogBins,
) -> Vec<ProfileBin> {
    assert_eq!(rho.len(), p.len());
    let (l0, l1) = (bins.r_min.log10(), bins.r_max.log10());
    let width = (l1 - l0) / bins.n as f64;
    let mut vals: Vec<Vec<f64>> = vec![Vec::new(); bins.n];
    for i in 0..p.len() {
        if p.kind[i] != benzine_particles::Kind::Gas {
            continue;
        }
        let d = [
            p.pos[i][0] - centre[0],
            p.pos[i][1] - centre[1],
            p.pos[i][2] - centre[2],
        ];
        let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
        if !(r >= bins.r_min && r < bins.r_max) {
            continue;
        }
        let k = (((r.log10() - l0) / width) as usize).min(bins.n - 1);
        vals[k].push(rho[i].log10());
    }
    vals.iter_mut()
        .enumerate()
        .map(|(k, v)| ProfileBin {
            r_lo: 10f64.powf(l0 + k as f64 * width),
            r_hi: 10f64.powf(l0 + (k + 1) as f64 * width),
            count: v.len(),
            median_log_rho: median(v),
        })
        .collect()
}

/// The median log10 SPH density profile of the gas of `p` (`gas.rho`)
/// about its centre of mass, in `bins`.
pub fn median_density_profile(p: &Particles, bins: LogBins) -> Vec<ProfileBin> {
    let g = p.gas.as_ref().expect("the snapshot has gas");
    median_profile_of(p, &g.rho, centre_of_mass(p), bins)
}

/// The largest |a - b| of the median log10 densities (dex) over the bins
/// where both profiles hold at least `min_count` particles, and how many
/// bins that was. The profiles must share their bins.
///
/// # Panics
/// If the bins differ or no bin qualifies (a comparison of nothing must
/// not pass).
pub fn profile_max_difference(
    a: &[ProfileBin],
    b: &[ProfileBin],
    min_count: usize,
) -> (f64, usize) {
    assert_eq!(a.len(), b.len());
    let mut worst = 0.0f64;
    let mut used = 0;
    for (x, y) in a.iter().zip(b) {
        assert!(x.r_lo == y.r_lo && x.r_hi == y.r_hi, "different bins");
        if x.count >= min_count && y.count >= min_count {
            worst = worst.max((x.median_log_rho - y.median_log_rho).abs());
            used += 1;
        }
    }
    assert!(
        used > 0,
        "no bin with {min_count} particles in both profiles"
    );
    (worst, used)
}

/// Bins with fewer particles than this are left out of the comparison.
/// The spread of log10 rho within a bin of step 30 (half the 16-84
/// percentile range, printed by `density_profiles_and_their_comparison`)
/// is 0.02-0.08 dex inside r = 0.1, where bins hold fewest particles, and
/// up to 0.2 dex at the shock (r ~ 0.11) and beyond r = 0.5, where they
/// hold hundreds to thousands; a median of N values is uncertain by about
/// 1.25 sigma / sqrt(N): 20 particles at 0.03 dex give 0.008 dex, a sixth
/// of the 0.05 dex criterion of issue 17.
pub const EVRARD_MIN_COUNT: usize = 20;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::common::reference;

    /// Composite Simpson's rule with `n` (even) panels.
    fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
        let h = (b - a) / n as f64;
        let mut s = f(a) + f(b);
        for i in 1..n {
            s += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    #[test]
    fn spline_potential_is_that_of_the_m4_density() {
        // rho(q) of unit mass, eps = 0.7; phi(r) = -M(<r)/r - 4 pi int_r^2eps
        // rho(s) s ds by quadrature, split at q = 1 where rho'' jumps.
        let eps = 0.7;
        let rho = |s: f64| {
            let q = s / eps;
            let w = if q < 1.0 {
                1.0 - 1.5 * q * q + 0.75 * q * q * q
            } else if q < 2.0 {
                0.25 * (2.0 - q).powi(3)
            } else {
                0.0
            };
            w / (std::f64::consts::PI * eps.powi(3))
        };
        let four_pi = 4.0 * std::f64::consts::PI;
        let piecewise = |f: &dyn Fn(f64) -> f64, a: f64, b: f64| {
            let mut edges = vec![a];
            if a < eps && b > eps {
                edges.push(eps);
            }
            edges.push(b);
            edges
                .windows(2)
                .map(|w| simpson(f, w[0], w[1], 2000))
                .sum::<f64>()
        };
        // Total mass 1.
        let m = piecewise(&|s| four_pi * s * s * rho(s), 0.0, 2.0 * eps);
        assert!((m - 1.0).abs() < 1e-12, "{m}");
        for k in 1..40 {
            let r = 2.5 * eps * k as f64 / 40.0;
            let inner = piecewise(&|s| four_pi * s * s * rho(s), 0.0, r.min(2.0 * eps));
            let outer = if r < 2.0 * eps {
                piecewise(&|s| four_pi * s * rho(s), r, 2.0 * eps)
            } else {
                0.0
            };
            let want = -inner / r - outer;
            let got = pair_potential(r, eps, Softening::Spline);
            // Simpson with 2000 panels on polynomials of degree <= 5: 1e-12.
            assert!((got - want).abs() < 1e-12 / eps, "r {r}: {got} vs {want}");
        }
        assert!((pair_potential(0.0, eps, Softening::Spline) + 1.4 / eps).abs() < 1e-15);
        assert_eq!(
            pair_potential(2.0 * eps, eps, Softening::Spline),
            -1.0 / (2.0 * eps)
        );
    }

    #[test]
    fn direct_sum_of_a_uniform_sphere() {
        // A lattice-filled uniform sphere of radius 1 and mass 1:
        // W = -3/5 G M^2 / R up to discreteness; the self-energy of the
        // N point masses is excluded, so W differs from the continuum by
        // O(N^(-1/3)); 2 percent at N ~ 4,000 (measured 1.3 percent).
        let mut p = Particles::new();
        let n = 20;
        let mut id = 0;
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    let x = [i, j, k].map(|a| -1.0 + 2.0 * (a as f64 + 0.5) / n as f64);
                    if x[0] * x[0] + x[1] * x[1] + x[2] * x[2] < 1.0 {
                        p.push(benzine_particles::Kind::Dark, id, x, [0.0; 3], 1.0, 0.0);
                        id += 1;
                    }
                }
            }
        }
        let m = 1.0 / p.len() as f64;
        p.mass.iter_mut().for_each(|x| *x = m);
        let w = potential_energy(&p, Softening::Newtonian);
        assert!((w / -0.6 - 1.0).abs() < 0.02, "W = {w}");
        // Spline with eps = 0 would divide by zero; with eps tiny it is
        // Newtonian for every pair (the closest pair is 0.1 apart).
        p.eps.iter_mut().for_each(|e| *e = 1e-3);
        assert_eq!(potential_energy(&p, Softening::Spline), w);
    }

    #[test]
    fn direct_sums_do_not_depend_on_the_thread_count() {
        // 3,000 points of a seeded random cloud, softened: W and every
        // phi bit-identical on 1, 2 and 3 threads (rows summed in order).
        let mut rng = crate::sedov::SplitMix(11);
        let mut p = Particles::new();
        for i in 0..3000 {
            let x = [rng.uniform(), rng.uniform(), rng.uniform()];
            p.push(
                benzine_particles::Kind::Dark,
                i,
                x,
                [0.0; 3],
                1.0 / 3000.0,
                0.02,
            );
        }
        let run = |threads: usize| {
            benzine_mdl::on_threads(threads, || {
                (
                    potential_energy(&p, Softening::Spline),
                    direct_potentials(&p.pos, &p.mass, &p.eps, Softening::Spline),
                )
            })
        };
        let one = run(1);
        for t in [2, 3] {
            let other = run(t);
            assert_eq!(one.0.to_bits(), other.0.to_bits(), "{t} threads");
            assert!(
                one.1
                    .iter()
                    .zip(&other.1)
                    .all(|(a, b)| a.to_bits() == b.to_bits())
            );
        }
        // And the two sums agree: W = sum m phi / 2 to rounding.
        let w2 = 0.5 * p.mass.iter().zip(&one.1).map(|(m, f)| m * f).sum::<f64>();
        assert!((w2 / one.0 - 1.0).abs() < 1e-12);
    }

    fn evrard_files() -> Option<((f64, Particles), (f64, Particles))> {
        let ic = reference("flatiron-tests/evrardcollapse/evrardcollapse_28721.std")?;
        let s30 = reference("flatiron-tests/evrardcollapse/evrardcollapse_cheat.000030")?;
        Some((read_evrard(&ic), read_evrard(&s30)))
    }

    #[test]
    fn gasoline_energy_conservation() {
        let Some(((t0, ic), (t30, s30))) = evrard_files() else {
            return;
        };
        assert_eq!(t0, 0.0);
        // 30 steps of dDelta = 0.0258; the header holds 0.774 to 1e-12.
        assert!((t30 - 0.774).abs() < 1e-12, "{t30}");
        assert_eq!(ic.len(), 28_721);
        // u = T: the IC's u is Evrard's 0.05 G M / R (f32 of 0.05).
        let g = ic.gas.as_ref().unwrap();
        assert!(g.u.iter().all(|&u| (u - 0.05).abs() < 1e-8));
        assert!(ic.eps.iter().all(|&e| (e - 0.01).abs() < 1e-9));
        let e0 = energies(&ic, Softening::Spline);
        let e30 = energies(&s30, Softening::Spline);
        let drift = (e30.total() - e0.total()) / e0.total().abs();
        eprintln!(
            "Evrard IC: K {:.6} U {:.6} W {:.6} E {:.6}",
            e0.kinetic,
            e0.thermal,
            e0.potential,
            e0.total()
        );
        eprintln!(
            "Evrard step 30: K {:.6} U {:.6} W {:.6} E {:.6}; (E30 - E0)/|E0| = {drift:.3e}",
            e30.kinetic,
            e30.thermal,
            e30.potential,
            e30.total()
        );
        // The continuum IC: W = -2/3 G M^2 / R for rho ~ 1/r, U = 0.05 M:
        // the sampled sphere within 1 percent (softening and discreteness
        // raise W by ~0.5 percent, measured).
        assert!((e0.potential / (-2.0 / 3.0) - 1.0).abs() < 0.01, "{e0:?}");
        assert!((e0.thermal - 0.05).abs() < 1e-7 && e0.kinetic == 0.0);
        // GASOLINE's own conservation between the stored files: 3.695e-4
        // (module doc). The direct sums are deterministic; 1e-6 is below
        // the 1.6e-6 that taking W30 from the file's phi would make, so a
        // change of definition shows. Issue 17's criterion for benzine is
        // 1e-3.
        assert!((drift - 3.695e-4).abs() < 1e-6, "{drift}");
        // The softening's weight (module doc): Plummer softens more than
        // the spline at every r (it is not Newtonian even beyond 2 eps),
        // Newtonian less. Measured: at t = 0 the choice hardly matters
        // (4.5e-4 and 5e-8 of |E|: few pairs are closer than 2 eps = 0.02),
        // at step 30 it does (1.8e-2 and 1.5e-3, above issue 17's 1e-3
        // energy criterion): the energy must use GASOLINE's spline. Bounds
        // a factor ~2 around the measured values.
        let mut d = [[0.0; 2]; 2];
        for (k, (name, p, e)) in [("IC", &ic, e0), ("step 30", &s30, e30)]
            .into_iter()
            .enumerate()
        {
            let w = e.potential;
            let wp = potential_energy(p, Softening::Plummer);
            let wn = potential_energy(p, Softening::Newtonian);
            let e = e.total().abs();
            d[k] = [(wp - w) / e, (wn - w) / e];
            eprintln!(
                "Evrard {name}: W spline {w:.6}, Plummer - spline {:.2e} |E|, Newtonian - spline {:.2e} |E|",
                d[k][0], d[k][1]
            );
            assert!(wp > w && wn < w);
        }
        assert!(d[0][0] < 1e-3 && d[0][1].abs() < 1e-6, "{d:?}");
        assert!(d[1][0] > 1e-2 && d[1][1].abs() > 1e-3, "{d:?}");
        // And the collapse has happened: a third of W turned into heat and
        // motion (a broken reader or a wrong file would not show this).
        assert!(e30.potential < 1.3 * e0.potential && e30.thermal > 2.0 * e0.thermal);
    }

    #[test]
    fn gasoline_phi_is_per_unit_mass_without_self_term() {
        let Some((_, (_, s30))) = evrard_files() else {
            return;
        };
        let phi = direct_potentials(&s30.pos, &s30.mass, &s30.eps, Softening::Spline);
        let n = phi.len() as f64;
        let mean_diff = s30.pot.iter().zip(&phi).map(|(a, b)| a - b).sum::<f64>() / n;
        let rms_rel = (s30
            .pot
            .iter()
            .zip(&phi)
            .map(|(a, b)| ((a - b) / b).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        let self_term = -1.4 * s30.mass[0] / 0.01;
        eprintln!(
            "Evrard step 30 phi: file - direct mean {mean_diff:.3e} (a self term would be {self_term:.3e}), RMS relative {rms_rel:.3e}"
        );
        // Per unit mass and without self term: the file agrees with the
        // spline direct sum to 3.0e-6 RMS (measured; GASOLINE's tree with
        // theta 0.55 and hexadecapoles, stored in f32), so 1e-5; a factor
        // 1/m or 2, or a self term (1.7e-3 of |phi|) would show. The mean
        // offset is under a hundredth of the self term.
        assert!(rms_rel < 1e-5, "{rms_rel}");
        assert!(mean_diff.abs() < 0.01 * self_term.abs(), "{mean_diff}");
        // The spline with eps = hsmooth is GASOLINE's softening: Plummer's
        // potential misses the file's by far more.
        let plummer = direct_potentials(&s30.pos, &s30.mass, &s30.eps, Softening::Plummer);
        let rms_plummer = (s30
            .pot
            .iter()
            .zip(&plummer)
            .map(|(a, b)| ((a - b) / b).powi(2))
            .sum::<f64>()
            / n)
            .sqrt();
        eprintln!("  Plummer instead: RMS relative {rms_plummer:.3e}");
        assert!(rms_plummer > 100.0 * rms_rel, "{rms_plummer}");
        let w_file = 0.5
            * s30
                .mass
                .iter()
                .zip(&s30.pot)
                .map(|(m, f)| m * f)
                .sum::<f64>();
        let w = 0.5 * s30.mass.iter().zip(&phi).map(|(m, f)| m * f).sum::<f64>();
        eprintln!("  W from the file's phi {w_file:.6}, direct {w:.6}");
        assert!((w_file / w - 1.0).abs() < 1e-3);
    }

    #[test]
    fn density_profiles_and_their_comparison() {
        let Some(((_, ic), (_, s30))) = evrard_files() else {
            return;
        };
        let a = median_density_profile(&s30, EVRARD_BINS);
        let (d, used) = profile_max_difference(&a, &a, EVRARD_MIN_COUNT);
        assert_eq!(d, 0.0);
        assert_eq!(used, a.len(), "every bin of step 30 holds 20 particles");
        // The scatter of log10 rho within the bins (half the 16-84
        // percentile range), which sets how well a median is known.
        let c30 = centre_of_mass(&s30);
        let rho30 = &s30.gas.as_ref().unwrap().rho;
        let mut spread = vec![Vec::new(); a.len()];
        for (i, x) in s30.pos.iter().enumerate() {
            let r = ((x[0] - c30[0]).powi(2) + (x[1] - c30[1]).powi(2) + (x[2] - c30[2]).powi(2))
                .sqrt();
            if let Some(k) = a.iter().position(|b| r >= b.r_lo && r < b.r_hi) {
                spread[k].push(rho30[i].log10());
            }
        }
        for (b, v) in a.iter().zip(spread.iter_mut()) {
            v.sort_by(f64::total_cmp);
            let q = |f: f64| v[((v.len() - 1) as f64 * f).round() as usize];
            eprintln!(
                "  r {:.4}-{:.4}: half 16-84 range {:.3} dex",
                b.r_lo,
                b.r_hi,
                0.5 * (q(0.84) - q(0.16))
            );
        }
        for b in &a {
            eprintln!(
                "  r {:.4}-{:.4}: {:5} particles, median log10 rho {:.3}",
                b.r_lo, b.r_hi, b.count, b.median_log_rho
            );
        }
        // The IC file's rho is a placeholder (1 for every particle); its
        // real density is Evrard's rho = M / (2 pi R^2 r).
        let g = ic.gas.as_ref().unwrap();
        assert!(g.rho.iter().all(|&r| r == 1.0));
        let c = centre_of_mass(&ic);
        let analytic: Vec<f64> = ic
            .pos
            .iter()
            .map(|x| {
                let r =
                    ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2)).sqrt();
                1.0 / (2.0 * std::f64::consts::PI * r)
            })
            .collect();
        let b = median_profile_of(&ic, &analytic, c, EVRARD_BINS);
        let (d, used) = profile_max_difference(&a, &b, EVRARD_MIN_COUNT);
        eprintln!("Evrard step 30 against the IC: {d:.3} dex over {used} bins");
        // The collapse raised the central density by more than a decade.
        assert!(d > 1.0, "{d}");
        // The metric resolves the 0.05 dex criterion: step 30 with every
        // density scaled by 10^0.06 fails it, by 10^0.04 passes.
        for (shift, fails) in [(0.06, true), (0.04, false)] {
            let scaled: Vec<f64> = s30
                .gas
                .as_ref()
                .unwrap()
                .rho
                .iter()
                .map(|r| r * 10f64.powf(shift))
                .collect();
            let s = median_profile_of(&s30, &scaled, centre_of_mass(&s30), EVRARD_BINS);
            let (d, _) = profile_max_difference(&a, &s, EVRARD_MIN_COUNT);
            // log10 of the scaled f32-read densities: shift to 1e-12.
            assert!((d - shift).abs() < 1e-12, "{d}");
            assert_eq!(d > 0.05, fails);
        }
    }

    #[test]
    fn ic_follows_evrards_profile_in_shell_counts() {
        // The particles per shell of the IC against M(<r) = M r^2 / R^2:
        // checks the centre and the IC's reading. Poisson noise of a shell
        // with N particles is sqrt(N); 4 sigma over 10 shells.
        let Some(((_, ic), _)) = evrard_files() else {
            return;
        };
        let c = centre_of_mass(&ic);
        let n = ic.len() as f64;
        let r: Vec<f64> = ic
            .pos
            .iter()
            .map(|x| ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2)).sqrt())
            .collect();
        for k in 0..10 {
            let (a, b) = (0.1 * k as f64, 0.1 * (k + 1) as f64);
            let got = r.iter().filter(|&&v| v >= a && v < b).count() as f64;
            let want = n * (b * b - a * a);
            assert!(
                (got - want).abs() < 4.0 * want.sqrt(),
                "shell {a}-{b}: {got} vs {want}"
            );
        }
    }
}
