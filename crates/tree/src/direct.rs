//! The O(N^2) direct-summation reference for gravity, with the same
//! softened pair kernel as the tree ([`crate::softening::p2p`] with the
//! pairwise softening [`crate::softening::pair_eps`]).
//!
//! Invariants:
//! - the potential and acceleration of particle `i` exclude `j == i`
//!   entirely (no softened self-potential), as GASOLINE's `direct` program
//!   does for its reference `direct.pot`/`direct.acc` files;
//! - each row sums its sources in index order in `f64`, and rows are
//!   independent, so the bits do not depend on the number of rayon threads;
//! - `g` (the gravitational constant in code units) multiplies the sums
//!   once at the end.
//!
//! Units: positions and softenings in one length unit and frame (comoving
//! or physical, as the caller decides), masses in code mass units; the
//! potential comes out in `g` × mass / length and the acceleration in `g` ×
//! mass / length^2.

use crate::softening::{p2p, pair_eps};
use rayon::prelude::*;

/// Potential and acceleration at `x` (softening `eps_x`) from all sources
/// except index `skip`, summed in index order (G = 1).
#[inline]
fn row(
    x: [f64; 3],
    eps_x: f64,
    skip: Option<usize>,
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
) -> ([f64; 3], f64) {
    let mut acc = [0.0; 3];
    let mut pot = 0.0;
    for (j, ((p, &m), &e)) in pos.iter().zip(mass).zip(eps).enumerate() {
        if Some(j) == skip {
            continue;
        }
        let dx = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
        let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
        let (phi, g) = p2p(r2, m, pair_eps(eps_x, e));
        pot += phi;
        for a in 0..3 {
            acc[a] -= g * dx[a];
        }
    }
    (acc, pot)
}

fn check_lengths(what: &str, pos: &[[f64; 3]], mass: &[f64], eps: &[f64]) {
    assert!(
        pos.len() == mass.len() && pos.len() == eps.len(),
        "{what}: pos, mass and eps have lengths {}, {} and {}",
        pos.len(),
        mass.len(),
        eps.len()
    );
}

/// Direct-summation gravity on every particle: returns `(acc, pot)`, one
/// entry per particle, with `pot[i] = g sum_(j != i) phi(r_ij, m_j,
/// eps_ij)` and `acc[i] = -g sum_(j != i) g_ij (x_i - x_j)`, the kernel of
/// [`p2p`] with `eps_ij` from [`pair_eps`].
///
/// Self-interaction is excluded for every softening (the potential has no
/// `-7/5 m_i/eps_i` self term). Distinct particles at the same position
/// interact through the softened kernel's finite centre value, or not at
/// all if their pair softening is zero. Parallel over `i` with rayon; the
/// result does not depend on the thread count.
///
/// # Panics
///
/// If `pos`, `mass` and `eps` differ in length (a caller's bug, not bad
/// input).
#[must_use]
pub fn direct_gravity(
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    g: f64,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    check_lengths("direct_gravity", pos, mass, eps);
    let rows: Vec<usize> = (0..pos.len()).collect();
    direct_gravity_rows(&rows, pos, mass, eps, g)
}

/// The rows `rows` of [`direct_gravity`] (bit for bit the same values), for
/// checking a subset of particles against the full sum over all sources.
///
/// # Panics
///
/// If `pos`, `mass` and `eps` differ in length, or a row index is out of
/// range (a caller's bug, not bad input).
#[must_use]
pub fn direct_gravity_rows(
    rows: &[usize],
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    g: f64,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    check_lengths("direct_gravity_rows", pos, mass, eps);
    if let Some(&bad) = rows.iter().find(|&&i| i >= pos.len()) {
        panic!(
            "direct_gravity_rows: row {bad} out of range for {} particles",
            pos.len()
        );
    }
    let out: Vec<([f64; 3], f64)> = rows
        .par_iter()
        .map(|&i| {
            let (a, p) = row(pos[i], eps[i], Some(i), pos, mass, eps);
            (a.map(|v| g * v), g * p)
        })
        .collect();
    out.into_iter().unzip()
}

/// Direct-summation gravity at arbitrary field points `targets` with
/// softenings `eps_target`, from all sources (`pos`, `mass`, `eps`):
/// returns `(acc, pot)` per target.
///
/// No source is skipped: a source at exactly a target's position contributes
/// the softened kernel's centre value (`-7/5 m/eps` to the potential, zero
/// force), or nothing if the pair softening is zero. To evaluate particles
/// that are themselves sources without their self term, use
/// [`direct_gravity_rows`].
///
/// # Panics
///
/// If `targets` and `eps_target`, or `pos`, `mass` and `eps`, differ in
/// length (a caller's bug, not bad input).
#[must_use]
pub fn direct_gravity_at(
    targets: &[[f64; 3]],
    eps_target: &[f64],
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    g: f64,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    check_lengths("direct_gravity_at", pos, mass, eps);
    assert_eq!(
        targets.len(),
        eps_target.len(),
        "direct_gravity_at: targets and eps_target lengths differ"
    );
    let out: Vec<([f64; 3], f64)> = targets
        .par_iter()
        .zip(eps_target)
        .map(|(&x, &e)| {
            let (a, p) = row(x, e, None, pos, mass, eps);
            (a.map(|v| g * v), g * p)
        })
        .collect();
    out.into_iter().unzip()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn three_bodies_by_hand() {
        // Masses 1, 2, 3 at (0,0,0), (1,0,0), (0,2,0); G = 2, eps = 0.
        let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 2.0, 0.0]];
        let mass = [1.0, 2.0, 3.0];
        let (acc, pot) = direct_gravity(&pos, &mass, &[0.0; 3], 2.0);
        let s5 = 5.0f64.sqrt();
        // r01 = 1, r02 = 2, r12 = sqrt 5.
        let pot_want = [
            -2.0 * (2.0 / 1.0 + 3.0 / 2.0),
            -2.0 * (1.0 / 1.0 + 3.0 / s5),
            -2.0 * (1.0 / 2.0 + 2.0 / s5),
        ];
        // a_i = G sum_j m_j (x_j - x_i) / r^3.
        let c = 2.0 / (5.0 * s5);
        let acc_want = [
            [2.0 * 2.0, 2.0 * 3.0 * 2.0 / 8.0, 0.0],
            [-2.0 - 3.0 * c, 3.0 * c * 2.0, 0.0],
            [2.0 * c, 2.0 * -2.0 / 8.0 + 2.0 * c * -2.0, 0.0],
        ];
        for i in 0..3 {
            assert!(
                (pot[i] - pot_want[i]).abs() < 1e-15 * pot_want[i].abs(),
                "pot {i}: {pot:?}"
            );
            for a in 0..3 {
                assert!(
                    (acc[i][a] - acc_want[i][a]).abs() < 1e-15 * 8.0,
                    "acc {i}: {acc:?} vs {acc_want:?}"
                );
            }
        }
        // Momentum: sum m a = 0.
        for a in 0..3 {
            let f: f64 = mass.iter().zip(&acc).map(|(m, ai)| m * ai[a]).sum();
            assert!(f.abs() < 1e-14, "net force {f}");
        }
    }

    #[test]
    fn softened_pair_excludes_self_and_matches_rows_and_at() {
        let pos = [[0.0, 0.0, 0.0], [0.3, 0.1, -0.2], [2.0, 1.0, 0.5]];
        let mass = [1.0, 0.5, 2.0];
        let eps = [0.2, 0.4, 0.1];
        let (acc, pot) = direct_gravity(&pos, &mass, &eps, 1.0);
        // Particle 0: pair with 1 softened (r = 0.374 < eps_01 * 2 = 0.6),
        // with 2 Newtonian; no self term.
        let (p1, g1) = p2p(0.14, 0.5, 0.3);
        let (p2, g2) = p2p(5.25, 2.0, 0.15);
        // r2 = 0.14 and 5.25 are a rounding away from the summed squares:
        // a few ulps of the result.
        let (pw, aw) = (p1 + p2, g1 * 0.3 + g2 * 2.0);
        assert!((pot[0] - pw).abs() < 1e-14 * pw.abs(), "{} vs {pw}", pot[0]);
        assert!(
            (acc[0][0] - aw).abs() < 1e-14 * aw.abs(),
            "{} vs {aw}",
            acc[0][0]
        );
        let (ar, pr) = direct_gravity_rows(&[2, 0], &pos, &mass, &eps, 1.0);
        assert_eq!((ar[0], pr[0]), (acc[2], pot[2]));
        assert_eq!((ar[1], pr[1]), (acc[0], pot[0]));
        // At a particle's own position, _at includes its -7/5 m/eps centre.
        let (_, pa) = direct_gravity_at(&[pos[0]], &[eps[0]], &pos, &mass, &eps, 1.0);
        assert!((pa[0] - (pot[0] - 1.4 * mass[0] / eps[0])).abs() < 1e-14);
    }

    #[test]
    fn bits_do_not_depend_on_thread_count() {
        let n = 500;
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|i| {
                let t = i as f64;
                [
                    (t * 0.37).sin(),
                    (t * 0.91).cos(),
                    (t * 0.13).sin() * (t * 0.07).cos(),
                ]
            })
            .collect();
        let mass = vec![1.0 / n as f64; n];
        let eps = vec![0.01; n];
        let run =
            |threads| benzine_mdl::on_threads(threads, || direct_gravity(&pos, &mass, &eps, 1.0));
        assert_eq!(run(1), run(3));
    }

    /// Reads a Tipsy standard (big-endian) file of dark particles only.
    fn read_tipsy_dark(bytes: &[u8]) -> (Vec<[f64; 3]>, Vec<f64>) {
        let be_i32 = |o: usize| i32::from_be_bytes(bytes[o..o + 4].try_into().unwrap());
        let be_f32 = |o: usize| f64::from(f32::from_be_bytes(bytes[o..o + 4].try_into().unwrap()));
        let (nbodies, nsph, ndark, nstar) = (be_i32(8), be_i32(16), be_i32(20), be_i32(24));
        assert!(
            nsph == 0 && nstar == 0 && ndark == nbodies,
            "not a dark-only file"
        );
        let n = ndark as usize;
        assert_eq!(bytes.len(), 32 + 36 * n, "Tipsy file length");
        let mut pos = Vec::with_capacity(n);
        let mut mass = Vec::with_capacity(n);
        for i in 0..n {
            let o = 32 + 36 * i;
            mass.push(be_f32(o));
            pos.push([be_f32(o + 4), be_f32(o + 8), be_f32(o + 12)]);
        }
        (pos, mass)
    }

    /// A Tipsy ASCII array: a count, then the values.
    fn read_ascii_array(text: &str) -> (usize, Vec<f64>) {
        let mut it = text.split_whitespace();
        let n = it.next().unwrap().parse().unwrap();
        (n, it.map(|s| s.parse().unwrap()).collect())
    }

    /// GASOLINE's own direct-sum forces for a 30,000-particle cosmological
    /// subsample, eps = 0, G = 1, on every 100th particle.
    #[test]
    fn matches_gasoline_reference_direct_forces() {
        // The skip (outside CI, without the data) is recorded; see
        // benzine_testdata.
        let (Some(snap), Some(acc_txt), Some(pot_txt)) = (
            benzine_testdata::reference("gasoline-tests/forces/lambs.00200_subsamp_30K"),
            benzine_testdata::reference("gasoline-tests/forces/np/direct.acc"),
            benzine_testdata::reference("gasoline-tests/forces/np/direct.pot"),
        ) else {
            return;
        };
        let read = |p| std::fs::read(p).unwrap();
        let (snap, acc_txt, pot_txt) = (read(snap), read(acc_txt), read(pot_txt));
        let (pos, mass) = read_tipsy_dark(&snap);
        let n = pos.len();
        let (na, acc_ref) = read_ascii_array(std::str::from_utf8(&acc_txt).unwrap());
        let (np, pot_ref) = read_ascii_array(std::str::from_utf8(&pot_txt).unwrap());
        assert!(na == n && np == n && acc_ref.len() == 3 * n && pot_ref.len() == n);
        let rows: Vec<usize> = (0..n).step_by(100).collect();
        let eps = vec![0.0; n];
        let (acc, pot) = direct_gravity_rows(&rows, &pos, &mass, &eps, 1.0);
        let (mut worst_a, mut worst_p, mut rms_a) = (0.0f64, 0.0f64, 0.0);
        for (k, &i) in rows.iter().enumerate() {
            let want = [acc_ref[i], acc_ref[n + i], acc_ref[2 * n + i]];
            let d = [
                acc[k][0] - want[0],
                acc[k][1] - want[1],
                acc[k][2] - want[2],
            ];
            let ea = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
                / (want[0] * want[0] + want[1] * want[1] + want[2] * want[2]).sqrt();
            let ep = ((pot[k] - pot_ref[i]) / pot_ref[i]).abs();
            worst_a = worst_a.max(ea);
            worst_p = worst_p.max(ep);
            rms_a += ea * ea;
        }
        rms_a = (rms_a / rows.len() as f64).sqrt();
        eprintln!(
            "vs GASOLINE direct ({} rows): force rel err max {worst_a:.3e} rms {rms_a:.3e}; pot rel err max {worst_p:.3e}",
            rows.len()
        );
        // Both codes start from the same f32 positions (exact in f64) and
        // sum in double; the reference is printed with 17 significant
        // digits. What remains is summation order: ~1e-16 sqrt(N) times the
        // force sum's cancellation (|sum| / sum |terms|, >= 1e-3 here), so
        // ~1e-11 at worst. Measured: 1.8e-14 (force), 1.4e-14 (potential).
        // This is far tighter than the 1e-5 a single-precision reference
        // would allow, and catches any change of sign, G or self-term rule.
        assert!(worst_a < 1e-11, "force error {worst_a}");
        assert!(worst_p < 1e-11, "potential error {worst_p}");
    }
}
