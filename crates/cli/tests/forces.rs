//! `benzine forces` end to end: the binary on GASOLINE's lambs file writes
//! the same forces as the library call, in the reference files' layout, and
//! bad input ends with an error naming the file.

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

    if let Some(input) = reference("gasoline-tests/forces/lambs.00200_subsamp_30K") {
        let bytes = std::fs::read(input).unwrap();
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
    }
    for args in [["--theta", "-1"], ["--order", "7"], ["--soft", "-0.1"]] {
        let o = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .args(["forces", "whatever.tipsy", "-o", "x"])
            .args(args)
            .output()
            .unwrap();
        assert!(!o.status.success());
        assert!(!String::from_utf8_lossy(&o.stderr).contains("panicked"));
    }
    std::fs::remove_dir_all(&dir).ok();
}
