//! File formats of benzine, converting to and from the particle store
//! [`benzine_particles::Particles`].
//!
//! - [`tipsy`]: Tipsy binary snapshots ("standard" big-endian XDR as
//!   GASOLINE, ChaNGa and pynbody use it, and the little-endian "native"
//!   variant), checked value by value on read.
//! - [`tipsy_array`]: Tipsy ASCII per-particle arrays (`.acc`, `.pot`,
//!   `.den`, ...), scalar and vector, in both vector layouts.
//! - [`gadget_hdf5`]: HDF5 snapshots in the GADGET/SWIFT layout, and
//!   GADGET-format HDF5 initial conditions (MUSIC, monofonIC, N-GenIC).
//!   Needs the cargo feature `hdf5` (and the system HDF5 library); without
//!   it the functions exist and return [`IoError::Hdf5Disabled`].
//! - [`units`]: GASOLINE's unit system (`dMsolUnit`, `dKpcUnit`, G = 1)
//!   in cgs.
//!
//! Every writer goes through a temporary name in the target's directory
//! and a rename, so no half-written file ever has the real name. Every
//! error is an [`IoError`] naming the file, and where it applies the
//! particle, field, byte offset or line.
//!
//! ```
//! use benzine_io::tipsy::{read_tipsy, write_tipsy, Endian, TipsyReadOptions, TipsyWriteOptions};
//! use benzine_particles::{Kind, Particles};
//!
//! let dir = std::env::temp_dir().join(format!("benzine-io-doc-{}", std::process::id()));
//! std::fs::create_dir_all(&dir)?;
//! let file = dir.join("two.std");
//!
//! let mut p = Particles::new();
//! p.push(Kind::Dark, 0, [0.25, 0.0, 0.0], [0.0; 3], 1.0, 0.01);
//! p.push(Kind::Dark, 1, [-0.25, 0.0, 0.0], [0.0; 3], 1.0, 0.01);
//! write_tipsy(&file, 1.0, &p, &TipsyWriteOptions::default())?;
//!
//! let snap = read_tipsy(&file, &TipsyReadOptions::default())?;
//! assert_eq!(snap.endian, Endian::Big);
//! assert_eq!(snap.particles.pos[1], [-0.25, 0.0, 0.0]);
//! // Tipsy stores 32-bit floats: 0.01 comes back rounded to f32.
//! assert_eq!(snap.particles.eps[0], f64::from(0.01f32));
//! std::fs::remove_dir_all(&dir)?;
//! # Ok::<(), Box<dyn std::error::Error>>(())
//! ```

#![warn(missing_docs)]

mod atomic;
mod error;
pub mod gadget_hdf5;
pub mod tipsy;
pub mod tipsy_array;
pub mod units;

/// The HDF5 bindings this crate uses (`hdf5-metno`), for tests and tools
/// that write HDF5 files of their own (GADGET initial conditions, broken
/// files) with the very library version benzine reads them with.
#[cfg(feature = "hdf5")]
pub use ::hdf5;

pub use error::IoError;

/// Write `bytes` to `path` atomically: under a temporary name in the
/// target's directory, synced, then renamed over `path` (see the crate
/// docs), for other crates' outputs (tables, images) held in memory.
pub fn write_file_atomically(path: &std::path::Path, bytes: &[u8]) -> Result<(), IoError> {
    use std::io::Write;
    atomic::write_atomically(path, |w| {
        w.write_all(bytes).map_err(|e| IoError::io(path, e))
    })
}
