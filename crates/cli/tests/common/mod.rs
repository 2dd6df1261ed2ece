//! Helpers shared by the CLI's integration tests.

use std::path::PathBuf;

/// A file of the reference data in `../shared/reference` beside the repo
/// root, or `None` (with a loud message) when the data is absent.
pub fn reference(rel: &str) -> Option<PathBuf> {
    let p = PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("../../../shared/reference")
        .join(rel);
    if p.exists() {
        Some(p)
    } else {
        eprintln!("SKIPPED: reference data {} not found", p.display());
        None
    }
}

/// A fresh, empty scratch folder for test `name` of binary `binary`.
pub fn scratch(binary: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-{binary}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
