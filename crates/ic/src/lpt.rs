//! Lagrangian perturbation theory displacements to second order, by FFT.
//!
//! # Equations (Scoccimarro 1998, MNRAS 299, 1097, eqs. (A1)–(A3);
//! Bouchet et al. 1995)
//!
//! A particle at Lagrangian position `q` moves to
//!
//! ```text
//! x = q + D1 psi1(q) + D2 psi2(q),   psi1 = -grad phi1,   psi2 = grad phi2
//! lap phi1 = delta(q)            (the linear density at D1 = 1)
//! lap phi2 = sum_{i<j} [phi1,ii phi1,jj - (phi1,ij)^2]
//! ```
//!
//! so that with `D2 ≈ -(3/7) D1^2` the second-order displacement is
//! `-(3/7) D1^2 grad phi2`. In Fourier space (`delta_k` the modes of
//! delta): `psi1_k = i k delta_k / k^2`, `phi1,ij = k_i k_j delta_k / k^2`,
//! and with `S` the source above, `psi2_k = (grad phi2)_k = -i k S_k / k^2`.
//! The six second derivatives are inverse-transformed, `S` is formed on the
//! grid and transformed forward: 6 + 1 + 3 transforms for 2LPT. The
//! product is not de-aliased (as 2LPTic and monofonIC's default do not).
//!
//! Modes with a component at the Nyquist index are zero in every output
//! (a gradient there is not defined on the grid, and [`crate::field`]
//! leaves them empty in `delta` too).

use crate::field::{is_nyquist, signed};
use benzine_fft::Fft3;
use num_complex::Complex;
use rayon::prelude::*;

/// The wavevector (in units of `2 pi / L` times `kf`) of every half-complex
/// index, or `None` at DC and the Nyquist planes.
fn wavevector(i: usize, j: usize, k: usize, n: usize, kf: f64) -> Option<[f64; 3]> {
    if is_nyquist(i, n) || is_nyquist(j, n) || is_nyquist(k, n) || (i, j, k) == (0, 0, 0) {
        return None;
    }
    Some([
        signed(i, n) as f64 * kf,
        signed(j, n) as f64 * kf,
        signed(k, n) as f64 * kf,
    ])
}

/// Apply `f(k_vec, value)` to every mode of a half-complex array (0 at DC
/// and Nyquist).
fn map_modes(
    modes: &[Complex<f64>],
    n: usize,
    box_len: f64,
    f: impl Fn([f64; 3], Complex<f64>) -> Complex<f64> + Sync,
) -> Vec<Complex<f64>> {
    let m = n / 2 + 1;
    let kf = 2.0 * std::f64::consts::PI / box_len;
    let mut out = vec![Complex::new(0.0, 0.0); modes.len()];
    out.par_chunks_mut(n * m)
        .enumerate()
        .for_each(|(i, plane)| {
            for j in 0..n {
                for k in 0..m {
                    if let Some(kv) = wavevector(i, j, k, n, kf) {
                        plane[j * m + k] = f(kv, modes[(i * n + j) * m + k]);
                    }
                }
            }
        });
    out
}

/// The modes of the first-order displacement `psi1 = i k delta / k^2`, one
/// array per axis, in units of `box_len`.
pub fn first_order(delta: &[Complex<f64>], n: usize, box_len: f64) -> [Vec<Complex<f64>>; 3] {
    std::array::from_fn(|a| {
        map_modes(delta, n, box_len, |kv, d| {
            let k2 = kv[0] * kv[0] + kv[1] * kv[1] + kv[2] * kv[2];
            Complex::new(0.0, kv[a] / k2) * d
        })
    })
}

/// The real-space source `S = sum_{i<j} [phi,ii phi,jj - phi,ij^2]` of the
/// second-order potential, from the modes of `delta`.
pub fn second_order_source(fft: &Fft3, delta: &[Complex<f64>], box_len: f64) -> Vec<f64> {
    let n = fft.n();
    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    let d: Vec<Vec<f64>> = pairs
        .iter()
        .map(|&(a, b)| {
            fft.inverse(&map_modes(delta, n, box_len, |kv, d| {
                let k2 = kv[0] * kv[0] + kv[1] * kv[1] + kv[2] * kv[2];
                d * (kv[a] * kv[b] / k2)
            }))
        })
        .collect();
    (0..n * n * n)
        .into_par_iter()
        .map(|x| {
            d[0][x] * d[1][x] + d[0][x] * d[2][x] + d[1][x] * d[2][x]
                - d[3][x] * d[3][x]
                - d[4][x] * d[4][x]
                - d[5][x] * d[5][x]
        })
        .collect()
}

/// The modes of `psi2 = grad phi2` with `lap phi2 = S`, i.e. `-i k S_k /
/// k^2`, one array per axis, in units of `box_len` (to be multiplied by
/// `D2`, which is negative).
pub fn second_order(fft: &Fft3, delta: &[Complex<f64>], box_len: f64) -> [Vec<Complex<f64>>; 3] {
    let n = fft.n();
    let s = fft.forward(&second_order_source(fft, delta, box_len));
    std::array::from_fn(|a| {
        map_modes(&s, n, box_len, |kv, sk| {
            let k2 = kv[0] * kv[0] + kv[1] * kv[1] + kv[2] * kv[2];
            Complex::new(0.0, -kv[a] / k2) * sk
        })
    })
}

/// Shift a field by `shift` (in units of `box_len`) in Fourier space: the
/// returned modes are those of `f(x + shift)`, exact for a band-limited
/// field (used to sample the displacement at the gas lattice).
pub fn shifted(
    modes: &[Complex<f64>],
    n: usize,
    box_len: f64,
    shift: [f64; 3],
) -> Vec<Complex<f64>> {
    map_modes(modes, n, box_len, |kv, v| {
        v * Complex::from_polar(1.0, kv[0] * shift[0] + kv[1] * shift[1] + kv[2] * shift[2])
    })
}
