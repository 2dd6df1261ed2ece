//! GASOLINE's cubic-spline softened pair interaction.
//!
//! The softened potential of a point mass `m` is the exact potential of the
//! M4 cubic-spline density of total mass `m` with compact support `2 eps`
//! (Monaghan & Lattanzio 1985; used for softening by Hernquist & Katz 1989,
//! eq. 2.19-2.22, and by PKDGRAV/GASOLINE). With `u = r / eps` and `G = 1`:
//!
//! ```text
//! rho(r)  = m / (pi eps^3) * (1 - 3/2 u^2 + 3/4 u^3)          0 <= u < 1
//!         = m / (pi eps^3) * (2 - u)^3 / 4                     1 <= u < 2
//!         = 0                                                  u >= 2
//!
//! phi(r)  = -(m/eps) * (7/5 - 2/3 u^2 + 3/10 u^4 - 1/10 u^5)            0 <= u < 1
//!         = -(m/eps) * (-1/(15u) + 8/5 - 4/3 u^2 + u^3
//!                       - 3/10 u^4 + 1/30 u^5)                          1 <= u < 2
//!         = -m / r                                                      u >= 2
//!
//! g(r)    = (1/r) dphi/dr, so that the acceleration is -g dx, dx = x_i - x_j:
//!         = (m/eps^3) * (4/3 - 6/5 u^2 + 1/2 u^3)                       0 <= u < 1
//!         = (m/r^3) * (-1/15 + 8/3 u^3 - 3 u^4 + 6/5 u^5 - 1/6 u^6)     1 <= u < 2
//!         = m / r^3                                                     u >= 2
//! ```
//!
//! `g r^3 = M(<r)` is the enclosed mass, which reaches `m` at `u = 2`, so the
//! interaction is exactly Newtonian beyond `2 eps`; `phi` and `g` are
//! continuous with continuous first derivatives at `u = 1` and `u = 2`, and
//! `phi(0) = -7/5 m/eps`, `g(0) = 4/3 m/eps^3`. The tests check all of these,
//! and that `4 pi r^2 rho = dM/dr` with the M4 density above.
//!
//! Invariants: the functions are pure, `G = 1` (the caller scales), and a
//! pair `(i, j)` uses the symmetric softening [`pair_eps`], so the forces
//! `m_i a_i` and `m_j a_j` of a pair are exactly opposite.
//!
//! Units: any consistent set; `r2` and `eps` in the same length frame
//! (comoving or physical, as the caller decides), `m` a mass.

/// The softening length used between particles `i` and `j`: the arithmetic
/// mean `(eps_i + eps_j) / 2` (as GASOLINE does), so the kernel's compact
/// support is `eps_i + eps_j`.
///
/// Because the rule is symmetric in `i` and `j`, both particles of a pair see
/// the same kernel and the pair forces are antisymmetric
/// (`m_i a_i = -m_j a_j`), which conserves momentum. Same length unit and
/// frame as the inputs.
#[inline]
#[must_use]
pub fn pair_eps(eps_i: f64, eps_j: f64) -> f64 {
    0.5 * (eps_i + eps_j)
}

/// The softened potential and force factor of a point mass `m_j` at squared
/// distance `r2` with (pairwise) softening `eps` (G = 1).
///
/// Returns `(phi, g)`: `phi` is the potential at distance `sqrt(r2)` (mass /
/// length), and `g` is such that the acceleration of the field point is
/// `-g * dx` with `dx = x_i - x_j` (mass / length^3); Newtonian `g = m/r^3`.
///
/// - `eps == 0`: plain Newtonian;
/// - `r2 >= 4 eps^2`: plain Newtonian, evaluated by the same instructions as
///   the `eps == 0` case (the bits do not depend on `eps` there);
/// - `r2 == 0, eps > 0`: `phi = -7/5 m/eps`, `g = 4/3 m/eps^3` (finite);
/// - `r2 == 0, eps == 0`: `(0, 0)`, so a particle's interaction with itself
///   (or with an exactly coincident unsoftened particle) adds nothing.
///
/// Inputs must be finite with `r2 >= 0` and `eps >= 0` (checked in debug
/// builds only: this is the innermost loop of the tree walk).
///
/// Cost: the Newtonian path is one sqrt, one division and 4 multiplies; the
/// softened path adds one division (`1/eps`) and a degree-6 polynomial.
#[inline]
#[must_use]
pub fn p2p(r2: f64, m_j: f64, eps: f64) -> (f64, f64) {
    debug_assert!(r2 >= 0.0 && eps >= 0.0, "p2p: r2 = {r2}, eps = {eps}");
    // A select, not a branch: r2 = 0 only for self-pairs, where the
    // unsoftened result must be zero rather than infinite.
    let rinv = if r2 > 0.0 { 1.0 / r2.sqrt() } else { 0.0 };
    // Most pairs in a tree walk are beyond the kernel's support, so this
    // branch is well predicted; it also covers eps == 0 for every r2.
    if r2 >= 4.0 * eps * eps {
        let mr = m_j * rinv;
        return (-mr, mr * rinv * rinv);
    }
    softened(r2, rinv, m_j, eps)
}

/// [`p2p`] without branches, for vectorised loops: both the Newtonian and
/// the softened values are computed and the right one selected, so the
/// result is bit for bit that of [`p2p`] (the same expressions, evaluated in
/// the same order) at the cost of always evaluating the kernel polynomial.
// Always inlined: the tree walk's lane loops vectorise only with the
// kernel's body inside them.
#[inline(always)]
#[must_use]
pub fn p2p_select(r2: f64, m_j: f64, eps: f64) -> (f64, f64) {
    let rinv = if r2 > 0.0 { 1.0 / r2.sqrt() } else { 0.0 };
    let mr = m_j * rinv;
    let newton = (-mr, mr * rinv * rinv);
    // With eps = 0 every pair is Newtonian; a dummy 1 keeps the unused
    // softened branch finite.
    let soft_eps = if eps > 0.0 { eps } else { 1.0 };
    let epsinv = 1.0 / soft_eps;
    let r = r2 * rinv;
    let u = r * epsinv;
    let u2 = u * u;
    let me = m_j * epsinv;
    let inner_phi = -me * (7.0 / 5.0 + u2 * (-2.0 / 3.0 + u2 * (3.0 / 10.0 - u * (1.0 / 10.0))));
    let inner_g = me * epsinv * epsinv * (4.0 / 3.0 + u2 * (-6.0 / 5.0 + u * 0.5));
    let u3 = u2 * u;
    let outer_phi = m_j * rinv * (1.0 / 15.0)
        - me * (8.0 / 5.0 + u2 * (-4.0 / 3.0 + u * (1.0 + u * (-3.0 / 10.0 + u * (1.0 / 30.0)))));
    let outer_g = m_j
        * rinv
        * rinv
        * rinv
        * (-1.0 / 15.0 + u3 * (8.0 / 3.0 + u * (-3.0 + u * (6.0 / 5.0 - u * (1.0 / 6.0)))));
    let soft = if u < 1.0 {
        (inner_phi, inner_g)
    } else {
        (outer_phi, outer_g)
    };
    if r2 >= 4.0 * eps * eps { newton } else { soft }
}

/// The `r < 2 eps` part of [`p2p`]; `eps > 0` here, and `rinv = 1/r` (or 0
/// at `r = 0`).
#[inline]
fn softened(r2: f64, rinv: f64, m: f64, eps: f64) -> (f64, f64) {
    let epsinv = 1.0 / eps;
    let r = r2 * rinv;
    let u = r * epsinv;
    let u2 = u * u;
    let me = m * epsinv;
    if u < 1.0 {
        let phi = -me * (7.0 / 5.0 + u2 * (-2.0 / 3.0 + u2 * (3.0 / 10.0 - u * (1.0 / 10.0))));
        let g = me * epsinv * epsinv * (4.0 / 3.0 + u2 * (-6.0 / 5.0 + u * 0.5));
        (phi, g)
    } else {
        // Here r >= eps > 0, so rinv is finite.
        let u3 = u2 * u;
        let phi = m * rinv * (1.0 / 15.0)
            - me * (8.0 / 5.0
                + u2 * (-4.0 / 3.0 + u * (1.0 + u * (-3.0 / 10.0 + u * (1.0 / 30.0)))));
        let g = m
            * rinv
            * rinv
            * rinv
            * (-1.0 / 15.0 + u3 * (8.0 / 3.0 + u * (-3.0 + u * (6.0 / 5.0 - u * (1.0 / 6.0)))));
        (phi, g)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn branchless_kernel_equals_p2p_bitwise() {
        let mut rng = Pcg64::seed_from_u64(99);
        for _ in 0..100_000 {
            let eps: f64 = if rng.random::<f64>() < 0.1 {
                0.0
            } else {
                rng.random_range(0.01..1.0)
            };
            let r: f64 = rng.random_range(0.0..3.0) * eps.max(0.1);
            let r2 = if rng.random::<f64>() < 0.01 {
                0.0
            } else {
                r * r
            };
            let m: f64 = rng.random_range(0.1..2.0);
            let (a, b) = (p2p(r2, m, eps), p2p_select(r2, m, eps));
            assert_eq!(a.0.to_bits(), b.0.to_bits(), "phi at r2 {r2} eps {eps}");
            assert_eq!(a.1.to_bits(), b.1.to_bits(), "g at r2 {r2} eps {eps}");
        }
    }
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    fn rel(a: f64, b: f64) -> f64 {
        (a - b).abs() / b.abs().max(f64::MIN_POSITIVE)
    }

    #[test]
    fn centre_values() {
        let (m, eps) = (2.5, 0.3);
        let (phi, g) = p2p(0.0, m, eps);
        // Exact rationals times m/eps: only the rounding of 7/5 etc. differs.
        assert!(rel(phi, -7.0 / 5.0 * m / eps) < 1e-15, "phi(0) = {phi}");
        assert!(rel(g, 4.0 / 3.0 * m / eps.powi(3)) < 1e-15, "g(0) = {g}");
        assert_eq!(p2p(0.0, m, 0.0), (0.0, 0.0));
    }

    #[test]
    fn newtonian_beyond_two_eps_and_for_zero_eps() {
        let mut rng = Pcg64::seed_from_u64(11);
        for _ in 0..1000 {
            let m: f64 = rng.random_range(0.1..10.0);
            let r: f64 = rng.random_range(1e-3..1e3);
            let r2 = r * r;
            let (pn, gn) = (-m / r, m / (r * r * r));
            let (p0, g0) = p2p(r2, m, 0.0);
            // Only the order of two roundings differs from the naive formula.
            assert!(rel(p0, pn) < 1e-15 && rel(g0, gn) < 1e-15, "r = {r}");
            // Any eps <= r/2 must take the Newtonian path bit for bit.
            let eps = 0.5 * r * rng.random_range(0.0..1.0);
            assert_eq!(p2p(r2, m, eps), (p0, g0), "r = {r}, eps = {eps}");
        }
        // The boundary itself, r = 2 eps exactly.
        let eps = 0.25;
        assert_eq!(p2p(0.25, 1.0, eps), p2p(0.25, 1.0, 0.0));
    }

    /// phi and g (hence dphi/dr = g r) are continuous across u = 1 and u = 2.
    #[test]
    fn continuity_at_u1_and_u2() {
        let (m, eps): (f64, f64) = (1.7, 0.4);
        for u0 in [1.0, 2.0] {
            let d = 1e-10;
            let lo = p2p((eps * u0 * (1.0 - d)).powi(2), m, eps);
            let hi = p2p((eps * u0 * (1.0 + d)).powi(2), m, eps);
            // The jump allowed is the slope times the 2e-10 step, O(1e-9)
            // relative, plus rounding of the cancelling polynomial terms.
            assert!(
                rel(lo.0, hi.0) < 1e-8,
                "phi jumps at u = {u0}: {lo:?} {hi:?}"
            );
            assert!(rel(lo.1, hi.1) < 1e-8, "g jumps at u = {u0}: {lo:?} {hi:?}");
            // Derivative of g (dg/dr) continuous too: one-sided differences.
            let h = 1e-5 * eps;
            let gl = |r: f64| p2p(r * r, m, eps).1;
            let r0 = eps * u0;
            let left = (gl(r0 - h) - gl(r0 - 2.0 * h)) / h;
            let right = (gl(r0 + 2.0 * h) - gl(r0 + h)) / h;
            // One-sided differences are O(h) = 1e-5 relative accurate.
            assert!(
                (left - right).abs() < 1e-4 * left.abs().max(gl(r0) / eps),
                "dg/dr jumps at u = {u0}: {left} {right}"
            );
        }
    }

    /// g r = dphi/dr, by central differences of phi.
    #[test]
    fn force_is_minus_gradient_of_potential() {
        let (m, eps) = (0.9, 0.2);
        for k in 1..60 {
            let r = 2.4 * eps * f64::from(k) / 60.0;
            let h = 1e-6 * eps;
            let phi = |r: f64| p2p(r * r, m, eps).0;
            let dphidr = (phi(r + h) - phi(r - h)) / (2.0 * h);
            let g = p2p(r * r, m, eps).1;
            // Central difference: O(h^2 phi''') ~ 1e-12 plus rounding
            // 1e-16 phi / h ~ 1e-10 relative.
            assert!(
                rel(g * r, dphidr) < 1e-8,
                "u = {}: {} vs {}",
                r / eps,
                g * r,
                dphidr
            );
        }
    }

    /// The potential is that of the M4 density: M(<r) = g r^3 and
    /// dM/dr = 4 pi r^2 rho(r), with rho the normalised cubic spline.
    #[test]
    fn potential_is_that_of_the_m4_spline_density() {
        let (m, eps) = (1.3, 0.5);
        let rho = |r: f64| {
            let u = r / eps;
            let w = if u < 1.0 {
                1.0 - 1.5 * u * u + 0.75 * u * u * u
            } else if u < 2.0 {
                0.25 * (2.0 - u).powi(3)
            } else {
                0.0
            };
            m / (std::f64::consts::PI * eps.powi(3)) * w
        };
        let mass = |r: f64| p2p(r * r, m, eps).1 * r * r * r;
        for k in 1..50 {
            let r = 2.2 * eps * f64::from(k) / 50.0;
            let h = 1e-5 * eps;
            let dm = (mass(r + h) - mass(r - h)) / (2.0 * h);
            let want = 4.0 * std::f64::consts::PI * r * r * rho(r);
            // Central differences, O(h^2) accurate; the density has a kink
            // in its second derivative only, so 1e-7 of m/eps is ample.
            assert!(
                (dm - want).abs() < 1e-7 * m / eps,
                "u = {}: {dm} vs {want}",
                r / eps
            );
        }
        assert!(rel(mass(2.0 * eps), m) < 1e-15);
    }

    #[test]
    fn pair_forces_are_antisymmetric() {
        let mut rng = Pcg64::seed_from_u64(5);
        for _ in 0..1000 {
            let (mi, mj): (f64, f64) = (rng.random_range(0.1..3.0), rng.random_range(0.1..3.0));
            let (ei, ej): (f64, f64) = (rng.random_range(0.0..0.5), rng.random_range(0.0..0.5));
            let dx: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
            assert_eq!(pair_eps(ei, ej), pair_eps(ej, ei));
            let eps = pair_eps(ei, ej);
            let (_, gi) = p2p(r2, mj, eps); // i feels j: a_i = -gi dx
            let (_, gj) = p2p(r2, mi, eps); // j feels i: a_j = +gj dx
            for d in dx {
                let fi = -mi * gi * d;
                let fj = mj * gj * d;
                // p2p is linear in m up to the rounding of two products.
                assert!((fi + fj).abs() <= 1e-15 * fi.abs(), "{fi} {fj}");
            }
        }
    }
}
