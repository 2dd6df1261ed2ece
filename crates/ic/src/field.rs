//! A Gaussian random field with a given power spectrum on an `n^3` grid,
//! drawn mode by mode in Fourier space.
//!
//! # Seeding (the invariant)
//!
//! The complex white-noise amplitude of the mode with integer wavevector
//! `(kx, ky, kz)` is a pure function of `(seed, kx, ky, kz)`: a counter-based
//! generator (SplitMix64 finalisers, Steele, Lea & Flood 2014, applied to
//! the seed and the three integers in turn) gives two uniforms, and
//! Box–Muller turns them into a complex Gaussian `w` with `<|w|^2> = 1`.
//! So the field is the same bits on any thread count (no generator state is
//! shared), and a grid of side `2n` has exactly the modes of the grid of
//! side `n` plus new ones at higher `|k|`, as monofonIC and MUSIC arrange
//! theirs (their generators differ; the fields are not theirs).
//!
//! Hermitian symmetry: only one of each pair `k, -k` is drawn (the one whose
//! last nonzero component of `(kz, ky, kx)`, scanned from `kz`, is
//! positive); the other is its complex conjugate, so the field is real.
//! The DC mode is zero (the box has the mean density). Modes with any
//! component at the Nyquist index `n/2` are zero: on a grid of side `n`
//! that index stands for both `+n/2` and `-n/2`, which a bigger grid tells
//! apart, so no value there could be shared consistently (and their
//! gradients are not defined on the grid).
//!
//! # Normalisation
//!
//! With the conventions of [`benzine_fft`] (`delta_k = sum_x delta(x)
//! e^{-ik.x}`), `<|delta_k|^2> = n^6 P(k) / L^3`, so the modes are
//! `delta_k = n^3 sqrt(P(|k|) / L^3) w_k` with `|k| = 2 pi / L |(kx, ky, kz)|`.

use num_complex::Complex;
use rayon::prelude::*;

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// A uniform double in (0, 1] from 64 bits (the top 53).
fn unit(bits: u64) -> f64 {
    ((bits >> 11) as f64 + 1.0) / (1u64 << 53) as f64
}

/// Whether `(kx, ky, kz)` is the drawn member of its pair `k, -k`.
fn is_canonical(kx: i64, ky: i64, kz: i64) -> bool {
    kz > 0 || (kz == 0 && (ky > 0 || (ky == 0 && kx > 0)))
}

/// The white-noise amplitude of the integer wavevector `(kx, ky, kz)` for
/// `seed`: complex Gaussian with `<|w|^2> = 1`, `w(-k) = conj w(k)`,
/// `w(0) = 0`. Independent of any grid.
pub fn white_noise(seed: u64, kx: i64, ky: i64, kz: i64) -> Complex<f64> {
    if (kx, ky, kz) == (0, 0, 0) {
        return Complex::new(0.0, 0.0);
    }
    if !is_canonical(kx, ky, kz) {
        return white_noise(seed, -kx, -ky, -kz).conj();
    }
    let mut h = mix64(seed ^ 0x6265_6e7a_696e_6521);
    for c in [kx, ky, kz] {
        h = mix64(h ^ c as u64);
    }
    let (u1, u2) = (unit(mix64(h)), unit(mix64(h ^ 0xD1B5_4A32_D192_ED03)));
    // |w|^2 = -ln u1 is exponential with mean 1: Re, Im each N(0, 1/2).
    Complex::from_polar((-u1.ln()).sqrt(), 2.0 * std::f64::consts::PI * u2)
}

/// The signed wavenumber of index `i` on a grid of side `n`.
pub fn signed(i: usize, n: usize) -> i64 {
    if i <= n / 2 {
        i as i64
    } else {
        i as i64 - n as i64
    }
}

/// Whether index `i` is the Nyquist index of an even grid.
pub fn is_nyquist(i: usize, n: usize) -> bool {
    n.is_multiple_of(2) && i == n / 2
}

/// The modes (half-complex layout of [`benzine_fft`]) of a Gaussian random
/// field on an `n^3` grid in a box of side `box_len`, with power
/// `power(|k|)` in units of `box_len^3` at `|k|` in units of `1 / box_len`.
pub fn gaussian_modes(
    n: usize,
    box_len: f64,
    seed: u64,
    power: impl Fn(f64) -> f64 + Sync,
) -> Vec<Complex<f64>> {
    let m = n / 2 + 1;
    let kf = 2.0 * std::f64::consts::PI / box_len;
    let norm = (n * n * n) as f64 / box_len.powf(1.5);
    let mut modes = vec![Complex::new(0.0, 0.0); n * n * m];
    modes
        .par_chunks_mut(n * m)
        .enumerate()
        .for_each(|(i, plane)| {
            for j in 0..n {
                for k in 0..m {
                    if is_nyquist(i, n) || is_nyquist(j, n) || is_nyquist(k, n) {
                        continue;
                    }
                    let (kx, ky, kz) = (signed(i, n), signed(j, n), signed(k, n));
                    let kk = kf * ((kx * kx + ky * ky + kz * kz) as f64).sqrt();
                    if kk == 0.0 {
                        continue;
                    }
                    plane[j * m + k] = white_noise(seed, kx, ky, kz) * (norm * power(kk).sqrt());
                }
            }
        });
    modes
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn white_noise_is_hermitian_and_unit_variance() {
        let mut s2 = 0.0;
        let mut s4 = 0.0;
        let mut count = 0.0;
        for kx in -10i64..=10 {
            for ky in -10i64..=10 {
                for kz in -10i64..=10 {
                    let w = white_noise(7, kx, ky, kz);
                    assert_eq!(w, white_noise(7, -kx, -ky, -kz).conj());
                    if (kx, ky, kz) != (0, 0, 0) {
                        s2 += w.norm_sqr();
                        s4 += w.norm_sqr().powi(2);
                        count += 1.0;
                    }
                }
            }
        }
        // 9260 modes, half of them independent: <|w|^2> = 1 with standard
        // error 1/sqrt(4630) = 0.015; <|w|^4> = 2 (exponential) with ~0.06.
        let (m2, m4) = (s2 / count, s4 / count);
        assert!((m2 - 1.0).abs() < 0.06, "<|w|^2> = {m2}");
        assert!((m4 - 2.0).abs() < 0.25, "<|w|^4> = {m4}");
        assert_ne!(white_noise(7, 1, 2, 3), white_noise(8, 1, 2, 3));
    }
}
