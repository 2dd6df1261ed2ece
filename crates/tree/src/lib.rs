//! benzine's gravity: a k-d tree under the ORB domain tree, reduced
//! multipole moments to hexadecapole, a softened tree walk, and a direct
//! summation reference.
//!
//! Modules are named after their algorithm:
//! - [`moments`]: trace-free multipole moments, their shift and evaluation;
//! - [`softening`]: GASOLINE's cubic-spline softened pair interaction;
//! - [`direct`]: the O(N^2) reference sum with the same kernel;
//! - [`domain`]: orthogonal recursive bisection over ranks (GASOLINE's PST).

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod direct;
pub mod domain;
pub mod moments;
pub mod softening;
