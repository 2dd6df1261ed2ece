//! benzine's physics validation suite, one test binary. Each module checks
//! one capability against an independent answer: GASOLINE's reference
//! outputs in `../shared/reference`, direct summation, conservation laws.

mod common;
mod comoving;
mod evrard;
mod glass;
mod highz;
mod kepler;
mod lambs_forces;
mod periodic_forces;
mod plummer_run;
mod restart;
mod riemann;
mod rungs_binary;
mod sedov;
mod sod;
mod sph_comoving;
mod sph_density;
mod sph_diffusion;
mod sph_runs;
mod sph_sedov;
mod tree_gravity;
mod zeldovich;
