//! `benzine.sph_density` over [`benzine_sph::sph_density`]: GASOLINE's
//! symmetric SPH density and smoothing length of a set of gas particles,
//! open or in a periodic box (a cube or a rectangular one).

use benzine_sph::{DensityForm, Kernel, SphOptions};
use numpy::{PyArray1, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;

use crate::arrays::{rows3, values, values_out};
use crate::errors::{parameter_error, sph_error};
use crate::threads::run_detached;

/// The kernel names `benzine.sph_density` accepts: those of the `[gas]
/// kernel` parameter.
const KERNELS: [Kernel; 3] = [Kernel::CubicSpline, Kernel::WendlandC2, Kernel::WendlandC4];

/// The kernel called `name` (one of the parameter file's names).
fn kernel_named(py: Python<'_>, name: &str) -> PyResult<Kernel> {
    KERNELS
        .into_iter()
        .find(|k| k.name() == name)
        .ok_or_else(|| {
            parameter_error(
                py,
                format!(
                    "option kernel = {name:?} is out of range: must be \"m4\" (the cubic \
                     spline), \"wendland_c2\" or \"wendland_c4\""
                ),
            )
        })
}

/// SPH densities (symmetric or gather) and smoothing lengths; returns
/// `(rho, h)`. The
/// Python wrapper `benzine.sph_density` documents the arguments.
#[pyfunction]
#[pyo3(signature = (pos, mass, n_smooth, periodic, kernel, density_form, threads))]
// The Python signature's arguments, one each.
#[allow(clippy::type_complexity, clippy::too_many_arguments)]
pub fn sph_density<'py>(
    py: Python<'py>,
    pos: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    n_smooth: i64,
    periodic: Option<[f64; 3]>,
    kernel: &str,
    density_form: &str,
    threads: Option<i64>,
) -> PyResult<(Bound<'py, PyArray1<f64>>, Bound<'py, PyArray1<f64>>)> {
    let n_smooth = usize::try_from(n_smooth).map_err(|_| {
        parameter_error(
            py,
            format!("option n_smooth = {n_smooth} is out of range: it must be at least 2"),
        )
    })?;
    let opts = SphOptions {
        n_smooth,
        kernel: kernel_named(py, kernel)?,
        density_form: DensityForm::from_name(density_form).ok_or_else(|| {
            parameter_error(
                py,
                format!(
                    "option density_form = {density_form:?} is out of range: must be \
                     \"symmetric\" (GASOLINE's) or \"gather\" (ChaNGa's)"
                ),
            )
        })?,
        ..SphOptions::default()
    };
    opts.validate().map_err(|e| sph_error(py, &e))?;
    let pos = rows3(py, "pos", &pos)?;
    let mass = values(py, "mass", pos.len(), &mass)?;
    let result = run_detached(py, threads, || {
        benzine_sph::sph_density(&pos, &mass, periodic, &opts)
    })?;
    let (rho, h) = result.map_err(|e| sph_error(py, &e))?;
    Ok((values_out(py, rho), values_out(py, h)))
}
