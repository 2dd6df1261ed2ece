//! HDF5 snapshots in the GADGET/SWIFT layout, and GADGET-format HDF5
//! initial conditions as MUSIC, monofonIC and N-GenIC write them.
//!
//! # benzine's snapshots ([`write_hdf5_snapshot`], [`read_hdf5_snapshot`])
//!
//! - `/Header`: GADGET's attributes (`NumPart_ThisFile`, `NumPart_Total`
//!   with `NumPart_Total_HighWord` holding the high 32 bits, `MassTable`
//!   all zero because every particle's mass is in `Masses`, `Time`,
//!   `Redshift`, `BoxSize`, `Omega0`, `OmegaLambda`, `HubbleParam`,
//!   `NumFilesPerSnapshot` = 1, `Flag_*`), plus `Code = "benzine"` (which
//!   tells [`read_hdf5_input`] the file is in code units; a fixed-length
//!   ASCII string as GADGET-4 and SWIFT write it, which yt's GADGET-HDF5
//!   frontend can decode) and `Comoving`.
//! - `/PartType0` gas, `/PartType1` dark matter, `/PartType4` stars (a
//!   group only for a kind that has particles), each with `Coordinates`,
//!   `Velocities`, `Masses`, `ParticleIDs`, `Potential`, `Acceleration`,
//!   `Softenings`; gas also `InternalEnergy`, `Density`,
//!   `SmoothingLength`, `Metallicity`, `Temperature`, `Pressure`; stars
//!   `Metallicity` and `StellarFormationTime` when given.
//! - Every value is stored as float64 (ids as uint64) in **code units**,
//!   exactly as the store holds it: nothing is rounded, so a Tipsy file
//!   converted to HDF5 and back is the same file bit for bit. Positions
//!   are comoving in cosmological runs, velocities are dx/dt (the Tipsy
//!   convention), the potential is the comoving one, `Time` is the
//!   expansion factor a in comoving runs and the code time otherwise.
//! - Units as SWIFT writes them: `/Units` holds `Unit mass in cgs (U_M)`,
//!   `Unit length in cgs (U_L)`, `Unit time in cgs (U_t)`, `Unit current
//!   in cgs (U_I)`, `Unit temperature in cgs (U_T)`; every dataset has
//!   `U_M exponent`, `U_L exponent`, `U_t exponent`, `U_I exponent`,
//!   `U_T exponent`, `h-scale exponent` (0: no value carries h),
//!   `a-scale exponent` (physical = stored * a^exponent * factor),
//!   `Conversion factor to CGS (not including cosmological corrections)`,
//!   `Conversion factor to physical CGS (including cosmological
//!   corrections)`, `Expression for physical CGS units` and
//!   `Description`. The same under GADGET's and EAGLE's names, for
//!   pynbody's GADGET-HDF5 reader: `/Units` also holds `UnitMass_in_g`,
//!   `UnitLength_in_cm`, `UnitTime_in_s`, `UnitVelocity_in_cm_per_s`, and
//!   every dataset `CGSConversionFactor`, `aexp-scale-exponent`,
//!   `h-scale-exponent` and `VarDescription` (`U_M^1 U_L^-3 [g cm^-3]`,
//!   `U_T` being time there). Without a unit system ([`Hdf5WriteOptions::units`]
//!   `None`) the exponents and descriptions are written but no `/Units`
//!   group and no conversion factors, rather than a made-up unit.
//! - `/Parameters`: one string attribute per run parameter, as given.
//! - Datasets are chunked (65536 rows) and gzip-compressed with the shuffle
//!   filter when [`Hdf5WriteOptions::compression`] is 1 to 9; 0 writes them
//!   contiguous and uncompressed.
//! - The file is written under a temporary name in the same folder and
//!   renamed when complete.
//! - A snapshot is one file, or a set of files `NAME.0.hdf5 ...
//!   NAME.{N-1}.hdf5` as GADGET writes it ([`write_hdf5_snapshot_part`],
//!   one per MPI rank under `run.snapshot_files = "per_rank"`): every file
//!   has the whole header, `NumFilesPerSnapshot` = N, its own
//!   `NumPart_ThisFile` and the set's `NumPart_Total`. [`read_hdf5_snapshot`]
//!   reads a set whole, given any file of it or the base name (`NAME.hdf5`
//!   or `NAME`, see [`resolve_hdf5_path`]), checks that every file is there
//!   and agrees with the first (header, totals), and returns the particles
//!   as the one-file snapshot of the same store holds them: each kind in id
//!   order. Parallel HDF5 is not used: Debian's serial libhdf5 is what CI
//!   links (see docs/io.md).
//!
//! # GADGET initial conditions ([`read_gadget_ic`])
//!
//! The conventions of GADGET-2's HDF5 ICs (Springel 2005, the GADGET-2 user
//! guide; MUSIC, monofonIC and N-GenIC follow them): positions comoving
//! kpc/h, `Velocities` in km/s such that the peculiar velocity is
//! `sqrt(a) * Velocities`, masses in 1e10 Msun/h (from `MassTable` when a
//! type's entry is non-zero, else per particle from `Masses`), the internal
//! energy of gas in (km/s)^2, `Time` = a. Types 0 gas, 4 stars, 1, 2, 3
//! and 5 dark matter (MUSIC puts coarse zoom particles in 2 and 5). A set
//! of files `ic.0.hdf5 ... ic.N-1.hdf5` is read whole when the file given
//! is `ic.0.hdf5` (or any `ic.K.hdf5`) with `NumFilesPerSnapshot = N`.
//!
//! Conversion to benzine's code units ([`Units`], lengths comoving):
//! `x = X / h / L_kpc`, `m = M * 1e10 / h / M_sun` (the solar mass taken as
//! the code's, so no gram value enters), `dx/dt = V * 1e5 * sqrt(a) / (a *
//! v_unit)` (the comoving coordinate velocity is the peculiar velocity over
//! a), `u = U * 1e10 / v_unit^2`, with `v_unit` the code velocity in cm/s.
//! Each conversion is described in [`GadgetIc::log`].

use std::path::Path;

use benzine_particles::Particles;

use crate::IoError;
use crate::tipsy::{StarFields, TemperatureUnits};
use crate::units::Units;

#[cfg(feature = "hdf5")]
mod imp;

/// Whether this build reads and writes HDF5 (the `hdf5` cargo feature).
pub const ENABLED: bool = cfg!(feature = "hdf5");

/// The header of a benzine HDF5 snapshot.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SnapshotHeader {
    /// Expansion factor a in comoving runs, code time otherwise (GADGET's
    /// `Time`, Tipsy's header time).
    pub time: f64,
    /// Whether the run is comoving (then `time` is a, positions comoving).
    pub comoving: bool,
    /// Periodic box side, code length (comoving); 0 for open boundaries.
    pub box_size: f64,
    /// Matter density parameter.
    pub omega0: f64,
    /// Cosmological-constant density parameter.
    pub omega_lambda: f64,
    /// H0 / (100 km/s/Mpc); 0 when unknown (no unit system, or not
    /// cosmological).
    pub hubble_param: f64,
}

/// Options of [`write_hdf5_snapshot`].
#[derive(Clone, Copy, Debug, Default)]
pub struct Hdf5WriteOptions<'a> {
    /// The code units in cgs, for the unit attributes; `None`: no unit
    /// system (exponents only, see the module docs).
    pub units: Option<Units>,
    /// Internal energy to temperature, for the gas `Temperature` dataset.
    pub temperature: TemperatureUnits,
    /// gzip level 1 to 9 on chunked datasets; 0: contiguous, uncompressed.
    pub compression: u8,
    /// The run's parameters, `(key, value)`, written to `/Parameters`.
    pub parameters: &'a [(String, String)],
    /// Stars' metals and formation times, indexed like the store.
    pub stars: Option<&'a StarFields>,
    /// Gas temperatures (K), indexed like the store, for the `Temperature`
    /// dataset instead of `temperature`'s conversion of `u` (a cooling
    /// run's, from its ionisation state).
    pub gas_temperature: Option<&'a [f64]>,
    /// Gas ionisation fractions n_HI/n_H, n_HeI/n_He, n_HeII/n_He, indexed
    /// like the store: datasets `HI`, `HeI`, `HeII` (a cooling run with
    /// `gas.ion_output`).
    pub ion_fractions: Option<[&'a [f64]; 3]>,
}

/// A benzine HDF5 snapshot read by [`read_hdf5_snapshot`].
#[derive(Clone, Debug, PartialEq)]
pub struct Hdf5Snapshot {
    /// The header.
    pub header: SnapshotHeader,
    /// The particles, in file order (gas, dark, stars), with the file's ids.
    pub particles: Particles,
    /// Stars' metals and formation times, present when the file has stars.
    pub stars: Option<StarFields>,
    /// The unit system the file declares, if any.
    pub units: Option<Units>,
    /// `/Parameters`, as written.
    pub parameters: Vec<(String, String)>,
}

/// Options of [`read_gadget_ic`]: the code's units and what the file
/// cannot say.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GadgetIcOptions {
    /// The code units (lengths comoving) to convert to.
    pub units: Units,
    /// The code mass unit in solar masses (GASOLINE `dMsolUnit`): masses
    /// convert through Msun, not grams.
    pub msol_unit: f64,
    /// The code length unit in kpc (GASOLINE `dKpcUnit`).
    pub kpc_unit: f64,
    /// Softening given to every particle, code length (comoving); GADGET
    /// ICs carry none. `None`: 0 (set `gravity.softening`).
    pub softening: Option<f64>,
}

/// GADGET initial conditions in code units, read by [`read_gadget_ic`].
#[derive(Clone, Debug, PartialEq)]
pub struct GadgetIc {
    /// The expansion factor a (`Time`).
    pub a: f64,
    /// h (`HubbleParam`).
    pub hubble_param: f64,
    /// The periodic box side, code length (comoving); 0 if none.
    pub box_size: f64,
    /// The particles in code units: comoving positions, velocities dx/dt
    /// (comoving x), file order (gas, dark types 1, 2, 3, 5, stars), the
    /// file's ids.
    pub particles: Particles,
    /// The files read and the conversions applied, one line each.
    pub log: Vec<String>,
}

/// What [`read_hdf5_input`] found.
#[derive(Clone, Debug, PartialEq)]
pub enum Hdf5Input {
    /// A benzine snapshot (code units already).
    Snapshot(Hdf5Snapshot),
    /// GADGET initial conditions, converted.
    Gadget(GadgetIc),
}

/// One file of a multi-file snapshot set (GADGET's `NumFilesPerSnapshot`
/// files), for [`write_hdf5_snapshot_part`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct FilePart {
    /// This file's index K in the set (its name is `NAME.K.hdf5`, see
    /// [`set_file_name`]).
    pub index: usize,
    /// The number of files in the set (`NumFilesPerSnapshot`).
    pub files: usize,
    /// The particles of the whole set by GADGET type (`NumPart_Total`):
    /// gas 0, dark matter 1, stars 4.
    pub total: [u64; 6],
}

/// The name of file `k` of the set whose base name is `path`: `NAME.hdf5`
/// (or `.h5`) gives `NAME.k.hdf5`, any other name `path.k.hdf5`.
pub fn set_file_name(path: impl AsRef<Path>, k: usize) -> std::path::PathBuf {
    let path = path.as_ref();
    let ext = path.extension().and_then(|e| e.to_str());
    match (ext, path.file_stem().and_then(|s| s.to_str())) {
        (Some(e), Some(stem)) if e.eq_ignore_ascii_case("hdf5") || e.eq_ignore_ascii_case("h5") => {
            path.with_file_name(format!("{stem}.{k}.{e}"))
        }
        _ => {
            let mut s = path.as_os_str().to_owned();
            s.push(format!(".{k}.hdf5"));
            std::path::PathBuf::from(s)
        }
    }
}

/// The file to open for `path`: `path` itself when it exists, else the
/// first file of the set it is the base name of ([`set_file_name`]`(path,
/// 0)`) when that exists, else `path` (whose reader then reports it
/// missing).
pub fn resolve_hdf5_path(path: impl AsRef<Path>) -> std::path::PathBuf {
    let path = path.as_ref();
    if path.exists() {
        return path.to_path_buf();
    }
    let first = set_file_name(path, 0);
    if first.exists() {
        first
    } else {
        path.to_path_buf()
    }
}

/// Whether `path` (or, when it does not exist, the first file of the set
/// it is the base name of: [`resolve_hdf5_path`]) starts with the HDF5
/// signature, at byte 0 or at a user block offset (512, 1024, 2048, ...
/// bytes), as the HDF5 library looks for it. Unreadable files are "not
/// HDF5": the reader that follows reports why.
pub fn is_hdf5(path: impl AsRef<Path>) -> bool {
    use std::io::{Read, Seek, SeekFrom};
    const SIGNATURE: [u8; 8] = [0x89, b'H', b'D', b'F', b'\r', b'\n', 0x1a, b'\n'];
    let Ok(mut f) = std::fs::File::open(resolve_hdf5_path(path)) else {
        return false;
    };
    let len = f.metadata().map(|m| m.len()).unwrap_or(0);
    let mut offset = 0u64;
    while offset + 8 <= len {
        let mut b = [0u8; 8];
        if f.seek(SeekFrom::Start(offset)).is_err() || f.read_exact(&mut b).is_err() {
            return false;
        }
        if b == SIGNATURE {
            return true;
        }
        offset = if offset == 0 { 512 } else { offset * 2 };
    }
    false
}

/// Write `particles` to `path` as a benzine HDF5 snapshot (see the
/// [module docs](self)): grouped gas, dark, stars, each in store order.
/// The store is validated first; the file appears under `path` only when
/// complete. Without the `hdf5` feature: [`IoError::Hdf5Disabled`].
pub fn write_hdf5_snapshot(
    path: impl AsRef<Path>,
    header: &SnapshotHeader,
    particles: &Particles,
    opts: &Hdf5WriteOptions<'_>,
) -> Result<(), IoError> {
    #[cfg(feature = "hdf5")]
    return imp::write_hdf5_snapshot(path.as_ref(), header, particles, opts);
    #[cfg(not(feature = "hdf5"))]
    {
        let _ = (header, particles, opts);
        Err(disabled(path.as_ref()))
    }
}

/// Write `particles` to `path` as file `part.index` of a set of
/// `part.files` (see the [module docs](self)): as [`write_hdf5_snapshot`],
/// with `NumFilesPerSnapshot` = `part.files` and `NumPart_Total` =
/// `part.total`, which must hold at least this file's particles. The
/// caller names the file ([`set_file_name`]). Without the `hdf5` feature:
/// [`IoError::Hdf5Disabled`].
pub fn write_hdf5_snapshot_part(
    path: impl AsRef<Path>,
    header: &SnapshotHeader,
    particles: &Particles,
    opts: &Hdf5WriteOptions<'_>,
    part: &FilePart,
) -> Result<(), IoError> {
    #[cfg(feature = "hdf5")]
    return imp::write_hdf5_snapshot_part(path.as_ref(), header, particles, opts, part);
    #[cfg(not(feature = "hdf5"))]
    {
        let _ = (header, particles, opts, part);
        Err(disabled(path.as_ref()))
    }
}

/// Read a benzine HDF5 snapshot (written by [`write_hdf5_snapshot`]) into
/// a store, in file order (gas, dark, stars), with the file's ids, the
/// values bit for bit as written. A multi-file set (given by any of its
/// files or its base name, see the [module docs](self)) is read whole,
/// each kind in id order, as the one-file snapshot of the same particles.
///
/// The store is built as [`read_tipsy`](crate::tipsy::read_tipsy) builds
/// it from the same values: the predicted u and v equal u and v, the
/// acceleration, pressure and rungs start at zero (they are recomputed by
/// the first force calculation, as for a Tipsy input; `Acceleration` and
/// `Pressure` are in the file for analysis only). A file that is not
/// benzine's (no `/Header` attribute `Code = "benzine"`) is an error: see
/// [`read_hdf5_input`] for GADGET initial conditions. Without the `hdf5`
/// feature: [`IoError::Hdf5Disabled`].
pub fn read_hdf5_snapshot(path: impl AsRef<Path>) -> Result<Hdf5Snapshot, IoError> {
    #[cfg(feature = "hdf5")]
    return imp::read_hdf5_snapshot(path.as_ref());
    #[cfg(not(feature = "hdf5"))]
    Err(disabled(path.as_ref()))
}

/// Read GADGET-format HDF5 initial conditions (one file, or the set its
/// `NumFilesPerSnapshot` names) and convert them to code units (see the
/// [module docs](self) for the conventions and formulas). Without the
/// `hdf5` feature: [`IoError::Hdf5Disabled`].
pub fn read_gadget_ic(path: impl AsRef<Path>, opts: &GadgetIcOptions) -> Result<GadgetIc, IoError> {
    #[cfg(feature = "hdf5")]
    return imp::read_gadget_ic(path.as_ref(), opts);
    #[cfg(not(feature = "hdf5"))]
    {
        let _ = opts;
        Err(disabled(path.as_ref()))
    }
}

/// Read an HDF5 input: a benzine snapshot (its `/Header` says `Code =
/// "benzine"`) as it is, anything else as GADGET initial conditions with
/// `opts` (`None`: an error, the conversion needs the unit system).
/// Without the `hdf5` feature: [`IoError::Hdf5Disabled`].
pub fn read_hdf5_input(
    path: impl AsRef<Path>,
    opts: Option<&GadgetIcOptions>,
) -> Result<Hdf5Input, IoError> {
    #[cfg(feature = "hdf5")]
    return imp::read_hdf5_input(path.as_ref(), opts);
    #[cfg(not(feature = "hdf5"))]
    {
        let _ = opts;
        Err(disabled(path.as_ref()))
    }
}

#[cfg(not(feature = "hdf5"))]
fn disabled(path: &Path) -> IoError {
    IoError::Hdf5Disabled {
        path: path.to_path_buf(),
    }
}

#[cfg(all(test, not(feature = "hdf5")))]
mod tests {
    use super::*;

    /// Without the feature every entry point says so, naming the file.
    #[test]
    fn without_the_feature_every_call_is_a_clear_error() {
        let p = Particles::new();
        let h = SnapshotHeader {
            time: 0.0,
            comoving: false,
            box_size: 0.0,
            omega0: 0.0,
            omega_lambda: 0.0,
            hubble_param: 0.0,
        };
        let e = write_hdf5_snapshot("x.hdf5", &h, &p, &Hdf5WriteOptions::default()).unwrap_err();
        assert!(matches!(e, IoError::Hdf5Disabled { .. }));
        assert!(e.to_string().contains("x.hdf5") && e.to_string().contains("--features"));
        assert!(matches!(
            read_hdf5_snapshot("y.hdf5"),
            Err(IoError::Hdf5Disabled { .. })
        ));
        const { assert!(!ENABLED) };
    }
}
