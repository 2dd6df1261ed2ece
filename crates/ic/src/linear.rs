//! The linear matter power spectrum: Eisenstein & Hu (1998) transfer
//! function with baryon acoustic oscillations, or a CAMB/CLASS table;
//! a primordial index `n_s`; normalised to `sigma_8`.
//!
//! # Eisenstein & Hu (1998, ApJ 496, 605)
//!
//! The full fit with baryons ([`EisensteinHu`]), equation numbers of the
//! paper: `z_eq`, `k_eq` (2, 3), the drag epoch `z_d` (4), the baryon to
//! photon momentum ratio `R` (5), the sound horizon `s` (6), the Silk scale
//! (7); `T = f_b T_b + f_c T_c` (16) with the CDM part (17–20, 11, 12) and
//! the baryon part (21–24, 14, 15). `k` enters in Mpc^-1 (the paper's
//! unit); the public functions take `k` in h/Mpc. The CMB temperature is
//! a parameter (EH98 used 2.728 K; the default here is FIRAS's 2.7255 K, as
//! colossus's cosmologies use).
//!
//! # Normalisation
//!
//! `P(k, z) = A k^n_s T(k)^2 D(z)^2` with `A` set so that
//! `sigma_8^2 = 1/(2 pi^2) int k^2 P(k, 0) W(k R)^2 dk` at `R = 8 Mpc/h`,
//! `W(x) = 3 (sin x - x cos x) / x^3` (the top-hat window), by composite
//! Gauss–Legendre quadrature in `ln k` from 1e-5 to 1e3 h/Mpc (the
//! integrand is below 1e-12 of its peak at both ends).
//!
//! # Tables
//!
//! A table ([`TransferTable::read`]) is whitespace-separated columns, `#`
//! or `%` comment lines (CAMB's and CLASS's headers) skipped, the first
//! column `k` in h/Mpc (increasing) and one chosen column holding the
//! transfer function `T(k)` (any constant factor), CAMB's `T(k) / k^2`, or
//! the power spectrum `P(k)` (any constant factor; `n_s` is then ignored,
//! since the table has it). It is interpolated linearly in `ln k`, `ln T`
//! and extrapolated below its first `k` with `T` constant (the
//! super-horizon limit; for a `P` table, `P ∝ k^n_s`); above its last `k`
//! nothing is assumed: the quadrature for `sigma_8` stops there, and a box
//! whose modes reach beyond it is an error.

use crate::error::IcError;
use crate::growth::Background;
use crate::quad::{gauss_legendre, integrate};
use std::path::{Path, PathBuf};

/// Radius of the `sigma_8` top hat, Mpc/h.
pub const SIGMA8_RADIUS: f64 = 8.0;

/// The EH98 fit's constants for one cosmology.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct EisensteinHu {
    h: f64,
    f_b: f64,
    f_c: f64,
    k_eq: f64,
    s: f64,
    k_silk: f64,
    alpha_c: f64,
    beta_c: f64,
    alpha_b: f64,
    beta_b: f64,
    beta_node: f64,
}

impl EisensteinHu {
    /// The fit for total matter `omega_m`, baryons `omega_b` (both today),
    /// `h` = H0 / (100 km/s/Mpc) and the CMB temperature `t_cmb` in K.
    pub fn new(omega_m: f64, omega_b: f64, h: f64, t_cmb: f64) -> Result<EisensteinHu, IcError> {
        if !(omega_m.is_finite() && omega_m > 0.0) {
            return Err(IcError::param("omega_m", omega_m, "must be positive"));
        }
        if !(omega_b.is_finite() && omega_b > 0.0 && omega_b < omega_m) {
            return Err(IcError::param(
                "omega_b",
                omega_b,
                format!(
                    "must be positive and below omega_m = {omega_m} (the EH98 fit needs baryons and dark matter)"
                ),
            ));
        }
        if !(h.is_finite() && h > 0.0) {
            return Err(IcError::param("h", h, "must be positive"));
        }
        if !(t_cmb.is_finite() && t_cmb > 0.0) {
            return Err(IcError::param("t_cmb", t_cmb, "must be positive"));
        }
        let om_h2 = omega_m * h * h;
        let ob_h2 = omega_b * h * h;
        let f_b = omega_b / omega_m;
        let f_c = 1.0 - f_b;
        let theta = t_cmb / 2.7;
        let th2 = theta * theta;
        // Eqs. 2, 3 (k_eq in Mpc^-1).
        let z_eq = 2.50e4 * om_h2 / (th2 * th2);
        let k_eq = 7.46e-2 * om_h2 / th2;
        // Eq. 4.
        let b1 = 0.313 * om_h2.powf(-0.419) * (1.0 + 0.607 * om_h2.powf(0.674));
        let b2 = 0.238 * om_h2.powf(0.223);
        let z_d = 1291.0 * om_h2.powf(0.251) / (1.0 + 0.659 * om_h2.powf(0.828))
            * (1.0 + b1 * ob_h2.powf(b2));
        // Eq. 5.
        let r = |z: f64| 31.5 * ob_h2 / (th2 * th2) * (1e3 / z);
        let (r_d, r_eq) = (r(z_d), r(z_eq));
        // Eq. 6: sound horizon at the drag epoch, Mpc.
        let s = 2.0 / (3.0 * k_eq)
            * (6.0 / r_eq).sqrt()
            * (((1.0 + r_d).sqrt() + (r_d + r_eq).sqrt()) / (1.0 + r_eq.sqrt())).ln();
        // Eq. 7.
        let k_silk = 1.6 * ob_h2.powf(0.52) * om_h2.powf(0.73) * (1.0 + (10.4 * om_h2).powf(-0.95));
        // Eq. 11.
        let a1 = (46.9 * om_h2).powf(0.670) * (1.0 + (32.1 * om_h2).powf(-0.532));
        let a2 = (12.0 * om_h2).powf(0.424) * (1.0 + (45.0 * om_h2).powf(-0.582));
        let alpha_c = a1.powf(-f_b) * a2.powf(-f_b.powi(3));
        // Eq. 12.
        let bb1 = 0.944 / (1.0 + (458.0 * om_h2).powf(-0.708));
        let bb2 = (0.395 * om_h2).powf(-0.0266);
        let beta_c = 1.0 / (1.0 + bb1 * (f_c.powf(bb2) - 1.0));
        // Eqs. 14, 15.
        let y = (1.0 + z_eq) / (1.0 + z_d);
        let sy = (1.0 + y).sqrt();
        let g = y * (-6.0 * sy + (2.0 + 3.0 * y) * ((sy + 1.0) / (sy - 1.0)).ln());
        let alpha_b = 2.07 * k_eq * s * (1.0 + r_d).powf(-0.75) * g;
        // Eq. 24.
        let beta_b = 0.5 + f_b + (3.0 - 2.0 * f_b) * ((17.2 * om_h2).powi(2) + 1.0).sqrt();
        // Eq. 23.
        let beta_node = 8.41 * om_h2.powf(0.435);
        Ok(EisensteinHu {
            h,
            f_b,
            f_c,
            k_eq,
            s,
            k_silk,
            alpha_c,
            beta_c,
            alpha_b,
            beta_b,
            beta_node,
        })
    }

    /// The sound horizon at the drag epoch (eq. 6), Mpc.
    pub fn sound_horizon_mpc(&self) -> f64 {
        self.s
    }

    /// Eq. 19 with eq. 20: the pressureless transfer shape.
    fn t0(&self, q: f64, alpha: f64, beta: f64) -> f64 {
        let l = (std::f64::consts::E + 1.8 * beta * q).ln();
        let c = 14.2 / alpha + 386.0 / (1.0 + 69.9 * q.powf(1.08));
        l / (l + c * q * q)
    }

    /// The transfer function at `k` in h/Mpc (T -> 1 as k -> 0).
    pub fn transfer(&self, k_h: f64) -> f64 {
        if k_h <= 0.0 {
            return 1.0;
        }
        let k = k_h * self.h;
        // Eq. 10.
        let q = k / (13.41 * self.k_eq);
        let ks = k * self.s;
        // Eqs. 17, 18.
        let f = 1.0 / (1.0 + (ks / 5.4).powi(4));
        let t_c =
            f * self.t0(q, 1.0, self.beta_c) + (1.0 - f) * self.t0(q, self.alpha_c, self.beta_c);
        // Eq. 22.
        let s_tilde = self.s / (1.0 + (self.beta_node / ks).powi(3)).cbrt();
        let x = k * s_tilde;
        let j0 = if x.abs() < 1e-4 {
            1.0 - x * x / 6.0
        } else {
            x.sin() / x
        };
        // Eq. 21.
        let t_b = (self.t0(q, 1.0, 1.0) / (1.0 + (ks / 5.2).powi(2))
            + self.alpha_b / (1.0 + (self.beta_b / ks).powi(3))
                * (-(k / self.k_silk).powf(1.4)).exp())
            * j0;
        // Eq. 16.
        self.f_b * t_b + self.f_c * t_c
    }
}

/// What a table's chosen column holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum TableColumn {
    /// The transfer function T(k), up to a constant factor.
    Transfer,
    /// CAMB's `T(k) / k^2` (its `_transfer` output), up to a constant.
    TransferOverK2,
    /// The linear power spectrum P(k), up to a constant factor.
    Power,
}

/// A transfer function (or power spectrum) read from a file.
#[derive(Clone, Debug, PartialEq)]
pub struct TransferTable {
    /// The file it came from.
    pub path: PathBuf,
    /// `ln k`, k in h/Mpc, increasing.
    ln_k: Vec<f64>,
    /// `ln T` (or `ln P` for a power table), at `ln_k`.
    ln_v: Vec<f64>,
    /// What the values are.
    pub column_kind: TableColumn,
}

impl TransferTable {
    /// Read column `column` (0-based; 0 is `k`) of `path` as `kind`.
    pub fn read(path: &Path, column: usize, kind: TableColumn) -> Result<TransferTable, IcError> {
        let err = |line: Option<usize>, message: String| IcError::Table {
            path: path.to_path_buf(),
            line,
            message,
        };
        if column == 0 {
            return Err(err(
                None,
                "the value column cannot be column 0, which is k".into(),
            ));
        }
        let text =
            std::fs::read_to_string(path).map_err(|e| err(None, format!("cannot read: {e}")))?;
        let (mut ln_k, mut ln_v) = (Vec::new(), Vec::new());
        for (i, line) in text.lines().enumerate() {
            let l = line.trim();
            if l.is_empty() || l.starts_with('#') || l.starts_with('%') {
                continue;
            }
            let fields: Vec<&str> = l.split_whitespace().collect();
            if fields.len() <= column {
                return Err(err(
                    Some(i + 1),
                    format!(
                        "{} columns, but the value is read from column {column} (0-based)",
                        fields.len()
                    ),
                ));
            }
            let num = |s: &str, what: &str| -> Result<f64, IcError> {
                s.parse::<f64>()
                    .map_err(|_| err(Some(i + 1), format!("{what} {s:?} is not a number")))
            };
            let k = num(fields[0], "k")?;
            let mut v = num(fields[column], "value")?;
            if !(k.is_finite() && k > 0.0) {
                return Err(err(
                    Some(i + 1),
                    format!("k = {k} must be positive (h/Mpc)"),
                ));
            }
            if kind == TableColumn::TransferOverK2 {
                v *= k * k;
            }
            if !(v.is_finite() && v > 0.0) {
                return Err(err(Some(i + 1), format!("value {v} must be positive")));
            }
            if let Some(&last) = ln_k.last()
                && k.ln() <= last
            {
                return Err(err(Some(i + 1), format!("k = {k} does not increase")));
            }
            ln_k.push(k.ln());
            ln_v.push(v.ln());
        }
        if ln_k.len() < 2 {
            return Err(err(
                None,
                format!("{} data rows; at least 2 are needed", ln_k.len()),
            ));
        }
        Ok(TransferTable {
            path: path.to_path_buf(),
            ln_k,
            ln_v,
            column_kind: kind,
        })
    }

    /// The largest `k` of the table, h/Mpc.
    pub fn k_max(&self) -> f64 {
        self.ln_k.last().copied().unwrap_or(0.0).exp()
    }

    /// The smallest `k` of the table, h/Mpc.
    pub fn k_min(&self) -> f64 {
        self.ln_k[0].exp()
    }

    /// `ln` of the tabulated value at `ln k`, interpolated; `None` above
    /// the table's range; constant below it.
    fn ln_value(&self, lk: f64) -> Option<f64> {
        let n = self.ln_k.len();
        if lk > self.ln_k[n - 1] {
            return None;
        }
        if lk <= self.ln_k[0] {
            return Some(self.ln_v[0]);
        }
        let j = self.ln_k.partition_point(|&x| x < lk).clamp(1, n - 1);
        let t = (lk - self.ln_k[j - 1]) / (self.ln_k[j] - self.ln_k[j - 1]);
        Some(self.ln_v[j - 1] + t * (self.ln_v[j] - self.ln_v[j - 1]))
    }
}

/// Where the transfer function comes from.
#[derive(Clone, Debug, PartialEq)]
pub enum TransferSource {
    /// The Eisenstein & Hu (1998) fit with baryons.
    EisensteinHu(EisensteinHu),
    /// A table read from a file.
    Table(TransferTable),
}

/// A normalised linear matter power spectrum `P(k, z)`, k in h/Mpc and P
/// in (Mpc/h)^3.
#[derive(Clone, Debug, PartialEq)]
pub struct LinearPower {
    source: TransferSource,
    n_s: f64,
    amplitude: f64,
    background: Background,
}

impl LinearPower {
    /// The spectrum of `source` with index `n_s`, normalised to `sigma8`
    /// today, growing in `background`.
    pub fn new(
        source: TransferSource,
        n_s: f64,
        sigma8: f64,
        background: Background,
    ) -> Result<LinearPower, IcError> {
        if !(sigma8.is_finite() && sigma8 > 0.0) {
            return Err(IcError::param("sigma8", sigma8, "must be positive"));
        }
        if !(n_s.is_finite() && n_s.abs() < 10.0) {
            return Err(IcError::param(
                "n_s",
                n_s,
                "must be a finite number of modest size",
            ));
        }
        let mut p = LinearPower {
            source,
            n_s,
            amplitude: 1.0,
            background,
        };
        let s = p.sigma_r(SIGMA8_RADIUS, 0.0);
        p.amplitude = (sigma8 / s).powi(2);
        Ok(p)
    }

    /// The transfer source.
    pub fn source(&self) -> &TransferSource {
        &self.source
    }

    /// The largest `k` (h/Mpc) at which the spectrum is known (infinite
    /// for EH98).
    pub fn k_max(&self) -> f64 {
        match &self.source {
            TransferSource::EisensteinHu(_) => f64::INFINITY,
            TransferSource::Table(t) => t.k_max(),
        }
    }

    /// `P(k)` today before normalisation (`A = 1`); `None` beyond a
    /// table's range.
    fn shape(&self, k: f64) -> Option<f64> {
        if k <= 0.0 {
            return Some(0.0);
        }
        match &self.source {
            TransferSource::EisensteinHu(eh) => {
                let t = eh.transfer(k);
                Some(k.powf(self.n_s) * t * t)
            }
            TransferSource::Table(tab) => {
                let lk = k.ln();
                let lv = tab.ln_value(lk)?;
                Some(match tab.column_kind {
                    TableColumn::Power if lk < tab.ln_k[0] => {
                        lv.exp() * (k / tab.k_min()).powf(self.n_s)
                    }
                    TableColumn::Power => lv.exp(),
                    _ => k.powf(self.n_s) * (2.0 * lv).exp(),
                })
            }
        }
    }

    /// The linear power `P(k, z)`, (Mpc/h)^3, at `k` in h/Mpc; 0 beyond a
    /// table's last `k` (check [`LinearPower::k_max`] first).
    pub fn power(&self, k: f64, z: f64) -> f64 {
        // D(1) = 1 exactly; skipping its quadrature makes P(k, 0) cheap.
        let d = if z == 0.0 {
            1.0
        } else {
            self.background.growth(1.0 / (1.0 + z))
        };
        self.amplitude * self.shape(k).unwrap_or(0.0) * d * d
    }

    /// The rms linear density contrast in a top hat of radius `r` Mpc/h at
    /// redshift `z`.
    pub fn sigma_r(&self, r: f64, z: f64) -> f64 {
        let rule = gauss_legendre(16);
        let lo = 1e-5f64.ln();
        let hi = 1e3f64.min(self.k_max()).ln();
        let d = self.background.growth(1.0 / (1.0 + z));
        let s2 = integrate(
            |lk| {
                let k = lk.exp();
                let x = k * r;
                let w = if x < 1e-3 {
                    1.0 - x * x / 10.0
                } else {
                    3.0 * (x.sin() - x * x.cos()) / (x * x * x)
                };
                k * k * k * self.shape(k).unwrap_or(0.0) * w * w
            },
            lo,
            hi,
            400,
            &rule,
        );
        (self.amplitude * s2 / (2.0 * std::f64::consts::PI.powi(2))).sqrt() * d
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn eh98_limits_and_sound_horizon() {
        let eh = EisensteinHu::new(0.31, 0.049, 0.68, 2.7255).unwrap();
        // T -> 1 on large scales (eq. 16 with q -> 0: T0 -> 1, T_b -> 1).
        assert!((eh.transfer(1e-6) - 1.0).abs() < 1e-4);
        // The paper's own approximation of the sound horizon (eq. 26),
        // s ≈ 44.5 ln(9.83 / om_h2) / sqrt(1 + 10 ob_h2^(3/4)) Mpc, good to
        // 2 percent according to EH98.
        let (om_h2, ob_h2) = (0.31 * 0.68f64.powi(2), 0.049 * 0.68f64.powi(2));
        let approx = 44.5 * (9.83 / om_h2).ln() / (1.0 + 10.0 * ob_h2.powf(0.75)).sqrt();
        let s = eh.sound_horizon_mpc();
        assert!(
            (s / approx - 1.0).abs() < 0.02,
            "s = {s}, eq. 26 gives {approx}"
        );
    }

    #[test]
    fn sigma8_is_what_was_asked() {
        let bg = Background::new(0.31, 0.69).unwrap();
        let eh = EisensteinHu::new(0.31, 0.049, 0.68, 2.7255).unwrap();
        let p = LinearPower::new(TransferSource::EisensteinHu(eh), 0.965, 0.81, bg).unwrap();
        assert!((p.sigma_r(8.0, 0.0) - 0.81).abs() < 1e-12);
        // sigma grows with D.
        let d = bg.growth(0.5);
        assert!((p.sigma_r(8.0, 1.0) / 0.81 - d).abs() < 1e-12);
    }

    #[test]
    fn bad_tables_name_the_file_and_line() {
        let dir = std::env::temp_dir().join(format!("benzine-ic-table-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("t.dat");
        std::fs::write(&f, "# k T\n0.01 1.0\n0.1 abc\n").unwrap();
        let e = TransferTable::read(&f, 1, TableColumn::Transfer)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("t.dat") && e.contains("line 3") && e.contains("abc"),
            "{e}"
        );
        std::fs::write(&f, "0.1 1.0\n0.01 0.5\n").unwrap();
        let e = TransferTable::read(&f, 1, TableColumn::Transfer)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 2") && e.contains("increase"), "{e}");
        std::fs::write(&f, "0.1\n").unwrap();
        let e = TransferTable::read(&f, 1, TableColumn::Transfer)
            .unwrap_err()
            .to_string();
        assert!(e.contains("line 1") && e.contains("column"), "{e}");
        let missing = dir.join("missing.dat");
        let e = TransferTable::read(&missing, 1, TableColumn::Transfer)
            .unwrap_err()
            .to_string();
        assert!(
            e.contains("missing.dat") && e.contains("cannot read"),
            "{e}"
        );
        std::fs::remove_dir_all(&dir).unwrap();
    }

    #[test]
    fn a_table_of_eh98_gives_eh98() {
        // EH98 sampled at 400 log-spaced k and read back: interpolation
        // error of linear ln T in ln k with spacing 0.046 is ~ h^2/8 times
        // the curvature, below 1e-3 here (BAO wiggles included).
        let bg = Background::new(0.31, 0.69).unwrap();
        let eh = EisensteinHu::new(0.31, 0.049, 0.68, 2.7255).unwrap();
        let dir = std::env::temp_dir().join(format!("benzine-ic-eh-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let f = dir.join("eh.dat");
        let mut s = String::from("# k [h/Mpc]  T\n");
        for i in 0..=400 {
            let k = 1e-5 * 10f64.powf(8.0 * i as f64 / 400.0);
            s.push_str(&format!("{k:.12e} {:.12e}\n", eh.transfer(k)));
        }
        std::fs::write(&f, s).unwrap();
        let tab = TransferTable::read(&f, 1, TableColumn::Transfer).unwrap();
        let a = LinearPower::new(TransferSource::EisensteinHu(eh), 0.965, 0.81, bg).unwrap();
        let b = LinearPower::new(TransferSource::Table(tab), 0.965, 0.81, bg).unwrap();
        for k in [0.01, 0.05, 0.1, 0.2, 0.5, 1.0] {
            let r = b.power(k, 0.0) / a.power(k, 0.0);
            assert!((r - 1.0).abs() < 2e-3, "k {k}: {r}");
        }
        std::fs::remove_dir_all(&dir).unwrap();
    }
}
