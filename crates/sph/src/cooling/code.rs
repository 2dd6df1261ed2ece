//! The cooling of one gas particle in a simulation's code units: the
//! conversions between code units and the cgs of [`super::Cooling`], and
//! the per-particle calls a step driver makes ([`cool_particle`],
//! [`particle_state`]).
//!
//! The caller gives the physical density (in comoving runs the comoving
//! density over a^3), the physical specific internal energy, the external
//! du/dt (compression work, viscous heating and diffusion, held fixed over
//! the step, as GASOLINE's `CoolIntegrateEnergyCode` holds its
//! `ExternalHeating`) and the step in code time. The hydrogen number
//! density is n_H = X rho / m_H with X = [`HYDROGEN_FRACTION`].

use super::noneq::{NonEqOptions, Species, integrate_energy_species};
use super::solver::{StiffOptions, integrate_energy};
use super::{Cooling, CoolingError, HYDROGEN_FRACTION, Ionisation, M_H, UvBackground};

/// The cgs values of the code units a particle's quantities are in.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CodeUnits {
    /// One code density in g/cm^3.
    pub density_g_cm3: f64,
    /// One code specific energy (velocity^2) in erg/g.
    pub energy_erg_g: f64,
    /// One code time in s.
    pub time_s: f64,
}

impl CodeUnits {
    /// The units of a system with code mass `mass_g` (g), length
    /// `length_cm` (cm, physical) and time `time_s` (s).
    #[must_use]
    pub fn from_mass_length_time(mass_g: f64, length_cm: f64, time_s: f64) -> CodeUnits {
        let v = length_cm / time_s;
        CodeUnits {
            density_g_cm3: mass_g / length_cm.powi(3),
            energy_erg_g: v * v,
            time_s,
        }
    }

    /// The hydrogen number density (cm^-3) of gas of physical code density
    /// `rho`.
    #[must_use]
    pub fn n_h(&self, rho: f64) -> f64 {
        HYDROGEN_FRACTION * rho * self.density_g_cm3 / M_H
    }
}

/// The cooling at redshift `z` in a run with the UV background `uvb`:
/// above the background's table (z 15.1 for HM2012, 10.6 for FG2011) the
/// background is not yet on and only collisional processes and Compton
/// cooling act.
pub fn cooling_at(z: f64, uvb: Option<UvBackground>) -> Result<Cooling, CoolingError> {
    let uvb = match uvb {
        Some(b) => {
            let t = b.table()?;
            (z <= t.z[t.z.len() - 1]).then_some(b)
        }
        None => None,
    };
    Cooling::new(z, uvb)
}

/// The end of one particle's step: its code internal energy and the
/// temperature (K).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct CooledParticle {
    /// Specific internal energy at the end of the step (physical, code
    /// units).
    pub u: f64,
    /// Its temperature (K).
    pub temperature: f64,
    /// The solver's accepted substeps.
    pub substeps: usize,
}

/// Integrate one gas particle's physical specific internal energy `u`
/// (code units) over `dt` (code time) at the fixed physical code density
/// `rho`, with the external rate `du_dt_ext` (code energy per code time)
/// held fixed, the linear loss `-decay_rate u` (`decay_rate` per code
/// time: the Hubble expansion's `3 (gamma - 1) H`, 0 in physical runs),
/// radiative cooling and heating from `cooling`, and the floor
/// `opts.t_floor`: [`integrate_energy`] in cgs.
#[allow(clippy::too_many_arguments)]
pub fn cool_particle(
    cooling: &Cooling,
    units: &CodeUnits,
    rho: f64,
    u: f64,
    du_dt_ext: f64,
    decay_rate: f64,
    dt: f64,
    opts: &StiffOptions,
) -> Result<CooledParticle, CoolingError> {
    let e = units.energy_erg_g;
    let r = integrate_energy(
        cooling,
        units.n_h(rho),
        u * e,
        du_dt_ext * e / units.time_s,
        decay_rate / units.time_s,
        dt * units.time_s,
        opts,
    )?;
    Ok(CooledParticle {
        u: r.u / e,
        temperature: r.temperature,
        substeps: r.substeps,
    })
}

/// The ionisation a particle starts with out of equilibrium: the
/// equilibrium at its physical code density `rho` and specific internal
/// energy `u` (code units; below the floor `t_floor`, K, at the floor).
pub fn initial_species(
    cooling: &Cooling,
    units: &CodeUnits,
    rho: f64,
    u: f64,
    t_floor: f64,
) -> Result<Species, CoolingError> {
    let n_h = units.n_h(rho);
    let u = (u * units.energy_erg_g).max(cooling.energy(n_h, t_floor)?);
    let t = cooling.temperature(n_h, u)?;
    Ok(Species::from_ionisation(&cooling.equilibrium(n_h, t)?))
}

/// [`cool_particle`] with the ionisation carried out of equilibrium:
/// integrate the particle's `u` and its species `ions` (`[x_HI, x_HII,
/// x_HeI, x_HeII, x_HeIII]`) together over `dt` ([`integrate_energy_species`]
/// in cgs). Returns the particle's end and its new species.
#[allow(clippy::too_many_arguments)]
pub fn cool_particle_species(
    cooling: &Cooling,
    units: &CodeUnits,
    rho: f64,
    u: f64,
    ions: &Species,
    du_dt_ext: f64,
    decay_rate: f64,
    dt: f64,
    opts: &NonEqOptions,
) -> Result<(CooledParticle, Species), CoolingError> {
    let e = units.energy_erg_g;
    let r = integrate_energy_species(
        cooling,
        units.n_h(rho),
        u * e,
        ions,
        du_dt_ext * e / units.time_s,
        decay_rate / units.time_s,
        dt * units.time_s,
        opts,
    )?;
    Ok((
        CooledParticle {
            u: r.u / e,
            temperature: r.temperature,
            substeps: r.substeps,
        },
        r.species,
    ))
}

/// The temperature (K) and equilibrium ionisation of gas of physical code
/// density `rho` and specific internal energy `u` (code units), for
/// snapshots.
pub fn particle_state(
    cooling: &Cooling,
    units: &CodeUnits,
    rho: f64,
    u: f64,
) -> Result<(f64, Ionisation), CoolingError> {
    let n_h = units.n_h(rho);
    let t = cooling.temperature(n_h, u * units.energy_erg_g)?;
    Ok((t, cooling.equilibrium(n_h, t)?))
}

/// The code specific internal energy of gas of physical code density `rho`
/// at temperature `t` (K), with the equilibrium mean molecular weight.
pub fn particle_energy(
    cooling: &Cooling,
    units: &CodeUnits,
    rho: f64,
    t: f64,
) -> Result<f64, CoolingError> {
    Ok(cooling.energy(units.n_h(rho), t)? / units.energy_erg_g)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The code-unit call is the cgs call with the units multiplied out.
    #[test]
    fn code_units_are_the_cgs_call() {
        let units = CodeUnits::from_mass_length_time(2e43, 3.0856e21, 4.7e14);
        let c = Cooling::new(0.0, None).unwrap();
        let rho = 1.0 / (units.n_h(1.0)); // n_H = 1 cm^-3
        assert!((units.n_h(rho) - 1.0).abs() < 1e-14);
        let u = particle_energy(&c, &units, rho, 1e6).unwrap();
        let opts = StiffOptions::default();
        let a = cool_particle(&c, &units, rho, u, 0.0, 0.0, 1e-3, &opts).unwrap();
        let b = integrate_energy(
            &c,
            units.n_h(rho),
            u * units.energy_erg_g,
            0.0,
            0.0,
            1e-3 * units.time_s,
            &opts,
        )
        .unwrap();
        assert_eq!(a.u, b.u / units.energy_erg_g);
        assert!(a.u < u);
        let (t, ion) = particle_state(&c, &units, rho, a.u).unwrap();
        assert!((t - a.temperature).abs() < 1e-9 * t);
        assert!(ion.x_hi >= 0.0 && ion.x_hi <= 1.0);
    }

    /// The energy of the rate fits' lowest temperature, 1 K (a floor there),
    /// and an ulp below it, are 1 K, not out of range.
    #[test]
    fn the_energy_of_one_kelvin_is_one_kelvin() {
        let c = Cooling::new(10.0, None).unwrap();
        let u = c.energy(1e-4, 1.0).unwrap();
        for v in [u, u * (1.0 - 1e-15), u * (1.0 + 1e-15)] {
            let t = c.temperature(1e-4, v).unwrap();
            assert!((t - 1.0).abs() < 1e-12, "{t}");
        }
        assert!(c.temperature(1e-4, 0.9 * u).is_err());
    }
}
