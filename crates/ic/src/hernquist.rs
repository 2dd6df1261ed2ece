//! A Hernquist (1990) sphere in equilibrium: density
//! `rho = M a / (2 pi r (r + a)^3)`, cumulative mass `M r^2 / (r + a)^2`,
//! potential `-G M / (r + a)`, isotropic velocities.
//!
//! Radii come from the inverse cumulative mass, `r = a sqrt(X) / (1 -
//! sqrt(X))` with X uniform in (0, X_t), `X_t` the mass fraction inside the
//! truncation radius `r_t`; speeds at each radius from `v^2 f(E)` with
//! Hernquist's closed-form isotropic distribution function (his eq. 17),
//! by rejection under the maximum of `v^2 f` on [0, v_esc] (found by a
//! scan and golden-section refinement, with a 2 percent margin; `v^2 f` is
//! unimodal in v: `f` grows with binding energy, `v^2` with v). The
//! velocities are those of the untruncated model; mass outside `r_t` only
//! adds a constant to the potential inside it, so the forces, and hence
//! the equilibrium, are unchanged except for orbits that reach beyond
//! `r_t` (a small fraction when `r_t` holds most of the mass).
//!
//! Each particle's draws are a pure function of (seed, index), so the set
//! is the same bits on any thread count. The centre-of-mass velocity is
//! removed; the positions are not shifted: the centre of mass of a
//! Hernquist sphere is dominated by its far particles (<r^2> ~ 2 a r_t),
//! so moving it to the origin would shift the dense centre by
//! `sqrt(2 a r_t / N)` (0.2 a for 10^4 particles and r_t = 199 a; measured
//! in the KS test of the profile, which it made fail).

use crate::IcError;
use crate::rng::Stream;
use benzine_particles::{Kind, Particles};
use rayon::prelude::*;
use std::f64::consts::PI;

/// A Hernquist sphere to sample.
#[derive(Clone, Debug, PartialEq)]
pub struct Hernquist {
    /// Number of particles (at least 1).
    pub n: usize,
    /// Mass of the untruncated model, `M` (code mass, G = 1 units; > 0).
    pub mass: f64,
    /// Scale radius `a` (code length, > 0).
    pub a: f64,
    /// Truncation: the model's mass fraction kept, in (0, 1); the
    /// truncation radius is `a sqrt(X_t) / (1 - sqrt(X_t))` (X_t = 0.99:
    /// 199 a).
    pub mass_fraction: f64,
    /// Gravitational constant (> 0).
    pub g: f64,
    /// Softening of every particle (code length, >= 0).
    pub eps: f64,
    /// Random seed.
    pub seed: u64,
}

impl Default for Hernquist {
    fn default() -> Self {
        Hernquist {
            n: 10_000,
            mass: 1.0,
            a: 1.0,
            mass_fraction: 0.99,
            g: 1.0,
            eps: 0.0,
            seed: 1,
        }
    }
}

/// The isotropic distribution function of a Hernquist sphere of unit G, M
/// and a at dimensionless binding energy `q^2 = -E a / (G M)` (Hernquist
/// 1990, eq. 17), in units of `M / (a v_g)^3`, `v_g = sqrt(G M / a)`.
pub fn distribution_function(q: f64) -> f64 {
    if q <= 0.0 {
        return 0.0;
    }
    let q = q.min(1.0 - 1e-15);
    let q2 = q * q;
    let s = 1.0 - q2;
    (3.0 * q.asin() + q * s.sqrt() * (1.0 - 2.0 * q2) * (8.0 * q2 * q2 - 8.0 * q2 - 3.0))
        / (8.0 * std::f64::consts::SQRT_2 * PI.powi(3) * s.powf(2.5))
}

/// The radial velocity dispersion squared of the isotropic Hernquist
/// sphere (Hernquist 1990, eq. 10; the Jeans equation's solution), units
/// G = M = a = 1, at radius `r`.
pub fn sigma_r2(r: f64) -> f64 {
    let a = 1.0 + r;
    if r > 100.0 {
        // The closed form cancels catastrophically at large r (its terms
        // are ~r^3, the result ~1/r); its series in 1/r instead, to the
        // fifth order (the next term is ~1e-10 relative at r = 100).
        let x = 1.0 / r;
        return x / 5.0 - 7.0 * x.powi(2) / 30.0 + 17.0 * x.powi(3) / 70.0
            - 69.0 * x.powi(4) / 280.0
            + 125.0 * x.powi(5) / 504.0;
    }
    (12.0 * r * a.powi(3) * (a / r).ln()
        - r / a * (25.0 + 52.0 * r + 42.0 * r * r + 12.0 * r.powi(3)))
        / 12.0
}

impl Hernquist {
    fn check(&self) -> Result<(), IcError> {
        if self.n == 0 {
            return Err(IcError::param("n", 0, "must be at least 1"));
        }
        for (name, v) in [("mass", self.mass), ("a", self.a), ("G", self.g)] {
            if !(v.is_finite() && v > 0.0) {
                return Err(IcError::param(name, v, "must be positive and finite"));
            }
        }
        if !(self.mass_fraction > 0.0 && self.mass_fraction < 1.0) {
            return Err(IcError::param(
                "mass_fraction",
                self.mass_fraction,
                "the mass fraction kept must be in (0, 1)",
            ));
        }
        if !(self.eps.is_finite() && self.eps >= 0.0) {
            return Err(IcError::param(
                "eps",
                self.eps,
                "the softening must be finite and not negative",
            ));
        }
        Ok(())
    }

    /// The truncation radius (code length).
    pub fn truncation_radius(&self) -> f64 {
        let s = self.mass_fraction.sqrt();
        self.a * s / (1.0 - s)
    }

    /// The particles: `n` dark-matter particles of mass `M X_t / n`, ids
    /// 0..n. Errors name a bad parameter.
    pub fn generate(&self) -> Result<Particles, IcError> {
        self.check()?;
        let n = self.n;
        let xt = self.mass_fraction;
        // Dimensionless (G = M = a = 1) radius and velocity per particle.
        let drawn: Vec<([f64; 3], [f64; 3])> = (0..n as u64)
            .into_par_iter()
            .map(|i| {
                let mut s = Stream::new(self.seed, 0x4e41, i);
                let x = xt * s.uniform();
                let sx = x.sqrt();
                let r = sx / (1.0 - sx);
                let dir = s.unit_vector();
                let v = sample_speed(r, &mut s);
                let vdir = s.unit_vector();
                (dir.map(|d| r * d), vdir.map(|d| v * d))
            })
            .collect();
        let v_unit = (self.g * self.mass / self.a).sqrt();
        let pos: Vec<[f64; 3]> = drawn.iter().map(|(x, _)| x.map(|c| c * self.a)).collect();
        let mut vel: Vec<[f64; 3]> = drawn.iter().map(|(_, v)| v.map(|c| c * v_unit)).collect();
        recentre(&mut vel);
        let m = self.mass * xt / n as f64;
        let mut p = Particles::with_capacity(n);
        for i in 0..n {
            p.push(Kind::Dark, i as u64, pos[i], vel[i], m, self.eps);
        }
        Ok(p)
    }
}

/// `v^2 f(E)` at radius `r` and speed `v` (units G = M = a = 1).
fn speed_density(r: f64, v: f64) -> f64 {
    let psi = 1.0 / (1.0 + r);
    let e = psi - 0.5 * v * v;
    if e <= 0.0 {
        return 0.0;
    }
    v * v * distribution_function(e.sqrt())
}

/// A speed at radius `r` drawn from `v^2 f(psi(r) - v^2 / 2)` on
/// [0, v_esc] by rejection.
fn sample_speed(r: f64, s: &mut Stream) -> f64 {
    let v_esc = (2.0 / (1.0 + r)).sqrt();
    let bound = 1.02 * max_speed_density(r, v_esc);
    loop {
        let v = v_esc * s.uniform();
        if bound * s.uniform() < speed_density(r, v) {
            return v;
        }
    }
}

/// The maximum of `v^2 f` on [0, v_esc]: the best of 64 points, then
/// golden-section search between its neighbours.
fn max_speed_density(r: f64, v_esc: f64) -> f64 {
    const N: usize = 64;
    let step = v_esc / N as f64;
    let (mut best, mut best_v) = (0.0, 0.0);
    for k in 1..N {
        let v = k as f64 * step;
        let g = speed_density(r, v);
        if g > best {
            best = g;
            best_v = v;
        }
    }
    let (mut lo, mut hi) = (best_v - step, best_v + step);
    let phi = 0.5 * (5f64.sqrt() - 1.0);
    for _ in 0..40 {
        let a = hi - phi * (hi - lo);
        let b = lo + phi * (hi - lo);
        if speed_density(r, a) > speed_density(r, b) {
            hi = b;
        } else {
            lo = a;
        }
    }
    best.max(speed_density(r, 0.5 * (lo + hi)))
}

fn recentre(x: &mut [[f64; 3]]) {
    let n = x.len() as f64;
    let mut c = [0.0; 3];
    for p in x.iter() {
        for k in 0..3 {
            c[k] += p[k];
        }
    }
    for p in x.iter_mut() {
        for k in 0..3 {
            p[k] -= c[k] / n;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn radius(x: &[f64; 3]) -> f64 {
        (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
    }

    /// Gauss-Legendre-free quadrature for the tests: composite Simpson in
    /// `t` with `r = t / (1 - t)` over [t0, t1], `n` (even) panels.
    fn simpson(f: impl Fn(f64) -> f64, t0: f64, t1: f64, n: usize) -> f64 {
        let h = (t1 - t0) / n as f64;
        let g = |t: f64| {
            let r = t / (1.0 - t);
            f(r) / ((1.0 - t) * (1.0 - t))
        };
        let mut s = g(t0) + g(t1);
        for k in 1..n {
            s += g(t0 + k as f64 * h) * if k % 2 == 1 { 4.0 } else { 2.0 };
        }
        s * h / 3.0
    }

    fn rho(r: f64) -> f64 {
        1.0 / (2.0 * PI * r * (1.0 + r).powi(3))
    }

    fn mass(r: f64) -> f64 {
        r * r / ((1.0 + r) * (1.0 + r))
    }

    #[test]
    fn sigma_r2_solves_the_jeans_equation() {
        // The independent answer: sigma_r^2 = (1 / rho) int_r^inf rho G M / r'^2 dr',
        // by quadrature; against the closed form (and its large-r branch).
        for &r in &[0.01, 0.1, 0.5, 1.0, 3.0, 10.0, 99.0, 101.0, 300.0, 1000.0] {
            let t0 = r / (1.0 + r);
            let integral = simpson(|x| rho(x) * mass(x) / (x * x), t0, 1.0 - 1e-9, 20_000);
            let q = integral / rho(r);
            let c = sigma_r2(r);
            // Simpson's error on 20000 panels plus the tail beyond
            // t = 1 - 1e-9 (r 1e9): measured below 1e-6 relative.
            assert!(
                (c / q - 1.0).abs() < 1e-5,
                "r {r}: closed form {c}, quadrature {q}"
            );
        }
    }

    #[test]
    fn distribution_function_gives_the_density() {
        // rho(r) = 4 pi int_0^v_esc v^2 f(psi - v^2/2) dv (Hernquist's f
        // integrates back to his density: an independent check of eq. 17).
        for &r in &[0.05f64, 0.3, 1.0, 4.0, 20.0] {
            let v_esc = (2.0 / (1.0 + r)).sqrt();
            let n = 20_000;
            let h = v_esc / n as f64;
            let mut s = 0.0;
            for k in 0..n {
                s += speed_density(r, (k as f64 + 0.5) * h) * h;
            }
            let got = 4.0 * PI * s;
            // Midpoint rule on a 1 / sqrt integrable end (f ~ E^(5/2) at
            // the escape end, smooth at 0): measured 1e-6 relative.
            assert!(
                (got / rho(r) - 1.0).abs() < 1e-4,
                "r {r}: {got} vs {}",
                rho(r)
            );
        }
    }

    #[test]
    fn hernquist_bad_parameters_are_named() {
        let bad = [
            Hernquist {
                n: 0,
                ..Hernquist::default()
            },
            Hernquist {
                mass: -1.0,
                ..Hernquist::default()
            },
            Hernquist {
                a: 0.0,
                ..Hernquist::default()
            },
            Hernquist {
                mass_fraction: 1.0,
                ..Hernquist::default()
            },
            Hernquist {
                eps: f64::NAN,
                ..Hernquist::default()
            },
        ];
        for (h, name) in bad.iter().zip(["n", "mass", "a", "mass_fraction", "eps"]) {
            let e = h.generate().unwrap_err().to_string();
            assert!(e.starts_with(&format!("parameter {name} =")), "{e}");
        }
    }

    #[test]
    fn hernquist_profile_virial_ratio_and_dispersions() {
        let h = Hernquist {
            n: 10_000,
            mass: 2.0,
            a: 0.5,
            mass_fraction: 0.99,
            g: 1.0,
            eps: 0.0,
            seed: 7,
        };
        let p = h.generate().unwrap();
        assert_eq!(p.len(), h.n);
        let n = p.len();
        let m_total: f64 = p.mass.iter().sum();
        assert!((m_total - 2.0 * 0.99).abs() < 1e-12);
        // Mass profile: KS distance of the radii from the truncated
        // M(r) / M(r_t). 1.63 / sqrt(N) is the 1 percent critical value.
        let mut r: Vec<f64> = p.pos.iter().map(|x| radius(x) / h.a).collect();
        r.sort_by(f64::total_cmp);
        let ks = r
            .iter()
            .enumerate()
            .map(|(i, &ri)| {
                let c = mass(ri) / 0.99;
                (c - i as f64 / n as f64)
                    .abs()
                    .max((c - (i + 1) as f64 / n as f64).abs())
            })
            .fold(0.0, f64::max);
        eprintln!(
            "Hernquist KS distance {ks:.5} (1% critical {:.5})",
            1.63 / (n as f64).sqrt()
        );
        assert!(ks < 1.63 / (n as f64).sqrt());
        // Virial ratio by direct summation of W (eps 0) against the
        // truncated model's expectation by quadrature: 2T = 3 int rho
        // sigma_r^2 dV and W = -int G M(r) rho 4 pi r dr over r < r_t (in
        // units G = M = a = 1; the ratio is scale-free).
        let rt = h.truncation_radius() / h.a;
        let tt = rt / (1.0 + rt);
        let two_t = simpson(
            |x| 3.0 * rho(x) * sigma_r2(x) * 4.0 * PI * x * x,
            1e-12,
            tt,
            20_000,
        );
        let w = simpson(|x| mass(x) * rho(x) * 4.0 * PI * x, 1e-12, tt, 20_000);
        let expected = two_t / w;
        let pot: Vec<f64> = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut s = 0.0;
                for j in 0..n {
                    if j != i {
                        let d = [0, 1, 2].map(|c| p.pos[i][c] - p.pos[j][c]);
                        s -= p.mass[j] / (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
                    }
                }
                s
            })
            .collect();
        let w_sum: f64 = 0.5 * (0..n).map(|i| p.mass[i] * pot[i]).sum::<f64>();
        let ke: Vec<f64> = (0..n)
            .map(|i| {
                let v = p.vel[i];
                0.5 * p.mass[i] * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2])
            })
            .collect();
        let t_sum: f64 = ke.iter().sum();
        let ratio = 2.0 * t_sum / -w_sum;
        // Sampling error of 2T / |W|: the standard error of T's sum of N
        // kinetic energies and of W's of N potential energies, combined.
        let rel_se = |v: &[f64]| {
            let mean = v.iter().sum::<f64>() / v.len() as f64;
            let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
            var.sqrt() / (mean.abs() * (v.len() as f64).sqrt())
        };
        let pe: Vec<f64> = (0..n).map(|i| p.mass[i] * pot[i]).collect();
        let se = (rel_se(&ke).powi(2) + rel_se(&pe).powi(2)).sqrt() * ratio;
        eprintln!(
            "Hernquist 2T/|W| {ratio:.5}, truncated model {expected:.5}, sampling error {se:.5}"
        );
        assert!((ratio - expected).abs() < 3.0 * se);
        // Dispersions in 10 equal-count radial bins: <v_r^2> against the
        // Jeans solution averaged over the bin's particles, within 4
        // standard errors; tangential <v_t^2> = 2 <v_r^2> (isotropy).
        let mut by_r: Vec<usize> = (0..n).collect();
        by_r.sort_by(|&i, &j| radius(&p.pos[i]).total_cmp(&radius(&p.pos[j])));
        let v2_unit = h.g * h.mass / h.a;
        for bin in by_r.chunks(n / 10) {
            let (mut vr2, mut vt2, mut jeans) = (Vec::new(), Vec::new(), 0.0);
            for &i in bin {
                let x = p.pos[i];
                let v = p.vel[i];
                let rr = radius(&x);
                let vr = (x[0] * v[0] + x[1] * v[1] + x[2] * v[2]) / rr;
                let v2 = v[0] * v[0] + v[1] * v[1] + v[2] * v[2];
                vr2.push(vr * vr / v2_unit);
                vt2.push((v2 - vr * vr) / v2_unit);
                jeans += sigma_r2(rr / h.a) / bin.len() as f64;
            }
            let stats = |v: &[f64]| {
                let mean = v.iter().sum::<f64>() / v.len() as f64;
                let var = v.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / v.len() as f64;
                (mean, (var / v.len() as f64).sqrt())
            };
            let (mr, er) = stats(&vr2);
            let (mt, et) = stats(&vt2);
            let r_mid = radius(&p.pos[bin[bin.len() / 2]]) / h.a;
            eprintln!(
                "r/a {r_mid:8.3}: <v_r^2> {mr:.5} +- {er:.5}, Jeans {jeans:.5}, <v_t^2>/2 {:.5}",
                mt / 2.0
            );
            assert!((mr - jeans).abs() < 4.0 * er, "r {r_mid}");
            assert!((mt / 2.0 - jeans).abs() < 4.0 * (et / 2.0), "r {r_mid}");
        }
    }

    #[test]
    fn hernquist_same_bits_on_any_thread_count() {
        let h = Hernquist {
            n: 2000,
            ..Hernquist::default()
        };
        let one = benzine_mdl::on_threads(1, || h.generate().unwrap());
        let two = benzine_mdl::on_threads(2, || h.generate().unwrap());
        assert_eq!(one, two);
        assert_ne!(one, Hernquist { seed: 2, ..h }.generate().unwrap());
    }
}
