//! `benzine.fof` and `benzine.power_spectrum` over `benzine_analysis`:
//! friends-of-friends group ids per particle, and the CIC power spectrum
//! with the window deconvolved.

use benzine_analysis::fof::FofOptions;
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{rows3, values, values_out};
use crate::errors::{analysis_error, parameter_error};
use crate::threads::run_detached;

/// Group id per particle (-1 for none). The Python wrapper `benzine.fof`
/// documents the arguments.
#[pyfunction]
#[pyo3(signature = (pos, box_size, linking_length, min_members, periodic, threads))]
pub fn fof<'py>(
    py: Python<'py>,
    pos: PyReadonlyArray2<'py, f64>,
    box_size: f64,
    linking_length: f64,
    min_members: i64,
    periodic: bool,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyArray1<i64>>> {
    let min_members = usize::try_from(min_members).map_err(|_| {
        parameter_error(
            py,
            format!("parameter min_members = {min_members} is out of range: a group has at least one member"),
        )
    })?;
    let pos = rows3(py, "pos", &pos)?;
    let n = pos.len();
    let opts = FofOptions {
        b: linking_length,
        mean_spacing: Some(box_size / (n.max(1) as f64).cbrt()),
        periodic: periodic.then_some(box_size),
        min_members,
    };
    if !(box_size.is_finite() && box_size > 0.0) {
        return Err(parameter_error(
            py,
            format!(
                "parameter box = {box_size} is out of range: the box side must be positive and finite"
            ),
        ));
    }
    let mass = vec![1.0; n];
    let r = run_detached(py, threads, || {
        benzine_analysis::fof::fof(&pos, &mass, None, &opts)
    })?
    .map_err(|e| analysis_error(py, &e))?;
    Ok(values_out(py, r.group))
}

/// `(k, P, n_modes, shot_noise)`. The Python wrapper
/// `benzine.power_spectrum` documents the arguments.
#[pyfunction]
#[pyo3(signature = (pos, mass, box_size, n_grid, threads, interlace = false))]
#[allow(clippy::type_complexity)]
pub fn power_spectrum<'py>(
    py: Python<'py>,
    pos: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    box_size: f64,
    n_grid: i64,
    threads: Option<i64>,
    interlace: bool,
) -> PyResult<(
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyArray1<u64>>,
    f64,
)> {
    let n_grid = usize::try_from(n_grid).map_err(|_| {
        parameter_error(
            py,
            format!("parameter n_grid = {n_grid} is out of range: the grid needs 2 to 1024 cells per axis"),
        )
    })?;
    let pos = rows3(py, "pos", &pos)?;
    let mass = values(py, "mass", pos.len(), &mass)?;
    let r = run_detached(py, threads, || {
        if interlace {
            benzine_analysis::power::power_spectrum_interlaced(&pos, &mass, box_size, n_grid)
        } else {
            benzine_analysis::power::power_spectrum(&pos, &mass, box_size, n_grid)
        }
    })?
    .map_err(|e| analysis_error(py, &e))?;
    Ok((
        values_out(py, r.k),
        values_out(py, r.p),
        values_out(py, r.n_modes),
        r.shot_noise,
    ))
}
