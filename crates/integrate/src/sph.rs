//! The SPH hooks of the step driver ([`SphHydro`]): `[gas]` parameters
//! mapped onto [`benzine_sph::SphOptions`], the force calculation on the
//! driver's tree, and the internal energy and predicted quantities
//! advanced with the kicks and drifts.
//!
//! # Predicted quantities
//!
//! A gas particle's neighbours see its velocity and internal energy
//! predicted to the time of the force calculation (GASOLINE's `vPred`,
//! `uPred`): at every drift, `vel_pred += acc K` and `u_pred += du/dt dt`
//! for every gas particle (`K` the kick factor of the interval); after a
//! closing kick, which synchronises the particle, `vel_pred = vel` and
//! `u_pred = u`. For a particle in the middle of its step this is
//! `v(t_0) + a (t - t_0)`, the first-order prediction from the start of
//! its step; an active particle's own force uses the same prediction.
//!
//! # Metals
//!
//! With metal diffusion (`gas.metal_diffusion > 0`) the metal mass
//! fraction is kicked like `u`, with the `dZ/dt` of the particle's last
//! force calculation. Neighbours see the metallicity of their last kick
//! (GASOLINE predicts it; here the first-order prediction is left out,
//! which matters only for particles on different rungs).
//!
//! # Internal energy
//!
//! `u` is kicked like the momenta, with the `du/dt` of the particle's last
//! force calculation over the kick's interval of time (physical `u`, code
//! time). A kick that would leave `u <= 0` is an error naming the
//! particle: its step was too long for its cooling, which only a smaller
//! `gas.eta_courant` cures (the error never passes silently).
//!
//! # Radiative cooling (`gas.cooling`)
//!
//! GASOLINE's form: cooling acts in the kicks. Each kick of a gas particle
//! over `[t1, t2]` integrates `u` with the stiff solver of
//! [`benzine_sph::cooling`] ([`cool_particle`]) at the density of its last
//! force calculation (physical: comoving over a^3), with the `du/dt` of
//! that calculation (compression, viscosity, diffusion) held fixed, as
//! GASOLINE's `CoolIntegrateEnergyCode` holds its `ExternalHeating`, the
//! rates at the interval's middle (z from a), never below
//! `gas.temperature_floor`. In comoving runs the Hubble flow's adiabatic
//! cooling, `-3 (gamma - 1) H u`, is not in that `du/dt` (the force pass
//! leaves it out, [`SphOptions::hubble_cooling_in_kick`]): the solver
//! integrates it exactly with the cooling, at the interval's mean H,
//! `ln(a2 / a1) / (t2 - t1)`, so that `u a^{3 (gamma - 1)}` is constant
//! when nothing else acts, however long the step (a kick holding `-2 H u`
//! fixed over `H dt ~ 0.3` left the adiabat 55 percent low by z = 26:
//! docs/cooling.md). Physical runs are unchanged (the same bits). With
//! `gas.metal_cooling` each particle's metal mass fraction (`metals`)
//! scales the Cloudy metal lines; a negative one is an error naming the
//! particle. After an opening kick the particle's `du_dt`
//! becomes the kick's mean rate, cooling included (GASOLINE's `uDot`), and
//! the drift predicts `u_pred` with it from the step's start towards the
//! kicked `u`, no further. The force calculation before the particle's
//! closing kick resets `du_dt` to the external rate, so at every
//! synchronised time (snapshots, checkpoints) it is the external rate and
//! the checkpoint needs no more state for it. With
//! `gas.cooling_ionisation = "non_equilibrium"` each kick integrates the
//! particle's species (`GasFields::ions`) with its `u`
//! ([`cool_particle_species`]); a particle without them (all zero) starts
//! from the equilibrium at its density and `u`; they are in the
//! checkpoint's records (version 4) and give the snapshots' T and
//! fractions. Particles cool independently on rayon's threads: the same
//! bits on any number of them.

use benzine_mdl::{Mdl, MdlExt};
use benzine_particles::{GasFields, Kind, Particles};
use benzine_sph::cooling::{
    CodeUnits, Cooling, CoolingError, NonEqOptions, Species, StiffOptions, cool_particle,
    cool_particle_species, cooling_at, initial_species,
};
use benzine_sph::{Expansion, GasInput, SphOptions, sph_forces};
use benzine_tree::global::GlobalTree;
use rayon::prelude::*;

use crate::cosmology::Frame;
use crate::error::IntegrateError;
use crate::hydro::{Hydro, HydroContext};
use crate::params::Params;

/// The SPH options of `params` (`[gas]`).
pub fn sph_options(params: &Params) -> SphOptions {
    let g = &params.gas;
    SphOptions {
        kernel: g.kernel,
        n_smooth: g.n_smooth,
        gamma: g.gamma,
        gas_model: g.model,
        density_form: g.density_form,
        force_form: g.force_form,
        viscosity: g.viscosity,
        alpha: g.alpha,
        beta: g.beta,
        balsara: g.viscosity_limiter,
        eta_courant: g.eta_courant,
        h_min_over_soft: g.h_min_over_soft,
        step_limiter: (g.step_limiter > 0.0).then_some(g.step_limiter),
        fast_gas: g.fast_gas,
        analytic_hubble_cooling: g.analytic_hubble_cooling,
        // The cooling kick integrates the Hubble term itself (module doc).
        hubble_cooling_in_kick: g.cooling && g.enabled,
        thermal_diffusion: g.thermal_diffusion,
        thermal_diffusion_form: g.thermal_diffusion_form,
        metal_diffusion: g.metal_diffusion,
        eta_diffusion: g.eta_diffusion,
    }
}

/// GASOLINE's SPH as the driver's [`Hydro`]: with it a run evolves gas
/// (`gas.enabled`); without gas particles it does nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct SphHydro {
    /// The work of the kicks since the last [`Hydro::take_work`].
    work: f64,
}

impl SphHydro {
    /// The SPH hooks.
    pub fn new() -> SphHydro {
        SphHydro::default()
    }
}

/// The expansion at a force calculation.
fn expansion(frame: &Frame, a: f64) -> Expansion {
    match frame {
        Frame::Physical => Expansion::PHYSICAL,
        Frame::Comoving(c) => Expansion {
            a,
            hubble: c.hubble(a),
            v_fac: 1.0 / (a * a),
        },
    }
}

fn gas_fields(p: &mut Particles) -> &mut GasFields {
    let n = p.len();
    p.gas.get_or_insert_with(|| GasFields::with_len(n))
}

/// The cooling of a run at expansion factor `a`, and its code units.
pub fn run_cooling(params: &Params, a: f64) -> Result<(Cooling, CodeUnits), IntegrateError> {
    let units = params.run.units().ok_or_else(|| IntegrateError::Param {
        name: "gas.cooling",
        value: "true".to_string(),
        reason: "needs run.mass_unit_msun and run.length_unit_kpc".to_string(),
    })?;
    let g = &params.gas;
    let z = if params.cosmology.comoving {
        (1.0 / a - 1.0).max(0.0)
    } else {
        0.0
    };
    let cooling = cooling_at(z, g.uv_background.then_some(g.uv_table))
        .map_err(|e| IntegrateError::Sph(e.into()))?;
    let units = CodeUnits::from_mass_length_time(units.mass_g, units.length_cm, units.time_s);
    Ok((cooling, units))
}

/// The physical code density of a particle of code density `rho` (the
/// frame of the positions) at expansion factor `a`.
pub fn physical_density(params: &Params, rho: f64, a: f64) -> f64 {
    if params.cosmology.comoving {
        rho / (a * a * a)
    } else {
        rho
    }
}

/// The internal energies and ionisation fractions at the end of a kick
/// over `[t1, t2]` of the gas particles in `mask` (others: their `u` and
/// `ions`), integrated with the stiff solver at the density of their last
/// force calculation, with their `du/dt` (compression, viscosity,
/// diffusion) held fixed, the rates at the interval's middle. With
/// `gas.cooling_ionisation = "non_equilibrium"` the species are integrated
/// with u (a particle without them starts from the equilibrium at its
/// density and u); otherwise they stay as they are. Each particle
/// independently, on rayon's threads: the same bits on any number of them.
fn cool_kick(
    particles: &Particles,
    mask: &[bool],
    t1: f64,
    t2: f64,
    ctx: &HydroContext<'_>,
) -> Result<Vec<(f64, [f64; 5])>, IntegrateError> {
    let g = particles
        .gas
        .as_ref()
        .expect("the caller checked the gas fields");
    let a = ctx.frame.expansion_at(0.5 * (t1 + t2))?;
    let (cooling, units) = run_cooling(ctx.params, a)?;
    // The Hubble term -3 (gamma - 1) H u, left out of du/dt by the force
    // pass, with the mean of H over the interval: the solver integrates
    // it exactly, so u a^{3 (gamma - 1)} is constant without other terms.
    let decay_rate = if ctx.params.cosmology.comoving && t2 > t1 {
        let (a1, a2) = (ctx.frame.expansion_at(t1)?, ctx.frame.expansion_at(t2)?);
        3.0 * (ctx.params.gas.gamma - 1.0) * (a2 / a1).ln() / (t2 - t1)
    } else {
        0.0
    };
    let t_floor = ctx.params.gas.temperature_floor;
    let opts = StiffOptions {
        t_floor,
        ..StiffOptions::default()
    };
    let noneq_opts = NonEqOptions {
        t_floor,
        ..NonEqOptions::default()
    };
    let non_equilibrium = ctx.params.gas.non_equilibrium;
    let metals = ctx.params.gas.metal_cooling;
    // Each particle's (u, ionisation), or its index and error.
    type Cooled = Result<(f64, [f64; 5]), (usize, CoolingError)>;
    let out: Vec<Cooled> = (0..particles.len())
        .into_par_iter()
        .map(|i| {
            if !mask[i] || particles.kind[i] != Kind::Gas {
                return Ok((g.u[i], g.ions[i]));
            }
            let rho = physical_density(ctx.params, g.rho[i], a);
            let cooling = if metals {
                cooling.with_metallicity(g.metals[i]).map_err(|e| (i, e))?
            } else {
                cooling
            };
            if non_equilibrium {
                let ions = if g.ions[i] == [0.0; 5] {
                    initial_species(&cooling, &units, rho, g.u[i], t_floor).map_err(|e| (i, e))?
                } else {
                    Species::from_array(g.ions[i])
                };
                return cool_particle_species(
                    &cooling,
                    &units,
                    rho,
                    g.u[i],
                    &ions,
                    g.du_dt[i],
                    decay_rate,
                    t2 - t1,
                    &noneq_opts,
                )
                .map(|(c, s)| (c.u, s.to_array()))
                .map_err(|e| (i, e));
            }
            cool_particle(
                &cooling,
                &units,
                rho,
                g.u[i],
                g.du_dt[i],
                decay_rate,
                t2 - t1,
                &opts,
            )
            .map(|c| (c.u, g.ions[i]))
            .map_err(|e| (i, e))
        })
        .collect();
    out.into_iter()
        .map(|r| {
            r.map_err(|(i, e)| IntegrateError::Gas {
                id: particles.id[i],
                reason: format!(
                    "{e} (density {} code, u {} code, du/dt {} code, metallicity {}, \
                     ionisation {:?})",
                    g.rho[i], g.u[i], g.du_dt[i], g.metals[i], g.ions[i]
                ),
            })
        })
        .collect()
}

impl Hydro for SphHydro {
    fn evolves_gas(&self) -> bool {
        true
    }

    fn forces<M: Mdl>(
        &mut self,
        mdl: &M,
        particles: &mut Particles,
        active: &[bool],
        tree: &GlobalTree,
        ctx: &HydroContext<'_>,
    ) -> Result<(), IntegrateError> {
        let is_gas: Vec<bool> = particles.kind.iter().map(|&k| k == Kind::Gas).collect();
        let n_gas = is_gas.iter().filter(|&&g| g).count() as u64;
        if !ctx.params.gas.enabled || mdl.sum_u64(n_gas) == 0 {
            return Ok(());
        }
        let opts = sph_options(ctx.params);
        let dt_now: Vec<f64> = particles
            .rung
            .iter()
            .map(|r| ctx.base_step / f64::from(1u32 << r.0))
            .collect();
        gas_fields(particles);
        let p = &*particles;
        let g = p.gas.as_ref().expect("gas fields were just made");
        let input = GasInput {
            pos: &p.pos,
            mass: &p.mass,
            eps: &p.eps,
            is_gas: &is_gas,
            vel: &g.vel_pred,
            u: &g.u_pred,
            dt: Some(&dt_now),
            h_old: Some(&g.h),
            rho_old: Some(&g.rho),
            metals: Some(&g.metals),
        };
        let exp = expansion(ctx.frame, ctx.a);
        let r = sph_forces(mdl, tree, &input, active, &opts, &exp).map_err(|e| match e {
            benzine_sph::SphError::BadParticle {
                index,
                field,
                value,
                reason,
            } => IntegrateError::Gas {
                id: p.id[index],
                reason: format!("{field} = {value}: {reason}"),
            },
            e => IntegrateError::Sph(e),
        })?;
        let p = particles;
        let n = p.len();
        let g = p.gas.as_mut().expect("gas fields exist");
        for i in (0..n).filter(|&i| is_gas[i]) {
            if r.updated[i] {
                g.h[i] = r.h[i];
                g.rho[i] = r.rho[i];
                g.pressure[i] = r.pressure[i];
                g.sound_speed[i] = r.sound_speed[i];
            }
            if active[i] {
                for k in 0..3 {
                    p.acc[i][k] += r.acc[i][k];
                }
                g.du_dt[i] = r.du_dt[i];
                g.du_dt_work[i] = r.du_dt_work[i];
                g.dmetals_dt[i] = r.dmetals_dt[i];
                g.dt[i] = r.dt[i];
                p.work[i] += f64::from(r.pairs[i]);
            }
        }
        Ok(())
    }

    fn kick(
        &mut self,
        particles: &mut Particles,
        mask: &[bool],
        t1: f64,
        t2: f64,
        _kick_factor: f64,
        ctx: &HydroContext<'_>,
    ) -> Result<(), IntegrateError> {
        if particles.gas.is_none() {
            return Ok(());
        }
        let cooled = if ctx.params.gas.cooling && ctx.params.gas.enabled {
            Some(cool_kick(particles, mask, t1, t2, ctx)?)
        } else {
            None
        };
        let Some(g) = particles.gas.as_mut() else {
            return Ok(());
        };
        let evolves = ctx.params.gas.model.evolves_u();
        let metals = ctx.params.gas.metal_diffusion > 0.0;
        // The energy check's work: a^2 m du_work/dt over the kick, a at its
        // middle (in the frame of the log's thermal energy, a^2 E_th).
        let work_factor = if ctx.frame.is_comoving() && evolves {
            let a_mid = ctx.frame.expansion_at(0.5 * (t1 + t2))?;
            a_mid * a_mid * (t2 - t1)
        } else {
            t2 - t1
        };
        let mut work = 0.0;
        for i in 0..particles.kind.len() {
            if !mask[i] || particles.kind[i] != Kind::Gas {
                continue;
            }
            if evolves {
                work += particles.mass[i] * g.du_dt_work[i] * work_factor;
            }
            if metals {
                let z = g.metals[i] + g.dmetals_dt[i] * (t2 - t1);
                if !(z >= 0.0 && z.is_finite()) {
                    return Err(IntegrateError::Gas {
                        id: particles.id[i],
                        reason: format!(
                            "its metallicity would become {z} (Z = {}, dZ/dt = {}, over {} \
                             code time): the gas step is too long for its metal diffusion; \
                             lower gas.eta_diffusion",
                            g.metals[i],
                            g.dmetals_dt[i],
                            t2 - t1
                        ),
                    });
                }
                g.metals[i] = z;
            }
            if let Some(cooled) = &cooled {
                let (u, ions) = cooled[i];
                g.ions[i] = ions;
                // After an opening kick the drift predicts u for the
                // neighbours with the kick's mean rate, cooling included
                // (GASOLINE's uDot); a closing kick's particle gets new
                // forces, and with them the external rate, before its
                // next kick.
                if !ctx.closing && t2 > t1 {
                    g.du_dt[i] = (u - g.u[i]) / (t2 - t1);
                }
                g.u[i] = u;
            } else if evolves {
                let u = g.u[i] + g.du_dt[i] * (t2 - t1);
                if !(u > 0.0 && u.is_finite()) {
                    return Err(IntegrateError::Gas {
                        id: particles.id[i],
                        reason: format!(
                            "its internal energy would become {u} (u = {}, du/dt = {}, over \
                             {} code time): the gas step is too long for its cooling; lower \
                             gas.eta_courant",
                            g.u[i],
                            g.du_dt[i],
                            t2 - t1
                        ),
                    });
                }
                g.u[i] = u;
            }
            if ctx.closing {
                g.vel_pred[i] = particles.vel[i];
                g.u_pred[i] = g.u[i];
            }
        }
        self.work += work;
        Ok(())
    }

    fn take_work(&mut self) -> f64 {
        std::mem::take(&mut self.work)
    }

    fn drift(
        &mut self,
        particles: &mut Particles,
        t1: f64,
        t2: f64,
        _drift_factor: f64,
        ctx: &HydroContext<'_>,
    ) -> Result<(), IntegrateError> {
        let Some(g) = particles.gas.as_mut() else {
            return Ok(());
        };
        let k = ctx.frame.kick_factor(t1, t2)?;
        let evolves = ctx.params.gas.model.evolves_u();
        let cooling = ctx.params.gas.cooling && ctx.params.gas.enabled;
        for i in 0..particles.kind.len() {
            if particles.kind[i] != Kind::Gas {
                continue;
            }
            for d in 0..3 {
                g.vel_pred[i][d] += particles.acc[i][d] * k;
            }
            if cooling {
                // Linear with the opening kick's mean rate, from u at the
                // step's start towards the kicked u (which lies half a
                // step on), and no further: past it the prediction holds,
                // so it never leaves the range the solver's u spans.
                let u = g.u_pred[i] + g.du_dt[i] * (t2 - t1);
                g.u_pred[i] = if g.du_dt[i] < 0.0 {
                    u.max(g.u[i])
                } else {
                    u.min(g.u[i])
                };
            } else if evolves {
                // Linear, as the kick; floored at a tenth for the
                // prediction only (a long drift of strongly cooling gas),
                // which the particle's own kick then checks.
                let u = g.u_pred[i] + g.du_dt[i] * (t2 - t1);
                g.u_pred[i] = u.max(0.1 * g.u_pred[i]);
            }
        }
        Ok(())
    }

    fn courant_dt(&self, particles: &Particles, i: usize, _ctx: &HydroContext<'_>) -> Option<f64> {
        let g = particles.gas.as_ref()?;
        (particles.kind[i] == Kind::Gas && g.dt[i].is_finite()).then_some(g.dt[i])
    }
}

#[cfg(test)]
mod cooling_tests;

#[cfg(test)]
mod tests {
    use super::*;
    use crate::Simulation;
    use benzine_mdl::threads::ThreadsMdl;

    /// A lattice of `n^3` gas particles of unit spacing in a periodic box
    /// (gravity off), u = 1.
    fn lattice(n: usize) -> (Params, Particles) {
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
        for u in &mut p.gas.as_mut().unwrap().u {
            *u = 1.0;
        }
        let mut params = Params::default();
        params.gas.enabled = true;
        params.gas.n_smooth = 32;
        params.gravity.enabled = false;
        params.gas.periodic_box = Some([l; 3]);
        params.run.n_steps = 1;
        params.run.dt = 0.01;
        params.run.output =
            std::env::temp_dir().join(format!("benzine-sph-bad-{}", std::process::id()));
        (params, p)
    }

    fn first_error(params: Params, particles: Particles) -> String {
        let mdl = ThreadsMdl::single();
        match Simulation::new(params, particles) {
            Err(e) => e.to_string(),
            Ok(mut sim) => sim
                .start(&mdl)
                .map(|_| String::new())
                .unwrap_or_else(|e| e.to_string()),
        }
    }

    #[test]
    fn zero_internal_energy_is_an_error_naming_the_particle() {
        let (params, mut p) = lattice(6);
        p.gas.as_mut().unwrap().u[17] = 0.0;
        let e = first_error(params, p);
        assert!(
            e.contains("gas particle id 17") && e.contains("internal energy"),
            "{e}"
        );
    }

    #[test]
    fn negative_internal_energy_is_refused_on_input() {
        let (params, mut p) = lattice(6);
        p.gas.as_mut().unwrap().u[5] = -1.0;
        let e = first_error(params, p);
        assert!(e.contains("id 5") && e.contains("internal energy"), "{e}");
    }

    #[test]
    fn more_neighbours_than_gas_is_an_error_naming_n_smooth() {
        let (mut params, p) = lattice(3);
        params.gas.n_smooth = 64;
        let e = first_error(params, p);
        assert!(e.contains("n_smooth") && e.contains("27"), "{e}");
    }

    /// In a periodic box no smoothing sphere may reach half the box: in a
    /// 4^3 lattice only 27 points lie within 2 of each, so 40 neighbours
    /// would reach beyond.
    #[test]
    fn a_smoothing_sphere_beyond_half_the_box_is_an_error() {
        let (mut params, p) = lattice(4);
        params.gas.n_smooth = 40;
        let e = first_error(params, p);
        assert!(e.contains("n_smooth") && e.contains("half"), "{e}");
    }

    #[test]
    fn a_non_cubic_box_with_periodic_gravity_is_a_parameter_error() {
        let (mut params, p) = lattice(4);
        params.gravity.enabled = true;
        let e = first_error(params.clone(), p.clone());
        assert!(e.contains("gas.periodic_box") && e.contains("cubic"), "{e}");
        params.gas.periodic_box = Some([4.0, 4.0, 8.0]);
        let e = first_error(params, p);
        assert!(e.contains("4 x 4 x 8"), "{e}");
    }

    #[test]
    fn a_lattice_at_rest_stays_at_rest() {
        let (params, p) = lattice(6);
        let mdl = ThreadsMdl::single();
        let mut sim = Simulation::new(params, p).unwrap();
        sim.start(&mdl).unwrap();
        let q = sim.particles();
        let g = q.gas.as_ref().unwrap();
        // Every particle sees the same neighbourhood: one density, no
        // force, no heating (to round-off of the symmetric sums).
        for i in 0..q.len() {
            assert!((g.rho[i] - g.rho[0]).abs() < 1e-12 * g.rho[0]);
            for k in 0..3 {
                assert!(q.acc[i][k].abs() < 1e-12, "{:?}", q.acc[i]);
            }
            assert!(g.du_dt[i].abs() < 1e-12);
        }
    }

    #[test]
    fn negative_metallicity_is_an_error_naming_the_particle() {
        let (mut params, mut p) = lattice(6);
        params.gas.metal_diffusion = 0.03;
        p.gas.as_mut().unwrap().metals[11] = -0.1;
        let e = first_error(params, p);
        assert!(e.contains("id 11") && e.contains("metallicity"), "{e}");
    }

    /// A metal step in a sheared 8^3 lattice, every particle on the base
    /// step (so every pair exchanges both ways each step): the metals
    /// diffuse through the kicks and their mass `sum m Z` stays the same
    /// to round-off (1e-12 relative, some 100 ulps of 512 summed terms),
    /// and so does `sum m u` under thermal diffusion with no other work
    /// (a lattice at rest but for the velocities, which do no `P dV` work
    /// to first order, so `u` is judged only as far as diffusion moves it).
    #[test]
    fn metal_diffusion_through_the_driver_conserves_metal_mass() {
        let (mut params, mut p) = lattice(8);
        params.gas.metal_diffusion = 0.1;
        params.run.dt = 0.05;
        let k = 2.0 * std::f64::consts::PI / 8.0;
        for i in 0..p.len() {
            let z = p.pos[i][2];
            p.vel[i] = [(k * z).sin(), (k * z).cos(), 0.0];
            p.gas.as_mut().unwrap().metals[i] = if z < 0.0 { 0.02 } else { 0.0 };
        }
        let total = |q: &Particles| {
            let g = q.gas.as_ref().unwrap();
            (0..q.len()).map(|i| q.mass[i] * g.metals[i]).sum::<f64>()
        };
        let before = total(&p);
        let z0 = p.gas.as_ref().unwrap().metals.clone();
        let mdl = ThreadsMdl::single();
        let mut sim = Simulation::new(params, p).unwrap();
        sim.start(&mdl).unwrap();
        for _ in 0..4 {
            sim.step(&mdl).unwrap();
        }
        let q = sim.particles();
        let after = total(q);
        assert!(
            ((after - before) / before).abs() < 1e-12,
            "{before} {after}"
        );
        let g = q.gas.as_ref().unwrap();
        let moved = (0..q.len())
            .map(|i| {
                let j = q.id[i] as usize;
                (g.metals[i] - z0[j]).abs()
            })
            .fold(0.0, f64::max);
        assert!(moved > 1e-4, "the metals did not diffuse: {moved}");
        assert!(g.metals.iter().all(|&z| (0.0..=0.02).contains(&z)));
    }
}
