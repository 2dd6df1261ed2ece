//! The `benzine` command-line program as a library: `main` is a thin call
//! into [`run_cli`], so the commands can be tested in-process.
//!
//! Commands:
//! - `benzine` (no arguments) or `benzine demo cosmo`: the default run, a
//!   small LambdaCDM box with halos, P(k) and pictures ([`cosmo_demo`]);
//!   `benzine demo plummer`: the Plummer force check and evolution;
//! - `benzine run PARAMS` (TOML, or a GASOLINE `.param` file): a simulation;
//!   `benzine run --restart CHECKPOINT` continues one;
//! - `benzine params --explain`: every parameter with unit and default;
//! - `benzine forces IN.tipsy -o OUT`: tree forces of a Tipsy file, written
//!   as Tipsy ASCII arrays `OUT.acc` and `OUT.pot`;
//! - `benzine info FILE`: header, particle counts and field ranges of a
//!   Tipsy file, an HDF5 snapshot or initial conditions, or a checkpoint;
//! - `benzine convert IN OUT`: between Tipsy and HDF5 (by `OUT`'s name:
//!   `.hdf5`/`.h5` is HDF5); HDF5 needs the `hdf5` feature;
//! - `benzine analyse SNAPSHOT -o DIR`: friends-of-friends halos, the
//!   power spectrum (CSV) and a projection image (PNG) of a snapshot.

#![warn(missing_docs)]

use anyhow::{Context, Result, anyhow, bail};
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::{VectorLayout, write_scalar_array, write_vector_array};
use benzine_mdl::harness::{self, AnyMdl};
use benzine_mdl::{Mdl, MdlExt, Rank};
use benzine_particles::Particles;
use benzine_tree::domain::{OrbOptions, decompose};
use benzine_tree::gravity::{GravityOptions, gravity_collective};
use clap::{Parser, Subcommand, ValueEnum};
use std::path::PathBuf;
use std::time::Instant;

mod analyse;
pub mod cosmo_demo;
mod demo;
mod files;
mod ic;
mod run;

/// benzine: parallel tree gravity and SPH.
#[derive(Parser, Debug)]
#[command(name = "benzine", version, about, long_about = None)]
pub struct Cli {
    /// What to do; without a command, the default run (`benzine demo cosmo`).
    #[command(subcommand)]
    pub command: Option<Command>,
}

/// The layout of vector arrays in Tipsy ASCII output.
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum Layout {
    /// All x, then all y, then all z (the layout of GASOLINE's reference
    /// files and its older tools).
    Blocked,
    /// One line `x y z` per particle (what GASOLINE writes now).
    Interleaved,
}

/// The tree walk of `benzine forces` (`--walk`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, ValueEnum)]
pub enum WalkArg {
    /// Each bucket walks the tree (multipole-to-particle): the default.
    ParticleCell,
    /// Cell-cell interactions with local expansions (the fast multipole
    /// method): open boundaries, one rank, no --rel-tol.
    Fmm,
}

/// Options of `benzine ic cosmo` (defaults: Planck-like, as the Python
/// `benzine.cosmological_ic`).
#[derive(clap::Args, Debug)]
pub struct CosmoArgs {
    /// Particles per side of each lattice (even).
    #[arg(long = "n-grid", default_value_t = 32)]
    pub n_grid: usize,
    /// Comoving box side, Mpc/h.
    #[arg(long = "box", default_value_t = 100.0)]
    pub box_mpc_h: f64,
    /// Start redshift.
    #[arg(long = "z-start", default_value_t = 49.0)]
    pub z_start: f64,
    /// sigma_8 today.
    #[arg(long, default_value_t = 0.81)]
    pub sigma8: f64,
    /// Primordial spectral index.
    #[arg(long = "n-s", default_value_t = 0.965)]
    pub n_s: f64,
    /// Matter density parameter today.
    #[arg(long = "omega-m", default_value_t = 0.31)]
    pub omega_m: f64,
    /// Cosmological-constant density parameter today.
    #[arg(long = "omega-lambda", default_value_t = 0.69)]
    pub omega_lambda: f64,
    /// Baryon density parameter today.
    #[arg(long = "omega-b", default_value_t = 0.049)]
    pub omega_b: f64,
    /// H0 / (100 km/s/Mpc).
    #[arg(long = "h", default_value_t = 0.68)]
    pub h: f64,
    /// Lagrangian perturbation theory order, 1 (Zel'dovich) or 2.
    #[arg(long, default_value_t = 2)]
    pub lpt: u8,
    /// Add gas on a lattice offset by half a cell.
    #[arg(long)]
    pub gas: bool,
    /// A transfer-function table (k in h/Mpc in column 0) instead of
    /// Eisenstein & Hu (1998).
    #[arg(long)]
    pub transfer_table: Option<PathBuf>,
    /// The table's value column (0-based).
    #[arg(long, default_value_t = 1)]
    pub transfer_column: usize,
    /// What the column holds: `t` (T(k)), `t-over-k2` (CAMB's T/k^2) or
    /// `p` (P(k)).
    #[arg(long, default_value = "t", value_parser = ["t", "t-over-k2", "p"])]
    pub transfer_kind: String,
}

/// The commands.
#[derive(Subcommand, Debug)]
pub enum Command {
    /// Tree gravity of a Tipsy file; writes OUT.acc and OUT.pot.
    Forces {
        /// Input: Tipsy binary (standard big-endian or native little-endian).
        input: PathBuf,
        /// Output base name: writes OUT.acc and OUT.pot.
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
        /// Opening angle theta.
        #[arg(long, default_value_t = 0.7)]
        theta: f64,
        /// Multipole order, 1 (monopole) to 6; 4 (hexadecapole) is
        /// GASOLINE's and the default.
        #[arg(long, default_value_t = 4)]
        order: u8,
        /// Softening for every particle (code length), replacing the file's.
        #[arg(long)]
        soft: Option<f64>,
        /// Gravitational constant.
        #[arg(long = "G", default_value_t = 1.0)]
        g: f64,
        /// Bucket size (particles per leaf).
        #[arg(long, default_value_t = 8)]
        n_bucket: usize,
        /// Walk group size: one traversal per cell of at most this many
        /// particles (at most n_bucket: one per bucket; docs/gravity.md,
        /// "Walk groups").
        #[arg(long, default_value_t = benzine_tree::gravity::DEFAULT_N_GROUP)]
        n_group: usize,
        /// Layout of the acceleration array.
        #[arg(long, value_enum, default_value_t = Layout::Blocked)]
        layout: Layout,
        /// Rayon threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Periodic box side (code length): Ewald summation with replicas.
        #[arg(long)]
        periodic: Option<f64>,
        /// GADGET's relative opening criterion on top of theta (its
        /// ErrTolForceAcc); the accelerations it needs come from a first
        /// pass at theta alone.
        #[arg(long = "rel-tol")]
        rel_tol: Option<f64>,
        /// Ranks of the threads backend (ignored under mpirun).
        #[arg(long, default_value_t = 1)]
        ranks: usize,
        /// The tree walk: particle-cell, or fmm (cell-cell interactions;
        /// open boundaries on one rank).
        #[arg(long, value_enum, default_value_t = WalkArg::ParticleCell)]
        walk: WalkArg,
    },
    /// Run a simulation from a parameter file (TOML, or GASOLINE `.param`).
    Run {
        /// The parameter file (not needed with --restart).
        params: Option<PathBuf>,
        /// Continue from this checkpoint instead (bit for bit, same ranks).
        #[arg(long)]
        restart: Option<PathBuf>,
        /// Ranks of the threads backend (overrides run.ranks).
        #[arg(long)]
        ranks: Option<usize>,
        /// Rayon threads per rank (overrides run.threads; default all cores).
        #[arg(long)]
        threads: Option<usize>,
        /// Set a parameter over the file's value, as `table.key=value` in
        /// TOML's names and syntax (e.g. `--set gas.kernel=wendland_c4`),
        /// checked as the file's are; repeat for more. Not with --restart.
        #[arg(long = "set", value_name = "KEY=VALUE")]
        set: Vec<String>,
    },
    /// The parameters: `--explain` lists each with unit and default.
    Params {
        /// Print every parameter with its unit, range and default.
        #[arg(long)]
        explain: bool,
        /// Check this parameter file and print the parameters in effect.
        file: Option<PathBuf>,
    },
    /// Write seeded initial conditions: a Tipsy standard file, or HDF5
    /// when OUT ends in `.hdf5`/`.h5` (hernquist, glass, evrard, sod,
    /// sedov).
    Ic {
        /// The distribution: `plummer` (G = M = a = 1, virial equilibrium),
        /// `uniform` (the unit cube [-0.5, 0.5)^3, at rest), `hernquist`
        /// (G = 1, M and a given, virial equilibrium), `glass` (gas relaxed
        /// in the periodic unit box), `evrard` (the cold collapse sphere, G
        /// = M = R = 1, u = 0.05), `sod` (GASOLINE's 30 x 2 x 2 shock
        /// tube), `sedov` (a blast in a periodic unit box on a glass), or
        /// `cosmo` (a periodic cosmological box in code units for a
        /// comoving run). All but plummer and uniform also write OUT.toml,
        /// a parameter file for `benzine run`.
        #[arg(value_parser = ["plummer", "uniform", "hernquist", "glass", "evrard", "sod", "sedov", "cosmo"])]
        kind: String,
        /// Number of particles (plummer, uniform, hernquist: 10000), or of
        /// the glass that is relaxed and tiled (glass, evrard, sedov: 4096;
        /// sod: 344 for the left half's unit tile, GASOLINE's resolution).
        #[arg(long)]
        n: Option<usize>,
        /// Softening eps of every particle, code length (default 0.01;
        /// glass: 0; sod, sedov: 0 (no gravity); cosmo: 1/30 of the mean
        /// lattice spacing).
        #[arg(long, allow_negative_numbers = true)]
        eps: Option<f64>,
        /// Random seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
        /// Output file.
        #[arg(short = 'o', long = "output")]
        output: PathBuf,
        /// The cosmological box's options (kind `cosmo`).
        #[command(flatten)]
        cosmo: CosmoArgs,
        /// The options of hernquist, glass, evrard, sod and sedov.
        #[command(flatten)]
        shape: ic::ShapeArgs,
    },
    /// Header, particle counts and field ranges of a snapshot: Tipsy, HDF5
    /// (benzine's, or GADGET initial conditions) or a checkpoint, told
    /// apart by the file's first bytes.
    Info {
        /// The file.
        file: PathBuf,
        /// A parameter file for the gas constant (temperatures) and, for
        /// GADGET initial conditions, the unit system.
        #[arg(long)]
        params: Option<PathBuf>,
    },
    /// Convert a snapshot between Tipsy and HDF5: OUT ending in `.hdf5` or
    /// `.h5` is written as HDF5 (GADGET/SWIFT layout), any other name as
    /// Tipsy standard binary.
    Convert {
        /// Input: Tipsy, benzine HDF5, or GADGET HDF5 initial conditions.
        input: PathBuf,
        /// Output file.
        output: PathBuf,
        /// A parameter file for the gas constant, the unit system (HDF5
        /// unit attributes; converting GADGET ICs), `cosmology.comoving`
        /// and `run.hdf5_compression`.
        #[arg(long)]
        params: Option<PathBuf>,
    },
    /// Friends-of-friends halos, the matter power spectrum and a
    /// projection image of a snapshot: writes DIR/NAME.halos.csv,
    /// DIR/NAME.pk.csv and DIR/NAME.png. Positions, k and P are in Mpc/h
    /// for comoving snapshots whose units and h are known, else in code
    /// units (each CSV's first line says which).
    Analyse {
        /// The snapshot: Tipsy, benzine HDF5, GADGET HDF5 ICs, or a checkpoint.
        snapshot: PathBuf,
        /// Output directory (created if missing).
        #[arg(short = 'o', long = "output", default_value = ".")]
        output: PathBuf,
        /// Friends-of-friends linking length, in units of the mean
        /// interparticle spacing of the dark matter.
        #[arg(long = "fof-b", default_value_t = benzine_analysis::fof::DEFAULT_B)]
        fof_b: f64,
        /// Least particles of a reported halo.
        #[arg(long = "min-members", default_value_t = benzine_analysis::fof::DEFAULT_MIN_MEMBERS)]
        min_members: usize,
        /// Grid cells per axis of the power spectrum (CIC, 2 to 1024).
        #[arg(long = "pk-grid", default_value_t = 64)]
        pk_grid: usize,
        /// Interlace the power spectrum's grid (a second one shifted by
        /// half a cell; less aliasing near the Nyquist wavenumber, twice
        /// the assignment and FFT): `--interlace` or `--interlace true`
        /// (the default, as `[analysis] power_interlace`), `--interlace
        /// false` for plain CIC.
        #[arg(long, default_value_t = true, num_args = 0..=1, default_missing_value = "true",
              action = clap::ArgAction::Set)]
        interlace: bool,
        /// Side of each image panel in pixels.
        #[arg(long = "image-pixels", default_value_t = 512)]
        image_pixels: usize,
        /// Projection axis of the image.
        #[arg(long, default_value = "z", value_parser = ["x", "y", "z"])]
        axis: String,
        /// Periodic box side (code length), if the snapshot does not give it.
        #[arg(long = "box")]
        box_size: Option<f64>,
        /// The Hubble parameter h (for Mpc/h), if the snapshot does not give it.
        #[arg(long = "hubble-h")]
        hubble_h: Option<f64>,
        /// A parameter file: units, gravity.periodic, the gas constant.
        #[arg(long)]
        params: Option<PathBuf>,
        /// Rayon threads (default: all cores).
        #[arg(long)]
        threads: Option<usize>,
    },
    /// The built-in problems: `cosmo` (the default run, what `cargo run
    /// --release` and `benzine` without arguments run) and `plummer`.
    Demo {
        /// Which problem (default: cosmo with its defaults).
        #[command(subcommand)]
        which: Option<DemoKind>,
    },
}

/// The built-in problems of `benzine demo`.
#[derive(Subcommand, Debug)]
pub enum DemoKind {
    /// The default run: a LambdaCDM box of dark matter and adiabatic gas
    /// from z = 49 to 0, with halos, power spectra and pictures at each
    /// snapshot, written into --out.
    Cosmo(CosmoDemoArgs),
    /// A Plummer sphere: ORB over ranks, tree forces against direct
    /// summation (with remote-read cache traffic), then a short KDK
    /// evolution with its energy log.
    Plummer {
        /// Number of particles of the Plummer sphere for the force check.
        #[arg(long, default_value_t = 200_000)]
        n: usize,
        /// Ranks (threads backend).
        #[arg(long, default_value_t = 2)]
        ranks: usize,
    },
}

/// Options of `benzine demo cosmo` (the defaults are the default run's).
#[derive(clap::Args, Debug)]
pub struct CosmoDemoArgs {
    /// Particles per side of each lattice (even).
    #[arg(long = "n-grid", default_value_t = cosmo_demo::CosmoDemo::default().n_grid)]
    pub n_grid: usize,
    /// Comoving box side, Mpc/h.
    #[arg(long = "box", default_value_t = cosmo_demo::CosmoDemo::default().box_mpc_h)]
    pub box_mpc_h: f64,
    /// Dark matter only (no gas lattice).
    #[arg(long = "dark-only")]
    pub dark_only: bool,
    /// Final redshift.
    #[arg(long = "z-final", default_value_t = cosmo_demo::CosmoDemo::default().z_final)]
    pub z_final: f64,
    /// Base steps from z = 49 to the final redshift.
    #[arg(long, default_value_t = cosmo_demo::CosmoDemo::default().n_steps)]
    pub steps: u64,
    /// Time-step accuracy of EpsAccStep (`run.eta`; the steps scale with it).
    #[arg(long, default_value_t = cosmo_demo::CosmoDemo::default().eta)]
    pub eta: f64,
    /// Snapshots (each analysed), evenly spaced; the last at the end.
    #[arg(long, default_value_t = cosmo_demo::CosmoDemo::default().n_outputs)]
    pub outputs: u64,
    /// Output folder (created if missing).
    #[arg(long, default_value = "benzine-out")]
    pub out: PathBuf,
    /// Random seed of the initial field.
    #[arg(long, default_value_t = 1)]
    pub seed: u64,
    /// Ranks (threads backend).
    #[arg(long, default_value_t = 1)]
    pub ranks: usize,
}

impl From<&CosmoDemoArgs> for cosmo_demo::CosmoDemo {
    fn from(a: &CosmoDemoArgs) -> Self {
        cosmo_demo::CosmoDemo {
            n_grid: a.n_grid,
            box_mpc_h: a.box_mpc_h,
            gas: !a.dark_only,
            z_final: a.z_final,
            n_steps: a.steps,
            eta: a.eta,
            n_outputs: a.outputs,
            out: a.out.clone(),
            seed: a.seed,
            ranks: a.ranks,
            ..cosmo_demo::CosmoDemo::default()
        }
    }
}

/// Parse the command line and run it.
pub fn run_cli() -> Result<()> {
    run(Cli::parse())
}

/// Run a parsed command line.
pub fn run(cli: Cli) -> Result<()> {
    match cli.command {
        None | Some(Command::Demo { which: None }) => {
            cosmo_demo::run(&cosmo_demo::CosmoDemo::default()).map(|_| ())
        }
        Some(Command::Demo {
            which: Some(DemoKind::Cosmo(a)),
        }) => cosmo_demo::run(&(&a).into()).map(|_| ()),
        Some(Command::Demo {
            which: Some(DemoKind::Plummer { n, ranks }),
        }) => demo::run(n, ranks),
        Some(Command::Run {
            params,
            restart,
            ranks,
            threads,
            set,
        }) => run::run(params.as_deref(), restart.as_deref(), ranks, threads, &set),
        Some(Command::Params { explain, file }) => run::params(explain, file.as_deref()),
        Some(Command::Info { file, params }) => files::info(&file, params.as_deref()),
        Some(Command::Convert {
            input,
            output,
            params,
        }) => files::convert(&input, &output, params.as_deref()),
        Some(Command::Analyse {
            snapshot,
            output,
            fof_b,
            min_members,
            pk_grid,
            interlace,
            image_pixels,
            axis,
            box_size,
            hubble_h,
            params,
            threads,
        }) => {
            let opts = analyse::AnalyseOptions {
                fof_b,
                min_members,
                pk_grid,
                interlace,
                image_pixels,
                axis: match axis.as_str() {
                    "x" => 0,
                    "y" => 1,
                    _ => 2,
                },
                box_size,
                hubble_h,
            };
            with_threads(threads, || {
                analyse::analyse(&snapshot, &output, params.as_deref(), &opts)
            })
        }
        Some(Command::Ic {
            kind,
            n,
            eps,
            seed,
            output,
            cosmo,
            shape,
        }) => {
            if kind == "cosmo" {
                return cosmo_ic(&cosmo, eps, seed, &output);
            }
            if !matches!(kind.as_str(), "plummer" | "uniform") {
                return ic::write_ic(&kind, n, eps, seed, &output, &shape);
            }
            let n = n.unwrap_or(10_000);
            let eps = eps.unwrap_or(0.01);
            if n == 0 || !(eps.is_finite() && eps >= 0.0) {
                bail!("--n must be positive and --eps a non-negative number");
            }
            let p = match kind.as_str() {
                "plummer" => benzine_particles::plummer::plummer(n, 1.0, 1.0, eps, seed),
                _ => benzine_particles::plummer::uniform_cube(n, 1.0, -0.5, 1.0, eps, seed),
            };
            benzine_io::tipsy::write_tipsy(&output, 0.0, &p, &Default::default())
                .with_context(|| format!("cannot write {}", output.display()))
        }
        Some(Command::Forces {
            input,
            output,
            theta,
            order,
            soft,
            g,
            n_bucket,
            n_group,
            layout,
            threads,
            periodic,
            rel_tol,
            ranks,
            walk,
        }) => {
            let opts = GravityOptions {
                theta,
                order,
                g,
                n_bucket,
                n_group,
                periodic,
                rel_tol,
                walk: match walk {
                    WalkArg::ParticleCell => benzine_tree::gravity::Walk::ParticleCell,
                    WalkArg::Fmm => benzine_tree::gravity::Walk::CellCell,
                },
                ..GravityOptions::default()
            };
            with_threads(threads, || {
                forces(&input, &output, soft, layout, &opts, ranks)
            })
        }
    }
}

/// `benzine ic cosmo`: the box as a Tipsy file in code units (header time
/// a at z_start) and OUT.toml, the parameters of a comoving run from it.
fn cosmo_ic(c: &CosmoArgs, eps: Option<f64>, seed: u64, output: &std::path::Path) -> Result<()> {
    use benzine_ic::cosmo::{CosmologicalIc, MEAN_MOLECULAR_WEIGHT, Transfer};
    use benzine_ic::linear::TableColumn;
    let transfer = match &c.transfer_table {
        None => Transfer::EisensteinHu,
        Some(path) => Transfer::Table {
            path: path.clone(),
            column: c.transfer_column,
            kind: match c.transfer_kind.as_str() {
                "t" => TableColumn::Transfer,
                "t-over-k2" => TableColumn::TransferOverK2,
                _ => TableColumn::Power,
            },
        },
    };
    let mut ic = CosmologicalIc {
        n_grid: c.n_grid,
        box_mpc_h: c.box_mpc_h,
        z_start: c.z_start,
        seed,
        sigma8: c.sigma8,
        n_s: c.n_s,
        omega_m: c.omega_m,
        omega_lambda: c.omega_lambda,
        omega_b: c.omega_b,
        h: c.h,
        lpt: c.lpt,
        gas: c.gas,
        transfer,
        ..CosmologicalIc::default()
    };
    if let Some(e) = eps {
        // --eps is in code length (the box side); the IC wants it per spacing.
        ic.eps_fraction = e * c.n_grid as f64;
    }
    let b = ic.generate().context("benzine ic cosmo")?;
    let p = b.to_code_units();
    let cu = b.code_units();
    let opts = benzine_io::tipsy::TipsyWriteOptions {
        temperature: benzine_io::tipsy::TemperatureUnits {
            gas_const: cu.gas_const,
            mean_molecular_weight: MEAN_MOLECULAR_WEIGHT,
            gamma: 5.0 / 3.0,
        },
        ..Default::default()
    };
    benzine_io::tipsy::write_tipsy(output, b.a_start, &p, &opts)
        .with_context(|| format!("cannot write {}", output.display()))?;
    let toml_path = with_suffix(output, "toml");
    let name = output
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let text = b.params_toml(&name, &format!("{name}.out"));
    let tmp = with_suffix(&toml_path, "tmp");
    std::fs::write(&tmp, &text)
        .and_then(|_| std::fs::rename(&tmp, &toml_path))
        .with_context(|| format!("cannot write {}", toml_path.display()))?;
    println!(
        "wrote {} ({} particles, a = {:.6}) and {}: run it with `benzine run {}`",
        output.display(),
        p.len(),
        b.a_start,
        toml_path.display(),
        toml_path.display()
    );
    println!(
        "code units: length {:.6e} kpc (comoving box), mass {:.6e} Msun, velocity {:.6e} km/s, H0 {:.10}",
        cu.length_unit_kpc, cu.mass_unit_msun, cu.velocity_km_s, cu.hubble0
    );
    Ok(())
}

/// Run `f` on a rayon pool of `threads` threads (the global pool if `None`).
pub(crate) fn with_threads<R: Send>(
    threads: Option<usize>,
    f: impl FnOnce() -> Result<R> + Send,
) -> Result<R> {
    match threads {
        None => f(),
        Some(0) => bail!("--threads must be at least 1"),
        Some(t) => rayon::ThreadPoolBuilder::new()
            .num_threads(t)
            .build()
            .context("cannot start the thread pool")?
            .install(f),
    }
}

/// Run `job` on every rank: one rank per MPI process under `mpirun` (with
/// the `mpi` feature), else `ranks` ranks of the threads backend. An error
/// on any rank ends every rank; it is reported once, by the lowest failing
/// rank (under MPI that rank prints it and every process exits 1).
pub fn on_ranks<F>(ranks: usize, job: F) -> Result<()>
where
    F: Fn(&AnyMdl<'_>) -> Result<()> + Sync,
{
    if harness::launched_by_mpirun() && !cfg!(feature = "mpi") {
        bail!(
            "started by mpirun, but this benzine was built without MPI: build it with `cargo build --release --features mpi`"
        );
    }
    if ranks == 0 {
        bail!("the number of ranks must be at least 1");
    }
    let results = harness::run_ranks(ranks, |mdl| {
        let r = job(mdl).map_err(|e| format!("{e:#}"));
        let r = harness::first_error(mdl, r);
        #[cfg(feature = "mpi")]
        if let AnyMdl::Mpi(m) = mdl {
            m.exit_on_error(r);
            return Ok(());
        }
        r
    });
    match results.into_iter().next() {
        Some(Err(e)) if e.failed > 0 => Err(anyhow!("{}", e.message)),
        Some(Err(e)) => Err(anyhow!("{e}")),
        _ => Ok(()),
    }
}

/// `benzine forces`: rank 0 reads, ORB spreads the particles, every rank
/// computes its domain's forces, rank 0 writes them in file order.
pub fn forces(
    input: &std::path::Path,
    output: &std::path::Path,
    soft: Option<f64>,
    layout: Layout,
    opts: &GravityOptions,
    ranks: usize,
) -> Result<()> {
    if let Some(eps) = soft
        && !(eps.is_finite() && eps >= 0.0)
    {
        bail!("--soft must be a non-negative number, got {eps}");
    }
    opts.validate().context("bad gravity option")?;
    on_ranks(ranks, |mdl| {
        forces_rank(mdl, input, output, soft, layout, opts)
    })
}

/// One particle's result on its way to rank 0.
#[derive(Clone, Copy, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
pub(crate) struct ForceRecord {
    pub(crate) id: u64,
    pub(crate) acc: [f64; 3],
    pub(crate) pot: f64,
    pub(crate) interactions: f64,
}

fn forces_rank<M: Mdl>(
    mdl: &M,
    input: &std::path::Path,
    output: &std::path::Path,
    soft: Option<f64>,
    layout: Layout,
    opts: &GravityOptions,
) -> Result<()> {
    let rank0 = mdl.rank() == Rank(0);
    let read = if rank0 {
        read_tipsy(input, &TipsyReadOptions::default())
            .map(|s| s.particles)
            .with_context(|| format!("cannot read {}", input.display()))
    } else {
        Ok(Particles::new())
    };
    // Every rank learns whether rank 0 could read the file before anyone
    // leaves (on_ranks then reports rank 0's own message).
    let ok = mdl.all_ok(read.is_ok());
    let mut p = read?;
    if !ok {
        bail!("rank 0 could not read {}", input.display());
    }
    let n_total = mdl.sum_u64(p.len() as u64);
    if let Some(e) = soft {
        p.eps.iter_mut().for_each(|x| *x = e);
    }
    let t_orb = Instant::now();
    if mdl.size() > 1 {
        // Domains over the particles' bounding box; with a periodic box the
        // gravity calculation wraps positions itself.
        decompose(mdl, &mut p, &OrbOptions::default()).context("domain decomposition")?;
    }
    let orb_seconds = mdl.max_f64(t_orb.elapsed().as_secs_f64());
    let t0 = Instant::now();
    let r = gravity_collective(mdl, &p.pos, &p.mass, &p.eps, None, opts)
        .with_context(|| format!("gravity of {}", input.display()))?;
    let dt = mdl.max_f64(t0.elapsed().as_secs_f64());
    let mine: Vec<ForceRecord> = (0..p.len())
        .map(|i| ForceRecord {
            id: p.id[i],
            acc: r.acc[i],
            pot: r.pot[i],
            interactions: r.interactions[i],
        })
        .collect();
    let all = mdl.all_gather(&mine);
    let (reads, hits, bytes) = (
        mdl.sum_u64(r.cache.requests),
        mdl.sum_u64(r.cache.hits),
        mdl.sum_u64(r.cache.bytes),
    );
    if !rank0 {
        return Ok(());
    }
    // Tipsy arrays are in file order, which is id order after reading.
    let mut all: Vec<ForceRecord> = all.into_iter().flatten().collect();
    all.sort_by_key(|x| x.id);
    debug_assert_eq!(all.len() as u64, n_total);
    let acc: Vec<[f64; 3]> = all.iter().map(|x| x.acc).collect();
    let pot: Vec<f64> = all.iter().map(|x| x.pot).collect();
    let inter: f64 = all.iter().map(|x| x.interactions).sum();
    let acc_path = with_suffix(output, "acc");
    let pot_path = with_suffix(output, "pot");
    let layout = match layout {
        Layout::Blocked => VectorLayout::Blocked,
        Layout::Interleaved => VectorLayout::Interleaved,
    };
    write_vector_array(&acc_path, &acc, layout)
        .with_context(|| format!("cannot write {}", acc_path.display()))?;
    write_scalar_array(&pot_path, &pot)
        .with_context(|| format!("cannot write {}", pot_path.display()))?;
    eprintln!(
        "benzine forces: {} particles on {} ranks, theta {}, order {}{}: gravity {:.3} s (domains {:.3} s), {:.1} interactions per particle; remote reads {} (hit rate {:.3}, {:.2} MB); wrote {} and {}",
        n_total,
        mdl.size(),
        opts.theta,
        opts.order,
        opts.periodic
            .map(|l| format!(", periodic {l}"))
            .unwrap_or_default(),
        dt,
        orb_seconds,
        inter / n_total.max(1) as f64,
        reads,
        if reads == 0 {
            1.0
        } else {
            hits as f64 / reads as f64
        },
        bytes as f64 / 1e6,
        acc_path.display(),
        pot_path.display()
    );
    Ok(())
}

pub(crate) fn with_suffix(base: &std::path::Path, ext: &str) -> PathBuf {
    let mut s = base.as_os_str().to_owned();
    s.push(".");
    s.push(ext);
    PathBuf::from(s)
}
