//! What the timing examples share: their particle sets, the median of
//! repeated timings, and the RMS relative force error on sampled rows.

#![allow(dead_code)] // each example uses a part

use benzine_particles::Particles;
use benzine_particles::plummer::{plummer, uniform_cube};

/// `n` particles uniform in the periodic unit box, or (`clustered`) with a
/// third of them in a Plummer clump (scale 0.02) centred at 0.3, wrapped.
pub fn periodic_box(n: usize, clustered: bool) -> Particles {
    let mut p = uniform_cube(n, 1.0, 0.0, 1.0, 0.0, 1);
    if clustered {
        let c = plummer(n / 3, 1.0, 0.02, 0.0, 2);
        for (k, x) in c.pos.iter().enumerate() {
            p.pos[k] = [0, 1, 2].map(|a| (0.3 + x[a]).rem_euclid(1.0));
        }
    }
    p
}

/// The median of `v` (sorted in place).
pub fn median(v: &mut [f64]) -> f64 {
    v.sort_by(f64::total_cmp);
    v[v.len() / 2]
}

/// RMS over `rows` of `|acc[i] - reference| / |reference|`, `reference`
/// given per row.
pub fn rms_error(acc: &[[f64; 3]], rows: &[usize], reference: &[[f64; 3]]) -> f64 {
    let e2: f64 = rows
        .iter()
        .zip(reference)
        .map(|(&i, d)| {
            let a = acc[i];
            let num: f64 = (0..3).map(|q| (a[q] - d[q]).powi(2)).sum();
            num / (0..3).map(|q| d[q] * d[q]).sum::<f64>()
        })
        .sum();
    (e2 / rows.len() as f64).sqrt()
}
