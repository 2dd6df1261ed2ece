//! Where benzine's tests find the peer reference data (GASOLINE's and the
//! Flatiron tests' files, `../shared/reference` beside the repository
//! root), and what a test does when a file is absent.
//!
//! A test asks for a file with [`reference()`]. When it is there, the test
//! gets its path. When the reference folder is there but the file is not,
//! the test fails: the data set is incomplete or the test names a wrong
//! path, and either would otherwise skip for ever. When the whole folder
//! is absent:
//!
//! - if the reference data is required ([`required()`]: `$CI` is set, or
//!   `BENZINE_REQUIRE_REFERENCE=1`), the test fails, naming the missing
//!   path: CI always has the data, so a missing file there is a broken
//!   checkout, not a reason to pass;
//! - otherwise the test is skipped, loudly: the skip is printed and one line
//!   `<test binary> <test name>: <missing path>` is appended to the file
//!   named by `BENZINE_SKIP_LOG` (when set), which `scripts/test.sh` counts
//!   and lists in its summary. libtest hides a passing test's stderr, so
//!   without the log a skip would look like a pass.
//!
//! `BENZINE_REFERENCE_DIR`, when set, replaces the default folder (as for
//! the Python tests). Tests of bad input do not use this crate: they make
//! their own small files, so they run everywhere.
//!
//! This is a dev-dependency of the test suites only; it is not published.

use std::io::Write;
use std::path::PathBuf;

/// Names the reference folder instead of `../shared/reference`.
pub const REFERENCE_DIR_VAR: &str = "BENZINE_REFERENCE_DIR";
/// `1` makes a missing reference file fail the test (as `$CI` does).
pub const REQUIRE_VAR: &str = "BENZINE_REQUIRE_REFERENCE";
/// The file a skip is recorded in, one line per missing file.
pub const SKIP_LOG_VAR: &str = "BENZINE_SKIP_LOG";

/// The reference data folder: `$BENZINE_REFERENCE_DIR`, else
/// `../shared/reference` beside the repository root. It may not exist.
pub fn reference_dir() -> PathBuf {
    if let Some(d) = std::env::var_os(REFERENCE_DIR_VAR).filter(|d| !d.is_empty()) {
        return PathBuf::from(d);
    }
    // This crate sits at <repo>/crates/testdata: three folders up is the
    // repository's parent.
    let manifest = std::path::Path::new(env!("CARGO_MANIFEST_DIR"));
    let parent = manifest
        .ancestors()
        .nth(3)
        .expect("crates/testdata lies two folders below the repository root");
    parent.join("shared").join("reference")
}

/// Whether a missing reference file fails the test: when `$CI` is set (to
/// anything but `""`, as `scripts/test.sh` and `scripts/mpi-tests.sh` read
/// it) or `BENZINE_REQUIRE_REFERENCE=1`.
pub fn required() -> bool {
    let ci = std::env::var_os("CI").is_some_and(|s| !s.is_empty());
    ci || std::env::var(REQUIRE_VAR).is_ok_and(|s| s.trim() == "1")
}

/// The reference file or folder `rel` (relative to [`reference_dir()`];
/// `""` for the folder itself), or `None` after recording the skip when
/// the reference folder is absent and not [`required()`].
///
/// # Panics
///
/// When the path is absent and either the reference data is [`required()`]
/// or the reference folder itself is there: the message names the path.
#[track_caller]
pub fn reference(rel: &str) -> Option<PathBuf> {
    let dir = reference_dir();
    let p = if rel.is_empty() {
        dir.clone()
    } else {
        dir.join(rel)
    };
    if p.exists() {
        return Some(p);
    }
    assert!(
        !dir.is_dir(),
        "reference file {} is missing, though the reference folder {} is there",
        p.display(),
        dir.display()
    );
    let why = format!("reference data {} not found", p.display());
    if required() {
        panic!(
            "{why}: it is required ($CI or {REQUIRE_VAR}=1); put the reference \
             data at ../shared/reference beside the repository (or set \
             {REFERENCE_DIR_VAR})"
        );
    }
    skip(&why);
    None
}

/// Record that the running test skips its work for `why`: printed on
/// stderr, and appended as a line to `$BENZINE_SKIP_LOG` when it is set.
/// The line names the test binary and the test (libtest names each test's
/// thread after the test).
///
/// # Panics
///
/// When `$BENZINE_SKIP_LOG` is set but cannot be appended to: a skip that
/// is not counted would be a silent one.
pub fn skip(why: &str) {
    let test = std::thread::current()
        .name()
        .unwrap_or("<unnamed thread>")
        .to_string();
    let line = format!("{} {test}: {why}", binary());
    eprintln!("SKIPPED: {line}");
    if let Some(log) = std::env::var_os(SKIP_LOG_VAR).filter(|l| !l.is_empty()) {
        let mut f = std::fs::OpenOptions::new()
            .create(true)
            .append(true)
            .open(&log)
            .unwrap_or_else(|e| panic!("cannot open {}: {e}", PathBuf::from(&log).display()));
        // One write of one line: appends from parallel test processes do
        // not interleave.
        f.write_all(format!("{line}\n").as_bytes())
            .unwrap_or_else(|e| panic!("cannot append to {}: {e}", PathBuf::from(&log).display()));
    }
}

/// The running test binary's name without cargo's hash suffix
/// (`validation-0123abcd` -> `validation`).
fn binary() -> String {
    let exe = std::env::current_exe().ok();
    let stem = exe
        .as_deref()
        .and_then(|p| p.file_stem())
        .map(|s| s.to_string_lossy().into_owned())
        .unwrap_or_else(|| "<test>".into());
    match stem.rsplit_once('-') {
        Some((name, hash)) if !hash.is_empty() && hash.chars().all(|c| c.is_ascii_hexdigit()) => {
            name.to_string()
        }
        _ => stem,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_hash_suffix_is_dropped() {
        let b = binary();
        assert!(b.starts_with("benzine_testdata"), "{b}");
        assert!(!b.contains('-'), "{b}");
    }

    #[test]
    fn the_default_folder_is_beside_the_repository() {
        let repo = std::path::Path::new(env!("CARGO_MANIFEST_DIR"))
            .ancestors()
            .nth(2)
            .unwrap();
        assert!(repo.join("Cargo.toml").is_file(), "{}", repo.display());
        let want = match std::env::var_os(REFERENCE_DIR_VAR).filter(|d| !d.is_empty()) {
            Some(d) => PathBuf::from(d),
            None => repo.parent().unwrap().join("shared/reference"),
        };
        assert_eq!(reference_dir(), want);
    }
}
