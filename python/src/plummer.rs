//! `benzine.plummer` over [`benzine_particles::plummer::plummer`].

use benzine_particles::plummer::plummer as plummer_sphere;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::errors::parameter_error;
use crate::tipsy::particles_dict;

/// A seeded Plummer sphere as a dict of arrays (the keys of
/// `benzine.Snapshot`).
#[pyfunction]
#[pyo3(signature = (n, mass, a, eps, seed))]
pub fn plummer<'py>(
    py: Python<'py>,
    n: i64,
    mass: f64,
    a: f64,
    eps: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let n = usize::try_from(n).map_err(|_| {
        parameter_error(
            py,
            format!("n = {n}: the number of particles must not be negative"),
        )
    })?;
    for (name, v) in [("mass", mass), ("a", a)] {
        if !(v.is_finite() && v > 0.0) {
            return Err(parameter_error(
                py,
                format!("{name} = {v}: must be positive and finite"),
            ));
        }
    }
    if !(eps.is_finite() && eps >= 0.0) {
        return Err(parameter_error(
            py,
            format!("eps = {eps}: the softening must be finite and not negative"),
        ));
    }
    let p = py.detach(|| plummer_sphere(n, mass, a, eps, seed));
    particles_dict(py, p, 0.0, None)
}
