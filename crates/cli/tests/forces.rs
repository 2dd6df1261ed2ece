//! `benzine forces` end to end: the binary on GASOLINE's lambs file writes
//! the same forces as the library call, in the reference files' layout, and
//! bad input ends with an error naming the file, a bad option with one
//! naming the option.

mod common;

use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::{VectorLayout, read_scalar_array, read_vector_array_with_layout};
use benzine_tree::gravity::{GravityOptions, gravity};
use common::reference;
use std::path::PathBuf;
use std::process::Command;

fn scratch(name: &str) -> PathBuf {
    common::scratch("cli", name)
}

#[test]
fn forces_command_equals_the_library_call() {
    let Some(input) = reference("gasoline-tests/forces/lambs.00200_subsamp_30K") else {
        return;
    };
    let dir = scratch("forces");
    let out = dir.join("lambs");
    for (layout, expect) in [
        ("blocked", VectorLayout::Blocked),
        ("interleaved", VectorLayout::Interleaved),
    ] {
        let status = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .args([
                "forces",
                input.to_str().unwrap(),
                "--theta",
                "0.7",
                "--order",
                "4",
                "--soft",
                "0",
            ])
            .args(["--layout", layout, "-o"])
            .arg(&out)
            .status()
            .unwrap();
        assert!(status.success());
        let (acc, found) = read_vector_array_with_layout(dir.join("lambs.acc")).unwrap();
        assert_eq!(found, expect);
        let pot = read_scalar_array(dir.join("lambs.pot")).unwrap();
        let p = read_tipsy(&input, &TipsyReadOptions::default())
            .unwrap()
            .particles;
        let lib = gravity(
            &p.pos,
            &p.mass,
            &vec![0.0; p.len()],
            &GravityOptions::default(),
        )
        .unwrap();
        // The arrays are printed with round-trip precision: equal bits.
        let first_diff = (0..acc.len()).find(|&i| acc[i] != lib.acc[i] || pot[i] != lib.pot[i]);
        assert_eq!(first_diff, None, "CLI and library differ ({layout})");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A small seeded input written by the binary itself, so that the tests of
/// bad input need no reference data.
fn small_input(dir: &std::path::Path) -> PathBuf {
    let input = dir.join("uniform.std");
    let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .args(["ic", "uniform", "--n", "1000", "--seed", "5", "-o"])
        .arg(&input)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    input
}

#[test]
fn bad_input_ends_with_an_error_naming_the_file() {
    let dir = scratch("bad");
    let missing = dir.join("no-such-file.tipsy");
    let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .args(["forces", missing.to_str().unwrap(), "-o"])
        .arg(dir.join("x"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("no-such-file.tipsy"), "{err}");
    assert!(!err.contains("panicked"), "{err}");

    let input = small_input(&dir);
    let bytes = std::fs::read(&input).unwrap();
    let cut = dir.join("cut.tipsy");
    std::fs::write(&cut, &bytes[..bytes.len() / 2 + 3]).unwrap();
    let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .args(["forces", cut.to_str().unwrap(), "-o"])
        .arg(dir.join("x"))
        .output()
        .unwrap();
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(err.contains("cut.tipsy") && err.contains("byte"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}

/// Bad options on a good input: the error names the option and its value,
/// and nothing is written. (`--theta=-1`, not `--theta -1`: the latter is
/// refused by the argument parser before the value is ever checked.)
#[test]
fn bad_options_end_with_an_error_naming_the_option() {
    let dir = scratch("badopt");
    let input = small_input(&dir);
    // Good options on this input succeed, so the failures below are the
    // options' doing.
    let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .arg("forces")
        .arg(&input)
        .arg("-o")
        .arg(dir.join("good"))
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    for (arg, want) in [
        ("--theta=-1", "option theta = -1 is out of range"),
        ("--theta=NaN", "option theta = NaN is out of range"),
        ("--order=7", "option order = 7 is out of range"),
        ("--order=0", "option order = 0 is out of range"),
        (
            "--soft=-0.1",
            "--soft must be a non-negative number, got -0.1",
        ),
        ("--G=0", "option G = 0 is out of range"),
        ("--n-bucket=0", "option n_bucket = 0 is out of range"),
        ("--periodic=-1", "option box_size = -1 is out of range"),
        ("--rel-tol=-1", "option rel_tol = -1 is out of range"),
    ] {
        let out = dir.join("x");
        let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .arg("forces")
            .arg(&input)
            .arg("-o")
            .arg(&out)
            .arg(arg)
            .env("RUST_BACKTRACE", "0")
            .output()
            .unwrap();
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success(), "{arg} was accepted");
        assert!(err.contains(want), "{arg}: {err:?} lacks {want:?}");
        assert!(!err.contains("panicked"), "{arg}: {err}");
        assert!(!dir.join("x.acc").exists() && !dir.join("x.pot").exists());
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--walk fmm` gives the library's cell-cell forces, and refuses a
/// periodic box naming the option.
#[test]
fn forces_with_the_cell_cell_walk() {
    use benzine_tree::gravity::Walk;
    let dir = scratch("fmm");
    let input = small_input(&dir);
    let out = dir.join("f");
    let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .arg("forces")
        .arg(&input)
        .args(["--walk", "fmm", "--soft", "0.01", "-o"])
        .arg(&out)
        .output()
        .unwrap();
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let (acc, _) = read_vector_array_with_layout(dir.join("f.acc")).unwrap();
    let p = read_tipsy(&input, &TipsyReadOptions::default())
        .unwrap()
        .particles;
    let opts = GravityOptions {
        walk: Walk::CellCell,
        ..GravityOptions::default()
    };
    let lib = gravity(&p.pos, &p.mass, &vec![0.01; p.len()], &opts).unwrap();
    assert_eq!(acc, lib.acc, "CLI and library differ");
    let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .arg("forces")
        .arg(&input)
        .args(["--walk", "fmm", "--periodic", "2", "-o"])
        .arg(dir.join("x"))
        .env("RUST_BACKTRACE", "0")
        .output()
        .unwrap();
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success() && err.contains("option walk"), "{err}");
    assert!(!err.contains("panicked"), "{err}");
    std::fs::remove_dir_all(&dir).ok();
}
