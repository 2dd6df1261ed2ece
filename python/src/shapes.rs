//! `benzine.hernquist`, `benzine.glass`, `benzine.evrard`, `benzine.sod`
//! and `benzine.sedov` over [`benzine_ic::hernquist`], [`benzine_ic::glass`]
//! and [`benzine_ic::setups`]. Each returns the dict of arrays of
//! `benzine.Snapshot` (as `benzine.plummer` does); the glass kinds relax
//! their glass here (or take one from Python).

use benzine_ic::glass::{GlassOptions, make_glass, tile_glass};
use benzine_ic::hernquist::Hernquist;
use benzine_ic::setups::{Evrard, Sedov, Sod};
use benzine_particles::{Kind, Particles};
use numpy::PyReadonlyArray2;
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::rows3;
use crate::cosmo::ic_error;
use crate::tipsy::particles_dict;

/// A relaxed glass of `n` particles (32 neighbours, fewer in glasses too
/// small for them), or the given unit-box positions.
fn glass_positions(
    py: Python<'_>,
    n: usize,
    seed: u64,
    given: Option<PyReadonlyArray2<'_, f64>>,
) -> PyResult<Vec<[f64; 3]>> {
    if let Some(g) = given {
        return Ok(rows3(py, "glass", &g)?.into_owned());
    }
    py.detach(|| {
        make_glass(&GlassOptions {
            n,
            seed,
            n_smooth: 32.min(n / 4),
            ..GlassOptions::default()
        })
    })
    .map(|g| g.pos)
    .map_err(|e| ic_error(py, e))
}

/// A seeded Hernquist sphere as a dict of arrays.
#[pyfunction]
#[pyo3(signature = (n, mass, a, mass_fraction, eps, seed))]
pub fn hernquist<'py>(
    py: Python<'py>,
    n: usize,
    mass: f64,
    a: f64,
    mass_fraction: f64,
    eps: f64,
    seed: u64,
) -> PyResult<Bound<'py, PyDict>> {
    let h = Hernquist {
        n,
        mass,
        a,
        mass_fraction,
        g: 1.0,
        eps,
        seed,
    };
    let p = py.detach(|| h.generate()).map_err(|e| ic_error(py, e))?;
    particles_dict(py, p, 0.0, None)
}

/// A relaxed glass, tiled `tiles^3` times into the periodic unit box, as
/// gas at rest with rho 1 and u 1; and the scatter after each step.
#[pyfunction]
#[pyo3(signature = (n, tiles, seed, n_smooth))]
pub fn glass<'py>(
    py: Python<'py>,
    n: usize,
    tiles: usize,
    seed: u64,
    n_smooth: usize,
) -> PyResult<(Bound<'py, PyDict>, Vec<f64>)> {
    let g = py
        .detach(|| {
            make_glass(&GlassOptions {
                n,
                seed,
                n_smooth,
                ..GlassOptions::default()
            })
        })
        .map_err(|e| ic_error(py, e))?;
    let pos = tile_glass(&g.pos, tiles, 1.0);
    let m = 1.0 / pos.len() as f64;
    let mut p = Particles::with_capacity(pos.len());
    for (i, x) in pos.iter().enumerate() {
        p.push(Kind::Gas, i as u64, *x, [0.0; 3], m, 0.0);
    }
    let h = benzine_ic::glass::h_for_neighbours(n_smooth, pos.len() as f64);
    if let Some(gas) = p.gas.as_mut() {
        gas.u.fill(1.0);
        gas.u_pred.fill(1.0);
        gas.rho.fill(1.0);
        gas.h.fill(h);
    }
    Ok((particles_dict(py, p, 0.0, None)?, g.scatter))
}

/// The Evrard sphere as a dict of arrays.
#[pyfunction]
#[pyo3(signature = (n, tiles, mass, radius, u, eps, seed, glass))]
#[allow(clippy::too_many_arguments)]
pub fn evrard<'py>(
    py: Python<'py>,
    n: usize,
    tiles: usize,
    mass: f64,
    radius: f64,
    u: f64,
    eps: f64,
    seed: u64,
    glass: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let g = glass_positions(py, n, seed, glass)?;
    let e = Evrard {
        mass,
        radius,
        u,
        eps,
        ..Evrard::default()
    };
    let p = py
        .detach(|| e.generate(&g, tiles))
        .map_err(|e| ic_error(py, e))?;
    particles_dict(py, p, 0.0, None)
}

/// GASOLINE's Sod tube as a dict of arrays (left glass of `n` particles
/// per unit tile, the right one a quarter of that).
#[pyfunction]
#[pyo3(signature = (n, seed))]
pub fn sod<'py>(py: Python<'py>, n: usize, seed: u64) -> PyResult<Bound<'py, PyDict>> {
    let s = Sod::default();
    let left = glass_positions(py, n, seed, None)?;
    let right = glass_positions(py, s.right_glass_size(n), seed.wrapping_add(1), None)?;
    let setup = py
        .detach(|| s.generate(&left, &right))
        .map_err(|e| ic_error(py, e))?;
    particles_dict(py, setup.particles, 0.0, None)
}

/// A Sedov blast on a tiled glass as a dict of arrays.
#[pyfunction]
#[pyo3(signature = (n, tiles, energy, n_heated, seed, glass))]
pub fn sedov<'py>(
    py: Python<'py>,
    n: usize,
    tiles: usize,
    energy: f64,
    n_heated: usize,
    seed: u64,
    glass: Option<PyReadonlyArray2<'py, f64>>,
) -> PyResult<Bound<'py, PyDict>> {
    let g = glass_positions(py, n, seed, glass)?;
    let s = Sedov {
        tiles,
        energy,
        n_heated,
        ..Sedov::default()
    };
    let setup = py.detach(|| s.generate(&g)).map_err(|e| ic_error(py, e))?;
    particles_dict(py, setup.particles, 0.0, None)
}
