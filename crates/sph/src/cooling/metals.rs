//! Metal-line cooling and heating from Cloudy tables, interpolated as
//! Grackle interpolates them and scaled with the metallicity.
//!
//! # Tables
//!
//! Two tables ship with the crate, converted with unchanged bits from
//! Grackle's HDF5 files by `scripts/convert_cloudy_metals.py` and
//! redistributed under the Enzo Public License (`crates/sph/data/LICENSE`):
//! the Cloudy models of Smith et al. (2008, in Grackle: Smith et al. 2017,
//! MNRAS 466, 2217) for solar abundances, the metals' share alone of the
//! cooling Lambda / n_H^2 and heating Gamma / n_H^2 (erg cm^3/s):
//!
//! - [`MetalTable::hm2012`]: `CloudyData_UVB=HM2012.h5`, in the Haardt &
//!   Madau (2012) background, on 29 log10 n_H (-10..4) x 26 redshifts
//!   (0..14.849) x 161 log10 T (1..9), cooling and heating;
//! - [`MetalTable::no_uvb`]: `CloudyData_noUVB.h5`, collisional ionisation
//!   equilibrium without radiation, on 29 log10 n_H x 161 log10 T,
//!   cooling only.
//!
//! # Interpolation (Grackle's `cool1d_cloudy_g`)
//!
//! The tables' values are taken as log10 (a value that is not positive,
//! or the NaNs of the heating table, as -99, Grackle's `SMALL_LOG_VALUE`).
//! log10 Lambda is interpolated linearly in log10 T, then in redshift,
//! then in log10 n_H, and the same for Gamma; outside the n_H and T grids
//! the edge interval extrapolates linearly, as in Grackle. The n_H and T
//! cells are found from the grids' even spacing. Redshift: at or below
//! the first, the first interval; at or above the second-to-last (14.849,
//! which the last repeats), the last slice alone and no heating (Grackle's
//! `end_int`, where the background turns off); else the interval holding
//! z, found by bisection. The CMB: below 100 T_CMB the cooling at T_CMB is
//! subtracted (Grackle's `cmb_temperature_floor`, on by default), so gas
//! at T_CMB neither cools nor is heated by its metals.
//!
//! # Metallicity
//!
//! The net rate per volume is `(Lambda - Gamma) n_H^2 (Z / Z_sun)`, with Z
//! the metal mass fraction and Z_sun = [`SOLAR_METALLICITY`] (Grackle's
//! `SolarMetalFractionByMass`). Grackle's cooling times agree with this
//! normalisation: the metals' share of 1 / t_cool is the same in both codes
//! to 0.4 percent over n_H 1e-4..1 and T 1e4..1e8 K, where `n_H rho /
//! m_H` (`rhoH * d` read literally) would make it 1.31 times Grackle's
//! (python/tests/test_cooling_grackle.py).

use std::sync::OnceLock;

use super::CoolingError;

/// Grackle's solar metal mass fraction (`SolarMetalFractionByMass`,
/// 0.01295), the Z_sun of the tables' solar abundances.
pub const SOLAR_METALLICITY: f64 = 0.01295;
/// The log10 of a rate that is not positive (Grackle's `SMALL_LOG_VALUE`).
const SMALL_LOG: f64 = -99.0;

/// A Cloudy metal table: log10 rates on (log10 n_H, z, log10 T).
#[derive(Clone, PartialEq)]
pub struct MetalTable {
    /// The table's name (the source file).
    pub name: &'static str,
    /// log10 n_H (cm^-3), evenly spaced.
    pub log_nh: Vec<f64>,
    /// Redshift (one 0 without a redshift axis).
    pub z: Vec<f64>,
    /// log10 T (K), evenly spaced.
    pub log_t: Vec<f64>,
    /// The file's T (K), as stored.
    pub t: Vec<f64>,
    /// The file's cooling values (erg cm^3/s), as stored: n_H slowest,
    /// T fastest.
    pub cooling: Vec<f64>,
    /// The file's heating values, if any.
    pub heating: Option<Vec<f64>>,
    log_cool: Vec<f64>,
    log_heat: Option<Vec<f64>>,
}

impl std::fmt::Debug for MetalTable {
    /// The name and the grid, not the 250 000 values.
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "MetalTable({}: {} n_H x {} z x {} T, heating {})",
            self.name,
            self.log_nh.len(),
            self.z.len(),
            self.log_t.len(),
            self.heating.is_some()
        )
    }
}

fn malformed(name: &'static str, reason: impl Into<String>) -> CoolingError {
    CoolingError::MalformedTable {
        table: name.to_string(),
        line: 0,
        reason: reason.into(),
    }
}

fn log_value(v: f64) -> f64 {
    if v > 0.0 { v.log10() } else { SMALL_LOG }
}

/// The 0-based cell `i` (`x` between `p[i]` and `p[i + 1]`, or the edge
/// cell outside) of an evenly spaced grid, as Grackle finds it.
fn even_cell(p: &[f64], x: f64) -> usize {
    let d = (p[p.len() - 1] - p[0]) / (p.len() - 1) as f64;
    // Truncation toward zero, as Fortran's int(), then clamped.
    let k = ((x - p[0]) / d).trunc();
    if k.is_nan() || k < 0.0 {
        0
    } else {
        (k as usize).min(p.len() - 2)
    }
}

fn lerp(x: f64, x0: f64, x1: f64, y0: f64, y1: f64) -> f64 {
    (x - x0) * ((y1 - y0) / (x1 - x0)) + y0
}

impl MetalTable {
    /// Parse a table in the converter's binary layout (the module doc of
    /// `scripts/convert_cloudy_metals.py`). Errors name the table.
    pub fn parse(bytes: &[u8], name: &'static str) -> Result<MetalTable, CoolingError> {
        if bytes.len() < 24 || &bytes[..8] != b"BZCLDY01" {
            return Err(malformed(
                name,
                "not a benzine Cloudy table (no BZCLDY01 header)",
            ));
        }
        let word = |k: usize| {
            u32::from_le_bytes(bytes[8 + 4 * k..12 + 4 * k].try_into().expect("4 bytes")) as usize
        };
        let (n_nh, n_z, n_t, has_heat) = (word(0), word(1), word(2), word(3));
        if n_nh < 2 || n_z < 1 || n_t < 2 || has_heat > 1 {
            return Err(malformed(
                name,
                format!("bad dimensions {n_nh} x {n_z} x {n_t} (heating flag {has_heat})"),
            ));
        }
        let cells = n_nh * n_z * n_t;
        let n = n_nh + n_z + n_t + cells * (1 + has_heat);
        if bytes.len() != 24 + 8 * n {
            return Err(malformed(
                name,
                format!(
                    "{} bytes, {} expected for its dimensions",
                    bytes.len(),
                    24 + 8 * n
                ),
            ));
        }
        let mut values = bytes[24..]
            .chunks_exact(8)
            .map(|c| f64::from_le_bytes(c.try_into().expect("8 bytes")));
        let mut take = |k: usize| values.by_ref().take(k).collect::<Vec<f64>>();
        let log_nh = take(n_nh);
        let z = take(n_z);
        let t = take(n_t);
        let cooling = take(cells);
        let heating = (has_heat == 1).then(|| take(cells));
        let increasing = |v: &[f64]| v.windows(2).all(|w| w[1] > w[0]);
        if !increasing(&log_nh) || !increasing(&t) || !z.windows(2).all(|w| w[1] >= w[0]) {
            return Err(malformed(name, "an axis does not increase"));
        }
        if !t.iter().all(|&v| v > 0.0) {
            return Err(malformed(name, "temperatures must be positive"));
        }
        let log_t = t.iter().map(|v| v.log10()).collect();
        let log_cool = cooling.iter().copied().map(log_value).collect();
        let log_heat = heating
            .as_ref()
            .map(|h| h.iter().copied().map(log_value).collect());
        Ok(MetalTable {
            name,
            log_nh,
            z,
            log_t,
            t,
            cooling,
            heating,
            log_cool,
            log_heat,
        })
    }

    /// The HM2012 table (`CloudyData_UVB=HM2012.h5`), parsed once.
    pub fn hm2012() -> Result<&'static MetalTable, CoolingError> {
        static CELL: OnceLock<Result<MetalTable, CoolingError>> = OnceLock::new();
        CELL.get_or_init(|| {
            MetalTable::parse(
                include_bytes!("../../data/cloudy_metals_hm2012.bin"),
                "cloudy_metals_hm2012.bin",
            )
        })
        .as_ref()
        .map_err(Clone::clone)
    }

    /// The table without radiation (`CloudyData_noUVB.h5`), parsed once.
    pub fn no_uvb() -> Result<&'static MetalTable, CoolingError> {
        static CELL: OnceLock<Result<MetalTable, CoolingError>> = OnceLock::new();
        CELL.get_or_init(|| {
            MetalTable::parse(
                include_bytes!("../../data/cloudy_metals_nouvb.bin"),
                "cloudy_metals_nouvb.bin",
            )
        })
        .as_ref()
        .map_err(Clone::clone)
    }

    /// The redshift cell (0-based lower index) and whether only the last
    /// slice is used (module doc).
    fn z_cell(&self, z: f64) -> (usize, bool) {
        let n = self.z.len();
        if n == 1 {
            return (0, true);
        }
        if z <= self.z[0] {
            (0, false)
        } else if n < 3 || z >= self.z[n - 2] {
            (n - 1, true)
        } else if z >= self.z[n - 3] {
            (n - 3, false)
        } else {
            let (mut lo, mut hi) = (0, n - 3);
            while hi - lo > 1 {
                let mid = (lo + hi) / 2;
                if z >= self.z[mid] {
                    lo = mid;
                } else {
                    hi = mid;
                }
            }
            (lo, false)
        }
    }

    /// log10 of one table's rate at (log10 n_H, z cell, log10 T).
    fn interpolate(&self, data: &[f64], lnh: f64, z: f64, zc: (usize, bool), lt: f64) -> f64 {
        let (n_z, n_t) = (self.z.len(), self.log_t.len());
        let i = even_cell(&self.log_nh, lnh);
        let k = even_cell(&self.log_t, lt);
        let at_t = |a: usize, b: usize| {
            let o = (a * n_z + b) * n_t + k;
            lerp(lt, self.log_t[k], self.log_t[k + 1], data[o], data[o + 1])
        };
        let at_z = |a: usize| {
            let (j, last) = zc;
            if last {
                at_t(a, j)
            } else {
                lerp(z, self.z[j], self.z[j + 1], at_t(a, j), at_t(a, j + 1))
            }
        };
        lerp(
            lnh,
            self.log_nh[i],
            self.log_nh[i + 1],
            at_z(i),
            at_z(i + 1),
        )
    }

    /// The metals' (cooling, heating) per n_H^2 (erg cm^3/s) at solar
    /// metallicity, for gas at `n_h` (cm^-3) and `t` (K) at redshift `z`
    /// with the CMB at `t_cmb` (K): the cooling with the CMB's subtracted
    /// below 100 T_CMB, the heating 0 without a heating table or past the
    /// table's last redshift (module doc).
    #[must_use]
    pub fn rates(&self, n_h: f64, t: f64, z: f64, t_cmb: f64) -> (f64, f64) {
        let (lnh, lt) = (n_h.log10(), t.log10());
        let zc = self.z_cell(z);
        let mut cool = 10f64.powf(self.interpolate(&self.log_cool, lnh, z, zc, lt));
        if t_cmb > 0.0 && lt - t_cmb.log10() < 2.0 {
            cool -= 10f64.powf(self.interpolate(&self.log_cool, lnh, z, zc, t_cmb.log10()));
        }
        let heat = match (&self.log_heat, zc.1 && self.z.len() > 1) {
            (Some(h), false) => 10f64.powf(self.interpolate(h, lnh, z, zc, lt)),
            _ => 0.0,
        };
        (cool, heat)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn embedded_tables_parse() {
        let hm = MetalTable::hm2012().unwrap();
        assert_eq!((hm.log_nh.len(), hm.z.len(), hm.log_t.len()), (29, 26, 161));
        assert!(hm.heating.is_some());
        let no = MetalTable::no_uvb().unwrap();
        assert_eq!((no.log_nh.len(), no.z.len(), no.log_t.len()), (29, 1, 161));
        assert!(no.heating.is_none());
    }

    /// At a grid point the interpolation returns the table's value (to the
    /// round-off of log10 and back: measured below 1e-14), and between
    /// two T points it is log-linear.
    #[test]
    fn interpolation_hits_the_grid() {
        let hm = MetalTable::hm2012().unwrap();
        let (i, j, k) = (20, 5, 80);
        let idx = (i * 26 + j) * 161 + k;
        let n_h = 10f64.powf(hm.log_nh[i]);
        // T well above 100 T_CMB: no CMB term.
        let (c, h) = hm.rates(n_h, hm.t[k], hm.z[j], 1.0);
        assert!(
            (c / hm.cooling[idx] - 1.0).abs() < 1e-12,
            "{c} {}",
            hm.cooling[idx]
        );
        let want_h = hm.heating.as_ref().unwrap()[idx];
        assert!((h / want_h - 1.0).abs() < 1e-12, "{h} {want_h}");
        let t_mid = (hm.t[k] * hm.t[k + 1]).sqrt();
        let (c_mid, _) = hm.rates(n_h, t_mid, hm.z[j], 1.0);
        let want = (hm.cooling[idx] * hm.cooling[idx + 1]).sqrt();
        assert!((c_mid / want - 1.0).abs() < 1e-12);
        // Past the table's redshifts: the last slice, without heating.
        let (_, h_late) = hm.rates(n_h, hm.t[k], 20.0, 1.0);
        assert_eq!(h_late, 0.0);
        // Gas at the CMB's temperature: no net metal cooling.
        let (c_cmb, _) = hm.rates(n_h, 30.0, 10.0, 30.0);
        assert!(c_cmb.abs() < 1e-12 * hm.cooling[idx], "{c_cmb}");
    }

    #[test]
    fn malformed_tables_are_errors_naming_the_table() {
        let good = include_bytes!("../../data/cloudy_metals_nouvb.bin");
        for (bytes, want) in [
            (&b"BZCLDY00xxxxxxxxxxxxxxxx"[..], "header"),
            (&good[..good.len() - 8], "bytes"),
        ] {
            let e = MetalTable::parse(bytes, "test.bin")
                .unwrap_err()
                .to_string();
            assert!(e.contains("test.bin") && e.contains(want), "{e}");
        }
    }

    /// The embedded tables hold the HDF5 files' numbers bit for bit: the
    /// datasets and axes are contiguous float64 without filters (HM2012's
    /// data and redshifts little-endian, its other axes and all of
    /// noUVB's big-endian; checked with h5py when the converter was
    /// written), so each one's bytes appear in its file.
    #[test]
    fn embedded_tables_are_the_hdf5_tables() {
        let hm = MetalTable::hm2012().unwrap();
        let no = MetalTable::no_uvb().unwrap();
        let le = |v: &[f64]| v.iter().flat_map(|x| x.to_le_bytes()).collect::<Vec<u8>>();
        let be = |v: &[f64]| v.iter().flat_map(|x| x.to_be_bytes()).collect::<Vec<u8>>();
        let cases = [
            (
                "grackle/CloudyData_UVB=HM2012.h5",
                "cooling",
                le(&hm.cooling),
            ),
            (
                "grackle/CloudyData_UVB=HM2012.h5",
                "heating",
                le(hm.heating.as_ref().unwrap()),
            ),
            (
                "grackle/CloudyData_UVB=HM2012.h5",
                "log n_H",
                be(&hm.log_nh),
            ),
            ("grackle/CloudyData_UVB=HM2012.h5", "z", le(&hm.z)),
            ("grackle/CloudyData_UVB=HM2012.h5", "T", be(&hm.t)),
            ("grackle/CloudyData_noUVB.h5", "cooling", be(&no.cooling)),
            ("grackle/CloudyData_noUVB.h5", "T", be(&no.t)),
        ];
        for (file, what, needle) in cases {
            let Some(path) = benzine_testdata::reference(file) else {
                continue;
            };
            let bytes = std::fs::read(&path).unwrap();
            let found = bytes.windows(needle.len()).any(|w| w == needle.as_slice());
            assert!(found, "{}: {what} not found bit for bit", path.display());
        }
    }
}
