//! `benzine ic hernquist|glass|evrard|sod|sedov`: the non-cosmological
//! initial conditions of `benzine_ic` written as a snapshot (Tipsy, or
//! HDF5 when the name ends in `.hdf5`/`.h5`) and `OUT.toml`, a parameter
//! file that `benzine run` takes.

use anyhow::{Context, Result, bail};
use benzine_ic::glass::{GlassOptions, make_glass, tile_glass};
use benzine_ic::hernquist::Hernquist;
use benzine_ic::setups::{Evrard, Sedov, Sod};
use benzine_io::gadget_hdf5::{Hdf5WriteOptions, SnapshotHeader, write_hdf5_snapshot};
use benzine_io::tipsy::{TemperatureUnits, TipsyReadOptions, TipsyWriteOptions, read_tipsy};
use benzine_particles::Particles;
use std::path::Path;

/// Options of the kinds built here (flattened into `benzine ic`).
#[derive(clap::Args, Debug)]
pub struct ShapeArgs {
    /// Copies of the glass per side (glass: of the relaxed glass in the
    /// unit box, default 1; evrard: in the cube of side 2R, default 2;
    /// sedov: in the box, default 2).
    #[arg(long)]
    pub tiles: Option<usize>,
    /// A unit-box Tipsy glass (as GASOLINE's glass16.std) for evrard and
    /// sedov instead of relaxing one of --n particles.
    #[arg(long)]
    pub glass: Option<std::path::PathBuf>,
    /// Mass: hernquist the untruncated model's M (default 1), evrard the
    /// sphere's (default 1).
    #[arg(long, allow_negative_numbers = true)]
    pub mass: Option<f64>,
    /// Hernquist scale radius a (code length).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    pub a: f64,
    /// Hernquist: the model's mass fraction kept (truncation radius
    /// a sqrt(X) / (1 - sqrt(X))).
    #[arg(
        long = "mass-fraction",
        allow_negative_numbers = true,
        default_value_t = 0.99
    )]
    pub mass_fraction: f64,
    /// Evrard sphere radius R (code length).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    pub radius: f64,
    /// Evrard specific internal energy (G = M = R = 1: 0.05).
    #[arg(long, allow_negative_numbers = true, default_value_t = 0.05)]
    pub u: f64,
    /// Sedov blast energy (code energy).
    #[arg(long, allow_negative_numbers = true, default_value_t = 1.0)]
    pub energy: f64,
}

/// The glass's particles: `n` default per kind (4096; sod's left glass
/// 344, GASOLINE's resolution: 25,800 particles in the 30 x 2 x 2 tube).
fn relaxed(n: usize, seed: u64) -> Result<Vec<[f64; 3]>> {
    let t = std::time::Instant::now();
    // 32 neighbours (glass16's), fewer in glasses too small for them.
    let g = make_glass(&GlassOptions {
        n,
        seed,
        n_smooth: 32.min(n / 4),
        ..GlassOptions::default()
    })
    .context("cannot make the glass")?;
    eprintln!(
        "glass of {n}: density scatter {:.4} -> {:.4} in {} steps ({:.1} s)",
        g.scatter[0],
        g.final_scatter(),
        g.scatter.len() - 1,
        t.elapsed().as_secs_f64()
    );
    Ok(g.pos)
}

fn glass_of(args: &ShapeArgs, n: usize, seed: u64) -> Result<Vec<[f64; 3]>> {
    match &args.glass {
        None => relaxed(n, seed),
        Some(path) => Ok(read_tipsy(path, &TipsyReadOptions::default())
            .with_context(|| format!("cannot read the glass {}", path.display()))?
            .particles
            .pos),
    }
}

/// What to write: the particles, the header time, the gas's gamma, and
/// the parameter file's sections after `[run]`'s input and output.
struct Made {
    particles: Particles,
    gamma: f64,
    box_size: f64,
    toml: String,
    what: String,
}

/// `benzine ic KIND` for the kinds of this module.
pub fn write_ic(
    kind: &str,
    n: Option<usize>,
    eps: Option<f64>,
    seed: u64,
    output: &Path,
    args: &ShapeArgs,
) -> Result<()> {
    if n == Some(0) {
        bail!("--n must be positive, got 0");
    }
    if let Some(e) = eps
        && !(e.is_finite() && e >= 0.0)
    {
        bail!("--eps must be a non-negative number, got {e}");
    }
    if args.tiles == Some(0) {
        bail!("--tiles must be positive, got 0");
    }
    let ctx = || format!("benzine ic {kind}");
    let made = match kind {
        "hernquist" => {
            let h = Hernquist {
                n: n.unwrap_or(10_000),
                mass: args.mass.unwrap_or(1.0),
                a: args.a,
                mass_fraction: args.mass_fraction,
                g: 1.0,
                eps: eps.unwrap_or(0.01),
                seed,
            };
            let p = h.generate().with_context(ctx)?;
            Made {
                what: format!(
                    "Hernquist sphere, M {} a {} truncated at {:.4} ({} of the mass)",
                    h.mass,
                    h.a,
                    h.truncation_radius(),
                    h.mass_fraction
                ),
                toml: format!(
                    "n_steps = 100\ndt = {dt:e}\nmax_rung = 8\neta = 0.1\neps_acc_step = true\n\
                     output_interval = 50\nlog_interval = 10\n\n[gravity]\ntheta = 0.7\norder = 4\n",
                    // A tenth of the scale radius's dynamical time sqrt(a^3 / G M).
                    dt = 0.1 * (h.a.powi(3) / h.mass).sqrt()
                ),
                particles: p,
                gamma: 5.0 / 3.0,
                box_size: 0.0,
            }
        }
        "glass" => {
            let n = n.unwrap_or(4096);
            let tiles = args.tiles.unwrap_or(1);
            let g = relaxed(n, seed)?;
            let pos = tile_glass(&g, tiles, 1.0);
            let m = 1.0 / pos.len() as f64;
            let mut p = Particles::with_capacity(pos.len());
            let eps = eps.unwrap_or(0.0);
            for (i, x) in pos.iter().enumerate() {
                p.push(benzine_particles::Kind::Gas, i as u64, *x, [0.0; 3], m, eps);
            }
            let h = benzine_ic::glass::h_for_neighbours(32, pos.len() as f64);
            let gas = p.gas.as_mut().expect("gas");
            gas.u.iter_mut().for_each(|u| *u = 1.0);
            gas.u_pred.iter_mut().for_each(|u| *u = 1.0);
            gas.rho.iter_mut().for_each(|r| *r = 1.0);
            gas.h.iter_mut().for_each(|x| *x = h);
            Made {
                what: format!(
                    "glass of {n} particles, {tiles}^3 copies in the unit box, rho 1, u 1"
                ),
                toml: "n_steps = 10\ndt = 0.01\nmax_rung = 4\n\n[gravity]\nenabled = false\n\n\
                       [gas]\nenabled = true\nn_smooth = 32\ngamma = 1.6666666666666667\n\
                       periodic_box = [1.0, 1.0, 1.0]\n"
                    .into(),
                particles: p,
                gamma: 5.0 / 3.0,
                box_size: 1.0,
            }
        }
        "evrard" => {
            let tiles = args.tiles.unwrap_or(2);
            let g = glass_of(args, n.unwrap_or(4096), seed)?;
            let e = Evrard {
                mass: args.mass.unwrap_or(1.0),
                radius: args.radius,
                u: args.u,
                eps: eps.unwrap_or(0.01),
                ..Evrard::default()
            };
            let p = e.generate(&g, tiles).with_context(ctx)?;
            Made {
                what: format!(
                    "Evrard sphere, M {} R {} u {}, {tiles}^3 glass copies",
                    e.mass, e.radius, e.u
                ),
                // GASOLINE's evrardcollapse.param: 30 steps of 0.0258.
                toml: "n_steps = 30\ndt = 0.0258\nmax_rung = 8\neta = 0.3\noutput_interval = 10\nlog_interval = 1\n\n\
                       [gravity]\ntheta = 0.7\norder = 4\n\n[gas]\nenabled = true\nn_smooth = 32\n\
                       gamma = 1.6666666666666667\n"
                    .into(),
                particles: p,
                gamma: 5.0 / 3.0,
                box_size: 0.0,
            }
        }
        "sod" => {
            let sod = Sod::default();
            let n_left = n.unwrap_or(344);
            let n_right = sod.right_glass_size(n_left);
            if n_right < 64 {
                bail!(
                    "--n {n_left}: the right half's glass would hold {n_right} particles (a quarter), \
                     and a glass needs at least 64: use --n 256 or more"
                );
            }
            let left = relaxed(n_left, seed).with_context(ctx)?;
            let right = relaxed(n_right, seed.wrapping_add(1)).with_context(ctx)?;
            let s = sod.generate(&left, &right).with_context(ctx)?;
            Made {
                what: format!(
                    "Sod tube 30 x 2 x 2, left rho 1 P 1 ({} particles), right rho {} P 0.1795, gamma 1.4",
                    s.n_left, s.rho_right
                ),
                // GASOLINE's shocktube.param: 400 steps of 0.01.
                toml: "n_steps = 400\ndt = 0.01\nmax_rung = 6\noutput_interval = 100\nlog_interval = 10\n\n\
                       [gravity]\nenabled = false\n\n[gas]\nenabled = true\nn_smooth = 64\ngamma = 1.4\n\
                       periodic_box = [30.0, 2.0, 2.0]\n"
                    .into(),
                particles: s.particles,
                gamma: 1.4,
                box_size: 0.0,
            }
        }
        "sedov" => {
            let g = glass_of(args, n.unwrap_or(4096), seed)?;
            let sedov = Sedov {
                tiles: args.tiles.unwrap_or(2),
                energy: args.energy,
                ..Sedov::default()
            };
            let s = sedov.generate(&g).with_context(ctx)?;
            Made {
                what: format!(
                    "Sedov blast, E {} in {} particles, rho 1, P 1e-5, gamma 5/3, periodic box 1",
                    s.energy,
                    s.heated.len()
                ),
                // The blast reaches R = 0.35 at t = 0.05 (E = rho = 1).
                toml: "n_steps = 50\ndt = 0.001\nmax_rung = 10\noutput_interval = 25\nlog_interval = 5\n\n\
                       [gravity]\nenabled = false\n\n[gas]\nenabled = true\nn_smooth = 64\n\
                       gamma = 1.6666666666666667\nperiodic_box = [1.0, 1.0, 1.0]\n"
                    .into(),
                particles: s.particles,
                gamma: 5.0 / 3.0,
                box_size: 1.0,
            }
        }
        other => bail!("unknown kind of initial conditions {other:?}"),
    };
    write(output, &made)
}

fn write(output: &Path, made: &Made) -> Result<()> {
    // gas_const = mu = 1: the Tipsy temperature is u (gamma - 1).
    let temperature = TemperatureUnits {
        gas_const: 1.0,
        mean_molecular_weight: 1.0,
        gamma: made.gamma,
    };
    if crate::files::hdf5_name(output) {
        let header = SnapshotHeader {
            time: 0.0,
            comoving: false,
            box_size: made.box_size,
            omega0: 0.0,
            omega_lambda: 0.0,
            hubble_param: 0.0,
        };
        let opts = Hdf5WriteOptions {
            temperature,
            ..Hdf5WriteOptions::default()
        };
        write_hdf5_snapshot(output, &header, &made.particles, &opts)
    } else {
        let opts = TipsyWriteOptions {
            temperature,
            ..TipsyWriteOptions::default()
        };
        benzine_io::tipsy::write_tipsy(output, 0.0, &made.particles, &opts)
    }
    .with_context(|| format!("cannot write {}", output.display()))?;
    let name = output
        .file_name()
        .map(|f| f.to_string_lossy().into_owned())
        .unwrap_or_default();
    let toml_path = crate::with_suffix(output, "toml");
    let text = format!(
        "# benzine run parameters for `benzine ic`'s {}.\n\
         # `benzine params --explain` lists every parameter.\n\
         [run]\ninput = {name:?}\noutput = {:?}\n{}",
        made.what,
        format!("{name}.out"),
        made.toml
    );
    benzine_io::write_file_atomically(&toml_path, text.as_bytes())
        .with_context(|| format!("cannot write {}", toml_path.display()))?;
    println!(
        "wrote {} ({}, {} particles) and {}: run it with `benzine run {}`",
        output.display(),
        made.what,
        made.particles.len(),
        toml_path.display(),
        toml_path.display()
    );
    Ok(())
}
