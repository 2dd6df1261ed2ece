//! The `n_smooth` nearest neighbours of every particle, its smoothing
//! length and its kernel density, over the global tree (GASOLINE's
//! `smooth`).
//!
//! For every particle `i` the search finds the `n_smooth` particles nearest
//! to it — **the particle itself counts as one of them** (GASOLINE's
//! convention: it is its own nearest neighbour, at distance 0) — and from
//! them
//!
//! - the smoothing length `h_i = r_k / 2`, `r_k` the distance to the
//!   farthest of the `n_smooth` (GASOLINE's `fBall2 = r_k^2`, with the
//!   kernel's support `2 h` reaching exactly the `n_smooth`-th neighbour,
//!   whose own kernel weight is therefore 0);
//! - the density `rho_i = sum_j m_j W(r_ij, h_i)` over the `n_smooth`,
//!   self term included, with the cubic-spline M4 kernel of support `2h`
//!   (Monaghan & Lattanzio 1985), normalised in three dimensions
//!   ([`Kernel::CubicSpline`]);
//! - optionally the neighbour lists themselves ([`NeighbourResult`]).
//!
//! # Algorithm
//!
//! The classic k-d tree k-nearest-neighbour search (Friedman, Bentley &
//! Finkel 1977) on the global tree of the gravity walk ([`crate::walk`]):
//! the top tree over ranks ([`TopTree`]), then every rank's local
//! [`Tree`](crate::kdtree::Tree), other ranks' cells and particles read through the MDL
//! read-only cache behind a per-worker memo. For each particle the descent
//! visits the nearer child first and skips every cell whose bounding box
//! lies beyond the current bound; the particles met within the bound are
//! appended to a candidate buffer, which is cut to the best `n_smooth` by
//! selection (lowering the bound to the `n_smooth`-th distance) whenever it
//! grows past a few times `n_smooth`, and once more at the end. (A bounded
//! max-heap does the same with a sift per candidate; measured slower,
//! because most candidates met early would enter it.) The particles of a
//! chunk are searched in tree order, so consecutive ones are close, and
//! each search starts with the bound `r_k(prev) + |x_i - x_prev|` from the
//! previous one (the triangle inequality: the previous particle's
//! neighbours all lie that close), as GASOLINE's `smooth` seeds its ball
//! from the last particle; the bound only prunes, it never changes the
//! answer.
//!
//! # Periodic boxes
//!
//! With [`NeighbourOptions::periodic`] (a cubic box of side `L`), distances
//! are minimum-image distances over the 27 images: the search runs on
//! copies of the positions wrapped into `[0, L)^3`, each axis of a
//! separation is folded into `[-L/2, L/2]`, and cells are pruned by the
//! same folded distance to their box. Only neighbours closer than `L/2`
//! are taken, so a kernel sphere never overlaps its own images; a particle
//! with fewer than `n_smooth` particles within `L/2` is an error naming it
//! (`n_smooth` too large for the box).
//!
//! # Determinism and exactness
//!
//! Candidates are ordered by the key `(r^2, id)`, with `id` the particle's
//! *global index* (see [`NeighbourResult::rank_offsets`]), so exact ties in
//! distance are broken by id. The search returns exactly the `n_smooth`
//! smallest keys whatever order it meets them in (pruning is by `>` with
//! box distances computed so that no particle of a box is nearer, in
//! floating point, than the box), and the squared separation of a pair is
//! a function of the two (wrapped) positions alone, computed the same way
//! on every rank. The neighbours are then sorted by key and the density
//! summed in that order. Hence `h`, `rho` and the lists do not depend on
//! the thread count, on scheduling, or on how the particles are split over
//! ranks (up to the ids used for exact ties: splitting one global array
//! into consecutive pieces in rank order keeps them).
//!
//! # Cost
//!
//! About `N log N`. Measured on a Plummer sphere with `n_smooth` 32 on two
//! threads of this project's 2-core machine (`examples/neighbours.rs`):
//! 0.25 s for 10^5 particles (0.19 s without the lists), 2.6 to 2.8 s
//! for 10^6 (2.2 s without the lists), the tree build (0.25 s) included.
//! The build's multipole moments, which the search does not use, are 0.01
//! s of that at the search's bucket size of 24 (a geometry-only build was
//! tried and measured: 2.01-2.12 s against 2.02-2.16 s, not kept).
//! Memory: `16 n_smooth` bytes per particle for the lists when kept, plus
//! the tree.
//!
//! # Example
//!
//! ```
//! use benzine_tree::neighbours::{neighbours, NeighbourOptions};
//! // A 4^3 lattice of unit spacing and mass: each particle's 7 nearest
//! // (itself and its 6 face neighbours, for an interior one) reach r = 1.
//! let pos: Vec<[f64; 3]> = (0..64)
//!     .map(|i| [(i % 4) as f64, ((i / 4) % 4) as f64, (i / 16) as f64])
//!     .collect();
//! let opts = NeighbourOptions { n_smooth: 7, ..NeighbourOptions::default() };
//! let r = neighbours(&pos, &vec![1.0; 64], &opts).unwrap();
//! let i = 1 + 4 + 16; // (1, 1, 1), interior
//! assert_eq!(r.h[i], 0.5);
//! assert_eq!(r.of(i)[0].id, i as u64); // itself first, at r = 0
//! // Only the self term: the six at q = 2 have W = 0.
//! assert!((r.rho[i] - 1.0 / (std::f64::consts::PI * 0.125)).abs() < 1e-12);
//! ```

use crate::TreeError;
use crate::ewald::check_box_side;
use crate::global::{FrameOrigin, GlobalTree, TreeOptions};
use crate::gravity::validate_input;
use crate::kdtree::{Cell, check_n_bucket};
use crate::walk::{Memo, TopTree};
use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{CacheStats, Mdl, MdlExt, Rank, ReadCache};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

/// GASOLINE's default `nSmooth`: the number of neighbours, the particle
/// itself included.
pub const DEFAULT_N_SMOOTH: usize = 32;

/// The SPH smoothing kernel `W(r, h)`, of compact support `2h`, normalised
/// so that its integral over three-dimensional space is 1.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
#[non_exhaustive]
pub enum Kernel {
    /// The cubic-spline M4 kernel (Monaghan & Lattanzio 1985), with
    /// `q = r / h`:
    ///
    /// ```text
    /// W(r, h) = 1 / (pi h^3) * { 1 - 3/2 q^2 + 3/4 q^3   0 <= q < 1
    ///                          { 1/4 (2 - q)^3           1 <= q < 2
    ///                          { 0                       q >= 2
    /// ```
    #[default]
    CubicSpline,
}

impl Kernel {
    /// The support radius in units of `h`: `W(r, h) = 0` for `r >= support() h`.
    #[inline]
    #[must_use]
    pub fn support(self) -> f64 {
        match self {
            Kernel::CubicSpline => 2.0,
        }
    }

    /// The kernel's shape at `q = r / h` (dimensionless):
    /// `W(r, h) = norm(h) * shape(r / h)`.
    #[inline]
    #[must_use]
    pub fn shape(self, q: f64) -> f64 {
        match self {
            Kernel::CubicSpline => {
                if q < 1.0 {
                    1.0 - 1.5 * q * q + 0.75 * q * q * q
                } else if q < 2.0 {
                    let t = 2.0 - q;
                    0.25 * t * t * t
                } else {
                    0.0
                }
            }
        }
    }

    /// The normalisation `1 / (pi h^3)` of the kernel (inverse volume, in
    /// the units of `h` cubed).
    #[inline]
    #[must_use]
    pub fn norm(self, h: f64) -> f64 {
        match self {
            Kernel::CubicSpline => std::f64::consts::FRAC_1_PI / (h * h * h),
        }
    }

    /// `W(r, h)`: inverse volume (length^-3 in the units of `r` and `h`).
    #[inline]
    #[must_use]
    pub fn w(self, r: f64, h: f64) -> f64 {
        self.norm(h) * self.shape(r / h)
    }
}

/// Options of a neighbour search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct NeighbourOptions {
    /// Neighbours per particle, the particle itself included (default
    /// [`DEFAULT_N_SMOOTH`] = 32, GASOLINE's `nSmooth`). At least 2 (with
    /// only itself, `h` would be 0) and at most the total number of
    /// particles over all ranks.
    pub n_smooth: usize,
    /// Sides `[L_x, L_y, L_z]` of a periodic box, a cube or a rectangular
    /// one (code length, the positions' frame: comoving for cosmology), or
    /// `None` (default) for vacuum boundaries. Distances are then
    /// minimum-image ones and neighbours lie closer than half the
    /// shortest side.
    pub periodic: Option<[f64; 3]>,
    /// The density kernel (default the cubic spline M4).
    pub kernel: Kernel,
    /// Bucket size of the tree searched: the most particles in a leaf
    /// (default 24; 1 to 256). Changes only the speed (24 and 32 were
    /// fastest at `n_smooth` 32 for 10^5 to 10^6 Plummer particles).
    pub n_bucket: usize,
    /// Return the neighbour lists ([`NeighbourResult::neighbours`]), 16
    /// bytes per neighbour (default true); without them only `h` and `rho`.
    pub lists: bool,
    /// Compute the kernel density [`NeighbourResult::rho`] (default true);
    /// without it and without lists only `h` is found, which saves
    /// sorting each particle's neighbours (SPH's smoothing lengths).
    pub density: bool,
}

impl Default for NeighbourOptions {
    fn default() -> Self {
        NeighbourOptions {
            n_smooth: DEFAULT_N_SMOOTH,
            periodic: None,
            kernel: Kernel::CubicSpline,
            n_bucket: 24,
            lists: true,
            density: true,
        }
    }
}

impl NeighbourOptions {
    /// Check every option's range (the bound of `n_smooth` by the particle
    /// count is checked by the search, which knows the count).
    pub fn validate(&self) -> Result<(), TreeError> {
        if self.n_smooth < 2 {
            return Err(TreeError::BadOption {
                name: "n_smooth",
                value: self.n_smooth.to_string(),
                reason: "the number of neighbours must be at least 2: the particle itself \
                         and one other, which sets h",
            });
        }
        if let Some(l) = self.periodic {
            for side in l {
                check_box_side("periodic", side)?;
            }
        }
        check_n_bucket(self.n_bucket)?;
        Ok(())
    }
}

/// One neighbour of a particle.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Neighbour {
    /// The neighbour's global index ([`NeighbourResult::locate`] gives its
    /// rank and its index in that rank's input).
    pub id: u64,
    /// Squared (minimum-image, if periodic) distance to it, code length^2.
    pub r2: f64,
}

/// Smoothing lengths, densities and neighbour lists, in the caller's input
/// order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct NeighbourResult {
    /// Smoothing length `h = r_k / 2` of each particle (code length, the
    /// positions' frame), `r_k` the distance to its `n_smooth`-th nearest
    /// neighbour, itself counted as the first.
    pub h: Vec<f64>,
    /// Kernel density `sum_j m_j W(r_ij, h_i)` over the `n_smooth`
    /// neighbours, self term included (code mass / code length^3, the
    /// positions' frame: comoving if they are).
    pub rho: Vec<f64>,
    /// CSR offsets: particle `i`'s neighbours are
    /// `neighbours[offsets[i]..offsets[i + 1]]` (`n + 1` entries, here
    /// `offsets[i] = i * n_smooth`); empty without
    /// [`NeighbourOptions::lists`].
    pub offsets: Vec<usize>,
    /// Every particle's `n_smooth` neighbours (itself among them), each
    /// sorted by `(r2, id)` — so the particle itself comes first unless
    /// another sits exactly on it with a smaller id. Empty without
    /// [`NeighbourOptions::lists`].
    pub neighbours: Vec<Neighbour>,
    /// Global indices: particle `i` of rank `r`'s input is
    /// `rank_offsets[r] + i` (`size + 1` entries; the particles of all
    /// ranks numbered consecutively in rank order).
    pub rank_offsets: Vec<u64>,
    /// Read-cache statistics of this rank (cells and particles together).
    pub cache: CacheStats,
}

impl NeighbourResult {
    /// The neighbours of particle `i` (an index into this rank's input),
    /// sorted by `(r2, id)`. Panics if the lists were not kept or `i` is
    /// out of range.
    #[must_use]
    pub fn of(&self, i: usize) -> &[Neighbour] {
        &self.neighbours[self.offsets[i]..self.offsets[i + 1]]
    }

    /// The rank holding the particle of global index `id`, and its index
    /// in that rank's input. Panics if `id` is not below the total count.
    #[must_use]
    pub fn locate(&self, id: u64) -> (Rank, usize) {
        let total = *self
            .rank_offsets
            .last()
            .expect("rank offsets are never empty");
        assert!(
            id < total,
            "global index {id} out of range ({total} particles)"
        );
        // The last rank whose first id is at most `id` (empty ranks share
        // their successor's offset and are skipped).
        let r = self.rank_offsets.partition_point(|&o| o <= id) - 1;
        (Rank(r), (id - self.rank_offsets[r]) as usize)
    }
}

/// The `n_smooth` nearest neighbours, smoothing lengths and densities of
/// `pos` (code length) with masses `mass` on one rank (rayon threads
/// inside), in the input order.
pub fn neighbours(
    pos: &[[f64; 3]],
    mass: &[f64],
    opts: &NeighbourOptions,
) -> Result<NeighbourResult, TreeError> {
    neighbours_collective(&ThreadsMdl::single(), pos, mass, opts)
}

/// The `n_smooth` nearest neighbours, smoothing lengths and densities,
/// collective over the ranks of `mdl`: each rank passes its own particles
/// (positions in code length, masses in code mass) and gets theirs, in its
/// input order; neighbours are searched among every rank's particles. Bad
/// input on any rank makes every rank return an error (the rank that found
/// it returns the precise one, naming the particle or option).
///
/// This builds its own geometry-only tree (bucket size
/// [`NeighbourOptions::n_bucket`], periodic frame `[0, L)`); a caller that
/// already has a [`GlobalTree`] (the step driver's, shared with gravity)
/// calls [`knn_on_tree`] instead.
pub fn neighbours_collective<M: Mdl>(
    mdl: &M,
    pos: &[[f64; 3]],
    mass: &[f64],
    opts: &NeighbourOptions,
) -> Result<NeighbourResult, TreeError> {
    let n = pos.len();
    let zeros = vec![0.0; n];
    let check = opts
        .validate()
        .and_then(|_| validate_input(pos, mass, &zeros));
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(TreeError::OtherRank);
    }
    let tree_opts = TreeOptions {
        n_bucket: opts.n_bucket,
        periodic: opts.periodic,
        origin: FrameOrigin::At([0.0; 3]),
        moments: false,
    };
    let tree = GlobalTree::build(mdl, pos, mass, &zeros, &tree_opts)?;
    knn_on_tree(mdl, &tree, mass, &KnnSelect::default(), opts)
}

/// Which particles a search on a shared tree finds neighbours for, and
/// among which (this rank's, in its input order; `None`: all of them).
#[derive(Clone, Copy, Debug, Default)]
pub struct KnnSelect<'a> {
    /// The particles that count as neighbours (SPH: the gas).
    pub sources: Option<&'a [bool]>,
    /// The particles whose neighbours are wanted; the others get `h = 0`,
    /// `rho = 0` and no list.
    pub targets: Option<&'a [bool]>,
}

/// [`neighbours_collective`] on a [`GlobalTree`] built by the caller from
/// this rank's particles (`mass` in its input order), for the particles
/// and among the particles `select` names. Distances are minimum-image
/// ones in the tree's periodic box, which must be `opts.periodic`
/// (`opts.n_bucket` is the tree's own and is ignored). Collective.
///
/// Neighbour ids are global indices ([`NeighbourResult::locate`]); lists
/// hold `n_smooth` entries per target, and with a `targets` mask the
/// offsets skip the others.
pub fn knn_on_tree<M: Mdl>(
    mdl: &M,
    global: &GlobalTree,
    mass: &[f64],
    select: &KnnSelect<'_>,
    opts: &NeighbourOptions,
) -> Result<NeighbourResult, TreeError> {
    let n = global.len();
    let mut check = opts.validate();
    if check.is_ok() && opts.periodic != global.periodic {
        check = Err(TreeError::BadOption {
            name: "periodic",
            value: format!("{:?} (the tree's: {:?})", opts.periodic, global.periodic),
            reason: "the search's periodic box must be the tree's",
        });
    }
    for (field, len) in [
        ("mass", Some(mass.len())),
        ("sources", select.sources.map(<[bool]>::len)),
        ("targets", select.targets.map(<[bool]>::len)),
    ] {
        if let Some(len) = len
            && len != n
            && check.is_ok()
        {
            check = Err(TreeError::LengthMismatch {
                field,
                expected: n,
                found: len,
            });
        }
    }
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(TreeError::OtherRank);
    }
    let is_src = |i: usize| select.sources.is_none_or(|s| s[i]);
    let n_src = (0..n).filter(|&i| is_src(i)).count() as u64;
    let total = mdl.sum_u64(n_src);
    if opts.n_smooth as u64 > total {
        // Every rank sees the same total, so every rank reports it.
        return Err(TreeError::BadOption {
            name: "n_smooth",
            value: format!("{} (with {total} particles in all)", opts.n_smooth),
            reason: "there must be at least n_smooth particles",
        });
    }
    let id0 = global.first_global();
    let metric = Metric::new(global.periodic);
    let tree = &global.tree;
    let parts: Vec<KnnSource> = tree
        .sources
        .par_iter()
        .zip(&tree.order)
        .map(|(s, &i)| KnnSource {
            pos: s.pos,
            mass: s.mass,
            id: id0 + u64::from(i),
            src: u64::from(is_src(i as usize)),
        })
        .collect();
    // Per cell, its number of sources (a reverse sweep meets children
    // before their parents).
    let mut cells: Vec<KnnCell> = tree.cells.par_iter().map(KnnCell::from).collect();
    for i in (0..cells.len()).rev() {
        let c = cells[i];
        cells[i].n_src = if c.is_leaf() {
            parts[c.first as usize..(c.first + c.count) as usize]
                .iter()
                .map(|p| p.src as u32)
                .sum()
        } else {
            cells[i + 1].n_src + cells[c.right as usize].n_src
        };
    }
    let top_src = top_sources(mdl, &global.top, cells.first().map_or(0, |c| c.n_src));
    let targets_tree: Option<Vec<bool>> = select
        .targets
        .map(|t| tree.order.iter().map(|&i| t[i as usize]).collect());
    // The scale of the absolute slack in the previous-particle bound: the
    // box, or the extent of every particle.
    let top = &global.top;
    let scale = global.periodic.map_or_else(
        || {
            top.cells.first().map_or(1.0, |c| {
                (0..3).map(|k| c.hi[k] - c.lo[k]).fold(0.0, f64::max).max(
                    c.lo.iter()
                        .chain(&c.hi)
                        .map(|x| x.abs())
                        .fold(0.0, f64::max),
                )
            })
        },
        |l| l[0].max(l[1]).max(l[2]),
    );

    let run = |remote_cells: Option<&dyn ReadCache<KnnCell>>,
               remote_parts: Option<&dyn ReadCache<KnnSource>>| {
        let src = Sources {
            me: global.rank.0 as u32,
            cells: &cells,
            parts: &parts,
            top,
            top_src: &top_src,
            remote_cells,
            remote_parts,
            metric,
            k: opts.n_smooth,
            kernel: opts.kernel,
            sorted: opts.lists || opts.density,
            scale,
        };
        search_all(&src, targets_tree.as_deref(), opts.lists)
    };
    let (out, cache) = if mdl.size() == 1 {
        (run(None, None), CacheStats::default())
    } else {
        // Lines of 16 cells (1 KB) and 32 particles (1.5 KB): a subtree is
        // contiguous in preorder and in tree order.
        let ((out, sc), cc) = mdl.with_read_cache(&cells, 16, |rc| {
            mdl.with_read_cache(&parts, 32, |rp| run(Some(rc), Some(rp)))
        });
        let mut c = cc;
        c.merge(&sc);
        (out, c)
    };

    let failure = out
        .failure
        .map(|(t, why)| (tree.order[t as usize] as usize, why));
    if !mdl.all_ok(failure.is_none()) {
        return Err(match failure {
            Some((i, Failure::NotWithinHalfBox)) => TreeError::BadOption {
                name: "n_smooth",
                value: format!("{} (particle {i})", opts.n_smooth),
                reason: "fewer than n_smooth particles lie within half the periodic box side \
                         of this particle",
            },
            Some((i, Failure::Coincident)) => TreeError::BadOption {
                name: "n_smooth",
                value: format!("{} (particle {i})", opts.n_smooth),
                reason: "n_smooth particles sit exactly on this particle's position, so its \
                         smoothing length would be 0",
            },
            None => TreeError::OtherRank,
        });
    }

    // Back to the caller's order.
    let inv = global.inverse_order();
    let h: Vec<f64> = inv.par_iter().map(|&t| out.h[t as usize]).collect();
    let rho: Vec<f64> = inv.par_iter().map(|&t| out.rho[t as usize]).collect();
    let k = opts.n_smooth;
    let (offsets, neighbours) = if opts.lists {
        // Each target's list sits at its rank among the targets of its
        // chunk (chunks hold k entries per target, in tree order).
        let mut slot = vec![usize::MAX; n];
        for (c, chunk) in out.neighbours.iter().enumerate() {
            let mut j = 0;
            for t in c * CHUNK..((c + 1) * CHUNK).min(n) {
                if targets_tree.as_ref().is_none_or(|m| m[t]) {
                    slot[t] = j;
                    j += 1;
                }
            }
            debug_assert_eq!(j * k, chunk.len());
        }
        let mut offsets = Vec::with_capacity(n + 1);
        offsets.push(0usize);
        for &t in &inv {
            let len = if slot[t as usize] == usize::MAX { 0 } else { k };
            offsets.push(offsets.last().copied().unwrap_or(0) + len);
        }
        let mut nb = vec![Neighbour::default(); offsets[n]];
        let mut rest = &mut nb[..];
        let mut dst = Vec::with_capacity(n);
        for i in 0..n {
            let (a, b) = rest.split_at_mut(offsets[i + 1] - offsets[i]);
            dst.push(a);
            rest = b;
        }
        dst.into_par_iter().zip(&inv).for_each(|(d, &t)| {
            let t = t as usize;
            if slot[t] != usize::MAX {
                let (c, j) = (t / CHUNK, slot[t]);
                d.copy_from_slice(&out.neighbours[c][j * k..(j + 1) * k]);
            }
        });
        (offsets, nb)
    } else {
        (Vec::new(), Vec::new())
    };
    Ok(NeighbourResult {
        h,
        rho,
        offsets,
        neighbours,
        rank_offsets: global.rank_offsets.clone(),
        cache,
    })
}

/// The number of sources below every top-tree cell, from each rank's root
/// count (every rank computes the same).
fn top_sources<M: Mdl>(mdl: &M, top: &TopTree, root_src: u32) -> Vec<u32> {
    let roots: Vec<u32> = mdl
        .all_gather(&[root_src])
        .into_iter()
        .map(|v| v[0])
        .collect();
    let mut out = vec![0u32; top.cells.len()];
    for i in (0..top.cells.len()).rev() {
        let c = &top.cells[i];
        out[i] = if c.is_leaf() {
            roots[top.rank[i] as usize]
        } else {
            out[i + 1] + out[c.right as usize]
        };
    }
    out
}

/// A cell as the search reads it: its box and its particles (`Pod`, read
/// through the MDL cache; a quarter of a full [`Cell`]).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct KnnCell {
    lo: [f64; 3],
    hi: [f64; 3],
    first: u32,
    count: u32,
    right: u32,
    /// Sources (particles that count as neighbours) in the cell.
    n_src: u32,
}

impl From<&Cell> for KnnCell {
    fn from(c: &Cell) -> Self {
        KnnCell {
            lo: c.lo,
            hi: c.hi,
            first: c.first,
            count: c.count,
            right: c.right,
            n_src: c.count,
        }
    }
}

impl KnnCell {
    #[inline]
    fn is_leaf(&self) -> bool {
        self.right == crate::kdtree::LEAF
    }
}

/// A particle as the search reads it (`Pod`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct KnnSource {
    /// Position (wrapped into the box if periodic), code length.
    pos: [f64; 3],
    /// Mass.
    mass: f64,
    /// Global index.
    id: u64,
    /// 1 if the particle counts as a neighbour, else 0.
    src: u64,
}

/// Distances: Euclidean, or minimum-image in a periodic box of sides `l`.
/// The hot functions take the kind as a const parameter `P` (periodic), so
/// each search loop is compiled for one metric.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Metric {
    periodic: bool,
    l: [f64; 3],
    half: [f64; 3],
}

impl Metric {
    /// The metric of a tree's periodic box (or none).
    pub(crate) fn new(periodic: Option<[f64; 3]>) -> Metric {
        let l = periodic.unwrap_or([0.0; 3]);
        Metric {
            periodic: periodic.is_some(),
            l,
            half: [0.5 * l[0], 0.5 * l[1], 0.5 * l[2]],
        }
    }

    /// Whether distances are minimum-image ones.
    #[inline]
    pub(crate) fn is_periodic(self) -> bool {
        self.periodic
    }

    /// One axis `k` of a separation, folded to the nearest image.
    #[inline(always)]
    pub(crate) fn fold<const P: bool>(self, d: f64, k: usize) -> f64 {
        if P {
            if d > self.half[k] {
                d - self.l[k]
            } else if d < -self.half[k] {
                d + self.l[k]
            } else {
                d
            }
        } else {
            d
        }
    }

    /// The separation `q - x`, folded.
    #[inline(always)]
    pub(crate) fn dx<const P: bool>(self, q: [f64; 3], x: [f64; 3]) -> [f64; 3] {
        [
            self.fold::<P>(q[0] - x[0], 0),
            self.fold::<P>(q[1] - x[1], 1),
            self.fold::<P>(q[2] - x[2], 2),
        ]
    }

    /// Squared distance from `q` to `x`.
    #[inline(always)]
    pub(crate) fn r2<const P: bool>(self, q: [f64; 3], x: [f64; 3]) -> f64 {
        let d = self.dx::<P>(q, x);
        d[0] * d[0] + d[1] * d[1] + d[2] * d[2]
    }

    /// Squared distance from `q` to the box `lo..hi`, never more (in
    /// floating point) than [`Metric::r2`] to any point inside it: each
    /// axis's gap is the folded separation to the nearer face, computed as
    /// a particle's, and the folded separation is monotone between the
    /// faces (it grows away from `q` up to the antipode, beyond `L / 2`
    /// where no neighbour is taken).
    #[inline(always)]
    pub(crate) fn box_d2<const P: bool>(self, q: [f64; 3], lo: &[f64; 3], hi: &[f64; 3]) -> f64 {
        let mut d2 = 0.0;
        for k in 0..3 {
            let g = if P {
                if q[k] < lo[k] || q[k] > hi[k] {
                    self.fold::<P>(q[k] - lo[k], k)
                        .abs()
                        .min(self.fold::<P>(q[k] - hi[k], k).abs())
                } else {
                    0.0
                }
            } else {
                // Plain comparisons, not f64::max (whose NaN rule costs
                // instructions; nothing here is NaN).
                let below = lo[k] - q[k];
                let above = q[k] - hi[k];
                let g = if below > above { below } else { above };
                if g > 0.0 { g } else { 0.0 }
            };
            d2 += g * g;
        }
        d2
    }

    /// Candidates must be closer than this (squared): half the shortest
    /// side, squared, in a periodic box; infinite otherwise.
    #[inline]
    pub(crate) fn limit2(self) -> f64 {
        if self.periodic {
            let h = self.half[0].min(self.half[1]).min(self.half[2]);
            h * h
        } else {
            f64::INFINITY
        }
    }
}

/// Where the search reads the global tree.
struct Sources<'a> {
    me: u32,
    cells: &'a [KnnCell],
    parts: &'a [KnnSource],
    top: &'a TopTree,
    /// Sources below each top-tree cell.
    top_src: &'a [u32],
    remote_cells: Option<&'a dyn ReadCache<KnnCell>>,
    remote_parts: Option<&'a dyn ReadCache<KnnSource>>,
    metric: Metric,
    k: usize,
    kernel: Kernel,
    /// Whether the neighbours are wanted in order (lists or the density).
    sorted: bool,
    /// Length scale of the absolute slack of the previous-particle bound.
    scale: f64,
}

/// A node of the global tree.
#[derive(Clone, Copy, Debug)]
enum Node {
    /// A node of the top tree.
    Top(u32),
    /// Cell `.1` of rank `.0`'s tree.
    Local(u32, u32),
}

/// A candidate neighbour.
#[derive(Clone, Copy, Debug, Default)]
struct Cand {
    r2: f64,
    id: u64,
    mass: f64,
}

impl Cand {
    /// The sort key `(r2, id)` as one integer: the bits of a non-negative
    /// float order as the float does (`r2` is a sum of squares, never
    /// negative or -0).
    #[inline(always)]
    fn key(&self) -> u128 {
        (u128::from(self.r2.to_bits()) << 64) | u128::from(self.id)
    }
}

/// The candidates of one search: every particle met within `bound`, in a
/// flat buffer (appended without a branch), compacted to the best `k` by
/// selection when it grows past [`CANDIDATE_SLACK`] times `k`, which also
/// lowers `bound` to the `k`-th key. Cheaper than a bounded heap: most
/// particles the traversal meets would replace the heap's worst.
struct Candidates {
    buf: Vec<Cand>,
    len: usize,
    /// Squared distance beyond which nothing can enter.
    bound: f64,
    k: usize,
}

/// The candidate buffer holds up to this many times `k` before it is
/// compacted. A search seeded by the previous particle's bound collects
/// about 2 k in all (measured at n_smooth 32 on a Plummer sphere), so
/// about one compaction per search, which then tightens the bound for the
/// rest; 2 and 4 measured the same within the machine's noise.
const CANDIDATE_SLACK: usize = 2;

impl Candidates {
    fn new(k: usize) -> Self {
        Candidates {
            buf: Vec::new(),
            len: 0,
            bound: f64::INFINITY,
            k,
        }
    }

    /// Room for `n` more candidates.
    #[inline]
    fn reserve(&mut self, n: usize) {
        if self.len + n > self.buf.len() {
            let cap = (self.len + n).max(CANDIDATE_SLACK * self.k + 256);
            self.buf.resize(cap, Cand::default());
        }
    }

    /// Append `c` if within the bound and `keep` (room reserved by the
    /// caller).
    #[inline]
    fn push_if(&mut self, c: Cand, keep: bool) {
        self.buf[self.len] = c;
        self.len += usize::from(keep & (c.r2 <= self.bound));
    }

    /// Keep the best `k` (unordered) and lower the bound to the `k`-th
    /// squared distance, if there are more than `CANDIDATE_SLACK k`.
    #[inline]
    fn maybe_compact(&mut self) {
        if self.len > CANDIDATE_SLACK * self.k {
            self.select();
        }
    }

    /// The best `k` in `buf[..k]` (unordered), the bound lowered to the
    /// `k`-th squared distance. Needs `len >= k`.
    fn select(&mut self) {
        let k = self.k;
        if self.len > k {
            self.buf[..self.len].select_nth_unstable_by_key(k - 1, Cand::key);
            self.len = k;
        }
        let worst = self.buf[..k].iter().map(|c| c.r2).fold(0.0, f64::max);
        self.bound = self.bound.min(worst);
    }
}

/// Scratch space of one worker, reused from particle to particle.
struct Workspace<'a> {
    stack: Vec<(Node, f64)>,
    cand: Candidates,
    memo_cells: Memo<'a, KnnCell>,
    memo_parts: Memo<'a, KnnSource>,
}

impl Workspace<'_> {
    fn new(src: &Sources<'_>) -> Self {
        let remote = src.remote_cells.is_some();
        Workspace {
            stack: Vec::with_capacity(128),
            cand: Candidates::new(src.k),
            memo_cells: Memo::new(remote),
            memo_parts: Memo::new(remote),
        }
    }
}

/// Why a particle's search failed.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Failure {
    /// Periodic: fewer than `n_smooth` particles closer than `L / 2`.
    NotWithinHalfBox,
    /// `n_smooth` particles at distance 0: `h` would be 0.
    Coincident,
}

/// The search's output, in local tree order.
struct SearchOut {
    h: Vec<f64>,
    rho: Vec<f64>,
    /// Per chunk of [`CHUNK`] particles, `k` neighbours each when lists
    /// are kept, else empty.
    neighbours: Vec<Vec<Neighbour>>,
    /// The first failing particle (tree position) and why.
    failure: Option<(u32, Failure)>,
}

/// Particles per parallel chunk: consecutive in tree order, each search
/// seeded by the previous one's bound.
const CHUNK: usize = 64;

/// One chunk's first failure and its lists.
type ChunkOut = (Option<(u32, Failure)>, Vec<Neighbour>);

/// Search every local particle, in parallel over chunks of tree order.
fn search_all(src: &Sources<'_>, targets: Option<&[bool]>, lists: bool) -> SearchOut {
    let n = src.parts.len();
    let k = src.k;
    let mut h = vec![0.0; n];
    let mut rho = vec![0.0; n];
    // Lists per chunk (small, so they stay in cache until they are copied
    // to the caller's order, and no tree-order copy of them all exists).
    let per_chunk: Vec<ChunkOut> = h
        .par_chunks_mut(CHUNK)
        .zip(rho.par_chunks_mut(CHUNK))
        .enumerate()
        .map_init(
            || Workspace::new(src),
            |ws, (c, (h, rho))| {
                let first = c * CHUNK;
                let mask = targets.map(|t| &t[first..first + h.len()]);
                let n_targets = mask.map_or(h.len(), |m| m.iter().filter(|&&x| x).count());
                let mut nb = if lists {
                    vec![Neighbour::default(); n_targets * k]
                } else {
                    Vec::new()
                };
                let f = if src.metric.periodic {
                    search_chunk::<true>(src, ws, first, mask, h, rho, &mut nb)
                } else {
                    search_chunk::<false>(src, ws, first, mask, h, rho, &mut nb)
                };
                (f, nb)
            },
        )
        .collect();
    let failure = per_chunk.iter().find_map(|c| c.0);
    SearchOut {
        h,
        rho,
        neighbours: per_chunk.into_iter().map(|c| c.1).collect(),
        failure,
    }
}

/// Search the particles at tree positions `first..first + h.len()` (those
/// `mask` marks, if given; `nb` holds `k` entries per target searched);
/// the first failure (in tree order) is returned.
fn search_chunk<'a, const P: bool>(
    src: &Sources<'a>,
    ws: &mut Workspace<'a>,
    first: usize,
    mask: Option<&[bool]>,
    h: &mut [f64],
    rho: &mut [f64],
    nb: &mut [Neighbour],
) -> Option<(u32, Failure)> {
    let k = src.k;
    let mut failure = None;
    // The previous particle's position and neighbour distance r_k.
    let mut prev: Option<([f64; 3], f64)> = None;
    let mut slot = 0;
    for j in 0..h.len() {
        if mask.is_some_and(|m| !m[j]) {
            continue;
        }
        let t = first + j;
        let q = src.parts[t].pos;
        let hint2 = match prev {
            // Rounded up so that it bounds the floating-point r_k^2 too:
            // relative slack for the distances, absolute for the periodic
            // fold's rounding (a few ulps of L).
            Some((x, r)) => {
                let b = (r + src.metric.r2::<P>(q, x).sqrt()) * (1.0 + 1e-9) + 1e-13 * src.scale;
                b * b
            }
            None => f64::INFINITY,
        };
        search::<P>(src, ws, q, hint2);
        if ws.cand.len < k && hint2 < f64::INFINITY {
            // Cannot happen (the bound is a true bound); kept so that a
            // rounding surprise costs time, never a wrong answer.
            search::<P>(src, ws, q, f64::INFINITY);
        }
        if ws.cand.len < k {
            failure = failure.or(Some((t as u32, Failure::NotWithinHalfBox)));
            prev = None;
            slot += 1;
            continue;
        }
        ws.cand.select();
        let v = &mut ws.cand.buf[..k];
        let r2_max = if src.sorted {
            v.sort_unstable_by_key(Cand::key);
            v[k - 1].r2
        } else {
            v.iter().map(|c| c.r2).fold(0.0, f64::max)
        };
        if r2_max == 0.0 {
            failure = failure.or(Some((t as u32, Failure::Coincident)));
            prev = None;
            slot += 1;
            continue;
        }
        let r_k = r2_max.sqrt();
        let hi = 0.5 * r_k;
        h[j] = hi;
        if src.sorted {
            let mut sum = 0.0;
            for c in v.iter() {
                sum += c.mass * src.kernel.shape(c.r2.sqrt() / hi);
            }
            rho[j] = sum * src.kernel.norm(hi);
        }
        if !nb.is_empty() {
            for (o, c) in nb[slot * k..(slot + 1) * k].iter_mut().zip(v.iter()) {
                *o = Neighbour { id: c.id, r2: c.r2 };
            }
        }
        slot += 1;
        prev = Some((q, r_k));
    }
    failure
}

/// Collect in `ws.cand` the particles that may be among the `k` nearest
/// to `q`: at least the `k` nearest (fewer if fewer lie within the
/// metric's limit), visiting only cells within `hint2` (squared) of `q`.
fn search<'a, const P: bool>(src: &Sources<'a>, ws: &mut Workspace<'a>, q: [f64; 3], hint2: f64) {
    let metric = src.metric;
    ws.stack.clear();
    // Periodic: closer than L/2, i.e. at most the float below (L/2)^2.
    ws.cand.bound = hint2.min(metric.limit2().next_down());
    ws.cand.len = 0;
    if src.top.cells.is_empty() {
        return;
    }
    let root = top_node(src.top, 0);
    let c0 = &src.top.cells[0];
    ws.stack.push((root, metric.box_d2::<P>(q, &c0.lo, &c0.hi)));
    while let Some((node, d2)) = ws.stack.pop() {
        // Every particle of the cell is at least d2 away: beyond the bound
        // (`>`: one at exactly the bound may still win a tie by id).
        // Checked again here because the bound shrinks after a node is
        // pushed.
        let bound = ws.cand.bound;
        if d2 > bound {
            continue;
        }
        match node {
            Node::Top(i) => {
                let c = &src.top.cells[i as usize];
                let (l, r) = (i + 1, c.right);
                let (cl, cr) = (&src.top.cells[l as usize], &src.top.cells[r as usize]);
                let dl = empty_or(
                    src.top_src[l as usize],
                    metric.box_d2::<P>(q, &cl.lo, &cl.hi),
                );
                let dr = empty_or(
                    src.top_src[r as usize],
                    metric.box_d2::<P>(q, &cr.lo, &cr.hi),
                );
                push_pair(
                    &mut ws.stack,
                    bound,
                    (top_node(src.top, l), dl),
                    (top_node(src.top, r), dr),
                );
            }
            Node::Local(rank, i) => {
                let remote;
                let c = if rank == src.me {
                    &src.cells[i as usize]
                } else {
                    remote = remote_cell(src, &mut ws.memo_cells, rank, i);
                    &remote
                };
                if c.is_leaf() {
                    scan_bucket::<P>(src, ws, q, rank, c);
                } else {
                    let (l, r) = (i + 1, c.right);
                    let (dl, dr) = if rank == src.me {
                        let (cl, cr) = (&src.cells[l as usize], &src.cells[r as usize]);
                        (
                            empty_or(cl.n_src, metric.box_d2::<P>(q, &cl.lo, &cl.hi)),
                            empty_or(cr.n_src, metric.box_d2::<P>(q, &cr.lo, &cr.hi)),
                        )
                    } else {
                        let cl = remote_cell(src, &mut ws.memo_cells, rank, l);
                        let cr = remote_cell(src, &mut ws.memo_cells, rank, r);
                        (
                            empty_or(cl.n_src, metric.box_d2::<P>(q, &cl.lo, &cl.hi)),
                            empty_or(cr.n_src, metric.box_d2::<P>(q, &cr.lo, &cr.hi)),
                        )
                    };
                    push_pair(
                        &mut ws.stack,
                        bound,
                        (Node::Local(rank, l), dl),
                        (Node::Local(rank, r), dr),
                    );
                }
            }
        }
    }
}

/// A cell's distance for pruning: infinite when it holds no source.
#[inline(always)]
fn empty_or(n_src: u32, d2: f64) -> f64 {
    if n_src == 0 { f64::INFINITY } else { d2 }
}

/// Push the siblings within `bound`, the nearer last (so it is visited
/// first; the left one on a tie, for a fixed order).
#[inline]
fn push_pair(stack: &mut Vec<(Node, f64)>, bound: f64, left: (Node, f64), right: (Node, f64)) {
    let (far, near) = if right.1 < left.1 {
        (left, right)
    } else {
        (right, left)
    };
    if far.1 <= bound {
        stack.push(far);
    }
    if near.1 <= bound {
        stack.push(near);
    }
}

/// The node for top-tree cell `i`: a leaf of the top tree is its rank's
/// local root.
#[inline]
fn top_node(top: &TopTree, i: u32) -> Node {
    if top.cells[i as usize].is_leaf() {
        Node::Local(top.rank[i as usize], 0)
    } else {
        Node::Top(i)
    }
}

/// Cell `i` of another rank, through the worker's memo.
#[inline]
fn remote_cell<'a>(src: &Sources<'a>, memo: &mut Memo<'a, KnnCell>, rank: u32, i: u32) -> KnnCell {
    let cache = src.remote_cells.expect("remote cell without a cache");
    memo.get(cache, rank, i)
}

/// Collect the particles of bucket `c` of `rank` within the bound.
#[inline]
fn scan_bucket<'a, const P: bool>(
    src: &Sources<'a>,
    ws: &mut Workspace<'a>,
    q: [f64; 3],
    rank: u32,
    c: &KnnCell,
) {
    let range = c.first as usize..(c.first + c.count) as usize;
    ws.cand.reserve(range.len());
    let metric = src.metric;
    if rank == src.me {
        for p in &src.parts[range] {
            ws.cand.push_if(
                Cand {
                    r2: metric.r2::<P>(q, p.pos),
                    id: p.id,
                    mass: p.mass,
                },
                p.src != 0,
            );
        }
    } else {
        let cache = src.remote_parts.expect("remote particle without a cache");
        for t in range {
            let p = ws.memo_parts.get(cache, rank, t as u32);
            ws.cand.push_if(
                Cand {
                    r2: metric.r2::<P>(q, p.pos),
                    id: p.id,
                    mass: p.mass,
                },
                p.src != 0,
            );
        }
    }
    ws.cand.maybe_compact();
}

#[cfg(test)]
mod tests {
    use super::*;
    use benzine_mdl::threads::ThreadsMdl;
    use benzine_particles::plummer::{plummer, uniform_cube};

    /// The M4 kernel written out independently of [`Kernel`].
    fn m4(r: f64, h: f64) -> f64 {
        let q = r / h;
        let f = if q < 1.0 {
            1.0 - 1.5 * q * q + 0.75 * q * q * q
        } else if q < 2.0 {
            0.25 * (2.0 - q).powi(3)
        } else {
            0.0
        };
        f / (std::f64::consts::PI * h * h * h)
    }

    /// Brute-force answer: for every particle, all others sorted by
    /// `(r2, index)`, the first `k` kept; `h = r_k / 2` and the density
    /// summed in that order. Periodic separations are folded with
    /// `dx - L round(dx / L)` (positions already in `[0, L)`).
    struct Brute {
        nbrs: Vec<Vec<(f64, u64)>>,
        h: Vec<f64>,
        rho: Vec<f64>,
    }

    /// One particle's brute-force neighbours `(r2, id)`, `h` and `rho`.
    type BruteRow = (Vec<(f64, u64)>, f64, f64);

    fn brute(pos: &[[f64; 3]], mass: &[f64], k: usize, box_l: Option<[f64; 3]>) -> Brute {
        let n = pos.len();
        let per: Vec<BruteRow> = (0..n)
            .into_par_iter()
            .map(|i| {
                let mut all: Vec<(f64, u64)> = (0..n)
                    .map(|j| {
                        let mut r2 = 0.0;
                        for a in 0..3 {
                            let mut d = pos[i][a] - pos[j][a];
                            if let Some(l) = box_l {
                                d -= l[a] * (d / l[a]).round();
                            }
                            r2 += d * d;
                        }
                        (r2, j as u64)
                    })
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                all.truncate(k);
                let h = 0.5 * all[k - 1].0.sqrt();
                let rho: f64 = all
                    .iter()
                    .map(|&(r2, j)| mass[j as usize] * m4(r2.sqrt(), h))
                    .sum();
                (all, h, rho)
            })
            .collect();
        let mut b = Brute {
            nbrs: Vec::new(),
            h: Vec::new(),
            rho: Vec::new(),
        };
        for (l, h, r) in per {
            b.nbrs.push(l);
            b.h.push(h);
            b.rho.push(r);
        }
        b
    }

    /// Exact agreement with brute force: the same neighbours (ids and
    /// squared distances, bit for bit), `h` bit for bit, `rho` to 1e-14
    /// relative (the tree factors the kernel's normalisation out of the
    /// sum: a few roundings of difference).
    fn assert_matches_brute(r: &NeighbourResult, b: &Brute, what: &str) {
        let mut worst: f64 = 0.0;
        for i in 0..b.h.len() {
            let got: Vec<(f64, u64)> = r.of(i).iter().map(|x| (x.r2, x.id)).collect();
            assert_eq!(got, b.nbrs[i], "{what}: neighbours of particle {i}");
            assert_eq!(r.h[i], b.h[i], "{what}: h of particle {i}");
            let e = ((r.rho[i] - b.rho[i]) / b.rho[i]).abs();
            worst = worst.max(e);
            assert!(
                e < 1e-14,
                "{what}: rho of {i}: {} vs {}",
                r.rho[i],
                b.rho[i]
            );
        }
        eprintln!(
            "{what}: {} particles exact, worst rho error {worst:.2e}",
            b.h.len()
        );
    }

    #[test]
    fn kernel_is_normalised_with_support_2h() {
        // Midpoint quadrature of 4 pi r^2 W over [0, 2h]: the integrand is
        // a piecewise cubic times r^2 with kinks at h, so 2e5 intervals are
        // good to ~1e-10.
        for h in [0.3, 1.0, 7.0] {
            let n = 200_000;
            let dr = 2.0 * h / n as f64;
            let mut s = 0.0;
            for i in 0..n {
                let r = (i as f64 + 0.5) * dr;
                s += 4.0 * std::f64::consts::PI * r * r * Kernel::CubicSpline.w(r, h) * dr;
            }
            assert!((s - 1.0).abs() < 1e-9, "h {h}: integral {s}");
            assert_eq!(Kernel::CubicSpline.w(2.0 * h, h), 0.0);
            assert_eq!(Kernel::CubicSpline.w(2.5 * h, h), 0.0);
            // Continuous at q = 1 (both branches give 1/4).
            let a = Kernel::CubicSpline.shape(1.0 - 1e-12);
            let b = Kernel::CubicSpline.shape(1.0);
            assert!((a - b).abs() < 1e-11 && (b - 0.25).abs() < 1e-15);
            let w0 = 1.0 / (std::f64::consts::PI * h.powi(3));
            assert!((Kernel::CubicSpline.w(0.0, h) - w0).abs() < 1e-15 * w0);
        }
    }

    /// Random, clustered (with exact duplicates) and lattice (massive
    /// exact ties) particles against brute force, for several n_smooth and
    /// bucket sizes.
    #[test]
    fn open_boundaries_match_brute_force_exactly() {
        // Uniform in a cube.
        let u = uniform_cube(3000, 1.0, -1.0, 2.0, 0.0, 21);
        // Clustered: a Plummer sphere plus a dense clump, 40 particles
        // duplicated exactly (ties at distance 0, broken by id) and
        // unequal masses.
        let mut c = plummer(2500, 1.0, 1.0, 0.0, 22);
        let clump = plummer(500, 0.1, 0.02, 0.0, 23);
        for (k, x) in clump.pos.iter().enumerate() {
            c.pos[k] = [x[0] + 0.5, x[1], x[2]];
        }
        for k in 0..40 {
            c.pos[1000 + 2 * k + 1] = c.pos[1000 + 2 * k];
        }
        let c_mass: Vec<f64> = (0..c.len()).map(|i| 1.0 + (i % 7) as f64).collect();
        // A 12^3 integer lattice: every shell is an exact tie (r^2 = 4 has
        // six members, of which n_smooth 32 takes five, by id).
        let mut lat = Vec::new();
        for x in 0..12 {
            for y in 0..12 {
                for z in 0..12 {
                    lat.push([x as f64, y as f64, z as f64]);
                }
            }
        }
        let lat_mass = vec![0.5; lat.len()];
        for (name, pos, mass) in [
            ("uniform", &u.pos, &u.mass),
            ("clustered", &c.pos, &c_mass),
            ("lattice", &lat, &lat_mass),
        ] {
            // n_smooth 2 (the nearest other particle alone) would put h at
            // 0 on the duplicates: 3 there.
            let k_min = if name == "clustered" { 3 } else { 2 };
            for (k, n_bucket) in [(32, 16), (k_min, 8), (7, 1), (64, 24)] {
                let opts = NeighbourOptions {
                    n_smooth: k,
                    n_bucket,
                    ..NeighbourOptions::default()
                };
                let r = neighbours(pos, mass, &opts).unwrap();
                let b = brute(pos, mass, k, None);
                assert_matches_brute(&r, &b, &format!("{name} k {k} bucket {n_bucket}"));
                assert_eq!(r.offsets.len(), pos.len() + 1);
                assert_eq!(r.rank_offsets, vec![0, pos.len() as u64]);
            }
        }
    }

    /// A rectangular periodic box (GASOLINE's `dxPeriod`/`dyPeriod`/
    /// `dzPeriod`, as the Sod tube's 30 x 2 x 2): minimum-image neighbours
    /// per axis against brute force, exactly.
    #[test]
    fn rectangular_box_matches_brute_force() {
        let l = [6.0, 1.0, 1.5];
        let mut p = uniform_cube(4000, 1.0, 0.0, 1.0, 0.0, 41);
        for x in &mut p.pos {
            for a in 0..3 {
                x[a] *= l[a];
            }
        }
        let opts = NeighbourOptions {
            periodic: Some(l),
            ..NeighbourOptions::default()
        };
        let r = neighbours(&p.pos, &p.mass, &opts).unwrap();
        let b = brute(&p.pos, &p.mass, 32, Some(l));
        assert_matches_brute(&r, &b, "rectangular box");
    }

    /// On a shared tree (gravity's frame and bucket size), the neighbours
    /// of some particles (targets) among others (sources) are brute
    /// force's among the sources alone; other particles get no list.
    #[test]
    fn sources_and_targets_on_a_shared_tree_match_brute_force() {
        let l = 2.0;
        let p = uniform_cube(3000, 1.0, 0.0, l, 0.0, 43);
        let src: Vec<bool> = (0..p.len()).map(|i| i % 3 != 0).collect();
        let tgt: Vec<bool> = (0..p.len()).map(|i| i % 5 != 1).collect();
        let mdl = ThreadsMdl::single();
        for periodic in [None, Some([l; 3])] {
            let tree_opts = TreeOptions {
                periodic,
                ..TreeOptions::default()
            };
            let tree = GlobalTree::build(&mdl, &p.pos, &p.mass, &p.eps, &tree_opts).unwrap();
            let opts = NeighbourOptions {
                periodic,
                ..NeighbourOptions::default()
            };
            let select = KnnSelect {
                sources: Some(&src),
                targets: Some(&tgt),
            };
            let r = knn_on_tree(&mdl, &tree, &p.mass, &select, &opts).unwrap();
            // Brute force among the sources (ids: their global indices).
            let keep: Vec<usize> = (0..p.len()).filter(|&i| src[i]).collect();
            for i in (0..p.len()).step_by(7) {
                if !tgt[i] {
                    assert!(r.of(i).is_empty() && r.h[i] == 0.0);
                    continue;
                }
                let mut all: Vec<(f64, u64)> = keep
                    .iter()
                    .map(|&j| {
                        let d = Metric::new(periodic).dx::<true>(p.pos[i], p.pos[j]);
                        let d = if periodic.is_some() {
                            d
                        } else {
                            [0, 1, 2].map(|a| p.pos[i][a] - p.pos[j][a])
                        };
                        (d[0] * d[0] + d[1] * d[1] + d[2] * d[2], j as u64)
                    })
                    .collect();
                all.sort_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
                let got: Vec<u64> = r.of(i).iter().map(|x| x.id).collect();
                let want: Vec<u64> = all[..32].iter().map(|x| x.1).collect();
                assert_eq!(got, want, "{periodic:?}: particle {i}");
                let rel = (r.of(i)[31].r2 - all[31].0).abs() / all[31].0;
                assert!(rel < 1e-12, "{periodic:?}: particle {i}: {rel}");
            }
        }
    }

    /// Periodic: a uniform box and a clump straddling the box's corner
    /// (most of its neighbours are images) against brute-force
    /// minimum-image neighbours; then the same particles passed as other
    /// images give the same answer.
    #[test]
    fn periodic_matches_brute_force_minimum_image() {
        let l = 2.0;
        let u = uniform_cube(3000, 1.0, 0.0, l, 0.0, 31);
        let mut c = uniform_cube(3000, 1.0, 0.0, l, 0.0, 32);
        let clump = plummer(1500, 1.0, 0.05, 0.0, 33);
        for (k, x) in clump.pos.iter().enumerate() {
            c.pos[k] = [0, 1, 2].map(|a| x[a].rem_euclid(l));
        }
        for (name, p) in [("uniform", &u), ("corner clump", &c)] {
            let opts = NeighbourOptions {
                periodic: Some([l; 3]),
                ..NeighbourOptions::default()
            };
            let r = neighbours(&p.pos, &p.mass, &opts).unwrap();
            let b = brute(&p.pos, &p.mass, 32, Some([l; 3]));
            assert_matches_brute(&r, &b, &format!("periodic {name}"));
            // Other images of the same particles (shifted by whole boxes):
            // the shift and the wrap back may each round a coordinate's
            // last bit, so h and rho agree to round-off and the neighbour
            // sets exactly (no near-tie closer than that in these sets).
            let moved: Vec<[f64; 3]> = p
                .pos
                .iter()
                .enumerate()
                .map(|(i, x)| {
                    let s = [(i % 3) as f64 - 1.0, 1.0 - (i % 2) as f64 * 2.0, 0.0];
                    [x[0] + s[0] * l, x[1] + s[1] * l, x[2] + s[2] * l]
                })
                .collect();
            let r2 = neighbours(&moved, &p.mass, &opts).unwrap();
            for i in 0..p.len() {
                let a: Vec<u64> = r.of(i).iter().map(|x| x.id).collect();
                let b: Vec<u64> = r2.of(i).iter().map(|x| x.id).collect();
                assert_eq!(a, b, "{name}: images change the neighbours of {i}");
                assert!((r.h[i] - r2.h[i]).abs() < 1e-13 * r.h[i]);
                assert!((r.rho[i] - r2.rho[i]).abs() < 1e-12 * r.rho[i]);
            }
        }
    }

    /// Particles sorted by x and cut into `p` equal slabs, each rank one.
    fn slabs(pos: &[[f64; 3]], mass: &[f64]) -> (Vec<[f64; 3]>, Vec<f64>) {
        let mut idx: Vec<usize> = (0..pos.len()).collect();
        idx.sort_by(|&a, &b| pos[a][0].total_cmp(&pos[b][0]).then(a.cmp(&b)));
        (
            idx.iter().map(|&i| pos[i]).collect(),
            idx.iter().map(|&i| mass[i]).collect(),
        )
    }

    /// Splitting the particles over 2 and 3 ranks (x slabs, consecutive
    /// in the one-rank order so the global ids agree) gives the one-rank
    /// answer bit for bit, open and periodic.
    #[test]
    fn ranks_give_the_one_rank_bits() {
        let p = plummer(6000, 1.0, 1.0, 0.0, 41);
        let mut q = uniform_cube(6000, 1.0, 0.0, 1.0, 0.0, 42);
        let clump = plummer(2000, 1.0, 0.03, 0.0, 43);
        for (k, x) in clump.pos.iter().enumerate() {
            q.pos[k] = [0, 1, 2].map(|a| (x[a] + 0.98).rem_euclid(1.0));
        }
        let cases = [
            ("plummer", slabs(&p.pos, &p.mass), None),
            ("periodic", slabs(&q.pos, &q.mass), Some([1.0; 3])),
        ];
        for (name, (pos, mass), periodic) in &cases {
            let opts = NeighbourOptions {
                periodic: *periodic,
                ..NeighbourOptions::default()
            };
            let one = neighbours(pos, mass, &opts).unwrap();
            let n = pos.len();
            // Equal slabs on 2 and 3 ranks, and 3 ranks of which the middle
            // one holds no particle.
            for (ranks, empty_middle) in [(2, false), (3, false), (3, true)] {
                let out = ThreadsMdl::run(ranks, |mdl| {
                    let r = mdl.rank().0;
                    let (a, b) = if empty_middle {
                        [(0, n / 2), (n / 2, n / 2), (n / 2, n)][r]
                    } else {
                        (r * n / ranks, (r + 1) * n / ranks)
                    };
                    let res = neighbours_collective(mdl, &pos[a..b], &mass[a..b], &opts).unwrap();
                    (a, res)
                });
                let mut requests = 0;
                for (a, res) in &out {
                    requests += res.cache.requests;
                    for (i, (&h, &rho)) in res.h.iter().zip(&res.rho).enumerate() {
                        let g = a + i;
                        assert_eq!(
                            h.to_bits(),
                            one.h[g].to_bits(),
                            "{name} {ranks} ranks: h of {g}"
                        );
                        assert_eq!(rho.to_bits(), one.rho[g].to_bits(), "{name}: rho of {g}");
                        assert_eq!(res.of(i), one.of(g), "{name}: neighbours of {g}");
                    }
                    assert_eq!(res.rank_offsets.len(), ranks + 1);
                    // locate() maps a global id back to its rank and index.
                    if let Some(first) = res.offsets.get(1).map(|_| res.of(0)) {
                        for nb in first {
                            let (rk, li) = res.locate(nb.id);
                            assert_eq!(res.rank_offsets[rk.0] + li as u64, nb.id);
                            assert!(li < out[rk.0].1.h.len());
                        }
                    }
                }
                // The slabs' neighbours across the cuts were read remotely.
                assert!(requests > 0, "{name}: no remote reads on {ranks} ranks");
                eprintln!(
                    "{name} on {ranks} ranks (empty middle rank: {empty_middle}): identical \
                     bits, {requests} remote reads"
                );
            }
        }
    }

    /// rayon pools of 1 and 3 threads give the same bits.
    #[test]
    fn thread_count_does_not_change_the_bits() {
        let p = plummer(20_000, 1.0, 1.0, 0.0, 51);
        let u = uniform_cube(20_000, 1.0, 0.0, 1.0, 0.0, 52);
        for (pos, mass, periodic) in [(&p.pos, &p.mass, None), (&u.pos, &u.mass, Some([1.0; 3]))] {
            let opts = NeighbourOptions {
                periodic,
                ..NeighbourOptions::default()
            };
            let run = |threads| {
                benzine_mdl::on_threads(threads, || neighbours(pos, mass, &opts).unwrap())
            };
            let (a, b) = (run(1), run(3));
            assert_eq!(a, b);
        }
    }

    #[test]
    fn bad_input_is_an_error_naming_the_particle_or_option() {
        let u = uniform_cube(100, 1.0, 0.0, 1.0, 0.0, 61);
        let opts = NeighbourOptions::default();
        let mut pos = u.pos.clone();
        pos[17][2] = f64::NAN;
        let e = neighbours(&pos, &u.mass, &opts).unwrap_err();
        assert!(matches!(
            e,
            TreeError::NonFinite {
                index: 17,
                field: "position z",
                ..
            }
        ));
        let mut mass = u.mass.clone();
        mass[5] = 0.0;
        let e = neighbours(&u.pos, &mass, &opts).unwrap_err();
        assert!(matches!(e, TreeError::NonPositiveMass { index: 5, .. }));
        let e = neighbours(&u.pos, &u.mass[..99], &opts).unwrap_err();
        assert!(matches!(e, TreeError::LengthMismatch { field: "mass", .. }));
        let bad = |o: NeighbourOptions| neighbours(&u.pos, &u.mass, &o).unwrap_err();
        for (o, name) in [
            (
                NeighbourOptions {
                    n_smooth: 0,
                    ..opts
                },
                "n_smooth",
            ),
            (
                NeighbourOptions {
                    n_smooth: 1,
                    ..opts
                },
                "n_smooth",
            ),
            (
                NeighbourOptions {
                    n_smooth: 101,
                    ..opts
                },
                "n_smooth",
            ),
            (
                NeighbourOptions {
                    periodic: Some([1.0, -1.0, 1.0]),
                    ..opts
                },
                "periodic",
            ),
            (
                NeighbourOptions {
                    periodic: Some([f64::NAN; 3]),
                    ..opts
                },
                "periodic",
            ),
            (
                NeighbourOptions {
                    n_bucket: 0,
                    ..opts
                },
                "n_bucket",
            ),
        ] {
            let e = bad(o);
            assert!(
                matches!(&e, TreeError::BadOption { name: n, .. } if *n == name),
                "{o:?}: {e}"
            );
        }
        // n_smooth = N is allowed: every particle is everyone's neighbour.
        let all = neighbours(
            &u.pos,
            &u.mass,
            &NeighbourOptions {
                n_smooth: 100,
                ..opts
            },
        )
        .unwrap();
        assert_eq!(all.of(3).len(), 100);
        // Periodic: 100 particles in a unit box hold about 52 within L/2
        // of each other; 80 cannot fit.
        let e = bad(NeighbourOptions {
            periodic: Some([1.0; 3]),
            n_smooth: 80,
            ..opts
        });
        assert!(
            e.to_string().contains("n_smooth") && e.to_string().contains("particle"),
            "{e}"
        );
        // 40 particles on one spot: h would be 0.
        let mut pos = u.pos.clone();
        for x in &mut pos[..40] {
            *x = [0.25; 3];
        }
        let e = bad_pos(&pos, &u.mass, &opts);
        assert!(e.to_string().contains("smoothing length would be 0"), "{e}");
        // Bad input on one rank: that rank names it, the others say so.
        let out = ThreadsMdl::run(2, |mdl| {
            let mut pos = u.pos.clone();
            if mdl.rank().0 == 1 {
                pos[3][0] = f64::INFINITY;
            }
            neighbours_collective(mdl, &pos, &u.mass, &opts).unwrap_err()
        });
        assert_eq!(out[0], TreeError::OtherRank);
        assert!(matches!(out[1], TreeError::NonFinite { index: 3, .. }));
        // A search failure on one rank ends every rank too.
        let out = ThreadsMdl::run(2, |mdl| {
            let mut pos = u.pos.clone();
            if mdl.rank().0 == 0 {
                for x in &mut pos[..40] {
                    *x = [0.25; 3];
                }
            }
            neighbours_collective(mdl, &pos, &u.mass, &opts).unwrap_err()
        });
        assert!(matches!(
            out[0],
            TreeError::BadOption {
                name: "n_smooth",
                ..
            }
        ));
        assert_eq!(out[1], TreeError::OtherRank);
    }

    fn bad_pos(pos: &[[f64; 3]], mass: &[f64], opts: &NeighbourOptions) -> TreeError {
        neighbours(pos, mass, opts).unwrap_err()
    }

    /// The self term's share of the density of Poisson-like particles
    /// with the M4 kernel (see [`uniform_box_density_has_the_expected_mean`]):
    /// `E[rho] = (N - 1) m / V (1 + 32 / (3 (k - 2)))`.
    fn self_term_bias(k: usize) -> f64 {
        1.0 + 32.0 / (3.0 * (k as f64 - 2.0))
    }

    /// The mean density of random particles in a periodic box.
    ///
    /// The estimator is biased for a random (Poisson, or binomial at fixed
    /// N) distribution, and the bias is known exactly. Given the distance
    /// `R = 2h` to the n_smooth-th neighbour (the (k-1)-th *other*
    /// particle, k = n_smooth), the k-2 others nearer than it are
    /// independent and uniform in the ball of radius R, where W integrates
    /// to 1, and the k-th one sits at q = 2 with W = 0. So
    /// `E[rho | R] = m W(0, h) + (k - 2) m / V_R` with `V_R = 4/3 pi R^3`
    /// and `m W(0, h) = 8 m / (pi R^3) = (32/3) m / V_R`. Over R,
    /// `V_R / V` is Beta(k - 1, N - k + 1)-distributed, so
    /// `E[1 / V_R] = (N - 1) / ((k - 2) V)` and
    /// `E[rho] = (N - 1) m / V (1 + 32 / (3 (k - 2)))`: 1.356 N m / V at
    /// k = 32. The particle's own mass is a 36 percent excess at 32
    /// neighbours (it falls as 1 / n_smooth; on a glass or lattice, where
    /// neighbours are not random, the mean is close to N m / V). Without
    /// the self term the estimator is unbiased: `(N - 1) m / V`.
    #[test]
    fn uniform_box_density_has_the_expected_mean() {
        let n = 20_000;
        let u = uniform_cube(n, 1.0, 0.0, 1.0, 0.0, 71);
        for k in [32, 64] {
            let opts = NeighbourOptions {
                n_smooth: k,
                periodic: Some([1.0; 3]),
                ..NeighbourOptions::default()
            };
            let r = neighbours(&u.pos, &u.mass, &opts).unwrap();
            let mean_density = n as f64 * u.mass[0] / 1.0;
            let m = u.mass[0];
            let mean = r.rho.iter().sum::<f64>() / n as f64;
            let no_self = r
                .rho
                .iter()
                .zip(&r.h)
                .map(|(rho, &h)| rho - m * Kernel::CubicSpline.w(0.0, h))
                .sum::<f64>()
                / n as f64;
            let sd = (r.rho.iter().map(|x| (x - mean).powi(2)).sum::<f64>() / n as f64).sqrt();
            let expected = (n as f64 - 1.0) / n as f64 * self_term_bias(k);
            eprintln!(
                "k {k}: mean rho {:.4} N m/V (expected {expected:.4}), without self {:.4}, \
                 per-particle scatter {:.3}",
                mean / mean_density,
                no_self / mean_density,
                sd / mean
            );
            // The standard error of the mean is the scatter over sqrt(N)
            // (~0.2 / 141 = 1.4e-3, more for the neighbours the particles
            // share): 1 percent is several of it.
            assert!((mean / mean_density / expected - 1.0).abs() < 0.01);
            assert!((no_self / mean_density - 1.0).abs() < 0.01);
        }
    }

    /// A Plummer sphere's density against the analytic profile in radial
    /// bins. Three effects set how close the bin means must be, each
    /// bounded here:
    /// - the self term's known excess (see
    ///   [`uniform_box_density_has_the_expected_mean`]), divided out;
    /// - noise: the sample's own shell count fluctuates as
    ///   `1 / sqrt(N_bin)`, and the estimator's per-particle scatter `sd`
    ///   averages over about `N_bin / n_smooth` independent kernels, so the
    ///   standard error is `sqrt((1 + n_smooth sd^2) / N_bin)`; 3 of it;
    /// - smoothing: `<rho> = rho + (1/6) (int r^2 W dV) lap(rho)`, with
    ///   `int r^2 W dV = 0.9 h^2` for M4, so `0.15 h^2 |lap(rho) / rho|`,
    ///   and `lap(rho) / rho = 35 x^2 / u^2 - 15 / u` (`u = 1 + x^2`) for
    ///   Plummer (x = r / a).
    ///
    /// The per-particle scatter is not `1 / sqrt(n_smooth)` = 0.18: that is
    /// the scatter of `1 / V_R` alone; the kernel's weight is concentrated
    /// on the nearest few neighbours, which adds their sampling noise
    /// (0.30 at 32). The same estimator on a uniform random box is the
    /// reference: every bin's scatter must match it to 15 percent.
    #[test]
    fn plummer_density_follows_the_profile() {
        let n = 100_000;
        let a = 1.0;
        let p = plummer(n, 1.0, a, 0.0, 81);
        let k = DEFAULT_N_SMOOTH;
        let r = neighbours(&p.pos, &p.mass, &NeighbourOptions::default()).unwrap();
        // The reference scatter: a uniform random periodic box.
        let u = uniform_cube(20_000, 1.0, 0.0, 1.0, 0.0, 82);
        let ru = neighbours(
            &u.pos,
            &u.mass,
            &NeighbourOptions {
                periodic: Some([1.0; 3]),
                ..NeighbourOptions::default()
            },
        )
        .unwrap();
        let mu = ru.rho.iter().sum::<f64>() / u.len() as f64;
        let sd_uniform =
            (ru.rho.iter().map(|x| (x / mu - 1.0).powi(2)).sum::<f64>() / u.len() as f64).sqrt();
        // plummer() resamples radii beyond 10 a, so its particles follow
        // the profile normalised to the mass within 10 a.
        let inside = 1000.0 / 101f64.powf(1.5);
        let rho_true = |x: f64| {
            3.0 / (4.0 * std::f64::consts::PI * a.powi(3)) * (1.0 + x * x / (a * a)).powf(-2.5)
                / inside
        };
        let bins = 8;
        let (r_lo, r_hi) = (0.2f64, 4.0f64);
        let mut sum = vec![0.0; bins];
        let mut sum2 = vec![0.0; bins];
        let mut h2 = vec![0.0; bins];
        let mut count = vec![0usize; bins];
        for i in 0..n {
            let x = p.pos[i];
            let rad = (x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt();
            if !(r_lo..r_hi).contains(&rad) {
                continue;
            }
            let b = ((rad / r_lo).ln() / (r_hi / r_lo).ln() * bins as f64) as usize;
            let ratio = r.rho[i] / rho_true(rad) / self_term_bias(k);
            sum[b] += ratio;
            sum2[b] += ratio * ratio;
            h2[b] += r.h[i] * r.h[i];
            count[b] += 1;
        }
        for b in 0..bins {
            let c = count[b] as f64;
            let mean = sum[b] / c;
            let sd = (sum2[b] / c - mean * mean).sqrt() / mean;
            let (x0, x1) = (
                r_lo * (r_hi / r_lo).powf(b as f64 / bins as f64),
                r_lo * (r_hi / r_lo).powf((b + 1) as f64 / bins as f64),
            );
            // The largest |lap(rho) / rho| over the bin.
            let lap = (0..=20)
                .map(|s| {
                    let x = x0 + (x1 - x0) * s as f64 / 20.0;
                    let u = 1.0 + x * x;
                    (35.0 * x * x / (u * u) - 15.0 / u).abs()
                })
                .fold(0.0, f64::max);
            let noise = ((1.0 + k as f64 * sd * sd) / c).sqrt();
            let smoothing = 0.15 * h2[b] / c * lap;
            let tol = 3.0 * noise + smoothing;
            eprintln!(
                "r/a {x0:.3}-{x1:.3}: {} particles, <rho / rho_Plummer> {mean:.4} \
                 (self term divided out; tolerance {tol:.4}: noise {noise:.4}, smoothing \
                 {smoothing:.4}), scatter {sd:.3} (uniform box {sd_uniform:.3})",
                count[b]
            );
            assert!(
                (mean - 1.0).abs() < tol,
                "bin {b}: {mean} off by more than {tol}"
            );
            assert!(
                (sd / sd_uniform - 1.0).abs() < 0.15,
                "bin {b}: scatter {sd} against {sd_uniform}"
            );
        }
    }
}
