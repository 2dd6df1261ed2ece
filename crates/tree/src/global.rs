//! The global tree of one force calculation, built once and shared by
//! gravity ([`crate::gravity::gravity_on_tree`]), the `n_smooth`-nearest
//! search ([`crate::neighbours::knn_on_tree`]) and the symmetric neighbour
//! gather of SPH ([`crate::gather`]).
//!
//! A [`GlobalTree`] is every rank's local k-d tree ([`Tree`]) over its own
//! particles, in a common frame, plus the top tree over the ranks' roots
//! ([`TopTree`], the same on every rank). Building it is collective.
//!
//! # Frames
//!
//! Without a periodic box the tree holds the caller's positions. With one
//! (sides `L_x, L_y, L_z`, a cube for gravity) the positions are wrapped
//! into a frame `[o, o + L)` per axis, the same on every rank:
//!
//! - [`FrameOrigin::LeastCut`]: the origin whose faces cut the least mass
//!   ([`crate::ewald::frame_origin`], from every rank's particles; cubic
//!   boxes only), which keeps the gravity walk's accuracy independent of
//!   where the caller's origin lies;
//! - [`FrameOrigin::At`]: a fixed origin (the neighbour search alone uses
//!   `[0, L)`).
//!
//! Distances of neighbour searches are minimum-image distances, which do
//! not depend on the frame (up to the rounding of the wrapped positions).
//!
//! # Moments
//!
//! With [`TreeOptions::moments`] the cells carry the multipole moments the
//! gravity walk needs; without (a geometry-only build, for runs without
//! gravity), only boxes, masses, centres of mass and `b_max`.

use crate::TreeError;
use crate::ewald::{check_box_side, frame_histogram, frame_origin, wrap_position};
use crate::gravity::validate_input;
use crate::kdtree::{Tree, check_n_bucket};
use crate::walk::TopTree;
use benzine_mdl::{Mdl, MdlExt, Rank, ReduceOp};
use rayon::prelude::*;

/// Where the periodic frame starts.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum FrameOrigin {
    /// The origin whose faces cut the least mass (cubic boxes; collective).
    LeastCut,
    /// This origin (code length).
    At([f64; 3]),
}

/// Options of a [`GlobalTree`] build.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct TreeOptions {
    /// Bucket size: the most particles in a leaf (1 to 256; gravity's
    /// default 8).
    pub n_bucket: usize,
    /// Sides of the periodic box (code length, the positions' frame), or
    /// `None` for vacuum boundaries.
    pub periodic: Option<[f64; 3]>,
    /// Where the periodic frame starts (ignored without a box).
    pub origin: FrameOrigin,
    /// Build the multipole moments (needed by gravity; default true).
    pub moments: bool,
}

impl Default for TreeOptions {
    fn default() -> Self {
        TreeOptions {
            n_bucket: 8,
            periodic: None,
            origin: FrameOrigin::LeastCut,
            moments: true,
        }
    }
}

impl TreeOptions {
    /// Check every option's range.
    pub fn validate(&self) -> Result<(), TreeError> {
        check_n_bucket(self.n_bucket)?;
        if let Some(l) = self.periodic {
            for s in l {
                check_box_side("periodic", s)?;
            }
            if self.origin == FrameOrigin::LeastCut && !(l[0] == l[1] && l[1] == l[2]) {
                return Err(TreeError::BadOption {
                    name: "periodic",
                    value: format!("[{}, {}, {}]", l[0], l[1], l[2]),
                    reason: "the least-cut frame (gravity's) needs a cubic box",
                });
            }
        }
        Ok(())
    }
}

/// The tree of one force calculation over every rank's particles.
#[derive(Clone, Debug)]
pub struct GlobalTree {
    /// This rank's local tree (its particles in tree order, wrapped into
    /// the frame when periodic).
    pub tree: Tree,
    /// The top tree over every rank's root (the same on every rank).
    pub top: TopTree,
    /// The periodic box's sides, if any.
    pub periodic: Option<[f64; 3]>,
    /// The frame's origin (`[0; 3]` without a box).
    pub origin: [f64; 3],
    /// Whether the cells carry multipole moments.
    pub moments: bool,
    /// This rank.
    pub rank: Rank,
    /// Global indices: particle `i` of rank `r`'s input is
    /// `rank_offsets[r] + i` (`size + 1` entries).
    pub rank_offsets: Vec<u64>,
    /// The positions wrapped into the frame, in the caller's order
    /// (periodic only; empty otherwise).
    wrapped: Vec<[f64; 3]>,
}

impl GlobalTree {
    /// Build the global tree of every rank's `pos` (code length), `mass`
    /// (code mass) and `eps` (softening; zeros where there is none).
    /// Collective; bad input on any rank makes every rank return an error
    /// (the rank that found it returns the precise one).
    pub fn build<M: Mdl>(
        mdl: &M,
        pos: &[[f64; 3]],
        mass: &[f64],
        eps: &[f64],
        opts: &TreeOptions,
    ) -> Result<GlobalTree, TreeError> {
        let check = opts.validate().and_then(|_| validate_input(pos, mass, eps));
        if !mdl.all_ok(check.is_ok()) {
            check?;
            return Err(TreeError::OtherRank);
        }
        let origin = match (opts.periodic, opts.origin) {
            (None, _) => [0.0; 3],
            (Some(l), FrameOrigin::LeastCut) => {
                let mut hist = frame_histogram(pos, mass, l[0]);
                mdl.all_reduce(&mut hist, ReduceOp::Sum);
                frame_origin(&hist, l[0])
            }
            (Some(_), FrameOrigin::At(o)) => o,
        };
        let wrapped: Vec<[f64; 3]> = match opts.periodic {
            Some(l) => pos.par_iter().map(|&x| wrap_in_box(x, origin, l)).collect(),
            None => Vec::new(),
        };
        let tree_pos = if opts.periodic.is_some() {
            &wrapped[..]
        } else {
            pos
        };
        let tree = Tree::build_with(tree_pos, mass, eps, opts.n_bucket, opts.moments);
        let top = TopTree::gather(mdl, &tree);
        let counts = mdl.all_gather(&[pos.len() as u64]);
        let mut rank_offsets = Vec::with_capacity(counts.len() + 1);
        rank_offsets.push(0u64);
        for c in &counts {
            rank_offsets.push(rank_offsets.last().copied().unwrap_or(0) + c[0]);
        }
        Ok(GlobalTree {
            tree,
            top,
            periodic: opts.periodic,
            origin,
            moments: opts.moments,
            rank: mdl.rank(),
            rank_offsets,
            wrapped,
        })
    }

    /// The positions the tree holds, in the caller's order: wrapped into
    /// the frame when periodic, else the caller's own `pos`.
    pub fn positions<'a>(&'a self, pos: &'a [[f64; 3]]) -> &'a [[f64; 3]] {
        if self.periodic.is_some() {
            &self.wrapped
        } else {
            pos
        }
    }

    /// The number of this rank's particles.
    pub fn len(&self) -> usize {
        self.tree.order.len()
    }

    /// Whether this rank has no particles.
    pub fn is_empty(&self) -> bool {
        self.tree.order.is_empty()
    }

    /// The total number of particles over all ranks.
    pub fn total(&self) -> u64 {
        self.rank_offsets.last().copied().unwrap_or(0)
    }

    /// This rank's first global index.
    pub fn first_global(&self) -> u64 {
        self.rank_offsets[self.rank.0]
    }

    /// For each caller index, the particle's position in tree order.
    pub fn inverse_order(&self) -> Vec<u32> {
        let mut inv = vec![0u32; self.len()];
        for (t, &i) in self.tree.order.iter().enumerate() {
            inv[i as usize] = t as u32;
        }
        inv
    }
}

/// `x` wrapped into `[o, o + L)` along each axis of a (possibly
/// rectangular) box.
#[inline]
pub fn wrap_in_box(x: [f64; 3], origin: [f64; 3], l: [f64; 3]) -> [f64; 3] {
    if l[0] == l[1] && l[1] == l[2] {
        return wrap_position(x, origin, l[0]);
    }
    std::array::from_fn(|k| wrap_position([x[k]; 3], [origin[k]; 3], l[k])[0])
}

#[cfg(test)]
mod tests {
    use super::*;
    use benzine_mdl::threads::ThreadsMdl;
    use benzine_particles::plummer::plummer;

    #[test]
    fn wraps_into_the_frame_and_keeps_the_order() {
        let p = plummer(2000, 1.0, 1.0, 0.01, 4);
        let opts = TreeOptions {
            periodic: Some([3.0, 2.0, 5.0]),
            origin: FrameOrigin::At([-1.5, -1.0, -2.5]),
            moments: false,
            ..TreeOptions::default()
        };
        let t = GlobalTree::build(&ThreadsMdl::single(), &p.pos, &p.mass, &p.eps, &opts).unwrap();
        let w = t.positions(&p.pos);
        for (x, y) in w.iter().zip(&p.pos) {
            for k in 0..3 {
                let l = opts.periodic.unwrap()[k];
                assert!(x[k] >= -0.5 * l && x[k] < 0.5 * l);
                let n = ((y[k] - x[k]) / l).round();
                assert!((y[k] - x[k] - n * l).abs() < 1e-12);
            }
        }
        for (k, &i) in t.tree.order.iter().enumerate() {
            assert_eq!(t.tree.sources[k].pos, w[i as usize]);
        }
        assert_eq!(t.inverse_order()[t.tree.order[7] as usize], 7);
        // A geometry-only build leaves the moments zero but the masses set.
        assert_eq!(t.tree.cells[0].moments.q2, [0.0; 6]);
        assert!((t.tree.cells[0].moments.m - p.total_mass()).abs() < 1e-12);
    }

    #[test]
    fn bad_options_and_input_are_errors() {
        let mdl = ThreadsMdl::single();
        let pos = [[0.0; 3], [1.0, 0.0, 0.0]];
        let rect = TreeOptions {
            periodic: Some([1.0, 2.0, 2.0]),
            ..TreeOptions::default()
        };
        let e = GlobalTree::build(&mdl, &pos, &[1.0; 2], &[0.0; 2], &rect).unwrap_err();
        assert!(matches!(
            e,
            TreeError::BadOption {
                name: "periodic",
                ..
            }
        ));
        let e = GlobalTree::build(&mdl, &pos, &[1.0, 0.0], &[0.0; 2], &TreeOptions::default())
            .unwrap_err();
        assert!(matches!(e, TreeError::NonPositiveMass { index: 1, .. }));
    }
}
