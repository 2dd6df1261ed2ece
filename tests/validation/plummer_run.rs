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

#[test]
fn plummer_ten_crossing_times_on_rungs() {
    // G = M = a = 1: crossing time 2 sqrt(2) = 2.83 (see plummer's docs),
    // half-mass radius 1.305, 3-d velocity dispersion sqrt(3 pi / 32) =
    // 0.54 (virial: 2K = -W, W = -3 pi / 32).
    let t_cross = 2.0 * 2f64.sqrt();
    let mut params = Params::default();
    params.run.dt = 0.125;
    params.run.max_rung = 6;
    params.run.eta = 0.12;
    params.run.eps_acc_step = true;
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
        "plummer 1e4, {steps} base steps to t = {:.2}: max |dE/E| {max_de:.3e}, final \
         {:+.3e} (first half {first_half:+.3e}, second {second_half:+.3e}); max |dL| / (M r_h \
         v_rms) {max_dl:.3e}; max |P| / (M v_rms) {max_dp:.3e}; rungs 0..={deepest}, final \
         {:?}; {evals} force evaluations; wall {wall:.1}s",
        recs.last().unwrap().time,
        de[de.len() - 1],
        recs.last().unwrap().rung_counts
    );
    // The rungs must be in use (the test is about them).
    assert!(deepest >= 2, "deepest rung {deepest}");
    // Energy. On one fixed step the leapfrog's error would oscillate
    // (measured 3e-6 at dt = 1/32 on one rung); rung changes break exact
    // symplecticity, so a slow drift of order eta^2 remains (measured
    // +1.1e-4 over the run, shrinking 4.5x from eta 0.2 to 0.1). Bounds:
    // the 1e-3 at every step, the total drift within 3e-4, and
    // no acceleration (the second half drifts no more than the first plus
    // the oscillation amplitude).
    assert!(max_de < 1e-3, "energy error {max_de:e}");
    assert!(
        de[de.len() - 1].abs() < 3e-4,
        "energy drift {:e}",
        de[de.len() - 1]
    );
    assert!(
        second_half.abs() <= first_half.abs() + 3e-5,
        "energy drift accelerates: {first_half:e} then {second_half:e}"
    );
    // Momenta. The integrator conserves both exactly for antisymmetric
    // pair forces on one rung (see the Kepler test); what moves them here
    // is the tree's force error, which is not antisymmetric (rms 2.6e-3 at
    // theta 0.7, order 4): its net force and torque random-walk. Measured
    // 7e-6 of M r_h v_rms for L and 1e-5 of M v_rms for P: a 3x margin.
    assert!(
        max_dl < 2e-5,
        "angular momentum changed by {max_dl:e} of its scale"
    );
    assert!(max_dp < 3e-5, "momentum changed by {max_dp:e} of its scale");
}
