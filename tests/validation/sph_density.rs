//! GASOLINE's SPH density test: the 30,000 lambs particles, `nSmooth` 32,
//! periodic with period 1, against the reference `bench.den` of the
//! N-Body Shop's `smooth` program (`../shared/reference/gasoline-tests/
//! density`).

use crate::common::reference;
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::read_scalar_array;
use benzine_sph::{DensityForm, Kernel, SphOptions, sph_density};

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

/// The Evrard reference `evrardcollapse_cheat.000030` (the Flatiron
/// workshop's, for ChaNGa or GASOLINE) stores densities that are neither
/// GASOLINE's symmetric M4 sum of its own positions (0.018 dex low in the
/// median, 0.13 dex at worst) nor the plain Wendland C4 one (0.020 dex
/// high), but ChaNGa's gather density: the Wendland C4 kernel of each
/// particle's own `h` (half the distance to its 32nd neighbour, itself
/// counted) with Dehnen & Aly's self-term correction for 32 neighbours.
/// That identifies the build that made the file (docs/sph.md, "The Evrard
/// profile").
#[test]
fn evrard_reference_densities_are_changa_gather_wendland_c4() {
    let Some(path) = reference("flatiron-tests/evrardcollapse/evrardcollapse_cheat.000030") else {
        return;
    };
    let (_, p) = crate::evrard::read_evrard(&path);
    let want = &p.gas.as_ref().unwrap().rho;
    let gather = |kernel| {
        let opts = SphOptions {
            n_smooth: 32,
            kernel,
            density_form: DensityForm::Gather,
            ..SphOptions::default()
        };
        sph_density(&p.pos, &p.mass, None, &opts).unwrap().0
    };
    let worst = |rho: &[f64]| {
        rho.iter()
            .zip(want)
            .map(|(r, w)| (r - w).abs() / w)
            .fold(0.0f64, f64::max)
    };
    let c4 = worst(&gather(Kernel::WendlandC4));
    let c2 = worst(&gather(Kernel::WendlandC2));
    let m4 = worst(&gather(Kernel::CubicSpline));
    let sym = worst(
        &sph_density(
            &p.pos,
            &p.mass,
            None,
            &SphOptions {
                n_smooth: 32,
                ..SphOptions::default()
            },
        )
        .unwrap()
        .0,
    );
    eprintln!(
        "evrard reference densities: max relative difference, gather C4 {c4:.2e}, C2 {c2:.2e}, \
         M4 {m4:.2e}; symmetric M4 {sym:.2e}"
    );
    // The file stores float32 densities of float32 positions: measured
    // 8.1e-7 for the C4 gather sum (float32 rounding), bound 1e-5 (the
    // issue's bound for GASOLINE's density file); every other rule misses
    // somewhere by 16 percent (C2) to 26 percent (symmetric M4), measured.
    assert!(c4 < 1e-5, "gather C4 {c4:e}");
    for (name, e) in [("C2", c2), ("M4", m4), ("symmetric M4", sym)] {
        assert!(e > 0.05, "{name} {e}");
    }
}
