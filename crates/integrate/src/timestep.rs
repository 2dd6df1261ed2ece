//! Time-step criteria: the largest step each particle may take, computed
//! where its acceleration is (at the start of its KDK step).
//!
//! | criterion | step | GASOLINE |
//! | --- | --- | --- |
//! | [`eps_acc_dt`] | `eta sqrt(eps / |a|)` | `bEpsAccStep` |
//! | [`density_dt`] | `eta / sqrt(G rho)` | `bDensityStep` |
//! | [`grav_dt`] | `eta sqrt(r_ij^3 / (G (m_i + m_j)))` | `bGravStep` |
//! | Courant | `eta_C h / (c + 1.2 (alpha c + beta mu_max))` | `dEtaCourant`, from the SPH hook |
//!
//! A particle's step is the smallest of the criteria that are switched on
//! and defined for it, and never more than the base step.
//!
//! # Comoving runs
//!
//! Steps are in cosmic time t. The criteria are evaluated in physical
//! quantities: with comoving softening `eps`, comoving density `rho` and
//! the tree's acceleration `acc` (the comoving gradient of the comoving
//! potential, so that `dp/dt = acc / a`), the comoving coordinate
//! acceleration is `acc / a^3` and the physical density `rho / a^3`
//! (GASOLINE's `dAccFac` and `dRhoFac`). EpsAccStep then reads
//! `eta sqrt(eps a^3 / |acc|)`, DensityStep `eta / sqrt(G rho / a^3)`.
//!
//! # Where a criterion is undefined
//!
//! - EpsAccStep needs `eps > 0` and `|acc| > 0`: a particle with zero
//!   softening (a point mass) has no length scale for it and a force-free
//!   particle no time scale, so the criterion sets no limit there (such
//!   particles need GravStep, or the base step must be chosen for them).
//! - DensityStep needs a density: gas particles carry one
//!   ([`GasFields::rho`](benzine_particles::GasFields::rho), filled by SPH);
//!   for dark matter and stars the driver computes GASOLINE's `smooth`
//!   density (M4 kernel over the `n_smooth` nearest neighbours of every
//!   kind, `benzine_tree::neighbours`) at each force calculation that
//!   DensityStep needs it.
//! - GravStep takes, per particle, the minimum of `r_ij^3 / (m_i + m_j)`
//!   over the walk's particle–particle interactions
//!   (`GravityResult::min_r3_over_m` of `benzine-tree`), as GASOLINE does.

/// EpsAccStep: `eta sqrt(eps a^3 / |acc|)` (code time), `None` where it
/// is undefined (`eps <= 0` or `acc = 0`). `eps` is the softening (comoving
/// in comoving runs), `acc` the tree's acceleration, `a` the expansion
/// factor (1 in physical runs).
pub fn eps_acc_dt(eta: f64, eps: f64, acc: [f64; 3], a: f64) -> Option<f64> {
    let acc_mag = (acc[0] * acc[0] + acc[1] * acc[1] + acc[2] * acc[2]).sqrt();
    if eps > 0.0 && acc_mag > 0.0 {
        Some(eta * (eps * a * a * a / acc_mag).sqrt())
    } else {
        None
    }
}

/// DensityStep: `eta / sqrt(G rho / a^3)` (code time) for density `rho`
/// (comoving in comoving runs), `None` where `rho <= 0` (no estimate).
pub fn density_dt(eta: f64, g: f64, rho: f64, a: f64) -> Option<f64> {
    if rho > 0.0 {
        Some(eta / (g * rho / (a * a * a)).sqrt())
    } else {
        None
    }
}

/// GravStep: `eta sqrt(a^3 r3_over_m / G)` (code time) from the minimum
/// over a particle's particle–particle interactions of
/// `r_ij^3 / (m_i + m_j)` (comoving length^3 / mass), `None` where the
/// particle had no such interaction.
pub fn grav_dt(eta: f64, g: f64, r3_over_m: f64, a: f64) -> Option<f64> {
    if r3_over_m.is_finite() && r3_over_m > 0.0 {
        Some(eta * (a * a * a * r3_over_m / g).sqrt())
    } else {
        None
    }
}

/// The smaller of two optional steps.
pub fn min_dt(a: Option<f64>, b: Option<f64>) -> Option<f64> {
    match (a, b) {
        (Some(x), Some(y)) => Some(x.min(y)),
        (x, None) => x,
        (None, y) => y,
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn criteria_and_their_undefined_cases() {
        // eps 0.04, |acc| 4: sqrt(0.01) = 0.1, times eta.
        assert_eq!(eps_acc_dt(0.2, 0.04, [0.0, 4.0, 0.0], 1.0), Some(0.2 * 0.1));
        // Comoving at a = 4: a^3 = 64 under the root.
        let c = eps_acc_dt(0.2, 0.04, [0.0, 4.0, 0.0], 4.0).unwrap();
        assert!((c - 0.2 * 0.8).abs() < 1e-15);
        assert_eq!(eps_acc_dt(0.2, 0.0, [1.0, 0.0, 0.0], 1.0), None);
        assert_eq!(eps_acc_dt(0.2, 0.1, [0.0; 3], 1.0), None);
        assert_eq!(density_dt(0.5, 1.0, 4.0, 1.0), Some(0.25));
        assert_eq!(density_dt(0.5, 1.0, 0.0, 1.0), None);
        assert_eq!(grav_dt(0.5, 1.0, 0.25, 1.0), Some(0.25));
        assert_eq!(grav_dt(0.5, 1.0, f64::INFINITY, 1.0), None);
        assert_eq!(min_dt(Some(1.0), Some(0.5)), Some(0.5));
        assert_eq!(min_dt(None, Some(0.5)), Some(0.5));
        assert_eq!(min_dt(None, None), None);
    }
}
