//! Reduced (trace-free) Cartesian multipole moments to hexadecapole order
//! ([`Moments`]), and orders 5 and 6 beside them ([`HighMoments`]):
//! particle-to-multipole (P2M), the shift of a child's moments to its
//! parent's centre (M2M), and multipole-to-particle evaluation (M2P).
//!
//! # Expansion
//!
//! For a particle at offset `x` from the expansion centre and a field point
//! at offset `r` (`|x| < |r|`), the Legendre series of `1/|r - x|` written
//! with Cartesian tensors is (Applequist 1989; Stadel 2001, ch. 2; the same
//! reduced moments as PKDGRAV/GASOLINE)
//!
//! ```text
//! 1/|r - x| = sum_n (2n-1)!!/n! * TF(x^n) : r^n / |r|^(2n+1),
//! ```
//!
//! where `x^n` is the n-fold outer product, `TF` removes all traces, and `:`
//! contracts all n indices (`TF(x^n) : r^n = |x|^n |r|^n n!/(2n-1)!! P_n`).
//! With the trace-free moments `Q_n = sum_j m_j TF(x_j^n)` the potential
//! (G = 1) is
//!
//! ```text
//! phi(r) = -sum_n c_n (Q_n : r^n) / |r|^(2n+1),   c_n = (2n-1)!!/n!
//!                                                 = 1, 1, 3/2, 5/2, 35/8, 63/8, 231/16,
//! ```
//!
//! and, from `grad[(Q_n:r^n) |r|^-(2n+1)] = n (Q_n:r^(n-1)) |r|^-(2n+1)
//! - (2n+1)(Q_n:r^n) |r|^-(2n+3) r`, the acceleration is
//!
//! ```text
//! a(r) = sum_n c_n [ n (Q_n : r^(n-1)) |r|^-(2n+1) - (2n+1) (Q_n : r^n) |r|^-(2n+3) r ].
//! ```
//!
//! Moments are taken about the centre of mass, so `Q_1 = 0` and the dipole
//! is not stored. Truncating after order `p` leaves a relative error of
//! order `(b/|r|)^(p+1)`, `b` the cluster's radius about its centre.
//!
//! # Shift (M2M)
//!
//! Trace parts are of the form `sym(delta ⊗ Y)`, and so stay so after
//! multiplying by `d`; hence the trace-free moments about a new centre
//! depend only on the trace-free moments about the old one:
//! `Q'_n = TF[ sum_k binom(n,k) sym(Q_k ⊗ d^(n-k)) ]`, `d = old - new`. In
//! components with multi-indices this is the binomial expansion
//! `S'_alpha = sum_(beta <= alpha) C(alpha, beta) Q_beta d^(alpha - beta)`,
//! followed by removal of traces.
//!
//! # Storage
//!
//! A symmetric rank-n tensor is stored by its `(n+1)(n+2)/2` independent
//! components in lexicographic order of sorted index tuples:
//!
//! - rank 2: `xx, xy, xz, yy, yz, zz`;
//! - rank 3: `xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz, yzz, zzz`;
//! - rank 4: `xxxx, xxxy, xxxz, xxyy, xxyz, xxzz, xyyy, xyyz, xyzz, xzzz,
//!   yyyy, yyyz, yyzz, yzzz, zzzz`;
//! - ranks 5 and 6 the same way (21 and 28 components).
//!
//! The component with `a` x's, `b` y's and `c` z's sits at index
//! `(b+c)(b+c+1)/2 + c` (independent of the rank). Each stored value is
//! the tensor element itself (not multiplied by its multiplicity).
//!
//! Units: masses in code mass units, offsets in code length units in the
//! frame of the positions given (comoving or physical); `Q_n` in mass ×
//! length^n.

/// The highest expansion order of [`Moments`] (4 = hexadecapole).
pub const MAX_ORDER: u8 = 4;

/// The highest expansion order with [`HighMoments`] added (6 =
/// tetrahexacontapole).
pub const MAX_HIGH_ORDER: u8 = 6;

/// Mass and trace-free multipole moments of a set of particles about a
/// centre (normally their centre of mass), to hexadecapole order.
///
/// The dipole is not stored: it is zero about the centre of mass. Component
/// order is documented in the [module docs](self). The struct is plain old
/// data (256 bytes, no padding) so that cells can be sent between ranks.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct Moments {
    /// Total mass `sum m_j` (code mass units).
    pub m: f64,
    /// Trace-free quadrupole `sum m TF(x x)`: `xx, xy, xz, yy, yz, zz`
    /// (mass × length^2).
    pub q2: [f64; 6],
    /// Trace-free octupole `sum m TF(x x x)`:
    /// `xxx, xxy, xxz, xyy, xyz, xzz, yyy, yyz, yzz, zzz` (mass × length^3).
    pub q3: [f64; 10],
    /// Trace-free hexadecapole `sum m TF(x x x x)`: `xxxx, xxxy, xxxz, xxyy,
    /// xxyz, xxzz, xyyy, xyyz, xyzz, xzzz, yyyy, yyyz, yyzz, yzzz, zzzz`
    /// (mass × length^4).
    pub q4: [f64; 15],
}

/// Trace-free moments of orders 5 and 6 about the same centre as the
/// [`Moments`] they extend, for expansions beyond hexadecapole
/// ([`m2p_high`]). Kept apart from [`Moments`] so that a tree evaluated at
/// order 4 or below neither builds nor carries them.
///
/// Component order as for [`Moments`] (see the [module docs](self)):
/// `(b+c)(b+c+1)/2 + c` for `b` y's and `c` z's. Plain old data (392
/// bytes), so they can be sent between ranks.
#[derive(Clone, Copy, Debug, PartialEq, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub struct HighMoments {
    /// Trace-free order-5 moment `sum m TF(x^5)` (mass × length^5).
    pub q5: [f64; 21],
    /// Trace-free order-6 moment `sum m TF(x^6)` (mass × length^6).
    pub q6: [f64; 28],
}

impl Default for HighMoments {
    fn default() -> Self {
        HighMoments::ZERO
    }
}

/// Index of the component with `b` y's and `c` z's (any number of x's).
const fn comp_index(b: usize, c: usize) -> usize {
    let s = b + c;
    s * (s + 1) / 2 + c
}

/// The `(x, y, z)` index counts of each component of a rank-n tensor, in
/// storage order.
const fn counts<const N: usize>(n: usize) -> [[usize; 3]; N] {
    let mut out = [[0; 3]; N];
    let mut k = 0;
    let mut s = 0;
    while s <= n {
        let mut c = 0;
        while c <= s {
            out[k] = [n - s, s - c, c];
            k += 1;
            c += 1;
        }
        s += 1;
    }
    out
}

/// For each component `k` of a rank-n tensor, the indices in rank n+1 of
/// the components with one more y and one more z (one more x keeps `k`).
const fn raise<const N: usize>(n: usize) -> [[usize; 2]; N] {
    let cnt = counts::<N>(n);
    let mut out = [[0; 2]; N];
    let mut k = 0;
    while k < N {
        let [_, b, c] = cnt[k];
        out[k] = [comp_index(b + 1, c), comp_index(b, c + 1)];
        k += 1;
    }
    out
}

const UP1: [[usize; 2]; 3] = raise::<3>(1);
const UP2: [[usize; 2]; 6] = raise::<6>(2);
const UP3: [[usize; 2]; 10] = raise::<10>(3);
const UP4: [[usize; 2]; 15] = raise::<15>(4);
const UP5: [[usize; 2]; 21] = raise::<21>(5);

/// Contract a symmetric rank-(n+1) tensor `t` (M components) with `r` on
/// one index, giving the rank-n tensor (N components): 5N flops, as one
/// multiply and two fused multiply-adds per component. `mul_add` rounds
/// once, identically on every machine (in hardware where the CPU has FMA,
/// in software otherwise), so the bits do not depend on the build target.
#[inline(always)]
fn contract<const N: usize, const M: usize>(
    t: &[f64; M],
    up: &[[usize; 2]; N],
    r: [f64; 3],
) -> [f64; N] {
    // Explicit loops, not `std::array::from_fn`: that is a generic std
    // function whose inlining into the walk's kernels depended on how the
    // crate happened to be split into codegen units (measured: a 4x slower
    // walk when it was not inlined).
    let mut out = [0.0; N];
    for k in 0..N {
        out[k] = t[up[k][1]].mul_add(r[2], t[up[k][0]].mul_add(r[1], t[k] * r[0]));
    }
    out
}

/// `a · b` with fused multiply-adds (see [`contract`]).
#[inline(always)]
fn dot(a: [f64; 3], b: [f64; 3]) -> f64 {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

const fn binom(n: usize, k: usize) -> f64 {
    // Rows 0..=6 suffice for order 6.
    const T: [[f64; 7]; 7] = [
        [1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 1.0, 0.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 2.0, 1.0, 0.0, 0.0, 0.0, 0.0],
        [1.0, 3.0, 3.0, 1.0, 0.0, 0.0, 0.0],
        [1.0, 4.0, 6.0, 4.0, 1.0, 0.0, 0.0],
        [1.0, 5.0, 10.0, 10.0, 5.0, 1.0, 0.0],
        [1.0, 6.0, 15.0, 20.0, 15.0, 6.0, 1.0],
    ];
    T[n][k]
}

/// `(2k - 1)!!` for `k` in 0..=3 (`(-1)!! = 1`): the number of ways to
/// pair `2k` indices.
const fn pairings(k: usize) -> f64 {
    const T: [f64; 4] = [1.0, 1.0, 3.0, 15.0];
    T[k]
}

/// `[1, v, v^2, ..., v^6]` for each axis.
fn powers(v: [f64; 3]) -> [[f64; 7]; 3] {
    v.map(|a| {
        [
            1.0,
            a,
            a * a,
            a * a * a,
            a * a * a * a,
            a * a * a * a * a,
            a * a * a * a * a * a,
        ]
    })
}

#[cfg(test)]
fn index_of(alpha: [usize; 3]) -> usize {
    comp_index(alpha[1], alpha[2])
}

/// One term `ways * (tr^kk S)_gamma` of a component's trace correction
/// ([`remove_traces`]).
#[derive(Clone, Copy, Debug)]
struct TraceTerm {
    /// The component.
    k: u8,
    /// How many traces, 1 to 3.
    kk: u8,
    /// `gamma`'s storage index at rank `n - 2 kk`.
    g: u8,
    /// `prod_i C(alpha_i, 2 k_i) (2 k_i - 1)!!` (an exact integer).
    ways: f64,
}

/// The number of trace terms of rank `n`.
const fn trace_term_count(n: usize) -> usize {
    let mut total = 0;
    let mut s = 0;
    while s <= n {
        let mut c = 0;
        while c <= s {
            let alpha = [n - s, s - c, c];
            let mut kk = 1;
            while kk <= n / 2 {
                let mut kx = kk + 1;
                while kx > 0 {
                    kx -= 1;
                    let mut ky = kk - kx + 1;
                    while ky > 0 {
                        ky -= 1;
                        let kz = kk - kx - ky;
                        if 2 * kx <= alpha[0] && 2 * ky <= alpha[1] && 2 * kz <= alpha[2] {
                            total += 1;
                        }
                    }
                }
                kk += 1;
            }
            c += 1;
        }
        s += 1;
    }
    total
}

/// The trace terms of rank `n` in [`remove_traces_loops`]' order:
/// components in storage order, then `kk` ascending, then `k_x`, `k_y`
/// descending, with the same `ways` products.
const fn trace_terms<const T: usize>(n: usize) -> [TraceTerm; T] {
    let mut out = [TraceTerm {
        k: 0,
        kk: 0,
        g: 0,
        ways: 0.0,
    }; T];
    let mut t = 0;
    let mut k = 0;
    let mut s = 0;
    while s <= n {
        let mut c = 0;
        while c <= s {
            let alpha = [n - s, s - c, c];
            let mut kk = 1;
            while kk <= n / 2 {
                let mut kx = kk + 1;
                while kx > 0 {
                    kx -= 1;
                    let mut ky = kk - kx + 1;
                    while ky > 0 {
                        ky -= 1;
                        let kz = kk - kx - ky;
                        let kv = [kx, ky, kz];
                        if 2 * kx <= alpha[0] && 2 * ky <= alpha[1] && 2 * kz <= alpha[2] {
                            // As `.product()` over the axes: 1 times each.
                            let mut ways = 1.0;
                            let mut i = 0;
                            while i < 3 {
                                ways *= binom(alpha[i], 2 * kv[i]) * pairings(kv[i]);
                                i += 1;
                            }
                            out[t] = TraceTerm {
                                k: k as u8,
                                kk: kk as u8,
                                g: comp_index(alpha[1] - 2 * ky, alpha[2] - 2 * kz) as u8,
                                ways,
                            };
                            t += 1;
                        }
                    }
                }
                kk += 1;
            }
            k += 1;
            c += 1;
        }
        s += 1;
    }
    assert!(t == T, "trace_terms: the term count is wrong");
    out
}

const TRACE_TERMS_2: [TraceTerm; trace_term_count(2)] = trace_terms(2);
const TRACE_TERMS_3: [TraceTerm; trace_term_count(3)] = trace_terms(3);
const TRACE_TERMS_4: [TraceTerm; trace_term_count(4)] = trace_terms(4);
const TRACE_TERMS_5: [TraceTerm; trace_term_count(5)] = trace_terms(5);
const TRACE_TERMS_6: [TraceTerm; trace_term_count(6)] = trace_terms(6);

/// Remove the traces of a symmetric tensor of rank `N` (2..=6) given by
/// its components `s`, in place: [`remove_traces_loops`]' formula and
/// bits (a test checks them), with the `kk`-fold traces made once per
/// multi-index rather than once per use, and the terms from tables made at
/// compile time (docs/gravity.md, "The box run outside the walk").
#[inline]
fn remove_traces<const N: usize>(s: &mut [f64]) {
    let n = N;
    debug_assert!((2..=6).contains(&n) && s.len() == (n + 1) * (n + 2) / 2);
    let mut orig = [0.0; 28];
    orig[..s.len()].copy_from_slice(s);
    // tr[kk][gamma]: (tr^kk S) at every multi-index gamma of rank n - 2 kk,
    // each a trace of the level above, as `((x + y) + z)`.
    let mut tr = [[0.0; 28]; 4];
    tr[0] = orig;
    for kk in 1..=n / 2 {
        let r = n - 2 * kk;
        let mut g = 0;
        for sum in 0..=r {
            for c in 0..=sum {
                let (b, cz) = (sum - c, c);
                let up = &tr[kk - 1];
                tr[kk][g] =
                    up[comp_index(b, cz)] + up[comp_index(b + 2, cz)] + up[comp_index(b, cz + 2)];
                g += 1;
            }
        }
    }
    let terms: &[TraceTerm] = match N {
        2 => &TRACE_TERMS_2,
        3 => &TRACE_TERMS_3,
        4 => &TRACE_TERMS_4,
        5 => &TRACE_TERMS_5,
        _ => &TRACE_TERMS_6,
    };
    let inv = 1.0 / (2 * n - 1) as f64;
    let mut rest = terms;
    for (k, out) in s.iter_mut().enumerate() {
        let mut t = orig[k];
        let mut den = 1.0;
        for kk in 1..=n / 2 {
            den *= (2 * n - 2 * kk + 1) as f64;
            let len = rest
                .iter()
                .take_while(|x| x.k as usize == k && x.kk as usize == kk)
                .count();
            let (mine, tail) = rest.split_at(len);
            rest = tail;
            let mut corr = 0.0;
            for x in mine {
                corr += x.ways * tr[kk][x.g as usize];
            }
            if kk == 1 {
                t -= inv * corr;
            } else if kk % 2 == 0 {
                t += corr / den;
            } else {
                t -= corr / den;
            }
        }
        *out = t;
    }
}

/// Remove the traces of a symmetric tensor of rank `n` (2..=6) given by its
/// components `s`, in place.
///
/// `TF(S) = sum_k (-1)^k / ((2n-1)(2n-3)...(2n-2k+1)) sum_(k pairs)
/// delta^k (tr^k S)`, the inner sum over the ways of choosing `k` disjoint
/// index pairs (Applequist 1989). In components, at multi-index `alpha`
/// the pairs that give a non-zero `delta^k` take `2 k_i` of the `alpha_i`
/// indices of axis `i`, in `prod_i C(alpha_i, 2 k_i) (2 k_i - 1)!!` ways,
/// and leave `(tr^k S)` at `alpha - 2 k`. For `n = 2, 3, 4` this is
/// `S - 1/(2n-1) sum_i C(alpha_i, 2) (tr S)_(alpha - 2 e_i)`, plus
/// `prod_i (alpha_i - 1)!! tr tr S / 35` at rank 4.
#[cfg(test)]
fn remove_traces_loops<const N: usize>(s: &mut [f64]) {
    let n = N;
    debug_assert!((2..=6).contains(&n) && s.len() == (n + 1) * (n + 2) / 2);
    let mut orig = [0.0; 28];
    orig[..s.len()].copy_from_slice(s);
    // (tr^k S) at multi-index gamma, as k nested single traces (x, y, z in
    // turn at each level).
    #[inline(always)]
    fn tr1(orig: &[f64; 28], g: [usize; 3]) -> f64 {
        orig[index_of([g[0] + 2, g[1], g[2]])]
            + orig[index_of([g[0], g[1] + 2, g[2]])]
            + orig[index_of([g[0], g[1], g[2] + 2])]
    }
    #[inline(always)]
    fn tr2(orig: &[f64; 28], g: [usize; 3]) -> f64 {
        tr1(orig, [g[0] + 2, g[1], g[2]])
            + tr1(orig, [g[0], g[1] + 2, g[2]])
            + tr1(orig, [g[0], g[1], g[2] + 2])
    }
    #[inline(always)]
    fn tr3(orig: &[f64; 28], g: [usize; 3]) -> f64 {
        tr2(orig, [g[0] + 2, g[1], g[2]])
            + tr2(orig, [g[0], g[1] + 2, g[2]])
            + tr2(orig, [g[0], g[1], g[2] + 2])
    }
    let trace = |orig: &[f64; 28], gamma: [usize; 3], k: usize| match k {
        1 => tr1(orig, gamma),
        2 => tr2(orig, gamma),
        _ => tr3(orig, gamma),
    };
    let inv = 1.0 / (2 * n - 1) as f64;
    let mut k = 0;
    for sum in 0..=n {
        for c in 0..=sum {
            let alpha = [n - sum, sum - c, c];
            let mut t = orig[k];
            let mut den = 1.0;
            for kk in 1..=n / 2 {
                den *= (2 * n - 2 * kk + 1) as f64;
                let mut corr = 0.0;
                // k_x, k_y, k_z with k_x + k_y + k_z = kk, x-major.
                for kx in (0..=kk).rev() {
                    for ky in (0..=kk - kx).rev() {
                        let kz = kk - kx - ky;
                        let kv = [kx, ky, kz];
                        if (0..3).any(|i| 2 * kv[i] > alpha[i]) {
                            continue;
                        }
                        let ways: f64 = (0..3)
                            .map(|i| binom(alpha[i], 2 * kv[i]) * pairings(kv[i]))
                            .product();
                        let gamma = [0, 1, 2].map(|i| alpha[i] - 2 * kv[i]);
                        corr += ways * trace(&orig, gamma, kk);
                    }
                }
                // The first correction by the rounded inverse, the rest by
                // division: the expressions this code had at orders 2-4.
                if kk == 1 {
                    t -= inv * corr;
                } else if kk % 2 == 0 {
                    t += corr / den;
                } else {
                    t -= corr / den;
                }
            }
            s[k] = t;
            k += 1;
        }
    }
}

/// Total mass and centre of mass of a set of particles.
///
/// Returns `(M, x_com)`; for zero total mass the centre is the unweighted
/// mean of the positions (the origin for no particles), so that it stays
/// finite.
///
/// # Panics
///
/// If `pos` and `mass` differ in length (a caller's bug, not bad input).
#[must_use]
pub fn centre_of_mass(pos: &[[f64; 3]], mass: &[f64]) -> (f64, [f64; 3]) {
    assert_eq!(
        pos.len(),
        mass.len(),
        "centre_of_mass: pos and mass lengths differ"
    );
    let mut mt = 0.0;
    let mut s = [0.0; 3];
    for (x, &m) in pos.iter().zip(mass) {
        mt += m;
        for a in 0..3 {
            s[a] += m * x[a];
        }
    }
    if mt != 0.0 {
        (mt, s.map(|v| v / mt))
    } else if pos.is_empty() {
        (0.0, [0.0; 3])
    } else {
        let n = pos.len() as f64;
        let mut c = [0.0; 3];
        for x in pos {
            for a in 0..3 {
                c[a] += x[a];
            }
        }
        (0.0, c.map(|v| v / n))
    }
}

impl Moments {
    /// Moments of one point mass `m` at the centre (all `Q_n` zero).
    #[must_use]
    pub fn point(m: f64) -> Moments {
        Moments {
            m,
            ..Moments::default()
        }
    }

    /// Particle-to-multipole: the moments of the particles at `pos` (code
    /// length units) with masses `mass` about `centre` (same frame).
    ///
    /// `centre` should be the particles' centre of mass ([`centre_of_mass`]):
    /// the dipole about `centre` is not stored, so about any other point the
    /// evaluation loses its dipole term. Raw moments are accumulated in the
    /// given order, then their traces removed.
    ///
    /// # Panics
    ///
    /// If `pos` and `mass` differ in length (a caller's bug, not bad input).
    #[must_use]
    pub fn from_particles(centre: [f64; 3], pos: &[[f64; 3]], mass: &[f64]) -> Moments {
        assert_eq!(
            pos.len(),
            mass.len(),
            "Moments::from_particles: pos and mass lengths differ"
        );
        Moments::from_points(centre, pos.iter().copied().zip(mass.iter().copied()))
    }

    /// [`Moments::from_particles`] of `(position, mass)` pairs, in the
    /// order given: the same bits, without the two arrays (the tree's
    /// buckets read their particles' records in place).
    #[must_use]
    pub fn from_points(
        centre: [f64; 3],
        points: impl IntoIterator<Item = ([f64; 3], f64)>,
    ) -> Moments {
        const C2: [[usize; 3]; 6] = counts::<6>(2);
        const C3: [[usize; 3]; 10] = counts::<10>(3);
        const C4: [[usize; 3]; 15] = counts::<15>(4);
        let mut out = Moments::default();
        for (x, m) in points {
            let p = powers([x[0] - centre[0], x[1] - centre[1], x[2] - centre[2]]);
            let mono = |a: &[usize; 3]| m * p[0][a[0]] * p[1][a[1]] * p[2][a[2]];
            out.m += m;
            for (q, a) in out.q2.iter_mut().zip(&C2) {
                *q += mono(a);
            }
            for (q, a) in out.q3.iter_mut().zip(&C3) {
                *q += mono(a);
            }
            for (q, a) in out.q4.iter_mut().zip(&C4) {
                *q += mono(a);
            }
        }
        remove_traces::<2>(&mut out.q2);
        remove_traces::<3>(&mut out.q3);
        remove_traces::<4>(&mut out.q4);
        out
    }

    /// Add another set of moments about the same centre, component by
    /// component (moments are linear in the particles).
    pub fn add(&mut self, other: &Moments) {
        self.m += other.m;
        for (a, b) in self.q2.iter_mut().zip(&other.q2) {
            *a += b;
        }
        for (a, b) in self.q3.iter_mut().zip(&other.q3) {
            *a += b;
        }
        for (a, b) in self.q4.iter_mut().zip(&other.q4) {
            *a += b;
        }
    }

    /// Multipole-to-multipole shift: these moments, taken about their own
    /// centre of mass `c_old`, re-expressed about `c_new`, with
    /// `d = c_old - c_new`.
    ///
    /// The result includes every term the mass's offset creates, `m d^n`
    /// and the cross terms `sym(Q_k ⊗ d^(n-k))`, i.e. it equals
    /// `from_particles(c_new, ...)` of the same particles — except for the
    /// dipole `m d`, which is dropped because [`Moments`] has no place for
    /// it. That is exact for the intended use: summing the shifted children
    /// of a cell about the cell's centre of mass, where the children's
    /// dipoles `m_c d_c` sum to zero. A shift to any other point gives
    /// moments missing their dipole.
    #[must_use]
    pub fn shift_to(&self, d: [f64; 3]) -> Moments {
        let p = powers(d);
        let mut flat = [0.0; SHIFT_SRC_LEN];
        flat[..SHIFT_SRC_OFFSET[5]].copy_from_slice(bytemuck::cast_ref::<Moments, [f64; 32]>(self));
        let mut out = Moments {
            m: self.m,
            ..Moments::default()
        };
        shift_rank::<2>(&flat, &p, &mut out.q2);
        shift_rank::<3>(&flat, &p, &mut out.q3);
        shift_rank::<4>(&flat, &p, &mut out.q4);
        out
    }

    /// [`Moments::shift_to`] for the order-5 and order-6 moments `high`
    /// that extend these: they take terms from every lower order.
    #[must_use]
    pub fn shift_high_to(&self, high: &HighMoments, d: [f64; 3]) -> HighMoments {
        let p = powers(d);
        let mut flat = [0.0; SHIFT_SRC_LEN];
        flat[..SHIFT_SRC_OFFSET[5]].copy_from_slice(bytemuck::cast_ref::<Moments, [f64; 32]>(self));
        flat[SHIFT_SRC_OFFSET[5]..SHIFT_SRC_OFFSET[6]].copy_from_slice(&high.q5);
        flat[SHIFT_SRC_OFFSET[6]..].copy_from_slice(&high.q6);
        let mut out = HighMoments::ZERO;
        shift_rank::<5>(&flat, &p, &mut out.q5);
        shift_rank::<6>(&flat, &p, &mut out.q6);
        out
    }
}

impl HighMoments {
    /// All components zero.
    pub const ZERO: HighMoments = HighMoments {
        q5: [0.0; 21],
        q6: [0.0; 28],
    };

    /// Particle-to-multipole at orders 5 and 6 about `centre` (normally the
    /// centre of mass, as for [`Moments::from_particles`]).
    ///
    /// # Panics
    ///
    /// If `pos` and `mass` differ in length (a caller's bug, not bad input).
    #[must_use]
    pub fn from_particles(centre: [f64; 3], pos: &[[f64; 3]], mass: &[f64]) -> HighMoments {
        assert_eq!(
            pos.len(),
            mass.len(),
            "HighMoments::from_particles: pos and mass lengths differ"
        );
        const C5: [[usize; 3]; 21] = counts::<21>(5);
        const C6: [[usize; 3]; 28] = counts::<28>(6);
        let mut out = HighMoments::ZERO;
        for (x, &m) in pos.iter().zip(mass) {
            let p = powers([x[0] - centre[0], x[1] - centre[1], x[2] - centre[2]]);
            let mono = |a: &[usize; 3]| m * p[0][a[0]] * p[1][a[1]] * p[2][a[2]];
            for (q, a) in out.q5.iter_mut().zip(&C5) {
                *q += mono(a);
            }
            for (q, a) in out.q6.iter_mut().zip(&C6) {
                *q += mono(a);
            }
        }
        remove_traces::<5>(&mut out.q5);
        remove_traces::<6>(&mut out.q6);
        out
    }

    /// Add another set about the same centre, component by component.
    pub fn add(&mut self, other: &HighMoments) {
        for (a, b) in self.q5.iter_mut().zip(&other.q5) {
            *a += b;
        }
        for (a, b) in self.q6.iter_mut().zip(&other.q6) {
            *a += b;
        }
    }
}

/// Where each rank's components start in the flat source array of a
/// shift, `[m, q2, q3, q4, q5, q6]` (rank 1, the dipole, has none): the
/// first 32 values are [`Moments`]' own layout.
const SHIFT_SRC_OFFSET: [usize; 7] = [0, 1, 1, 7, 17, 32, 53];

/// Length of the flat source array of a shift (mass and ranks 2 to 6).
const SHIFT_SRC_LEN: usize = 81;

/// One term `coef * src[src] * d^e` of component `out` of a shifted
/// rank-n moment ([`shift_rank`]).
#[derive(Clone, Copy, Debug)]
struct ShiftTerm {
    /// The output component.
    out: u8,
    /// The source component, in the flat layout of [`SHIFT_SRC_OFFSET`].
    src: u8,
    /// The powers of `d` per axis.
    e: [u8; 3],
    /// `C(alpha, beta)`, a product of three binomials (an exact integer).
    coef: f64,
}

/// The number of terms of a rank-`n` shift: every `beta <= alpha` but
/// those of rank 1, over the components `alpha`.
const fn shift_term_count(n: usize) -> usize {
    let mut total = 0;
    let mut s = 0;
    while s <= n {
        let mut c = 0;
        while c <= s {
            let alpha = [n - s, s - c, c];
            // Every beta with 0 <= beta_i <= alpha_i, less the rank-1 ones
            // (one per axis with alpha_i > 0).
            total += (alpha[0] + 1) * (alpha[1] + 1) * (alpha[2] + 1);
            let mut k = 0;
            while k < 3 {
                if alpha[k] > 0 {
                    total -= 1;
                }
                k += 1;
            }
            c += 1;
        }
        s += 1;
    }
    total
}

/// The terms of a rank-`n` shift in the order of [`shift_rank_loops`]'
/// loops (`alpha` in storage order, then `beta_x`, `beta_y`, `beta_z`
/// ascending), with the same coefficient products.
const fn shift_terms<const T: usize>(n: usize) -> [ShiftTerm; T] {
    let mut out = [ShiftTerm {
        out: 0,
        src: 0,
        e: [0; 3],
        coef: 0.0,
    }; T];
    let mut t = 0;
    let mut k = 0;
    let mut s = 0;
    while s <= n {
        let mut c = 0;
        while c <= s {
            let alpha = [n - s, s - c, c];
            let mut b0 = 0;
            while b0 <= alpha[0] {
                let mut b1 = 0;
                while b1 <= alpha[1] {
                    let mut b2 = 0;
                    while b2 <= alpha[2] {
                        let rank = b0 + b1 + b2;
                        if rank != 1 {
                            out[t] = ShiftTerm {
                                out: k as u8,
                                src: (SHIFT_SRC_OFFSET[rank] + comp_index(b1, b2)) as u8,
                                e: [
                                    (alpha[0] - b0) as u8,
                                    (alpha[1] - b1) as u8,
                                    (alpha[2] - b2) as u8,
                                ],
                                coef: binom(alpha[0], b0)
                                    * binom(alpha[1], b1)
                                    * binom(alpha[2], b2),
                            };
                            t += 1;
                        }
                        b2 += 1;
                    }
                    b1 += 1;
                }
                b0 += 1;
            }
            k += 1;
            c += 1;
        }
        s += 1;
    }
    assert!(t == T, "shift_terms: the term count is wrong");
    out
}

const SHIFT_TERMS_2: [ShiftTerm; shift_term_count(2)] = shift_terms(2);
const SHIFT_TERMS_3: [ShiftTerm; shift_term_count(3)] = shift_terms(3);
const SHIFT_TERMS_4: [ShiftTerm; shift_term_count(4)] = shift_terms(4);
const SHIFT_TERMS_5: [ShiftTerm; shift_term_count(5)] = shift_terms(5);
const SHIFT_TERMS_6: [ShiftTerm; shift_term_count(6)] = shift_terms(6);

/// The rank-`N` trace-free moment about a new centre (M2M, see the module
/// docs): `S'_alpha = sum_(beta <= alpha) C(alpha, beta) Q_beta
/// d^(alpha - beta)` over the source moments `flat` (mass and ranks 2 to
/// 6 in the layout of [`SHIFT_SRC_OFFSET`]; the dipole, rank 1, is zero
/// about the centre of mass and skipped), then the traces removed; `p`
/// holds the powers of `d = old - new`.
///
/// The terms come from tables made at compile time ([`shift_terms`]), in
/// the order of the nested loops of [`shift_rank_loops`], with the same
/// products in the same order: the same bits as those loops (a test checks
/// it), without their index arithmetic, which made M2M shifts 11 percent
/// of the 32^3 box run (docs/gravity.md, "The box run outside the walk").
#[inline]
fn shift_rank<const N: usize>(flat: &[f64; SHIFT_SRC_LEN], p: &[[f64; 7]; 3], out: &mut [f64]) {
    let terms: &[ShiftTerm] = match N {
        2 => &SHIFT_TERMS_2,
        3 => &SHIFT_TERMS_3,
        4 => &SHIFT_TERMS_4,
        5 => &SHIFT_TERMS_5,
        _ => &SHIFT_TERMS_6,
    };
    // Each component's terms are contiguous: sum them in a register (a
    // sum through memory would wait on its own store at every term).
    let mut rest = terms;
    for (k, o) in out.iter_mut().enumerate() {
        let len = rest.iter().take_while(|t| t.out as usize == k).count();
        let (mine, tail) = rest.split_at(len);
        rest = tail;
        let mut v = 0.0;
        for t in mine {
            let dpow = p[0][t.e[0] as usize] * p[1][t.e[1] as usize] * p[2][t.e[2] as usize];
            v += t.coef * flat[t.src as usize] * dpow;
        }
        *o = v;
    }
    remove_traces::<N>(out);
}

/// [`shift_rank`] as the nested loops it was written as (the reference of
/// its test): the rank-`n` trace-free moment about a new centre (M2M, see the module
/// docs): `S'_alpha = sum_(beta <= alpha) C(alpha, beta) Q_beta
/// d^(alpha - beta)` over the source moments `src[rank][index]` (the
/// dipole, rank 1, is zero about the centre of mass and skipped), then the
/// traces removed; `p` holds the powers of `d = old - new`.
#[cfg(test)]
fn shift_rank_loops<const N: usize>(src: &[&[f64]; 7], p: &[[f64; 7]; 3], out: &mut [f64]) {
    let n = N;
    let mut k = 0;
    for s in 0..=n {
        for c in 0..=s {
            let alpha = [n - s, s - c, c];
            let mut v = 0.0;
            for b0 in 0..=alpha[0] {
                for b1 in 0..=alpha[1] {
                    for b2 in 0..=alpha[2] {
                        let rank = b0 + b1 + b2;
                        if rank == 1 {
                            continue;
                        }
                        let coef = binom(alpha[0], b0) * binom(alpha[1], b1) * binom(alpha[2], b2);
                        let dpow = p[0][alpha[0] - b0] * p[1][alpha[1] - b1] * p[2][alpha[2] - b2];
                        v += coef * src[rank][comp_index(b1, b2)] * dpow;
                    }
                }
            }
            out[k] = v;
            k += 1;
        }
    }
    remove_traces::<N>(out);
}

/// Add order n's term to [`m2p_high`]'s sums: with `S = V_n · r`,
/// `a += c_n D_n S`, `b += (2n+1) c_n D_n S`, `t += n c_n D_n V_n`; `coef` is
/// `[c_n, 2n+1, n c_n]`.
#[inline(always)]
fn add_term(
    coef: [f64; 3],
    dn: f64,
    v: [f64; 3],
    r: [f64; 3],
    (a, b, t): (&mut f64, &mut f64, &mut [f64; 3]),
) {
    let cs = coef[0] * dn * dot(v, r);
    *a += cs;
    *b += coef[1] * cs;
    let k = coef[2] * dn;
    for i in 0..3 {
        t[i] += k * v[i];
    }
}

/// Multipole-to-particle at run-time order/// Multipole-to-particle at run-time order: the potential and acceleration
/// (G = 1) at offset `r = x_field - centre` from the moments `mom`.
///
/// `order` 1 = monopole, 2 = + quadrupole, 3 = + octupole, 4 = +
/// hexadecapole; values outside `1..=MAX_ORDER` are clamped into it
/// (validate user input where it is parsed). Returns `(phi, acc)`: `phi` in
/// mass/length, `acc` in mass/length^2, in the frame of `r`. Requires `r`
/// outside the cluster (`|r|` > the particles' distance from the centre) for
/// the series to converge; `r = 0` gives non-finite values. In a hot loop,
/// prefer [`m2p_order`] with the order hoisted out.
#[inline]
#[must_use]
pub fn m2p(r: [f64; 3], mom: &Moments, order: u8) -> (f64, [f64; 3]) {
    match order {
        0 | 1 => m2p_order::<1>(r, mom),
        2 => m2p_order::<2>(r, mom),
        3 => m2p_order::<3>(r, mom),
        _ => m2p_order::<4>(r, mom),
    }
}

/// The order-5 and (at `ORDER` 6) order-6 terms of the expansion at `L`
/// field points at once, offsets `r[axis][lane]` from the centre, added to
/// `phi[lane]` and `acc[axis][lane]`. The same terms as [`m2p_high`]'s
/// (to rounding: summed apart from the lower orders), computed component
/// by component over all lanes, so each step is a short loop over lanes
/// that vectorises and keeps few values live (one point at a time at
/// order 6 has more intermediate values than there are vector registers).
#[inline(always)]
pub fn m2p_high_terms<const ORDER: u8, const L: usize>(
    r: &[[f64; L]; 3],
    high: &HighMoments,
    phi: &mut [f64; L],
    acc: &mut [[f64; L]; 3],
) {
    const {
        assert!(
            ORDER == 5 || ORDER == 6,
            "m2p_high_terms: ORDER must be 5 or 6"
        )
    };
    // One contraction of a stored tensor (the same for every lane) with r.
    #[inline(always)]
    fn first<const N: usize, const M: usize, const L: usize>(
        t: &[f64; M],
        up: &[[usize; 2]; N],
        r: &[[f64; L]; 3],
        out: &mut [[f64; L]; N],
    ) {
        for k in 0..N {
            let (a, b, c) = (t[k], t[up[k][0]], t[up[k][1]]);
            for l in 0..L {
                out[k][l] = c.mul_add(r[2][l], b.mul_add(r[1][l], a * r[0][l]));
            }
        }
    }
    // One contraction of a per-lane tensor with r.
    #[inline(always)]
    fn next<const N: usize, const M: usize, const L: usize>(
        t: &[[f64; L]; M],
        up: &[[usize; 2]; N],
        r: &[[f64; L]; 3],
        out: &mut [[f64; L]; N],
    ) {
        for k in 0..N {
            let (a, b, c) = (&t[k], &t[up[k][0]], &t[up[k][1]]);
            for l in 0..L {
                out[k][l] = c[l].mul_add(r[2][l], b[l].mul_add(r[1][l], a[l] * r[0][l]));
            }
        }
    }
    let mut t21 = [[0.0; L]; 21];
    let mut t15 = [[0.0; L]; 15];
    let mut t10 = [[0.0; L]; 10];
    let mut t6 = [[0.0; L]; 6];
    let mut v5 = [[0.0; L]; 3];
    let mut v6 = [[0.0; L]; 3];
    first(&high.q5, &UP4, r, &mut t15);
    next(&t15, &UP3, r, &mut t10);
    next(&t10, &UP2, r, &mut t6);
    next(&t6, &UP1, r, &mut v5);
    if ORDER >= 6 {
        first(&high.q6, &UP5, r, &mut t21);
        next(&t21, &UP4, r, &mut t15);
        next(&t15, &UP3, r, &mut t10);
        next(&t10, &UP2, r, &mut t6);
        next(&t6, &UP1, r, &mut v6);
    }
    for l in 0..L {
        let rl = [r[0][l], r[1][l], r[2][l]];
        let r2 = dot(rl, rl);
        let rinv2 = 1.0 / r2;
        let rinv = rinv2.sqrt();
        let r4 = rinv2 * rinv2;
        // D_5 = |r|^-11, D_6 = |r|^-13; c_5 = 63/8, c_6 = 231/16.
        let d5 = rinv * r4 * r4 * rinv2;
        let cs5 = 7.875 * d5 * dot([v5[0][l], v5[1][l], v5[2][l]], rl);
        let k5 = 39.375 * d5;
        let (cs6, k6) = if ORDER >= 6 {
            let d6 = d5 * rinv2;
            (
                14.4375 * d6 * dot([v6[0][l], v6[1][l], v6[2][l]], rl),
                86.625 * d6,
            )
        } else {
            (0.0, 0.0)
        };
        phi[l] -= cs5 + cs6;
        let f = (11.0 * cs5 + 13.0 * cs6) * rinv2;
        for i in 0..3 {
            acc[i][l] += k5 * v5[i][l] + k6 * v6[i][l] - f * rl[i];
        }
    }
}

/// [`m2p`] to order 6 (values outside `1..=6` clamped into it), orders 5
/// and 6 from `high`.
#[must_use]
pub fn m2p_with(r: [f64; 3], mom: &Moments, high: &HighMoments, order: u8) -> (f64, [f64; 3]) {
    match order {
        0..=4 => m2p(r, mom, order),
        5 => m2p_high::<5>(r, mom, high),
        _ => m2p_high::<6>(r, mom, high),
    }
}

/// [`m2p`] with the order fixed at compile time (`1 <= ORDER <= 4`, checked
/// at compile time), so the caller can hoist the order branch out of its
/// interaction loop.
///
/// Cost per call (multiplies and adds counted as one flop each; plus one
/// division and one square root at every order):
///
/// | order | flops | of which new at this order |
/// | ----- | ----- | -------------------------- |
/// | 1     | 10    | `r2` 5, `m/r`, `B/r^2`, `3 × B/r^2 r` |
/// | 2     | 44    | `Q2:r` 15, `·r` 5, scalars 8, `k V` 3, `t - f r` 3 subtractions |
/// | 3     | 107   | `(Q3:r):r` 45, `·r` 5, scalars 7, vector update 6 |
/// | 4     | 220   | `((Q4:r):r):r` 95, `·r` 5, scalars 7, vector update 6 |
///
/// Each order n adds the vector `V_n = Q_n:r^(n-1)`, formed by n-1
/// successive one-index contractions of the stored components (5 flops per
/// output component), and the scalar `S_n = V_n·r`.
// Always inlined: the tree walk's lane loops vectorise only with the
// kernel's body inside them.
#[inline(always)]
#[must_use]
pub fn m2p_order<const ORDER: u8>(r: [f64; 3], mom: &Moments) -> (f64, [f64; 3]) {
    const {
        assert!(
            ORDER >= 1 && ORDER <= MAX_ORDER,
            "m2p_order: ORDER must be 1..=4"
        )
    };
    m2p_high::<ORDER>(r, mom, &HighMoments::ZERO)
}

/// [`m2p_order`] to order 6: orders 5 and 6 take their moments from
/// `high` (unused at `ORDER <= 4`, where the result is [`m2p_order`]'s to
/// the bit).
///
/// Cost per call beyond order 4's 220 flops: order 5 adds
/// `(((Q5:r):r):r):r` 170, `·r` 5, scalars and vector update 13 (408 in
/// all); order 6 adds `Q6:r^5` 275 and 18 more (701 in all).
#[inline(always)]
#[must_use]
pub fn m2p_high<const ORDER: u8>(
    r: [f64; 3],
    mom: &Moments,
    high: &HighMoments,
) -> (f64, [f64; 3]) {
    const {
        assert!(
            ORDER >= 1 && ORDER <= MAX_HIGH_ORDER,
            "m2p_high: ORDER must be 1..=6"
        )
    };
    let r2 = dot(r, r);
    let rinv2 = 1.0 / r2;
    let rinv = rinv2.sqrt();
    // a = sum_n c_n S_n D_n (phi = -a) and b = sum_n (2n+1) c_n S_n D_n with
    // D_n = |r|^-(2n+1); t = sum_n n c_n D_n V_n; acc = t - b r / |r|^2.
    let mut a = mom.m * rinv;
    let mut b = a;
    let mut t = [0.0; 3];
    let mut dn = rinv * rinv2; // D_1
    if ORDER >= 2 {
        dn *= rinv2; // D_2
        let v = contract(&mom.q2, &UP1, r);
        let cs = 1.5 * dn * dot(v, r);
        a += cs;
        b += 5.0 * cs;
        let k = 3.0 * dn;
        t = [k * v[0], k * v[1], k * v[2]];
    }
    if ORDER >= 3 {
        dn *= rinv2; // D_3
        let v = contract(&contract(&mom.q3, &UP2, r), &UP1, r);
        add_term([2.5, 7.0, 7.5], dn, v, r, (&mut a, &mut b, &mut t));
    }
    if ORDER >= 4 {
        dn *= rinv2; // D_4
        let v = contract(&contract(&contract(&mom.q4, &UP3, r), &UP2, r), &UP1, r);
        add_term([4.375, 9.0, 17.5], dn, v, r, (&mut a, &mut b, &mut t));
    }
    // c_5 = 9!!/5! = 63/8, c_6 = 11!!/6! = 231/16.
    if ORDER >= 5 {
        dn *= rinv2; // D_5
        let v = contract(
            &contract(&contract(&contract(&high.q5, &UP4, r), &UP3, r), &UP2, r),
            &UP1,
            r,
        );
        add_term([7.875, 11.0, 39.375], dn, v, r, (&mut a, &mut b, &mut t));
    }
    if ORDER >= 6 {
        dn *= rinv2; // D_6
        let v = contract(
            &contract(
                &contract(&contract(&contract(&high.q6, &UP5, r), &UP4, r), &UP3, r),
                &UP2,
                r,
            ),
            &UP1,
            r,
        );
        add_term([14.4375, 13.0, 86.625], dn, v, r, (&mut a, &mut b, &mut t));
    }
    let f = b * rinv2;
    let acc = if ORDER == 1 {
        [-(f * r[0]), -(f * r[1]), -(f * r[2])]
    } else {
        [t[0] - f * r[0], t[1] - f * r[1], t[2] - f * r[2]]
    };
    (-a, acc)
}

/// A cell's [`Moments`] in single precision, scaled for the mixed-precision
/// particle–cell kernel ([`m2p_order_f32`]): `Q_n / (m h^n)` for a length
/// `h` chosen by the caller. The walk takes the cell's `b_max`: the stored
/// values are then at most about 1 and the offsets `r / h` it evaluates
/// at are above 1 (it accepts only `d > b_max`), whatever the code units;
/// f32's range (about 1e-38 to 3e38) would not hold `Q_4 / r^9` in many
/// unit systems, the scaled terms do not overflow it. (Far cells, `r / h`
/// above about 1e4, underflow in their order-4 term, which is then 1e-16
/// of their monopole.) The mass is 1 after scaling: the caller multiplies
/// the result by `m / h` and `m / h^2`.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct ScaledMoments32 {
    /// `Q_2 / (m h^2)`, components as [`Moments::q2`].
    pub q2: [f32; 6],
    /// `Q_3 / (m h^3)`, components as [`Moments::q3`].
    pub q3: [f32; 10],
    /// `Q_4 / (m h^4)`, components as [`Moments::q4`].
    pub q4: [f32; 15],
}

impl ScaledMoments32 {
    /// The scaled copy of `mom` for length `h > 0` (scaled in f64, then
    /// rounded once to f32); all zero for a massless cell, whose result the
    /// caller's factor `m` zeroes anyway.
    #[must_use]
    pub fn new(mom: &Moments, h: f64) -> ScaledMoments32 {
        let mut out = ScaledMoments32::default();
        if mom.m == 0.0 {
            return out;
        }
        // One division: x = 1 / (m h), 1 / h = m x.
        let x = 1.0 / (mom.m * h);
        let ih = mom.m * x;
        let s2 = x * ih;
        let s3 = s2 * ih;
        let s4 = s3 * ih;
        for k in 0..6 {
            out.q2[k] = (mom.q2[k] * s2) as f32;
        }
        for k in 0..10 {
            out.q3[k] = (mom.q3[k] * s3) as f32;
        }
        for k in 0..15 {
            out.q4[k] = (mom.q4[k] * s4) as f32;
        }
        out
    }
}

/// [`contract`] in single precision.
#[inline(always)]
fn contract32<const N: usize, const M: usize>(
    t: &[f32; M],
    up: &[[usize; 2]; N],
    r: [f32; 3],
) -> [f32; N] {
    let mut out = [0.0; N];
    for k in 0..N {
        out[k] = t[up[k][1]].mul_add(r[2], t[up[k][0]].mul_add(r[1], t[k] * r[0]));
    }
    out
}

/// [`dot`] in single precision.
#[inline(always)]
fn dot32(a: [f32; 3], b: [f32; 3]) -> f32 {
    a[2].mul_add(b[2], a[1].mul_add(b[1], a[0] * b[0]))
}

/// [`add_term`] in single precision.
#[inline(always)]
fn add_term32(
    coef: [f32; 3],
    dn: f32,
    v: [f32; 3],
    r: [f32; 3],
    (a, b, t): (&mut f32, &mut f32, &mut [f32; 3]),
) {
    let cs = coef[0] * dn * dot32(v, r);
    *a += cs;
    *b += coef[1] * cs;
    let k = coef[2] * dn;
    for i in 0..3 {
        t[i] += k * v[i];
    }
}

/// [`m2p_order`] in single precision on scaled moments: with `mom =
/// ScaledMoments32::new(m, h)` and `r = (x_field - centre) / h`, returns
/// `(phi, acc)` of unit mass at unit scale; the potential and acceleration
/// are `m / h` and `m / h^2` times them. The same operations as
/// [`m2p_high`]'s, in f32 (`1 <= ORDER <= 4`, checked at compile time).
/// Its relative error is a few f32 roundings (about 1e-7) of the cell's
/// whole term, against the truncation error `(b/d)^(ORDER+1)` (1e-3 to
/// 1e-2 at theta 0.7): docs/gravity.md, "Mixed precision".
#[inline(always)]
#[must_use]
pub fn m2p_order_f32<const ORDER: u8>(r: [f32; 3], mom: &ScaledMoments32) -> (f32, [f32; 3]) {
    const {
        assert!(
            ORDER >= 1 && ORDER <= MAX_ORDER,
            "m2p_order_f32: ORDER must be 1..=4"
        )
    };
    let r2 = dot32(r, r);
    let rinv2 = 1.0 / r2;
    let rinv = rinv2.sqrt();
    // As in m2p_high, with m = 1.
    let mut a = rinv;
    let mut b = a;
    let mut t = [0.0; 3];
    let mut dn = rinv * rinv2; // D_1
    if ORDER >= 2 {
        dn *= rinv2; // D_2
        let v = contract32(&mom.q2, &UP1, r);
        let cs = 1.5 * dn * dot32(v, r);
        a += cs;
        b += 5.0 * cs;
        let k = 3.0 * dn;
        t = [k * v[0], k * v[1], k * v[2]];
    }
    if ORDER >= 3 {
        dn *= rinv2; // D_3
        let v = contract32(&contract32(&mom.q3, &UP2, r), &UP1, r);
        add_term32([2.5, 7.0, 7.5], dn, v, r, (&mut a, &mut b, &mut t));
    }
    if ORDER >= 4 {
        dn *= rinv2; // D_4
        let v = contract32(&contract32(&contract32(&mom.q4, &UP3, r), &UP2, r), &UP1, r);
        add_term32([4.375, 9.0, 17.5], dn, v, r, (&mut a, &mut b, &mut t));
    }
    let f = b * rinv2;
    let acc = if ORDER == 1 {
        [-(f * r[0]), -(f * r[1]), -(f * r[2])]
    } else {
        [t[0] - f * r[0], t[1] - f * r[1], t[2] - f * r[2]]
    };
    (-a, acc)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    /// `n` particles uniform in the unit cube with masses in [0.5, 1.5),
    /// returned with their centre of mass.
    fn cluster(seed: u64, n: usize) -> (Vec<[f64; 3]>, Vec<f64>, [f64; 3]) {
        let mut rng = Pcg64::seed_from_u64(seed);
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|_| std::array::from_fn(|_| rng.random::<f64>()))
            .collect();
        let mass: Vec<f64> = (0..n).map(|_| rng.random_range(0.5..1.5)).collect();
        let (_, com) = centre_of_mass(&pos, &mass);
        (pos, mass, com)
    }

    /// Direct sum at field point `x` (absolute), G = 1, unsoftened.
    fn direct(x: [f64; 3], pos: &[[f64; 3]], mass: &[f64]) -> (f64, [f64; 3]) {
        let mut phi = 0.0;
        let mut acc = [0.0; 3];
        for (p, &m) in pos.iter().zip(mass) {
            let dx = [x[0] - p[0], x[1] - p[1], x[2] - p[2]];
            let r = dot(dx, dx).sqrt();
            phi -= m / r;
            for a in 0..3 {
                acc[a] -= m * dx[a] / (r * r * r);
            }
        }
        (phi, acc)
    }

    fn unit_dirs(seed: u64, n: usize) -> Vec<[f64; 3]> {
        let mut rng = Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| {
                loop {
                    let v: [f64; 3] = std::array::from_fn(|_| rng.random_range(-1.0..1.0));
                    let l = dot(v, v).sqrt();
                    if l > 0.1 && l <= 1.0 {
                        break v.map(|c| c / l);
                    }
                }
            })
            .collect()
    }

    /// RMS over the directions of the relative errors of phi and |acc|
    /// (|a - a_direct| / |a_direct|) at distance `dist` from the centre.
    fn rms_errors(
        (mom, high): (&Moments, &HighMoments),
        com: [f64; 3],
        pos: &[[f64; 3]],
        mass: &[f64],
        dirs: &[[f64; 3]],
        dist: f64,
        order: u8,
    ) -> (f64, f64) {
        let (mut ep, mut ea) = (0.0, 0.0);
        for d in dirs {
            let r = d.map(|c| c * dist);
            let x = [com[0] + r[0], com[1] + r[1], com[2] + r[2]];
            let (p0, a0) = direct(x, pos, mass);
            let (p, a) = m2p_with(r, mom, high, order);
            ep += ((p - p0) / p0).powi(2);
            let da = [a[0] - a0[0], a[1] - a0[1], a[2] - a0[2]];
            ea += dot(da, da) / dot(a0, a0);
        }
        let n = dirs.len() as f64;
        ((ep / n).sqrt(), (ea / n).sqrt())
    }

    #[test]
    fn storage_order_and_size() {
        assert_eq!(counts::<6>(2)[4], [0, 1, 1]); // yz
        assert_eq!(counts::<10>(3)[4], [1, 1, 1]); // xyz
        assert_eq!(counts::<15>(4)[12], [0, 2, 2]); // yyzz
        assert_eq!(index_of([1, 2, 1]), 7); // xyyz
        assert_eq!(std::mem::size_of::<Moments>(), 256);
        let m = Moments::point(2.0);
        assert_eq!(bytemuck::bytes_of(&m).len(), 256);
    }

    #[test]
    fn moments_are_trace_free() {
        let (pos, mass, com) = cluster(1, 50);
        // Moments about an off-centre point too: P2M and the shift must
        // both be trace-free whatever the centre.
        for centre in [com, [0.1, -0.3, 0.2]] {
            let mom = Moments::from_particles(centre, &pos, &mass);
            for q in [mom, mom.shift_to([0.4, 0.7, -0.2])] {
                let scale2 = q.q2.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                let scale3 = q.q3.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                let scale4 = q.q4.iter().fold(0.0f64, |s, v| s.max(v.abs()));
                let t2 = q.q2[0] + q.q2[3] + q.q2[5];
                // (tr Q3)_i = Q_ixx + Q_iyy + Q_izz
                let t3 = [
                    q.q3[0] + q.q3[3] + q.q3[5],
                    q.q3[1] + q.q3[6] + q.q3[8],
                    q.q3[2] + q.q3[7] + q.q3[9],
                ];
                // (tr Q4)_ij for ij = xx, xy, xz, yy, yz, zz
                let t4 = [
                    q.q4[0] + q.q4[3] + q.q4[5],
                    q.q4[1] + q.q4[6] + q.q4[8],
                    q.q4[2] + q.q4[7] + q.q4[9],
                    q.q4[3] + q.q4[10] + q.q4[12],
                    q.q4[4] + q.q4[11] + q.q4[13],
                    q.q4[5] + q.q4[12] + q.q4[14],
                ];
                // Removing traces cancels sums of a few terms of this size:
                // a few ulps of the largest component.
                assert!(t2.abs() < 1e-14 * scale2, "tr Q2 = {t2}");
                for t in t3 {
                    assert!(t.abs() < 1e-14 * scale3, "tr Q3 = {t3:?}");
                }
                for t in t4 {
                    assert!(t.abs() < 1e-14 * scale4, "tr Q4 = {t4:?}");
                }
            }
        }
    }

    /// The largest trace `|(tr Q)_gamma|` of the rank-n tensor `q`, over
    /// every multi-index `gamma` of rank n-2.
    fn max_trace(n: usize, q: &[f64]) -> f64 {
        let mut worst: f64 = 0.0;
        for s in 0..=n - 2 {
            for c in 0..=s {
                let gamma = [n - 2 - s, s - c, c];
                let t: f64 = (0..3)
                    .map(|i| {
                        let mut a = gamma;
                        a[i] += 2;
                        q[index_of(a)]
                    })
                    .sum();
                worst = worst.max(t.abs());
            }
        }
        worst
    }

    #[test]
    fn high_moments_are_trace_free_and_shift_exactly() {
        let (pos, mass, com) = cluster(11, 50);
        let d = [0.4, 0.7, -0.2];
        for centre in [com, [0.1, -0.3, 0.2]] {
            let mom = Moments::from_particles(centre, &pos, &mass);
            let high = HighMoments::from_particles(centre, &pos, &mass);
            let moved = [0, 1, 2].map(|a| centre[a] - d[a]);
            for (q, about) in [(high, centre), (mom.shift_high_to(&high, d), moved)] {
                for (n, v) in [(5, &q.q5[..]), (6, &q.q6[..])] {
                    // Removing traces cancels terms up to sum m |x|^n, which
                    // is ~100 times the trace-free components here: a few
                    // ulps of that sum.
                    let raw: f64 = pos
                        .iter()
                        .zip(&mass)
                        .map(|(x, m)| {
                            let r = [0, 1, 2].map(|a| x[a] - about[a]);
                            m * dot(r, r).sqrt().powi(n as i32)
                        })
                        .sum();
                    let t = max_trace(n, v);
                    assert!(t < 1e-14 * raw, "rank {n}: trace {t:.3e} of {raw:.3e}");
                }
            }
        }
        // Children shifted to the parent's centre and summed equal P2M of
        // the union (to rounding of O(1000) terms; a wrong coefficient
        // would be O(1)).
        let mut parent = HighMoments::ZERO;
        for range in [0..7, 7..31, 31..50] {
            let (_, c) = centre_of_mass(&pos[range.clone()], &mass[range.clone()]);
            let lo = Moments::from_particles(c, &pos[range.clone()], &mass[range.clone()]);
            let hi = HighMoments::from_particles(c, &pos[range.clone()], &mass[range]);
            parent.add(&lo.shift_high_to(&hi, [c[0] - com[0], c[1] - com[1], c[2] - com[2]]));
        }
        let want = HighMoments::from_particles(com, &pos, &mass);
        for (got, exp) in [
            (&parent.q5[..], &want.q5[..]),
            (&parent.q6[..], &want.q6[..]),
        ] {
            let scale = exp.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            for (g, e) in got.iter().zip(exp) {
                assert!((g - e).abs() < 1e-12 * scale, "{got:?} vs {exp:?}");
            }
        }
        // The trace removal at ranks 2-4 is the general formula's: the
        // rank-2 trace of one particle's x x is |x|^2 / 3 per diagonal.
        let q = Moments::from_particles([0.0; 3], &[[1.0, 2.0, 2.0]], &[1.0]);
        assert_eq!(q.q2, [1.0 - 3.0, 2.0, 2.0, 4.0 - 3.0, 4.0, 4.0 - 3.0]);
    }

    /// Children's moments shifted to the parent's centre of mass and summed
    /// equal P2M of the union about that centre.
    #[test]
    fn shifted_children_sum_to_the_parent() {
        let (pos, mass, com) = cluster(2, 60);
        let mut parent = Moments::default();
        // Three unequal children, split by index.
        for range in [0..7, 7..31, 31..60] {
            let (_, c) = centre_of_mass(&pos[range.clone()], &mass[range.clone()]);
            let child = Moments::from_particles(c, &pos[range.clone()], &mass[range]);
            parent.add(&child.shift_to([c[0] - com[0], c[1] - com[1], c[2] - com[2]]));
        }
        let want = Moments::from_particles(com, &pos, &mass);
        assert!((parent.m - want.m).abs() < 1e-14 * want.m);
        for (got, exp) in [
            (&parent.q2[..], &want.q2[..]),
            (&parent.q3[..], &want.q3[..]),
            (&parent.q4[..], &want.q4[..]),
        ] {
            let scale = exp.iter().fold(0.0f64, |s, v| s.max(v.abs()));
            for (g, e) in got.iter().zip(exp) {
                // Both sides sum O(100) terms of size ~scale: rounding is a
                // few 1e-15 of scale; 1e-12 leaves a wide margin while any
                // wrong binomial coefficient would be O(1).
                assert!((g - e).abs() < 1e-12 * scale, "{got:?} vs {exp:?}");
            }
        }
    }

    /// The table-driven trace removal gives the bits of the nested loops
    /// it replaced, at every rank.
    #[test]
    fn trace_tables_give_the_loops_bits() {
        let dirs = unit_dirs(8, 40);
        for (i, d) in dirs.iter().enumerate() {
            let scale = 10f64.powi(i as i32 % 9 - 4);
            let v: Vec<f64> = (0..28)
                .map(|k| scale * (d[k % 3] * (k as f64 + 1.0)).sin())
                .collect();
            fn check<const N: usize>(v: &[f64]) {
                let len = (N + 1) * (N + 2) / 2;
                let (mut a, mut b) = (v[..len].to_vec(), v[..len].to_vec());
                remove_traces::<N>(&mut a);
                remove_traces_loops::<N>(&mut b);
                let bits = |x: &[f64]| x.iter().map(|y| y.to_bits()).collect::<Vec<_>>();
                assert_eq!(bits(&a), bits(&b), "rank {N}");
            }
            check::<2>(&v);
            check::<3>(&v);
            check::<4>(&v);
            check::<5>(&v);
            check::<6>(&v);
        }
    }

    /// The table-driven shift gives the bits of the nested loops it
    /// replaced, at every rank, for moments and offsets of any size.
    #[test]
    fn shift_tables_give_the_loops_bits() {
        let (pos, mass, com) = cluster(5, 40);
        let mom = Moments::from_particles(com, &pos, &mass);
        let high = HighMoments::from_particles(com, &pos, &mass);
        let m = [mom.m];
        let src: [&[f64]; 7] = [&m, &[], &mom.q2, &mom.q3, &mom.q4, &high.q5, &high.q6];
        for (i, d) in unit_dirs(6, 50).into_iter().enumerate() {
            let d = d.map(|v| v * 10f64.powi(i as i32 % 7 - 3));
            let got = mom.shift_to(d);
            let got_high = mom.shift_high_to(&high, d);
            let p = powers(d);
            let mut want = Moments {
                m: mom.m,
                ..Moments::default()
            };
            let mut want_high = HighMoments::ZERO;
            shift_rank_loops::<2>(&src, &p, &mut want.q2);
            shift_rank_loops::<3>(&src, &p, &mut want.q3);
            shift_rank_loops::<4>(&src, &p, &mut want.q4);
            shift_rank_loops::<5>(&src, &p, &mut want_high.q5);
            shift_rank_loops::<6>(&src, &p, &mut want_high.q6);
            let bits = |v: &[f64]| v.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
            assert_eq!(
                bits(bytemuck::cast_ref::<Moments, [f64; 32]>(&got)),
                bits(bytemuck::cast_ref::<Moments, [f64; 32]>(&want)),
                "d = {d:?}"
            );
            assert_eq!(bits(&got_high.q5), bits(&want_high.q5), "d = {d:?}");
            assert_eq!(bits(&got_high.q6), bits(&want_high.q6), "d = {d:?}");
        }
    }

    /// The error falls strictly with order at every distance, with the
    /// (b/r)^(p+1) slope, for both phi and the acceleration.
    #[test]
    fn error_falls_with_order_at_the_expected_rate() {
        let (pos, mass, com) = cluster(3, 50);
        let mom = Moments::from_particles(com, &pos, &mass);
        let high = HighMoments::from_particles(com, &pos, &mass);
        let dirs = unit_dirs(4, 200);
        let dists = [3.0, 5.0, 10.0];
        let mut table = [[(0.0, 0.0); 3]; 6];
        for (o, row) in table.iter_mut().enumerate() {
            for (cell, &dist) in row.iter_mut().zip(&dists) {
                *cell = rms_errors((&mom, &high), com, &pos, &mass, &dirs, dist, o as u8 + 1);
            }
        }
        for (o, row) in table.iter().enumerate() {
            eprintln!(
                "order {}: rms rel err (phi, |acc|) at r = 3, 5, 10: {:.3e} {:.3e} | {:.3e} {:.3e} | {:.3e} {:.3e}",
                o + 1,
                row[0].0,
                row[0].1,
                row[1].0,
                row[1].1,
                row[2].0,
                row[2].1
            );
        }
        for o in 0..5 {
            for k in 0..dists.len() {
                assert!(
                    table[o + 1][k].0 < table[o][k].0,
                    "phi error not falling: {table:?}"
                );
                assert!(
                    table[o + 1][k].1 < table[o][k].1,
                    "acc error not falling: {table:?}"
                );
            }
        }
        // Slope between r = 3 and r = 10. RMS over the sphere separates
        // the orders (the harmonics are orthogonal), so the leading neglected
        // order n = p+1 dominates, corrected by the next one at relative
        // O(b/r) <= 0.25: the slope may differ from p+1 by about
        // ln(1.3)/ln(10/3) = 0.2; allow 0.4.
        for (o, row) in table.iter().enumerate() {
            let p = (o + 1) as f64;
            let sp = (row[0].0 / row[2].0).ln() / (10.0f64 / 3.0).ln();
            let sa = (row[0].1 / row[2].1).ln() / (10.0f64 / 3.0).ln();
            eprintln!(
                "order {}: slopes phi {sp:.3}, acc {sa:.3} (want {})",
                o + 1,
                p + 1.0
            );
            assert!(
                (sp - (p + 1.0)).abs() < 0.4,
                "order {}: phi slope {sp}",
                o + 1
            );
            assert!(
                (sa - (p + 1.0)).abs() < 0.4,
                "order {}: acc slope {sa}",
                o + 1
            );
        }
    }

    /// At r = 10 cube sides the hexadecapole is good to the rigorous tail
    /// bound of the Legendre series, and that bound is below 1e-6.
    #[test]
    fn hexadecapole_meets_the_theoretical_bound() {
        let (pos, mass, com) = cluster(5, 50);
        let mom = Moments::from_particles(com, &pos, &mass);
        let dist = 10.0;
        // |P_n| <= 1, so the neglected terms n >= 5 of 1/|r - x| sum to at
        // most (|x|/r)^5 / (r - |x|) per particle: a bound of the
        // (size/r)^5 form with the cluster's actual radial distribution.
        let tail: f64 = pos
            .iter()
            .zip(&mass)
            .map(|(p, m)| {
                let x = [p[0] - com[0], p[1] - com[1], p[2] - com[2]];
                let rho = dot(x, x).sqrt();
                m * (rho / dist).powi(5) / (dist - rho)
            })
            .sum();
        let mut worst: f64 = 0.0;
        for d in unit_dirs(6, 200) {
            let r = d.map(|c| c * dist);
            let (p0, _) = direct([com[0] + r[0], com[1] + r[1], com[2] + r[2]], &pos, &mass);
            let (p, _) = m2p_order::<4>(r, &mom);
            let bound = tail / p0.abs();
            let err = ((p - p0) / p0).abs();
            assert!(err <= bound, "error {err} above the series bound {bound}");
            worst = worst.max(err);
            assert!(bound < 1e-6, "bound {bound}");
        }
        eprintln!(
            "order 4 at r/size = 10: worst rel phi error {worst:.3e}, bound {:.3e}",
            tail * dist / mom.m
        );
    }

    /// acc == -grad phi of the same truncated expansion, at every order.
    #[test]
    fn acceleration_is_minus_gradient_of_potential() {
        let (pos, mass, com) = cluster(7, 50);
        let mom = Moments::from_particles(com, &pos, &mass);
        let high = HighMoments::from_particles(com, &pos, &mass);
        let m2p = |r: [f64; 3], mom: &Moments, order: u8| m2p_with(r, mom, &high, order);
        for order in 1..=6u8 {
            for d in unit_dirs(8, 20) {
                let r = d.map(|c| c * 3.0);
                let (_, acc) = m2p(r, &mom, order);
                let h = 1e-5 * 3.0;
                let grad: [f64; 3] = std::array::from_fn(|a| {
                    let mut rp = r;
                    let mut rm = r;
                    rp[a] += h;
                    rm[a] -= h;
                    (m2p(rp, &mom, order).0 - m2p(rm, &mom, order).0) / (2.0 * h)
                });
                let amag = dot(acc, acc).sqrt();
                for a in 0..3 {
                    // Central differences: O(h^2/r^2) = 1e-10 truncation,
                    // rounding ~1e-16 |phi| / h ~ 1e-11 relative to |acc|.
                    assert!(
                        (acc[a] + grad[a]).abs() < 1e-8 * amag,
                        "order {order}: {acc:?} vs {grad:?}"
                    );
                }
            }
        }
    }

    #[test]
    fn runtime_order_matches_const_order_and_clamps() {
        let (pos, mass, com) = cluster(9, 20);
        let mom = Moments::from_particles(com, &pos, &mass);
        let r = [2.0, -3.0, 1.5];
        assert_eq!(m2p(r, &mom, 1), m2p_order::<1>(r, &mom));
        assert_eq!(m2p(r, &mom, 2), m2p_order::<2>(r, &mom));
        assert_eq!(m2p(r, &mom, 3), m2p_order::<3>(r, &mom));
        assert_eq!(m2p(r, &mom, 4), m2p_order::<4>(r, &mom));
        assert_eq!(m2p(r, &mom, 0), m2p_order::<1>(r, &mom));
        assert_eq!(m2p(r, &mom, 9), m2p_order::<4>(r, &mom));
        let high = HighMoments::from_particles(com, &pos, &mass);
        for order in 1..=4 {
            assert_eq!(m2p_with(r, &mom, &high, order), m2p(r, &mom, order));
        }
        assert_eq!(m2p_with(r, &mom, &high, 5), m2p_high::<5>(r, &mom, &high));
        assert_eq!(m2p_with(r, &mom, &high, 6), m2p_high::<6>(r, &mom, &high));
        assert_eq!(m2p_with(r, &mom, &high, 200), m2p_high::<6>(r, &mom, &high));
        // A point mass is exactly Newtonian at every order.
        let (phi, acc) = m2p(r, &Moments::point(3.0), 4);
        let d = dot(r, r).sqrt();
        assert!((phi + 3.0 / d).abs() < 1e-15 * 3.0 / d);
        for a in 0..3 {
            assert!((acc[a] + 3.0 * r[a] / d.powi(3)).abs() < 1e-15 * 3.0 / (d * d));
        }
    }

    /// The f32 kernel on scaled moments against the f64 kernel, in code
    /// units from 1e-15 to 1e15 in length and 1e-30 to 1e40 in mass (f32
    /// alone holds 1e-38 to 3e38): the same terms to f32 rounding, with no
    /// overflow or underflow. The difference is a few f32 roundings of the
    /// cell's whole term (f32 epsilon 1.2e-7); measured at most 2.0e-7
    /// relative to |phi| and |acc| over the set below, bound 1e-6 (about
    /// eight epsilons, the kernel's longest chain of dependent roundings).
    #[test]
    fn f32_kernel_matches_f64_to_f32_rounding_in_any_units() {
        let (pos, mass, com) = cluster(11, 40);
        let dirs = unit_dirs(12, 100);
        let mut worst = 0.0f64;
        for (len, mu) in [(1.0, 1.0), (1e-15, 1e40), (1e15, 1e-30), (3e-8, 2e33)] {
            let p: Vec<[f64; 3]> = pos.iter().map(|x| x.map(|c| c * len)).collect();
            let m: Vec<f64> = mass.iter().map(|x| x * mu).collect();
            let c = com.map(|x| x * len);
            let mom = Moments::from_particles(c, &p, &m);
            for d in &dirs {
                for dist in [1.5, 3.0, 10.0, 1e3] {
                    let r = d.map(|x| x * dist * len);
                    // The walk's h: about the distance (here exactly it).
                    let h = dist * len * 0.9;
                    let sm = ScaledMoments32::new(&mom, h);
                    let r32 = r.map(|x| (x / h) as f32);
                    macro_rules! check {
                        ($o:literal) => {{
                            let (p0, a0) = m2p_order::<$o>(r, &mom);
                            let (p1, a1) = m2p_order_f32::<$o>(r32, &sm);
                            let p1 = f64::from(p1) * mom.m / h;
                            let a1 = a1.map(|x| f64::from(x) * mom.m / (h * h));
                            let da = [a1[0] - a0[0], a1[1] - a0[1], a1[2] - a0[2]];
                            let ep = ((p1 - p0) / p0).abs();
                            let ea = (dot(da, da) / dot(a0, a0)).sqrt();
                            assert!(ep.is_finite() && ea.is_finite(), "{len} {mu} {dist}");
                            worst = worst.max(ep).max(ea);
                        }};
                    }
                    check!(1);
                    check!(2);
                    check!(3);
                    check!(4);
                }
            }
        }
        eprintln!("f32 kernel: largest relative difference {worst:.3e}");
        assert!(worst <= 1e-6, "f32 kernel off by {worst}");
        // A massless cell gives exactly nothing (its scale factor m is 0).
        assert_eq!(
            ScaledMoments32::new(&Moments::point(0.0), 1.0),
            ScaledMoments32::default()
        );
    }
}
