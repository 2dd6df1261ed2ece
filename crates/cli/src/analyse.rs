//! `benzine analyse SNAPSHOT`: friends-of-friends halos, the matter power
//! spectrum and a projection image of one snapshot, as
//! `DIR/NAME.halos.csv`, `DIR/NAME.pk.csv` and `DIR/NAME.png` (`NAME` the
//! snapshot's file name).
//!
//! - Halos link the dark-matter particles (all particles if there are
//!   none), `b` times their mean spacing `(L^3 / N_dark)^(1/3)`, periodic;
//!   centres are wrapped into `[0, L)`.
//! - The power spectrum is that of all the mass (every kind).
//! - The image shows gas and dark matter side by side (gas on the left)
//!   when both exist, projected along the chosen axis through the whole
//!   box.
//!
//! Units: positions, `k` and `P` are in Mpc/h when the snapshot is
//! comoving and the code length in cm and h are known (a benzine HDF5
//! snapshot with unit attributes; GADGET ICs or Tipsy with a parameter
//! file's units, h from the file or `--hubble-h`); otherwise in code
//! units. Masses and velocities stay in code units. Each CSV's comment
//! line says which.

use std::path::Path;

use anyhow::{Context, Result, bail};
use benzine_analysis::fof::{FofOptions, fof};
use benzine_analysis::image::{project, write_png};
use benzine_analysis::power::power_spectrum;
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
    /// Image side in pixels (per panel).
    pub image_pixels: usize,
    /// Projection axis: 0, 1, 2 for x, y, z.
    pub axis: usize,
    /// Box side (code length), overriding the file's and the parameters'.
    pub box_size: Option<f64>,
    /// The Hubble parameter h, where the file does not give it.
    pub hubble_h: Option<f64>,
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
    let hubble = opts.hubble_h.or(s.hubble_h);
    let (scale, length_unit) = match (s.comoving, s.length_cm, hubble) {
        (Some(true), Some(cm), Some(h)) if cm > 0.0 && h > 0.0 => (cm / MPC_CM * h, "Mpc/h"),
        _ => (1.0, "code length"),
    };
    let box_size = box_code * scale;
    let pos: Vec<[f64; 3]> = p.pos.iter().map(|x| x.map(|v| v * scale)).collect();
    std::fs::create_dir_all(out_dir)
        .with_context(|| format!("cannot create {}", out_dir.display()))?;
    let name = snapshot
        .file_name()
        .map(|n| n.to_string_lossy().into_owned())
        .unwrap_or_else(|| "snapshot".into());

    // Halos of the dark matter (all particles without any).
    let dark: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == Kind::Dark).collect();
    let linked: Vec<usize> = if dark.is_empty() {
        (0..p.len()).collect()
    } else {
        dark
    };
    let lpos: Vec<[f64; 3]> = linked.iter().map(|&i| pos[i]).collect();
    let lmass: Vec<f64> = linked.iter().map(|&i| p.mass[i]).collect();
    let lvel: Vec<[f64; 3]> = linked.iter().map(|&i| p.vel[i]).collect();
    let fof_opts = FofOptions {
        b: opts.fof_b,
        mean_spacing: None,
        periodic: Some(box_size),
        min_members: opts.min_members,
    };
    let groups = fof(&lpos, &lmass, Some(&lvel), &fof_opts)
        .with_context(|| format!("{}: friends-of-friends", snapshot.display()))?;
    let units = format!(
        "positions in {length_unit} (box {box_size:?}, centres wrapped into [0, box)), mass and \
         velocity in code units; linking length {:?} {length_unit} (b = {:?}); {} particles \
         linked ({})",
        groups.linking_length,
        opts.fof_b,
        linked.len(),
        if linked.len() < p.len() {
            "dark matter"
        } else {
            "all"
        }
    );
    let halo_file = out_dir.join(format!("{name}.halos.csv"));
    write_text(&halo_file, &halos_csv(&groups.halos, &units))?;

    // The power spectrum of all the mass.
    let ps = power_spectrum(&pos, &p.mass, box_size, opts.pk_grid)
        .with_context(|| format!("{}: power spectrum", snapshot.display()))?;
    let pk_units = format!("k in 1/({length_unit}), P and shot_noise in ({length_unit})^3");
    let pk_file = out_dir.join(format!("{name}.pk.csv"));
    write_text(&pk_file, &power_csv(&ps, &pk_units))?;

    // Gas and dark matter side by side.
    let mut panels = Vec::new();
    for kind in [Kind::Gas, Kind::Dark] {
        let idx: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == kind).collect();
        if idx.is_empty() {
            continue;
        }
        let kp: Vec<[f64; 3]> = idx.iter().map(|&i| pos[i]).collect();
        let km: Vec<f64> = idx.iter().map(|&i| p.mass[i]).collect();
        panels.push(project(
            &kp,
            &km,
            box_size,
            true,
            opts.axis,
            opts.image_pixels,
        )?);
    }
    if panels.is_empty() {
        // Stars alone.
        panels.push(project(
            &pos,
            &p.mass,
            box_size,
            true,
            opts.axis,
            opts.image_pixels,
        )?);
    }
    let png_file = out_dir.join(format!("{name}.png"));
    write_png(&png_file, &panels)?;

    println!("{}: {}", snapshot.display(), s.format);
    println!(
        "halos: {} with >= {} particles (linking length {:.4e} {length_unit}); largest: {}",
        groups.halos.len(),
        opts.min_members,
        groups.linking_length,
        groups.halos.first().map_or("none".to_string(), |h| format!(
            "{} particles, mass {:.4e}",
            h.n, h.mass
        ))
    );
    println!(
        "power spectrum: {} bins on {}^3, k {:.3e} to {:.3e} 1/({length_unit}), shot noise {:.3e}",
        ps.k.len(),
        ps.n_grid,
        ps.k.first().copied().unwrap_or(0.0),
        ps.k.last().copied().unwrap_or(0.0),
        ps.shot_noise
    );
    for f in [&halo_file, &pk_file, &png_file] {
        println!("wrote {}", f.display());
    }
    Ok(())
}
