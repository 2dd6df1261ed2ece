//! `benzine analyse SNAPSHOT`: friends-of-friends halos, the matter power
//! spectrum and a projection image of one snapshot, as
//! `DIR/NAME.halos.csv`, `DIR/NAME.pk.csv` and `DIR/NAME.png` (`NAME` the
//! snapshot's file name).
//!
//! - Halos link the dark-matter particles (all particles if there are
//!   none), `b` times their mean spacing `(L^3 / N_dark)^(1/3)`, periodic;
//!   centres are wrapped into `[0, L)`.
//!   In `benzine run` every rank links its own particles and the classes
//!   are merged across ranks (`benzine_analysis::fof::fof_on_ranks`);
//!   the catalogue is the same for any rank count.
//! - The power spectrum is that of all the mass (every kind), interlaced
//!   unless `--interlace false` (`[analysis] power_interlace`).
//! - The image shows gas and dark matter side by side (gas on the left)
//!   when both exist, projected along the chosen axis through the whole
//!   box, each particle spread by the column density of the SPH kernel of
//!   its smoothing length: the gas's own `h` when every gas particle has
//!   one, otherwise (and for dark matter) half the distance to its 32nd
//!   nearest neighbour of its kind; a kind of fewer than 64 particles (or
//!   one with a particle that has fewer than 32 others within half the
//!   box) is drawn with cloud-in-cell (`benzine_analysis::image`).
//!
//! Units: positions, `k` and `P` are in Mpc/h when the snapshot is
//! comoving and the code length in cm and h are known (a benzine HDF5
//! snapshot with unit attributes; GADGET ICs or Tipsy with a parameter
//! file's units, h from the file or `--hubble-h`); otherwise in code
//! units. Masses and velocities stay in code units. Each CSV's comment
//! line says which.

use std::path::Path;

use anyhow::{Context, Result, bail};
use benzine_analysis::fof::{FofOptions, FofResult, fof_on_ranks};
use benzine_analysis::image::{
    IMAGE_N_SMOOTH, Projection, project, project_smoothed, smoothing_lengths, write_png,
};
use benzine_analysis::power::{power_spectrum, power_spectrum_interlaced};
use benzine_analysis::table::{halos_csv, power_csv, write_text};
use benzine_io::units::MPC_CM;
use benzine_particles::Kind;

use crate::files::{context_of, load};

/// The options of `benzine analyse`.
#[derive(Clone, Debug)]
pub struct AnalyseOptions {
    /// Friends-of-friends linking length in units of the mean spacing.
    pub fof_b: f64,
    /// Least particles of a reported halo.
    pub min_members: usize,
    /// Grid cells per axis of the power spectrum.
    pub pk_grid: usize,
    /// Interlace the power spectrum's grid.
    pub interlace: bool,
    /// Image side in pixels (per panel).
    pub image_pixels: usize,
    /// Projection axis: 0, 1, 2 for x, y, z.
    pub axis: usize,
    /// Box side (code length), overriding the file's and the parameters'.
    pub box_size: Option<f64>,
    /// The Hubble parameter h, where the file does not give it.
    pub hubble_h: Option<f64>,
}

/// What one analysis found (for summaries).
#[derive(Clone, Debug)]
pub(crate) struct AnalysisSummary {
    /// Halos with at least `min_members` particles.
    pub(crate) n_halos: usize,
    /// The linking length (in `length_unit`).
    pub(crate) linking_length: f64,
    /// The largest halo's particles and mass (code units), if any.
    pub(crate) largest: Option<(usize, f64)>,
    /// The power spectrum (k and P in the length unit below), if computed.
    pub(crate) power: Option<benzine_analysis::power::PowerSpectrum>,
    /// "Mpc/h" or "code length".
    pub(crate) length_unit: &'static str,
    /// The files written.
    pub(crate) files: Vec<std::path::PathBuf>,
}

/// What the analysis needs to know about a snapshot beyond its particles.
#[derive(Clone, Copy, Debug)]
pub(crate) struct SnapshotFrame {
    /// Periodic box side, code length.
    pub(crate) box_code: f64,
    /// Whether positions are comoving.
    pub(crate) comoving: Option<bool>,
    /// The code length in cm, if known.
    pub(crate) length_cm: Option<f64>,
    /// The Hubble parameter h, if known.
    pub(crate) hubble_h: Option<f64>,
}

/// Run the analysis of `snapshot` into `out_dir` (created if missing).
pub fn analyse(
    snapshot: &Path,
    out_dir: &Path,
    params: Option<&Path>,
    opts: &AnalyseOptions,
) -> Result<()> {
    let cx = context_of(params)?;
    let s = load(snapshot, &cx)?;
    let p = &s.particles;
    if p.is_empty() {
        bail!("{}: the snapshot has no particles", snapshot.display());
    }
    let box_code = match (opts.box_size, s.box_size > 0.0, cx.periodic) {
        (Some(b), _, _) => b,
        (None, true, _) => s.box_size,
        (None, false, Some(b)) => b,
        (None, false, None) => bail!(
            "{}: the snapshot gives no periodic box; pass --box (code length) or a parameter \
             file with gravity.periodic",
            snapshot.display()
        ),
    };
    if !(box_code.is_finite() && box_code > 0.0) {
        bail!("--box must be a positive length, got {box_code}");
    }
    if opts.pk_grid == 0 {
        // `[analysis] pk_grid = 0` turns the spectrum off in runs; here the
        // spectrum is asked for.
        bail!("--pk-grid must be from 2 to 1024 (the power spectrum's n_grid), got 0");
    }
    let frame = SnapshotFrame {
        box_code,
        comoving: s.comoving,
        length_cm: s.length_cm,
        hubble_h: opts.hubble_h.or(s.hubble_h),
    };
    let name = snapshot
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "snapshot".into());
    let sum = link_halos(
        &benzine_mdl::threads::ThreadsMdl::single(),
        p,
        &frame,
        opts,
        false,
    )
    .and_then(|halos| analyse_particles(p, &frame, out_dir, &name, opts, &halos))
    .with_context(|| snapshot.display().to_string())?;
    let length_unit = sum.length_unit;
    println!("{}: {}", snapshot.display(), s.format);
    println!(
        "halos: {} with >= {} particles (linking length {:.4e} {length_unit}); largest: {}",
        sum.n_halos,
        opts.min_members,
        sum.linking_length,
        sum.largest.map_or("none".to_string(), |(n, m)| format!(
            "{n} particles, mass {m:.4e}"
        ))
    );
    if let Some(ps) = &sum.power {
        println!(
            "power spectrum: {} bins on {}^3, k {:.3e} to {:.3e} 1/({length_unit}), shot noise {:.3e}",
            ps.k.len(),
            ps.n_grid,
            ps.k.first().copied().unwrap_or(0.0),
            ps.k.last().copied().unwrap_or(0.0),
            ps.shot_noise
        );
    }
    for f in &sum.files {
        println!("wrote {}", f.display());
    }
    Ok(())
}

/// The length scale from code length to the tables' unit, and its name:
/// Mpc/h for comoving snapshots whose code length and h are known.
fn length_scale(frame: &SnapshotFrame) -> (f64, &'static str) {
    match (frame.comoving, frame.length_cm, frame.hubble_h) {
        (Some(true), Some(cm), Some(h)) if cm > 0.0 && h > 0.0 => (cm / MPC_CM * h, "Mpc/h"),
        _ => (1.0, "code length"),
    }
}

/// The halos of every rank's particles `p` (code units; this rank's in
/// `p`), in the tables' length unit.
pub(crate) struct Halos {
    /// The catalogue (the same on every rank).
    groups: FofResult,
    /// Particles linked over all ranks.
    n_linked: u64,
    /// Whether only the dark matter was linked.
    dark_only: bool,
}

/// Friends-of-friends halos of the dark matter (all particles if no rank
/// has any) of every rank's particles `p`, linked across ranks
/// (collective). Groups are numbered by size, then by their smallest
/// particle id when `by_id` (a run's ids are unique), else by their
/// smallest index in `p` (`benzine analyse`, one rank: a file's ids need
/// not be unique).
pub(crate) fn link_halos<M: benzine_mdl::Mdl>(
    mdl: &M,
    p: &benzine_particles::Particles,
    frame: &SnapshotFrame,
    opts: &AnalyseOptions,
    by_id: bool,
) -> Result<Halos> {
    use benzine_mdl::MdlExt;
    let (scale, _) = length_scale(frame);
    let n_dark = p.kind.iter().filter(|&&k| k == Kind::Dark).count();
    let dark_only = mdl.sum_u64(n_dark as u64) > 0;
    let linked: Vec<usize> = (0..p.len())
        .filter(|&i| !dark_only || p.kind[i] == Kind::Dark)
        .collect();
    let lpos: Vec<[f64; 3]> = linked
        .iter()
        .map(|&i| p.pos[i].map(|v| v * scale))
        .collect();
    let lmass: Vec<f64> = linked.iter().map(|&i| p.mass[i]).collect();
    let lvel: Vec<[f64; 3]> = linked.iter().map(|&i| p.vel[i]).collect();
    let ids: Vec<u64> = if by_id {
        linked.iter().map(|&i| p.id[i]).collect()
    } else {
        (0..linked.len() as u64).collect()
    };
    let fof_opts = FofOptions {
        b: opts.fof_b,
        mean_spacing: None,
        periodic: Some(frame.box_code * scale),
        min_members: opts.min_members,
    };
    let groups = fof_on_ranks(mdl, &lpos, &lmass, Some(&lvel), &ids, &fof_opts)
        .context("friends-of-friends")?;
    Ok(Halos {
        groups,
        n_linked: mdl.sum_u64(linked.len() as u64),
        dark_only,
    })
}

/// The analysis of particles `p` (code units) into `out_dir` as
/// `NAME.halos.csv` (the catalogue `halos`, from [`link_halos`]),
/// `NAME.pk.csv` (unless `opts.pk_grid` is 0) and `NAME.png` (unless
/// `opts.image_pixels` is 0): what `benzine analyse` and `benzine run`
/// with `[analysis]` write.
pub(crate) fn analyse_particles(
    p: &benzine_particles::Particles,
    frame: &SnapshotFrame,
    out_dir: &Path,
    name: &str,
    opts: &AnalyseOptions,
    halos: &Halos,
) -> Result<AnalysisSummary> {
    if p.is_empty() {
        bail!("no particles to analyse");
    }
    let box_code = frame.box_code;
    let (scale, length_unit) = length_scale(frame);
    let box_size = box_code * scale;
    let pos: Vec<[f64; 3]> = p.pos.iter().map(|x| x.map(|v| v * scale)).collect();
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let mut files = Vec::new();

    // Halos of the dark matter (all particles without any).
    let groups = &halos.groups;
    let units = format!(
        "positions in {length_unit} (box {box_size:?}, centres wrapped into [0, box)), mass and \
         velocity in code units; linking length {:?} {length_unit} (b = {:?}); {} particles \
         linked ({})",
        groups.linking_length,
        opts.fof_b,
        halos.n_linked,
        if halos.dark_only {
            "dark matter"
        } else {
            "all"
        }
    );
    let halo_file = out_dir.join(format!("{name}.halos.csv"));
    write_text(&halo_file, &halos_csv(&groups.halos, &units))?;
    files.push(halo_file);

    // The power spectrum of all the mass.
    let power = if opts.pk_grid > 0 {
        let ps = if opts.interlace {
            power_spectrum_interlaced(&pos, &p.mass, box_size, opts.pk_grid)
        } else {
            power_spectrum(&pos, &p.mass, box_size, opts.pk_grid)
        }
        .context("power spectrum")?;
        let pk_units = format!("k in 1/({length_unit}), P and shot_noise in ({length_unit})^3");
        let pk_file = out_dir.join(format!("{name}.pk.csv"));
        write_text(&pk_file, &power_csv(&ps, &pk_units))?;
        files.push(pk_file);
        Some(ps)
    } else {
        None
    };
    let summary = AnalysisSummary {
        n_halos: groups.halos.len(),
        linking_length: groups.linking_length,
        largest: groups.halos.first().map(|h| (h.n, h.mass)),
        power,
        length_unit,
        files,
    };
    if opts.image_pixels == 0 {
        return Ok(summary);
    }
    let mut summary = summary;

    // Gas and dark matter side by side.
    let mut panels = Vec::new();
    let gas_h = p.gas.as_ref().map(|g| &g.h);
    for kind in [Kind::Gas, Kind::Dark] {
        let idx: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == kind).collect();
        if idx.is_empty() {
            continue;
        }
        let kp: Vec<[f64; 3]> = idx.iter().map(|&i| pos[i]).collect();
        let km: Vec<f64> = idx.iter().map(|&i| p.mass[i]).collect();
        let own_h: Option<Vec<f64>> = gas_h.filter(|_| kind == Kind::Gas).and_then(|h| {
            let v: Vec<f64> = idx.iter().map(|&i| h[i] * scale).collect();
            v.iter().all(|&x| x.is_finite() && x > 0.0).then_some(v)
        });
        panels.push(panel(&kp, &km, own_h, box_size, opts)?);
    }
    if panels.is_empty() {
        // Stars alone.
        panels.push(panel(&pos, &p.mass, None, box_size, opts)?);
    }
    let png_file = out_dir.join(format!("{name}.png"));
    write_png(&png_file, &panels)?;
    summary.files.push(png_file);
    Ok(summary)
}

/// One panel of the image: each particle spread by its smoothing length
/// `h` (found from its `IMAGE_N_SMOOTH` nearest neighbours when `None`),
/// or cloud-in-cell for fewer than twice that many particles.
fn panel(
    pos: &[[f64; 3]],
    mass: &[f64],
    h: Option<Vec<f64>>,
    box_size: f64,
    opts: &AnalyseOptions,
) -> Result<Projection> {
    if h.is_none() && pos.len() < 2 * IMAGE_N_SMOOTH {
        return Ok(project(
            pos,
            mass,
            box_size,
            true,
            opts.axis,
            opts.image_pixels,
        )?);
    }
    let h = match h {
        Some(h) => h,
        // Positions and masses were checked by the analysis before; what
        // is left is a particle with fewer than 32 others within half the
        // box, for which a picture is no reason to stop a run:
        // cloud-in-cell then.
        None => match smoothing_lengths(pos, mass, box_size, IMAGE_N_SMOOTH) {
            Ok(h) => h,
            Err(_) => {
                return Ok(project(
                    pos,
                    mass,
                    box_size,
                    true,
                    opts.axis,
                    opts.image_pixels,
                )?);
            }
        },
    };
    Ok(project_smoothed(
        pos,
        mass,
        &h,
        box_size,
        true,
        opts.axis,
        opts.image_pixels,
    )?)
}

/// The frame of a running simulation's snapshots: its periodic box, and
/// (comoving runs with a unit system) the code length and h, the latter
/// from `cosmology.hubble0` as the HDF5 writer computes it.
pub(crate) fn frame_of(params: &benzine_integrate::params::Params) -> Option<SnapshotFrame> {
    use benzine_io::units::KM_S;
    let box_code = params.gravity.periodic?;
    let units = params.run.units();
    let comoving = params.cosmology.comoving;
    Some(SnapshotFrame {
        box_code,
        comoving: Some(comoving),
        length_cm: units.map(|u| u.length_cm),
        hubble_h: units
            .filter(|_| comoving)
            .map(|u| params.cosmology.hubble0 / u.time_s * MPC_CM / KM_S / 100.0),
    })
}

/// The `[analysis]` options as [`AnalyseOptions`] (projection along z).
pub(crate) fn options_of(a: &benzine_integrate::params::AnalysisParams) -> AnalyseOptions {
    AnalyseOptions {
        fof_b: a.fof_b,
        min_members: a.min_members,
        pk_grid: a.pk_grid,
        interlace: a.power_interlace,
        image_pixels: a.image_pixels,
        axis: 2,
        box_size: None,
        hubble_h: None,
    }
}

/// `benzine run`'s hook at each snapshot `path` (with `[analysis]`
/// enabled): every rank links its own particles into halos, merged across
/// ranks by particle id ([`link_halos`]; the catalogue does not depend on
/// the rank count), then sends its particles to rank 0, which writes the
/// catalogue and computes the power spectrum and the image (single-rank
/// code) beside the snapshot as `benzine analyse` would the file.
/// Collective; returns rank 0's summary (`None` on the other ranks and
/// when the analysis is off).
pub(crate) fn at_snapshot<M: benzine_mdl::Mdl>(
    mdl: &M,
    sim: &benzine_integrate::Simulation,
    path: &Path,
) -> Result<Option<AnalysisSummary>> {
    use benzine_mdl::MdlExt;
    let params = sim.params();
    if !params.analysis.enabled {
        return Ok(None);
    }
    // Validation guarantees the periodic box when the analysis is on.
    let frame = frame_of(params).context("analysis.enabled needs gravity.periodic")?;
    let opts = options_of(&params.analysis);
    let local = sim.particles_dx_dt()?;
    let halos = link_halos(mdl, &local, &frame, &opts, true)
        .with_context(|| format!("analysis of {}", path.display()))?;
    let mine = local.to_records();
    let mut send = vec![Vec::new(); mdl.size()];
    send[0] = mine;
    let recv = mdl.all_to_all_v(&send);
    let result = if mdl.rank() == benzine_mdl::Rank(0) {
        let mut records: Vec<_> = recv.into_iter().flatten().collect();
        records.sort_by_key(|r| r.id);
        let p = benzine_particles::Particles::from_records(&records);
        let dir = match path.parent() {
            Some(d) if !d.as_os_str().is_empty() => d,
            _ => Path::new("."),
        };
        let name = path
            .file_name()
            .map(|n| n.to_string_lossy().into_owned())
            .unwrap_or_else(|| "snapshot".into());
        analyse_particles(&p, &frame, dir, &name, &opts, &halos)
            .with_context(|| format!("analysis of {}", path.display()))
            .map(Some)
    } else {
        Ok(None)
    };
    if !mdl.all_ok(result.is_ok()) {
        return match result {
            Err(e) => Err(e),
            Ok(_) => bail!("rank 0's analysis failed (its message says why)"),
        };
    }
    result
}
