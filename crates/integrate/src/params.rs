//! Run parameters: one struct per TOML table, every field with a unit, a
//! default and a check, read from a TOML file or from a GASOLINE/ChaNGa
//! `.param` file.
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
//! `iCheckInterval` 10, `nSmooth` 64, `nReplicas` 0, or 1 with `bPeriodic`),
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
//!   GASOLINE does (with G = 1); the units are otherwise not used yet, which
//!   a warning says.
//!
//! Every other key produces one warning that lists them all: those benzine
//! does not implement and those known to be harmless (verbosity, parallel
//! I/O, memory knobs).

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};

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
}

/// `[run]` parameters.
#[derive(Clone, Debug, PartialEq)]
pub struct RunParams {
    /// Initial conditions (Tipsy binary); GASOLINE `achInFile`.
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
    /// Rayon threads per rank (0: all cores).
    pub threads: usize,
    /// Ranks of the threads backend.
    pub ranks: usize,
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
    /// `TypeOfOpeningCriterion = 1`) on top of theta's; `None`: theta alone.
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
    /// Periodic box side (code length), `None` for open boundaries;
    /// GASOLINE `bPeriodic` with `dPeriod`/`dxPeriod`.
    pub periodic: Option<f64>,
    /// Replica layers of the periodic walk; GASOLINE `nReplicas`.
    pub n_replicas: usize,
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
                periodic: None,
                n_replicas: 1,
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
                n_smooth: 32,
                eta_courant: 0.4,
                alpha: 1.0,
                beta: 2.0,
                gamma: 5.0 / 3.0,
                gas_const: 1.0,
                mean_molecular_weight: 1.0,
                periodic_box: None,
            },
        }
    }
}

// ---------------------------------------------------------------------------
// Errors
// ---------------------------------------------------------------------------

/// Where in a parameter source a problem sits: the file (or the name given
/// to a string) and, when known, the 1-based line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Location {
    /// The file, or the name the caller gave to a string.
    pub origin: String,
    /// 1-based line, when the source gives one.
    pub line: Option<usize>,
}

impl Location {
    fn new(origin: &str, line: Option<usize>) -> Location {
        Location {
            origin: origin.to_string(),
            line,
        }
    }
}

impl fmt::Display for Location {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self.line {
            Some(l) => write!(f, "{}:{l}", self.origin),
            None => write!(f, "{}", self.origin),
        }
    }
}

fn did_you_mean(s: &Option<String>) -> String {
    match s {
        Some(s) => format!(": did you mean {s}?"),
        None => String::new(),
    }
}

/// Everything that can be wrong with a parameter file. Every variant names
/// the file (and the line when known); those about one value name the key,
/// the value and what would be valid.
#[derive(Debug, thiserror::Error)]
pub enum ParamError {
    /// The file could not be read.
    #[error("{}: cannot read the parameter file: {source}", .path.display())]
    Io {
        /// The file concerned.
        path: PathBuf,
        /// The underlying error.
        #[source]
        source: std::io::Error,
    },
    /// The text is not valid TOML.
    #[error("{at}: not valid TOML: {message}")]
    Syntax {
        /// Where.
        at: Location,
        /// The TOML parser's message.
        message: String,
    },
    /// A table benzine does not have.
    #[error(
        "{at}: unknown table [{table}] (the tables are [run], [gravity], \
         [cosmology], [gas]){}",
        did_you_mean(.suggestion)
    )]
    UnknownTable {
        /// Where.
        at: Location,
        /// The table as written.
        table: String,
        /// The closest valid table, if one is close.
        suggestion: Option<String>,
    },
    /// A key benzine does not have.
    #[error("{at}: unknown parameter {key}{}", did_you_mean(.suggestion))]
    UnknownKey {
        /// Where.
        at: Location,
        /// The key as written (`table.key`).
        key: String,
        /// The closest valid key, if one is close.
        suggestion: Option<String>,
    },
    /// A value of the wrong type.
    #[error("{at}: {key} = {found}: expected {expected}")]
    WrongType {
        /// Where.
        at: Location,
        /// The key (`table.key`, or the GASOLINE name with benzine's).
        key: String,
        /// What the key takes.
        expected: &'static str,
        /// The value as written.
        found: String,
    },
    /// A value outside its valid range.
    #[error("{at}: {key} = {value} is out of range: it must be {range}")]
    OutOfRange {
        /// Where.
        at: Location,
        /// The key (`table.key`, or the GASOLINE name with benzine's).
        key: String,
        /// The value as written.
        value: String,
        /// The valid range, in words.
        range: String,
    },
    /// A value that is valid alone but not with the others, or that benzine
    /// does not support.
    #[error("{at}: {key}: {message}")]
    Invalid {
        /// Where.
        at: Location,
        /// The key or keys concerned.
        key: String,
        /// What is wrong and what to do.
        message: String,
    },
    /// A line of a GASOLINE `.param` file that is not `key = value`.
    #[error("{at}: cannot read this line ({reason}): `{text}`")]
    BadLine {
        /// Where.
        at: Location,
        /// The line as written.
        text: String,
        /// What is wrong with it.
        reason: &'static str,
    },
}

impl ParamError {
    /// The location of the problem, if it has one (all but [`ParamError::Io`]).
    pub fn location(&self) -> Option<&Location> {
        match self {
            ParamError::Io { .. } => None,
            ParamError::Syntax { at, .. }
            | ParamError::UnknownTable { at, .. }
            | ParamError::UnknownKey { at, .. }
            | ParamError::WrongType { at, .. }
            | ParamError::OutOfRange { at, .. }
            | ParamError::Invalid { at, .. }
            | ParamError::BadLine { at, .. } => Some(at),
        }
    }
}

// ---------------------------------------------------------------------------
// The metadata table
// ---------------------------------------------------------------------------

/// The TOML tables, in the order they are printed.
pub const TABLES: [&str; 4] = ["run", "gravity", "cosmology", "gas"];

/// A range of real values; every value must also be finite.
#[derive(Clone, Copy, Debug)]
struct Range {
    lo: f64,
    lo_open: bool,
    hi: f64,
    hi_open: bool,
}

impl Range {
    const fn above(lo: f64) -> Range {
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
    fn text(&self) -> String {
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
enum Kind {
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
    kind: Kind,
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
    fn none_meaning(&self) -> &'static str {
        match self.kind {
            Kind::OptFloat { none, .. } | Kind::OptPath { none, .. } => none,
            Kind::OptVec3 { none, .. } => none,
            _ => "",
        }
    }

    /// The value in `p` as a TOML value, `None` when the optional value is
    /// unset (the key is then left out).
    fn value_toml(&self, p: &Params) -> Option<String> {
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
        }
    }

    /// Checks the value in `p`; on failure returns the value as text and
    /// the range.
    fn check(&self, p: &Params) -> Result<(), (String, String)> {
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
        }
    }

    /// Sets the field from a value; type and range are checked.
    fn apply(&self, p: &mut Params, raw: &Raw) -> Result<(), Problem> {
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
        }
        Ok(())
    }
}

fn uint_range_text(min: u64, max: u64) -> String {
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
enum Raw {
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

    fn from_toml(v: &toml::Value) -> Raw {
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
enum Problem {
    WrongType(&'static str),
    OutOfRange(String),
}

const NO_SOFT: &str = "each particle's softening from the input file";

static META: &[ParamMeta] = &[
    // ---- [run]
    ParamMeta {
        table: "run",
        name: "input",
        unit: "path (Tipsy binary)",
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
                      the loosest opening (e.g. theta 0.7 with 0.01: 4x smaller errors on a uniform box)",
        kind: Kind::OptFloat {
            get: |p| p.gravity.rel_tol,
            set: |p, v| p.gravity.rel_tol = v,
            range: Range::above(0.0),
            none: "theta alone",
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
        gasoline_default: Some("64"),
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
];

/// The parameter metadata table: every parameter, grouped by table in the
/// order of [`TABLES`].
pub fn metadata() -> &'static [ParamMeta] {
    META
}

fn meta(table: &str, name: &str) -> Option<&'static ParamMeta> {
    META.iter().find(|m| m.table == table && m.name == name)
}

/// Levenshtein distance between two strings (by characters).
fn edit_distance(a: &str, b: &str) -> usize {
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
fn closest<'a>(word: &str, candidates: impl IntoIterator<Item = &'a str>) -> Option<&'a str> {
    let limit = (word.chars().count() / 3).clamp(1, 3);
    let mut best: Option<(usize, &str)> = None;
    for c in candidates {
        let d = edit_distance(&word.to_lowercase(), &c.to_lowercase());
        if d <= limit && best.is_none_or(|(bd, _)| d < bd) {
            best = Some((d, c));
        }
    }
    best.map(|(_, c)| c)
}

/// The valid key a misplaced or misspelt `table.key` most likely meant.
fn suggest_key(table: Option<&str>, key: &str) -> Option<String> {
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

// ---------------------------------------------------------------------------
// Validation
// ---------------------------------------------------------------------------

/// The first rule a set of values breaks, blamed on one parameter.
enum Violation {
    Range {
        meta: &'static ParamMeta,
        value: String,
        range: String,
    },
    Rule {
        meta: &'static ParamMeta,
        message: String,
    },
}

impl Violation {
    fn meta(&self) -> &'static ParamMeta {
        match self {
            Violation::Range { meta, .. } | Violation::Rule { meta, .. } => meta,
        }
    }

    fn into_error(self, at: Location, key: String) -> ParamError {
        match self {
            Violation::Range { value, range, .. } => ParamError::OutOfRange {
                at,
                key,
                value,
                range,
            },
            Violation::Rule { message, .. } => ParamError::Invalid { at, key, message },
        }
    }
}

fn rule(table: &str, name: &str, message: String) -> Violation {
    // The table is static and every rule names an existing field, which
    // the unit tests of each rule exercise.
    let meta = meta(table, name).unwrap_or(&META[0]);
    Violation::Rule { meta, message }
}

fn first_violation(p: &Params) -> Option<Violation> {
    for m in META {
        if let Err((value, range)) = m.check(p) {
            return Some(Violation::Range {
                meta: m,
                value,
                range,
            });
        }
    }
    if let Some(b) = p.gas.periodic_box {
        if p.gravity.periodic.is_some() {
            return Some(rule(
                "gas",
                "periodic_box",
                "give either gravity.periodic (a cubic box) or gas.periodic_box, not both"
                    .to_string(),
            ));
        }
        if p.gravity.enabled {
            return Some(rule(
                "gas",
                "periodic_box",
                format!(
                    "the periodic box {} x {} x {} is for SPH only: benzine's periodic \
                     gravity supports cubic boxes only (set gravity.periodic for a cube, \
                     or gravity.enabled = false)",
                    b[0], b[1], b[2]
                ),
            ));
        }
    }
    if p.run.grav_step && !p.gravity.enabled {
        return Some(rule(
            "run",
            "grav_step",
            "needs gravity.enabled = true: the step comes from the gravity walk".to_string(),
        ));
    }
    if p.cosmology.comoving && p.cosmology.hubble0 <= 0.0 {
        return Some(rule(
            "cosmology",
            "hubble0",
            format!(
                "a comoving run needs a Hubble constant > 0 (it is {})",
                p.cosmology.hubble0
            ),
        ));
    }
    if p.cosmology.redshift_final.is_some() && !p.cosmology.comoving {
        return Some(rule(
            "cosmology",
            "redshift_final",
            "needs cosmology.comoving = true".to_string(),
        ));
    }
    None
}

// ---------------------------------------------------------------------------
// TOML
// ---------------------------------------------------------------------------

/// 1-based line of a byte offset.
fn line_at(s: &str, offset: usize) -> usize {
    let end = offset.min(s.len());
    s.as_bytes()[..end].iter().filter(|&&b| b == b'\n').count() + 1
}

fn syntax_error(s: &str, origin: &str, e: &toml::de::Error) -> ParamError {
    ParamError::Syntax {
        at: Location::new(origin, e.span().map(|r| line_at(s, r.start))),
        message: e.message().trim().to_string(),
    }
}

/// Line numbers of tables and keys, from the toml crate's spans.
struct Lines<'a> {
    src: &'a str,
    de: toml::de::DeTable<'a>,
}

impl Lines<'_> {
    fn of(&self, table: &str, key: Option<&str>) -> Option<usize> {
        let (tk, tv) = self.de.iter().find(|(k, _)| k.get_ref() == table)?;
        let Some(key) = key else {
            return Some(line_at(self.src, tk.span().start));
        };
        let toml::de::DeValue::Table(t) = tv.get_ref() else {
            return None;
        };
        let (k, _) = t.iter().find(|(k, _)| k.get_ref() == key)?;
        Some(line_at(self.src, k.span().start))
    }

    /// The value of `table.key` as written in the file, if it is there.
    fn value_text(&self, table: &str, key: &str) -> Option<&str> {
        let (_, tv) = self.de.iter().find(|(k, _)| k.get_ref() == table)?;
        let toml::de::DeValue::Table(t) = tv.get_ref() else {
            return None;
        };
        let (_, v) = t.iter().find(|(k, _)| k.get_ref() == key)?;
        self.src.get(v.span()).map(str::trim)
    }
}

enum Item<'a> {
    Table(&'a str),
    TopValue(&'a str, &'a toml::Value),
    Key(&'a str, &'a str, &'a toml::Value),
}

fn parse_toml(
    s: &str,
    origin: &str,
    base: Option<&Path>,
) -> Result<(Params, Vec<String>), ParamError> {
    let de = toml::de::DeTable::parse(s).map_err(|e| syntax_error(s, origin, &e))?;
    let lines = Lines {
        src: s,
        de: de.into_inner(),
    };
    let doc: toml::Table = s.parse().map_err(|e| syntax_error(s, origin, &e))?;

    // Every table and key with its line, in file order, so the first
    // problem reported is the first in the file.
    let mut items: Vec<(usize, Item)> = Vec::new();
    for (tname, tval) in &doc {
        let tline = lines.of(tname, None).unwrap_or(usize::MAX);
        match tval {
            toml::Value::Table(t) => {
                items.push((tline, Item::Table(tname)));
                for (k, v) in t {
                    let line = lines.of(tname, Some(k)).unwrap_or(tline);
                    items.push((line, Item::Key(tname, k, v)));
                }
            }
            v => items.push((tline, Item::TopValue(tname, v))),
        }
    }
    items.sort_by_key(|(line, _)| *line);

    let at = |line: usize| Location::new(origin, (line != usize::MAX).then_some(line));
    let mut p = Params::default();
    let (mut input_given, mut output_given) = (false, false);
    for (line, item) in items {
        match item {
            Item::Table(t) => {
                if !TABLES.contains(&t) {
                    return Err(ParamError::UnknownTable {
                        at: at(line),
                        table: t.to_string(),
                        suggestion: closest(t, TABLES).map(|s| format!("[{s}]")),
                    });
                }
            }
            Item::TopValue(name, v) => {
                if TABLES.contains(&name) {
                    return Err(ParamError::WrongType {
                        at: at(line),
                        key: name.to_string(),
                        expected: "a table",
                        found: v.to_string(),
                    });
                }
                return Err(ParamError::UnknownKey {
                    at: at(line),
                    key: name.to_string(),
                    suggestion: suggest_key(None, name),
                });
            }
            Item::Key(t, k, v) => {
                if !TABLES.contains(&t) {
                    continue; // reported with its table, which sorts first
                }
                let Some(m) = meta(t, k) else {
                    return Err(ParamError::UnknownKey {
                        at: at(line),
                        key: format!("{t}.{k}"),
                        suggestion: suggest_key(Some(t), k),
                    });
                };
                let written = || match lines.value_text(t, k) {
                    Some(w) => w.to_string(),
                    None => v.to_string(),
                };
                m.apply(&mut p, &Raw::from_toml(v)).map_err(|e| match e {
                    Problem::WrongType(expected) => ParamError::WrongType {
                        at: at(line),
                        key: m.toml_key(),
                        expected,
                        found: written(),
                    },
                    Problem::OutOfRange(range) => ParamError::OutOfRange {
                        at: at(line),
                        key: m.toml_key(),
                        value: written(),
                        range,
                    },
                })?;
                input_given |= m.name == "input" && t == "run";
                output_given |= m.name == "output" && t == "run";
            }
        }
    }
    if let Some(v) = first_violation(&p) {
        let m = v.meta();
        let line = lines.of(m.table, Some(m.name));
        return Err(v.into_error(Location::new(origin, line), m.toml_key()));
    }
    if let Some(base) = base {
        if input_given {
            p.run.input = p.run.input.map(|i| resolve(base, &i));
        }
        if output_given {
            p.run.output = resolve(base, &p.run.output);
        }
    }
    Ok((p, Vec::new()))
}

/// `path` relative to `base` unless it is absolute.
fn resolve(base: &Path, path: &Path) -> PathBuf {
    if path.is_absolute() {
        path.to_path_buf()
    } else {
        base.join(path)
    }
}

// ---------------------------------------------------------------------------
// GASOLINE .param
// ---------------------------------------------------------------------------

/// One `key = value` line.
#[derive(Debug)]
struct Entry {
    key: String,
    value: String,
    line: usize,
}

/// Keys read by dedicated code rather than through the table.
const GASOLINE_SPECIAL: &[&str] = &[
    "bPeriodic",
    "dPeriod",
    "dxPeriod",
    "dyPeriod",
    "dzPeriod",
    "iMaxRung",
    "dDelta",
    "dRedTo",
    "bKDK",
    "bStandard",
    "bCannonical",
    "dMsolUnit",
    "dKpcUnit",
];

/// GASOLINE keys that change nothing benzine computes (verbosity, parallel
/// I/O, memory and speed knobs), with the value that makes them harmless
/// when only one does.
const GASOLINE_HARMLESS: &[(&str, Option<&str>)] = &[
    ("bVWarnings", None),
    ("bVDetails", None),
    ("bVStart", None),
    ("bVStep", None),
    ("bVRungStat", None),
    ("bOverwrite", None),
    ("bParaRead", None),
    ("bParaWrite", None),
    ("nIOProcessor", None),
    ("bLogTiming", None),
    ("bLogTimingStep", None),
    ("bLogTimingSubStep", None),
    ("bLogTimingStepTot", None),
    ("bLogTimingSubStepTot", None),
    ("dExtraStore", None),
    ("dExtraNodes", None),
    ("iCacheSize", None),
    ("nThreads", None),
    ("bDiag", None),
    ("bFastGas", None),
    ("dFracFastGas", None),
    ("dFracNoDomainDecomp", None),
    ("dFracNoDomainDimChoice", None),
    ("bDoDensity", Some("0")),
    ("bBulkViscosity", Some("0")),
    ("bGeometric", Some("0")),
    ("bRestart", Some("0")),
    ("bDoSinks", Some("0")),
    ("bStarForm", Some("0")),
    ("bFeedBack", Some("0")),
    ("bGasCooling", Some("0")),
    ("bGasIsothermal", Some("0")),
];

// GASOLINE's own rounded cgs constants (master.c), kept as GASOLINE has
// them so that dGasConst derived from dMsolUnit and dKpcUnit is GASOLINE's
// to the last digit. Change them only together with a decision to stop
// reproducing GASOLINE there.
const GASOLINE_KBOLTZ: f64 = 1.38e-16;
const GASOLINE_MHYDR: f64 = 1.67e-24;
const GASOLINE_MSOLG: f64 = 1.99e33;
const GASOLINE_GCGS: f64 = 6.67e-8;
const GASOLINE_KPCCM: f64 = 3.085678e21;

/// Removes a `#` comment that is not inside double quotes.
fn strip_comment(line: &str) -> &str {
    let mut quoted = false;
    for (i, c) in line.char_indices() {
        match c {
            '"' => quoted = !quoted,
            '#' if !quoted => return &line[..i],
            _ => {}
        }
    }
    line
}

fn parse_param_lines(s: &str, origin: &str) -> Result<Vec<Entry>, ParamError> {
    let mut out = Vec::new();
    for (i, raw) in s.lines().enumerate() {
        let line = i + 1;
        let text = strip_comment(raw).trim();
        if text.is_empty() {
            continue;
        }
        let bad = |reason| ParamError::BadLine {
            at: Location::new(origin, Some(line)),
            text: raw.trim().to_string(),
            reason,
        };
        let Some((key, value)) = text.split_once('=') else {
            return Err(bad("expected `key = value`"));
        };
        let (key, value) = (key.trim(), value.trim());
        if key.is_empty() {
            return Err(bad("no key before `=`"));
        }
        if !key.chars().all(|c| c.is_ascii_alphanumeric() || c == '_') {
            return Err(bad("a key is made of letters, digits and `_`"));
        }
        if value.is_empty() {
            return Err(bad("no value after `=`"));
        }
        let value = if let Some(rest) = value.strip_prefix('"') {
            let Some(inner) = rest.strip_suffix('"') else {
                return Err(bad("a string opened with `\"` is not closed"));
            };
            if inner.contains('"') {
                return Err(bad("one quoted string per line"));
            }
            inner.to_string()
        } else {
            if value.split_whitespace().count() > 1 {
                return Err(bad("one value per line (quote a string with spaces)"));
            }
            value.to_string()
        };
        out.push(Entry {
            key: key.to_string(),
            value,
            line,
        });
    }
    Ok(out)
}

/// `dTheta (benzine gravity.theta)`: how `.param` errors name a key.
fn gasoline_key_text(g: &str, m: &ParamMeta) -> String {
    format!("{g} (benzine {})", m.toml_key())
}

/// Reads a GASOLINE value into the field of `m`.
fn apply_gasoline(
    m: &ParamMeta,
    p: &mut Params,
    e: &Entry,
    origin: &str,
) -> Result<(), ParamError> {
    let at = || Location::new(origin, Some(e.line));
    let key = || gasoline_key_text(&e.key, m);
    let wrong = |expected| ParamError::WrongType {
        at: at(),
        key: key(),
        expected,
        found: e.value.clone(),
    };
    let raw = match m.kind {
        Kind::Bool { .. } => Raw::Bool(
            e.value
                .parse::<i64>()
                .map_err(|_| wrong("an integer (0 off, 1 on)"))?
                != 0,
        ),
        Kind::Uint { .. } => Raw::Int(e.value.parse().map_err(|_| wrong("an integer"))?),
        Kind::Float { .. } | Kind::OptFloat { .. } | Kind::OptVec3 { .. } => {
            Raw::Float(e.value.parse().map_err(|_| wrong("a number"))?)
        }
        Kind::Path { .. } | Kind::OptPath { .. } => Raw::Str(e.value.clone()),
    };
    m.apply(p, &raw).map_err(|prob| match prob {
        Problem::WrongType(expected) => wrong(expected),
        Problem::OutOfRange(range) => ParamError::OutOfRange {
            at: at(),
            key: key(),
            value: e.value.clone(),
            range,
        },
    })
}

fn g_int(e: &Entry, origin: &str) -> Result<i64, ParamError> {
    e.value.parse().map_err(|_| ParamError::WrongType {
        at: Location::new(origin, Some(e.line)),
        key: e.key.clone(),
        expected: "an integer",
        found: e.value.clone(),
    })
}

fn g_positive(e: &Entry, origin: &str) -> Result<f64, ParamError> {
    let at = Location::new(origin, Some(e.line));
    let x: f64 = e.value.parse().map_err(|_| ParamError::WrongType {
        at: at.clone(),
        key: e.key.clone(),
        expected: "a number",
        found: e.value.clone(),
    })?;
    if x.is_finite() && x > 0.0 {
        Ok(x)
    } else {
        Err(ParamError::OutOfRange {
            at,
            key: e.key.clone(),
            value: e.value.clone(),
            range: Range::above(0.0).text(),
        })
    }
}

fn parse_gasoline(
    s: &str,
    origin: &str,
    base: Option<&Path>,
) -> Result<(Params, Vec<String>), ParamError> {
    let entries = parse_param_lines(s, origin)?;
    let mut warnings = Vec::new();
    // Last value wins, as when GASOLINE reads the file line by line.
    let mut by_key: BTreeMap<&str, &Entry> = BTreeMap::new();
    for e in &entries {
        if let Some(first) = by_key.insert(&e.key, e) {
            warnings.push(format!(
                "{origin}:{}: {} given again (before on line {}): the last value wins, \
                 as in GASOLINE",
                e.line, e.key, first.line
            ));
        }
    }
    let get = |k: &str| by_key.get(k).copied();
    let mut in_order: Vec<&Entry> = by_key.values().copied().collect();
    in_order.sort_by_key(|e| e.line);

    let mut p = Params::default();
    // GASOLINE's defaults where they differ from benzine's.
    for m in META {
        if let (Some(g), Some(d)) = (m.gasoline, m.gasoline_default)
            && get(g).is_none()
        {
            let e = Entry {
                key: g.to_string(),
                value: d.to_string(),
                line: 0,
            };
            apply_gasoline(m, &mut p, &e, "GASOLINE's defaults")?;
        }
    }

    let mut unimplemented = Vec::new();
    let mut no_effect = Vec::new();
    let mut harmless = Vec::new();
    for e in &in_order {
        let key = e.key.as_str();
        if GASOLINE_SPECIAL.contains(&key) {
            continue;
        }
        if let Some(m) = META.iter().find(|m| m.gasoline == Some(key)) {
            apply_gasoline(m, &mut p, e, origin)?;
        } else if GASOLINE_HARMLESS
            .iter()
            .any(|(k, v)| *k == key && v.is_none_or(|v| v == e.value))
        {
            harmless.push(key.to_string());
        } else {
            let known = META
                .iter()
                .filter_map(|m| m.gasoline)
                .chain(GASOLINE_SPECIAL.iter().copied())
                .find(|k| k.eq_ignore_ascii_case(key));
            unimplemented.push(match known {
                Some(k) => format!(
                    "{key} = {} (line {}; did you mean {k}? keys are case-sensitive)",
                    e.value, e.line
                ),
                None => format!("{key} = {} (line {})", e.value, e.line),
            });
        }
    }

    // bPeriodic with the box sides.
    let periodic = match get("bPeriodic") {
        Some(e) => g_int(e, origin)? != 0,
        None => false,
    };
    let side_keys = ["dxPeriod", "dyPeriod", "dzPeriod"];
    if periodic {
        let side = |e: &Entry| -> Result<f64, ParamError> {
            if e.value.parse::<f64>() == Ok(0.0) {
                return Err(ParamError::Invalid {
                    at: Location::new(origin, Some(e.line)),
                    key: e.key.clone(),
                    message: "0 (no period along an axis) is not supported: benzine's \
                              periodic boxes are cubic only"
                        .to_string(),
                });
            }
            g_positive(e, origin)
        };
        let d = match get("dPeriod") {
            Some(e) => side(e)?,
            None => 1.0,
        };
        let mut l = [d; 3];
        for (k, key) in side_keys.iter().enumerate() {
            if let Some(e) = get(key) {
                l[k] = side(e)?;
            }
        }
        if l[0] == l[1] && l[1] == l[2] {
            p.gravity.periodic = Some(l[0]);
        } else if p.gravity.enabled {
            let line = side_keys
                .iter()
                .chain(["dPeriod"].iter())
                .filter_map(|k| get(k))
                .map(|e| e.line)
                .min();
            return Err(ParamError::Invalid {
                at: Location::new(origin, line),
                key: "dxPeriod, dyPeriod, dzPeriod".to_string(),
                message: format!(
                    "the periodic box {} x {} x {} is not a cube: benzine's periodic \
                     gravity supports cubic boxes only (a gas-only run, bDoGravity = 0, \
                     may keep it for SPH)",
                    l[0], l[1], l[2]
                ),
            });
        } else {
            p.gas.periodic_box = Some(l);
        }
        if get("nReplicas").is_none() {
            p.gravity.n_replicas = 1; // GASOLINE's default with bPeriodic
        }
    } else {
        for key in ["dPeriod", "dxPeriod", "dyPeriod", "dzPeriod"] {
            if get(key).is_some() {
                no_effect.push(format!("{key} (bPeriodic = 0)"));
            }
        }
    }

    // GASOLINE's rungs are 0..iMaxRung, its default iMaxRung = 1.
    p.run.max_rung = 0;
    if let Some(e) = get("iMaxRung") {
        let i = g_int(e, origin)?;
        if i > 31 {
            return Err(ParamError::OutOfRange {
                at: Location::new(origin, Some(e.line)),
                key: "iMaxRung (benzine run.max_rung = iMaxRung - 1)".to_string(),
                value: e.value.clone(),
                range: uint_range_text(1, 31),
            });
        }
        if i < 1 {
            warnings.push(format!(
                "{origin}:{}: iMaxRung = {i} taken as 1 (a single rung), as GASOLINE does",
                e.line
            ));
        }
        p.run.max_rung = (i.max(1) - 1) as u8;
    }

    if let Some(e) = get("dRedTo") {
        if p.cosmology.comoving {
            let m = meta("cosmology", "redshift_final").unwrap_or(&META[0]);
            apply_gasoline(m, &mut p, e, origin)?;
        } else {
            no_effect.push("dRedTo (bComove = 0)".to_string());
        }
    }

    let derived_step = p.cosmology.comoving && p.cosmology.redshift_final.is_some();
    let dt_meta = meta("run", "dt").unwrap_or(&META[0]);
    match get("dDelta") {
        Some(e) if e.value.parse::<f64>() == Ok(0.0) => {
            if p.run.n_steps == 0 || derived_step {
                no_effect.push("dDelta = 0 (nSteps = 0: no step is taken)".to_string());
            } else {
                return Err(ParamError::Invalid {
                    at: Location::new(origin, Some(e.line)),
                    key: gasoline_key_text("dDelta", dt_meta),
                    message: format!(
                        "is 0, but nSteps = {} steps need a base time step > 0",
                        p.run.n_steps
                    ),
                });
            }
        }
        Some(e) => apply_gasoline(dt_meta, &mut p, e, origin)?,
        None => {
            if p.run.n_steps > 0 && !derived_step {
                return Err(ParamError::Invalid {
                    at: Location::new(origin, get("nSteps").map(|e| e.line)),
                    key: gasoline_key_text("dDelta", dt_meta),
                    message: format!(
                        "missing: nSteps = {} steps need a base time step dDelta > 0 \
                         (or bComove = 1 with dRedTo)",
                        p.run.n_steps
                    ),
                });
            }
        }
    }

    if let Some(e) = get("bKDK")
        && g_int(e, origin)? == 0
    {
        return Err(ParamError::Invalid {
            at: Location::new(origin, Some(e.line)),
            key: "bKDK".to_string(),
            message: "0 (drift-kick-drift) is not supported: benzine integrates with \
                      kick-drift-kick only (set bKDK = 1 or remove the line)"
                .to_string(),
        });
    }
    if let Some(e) = get("bStandard")
        && g_int(e, origin)? == 0
    {
        warnings.push(format!(
            "{origin}:{}: bStandard = 0: GASOLINE would write native-endian Tipsy; \
                 benzine reads standard and native-endian Tipsy alike and writes standard \
                 (big-endian) Tipsy",
            e.line
        ));
    }
    if let Some(e) = get("bCannonical")
        && g_int(e, origin)? == 0
    {
        if p.cosmology.comoving {
            return Err(ParamError::Invalid {
                at: Location::new(origin, Some(e.line)),
                key: "bCannonical".to_string(),
                message: "0 is not supported in comoving runs: benzine integrates the \
                          canonical momentum p = a^2 dx/dt (set bCannonical = 1)"
                    .to_string(),
            });
        }
        warnings.push(format!(
            "{origin}:{}: bCannonical = 0 reset to 1, as GASOLINE does for bComove = 0",
            e.line
        ));
    }
    match (get("dMsolUnit"), get("dKpcUnit")) {
        (Some(em), Some(ek)) => {
            let (msol, kpc) = (g_positive(em, origin)?, g_positive(ek, origin)?);
            p.gas.gas_const = kpc * GASOLINE_KPCCM * GASOLINE_KBOLTZ
                / GASOLINE_MHYDR
                / GASOLINE_GCGS
                / msol
                / GASOLINE_MSOLG;
            let overridden = match get("dGasConst") {
                Some(e) => format!(", replacing dGasConst = {} as GASOLINE does", e.value),
                None => String::new(),
            };
            warnings.push(format!(
                "{origin}:{}: dMsolUnit and dKpcUnit set the gas constant to {} code units \
                 (G = 1){overridden}; the unit system is not used otherwise yet (no output \
                 in physical units)",
                em.line.min(ek.line),
                p.gas.gas_const
            ));
        }
        (Some(e), None) | (None, Some(e)) => {
            g_positive(e, origin)?;
            warnings.push(format!(
                "{origin}:{}: {} ignored: GASOLINE uses dMsolUnit only together with \
                 dKpcUnit, and benzine does not use units yet",
                e.line, e.key
            ));
        }
        (None, None) => {}
    }

    if get("bDoGas").is_none() {
        let gas_keys: Vec<&str> = META
            .iter()
            .filter(|m| m.table == "gas" && m.name != "periodic_box")
            .filter_map(|m| m.gasoline)
            .filter(|g| get(g).is_some())
            .collect();
        if !gas_keys.is_empty() {
            warnings.push(format!(
                "{origin}: bDoGas is absent, so SPH is off (benzine's default; GASOLINE's \
                 default is on) although the file sets {}: add bDoGas = 1 to do SPH",
                gas_keys.join(", ")
            ));
        }
    }

    if let Some(v) = first_violation(&p) {
        let m = v.meta();
        let (line, key) = match m.gasoline {
            Some(g) => (get(g).map(|e| e.line), gasoline_key_text(g, m)),
            None => (None, m.toml_key()),
        };
        return Err(v.into_error(Location::new(origin, line), key));
    }
    if let Some(base) = base {
        if get("achInFile").is_some() {
            p.run.input = p.run.input.map(|i| resolve(base, &i));
        }
        if get("achOutName").is_some() {
            p.run.output = resolve(base, &p.run.output);
        }
    }

    let mut parts = Vec::new();
    if !unimplemented.is_empty() {
        parts.push(format!(
            "not implemented by benzine: {}",
            unimplemented.join(", ")
        ));
    }
    if !no_effect.is_empty() {
        parts.push(format!("without effect here: {}", no_effect.join(", ")));
    }
    if !harmless.is_empty() {
        parts.push(format!("harmless: {}", harmless.join(", ")));
    }
    if !parts.is_empty() {
        warnings.insert(
            0,
            format!(
                "{origin}: GASOLINE parameters ignored ({})",
                parts.join("; ")
            ),
        );
    }
    Ok((p, warnings))
}

// ---------------------------------------------------------------------------
// The public face
// ---------------------------------------------------------------------------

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
        parse_toml(s, origin, None)
    }

    /// Reads a GASOLINE/ChaNGa `.param` text (see the [module docs](self)
    /// for the mapping). Relative paths are left as written. The warnings
    /// list, in one message, every key benzine ignores.
    pub fn from_gasoline_str(s: &str, origin: &str) -> Result<(Params, Vec<String>), ParamError> {
        parse_gasoline(s, origin, None)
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
            parse_toml(&text, &origin, Some(base))
        } else if ext.eq_ignore_ascii_case("param") {
            parse_gasoline(&text, &origin, Some(base))
        } else {
            let why = "the name ends neither in .toml nor in .param, so it was read as TOML";
            match parse_toml(&text, &origin, Some(base)) {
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
        match first_violation(self) {
            Some(v) => {
                let key = v.meta().toml_key();
                Err(v.into_error(Location::new("parameters", None), key))
            }
            None => Ok(()),
        }
    }

    /// The parameters as TOML that [`Params::from_toml_str`] reads back to
    /// the same values (floats are written with the shortest text that
    /// reads back to the same bits). Unset optional values are written as
    /// comments. Paths that are not UTF-8 are written lossily.
    pub fn to_toml_string(&self) -> String {
        let mut out =
            String::from("# benzine parameters (`benzine params --explain` describes each)\n");
        for table in TABLES {
            out.push_str(&format!("\n[{table}]\n"));
            for m in META.iter().filter(|m| m.table == table) {
                match m.value_toml(self) {
                    Some(v) => out.push_str(&format!("{} = {v}  # {}\n", m.name, m.unit)),
                    None => {
                        out.push_str(&format!("# {}: not set ({})\n", m.name, m.none_meaning()))
                    }
                }
            }
        }
        out
    }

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

#[cfg(test)]
mod tests {
    use super::*;

    fn toml_err(s: &str) -> ParamError {
        match Params::from_toml_str(s, "t.toml") {
            Ok(_) => panic!("expected an error for {s:?}"),
            Err(e) => e,
        }
    }

    fn param_ok(s: &str) -> (Params, Vec<String>) {
        Params::from_gasoline_str(s, "t.param").unwrap_or_else(|e| panic!("{s:?}: {e}"))
    }

    fn param_err(s: &str) -> ParamError {
        match Params::from_gasoline_str(s, "t.param") {
            Ok(_) => panic!("expected an error for {s:?}"),
            Err(e) => e,
        }
    }

    fn line(e: &ParamError) -> Option<usize> {
        e.location().and_then(|l| l.line)
    }

    #[test]
    fn empty_or_comment_only_file_gives_the_defaults() {
        for s in ["", "\n\n", "# nothing here\n", "[run]\n[gas]\n"] {
            let (p, w) = Params::from_toml_str(s, "t.toml").unwrap();
            assert_eq!(p, Params::default(), "{s:?}");
            assert!(w.is_empty());
        }
        Params::default().validate().unwrap();
    }

    #[test]
    fn values_are_read_into_their_fields() {
        let s = "[run]\nn_steps = 10\ndt = 0.5\nmax_rung = 3\ninput = \"ic.std\"\n\
                 [gravity]\ntheta = 0.5\norder = 2\nperiodic = 2\nsoftening = 0.01\n\
                 [cosmology]\ncomoving = true\nhubble0 = 2.894405\nredshift_final = 0\n\
                 [gas]\nenabled = true\ngamma = 1.4\n";
        let (p, _) = Params::from_toml_str(s, "t.toml").unwrap();
        assert_eq!(p.run.n_steps, 10);
        assert_eq!(p.run.dt, 0.5);
        assert_eq!(p.run.max_rung, 3);
        assert_eq!(p.run.input.as_deref(), Some(Path::new("ic.std")));
        assert_eq!(p.gravity.theta, 0.5);
        assert_eq!(p.gravity.order, 2);
        // An integer is accepted for a real value.
        assert_eq!(p.gravity.periodic, Some(2.0));
        assert_eq!(p.gravity.softening, Some(0.01));
        assert!(p.cosmology.comoving);
        assert_eq!(p.cosmology.redshift_final, Some(0.0));
        assert!(p.gas.enabled);
        assert_eq!(p.gas.gamma, 1.4);
        // Dotted keys and inline tables are the same TOML.
        let (q, _) =
            Params::from_toml_str("gravity.theta = 0.5\nrun = { n_steps = 10 }\n", "t").unwrap();
        assert_eq!((q.gravity.theta, q.run.n_steps), (0.5, 10));
    }

    #[test]
    fn unknown_key_names_the_key_line_and_closest_valid_key() {
        let e = toml_err("[gravity]\ntheta = 0.7\nthetta = 0.5\n");
        match &e {
            ParamError::UnknownKey {
                key, suggestion, ..
            } => {
                assert_eq!(key, "gravity.thetta");
                assert_eq!(suggestion.as_deref(), Some("gravity.theta"));
            }
            other => panic!("{other}"),
        }
        assert_eq!(line(&e), Some(3));
        let msg = e.to_string();
        assert!(msg.starts_with("t.toml:3:"), "{msg}");
        assert!(msg.contains("did you mean gravity.theta?"), "{msg}");

        // Other typos, a key in the wrong table, a GASOLINE name in TOML, a
        // key outside any table.
        let cases = [
            ("[run]\nnsteps = 3\n", "run.nsteps", Some("run.n_steps")),
            ("[gas]\ngama = 1.4\n", "gas.gama", Some("gas.gamma")),
            ("[run]\ntheta = 0.5\n", "run.theta", Some("gravity.theta")),
            ("theta = 0.5\n", "theta", Some("gravity.theta")),
            ("[gravity]\nfoo_bar_baz = 1\n", "gravity.foo_bar_baz", None),
        ];
        for (s, want_key, want) in cases {
            match toml_err(s) {
                ParamError::UnknownKey {
                    key, suggestion, ..
                } => {
                    assert_eq!(key, want_key, "{s:?}");
                    assert_eq!(suggestion.as_deref(), want, "{s:?}");
                }
                other => panic!("{s:?}: {other}"),
            }
        }
        match toml_err("[gravity]\ndTheta = 0.5\n") {
            ParamError::UnknownKey { suggestion, .. } => {
                let s = suggestion.unwrap();
                assert!(s.starts_with("gravity.theta"), "{s}");
                assert!(s.contains("GASOLINE"), "{s}");
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn unknown_table_is_an_error_with_a_suggestion() {
        let e = toml_err("[run]\nn_steps = 1\n[gravitty]\ntheta = 0.5\n");
        match &e {
            ParamError::UnknownTable {
                table, suggestion, ..
            } => {
                assert_eq!(table, "gravitty");
                assert_eq!(suggestion.as_deref(), Some("[gravity]"));
            }
            other => panic!("{other}"),
        }
        assert_eq!(line(&e), Some(3));
        assert!(e.to_string().contains("did you mean [gravity]?"), "{e}");
        // An empty unknown table is reported too, and a far-off name gets
        // no suggestion.
        match toml_err("[output]\n") {
            ParamError::UnknownTable {
                table, suggestion, ..
            } => {
                assert_eq!(table, "output");
                assert_eq!(suggestion, None);
            }
            other => panic!("{other}"),
        }
    }

    #[test]
    fn wrong_types_name_key_value_and_expected_type() {
        let cases = [
            (
                "[gravity]\ntheta = \"big\"\n",
                "gravity.theta",
                "\"big\"",
                "a number",
            ),
            (
                "[gravity]\norder = 2.5\n",
                "gravity.order",
                "2.5",
                "an integer",
            ),
            (
                "[gravity]\nenabled = 1\n",
                "gravity.enabled",
                "1",
                "true or false",
            ),
            (
                "[gravity]\nperiodic = \"1\"\n",
                "gravity.periodic",
                "\"1\"",
                "a number",
            ),
            (
                "[run]\ninput = 3\n",
                "run.input",
                "3",
                "a path (a quoted string)",
            ),
            (
                "[run]\nn_steps = 1979-05-27\n",
                "run.n_steps",
                "1979-05-27",
                "an integer",
            ),
            (
                "[gas]\nperiodic_box = [1.0, 2.0]\n",
                "gas.periodic_box",
                "[1.0, 2.0]",
                "an array of 3 numbers",
            ),
            (
                "[gravity]\nsoftening = { a = 1 }\n",
                "gravity.softening",
                "{ a = 1 }",
                "a number",
            ),
            ("gravity = 3\n", "gravity", "3", "a table"),
            (
                "[[run]]\nn_steps = 1\n",
                "run",
                "[{ n_steps = 1 }]",
                "a table",
            ),
        ];
        for (s, want_key, want_found, want_expected) in cases {
            let e = toml_err(s);
            match &e {
                ParamError::WrongType {
                    key,
                    expected,
                    found,
                    ..
                } => {
                    assert_eq!(key, want_key, "{s:?}");
                    assert_eq!(*expected, want_expected, "{s:?}");
                    assert_eq!(found, want_found, "{s:?}");
                }
                other => panic!("{s:?}: {other}"),
            }
            assert!(e.to_string().contains(want_key), "{e}");
        }
    }

    #[test]
    fn out_of_range_values_name_key_value_and_range() {
        let cases = [
            ("gravity", "theta", "2.0", "a number in (0, 1.5]"),
            ("gravity", "theta", "0.0", "a number in (0, 1.5]"),
            ("gravity", "theta", "nan", "a number in (0, 1.5]"),
            ("gravity", "order", "7", "an integer from 1 to 6"),
            ("gravity", "order", "0", "an integer from 1 to 6"),
            ("run", "max_rung", "31", "an integer from 0 to 30"),
            ("run", "eta", "-1.0", "a finite number > 0"),
            ("run", "dt", "0.0", "a finite number > 0"),
            ("run", "dt", "inf", "a finite number > 0"),
            ("run", "n_steps", "-1", "an integer >= 0"),
            ("run", "ranks", "0", "an integer from 1 to 65536"),
            ("run", "output", "\"\"", "a non-empty path"),
            ("gravity", "n_bucket", "0", "an integer from 1 to 256"),
            ("gravity", "n_bucket", "257", "an integer from 1 to 256"),
            ("gravity", "n_replicas", "6", "an integer from 0 to 5"),
            ("gravity", "softening", "-0.01", "a finite number >= 0"),
            ("gravity", "periodic", "0", "a finite number > 0"),
            ("gravity", "g", "0", "a finite number > 0"),
            ("cosmology", "omega_matter", "-0.1", "a finite number >= 0"),
            ("cosmology", "omega_lambda", "-0.7", "a finite number >= 0"),
            (
                "cosmology",
                "omega_radiation",
                "-1e-5",
                "a finite number >= 0",
            ),
            ("cosmology", "hubble0", "-1", "a finite number >= 0"),
            ("gas", "gamma", "1.0", "a finite number > 1"),
            ("gas", "n_smooth", "1", "an integer from 2 to 65536"),
            ("gas", "eta_courant", "0", "a finite number > 0"),
            (
                "gas",
                "periodic_box",
                "[1.0, -2.0, 1.0]",
                "3 numbers, each a finite number > 0",
            ),
        ];
        for (table, key, value, range) in cases {
            let s = format!("# header\n[{table}]\n{key} = {value}\n");
            let e = toml_err(&s);
            match &e {
                ParamError::OutOfRange {
                    key: k,
                    value: v,
                    range: r,
                    ..
                } => {
                    assert_eq!(k, &format!("{table}.{key}"), "{s}");
                    assert_eq!(v, value, "{s}");
                    assert_eq!(r, range, "{s}");
                }
                other => panic!("{s}: {other}"),
            }
            assert_eq!(line(&e), Some(3), "{s}");
            let msg = e.to_string();
            assert!(msg.contains(value) && msg.contains(range), "{msg}");
        }
        // The ends of the closed ranges are valid.
        let s = "[run]\nmax_rung = 30\n[gravity]\ntheta = 1.5\norder = 1\nn_bucket = 256\n\
                 n_replicas = 5\nsoftening = 0\n[gas]\nn_smooth = 2\ngamma = 1.0001\n";
        Params::from_toml_str(s, "t.toml").unwrap();
    }

    #[test]
    fn rules_between_values_are_checked() {
        let cases = [
            (
                "[run]\ngrav_step = true\n[gravity]\nenabled = false\n",
                "run.grav_step",
                Some(2),
                "gravity walk",
            ),
            (
                "[cosmology]\ncomoving = true\n",
                "cosmology.hubble0",
                None,
                "Hubble constant > 0",
            ),
            (
                "[cosmology]\nhubble0 = 1\nredshift_final = 0\n",
                "cosmology.redshift_final",
                Some(3),
                "comoving = true",
            ),
            (
                "[gas]\nperiodic_box = [30, 2, 2]\n",
                "gas.periodic_box",
                Some(2),
                "cubic boxes only",
            ),
            (
                "[gravity]\nenabled = false\nperiodic = 1\n[gas]\nperiodic_box = [30, 2, 2]\n",
                "gas.periodic_box",
                Some(5),
                "not both",
            ),
        ];
        for (s, want_key, want_line, want_text) in cases {
            let e = toml_err(s);
            match &e {
                ParamError::Invalid { key, message, .. } => {
                    assert_eq!(key, want_key, "{s:?}");
                    assert!(message.contains(want_text), "{s:?}: {message}");
                }
                other => panic!("{s:?}: {other}"),
            }
            assert_eq!(line(&e), want_line, "{s:?}");
        }
        // A gas-only run may have a non-cubic box.
        let (p, _) = Params::from_toml_str(
            "[gravity]\nenabled = false\n[gas]\nperiodic_box = [30, 2, 2]\n",
            "t",
        )
        .unwrap();
        assert_eq!(p.gas.periodic_box, Some([30.0, 2.0, 2.0]));
        // validate() catches the same in parameters built in code.
        let mut p = Params::default();
        p.gravity.theta = 2.0;
        match p.validate() {
            Err(ParamError::OutOfRange { key, .. }) => assert_eq!(key, "gravity.theta"),
            other => panic!("{other:?}"),
        }
    }

    #[test]
    fn toml_syntax_errors_carry_the_line() {
        let e = toml_err("[gravity]\ntheta = 0.7\norder = \n");
        assert!(matches!(e, ParamError::Syntax { .. }), "{e}");
        assert_eq!(line(&e), Some(3));
        assert!(e.to_string().starts_with("t.toml:3: not valid TOML"), "{e}");
        let e = toml_err("[gravity]\ntheta = 0.7\ntheta = 0.8\n");
        assert!(matches!(e, ParamError::Syntax { .. }), "{e}");
        assert_eq!(line(&e), Some(3));
    }

    /// Two parameter sets that between them change every field from its
    /// default (one has a cubic periodic box, the other a non-cubic one,
    /// which needs gravity off), with awkward floats and paths.
    fn everything_changed() -> [Params; 2] {
        let mut a = Params::default();
        a.run.input = Some(PathBuf::from("/data/ic \"quoted\" \\ ünï.std"));
        a.run.output = PathBuf::from("out/run#1");
        a.run.n_steps = 123_456_789_012;
        a.run.dt = 0.1 + 0.2;
        a.run.max_rung = 30;
        a.run.eta = 1e-300;
        a.run.eps_acc_step = false;
        a.run.grav_step = true;
        a.run.density_step = true;
        a.run.output_interval = 7;
        a.run.log_interval = 0;
        a.run.checkpoint_interval = 100;
        a.run.threads = 3;
        a.run.ranks = 4;
        a.gravity.theta = 1.0 / 3.0;
        a.gravity.theta2 = Some(1.5);
        a.gravity.a_switch_theta = 0.1 + 0.2;
        a.gravity.rel_tol = Some(1e-300);
        a.gravity.order = 1;
        a.gravity.softening = Some(0.0);
        a.gravity.g = 4.300917270e-6;
        a.gravity.n_bucket = 256;
        a.gravity.periodic = Some(1e20);
        a.gravity.n_replicas = 5;
        a.cosmology.comoving = true;
        a.cosmology.hubble0 = 2.894405;
        a.cosmology.omega_matter = 0.3089;
        a.cosmology.omega_lambda = 0.6911;
        a.cosmology.omega_radiation = 8.4e-5;
        a.cosmology.redshift_final = Some(-0.5);
        a.gas.enabled = true;
        a.gas.n_smooth = 64;
        a.gas.eta_courant = 0.2;
        a.gas.alpha = 0.0;
        a.gas.beta = 0.0;
        a.gas.gamma = 1.4;
        a.gas.gas_const = 0.66667;
        a.gas.mean_molecular_weight = 0.59;
        let mut b = a.clone();
        b.run.grav_step = false;
        b.gravity.enabled = false;
        b.gravity.periodic = None;
        b.gas.periodic_box = Some([30.0, 2.0, f64::MIN_POSITIVE]);
        [a, b]
    }

    #[test]
    fn to_toml_string_round_trips() {
        let d = Params::default();
        let (back, _) = Params::from_toml_str(&d.to_toml_string(), "default").unwrap();
        assert_eq!(back, d);

        let sets = everything_changed();
        // The test covers every parameter of the table...
        for m in META {
            assert!(
                sets.iter().any(|p| m.value_toml(p) != m.value_toml(&d)),
                "{} is not changed by the round-trip test",
                m.toml_key()
            );
        }
        for p in &sets {
            p.validate().unwrap();
            let text = p.to_toml_string();
            let (back, w) = Params::from_toml_str(&text, "round trip").unwrap();
            // ...and whole-struct equality catches a field the table lacks.
            assert_eq!(&back, p, "{text}");
            assert!(w.is_empty());
            // Writing again gives the same text.
            assert_eq!(back.to_toml_string(), text);
        }
    }

    #[test]
    fn explain_lists_every_parameter_with_unit_and_default_under_its_table() {
        let text = Params::explain();
        let header = |t: &str| {
            text.find(&format!("\n[{t}]\n"))
                .unwrap_or_else(|| panic!("no [{t}] in\n{text}"))
        };
        let starts: Vec<usize> = TABLES.iter().map(|t| header(t)).collect();
        assert!(
            starts.windows(2).all(|w| w[0] < w[1]),
            "tables out of order"
        );
        assert_eq!(metadata().len(), META.len());
        for m in META {
            let entry = format!("\n  {} = {}\n", m.name, m.default_text());
            let at = text
                .find(&entry)
                .unwrap_or_else(|| panic!("{} missing: {entry:?}", m.toml_key()));
            let t = TABLES.iter().position(|&t| t == m.table).unwrap();
            assert!(at > starts[t], "{} outside its table", m.toml_key());
            if t + 1 < TABLES.len() {
                assert!(at < starts[t + 1], "{} outside its table", m.toml_key());
            }
            // The entry's own lines: it, then those indented under it.
            let mut lines = text[at + 1..].lines();
            let first = lines.next().unwrap_or("");
            let block: Vec<&str> = std::iter::once(first)
                .chain(lines.take_while(|l| l.starts_with("      ")))
                .collect();
            let block = block.join("\n");
            assert!(block.contains(&format!("unit: {}", m.unit)), "{block}");
            assert!(block.contains(&m.range()), "{block}");
            if let Some(g) = m.gasoline {
                assert!(block.contains(&format!("GASOLINE: {g}")), "{block}");
            }
        }
        // The defaults come from Params::default(), not a copy.
        assert!(text.contains("\n  theta = 0.7\n"));
        assert!(text.contains("\n  gamma = 1.6666666666666667\n"));
        assert!(text.contains(&format!("\n  softening = none ({NO_SOFT})\n")));
        assert!(text.contains("\n  output = \"benzine\"\n"));
    }

    #[test]
    fn edit_distance_is_levenshtein() {
        // Hand-counted distances.
        assert_eq!(edit_distance("", ""), 0);
        assert_eq!(edit_distance("theta", "theta"), 0);
        assert_eq!(edit_distance("thetta", "theta"), 1);
        assert_eq!(edit_distance("kitten", "sitting"), 3);
        assert_eq!(edit_distance("", "abc"), 3);
        assert_eq!(edit_distance("gravity", "gravitty"), 1);
    }

    // ---- GASOLINE .param

    #[test]
    fn gasoline_keys_map_to_fields() {
        let s = "# a comment\n\
                 dTheta = 0.55   # trailing comment\n\
                 iOrder = 2\n\
                 bPeriodic = 1\n\
                 dPeriod = 2.5\n\
                 nReplicas = 2\n\
                 dSoft = 0.01\n\
                 nSteps = 40\n\
                 dDelta = 0.125\n\
                 iMaxRung = 10\n\
                 dEta = 0.2\n\
                 bEpsAccStep = 0\n\
                 bGravStep = 1\n\
                 bDensityStep = 1\n\
                 bKDK = 1\n\
                 bComove = 1\n\
                 dHubble0 = 2.894405\n\
                 dOmega0 = 0.3\n\
                 dLambda = 0.7\n\
                 dOmegaRad = 1e-4\n\
                 achInFile = \"ics/run #3.std\"\n\
                 achOutName = out\n\
                 iOutInterval = 5\n\
                 iLogInterval = 2\n\
                 iCheckInterval = 0\n\
                 bDoGravity = 1\n\
                 bDoGas = 0\n\
                 nSmooth = 48\n\
                 dEtaCourant = 0.3\n\
                 dConstAlpha = 0.5\n\
                 dConstBeta = 1\n\
                 dConstGamma = 1.4\n\
                 dGasConst = 0.4\n\
                 dMeanMolWeight = 0.59\n\
                 nBucket = 16\n\
                 bStandard = 1\n\
                 bCannonical = 1\n";
        let (p, w) = param_ok(s);
        assert!(w.is_empty(), "{w:?}");
        assert_eq!(p.gravity.theta, 0.55);
        assert_eq!(p.gravity.order, 2);
        assert_eq!(p.gravity.periodic, Some(2.5));
        assert_eq!(p.gravity.n_replicas, 2);
        assert_eq!(p.gravity.softening, Some(0.01));
        assert_eq!(p.run.n_steps, 40);
        assert_eq!(p.run.dt, 0.125);
        assert_eq!(p.run.max_rung, 9, "iMaxRung counts rungs 0..iMaxRung");
        assert_eq!(p.run.eta, 0.2);
        assert!(!p.run.eps_acc_step && p.run.grav_step && p.run.density_step);
        assert!(p.cosmology.comoving);
        assert_eq!(p.cosmology.hubble0, 2.894405);
        assert_eq!(p.cosmology.omega_matter, 0.3);
        assert_eq!(p.cosmology.omega_lambda, 0.7);
        assert_eq!(p.cosmology.omega_radiation, 1e-4);
        assert_eq!(p.cosmology.redshift_final, None);
        assert_eq!(p.run.input.as_deref(), Some(Path::new("ics/run #3.std")));
        assert_eq!(p.run.output, Path::new("out"));
        assert_eq!(p.run.output_interval, 5);
        assert_eq!(p.run.log_interval, 2);
        assert_eq!(p.run.checkpoint_interval, 0);
        assert!(p.gravity.enabled && !p.gas.enabled);
        assert_eq!(p.gas.n_smooth, 48);
        assert_eq!(p.gas.eta_courant, 0.3);
        assert_eq!((p.gas.alpha, p.gas.beta, p.gas.gamma), (0.5, 1.0, 1.4));
        assert_eq!((p.gas.gas_const, p.gas.mean_molecular_weight), (0.4, 0.59));
        assert_eq!(p.gravity.n_bucket, 16);
    }

    #[test]
    fn gasoline_defaults_apply_where_the_file_is_silent() {
        let (p, w) = param_ok("nSteps = 0\n");
        assert!(w.is_empty(), "{w:?}");
        assert_eq!(p.gravity.theta, 0.8);
        assert_eq!(p.run.max_rung, 0);
        assert_eq!(p.run.log_interval, 10);
        assert_eq!(p.run.checkpoint_interval, 10);
        assert_eq!(p.gas.n_smooth, 64);
        assert!(!p.gas.enabled, "benzine's default, not GASOLINE's");
        assert_eq!((p.gravity.periodic, p.gravity.n_replicas), (None, 0));
        assert_eq!(p.gravity.softening, None);
        // Periodic without sides: GASOLINE's unit box and one replica layer.
        let (p, _) = param_ok("bPeriodic = 1\n");
        assert_eq!((p.gravity.periodic, p.gravity.n_replicas), (Some(1.0), 1));
        // dPeriod sets the sides a dxPeriod does not.
        let (p, _) = param_ok("bPeriodic = 1\ndPeriod = 3\ndxPeriod = 3.0\n");
        assert_eq!(p.gravity.periodic, Some(3.0));
    }

    #[test]
    fn gasoline_box_must_be_cubic_for_gravity() {
        let e = param_err("bPeriodic = 1\ndxPeriod = 30\ndyPeriod = 2\ndzPeriod = 2\n");
        match &e {
            ParamError::Invalid { message, .. } => {
                assert!(message.contains("30 x 2 x 2"), "{message}");
                assert!(message.contains("cubic boxes only"), "{message}");
            }
            other => panic!("{other}"),
        }
        assert_eq!(line(&e), Some(2));
        assert!(e.to_string().starts_with("t.param:2:"), "{e}");
        // A zero side means an open axis in GASOLINE.
        let e = param_err("bPeriodic = 1\ndPeriod = 1\ndzPeriod = 0\n");
        assert!(e.to_string().contains("cubic only"), "{e}");
        assert_eq!(line(&e), Some(3));
        // Sides are ignored, with a note, without bPeriodic.
        let (p, w) = param_ok("dxPeriod = 30\n");
        assert_eq!(p.gravity.periodic, None);
        assert!(w[0].contains("dxPeriod (bPeriodic = 0)"), "{w:?}");
    }

    #[test]
    fn gasoline_errors_name_file_line_and_key() {
        let e = param_err("nSteps = 0\ndTheta = 2\n");
        match &e {
            ParamError::OutOfRange {
                key, value, range, ..
            } => {
                assert_eq!(key, "dTheta (benzine gravity.theta)");
                assert_eq!(value, "2");
                assert_eq!(range, "a number in (0, 1.5]");
            }
            other => panic!("{other}"),
        }
        assert_eq!(line(&e), Some(2));
        assert!(e.to_string().starts_with("t.param:2: dTheta"), "{e}");

        let cases = [
            ("iOrder = 2.5\n", 1, "iOrder (benzine gravity.order)"),
            ("\n\nbDoGas = yes\n", 3, "bDoGas (benzine gas.enabled)"),
            ("dEta = fast\n", 1, "dEta (benzine run.eta)"),
            ("bPeriodic = true\n", 1, "bPeriodic"),
        ];
        for (s, want_line, want_key) in cases {
            let e = param_err(s);
            match &e {
                ParamError::WrongType { key, .. } => assert_eq!(key, want_key, "{s:?}"),
                other => panic!("{s:?}: {other}"),
            }
            assert_eq!(line(&e), Some(want_line), "{s:?}");
        }
        let e = param_err("nBucket = 0\n");
        assert!(matches!(e, ParamError::OutOfRange { .. }), "{e}");
        let e = param_err("nSmooth = -3\n");
        assert!(matches!(e, ParamError::OutOfRange { .. }), "{e}");
        let e = param_err("iMaxRung = 40\n");
        assert!(e.to_string().contains("from 1 to 31"), "{e}");
        // A rule between values is blamed on the GASOLINE key and its line.
        let e = param_err("bDoGravity = 0\nbGravStep = 1\n");
        assert_eq!(line(&e), Some(2));
        assert!(
            e.to_string().contains("bGravStep (benzine run.grav_step)"),
            "{e}"
        );
    }

    #[test]
    fn bad_param_lines_are_errors_with_their_line() {
        let cases = [
            ("dTheta 0.7\n", "expected `key = value`"),
            ("= 0.7\n", "no key"),
            ("dTheta =\n", "no value"),
            ("d Theta = 0.7\n", "letters, digits"),
            ("achInFile = \"a.std\n", "not closed"),
            ("achInFile = a b\n", "one value per line"),
        ];
        for (s, reason_part) in cases {
            let e = param_err(&format!("nSteps = 0\n{s}"));
            match &e {
                ParamError::BadLine { reason, text, .. } => {
                    assert!(reason.contains(reason_part), "{s:?}: {reason}");
                    assert_eq!(text, s.trim(), "{s:?}");
                }
                other => panic!("{s:?}: {other}"),
            }
            assert_eq!(line(&e), Some(2), "{s:?}");
        }
    }

    #[test]
    fn unsupported_gasoline_choices() {
        let e = param_err("bKDK = 0\n");
        assert!(e.to_string().contains("kick-drift-kick only"), "{e}");
        let e = param_err("bComove = 1\ndHubble0 = 1\nbCannonical = 0\n");
        assert_eq!(line(&e), Some(3));
        let (_, w) = param_ok("bCannonical = 0\n");
        assert!(
            w.iter().any(|w| w.contains("bCannonical = 0 reset to 1")),
            "{w:?}"
        );
        let (_, w) = param_ok("bStandard = 0\n");
        assert!(w.iter().any(|w| w.contains("native-endian")), "{w:?}");
        // nSteps > 0 needs a step.
        let e = param_err("nSteps = 10\n");
        assert!(e.to_string().contains("dDelta > 0"), "{e}");
        assert_eq!(line(&e), Some(1));
        let e = param_err("nSteps = 10\ndDelta = 0\n");
        assert_eq!(line(&e), Some(2));
        // ...unless it is derived from the final redshift.
        let (p, _) = param_ok("nSteps = 10\nbComove = 1\ndHubble0 = 1\ndRedTo = 0\n");
        assert_eq!(p.cosmology.redshift_final, Some(0.0));
        assert_eq!(p.run.dt, Params::default().run.dt);
        // dRedTo has no effect without bComove.
        let (p, w) = param_ok("dRedTo = 2\n");
        assert_eq!(p.cosmology.redshift_final, None);
        assert!(w[0].contains("dRedTo (bComove = 0)"), "{w:?}");
        let (p, w) = param_ok("iMaxRung = 0\n");
        assert_eq!(p.run.max_rung, 0);
        assert!(w.iter().any(|w| w.contains("taken as 1")), "{w:?}");
    }

    #[test]
    fn ignored_gasoline_keys_are_listed_in_one_warning() {
        let s = "dSoftMax = 0.7\nbVDetails = 2\nbDoDensity = 1\nbDoDensity2 = 0\n\
                 bParaRead = 0\nbGeometric = 0\ndtheta = 0.5\n";
        let (p, w) = param_ok(s);
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(
            w[0].contains(
                "not implemented by benzine: dSoftMax = 0.7 (line 1), \
                 bDoDensity = 1 (line 3), bDoDensity2 = 0 (line 4), dtheta = 0.5 (line 7; \
                 did you mean dTheta? keys are case-sensitive)"
            ),
            "{w:?}"
        );
        assert!(
            w[0].contains("harmless: bVDetails, bParaRead, bGeometric"),
            "{w:?}"
        );
        // Keys are case-sensitive: dtheta set nothing.
        assert_eq!(p.gravity.theta, 0.8);
    }

    #[test]
    fn gasoline_units_set_the_gas_constant() {
        // k_B / m_H over G M_sun / kpc with CODATA values (k_B, m_H the
        // hydrogen atom, G, M_sun, kpc in cgs): an independent answer.
        // GASOLINE's rounded constants differ from these by up to 0.2 %
        // (m_H 1.67e-24 against 1.6735e-24), hence the 0.5 % tolerance.
        let k_over_mh = 1.380649e-16 / 1.6735575e-24;
        let g_msol_over_kpc = 6.6743e-8 * 1.98847e33 / 3.0856776e21;
        let want = k_over_mh / g_msol_over_kpc;
        let (p, w) = param_ok("dMsolUnit = 1\ndKpcUnit = 1\n");
        assert!(
            (p.gas.gas_const / want - 1.0).abs() < 5e-3,
            "{} {want}",
            p.gas.gas_const
        );
        assert!(
            w.iter().any(|w| w.contains("not used otherwise yet")),
            "{w:?}"
        );
        // Linear in the length unit, inverse in the mass unit; and it
        // replaces dGasConst as in GASOLINE.
        let (q, w) = param_ok("dMsolUnit = 2\ndKpcUnit = 4\ndGasConst = 7\n");
        assert!((q.gas.gas_const / (2.0 * p.gas.gas_const) - 1.0).abs() < 1e-12);
        assert!(
            w.iter().any(|w| w.contains("replacing dGasConst = 7")),
            "{w:?}"
        );
        let (r, w) = param_ok("dMsolUnit = 2\n");
        assert_eq!(r.gas.gas_const, Params::default().gas.gas_const);
        assert!(w.iter().any(|w| w.contains("dMsolUnit ignored")), "{w:?}");
    }

    #[test]
    fn duplicate_gasoline_key_warns_and_the_last_wins() {
        let (p, w) = param_ok("dTheta = 0.5\ndTheta = 0.6\n");
        assert_eq!(p.gravity.theta, 0.6);
        assert!(
            w.iter()
                .any(|w| w.contains("t.param:2: dTheta given again")),
            "{w:?}"
        );
    }

    fn reference_dir() -> Option<PathBuf> {
        let d = Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference");
        if d.is_dir() {
            Some(d)
        } else {
            eprintln!("skipped: {} is absent", d.display());
            None
        }
    }

    fn read_reference(dir: &Path, rel: &str) -> (Params, Vec<String>) {
        let path = dir.join(rel);
        let (p, w) = Params::from_file(&path).unwrap_or_else(|e| panic!("{e}"));
        for w in &w {
            eprintln!("{rel}: warning: {w}");
        }
        (p, w)
    }

    #[test]
    fn gasoline_force_test_files() {
        let Some(dir) = reference_dir() else { return };
        let forces = dir.join("gasoline-tests/forces");
        let (np, w) = read_reference(&dir, "gasoline-tests/forces/np/lambs_30K.param");
        assert_eq!(np.gravity.theta, 0.7);
        assert_eq!(np.gravity.periodic, None);
        assert_eq!(np.gravity.n_replicas, 0);
        assert_eq!(np.gravity.softening, Some(0.0));
        assert_eq!(np.run.n_steps, 0);
        assert_eq!(np.run.max_rung, 0);
        assert!(np.gravity.enabled);
        let input = np.run.input.clone().unwrap();
        assert_eq!(input, forces.join("np/../lambs.00200_subsamp_30K"));
        assert!(input.is_file(), "{} is not there", input.display());
        assert_eq!(np.run.output, forces.join("np/lambs_30K"));
        assert_eq!(w.len(), 1, "{w:?}");
        assert!(w[0].contains("dDelta = 0"), "{w:?}");
        assert!(w[0].contains("harmless: bDoDensity"), "{w:?}");

        let (per, _) = read_reference(&dir, "gasoline-tests/forces/periodic/lambs_30K.param");
        assert_eq!(per.gravity.periodic, Some(1.0));
        assert_eq!(per.gravity.n_replicas, 1);
        assert_eq!(per.gravity.theta, 0.7);
        assert_eq!(per.gravity.softening, Some(0.0));
        assert_eq!(
            per.run.input.unwrap(),
            forces.join("periodic/../lambs.00200_subsamp_30K")
        );
    }

    #[test]
    fn gasoline_density_test_file() {
        let Some(dir) = reference_dir() else { return };
        let (p, w) = read_reference(&dir, "gasoline-tests/density/density.param");
        assert_eq!(p.gravity.periodic, Some(1.0));
        assert!(!p.gravity.enabled);
        assert_eq!(p.gas.n_smooth, 32);
        assert_eq!(p.run.n_steps, 0);
        assert_eq!(
            p.run.input.unwrap(),
            dir.join("gasoline-tests/density/lambs.00200_subsamp_30K")
        );
        assert_eq!(p.run.output, dir.join("gasoline-tests/density/pkdden"));
        // bDoDensity = 1 asks for a density output benzine does not write.
        assert!(
            w[0].contains("not implemented by benzine: bDoDensity = 1"),
            "{w:?}"
        );
        assert!(!p.gas.enabled);
        assert_eq!(w.len(), 2, "{w:?}");
        assert!(w[1].contains("bDoGas is absent"), "{w:?}");
    }

    #[test]
    fn gasoline_shock_tube_file() {
        let Some(dir) = reference_dir() else { return };
        let (p, w) = read_reference(&dir, "flatiron-tests/sod_shocktube/shocktube.param");
        assert_eq!(p.gravity.theta, 0.55);
        // dTheta2 = 0.7 is read (it would apply from a = 1/3 on in a
        // comoving run; this one is not).
        assert_eq!(p.gravity.theta2, Some(0.7));
        assert_eq!(p.gravity.a_switch_theta, 1.0 / 3.0);
        assert!(!p.gravity.enabled);
        // 30 x 2 x 2: not a cube, kept for SPH because gravity is off.
        assert_eq!(p.gravity.periodic, None);
        assert_eq!(p.gas.periodic_box, Some([30.0, 2.0, 2.0]));
        assert_eq!(p.gravity.n_replicas, 1);
        // No bDoGas: SPH stays off, and a warning says so.
        assert!(!p.gas.enabled);
        assert!(
            w.iter()
                .any(|w| w.contains("bDoGas is absent") && w.contains("nSmooth")),
            "{w:?}"
        );
        assert_eq!(p.gas.alpha, 2.0);
        assert_eq!(p.gas.beta, 2.0);
        assert_eq!(p.gas.n_smooth, 64);
        assert_eq!(p.gas.gamma, 1.4);
        assert_eq!(p.gas.gas_const, 0.4);
        assert_eq!(p.gas.mean_molecular_weight, 1.0);
        assert_eq!(p.cosmology.hubble0, 2.894405);
        assert!(!p.cosmology.comoving);
        assert_eq!(p.cosmology.redshift_final, None);
        assert_eq!(p.run.eta, 0.3);
        assert_eq!(p.run.max_rung, 0);
        assert_eq!(p.run.n_steps, 400);
        assert_eq!(p.run.dt, 0.01);
        assert_eq!(p.run.output_interval, 100);
        assert_eq!(p.run.log_interval, 1);
        assert_eq!(p.run.checkpoint_interval, 10000);
        let input = p.run.input.unwrap();
        assert_eq!(
            input,
            dir.join("flatiron-tests/sod_shocktube/shocktube.std")
        );
        assert!(input.is_file());
        assert_eq!(w.len(), 2, "{w:?}");
        for k in ["bViscosityLimiter = 1", "iGasModel = 0"] {
            assert!(w[0].contains(k), "{k} not in {w:?}");
        }
        assert!(!w[0].contains("dTheta2"), "{w:?}");
        for k in [
            "bParaRead",
            "bVDetails",
            "bOverwrite",
            "dExtraStore",
            "bGeometric",
        ] {
            assert!(w[0].contains(k), "{k} not in {w:?}");
        }
        assert!(w[0].contains("dRedTo (bComove = 0)"), "{w:?}");
    }

    #[test]
    fn gasoline_evrard_collapse_file() {
        let Some(dir) = reference_dir() else { return };
        let (p, w) = read_reference(&dir, "flatiron-tests/evrardcollapse/evrardcollapse.param");
        assert_eq!(p.gravity.theta, 0.55);
        assert!(p.gravity.enabled && p.gas.enabled);
        assert_eq!(p.gravity.periodic, None);
        assert_eq!(p.gravity.n_replicas, 0);
        assert_eq!(p.gravity.softening, None);
        assert_eq!((p.gas.alpha, p.gas.beta), (1.0, 2.0));
        assert_eq!(p.gas.n_smooth, 32);
        assert_eq!(p.gas.eta_courant, 0.2);
        assert_eq!(p.gas.gamma, 1.66667);
        assert_eq!(p.gas.gas_const, 0.66667);
        assert_eq!(p.run.max_rung, 9);
        assert_eq!(p.run.eta, 0.3);
        assert_eq!(p.run.n_steps, 30);
        assert_eq!(p.run.dt, 0.0258);
        assert_eq!(p.run.output_interval, 10);
        assert_eq!(p.cosmology.hubble0, 1.0);
        let input = p.run.input.unwrap();
        assert!(input.is_file(), "{}", input.display());
        assert_eq!(w.len(), 1, "{w:?}");
        for k in [
            "iViscosityLimiter = 1",
            "bGasAdiabatic = 1",
            "dhMinOverSoft = 0.25",
        ] {
            assert!(w[0].contains(k), "{k} not in {w:?}");
        }
    }

    /// A fresh folder under the system's temporary directory.
    struct TempDir(PathBuf);

    impl TempDir {
        fn new(name: &str) -> TempDir {
            let d =
                std::env::temp_dir().join(format!("benzine-params-{}-{name}", std::process::id()));
            let _ = std::fs::remove_dir_all(&d);
            std::fs::create_dir_all(&d).unwrap();
            TempDir(d)
        }
    }

    impl Drop for TempDir {
        fn drop(&mut self) {
            let _ = std::fs::remove_dir_all(&self.0);
        }
    }

    #[test]
    fn from_file_dispatches_on_the_extension_and_resolves_paths() {
        let t = TempDir::new("dispatch");
        let d = &t.0;
        let write = |name: &str, text: &str| {
            let p = d.join(name);
            std::fs::write(&p, text).unwrap();
            p
        };
        let toml_text = "[run]\ninput = \"ic/a.std\"\noutput = \"/abs/out\"\n";
        let (p, w) = Params::from_file(write("a.toml", toml_text)).unwrap();
        assert!(w.is_empty());
        assert_eq!(p.run.input.unwrap(), d.join("ic/a.std"));
        assert_eq!(p.run.output, Path::new("/abs/out"));
        // Not given: the default output stays as it is.
        let (p, _) = Params::from_file(write("b.toml", "")).unwrap();
        assert_eq!(p.run.output, Params::default().run.output);

        let (p, _) =
            Params::from_file(write("a.param", "achInFile = x.std\nachOutName = o\n")).unwrap();
        assert_eq!(p.run.input.unwrap(), d.join("x.std"));
        assert_eq!(p.run.output, d.join("o"));
        // Upper-case extension.
        let (p, _) = Params::from_file(write("c.PARAM", "dTheta = 0.5\n")).unwrap();
        assert_eq!(p.gravity.theta, 0.5);

        let (p, w) = Params::from_file(write("a.cfg", "[gravity]\ntheta = 0.4\n")).unwrap();
        assert_eq!(p.gravity.theta, 0.4);
        assert!(w[0].contains("read as TOML"), "{w:?}");
        // A GASOLINE file under another name fails as TOML, and says why.
        let e = Params::from_file(write("b.cfg", "dTheta = 0.5\nachInFile = a b\n")).unwrap_err();
        assert!(e.to_string().contains("must end in .param"), "{e}");

        let missing = d.join("missing.toml");
        let e = Params::from_file(&missing).unwrap_err();
        assert!(matches!(e, ParamError::Io { .. }));
        assert!(
            e.to_string().contains(&missing.display().to_string()),
            "{e}"
        );
    }
}
