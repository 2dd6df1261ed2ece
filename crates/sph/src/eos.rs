//! The equation of state of an ideal gas, GASOLINE's `iGasModel`.
//!
//! `u` is the specific internal energy (physical, code velocity^2), `rho`
//! the density in the frame of the positions (comoving in cosmological
//! runs, where the physical density is `rho / a^3`).

/// How the gas responds to compression (GASOLINE's `iGasModel`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum GasModel {
    /// Adiabatic ideal gas: `P = (gamma - 1) rho u`, `u` evolves with the
    /// compression work and viscous heating (`iGasModel = 0`).
    #[default]
    Adiabatic,
    /// Isothermal: `u` stays at its initial value, `P = (gamma - 1) rho u`
    /// with sound speed `sqrt((gamma - 1) u)` (`iGasModel = 1`).
    Isothermal,
}

impl GasModel {
    /// Pressure (code units, the frame of `rho`).
    #[inline]
    #[must_use]
    pub fn pressure(self, gamma: f64, rho: f64, u: f64) -> f64 {
        (gamma - 1.0) * rho * u
    }

    /// Sound speed (physical, code velocity): `sqrt(gamma (gamma - 1) u)`
    /// adiabatic, `sqrt((gamma - 1) u)` isothermal.
    #[inline]
    #[must_use]
    pub fn sound_speed(self, gamma: f64, u: f64) -> f64 {
        match self {
            GasModel::Adiabatic => (gamma * (gamma - 1.0) * u).sqrt(),
            GasModel::Isothermal => ((gamma - 1.0) * u).sqrt(),
        }
    }

    /// Whether `u` evolves (has a `du/dt`).
    #[inline]
    #[must_use]
    pub fn evolves_u(self) -> bool {
        self == GasModel::Adiabatic
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn ideal_gas() {
        let g = 5.0 / 3.0;
        assert!((GasModel::Adiabatic.pressure(g, 2.0, 1.5) - 2.0).abs() < 1e-15);
        let c = GasModel::Adiabatic.sound_speed(1.4, 1.0);
        assert!((c * c - 1.4 * 0.4).abs() < 1e-15);
        let c = GasModel::Isothermal.sound_speed(1.4, 1.0);
        assert!((c * c - 0.4).abs() < 1e-15);
        assert!(!GasModel::Isothermal.evolves_u());
    }
}
