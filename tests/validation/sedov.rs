//! The Sedov-Taylor point explosion: the similarity solution, its constant
//! xi0, and an estimator of the shock radius from particles.
//!
//! A energy E released at a point of a cold uniform gas of density rho0
//! drives a strong spherical shock at `R(t) = xi0 (E t^2 / rho0)^(1/5)`
//! (Sedov 1959, ch. IV; Taylor 1950). Behind it, with `lambda = r / R` and
//! `Rdot = 2R / (5t)`, the flow is self-similar:
//! `rho = rho0 G(lambda)`, `v = Rdot V(lambda)`, `p = rho0 Rdot^2 P(lambda)`.
//! Mass, momentum and entropy conservation become (derived here from the
//! Euler equations; `' = d/dlambda`):
//!
//! ```text
//! (V - lambda) G' + G V' + 2 G V / lambda = 0
//! (V - lambda) V' + P' / G = (3/2) V
//! (V - lambda) (P'/P - gamma G'/G) = 3
//! ```
//!
//! with the strong-shock jump at `lambda = 1`: `G = (gamma+1)/(gamma-1)`,
//! `V = P = 2/(gamma+1)`. [`SedovSolution::new`] integrates them inward
//! by RK4 in `s = ln lambda` to `lambda = 1e-4`, together with the energy
//! integral `I = int_0^1 (G V^2 / 2 + P / (gamma - 1)) lambda^2 dlambda`,
//! and `E = (16 pi / 25) rho0 R^5 t^-2 I` gives `xi0 = (25 / (16 pi I))^(1/5)`.
//! For gamma = 5/3 this gives 1.15167 (the value issue 17 quotes: this is
//! its independent check), for gamma = 1.4 1.0328 (Taylor's 1.033).
//!
//! Invariants checked: the swept-up mass is all inside the shock,
//! `3 int_0^1 G lambda^2 dlambda = 1`, to 1e-9 (measured 7e-14).
//!
//! The front from particles: [`front_estimate`] bins the densities in
//! radius and takes the mean of the density peak's radius and the radius
//! where the density falls halfway from the peak to the ambient value.
//! On the exact profile sampled on particles it recovers R within 1
//! percent (0.7 percent worst); on the exact profile smoothed by an SPH
//! kernel (what an SPH density converges to), within 1 percent for
//! h / R <= 0.1, where the peak alone is 4 percent inside and the halfway
//! point alone 4 percent outside.

use benzine_particles::{Kind, Particles};

/// xi0 for gamma = 5/3 as issue 17 quotes it (and as this module's
/// integration reproduces to 6 digits, `xi0_for_gamma_5_3`).
pub const SEDOV_XI0_5_3: f64 = 1.15167;

/// The Sedov-Taylor shock radius `xi0 (E t^2 / rho0)^(1/5)` for gamma 5/3
/// (code units: `e` energy, `rho0` ambient density, `t` time since the
/// explosion).
pub fn sedov_radius(e: f64, rho0: f64, t: f64) -> f64 {
    SEDOV_XI0_5_3 * (e * t * t / rho0).powf(0.2)
}

/// The similarity solution for one gamma, tabulated from `lambda = 1`
/// (the shock) inward.
#[derive(Clone, Debug)]
pub struct SedovSolution {
    /// `R = xi0 (E t^2 / rho0)^(1/5)`.
    pub xi0: f64,
    /// The energy integral I.
    pub energy_integral: f64,
    /// `3 int_0^1 G lambda^2 dlambda`, the swept mass over that of the
    /// sphere of ambient gas: 1 in the exact solution.
    pub mass_integral: f64,
    /// `ln lambda` of the table, from 0 down, uniformly spaced.
    s: Vec<f64>,
    /// G, V, P at each `s`.
    y: Vec<[f64; 3]>,
}

/// `d(G, V, P)/d lambda` of the similarity equations (module doc).
fn derivatives(l: f64, y: [f64; 3], gamma: f64) -> [f64; 3] {
    let [g, v, p] = y;
    let w = v - l;
    let dv = (1.5 * v * g * w - 3.0 * p + 2.0 * gamma * p * v / l) / (g * w * w - gamma * p);
    let div = dv + 2.0 * v / l;
    [-g * div / w, dv, p * (3.0 - gamma * div) / w]
}

/// RK4 in `s = ln lambda` of `(G, V, P, I_energy, I_mass)`, where the
/// integrals accumulate `int lambda^3 (...) ds`.
fn rhs(s: f64, z: [f64; 5], gamma: f64) -> [f64; 5] {
    let l = s.exp();
    let d = derivatives(l, [z[0], z[1], z[2]], gamma);
    let l3 = l * l * l;
    [
        l * d[0],
        l * d[1],
        l * d[2],
        l3 * (0.5 * z[0] * z[1] * z[1] + z[2] / (gamma - 1.0)),
        l3 * z[0],
    ]
}

impl SedovSolution {
    /// Integrate the similarity solution for `gamma` (1 < gamma < 3).
    pub fn new(gamma: f64) -> SedovSolution {
        assert!(gamma > 1.0 && gamma < 3.0, "gamma {gamma}");
        // 1e-4 in ln lambda: RK4's error ~ h^4 = 1e-16 per unit length,
        // and the solution is smooth in s (power laws at small lambda).
        let h = -1e-4;
        let s_end = (1e-4f64).ln();
        let steps = (s_end / h).ceil() as usize;
        let g1 = gamma + 1.0;
        let mut z = [g1 / (gamma - 1.0), 2.0 / g1, 2.0 / g1, 0.0, 0.0];
        let mut s = 0.0;
        let mut table_s = Vec::with_capacity(steps + 1);
        let mut table_y = Vec::with_capacity(steps + 1);
        table_s.push(s);
        table_y.push([z[0], z[1], z[2]]);
        let add = |a: [f64; 5], b: [f64; 5], k: f64| -> [f64; 5] {
            [
                a[0] + k * b[0],
                a[1] + k * b[1],
                a[2] + k * b[2],
                a[3] + k * b[3],
                a[4] + k * b[4],
            ]
        };
        for _ in 0..steps {
            let k1 = rhs(s, z, gamma);
            let k2 = rhs(s + 0.5 * h, add(z, k1, 0.5 * h), gamma);
            let k3 = rhs(s + 0.5 * h, add(z, k2, 0.5 * h), gamma);
            let k4 = rhs(s + h, add(z, k3, h), gamma);
            for c in 0..5 {
                z[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
            }
            s += h;
            table_s.push(s);
            table_y.push([z[0], z[1], z[2]]);
        }
        // Integrated from lambda = 1 down: the integrals come out negative.
        // The part below lambda = 1e-4 is ~ P(0) 1e-12 / 3, negligible.
        let energy_integral = -z[3];
        let mass_integral = -3.0 * z[4];
        SedovSolution {
            xi0: (25.0 / (16.0 * std::f64::consts::PI * energy_integral)).powf(0.2),
            energy_integral,
            mass_integral,
            s: table_s,
            y: table_y,
        }
    }

    /// `(G, V, P)` at `lambda = r / R` in (0, 1] by linear interpolation
    /// in `ln lambda`; below the table's 1e-4 the innermost values.
    pub fn at(&self, lambda: f64) -> [f64; 3] {
        assert!(lambda > 0.0 && lambda <= 1.0, "lambda {lambda}");
        let s = lambda.ln();
        let h = self.s[1] - self.s[0];
        let x = s / h;
        let k = x.floor() as usize;
        if k + 1 >= self.s.len() {
            return *self.y.last().unwrap();
        }
        let f = x - k as f64;
        let (a, b) = (self.y[k], self.y[k + 1]);
        [0, 1, 2].map(|c| a[c] + f * (b[c] - a[c]))
    }

    /// Density at radius `r` of a blast of radius `r_shock` in gas of
    /// density `rho0`: `rho0 G(r / R)` inside, `rho0` outside.
    pub fn density(&self, r: f64, r_shock: f64, rho0: f64) -> f64 {
        if r >= r_shock {
            rho0
        } else if r <= 0.0 {
            rho0 * self.y.last().unwrap()[0]
        } else {
            rho0 * self.at(r / r_shock)[0]
        }
    }
}

/// Two estimates of the shock radius from binned particle densities, and
/// their mean, the recommended one ([`FrontEstimate::radius`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FrontEstimate {
    /// Radius of the density maximum: the vertex of the parabola through
    /// the bin of highest mean density and its two neighbours, kept within
    /// that bin (code length).
    pub peak: f64,
    /// Where the bin means, going outward from the peak, first fall below
    /// halfway between the peak's and the ambient density, linearly
    /// interpolated between bin centres (code length).
    pub half: f64,
    /// The peak's mean density.
    pub peak_density: f64,
}

impl FrontEstimate {
    /// `(peak + half) / 2`, the estimate for SPH output. When the shock is
    /// smeared over a kernel of smoothing length h, the peak moves inside
    /// (2 to 4 percent of R, as the thin shell's density is spread both
    /// ways) and the halfway point outside (by about 0.2 to 0.45 h): the
    /// mean stays within 1 percent of R for h / R up to 0.12, where either
    /// alone is off by 4 percent (`front_radius_on_a_kernel_smoothed_profile`
    /// has the table). On a sharp jump (the exact profile) `half` is the
    /// better one: the peak then sits in the bin or two inside the jump,
    /// so the mean is low by about half a bin or more.
    pub fn radius(&self) -> f64 {
        0.5 * (self.peak + self.half)
    }
}

/// Estimate the shock front from particle radii `r` and densities `rho`
/// in radial bins `bin` wide from 0 (bins with no particle skipped), in
/// gas of ambient density `rho_ambient`; see [`FrontEstimate`].
///
/// # Panics
/// If the arrays differ in length or no bin outside the peak falls below
/// halfway.
pub fn front_estimate(r: &[f64], rho: &[f64], bin: f64, rho_ambient: f64) -> FrontEstimate {
    assert_eq!(r.len(), rho.len());
    let r_max = r.iter().fold(0.0f64, |m, &v| m.max(v));
    let nb = (r_max / bin).floor() as usize + 1;
    let mut sum = vec![(0.0f64, 0usize); nb];
    for (&ri, &di) in r.iter().zip(rho) {
        let k = ((ri / bin) as usize).min(nb - 1);
        sum[k].0 += di;
        sum[k].1 += 1;
    }
    let bins: Vec<(f64, f64)> = sum
        .iter()
        .enumerate()
        .filter(|(_, (_, n))| *n > 0)
        .map(|(k, (s, n))| ((k as f64 + 0.5) * bin, s / *n as f64))
        .collect();
    let peak = (0..bins.len())
        .max_by(|&a, &b| bins[a].1.total_cmp(&bins[b].1))
        .expect("particles");
    let level = 0.5 * (bins[peak].1 + rho_ambient);
    let mut r_peak = bins[peak].0;
    if peak > 0 && peak + 1 < bins.len() {
        // Vertex of the parabola through three points (x_i, y_i).
        let [(x0, y0), (x1, y1), (x2, y2)] = [bins[peak - 1], bins[peak], bins[peak + 1]];
        let num = (x1 - x0).powi(2) * (y1 - y2) - (x1 - x2).powi(2) * (y1 - y0);
        let den = (x1 - x0) * (y1 - y2) - (x1 - x2) * (y1 - y0);
        if den != 0.0 {
            r_peak = (x1 - 0.5 * num / den).clamp(x1 - 0.5 * bin, x1 + 0.5 * bin);
        }
    }
    for k in peak..bins.len() - 1 {
        let (r0, d0) = bins[k];
        let (r1, d1) = bins[k + 1];
        if d1 < level {
            return FrontEstimate {
                peak: r_peak,
                half: r0 + (r1 - r0) * (d0 - level) / (d0 - d1),
                peak_density: bins[peak].1,
            };
        }
    }
    panic!(
        "no crossing of {level} outside the peak at r = {}",
        bins[peak].0
    );
}

/// The recommended shock radius, [`FrontEstimate::radius`] of
/// [`front_estimate`].
pub fn front_radius(r: &[f64], rho: &[f64], bin: f64, rho_ambient: f64) -> f64 {
    front_estimate(r, rho, bin, rho_ambient).radius()
}

/// [`front_estimate`] of the gas of `particles` about `centre` (positions
/// relative to it, periodic with `box_size` if given), with `gas.rho`.
pub fn front_estimate_of(
    particles: &Particles,
    centre: [f64; 3],
    box_size: Option<f64>,
    bin: f64,
    rho_ambient: f64,
) -> FrontEstimate {
    let g = particles.gas.as_ref().expect("gas");
    let mut r = Vec::new();
    let mut rho = Vec::new();
    for i in 0..particles.len() {
        if particles.kind[i] != Kind::Gas {
            continue;
        }
        let mut d2 = 0.0;
        for k in 0..3 {
            let mut d = particles.pos[i][k] - centre[k];
            if let Some(l) = box_size {
                d -= l * (d / l).round();
            }
            d2 += d * d;
        }
        r.push(d2.sqrt());
        rho.push(g.rho[i]);
    }
    front_estimate(&r, &rho, bin, rho_ambient)
}

/// `int_0^q w(x) x dx` of the M4 kernel's shape `w` (support 2).
fn m4_first_moment(q: f64) -> f64 {
    if q <= 0.0 {
        0.0
    } else if q < 1.0 {
        let q2 = q * q;
        0.5 * q2 - 0.375 * q2 * q2 + 0.15 * q2 * q2 * q
    } else if q < 2.0 {
        let q2 = q * q;
        0.275 + (q2 - q2 * q + 0.375 * q2 * q2 - 0.05 * q2 * q2 * q - 0.325)
    } else {
        0.35
    }
}

/// A spherically symmetric density `rho(r)` smoothed with the M4 kernel of
/// smoothing length `h` (support 2h) in three dimensions, at radius `r`:
/// each shell r' contributes `rho(r') (2 pi r' / r) int_{|r-r'|}^{r+r'}
/// W(s) s ds dr'`, the kernel averaged over the shell. What an SPH density
/// of a well-sampled profile converges to.
pub fn smoothed_radial(rho: &dyn Fn(f64) -> f64, r: f64, h: f64, kinks: &[f64]) -> f64 {
    assert!(r > 0.0 && h > 0.0);
    let (a, b) = ((r - 2.0 * h).max(0.0), r + 2.0 * h);
    let moment = |s: f64| m4_first_moment(s / h) / (std::f64::consts::PI * h);
    let f = |rp: f64| {
        let lo = (r - rp).abs();
        let hi = r + rp;
        rho(rp) * 2.0 * std::f64::consts::PI * rp / r * (moment(hi) - moment(lo))
    };
    // Piecewise Simpson between the profile's kinks (the shock) and the
    // kernel's (|r - r'| = 0, h and r + r' = h, 2h).
    let mut edges = vec![a, b];
    for &k in kinks.iter().chain(&[r - h, r, r + h, h - r, 2.0 * h - r]) {
        if k > a && k < b {
            edges.push(k);
        }
    }
    edges.sort_by(f64::total_cmp);
    edges
        .windows(2)
        .map(|w| {
            let n = 400;
            let dx = (w[1] - w[0]) / n as f64;
            let eps = 1e-12 * (w[1] - w[0]);
            let g = |x: f64| f(x.clamp(w[0] + eps, w[1] - eps));
            let mut s = g(w[0]) + g(w[1]);
            for i in 1..n {
                s += g(w[0] + i as f64 * dx) * if i % 2 == 1 { 4.0 } else { 2.0 };
            }
            s * dx / 3.0
        })
        .sum()
}

/// The Sedov density profile as an SPH code of smoothing length `h` sees
/// it: [`smoothed_radial`] of the exact profile, tabulated on 2,000
/// radii to `r_max` and interpolated linearly (beyond `r_max`, or beyond
/// `r_shock + 2h`, the ambient density). A forward model: run the front
/// estimator on it to know what an ideal SPH run would give.
#[derive(Clone, Debug)]
pub struct SmoothedSedov {
    r_max: f64,
    rho0: f64,
    table: Vec<f64>,
}

impl SmoothedSedov {
    /// Tabulate the blast of radius `r_shock` in ambient density `rho0`.
    pub fn new(sol: &SedovSolution, r_shock: f64, rho0: f64, h: f64, r_max: f64) -> SmoothedSedov {
        let n = 2000;
        let exact = |x: f64| sol.density(x, r_shock, rho0);
        let table = (0..=n)
            .map(|k| {
                // Off r = 0, where the shell average is 0/0.
                let x = (k as f64 + 1e-3) * r_max / n as f64;
                smoothed_radial(&exact, x, h, &[r_shock])
            })
            .collect();
        SmoothedSedov { r_max, rho0, table }
    }

    /// The smoothed density at radius `r`.
    pub fn density(&self, r: f64) -> f64 {
        let n = self.table.len() - 1;
        if r >= self.r_max {
            return self.rho0;
        }
        let f = (r / self.r_max * n as f64).min(n as f64 - 1e-9);
        let k = f as usize;
        self.table[k] + (f - k as f64) * (self.table[k + 1] - self.table[k])
    }
}

/// SplitMix64: a seeded stream of uniform numbers in [0, 1) for the
/// synthetic particle sets (no crate dependency).
pub struct SplitMix(pub u64);

impl SplitMix {
    /// The next uniform deviate in [0, 1).
    pub fn uniform(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn xi0_for_gamma_5_3() {
        let s = SedovSolution::new(5.0 / 3.0);
        eprintln!(
            "Sedov gamma 5/3: xi0 = {:.7}, I = {:.7}, mass integral {:.3e} - 1",
            s.xi0,
            s.energy_integral,
            s.mass_integral - 1.0
        );
        // Issue 17's 1.15167 to its 6 digits: half a unit of the last.
        assert!((s.xi0 - SEDOV_XI0_5_3).abs() < 5e-6, "{}", s.xi0);
        // Mass conservation of the integrated profile (RK4 at h = 1e-4).
        assert!((s.mass_integral - 1.0).abs() < 1e-9, "{}", s.mass_integral);
        // The shock jump: density 4, and the centre evacuated.
        assert_eq!(s.at(1.0)[0], 4.0);
        assert!(s.at(1e-3)[0] < 1e-6 && s.at(0.5)[0] < 0.5);
    }

    #[test]
    fn xi0_for_gamma_7_5_is_taylors() {
        // Taylor (1950) and Sedov: xi0 = 1.033 for gamma = 1.4, to the 4
        // digits they print.
        let s = SedovSolution::new(1.4);
        eprintln!("Sedov gamma 1.4: xi0 = {:.6}", s.xi0);
        assert!((s.xi0 - 1.033).abs() < 5e-4, "{}", s.xi0);
        assert!((s.mass_integral - 1.0).abs() < 1e-9);
        assert!((s.at(1.0)[0] - 6.0).abs() < 1e-14);
    }

    #[test]
    fn radius_formula() {
        // E = 1, rho = 1, t = 1: R = xi0; scaling R ~ E^(1/5) t^(2/5) rho^(-1/5).
        assert_eq!(sedov_radius(1.0, 1.0, 1.0), SEDOV_XI0_5_3);
        let r = sedov_radius(32.0, 1.0, 1.0);
        assert!((r / SEDOV_XI0_5_3 - 2.0).abs() < 1e-15);
        let r = sedov_radius(1.0, 1.0, 32f64.powf(0.5));
        assert!((r / SEDOV_XI0_5_3 - 2.0).abs() < 1e-15);
    }

    /// `n` random points uniform in the cube [-L/2, L/2)^3, their radii.
    fn random_radii(n: usize, l: f64, seed: u64) -> Vec<f64> {
        let mut rng = SplitMix(seed);
        (0..n)
            .map(|_| {
                let x = [0; 3].map(|_| l * (rng.uniform() - 0.5));
                (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt()
            })
            .collect()
    }

    #[test]
    fn front_radius_on_the_sampled_exact_profile() {
        // The exact density on 2^18 random points of a unit box (64^3
        // particles' worth), bins of a third of the mean spacing 1/64: the
        // estimate within 1 percent (issue 17 allows 3 percent against
        // theory for the run itself).
        let sol = SedovSolution::new(5.0 / 3.0);
        let r = random_radii(1 << 18, 1.0, 17);
        let mut worst = [0.0f64; 2];
        for r_shock in [0.15, 0.2, 0.27, 0.33, 0.4] {
            let rho: Vec<f64> = r.iter().map(|&x| sol.density(x, r_shock, 1.0)).collect();
            let e = front_estimate(&r, &rho, 1.0 / 192.0, 1.0);
            assert_eq!(front_radius(&r, &rho, 1.0 / 192.0, 1.0), e.radius());
            worst[0] = worst[0].max((e.radius() / r_shock - 1.0).abs());
            worst[1] = worst[1].max((e.half / r_shock - 1.0).abs());
            eprintln!(
                "Sedov front, exact profile: R {r_shock}: peak {:.5} half {:.5} estimate {:.5}",
                e.peak,
                e.half,
                e.radius()
            );
            // The peak is at most two bins inside the jump (the bin holding
            // the jump is diluted by ambient gas, G falls behind it).
            assert!(e.peak < r_shock && e.peak > r_shock - 2.0 / 192.0, "{e:?}");
        }
        assert!(worst[0] < 0.01 && worst[1] < 0.01, "{worst:?}");
    }

    #[test]
    fn front_radius_on_a_kernel_smoothed_profile() {
        // What SPH sees: the exact profile smoothed by the M4 kernel of
        // smoothing length h (3-D, shell-averaged), sampled on random
        // points. The biases depend on h / R only (self-similarity;
        // measured on R = 0.1 to 0.4 with h = 0.5 to 3 spacings of 1/64):
        //
        // | h / R | peak   | half   | mean   |
        // | 0.026 | -2.1 % | +0.5 % | -0.8 % |
        // | 0.039 | -2.7 % | +0.9 % | -0.9 % |
        // | 0.078 | -3.7 % | +2.5 % | -0.6 % |
        // | 0.104 | -4.0 % | +3.8 % | -0.1 % |
        // | 0.117 | -4.0 % | +4.5 % | +0.3 % |
        // | 0.156 | -3.8 % | +6.9 % | +1.5 % |
        // | 0.234 | -2.4 % | +12  % | +5.0 % |
        //
        // Here h / R from 0.026 to 0.104 on R = 0.3: the mean within 1
        // percent, the halfway point outside R, the peak inside.
        let sol = SedovSolution::new(5.0 / 3.0);
        let r = random_radii(1 << 18, 1.0, 29);
        let r_shock = 0.3;
        let mut worst = 0.0f64;
        for spacing_h in [0.5, 1.0, 1.5, 2.0] {
            let h = spacing_h / 64.0;
            let table = SmoothedSedov::new(&sol, r_shock, 1.0, h, 0.9);
            let rho: Vec<f64> = r.iter().map(|&x| table.density(x)).collect();
            let e = front_estimate(&r, &rho, 1.0 / 192.0, 1.0);
            eprintln!(
                "Sedov front, smoothed, h / R = {:.3}: peak {:.3} at {:+.2} %, half {:+.2} %, estimate {:+.2} %",
                h / r_shock,
                e.peak_density,
                100.0 * (e.peak / r_shock - 1.0),
                100.0 * (e.half / r_shock - 1.0),
                100.0 * (e.radius() / r_shock - 1.0)
            );
            assert!(e.peak < r_shock && e.half > r_shock, "{e:?}");
            worst = worst.max((e.radius() / r_shock - 1.0).abs());
        }
        assert!(worst < 0.01, "{worst}");
    }

    #[test]
    fn smoothing_preserves_uniform_density_and_mass() {
        // The kernel's shell average of a uniform density is that density
        // (away from r = 0 and for r near 0 alike), so the smoothing adds
        // no bias of its own.
        for r in [0.001, 0.01, 0.05, 0.3] {
            let v = smoothed_radial(&|_| 2.5, r, 0.02, &[]);
            // Simpson with 400 panels per piece on polynomial pieces.
            assert!((v - 2.5).abs() < 1e-9, "r {r}: {v}");
        }
    }

    #[test]
    fn front_estimate_of_particles_wraps_the_box() {
        // A blast centred near a corner of the periodic unit box: the
        // particles' estimate equals that of their periodic radii.
        let sol = SedovSolution::new(5.0 / 3.0);
        let mut rng = SplitMix(3);
        let centre = [0.9, 0.05, 0.5];
        let mut p = Particles::new();
        let (mut radii, mut rho) = (Vec::new(), Vec::new());
        for i in 0..(1u64 << 16) {
            let x = [rng.uniform(), rng.uniform(), rng.uniform()];
            let d: Vec<f64> = (0..3)
                .map(|k| x[k] - centre[k] - (x[k] - centre[k]).round())
                .collect();
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            p.push(Kind::Gas, i, x, [0.0; 3], 1.0 / 65536.0, 0.0);
            let k = p.len() - 1;
            p.gas.as_mut().unwrap().rho[k] = sol.density(r, 0.3, 1.0);
            radii.push(r);
            rho.push(sol.density(r, 0.3, 1.0));
        }
        let e = front_estimate_of(&p, centre, Some(1.0), 0.01, 1.0);
        assert_eq!(e, front_estimate(&radii, &rho, 0.01, 1.0));
        // Bins of 0.01 (the tests above use 1/192): within 1.5 percent.
        assert!((e.radius() / 0.3 - 1.0).abs() < 0.015, "{e:?}");
    }

    #[test]
    fn front_radius_fails_when_it_should() {
        // A profile whose front is at 0.33 is not found at 0.3.
        let sol = SedovSolution::new(5.0 / 3.0);
        let r = random_radii(1 << 16, 1.0, 5);
        let rho: Vec<f64> = r.iter().map(|&x| sol.density(x, 0.33, 1.0)).collect();
        let est = front_radius(&r, &rho, 1.0 / 100.0, 1.0);
        assert!((est / 0.3 - 1.0).abs() > 0.05, "{est}");
    }
}
