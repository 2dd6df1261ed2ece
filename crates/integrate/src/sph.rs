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
//! # Internal energy
//!
//! `u` is kicked like the momenta, with the `du/dt` of the particle's last
//! force calculation over the kick's interval of time (physical `u`, code
//! time). A kick that would leave `u <= 0` is an error naming the
//! particle: its step was too long for its cooling, which only a smaller
//! `gas.eta_courant` cures (the error never passes silently).

use benzine_mdl::{Mdl, MdlExt};
use benzine_particles::{GasFields, Kind, Particles};
use benzine_sph::{Expansion, GasInput, SphOptions, sph_forces};
use benzine_tree::global::GlobalTree;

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
        alpha: g.alpha,
        beta: g.beta,
        balsara: g.viscosity_limiter,
        eta_courant: g.eta_courant,
        h_min_over_soft: g.h_min_over_soft,
        step_limiter: (g.step_limiter > 0.0).then_some(g.step_limiter),
    }
}

/// GASOLINE's SPH as the driver's [`Hydro`]: with it a run evolves gas
/// (`gas.enabled`); without gas particles it does nothing.
#[derive(Clone, Copy, Debug, Default)]
pub struct SphHydro;

impl SphHydro {
    /// The SPH hooks.
    pub fn new() -> SphHydro {
        SphHydro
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
            g.h[i] = r.h[i];
            g.rho[i] = r.rho[i];
            g.pressure[i] = r.pressure[i];
            g.sound_speed[i] = r.sound_speed[i];
            if active[i] {
                for k in 0..3 {
                    p.acc[i][k] += r.acc[i][k];
                }
                g.du_dt[i] = r.du_dt[i];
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
        let Some(g) = particles.gas.as_mut() else {
            return Ok(());
        };
        let evolves = ctx.params.gas.model.evolves_u();
        for i in 0..particles.kind.len() {
            if !mask[i] || particles.kind[i] != Kind::Gas {
                continue;
            }
            if evolves {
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
        Ok(())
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
        for i in 0..particles.kind.len() {
            if particles.kind[i] != Kind::Gas {
                continue;
            }
            for d in 0..3 {
                g.vel_pred[i][d] += particles.acc[i][d] * k;
            }
            if evolves {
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
