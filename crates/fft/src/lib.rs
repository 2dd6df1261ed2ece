//! The three-dimensional discrete Fourier transform of a real periodic
//! field on an `n^3` grid, over `rustfft`'s one-dimensional transforms.
//!
//! One transform serves the initial conditions (`benzine-ic`) and the
//! power spectrum (`benzine-analysis`). Conventions:
//!
//! - real layout: `f[(i*n + j)*n + k]`, `k` fastest;
//! - modes layout: `F[(i*n + j)*(n/2 + 1) + k]`, `k` in `0..=n/2` (the
//!   other half is the complex conjugate, `F(-m) = conj F(m)`), `i` and `j`
//!   in `0..n` with `i > n/2` meaning the negative frequency `i - n`;
//! - [`Fft3::forward`] is the unnormalised sum
//!   `F(m) = sum_x f(x) exp(-2 pi i m.x / n)`;
//! - [`Fft3::inverse`] includes the `1/n^3`, so `inverse(forward(f)) = f`
//!   to rounding.
//!
//! The transform is separable: one-dimensional transforms along `k`
//! (real input, the half spectrum kept), then along `j`, then along `i`.
//! Lines are independent and are transformed in parallel with rayon, each
//! by the same plan in the same order of operations, so the result does
//! not depend on the thread count (the same bits).

use num_complex::Complex;
use rayon::prelude::*;
use rustfft::{Fft, FftPlanner};
use std::sync::Arc;

/// A planned 3D transform of size `n^3` (forward and inverse).
pub struct Fft3 {
    n: usize,
    fwd: Arc<dyn Fft<f64>>,
    inv: Arc<dyn Fft<f64>>,
}

impl std::fmt::Debug for Fft3 {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        f.debug_struct("Fft3").field("n", &self.n).finish()
    }
}

impl Fft3 {
    /// Plan the transforms of an `n^3` grid. Panics if `n` is 0 (callers
    /// check their grid size first).
    #[must_use]
    pub fn new(n: usize) -> Self {
        assert!(n > 0, "Fft3::new: the grid size must be positive");
        let mut planner = FftPlanner::new();
        Fft3 {
            n,
            fwd: planner.plan_fft_forward(n),
            inv: planner.plan_fft_inverse(n),
        }
    }

    /// The grid size `n` per axis.
    #[must_use]
    pub fn n(&self) -> usize {
        self.n
    }

    /// The number of stored modes, `n * n * (n/2 + 1)`.
    fn n_modes(&self) -> usize {
        self.n * self.n * (self.n / 2 + 1)
    }

    /// `F(m) = sum_x f(x) exp(-2 pi i m.x / n)` of the real field `real`
    /// (`n^3` values, layout in the module docs), as the half spectrum.
    /// Panics if `real.len() != n^3`.
    #[must_use]
    pub fn forward(&self, real: &[f64]) -> Vec<Complex<f64>> {
        let n = self.n;
        let m = n / 2 + 1;
        assert_eq!(real.len(), n * n * n, "Fft3::forward: wrong input length");
        let mut modes = vec![Complex::new(0.0, 0.0); self.n_modes()];
        // Along k: each real line of n gives n/2 + 1 modes.
        modes
            .par_chunks_mut(m)
            .zip(real.par_chunks(n))
            .for_each_init(
                || (vec![Complex::new(0.0, 0.0); n], self.scratch(&self.fwd)),
                |(line, scratch), (out, inp)| {
                    for (c, &x) in line.iter_mut().zip(inp) {
                        *c = Complex::new(x, 0.0);
                    }
                    self.fwd.process_with_scratch(line, scratch);
                    out.copy_from_slice(&line[..m]);
                },
            );
        self.along_j(&mut modes, &self.fwd);
        self.along_i(&mut modes, &self.fwd);
        modes
    }

    /// The real field whose half spectrum is `modes` (layout in the module
    /// docs), with the `1/n^3` normalisation. The imaginary parts that a
    /// real field's spectrum cannot have (of the self-conjugate modes) are
    /// ignored. Panics if `modes.len() != n^2 (n/2 + 1)`.
    #[must_use]
    pub fn inverse(&self, modes: &[Complex<f64>]) -> Vec<f64> {
        let n = self.n;
        let m = n / 2 + 1;
        assert_eq!(
            modes.len(),
            self.n_modes(),
            "Fft3::inverse: wrong input length"
        );
        let mut work = modes.to_vec();
        self.along_i(&mut work, &self.inv);
        self.along_j(&mut work, &self.inv);
        let norm = 1.0 / (n as f64 * n as f64 * n as f64);
        let mut real = vec![0.0; n * n * n];
        real.par_chunks_mut(n)
            .zip(work.par_chunks(m))
            .for_each_init(
                || (vec![Complex::new(0.0, 0.0); n], self.scratch(&self.inv)),
                |(line, scratch), (out, half)| {
                    // The full Hermitian line from its half.
                    line[..m].copy_from_slice(half);
                    for k in m..n {
                        line[k] = half[n - k].conj();
                    }
                    self.inv.process_with_scratch(line, scratch);
                    for (o, c) in out.iter_mut().zip(line.iter()) {
                        *o = c.re * norm;
                    }
                },
            );
        real
    }

    fn scratch(&self, plan: &Arc<dyn Fft<f64>>) -> Vec<Complex<f64>> {
        vec![Complex::new(0.0, 0.0); plan.get_inplace_scratch_len()]
    }

    /// Transform along `j` (stride `n/2 + 1` inside each `i` slab).
    fn along_j(&self, data: &mut [Complex<f64>], plan: &Arc<dyn Fft<f64>>) {
        let n = self.n;
        let m = n / 2 + 1;
        data.par_chunks_mut(n * m).for_each_init(
            || (vec![Complex::new(0.0, 0.0); n], self.scratch(plan)),
            |(line, scratch), slab| {
                for k in 0..m {
                    for j in 0..n {
                        line[j] = slab[j * m + k];
                    }
                    plan.process_with_scratch(line, scratch);
                    for j in 0..n {
                        slab[j * m + k] = line[j];
                    }
                }
            },
        );
    }

    /// Transform along `i` (stride `n (n/2 + 1)`): lines gathered in
    /// parallel into a transposed copy, then written back.
    fn along_i(&self, data: &mut [Complex<f64>], plan: &Arc<dyn Fft<f64>>) {
        let n = self.n;
        let plane = n * (n / 2 + 1);
        let src: &[Complex<f64>] = data;
        let mut lines = vec![Complex::new(0.0, 0.0); n * plane];
        lines.par_chunks_mut(n).enumerate().for_each_init(
            || self.scratch(plan),
            |scratch, (jk, line)| {
                for i in 0..n {
                    line[i] = src[i * plane + jk];
                }
                plan.process_with_scratch(line, scratch);
            },
        );
        data.par_chunks_mut(plane).enumerate().for_each(|(i, out)| {
            for (jk, o) in out.iter_mut().enumerate() {
                *o = lines[jk * n + i];
            }
        });
    }
}
