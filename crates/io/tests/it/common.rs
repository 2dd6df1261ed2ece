//! Helpers shared by the integration tests.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicU64, Ordering};

/// The reference data directory, relative to this crate.
pub fn reference_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../../shared/reference")
}

/// The reference file `rel`, or `None` (with a note on stderr) when the
/// reference directory is absent. A missing file inside a present
/// directory is a failure, not a skip.
pub fn reference(rel: &str) -> Option<PathBuf> {
    let dir = reference_dir();
    if !dir.is_dir() {
        eprintln!(
            "SKIPPED: reference data directory {} is absent; cannot test {rel}",
            dir.display()
        );
        return None;
    }
    let f = dir.join(rel);
    assert!(f.is_file(), "reference file {} is missing", f.display());
    Some(f)
}

static SCRATCH: AtomicU64 = AtomicU64::new(0);

/// A fresh directory under the system temp dir, removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        let n = SCRATCH.fetch_add(1, Ordering::Relaxed);
        let d =
            std::env::temp_dir().join(format!("benzine-io-it-{}-{name}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }

    /// The names of the files in the directory, sorted.
    pub fn listing(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The big-endian f32 at byte `offset` of `b`, decoded by hand.
pub fn be_f32(b: &[u8], offset: usize) -> f64 {
    f64::from(f32::from_be_bytes(
        b[offset..offset + 4].try_into().unwrap(),
    ))
}

/// The big-endian i32 at byte `offset` of `b`.
pub fn be_i32(b: &[u8], offset: usize) -> i32 {
    i32::from_be_bytes(b[offset..offset + 4].try_into().unwrap())
}
