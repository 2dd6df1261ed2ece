//! Linear growth of matter perturbations in a Friedmann–Lemaître
//! background of matter, curvature and a cosmological constant (no
//! radiation), and the second-order (2LPT) growth.
//!
//! # Equations
//!
//! With `E(a) = H(a) / H0 = sqrt(Om a^-3 + Ok a^-2 + OL)`, `Ok = 1 - Om - OL`,
//! the growing mode of `delta'' + 2 H delta' = 4 pi G rho_m delta` is
//! (Heath 1977, MNRAS 179, 351, eq. 11; Peebles 1980, eq. 10.12)
//!
//! ```text
//! D(a) ∝ (5 Om / 2) E(a) int_0^a da' / (a' E(a'))^3 ,
//! ```
//!
//! which is exact for this background (it holds for any mix of matter,
//! curvature and Lambda, not for other dark energy or radiation). The
//! integral is taken in `u = sqrt(a')`, where its integrand
//! `2 u^4 (Om + Ok u^2 + OL u^6)^(-3/2)` is smooth, by composite
//! Gauss–Legendre quadrature (16 panels of 16 points: exact to round-off
//! for these analytic integrands). [`Background::growth`] is normalised to
//! `D(1) = 1`.
//!
//! The growth rate follows from differentiating the integral:
//! `f = dln D / dln a = dln E / dln a + 1 / (a^2 E^3 I(a))`.
//!
//! Second order (2LPT): `D2 ≈ -(3/7) D^2 Om(a)^(-1/143)` and
//! `f2 = dln D2 / dln a ≈ 2 Om(a)^(6/11)` (Bouchet, Colombi, Hivon &
//! Juszkiewicz 1995, A&A 296, 575, eqs. 18 and 20, fits for flat and open
//! models accurate to better than a percent in D2's correction; the EdS
//! values are exact).

use crate::error::IcError;
use crate::quad::{gauss_legendre, integrate};

/// A matter + curvature + Lambda background, density parameters today.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Background {
    /// Matter density parameter today, `Omega_m`.
    pub omega_m: f64,
    /// Cosmological-constant density parameter today, `Omega_Lambda`.
    pub omega_lambda: f64,
}

impl Background {
    /// Checks the parameters: `omega_m > 0`, both finite, and `E(a)^2 > 0`
    /// for `a` in (0, 1] (no bounce or recollapse before today).
    pub fn new(omega_m: f64, omega_lambda: f64) -> Result<Background, IcError> {
        if !(omega_m.is_finite() && omega_m > 0.0) {
            return Err(IcError::param(
                "omega_m",
                omega_m,
                "must be a positive number",
            ));
        }
        if !omega_lambda.is_finite() {
            return Err(IcError::param(
                "omega_lambda",
                omega_lambda,
                "must be a finite number",
            ));
        }
        let b = Background {
            omega_m,
            omega_lambda,
        };
        for i in 1..=1000 {
            let a = i as f64 / 1000.0;
            if b.e2(a) <= 0.0 {
                return Err(IcError::param(
                    "omega_lambda",
                    omega_lambda,
                    format!("H(a)^2 <= 0 at a = {a} with omega_m = {omega_m}"),
                ));
            }
        }
        Ok(b)
    }

    /// Curvature parameter `1 - Omega_m - Omega_Lambda`.
    pub fn omega_k(&self) -> f64 {
        1.0 - self.omega_m - self.omega_lambda
    }

    fn e2(&self, a: f64) -> f64 {
        self.omega_m / (a * a * a) + self.omega_k() / (a * a) + self.omega_lambda
    }

    /// `E(a) = H(a) / H0`.
    pub fn e(&self, a: f64) -> f64 {
        self.e2(a).sqrt()
    }

    /// `Omega_m(a) = Om a^-3 / E(a)^2`.
    pub fn omega_m_at(&self, a: f64) -> f64 {
        self.omega_m / (a * a * a * self.e2(a))
    }

    /// `I(a) = int_0^a da' / (a' E(a'))^3`.
    fn integral(&self, a: f64) -> f64 {
        let (om, ok, ol) = (self.omega_m, self.omega_k(), self.omega_lambda);
        let rule = gauss_legendre(16);
        integrate(
            |u| {
                let u2 = u * u;
                2.0 * u2 * u2 / (om + ok * u2 + ol * u2 * u2 * u2).powf(1.5)
            },
            0.0,
            a.sqrt(),
            16,
            &rule,
        )
    }

    /// The growing mode without normalisation, `(5 Om / 2) E(a) I(a)`,
    /// which tends to `a` as `a -> 0`.
    pub fn growth_unnormalised(&self, a: f64) -> f64 {
        2.5 * self.omega_m * self.e(a) * self.integral(a)
    }

    /// Linear growth factor `D(a)`, normalised to `D(1) = 1`.
    pub fn growth(&self, a: f64) -> f64 {
        self.growth_unnormalised(a) / self.growth_unnormalised(1.0)
    }

    /// Linear growth rate `f = dln D / dln a`.
    pub fn growth_rate(&self, a: f64) -> f64 {
        let e2 = self.e2(a);
        let dln_e =
            (-3.0 * self.omega_m / (a * a * a) - 2.0 * self.omega_k() / (a * a)) / (2.0 * e2);
        dln_e + 1.0 / (a * a * e2 * e2.sqrt() * self.integral(a))
    }

    /// Second-order growth factor `D2 ≈ -(3/7) D^2 Om(a)^(-1/143)` (with
    /// `D` normalised to 1 today; Bouchet et al. 1995).
    pub fn growth2(&self, a: f64) -> f64 {
        let d = self.growth(a);
        -3.0 / 7.0 * d * d * self.omega_m_at(a).powf(-1.0 / 143.0)
    }

    /// Second-order growth rate `f2 ≈ 2 Om(a)^(6/11)` (Bouchet et al.
    /// 1995).
    pub fn growth_rate2(&self, a: f64) -> f64 {
        2.0 * self.omega_m_at(a).powf(6.0 / 11.0)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn einstein_de_sitter_is_a() {
        let b = Background::new(1.0, 0.0).unwrap();
        for a in [0.01, 0.1, 0.5, 1.0] {
            // D = a and f = 1 exactly in EdS; quadrature to round-off.
            assert!((b.growth(a) - a).abs() < 1e-14 * a);
            assert!((b.growth_rate(a) - 1.0).abs() < 1e-13);
        }
    }

    #[test]
    fn open_universe_closed_form() {
        // Om < 1, OL = 0 (Peebles 1980, eq. 11.16): with x = (1/Om - 1) a,
        // D ∝ 1 + 3/x + 3 sqrt(1 + x) / x^(3/2) ln(sqrt(1 + x) - sqrt(x)).
        let om = 0.3;
        let b = Background::new(om, 0.0).unwrap();
        let d = |a: f64| {
            let x: f64 = (1.0 / om - 1.0) * a;
            1.0 + 3.0 / x
                + 3.0 * (1.0 + x).sqrt() / x.powf(1.5) * ((1.0 + x).sqrt() - x.sqrt()).ln()
        };
        for a in [0.2, 0.5, 0.8] {
            let exact = d(a) / d(1.0);
            // The closed form cancels ~3 digits at x ~ 0.5: 1e-11.
            assert!(
                (b.growth(a) - exact).abs() < 1e-11,
                "{a}: {} vs {exact}",
                b.growth(a)
            );
        }
    }

    #[test]
    fn rejects_bad_parameters() {
        assert!(Background::new(0.0, 0.7).is_err());
        assert!(Background::new(f64::NAN, 0.7).is_err());
        let e = Background::new(0.1, 3.0).unwrap_err().to_string();
        assert!(e.contains("omega_lambda"), "{e}");
    }
}
