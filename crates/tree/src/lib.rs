//! benzine's gravity: a k-d tree under the ORB domain tree, reduced
//! multipole moments to hexadecapole, a softened tree walk, and a direct
//! summation reference.
//!
//! Modules are named after their algorithm:
//! - [`kdtree`]: the tree of one rank's particles and its moments;
//! - [`walk`]: interaction lists per bucket and their evaluation;
//! - [`fmm`]: the cell-cell walk (local expansions, M2L, L2L, L2P), an
//!   option beside [`walk`];
//! - [`gravity`]: the entry points (`gravity` on plain arrays, and the
//!   collective form over an [`benzine_mdl::Mdl`]);
//! - [`moments`]: trace-free multipole moments, their shift and evaluation;
//! - [`softening`]: GASOLINE's cubic-spline softened pair interaction;
//! - [`direct`]: the O(N^2) reference sum with the same kernel;
//! - [`domain`]: orthogonal recursive bisection over ranks (GASOLINE's PST);
//! - [`neighbours`]: the `n_smooth` nearest neighbours, smoothing lengths
//!   and kernel densities (GASOLINE's `smooth`).
//!
//! ```
//! use benzine_tree::gravity::{gravity, GravityOptions};
//! let pos = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0]];
//! let r = gravity(&pos, &[1.0, 1.0], &[0.0, 0.0], &GravityOptions::default()).unwrap();
//! assert!((r.acc[0][0] - 1.0).abs() < 1e-12 && (r.pot[0] + 1.0).abs() < 1e-12);
//! ```

#![warn(missing_docs)]
#![forbid(unsafe_code)]

pub mod direct;
pub mod domain;
mod error;
pub mod ewald;
pub mod fmm;
pub mod gather;
pub mod global;
pub mod gravity;
pub mod kdtree;
pub mod moments;
pub mod neighbours;
pub mod pairs;
pub mod softening;
pub mod walk;

pub use error::TreeError;
