//! Three-dimensional FFT of a real field on an `n^3` periodic grid, as a
//! sequence of one-dimensional complex transforms (`rustfft`) along each
//! axis in turn.
//!
//! # Layouts
//!
//! - Real field: index `(i * n + j) * n + k`, `k` fastest.
//! - Modes: index `(i * n + j) * (n / 2 + 1) + k`, the half-complex
//!   layout along the last axis (the other half follows from Hermitian
//!   symmetry `f(-k) = conj f(k)` of a real field). Wavenumber index `i`
//!   stands for `i` when `i <= n / 2` and `i - n` above.
//!
//! # Conventions
//!
//! [`Fft3::forward`] is the unnormalised sum `F(k) = sum_x f(x) e^{-i k.x}`;
//! [`Fft3::inverse`] includes the `1 / n^3`, so `inverse(forward(f)) == f`
//! to round-off.
//!
//! # Determinism
//!
//! Every one-dimensional line is transformed on its own (rayon over lines),
//! with the same plan and the same arithmetic whatever thread runs it, so
//! the result is the same bits on any thread count.
//!
//! The last axis is transformed as a complex line of real input and only
//! `n / 2 + 1` outputs kept; this costs twice the flops of a real-to-complex
//! transform but keeps the code to one plan type. On inversion the full
//! line is rebuilt from Hermitian symmetry before the complex transform,
//! and its real part kept.

use num_complex::Complex;
use rayon::prelude::*;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// Plans for forward and inverse transforms on an `n^3` grid.
pub struct Fft3 {
    n: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
}

impl Fft3 {
    /// Plans for an `n^3` grid (`n >= 1`; any size, fastest for powers of
    /// small primes).
    pub fn new(n: usize) -> Self {
        assert!(n >= 1, "Fft3 needs n >= 1");
        let mut planner = FftPlanner::new();
        Fft3 {
            n,
            fwd: planner.plan_fft_forward(n),
            inv: planner.plan_fft_inverse(n),
        }
    }

    /// The grid side.
    pub fn n(&self) -> usize {
        self.n
    }

    /// The modes `F(k) = sum_x f(x) e^{-i k.x}` of the real field `real`
    /// (length `n^3`), in the half-complex layout (length
    /// `n * n * (n / 2 + 1)`).
    pub fn forward(&self, real: &[f64]) -> Vec<Complex<f64>> {
        let n = self.n;
        let m = n / 2 + 1;
        assert_eq!(real.len(), n * n * n, "Fft3::forward: field length");
        let mut modes = vec![Complex::new(0.0, 0.0); n * n * m];
        // Last axis: one line per (i, j).
        modes
            .par_chunks_mut(m)
            .zip(real.par_chunks(n))
            .for_each_init(
                || vec![Complex::new(0.0, 0.0); n],
                |line, (out, inp)| {
                    for (c, &x) in line.iter_mut().zip(inp) {
                        *c = Complex::new(x, 0.0);
                    }
                    self.fwd.process(line);
                    out.copy_from_slice(&line[..m]);
                },
            );
        self.strided_axes(&mut modes, &self.fwd);
        modes
    }

    /// The real field whose modes are `modes` (half-complex layout), with
    /// the `1 / n^3` normalisation. Only the Hermitian part of the input
    /// counts: the imaginary parts that a real field cannot have (at
    /// `k = 0` and the Nyquist index of the last axis) are dropped.
    pub fn inverse(&self, modes: &[Complex<f64>]) -> Vec<f64> {
        let n = self.n;
        let m = n / 2 + 1;
        assert_eq!(modes.len(), n * n * m, "Fft3::inverse: modes length");
        let mut work = modes.to_vec();
        self.strided_axes(&mut work, &self.inv);
        let norm = 1.0 / (n * n * n) as f64;
        let mut real = vec![0.0; n * n * n];
        real.par_chunks_mut(n)
            .zip(work.par_chunks(m))
            .for_each_init(
                || vec![Complex::new(0.0, 0.0); n],
                |line, (out, inp)| {
                    line[..m].copy_from_slice(inp);
                    for k in m..n {
                        line[k] = inp[n - k].conj();
                    }
                    self.inv.process(line);
                    for (o, c) in out.iter_mut().zip(line.iter()) {
                        *o = c.re * norm;
                    }
                },
            );
        real
    }

    /// Transform axes `j` and `i` of a half-complex array in place with
    /// `plan`.
    fn strided_axes(&self, data: &mut [Complex<f64>], plan: &Arc<dyn Fft<f64>>) {
        let n = self.n;
        let m = n / 2 + 1;
        // Axis j: within each i-plane (n * m values), the lines of stride m.
        data.par_chunks_mut(n * m).for_each_init(
            || vec![Complex::new(0.0, 0.0); n],
            |line, plane| {
                for k in 0..m {
                    for j in 0..n {
                        line[j] = plane[j * m + k];
                    }
                    plan.process(line);
                    for j in 0..n {
                        plane[j * m + k] = line[j];
                    }
                }
            },
        );
        // Axis i: lines of stride n * m, one per (j, k); each is gathered,
        // transformed independently, then scattered back.
        let lines: Vec<Vec<Complex<f64>>> = (0..n * m)
            .into_par_iter()
            .map(|jk| {
                let mut line: Vec<Complex<f64>> = (0..n).map(|i| data[i * n * m + jk]).collect();
                plan.process(&mut line);
                line
            })
            .collect();
        for (jk, line) in lines.into_iter().enumerate() {
            for (i, c) in line.into_iter().enumerate() {
                data[i * n * m + jk] = c;
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn field(n: usize) -> Vec<f64> {
        (0..n * n * n)
            .map(|x| ((x as f64 * 0.618_033_988_7).fract() - 0.5) * (1.0 + (x % 7) as f64))
            .collect()
    }

    #[test]
    fn round_trip_and_direct_sum() {
        for n in [1, 2, 5, 6, 8] {
            let f = field(n);
            let fft = Fft3::new(n);
            let modes = fft.forward(&f);
            let back = fft.inverse(&modes);
            let scale = f.iter().fold(0.0f64, |s, x| s.max(x.abs()));
            for (a, b) in f.iter().zip(&back) {
                // Round-off of O(log n) passes over values of order `scale`.
                assert!((a - b).abs() < 1e-13 * scale, "n {n}: {a} vs {b}");
            }
            // Against the direct O(N^2) sum, mode by mode.
            let m = n / 2 + 1;
            let tau = 2.0 * std::f64::consts::PI / n as f64;
            for i in 0..n {
                for j in 0..n {
                    for k in 0..m {
                        let mut s = Complex::new(0.0, 0.0);
                        for x in 0..n {
                            for y in 0..n {
                                for z in 0..n {
                                    let ph = -tau * ((i * x + j * y + k * z) % n) as f64;
                                    s += f[(x * n + y) * n + z] * Complex::from_polar(1.0, ph);
                                }
                            }
                        }
                        let got = modes[(i * n + j) * m + k];
                        // The direct sum of n^3 terms and the FFT both
                        // carry ~n^3 * 1e-16 * scale of round-off.
                        assert!((got - s).norm() < 1e-12 * scale * (n * n * n) as f64);
                    }
                }
            }
        }
    }

    #[test]
    fn same_bits_on_one_and_two_threads() {
        let n = 16;
        let f = field(n);
        let run = |t: usize| {
            let pool = rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap();
            pool.install(|| {
                let fft = Fft3::new(n);
                let m = fft.forward(&f);
                (m.clone(), fft.inverse(&m))
            })
        };
        let (m1, r1) = run(1);
        let (m2, r2) = run(2);
        assert!(
            m1.iter()
                .zip(&m2)
                .all(|(a, b)| a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits())
        );
        assert!(r1.iter().zip(&r2).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
