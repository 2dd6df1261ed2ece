//! benzine's physics validation suite, one test binary. Each module checks
//! one capability against an independent answer: GASOLINE's reference
//! outputs in `../shared/reference`, direct summation, conservation laws.

mod common;
mod lambs_forces;
mod tree_gravity;
