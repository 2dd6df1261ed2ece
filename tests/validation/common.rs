//! Shared helpers of the validation suite.

use std::path::PathBuf;

/// The reference file `rel` of `../shared/reference` beside the repo
/// root, or `None` when the data is absent outside CI (the skip is
/// recorded; under CI a missing file fails the test): see
/// [`benzine_testdata`].
pub fn reference(rel: &str) -> Option<PathBuf> {
    benzine_testdata::reference(rel)
}

/// Relative acceleration errors |a - b| / |b| per particle.
pub fn relative_errors(a: &[[f64; 3]], b: &[[f64; 3]]) -> Vec<f64> {
    a.iter()
        .zip(b)
        .map(|(x, y)| {
            let d = ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
            d / (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt()
        })
        .collect()
}

/// RMS, 99th percentile and maximum of `e`.
pub fn summary(e: &[f64]) -> (f64, f64, f64) {
    let rms = (e.iter().map(|x| x * x).sum::<f64>() / e.len() as f64).sqrt();
    let mut s = e.to_vec();
    s.sort_by(f64::total_cmp);
    let p99 = s[((s.len() as f64 * 0.99) as usize).min(s.len() - 1)];
    (rms, p99, *s.last().unwrap())
}

/// GASOLINE's lambs force test: the 30,000 particles of
/// `lambs.00200_subsamp_30K` (box [-0.5, 0.5)^3, unsoftened) and the
/// reference `direct.acc` / `direct.pot` of `forces/{which}` ("np" open,
/// "periodic" with period 1), or `None` when the data is absent.
pub struct Lambs {
    /// Positions.
    pub pos: Vec<[f64; 3]>,
    /// Masses.
    pub mass: Vec<f64>,
    /// Reference accelerations.
    pub acc: Vec<[f64; 3]>,
    /// Reference potentials.
    pub pot: Vec<f64>,
}

/// Load [`Lambs`] for `which` ("np" or "periodic").
pub fn lambs(which: &str) -> Option<Lambs> {
    use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
    use benzine_io::tipsy_array::{read_scalar_array, read_vector_array};
    let snap = read_tipsy(
        reference("gasoline-tests/forces/lambs.00200_subsamp_30K")?,
        &TipsyReadOptions::default(),
    )
    .unwrap();
    let acc = read_vector_array(reference(&format!(
        "gasoline-tests/forces/{which}/direct.acc"
    ))?)
    .unwrap();
    let pot = read_scalar_array(reference(&format!(
        "gasoline-tests/forces/{which}/direct.pot"
    ))?)
    .unwrap();
    assert_eq!(acc.len(), snap.particles.len());
    assert_eq!(pot.len(), snap.particles.len());
    Some(Lambs {
        pos: snap.particles.pos,
        mass: snap.particles.mass,
        acc,
        pot,
    })
}
