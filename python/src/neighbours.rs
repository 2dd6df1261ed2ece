//! `benzine.neighbours` over [`benzine_tree::neighbours::neighbours`]: each
//! particle's smoothing length (the kernel support `2h` reaches its
//! `n_smooth`-th nearest neighbour, itself included) and its M4 kernel
//! density, GASOLINE's `smooth`.

use benzine_tree::neighbours::NeighbourOptions;
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{rows3, values, values_out};
use crate::errors::{parameter_error, tree_error};
use crate::threads::run_detached;

/// Smoothing lengths and densities; returns `(h, rho)`. The Python wrapper
/// `benzine.neighbours` documents the arguments.
#[pyfunction]
#[pyo3(signature = (pos, mass, n_smooth, periodic, threads))]
#[allow(clippy::type_complexity)]
pub fn neighbours<'py>(
    py: Python<'py>,
    pos: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    n_smooth: i64,
    periodic: Option<f64>,
    threads: Option<i64>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let n_smooth = usize::try_from(n_smooth).map_err(|_| {
        parameter_error(
            py,
            format!("option n_smooth = {n_smooth} is out of range: it must be at least 2"),
        )
    })?;
    let opts = NeighbourOptions {
        n_smooth,
        periodic: periodic.map(|l| [l; 3]),
        lists: false,
        ..NeighbourOptions::default()
    };
    opts.validate().map_err(|e| tree_error(py, &e))?;
    let pos = rows3(py, "pos", &pos)?;
    let mass = values(py, "mass", pos.len(), &mass)?;
    let result = run_detached(py, threads, || {
        benzine_tree::neighbours::neighbours(&pos, &mass, &opts)
    })?;
    let r = result.map_err(|e| tree_error(py, &e))?;
    Ok((values_out(py, r.h), values_out(py, r.rho)))
}
