//! Analysis of benzine's snapshots: friends-of-friends halos, the matter
//! power spectrum and projection images, with tables that pandas and numpy
//! read.
//!
//! Modules are named after their algorithm:
//! - [`fof`]: friends-of-friends groups over the tree's fixed-radius
//!   neighbour gather, with a lock-free union-find (Davis et al. 1985);
//! - [`power`]: the power spectrum by cloud-in-cell assignment and FFT,
//!   the window deconvolved, shot noise reported;
//! - [`image`]: log surface-density projections with the cubehelix colour
//!   map (Green 2011), as PNG;
//! - [`mass_function`]: a halo catalogue's mass function against
//!   colossus's Sheth & Tormen, Watson et al. and Tinker et al. tables;
//! - [`table`]: CSV tables.
//!
//! ```
//! use benzine_analysis::fof::{fof, FofOptions};
//! // Two pairs of friends and a loner, in a box of side 10.
//! let pos = [[1.0, 1.0, 1.0], [1.1, 1.0, 1.0], [5.0, 5.0, 5.0], [5.0, 5.1, 5.0], [8.0, 2.0, 2.0]];
//! let opts = FofOptions { b: 0.2, mean_spacing: Some(1.0), periodic: Some(10.0), min_members: 2 };
//! let r = fof(&pos, &[1.0; 5], None, &opts).unwrap();
//! assert_eq!(r.group, vec![0, 0, 1, 1, -1]);
//! assert!((r.halos[1].com[1] - 5.05).abs() < 1e-12);
//! ```

#![warn(missing_docs)]
#![forbid(unsafe_code)]

mod error;
pub mod fof;
pub mod image;
pub mod mass_function;
pub mod power;
pub mod table;

pub use error::AnalysisError;
