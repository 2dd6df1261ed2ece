//! Hierarchical time steps: a tight binary that needs 2^8 smaller steps
//! than its host cloud, integrated on rungs, against the same system with
//! every particle on the smallest step.

use benzine_integrate::Simulation;
use benzine_integrate::logger::LogRecord;
use benzine_integrate::params::Params;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::plummer;
use benzine_particles::{Kind, Particles};

/// Base step and deepest rung: the smallest step is 1/8 / 256.
const DT: f64 = 0.125;
const MAX_RUNG: u8 = 8;
const BASE_STEPS: u64 = 2;

/// A 1000-particle Plummer sphere (M = 1, a = 1, eps = 0.05) with a binary
/// of two 0.01 masses, separation 0.008, softening 1e-4 (so Newtonian:
/// 0.008 > 2 eps), on a circular orbit at the centre. EpsAccStep gives the
/// binary eta sqrt(1e-4 / 156) = 8e-4 eta against ~0.4 eta for the cloud.
fn system() -> Particles {
    let mut p = plummer(1000, 1.0, 1.0, 0.05, 7);
    let (m, d): (f64, f64) = (0.01, 0.008);
    let v = (m / (2.0 * d)).sqrt();
    p.push(
        Kind::Dark,
        1000,
        [0.5 * d, 0.0, 0.0],
        [0.0, v, 0.0],
        m,
        1e-4,
    );
    p.push(
        Kind::Dark,
        1001,
        [-0.5 * d, 0.0, 0.0],
        [0.0, -v, 0.0],
        m,
        1e-4,
    );
    p
}

/// Run with rungs (criterion accuracy `eta`), or with every particle on
/// the smallest step (`eta = None`: base step DT / 2^MAX_RUNG, one rung).
fn run(eta: Option<f64>) -> (Particles, Vec<LogRecord>) {
    let mut params = Params::default();
    params.gravity.theta = 0.5;
    match eta {
        Some(eta) => {
            params.run.dt = DT;
            params.run.max_rung = MAX_RUNG;
            params.run.eta = eta;
        }
        None => {
            params.run.dt = DT / f64::from(1u32 << MAX_RUNG);
            params.run.max_rung = 0;
            params.run.eps_acc_step = false;
        }
    }
    let steps = match eta {
        Some(_) => BASE_STEPS,
        None => BASE_STEPS << MAX_RUNG,
    };
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, system()).unwrap();
    let mut recs = Vec::new();
    for _ in 0..steps {
        recs.push(sim.step(&mdl).unwrap());
    }
    let mut p = sim.particles().clone();
    let order: Vec<usize> = {
        let mut o: Vec<usize> = (0..p.len()).collect();
        o.sort_by_key(|&i| p.id[i]);
        o
    };
    p.permute(&order);
    (p, recs)
}

fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    ((a[0] - b[0]).powi(2) + (a[1] - b[1]).powi(2) + (a[2] - b[2]).powi(2)).sqrt()
}

/// RMS position difference of the cloud, and the difference of the
/// binary's separation vector relative to its length.
fn differences(a: &Particles, b: &Particles) -> (f64, f64) {
    let n = 1000;
    let rms = ((0..n)
        .map(|i| dist(a.pos[i], b.pos[i]).powi(2))
        .sum::<f64>()
        / n as f64)
        .sqrt();
    let sep = |p: &Particles| {
        let (x, y) = (p.pos[1000], p.pos[1001]);
        [x[0] - y[0], x[1] - y[1], x[2] - y[2]]
    };
    let (sa, sb) = (sep(a), sep(b));
    (rms, dist(sa, sb) / dist(sb, [0.0; 3]))
}

#[test]
fn rungs_match_the_smallest_step_with_far_fewer_forces() {
    let t0 = std::time::Instant::now();
    let (reference, ref_recs) = run(None);
    let t1 = std::time::Instant::now();
    let (fine, fine_recs) = run(Some(0.1));
    let (coarse, coarse_recs) = run(Some(0.2));
    eprintln!(
        "wall: all-smallest {:.2}s, rung runs {:.2}s",
        (t1 - t0).as_secs_f64(),
        t1.elapsed().as_secs_f64()
    );
    let evals = |r: &[LogRecord]| r.iter().map(|x| x.force_evaluations).sum::<u64>();
    let (e_ref, e_fine, e_coarse) = (evals(&ref_recs), evals(&fine_recs), evals(&coarse_recs));
    let (cloud_fine, bin_fine) = differences(&fine, &reference);
    let (cloud_coarse, bin_coarse) = differences(&coarse, &reference);
    let last = fine_recs.last().unwrap();
    eprintln!(
        "rungs at the end (eta 0.1): {:?}; force evaluations: all-smallest {e_ref}, \
         eta 0.1 {e_fine} ({:.0}x fewer), eta 0.2 {e_coarse}",
        last.rung_counts,
        e_ref as f64 / e_fine as f64
    );
    eprintln!(
        "vs all-smallest: cloud rms position difference eta 0.1 {cloud_fine:.3e}, 0.2 \
         {cloud_coarse:.3e} (ratio {:.2}); binary separation {bin_fine:.3e}, {bin_coarse:.3e}",
        cloud_coarse / cloud_fine
    );
    // The binary really sits 2^10 below the base step, and no cloud
    // particle sits on rung 0 in either run (so doubling eta moves every
    // cloud particle up exactly one rung: halving every step).
    for recs in [&fine_recs, &coarse_recs] {
        for r in recs.iter() {
            assert!(
                r.rung_counts[usize::from(MAX_RUNG)] >= 2,
                "binary not on the deepest rung"
            );
        }
    }
    assert!(
        e_ref >= 10 * e_fine,
        "only {e_ref} / {e_fine} fewer evaluations"
    );
    // Within the method's error: the difference to the all-smallest-step
    // run is the cloud's own leapfrog error, which is second order in its
    // step, so doubling every step (eta 0.1 -> 0.2) multiplies it by 4.
    // The band [3, 5] allows the O(dt^4) term and the few particles whose
    // criterion sits at a rung boundary (they switch at slightly different
    // times).
    let ratio = cloud_coarse / cloud_fine;
    assert!((3.0..5.0).contains(&ratio), "cloud error ratio {ratio}");
    // The binary takes the very same steps in every run; what reaches it
    // is the cloud's error, mostly through the one or two cloud particles
    // passing close to it on rungs 4-5 (a distant cloud's tidal force, ~G
    // M_core d / r^3, is far below its internal 156 and changes its orbit by
    // ~1e-8). Those errors are second order in the cloud's steps too, so
    // the binary's must fall at least 3x from eta 0.2 to 0.1 (measured
    // 13x: an encounter's error grows faster than dt^2 once its step is a
    // sizeable part of the encounter), and stay a small fraction of the
    // separation (measured 1.6e-5).
    assert!(
        bin_fine * 3.0 < bin_coarse,
        "binary error {bin_fine:e} vs {bin_coarse:e}"
    );
    assert!(
        bin_fine < 5e-5,
        "binary separation differs by {bin_fine:e} of itself"
    );
    // And the energies agree: the all-smallest-step run's own error is
    // ~(256)^2 times smaller, so the difference is the rung run's error:
    // the cloud's leapfrog at steps dt ~ 0.03 against dynamical times ~1,
    // of order (dt / t_dyn)^2 / 10 = 1e-4 at most (measured 1.3e-5).
    let de = (last.total - ref_recs.last().unwrap().total) / ref_recs[0].total.abs();
    eprintln!("energy difference to the all-smallest run: {de:.3e}");
    assert!(de.abs() < 1e-4, "energy differs by {de:e}");
}

/// GravStep alone (EpsAccStep off) puts the binary deep and the cloud
/// shallow: the binary's eta sqrt(r^3 / (m_1 + m_2)) = 0.2 sqrt(0.008^3 /
/// 0.02) = 1.01e-3, the cloud's closest pairs ~1e-2 or more.
#[test]
fn grav_step_puts_the_binary_on_a_deep_rung() {
    let mut params = Params::default();
    params.gravity.theta = 0.5;
    params.run.dt = DT;
    params.run.max_rung = MAX_RUNG;
    params.run.eta = 0.2;
    params.run.eps_acc_step = false;
    params.run.grav_step = true;
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, system()).unwrap();
    let rec = sim.step(&mdl).unwrap();
    let p = sim.particles();
    let rung_of = |id: u64| p.rung[p.id.iter().position(|&x| x == id).unwrap()].0;
    // 1.01e-3 lies between DT / 2^7 = 9.8e-4 and DT / 2^6: rung 7 (the
    // pair's separation changes by ~1e-6 in the step, not enough to move it).
    assert_eq!(rung_of(1000), 7);
    assert_eq!(rung_of(1001), 7);
    let shallow = rec.rung_counts.iter().take(4).sum::<u64>();
    assert!(
        shallow as f64 > 0.9 * 1000.0,
        "rung counts {:?}",
        rec.rung_counts
    );
}

/// DensityStep for dark matter (no SPH density): the driver estimates each
/// particle's density from its n_smooth nearest neighbours (GASOLINE's
/// smooth), and a Plummer sphere's particles land on the rungs that
/// eta / sqrt(G rho) of the analytic Plummer density gives them.
#[test]
fn density_step_follows_the_plummer_density() {
    let mut params = Params::default();
    params.run.dt = 0.25;
    params.run.max_rung = 8;
    params.run.eta = 0.01;
    params.run.eps_acc_step = false;
    params.run.density_step = true;
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, plummer(20_000, 1.0, 1.0, 0.01, 3)).unwrap();
    sim.step(&mdl).unwrap();
    let p = sim.particles();
    // rho(r) = 3 M / (4 pi a^3) (1 + r^2 / a^2)^(-5/2), G = M = a = 1.
    let rho = |x: [f64; 3]| {
        let r2 = x[0] * x[0] + x[1] * x[1] + x[2] * x[2];
        3.0 / (4.0 * std::f64::consts::PI) * (1.0 + r2).powf(-2.5)
    };
    // The estimator's expected value on randomly sampled particles: the
    // particle's own kernel weight adds 32 / (3 (n_smooth - 2)) = 36
    // percent at n_smooth 32 (derived in benzine_tree::neighbours' tests).
    let bias = 1.0 + 32.0 / (3.0 * 30.0);
    let mut diffs = Vec::new();
    for i in 0..p.len() {
        let dt = 0.01 / (bias * rho(p.pos[i])).sqrt();
        // The shallowest rung whose step dt_max / 2^r is at most dt.
        let mut want = 0u8;
        while want < 8 && 0.25 / f64::from(1u32 << want) > dt {
            want += 1;
        }
        diffs.push(i32::from(p.rung[i].0) - i32::from(want));
    }
    let within1 = diffs.iter().filter(|d| d.abs() <= 1).count() as f64 / diffs.len() as f64;
    let mean = diffs.iter().sum::<i32>() as f64 / diffs.len() as f64;
    let spread = (0..=8)
        .map(|r| p.rung.iter().filter(|x| x.0 == r).count())
        .collect::<Vec<_>>();
    eprintln!(
        "density step: {:.1} % within one rung of the analytic density's, mean difference {mean:+.3}; rungs {spread:?}",
        100.0 * within1
    );
    // The estimator's scatter is ~1/sqrt(32) in rho, 9 percent in dt (0.13
    // of a rung), and particles move up to ~0.1 a during the step (up to
    // 0.2 of a rung where rho falls fastest): nearly all within one rung,
    // and no bias beyond a small fraction of a rung. Measured: 100 percent
    // within one rung, mean difference -0.015 (+0.17 without the bias
    // correction, whose expected size is 0.22 of a rung).
    assert!(within1 > 0.98, "{within1}");
    assert!(mean.abs() < 0.1, "{mean}");
    // The rungs are really in use (centre rung 4, outskirts 0).
    assert!(
        spread.iter().filter(|&&c| c > 100).count() >= 4,
        "{spread:?}"
    );
}
