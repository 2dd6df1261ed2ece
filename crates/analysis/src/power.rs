//! The matter power spectrum of particles in a periodic box: cloud-in-cell
//! assignment, an FFT, the assignment window deconvolved, spherical bins.
//!
//! # Estimator
//!
//! Masses are assigned to an `n^3` grid of cell size `H = L/n` with the
//! cloud-in-cell (CIC) kernel (Hockney & Eastwood 1981), periodic; the
//! density contrast `delta = rho / rho_mean - 1` is transformed with
//! [`Fft3`] (`delta_m = sum_x delta(x) e^{-2 pi i m.x/n}`), and each mode
//! `k = 2 pi m / L` (`m_i` in `(-n/2, n/2]`) gives
//!
//! ```text
//! P(k) = V / n^6 |delta_m|^2 / W(k)^2,
//! W(k) = prod_{i=x,y,z} sinc^2(pi m_i / n),   sinc(x) = sin(x) / x,
//! ```
//!
//! i.e. `W = prod sinc^2(k_i H / 2)`, the Fourier transform of the CIC
//! kernel, whose square (one `W` per assignment, as the field is a
//! convolution of the particles with the kernel) is divided out. Aliasing
//! of power beyond the Nyquist wavenumber `k_N = pi n / L` is not
//! corrected by [`power_spectrum`] (Jing 2005); it raises `P` towards
//! `k_N` (for shot noise by `prod (1 - 2/3 sin^2(pi m_i/2n)) / W^2`, 8
//! percent at `k_N / 4` along an axis), so trust that spectrum to about
//! `k_N / 2` for clustered matter. [`power_spectrum_interlaced`] cancels
//! the images of odd index sum with a second grid shifted by half a cell
//! (Sefusatti et al. 2016): for a Poisson set on 32^3 the mean excess
//! over the shot noise from `k_N / 2` to `k_N` falls from 0.113 to 0.006
//! (docs/analysis.md).
//!
//! Modes are binned in shells of width `k_f = 2 pi / L` centred on
//! integer multiples of `k_f`: bin `j` (from 1) holds the modes with
//! `j - 1/2 <= |m| < j + 1/2`, up to `j = n/2` (`k_N`). Each bin reports the
//! mean `|k|` and the mean `P` of its modes and their number, counting
//! `m` and `-m` as two modes (the full grid's count; the half spectrum
//! stores one of each pair except for the self-conjugate planes `m_z = 0`
//! and `m_z = n/2`). The `m = 0` mode is left out.
//!
//! # Shot noise
//!
//! Poisson sampling adds `P_shot = V sum m_i^2 / (sum m_i)^2`, which is
//! `V / N` for equal masses. It is reported (a column of the table) and
//! **not subtracted**.
//!
//! # Units
//!
//! `k` in inverse length and `P` in length cubed of the positions' unit:
//! `h/Mpc` and `(Mpc/h)^3` for positions in `Mpc/h`.
//!
//! # Determinism
//!
//! The assignment is sequential in particle order and the FFT's lines are
//! independent ([`Fft3`]); bins are summed in grid order. The thread count
//! does not change a bit.

use crate::error::{AnalysisError, check_box, check_particles};
use benzine_fft::Fft3;

/// The largest grid size per axis accepted (`1024^3` cells is 8 GiB of
/// `f64`; more would not fit on the machines this runs on).
pub const MAX_GRID: usize = 1024;

/// A binned power spectrum.
#[derive(Clone, Debug, PartialEq)]
pub struct PowerSpectrum {
    /// Mean `|k|` of each bin's modes (inverse length of the positions'
    /// unit).
    pub k: Vec<f64>,
    /// Mean `P(k)` of each bin's modes (length cubed).
    pub p: Vec<f64>,
    /// Number of modes in each bin (`m` and `-m` counted apart).
    pub n_modes: Vec<u64>,
    /// The Poisson shot noise `V sum m^2 / (sum m)^2` (length cubed), not
    /// subtracted from `p`.
    pub shot_noise: f64,
    /// The box side `L`.
    pub box_size: f64,
    /// The grid size `n`.
    pub n_grid: usize,
    /// Whether the grid was interlaced ([`power_spectrum_interlaced`]).
    pub interlaced: bool,
}

/// The CIC density contrast `rho / rho_mean - 1` on an `n^3` grid (layout
/// of [`Fft3`]: `(i n + j) n + k` with `i` along x) of particles at `pos`
/// (wrapped into `[0, L)`) with masses `mass`. Cell `(i, j, k)` is centred
/// on `(i, j, k) H`.
fn cic_contrast(pos: &[[f64; 3]], mass: &[f64], l: f64, n: usize) -> Vec<f64> {
    let mut rho = vec![0.0; n * n * n];
    let scale = n as f64 / l;
    let mut total = 0.0;
    for (x, &m) in pos.iter().zip(mass) {
        total += m;
        let mut i0 = [0usize; 3];
        let mut w1 = [0.0; 3];
        for a in 0..3 {
            let u = (x[a] * scale).rem_euclid(n as f64);
            let f = u.floor();
            // rem_euclid can round up to n itself.
            i0[a] = (f as usize) % n;
            w1[a] = u - f;
        }
        for (di, wi) in [(0, 1.0 - w1[0]), (1, w1[0])] {
            let i = (i0[0] + di) % n;
            for (dj, wj) in [(0, 1.0 - w1[1]), (1, w1[1])] {
                let j = (i0[1] + dj) % n;
                let row = (i * n + j) * n;
                let wij = m * wi * wj;
                rho[row + i0[2]] += wij * (1.0 - w1[2]);
                rho[row + (i0[2] + 1) % n] += wij * w1[2];
            }
        }
    }
    let mean = total / (n * n * n) as f64;
    for r in &mut rho {
        *r = *r / mean - 1.0;
    }
    rho
}

#[inline]
fn sinc(x: f64) -> f64 {
    if x == 0.0 { 1.0 } else { x.sin() / x }
}

/// The power spectrum of particles at `pos` with masses `mass` in the
/// periodic box `[0, L)^3` (`box_size = L`; positions outside are
/// wrapped) on an `n_grid^3` grid; see the module docs. Errors:
/// non-finite positions or masses, non-positive masses, no particles,
/// `L` not positive and finite, `n_grid` below 2 or above [`MAX_GRID`].
pub fn power_spectrum(
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
    n_grid: usize,
) -> Result<PowerSpectrum, AnalysisError> {
    spectrum(pos, mass, box_size, n_grid, false)
}

/// [`power_spectrum`] with interlacing (Hockney & Eastwood 1981; Sefusatti
/// et al. 2016): a second CIC grid shifted by half a cell along every
/// axis, its modes phase-shifted back by `e^{-i pi (m_x + m_y + m_z) / n}`
/// and averaged with the first grid's, which cancels the aliased images
/// whose index sum is odd (the largest ones, next to `k_N`), before the
/// window is divided out. Costs two assignments and two FFTs. Errors as
/// [`power_spectrum`]'s.
pub fn power_spectrum_interlaced(
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
    n_grid: usize,
) -> Result<PowerSpectrum, AnalysisError> {
    spectrum(pos, mass, box_size, n_grid, true)
}

fn spectrum(
    pos: &[[f64; 3]],
    mass: &[f64],
    box_size: f64,
    n_grid: usize,
    interlace: bool,
) -> Result<PowerSpectrum, AnalysisError> {
    check_particles(pos, Some(mass), None)?;
    check_box(box_size)?;
    if !(2..=MAX_GRID).contains(&n_grid) {
        return Err(AnalysisError::bad(
            "n_grid",
            n_grid,
            "the grid needs 2 to 1024 cells per axis",
        ));
    }
    if pos.is_empty() {
        return Err(AnalysisError::bad(
            "particles",
            0,
            "a power spectrum needs particles",
        ));
    }
    let n = n_grid;
    let l = box_size;
    let delta = cic_contrast(pos, mass, l, n);
    let fft = Fft3::new(n);
    let mut modes = fft.forward(&delta);
    drop(delta);
    let half = n / 2;
    let m_z = half + 1;
    if interlace {
        // Particles moved by -H/2: cell g of the second grid holds the
        // field at g H + H/2, so its mode m carries e^{i k.H/2} =
        // e^{i pi (m_x + m_y + m_z) / n} on the true mode and minus that
        // on the images of odd index sum.
        let shift = 0.5 * l / n as f64;
        let moved: Vec<[f64; 3]> = pos.iter().map(|x| x.map(|v| v - shift)).collect();
        let delta2 = cic_contrast(&moved, mass, l, n);
        drop(moved);
        let modes2 = fft.forward(&delta2);
        drop(delta2);
        let freq = |i: usize| -> i64 {
            if i <= half {
                i as i64
            } else {
                i as i64 - n as i64
            }
        };
        for i in 0..n {
            for j in 0..n {
                for k in 0..m_z {
                    let phase =
                        -std::f64::consts::PI * (freq(i) + freq(j) + k as i64) as f64 / n as f64;
                    let idx = (i * n + j) * m_z + k;
                    let rot = num_complex::Complex::from_polar(1.0, phase);
                    modes[idx] = 0.5 * (modes[idx] + modes2[idx] * rot);
                }
            }
        }
    }
    let nb = half;
    let mut sum_k = vec![0.0; nb + 1];
    let mut sum_p = vec![0.0; nb + 1];
    let mut count = vec![0u64; nb + 1];
    let volume = l * l * l;
    let n3 = (n * n * n) as f64;
    let norm = volume / (n3 * n3);
    let kf = 2.0 * std::f64::consts::PI / l;
    // Per-axis window factors sinc^2(pi m / n), by index.
    let freq = |i: usize| -> i64 {
        if i <= half {
            i as i64
        } else {
            i as i64 - n as i64
        }
    };
    let w1: Vec<f64> = (0..n)
        .map(|i| sinc(std::f64::consts::PI * freq(i) as f64 / n as f64).powi(2))
        .collect();
    for i in 0..n {
        let fi = freq(i);
        for j in 0..n {
            let fj = freq(j);
            for k in 0..m_z {
                let fk = k as i64;
                let m2 = (fi * fi + fj * fj + fk * fk) as f64;
                if m2 == 0.0 {
                    continue;
                }
                let mag = m2.sqrt();
                let bin = (mag + 0.5).floor() as usize;
                if bin > nb {
                    continue;
                }
                let w = w1[i] * w1[j] * w1[k];
                let p = modes[(i * n + j) * m_z + k].norm_sqr() * norm / (w * w);
                // The conjugate -m is a mode of its own, except in the
                // self-conjugate planes.
                let weight = if k == 0 || (n.is_multiple_of(2) && k == half) {
                    1
                } else {
                    2
                };
                sum_k[bin] += weight as f64 * mag * kf;
                sum_p[bin] += weight as f64 * p;
                count[bin] += weight;
            }
        }
    }
    let mut out = PowerSpectrum {
        k: Vec::new(),
        p: Vec::new(),
        n_modes: Vec::new(),
        shot_noise: 0.0,
        box_size: l,
        n_grid: n,
        interlaced: interlace,
    };
    for b in 1..=nb {
        if count[b] > 0 {
            out.k.push(sum_k[b] / count[b] as f64);
            out.p.push(sum_p[b] / count[b] as f64);
            out.n_modes.push(count[b]);
        }
    }
    let (m1, m2) = mass
        .iter()
        .fold((0.0, 0.0), |(a, b), &m| (a + m, b + m * m));
    out.shot_noise = volume * m2 / (m1 * m1);
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};
    use std::f64::consts::PI;

    fn lattice(n: usize, l: f64) -> Vec<[f64; 3]> {
        let h = l / n as f64;
        let mut pos = Vec::with_capacity(n * n * n);
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    pos.push([i as f64 * h, j as f64 * h, k as f64 * h]);
                }
            }
        }
        pos
    }

    /// [`lattice`] of `n^3` in a box of `l`, moved by `shift` and then
    /// displaced along x by `A sin(k x)`, `k = 2 pi mode / l`, `A` 1
    /// percent of the spacing; with `k` and `A`.
    fn sine_lattice(n: usize, l: f64, mode: usize, shift: [f64; 3]) -> (Vec<[f64; 3]>, f64, f64) {
        let k = 2.0 * PI * mode as f64 / l;
        let amp = 0.01 * l / n as f64;
        let pos = lattice(n, l)
            .into_iter()
            .map(|x| {
                let mut x = [x[0] + shift[0], x[1] + shift[1], x[2] + shift[2]];
                x[0] += amp * (k * x[0]).sin();
                x
            })
            .collect();
        (pos, k, amp)
    }

    /// The amplitude recovered from bin `bin` of `ps`, `sqrt(2 P n_modes /
    /// V) / k`, relative to `amp`, minus 1.
    fn recovered(ps: &PowerSpectrum, bin: usize, l: f64, k: f64, amp: f64) -> f64 {
        (2.0 * ps.p[bin] * ps.n_modes[bin] as f64 / l.powi(3)).sqrt() / k / amp - 1.0
    }

    /// A lattice displaced by `A sin(k q_x)` along x, `k = 2 pi m / L` (a
    /// Zel'dovich plane wave, `delta = -A k cos(k x)` to first order), has
    /// the power `V (A k)^2 / 4` in each of the modes `+-k`: summed over the
    /// shell it falls in, `P n_modes = V (A k)^2 / 2`, every other shell
    /// empty. The recovered `A_est = sqrt(2 P n_modes / V) / k`.
    ///
    /// With the lattice on the grid's cell centres (offset by `H/2` along
    /// x), CIC splits each particle between two nodes with weights
    /// `1/2 -+ d/H`, linear in the displacement `d` for `|d| < H/2`: the
    /// grid contrast is exactly `-(d_i - d_{i-1}) / H = -A k sinc(k H/2)
    /// cos(k x_i)`, and dividing by `W = sinc^2(k H/2)` leaves
    /// `A_est / A = 1 / sinc(k H / 2)`, `(k H)^2 / 24` above 1 (the window
    /// is that of a continuous field; a lattice is not one). Checked to
    /// rounding.
    #[test]
    fn a_sine_mode_on_a_lattice_recovers_its_amplitude() {
        let l = 100.0;
        for (mode, n) in [(2usize, 32usize), (5, 32), (3, 16)] {
            let h = l / n as f64;
            let (pos, k, amp) = sine_lattice(n, l, mode, [0.5 * h, 0.0, 0.0]);
            let mass = vec![1.0; pos.len()];
            let ps = power_spectrum(&pos, &mass, l, n).unwrap();
            let bin =
                ps.k.iter()
                    .position(|&kb| (kb / (2.0 * PI / l) - mode as f64).abs() < 0.5)
                    .unwrap();
            let rel = recovered(&ps, bin, l, k, amp);
            let predicted = 1.0 / sinc(0.5 * k * h) - 1.0;
            eprintln!(
                "mode {mode} grid {n}: A recovered to {rel:+.4e} (predicted {predicted:+.4e})"
            );
            // Measured agreement 1e-13 or better: rounding of the CIC
            // weights of a sub-percent displacement.
            assert!(
                (rel - predicted).abs() < 1e-9,
                "mode {mode}: {rel} vs {predicted}"
            );
            // The bias is (k H)^2 / 24 to leading order; the next term of
            // 1/sinc(x) - 1 = x^2/6 + 7 x^4/360 adds 7 x^2/60 relative,
            // 2.8 percent at the largest x = k H / 2 = 0.49 here.
            let leading = (k * h).powi(2) / 24.0;
            assert!((rel / leading - 1.0).abs() < 0.05, "{rel} vs {leading}");
            // Every other shell is empty to rounding (relative 1e-20
            // measured; the field is a single discrete mode).
            for (b, &p) in ps.p.iter().enumerate() {
                if b != bin {
                    assert!(p < 1e-12 * ps.p[bin], "bin {b}: {p}");
                }
            }
        }
    }

    /// A lattice on the grid's nodes displaced by a sine: CIC's weights
    /// `1 - |d|/H` have a kink at `d = 0`, so the grid field is not linear
    /// in the displacement and the amplitude is recovered only to
    /// `O(k H)`; measured -1.3e-2 at `m = 2`, `n = 32` (`k H = 0.39`),
    /// with 4e-3 of the power leaking into the second harmonic.
    #[test]
    fn a_sine_mode_on_grid_nodes_recovers_its_amplitude_to_k_h() {
        let (l, n, mode) = (100.0, 32usize, 2usize);
        let h = l / n as f64;
        let (pos, k, amp) = sine_lattice(n, l, mode, [0.0; 3]);
        let ps = power_spectrum(&pos, &vec![1.0; pos.len()], l, n).unwrap();
        let rel = recovered(&ps, mode - 1, l, k, amp);
        eprintln!("on nodes, mode {mode} grid {n}: A recovered to {rel:+.4e}");
        // Tolerance k H / 8 = 4.9e-2 (the kink's first-order effect is a
        // fraction of k H; measured 1.3e-2).
        assert!(rel.abs() < k * h / 8.0, "{rel}");
    }

    /// `n` uniform random points in the unit box.
    fn poisson_set(n: usize, seed: u64) -> Vec<[f64; 3]> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        (0..n)
            .map(|_| [rng.random(), rng.random(), rng.random()])
            .collect()
    }

    /// The sum of `f(m)` over the integer wave vectors `m` of a grid of
    /// `grid` (each component folded to -grid/2..=grid/2) in every shell
    /// `round(|m|)` from 1 to grid/2, and the shells' mode counts (index 0
    /// unused), as the estimator bins them.
    fn shell_sums(grid: usize, f: impl Fn([f64; 3]) -> f64) -> (Vec<f64>, Vec<f64>) {
        let half = grid / 2;
        let fold = |i: usize| {
            if i <= half {
                i as f64
            } else {
                i as f64 - grid as f64
            }
        };
        let mut sum = vec![0.0; half + 1];
        let mut count = vec![0.0; half + 1];
        for i in 0..grid {
            for j in 0..grid {
                for k in 0..grid {
                    let m = [fold(i), fold(j), fold(k)];
                    let mag = (m[0] * m[0] + m[1] * m[1] + m[2] * m[2]).sqrt();
                    let b = (mag + 0.5).floor() as usize;
                    if mag == 0.0 || b > half {
                        continue;
                    }
                    sum[b] += f(m);
                    count[b] += 1.0;
                }
            }
        }
        (sum, count)
    }

    /// Holds each bin of `ps` to the shot noise times the mean factor over
    /// its modes (`sum / count`, from [`shell_sums`]) within 5 of its
    /// Gaussian sigmas, and the bins' chi^2 (returned) to 4 sigma above its
    /// mean. `|delta|^2` of a Gaussian mode is exponential; a bin averages
    /// n_modes / 2 independent ones: relative sigma sqrt(2 / n_modes).
    fn check_shot_noise(ps: &PowerSpectrum, sum: &[f64], count: &[f64]) -> f64 {
        let mut chi2 = 0.0;
        for (b, (&p, &nm)) in ps.p.iter().zip(&ps.n_modes).enumerate() {
            let bin = b + 1;
            assert_eq!(nm as f64, count[bin], "bin {bin}");
            let e = ps.shot_noise * sum[bin] / count[bin];
            let sigma = e * (2.0 / nm as f64).sqrt();
            let z = (p - e) / sigma;
            assert!(
                z.abs() < 5.0,
                "bin {bin} (n_modes {nm}): {p} vs {e}, z = {z}"
            );
            chi2 += z * z;
        }
        // chi2 with `dof` degrees of freedom: mean dof, sigma sqrt(2 dof).
        let dof = ps.p.len() as f64;
        assert!(
            chi2 < dof + 4.0 * (2.0 * dof).sqrt(),
            "chi2 {chi2} for {dof}"
        );
        chi2
    }

    /// Uniform random (Poisson) points: the power in every bin is the shot
    /// noise `V/N` times the aliasing factor of CIC computed mode by mode
    /// here (Jing 2005, eq. 20), within the bin's Gaussian scatter.
    #[test]
    fn a_poisson_set_has_the_shot_noise() {
        let (n_part, l, grid) = (50_000usize, 1.0, 32usize);
        let pos = poisson_set(n_part, 2);
        let mass = vec![2.5; n_part];
        let ps = power_spectrum(&pos, &mass, l, grid).unwrap();
        assert!((ps.shot_noise - 1.0 / n_part as f64).abs() < 1e-15);
        // Per mode C(m) / W(m)^2, C = prod (1 - 2/3 sin^2(pi m_i / n)).
        let (sum, count) = shell_sums(grid, |m| {
            let mut ratio = 1.0;
            for a in m {
                let x = PI * a / grid as f64;
                let s = if x == 0.0 { 1.0 } else { x.sin() / x };
                ratio *= (1.0 - 2.0 / 3.0 * x.sin().powi(2)) / s.powi(4);
            }
            ratio
        });
        let chi2 = check_shot_noise(&ps, &sum, &count);
        eprintln!("Poisson: chi2 {chi2:.1} for {} bins", ps.p.len());
    }

    /// Interlaced, the Poisson set's power is the shot noise times the
    /// images of even index sum only: per mode `(prod A_i + prod B_i) / 2
    /// / W^2`, `A_i = sum_n W_1^2(m_i + n N) = 1 - 2/3 sin^2(pi m_i / N)`
    /// (Jing 2005) and `B_i` the same sum alternating in `n` (|n| <= 60
    /// here: its terms fall as n^-4, the rest ~1e-7). Each shell within the
    /// bin's Gaussian scatter (measured chi^2 14.4 for 16 shells), and from
    /// k_N / 2 to k_N the mean excess over the shot noise is smaller than
    /// without interlacing (measured 0.0060 against 0.1134).
    #[test]
    fn interlacing_brings_a_poisson_set_closer_to_the_shot_noise() {
        let (n_part, l, grid) = (50_000usize, 1.0, 32usize);
        let pos = poisson_set(n_part, 2);
        let mass = vec![1.0; n_part];
        let plain = power_spectrum(&pos, &mass, l, grid).unwrap();
        let inter = power_spectrum_interlaced(&pos, &mass, l, grid).unwrap();
        assert_eq!(plain.n_modes, inter.n_modes);
        let half = grid / 2;
        let w2 = |x: f64| if x == 0.0 { 1.0 } else { (x.sin() / x).powi(4) };
        let ab = |m: f64| {
            let x = PI * m / grid as f64;
            let a = 1.0 - 2.0 / 3.0 * x.sin().powi(2);
            let b: f64 = (-60i32..=60)
                .map(|n| {
                    let sign = if n % 2 == 0 { 1.0 } else { -1.0 };
                    sign * w2(PI * (m + n as f64 * grid as f64) / grid as f64)
                })
                .sum();
            (a, b, w2(x))
        };
        let (sum, count) = shell_sums(grid, |m| {
            let (mut pa, mut pb, mut pw) = (1.0, 1.0, 1.0);
            for a in m {
                let (x, y, w) = ab(a);
                pa *= x;
                pb *= y;
                pw *= w;
            }
            0.5 * (pa + pb) / pw
        });
        let chi2 = check_shot_noise(&inter, &sum, &count);
        let (mut ex_plain, mut ex_inter, mut shells) = (0.0, 0.0, 0.0);
        for b in (half / 2 - 1)..inter.p.len() {
            ex_plain += plain.p[b] / plain.shot_noise - 1.0;
            ex_inter += inter.p[b] / inter.shot_noise - 1.0;
            shells += 1.0;
        }
        eprintln!(
            "interlaced Poisson: chi2 {chi2:.1} for {} bins; mean excess over the shot noise from \
             k_N/2 to k_N: {:.4} plain, {:.4} interlaced",
            inter.p.len(),
            ex_plain / shells,
            ex_inter / shells
        );
        assert!(ex_inter.abs() < ex_plain.abs(), "{ex_inter} {ex_plain}");
    }

    /// A lattice at the cell centres displaced by a sine near the Nyquist
    /// frequency (m = 12 of 32, k = 0.75 k_N): interlaced, the recovered
    /// amplitude is nearer the truth than plain CIC's `1 / sinc(k H / 2)`
    /// (the lattice's aliases of odd index cancel): measured -0.118
    /// interlaced against +0.275 plain.
    #[test]
    fn interlacing_recovers_a_sine_mode_near_nyquist_better() {
        let (l, n, mode) = (100.0, 32usize, 12usize);
        let h = l / n as f64;
        let (pos, k, amp) = sine_lattice(n, l, mode, [0.5 * h; 3]);
        let est = |ps: &PowerSpectrum| recovered(ps, mode - 1, l, k, amp);
        let mass = vec![1.0; pos.len()];
        let plain = est(&power_spectrum(&pos, &mass, l, n).unwrap());
        let inter = est(&power_spectrum_interlaced(&pos, &mass, l, n).unwrap());
        eprintln!("sine m = {mode} of {n}: amplitude {plain:+.4e} plain, {inter:+.4e} interlaced");
        // Plain: the known 1 / sinc(k H / 2) - 1 (rounding 1e-9).
        let x = 0.5 * k * h;
        assert!((plain - (x / x.sin() - 1.0)).abs() < 1e-9, "{plain}");
        assert!(inter.abs() < plain.abs(), "{inter} {plain}");
    }

    #[test]
    fn the_thread_count_does_not_change_a_bit() {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
        let pos: Vec<[f64; 3]> = (0..20_000)
            .map(|_| {
                [
                    rng.random::<f64>() * 7.0,
                    rng.random::<f64>() * 7.0,
                    rng.random::<f64>() * 7.0,
                ]
            })
            .collect();
        let mass: Vec<f64> = (0..20_000).map(|i| 1.0 + (i % 5) as f64).collect();
        let run =
            |t: usize| benzine_mdl::on_threads(t, || power_spectrum(&pos, &mass, 7.0, 24).unwrap());
        let (a, b) = (run(1), run(3));
        assert!(
            a.p.iter()
                .zip(&b.p)
                .all(|(x, y)| x.to_bits() == y.to_bits())
        );
        assert_eq!(a, b);
    }

    #[test]
    fn bad_input_is_an_error_naming_it() {
        let mut pos = vec![[0.1, 0.2, 0.3]; 4];
        let mass = vec![1.0; 4];
        for (l, g, word) in [
            (0.0, 8, "box"),
            (-1.0, 8, "box"),
            (f64::NAN, 8, "box"),
            (1.0, 0, "n_grid"),
            (1.0, 1, "n_grid"),
            (1.0, 5000, "n_grid"),
        ] {
            let e = power_spectrum(&pos, &mass, l, g).unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
        pos[2][0] = f64::INFINITY;
        let e = power_spectrum(&pos, &mass, 1.0, 8).unwrap_err().to_string();
        assert!(e.contains("particle 2") && e.contains("position x"), "{e}");
        let e = power_spectrum(&[], &[], 1.0, 8).unwrap_err().to_string();
        assert!(e.contains("needs particles"), "{e}");
    }
}
