//! Cosmological initial conditions against independent answers: P(k) of
//! the field and of the displaced particles (a CIC estimator written
//! here), 2LPT against direct Fourier sums, D(a) against an RK4 integration
//! of the growth equation and against colossus, EH98 and sigma_8 against
//! colossus, seed stability, bad input.

use benzine_fft::Fft3;
use benzine_ic::IcError;
use benzine_ic::cosmo::{BOX_HUBBLE0, CosmologicalIc, Transfer};
use benzine_ic::field::gaussian_modes;
use benzine_ic::growth::Background;
use benzine_ic::linear::{EisensteinHu, LinearPower, TableColumn, TransferSource};
use benzine_ic::lpt;
use num_complex::Complex;
use std::f64::consts::PI;

fn signed(i: usize, n: usize) -> i64 {
    if i <= n / 2 {
        i as i64
    } else {
        i as i64 - n as i64
    }
}

/// Per bin of integer |k| index width `w`: (k centre h/Mpc, count, sum of
/// measured |x|^2, sum of expected).
fn bin_ratio(
    n: usize,
    w: f64,
    measured: impl Fn(usize, usize, usize) -> f64,
    expected: impl Fn(usize, usize, usize) -> f64,
) -> Vec<(f64, usize, f64, f64)> {
    let m = n / 2 + 1;
    let nb = (n as f64 / w) as usize + 2;
    let mut bins = vec![(0.0, 0usize, 0.0, 0.0); nb];
    for i in 0..n {
        for j in 0..n {
            for k in 0..m {
                let (a, b, c) = (signed(i, n), signed(j, n), signed(k, n));
                if [a, b, c].iter().any(|x| x.unsigned_abs() as usize == n / 2) {
                    continue;
                }
                let kk = ((a * a + b * b + c * c) as f64).sqrt();
                if kk == 0.0 {
                    continue;
                }
                // Half-complex: modes with k > 0 stand for two.
                let mult = if k == 0 { 1 } else { 2 };
                let bin = &mut bins[(kk / w) as usize];
                bin.0 += kk * mult as f64;
                bin.1 += mult;
                bin.2 += measured(i, j, k) * mult as f64;
                bin.3 += expected(i, j, k) * mult as f64;
            }
        }
    }
    bins.into_iter()
        .filter(|b| b.1 > 0)
        .map(|b| (b.0 / b.1 as f64, b.1, b.2, b.3))
        .collect()
}

fn k_of(n: usize, l: f64, i: usize, j: usize, k: usize) -> f64 {
    let (a, b, c) = (signed(i, n), signed(j, n), signed(k, n));
    2.0 * PI / l * ((a * a + b * b + c * c) as f64).sqrt()
}

#[test]
fn field_power_matches_the_input_spectrum() {
    let ic = CosmologicalIc {
        n_grid: 64,
        box_mpc_h: 300.0,
        seed: 11,
        ..CosmologicalIc::default()
    };
    let power = ic.linear_power().unwrap();
    let delta = ic.delta_modes(&power).unwrap();
    let (n, l) = (ic.n_grid, ic.box_mpc_h);
    let m = n / 2 + 1;
    let vol = l.powi(3);
    let n6 = (n as f64).powi(6);
    let bins = bin_ratio(
        n,
        4.0,
        |i, j, k| delta[(i * n + j) * m + k].norm_sqr() * vol / n6,
        |i, j, k| power.power(k_of(n, l, i, j, k), 0.0),
    );
    let mut checked = 0;
    let mut worst = 0.0f64;
    for (kc, count, meas, exp) in &bins {
        let r = meas / exp;
        eprintln!("field P(k) k index {kc:5.1}: {count:6} modes, measured / input {r:.4}");
        // Half the modes are independent; |w|^2 is exponential, so the
        // ratio's standard error is sqrt(2 / count): 1.6 percent at 8000,
        // and 5 percent is 3 standard errors.
        if *count >= 8000 {
            checked += 1;
            worst = worst.max((r - 1.0).abs());
        }
    }
    eprintln!("{checked} bins with >= 8000 modes, worst |ratio - 1| {worst:.4}");
    assert!(checked >= 5);
    assert!(worst < 0.05, "worst bin off by {worst}");
}

/// An independent CIC density estimate of `pos` (box `l`, `nc` cells per
/// side), returned as modes with the CIC window deconvolved.
fn cic_modes(pos: &[[f64; 3]], mass: &[f64], l: f64, nc: usize) -> Vec<Complex<f64>> {
    let mut rho = vec![0.0; nc * nc * nc];
    let h = l / nc as f64;
    for (p, &mp) in pos.iter().zip(mass) {
        let mut base = [0usize; 3];
        let mut frac = [0.0; 3];
        for a in 0..3 {
            let s = p[a] / h;
            let f = s.floor();
            base[a] = (f as i64).rem_euclid(nc as i64) as usize;
            frac[a] = s - f;
        }
        for dx in 0..2 {
            for dy in 0..2 {
                for dz in 0..2 {
                    let wx = if dx == 0 { 1.0 - frac[0] } else { frac[0] };
                    let wy = if dy == 0 { 1.0 - frac[1] } else { frac[1] };
                    let wz = if dz == 0 { 1.0 - frac[2] } else { frac[2] };
                    let (x, y, z) = (
                        (base[0] + dx) % nc,
                        (base[1] + dy) % nc,
                        (base[2] + dz) % nc,
                    );
                    rho[(x * nc + y) * nc + z] += mp * wx * wy * wz;
                }
            }
        }
    }
    let mean = rho.iter().sum::<f64>() / rho.len() as f64;
    let delta: Vec<f64> = rho.iter().map(|r| r / mean - 1.0).collect();
    let mut modes = Fft3::new(nc).forward(&delta);
    let m = nc / 2 + 1;
    let sinc = |x: f64| if x == 0.0 { 1.0 } else { x.sin() / x };
    for i in 0..nc {
        for j in 0..nc {
            for k in 0..m {
                let w: f64 = [i, j, k]
                    .iter()
                    .map(|&c| sinc(PI * signed(c, nc) as f64 / nc as f64).powi(2))
                    .product();
                modes[(i * nc + j) * m + k] /= w;
            }
        }
    }
    modes
}

#[test]
fn displaced_particles_have_the_field_power() {
    // Zel'dovich at z = 100, where the rms displacement is ~2 percent of
    // the lattice spacing, so the particles' density is -div psi to
    // ~1e-2 relative. The CIC grid has twice the lattice's resolution and
    // is offset by half a CIC cell, so that every lattice point sits at a
    // cell centre (where CIC's response to a small move is linear).
    let ic = CosmologicalIc {
        n_grid: 32,
        box_mpc_h: 200.0,
        z_start: 100.0,
        seed: 5,
        lpt: 1,
        ..CosmologicalIc::default()
    };
    let b = ic.generate().unwrap();
    let (n, l) = (ic.n_grid, ic.box_mpc_h);
    let nc = 2 * n;
    let shift = 0.5 * l / nc as f64;
    let pos: Vec<[f64; 3]> = b
        .pos
        .iter()
        .map(|p| [p[0] + shift, p[1] + shift, p[2] + shift])
        .collect();
    let meas = cic_modes(&pos, &b.mass, l, nc);
    // The expected modes: the realised linear field at z = 100.
    let power = ic.linear_power().unwrap();
    let delta = ic.delta_modes(&power).unwrap();
    let d1 = ic.background().unwrap().growth(b.a_start);
    let (m, mc) = (n / 2 + 1, nc / 2 + 1);
    let n3 = (n * n * n) as f64;
    let nc3 = (nc * nc * nc) as f64;
    // Compare modes with |k index| < n/4 (half the lattice's Nyquist),
    // where CIC's aliasing is below a few percent.
    let mut worst = 0.0f64;
    let mut bins = vec![(0usize, 0.0, 0.0); n / 4 + 1];
    for i in 0..n {
        for j in 0..n {
            for k in 0..m {
                let (a, bb, c) = (signed(i, n), signed(j, n), signed(k, n));
                let kk = ((a * a + bb * bb + c * c) as f64).sqrt();
                if kk == 0.0 || kk >= (n / 4) as f64 {
                    continue;
                }
                let ic_ = |s: i64| s.rem_euclid(nc as i64) as usize;
                let got = meas[(ic_(a) * nc + ic_(bb)) * mc + c as usize] / nc3;
                let want = delta[(i * n + j) * m + k] * d1 / n3;
                let bin = &mut bins[kk as usize];
                bin.0 += 1;
                bin.1 += got.norm_sqr();
                bin.2 += want.norm_sqr();
                // A shift of half a CIC cell is a phase: compare powers.
                worst = worst.max((got.norm() / want.norm() - 1.0).abs());
            }
        }
    }
    for (kb, (count, g, w)) in bins.iter().enumerate() {
        if *count > 0 {
            eprintln!(
                "particles k index {kb}: {count} modes, CIC power / field power {:.4}",
                g / w
            );
        }
    }
    eprintln!("worst single-mode amplitude ratio - 1: {worst:.4}");
    // Single modes differ by up to 9.4 percent (measured): the
    // second-order density of the displacement has random phases against
    // each mode. Per bin (17 to 393 modes) the deconvolved CIC power and
    // the field's differ by CIC's aliasing (second order in k h, ~ (2/3)
    // (k h / 2)^2, about 1 percent at k h = pi/4 for the CIC cell h) and
    // that noise averaged down: measured 0.01 to 1.1 percent, rising with
    // k as expected; bound 3 percent.
    for (count, g, w) in &bins {
        if *count > 0 {
            assert!((g / w - 1.0).abs() < 0.03, "{g} vs {w}");
        }
    }
}

/// The full complex spectrum (all n^3 modes) of a half-complex array.
fn full(modes: &[Complex<f64>], n: usize) -> Vec<Complex<f64>> {
    let m = n / 2 + 1;
    let mut f = vec![Complex::new(0.0, 0.0); n * n * n];
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                f[(i * n + j) * n + k] = if k < m {
                    modes[(i * n + j) * m + k]
                } else {
                    modes[(((n - i) % n) * n + (n - j) % n) * m + (n - k)].conj()
                };
            }
        }
    }
    f
}

#[test]
fn second_order_against_direct_fourier_sums() {
    // 8^3 grid: every derivative and both transforms of the 2LPT chain as
    // direct O(N^2) sums over all modes, no FFT.
    let (n, l) = (8usize, 40.0);
    let eh = EisensteinHu::new(0.31, 0.049, 0.68, 2.7255).unwrap();
    let bg = Background::new(0.31, 0.69).unwrap();
    let p = LinearPower::new(TransferSource::EisensteinHu(eh), 0.965, 0.81, bg).unwrap();
    let delta_h = gaussian_modes(n, l, 3, |k| p.power(k, 0.0));
    let delta = full(&delta_h, n);
    let n3 = n * n * n;
    let kf = 2.0 * PI / l;
    let kvec = |idx: usize| -> Option<[f64; 3]> {
        let c = [idx / (n * n), (idx / n) % n, idx % n];
        if c.contains(&(n / 2)) || idx == 0 {
            return None;
        }
        Some([
            signed(c[0], n) as f64 * kf,
            signed(c[1], n) as f64 * kf,
            signed(c[2], n) as f64 * kf,
        ])
    };
    let phase = |kx: usize, x: usize, sign: f64| {
        let (a, b) = (
            [kx / (n * n), (kx / n) % n, kx % n],
            [x / (n * n), (x / n) % n, x % n],
        );
        let dot = (0..3)
            .map(|d| signed(a[d], n) as f64 * b[d] as f64)
            .sum::<f64>();
        Complex::from_polar(1.0, sign * 2.0 * PI * dot / n as f64)
    };
    let inverse = |g: &dyn Fn(usize) -> Complex<f64>| -> Vec<f64> {
        (0..n3)
            .map(|x| {
                (0..n3)
                    .map(|kx| g(kx) * phase(kx, x, 1.0))
                    .sum::<Complex<f64>>()
                    .re
                    / n3 as f64
            })
            .collect()
    };
    let pairs = [(0, 0), (1, 1), (2, 2), (0, 1), (0, 2), (1, 2)];
    let d: Vec<Vec<f64>> = pairs
        .iter()
        .map(|&(a, b)| {
            inverse(&|kx| match kvec(kx) {
                Some(k) => delta[kx] * (k[a] * k[b] / (k[0] * k[0] + k[1] * k[1] + k[2] * k[2])),
                None => Complex::new(0.0, 0.0),
            })
        })
        .collect();
    let s: Vec<f64> = (0..n3)
        .map(|x| {
            d[0][x] * d[1][x] + d[0][x] * d[2][x] + d[1][x] * d[2][x]
                - d[3][x].powi(2)
                - d[4][x].powi(2)
                - d[5][x].powi(2)
        })
        .collect();
    let s_k: Vec<Complex<f64>> = (0..n3)
        .map(|kx| (0..n3).map(|x| s[x] * phase(kx, x, -1.0)).sum())
        .collect();
    let fft = Fft3::new(n);
    let psi2 = lpt::second_order(&fft, &delta_h, l);
    let psi1 = lpt::first_order(&delta_h, n, l);
    let mut worst = [0.0f64; 2];
    let mut scale = [0.0f64; 2];
    for a in 0..3 {
        let direct2 = inverse(&|kx| match kvec(kx) {
            Some(k) => {
                Complex::new(0.0, -k[a] / (k[0] * k[0] + k[1] * k[1] + k[2] * k[2])) * s_k[kx]
            }
            None => Complex::new(0.0, 0.0),
        });
        let direct1 = inverse(&|kx| match kvec(kx) {
            Some(k) => {
                Complex::new(0.0, k[a] / (k[0] * k[0] + k[1] * k[1] + k[2] * k[2])) * delta[kx]
            }
            None => Complex::new(0.0, 0.0),
        });
        for (w, (direct, fast)) in [
            (direct1, fft.inverse(&psi1[a])),
            (direct2, fft.inverse(&psi2[a])),
        ]
        .into_iter()
        .enumerate()
        {
            for (x, y) in direct.iter().zip(&fast) {
                worst[w] = worst[w].max((x - y).abs());
                scale[w] = scale[w].max(x.abs());
            }
        }
    }
    eprintln!(
        "FFT vs direct sums: psi1 max diff {:.2e} of max {:.3e}, psi2 {:.2e} of {:.3e}",
        worst[0], scale[0], worst[1], scale[1]
    );
    // Both are sums of 512 terms in double precision: ~1e-13 relative.
    assert!(scale[1] > 0.0 && worst[0] < 1e-11 * scale[0] && worst[1] < 1e-11 * scale[1]);
}

#[test]
fn second_order_of_two_crossed_waves() {
    // delta = A cos(k x) + B cos(k y) (in the D = 1 field): phi1 =
    // -A/k^2 cos(kx) - B/k^2 cos(ky), so S = phi,xx phi,yy = A B cos(kx)
    // cos(ky), and grad phi2 with lap phi2 = S is
    // A B / (2 k) (sin(kx) cos(ky), cos(kx) sin(ky), 0).
    let (n, l) = (16usize, 1.0);
    let m = n / 2 + 1;
    let (amp_a, amp_b) = (0.3, 0.2);
    let mut delta = vec![Complex::new(0.0, 0.0); n * n * m];
    let n3 = (n * n * n) as f64;
    // cos(kx) with k = 2 pi / L: modes +-1 along x carry n^3 / 2 each.
    delta[n * m] = Complex::new(amp_a * n3 / 2.0, 0.0);
    delta[(n - 1) * n * m] = Complex::new(amp_a * n3 / 2.0, 0.0);
    delta[m] = Complex::new(amp_b * n3 / 2.0, 0.0);
    delta[(n - 1) * m] = Complex::new(amp_b * n3 / 2.0, 0.0);
    let fft = Fft3::new(n);
    let psi2 = lpt::second_order(&fft, &delta, l);
    let k = 2.0 * PI / l;
    let fx = fft.inverse(&psi2[0]);
    let fy = fft.inverse(&psi2[1]);
    let fz = fft.inverse(&psi2[2]);
    let mut worst = 0.0f64;
    for i in 0..n {
        for j in 0..n {
            for kk in 0..n {
                let (x, y) = (i as f64 * l / n as f64, j as f64 * l / n as f64);
                let idx = (i * n + j) * n + kk;
                let c = amp_a * amp_b / (2.0 * k);
                worst = worst
                    .max((fx[idx] - c * (k * x).sin() * (k * y).cos()).abs())
                    .max((fy[idx] - c * (k * x).cos() * (k * y).sin()).abs())
                    .max(fz[idx].abs());
            }
        }
    }
    // Exact on the grid (the source has only modes (+-1, +-1, 0)): round-off.
    assert!(worst < 1e-14, "{worst}");
}

/// D(a) / D(1) and f(a) by RK4 on the growth equation in ln a:
/// D'' + (2 + dln E/dln a) D' = 3/2 Om(a) D, from the matter-era growing
/// mode D = a at a = 1e-5.
fn growth_rk4(om: f64, ol: f64, a_out: &[f64]) -> Vec<(f64, f64)> {
    let ok = 1.0 - om - ol;
    let e2 = |a: f64| om / (a * a * a) + ok / (a * a) + ol;
    let rhs = |x: f64, y: [f64; 2]| {
        let a = x.exp();
        let dlne = (-3.0 * om / (a * a * a) - 2.0 * ok / (a * a)) / (2.0 * e2(a));
        let omm = om / (a * a * a * e2(a));
        [y[1], -(2.0 + dlne) * y[1] + 1.5 * omm * y[0]]
    };
    let mut out = Vec::new();
    let mut all = a_out.to_vec();
    all.push(1.0);
    let mut x = 1e-5f64.ln();
    let mut y = [1e-5, 1e-5];
    let steps_per_unit = 2000.0;
    for &a in &all {
        let xe = a.ln();
        let steps = ((xe - x) * steps_per_unit).ceil() as usize;
        let h = (xe - x) / steps as f64;
        for _ in 0..steps {
            let k1 = rhs(x, y);
            let k2 = rhs(
                x + h / 2.0,
                [y[0] + h / 2.0 * k1[0], y[1] + h / 2.0 * k1[1]],
            );
            let k3 = rhs(
                x + h / 2.0,
                [y[0] + h / 2.0 * k2[0], y[1] + h / 2.0 * k2[1]],
            );
            let k4 = rhs(x + h, [y[0] + h * k3[0], y[1] + h * k3[1]]);
            for c in 0..2 {
                y[c] += h / 6.0 * (k1[c] + 2.0 * k2[c] + 2.0 * k3[c] + k4[c]);
            }
            x += h;
        }
        out.push((y[0], y[1] / y[0]));
    }
    let d1 = out.last().unwrap().0;
    out.pop();
    out.into_iter().map(|(d, f)| (d / d1, f)).collect()
}

#[test]
fn growth_against_rk4_and_colossus() {
    let a_s = [0.02, 0.1, 0.5];
    // colossus 1.4.0 growthFactor (crates/ic/tests/colossus_reference.py),
    // flat Om 0.31 and curved Om 0.3, OL 0.5, no radiation.
    let colossus = [
        (
            0.31,
            0.69,
            [
                0.025480400848176196,
                0.12734987597689468,
                0.6084174861739275,
            ],
        ),
        (
            0.3,
            0.5,
            [0.03059801018613376, 0.14848873105715218, 0.6339414504986719],
        ),
    ];
    for (om, ol, col) in colossus {
        let bg = Background::new(om, ol).unwrap();
        let rk = growth_rk4(om, ol, &a_s);
        for (i, &a) in a_s.iter().enumerate() {
            let (d, f) = (bg.growth(a), bg.growth_rate(a));
            eprintln!(
                "Om {om} OL {ol} a {a}: D {d:.10} RK4 {:.10} colossus {:.10}; f {f:.8} RK4 {:.8}",
                rk[i].0, col[i], rk[i].1
            );
            // RK4 with 2000 steps per e-fold: error ~ h^4 ~ 1e-13; the
            // start D = a at a = 1e-5 misses the Lambda and curvature
            // corrections, O(Ok a / Om) ~ 1e-5 relative, shared by D(1) so
            // that the ratio keeps less. Measured: see stderr.
            assert!((d / rk[i].0 - 1.0).abs() < 1e-5, "D {d} vs RK4 {}", rk[i].0);
            assert!((f / rk[i].1 - 1.0).abs() < 1e-5, "f {f} vs RK4 {}", rk[i].1);
            // colossus integrates the same integral with its own
            // quadrature and interpolation tables: 1e-4.
            assert!(
                (d / col[i] - 1.0).abs() < 1e-4,
                "D {d} vs colossus {}",
                col[i]
            );
        }
    }
}

#[test]
fn eh98_and_sigma8_against_colossus() {
    // colossus 1.4.0 (crates/ic/tests/colossus_reference.py): Eisenstein &
    // Hu 1998 with baryons, h 0.68, Om 0.31, Ob 0.049, Tcmb 2.7255, and
    // P(k) normalised to sigma8 = 0.81 with ns = 0.965.
    let k = [1e-3, 0.01, 0.05, 0.1, 0.2, 0.5, 1.0, 5.0];
    let t_col = [
        0.992310138e-00,
        7.81133366e-01,
        2.72286557e-01,
        1.31844666e-01,
        5.54289418e-02,
        1.42057826e-02,
        4.72372087e-03,
        3.08756651e-04,
    ];
    let p_col = [
        3.72083599e+03,
        2.12714550e+04,
        1.22152985e+04,
        5.59075010e+03,
        1.92882547e+03,
        3.06738399e+02,
        6.62085509e+01,
        1.33686809e+00,
    ];
    let eh = EisensteinHu::new(0.31, 0.049, 0.68, 2.7255).unwrap();
    let bg = Background::new(0.31, 0.69).unwrap();
    let p = LinearPower::new(TransferSource::EisensteinHu(eh), 0.965, 0.81, bg).unwrap();
    for i in 0..k.len() {
        let (t, pk) = (eh.transfer(k[i]), p.power(k[i], 0.0));
        eprintln!(
            "k {:6}: T {t:.6e} / colossus {:.6} ; P / colossus {:.6}",
            k[i],
            t / t_col[i],
            pk / p_col[i]
        );
        // The same fit: only round-off and constants differ (measured
        // below 1e-6 for T); P also carries colossus's sigma_8 quadrature
        // (its own sigma(8) of that P is 0.81035, 4e-4 high): 1 percent
        // is the brief's bound.
        assert!((t / t_col[i] - 1.0).abs() < 0.01);
        assert!((pk / p_col[i] - 1.0).abs() < 0.01);
    }
}

#[test]
fn same_bits_on_any_thread_count_and_shared_modes_at_any_grid() {
    let ic = CosmologicalIc {
        n_grid: 16,
        box_mpc_h: 64.0,
        seed: 9,
        gas: true,
        ..CosmologicalIc::default()
    };
    let on = |t: usize, ic: &CosmologicalIc| benzine_mdl::on_threads(t, || ic.generate().unwrap());
    let (a, b) = (on(1, &ic), on(2, &ic));
    let bits = |v: &Vec<[f64; 3]>| v.iter().flatten().map(|x| x.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a.pos), bits(&b.pos));
    assert_eq!(bits(&a.vel), bits(&b.vel));
    // Grid 16 and 32 in the same box: modes with every |component| < 8
    // are the same (n^3 is a power of two, so the normalisation n^3 /
    // L^(3/2) scales the 32 grid's modes by exactly 8).
    let big = CosmologicalIc {
        n_grid: 32,
        ..ic.clone()
    };
    let pw = ic.linear_power().unwrap();
    let (d16, d32) = (ic.delta_modes(&pw).unwrap(), big.delta_modes(&pw).unwrap());
    let (m16, m32) = (9, 17);
    let mut shared = 0;
    for i in 0..16 {
        for j in 0..16 {
            for k in 0..8 {
                let (si, sj) = (signed(i, 16), signed(j, 16));
                if si.abs() == 8 || sj.abs() == 8 {
                    continue;
                }
                let u = |s: i64| s.rem_euclid(32) as usize;
                let x = d16[(i * 16 + j) * m16 + k];
                let y = d32[(u(si) * 32 + u(sj)) * m32 + k] / 8.0;
                assert_eq!(
                    (x.re.to_bits(), x.im.to_bits()),
                    (y.re.to_bits(), y.im.to_bits())
                );
                shared += 1;
            }
        }
    }
    assert_eq!(shared, 15 * 15 * 8);
}

#[test]
fn code_units_are_gasolines_box_units() {
    let ic = CosmologicalIc {
        n_grid: 8,
        box_mpc_h: 50.0,
        z_start: 30.0,
        gas: true,
        ..CosmologicalIc::default()
    };
    let b = ic.generate().unwrap();
    let cu = b.code_units();
    // H0 in code units must come out sqrt(8 pi / 3) from the unit system
    // built from mass and length alone (G = 1, critical density 1).
    assert!(
        (cu.hubble0 / BOX_HUBBLE0 - 1.0).abs() < 1e-12,
        "{}",
        cu.hubble0
    );
    // The velocity unit is L H0 / sqrt(8 pi / 3) = 100 * box km/s / sqrt(8 pi / 3).
    assert!((cu.velocity_km_s / (100.0 * 50.0 / BOX_HUBBLE0) - 1.0).abs() < 1e-12);
    let p = b.to_code_units();
    let m: f64 = p.mass.iter().sum();
    assert!((m / 0.31 - 1.0).abs() < 1e-12, "box mass {m}");
    let gas_m: f64 = (0..p.len())
        .filter(|&i| p.kind[i] == benzine_particles::Kind::Gas)
        .map(|i| p.mass[i])
        .sum();
    assert!((gas_m / 0.049 - 1.0).abs() < 1e-12, "gas mass {gas_m}");
    assert!(p.pos.iter().flatten().all(|x| (-0.5..0.5).contains(x)));
    for i in 0..p.len() {
        for k in 0..3 {
            let v = p.vel[i][k] * b.a_start * cu.velocity_km_s;
            assert!((v - b.vel[i][k]).abs() <= 1e-12 * b.vel[i][k].abs().max(1e-300));
        }
    }
    // Gas temperature (1 + z) T_cmb above z = 150 does not apply: z = 30
    // gives the adiabatic T_cmb 151 (31 / 151)^2 = 17.3 K.
    let g = p.gas.as_ref().unwrap();
    let t = g.u[0] * (2.0 / 3.0) * 1.22 / cu.gas_const;
    assert!(
        (t - 2.7255 * 151.0 * (31.0f64 / 151.0).powi(2)).abs() < 1e-9 * t,
        "T = {t}"
    );
    assert!(b.params_toml("ic.tipsy", "out").contains("comoving = true"));
}

fn err(ic: CosmologicalIc) -> String {
    match ic.generate() {
        Err(e @ IcError::Parameter { .. }) | Err(e @ IcError::Table { .. }) => e.to_string(),
        Ok(_) => panic!("accepted {ic:?}"),
    }
}

#[test]
fn bad_input_names_the_parameter_or_file() {
    let d = CosmologicalIc {
        n_grid: 8,
        ..CosmologicalIc::default()
    };
    let e = err(CosmologicalIc {
        box_mpc_h: -1.0,
        ..d.clone()
    });
    assert!(e.contains("box"), "{e}");
    for n in [0, 7, 2] {
        let e = err(CosmologicalIc {
            n_grid: n,
            ..d.clone()
        });
        assert!(e.contains("n_grid") && e.contains("even"), "{e}");
    }
    let e = err(CosmologicalIc {
        omega_b: 0.5,
        ..d.clone()
    });
    assert!(e.contains("omega_b") && e.contains("omega_m"), "{e}");
    let e = err(CosmologicalIc {
        z_start: f64::NAN,
        ..d.clone()
    });
    assert!(e.contains("z_start"), "{e}");
    let e = err(CosmologicalIc {
        lpt: 3,
        ..d.clone()
    });
    assert!(e.contains("lpt"), "{e}");
    let dir = std::env::temp_dir().join(format!("benzine-ic-bad-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let table = |path: std::path::PathBuf| CosmologicalIc {
        transfer: Transfer::Table {
            path,
            column: 1,
            kind: TableColumn::Transfer,
        },
        ..d.clone()
    };
    let e = err(table(dir.join("nope.dat")));
    assert!(e.contains("nope.dat"), "{e}");
    let f = dir.join("bad.dat");
    std::fs::write(&f, "0.001 1\n0.01 0.9\n0.1 nan?\n").unwrap();
    let e = err(table(f.clone()));
    assert!(e.contains("bad.dat") && e.contains("line 3"), "{e}");
    // A table that stops short of the grid's modes.
    std::fs::write(&f, "0.001 1\n0.01 0.9\n0.1 0.5\n").unwrap();
    let e = err(table(f));
    assert!(e.contains("bad.dat") && e.contains("ends at k"), "{e}");
    std::fs::remove_dir_all(&dir).unwrap();
}
