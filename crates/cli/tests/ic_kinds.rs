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

/// Radii holding the mass fractions `fractions` about the centre of mass
/// of the particles within 2 of the origin (the cusp; a shrinking sphere of
/// one step is enough here, the centre moves by ~0.01).
fn lagrangian_radii(p: &benzine_particles::Particles, fractions: &[f64]) -> Vec<f64> {
    let r = |x: &[f64; 3], c: &[f64; 3]| {
        ((x[0] - c[0]).powi(2) + (x[1] - c[1]).powi(2) + (x[2] - c[2]).powi(2)).sqrt()
    };
    let mut c = [0.0; 3];
    let mut m = 0.0;
    for i in 0..p.len() {
        if r(&p.pos[i], &[0.0; 3]) < 2.0 {
            for k in 0..3 {
                c[k] += p.mass[i] * p.pos[i][k];
            }
            m += p.mass[i];
        }
    }
    let c = c.map(|v| v / m);
    let mut rs: Vec<f64> = p.pos.iter().map(|x| r(x, &c)).collect();
    rs.sort_by(f64::total_cmp);
    fractions
        .iter()
        .map(|f| rs[((f * rs.len() as f64) as usize).min(rs.len() - 1)])
        .collect()
}

/// A Hernquist sphere (10^4 particles, G = M = a = 1, eps 0.01) run for
/// t = 16, three dynamical times at the half-mass radius (t_dyn =
/// sqrt(r_h^3 / (G M / 2)) = 5.3 with r_h = 2.41 a): the Lagrangian radii
/// of 10 to 90 percent of the mass stay within the "few percent"
/// (5 %). Measured: largest change 3.6 % (the 10 % radius at t = 12);
/// the table is in docs/ic.md.
#[test]
#[ignore = "a 160-step run (minutes on a loaded machine); figures in docs/ic.md"]
fn hernquist_stays_in_equilibrium() {
    use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
    let dir = scratch("equilibrium");
    ok(&benzine(
        &dir,
        &[
            "ic",
            "hernquist",
            "--n",
            "10000",
            "--eps",
            "0.01",
            "-o",
            "h.std",
        ],
    ));
    let toml = std::fs::read_to_string(dir.join("h.std.toml")).unwrap();
    let toml = toml
        .replace("n_steps = 100", "n_steps = 160")
        .replace("output_interval = 50", "output_interval = 40");
    std::fs::write(dir.join("h.std.toml"), toml).unwrap();
    let fractions = [0.1, 0.3, 0.5, 0.7, 0.9];
    let read = |name: &str| {
        read_tipsy(dir.join(name), &TipsyReadOptions::default())
            .unwrap()
            .particles
    };
    let start = lagrangian_radii(&read("h.std"), &fractions);
    let t0 = std::time::Instant::now();
    ok(&benzine(&dir, &["run", "h.std.toml"]));
    eprintln!("run: {:.0} s wall", t0.elapsed().as_secs_f64());
    eprintln!("t 0: radii {start:.4?}");
    let mut worst: f64 = 0.0;
    for step in [40, 80, 120, 160] {
        let now = lagrangian_radii(&read(&format!("h.std.out.{step:06}")), &fractions);
        let change: Vec<f64> = now.iter().zip(&start).map(|(a, b)| a / b - 1.0).collect();
        eprintln!(
            "t {}: radii {now:.4?}, change {change:+.4?}",
            step as f64 * 0.1
        );
        worst = change.iter().fold(worst, |w, c| w.max(c.abs()));
    }
    eprintln!("largest change of a Lagrangian radius: {worst:.4}");
    assert!(worst < 0.05, "{worst}");
}
