//! GASOLINE's SPH density test: the 30,000 lambs particles, `nSmooth` 32,
//! periodic with period 1, against the reference `bench.den` of the
//! N-Body Shop's `smooth` program (`../shared/reference/gasoline-tests/
//! density`).

use crate::common::reference;
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::read_scalar_array;
use benzine_sph::{Kernel, SphOptions, sph_density};

/// `bench.den` holds the symmetric GASOLINE density divided by this
/// constant, a unit choice of the reference program (measured, see
/// `../shared/reference/README.md`).
const BENCH_DEN_FACTOR: f64 = 99.5328;

#[test]
fn symmetric_density_matches_gasoline_bench_den() {
    let Some(snap) = reference("gasoline-tests/forces/lambs.00200_subsamp_30K") else {
        return;
    };
    let Some(den) = reference("gasoline-tests/density/bench.den") else {
        return;
    };
    let p = read_tipsy(snap, &TipsyReadOptions::default())
        .unwrap()
        .particles;
    let want = read_scalar_array(den).unwrap();
    assert_eq!(want.len(), p.len());
    let opts = SphOptions {
        n_smooth: 32,
        kernel: Kernel::CubicSpline,
        ..SphOptions::default()
    };
    let (rho, h) = sph_density(&p.pos, &p.mass, Some([1.0; 3]), &opts).unwrap();
    let mut worst: f64 = 0.0;
    let mut sum = 0.0;
    for (i, (&r, &w)) in rho.iter().zip(&want).enumerate() {
        let e = (r / BENCH_DEN_FACTOR - w).abs() / w;
        assert!(h[i] > 0.0);
        sum += e;
        worst = worst.max(e);
    }
    eprintln!(
        "bench.den: max relative difference {worst:.3e}, mean {:.3e}",
        sum / rho.len() as f64
    );
    // Measured: max 6.6e-7, mean 1.0e-7. The bound is 1e-5 for
    // every particle. The reference file
    // holds 7 significant digits and the constant 6 (the README measures
    // 1.3e-7 with its own sum); a one-sided gather would miss by about 5
    // percent, so this cannot pass by accident.
    assert!(worst < 1e-5, "max relative difference {worst:e}");
}
