//! Run parameters: one struct per TOML table, every field with a unit, a
//! default and a check, read from a TOML file or from a GASOLINE/ChaNGa
//! `.param` file.
//!
//! # Where each concern lives
//!
//! | file | what |
//! | --- | --- |
//! | `params/mod.rs` | the structs ([`Params`], [`RunParams`], [`GravityParams`], [`CosmologyParams`], [`GasParams`]), their [`Default`] (the defaults), the readers' entry points ([`Params::from_file`], [`Params::from_toml_str`], [`Params::from_gasoline_str`], [`Params::validate`]) |
//! | `params/meta.rs` | the metadata table (`META`: [`ParamMeta`], `Kind`, `Range`), [`metadata`], [`TABLES`], the closest-key suggestions, [`Params::explain`] |
//! | `params/toml_file.rs` | TOML reading (with lines) and writing ([`Params::to_toml_string`]) |
//! | `params/gasoline.rs` | the GASOLINE `.param` reader and mapping (described below) |
//! | `params/validate.rs` | ranges and the cross-field rules |
//! | `params/error.rs` | [`ParamError`], [`Location`] |
//! | `params/tests.rs` | the unit tests of all of the above |
//!
//! A new parameter is one field in its struct, its default in
//! [`Params::default()`] and one `ParamMeta` entry in `meta.rs`; a rule
//! between fields goes in `validate.rs`; a GASOLINE key that does not map
//! one to one goes in `gasoline.rs`.
//!
//! # The contract
//!
//! * [`Params::default()`] is the single source of the defaults. The table of
//!   parameter metadata ([`metadata`]) gives, for every field, its TOML key,
//!   unit, valid range, GASOLINE name and a one-line description; the
//!   validation messages, [`Params::explain`] and [`Params::to_toml_string`]
//!   are all produced from that one table, so they cannot disagree.
//! * A `Params` returned by any constructor here has passed
//!   [`Params::validate`]: every value is finite and in its range, and the
//!   cross-field rules hold (periodic gravity needs a cubic box, gravity
//!   stepping needs gravity, a comoving run needs `H0 > 0`, a final redshift
//!   needs a comoving run).
//! * Unknown tables and keys are errors (with the closest valid key by edit
//!   distance), never silently ignored. Errors name the file, the line where
//!   the file gives one, the key, the value and the valid range.
//! * Relative paths written in a file (`input`, `output`, GASOLINE
//!   `achInFile`, `achOutName`) are taken relative to the folder of the file
//!   when it is read with [`Params::from_file`] (GASOLINE runs in the folder
//!   of its parameter file). The `*_str` readers leave paths as written.
//!
//! # GASOLINE `.param` files
//!
//! Lines `key = value`, `#` starts a comment, strings may be double-quoted,
//! keys are GASOLINE's (case-sensitive). The file means what it means to
//! GASOLINE (Wadsley, Stadel & Quinn 2004), as far as benzine shares the
//! parameter: where a key is absent and GASOLINE's default differs from
//! benzine's (`dTheta` 0.8, `iMaxRung` 1, `iLogInterval` 10,
//! `iCheckInterval` 10, `nReplicas` 0, or 1 with `bPeriodic`),
//! GASOLINE's default is used. Mappings that are not one to one:
//!
//! * `iMaxRung` counts rungs (GASOLINE's rungs are `0..iMaxRung`), benzine's
//!   `max_rung` is the deepest rung: `max_rung = iMaxRung - 1`.
//! * `iOrder` is GASOLINE's multipole expansion order (1 monopole,
//!   2 quadrupole, 3 octupole, 4 hexadecapole), the same numbering as
//!   `gravity.order`; it maps one to one.
//! * `bPeriodic` with `dPeriod`, `dxPeriod`, `dyPeriod`, `dzPeriod` (each side
//!   defaults to `dPeriod`, which defaults to 1) gives `gravity.periodic`
//!   when the box is a cube. Periodic gravity supports cubic boxes only; a
//!   non-cubic box is an error unless `bDoGravity = 0`, in which case it is
//!   kept for SPH as `gas.periodic_box`.
//! * `dSoft`, when present (even 0), sets every particle's softening, as in
//!   GASOLINE; absent, the input file's softenings are used.
//! * `bDoGas` absent leaves SPH off (benzine's default; GASOLINE's is on, so
//!   a gravity-only file runs without SPH hooks); a warning says so when the
//!   file gives gas parameters.
//! * `dDelta = 0` is accepted when `nSteps = 0` (no step is taken; `dt` keeps
//!   its default); `dRedTo` applies only with `bComove = 1`.
//! * `bKDK = 0` (drift-kick-drift) is an error: benzine only has
//!   kick-drift-kick. `bCannonical = 0` is an error in comoving runs and, as
//!   in GASOLINE, reset to 1 with a warning otherwise. `bStandard = 0` is a
//!   warning (benzine reads standard and native-endian Tipsy, and writes
//!   standard).
//! * `dMsolUnit` with `dKpcUnit` set `dGasConst` from the unit system as
//!   GASOLINE does (with G = 1), and `run.mass_unit_msun` and
//!   `run.length_unit_kpc` (the cgs factors of HDF5 snapshots, the
//!   conversion of GADGET initial conditions); one without the other is
//!   ignored with a warning, as GASOLINE ignores it.
//!
//! Every other key produces one warning that lists them all: those benzine
//! does not implement and those known to be harmless (verbosity, parallel
//! I/O, memory knobs).

mod error;
mod gasoline;
mod meta;
mod toml_file;
mod validate;

#[cfg(test)]
mod tests;

use benzine_sph::cooling::UvBackground;
use benzine_sph::{DensityForm, DiffusionForm, ForceForm, GasModel, Kernel, Viscosity};
use benzine_tree::gravity::Walk;
use std::path::{Path, PathBuf};

pub use error::{Location, ParamError};
pub use meta::{ParamMeta, TABLES, metadata};

/// All parameters of a run.
#[derive(Clone, Debug, PartialEq)]
pub struct Params {
    /// `[run]`: steps, output, time-step criteria.
    pub run: RunParams,
    /// `[gravity]`: tree gravity and softening.
    pub gravity: GravityParams,
    /// `[cosmology]`: comoving integration.
    pub cosmology: CosmologyParams,
    /// `[gas]`: SPH (used by later issues).
    pub gas: GasParams,
    /// `[analysis]`: halos, power spectra and images at each snapshot.
    pub analysis: AnalysisParams,
}

/// `[analysis]` parameters: what `benzine run` computes beside each
/// snapshot it writes (with benzine-analysis, called by the driver in
/// benzine-cli; the names are those of `benzine analyse`).
#[derive(Clone, Debug, PartialEq)]
pub struct AnalysisParams {
    /// Run the analysis at each snapshot output (needs a periodic box).
    pub enabled: bool,
    /// Friends-of-friends linking length in units of the dark matter's
    /// mean interparticle spacing.
    pub fof_b: f64,
    /// Least particles of a reported halo.
    pub min_members: usize,
    /// Cells per axis of the power spectrum's CIC grid (0: no spectrum).
    pub pk_grid: usize,
    /// Interlace the power spectrum's grid (a second grid shifted by half
    /// a cell), which removes most of the aliasing near the Nyquist
    /// wavenumber for a second assignment and FFT.
    pub power_interlace: bool,
    /// Side of each projection image panel in pixels (0: no image).
    pub image_pixels: usize,
}

/// `[run]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct RunParams {
    /// Initial conditions: Tipsy binary, or HDF5 (a benzine snapshot, or
    /// GADGET initial conditions, which need `mass_unit_msun` and
    /// `length_unit_kpc`), told apart by the file's first bytes; GASOLINE
    /// `achInFile`.
    pub input: Option<PathBuf>,
    /// Output base name; snapshots are `output.%06d`; GASOLINE `achOutName`.
    pub output: PathBuf,
    /// Number of base steps; GASOLINE `nSteps`.
    pub n_steps: u64,
    /// Base (largest) time step, code time units; GASOLINE `dDelta`. In
    /// comoving runs with `redshift_final` set, the step is derived instead.
    pub dt: f64,
    /// Deepest rung: the smallest step is `dt / 2^max_rung`; GASOLINE `iMaxRung`.
    pub max_rung: u8,
    /// Accuracy parameter eta of the time-step criteria; GASOLINE `dEta`.
    pub eta: f64,
    /// Use eta sqrt(eps / |a|); GASOLINE `bEpsAccStep`.
    pub eps_acc_step: bool,
    /// Use eta sqrt(r_ij^3 / (m_i + m_j)) from the walk; GASOLINE `bGravStep`.
    pub grav_step: bool,
    /// Use eta / sqrt(G rho); GASOLINE `bDensityStep`. Gas uses its SPH
    /// density, other particles the M4 kernel density of their
    /// `gas.n_smooth` nearest neighbours (GASOLINE's `smooth`).
    pub density_step: bool,
    /// Write a snapshot every this many base steps (0: only at the end);
    /// GASOLINE `iOutInterval`.
    pub output_interval: u64,
    /// Log every this many base steps; GASOLINE `iLogInterval`.
    pub log_interval: u64,
    /// Checkpoint every this many base steps (0: never); GASOLINE `iCheckInterval`.
    pub checkpoint_interval: u64,
    /// The snapshot format: Tipsy standard binary `output.%06d`, or HDF5 in
    /// the GADGET/SWIFT layout `output.%06d.hdf5` (needs benzine built with
    /// the `hdf5` feature). Checkpoints are always benzine's own format.
    pub snapshot_format: SnapshotFormat,
    /// HDF5 snapshots under more than one rank: one file gathered on rank
    /// 0, or one file per rank as GADGET writes them (`NAME.K.hdf5` with
    /// `NumFilesPerSnapshot`). One rank always writes one file.
    pub snapshot_files: SnapshotFiles,
    /// gzip level of HDF5 snapshot datasets, 0 (contiguous, uncompressed)
    /// to 9 (chunked, compressed with the shuffle filter).
    pub hdf5_compression: u64,
    /// The code mass unit in solar masses (with G = 1 and
    /// [`RunParams::length_unit_kpc`] it fixes the unit system);
    /// GASOLINE `dMsolUnit`. Used for the cgs factors of HDF5 snapshots and
    /// to convert GADGET initial conditions.
    pub mass_unit_msun: Option<f64>,
    /// The code length unit in kpc (comoving in cosmological runs);
    /// GASOLINE `dKpcUnit`.
    pub length_unit_kpc: Option<f64>,
    /// Rayon threads per rank (0: all cores).
    pub threads: usize,
    /// Ranks of the threads backend.
    pub ranks: usize,
}

/// The format of snapshots (`run.snapshot_format`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SnapshotFormat {
    /// Tipsy standard binary, as GASOLINE writes it.
    #[default]
    Tipsy,
    /// HDF5 in the GADGET/SWIFT layout (see
    /// [`benzine_io::gadget_hdf5`]).
    Hdf5,
}

/// How many files an HDF5 snapshot is written as (`run.snapshot_files`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum SnapshotFiles {
    /// One file, the particles gathered on rank 0 (as Tipsy snapshots).
    #[default]
    Single,
    /// One file per rank, `output.%06d.K.hdf5`, each rank writing its own
    /// particles (GADGET's multi-file snapshots); one rank writes one file
    /// `output.%06d.hdf5`.
    PerRank,
}

impl RunParams {
    /// The unit system of `mass_unit_msun` and `length_unit_kpc` (G = 1),
    /// when both are set.
    pub fn units(&self) -> Option<benzine_io::units::Units> {
        match (self.mass_unit_msun, self.length_unit_kpc) {
            (Some(m), Some(l)) => Some(benzine_io::units::Units::gasoline(m, l)),
            _ => None,
        }
    }
}

/// `[gravity]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct GravityParams {
    /// Compute gravity at all; GASOLINE `bDoGravity`.
    pub enabled: bool,
    /// Opening angle; GASOLINE `dTheta`.
    pub theta: f64,
    /// Opening angle from expansion factor [`GravityParams::a_switch_theta`]
    /// on, in comoving runs (`None`: `theta` throughout); GASOLINE and
    /// ChaNGa `dTheta2`.
    pub theta2: Option<f64>,
    /// Expansion factor at which a comoving run switches from `theta` to
    /// `theta2`; GASOLINE `daSwitchTheta`.
    pub a_switch_theta: f64,
    /// GADGET's relative opening criterion (`ErrTolForceAcc` with
    /// `TypeOfOpeningCriterion = 1`) on top of theta's, dimensionless:
    /// `Some(x)` with `x > 0` on at `x`, `Some(0.0)` off (theta alone),
    /// `None` (the default) the run's default: [`COMOVING_REL_TOL`] in
    /// comoving runs, off in physical ones ([`GravityParams::rel_tol_for`]).
    pub rel_tol: Option<f64>,
    /// Multipole order 1..=6 (4 hexadecapole, the default); GASOLINE
    /// `iOrder` (which stops at 4).
    pub order: u8,
    /// Softening eps for every particle when set (code length, comoving in
    /// cosmological runs); otherwise the input file's; GASOLINE `dSoft`.
    pub softening: Option<f64>,
    /// Gravitational constant, code units.
    pub g: f64,
    /// Bucket size.
    pub n_bucket: usize,
    /// The particle-cell walk's group size: one traversal per cell of at
    /// most this many particles (`benzine_tree::gravity::GravityOptions::n_group`).
    pub n_group: usize,
    /// Periodic box side (code length), `None` for open boundaries;
    /// GASOLINE `bPeriodic` with `dPeriod`/`dxPeriod`.
    pub periodic: Option<f64>,
    /// Replica layers of the periodic walk; GASOLINE `nReplicas`.
    pub n_replicas: usize,
    /// The particle–cell kernels' arithmetic: `mixed` (the default: f32
    /// expansions at orders 1 to 4) or `double` (docs/gravity.md, "Mixed
    /// precision").
    pub precision: benzine_tree::gravity::Precision,
    /// The tree walk: particle-cell (the default) or cell-cell (the fast
    /// multipole method: open boundaries, one rank, no relative
    /// criterion); TOML `"particle_cell"` or `"fmm"`.
    pub walk: Walk,
}

/// The relative opening criterion of a comoving run that does not set
/// `gravity.rel_tol`: nearly uniform particles at high redshift, whose
/// forces are small residuals of large cancelling pulls, need it (theta
/// 0.7 alone leaves spurious forces of 0.12 of a neighbour's pull on a
/// lattice; with this, 2.3e-4; measurements in docs/gravity.md, "High
/// redshift"). May change when those measurements are redone.
pub const COMOVING_REL_TOL: f64 = 0.01;

impl GravityParams {
    /// The relative opening criterion a run uses: `rel_tol` when set (0
    /// meaning off), else [`COMOVING_REL_TOL`] in comoving runs and none
    /// in physical ones; never with the cell-cell walk, which has no
    /// relative criterion (an explicit non-zero `rel_tol` with it is
    /// refused by validation).
    ///
    /// ```
    /// use benzine_integrate::params::{COMOVING_REL_TOL, Params};
    /// let mut p = Params::default();
    /// assert_eq!(p.gravity.rel_tol_for(false), None);
    /// assert_eq!(p.gravity.rel_tol_for(true), Some(COMOVING_REL_TOL));
    /// p.gravity.rel_tol = Some(0.0);
    /// assert_eq!(p.gravity.rel_tol_for(true), None);
    /// p.gravity.rel_tol = Some(0.002);
    /// assert_eq!(p.gravity.rel_tol_for(false), Some(0.002));
    /// ```
    pub fn rel_tol_for(&self, comoving: bool) -> Option<f64> {
        match self.rel_tol {
            Some(x) if x > 0.0 => Some(x),
            Some(_) => None,
            None if self.walk == Walk::CellCell => None,
            None => comoving.then_some(COMOVING_REL_TOL),
        }
    }
}

/// `[cosmology]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct CosmologyParams {
    /// Comoving integration; GASOLINE `bComove`.
    pub comoving: bool,
    /// Hubble constant in code units; GASOLINE `dHubble0`.
    pub hubble0: f64,
    /// Matter density parameter; GASOLINE `dOmega0`.
    pub omega_matter: f64,
    /// Cosmological-constant density parameter; GASOLINE `dLambda`.
    pub omega_lambda: f64,
    /// Radiation density parameter.
    pub omega_radiation: f64,
    /// Final redshift; GASOLINE `dRedTo`.
    pub redshift_final: Option<f64>,
}

/// `[gas]` parameters (SPH, later issues).
#[derive(Clone, Debug, PartialEq)]
pub struct GasParams {
    /// Do SPH; GASOLINE `bDoGas`.
    pub enabled: bool,
    /// Neighbours per smoothing sphere; GASOLINE `nSmooth`.
    pub n_smooth: usize,
    /// Courant factor; GASOLINE `dEtaCourant`.
    pub eta_courant: f64,
    /// Viscosity alpha; GASOLINE `dConstAlpha`.
    pub alpha: f64,
    /// Viscosity beta; GASOLINE `dConstBeta`.
    pub beta: f64,
    /// Adiabatic index; GASOLINE `dConstGamma`.
    pub gamma: f64,
    /// Gas constant in code units; GASOLINE `dGasConst`.
    pub gas_const: f64,
    /// Mean molecular weight; GASOLINE `dMeanMolWeight`.
    pub mean_molecular_weight: f64,
    /// Sides of a non-cubic periodic box (code length, comoving), for SPH
    /// only: allowed only with gravity off, because the periodic gravity
    /// walk needs a cube (then `gravity.periodic` is the side). `None`: the
    /// box is `gravity.periodic`. GASOLINE `dxPeriod`/`dyPeriod`/`dzPeriod`.
    pub periodic_box: Option<[f64; 3]>,
    /// The SPH kernel (support `2h`).
    pub kernel: Kernel,
    /// Adiabatic or isothermal; GASOLINE `iGasModel` 0 or 1 (2, cooling,
    /// is adiabatic with [`GasParams::cooling`]).
    pub model: GasModel,
    /// The density sum: GASOLINE's symmetric rule or ChaNGa's gather (a
    /// compile-time choice of the peers, so no `.param` key sets it).
    pub density_form: DensityForm,
    /// The pressure terms: GASOLINE's classic or Gasoline2's geometric.
    pub force_form: ForceForm,
    /// The artificial viscosity: Monaghan's or the signal-velocity form.
    pub viscosity: Viscosity,
    /// Scale the viscosity by the Balsara switch; GASOLINE
    /// `bViscosityLimiter`.
    pub viscosity_limiter: bool,
    /// Floor on `h` in units of the softening; GASOLINE `dhMinOverSoft`.
    pub h_min_over_soft: f64,
    /// No gas step longer than this factor (at least 1) times its
    /// neighbours' shortest (Saitoh & Makino 2009); 0: no limiter.
    pub step_limiter: f64,
    /// GASOLINE's fast gas: below this fraction of active gas particles,
    /// only the active ones and their neighbours get new `h` and
    /// densities; 0: every gas particle always. GASOLINE `dFracFastGas`
    /// (with `bFastGas`).
    pub fast_gas: f64,
    /// Comoving runs: the adiabatic cooling by the Hubble flow from its
    /// exact divergence, `du/dt = -3 H P / rho`, instead of GASOLINE's
    /// kernel sum (off: GASOLINE's form). See
    /// [`benzine_sph::SphOptions::analytic_hubble_cooling`].
    pub analytic_hubble_cooling: bool,
    /// Coefficient `C` of thermal diffusion (dimensionless, >= 0; 0:
    /// none); GASOLINE `dThermalDiffusionCoeff`.
    pub thermal_diffusion: f64,
    /// The form of thermal diffusion: Shen, Wadsley & Stinson's (2010)
    /// shear form `C |S| h^2`, or Wadsley, Veeravalli & Couchman's (2008)
    /// velocity difference `C |v_ij| h`.
    pub thermal_diffusion_form: DiffusionForm,
    /// Coefficient `C` of metal diffusion, shear form (dimensionless, >= 0;
    /// 0: none); GASOLINE `dMetalDiffusionCoeff`.
    pub metal_diffusion: f64,
    /// Diffusion step factor: gas steps at most `eta h^2 / (K rho)`
    /// (dimensionless, > 0); GASOLINE `dEtaDiffusion`.
    pub eta_diffusion: f64,
    /// Radiative cooling and photoheating of primordial gas in ionisation
    /// equilibrium ([`benzine_sph::cooling`]), integrated over each kick
    /// with the stiff solver; needs the adiabatic model and the unit
    /// system (`run.mass_unit_msun`, `run.length_unit_kpc`). GASOLINE
    /// `bGasCooling`, or `iGasModel = 2`.
    pub cooling: bool,
    /// With cooling: photoionisation and photoheating by the UV
    /// background; GASOLINE `bUV`.
    pub uv_background: bool,
    /// The UV background's table: Haardt & Madau 2012 (`hm2012`) or
    /// Faucher-Giguere et al. 2009/2011 (`fg2011`).
    pub uv_table: UvBackground,
    /// With cooling: the temperature floor (K, >= 1, the rate fits' lower
    /// end); GASOLINE `dCoolingTmin`.
    pub temperature_floor: f64,
    /// With cooling: write the equilibrium HI, HeI and HeII fractions in
    /// snapshots (Tipsy arrays `.HI`, `.HeI`, `.HeII`; HDF5 datasets);
    /// GASOLINE `bDoIonOutput`.
    pub ion_output: bool,
    /// With cooling: metal-line cooling and heating from the Cloudy
    /// tables ([`benzine_sph::cooling::metals`]), scaled with each gas
    /// particle's metal mass fraction (GASOLINE's `fMetals`, the Tipsy
    /// `metals` field); not with `uv_table = "fg2011"` (no Cloudy table).
    pub metal_cooling: bool,
    /// With cooling: the ionisation fractions carried per particle out of
    /// equilibrium and integrated with u ([`benzine_sph::cooling::noneq`];
    /// TOML `gas.cooling_ionisation = "non_equilibrium"`), instead of the
    /// equilibrium at each (rho, T) (`"equilibrium"`, the default).
    pub non_equilibrium: bool,
}

impl Default for Params {
    fn default() -> Self {
        Params {
            run: RunParams {
                input: None,
                output: PathBuf::from("benzine"),
                n_steps: 0,
                dt: 0.01,
                max_rung: 8,
                eta: 0.1,
                eps_acc_step: true,
                grav_step: false,
                density_step: false,
                output_interval: 0,
                log_interval: 1,
                checkpoint_interval: 0,
                snapshot_format: SnapshotFormat::Tipsy,
                snapshot_files: SnapshotFiles::Single,
                hdf5_compression: 4,
                mass_unit_msun: None,
                length_unit_kpc: None,
                threads: 0,
                ranks: 1,
            },
            gravity: GravityParams {
                enabled: true,
                theta: 0.7,
                theta2: None,
                a_switch_theta: 1.0 / 3.0,
                rel_tol: None,
                order: 4,
                softening: None,
                g: 1.0,
                n_bucket: 8,
                n_group: benzine_tree::gravity::DEFAULT_N_GROUP,
                periodic: None,
                n_replicas: 1,
                precision: benzine_tree::gravity::Precision::Mixed,
                walk: Walk::ParticleCell,
            },
            cosmology: CosmologyParams {
                comoving: false,
                hubble0: 0.0,
                omega_matter: 1.0,
                omega_lambda: 0.0,
                omega_radiation: 0.0,
                redshift_final: None,
            },
            gas: GasParams {
                enabled: false,
                n_smooth: 64,
                eta_courant: 0.4,
                alpha: 1.0,
                beta: 2.0,
                gamma: 5.0 / 3.0,
                gas_const: 1.0,
                mean_molecular_weight: 1.0,
                periodic_box: None,
                kernel: Kernel::CubicSpline,
                model: GasModel::Adiabatic,
                density_form: DensityForm::Symmetric,
                force_form: ForceForm::Classic,
                viscosity: Viscosity::Monaghan,
                viscosity_limiter: true,
                h_min_over_soft: 0.0,
                step_limiter: 4.0,
                fast_gas: 0.1,
                analytic_hubble_cooling: false,
                thermal_diffusion: 0.0,
                thermal_diffusion_form: DiffusionForm::Shear,
                metal_diffusion: 0.0,
                eta_diffusion: 0.1,
                cooling: false,
                uv_background: true,
                uv_table: UvBackground::HaardtMadau2012,
                temperature_floor: 10.0,
                ion_output: false,
                metal_cooling: false,
                non_equilibrium: false,
            },
            analysis: AnalysisParams {
                enabled: false,
                fof_b: 0.2,
                min_members: 20,
                pk_grid: 64,
                // docs/analysis.md, "Power spectrum": the aliased excess
                // of Poisson power over k_N/2..k_N is 11 % plain, 0.6 %
                // interlaced, for a cost that is small beside a run's.
                power_interlace: true,
                image_pixels: 512,
            },
        }
    }
}

impl Params {
    /// Reads parameters from TOML text. `origin` names the text in messages
    /// (a file name, or e.g. `"<command line>"`). Relative paths are left
    /// as written. Returns the parameters and warnings (none for TOML today;
    /// the vector is there so callers treat both formats alike).
    ///
    /// ```
    /// use benzine_integrate::params::Params;
    /// let (p, _) = Params::from_toml_str("[gravity]\ntheta = 0.5\n", "example").unwrap();
    /// assert_eq!(p.gravity.theta, 0.5);
    /// let err = Params::from_toml_str("[gravity]\nthetta = 0.5\n", "example").unwrap_err();
    /// assert!(err.to_string().contains("did you mean gravity.theta?"));
    /// ```
    pub fn from_toml_str(s: &str, origin: &str) -> Result<(Params, Vec<String>), ParamError> {
        toml_file::parse_toml(s, origin, None)
    }

    /// Reads a GASOLINE/ChaNGa `.param` text (see the [module docs](self)
    /// for the mapping). Relative paths are left as written. The warnings
    /// list, in one message, every key benzine ignores.
    pub fn from_gasoline_str(s: &str, origin: &str) -> Result<(Params, Vec<String>), ParamError> {
        gasoline::parse_gasoline(s, origin, None)
    }

    /// Reads a parameter file: `.toml` as TOML, `.param` as GASOLINE, any
    /// other name as TOML with a warning saying so. Relative `input` and
    /// `output` paths in the file are resolved against the file's folder.
    pub fn from_file(path: impl AsRef<Path>) -> Result<(Params, Vec<String>), ParamError> {
        let path = path.as_ref();
        let text = std::fs::read_to_string(path).map_err(|source| ParamError::Io {
            path: path.to_path_buf(),
            source,
        })?;
        let origin = path.display().to_string();
        let base = path.parent().unwrap_or(Path::new(""));
        let ext = path.extension().and_then(|e| e.to_str()).unwrap_or("");
        if ext.eq_ignore_ascii_case("toml") {
            toml_file::parse_toml(&text, &origin, Some(base))
        } else if ext.eq_ignore_ascii_case("param") {
            gasoline::parse_gasoline(&text, &origin, Some(base))
        } else {
            let why = "the name ends neither in .toml nor in .param, so it was read as TOML";
            match toml_file::parse_toml(&text, &origin, Some(base)) {
                Ok((p, mut w)) => {
                    w.insert(0, format!("{origin}: {why}"));
                    Ok((p, w))
                }
                Err(ParamError::Syntax { at, message }) => Err(ParamError::Syntax {
                    at,
                    message: format!(
                        "{message} ({why}; a GASOLINE parameter file must end in .param)"
                    ),
                }),
                Err(e) => Err(e),
            }
        }
    }

    /// Checks every value against its range and the rules between values
    /// (see the [module docs](self)). The readers call it; call it on
    /// parameters built in code.
    pub fn validate(&self) -> Result<(), ParamError> {
        match validate::first_violation(self) {
            Some(v) => {
                let key = v.meta().toml_key();
                Err(v.into_error(Location::new("parameters", None), key))
            }
            None => Ok(()),
        }
    }
}
