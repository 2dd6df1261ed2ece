//! `benzine.gravity` and `benzine.direct_gravity` over
//! [`benzine_tree::gravity::gravity`] and [`benzine_tree::direct`].
//!
//! Conventions (those of the Rust crate): `acc` is the acceleration,
//! `G m / r^2` towards each source for a Newtonian pair, in `G` × mass /
//! length^2; `pot` the potential per unit mass, zero at infinity, in `G` ×
//! mass / length, excluding the particle's own self-energy. Softening is
//! GASOLINE's cubic spline with support `2 eps`, with the pairwise
//! softening the mean `(eps_i + eps_j) / 2`. With a periodic box the
//! potential is Ewald's zero-mean one, without the particle's own images
//! (see [`benzine_tree::gravity`]).

use std::borrow::Cow;
use std::time::Instant;

use benzine_tree::direct::direct_gravity_rows;
use benzine_tree::gravity::{GravityOptions, validate_input};
use numpy::{PyArray1, PyArray2, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::PyDict;

use crate::arrays::{rows3, rows3_out, values, values_out};
use crate::errors::{input_error, parameter_error, tree_error};
use crate::threads::{check_signals, detached, pool, run_detached, thread_count};

/// The softening argument: one value for all particles, or one each.
#[derive(FromPyObject)]
pub enum Eps<'py> {
    /// One softening per particle, code length.
    Array(PyReadonlyArray1<'py, f64>),
    /// The same softening for every particle, code length.
    Scalar(f64),
}

/// The softenings of `n` particles.
fn softenings<'a>(py: Python<'_>, n: usize, eps: &'a Eps<'_>) -> PyResult<Cow<'a, [f64]>> {
    match eps {
        Eps::Array(a) => values(py, "eps", n, a),
        Eps::Scalar(e) => {
            if !(e.is_finite() && *e >= 0.0) {
                return Err(input_error(
                    py,
                    format!("eps = {e}: the softening must be finite and not negative"),
                ));
            }
            Ok(Cow::Owned(vec![*e; n]))
        }
    }
}

/// An integer option as the Rust type, or a `ParameterError` naming it.
fn int_option<T: TryFrom<i64>>(py: Python<'_>, name: &str, value: i64, range: &str) -> PyResult<T> {
    T::try_from(value).map_err(|_| {
        parameter_error(
            py,
            format!("option {name} = {value} is out of range: {range}"),
        )
    })
}

/// The gravity options from the Python arguments (the bucket and walk
/// group sizes as a pair).
fn options(
    py: Python<'_>,
    theta: f64,
    order: i64,
    g: f64,
    (n_bucket, n_group): (i64, i64),
    periodic: Option<f64>,
    rel_tol: Option<f64>,
) -> PyResult<GravityOptions> {
    let opts = GravityOptions {
        theta,
        order: int_option(py, "order", order, "the multipole order must be 1 to 6")?,
        g,
        n_bucket: int_option(
            py,
            "n_bucket",
            n_bucket,
            "the bucket size must be between 1 and 256",
        )?,
        n_group: int_option(
            py,
            "n_group",
            n_group,
            "the walk group size must be between 1 and 4096",
        )?,
        periodic,
        rel_tol,
        // Replica layers and Ewald cut-offs at GASOLINE's defaults.
        ..GravityOptions::default()
    };
    opts.validate().map_err(|e| tree_error(py, &e))?;
    Ok(opts)
}

/// Tree gravity; returns `(acc, pot, stats)`. The Python wrapper
/// `benzine.gravity` documents the arguments.
#[pyfunction]
#[pyo3(signature = (pos, mass, eps, theta, order, g, n_bucket, n_group, periodic, rel_tol, acc_old, threads))]
#[allow(clippy::too_many_arguments, clippy::type_complexity)]
pub fn gravity<'py>(
    py: Python<'py>,
    pos: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    eps: Eps<'py>,
    theta: f64,
    order: i64,
    g: f64,
    n_bucket: i64,
    n_group: i64,
    periodic: Option<f64>,
    rel_tol: Option<f64>,
    acc_old: Option<PyReadonlyArray2<'py, f64>>,
    threads: Option<i64>,
) -> PyResult<(
    Bound<'py, PyArray2<f64>>,
    Bound<'py, PyArray1<f64>>,
    Bound<'py, PyDict>,
)> {
    let opts = options(py, theta, order, g, (n_bucket, n_group), periodic, rel_tol)?;
    let pos = rows3(py, "pos", &pos)?;
    let n = pos.len();
    let mass = values(py, "mass", n, &mass)?;
    let eps = softenings(py, n, &eps)?;
    let acc_old = match &acc_old {
        Some(a) => {
            let rows = rows3(py, "acc_old", a)?;
            if rows.len() != n {
                return Err(input_error(
                    py,
                    format!("acc_old has {} rows, pos has {n}", rows.len()),
                ));
            }
            Some(rows)
        }
        None => None,
    };
    let nthreads = thread_count(py, threads)?;
    let (result, seconds) = run_detached(py, threads, || {
        let t0 = Instant::now();
        let r = benzine_tree::gravity::gravity_collective_from(
            &benzine_mdl::threads::ThreadsMdl::single(),
            &pos,
            &mass,
            &eps,
            None,
            acc_old.as_deref(),
            &opts,
        );
        (r, t0.elapsed().as_secs_f64())
    })?;
    let r = result.map_err(|e| tree_error(py, &e))?;
    let stats = PyDict::new(py);
    stats.set_item("seconds", seconds)?;
    stats.set_item("threads", nthreads)?;
    stats.set_item("targets", r.stats.targets)?;
    stats.set_item("pp", r.stats.pp)?;
    stats.set_item("pc", r.stats.pc)?;
    stats.set_item("cells_opened", r.stats.cells_opened)?;
    stats.set_item("tree_bytes_per_particle", r.tree_bytes_per_particle)?;
    stats.set_item("interactions", values_out(py, r.interactions))?;
    Ok((rows3_out(py, r.acc)?, values_out(py, r.pot), stats))
}

/// Pair interactions per piece of a direct sum, per thread: about 0.1 s of
/// work on one core, so Ctrl-C is noticed within a fraction of a second.
const PAIRS_PER_PIECE_PER_THREAD: usize = 30_000_000;

/// Free the arrays kept from earlier tree builds and force calculations
/// (`benzine_mdl::memory::release_spare`).
#[pyfunction]
pub fn release_memory() {
    benzine_mdl::memory::release_spare();
}

/// Direct-summation gravity; returns `(acc, pot)`. Rows are summed in
/// pieces with a signal check between pieces; the pieces change no bit
/// (each row is summed on its own, in source order).
#[pyfunction]
#[pyo3(signature = (pos, mass, eps, g, threads))]
#[allow(clippy::type_complexity)]
pub fn direct_gravity<'py>(
    py: Python<'py>,
    pos: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    eps: Eps<'py>,
    g: f64,
    threads: Option<i64>,
) -> PyResult<(Bound<'py, PyArray2<f64>>, Bound<'py, PyArray1<f64>>)> {
    if !(g.is_finite() && g > 0.0) {
        return Err(parameter_error(
            py,
            format!(
                "option G = {g} is out of range: the gravitational constant must be positive and finite"
            ),
        ));
    }
    let pos = rows3(py, "pos", &pos)?;
    let n = pos.len();
    let mass = values(py, "mass", n, &mass)?;
    let eps = softenings(py, n, &eps)?;
    let pool = pool(py, threads)?;
    let nthreads = pool
        .as_ref()
        .map_or_else(rayon::current_num_threads, |p| p.current_num_threads());
    check_signals(py)?;
    detached(py, None, || validate_input(&pos, &mass, &eps)).map_err(|e| tree_error(py, &e))?;
    let piece = (PAIRS_PER_PIECE_PER_THREAD * nthreads / n.max(1)).max(4 * nthreads);
    let mut acc = Vec::with_capacity(n);
    let mut pot = Vec::with_capacity(n);
    let mut start = 0;
    while start < n {
        let rows: Vec<usize> = (start..(start + piece).min(n)).collect();
        let (a, p) = detached(py, pool.as_deref(), || {
            direct_gravity_rows(&rows, &pos, &mass, &eps, g)
        });
        acc.extend(a);
        pot.extend(p);
        check_signals(py)?;
        start += piece;
    }
    Ok((rows3_out(py, acc)?, values_out(py, pot)))
}
