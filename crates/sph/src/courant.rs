//! The gas time step: the Courant condition of GASOLINE (Wadsley, Stadel &
//! Quinn 2004, eq. 15),
//!
//! ```text
//! dt = eta_C h / (c + 1.2 (alpha c + beta mu_max))
//! ```
//!
//! with `h` and `c` physical and `mu_max` the largest viscous `|mu_ij|` of
//! the particle's pairs (physical velocity), and the neighbour limiter of
//! Saitoh & Makino (2009): no particle's step longer than a factor (4 by
//! default) times the shortest current step of its neighbours.

/// The Courant step (code time) of a particle with physical smoothing
/// length `h`, sound speed `c` and viscous `mu_max`; infinite when nothing
/// moves (`c = mu_max = 0`).
#[inline]
#[must_use]
pub fn courant_dt(eta_c: f64, h: f64, c: f64, alpha: f64, beta: f64, mu_max: f64) -> f64 {
    let v = c + 1.2 * (alpha * c + beta * mu_max);
    if v > 0.0 {
        eta_c * h / v
    } else {
        f64::INFINITY
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn courant() {
        assert!((courant_dt(0.4, 1.0, 1.0, 1.0, 2.0, 0.0) - 0.4 / 2.2).abs() < 1e-15);
        assert!((courant_dt(0.4, 1.0, 1.0, 1.0, 2.0, 1.0) - 0.4 / 4.6).abs() < 1e-15);
        assert_eq!(courant_dt(0.4, 1.0, 0.0, 1.0, 2.0, 0.0), f64::INFINITY);
    }
}
