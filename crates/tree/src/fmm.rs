//! Cell-cell interactions: the fast multipole method on the k-d tree
//! (Dehnen 2002, "A hierarchical O(N) force calculation algorithm", J.
//! Comput. Phys. 179, 27; Potter, Stadel & Teyssier 2017, PKDGRAV3).
//!
//! # Expansions
//!
//! Multi-indices `alpha = (a_x, a_y, a_z)`, `|alpha| = a_x + a_y + a_z`,
//! `alpha! = a_x! a_y! a_z!`, `y^alpha = y_x^a_x y_y^a_y y_z^a_z`. The Taylor
//! coefficients of `1/|r|` are `T_alpha(R) = d^alpha (1/|R|) / alpha!`. A
//! source cell B with moments `Q_beta` about its centre `c_B` (the
//! trace-free moments of [`crate::moments`], each stored component the
//! tensor element; the trace-free and raw moments give the same field
//! because every `T` is harmonic) has the potential (G = 1)
//!
//! ```text
//! phi_B(x) = sum_beta S_beta T_beta(x - c_B),   S_beta = -(-1)^|beta| Q_beta,
//! ```
//!
//! and about the centre `c_A` of a sink cell A, `x = c_A + y`, `R = c_A -
//! c_B`, the local (Taylor) expansion is (M2L)
//!
//! ```text
//! phi_B(c_A + y) = sum_gamma L_gamma y^gamma,
//! L_gamma = sum_beta C(beta + gamma, beta) S_beta T_(beta + gamma)(R),
//! ```
//!
//! `C(alpha, beta) = alpha! / (beta! (alpha - beta)!)`. At multipole order
//! `p` the sums keep `|beta| <= p` and `|beta| + |gamma| <= p + 1`, so the
//! local expansion has order `p + 1` and the force it gives order `p`:
//! the neglected terms of the potential and of the force are both of
//! relative size `(b/d)^(p+1)`, as for the particle-cell walk's multipoles
//! ([`crate::moments::m2p`]). The truncation is symmetric in the two
//! cells (the pairs of orders kept in `m_A a_A` are those kept in `m_B
//! a_B`), and `T(-R) = (-1)^|alpha| T(R)` holds bit for bit in the
//! recurrence below, so the two directions of an interaction use the same
//! derivatives: the net force of an accepted pair is zero to round-off.
//!
//! `T` comes from the recurrence of the Taylor coefficients of `1/r`
//! (`n = |alpha|`):
//!
//! ```text
//! n |R|^2 T_alpha = -(2n - 1) sum_i R_i T_(alpha - e_i) - (n - 1) sum_i T_(alpha - 2 e_i).
//! ```
//!
//! L2L (shift to a child's centre, `d = c_child - c_A`) is exact for the
//! polynomial: `L'_gamma = sum_(alpha >= gamma) C(alpha, gamma) L_alpha
//! d^(alpha - gamma)`. L2P: `phi = sum L_gamma y^gamma`, `a = -grad phi`.
//!
//! # The walk
//!
//! A dual-tree traversal from (root, root): a cell meets itself by its two
//! children meeting themselves and each other; two cells A and B are
//! accepted when `r_A + r_B < theta d` (`r` the cell's `b_max` about its
//! centre of mass, `d` the distance of the centres) and no particle pair
//! between them is softened (`d >= r_A + r_B + eps_A + eps_B`). An accepted
//! pair whose particle count product is at most [`SMALL_PAIR`] is summed
//! particle by particle (exact and cheaper); other accepted pairs are M2L
//! both ways. A rejected pair splits its bigger cell (the one that is not
//! a bucket); two buckets are summed particle by particle with the
//! softened kernel ([`crate::softening::p2p`]). Each pair is found once;
//! both cells then list it.
//!
//! Determinism: the traversal's pair lists are concatenated in a fixed
//! order however rayon splits it; each sink cell then sums its own
//! interactions in that order (the two directions of a pair are computed
//! by their two sinks from the same bits), and the downward pass is per
//! cell. The result is the same bits for any thread count.
//!
//! Scope: open boundaries on one rank ([`crate::gravity`] refuses periodic
//! boxes, several ranks and the relative criterion with this walk).
//! Measurements: docs/gravity.md, "Cell-cell interactions (FMM)".

use crate::kdtree::{Cell, LEAF, Tree};
use crate::moments::HighMoments;
use crate::softening::{p2p_select, pair_eps};
use crate::walk::{Interaction, WalkStats};
use rayon::prelude::*;
use std::sync::OnceLock;

/// Accepted pairs of cells with at most this many particle pairs
/// (`count_A * count_B`) are summed particle by particle: an M2L both
/// ways at order 4 costs about as many flops as 64 pairs.
pub const SMALL_PAIR: u64 = 64;

/// The highest multipole order of the cell-cell walk (its local
/// expansions have one order more).
pub const MAX_FMM_ORDER: u8 = 6;

/// Cells of at least this many particles split the traversal into rayon
/// tasks (below, a task's work is too small to pay for its spawn).
const PARALLEL_PAIRS: u32 = 2048;

/// Number of multi-indices of degree `<= n`.
const fn n_upto(n: usize) -> usize {
    (n + 1) * (n + 2) * (n + 3) / 6
}

/// Position of multi-index `(a, b, c)` in graded order (by degree, then as
/// the moments' components: `(b+c)(b+c+1)/2 + c` within a degree).
const fn graded(a: usize, b: usize, c: usize) -> usize {
    let n = a + b + c;
    let s = b + c;
    let below = if n == 0 { 0 } else { n_upto(n - 1) };
    below + s * (s + 1) / 2 + c
}

fn factorial(n: usize) -> f64 {
    (1..=n).map(|k| k as f64).product()
}

/// `C(alpha, beta)` for `beta <= alpha` componentwise.
fn multi_binom(alpha: [usize; 3], beta: [usize; 3]) -> f64 {
    (0..3)
        .map(|i| factorial(alpha[i]) / (factorial(beta[i]) * factorial(alpha[i] - beta[i])))
        .product()
}

/// Room for the components of a local expansion of order up to
/// [`MAX_FMM_ORDER`] + 1 (120), a power of two so that masking an index
/// proves it in bounds.
const NMAX: usize = 128;

/// An index into an `[f64; NMAX]`, masked (a no-op for valid indices) so
/// that the compiler drops the bounds check in the M2L loop.
#[inline(always)]
fn ix(k: u8) -> usize {
    k as usize & (NMAX - 1)
}

/// The index tables of one multipole order `p` (local order `p + 1`).
#[derive(Debug)]
struct Tables {
    /// Multipole order.
    p: usize,
    /// The multi-indices of degree `<= p + 1`, in graded order.
    idx: Vec<[usize; 3]>,
    /// `1 / alpha!` per index.
    inv_fact: Vec<f64>,
    /// M2L terms `(gamma, beta, beta + gamma)`, `|beta| <= p`, `|beta| +
    /// |gamma| <= p + 1`, `|beta| != 1` (the dipole is zero about the
    /// centre of mass), in the scaled form `gamma! L_gamma = sum_beta
    /// (S_beta / beta!) D_(beta + gamma)` with `D_alpha = alpha! T_alpha =
    /// d^alpha (1/|R|)`: `C(beta + gamma, beta) T_(beta + gamma) =
    /// D_(beta + gamma) / (beta! gamma!)`, so no coefficient is needed.
    m2l: Vec<[u8; 3]>,
    /// The same terms grouped by `gamma` (the table is in `gamma` order):
    /// `(gamma, start, end)` into `m2l`.
    m2l_rows: Vec<(u8, usize, usize)>,
    /// L2L terms `(gamma, alpha, alpha - gamma, C(alpha, gamma))`.
    l2l: Vec<(u16, u16, u16, f64)>,
    /// The recurrence for `D`, flattened: index `k >= 1`'s terms are
    /// `rec[rec_start[k]..rec_start[k + 1]]`, each `(coefficient, kind,
    /// source)`: kind 0..3 multiplies by `R_kind`, kind 3 by 1; the sum is
    /// then divided by `|R|^2`.
    rec: Vec<(f64, u8, u8)>,
    rec_start: Vec<usize>,
}

impl Tables {
    fn new(p: usize) -> Tables {
        let big = p + 1;
        let mut idx = Vec::new();
        for n in 0..=big {
            for s in 0..=n {
                for c in 0..=s {
                    idx.push([n - s, s - c, c]);
                }
            }
        }
        assert!(idx.len() <= NMAX);
        let at = |a: [usize; 3]| graded(a[0], a[1], a[2]);
        let deg = |a: [usize; 3]| a[0] + a[1] + a[2];
        let inv_fact = idx
            .iter()
            .map(|a| 1.0 / (factorial(a[0]) * factorial(a[1]) * factorial(a[2])))
            .collect();
        let mut m2l = Vec::new();
        for &g in &idx {
            for &b in &idx {
                let (db, dg) = (deg(b), deg(g));
                if db > p || db == 1 || db + dg > big {
                    continue;
                }
                let s = [b[0] + g[0], b[1] + g[1], b[2] + g[2]];
                m2l.push([at(g) as u8, at(b) as u8, at(s) as u8]);
            }
        }
        let mut m2l_rows: Vec<(u8, usize, usize)> = Vec::new();
        for (k, t) in m2l.iter().enumerate() {
            match m2l_rows.last_mut() {
                Some(r) if r.0 == t[0] => r.2 = k + 1,
                _ => m2l_rows.push((t[0], k, k + 1)),
            }
        }
        let mut l2l = Vec::new();
        for &g in &idx {
            for &a in &idx {
                if (0..3).all(|i| a[i] >= g[i]) {
                    let d = [a[0] - g[0], a[1] - g[1], a[2] - g[2]];
                    l2l.push((at(g) as u16, at(a) as u16, at(d) as u16, multi_binom(a, g)));
                }
            }
        }
        // n |R|^2 D_alpha = -(2n-1) sum_i alpha_i R_i D_(alpha - e_i)
        //                   - (n-1) sum_i alpha_i (alpha_i - 1) D_(alpha - 2 e_i)
        // (the recurrence of the module docs for T, times alpha!).
        let mut rec = Vec::new();
        let mut rec_start = vec![0, 0];
        for &a in &idx[1..] {
            let n = deg(a) as f64;
            for i in 0..3 {
                if a[i] >= 1 {
                    let mut s = a;
                    s[i] -= 1;
                    let c = -(2.0 * n - 1.0) * a[i] as f64 / n;
                    rec.push((c, i as u8, at(s) as u8));
                }
            }
            for i in 0..3 {
                if a[i] >= 2 {
                    let mut s = a;
                    s[i] -= 2;
                    let c = -(n - 1.0) * (a[i] * (a[i] - 1)) as f64 / n;
                    rec.push((c, 3, at(s) as u8));
                }
            }
            rec_start.push(rec.len());
        }
        Tables {
            p,
            idx,
            inv_fact,
            m2l,
            m2l_rows,
            l2l,
            rec,
            rec_start,
        }
    }

    /// The tables of order `p` (1..=[`MAX_FMM_ORDER`]), built once.
    fn of(p: u8) -> &'static Tables {
        static T: [OnceLock<Tables>; MAX_FMM_ORDER as usize + 1] =
            [const { OnceLock::new() }; MAX_FMM_ORDER as usize + 1];
        let p = p.clamp(1, MAX_FMM_ORDER);
        T[p as usize].get_or_init(|| Tables::new(p as usize))
    }

    /// Components of a local expansion (degree `<= p + 1`).
    fn n_local(&self) -> usize {
        self.idx.len()
    }

    /// Components of a multipole (degree `<= p`).
    fn n_multi(&self) -> usize {
        n_upto(self.p)
    }
}

/// `D_alpha(r) = d^alpha (1/|r|)` for every `alpha` of degree `<= p + 1`,
/// into `d` (graded order): the reference for [`derivatives_lanes`].
#[cfg(test)]
fn derivatives(tab: &Tables, r: [f64; 3], d: &mut [f64; NMAX]) {
    let r2 = r[0] * r[0] + r[1] * r[1] + r[2] * r[2];
    let inv_r2 = 1.0 / r2;
    d[0] = inv_r2.sqrt();
    let f = [r[0], r[1], r[2], 1.0];
    for k in 1..tab.n_local() {
        let mut v = 0.0;
        for &(c, kind, s) in &tab.rec[tab.rec_start[k]..tab.rec_start[k + 1]] {
            v += c * f[kind as usize & 3] * d[ix(s)];
        }
        d[k & (NMAX - 1)] = v * inv_r2;
    }
}

/// The scaled signed moments `S_beta / beta!`, `S_beta = -(-1)^|beta|
/// Q_beta`, of a cell to order `p` (graded order; the dipole zero), from
/// its [`Cell::moments`] and, at orders 5 and 6, its [`HighMoments`].
fn signed_moments(tab: &Tables, cell: &Cell, high: Option<&HighMoments>, s: &mut [f64]) {
    s.fill(0.0);
    let m = &cell.moments;
    let ranks: [&[f64]; 7] = match high {
        Some(h) => [&[], &[], &m.q2, &m.q3, &m.q4, &h.q5, &h.q6],
        None => [&[], &[], &m.q2, &m.q3, &m.q4, &[], &[]],
    };
    s[0] = -m.m;
    for n in 2..=tab.p.min(6) {
        let sign = if n % 2 == 0 { -1.0 } else { 1.0 };
        let base = n_upto(n - 1);
        for (k, q) in ranks[n].iter().enumerate() {
            s[base + k] = sign * q * tab.inv_fact[base + k];
        }
    }
}

/// M2L: add to the scaled local expansion `l` (`gamma! L_gamma`) the field
/// of the scaled signed moments `s` whose derivatives (at `R = c_sink -
/// c_source`) are `d`: the reference for [`m2l_lanes`].
#[cfg(test)]
fn m2l(tab: &Tables, s: &[f64; NMAX], d: &[f64; NMAX], l: &mut [f64; NMAX]) {
    for &[g, b, a] in &tab.m2l {
        l[ix(g)] += s[ix(b)] * d[ix(a)];
    }
}

/// Sources taken at once by [`m2l_lanes`]: one AVX-512 vector of f64.
const LANES: usize = 8;

/// [`derivatives`] at `LANES` offsets at once, `r[axis][lane]`.
#[inline]
fn derivatives_lanes(tab: &Tables, r: &[[f64; LANES]; 3], d: &mut [[f64; LANES]; NMAX]) {
    let mut inv_r2 = [0.0; LANES];
    for l in 0..LANES {
        let r2 = r[0][l] * r[0][l] + r[1][l] * r[1][l] + r[2][l] * r[2][l];
        inv_r2[l] = 1.0 / r2;
        d[0][l] = inv_r2[l].sqrt();
    }
    let f = [r[0], r[1], r[2], [1.0; LANES]];
    for k in 1..tab.n_local() {
        let mut v = [0.0; LANES];
        for &(c, kind, s) in &tab.rec[tab.rec_start[k]..tab.rec_start[k + 1]] {
            let fk = &f[kind as usize & 3];
            let ds = &d[ix(s)];
            for l in 0..LANES {
                v[l] += c * fk[l] * ds[l];
            }
        }
        let dk = &mut d[k & (NMAX - 1)];
        for l in 0..LANES {
            dk[l] = v[l] * inv_r2[l];
        }
    }
}

/// [`m2l`] for `LANES` sources at once (scaled signed moments
/// `s[component][lane]`, derivatives `d[component][lane]`), added lane by
/// lane to `l[component][lane]`; the caller sums the lanes in a fixed
/// order at the end. Each component's terms are summed in a register
/// before one store.
#[inline]
fn m2l_lanes(
    tab: &Tables,
    s: &[[f64; LANES]; NMAX],
    d: &[[f64; LANES]; NMAX],
    l: &mut [[f64; LANES]; NMAX],
) {
    for &(g, start, end) in &tab.m2l_rows {
        let mut v = l[ix(g)];
        for &[_, b, a] in &tab.m2l[start..end] {
            let (sb, da) = (&s[ix(b)], &d[ix(a)]);
            for k in 0..LANES {
                v[k] += sb[k] * da[k];
            }
        }
        l[ix(g)] = v;
    }
}

/// The scaled local expansion `gamma! L_gamma` to the Taylor coefficients
/// `L_gamma`, into `out`.
fn to_taylor(tab: &Tables, l: &[f64; NMAX], out: &mut [f64]) {
    for (k, o) in out.iter_mut().enumerate() {
        *o = l[k & (NMAX - 1)] * tab.inv_fact[k];
    }
}

/// `[1, v, ..., v^n]` per axis, `n = p + 1`.
fn powers(n: usize, v: [f64; 3]) -> [[f64; 8]; 3] {
    v.map(|x| {
        let mut p = [1.0; 8];
        for k in 1..=n {
            p[k] = p[k - 1] * x;
        }
        p
    })
}

/// L2L: the local expansion `l` about its centre, re-expanded about the
/// point at offset `d` from it, added to `out`.
fn l2l(tab: &Tables, l: &[f64], d: [f64; 3], out: &mut [f64]) {
    let pw = powers(tab.p + 1, d);
    for &(g, a, dd, c) in &tab.l2l {
        let e = tab.idx[dd as usize];
        out[g as usize] += c * l[a as usize] * pw[0][e[0]] * pw[1][e[1]] * pw[2][e[2]];
    }
}

/// L2P: the potential and acceleration (G = 1) at offset `y` from the
/// centre of the local expansion `l`.
fn l2p(tab: &Tables, l: &[f64], y: [f64; 3]) -> (f64, [f64; 3]) {
    let pw = powers(tab.p + 1, y);
    let mut phi = 0.0;
    let mut acc = [0.0; 3];
    for (k, a) in tab.idx.iter().enumerate() {
        let lk = l[k];
        phi += lk * pw[0][a[0]] * pw[1][a[1]] * pw[2][a[2]];
        for i in 0..3 {
            if a[i] > 0 {
                let mut e = *a;
                e[i] -= 1;
                acc[i] -= lk * a[i] as f64 * pw[0][e[0]] * pw[1][e[1]] * pw[2][e[2]];
            }
        }
    }
    (phi, acc)
}

/// The softened pair sums on particle `si` (tree index `i`) from the
/// sources `sx` (`[x, y, z, m, eps]`, a multiple of [`LANES`] long, tree
/// indices `sidx`; `i` itself is skipped): `(phi, acc, max (m_i + m_j) /
/// r^3)` (the last 0 unless `grav_step`). The kernel is
/// [`p2p_select`], the same bits as [`crate::softening::p2p`]; lanes are
/// summed in a fixed order.
#[inline]
fn p2p_lanes(
    si: &crate::kdtree::Source,
    i: u32,
    sx: &[[f64; 5]],
    sidx: &[u32],
    grav_step: bool,
) -> (f64, [f64; 3], f64) {
    let mut pot = [0.0; LANES];
    let mut acc = [[0.0; LANES]; 3];
    let mut rho = [0.0f64; LANES];
    for (chunk, idx) in sx.chunks_exact(LANES).zip(sidx.chunks_exact(LANES)) {
        for l in 0..LANES {
            let sj = &chunk[l];
            let dx = [si.pos[0] - sj[0], si.pos[1] - sj[1], si.pos[2] - sj[2]];
            let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
            // The particle itself adds nothing (not even its softened
            // self-potential).
            let m = if idx[l] == i { 0.0 } else { sj[3] };
            let (phi, g) = p2p_select(r2, m, pair_eps(si.eps, sj[4]));
            pot[l] += phi;
            for d in 0..3 {
                acc[d][l] -= g * dx[d];
            }
            if grav_step {
                let q = if r2 > 0.0 && m > 0.0 {
                    (si.mass + m) / (r2 * r2.sqrt())
                } else {
                    0.0
                };
                rho[l] = rho[l].max(q);
            }
        }
    }
    let sum = |v: &[f64; LANES]| v.iter().sum::<f64>();
    (
        sum(&pot),
        [sum(&acc[0]), sum(&acc[1]), sum(&acc[2])],
        rho.iter().copied().fold(0.0, f64::max),
    )
}

/// The pairs a traversal found.
#[derive(Default)]
struct Pairs {
    /// Accepted pairs for M2L both ways.
    m2l: Vec<(u32, u32)>,
    /// Pairs summed particle by particle (both ways; `(a, a)` a bucket
    /// with itself).
    p2p: Vec<(u32, u32)>,
    /// Pairs examined.
    examined: u64,
}

impl Pairs {
    fn append(&mut self, mut o: Pairs) {
        self.m2l.append(&mut o.m2l);
        self.p2p.append(&mut o.p2p);
        self.examined += o.examined;
    }
}

/// The traversal's inputs.
struct Traversal<'a> {
    cells: &'a [Cell],
    theta: f64,
}

impl Traversal<'_> {
    /// Cell `a` with itself.
    fn own(&self, a: u32) -> Pairs {
        let c = &self.cells[a as usize];
        if c.is_leaf() {
            let mut p = Pairs::default();
            p.p2p.push((a, a));
            p.examined = 1;
            return p;
        }
        let (l, r) = (a + 1, c.right);
        if c.count >= PARALLEL_PAIRS {
            let ((mut x, y), z) = rayon::join(
                || rayon::join(|| self.own(l), || self.own(r)),
                || self.mutual(l, r),
            );
            x.append(y);
            x.append(z);
            x
        } else {
            let mut x = self.own(l);
            x.append(self.own(r));
            x.append(self.mutual(l, r));
            x
        }
    }

    /// Two distinct cells, neither inside the other.
    fn mutual(&self, a: u32, b: u32) -> Pairs {
        let mut out = Pairs::default();
        self.mutual_into(a, b, &mut out);
        out
    }

    fn mutual_into(&self, a: u32, b: u32, out: &mut Pairs) {
        out.examined += 1;
        let (ca, cb) = (&self.cells[a as usize], &self.cells[b as usize]);
        let d2 = dist2(ca.com, cb.com);
        let rr = ca.b_max + cb.b_max;
        let soft = rr + ca.eps_max + cb.eps_max;
        if rr * rr < self.theta * self.theta * d2 && soft * soft <= d2 {
            if u64::from(ca.count) * u64::from(cb.count) <= SMALL_PAIR {
                out.p2p.push((a, b));
            } else {
                out.m2l.push((a, b));
            }
            return;
        }
        if ca.is_leaf() && cb.is_leaf() {
            out.p2p.push((a, b));
            return;
        }
        // Split the bigger cell (a bucket cannot be split).
        let split_a = !ca.is_leaf() && (cb.is_leaf() || ca.b_max >= cb.b_max);
        let (big, other, cbig) = if split_a { (a, b, ca) } else { (b, a, cb) };
        let (l, r) = (big + 1, cbig.right);
        // Keep the pair's orientation (a first) so that the lists do not
        // depend on which cell was split.
        let pair = |x: u32| if split_a { (x, other) } else { (other, x) };
        if cbig.count >= PARALLEL_PAIRS && self.cells[other as usize].count >= PARALLEL_PAIRS {
            let (x, y) = rayon::join(
                || {
                    let (p, q) = pair(l);
                    self.mutual(p, q)
                },
                || {
                    let (p, q) = pair(r);
                    self.mutual(p, q)
                },
            );
            out.append(x);
            out.append(y);
        } else {
            let (p, q) = pair(l);
            self.mutual_into(p, q, out);
            let (p, q) = pair(r);
            self.mutual_into(p, q, out);
        }
    }
}

fn dist2(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
}

/// Per-sink lists in compressed rows: `start[k]..start[k + 1]` of `src`
/// are the sources of sink `k`, in the order the pairs were found.
struct Rows {
    start: Vec<usize>,
    src: Vec<u32>,
}

/// The rows of `pairs` over `n` sinks, each pair listed under both cells
/// (once for a cell with itself). `sink_of` maps a pair's cell to the
/// sinks that receive it (a P2P pair's non-bucket cell: its buckets).
fn rows(n: usize, pairs: &[(u32, u32)], sinks: impl Fn(u32, &mut dyn FnMut(u32))) -> Rows {
    let mut count = vec![0usize; n + 1];
    let each = |f: &mut dyn FnMut(u32, u32)| {
        for &(a, b) in pairs {
            sinks(a, &mut |s| f(s, b));
            if a != b {
                sinks(b, &mut |s| f(s, a));
            }
        }
    };
    each(&mut |s, _| count[s as usize + 1] += 1);
    for k in 0..n {
        count[k + 1] += count[k];
    }
    let mut fill = count.clone();
    let mut src = vec![0u32; count[n]];
    each(&mut |s, o| {
        src[fill[s as usize]] = o;
        fill[s as usize] += 1;
    });
    Rows { start: count, src }
}

/// The cell-cell walk's forces on every particle of `tree` (G = 1, tree
/// order), with opening angle `theta`, multipole order `order`
/// (1..=[`MAX_FMM_ORDER`]; orders 5 and 6 read `high`, the tree's
/// [`Tree::high_moments`]), and each particle's largest `(m_i + m_j) /
/// r^3` over its particle pairs if `grav_step`. Every particle is
/// computed; `active` (tree order) only selects which ones are counted in
/// the statistics and returned non-zero.
pub fn fmm(
    tree: &Tree,
    high: &[HighMoments],
    theta: f64,
    order: u8,
    grav_step: bool,
    active: Option<&[bool]>,
) -> (Vec<Interaction>, WalkStats) {
    let n = tree.sources.len();
    let mut out = vec![Interaction::default(); n];
    let mut stats = WalkStats::default();
    if tree.cells.is_empty() {
        return (out, stats);
    }
    let tab = Tables::of(order);
    let cells = &tree.cells;
    let nc = cells.len();
    let pairs = Traversal { cells, theta }.own(0);
    stats.cells_opened = pairs.examined;

    // Subtree ends in preorder, for a cell's buckets.
    let mut end = vec![0u32; nc];
    for i in (0..nc).rev() {
        end[i] = if cells[i].is_leaf() {
            i as u32 + 1
        } else {
            end[cells[i].right as usize]
        };
    }
    let m2l_rows = rows(nc, &pairs.m2l, |c, f| f(c));
    let p2p_rows = rows(nc, &pairs.p2p, |c, f| {
        for k in c..end[c as usize] {
            if cells[k as usize].is_leaf() {
                f(k);
            }
        }
    });

    // M2L per sink cell, its sources in list order.
    let nl = tab.n_local();
    let nm = tab.n_multi();
    let high_of = |k: usize| (order > 4).then(|| &high[k]);
    let signed: Vec<f64> = {
        let mut s = vec![0.0; nc * nm];
        s.par_chunks_mut(nm)
            .enumerate()
            .for_each(|(k, sk)| signed_moments(tab, &cells[k], high_of(k), sk));
        s
    };
    let mut local = vec![0.0; nc * nl];
    local.par_chunks_mut(nl).enumerate().for_each(|(k, lk)| {
        // The sources in batches of LANES, the last padded with a zero
        // mass at unit distance.
        let mut d = [[0.0; LANES]; NMAX];
        let mut s = [[0.0; LANES]; NMAX];
        let mut acc = [[0.0; LANES]; NMAX];
        let ck = cells[k].com;
        for batch in m2l_rows.src[m2l_rows.start[k]..m2l_rows.start[k + 1]].chunks(LANES) {
            let mut r = [[0.0; LANES]; 3];
            r[0] = [1.0; LANES];
            for sk in s.iter_mut().take(nm) {
                *sk = [0.0; LANES];
            }
            for (lane, &b) in batch.iter().enumerate() {
                let cb = cells[b as usize].com;
                for i in 0..3 {
                    r[i][lane] = ck[i] - cb[i];
                }
                for (c, v) in signed[b as usize * nm..(b as usize + 1) * nm]
                    .iter()
                    .enumerate()
                {
                    s[c][lane] = *v;
                }
            }
            derivatives_lanes(tab, &r, &mut d);
            m2l_lanes(tab, &s, &d, &mut acc);
        }
        let mut l = [0.0; NMAX];
        for (c, v) in acc.iter().enumerate().take(nl) {
            l[c] = v.iter().sum();
        }
        to_taylor(tab, &l, lk);
    });

    // L2L down the tree: parents come before children in preorder.
    for i in 0..nc {
        let c = &cells[i];
        if c.is_leaf() {
            continue;
        }
        let (head, tail) = local.split_at_mut((i + 1) * nl);
        let parent = &head[i * nl..];
        for child in [i + 1, c.right as usize] {
            let cc = cells[child].com;
            let d = [cc[0] - c.com[0], cc[1] - c.com[1], cc[2] - c.com[2]];
            let off = (child - i - 1) * nl;
            l2l(tab, parent, d, &mut tail[off..off + nl]);
        }
    }

    // Per bucket: L2P and the particle pairs.
    let n_m2l_above: Vec<u32> = {
        let mut v = vec![0u32; nc];
        for i in 0..nc {
            let own = (m2l_rows.start[i + 1] - m2l_rows.start[i]) as u32;
            v[i] += own;
            let c = &cells[i];
            if !c.is_leaf() {
                let here = v[i];
                v[i + 1] += here;
                v[c.right as usize] += here;
            }
        }
        v
    };
    let buckets: Vec<u32> = (0..nc as u32)
        .filter(|&k| cells[k as usize].right == LEAF)
        .collect();
    let per_bucket: Vec<Vec<Interaction>> = buckets
        .par_iter()
        .map(|&k| {
            let c = &cells[k as usize];
            let lk = &local[k as usize * nl..(k as usize + 1) * nl];
            let srcs = &p2p_rows.src[p2p_rows.start[k as usize]..p2p_rows.start[k as usize + 1]];
            // The pair sources of the bucket, gathered once in lanes
            // (positions, mass, softening, tree index; padding has zero
            // mass far away).
            let n_src: usize = srcs.iter().map(|&b| cells[b as usize].count as usize).sum();
            let n_pad = n_src.div_ceil(LANES) * LANES;
            let mut sx = vec![[0.0; 5]; n_pad];
            let mut sidx = vec![u32::MAX; n_pad];
            let mut at = 0;
            for &b in srcs {
                let cb = &cells[b as usize];
                for j in cb.first..cb.first + cb.count {
                    let sj = &tree.sources[j as usize];
                    sx[at] = [sj.pos[0], sj.pos[1], sj.pos[2], sj.mass, sj.eps];
                    sidx[at] = j;
                    at += 1;
                }
            }
            for v in &mut sx[at..] {
                *v = [1e300, 0.0, 0.0, 0.0, 0.0];
            }
            (c.first..c.first + c.count)
                .map(|i| {
                    let si = &tree.sources[i as usize];
                    let y = [
                        si.pos[0] - c.com[0],
                        si.pos[1] - c.com[1],
                        si.pos[2] - c.com[2],
                    ];
                    let (mut pot, mut acc) = l2p(tab, lk, y);
                    let (p, a, rho_max) = p2p_lanes(si, i, &sx, &sidx, grav_step);
                    pot += p;
                    for d in 0..3 {
                        acc[d] += a[d];
                    }
                    Interaction {
                        acc,
                        pot,
                        n_pp: n_src as u32,
                        n_pc: n_m2l_above[k as usize],
                        pair_rho_max: rho_max,
                    }
                })
                .collect()
        })
        .collect();
    for (&k, v) in buckets.iter().zip(per_bucket) {
        let c = &cells[k as usize];
        let first = c.first as usize;
        let mut any = false;
        for (off, it) in v.into_iter().enumerate() {
            let i = first + off;
            if active.is_none_or(|a| a[i]) {
                stats.targets += 1;
                stats.pp += u64::from(it.n_pp);
                stats.pc += u64::from(it.n_pc);
                out[i] = it;
                any = true;
            }
        }
        stats.buckets += u64::from(any);
    }
    (out, stats)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::moments::{Moments, centre_of_mass};
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// `n` particles of unequal mass in the unit ball about `at`.
    fn ball(seed: u64, n: usize, at: [f64; 3]) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let mut pos = Vec::new();
        let mut mass = Vec::new();
        while pos.len() < n {
            let v: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
            if v[0] * v[0] + v[1] * v[1] + v[2] * v[2] <= 1.0 {
                pos.push([at[0] + v[0], at[1] + v[1], at[2] + v[2]]);
                mass.push(rng.random_range(0.5..1.5));
            }
        }
        (pos, mass)
    }

    fn direct(x: [f64; 3], pos: &[[f64; 3]], mass: &[f64]) -> (f64, [f64; 3]) {
        let mut phi = 0.0;
        let mut a = [0.0; 3];
        for (p, m) in pos.iter().zip(mass) {
            let d = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            phi -= m / r;
            for k in 0..3 {
                a[k] -= m * d[k] / (r * r * r);
            }
        }
        (phi, a)
    }

    /// A source cell's signed moments at order `p` about its centre of
    /// mass.
    fn source(p: u8, pos: &[[f64; 3]], mass: &[f64]) -> ([f64; 3], Vec<f64>) {
        let (_, com) = centre_of_mass(pos, mass);
        let tab = Tables::of(p);
        let cell = Cell {
            com,
            moments: Moments::from_particles(com, pos, mass),
            ..Cell::default()
        };
        let high = HighMoments::from_particles(com, pos, mass);
        let mut s = [0.0; NMAX];
        signed_moments(tab, &cell, Some(&high), &mut s[..tab.n_multi()]);
        (com, s.to_vec())
    }

    /// The Taylor coefficients about a sink centre at offset `r` from the
    /// source centre of the scaled signed moments `s` (M2L).
    fn local_of(tab: &Tables, s: &[f64], r: [f64; 3]) -> Vec<f64> {
        let mut d = [0.0; NMAX];
        derivatives(tab, r, &mut d);
        let mut sa = [0.0; NMAX];
        sa.copy_from_slice(s);
        let mut l = [0.0; NMAX];
        m2l(tab, &sa, &d, &mut l);
        let mut out = vec![0.0; tab.n_local()];
        to_taylor(tab, &l, &mut out);
        out
    }

    #[test]
    fn derivatives_match_finite_differences() {
        // D_alpha = d^alpha (1/r): check each degree from the one below by
        // central differences along an axis where alpha is non-zero.
        let tab = Tables::of(6);
        let r = [0.7, -1.1, 0.4];
        let mut t = [0.0; NMAX];
        derivatives(tab, r, &mut t);
        assert_eq!(t[0], 1.0 / (r[0] * r[0] + r[1] * r[1] + r[2] * r[2]).sqrt());
        let h = 1e-5;
        for (k, a) in tab.idx.iter().enumerate().skip(1) {
            let i = (0..3).find(|&i| a[i] > 0).unwrap();
            let mut lower = *a;
            lower[i] -= 1;
            let kl = graded(lower[0], lower[1], lower[2]);
            let at = |dx: f64| {
                let mut rr = r;
                rr[i] += dx;
                let mut tt = [0.0; NMAX];
                derivatives(tab, rr, &mut tt);
                tt[kl]
            };
            let fd = (at(h) - at(-h)) / (2.0 * h);
            let want = t[k];
            // Central differences: truncation O(h^2) of the next
            // derivatives (<= 1e4 here) ~ 1e-6, rounding 1e-16 * 1e3 / h
            // ~ 1e-8; the derivatives reach 1e4 at degree 7.
            assert!(
                (fd - want).abs() < 1e-7 * want.abs().max(1.0),
                "alpha {a:?}: {fd} vs {want}"
            );
        }
        // D(-r) = (-1)^|alpha| D(r) bit for bit (the mutual interaction).
        let mut tm = [0.0; NMAX];
        derivatives(tab, r.map(|v| -v), &mut tm);
        for (k, a) in tab.idx.iter().enumerate() {
            let sign = if (a[0] + a[1] + a[2]) % 2 == 0 {
                1.0
            } else {
                -1.0
            };
            assert_eq!(tm[k], sign * t[k], "alpha {a:?}");
        }
    }

    /// RMS relative errors (phi, |a|) of M2L + L2P at sink points in balls
    /// of radius 1 at distance `d` in 40 directions from a source of
    /// radius 1 (RMS over directions separates the orders, as in the
    /// moments' test).
    fn m2l_errors(p: u8, d: f64) -> (f64, f64) {
        let tab = Tables::of(p);
        // A flattened, bent source, so that every multipole order is
        // present (a symmetric one has small odd moments, and the next
        // order would set the potential's slope).
        let (mut pos, mass) = ball(1, 60, [0.0; 3]);
        for x in &mut pos {
            x[1] *= 0.6;
            x[2] *= 0.3;
            x[0] = 0.7 * x[0] + 0.5 * x[1] * x[1] / 0.36 - 0.2;
        }
        let (cb, s) = source(p, &pos, &mass);
        let (dirs, _) = ball(5, 40, [0.0; 3]);
        let (mut ep, mut ea, mut n) = (0.0, 0.0, 0.0);
        for (k, v) in dirs.iter().enumerate() {
            let len = (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt();
            let ca = [0, 1, 2].map(|i| cb[i] + d * v[i] / len);
            let l = local_of(tab, &s, [ca[0] - cb[0], ca[1] - cb[1], ca[2] - cb[2]]);
            let (sinks, _) = ball(100 + k as u64, 10, ca);
            for x in &sinks {
                let (p0, a0) = direct(*x, &pos, &mass);
                let (p1, a1) = l2p(tab, &l, [x[0] - ca[0], x[1] - ca[1], x[2] - ca[2]]);
                ep += ((p1 - p0) / p0).powi(2);
                let da = [a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]];
                ea += (da[0] * da[0] + da[1] * da[1] + da[2] * da[2])
                    / (a0[0] * a0[0] + a0[1] * a0[1] + a0[2] * a0[2]);
                n += 1.0;
            }
        }
        ((ep / n).sqrt(), (ea / n).sqrt())
    }

    /// M2L + L2P converges as `(b/d)^(p+1)` at every order 1..=6.
    #[test]
    fn m2l_converges_with_order() {
        let (d1, d2) = (6.0, 24.0);
        let mut last = (f64::INFINITY, f64::INFINITY);
        for p in 1..=MAX_FMM_ORDER {
            let e1 = m2l_errors(p, d1);
            let e2 = m2l_errors(p, d2);
            let sp = (e1.0 / e2.0).ln() / (d2 / d1).ln();
            let sa = (e1.1 / e2.1).ln() / (d2 / d1).ln();
            eprintln!(
                "order {p}: d = 6: phi {:.2e} acc {:.2e}; d = 24: phi {:.2e} acc {:.2e}; slopes {sp:.2} {sa:.2} (want {})",
                e1.0,
                e1.1,
                e2.0,
                e2.1,
                p + 1
            );
            // The force's leading neglected terms are of degree p + 1 in
            // (b/d), from both truncations (the multipole's at |beta| = p +
            // 1 and the local's at |gamma| = p + 2); the next ones (relative
            // O(b/d) <= 1/3 at d = 6) shift the slope over a factor 4 in d
            // by up to ln(1.33)/ln(4) ~ 0.2; allow 0.4, as the particle-cell
            // test does. The potential's local truncation is one degree
            // higher, so its slope is p + 1 where the source's order-(p+1)
            // moment dominates and up to p + 2 where it is small: it must
            // be at least p + 1 less the same 0.4.
            let want = f64::from(p) + 1.0;
            assert!(
                sp > want - 0.4 && sp < want + 1.4,
                "order {p}: phi slope {sp}"
            );
            assert!((sa - want).abs() < 0.4, "order {p}: acc slope {sa}");
            assert!(e1.0 < last.0 && e1.1 < last.1, "order {p} not better");
            last = e1;
        }
    }

    /// L2L is exact: the shifted expansion evaluates to the same values.
    #[test]
    fn l2l_is_exact() {
        for p in [2u8, 4, 6] {
            let tab = Tables::of(p);
            let (pos, mass) = ball(3, 30, [0.0; 3]);
            let (cb, s) = source(p, &pos, &mass);
            let ca = [5.0, 3.0, -2.0];
            let l = local_of(tab, &s, [ca[0] - cb[0], ca[1] - cb[1], ca[2] - cb[2]]);
            let d = [0.3, -0.2, 0.25];
            let mut lc = vec![0.0; tab.n_local()];
            l2l(tab, &l, d, &mut lc);
            for y in [[0.1, 0.2, -0.3], [-0.4, 0.0, 0.1]] {
                let (p0, a0) = l2p(tab, &l, [y[0] + d[0], y[1] + d[1], y[2] + d[2]]);
                let (p1, a1) = l2p(tab, &lc, y);
                // Both evaluate the same polynomial: rounding of ~100
                // terms, a few ulps of the sums.
                assert!(
                    (p1 - p0).abs() < 1e-13 * p0.abs(),
                    "order {p}: {p1} vs {p0}"
                );
                let s0 = (a0[0] * a0[0] + a0[1] * a0[1] + a0[2] * a0[2]).sqrt();
                for k in 0..3 {
                    assert!(
                        (a1[k] - a0[k]).abs() < 1e-12 * s0,
                        "order {p}: {a1:?} vs {a0:?}"
                    );
                }
            }
        }
    }

    /// M2L + L2P at the sink centre equals the particle-cell walk's M2P of
    /// the same moments at order p to the order-(p+1) local terms: at the
    /// centre (y = 0) only L_0 and L_(e_i) enter, which carry every
    /// multipole order up to p exactly.
    #[test]
    fn m2l_at_the_centre_is_m2p() {
        let (pos, mass) = ball(4, 40, [0.0; 3]);
        for p in 1..=4u8 {
            let tab = Tables::of(p);
            let (cb, s) = source(p, &pos, &mass);
            let r = [4.0, -2.5, 3.0];
            let l = local_of(tab, &s, r);
            let (p1, a1) = l2p(tab, &l, [0.0; 3]);
            let mom = Moments::from_particles(cb, &pos, &mass);
            let (p0, a0) = crate::moments::m2p(r, &mom, p);
            // Two summation orders of the same terms.
            assert!(
                (p1 - p0).abs() < 1e-13 * p0.abs(),
                "order {p}: {p1} vs {p0}"
            );
            let s0 = (a0[0] * a0[0] + a0[1] * a0[1] + a0[2] * a0[2]).sqrt();
            for k in 0..3 {
                assert!(
                    (a1[k] - a0[k]).abs() < 1e-13 * s0,
                    "order {p}: {a1:?} vs {a0:?}"
                );
            }
        }
    }

    /// The lane kernels give the scalar references' bits (the same terms
    /// in the same order).
    #[test]
    fn lane_kernels_match_the_scalar_ones() {
        for p in [1u8, 4, 6] {
            let tab = Tables::of(p);
            let mut r = [[0.0; LANES]; 3];
            let mut s = [[0.0; LANES]; NMAX];
            let mut srcs = Vec::new();
            for l in 0..LANES {
                let (pos, mass) = ball(20 + l as u64, 12, [0.0; 3]);
                let (_, sl) = source(p, &pos, &mass);
                for c in 0..NMAX {
                    s[c][l] = sl[c];
                }
                let off = [3.0 + l as f64, -2.0 + 0.5 * l as f64, 1.5];
                for i in 0..3 {
                    r[i][l] = off[i];
                }
                srcs.push((sl, off));
            }
            let mut d = [[0.0; LANES]; NMAX];
            derivatives_lanes(tab, &r, &mut d);
            let mut acc = [[0.0; LANES]; NMAX];
            m2l_lanes(tab, &s, &d, &mut acc);
            for (l, (sl, off)) in srcs.iter().enumerate() {
                let mut ds = [0.0; NMAX];
                derivatives(tab, *off, &mut ds);
                let mut sa = [0.0; NMAX];
                sa.copy_from_slice(sl);
                let mut ls = [0.0; NMAX];
                m2l(tab, &sa, &ds, &mut ls);
                for c in 0..tab.n_local() {
                    assert_eq!(d[c][l], ds[c], "order {p} lane {l} D {c}");
                    assert_eq!(acc[c][l], ls[c], "order {p} lane {l} L {c}");
                }
            }
        }
    }

    // The Plummer test at theta 0.7, order 4 (4000 particles, eps 0.01):
    // measured rms 4.55e-3, max 0.1045, potential max 7.04e-3; bounds 1.2
    // times. (The particle-cell walk at the same theta: 4.9e-4: the
    // cell-cell criterion on both sizes is looser at equal theta; see
    // docs/gravity.md for equal accuracy.)
    const FMM4_RMS: f64 = 5.5e-3;
    const FMM4_MAX: f64 = 0.126;
    const FMM4_POT: f64 = 8.5e-3;
    // Eps 0.05-0.30, theta 0.7, order 4: measured rms 4.17e-3, max
    // 8.48e-2; bounds 1.2 times.
    const SOFT_RMS: f64 = 5.0e-3;
    const SOFT_MAX: f64 = 0.102;

    /// RMS and maximum relative acceleration error of `a` against `b`.
    fn errors(a: &[[f64; 3]], b: &[[f64; 3]]) -> (f64, f64) {
        let mut s = 0.0;
        let mut mx: f64 = 0.0;
        for (x, y) in a.iter().zip(b) {
            let d = ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
            let e = d / (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
            s += e * e;
            mx = mx.max(e);
        }
        ((s / a.len() as f64).sqrt(), mx)
    }

    /// `|sum m a| / sum m |a|`.
    fn net_momentum(mass: &[f64], acc: &[[f64; 3]]) -> f64 {
        let mut net = [0.0; 3];
        let mut tot = 0.0;
        for (m, a) in mass.iter().zip(acc) {
            for k in 0..3 {
                net[k] += m * a[k];
            }
            tot += m * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        }
        (net[0] * net[0] + net[1] * net[1] + net[2] * net[2]).sqrt() / tot
    }

    fn cell_cell(order: u8) -> crate::gravity::GravityOptions {
        crate::gravity::GravityOptions {
            order,
            walk: crate::gravity::Walk::CellCell,
            ..crate::gravity::GravityOptions::default()
        }
    }

    /// The cell-cell walk against the softened direct sum on a Plummer
    /// sphere, at every order; its net force beside the particle-cell
    /// walk's.
    #[test]
    fn plummer_against_direct_summation() {
        use crate::direct::direct_gravity;
        use crate::gravity::{GravityOptions, gravity};
        use benzine_particles::plummer::plummer;
        let p = plummer(4000, 1.0, 1.0, 0.01, 11);
        let (acc_d, pot_d) = direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        let mut last = f64::INFINITY;
        for order in 1..=MAX_FMM_ORDER {
            let r = gravity(&p.pos, &p.mass, &p.eps, &cell_cell(order)).unwrap();
            let (rms, max) = errors(&r.acc, &acc_d);
            let pot = r
                .pot
                .iter()
                .zip(&pot_d)
                .map(|(a, b)| ((a - b) / b).abs())
                .fold(0.0, f64::max);
            let mom = net_momentum(&p.mass, &r.acc);
            eprintln!(
                "cell-cell order {order}: rms {rms:.3e} max {max:.3e} pot {pot:.3e} net momentum {mom:.2e}; {:.1} pp + {:.1} m2l per particle",
                r.stats.pp as f64 / 4000.0,
                r.stats.pc as f64 / 4000.0
            );
            assert!(rms < last, "order {order}: rms {rms} not below {last}");
            last = rms;
            // Mutual interactions: the net force is round-off (issue 15's
            // bound 1e-13; measured 1.7e-17 to 2.9e-17 at orders 1-6,
            // against 7.6e-6 for the particle-cell walk).
            assert!(mom < 1e-13, "order {order}: net momentum {mom:.3e}");
            if order == 4 {
                // See FMM4_RMS.
                assert!(
                    rms < FMM4_RMS && max < FMM4_MAX && pot < FMM4_POT,
                    "rms {rms} max {max} pot {pot}"
                );
            }
        }
        let pc = gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default()).unwrap();
        let mom = net_momentum(&p.mass, &pc.acc);
        eprintln!("particle-cell order 4: net momentum {mom:.2e}");
    }

    /// The same bits for 1, 2 and 3 threads, with an active subset, and
    /// the inactive particles zero.
    #[test]
    fn thread_count_does_not_change_the_bits() {
        use crate::gravity::gravity_collective;
        use benzine_mdl::threads::ThreadsMdl;
        use benzine_particles::plummer::plummer;
        // Enough particles for the traversal to split into tasks
        // (PARALLEL_PAIRS).
        let p = plummer(20_000, 1.0, 1.0, 0.01, 3);
        let active: Vec<bool> = (0..p.pos.len()).map(|i| i % 3 != 0).collect();
        for order in [4u8, 6] {
            let run = |threads: usize, act: Option<&[bool]>| {
                benzine_mdl::on_threads(threads, || {
                    gravity_collective(
                        &ThreadsMdl::single(),
                        &p.pos,
                        &p.mass,
                        &p.eps,
                        act,
                        &cell_cell(order),
                    )
                    .unwrap()
                })
            };
            let one = run(1, None);
            for t in [2, 3] {
                let r = run(t, None);
                assert_eq!(r.acc, one.acc, "order {order}, {t} threads");
                assert_eq!(r.pot, one.pot, "order {order}, {t} threads");
            }
            let some = run(2, Some(&active));
            for i in 0..p.pos.len() {
                if active[i] {
                    assert_eq!(some.acc[i], one.acc[i]);
                    assert_eq!(some.pot[i], one.pot[i]);
                } else {
                    assert_eq!((some.acc[i], some.pot[i]), ([0.0; 3], 0.0));
                }
            }
        }
    }

    /// Large unequal softenings: no softened pair may be taken by M2L.
    #[test]
    fn large_unequal_softenings_against_direct_summation() {
        use crate::direct::direct_gravity;
        use crate::gravity::gravity;
        use benzine_particles::plummer::plummer;
        let mut p = plummer(3000, 1.0, 1.0, 0.0, 5);
        for (i, e) in p.eps.iter_mut().enumerate() {
            *e = 0.05 + 0.25 * ((i * 7919) % 1000) as f64 / 1000.0;
        }
        let (acc_d, _) = direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        let r = gravity(&p.pos, &p.mass, &p.eps, &cell_cell(4)).unwrap();
        let (rms, max) = errors(&r.acc, &acc_d);
        eprintln!("cell-cell eps 0.05-0.30: rms {rms:.3e} max {max:.3e}");
        // See SOFT_RMS: every softened pair is summed directly, so
        // the error is the expansions' alone.
        assert!(rms < SOFT_RMS && max < SOFT_MAX, "rms {rms} max {max}");
    }

    /// Periodic boxes, the relative criterion and several ranks are
    /// refused, naming the option.
    #[test]
    fn unsupported_cases_are_refused() {
        use crate::gravity::{GravityOptions, gravity, gravity_collective};
        use benzine_mdl::Mdl;
        use benzine_mdl::threads::ThreadsMdl;
        let pos = [[0.0; 3], [1.0, 0.0, 0.0]];
        for opts in [
            GravityOptions {
                periodic: Some(4.0),
                ..cell_cell(4)
            },
            GravityOptions {
                rel_tol: Some(0.01),
                ..cell_cell(4)
            },
        ] {
            let e = gravity(&pos, &[1.0; 2], &[0.0; 2], &opts).unwrap_err();
            assert!(e.to_string().contains("walk"), "{e}");
        }
        let errs = ThreadsMdl::run(2, |mdl| {
            let r = mdl.rank().0;
            gravity_collective(mdl, &pos[r..=r], &[1.0], &[0.0], None, &cell_cell(4))
                .unwrap_err()
                .to_string()
        });
        for e in errs {
            assert!(e.contains("walk") || e.contains("another rank"), "{e}");
        }
        // Two particles: exactly Newtonian.
        let r = gravity(&pos, &[1.0; 2], &[0.0; 2], &cell_cell(4)).unwrap();
        assert_eq!(r.acc, vec![[1.0, 0.0, 0.0], [-1.0, 0.0, 0.0]]);
        assert_eq!(r.pot, vec![-1.0, -1.0]);
    }
}
