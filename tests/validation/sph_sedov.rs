//! Issue 17's Sedov-Taylor blast on a glass: energy 1 put into the 32
//! particles nearest the centre of a cold uniform medium (gamma 5/3,
//! rho 1, P 1e-5) in a periodic unit box of 32^3 particles (GASOLINE's
//! glass16 tiled 2^3), evolved without gravity by benzine's SPH on Courant
//! rungs with the Saitoh & Makino step limiter. Judged at two times: the
//! shock front against `R = 1.15167 (E t^2 / rho0)^(1/5)`, no negative
//! internal energy, the total energy kept to 1e-2.
//!
//! The times: t = 0.02 (R = 0.241) and 0.05 (R = 0.348). The heated
//! particles lie within 0.06 of the centre, so by the first time the
//! front has run 4.6 smoothing lengths (h = 0.039 for 64 neighbours), and
//! at the second its kernel's reach R + 2h = 0.43 stays inside the half
//! box, 0.5: no gas from the periodic images is shocked.

use benzine_integrate::Simulation;
use benzine_integrate::params::Params;
use benzine_mdl::threads::ThreadsMdl;

use crate::common::reference;
use crate::glass::{read_glass, sedov_blast};
use crate::sedov::{FrontEstimate, SedovSolution, SmoothedSedov, front_estimate_of, sedov_radius};

/// What the run shows at one of the two times.
#[derive(Clone, Debug)]
struct Sample {
    /// Time since the explosion (code time).
    t: f64,
    /// The front estimated from the SPH densities.
    front: FrontEstimate,
    /// The same estimator on the exact profile smoothed with the ambient
    /// `h` (what an ideal SPH run would show; `sedov.rs`).
    model: FrontEstimate,
    /// `R(t)` of the similarity solution.
    theory: f64,
    /// The smallest specific internal energy of any particle.
    u_min: f64,
    /// `(E(t) - E(0)) / E(0)`, kinetic plus thermal.
    energy: f64,
}

#[test]
fn sedov_blast_front_energy_and_positive_u() {
    let Some(path) = reference("flatiron-tests/glass16/glass16.std") else {
        return;
    };
    let glass = read_glass(&path);
    let (gamma, rho0, p0, e) = (5.0 / 3.0, 1.0, 1e-5, 1.0);
    let n_smooth = 64;
    let s = sedov_blast(&glass, 2, 1.0, rho0, p0, gamma, e, 32, n_smooth);
    let mut params = Params::default();
    params.gravity.enabled = false;
    params.gas.enabled = true;
    params.gas.n_smooth = n_smooth;
    params.gas.gamma = gamma;
    params.gas.periodic_box = Some([s.box_size; 3]);
    // Base step 0.005 (the ambient gas's own Courant step is 1.7): rung 0
    // holds the cold gas ahead of the shock, which it crosses in under a
    // smoothing length per base step from t = 0.01 on; the hot centre
    // starts on rung 6.
    params.run.dt = 0.005;
    params.run.max_rung = 16;
    // Courant factor 0.3: the energy error half that of GASOLINE's default
    // 0.4 (4.4e-3 against 9.5e-3 at t = 0.05) for 10 percent more time.
    params.gas.eta_courant = 0.3;
    let h0 = s.particles.gas.as_ref().unwrap().h[0];
    let sol = SedovSolution::new(gamma);
    let mdl = ThreadsMdl::single();
    let wall = std::time::Instant::now();
    let mut sim = Simulation::new(params, s.particles.clone()).unwrap();
    sim.start(&mdl).unwrap();
    let e0 = sim.record(&mdl).unwrap().total;
    let mut samples = Vec::new();
    for step in 1..=10 {
        let r = sim.step(&mdl).unwrap();
        if step != 4 && step != 10 {
            continue;
        }
        // Every particle is synchronised at the end of a base step, with
        // fresh densities.
        let p = sim.particles();
        let g = p.gas.as_ref().unwrap();
        let theory = sedov_radius(s.energy, rho0, r.time);
        // Bins of a third of h, as `sedov.rs` calibrated the estimator.
        let bin = h0 / 3.0;
        let front = front_estimate_of(p, s.centre, Some(s.box_size), bin, rho0);
        let smooth = SmoothedSedov::new(&sol, theory, rho0, h0, 0.8);
        let mut q = p.clone();
        let gq = q.gas.as_mut().unwrap();
        for (rho, x) in gq.rho.iter_mut().zip(&p.pos) {
            *rho = smooth.density((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt());
        }
        let model = front_estimate_of(&q, s.centre, Some(s.box_size), bin, rho0);
        samples.push(Sample {
            t: r.time,
            front,
            model,
            theory,
            u_min: g.u.iter().cloned().fold(f64::INFINITY, f64::min),
            energy: (r.total - e0) / e0,
        });
    }
    let seconds = wall.elapsed().as_secs_f64();
    for x in &samples {
        eprintln!(
            "Sedov t {:.3}: front {:.4} against R {:.4}: {:+.2} % (peak {:+.2} %, half {:+.2} %; \
             against the smoothed profile's estimate {:+.2} %); u_min {:.3e} = {:.4} of the \
             ambient; energy {:+.2e}",
            x.t,
            x.front.radius(),
            x.theory,
            100.0 * (x.front.radius() / x.theory - 1.0),
            100.0 * (x.front.peak / x.theory - 1.0),
            100.0 * (x.front.half / x.theory - 1.0),
            100.0 * (x.front.radius() / x.model.radius() - 1.0),
            x.u_min,
            x.u_min / s.u_ambient,
            x.energy
        );
    }
    eprintln!("Sedov: {seconds:.1} s");
    // The bounds. Measured (M4, 64 neighbours, eta_C 0.3, limiter
    // 4): fronts +0.90 % and -0.87 % (against the smoothed profile's
    // estimate -1.0 % and -1.1 %); u never below the ambient value; energy
    // +3.6e-3 and +4.4e-3, 2.4e-3 of it made in the first base step and
    // then some 1e-4 per step, where cold particles a shock reaches keep
    // their long step (the limiter acts at their own force calculations
    // only: no wake-up). With eta_C 0.4: +1.0 %, -0.7 %, energy 9.5e-3;
    // with 32 neighbours the front lags by 4 to 5 percent.
    for x in &samples {
        assert!((x.front.radius() / x.theory - 1.0).abs() < 0.03, "{x:?}");
        assert!(x.u_min > 0.0, "{x:?}");
        assert!(x.energy.abs() < 1e-2, "{x:?}");
    }
}
