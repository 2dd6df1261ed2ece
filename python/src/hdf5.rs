//! `benzine.read_snapshot` and `benzine.write_snapshot` for HDF5 over
//! [`benzine_io::gadget_hdf5`]: the same dict of arrays as for Tipsy
//! (see [`crate::tipsy`]), plus the header and the unit system.
//!
//! Built with the crate's cargo feature `hdf5` (benzine-io's, which needs
//! the system HDF5 library); without it `HDF5` is false, the Python
//! wrapper says how to build with it, and these functions return
//! benzine-io's "built without HDF5" error.

use std::path::PathBuf;

use benzine_io::gadget_hdf5::{Hdf5WriteOptions, SnapshotHeader};
use benzine_io::units::Units;
use numpy::{PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::{Direction, io_error, parameter_error};
use crate::threads::run_detached;
use crate::tipsy::{StoreArrays, particles_dict, store_from_arrays, temperature_units};

/// Whether `path` (or the first file of the set it is the base name of)
/// starts with the HDF5 signature (at byte 0 or a user block offset), as
/// benzine's readers detect it.
#[pyfunction]
pub fn is_hdf5(path: PathBuf) -> bool {
    benzine_io::gadget_hdf5::is_hdf5(path)
}

/// GASOLINE's unit system (`dMsolUnit` solar masses, `dKpcUnit` kpc,
/// G = 1) in cgs: `(mass_g, length_cm, time_s)`.
#[pyfunction]
pub fn gasoline_units(py: Python<'_>, msol: f64, kpc: f64) -> PyResult<(f64, f64, f64)> {
    let u = Units::gasoline(msol, kpc);
    if !(msol > 0.0 && kpc > 0.0 && u.is_valid()) {
        return Err(parameter_error(
            py,
            format!(
                "options mass_unit_msun = {msol}, length_unit_kpc = {kpc} are out of range: \
                 both must be positive and finite"
            ),
        ));
    }
    Ok((u.mass_g, u.length_cm, u.time_s))
}

/// Read a benzine HDF5 snapshot into a dict of arrays, with the header
/// (`comoving`, `box_size`, `omega0`, `omega_lambda`, `hubble_param`),
/// `units` (`(mass_g, length_cm, time_s)` or None) and `parameters`; a
/// multi-file set whole (any file of it, or its base name).
#[pyfunction]
pub fn read_hdf5<'py>(py: Python<'py>, path: PathBuf) -> PyResult<Bound<'py, PyDict>> {
    let snap = run_detached(py, None, || {
        benzine_io::gadget_hdf5::read_hdf5_snapshot(&path)
    })?
    .map_err(|e| io_error(py, &e, Direction::Read))?;
    let h = snap.header;
    let d = particles_dict(py, snap.particles, h.time, snap.stars)?;
    let header = PyDict::new(py);
    header.set_item("comoving", h.comoving)?;
    header.set_item("box_size", h.box_size)?;
    header.set_item("omega0", h.omega0)?;
    header.set_item("omega_lambda", h.omega_lambda)?;
    header.set_item("hubble_param", h.hubble_param)?;
    header.set_item(
        "units",
        snap.units.map(|u| (u.mass_g, u.length_cm, u.time_s)),
    )?;
    header.set_item("parameters", snap.parameters)?;
    d.set_item("header", header)?;
    Ok(d)
}

/// Write a benzine HDF5 snapshot from arrays; the Python wrapper
/// `benzine.write_snapshot` documents the arguments.
#[pyfunction]
#[pyo3(signature = (path, time, pos, vel, mass, eps, pot, kind, id, rho, u, h, metals, tform, comoving, box_size, omega0, omega_lambda, hubble_param, units, compression, gas_const, mean_molecular_weight, gamma, parameters))]
#[allow(clippy::too_many_arguments)]
pub fn write_hdf5<'py>(
    py: Python<'py>,
    path: PathBuf,
    time: f64,
    pos: PyReadonlyArray2<'py, f64>,
    vel: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    eps: PyReadonlyArray1<'py, f64>,
    pot: PyReadonlyArray1<'py, f64>,
    kind: PyReadonlyArray1<'py, u8>,
    id: Option<PyReadonlyArray1<'py, u64>>,
    rho: Option<PyReadonlyArray1<'py, f64>>,
    u: Option<PyReadonlyArray1<'py, f64>>,
    h: Option<PyReadonlyArray1<'py, f64>>,
    metals: Option<PyReadonlyArray1<'py, f64>>,
    tform: Option<PyReadonlyArray1<'py, f64>>,
    comoving: bool,
    box_size: f64,
    omega0: f64,
    omega_lambda: f64,
    hubble_param: f64,
    units: Option<(f64, f64, f64)>,
    compression: i64,
    gas_const: f64,
    mean_molecular_weight: f64,
    gamma: f64,
    parameters: Vec<(String, String)>,
) -> PyResult<()> {
    let temperature = temperature_units(py, gas_const, mean_molecular_weight, gamma)?;
    let compression = u8::try_from(compression)
        .ok()
        .filter(|&c| c <= 9)
        .ok_or_else(|| {
            parameter_error(
                py,
                format!(
                    "option compression = {compression} is out of range: a gzip level from 0 \
                     (none) to 9"
                ),
            )
        })?;
    if comoving && !(time.is_finite() && time > 0.0) {
        return Err(parameter_error(
            py,
            format!(
                "option time = {time} is out of range: a comoving snapshot's time is the \
                 expansion factor, positive"
            ),
        ));
    }
    let (p, stars) = store_from_arrays(
        py,
        StoreArrays {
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
        },
    )?;
    let header = SnapshotHeader {
        time,
        comoving,
        box_size,
        omega0,
        omega_lambda,
        hubble_param,
    };
    let opts = Hdf5WriteOptions {
        units: units.map(|(mass_g, length_cm, time_s)| Units {
            mass_g,
            length_cm,
            time_s,
        }),
        temperature,
        compression,
        parameters: &parameters,
        stars: stars.as_ref(),
        gas_temperature: None,
        ion_fractions: None,
    };
    run_detached(py, None, || {
        benzine_io::gadget_hdf5::write_hdf5_snapshot(&path, &header, &p, &opts)
    })?
    .map_err(|e| io_error(py, &e, Direction::Write))
}
