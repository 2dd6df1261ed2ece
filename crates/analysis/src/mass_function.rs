//! The halo mass function of a catalogue against a reference: counts in
//! mass bins, the expected counts from a tabulated `dn/dlnM`, their ratio
//! with Poisson errors and Pearson's chi^2.
//!
//! The reference tables ([`REFERENCE_Z0_CSV`]) are colossus's (Diemer
//! 2018) mass functions at z = 0 for the cosmology and linear power
//! spectrum of `benzine ic cosmo` (Eisenstein & Hu 1998 with baryons,
//! `sigma_8` = 0.81), written by `scripts/mass_function_reference.py`
//! and checked against colossus by
//! `python/tests/test_mass_function_reference.py`. Models: `sheth99`
//! (Sheth & Tormen 1999), `watson13` (Watson et al. 2013, FoF b = 0.2),
//! `tinker08` (Tinker et al. 2008, 200 x the mean density).
//!
//! Friends-of-friends masses of halos of few particles are biased high
//! (Warren et al. 2006): [`warren_factor`] is their correction
//! `1 - n^-0.6`, applied by the caller. Measurements: docs/analysis.md,
//! "The mass function".

use crate::error::AnalysisError;

/// colossus's `dn/dlnM` at z = 0 for `benzine ic cosmo`'s cosmology: a
/// `#` comment line, the header `M,sheth99,watson13,tinker08`, then rows
/// of `M` (Msun/h, 1e11 to 1e16, 40 per decade) and `dn/dlnM`
/// ((Mpc/h)^-3) per model.
pub const REFERENCE_Z0_CSV: &str = include_str!("../data/mass_function_z0.csv");

/// A tabulated mass function `dn/dlnM`, interpolated as a power law
/// between the table's masses.
#[derive(Clone, Debug, PartialEq)]
pub struct ReferenceMassFunction {
    /// The model's name (the table's column).
    pub model: String,
    m: Vec<f64>,
    ln_m: Vec<f64>,
    ln_f: Vec<f64>,
}

impl ReferenceMassFunction {
    /// The column `model` of a CSV table laid out as
    /// [`REFERENCE_Z0_CSV`] (lines starting with `#` skipped, then a
    /// header whose first column is the mass). Masses must rise and every
    /// value be positive and finite. Errors name the line or the model.
    pub fn from_csv(text: &str, model: &str) -> Result<Self, AnalysisError> {
        let mut lines = text.lines().filter(|l| !l.starts_with('#'));
        let header = lines
            .next()
            .ok_or_else(|| AnalysisError::bad("mass function table", "empty", "no header line"))?;
        let col = header
            .split(',')
            .position(|c| c.trim() == model)
            .filter(|&c| c > 0)
            .ok_or_else(|| {
                AnalysisError::bad(
                    "mass function model",
                    model,
                    "not a column of the table (sheth99, watson13, tinker08)",
                )
            })?;
        let (mut ms, mut ln_m, mut ln_f) = (Vec::new(), Vec::new(), Vec::new());
        for (row, line) in lines.enumerate() {
            let cells: Vec<&str> = line.split(',').collect();
            let parse = |c: usize| cells.get(c).and_then(|s| s.trim().parse::<f64>().ok());
            let (Some(m), Some(f)) = (parse(0), parse(col)) else {
                return Err(AnalysisError::bad(
                    "mass function table row",
                    row + 1,
                    "a row needs a number in every column",
                ));
            };
            if !(m.is_finite() && m > 0.0 && f.is_finite() && f > 0.0)
                || ln_m.last().is_some_and(|&l| m.ln() <= l)
            {
                return Err(AnalysisError::bad(
                    "mass function table row",
                    row + 1,
                    "masses must rise and values be positive and finite",
                ));
            }
            ms.push(m);
            ln_m.push(m.ln());
            ln_f.push(f.ln());
        }
        if ln_m.len() < 2 {
            return Err(AnalysisError::bad(
                "mass function table",
                ln_m.len(),
                "a table needs at least two rows",
            ));
        }
        Ok(ReferenceMassFunction {
            model: model.to_string(),
            m: ms,
            ln_m,
            ln_f,
        })
    }

    /// The model `model` of [`REFERENCE_Z0_CSV`].
    pub fn z0(model: &str) -> Result<Self, AnalysisError> {
        Self::from_csv(REFERENCE_Z0_CSV, model)
    }

    /// The table's mass range `(first, last)`.
    #[must_use]
    pub fn mass_range(&self) -> (f64, f64) {
        (self.m[0], self.m[self.m.len() - 1])
    }

    /// `dn/dlnM` at `m`, a power law between the table's masses; `None`
    /// outside the table.
    #[must_use]
    pub fn dn_dlnm(&self, m: f64) -> Option<f64> {
        let (first, end) = self.mass_range();
        if !(m >= first && m <= end) {
            return None;
        }
        let x = m.ln();
        let last = self.ln_m.len() - 1;
        let i = self.ln_m.partition_point(|&l| l <= x).clamp(1, last) - 1;
        let s = (self.ln_f[i + 1] - self.ln_f[i]) / (self.ln_m[i + 1] - self.ln_m[i]);
        Some((self.ln_f[i] + s * (x - self.ln_m[i])).exp())
    }

    /// The number density of halos with mass in `[m_lo, m_hi)`,
    /// `int dn/dlnM dlnM`, exact for the power-law interpolation; `m_hi`
    /// may be infinite (the integral then ends at the table's last mass:
    /// the z = 0 models' `n(> 1e16 Msun/h)` is ~1e-12 (Mpc/h)^-3, 1e-6
    /// halos in a 100 Mpc/h box). Errors: `m_lo`
    /// outside the table or `m_hi <= m_lo`.
    pub fn number_density(&self, m_lo: f64, m_hi: f64) -> Result<f64, AnalysisError> {
        let (first, last) = self.mass_range();
        if !(m_lo >= first && m_lo <= last) {
            return Err(AnalysisError::bad(
                "mass bin lower edge",
                m_lo,
                "outside the reference table's masses",
            ));
        }
        if m_hi.is_nan() || m_hi <= m_lo || (m_hi.is_finite() && m_hi > last) {
            return Err(AnalysisError::bad(
                "mass bin upper edge",
                m_hi,
                "must exceed the lower edge and lie in the table (or be infinite)",
            ));
        }
        let (a, b) = (
            m_lo.ln(),
            if m_hi >= last {
                self.ln_m[self.ln_m.len() - 1]
            } else {
                m_hi.ln()
            },
        );
        let mut sum = 0.0;
        for i in 0..self.ln_m.len() - 1 {
            let (x0, x1) = (self.ln_m[i].max(a), self.ln_m[i + 1].min(b));
            if x1 <= x0 {
                continue;
            }
            // f = f_i exp(s (x - x_i)): int_x0^x1 f dx in closed form.
            let s = (self.ln_f[i + 1] - self.ln_f[i]) / (self.ln_m[i + 1] - self.ln_m[i]);
            let f0 = (self.ln_f[i] + s * (x0 - self.ln_m[i])).exp();
            let d = x1 - x0;
            sum += if (s * d).abs() < 1e-8 {
                f0 * d * (1.0 + 0.5 * s * d)
            } else {
                f0 * (s * d).exp_m1() / s
            };
        }
        Ok(sum)
    }
}

/// Warren et al.'s (2006) correction of a friends-of-friends mass of `n`
/// particles for the finite sampling of the halo, `1 - n^-0.6` (0.834 at
/// 20 particles, 0.94 at 100): multiply the mass by it.
#[must_use]
pub fn warren_factor(n: usize) -> f64 {
    1.0 - (n as f64).powf(-0.6)
}

/// One mass bin of a comparison.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MassBin {
    /// Lower edge (the masses' unit, Msun/h with the z = 0 tables).
    pub m_lo: f64,
    /// Upper edge (infinite for an open last bin).
    pub m_hi: f64,
    /// Halos in the bin.
    pub observed: usize,
    /// Expected halos: the reference's number density times the volume.
    pub expected: f64,
}

impl MassBin {
    /// Observed over expected.
    #[must_use]
    pub fn ratio(&self) -> f64 {
        self.observed as f64 / self.expected
    }

    /// The Poisson error of the ratio, `1 / sqrt(expected)`.
    #[must_use]
    pub fn ratio_sigma(&self) -> f64 {
        1.0 / self.expected.sqrt()
    }
}

/// A catalogue's mass function against a reference.
#[derive(Clone, Debug, PartialEq)]
pub struct MassFunctionComparison {
    /// The bins, in the order of the edges.
    pub bins: Vec<MassBin>,
    /// Halos below the first edge or above the last (not counted).
    pub outside: usize,
    /// Pearson's chi^2, `sum (observed - expected)^2 / expected`: Poisson
    /// errors only (in a periodic box the count has no sample variance
    /// from modes larger than the box, and the modes inside it add some
    /// that only several seeds measure).
    pub chi2: f64,
    /// Degrees of freedom: the number of bins (no parameter is fitted).
    pub dof: usize,
}

/// Count `masses` in the bins `[edges[i], edges[i+1])` (the last edge may
/// be infinite) of a volume `volume` (the reference's length unit cubed,
/// (Mpc/h)^3 with the z = 0 tables) and compare with `reference`.
/// Errors: a non-finite or non-positive mass (naming the halo), fewer
/// than two edges, edges not rising, a bad volume, edges outside the
/// table.
pub fn compare(
    masses: &[f64],
    volume: f64,
    edges: &[f64],
    reference: &ReferenceMassFunction,
) -> Result<MassFunctionComparison, AnalysisError> {
    if !(volume.is_finite() && volume > 0.0) {
        return Err(AnalysisError::bad(
            "volume",
            volume,
            "the volume must be positive and finite",
        ));
    }
    if edges.len() < 2
        || edges
            .windows(2)
            .any(|w| w[1].partial_cmp(&w[0]) != Some(std::cmp::Ordering::Greater))
    {
        return Err(AnalysisError::bad(
            "mass bin edges",
            format!("{edges:?}"),
            "at least two edges, rising",
        ));
    }
    if let Some((i, &m)) = masses
        .iter()
        .enumerate()
        .find(|(_, m)| !(m.is_finite() && **m > 0.0))
    {
        return Err(AnalysisError::bad(
            "halo mass",
            format!("{m} (halo {i})"),
            "halo masses must be positive and finite",
        ));
    }
    let mut bins = Vec::with_capacity(edges.len() - 1);
    for w in edges.windows(2) {
        bins.push(MassBin {
            m_lo: w[0],
            m_hi: w[1],
            observed: 0,
            expected: reference.number_density(w[0], w[1])? * volume,
        });
    }
    let mut outside = 0;
    for &m in masses {
        match bins.iter_mut().find(|b| m >= b.m_lo && m < b.m_hi) {
            Some(b) => b.observed += 1,
            None => outside += 1,
        }
    }
    let chi2 = bins
        .iter()
        .map(|b| (b.observed as f64 - b.expected).powi(2) / b.expected)
        .sum();
    Ok(MassFunctionComparison {
        dof: bins.len(),
        bins,
        outside,
        chi2,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// A table of `dn/dlnM = A M^-s` on 1e11..1e16, 10 per decade.
    fn power_law(a: f64, s: f64) -> ReferenceMassFunction {
        let mut t = String::from("# test\nM,pl\n");
        for i in 0..=50 {
            let m = 1e11 * 10f64.powf(0.1 * i as f64);
            t += &format!("{m:?},{:?}\n", a * m.powf(-s));
        }
        ReferenceMassFunction::from_csv(&t, "pl").unwrap()
    }

    #[test]
    fn a_power_law_table_integrates_exactly() {
        let r = power_law(1e9, 0.9);
        // int_{m1}^{m2} A M^-s dlnM = A (m1^-s - m2^-s) / s.
        let exact = |m1: f64, m2: f64| 1e9 * (m1.powf(-0.9) - m2.powf(-0.9)) / 0.9;
        let (first, last) = r.mass_range();
        for (m1, m2) in [(3e12, 7e13), (first, last), (5.5e13, 5.6e13)] {
            let got = r.number_density(m1, m2).unwrap();
            // Rounding of exp/ln over a few tens of panels: 1e-12.
            assert!((got / exact(m1, m2) - 1.0).abs() < 1e-12, "{m1} {m2}");
        }
        let open = r.number_density(2e14, f64::INFINITY).unwrap();
        assert!((open / exact(2e14, last) - 1.0).abs() < 1e-12);
        let m = 4.2e13;
        assert!((r.dn_dlnm(m).unwrap() / (1e9 * m.powf(-0.9)) - 1.0).abs() < 1e-12);
        assert_eq!(r.dn_dlnm(1e10), None);
    }

    #[test]
    fn the_embedded_tables_read_and_are_plausible() {
        for model in ["sheth99", "watson13", "tinker08"] {
            let r = ReferenceMassFunction::z0(model).unwrap();
            let (first, last) = r.mass_range();
            assert!(
                first == 1e11 && (last / 1e16 - 1.0).abs() < 1e-12,
                "{first} {last}"
            );
            // The abundance of clusters above 1e14 Msun/h at z = 0 for
            // sigma_8 ~ 0.8 is 2 to 3e-5 (Mpc/h)^-3: a sanity bound of a
            // factor 2 on the file (colossus itself checks it, in
            // python/tests/test_mass_function_reference.py).
            let n = r.number_density(1e14, f64::INFINITY).unwrap();
            assert!((1.2e-5..5e-5).contains(&n), "{model}: {n}");
        }
        // The models differ by tens of percent at most near 1e13.
        let st = ReferenceMassFunction::z0("sheth99").unwrap();
        let wa = ReferenceMassFunction::z0("watson13").unwrap();
        let r = st.dn_dlnm(1e13).unwrap() / wa.dn_dlnm(1e13).unwrap();
        assert!((0.8..1.25).contains(&r), "{r}");
    }

    /// Halo masses drawn from `ref_` in `[m_lo, inf)` for a volume `v`:
    /// a Poisson count, masses by inverting the cumulative on a fine grid.
    fn sample(ref_: &ReferenceMassFunction, m_lo: f64, v: f64, seed: u64) -> Vec<f64> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let total = ref_.number_density(m_lo, f64::INFINITY).unwrap() * v;
        // Poisson by counting exponential gaps.
        let (mut n, mut t) = (0usize, 0.0);
        loop {
            t -= (1.0 - rng.random::<f64>()).ln();
            if t > total {
                break;
            }
            n += 1;
        }
        let grid: Vec<f64> = (0..=2000)
            .map(|i| m_lo * (1e16f64 / m_lo).powf(i as f64 / 2000.0))
            .collect();
        let cum: Vec<f64> = grid
            .iter()
            .map(|&m| {
                ref_.number_density(m_lo, m.max(m_lo * (1.0 + 1e-15)))
                    .unwrap_or(0.0)
            })
            .collect();
        (0..n)
            .map(|_| {
                let u = rng.random::<f64>() * cum[cum.len() - 1];
                let i = cum.partition_point(|&c| c < u).clamp(1, grid.len() - 1);
                let f = (u - cum[i - 1]) / (cum[i] - cum[i - 1]);
                grid[i - 1] * (grid[i] / grid[i - 1]).powf(f)
            })
            .collect()
    }

    #[test]
    fn a_sample_of_the_reference_passes_and_a_biased_one_fails() {
        let st = ReferenceMassFunction::z0("sheth99").unwrap();
        let edges = [1e13, 2e13, 4e13, 8e13, 1.6e14, f64::INFINITY];
        let v = 1e7; // (Mpc/h)^3: a few thousand halos above 1e13.
        let mut chi2 = 0.0;
        for seed in 0..20 {
            let m = sample(&st, 1e13, v, seed);
            let c = compare(&m, v, &edges, &st).unwrap();
            assert_eq!(c.outside, 0);
            assert_eq!(c.dof, 5);
            assert_eq!(c.bins.iter().map(|b| b.observed).sum::<usize>(), m.len());
            chi2 += c.chi2;
        }
        // 20 independent samples: the summed chi^2 has 100 dof, mean 100,
        // sd 14; below 150 (3.5 sd) unless the counting is wrong.
        assert!(chi2 < 150.0 && chi2 > 50.0, "{chi2}");
        // The same sample's masses 20 percent high: chi^2 far above.
        let m: Vec<f64> = sample(&st, 1e13, v, 99).iter().map(|m| m * 1.2).collect();
        let c = compare(&m, v, &edges, &st).unwrap();
        assert!(c.chi2 > 50.0, "{}", c.chi2);
        assert!(c.bins[3].ratio() > 1.2, "{:?}", c.bins[3]);
        assert!((c.bins[0].ratio_sigma() - 1.0 / c.bins[0].expected.sqrt()).abs() < 1e-15);
    }

    #[test]
    fn warren_factor_is_one_minus_n_to_the_minus_0_6() {
        assert!((warren_factor(20) - (1.0 - 1.0 / 20f64.powf(0.6))).abs() < 1e-15);
        assert!((warren_factor(20) - 0.83428).abs() < 1e-5);
        assert!(warren_factor(1000) > 0.98);
    }

    #[test]
    fn bad_input_is_an_error_naming_it() {
        let st = ReferenceMassFunction::z0("sheth99").unwrap();
        let e = |r: Result<MassFunctionComparison, AnalysisError>| r.unwrap_err().to_string();
        let edges = [1e13, 1e14];
        assert!(e(compare(&[1e13], 0.0, &edges, &st)).contains("volume"));
        assert!(e(compare(&[1e13], 1.0, &[1e14, 1e13], &st)).contains("edges"));
        assert!(e(compare(&[1e13], 1.0, &[1e13], &st)).contains("edges"));
        assert!(e(compare(&[1e13, f64::NAN], 1.0, &edges, &st)).contains("halo 1"));
        assert!(e(compare(&[1e13], 1.0, &[1e9, 1e13], &st)).contains("lower edge"));
        assert!(e(compare(&[1e13], 1.0, &[1e13, 1e17], &st)).contains("upper edge"));
        let m = ReferenceMassFunction::z0("press74")
            .unwrap_err()
            .to_string();
        assert!(m.contains("press74"), "{m}");
        let t = ReferenceMassFunction::from_csv("M,x\n1,2\n1,3\n", "x")
            .unwrap_err()
            .to_string();
        assert!(t.contains("row 2") || t.contains("= 2"), "{t}");
    }
}
