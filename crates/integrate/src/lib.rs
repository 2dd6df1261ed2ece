//! benzine's time integration: cosmology, the KDK leapfrog on power-of-two
//! rungs, time-step criteria, the step driver and run parameters.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod checkpoint;
pub mod cosmology;
mod error;
pub mod hydro;
pub mod leapfrog;
pub mod logger;
pub mod params;
pub mod rungs;
pub mod simulation;
pub mod sph;
pub mod stop;
pub mod timestep;

pub use error::IntegrateError;
pub use simulation::{RunOutcome, Simulation, Start};
