//! `benzine.cooling_equilibrium` and `benzine.equilibrium_temperature`
//! over [`benzine_sph::cooling`]: primordial gas (with metal lines at a
//! given metallicity) in ionisation equilibrium, its rates, fractions and thermal-equilibrium temperature,
//! cgs throughout (for comparisons with Grackle and plots).

use benzine_sph::cooling::{Cooling, CoolingError, UvBackground};
use numpy::{PyArray1, PyReadonlyArray1};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{values, values_out};
use crate::errors::{cooling_class, error, parameter_error};
use crate::threads::run_detached;

/// A cooling error as its exception (see [`cooling_class`]).
fn cooling_error(py: Python<'_>, e: &CoolingError) -> PyErr {
    error(py, cooling_class(e), e.to_string())
}

/// The cooling model at `redshift` with the background named `uvb`.
fn model(py: Python<'_>, redshift: f64, uvb: Option<&str>) -> PyResult<Cooling> {
    let uvb = match uvb {
        None => None,
        Some(name) => Some(UvBackground::from_name(name).ok_or_else(|| {
            parameter_error(
                py,
                format!(
                    "option uvb = {name:?} is out of range: must be \"hm2012\", \"fg2011\" or None"
                ),
            )
        })?),
    };
    Cooling::new(redshift, uvb).map_err(|e| cooling_error(py, &e))
}

/// The equilibrium state of gas at each (n_h, temperature): a dict of
/// arrays. The Python wrapper documents the arguments and keys.
#[pyfunction]
#[pyo3(signature = (n_h, temperature, redshift, uvb, metallicity, threads))]
pub fn cooling_equilibrium<'py>(
    py: Python<'py>,
    n_h: PyReadonlyArray1<'py, f64>,
    temperature: PyReadonlyArray1<'py, f64>,
    redshift: f64,
    uvb: Option<&str>,
    metallicity: f64,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyDict>> {
    let c = model(py, redshift, uvb)?
        .with_metallicity(metallicity)
        .map_err(|e| cooling_error(py, &e))?;
    let n_h = values(py, "n_h", n_h.as_array().len(), &n_h)?;
    let t = values(py, "temperature", n_h.len(), &temperature)?;
    let states = run_detached(py, threads, || {
        use rayon::prelude::*;
        n_h.par_iter()
            .zip(t.par_iter())
            .map(|(&n, &t)| c.state(n, t))
            .collect::<Result<Vec<_>, _>>()
    })?
    .map_err(|e| cooling_error(py, &e))?;
    let d = PyDict::new(py);
    let col = |f: &dyn Fn(&benzine_sph::cooling::State) -> f64| {
        values_out(py, states.iter().map(f).collect())
    };
    d.set_item("cooling_time", col(&|s| s.cooling_time))?;
    d.set_item("net_rate", col(&|s| s.net_rate))?;
    d.set_item("cooling", col(&|s| s.cooling))?;
    d.set_item("heating", col(&|s| s.heating))?;
    d.set_item("du_dt", col(&|s| s.du_dt))?;
    d.set_item("u", col(&|s| s.u))?;
    d.set_item("x_HI", col(&|s| s.ionisation.x_hi))?;
    d.set_item("x_HII", col(&|s| s.ionisation.x_hii))?;
    d.set_item("x_HeI", col(&|s| s.ionisation.x_hei))?;
    d.set_item("x_HeII", col(&|s| s.ionisation.x_heii))?;
    d.set_item("x_HeIII", col(&|s| s.ionisation.x_heiii))?;
    d.set_item("x_e", col(&|s| s.ionisation.x_e))?;
    d.set_item("mu", col(&|s| s.ionisation.mu))?;
    Ok(d)
}

/// The temperature where photoheating balances cooling, for each n_h,
/// searched in [t_lo, t_hi].
#[pyfunction]
#[pyo3(signature = (n_h, redshift, uvb, t_lo, t_hi, threads))]
pub fn equilibrium_temperature<'py>(
    py: Python<'py>,
    n_h: PyReadonlyArray1<'py, f64>,
    redshift: f64,
    uvb: Option<&str>,
    t_lo: f64,
    t_hi: f64,
    threads: Option<i64>,
) -> PyResult<Bound<'py, PyArray1<f64>>> {
    let c = model(py, redshift, uvb)?;
    let n_h = values(py, "n_h", n_h.as_array().len(), &n_h)?;
    let t = run_detached(py, threads, || {
        use rayon::prelude::*;
        n_h.par_iter()
            .map(|&n| c.equilibrium_temperature(n, t_lo, t_hi))
            .collect::<Result<Vec<_>, _>>()
    })?
    .map_err(|e| cooling_error(py, &e))?;
    Ok(values_out(py, t))
}
