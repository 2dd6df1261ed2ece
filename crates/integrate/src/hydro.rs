//! The interface through which the step driver calls SPH (the SPH issue
//! implements it in `benzine-sph`; [`NoHydro`] is the gravity-only run).
//!
//! The driver calls the hooks where GASOLINE's master loop calls its SPH
//! services (Wadsley, Stadel & Quinn 2004, sec. 2.4):
//!
//! - [`Hydro::drift`] after every drift of the positions, for all
//!   particles: the predicted velocities and internal energies of inactive
//!   gas (`vel_pred`, `u_pred`) are advanced here, so that active
//!   neighbours see them at the current time;
//! - [`Hydro::forces`] after gravity, for the active particles, on the
//!   force calculation's tree (the one gravity walked): density,
//!   pressure, the hydrodynamic acceleration (added to `acc`) and `du/dt`;
//! - [`Hydro::kick`] with every kick of the momenta, for the kicked
//!   particles: the internal energy is advanced with `du/dt`; after a
//!   closing kick ([`HydroContext::closing`]) the particles are
//!   synchronised and their predicted values become the kicked ones;
//! - [`Hydro::courant_dt`] where time steps are chosen: the Courant step
//!   `eta_C h / (c + 1.2 (alpha c + beta mu_max))` of a gas particle.
//!
//! Units: times are code time; `a` the expansion factor (1 in physical
//! runs); drift and kick factors as in [`crate::cosmology::Frame`].

use benzine_mdl::Mdl;
use benzine_particles::Particles;
use benzine_tree::global::GlobalTree;

use crate::cosmology::Frame;
use crate::error::IntegrateError;
use crate::params::Params;

/// Where in the run a hook is called.
#[derive(Clone, Copy, Debug)]
pub struct HydroContext<'a> {
    /// The run's parameters.
    pub params: &'a Params,
    /// The frame (physical or comoving).
    pub frame: &'a Frame,
    /// Time, code units (end of the interval for kicks and drifts).
    pub time: f64,
    /// Expansion factor at `time`.
    pub a: f64,
    /// The base (largest) step of the run, code time: a particle on rung
    /// `r` steps with `base_step / 2^r`.
    pub base_step: f64,
    /// For [`Hydro::kick`]: whether the kick closes the particles' steps
    /// (their positions are at the end of the kick, so they are
    /// synchronised); false for an opening kick and for the other hooks.
    pub closing: bool,
}

/// SPH hooks of the step driver. Every method has a do-nothing default.
pub trait Hydro {
    /// Whether this implementation evolves gas (a run with `gas.enabled`
    /// refuses an implementation that does not).
    fn evolves_gas(&self) -> bool {
        false
    }

    /// Density and hydrodynamic forces for the particles in `active`,
    /// after gravity has set their `acc`, on `tree` (built from the
    /// particles' current positions, masses and softenings, in their
    /// order). Collective over `mdl`.
    fn forces<M: Mdl>(
        &mut self,
        mdl: &M,
        particles: &mut Particles,
        active: &[bool],
        tree: &GlobalTree,
        ctx: &HydroContext<'_>,
    ) -> Result<(), IntegrateError> {
        let _ = (mdl, particles, active, tree, ctx);
        Ok(())
    }

    /// Advance the particles in `mask` over `[t1, t2]` (kick factor
    /// `kick_factor`) with their `du/dt`. Not collective.
    fn kick(
        &mut self,
        particles: &mut Particles,
        mask: &[bool],
        t1: f64,
        t2: f64,
        kick_factor: f64,
        ctx: &HydroContext<'_>,
    ) -> Result<(), IntegrateError> {
        let _ = (particles, mask, t1, t2, kick_factor, ctx);
        Ok(())
    }

    /// Advance the predicted quantities of every particle over `[t1, t2]`
    /// (drift factor `drift_factor`). Not collective.
    fn drift(
        &mut self,
        particles: &mut Particles,
        t1: f64,
        t2: f64,
        drift_factor: f64,
        ctx: &HydroContext<'_>,
    ) -> Result<(), IntegrateError> {
        let _ = (particles, t1, t2, drift_factor, ctx);
        Ok(())
    }

    /// The work the pressure and viscous forces did through the peculiar
    /// velocities in this rank's kicks since the last call (code energy;
    /// `a^2` times the physical energy in comoving runs, as the log's
    /// thermal energy), which the energy check counts as heat taken from
    /// the kinetic energy ([`crate::logger`]); the count restarts at zero.
    /// Not collective.
    fn take_work(&mut self) -> f64 {
        0.0
    }

    /// The Courant step of particle `i` (code time), `None` for no limit.
    fn courant_dt(&self, particles: &Particles, i: usize, ctx: &HydroContext<'_>) -> Option<f64> {
        let _ = (particles, i, ctx);
        None
    }
}

/// Gravity only: no hydrodynamics.
#[derive(Clone, Copy, Debug, Default)]
pub struct NoHydro;

impl Hydro for NoHydro {}
