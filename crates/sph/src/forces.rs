//! The momentum and energy equations of GASOLINE (Wadsley, Stadel & Quinn
//! 2004, eqs. 7-10; its `SphPressureTermsSym`), for the active gas
//! particles, over the pairs with `r_ij < 2 max(h_i, h_j)`:
//!
//! ```text
//! dv_i/dt = -a sum_j m_j (P_i/rho_i^2 + P_j/rho_j^2 + Pi_ij) gbar_ij dx
//! du_i/dt =    sum_j m_j (P_i/rho_i^2 + Pi_ij / 2) (w . dx) gbar_ij
//! ```
//!
//! with `dx = x_i - x_j`, `gbar = ((1/r) dW/dr(h_i) + (1/r) dW/dr(h_j)) / 2`
//! (the symmetrised kernel gradient, so the pair forces are equal and
//! opposite and momentum is conserved to round-off), `w . dx = v_fac (v_i -
//! v_j) . dx + H r^2`, `P/rho^2 = (gamma - 1) u / rho` (comoving `rho` in
//! cosmological runs, where the factor `a` turns the physical acceleration
//! into the canonical momentum's rate, GASOLINE's `aFac`), and Monaghan's
//! viscosity for approaching pairs (`w . dx < 0`):
//!
//! ```text
//! mu_ij = a h_ij (w . dx) / (r^2 + 0.01 h_ij^2),   h_ij = (h_i + h_j) / 2
//! Pi_ij = f_ij (alpha (c_i + c_j) |mu_ij| + 2 beta mu_ij^2) / (rho_i + rho_j)
//! ```
//!
//! `f_ij` the mean of the pair's Balsara factors (1 without the switch).
//!
//! With [`SphOptions::analytic_hubble_cooling`] the Hubble flow's part of
//! the pressure term of `du_i/dt`, `P_i/rho_i^2 sum_j m_j H r^2 gbar_ij`
//! (the kernel estimate of `-P_i/rho_i div(H x)`), is replaced by its
//! exact value `-3 H P_i / rho_i`; the viscous term keeps the full
//! `w . dx`. With [`SphOptions::hubble_cooling_in_kick`] that share is
//! left out of `du_i/dt` altogether: the step driver integrates it, with
//! the radiative cooling, over each kick.
//!
//! With [`Viscosity::SignalVelocity`] (GASOLINE's `VSIGVISC` build, after
//! Monaghan 1997) `|mu_ij| = a |w . dx| / r` and `Pi_ij = f_ij (alpha (c_i +
//! c_j) + 1.5 beta |mu_ij|) |mu_ij| / (rho_i + rho_j)`.
//!
//! With [`ForceForm::Geometric`] (Gasoline2's, Wadsley, Keller & Quinn
//! 2017, after Ritchie & Thomas 2001) the pressure terms are `(P_i + P_j)
//! / (rho_i rho_j)` and `P_i / (rho_i rho_j)` instead: the same continuum
//! equations, with no spurious force where the density jumps (a free
//! surface, a contact discontinuity). [`ForceForm::RtForce`] (ChaNGa's
//! `RTFORCE` build) takes the same terms with `gbar = (c_i (1/r)
//! dW/dr(h_i) + c_j (1/r) dW/dr(h_j)) / 2`, `c` each particle's
//! `fDivv_Corrector` (`crate::density::rt_corrector`), for the pressure,
//! the viscosity and `du/dt` alike (as ChaNGa scales its pair's kernel
//! factor).

use crate::courant::courant_dt;
use crate::density::DensityPass;
use crate::{Expansion, ForceForm, GasInput, SphError, SphOptions, Viscosity};
use benzine_mdl::{CacheStats, Mdl, Pod, Zeroable};
use benzine_tree::global::GlobalTree;
use benzine_tree::pairs::PairLists;

/// A neighbour's data in the force pass.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct ForceData {
    vel: [f64; 3],
    mass: f64,
    h: f64,
    /// `1 / h`.
    ih: f64,
    rho: f64,
    p_over_rho2: f64,
    c: f64,
    balsara: f64,
    /// The current time step (for the limiter).
    dt: f64,
    /// The factor on this particle's half of the kernel gradient (1, or
    /// ChaNGa's RT corrector).
    corr: f64,
}

/// One active particle's sums.
#[derive(Clone, Copy, Debug, Default)]
struct ForceSums {
    acc: [f64; 3],
    du_dt: f64,
    /// The part of `du_dt` done through the peculiar pair velocities.
    du_dt_work: f64,
    mu_max: f64,
    dt_nb: f64,
    pairs: u32,
}

/// The force pass's results, in the caller's order.
pub(crate) struct ForcePass {
    pub acc: Vec<[f64; 3]>,
    pub du_dt: Vec<f64>,
    pub du_dt_work: Vec<f64>,
    pub mu_max: Vec<f64>,
    pub dt: Vec<f64>,
    pub pairs: Vec<u32>,
    pub cache: CacheStats,
}

/// Accelerations, `du/dt`, `mu_max` and gas time steps of the `targets`.
/// Collective.
#[allow(clippy::too_many_arguments)]
pub(crate) fn force_pass<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    pairs: &PairLists,
    gas: &GasInput<'_>,
    den: &DensityPass,
    targets: &[bool],
    opts: &SphOptions,
    exp: &Expansion,
) -> Result<ForcePass, SphError> {
    let n = tree.len();
    let h = &pairs.h;
    let data: Vec<ForceData> = (0..n)
        .map(|i| ForceData {
            vel: gas.vel[i],
            mass: gas.mass[i],
            h: h[i],
            ih: 1.0 / h[i],
            rho: den.rho[i],
            p_over_rho2: den.p_over_rho2[i],
            c: den.sound_speed[i],
            balsara: den.balsara[i],
            dt: gas.dt.map_or(f64::INFINITY, |d| d[i]),
            corr: den.corrector[i],
        })
        .collect();
    let (kernel, alpha, beta, form) = (opts.kernel, opts.alpha, opts.beta, opts.force_form);
    let viscosity = opts.viscosity;
    let evolves_u = opts.gas_model.evolves_u();
    let analytic_hubble = opts.analytic_hubble_cooling && exp.hubble != 0.0;
    let hubble_in_kick = opts.hubble_cooling_in_kick && exp.hubble != 0.0;
    let (sums, cache) = pairs.for_each(mdl, tree, &data, Some(targets), |_, me, nb| {
        let mut s = ForceSums {
            dt_nb: f64::INFINITY,
            pairs: nb.len() as u32,
            ..ForceSums::default()
        };
        for (hit, d) in nb.iter() {
            s.dt_nb = s.dt_nb.min(d.dt);
            if hit.r2 == 0.0 {
                continue;
            }
            let r = hit.r2.sqrt();
            // corr is 1 but for RtForce (and x * 1.0 is x: the same bits).
            let gbar =
                0.5 * (me.corr * kernel.grad_r_ih(r, me.ih) + d.corr * kernel.grad_r_ih(r, d.ih));
            let dx = hit.dx;
            let dv = [
                me.vel[0] - d.vel[0],
                me.vel[1] - d.vel[1],
                me.vel[2] - d.vel[2],
            ];
            let peculiar = exp.v_fac * (dv[0] * dx[0] + dv[1] * dx[1] + dv[2] * dx[2]);
            let dvdotdr = peculiar + exp.hubble * hit.r2;
            let mut visc_dv = 0.0;
            let (mut pa, pdv) = match form {
                ForceForm::Classic => (me.p_over_rho2 + d.p_over_rho2, me.p_over_rho2),
                ForceForm::Geometric | ForceForm::RtForce => {
                    // (P_i + P_j) / (rho_i rho_j) and P_i / (rho_i rho_j).
                    let (a, b) = (me.rho / d.rho, d.rho / me.rho);
                    (me.p_over_rho2 * a + d.p_over_rho2 * b, me.p_over_rho2 * a)
                }
            };
            if dvdotdr < 0.0 {
                let switch = 0.5 * (me.balsara + d.balsara);
                let visc = match viscosity {
                    Viscosity::Monaghan => {
                        let hav = 0.5 * (me.h + d.h);
                        let abs_mu = -hav * dvdotdr * exp.a / (hit.r2 + 0.01 * hav * hav);
                        s.mu_max = s.mu_max.max(abs_mu);
                        switch * (alpha * (me.c + d.c) + 2.0 * beta * abs_mu) * abs_mu
                            / (me.rho + d.rho)
                    }
                    Viscosity::SignalVelocity => {
                        let abs_mu = -dvdotdr * exp.a / r;
                        s.mu_max = s.mu_max.max(abs_mu);
                        switch * (alpha * (me.c + d.c) + 1.5 * beta * abs_mu) * abs_mu
                            / (me.rho + d.rho)
                    }
                };
                pa += visc;
                visc_dv = 0.5 * visc;
            }
            let f = exp.a * d.mass * pa * gbar;
            for k in 0..3 {
                s.acc[k] -= f * dx[k];
            }
            if evolves_u {
                // The pressure term sees the Hubble flow here unless its
                // exact divergence is added below.
                let w_dx = if analytic_hubble || hubble_in_kick {
                    peculiar
                } else {
                    dvdotdr
                };
                s.du_dt += d.mass * (pdv * w_dx + visc_dv * dvdotdr) * gbar;
                // The work of this pair's forces through the peculiar
                // velocities alone: summed over pairs, what the kinetic
                // energy gives up (the pair forces are equal and opposite).
                s.du_dt_work += d.mass * (pdv + visc_dv) * peculiar * gbar;
            }
        }
        if evolves_u && analytic_hubble && !hubble_in_kick {
            // -3 H P_i / rho_i: P/rho^2 times rho is P/rho in any frame.
            s.du_dt -= 3.0 * exp.hubble * me.p_over_rho2 * me.rho;
        }
        s
    })?;
    let mut out = ForcePass {
        acc: vec![[0.0; 3]; n],
        du_dt: vec![0.0; n],
        du_dt_work: vec![0.0; n],
        mu_max: vec![0.0; n],
        dt: vec![0.0; n],
        pairs: vec![0; n],
        cache,
    };
    for i in (0..n).filter(|&i| targets[i]) {
        let s = sums[i];
        out.acc[i] = s.acc;
        out.du_dt[i] = s.du_dt;
        out.du_dt_work[i] = s.du_dt_work;
        out.mu_max[i] = s.mu_max;
        let mut dt = courant_dt(
            opts.eta_courant,
            exp.a * h[i],
            den.sound_speed[i],
            alpha,
            beta,
            s.mu_max,
        );
        if let Some(f) = opts.step_limiter {
            dt = dt.min(f * s.dt_nb);
        }
        out.dt[i] = dt;
        out.pairs[i] = s.pairs;
    }
    Ok(out)
}
