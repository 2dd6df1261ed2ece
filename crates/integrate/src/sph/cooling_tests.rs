//! Cooling through the driver: a uniform box at rest cooling at constant
//! density against an independent explicit integration of the same rates,
//! photoheated gas settling at its equilibrium temperature, restarts and
//! thread counts bit for bit, and the bad parameters named.

use super::*;
use crate::Simulation;
use crate::checkpoint::{read_checkpoint, state_difference};
use benzine_mdl::threads::ThreadsMdl;
use benzine_sph::cooling::{
    Cooling, HYDROGEN_FRACTION, M_H, Species, UvBackground, particle_energy,
};

/// Code length unit (kpc): a lattice spacing of 10 Mpc keeps the Courant
/// step of 1e6 K gas (some 1e18 s) above the steps tried here.
const L_KPC: f64 = 1e4;
/// Grams per solar mass and centimetres per kpc (GASOLINE's constants).
const MSOL_G: f64 = benzine_io::units::GASOLINE_MSOLG;
const KPC_CM: f64 = benzine_io::units::GASOLINE_KPCCM;

/// An `n^3` lattice of unit spacing and unit masses at rest in a periodic
/// box, gravity off, the mass unit chosen so that a code density of one is
/// n_H = `n_h` cm^-3, every particle at `t0` K; cooling on, UV `uvb`.
fn cooling_box(n: usize, n_h: f64, t0: f64, uvb: Option<UvBackground>) -> (Params, Particles) {
    let mut p = Particles::new();
    let l = n as f64;
    for i in 0..n * n * n {
        let x = [
            (i % n) as f64 + 0.5 - 0.5 * l,
            ((i / n) % n) as f64 + 0.5 - 0.5 * l,
            (i / (n * n)) as f64 + 0.5 - 0.5 * l,
        ];
        p.push(Kind::Gas, i as u64, x, [0.0; 3], 1.0, 0.0);
    }
    let mut params = Params::default();
    params.gas.enabled = true;
    // At most the 27 lattice points within 2 of each in a 4^3 box.
    params.gas.n_smooth = 16;
    params.gravity.enabled = false;
    params.gas.periodic_box = Some([l; 3]);
    params.gas.cooling = true;
    params.gas.uv_background = uvb.is_some();
    params.gas.uv_table = uvb.unwrap_or_default();
    let rho_cgs = n_h * M_H / HYDROGEN_FRACTION;
    params.run.mass_unit_msun = Some(rho_cgs * (L_KPC * KPC_CM).powi(3) / MSOL_G);
    params.run.length_unit_kpc = Some(L_KPC);
    params.run.output =
        std::env::temp_dir().join(format!("benzine-cooling-{}-{n}", std::process::id()));
    let (cooling, units) = run_cooling(&params, 1.0).unwrap();
    // The SPH density of the lattice is 1 to within the kernel's
    // normalisation; the energy is set from the exact n_H, and the tests
    // read the density the run computes.
    let u0 = particle_energy(&cooling, &units, 1.0, t0).unwrap();
    for u in &mut p.gas.as_mut().unwrap().u {
        *u = u0;
    }
    (params, p)
}

/// The reference: du/dt = Lambda(u) at fixed n_H by classical RK4 in
/// steps of 1e-3 of the local time scale u / |du/dt|, u clamped at the
/// floor (cgs), from `u0` over `t` seconds.
fn reference(c: &Cooling, n_h: f64, u0: f64, u_floor: f64, t: f64) -> f64 {
    let rate = |u: f64| {
        let temp = c.temperature(n_h, u).unwrap();
        c.state(n_h, temp).unwrap().du_dt
    };
    let (mut u, mut s) = (u0, 0.0);
    while s < t {
        let r = rate(u);
        if u <= u_floor && r <= 0.0 {
            return u_floor;
        }
        let h = (1e-3 * u / r.abs()).min(t - s);
        let k1 = r;
        let k2 = rate((u + 0.5 * h * k1).max(u_floor));
        let k3 = rate((u + 0.5 * h * k2).max(u_floor));
        let k4 = rate((u + h * k3).max(u_floor));
        u = (u + h / 6.0 * (k1 + 2.0 * k2 + 2.0 * k3 + k4)).max(u_floor);
        s += h;
    }
    u
}

/// Runs `steps` base steps of `dt_cool` initial cooling times each and
/// returns, after each, the largest relative deviation of any particle's
/// u from the reference and the smallest u over the floor's.
fn cool_against_reference(dt_cool: f64, steps: usize, t_floor: f64) -> Vec<(f64, f64)> {
    let (n_h, t0) = (1.0, 1e6);
    let (mut params, p) = cooling_box(4, n_h, t0, None);
    params.gas.temperature_floor = t_floor;
    let (cooling, units) = run_cooling(&params, 1.0).unwrap();
    let t_cool = cooling.state(n_h, t0).unwrap().cooling_time;
    params.run.dt = dt_cool * t_cool / units.time_s;
    params.run.n_steps = steps as u64;
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, p).unwrap();
    sim.start(&mdl).unwrap();
    let q = sim.particles();
    let g = q.gas.as_ref().unwrap();
    // Each particle's own n_H (the lattice's SPH density) and u0.
    let start: Vec<(f64, f64)> = (0..q.len())
        .map(|i| (units.n_h(g.rho[i]), g.u[i] * units.energy_erg_g))
        .collect();
    let mut out = Vec::new();
    for k in 1..=steps {
        sim.step(&mdl).unwrap();
        let q = sim.particles();
        let g = q.gas.as_ref().unwrap();
        assert!(
            q.rung.iter().all(|r| r.0 == 0),
            "the Courant step got shorter"
        );
        let (mut worst, mut lowest) = (0.0f64, f64::INFINITY);
        // Every particle sees the same density to 1e-12: check a few.
        for i in [0, 17, q.len() - 1] {
            let (n_h_i, u0) = start[q.id[i] as usize];
            let u_floor = cooling.energy(n_h_i, t_floor).unwrap();
            let want = reference(&cooling, n_h_i, u0, u_floor, k as f64 * dt_cool * t_cool);
            let got = g.u[i] * units.energy_erg_g;
            worst = worst.max((got / want - 1.0).abs());
            lowest = lowest.min(got / u_floor);
        }
        out.push((worst, lowest));
    }
    out
}

/// Steps of a tenth of the initial cooling time, through the cooling from
/// 1e6 K to the floor at 2e4 K: u(t) after every step within 1 % of the
/// reference (the solver's own test measured 0.56 % at its worst against
/// RK4, from its 1e-3 local tolerance per substep), never below the floor.
#[test]
fn uniform_box_cools_as_the_reference_integration() {
    let r = cool_against_reference(0.1, 12, 2e4);
    for (k, &(dev, low)) in r.iter().enumerate() {
        eprintln!("step {}: deviation {dev:.2e}, u / u_floor {low:.6}", k + 1);
        assert!(dev < 0.01, "step {}: u off the reference by {dev}", k + 1);
        assert!(low >= 1.0, "step {}: u below the floor ({low})", k + 1);
    }
    // The gas did cool, to the floor, within the run.
    assert!((r[r.len() - 1].1 - 1.0).abs() < 1e-9, "{r:?}");
    assert!(r[0].1 > 2.0, "{r:?}");
}

/// Steps of 100 initial cooling times: after the first the gas sits at
/// the floor, as the reference has it; 1 % as above.
#[test]
fn steps_of_a_hundred_cooling_times_reach_the_floor_and_stay() {
    for (k, &(dev, low)) in cool_against_reference(100.0, 3, 2e4).iter().enumerate() {
        eprintln!("step {}: deviation {dev:.2e}, u / u_floor {low:.6}", k + 1);
        assert!(dev < 0.01, "step {}: u off the reference by {dev}", k + 1);
        assert!(low >= 1.0, "step {}: u below the floor ({low})", k + 1);
    }
}

/// Photoheated gas (HM2012 at z = 0, n_H = 0.1 cm^-3) from 3e4 K, in
/// steps of 100 of its initial cooling times: it settles where heating
/// balances cooling, the temperature the root solve
/// `Cooling::equilibrium_temperature` finds independently of the
/// integration, within 1 % (the solver's substeps end within 1e-3 u of
/// the equilibrium once the rates balance).
/// Two steps of 100 cooling times of photoheated gas (HM2012, z = 0,
/// n_H = 0.1, from 3e4 K): T at the end over `equilibrium_temperature`
/// minus 1, with the ionisation in or out of equilibrium.
fn photoheated_deviation(non_equilibrium: bool) -> f64 {
    let n_h = 0.1;
    let (mut params, p) = cooling_box(4, n_h, 3e4, Some(UvBackground::HaardtMadau2012));
    params.gas.non_equilibrium = non_equilibrium;
    let (cooling, units) = run_cooling(&params, 1.0).unwrap();
    let t_cool = cooling.state(n_h, 3e4).unwrap().cooling_time;
    params.run.dt = 100.0 * t_cool / units.time_s;
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, p).unwrap();
    sim.start(&mdl).unwrap();
    for _ in 0..2 {
        sim.step(&mdl).unwrap();
    }
    let q = sim.particles();
    let g = q.gas.as_ref().unwrap();
    let n_h_0 = units.n_h(g.rho[0]);
    let t_eq = cooling.equilibrium_temperature(n_h_0, 3e3, 1e5).unwrap();
    let t = if non_equilibrium {
        Species::from_array(g.ions[0]).temperature(g.u[0] * units.energy_erg_g)
    } else {
        cooling
            .temperature(n_h_0, g.u[0] * units.energy_erg_g)
            .unwrap()
    };
    eprintln!("non-equilibrium {non_equilibrium}: T = {t} K, equilibrium {t_eq} K");
    t / t_eq - 1.0
}

#[test]
fn photoheated_gas_settles_at_its_equilibrium_temperature() {
    let d = photoheated_deviation(false);
    assert!(d.abs() < 0.01, "{d:e}");
}

/// Out of equilibrium the same gas relaxes to the same thermal and
/// ionisation equilibrium (the fixed point of the species step is the
/// equilibrium): measured 2026-12-24 in docs/cooling.md, bound 1 % as the
/// equilibrium case's.
#[test]
fn photoheated_gas_settles_at_its_equilibrium_temperature_out_of_equilibrium() {
    let d = photoheated_deviation(true);
    assert!(d.abs() < 0.01, "{d:e}");
}

/// A sheared lattice (so that compression and viscosity heat the gas and
/// the rungs differ) cooling with the UV on: four steps straight, or two,
/// a checkpoint written and read, and two more: the same float64 state.
#[test]
fn restart_with_cooling_is_bit_identical() {
    restart_is_bit_identical(false);
}

/// The same with the ionisation out of equilibrium: the checkpoint carries
/// the species.
#[test]
fn restart_with_non_equilibrium_cooling_is_bit_identical() {
    restart_is_bit_identical(true);
}

fn restart_is_bit_identical(non_equilibrium: bool) {
    let setup = || {
        let (mut params, mut p) = cooling_box(4, 0.1, 3e5, Some(UvBackground::HaardtMadau2012));
        params.gas.non_equilibrium = non_equilibrium;
        let (cooling, units) = run_cooling(&params, 1.0).unwrap();
        params.run.dt = 5.0 * cooling.state(0.1, 3e5).unwrap().cooling_time / units.time_s;
        let k = 2.0 * std::f64::consts::PI / 4.0;
        // Velocities of ~ the sound speed of 1e5 K gas, 40 km/s.
        let v = 4e6 / units.energy_erg_g.sqrt();
        for i in 0..p.len() {
            let x = p.pos[i];
            p.vel[i] = [
                v * (k * x[1]).sin(),
                v * (k * x[2]).cos(),
                v * (k * x[0]).sin(),
            ];
        }
        (params, p)
    };
    let mdl = ThreadsMdl::single();
    let (params, p) = setup();
    let mut whole = Simulation::new(params, p).unwrap();
    for _ in 0..4 {
        whole.step(&mdl).unwrap();
    }
    let deepest = whole.particles().rung.iter().map(|r| r.0).max().unwrap();
    let (params, p) = setup();
    let mut first = Simulation::new(params, p).unwrap();
    for _ in 0..2 {
        first.step(&mdl).unwrap();
    }
    // One file per test: the two callers run at once in one process.
    let path = std::env::temp_dir().join(format!(
        "benzine-cooling-{}-{non_equilibrium}.chk",
        std::process::id()
    ));
    first.write_checkpoint(&mdl, &path).unwrap();
    let ck = read_checkpoint(&path).unwrap();
    std::fs::remove_file(&path).unwrap();
    let mut second = Simulation::from_checkpoint(&mdl, ck, SphHydro::new()).unwrap();
    for _ in 0..2 {
        second.step(&mdl).unwrap();
    }
    let a = whole.checkpoint(&mdl).unwrap();
    let b = second.checkpoint(&mdl).unwrap();
    assert_eq!(state_difference(&a, &b), None);
    // The run did something a restart could get wrong.
    let g = whole.particles().gas.as_ref().unwrap();
    let u0 = setup().1.gas.unwrap().u[0];
    assert!(
        g.u.iter().all(|&u| (u / u0 - 1.0).abs() > 1e-3),
        "u did not change"
    );
    // Out of equilibrium the species are set, and differ between
    // particles (their histories differ).
    if non_equilibrium {
        assert!(g.ions.iter().all(|x| *x != [0.0; 5]));
        assert!(g.ions.iter().any(|x| *x != g.ions[0]));
    }
    eprintln!("deepest rung {deepest}");
}

/// One cooling kick on 1, 2 and 3 threads: the same bits.
#[test]
fn cooling_kicks_are_the_same_bits_on_any_thread_count() {
    let (mut params, mut p) = cooling_box(4, 1.0, 1e6, Some(UvBackground::HaardtMadau2012));
    params.run.dt = 1.0;
    let n = p.len();
    let g = p.gas.as_mut().unwrap();
    for i in 0..n {
        g.rho[i] = 1.0 + 0.01 * i as f64;
        g.du_dt[i] = 1e-3 * (i as f64 - 30.0) * g.u[i];
    }
    let frame = Frame::Physical;
    let ctx = HydroContext {
        params: &params,
        frame: &frame,
        time: 0.0,
        a: 1.0,
        base_step: 1.0,
        closing: false,
    };
    let mask = vec![true; n];
    let mut noneq = params.clone();
    noneq.gas.non_equilibrium = true;
    let ctx_noneq = HydroContext {
        params: &noneq,
        ..ctx
    };
    for ctx in [&ctx, &ctx_noneq] {
        let run = |threads: usize| {
            benzine_mdl::on_threads(threads, || cool_kick(&p, &mask, 0.0, 1e-3, ctx).unwrap())
        };
        let bits = |v: Vec<(f64, [f64; 5])>| -> Vec<u64> {
            v.iter()
                .flat_map(|(u, x)| {
                    std::iter::once(u.to_bits()).chain(x.iter().map(|c| c.to_bits()))
                })
                .collect()
        };
        let one = bits(run(1));
        for t in [2, 3] {
            assert_eq!(one, bits(run(t)), "{t} threads");
        }
    }
}

/// Cooling without units, an isothermal cooling run, an unknown UV table
/// and a negative floor are errors naming the key.
#[test]
fn bad_cooling_parameters_are_errors_naming_the_key() {
    let base = "[run]\nmass_unit_msun = 1e10\nlength_unit_kpc = 1.0\n[gas]\nenabled = true\n";
    let e = Params::from_toml_str("[gas]\nenabled = true\ncooling = true\n", "t")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("gas.cooling")
            && e.contains("run.mass_unit_msun")
            && e.contains("run.length_unit_kpc"),
        "{e}"
    );
    let e = Params::from_toml_str(
        &format!("{base}cooling = true\nmodel = \"isothermal\"\n"),
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("gas.cooling") && e.contains("adiabatic"), "{e}");
    let e = Params::from_toml_str(
        &format!("{base}cooling = true\nuv_table = \"hm2013\"\n"),
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("gas.uv_table") && e.contains("hm2012"), "{e}");
    let e = Params::from_toml_str(
        &format!("{base}cooling = true\ntemperature_floor = -10.0\n"),
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gas.temperature_floor") && e.contains("-10"),
        "{e}"
    );
    // GASOLINE: iGasModel = 2 without dMsolUnit/dKpcUnit.
    let e = Params::from_gasoline_str("iGasModel = 2\nbDoGas = 1\n", "t.param")
        .unwrap_err()
        .to_string();
    assert!(e.contains("run.mass_unit_msun"), "{e}");
    let e = Params::from_gasoline_str(
        "bGasCooling = 1\nbDoGas = 1\ndMsolUnit = 1e10\ndKpcUnit = 1\ndCoolingTmin = -5\n",
        "t.param",
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("dCoolingTmin"), "{e}");
    let (p, _) = Params::from_gasoline_str(
        "iGasModel = 2\nbDoGas = 1\ndMsolUnit = 1e10\ndKpcUnit = 1\nbUV = 0\nbDoIonOutput = 1\n",
        "t.param",
    )
    .unwrap();
    assert!(p.gas.cooling && !p.gas.uv_background && p.gas.ion_output);
    let e = Params::from_toml_str(&format!("{base}metal_cooling = true\n"), "t")
        .unwrap_err()
        .to_string();
    assert!(
        e.contains("gas.metal_cooling") && e.contains("gas.cooling"),
        "{e}"
    );
    let e = Params::from_toml_str(
        &format!("{base}cooling = true\nmetal_cooling = true\nuv_table = \"fg2011\"\n"),
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gas.metal_cooling") && e.contains("fg2011"),
        "{e}"
    );
    let e = Params::from_toml_str(
        &format!("{base}cooling_ionisation = \"non_equilibrium\"\n"),
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gas.cooling_ionisation") && e.contains("gas.cooling"),
        "{e}"
    );
    let e = Params::from_toml_str(
        &format!("{base}cooling = true\ncooling_ionisation = \"noneq\"\n"),
        "t",
    )
    .unwrap_err()
    .to_string();
    assert!(
        e.contains("gas.cooling_ionisation") && e.contains("non_equilibrium"),
        "{e}"
    );
    let (p, _) = Params::from_toml_str(
        &format!("{base}cooling = true\ncooling_ionisation = \"non_equilibrium\"\n"),
        "t",
    )
    .unwrap();
    assert!(p.gas.non_equilibrium);
}

/// Solar-metallicity gas (n_H = 1, no background, 1e6 K) in steps of a
/// tenth of its cooling time, metal lines on: u after each step within 1 %
/// of the reference integration with the same metal rates (the solver's
/// bound), and faster than primordial gas (the metals do act).
#[test]
fn metal_rich_box_cools_as_the_reference_integration() {
    let (n_h, t0, z_metal) = (1.0, 1e6, benzine_sph::cooling::SOLAR_METALLICITY);
    let (mut params, mut p) = cooling_box(4, n_h, t0, None);
    params.gas.metal_cooling = true;
    params.gas.temperature_floor = 2e4;
    for z in &mut p.gas.as_mut().unwrap().metals {
        *z = z_metal;
    }
    let (primordial, units) = run_cooling(&params, 1.0).unwrap();
    let cooling = primordial.with_metallicity(z_metal).unwrap();
    let t_cool = cooling.state(n_h, t0).unwrap().cooling_time;
    let t_cool_0 = primordial.state(n_h, t0).unwrap().cooling_time;
    // The metals shorten the cooling time at 1e6 K several times over.
    assert!(t_cool < 0.5 * t_cool_0, "{t_cool} vs {t_cool_0}");
    params.run.dt = 0.1 * t_cool / units.time_s;
    params.run.n_steps = 5;
    let mdl = ThreadsMdl::single();
    let mut sim = Simulation::new(params, p).unwrap();
    sim.start(&mdl).unwrap();
    let q = sim.particles();
    let g = q.gas.as_ref().unwrap();
    let (n_h_0, u0) = (units.n_h(g.rho[0]), g.u[0] * units.energy_erg_g);
    let u_floor = cooling.energy(n_h_0, 2e4).unwrap();
    for k in 1..=5 {
        sim.step(&mdl).unwrap();
        let q = sim.particles();
        let g = q.gas.as_ref().unwrap();
        let i = q.id.iter().position(|&id| id == 0).unwrap();
        let want = reference(&cooling, n_h_0, u0, u_floor, k as f64 * 0.1 * t_cool);
        let dev = (g.u[i] * units.energy_erg_g / want - 1.0).abs();
        eprintln!("metals, step {k}: deviation {dev:.2e}");
        assert!(dev < 0.01, "step {k}: {dev}");
    }
}

/// A negative metallicity is an error naming the particle: the particle
/// store refuses it when the run is set up, and the cooling refuses it in
/// the kick (where diffusion could have made one).
#[test]
fn negative_metallicity_is_an_error_naming_the_particle() {
    let (mut params, mut p) = cooling_box(4, 1.0, 1e6, None);
    params.gas.metal_cooling = true;
    p.gas.as_mut().unwrap().metals[5] = -0.01;
    let id = p.id[5];
    let e = Simulation::new(params, p)
        .err()
        .expect("a negative metallicity must fail")
        .to_string();
    assert!(
        e.contains(&format!("id {id})")) && e.contains("metallicity") && e.contains("-0.01"),
        "{e}"
    );
    let c = Cooling::new(0.0, None).unwrap();
    let e = c.with_metallicity(-0.01).unwrap_err().to_string();
    assert!(e.contains("metallicity") && e.contains("-0.01"), "{e}");
}
