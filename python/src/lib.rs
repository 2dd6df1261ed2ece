//! benzine's Python extension module, `benzine._benzine`.
//!
//! This crate is the thin layer between numpy arrays and the Rust crates:
//! it reads arrays in place where their layout allows (`arrays`), runs
//! the compute with the interpreter detached on a rayon pool of the
//! requested size (`threads`), and turns Rust errors into the Python
//! exceptions of `benzine._errors` (`errors`). The public API, with its
//! argument checks, dtype conversions and docstrings, is the pure-Python
//! package `benzine` (python/benzine/), which calls these functions; their
//! signatures are private and may change with it.
//!
//! Invariants: no function here changes a number the Rust crates compute
//! (results are the CLI's, bit for bit); no bad input panics (every array
//! length is checked before the crates, whose own checks name the
//! particle, run).
//!
//! Whole runs (`benzine.Simulation` over `benzine_integrate`) are the
//! `#[pyclass]` of `simulation`, which uses the same three helpers.

#![warn(missing_docs)]

mod analysis;
mod arrays;
mod cooling;
mod cosmo;
mod errors;
mod gravity;
mod hdf5;
mod neighbours;
mod plummer;
mod shapes;
mod simulation;
mod sph;
mod threads;
mod tipsy;

use pyo3::prelude::*;

/// The extension module.
#[pymodule]
fn _benzine(m: &Bound<'_, PyModule>) -> PyResult<()> {
    m.add("__version__", env!("CARGO_PKG_VERSION"))?;
    m.add("MAX_THREADS", threads::MAX_THREADS)?;
    m.add_function(wrap_pyfunction!(gravity::gravity, m)?)?;
    m.add_function(wrap_pyfunction!(gravity::direct_gravity, m)?)?;
    m.add_function(wrap_pyfunction!(gravity::release_memory, m)?)?;
    m.add_function(wrap_pyfunction!(neighbours::neighbours, m)?)?;
    m.add_function(wrap_pyfunction!(sph::sph_density, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::fof, m)?)?;
    m.add_function(wrap_pyfunction!(analysis::power_spectrum, m)?)?;
    m.add_function(wrap_pyfunction!(cooling::cooling_equilibrium, m)?)?;
    m.add_function(wrap_pyfunction!(cooling::equilibrium_temperature, m)?)?;
    m.add_function(wrap_pyfunction!(tipsy::read_tipsy, m)?)?;
    m.add_function(wrap_pyfunction!(tipsy::write_tipsy, m)?)?;
    m.add_function(wrap_pyfunction!(plummer::plummer, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::hernquist, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::glass, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::evrard, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::sod, m)?)?;
    m.add_function(wrap_pyfunction!(shapes::sedov, m)?)?;
    m.add("HDF5", benzine_io::gadget_hdf5::ENABLED)?;
    m.add_function(wrap_pyfunction!(hdf5::is_hdf5, m)?)?;
    m.add_function(wrap_pyfunction!(hdf5::gasoline_units, m)?)?;
    m.add_function(wrap_pyfunction!(hdf5::read_hdf5, m)?)?;
    m.add_function(wrap_pyfunction!(hdf5::write_hdf5, m)?)?;
    m.add_function(wrap_pyfunction!(cosmo::cosmological_ic, m)?)?;
    m.add_function(wrap_pyfunction!(cosmo::linear_power, m)?)?;
    m.add_function(wrap_pyfunction!(cosmo::growth_factor, m)?)?;
    m.add_function(wrap_pyfunction!(default_threads, m)?)?;
    m.add_class::<simulation::PySimulation>()?;
    Ok(())
}

/// The number of threads a call with `threads=None` uses (rayon's global
/// pool: every core, or `RAYON_NUM_THREADS`).
#[pyfunction]
fn default_threads(py: Python<'_>) -> PyResult<usize> {
    threads::thread_count(py, None)
}
