//! `benzine ic cosmo` end to end: the box and its parameter file are what
//! `benzine run` accepts as a comoving run; bad options name themselves.

use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-ic-cosmo-{name}-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn benzine(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn cosmo_box_runs_as_a_comoving_run() {
    let dir = scratch("run");
    let o = benzine(
        &dir,
        &[
            "ic",
            "cosmo",
            "--n-grid",
            "8",
            "--box",
            "50",
            "--z-start",
            "20",
            "--gas",
            "-o",
            "box.std",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let snap = read_tipsy(dir.join("box.std"), &TipsyReadOptions::default()).unwrap();
    assert_eq!(snap.particles.len(), 2 * 8 * 8 * 8);
    // Header time a = 1 / (1 + z), to Tipsy's double.
    assert!((snap.time - 1.0 / 21.0).abs() < 1e-15, "{}", snap.time);
    let m: f64 = snap.particles.mass.iter().sum();
    // The box holds Omega_m in code units (masses are float32: 1e-6).
    assert!((m / 0.31 - 1.0).abs() < 1e-6, "{m}");
    let toml = std::fs::read_to_string(dir.join("box.std.toml")).unwrap();
    assert!(toml.contains("[gas]") && toml.contains("gas_const"));
    // Two steps of a dark-matter box's parameter file as written, but from
    // z = 20 to 19 only (to z = 0 the time-step criteria put the 2 base
    // steps on deep rungs: over two minutes on this machine).
    let o = benzine(
        &dir,
        &[
            "ic",
            "cosmo",
            "--n-grid",
            "8",
            "--box",
            "50",
            "--z-start",
            "20",
            "-o",
            "dm.std",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let toml = std::fs::read_to_string(dir.join("dm.std.toml")).unwrap();
    assert!(toml.contains("n_steps = 128"));
    std::fs::write(
        dir.join("dm.std.toml"),
        toml.replace("n_steps = 128", "n_steps = 2")
            .replace("redshift_final = 0.0", "redshift_final = 19.0"),
    )
    .unwrap();
    let o = benzine(&dir, &["run", "dm.std.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let end = read_tipsy(dir.join("dm.std.out.000002"), &TipsyReadOptions::default()).unwrap();
    assert!((end.time - 0.05).abs() < 1e-12, "ended at a = {}", end.time);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn cosmo_bad_options_name_the_parameter() {
    let dir = scratch("bad");
    for (args, name) in [
        (vec!["--n-grid", "7"], "n_grid"),
        (vec!["--omega-b", "0.5"], "omega_b"),
        (vec!["--box=-2"], "box"),
        (vec!["--transfer-table", "missing.dat"], "missing.dat"),
    ] {
        let mut a = vec!["ic", "cosmo"];
        a.extend(args);
        a.extend(["-o", "x.std"]);
        let o = benzine(&dir, &a);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(!o.status.success() && err.contains(name), "{a:?}: {err}");
        assert!(!dir.join("x.std").exists());
    }
    std::fs::remove_dir_all(&dir).unwrap();
}
