//! Tipsy "standard" binary snapshots, as GASOLINE, ChaNGa and pynbody read
//! and write them, converted to and from [`Particles`].
//!
//! # The format
//!
//! The layout is that of the `struct dump`, `gas_particle`,
//! `dark_particle` and `star_particle` of Tipsy's `tipsydefs.h` (the
//! N-Body Shop's viewer, which GASOLINE's `tipsy` output follows): a
//! header, then every gas particle, every dark-matter particle and every
//! star, each a record of 32-bit floats:
//!
//! | part | layout | bytes |
//! | --- | --- | --- |
//! | header | `f64 time; i32 nbodies, ndim, nsph, ndark, nstar, pad` | 32 |
//! | gas | `mass, pos[3], vel[3], rho, temp, hsmooth, metals, phi` | 48 |
//! | dark | `mass, pos[3], vel[3], eps, phi` | 36 |
//! | star | `mass, pos[3], vel[3], metals, tform, eps, phi` | 44 |
//!
//! "Standard" Tipsy is big-endian (XDR); the "native" variant is the same
//! layout little-endian. [`read_tipsy`] tries big-endian first, then
//! little-endian: a byte order is accepted when the header's `ndim` is 3 and
//! `nbodies == nsph + ndark + nstar` with no count negative. `ndim = 3` read
//! in the wrong order is 50331648, so the two can never both pass.
//!
//! # Invariants of the reader
//!
//! The file's length must equal the header's exactly: 32 bytes of header
//! plus the records. A 28-byte header without the pad (written by some
//! 32-bit C compilers) is accepted only when the length fits it exactly
//! *and* bytes 28..32, which would be the pad of a 32-byte header, hold a
//! positive finite first mass; every writer known to us (GASOLINE, ChaNGa,
//! pynbody) writes the pad as zero, so a 32-byte-header file cut short by
//! four bytes is still reported as truncated, not misread.
//!
//! Every value is checked: finite; mass positive; softening, `hsmooth`,
//! metals and temperature not negative. Errors name the file, the particle
//! (index in the file, kind, index among its kind), the field and the byte
//! offset of the value.
//!
//! # Conventions (documented choices)
//!
//! - Particles come out in file order (gas, dark, stars) with ids `0..n` in
//!   that order: the id is Tipsy's `iOrder`.
//! - Positions are comoving in cosmological runs, velocities are the
//!   coordinate velocity dx/dt in code units, and the header time is the
//!   expansion factor a in comoving runs and the time otherwise (as the
//!   reference README measures for GASOLINE).
//! - `phi` goes to [`Particles::pot`] for every kind.
//! - Gas softening: GASOLINE keeps no separate gas softening in Tipsy files;
//!   its writer puts the gravitational softening of gas particles in
//!   `hsmooth` (the SPH smoothing length goes to a separate array), and its
//!   reader takes `hsmooth` back as the softening; pynbody calls the field
//!   `eps`. So by default gas `eps = hsmooth`; [`TipsyReadOptions::gas_softening`]
//!   overrides it with one value for all gas. `hsmooth` is also stored in
//!   [`GasFields::h`](benzine_particles::GasFields::h) as the starting guess
//!   for the density pass, which recomputes it.
//! - Gas temperature T becomes the specific internal energy with
//!   GASOLINE's factor `dTuFac`: `u = T * gas_const / ((gamma - 1) * mu)`
//!   ([`TemperatureUnits`]; the default, `gas_const = 1`, `gamma = 5/3`,
//!   `mu = 1`, gives `u = 1.5 T`). The predicted `u` and `v` start equal to
//!   `u` and `v`; pressure and sound speed are left zero for the equation of
//!   state to fill.
//! - Stars' metals and formation times have no place in [`Particles`]; they
//!   come back in [`TipsySnapshot::stars`].
//!
//! # Writing
//!
//! [`write_tipsy`] writes the store's particles grouped by kind (gas, dark,
//! stars) keeping the store's order within each kind (a stable grouping,
//! not a sort by id): callers who want Tipsy's order sort the store by id
//! first. Ids themselves are not stored by Tipsy. The file appears under
//! its name only when complete (temporary name and rename).

use std::fs::File;
use std::io::{BufReader, Read, Seek, SeekFrom, Write};
use std::path::Path;

use benzine_particles::{Kind, Particles};

use crate::IoError;
use crate::atomic::write_atomically;

/// Header length with the trailing pad, in bytes.
pub const HEADER_BYTES: u64 = 32;
/// Header length without the pad, in bytes.
const HEADER_BYTES_UNPADDED: u64 = 28;

const GAS_FIELDS: [&str; 12] = [
    "mass",
    "position x",
    "position y",
    "position z",
    "velocity x",
    "velocity y",
    "velocity z",
    "density",
    "temperature",
    "hsmooth",
    "metals",
    "potential",
];
const DARK_FIELDS: [&str; 9] = [
    "mass",
    "position x",
    "position y",
    "position z",
    "velocity x",
    "velocity y",
    "velocity z",
    "softening",
    "potential",
];
const STAR_FIELDS: [&str; 11] = [
    "mass",
    "position x",
    "position y",
    "position z",
    "velocity x",
    "velocity y",
    "velocity z",
    "metals",
    "formation time",
    "softening",
    "potential",
];

/// The fields of one record of `kind`, in file order.
fn fields(kind: Kind) -> &'static [&'static str] {
    match kind {
        Kind::Gas => &GAS_FIELDS,
        Kind::Dark => &DARK_FIELDS,
        Kind::Star => &STAR_FIELDS,
    }
}

/// Fields of `kind` that must not be negative (indices into [`fields`]).
fn non_negative_fields(kind: Kind) -> &'static [usize] {
    match kind {
        Kind::Gas => &[8, 9, 10],
        Kind::Dark => &[7],
        Kind::Star => &[7, 9],
    }
}

/// Bytes of one record of `kind`.
pub fn record_bytes(kind: Kind) -> u64 {
    4 * fields(kind).len() as u64
}

/// The kinds in file order.
const FILE_ORDER: [Kind; 3] = [Kind::Gas, Kind::Dark, Kind::Star];

/// Byte order of a Tipsy file.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum Endian {
    /// Big-endian: "standard" Tipsy (XDR), what GASOLINE writes with
    /// `bStandard = 1`.
    #[default]
    Big,
    /// Little-endian: "native" Tipsy on x86 and ARM machines.
    Little,
}

impl Endian {
    fn f32(self, b: [u8; 4]) -> f32 {
        match self {
            Endian::Big => f32::from_be_bytes(b),
            Endian::Little => f32::from_le_bytes(b),
        }
    }
    fn i32(self, b: [u8; 4]) -> i32 {
        match self {
            Endian::Big => i32::from_be_bytes(b),
            Endian::Little => i32::from_le_bytes(b),
        }
    }
    fn f64(self, b: [u8; 8]) -> f64 {
        match self {
            Endian::Big => f64::from_be_bytes(b),
            Endian::Little => f64::from_le_bytes(b),
        }
    }
    fn put_f32(self, out: &mut Vec<u8>, x: f32) {
        out.extend_from_slice(&match self {
            Endian::Big => x.to_be_bytes(),
            Endian::Little => x.to_le_bytes(),
        });
    }
    fn put_i32(self, out: &mut Vec<u8>, x: i32) {
        out.extend_from_slice(&match self {
            Endian::Big => x.to_be_bytes(),
            Endian::Little => x.to_le_bytes(),
        });
    }
    fn put_f64(self, out: &mut Vec<u8>, x: f64) {
        out.extend_from_slice(&match self {
            Endian::Big => x.to_be_bytes(),
            Endian::Little => x.to_le_bytes(),
        });
    }
}

/// The conversion between Tipsy's gas temperature and the specific
/// internal energy u of the store: `u = T * gas_const / ((gamma - 1) * mu)`,
/// GASOLINE's `dTuFac` built from `dGasConst`, `dConstGamma` and
/// `dMeanMolWeight`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TemperatureUnits {
    /// The gas constant k_B / m_H in code units (velocity^2 per unit
    /// temperature), GASOLINE's `dGasConst`. Default 1.
    pub gas_const: f64,
    /// Mean molecular weight mu, in units of the hydrogen mass,
    /// GASOLINE's `dMeanMolWeight`. Default 1.
    pub mean_molecular_weight: f64,
    /// Adiabatic index gamma, GASOLINE's `dConstGamma`. Default 5/3.
    pub gamma: f64,
}

impl Default for TemperatureUnits {
    fn default() -> TemperatureUnits {
        TemperatureUnits {
            gas_const: 1.0,
            mean_molecular_weight: 1.0,
            gamma: 5.0 / 3.0,
        }
    }
}

impl TemperatureUnits {
    /// Specific internal energy (code velocity^2) of gas at temperature
    /// `t` (the file's temperature unit).
    pub fn u_from_temperature(&self, t: f64) -> f64 {
        t * self.gas_const / self.denominator()
    }

    /// Temperature (the file's unit) of gas with specific internal energy
    /// `u` (code velocity^2); the inverse of [`Self::u_from_temperature`].
    pub fn temperature_from_u(&self, u: f64) -> f64 {
        u * self.denominator() / self.gas_const
    }

    fn denominator(&self) -> f64 {
        (self.gamma - 1.0) * self.mean_molecular_weight
    }

    pub(crate) fn check(&self) -> Result<(), IoError> {
        let positive = |name, value: f64| {
            if value.is_finite() && value > 0.0 {
                Ok(())
            } else {
                Err(IoError::BadOption {
                    name,
                    value,
                    reason: "must be positive and finite",
                })
            }
        };
        positive("gas_const", self.gas_const)?;
        positive("mean_molecular_weight", self.mean_molecular_weight)?;
        if !(self.gamma.is_finite() && self.gamma > 1.0) {
            return Err(IoError::BadOption {
                name: "gamma",
                value: self.gamma,
                reason: "must be finite and greater than 1",
            });
        }
        Ok(())
    }
}

/// Options of [`read_tipsy`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TipsyReadOptions {
    /// Gravitational softening eps (code length) given to every gas
    /// particle; `None` (the default) takes each gas particle's `hsmooth`,
    /// as GASOLINE does.
    pub gas_softening: Option<f64>,
    /// Temperature to internal energy conversion.
    pub temperature: TemperatureUnits,
}

/// Which value [`write_tipsy`] puts in the gas `hsmooth` field.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum GasHsmooth {
    /// The gravitational softening [`Particles::eps`], as GASOLINE and
    /// ChaNGa write it (and as [`read_tipsy`] reads it back by default).
    #[default]
    Softening,
    /// The SPH smoothing length [`GasFields::h`](benzine_particles::GasFields::h).
    SmoothingLength,
}

/// Options of [`write_tipsy`].
#[derive(Clone, Copy, Debug, PartialEq, Default)]
pub struct TipsyWriteOptions<'a> {
    /// Byte order; big-endian ("standard") by default.
    pub endian: Endian,
    /// Internal energy to temperature conversion.
    pub temperature: TemperatureUnits,
    /// What goes in the gas `hsmooth` field.
    pub gas_hsmooth: GasHsmooth,
    /// Stars' metals and formation times, indexed like the store; `None`
    /// writes zero for both.
    pub stars: Option<&'a StarFields>,
    /// Gas temperatures (K), indexed like the store, written instead of
    /// `temperature`'s conversion of `u` (a cooling run's, from its
    /// ionisation state); `None`: the conversion.
    pub gas_temperature: Option<&'a [f64]>,
}

/// The star fields of a Tipsy file that [`Particles`] has no place for,
/// one entry per particle of the store (zero for non-stars), like
/// [`GasFields`](benzine_particles::GasFields).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct StarFields {
    /// Metal mass fraction.
    pub metals: Vec<f64>,
    /// Formation time, code time units as the file's writer used them
    /// (GASOLINE: simulation time, not expansion factor).
    pub tform: Vec<f64>,
}

/// A Tipsy file's header.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TipsyHeader {
    /// The header time: expansion factor a in comoving runs, code time
    /// otherwise.
    pub time: f64,
    /// Number of gas particles.
    pub nsph: usize,
    /// Number of dark-matter particles.
    pub ndark: usize,
    /// Number of stars.
    pub nstar: usize,
    /// The file's byte order.
    pub endian: Endian,
    /// Length of the header in bytes: 32 (with the pad) or 28.
    pub header_bytes: u64,
}

impl TipsyHeader {
    /// Total number of particles.
    pub fn nbodies(&self) -> usize {
        self.nsph + self.ndark + self.nstar
    }

    /// Number of particles of `kind`.
    pub fn count(&self, kind: Kind) -> usize {
        match kind {
            Kind::Gas => self.nsph,
            Kind::Dark => self.ndark,
            Kind::Star => self.nstar,
        }
    }

    /// Bytes of all particle records.
    fn body_bytes(&self) -> u64 {
        FILE_ORDER
            .iter()
            .map(|&k| self.count(k) as u64 * record_bytes(k))
            .sum()
    }

    /// Where byte `offset` of the file falls, in words.
    fn locate(&self, offset: u64) -> String {
        if offset < self.header_bytes {
            return format!("the header (bytes 0..{})", self.header_bytes);
        }
        let mut b = offset - self.header_bytes;
        let mut base = 0usize;
        for kind in FILE_ORDER {
            let rec = record_bytes(kind);
            let section = rec * self.count(kind) as u64;
            if b < section {
                let k = (b / rec) as usize;
                let field = fields(kind)[((b % rec) / 4) as usize];
                return format!("particle {} ({kind} {k}), field {field}", base + k);
            }
            b -= section;
            base += self.count(kind);
        }
        "the end of the records".to_string()
    }
}

/// A Tipsy snapshot read by [`read_tipsy`].
#[derive(Clone, Debug, PartialEq)]
pub struct TipsySnapshot {
    /// The header time: expansion factor a in comoving runs, code time
    /// otherwise.
    pub time: f64,
    /// The particles, in file order (gas, dark, stars), ids `0..n`.
    pub particles: Particles,
    /// The byte order the file was found to have.
    pub endian: Endian,
    /// Stars' metals and formation times, present when the file has stars.
    pub stars: Option<StarFields>,
}

/// The raw header words in one byte order.
struct RawHeader {
    time: f64,
    nbodies: i32,
    ndim: i32,
    counts: [i32; 3],
}

impl RawHeader {
    fn parse(b: &[u8], endian: Endian) -> RawHeader {
        let word = |i: usize| endian.i32([b[i], b[i + 1], b[i + 2], b[i + 3]]);
        let mut t = [0u8; 8];
        t.copy_from_slice(&b[..8]);
        RawHeader {
            time: endian.f64(t),
            nbodies: word(8),
            ndim: word(12),
            counts: [word(16), word(20), word(24)],
        }
    }

    /// Why this reading is not a Tipsy header, if it is not.
    fn problem(&self) -> Option<String> {
        if self.ndim != 3 {
            return Some(format!("ndim = {}, expected 3", self.ndim));
        }
        for (name, c) in ["nsph", "ndark", "nstar"].iter().zip(self.counts) {
            if c < 0 {
                return Some(format!("{name} = {c} is negative"));
            }
        }
        let sum: i64 = self.counts.iter().map(|&c| i64::from(c)).sum();
        if i64::from(self.nbodies) != sum {
            return Some(format!(
                "the counts don't add up: nbodies = {} but nsph + ndark + nstar = {} + {} + {} = {sum}",
                self.nbodies, self.counts[0], self.counts[1], self.counts[2]
            ));
        }
        if !self.time.is_finite() {
            return Some(format!(
                "the time (byte offset 0) is not finite: {}",
                self.time
            ));
        }
        None
    }
}

fn open(path: &Path) -> Result<(File, u64), IoError> {
    let file = File::open(path).map_err(|e| IoError::io(path, e))?;
    let len = file.metadata().map_err(|e| IoError::io(path, e))?.len();
    Ok((file, len))
}

/// Read and check the header of `file` (of length `len`), including that
/// the file's length matches it exactly.
fn header_of(path: &Path, file: &mut File, len: u64) -> Result<TipsyHeader, IoError> {
    if len < HEADER_BYTES_UNPADDED {
        return Err(IoError::Truncated {
            path: path.to_path_buf(),
            len,
            expected: HEADER_BYTES,
            inside: format!("the header (bytes 0..{HEADER_BYTES})"),
        });
    }
    let mut b = [0u8; HEADER_BYTES as usize];
    let have = len.min(HEADER_BYTES) as usize;
    file.read_exact(&mut b[..have])
        .map_err(|e| IoError::io(path, e))?;

    let be = RawHeader::parse(&b, Endian::Big);
    let le = RawHeader::parse(&b, Endian::Little);
    let (raw, endian) = match (be.problem(), le.problem()) {
        (None, _) => (be, Endian::Big),
        (Some(_), None) => (le, Endian::Little),
        (Some(pb), Some(pl)) => {
            let reason = if be.ndim == 3 {
                format!("{pb} (read big-endian)")
            } else if le.ndim == 3 {
                format!("{pl} (read little-endian)")
            } else {
                format!(
                    "ndim is {} read big-endian and {} read little-endian, expected 3",
                    be.ndim, le.ndim
                )
            };
            return Err(IoError::BadHeader {
                path: path.to_path_buf(),
                reason,
            });
        }
    };
    let mut header = TipsyHeader {
        time: raw.time,
        nsph: raw.counts[0] as usize,
        ndark: raw.counts[1] as usize,
        nstar: raw.counts[2] as usize,
        endian,
        header_bytes: HEADER_BYTES,
    };
    let body = header.body_bytes();
    let expected = HEADER_BYTES + body;
    if len == expected {
        return Ok(header);
    }
    if len == HEADER_BYTES_UNPADDED + body {
        // Unpadded only if what would be the pad is a valid first mass
        // (see the module docs); with no particles the two readings agree.
        let first = endian.f32([b[28], b[29], b[30], b[31]]);
        if header.nbodies() == 0 || (first.is_finite() && first > 0.0) {
            header.header_bytes = HEADER_BYTES_UNPADDED;
            return Ok(header);
        }
    }
    if len < expected {
        Err(IoError::Truncated {
            path: path.to_path_buf(),
            len,
            expected,
            inside: header.locate(len),
        })
    } else {
        Err(IoError::TrailingBytes {
            path: path.to_path_buf(),
            len,
            expected,
        })
    }
}

/// Read the header of the Tipsy file at `path` and check that the file's
/// length matches it; reads no particles.
pub fn read_tipsy_header(path: impl AsRef<Path>) -> Result<TipsyHeader, IoError> {
    let path = path.as_ref();
    let (mut file, len) = open(path)?;
    header_of(path, &mut file, len)
}

/// Read the Tipsy binary file at `path` (either byte order) into a
/// particle store; see the module docs for the conventions and checks.
pub fn read_tipsy(
    path: impl AsRef<Path>,
    opts: &TipsyReadOptions,
) -> Result<TipsySnapshot, IoError> {
    let path = path.as_ref();
    opts.temperature.check()?;
    if let Some(eps) = opts.gas_softening
        && !(eps.is_finite() && eps >= 0.0)
    {
        return Err(IoError::BadOption {
            name: "gas_softening",
            value: eps,
            reason: "must be finite and not negative",
        });
    }
    let (mut file, len) = open(path)?;
    let header = header_of(path, &mut file, len)?;
    file.seek(SeekFrom::Start(header.header_bytes))
        .map_err(|e| IoError::io(path, e))?;
    let mut reader = BufReader::with_capacity(1 << 16, file);
    let endian = header.endian;
    let n = header.nbodies();

    let mut p = Particles::with_capacity(n);
    let mut stars = (header.nstar > 0).then(|| StarFields {
        metals: vec![0.0; n],
        tform: vec![0.0; n],
    });
    let mut rec = [0u8; 48];
    let mut v = [0.0f64; 12];
    let mut offset = header.header_bytes;
    let mut index = 0usize;
    for kind in FILE_ORDER {
        let names = fields(kind);
        let size = record_bytes(kind) as usize;
        for kind_index in 0..header.count(kind) {
            let bad = |j: usize, value: f64, problem: &'static str| IoError::BadValue {
                path: path.to_path_buf(),
                index,
                kind,
                kind_index,
                field: names[j],
                offset: offset + 4 * j as u64,
                value,
                problem,
            };
            reader.read_exact(&mut rec[..size]).map_err(|e| {
                if e.kind() == std::io::ErrorKind::UnexpectedEof {
                    // The file shrank after its length was checked.
                    IoError::Truncated {
                        path: path.to_path_buf(),
                        len: offset,
                        expected: header.header_bytes + header.body_bytes(),
                        inside: header.locate(offset),
                    }
                } else {
                    IoError::io(path, e)
                }
            })?;
            for (j, x) in v.iter_mut().enumerate().take(names.len()) {
                let w = [rec[4 * j], rec[4 * j + 1], rec[4 * j + 2], rec[4 * j + 3]];
                *x = f64::from(endian.f32(w));
                if !x.is_finite() {
                    return Err(bad(j, *x, "not finite"));
                }
            }
            if v[0] <= 0.0 {
                return Err(bad(0, v[0], "mass must be positive"));
            }
            for &j in non_negative_fields(kind) {
                if v[j] < 0.0 {
                    return Err(bad(j, v[j], "must not be negative"));
                }
            }
            let id = index as u64;
            let pos = [v[1], v[2], v[3]];
            let vel = [v[4], v[5], v[6]];
            match kind {
                Kind::Gas => {
                    let (rho, temp, hsmooth, metals, phi) = (v[7], v[8], v[9], v[10], v[11]);
                    let u = opts.temperature.u_from_temperature(temp);
                    if !u.is_finite() {
                        return Err(bad(8, temp, "converts to a non-finite internal energy"));
                    }
                    let eps = opts.gas_softening.unwrap_or(hsmooth);
                    p.push(Kind::Gas, id, pos, vel, v[0], eps);
                    p.pot[index] = phi;
                    if let Some(g) = p.gas.as_mut() {
                        g.rho[index] = rho;
                        g.u[index] = u;
                        g.u_pred[index] = u;
                        g.vel_pred[index] = vel;
                        g.h[index] = hsmooth;
                        g.metals[index] = metals;
                    }
                }
                Kind::Dark => {
                    p.push(Kind::Dark, id, pos, vel, v[0], v[7]);
                    p.pot[index] = v[8];
                }
                Kind::Star => {
                    p.push(Kind::Star, id, pos, vel, v[0], v[9]);
                    p.pot[index] = v[10];
                    if let Some(s) = stars.as_mut() {
                        s.metals[index] = v[7];
                        s.tform[index] = v[8];
                    }
                }
            }
            offset += size as u64;
            index += 1;
        }
    }
    // Every field was checked above; this also guards the invariants the
    // store adds (unique ids) so that a reader change cannot break them.
    p.validate().map_err(|source| IoError::InvalidParticles {
        path: path.to_path_buf(),
        source,
    })?;
    Ok(TipsySnapshot {
        time: header.time,
        particles: p,
        endian,
        stars,
    })
}

/// Position of `kind` in Tipsy's file order.
fn file_rank(kind: Kind) -> u8 {
    match kind {
        Kind::Gas => 0,
        Kind::Dark => 1,
        Kind::Star => 2,
    }
}

/// Check the lengths of the optional field arrays, so that nothing below
/// can index past them.
fn check_lengths(path: &Path, p: &Particles, stars: Option<&StarFields>) -> Result<(), IoError> {
    let n = p.len();
    let mismatch = |what: &str, found: usize| {
        IoError::cannot_write(path, format!("{what} has {found} entries, the store {n}"))
    };
    if p.kind.len() != n {
        return Err(mismatch("kind", p.kind.len()));
    }
    match &p.gas {
        Some(g) => {
            for (what, len) in [
                ("gas u", g.u.len()),
                ("gas rho", g.rho.len()),
                ("gas h", g.h.len()),
                ("gas pressure", g.pressure.len()),
                ("gas sound_speed", g.sound_speed.len()),
                ("gas du_dt", g.du_dt.len()),
                ("gas metals", g.metals.len()),
                ("gas vel_pred", g.vel_pred.len()),
                ("gas u_pred", g.u_pred.len()),
            ] {
                if len != n {
                    return Err(mismatch(what, len));
                }
            }
        }
        None => {
            if let Some(i) = p.kind.iter().position(|&k| k == Kind::Gas) {
                return Err(IoError::cannot_write(
                    path,
                    format!("particle {i} is gas but the store has no gas fields"),
                ));
            }
        }
    }
    if let Some(s) = stars {
        if s.metals.len() != n {
            return Err(mismatch("star metals", s.metals.len()));
        }
        if s.tform.len() != n {
            return Err(mismatch("star tform", s.tform.len()));
        }
    }
    Ok(())
}

/// Write `particles` to `path` as a Tipsy binary file with header time
/// `time` (expansion factor a in comoving runs, code time otherwise).
///
/// Particles are grouped gas, dark, stars, each group in store order (sort
/// the store by id first for Tipsy's order). The store is validated first;
/// a value that does not fit a 32-bit float is an error naming the
/// particle and field. The file appears under `path` only when complete.
pub fn write_tipsy(
    path: impl AsRef<Path>,
    time: f64,
    particles: &Particles,
    opts: &TipsyWriteOptions<'_>,
) -> Result<(), IoError> {
    let path = path.as_ref();
    let p = particles;
    if opts.gas_temperature.is_some_and(|t| t.len() != p.len()) {
        return Err(IoError::cannot_write(
            path,
            "the gas temperatures are not one per particle",
        ));
    }
    opts.temperature.check()?;
    if !time.is_finite() {
        return Err(IoError::cannot_write(
            path,
            format!("the header time {time} is not finite"),
        ));
    }
    // Lengths first: validate() indexes the gas arrays by particle.
    check_lengths(path, p, opts.stars)?;
    p.validate().map_err(|source| IoError::InvalidParticles {
        path: path.to_path_buf(),
        source,
    })?;
    let n = p.len();
    let mut counts = [0usize; 3];
    for &k in &p.kind {
        counts[file_rank(k) as usize] += 1;
    }
    let to_i32 = |what: &str, c: usize| {
        i32::try_from(c).map_err(|_| {
            IoError::cannot_write(path, format!("{c} {what} exceed Tipsy's 32-bit counts"))
        })
    };
    let nbodies = to_i32("particles", n)?;
    let nsph = to_i32("gas particles", counts[0])?;
    let ndark = to_i32("dark-matter particles", counts[1])?;
    let nstar = to_i32("stars", counts[2])?;

    // sort_by_key is stable: store order is kept within each kind.
    let mut order: Vec<usize> = (0..n).collect();
    order.sort_by_key(|&i| file_rank(p.kind[i]));

    let endian = opts.endian;
    write_atomically(path, |w| {
        let mut buf = Vec::with_capacity(48);
        endian.put_f64(&mut buf, time);
        for x in [nbodies, 3, nsph, ndark, nstar, 0] {
            endian.put_i32(&mut buf, x);
        }
        w.write_all(&buf).map_err(|e| IoError::io(path, e))?;
        let mut v = [0.0f64; 12];
        for &i in &order {
            let kind = p.kind[i];
            let (pos, vel) = (p.pos[i], p.vel[i]);
            v[0] = p.mass[i];
            v[1..4].copy_from_slice(&pos);
            v[4..7].copy_from_slice(&vel);
            match kind {
                Kind::Gas => {
                    // check_lengths guarantees the gas fields exist.
                    let Some(g) = p.gas.as_ref() else {
                        return Err(IoError::cannot_write(path, "gas fields vanished"));
                    };
                    v[7] = g.rho[i];
                    v[8] = match opts.gas_temperature {
                        Some(t) => t[i],
                        None => opts.temperature.temperature_from_u(g.u[i]),
                    };
                    v[9] = match opts.gas_hsmooth {
                        GasHsmooth::Softening => p.eps[i],
                        GasHsmooth::SmoothingLength => g.h[i],
                    };
                    v[10] = g.metals[i];
                    v[11] = p.pot[i];
                }
                Kind::Dark => {
                    v[7] = p.eps[i];
                    v[8] = p.pot[i];
                }
                Kind::Star => {
                    let (metals, tform) =
                        opts.stars.map_or((0.0, 0.0), |s| (s.metals[i], s.tform[i]));
                    v[7] = metals;
                    v[8] = tform;
                    v[9] = p.eps[i];
                    v[10] = p.pot[i];
                }
            }
            buf.clear();
            let names = fields(kind);
            for (j, &x) in v.iter().enumerate().take(names.len()) {
                let bad = |problem| IoError::Unwritable {
                    path: path.to_path_buf(),
                    index: i,
                    id: p.id[i],
                    field: names[j],
                    value: x,
                    problem,
                };
                if !x.is_finite() {
                    return Err(bad("not finite"));
                }
                let x32 = x as f32;
                if !x32.is_finite() {
                    return Err(bad("too large for a 32-bit float"));
                }
                if j == 0 && x32 <= 0.0 {
                    return Err(bad("mass rounds to zero in a 32-bit float"));
                }
                endian.put_f32(&mut buf, x32);
            }
            w.write_all(&buf).map_err(|e| IoError::io(path, e))?;
        }
        Ok(())
    })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A small store with every kind, in a shuffled kind order.
    fn mixed() -> Particles {
        let mut p = Particles::new();
        p.push(Kind::Star, 10, [0.1, 0.2, 0.3], [1.0, 2.0, 3.0], 0.5, 0.01);
        p.push(
            Kind::Dark,
            11,
            [-0.1, 0.0, 0.25],
            [0.0, -1.0, 0.5],
            2.0,
            0.02,
        );
        p.push(Kind::Gas, 12, [0.4, -0.4, 0.0], [0.0, 0.0, 0.0], 0.25, 0.03);
        p.push(Kind::Dark, 13, [0.0; 3], [0.0; 3], 1.0, 0.0);
        let g = p.gas.as_mut().unwrap();
        g.u[2] = 1.5;
        g.rho[2] = 3.0;
        g.h[2] = 0.125;
        g.metals[2] = 0.02;
        p.pot = vec![-1.0, -2.0, -3.0, -4.0];
        p
    }

    fn scratch(name: &str) -> std::path::PathBuf {
        let d = std::env::temp_dir().join(format!("benzine-io-unit-{}-{name}", std::process::id()));
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn header_bytes_are_the_documented_layout() {
        let dir = scratch("layout");
        let f = dir.join("mixed.std");
        write_tipsy(&f, 0.5, &mixed(), &TipsyWriteOptions::default()).unwrap();
        let b = std::fs::read(&f).unwrap();
        // 32-byte header + one of each record + one more dark.
        assert_eq!(b.len(), 32 + 48 + 2 * 36 + 44);
        assert_eq!(&b[..8], &0.5f64.to_be_bytes());
        let words: Vec<i32> = (0..6)
            .map(|k| i32::from_be_bytes(b[8 + 4 * k..12 + 4 * k].try_into().unwrap()))
            .collect();
        assert_eq!(words, [4, 3, 1, 2, 1, 0]);
        // The gas record comes first: mass 0.25, then x = 0.4.
        assert_eq!(&b[32..36], &0.25f32.to_be_bytes());
        assert_eq!(&b[36..40], &0.4f32.to_be_bytes());
        // Default units: T = u (gamma - 1) mu / k = 1.5 * 2/3 = 1.
        assert_eq!(&b[32 + 32..32 + 36], &1.0f32.to_be_bytes());
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn unpadded_header_is_read_when_unambiguous() {
        let dir = scratch("unpadded");
        let f = dir.join("padded.std");
        let p = mixed();
        write_tipsy(&f, 0.5, &p, &TipsyWriteOptions::default()).unwrap();
        let mut b = std::fs::read(&f).unwrap();
        b.drain(28..32);
        let g = dir.join("unpadded.std");
        std::fs::write(&g, &b).unwrap();
        let a = read_tipsy(&f, &TipsyReadOptions::default()).unwrap();
        let u = read_tipsy(&g, &TipsyReadOptions::default()).unwrap();
        assert_eq!(read_tipsy_header(&g).unwrap().header_bytes, 28);
        assert_eq!(a, u);
        // The padded file cut by its last four bytes has the unpadded
        // length, but its zero pad is no valid mass: truncated.
        let mut c = std::fs::read(&f).unwrap();
        c.truncate(c.len() - 4);
        let h = dir.join("cut.std");
        std::fs::write(&h, &c).unwrap();
        let err = read_tipsy(&h, &TipsyReadOptions::default()).unwrap_err();
        assert!(matches!(err, IoError::Truncated { .. }), "{err}");
        std::fs::remove_dir_all(dir).unwrap();
    }

    #[test]
    fn temperature_conversion_is_gasolines() {
        // Sod parameters of the reference test: dGasConst 0.4, gamma 1.4,
        // mu 1 make u equal to T.
        let t = TemperatureUnits {
            gas_const: 0.4,
            mean_molecular_weight: 1.0,
            gamma: 1.4,
        };
        assert!((t.u_from_temperature(2.5) - 2.5).abs() < 1e-15);
        let d = TemperatureUnits::default();
        assert!((d.u_from_temperature(2.0) - 3.0).abs() < 1e-15);
        assert!((d.temperature_from_u(d.u_from_temperature(0.7)) - 0.7).abs() < 1e-16);
        let bad = TemperatureUnits { gamma: 1.0, ..d };
        assert!(matches!(
            bad.check(),
            Err(IoError::BadOption { name: "gamma", .. })
        ));
    }

    #[test]
    fn locate_names_particle_and_field() {
        let h = TipsyHeader {
            time: 0.0,
            nsph: 2,
            ndark: 3,
            nstar: 1,
            endian: Endian::Big,
            header_bytes: 32,
        };
        assert!(h.locate(10).contains("header"));
        assert_eq!(
            h.locate(32 + 48 + 8),
            "particle 1 (gas 1), field position y"
        );
        assert_eq!(
            h.locate(32 + 96 + 36 + 28),
            "particle 3 (dark 1), field softening"
        );
        assert_eq!(
            h.locate(32 + 96 + 108 + 32),
            "particle 5 (star 0), field formation time"
        );
    }
}
