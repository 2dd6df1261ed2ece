//! GASOLINE's own SPH problems run by benzine from their `.param` files,
//! judged against independent answers: the Sod shock tube against the
//! exact Riemann solution (and against GASOLINE's errors on it), the
//! Evrard collapse against energy conservation and GASOLINE's density
//! profile at the same step.

use std::path::{Path, PathBuf};

use benzine_integrate::Simulation;
use benzine_integrate::logger::{LogRecord, NullLogger};
use benzine_integrate::params::Params;
use benzine_mdl::threads::ThreadsMdl;

use crate::common::reference;
use crate::evrard::{
    EVRARD_BINS, EVRARD_MIN_COUNT, Softening, energies, median_density_profile,
    profile_max_difference, read_evrard,
};
use crate::sod::{read_sod, sod_errors_detailed};

/// A fresh scratch folder.
fn scratch(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("benzine-sph-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    std::fs::create_dir_all(&d).unwrap();
    d
}

/// Copy a reference problem's files into `dir` (shared/ is read-only and
/// GASOLINE's `.param` names its input relative to its folder).
fn copy_problem(src: &Path, files: &[&str], dir: &Path) {
    for f in files {
        std::fs::copy(src.join(f), dir.join(f)).unwrap();
    }
}

/// Run the `.param` file at `param` on one rank; returns the log records.
fn run_param(param: &Path, edit: impl FnOnce(&mut Params)) -> Vec<LogRecord> {
    let (mut params, _) = Params::from_file(param).unwrap();
    edit(&mut params);
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::from_input(&mdl, params).unwrap();
    sim.run(&mdl, &mut NullLogger, None).unwrap().records
}

/// GASOLINE's Sod tube, `shocktube.param` as it is: 400 steps of 0.01 on
/// one rung (iMaxRung 1), no gravity, periodic 30 x 2 x 2, alpha 2 with
/// the Balsara switch, nSmooth 64. At step 400 (t = 4) the mean absolute
/// errors of density, velocity and pressure for -8 < x < 8 against the
/// exact solution must be no larger than GASOLINE's own.
#[test]
fn sod_shock_tube_beats_gasoline() {
    let Some(src) = reference("flatiron-tests/sod_shocktube") else {
        return;
    };
    let dir = scratch("sod");
    copy_problem(&src, &["shocktube.param", "shocktube.std"], &dir);
    let records = run_param(&dir.join("shocktube.param"), |_| {});
    let (_, p) = read_sod(&dir.join("shocktube.000400"));
    let e = sod_errors_detailed(&p, 4.0);
    let (_, g) = read_sod(&src.join("shocktube.000400"));
    let eg = sod_errors_detailed(&g, 4.0);
    let de = (records.last().unwrap().total - records[0].total) / records[0].total;
    eprintln!(
        "sod t = 4: benzine rho {:.4} v {:.4} p {:.4} (n {}); GASOLINE's stored file {:.4} {:.4} \
         {:.4}; energy drift {de:.2e}",
        e.rho, e.v, e.p, e.n, eg.rho, eg.v, eg.p
    );
    // The bounds: GASOLINE rebuilt and rerun on this kind of
    // machine: 0.0150, 0.0259, 0.0189 (its stored shocktube.000400 gives
    // 0.0150, 0.0289, 0.0192; tests/validation/sod.rs). Measured here:
    // 0.0131, 0.0240, 0.0155; each bound is the smaller of the and
    // 1.2 times the measurement.
    assert!(e.rho <= 0.0150, "density error {}", e.rho);
    assert!(e.v <= 0.0259, "velocity error {}", e.v);
    assert!(e.p <= 0.0186, "pressure error {}", e.p);
    // Without gravity every pair force is equal and opposite and du/dt
    // conserves the pair's energy: the total is kept to the leapfrog's
    // error. Measured -5.0e-7 over the 400 steps; bound 1.2 times.
    assert!(de.abs() < 6e-7, "energy drift {de}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// ChaNGa's SPH build choices, which made the Evrard reference (its
/// `configure` defaults `RTFORCE` and `VSIGVISC`, with
/// `--enable-sph-kernel=wendland`; its density is a gather sum): compile-time
/// choices of the peer, so no `.param` key says so and they are set here.
/// docs/sph.md, "The Evrard profile".
fn changa_build(p: &mut Params) {
    p.gas.kernel = benzine_sph::Kernel::WendlandC4;
    p.gas.density_form = benzine_sph::DensityForm::Gather;
    p.gas.force_form = benzine_sph::ForceForm::RtForce;
    p.gas.viscosity = benzine_sph::Viscosity::SignalVelocity;
}

/// The Evrard collapse of the Flatiron workshop, `evrardcollapse.param` as
/// it is (30 steps of 0.0258 on up to 10 rungs, gravity and SPH, alpha 1,
/// beta 2, the Balsara switch, nSmooth 32, dhMinOverSoft 0.25, fast gas
/// below 30 percent active) with ChaNGa's SPH build, which made the
/// reference ([`changa_build`]; its stored densities are ChaNGa's gather
/// sum, `sph_density.rs`). At step 30 (t = 0.774): total energy conserved
/// to 1e-3, and the median radial density profile within 0.05 dex of
/// `evrardcollapse_cheat.000030`.
#[test]
fn evrard_collapse_energy_and_profile_against_gasoline() {
    let Some(src) = reference("flatiron-tests/evrardcollapse") else {
        return;
    };
    let dir = scratch("evrard");
    copy_problem(
        &src,
        &["evrardcollapse.param", "evrardcollapse_28721.std"],
        &dir,
    );
    let records = run_param(&dir.join("evrardcollapse.param"), changa_build);
    let (t, p) = read_evrard(&dir.join("evrardcollapse.000030"));
    let (t_g, g) = read_evrard(&src.join("evrardcollapse_cheat.000030"));
    assert!(
        (t - t_g).abs() < 1e-9,
        "t {t} against the reference's {t_g}"
    );
    // The energy by an independent direct sum (spline softening, as
    // GASOLINE's; tests/validation/evrard.rs) on the snapshots, and as the
    // run logs it (its tree potential).
    let (_, ic) = read_evrard(&dir.join("evrardcollapse_28721.std"));
    let e0 = energies(&ic, Softening::Spline).total();
    let e30 = energies(&p, Softening::Spline).total();
    let de_direct = (e30 - e0) / e0.abs();
    let de_log = (records.last().unwrap().total - records[0].total) / records[0].total.abs();
    let (worst, bins) = profile_max_difference(
        &median_density_profile(&p, EVRARD_BINS),
        &median_density_profile(&g, EVRARD_BINS),
        EVRARD_MIN_COUNT,
    );
    eprintln!(
        "evrard t = {t:.3}: energy drift {de_direct:.2e} (direct sum), {de_log:.2e} (log); \
         profile within {worst:.4} dex of the reference over {bins} bins"
    );
    // Energy: the bound 1e-3 (GASOLINE's own files: 3.7e-4);
    // measured 1.35e-4 (direct sum) and 1.34e-4 (log), guarded at 1.2
    // times the larger.
    assert!(de_direct.abs() < 1.62e-4, "energy drift {de_direct}");
    assert!(de_log.abs() < 1.62e-4, "energy drift {de_log}");
    // Profile: the bound is 0.05 dex; measured 0.0018 dex (every
    // one of the 20 bins, the particle counts per bin within 5 of the
    // reference's), guarded at 1.2 times. With benzine's default SPH
    // (GASOLINE 2004: M4, symmetric density, classic force, Monaghan
    // viscosity) it is 0.254 dex (docs/sph.md gives the profile by option).
    assert!(worst < 0.0022, "profile {worst} dex from the reference");
    let _ = std::fs::remove_dir_all(&dir);
}

/// GASOLINE's usual diffusion (`dThermalDiffusionCoeff` and
/// `dMetalDiffusionCoeff` 0.03, shear form, `dEtaDiffusion` 0.1) on the
/// Sod tube: the same bounds as without it must hold (errors against the
/// exact solution no larger than GASOLINE's; diffusion conserves energy,
/// so the same energy bound, 6e-7). Measured: 0.0131, 0.0240, 0.0155 and
/// an energy drift of -4.99e-7, the figures without diffusion to the digits
/// shown (a planar shock's `|S|` diffuses little across the tube). Run by
/// hand, not in CI: 720 s on the shared 2 cores, as long as the run
/// without it, for no new check of the method (the erf tests of
/// `sph_diffusion.rs` judge that):
///
/// `cargo test -p benzine-tests --test validation
/// sod_shock_tube_with_diffusion -- --ignored --nocapture`
#[test]
#[ignore]
fn sod_shock_tube_with_diffusion_still_beats_gasoline() {
    let Some(src) = reference("flatiron-tests/sod_shocktube") else {
        return;
    };
    let dir = scratch("sod-diffusion");
    copy_problem(&src, &["shocktube.param", "shocktube.std"], &dir);
    let records = run_param(&dir.join("shocktube.param"), |p| {
        p.gas.thermal_diffusion = 0.03;
        p.gas.metal_diffusion = 0.03;
    });
    let (_, p) = read_sod(&dir.join("shocktube.000400"));
    let e = sod_errors_detailed(&p, 4.0);
    let de = (records.last().unwrap().total - records[0].total) / records[0].total;
    eprintln!(
        "sod with diffusion 0.03, t = 4: rho {:.4} v {:.4} p {:.4} (n {}); energy drift {de:.2e}",
        e.rho, e.v, e.p, e.n
    );
    assert!(e.rho <= 0.0150, "density error {}", e.rho);
    assert!(e.v <= 0.0259, "velocity error {}", e.v);
    assert!(e.p <= 0.0186, "pressure error {}", e.p);
    assert!(de.abs() < 6e-7, "energy drift {de}");
    let _ = std::fs::remove_dir_all(&dir);
}

/// GASOLINE's Evrard collapse with its usual diffusion (coefficients
/// 0.03, shear form) and benzine's default SPH (GASOLINE 2004's): the
/// bounds of that SPH without diffusion (energy 1.8e-4, within the issue's
/// 1e-3, from its measured 1.5e-4; profile 0.31 dex from its 0.254, the
/// reference being ChaNGa's build, docs/sph.md) must hold.
/// Measured: energy drift 1.52e-4 (direct sum) and 1.51e-4 (log), profile
/// 0.2538 dex (without diffusion 1.51e-4, 1.50e-4, 0.2543). Run by hand,
/// not in CI, for CI's time alone: it costs what the run without
/// diffusion costs (`benzine run`, 30 steps, 2 threads: 4,025,150 force
/// evaluations and 299 CPU-s against 4,026,633 and 309 CPU-s; the 19 min
/// once reported here was the shared machine's load, docs/sph.md):
///
/// `cargo test -p benzine-tests --test validation
/// evrard_collapse_with_diffusion -- --ignored --nocapture`
#[test]
#[ignore]
fn evrard_collapse_with_diffusion_conserves_energy() {
    let Some(src) = reference("flatiron-tests/evrardcollapse") else {
        return;
    };
    let dir = scratch("evrard-diffusion");
    copy_problem(
        &src,
        &["evrardcollapse.param", "evrardcollapse_28721.std"],
        &dir,
    );
    let records = run_param(&dir.join("evrardcollapse.param"), |p| {
        p.gas.thermal_diffusion = 0.03;
        p.gas.metal_diffusion = 0.03;
    });
    let (_, p) = read_evrard(&dir.join("evrardcollapse.000030"));
    let (_, g) = read_evrard(&src.join("evrardcollapse_cheat.000030"));
    let (_, ic) = read_evrard(&dir.join("evrardcollapse_28721.std"));
    let e0 = energies(&ic, Softening::Spline).total();
    let e30 = energies(&p, Softening::Spline).total();
    let de_direct = (e30 - e0) / e0.abs();
    let de_log = (records.last().unwrap().total - records[0].total) / records[0].total.abs();
    let (worst, bins) = profile_max_difference(
        &median_density_profile(&p, EVRARD_BINS),
        &median_density_profile(&g, EVRARD_BINS),
        EVRARD_MIN_COUNT,
    );
    eprintln!(
        "evrard with diffusion 0.03: energy drift {de_direct:.2e} (direct sum), {de_log:.2e} \
         (log); profile within {worst:.4} dex of GASOLINE's over {bins} bins"
    );
    assert!(de_direct.abs() < 1.8e-4, "energy drift {de_direct}");
    assert!(de_log.abs() < 1.8e-4, "energy drift {de_log}");
    assert!(worst < 0.31, "profile {worst} dex from GASOLINE's");
    let _ = std::fs::remove_dir_all(&dir);
}

/// Every float64 of the state that SPH computes or evolves, as bits.
fn state_bits(p: &benzine_particles::Particles) -> Vec<u64> {
    let g = p.gas.as_ref().unwrap();
    let mut v = Vec::new();
    for i in 0..p.len() {
        v.extend(
            p.pos[i]
                .iter()
                .chain(&p.vel[i])
                .chain(&p.acc[i])
                .map(|x| x.to_bits()),
        );
        v.extend(
            [
                g.u[i],
                g.rho[i],
                g.h[i],
                g.du_dt[i],
                g.u_pred[i],
                g.dt[i],
                p.pot[i],
            ]
            .iter()
            .map(|x| x.to_bits()),
        );
    }
    v
}

/// The state after `steps` steps of the problem `param` (its parameters
/// changed by `edit`) on `threads` rayon threads.
fn bits_after(param: &Path, edit: fn(&mut Params), steps: u64, threads: usize) -> Vec<u64> {
    benzine_mdl::on_threads(threads, || {
        let (mut params, _) = Params::from_file(param).unwrap();
        edit(&mut params);
        params.run.n_steps = steps;
        params.run.output_interval = 0;
        params.run.output = param.with_extension(format!("t{threads}"));
        let mdl = ThreadsMdl::single();
        let mut sim = Simulation::from_input(&mdl, params).unwrap();
        for _ in 0..steps {
            sim.step(&mdl).unwrap();
        }
        state_bits(sim.particles())
    })
}

/// Neighbour lists, densities and forces do not depend on the thread
/// count: the Sod tube (one rung, no gravity) and the Evrard collapse
/// (gravity, rungs, fast gas), the latter also with ChaNGa's build (gather
/// density, RT force), give the same bits on 1, 2 and 3 threads.
#[test]
fn sph_runs_do_not_depend_on_the_thread_count() {
    let unchanged: fn(&mut Params) = |_| {};
    for (name, dir, files, param, edit, steps) in [
        (
            "sod",
            "flatiron-tests/sod_shocktube",
            &["shocktube.param", "shocktube.std"][..],
            "shocktube.param",
            unchanged,
            3,
        ),
        (
            "evrard",
            "flatiron-tests/evrardcollapse",
            &["evrardcollapse.param", "evrardcollapse_28721.std"][..],
            "evrardcollapse.param",
            unchanged,
            4,
        ),
        (
            "evrard-changa",
            "flatiron-tests/evrardcollapse",
            &["evrardcollapse.param", "evrardcollapse_28721.std"][..],
            "evrardcollapse.param",
            changa_build as fn(&mut Params),
            4,
        ),
    ] {
        let Some(src) = reference(dir) else {
            return;
        };
        let d = scratch(&format!("threads-{name}"));
        copy_problem(&src, files, &d);
        let one = bits_after(&d.join(param), edit, steps, 1);
        for threads in [2, 3] {
            let other = bits_after(&d.join(param), edit, steps, threads);
            let differ = one.iter().zip(&other).filter(|(a, b)| a != b).count();
            assert_eq!(
                differ, 0,
                "{name}: {differ} values differ on {threads} threads"
            );
        }
        eprintln!(
            "{name}: {} values the same on 1, 2 and 3 threads",
            one.len()
        );
        let _ = std::fs::remove_dir_all(&d);
    }
}

/// The experiment behind docs/sph.md's table of the Evrard profile by
/// option (not a check: run by hand): GASOLINE's `.param` file with the
/// kernel `EVR_KERNEL` (m4, wendland_c2, wendland_c4), and with
/// `EVR_GEOMETRIC`, `EVR_RT`, `EVR_GATHER`, `EVR_VSIG` or `EVR_NOGAS`
/// set, the geometric force, ChaNGa's RTFORCE, ChaNGa's gather density,
/// the signal-velocity viscosity or no SPH at all; prints the profile's
/// difference from GASOLINE's bin by bin.
///
/// `EVR_KERNEL=wendland_c4 cargo test -p benzine-tests --test validation
/// evrard_profile_by_option -- --ignored --nocapture`
#[test]
#[ignore]
fn evrard_profile_by_option() {
    let k = std::env::var("EVR_KERNEL").unwrap_or_else(|_| "m4".to_string());
    let src = reference("flatiron-tests/evrardcollapse").unwrap();
    let dir = scratch(&format!("evrard-option-{k}"));
    copy_problem(
        &src,
        &["evrardcollapse.param", "evrardcollapse_28721.std"],
        &dir,
    );
    let records = run_param(&dir.join("evrardcollapse.param"), |p| {
        p.gas.kernel = benzine_sph::Kernel::from_name(&k).unwrap();
        if std::env::var_os("EVR_NOGAS").is_some() {
            p.gas.enabled = false;
        }
        if std::env::var_os("EVR_GEOMETRIC").is_some() {
            p.gas.force_form = benzine_sph::ForceForm::Geometric;
        }
        if std::env::var_os("EVR_RT").is_some() {
            p.gas.force_form = benzine_sph::ForceForm::RtForce;
        }
        if std::env::var_os("EVR_GATHER").is_some() {
            p.gas.density_form = benzine_sph::DensityForm::Gather;
        }
        if std::env::var_os("EVR_VSIG").is_some() {
            p.gas.viscosity = benzine_sph::Viscosity::SignalVelocity;
        }
    });
    let (_, p) = read_evrard(&dir.join("evrardcollapse.000030"));
    let (_, g) = read_evrard(&src.join("evrardcollapse_cheat.000030"));
    let pa = median_density_profile(&p, EVRARD_BINS);
    let pg = median_density_profile(&g, EVRARD_BINS);
    for (x, y) in pa.iter().zip(&pg) {
        println!(
            "r {:.4}: diff {:+.4} ({} {})",
            x.r_lo,
            x.median_log_rho - y.median_log_rho,
            x.count,
            y.count
        );
    }
    let e = energies(&p, Softening::Spline);
    println!(
        "{k}: K {:.5} W {:.5} U {:.5}; dE log {:.2e}",
        e.kinetic,
        e.potential,
        e.thermal,
        (records.last().unwrap().total - records[0].total) / records[0].total.abs()
    );
}
