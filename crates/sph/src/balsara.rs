//! The Balsara (1995) switch: the factor `f = |div v| / (|div v| + |curl
//! v| + 1e-4 c / h)` by which the artificial viscosity of a pair is scaled
//! (by the mean of the pair's factors), so that shear flows, where the
//! curl dominates, are not viscous while shocks (pure compression) keep
//! the full viscosity. GASOLINE's `bViscosityLimiter`.
//!
//! `div v` and `curl v` are physical (the Hubble flow included in
//! comoving runs), `c` physical, `h` physical.

/// The switch factor in [0, 1]; 0 where the flow neither compresses nor
/// rotates nor has a sound speed (nothing to limit).
#[inline]
#[must_use]
pub fn balsara(div_v: f64, curl_v: f64, c: f64, h: f64) -> f64 {
    let d = div_v.abs();
    let den = d + curl_v + 1e-4 * c / h;
    if den > 0.0 { d / den } else { 0.0 }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn shocks_keep_viscosity_shear_loses_it() {
        assert!((balsara(-1.0, 0.0, 1.0, 1.0) - 1.0 / 1.0001).abs() < 1e-15);
        assert!(balsara(-1e-3, 1.0, 1.0, 1.0) < 1e-3);
        assert_eq!(balsara(0.0, 0.0, 0.0, 1.0), 0.0);
        assert!((balsara(2.0, 2.0, 0.0, 1.0) - 0.5).abs() < 1e-15);
    }
}
