//! benzine's time integration: cosmology, the KDK leapfrog on power-of-two
//! rungs, time-step criteria, the step driver and run parameters.

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod params;
