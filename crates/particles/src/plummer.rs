//! Seeded generators of standard test distributions.
//!
//! [`plummer`] samples a Plummer (1911) sphere in virial equilibrium by the
//! method of Aarseth, Hénon & Wielen (1974): radii from the inverted
//! cumulative mass, speeds by rejection from the isotropic distribution
//! function f(E) ~ (-E)^(7/2). Units G = M = a = 1 unless scaled; the
//! crossing time is about 2 sqrt(2) in these units (virial radius 16 a/(3 pi)).

use crate::{Kind, Particles};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

/// A Plummer sphere of `n` equal-mass particles of total mass `total_mass`
/// and scale radius `a` (G = 1), softening `eps`, seeded by `seed`. Radii
/// beyond `r_max` = 10 a ... are resampled. The centre of mass and its
/// velocity are moved to the origin.
pub fn plummer(n: usize, total_mass: f64, a: f64, eps: f64, seed: u64) -> Particles {
    let mut rng = Pcg64::seed_from_u64(seed);
    let r_max = 10.0 * a;
    let m = total_mass / n as f64;
    let mut pos = Vec::with_capacity(n);
    let mut vel = Vec::with_capacity(n);
    for _ in 0..n {
        let r = loop {
            let x: f64 = rng.random_range(1e-10..1.0);
            let r = a / (x.powf(-2.0 / 3.0) - 1.0).sqrt();
            if r <= r_max {
                break r;
            }
        };
        let dir = unit_vector(&mut rng);
        pos.push([r * dir[0], r * dir[1], r * dir[2]]);
        // q = v / v_escape, sampled from q^2 (1 - q^2)^(7/2) by rejection.
        let q = loop {
            let q: f64 = rng.random();
            let y: f64 = rng.random_range(0.0..0.1);
            if y < q * q * (1.0 - q * q).powf(3.5) {
                break q;
            }
        };
        let v_esc = (2.0 * total_mass / (r * r + a * a).sqrt()).sqrt();
        let v = q * v_esc;
        let dir = unit_vector(&mut rng);
        vel.push([v * dir[0], v * dir[1], v * dir[2]]);
    }
    recentre(&mut pos, &mut vel);
    let mut p = Particles::with_capacity(n);
    for i in 0..n {
        p.push(Kind::Dark, i as u64, pos[i], vel[i], m, eps);
    }
    p
}

/// `n` equal-mass particles uniform in the cube `[lo, lo + side)^3`, at
/// rest, total mass `total_mass`, softening `eps`, seeded.
pub fn uniform_cube(
    n: usize,
    total_mass: f64,
    lo: f64,
    side: f64,
    eps: f64,
    seed: u64,
) -> Particles {
    let mut rng = Pcg64::seed_from_u64(seed);
    let m = total_mass / n as f64;
    let mut p = Particles::with_capacity(n);
    for i in 0..n {
        let x = [
            lo + side * rng.random::<f64>(),
            lo + side * rng.random::<f64>(),
            lo + side * rng.random::<f64>(),
        ];
        p.push(Kind::Dark, i as u64, x, [0.0; 3], m, eps);
    }
    p
}

fn unit_vector(rng: &mut Pcg64) -> [f64; 3] {
    let z: f64 = rng.random_range(-1.0..1.0);
    let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
    let s = (1.0 - z * z).sqrt();
    [s * phi.cos(), s * phi.sin(), z]
}

fn recentre(pos: &mut [[f64; 3]], vel: &mut [[f64; 3]]) {
    let n = pos.len().max(1) as f64;
    for arr in [pos, vel] {
        let mut c = [0.0; 3];
        for x in arr.iter() {
            for d in 0..3 {
                c[d] += x[d];
            }
        }
        for x in arr.iter_mut() {
            for d in 0..3 {
                x[d] -= c[d] / n;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn plummer_half_mass_radius_and_virial_ratio() {
        let p = plummer(20_000, 1.0, 1.0, 0.0, 1);
        let mut r: Vec<f64> = p
            .pos
            .iter()
            .map(|x| (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt())
            .collect();
        r.sort_by(f64::total_cmp);
        // Half-mass radius of a Plummer sphere: a / sqrt(2^(2/3) - 1) = 1.3048 a
        // (slightly less here because of the truncation at 10 a).
        let rh = r[r.len() / 2];
        assert!((rh - 1.3048).abs() < 0.05, "half-mass radius {rh}");
        // Kinetic energy 3 pi / 64 G M^2 / a = 0.1473 for the untruncated model.
        let ke: f64 = p
            .vel
            .iter()
            .zip(&p.mass)
            .map(|(v, m)| 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]))
            .sum();
        assert!((ke - 0.1473).abs() < 0.01, "kinetic energy {ke}");
    }

    #[test]
    fn seeded_generators_repeat() {
        assert_eq!(
            plummer(100, 1.0, 1.0, 0.0, 5),
            plummer(100, 1.0, 1.0, 0.0, 5)
        );
        assert_ne!(
            plummer(100, 1.0, 1.0, 0.0, 5),
            plummer(100, 1.0, 1.0, 0.0, 6)
        );
    }
}
