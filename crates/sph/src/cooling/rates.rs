//! The rate coefficients of primordial H/He gas as functions of the
//! temperature T (K): published fits, each cited where it is written.
//!
//! Where the published fits differ, the choice is the one Grackle's
//! default (`CaseBRecombination = 0`) makes, so that the two can be
//! compared: case A recombination (gas optically thin to its own
//! recombination radiation, as in a UV-background-lit IGM) with HII's from
//! Abel et al. (1997), HeII's radiative from Hui & Gnedin (1997) and
//! HeIII's from Cen (1992); collisional ionisation from Abel et al.
//! (1997); excitation and the HeI/HeII dielectronic terms from Black
//! (1981) and Cen (1992); recombination cooling from Hui & Gnedin (1997). Every rate is
//! finite and non-negative on [`T_MIN`, `T_MAX`].

/// Lowest temperature the fits are used at (K).
pub const T_MIN: f64 = 1.0;
/// Highest temperature the fits are used at (K): Abel et al.'s (1997)
/// polynomials in ln T are fitted to 1e9 K (as far as Grackle tabulates).
pub const T_MAX: f64 = 1.0e9;

/// Boltzmann's constant (erg/K).
pub const K_B: f64 = 1.380649e-16;
/// One electron volt (erg).
const EV: f64 = 1.602176634e-12;
/// HI, HeI, HeII ionisation thresholds as temperatures (K), h nu / k_B:
/// 13.598, 24.587, 54.418 eV (Hui & Gnedin 1997, their T_HI, T_HeI,
/// T_HeII).
const T_HI: f64 = 157_807.0;
const T_HEI: f64 = 285_335.0;
const T_HEII: f64 = 631_515.0;

/// Recombination and collisional ionisation coefficients at one
/// temperature (cm^3/s).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Coefficients {
    /// HII + e -> HI, case A (cm^3/s).
    pub alpha_hii: f64,
    /// HeII + e -> HeI, radiative, case A (cm^3/s).
    pub alpha_heii: f64,
    /// HeII + e -> HeI, dielectronic (cm^3/s).
    pub alpha_d: f64,
    /// HeIII + e -> HeII, case A (cm^3/s).
    pub alpha_heiii: f64,
    /// HI + e -> HII + 2e (cm^3/s).
    pub gamma_hi: f64,
    /// HeI + e -> HeII + 2e (cm^3/s).
    pub gamma_hei: f64,
    /// HeII + e -> HeIII + 2e (cm^3/s).
    pub gamma_heii: f64,
    /// HI + HI -> HII + e + HI (cm^3/s).
    pub gamma_hi_hi: f64,
    /// HI + HeI -> HII + e + HeI (cm^3/s).
    pub gamma_hi_hei: f64,
}

/// Cooling coefficients at one temperature: multiply by the densities
/// named in each field's doc (cm^-3) to get erg cm^-3 s^-1.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CoolingCoefficients {
    /// Collisional excitation of HI, times n_e n_HI (erg cm^3/s).
    pub ce_hi: f64,
    /// Collisional excitation of HeI (2^3S) through HeII recombination,
    /// times n_e^2 n_HeII (erg cm^6/s).
    pub ce_hei: f64,
    /// Collisional excitation of HeII, times n_e n_HeII (erg cm^3/s).
    pub ce_heii: f64,
    /// Collisional ionisation of HI, times n_e n_HI (erg cm^3/s).
    pub ci_hi: f64,
    /// Collisional ionisation of HeI, times n_e n_HeI (erg cm^3/s).
    pub ci_hei: f64,
    /// Collisional ionisation of HeII, times n_e n_HeII (erg cm^3/s).
    pub ci_heii: f64,
    /// Collisional ionisation of HeI (2^3S), times n_e^2 n_HeII
    /// (erg cm^6/s).
    pub ci_heis: f64,
    /// Recombination of HII, case A, times n_e n_HII (erg cm^3/s).
    pub re_hii: f64,
    /// Radiative recombination of HeII, case A, times n_e n_HeII
    /// (erg cm^3/s).
    pub re_heii: f64,
    /// Dielectronic recombination of HeII, times n_e n_HeII (erg cm^3/s).
    pub re_heii_d: f64,
    /// Recombination of HeIII, case A, times n_e n_HeIII (erg cm^3/s).
    pub re_heiii: f64,
    /// Bremsstrahlung, times n_e (n_HII + n_HeII + 4 n_HeIII)
    /// (erg cm^3/s).
    pub brems: f64,
}

/// Cen's (1992) high-temperature correction to the excitation fits,
/// `1 / (1 + sqrt(T / 1e5 K))`.
fn cen_factor(t: f64) -> f64 {
    1.0 / (1.0 + (t * 1e-5).sqrt())
}

/// Hui & Gnedin's (1997, appendix A) case-A hydrogenic recombination
/// rate, `1.269e-13 l^1.503 / (1 + (l / 0.522)^0.470)^1.923` with
/// `l = 2 T_ion / T` (cm^3/s).
fn hg97_alpha_a(lambda: f64) -> f64 {
    1.269e-13 * lambda.powf(1.503) / (1.0 + (lambda / 0.522).powf(0.470)).powf(1.923)
}

/// Hui & Gnedin's (1997) case-A hydrogenic recombination cooling,
/// `1.778e-29 T l^1.965 / (1 + (l / 0.541)^0.502)^2.697` (erg cm^3/s).
fn hg97_cooling_a(t: f64, lambda: f64) -> f64 {
    1.778e-29 * t * lambda.powf(1.965) / (1.0 + (lambda / 0.541).powf(0.502)).powf(2.697)
}

/// `exp(sum c_i (ln T_eV)^i)`: Abel et al.'s (1997, New Astron. 2, 181,
/// appendix) fits to Janev et al.'s (1987) collisional ionisation cross
/// sections, valid above T_eV = 0.8; below it the rate falls as Cen's
/// (1992) fit `a sqrt(T) exp(-T_ion / T) / (1 + sqrt(T / 1e5))`, scaled
/// to meet Abel's at 0.8 eV (rates there are below 1e-15 cm^3/s, and
/// Grackle sets them to zero).
fn abel_ionisation(t: f64, c: &[f64; 9], t_ion: f64) -> f64 {
    let fit = |t: f64| {
        let l = (t * K_B / EV).ln();
        c.iter().rev().fold(0.0, |acc, &ci| acc * l + ci).exp()
    };
    let t_join = 0.8 * EV / K_B;
    if t >= t_join {
        fit(t)
    } else {
        let cen = |t: f64| t.sqrt() * (-t_ion / t).exp() * cen_factor(t);
        fit(t_join) * cen(t) / cen(t_join)
    }
}

/// Abel et al. (1997) HI collisional ionisation (their k1).
#[allow(clippy::excessive_precision)] // the digits as published
const ABEL_K1: [f64; 9] = [
    -32.71396786375,
    13.53655609057,
    -5.739328757388,
    1.563154982022,
    -0.2877056004391,
    0.03482559773736999,
    -0.00263197617559,
    0.0001119543953861,
    -2.039149852002e-6,
];
/// Abel et al. (1997) HeI collisional ionisation (their k3).
#[allow(clippy::excessive_precision)] // the digits as published
const ABEL_K3: [f64; 9] = [
    -44.09864886561001,
    23.91596563469,
    -10.75323019821,
    3.058038757198,
    -0.5685118909884001,
    0.06795391233790001,
    -0.005009056101857001,
    0.0002067236157507,
    -3.649161410833e-6,
];
/// Abel et al. (1997) HeII collisional ionisation (their k5).
#[allow(clippy::excessive_precision)] // the digits as published
const ABEL_K5: [f64; 9] = [
    -68.71040990212001,
    43.93347632635,
    -18.48066993568,
    4.701626486759002,
    -0.7692466334492,
    0.08113042097303,
    -0.005324020628287001,
    0.0001975705312221,
    -3.165581065665e-6,
];

/// Abel et al.'s (1997) fit to Ferland et al.'s (1992) case-A HII
/// recombination, in ln T_eV.
#[allow(clippy::excessive_precision)] // the digits as published
const ABEL_K2: [f64; 10] = [
    -28.61303380689232,
    -0.7241125657826851,
    -0.02026044731984691,
    -0.002380861877349834,
    -0.0003212605213188796,
    -0.00001421502914054107,
    4.989108920299513e-6,
    5.755614137575758e-7,
    -1.856767039775261e-8,
    -3.071135243196595e-9,
];

/// HII case-A recombination (cm^3/s): Abel et al. (1997) above 5500 K
/// (Grackle's choice; it and Hui & Gnedin's 1997 fit part by 3 percent at
/// 1e4 K and 50 percent at 1e8 K, where x_HI would follow), Hui & Gnedin's
/// case A below, scaled to meet it at 5500 K.
fn alpha_hii(t: f64) -> f64 {
    let abel = |t: f64| {
        let l = (t * K_B / EV).ln();
        ABEL_K2
            .iter()
            .rev()
            .fold(0.0, |acc, &ci| acc * l + ci)
            .exp()
    };
    const T_JOIN: f64 = 5500.0;
    if t >= T_JOIN {
        abel(t)
    } else {
        hg97_alpha_a(2.0 * T_HI / t) * abel(T_JOIN) / hg97_alpha_a(2.0 * T_HI / T_JOIN)
    }
}

/// The dielectronic recombination of HeII, Aldrovandi & Pequignot (1973)
/// as Black (1981) writes it: `1.9e-3 T^-1.5 exp(-4.7e5/T) (1 + 0.3
/// exp(-9.4e4/T))` (cm^3/s).
fn dielectronic(t: f64) -> f64 {
    1.9e-3 * t.powf(-1.5) * (-4.7e5 / t).exp() * (1.0 + 0.3 * (-9.4e4 / t).exp())
}

/// Ionisation and recombination coefficients at `t` (K, within
/// [`T_MIN`, `T_MAX`]).
#[must_use]
pub fn coefficients(t: f64) -> Coefficients {
    Coefficients {
        alpha_hii: alpha_hii(t),
        // Hui & Gnedin (1997) case A radiative, 3.0e-14 l_HeI^0.654.
        alpha_heii: 3.0e-14 * (2.0 * T_HEI / t).powf(0.654),
        alpha_d: dielectronic(t),
        // Cen (1992): 3.36e-10 T^-1/2 (T/1e3)^-0.2 / (1 + (T/1e6)^0.7), as
        // Grackle; HG97's case A would be 24 percent higher at 1e5 K, and
        // the HeII cooling peak's cooling time 14 percent shorter.
        alpha_heiii: 3.36e-10 / t.sqrt() * (t * 1e-3).powf(-0.2) / (1.0 + (t * 1e-6).powf(0.7)),
        gamma_hi: abel_ionisation(t, &ABEL_K1, T_HI),
        gamma_hei: abel_ionisation(t, &ABEL_K3, T_HEI),
        gamma_heii: abel_ionisation(t, &ABEL_K5, T_HEII),
        // Lenzuni, Chernoff & Salpeter (1991, ApJS 76, 759), as Grackle's
        // k57 and k58: 1.2e-17 T^1.2 and 1.75e-17 T^1.3 times
        // exp(-1.578e5/T). Small beside electron impact except where the
        // gas is nearly neutral: at 1e4 K without a background they add
        // 12 percent to the ionisation of HI.
        gamma_hi_hi: 1.2e-17 * t.powf(1.2) * (-1.578e5 / t).exp(),
        gamma_hi_hei: 1.75e-17 * t.powf(1.3) * (-1.578e5 / t).exp(),
    }
}

/// Cooling coefficients at `t` (K, within [`T_MIN`, `T_MAX`]), given the
/// collisional ionisation coefficients `c` at the same temperature.
#[must_use]
pub fn cooling_coefficients(t: f64, c: &Coefficients) -> CoolingCoefficients {
    let cen = cen_factor(t);
    let log_t = t.log10();
    CoolingCoefficients {
        // Black (1981) with Cen's (1992) factor.
        ce_hi: 7.5e-19 * (-118_348.0 / t).exp() * cen,
        // Cen (1992).
        ce_hei: 9.10e-27 * t.powf(-0.1687) * (-13_179.0 / t).exp() * cen,
        // Black (1981) with Cen's (1992) factor.
        ce_heii: 5.54e-17 * t.powf(-0.397) * (-473_638.0 / t).exp() * cen,
        // The ionisation potential carried off per ionisation: 13.6,
        // 24.6, 54.4 eV times the rate (as Cen 1992 and Grackle).
        ci_hi: 2.18e-11 * c.gamma_hi,
        ci_hei: 3.94e-11 * c.gamma_hei,
        ci_heii: 8.72e-11 * c.gamma_heii,
        // Cen (1992).
        ci_heis: 5.01e-27 * t.powf(-0.1687) * (-55_338.0 / t).exp() * cen,
        // Hui & Gnedin (1997) case A.
        re_hii: hg97_cooling_a(t, 2.0 * T_HI / t),
        // Hui & Gnedin (1997) case A: k_B T times 3.0e-14 l_HeI^0.654.
        re_heii: K_B * t * 3.0e-14 * (2.0 * T_HEI / t).powf(0.654),
        // Black (1981): 1.24e-13 T^-1.5 exp(-4.7e5/T) (1 + 0.3 exp(-9.4e4/T)).
        re_heii_d: 1.24e-13 * t.powf(-1.5) * (-4.7e5 / t).exp() * (1.0 + 0.3 * (-9.4e4 / t).exp()),
        // Hydrogenic Z = 2: 8 times HII's at the scaled l (HG97).
        re_heiii: 8.0 * hg97_cooling_a(t, 2.0 * T_HEII / t),
        // Black (1981): 1.42e-27 g_ff sqrt(T), the Gaunt factor g_ff =
        // 1.1 + 0.34 exp(-(5.5 - log10 T)^2 / 3).
        brems: 1.42e-27 * t.sqrt() * (1.1 + 0.34 * (-(5.5 - log_t).powi(2) / 3.0).exp()),
    }
}

/// Points per decade of T in [`RateTable`].
pub const TABLE_POINTS_PER_DECADE: usize = 1000;

/// Every coefficient of [`coefficients`] and [`cooling_coefficients`]
/// tabulated on [`T_MIN`]..[`T_MAX`] at [`TABLE_POINTS_PER_DECADE`]
/// points per decade, equally spaced in ln T: ln k interpolated linearly
/// in ln T (Grackle tabulates its rates the same way, 600 points in all,
/// but interpolates k itself; ln k follows the exp(-T_ion / T) tails with
/// an error (h^2 / 8) T_ion / T in place of (h^2 / 8) (T_ion / T)^2). The
/// non-equilibrium solver ([`super::noneq`]) uses it: the fits' `pow` and
/// `exp` were most of its time (docs/cooling.md). Its accuracy against the
/// fits is tested and in docs/cooling.md.
pub struct RateTable {
    ln_t0: f64,
    inv_step: f64,
    rows: Vec<[f64; 21]>,
}

fn flatten(c: &Coefficients, k: &CoolingCoefficients) -> [f64; 21] {
    [
        c.alpha_hii,
        c.alpha_heii,
        c.alpha_d,
        c.alpha_heiii,
        c.gamma_hi,
        c.gamma_hei,
        c.gamma_heii,
        c.gamma_hi_hi,
        c.gamma_hi_hei,
        k.ce_hi,
        k.ce_hei,
        k.ce_heii,
        k.ci_hi,
        k.ci_hei,
        k.ci_heii,
        k.ci_heis,
        k.re_hii,
        k.re_heii,
        k.re_heii_d,
        k.re_heiii,
        k.brems,
    ]
}

fn unflatten(r: &[f64; 21]) -> (Coefficients, CoolingCoefficients) {
    (
        Coefficients {
            alpha_hii: r[0],
            alpha_heii: r[1],
            alpha_d: r[2],
            alpha_heiii: r[3],
            gamma_hi: r[4],
            gamma_hei: r[5],
            gamma_heii: r[6],
            gamma_hi_hi: r[7],
            gamma_hi_hei: r[8],
        },
        CoolingCoefficients {
            ce_hi: r[9],
            ce_hei: r[10],
            ce_heii: r[11],
            ci_hi: r[12],
            ci_hei: r[13],
            ci_heii: r[14],
            ci_heis: r[15],
            re_hii: r[16],
            re_heii: r[17],
            re_heii_d: r[18],
            re_heiii: r[19],
            brems: r[20],
        },
    )
}

impl RateTable {
    /// The table, built once (some 9000 rows) and shared.
    pub fn get() -> &'static RateTable {
        static TABLE: std::sync::OnceLock<RateTable> = std::sync::OnceLock::new();
        TABLE.get_or_init(|| {
            let decades = (T_MAX / T_MIN).log10();
            let n = (decades * TABLE_POINTS_PER_DECADE as f64).round() as usize + 1;
            let ln_t0 = T_MIN.ln();
            let step = (T_MAX.ln() - ln_t0) / (n - 1) as f64;
            let rows = (0..n)
                .map(|i| {
                    let t = (ln_t0 + step * i as f64).exp().clamp(T_MIN, T_MAX);
                    let c = coefficients(t);
                    // Rates that underflow hold the smallest normal
                    // number's log, and interpolate to about zero.
                    flatten(&c, &cooling_coefficients(t, &c)).map(|k| k.max(f64::MIN_POSITIVE).ln())
                })
                .collect();
            RateTable {
                ln_t0,
                inv_step: 1.0 / step,
                rows,
            }
        })
    }

    /// The coefficients at `t` (K, clamped to [`T_MIN`], [`T_MAX`]): ln k
    /// interpolated linearly in ln T.
    #[must_use]
    pub fn at(&self, t: f64) -> (Coefficients, CoolingCoefficients) {
        let x = (t.clamp(T_MIN, T_MAX).ln() - self.ln_t0) * self.inv_step;
        let i = (x.floor().max(0.0) as usize).min(self.rows.len() - 2);
        let f = (x - i as f64).clamp(0.0, 1.0);
        let (a, b) = (&self.rows[i], &self.rows[i + 1]);
        let mut r = [0.0; 21];
        for k in 0..21 {
            r[k] = (a[k] + f * (b[k] - a[k])).exp();
        }
        unflatten(&r)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// Every rate finite and non-negative over the whole range, on a
    /// fine grid in log T.
    #[test]
    fn rates_are_finite_and_non_negative() {
        for i in 0..=900 {
            let t = 10f64.powf(i as f64 / 100.0);
            let c = coefficients(t);
            let k = cooling_coefficients(t, &c);
            let all = flatten(&c, &k);
            assert!(
                all.iter().all(|r| r.is_finite() && *r >= 0.0),
                "T = {t}: {all:?}"
            );
        }
    }

    /// Abel et al.'s HI collisional ionisation against Voronov's (1997,
    /// ADNDT 65, 1) independent fit to the same measurements, `2.91e-8
    /// U^0.39 exp(-U) / (0.232 + U)` with `U = 13.6 eV / k_B T`: within 5
    /// percent above 1e5 K, where both fit the cross section's bulk
    /// (measured: 3.5 percent), and 30 percent down to 2e4 K, where the
    /// rate is the threshold's exponential tail and the fits part
    /// (measured: 25 percent at 2e4 K).
    #[test]
    fn hi_ionisation_agrees_with_voronov() {
        for i in 0..=25 {
            let t = 2e4 * 10f64.powf(i as f64 * 0.1);
            let u = 13.6 * EV / (K_B * t);
            let voronov = 2.91e-8 * u.powf(0.39) * (-u).exp() / (0.232 + u);
            let abel = coefficients(t).gamma_hi;
            let bound = if t >= 1e5 { 0.05 } else { 0.3 };
            assert!(
                (abel / voronov - 1.0).abs() < bound,
                "T = {t}: {abel} vs {voronov}"
            );
        }
    }

    /// HG97's case-A HII recombination at 1e4 K is the textbook 4.2e-13
    /// cm^3/s (Osterbrock & Ferland 2006, table 2.1: 4.18e-13), within
    /// the fit's stated 2 percent... and a few percent of table rounding.
    #[test]
    fn case_a_recombination_at_1e4_k() {
        let a = coefficients(1e4).alpha_hii;
        assert!((a / 4.18e-13 - 1.0).abs() < 0.04, "{a}");
    }

    /// The table against the fits, on a grid 7 times finer than its own
    /// (offset from its points) over 10 K..1e9 K: every coefficient above
    /// 1e-200 (cgs; below, tails that nothing reads) within 1e-3,
    /// relative. Expected: (h^2 / 8) |d^2 ln k / d(ln T)^2| with h = 2.3e-3,
    /// T_ion / T = 630 at most where HeII's rates are above the cut, so
    /// 4e-4; measured in docs/cooling.md.
    #[test]
    fn the_rate_table_follows_the_fits() {
        let table = RateTable::get();
        let n = 9 * TABLE_POINTS_PER_DECADE * 7;
        let grid: Vec<f64> = (0..n)
            .map(|i| 10f64.powf(1.0 + 8.0 * (i as f64 + 0.37) / n as f64))
            .collect();
        let exact: Vec<[f64; 21]> = grid
            .iter()
            .map(|&t| {
                let c = coefficients(t);
                flatten(&c, &cooling_coefficients(t, &c))
            })
            .collect();
        // The fits join with a kink in slope at 0.8 eV (Abel's ionisation
        // rates onto Cen's form) and 5500 K (HII recombination): in the
        // table cells holding those, linear interpolation has a first-order
        // error, bounded apart.
        let step = (T_MAX / T_MIN).ln() / (table.rows.len() - 1) as f64;
        let joins = [0.8 * EV / K_B, 5500.0];
        let at_join = |t: f64| joins.iter().any(|j: &f64| (t.ln() - j.ln()).abs() < step);
        let mut worst = (0.0f64, 0usize, 0.0f64);
        let mut worst_join = (0.0f64, 0usize, 0.0f64);
        for (t, e) in grid.iter().zip(&exact) {
            let (c, kk) = table.at(*t);
            let got = flatten(&c, &kk);
            let w = if at_join(*t) {
                &mut worst_join
            } else {
                &mut worst
            };
            for k in 0..21 {
                if e[k] > 1e-200 {
                    let d = (got[k] / e[k] - 1.0).abs();
                    if d > w.0 {
                        *w = (d, k, *t);
                    }
                }
            }
        }
        eprintln!(
            "rate table: worst {:e} (coefficient {}, T = {} K); within a cell of a join {:e} \
             (coefficient {}, T = {} K)",
            worst.0, worst.1, worst.2, worst_join.0, worst_join.1, worst_join.2
        );
        // Measured 6.7e-3 at the join (the kink); bound 1e-2.
        assert!(worst_join.0 < 1e-2, "{worst_join:?}");
        assert!(worst.0 < 1e-3, "{worst:?}");
    }
}
