//! Fft3 against the direct sum, and its independence of the thread count.
//! An integration test, not a unit test in src/: a unit-test harness
//! would compile the crate, with rustfft's f64 algorithms, a second time
//! (docs/ci.md, stop 26).

use benzine_fft::Fft3;
use num_complex::Complex;
use rand::{Rng, SeedableRng};

/// The direct O(n^6) sum `sum_x f(x) exp(-2 pi i m.x / n)`.
fn direct(f: &[f64], n: usize, mi: [usize; 3]) -> Complex<f64> {
    let mut s = Complex::new(0.0, 0.0);
    for i in 0..n {
        for j in 0..n {
            for k in 0..n {
                let ph = -2.0 * std::f64::consts::PI * ((mi[0] * i + mi[1] * j + mi[2] * k) as f64)
                    / n as f64;
                s += f[(i * n + j) * n + k] * Complex::new(ph.cos(), ph.sin());
            }
        }
    }
    s
}

#[test]
fn forward_matches_the_direct_sum_and_inverse_undoes_it() {
    for n in [1usize, 2, 5, 6, 8] {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(n as u64);
        let f: Vec<f64> = (0..n * n * n)
            .map(|_| rng.random_range(-1.0..1.0))
            .collect();
        let t = Fft3::new(n);
        assert_eq!(t.n(), n);
        let modes = t.forward(&f);
        let m = n / 2 + 1;
        for i in 0..n {
            for j in 0..n {
                for k in 0..m {
                    let d = direct(&f, n, [i, j, k]);
                    let got = modes[(i * n + j) * m + k];
                    // Rounding of sums of up to n^3 = 512 terms of
                    // size 1.
                    assert!(
                        (got - d).norm() < 1e-11,
                        "n {n} mode {i} {j} {k}: {got} vs {d}"
                    );
                }
            }
        }
        let back = t.inverse(&modes);
        for (a, b) in back.iter().zip(&f) {
            assert!((a - b).abs() < 1e-13, "{a} vs {b}");
        }
    }
}

#[test]
fn the_thread_count_does_not_change_a_bit() {
    let n = 16;
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let f: Vec<f64> = (0..n * n * n)
        .map(|_| rng.random_range(-1.0..1.0))
        .collect();
    let run = |threads: usize| {
        benzine_mdl::on_threads(threads, || {
            let t = Fft3::new(n);
            let modes = t.forward(&f);
            (modes.clone(), t.inverse(&modes))
        })
    };
    let (m1, r1) = run(1);
    for threads in [2, 3] {
        let (m, r) = run(threads);
        assert!(
            m1.iter()
                .zip(&m)
                .all(|(a, b)| a.re.to_bits() == b.re.to_bits() && a.im.to_bits() == b.im.to_bits())
        );
        assert!(r1.iter().zip(&r).all(|(a, b)| a.to_bits() == b.to_bits()));
    }
}
