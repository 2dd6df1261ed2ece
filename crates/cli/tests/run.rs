//! `benzine run` and `benzine params` end to end.

mod common;

use benzine_integrate::checkpoint::{read_checkpoint, state_difference};
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_io::tipsy_array::{read_scalar_array, read_vector_array};
use benzine_tree::gravity::{GravityOptions, gravity};
use common::reference;
use std::path::{Path, PathBuf};
use std::process::{Command, Output};

fn scratch(name: &str) -> PathBuf {
    common::scratch("run", name)
}

fn benzine(dir: &Path, args: &[&str]) -> Output {
    Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(dir)
        .args(args)
        .output()
        .unwrap()
}

#[test]
fn gasoline_lambs_param_with_no_steps_writes_the_forces() {
    let (Some(tipsy), Some(param), Some(direct)) = (
        reference("gasoline-tests/forces/lambs.00200_subsamp_30K"),
        reference("gasoline-tests/forces/np/lambs_30K.param"),
        reference("gasoline-tests/forces/np/direct.acc"),
    ) else {
        return;
    };
    // GASOLINE's layout: the .param names its input as ../lambs...; copy
    // both (shared/ is read-only) and run in the param file's folder.
    let dir = scratch("lambs");
    std::fs::create_dir_all(dir.join("np")).unwrap();
    std::fs::copy(&tipsy, dir.join("lambs.00200_subsamp_30K")).unwrap();
    std::fs::copy(&param, dir.join("np/lambs_30K.param")).unwrap();
    let o = benzine(&dir.join("np"), &["run", "lambs_30K.param"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let acc = read_vector_array(dir.join("np/lambs_30K.000000.acc")).unwrap();
    let pot = read_scalar_array(dir.join("np/lambs_30K.000000.pot")).unwrap();
    let snap = read_tipsy(
        dir.join("np/lambs_30K.000000"),
        &TipsyReadOptions::default(),
    )
    .unwrap();
    assert_eq!(snap.particles.len(), 30_000);
    // The same forces as the library call with dSoft = 0, bit for bit.
    let p = read_tipsy(&tipsy, &TipsyReadOptions::default())
        .unwrap()
        .particles;
    let lib = gravity(
        &p.pos,
        &p.mass,
        &vec![0.0; p.len()],
        &GravityOptions::default(),
    )
    .unwrap();
    assert!(
        acc == lib.acc && pot == lib.pot,
        "run and library forces differ"
    );
    // And within GASOLINE's bound of its direct sum.
    let d = read_vector_array(direct).unwrap();
    let rms = (acc
        .iter()
        .zip(&d)
        .map(|(a, b)| {
            let e2: f64 = (0..3).map(|k| (a[k] - b[k]).powi(2)).sum();
            e2 / (0..3).map(|k| b[k] * b[k]).sum::<f64>()
        })
        .sum::<f64>()
        / acc.len() as f64)
        .sqrt();
    assert!(rms <= 2e-3, "rms {rms}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn params_explain_lists_parameters_with_units_and_defaults() {
    let o = benzine(&std::env::temp_dir(), &["params", "--explain"]);
    assert!(o.status.success());
    let text = String::from_utf8_lossy(&o.stdout);
    for key in [
        "theta",
        "order",
        "max_rung",
        "eta",
        "omega_matter",
        "n_smooth",
        "softening",
    ] {
        assert!(text.contains(key), "{key} missing from --explain");
    }
    assert!(text.contains("0.7"), "theta's default missing");
}

#[test]
fn bad_parameters_and_inputs_are_errors_naming_the_key_or_offset() {
    let dir = scratch("bad");
    std::fs::write(dir.join("typo.toml"), "[gravity]\nthetta = 0.5\n").unwrap();
    let o = benzine(&dir, &["run", "typo.toml"]);
    assert!(!o.status.success());
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        err.contains("gravity.thetta") && err.contains("gravity.theta"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    std::fs::write(dir.join("range.toml"), "[gravity]\ntheta = 3.0\n").unwrap();
    let o = benzine(&dir, &["run", "range.toml"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("gravity.theta"),
        "{err}"
    );

    // A cut file of the binary's own making (no reference data needed).
    let o = benzine(&dir, &["ic", "plummer", "--n", "1000", "-o", "whole.std"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let bytes = std::fs::read(dir.join("whole.std")).unwrap();
    std::fs::write(dir.join("cut.std"), &bytes[..1000]).unwrap();
    std::fs::write(
        dir.join("cut.toml"),
        "[run]\ninput = \"cut.std\"\nn_steps = 1\ndt = 0.01\n",
    )
    .unwrap();
    let o = benzine(&dir, &["run", "cut.toml"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(
        !o.status.success() && err.contains("cut.std") && err.contains("byte"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");

    // --set: a bad key or value is an error naming it and `--set`.
    for (set, want) in [
        ("gravity.thetta=0.5", "gravity.theta"),
        ("gravity.theta=3.0", "gravity.theta"),
        ("gas.kernel=cubic", "gas.kernel"),
    ] {
        let o = benzine(&dir, &["run", "cut.toml", "--set", set]);
        let err = String::from_utf8_lossy(&o.stderr);
        assert!(
            !o.status.success() && err.contains(want) && err.contains("--set"),
            "{set}: {err}"
        );
        assert!(!err.contains("panicked"), "{err}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// `--set` changes the run as the same key in the file would: the same
/// bytes out.
#[test]
fn set_on_the_command_line_equals_the_key_in_the_file() {
    let dir = scratch("set");
    let o = benzine(
        &dir,
        &[
            "ic", "plummer", "--n", "2000", "--eps", "0.02", "-o", "p.std",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let base = "[run]\ninput = \"p.std\"\nn_steps = 2\ndt = 0.03125\n";
    std::fs::write(dir.join("a.toml"), format!("{base}output = \"a\"\n")).unwrap();
    std::fs::write(
        dir.join("b.toml"),
        format!("{base}output = \"b\"\n[gravity]\ntheta = 0.4\norder = 6\n"),
    )
    .unwrap();
    let o = benzine(
        &dir,
        &[
            "run",
            "a.toml",
            "--set",
            "gravity.theta=0.4",
            "--set",
            "gravity.order = 6",
            "--set",
            "run.output=c",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = benzine(&dir, &["run", "b.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let b = std::fs::read(dir.join("b.000002")).unwrap();
    let c = std::fs::read(dir.join("c.000002")).unwrap();
    assert!(b == c, "--set and the file's keys give different snapshots");
    // And it did change the run: theta 0.7 at order 4 is another result.
    let o = benzine(&dir, &["run", "a.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    assert!(std::fs::read(dir.join("a.000002")).unwrap() != b);
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn sigterm_writes_a_checkpoint_and_the_run_restarts_from_it() {
    let dir = scratch("term");
    let ic = benzine(
        &dir,
        &[
            "ic", "plummer", "--n", "20000", "--eps", "0.02", "-o", "pl.std",
        ],
    );
    assert!(ic.status.success());
    // Long enough that the signal arrives mid-run.
    std::fs::write(
        dir.join("pl.toml"),
        "[run]\ninput = \"pl.std\"\noutput = \"pl\"\nn_steps = 100000\ndt = 0.01\nmax_rung = 2\n[gravity]\nsoftening = 0.02\n",
    )
    .unwrap();
    let child = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(&dir)
        .args(["run", "pl.toml"])
        .stdout(std::process::Stdio::piped())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    // Wait for the first logged steps, then send SIGTERM with kill(1).
    std::thread::sleep(std::time::Duration::from_secs(3));
    let killed = Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    assert!(killed.success());
    let out = child.wait_with_output().unwrap();
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(out.status.success(), "exit {:?}: {err}", out.status);
    assert!(err.contains("stopped by a signal"), "{err}");
    let ck = dir.join("pl.chk");
    assert!(ck.exists(), "no checkpoint after SIGTERM: {err}");
    // No temporary file is left behind, and the checkpoint restarts.
    let leftovers: Vec<_> = std::fs::read_dir(&dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter(|e| e.file_name().to_string_lossy().contains("tmp"))
        .collect();
    assert!(leftovers.is_empty(), "temporary files left: {leftovers:?}");
    let first = read_checkpoint(&ck).unwrap();
    // The restart continues, and stops at the next signal (SIGINT this
    // time) with a checkpoint of its own.
    let child = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(&dir)
        .args(["run", "--restart", "pl.chk"])
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(2));
    Command::new("kill")
        .args(["-INT", &child.id().to_string()])
        .status()
        .unwrap();
    let out = child.wait_with_output().unwrap();
    assert!(
        out.status.success(),
        "restart: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let restarted = read_checkpoint(&ck).unwrap();
    assert!(
        restarted.step > first.step,
        "the restart took no step after step {}",
        first.step
    );
    // The state it stopped with is the uninterrupted run's at the same
    // step, bit for bit (every float64 of every particle).
    let again = dir.join("uninterrupted");
    std::fs::create_dir_all(&again).unwrap();
    std::fs::copy(dir.join("pl.std"), again.join("pl.std")).unwrap();
    std::fs::write(
        again.join("pl.toml"),
        format!(
            "[run]\ninput = \"pl.std\"\noutput = \"pl\"\nn_steps = {n}\ncheckpoint_interval = {n}\n\
             dt = 0.01\nmax_rung = 2\n[gravity]\nsoftening = 0.02\n",
            n = restarted.step
        ),
    )
    .unwrap();
    let o = benzine(&again, &["run", "pl.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let whole = read_checkpoint(&again.join("pl.chk")).unwrap();
    if let Some(d) = state_difference(&whole, &restarted) {
        panic!(
            "restarted at step {} and stopped at step {}: {d}",
            first.step, restarted.step
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The largest step `k` of the snapshots `base.%06d` in `dir`.
fn last_snapshot(dir: &Path, base: &str) -> Option<u64> {
    std::fs::read_dir(dir)
        .unwrap()
        .filter_map(|e| e.ok())
        .filter_map(|e| {
            let name = e.file_name().to_string_lossy().into_owned();
            name.strip_prefix(&format!("{base}."))?.parse::<u64>().ok()
        })
        .max()
}

/// Run `args` in `dir` and stop it with SIGTERM after `seconds`.
fn run_and_stop(dir: &Path, args: &[&str], seconds: u64) -> Output {
    let child = Command::new(env!("CARGO_BIN_EXE_benzine"))
        .current_dir(dir)
        .args(args)
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::piped())
        .spawn()
        .unwrap();
    std::thread::sleep(std::time::Duration::from_secs(seconds));
    Command::new("kill")
        .args(["-TERM", &child.id().to_string()])
        .status()
        .unwrap();
    child.wait_with_output().unwrap()
}

#[test]
fn a_checkpoint_restarts_on_another_rank_count() {
    let dir = scratch("reranks");
    let ic = benzine(
        &dir,
        &[
            "ic", "plummer", "--n", "3000", "--eps", "0.02", "-o", "pl.std",
        ],
    );
    assert!(ic.status.success());
    std::fs::write(
        dir.join("pl.toml"),
        "[run]\ninput = \"pl.std\"\noutput = \"pl\"\nn_steps = 1000000\ndt = 0.001\nmax_rung = 2\n\
         output_interval = 5\n[gravity]\nsoftening = 0.02\n",
    )
    .unwrap();
    let ics = read_tipsy(dir.join("pl.std"), &TipsyReadOptions::default()).unwrap();
    // Two ranks write the checkpoint; one and then three ranks continue it.
    let o = run_and_stop(&dir, &["run", "pl.toml", "--ranks", "2"], 3);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let mut last = last_snapshot(&dir, "pl").expect("no snapshot before the signal");
    for ranks in ["1", "3"] {
        let o = run_and_stop(&dir, &["run", "--restart", "pl.chk", "--ranks", ranks], 3);
        assert!(
            o.status.success(),
            "{ranks} ranks: {}",
            String::from_utf8_lossy(&o.stderr)
        );
        let now = last_snapshot(&dir, "pl").unwrap();
        assert!(now > last, "{ranks} ranks took no step after the restart");
        last = now;
        let snap = read_tipsy(
            dir.join(format!("pl.{now:06}")),
            &TipsyReadOptions::default(),
        )
        .unwrap();
        assert_eq!(snap.particles.len(), 3000);
        assert!(
            snap.particles.id.windows(2).all(|w| w[0] < w[1]),
            "ids lost or repeated"
        );
        // Another rank count builds other trees, so the bits differ from a
        // two-rank continuation; the state must still be the same
        // particles, with the initial conditions' masses to the bit.
        let c = read_checkpoint(&dir.join("pl.chk")).unwrap();
        assert_eq!(c.rank_counts.len(), ranks.parse::<usize>().unwrap());
        let mut by_id: Vec<_> = c.records.iter().map(|r| (r.id, r.mass)).collect();
        by_id.sort_by_key(|x| x.0);
        assert!(
            by_id
                .iter()
                .zip(&ics.particles.mass)
                .all(|((_, a), b)| a.to_bits() == b.to_bits())
                && by_id.len() == 3000,
            "{ranks} ranks: masses changed"
        );
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// A checkpoint's relative output path is the run's, from the folder it
/// started in: a restart from elsewhere fails at once, naming the folder,
/// rather than after its steps at the first write.
#[test]
fn a_restart_from_another_folder_fails_before_its_steps() {
    let dir = scratch("restart-folder");
    std::fs::create_dir_all(dir.join("o")).unwrap();
    let o = benzine(
        &dir,
        &[
            "ic", "plummer", "--n", "500", "--eps", "0.02", "-o", "p.std",
        ],
    );
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::write(
        dir.join("a.toml"),
        "[run]\ninput = \"p.std\"\noutput = \"o/p\"\nn_steps = 1\ndt = 0.01\n\
         checkpoint_interval = 1\n[gravity]\nsoftening = 0.02\n",
    )
    .unwrap();
    let o = benzine(&dir, &["run", "a.toml"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    let o = benzine(&dir.join("o"), &["run", "--restart", "p.chk"]);
    let err = String::from_utf8_lossy(&o.stderr);
    assert!(!o.status.success(), "{err}");
    assert!(
        err.contains("o/p") && err.contains("restart from that folder"),
        "{err}"
    );
    assert!(!err.contains("panicked"), "{err}");
    // From the folder the run started in, it restarts.
    let o = benzine(&dir, &["run", "--restart", "o/p.chk"]);
    assert!(o.status.success(), "{}", String::from_utf8_lossy(&o.stderr));
    std::fs::remove_dir_all(&dir).ok();
}
