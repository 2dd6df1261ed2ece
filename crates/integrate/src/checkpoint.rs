//! benzine's native checkpoint: everything a run needs to continue bit for
//! bit as if it had never stopped.
//!
//! # Layout (version 5)
//!
//! All numbers are in the writing machine's byte order, which the marker
//! records; a reader of the other order refuses the file rather than guess.
//!
//! | offset | bytes | field |
//! | --- | --- | --- |
//! | 0 | 8 | magic `BNZCHKPT` |
//! | 8 | 4 | version, `u32` = 5 (4 had no work's part of du/dt in the records and no thermal energy from the work, 3 no non-equilibrium ionisation fractions, 2 no `dZ/dt`, 1 no gas time step) |
//! | 12 | 4 | byte-order marker, `u32` `0x01020304` |
//! | 16 | 4 | size of one [`ParticleRecord`], `u32` |
//! | 20 | 4 | reserved, 0 |
//! | 24 | 8 | base steps done, `u64` |
//! | 32 | 8 | time, `f64` (code time; cosmic time in comoving runs) |
//! | 40 | 8 | start time of the run, `f64` |
//! | 48 | 8 | base step, `f64` (code time) |
//! | 56 | 32 | energy-check state: the Layzer–Irvine integral, previous a, previous U_c, the thermal energy from the work (`f64`) |
//! | 88 | 8 | number of ranks R, `u64` |
//! | 96 | 8 | number of particles N, `u64` |
//! | 104 | 8 | length L of the parameter text, `u64` |
//! | 112 | 8 R | particles per rank, `u64` each, rank order |
//! | 112 + 8 R | L | the parameters as TOML text (UTF-8, [`Params::to_toml_string`]) |
//! | ... | 0-7 | zero padding to a multiple of 8 |
//! | ... | N * size | the particle records, rank by rank, each rank's in store order |
//! | end - 8 | 8 | checksum of every byte before it, `u64` |
//!
//! Particles keep their stored velocities (canonical momenta in comoving
//! runs), accelerations, potentials, rungs and work weights, and each
//! rank's particles keep their order: the force calculation sums in tree
//! order, which depends on it, so only this makes a restart with the same
//! number of ranks bit-identical.
//!
//! The checksum is a 64-bit multiply–rotate hash over 8-byte words (the
//! last word zero-padded): every step is a bijection of the running state,
//! so any change confined to one word is always detected, others with
//! probability 1 - 2^-64.
//!
//! # Invariants
//!
//! The file is written under a temporary name in the same directory,
//! synced and renamed: a crash never leaves a partial checkpoint under the
//! real name, and the previous checkpoint survives a failed write. The
//! reader checks every length against the file's before reading it and
//! reports truncation, a bad magic, version, byte order, record size,
//! checksum, parameter text or particle value with the file and the byte
//! offset; it never panics.

use std::fs::{File, OpenOptions};
use std::io::Write;
use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

use benzine_particles::{Kind, ParticleRecord, Particles};

use crate::error::IntegrateError;
use crate::params::Params;

/// The first eight bytes of every checkpoint.
pub const MAGIC: [u8; 8] = *b"BNZCHKPT";
/// The layout version this build writes and reads.
pub const VERSION: u32 = 5;
const ORDER_MARK: u32 = 0x0102_0304;
const FIXED_HEADER: usize = 112;

/// The bookkeeping of the energy check: the Layzer–Irvine integral of
/// comoving runs, and the thermal energy from the work of the pressure
/// and viscous forces (see [`crate::logger`]).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct CosmicEnergy {
    /// `int U_c da` so far, code energy units.
    pub integral: f64,
    /// Expansion factor of the last record (0: none yet).
    pub a_prev: f64,
    /// Comoving potential energy U_c of the last record.
    pub u_prev: f64,
    /// The thermal energy at the start (`a^2 E_th` in comoving runs) plus
    /// the work the pressure and viscous forces did through the peculiar
    /// velocities since, integrated over the kicks of `u`.
    pub thermal_from_work: f64,
}

/// The state of a run at the end of a base step.
#[derive(Clone, Debug, PartialEq)]
pub struct Checkpoint {
    /// The run's parameters.
    pub params: Params,
    /// Base steps done.
    pub step: u64,
    /// Time, code units (cosmic time in comoving runs).
    pub time: f64,
    /// Time at which the run started, code units.
    pub t_start: f64,
    /// Base step, code time.
    pub dt: f64,
    /// Layzer–Irvine state.
    pub cosmic: CosmicEnergy,
    /// Particles on each rank when it was written, rank order.
    pub rank_counts: Vec<u64>,
    /// All particles, rank by rank.
    pub records: Vec<ParticleRecord>,
}

/// The checksum of `bytes` (see the module docs).
pub fn checksum(bytes: &[u8]) -> u64 {
    const MUL: u64 = 0x9E37_79B9_7F4A_7C15;
    let mut h: u64 = 0x243F_6A88_85A3_08D3 ^ (bytes.len() as u64);
    let mut chunks = bytes.chunks_exact(8);
    for c in &mut chunks {
        let w = u64::from_le_bytes(c.try_into().expect("chunk of 8"));
        h = (h ^ w).wrapping_mul(MUL).rotate_left(29);
    }
    let rest = chunks.remainder();
    if !rest.is_empty() {
        let mut last = [0u8; 8];
        last[..rest.len()].copy_from_slice(rest);
        h = (h ^ u64::from_le_bytes(last))
            .wrapping_mul(MUL)
            .rotate_left(29);
    }
    h ^ (h >> 31)
}

fn push_u32(b: &mut Vec<u8>, v: u32) {
    b.extend_from_slice(&v.to_ne_bytes());
}
fn push_u64(b: &mut Vec<u8>, v: u64) {
    b.extend_from_slice(&v.to_ne_bytes());
}
fn push_f64(b: &mut Vec<u8>, v: f64) {
    b.extend_from_slice(&v.to_ne_bytes());
}

/// The bytes of a checkpoint file.
pub fn encode(c: &Checkpoint) -> Vec<u8> {
    let text = c.params.to_toml_string();
    let rec = std::mem::size_of::<ParticleRecord>();
    let mut b = Vec::with_capacity(FIXED_HEADER + text.len() + c.records.len() * rec + 64);
    b.extend_from_slice(&MAGIC);
    push_u32(&mut b, VERSION);
    push_u32(&mut b, ORDER_MARK);
    push_u32(&mut b, rec as u32);
    push_u32(&mut b, 0);
    push_u64(&mut b, c.step);
    push_f64(&mut b, c.time);
    push_f64(&mut b, c.t_start);
    push_f64(&mut b, c.dt);
    push_f64(&mut b, c.cosmic.integral);
    push_f64(&mut b, c.cosmic.a_prev);
    push_f64(&mut b, c.cosmic.u_prev);
    push_f64(&mut b, c.cosmic.thermal_from_work);
    push_u64(&mut b, c.rank_counts.len() as u64);
    push_u64(&mut b, c.records.len() as u64);
    push_u64(&mut b, text.len() as u64);
    debug_assert_eq!(b.len(), FIXED_HEADER);
    for &n in &c.rank_counts {
        push_u64(&mut b, n);
    }
    b.extend_from_slice(text.as_bytes());
    while b.len() % 8 != 0 {
        b.push(0);
    }
    b.extend_from_slice(bytemuck::cast_slice(&c.records));
    let sum = checksum(&b);
    push_u64(&mut b, sum);
    b
}

static WRITES: AtomicU64 = AtomicU64::new(0);

/// Write `c` to `path` atomically (temporary name, sync, rename).
pub fn write_checkpoint(path: &Path, c: &Checkpoint) -> Result<(), IntegrateError> {
    let bytes = encode(c);
    let file_err = |p: &Path, e: std::io::Error| IntegrateError::File {
        path: p.to_path_buf(),
        source: e,
    };
    let name = path.file_name().ok_or_else(|| {
        file_err(
            path,
            std::io::Error::new(std::io::ErrorKind::InvalidInput, "the path names no file"),
        )
    })?;
    let dir = match path.parent() {
        Some(d) if !d.as_os_str().is_empty() => d.to_path_buf(),
        _ => PathBuf::from("."),
    };
    let mut tmp_name = std::ffi::OsString::from(".");
    tmp_name.push(name);
    tmp_name.push(format!(
        ".tmp-{}-{}",
        std::process::id(),
        WRITES.fetch_add(1, Ordering::Relaxed)
    ));
    let tmp = dir.join(tmp_name);
    let result = (|| {
        let mut f: File = OpenOptions::new()
            .write(true)
            .create_new(true)
            .open(&tmp)
            .map_err(|e| file_err(&tmp, e))?;
        f.write_all(&bytes).map_err(|e| file_err(&tmp, e))?;
        // Sync before the rename, or a crash could leave the real name
        // pointing at data that never reached the disk.
        f.sync_all().map_err(|e| file_err(&tmp, e))?;
        drop(f);
        std::fs::rename(&tmp, path).map_err(|e| file_err(path, e))
    })();
    if result.is_err() {
        let _ = std::fs::remove_file(&tmp);
    }
    result
}

/// A reader over the file's bytes that names the file and offset of every
/// failure.
struct Reader<'a> {
    path: &'a Path,
    bytes: &'a [u8],
    at: usize,
}

impl<'a> Reader<'a> {
    fn fail(&self, offset: usize, reason: String) -> IntegrateError {
        IntegrateError::Checkpoint {
            path: self.path.to_path_buf(),
            offset: offset as u64,
            reason,
        }
    }

    fn take(&mut self, n: usize, what: &str) -> Result<&'a [u8], IntegrateError> {
        let end = self.at.checked_add(n).filter(|&e| e <= self.bytes.len());
        match end {
            Some(end) => {
                let bytes: &'a [u8] = self.bytes;
                let s = &bytes[self.at..end];
                self.at = end;
                Ok(s)
            }
            None => Err(self.fail(
                self.bytes.len(),
                format!(
                    "truncated: the file ends at byte offset {} inside {what} \
                     ({n} bytes from offset {})",
                    self.bytes.len(),
                    self.at
                ),
            )),
        }
    }

    fn u32(&mut self, what: &str) -> Result<u32, IntegrateError> {
        let s = self.take(4, what)?;
        Ok(u32::from_ne_bytes(s.try_into().expect("4 bytes")))
    }

    fn u64(&mut self, what: &str) -> Result<u64, IntegrateError> {
        let s = self.take(8, what)?;
        Ok(u64::from_ne_bytes(s.try_into().expect("8 bytes")))
    }

    fn f64(&mut self, what: &str) -> Result<f64, IntegrateError> {
        Ok(f64::from_bits(self.u64(what)?))
    }
}

/// Read the checkpoint at `path`; see the module docs for what is checked.
pub fn read_checkpoint(path: &Path) -> Result<Checkpoint, IntegrateError> {
    let bytes = std::fs::read(path).map_err(|e| IntegrateError::File {
        path: path.to_path_buf(),
        source: e,
    })?;
    decode(path, &bytes)
}

/// Parse checkpoint bytes (`path` names them in errors).
pub fn decode(path: &Path, bytes: &[u8]) -> Result<Checkpoint, IntegrateError> {
    let mut r = Reader { path, bytes, at: 0 };
    let magic = r.take(8, "the magic number")?;
    if magic != MAGIC {
        return Err(r.fail(
            0,
            format!("not a benzine checkpoint: the first bytes are {magic:02x?}, not \"BNZCHKPT\""),
        ));
    }
    let version = r.u32("the version")?;
    if version != VERSION {
        return Err(r.fail(
            8,
            format!("layout version {version}; this build reads version {VERSION}"),
        ));
    }
    let mark = r.u32("the byte-order marker")?;
    if mark != ORDER_MARK {
        let reason = if mark == ORDER_MARK.swap_bytes() {
            "written on a machine of the other byte order".to_string()
        } else {
            format!("byte-order marker {mark:#010x} is neither order of 0x01020304")
        };
        return Err(r.fail(12, reason));
    }
    let rec = r.u32("the record size")? as usize;
    if rec != std::mem::size_of::<ParticleRecord>() {
        return Err(r.fail(
            16,
            format!(
                "particle records of {rec} bytes; this build's are {} bytes",
                std::mem::size_of::<ParticleRecord>()
            ),
        ));
    }
    r.u32("the reserved word")?;
    let step = r.u64("the step number")?;
    let time = r.f64("the time")?;
    let t_start = r.f64("the start time")?;
    let dt = r.f64("the base step")?;
    let cosmic = CosmicEnergy {
        integral: r.f64("the Layzer-Irvine integral")?,
        a_prev: r.f64("the previous expansion factor")?,
        u_prev: r.f64("the previous potential energy")?,
        thermal_from_work: r.f64("the thermal energy from the work")?,
    };
    let n_ranks = r.u64("the number of ranks")?;
    let n = r.u64("the number of particles")?;
    let text_len = r.u64("the parameter text length")?;
    // Every length must fit the file before anything is allocated for it.
    let len = bytes.len() as u64;
    let need = (FIXED_HEADER as u64)
        .checked_add(n_ranks.saturating_mul(8))
        .and_then(|x| x.checked_add(text_len))
        .and_then(|x| x.checked_next_multiple_of(8))
        .and_then(|x| x.checked_add(n.checked_mul(rec as u64)?))
        .and_then(|x| x.checked_add(8));
    match need {
        Some(need) if need == len => {}
        Some(need) if need > len => {
            let records_at = (FIXED_HEADER as u64 + 8 * n_ranks + text_len).div_ceil(8) * 8;
            let inside = if len < FIXED_HEADER as u64 + 8 * n_ranks {
                "the per-rank particle counts".to_string()
            } else if len < FIXED_HEADER as u64 + 8 * n_ranks + text_len {
                "the parameter text".to_string()
            } else if len < records_at + n * rec as u64 {
                format!(
                    "particle record {} of {n}",
                    (len.saturating_sub(records_at)) / rec as u64
                )
            } else {
                "the checksum".to_string()
            };
            return Err(r.fail(
                bytes.len(),
                format!(
                    "truncated: the file ends at byte offset {len} inside {inside}; \
                     its header needs {need} bytes"
                ),
            ));
        }
        Some(need) => {
            return Err(r.fail(
                need as usize,
                format!(
                    "{} unexplained bytes after the checksum at offset {}",
                    len - need,
                    need - 8
                ),
            ));
        }
        None => {
            return Err(r.fail(
                88,
                format!("impossible sizes: {n_ranks} ranks, {n} particles, {text_len} bytes of parameters"),
            ));
        }
    }
    let body = bytes.len() - 8;
    let stored = u64::from_ne_bytes(bytes[body..].try_into().expect("8 bytes"));
    let computed = checksum(&bytes[..body]);
    if stored != computed {
        return Err(r.fail(
            body,
            format!(
                "checksum mismatch (stored {stored:#018x}, computed {computed:#018x}): \
                 the file is damaged"
            ),
        ));
    }
    let mut rank_counts = Vec::with_capacity(n_ranks as usize);
    for k in 0..n_ranks {
        rank_counts.push(r.u64(&format!("the particle count of rank {k}"))?);
    }
    if rank_counts.iter().try_fold(0u64, |s, &c| s.checked_add(c)) != Some(n) {
        return Err(r.fail(
            FIXED_HEADER,
            format!("the per-rank counts {rank_counts:?} do not add up to {n} particles"),
        ));
    }
    let text_at = r.at;
    let text = r.take(text_len as usize, "the parameter text")?;
    let text = std::str::from_utf8(text).map_err(|e| {
        r.fail(
            text_at + e.valid_up_to(),
            "the parameter text is not UTF-8".into(),
        )
    })?;
    let (params, _) = Params::from_toml_str(text, "the checkpoint's parameters")
        .map_err(|e| r.fail(text_at, format!("parameters: {e}")))?;
    r.at = r.at.div_ceil(8) * 8;
    let records_at = r.at;
    let raw = r.take(n as usize * rec, "the particle records")?;
    let records: Vec<ParticleRecord> = raw
        .chunks_exact(rec)
        .map(bytemuck::pod_read_unaligned)
        .collect();
    for (i, p) in records.iter().enumerate() {
        let at = records_at + i * rec;
        if Kind::from_code(p.kind).is_none() {
            return Err(r.fail(
                at + std::mem::offset_of!(ParticleRecord, kind),
                format!(
                    "particle record {i} (id {}): kind code {} is not 0, 1 or 2",
                    p.id, p.kind
                ),
            ));
        }
        if p.rung > params.run.max_rung {
            return Err(r.fail(
                at + std::mem::offset_of!(ParticleRecord, rung),
                format!(
                    "particle record {i} (id {}): rung {} beyond max_rung {}",
                    p.id, p.rung, params.run.max_rung
                ),
            ));
        }
        let finite = p
            .pos
            .iter()
            .chain(&p.vel)
            .chain(&p.acc)
            .all(|v| v.is_finite())
            && p.mass.is_finite()
            && p.mass > 0.0
            && p.eps.is_finite()
            && p.eps >= 0.0;
        if !finite {
            return Err(r.fail(
                at,
                format!(
                    "particle record {i} (id {}): position, velocity, acceleration, mass or \
                     softening is not finite (or mass <= 0, softening < 0)",
                    p.id
                ),
            ));
        }
    }
    // The rest of the store's invariants (gas fields finite and
    // non-negative, potentials finite, ids unique): a damaged file whose
    // checksum still holds must not carry a NaN into a run.
    if let Err(e) = Particles::from_records(&records).validate() {
        return Err(r.fail(records_at, format!("particle records: {e}")));
    }
    for (what, v, at) in [
        ("time", time, 32),
        ("start time", t_start, 40),
        ("base step", dt, 48),
    ] {
        if !v.is_finite() {
            return Err(r.fail(at, format!("the {what} {v} is not finite")));
        }
    }
    if dt <= 0.0 {
        return Err(r.fail(48, format!("the base step {dt} is not positive")));
    }
    Ok(Checkpoint {
        params,
        step,
        time,
        t_start,
        dt,
        cosmic,
        rank_counts,
        records,
    })
}

/// The first difference, bit for bit, between the states of two
/// checkpoints, or `None` when they are identical: the step, the times,
/// the Layzer–Irvine state, the per-rank counts and every field of every
/// particle record (compared as bits, so `-0.0` differs from `0.0` and a
/// NaN equals only the same NaN). The parameters are not compared: a
/// restart edits them (more steps, another output name) without changing
/// the physics.
///
/// This is what "a restart continues bit for bit" and "MPI ranks give the
/// threads backend's bits" mean; the message names the particle (record
/// index and id), the field and both values.
pub fn state_difference(a: &Checkpoint, b: &Checkpoint) -> Option<String> {
    if a.step != b.step {
        return Some(format!("step {} against {}", a.step, b.step));
    }
    let header = [
        ("time", a.time, b.time),
        ("start time", a.t_start, b.t_start),
        ("base step", a.dt, b.dt),
        (
            "Layzer-Irvine integral",
            a.cosmic.integral,
            b.cosmic.integral,
        ),
        (
            "previous expansion factor",
            a.cosmic.a_prev,
            b.cosmic.a_prev,
        ),
        (
            "previous potential energy",
            a.cosmic.u_prev,
            b.cosmic.u_prev,
        ),
        (
            "thermal energy from the work",
            a.cosmic.thermal_from_work,
            b.cosmic.thermal_from_work,
        ),
    ];
    for (what, x, y) in header {
        if x.to_bits() != y.to_bits() {
            return Some(format!("step {}: {what} {x:e} against {y:e}", a.step));
        }
    }
    if a.rank_counts != b.rank_counts {
        return Some(format!(
            "step {}: particles per rank {:?} against {:?}",
            a.step, a.rank_counts, b.rank_counts
        ));
    }
    if a.records.len() != b.records.len() {
        return Some(format!(
            "step {}: {} particles against {}",
            a.step,
            a.records.len(),
            b.records.len()
        ));
    }
    for (i, (x, y)) in a.records.iter().zip(&b.records).enumerate() {
        if bytemuck::bytes_of(x) == bytemuck::bytes_of(y) {
            continue;
        }
        let fields = |r: &ParticleRecord| -> Vec<(&'static str, u64)> {
            let mut f = Vec::with_capacity(32);
            for (name, v) in [
                ("pos", r.pos),
                ("vel", r.vel),
                ("acc", r.acc),
                ("vel_pred", r.vel_pred),
            ] {
                f.extend(v.iter().map(|c| (name, c.to_bits())));
            }
            f.extend([
                ("pot", r.pot.to_bits()),
                ("mass", r.mass.to_bits()),
                ("eps", r.eps.to_bits()),
                ("work", r.work.to_bits()),
                ("u", r.u.to_bits()),
                ("rho", r.rho.to_bits()),
                ("h", r.h.to_bits()),
                ("pressure", r.pressure.to_bits()),
                ("sound_speed", r.sound_speed.to_bits()),
                ("du_dt", r.du_dt.to_bits()),
                ("du_dt_work", r.du_dt_work.to_bits()),
                ("metals", r.metals.to_bits()),
                ("dmetals_dt", r.dmetals_dt.to_bits()),
                ("u_pred", r.u_pred.to_bits()),
                ("dt_gas", r.dt_gas.to_bits()),
            ]);
            f.extend(r.ions.iter().map(|c| ("ions", c.to_bits())));
            f
        };
        let (fx, fy) = (fields(x), fields(y));
        let what = match fx.iter().zip(&fy).position(|(p, q)| p.1 != q.1) {
            Some(k) => {
                let (name, bx) = fx[k];
                let by = fy[k].1;
                // Vector fields are three (ions five) in a row: name the
                // component.
                let comp = fx[..k].iter().filter(|f| f.0 == name).count();
                let field = if fx.iter().filter(|f| f.0 == name).count() > 1 {
                    format!("{name}[{comp}]")
                } else {
                    name.to_string()
                };
                format!(
                    "{field} {:e} against {:e} ({} ulp apart)",
                    f64::from_bits(bx),
                    f64::from_bits(by),
                    (bx as i64).wrapping_sub(by as i64).unsigned_abs()
                )
            }
            None => format!(
                "id {} / kind {} / rung {} against {} / {} / {}",
                x.id, x.kind, x.rung, y.id, y.kind, y.rung
            ),
        };
        return Some(format!(
            "step {}: particle record {i} (id {}): {what}",
            a.step, x.id
        ));
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use benzine_particles::plummer::plummer;

    fn sample() -> Checkpoint {
        let mut params = Params::default();
        params.run.dt = 0.1 + 0.2; // not a short decimal: tests the round trip
        params.gravity.softening = Some(1.0 / 3.0);
        params.cosmology.comoving = true;
        params.cosmology.hubble0 = crate::cosmology::BOX_UNITS_HUBBLE0;
        params.cosmology.redshift_final = Some(0.0);
        params.run.input = Some(PathBuf::from("ics/box.std"));
        let mut p = plummer(50, 1.0, 1.0, 0.01, 3);
        p.rung[7] = benzine_particles::Rung(3);
        Checkpoint {
            params,
            step: 12,
            time: 1.25,
            t_start: 0.0,
            dt: 0.3,
            cosmic: CosmicEnergy {
                integral: -0.5,
                a_prev: 0.25,
                u_prev: -1.0,
                thermal_from_work: 0.125,
            },
            rank_counts: vec![20, 30],
            records: p.to_records(),
        }
    }

    #[test]
    fn round_trip_is_exact() {
        let c = sample();
        let bytes = encode(&c);
        let back = decode(Path::new("x.chk"), &bytes).unwrap();
        assert_eq!(back, c);
    }

    #[test]
    fn every_truncation_is_an_error_with_an_offset() {
        let bytes = encode(&sample());
        // Every cut in the header and parameter text, then a stride through
        // the records: each must name the file and the offset where the
        // file ends.
        let cuts: Vec<usize> = (0..600).chain((600..bytes.len()).step_by(97)).collect();
        for cut in cuts {
            let e = decode(Path::new("run.chk"), &bytes[..cut]).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("run.chk"), "{msg}");
            assert!(
                msg.contains(&format!("byte offset {cut}")),
                "cut {cut}: {msg}"
            );
            assert!(msg.contains("truncated"), "cut {cut}: {msg}");
        }
    }

    #[test]
    fn any_flipped_byte_is_caught() {
        let bytes = encode(&sample());
        for at in (0..bytes.len()).step_by(13) {
            let mut b = bytes.clone();
            b[at] ^= 0x10;
            assert!(
                decode(Path::new("c.chk"), &b).is_err(),
                "flip at {at} passed"
            );
        }
        let mut b = bytes.clone();
        b.push(0);
        assert!(
            decode(Path::new("c.chk"), &b)
                .unwrap_err()
                .to_string()
                .contains("unexplained")
        );
        let e = decode(Path::new("c.chk"), b"GARBAGE!and more bytes here").unwrap_err();
        assert!(e.to_string().contains("not a benzine checkpoint"));
    }

    #[test]
    fn a_consistent_file_with_a_broken_store_is_refused() {
        // Checksums right (encode writes them), contents wrong: the
        // decoder's own checks pass, the store's do not.
        let mut dup = sample();
        dup.records[9].id = dup.records[4].id;
        let mut nan_pot = sample();
        nan_pot.records[11].pot = f64::NAN;
        let mut gas = sample();
        gas.records[2].kind = Kind::Gas as u8;
        gas.records[2].u = -1.0;
        for (c, want) in [
            (dup, "share id"),
            (nan_pot, "potential"),
            (gas, "internal energy"),
        ] {
            let e = decode(Path::new("bad.chk"), &encode(&c)).unwrap_err();
            let msg = e.to_string();
            assert!(msg.contains("bad.chk") && msg.contains(want), "{msg}");
        }
    }

    #[test]
    fn state_difference_sees_one_ulp_of_one_velocity() {
        let a = sample();
        assert_eq!(state_difference(&a, &a.clone()), None);
        // Parameters are not the state.
        let mut b = a.clone();
        b.params.run.n_steps += 10;
        assert_eq!(state_difference(&a, &b), None);
        let mut b = a.clone();
        let v = &mut b.records[17].vel[1];
        *v = f64::from_bits(v.to_bits() + 1);
        let msg = state_difference(&a, &b).expect("one ulp of one velocity missed");
        assert!(
            msg.contains("record 17") && msg.contains("vel[1]") && msg.contains("1 ulp"),
            "{msg}"
        );
        // Through the file: encoded, decoded, compared.
        let back = decode(Path::new("b.chk"), &encode(&b)).unwrap();
        assert!(state_difference(&a, &back).is_some());
        // Bits, not values: -0.0 is not 0.0.
        let mut c = a.clone();
        c.records[3].du_dt = -0.0;
        assert!(state_difference(&a, &c).unwrap().contains("du_dt"));
        let mut c = a.clone();
        c.time = f64::from_bits(c.time.to_bits() - 1);
        assert!(state_difference(&a, &c).unwrap().contains("time"));
    }
}
