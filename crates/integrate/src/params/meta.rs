//! The parameter metadata table: one [`ParamMeta`] per field (TOML key,
//! unit, valid range, GASOLINE name, description, and how the field is read,
//! written and checked), the closest-key suggestions of error messages, and
//! [`Params::explain`], which prints the table.

use std::path::{Path, PathBuf};

use super::{Params, SnapshotFiles, SnapshotFormat};
use benzine_sph::cooling::UvBackground;
use benzine_sph::{DensityForm, DiffusionForm, ForceForm, GasModel, Kernel, Viscosity};
use benzine_tree::gravity::Precision;
use benzine_tree::gravity::Walk;

/// The TOML tables, in the order they are printed.
pub const TABLES: [&str; 5] = ["run", "gravity", "cosmology", "gas", "analysis"];

/// A range of real values; every value must also be finite.
#[derive(Clone, Copy, Debug)]
pub(super) struct Range {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
}

impl Range {
    pub(super) const fn above(lo: f64) -> Range {
        Range {
            lo,
            lo_open: true,
            hi: f64::INFINITY,
            hi_open: true,
        }
    }
    const fn at_least(lo: f64) -> Range {
        Range {
            lo,
            lo_open: false,
            hi: f64::INFINITY,
            hi_open: true,
        }
    }
    fn contains(&self, x: f64) -> bool {
        x.is_finite()
            && if self.lo_open {
                x > self.lo
            } else {
                x >= self.lo
            }
            && if self.hi_open {
                x < self.hi
            } else {
                x <= self.hi
            }
    }
    pub(super) fn text(&self) -> String {
        if self.hi.is_infinite() {
            let op = if self.lo_open { ">" } else { ">=" };
            format!("a finite number {op} {}", self.lo)
        } else {
            format!(
                "a number in {}{}, {}{}",
                if self.lo_open { "(" } else { "[" },
                self.lo,
                self.hi,
                if self.hi_open { ")" } else { "]" }
            )
        }
    }
}

/// How a field is typed, read, written and checked. Non-capturing closures
/// coerce to these function pointers, so the table can be a `static`.
#[derive(Clone, Copy)]
pub(super) enum Kind {
    Bool {
        get: fn(&Params) -> bool,
        set: fn(&mut Params, bool),
    },
    Uint {
        get: fn(&Params) -> u64,
        set: fn(&mut Params, u64),
        min: u64,
        max: u64,
    },
    Float {
        get: fn(&Params) -> f64,
        set: fn(&mut Params, f64),
        range: Range,
    },
    OptFloat {
        get: fn(&Params) -> Option<f64>,
        set: fn(&mut Params, Option<f64>),
        range: Range,
        none: &'static str,
    },
    Path {
        get: fn(&Params) -> &Path,
        set: fn(&mut Params, PathBuf),
    },
    OptPath {
        get: fn(&Params) -> Option<&Path>,
        set: fn(&mut Params, Option<PathBuf>),
        none: &'static str,
    },
    OptVec3 {
        get: fn(&Params) -> Option<[f64; 3]>,
        set: fn(&mut Params, Option<[f64; 3]>),
        range: Range,
        none: &'static str,
    },
    /// One of a few names (an enum).
    Choice {
        get: fn(&Params) -> &'static str,
        set: fn(&mut Params, &str),
        choices: &'static [&'static str],
    },
}

/// One parameter: where it lives, its unit, range, GASOLINE name and what
/// it means. The default is not stored here: it is read from
/// [`Params::default()`].
pub struct ParamMeta {
    /// The TOML table (`run`, `gravity`, `cosmology`, `gas`).
    pub table: &'static str,
    /// The key inside the table (the struct field's name).
    pub name: &'static str,
    /// Unit and frame of the value.
    pub unit: &'static str,
    /// The GASOLINE/ChaNGa `.param` key that sets it, if any.
    pub gasoline: Option<&'static str>,
    /// How the GASOLINE key maps when it is not one to one.
    pub gasoline_note: Option<&'static str>,
    /// GASOLINE's default when it differs from benzine's (used for `.param`
    /// files that leave the key out), as GASOLINE writes it.
    pub gasoline_default: Option<&'static str>,
    /// One line saying what the parameter is.
    pub description: &'static str,
    pub(super) kind: Kind,
}

impl ParamMeta {
    /// `table.name`, as error messages write it.
    pub fn toml_key(&self) -> String {
        format!("{}.{}", self.table, self.name)
    }

    /// The valid values, in words (e.g. `a number in (0, 1.5]`).
    pub fn range(&self) -> String {
        match self.kind {
            Kind::Bool { .. } => "true or false".to_string(),
            Kind::Uint { min, max, .. } => uint_range_text(min, max),
            Kind::Float { range, .. } | Kind::OptFloat { range, .. } => range.text(),
            Kind::Path { .. } | Kind::OptPath { .. } => "a non-empty path".to_string(),
            Kind::OptVec3 { range, .. } => format!("3 numbers, each {}", range.text()),
            Kind::Choice { choices, .. } => format!("one of \"{}\"", choices.join("\", \"")),
        }
    }

    /// The default, as TOML writes it, or what leaving the key out means.
    pub fn default_text(&self) -> String {
        let d = Params::default();
        match self.value_toml(&d) {
            Some(v) => v,
            None => format!("none ({})", self.none_meaning()),
        }
    }

    /// What `None` means for an optional parameter (empty for the others).
    pub(super) fn none_meaning(&self) -> &'static str {
        match self.kind {
            Kind::OptFloat { none, .. } | Kind::OptPath { none, .. } => none,
            Kind::OptVec3 { none, .. } => none,
            _ => "",
        }
    }

    /// The value in `p` as a TOML value, `None` when the optional value is
    /// unset (the key is then left out).
    pub(super) fn value_toml(&self, p: &Params) -> Option<String> {
        match self.kind {
            Kind::Bool { get, .. } => Some(get(p).to_string()),
            Kind::Uint { get, .. } => Some(get(p).to_string()),
            Kind::Float { get, .. } => Some(toml_float(get(p))),
            Kind::OptFloat { get, .. } => get(p).map(toml_float),
            Kind::Path { get, .. } => Some(toml_path(get(p))),
            Kind::OptPath { get, .. } => get(p).map(toml_path),
            Kind::OptVec3 { get, .. } => get(p).map(|v| {
                format!(
                    "[{}, {}, {}]",
                    toml_float(v[0]),
                    toml_float(v[1]),
                    toml_float(v[2])
                )
            }),
            Kind::Choice { get, .. } => Some(toml::Value::String(get(p).to_string()).to_string()),
        }
    }

    /// Checks the value in `p`; on failure returns the value as text and
    /// the range.
    pub(super) fn check(&self, p: &Params) -> Result<(), (String, String)> {
        let bad = |v: String| Err((v, self.range()));
        match self.kind {
            Kind::Bool { .. } => Ok(()),
            Kind::Uint { get, min, max, .. } => {
                let v = get(p);
                if v < min || v > max {
                    bad(v.to_string())
                } else {
                    Ok(())
                }
            }
            Kind::Float { get, range, .. } => {
                let v = get(p);
                if range.contains(v) {
                    Ok(())
                } else {
                    bad(v.to_string())
                }
            }
            Kind::OptFloat { get, range, .. } => match get(p) {
                Some(v) if !range.contains(v) => bad(v.to_string()),
                _ => Ok(()),
            },
            Kind::Path { get, .. } => {
                if get(p).as_os_str().is_empty() {
                    bad("\"\"".to_string())
                } else {
                    Ok(())
                }
            }
            Kind::OptPath { get, .. } => match get(p) {
                Some(v) if v.as_os_str().is_empty() => bad("\"\"".to_string()),
                _ => Ok(()),
            },
            Kind::OptVec3 { get, range, .. } => match get(p) {
                Some(v) if !v.iter().all(|&x| range.contains(x)) => {
                    bad(format!("[{}, {}, {}]", v[0], v[1], v[2]))
                }
                _ => Ok(()),
            },
            Kind::Choice { get, choices, .. } => {
                let v = get(p);
                if choices.contains(&v) {
                    Ok(())
                } else {
                    bad(format!("\"{v}\""))
                }
            }
        }
    }

    /// Sets the field from a value; type and range are checked.
    pub(super) fn apply(&self, p: &mut Params, raw: &Raw) -> Result<(), Problem> {
        let out_of_range = || Problem::OutOfRange(self.range());
        match self.kind {
            Kind::Bool { set, .. } => match raw {
                Raw::Bool(b) => set(p, *b),
                _ => return Err(Problem::WrongType("true or false")),
            },
            Kind::Uint { set, min, max, .. } => match raw {
                Raw::Int(i) => {
                    let v = u64::try_from(*i).map_err(|_| out_of_range())?;
                    if v < min || v > max {
                        return Err(out_of_range());
                    }
                    set(p, v)
                }
                _ => return Err(Problem::WrongType("an integer")),
            },
            Kind::Float { set, range, .. } => {
                let x = raw.number().ok_or(Problem::WrongType("a number"))?;
                if !range.contains(x) {
                    return Err(out_of_range());
                }
                set(p, x)
            }
            Kind::OptFloat { set, range, .. } => {
                let x = raw.number().ok_or(Problem::WrongType("a number"))?;
                if !range.contains(x) {
                    return Err(out_of_range());
                }
                set(p, Some(x))
            }
            Kind::Path { set, .. } => match raw {
                Raw::Str(s) if s.is_empty() => return Err(out_of_range()),
                Raw::Str(s) => set(p, PathBuf::from(s)),
                _ => return Err(Problem::WrongType("a path (a quoted string)")),
            },
            Kind::OptPath { set, .. } => match raw {
                Raw::Str(s) if s.is_empty() => return Err(out_of_range()),
                Raw::Str(s) => set(p, Some(PathBuf::from(s))),
                _ => return Err(Problem::WrongType("a path (a quoted string)")),
            },
            Kind::OptVec3 { set, range, .. } => {
                let want = "an array of 3 numbers";
                let Raw::Array(items) = raw else {
                    return Err(Problem::WrongType(want));
                };
                if items.len() != 3 {
                    return Err(Problem::WrongType(want));
                }
                let mut v = [0.0; 3];
                for (k, item) in items.iter().enumerate() {
                    v[k] = item.number().ok_or(Problem::WrongType(want))?;
                    if !range.contains(v[k]) {
                        return Err(out_of_range());
                    }
                }
                set(p, Some(v))
            }
            Kind::Choice { set, choices, .. } => match raw {
                Raw::Str(s) if choices.contains(&s.as_str()) => set(p, s),
                Raw::Str(_) => return Err(out_of_range()),
                _ => return Err(Problem::WrongType("a name (a quoted string)")),
            },
        }
        Ok(())
    }
}

pub(super) fn uint_range_text(min: u64, max: u64) -> String {
    if max == u64::MAX {
        format!("an integer >= {min}")
    } else {
        format!("an integer from {min} to {max}")
    }
}

/// A float as TOML: Rust's `Debug` is the shortest text that reads back to
/// the same bits and always has a `.` or an exponent (`1.0`, `1e-5`), which
/// TOML needs to see a float.
fn toml_float(x: f64) -> String {
    format!("{x:?}")
}

/// A path as a TOML basic string (quoted and escaped by the toml crate).
/// Paths that are not UTF-8 are written lossily.
fn toml_path(p: &Path) -> String {
    toml::Value::String(p.to_string_lossy().into_owned()).to_string()
}

/// A value as read, before it is checked against a field.
#[derive(Clone, Debug)]
pub(super) enum Raw {
    Bool(bool),
    Int(i64),
    Float(f64),
    Str(String),
    Array(Vec<Raw>),
    Other,
}

impl Raw {
    fn number(&self) -> Option<f64> {
        match self {
            Raw::Int(i) => Some(*i as f64),
            Raw::Float(x) => Some(*x),
            _ => None,
        }
    }

    pub(super) fn from_toml(v: &toml::Value) -> Raw {
        match v {
            toml::Value::Boolean(b) => Raw::Bool(*b),
            toml::Value::Integer(i) => Raw::Int(*i),
            toml::Value::Float(x) => Raw::Float(*x),
            toml::Value::String(s) => Raw::Str(s.clone()),
            toml::Value::Array(a) => Raw::Array(a.iter().map(Raw::from_toml).collect()),
            toml::Value::Datetime(_) | toml::Value::Table(_) => Raw::Other,
        }
    }
}

/// Why a value does not fit a field (the caller adds where and which).
#[derive(Debug)]
pub(super) enum Problem {
    WrongType(&'static str),
    OutOfRange(String),
}

pub(super) const NO_SOFT: &str = "each particle's softening from the input file";

pub(super) static META: &[ParamMeta] = &[
    // ---- [run]
    ParamMeta {
        table: "run",
        name: "input",
        unit: "path (Tipsy binary, benzine HDF5 or GADGET HDF5 ICs)",
        gasoline: Some("achInFile"),
        gasoline_note: None,
        gasoline_default: None,
        description: "initial conditions",
        kind: Kind::OptPath {
            get: |p| p.run.input.as_deref(),
            set: |p, v| p.run.input = v,
            none: "must be given to run",
        },
    },
    ParamMeta {
        table: "run",
        name: "output",
        unit: "path (base name)",
        gasoline: Some("achOutName"),
        gasoline_note: None,
        gasoline_default: None,
        description: "output base name; snapshots are <output>.%06d",
        kind: Kind::Path {
            get: |p| p.run.output.as_path(),
            set: |p, v| p.run.output = v,
        },
    },
    ParamMeta {
        table: "run",
        name: "n_steps",
        unit: "base steps",
        gasoline: Some("nSteps"),
        gasoline_note: None,
        gasoline_default: None,
        description: "number of base steps (0: compute forces once and stop)",
        kind: Kind::Uint {
            get: |p| p.run.n_steps,
            set: |p, v| p.run.n_steps = v,
            min: 0,
            max: u64::MAX,
        },
    },
    ParamMeta {
        table: "run",
        name: "dt",
        unit: "code time",
        gasoline: Some("dDelta"),
        gasoline_note: Some("dDelta = 0 is accepted when nSteps = 0"),
        gasoline_default: None,
        description: "base (largest) time step; derived instead in comoving runs with \
                      redshift_final",
        kind: Kind::Float {
            get: |p| p.run.dt,
            set: |p, v| p.run.dt = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "run",
        name: "max_rung",
        unit: "rung (smallest step dt / 2^max_rung)",
        gasoline: Some("iMaxRung"),
        gasoline_note: Some(
            "max_rung = iMaxRung - 1: GASOLINE counts rungs; its default 1 is a single rung",
        ),
        gasoline_default: None,
        description: "deepest rung of the hierarchical time steps",
        kind: Kind::Uint {
            get: |p| u64::from(p.run.max_rung),
            set: |p, v| p.run.max_rung = v as u8,
            min: 0,
            max: 30,
        },
    },
    ParamMeta {
        table: "run",
        name: "eta",
        unit: "dimensionless",
        gasoline: Some("dEta"),
        gasoline_note: None,
        gasoline_default: None,
        description: "accuracy parameter of the time-step criteria",
        kind: Kind::Float {
            get: |p| p.run.eta,
            set: |p, v| p.run.eta = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "run",
        name: "eps_acc_step",
        unit: "on/off",
        gasoline: Some("bEpsAccStep"),
        gasoline_note: None,
        gasoline_default: None,
        description: "time step eta sqrt(eps / |a|)",
        kind: Kind::Bool {
            get: |p| p.run.eps_acc_step,
            set: |p, v| p.run.eps_acc_step = v,
        },
    },
    ParamMeta {
        table: "run",
        name: "grav_step",
        unit: "on/off",
        gasoline: Some("bGravStep"),
        gasoline_note: None,
        gasoline_default: None,
        description: "time step eta sqrt(r_ij^3 / (m_i + m_j)) from the walk (needs gravity)",
        kind: Kind::Bool {
            get: |p| p.run.grav_step,
            set: |p, v| p.run.grav_step = v,
        },
    },
    ParamMeta {
        table: "run",
        name: "density_step",
        unit: "on/off",
        gasoline: Some("bDensityStep"),
        gasoline_note: None,
        gasoline_default: None,
        description: "time step eta / sqrt(G rho); rho is the SPH density for gas, the kernel density of the gas.n_smooth nearest neighbours for other particles",
        kind: Kind::Bool {
            get: |p| p.run.density_step,
            set: |p, v| p.run.density_step = v,
        },
    },
    ParamMeta {
        table: "run",
        name: "output_interval",
        unit: "base steps",
        gasoline: Some("iOutInterval"),
        gasoline_note: None,
        gasoline_default: None,
        description: "write a snapshot every this many base steps (0: only at the end)",
        kind: Kind::Uint {
            get: |p| p.run.output_interval,
            set: |p, v| p.run.output_interval = v,
            min: 0,
            max: u64::MAX,
        },
    },
    ParamMeta {
        table: "run",
        name: "log_interval",
        unit: "base steps",
        gasoline: Some("iLogInterval"),
        gasoline_note: None,
        gasoline_default: Some("10"),
        description: "write a log line every this many base steps",
        kind: Kind::Uint {
            get: |p| p.run.log_interval,
            set: |p, v| p.run.log_interval = v,
            min: 0,
            max: u64::MAX,
        },
    },
    ParamMeta {
        table: "run",
        name: "checkpoint_interval",
        unit: "base steps",
        gasoline: Some("iCheckInterval"),
        gasoline_note: None,
        gasoline_default: Some("10"),
        description: "write a checkpoint every this many base steps (0: never)",
        kind: Kind::Uint {
            get: |p| p.run.checkpoint_interval,
            set: |p, v| p.run.checkpoint_interval = v,
            min: 0,
            max: u64::MAX,
        },
    },
    ParamMeta {
        table: "run",
        name: "snapshot_format",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "snapshot format: tipsy (<output>.%06d) or hdf5 (<output>.%06d.hdf5, \
                      GADGET/SWIFT layout; needs the hdf5 build feature); checkpoints stay native",
        kind: Kind::Choice {
            get: |p| match p.run.snapshot_format {
                SnapshotFormat::Tipsy => "tipsy",
                SnapshotFormat::Hdf5 => "hdf5",
            },
            set: |p, v| {
                p.run.snapshot_format = if v == "hdf5" {
                    SnapshotFormat::Hdf5
                } else {
                    SnapshotFormat::Tipsy
                }
            },
            choices: &["tipsy", "hdf5"],
        },
    },
    ParamMeta {
        table: "run",
        name: "snapshot_files",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "HDF5 snapshots on several ranks: single (gathered on rank 0, one file) \
                      or per_rank (each rank writes <output>.%06d.K.hdf5, GADGET's multi-file \
                      set with NumFilesPerSnapshot; readers take any file or the base name); \
                      one rank writes one file",
        kind: Kind::Choice {
            get: |p| match p.run.snapshot_files {
                SnapshotFiles::Single => "single",
                SnapshotFiles::PerRank => "per_rank",
            },
            set: |p, v| {
                p.run.snapshot_files = if v == "per_rank" {
                    SnapshotFiles::PerRank
                } else {
                    SnapshotFiles::Single
                }
            },
            choices: &["single", "per_rank"],
        },
    },
    ParamMeta {
        table: "run",
        name: "hdf5_compression",
        unit: "gzip level",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "gzip level of HDF5 snapshot datasets (0: contiguous, uncompressed)",
        kind: Kind::Uint {
            get: |p| p.run.hdf5_compression,
            set: |p, v| p.run.hdf5_compression = v,
            min: 0,
            max: 9,
        },
    },
    ParamMeta {
        table: "run",
        name: "mass_unit_msun",
        unit: "Msun",
        gasoline: Some("dMsolUnit"),
        gasoline_note: Some("used only together with dKpcUnit"),
        gasoline_default: None,
        description: "code mass unit (G = 1); for HDF5 unit attributes and GADGET ICs",
        kind: Kind::OptFloat {
            get: |p| p.run.mass_unit_msun,
            set: |p, v| p.run.mass_unit_msun = v,
            range: Range::above(0.0),
            none: "no unit system (needs length_unit_kpc too)",
        },
    },
    ParamMeta {
        table: "run",
        name: "length_unit_kpc",
        unit: "kpc (comoving in cosmological runs)",
        gasoline: Some("dKpcUnit"),
        gasoline_note: Some("used only together with dMsolUnit"),
        gasoline_default: None,
        description: "code length unit (G = 1); for HDF5 unit attributes and GADGET ICs",
        kind: Kind::OptFloat {
            get: |p| p.run.length_unit_kpc,
            set: |p, v| p.run.length_unit_kpc = v,
            range: Range::above(0.0),
            none: "no unit system (needs mass_unit_msun too)",
        },
    },
    ParamMeta {
        table: "run",
        name: "threads",
        unit: "threads per rank",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "rayon threads per rank (0: all cores)",
        kind: Kind::Uint {
            get: |p| p.run.threads as u64,
            set: |p, v| p.run.threads = v as usize,
            min: 0,
            max: 1 << 16,
        },
    },
    ParamMeta {
        table: "run",
        name: "ranks",
        unit: "ranks",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "ranks of the threads backend",
        kind: Kind::Uint {
            get: |p| p.run.ranks as u64,
            set: |p, v| p.run.ranks = v as usize,
            min: 1,
            max: 1 << 16,
        },
    },
    // ---- [gravity]
    ParamMeta {
        table: "gravity",
        name: "enabled",
        unit: "on/off",
        gasoline: Some("bDoGravity"),
        gasoline_note: None,
        gasoline_default: None,
        description: "compute gravity at all",
        kind: Kind::Bool {
            get: |p| p.gravity.enabled,
            set: |p, v| p.gravity.enabled = v,
        },
    },
    ParamMeta {
        table: "gravity",
        name: "theta",
        unit: "dimensionless",
        gasoline: Some("dTheta"),
        gasoline_note: None,
        gasoline_default: Some("0.8"),
        description: "opening angle: a cell is opened when the bucket is within b_max / theta",
        kind: Kind::Float {
            get: |p| p.gravity.theta,
            set: |p, v| p.gravity.theta = v,
            range: Range {
                lo: 0.0,
                lo_open: true,
                hi: 1.5,
                hi_open: false,
            },
        },
    },
    ParamMeta {
        table: "gravity",
        name: "theta2",
        unit: "dimensionless",
        gasoline: Some("dTheta2"),
        gasoline_note: Some("GASOLINE's default is dTheta, as benzine's"),
        gasoline_default: None,
        description: "opening angle from a_switch_theta on (comoving runs); e.g. theta = 0.5 early, \
                      where nearly uniform particles need it, and theta2 = 0.7 later",
        kind: Kind::OptFloat {
            get: |p| p.gravity.theta2,
            set: |p, v| p.gravity.theta2 = v,
            range: Range {
                lo: 0.0,
                lo_open: true,
                hi: 1.5,
                hi_open: false,
            },
            none: "theta throughout",
        },
    },
    ParamMeta {
        table: "gravity",
        name: "a_switch_theta",
        unit: "expansion factor",
        gasoline: Some("daSwitchTheta"),
        gasoline_note: None,
        gasoline_default: None,
        description: "expansion factor at which a comoving run switches from theta to theta2",
        kind: Kind::Float {
            get: |p| p.gravity.a_switch_theta,
            set: |p, v| p.gravity.a_switch_theta = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "gravity",
        name: "rel_tol",
        unit: "dimensionless",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "GADGET's relative opening criterion (ErrTolForceAcc): a cell is also opened unless \
                      its first neglected term is below rel_tol times the previous |a|; theta becomes \
                      the loosest opening (e.g. theta 0.7 with 0.01: 4x smaller errors on a uniform box); \
                      0 turns it off",
        kind: Kind::OptFloat {
            get: |p| p.gravity.rel_tol,
            set: |p, v| p.gravity.rel_tol = v,
            range: Range::at_least(0.0),
            none: "0.01 in comoving runs (nearly uniform particles need it: docs/gravity.md, \
                   \"High redshift\"), theta alone in physical runs",
        },
    },
    ParamMeta {
        table: "gravity",
        name: "order",
        unit: "multipole order",
        gasoline: Some("iOrder"),
        gasoline_note: Some(
            "same numbering: 1 monopole, 2 quadrupole, 3 octupole, 4 hexadecapole; 5 and 6 are benzine's (GASOLINE stops at 4)",
        ),
        gasoline_default: None,
        description: "multipole expansion order of the cells (4 = hexadecapole; 6 costs about 3 times the time)",
        kind: Kind::Uint {
            get: |p| u64::from(p.gravity.order),
            set: |p, v| p.gravity.order = v as u8,
            min: 1,
            max: 6,
        },
    },
    ParamMeta {
        table: "gravity",
        name: "walk",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "tree walk: particle_cell (each bucket walks the tree, multipole-to-particle) or fmm \
                      (cell-cell interactions with local expansions, accepted when r_A + r_B < theta d; \
                      open boundaries on one rank, no rel_tol; docs/gravity.md, \"Cell-cell interactions\")",
        kind: Kind::Choice {
            get: |p| match p.gravity.walk {
                Walk::ParticleCell => "particle_cell",
                Walk::CellCell => "fmm",
            },
            set: |p, v| {
                p.gravity.walk = if v == "fmm" {
                    Walk::CellCell
                } else {
                    Walk::ParticleCell
                }
            },
            choices: &["particle_cell", "fmm"],
        },
    },
    ParamMeta {
        table: "gravity",
        name: "softening",
        unit: "code length (comoving in comoving runs)",
        gasoline: Some("dSoft"),
        gasoline_note: Some("present, even as 0, it sets every particle's softening"),
        gasoline_default: None,
        description: "softening eps of every particle (cubic-spline kernel, support 2 eps)",
        kind: Kind::OptFloat {
            get: |p| p.gravity.softening,
            set: |p, v| p.gravity.softening = v,
            range: Range::at_least(0.0),
            none: NO_SOFT,
        },
    },
    ParamMeta {
        table: "gravity",
        name: "g",
        unit: "code units (length^3 / (mass time^2))",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "gravitational constant (GASOLINE fixes G = 1)",
        kind: Kind::Float {
            get: |p| p.gravity.g,
            set: |p, v| p.gravity.g = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "gravity",
        name: "n_bucket",
        unit: "particles",
        gasoline: Some("nBucket"),
        gasoline_note: None,
        gasoline_default: None,
        description: "largest number of particles in a leaf of the tree",
        kind: Kind::Uint {
            get: |p| p.gravity.n_bucket as u64,
            set: |p, v| p.gravity.n_bucket = v as usize,
            min: 1,
            max: 256,
        },
    },
    ParamMeta {
        table: "gravity",
        name: "n_group",
        unit: "particles",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "particle-cell walk: one traversal serves every bucket of a cell of at most this many particles with at least half of them active (at or below n_bucket: one walk per bucket; docs/gravity.md, Walk groups)",
        kind: Kind::Uint {
            get: |p| p.gravity.n_group as u64,
            set: |p, v| p.gravity.n_group = v as usize,
            min: 1,
            max: 4096,
        },
    },
    ParamMeta {
        table: "gravity",
        name: "periodic",
        unit: "code length (comoving)",
        gasoline: Some("bPeriodic"),
        gasoline_note: Some(
            "bPeriodic = 1 with dPeriod (default 1) or equal dxPeriod, dyPeriod, dzPeriod",
        ),
        gasoline_default: None,
        description: "side of the cubic periodic box",
        kind: Kind::OptFloat {
            get: |p| p.gravity.periodic,
            set: |p, v| p.gravity.periodic = v,
            range: Range::above(0.0),
            none: "open boundaries",
        },
    },
    ParamMeta {
        table: "gravity",
        name: "n_replicas",
        unit: "image layers",
        gasoline: Some("nReplicas"),
        gasoline_note: Some("with bPeriodic, GASOLINE's default is 1"),
        gasoline_default: Some("0"),
        description: "layers of periodic images walked directly (the rest by Ewald summation)",
        kind: Kind::Uint {
            get: |p| p.gravity.n_replicas as u64,
            set: |p, v| p.gravity.n_replicas = v as usize,
            min: 0,
            max: 5,
        },
    },
    ParamMeta {
        table: "gravity",
        name: "precision",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "arithmetic of the particle-cell interactions: mixed (the multipoles at orders 1 to 4 \
                      evaluated in f32 on f64 offsets, summed in f64; pairs, orders 5-6 and Ewald stay \
                      f64; errors as double's to 4-5 digits, 0.83 times the CPU time) or double \
                      (docs/gravity.md, \"Mixed precision\")",
        kind: Kind::Choice {
            get: |p| match p.gravity.precision {
                Precision::Double => "double",
                Precision::Mixed => "mixed",
            },
            set: |p, v| {
                p.gravity.precision = if v == "mixed" {
                    Precision::Mixed
                } else {
                    Precision::Double
                }
            },
            choices: &["double", "mixed"],
        },
    },
    // ---- [cosmology]
    ParamMeta {
        table: "cosmology",
        name: "comoving",
        unit: "on/off",
        gasoline: Some("bComove"),
        gasoline_note: None,
        gasoline_default: None,
        description: "integrate in comoving coordinates (the time variable stays code time)",
        kind: Kind::Bool {
            get: |p| p.cosmology.comoving,
            set: |p, v| p.cosmology.comoving = v,
        },
    },
    ParamMeta {
        table: "cosmology",
        name: "hubble0",
        unit: "1 / code time",
        gasoline: Some("dHubble0"),
        gasoline_note: None,
        gasoline_default: None,
        description: "Hubble constant today (must be > 0 in comoving runs)",
        kind: Kind::Float {
            get: |p| p.cosmology.hubble0,
            set: |p, v| p.cosmology.hubble0 = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "cosmology",
        name: "omega_matter",
        unit: "dimensionless (today)",
        gasoline: Some("dOmega0"),
        gasoline_note: None,
        gasoline_default: None,
        description: "matter density parameter",
        kind: Kind::Float {
            get: |p| p.cosmology.omega_matter,
            set: |p, v| p.cosmology.omega_matter = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "cosmology",
        name: "omega_lambda",
        unit: "dimensionless (today)",
        gasoline: Some("dLambda"),
        gasoline_note: None,
        gasoline_default: None,
        description: "cosmological-constant density parameter",
        kind: Kind::Float {
            get: |p| p.cosmology.omega_lambda,
            set: |p, v| p.cosmology.omega_lambda = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "cosmology",
        name: "omega_radiation",
        unit: "dimensionless (today)",
        gasoline: Some("dOmegaRad"),
        gasoline_note: None,
        gasoline_default: None,
        description: "radiation density parameter",
        kind: Kind::Float {
            get: |p| p.cosmology.omega_radiation,
            set: |p, v| p.cosmology.omega_radiation = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "cosmology",
        name: "redshift_final",
        unit: "redshift",
        gasoline: Some("dRedTo"),
        gasoline_note: Some("used only with bComove = 1"),
        gasoline_default: None,
        description: "final redshift; the base step is then derived from n_steps",
        kind: Kind::OptFloat {
            get: |p| p.cosmology.redshift_final,
            set: |p, v| p.cosmology.redshift_final = v,
            range: Range::above(-1.0),
            none: "run for n_steps steps of dt",
        },
    },
    // ---- [gas]
    ParamMeta {
        table: "gas",
        name: "enabled",
        unit: "on/off",
        gasoline: Some("bDoGas"),
        gasoline_note: Some(
            "absent: off, although GASOLINE's default is on; a warning says so when gas \
             parameters are given",
        ),
        gasoline_default: None,
        description: "do SPH for the gas particles",
        kind: Kind::Bool {
            get: |p| p.gas.enabled,
            set: |p, v| p.gas.enabled = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "n_smooth",
        unit: "neighbours",
        gasoline: Some("nSmooth"),
        gasoline_note: None,
        gasoline_default: None,
        description: "neighbours per smoothing sphere",
        kind: Kind::Uint {
            get: |p| p.gas.n_smooth as u64,
            set: |p, v| p.gas.n_smooth = v as usize,
            min: 2,
            max: 1 << 16,
        },
    },
    ParamMeta {
        table: "gas",
        name: "eta_courant",
        unit: "dimensionless",
        gasoline: Some("dEtaCourant"),
        gasoline_note: None,
        gasoline_default: None,
        description: "Courant factor of the gas time step",
        kind: Kind::Float {
            get: |p| p.gas.eta_courant,
            set: |p, v| p.gas.eta_courant = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "alpha",
        unit: "dimensionless",
        gasoline: Some("dConstAlpha"),
        gasoline_note: None,
        gasoline_default: None,
        description: "artificial viscosity alpha (linear term)",
        kind: Kind::Float {
            get: |p| p.gas.alpha,
            set: |p, v| p.gas.alpha = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "beta",
        unit: "dimensionless",
        gasoline: Some("dConstBeta"),
        gasoline_note: None,
        gasoline_default: None,
        description: "artificial viscosity beta (quadratic term)",
        kind: Kind::Float {
            get: |p| p.gas.beta,
            set: |p, v| p.gas.beta = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "gamma",
        unit: "dimensionless",
        gasoline: Some("dConstGamma"),
        gasoline_note: None,
        gasoline_default: None,
        description: "adiabatic index",
        kind: Kind::Float {
            get: |p| p.gas.gamma,
            set: |p, v| p.gas.gamma = v,
            range: Range::above(1.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "gas_const",
        unit: "code specific energy per kelvin",
        gasoline: Some("dGasConst"),
        gasoline_note: Some("derived from dMsolUnit and dKpcUnit when both are given"),
        gasoline_default: None,
        description: "gas constant k_B / m_H: u = gas_const T / ((gamma - 1) mu)",
        kind: Kind::Float {
            get: |p| p.gas.gas_const,
            set: |p, v| p.gas.gas_const = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "mean_molecular_weight",
        unit: "hydrogen masses",
        gasoline: Some("dMeanMolWeight"),
        gasoline_note: None,
        gasoline_default: None,
        description: "mean molecular weight mu",
        kind: Kind::Float {
            get: |p| p.gas.mean_molecular_weight,
            set: |p, v| p.gas.mean_molecular_weight = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "kernel",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "SPH kernel, support 2h: m4 (cubic spline), wendland_c2, wendland_c4",
        kind: Kind::Choice {
            get: |p| p.gas.kernel.name(),
            set: |p, v| p.gas.kernel = Kernel::from_name(v).unwrap_or_default(),
            choices: &["m4", "wendland_c2", "wendland_c4"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "model",
        unit: "name",
        gasoline: Some("iGasModel"),
        gasoline_note: Some("0 adiabatic, 1 isothermal, 2 adiabatic with gas.cooling"),
        gasoline_default: None,
        description: "equation of state: adiabatic (u evolves) or isothermal (u fixed)",
        kind: Kind::Choice {
            get: |p| match p.gas.model {
                GasModel::Adiabatic => "adiabatic",
                GasModel::Isothermal => "isothermal",
            },
            set: |p, v| {
                p.gas.model = if v == "isothermal" {
                    GasModel::Isothermal
                } else {
                    GasModel::Adiabatic
                }
            },
            choices: &["adiabatic", "isothermal"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "density_form",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "density sum: symmetric (GASOLINE's, both kernels, half each) or gather \
                      (ChaNGa's: the particle's own kernel, Dehnen & Aly's self-term \
                      correction for the Wendland kernels)",
        kind: Kind::Choice {
            get: |p| p.gas.density_form.name(),
            set: |p, v| p.gas.density_form = DensityForm::from_name(v).unwrap_or_default(),
            choices: &["symmetric", "gather"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "force_form",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "pressure terms: classic (P_i/rho_i^2 + P_j/rho_j^2), geometric \
                      ((P_i + P_j)/(rho_i rho_j), Gasoline2's) or rtforce (geometric with \
                      ChaNGa's RTFORCE gradient corrector)",
        kind: Kind::Choice {
            get: |p| p.gas.force_form.name(),
            set: |p, v| p.gas.force_form = ForceForm::from_name(v).unwrap_or_default(),
            choices: &["classic", "geometric", "rtforce"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "viscosity",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "artificial viscosity: monaghan (GASOLINE 2004) or signal_velocity \
                      (GASOLINE's VSIGVISC build)",
        kind: Kind::Choice {
            get: |p| p.gas.viscosity.name(),
            set: |p, v| p.gas.viscosity = Viscosity::from_name(v).unwrap_or_default(),
            choices: &["monaghan", "signal_velocity"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "viscosity_limiter",
        unit: "on/off",
        gasoline: Some("bViscosityLimiter"),
        gasoline_note: None,
        gasoline_default: None,
        description: "scale the artificial viscosity by the Balsara (1995) switch",
        kind: Kind::Bool {
            get: |p| p.gas.viscosity_limiter,
            set: |p, v| p.gas.viscosity_limiter = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "h_min_over_soft",
        unit: "softening lengths",
        gasoline: Some("dhMinOverSoft"),
        gasoline_note: None,
        gasoline_default: None,
        description: "floor on the smoothing length h in units of the softening (0: none)",
        kind: Kind::Float {
            get: |p| p.gas.h_min_over_soft,
            set: |p, v| p.gas.h_min_over_soft = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "step_limiter",
        unit: "dimensionless",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "no gas step longer than this (>= 1) times its neighbours' shortest \
                      (Saitoh & Makino 2009); 0: no limiter",
        kind: Kind::Float {
            get: |p| p.gas.step_limiter,
            set: |p, v| p.gas.step_limiter = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "fast_gas",
        unit: "fraction of the gas",
        gasoline: Some("dFracFastGas"),
        gasoline_note: Some("bFastGas = 0 sets 0"),
        gasoline_default: None,
        description: "below this active fraction, h and densities only for the active gas \
                      and its neighbours (0: always for all)",
        kind: Kind::Float {
            get: |p| p.gas.fast_gas,
            set: |p, v| p.gas.fast_gas = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "analytic_hubble_cooling",
        unit: "on/off",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "comoving runs: adiabatic cooling by the Hubble flow from its exact \
                      divergence, -3 H P / rho, not GASOLINE's kernel sum",
        kind: Kind::Bool {
            get: |p| p.gas.analytic_hubble_cooling,
            set: |p, v| p.gas.analytic_hubble_cooling = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "thermal_diffusion",
        unit: "dimensionless",
        gasoline: Some("dThermalDiffusionCoeff"),
        gasoline_note: None,
        gasoline_default: None,
        description: "coefficient C of the turbulent diffusion of heat (0: none; \
                      GASOLINE's runs use 0.03)",
        kind: Kind::Float {
            get: |p| p.gas.thermal_diffusion,
            set: |p, v| p.gas.thermal_diffusion = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "thermal_diffusion_form",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "thermal diffusion: shear (C |S| h^2, Shen, Wadsley & Stinson 2010) or \
                      velocity_difference (C |v_i - v_j| h, Wadsley, Veeravalli & Couchman 2008)",
        kind: Kind::Choice {
            get: |p| p.gas.thermal_diffusion_form.name(),
            set: |p, v| {
                p.gas.thermal_diffusion_form = DiffusionForm::from_name(v).unwrap_or_default()
            },
            choices: &["shear", "velocity_difference"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "metal_diffusion",
        unit: "dimensionless",
        gasoline: Some("dMetalDiffusionCoeff"),
        gasoline_note: None,
        gasoline_default: None,
        description: "coefficient C of the turbulent diffusion of metals, C |S| h^2 (0: none)",
        kind: Kind::Float {
            get: |p| p.gas.metal_diffusion,
            set: |p, v| p.gas.metal_diffusion = v,
            range: Range::at_least(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "eta_diffusion",
        unit: "dimensionless",
        gasoline: Some("dEtaDiffusion"),
        gasoline_note: None,
        gasoline_default: None,
        description: "diffusion step factor: gas steps at most eta h^2 / (K rho)",
        kind: Kind::Float {
            get: |p| p.gas.eta_diffusion,
            set: |p, v| p.gas.eta_diffusion = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "cooling",
        unit: "on/off",
        gasoline: Some("bGasCooling"),
        gasoline_note: Some("iGasModel = 2 sets it too"),
        gasoline_default: None,
        description: "radiative cooling and photoheating of primordial H/He in ionisation \
                      equilibrium (needs run.mass_unit_msun, run.length_unit_kpc)",
        kind: Kind::Bool {
            get: |p| p.gas.cooling,
            set: |p, v| p.gas.cooling = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "uv_background",
        unit: "on/off",
        gasoline: Some("bUV"),
        gasoline_note: None,
        gasoline_default: None,
        description: "with cooling: photoionisation and photoheating by the UV background",
        kind: Kind::Bool {
            get: |p| p.gas.uv_background,
            set: |p, v| p.gas.uv_background = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "uv_table",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "the UV background: hm2012 (Haardt & Madau 2012) or fg2011 \
                      (Faucher-Giguere et al. 2009, 2011 update)",
        kind: Kind::Choice {
            get: |p| p.gas.uv_table.name(),
            set: |p, v| p.gas.uv_table = UvBackground::from_name(v).unwrap_or_default(),
            choices: &["hm2012", "fg2011"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "temperature_floor",
        unit: "K",
        gasoline: Some("dCoolingTmin"),
        gasoline_note: None,
        gasoline_default: None,
        description: "with cooling: no gas cools below this temperature (>= 1 K, the rate \
                      fits' lower end)",
        kind: Kind::Float {
            get: |p| p.gas.temperature_floor,
            set: |p, v| p.gas.temperature_floor = v,
            range: Range::at_least(1.0),
        },
    },
    ParamMeta {
        table: "gas",
        name: "ion_output",
        unit: "on/off",
        gasoline: Some("bDoIonOutput"),
        gasoline_note: None,
        gasoline_default: None,
        description: "with cooling: HI, HeI and HeII fractions in snapshots",
        kind: Kind::Bool {
            get: |p| p.gas.ion_output,
            set: |p, v| p.gas.ion_output = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "metal_cooling",
        unit: "on/off",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "with cooling: Cloudy metal-line cooling and heating scaled with each \
                      particle's metallicity (hm2012 or no UV background)",
        kind: Kind::Bool {
            get: |p| p.gas.metal_cooling,
            set: |p, v| p.gas.metal_cooling = v,
        },
    },
    ParamMeta {
        table: "gas",
        name: "cooling_ionisation",
        unit: "name",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "with cooling: equilibrium (ionisation fractions from each rho and T) or \
                      non_equilibrium (H and He species carried per particle and integrated \
                      with u, as Grackle's primordial_chemistry = 1)",
        kind: Kind::Choice {
            get: |p| {
                if p.gas.non_equilibrium {
                    "non_equilibrium"
                } else {
                    "equilibrium"
                }
            },
            set: |p, v| p.gas.non_equilibrium = v == "non_equilibrium",
            choices: &["equilibrium", "non_equilibrium"],
        },
    },
    ParamMeta {
        table: "gas",
        name: "periodic_box",
        unit: "code length (comoving), x y z",
        gasoline: Some("dxPeriod"),
        gasoline_note: Some(
            "bPeriodic = 1 with unequal dxPeriod, dyPeriod, dzPeriod and bDoGravity = 0",
        ),
        gasoline_default: None,
        description: "sides of a non-cubic periodic box, for SPH only (needs gravity off)",
        kind: Kind::OptVec3 {
            get: |p| p.gas.periodic_box,
            set: |p, v| p.gas.periodic_box = v,
            range: Range::above(0.0),
            none: "the box is gravity.periodic",
        },
    },
    ParamMeta {
        table: "analysis",
        name: "enabled",
        unit: "on/off",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "at each snapshot: friends-of-friends halos <snapshot>.halos.csv, the \
                      matter power spectrum <snapshot>.pk.csv and a projection image \
                      <snapshot>.png, as `benzine analyse` writes them (needs gravity.periodic)",
        kind: Kind::Bool {
            get: |p| p.analysis.enabled,
            set: |p, v| p.analysis.enabled = v,
        },
    },
    ParamMeta {
        table: "analysis",
        name: "fof_b",
        unit: "mean dark-matter interparticle spacing",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "friends-of-friends linking length (0.2: Davis et al. 1985)",
        kind: Kind::Float {
            get: |p| p.analysis.fof_b,
            set: |p, v| p.analysis.fof_b = v,
            range: Range::above(0.0),
        },
    },
    ParamMeta {
        table: "analysis",
        name: "min_members",
        unit: "particles",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "least particles of a reported halo",
        kind: Kind::Uint {
            get: |p| p.analysis.min_members as u64,
            set: |p, v| p.analysis.min_members = v as usize,
            min: 1,
            max: u32::MAX as u64,
        },
    },
    ParamMeta {
        table: "analysis",
        name: "pk_grid",
        unit: "cells per axis",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "CIC grid of the power spectrum, window deconvolved (0: no spectrum)",
        kind: Kind::Uint {
            get: |p| p.analysis.pk_grid as u64,
            set: |p, v| p.analysis.pk_grid = v as usize,
            min: 0,
            max: 1024,
        },
    },
    ParamMeta {
        table: "analysis",
        name: "power_interlace",
        unit: "on/off",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "interlace the power spectrum's CIC grid with one shifted by half a cell \
                      (Sefusatti et al. 2016): the aliased excess of shot noise from k_N/2 to \
                      k_N falls from 11 % to 0.6 %, for a second assignment and FFT",
        kind: Kind::Bool {
            get: |p| p.analysis.power_interlace,
            set: |p, v| p.analysis.power_interlace = v,
        },
    },
    ParamMeta {
        table: "analysis",
        name: "image_pixels",
        unit: "pixels",
        gasoline: None,
        gasoline_note: None,
        gasoline_default: None,
        description: "side of each panel of the projection image along z, gas and dark \
                      matter side by side (0: no image)",
        kind: Kind::Uint {
            get: |p| p.analysis.image_pixels as u64,
            set: |p, v| p.analysis.image_pixels = v as usize,
            min: 0,
            max: 8192,
        },
    },
];

/// The parameter metadata table: every parameter, grouped by table in the
/// order of [`TABLES`].
pub fn metadata() -> &'static [ParamMeta] {
    META
}

pub(super) fn meta(table: &str, name: &str) -> Option<&'static ParamMeta> {
    META.iter().find(|m| m.table == table && m.name == name)
}

/// Levenshtein distance between two strings (by characters).
pub(super) fn edit_distance(a: &str, b: &str) -> usize {
    let b: Vec<char> = b.chars().collect();
    let mut prev: Vec<usize> = (0..=b.len()).collect();
    let mut cur = vec![0; b.len() + 1];
    for (i, ca) in a.chars().enumerate() {
        cur[0] = i + 1;
        for (j, &cb) in b.iter().enumerate() {
            let sub = prev[j] + usize::from(ca != cb);
            cur[j + 1] = sub.min(prev[j + 1] + 1).min(cur[j] + 1);
        }
        std::mem::swap(&mut prev, &mut cur);
    }
    prev[b.len()]
}

/// The closest candidate to `word`, if it is close enough to be a typo:
/// at most a third of the word's length (at least 1, at most 3) edits.
/// Ties go to the first candidate, so the answer is deterministic.
pub(super) fn closest<'a>(
    word: &str,
    candidates: impl IntoIterator<Item = &'a str>,
) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).clamp(1, 3);
    let word = word.to_lowercase();
    let len = word.chars().count();
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let c_lower = c.to_lowercase();
        // The distance is at least the difference in length: skip the
        // quadratic computation for words that cannot be close (a key of a
        // megabyte would otherwise take seconds to be refused).
        if len.abs_diff(c_lower.chars().count()) > limit {
            continue;
        }
        let d = edit_distance(&word, &c_lower);
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// The valid key a misplaced or misspelt `table.key` most likely meant.
pub(super) fn suggest_key(table: Option<&str>, key: &str) -> Option<String> {
    // A GASOLINE name written in TOML.
    if let Some(m) = META.iter().find(|m| m.gasoline == Some(key)) {
        return Some(format!("{} (`{key}` is its GASOLINE name)", m.toml_key()));
    }
    // The right name in the wrong table (or outside any table).
    if let Some(m) = META
        .iter()
        .find(|m| m.name == key && Some(m.table) != table)
    {
        return Some(m.toml_key());
    }
    let written = match table {
        Some(t) => format!("{t}.{key}"),
        None => key.to_string(),
    };
    let keys: Vec<String> = META.iter().map(|m| m.toml_key()).collect();
    closest(&written, keys.iter().map(String::as_str))
        .map(str::to_string)
        .or_else(|| {
            // A typo in the key of the right table.
            let table = table?;
            closest(
                key,
                META.iter().filter(|m| m.table == table).map(|m| m.name),
            )
            .map(|n| format!("{table}.{n}"))
        })
}

impl Params {
    /// Every parameter, grouped by table, with its default, unit, valid
    /// range, GASOLINE name and meaning: what `benzine params --explain`
    /// prints.
    pub fn explain() -> String {
        let mut out = String::from(
            "benzine parameters: TOML tables and keys, each with its default, unit and \
             valid values.\nGASOLINE/ChaNGa .param files are read too; the GASOLINE name \
             is given where a key has one.\n",
        );
        for table in TABLES {
            out.push_str(&format!("\n[{table}]\n"));
            for m in META.iter().filter(|m| m.table == table) {
                out.push_str(&format!("  {} = {}\n", m.name, m.default_text()));
                out.push_str(&format!("      {}\n", m.description));
                let mut detail = format!("      unit: {}; valid: {}", m.unit, m.range());
                if let Some(g) = m.gasoline {
                    detail.push_str(&format!("; GASOLINE: {g}"));
                    if let Some(note) = m.gasoline_note {
                        detail.push_str(&format!(" ({note})"));
                    }
                    if let Some(d) = m.gasoline_default {
                        detail.push_str(&format!("; GASOLINE's default: {d}"));
                    }
                }
                out.push_str(&detail);
                out.push('\n');
            }
        }
        out.push_str(
            "\nGASOLINE keys checked but not stored: bKDK (must be 1: kick-drift-kick \
             only), bStandard (0: a warning), bCannonical (must be 1 in comoving runs), \
             dMsolUnit with dKpcUnit (set dGasConst, G = 1).\nOther GASOLINE keys are \
             listed in one warning and ignored.\n",
        );
        out
    }
}
