//! Friedmann–Lemaître background cosmology: the expansion factor a(t), its
//! inverse t(a), and the drift and kick factors of the comoving KDK
//! leapfrog.
//!
//! # Equations
//!
//! With density parameters today (a = 1) for matter, radiation and the
//! cosmological constant, and curvature `omega_k = 1 - omega_matter -
//! omega_radiation - omega_lambda`, the Hubble rate is
//!
//! ```text
//! H(a) = H0 sqrt(Om a^-3 + Or a^-4 + Ok a^-2 + OL)
//! ```
//!
//! and `t(a) = int_0^a da' / (a' H(a'))`, `t = 0` at the big bang. The
//! comoving equations of motion follow from the Hamiltonian
//! `H = p^2 / (2 a^2) + phi / a` with the canonical momentum `p = a^2 dx/dt`
//! (per unit mass, comoving position x, `phi` the comoving peculiar
//! potential): `dx/dt = p / a^2`, `dp/dt = -grad phi / a`. A drift over
//! `[t1, t2]` moves x by `p * int dt / a^2` and a kick changes p by
//! `-grad phi * int dt / a`; both integrals are taken over a:
//!
//! ```text
//! drift = int_{a1}^{a2} da / (a^3 H) = int da / (H0 sqrt(Om a^3 + Or a^2 + Ok a^4 + OL a^6))
//! kick  = int_{a1}^{a2} da / (a^2 H) = int da / (H0 sqrt(Om a   + Or     + Ok a^2 + OL a^4))
//! ```
//!
//! (Quinn, Katz, Stadel & Lake 1997, "Time stepping N-body simulations",
//! sec. 4; the form GASOLINE's `csmComoveDriftFac` and `csmComoveKickFac`
//! evaluate).
//!
//! # Numerics
//!
//! `t(a)` has an integrable singularity of the derivative at `a = 0`
//! (`dt/da ~ sqrt(a)` for matter); with `a = u^2` it becomes
//! `t = int_0^{sqrt a} 2 u^3 du / (H0 sqrt(Or + Om u^2 + Ok u^4 + OL u^8))`,
//! whose integrand is analytic on `[0, sqrt a]`. Every integral is taken by
//! adaptive Gauss–Legendre quadrature (16 points per panel, a panel split
//! until its two halves agree with it to 1e-13 relative, which for these
//! analytic integrands leaves an error far below round-off), so the factors
//! are accurate to a few 1e-16 relative in their own right; `a(t)`
//! is a safeguarded Newton iteration on `t(a) = t` to the last bit or two.
//! What limits the drift and kick factors over a short interval is then
//! the representation of the times themselves (a relative error of
//! `1e-16 * t / (t2 - t1)`), about 1e-12 for a step of 1e-4 of the age.
//!
//! # Invariants
//!
//! A [`Cosmology`] is only built with `H0 > 0`, finite parameters, some
//! matter or radiation (so that a big bang exists) and `H(a)^2 > 0` up to
//! `a = 1`; the functions report an error where `H^2 <= 0` (a recollapse).
//!
//! # Code units
//!
//! GASOLINE's box units: comoving box side 1, G = 1, and
//! `H0 = sqrt(8 pi / 3)` ([`BOX_UNITS_HUBBLE0`]) so that the critical
//! density is 1 and a box holds mass `omega_matter`.

use crate::error::IntegrateError;
use crate::params::CosmologyParams;
use std::sync::OnceLock;

/// `H0` in GASOLINE's box units (G = 1, critical density 1):
/// `sqrt(8 pi / 3)`, code time^-1.
pub const BOX_UNITS_HUBBLE0: f64 = 2.894_405_018_233_070_5;

/// A Friedmann–Lemaître background.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cosmology {
    /// Matter density parameter today.
    pub omega_matter: f64,
    /// Cosmological-constant density parameter today.
    pub omega_lambda: f64,
    /// Radiation density parameter today.
    pub omega_radiation: f64,
    /// Curvature parameter, `1 - omega_matter - omega_radiation - omega_lambda`.
    pub omega_k: f64,
    /// Hubble constant today, code time^-1.
    pub hubble0: f64,
}

fn bad(reason: String) -> IntegrateError {
    IntegrateError::Cosmology { reason }
}

impl Cosmology {
    /// The cosmology with these density parameters today and Hubble constant
    /// `hubble0` (code time^-1); the curvature closes the sum to 1.
    pub fn new(
        omega_matter: f64,
        omega_lambda: f64,
        omega_radiation: f64,
        hubble0: f64,
    ) -> Result<Cosmology, IntegrateError> {
        for (name, v) in [
            ("omega_matter", omega_matter),
            ("omega_lambda", omega_lambda),
            ("omega_radiation", omega_radiation),
        ] {
            if !v.is_finite() {
                return Err(bad(format!("{name} = {v} is not finite")));
            }
        }
        if omega_matter < 0.0 || omega_radiation < 0.0 {
            return Err(bad(format!(
                "omega_matter = {omega_matter} and omega_radiation = {omega_radiation} must not be negative"
            )));
        }
        if omega_matter + omega_radiation <= 0.0 {
            return Err(bad(
                "a comoving run needs matter or radiation (omega_matter + omega_radiation > 0): \
                 without them there is no big bang to count time from"
                    .into(),
            ));
        }
        if !(hubble0.is_finite() && hubble0 > 0.0) {
            return Err(bad(format!(
                "hubble0 = {hubble0} must be positive (GASOLINE's box units: sqrt(8 pi / 3) = {BOX_UNITS_HUBBLE0})"
            )));
        }
        let c = Cosmology {
            omega_matter,
            omega_lambda,
            omega_radiation,
            omega_k: 1.0 - omega_matter - omega_lambda - omega_radiation,
            hubble0,
        };
        // H^2 a^4 is a polynomial in a, 1 at a = 1; sample it finely below
        // (a bounce would leave t(a) undefined).
        for k in 1..=1000 {
            let a = k as f64 / 1000.0;
            if c.e2a4(a) <= 0.0 {
                return Err(bad(format!(
                    "H(a)^2 <= 0 at a = {a}, between a = 0 and today: \
                     this universe bounces instead of starting in a big bang"
                )));
            }
        }
        Ok(c)
    }

    /// Einstein–de Sitter (omega_matter = 1) with Hubble constant `hubble0`.
    pub fn einstein_de_sitter(hubble0: f64) -> Result<Cosmology, IntegrateError> {
        Cosmology::new(1.0, 0.0, 0.0, hubble0)
    }

    /// The cosmology of a `[cosmology]` parameter table.
    pub fn from_params(p: &CosmologyParams) -> Result<Cosmology, IntegrateError> {
        Cosmology::new(p.omega_matter, p.omega_lambda, p.omega_radiation, p.hubble0)
    }

    /// `(H(a) / H0)^2 a^4 = Or + Om a + Ok a^2 + OL a^4`.
    #[inline]
    fn e2a4(&self, a: f64) -> f64 {
        self.omega_radiation
            + a * (self.omega_matter + a * (self.omega_k + a * a * self.omega_lambda))
    }

    /// The Hubble rate H(a), code time^-1.
    pub fn hubble(&self, a: f64) -> f64 {
        self.hubble0 * self.e2a4(a).sqrt() / (a * a)
    }

    fn check_range(&self, a: f64) -> Result<(), IntegrateError> {
        if !(a.is_finite() && a > 0.0) {
            return Err(bad(format!(
                "expansion factor a = {a} must be positive and finite"
            )));
        }
        // Beyond a = 1 only a negative Lambda with little else could turn H
        // negative; check the end point and a few points on the way.
        if a > 1.0 {
            for k in 0..=64 {
                let x = 1.0 + (a - 1.0) * k as f64 / 64.0;
                if self.e2a4(x) <= 0.0 {
                    return Err(bad(format!(
                        "H(a)^2 <= 0 at a = {x}: the universe has recollapsed before a = {a}"
                    )));
                }
            }
        }
        Ok(())
    }

    /// Cosmic time t(a) since the big bang, code time units.
    pub fn time_of(&self, a: f64) -> Result<f64, IntegrateError> {
        self.check_range(a)?;
        Ok(self.time_unchecked(a))
    }

    fn time_unchecked(&self, a: f64) -> f64 {
        let (om, or, ok, ol) = (
            self.omega_matter,
            self.omega_radiation,
            self.omega_k,
            self.omega_lambda,
        );
        let f = |u: f64| {
            let u2 = u * u;
            let q = or + u2 * (om + u2 * (ok + u2 * u2 * ol));
            2.0 * u2 * u / q.sqrt()
        };
        integrate(f, 0.0, a.sqrt()) / self.hubble0
    }

    /// The expansion factor a(t) at cosmic time `t` (code time), by a
    /// safeguarded Newton iteration on t(a) = t.
    pub fn expansion_at(&self, t: f64) -> Result<f64, IntegrateError> {
        if !(t.is_finite() && t > 0.0) {
            return Err(bad(format!(
                "cosmic time t = {t} must be positive and finite"
            )));
        }
        // Bracket: t(a) is increasing while H > 0.
        let mut lo = 0.0_f64;
        let mut hi = 1.0_f64;
        while self.time_unchecked(hi) < t {
            lo = hi;
            hi *= 2.0;
            if hi > 1e12 {
                return Err(bad(format!("cosmic time t = {t} lies beyond a = 1e12")));
            }
            self.check_range(hi)?;
        }
        // Start from the matter-dominated guess a = (3/2 H0 sqrt(Om) t)^(2/3),
        // kept inside the bracket.
        let guess = (1.5 * self.hubble0 * self.omega_matter.max(1e-300).sqrt() * t).powf(2.0 / 3.0);
        let mut a = if guess > lo && guess < hi {
            guess
        } else {
            0.5 * (lo + hi)
        };
        for _ in 0..200 {
            let r = self.time_unchecked(a) - t;
            if r > 0.0 {
                hi = a;
            } else {
                lo = a;
            }
            // dt/da = 1 / (a H) = a / (H0 sqrt(e2a4)).
            let dtda = a / (self.hubble0 * self.e2a4(a).sqrt());
            let mut next = a - r / dtda;
            if !(next > lo && next < hi) {
                next = 0.5 * (lo + hi);
            }
            if (next - a).abs() <= 2.0 * f64::EPSILON * a || next == lo || next == hi {
                return Ok(next);
            }
            a = next;
        }
        Ok(a)
    }

    /// The drift factor `int dt / a^2` from `t1` to `t2` (code time), as
    /// `int da / (a^3 H)` between a(t1) and a(t2).
    pub fn drift_factor(&self, t1: f64, t2: f64) -> Result<f64, IntegrateError> {
        let (a1, a2) = (self.expansion_at(t1)?, self.expansion_at(t2)?);
        Ok(self.drift_factor_between(a1, a2))
    }

    /// The kick factor `int dt / a` from `t1` to `t2` (code time), as
    /// `int da / (a^2 H)` between a(t1) and a(t2).
    pub fn kick_factor(&self, t1: f64, t2: f64) -> Result<f64, IntegrateError> {
        let (a1, a2) = (self.expansion_at(t1)?, self.expansion_at(t2)?);
        Ok(self.kick_factor_between(a1, a2))
    }

    /// `int_{a1}^{a2} da / (a^3 H)` (both expansion factors positive).
    pub fn drift_factor_between(&self, a1: f64, a2: f64) -> f64 {
        let f = |a: f64| {
            let q = a
                * a
                * (self.omega_radiation
                    + a * (self.omega_matter + a * (self.omega_k + a * a * self.omega_lambda)));
            1.0 / q.sqrt()
        };
        integrate(f, a1, a2) / self.hubble0
    }

    /// `int_{a1}^{a2} da / (a^2 H)` (both expansion factors positive).
    pub fn kick_factor_between(&self, a1: f64, a2: f64) -> f64 {
        let f = |a: f64| 1.0 / self.e2a4(a).sqrt();
        integrate(f, a1, a2) / self.hubble0
    }
}

/// The redshift z of expansion factor `a`: `1 / a - 1`.
pub fn redshift(a: f64) -> f64 {
    1.0 / a - 1.0
}

/// The expansion factor of redshift `z`: `1 / (1 + z)`.
pub fn expansion_of_redshift(z: f64) -> f64 {
    1.0 / (1.0 + z)
}

/// The frame a run integrates in: physical (a = 1, drift and kick factors
/// equal to the time interval) or comoving in a [`Cosmology`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Frame {
    /// Physical coordinates, a = 1.
    Physical,
    /// Comoving coordinates and canonical momenta in this background.
    Comoving(Cosmology),
}

impl Frame {
    /// The expansion factor at time `t` (1 in the physical frame).
    pub fn expansion_at(&self, t: f64) -> Result<f64, IntegrateError> {
        match self {
            Frame::Physical => Ok(1.0),
            Frame::Comoving(c) => c.expansion_at(t),
        }
    }

    /// `int dt / a^2` over `[t1, t2]` (`t2 - t1` in the physical frame).
    pub fn drift_factor(&self, t1: f64, t2: f64) -> Result<f64, IntegrateError> {
        match self {
            Frame::Physical => Ok(t2 - t1),
            Frame::Comoving(c) => c.drift_factor(t1, t2),
        }
    }

    /// `int dt / a` over `[t1, t2]` (`t2 - t1` in the physical frame).
    pub fn kick_factor(&self, t1: f64, t2: f64) -> Result<f64, IntegrateError> {
        match self {
            Frame::Physical => Ok(t2 - t1),
            Frame::Comoving(c) => c.kick_factor(t1, t2),
        }
    }

    /// Whether the frame is comoving.
    pub fn is_comoving(&self) -> bool {
        matches!(self, Frame::Comoving(_))
    }
}

/// Nodes and weights of 16-point Gauss–Legendre quadrature on [-1, 1],
/// found once by Newton's iteration on P_16.
fn gauss_legendre() -> &'static [(f64, f64)] {
    static RULE: OnceLock<Vec<(f64, f64)>> = OnceLock::new();
    RULE.get_or_init(|| legendre_rule(16))
}

/// The n-point Gauss–Legendre rule: nodes are the roots of P_n, weights
/// `2 / ((1 - x^2) P_n'(x)^2)`.
fn legendre_rule(n: usize) -> Vec<(f64, f64)> {
    let mut rule = Vec::with_capacity(n);
    for i in 0..n {
        // Tricomi's initial guess for the i-th root.
        let mut x = (std::f64::consts::PI * (i as f64 + 0.75) / (n as f64 + 0.5)).cos();
        let mut dp = 0.0;
        for _ in 0..100 {
            let (p, d) = legendre(n, x);
            dp = d;
            let dx = p / d;
            x -= dx;
            if dx.abs() < 1e-17 {
                break;
            }
        }
        let (_, d) = legendre(n, x);
        if d != 0.0 {
            dp = d;
        }
        rule.push((x, 2.0 / ((1.0 - x * x) * dp * dp)));
    }
    rule
}

/// P_n(x) and P_n'(x) by the three-term recurrence.
fn legendre(n: usize, x: f64) -> (f64, f64) {
    let (mut p0, mut p1) = (1.0, x);
    for k in 2..=n {
        let k = k as f64;
        let p2 = ((2.0 * k - 1.0) * x * p1 - (k - 1.0) * p0) / k;
        p0 = p1;
        p1 = p2;
    }
    let d = n as f64 * (x * p1 - p0) / (x * x - 1.0);
    (p1, d)
}

fn panel<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64) -> f64 {
    let h = 0.5 * (b - a);
    let m = 0.5 * (a + b);
    let mut s = 0.0;
    for &(x, w) in gauss_legendre() {
        s += w * f(m + h * x);
    }
    s * h
}

fn adaptive<F: Fn(f64) -> f64>(f: &F, a: f64, b: f64, whole: f64, tol: f64, depth: u32) -> f64 {
    let m = 0.5 * (a + b);
    let left = panel(f, a, m);
    let right = panel(f, m, b);
    let both = left + right;
    // A difference at the level of the sums' own round-off says nothing
    // more: accept it (the floor keeps round-off from driving the
    // recursion to full depth).
    let floor = 32.0 * f64::EPSILON * (left.abs() + right.abs());
    if (both - whole).abs() <= tol.max(floor) || depth == 0 || m <= a || m >= b {
        return both;
    }
    adaptive(f, a, m, left, 0.5 * tol, depth - 1) + adaptive(f, m, b, right, 0.5 * tol, depth - 1)
}

/// `int_a^b f`, for f smooth on [a, b], to round-off (adaptive 16-point
/// Gauss–Legendre).
///
/// A panel is accepted when its two halves agree with it to 1e-13 of the
/// whole integral (halved per level). For an analytic integrand the error
/// of the halves' sum is then smaller than their difference by about
/// 2^32 (the rule's order 32), so what remains is round-off.
pub(crate) fn integrate<F: Fn(f64) -> f64>(f: F, a: f64, b: f64) -> f64 {
    if a == b {
        return 0.0;
    }
    let whole = panel(&f, a, b);
    adaptive(&f, a, b, whole, 1e-13 * whole.abs(), 30)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The box units' H0 is sqrt(8 pi / 3) (until 2026-12-20 the constant
    /// read 2.8944054030, 1.3e-7 too high).
    #[test]
    fn box_units_hubble0_is_sqrt_8_pi_over_3() {
        let exact = (8.0 * std::f64::consts::PI / 3.0).sqrt();
        assert!((BOX_UNITS_HUBBLE0 - exact).abs() <= f64::EPSILON * exact);
    }

    #[test]
    fn gauss_legendre_is_exact_for_polynomials_to_degree_31() {
        // An n-point rule integrates x^k exactly for k <= 2n - 1; the
        // 16-point sums should then match 2/(k+1) to round-off (1e-15).
        let rule = legendre_rule(16);
        for k in 0..32 {
            let s: f64 = rule.iter().map(|&(x, w)| w * x.powi(k)).sum();
            let exact = if k % 2 == 0 {
                2.0 / (k as f64 + 1.0)
            } else {
                0.0
            };
            assert!((s - exact).abs() < 1e-15, "x^{k}: {s} vs {exact}");
        }
    }

    #[test]
    fn einstein_de_sitter_closed_forms() {
        // a = (t / t0)^(2/3), t0 = 2 / (3 H0): drift
        // 3 t0^(4/3) (t1^(-1/3) - t2^(-1/3)), kick 3 t0^(2/3) (t2^(1/3) - t1^(1/3)).
        let h0 = BOX_UNITS_HUBBLE0;
        let c = Cosmology::einstein_de_sitter(h0).unwrap();
        let t0 = 2.0 / (3.0 * h0);
        for a in [1e-3, 0.02, 0.5, 1.0, 3.0] {
            let t = c.time_of(a).unwrap();
            let exact = t0 * a.powf(1.5);
            // Quadrature to 2e-16 plus the pow's own rounding: 1e-14.
            assert!(
                ((t - exact) / exact).abs() < 1e-14,
                "t({a}) = {t} vs {exact}"
            );
            let back = c.expansion_at(exact).unwrap();
            assert!(((back - a) / a).abs() < 1e-14, "a(t({a})) = {back}");
        }
        let (t1, t2) = (0.01 * t0, 0.0125 * t0);
        let d = c.drift_factor(t1, t2).unwrap();
        let k = c.kick_factor(t1, t2).unwrap();
        let d_exact = 3.0 * t0.powf(4.0 / 3.0) * (t1.powf(-1.0 / 3.0) - t2.powf(-1.0 / 3.0));
        let k_exact = 3.0 * t0.powf(2.0 / 3.0) * (t2.powf(1.0 / 3.0) - t1.powf(1.0 / 3.0));
        // The interval is a quarter of t1: the closed forms themselves lose
        // ~4 bits to cancellation, so 1e-13 relative.
        assert!(
            ((d - d_exact) / d_exact).abs() < 1e-13,
            "drift {d} vs {d_exact}"
        );
        assert!(
            ((k - k_exact) / k_exact).abs() < 1e-13,
            "kick {k} vs {k_exact}"
        );
    }

    #[test]
    fn bad_cosmologies_are_errors() {
        assert!(Cosmology::new(1.0, 0.0, 0.0, 0.0).is_err());
        assert!(Cosmology::new(0.0, 1.0, 0.0, 1.0).is_err());
        assert!(Cosmology::new(f64::NAN, 0.0, 0.0, 1.0).is_err());
        // Om = 0.1, OL = 2: H^2 < 0 near a = 0.3, a bounce, no big bang.
        assert!(Cosmology::new(0.1, 2.0, 0.0, 1.0).is_err());
        // Om = 3, OL = -1: fine today, recollapsed before a = 1.5.
        let closed = Cosmology::new(3.0, -1.0, 0.0, 1.0).unwrap();
        assert!(closed.time_of(1.2).is_ok() && closed.time_of(1.5).is_err());
        let c = Cosmology::einstein_de_sitter(1.0).unwrap();
        assert!(c.expansion_at(-1.0).is_err() && c.time_of(0.0).is_err());
    }

    #[test]
    fn physical_frame_factors_are_the_interval() {
        assert_eq!(Frame::Physical.drift_factor(1.0, 1.5).unwrap(), 0.5);
        assert_eq!(Frame::Physical.kick_factor(1.0, 1.25).unwrap(), 0.25);
        assert_eq!(Frame::Physical.expansion_at(7.0).unwrap(), 1.0);
    }
}
