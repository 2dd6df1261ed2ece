//! Issue 17's comoving gas check: a uniform adiabatic gas at rest in the
//! periodic box of an Einstein-de Sitter universe, from a = 0.01 to 1.
//! With no peculiar velocity the gas feels the expansion only through the
//! Hubble flow's divergence in the energy equation, and its internal
//! energy must follow the adiabat `u ~ a^(-3 (gamma - 1))` (`a^-2` for
//! gamma 5/3).
//!
//! GASOLINE's comoving form takes that divergence from the kernel sum
//! `sum_j m_j H r_ij^2 gbar_ij`, which on the glass misses `-3 rho_i` by
//! its discretisation error (1.6 percent on average with 32 neighbours,
//! up to 10 percent on single particles): `u` then cools too slowly and
//! ends 19 percent above the adiabat at a = 1 (single particles up to
//! 2.4 times it).
//! `gas.analytic_hubble_cooling` takes the exact `div (H x) = 3 H`
//! instead, which leaves only the time integration's error.
//!
//! Gravity is off: in a uniform periodic box it only adds the glass's
//! residual forces, which do not enter `du/dt`, and the Ewald sums would
//! double the cost (`comoving.rs` checks comoving gravity).

use benzine_integrate::cosmology::{BOX_UNITS_HUBBLE0, Cosmology};
use benzine_integrate::params::Params;
use benzine_integrate::{Simulation, Start};
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::Particles;

use crate::common::reference;
use crate::glass::{adiabatic_u, eds_gas_box, read_glass};

const GAMMA: f64 = 5.0 / 3.0;
const N_SMOOTH: usize = 32;

/// The glass box at rest with `u = u0` at a = 0.01, or `None` without the
/// reference glass.
fn gas_box(u0: f64) -> Option<Particles> {
    let path = reference("flatiron-tests/glass16/glass16.std")?;
    Some(eds_gas_box(&read_glass(&path), 1, u0, 0.01, N_SMOOTH))
}

/// An Einstein-de Sitter run in GASOLINE's box units, gas only, one rung.
fn eds_params(analytic_hubble_cooling: bool) -> Params {
    let mut params = Params::default();
    params.cosmology.comoving = true;
    params.cosmology.hubble0 = BOX_UNITS_HUBBLE0;
    params.cosmology.omega_matter = 1.0;
    params.cosmology.omega_lambda = 0.0;
    params.gravity.enabled = false;
    params.gravity.periodic = Some(1.0);
    params.gas.enabled = true;
    params.gas.gamma = GAMMA;
    params.gas.n_smooth = N_SMOOTH;
    params.gas.analytic_hubble_cooling = analytic_hubble_cooling;
    params.run.max_rung = 0;
    params
}

/// Mean and largest `|x|` of `x`.
fn mean_and_worst(x: &[f64]) -> (f64, f64) {
    let mean = x.iter().sum::<f64>() / x.len() as f64;
    (mean, x.iter().fold(0.0f64, |m, v| m.max(v.abs())))
}

/// The rate itself, from one force calculation at a = 0.01: `du/dt`
/// against the adiabat's `-3 (gamma - 1) H u`, for both forms.
#[test]
fn eds_hubble_cooling_rate_on_the_glass() {
    let Some(p) = gas_box(1e-2) else {
        return;
    };
    let mdl = ThreadsMdl::single();
    let mut errors = Vec::new();
    for analytic in [false, true] {
        let mut params = eds_params(analytic);
        params.run.dt = 1e-6;
        let mut sim = Simulation::new_at(params, p.clone(), Start::Expansion(0.01)).unwrap();
        sim.start(&mdl).unwrap();
        let h = Cosmology::einstein_de_sitter(BOX_UNITS_HUBBLE0)
            .unwrap()
            .hubble(0.01);
        let g = sim.particles().gas.as_ref().unwrap();
        let ratio: Vec<f64> = (0..g.u.len())
            .map(|i| g.du_dt[i] / (-3.0 * (GAMMA - 1.0) * h * g.u[i]) - 1.0)
            .collect();
        let (mean, worst) = mean_and_worst(&ratio);
        eprintln!(
            "EdS glass, n_smooth {N_SMOOTH}, analytic Hubble cooling {analytic}: du/dt over \
             the adiabat's - 1: mean {mean:+.3e}, worst particle {worst:.3e}"
        );
        errors.push((mean, worst));
    }
    // GASOLINE's kernel sum: measured mean -1.63e-2, worst particle
    // 9.7e-2, the discretisation error of the glass with the M4 kernel at
    // 32 neighbours (a golden figure: it changes with either), guarded at
    // 1.2 times. It is what fails issue 17's 1e-3 over the whole run (19
    // percent there).
    let (gasoline, analytic) = (errors[0], errors[1]);
    assert!(
        gasoline.0.abs() < 1.96e-2 && gasoline.1 < 0.117,
        "{gasoline:?}"
    );
    // The exact divergence: at rest there is no peculiar term, so du/dt is
    // -3 H P / rho = -3 (gamma - 1) H u to rounding.
    assert!(analytic.1 < 1e-12, "{analytic:?}");
}

/// The whole run, a = 0.01 to 1 with the exact Hubble divergence: `u`
/// against the adiabat at 25 expansion factors spaced evenly in log a.
#[test]
fn eds_gas_box_follows_the_adiabat() {
    let u0 = 1e-2;
    let Some(mut p) = gas_box(u0) else {
        return;
    };
    // 800 steps: the time integration's error (second order, 1 / steps^2)
    // is all that is left with the exact divergence; 640 steps left
    // 9.9e-4 at a = 1, 320 steps 4.4e-3.
    let (segments, steps) = (25, 32);
    let mut params = eds_params(true);
    params.run.n_steps = steps;
    let (a_start, a_end): (f64, f64) = (0.01, 1.0);
    let mdl = ThreadsMdl::single();
    let wall = std::time::Instant::now();
    let (mut worst_mean, mut worst_any) = (0.0f64, 0.0f64);
    let mut a = a_start;
    // Each segment a new run from the last one's state (the base step is
    // uniform in t within a run, so segments even in log a keep H dt
    // within a factor 1.3 of its mean, 0.0058).
    for k in 0..segments {
        let a_next = a_start * (a_end / a_start).powf((k + 1) as f64 / segments as f64);
        params.cosmology.redshift_final = Some(1.0 / a_next - 1.0);
        let mut sim = Simulation::new_at(params.clone(), p, Start::Expansion(a)).unwrap();
        for _ in 0..steps {
            sim.step(&mdl).unwrap();
        }
        a = sim.expansion().unwrap();
        p = sim.particles_dx_dt().unwrap();
        let g = p.gas.as_ref().unwrap();
        let exact = adiabatic_u(u0, a_start, a, GAMMA);
        let dev: Vec<f64> = g.u.iter().map(|&u| u / exact - 1.0).collect();
        let (mean, worst) = mean_and_worst(&dev);
        eprintln!(
            "EdS a {a:.4}: u / adiabat - 1: mean {mean:+.3e}, worst particle {worst:.3e}, wall \
             {:.1} s",
            wall.elapsed().as_secs_f64()
        );
        worst_mean = worst_mean.max(mean.abs());
        worst_any = worst_any.max(worst);
    }
    eprintln!(
        "EdS {segments} x {steps} steps: worst mean {worst_mean:.3e}, worst particle \
         {worst_any:.3e}, wall {:.1} s",
        wall.elapsed().as_secs_f64()
    );
    // Issue 17's 1e-3, on every particle at every sampled a. Measured:
    // mean 6.2e-4, worst particle 7.7e-4 at a = 1 (the mean grows by the
    // same amount each segment, the time step's error; the spread about
    // it, 1.5e-4, is the glass's own settling); with 640 steps 9.9e-4 and
    // 1.13e-3. With GASOLINE's kernel sum (320 steps): mean +0.19 and
    // single particles up to 1.4 above the adiabat (not asserted).
    assert!(worst_any < 1e-3, "{worst_any}");
}
