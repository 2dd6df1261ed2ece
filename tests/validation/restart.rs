//! Checkpoint and restart: a run restarted from a checkpoint has the same
//! float64 state, bit for bit, at every step as the run that never stopped,
//! and writes the same snapshot byte for byte (P = 1 and P = 2 ranks; one
//! ulp of one velocity changed in the checkpoint is caught); SIGTERM makes a run checkpoint and stop cleanly; a
//! damaged checkpoint is an error naming the file and byte offset; and P =
//! 1 and P = 2 give the same physics.

use std::path::{Path, PathBuf};

use benzine_integrate::checkpoint::{Checkpoint, read_checkpoint, state_difference};
use benzine_integrate::hydro::Hydro;
use benzine_integrate::logger::{LogRecord, Logger, NullLogger};
use benzine_integrate::params::Params;
use benzine_integrate::stop::StopFlag;
use benzine_integrate::{IntegrateError, RunOutcome, Simulation};
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_mdl::Mdl;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::Particles;
use benzine_particles::plummer::plummer;

fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-restart-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn params(out: &Path, n_steps: u64, checkpoint_interval: u64) -> Params {
    let mut p = Params::default();
    p.run.output = out.to_path_buf();
    p.run.n_steps = n_steps;
    p.run.dt = 0.125;
    p.run.max_rung = 4;
    p.run.eta = 0.15;
    p.run.checkpoint_interval = checkpoint_interval;
    p.run.output_interval = 0;
    p
}

/// This rank's share of a 2000-particle Plummer sphere (contiguous in id).
fn share<M: Mdl>(mdl: &M) -> Particles {
    let all = plummer(2000, 1.0, 1.0, 0.03, 9).to_records();
    let (r, p) = (mdl.rank().0, mdl.size());
    let n = all.len();
    Particles::from_records(&all[n * r / p..n * (r + 1) / p])
}

/// Reads the checkpoint the run has just written after every logged step
/// (`run.checkpoint_interval` 1, `run.log_interval` 1): the float64 state
/// of every particle at every step. Rank 0 logs, after its own write.
struct StateRecorder {
    checkpoint: PathBuf,
    states: Vec<Checkpoint>,
}

impl Logger for StateRecorder {
    fn log(&mut self, r: &LogRecord) {
        if let Ok(c) = read_checkpoint(&self.checkpoint)
            && c.step == r.step
        {
            self.states.push(c);
        }
    }
    fn message(&mut self, _: &str) {}
}

/// Run `sim` to its end, returning its outcome and the state before the
/// first step and at the end of every step (rank 0; empty on the others).
fn run_recording<M: Mdl, H: Hydro>(
    mdl: &M,
    sim: &mut Simulation<H>,
) -> (RunOutcome, Vec<Checkpoint>) {
    let start = sim.checkpoint(mdl).unwrap();
    let mut rec = StateRecorder {
        checkpoint: sim.checkpoint_path(),
        states: Vec::new(),
    };
    let out = sim.run(mdl, &mut rec, None).unwrap();
    let mut states = rec.states;
    if mdl.rank().0 == 0 {
        // The restart's own first record reads the file it started from.
        states.retain(|c| c.step != start.step);
        states.insert(0, start);
    }
    (out, states)
}

/// The first step, particle and field whose bits differ between the
/// restarted run's states and the uninterrupted run's at the same steps.
fn first_difference(whole: &[Checkpoint], restarted: &[Checkpoint]) -> Option<String> {
    assert!(!restarted.is_empty());
    restarted.iter().find_map(|r| {
        let w = whole
            .iter()
            .find(|w| w.step == r.step)
            .unwrap_or_else(|| panic!("no uninterrupted state at step {}", r.step));
        state_difference(w, r)
    })
}

/// How a restart test tampers with the checkpoint before continuing it.
#[derive(Clone, Copy, PartialEq)]
enum Tamper {
    None,
    /// One ulp more in one particle's x velocity (the fastest particle's,
    /// whose step-k velocity is read back as it was written).
    OneUlp,
}

/// `criteria`: also GravStep and DensityStep, whose per-particle inputs
/// (the walk's closest pair, the neighbour density) are not in the
/// checkpoint and are recomputed from its positions on restart.
fn restart_is_bit_identical(ranks: usize, criteria: bool) {
    restart_is_bit_identical_with(ranks, criteria, None, Tamper::None);
}

/// [`restart_is_bit_identical`] with the relative opening criterion at
/// `rel_tol` when given (its previous accelerations are the checkpoint's).
/// The float64 state of every particle (the checkpoint's records:
/// positions, velocities, accelerations, potentials, rungs, gas fields) is
/// compared bit for bit at the restart and after every step to the end,
/// then the final snapshot byte for byte and the logs.
fn restart_is_bit_identical_with(
    ranks: usize,
    criteria: bool,
    rel_tol: Option<f64>,
    tamper: Tamper,
) {
    let dir = scratch(&format!(
        "p{ranks}-{criteria}-{}-{}",
        rel_tol.is_some(),
        tamper == Tamper::OneUlp
    ));
    let params = |out: &Path, n| {
        let mut p = params(out, n, 1);
        if criteria {
            p.run.grav_step = true;
            p.run.density_step = true;
            p.run.eta = 0.05;
        }
        p.gravity.rel_tol = rel_tol;
        p
    };
    let (n, k) = (6, 3);
    // The run that never stops (it checkpoints every step and goes on).
    let whole = dir.join("whole");
    let out = ThreadsMdl::run(ranks, |mdl| {
        let mut sim = Simulation::new(params(&whole, n), share(mdl)).unwrap();
        run_recording(mdl, &mut sim)
    });
    let (o, whole_states) = &out[0];
    assert_eq!(o.checkpoints.len(), n as usize, "a checkpoint every step");
    assert_eq!(whole_states.len(), n as usize + 1, "steps 0 to {n}");
    // Keep the step-k checkpoint: run a second time to step k only.
    let first = dir.join("first");
    ThreadsMdl::run(ranks, |mdl| {
        let mut sim = Simulation::new(params(&first, k), share(mdl)).unwrap();
        sim.run(mdl, &mut NullLogger, None).unwrap()
    });
    // Restart from it with the full step count.
    let ck = PathBuf::from(format!("{}.chk", first.display()));
    let out2 = ThreadsMdl::run(ranks, |mdl| {
        let mut c = read_checkpoint(&ck).unwrap();
        assert_eq!(c.step, k);
        c.params.run.n_steps = n;
        if tamper == Tamper::OneUlp {
            let fastest = (0..c.records.len())
                .max_by(|&i, &j| {
                    c.records[i].vel[0]
                        .abs()
                        .total_cmp(&c.records[j].vel[0].abs())
                })
                .unwrap();
            let v = &mut c.records[fastest].vel[0];
            *v = f64::from_bits(v.to_bits() + 1);
        }
        let mut sim =
            Simulation::from_checkpoint(mdl, c, benzine_integrate::hydro::NoHydro).unwrap();
        run_recording(mdl, &mut sim)
    });
    let (o2, restarted_states) = &out2[0];
    assert_eq!(
        restarted_states.len(),
        (n - k) as usize + 1,
        "steps {k} to {n}"
    );
    if tamper == Tamper::OneUlp {
        // Caught at the restart, and still there at the end (measured: the
        // ulp has spread to other particles' accelerations by step 6).
        for r in [&restarted_states[0], restarted_states.last().unwrap()] {
            let w = whole_states.iter().find(|w| w.step == r.step).unwrap();
            let d = state_difference(w, r);
            eprintln!("one ulp at step {k}, compared at step {}: {d:?}", r.step);
            assert!(d.is_some(), "step {}: one ulp went unseen", r.step);
        }
        assert!(first_difference(whole_states, restarted_states).is_some());
        std::fs::remove_dir_all(&dir).unwrap();
        return;
    }
    if let Some(d) = first_difference(whole_states, restarted_states) {
        panic!("P = {ranks}: the restarted run's float64 state differs: {d}");
    }
    let a = std::fs::read(o.snapshots.last().unwrap()).unwrap();
    let b = std::fs::read(o2.snapshots.last().unwrap()).unwrap();
    assert!(
        o2.snapshots
            .last()
            .unwrap()
            .ends_with(format!("first.{n:06}"))
    );
    assert_eq!(a.len(), b.len());
    assert!(
        a == b,
        "P = {ranks}: restarted snapshot differs from the uninterrupted one"
    );
    // The logs agree too (energies, momenta, rungs, force counts).
    // Wall times and cache traffic depend on scheduling (each rayon worker
    // keeps its own memo of remote cells), not on the physics.
    let strip = |r: &LogRecord| LogRecord {
        wall: Default::default(),
        cache: Default::default(),
        ..r.clone()
    };
    for (x, y) in o.records[k as usize + 1..].iter().zip(&o2.records[1..]) {
        assert_eq!(strip(x), strip(y));
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

/// The comparison itself: one ulp more in one float64 velocity of the
/// checkpoint a run restarts from makes the restart test fail.
#[test]
fn restart_comparison_catches_one_ulp_in_one_velocity() {
    restart_is_bit_identical_with(1, false, None, Tamper::OneUlp);
    restart_is_bit_identical_with(2, false, None, Tamper::OneUlp);
}

#[test]
fn restart_is_bit_identical_one_rank() {
    restart_is_bit_identical(1, false);
}

#[test]
fn restart_is_bit_identical_with_grav_and_density_steps() {
    restart_is_bit_identical(1, true);
    restart_is_bit_identical(2, true);
}

/// The relative criterion takes its previous accelerations from the
/// checkpoint, and GravStep's pairs are theta's: still bit for bit.
#[test]
fn restart_is_bit_identical_with_the_relative_criterion() {
    restart_is_bit_identical_with(1, true, Some(0.005), Tamper::None);
    restart_is_bit_identical_with(2, true, Some(0.005), Tamper::None);
}

#[test]
fn restart_is_bit_identical_two_ranks() {
    restart_is_bit_identical(2, false);
}

#[test]
fn one_and_two_ranks_agree() {
    // Different ranks build different trees, so forces differ at the tree's
    // own error (theta 0.7, order 4: rms ~2.6e-3, max ~5e-2 relative), not
    // bit for bit. After 4 steps of 0.125 (t = 0.5, a sixth of a crossing
    // time) positions differ by ~err |a| t^2 / 2 with |a| ~ 0.3: rms ~1e-4,
    // max ~2e-3; energies by the tree's potential error (~5e-4 relative).
    let dir = scratch("parity");
    let mut snaps = Vec::new();
    let mut energies = Vec::new();
    for ranks in [1, 2] {
        let out = dir.join(format!("p{ranks}"));
        let res = ThreadsMdl::run(ranks, |mdl| {
            let mut sim = Simulation::new(params(&out, 4, 0), share(mdl)).unwrap();
            sim.run(mdl, &mut NullLogger, None).unwrap()
        });
        let r = &res[0];
        energies.push((r.records[0].total, r.records.last().unwrap().total));
        snaps.push(read_tipsy(r.snapshots.last().unwrap(), &TipsyReadOptions::default()).unwrap());
    }
    let (a, b) = (&snaps[0].particles, &snaps[1].particles);
    assert_eq!(a.len(), b.len());
    let mut worst = 0.0f64;
    let mut sum2 = 0.0;
    for i in 0..a.len() {
        for k in 0..3 {
            let d = (a.pos[i][k] - b.pos[i][k]).abs();
            worst = worst.max(d);
            sum2 += d * d;
        }
    }
    let rms = (sum2 / a.len() as f64).sqrt();
    let de0 = (energies[0].0 - energies[1].0) / energies[0].0.abs();
    let de1 = (energies[0].1 - energies[1].1) / energies[0].1.abs();
    eprintln!(
        "P = 1 vs 2: position difference rms {rms:.3e}, max {worst:.3e}; energy {de0:.2e} \
         at start, {de1:.2e} at end"
    );
    // Measured: rms 1.190e-5, max 2.509e-4; energies 3.47e-6 and
    // -3.88e-6. Bounds 1.2 times (the estimates above, 2e-4, 2e-3 and
    // 1e-3, were the bounds before).
    assert!(
        rms < 1.43e-5 && worst < 3.0e-4,
        "positions differ by rms {rms:e}, max {worst:e}"
    );
    assert!(de0.abs() < 4.2e-6 && de1.abs() < 4.7e-6, "{de0} {de1}");
    std::fs::remove_dir_all(&dir).unwrap();
}

/// Raises SIGTERM when it sees step 2 logged: the signal arrives in the
/// middle of a run, deterministically.
struct Terminator {
    raised: bool,
}

impl Logger for Terminator {
    fn log(&mut self, r: &LogRecord) {
        if r.step == 2 && !self.raised {
            self.raised = true;
            signal_hook::low_level::raise(signal_hook::consts::SIGTERM).unwrap();
        }
    }
    fn message(&mut self, _: &str) {}
}

#[test]
fn sigterm_writes_a_checkpoint_and_stops() {
    // The handler only sets this test's flag (other tests pass no flag, so
    // they cannot be stopped by it); it is removed when `stop` drops.
    let dir = scratch("sigterm");
    let out = dir.join("run");
    let stop = StopFlag::install().unwrap();
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params(&out, 10, 0), share(&mdl)).unwrap();
    let res = sim
        .run(&mdl, &mut Terminator { raised: false }, Some(&stop))
        .unwrap();
    assert!(stop.is_set());
    drop(stop);
    assert!(res.interrupted);
    assert_eq!(
        sim.step_number(),
        2,
        "stopped at the end of the signalled step"
    );
    assert_eq!(res.checkpoints.len(), 1);
    let ck = benzine_integrate::checkpoint::read_checkpoint(&res.checkpoints[0]).unwrap();
    assert_eq!(ck.step, 2);
    assert_eq!(ck.records.len(), 2000);
    // The checkpoint continues the run: restart it and finish.
    let mut again = Simulation::restart(&mdl, &res.checkpoints[0]).unwrap();
    let done = again.run(&mdl, &mut NullLogger, None).unwrap();
    assert!(!done.interrupted);
    assert_eq!(again.step_number(), 10);
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn damaged_checkpoints_are_errors_never_panics() {
    let dir = scratch("damaged");
    let out = dir.join("run");
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params(&out, 1, 1), share(&mdl)).unwrap();
    let res = sim.run(&mdl, &mut NullLogger, None).unwrap();
    let good = std::fs::read(&res.checkpoints[0]).unwrap();
    let bad = dir.join("bad.chk");
    // Truncated anywhere: an error naming the file and the offset where the
    // file ends.
    for cut in [
        0,
        7,
        30,
        103,
        500,
        good.len() / 2,
        good.len() - 9,
        good.len() - 1,
    ] {
        std::fs::write(&bad, &good[..cut]).unwrap();
        let e = Simulation::restart(&mdl, &bad)
            .err()
            .expect("truncated file accepted");
        let msg = e.to_string();
        assert!(
            matches!(e, IntegrateError::Checkpoint { offset, .. } if offset == cut as u64),
            "{msg}"
        );
        assert!(
            msg.contains("bad.chk") && msg.contains(&format!("byte offset {cut}")),
            "{msg}"
        );
    }
    // A flipped bit in the particle data: the checksum names it.
    let mut flipped = good.clone();
    let at = good.len() - 100;
    flipped[at] ^= 1;
    std::fs::write(&bad, &flipped).unwrap();
    let msg = Simulation::restart(&mdl, &bad).err().unwrap().to_string();
    assert!(msg.contains("checksum"), "{msg}");
    // Not a checkpoint at all, and a missing file.
    std::fs::write(&bad, b"# benzine parameters\n[run]\n").unwrap();
    let msg = Simulation::restart(&mdl, &bad).err().unwrap().to_string();
    assert!(msg.contains("not a benzine checkpoint"), "{msg}");
    let msg = Simulation::restart(&mdl, dir.join("absent.chk"))
        .err()
        .unwrap()
        .to_string();
    assert!(msg.contains("absent.chk"), "{msg}");
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn input_is_read_on_rank_zero_and_dealt_out() {
    // A Tipsy file read by from_input on two ranks and written straight
    // back (sorted by id, velocities dx/dt, phi from the file) is the same
    // file, byte for byte; the run then steps on both ranks.
    let dir = scratch("input");
    let ics = dir.join("ics.std");
    let p = plummer(500, 1.0, 1.0, 0.02, 4);
    benzine_io::tipsy::write_tipsy(&ics, 0.5, &p, &Default::default()).unwrap();
    let mut params = params(&dir.join("run"), 1, 0);
    params.run.input = Some(ics.clone());
    let back = dir.join("back.std");
    let counts = ThreadsMdl::run(2, |mdl| {
        let mut sim = Simulation::from_input(mdl, params.clone()).unwrap();
        assert_eq!(sim.time(), 0.5, "the header time is the start");
        sim.write_snapshot(mdl, &back).unwrap();
        let n = sim.particles().len();
        let out = sim.run(mdl, &mut NullLogger, None).unwrap();
        (n, out.records.len())
    });
    assert_eq!(counts, vec![(250, 2), (250, 2)]);
    assert!(std::fs::read(&ics).unwrap() == std::fs::read(&back).unwrap());
    // A missing input is an error on every rank, naming the file there.
    params.run.input = Some(dir.join("missing.std"));
    let errs = ThreadsMdl::run(2, |mdl| {
        Simulation::from_input(mdl, params.clone())
            .err()
            .unwrap()
            .to_string()
    });
    assert!(errs[0].contains("missing.std"), "{}", errs[0]);
    assert!(errs[1].contains("another rank"), "{}", errs[1]);
    std::fs::remove_dir_all(&dir).unwrap();
}
