//! `benzine ic hernquist|glass|evrard|sod|sedov` end to end: each writes a
//! snapshot (Tipsy, or HDF5 by the name) and a parameter file that
//! `benzine info` and `benzine run` accept; bad arguments name themselves.

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-ic-kinds-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn benzine(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(dir)
        .env("RUST_BACKTRACE", "0")
        .args(args)
        .output()
        .unwrap()
}

fn ok(o: &Output) -> String {
    assert!(
        o.status.success(),
        "{}\n{}",
        String::from_utf8_lossy(&o.stdout),
        String::from_utf8_lossy(&o.stderr)
    );
    String::from_utf8_lossy(&o.stdout).into_owned()
}

fn failure(o: &Output) -> String {
    assert!(!o.status.success());
    String::from_utf8_lossy(&o.stderr).into_owned()
}

/// Make `kind` into `file`, check `benzine info` counts `count`
/// particles, and run two base steps of its parameter file.
fn make_info_run(dir: &Path, kind: &str, extra: &[&str], file: &str, count: Option<usize>) {
    let mut args = vec!["ic", kind, "-o", file];
    args.extend_from_slice(extra);
    ok(&benzine(dir, &args));
    let info = ok(&benzine(dir, &["info", file]));
    if let Some(c) = count {
        assert!(info.contains(&format!("particles: {c} (")), "{info}");
    }
    let toml_path = dir.join(format!("{file}.toml"));
    let toml = std::fs::read_to_string(&toml_path).unwrap();
    assert!(toml.contains(&format!("input = \"{file}\"")), "{toml}");
    // Two base steps of the parameter file as written.
    let steps = toml
        .lines()
        .find(|l| l.starts_with("n_steps = "))
        .unwrap()
        .to_string();
    std::fs::write(&toml_path, toml.replace(&steps, "n_steps = 2")).unwrap();
    ok(&benzine(dir, &["run", &format!("{file}.toml")]));
    assert!(dir.join(format!("{file}.out.000002")).exists());
}

#[test]
fn each_kind_writes_what_info_and_run_accept() {
    let dir = scratch("each");
    make_info_run(&dir, "hernquist", &["--n", "500"], "h.std", Some(500));
    make_info_run(&dir, "glass", &["--n", "512"], "g.std", Some(512));
    // Evrard: pi/6 of 8 copies of 512, to the glass's surface noise.
    make_info_run(&dir, "evrard", &["--n", "512"], "e.std", None);
    // The smallest Sod tube: 60 tiles of 256 and of 64 particles.
    make_info_run(&dir, "sod", &["--n", "256"], "s.std", Some(60 * 320));
    make_info_run(&dir, "sedov", &["--n", "512"], "x.std", Some(8 * 512));
}

#[cfg(feature = "hdf5")]
#[test]
fn hdf5_by_the_name() {
    let dir = scratch("hdf5");
    make_info_run(&dir, "hernquist", &["--n", "300"], "h.hdf5", Some(300));
}

#[test]
fn bad_arguments_name_themselves() {
    let dir = scratch("bad");
    let e = failure(&benzine(
        &dir,
        &["ic", "hernquist", "--n", "0", "-o", "a.std"],
    ));
    assert!(e.contains("--n must be positive"), "{e}");
    let e = failure(&benzine(
        &dir,
        &["ic", "hernquist", "--mass", "-2", "-o", "a.std"],
    ));
    assert!(e.contains("parameter mass = -2"), "{e}");
    let e = failure(&benzine(
        &dir,
        &["ic", "sedov", "--n", "64", "--energy", "-1", "-o", "a.std"],
    ));
    assert!(e.contains("parameter energy = -1"), "{e}");
    let e = failure(&benzine(
        &dir,
        &["ic", "evrard", "--n", "64", "--u", "-0.1", "-o", "a.std"],
    ));
    assert!(e.contains("parameter u = -0.1"), "{e}");
    let e = failure(&benzine(&dir, &["ic", "glass", "--n", "10", "-o", "a.std"]));
    assert!(e.contains("parameter n = 10"), "{e}");
    let e = failure(&benzine(&dir, &["ic", "sod", "--n", "100", "-o", "a.std"]));
    assert!(e.contains("--n 100") && e.contains("use --n 256"), "{e}");
    let e = failure(&benzine(&dir, &["ic", "blob", "-o", "a.std"]));
    assert!(e.contains("invalid value 'blob'"), "{e}");
    assert!(!dir.join("a.std").exists());
}
