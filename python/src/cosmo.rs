//! `benzine.cosmological_ic`, `benzine.linear_power` and
//! `benzine.growth_factor` over [`benzine_ic`].

use benzine_ic::IcError;
use benzine_ic::cosmo::{CosmologicalIc, Transfer};
use benzine_ic::growth::Background;
use benzine_ic::linear::{EisensteinHu, LinearPower, TableColumn, TransferSource};
use numpy::PyReadonlyArray1;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{rows3_out, values_out};
use crate::errors::{Class, error};
use crate::tipsy::particles_dict;

pub(crate) fn ic_error(py: Python<'_>, e: IcError) -> PyErr {
    let class = match &e {
        IcError::Parameter { .. } => Class::Parameter,
        IcError::Table { message, .. } if message.starts_with("cannot read") => Class::File,
        IcError::Table { .. } => Class::Format,
    };
    error(py, class, e.to_string())
}

fn transfer(
    py: Python<'_>,
    table: Option<String>,
    column: usize,
    kind: &str,
) -> PyResult<Transfer> {
    let Some(path) = table else {
        return Ok(Transfer::EisensteinHu);
    };
    let kind = match kind {
        "t" => TableColumn::Transfer,
        "t_over_k2" => TableColumn::TransferOverK2,
        "p" => TableColumn::Power,
        other => {
            return Err(error(
                py,
                Class::Parameter,
                format!("transfer_kind = {other:?}: must be \"t\", \"t_over_k2\" or \"p\""),
            ));
        }
    };
    Ok(Transfer::Table {
        path: path.into(),
        column,
        kind,
    })
}

/// A cosmological box: a dict with the physical arrays (`pos` comoving
/// Mpc/h, `vel` peculiar km/s, `mass` Msun/h, `u` (km/s)^2, `kind`, `id`),
/// `a`, `eps` (Mpc/h), `code` (the particles in code units, the keys of
/// `benzine.Snapshot`), `units` and `params_toml`.
#[pyfunction]
#[pyo3(signature = (n_grid, box_mpc_h, z_start, seed, sigma8, n_s, omega_m, omega_lambda, omega_b, h, lpt, gas, transfer_table, transfer_column, transfer_kind))]
#[allow(clippy::too_many_arguments)]
pub fn cosmological_ic<'py>(
    py: Python<'py>,
    n_grid: usize,
    box_mpc_h: f64,
    z_start: f64,
    seed: u64,
    sigma8: f64,
    n_s: f64,
    omega_m: f64,
    omega_lambda: f64,
    omega_b: f64,
    h: f64,
    lpt: u8,
    gas: bool,
    transfer_table: Option<String>,
    transfer_column: usize,
    transfer_kind: &str,
) -> PyResult<Bound<'py, PyDict>> {
    let ic = CosmologicalIc {
        n_grid,
        box_mpc_h,
        z_start,
        seed,
        sigma8,
        n_s,
        omega_m,
        omega_lambda,
        omega_b,
        h,
        lpt,
        gas,
        transfer: transfer(py, transfer_table, transfer_column, transfer_kind)?,
        ..CosmologicalIc::default()
    };
    let b = py.detach(|| ic.generate()).map_err(|e| ic_error(py, e))?;
    let code = b.to_code_units();
    let cu = b.code_units();
    let d = PyDict::new(py);
    d.set_item("a", b.a_start)?;
    d.set_item("box", b.box_mpc_h)?;
    d.set_item("eps", b.eps_mpc_h)?;
    d.set_item("params_toml", b.params_toml("ic.tipsy", "ic.out"))?;
    let units = PyDict::new(py);
    units.set_item("length_unit_kpc", cu.length_unit_kpc)?;
    units.set_item("mass_unit_msun", cu.mass_unit_msun)?;
    units.set_item("hubble0", cu.hubble0)?;
    units.set_item("velocity_km_s", cu.velocity_km_s)?;
    units.set_item("gas_const", cu.gas_const)?;
    d.set_item("units", units)?;
    let kind: Vec<u8> = b.kind.iter().map(|&k| k as u8).collect();
    let id: Vec<u64> = (0..b.pos.len() as u64).collect();
    d.set_item("kind", values_out(py, kind))?;
    d.set_item("id", values_out(py, id))?;
    d.set_item("mass", values_out(py, b.mass))?;
    d.set_item("u", values_out(py, b.u))?;
    d.set_item("pos", rows3_out(py, b.pos)?)?;
    d.set_item("vel", rows3_out(py, b.vel)?)?;
    d.set_item("code", particles_dict(py, code, b.a_start, None)?)?;
    Ok(d)
}

/// The linear power P(k, z) in (Mpc/h)^3 at `k` in h/Mpc (EH98 with
/// baryons, normalised to `sigma8`).
#[pyfunction]
#[pyo3(signature = (k, z, sigma8, n_s, omega_m, omega_lambda, omega_b, h, t_cmb))]
#[allow(clippy::too_many_arguments)]
pub fn linear_power<'py>(
    py: Python<'py>,
    k: PyReadonlyArray1<'py, f64>,
    z: f64,
    sigma8: f64,
    n_s: f64,
    omega_m: f64,
    omega_lambda: f64,
    omega_b: f64,
    h: f64,
    t_cmb: f64,
) -> PyResult<Bound<'py, numpy::PyArray1<f64>>> {
    let p = (|| {
        let bg = Background::new(omega_m, omega_lambda)?;
        let eh = EisensteinHu::new(omega_m, omega_b, h, t_cmb)?;
        LinearPower::new(TransferSource::EisensteinHu(eh), n_s, sigma8, bg)
    })()
    .map_err(|e| ic_error(py, e))?;
    if !(z.is_finite() && z > -1.0) {
        return Err(error(
            py,
            Class::Parameter,
            format!("z = {z}: must be > -1"),
        ));
    }
    let k: Vec<f64> = k.as_array().iter().copied().collect();
    if let Some(bad) = k.iter().find(|x| !(x.is_finite() && **x >= 0.0)) {
        return Err(error(
            py,
            Class::Input,
            format!("k = {bad}: must be finite and >= 0"),
        ));
    }
    let out: Vec<f64> = k.iter().map(|&x| p.power(x, z)).collect();
    Ok(values_out(py, out))
}

/// A float64 numpy array.
type Array<'py> = Bound<'py, numpy::PyArray1<f64>>;

/// The linear growth factor D(a) (D(1) = 1) and rate f = dln D / dln a.
#[pyfunction]
#[pyo3(signature = (a, omega_m, omega_lambda))]
pub fn growth_factor<'py>(
    py: Python<'py>,
    a: PyReadonlyArray1<'py, f64>,
    omega_m: f64,
    omega_lambda: f64,
) -> PyResult<(Array<'py>, Array<'py>)> {
    let bg = Background::new(omega_m, omega_lambda).map_err(|e| ic_error(py, e))?;
    let a: Vec<f64> = a.as_array().iter().copied().collect();
    if let Some(bad) = a
        .iter()
        .find(|x| !(x.is_finite() && **x > 0.0 && **x <= 1.0))
    {
        return Err(error(
            py,
            Class::Input,
            format!("a = {bad}: must be in (0, 1]"),
        ));
    }
    let d: Vec<f64> = a.iter().map(|&x| bg.growth(x)).collect();
    let f: Vec<f64> = a.iter().map(|&x| bg.growth_rate(x)).collect();
    Ok((values_out(py, d), values_out(py, f)))
}
