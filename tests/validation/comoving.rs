//! Cosmology and comoving integration: a(t) and the KDK drift and kick
//! factors against closed forms and an independent quadrature, the
//! comoving free drift and GASOLINE's Tipsy conventions, the Layzer–Irvine
//! energy, and a uniform lattice at rest in a periodic Einstein–de Sitter
//! box.

use benzine_integrate::cosmology::{BOX_UNITS_HUBBLE0, Cosmology};
use benzine_integrate::logger::NullLogger;
use benzine_integrate::params::Params;
use benzine_integrate::{Simulation, Start};
use benzine_io::tipsy::{TipsyReadOptions, read_tipsy};
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::plummer;
use benzine_particles::{Kind, Particles};

fn rel(a: f64, b: f64) -> f64 {
    ((a - b) / b).abs()
}

#[test]
fn einstein_de_sitter_expansion_and_factors() {
    // a = (t / t0)^(2/3), t0 = 2 / (3 H0); drift int dt / a^2 =
    // 3 t0^(4/3) (t1^(-1/3) - t2^(-1/3)), kick int dt / a =
    // 3 t0^(2/3) (t2^(1/3) - t1^(1/3)).
    let h0 = BOX_UNITS_HUBBLE0;
    let c = Cosmology::einstein_de_sitter(h0).unwrap();
    let t0 = 2.0 / (3.0 * h0);
    let mut worst = [0.0f64; 3];
    for k in 0..200 {
        // a from 0.01 to ~1.6, intervals of 1 to 20 percent of t.
        let a1: f64 = 0.01 * 1.026f64.powi(k);
        let t1 = t0 * a1.powf(1.5);
        let t2 = t1 * (1.0 + 0.01 * (1 + k % 20) as f64);
        worst[0] = worst[0].max(rel(c.expansion_at(t1).unwrap(), a1));
        let d = 3.0 * t0.powf(4.0 / 3.0) * (t1.powf(-1.0 / 3.0) - t2.powf(-1.0 / 3.0));
        let kf = 3.0 * t0.powf(2.0 / 3.0) * (t2.powf(1.0 / 3.0) - t1.powf(1.0 / 3.0));
        worst[1] = worst[1].max(rel(c.drift_factor(t1, t2).unwrap(), d));
        worst[2] = worst[2].max(rel(c.kick_factor(t1, t2).unwrap(), kf));
    }
    eprintln!(
        "EdS worst relative errors: a(t) {:.2e}, drift {:.2e}, kick {:.2e}",
        worst[0], worst[1], worst[2]
    );
    // The closed forms lose up to ~log2(t / (t2 - t1)) ~ 7 bits to
    // cancellation themselves; 1e-12 is the target and leaves room.
    assert!(worst.iter().all(|&w| w < 1e-12), "{worst:?}");
}

/// Composite Simpson's rule with `n` (even) panels.
fn simpson(f: impl Fn(f64) -> f64, a: f64, b: f64, n: usize) -> f64 {
    let h = (b - a) / n as f64;
    let mut s = f(a) + f(b);
    for i in 1..n {
        s += f(a + i as f64 * h) * if i % 2 == 1 { 4.0 } else { 2.0 };
    }
    s * h / 3.0
}

#[test]
fn lambda_cdm_against_independent_quadrature() {
    let (om, ol) = (0.3, 0.7);
    let h0 = BOX_UNITS_HUBBLE0;
    let c = Cosmology::new(om, ol, 0.0, h0).unwrap();
    // Flat LambdaCDM has a closed form: t(a) = 2 / (3 H0 sqrt(OL))
    // asinh(sqrt(OL / Om) a^(3/2)).
    for a in [0.01f64, 0.1, 0.5, 1.0, 2.0] {
        let exact = 2.0 / (3.0 * h0 * ol.sqrt()) * ((ol / om).sqrt() * a.powf(1.5)).asinh();
        let t = c.time_of(a).unwrap();
        // Quadrature to round-off; asinh and pow add a few ulps.
        assert!(rel(t, exact) < 1e-14, "t({a}) = {t} vs {exact}");
        assert!(rel(c.expansion_at(exact).unwrap(), a) < 1e-14);
    }
    // Drift and kick factors, with radiation and curvature too, against
    // Simpson's rule on 20000 panels in a (error ~ h^4 f'''' / 180 ~ 1e-17
    // relative for these smooth integrands over [0.2, 0.3]).
    let c = Cosmology::new(0.31, 0.6, 1e-4, h0).unwrap();
    let hubble = |a: f64| {
        h0 * (c.omega_matter / (a * a * a)
            + c.omega_radiation / (a * a * a * a)
            + c.omega_k / (a * a)
            + c.omega_lambda)
            .sqrt()
    };
    let (a1, a2) = (0.2, 0.3);
    let (t1, t2) = (c.time_of(a1).unwrap(), c.time_of(a2).unwrap());
    let drift = simpson(|a| 1.0 / (a * a * a * hubble(a)), a1, a2, 20000);
    let kick = simpson(|a| 1.0 / (a * a * hubble(a)), a1, a2, 20000);
    let (d, k) = (
        c.drift_factor(t1, t2).unwrap(),
        c.kick_factor(t1, t2).unwrap(),
    );
    eprintln!(
        "Om 0.31 OL 0.6 Or 1e-4: drift {d:.15e} vs Simpson {drift:.15e}, kick {k:.15e} vs {kick:.15e}"
    );
    assert!(rel(d, drift) < 1e-12 && rel(k, kick) < 1e-12);
    // And t itself: Simpson from a = 1e-6 (t(1e-6) is ~1e-9 of t(0.3),
    // added from the radiation-era form t = a^2 / (2 H0 sqrt(Or))) in u =
    // sqrt(a), where dt/du = 2u / (u^2 H(u^2)) is smooth.
    let u0: f64 = 1e-3;
    let t_sim = u0.powi(4) / (2.0 * h0 * c.omega_radiation.sqrt())
        + simpson(|u| 2.0 / (u * hubble(u * u)), u0, a2.sqrt(), 200_000);
    assert!(rel(t2, t_sim) < 1e-9, "t(0.3) = {t2} vs {t_sim}");
}

fn comoving_params(redshift_final: f64, n_steps: u64) -> Params {
    let mut p = Params::default();
    p.cosmology.comoving = true;
    p.cosmology.hubble0 = BOX_UNITS_HUBBLE0;
    p.cosmology.omega_matter = 1.0;
    p.cosmology.omega_lambda = 0.0;
    p.cosmology.redshift_final = Some(redshift_final);
    p.run.n_steps = n_steps;
    p.run.max_rung = 0;
    p
}

#[test]
fn comoving_free_drift_and_tipsy_conventions() {
    // One particle: no force, so p = a^2 dx/dt is constant and x(t) = x0 +
    // p int dt / a^2, in EdS 3 t0^(4/3) (t1^(-1/3) - t2^(-1/3)).
    let dir = std::env::temp_dir().join(format!("benzine-comoving-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let mut params = comoving_params(1.0, 10);
    params.run.output = dir.join("free");
    let (a1, a2): (f64, f64) = (0.1, 0.5);
    let v1 = [0.3, -0.2, 0.1]; // dx/dt at a1, Tipsy's convention
    let mut p = Particles::new();
    p.push(Kind::Dark, 0, [0.1, 0.2, 0.3], v1, 1.0, 0.01);
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new_at(params, p, Start::Expansion(a1)).unwrap();
    let out = sim.run(&mdl, &mut NullLogger, None).unwrap();
    let h0 = BOX_UNITS_HUBBLE0;
    let t0 = 2.0 / (3.0 * h0);
    let (t1, t2) = (t0 * a1.powf(1.5), t0 * a2.powf(1.5));
    let d = 3.0 * t0.powf(4.0 / 3.0) * (t1.powf(-1.0 / 3.0) - t2.powf(-1.0 / 3.0));
    let snap = read_tipsy(out.snapshots.last().unwrap(), &TipsyReadOptions::default()).unwrap();
    // Header time is a (to f64: Tipsy's header time is a double).
    assert!(rel(snap.time, a2) < 1e-14, "header time {}", snap.time);
    for k in 0..3 {
        let p_can = a1 * a1 * v1[k];
        let x = [0.1, 0.2, 0.3][k] + p_can * d;
        // Positions and velocities are 32-bit floats in Tipsy: 1e-7.
        assert!((snap.particles.pos[0][k] - x).abs() < 1e-7 * (1.0 + x.abs()));
        // dx/dt = p / a^2 at the end.
        let v = p_can / (a2 * a2);
        assert!((snap.particles.vel[0][k] - v).abs() < 1e-7 * v.abs().max(1e-3));
        // The store itself, in f64: the free drift is exact to round-off
        // (ten drifts summing the factor; 1e-15).
        assert!((sim.particles().pos[0][k] - x).abs() < 1e-14);
    }
    std::fs::remove_dir_all(&dir).unwrap();
}

#[test]
fn layzer_irvine_energy_is_conserved() {
    // A cold clump (at rest in comoving coordinates) collapsing in an EdS
    // background from a = 0.1 to 0.5. The integrated equations are
    // Hamiltonian with H = T_c / a^2 + U_c / a, so T_c + a U_c - int U_c da
    // is conserved up to the leapfrog's error and the trapezoidal rule of
    // the integral, both second order in the step.
    let mut errs = Vec::new();
    for n_steps in [64, 128] {
        let mut p = plummer(400, 0.01, 0.1, 0.005, 5);
        for v in &mut p.vel {
            *v = [0.0; 3];
        }
        let params = comoving_params(1.0, n_steps);
        let mdl = ThreadsMdl::single();
        let mut sim = Simulation::new_at(params, p, Start::Expansion(0.1)).unwrap();
        sim.start(&mdl).unwrap();
        let r0 = sim.record(&mdl).unwrap();
        let mut worst = 0.0f64;
        let mut scale = 0.0f64;
        for _ in 0..n_steps {
            let r = sim.step(&mdl).unwrap();
            worst = worst.max((r.total - r0.total).abs());
            scale = scale.max(r.potential.abs());
        }
        let last = sim.record(&mdl).unwrap();
        eprintln!(
            "Layzer-Irvine, {n_steps} steps to a = {:.3}: max |dE| / max |a U_c| = {:.3e} \
             (K {:.3e}, W {:.3e}, cosmic {:.3e})",
            last.a,
            worst / scale,
            last.kinetic,
            last.potential,
            last.cosmic
        );
        errs.push(worst / scale);
    }
    // Second order: halving the step quarters the error (band [3, 5.5];
    // measured 3.4 from 32 to 64 steps), and at 128 steps it is below
    // 5e-4 of the potential energy (measured 7.7e-4 at 64 steps).
    let ratio = errs[0] / errs[1];
    assert!((3.0..5.5).contains(&ratio), "ratio {ratio}");
    assert!(errs[1] < 5e-4, "{}", errs[1]);
}

#[test]
fn uniform_lattice_stays_put_in_a_periodic_eds_box() {
    // 8^3 particles on a cubic lattice in a unit periodic box, Omega_m = 1
    // (total mass 1 = critical density times volume), at rest: every
    // force vanishes by symmetry, so nothing may move from z = 19 to 0.
    // On one rank and on two (ORB cuts the periodic box).
    let n = 8;
    let mut lattice = Particles::new();
    for i in 0..n * n * n {
        let (x, y, z) = (i % n, (i / n) % n, i / (n * n));
        let c = |k: usize| (k as f64 + 0.5) / n as f64 - 0.5;
        lattice.push(
            Kind::Dark,
            i as u64,
            [c(x), c(y), c(z)],
            [0.0; 3],
            1.0 / (n * n * n) as f64,
            0.01,
        );
    }
    let mut params = comoving_params(0.0, 16);
    params.gravity.periodic = Some(1.0);
    // On a lattice every true pair force cancels, so what is left is the
    // tree's multipole truncation error, which does not cancel: measured
    // max |acc| 1.1e-2, 6.8e-4, 2.3e-6 of the scale below at theta 0.7,
    // 0.4, 0.2. Theta 0.2 makes it small enough to see the integrator.
    params.gravity.theta = 0.2;
    for ranks in [1, 2] {
        let res = ThreadsMdl::run(ranks, |mdl| {
            let all = lattice.to_records();
            let (r, p) = (benzine_mdl::Mdl::rank(mdl).0, ranks);
            let len = all.len();
            let mine = Particles::from_records(&all[len * r / p..len * (r + 1) / p]);
            let mut sim = Simulation::new_at(params.clone(), mine, Start::Expansion(0.05)).unwrap();
            sim.start(mdl).unwrap();
            let acc_max = sim
                .particles()
                .acc
                .iter()
                .map(|a| (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt())
                .fold(0.0f64, f64::max);
            for _ in 0..16 {
                sim.step(mdl).unwrap();
            }
            let q = sim.particles();
            let mut moved = 0.0f64;
            for i in 0..q.len() {
                let j = q.id[i] as usize;
                for k in 0..3 {
                    let mut d = q.pos[i][k] - lattice.pos[j][k];
                    d -= d.round();
                    moved = moved.max(d.abs());
                }
            }
            (acc_max, moved, sim.expansion().unwrap())
        });
        let acc_max = res.iter().map(|r| r.0).fold(0.0, f64::max);
        let moved = res.iter().map(|r| r.1).fold(0.0, f64::max);
        assert!(rel(res[0].2, 1.0) < 1e-14, "ended at a = {}", res[0].2);
        // The natural force scale is G m / spacing^2 = 1/512 * 64 = 0.125.
        // Bounds: the residual of the tree at theta 0.2 (measured 2.3e-6,
        // i.e. 2e-5 of the scale; bound 1e-4 of it), and no motion beyond
        // what that residual explains: with p = 0 initially the
        // displacement is about acc * int (int dt / a) dt / a^2 ~ acc
        // (measured 1.8e-6 for acc 2.3e-6), so 1e-4 of the spacing.
        eprintln!(
            "lattice on {ranks} rank(s): largest |acc| {acc_max:.3e}, largest displacement {moved:.3e}"
        );
        assert!(acc_max < 1e-4 * 0.125, "lattice feels {acc_max:e}");
        assert!(moved < 1e-4 * 0.125, "lattice moved by {moved:e}");
    }
}

/// GASOLINE's `dTheta2` / `daSwitchTheta`: a comoving run uses `theta`
/// while a < `a_switch_theta` and `theta2` from then on. A run that
/// switches from 0.4 to 0.9 at a = 0.25 is bit for bit a run at 0.4
/// throughout up to the first force calculation at a >= 0.25, and differs
/// from it there (a looser opening angle gives other forces).
#[test]
fn theta_switches_to_theta2_at_a_switch_theta() {
    let mut p = plummer(400, 0.01, 0.1, 0.005, 5);
    for v in &mut p.vel {
        *v = [0.0; 3];
    }
    let run = |theta2: Option<f64>| {
        let mut params = comoving_params(1.0, 16);
        params.gravity.theta = 0.4;
        params.gravity.theta2 = theta2;
        params.gravity.a_switch_theta = 0.25;
        let mdl = ThreadsMdl::single();
        let mut sim = Simulation::new_at(params, p.clone(), Start::Expansion(0.1)).unwrap();
        sim.start(&mdl).unwrap();
        let mut states = Vec::new();
        for _ in 0..16 {
            let r = sim.step(&mdl).unwrap();
            // The step's closing forces are computed at its end, at r.a.
            states.push((r.a, sim.particles().vel.clone()));
        }
        states
    };
    let switched = run(Some(0.9));
    let plain = run(None);
    let mut before = 0;
    for ((a, v1), (_, v2)) in switched.iter().zip(&plain) {
        if *a < 0.25 {
            assert_eq!(v1, v2, "at a = {a}: theta2 used before a_switch_theta");
            before += 1;
        } else {
            assert_ne!(v1, v2, "at a = {a}: theta2 not used after a_switch_theta");
        }
    }
    // The run crosses the switch: steps on both sides.
    assert!(
        before > 0 && before < 16,
        "{before} steps before the switch"
    );
}

/// The energy check with gas: a 2 x 8^3 box of dark matter and adiabatic
/// gas (32 Mpc/h, the default run's particle mass), z = 49 to 1.06 in 52 of
/// 128 base steps. The log's total counts all of the gas's heat, and that
/// includes heat the comoving Hamiltonian leaves out: the Hubble flow's
/// share of the viscous heating and the error of GASOLINE's kernel-sum
/// Hubble cooling. The second total counts the heat as the work of the
/// pressure and viscous forces through the peculiar velocities, which is
/// what they take from the kinetic energy. So it must be conserved about
/// as well as the check without gas (docs/analysis.md, "The Layzer-Irvine
/// check with gas").
#[test]
fn layzer_irvine_with_gas_counts_the_work_of_the_pressure_and_viscosity() {
    let ic = benzine_ic::cosmo::CosmologicalIc {
        n_grid: 8,
        box_mpc_h: 32.0,
        gas: true,
        ..Default::default()
    };
    let b = ic.generate().unwrap();
    let (mut params, _) =
        Params::from_toml_str(&b.params_toml("unused", "unused"), "the test box").unwrap();
    params.run.output_interval = 0;
    let mdl = ThreadsMdl::single();
    let mut sim =
        Simulation::new_at(params, b.to_code_units(), Start::Expansion(b.a_start)).unwrap();
    sim.start(&mdl).unwrap();
    let r0 = sim.record(&mdl).unwrap();
    let mut last = r0.clone();
    for _ in 0..52 {
        last = sim.step(&mdl).unwrap();
    }
    let w = last.potential.abs();
    let plain = (last.total - r0.total) / w;
    let work = (last.total_from_work - r0.total_from_work) / w;
    eprintln!(
        "2 x 8^3 gas box to z = {:.3}: total {plain:.3e}, with the work {work:.3e} of |W|; a^2 E_th {:.3e}, from the work {:.3e}",
        1.0 / last.a - 1.0,
        last.thermal,
        last.thermal_from_work
    );
    assert!((1.0 / last.a - 1.0 - 1.06).abs() < 0.02, "a = {}", last.a);
    // Measured: the plain total -5.02e-3 of |W|, with the work 4.75e-4
    // (over the run it wanders between 2.5e-4 and 6e-4, as the check
    // without gas does: 2.0e-4 for dark matter alone in the same box).
    // Bounds: twice the measured value, and the plain check's loss at
    // least 5 times it (measured 10.6).
    assert!(work.abs() < 1e-3, "with the work: {work}");
    assert!(plain.abs() > 5.0 * work.abs(), "{plain} against {work}");
    // The gas was heated, and nearly all of it is the forces' work
    // (measured 6.30e-5 against a^2 E_th 5.21e-5: the Hubble shares cool).
    assert!(
        last.thermal > 1e3 * r0.thermal,
        "{} {}",
        last.thermal,
        r0.thermal
    );
    assert!(
        (last.thermal_from_work / last.thermal - 1.0).abs() < 0.5,
        "{} {}",
        last.thermal_from_work,
        last.thermal
    );
}
