//! benzine's smoothed particle hydrodynamics: GASOLINE's SPH (Wadsley,
//! Stadel & Quinn 2004) on the tree and the MDL.
//!
//! A physics library beside `benzine-tree`: kernels ([`kernel`]), the
//! equation of state ([`eos`]), the symmetric density and velocity
//! gradients ([`density`]), the momentum and energy equations with
//! Monaghan's artificial viscosity ([`forces`]), the Balsara switch
//! ([`balsara`]), the Courant step ([`courant`]) and the turbulent
//! diffusion of heat and metals ([`diffusion`], off by default). It knows nothing of
//! the step driver: [`sph_forces`] takes one force calculation's
//! [`GlobalTree`] (the one gravity walked), the gas state and the active
//! particles, and returns densities, accelerations, `du/dt` and time
//! steps; `benzine-integrate` maps its `[gas]` parameters onto
//! [`SphOptions`].
//!
//! # One force calculation
//!
//! 1. `h`: half the distance to the `n_smooth`-th nearest gas particle,
//!    the particle itself counted (GASOLINE's `nSmooth`), floored at
//!    `h_min_over_soft` times the softening ([`benzine_tree::neighbours`]).
//! 2. Density by GASOLINE's symmetric rule, every gas particle:
//!    `rho_i = sum_j m_j (W(r_ij, h_i) + W(r_ij, h_j)) / 2` over the pairs
//!    with `r_ij < 2 max(h_i, h_j)` ([`benzine_tree::gather`]), or by
//!    ChaNGa's gather rule ([`DensityForm::Gather`]), and the velocity
//!    divergence and curl for the Balsara switch.
//! 3. Pressure forces, viscosity and `du/dt` of the active gas particles,
//!    over the same pairs, with the symmetrised kernel gradient
//!    `(grad W(h_i) + grad W(h_j)) / 2`, and their Courant steps.
//! 4. With a diffusion coefficient above 0, the diffusion of heat and
//!    metals over the same pairs ([`diffusion`]), added to `du/dt` (and
//!    giving `dZ/dt`), its step folded into the gas step; with none, this
//!    pass is not run and no result changes.
//!
//! Inactive neighbours enter with their predicted velocity and internal
//! energy (the caller's `vel` and `u` are the predicted ones). Every sum
//! runs over a particle's neighbours in the order of the tree descent, so
//! the results are the same bits for any thread count, and for the threads
//! and MPI backends at the same rank count.
//!
//! # Frames
//!
//! Positions, `h` and `rho` are in the frame of the tree (comoving in
//! cosmological runs); `u`, `c` and the Courant step are physical. With
//! [`Expansion`] (GASOLINE's canonical comoving form) velocities are the
//! stored ones (`p = a^2 dx/dt` in comoving runs) and the pair velocity is
//! `v_fac (v_i - v_j) + H (x_i - x_j)`; the pressure acceleration is
//! returned in the driver's comoving units (multiplied by `a`, as
//! GASOLINE's `aFac`), `du/dt` physical per unit code time.
//!
//! ```
//! use benzine_sph::{SphOptions, sph_density};
//! // A 6^3 lattice of unit spacing in a periodic box: every density is
//! // the mean density 1 to within the kernel's discretisation error.
//! let pos: Vec<[f64; 3]> = (0..216)
//!     .map(|i| [(i % 6) as f64 + 0.5, ((i / 6) % 6) as f64 + 0.5, (i / 36) as f64 + 0.5])
//!     .collect();
//! let opts = SphOptions { n_smooth: 33, ..SphOptions::default() };
//! let (rho, h) = sph_density(&pos, &vec![1.0; 216], Some([6.0; 3]), &opts).unwrap();
//! assert!(rho.iter().all(|r| (r - 1.0).abs() < 0.05));
//! assert!(h.iter().all(|&x| x == h[0]));
//! ```

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod balsara;
pub mod cooling;
pub mod courant;
pub mod density;
pub mod diffusion;
pub mod eos;
pub mod forces;
pub mod kernel;

use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{CacheStats, Mdl, MdlExt};
use benzine_tree::TreeError;
use benzine_tree::global::{FrameOrigin, GlobalTree, TreeOptions};
use benzine_tree::pairs::{PairLists, PairOptions, PairStats};

pub use diffusion::DiffusionForm;
pub use eos::GasModel;
pub use kernel::Kernel;

/// GASOLINE's default `nSmooth`.
pub const DEFAULT_N_SMOOTH: usize = 64;

/// The pressure terms of the momentum and energy equations.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum ForceForm {
    /// GASOLINE's (Wadsley, Stadel & Quinn 2004): `P_i / rho_i^2 + P_j /
    /// rho_j^2` and `P_i / rho_i^2`.
    #[default]
    Classic,
    /// Gasoline2's geometric-density form (Wadsley, Keller & Quinn 2017):
    /// `(P_i + P_j) / (rho_i rho_j)` and `P_i / (rho_i rho_j)`.
    Geometric,
    /// ChaNGa's `RTFORCE` build (a default of its `configure`): the
    /// geometric terms, with each particle's half of the kernel gradient
    /// scaled by its `fDivv_Corrector`, `(sum_j m_j r^2 g_i / rho_i) /
    /// (sum_j m_j r^2 g_i / rho_j)` over its neighbours (`g_i = (1/r)
    /// dW/dr(h_i)`; [`forces`]).
    RtForce,
}

impl ForceForm {
    /// The form named `name` (`classic`, `geometric`).
    #[must_use]
    pub fn from_name(name: &str) -> Option<ForceForm> {
        match name {
            "classic" => Some(ForceForm::Classic),
            "geometric" => Some(ForceForm::Geometric),
            "rtforce" => Some(ForceForm::RtForce),
            _ => None,
        }
    }

    /// The form's name as the parameter file writes it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            ForceForm::Classic => "classic",
            ForceForm::Geometric => "geometric",
            ForceForm::RtForce => "rtforce",
        }
    }
}

/// How the SPH density of a particle is summed.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum DensityForm {
    /// GASOLINE's symmetric rule: `rho_i = 1/2 sum_j m_j (W(r_ij, h_i) +
    /// W(r_ij, h_j))` over the pairs within `2 max(h_i, h_j)`.
    #[default]
    Symmetric,
    /// ChaNGa's gather density (its `DenDvDxSmoothParams`): `rho_i = sum_j
    /// m_j W(r_ij, h_i)` over `i`'s own smoothing sphere, the self term
    /// lowered by Dehnen & Aly's (2012) correction for the Wendland
    /// kernels ([`Kernel::self_correction`]). The density of the Flatiron
    /// workshop's Evrard reference (docs/sph.md, "The Evrard profile").
    Gather,
}

impl DensityForm {
    /// The form named `name` (`symmetric`, `gather`).
    #[must_use]
    pub fn from_name(name: &str) -> Option<DensityForm> {
        match name {
            "symmetric" => Some(DensityForm::Symmetric),
            "gather" => Some(DensityForm::Gather),
            _ => None,
        }
    }

    /// The form's name as the parameter file writes it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            DensityForm::Symmetric => "symmetric",
            DensityForm::Gather => "gather",
        }
    }
}

/// The artificial viscosity of approaching pairs.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Viscosity {
    /// Monaghan's (Monaghan & Gingold 1983; GASOLINE 2004): `mu = a h_ij (w
    /// . dx) / (r^2 + 0.01 h_ij^2)`, `Pi = (alpha c_ij mu + beta mu^2) /
    /// rho_ij` with means over the pair.
    #[default]
    Monaghan,
    /// The signal-velocity form (Monaghan 1997; GASOLINE's `VSIGVISC`
    /// build): `mu = a (w . dx) / r`, `Pi = (alpha (c_i + c_j) + 1.5 beta
    /// |mu|) |mu| / (rho_i + rho_j)`.
    SignalVelocity,
}

impl Viscosity {
    /// The form named `name` (`monaghan`, `signal_velocity`).
    #[must_use]
    pub fn from_name(name: &str) -> Option<Viscosity> {
        match name {
            "monaghan" => Some(Viscosity::Monaghan),
            "signal_velocity" => Some(Viscosity::SignalVelocity),
            _ => None,
        }
    }

    /// The form's name as the parameter file writes it.
    #[must_use]
    pub fn name(self) -> &'static str {
        match self {
            Viscosity::Monaghan => "monaghan",
            Viscosity::SignalVelocity => "signal_velocity",
        }
    }
}

/// Options of the SPH calculation (GASOLINE's names in brackets).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct SphOptions {
    /// The smoothing kernel (default the M4 cubic spline).
    pub kernel: Kernel,
    /// Neighbours per smoothing sphere, the particle itself included
    /// (`nSmooth`, default 64).
    pub n_smooth: usize,
    /// Adiabatic index (`dConstGamma`, default 5/3); above 1.
    pub gamma: f64,
    /// Adiabatic or isothermal (`iGasModel`).
    pub gas_model: GasModel,
    /// The density sum (GASOLINE's symmetric rule, or ChaNGa's gather).
    pub density_form: DensityForm,
    /// The pressure terms (classic GASOLINE, or Gasoline2's geometric).
    pub force_form: ForceForm,
    /// The artificial viscosity's form.
    pub viscosity: Viscosity,
    /// Viscosity alpha (`dConstAlpha`, default 1).
    pub alpha: f64,
    /// Viscosity beta (`dConstBeta`, default 2).
    pub beta: f64,
    /// Scale the viscosity by the Balsara switch (`bViscosityLimiter`,
    /// default on).
    pub balsara: bool,
    /// Courant factor (`dEtaCourant`, default 0.4).
    pub eta_courant: f64,
    /// Floor on `h` in units of the particle's softening (`dhMinOverSoft`,
    /// default 0: none).
    pub h_min_over_soft: f64,
    /// No particle's step longer than this factor times its neighbours'
    /// shortest current step (Saitoh & Makino 2009); `None`: no limiter.
    /// Default 4.
    pub step_limiter: Option<f64>,
    /// GASOLINE's fast gas (`bFastGas`, `dFracFastGas`): when fewer than
    /// this fraction of the gas particles are active, `h` and the density
    /// are recomputed only for the active ones and their neighbours (the
    /// others keep theirs from their last force calculation); otherwise,
    /// and with 0, for every gas particle. Default 0.1.
    pub fast_gas: f64,
    /// Comoving runs: the Hubble flow's share of `du/dt` from its exact
    /// divergence, `-3 H P_i / rho_i`, in place of GASOLINE's kernel sum
    /// `P_i / rho_i^2 sum_j m_j H r_ij^2 gbar_ij` ([`forces`]). The sum is
    /// the SPH estimate of `div (H x) = 3 H`, off by its discretisation
    /// error on a glass (1.6 percent with 32 neighbours), which the
    /// adiabatic cooling of uniform gas then makes 20 percent in `u` from
    /// a = 0.01 to 1. Default off (GASOLINE's form); no effect in physical
    /// runs.
    pub analytic_hubble_cooling: bool,
    /// Comoving runs: the Hubble flow's share of `du/dt`, `-3 H P_i /
    /// rho_i`, left out of `du/dt` (neither the kernel sum nor the exact
    /// divergence), because the caller integrates it exactly over its step
    /// (the driver's cooling kick does, as `u a^{3 (gamma - 1)}` constant).
    /// Default off; no effect in physical runs.
    pub hubble_cooling_in_kick: bool,
    /// Thermal diffusion coefficient `C` (`dThermalDiffusionCoeff`,
    /// dimensionless, default 0: none; GASOLINE's runs use 0.03).
    pub thermal_diffusion: f64,
    /// The form of thermal diffusion: Shen, Wadsley & Stinson's shear form
    /// (default) or Wadsley, Veeravalli & Couchman's velocity difference.
    pub thermal_diffusion_form: DiffusionForm,
    /// Metal diffusion coefficient `C` of the shear form
    /// (`dMetalDiffusionCoeff`, dimensionless, default 0: none).
    pub metal_diffusion: f64,
    /// Diffusion step factor: a particle's step is at most `eta_D h^2 /
    /// max_j (K_ij rho_i)` (`dEtaDiffusion`, default 0.1).
    pub eta_diffusion: f64,
}

impl Default for SphOptions {
    fn default() -> Self {
        SphOptions {
            kernel: Kernel::CubicSpline,
            n_smooth: DEFAULT_N_SMOOTH,
            gamma: 5.0 / 3.0,
            gas_model: GasModel::Adiabatic,
            density_form: DensityForm::Symmetric,
            force_form: ForceForm::Classic,
            viscosity: Viscosity::Monaghan,
            alpha: 1.0,
            beta: 2.0,
            balsara: true,
            eta_courant: 0.4,
            h_min_over_soft: 0.0,
            step_limiter: Some(4.0),
            fast_gas: 0.1,
            analytic_hubble_cooling: false,
            hubble_cooling_in_kick: false,
            thermal_diffusion: 0.0,
            thermal_diffusion_form: DiffusionForm::Shear,
            metal_diffusion: 0.0,
            eta_diffusion: 0.1,
        }
    }
}

impl SphOptions {
    /// Check every option's range.
    pub fn validate(&self) -> Result<(), SphError> {
        let bad = |name: &'static str, value: f64, reason: &'static str| {
            Err(SphError::BadOption {
                name,
                value: value.to_string(),
                reason,
            })
        };
        if self.n_smooth < 2 {
            return bad(
                "n_smooth",
                self.n_smooth as f64,
                "at least 2: the particle and one neighbour",
            );
        }
        if !(self.gamma.is_finite() && self.gamma > 1.0) {
            return bad(
                "gamma",
                self.gamma,
                "the adiabatic index must be finite and > 1",
            );
        }
        if !(self.alpha.is_finite() && self.alpha >= 0.0) {
            return bad("alpha", self.alpha, "must be finite and >= 0");
        }
        if !(self.beta.is_finite() && self.beta >= 0.0) {
            return bad("beta", self.beta, "must be finite and >= 0");
        }
        if !(self.eta_courant.is_finite() && self.eta_courant > 0.0) {
            return bad("eta_courant", self.eta_courant, "must be finite and > 0");
        }
        if !(self.h_min_over_soft.is_finite() && self.h_min_over_soft >= 0.0) {
            return bad(
                "h_min_over_soft",
                self.h_min_over_soft,
                "must be finite and >= 0",
            );
        }
        if !(self.thermal_diffusion.is_finite() && self.thermal_diffusion >= 0.0) {
            return bad(
                "thermal_diffusion",
                self.thermal_diffusion,
                "the diffusion coefficient must be finite and >= 0",
            );
        }
        if !(self.metal_diffusion.is_finite() && self.metal_diffusion >= 0.0) {
            return bad(
                "metal_diffusion",
                self.metal_diffusion,
                "the diffusion coefficient must be finite and >= 0",
            );
        }
        if !(self.eta_diffusion.is_finite() && self.eta_diffusion > 0.0) {
            return bad(
                "eta_diffusion",
                self.eta_diffusion,
                "must be finite and > 0",
            );
        }
        if let Some(f) = self.step_limiter
            && !(f.is_finite() && f >= 1.0)
        {
            return bad(
                "step_limiter",
                f,
                "the limiter factor must be finite and >= 1",
            );
        }
        Ok(())
    }

    /// Whether any diffusion is on (a coefficient above 0).
    #[must_use]
    pub fn diffuses(&self) -> bool {
        self.thermal_diffusion > 0.0 || self.metal_diffusion > 0.0
    }
}

/// The expansion of a comoving frame at the time of a force calculation
/// (GASOLINE's canonical form); [`Expansion::PHYSICAL`] otherwise.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Expansion {
    /// Expansion factor a.
    pub a: f64,
    /// Hubble rate H(a), per code time.
    pub hubble: f64,
    /// Factor from the stored velocity to the comoving coordinate velocity
    /// `dx/dt` (`1 / a^2` for the canonical momentum, 1 for `dx/dt`).
    pub v_fac: f64,
}

impl Expansion {
    /// No expansion: physical coordinates and velocities.
    pub const PHYSICAL: Expansion = Expansion {
        a: 1.0,
        hubble: 0.0,
        v_fac: 1.0,
    };
}

/// The gas state of one rank for a force calculation: every particle of
/// the rank (all kinds, the tree's input order), with the gas marked.
#[derive(Clone, Copy, Debug)]
pub struct GasInput<'a> {
    /// Positions the tree was built from (code length, its frame).
    pub pos: &'a [[f64; 3]],
    /// Masses (code mass).
    pub mass: &'a [f64],
    /// Gravitational softening (code length; for the `h` floor).
    pub eps: &'a [f64],
    /// Which particles are gas.
    pub is_gas: &'a [bool],
    /// Predicted velocities (stored form, see [`Expansion::v_fac`]).
    pub vel: &'a [[f64; 3]],
    /// Predicted specific internal energy (physical, code velocity^2).
    pub u: &'a [f64],
    /// Each particle's current time step (code time), for the step
    /// limiter; `None`: no limiter.
    pub dt: Option<&'a [f64]>,
    /// Each particle's `h` from the last force calculation (0 where none):
    /// the guess that makes the neighbour search fast, and the `h` of
    /// particles that are not recomputed. `None`: no guesses.
    pub h_old: Option<&'a [f64]>,
    /// Each particle's density from the last force calculation (0 where
    /// none): with [`ForceForm::RtForce`], the density of the neighbours'
    /// neighbours that fast gas does not recompute. `None`: such
    /// neighbours are left out of the corrector's sums.
    pub rho_old: Option<&'a [f64]>,
    /// Metal mass fractions (dimensionless, >= 0), for metal diffusion;
    /// `None`: no metals (metal diffusion does nothing).
    pub metals: Option<&'a [f64]>,
}

/// What one force calculation gives, in the caller's order (zero for
/// particles that are not gas, and for the per-step quantities of
/// inactive gas).
#[derive(Clone, Debug, Default, PartialEq)]
pub struct SphResult {
    /// The gas particles whose `h`, density, pressure, sound speed,
    /// divergence and Balsara factor were computed (every gas particle,
    /// or with fast gas the active ones and their neighbours); the
    /// others' entries are zero and their old values stand.
    pub updated: Vec<bool>,
    /// Smoothing length `h` (kernel support `2h`; the tree's frame).
    pub h: Vec<f64>,
    /// SPH density (the tree's frame; [`SphOptions::density_form`]).
    pub rho: Vec<f64>,
    /// Pressure `(gamma - 1) rho u` (the frame of `rho`).
    pub pressure: Vec<f64>,
    /// Sound speed (physical).
    pub sound_speed: Vec<f64>,
    /// Velocity divergence (physical, per code time).
    pub div_v: Vec<f64>,
    /// Balsara switch factor (1 without the switch).
    pub balsara: Vec<f64>,
    /// Hydrodynamic acceleration of active gas (the driver's units: times
    /// `a` in comoving runs).
    pub acc: Vec<[f64; 3]>,
    /// `du/dt` of active gas (physical u per code time), thermal
    /// diffusion included.
    pub du_dt: Vec<f64>,
    /// The part of `du_dt` that is the work of the pressure and viscous
    /// pair forces through the peculiar pair velocities, `sum_j m_j (P_i /
    /// rho_i^2 + Pi_ij / 2) v_fac (v_i - v_j) . dx gbar_ij` (classic form),
    /// of active gas. Summed with the masses it is exactly the rate at
    /// which these forces take kinetic energy (`a^2` times it in comoving
    /// runs), so energy checks can count the thermal energy the forces
    /// put in apart from the Hubble flow's share of the heating, thermal
    /// diffusion and cooling. Equal to `du_dt` in physical runs without
    /// diffusion.
    pub du_dt_work: Vec<f64>,
    /// `dZ/dt` of active gas from metal diffusion (metal mass fraction per
    /// code time; zero without it).
    pub dmetals_dt: Vec<f64>,
    /// `|S|`, the norm of the trace-free symmetric velocity gradient, of
    /// the updated gas (physical, per code time;
    /// [`diffusion::shear_norm`]).
    pub shear: Vec<f64>,
    /// Largest viscous `|mu_ij|` of each active gas particle's pairs.
    pub mu_max: Vec<f64>,
    /// Gas time step of active gas: Courant and diffusion, then the
    /// neighbour limiter
    /// (code time; infinite where nothing limits it).
    pub dt: Vec<f64>,
    /// Pairs each gas particle summed (density pass, plus force pass if
    /// active): the work of the calculation.
    pub pairs: Vec<u32>,
    /// Read-cache traffic of this rank over the three passes.
    pub cache: CacheStats,
    /// Wall-clock seconds of the three passes on this rank.
    pub timings: SphTimings,
    /// Counts of the neighbour search on this rank.
    pub neighbour_stats: PairStats,
}

/// Where a force calculation's time went (wall-clock seconds, this rank).
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct SphTimings {
    /// The `n_smooth`-nearest search for `h`.
    pub neighbours: f64,
    /// The density pass (density, velocity gradients).
    pub density: f64,
    /// The force pass (pressure, viscosity, `du/dt`, time steps).
    pub forces: f64,
}

/// Errors of the SPH calculation. Every variant names the particle (its
/// index in the caller's input) or the option.
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum SphError {
    /// An option is out of its range.
    #[error("SPH option {name} = {value} is out of range: {reason}")]
    BadOption {
        /// The option.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
    /// A gas particle's field is invalid (zero or negative internal
    /// energy, a non-finite velocity).
    #[error("gas particle {index}: {field} = {value}: {reason}")]
    BadParticle {
        /// The particle's index in the caller's input.
        index: usize,
        /// The field.
        field: &'static str,
        /// Its value.
        value: f64,
        /// What is wrong.
        reason: &'static str,
    },
    /// An input array has the wrong length.
    #[error("SPH input {field} has {found} entries, expected {expected}")]
    LengthMismatch {
        /// The array.
        field: &'static str,
        /// The number of particles.
        expected: usize,
        /// Its length.
        found: usize,
    },
    /// The neighbour search or the tree refused its input.
    #[error("SPH neighbours: {0}")]
    Tree(#[from] TreeError),
    /// Another rank found bad input (its own error is reported there).
    #[error("another rank rejected its SPH input; see that rank's error")]
    OtherRank,
    /// Radiative cooling refused its input or did not converge.
    #[error(transparent)]
    Cooling(#[from] cooling::CoolingError),
}

fn check_input(gas: &GasInput<'_>, n: usize, active: &[bool]) -> Result<(), SphError> {
    for (field, len) in [
        ("pos", gas.pos.len()),
        ("mass", gas.mass.len()),
        ("eps", gas.eps.len()),
        ("is_gas", gas.is_gas.len()),
        ("vel", gas.vel.len()),
        ("u", gas.u.len()),
        ("active", active.len()),
        ("dt", gas.dt.map_or(n, <[f64]>::len)),
        ("metals", gas.metals.map_or(n, <[f64]>::len)),
    ] {
        if len != n {
            return Err(SphError::LengthMismatch {
                field,
                expected: n,
                found: len,
            });
        }
    }
    for i in (0..n).filter(|&i| gas.is_gas[i]) {
        let u = gas.u[i];
        if !(u.is_finite() && u > 0.0) {
            return Err(SphError::BadParticle {
                index: i,
                field: "internal energy",
                value: u,
                reason: "must be positive and finite",
            });
        }
        if let Some(z) = gas.metals
            && !(z[i].is_finite() && z[i] >= 0.0)
        {
            return Err(SphError::BadParticle {
                index: i,
                field: "metallicity",
                value: z[i],
                reason: "must be finite and >= 0",
            });
        }
        if let Some(&v) = gas.vel[i].iter().find(|v| !v.is_finite()) {
            return Err(SphError::BadParticle {
                index: i,
                field: "predicted velocity",
                value: v,
                reason: "must be finite",
            });
        }
    }
    Ok(())
}

/// The smoothing lengths and symmetric pair lists of the gas particles
/// marked `targets` among all gas (`h` floored at `h_min_over_soft *
/// eps`). Collective.
#[allow(clippy::too_many_arguments)]
fn pair_lists<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    mass: &[f64],
    eps: &[f64],
    is_gas: &[bool],
    targets: &[bool],
    h_old: Option<&[f64]>,
    opts: &SphOptions,
) -> Result<PairLists, SphError> {
    let n = tree.len();
    let zeros;
    let h_old = match h_old {
        Some(h) => h,
        None => {
            zeros = vec![0.0; n];
            &zeros
        }
    };
    let h_min: Vec<f64> = eps.iter().map(|&e| opts.h_min_over_soft * e).collect();
    let popts = PairOptions {
        n_smooth: opts.n_smooth,
        ..PairOptions::default()
    };
    Ok(PairLists::build(
        mdl, tree, mass, is_gas, targets, h_old, &h_min, &popts,
    )?)
}

/// Densities, forces, `du/dt` and time steps of one force calculation on
/// `tree` (built from `gas.pos`, `gas.mass`, `gas.eps`; this rank's
/// particles in its input order), for the gas particles marked `active`.
/// Collective over `mdl`; bad input on any rank makes every rank return an
/// error (the rank that found it returns the precise one).
pub fn sph_forces<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    gas: &GasInput<'_>,
    active: &[bool],
    opts: &SphOptions,
    expansion: &Expansion,
) -> Result<SphResult, SphError> {
    let n = tree.len();
    let check = opts.validate().and_then(|_| check_input(gas, n, active));
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(SphError::OtherRank);
    }
    let t0 = std::time::Instant::now();
    let targets: Vec<bool> = (0..n).map(|i| active[i] && gas.is_gas[i]).collect();
    let n_gas = mdl.sum_u64(gas.is_gas.iter().filter(|&&g| g).count() as u64);
    let n_active = mdl.sum_u64(targets.iter().filter(|&&a| a).count() as u64);
    let fast = gas.h_old.is_some() && (n_active as f64) < opts.fast_gas * n_gas as f64;
    let mut cache = CacheStats::default();
    // Fast gas: the active particles' neighbours, then h and the density
    // of both; otherwise of every gas particle.
    let dense: Vec<bool> = if fast {
        let first = pair_lists(
            mdl, tree, gas.mass, gas.eps, gas.is_gas, &targets, gas.h_old, opts,
        )?;
        cache.merge(&first.cache);
        let marks = first.neighbour_marks(mdl, tree);
        (0..n)
            .map(|i| targets[i] || (marks[i] && gas.is_gas[i]))
            .collect()
    } else {
        gas.is_gas.to_vec()
    };
    let pairs = pair_lists(
        mdl, tree, gas.mass, gas.eps, gas.is_gas, &dense, gas.h_old, opts,
    )?;
    cache.merge(&pairs.cache);
    let t1 = std::time::Instant::now();
    let mut den = density::density_pass(mdl, tree, &pairs, gas, &dense, opts, expansion)?;
    cache.merge(&den.cache);
    if opts.force_form == ForceForm::RtForce {
        let rho: Vec<f64> = (0..n)
            .map(|i| match (dense[i], gas.rho_old) {
                (true, _) => den.rho[i],
                (false, Some(old)) => old[i],
                (false, None) => 0.0,
            })
            .collect();
        let (corr, c) = density::rt_corrector(mdl, tree, &pairs, gas.mass, &rho, opts.kernel)?;
        cache.merge(&c);
        den.corrector = corr;
    }
    let t2 = std::time::Instant::now();
    let mut f = forces::force_pass(mdl, tree, &pairs, gas, &den, &targets, opts, expansion)?;
    cache.merge(&f.cache);
    let mut dmetals_dt = vec![0.0; n];
    if opts.diffuses() {
        // Only when on, so that results without diffusion keep their bits.
        let d = diffusion::diffusion_pass(
            mdl, tree, &pairs, gas, &den.rho, &den.shear, &targets, opts, expansion,
        )?;
        cache.merge(&d.cache);
        for i in (0..n).filter(|&i| targets[i]) {
            if opts.thermal_diffusion > 0.0 {
                f.du_dt[i] += d.du_dt[i];
            }
            f.dt[i] = f.dt[i].min(d.dt[i]);
        }
        dmetals_dt = d.dmetals_dt;
    }
    if let (Some(factor), Some(dt_now)) = (opts.step_limiter, gas.dt) {
        let c = limit_steps(mdl, tree, &pairs, &targets, dt_now, factor, &mut f.dt)?;
        cache.merge(&c);
    }
    let timings = SphTimings {
        neighbours: (t1 - t0).as_secs_f64(),
        density: (t2 - t1).as_secs_f64(),
        forces: t2.elapsed().as_secs_f64(),
    };
    let mut work = den.pairs;
    for (p, q) in work.iter_mut().zip(&f.pairs) {
        *p += q;
    }
    Ok(SphResult {
        updated: dense,
        h: pairs.h,
        rho: den.rho,
        pressure: den.pressure,
        sound_speed: den.sound_speed,
        div_v: den.div_v,
        balsara: den.balsara,
        acc: f.acc,
        du_dt: f.du_dt,
        du_dt_work: f.du_dt_work,
        dmetals_dt,
        shear: den.shear,
        mu_max: f.mu_max,
        dt: f.dt,
        pairs: work,
        cache,
        timings,
        neighbour_stats: pairs.stats,
    })
}

/// The most sweeps of [`limit_steps`]: enough for a factor 4 per shell
/// of neighbours to span 2^32 in step (a hot blast in cold gas).
const MAX_LIMITER_SWEEPS: usize = 16;

/// Saitoh & Makino's (2009) limiter carried through the active set: the
/// force pass bounds each active particle's new step `dt` by `factor`
/// times its neighbours' *current* steps `dt_now`, which for an active
/// neighbour is the step it is leaving, not the one it gets now. So at the
/// start of a run (every step the base step) or wherever the Courant
/// step of a particle drops, its neighbours would keep long steps beside
/// it for a whole step of theirs (a Sedov blast: 30 percent of the energy
/// made in the first base step). Here each active particle's step is
/// bounded by `factor` times its active neighbours' new steps and its
/// inactive neighbours' current ones, repeated until nothing changes
/// (each sweep carries the bound one shell of neighbours further out;
/// at most [`MAX_LIMITER_SWEEPS`]). Collective.
fn limit_steps<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    pairs: &PairLists,
    targets: &[bool],
    dt_now: &[f64],
    factor: f64,
    dt: &mut [f64],
) -> Result<CacheStats, SphError> {
    let n = tree.len();
    let mut cache = CacheStats::default();
    for _ in 0..MAX_LIMITER_SWEEPS {
        let current: Vec<f64> = (0..n)
            .map(|i| if targets[i] { dt[i] } else { dt_now[i] })
            .collect();
        let (shortest, c) = pairs.for_each(mdl, tree, &current, Some(targets), |_, _, nb| {
            nb.iter().fold(f64::INFINITY, |m, (_, &d)| m.min(d))
        })?;
        cache.merge(&c);
        let mut changed = 0u64;
        for i in (0..n).filter(|&i| targets[i]) {
            let bound = factor * shortest[i];
            if bound < dt[i] {
                dt[i] = bound;
                changed += 1;
            }
        }
        if mdl.sum_u64(changed) == 0 {
            break;
        }
    }
    Ok(cache)
}

/// The SPH density (GASOLINE's symmetric rule by default; ChaNGa's gather
/// with [`DensityForm::Gather`]) and smoothing length of particles `pos`
/// (code length) with masses `mass` on one rank (rayon threads inside),
/// every particle gas, in the input order; `periodic` the sides of a
/// periodic box (a cube or a rectangular one). Only `n_smooth`, `kernel`
/// and `density_form` of `opts` are used.
pub fn sph_density(
    pos: &[[f64; 3]],
    mass: &[f64],
    periodic: Option<[f64; 3]>,
    opts: &SphOptions,
) -> Result<(Vec<f64>, Vec<f64>), SphError> {
    let mdl = ThreadsMdl::single();
    let n = pos.len();
    let zeros = vec![0.0; n];
    let tree_opts = TreeOptions {
        n_bucket: 16,
        periodic,
        origin: FrameOrigin::At([0.0; 3]),
        moments: false,
    };
    let tree = GlobalTree::build(&mdl, pos, mass, &zeros, &tree_opts)?;
    let is_gas = vec![true; n];
    let check = opts.validate();
    if !mdl.all_ok(check.is_ok()) {
        check?;
    }
    let pairs = pair_lists(&mdl, &tree, mass, &zeros, &is_gas, &is_gas, None, opts)?;
    let rho = density::density_only(&mdl, &tree, &pairs, mass, opts)?;
    Ok((rho, pairs.h))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A hot particle in a cold 8^3 lattice (unit spacing, periodic, all
    /// active): with the limiter every particle's step is within the
    /// factor of its neighbours', so the cold ones' steps grow by at most
    /// 4 per shell out from the hot one.
    #[test]
    fn the_limiter_spreads_through_the_active_set() {
        let n = 8usize;
        let pos: Vec<[f64; 3]> = (0..n * n * n)
            .map(|i| [(i % n) as f64, ((i / n) % n) as f64, (i / (n * n)) as f64])
            .collect();
        let len = pos.len();
        let mass = vec![1.0; len];
        let zeros = vec![0.0; len];
        let is_gas = vec![true; len];
        let mut u = vec![1e-6; len];
        u[0] = 1e4;
        let vel = vec![[0.0; 3]; len];
        let dt_now = vec![1.0; len];
        let mdl = ThreadsMdl::single();
        let tree_opts = TreeOptions {
            n_bucket: 8,
            periodic: Some([n as f64; 3]),
            origin: FrameOrigin::At([-0.5; 3]),
            moments: false,
        };
        let tree = GlobalTree::build(&mdl, &pos, &mass, &zeros, &tree_opts).unwrap();
        let gas = GasInput {
            pos: &pos,
            mass: &mass,
            eps: &zeros,
            is_gas: &is_gas,
            vel: &vel,
            u: &u,
            dt: Some(&dt_now),
            h_old: None,
            rho_old: None,
            metals: None,
        };
        let opts = SphOptions {
            n_smooth: 32,
            ..SphOptions::default()
        };
        let r = sph_forces(&mdl, &tree, &gas, &is_gas, &opts, &Expansion::PHYSICAL).unwrap();
        let no_limit = SphOptions {
            step_limiter: None,
            ..opts
        };
        let free = sph_forces(&mdl, &tree, &gas, &is_gas, &no_limit, &Expansion::PHYSICAL).unwrap();
        // The hot particle's own (Courant) step is the shortest, limited or
        // not, and far below the cold gas's.
        let hot = r.dt[0];
        assert_eq!(hot, free.dt[0]);
        let cold_free = free
            .dt
            .iter()
            .skip(1)
            .cloned()
            .fold(f64::INFINITY, f64::min);
        assert!(cold_free > 1e3 * hot, "{cold_free} {hot}");
        // Every pair within its smoothing spheres: steps within a factor 4.
        let pairs = pair_lists(&mdl, &tree, &mass, &zeros, &is_gas, &is_gas, None, &opts).unwrap();
        let (shortest, _) = pairs
            .for_each(&mdl, &tree, &r.dt, None, |_, _, nb| {
                nb.iter().fold(f64::INFINITY, |m, (_, &d)| m.min(d))
            })
            .unwrap();
        for i in 0..len {
            assert!(
                r.dt[i] <= 4.0 * shortest[i],
                "{i}: {} {}",
                r.dt[i],
                shortest[i]
            );
        }
        // And the bound reaches the far side of the box: a cold particle
        // that was free (step > 1e3 hot) is now within 4^4 of the hot one.
        let far = (n / 2) * (1 + n + n * n);
        assert!(r.dt[far] <= 256.0 * hot, "{} {hot}", r.dt[far]);
    }

    /// Positions of `n` particles drawn uniformly in the unit cube by a
    /// fixed linear congruential sequence (no dependency, same on every
    /// machine).
    fn scattered(n: usize) -> Vec<[f64; 3]> {
        let mut x: u64 = 12345;
        let mut next = || {
            x = x
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            (x >> 11) as f64 / (1u64 << 53) as f64
        };
        (0..n).map(|_| [next(), next(), next()]).collect()
    }

    /// The gather density is the brute-force sum of each particle's own
    /// kernel over all particles, less Dehnen & Aly's share of its self
    /// term (C4 with 32 neighbours: 0.0811 of it).
    #[test]
    fn gather_density_is_the_brute_force_sum() {
        assert!((Kernel::WendlandC4.self_correction(32) - 0.0811).abs() < 5e-5);
        assert_eq!(Kernel::CubicSpline.self_correction(32), 0.0);
        let pos = scattered(600);
        let mass: Vec<f64> = (0..pos.len()).map(|i| 1.0 + (i % 3) as f64).collect();
        for kernel in [Kernel::WendlandC4, Kernel::CubicSpline] {
            let opts = SphOptions {
                n_smooth: 32,
                kernel,
                density_form: DensityForm::Gather,
                ..SphOptions::default()
            };
            let (rho, h) = sph_density(&pos, &mass, None, &opts).unwrap();
            for i in (0..pos.len()).step_by(7) {
                let mut want = 0.0;
                let mut inside = 0;
                for (j, q) in pos.iter().enumerate() {
                    let r = ((pos[i][0] - q[0]).powi(2)
                        + (pos[i][1] - q[1]).powi(2)
                        + (pos[i][2] - q[2]).powi(2))
                    .sqrt();
                    want += mass[j] * kernel.w(r, h[i]);
                    if r <= 2.0 * h[i] * (1.0 + 1e-12) {
                        inside += 1;
                    }
                }
                // h is half the distance to the 32nd, itself counted.
                assert_eq!(inside, 32, "particle {i}");
                want -= kernel.self_correction(32) * mass[i] * kernel.w(0.0, h[i]);
                assert!((rho[i] / want - 1.0).abs() < 1e-12, "{kernel:?} {i}");
            }
        }
    }

    /// ChaNGa's RT force: the pair terms are still equal and opposite
    /// (momentum conserved to round-off on scattered particles), and on a
    /// periodic lattice, where every density is the same, the corrector is
    /// 1 and the accelerations are the geometric form's.
    #[test]
    fn rt_force_conserves_momentum_and_is_geometric_on_a_lattice() {
        let mdl = ThreadsMdl::single();
        let run = |pos: &[[f64; 3]], periodic: Option<[f64; 3]>, form: ForceForm| {
            let n = pos.len();
            let mass = vec![1.0; n];
            let zeros = vec![0.0; n];
            let is_gas = vec![true; n];
            let u: Vec<f64> = (0..n).map(|i| 1.0 + 0.1 * (i % 5) as f64).collect();
            let vel: Vec<[f64; 3]> = (0..n)
                .map(|i| [0.01 * (i % 7) as f64, -0.02 * (i % 3) as f64, 0.0])
                .collect();
            let tree_opts = TreeOptions {
                n_bucket: 8,
                periodic,
                origin: FrameOrigin::At([0.0; 3]),
                moments: false,
            };
            let tree = GlobalTree::build(&mdl, pos, &mass, &zeros, &tree_opts).unwrap();
            let gas = GasInput {
                pos,
                mass: &mass,
                eps: &zeros,
                is_gas: &is_gas,
                vel: &vel,
                u: &u,
                dt: None,
                h_old: None,
                rho_old: None,
                metals: None,
            };
            let opts = SphOptions {
                n_smooth: 32,
                kernel: Kernel::WendlandC4,
                density_form: DensityForm::Gather,
                force_form: form,
                ..SphOptions::default()
            };
            sph_forces(&mdl, &tree, &gas, &is_gas, &opts, &Expansion::PHYSICAL).unwrap()
        };
        let pos = scattered(500);
        let r = run(&pos, None, ForceForm::RtForce);
        let scale: f64 = r
            .acc
            .iter()
            .map(|a| a[0].abs() + a[1].abs() + a[2].abs())
            .sum();
        for k in 0..3 {
            let total: f64 = r.acc.iter().map(|a| a[k]).sum();
            assert!(
                total.abs() < 1e-12 * scale,
                "momentum {k}: {total} of {scale}"
            );
        }
        let g = run(&pos, None, ForceForm::Geometric);
        assert!(r.acc != g.acc, "the corrector changes scattered forces");
        let n = 6usize;
        let lattice: Vec<[f64; 3]> = (0..n * n * n)
            .map(|i| {
                [
                    (i % n) as f64 + 0.5,
                    ((i / n) % n) as f64 + 0.5,
                    (i / (n * n)) as f64 + 0.5,
                ]
            })
            .collect();
        let box_ = Some([n as f64; 3]);
        let (rt, geo) = (
            run(&lattice, box_, ForceForm::RtForce),
            run(&lattice, box_, ForceForm::Geometric),
        );
        let big = geo.acc.iter().flatten().fold(0.0f64, |m, a| m.max(a.abs()));
        for (a, b) in rt.acc.iter().zip(&geo.acc) {
            for k in 0..3 {
                assert!((a[k] - b[k]).abs() <= 1e-12 * big, "{a:?} {b:?}");
            }
        }
    }

    /// `|S|` from a 14^3 lattice (unit spacing, open) with velocity
    /// `v(x)`, and the lattice's `h` and `rho`; interior particles only
    /// (more than 3 spacings, beyond `2h`, from a face).
    fn lattice_shear(v: impl Fn([f64; 3]) -> [f64; 3]) -> Vec<(f64, f64, f64)> {
        let n = 14usize;
        let pos: Vec<[f64; 3]> = (0..n * n * n)
            .map(|i| [(i % n) as f64, ((i / n) % n) as f64, (i / (n * n)) as f64])
            .collect();
        let len = pos.len();
        let mass = vec![1.0; len];
        let zeros = vec![0.0; len];
        let is_gas = vec![true; len];
        let u = vec![1.0; len];
        let vel: Vec<[f64; 3]> = pos.iter().map(|&x| v(x)).collect();
        let mdl = ThreadsMdl::single();
        let tree_opts = TreeOptions {
            n_bucket: 8,
            periodic: None,
            origin: FrameOrigin::At([-0.5; 3]),
            moments: false,
        };
        let tree = GlobalTree::build(&mdl, &pos, &mass, &zeros, &tree_opts).unwrap();
        let gas = GasInput {
            pos: &pos,
            mass: &mass,
            eps: &zeros,
            is_gas: &is_gas,
            vel: &vel,
            u: &u,
            dt: None,
            h_old: None,
            rho_old: None,
            metals: None,
        };
        let opts = SphOptions {
            n_smooth: 32,
            ..SphOptions::default()
        };
        let r = sph_forces(&mdl, &tree, &gas, &is_gas, &opts, &Expansion::PHYSICAL).unwrap();
        let lo = 3.0;
        let hi = (n - 1) as f64 - 3.0;
        (0..len)
            .filter(|&i| pos[i].iter().all(|&x| x >= lo && x <= hi))
            .inspect(|&i| assert!(2.0 * r.h[i] < 3.0, "h = {}", r.h[i]))
            .map(|i| (r.shear[i], r.h[i], r.rho[i]))
            .collect()
    }

    /// The gradient estimator recovers the shear of a linear flow: for
    /// `v_y = s x`, `|S| = s / sqrt(2)`. On a cubic lattice the estimate
    /// is the exact gradient times the kernel's second moment over the
    /// lattice, `f = -(1/rho) sum_j m_j dx^2 (1/r) dW/dr(h)` (1 in the
    /// continuum; 1.02 here, M4 with 32 neighbours), computed here by
    /// brute force: the estimate must be `f s / sqrt(2)` to round-off. A
    /// rigid rotation has no shear (to round-off).
    #[test]
    fn the_shear_of_a_linear_flow_is_recovered_on_a_lattice() {
        let s = 0.3;
        let shear = lattice_shear(|x| [0.0, s * x[0], 0.0]);
        assert!(!shear.is_empty());
        let (_, h, rho) = shear[0];
        let mut moment = 0.0;
        for (i, j, k) in (-3i32..=3)
            .flat_map(|i| (-3i32..=3).flat_map(move |j| (-3i32..=3).map(move |k| (i, j, k))))
        {
            let r = f64::from(i * i + j * j + k * k).sqrt();
            if r > 0.0 {
                moment -= f64::from(i * i) * Kernel::CubicSpline.grad_r(r, h);
            }
        }
        let f = moment / rho;
        assert!((f - 1.0).abs() < 0.05, "lattice factor {f}");
        let want = f * s / 2f64.sqrt();
        for &(got, _, _) in &shear {
            assert!((got / want - 1.0).abs() < 1e-12, "{got} {want}");
        }
        let spin = lattice_shear(|x| [-0.3 * x[1], 0.3 * x[0], 0.0]);
        for &(got, _, _) in &spin {
            assert!(got < 1e-12, "{got}");
        }
    }
}
