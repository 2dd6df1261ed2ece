//! Periodic gravity: the Ewald correction for the images beyond the replica
//! shell, and the Ewald-summed direct reference.
//!
//! # The split
//!
//! In a cubic periodic box of side `L` every particle's images sit at
//! `x_j + n L`, `n` in Z^3. The walk ([`crate::walk`]) visits the nearest
//! replicas of the whole tree, the offsets `n L` with `n` in `[-R, R]^3`
//! (`R` = [`EwaldParams::n_replicas`]); this module supplies the rest: for
//! a target at `x` and a source of mass `m` at `y`, both wrapped into the
//! same box, the potential of all images with `|n|_inf > R` plus the
//! uniform neutralising background, `-m f(x - y)` with (units of `L = 1`,
//! `alpha = 2 / L` as GASOLINE, Ewald 1921; Hernquist, Bouchet & Suto 1991)
//!
//! ```text
//! f(r) = sum_(|n|_inf > R, |r - n| < c_r) erfc(alpha |r - n|) / |r - n|
//!      - sum_(|n|_inf <= R)               erf(alpha |r - n|) / |r - n|
//!      + sum_(h != 0, |h| <= c_k) exp(-pi^2 h^2 / alpha^2) / (pi h^2) cos(2 pi h . r)
//!      - pi / alpha^2,
//! ```
//!
//! `c_r` = [`EwaldParams::ewald_cut`], `c_k` = [`EwaldParams::ewald_k_cut`].
//! The near images' Newtonian `1/|r - n|`, which the walk sums, is what
//! turns their `erfc` into `-erf`; `f` is therefore smooth wherever
//! `|r - n| > 0` for all `|n|_inf > R`, in particular on the whole cube
//! `r` in `(-L, L)^3` of separations of two particles of one box, where
//! `laplacian f = 4 pi / L^3` (the background) and `f` has no singularity
//! closer than `L` to any separation.
//!
//! # Why not the root's multipoles (GASOLINE)
//!
//! GASOLINE and PKDGRAV2 evaluate `f` and its derivatives at `x - x_root`
//! for every target and contract them with the root cell's multipoles to
//! hexadecapole. That Taylor series in the source offset `y - x_root`
//! converges with ratio `|y - x_root| / dist(x - x_root, singularities)`,
//! up to `0.87 / 1.13` in a unit box, so its error depends on where the
//! mass sits relative to the root's centre of mass: with a heavy clump on
//! a box corner it is 1.4e-2 of a particle's force, against 9e-7 for the
//! scheme below (measured in `tests/validation/periodic_forces.rs`). On
//! GASOLINE's lambs test, though, the root expansion at hexadecapole order
//! is not what limits the accuracy (it gives the same 1.9e-3 as ours on
//! the test's sample; at quadrupole order, 2.6e-3).
//!
//! # What this module does instead
//!
//! `f` is a fixed function of the separation, so it is tabulated once per
//! box geometry ([`EwaldTable`]): its Taylor coefficients `D^g f` to order
//! `P` = [`EwaldParams::order`] at the `(2G - 1)^3` separations of the
//! centres of a `G^3` grid of cubes over the box (`G` =
//! [`EwaldParams::grid`]). For one force calculation ([`Ewald`]):
//!
//! 1. every grid cube's particles give raw moments about the cube's centre,
//!    `M^a = sum_j m_j (-s_j)^a / a!` (`|a| <= P`);
//! 2. every target cube T gets the Taylor coefficients of the whole
//!    correction potential about its centre, `L^b = sum_S sum_a
//!    D^(a+b) f(c_T - c_S) M_S^a` over `|a| + |b| <= P` (a total-degree
//!    truncation of the Taylor series of `f` about `c_T - c_S` in
//!    `w = u - s`);
//! 3. a target at offset `u` from its cube's centre evaluates the
//!    polynomial `sum_b L^b u^b / b!` and its gradient.
//!
//! The only approximation is the Taylor remainder of `f` about `c_T -
//! c_S`, at `|w| <= sqrt(3) L / G` while the nearest singularity is at
//! least `(1 + 1/G) L` away: a ratio below `sqrt(3) / (G + 1)` (0.35 for
//! the default `G = 4`) *whatever the particle distribution and wherever
//! the box's origin lies*. With the default `P = 10` the correction's error
//! is 4e-9 of the rms force on a random box, and at worst (a heavy clump on
//! a corner of the expansion grid) 1e-6. The cost is `O(N C(P+3, 3))` for
//! the moments and the evaluation plus `O(G^6 C(P+6, 6))` for step 2,
//! independent of `N`: measured on 2 cores, 0.57 s of a 5.4 s periodic
//! force calculation at N = 10^6 (11 percent), 0.11 of 0.46 s at 10^5
//! (24 percent, mostly the fixed step 2); the criterion bench's `periodic`
//! group measures the split at 10^6 (docs/gravity.md). (Those figures
//! predate 2026-12-24, when step 2 became dot products over the source
//! cubes in vector lanes and step 1 lanes of particles: on the 32^3
//! LambdaCDM box's 1033 force calculations step 2 went from 28 percent of
//! the run to 5; docs/gravity.md, "A 32^3 LambdaCDM box".)
//!
//! # Where the periodic error lives: the frame
//!
//! With the correction exact to 1e-6, what remains is the walk's error,
//! and that depends on the frame the positions are wrapped into: a dense
//! clump cut by a face of the frame is split between tree cells at
//! opposite faces, whose moments describe a dumbbell the `b_max / theta`
//! criterion accepts where its hexadecapole is several percent wrong (10
//! times the error of the same box with the clump inside the frame). The
//! frame is free — the walk's replicas and this correction only need to
//! agree on it ([`EwaldParams::origin`]) — so [`crate::gravity`] wraps into
//! a frame whose faces cut the least mass ([`frame_origin`]); the
//! accuracy then follows the particles, not the caller's origin.
//!
//! Within that frame, the rest of the periodic error was the biggest
//! cells of the 26 nearest replicas, accepted about one box away at the
//! edge of the opening criterion; the walk now accepts replica cells
//! larger than 0.4 L only at theta 0.55 or below (see [`crate::walk`]).
//!
//! # Conventions
//!
//! - G = 1 throughout (the caller multiplies by its G).
//! - Potential zero point (Ewald's and GASOLINE's): each source's periodic
//!   potential, background included, averages to zero over the box.
//! - A particle's own images act on it, but exert no force (they sit
//!   symmetrically about it). Their potential, `-zeta m_i / L` with the
//!   Madelung constant of the simple cubic lattice `zeta = -2.837297`
//!   ([`own_images_potential`]), is *excluded* from the particle's
//!   potential, as in GASOLINE's periodic `direct.pot` (checked in the
//!   validation suite): `pot_i = sum_(j != i) m_j phi_per(x_i - x_j)`. On a
//!   simple cubic lattice of spacing `d` every particle's potential is then
//!   `-zeta m (1/d - 1/L)`. [`Ewald::correction`] does not know which
//!   particle sits at `x`, so it includes the own images' share beyond the
//!   replica shell; the caller subtracts `m_i` [`own_images_potential`]
//!   after adding the walk's replicas (as [`crate::gravity`] does).
//! - Positions are in code length units (comoving for cosmology); a
//!   position outside the frame `[origin, origin + L)` is wrapped into it.
//!
//! # Determinism
//!
//! Every sum runs in a fixed order (a cube's particles in index order
//! within each of a fixed number of lanes, lanes and cubes in a fixed
//! order), so the bits do not depend on the number of rayon threads or on
//! the vector width.

use crate::TreeError;
use rayon::prelude::*;
use std::f64::consts::PI;
use std::sync::{Arc, Mutex, OnceLock};

/// The highest expansion order of the correction.
pub const MAX_EWALD_ORDER: u8 = 12;

/// The finest grid of expansion cubes per box side.
pub const MAX_EWALD_GRID: usize = 12;

/// Ewald's splitting parameter in units of `1 / L` (GASOLINE's value).
const ALPHA: f64 = 2.0;

/// 2 / sqrt(pi).
const TWO_OVER_SQRT_PI: f64 = std::f64::consts::FRAC_2_SQRT_PI;

/// A periodic box side `l` must be positive and finite; the error names
/// the option `name`.
pub(crate) fn check_box_side(name: &'static str, l: f64) -> Result<(), TreeError> {
    if l.is_finite() && l > 0.0 {
        Ok(())
    } else {
        Err(TreeError::BadOption {
            name,
            value: l.to_string(),
            reason: "the periodic box side must be positive and finite",
        })
    }
}

/// Options of the periodic (Ewald) part of a gravity calculation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EwaldParams {
    /// Side `L` of the cubic periodic box, code length units, in the frame
    /// of the positions (comoving for cosmology).
    pub box_size: f64,
    /// `R`: the walk sums the replicas `n L`, `n` in `[-R, R]^3` (default 1,
    /// 27 images); the correction covers every other image. At least 1
    /// (with 0, separations inside the box reach the nearest excluded
    /// image, where no expansion converges).
    pub n_replicas: usize,
    /// Real-space cut-off of the Ewald sum, in units of `L` (default 2.6,
    /// GASOLINE's `dEwCut`).
    pub ewald_cut: f64,
    /// k-space cut-off, in units of `2 pi / L` (default 2.8, GASOLINE's
    /// `dEwhCut`).
    pub ewald_k_cut: f64,
    /// Total order `P` of the Taylor expansion of the correction about the
    /// grid cubes' centres (default 10; 1 to [`MAX_EWALD_ORDER`]). This is
    /// not the tree's multipole order: the correction's truncation error
    /// falls as `(sqrt(3) / (grid + 1))^(P+1)` at worst.
    pub order: u8,
    /// Expansion cubes per box side `G` (default 4; 1 to [`MAX_EWALD_GRID`]).
    pub grid: usize,
    /// Lower corner of the box frame `[origin, origin + L)^3` (code
    /// length; default 0): every source and target is wrapped into it, and
    /// the walk's tree must be built on positions wrapped into the same
    /// frame (the near images are defined relative to it). Any frame gives
    /// the same physics; [`frame_origin`] picks one whose faces avoid dense
    /// structures, which is what the walk's accuracy depends on.
    pub origin: [f64; 3],
}

impl EwaldParams {
    /// The defaults for a box of side `box_size`: one replica layer,
    /// GASOLINE's cut-offs, order 10 on a 4^3 grid, the frame `[0, L)^3`.
    #[must_use]
    pub fn new(box_size: f64) -> EwaldParams {
        EwaldParams {
            box_size,
            n_replicas: 1,
            ewald_cut: 2.6,
            ewald_k_cut: 2.8,
            order: 10,
            grid: 4,
            origin: [0.0; 3],
        }
    }

    /// The index `(c_x G + c_y) G + c_z` of the expansion cube that holds
    /// `x` (code length; wrapped into the box frame first), the cube whose
    /// coefficients [`Ewald::correction`] evaluates at `x`.
    #[must_use]
    pub fn cube_index(&self, x: [f64; 3]) -> usize {
        let xi: [f64; 3] =
            std::array::from_fn(|k| wrap_unit((x[k] - self.origin[k]) / self.box_size));
        let (c, _) = cube_of(xi, self.grid);
        (c[0] * self.grid + c[1]) * self.grid + c[2]
    }

    /// Check every field's range.
    pub fn validate(&self) -> Result<(), TreeError> {
        check_box_side("box_size", self.box_size)?;
        if !(1..=3).contains(&self.n_replicas) {
            return Err(TreeError::BadOption {
                name: "n_replicas",
                value: self.n_replicas.to_string(),
                reason: "the replica layers must number 1, 2 or 3",
            });
        }
        if !(self.ewald_cut.is_finite() && self.ewald_cut > 0.0 && self.ewald_cut <= 8.0) {
            return Err(TreeError::BadOption {
                name: "ewald_cut",
                value: self.ewald_cut.to_string(),
                reason: "the real-space cut-off must lie in (0, 8] box sides",
            });
        }
        if !(self.ewald_k_cut.is_finite() && self.ewald_k_cut > 0.0 && self.ewald_k_cut <= 8.0) {
            return Err(TreeError::BadOption {
                name: "ewald_k_cut",
                value: self.ewald_k_cut.to_string(),
                reason: "the k-space cut-off must lie in (0, 8] units of 2 pi / L",
            });
        }
        if !(1..=MAX_EWALD_ORDER).contains(&self.order) {
            return Err(TreeError::BadOption {
                name: "ewald_order",
                value: self.order.to_string(),
                reason: "the Ewald expansion order must lie in 1..=12",
            });
        }
        if let Some(o) = self.origin.iter().find(|o| !o.is_finite()) {
            return Err(TreeError::BadOption {
                name: "origin",
                value: o.to_string(),
                reason: "the periodic frame's corner must be finite",
            });
        }
        if !(1..=MAX_EWALD_GRID).contains(&self.grid) {
            return Err(TreeError::BadOption {
                name: "ewald_grid",
                value: self.grid.to_string(),
                reason: "the Ewald expansion grid must have 1..=12 cubes per side",
            });
        }
        Ok(())
    }

    /// The replica offsets `n L`, `n` in `[-R, R]^3`, in a fixed order
    /// (`n_x` slowest), code length units. The walk visits these.
    #[must_use]
    pub fn replica_offsets(&self) -> Vec<[f64; 3]> {
        let r = self.n_replicas as i64;
        let mut out = Vec::with_capacity((2 * r as usize + 1).pow(3));
        for i in -r..=r {
            for j in -r..=r {
                for k in -r..=r {
                    out.push([i as f64, j as f64, k as f64].map(|v| v * self.box_size));
                }
            }
        }
        out
    }
}

// ---------------------------------------------------------------------------
// Multi-indices
// ---------------------------------------------------------------------------

/// Number of multi-indices of total degree at most `n`: C(n+3, 3).
const fn count_upto(n: usize) -> usize {
    (n + 1) * (n + 2) * (n + 3) / 6
}

/// The multi-indices `(a, b, c)`, `a + b + c <= order`, ordered by total
/// degree, then as the moments' components (`x` powers descending, then
/// `y`), so that the indices of degree `<= n` are a prefix of length
/// [`count_upto`]`(n)`.
#[derive(Clone, Debug)]
struct MultiIndex {
    order: usize,
    list: Vec<[usize; 3]>,
    lookup: Vec<u16>,
    /// `a! b! c!` per index.
    fact: Vec<f64>,
    /// Recurrence of the Cartesian derivatives (see [`cartesian`]): for
    /// index `g != 0`, the axis `k` it steps along (the first with `g_k >
    /// 0`), the index of `g - e_k`, of `g - 2 e_k` (or `u16::MAX`) and
    /// `g_k - 1`.
    rec: Vec<(usize, usize, usize, f64)>,
    /// `list` packed small, for the per-particle loops.
    pows: Vec<[u8; 3]>,
}

impl MultiIndex {
    fn new(order: usize) -> MultiIndex {
        let mut list = Vec::with_capacity(count_upto(order));
        for n in 0..=order {
            for s in 0..=n {
                for c in 0..=s {
                    list.push([n - s, s - c, c]);
                }
            }
        }
        let side = order + 1;
        let mut lookup = vec![u16::MAX; side * side * side];
        for (i, g) in list.iter().enumerate() {
            lookup[(g[0] * side + g[1]) * side + g[2]] = i as u16;
        }
        let fact_of = |n: usize| (1..=n).map(|v| v as f64).product::<f64>();
        let fact = list
            .iter()
            .map(|g| fact_of(g[0]) * fact_of(g[1]) * fact_of(g[2]))
            .collect();
        let pows = list.iter().map(|g| g.map(|e| e as u8)).collect();
        let mut mi = MultiIndex {
            order,
            list,
            lookup,
            fact,
            rec: Vec::new(),
            pows,
        };
        mi.rec = (0..mi.list.len())
            .map(|i| {
                let g = mi.list[i];
                if i == 0 {
                    return (0, usize::MAX, usize::MAX, 0.0);
                }
                let k = (0..3).find(|&k| g[k] > 0).unwrap();
                let mut g1 = g;
                g1[k] -= 1;
                let i2 = if g[k] >= 2 {
                    let mut g2 = g1;
                    g2[k] -= 1;
                    mi.index(g2)
                } else {
                    usize::MAX
                };
                (k, mi.index(g1), i2, (g[k] - 1) as f64)
            })
            .collect();
        mi
    }

    #[inline]
    fn index(&self, g: [usize; 3]) -> usize {
        let side = self.order + 1;
        self.lookup[(g[0] * side + g[1]) * side + g[2]] as usize
    }

    fn len(&self) -> usize {
        self.list.len()
    }
}

/// The multi-indices `[a, b, c]` (powers of x, y, z) of total degree at
/// most `order`, in the order [`correction_derivatives`] returns the
/// derivatives: by total degree, then `x` powers descending, then `y`.
#[must_use]
pub fn multi_indices(order: u8) -> Vec<[usize; 3]> {
    MultiIndex::new(order as usize).list
}

// ---------------------------------------------------------------------------
// erfc
// ---------------------------------------------------------------------------

/// erfc(x) for x >= 0 to full double precision in absolute terms, slowly:
/// the series `erf(x) = 2/sqrt(pi) exp(-x^2) sum_n 2^n x^(2n+1) /
/// (2n+1)!!` (all terms positive) below 1, Laplace's continued fraction
/// `erfc(x) = exp(-x^2)/sqrt(pi) / (x + (1/2)/(x + 1/(x + (3/2)/(x +
/// ...))))` above (200 levels: 1e-17 relative from x = 1 on, where the
/// series' rounding, amplified by exp(x^2), would exceed 1e-16).
fn erfc_slow(x: f64) -> f64 {
    debug_assert!(x >= 0.0);
    if x < 1.0 {
        let mut term = x;
        let mut sum = x;
        let mut n = 0.0;
        while term > 1e-18 * sum {
            n += 1.0;
            term *= 2.0 * x * x / (2.0 * n + 1.0);
            sum += term;
        }
        1.0 - TWO_OVER_SQRT_PI * (-x * x).exp() * sum
    } else {
        let mut t = x;
        for n in (1..=200).rev() {
            t = x + 0.5 * n as f64 / t;
        }
        (-x * x).exp() / (PI.sqrt() * t)
    }
}

/// Node spacing and extent of the erfc table.
const ERFC_DX: f64 = 1.0 / 32.0;
const ERFC_NODES: usize = 256; // up to x = 8
const ERFC_DEGREE: usize = 9;

/// Taylor coefficients of erfc about the nodes `i ERFC_DX`:
/// `erfc^(n)(x0) = -2/sqrt(pi) (-1)^(n-1) H_(n-1)(x0) exp(-x0^2)` with the
/// Hermite polynomials `H`.
fn erfc_table() -> &'static [[f64; ERFC_DEGREE + 1]] {
    static TABLE: OnceLock<Vec<[f64; ERFC_DEGREE + 1]>> = OnceLock::new();
    TABLE.get_or_init(|| {
        (0..=ERFC_NODES)
            .map(|i| {
                let x0 = i as f64 * ERFC_DX;
                let mut c = [0.0; ERFC_DEGREE + 1];
                c[0] = erfc_slow(x0);
                let g = TWO_OVER_SQRT_PI * (-x0 * x0).exp();
                // H_0 .. H_(degree-1)
                let (mut h_prev, mut h) = (0.0, 1.0);
                let mut fact = 1.0;
                for n in 1..=ERFC_DEGREE {
                    fact *= n as f64;
                    let sign = if n % 2 == 1 { 1.0 } else { -1.0 };
                    c[n] = -g * sign * h / fact;
                    // advance H_(n-1) -> H_n
                    let next = 2.0 * x0 * h - 2.0 * (n - 1) as f64 * h_prev;
                    h_prev = h;
                    h = next;
                }
                c
            })
            .collect()
    })
}

/// erfc(x) for x >= 0: the Taylor table about the nearest node (|h| <=
/// 1/64, degree 9: the first neglected term is below 1e-20), zero beyond
/// x = 8 (erfc(8) = 1.1e-29).
#[inline]
fn erfc(x: f64) -> f64 {
    debug_assert!(x >= 0.0);
    let t = x * (1.0 / ERFC_DX) + 0.5;
    if t >= ERFC_NODES as f64 {
        return 0.0;
    }
    let i = t as usize;
    let h = x - i as f64 * ERFC_DX;
    let c = &erfc_table()[i];
    let mut v = c[ERFC_DEGREE];
    for n in (0..ERFC_DEGREE).rev() {
        v = v * h + c[n];
    }
    v
}

// ---------------------------------------------------------------------------
// The correction function f and its derivatives
// ---------------------------------------------------------------------------

/// `B_m(r) = (-1/r d/dr)^m [erfc(alpha r) / r]`, m = 0..=p, by the upward
/// recurrence `B_m = ((2m-1) B_(m-1) + (2 alpha^2)^m exp(-alpha^2 r^2) /
/// (alpha sqrt(pi))) / r^2` (all terms positive: stable).
fn radial_erfc(alpha: f64, r: f64, out: &mut [f64]) {
    let x = alpha * r;
    let g = (-x * x).exp() / (alpha * PI.sqrt());
    let rinv2 = 1.0 / (r * r);
    out[0] = erfc(x) / r;
    let mut pw = 1.0;
    for m in 1..out.len() {
        pw *= 2.0 * alpha * alpha;
        out[m] = ((2 * m - 1) as f64 * out[m - 1] + pw * g) * rinv2;
    }
}

/// `(1/r d/dr)^m [erf(alpha r) / r]`, m = 0..=p. For alpha r < 2.25 the power
/// series in `u = r^2` (erf/r is `G(r^2)` with `G` entire, and `1/r d/dr
/// = 2 d/du`): `(2 alpha / sqrt(pi)) (-2 alpha^2)^m sum_j (-alpha^2
/// r^2)^j / (j! (2j + 2m + 1))`; beyond, `(-1)^m ((2m-1)!! / r^(2m+1) -
/// B_m)`. Both lose digits to cancellation, the series more as alpha r
/// grows (its terms reach exp(alpha^2 r^2) while the sum decays), the
/// closed form more as it falls; at the switch each is good to 4e-13
/// relative for m <= 12 (measured against 40-digit arithmetic).
fn radial_erf(alpha: f64, r: f64, out: &mut [f64]) {
    if alpha * r < 2.25 {
        radial_erf_series(alpha, r, out);
    } else {
        radial_erf_closed(alpha, r, out);
    }
}

/// The series branch of [`radial_erf`] (any r; cancellation grows as
/// exp(alpha^2 r^2)).
fn radial_erf_series(alpha: f64, r: f64, out: &mut [f64]) {
    let x2 = alpha * alpha * r * r;
    let mut pre = alpha * TWO_OVER_SQRT_PI;
    for (m, o) in out.iter_mut().enumerate() {
        let mut term = 1.0;
        let mut sum = 1.0 / (2 * m + 1) as f64;
        let mut j = 0.0;
        loop {
            j += 1.0;
            term *= -x2 / j;
            let t = term / (2.0 * j + (2 * m + 1) as f64);
            sum += t;
            if t.abs() < 1e-18 * sum.abs() {
                break;
            }
        }
        *o = pre * sum;
        pre *= -2.0 * alpha * alpha;
    }
}

/// The closed branch of [`radial_erf`] (r > 0; cancellation grows as r
/// falls).
fn radial_erf_closed(alpha: f64, r: f64, out: &mut [f64]) {
    radial_erfc(alpha, r, out);
    let rinv2 = 1.0 / (r * r);
    let mut coulomb = 1.0 / r;
    let mut sign = 1.0;
    for m in 0..out.len() {
        if m > 0 {
            coulomb *= (2 * m - 1) as f64 * rinv2;
            sign = -sign;
        }
        out[m] = sign * (coulomb - out[m]);
    }
}

/// Cartesian derivatives `D^g F(|r|)`, all `|g| <= order`, of a radial
/// function given its `F_m = (1/r d/dr)^m F` (m = 0..=order), added
/// times `scale` into `out`. The recurrence (McMurchie & Davidson 1978):
/// with `R^(m)_g = D^g F_m` and `d/dx F_m = x F_(m+1)`, Leibniz gives
/// `R^(m)_(g+e_k) = r_k R^(m+1)_g + g_k R^(m+1)_(g-e_k)`; `R^(m)` is
/// needed to degree `order - m`. `work` holds `(order+1) * len` values.
fn cartesian(
    mi: &MultiIndex,
    r: [f64; 3],
    radial: &[f64],
    scale: f64,
    work: &mut [f64],
    out: &mut [f64],
) {
    let p = mi.order;
    let n = mi.len();
    for m in (0..=p).rev() {
        let len = count_upto(p - m);
        let (lo, hi) = work.split_at_mut((m + 1) * n);
        let cur = &mut lo[m * n..m * n + len];
        cur[0] = radial[m];
        for g in 1..len {
            let (k, i1, i2, c) = mi.rec[g];
            let mut v = r[k] * hi[i1];
            if i2 != usize::MAX {
                v += c * hi[i2];
            }
            cur[g] = v;
        }
    }
    for (o, w) in out.iter_mut().zip(&work[..n]) {
        *o += scale * w;
    }
}

/// The correction function `f` of the module docs, in units of `L = 1`.
#[derive(Clone, Debug)]
struct CorrectionFn {
    mi: MultiIndex,
    /// Near images `n`, `|n|_inf <= R`.
    near: Vec<[f64; 3]>,
    /// Candidate far images (`|n|_inf > R`, close enough to reach the cut).
    far: Vec<[f64; 3]>,
    cut2: f64,
    /// k-space: (h, weight exp(-pi^2 h^2/alpha^2) / (pi h^2)), all h != 0.
    kvec: Vec<([f64; 3], f64)>,
}

impl CorrectionFn {
    fn new(n_replicas: usize, cut: f64, k_cut: f64, order: usize) -> CorrectionFn {
        let r = n_replicas as i64;
        let span = r + cut.ceil() as i64 + 1;
        let mut near = Vec::new();
        let mut far = Vec::new();
        for i in -span..=span {
            for j in -span..=span {
                for k in -span..=span {
                    let n = [i as f64, j as f64, k as f64];
                    if i.abs().max(j.abs()).max(k.abs()) <= r {
                        near.push(n);
                    } else {
                        // |r - n| >= |n| - |r| >= |n| - sqrt(3) for r in the
                        // cube (-1, 1)^3 of separations.
                        let nn = (n[0] * n[0] + n[1] * n[1] + n[2] * n[2]).sqrt();
                        if nn - 3f64.sqrt() < cut {
                            far.push(n);
                        }
                    }
                }
            }
        }
        let hmax = k_cut.floor() as i64;
        let mut kvec = Vec::new();
        for i in -hmax..=hmax {
            for j in -hmax..=hmax {
                for k in -hmax..=hmax {
                    let h2 = (i * i + j * j + k * k) as f64;
                    if h2 == 0.0 || h2 > k_cut * k_cut {
                        continue;
                    }
                    let w = (-PI * PI * h2 / (ALPHA * ALPHA)).exp() / (PI * h2);
                    kvec.push(([i as f64, j as f64, k as f64], w));
                }
            }
        }
        CorrectionFn {
            mi: MultiIndex::new(order),
            near,
            far,
            cut2: cut * cut,
            kvec,
        }
    }

    /// `D^g f(r)` for every `|g| <= order` into `out` (units of L = 1).
    /// `r` must avoid the far images (true for `r` in `(-1, 1)^3`).
    fn derivs(&self, r: [f64; 3], out: &mut [f64]) {
        let p = self.mi.order;
        let n = self.mi.len();
        let mut work = vec![0.0; (p + 1) * n];
        let mut radial = vec![0.0; p + 1];
        out.fill(0.0);
        // Far images: erfc(alpha |r - n|) / |r - n|, F_m = (-1)^m B_m.
        for img in &self.far {
            let d = [r[0] - img[0], r[1] - img[1], r[2] - img[2]];
            let d2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
            if d2 >= self.cut2 {
                continue;
            }
            radial_erfc(ALPHA, d2.sqrt(), &mut radial);
            for (m, v) in radial.iter_mut().enumerate() {
                if m % 2 == 1 {
                    *v = -*v;
                }
            }
            cartesian(&self.mi, d, &radial, 1.0, &mut work, out);
        }
        // Near images: -erf(alpha |r - n|) / |r - n|.
        for img in &self.near {
            let d = [r[0] - img[0], r[1] - img[1], r[2] - img[2]];
            let dd = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            radial_erf(ALPHA, dd, &mut radial);
            cartesian(&self.mi, d, &radial, -1.0, &mut work, out);
        }
        // k-space: D^g cos(2 pi h.r) = (2 pi)^|g| h^g cos(2 pi h.r + |g| pi/2).
        for &(h, w) in &self.kvec {
            let theta = 2.0 * PI * (h[0] * r[0] + h[1] * r[1] + h[2] * r[2]);
            let (s, c) = theta.sin_cos();
            let cyc = [c, -s, -c, s];
            for (g, o) in self.mi.list.iter().zip(out.iter_mut()) {
                let deg = g[0] + g[1] + g[2];
                let hp = h[0].powi(g[0] as i32) * h[1].powi(g[1] as i32) * h[2].powi(g[2] as i32);
                *o += w * (2.0 * PI).powi(deg as i32) * hp * cyc[deg % 4];
            }
        }
        out[0] -= PI / (ALPHA * ALPHA);
    }
}

/// The correction function `f` of the module docs and its derivatives
/// `D^g f` at the separation `r = x - y` (code length units, `r` in
/// `(-L, L)^3`), for every multi-index `g` of [`multi_indices`]`(order)`,
/// in that order, in code units for unit mass (`L^-(|g|+1)` scaling from
/// the unit box). `-m f(r)` is the potential at `x` of all images of a
/// mass `m` at `y` beyond the replica shell, with the background, G = 1.
///
/// This is the slow, exact evaluation (an Ewald sum per call) used to
/// build [`EwaldTable`]; it is public for tests and diagnostics (e.g. to
/// reproduce GASOLINE's root-multipole correction).
pub fn correction_derivatives(
    params: &EwaldParams,
    r: [f64; 3],
    order: u8,
) -> Result<Vec<f64>, TreeError> {
    params.validate()?;
    let l = params.box_size;
    let f = CorrectionFn::new(
        params.n_replicas,
        params.ewald_cut,
        params.ewald_k_cut,
        order as usize,
    );
    let mut out = vec![0.0; f.mi.len()];
    f.derivs(r.map(|v| v / l), &mut out);
    for (o, g) in out.iter_mut().zip(&f.mi.list) {
        *o /= l.powi((g[0] + g[1] + g[2] + 1) as i32);
    }
    Ok(out)
}

// ---------------------------------------------------------------------------
// The table and the grid expansion
// ---------------------------------------------------------------------------

/// `D^g f` at the `(2G - 1)^3` separations `(i, j, k) L / G` of the grid
/// cubes' centres, in units of `L = 1`: everything of the correction that
/// depends on the box geometry and options but not on the particles.
/// Build it once per (replicas, cut-offs, order, grid) — it does not
/// depend on the box size, which only scales it — or take it from
/// [`EwaldTable::shared`].
#[derive(Debug)]
pub struct EwaldTable {
    /// The options it was built for (`box_size` 1, `origin` 0).
    key: EwaldParams,
    mi: MultiIndex,
    /// Per separation, `mi.len()` derivatives.
    derivs: Vec<f64>,
    /// The (a, b, a + b) index triples with `|a| + |b| <= P`.
    m2l: Vec<[u16; 3]>,
}

impl EwaldTable {
    /// Build the table for `params` (its `box_size` and `origin` are
    /// ignored): `(2G -
    /// 1)^3` exact Ewald sums of the derivatives to order `P`, in parallel.
    pub fn new(params: &EwaldParams) -> Result<EwaldTable, TreeError> {
        params.validate()?;
        let key = EwaldParams {
            box_size: 1.0,
            origin: [0.0; 3],
            ..*params
        };
        let p = params.order as usize;
        let g = params.grid;
        let f = CorrectionFn::new(params.n_replicas, params.ewald_cut, params.ewald_k_cut, p);
        let n = f.mi.len();
        let side = 2 * g - 1;
        let mut derivs = vec![0.0; side * side * side * n];
        derivs.par_chunks_mut(n).enumerate().for_each(|(t, out)| {
            let i = t / (side * side);
            let j = (t / side) % side;
            let k = t % side;
            let r = [i, j, k].map(|v| (v as f64 - (g - 1) as f64) / g as f64);
            f.derivs(r, out);
        });
        let mut m2l = Vec::new();
        for (ib, b) in f.mi.list.iter().enumerate() {
            for (ia, a) in f.mi.list.iter().enumerate() {
                if a[0] + a[1] + a[2] + b[0] + b[1] + b[2] <= p {
                    let ig = f.mi.index([a[0] + b[0], a[1] + b[1], a[2] + b[2]]);
                    m2l.push([ia as u16, ib as u16, ig as u16]);
                }
            }
        }
        Ok(EwaldTable {
            key,
            mi: f.mi,
            derivs,
            m2l,
        })
    }

    /// The table for `params` from a process-wide cache of the last few
    /// built (keyed by every field but `box_size` and `origin`), building
    /// it on a miss.
    pub fn shared(params: &EwaldParams) -> Result<Arc<EwaldTable>, TreeError> {
        static CACHE: Mutex<Vec<Arc<EwaldTable>>> = Mutex::new(Vec::new());
        params.validate()?;
        let key = EwaldParams {
            box_size: 1.0,
            origin: [0.0; 3],
            ..*params
        };
        {
            let cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
            if let Some(t) = cache.iter().find(|t| t.key == key) {
                return Ok(Arc::clone(t));
            }
        }
        let t = Arc::new(EwaldTable::new(params)?);
        let mut cache = CACHE.lock().unwrap_or_else(|e| e.into_inner());
        if !cache.iter().any(|c| c.key == key) {
            if cache.len() >= 4 {
                cache.remove(0);
            }
            cache.push(Arc::clone(&t));
        }
        Ok(t)
    }

    fn grid(&self) -> usize {
        self.key.grid
    }

    fn separation(&self, ti: [usize; 3], si: [usize; 3]) -> &[f64] {
        let g = self.grid();
        let side = 2 * g - 1;
        let o = [0, 1, 2].map(|k| ti[k] + g - 1 - si[k]);
        let t = (o[0] * side + o[1]) * side + o[2];
        let n = self.mi.len();
        &self.derivs[t * n..(t + 1) * n]
    }
}

/// Lanes of [`dot_lanes`]: one AVX-512 vector of f64.
const DOT_LANES: usize = 8;

/// `sum_i a_i b_i` over slices of a whole number of [`DOT_LANES`]
/// elements, in that many independent partial sums combined in a fixed
/// order: vectorisable, and the same bits for any vector width.
#[inline]
fn dot_lanes(a: &[f64], b: &[f64]) -> f64 {
    let mut acc = [0.0; DOT_LANES];
    for (ca, cb) in a.chunks_exact(DOT_LANES).zip(b.chunks_exact(DOT_LANES)) {
        for l in 0..DOT_LANES {
            acc[l] += ca[l] * cb[l];
        }
    }
    sum_lanes(&acc)
}

/// The lanes of a partial sum added in a fixed order (pairwise).
#[inline]
fn sum_lanes(a: &[f64; DOT_LANES]) -> f64 {
    ((a[0] + a[1]) + (a[2] + a[3])) + ((a[4] + a[5]) + (a[6] + a[7]))
}

/// Wrap `v` (in units of L) into [0, 1).
#[inline]
fn wrap_unit(v: f64) -> f64 {
    let w = v - v.floor();
    if w >= 1.0 { 0.0 } else { w }
}

/// The image of `x` (code length) in the box `[origin, origin + L)^3`:
/// each coordinate less `L floor((x - origin) / L)`, with a result that
/// rounds onto the upper face set to the lower one. This is the wrapping
/// [`crate::gravity`] applies before a periodic calculation; an integrator
/// that wraps its own positions should use it too.
#[must_use]
pub fn wrap_position(x: [f64; 3], origin: [f64; 3], box_size: f64) -> [f64; 3] {
    std::array::from_fn(|k| {
        let v = x[k] - origin[k];
        let w = v - box_size * (v / box_size).floor();
        let w = if w >= box_size || w < 0.0 { 0.0 } else { w };
        origin[k] + w
    })
}

/// Bins per axis of [`frame_histogram`].
pub const FRAME_BINS: usize = 256;

/// Half-width, in bins, of the slab about a candidate face whose mass
/// [`frame_origin`] minimises: L/32, about the size of a large halo in a
/// cosmological box.
const FRAME_HALF_WIDTH: usize = 8;

/// The mass of the particles at `pos` (any image) in each of
/// [`FRAME_BINS`] slabs per axis of the box `[0, L)` (`3 * FRAME_BINS`
/// values, x bins first). Additive over particles: ranks sum theirs
/// before [`frame_origin`].
#[must_use]
pub fn frame_histogram(pos: &[[f64; 3]], mass: &[f64], box_size: f64) -> Vec<f64> {
    let mut h = vec![0.0; 3 * FRAME_BINS];
    for (x, &m) in pos.iter().zip(mass) {
        let w = wrap_position(*x, [0.0; 3], box_size);
        for k in 0..3 {
            let b = ((w[k] / box_size * FRAME_BINS as f64) as usize).min(FRAME_BINS - 1);
            h[k * FRAME_BINS + b] += m;
        }
    }
    h
}

/// A periodic frame whose faces cut through as little mass as possible:
/// per axis, the bin edge with the least mass within 8 bins (L/32) on
/// either side (the first such edge on ties), from the summed
/// [`frame_histogram`] of every rank.
///
/// Why: the walk's tree is built on positions wrapped into the frame, so a
/// dense clump cut by a face is split between cells at opposite faces of
/// the box, whose moments then describe a "dumbbell" — two far-apart
/// masses — that the `b_max / theta` criterion accepts where its
/// hexadecapole is several percent wrong (measured: 10 times the error of
/// the same particles with the clump inside the frame). The correction
/// itself does not care (see the module docs).
#[must_use]
pub fn frame_origin(histogram: &[f64], box_size: f64) -> [f64; 3] {
    assert_eq!(
        histogram.len(),
        3 * FRAME_BINS,
        "frame_origin: histogram length"
    );
    let b = FRAME_BINS;
    std::array::from_fn(|k| {
        let h = &histogram[k * b..(k + 1) * b];
        let mut best = (f64::INFINITY, 0);
        for c in 0..b {
            let slab: f64 = (0..2 * FRAME_HALF_WIDTH)
                .map(|j| h[(c + b + j - FRAME_HALF_WIDTH) % b])
                .sum();
            if slab < best.0 {
                best = (slab, c);
            }
        }
        best.1 as f64 * box_size / b as f64
    })
}

/// The grid cube of a wrapped unit-box coordinate, and the offset from
/// the cube's centre (units of L).
#[inline]
fn cube_of(xi: [f64; 3], g: usize) -> ([usize; 3], [f64; 3]) {
    let gf = g as f64;
    let c = xi.map(|v| ((v * gf) as usize).min(g - 1));
    let u = [0, 1, 2].map(|k| xi[k] - (c[k] as f64 + 0.5) / gf);
    (c, u)
}

/// `[u_k^0, ..., u_k^p]` per axis.
#[inline]
fn powers(u: [f64; 3], p: usize) -> [[f64; MAX_EWALD_ORDER as usize + 1]; 3] {
    let mut pw = [[1.0; MAX_EWALD_ORDER as usize + 1]; 3];
    for k in 0..3 {
        for e in 1..=p {
            pw[k][e] = pw[k][e - 1] * u[k];
        }
    }
    pw
}

/// The Ewald correction of one force calculation: the Taylor coefficients
/// of the correction potential about the centre of every grid cube.
#[derive(Clone, Debug)]
pub struct Ewald {
    table: Arc<EwaldTable>,
    box_size: f64,
    origin: [f64; 3],
    /// Per cube, the coefficients of the potential's polynomial `sum_b c_b
    /// u^b` (units of L = 1), `c_b = L^b / b!`, and of its gradient:
    /// `[c, d_x, d_y, d_z]` for each `b` of degree below `P`, then `c` for
    /// degree `P` (see [`Ewald::from_moments`]). NaN in the cubes left out
    /// by [`Ewald::from_moments_for`].
    coef: Vec<f64>,
    /// Which cubes have coefficients (all, from [`Ewald::from_moments`]).
    computed: Option<Vec<bool>>,
}

impl Ewald {
    /// The correction for the particles at `pos` (code length, wrapped into
    /// the box) with masses `mass`, on one rank: [`Ewald::source_moments`]
    /// then [`Ewald::from_moments`].
    pub fn new(params: &EwaldParams, pos: &[[f64; 3]], mass: &[f64]) -> Result<Ewald, TreeError> {
        let m = Ewald::source_moments(params, pos, mass)?;
        Ewald::from_moments(params, &m)
    }

    /// Length of the moment vector of [`Ewald::source_moments`].
    #[must_use]
    pub fn moments_len(params: &EwaldParams) -> usize {
        params.grid.pow(3) * count_upto(params.order as usize)
    }

    /// Step 1 of the module docs: the raw moments `sum_j m_j (-s_j)^a / a!`
    /// (units of L = 1) of the particles of every grid cube about its
    /// centre, all cubes concatenated ([`Ewald::moments_len`] values).
    /// Linear in the particles: ranks add theirs (an all-reduce sum) before
    /// [`Ewald::from_moments`].
    pub fn source_moments(
        params: &EwaldParams,
        pos: &[[f64; 3]],
        mass: &[f64],
    ) -> Result<Vec<f64>, TreeError> {
        params.validate()?;
        if mass.len() != pos.len() {
            return Err(TreeError::LengthMismatch {
                field: "mass",
                expected: pos.len(),
                found: mass.len(),
            });
        }
        let g = params.grid;
        let mi = MultiIndex::new(params.order as usize);
        let n = mi.len();
        let l = params.box_size;
        // Counting sort by cube, stable: each cube's particles in index order.
        let origin = params.origin;
        let unit = |x: [f64; 3]| -> [f64; 3] {
            std::array::from_fn(|k| wrap_unit((x[k] - origin[k]) / l))
        };
        let cube_index = |x: [f64; 3]| {
            let (c, _) = cube_of(unit(x), g);
            (c[0] * g + c[1]) * g + c[2]
        };
        let cells: Vec<u32> = pos.par_iter().map(|&x| cube_index(x) as u32).collect();
        let n_cubes = g * g * g;
        let mut start = vec![0usize; n_cubes + 1];
        for &c in &cells {
            start[c as usize + 1] += 1;
        }
        for c in 0..n_cubes {
            start[c + 1] += start[c];
        }
        let mut fill = start.clone();
        let mut sorted = vec![0u32; pos.len()];
        for (i, &c) in cells.iter().enumerate() {
            sorted[fill[c as usize]] = i as u32;
            fill[c as usize] += 1;
        }
        // Each cube's particles in lanes of DOT_LANES, lane l summing
        // particles l, l + DOT_LANES, ... of the cube in index order; the
        // lanes are combined in a fixed order, so the bits depend neither
        // on the thread count nor on the vector width. Cubes in parallel.
        let mut out = vec![0.0; n_cubes * n];
        out.par_chunks_mut(n).enumerate().for_each(|(c, dst)| {
            let members = &sorted[start[c]..start[c + 1]];
            let mut acc = vec![[0.0; DOT_LANES]; n];
            // pw[axis][e][lane]: the lane's offset powers, mass folded into
            // the first axis's (zero in lanes past the cube's particles).
            let mut pw = [[[0.0; DOT_LANES]; MAX_EWALD_ORDER as usize + 1]; 3];
            for chunk in members.chunks(DOT_LANES) {
                for l in 0..DOT_LANES {
                    let (w, m) = match chunk.get(l) {
                        Some(&i) => {
                            let (_, u) = cube_of(unit(pos[i as usize]), g);
                            (powers(u.map(|v| -v), mi.order), mass[i as usize])
                        }
                        None => (powers([0.0; 3], mi.order), 0.0),
                    };
                    for e in 0..=mi.order {
                        pw[0][e][l] = w[0][e] * m;
                        pw[1][e][l] = w[1][e];
                        pw[2][e][l] = w[2][e];
                    }
                }
                for (a, e) in acc.iter_mut().zip(&mi.pows) {
                    let (x, y, z) = (
                        &pw[0][e[0] as usize],
                        &pw[1][e[1] as usize],
                        &pw[2][e[2] as usize],
                    );
                    for l in 0..DOT_LANES {
                        a[l] += x[l] * y[l] * z[l];
                    }
                }
            }
            for k in 0..n {
                dst[k] = sum_lanes(&acc[k]) / mi.fact[k];
            }
        });
        Ok(out)
    }

    /// Steps 2 and 3 of the module docs: the correction from the summed
    /// moments of every rank's particles ([`Ewald::source_moments`]).
    pub fn from_moments(params: &EwaldParams, moments: &[f64]) -> Result<Ewald, TreeError> {
        Ewald::from_moments_for(params, moments, None)
    }

    /// [`Ewald::from_moments`] for the cubes with `needed[c]` alone (all
    /// with `None`): the cube-to-cube sum costs `G^3` source cubes per
    /// target cube whatever the particles, so a force calculation for a few
    /// active particles, or one rank's share, computes only the cubes where
    /// its targets are ([`EwaldParams::cube_index`]). The coefficients of
    /// a computed cube are the same bits either way; [`Ewald::correction`]
    /// must not be asked for a cube left out (its coefficients are NaN).
    pub fn from_moments_for(
        params: &EwaldParams,
        moments: &[f64],
        needed: Option<&[bool]>,
    ) -> Result<Ewald, TreeError> {
        let table = EwaldTable::shared(params)?;
        if let Some(nd) = needed
            && nd.len() != params.grid.pow(3)
        {
            return Err(TreeError::LengthMismatch {
                field: "Ewald needed cubes",
                expected: params.grid.pow(3),
                found: nd.len(),
            });
        }
        if moments.len() != Ewald::moments_len(params) {
            return Err(TreeError::LengthMismatch {
                field: "Ewald moments",
                expected: Ewald::moments_len(params),
                found: moments.len(),
            });
        }
        let g = params.grid;
        let mi = &table.mi;
        let n = mi.len();
        let p = mi.order;
        let n1 = if p >= 1 { count_upto(p - 1) } else { 0 };
        let per = n + 3 * n1;
        let n_cubes = g * g * g;
        // The sum over source cubes S of step 2 is, for each (a, b) pair, a
        // dot product over S: source moments and derivatives are laid out
        // with S contiguous (padded with zeros to whole lanes), so that it
        // runs in DOT_LANES independent lanes instead of a scatter per
        // cube pair (docs/gravity.md, "A 32^3 LambdaCDM box").
        let ns = n_cubes.div_ceil(DOT_LANES) * DOT_LANES;
        let mut mt = vec![0.0; n * ns];
        for s in 0..n_cubes {
            for ia in 0..n {
                mt[ia * ns + s] = moments[s * n + ia];
            }
        }
        let mut coef = vec![0.0; n_cubes * per];
        coef.par_chunks_mut(per).enumerate().for_each(|(t, out)| {
            if needed.is_some_and(|nd| !nd[t]) {
                out.fill(f64::NAN);
                return;
            }
            let ti = [t / (g * g), (t / g) % g, t % g];
            let mut dt = vec![0.0; n * ns];
            for s in 0..n_cubes {
                let si = [s / (g * g), (s / g) % g, s % g];
                for (ig, &d) in table.separation(ti, si).iter().enumerate() {
                    dt[ig * ns + s] = d;
                }
            }
            let mut loc = vec![0.0; n];
            for &[ia, ib, ig] in &table.m2l {
                let (ia, ig) = (ia as usize * ns, ig as usize * ns);
                loc[ib as usize] += dot_lanes(&dt[ig..ig + ns], &mt[ia..ia + ns]);
            }
            // Potential coefficients c_b = L^b / b!, and those of its
            // derivatives, d/du_k sum_b c_b u^b = sum_(b') c_(b'+e_k) (b'_k +
            // 1) u^b'; interleaved as [c, d_x, d_y, d_z] per b' of degree <
            // P, then c alone for degree P.
            let c: Vec<f64> = (0..n).map(|k| loc[k] / mi.fact[k]).collect();
            for (j, bp) in mi.list[..n1].iter().enumerate() {
                out[4 * j] = c[j];
                for k in 0..3 {
                    let mut b = *bp;
                    b[k] += 1;
                    out[4 * j + 1 + k] = c[mi.index(b)] * b[k] as f64;
                }
            }
            out[4 * n1..].copy_from_slice(&c[n1..]);
        });
        Ok(Ewald {
            table,
            box_size: params.box_size,
            origin: params.origin,
            coef,
            computed: needed.map(<[bool]>::to_vec),
        })
    }

    /// The box side `L` (code length).
    #[must_use]
    pub fn box_size(&self) -> f64 {
        self.box_size
    }

    /// Potential and acceleration (G = 1) at `x` (code length, wrapped into
    /// the box) of all images beyond the replica shell of every source,
    /// plus the neutralising background: `(phi, acc)`, `phi` in mass /
    /// length, `acc` in mass / length^2. Add it to the walk's sum over the
    /// replicas.
    #[must_use]
    pub fn correction(&self, x: [f64; 3]) -> (f64, [f64; 3]) {
        let l = self.box_size;
        let g = self.table.grid();
        let mi = &self.table.mi;
        let n = mi.len();
        let p = mi.order;
        let n1 = if p >= 1 { count_upto(p - 1) } else { 0 };
        let per = n + 3 * n1;
        let xi: [f64; 3] = std::array::from_fn(|k| wrap_unit((x[k] - self.origin[k]) / l));
        let (c, u) = cube_of(xi, g);
        let t = (c[0] * g + c[1]) * g + c[2];
        debug_assert!(
            self.computed.as_ref().is_none_or(|c| c[t]),
            "Ewald correction asked for cube {t}, which was left out"
        );
        let cf = &self.coef[t * per..(t + 1) * per];
        let pw = powers(u, p);
        let mono = |e: &[u8; 3]| pw[0][e[0] as usize] * pw[1][e[1] as usize] * pw[2][e[2] as usize];
        let (mut phi, mut grad) = (0.0, [0.0; 3]);
        for (c, e) in cf.chunks_exact(4).zip(&mi.pows[..n1]) {
            let m = mono(e);
            phi += c[0] * m;
            grad[0] += c[1] * m;
            grad[1] += c[2] * m;
            grad[2] += c[3] * m;
        }
        for (c, e) in cf[4 * n1..].iter().zip(&mi.pows[n1..n]) {
            phi += c * mono(e);
        }
        // phi = -f / L; acc = -grad phi = grad_u f / L^2.
        let il2 = 1.0 / (l * l);
        (-phi / l, grad.map(|v| v * il2))
    }
}

/// `zeta = lim_(r->0) (psi(r) - 1/r)` for the zero-mean periodic `1/r` sum
/// `psi` of a unit box: the Madelung constant of the simple cubic lattice
/// in a neutralising background, -2.837297 (an Ewald sum with alpha = 2:
/// images to |n| <= 5, erfc(10) = 2e-45; k to |h| <= 6, exp(-89)).
fn madelung_sc() -> f64 {
    static ZETA: OnceLock<f64> = OnceLock::new();
    *ZETA.get_or_init(|| {
        let mut real = 0.0;
        let mut kspace = 0.0;
        for i in -6i64..=6 {
            for j in -6i64..=6 {
                for k in -6i64..=6 {
                    let n2 = (i * i + j * j + k * k) as f64;
                    if n2 == 0.0 {
                        continue;
                    }
                    let n = n2.sqrt();
                    if n <= 5.0 {
                        real += erfc_slow(ALPHA * n) / n;
                    }
                    kspace += (-PI * PI * n2 / (ALPHA * ALPHA)).exp() / (PI * n2);
                }
            }
        }
        real + kspace - PI / (ALPHA * ALPHA) - ALPHA * TWO_OVER_SQRT_PI
    })
}

/// The potential per unit mass (G = 1) that a particle's own periodic
/// images (all `n != 0`), with their share of the background, exert on it
/// in a box of side `box_size`: `-zeta / L = +2.837297 / L`. Excluded
/// from potentials by convention (see the module docs): subtract `m_i`
/// times this from a sum that includes it.
#[must_use]
pub fn own_images_potential(box_size: f64) -> f64 {
    -madelung_sc() / box_size
}

// ---------------------------------------------------------------------------
// The reference: Ewald-summed direct periodic gravity
// ---------------------------------------------------------------------------

/// Splitting of the reference sum: the real-space cut `r_c` (units of L)
/// and `alpha r_c`; the k-space cut follows as `exp(-k_c^2 / (4 alpha^2))
/// = exp(-(alpha r_c)^2)`.
#[derive(Clone, Copy, Debug)]
struct DirectSplit {
    r_cut: f64,
    x_cut: f64,
}

/// erfc(5.6) = 1.2e-15 and exp(-5.6^2) = 2.4e-14: every neglected term is
/// below 1e-13 of a typical pair term.
const REFERENCE_SPLIT: DirectSplit = DirectSplit {
    r_cut: 0.5,
    x_cut: 5.6,
};

/// Periodic gravity by Ewald summation on every particle: `(acc, pot)`
/// with G = 1, unsoftened, `pot_i = sum_(j != i) m_j phi_per(x_i - x_j)`
/// (zero-mean periodic potential; the particle's own images excluded, as
/// GASOLINE's `direct.pot`: see the module docs), converged to about 1e-13 of a pair
/// term (real space within the minimum image only, `alpha = 11.2 / L`,
/// k-space to `|k| = 125 / L`). O(N^2) plus O(N N_k) with N_k = 16,800;
/// parallel over targets with rayon, deterministic.
///
/// # Panics
///
/// If `pos` and `mass` differ in length or `box_size` is not positive (a
/// caller's bug, not bad input).
#[must_use]
pub fn ewald_direct(pos: &[[f64; 3]], mass: &[f64], box_size: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
    let rows: Vec<usize> = (0..pos.len()).collect();
    ewald_direct_rows(&rows, pos, mass, box_size)
}

/// [`ewald_direct`] for the targets `rows` only (indices into `pos`),
/// in the order given.
///
/// # Panics
///
/// As [`ewald_direct`], and if a row is out of range.
#[must_use]
pub fn ewald_direct_rows(
    rows: &[usize],
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    ewald_direct_split(rows, pos, mass, box_size, REFERENCE_SPLIT)
}

fn ewald_direct_split(
    rows: &[usize],
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
    split: DirectSplit,
) -> (Vec<[f64; 3]>, Vec<f64>) {
    assert_eq!(
        pos.len(),
        mass.len(),
        "ewald_direct: pos and mass lengths differ"
    );
    assert!(
        box_size.is_finite() && box_size > 0.0,
        "ewald_direct: box size {box_size} is not positive"
    );
    assert!(
        rows.iter().all(|&i| i < pos.len()),
        "ewald_direct_rows: a row is out of range"
    );
    // Everything in units of L = 1, scaled at the end.
    let xi: Vec<[f64; 3]> = pos
        .iter()
        .map(|x| x.map(|v| wrap_unit(v / box_size)))
        .collect();
    let alpha = split.x_cut / split.r_cut;
    let rc2 = split.r_cut * split.r_cut;
    let k_cut = 2.0 * alpha * split.x_cut; // |k| = 2 pi |h|
    let h_cut = k_cut / (2.0 * PI);
    let hmax = h_cut.floor() as i64;
    // Half space of h: the +h and -h terms are complex conjugates.
    let mut hs: Vec<([i64; 3], f64)> = Vec::new();
    for hz in 0..=hmax {
        for hy in -hmax..=hmax {
            for hx in -hmax..=hmax {
                let half = hz > 0 || (hz == 0 && (hy > 0 || (hy == 0 && hx > 0)));
                let h2 = (hx * hx + hy * hy + hz * hz) as f64;
                if !half || h2 > h_cut * h_cut {
                    continue;
                }
                // 4 pi / V exp(-k^2 / 4 alpha^2) / k^2, twice (for -h).
                let k2 = 4.0 * PI * PI * h2;
                let w = 2.0 * 4.0 * PI * (-k2 / (4.0 * alpha * alpha)).exp() / k2;
                hs.push(([hx, hy, hz], w));
            }
        }
    }
    let nh = (2 * hmax + 1) as usize;
    // Per-axis phases exp(2 pi i h x), h = -hmax..=hmax.
    let phases = |x: [f64; 3]| -> Vec<[f64; 2]> {
        let mut out = vec![[0.0; 2]; 3 * nh];
        for k in 0..3 {
            for (t, h) in (-hmax..=hmax).enumerate() {
                let (s, c) = (2.0 * PI * h as f64 * x[k]).sin_cos();
                out[k * nh + t] = [c, s];
            }
        }
        out
    };
    let phase_of = |ph: &[[f64; 2]], h: [i64; 3]| -> [f64; 2] {
        let a = ph[(h[0] + hmax) as usize];
        let b = ph[nh + (h[1] + hmax) as usize];
        let c = ph[2 * nh + (h[2] + hmax) as usize];
        let ab = [a[0] * b[0] - a[1] * b[1], a[0] * b[1] + a[1] * b[0]];
        [ab[0] * c[0] - ab[1] * c[1], ab[0] * c[1] + ab[1] * c[0]]
    };
    // Structure factor S(h) = sum_j m_j exp(-2 pi i h.x_j), fixed chunks
    // summed in order.
    let partial: Vec<Vec<[f64; 2]>> = (0..xi.len())
        .collect::<Vec<_>>()
        .par_chunks(1024)
        .map(|chunk| {
            let mut s = vec![[0.0; 2]; hs.len()];
            for &j in chunk {
                let ph = phases(xi[j]);
                for (sk, (h, _)) in s.iter_mut().zip(&hs) {
                    let e = phase_of(&ph, *h);
                    sk[0] += mass[j] * e[0];
                    sk[1] -= mass[j] * e[1];
                }
            }
            s
        })
        .collect();
    let mut sf = vec![[0.0; 2]; hs.len()];
    for p in &partial {
        for (a, b) in sf.iter_mut().zip(p) {
            a[0] += b[0];
            a[1] += b[1];
        }
    }
    let m_total: f64 = mass.iter().sum();
    let background = m_total * PI / (alpha * alpha);
    // A particle's own term in the sums above: its k-space self pair
    // (sum of the weights), its background share and the Gaussian's self
    // energy, which together are its own images' potential (its real-space
    // images lie beyond r_c). Removed, by convention.
    let own_k: f64 = hs.iter().map(|(_, w)| w).sum();
    let own = -own_k + PI / (alpha * alpha) + alpha * TWO_OVER_SQRT_PI;
    let out: Vec<([f64; 3], f64)> = rows
        .par_iter()
        .map(|&i| {
            let x = xi[i];
            // Real space: the minimum image within r_c.
            let mut psi = 0.0;
            let mut a = [0.0; 3];
            for (j, (y, &m)) in xi.iter().zip(mass).enumerate() {
                if j == i {
                    continue;
                }
                let mut d = [x[0] - y[0], x[1] - y[1], x[2] - y[2]];
                for v in &mut d {
                    if *v >= 0.5 {
                        *v -= 1.0;
                    } else if *v < -0.5 {
                        *v += 1.0;
                    }
                }
                let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                if r2 >= rc2 {
                    continue;
                }
                let r = r2.sqrt();
                let e = erfc(alpha * r) / r;
                let b1 = (e + alpha * TWO_OVER_SQRT_PI * (-alpha * alpha * r2).exp()) / r2;
                psi += m * e;
                for k in 0..3 {
                    a[k] -= m * b1 * d[k];
                }
            }
            // k space.
            let ph = phases(x);
            let (mut pk, mut ak) = (0.0, [0.0; 3]);
            for ((h, w), s) in hs.iter().zip(&sf) {
                let e = phase_of(&ph, *h);
                let re = e[0] * s[0] - e[1] * s[1];
                let im = e[0] * s[1] + e[1] * s[0];
                pk += w * re;
                let f = -w * 2.0 * PI * im;
                for k in 0..3 {
                    ak[k] += f * h[k] as f64;
                }
            }
            let pot = -(psi + pk) + background + mass[i] * (alpha * TWO_OVER_SQRT_PI - own);
            let l2 = box_size * box_size;
            ([0, 1, 2].map(|k| (a[k] + ak[k]) / l2), pot / box_size)
        })
        .collect();
    out.into_iter().unzip()
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// Madelung constant of the simple cubic lattice in a neutralising
    /// background (the Ewald self term of a unit cube): `lim_(r->0)
    /// (psi_per(r) - 1/r)` (e.g. Hummer, Pratt & Garcia 1995, xi_EW).
    const ZETA_SC: f64 = -2.837_297_479;

    fn random_box(seed: u64, n: usize, l: f64) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let pos = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random::<f64>() * l))
            .collect();
        let mass = (0..n).map(|_| rng.random_range(0.5..1.5)).collect();
        (pos, mass)
    }

    fn norm(a: [f64; 3]) -> f64 {
        (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
    }

    /// The cubes a calculation asks for get the same bits as from the full
    /// grid; the others are left out (NaN), and a mask of the wrong length
    /// is an error.
    #[test]
    fn needed_cubes_have_the_full_grids_bits() {
        let l = 2.0;
        let (pos, mass) = random_box(7, 300, l);
        let params = EwaldParams {
            order: 6,
            ..EwaldParams::new(l)
        };
        let m = Ewald::source_moments(&params, &pos, &mass).unwrap();
        let full = Ewald::from_moments(&params, &m).unwrap();
        let targets = &pos[..5];
        let mut needed = vec![false; params.grid.pow(3)];
        for &x in targets {
            needed[params.cube_index(x)] = true;
        }
        let part = Ewald::from_moments_for(&params, &m, Some(&needed)).unwrap();
        for &x in targets {
            let (a, b) = (full.correction(x), part.correction(x));
            assert_eq!(a.0.to_bits(), b.0.to_bits());
            for k in 0..3 {
                assert_eq!(a.1[k].to_bits(), b.1[k].to_bits());
            }
        }
        let left_out = needed.iter().filter(|&&n| !n).count();
        assert!(left_out > 0);
        let per = part.coef.len() / needed.len();
        for (t, &n) in needed.iter().enumerate() {
            let c = &part.coef[t * per..(t + 1) * per];
            assert_eq!(c.iter().all(|v| v.is_nan()), !n, "cube {t}");
        }
        assert!(Ewald::from_moments_for(&params, &m, Some(&needed[1..])).is_err());
    }

    #[test]
    fn erfc_matches_known_values_and_both_slow_branches_agree() {
        // Values from the defining integral (Abramowitz & Stegun table 7.1
        // and its continuation).
        for (x, want) in [
            (0.0, 1.0),
            (0.5, 0.479_500_122_186_953_5),
            (1.0, 0.157_299_207_050_285_13),
            (2.0, 0.004_677_734_981_047_266),
            (3.0, 2.209_049_699_858_544e-5),
            (5.0, 1.537_459_794_428_035e-12),
        ] {
            let got = erfc(x);
            // The series and continued fraction carry ~1e-16 absolute
            // error; the table's truncation is below 1e-20.
            assert!((got - want).abs() < 2e-16, "erfc({x}) = {got}, want {want}");
        }
        // The two slow branches meet at 1; the series is good beyond it
        // too, to its ~1e-15 absolute rounding.
        for x in [1.0, 1.5, 2.5] {
            let mut term = x;
            let mut sum = x;
            for n in 1..200 {
                term *= 2.0 * x * x / (2.0 * n as f64 + 1.0);
                sum += term;
            }
            let series = 1.0 - TWO_OVER_SQRT_PI * (-x * x).exp() * sum;
            let mut t = x;
            for n in (1..=200).rev() {
                t = x + 0.5 * n as f64 / t;
            }
            let cf = (-x * x).exp() / (PI.sqrt() * t);
            assert!((series - cf).abs() < 1e-15, "x = {x}: {series} vs {cf}");
        }
        // Table against the slow evaluation between nodes.
        for i in 0..2000 {
            let x = i as f64 * 0.003_7;
            assert!(
                (erfc(x) - erfc_slow(x)).abs() < 1e-15,
                "x = {x}: {} vs {}",
                erfc(x),
                erfc_slow(x)
            );
        }
    }

    #[test]
    fn radial_erf_branches_are_continuous() {
        // The series and the erfc-based form of (1/r d/dr)^m erf(alpha r)/r
        // agree where radial_erf switches between them (alpha r = 2.25).
        let p = 12;
        let (mut a, mut b) = (vec![0.0; p + 1], vec![0.0; p + 1]);
        for r in [1.0, 1.125, 1.25] {
            radial_erf_series(ALPHA, r, &mut a);
            radial_erf_closed(ALPHA, r, &mut b);
            for m in 0..=p {
                // See radial_erf: each branch is good to 2e-12 or better
                // over this range.
                assert!(
                    (a[m] - b[m]).abs() < 3e-12 * a[m].abs(),
                    "r = {r}, m = {m}: {} vs {}",
                    a[m],
                    b[m]
                );
            }
        }
    }

    /// The correction function's derivatives: Laplacian 4 pi (the
    /// background) everywhere in the cube of separations, gradients match
    /// central differences of lower orders, and f(0) is the Madelung
    /// constant less the near images' Newtonian sum.
    #[test]
    fn correction_function_is_smooth_harmonic_plus_background() {
        // Cut-offs beyond the defaults (erfc(7) = 4e-23, exp(-pi^2 4.5^2 /
        // 4) = 2e-22): at GASOLINE's 2.8 the k-space truncation leaves
        // 1e-7 in the Laplacian (each derivative multiplies a dropped mode
        // by 2 pi |h| ~ 19).
        let params = EwaldParams {
            ewald_cut: 3.5,
            ewald_k_cut: 4.5,
            ..EwaldParams::new(1.0)
        };
        let order = 6u8;
        let mi = MultiIndex::new(order as usize);
        let f0 = correction_derivatives(&params, [0.0; 3], order).unwrap();
        let near_newton: f64 = 6.0 + 12.0 / 2f64.sqrt() + 8.0 / 3f64.sqrt();
        assert!(
            (f0[0] - (ZETA_SC - near_newton)).abs() < 1e-8,
            "f(0) = {}, want {}",
            f0[0],
            ZETA_SC - near_newton
        );
        // Odd derivatives vanish at the origin (f is even per axis).
        for (g, v) in mi.list.iter().zip(&f0) {
            if (g[0] + g[1] + g[2]) % 2 == 1 {
                assert!(v.abs() < 1e-10, "{g:?}: {v}");
            }
        }
        let mut rng = Pcg64::seed_from_u64(5);
        for _ in 0..20 {
            let r: [f64; 3] = std::array::from_fn(|_| rng.random_range(-0.95..0.95));
            let d = correction_derivatives(&params, r, order).unwrap();
            for deg in 0..=order as usize - 2 {
                // Rounding: the sums of O(100) image terms carry ~1e-13 of
                // the largest derivative of the degree summed.
                let scale = mi
                    .list
                    .iter()
                    .zip(&d)
                    .filter(|(g, _)| g[0] + g[1] + g[2] == deg + 2)
                    .map(|(_, v)| v.abs())
                    .fold(1.0, f64::max);
                for g in mi.list.iter().filter(|g| g[0] + g[1] + g[2] == deg) {
                    let lap: f64 = (0..3)
                        .map(|k| {
                            let mut h = *g;
                            h[k] += 2;
                            d[mi.index(h)]
                        })
                        .sum();
                    let want = if deg == 0 { 4.0 * PI } else { 0.0 };
                    // The k-space terms of a degree-n derivative are (2 pi
                    // h)^n times their weights, up to ~300 times the sum
                    // at n = 5: 1e-10 of the scale leaves a margin of 20
                    // over the measured 5e-12.
                    assert!(
                        (lap - want).abs() < 1e-10 * scale,
                        "r {r:?} g {g:?}: {lap} (scale {scale})"
                    );
                }
            }
            let h = 1e-5;
            for g in mi.list.iter().filter(|g| g[0] + g[1] + g[2] < 4) {
                for k in 0..3 {
                    let mut rp = r;
                    let mut rm = r;
                    rp[k] += h;
                    rm[k] -= h;
                    let fp = correction_derivatives(&params, rp, order).unwrap();
                    let fm = correction_derivatives(&params, rm, order).unwrap();
                    let fd = (fp[mi.index(*g)] - fm[mi.index(*g)]) / (2.0 * h);
                    let mut up = *g;
                    up[k] += 1;
                    let exact = d[mi.index(up)];
                    // O(h^2 D^3) truncation ~ 1e-9, rounding 1e-16/h.
                    assert!(
                        (fd - exact).abs() < 1e-7 * (1.0 + exact.abs()),
                        "{g:?} +e{k}: {fd} vs {exact}"
                    );
                }
            }
        }
    }

    #[test]
    fn ewald_direct_is_converged() {
        let (pos, mass) = random_box(1, 300, 2.0);
        let rows: Vec<usize> = (0..300).collect();
        let (a0, p0) = ewald_direct(&pos, &mass, 2.0);
        // A different split moves work between real and k space: the sum
        // is the same only if both parts are converged (and right).
        for split in [
            DirectSplit {
                r_cut: 0.4,
                x_cut: 6.0,
            },
            DirectSplit {
                r_cut: 0.5,
                x_cut: 5.0,
            },
        ] {
            let (a1, p1) = ewald_direct_split(&rows, &pos, &mass, 2.0, split);
            let mut worst: f64 = 0.0;
            for i in 0..300 {
                let da = norm([0, 1, 2].map(|k| a1[i][k] - a0[i][k])) / norm(a0[i]);
                let dp = ((p1[i] - p0[i]) / p0[i]).abs();
                worst = worst.max(da).max(dp);
            }
            eprintln!("split {split:?}: worst relative change {worst:.2e}");
            // x_cut 5 leaves erfc(5) = 1.5e-12 and exp(-25) = 1.4e-11 per
            // term, summed over a few hundred: within the issue's 1e-9
            // bound, the default (x_cut 5.6) far below it.
            assert!(worst < 1e-9, "{worst}");
        }
    }

    #[test]
    fn uniform_lattice_feels_no_force_and_has_the_madelung_potential() {
        let n = 16;
        let l = 3.0;
        let d = l / n as f64;
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    pos.push([i, j, k].map(|v| (v as f64 + 0.25) * d));
                }
            }
        }
        let m = 0.7;
        let mass = vec![m; pos.len()];
        let (acc, pot) = ewald_direct(&pos, &mass, l);
        let pull = m / (d * d);
        let worst = acc.iter().map(|a| norm(*a)).fold(0.0, f64::max);
        eprintln!("lattice: max |a| = {:.2e} of G m / d^2", worst / pull);
        // The issue's bound; cancellation of O(4096) terms of size pull
        // leaves a few 1e-14.
        assert!(worst < 1e-12 * pull, "{}", worst / pull);
        for p in &pot {
            // All other lattice sites and their images: -m zeta / d; the
            // particle's own images (excluded) would add -m zeta / L.
            let want = -m * ZETA_SC * (1.0 / d - 1.0 / l);
            // ZETA_SC is known to 10 digits.
            assert!((p - want).abs() < 1e-9 * m / d, "{p} vs {want}");
        }
        // The constant the reference and the tree path use.
        assert!((madelung_sc() - ZETA_SC).abs() < 1e-9, "{}", madelung_sc());
        assert!((own_images_potential(l) + ZETA_SC / l).abs() < 1e-9);
    }

    #[test]
    fn potential_field_has_zero_mean() {
        // One source of mass 1 plus light probes on a regular 16^3 grid:
        // the grid average of a periodic field picks only its Fourier
        // modes on the grid's reciprocal lattice, here |k| >= 2 pi 16 / L,
        // so it differs from the box mean by O(m / (L 16^2)) = 4e-3 m/L;
        // a missing background constant would shift it by pi/4 m/L.
        let l = 1.0;
        let g = 16;
        let mut pos = vec![[0.3137, 0.5521, 0.1789]];
        let mut mass = vec![1.0];
        for i in 0..g {
            for j in 0..g {
                for k in 0..g {
                    pos.push([i, j, k].map(|v| (v as f64 + 0.5) / g as f64));
                    mass.push(1e-30);
                }
            }
        }
        let rows: Vec<usize> = (1..pos.len()).collect();
        let (_, pot) = ewald_direct_rows(&rows, &pos, &mass, l);
        let mean = pot.iter().sum::<f64>() / pot.len() as f64;
        let typical = pot.iter().map(|p| p.abs()).sum::<f64>() / pot.len() as f64;
        eprintln!("probe-grid mean potential {mean:.3e} (mean |phi| {typical:.3e})");
        assert!(mean.abs() < 1e-2, "mean {mean}");
        assert!(typical > 0.1, "the test must probe a field of size ~1");
    }

    #[test]
    fn two_particle_cases() {
        let l = 1.0;
        // Half a box apart along x: a lattice of spacing L/2 along x, every
        // particle a centre of symmetry: no force.
        let pos = [[0.1, 0.2, 0.3], [0.6, 0.2, 0.3]];
        let (acc, pot) = ewald_direct(&pos, &[1.0, 1.0], l);
        for a in &acc {
            assert!(norm(*a) < 1e-12, "{a:?}");
        }
        assert!((pot[0] - pot[1]).abs() < 1e-13);
        // Half a body diagonal apart: a body-centred cubic lattice: no force.
        let pos = [[0.0, 0.0, 0.0], [0.5, 0.5, 0.5]];
        let (acc, _) = ewald_direct(&pos, &[2.0, 2.0], l);
        for a in &acc {
            assert!(norm(*a) < 1e-12, "{a:?}");
        }
        // A close pair: Newton plus the background's linear pull, 4 pi/3
        // rho_2 d with the partner's mean density; cubic symmetry makes the
        // next term O(m d^3 / L^5) (measured 3.7e-5 at d = 0.01), 1e-5 of
        // the background term at d = 0.002.
        let d = 0.002;
        let pos = [[0.5, 0.5, 0.5], [0.5 + d, 0.5, 0.5]];
        let (acc, _) = ewald_direct(&pos, &[1.0, 3.0], l);
        let newton = 3.0 / (d * d);
        let background = -4.0 * PI / 3.0 * 3.0 * d;
        assert!(
            (acc[0][0] - newton - background).abs() < 1e-4 * background.abs(),
            "{} vs {}",
            acc[0][0] - newton,
            background
        );
        assert!(acc[0][1].abs() < 1e-9 && acc[0][2].abs() < 1e-9);
        let want = newton;
        // Momentum: a pair's forces are opposite.
        assert!((acc[0][0] + 3.0 * acc[1][0]).abs() < 1e-9 * want);
    }

    /// The correction against its definition: the Ewald reference minus
    /// the exact sum over the replica shell.
    #[test]
    fn correction_matches_reference_minus_replicas() {
        let l = 2.5;
        let (pos, mass) = random_box(3, 400, l);
        let (acc, pot) = ewald_direct(&pos, &mass, l);
        let params = EwaldParams::new(l);
        let offsets = params.replica_offsets();
        let ew = Ewald::new(&params, &pos, &mass).unwrap();
        let rms = |v: &[f64]| (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt();
        let a_scale = rms(&acc.iter().map(|a| norm(*a)).collect::<Vec<_>>());
        let p_scale = rms(&pot);
        let (mut ea, mut ep) = (Vec::new(), Vec::new());
        let mut corr_size = Vec::new();
        for i in 0..pos.len() {
            let (mut p, mut a) = (0.0, [0.0; 3]);
            for o in &offsets {
                for (j, (y, &m)) in pos.iter().zip(&mass).enumerate() {
                    if j == i && *o == [0.0; 3] {
                        continue;
                    }
                    let d = [0, 1, 2].map(|k| pos[i][k] - y[k] - o[k]);
                    let r = norm(d);
                    p -= m / r;
                    for k in 0..3 {
                        a[k] -= m * d[k] / (r * r * r);
                    }
                }
            }
            let (pc, ac) = ew.correction(pos[i]);
            let pc = pc - mass[i] * own_images_potential(l);
            ea.push(norm([0, 1, 2].map(|k| a[k] + ac[k] - acc[i][k])) / a_scale);
            ep.push((p + pc - pot[i]).abs() / p_scale);
            corr_size.push(norm(ac) / a_scale);
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "correction: |corr| rms {:.3} of rms |a|; error rms {:.2e} max {:.2e} of rms |a|, potential rms {:.2e} max {:.2e} of rms |phi|",
            rms(&corr_size),
            rms(&ea),
            max(&ea),
            rms(&ep),
            max(&ep)
        );
        // The truncation ratio at grid 4 is at most sqrt(3)/5 = 0.35, so
        // order 10 leaves at most 0.35^11 = 1e-5 of the nearest excluded
        // image's pull, typically (ratio ~0.15) 1e-9; measured here: rms
        // 3.5e-9, max 2.7e-8 of the typical |a| (potential 2.5e-9,
        // 2.2e-8), on a correction as large as the total force (the
        // replica block's off-centre pull). Bounds: 3 times that.
        assert!(rms(&corr_size) > 0.3, "the correction must matter here");
        assert!(rms(&ea) < 1e-8 && max(&ea) < 1e-7, "acc error");
        assert!(rms(&ep) < 1e-8 && max(&ep) < 1e-7, "potential error");
    }

    /// The grid cubes' moments are, bit for bit, each lane's sum of
    /// `((m u_x^a) u_y^b) u_z^c` over its particles (lane `l` holding the
    /// cube's particles `l, l + 8, ...` in index order; powers by repeated
    /// multiplication), the lanes then added in order and divided by
    /// `a! b! c!`: the sum written out per particle here.
    #[test]
    fn source_moments_are_the_lane_sums() {
        let l = 1.5;
        let (pos, mass) = random_box(11, 700, l);
        let params = EwaldParams {
            origin: [-0.75; 3],
            ..EwaldParams::new(l)
        };
        let got = Ewald::source_moments(&params, &pos, &mass).unwrap();
        let mi = MultiIndex::new(params.order as usize);
        let n = mi.len();
        let g = params.grid;
        let unit = |x: [f64; 3]| -> [f64; 3] {
            std::array::from_fn(|k| wrap_unit((x[k] - params.origin[k]) / l))
        };
        for c in 0..g * g * g {
            let members: Vec<usize> = (0..pos.len())
                .filter(|&i| params.cube_index(pos[i]) == c)
                .collect();
            let mut lanes = vec![[0.0; DOT_LANES]; n];
            for (j, &i) in members.iter().enumerate() {
                let (_, u) = cube_of(unit(pos[i]), g);
                let mut pw = [[1.0; MAX_EWALD_ORDER as usize + 1]; 3];
                for k in 0..3 {
                    for e in 1..=mi.order {
                        pw[k][e] = pw[k][e - 1] * -u[k];
                    }
                }
                for (a, e) in lanes.iter_mut().zip(&mi.list) {
                    a[j % DOT_LANES] += mass[i] * pw[0][e[0]] * pw[1][e[1]] * pw[2][e[2]];
                }
            }
            for k in 0..n {
                let want = sum_lanes(&lanes[k]) / mi.fact[k];
                assert_eq!(
                    got[c * n + k].to_bits(),
                    want.to_bits(),
                    "cube {c}, moment {k}"
                );
            }
        }
    }

    #[test]
    fn results_do_not_depend_on_thread_count() {
        let (pos, mass) = random_box(4, 5000, 1.0);
        let params = EwaldParams::new(1.0);
        let run = |threads: usize| {
            benzine_mdl::on_threads(threads, || {
                let ew = Ewald::new(&params, &pos, &mass).unwrap();
                let c: Vec<_> = pos[..50].iter().map(|x| ew.correction(*x)).collect();
                let d = ewald_direct_rows(&[0, 7, 4999], &pos, &mass, 1.0);
                (c, d)
            })
        };
        assert_eq!(run(1), run(3));
    }

    #[test]
    fn bad_options_are_errors() {
        let ok = EwaldParams::new(1.0);
        assert!(ok.validate().is_ok());
        for (p, name) in [
            (
                EwaldParams {
                    box_size: 0.0,
                    ..ok
                },
                "box_size",
            ),
            (
                EwaldParams {
                    box_size: f64::NAN,
                    ..ok
                },
                "box_size",
            ),
            (
                EwaldParams {
                    n_replicas: 0,
                    ..ok
                },
                "n_replicas",
            ),
            (
                EwaldParams {
                    ewald_cut: -1.0,
                    ..ok
                },
                "ewald_cut",
            ),
            (
                EwaldParams {
                    ewald_k_cut: 1e9,
                    ..ok
                },
                "ewald_k_cut",
            ),
            (EwaldParams { order: 0, ..ok }, "ewald_order"),
            (EwaldParams { grid: 0, ..ok }, "ewald_grid"),
        ] {
            match p.validate() {
                Err(TreeError::BadOption { name: n, .. }) => assert_eq!(n, name),
                other => panic!("{p:?}: {other:?}"),
            }
        }
        assert!(matches!(
            Ewald::new(&ok, &[[0.0; 3]], &[]),
            Err(TreeError::LengthMismatch { field: "mass", .. })
        ));
    }
}
