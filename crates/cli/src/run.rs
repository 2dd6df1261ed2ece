//! `benzine run` and `benzine params`.

use anyhow::{Context, Result, bail};
use benzine_integrate::Simulation;
use benzine_integrate::logger::{Logger, NullLogger, auto_logger};
use benzine_integrate::params::{Params, SnapshotFiles, SnapshotFormat};
use benzine_integrate::stop::StopFlag;
use benzine_io::gadget_hdf5::set_file_name;
use benzine_mdl::{Mdl, MdlExt, Rank};
use std::path::Path;

/// `benzine params [--explain] [FILE]`.
pub fn params(explain: bool, file: Option<&Path>) -> Result<()> {
    if explain {
        print!("{}", Params::explain());
    }
    if let Some(f) = file {
        let (p, warnings) =
            Params::from_file(f).with_context(|| format!("cannot read {}", f.display()))?;
        for w in warnings {
            eprintln!("warning: {w}");
        }
        print!("{}", p.to_toml_string());
    }
    if !explain && file.is_none() {
        bail!(
            "say what to show: `benzine params --explain`, or `benzine params FILE` to check a file"
        );
    }
    Ok(())
}

/// `benzine run PARAMS [--set KEY=VALUE ...]` or `benzine run --restart
/// CHECKPOINT`.
pub fn run(
    params: Option<&Path>,
    restart: Option<&Path>,
    ranks: Option<usize>,
    threads: Option<usize>,
    set: &[String],
) -> Result<()> {
    let loaded = match params {
        Some(f) => {
            let (mut p, warnings) =
                Params::from_file(f).with_context(|| format!("cannot read {}", f.display()))?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            for a in set {
                p.set(a, "--set")?;
            }
            Some(p)
        }
        None => None,
    };
    if restart.is_some() && !set.is_empty() {
        bail!("--set cannot change a restart: a checkpoint continues with its own parameters");
    }
    if loaded.is_none() && restart.is_none() {
        bail!("benzine run needs a parameter file, or --restart CHECKPOINT");
    }
    let ranks = ranks.or(loaded.as_ref().map(|p| p.run.ranks)).unwrap_or(1);
    if ranks == 0 {
        bail!("--ranks must be at least 1");
    }
    let threads = threads.or(loaded.as_ref().map(|p| p.run.threads).filter(|&t| t > 0));
    let stop = StopFlag::install().context("cannot install the SIGINT/SIGTERM handler")?;
    crate::with_threads(threads, || {
        crate::on_ranks(ranks, |mdl| rank_run(mdl, loaded.clone(), restart, &stop))
    })
}

fn rank_run<M: Mdl>(
    mdl: &M,
    params: Option<Params>,
    restart: Option<&Path>,
    stop: &StopFlag,
) -> Result<()> {
    let mut sim = match (restart, params) {
        (Some(ck), _) => {
            let sim = Simulation::restart(mdl, ck)
                .with_context(|| format!("cannot restart from {}", ck.display()))?;
            // The checkpoint's output path is as the run had it, relative to
            // the folder it was started in: fail now, not after the steps
            // at the first write.
            let out = &sim.params().run.output;
            if let Some(dir) = out.parent().filter(|d| !d.as_os_str().is_empty())
                && !dir.is_dir()
            {
                bail!(
                    "cannot restart from {}: its output {} is relative to the folder the run                      was started in, and {} is not a folder here; restart from that folder",
                    ck.display(),
                    out.display(),
                    dir.display()
                );
            }
            sim
        }
        (None, Some(p)) => {
            if p.run.input.is_none() {
                bail!(
                    "run.input (GASOLINE achInFile) is not set: the run has no initial conditions"
                );
            }
            let sim = Simulation::from_input(mdl, p)?;
            for n in sim.input_notes() {
                eprintln!("{n}");
            }
            sim
        }
        (None, None) => unreachable!("checked by the caller"),
    };
    let mut logger: Box<dyn Logger> = if mdl.rank() == Rank(0) {
        auto_logger(sim.params().run.n_steps)
    } else {
        Box::new(NullLogger)
    };
    let out = sim.run_with_outputs(mdl, logger.as_mut(), Some(stop), analysis_hook)?;
    logger.finish();
    if sim.params().run.n_steps == 0 {
        // GASOLINE's force-test mode: no steps, the initial forces written
        // as a snapshot and Tipsy arrays OUT.000000, .acc and .pot.
        write_forces(mdl, &sim)?;
    }
    if mdl.rank() == Rank(0) {
        if out.interrupted {
            eprintln!(
                "benzine: stopped by a signal after step {}; checkpoint {} written",
                sim.step_number(),
                out.checkpoints
                    .last()
                    .map(|p| p.display().to_string())
                    .unwrap_or_default()
            );
        }
        // A per-rank HDF5 set is named by its files, not its base name.
        let run = &sim.params().run;
        let per_rank = run.snapshot_format == SnapshotFormat::Hdf5
            && run.snapshot_files == SnapshotFiles::PerRank
            && mdl.size() > 1;
        for s in &out.snapshots {
            if per_rank {
                eprintln!(
                    "wrote {} to {} (one file per rank)",
                    set_file_name(s, 0).display(),
                    set_file_name(s, mdl.size() - 1).display()
                );
            } else {
                eprintln!("wrote {}", s.display());
            }
        }
    }
    Ok(())
}

/// The forces of the current state: the snapshot `output.%06d` and the
/// arrays `output.%06d.acc` (blocked layout) and `.pot`, in id order.
fn write_forces<M: Mdl>(mdl: &M, sim: &Simulation) -> Result<()> {
    let path = sim.snapshot_path(sim.step_number());
    sim.write_snapshot(mdl, &path)?;
    let p = sim.particles();
    let mine: Vec<crate::ForceRecord> = (0..p.len())
        .map(|i| crate::ForceRecord {
            id: p.id[i],
            acc: p.acc[i],
            pot: p.pot[i],
            interactions: p.work[i],
        })
        .collect();
    let all = mdl.all_gather(&mine);
    let result = if mdl.rank() == Rank(0) {
        let mut all: Vec<crate::ForceRecord> = all.into_iter().flatten().collect();
        all.sort_by_key(|x| x.id);
        let acc: Vec<[f64; 3]> = all.iter().map(|x| x.acc).collect();
        let pot: Vec<f64> = all.iter().map(|x| x.pot).collect();
        let acc_path = crate::with_suffix(&path, "acc");
        let pot_path = crate::with_suffix(&path, "pot");
        benzine_io::tipsy_array::write_vector_array(
            &acc_path,
            &acc,
            benzine_io::tipsy_array::VectorLayout::Blocked,
        )
        .and_then(|_| benzine_io::tipsy_array::write_scalar_array(&pot_path, &pot))
        .map(|_| {
            eprintln!(
                "wrote {}, {} and {}",
                path.display(),
                acc_path.display(),
                pot_path.display()
            )
        })
        .map_err(anyhow::Error::from)
    } else {
        Ok(())
    };
    let ok = mdl.all_ok(result.is_ok());
    result?;
    if !ok {
        bail!("rank 0 could not write the force arrays");
    }
    Ok(())
}

/// The `[analysis]` hook of [`Simulation::run_with_outputs`]: halos, P(k)
/// and the image beside each snapshot, reported through the logger.
pub(crate) fn analysis_hook<M: Mdl>(
    mdl: &M,
    sim: &Simulation,
    path: &Path,
    logger: &mut dyn Logger,
) -> Result<()> {
    if let Some(s) = crate::analyse::at_snapshot(mdl, sim, path)? {
        logger.message(&format!(
            "analysis of {}: {} halos (largest {}), wrote {}",
            path.display(),
            s.n_halos,
            s.largest.map_or("none".to_string(), |(n, m)| format!(
                "{n} particles, mass {m:.4e}"
            )),
            s.files
                .iter()
                .map(|f| f.display().to_string())
                .collect::<Vec<_>>()
                .join(", ")
        ));
    }
    Ok(())
}
