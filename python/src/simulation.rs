//! `benzine.Simulation` over [`benzine_integrate::Simulation`]: whole runs
//! driven from Python on one rank.
//!
//! The pyclass holds the driver's state ([`Simulation`]), its one-rank
//! MDL handle ([`ThreadsMdl::single`]), the rayon pool it computes on and
//! the log records so far. Every method that computes (construction, a
//! step, snapshots, checkpoints) runs with the interpreter detached, on
//! the pool; `run` detaches once per base step and runs the interpreter's
//! signal handlers between steps, so Ctrl-C raises `KeyboardInterrupt`
//! at a step boundary with the state, the log and the files of every
//! finished step consistent (a step is never left half done).
//!
//! Python's borrow rules apply: while one thread runs a step (detached),
//! another thread touching the same object gets pyo3's "already borrowed"
//! `RuntimeError` rather than a torn state.
//!
//! Output files follow [`Simulation::run`] exactly when output is on:
//! after base step `n`, the snapshot `output.%06d` when
//! `run.output_interval` divides `n` or `n == run.n_steps`, the checkpoint
//! `output.chk` when `run.checkpoint_interval` divides `n`. So a run from a
//! parameter file writes what `benzine run` writes, byte for byte.
//!
//! Invariants: no number differs from the CLI's for the same parameters
//! and particles (the same driver on the same one-rank world); the log
//! holds the record of the starting state, then one per base step done,
//! in order, also after an error or an interrupt.

use std::path::PathBuf;
use std::sync::Arc;
use std::time::Instant;

use benzine_integrate::logger::{LogRecord, PhaseTimes};
use benzine_integrate::params::{ParamError, Params};
use benzine_integrate::{IntegrateError, Simulation, Start};
use benzine_io::tipsy::TemperatureUnits;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::{Kind, Particles};
use numpy::ndarray::Array2;
use numpy::{IntoPyArray, PyReadonlyArray1, PyReadonlyArray2};
use pyo3::prelude::*;
use pyo3::types::{PyDict, PyList};
use rayon::ThreadPool;

use crate::arrays::{rows3, rows3_out, values, values_out};
use crate::errors::{Class, Direction, error, input_error, io_error, sph_class, tree_error};
use crate::threads::{check_signals, detached, pool};

/// An error of the driver with the direction of the file operation it
/// arose in (an unreadable input is the file's fault, an unwritable
/// snapshot the caller's).
type Failure = (IntegrateError, Direction);

/// A parameter-file error as its exception: `FileError` (with `errno`
/// and `filename`) when the file cannot be read, else `ParameterError`.
fn param_error(py: Python<'_>, e: &ParamError) -> PyErr {
    if let ParamError::Io { path, source } = e {
        return os_error(py, Class::File, e.to_string(), path, source.raw_os_error());
    }
    error(py, Class::Parameter, e.to_string())
}

/// An `OSError` subclass with `filename` (and `errno`) set.
fn os_error(
    py: Python<'_>,
    class: Class,
    msg: String,
    path: &std::path::Path,
    errno: Option<i32>,
) -> PyErr {
    let build = || -> PyResult<PyErr> {
        let exc = error(py, class, msg.clone()).into_value(py);
        let exc = exc.bind(py);
        exc.setattr("filename", path.to_string_lossy().into_owned())?;
        if let Some(code) = errno {
            exc.setattr("errno", code)?;
        }
        Ok(PyErr::from_value(exc.clone().into_any()))
    };
    build().unwrap_or_else(|e| e)
}

/// A driver error as its exception (see `errors` for the classes).
fn integrate_error(py: Python<'_>, (e, dir): &Failure) -> PyErr {
    match e {
        IntegrateError::Cosmology { .. }
        | IntegrateError::Param { .. }
        | IntegrateError::Unsupported { .. } => error(py, Class::Parameter, e.to_string()),
        IntegrateError::Params(p) => param_error(py, p),
        IntegrateError::Particles(_) | IntegrateError::Domain(_) => {
            error(py, Class::Input, e.to_string())
        }
        IntegrateError::Tree(t) => tree_error(py, t),
        IntegrateError::Gas { .. } => error(py, Class::Input, e.to_string()),
        IntegrateError::Sph(s) => error(py, sph_class(s), e.to_string()),
        IntegrateError::Io(io) => io_error(py, io, *dir),
        IntegrateError::Checkpoint { path, .. } => {
            os_error(py, Class::Format, e.to_string(), path, None)
        }
        IntegrateError::File { path, source } => {
            os_error(py, Class::File, e.to_string(), path, source.raw_os_error())
        }
        _ => error(py, Class::Benzine, e.to_string()),
    }
}

/// `r` with the direction its file errors arose in.
fn within<T>(r: Result<T, IntegrateError>, dir: Direction) -> Result<T, Failure> {
    r.map_err(|e| (e, dir))
}

/// An optional per-particle array, in place when contiguous.
fn optional<'a>(
    py: Python<'_>,
    name: &str,
    n: usize,
    a: &'a Option<PyReadonlyArray1<'_, f64>>,
) -> PyResult<Option<std::borrow::Cow<'a, [f64]>>> {
    a.as_ref().map(|a| values(py, name, n, a)).transpose()
}

/// The particle arrays of a run built in Python (checked for lengths and
/// kinds here, for values by the driver).
struct ParticleArrays<'py> {
    pos: PyReadonlyArray2<'py, f64>,
    vel: PyReadonlyArray2<'py, f64>,
    mass: PyReadonlyArray1<'py, f64>,
    eps: PyReadonlyArray1<'py, f64>,
    id: PyReadonlyArray1<'py, u64>,
    kind: PyReadonlyArray1<'py, u8>,
    u: Option<PyReadonlyArray1<'py, f64>>,
    rho: Option<PyReadonlyArray1<'py, f64>>,
    h: Option<PyReadonlyArray1<'py, f64>>,
    metals: Option<PyReadonlyArray1<'py, f64>>,
}

impl ParticleArrays<'_> {
    /// The store, in input order; gas fields are read for gas particles.
    fn to_particles(&self, py: Python<'_>) -> PyResult<Particles> {
        let pos = rows3(py, "pos", &self.pos)?;
        let n = pos.len();
        let vel = rows3(py, "vel", &self.vel)?;
        if vel.len() != n {
            return Err(input_error(
                py,
                format!("vel has {} rows, but there are {n} particles", vel.len()),
            ));
        }
        let mass = values(py, "mass", n, &self.mass)?;
        let eps = values(py, "eps", n, &self.eps)?;
        let id = values(py, "id", n, &self.id)?;
        let kind = values(py, "kind", n, &self.kind)?;
        let u = optional(py, "u", n, &self.u)?;
        let rho = optional(py, "rho", n, &self.rho)?;
        let h = optional(py, "h", n, &self.h)?;
        let metals = optional(py, "metals", n, &self.metals)?;
        let at =
            |a: &Option<std::borrow::Cow<'_, [f64]>>, i: usize| a.as_ref().map_or(0.0, |v| v[i]);
        let mut p = Particles::with_capacity(n);
        for i in 0..n {
            let k = Kind::from_code(kind[i]).ok_or_else(|| {
                input_error(
                    py,
                    format!(
                        "particle {i}: kind = {} is not a particle kind (0 dark, 1 gas, 2 star)",
                        kind[i]
                    ),
                )
            })?;
            p.push(k, id[i], pos[i], vel[i], mass[i], eps[i]);
            if k == Kind::Gas
                && let Some(g) = p.gas.as_mut()
            {
                g.u[i] = at(&u, i);
                g.u_pred[i] = g.u[i];
                g.rho[i] = at(&rho, i);
                g.h[i] = at(&h, i);
                g.metals[i] = at(&metals, i);
                g.vel_pred[i] = vel[i];
            }
        }
        Ok(p)
    }
}

/// A log record as a dict of Python scalars and tuples.
fn record_dict<'py>(py: Python<'py>, r: &LogRecord) -> PyResult<Bound<'py, PyDict>> {
    let d = PyDict::new(py);
    d.set_item("step", r.step)?;
    d.set_item("time", r.time)?;
    d.set_item("a", r.a)?;
    d.set_item("redshift", r.redshift)?;
    d.set_item("kinetic", r.kinetic)?;
    d.set_item("potential", r.potential)?;
    d.set_item("thermal", r.thermal)?;
    d.set_item("cosmic", r.cosmic)?;
    d.set_item("total", r.total)?;
    d.set_item("thermal_from_work", r.thermal_from_work)?;
    d.set_item("total_from_work", r.total_from_work)?;
    d.set_item("momentum", (r.momentum[0], r.momentum[1], r.momentum[2]))?;
    let l = r.angular_momentum;
    d.set_item("angular_momentum", (l[0], l[1], l[2]))?;
    d.set_item("rung_counts", PyList::new(py, &r.rung_counts)?)?;
    d.set_item("force_evaluations", r.force_evaluations)?;
    d.set_item("force_calculations", r.force_calculations)?;
    let wall = PyDict::new(py);
    for (name, s) in r.wall.named() {
        wall.set_item(name, s)?;
    }
    d.set_item("wall", wall)?;
    Ok(d)
}

/// A whole run on one rank (the Python wrapper `benzine.Simulation`
/// documents it).
#[pyclass(module = "benzine._benzine", name = "Simulation")]
pub struct PySimulation {
    sim: Simulation,
    mdl: ThreadsMdl,
    pool: Option<Arc<ThreadPool>>,
    log: Vec<LogRecord>,
    output: bool,
    written: Vec<PathBuf>,
    warnings: Vec<String>,
}

/// The thread count to use: the argument, else the parameters' `run.threads`
/// when positive, else every core (`None`).
fn threads_for(threads: Option<i64>, params: &Params) -> Option<i64> {
    threads.or_else(|| {
        let t = params.run.threads;
        (t > 0).then(|| i64::try_from(t).unwrap_or(i64::MAX))
    })
}

impl PySimulation {
    /// Wrap a driver: compute the starting forces (a no-op after a
    /// restart) and the first log record, detached on the pool.
    fn build(
        py: Python<'_>,
        make: impl FnOnce(&ThreadsMdl) -> Result<Simulation, Failure> + Send,
        pool: Option<Arc<ThreadPool>>,
        output: bool,
        warnings: Vec<String>,
    ) -> PyResult<PySimulation> {
        check_signals(py)?;
        let mdl = ThreadsMdl::single();
        let made = detached(py, pool.as_deref(), || {
            let mut sim = make(&mdl)?;
            within(sim.start(&mdl), Direction::Read)?;
            let first = within(sim.record(&mdl), Direction::Read)?;
            Ok((sim, first))
        });
        let (sim, first) = made.map_err(|e| integrate_error(py, &e))?;
        check_signals(py)?;
        Ok(PySimulation {
            sim,
            mdl,
            pool,
            log: vec![first],
            output,
            written: Vec::new(),
            warnings,
        })
    }

    /// One base step and the files due after it (when output is on). The
    /// record joins the log even if writing a file then fails.
    fn advance(&mut self, py: Python<'_>) -> PyResult<LogRecord> {
        let PySimulation {
            sim,
            mdl,
            pool,
            output,
            ..
        } = self;
        let output = *output;
        let (stepped, written) = detached(py, pool.as_deref(), || {
            let mut rec = match sim.step(mdl) {
                Ok(r) => r,
                Err(e) => return (Err((e, Direction::Read)), Vec::new()),
            };
            let t_out = Instant::now();
            let mut written = Vec::new();
            let files = if output {
                write_due(sim, mdl, &mut written)
            } else {
                Ok(())
            };
            rec.wall.output += t_out.elapsed().as_secs_f64();
            (Ok((rec, files)), written)
        });
        self.written.extend(written);
        let (rec, files) = stepped.map_err(|e| integrate_error(py, &e))?;
        self.log.push(rec.clone());
        files.map_err(|e| integrate_error(py, &e))?;
        Ok(rec)
    }

    /// The stored particles with velocities dx/dt, sorted by id, and the
    /// positions (in that order) of those of `kind` (all if `None`).
    fn sorted(&self, kind: Option<u8>) -> Result<(Particles, Vec<usize>), IntegrateError> {
        let p = self.sim.particles_dx_dt()?;
        let mut order: Vec<usize> = (0..p.len()).collect();
        order.sort_by_key(|&i| p.id[i]);
        let order = order
            .into_iter()
            .filter(|&i| kind.is_none_or(|k| p.kind[i] as u8 == k))
            .collect();
        Ok((p, order))
    }
}

/// Write the snapshot and checkpoint due after the step just done, as
/// [`Simulation::run`] does; the paths written go to `written`.
fn write_due(
    sim: &mut Simulation,
    mdl: &ThreadsMdl,
    written: &mut Vec<PathBuf>,
) -> Result<(), Failure> {
    let run = &sim.params().run;
    let (n_steps, out_every, chk_every) =
        (run.n_steps, run.output_interval, run.checkpoint_interval);
    let n = sim.step_number();
    let every = |k: u64| k > 0 && n.is_multiple_of(k);
    if every(out_every) || n == n_steps {
        let path = sim.snapshot_path(n);
        within(sim.write_snapshot(mdl, &path), Direction::Write)?;
        written.push(path);
    }
    if every(chk_every) {
        let path = sim.checkpoint_path();
        within(sim.write_checkpoint(mdl, &path), Direction::Write)?;
        written.push(path);
    }
    Ok(())
}

#[pymethods]
impl PySimulation {
    /// A run of `params` (TOML text named `origin`, or the parameter file
    /// `params_path`) over the given particle arrays, or over the file
    /// `run.input` when `pos` is None. `time` is the start (the expansion
    /// factor in comoving runs), as a Tipsy header's.
    #[staticmethod]
    #[pyo3(signature = (params_text, params_path, pos, vel, mass, eps, id, kind, u, rho, h, metals, time, threads, output))]
    #[allow(clippy::too_many_arguments)]
    fn create<'py>(
        py: Python<'py>,
        params_text: Option<&str>,
        params_path: Option<PathBuf>,
        pos: Option<PyReadonlyArray2<'py, f64>>,
        vel: Option<PyReadonlyArray2<'py, f64>>,
        mass: Option<PyReadonlyArray1<'py, f64>>,
        eps: Option<PyReadonlyArray1<'py, f64>>,
        id: Option<PyReadonlyArray1<'py, u64>>,
        kind: Option<PyReadonlyArray1<'py, u8>>,
        u: Option<PyReadonlyArray1<'py, f64>>,
        rho: Option<PyReadonlyArray1<'py, f64>>,
        h: Option<PyReadonlyArray1<'py, f64>>,
        metals: Option<PyReadonlyArray1<'py, f64>>,
        time: f64,
        threads: Option<i64>,
        output: bool,
    ) -> PyResult<PySimulation> {
        let parsed = match (params_text, &params_path) {
            (_, Some(path)) => py.detach(|| Params::from_file(path)),
            (Some(text), None) => Params::from_toml_str(text, "params"),
            (None, None) => Ok((Params::default(), Vec::new())),
        };
        let (params, warnings) = parsed.map_err(|e| param_error(py, &e))?;
        let pool = pool(py, threads_for(threads, &params))?;
        let particles = match (pos, vel, mass, eps, id, kind) {
            (Some(pos), Some(vel), Some(mass), Some(eps), Some(id), Some(kind)) => {
                let arrays = ParticleArrays {
                    pos,
                    vel,
                    mass,
                    eps,
                    id,
                    kind,
                    u,
                    rho,
                    h,
                    metals,
                };
                Some(arrays.to_particles(py)?)
            }
            (None, None, None, None, None, None) => None,
            _ => {
                return Err(input_error(
                    py,
                    "internal: pos, vel, mass, eps, id and kind must be given together",
                ));
            }
        };
        if particles.is_none() && params.run.input.is_none() {
            return Err(error(
                py,
                Class::Parameter,
                "the run has no particles: pass particles=, or name the initial \
                 conditions in the parameters (run.input, GASOLINE achInFile)",
            ));
        }
        let make = move |mdl: &ThreadsMdl| match particles {
            Some(p) => {
                let start = if params.cosmology.comoving {
                    Start::Expansion(time)
                } else {
                    Start::Time(time)
                };
                within(Simulation::new_at(params, p, start), Direction::Read)
            }
            None => within(Simulation::from_input(mdl, params), Direction::Read),
        };
        PySimulation::build(py, make, pool, output, warnings)
    }

    /// Continue the run saved in the checkpoint at `path`.
    #[staticmethod]
    #[pyo3(signature = (path, threads, output))]
    fn restart(
        py: Python<'_>,
        path: PathBuf,
        threads: Option<i64>,
        output: bool,
    ) -> PyResult<PySimulation> {
        // The pool for the thread count is chosen before the checkpoint's
        // parameters are known: the argument, or every core.
        let pool = pool(py, threads)?;
        let make = move |mdl: &ThreadsMdl| within(Simulation::restart(mdl, path), Direction::Read);
        PySimulation::build(py, make, pool, output, Vec::new())
    }

    /// The warnings of reading the parameters (each once; cleared).
    fn take_warnings(&mut self) -> Vec<String> {
        std::mem::take(&mut self.warnings)
    }

    /// One base step; its log record as a dict.
    fn step<'py>(&mut self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        check_signals(py)?;
        let rec = self.advance(py)?;
        record_dict(py, &rec)
    }

    /// Base steps until `step_number == until`, detached one step at a
    /// time; between steps the signal handlers run (Ctrl-C raises
    /// `KeyboardInterrupt` there) and `callback(record)` is called.
    #[pyo3(signature = (until, callback))]
    fn run(
        &mut self,
        py: Python<'_>,
        until: u64,
        callback: Option<Bound<'_, PyAny>>,
    ) -> PyResult<()> {
        check_signals(py)?;
        while self.sim.step_number() < until {
            let rec = self.advance(py)?;
            check_signals(py)?;
            if let Some(cb) = &callback {
                cb.call1((record_dict(py, &rec)?,))?;
            }
        }
        Ok(())
    }

    /// The log as a dict of arrays, one entry per record.
    fn log<'py>(&self, py: Python<'py>) -> PyResult<Bound<'py, PyDict>> {
        let d = PyDict::new(py);
        let col = |f: fn(&LogRecord) -> f64| -> Vec<f64> { self.log.iter().map(f).collect() };
        d.set_item(
            "step",
            values_out(py, self.log.iter().map(|r| r.step).collect()),
        )?;
        d.set_item("time", values_out(py, col(|r| r.time)))?;
        d.set_item("a", values_out(py, col(|r| r.a)))?;
        d.set_item(
            "redshift",
            values_out(py, col(|r| r.redshift.unwrap_or(f64::NAN))),
        )?;
        d.set_item("kinetic", values_out(py, col(|r| r.kinetic)))?;
        d.set_item("potential", values_out(py, col(|r| r.potential)))?;
        d.set_item("thermal", values_out(py, col(|r| r.thermal)))?;
        d.set_item("cosmic", values_out(py, col(|r| r.cosmic)))?;
        d.set_item("total", values_out(py, col(|r| r.total)))?;
        d.set_item(
            "thermal_from_work",
            values_out(py, col(|r| r.thermal_from_work)),
        )?;
        d.set_item(
            "total_from_work",
            values_out(py, col(|r| r.total_from_work)),
        )?;
        d.set_item(
            "momentum",
            rows3_out(py, self.log.iter().map(|r| r.momentum).collect())?,
        )?;
        d.set_item(
            "angular_momentum",
            rows3_out(py, self.log.iter().map(|r| r.angular_momentum).collect())?,
        )?;
        let width = self
            .log
            .iter()
            .map(|r| r.rung_counts.len())
            .max()
            .unwrap_or(0);
        let mut rungs = Array2::<u64>::zeros((self.log.len(), width));
        for (i, r) in self.log.iter().enumerate() {
            for (j, &c) in r.rung_counts.iter().enumerate() {
                rungs[[i, j]] = c;
            }
        }
        d.set_item("rung_counts", rungs.into_pyarray(py))?;
        d.set_item(
            "force_evaluations",
            values_out(py, self.log.iter().map(|r| r.force_evaluations).collect()),
        )?;
        d.set_item(
            "force_calculations",
            values_out(py, self.log.iter().map(|r| r.force_calculations).collect()),
        )?;
        for (k, (name, _)) in PhaseTimes::default().named().iter().enumerate() {
            let v: Vec<f64> = self.log.iter().map(|r| r.wall.named()[k].1).collect();
            d.set_item(format!("wall_{name}"), values_out(py, v))?;
        }
        Ok(d)
    }

    /// The particles of `kind` (all if None) as a dict of arrays, sorted
    /// by id, velocities dx/dt.
    #[pyo3(signature = (kind))]
    fn particles<'py>(&self, py: Python<'py>, kind: Option<u8>) -> PyResult<Bound<'py, PyDict>> {
        let (p, order) = self
            .sorted(kind)
            .map_err(|e| integrate_error(py, &(e, Direction::Read)))?;
        let pick3 = |v: &[[f64; 3]]| -> Vec<[f64; 3]> { order.iter().map(|&i| v[i]).collect() };
        let pick = |v: &[f64]| -> Vec<f64> { order.iter().map(|&i| v[i]).collect() };
        let d = PyDict::new(py);
        d.set_item("pos", rows3_out(py, pick3(&p.pos))?)?;
        d.set_item("vel", rows3_out(py, pick3(&p.vel))?)?;
        d.set_item("acc", rows3_out(py, pick3(&p.acc))?)?;
        d.set_item("mass", values_out(py, pick(&p.mass)))?;
        d.set_item("eps", values_out(py, pick(&p.eps)))?;
        d.set_item("pot", values_out(py, pick(&p.pot)))?;
        d.set_item(
            "id",
            values_out(py, order.iter().map(|&i| p.id[i]).collect::<Vec<u64>>()),
        )?;
        d.set_item(
            "kind",
            values_out(
                py,
                order.iter().map(|&i| p.kind[i] as u8).collect::<Vec<u8>>(),
            ),
        )?;
        d.set_item(
            "rung",
            values_out(py, order.iter().map(|&i| p.rung[i].0).collect::<Vec<u8>>()),
        )?;
        if let Some(g) = &p.gas {
            let gas = &self.sim.params().gas;
            let units = TemperatureUnits {
                gas_const: gas.gas_const,
                mean_molecular_weight: gas.mean_molecular_weight,
                gamma: gas.gamma,
            };
            let is_gas = |i: usize| p.kind[i] == Kind::Gas;
            d.set_item("u", values_out(py, pick(&g.u)))?;
            d.set_item("rho", values_out(py, pick(&g.rho)))?;
            d.set_item("h", values_out(py, pick(&g.h)))?;
            d.set_item("pressure", values_out(py, pick(&g.pressure)))?;
            d.set_item("sound_speed", values_out(py, pick(&g.sound_speed)))?;
            d.set_item("du_dt", values_out(py, pick(&g.du_dt)))?;
            d.set_item("metals", values_out(py, pick(&g.metals)))?;
            let temperature = order
                .iter()
                .map(|&i| {
                    if is_gas(i) {
                        units.temperature_from_u(g.u[i])
                    } else {
                        0.0
                    }
                })
                .collect::<Vec<f64>>();
            d.set_item("temperature", values_out(py, temperature))?;
            // Infinite before a gas particle's first force calculation;
            // zero for the other kinds, like every gas field.
            let dt_gas = order
                .iter()
                .map(|&i| if is_gas(i) { g.dt[i] } else { 0.0 })
                .collect::<Vec<f64>>();
            d.set_item("dt_gas", values_out(py, dt_gas))?;
        }
        Ok(d)
    }

    /// Write a Tipsy snapshot of the current state to `path`.
    fn write_snapshot(&self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let (sim, mdl) = (&self.sim, &self.mdl);
        detached(py, self.pool.as_deref(), || {
            within(sim.write_snapshot(mdl, &path), Direction::Write)
        })
        .map_err(|e| integrate_error(py, &e))
    }

    /// Write a checkpoint of the current state to `path`.
    fn checkpoint(&mut self, py: Python<'_>, path: PathBuf) -> PyResult<()> {
        let PySimulation { sim, mdl, pool, .. } = self;
        detached(py, pool.as_deref(), || {
            within(sim.write_checkpoint(mdl, &path), Direction::Write)
        })
        .map_err(|e| integrate_error(py, &e))
    }

    /// The files written by steps so far (snapshots and checkpoints), in
    /// order.
    fn written(&self) -> Vec<PathBuf> {
        self.written.clone()
    }

    /// The parameters as TOML text.
    fn params_toml(&self) -> String {
        self.sim.params().to_toml_string()
    }

    /// Base steps done.
    #[getter]
    fn step_number(&self) -> u64 {
        self.sim.step_number()
    }

    /// The time now, code units.
    #[getter]
    fn time(&self) -> f64 {
        self.sim.time()
    }

    /// The base step, code time.
    #[getter]
    fn dt(&self) -> f64 {
        self.sim.dt()
    }

    /// The parameters' `run.n_steps`.
    #[getter]
    fn n_steps(&self) -> u64 {
        self.sim.params().run.n_steps
    }

    /// The expansion factor now (1 in physical runs).
    #[getter]
    fn expansion(&self, py: Python<'_>) -> PyResult<f64> {
        self.sim
            .expansion()
            .map_err(|e| integrate_error(py, &(e, Direction::Read)))
    }

    /// The parameters' `run.ranks` (the run itself is on one rank).
    #[getter]
    fn ranks(&self) -> usize {
        self.sim.params().run.ranks
    }

    /// Whether the run is comoving.
    #[getter]
    fn comoving(&self) -> bool {
        self.sim.params().cosmology.comoving
    }

    /// Whether steps write the snapshots and checkpoints the parameters ask for.
    #[getter]
    fn output(&self) -> bool {
        self.output
    }

    /// The number of threads the run computes on.
    #[getter]
    fn threads(&self) -> usize {
        match &self.pool {
            Some(p) => p.current_num_threads(),
            None => rayon::current_num_threads(),
        }
    }

    /// The number of particles.
    fn __len__(&self) -> usize {
        self.sim.particles().len()
    }
}
