//! Ionisation out of equilibrium: the five species of primordial gas
//! (HI, HII, HeI, HeII, HeIII; electrons by charge) carried per gas
//! particle and integrated with its internal energy over each step, from
//! the same rates as the equilibrium ([`super::rates`], the UV background
//! of [`super::uvb`]) and the photoheating of each species. Grackle's
//! `primordial_chemistry = 1` is the reference (docs/cooling.md).
//!
//! # Scheme
//!
//! Each substep of length h is operator split, as Anninos et al. (1997,
//! New Astron. 2, 209) and Grackle do it: first the species, then u.
//!
//! - Species: backward Euler at the temperature and electron density of
//!   the substep's start, which makes the rate equations linear. Hydrogen
//!   is two levels, dx_HI/dt = a x_HII - b x_HI (a = alpha_HII n_e, b the
//!   collisional, photo- and atom-impact ionisation per HI), solved in
//!   closed form for both levels, x_HI' = (x_HI + h a) / (1 + h (a + b))
//!   and x_HII' = (x_HII + h b) / (1 + h (a + b)). Helium is three levels
//!   in a chain (HeI <-> HeII <-> HeIII), a tridiagonal M-matrix system
//!   solved by eliminating HeI and HeIII, so that every term of every
//!   solution is a sum of non-negative numbers: the fractions stay in
//!   [0, 1] whatever h. Each element's fractions are then divided by their
//!   sum, which holds the H and He nuclei to round-off. The fixed point of
//!   the step is the equilibrium of [`Cooling::equilibrium`], so gas held
//!   at fixed T relaxes to it (tested).
//! - Energy: backward Euler at the new species, u1 = u0 exp(-k h) +
//!   h (Lambda(u1) + e), exactly as the equilibrium solver
//!   ([`super::solver`]), but with T = 2 mu m_H u / (3 k_B) explicit (mu
//!   from the carried species), so no nested root solves for T and n_e.
//!   Photoheating is sum_i epsilon_i n_i over the species as they are, so
//!   ionising HeII deposits its heat as the front passes (what equilibrium
//!   ionisation loses).
//!
//! Why this and not one implicit solve of all six unknowns: the split
//! keeps positivity and conservation by construction, each part is
//! unconditionally stable, and it is the scheme Grackle (the reference)
//! uses. Its error is first order in h. As in [`super::solver`], each
//! substep is done once with h and once as two of h/2: their difference
//! is the local error, held below `rel_tol` of u and of max(x,
//! [`SPECIES_FLOOR`]) for every fraction, and the accepted substep keeps
//! the Richardson combination 2 x(h/2) - x(h) (second order; fractions
//! clamped to [0, 1] and renormalised, u at the floor). No fraction may
//! change by more than `max_species_change` of max(x, [`SPECIES_FLOOR`])
//! nor u (beyond the exact expansion factor) by more than
//! `max_energy_change`: a rejected substep is halved, an easy one doubles
//! the next. Near equilibrium (species and u both steady) the
//! substeps grow geometrically, so a step of many cooling or
//! recombination times costs a few dozen substeps.
//!
//! The integration takes its rate coefficients from
//! [`rates::RateTable`] (linear in ln T, 1000 points per decade), not
//! from the fits themselves, whose `pow` and `exp` were most of its time;
//! [`Cooling::species_rates`], [`Cooling::du_dt_with_species`] and
//! [`Cooling::advance_species`] use the fits (the tests' references).

use super::rates::{self, K_B, T_MAX, T_MIN};
use super::solver::{BackwardEuler, backward_euler_energy, bad, check_step};
use super::{Cooling, CoolingError, HYDROGEN_FRACTION, Ionisation, M_H, helium_ratio};

/// Fractions below this take part in the substep control as if they were
/// this large (dimensionless): a species at 1e-6 may change by 10 % of
/// 1e-2 in a substep. The trace species (x_HI in ionised gas) follow their
/// fast photoionisation equilibrium, which backward Euler tracks at any h.
pub const SPECIES_FLOOR: f64 = 1e-2;

/// The ionisation state of one gas parcel out of equilibrium: hydrogen
/// fractions per n_H, helium per n_He.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct Species {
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
}

impl Species {
    /// From `[x_HI, x_HII, x_HeI, x_HeII, x_HeIII]`.
    #[must_use]
    pub fn from_array(a: [f64; 5]) -> Species {
        Species {
            x_hi: a[0],
            x_hii: a[1],
            x_hei: a[2],
            x_heii: a[3],
            x_heiii: a[4],
        }
    }

    /// As `[x_HI, x_HII, x_HeI, x_HeII, x_HeIII]`.
    #[must_use]
    pub fn to_array(&self) -> [f64; 5] {
        [self.x_hi, self.x_hii, self.x_hei, self.x_heii, self.x_heiii]
    }

    /// The species of an ionisation state (e.g. an equilibrium).
    #[must_use]
    pub fn from_ionisation(ion: &Ionisation) -> Species {
        Species {
            x_hi: ion.x_hi,
            x_hii: ion.x_hii,
            x_hei: ion.x_hei,
            x_heii: ion.x_heii,
            x_heiii: ion.x_heiii,
        }
    }

    /// n_e / n_H, by charge.
    #[must_use]
    pub fn x_e(&self) -> f64 {
        self.x_hii + helium_ratio() * (self.x_heii + 2.0 * self.x_heiii)
    }

    /// Mean molecular weight (dimensionless).
    #[must_use]
    pub fn mu(&self) -> f64 {
        let y = helium_ratio();
        (1.0 + 4.0 * y) / (1.0 + y + self.x_e())
    }

    /// The state as an [`Ionisation`] (with n_e and mu).
    #[must_use]
    pub fn ionisation(&self) -> Ionisation {
        Ionisation {
            x_hi: self.x_hi,
            x_hii: self.x_hii,
            x_hei: self.x_hei,
            x_heii: self.x_heii,
            x_heiii: self.x_heiii,
            x_e: self.x_e(),
            mu: self.mu(),
        }
    }

    /// Check the state: every fraction finite and within [0, 1], each
    /// element's fractions summing to 1 within 1e-10.
    pub fn validate(&self) -> Result<(), CoolingError> {
        for (name, x) in [
            ("x_HI", self.x_hi),
            ("x_HII", self.x_hii),
            ("x_HeI", self.x_hei),
            ("x_HeII", self.x_heii),
            ("x_HeIII", self.x_heiii),
        ] {
            if !(x.is_finite() && (0.0..=1.0).contains(&x)) {
                return Err(CoolingError::BadInput {
                    name,
                    value: x,
                    reason: "an ionisation fraction must be within 0..1",
                });
            }
        }
        let h = self.x_hi + self.x_hii;
        let he = self.x_hei + self.x_heii + self.x_heiii;
        for (name, s) in [("x_HI + x_HII", h), ("x_HeI + x_HeII + x_HeIII", he)] {
            if (s - 1.0).abs() > 1e-10 {
                return Err(CoolingError::BadInput {
                    name,
                    value: s,
                    reason: "the fractions of an element must sum to 1",
                });
            }
        }
        Ok(())
    }

    /// Each element's fractions divided by their sum.
    fn normalised(self) -> Species {
        let h = self.x_hi + self.x_hii;
        let he = self.x_hei + self.x_heii + self.x_heiii;
        Species {
            x_hi: self.x_hi / h,
            x_hii: self.x_hii / h,
            x_hei: self.x_hei / he,
            x_heii: self.x_heii / he,
            x_heiii: self.x_heiii / he,
        }
    }

    /// The temperature (K) of specific internal energy `u` (erg/g) with
    /// this ionisation: 2 mu m_H u / (3 k_B).
    #[must_use]
    pub fn temperature(&self, u: f64) -> f64 {
        2.0 * self.mu() * M_H * u / (3.0 * K_B)
    }

    /// The specific internal energy (erg/g) of temperature `t` (K) with
    /// this ionisation.
    #[must_use]
    pub fn energy(&self, t: f64) -> f64 {
        1.5 * K_B * t / (self.mu() * M_H)
    }
}

/// The rates of one species step at fixed T and n_e (1/s, per particle of
/// the species named): hydrogen's (a, b) and helium's (i1, r1, i2, r2).
struct LevelRates {
    /// HII -> HI.
    a: f64,
    /// HI -> HII.
    b: f64,
    /// HeI -> HeII.
    i1: f64,
    /// HeII -> HeI.
    r1: f64,
    /// HeII -> HeIII.
    i2: f64,
    /// HeIII -> HeII.
    r2: f64,
}

impl Cooling {
    fn level_rates(&self, n_h: f64, c: &rates::Coefficients, sp: &Species) -> LevelRates {
        let p = self.photo.unwrap_or_default();
        let n_e = sp.x_e() * n_h;
        let n_hi = sp.x_hi * n_h;
        let n_hei = sp.x_hei * helium_ratio() * n_h;
        LevelRates {
            a: c.alpha_hii * n_e,
            // Electron impact, photoionisation and the atom impacts of
            // HI and HeI (Lenzuni et al. 1991, as the equilibrium).
            b: c.gamma_hi * n_e + p.gamma_hi + c.gamma_hi_hi * n_hi + c.gamma_hi_hei * n_hei,
            i1: c.gamma_hei * n_e + p.gamma_hei,
            r1: (c.alpha_heii + c.alpha_d) * n_e,
            i2: c.gamma_heii * n_e + p.gamma_heii,
            r2: c.alpha_heiii * n_e,
        }
    }

    /// dx/dt of each species (1/s, `[x_HI, x_HII, x_HeI, x_HeII,
    /// x_HeIII]`) of gas at `n_h` (cm^-3) and `t` (K) with the ionisation
    /// `sp`. Errors: n_H or T out of range.
    pub fn species_rates(&self, n_h: f64, t: f64, sp: &Species) -> Result<[f64; 5], CoolingError> {
        Self::check(n_h, t)?;
        let r = self.level_rates(n_h, &rates::coefficients(t), sp);
        let d_hi = r.a * sp.x_hii - r.b * sp.x_hi;
        let d_hei = r.r1 * sp.x_heii - r.i1 * sp.x_hei;
        let d_heiii = r.i2 * sp.x_heii - r.r2 * sp.x_heiii;
        Ok([d_hi, -d_hi, d_hei, -d_hei - d_heiii, d_heiii])
    }

    /// The radiative du/dt (erg/g/s) of gas at `n_h` (cm^-3) and `t` (K)
    /// with the ionisation `sp` (not necessarily in equilibrium). Errors:
    /// n_H or T out of range.
    pub fn du_dt_with_species(&self, n_h: f64, t: f64, sp: &Species) -> Result<f64, CoolingError> {
        Self::check(n_h, t)?;
        let c = rates::coefficients(t);
        Ok(self.du_dt_unchecked(n_h, t, &rates::cooling_coefficients(t, &c), sp))
    }

    fn du_dt_unchecked(
        &self,
        n_h: f64,
        t: f64,
        k: &rates::CoolingCoefficients,
        sp: &Species,
    ) -> f64 {
        let n_he = helium_ratio() * n_h;
        let dens = [
            sp.x_hi * n_h,
            sp.x_hii * n_h,
            sp.x_hei * n_he,
            sp.x_heii * n_he,
            sp.x_heiii * n_he,
            sp.x_e() * n_h,
        ];
        let (cooling, heating) = self.radiative(n_h, t, k, &dens);
        let rho = n_h * M_H / HYDROGEN_FRACTION;
        (heating - cooling) / rho
    }

    /// One backward-Euler step of length `h` (s) of the species `sp` of
    /// gas at `n_h` (cm^-3) and fixed `t` (K), at the electron density of
    /// `sp` (module doc). Errors: n_H or T out of range, h negative.
    pub fn advance_species(
        &self,
        n_h: f64,
        t: f64,
        sp: &Species,
        h: f64,
    ) -> Result<Species, CoolingError> {
        Self::check(n_h, t)?;
        if !(h.is_finite() && h >= 0.0) {
            return Err(CoolingError::BadInput {
                name: "h (s)",
                value: h,
                reason: "must be finite and >= 0",
            });
        }
        Ok(self.species_step(n_h, &rates::coefficients(t), sp, h))
    }

    fn species_step(&self, n_h: f64, c: &rates::Coefficients, sp: &Species, h: f64) -> Species {
        let r = self.level_rates(n_h, c, sp);
        let dh = 1.0 + h * (r.a + r.b);
        let x_hi = (sp.x_hi + h * r.a * (sp.x_hi + sp.x_hii)) / dh;
        let x_hii = (sp.x_hii + h * r.b * (sp.x_hi + sp.x_hii)) / dh;
        // Helium: x0 = HeI, x1 = HeII, x2 = HeIII. From the first and third
        // rows x0' = (x0 + h r1 x1') / (1 + h i1), x2' = (x2 + h i2 x1') /
        // (1 + h r2); the second then gives x1' as sums of positive terms.
        let (d0, d2) = (1.0 + h * r.i1, 1.0 + h * r.r2);
        let x1 = (sp.x_heii + h * r.i1 * sp.x_hei / d0 + h * r.r2 * sp.x_heiii / d2)
            / (1.0 + h * r.r1 / d0 + h * r.i2 / d2);
        let x0 = (sp.x_hei + h * r.r1 * x1) / d0;
        let x2 = (sp.x_heiii + h * r.i2 * x1) / d2;
        Species {
            x_hi,
            x_hii,
            x_hei: x0,
            x_heii: x1,
            x_heiii: x2,
        }
        .normalised()
    }
}

/// Options of [`integrate_energy_species`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NonEqOptions {
    /// Temperature floor (K; GASOLINE's `dCoolingTmin`, default 10).
    pub t_floor: f64,
    /// Largest local error of a substep (one step of h against two of
    /// h/2), relative to u and to max(x, [`SPECIES_FLOOR`]) for each
    /// fraction x (default 1e-3).
    pub rel_tol: f64,
    /// Largest change of any fraction x in one substep, relative to
    /// max(x, [`SPECIES_FLOOR`]) (default 0.2).
    pub max_species_change: f64,
    /// Largest relative change of u in one substep, beyond the exact
    /// expansion factor (default 0.2).
    pub max_energy_change: f64,
    /// Most substeps in one step before giving up (default 100000).
    pub max_substeps: usize,
}

impl Default for NonEqOptions {
    fn default() -> Self {
        NonEqOptions {
            t_floor: 10.0,
            rel_tol: 1e-3,
            max_species_change: 0.2,
            max_energy_change: 0.2,
            max_substeps: 100_000,
        }
    }
}

/// The result of [`integrate_energy_species`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NonEqIntegrated {
    /// Specific internal energy at the end of the step (erg/g).
    pub u: f64,
    /// Its temperature (K), with the end's ionisation.
    pub temperature: f64,
    /// The ionisation at the end of the step.
    pub species: Species,
    /// Accepted substeps.
    pub substeps: usize,
}

/// Integrate the specific internal energy `u0` (erg/g) and the ionisation
/// `sp0` of gas at fixed hydrogen density `n_h` (cm^-3) over `dt` (s),
/// with the external `du_dt_ext` (erg/g/s, constant over the step), the
/// linear loss `-decay_rate u` (1/s, >= 0: the Hubble expansion's
/// `3 (gamma - 1) H`), the radiative rates and the photoionisation of
/// `cooling`, never below the floor `opts.t_floor` (module doc). Errors:
/// bad input (a `sp0` that is not a state: [`Species::validate`]), a
/// temperature leaving the rate fits' range, too many substeps.
#[allow(clippy::too_many_arguments)]
pub fn integrate_energy_species(
    cooling: &Cooling,
    n_h: f64,
    u0: f64,
    sp0: &Species,
    du_dt_ext: f64,
    decay_rate: f64,
    dt: f64,
    opts: &NonEqOptions,
) -> Result<NonEqIntegrated, CoolingError> {
    check_step(u0, du_dt_ext, decay_rate, dt)?;
    for (name, v) in [
        ("rel_tol", opts.rel_tol),
        ("max_species_change", opts.max_species_change),
        ("max_energy_change", opts.max_energy_change),
    ] {
        if !(v > 0.0 && v.is_finite()) {
            return Err(bad(name, v, "must be finite and > 0"));
        }
    }
    Cooling::check(n_h, opts.t_floor)?;
    sp0.validate()?;
    // The rates from the table in ln T (module doc).
    let table = rates::RateTable::get();
    let temperature = |u: f64, sp: &Species| -> Result<f64, CoolingError> {
        let t = sp.temperature(u);
        if t.is_nan() || t > T_MAX {
            return Err(bad(
                "temperature (K)",
                t,
                "must be within the rate fits' range, 1 K to 1e9 K",
            ));
        }
        Ok(t.max(T_MIN))
    };
    let energy_step = |u_start: f64, sp: &Species, h: f64| -> Result<f64, CoolingError> {
        let u_start = u_start * (-decay_rate * h).exp();
        backward_euler_energy(
            |u| {
                let t = temperature(u, sp)?;
                let r = cooling.du_dt_unchecked(n_h, t, &table.at(t).1, sp) + du_dt_ext;
                Ok(u - u_start - h * r)
            },
            BackwardEuler {
                u_start,
                u_floor: sp.energy(opts.t_floor),
                h,
                du_dt_ext,
                n_h,
                what: [
                    "backward Euler bracket (non-equilibrium)",
                    "backward Euler (non-equilibrium)",
                ],
            },
        )
    };
    // One split backward-Euler substep of length h from (u, sp).
    let split = |u: f64, sp: &Species, h: f64| -> Result<(f64, Species), CoolingError> {
        let c = table.at(temperature(u, sp)?).0;
        let sp1 = cooling.species_step(n_h, &c, sp, h);
        Ok((energy_step(u, &sp1, h)?, sp1))
    };
    let mut sp = *sp0;
    let mut u = u0.max(sp.energy(opts.t_floor));
    let mut t = 0.0;
    let mut h = dt;
    let mut substeps = 0;
    while t < dt {
        h = h.min(dt - t);
        let (u_full, sp_full) = split(u, &sp, h)?;
        let (u_mid, sp_mid) = split(u, &sp, 0.5 * h)?;
        let (u_half, sp_half) = split(u_mid, &sp_mid, 0.5 * h)?;
        // Relative differences of the fractions, each against
        // max(x, SPECIES_FLOOR).
        let rel = |a: &Species, b: &Species| {
            a.to_array()
                .iter()
                .zip(b.to_array())
                .map(|(x, y)| (y - x).abs() / x.max(y).max(SPECIES_FLOOR))
                .fold(0.0, f64::max)
        };
        let err = rel(&sp_full, &sp_half).max((u_half - u_full).abs() / u);
        let decayed = u * (-decay_rate * h).exp();
        let d_species = rel(&sp, &sp_half);
        let d_energy = (u_half - decayed).abs() / decayed;
        let hard = err > opts.rel_tol
            || d_species > opts.max_species_change
            || d_energy > opts.max_energy_change;
        if hard && h > 1e-12 * dt {
            h *= 0.5;
            continue;
        }
        // Richardson: 2 x(h/2) - x(h), second order; the fractions
        // clamped at zero and renormalised, u at the floor.
        let mut x = [0.0; 5];
        for (k, (a, b)) in sp_half
            .to_array()
            .iter()
            .zip(sp_full.to_array())
            .enumerate()
        {
            x[k] = (2.0 * a - b).clamp(0.0, 1.0);
        }
        sp = Species::from_array(x).normalised();
        u = (2.0 * u_half - u_full).max(sp.energy(opts.t_floor));
        t += h;
        substeps += 1;
        if substeps > opts.max_substeps {
            return Err(CoolingError::NoConvergence {
                what: "stiff energy and species integration",
                n_h,
                value: format!("more than {} substeps", opts.max_substeps),
            });
        }
        if err < 0.25 * opts.rel_tol
            && d_species < 0.5 * opts.max_species_change
            && d_energy < 0.5 * opts.max_energy_change
        {
            h *= 2.0;
        }
    }
    Ok(NonEqIntegrated {
        u,
        temperature: temperature(u, &sp)?,
        species: sp,
        substeps,
    })
}

#[cfg(test)]
mod tests;
