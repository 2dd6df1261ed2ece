//! `benzine.read_tipsy` and `benzine.write_tipsy` over
//! [`benzine_io::tipsy`], and the dict of arrays a particle store becomes
//! in Python.
//!
//! A store becomes a dict with one array per field, every array indexed
//! by particle in the store's order (for Tipsy files: file order, gas,
//! dark, stars). Gas-only and star-only fields (`rho`, `u`, `h`, `tform`)
//! hold zero for the other kinds, as in the Rust store; `metals` merges
//! the gas and star metallicities (zero for dark matter).

use std::borrow::Cow;
use std::path::PathBuf;

use benzine_io::tipsy::{
    Endian, GasHsmooth, StarFields, TemperatureUnits, TipsyReadOptions, TipsyWriteOptions,
};
use benzine_particles::{Kind, Particles};
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{rows3, rows3_out, values, values_out};
use crate::errors::{Direction, input_error, io_error, parameter_error};
use crate::threads::run_detached;

/// The dict of arrays of store `p` with header time `time`, and the star
/// fields a Tipsy file had.
pub fn particles_dict<'py>(
    py: Python<'py>,
    p: Particles,
    time: f64,
    stars: Option<StarFields>,
) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("time", time)?;
    let kind: Vec<u8> = p.kind.iter().map(|&k| k as u8).collect();
    let has_gas = p.gas.is_some();
    let mut metals = (has_gas || stars.is_some()).then(|| vec![0.0; p.len()]);
    if let (Some(m), Some(g)) = (metals.as_mut(), p.gas.as_ref()) {
        for (i, &k) in p.kind.iter().enumerate() {
            if k == Kind::Gas {
                m[i] = g.metals[i];
            }
        }
    }
    if let (Some(m), Some(s)) = (metals.as_mut(), stars.as_ref()) {
        for (i, &k) in p.kind.iter().enumerate() {
            if k == Kind::Star {
                m[i] = s.metals[i];
            }
        }
    }
    d.set_item("pos", rows3_out(py, p.pos)?)?;
    d.set_item("vel", rows3_out(py, p.vel)?)?;
    d.set_item("mass", values_out(py, p.mass))?;
    d.set_item("eps", values_out(py, p.eps))?;
    d.set_item("pot", values_out(py, p.pot))?;
    d.set_item("id", values_out(py, p.id))?;
    d.set_item("kind", values_out(py, kind))?;
    if let Some(g) = p.gas {
        d.set_item("rho", values_out(py, g.rho))?;
        d.set_item("u", values_out(py, g.u))?;
        d.set_item("h", values_out(py, g.h))?;
    }
    if let Some(m) = metals {
        d.set_item("metals", values_out(py, m))?;
    }
    if let Some(s) = stars {
        d.set_item("tform", values_out(py, s.tform))?;
    }
    Ok(d)
}

/// Gas temperature conversion from the Python arguments.
pub fn temperature_units(
    py: Python<'_>,
    gas_const: f64,
    mean_molecular_weight: f64,
    gamma: f64,
) -> PyResult<TemperatureUnits> {
    for (name, v) in [
        ("gas_const", gas_const),
        ("mean_molecular_weight", mean_molecular_weight),
    ] {
        if !(v.is_finite() && v > 0.0) {
            return Err(parameter_error(
                py,
                format!("option {name} = {v} is out of range: must be positive and finite"),
            ));
        }
    }
    if !(gamma.is_finite() && gamma > 1.0) {
        return Err(parameter_error(
            py,
            format!("option gamma = {gamma} is out of range: must be finite and greater than 1"),
        ));
    }
    Ok(TemperatureUnits {
        gas_const,
        mean_molecular_weight,
        gamma,
    })
}

/// Read a Tipsy binary file into a dict of arrays (plus `"endian"`).
#[pyfunction]
#[pyo3(signature = (path, gas_softening, gas_const, mean_molecular_weight, gamma))]
pub fn read_tipsy<'py>(
    py: Python<'py>,
    path: PathBuf,
    gas_softening: Option<f64>,
    gas_const: f64,
    mean_molecular_weight: f64,
    gamma: f64,
) -> PyResult<Bound<'py, PyDict>> {
    let opts = TipsyReadOptions {
        gas_softening,
        temperature: temperature_units(py, gas_const, mean_molecular_weight, gamma)?,
    };
    let snap = run_detached(py, None, || benzine_io::tipsy::read_tipsy(&path, &opts))?
        .map_err(|e| io_error(py, &e, Direction::Read))?;
    let d = particles_dict(py, snap.particles, snap.time, snap.stars)?;
    d.set_item(
        "endian",
        match snap.endian {
            Endian::Big => "big",
            Endian::Little => "little",
        },
    )?;
    Ok(d)
}

/// An optional per-particle array, in place when contiguous.
fn optional<'a>(
    py: Python<'_>,
    name: &str,
    n: usize,
    a: &'a Option<PyReadonlyArray1<'_, f64>>,
) -> PyResult<Option<Cow<'a, [f64]>>> {
    a.as_ref().map(|a| values(py, name, n, a)).transpose()
}

/// The value of optional per-particle array `a` at `i` (zero if absent).
fn at(a: &Option<Cow<'_, [f64]>>, i: usize) -> f64 {
    a.as_ref().map_or(0.0, |v| v[i])
}

/// The per-particle arrays of a store, as the Python wrappers pass them.
pub struct StoreArrays<'py> {
    /// Particle ids; `None`: 0..N.
    pub id: Option<PyReadonlyArray1<'py, u64>>,
    /// Positions (N, 3).
    pub pos: PyReadonlyArray2<'py, f64>,
    /// Velocities (N, 3).
    pub vel: PyReadonlyArray2<'py, f64>,
    /// Masses.
    pub mass: PyReadonlyArray1<'py, f64>,
    /// Softenings.
    pub eps: PyReadonlyArray1<'py, f64>,
    /// Potentials.
    pub pot: PyReadonlyArray1<'py, f64>,
    /// Kind codes (0 dark, 1 gas, 2 star).
    pub kind: PyReadonlyArray1<'py, u8>,
    /// Gas densities (read for gas only).
    pub rho: Option<PyReadonlyArray1<'py, f64>>,
    /// Gas internal energies (gas only).
    pub u: Option<PyReadonlyArray1<'py, f64>>,
    /// Gas smoothing lengths (gas only).
    pub h: Option<PyReadonlyArray1<'py, f64>>,
    /// Metal fractions (gas and stars).
    pub metals: Option<PyReadonlyArray1<'py, f64>>,
    /// Stars' formation times (stars only).
    pub tform: Option<PyReadonlyArray1<'py, f64>>,
}

/// A store (and the star fields) from per-particle arrays, every length
/// checked against the positions'.
pub fn store_from_arrays(
    py: Python<'_>,
    a: StoreArrays<'_>,
) -> PyResult<(Particles, Option<StarFields>)> {
    let StoreArrays {
        id,
        pos,
        vel,
        mass,
        eps,
        pot,
        kind,
        rho,
        u,
        h,
        metals,
        tform,
    } = a;
    let pos = rows3(py, "pos", &pos)?;
    let n = pos.len();
    let vel = rows3(py, "vel", &vel)?;
    if vel.len() != n {
        return Err(input_error(
            py,
            format!("vel has {} rows, but there are {n} particles", vel.len()),
        ));
    }
    let mass = values(py, "mass", n, &mass)?;
    let eps = values(py, "eps", n, &eps)?;
    let pot = values(py, "pot", n, &pot)?;
    let kind_codes = values(py, "kind", n, &kind)?;
    let mut kinds = Vec::with_capacity(n);
    for (i, &c) in kind_codes.iter().enumerate() {
        kinds.push(Kind::from_code(c).ok_or_else(|| {
            input_error(
                py,
                format!("particle {i}: kind = {c} is not a particle kind (0 dark, 1 gas, 2 star)"),
            )
        })?);
    }
    let rho = optional(py, "rho", n, &rho)?;
    let u = optional(py, "u", n, &u)?;
    let h = optional(py, "h", n, &h)?;
    let metals = optional(py, "metals", n, &metals)?;
    let tform = optional(py, "tform", n, &tform)?;
    let ids = id.as_ref().map(|a| values(py, "id", n, a)).transpose()?;

    let mut p = Particles::with_capacity(n);
    for i in 0..n {
        p.push(
            kinds[i],
            ids.as_ref().map_or(i as u64, |v| v[i]),
            pos[i],
            vel[i],
            mass[i],
            eps[i],
        );
        p.pot[i] = pot[i];
        if kinds[i] == Kind::Gas
            && let Some(g) = p.gas.as_mut()
        {
            g.rho[i] = at(&rho, i);
            g.u[i] = at(&u, i);
            g.u_pred[i] = g.u[i];
            g.h[i] = at(&h, i);
            g.metals[i] = at(&metals, i);
            g.vel_pred[i] = vel[i];
        }
    }
    let stars = kinds.contains(&Kind::Star).then(|| StarFields {
        metals: (0..n)
            .map(|i| {
                if kinds[i] == Kind::Star {
                    at(&metals, i)
                } else {
                    0.0
                }
            })
            .collect(),
        tform: (0..n)
            .map(|i| {
                if kinds[i] == Kind::Star {
                    at(&tform, i)
                } else {
                    0.0
                }
            })
            .collect(),
    });
    Ok((p, stars))
}

/// Write a Tipsy binary file from arrays; the Python wrapper
/// `benzine.write_tipsy` documents the arguments.
#[pyfunction]
#[pyo3(signature = (path, time, pos, vel, mass, eps, pot, kind, rho, u, h, metals, tform, endian, gas_const, mean_molecular_weight, gamma, gas_hsmooth))]
#[allow(clippy::too_many_arguments)]
pub fn write_tipsy<'py>(
    py: Python<'py>,
    path: PathBuf,
    time: f64,
    pos: PyReadonlyArray2<'py, f64>,
    vel: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    eps: PyReadonlyArray1<'py, f64>,
    pot: PyReadonlyArray1<'py, f64>,
    kind: PyReadonlyArray1<'py, u8>,
    rho: Option<PyReadonlyArray1<'py, f64>>,
    u: Option<PyReadonlyArray1<'py, f64>>,
    h: Option<PyReadonlyArray1<'py, f64>>,
    metals: Option<PyReadonlyArray1<'py, f64>>,
    tform: Option<PyReadonlyArray1<'py, f64>>,
    endian: &str,
    gas_const: f64,
    mean_molecular_weight: f64,
    gamma: f64,
    gas_hsmooth: &str,
) -> PyResult<()> {
    let endian = match endian {
        "big" => Endian::Big,
        "little" => Endian::Little,
        other => {
            return Err(parameter_error(
                py,
                format!("option endian = {other:?} is out of range: must be \"big\" or \"little\""),
            ));
        }
    };
    let gas_hsmooth = match gas_hsmooth {
        "softening" => GasHsmooth::Softening,
        "smoothing_length" => GasHsmooth::SmoothingLength,
        other => {
            return Err(parameter_error(
                py,
                format!(
                    "option gas_hsmooth = {other:?} is out of range: must be \"softening\" or \"smoothing_length\""
                ),
            ));
        }
    };
    let temperature = temperature_units(py, gas_const, mean_molecular_weight, gamma)?;
    let (p, stars) = store_from_arrays(
        py,
        StoreArrays {
            id: None,
            pos,
            vel,
            mass,
            eps,
            pot,
            kind,
            rho,
            u,
            h,
            metals,
            tform,
        },
    )?;
    let opts = TipsyWriteOptions {
        endian,
        temperature,
        gas_hsmooth,
        stars: stars.as_ref(),
        gas_temperature: None,
    };
    run_detached(py, None, || {
        benzine_io::tipsy::write_tipsy(&path, time, &p, &opts)
    })?
    .map_err(|e| io_error(py, &e, Direction::Write))
}
