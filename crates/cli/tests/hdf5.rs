//! HDF5 end to end: `benzine convert`, `benzine info`, runs from HDF5
//! input and with HDF5 snapshots, a writer killed mid-write. The tests
//! that need HDF5 are compiled with the `hdf5` feature of benzine-cli
//! (`--features benzine-cli/hdf5`); the one that runs in every build
//! checks the build says what it can do.

// Not every helper of the shared module is used by this binary.
#[allow(dead_code)]
mod common;

use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    common::scratch("hdf5", name)
}

fn benzine(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

fn ok(out: &Output) -> String {
    let err = String::from_utf8_lossy(&out.stderr).into_owned();
    assert!(out.status.success(), "exit {:?}: {err}", out.status);
    String::from_utf8_lossy(&out.stdout).into_owned() + &err
}

/// `run.snapshot_format = "hdf5"` works on a build with HDF5 and is a
/// parameter error naming the rebuild on one without; `convert` to
/// `.hdf5` likewise. Both branches assert: which one runs depends on the
/// build, never silently nothing.
#[test]
fn hdf5_snapshots_work_or_say_how_to_get_them() {
    let dir = scratch("format");
    ok(&benzine(
        &dir,
        &[
            "ic", "plummer", "--n", "200", "--eps", "0.05", "-o", "p.std",
        ],
    ));
    std::fs::write(
        dir.join("p.toml"),
        "[run]\ninput = \"p.std\"\noutput = \"p\"\nn_steps = 1\ndt = 0.01\n\
         snapshot_format = \"hdf5\"\n",
    )
    .unwrap();
    let run = benzine(&dir, &["run", "p.toml"]);
    let conv = benzine(&dir, &["convert", "p.std", "p.hdf5"]);
    if benzine_io::gadget_hdf5::ENABLED {
        ok(&run);
        ok(&conv);
        assert!(dir.join("p.000001.hdf5").exists());
        assert!(benzine_io::gadget_hdf5::is_hdf5(dir.join("p.hdf5")));
    } else {
        let e = String::from_utf8_lossy(&run.stderr);
        assert!(!run.status.success());
        assert!(
            e.contains("run.snapshot_format") && e.contains("--features benzine-io/hdf5"),
            "{e}"
        );
        let e = String::from_utf8_lossy(&conv.stderr);
        assert!(!conv.status.success());
        assert!(
            e.contains("p.hdf5") && e.contains("HDF5 support is not built in"),
            "{e}"
        );
    }
}

/// One file per rank is for HDF5 snapshots: with Tipsy it is a parameter
/// error naming `run.snapshot_files`, before anything runs.
#[test]
fn per_rank_files_need_hdf5_snapshots() {
    let dir = scratch("per-rank-tipsy");
    ok(&benzine(
        &dir,
        &["ic", "plummer", "--n", "50", "--eps", "0.05", "-o", "p.std"],
    ));
    std::fs::write(
        dir.join("p.toml"),
        "[run]\ninput = \"p.std\"\noutput = \"p\"\nn_steps = 1\ndt = 0.01\n\
         snapshot_files = \"per_rank\"\n",
    )
    .unwrap();
    let run = benzine(&dir, &["run", "p.toml", "--ranks", "2"]);
    let e = String::from_utf8_lossy(&run.stderr);
    assert!(!run.status.success());
    assert!(
        e.contains("run.snapshot_files") && e.contains("HDF5 snapshots only"),
        "{e}"
    );
    assert!(!dir.join("p.000001").exists());
}

#[cfg(feature = "hdf5")]
mod with_hdf5 {
    use super::*;
    use benzine_io::gadget_hdf5::read_hdf5_snapshot;
    use benzine_io::tipsy::{TipsyReadOptions, TipsyWriteOptions, read_tipsy, write_tipsy};
    use benzine_particles::{Kind, Particles};

    /// A seeded gas + dark-matter Tipsy file: a gas cube with internal
    /// energy inside a dark cloud.
    fn gas_and_dark(path: &Path, n_gas: usize, n_dark: usize) {
        let mut p = Particles::new();
        let mut s = 12345u64;
        let mut r = || {
            // A 64-bit LCG (Knuth's MMIX constants): seeded, no dependency.
            s = s
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (s >> 11) as f64 / (1u64 << 53) as f64 - 0.5
        };
        for i in 0..n_gas + n_dark {
            let kind = if i < n_gas { Kind::Gas } else { Kind::Dark };
            let x = [r(), r(), r()];
            let v = [0.1 * r(), 0.1 * r(), 0.1 * r()];
            p.push(kind, i as u64, x, v, 1.0 / (n_gas + n_dark) as f64, 0.05);
        }
        if let Some(g) = p.gas.as_mut() {
            for i in 0..n_gas {
                g.u[i] = 0.05;
                g.h[i] = 0.1;
            }
        }
        write_tipsy(path, 0.0, &p, &TipsyWriteOptions::default()).unwrap();
    }

    fn params(input: &str, output: &str, format: &str) -> String {
        format!(
            "[run]\ninput = \"{input}\"\noutput = \"{output}\"\nn_steps = 3\ndt = 0.005\n\
             max_rung = 3\nsnapshot_format = \"{format}\"\nthreads = 1\n\
             [gravity]\nsoftening = 0.05\n[gas]\nenabled = true\nn_smooth = 32\n"
        )
    }

    /// Tipsy -> HDF5 -> Tipsy through the CLI gives the same bytes; `info`
    /// reports counts for Tipsy, HDF5 and a checkpoint.
    #[test]
    fn convert_round_trip_and_info() {
        let dir = scratch("convert");
        gas_and_dark(&dir.join("g.std"), 300, 200);
        ok(&benzine(&dir, &["convert", "g.std", "g.hdf5"]));
        ok(&benzine(&dir, &["convert", "g.hdf5", "back.std"]));
        assert_eq!(
            std::fs::read(dir.join("g.std")).unwrap(),
            std::fs::read(dir.join("back.std")).unwrap()
        );
        for f in ["g.std", "g.hdf5"] {
            let out = ok(&benzine(&dir, &["info", f]));
            assert!(
                out.contains("particles: 500 (300 gas, 200 dark, 0 star)"),
                "{out}"
            );
            assert!(out.contains("density"), "{out}");
        }
        std::fs::write(
            dir.join("c.toml"),
            "[run]\ninput = \"g.std\"\noutput = \"c\"\nn_steps = 1\ndt = 0.005\n\
             checkpoint_interval = 1\n[gravity]\nsoftening = 0.05\n",
        )
        .unwrap();
        ok(&benzine(&dir, &["run", "c.toml"]));
        let out = ok(&benzine(&dir, &["info", "c.chk"]));
        assert!(out.contains("benzine checkpoint"), "{out}");
        assert!(out.contains("particles: 500"), "{out}");
    }

    /// A run started from the HDF5 conversion of a Tipsy file writes the
    /// same final Tipsy snapshot, byte for byte, as the run from the Tipsy
    /// file (gas with SPH and gravity, 3 steps, 1 thread). And the same run
    /// with HDF5 snapshots writes the same particles in float64: each value
    /// rounds to the Tipsy run's float32.
    #[test]
    fn a_run_from_hdf5_equals_the_run_from_tipsy() {
        let dir = scratch("restart");
        gas_and_dark(&dir.join("g.std"), 400, 300);
        ok(&benzine(&dir, &["convert", "g.std", "g.hdf5"]));
        std::fs::write(dir.join("a.toml"), params("g.std", "a", "tipsy")).unwrap();
        std::fs::write(dir.join("b.toml"), params("g.hdf5", "b", "tipsy")).unwrap();
        std::fs::write(dir.join("c.toml"), params("g.std", "c", "hdf5")).unwrap();
        for f in ["a.toml", "b.toml", "c.toml"] {
            ok(&benzine(&dir, &["run", f]));
        }
        let a = std::fs::read(dir.join("a.000003")).unwrap();
        let b = std::fs::read(dir.join("b.000003")).unwrap();
        assert_eq!(a.len(), 32 + 48 * 400 + 36 * 300);
        assert!(a == b, "the run from HDF5 differs from the run from Tipsy");
        let ta = read_tipsy(dir.join("a.000003"), &TipsyReadOptions::default()).unwrap();
        let c = read_hdf5_snapshot(dir.join("c.000003.hdf5")).unwrap();
        assert_eq!(c.particles.len(), ta.particles.len());
        let f = |x: f64| f64::from(x as f32);
        for i in 0..c.particles.len() {
            assert_eq!(c.particles.id[i], ta.particles.id[i]);
            for k in 0..3 {
                assert_eq!(f(c.particles.pos[i][k]), ta.particles.pos[i][k], "{i}");
                assert_eq!(f(c.particles.vel[i][k]), ta.particles.vel[i][k], "{i}");
            }
            assert_eq!(f(c.particles.pot[i]), ta.particles.pot[i], "{i}");
        }
        let (gc, ga) = (
            c.particles.gas.as_ref().unwrap(),
            ta.particles.gas.as_ref().unwrap(),
        );
        for i in 0..400 {
            assert_eq!(f(gc.rho[i]), ga.rho[i], "{i}");
        }
    }

    /// `run.snapshot_files = "per_rank"` on two ranks of the threads
    /// backend writes one file per rank (`NAME.K.hdf5`, each with its own
    /// particles and the set's totals); read through the base name or
    /// either file, the set equals the one-file snapshot of the same
    /// two-rank run bit for bit (float64, each kind in id order), for the
    /// library, `info` and `convert`; a run from the set equals the run
    /// from the one file byte for byte; a missing file is an error naming
    /// it.
    #[test]
    fn per_rank_files_read_as_the_single_file() {
        use benzine_io::hdf5 as h5;
        let dir = scratch("per-rank");
        gas_and_dark(&dir.join("g.std"), 300, 200);
        let per_rank =
            |p: String| p.replace("[gravity]", "snapshot_files = \"per_rank\"\n[gravity]");
        std::fs::write(dir.join("s.toml"), params("g.std", "s", "hdf5")).unwrap();
        std::fs::write(dir.join("m.toml"), per_rank(params("g.std", "m", "hdf5"))).unwrap();
        // A one-file snapshot of the set's name left by an earlier run is
        // removed (a reader given the base name would take it for the set).
        std::fs::write(dir.join("m.000003.hdf5"), b"an earlier run's").unwrap();
        for f in ["s.toml", "m.toml"] {
            ok(&benzine(&dir, &["run", f, "--ranks", "2"]));
        }
        assert!(dir.join("s.000003.hdf5").exists());
        assert!(!dir.join("m.000003.hdf5").exists());
        let mut this = [0u64; 2];
        for k in 0..2 {
            let f = h5::File::open(dir.join(format!("m.000003.{k}.hdf5"))).unwrap();
            let hdr = f.group("Header").unwrap();
            let files: i32 = hdr
                .attr("NumFilesPerSnapshot")
                .unwrap()
                .read_scalar()
                .unwrap();
            assert_eq!(files, 2);
            let total: Vec<u32> = hdr.attr("NumPart_Total").unwrap().read_raw().unwrap();
            assert_eq!(total, [300, 200, 0, 0, 0, 0]);
            let mine: Vec<u64> = hdr.attr("NumPart_ThisFile").unwrap().read_raw().unwrap();
            this[k] = mine.iter().sum();
        }
        assert_eq!(this[0] + this[1], 500);
        assert!(
            this[0] > 0 && this[1] > 0,
            "{this:?}: each rank holds particles"
        );
        let want = read_hdf5_snapshot(dir.join("s.000003.hdf5")).unwrap();
        for name in ["m.000003.hdf5", "m.000003.0.hdf5", "m.000003.1.hdf5"] {
            let got = read_hdf5_snapshot(dir.join(name)).unwrap();
            assert_eq!(got.header, want.header, "{name}");
            assert_eq!(got.units, want.units, "{name}");
            assert_eq!(got.stars, want.stars, "{name}");
            // Bit for bit: PartialEq on f64 would let -0 equal 0.
            let bits = |p: &Particles| {
                let mut v: Vec<u64> = Vec::new();
                for i in 0..p.len() {
                    v.push(p.id[i]);
                    v.extend(p.pos[i].iter().chain(&p.vel[i]).map(|x| x.to_bits()));
                    v.extend([p.mass[i], p.eps[i], p.pot[i]].map(f64::to_bits));
                }
                let g = p.gas.as_ref().unwrap();
                for x in [&g.u, &g.rho, &g.h, &g.metals] {
                    v.extend(x.iter().map(|x| x.to_bits()));
                }
                v
            };
            assert_eq!(bits(&got.particles), bits(&want.particles), "{name}");
            assert_eq!(got.particles, want.particles, "{name}");
            // The parameters differ only in the output's name.
            let differ: Vec<_> = got
                .parameters
                .iter()
                .zip(&want.parameters)
                .filter(|(a, b)| a != b)
                .map(|(a, _)| a.0.as_str())
                .collect();
            assert_eq!(differ, ["run.output", "run.snapshot_files"], "{name}");
        }
        let out = ok(&benzine(&dir, &["info", "m.000003.hdf5"]));
        assert!(
            out.contains("particles: 500 (300 gas, 200 dark, 0 star)"),
            "{out}"
        );
        ok(&benzine(&dir, &["convert", "m.000003.0.hdf5", "m.std"]));
        ok(&benzine(&dir, &["convert", "s.000003.hdf5", "s.std"]));
        assert!(
            std::fs::read(dir.join("m.std")).unwrap() == std::fs::read(dir.join("s.std")).unwrap()
        );
        // A run from the set equals the run from the one file.
        std::fs::write(dir.join("rs.toml"), params("s.000003.hdf5", "rs", "tipsy")).unwrap();
        std::fs::write(dir.join("rm.toml"), params("m.000003.hdf5", "rm", "tipsy")).unwrap();
        for f in ["rs.toml", "rm.toml"] {
            ok(&benzine(&dir, &["run", f]));
        }
        assert!(
            std::fs::read(dir.join("rs.000003")).unwrap()
                == std::fs::read(dir.join("rm.000003")).unwrap(),
            "the run from the per-rank set differs from the run from the one file"
        );
        std::fs::remove_file(dir.join("m.000003.1.hdf5")).unwrap();
        let out = benzine(&dir, &["info", "m.000003.hdf5"]);
        let e = String::from_utf8_lossy(&out.stderr);
        assert!(!out.status.success());
        assert!(
            e.contains("m.000003.1.hdf5") && e.contains("missing"),
            "{e}"
        );
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A writer killed (SIGKILL) in the middle of writing a large HDF5
    /// snapshot leaves no file under the final name: the kill lands while
    /// the temporary file exists and the process still runs.
    #[test]
    fn a_killed_writer_leaves_no_file_under_the_final_name() {
        let dir = scratch("kill");
        ok(&benzine(
            &dir,
            &[
                "ic", "uniform", "--n", "2000000", "--eps", "0.01", "-o", "big.std",
            ],
        ));
        let mut child = Command::new(env!("CARGO_BIN_EXE_benzine"))
            .current_dir(&dir)
            .args(["convert", "big.std", "big.hdf5"])
            .stdout(std::process::Stdio::null())
            .stderr(std::process::Stdio::null())
            .spawn()
            .unwrap();
        let tmp_exists = || {
            std::fs::read_dir(&dir)
                .unwrap()
                .filter_map(|e| e.ok())
                .any(|e| {
                    e.file_name()
                        .to_string_lossy()
                        .starts_with(".big.hdf5.tmp-")
                })
        };
        let t0 = std::time::Instant::now();
        while !tmp_exists() {
            assert!(
                child.try_wait().unwrap().is_none(),
                "the writer ended before its temporary file was seen"
            );
            assert!(
                t0.elapsed().as_secs() < 120,
                "no temporary file after 120 s"
            );
            std::thread::sleep(std::time::Duration::from_millis(2));
        }
        // Let it write some datasets, then kill it mid-write.
        std::thread::sleep(std::time::Duration::from_millis(300));
        assert!(
            child.try_wait().unwrap().is_none(),
            "the writer finished within 0.3 s: the file is too small to catch it mid-write"
        );
        child.kill().unwrap();
        child.wait().unwrap();
        assert!(
            !dir.join("big.hdf5").exists(),
            "a killed writer left big.hdf5"
        );
        assert!(tmp_exists());
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// GADGET initial conditions as `run.input` (MUSIC's conventions,
    /// written here): the run reads them by their first bytes, prints the
    /// conversions, and its force-test snapshot (n_steps = 0) holds the
    /// converted positions, x = X / h / kpc_unit, to float32 (the Tipsy
    /// snapshot's precision). A non-comoving run refuses them.
    #[test]
    fn gadget_initial_conditions_as_run_input() {
        use benzine_io::hdf5 as h5;
        let dir = scratch("gadget");
        let n = 64usize;
        let h = 0.7f64;
        let pos: Vec<f32> = (0..3 * n)
            .map(|k| (1000.0 * (k % 17) as f64 + 37.5 * (k / 3) as f64) as f32)
            .collect();
        let vel: Vec<f32> = (0..3 * n).map(|k| ((k % 11) as f32 - 5.0) * 3.0).collect();
        {
            let f = h5::File::create(dir.join("ic.hdf5")).unwrap();
            let g = f.create_group("Header").unwrap();
            let counts = [0u32, n as u32, 0, 0, 0, 0];
            for name in ["NumPart_ThisFile", "NumPart_Total"] {
                g.new_attr_builder()
                    .with_data(&counts[..])
                    .create(name)
                    .unwrap();
            }
            g.new_attr_builder()
                .with_data(&[0.0, 0.01, 0.0, 0.0, 0.0, 0.0][..])
                .create("MassTable")
                .unwrap();
            for (name, x) in [("Time", 0.1f64), ("HubbleParam", h), ("BoxSize", 20000.0)] {
                g.new_attr::<f64>()
                    .create(name)
                    .unwrap()
                    .write_scalar(&x)
                    .unwrap();
            }
            let g = f.create_group("PartType1").unwrap();
            let a = |v: &[f32]| ndarray::Array2::from_shape_vec((n, 3), v.to_vec()).unwrap();
            g.new_dataset_builder()
                .with_data(&a(&pos))
                .create("Coordinates")
                .unwrap();
            g.new_dataset_builder()
                .with_data(&a(&vel))
                .create("Velocities")
                .unwrap();
            let ids: Vec<u64> = (0..n as u64).collect();
            g.new_dataset_builder()
                .with_data(&ids)
                .create("ParticleIDs")
                .unwrap();
        }
        let toml = |comoving: bool| {
            format!(
                "[run]\ninput = \"ic.hdf5\"\noutput = \"g\"\nn_steps = 0\n\
                 mass_unit_msun = 1e10\nlength_unit_kpc = 1000.0\n\
                 [gravity]\nsoftening = 0.01\n\
                 [cosmology]\ncomoving = {comoving}\nhubble0 = 2.894405\nomega_matter = 1.0\n"
            )
        };
        std::fs::write(dir.join("g.toml"), toml(true)).unwrap();
        std::fs::write(dir.join("bad.toml"), toml(false)).unwrap();
        let out = ok(&benzine(&dir, &["run", "g.toml"]));
        assert!(out.contains("velocities: GADGET's km/s"), "{out}");
        let s = read_tipsy(dir.join("g.000000"), &TipsyReadOptions::default()).unwrap();
        assert_eq!(s.particles.len(), n);
        // The run keeps cosmic time t; its a(t(0.1)) may differ from 0.1 in
        // the last bit, as for a Tipsy input.
        assert!((s.time - 0.1).abs() < 1e-15, "{}", s.time);
        for i in 0..n {
            for k in 0..3 {
                let want = f64::from(pos[3 * i + k]) / h / 1000.0;
                assert_eq!(s.particles.pos[i][k], f64::from(want as f32), "{i} {k}");
            }
        }
        let bad = benzine(&dir, &["run", "bad.toml"]);
        assert!(!bad.status.success());
        let e = String::from_utf8_lossy(&bad.stderr);
        assert!(e.contains("cosmology.comoving = true"), "{e}");
    }
}
