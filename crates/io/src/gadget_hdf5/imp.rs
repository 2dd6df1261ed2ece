//! The HDF5 side of [`super`]: everything that calls the library.

use std::path::{Path, PathBuf};

use super::{
    FilePart, GadgetIc, GadgetIcOptions, Hdf5Input, Hdf5Snapshot, Hdf5WriteOptions, SnapshotHeader,
    resolve_hdf5_path,
};

use ::hdf5::types::{FixedAscii, VarLenUnicode};
use ::hdf5::{Dataset, File, Group, H5Type};
use benzine_particles::{Kind, Particles};

use crate::IoError;
use crate::atomic::write_atomically_by_name;
use crate::tipsy::StarFields;
use crate::units::{KM_S, Units};

/// Rows per chunk of a compressed dataset.
const CHUNK_ROWS: usize = 1 << 16;

/// The GADGET particle type of each kind (`/PartTypeN`).
fn part_type(kind: Kind) -> usize {
    match kind {
        Kind::Gas => 0,
        Kind::Dark => 1,
        Kind::Star => 4,
    }
}

/// The kinds in file order (as Tipsy's: gas, dark, stars).
const FILE_ORDER: [Kind; 3] = [Kind::Gas, Kind::Dark, Kind::Star];

/// How a dataset's value scales: exponents of mass, length, time and
/// temperature, and of a (comoving runs only).
#[derive(Clone, Copy)]
struct Dims {
    m: i32,
    l: i32,
    t: i32,
    temp: i32,
    a: i32,
}

const fn dims(m: i32, l: i32, t: i32, temp: i32, a: i32) -> Dims {
    Dims { m, l, t, temp, a }
}

fn h5err(path: &Path, object: &str, e: ::hdf5::Error) -> IoError {
    IoError::Hdf5 {
        path: path.to_path_buf(),
        object: object.to_string(),
        message: e.to_string(),
    }
}

/// The HDF5 library prints its error stack to stderr unless told not to;
/// the errors are returned instead.
fn quiet() {
    ::hdf5::silence_errors(true);
}

// ------------------------------------------------------------------ writing

/// One dataset to write: name, values (row-major, `width` per particle).
struct Column<'a> {
    name: &'static str,
    width: usize,
    values: Vec<f64>,
    dims: Dims,
    description: &'a str,
}

/// Write `particles` to `path` as a benzine HDF5 snapshot (see the module
/// docs): grouped gas, dark, stars, each in store order. The store is
/// validated first; the file appears under `path` only when complete.
pub(super) fn write_hdf5_snapshot(
    path: impl AsRef<Path>,
    header: &SnapshotHeader,
    particles: &Particles,
    opts: &Hdf5WriteOptions<'_>,
) -> Result<(), IoError> {
    write_file(path.as_ref(), header, particles, opts, None)
}

/// Write file `part.index` of a set of `part.files` (see
/// [`super::write_hdf5_snapshot_part`]).
pub(super) fn write_hdf5_snapshot_part(
    path: &Path,
    header: &SnapshotHeader,
    particles: &Particles,
    opts: &Hdf5WriteOptions<'_>,
    part: &FilePart,
) -> Result<(), IoError> {
    if part.files == 0 || part.index >= part.files || part.files > MAX_FILES {
        return Err(IoError::cannot_write(
            path,
            format!(
                "file {} of a set of {} (a set has 1 to {MAX_FILES} files, indexed from 0)",
                part.index, part.files
            ),
        ));
    }
    let this = type_counts(particles);
    if let Some(t) = (0..6).find(|&t| this[t] > part.total[t]) {
        return Err(IoError::cannot_write(
            path,
            format!(
                "{} particles of type {t} in this file, more than the set's total {}",
                this[t], part.total[t]
            ),
        ));
    }
    write_file(path, header, particles, opts, Some(part))
}

/// The most files a set may have (a reader's bound on a count read from a
/// file, as for GADGET's initial conditions).
const MAX_FILES: usize = 65536;

/// Particles of each GADGET type in `p`.
fn type_counts(p: &Particles) -> [u64; 6] {
    let mut counts = [0u64; 6];
    for &k in &p.kind {
        counts[part_type(k)] += 1;
    }
    counts
}

fn write_file(
    path: &Path,
    header: &SnapshotHeader,
    particles: &Particles,
    opts: &Hdf5WriteOptions<'_>,
    part: Option<&FilePart>,
) -> Result<(), IoError> {
    let p = particles;
    if opts.gas_temperature.is_some_and(|t| t.len() != p.len())
        || opts
            .ion_fractions
            .is_some_and(|f| f.iter().any(|v| v.len() != p.len()))
    {
        return Err(IoError::cannot_write(
            path,
            "the gas temperatures or ion fractions are not one per particle",
        ));
    }
    opts.temperature.check()?;
    if opts.compression > 9 {
        return Err(IoError::BadOption {
            name: "compression",
            value: f64::from(opts.compression),
            reason: "a gzip level from 0 (none) to 9",
        });
    }
    if let Some(u) = &opts.units
        && !u.is_valid()
    {
        return Err(IoError::cannot_write(
            path,
            format!("the unit system {u:?} is not positive and finite"),
        ));
    }
    for (what, x) in [
        ("header time", header.time),
        ("box size", header.box_size),
        ("Omega0", header.omega0),
        ("OmegaLambda", header.omega_lambda),
        ("HubbleParam", header.hubble_param),
    ] {
        if !x.is_finite() {
            return Err(IoError::cannot_write(
                path,
                format!("the {what} {x} is not finite"),
            ));
        }
    }
    let n = p.len();
    let bad_len = |what: &str, len: usize| {
        IoError::cannot_write(path, format!("{what} has {len} entries, the store {n}"))
    };
    if p.kind.len() != n {
        return Err(bad_len("kind", p.kind.len()));
    }
    if let Some(g) = &p.gas {
        for (what, len) in [
            ("gas u", g.u.len()),
            ("gas rho", g.rho.len()),
            ("gas h", g.h.len()),
            ("gas pressure", g.pressure.len()),
            ("gas metals", g.metals.len()),
            ("gas du_dt", g.du_dt.len()),
            ("gas sound_speed", g.sound_speed.len()),
            ("gas vel_pred", g.vel_pred.len()),
            ("gas u_pred", g.u_pred.len()),
        ] {
            if len != n {
                return Err(bad_len(what, len));
            }
        }
    } else if p.kind.contains(&Kind::Gas) {
        return Err(IoError::cannot_write(
            path,
            "the store has gas particles but no gas fields",
        ));
    }
    if let Some(s) = opts.stars
        && (s.metals.len() != n || s.tform.len() != n)
    {
        return Err(bad_len("star fields", s.metals.len().min(s.tform.len())));
    }
    p.validate().map_err(|source| IoError::InvalidParticles {
        path: path.to_path_buf(),
        source,
    })?;
    quiet();
    write_atomically_by_name(path, |tmp| {
        let file = File::create_excl(tmp).map_err(|e| h5err(tmp, "(file)", e))?;
        write_body(tmp, &file, header, p, opts, part)?;
        file.close().map_err(|e| h5err(tmp, "(file)", e))
    })
}

fn write_body(
    path: &Path,
    file: &File,
    header: &SnapshotHeader,
    p: &Particles,
    opts: &Hdf5WriteOptions<'_>,
    part: Option<&FilePart>,
) -> Result<(), IoError> {
    let counts = type_counts(p);
    let (total, n_files) = match part {
        Some(f) => (f.total, f.files as i32),
        None => (counts, 1),
    };
    let hdr = file
        .create_group("Header")
        .map_err(|e| h5err(path, "/Header", e))?;
    let low: Vec<u32> = total.iter().map(|&c| (c & 0xffff_ffff) as u32).collect();
    let high: Vec<u32> = total.iter().map(|&c| (c >> 32) as u32).collect();
    put_attr(path, &hdr, "/Header", "NumPart_ThisFile", &counts[..])?;
    put_attr(path, &hdr, "/Header", "NumPart_Total", &low[..])?;
    put_attr(path, &hdr, "/Header", "NumPart_Total_HighWord", &high[..])?;
    put_attr(path, &hdr, "/Header", "MassTable", &[0.0f64; 6][..])?;
    let redshift = if header.comoving {
        1.0 / header.time - 1.0
    } else {
        0.0
    };
    for (name, x) in [
        ("Time", header.time),
        ("Redshift", redshift),
        ("BoxSize", header.box_size),
        ("Omega0", header.omega0),
        ("OmegaLambda", header.omega_lambda),
        ("HubbleParam", header.hubble_param),
    ] {
        put_scalar(path, &hdr, "/Header", name, x)?;
    }
    let has_stars = counts[4] > 0;
    let has_metals = p.gas.is_some() || (has_stars && opts.stars.is_some());
    for (name, x) in [
        ("NumFilesPerSnapshot", n_files),
        ("Flag_Sfr", 0),
        ("Flag_Cooling", 0),
        (
            "Flag_StellarAge",
            i32::from(has_stars && opts.stars.is_some()),
        ),
        ("Flag_Metals", i32::from(has_metals)),
        ("Flag_Feedback", 0),
        ("Flag_DoublePrecision", 1),
        ("Flag_Entropy_ICs", 0),
        ("Comoving", i32::from(header.comoving)),
    ] {
        put_scalar(path, &hdr, "/Header", name, x)?;
    }
    // A fixed-length ASCII string, as GADGET-4 and SWIFT write `Code`:
    // h5py reads it as bytes, which yt's GADGET-HDF5 frontend decodes (it
    // fails on a variable-length string, which h5py returns as str).
    put_fixed_ascii(path, &hdr, "/Header", "Code", CODE)?;

    if let Some(u) = &opts.units {
        let g = file
            .create_group("Units")
            .map_err(|e| h5err(path, "/Units", e))?;
        for (name, x) in [
            ("Unit mass in cgs (U_M)", u.mass_g),
            ("Unit length in cgs (U_L)", u.length_cm),
            ("Unit time in cgs (U_t)", u.time_s),
            ("Unit current in cgs (U_I)", 1.0),
            ("Unit temperature in cgs (U_T)", 1.0),
            // The same system under GADGET's names (AREPO, EAGLE and
            // pynbody's GADGET-HDF5 reader take them from /Units).
            ("UnitMass_in_g", u.mass_g),
            ("UnitLength_in_cm", u.length_cm),
            ("UnitTime_in_s", u.time_s),
            ("UnitVelocity_in_cm_per_s", u.velocity_cm_s()),
        ] {
            put_scalar(path, &g, "/Units", name, x)?;
        }
    }
    let params = file
        .create_group("Parameters")
        .map_err(|e| h5err(path, "/Parameters", e))?;
    for (k, v) in opts.parameters {
        put_str(path, &params, "/Parameters", k, v)?;
    }

    for kind in FILE_ORDER {
        let idx: Vec<usize> = (0..p.len()).filter(|&i| p.kind[i] == kind).collect();
        if idx.is_empty() {
            continue;
        }
        let gname = format!("/PartType{}", part_type(kind));
        let group = file
            .create_group(&gname)
            .map_err(|e| h5err(path, &gname, e))?;
        let ids: Vec<u64> = idx.iter().map(|&i| p.id[i]).collect();
        let a_com = |e: i32| if header.comoving { e } else { 0 };
        write_dataset(
            path,
            &group,
            &gname,
            "ParticleIDs",
            &ids,
            &[ids.len()],
            opts,
            header,
            dims(0, 0, 0, 0, 0),
            "Unique particle identifiers (the Tipsy iOrder of a Tipsy input)",
        )?;
        let vec3 = |f: &dyn Fn(usize) -> [f64; 3]| -> Vec<f64> {
            idx.iter().flat_map(|&i| f(i)).collect()
        };
        let scalar = |f: &dyn Fn(usize) -> f64| -> Vec<f64> { idx.iter().map(|&i| f(i)).collect() };
        let mut cols = vec![
            Column {
                name: "Coordinates",
                width: 3,
                values: vec3(&|i| p.pos[i]),
                dims: dims(0, 1, 0, 0, a_com(1)),
                description: "Positions (comoving in cosmological runs)",
            },
            Column {
                name: "Velocities",
                width: 3,
                values: vec3(&|i| p.vel[i]),
                dims: dims(0, 1, -1, 0, a_com(1)),
                description: "Coordinate velocities dx/dt (comoving x in cosmological runs: \
                              the peculiar velocity is a times this)",
            },
            Column {
                name: "Masses",
                width: 1,
                values: scalar(&|i| p.mass[i]),
                dims: dims(1, 0, 0, 0, 0),
                description: "Masses",
            },
            Column {
                name: "Potential",
                width: 1,
                values: scalar(&|i| p.pot[i]),
                dims: dims(0, 2, -2, 0, a_com(-1)),
                description: "Gravitational potential per unit mass (comoving in \
                              cosmological runs)",
            },
            Column {
                name: "Acceleration",
                width: 3,
                values: vec3(&|i| p.acc[i]),
                dims: dims(0, 1, -2, 0, a_com(-2)),
                description: "Gravitational accelerations of the last force calculation \
                              (comoving in cosmological runs)",
            },
            Column {
                name: "Softenings",
                width: 1,
                values: scalar(&|i| p.eps[i]),
                dims: dims(0, 1, 0, 0, a_com(1)),
                description: "Plummer-equivalent gravitational softenings (comoving in \
                              cosmological runs)",
            },
        ];
        if kind == Kind::Gas
            && let Some(g) = &p.gas
        {
            let t = &opts.temperature;
            cols.extend([
                Column {
                    name: "InternalEnergy",
                    width: 1,
                    values: scalar(&|i| g.u[i]),
                    dims: dims(0, 2, -2, 0, 0),
                    description: "Specific internal energies",
                },
                Column {
                    name: "Density",
                    width: 1,
                    values: scalar(&|i| g.rho[i]),
                    dims: dims(1, -3, 0, 0, a_com(-3)),
                    description: "SPH densities (comoving in cosmological runs)",
                },
                Column {
                    name: "SmoothingLength",
                    width: 1,
                    values: scalar(&|i| g.h[i]),
                    dims: dims(0, 1, 0, 0, a_com(1)),
                    description: "SPH smoothing lengths h (kernel support 2h; comoving in \
                                  cosmological runs)",
                },
                Column {
                    name: "Metallicity",
                    width: 1,
                    values: scalar(&|i| g.metals[i]),
                    dims: dims(0, 0, 0, 0, 0),
                    description: "Metal mass fractions",
                },
                Column {
                    name: "Temperature",
                    width: 1,
                    values: match opts.gas_temperature {
                        Some(temp) => scalar(&|i| temp[i]),
                        None => scalar(&|i| t.temperature_from_u(g.u[i])),
                    },
                    dims: dims(0, 0, 0, 1, 0),
                    description: if opts.gas_temperature.is_some() {
                        "Temperatures (K) from u and the equilibrium ionisation of the \
                         cooling"
                    } else {
                        "Temperatures T = u (gamma - 1) mu / gas_const"
                    },
                },
                Column {
                    name: "Pressure",
                    width: 1,
                    values: scalar(&|i| g.pressure[i]),
                    dims: dims(1, -1, -2, 0, a_com(-3)),
                    description: "Pressures of the last force calculation",
                },
            ]);
            if let Some(ions) = opts.ion_fractions {
                for (name, v, description) in [
                    (
                        "HI",
                        ions[0],
                        "Neutral hydrogen fractions n_HI / n_H (equilibrium)",
                    ),
                    (
                        "HeI",
                        ions[1],
                        "Neutral helium fractions n_HeI / n_He (equilibrium)",
                    ),
                    (
                        "HeII",
                        ions[2],
                        "Singly ionised helium fractions n_HeII / n_He",
                    ),
                ] {
                    cols.push(Column {
                        name,
                        width: 1,
                        values: scalar(&|i| v[i]),
                        dims: dims(0, 0, 0, 0, 0),
                        description,
                    });
                }
            }
        }
        if kind == Kind::Star
            && let Some(s) = opts.stars
        {
            cols.extend([
                Column {
                    name: "Metallicity",
                    width: 1,
                    values: scalar(&|i| s.metals[i]),
                    dims: dims(0, 0, 0, 0, 0),
                    description: "Metal mass fractions",
                },
                Column {
                    name: "StellarFormationTime",
                    width: 1,
                    values: scalar(&|i| s.tform[i]),
                    dims: dims(0, 0, 1, 0, 0),
                    description: "Formation times (code time, as the Tipsy input had them)",
                },
            ]);
        }
        for c in cols {
            let shape: Vec<usize> = if c.width == 1 {
                vec![idx.len()]
            } else {
                vec![idx.len(), c.width]
            };
            write_dataset(
                path,
                &group,
                &gname,
                c.name,
                &c.values,
                &shape,
                opts,
                header,
                c.dims,
                c.description,
            )?;
        }
    }
    Ok(())
}

#[allow(clippy::too_many_arguments)]
fn write_dataset<T: H5Type>(
    path: &Path,
    group: &Group,
    gname: &str,
    name: &str,
    values: &[T],
    shape: &[usize],
    opts: &Hdf5WriteOptions<'_>,
    header: &SnapshotHeader,
    d: Dims,
    description: &str,
) -> Result<(), IoError> {
    let object = format!("{gname}/{name}");
    let err = |e| h5err(path, &object, e);
    let array = ndarray::ArrayView::from_shape(ndarray::IxDyn(shape), values)
        .map_err(|e| IoError::cannot_write(path, format!("{object}: {e}")))?;
    let builder = group.new_dataset_builder();
    let ds = if opts.compression > 0 {
        let mut chunk = shape.to_vec();
        chunk[0] = chunk[0].clamp(1, CHUNK_ROWS);
        builder
            .chunk(chunk)
            .shuffle()
            .deflate(opts.compression)
            .with_data(&array)
            .create(name)
    } else {
        builder.with_data(&array).create(name)
    }
    .map_err(err)?;
    let put = |n: &str, x: f64| put_scalar(path, &ds, &object, n, x);
    put("U_M exponent", f64::from(d.m))?;
    put("U_L exponent", f64::from(d.l))?;
    put("U_t exponent", f64::from(d.t))?;
    put("U_I exponent", 0.0)?;
    put("U_T exponent", f64::from(d.temp))?;
    put("h-scale exponent", 0.0)?;
    put("a-scale exponent", f64::from(d.a))?;
    if let Some(u) = &opts.units {
        let factor = u.cgs(d.m, d.l, d.t);
        let a = if header.comoving { header.time } else { 1.0 };
        put(
            "Conversion factor to CGS (not including cosmological corrections)",
            factor,
        )?;
        put(
            "Conversion factor to physical CGS (including cosmological corrections)",
            factor * a.powi(d.a),
        )?;
        // EAGLE's names for the same description (pynbody's GADGET-HDF5
        // reader takes each array's units from them): the factor without
        // a, the exponents of a and h, and the units in EAGLE's symbols.
        put("CGSConversionFactor", factor)?;
        put("aexp-scale-exponent", f64::from(d.a))?;
        put("h-scale-exponent", 0.0)?;
        put_str(path, &ds, &object, "VarDescription", &eagle_description(d))?;
    }
    put_str(
        path,
        &ds,
        &object,
        "Expression for physical CGS units",
        &cgs_expression(d),
    )?;
    put_str(path, &ds, &object, "Description", description)
}

/// SWIFT's text form of a unit: `a^1 U_L^1 U_t^-1 [ cm s^-1 ]`.
fn cgs_expression(d: Dims) -> String {
    let mut sym = Vec::new();
    let mut cgs = Vec::new();
    if d.a != 0 {
        sym.push(format!("a^{}", d.a));
    }
    for (e, u, c) in [
        (d.m, "U_M", "g"),
        (d.l, "U_L", "cm"),
        (d.t, "U_t", "s"),
        (d.temp, "U_T", "K"),
    ] {
        if e != 0 {
            sym.push(format!("{u}^{e}"));
            cgs.push(format!("{c}^{e}"));
        }
    }
    if sym.is_empty() {
        "[ - ] ".to_string()
    } else {
        format!("{} [ {} ] ", sym.join(" "), cgs.join(" "))
    }
}

/// EAGLE's text form of a unit, as pynbody parses it: `U_M`, `U_L`,
/// `U_T` (time, in EAGLE's symbols) with exponents, then the cgs units in
/// brackets, e.g. `U_M^1 U_L^-3 [g cm^-3]`; `[K]` for temperature;
/// dimensionless: `[ - ]`. (pynbody reads an exponent up to the last
/// character but one, so the bracket must follow it.)
fn eagle_description(d: Dims) -> String {
    let mut sym = Vec::new();
    let mut cgs = Vec::new();
    for (e, u, c) in [(d.m, "U_M", "g"), (d.l, "U_L", "cm"), (d.t, "U_T", "s")] {
        if e != 0 {
            sym.push(format!("{u}^{e}"));
            cgs.push(format!("{c}^{e}"));
        }
    }
    if d.temp != 0 {
        return "[K]".to_string();
    }
    if sym.is_empty() {
        "[ - ]".to_string()
    } else {
        format!("{} [{}]", sym.join(" "), cgs.join(" "))
    }
}

/// The `/Header` attribute `Code` of benzine's snapshots.
const CODE: &str = "benzine";

fn put_fixed_ascii(
    path: &Path,
    loc: &::hdf5::Location,
    object: &str,
    name: &str,
    s: &str,
) -> Result<(), IoError> {
    let v = FixedAscii::<16>::from_ascii(s.as_bytes())
        .map_err(|e| IoError::cannot_write(path, format!("{object} attribute {name}: {e}")))?;
    put_scalar(path, loc, object, name, v)
}

fn put_scalar<T: H5Type>(
    path: &Path,
    loc: &::hdf5::Location,
    object: &str,
    name: &str,
    x: T,
) -> Result<(), IoError> {
    loc.new_attr::<T>()
        .create(name)
        .and_then(|a| a.write_scalar(&x))
        .map_err(|e| h5err(path, &format!("{object} attribute {name}"), e))
}

fn put_attr<T: H5Type>(
    path: &Path,
    loc: &::hdf5::Location,
    object: &str,
    name: &str,
    x: &[T],
) -> Result<(), IoError> {
    loc.new_attr_builder()
        .with_data(x)
        .create(name)
        .map(|_| ())
        .map_err(|e| h5err(path, &format!("{object} attribute {name}"), e))
}

fn put_str(
    path: &Path,
    loc: &::hdf5::Location,
    object: &str,
    name: &str,
    s: &str,
) -> Result<(), IoError> {
    let v: VarLenUnicode = s.parse().map_err(|e: ::hdf5::types::StringError| {
        IoError::cannot_write(path, format!("{object} attribute {name}: {e}"))
    })?;
    put_scalar(path, loc, object, name, v)
}

// ------------------------------------------------------------------ reading

/// An open file with its name, for error messages.
struct Reader<'a> {
    path: &'a Path,
    file: File,
}

impl<'a> Reader<'a> {
    fn open(path: &'a Path) -> Result<Reader<'a>, IoError> {
        quiet();
        if !path.exists() {
            return Err(IoError::io(
                path,
                std::io::Error::from(std::io::ErrorKind::NotFound),
            ));
        }
        check_global_heaps(path)?;
        let file = File::open(path).map_err(|e| h5err(path, "(file)", e))?;
        Ok(Reader { path, file })
    }

    fn group(&self, name: &str) -> Result<Group, IoError> {
        if !self.file.link_exists(name.trim_start_matches('/')) {
            return Err(IoError::layout(self.path, name, "missing group"));
        }
        self.file.group(name).map_err(|e| h5err(self.path, name, e))
    }

    fn has(&self, name: &str) -> bool {
        self.file.link_exists(name.trim_start_matches('/'))
    }

    fn attr_vec<T: H5Type>(&self, g: &Group, gname: &str, name: &str) -> Result<Vec<T>, IoError> {
        let object = format!("{gname} attribute {name}");
        let a = g
            .attr(name)
            .map_err(|_| IoError::layout(self.path, &object, "missing attribute"))?;
        a.read_raw::<T>().map_err(|e| h5err(self.path, &object, e))
    }

    fn attr_f64(&self, g: &Group, gname: &str, name: &str) -> Result<f64, IoError> {
        let v: Vec<f64> = self.attr_vec(g, gname, name)?;
        // GADGET writes scalars; SWIFT writes BoxSize as a 3-vector of one
        // cube's side.
        match v.first() {
            Some(&x) if x.is_finite() => Ok(x),
            Some(&x) => Err(IoError::layout(
                self.path,
                &format!("{gname} attribute {name}"),
                format!("not finite: {x}"),
            )),
            None => Err(IoError::layout(
                self.path,
                &format!("{gname} attribute {name}"),
                "empty",
            )),
        }
    }

    fn attr_opt_f64(&self, g: &Group, gname: &str, name: &str) -> Result<Option<f64>, IoError> {
        if g.attr(name).is_err() {
            Ok(None)
        } else {
            self.attr_f64(g, gname, name).map(Some)
        }
    }

    fn counts(&self, g: &Group, name: &str) -> Result<[u64; 6], IoError> {
        let v: Vec<i64> = self.attr_vec(g, "/Header", name)?;
        let object = format!("/Header attribute {name}");
        if v.len() != 6 {
            return Err(IoError::layout(
                self.path,
                &object,
                format!("{} entries, GADGET's layout has 6", v.len()),
            ));
        }
        let mut out = [0u64; 6];
        for (o, &x) in out.iter_mut().zip(&v) {
            *o = u64::try_from(x)
                .map_err(|_| IoError::layout(self.path, &object, format!("negative count {x}")))?;
        }
        Ok(out)
    }

    /// `NumPart_Total` with `NumPart_Total_HighWord` (0 when absent) as
    /// the high 32 bits.
    fn total_counts(&self, g: &Group) -> Result<[u64; 6], IoError> {
        let low = self.counts(g, "NumPart_Total")?;
        let high = if g.attr("NumPart_Total_HighWord").is_ok() {
            self.counts(g, "NumPart_Total_HighWord")?
        } else {
            [0; 6]
        };
        let mut total = [0u64; 6];
        for t in 0..6 {
            // GADGET's words are 32-bit: a larger word is a damaged file.
            if low[t] > u64::from(u32::MAX) || high[t] > u64::from(u32::MAX) {
                return Err(IoError::layout(
                    self.path,
                    "/Header attribute NumPart_Total",
                    format!("type {t}: a word above 2^32 ({} and {})", low[t], high[t]),
                ));
            }
            total[t] = low[t] | (high[t] << 32);
        }
        Ok(total)
    }

    /// `NumFilesPerSnapshot`, 1 when absent; 1 to [`MAX_FILES`].
    fn file_count(&self, g: &Group) -> Result<u64, IoError> {
        let n = self
            .attr_opt_f64(g, "/Header", "NumFilesPerSnapshot")?
            .unwrap_or(1.0);
        if !(n >= 1.0 && n.fract() == 0.0 && n <= MAX_FILES as f64) {
            return Err(IoError::layout(
                self.path,
                "/Header attribute NumFilesPerSnapshot",
                format!("{n} is not a file count (1 to {MAX_FILES})"),
            ));
        }
        Ok(n as u64)
    }

    /// Dataset `name` of group `gname`: `n` rows of `width` values.
    fn dataset<T: H5Type>(
        &self,
        gname: &str,
        name: &str,
        n: usize,
        width: usize,
    ) -> Result<Vec<T>, IoError> {
        let object = format!("{gname}/{name}");
        if !self.has(&object) {
            return Err(IoError::layout(self.path, &object, "missing dataset"));
        }
        let ds: Dataset = self
            .file
            .dataset(&object)
            .map_err(|e| h5err(self.path, &object, e))?;
        // Every dataset read here holds numbers of at most 8 bytes; a
        // larger element (a corrupted datatype) would make the library
        // allocate and clear a conversion buffer of that size per value.
        let elem = ds.dtype().map_err(|e| h5err(self.path, &object, e))?.size();
        if elem > 8 {
            return Err(IoError::layout(
                self.path,
                &object,
                format!("elements of {elem} bytes: not a number of 8 bytes or fewer"),
            ));
        }
        let shape = ds.shape();
        let want: Vec<usize> = if width == 1 { vec![n] } else { vec![n, width] };
        if shape != want {
            return Err(IoError::layout(
                self.path,
                &object,
                format!("shape {shape:?}, the header's counts need {want:?}"),
            ));
        }
        let v = ds
            .read_raw::<T>()
            .map_err(|e| h5err(self.path, &object, e))?;
        if v.len() != n * width {
            return Err(IoError::layout(
                self.path,
                &object,
                format!("{} values read, {} expected", v.len(), n * width),
            ));
        }
        Ok(v)
    }

    /// A float dataset whose every value must be finite (and, if
    /// `non_negative`, not negative).
    fn floats(
        &self,
        gname: &str,
        name: &str,
        n: usize,
        width: usize,
        check: Check,
    ) -> Result<Vec<f64>, IoError> {
        let v: Vec<f64> = self.dataset(gname, name, n, width)?;
        for (j, &x) in v.iter().enumerate() {
            let problem = if !x.is_finite() {
                Some("not finite")
            } else if check == Check::NonNegative && x < 0.0 {
                Some("must not be negative")
            } else if check == Check::Positive && x <= 0.0 {
                Some("must be positive")
            } else {
                None
            };
            if let Some(problem) = problem {
                return Err(IoError::layout(
                    self.path,
                    &format!("{gname}/{name}"),
                    format!("row {}: {problem}, got {x}", j / width),
                ));
            }
        }
        Ok(v)
    }
}

/// Refuse a file with a global heap collection (where HDF5 keeps the
/// variable-length strings of attributes, as `/Parameters`) whose object
/// list does not advance or runs past its end: libhdf5 1.10.8 walks such a
/// list without end, inside the library (the hangs of the fuzz harness,
/// docs/fuzz.md). The walk is the library's (an object of index 0 is the
/// free space and counts its header; the others take a 16-byte header and
/// their size rounded up to 8); every `GCOL` signature of version 1 whose
/// collection fits in the file is checked, so a stray match in particle
/// data is checked too, harmlessly unless it also looks like a broken
/// collection (a random 64-bit size within the file's length).
fn check_global_heaps(path: &Path) -> Result<(), IoError> {
    use std::io::{Read, Seek, SeekFrom};
    const SIG: &[u8; 4] = b"GCOL";
    const OBJ_HEADER: u64 = 16;
    let io = |e| IoError::io(path, e);
    let mut f = std::fs::File::open(path).map_err(io)?;
    let len = f.metadata().map_err(io)?.len();
    let mut hits = Vec::new();
    // 1 MiB reads, or the file's length when shorter (no allocation larger
    // than the input's, which the fuzz harness holds every reader to).
    let mut buf = vec![0u8; (len.min(1 << 20) as usize).max(64)];
    let (mut carry, mut base) = (0usize, 0u64);
    loop {
        let n = f.read(&mut buf[carry..]).map_err(io)?;
        if n == 0 {
            break;
        }
        let filled = carry + n;
        hits.extend(
            buf[..filled]
                .windows(4)
                .enumerate()
                .filter(|(_, w)| w == SIG)
                .map(|(i, _)| base + i as u64),
        );
        // The last 3 bytes may begin a signature that ends in the next read.
        let keep = filled.min(3);
        buf.copy_within(filled - keep..filled, 0);
        base += (filled - keep) as u64;
        carry = keep;
    }
    for at in hits {
        let mut head = [0u8; 16];
        f.seek(SeekFrom::Start(at)).map_err(io)?;
        if f.read_exact(&mut head).is_err() || head[4] != 1 {
            continue;
        }
        let size = u64::from_le_bytes(head[8..16].try_into().expect("8 bytes"));
        if size < OBJ_HEADER || size > len - at {
            continue;
        }
        let mut c = vec![0u8; size as usize];
        f.seek(SeekFrom::Start(at)).map_err(io)?;
        f.read_exact(&mut c).map_err(io)?;
        let mut p = OBJ_HEADER;
        while p + OBJ_HEADER <= size {
            let q = p as usize;
            let idx = u16::from_le_bytes([c[q], c[q + 1]]);
            let obj = u64::from_le_bytes(c[q + 8..q + 16].try_into().expect("8 bytes"));
            let need = if idx > 0 {
                obj.checked_next_multiple_of(8)
                    .and_then(|a| a.checked_add(OBJ_HEADER))
            } else {
                Some(obj)
            };
            match need {
                Some(need) if need > 0 && need <= size - p => p += need,
                _ => {
                    return Err(IoError::layout(
                        path,
                        &format!("global heap at byte offset {at}"),
                        format!(
                            "object {idx} at byte offset {} claims {obj} bytes, which the \
                             {size}-byte heap cannot hold (a corrupted file; the HDF5 library \
                             would not return from it)",
                            at + p
                        ),
                    ));
                }
            }
        }
    }
    Ok(())
}

#[derive(Clone, Copy, PartialEq, Eq)]
enum Check {
    Finite,
    NonNegative,
    Positive,
}

fn rows3(v: &[f64]) -> impl Iterator<Item = [f64; 3]> + '_ {
    v.chunks_exact(3).map(|c| [c[0], c[1], c[2]])
}

/// Read a benzine HDF5 snapshot (written by [`write_hdf5_snapshot`]) into
/// a store, in file order (gas, dark, stars), with the file's ids, the
/// values bit for bit as written.
///
/// The store is built as [`read_tipsy`](crate::tipsy::read_tipsy) builds
/// it from the same values: the predicted u and v equal u and v, the
/// acceleration, pressure and rungs start at zero (they are recomputed by
/// the first force calculation, as for a Tipsy input; `Acceleration` and
/// `Pressure` are in the file for analysis only). A file that is not
/// benzine's (no `/Header` attribute `Code = "benzine"`) is an error: see
/// [`read_hdf5_input`] for GADGET initial conditions.
pub(super) fn read_hdf5_snapshot(path: impl AsRef<Path>) -> Result<Hdf5Snapshot, IoError> {
    let path = resolve_hdf5_path(path);
    let given = read_one(&path)?;
    if given.n_files == 1 {
        if given.total != given.this {
            return Err(IoError::layout(
                &path,
                "/Header attribute NumPart_Total",
                format!(
                    "{:?} particles by type in the set, but NumFilesPerSnapshot is 1 and the \
                     file holds {:?}",
                    given.total, given.this
                ),
            ));
        }
        return Ok(given.snap);
    }
    let files = file_set(&path, given.n_files)?;
    let mut given = Some(given);
    let mut parts: Vec<OneFile> = Vec::with_capacity(files.len());
    for (k, f) in files.iter().enumerate() {
        let part = if *f == path {
            given.take().expect("a set names each file once")
        } else if !f.exists() {
            return Err(IoError::layout(
                f,
                "(file)",
                format!(
                    "missing: file {k} of the {} of the set {} belongs to \
                     (its NumFilesPerSnapshot)",
                    files.len(),
                    path.display()
                ),
            ));
        } else {
            read_one(f)?
        };
        if let Some(first) = parts.first() {
            let differs = if part.n_files != first.n_files {
                Some(format!("NumFilesPerSnapshot {}", part.n_files))
            } else if part.total != first.total {
                Some(format!("NumPart_Total {:?}", part.total))
            } else if part.snap.header != first.snap.header {
                Some(format!("header {:?}", part.snap.header))
            } else if part.snap.units != first.snap.units {
                Some(format!("units {:?}", part.snap.units))
            } else {
                None
            };
            if let Some(what) = differs {
                return Err(IoError::layout(
                    f,
                    "/Header",
                    format!(
                        "{what} differs from the first file's of the set, {} (a file of \
                         another snapshot?)",
                        files[0].display()
                    ),
                ));
            }
        }
        parts.push(part);
    }
    let mut seen = [0u64; 6];
    for part in &parts {
        for t in 0..6 {
            seen[t] += part.this[t];
        }
    }
    if seen != parts[0].total {
        return Err(IoError::layout(
            &files[0],
            "/Header attribute NumPart_Total",
            format!(
                "{:?} particles by type in the set, but its {} files hold {seen:?}",
                parts[0].total,
                files.len()
            ),
        ));
    }
    merge_set(&files[0], parts)
}

/// One file of a snapshot (set), as read.
struct OneFile {
    snap: Hdf5Snapshot,
    /// `NumPart_ThisFile`.
    this: [u64; 6],
    /// `NumPart_Total` with `NumPart_Total_HighWord`.
    total: [u64; 6],
    /// `NumFilesPerSnapshot` (1 when absent).
    n_files: u64,
}

/// The files of a set in one store as the one-file snapshot of the same
/// particles holds them: gas, dark, stars, each in id order (the writer's
/// order, `Simulation::write_snapshot` sorting by id).
fn merge_set(first: &Path, parts: Vec<OneFile>) -> Result<Hdf5Snapshot, IoError> {
    let n: usize = parts.iter().map(|f| f.snap.particles.len()).sum();
    let any_stars = parts.iter().any(|f| f.snap.stars.is_some());
    let mut p = Particles::with_capacity(n);
    let mut stars = StarFields {
        metals: Vec::new(),
        tform: Vec::new(),
    };
    for kind in FILE_ORDER {
        // (id, file, index in the file), in file order, sorted stably.
        let mut at: Vec<(u64, usize, usize)> = Vec::new();
        for (f, part) in parts.iter().enumerate() {
            let q = &part.snap.particles;
            at.extend(
                (0..q.len())
                    .filter(|&i| q.kind[i] == kind)
                    .map(|i| (q.id[i], f, i)),
            );
        }
        at.sort_by_key(|&(id, _, _)| id);
        for (_, f, i) in at {
            let q = &parts[f].snap;
            // The fields `read_one` sets, set the same way (a record would
            // carry the others too, as a store built by `push` does not).
            let (r, j) = (&q.particles, p.len());
            p.push(kind, r.id[i], r.pos[i], r.vel[i], r.mass[i], r.eps[i]);
            p.pot[j] = r.pot[i];
            if let (Kind::Gas, Some(g), Some(src)) = (kind, p.gas.as_mut(), r.gas.as_ref()) {
                g.u[j] = src.u[i];
                g.u_pred[j] = src.u_pred[i];
                g.vel_pred[j] = src.vel_pred[i];
                g.rho[j] = src.rho[i];
                g.h[j] = src.h[i];
                g.metals[j] = src.metals[i];
            }
            if any_stars {
                let (z, t) = q
                    .stars
                    .as_ref()
                    .map_or((0.0, 0.0), |s| (s.metals[i], s.tform[i]));
                stars.metals.push(z);
                stars.tform.push(t);
            }
        }
    }
    p.validate().map_err(|source| IoError::InvalidParticles {
        path: first.to_path_buf(),
        source,
    })?;
    let mut parts = parts;
    let head = parts.swap_remove(0).snap;
    Ok(Hdf5Snapshot {
        header: head.header,
        particles: p,
        stars: any_stars.then_some(stars),
        units: head.units,
        parameters: head.parameters,
    })
}

/// Read one file of a benzine snapshot (set) as it is.
fn read_one(path: &Path) -> Result<OneFile, IoError> {
    let r = Reader::open(path)?;
    let hdr = r.group("/Header")?;
    if !is_benzine(&hdr) {
        return Err(IoError::layout(
            path,
            "/Header attribute Code",
            "not a benzine snapshot (read GADGET initial conditions with read_gadget_ic)",
        ));
    }
    let counts = r.counts(&hdr, "NumPart_ThisFile")?;
    let total = r.total_counts(&hdr)?;
    let n_files = r.file_count(&hdr)?;
    for t in [2, 3, 5] {
        if counts[t] != 0 {
            return Err(IoError::layout(
                path,
                "/Header attribute NumPart_ThisFile",
                format!(
                    "{} particles of type {t}, which benzine never writes",
                    counts[t]
                ),
            ));
        }
    }
    let header = SnapshotHeader {
        time: r.attr_f64(&hdr, "/Header", "Time")?,
        comoving: r.attr_f64(&hdr, "/Header", "Comoving")? != 0.0,
        box_size: r.attr_f64(&hdr, "/Header", "BoxSize")?,
        omega0: r.attr_f64(&hdr, "/Header", "Omega0")?,
        omega_lambda: r.attr_f64(&hdr, "/Header", "OmegaLambda")?,
        hubble_param: r.attr_f64(&hdr, "/Header", "HubbleParam")?,
    };
    let units = if r.has("/Units") {
        let g = r.group("/Units")?;
        Some(Units {
            mass_g: r.attr_f64(&g, "/Units", "Unit mass in cgs (U_M)")?,
            length_cm: r.attr_f64(&g, "/Units", "Unit length in cgs (U_L)")?,
            time_s: r.attr_f64(&g, "/Units", "Unit time in cgs (U_t)")?,
        })
    } else {
        None
    };
    let parameters = if r.has("/Parameters") {
        let g = r.group("/Parameters")?;
        let names = g.attr_names().map_err(|e| h5err(path, "/Parameters", e))?;
        let mut out = Vec::with_capacity(names.len());
        for name in names {
            let object = format!("/Parameters attribute {name}");
            let v: VarLenUnicode = g
                .attr(&name)
                .and_then(|a| a.read_scalar())
                .map_err(|e| h5err(path, &object, e))?;
            out.push((name, v.as_str().to_string()));
        }
        out
    } else {
        Vec::new()
    };

    let n = counts
        .iter()
        .try_fold(0u64, |a, &c| a.checked_add(c))
        .and_then(|n| usize::try_from(n).ok())
        .ok_or_else(|| IoError::layout(path, "/Header", format!("{counts:?} particles")))?;
    // No allocation from the header's counts before the datasets confirm
    // them (a corrupted count must not ask for terabytes): the store grows
    // as each kind's datasets, checked against the counts, are read.
    let mut p = Particles::new();
    let mut stars: Option<StarFields> = None;
    for kind in FILE_ORDER {
        let c = counts[part_type(kind)] as usize;
        if c == 0 {
            continue;
        }
        let g = format!("/PartType{}", part_type(kind));
        let ids: Vec<u64> = r.dataset(&g, "ParticleIDs", c, 1)?;
        let pos = r.floats(&g, "Coordinates", c, 3, Check::Finite)?;
        let vel = r.floats(&g, "Velocities", c, 3, Check::Finite)?;
        let mass = r.floats(&g, "Masses", c, 1, Check::Positive)?;
        let pot = r.floats(&g, "Potential", c, 1, Check::Finite)?;
        let eps = r.floats(&g, "Softenings", c, 1, Check::NonNegative)?;
        let base = p.len();
        for (k, (x, v)) in rows3(&pos).zip(rows3(&vel)).enumerate() {
            p.push(kind, ids[k], x, v, mass[k], eps[k]);
            p.pot[base + k] = pot[k];
        }
        match kind {
            Kind::Gas => {
                let u = r.floats(&g, "InternalEnergy", c, 1, Check::NonNegative)?;
                let rho = r.floats(&g, "Density", c, 1, Check::NonNegative)?;
                let h = r.floats(&g, "SmoothingLength", c, 1, Check::NonNegative)?;
                let z = r.floats(&g, "Metallicity", c, 1, Check::NonNegative)?;
                if let Some(gas) = p.gas.as_mut() {
                    for k in 0..c {
                        let i = base + k;
                        gas.u[i] = u[k];
                        gas.u_pred[i] = u[k];
                        gas.vel_pred[i] = p.vel[i];
                        gas.rho[i] = rho[k];
                        gas.h[i] = h[k];
                        gas.metals[i] = z[k];
                    }
                }
            }
            Kind::Star => {
                let has_z = r.has(&format!("{g}/Metallicity"));
                let has_t = r.has(&format!("{g}/StellarFormationTime"));
                let z = if has_z {
                    r.floats(&g, "Metallicity", c, 1, Check::NonNegative)?
                } else {
                    vec![0.0; c]
                };
                let t = if has_t {
                    r.floats(&g, "StellarFormationTime", c, 1, Check::Finite)?
                } else {
                    vec![0.0; c]
                };
                let s = stars.get_or_insert_with(|| StarFields {
                    metals: vec![0.0; n],
                    tform: vec![0.0; n],
                });
                s.metals[base..base + c].copy_from_slice(&z);
                s.tform[base..base + c].copy_from_slice(&t);
            }
            Kind::Dark => {}
        }
    }
    p.validate().map_err(|source| IoError::InvalidParticles {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(OneFile {
        snap: Hdf5Snapshot {
            header,
            particles: p,
            stars,
            units,
            parameters,
        },
        this: counts,
        total,
        n_files,
    })
}

/// Whether `/Header` says `Code = "benzine"`: a fixed-length string (as
/// benzine writes it now) or a variable-length one (as it did before).
fn is_benzine(hdr: &Group) -> bool {
    let Ok(a) = hdr.attr("Code") else {
        return false;
    };
    a.read_scalar::<FixedAscii<16>>()
        .map(|s| s.as_str() == CODE)
        .or_else(|_| a.read_scalar::<VarLenUnicode>().map(|s| s.as_str() == CODE))
        .unwrap_or(false)
}

/// The files of a set: `path` alone, or for `NAME.K.EXT` with `n` files,
/// `NAME.0.EXT ... NAME.{n-1}.EXT`.
fn file_set(path: &Path, n: u64) -> Result<Vec<PathBuf>, IoError> {
    if n <= 1 {
        return Ok(vec![path.to_path_buf()]);
    }
    let name = path.file_name().and_then(|s| s.to_str()).unwrap_or("");
    let parts: Vec<&str> = name.split('.').collect();
    // NAME.K.EXT or NAME.K
    let k_at = parts
        .iter()
        .rposition(|s| !s.is_empty() && s.bytes().all(|b| b.is_ascii_digit()));
    let Some(k_at) = k_at.filter(|&k| k > 0 && k + 2 >= parts.len()) else {
        return Err(IoError::layout(
            path,
            "/Header attribute NumFilesPerSnapshot",
            format!("{n} files, but the name does not end in .K.hdf5 or .K to find the others"),
        ));
    };
    Ok((0..n)
        .map(|k| {
            let mut p = parts.clone();
            let ks = k.to_string();
            p[k_at] = &ks;
            path.with_file_name(p.join("."))
        })
        .collect())
}

/// Read GADGET-format HDF5 initial conditions (one file, or the set its
/// `NumFilesPerSnapshot` names) and convert them to code units (see the
/// module docs for the conventions and formulas).
pub(super) fn read_gadget_ic(
    path: impl AsRef<Path>,
    opts: &GadgetIcOptions,
) -> Result<GadgetIc, IoError> {
    let path = &resolve_hdf5_path(path);
    let positive = |x: f64| x.is_finite() && x > 0.0;
    if !(opts.units.is_valid() && positive(opts.msol_unit) && positive(opts.kpc_unit)) {
        return Err(IoError::BadOption {
            name: "units",
            value: opts.msol_unit,
            reason: "the unit system must be positive and finite",
        });
    }
    if let Some(e) = opts.softening
        && !(e.is_finite() && e >= 0.0)
    {
        return Err(IoError::BadOption {
            name: "softening",
            value: e,
            reason: "must be finite and not negative",
        });
    }
    let first = Reader::open(path)?;
    let hdr = first.group("/Header")?;
    let n_files = first.file_count(&hdr)?;
    let a = first.attr_f64(&hdr, "/Header", "Time")?;
    let h = first.attr_f64(&hdr, "/Header", "HubbleParam")?;
    if a.is_nan() || a <= 0.0 {
        return Err(IoError::layout(
            path,
            "/Header attribute Time",
            format!("the expansion factor must be positive, got {a}"),
        ));
    }
    if h.is_nan() || h <= 0.0 {
        return Err(IoError::layout(
            path,
            "/Header attribute HubbleParam",
            format!("h must be positive to undo GADGET's /h units, got {h}"),
        ));
    }
    let box_size = first
        .attr_opt_f64(&hdr, "/Header", "BoxSize")?
        .unwrap_or(0.0);
    let total = first.total_counts(&hdr)?;
    drop(first);

    let v_unit = opts.units.velocity_cm_s();
    let x_fac = 1.0 / h / opts.kpc_unit;
    let m_fac = 1e10 / h / opts.msol_unit;
    // Peculiar velocity sqrt(a) V; the comoving dx/dt is that over a.
    let v_fac = KM_S * a.sqrt() / (a * v_unit);
    let u_fac = KM_S * KM_S / (v_unit * v_unit);
    let files = file_set(path, n_files)?;
    let mut log = vec![
        format!(
            "GADGET initial conditions {} ({} file{}): a = {a}, h = {h}, box {} kpc/h",
            path.display(),
            files.len(),
            if files.len() == 1 { "" } else { "s" },
            box_size
        ),
        format!(
            "positions: comoving kpc/h x {x_fac:e} (1 / h / {} kpc) -> code length",
            opts.kpc_unit
        ),
        format!(
            "masses: 1e10 Msun/h x {m_fac:e} (1e10 / h / {} Msun) -> code mass",
            opts.msol_unit
        ),
        format!(
            "velocities: GADGET's km/s (peculiar = sqrt(a) V) x {v_fac:e} (1e5 sqrt(a) / (a \
             {v_unit:e} cm/s)) -> comoving dx/dt, code velocity"
        ),
        format!("gas internal energy: (km/s)^2 x {u_fac:e} -> code velocity^2"),
    ];
    let eps = opts.softening.unwrap_or(0.0);
    if opts.softening.is_none() {
        log.push("softening: none in the file, 0 given (set gravity.softening)".to_string());
    }

    // Per type, the converted fields of every file, in file order.
    let mut per_type: [Vec<Particles>; 6] = Default::default();
    let mut seen = [0u64; 6];
    for f in &files {
        let r = Reader::open(f)?;
        let hdr = r.group("/Header")?;
        let this = r.counts(&hdr, "NumPart_ThisFile")?;
        let mass_table: Vec<f64> = r.attr_vec(&hdr, "/Header", "MassTable")?;
        if mass_table.len() != 6 {
            return Err(IoError::layout(
                f,
                "/Header attribute MassTable",
                format!("{} entries, GADGET's layout has 6", mass_table.len()),
            ));
        }
        for t in 0..6 {
            seen[t] = seen[t].saturating_add(this[t]);
            let c = usize::try_from(this[t])
                .map_err(|_| IoError::layout(f, "/Header", "count too large"))?;
            if c == 0 {
                continue;
            }
            if seen[t] > total[t] {
                return Err(IoError::layout(
                    f,
                    "/Header attribute NumPart_ThisFile",
                    format!(
                        "type {t}: the files hold more than NumPart_Total's {}",
                        total[t]
                    ),
                ));
            }
            let g = format!("/PartType{t}");
            let kind = match t {
                0 => Kind::Gas,
                4 => Kind::Star,
                _ => Kind::Dark,
            };
            let ids: Vec<u64> = r.dataset(&g, "ParticleIDs", c, 1)?;
            let pos = r.floats(&g, "Coordinates", c, 3, Check::Finite)?;
            let vel = r.floats(&g, "Velocities", c, 3, Check::Finite)?;
            let mass = if mass_table[t] > 0.0 {
                vec![mass_table[t]; c]
            } else {
                r.floats(&g, "Masses", c, 1, Check::Positive)?
            };
            let mut p = Particles::with_capacity(c);
            for (k, (x, v)) in rows3(&pos).zip(rows3(&vel)).enumerate() {
                p.push(
                    kind,
                    ids[k],
                    x.map(|q| q * x_fac),
                    v.map(|q| q * v_fac),
                    mass[k] * m_fac,
                    eps,
                );
            }
            if kind == Kind::Gas {
                let u = if r.has(&format!("{g}/InternalEnergy")) {
                    r.floats(&g, "InternalEnergy", c, 1, Check::NonNegative)?
                } else {
                    vec![0.0; c]
                };
                let hs = if r.has(&format!("{g}/SmoothingLength")) {
                    r.floats(&g, "SmoothingLength", c, 1, Check::NonNegative)?
                } else {
                    vec![0.0; c]
                };
                if let Some(gas) = p.gas.as_mut() {
                    for k in 0..c {
                        gas.u[k] = u[k] * u_fac;
                        gas.u_pred[k] = gas.u[k];
                        gas.vel_pred[k] = p.vel[k];
                        gas.h[k] = hs[k] * x_fac;
                    }
                }
            }
            per_type[t].push(p);
        }
    }
    for t in 0..6 {
        if seen[t] != total[t] {
            return Err(IoError::layout(
                path,
                "/Header attribute NumPart_Total",
                format!(
                    "type {t}: {} particles in total, the {} file(s) hold {}",
                    total[t],
                    files.len(),
                    seen[t]
                ),
            ));
        }
    }
    let mut particles = Particles::with_capacity(total.iter().sum::<u64>() as usize);
    for t in [0, 1, 2, 3, 5, 4] {
        for p in &per_type[t] {
            for r in p.to_records() {
                particles.push_record(&r);
            }
        }
    }
    particles
        .validate()
        .map_err(|source| IoError::InvalidParticles {
            path: path.to_path_buf(),
            source,
        })?;
    Ok(GadgetIc {
        a,
        hubble_param: h,
        box_size: box_size * x_fac,
        particles,
        log,
    })
}

/// Read an HDF5 input: a benzine snapshot (its `/Header` says `Code =
/// "benzine"`) as it is, anything else as GADGET initial conditions with
/// `opts` (`None`: an error, the conversion needs the unit system).
pub(super) fn read_hdf5_input(
    path: impl AsRef<Path>,
    opts: Option<&GadgetIcOptions>,
) -> Result<Hdf5Input, IoError> {
    let path = &resolve_hdf5_path(path);
    let benzine = {
        let r = Reader::open(path)?;
        let hdr = r.group("/Header")?;
        is_benzine(&hdr)
    };
    if benzine {
        return read_hdf5_snapshot(path).map(Hdf5Input::Snapshot);
    }
    match opts {
        Some(o) => read_gadget_ic(path, o).map(Hdf5Input::Gadget),
        None => Err(IoError::layout(
            path,
            "/Header",
            "GADGET initial conditions need the code's unit system to be converted \
             (set dMsolUnit and dKpcUnit, run.mass_unit_msun and run.length_unit_kpc)",
        )),
    }
}
