//! A Plummer sphere of 10^4 particles for 10 crossing times on rungs: the
//! conservation laws of the whole driver (tree gravity, hierarchical KDK,
//! rung assignment).

use benzine_integrate::Simulation;
use benzine_integrate::params::Params;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::plummer;

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

fn diff(a: [f64; 3], b: [f64; 3]) -> [f64; 3] {
    [a[0] - b[0], a[1] - b[1], a[2] - b[2]]
}

/// What one run measured.
struct Run {
    /// max |dE/E| over the run.
    max_de: f64,
    /// Final dE/E, and its change over the first and the second half.
    final_de: f64,
    first_half: f64,
    second_half: f64,
    /// max |dL| / (M r_h v_rms).
    max_dl: f64,
    /// max |P| / (M v_rms).
    max_dp: f64,
    /// Deepest rung used.
    deepest: usize,
}

/// The Plummer sphere (10^4 particles, G = M = a = 1, eps 0.05)
/// for 10 crossing times on rungs (base step 1/8, up to rung 6,
/// EpsAccStep with `eta`), tree gravity at `theta`, order 4.
fn run(theta: f64, eta: f64) -> Run {
    // G = M = a = 1: crossing time 2 sqrt(2) = 2.83 (see plummer's docs),
    // half-mass radius 1.305, 3-d velocity dispersion sqrt(3 pi / 32) =
    // 0.54 (virial: 2K = -W, W = -3 pi / 32).
    let t_cross = 2.0 * 2f64.sqrt();
    let mut params = Params::default();
    params.run.dt = 0.125;
    params.run.max_rung = 6;
    params.run.eta = eta;
    params.run.eps_acc_step = true;
    params.gravity.theta = theta;
    let steps = (10.0 * t_cross / params.run.dt).ceil() as u64;
    let start = std::time::Instant::now();
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, plummer(10_000, 1.0, 1.0, 0.05, 42)).unwrap();
    sim.start(&mdl).unwrap();
    let mut recs = vec![sim.record(&mdl).unwrap()];
    for _ in 0..steps {
        recs.push(sim.step(&mdl).unwrap());
    }
    let wall = start.elapsed().as_secs_f64();
    let r0 = &recs[0];
    let e0 = r0.total;
    let de: Vec<f64> = recs.iter().map(|r| (r.total - e0) / e0.abs()).collect();
    let v_rms = (2.0 * r0.kinetic).sqrt(); // M = 1
    let l_scale = 1.305 * v_rms;
    let max_de = de.iter().fold(0.0f64, |m, x| m.max(x.abs()));
    let half = de.len() / 2;
    let (first_half, second_half) = (de[half] - de[0], de[de.len() - 1] - de[half]);
    let max_dl = recs
        .iter()
        .map(|r| norm(diff(r.angular_momentum, r0.angular_momentum)))
        .fold(0.0f64, f64::max)
        / l_scale;
    let max_dp = recs.iter().map(|r| norm(r.momentum)).fold(0.0f64, f64::max) / v_rms;
    let evals: u64 = recs.iter().map(|r| r.force_evaluations).sum();
    let deepest = recs
        .iter()
        .map(|r| r.rung_counts.iter().rposition(|&c| c > 0).unwrap_or(0))
        .max()
        .unwrap();
    eprintln!(
        "plummer 1e4, theta {theta}, eta {eta}, {steps} base steps to t = {:.2}: max |dE/E| \
         {max_de:.3e}, final {:+.3e} (first half {first_half:+.3e}, second {second_half:+.3e}); \
         max |dL| / (M r_h v_rms) {max_dl:.3e}; max |P| / (M v_rms) {max_dp:.3e}; rungs \
         0..={deepest}, final {:?}; {evals} force evaluations; wall {wall:.1}s",
        recs.last().unwrap().time,
        de[de.len() - 1],
        recs.last().unwrap().rung_counts
    );
    Run {
        max_de,
        final_de: de[de.len() - 1],
        first_half,
        second_half,
        max_dl,
        max_dp,
        deepest,
    }
}

/// GASOLINE's usual accuracy (theta 0.7, eta 0.12): energy.
#[test]
fn plummer_ten_crossing_times_on_rungs() {
    let r = run(0.7, 0.12);
    // The rungs must be in use (the test is about them).
    assert!(r.deepest >= 2, "deepest rung {}", r.deepest);
    // Energy. On one fixed step the leapfrog's error would oscillate
    // (measured 3e-6 at dt = 1/32 on one rung); rung changes break exact
    // symplecticity, so a slow drift of order eta^2 remains (measured
    // +1.1e-4 over the run, shrinking 4.5x from eta 0.2 to 0.1). Bounds:
    // the 1e-3 at every step, the total drift within 3e-4, and
    // no acceleration (the second half drifts no more than the first plus
    // the oscillation amplitude).
    assert!(r.max_de < 1e-3, "energy error {:e}", r.max_de);
    assert!(r.final_de.abs() < 3e-4, "energy drift {:e}", r.final_de);
    assert!(
        r.second_half.abs() <= r.first_half.abs() + 3e-5,
        "energy drift accelerates: {:e} then {:e}",
        r.first_half,
        r.second_half
    );
    // Momenta. The integrator conserves both to round-off for direct
    // (antisymmetric) forces on one rung. Two things move them here, of
    // similar size (measured with an experiment driver bit-identical to
    // Simulation): the tree's force error, which is not antisymmetric
    // (alone, on one rung of 1/32 at theta 0.7: 9.7e-6 for L), and the
    // rungs, which kick the two particles of a pair on different step
    // grids, so their impulses differ by the trapezoid rule's O(h^2) error
    // (alone, with theta 0.3: 3.8e-6; it falls as eta^2.2). At this
    // accuracy L moves by 8.2e-6 of M r_h v_rms, NOT within the issue's
    // 1e-6 (that holds at theta 0.4, eta 0.06: the next test); P by
    // 2.1e-5 of M v_rms. Bounds: guards on these figures.
    assert!(
        r.max_dl < 2e-5,
        "angular momentum changed by {:e} of its scale",
        r.max_dl
    );
    assert!(
        r.max_dp < 4e-5,
        "momentum changed by {:e} of its scale",
        r.max_dp
    );
}

/// The angular-momentum bound, 1e-6 of M r_h v_rms, at the
/// accuracy where both of its causes (tree error, rung asymmetry; see
/// above) are small enough: theta 0.4, eta 0.06.
#[test]
fn plummer_angular_momentum_to_1e6() {
    let r = run(0.4, 0.06);
    assert!(r.deepest >= 2, "deepest rung {}", r.deepest);
    // Measured 5.53e-7 with walk groups (gravity.n_group 64; 5.3e-7 per
    // bucket, 4.4e-7 before accepted buckets became pairs). At theta 0.5
    // it is 7.26e-7 with groups (1.06e-6 per bucket) but P then reaches
    // 4.65e-6, and the run is only 10 % cheaper: 67 % of its time is in
    // the particle-particle kernels (perf), which theta hardly changes
    // here. Order 6 at theta 0.6: 4.04e-7, but 348 s wall against 166 s
    // (both on a loaded machine, 2026-12-24). The experiments
    // behind the causes, with an experiment driver bit-identical to
    // Simulation, are on the branch lmom-investigation
    // (tests/validation/lmom_experiments.rs).
    assert!(
        r.max_dl <= 1e-6,
        "angular momentum changed by {:e} of its scale",
        r.max_dl
    );
    // Measured P 2.23e-6 of M v_rms, energy 2.09e-5 (with groups; 2.4e-6
    // and 2.1e-5 per bucket).
    assert!(
        r.max_dp < 5e-6,
        "momentum changed by {:e} of its scale",
        r.max_dp
    );
    assert!(r.max_de < 1e-4, "energy error {:e}", r.max_de);
    // No secular drift: measured +1.08e-5 over the first half, +9.55e-6
    // over the second (with groups).
    assert!(
        r.second_half.abs() <= r.first_half.abs() + 3e-6,
        "energy drift accelerates: {:e} then {:e}",
        r.first_half,
        r.second_half
    );
}

/// The driver with GADGET's relative criterion: after a few steps on
/// rungs (each force calculation using the last step's accelerations),
/// the stored accelerations are as accurate as the criterion makes a
/// single calculation, well below theta 0.7's, and the run is the same
/// bits on 1 and 2 threads.
#[test]
fn runs_with_the_relative_criterion_use_the_last_accelerations() {
    use benzine_tree::direct::direct_gravity;
    let run = |threads: usize, rel_tol: Option<f64>| {
        let mut params = Params::default();
        params.run.dt = 0.125;
        params.run.max_rung = 3;
        params.run.eta = 0.12;
        params.run.eps_acc_step = true;
        params.gravity.theta = if rel_tol.is_some() { 1.0 } else { 0.7 };
        params.gravity.rel_tol = rel_tol;
        benzine_mdl::on_threads(threads, || {
            let mdl = ThreadsMdl::single();
            let mut sim = Simulation::new(params, plummer(4000, 1.0, 1.0, 0.01, 9)).unwrap();
            for _ in 0..4 {
                sim.step(&mdl).unwrap();
            }
            sim.particles().clone()
        })
    };
    let rel = run(2, Some(0.001));
    assert_eq!(
        rel.acc,
        run(1, Some(0.001)).acc,
        "thread count changed the bits"
    );
    let theta = run(2, None);
    let err = |p: &benzine_particles::Particles| {
        // Every particle was kicked with forces of the final positions at
        // the last base step's end (all rungs meet there).
        let (acc_d, _) = direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        let e2: f64 = p
            .acc
            .iter()
            .zip(&acc_d)
            .map(|(a, d)| norm(diff(*a, *d)).powi(2) / norm(*d).powi(2))
            .sum();
        (e2 / p.len() as f64).sqrt()
    };
    let (e_rel, e_theta) = (err(&rel), err(&theta));
    eprintln!(
        "after 4 steps: rms force error {e_rel:.3e} (theta 1.0 + rel_tol 0.001), {e_theta:.3e} (theta 0.7)"
    );
    // On lambs the same setting is 5 times more accurate than theta 0.7;
    // here it must at least halve theta 0.7's error.
    assert!(e_rel < 0.5 * e_theta, "{e_rel} vs {e_theta}");
}
