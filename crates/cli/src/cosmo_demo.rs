//! The default run (`cargo run --release`, `benzine demo cosmo`): a small
//! LambdaCDM box of dark matter and adiabatic gas from z = 49 to 0.
//!
//! It is `benzine ic cosmo` followed by `benzine run` with `[analysis]`
//! on, in one command: the initial conditions and their parameter file are
//! written into the output folder (`DIR/cosmo.ic`, `DIR/cosmo.toml`, so
//! `benzine run DIR/cosmo.toml` repeats the run), then the run writes its
//! snapshots `DIR/cosmo.%06d` with `.halos.csv`, `.pk.csv` and `.png`
//! beside each, and its log `DIR/cosmo.log`. At the end it prints where
//! the files are and a summary: halos found, the largest halo's mass in
//! Msun/h, the Layzer-Irvine energy check, and the growth of the largest
//! scales' power against linear theory, D(a)^2.
//!
//! The cost of the default size is measured in `docs/analysis.md`
//! ("The default run").

use std::path::PathBuf;

use anyhow::{Context, Result, bail};
use benzine_analysis::power::{power_spectrum, power_spectrum_interlaced};
use benzine_ic::cosmo::{CosmologicalIc, MEAN_MOLECULAR_WEIGHT};
use benzine_integrate::Simulation;
use benzine_integrate::logger::{LogRecord, Logger, NullLogger, PlainLogger, auto_logger};
use benzine_integrate::params::Params;
use benzine_integrate::stop::StopFlag;
use benzine_mdl::{Mdl, Rank};

use crate::analyse::{AnalysisSummary, at_snapshot, frame_of};

/// The options of the default run.
#[derive(Clone, Debug)]
pub struct CosmoDemo {
    /// Particles per side of each lattice (dark matter, and gas).
    pub n_grid: usize,
    /// Comoving box side, Mpc/h.
    pub box_mpc_h: f64,
    /// Whether to add the gas lattice (adiabatic SPH).
    pub gas: bool,
    /// Start and final redshifts.
    pub z_start: f64,
    /// Final redshift.
    pub z_final: f64,
    /// Base steps from z_start to z_final.
    pub n_steps: u64,
    /// The time-step accuracy `eta` of EpsAccStep (`run.eta`).
    pub eta: f64,
    /// Snapshots (each analysed), evenly spaced in base steps; the last at
    /// the end.
    pub n_outputs: u64,
    /// The output folder.
    pub out: PathBuf,
    /// Random seed of the field.
    pub seed: u64,
    /// Ranks of the threads backend.
    pub ranks: usize,
}

impl Default for CosmoDemo {
    fn default() -> Self {
        // 2 x 32^3 in about 5 minutes on 2 cores at eta 0.2 (7.7 at
        // GASOLINE's 0.1); docs/analysis.md, "The default run".
        CosmoDemo {
            n_grid: 32,
            box_mpc_h: 64.0,
            gas: true,
            z_start: 49.0,
            z_final: 0.0,
            n_steps: 128,
            // Twice GASOLINE's 0.1 (GADGET's ErrTolIntAccuracy 0.025 is
            // 0.22 in this form): halos and P(k) as close to eta 0.05's
            // as 0.1's are, for 0.66 of the time (docs/analysis.md, "The
            // default run's time steps").
            eta: 0.2,
            n_outputs: 4,
            out: PathBuf::from("benzine-out"),
            seed: 1,
            ranks: 1,
        }
    }
}

/// What the default run found: printed at the end, returned for tests.
#[derive(Clone, Debug)]
pub struct CosmoSummary {
    /// Snapshots written.
    pub snapshots: Vec<PathBuf>,
    /// Every file the analysis wrote.
    pub analysis_files: Vec<PathBuf>,
    /// The log file.
    pub log: PathBuf,
    /// Halos in the last snapshot.
    pub n_halos: usize,
    /// The largest halo's particle count and mass in Msun/h (last
    /// snapshot), if any.
    pub largest: Option<(usize, f64)>,
    /// Layzer-Irvine: the change of the conserved total over the run,
    /// relative to the final |potential energy|.
    pub energy_error: f64,
    /// The same with the gas's heat counted as the work of its pressure
    /// and viscous forces (`LogRecord::total_from_work`): the time
    /// integration's error alone. Equal to `energy_error` without gas.
    pub energy_error_work: f64,
    /// The power of the largest scales at the end over that of the initial
    /// conditions, divided by linear theory's `(D(a_end) / D(a_start))^2`:
    /// `(k, measured ratio / D^2 ratio, modes)` for the first bins.
    pub growth: Vec<(f64, f64, u64)>,
}

/// Run the default problem with `opts`.
pub fn run(opts: &CosmoDemo) -> Result<CosmoSummary> {
    if opts.n_grid < 4 || !opts.n_grid.is_multiple_of(2) {
        bail!("--n-grid must be an even number >= 4, got {}", opts.n_grid);
    }
    if !(opts.z_final >= 0.0 && opts.z_final < opts.z_start) {
        bail!(
            "--z-final must be in [0, z_start = {}), got {}",
            opts.z_start,
            opts.z_final
        );
    }
    if !(opts.eta.is_finite() && opts.eta > 0.0) {
        bail!("--eta must be positive and finite, got {}", opts.eta);
    }
    if opts.n_steps == 0 || opts.n_outputs == 0 || opts.n_outputs > opts.n_steps {
        bail!(
            "--steps must be positive and --outputs between 1 and --steps (got {} and {})",
            opts.n_steps,
            opts.n_outputs
        );
    }
    std::fs::create_dir_all(&opts.out)
        .with_context(|| format!("cannot create {}", opts.out.display()))?;
    let ic = CosmologicalIc {
        n_grid: opts.n_grid,
        box_mpc_h: opts.box_mpc_h,
        z_start: opts.z_start,
        seed: opts.seed,
        gas: opts.gas,
        ..CosmologicalIc::default()
    };
    let b = ic.generate().context("the initial conditions")?;
    let p = b.to_code_units();
    let cu = b.code_units();
    let ic_path = opts.out.join("cosmo.ic");
    let wopts = benzine_io::tipsy::TipsyWriteOptions {
        temperature: benzine_io::tipsy::TemperatureUnits {
            gas_const: cu.gas_const,
            mean_molecular_weight: MEAN_MOLECULAR_WEIGHT,
            gamma: 5.0 / 3.0,
        },
        ..Default::default()
    };
    benzine_io::tipsy::write_tipsy(&ic_path, b.a_start, &p, &wopts)
        .with_context(|| format!("cannot write {}", ic_path.display()))?;
    let mut toml = b.params_toml("cosmo.ic", "cosmo");
    toml.push_str("\n[analysis]\nenabled = true\n");
    let toml_path = opts.out.join("cosmo.toml");
    let mut params = Params::from_toml_str(&toml, "the default run's parameters")
        .context("the default run's parameters")?
        .0;
    params.run.n_steps = opts.n_steps;
    params.run.eta = opts.eta;
    params.run.output_interval = opts.n_steps.div_ceil(opts.n_outputs);
    params.cosmology.redshift_final = Some(opts.z_final);
    params.run.log_interval = 1;
    // The file, written from the parameters in effect (relative names:
    // `benzine run` resolves them against the file's folder).
    benzine_io::write_file_atomically(&toml_path, params.to_toml_string().as_bytes())
        .with_context(|| format!("cannot write {}", toml_path.display()))?;
    let (params, _) = Params::from_file(&toml_path)
        .with_context(|| format!("cannot read {}", toml_path.display()))?;

    // The initial power spectrum, for the growth check at the end.
    let a_start = b.a_start;
    let frame = frame_of(&params).context("the default run is periodic")?;
    let pk_grid = params.analysis.pk_grid;
    let scale =
        frame.length_cm.unwrap_or(0.0) / benzine_io::units::MPC_CM * frame.hubble_h.unwrap_or(0.0);
    // The same estimator as the snapshots' tables.
    let pk0 = if params.analysis.power_interlace {
        power_spectrum_interlaced
    } else {
        power_spectrum
    }(
        &p.pos
            .iter()
            .map(|x| x.map(|v| v * scale))
            .collect::<Vec<_>>(),
        &p.mass,
        frame.box_code * scale,
        pk_grid,
    )
    .context("the initial power spectrum")?;

    println!(
        "benzine default run: LambdaCDM box {} Mpc/h, {}^3 dark matter{}, z = {} to {}, {} base \
         steps (eta {}), {} rank{}; writing into {}",
        opts.box_mpc_h,
        opts.n_grid,
        if opts.gas {
            format!(" + {}^3 adiabatic gas", opts.n_grid)
        } else {
            String::new()
        },
        opts.z_start,
        opts.z_final,
        opts.n_steps,
        opts.eta,
        opts.ranks,
        if opts.ranks == 1 { "" } else { "s" },
        opts.out.display()
    );
    println!(
        "  gravity: theta {}, order {}, rel_tol {} (the comoving defaults); wrote {} and {}",
        params.gravity.theta,
        params.gravity.order,
        params
            .gravity
            .rel_tol_for(params.cosmology.comoving)
            .map_or("off".to_string(), |r| r.to_string()),
        ic_path.display(),
        toml_path.display()
    );

    let log_path = opts.out.join("cosmo.log");
    // The log goes to a temporary name, renamed when the run ends.
    let log_tmp = crate::with_suffix(&log_path, "tmp");
    let log_file = std::fs::File::create(&log_tmp)
        .with_context(|| format!("cannot write {}", log_tmp.display()))?;
    let log_file = std::sync::Mutex::new(Some(log_file));
    let stop = StopFlag::install().context("cannot install the SIGINT/SIGTERM handler")?;
    let result = std::sync::Mutex::new(None);
    crate::on_ranks(opts.ranks, |mdl| {
        let file = if mdl.rank() == Rank(0) {
            log_file.lock().expect("no rank panicked holding it").take()
        } else {
            None
        };
        let r = rank_run(mdl, &params, file, &stop)?;
        if mdl.rank() == Rank(0) {
            *result.lock().expect("no rank panicked holding it") = Some(r);
        }
        Ok(())
    })?;
    std::fs::rename(&log_tmp, &log_path)
        .with_context(|| format!("cannot write {}", log_path.display()))?;
    let (records, snapshots, last): (Vec<LogRecord>, Vec<PathBuf>, Vec<AnalysisSummary>) = result
        .into_inner()
        .expect("no rank panicked holding it")
        .context("rank 0 returned no result")?;
    let final_summary = last.last().context("no snapshot was analysed")?;

    // The summary.
    let h = frame.hubble_h.unwrap_or(0.0);
    let msun_h = cu.mass_unit_msun * h;
    let (first, end) = (
        records.first().context("no log record")?,
        records.last().context("no log record")?,
    );
    let energy_error = (end.total - first.total) / end.potential.abs();
    let energy_error_work = (end.total_from_work - first.total_from_work) / end.potential.abs();
    let bg = ic.background().context("the background cosmology")?;
    let d2 = (bg.growth(end.a) / bg.growth(a_start)).powi(2);
    let growth: Vec<(f64, f64, u64)> = match &final_summary.power {
        Some(ps) => {
            ps.k.iter()
                .zip(&ps.p)
                .zip(&pk0.p)
                .zip(&ps.n_modes)
                .take(3)
                .map(|(((&k, &pe), &p0), &n)| (k, pe / p0 / d2, n))
                .collect()
        }
        None => Vec::new(),
    };
    let summary = CosmoSummary {
        snapshots: snapshots.clone(),
        analysis_files: last.iter().flat_map(|s| s.files.clone()).collect(),
        log: log_path.clone(),
        n_halos: final_summary.n_halos,
        largest: final_summary.largest.map(|(n, m)| (n, m * msun_h)),
        energy_error,
        energy_error_work,
        growth,
    };
    println!(
        "\nbenzine default run: done at z = {:.3}.",
        1.0 / end.a - 1.0
    );
    println!(
        "  files in {}: initial conditions cosmo.ic and parameters cosmo.toml, log {}, \
         snapshots {}, each with .halos.csv, .pk.csv, .png",
        opts.out.display(),
        log_path.file_name().unwrap_or_default().to_string_lossy(),
        snapshots
            .iter()
            .map(|s| s
                .file_name()
                .unwrap_or_default()
                .to_string_lossy()
                .into_owned())
            .collect::<Vec<_>>()
            .join(", ")
    );
    println!(
        "  halos (friends-of-friends, b = {}, >= {} particles): {}; largest {}",
        params.analysis.fof_b,
        params.analysis.min_members,
        summary.n_halos,
        summary.largest.map_or("none".to_string(), |(n, m)| format!(
            "{n} particles, {m:.3e} Msun/h"
        ))
    );
    println!(
        "  energy (Layzer-Irvine): the conserved total changed by {:.2e} of the final |W| over the run",
        summary.energy_error
    );
    if params.gas.enabled {
        println!(
            "  energy, the gas's heat counted as the work of its forces (the Hubble flow's share of \
             the viscous heating and the kernel's Hubble cooling left out): {:.2e} of the final |W|",
            summary.energy_error_work
        );
    }
    for (k, r, n) in &summary.growth {
        println!(
            "  P(k) growth at k = {k:.4} h/Mpc ({n} modes): P_end / P_start = {r:.3} x linear D(a)^2 ({d2:.1})"
        );
    }
    if let Some(png) = summary
        .analysis_files
        .iter()
        .rfind(|f| f.extension().is_some_and(|e| e == "png"))
    {
        println!("  picture (gas left, dark matter right): {}", png.display());
    }
    Ok(summary)
}

type RankResult = (Vec<LogRecord>, Vec<PathBuf>, Vec<AnalysisSummary>);

/// A logger that shows progress and also writes the plain log to a file.
struct Tee {
    screen: Box<dyn Logger>,
    file: PlainLogger<std::io::BufWriter<std::fs::File>>,
}

impl Logger for Tee {
    fn log(&mut self, r: &LogRecord) {
        self.screen.log(r);
        self.file.log(r);
    }
    fn message(&mut self, text: &str) {
        self.screen.message(text);
        self.file.message(text);
    }
    fn finish(&mut self) {
        self.screen.finish();
        self.file.finish();
    }
}

fn rank_run<M: Mdl>(
    mdl: &M,
    params: &Params,
    log_file: Option<std::fs::File>,
    stop: &StopFlag,
) -> Result<RankResult> {
    let mut sim = Simulation::from_input(mdl, params.clone())?;
    let mut logger: Box<dyn Logger> = match log_file {
        Some(f) => Box::new(Tee {
            screen: auto_logger(params.run.n_steps),
            file: PlainLogger::new(std::io::BufWriter::new(f)),
        }),
        None => Box::new(NullLogger),
    };
    let mut analyses = Vec::new();
    let out = sim.run_with_outputs(
        mdl,
        logger.as_mut(),
        Some(stop),
        |mdl, sim, path, logger| -> Result<()> {
            if let Some(s) = at_snapshot(mdl, sim, path)? {
                logger.message(&format!(
                    "analysis of {}: {} halos, wrote .halos.csv, .pk.csv, .png",
                    path.display(),
                    s.n_halos
                ));
                analyses.push(s);
            }
            Ok(())
        },
    )?;
    logger.finish();
    drop(logger);
    if out.interrupted {
        bail!(
            "stopped by a signal after step {}; checkpoint written (continue with `benzine run \
             --restart`)",
            sim.step_number()
        );
    }
    Ok((out.records, out.snapshots, analyses))
}
