//! SPH smoothing kernels `W(r, h)` of compact support `2h`, normalised in
//! three dimensions (`integral W d^3x = 1`).
//!
//! - [`Kernel::CubicSpline`]: the M4 cubic spline (Monaghan & Lattanzio
//!   1985), GASOLINE's classic kernel; `q = r / h`:
//!   `W = 1/(pi h^3) {1 - 3/2 q^2 + 3/4 q^3 (q < 1); 1/4 (2 - q)^3 (q < 2)}`.
//! - [`Kernel::WendlandC2`], [`Kernel::WendlandC4`]: Wendland's (1995)
//!   functions in the form of Dehnen & Aly (2012, table 1) with support
//!   `H = 2h`, `u = r / H`: `21/(2 pi H^3) (1 - u)^4 (1 + 4u)` and
//!   `495/(32 pi H^3) (1 - u)^6 (1 + 6u + 35/3 u^2)`. Wendland kernels do
//!   not suffer the pairing instability at large neighbour numbers
//!   (Dehnen & Aly 2012); C4 is GASOLINE2's build default.
//!
//! The pair loops use [`Kernel::w`] and [`Kernel::grad_r`] (`(1/r) dW/dr`,
//! so that `grad W = dx * grad_r`), both pure functions of plain values.

/// An SPH smoothing kernel with support `2h`.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Kernel {
    /// The M4 cubic spline (default; GASOLINE's classic kernel).
    #[default]
    CubicSpline,
    /// Wendland C2.
    WendlandC2,
    /// Wendland C4 (GASOLINE2's default).
    WendlandC4,
}

const C2_NORM: f64 = 21.0 / (2.0 * std::f64::consts::PI);
const C4_NORM: f64 = 495.0 / (32.0 * std::f64::consts::PI);

impl Kernel {
    /// The kernel named `name` (`m4` or `cubic_spline`, `wendland_c2`,
    /// `wendland_c4`), `None` for any other.
    #[must_use]
    pub fn from_name(name: &str) -> Option<Kernel> {
        match name {
            "m4" | "cubic_spline" => Some(Kernel::CubicSpline),
            "wendland_c2" | "c2" => Some(Kernel::WendlandC2),
            "wendland_c4" | "c4" => Some(Kernel::WendlandC4),
            _ => None,
        }
    }

    /// The kernel's name as the parameter file writes it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Kernel::CubicSpline => "m4",
            Kernel::WendlandC2 => "wendland_c2",
            Kernel::WendlandC4 => "wendland_c4",
        }
    }

    /// `W(r, h)`, inverse volume (length^-3 in the units of `r` and `h`);
    /// zero for `r >= 2h`.
    #[inline]
    #[must_use]
    pub fn w(self, r: f64, h: f64) -> f64 {
        self.w_ih(r, 1.0 / h)
    }

    /// [`Kernel::w`] from the inverse smoothing length `ih = 1 / h` (the
    /// same bits: pair loops compute `1 / h` once per particle).
    #[inline]
    #[must_use]
    pub fn w_ih(self, r: f64, ih: f64) -> f64 {
        let ih3 = ih * ih * ih;
        match self {
            Kernel::CubicSpline => {
                let q = r * ih;
                let s = if q < 1.0 {
                    1.0 - 1.5 * q * q + 0.75 * q * q * q
                } else if q < 2.0 {
                    let t = 2.0 - q;
                    0.25 * t * t * t
                } else {
                    0.0
                };
                std::f64::consts::FRAC_1_PI * ih3 * s
            }
            Kernel::WendlandC2 => {
                let u = 0.5 * r * ih;
                if u < 1.0 {
                    let t = 1.0 - u;
                    let t2 = t * t;
                    0.125 * C2_NORM * ih3 * t2 * t2 * (1.0 + 4.0 * u)
                } else {
                    0.0
                }
            }
            Kernel::WendlandC4 => {
                let u = 0.5 * r * ih;
                if u < 1.0 {
                    let t = 1.0 - u;
                    let t2 = t * t;
                    0.125 * C4_NORM * ih3 * t2 * t2 * t2 * (1.0 + 6.0 * u + 35.0 / 3.0 * u * u)
                } else {
                    0.0
                }
            }
        }
    }

    /// `(1/r) dW/dr (r, h)` (length^-5), so that `grad_i W(|x_i - x_j|, h)
    /// = (x_i - x_j) grad_r`; finite at `r = 0` (where the gradient itself
    /// vanishes), zero for `r >= 2h`.
    #[inline]
    #[must_use]
    pub fn grad_r(self, r: f64, h: f64) -> f64 {
        self.grad_r_ih(r, 1.0 / h)
    }

    /// [`Kernel::grad_r`] from `ih = 1 / h` (the same bits).
    #[inline]
    #[must_use]
    pub fn grad_r_ih(self, r: f64, ih: f64) -> f64 {
        let ih2 = ih * ih;
        let ih5 = ih2 * ih2 * ih;
        match self {
            Kernel::CubicSpline => {
                let q = r * ih;
                // (1/q) dW/dq of the shape, then / h^5 and the norm.
                let s = if q < 1.0 {
                    -3.0 + 2.25 * q
                } else if q < 2.0 {
                    let t = 2.0 - q;
                    -0.75 * t * t / q
                } else {
                    0.0
                };
                std::f64::consts::FRAC_1_PI * ih5 * s
            }
            Kernel::WendlandC2 => {
                let u = 0.5 * r * ih;
                if u < 1.0 {
                    // dW/dr = norm/H^4 (-20 u (1-u)^3); / r = / (u H).
                    let t = 1.0 - u;
                    -20.0 * C2_NORM * ih5 / 32.0 * t * t * t
                } else {
                    0.0
                }
            }
            Kernel::WendlandC4 => {
                let u = 0.5 * r * ih;
                if u < 1.0 {
                    // dW/dr = norm/H^4 (-56/3 u (1 + 5u) (1-u)^5).
                    let t = 1.0 - u;
                    let t2 = t * t;
                    -56.0 / 3.0 * C4_NORM * ih5 / 32.0 * (1.0 + 5.0 * u) * t2 * t2 * t
                } else {
                    0.0
                }
            }
        }
    }

    /// Dehnen & Aly's (2012, eq. 18 and table 1) correction of the self
    /// term of a gather density with `n` neighbours (the particle itself
    /// counted): the density is lowered by this fraction of `m_i W(0,
    /// h_i)`, which removes the Wendland kernels' systematic overestimate
    /// at finite neighbour numbers. `0.0294 (n/100)^-0.977` for C2,
    /// `0.01342 (n/100)^-1.579` for C4, none for M4. ChaNGa's Wendland
    /// build applies it (its `KERNEL(r2, nSmooth)`): its Evrard output's
    /// densities are the C4 gather sum with this term for `n = 32` (0.0811)
    /// to float precision (docs/sph.md, "The Evrard profile").
    #[must_use]
    pub fn self_correction(self, n: usize) -> f64 {
        let x = n as f64 / 100.0;
        match self {
            Kernel::CubicSpline => 0.0,
            Kernel::WendlandC2 => 0.0294 * x.powf(-0.977),
            Kernel::WendlandC4 => 0.01342 * x.powf(-1.579),
        }
    }

    /// `dW/dh (r, h)` at fixed `r` (length^-4): the change of the kernel
    /// with the smoothing length, `-(3 W + r dW/dr) / h`.
    #[inline]
    #[must_use]
    pub fn dw_dh(self, r: f64, h: f64) -> f64 {
        -(3.0 * self.w(r, h) + r * r * self.grad_r(r, h)) / h
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    const ALL: [Kernel; 3] = [Kernel::CubicSpline, Kernel::WendlandC2, Kernel::WendlandC4];

    /// `integral_0^2h 4 pi r^2 W dr` by composite Simpson on 20,000
    /// intervals: error far below 1e-10 for these piecewise polynomials
    /// (the M4 kink at q = 1 falls on a node).
    fn mass_within(k: Kernel, h: f64, r_max: f64) -> f64 {
        let n = 20_000;
        let dr = r_max / n as f64;
        let f = |r: f64| 4.0 * std::f64::consts::PI * r * r * k.w(r, h);
        let mut s = f(0.0) + f(r_max);
        for i in 1..n {
            s += if i % 2 == 1 { 4.0 } else { 2.0 } * f(i as f64 * dr);
        }
        s * dr / 3.0
    }

    #[test]
    fn normalised_with_support_2h() {
        for k in ALL {
            for h in [0.3, 1.0, 2.5] {
                let m = mass_within(k, h, 2.0 * h);
                assert!((m - 1.0).abs() < 1e-10, "{k:?} h {h}: {m}");
                assert_eq!(k.w(2.0 * h, h), 0.0);
                assert_eq!(k.w(2.0 * h * (1.0 + 1e-15), h), 0.0);
                assert_eq!(k.grad_r(2.0 * h, h), 0.0);
                // Positive inside the support, decreasing outwards.
                let mut last = f64::INFINITY;
                for i in 0..100 {
                    let r = 2.0 * h * i as f64 / 100.0;
                    let w = k.w(r, h);
                    assert!(w > 0.0 && w < last, "{k:?} at r {r}");
                    last = w;
                }
            }
        }
    }

    #[test]
    fn gradients_match_finite_differences() {
        for k in ALL {
            let h = 0.7;
            for i in 1..200 {
                let r = 2.0 * h * i as f64 / 200.0;
                let d = 1e-6 * h;
                let fd = (k.w(r + d, h) - k.w(r - d, h)) / (2.0 * d);
                let an = r * k.grad_r(r, h);
                // Central differences: O(d^2 W''') ~ 1e-12 relative to the
                // scale W(0)/h; the M4 kink at q = 1 is skipped.
                if (r / h - 1.0).abs() > 2e-6 {
                    let scale = k.w(0.0, h) / h;
                    assert!((fd - an).abs() < 1e-7 * scale, "{k:?} r {r}: {fd} vs {an}");
                }
                let dh = 1e-6 * h;
                let fdh = (k.w(r, h + dh) - k.w(r, h - dh)) / (2.0 * dh);
                if (r / h - 1.0).abs() > 2e-6 {
                    let scale = k.w(0.0, h) / h;
                    assert!(
                        (fdh - k.dw_dh(r, h)).abs() < 1e-7 * scale,
                        "{k:?} dW/dh r {r}"
                    );
                }
            }
        }
    }

    #[test]
    fn names_round_trip() {
        for k in ALL {
            assert_eq!(Kernel::from_name(k.name()), Some(k));
        }
        assert_eq!(Kernel::from_name("gaussian"), None);
    }
}
