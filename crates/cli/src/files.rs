//! `benzine info FILE` and `benzine convert IN OUT`: snapshots of every
//! format benzine reads (Tipsy, benzine HDF5, GADGET HDF5 initial
//! conditions, checkpoints), told apart by their first bytes.

use std::path::Path;

use anyhow::{Context, Result, bail};
use benzine_integrate::checkpoint::{MAGIC, read_checkpoint};
use benzine_integrate::params::Params;
use benzine_io::gadget_hdf5::{
    GadgetIcOptions, Hdf5Input, Hdf5WriteOptions, SnapshotHeader, is_hdf5, read_hdf5_input,
    write_hdf5_snapshot,
};
use benzine_io::tipsy::{
    StarFields, TemperatureUnits, TipsyReadOptions, TipsyWriteOptions, read_tipsy, write_tipsy,
};
use benzine_io::units::Units;
use benzine_particles::{Kind, Particles};

/// A snapshot in memory, whatever file it came from.
pub(crate) struct Loaded {
    pub(crate) format: String,
    /// Header time: a in comoving files, t otherwise.
    time: f64,
    pub(crate) comoving: Option<bool>,
    pub(crate) particles: Particles,
    stars: Option<StarFields>,
    notes: Vec<String>,
    /// Periodic box side (code length; 0 if the file has none).
    pub(crate) box_size: f64,
    /// The code length in cm and the Hubble parameter h, where the file
    /// (or the parameter file) gives them.
    pub(crate) length_cm: Option<f64>,
    pub(crate) hubble_h: Option<f64>,
}

/// What the optional parameter file says about units and the gas.
pub(crate) struct FileContext {
    temperature: TemperatureUnits,
    units: Option<(Units, f64, f64)>,
    comoving: bool,
    compression: u8,
    omega: (f64, f64),
    softening: Option<f64>,
    /// `gravity.periodic`: the periodic box side (code length).
    pub(crate) periodic: Option<f64>,
}

pub(crate) fn context_of(params: Option<&Path>) -> Result<FileContext> {
    let p = match params {
        Some(f) => {
            let (p, warnings) =
                Params::from_file(f).with_context(|| format!("cannot read {}", f.display()))?;
            for w in warnings {
                eprintln!("warning: {w}");
            }
            p
        }
        None => Params::default(),
    };
    Ok(FileContext {
        temperature: TemperatureUnits {
            gas_const: p.gas.gas_const,
            mean_molecular_weight: p.gas.mean_molecular_weight,
            gamma: p.gas.gamma,
        },
        units: match (p.run.units(), p.run.mass_unit_msun, p.run.length_unit_kpc) {
            (Some(u), Some(m), Some(l)) => Some((u, m, l)),
            _ => None,
        },
        comoving: p.cosmology.comoving,
        compression: p.run.hdf5_compression.min(9) as u8,
        omega: (p.cosmology.omega_matter, p.cosmology.omega_lambda),
        softening: p.gravity.softening,
        periodic: p.gravity.periodic,
    })
}

fn starts_with_checkpoint_magic(path: &Path) -> bool {
    use std::io::Read;
    let mut b = [0u8; 8];
    std::fs::File::open(path)
        .and_then(|mut f| f.read_exact(&mut b))
        .is_ok()
        && b == MAGIC
}

pub(crate) fn load(path: &Path, cx: &FileContext) -> Result<Loaded> {
    if starts_with_checkpoint_magic(path) {
        let ck =
            read_checkpoint(path).with_context(|| format!("cannot read {}", path.display()))?;
        let comoving = ck.params.cosmology.comoving;
        return Ok(Loaded {
            format: format!(
                "benzine checkpoint (step {}, {} ranks; velocities as integrated: a^2 dx/dt in \
                 comoving runs; time is code time t)",
                ck.step,
                ck.rank_counts.len()
            ),
            time: ck.time,
            comoving: Some(comoving),
            particles: Particles::from_records(&ck.records),
            stars: None,
            notes: Vec::new(),
            box_size: ck.params.gravity.periodic.unwrap_or(0.0),
            length_cm: ck.params.run.units().map(|u| u.length_cm),
            hubble_h: None,
        });
    }
    if is_hdf5(path) {
        let opts = cx
            .units
            .map(|(units, msol_unit, kpc_unit)| GadgetIcOptions {
                units,
                msol_unit,
                kpc_unit,
                softening: cx.softening,
            });
        let read = read_hdf5_input(path, opts.as_ref())
            .with_context(|| format!("cannot read {}", path.display()))?;
        return Ok(match read {
            Hdf5Input::Snapshot(s) => Loaded {
                format: format!(
                    "benzine HDF5 snapshot (GADGET/SWIFT layout, float64 code units{})",
                    match s.units {
                        Some(u) => format!(
                            "; code units {:e} g, {:e} cm, {:e} s",
                            u.mass_g, u.length_cm, u.time_s
                        ),
                        None => String::new(),
                    }
                ),
                time: s.header.time,
                comoving: Some(s.header.comoving),
                particles: s.particles,
                stars: s.stars,
                notes: Vec::new(),
                box_size: s.header.box_size,
                length_cm: s.units.map(|u| u.length_cm),
                hubble_h: (s.header.hubble_param > 0.0).then_some(s.header.hubble_param),
            },
            Hdf5Input::Gadget(ic) => Loaded {
                format: format!(
                    "GADGET HDF5 initial conditions, h = {}, converted to code units",
                    ic.hubble_param
                ),
                time: ic.a,
                comoving: Some(true),
                particles: ic.particles,
                stars: None,
                notes: ic.log,
                box_size: ic.box_size,
                length_cm: cx.units.map(|(u, _, _)| u.length_cm),
                hubble_h: (ic.hubble_param > 0.0).then_some(ic.hubble_param),
            },
        });
    }
    let opts = TipsyReadOptions {
        temperature: cx.temperature,
        ..TipsyReadOptions::default()
    };
    let s = read_tipsy(path, &opts).with_context(|| format!("cannot read {}", path.display()))?;
    Ok(Loaded {
        format: format!("Tipsy binary ({:?}-endian)", s.endian),
        time: s.time,
        comoving: None,
        particles: s.particles,
        stars: s.stars,
        notes: Vec::new(),
        box_size: 0.0,
        length_cm: cx.units.map(|(u, _, _)| u.length_cm),
        hubble_h: None,
    })
}

fn range<I: IntoIterator<Item = f64>>(values: I) -> Option<(f64, f64)> {
    values.into_iter().fold(None, |acc, x| match acc {
        None => Some((x, x)),
        Some((lo, hi)) => Some((lo.min(x), hi.max(x))),
    })
}

/// Push one formatted line.
macro_rules! say {
    ($out:expr, $($t:tt)*) => {
        $out.push(format!($($t)*))
    };
}

/// `benzine info FILE`: format, header, counts by kind and the range of
/// every field, per kind.
pub fn info(path: &Path, params: Option<&Path>) -> Result<()> {
    let cx = context_of(params)?;
    let s = load(path, &cx)?;
    let mut out: Vec<String> = Vec::new();
    let p = &s.particles;
    say!(out, "{}: {}", path.display(), s.format);
    let time_kind = match s.comoving {
        Some(true) => "expansion factor a",
        Some(false) => "code time t",
        None => "a in comoving runs, t otherwise",
    };
    say!(out, "time: {} ({time_kind})", s.time);
    if s.box_size > 0.0 {
        say!(out, "box: {} (code length)", s.box_size);
    }
    for n in &s.notes {
        say!(out, "note: {n}");
    }
    say!(
        out,
        "particles: {} ({} gas, {} dark, {} star)",
        p.len(),
        p.count(Kind::Gas),
        p.count(Kind::Dark),
        p.count(Kind::Star)
    );
    for kind in [Kind::Gas, Kind::Dark, Kind::Star] {
        let idx: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == kind).collect();
        if idx.is_empty() {
            continue;
        }
        say!(out, "{kind}:");
        let mut show = |name: &str, r: Option<(f64, f64)>| {
            if let Some((lo, hi)) = r {
                say!(out, "  {name:<12} {lo:>14.6e} .. {hi:<14.6e}");
            }
        };
        let ids = range(idx.iter().map(|&i| p.id[i] as f64));
        show("id", ids);
        for k in 0..3 {
            show(
                &format!("pos {}", ["x", "y", "z"][k]),
                range(idx.iter().map(|&i| p.pos[i][k])),
            );
        }
        for k in 0..3 {
            show(
                &format!("vel {}", ["x", "y", "z"][k]),
                range(idx.iter().map(|&i| p.vel[i][k])),
            );
        }
        show("mass", range(idx.iter().map(|&i| p.mass[i])));
        show("softening", range(idx.iter().map(|&i| p.eps[i])));
        show("potential", range(idx.iter().map(|&i| p.pot[i])));
        if kind == Kind::Gas
            && let Some(g) = &p.gas
        {
            show("u", range(idx.iter().map(|&i| g.u[i])));
            show(
                "temperature",
                range(
                    idx.iter()
                        .map(|&i| cx.temperature.temperature_from_u(g.u[i])),
                ),
            );
            show("density", range(idx.iter().map(|&i| g.rho[i])));
            show("h", range(idx.iter().map(|&i| g.h[i])));
            show("metals", range(idx.iter().map(|&i| g.metals[i])));
        }
        if kind == Kind::Star
            && let Some(st) = &s.stars
        {
            show("metals", range(idx.iter().map(|&i| st.metals[i])));
            show("tform", range(idx.iter().map(|&i| st.tform[i])));
        }
    }
    // One write, and a closed pipe (`benzine info F | head`) is not an error.
    let mut text = out.join("\n");
    text.push('\n');
    match std::io::Write::write_all(&mut std::io::stdout(), text.as_bytes()) {
        Err(e) if e.kind() != std::io::ErrorKind::BrokenPipe => Err(e.into()),
        _ => Ok(()),
    }
}

/// Whether `path` names an HDF5 output (`.hdf5` or `.h5`).
pub(crate) fn hdf5_name(path: &Path) -> bool {
    path.extension()
        .and_then(|e| e.to_str())
        .is_some_and(|e| e.eq_ignore_ascii_case("hdf5") || e.eq_ignore_ascii_case("h5"))
}

/// `benzine convert IN OUT`: any readable snapshot to HDF5 (`OUT` ending in
/// `.hdf5` or `.h5`) or Tipsy standard binary (any other name). Values are
/// kept as they are (Tipsy's float32 values are exact in HDF5's float64;
/// HDF5 to Tipsy rounds to float32).
pub fn convert(input: &Path, output: &Path, params: Option<&Path>) -> Result<()> {
    let cx = context_of(params)?;
    let s = load(input, &cx)?;
    if s.format.starts_with("benzine checkpoint") {
        bail!(
            "{}: a checkpoint holds velocities as integrated (a^2 dx/dt in comoving runs); \
             restart it with `benzine run --restart` and write snapshots instead",
            input.display()
        );
    }
    for n in &s.notes {
        eprintln!("{n}");
    }
    if hdf5_name(output) {
        let comoving = s.comoving.unwrap_or(cx.comoving);
        let header = SnapshotHeader {
            time: s.time,
            comoving,
            box_size: s.box_size,
            omega0: cx.omega.0,
            omega_lambda: cx.omega.1,
            hubble_param: 0.0,
        };
        let opts = Hdf5WriteOptions {
            units: cx.units.map(|u| u.0),
            temperature: cx.temperature,
            compression: cx.compression,
            parameters: &[],
            stars: s.stars.as_ref(),
            ..Hdf5WriteOptions::default()
        };
        write_hdf5_snapshot(output, &header, &s.particles, &opts)
            .with_context(|| format!("cannot write {}", output.display()))?;
    } else {
        let opts = TipsyWriteOptions {
            temperature: cx.temperature,
            stars: s.stars.as_ref(),
            ..TipsyWriteOptions::default()
        };
        write_tipsy(output, s.time, &s.particles, &opts)
            .with_context(|| format!("cannot write {}", output.display()))?;
    }
    eprintln!(
        "benzine convert: {} particles from {} to {}",
        s.particles.len(),
        input.display(),
        output.display()
    );
    Ok(())
}
