//! Radiative cooling and photoheating of primordial (H, He) gas in
//! ionisation equilibrium, and the stiff integration of the internal
//! energy over a step ([`solver`]).
//!
//! A physics library with no knowledge of the driver: every quantity is
//! physical and cgs (n_H in cm^-3, T in K, u in erg/g, time in s). The gas
//! has hydrogen mass fraction X = [`HYDROGEN_FRACTION`] and helium 1 - X,
//! so n_He / n_H = y = (1 - X) / (4 X) and rho = n_H m_H / X.
//!
//! # Ionisation equilibrium
//!
//! At given (n_H, T, z) the six species follow from balancing collisional
//! ionisation, photoionisation by the UV background and recombination
//! (radiative and, for HeII, dielectronic), as Katz, Weinberg & Hernquist
//! (1996, ApJS 105, 19, eqs. 33-38) write it:
//!
//! - n_HI = n_H alpha_HII / (alpha_HII + Gamma_eHI + Gamma_gHI / n_e),
//! - n_HeII = n_He / (1 + (alpha_HeII + alpha_d) / (Gamma_eHeI +
//!   Gamma_gHeI / n_e) + (Gamma_eHeII + Gamma_gHeII / n_e) / alpha_HeIII),
//!   n_HeI and n_HeIII in proportion,
//! - n_e = n_HII + n_HeII + 2 n_HeIII.
//!
//! plus HI ionised by impacts of HI and HeI atoms (as Grackle: a quadratic
//! in n_HI). The right side falls as n_e rises (recombination grows with
//! n_e, photo- and atom-impact ionisation do not), so n_e = F(n_e) has
//! exactly one root. KWH iterate on it; here the iteration is bracketed:
//! Illinois false position on ln n_e between 1e-250 n_H and the fully
//! ionised n_H (1 + 2 y), which converges for any (n_H, T, z) of the
//! fits' range.
//!
//! # Rates
//!
//! [`rates`] lists the fits and their papers: case-A recombination (Abel
//! et al. 1997; Hui & Gnedin 1997; Cen 1992), collisional ionisation
//! (Abel et al. 1997), excitation and
//! dielectronic terms (Black 1981; Cen 1992), bremsstrahlung (Black
//! 1981). Compton cooling off the CMB at T_CMB = 2.725 (1 + z) K is
//! `4 sigma_T a T_CMB^4 k_B (T - T_CMB) n_e / (m_e c)` (Peebles 1971;
//! Ikeuchi & Ostriker 1986 write 5.65e-36 (1+z)^4 (T - T_CMB) n_e). The
//! UV background's rates come from [`uvb`]. Metal-line cooling and
//! heating come from the Cloudy tables of [`metals`], scaled with the metal
//! mass fraction ([`Cooling::with_metallicity`]): the HM2012 table with the
//! HM2012 background, the table without radiation when no background is
//! on (also above the background's last redshift); with the FG2011
//! background there is no Cloudy table, and a metallicity above zero is
//! an error.
//!
//! # Out of equilibrium
//!
//! [`noneq`] carries the five species per parcel and integrates them with
//! u over each step ([`integrate_energy_species`]), from the same rates
//! and photoheating per species; measured against Grackle's
//! non-equilibrium chemistry in docs/cooling.md.
//!
//! # u and T
//!
//! u = 3 k_B T / (2 mu m_H) with mu = (1 + 4 y) / (1 + y + n_e / n_H)
//! from the equilibrium at that T; [`Cooling::temperature`] inverts it by
//! bracketed iteration on T between the neutral and the fully ionised mu.
//!
//! ```
//! use benzine_sph::cooling::{Cooling, UvBackground};
//! // Gas at the mean density of z = 3 in the HM2012 background is nearly
//! // fully ionised, and photo-heated at 1e4 K.
//! let c = Cooling::new(3.0, Some(UvBackground::HaardtMadau2012)).unwrap();
//! let s = c.state(1e-5, 1e4).unwrap();
//! assert!(s.ionisation.x_hi < 1e-3);
//! assert!(s.net_rate < 0.0);
//! ```

pub mod code;
pub mod metals;
pub mod noneq;
pub mod rates;
pub mod solver;
pub mod uvb;

pub use code::{
    CodeUnits, CooledParticle, cool_particle, cool_particle_species, cooling_at, initial_species,
    particle_energy, particle_state,
};
pub use metals::{MetalTable, SOLAR_METALLICITY};
pub use noneq::{NonEqIntegrated, NonEqOptions, Species, integrate_energy_species};
pub use solver::{Integrated, StiffOptions, integrate_energy};
pub use uvb::{PhotoRates, UvBackground, UvbTable};

use rates::{K_B, T_MAX, T_MIN};

/// Hydrogen mass fraction X (Grackle's `HydrogenFractionByMass` default;
/// helium takes the rest).
pub const HYDROGEN_FRACTION: f64 = 0.76;
/// Mass of the hydrogen atom (g), the unit of mu.
pub const M_H: f64 = 1.6735575e-24;
/// The CMB temperature today (K; Fixsen 2009).
pub const T_CMB0: f64 = 2.725;
/// Thomson cross section (cm^2).
const SIGMA_T: f64 = 6.6524587e-25;
/// Radiation constant (erg cm^-3 K^-4).
const A_RAD: f64 = 7.565723e-15;
/// Electron mass (g).
const M_E: f64 = 9.1093837e-28;
/// Speed of light (cm/s).
const C_LIGHT: f64 = 2.99792458e10;

/// Errors of the cooling module: bad input, tables, no convergence.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
pub enum CoolingError {
    /// An argument is out of its range.
    #[error("cooling: {name} = {value} is out of range: {reason}")]
    BadInput {
        /// The argument.
        name: &'static str,
        /// Its value.
        value: f64,
        /// The valid range.
        reason: &'static str,
    },
    /// A redshift outside a UV-background table's.
    #[error("cooling: redshift {z} is outside the UV-background table {table} ({min} to {max})")]
    RedshiftOutOfTable {
        /// The table's name.
        table: String,
        /// The redshift asked for.
        z: f64,
        /// The table's first redshift.
        min: f64,
        /// The table's last redshift.
        max: f64,
    },
    /// A UV-background table that does not parse.
    #[error("cooling: UV-background table {table}, line {line}: {reason}")]
    MalformedTable {
        /// The table's name.
        table: String,
        /// The 1-based line (0: the table as a whole).
        line: usize,
        /// What is wrong.
        reason: String,
    },
    /// An iteration did not converge (a bug, or input at the edge of
    /// floating point).
    #[error("cooling: {what} did not converge at n_H = {n_h} cm^-3, {value}")]
    NoConvergence {
        /// What was solved.
        what: &'static str,
        /// Hydrogen density (cm^-3).
        n_h: f64,
        /// The other input, printed with its name.
        value: String,
    },
}

/// Ionisation state of the gas, by number.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Ionisation {
    /// n_HI / n_H.
    pub x_hi: f64,
    /// n_HII / n_H.
    pub x_hii: f64,
    /// n_HeI / n_He.
    pub x_hei: f64,
    /// n_HeII / n_He.
    pub x_heii: f64,
    /// n_HeIII / n_He.
    pub x_heiii: f64,
    /// n_e / n_H.
    pub x_e: f64,
    /// Mean molecular weight mu = rho / (m_H n), n counting every nucleus
    /// and electron (dimensionless).
    pub mu: f64,
}

/// The thermal state of gas at one (n_H, T).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct State {
    /// Temperature (K).
    pub temperature: f64,
    /// Specific internal energy (erg/g).
    pub u: f64,
    /// The equilibrium ionisation.
    pub ionisation: Ionisation,
    /// Cooling (all processes, Compton counted here with its sign) per
    /// n_H^2 (erg cm^3/s).
    pub cooling: f64,
    /// Photoheating per n_H^2 (erg cm^3/s).
    pub heating: f64,
    /// Net cooling rate Lambda_net = cooling - heating per n_H^2
    /// (erg cm^3/s): positive when the gas cools.
    pub net_rate: f64,
    /// du/dt from radiation (erg/g/s) = -Lambda_net n_H^2 / rho.
    pub du_dt: f64,
    /// Cooling time u / (-du/dt) (s): positive when the gas cools,
    /// negative when heated, infinite when neither.
    pub cooling_time: f64,
}

/// Cooling and heating at one redshift, with or without a UV background.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Cooling {
    /// Redshift.
    pub redshift: f64,
    /// The background's rates at this redshift (`None`: no background).
    pub photo: Option<PhotoRates>,
    /// CMB temperature (K).
    pub t_cmb: f64,
    /// Metal mass fraction Z (0: primordial; [`Cooling::with_metallicity`]).
    pub metallicity: f64,
    /// The Cloudy metal table for this background (`None`: FG2011, which
    /// has none).
    pub metal_table: Option<&'static metals::MetalTable>,
}

/// n_He / n_H.
fn helium_ratio() -> f64 {
    (1.0 - HYDROGEN_FRACTION) / (4.0 * HYDROGEN_FRACTION)
}

/// The root of `f` (increasing or decreasing) between `lo` and `hi`,
/// where `f` has opposite signs (or is zero), by Illinois false position
/// to a bracket narrower than `tol`; `None` after `max_iter` steps.
fn illinois(mut f: impl FnMut(f64) -> f64, mut lo: f64, mut hi: f64, tol: f64) -> Option<f64> {
    let (mut f_lo, mut f_hi) = (f(lo), f(hi));
    if f_lo == 0.0 {
        return Some(lo);
    }
    if f_hi == 0.0 {
        return Some(hi);
    }
    if !(f_lo.signum() != f_hi.signum()) {
        return None;
    }
    let mut side = 0i8;
    for _ in 0..200 {
        let mut x = (lo * f_hi - hi * f_lo) / (f_hi - f_lo);
        if !(x > lo.min(hi) && x < lo.max(hi)) {
            x = 0.5 * (lo + hi);
        }
        let fx = f(x);
        if fx == 0.0 || (hi - lo).abs() < tol {
            return Some(x);
        }
        if fx.signum() == f_hi.signum() {
            hi = x;
            f_hi = fx;
            if side == 1 {
                f_lo *= 0.5;
            }
            side = 1;
        } else {
            lo = x;
            f_lo = fx;
            if side == -1 {
                f_hi *= 0.5;
            }
            side = -1;
        }
        if (hi - lo).abs() < tol {
            return Some(0.5 * (lo + hi));
        }
    }
    None
}

impl Cooling {
    /// Cooling at redshift `z`, with the UV background `uvb` (its table's
    /// rates at `z`) or none. Errors: z negative or not finite, z outside
    /// the background's table.
    pub fn new(z: f64, uvb: Option<UvBackground>) -> Result<Cooling, CoolingError> {
        if !(z.is_finite() && z >= 0.0) {
            return Err(CoolingError::BadInput {
                name: "redshift",
                value: z,
                reason: "must be finite and >= 0",
            });
        }
        let photo = match uvb {
            Some(b) => Some(b.table()?.at(z)?),
            None => None,
        };
        let metal_table = match uvb {
            None => Some(metals::MetalTable::no_uvb()?),
            Some(UvBackground::HaardtMadau2012) => Some(metals::MetalTable::hm2012()?),
            Some(UvBackground::FaucherGiguere2011) => None,
        };
        Ok(Cooling {
            redshift: z,
            photo,
            t_cmb: T_CMB0 * (1.0 + z),
            metallicity: 0.0,
            metal_table,
        })
    }

    /// The same cooling for gas of metal mass fraction `z_metal`
    /// (GASOLINE's `fMetals`), whose metal lines then cool and heat it
    /// ([`metals`]). Errors: `z_metal` negative, above 1 or not finite; a
    /// metallicity above zero with the FG2011 background (no Cloudy table).
    pub fn with_metallicity(self, z_metal: f64) -> Result<Cooling, CoolingError> {
        if !(z_metal.is_finite() && (0.0..=1.0).contains(&z_metal)) {
            return Err(CoolingError::BadInput {
                name: "metallicity (metal mass fraction)",
                value: z_metal,
                reason: "must be finite and within 0..1",
            });
        }
        if z_metal > 0.0 && self.metal_table.is_none() {
            return Err(CoolingError::BadInput {
                name: "metallicity (metal mass fraction)",
                value: z_metal,
                reason: "metal cooling has no Cloudy table for the FG2011 background \
                         (use hm2012 or no background)",
            });
        }
        Ok(Cooling {
            metallicity: z_metal,
            ..self
        })
    }

    fn check(n_h: f64, t: f64) -> Result<(), CoolingError> {
        if !(n_h.is_finite() && n_h > 0.0) {
            return Err(CoolingError::BadInput {
                name: "n_H (cm^-3)",
                value: n_h,
                reason: "must be finite and > 0",
            });
        }
        if !(t.is_finite() && (T_MIN..=T_MAX).contains(&t)) {
            return Err(CoolingError::BadInput {
                name: "temperature (K)",
                value: t,
                reason: "must be within the rate fits' range, 1 K to 1e9 K",
            });
        }
        Ok(())
    }

    /// The species at electron density `n_e` (cm^-3), given `n_h` and the
    /// rate coefficients: (n_HI, n_HII, n_HeI, n_HeII, n_HeIII) in cm^-3.
    fn species(&self, n_h: f64, n_e: f64, c: &rates::Coefficients) -> [f64; 5] {
        let p = self.photo.unwrap_or_default();
        // Helium: three levels in detailed balance, as ratios to HeII
        // (HeI/HeII = r1, HeIII/HeII = r3), each limit where a ratio is
        // 0/0 or infinite taken by hand.
        let n_he = helium_ratio() * n_h;
        let ion_hei = c.gamma_hei * n_e + p.gamma_hei;
        let ion_heii = c.gamma_heii * n_e + p.gamma_heii;
        let rec_heii = (c.alpha_heii + c.alpha_d) * n_e;
        let rec_heiii = c.alpha_heiii * n_e;
        let r1 = if ion_hei > 0.0 {
            rec_heii / ion_hei
        } else {
            f64::INFINITY
        };
        let r3 = if rec_heiii > 0.0 {
            ion_heii / rec_heiii
        } else if ion_heii > 0.0 {
            f64::INFINITY
        } else {
            0.0
        };
        let (n_hei, n_heii, n_heiii) = if r1.is_infinite() {
            (n_he, 0.0, 0.0)
        } else if r3.is_infinite() {
            (0.0, 0.0, n_he)
        } else {
            let n_heii = n_he / (1.0 + r1 + r3);
            (n_heii * r1, n_heii, n_heii * r3)
        };
        // Hydrogen: recombination a n_HII = ionisation (b + k57 n_HI) n_HI,
        // a quadratic in n_HI with HI + HI impacts; its positive root in
        // the form without cancellation.
        let a = c.alpha_hii * n_e;
        let b = c.gamma_hi * n_e + p.gamma_hi + c.gamma_hi_hei * n_hei;
        // Scaled by q = a + b, so that nothing underflows at tiny n_e.
        let q = a + b;
        let n_hi = if q > 0.0 {
            let (a1, k) = (a / q, c.gamma_hi_hi / q);
            2.0 * a1 * n_h / (1.0 + (1.0 + 4.0 * k * a1 * n_h).sqrt())
        } else {
            n_h
        };
        // Nearly neutral gas: n_HII from the balance, not the difference
        // n_H - n_HI (which would round to a multiple of 1e-16 n_H).
        let n_hii = if a > 0.0 && n_hi > 0.5 * n_h {
            n_hi * (b + c.gamma_hi_hi * n_hi) / a
        } else {
            (n_h - n_hi).max(0.0)
        };
        [n_hi, n_hii, n_hei, n_heii, n_heiii]
    }

    /// The equilibrium ionisation of gas at hydrogen density `n_h`
    /// (cm^-3) and temperature `t` (K). Errors: n_H not positive and
    /// finite, T outside 1..1e9 K.
    pub fn equilibrium(&self, n_h: f64, t: f64) -> Result<Ionisation, CoolingError> {
        Self::check(n_h, t)?;
        Ok(self.equilibrium_unchecked(n_h, &rates::coefficients(t)).1)
    }

    fn equilibrium_unchecked(&self, n_h: f64, c: &rates::Coefficients) -> ([f64; 6], Ionisation) {
        let electrons = |s: &[f64; 5]| s[1] + s[3] + 2.0 * s[4];
        let n_max = n_h * (1.0 + 2.0 * helium_ratio());
        // g(s) = ln F(e^s) - s falls through zero once (module doc).
        let g = |s: f64| {
            let ne = s.exp();
            electrons(&self.species(n_h, ne, c)).max(1e-300).ln() - s
        };
        let (lo, hi) = ((1e-250 * n_h).ln(), n_max.ln());
        // The species at the root; below 1e-250 n_H (neutral to within
        // floating point) those at that bound, whose own n_e is smaller.
        let (s, n_e) = if g(lo) <= 0.0 {
            let s = self.species(n_h, lo.exp(), c);
            (s, electrons(&s))
        } else {
            let n_e = if g(hi) >= 0.0 {
                n_max
            } else {
                illinois(g, lo, hi, 1e-12)
                    .map_or(n_max, f64::exp)
                    .min(n_max)
            };
            (self.species(n_h, n_e, c), n_e)
        };
        let y = helium_ratio();
        let n_he = y * n_h;
        let x_e = n_e / n_h;
        let ion = Ionisation {
            x_hi: s[0] / n_h,
            x_hii: s[1] / n_h,
            x_hei: s[2] / n_he,
            x_heii: s[3] / n_he,
            x_heiii: s[4] / n_he,
            x_e,
            mu: (1.0 + 4.0 * y) / (1.0 + y + x_e),
        };
        ([s[0], s[1], s[2], s[3], s[4], n_e], ion)
    }

    /// Cooling and heating (erg cm^-3 s^-1) of gas at `n_h` (cm^-3) and
    /// `t` (K) with the species densities `dens` = (n_HI, n_HII, n_HeI,
    /// n_HeII, n_HeIII, n_e) in cm^-3, in or out of equilibrium; `k` the
    /// cooling coefficients at `t`. Compton cooling is counted in the cooling
    /// with its sign; metal lines as [`metals`] when the metallicity is
    /// above zero.
    fn radiative(
        &self,
        n_h: f64,
        t: f64,
        k: &rates::CoolingCoefficients,
        dens: &[f64; 6],
    ) -> (f64, f64) {
        let [n_hi, n_hii, n_hei, n_heii, n_heiii, n_e] = *dens;
        let compton = 4.0 * SIGMA_T * A_RAD * self.t_cmb.powi(4) * K_B / (M_E * C_LIGHT)
            * (t - self.t_cmb)
            * n_e;
        let mut cooling = n_e
            * (k.ce_hi * n_hi
                + k.ce_hei * n_e * n_heii
                + k.ce_heii * n_heii
                + k.ci_hi * n_hi
                + k.ci_hei * n_hei
                + k.ci_heii * n_heii
                + k.ci_heis * n_e * n_heii
                + k.re_hii * n_hii
                + (k.re_heii + k.re_heii_d) * n_heii
                + k.re_heiii * n_heiii
                + k.brems * (n_hii + n_heii + 4.0 * n_heiii))
            + compton;
        let p = self.photo.unwrap_or_default();
        let mut heating = p.heat_hi * n_hi + p.heat_hei * n_hei + p.heat_heii * n_heii;
        if let Some(table) = self.metal_table.filter(|_| self.metallicity > 0.0) {
            // Lambda n_H^2 (Z / Z_sun), as Grackle (module doc of
            // [`metals`]).
            let (mc, mh) = table.rates(n_h, t, self.redshift, self.t_cmb);
            let f = self.metallicity / metals::SOLAR_METALLICITY * (n_h * n_h);
            cooling += mc * f;
            heating += mh * f;
        }
        (cooling, heating)
    }

    /// The thermal state of gas at `n_h` (cm^-3) and `t` (K) in
    /// equilibrium ionisation: rates, du/dt and the cooling time.
    pub fn state(&self, n_h: f64, t: f64) -> Result<State, CoolingError> {
        Self::check(n_h, t)?;
        let c = rates::coefficients(t);
        let (dens, ion) = self.equilibrium_unchecked(n_h, &c);
        let (cooling, heating) = self.radiative(n_h, t, &rates::cooling_coefficients(t, &c), &dens);
        let n_h2 = n_h * n_h;
        let net_rate = (cooling - heating) / n_h2;
        let rho = n_h * M_H / HYDROGEN_FRACTION;
        let u = 1.5 * K_B * t / (ion.mu * M_H);
        let du_dt = -net_rate * n_h2 / rho;
        Ok(State {
            temperature: t,
            u,
            ionisation: ion,
            cooling: cooling / n_h2,
            heating: heating / n_h2,
            net_rate,
            du_dt,
            cooling_time: if du_dt == 0.0 {
                f64::INFINITY
            } else {
                -u / du_dt
            },
        })
    }

    /// The specific internal energy (erg/g) of gas at `n_h` (cm^-3) and
    /// `t` (K), with the equilibrium mu.
    pub fn energy(&self, n_h: f64, t: f64) -> Result<f64, CoolingError> {
        let ion = self.equilibrium(n_h, t)?;
        Ok(1.5 * K_B * t / (ion.mu * M_H))
    }

    /// The temperature (K) of gas at `n_h` (cm^-3) with specific internal
    /// energy `u` (erg/g), mu from the equilibrium at that temperature:
    /// the root of u(T) = u between the fully ionised and the neutral mu.
    /// Errors: bad n_H or u, or a temperature outside 1..1e9 K.
    pub fn temperature(&self, n_h: f64, u: f64) -> Result<f64, CoolingError> {
        if !(u.is_finite() && u > 0.0) {
            return Err(CoolingError::BadInput {
                name: "u (erg/g)",
                value: u,
                reason: "must be finite and > 0",
            });
        }
        Self::check(n_h, 1e4)?;
        let y = helium_ratio();
        let t_of_mu = |mu: f64| 2.0 * mu * M_H * u / (3.0 * K_B);
        let (t_lo, t_hi) = (
            t_of_mu((1.0 + 4.0 * y) / (2.0 + 3.0 * y)),
            t_of_mu((1.0 + 4.0 * y) / (1.0 + y)),
        );
        // The energy of T_MIN itself (a floor at 1 K) may round to a
        // neutral temperature an ulp below it: within 1e-12 is T_MIN.
        if t_lo > T_MAX * (1.0 + 1e-12) || t_hi < T_MIN * (1.0 - 1e-12) {
            return Err(CoolingError::BadInput {
                name: "u (erg/g)",
                value: u,
                reason: "its temperature is outside the rate fits' range, 1 K to 1e9 K",
            });
        }
        let (t_lo, t_hi) = (t_lo.clamp(T_MIN, T_MAX), t_hi.clamp(T_MIN, T_MAX));
        // ln u(T) - ln u rises with T (ionisation only adds particles).
        let g = |s: f64| {
            let t = s.exp();
            let ion = self.equilibrium_unchecked(n_h, &rates::coefficients(t)).1;
            (1.5 * K_B * t / (ion.mu * M_H)).ln() - u.ln()
        };
        let (g_lo, g_hi) = (g(t_lo.ln()), g(t_hi.ln()));
        // At the range's ends, u(T) may miss u by its rounding.
        if g_lo > 0.0 && g_lo < 1e-12 {
            return Ok(t_lo);
        }
        if g_hi < 0.0 && g_hi > -1e-12 {
            return Ok(t_hi);
        }
        if g_lo > 0.0 || g_hi < 0.0 {
            return Err(CoolingError::BadInput {
                name: "u (erg/g)",
                value: u,
                reason: "its temperature is outside the rate fits' range, 1 K to 1e9 K",
            });
        }
        illinois(g, t_lo.ln(), t_hi.ln(), 1e-13)
            .map(f64::exp)
            .ok_or_else(|| CoolingError::NoConvergence {
                what: "T(u)",
                n_h,
                value: format!("u = {u} erg/g"),
            })
    }

    /// The temperature (K) at which photoheating balances cooling for gas
    /// at `n_h` (cm^-3), searched between `t_lo` and `t_hi` (K): where the
    /// net rate changes sign from heating to cooling. Errors: no UV
    /// background, or no sign change in the bracket.
    pub fn equilibrium_temperature(
        &self,
        n_h: f64,
        t_lo: f64,
        t_hi: f64,
    ) -> Result<f64, CoolingError> {
        Self::check(n_h, t_lo)?;
        Self::check(n_h, t_hi)?;
        let f = |s: f64| self.state(n_h, s.exp()).map_or(f64::NAN, |st| st.net_rate);
        let (a, b) = (f(t_lo.ln()), f(t_hi.ln()));
        if !(a < 0.0 && b > 0.0) {
            return Err(CoolingError::NoConvergence {
                what: "thermal equilibrium (heating = cooling)",
                n_h,
                value: format!("no sign change of the net rate between {t_lo} K and {t_hi} K"),
            });
        }
        illinois(f, t_lo.ln(), t_hi.ln(), 1e-10)
            .map(f64::exp)
            .ok_or_else(|| CoolingError::NoConvergence {
                what: "thermal equilibrium",
                n_h,
                value: format!("between {t_lo} K and {t_hi} K"),
            })
    }
}

#[cfg(test)]
mod tests;
