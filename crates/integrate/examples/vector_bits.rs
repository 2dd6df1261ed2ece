//! The vector-width check's program (scripts/vector-width.sh): it writes
//! the float64 bits of gravity forces, a gravity run on rungs and two
//! short SPH runs, one raw little-endian file per quantity, so that a
//! build for this CPU (`-C target-cpu=native`) and a portable build (no
//! target-cpu: baseline x86-64, SSE2) can be compared byte for byte.
//!
//!   vector_bits OUT_DIR
//!
//! It needs only the tree, SPH and the integrator (not the CLI with its
//! option parsing and HDF5), so its portable build is cheap (docs/ci.md,
//! stop 26). Everything runs on one rank with 2 rayon threads; the results
//! do not depend on the thread count, so any count would do.
//!
//! What it writes (OUT_DIR/NAME, f64 unless said):
//!
//! * `ic-plummer.*`, `ic-uniform.*`, `ic-small.*`: the generators that
//!   `benzine ic plummer` and `benzine ic uniform` call, with the check's
//!   seeds (pos, vel);
//! * `forces-CASE.acc`, `.pot`: `benzine forces`' calculation (the CLI's
//!   defaults: theta 0.7, order 4, buckets of 8, walk groups of
//!   [`DEFAULT_N_GROUP`], mixed precision) at order 4, order 1 with theta
//!   0.5, order 6, theta 1.0 with the relative criterion 0.001, periodic
//!   at order 6 (Ewald), and two that the CLI check did not have: order 4
//!   in double precision and the cell-cell walk (FMM);
//! * `run-stepK.*` for K = 0..4: the state (pos, vel, acc, pot; rung as
//!   one byte each) of a gravity run on rungs, the old check's run.toml
//!   (8000-particle Plummer, 4 steps of 0.0625, max_rung 4, eta 0.1,
//!   softening 0.01), after every step, in id order;
//! * `sph-box-stepK.*` and `sph-cloud-stepK.*`: the state (pos, vel, u,
//!   rho, du/dt, acc, metals) of two short gas runs after every step: a
//!   stirred periodic box (density, hydro forces, Monaghan viscosity with
//!   the Balsara limiter, thermal and metal diffusion, Courant steps on
//!   rungs) and a cold self-gravitating cloud (gravity on gas, open
//!   boundaries, the signal-velocity viscosity).
//!
//! It prints one line per file written, each part's wall time and, last,
//! how many files.

use benzine_integrate::Simulation;
use benzine_integrate::params::Params;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::{plummer, uniform_cube};
use benzine_particles::{Kind, Particles};
use benzine_tree::gravity::{DEFAULT_N_GROUP, GravityOptions, Precision, Walk, gravity_collective};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;
use std::path::PathBuf;
use std::time::Instant;

type Result<T> = std::result::Result<T, Box<dyn std::error::Error + Send + Sync>>;

/// Where the files go, and how many were written.
struct Out {
    dir: PathBuf,
    files: usize,
}

impl Out {
    fn write(&mut self, name: &str, bytes: Vec<u8>) -> Result<()> {
        let path = self.dir.join(name);
        benzine_io::write_file_atomically(&path, &bytes)
            .map_err(|e| format!("cannot write {}: {e}", path.display()))?;
        self.files += 1;
        println!("wrote {name} ({} bytes)", bytes.len());
        Ok(())
    }

    fn scalars(&mut self, name: &str, x: impl IntoIterator<Item = f64>) -> Result<()> {
        self.write(name, x.into_iter().flat_map(f64::to_le_bytes).collect())
    }

    fn vectors(&mut self, name: &str, x: impl IntoIterator<Item = [f64; 3]>) -> Result<()> {
        self.scalars(name, x.into_iter().flatten())
    }
}

fn main() {
    let mut args = std::env::args_os().skip(1);
    let (Some(dir), None) = (args.next(), args.next()) else {
        eprintln!("usage: vector_bits OUT_DIR");
        std::process::exit(2);
    };
    let pool = rayon::ThreadPoolBuilder::new()
        .num_threads(2)
        .build()
        .expect("cannot start the thread pool");
    let mut out = Out {
        dir: PathBuf::from(dir),
        files: 0,
    };
    if let Err(e) = pool.install(|| all(&mut out)) {
        eprintln!("vector_bits: {e}");
        std::process::exit(1);
    }
    println!("{} files in {}", out.files, out.dir.display());
}

fn all(out: &mut Out) -> Result<()> {
    if !out.dir.is_dir() {
        return Err(format!("{} is not a directory", out.dir.display()).into());
    }
    // `benzine ic plummer --n 20000 --eps 0.01 --seed 3`, `benzine ic
    // uniform --n 20000 --seed 4` (its default eps 0.01), and the run's
    // `--n 8000 --seed 5`. The CLI stores them as Tipsy (f32); here the
    // forces see the full f64 positions, which only exercises more bits.
    let big = plummer(20_000, 1.0, 1.0, 0.01, 3);
    let cube = uniform_cube(20_000, 1.0, -0.5, 1.0, 0.01, 4);
    let small = plummer(8000, 1.0, 1.0, 0.01, 5);
    for (name, p) in [("plummer", &big), ("uniform", &cube), ("small", &small)] {
        out.vectors(&format!("ic-{name}.pos"), p.pos.iter().copied())?;
        out.vectors(&format!("ic-{name}.vel"), p.vel.iter().copied())?;
    }

    let mdl = ThreadsMdl::single();
    let default = GravityOptions::default();
    debug_assert_eq!(default.n_group, DEFAULT_N_GROUP);
    let cases: [(&str, &Particles, GravityOptions); 7] = [
        ("order4", &big, default),
        (
            "order1",
            &big,
            GravityOptions {
                order: 1,
                theta: 0.5,
                ..default
            },
        ),
        (
            "order6",
            &big,
            GravityOptions {
                order: 6,
                ..default
            },
        ),
        (
            "reltol",
            &big,
            GravityOptions {
                theta: 1.0,
                rel_tol: Some(0.001),
                ..default
            },
        ),
        (
            "periodic6",
            &cube,
            GravityOptions {
                periodic: Some(1.0),
                order: 6,
                ..default
            },
        ),
        (
            "order4-double",
            &big,
            GravityOptions {
                precision: Precision::Double,
                ..default
            },
        ),
        (
            "fmm",
            &big,
            GravityOptions {
                walk: Walk::CellCell,
                ..default
            },
        ),
    ];
    for (name, p, opts) in cases {
        let t = Instant::now();
        let r = gravity_collective(&mdl, &p.pos, &p.mass, &p.eps, None, &opts)
            .map_err(|e| format!("forces {name}: {e}"))?;
        out.vectors(&format!("forces-{name}.acc"), r.acc)?;
        out.scalars(&format!("forces-{name}.pot"), r.pot)?;
        println!("forces {name}: {:.2} s", t.elapsed().as_secs_f64());
    }

    let t = Instant::now();
    gravity_run(out, &mdl, small)?;
    println!("gravity run: {:.2} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let (params, p) = stirred_box();
    gas_run(out, &mdl, "sph-box", params, p)?;
    println!("sph box: {:.2} s", t.elapsed().as_secs_f64());
    let t = Instant::now();
    let (params, p) = cold_cloud();
    gas_run(out, &mdl, "sph-cloud", params, p)?;
    println!("sph cloud: {:.2} s", t.elapsed().as_secs_f64());
    Ok(())
}

/// The old check's run.toml: 4 steps of 0.0625 on rungs to 4, eta 0.1.
fn gravity_run(out: &mut Out, mdl: &ThreadsMdl, p: Particles) -> Result<()> {
    let mut params = Params::default();
    params.run.n_steps = 4;
    params.run.dt = 0.0625;
    params.run.max_rung = 4;
    params.run.eta = 0.1;
    params.gravity.softening = Some(0.01);
    params.run.output = scratch(out, "run");
    let mut sim = Simulation::new(params, p)?;
    sim.start(mdl)?;
    state(out, "run-step0", sim.particles(), false)?;
    for k in 1..=4 {
        sim.step(mdl)?;
        state(out, &format!("run-step{k}"), sim.particles(), false)?;
    }
    Ok(())
}

/// A 10^3 lattice of gas in a periodic box of side 10, jittered, stirred
/// at about the sound speed and with u and the metallicity varying along
/// x, gravity off: density, pressure forces, viscosity (Monaghan's, with
/// the Balsara limiter), thermal and metal diffusion, and the Courant
/// condition spreading the particles over rungs.
fn stirred_box() -> (Params, Particles) {
    let n = 10;
    let l = n as f64;
    let mut rng = Pcg64::seed_from_u64(6);
    let mut p = Particles::new();
    for i in 0..n * n * n {
        let lattice = [(i % n) as f64, ((i / n) % n) as f64, (i / (n * n)) as f64];
        let x = lattice.map(|c| c + 0.5 - 0.5 * l + 0.2 * (rng.random::<f64>() - 0.5));
        let v = [0.0; 3].map(|_: f64| rng.random::<f64>() - 0.5);
        p.push(Kind::Gas, i as u64, x, v, 1.0, 0.0);
    }
    let k = std::f64::consts::TAU / l;
    let g = p.gas.as_mut().expect("gas particles have gas fields");
    for i in 0..n * n * n {
        let x = p.pos[i][0];
        g.u[i] = 0.3 * (1.0 + 0.5 * (k * x).sin());
        g.metals[i] = if x < 0.0 { 0.02 } else { 0.0 };
    }
    let mut params = Params::default();
    params.gas.enabled = true;
    params.gas.n_smooth = 32;
    params.gas.thermal_diffusion = 0.03;
    params.gas.metal_diffusion = 0.03;
    params.gas.periodic_box = Some([l; 3]);
    params.gravity.enabled = false;
    params.run.dt = 0.4;
    params.run.max_rung = 6;
    (params, p)
}

/// 1000 gas particles of mass 1/1000 in a unit sphere with density ~ 1/r
/// (Evrard's profile), at rest, u = 0.05 (G = M = R = 1), softening
/// 0.05: gravity on the gas with open boundaries, the collapse's first
/// compression, the signal-velocity viscosity.
fn cold_cloud() -> (Params, Particles) {
    let n = 1000;
    let mut rng = Pcg64::seed_from_u64(7);
    let mut p = Particles::new();
    for i in 0..n {
        // M(<r) = r^2: r = sqrt(uniform).
        let r = rng.random::<f64>().sqrt();
        let z: f64 = rng.random_range(-1.0..1.0);
        let phi: f64 = rng.random_range(0.0..std::f64::consts::TAU);
        let s = (1.0 - z * z).sqrt();
        let x = [r * s * phi.cos(), r * s * phi.sin(), r * z];
        p.push(Kind::Gas, i as u64, x, [0.0; 3], 1.0 / n as f64, 0.05);
    }
    for u in &mut p.gas.as_mut().expect("gas particles have gas fields").u {
        *u = 0.05;
    }
    let mut params = Params::default();
    params.gas.enabled = true;
    params.gas.n_smooth = 32;
    params.gas.viscosity = benzine_sph::Viscosity::SignalVelocity;
    params.run.dt = 0.05;
    params.run.max_rung = 6;
    (params, p)
}

fn gas_run(
    out: &mut Out,
    mdl: &ThreadsMdl,
    name: &str,
    mut params: Params,
    p: Particles,
) -> Result<()> {
    let steps = 4;
    params.run.n_steps = steps;
    params.run.output = scratch(out, name);
    let mut sim = Simulation::new(params, p)?;
    sim.start(mdl)?;
    state(out, &format!("{name}-step0"), sim.particles(), true)?;
    for k in 1..=steps {
        sim.step(mdl)?;
        state(out, &format!("{name}-step{k}"), sim.particles(), true)?;
    }
    Ok(())
}

/// The run's output base name. [`Simulation::step`] writes no snapshot or
/// checkpoint (only [`Simulation::run`] does), so nothing is written
/// there; it points into the output directory all the same.
fn scratch(out: &Out, name: &str) -> PathBuf {
    out.dir.join(format!("{name}.scratch"))
}

/// Write the float64 state of `p` in id order: pos, vel, acc, pot, rung
/// (bytes), and with `gas` also u, rho, du/dt and the metallicity.
fn state(out: &mut Out, name: &str, p: &Particles, gas: bool) -> Result<()> {
    let mut order: Vec<usize> = (0..p.len()).collect();
    order.sort_by_key(|&i| p.id[i]);
    out.vectors(&format!("{name}.pos"), order.iter().map(|&i| p.pos[i]))?;
    out.vectors(&format!("{name}.vel"), order.iter().map(|&i| p.vel[i]))?;
    out.vectors(&format!("{name}.acc"), order.iter().map(|&i| p.acc[i]))?;
    out.scalars(&format!("{name}.pot"), order.iter().map(|&i| p.pot[i]))?;
    out.write(
        &format!("{name}.rung"),
        order.iter().map(|&i| p.rung[i].0).collect(),
    )?;
    if gas {
        let g = p.gas.as_ref().ok_or("a gas run without gas fields")?;
        out.scalars(&format!("{name}.u"), order.iter().map(|&i| g.u[i]))?;
        out.scalars(&format!("{name}.rho"), order.iter().map(|&i| g.rho[i]))?;
        out.scalars(&format!("{name}.dudt"), order.iter().map(|&i| g.du_dt[i]))?;
        out.scalars(
            &format!("{name}.metals"),
            order.iter().map(|&i| g.metals[i]),
        )?;
    }
    Ok(())
}
