//! The step driver: GASOLINE's master loop, run SPMD over an [`Mdl`].
//!
//! Every rank holds a [`Simulation`] with its own particles and calls the
//! same methods in the same order; global quantities come from collectives
//! (folded in rank order, so the bits do not depend on arrival order), and
//! rank 0 alone prints logs and writes files.
//!
//! ```
//! use benzine_integrate::{Simulation, logger::NullLogger, params::Params};
//! use benzine_mdl::threads::ThreadsMdl;
//! use benzine_particles::plummer::plummer;
//!
//! let dir = std::env::temp_dir().join(format!("benzine-sim-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let mut params = Params::default();
//! params.run.output = dir.join("plummer");
//! params.run.n_steps = 2;
//! params.run.dt = 0.05;
//! // Two ranks, each starting with half of the particles.
//! let outcomes = ThreadsMdl::run(2, |mdl| {
//!     use benzine_mdl::Mdl;
//!     let all = plummer(200, 1.0, 1.0, 0.05, 1).to_records();
//!     let half = &all[100 * mdl.rank().0..100 * (mdl.rank().0 + 1)];
//!     let particles = benzine_particles::Particles::from_records(half);
//!     let mut sim = Simulation::new(params.clone(), particles)?;
//!     sim.run(mdl, &mut NullLogger, None)
//! });
//! let out = outcomes.into_iter().next().unwrap()?;
//! assert_eq!(out.records.len(), 3); // the start, then one per step
//! assert!(out.snapshots[0].ends_with("plummer.000002"));
//! let de = (out.records[2].total - out.records[0].total) / out.records[0].total;
//! assert!(de.abs() < 1e-3);
//! std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```
//!
//! # A base step
//!
//! [`Simulation::step`] advances one base step `dt` with the hierarchical
//! KDK leapfrog of [`crate::leapfrog`], in GASOLINE's order (`msrTopStepKDK`):
//! at the start of each level, new rungs for the particles whose step
//! starts (EpsAccStep, DensityStep and the Courant hook, see
//! [`crate::timestep`]); half kick; either the two sub-levels or a drift of
//! every particle followed by the force calculation for the particles whose
//! step ends — domain decomposition when enough of them are active, tree
//! build and gravity (all particles are sources, only active ones get
//! forces), the SPH hooks — and the closing half kick.
//!
//! Domain decomposition (ORB, [`benzine_tree::domain::decompose`]) runs
//! before a force calculation on more than one rank when at least
//! [`DECOMPOSE_FRACTION`] of all particles are active, weighted by the work
//! of the last force calculation; for smaller active sets the particles
//! stay where they are (correct, only less balanced), as GASOLINE's
//! `dFracNoDomainDecomp` does.
//!
//! # Frames and stored velocities
//!
//! Physical runs store the velocity dx/dt in [`Particles::vel`]. Comoving
//! runs store the canonical momentum per unit mass `p = a^2 dx/dt` there
//! (comoving positions), and convert at the boundary:
//! [`Simulation::new_at`] and [`Simulation::from_input`] take dx/dt (Tipsy's
//! convention, GASOLINE's too), snapshots write dx/dt with the header time
//! a. Time is code time t in both (cosmic time since the big bang in
//! comoving runs); the base step is `run.dt`, or in comoving runs with
//! `cosmology.redshift_final` set, `(t(a_final) - t_start) / n_steps`.
//!
//! Substep times are integer ticks within the base step
//! ([`crate::rungs::TICKS_PER_STEP`]): time = `t_start + dt * (step +
//! tick / TICKS_PER_STEP)`, computed afresh each time, so no round-off
//! accumulates and a restarted run computes the very same times.
//!
//! # Output
//!
//! - Snapshots: Tipsy standard binary `output.%06d` (base step number),
//!   written as GASOLINE writes them: particles gathered to rank 0 and
//!   sorted by id, header time a (comoving) or t, velocities dx/dt, gas
//!   density and temperature from u with `gas_const`,
//!   `mean_molecular_weight` and `gamma`, softening in `eps` (gas:
//!   `hsmooth`), potential in `phi` (comoving potential in comoving runs).
//!   With gas, Tipsy ASCII arrays beside it (one value per particle, the
//!   file's order, zero for non-gas; pynbody loads them by name):
//!   `output.%06d.smoothlength` (h), `.pressure` and `.uDot` (du/dt).
//! - With `run.snapshot_format = "hdf5"`, the snapshot is instead
//!   `output.%06d.hdf5` in the GADGET/SWIFT layout
//!   ([`benzine_io::gadget_hdf5`]): the same particles, order and values in
//!   float64 code units (velocities dx/dt, header `Time` a or t), all gas
//!   fields in the one file, the unit attributes from `run.mass_unit_msun`
//!   and `run.length_unit_kpc` when set, the parameters in `/Parameters`.
//!   With `run.snapshot_files = "per_rank"` on more than one rank, each
//!   rank writes its own particles (by id) to `output.%06d.K.hdf5`, K its
//!   rank, a GADGET multi-file set (`NumFilesPerSnapshot` = ranks); the
//!   readers take the set whole, given any file or `output.%06d.hdf5`, as
//!   the one file of the same particles.
//! - Checkpoints ([`crate::checkpoint`]): `output.chk`, overwritten
//!   atomically every `run.checkpoint_interval` base steps and when a stop
//!   is requested ([`crate::stop`]). Restarting from one with the same
//!   number of ranks continues bit for bit.
//!
//! # Gas
//!
//! [`Simulation::new`], [`Simulation::new_at`], [`Simulation::from_input`]
//! and [`Simulation::restart`] run with GASOLINE's SPH ([`SphHydro`]),
//! which evolves the gas particles when `gas.enabled` and does nothing
//! otherwise; [`Simulation::with_hydro`] takes any other [`Hydro`]. One
//! tree per force calculation serves gravity, DensityStep's neighbour
//! search and SPH (a geometry-only build in the SPH box when gravity is
//! off).

use std::path::PathBuf;
use std::time::Instant;

use benzine_io::gadget_hdf5::{
    FilePart, GadgetIcOptions, Hdf5Input, Hdf5WriteOptions, SnapshotHeader, is_hdf5,
    read_hdf5_input, set_file_name, write_hdf5_snapshot, write_hdf5_snapshot_part,
};
use benzine_io::tipsy::{
    TemperatureUnits, TipsyReadOptions, TipsyWriteOptions, read_tipsy, write_tipsy,
};
use benzine_io::tipsy_array::write_scalar_array;
use benzine_io::units::{KM_S, MPC_CM};
use benzine_mdl::{CacheStats, Mdl, MdlExt, Rank, ReduceOp};
use benzine_particles::{Kind, ParticleRecord, Particles, Rung};
use benzine_tree::domain::{Aabb, OrbOptions, decompose};
use benzine_tree::global::{FrameOrigin, GlobalTree, TreeOptions};
use benzine_tree::gravity::{
    GravityOptions, gravity_collective_from, gravity_on_tree, tree_options,
};
use benzine_tree::neighbours::{KnnSelect, NeighbourOptions, knn_on_tree};

use crate::checkpoint::{Checkpoint, CosmicEnergy, read_checkpoint, write_checkpoint};
use crate::cosmology::{Cosmology, Frame, redshift};
use crate::error::IntegrateError;
use crate::hydro::{Hydro, HydroContext};
use crate::leapfrog::{self, Kdk};
use crate::logger::{LogRecord, Logger, PhaseTimes};
use crate::params::{Params, SnapshotFiles, SnapshotFormat};
use crate::rungs::{self, MAX_RUNG_LIMIT, TICKS_PER_STEP};
use crate::sph::SphHydro;
use crate::stop::StopFlag;
use crate::timestep;

/// Domain decomposition runs before a force calculation when at least this
/// fraction of all particles is active (and there is more than one rank).
pub const DECOMPOSE_FRACTION: f64 = 0.1;

/// When a run starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum Start {
    /// At code time t (physical runs; cosmic time in comoving runs).
    Time(f64),
    /// At expansion factor a (comoving runs; the Tipsy header time).
    Expansion(f64),
}

/// The gravity options of `params` (validated by the tree itself):
/// opening angle, order, G, bucket size, and the periodic box with its
/// replica layers (Ewald cut-offs at the tree's defaults, GASOLINE's).
pub fn gravity_options(params: &Params) -> Result<GravityOptions, IntegrateError> {
    let g = &params.gravity;
    Ok(GravityOptions {
        theta: g.theta,
        order: g.order,
        g: g.g,
        n_bucket: g.n_bucket,
        n_group: g.n_group,
        periodic: g.periodic,
        n_replicas: g.n_replicas,
        grav_step: params.run.grav_step,
        rel_tol: g.rel_tol_for(params.cosmology.comoving),
        precision: g.precision,
        walk: g.walk,
        // Options added to the tree later take their defaults.
        ..GravityOptions::default()
    })
}

/// The opening angle at expansion factor `a`: `gravity.theta2` from
/// `gravity.a_switch_theta` on in comoving runs, `gravity.theta` before it
/// and in physical runs (GASOLINE's and ChaNGa's `dTheta`, `dTheta2`,
/// `daSwitchTheta`).
///
/// ```
/// use benzine_integrate::params::Params;
/// use benzine_integrate::simulation::theta_at;
/// let mut p = Params::default();
/// p.gravity.theta = 0.5;
/// p.gravity.theta2 = Some(0.7);
/// p.gravity.a_switch_theta = 0.25;
/// assert_eq!(theta_at(&p, 0.1), 0.5); // physical run: theta throughout
/// p.cosmology.comoving = true;
/// assert_eq!((theta_at(&p, 0.1), theta_at(&p, 0.25)), (0.5, 0.7));
/// p.gravity.theta2 = None;
/// assert_eq!(theta_at(&p, 0.9), 0.5);
/// ```
pub fn theta_at(params: &Params, a: f64) -> f64 {
    let g = &params.gravity;
    match g.theta2 {
        Some(t2) if params.cosmology.comoving && a >= g.a_switch_theta => t2,
        _ => g.theta,
    }
}

fn param_err(name: &'static str, value: impl ToString, reason: &str) -> IntegrateError {
    IntegrateError::Param {
        name,
        value: value.to_string(),
        reason: reason.to_string(),
    }
}

/// The parameter module's checks, then what the driver relies on.
fn check_params(p: &Params) -> Result<(), IntegrateError> {
    p.validate()?;
    let r = &p.run;
    if r.max_rung > MAX_RUNG_LIMIT {
        return Err(param_err(
            "run.max_rung",
            r.max_rung,
            &format!("must be at most {MAX_RUNG_LIMIT}"),
        ));
    }
    let any_criterion = r.eps_acc_step || r.density_step || r.grav_step || p.gas.enabled;
    if any_criterion && !(r.eta.is_finite() && r.eta > 0.0) {
        return Err(param_err("run.eta", r.eta, "must be positive and finite"));
    }
    if let Some(s) = p.gravity.softening
        && !(s.is_finite() && s >= 0.0)
    {
        return Err(param_err("gravity.softening", s, "must be finite and >= 0"));
    }
    if r.snapshot_format == SnapshotFormat::Hdf5 && !benzine_io::gadget_hdf5::ENABLED {
        return Err(param_err(
            "run.snapshot_format",
            "\"hdf5\"",
            "this benzine was built without HDF5 support: rebuild with \
             `--features benzine-io/hdf5` (needs the system HDF5 library, Debian: \
             libhdf5-dev), or set run.snapshot_format = \"tipsy\"",
        ));
    }
    if r.snapshot_files == SnapshotFiles::PerRank && r.snapshot_format != SnapshotFormat::Hdf5 {
        return Err(param_err(
            "run.snapshot_files",
            "\"per_rank\"",
            "one file per rank is written for HDF5 snapshots only: set run.snapshot_format = \
             \"hdf5\", or run.snapshot_files = \"single\"",
        ));
    }
    Ok(())
}

/// The periodic box sides (code length, comoving in comoving runs): the
/// cube of `gravity.periodic` or the SPH box `gas.periodic_box`; positions
/// are kept in `[-L/2, L/2)` along each axis.
pub fn periodic_box(p: &Params) -> Option<[f64; 3]> {
    p.gravity.periodic.map(|l| [l; 3]).or(p.gas.periodic_box)
}

/// Counters and timers of the base step in progress.
#[derive(Clone, Copy, Debug, Default)]
struct StepStats {
    force_evaluations: u64,
    force_calculations: u64,
    times: PhaseTimes,
    /// This rank's read-cache traffic in the step's force calculations.
    cache: CacheStats,
}

/// What [`Simulation::run`] did.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RunOutcome {
    /// The record of the starting state, then one per base step.
    pub records: Vec<LogRecord>,
    /// Snapshots written, in order.
    pub snapshots: Vec<PathBuf>,
    /// Checkpoints written, in order.
    pub checkpoints: Vec<PathBuf>,
    /// Whether a stop request ended the run early (after writing a
    /// checkpoint).
    pub interrupted: bool,
}

/// One rank's share of a run: its particles, the clock and the parameters.
pub struct Simulation<H: Hydro = SphHydro> {
    params: Params,
    frame: Frame,
    gravity: GravityOptions,
    particles: Particles,
    hydro: H,
    t_start: f64,
    dt: f64,
    step: u64,
    started: bool,
    cosmic: CosmicEnergy,
    stats: StepStats,
    /// GravStep's `min r^3 / (m_i + m_j)` of each particle from the last
    /// force calculation (NaN where none was computed), indexed like the
    /// particles until the next domain decomposition.
    grav_r3: Vec<f64>,
    /// DensityStep's kernel density of each particle from its `n_smooth`
    /// nearest neighbours (of every kind) at the last force calculation
    /// (NaN where none was computed), indexed like `grav_r3`; used for the
    /// particles without an SPH density (dark matter, stars).
    knn_rho: Vec<f64>,
    /// What reading the input said (the conversions of GADGET initial
    /// conditions), on rank 0; empty otherwise.
    input_notes: Vec<String>,
    /// Set by [`Simulation::from_checkpoint`]: `grav_r3` and `knn_rho` are
    /// not in the checkpoint, so the first step recomputes them from the
    /// checkpoint's (synchronised) positions, as the uninterrupted run had
    /// them from its last force calculation, where every particle was
    /// active.
    refresh_rung_data: bool,
}

impl Simulation<SphHydro> {
    /// A run of `particles` (this rank's; velocities dx/dt) starting at
    /// time 0, with SPH for the gas when `gas.enabled`. Comoving runs need
    /// [`Simulation::new_at`].
    pub fn new(params: Params, particles: Particles) -> Result<Simulation, IntegrateError> {
        if params.cosmology.comoving {
            return Err(param_err(
                "cosmology.comoving",
                true,
                "a comoving run needs its starting expansion factor: use Simulation::new_at \
                 with Start::Expansion, or Simulation::from_input",
            ));
        }
        Simulation::with_hydro(params, particles, Start::Time(0.0), SphHydro::new())
    }

    /// A run of `particles` (this rank's; velocities dx/dt) starting at
    /// `start`, with SPH for the gas when `gas.enabled`.
    pub fn new_at(
        params: Params,
        particles: Particles,
        start: Start,
    ) -> Result<Simulation, IntegrateError> {
        Simulation::with_hydro(params, particles, start, SphHydro::new())
    }

    /// A run of the file `params.run.input`, read on rank 0 and dealt out
    /// to the ranks in file order (domain decomposition sorts them on the
    /// first step). The file is Tipsy, or HDF5 when it starts with HDF5's
    /// signature (whatever its name): a benzine HDF5 snapshot, or GADGET
    /// initial conditions converted with `run.mass_unit_msun` and
    /// `run.length_unit_kpc` ([`Simulation::input_notes`] says how). The
    /// header time is the start: a in comoving runs, t otherwise.
    /// Collective.
    pub fn from_input<M: Mdl>(mdl: &M, params: Params) -> Result<Simulation, IntegrateError> {
        let (particles, time, notes) = read_and_scatter(mdl, &params)?;
        let start = if params.cosmology.comoving {
            Start::Expansion(time)
        } else {
            Start::Time(time)
        };
        let mut sim = Simulation::new_at(params, particles, start)?;
        sim.input_notes = notes;
        Ok(sim)
    }

    /// Continue the run saved in the checkpoint at `path` (every rank reads
    /// it). With as many ranks as wrote it, each rank takes back exactly
    /// its particles, and the run continues bit for bit. Collective only in
    /// that an error on one rank is reported on all.
    pub fn restart<M: Mdl>(
        mdl: &M,
        path: impl Into<PathBuf>,
    ) -> Result<Simulation, IntegrateError> {
        let path = path.into();
        let ck = read_checkpoint(&path);
        if !mdl.all_ok(ck.is_ok()) {
            ck?;
            return Err(IntegrateError::OtherRank);
        }
        Simulation::from_checkpoint(mdl, ck?, SphHydro::new())
    }
}

impl<H: Hydro> Simulation<H> {
    /// A run of `particles` (this rank's; velocities dx/dt) with SPH hooks
    /// `hydro`, starting at `start`.
    pub fn with_hydro(
        params: Params,
        mut particles: Particles,
        start: Start,
        hydro: H,
    ) -> Result<Simulation<H>, IntegrateError> {
        check_params(&params)?;
        if params.gas.enabled && !hydro.evolves_gas() {
            return Err(IntegrateError::Unsupported {
                what: "SPH (gas.enabled)",
                reason: "this run was built without SPH hooks that evolve gas",
            });
        }
        let gravity = gravity_options(&params)?;
        gravity.validate()?;
        particles.validate()?;
        let frame = if params.cosmology.comoving {
            Frame::Comoving(Cosmology::from_params(&params.cosmology)?)
        } else {
            Frame::Physical
        };
        let t_start = match (start, frame) {
            (Start::Time(t), _) if t.is_finite() => t,
            (Start::Time(t), _) => return Err(param_err("start time", t, "must be finite")),
            (Start::Expansion(a), Frame::Comoving(c)) => c.time_of(a)?,
            (Start::Expansion(a), Frame::Physical) => {
                return Err(param_err(
                    "start expansion factor",
                    a,
                    "a physical run (cosmology.comoving = false) starts at a time, not an \
                     expansion factor",
                ));
            }
        };
        let dt = match (frame, params.cosmology.redshift_final) {
            (Frame::Comoving(c), Some(z)) => {
                if params.run.n_steps == 0 {
                    return Err(param_err(
                        "run.n_steps",
                        0,
                        "must be positive to reach cosmology.redshift_final",
                    ));
                }
                let t_end = c.time_of(1.0 / (1.0 + z))?;
                if t_end <= t_start {
                    return Err(param_err(
                        "cosmology.redshift_final",
                        z,
                        "lies before the start of the run",
                    ));
                }
                (t_end - t_start) / params.run.n_steps as f64
            }
            _ => params.run.dt,
        };
        if !(dt.is_finite() && dt > 0.0) {
            return Err(param_err("run.dt", dt, "must be positive and finite"));
        }
        if let Some(eps) = params.gravity.softening {
            particles.eps.iter_mut().for_each(|e| *e = eps);
        }
        if let Frame::Comoving(c) = frame {
            let a = c.expansion_at(t_start)?;
            for v in &mut particles.vel {
                for x in v.iter_mut() {
                    *x *= a * a;
                }
            }
        }
        for r in &mut particles.rung {
            *r = Rung(0);
        }
        // The run starts synchronised: the predicted gas quantities are
        // the state itself (velocities as stored, canonical in comoving
        // runs), and no gas step is known yet.
        let (vel, kind) = (&particles.vel, &particles.kind);
        if let Some(g) = particles.gas.as_mut() {
            for i in 0..kind.len() {
                if kind[i] == Kind::Gas {
                    g.vel_pred[i] = vel[i];
                    g.u_pred[i] = g.u[i];
                    g.dt[i] = f64::INFINITY;
                }
            }
        }
        Ok(Simulation {
            params,
            frame,
            gravity,
            particles,
            hydro,
            t_start,
            dt,
            step: 0,
            started: false,
            cosmic: CosmicEnergy::default(),
            stats: StepStats::default(),
            grav_r3: Vec::new(),
            knn_rho: Vec::new(),
            refresh_rung_data: false,
            input_notes: Vec::new(),
        })
    }

    /// Continue from a checkpoint read on every rank (see
    /// [`Simulation::restart`]); the checkpoint's parameters may have been
    /// edited (e.g. `n_steps`) before.
    pub fn from_checkpoint<M: Mdl>(
        mdl: &M,
        ck: Checkpoint,
        hydro: H,
    ) -> Result<Simulation<H>, IntegrateError> {
        let me = mdl.rank().0;
        let p = mdl.size();
        let (lo, hi) = if ck.rank_counts.len() == p {
            let lo: u64 = ck.rank_counts[..me].iter().sum();
            (lo as usize, (lo + ck.rank_counts[me]) as usize)
        } else {
            let n = ck.records.len();
            (n * me / p, n * (me + 1) / p)
        };
        let params = ck.params;
        check_params(&params)?;
        let gravity = gravity_options(&params)?;
        let frame = if params.cosmology.comoving {
            Frame::Comoving(Cosmology::from_params(&params.cosmology)?)
        } else {
            Frame::Physical
        };
        let particles = Particles::from_records(&ck.records[lo..hi]);
        Ok(Simulation {
            params,
            frame,
            gravity,
            particles,
            hydro,
            t_start: ck.t_start,
            dt: ck.dt,
            step: ck.step,
            started: true,
            cosmic: ck.cosmic,
            stats: StepStats::default(),
            grav_r3: Vec::new(),
            knn_rho: Vec::new(),
            refresh_rung_data: true,
            input_notes: Vec::new(),
        })
    }

    /// The parameters.
    pub fn params(&self) -> &Params {
        &self.params
    }

    /// The frame (physical, or comoving in a cosmology).
    pub fn frame(&self) -> &Frame {
        &self.frame
    }

    /// This rank's particles as stored: velocities are canonical momenta
    /// `a^2 dx/dt` in comoving runs (see the module docs).
    pub fn particles(&self) -> &Particles {
        &self.particles
    }

    /// This rank's particles with velocities dx/dt (a copy).
    pub fn particles_dx_dt(&self) -> Result<Particles, IntegrateError> {
        let mut p = self.particles.clone();
        if self.frame.is_comoving() {
            let a = self.expansion()?;
            let f = 1.0 / (a * a);
            for v in &mut p.vel {
                for x in v.iter_mut() {
                    *x *= f;
                }
            }
        }
        Ok(p)
    }

    /// Base steps done.
    pub fn step_number(&self) -> u64 {
        self.step
    }

    /// The time now, code units.
    pub fn time(&self) -> f64 {
        self.time_at(0)
    }

    /// The base step, code time.
    pub fn dt(&self) -> f64 {
        self.dt
    }

    /// The expansion factor now (1 in physical runs).
    pub fn expansion(&self) -> Result<f64, IntegrateError> {
        self.frame.expansion_at(self.time())
    }

    /// The SPH hooks.
    pub fn hydro(&self) -> &H {
        &self.hydro
    }

    /// What reading `run.input` reported (the unit conversions of GADGET
    /// initial conditions, one line each), on rank 0.
    pub fn input_notes(&self) -> &[String] {
        &self.input_notes
    }

    fn time_at(&self, tick: u64) -> f64 {
        self.t_start + self.dt * (self.step as f64 + tick as f64 / TICKS_PER_STEP as f64)
    }

    /// The snapshot name of base step `step`: `output.%06d`, with `.hdf5`
    /// appended for `run.snapshot_format = "hdf5"`.
    pub fn snapshot_path(&self, step: u64) -> PathBuf {
        let mut s = self.params.run.output.clone().into_os_string();
        s.push(format!(".{step:06}"));
        if self.params.run.snapshot_format == SnapshotFormat::Hdf5 {
            s.push(".hdf5");
        }
        PathBuf::from(s)
    }

    /// The checkpoint name: `output.chk`.
    pub fn checkpoint_path(&self) -> PathBuf {
        let mut s = self.params.run.output.clone().into_os_string();
        s.push(".chk");
        PathBuf::from(s)
    }

    /// Forces for every particle at the start (and the first domain
    /// decomposition); done by the first step if not called. Collective.
    pub fn start<M: Mdl>(&mut self, mdl: &M) -> Result<(), IntegrateError> {
        if self.started {
            return Ok(());
        }
        {
            let mut s = Stepper {
                sim: self,
                mdl,
                pos_tick: 0,
            };
            s.forces(0, 0)?;
        }
        self.started = true;
        let (u_c, a) = self.potential_and_expansion(mdl)?;
        self.cosmic = CosmicEnergy {
            integral: 0.0,
            a_prev: a,
            u_prev: u_c,
            thermal_from_work: self.thermal_energy(mdl)?,
        };
        Ok(())
    }

    /// The thermal energy as the log counts it: `a^2 E_th` in comoving
    /// runs, `E_th` in physical ones. Collective.
    fn thermal_energy<M: Mdl>(&self, mdl: &M) -> Result<f64, IntegrateError> {
        let p = &self.particles;
        let local: f64 = p.gas.as_ref().map_or(0.0, |g| {
            (0..p.len())
                .filter(|&i| p.kind[i] == Kind::Gas)
                .map(|i| p.mass[i] * g.u[i])
                .sum()
        });
        let e = mdl.sum_f64(local);
        if self.frame.is_comoving() {
            let a = self.expansion()?;
            Ok(a * a * e)
        } else {
            Ok(e)
        }
    }

    fn potential_and_expansion<M: Mdl>(&self, mdl: &M) -> Result<(f64, f64), IntegrateError> {
        let p = &self.particles;
        let local: f64 = (0..p.len()).map(|i| 0.5 * p.mass[i] * p.pot[i]).sum();
        Ok((mdl.sum_f64(local), self.expansion()?))
    }

    /// Advance one base step; returns its log record. Collective.
    pub fn step<M: Mdl>(&mut self, mdl: &M) -> Result<LogRecord, IntegrateError> {
        let t0 = Instant::now();
        self.start(mdl)?;
        self.stats = StepStats::default();
        if self.refresh_rung_data {
            self.refresh_rung_data = false;
            if self.params.run.grav_step && self.params.gravity.enabled {
                let p = &self.particles;
                let opts = GravityOptions {
                    theta: theta_at(&self.params, self.expansion()?),
                    ..self.gravity
                };
                // (With the relative criterion, from the checkpoint's
                // accelerations; the walk's GravStep pairs are theta's and
                // do not depend on them.)
                let r = gravity_collective_from(
                    mdl,
                    &p.pos,
                    &p.mass,
                    &p.eps,
                    None,
                    Some(&p.acc),
                    &opts,
                )?;
                self.grav_r3 = r.min_r3_over_m;
            }
            if self.params.run.density_step {
                let tree = build_tree(mdl, &self.params, &self.gravity, &self.particles)?;
                if let Some(rho) = knn_density(mdl, &self.params, &tree, &self.particles)? {
                    self.knn_rho = rho;
                }
            }
        }
        {
            let mut s = Stepper {
                sim: self,
                mdl,
                pos_tick: 0,
            };
            leapfrog::base_step(&mut s)?;
        }
        self.step += 1;
        let t_out = Instant::now();
        // The energy check's heat from the work of the pressure and
        // viscous forces, summed over the ranks in rank order.
        let work = self.hydro.take_work();
        self.cosmic.thermal_from_work += mdl.sum_f64(work);
        // Layzer–Irvine: one trapezoid panel of int U_c da per base step.
        if self.frame.is_comoving() {
            let (u_c, a) = self.potential_and_expansion(mdl)?;
            self.cosmic.integral += 0.5 * (a - self.cosmic.a_prev) * (u_c + self.cosmic.u_prev);
            self.cosmic.a_prev = a;
            self.cosmic.u_prev = u_c;
        }
        self.stats.times.output += t_out.elapsed().as_secs_f64();
        self.stats.times.total = t0.elapsed().as_secs_f64();
        self.record(mdl)
    }

    /// The log record of the current state (energies, momenta, rungs) with
    /// the counters of the last step. Collective.
    pub fn record<M: Mdl>(&self, mdl: &M) -> Result<LogRecord, IntegrateError> {
        let p = &self.particles;
        let mut sums = [0.0f64; 9];
        for i in 0..p.len() {
            let m = p.mass[i];
            let (x, v) = (p.pos[i], p.vel[i]);
            sums[0] += 0.5 * m * (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]);
            sums[1] += 0.5 * m * p.pot[i];
            if let Some(g) = &p.gas
                && p.kind[i] == Kind::Gas
            {
                sums[2] += m * g.u[i];
            }
            for k in 0..3 {
                sums[3 + k] += m * v[k];
            }
            sums[6] += m * (x[1] * v[2] - x[2] * v[1]);
            sums[7] += m * (x[2] * v[0] - x[0] * v[2]);
            sums[8] += m * (x[0] * v[1] - x[1] * v[0]);
        }
        mdl.all_reduce(&mut sums, ReduceOp::Sum);
        let mut counts = rungs::counts(&p.rung, self.params.run.max_rung);
        mdl.all_reduce(&mut counts, ReduceOp::Sum);
        let t = self.stats.times;
        let mut wall = [
            t.kick, t.drift, t.domain, t.gravity, t.hydro, t.timestep, t.output, t.total,
        ];
        mdl.all_reduce(&mut wall, ReduceOp::Max);
        let c = self.stats.cache;
        let mut cache = [c.requests, c.hits, c.misses, c.bytes];
        mdl.all_reduce(&mut cache, ReduceOp::Sum);
        let a = self.expansion()?;
        let thermal_from_work = self.cosmic.thermal_from_work;
        let (kinetic, potential, thermal, cosmic) = if self.frame.is_comoving() {
            (sums[0], a * sums[1], a * a * sums[2], self.cosmic.integral)
        } else {
            (sums[0], sums[1], sums[2], 0.0)
        };
        Ok(LogRecord {
            step: self.step,
            time: self.time(),
            a,
            redshift: self.frame.is_comoving().then(|| redshift(a)),
            rung_counts: counts,
            force_evaluations: self.stats.force_evaluations,
            force_calculations: self.stats.force_calculations,
            cache: CacheStats {
                requests: cache[0],
                hits: cache[1],
                misses: cache[2],
                bytes: cache[3],
                ..CacheStats::default()
            },
            kinetic,
            potential,
            thermal,
            cosmic,
            total: kinetic + potential + thermal - cosmic,
            thermal_from_work,
            total_from_work: kinetic + potential + thermal_from_work - cosmic,
            momentum: [sums[3], sums[4], sums[5]],
            angular_momentum: [sums[6], sums[7], sums[8]],
            wall: PhaseTimes {
                kick: wall[0],
                drift: wall[1],
                domain: wall[2],
                gravity: wall[3],
                hydro: wall[4],
                timestep: wall[5],
                output: wall[6],
                total: wall[7],
            },
        })
    }

    /// All particles gathered on rank 0 in rank order (other ranks get an
    /// empty list), plus every rank's count. Collective.
    fn gather<M: Mdl>(&self, mdl: &M) -> (Vec<ParticleRecord>, Vec<u64>) {
        let mine = self.particles.to_records();
        let mut send = vec![Vec::new(); mdl.size()];
        send[0] = mine;
        let recv = mdl.all_to_all_v(&send);
        let counts: Vec<u64> = mdl
            .all_gather(&[self.particles.len() as u64])
            .into_iter()
            .map(|v| v[0])
            .collect();
        (recv.into_iter().flatten().collect(), counts)
    }

    /// Write a snapshot of the current state to `path` in
    /// `run.snapshot_format` (rank 0 writes; particles sorted by id; see
    /// the module docs). HDF5 with `run.snapshot_files = "per_rank"` on
    /// more than one rank: every rank writes its own particles, sorted by
    /// id, to file `rank` of a set ([`benzine_io::gadget_hdf5::set_file_name`]),
    /// and a one-file snapshot of the same name left by an earlier run is
    /// removed (readers given the base name would take it for the set).
    /// Collective.
    pub fn write_snapshot<M: Mdl>(
        &self,
        mdl: &M,
        path: impl Into<PathBuf>,
    ) -> Result<(), IntegrateError> {
        let path = path.into();
        if self.params.run.snapshot_format == SnapshotFormat::Hdf5
            && self.params.run.snapshot_files == SnapshotFiles::PerRank
            && mdl.size() > 1
        {
            return self.write_hdf5_part(mdl, &path);
        }
        let (records, _) = self.gather(mdl);
        let result = if mdl.rank() != Rank(0) {
            Ok(())
        } else if self.params.run.snapshot_format == SnapshotFormat::Hdf5 {
            self.write_hdf5_records(&path, records, None)
        } else {
            self.write_tipsy_records(&path, records)
        };
        agree(mdl, result)
    }

    /// This rank's file of a per-rank HDF5 snapshot set. Collective.
    fn write_hdf5_part<M: Mdl>(
        &self,
        mdl: &M,
        path: &std::path::Path,
    ) -> Result<(), IntegrateError> {
        let mine = [Kind::Gas, Kind::Dark, Kind::Star].map(|k| self.particles.count(k) as u64);
        let mut total = [0u64; 6];
        for counts in mdl.all_gather(&mine) {
            for (t, c) in [0, 1, 4].into_iter().zip(counts) {
                total[t] += c;
            }
        }
        let part = FilePart {
            index: mdl.rank().0,
            files: mdl.size(),
            total,
        };
        let file = set_file_name(path, part.index);
        let result = self.write_hdf5_records(&file, self.particles.to_records(), Some(&part));
        agree(mdl, result)?;
        let stale = if mdl.rank() == Rank(0) && path.exists() {
            std::fs::remove_file(path).map_err(|e| {
                IntegrateError::Io(benzine_io::IoError::Io {
                    path: path.to_path_buf(),
                    source: e,
                })
            })
        } else {
            Ok(())
        };
        agree(mdl, stale)
    }

    /// The store a snapshot holds (every format): the records by id, with
    /// velocities dx/dt (the canonical a^2 dx/dt over a^2 in comoving
    /// runs), and the header time (a when comoving, else the code time).
    fn snapshot_store(
        &self,
        records: &mut [ParticleRecord],
    ) -> Result<(Particles, f64), IntegrateError> {
        records.sort_by_key(|r| r.id);
        let mut p = Particles::from_records(records);
        if !self.frame.is_comoving() {
            return Ok((p, self.time()));
        }
        let a = self.expansion()?;
        let f = 1.0 / (a * a);
        for v in &mut p.vel {
            for x in v.iter_mut() {
                *x *= f;
            }
        }
        Ok((p, a))
    }

    fn write_tipsy_records(
        &self,
        path: &std::path::Path,
        mut records: Vec<ParticleRecord>,
    ) -> Result<(), IntegrateError> {
        let (p, header_time) = self.snapshot_store(&mut records)?;
        let cooled = self.cooling_state(&p)?;
        let opts = TipsyWriteOptions {
            temperature: self.temperature_units(),
            gas_temperature: cooled.as_ref().map(|c| &c[0][..]),
            ..TipsyWriteOptions::default()
        };
        write_tipsy(path, header_time, &p, &opts)?;
        if let Some(g) = &p.gas
            && p.kind.contains(&Kind::Gas)
        {
            // The SPH fields Tipsy has no place for, as auxiliary arrays
            // beside the snapshot (pynbody reads `<snapshot>.<name>`), in
            // the file's order: gas, dark, stars, each by id (`write_tipsy`
            // groups the id-sorted store stably by kind).
            let mut order: Vec<usize> = (0..p.len()).collect();
            order.sort_by_key(|&i| p.kind[i]);
            let gas_or_zero = |v: &[f64]| -> Vec<f64> {
                order
                    .iter()
                    .map(|&i| if p.kind[i] == Kind::Gas { v[i] } else { 0.0 })
                    .collect()
            };
            let mut arrays = vec![
                ("smoothlength", &g.h),
                ("pressure", &g.pressure),
                ("uDot", &g.du_dt),
            ];
            // GASOLINE's bDoIonOutput arrays.
            if let Some(c) = &cooled
                && self.params.gas.ion_output
            {
                arrays.extend([("HI", &c[1]), ("HeI", &c[2]), ("HeII", &c[3])]);
            }
            for (name, values) in arrays {
                let mut aux = path.as_os_str().to_owned();
                aux.push(format!(".{name}"));
                write_scalar_array(PathBuf::from(aux), &gas_or_zero(values))?;
            }
        }
        Ok(())
    }

    fn write_hdf5_records(
        &self,
        path: &std::path::Path,
        mut records: Vec<ParticleRecord>,
        part: Option<&FilePart>,
    ) -> Result<(), IntegrateError> {
        let (p, time) = self.snapshot_store(&mut records)?;
        let cooled = self.cooling_state(&p)?;
        let comoving = self.frame.is_comoving();
        let units = self.params.run.units();
        let c = &self.params.cosmology;
        // h = H0 / (100 km/s/Mpc), H0 in code units (1 / code time).
        let hubble_param = match units {
            Some(u) if comoving => c.hubble0 / u.time_s * MPC_CM / KM_S / 100.0,
            _ => 0.0,
        };
        let header = SnapshotHeader {
            time,
            comoving,
            box_size: self.params.gravity.periodic.unwrap_or(0.0),
            omega0: c.omega_matter,
            omega_lambda: c.omega_lambda,
            hubble_param,
        };
        let parameters = flat_parameters(&self.params);
        let opts = Hdf5WriteOptions {
            units,
            temperature: self.temperature_units(),
            compression: self.params.run.hdf5_compression.min(9) as u8,
            parameters: &parameters,
            stars: None,
            gas_temperature: cooled.as_ref().map(|c| &c[0][..]),
            ion_fractions: cooled
                .as_ref()
                .filter(|_| self.params.gas.ion_output)
                .map(|c| [&c[1][..], &c[2][..], &c[3][..]]),
        };
        match part {
            Some(part) => write_hdf5_snapshot_part(path, &header, &p, &opts, part)?,
            None => write_hdf5_snapshot(path, &header, &p, &opts)?,
        }
        Ok(())
    }

    /// In a cooling run, the temperature (K) and the HI, HeI and HeII
    /// fractions of every gas particle of the store `p` (zero for other
    /// kinds): the carried ones out of equilibrium, else the equilibrium at
    /// its density and `u` at the current time.
    fn cooling_state(&self, p: &Particles) -> Result<Option<[Vec<f64>; 4]>, IntegrateError> {
        let Some(g) = p.gas.as_ref() else {
            return Ok(None);
        };
        if !(self.params.gas.cooling && self.params.gas.enabled) {
            return Ok(None);
        }
        let a = self.expansion()?;
        let (cooling, units) = crate::sph::run_cooling(&self.params, a)?;
        let mut out = [
            vec![0.0; p.len()],
            vec![0.0; p.len()],
            vec![0.0; p.len()],
            vec![0.0; p.len()],
        ];
        for i in (0..p.len()).filter(|&i| p.kind[i] == Kind::Gas) {
            let rho = crate::sph::physical_density(&self.params, g.rho[i], a);
            // Out of equilibrium, the carried species (once set) give mu
            // and the fractions; otherwise the equilibrium at (rho, u).
            let (t, ion) = if self.params.gas.non_equilibrium && g.ions[i] != [0.0; 5] {
                let sp = benzine_sph::cooling::Species::from_array(g.ions[i]);
                (sp.temperature(g.u[i] * units.energy_erg_g), sp.ionisation())
            } else {
                benzine_sph::cooling::particle_state(&cooling, &units, rho, g.u[i]).map_err(
                    |e| IntegrateError::Gas {
                        id: p.id[i],
                        reason: format!("its temperature for the snapshot: {e}"),
                    },
                )?
            };
            out[0][i] = t;
            out[1][i] = ion.x_hi;
            out[2][i] = ion.x_hei;
            out[3][i] = ion.x_heii;
        }
        Ok(Some(out))
    }

    fn temperature_units(&self) -> TemperatureUnits {
        TemperatureUnits {
            gas_const: self.params.gas.gas_const,
            mean_molecular_weight: self.params.gas.mean_molecular_weight,
            gamma: self.params.gas.gamma,
        }
    }

    /// The checkpoint of the current state (particles of every rank, in
    /// rank order, on rank 0; other ranks get one with no particles).
    /// Collective.
    pub fn checkpoint<M: Mdl>(&mut self, mdl: &M) -> Result<Checkpoint, IntegrateError> {
        self.start(mdl)?;
        let (records, rank_counts) = self.gather(mdl);
        Ok(Checkpoint {
            params: self.params.clone(),
            step: self.step,
            time: self.time(),
            t_start: self.t_start,
            dt: self.dt,
            cosmic: self.cosmic,
            rank_counts,
            records,
        })
    }

    /// Write a checkpoint of the current state to `path` (rank 0 writes).
    /// Collective.
    pub fn write_checkpoint<M: Mdl>(
        &mut self,
        mdl: &M,
        path: impl Into<PathBuf>,
    ) -> Result<(), IntegrateError> {
        let path = path.into();
        let ck = self.checkpoint(mdl)?;
        let result = if mdl.rank() == Rank(0) {
            write_checkpoint(&path, &ck)
        } else {
            Ok(())
        };
        agree(mdl, result)
    }

    /// Run to `run.n_steps` base steps: a log record per step (printed by
    /// `logger` on rank 0 every `run.log_interval` steps), snapshots every
    /// `run.output_interval` steps and at the end, checkpoints every
    /// `run.checkpoint_interval` steps. When `stop` is set (checked once per
    /// base step, agreed over ranks) the run writes a checkpoint and
    /// returns with `interrupted`. Collective.
    pub fn run<M: Mdl>(
        &mut self,
        mdl: &M,
        logger: &mut dyn Logger,
        stop: Option<&StopFlag>,
    ) -> Result<RunOutcome, IntegrateError> {
        self.run_with_outputs(mdl, logger, stop, |_, _, _, _| Ok(()))
    }

    /// [`Simulation::run`], calling `on_snapshot(mdl, self, path, logger)`
    /// on every rank after each snapshot is written (collective, like the
    /// writing): the driver's hook for analysis at outputs (`benzine run`
    /// with `[analysis]`), which keeps this crate free of the analysis
    /// code. The hook's error ends the run and is returned.
    pub fn run_with_outputs<M, E, F>(
        &mut self,
        mdl: &M,
        logger: &mut dyn Logger,
        stop: Option<&StopFlag>,
        mut on_snapshot: F,
    ) -> Result<RunOutcome, E>
    where
        M: Mdl,
        E: From<IntegrateError>,
        F: FnMut(&M, &Self, &std::path::Path, &mut dyn Logger) -> Result<(), E>,
    {
        let rank0 = mdl.rank() == Rank(0);
        let mut out = RunOutcome::default();
        self.start(mdl)?;
        let first = self.record(mdl)?;
        if rank0 {
            logger.log(&first);
        }
        out.records.push(first);
        let n_steps = self.params.run.n_steps;
        let every = |k: u64, n: u64| k > 0 && n.is_multiple_of(k);
        while self.step < n_steps {
            let mut rec = self.step(mdl)?;
            let t_out = Instant::now();
            let n = self.step;
            let mut wrote_checkpoint = false;
            if every(self.params.run.output_interval, n) || n == n_steps {
                let path = self.snapshot_path(n);
                self.write_snapshot(mdl, &path)?;
                if rank0 {
                    logger.message(&format!("snapshot {} written", path.display()));
                }
                on_snapshot(mdl, self, &path, logger)?;
                out.snapshots.push(path);
            }
            if every(self.params.run.checkpoint_interval, n) {
                let path = self.checkpoint_path();
                self.write_checkpoint(mdl, &path)?;
                out.checkpoints.push(path);
                wrote_checkpoint = true;
            }
            rec.wall.output += t_out.elapsed().as_secs_f64();
            if rank0 && every(self.params.run.log_interval, n) {
                logger.log(&rec);
            }
            out.records.push(rec);
            let stop_here = stop.is_some_and(StopFlag::is_set);
            if !mdl.all_ok(!stop_here) {
                if !wrote_checkpoint {
                    let path = self.checkpoint_path();
                    self.write_checkpoint(mdl, &path)?;
                    out.checkpoints.push(path);
                }
                if rank0 {
                    logger.message(&format!(
                        "stop requested: checkpoint {} written after step {n}",
                        self.checkpoint_path().display()
                    ));
                }
                out.interrupted = true;
                break;
            }
        }
        if rank0 {
            logger.finish();
        }
        Ok(out)
    }
}

/// `result` on every rank if it is `Ok` everywhere; otherwise the error
/// where it happened and [`IntegrateError::OtherRank`] elsewhere.
fn agree<M: Mdl, T>(mdl: &M, result: Result<T, IntegrateError>) -> Result<T, IntegrateError> {
    if mdl.all_ok(result.is_ok()) {
        result
    } else {
        Err(result.err().unwrap_or(IntegrateError::OtherRank))
    }
}

/// Every parameter as `("table.key", TOML value)`, in the order
/// [`Params::to_toml_string`] writes them (for HDF5's `/Parameters`).
fn flat_parameters(p: &Params) -> Vec<(String, String)> {
    let mut out = Vec::new();
    // to_toml_string writes valid TOML by construction (its round trip is
    // tested); a failure here would only lose the copy of the parameters.
    if let Ok(t) = p.to_toml_string().parse::<toml::Table>() {
        for (table, v) in &t {
            if let toml::Value::Table(inner) = v {
                for (k, v) in inner {
                    out.push((format!("{table}.{k}"), v.to_string()));
                }
            }
        }
    }
    out
}

/// Read `path` on rank 0: Tipsy, or HDF5 (a benzine snapshot or GADGET
/// initial conditions) when it starts with the HDF5 signature. Returns the
/// particles, the header time (a or t) and notes on conversions.
fn read_input(
    path: &std::path::Path,
    params: &Params,
) -> Result<(Particles, f64, Vec<String>), IntegrateError> {
    let temperature = TemperatureUnits {
        gas_const: params.gas.gas_const,
        mean_molecular_weight: params.gas.mean_molecular_weight,
        gamma: params.gas.gamma,
    };
    if !is_hdf5(path) {
        let opts = TipsyReadOptions {
            temperature,
            ..TipsyReadOptions::default()
        };
        let s = read_tipsy(path, &opts)?;
        return Ok((s.particles, s.time, Vec::new()));
    }
    let ic_opts = match (
        params.run.units(),
        params.run.mass_unit_msun,
        params.run.length_unit_kpc,
    ) {
        (Some(units), Some(msol_unit), Some(kpc_unit)) => Some(GadgetIcOptions {
            units,
            msol_unit,
            kpc_unit,
            softening: params.gravity.softening,
        }),
        _ => None,
    };
    match read_hdf5_input(path, ic_opts.as_ref())? {
        Hdf5Input::Snapshot(s) => Ok((s.particles, s.header.time, Vec::new())),
        Hdf5Input::Gadget(ic) => {
            if !params.cosmology.comoving {
                return Err(param_err(
                    "cosmology.comoving",
                    false,
                    &format!(
                        "{} holds GADGET initial conditions (comoving, Time = a = {}): set \
                         cosmology.comoving = true",
                        path.display(),
                        ic.a
                    ),
                ));
            }
            Ok((ic.particles, ic.a, ic.log))
        }
    }
}

/// Rank 0 reads `params.run.input` and deals the particles out in file
/// order, `n / P` to a rank; returns this rank's share, the header time and
/// (rank 0) the reader's notes.
fn read_and_scatter<M: Mdl>(
    mdl: &M,
    params: &Params,
) -> Result<(Particles, f64, Vec<String>), IntegrateError> {
    let p = mdl.size();
    let mut send = vec![Vec::new(); p];
    let mut time = vec![0.0f64];
    let read = if mdl.rank() == Rank(0) {
        match &params.run.input {
            None => Err(param_err(
                "run.input",
                "(none)",
                "names no initial conditions",
            )),
            Some(path) => read_input(path, params).map(Some),
        }
    } else {
        Ok(None)
    };
    let read = agree(mdl, read)?;
    let mut notes = Vec::new();
    if let Some((particles, t, read_notes)) = read {
        let n = particles.len();
        let records = particles.to_records();
        for (r, s) in send.iter_mut().enumerate() {
            *s = records[n * r / p..n * (r + 1) / p].to_vec();
        }
        time[0] = t;
        notes = read_notes;
    }
    let recv = mdl.all_to_all_v(&send);
    mdl.broadcast(Rank(0), &mut time);
    let mine: Vec<ParticleRecord> = recv.into_iter().flatten().collect();
    Ok((Particles::from_records(&mine), time[0], notes))
}

/// The tree of a force calculation: gravity's (its bucket size, periodic
/// cube and frame, with moments) when gravity is on, else a geometry-only
/// build in the SPH box (a cube or a rectangle). Collective.
fn build_tree<M: Mdl>(
    mdl: &M,
    params: &Params,
    gravity: &GravityOptions,
    p: &Particles,
) -> Result<GlobalTree, IntegrateError> {
    let opts = if params.gravity.enabled {
        tree_options(gravity)
    } else {
        let periodic = periodic_box(params);
        TreeOptions {
            n_bucket: gravity.n_bucket,
            periodic,
            // The driver keeps positions in [-L/2, L/2).
            origin: FrameOrigin::At(periodic.map_or([0.0; 3], |l| l.map(|x| -0.5 * x))),
            moments: false,
        }
    };
    Ok(GlobalTree::build(mdl, &p.pos, &p.mass, &p.eps, &opts)?)
}

/// DensityStep's density for particles without an SPH one (every
/// particle's entry filled): the M4 kernel density of the `n_smooth`
/// nearest neighbours (of every kind), on the force calculation's tree, or
/// `None` when DensityStep is off or every particle is gas with an SPH
/// density. Collective.
fn knn_density<M: Mdl>(
    mdl: &M,
    params: &Params,
    tree: &GlobalTree,
    p: &Particles,
) -> Result<Option<Vec<f64>>, IntegrateError> {
    let without = p
        .kind
        .iter()
        .filter(|&&k| k != Kind::Gas || p.gas.is_none())
        .count() as u64;
    if !params.run.density_step || mdl.sum_u64(without) == 0 {
        return Ok(None);
    }
    let opts = NeighbourOptions {
        n_smooth: params.gas.n_smooth,
        periodic: tree.periodic,
        lists: false,
        ..NeighbourOptions::default()
    };
    Ok(Some(
        knn_on_tree(mdl, tree, &p.mass, &KnnSelect::default(), &opts)?.rho,
    ))
}

/// The driver's side of the hierarchical KDK recursion for one base step.
struct Stepper<'a, M: Mdl, H: Hydro> {
    sim: &'a mut Simulation<H>,
    mdl: &'a M,
    /// The tick of the positions (the end of the last drift).
    pos_tick: u64,
}

impl<M: Mdl, H: Hydro> Stepper<'_, M, H> {
    fn ctx_time(&self, t: f64) -> Result<f64, IntegrateError> {
        self.sim.frame.expansion_at(t)
    }
}

impl<M: Mdl, H: Hydro> Kdk for Stepper<'_, M, H> {
    fn adjust_rungs(&mut self, floor: u8, tick: u64) -> Result<u8, IntegrateError> {
        let t0 = Instant::now();
        let sim = &mut *self.sim;
        let t = sim.time_at(tick);
        let a = sim.frame.expansion_at(t)?;
        let run = &sim.params.run;
        let (eta, g, dt_max, max_rung) = (run.eta, sim.params.gravity.g, sim.dt, run.max_rung);
        let p = &sim.particles;
        let ctx = HydroContext {
            params: &sim.params,
            frame: &sim.frame,
            time: t,
            a,
            base_step: sim.dt,
            closing: false,
        };
        let mut new = Vec::with_capacity(p.len());
        for i in 0..p.len() {
            let r = p.rung[i].0;
            if r < floor {
                new.push(r);
                continue;
            }
            let mut dt = None;
            // A gravity criterion: without gravity the acceleration is the
            // gas's own, which the Courant condition limits.
            if run.eps_acc_step && sim.params.gravity.enabled {
                dt = timestep::min_dt(dt, timestep::eps_acc_dt(eta, p.eps[i], p.acc[i], a));
            }
            if run.density_step {
                // Gas has its SPH density; other kinds the neighbour one.
                let rho = match &p.gas {
                    Some(gf) if p.kind[i] == Kind::Gas => Some(gf.rho[i]),
                    _ => sim.knn_rho.get(i).copied(),
                };
                if let Some(rho) = rho {
                    dt = timestep::min_dt(dt, timestep::density_dt(eta, g, rho, a));
                }
            }
            if run.grav_step
                && let Some(&r3) = sim.grav_r3.get(i)
            {
                dt = timestep::min_dt(dt, timestep::grav_dt(eta, g, r3, a));
            }
            if p.kind[i] == Kind::Gas {
                dt = timestep::min_dt(dt, sim.hydro.courant_dt(p, i, &ctx));
            }
            new.push(rungs::rung_for_dt(dt, dt_max, floor, max_rung));
        }
        let mut deepest = 0u8;
        for (i, r) in new.into_iter().enumerate() {
            sim.particles.rung[i] = Rung(r);
            deepest = deepest.max(r);
        }
        let mut d = [deepest];
        self.mdl.all_reduce(&mut d, ReduceOp::Max);
        sim.stats.times.timestep += t0.elapsed().as_secs_f64();
        Ok(d[0])
    }

    fn kick(&mut self, rung: u8, t1: u64, t2: u64) -> Result<(), IntegrateError> {
        let t0 = Instant::now();
        let mask = rungs::exactly(&self.sim.particles.rung, rung);
        if mask.iter().any(|&m| m) {
            let sim = &mut *self.sim;
            let (ta, tb) = (sim.time_at(t1), sim.time_at(t2));
            let k = sim.frame.kick_factor(ta, tb)?;
            let p = &mut sim.particles;
            leapfrog::kick(&mut p.vel, &p.acc, Some(&mask), k);
            let a = sim.frame.expansion_at(tb)?;
            let ctx = HydroContext {
                params: &sim.params,
                frame: &sim.frame,
                time: tb,
                a,
                base_step: sim.dt,
                closing: self.pos_tick == t2,
            };
            sim.hydro.kick(&mut sim.particles, &mask, ta, tb, k, &ctx)?;
        }
        self.sim.stats.times.kick += t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn drift(&mut self, t1: u64, t2: u64) -> Result<(), IntegrateError> {
        let t0 = Instant::now();
        let sim = &mut *self.sim;
        let (ta, tb) = (sim.time_at(t1), sim.time_at(t2));
        let d = sim.frame.drift_factor(ta, tb)?;
        let p = &mut sim.particles;
        leapfrog::drift(&mut p.pos, &p.vel, d, periodic_box(&sim.params));
        let a = sim.frame.expansion_at(tb)?;
        let ctx = HydroContext {
            params: &sim.params,
            frame: &sim.frame,
            time: tb,
            a,
            base_step: sim.dt,
            closing: false,
        };
        sim.hydro.drift(&mut sim.particles, ta, tb, d, &ctx)?;
        self.pos_tick = t2;
        sim.stats.times.drift += t0.elapsed().as_secs_f64();
        Ok(())
    }

    fn forces(&mut self, min_rung: u8, tick: u64) -> Result<(), IntegrateError> {
        let mdl = self.mdl;
        let t = self.sim.time_at(tick);
        let a = self.ctx_time(t)?;
        let sim = &mut *self.sim;
        let mut active = rungs::at_or_above(&sim.particles.rung, min_rung);
        let n_active = mdl.sum_u64(active.iter().filter(|&&x| x).count() as u64);
        let n_total = mdl.sum_u64(sim.particles.len() as u64);
        if mdl.size() > 1 && n_active as f64 >= DECOMPOSE_FRACTION * n_total as f64 {
            let t0 = Instant::now();
            let bounds = periodic_box(&sim.params).map(|l| Aabb {
                lo: [-0.5 * l[0], -0.5 * l[1], -0.5 * l[2]],
                hi: [0.5 * l[0], 0.5 * l[1], 0.5 * l[2]],
            });
            let opts = OrbOptions {
                bounds,
                active_rung: Some(Rung(min_rung)),
                ..OrbOptions::default()
            };
            decompose(mdl, &mut sim.particles, &opts)?;
            active = rungs::at_or_above(&sim.particles.rung, min_rung);
            sim.stats.times.domain += t0.elapsed().as_secs_f64();
        }
        let t0 = Instant::now();
        let p = &mut sim.particles;
        // One tree serves gravity, DensityStep's neighbours and SPH.
        let tree = build_tree(mdl, &sim.params, &sim.gravity, p)?;
        if sim.params.gravity.enabled {
            let opts = GravityOptions {
                theta: theta_at(&sim.params, a),
                ..sim.gravity
            };
            // The relative criterion's previous accelerations: the last
            // ones computed (none before the first force calculation,
            // when the tree makes its own first pass at theta).
            let acc_old = sim.started.then_some(&p.acc[..]);
            let r = gravity_on_tree(
                mdl,
                &tree,
                &p.pos,
                &p.mass,
                &p.eps,
                Some(&active),
                acc_old,
                &opts,
            )?;
            sim.grav_r3 = r.min_r3_over_m;
            sim.stats.cache.merge(&r.cache);
            for i in 0..p.len() {
                if active[i] {
                    p.acc[i] = r.acc[i];
                    p.pot[i] = r.pot[i];
                    p.work[i] = r.interactions[i].max(1.0);
                } else if let Some(x) = sim.grav_r3.get_mut(i) {
                    *x = f64::NAN;
                }
            }
        } else {
            for i in 0..p.len() {
                if active[i] {
                    p.acc[i] = [0.0; 3];
                    p.pot[i] = 0.0;
                    p.work[i] = 1.0;
                }
            }
        }
        sim.stats.times.gravity += t0.elapsed().as_secs_f64();
        // DensityStep for particles without an SPH density: GASOLINE's
        // smooth density over the n_smooth nearest neighbours. (Every
        // particle's, though only the active ones' are used.)
        let t0 = Instant::now();
        if let Some(rho) = knn_density(mdl, &sim.params, &tree, p)? {
            sim.knn_rho = rho;
            for (x, &a) in sim.knn_rho.iter_mut().zip(&active) {
                if !a {
                    *x = f64::NAN;
                }
            }
        }
        sim.stats.times.timestep += t0.elapsed().as_secs_f64();
        let t0 = Instant::now();
        let ctx = HydroContext {
            params: &sim.params,
            frame: &sim.frame,
            time: t,
            a,
            base_step: sim.dt,
            closing: false,
        };
        sim.hydro
            .forces(mdl, &mut sim.particles, &active, &tree, &ctx)?;
        sim.stats.times.hydro += t0.elapsed().as_secs_f64();
        sim.stats.force_evaluations += n_active;
        sim.stats.force_calculations += 1;
        Ok(())
    }
}
