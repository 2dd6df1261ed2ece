//! Helpers shared by the CLI's integration tests.

use std::path::PathBuf;

/// A file of the reference data in `../shared/reference` beside the repo
/// root, or `None` when the data is absent outside CI (the skip is
/// recorded; under CI a missing file fails the test): see
/// [`benzine_testdata`].
pub fn reference(rel: &str) -> Option<PathBuf> {
    benzine_testdata::reference(rel)
}

/// A fresh, empty scratch folder for test `name` of binary `binary`.
pub fn scratch(binary: &str, name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-{binary}-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}
