//! benzine's cosmological initial conditions: a linear power spectrum
//! (Eisenstein & Hu 1998 with baryons, or a CAMB/CLASS table) normalised
//! to `sigma_8`, a Gaussian random field seeded mode by mode (the same
//! modes at any grid size and thread count), and Zel'dovich or 2LPT
//! displacements and velocities of dark matter, or dark matter and gas, on
//! a lattice.
//!
//! Modules, bottom up: the 3D FFT of [`benzine_fft`], [`growth`] (D(a), f, 2LPT
//! growth), [`linear`] (transfer function, P(k), sigma_8), [`field`]
//! (white noise, Gaussian modes), [`lpt`] (displacements), [`cosmo`] (the
//! box, its units).
//!
//! ```
//! use benzine_ic::cosmo::CosmologicalIc;
//! let ic = CosmologicalIc { n_grid: 8, box_mpc_h: 50.0, ..CosmologicalIc::default() };
//! let b = ic.generate().unwrap();
//! assert_eq!(b.pos.len(), 8 * 8 * 8);
//! assert!(b.pos.iter().flatten().all(|&x| (0.0..50.0).contains(&x)));
//! let p = b.to_code_units();
//! let m: f64 = p.mass.iter().sum();
//! assert!((m - 0.31).abs() < 1e-12); // the box holds Omega_m in code units
//! ```

#![warn(missing_docs)]

pub mod cosmo;
mod error;
pub mod field;
pub mod glass;
pub mod growth;
pub mod hernquist;
pub mod linear;
pub mod lpt;
mod quad;
mod rng;
pub mod setups;

pub use error::IcError;
