//! The stiff integration of a gas particle's internal energy over one
//! step, at fixed density and a fixed external du/dt (PdV work and
//! diffusion), with radiative cooling and photoheating from
//! [`Cooling`], a linear loss -k u (the Hubble expansion's adiabatic
//! cooling in comoving runs) and a temperature floor.
//!
//! # Scheme
//!
//! du/dt = Lambda(u) + e - k u, with Lambda the radiative rate at fixed
//! n_H, e and k constant over the step. Each substep of length h is
//! backward Euler with the linear term integrated exactly (an exponential
//! integrator): u1 = u0 exp(-k h) + h (Lambda(u1) + e), unconditionally
//! stable however short the cooling time, and exact when only the
//! expansion acts (Lambda = e = 0), however long the step: in comoving runs
//! k = 3 (gamma - 1) ln(a2 / a1) / (t2 - t1) makes u a^{3 (gamma - 1)}
//! constant over the step, so no step limit in H dt is needed. The root is
//! bracketed between the floor u_f and an upper bound found by doubling,
//! and found by Illinois false position on ln u.
//! When the residual is already non-negative at the floor the substep ends
//! at the floor, so u never falls below it (nor below zero).
//!
//! Substeps are chosen by the change of u: each is done once with h and
//! once as two steps of h/2; the difference of the two is backward
//! Euler's local error (first order), and the substep is accepted when it
//! is below `rel_tol` u and the change of u (beyond the exact exp(-k h))
//! is below `max_change` u, otherwise h is halved. An accepted substep keeps the Richardson
//! combination 2 u(h/2) - u(h), second order, clamped at the floor; h
//! doubles after an easy substep. Near equilibrium both estimates agree
//! whatever h, so a step 100 times the cooling time costs a few substeps
//! once the gas has settled.

use super::{Cooling, CoolingError};

/// Options of [`integrate_energy`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct StiffOptions {
    /// Temperature floor (K; GASOLINE's `dCoolingTmin`, default 10).
    pub t_floor: f64,
    /// Largest accepted local error of a substep, relative to u
    /// (dimensionless, default 1e-3).
    pub rel_tol: f64,
    /// Largest relative change of u in one substep (default 0.2).
    pub max_change: f64,
    /// Most substeps in one step before giving up (default 100000).
    pub max_substeps: usize,
}

impl Default for StiffOptions {
    fn default() -> Self {
        StiffOptions {
            t_floor: 10.0,
            rel_tol: 1e-3,
            max_change: 0.2,
            max_substeps: 100_000,
        }
    }
}

/// The result of [`integrate_energy`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Integrated {
    /// Specific internal energy at the end of the step (erg/g).
    pub u: f64,
    /// Its temperature (K).
    pub temperature: f64,
    /// Accepted substeps.
    pub substeps: usize,
}

/// What [`backward_euler_energy`] solves for: one step of length `h` (s)
/// from `u_start` (erg/g, after the expansion's exact share), at or above
/// `u_floor`, with the external heating `du_dt_ext` (erg/g/s) at `n_h`
/// (cm^-3, for the errors), and the names of its bracket and its root for
/// a [`CoolingError::NoConvergence`].
pub(crate) struct BackwardEuler {
    pub(crate) u_start: f64,
    pub(crate) u_floor: f64,
    pub(crate) h: f64,
    pub(crate) du_dt_ext: f64,
    pub(crate) n_h: f64,
    pub(crate) what: [&'static str; 2],
}

/// The backward-Euler energy of one step: the root of `residual(u) = u -
/// u_start - h du/dt(u)` (increasing in u) at or above the floor (the
/// floor itself when its residual is not negative), bracketed by doubling
/// from above the start and found by Illinois steps in ln u. Shared by the
/// equilibrium solver and the non-equilibrium energy step.
pub(crate) fn backward_euler_energy(
    residual: impl Fn(f64) -> Result<f64, CoolingError>,
    s: BackwardEuler,
) -> Result<f64, CoolingError> {
    let no_convergence = |what| CoolingError::NoConvergence {
        what,
        n_h: s.n_h,
        value: format!("u = {} erg/g, h = {} s", s.u_start, s.h),
    };
    if residual(s.u_floor)? >= 0.0 {
        return Ok(s.u_floor);
    }
    let mut u_hi = s.u_start.max(s.u_start + s.h * s.du_dt_ext).max(s.u_floor) * 1.5;
    let mut doublings = 0;
    while residual(u_hi)? <= 0.0 {
        u_hi *= 2.0;
        doublings += 1;
        if doublings > 100 {
            return Err(no_convergence(s.what[0]));
        }
    }
    let mut failed = None;
    let root = super::illinois(
        |x| match residual(x.exp()) {
            Ok(r) => r,
            Err(e) => {
                failed = Some(e);
                f64::NAN
            }
        },
        s.u_floor.ln(),
        u_hi.ln(),
        1e-12,
    );
    if let Some(e) = failed {
        return Err(e);
    }
    root.map(f64::exp).ok_or_else(|| no_convergence(s.what[1]))
}

/// A [`CoolingError::BadInput`] naming the input, its value and the rule.
pub(crate) fn bad(name: &'static str, value: f64, reason: &'static str) -> CoolingError {
    CoolingError::BadInput {
        name,
        value,
        reason,
    }
}

/// The checks both integrators make of one step's input: `u0` finite and
/// positive, `du_dt_ext` finite, `decay_rate` and `dt` finite and >= 0.
pub(crate) fn check_step(
    u0: f64,
    du_dt_ext: f64,
    decay_rate: f64,
    dt: f64,
) -> Result<(), CoolingError> {
    if !(u0.is_finite() && u0 > 0.0) {
        return Err(bad("u0 (erg/g)", u0, "must be finite and > 0"));
    }
    if !du_dt_ext.is_finite() {
        return Err(bad("external du/dt (erg/g/s)", du_dt_ext, "must be finite"));
    }
    if !(decay_rate.is_finite() && decay_rate >= 0.0) {
        return Err(bad(
            "decay rate (1/s)",
            decay_rate,
            "must be finite and >= 0",
        ));
    }
    if !(dt.is_finite() && dt >= 0.0) {
        return Err(bad("dt (s)", dt, "must be finite and >= 0"));
    }
    Ok(())
}

/// Integrate the specific internal energy `u0` (erg/g) of gas at fixed
/// hydrogen density `n_h` (cm^-3) over `dt` (s), with the external
/// `du_dt_ext` (erg/g/s, constant over the step), the linear loss
/// `-decay_rate u` (`decay_rate` in 1/s, >= 0: the Hubble expansion's
/// `3 (gamma - 1) H`, 0 without) and the radiative rates of `cooling`,
/// never below the floor `opts.t_floor` (a `u0` below the floor starts at
/// it). Errors: bad input, a temperature leaving the rate fits' range
/// (above 1e9 K), more than `opts.max_substeps` substeps.
pub fn integrate_energy(
    cooling: &Cooling,
    n_h: f64,
    u0: f64,
    du_dt_ext: f64,
    decay_rate: f64,
    dt: f64,
    opts: &StiffOptions,
) -> Result<Integrated, CoolingError> {
    check_step(u0, du_dt_ext, decay_rate, dt)?;
    if !(opts.rel_tol > 0.0 && opts.rel_tol < 1.0) {
        return Err(bad("rel_tol", opts.rel_tol, "must be in (0, 1)"));
    }
    if !(opts.max_change > 0.0 && opts.max_change.is_finite()) {
        return Err(bad("max_change", opts.max_change, "must be finite and > 0"));
    }
    let u_floor = cooling.energy(n_h, opts.t_floor)?;
    let rate = |u: f64| -> Result<f64, CoolingError> {
        let t = cooling.temperature(n_h, u)?;
        Ok(cooling.state(n_h, t)?.du_dt + du_dt_ext)
    };
    let backward_euler = |u_start: f64, h: f64| -> Result<f64, CoolingError> {
        // The expansion's share, exact; the rest backward Euler.
        let u_start = u_start * (-decay_rate * h).exp();
        backward_euler_energy(
            |u| rate(u).map(|r| u - u_start - h * r),
            BackwardEuler {
                u_start,
                u_floor,
                h,
                du_dt_ext,
                n_h,
                what: ["backward Euler bracket", "backward Euler"],
            },
        )
    };
    let mut u = u0.max(u_floor);
    let mut t = 0.0;
    let mut h = dt;
    let mut substeps = 0;
    while t < dt {
        h = h.min(dt - t);
        let full = backward_euler(u, h)?;
        let half = backward_euler(backward_euler(u, 0.5 * h)?, 0.5 * h)?;
        let err = (half - full).abs() / u;
        let decayed = u * (-decay_rate * h).exp();
        let change = (half - decayed).abs() / decayed;
        if (err > opts.rel_tol || change > opts.max_change) && h > 1e-12 * dt {
            h *= 0.5;
            continue;
        }
        u = (2.0 * half - full).max(u_floor);
        t += h;
        substeps += 1;
        if substeps > opts.max_substeps {
            return Err(CoolingError::NoConvergence {
                what: "stiff energy integration",
                n_h,
                value: format!("more than {} substeps", opts.max_substeps),
            });
        }
        if err < 0.25 * opts.rel_tol && change < 0.5 * opts.max_change {
            h *= 2.0;
        }
    }
    Ok(Integrated {
        u,
        temperature: cooling.temperature(n_h, u)?,
        substeps,
    })
}
