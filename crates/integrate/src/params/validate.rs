//! Validation: every value against its range in the metadata table, then
//! the rules between values (periodic gravity needs a cubic box, gravity
//! stepping needs gravity, a comoving run needs `H0 > 0`, a final redshift
//! needs a comoving run, cooling needs the unit system and the adiabatic
//! model). Both readers and [`Params::validate`] end here.

use super::Params;
use super::error::{Location, ParamError};
use super::meta::{META, ParamMeta, meta};

/// The first rule a set of values breaks, blamed on one parameter.
pub(super) enum Violation {
    Range {
        meta: &'static ParamMeta,
        value: String,
        range: String,
    },
    Rule {
        meta: &'static ParamMeta,
        message: String,
    },
}

impl Violation {
    pub(super) fn meta(&self) -> &'static ParamMeta {
        match self {
            Violation::Range { meta, .. } | Violation::Rule { meta, .. } => meta,
        }
    }

    pub(super) fn into_error(self, at: Location, key: String) -> ParamError {
        match self {
            Violation::Range { value, range, .. } => ParamError::OutOfRange {
                at,
                key,
                value,
                range,
            },
            Violation::Rule { message, .. } => ParamError::Invalid { at, key, message },
        }
    }
}

fn rule(table: &str, name: &str, message: String) -> Violation {
    // The table is static and every rule names an existing field, which
    // the unit tests of each rule exercise.
    let meta = meta(table, name).unwrap_or(&META[0]);
    Violation::Rule { meta, message }
}

pub(super) fn first_violation(p: &Params) -> Option<Violation> {
    for m in META {
        if let Err((value, range)) = m.check(p) {
            return Some(Violation::Range {
                meta: m,
                value,
                range,
            });
        }
    }
    if p.run.mass_unit_msun.is_some() != p.run.length_unit_kpc.is_some() {
        let (name, other) = if p.run.mass_unit_msun.is_some() {
            ("mass_unit_msun", "length_unit_kpc")
        } else {
            ("length_unit_kpc", "mass_unit_msun")
        };
        return Some(rule(
            "run",
            name,
            format!("a unit system needs run.{other} too (G = 1 fixes the time unit)"),
        ));
    }
    if let Some(b) = p.gas.periodic_box {
        if p.gravity.periodic.is_some() {
            return Some(rule(
                "gas",
                "periodic_box",
                "give either gravity.periodic (a cubic box) or gas.periodic_box, not both"
                    .to_string(),
            ));
        }
        if p.gravity.enabled {
            return Some(rule(
                "gas",
                "periodic_box",
                format!(
                    "the periodic box {} x {} x {} is for SPH only: benzine's periodic \
                     gravity supports cubic boxes only (set gravity.periodic for a cube, \
                     or gravity.enabled = false)",
                    b[0], b[1], b[2]
                ),
            ));
        }
    }
    if p.gravity.walk == benzine_tree::gravity::Walk::CellCell {
        if let Some(l) = p.gravity.periodic {
            return Some(rule(
                "gravity",
                "walk",
                format!(
                    "\"fmm\" has open boundaries only, and gravity.periodic is {l}: use \
                     \"particle_cell\" for periodic boxes"
                ),
            ));
        }
        if let Some(x) = p.gravity.rel_tol
            && x > 0.0
        {
            return Some(rule(
                "gravity",
                "walk",
                format!(
                    "\"fmm\" has no relative opening criterion, and gravity.rel_tol is {x}: \
                     set it to 0 or use \"particle_cell\""
                ),
            ));
        }
        if p.run.ranks > 1 {
            return Some(rule(
                "gravity",
                "walk",
                format!(
                    "\"fmm\" runs on one rank, and run.ranks is {}: use \"particle_cell\" \
                     with several ranks",
                    p.run.ranks
                ),
            ));
        }
    }
    if p.gas.step_limiter > 0.0 && p.gas.step_limiter < 1.0 {
        return Some(rule(
            "gas",
            "step_limiter",
            format!(
                "{} would force every particle's step below its neighbours': use 0 (no \
                 limiter) or a factor >= 1 (4 is Saitoh & Makino's)",
                p.gas.step_limiter
            ),
        ));
    }
    if p.gas.fast_gas > 1.0 {
        return Some(rule(
            "gas",
            "fast_gas",
            format!("{} is not a fraction of the gas (0 to 1)", p.gas.fast_gas),
        ));
    }
    if p.gas.cooling && p.run.units().is_none() {
        return Some(rule(
            "gas",
            "cooling",
            "needs physical units: set run.mass_unit_msun and run.length_unit_kpc \
             (GASOLINE dMsolUnit and dKpcUnit)"
                .to_string(),
        ));
    }
    if p.gas.cooling && p.gas.model != benzine_sph::GasModel::Adiabatic {
        return Some(rule(
            "gas",
            "cooling",
            "needs gas.model = \"adiabatic\": isothermal gas keeps its u".to_string(),
        ));
    }
    if p.gas.non_equilibrium && !p.gas.cooling {
        return Some(rule(
            "gas",
            "cooling_ionisation",
            "\"non_equilibrium\" needs gas.cooling = true".to_string(),
        ));
    }
    if p.gas.metal_cooling && !p.gas.cooling {
        return Some(rule(
            "gas",
            "metal_cooling",
            "needs gas.cooling = true".to_string(),
        ));
    }
    if p.gas.metal_cooling
        && p.gas.uv_background
        && p.gas.uv_table == benzine_sph::cooling::UvBackground::FaucherGiguere2011
    {
        return Some(rule(
            "gas",
            "metal_cooling",
            "has no Cloudy metal table for gas.uv_table = \"fg2011\": use \"hm2012\" or \
             gas.uv_background = false"
                .to_string(),
        ));
    }
    if p.run.grav_step && !p.gravity.enabled {
        return Some(rule(
            "run",
            "grav_step",
            "needs gravity.enabled = true: the step comes from the gravity walk".to_string(),
        ));
    }
    if p.cosmology.comoving && p.cosmology.hubble0 <= 0.0 {
        return Some(rule(
            "cosmology",
            "hubble0",
            format!(
                "a comoving run needs a Hubble constant > 0 (it is {})",
                p.cosmology.hubble0
            ),
        ));
    }
    if p.analysis.enabled && p.gravity.periodic.is_none() {
        return Some(rule(
            "analysis",
            "enabled",
            "needs a periodic box (gravity.periodic): halos and the power spectrum wrap \
             around it"
                .to_string(),
        ));
    }
    if p.cosmology.redshift_final.is_some() && !p.cosmology.comoving {
        return Some(rule(
            "cosmology",
            "redshift_final",
            "needs cosmology.comoving = true".to_string(),
        ));
    }
    None
}
