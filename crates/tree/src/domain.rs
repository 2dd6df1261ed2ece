//! Orthogonal recursive bisection (ORB) of the particles over ranks: the
//! domain tree, GASOLINE's processor-set tree (PST).
//!
//! The ranks `0..P` are arranged in a balanced binary tree: a node owns the
//! ranks `lo..hi` and, when it owns more than one, splits them into
//! `lo..lo + n/2` (left) and `lo + n/2..hi` (right), `n = hi - lo`. Each
//! internal node cuts its box with one plane normal to the box's longest
//! axis, placed so that the left child holds the fraction `(n/2) / n` of the
//! node's *work*; each leaf is one rank's domain. This is the decomposition
//! of PKDGRAV and GASOLINE (Stadel 2001, ch. 2; Wadsley, Stadel & Quinn
//! 2004, sec. 2), with work the interaction count of the last force
//! calculation ([`Particles::work`]) rather than the particle count.
//!
//! # The cut of one node
//!
//! Along the cut axis let `W(c)` be the summed weight of the node's
//! particles with coordinate `< c`, where a particle's weight is its work
//! if it is *active* (rung `>=` [`OrbOptions::active_rung`]) and zero
//! otherwise, and `N(c)` the number of the node's particles (active or not)
//! below `c`. Both are non-decreasing step functions. With `f = (n/2) / n`:
//!
//! 1. **Work.** A bracketed root find for `W(c) = f W_node`: regula falsi,
//!    falling back to bisection whenever a step fails to halve the bracket,
//!    and after every step the bracket is shrunk to the extreme weighted
//!    coordinates inside it. It ends when the bracket holds one distinct
//!    weighted coordinate (the jump of `W` across the target), or earlier
//!    once `|W(c) - f W_node| <= tolerance * W_node / n`. The best
//!    attainable error `e` fixes the *band* `max(e, tolerance * W_node / n)`
//!    of acceptable work errors. With the default tolerance 0 the cuts in
//!    the band are exactly the interval between two consecutive active
//!    particles that balances the work best (to one particle's weight).
//! 2. **Memory.** Inside the band, a second root find (bisection, or regula
//!    falsi on `N` once both ends of the bracket lie in the band) places the
//!    cut where `N(c)` comes closest to `f N_node`: inactive particles,
//!    which carry no work, are balanced by count as far as the work balance
//!    leaves room. It searches for the change of the predicate "the work
//!    is below the band, or in it with the count below target", which is
//!    monotone in `c` because `W` and `N` are, so it is a plain bracketed
//!    search too, started from the candidates the work phase evaluated.
//!
//! The chosen cut is one of the evaluated candidates, so the balance it
//! reaches is exactly the one measured. All internal nodes of one depth are
//! searched together: each iteration is one `Sum` all-reduce (W and N at the
//! candidates) and one `Min` all-reduce (extreme coordinates in the two
//! halves of each bracket), so a decomposition costs
//! `O(levels * iterations)` collectives, independent of the number of
//! nodes. Locally each node's particles are sorted once per level along its
//! axis, and a candidate costs a binary search.
//!
//! Nodes without particles are cut at the rank fraction of their box; nodes
//! whose weight is zero (no active particle, or zero work) are balanced by
//! count alone. Particles all at one point cannot be separated by a plane:
//! they all go to one side.
//!
//! # Invariants
//!
//! - The tree is the same, bit for bit, on every rank: every decision is
//!   taken from all-reduced values, folded in rank order.
//! - Nodes are stored in depth-first preorder: the root is node 0, the
//!   left child of internal node `i` is `i + 1`, its right child is
//!   `i + 2 * n_left` (`n_left` the left child's rank count), every parent
//!   precedes its children, and leaves appear in rank order. Walking the
//!   indices backwards therefore visits children before parents (the order
//!   in which moments are accumulated upwards).
//! - Cut convention: at a node with box `[lo, hi]` along the cut axis, a
//!   point goes left iff `clamp(x, lo, hi) < split_pos`. Points outside
//!   the root box are therefore treated as on its nearest face, every point
//!   has exactly one leaf ([`DomainTree::rank_of_point`]), and a point
//!   inside the root box lies in the closed box of its leaf.
//! - Leaf boxes tile the root box: they are disjoint up to shared faces and
//!   their volumes sum to the root's.
//! - After [`decompose`] every particle lives on the rank whose leaf holds
//!   it; the store is ordered by source rank, then source order.
//!
//! # References
//!
//! - J. G. Stadel, *Cycles in the Sky: Design, Implementation and
//!   Applications of PKDGRAV*, PhD thesis, University of Washington (2001).
//! - J. W. Wadsley, J. Stadel & T. Quinn, *Gasoline: a flexible, parallel
//!   implementation of TreeSPH*, New Astronomy 9, 137 (2004).
//!
//! # Example
//!
//! ```
//! use benzine_mdl::{Mdl, threads::ThreadsMdl};
//! use benzine_particles::plummer::plummer;
//! use benzine_tree::domain::{decompose, OrbOptions};
//!
//! let all = plummer(2000, 1.0, 1.0, 0.01, 7);
//! let counts = ThreadsMdl::run(3, |mdl| {
//!     // Everything starts on rank 0.
//!     let mut local = if mdl.rank().0 == 0 { all.clone() } else { Default::default() };
//!     let tree = decompose(mdl, &mut local, &OrbOptions::default()).unwrap();
//!     assert!(local.pos.iter().all(|&x| tree.rank_of_point(x) == mdl.rank()));
//!     local.len()
//! });
//! assert_eq!(counts.iter().sum::<usize>(), 2000);
//! ```

use benzine_mdl::{Mdl, Rank, ReduceOp};
use benzine_particles::{GasFields, ParticleRecord, Particles, Rung};
use bytemuck::{Pod, Zeroable};

/// An axis-aligned box, closed: it holds `x` with `lo <= x <= hi` on every
/// axis. Code length, in the frame of the positions (comoving in
/// cosmological runs). A box with `lo > hi` on some axis is empty.
#[derive(Clone, Copy, Debug, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Aabb {
    /// Lower corner.
    pub lo: [f64; 3],
    /// Upper corner.
    pub hi: [f64; 3],
}

impl Aabb {
    /// The empty box (`lo = +inf`, `hi = -inf`), the identity of
    /// [`Aabb::union`] and [`Aabb::extend`].
    pub const EMPTY: Aabb = Aabb {
        lo: [f64::INFINITY; 3],
        hi: [f64::NEG_INFINITY; 3],
    };

    /// The box with corners `lo` and `hi`.
    pub const fn new(lo: [f64; 3], hi: [f64; 3]) -> Aabb {
        Aabb { lo, hi }
    }

    /// The smallest box holding every point of `points` (empty if none).
    pub fn from_points(points: &[[f64; 3]]) -> Aabb {
        let mut b = Aabb::EMPTY;
        for &x in points {
            b.extend(x);
        }
        b
    }

    /// Whether the box holds no point.
    pub fn is_empty(&self) -> bool {
        // Written so that a NaN corner also counts as empty.
        (0..3).any(|d| self.lo[d] > self.hi[d] || self.lo[d].is_nan() || self.hi[d].is_nan())
    }

    /// Grow the box to hold `x`.
    pub fn extend(&mut self, x: [f64; 3]) {
        for (d, v) in x.into_iter().enumerate() {
            self.lo[d] = self.lo[d].min(v);
            self.hi[d] = self.hi[d].max(v);
        }
    }

    /// The smallest box holding both boxes.
    pub fn union(&self, other: &Aabb) -> Aabb {
        let mut b = *self;
        for d in 0..3 {
            b.lo[d] = b.lo[d].min(other.lo[d]);
            b.hi[d] = b.hi[d].max(other.hi[d]);
        }
        b
    }

    /// The overlap of both boxes (empty if they do not meet).
    pub fn intersection(&self, other: &Aabb) -> Aabb {
        let mut b = *self;
        for d in 0..3 {
            b.lo[d] = b.lo[d].max(other.lo[d]);
            b.hi[d] = b.hi[d].min(other.hi[d]);
        }
        b
    }

    /// Whether `x` lies in the closed box.
    pub fn contains(&self, x: [f64; 3]) -> bool {
        (0..3).all(|d| self.lo[d] <= x[d] && x[d] <= self.hi[d])
    }

    /// Whether `other` lies inside this box (faces may touch).
    pub fn contains_box(&self, other: &Aabb) -> bool {
        (0..3).all(|d| self.lo[d] <= other.lo[d] && other.hi[d] <= self.hi[d])
    }

    /// `hi - lo` per axis (zero on axes where the box is empty).
    pub fn extent(&self) -> [f64; 3] {
        [0, 1, 2].map(|d| {
            if self.lo[d] <= self.hi[d] {
                self.hi[d] - self.lo[d]
            } else {
                0.0
            }
        })
    }

    /// The centre `(lo + hi) / 2`.
    pub fn center(&self) -> [f64; 3] {
        [0, 1, 2].map(|d| 0.5 * self.lo[d] + 0.5 * self.hi[d])
    }

    /// The axis of largest extent; ties go to the lowest axis, so a cube
    /// (or a point) is cut along x.
    pub fn longest_axis(&self) -> usize {
        let e = self.extent();
        let mut axis = 0;
        for d in 1..3 {
            if e[d] > e[axis] {
                axis = d;
            }
        }
        axis
    }

    /// The volume, code length^3 (zero if empty).
    pub fn volume(&self) -> f64 {
        if self.is_empty() {
            return 0.0;
        }
        let e = self.extent();
        e[0] * e[1] * e[2]
    }

    /// The point of the box nearest to `x` (the box must not be empty).
    pub fn clamp(&self, x: [f64; 3]) -> [f64; 3] {
        [0, 1, 2].map(|d| clamp(x[d], self.lo[d], self.hi[d]))
    }

    /// The two halves of the box cut by the plane `x[axis] = pos`: the
    /// lower one with `hi[axis] = pos`, the upper with `lo[axis] = pos`.
    pub fn split(&self, axis: usize, pos: f64) -> (Aabb, Aabb) {
        let mut lower = *self;
        let mut upper = *self;
        lower.hi[axis] = pos;
        upper.lo[axis] = pos;
        (lower, upper)
    }
}

/// `x` clamped to `[lo, hi]` (`lo <= hi`); NaN stays NaN. Unlike
/// `f64::clamp` this never panics.
#[inline]
fn clamp(x: f64, lo: f64, hi: f64) -> f64 {
    if x < lo {
        lo
    } else if x > hi {
        hi
    } else {
        x
    }
}

/// One node of the domain tree: a set of ranks and the box they share.
#[derive(Clone, Debug, PartialEq)]
pub struct DomainNode {
    /// The ranks `ranks[0]..ranks[1]` under this node (a leaf has one).
    pub ranks: [u32; 2],
    /// The node's box, code length. The root's is the decomposition's
    /// bounds; a child's is its parent's box on its side of the cut.
    pub bounds: Aabb,
    /// The axis of the cut (0 = x, 1 = y, 2 = z); 0 for a leaf.
    pub split_axis: usize,
    /// The cut's coordinate along `split_axis`, code length, within the
    /// node's box; 0 for a leaf. A point goes left iff its coordinate,
    /// clamped to the box, is `< split_pos`.
    pub split_pos: f64,
    /// The left and right child (node indices); `None` for a leaf.
    pub children: Option<[u32; 2]>,
    /// The parent's index; `None` for the root.
    pub parent: Option<u32>,
    /// Depth below the root (root 0).
    pub depth: u32,
    /// The summed active work of the node's particles when it was
    /// decomposed (interactions; inactive particles count zero).
    pub work: f64,
    /// The number of particles in the node when it was decomposed.
    pub count: u64,
}

impl DomainNode {
    /// Whether the node is a leaf (one rank's domain).
    pub fn is_leaf(&self) -> bool {
        self.children.is_none()
    }

    /// The number of ranks under the node.
    pub fn num_ranks(&self) -> usize {
        (self.ranks[1] - self.ranks[0]) as usize
    }
}

/// Diagnostics of one [`decompose`] call (the same on every rank).
#[derive(Clone, Debug, Default, PartialEq, Eq)]
pub struct DecomposeStats {
    /// Root-find iterations per level of internal nodes, root first (the
    /// largest count over the level's nodes; each iteration is two
    /// all-reduces).
    pub iterations: Vec<u32>,
    /// Particles that changed rank, summed over ranks.
    pub moved: u64,
}

/// The domain tree: a balanced binary tree of rank sets whose leaves are
/// the ranks' domains. Nodes are in depth-first preorder (see the module
/// docs); `nodes[0]` is the root.
#[derive(Clone, Debug, PartialEq)]
pub struct DomainTree {
    /// The nodes, preorder; `2 P - 1` of them for `P` ranks.
    pub nodes: Vec<DomainNode>,
    /// What the decomposition that built the tree did.
    pub stats: DecomposeStats,
}

impl DomainTree {
    /// The tree's shape for `p` ranks: every node with the box `bounds`
    /// and no cut yet.
    fn shape(p: usize, bounds: Aabb) -> DomainTree {
        assert!(p >= 1, "a domain tree needs at least one rank");
        fn build(
            nodes: &mut Vec<DomainNode>,
            lo: u32,
            hi: u32,
            parent: Option<u32>,
            depth: u32,
            b: Aabb,
        ) -> u32 {
            let idx = nodes.len() as u32;
            nodes.push(DomainNode {
                ranks: [lo, hi],
                bounds: b,
                split_axis: 0,
                split_pos: 0.0,
                children: None,
                parent,
                depth,
                work: 0.0,
                count: 0,
            });
            if hi - lo > 1 {
                let mid = lo + (hi - lo) / 2;
                let l = build(nodes, lo, mid, Some(idx), depth + 1, b);
                let r = build(nodes, mid, hi, Some(idx), depth + 1, b);
                nodes[idx as usize].children = Some([l, r]);
            }
            idx
        }
        let mut nodes = Vec::with_capacity(2 * p - 1);
        build(&mut nodes, 0, p as u32, None, 0, bounds);
        DomainTree {
            nodes,
            stats: DecomposeStats::default(),
        }
    }

    /// A purely geometric tree for `p` ranks over `bounds`: each node's box
    /// is cut along its longest axis at its rank fraction, as if the work
    /// were uniform in space. Needs no particles (a starting point, or a
    /// reference in tests).
    pub fn uniform(p: usize, bounds: Aabb) -> DomainTree {
        let mut tree = DomainTree::shape(p, bounds);
        for i in 0..tree.nodes.len() {
            if let Some([l, r]) = tree.nodes[i].children {
                let node = &tree.nodes[i];
                let axis = node.bounds.longest_axis();
                let (lo, hi) = (node.bounds.lo[axis], node.bounds.hi[axis]);
                let f = tree.nodes[l as usize].num_ranks() as f64 / node.num_ranks() as f64;
                let pos = clamp(lo + f * (hi - lo), lo, hi);
                tree.set_cut(i, axis, pos, [l as usize, r as usize]);
            }
        }
        tree
    }

    fn set_cut(&mut self, i: usize, axis: usize, pos: f64, [l, r]: [usize; 2]) {
        let (lower, upper) = self.nodes[i].bounds.split(axis, pos);
        self.nodes[i].split_axis = axis;
        self.nodes[i].split_pos = pos;
        self.nodes[l].bounds = lower;
        self.nodes[r].bounds = upper;
    }

    /// The root's index (0).
    pub fn root(&self) -> usize {
        0
    }

    /// The number of nodes (`2 P - 1`).
    pub fn len(&self) -> usize {
        self.nodes.len()
    }

    /// Whether the tree has no node (never, for a tree built here).
    pub fn is_empty(&self) -> bool {
        self.nodes.is_empty()
    }

    /// The number of ranks `P`.
    pub fn num_ranks(&self) -> usize {
        self.nodes[0].num_ranks()
    }

    /// The number of levels (1 for one rank; `ceil(log2 P) + 1`).
    pub fn levels(&self) -> usize {
        self.nodes
            .iter()
            .map(|n| n.depth as usize + 1)
            .max()
            .unwrap_or(0)
    }

    /// The root box (the bounds the decomposition cut).
    pub fn root_bounds(&self) -> Aabb {
        self.nodes[0].bounds
    }

    /// The parent of node `i` (`None` for the root).
    pub fn parent(&self, i: usize) -> Option<usize> {
        self.nodes[i].parent.map(|p| p as usize)
    }

    /// The children of node `i` (`None` for a leaf).
    pub fn children(&self, i: usize) -> Option<[usize; 2]> {
        self.nodes[i]
            .children
            .map(|[l, r]| [l as usize, r as usize])
    }

    /// Whether node `i` is a leaf.
    pub fn is_leaf(&self, i: usize) -> bool {
        self.nodes[i].is_leaf()
    }

    /// The leaves in rank order (leaf `k` of the iteration is rank `k`'s).
    pub fn leaves(&self) -> impl Iterator<Item = usize> + '_ {
        (0..self.nodes.len()).filter(|&i| self.nodes[i].is_leaf())
    }

    /// Node indices with every child before its parent (reverse preorder),
    /// for accumulating per-node quantities upwards.
    pub fn bottom_up(&self) -> impl Iterator<Item = usize> + use<> {
        (0..self.nodes.len()).rev()
    }

    /// The nodes at depth `depth`, in index order.
    pub fn nodes_at_depth(&self, depth: usize) -> impl Iterator<Item = usize> + '_ {
        (0..self.nodes.len()).filter(move |&i| self.nodes[i].depth as usize == depth)
    }

    /// Node `i`'s ancestors from its parent up to the root.
    pub fn ancestors(&self, i: usize) -> impl Iterator<Item = usize> + '_ {
        std::iter::successors(self.parent(i), |&j| self.parent(j))
    }

    /// The leaf holding rank `r`'s domain. Panics if `r` is not a rank of
    /// the tree (a bug in the caller).
    pub fn leaf_of_rank(&self, r: Rank) -> usize {
        let r = r.0;
        assert!(
            r < self.num_ranks(),
            "leaf_of_rank: {r} is not below {}",
            self.num_ranks()
        );
        let mut i = 0;
        while let Some([l, right]) = self.nodes[i].children {
            i = if r < self.nodes[i].ranks[0] as usize + self.nodes[l as usize].num_ranks() {
                l as usize
            } else {
                right as usize
            };
        }
        i
    }

    /// The box of rank `r`'s domain, code length.
    pub fn domain_bounds(&self, r: Rank) -> Aabb {
        self.nodes[self.leaf_of_rank(r)].bounds
    }

    /// The leaf holding point `x` (descending the cuts; see the module docs
    /// for the convention on cuts and outside points; a NaN coordinate goes
    /// right).
    pub fn leaf_of_point(&self, x: [f64; 3]) -> usize {
        let mut i = 0;
        while let Some([l, r]) = self.nodes[i].children {
            i = if self.goes_left(i, x) { l } else { r } as usize;
        }
        i
    }

    /// The rank whose domain holds point `x`.
    pub fn rank_of_point(&self, x: [f64; 3]) -> Rank {
        Rank(self.nodes[self.leaf_of_point(x)].ranks[0] as usize)
    }

    #[inline]
    fn goes_left(&self, i: usize, x: [f64; 3]) -> bool {
        let n = &self.nodes[i];
        let a = n.split_axis;
        clamp(x[a], n.bounds.lo[a], n.bounds.hi[a]) < n.split_pos
    }
}

/// Options of [`decompose`]. Every rank must pass the same options.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct OrbOptions {
    /// The box to cut, code length (e.g. the periodic box). `None`: the
    /// bounding box of all particles of all ranks.
    pub bounds: Option<Aabb>,
    /// Particles with `rung >= active_rung` are active and carry their
    /// work; the rest are balanced by count only. `None`: all are active.
    pub active_rung: Option<Rung>,
    /// The most root-find iterations per cut (both phases together); the
    /// best cut found so far is taken if they run out.
    pub max_iterations: usize,
    /// The work error accepted at a cut, as a fraction of the mean work per
    /// rank under the node (dimensionless, `>= 0`). 0: balance to one
    /// particle's weight. A positive tolerance ends the work search sooner
    /// and gives the count balance more room.
    pub tolerance: f64,
}

impl Default for OrbOptions {
    fn default() -> OrbOptions {
        OrbOptions {
            bounds: None,
            active_rung: None,
            // Bisection alone halves the bracket per step; the shrink to the
            // extreme particles ends it once one coordinate is left, which
            // for doubles takes at most ~60 halvings of a sane box.
            max_iterations: 100,
            tolerance: 0.0,
        }
    }
}

impl OrbOptions {
    /// Check the options (the same check on every rank, no collective).
    pub fn validate(&self) -> Result<(), DomainError> {
        if !(self.tolerance >= 0.0 && self.tolerance.is_finite()) {
            return Err(DomainError::BadOption {
                name: "tolerance",
                value: self.tolerance.to_string(),
                reason: "must be finite and >= 0",
            });
        }
        if let Some(b) = self.bounds {
            let finite = b.lo.iter().chain(&b.hi).all(|v| v.is_finite());
            if !finite || (0..3).any(|d| b.lo[d] > b.hi[d]) {
                return Err(DomainError::BadBounds { lo: b.lo, hi: b.hi });
            }
        }
        Ok(())
    }
}

/// Errors of the domain decomposition. Every rank returns an error when any
/// rank finds one: the rank that found it names the particle, the others
/// return [`DomainError::OtherRank`].
#[derive(Debug, thiserror::Error, Clone, PartialEq)]
pub enum DomainError {
    /// A position is NaN or infinite.
    #[error("{rank}: particle {index} (id {id}): position {axis} is not finite ({value})")]
    NonFinitePosition {
        /// The rank holding the particle.
        rank: Rank,
        /// The particle's index in that rank's store.
        index: usize,
        /// Its id.
        id: u64,
        /// The axis ("x", "y" or "z").
        axis: &'static str,
        /// The offending value.
        value: f64,
    },
    /// A work weight is negative, NaN or infinite.
    #[error("{rank}: particle {index} (id {id}): work must be finite and >= 0, got {value}")]
    BadWork {
        /// The rank holding the particle.
        rank: Rank,
        /// The particle's index in that rank's store.
        index: usize,
        /// Its id.
        id: u64,
        /// The offending value.
        value: f64,
    },
    /// The store's arrays differ in length.
    #[error("{rank}: particle field {field} has {found} entries, expected {expected}")]
    LengthMismatch {
        /// The rank holding the store.
        rank: Rank,
        /// The field's name.
        field: &'static str,
        /// The number of positions.
        expected: usize,
        /// The field's length.
        found: usize,
    },
    /// The bounds given are not finite or have `lo > hi`.
    #[error("domain bounds lo {lo:?} hi {hi:?} must be finite with lo <= hi")]
    BadBounds {
        /// Lower corner given.
        lo: [f64; 3],
        /// Upper corner given.
        hi: [f64; 3],
    },
    /// An option is out of range.
    #[error("ORB option {name} = {value}: {reason}")]
    BadOption {
        /// The option's name.
        name: &'static str,
        /// Its value, printed.
        value: String,
        /// The valid range.
        reason: &'static str,
    },
    /// Another rank rejected its particles (its error says why).
    #[error("{rank} rejected its particles; see that rank's error")]
    OtherRank {
        /// The lowest rank that found an error.
        rank: Rank,
    },
}

fn check_particles(p: &Particles, rank: Rank) -> Result<(), DomainError> {
    let n = p.pos.len();
    for (field, len) in [
        ("id", p.id.len()),
        ("work", p.work.len()),
        ("rung", p.rung.len()),
    ] {
        if len != n {
            return Err(DomainError::LengthMismatch {
                rank,
                field,
                expected: n,
                found: len,
            });
        }
    }
    for i in 0..n {
        for (d, axis) in ["x", "y", "z"].into_iter().enumerate() {
            let value = p.pos[i][d];
            if !value.is_finite() {
                return Err(DomainError::NonFinitePosition {
                    rank,
                    index: i,
                    id: p.id[i],
                    axis,
                    value,
                });
            }
        }
        let value = p.work[i];
        if !(value.is_finite() && value >= 0.0) {
            return Err(DomainError::BadWork {
                rank,
                index: i,
                id: p.id[i],
                value,
            });
        }
    }
    Ok(())
}

/// The bounding box of every rank's positions (collective). No particle
/// anywhere gives the point box at the origin.
fn global_bounds<M: Mdl>(mdl: &M, pos: &[[f64; 3]]) -> Aabb {
    let b = Aabb::from_points(pos);
    // One Min reduction: the upper corner travels negated.
    let mut v = [b.lo[0], b.lo[1], b.lo[2], -b.hi[0], -b.hi[1], -b.hi[2]];
    mdl.all_reduce(&mut v, ReduceOp::Min);
    let b = Aabb::new([v[0], v[1], v[2]], [-v[3], -v[4], -v[5]]);
    if b.is_empty() {
        Aabb::new([0.0; 3], [0.0; 3])
    } else {
        b
    }
}

/// One rank's particles of one node, sorted along the node's cut axis.
struct Line {
    /// Clamped coordinates of all the node's local particles, ascending.
    x: Vec<f64>,
    /// `cum_w[k]` = weight of the first `k` entries of `x` (length + 1).
    cum_w: Vec<f64>,
    /// Coordinates of the weighted (positive weight) particles, ascending.
    xw: Vec<f64>,
}

impl Line {
    fn new(members: &mut [(f64, u32)], weight: &[f64]) -> Line {
        // Ties in the coordinate are broken by store index so that the
        // prefix sums, and hence W's bits, do not depend on sort internals.
        members.sort_unstable_by(|a, b| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1)));
        let mut cum_w = Vec::with_capacity(members.len() + 1);
        let mut s = 0.0;
        cum_w.push(s);
        let mut xw = Vec::new();
        for &(x, i) in members.iter() {
            let w = weight[i as usize];
            s += w;
            cum_w.push(s);
            if w > 0.0 {
                xw.push(x);
            }
        }
        Line {
            x: members.iter().map(|m| m.0).collect(),
            cum_w,
            xw,
        }
    }

    /// Local `W(c)` and `N(c)`.
    fn below(&self, c: f64) -> (f64, f64) {
        let k = self.x.partition_point(|&v| v < c);
        (self.cum_w[k], k as f64)
    }

    /// Smallest and largest entry of `list` in `[a, b)` (`+inf, -inf` if
    /// none).
    fn extremes(list: &[f64], a: f64, b: f64) -> (f64, f64) {
        let i = list.partition_point(|&v| v < a);
        let j = list.partition_point(|&v| v < b);
        if i < j {
            (list[i], list[j - 1])
        } else {
            (f64::INFINITY, f64::NEG_INFINITY)
        }
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Phase {
    Work,
    Count,
    Done,
}

/// The root find of one node's cut (identical on every rank).
struct Search {
    t_w: f64,
    t_n: f64,
    tol_w: f64,
    band: f64,
    phase: Phase,
    /// Bracket `[a, b]` with the predicate true at `a`, false at `b`
    /// (Work: `W(a) < t_w < W(b)`), and the values there.
    a: f64,
    b: f64,
    wa: f64,
    wb: f64,
    na: f64,
    nb: f64,
    /// Every evaluated candidate `(c, W(c), N(c))`, in order.
    hist: Vec<[f64; 3]>,
    bisect_next: bool,
    iters: usize,
    max_iters: usize,
    cut: f64,
}

/// What the all-reduces returned for one node at one candidate.
struct Eval {
    w: f64,
    n: f64,
    /// Extremes of the searched set in `[a, m)` and `[m, b)`, if any.
    left: Option<(f64, f64)>,
    right: Option<(f64, f64)>,
}

fn extremes_of(min: f64, neg_max: f64) -> Option<(f64, f64)> {
    let max = -neg_max;
    (min <= max).then_some((min, max))
}

impl Search {
    /// Set up from the level's first reduction: totals, `W(hi)`, `N(hi)`
    /// and the extreme weighted coordinates.
    #[allow(clippy::too_many_arguments)]
    fn new(
        (lo, hi): (f64, f64),
        frac: f64,
        n_ranks: usize,
        (tot_w, tot_n): (f64, f64),
        (w_hi, n_hi): (f64, f64),
        weighted: Option<(f64, f64)>,
        opts: &OrbOptions,
    ) -> Search {
        let mut s = Search {
            t_w: tot_w * frac,
            t_n: tot_n * frac,
            tol_w: opts.tolerance * tot_w / n_ranks as f64,
            band: 0.0,
            phase: Phase::Work,
            a: lo,
            b: hi,
            wa: 0.0,
            wb: w_hi,
            na: 0.0,
            nb: n_hi,
            hist: vec![[lo, 0.0, 0.0], [hi, w_hi, n_hi]],
            bisect_next: false,
            iters: 0,
            max_iters: opts.max_iterations,
            cut: lo,
        };
        if tot_n == 0.0 {
            // Nothing to balance: cut at the rank fraction of the box, which
            // is where particles arriving later are most likely balanced.
            s.cut = clamp(lo + frac * (hi - lo), lo, hi);
            s.phase = Phase::Done;
            return s;
        }
        if tot_w == 0.0 {
            s.start_count();
            return s;
        }
        // W(lo) = 0 < t_w here.
        if s.t_w <= s.tol_w || (w_hi - s.t_w).abs() <= s.tol_w {
            s.band = s.tol_w;
            s.start_count();
            return s;
        }
        if w_hi < s.t_w {
            // Weight piled up at hi: nothing inside the box does better.
            s.band = s.tol_w.max(s.t_w - w_hi);
            s.start_count();
            return s;
        }
        if let Some((mn, mx)) = weighted {
            s.a = mn.max(lo);
            s.b = mx.next_up().min(hi);
            if mn == mx {
                s.end_work();
            }
        }
        if s.max_iters == 0 && s.phase == Phase::Work {
            // No iteration allowed: the best of lo and hi.
            s.end_work();
        }
        s
    }

    fn done(&self) -> bool {
        self.phase == Phase::Done
    }

    fn below_band(&self, w: f64) -> bool {
        w < self.t_w && self.t_w - w > self.band
    }

    fn above_band(&self, w: f64) -> bool {
        w > self.t_w && w - self.t_w > self.band
    }

    fn in_band(&self, w: f64) -> bool {
        !self.below_band(w) && !self.above_band(w)
    }

    /// The predicate both phases search: true left of the transition.
    fn go_right(&self, w: f64, n: f64) -> bool {
        self.below_band(w) || (self.in_band(w) && n < self.t_n)
    }

    /// The work bracket holds one jump of W: fix the band, search counts.
    fn end_work(&mut self) {
        let e = (self.t_w - self.wa).min(self.wb - self.t_w);
        self.band = self.tol_w.max(e);
        self.start_count();
    }

    fn start_count(&mut self) {
        self.phase = Phase::Count;
        self.bisect_next = false;
        let mut right: Option<[f64; 3]> = None;
        let mut left: Option<[f64; 3]> = None;
        for &h in &self.hist {
            if self.go_right(h[1], h[2]) {
                if right.is_none_or(|r| h[0] > r[0]) {
                    right = Some(h);
                }
            } else if left.is_none_or(|l| h[0] < l[0]) {
                left = Some(h);
            }
        }
        match (right, left) {
            (Some(r), Some(l)) if r[0] < l[0] && self.iters < self.max_iters => {
                [self.a, self.wa, self.na] = r;
                [self.b, self.wb, self.nb] = l;
            }
            _ => self.finish(),
        }
    }

    /// Take the best evaluated candidate: in the band if possible, then the
    /// count nearest its target; otherwise the work nearest its target.
    /// Ties go to the earliest candidate.
    fn finish(&mut self) {
        let mut best = self.hist[0];
        for &h in &self.hist[1..] {
            let (hb, bb) = (self.in_band(h[1]), self.in_band(best[1]));
            let better = if hb != bb {
                hb
            } else if hb {
                (h[2] - self.t_n).abs() < (best[2] - self.t_n).abs()
            } else {
                (h[1] - self.t_w).abs() < (best[1] - self.t_w).abs()
            };
            if better {
                best = h;
            }
        }
        self.cut = best[0];
        self.phase = Phase::Done;
    }

    /// The next candidate, strictly inside the bracket when it can be.
    fn candidate(&self) -> f64 {
        let mid = 0.5 * self.a + 0.5 * self.b;
        if self.bisect_next {
            return mid;
        }
        let (fa, fb, t) = match self.phase {
            Phase::Work => (self.wa, self.wb, self.t_w),
            _ if self.in_band(self.wa) && self.in_band(self.wb) => (self.na, self.nb, self.t_n),
            _ => return mid,
        };
        let m = self.a + (t - fa) / (fb - fa) * (self.b - self.a);
        if m > self.a && m < self.b { m } else { mid }
    }

    /// Take the reduced values at candidate `m`.
    fn update(&mut self, m: f64, e: Eval) {
        self.iters += 1;
        self.hist.push([m, e.w, e.n]);
        let width = self.b - self.a;
        let single;
        match self.phase {
            Phase::Work => {
                if (e.w - self.t_w).abs() <= self.tol_w {
                    self.band = self.tol_w;
                    self.start_count();
                    return;
                }
                if e.w < self.t_w {
                    (self.a, self.wa) = (m, e.w);
                    single = self.shrink(e.right);
                } else {
                    (self.b, self.wb) = (m, e.w);
                    single = self.shrink(e.left);
                }
                self.bisect_next = self.b - self.a > 0.5 * width;
                if single || self.iters >= self.max_iters {
                    self.end_work();
                }
            }
            Phase::Count => {
                if self.go_right(e.w, e.n) {
                    (self.a, self.wa, self.na) = (m, e.w, e.n);
                    single = self.shrink(e.right);
                } else {
                    (self.b, self.wb, self.nb) = (m, e.w, e.n);
                    single = self.shrink(e.left);
                }
                self.bisect_next = self.b - self.a > 0.5 * width;
                if single || self.iters >= self.max_iters {
                    self.finish();
                }
            }
            Phase::Done => {}
        }
    }

    /// Shrink the bracket to the extreme searched coordinates inside it
    /// (W and N are constant between them and the old ends). True when one
    /// coordinate is left, i.e. the transition is found; also true when
    /// the side is empty, which the monotone predicate rules out but which
    /// must not loop.
    fn shrink(&mut self, ext: Option<(f64, f64)>) -> bool {
        match ext {
            Some((mn, mx)) => {
                self.a = self.a.max(mn);
                self.b = self.b.min(mx.next_up());
                mn == mx
            }
            None => true,
        }
    }
}

/// Cut every internal node of one level; returns the iterations used.
fn cut_level<M: Mdl>(
    mdl: &M,
    tree: &mut DomainTree,
    level: &[usize],
    pos: &[[f64; 3]],
    weight: &[f64],
    node_of: &mut [u32],
    opts: &OrbOptions,
) -> u32 {
    let k = level.len();
    let mut slot = vec![usize::MAX; tree.nodes.len()];
    let mut axis = vec![0usize; k];
    let mut range = vec![(0.0, 0.0); k];
    for (s, &i) in level.iter().enumerate() {
        slot[i] = s;
        let b = tree.nodes[i].bounds;
        axis[s] = b.longest_axis();
        range[s] = (b.lo[axis[s]], b.hi[axis[s]]);
    }
    let mut members: Vec<Vec<(f64, u32)>> = vec![Vec::new(); k];
    for (i, x) in pos.iter().enumerate() {
        let s = slot[node_of[i] as usize];
        if s != usize::MAX {
            let (lo, hi) = range[s];
            members[s].push((clamp(x[axis[s]], lo, hi), i as u32));
        }
    }
    let lines: Vec<Line> = members.iter_mut().map(|m| Line::new(m, weight)).collect();

    // First reduction: totals, W and N at hi, extreme weighted coordinates.
    let mut sums = vec![0.0; 4 * k];
    let mut mins = vec![0.0; 2 * k];
    for (s, l) in lines.iter().enumerate() {
        let (w_hi, n_hi) = l.below(range[s].1);
        sums[4 * s..4 * s + 4].copy_from_slice(&[l.cum_w[l.x.len()], l.x.len() as f64, w_hi, n_hi]);
        let (mn, mx) = Line::extremes(&l.xw, f64::NEG_INFINITY, f64::INFINITY);
        mins[2 * s..2 * s + 2].copy_from_slice(&[mn, -mx]);
    }
    mdl.all_reduce(&mut sums, ReduceOp::Sum);
    mdl.all_reduce(&mut mins, ReduceOp::Min);
    let mut searches: Vec<Search> = (0..k)
        .map(|s| {
            let node = &tree.nodes[level[s]];
            let [l, _] = node.children.expect("level holds internal nodes");
            let n = node.num_ranks();
            let frac = tree.nodes[l as usize].num_ranks() as f64 / n as f64;
            Search::new(
                range[s],
                frac,
                n,
                (sums[4 * s], sums[4 * s + 1]),
                (sums[4 * s + 2], sums[4 * s + 3]),
                extremes_of(mins[2 * s], mins[2 * s + 1]),
                opts,
            )
        })
        .collect();

    let mut rounds = 0;
    loop {
        let live: Vec<usize> = (0..k).filter(|&s| !searches[s].done()).collect();
        if live.is_empty() {
            break;
        }
        rounds += 1;
        let cand: Vec<f64> = live.iter().map(|&s| searches[s].candidate()).collect();
        let mut sums = vec![0.0; 2 * live.len()];
        let mut mins = vec![0.0; 4 * live.len()];
        for (j, &s) in live.iter().enumerate() {
            let (l, srch, m) = (&lines[s], &searches[s], cand[j]);
            let (w, n) = l.below(m);
            let list = if srch.phase == Phase::Work {
                &l.xw
            } else {
                &l.x
            };
            let (lmin, lmax) = Line::extremes(list, srch.a, m);
            let (rmin, rmax) = Line::extremes(list, m, srch.b);
            sums[2 * j..2 * j + 2].copy_from_slice(&[w, n]);
            mins[4 * j..4 * j + 4].copy_from_slice(&[lmin, -lmax, rmin, -rmax]);
        }
        mdl.all_reduce(&mut sums, ReduceOp::Sum);
        mdl.all_reduce(&mut mins, ReduceOp::Min);
        for (j, &s) in live.iter().enumerate() {
            let e = Eval {
                w: sums[2 * j],
                n: sums[2 * j + 1],
                left: extremes_of(mins[4 * j], mins[4 * j + 1]),
                right: extremes_of(mins[4 * j + 2], mins[4 * j + 3]),
            };
            searches[s].update(cand[j], e);
        }
    }

    for (s, &i) in level.iter().enumerate() {
        let [l, r] = tree.children(i).expect("level holds internal nodes");
        tree.set_cut(i, axis[s], searches[s].cut, [l, r]);
    }
    for (i, x) in pos.iter().enumerate() {
        let node = node_of[i] as usize;
        if slot[node] != usize::MAX {
            let [l, r] = tree.children(node).expect("level holds internal nodes");
            node_of[i] = if tree.goes_left(node, *x) { l } else { r } as u32;
        }
    }
    rounds
}

/// Decompose the particles of all ranks by ORB and move each to the rank
/// whose domain holds it (collective; every rank gets the same tree).
///
/// `particles` is this rank's store; on return it holds this rank's
/// domain, ordered by source rank, then source order. Positions must be
/// finite and work finite and non-negative on every rank, or every rank
/// returns an error (this one naming the particle, others
/// [`DomainError::OtherRank`]) and nothing moves.
pub fn decompose<M: Mdl>(
    mdl: &M,
    particles: &mut Particles,
    opts: &OrbOptions,
) -> Result<DomainTree, DomainError> {
    opts.validate()?;
    let me = mdl.rank();
    let p = mdl.size();
    let local = check_particles(particles, me);
    let mut first_bad = [if local.is_err() {
        me.0 as u64
    } else {
        u64::MAX
    }];
    mdl.all_reduce(&mut first_bad, ReduceOp::Min);
    if first_bad[0] != u64::MAX {
        local?;
        return Err(DomainError::OtherRank {
            rank: Rank(first_bad[0] as usize),
        });
    }

    let root = match opts.bounds {
        Some(b) => b,
        None => global_bounds(mdl, &particles.pos),
    };
    let mut tree = DomainTree::shape(p, root);
    let n = particles.len();
    let weight: Vec<f64> = (0..n)
        .map(|i| match opts.active_rung {
            Some(r) if particles.rung[i] < r => 0.0,
            _ => particles.work[i],
        })
        .collect();
    let mut node_of = vec![0u32; n];
    let levels = tree.levels();
    for depth in 0..levels.saturating_sub(1) {
        let level: Vec<usize> = tree
            .nodes_at_depth(depth)
            .filter(|&i| !tree.is_leaf(i))
            .collect();
        let rounds = cut_level(
            mdl,
            &mut tree,
            &level,
            &particles.pos,
            &weight,
            &mut node_of,
            opts,
        );
        tree.stats.iterations.push(rounds);
    }

    // Per-node work and count, for diagnostics and balance reports.
    let dest: Vec<usize> = node_of
        .iter()
        .map(|&l| tree.nodes[l as usize].ranks[0] as usize)
        .collect();
    let mut per_rank = vec![0.0; 2 * p + 1];
    for i in 0..n {
        per_rank[2 * dest[i]] += weight[i];
        per_rank[2 * dest[i] + 1] += 1.0;
        if dest[i] != me.0 {
            per_rank[2 * p] += 1.0;
        }
    }
    mdl.all_reduce(&mut per_rank, ReduceOp::Sum);
    for leaf in tree.leaves().collect::<Vec<_>>() {
        let r = tree.nodes[leaf].ranks[0] as usize;
        tree.nodes[leaf].work = per_rank[2 * r];
        tree.nodes[leaf].count = per_rank[2 * r + 1] as u64;
    }
    for i in tree.bottom_up() {
        if let Some([l, r]) = tree.children(i) {
            tree.nodes[i].work = tree.nodes[l].work + tree.nodes[r].work;
            tree.nodes[i].count = tree.nodes[l].count + tree.nodes[r].count;
        }
    }
    tree.stats.moved = per_rank[2 * p] as u64;

    if tree.stats.moved > 0 {
        let mut had_gas = [u8::from(particles.gas.is_some())];
        mdl.all_reduce(&mut had_gas, ReduceOp::Max);
        let mut send: Vec<Vec<ParticleRecord>> = vec![Vec::new(); p];
        for (i, &r) in dest.iter().enumerate() {
            send[r].push(particles.record(i));
        }
        let recv = mdl.all_to_all_v(&send);
        drop(send);
        let mut out = Particles::with_capacity(recv.iter().map(Vec::len).sum());
        for rec in recv.iter().flatten() {
            out.push_record(rec);
        }
        // Keep gas fields on every rank once any rank has them, so that the
        // store's shape does not depend on which particles landed here.
        if had_gas[0] != 0 && out.gas.is_none() {
            out.gas = Some(zero_gas(out.len()));
        }
        *particles = out;
    }
    Ok(tree)
}

fn zero_gas(n: usize) -> GasFields {
    GasFields::with_len(n)
}

#[cfg(test)]
mod tests {
    use super::*;
    use benzine_mdl::threads::ThreadsMdl;
    use benzine_particles::Kind;
    use benzine_particles::plummer::plummer;
    use rand::{Rng, SeedableRng};
    use rand_pcg::Pcg64;

    const N: usize = 100_000;

    /// How the particles are spread over the ranks before decomposing.
    #[derive(Clone, Copy, Debug)]
    enum Start {
        /// Particle with id `i` on rank `i % P` (spatially random).
        RoundRobin,
        /// Everything on rank 0, the other ranks empty.
        AllOnZero,
    }

    fn initial(all: &Particles, p: usize, r: usize, start: Start) -> Particles {
        let keep: Vec<ParticleRecord> = (0..all.len())
            .filter(|&i| match start {
                Start::RoundRobin => all.id[i] as usize % p == r,
                Start::AllOnZero => r == 0,
            })
            .map(|i| all.record(i))
            .collect();
        Particles::from_records(&keep)
    }

    fn run(
        all: &Particles,
        p: usize,
        start: Start,
        opts: &OrbOptions,
    ) -> Vec<(DomainTree, Particles)> {
        ThreadsMdl::run(p, |mdl| {
            let mut local = initial(all, p, mdl.rank().0, start);
            let tree = decompose(mdl, &mut local, opts).expect("valid input");
            (tree, local)
        })
    }

    /// A Plummer sphere (G = M = a = 1) with work `f(r)` per particle.
    fn sphere(n: usize, seed: u64, work: impl Fn(f64) -> f64) -> Particles {
        let mut p = plummer(n, 1.0, 1.0, 0.01, seed);
        for i in 0..p.len() {
            let x = p.pos[i];
            p.work[i] = work((x[0] * x[0] + x[1] * x[1] + x[2] * x[2]).sqrt());
        }
        p
    }

    /// The weight each rank ended with (work of active particles), and the
    /// particle count, computed from the stores.
    fn loads(out: &[(DomainTree, Particles)], active: Option<Rung>) -> (Vec<f64>, Vec<f64>) {
        let w = out
            .iter()
            .map(|(_, p)| {
                (0..p.len())
                    .filter(|&i| active.is_none_or(|r| p.rung[i] >= r))
                    .map(|i| p.work[i])
                    .sum()
            })
            .collect();
        let n = out.iter().map(|(_, p)| p.len() as f64).collect();
        (w, n)
    }

    /// max |x_r - mean| / mean.
    fn imbalance(v: &[f64]) -> f64 {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max) / mean
    }

    fn max_abs_dev(v: &[f64]) -> f64 {
        let mean = v.iter().sum::<f64>() / v.len() as f64;
        v.iter().map(|x| (x - mean).abs()).fold(0.0, f64::max)
    }

    /// Everything that must hold whatever the weights: the same tree on
    /// every rank, every particle on exactly one rank with every field
    /// intact, leaf boxes tiling the root box, every particle in its rank's
    /// domain, and the tree's counts matching the stores.
    fn check_invariants(all: &Particles, out: &[(DomainTree, Particles)], root: Option<Aabb>) {
        let tree = &out[0].0;
        let p = out.len();
        assert_eq!(tree.num_ranks(), p);
        assert_eq!(tree.len(), 2 * p - 1);
        // Debug prints every f64 exactly (and tells -0 from 0), so equal
        // strings are equal bits.
        let reference = format!("{tree:?}");
        for (r, (t, _)) in out.iter().enumerate() {
            assert_eq!(
                format!("{t:?}"),
                reference,
                "rank {r}'s tree differs from rank 0's"
            );
        }

        // Ids: the union is the original set and nobody holds a duplicate
        // (the original ids are unique, so equal sorted lists mean both);
        // every field of every particle is unchanged, bit for bit.
        let mut before = all.to_records();
        before.sort_by_key(|r| r.id);
        let mut after: Vec<ParticleRecord> = out.iter().flat_map(|(_, s)| s.to_records()).collect();
        after.sort_by_key(|r| r.id);
        assert_eq!(after.len(), before.len(), "particles lost or duplicated");
        for (a, b) in after.iter().zip(&before) {
            assert_eq!(
                bytemuck::bytes_of(a),
                bytemuck::bytes_of(b),
                "particle id {} changed",
                b.id
            );
        }

        let expect_root = root.unwrap_or_else(|| Aabb::from_points(&all.pos));
        let rb = tree.root_bounds();
        assert_eq!(rb, expect_root);
        // Tiling: leaf boxes inside the root, pairwise overlapping in at
        // most a face, volumes summing to the root's (to rounding: each
        // volume is a product of three differences, a few ulps each).
        let vol = rb.volume();
        let leaves: Vec<usize> = tree.leaves().collect();
        assert_eq!(leaves.len(), p);
        let mut sum = 0.0;
        for (k, &i) in leaves.iter().enumerate() {
            let b = tree.nodes[i].bounds;
            assert!(rb.contains_box(&b), "leaf {i} outside the root box");
            sum += b.volume();
            for &j in &leaves[k + 1..] {
                let o = b.intersection(&tree.nodes[j].bounds).volume();
                assert!(o <= 1e-12 * vol, "leaves {i} and {j} overlap by {o}");
            }
        }
        assert!(
            (sum - vol).abs() <= 1e-12 * vol,
            "leaf volumes {sum} vs root {vol}"
        );

        for (r, (_, s)) in out.iter().enumerate() {
            let rank = Rank(r);
            let leaf = tree.leaf_of_rank(rank);
            assert_eq!(tree.nodes[leaf].ranks, [r as u32, r as u32 + 1]);
            assert_eq!(tree.nodes[leaf].count, s.len() as u64);
            let dom = tree.domain_bounds(rank);
            for &x in &s.pos {
                assert_eq!(
                    tree.rank_of_point(x),
                    rank,
                    "particle at {x:?} on the wrong rank"
                );
                assert!(
                    dom.contains(rb.clamp(x)),
                    "particle at {x:?} outside {rank}'s domain"
                );
            }
        }
    }

    /// Each cut balances to half a particle's weight (it takes the nearer
    /// side of the jump of W), and a leaf inherits at most every cut's
    /// error above it: |W_r - mean| <= (levels - 1) * w_max / 2. The slack
    /// covers rounding of the sums.
    fn assert_tight(w: &[f64], levels: usize, w_max: f64, what: &str) {
        let bound = (levels - 1) as f64 * 0.5 * w_max;
        let dev = max_abs_dev(w);
        let mean = w.iter().sum::<f64>() / w.len() as f64;
        assert!(
            dev <= bound + 1e-9 * mean,
            "{what}: deviation {dev} above {bound}"
        );
    }

    #[test]
    fn unit_and_density_weighted_work_balance_for_p_2_3_4_7() {
        let unit = sphere(N, 11, |_| 1.0);
        // A density proxy: work grows toward the centre, ~10x at r = 0.
        let dense = sphere(N, 12, |r| 1.0 + 1.0 / (r + 0.1));
        let opts = OrbOptions::default();
        for (k, p) in [2usize, 3, 4, 7].into_iter().enumerate() {
            let start = if k % 2 == 0 {
                Start::RoundRobin
            } else {
                Start::AllOnZero
            };
            for (name, all, w_max) in [("unit", &unit, 1.0), ("1+1/(r+0.1)", &dense, 11.0)] {
                let out = run(all, p, start, &opts);
                check_invariants(all, &out, None);
                let tree = &out[0].0;
                assert!(
                    tree.stats
                        .iterations
                        .iter()
                        .all(|&it| (it as usize) < opts.max_iterations),
                    "root find did not converge: {:?}",
                    tree.stats.iterations
                );
                let (w, n) = loads(&out, None);
                let imb = imbalance(&w);
                println!(
                    "P={p} {name:12} {start:?}: work imbalance {imb:.2e}, count imbalance {:.2e}, \
                     iterations {:?}, moved {}",
                    imbalance(&n),
                    tree.stats.iterations,
                    tree.stats.moved
                );
                // The brief's bound; the tight one below is what the method
                // promises.
                assert!(imb < 0.05, "P={p} {name}: work imbalance {imb}");
                assert_tight(&w, tree.levels(), w_max, name);
                // The tree's per-node work is what the stores hold.
                for (r, &w_r) in w.iter().enumerate() {
                    let leaf = &tree.nodes[tree.leaf_of_rank(Rank(r))];
                    assert!((leaf.work - w_r).abs() <= 1e-9 * w_r);
                }
            }
        }
    }

    #[test]
    fn given_bounds_and_outside_particles_are_clamped() {
        // The box cuts through the sphere: about 2/3 of the particles lie
        // outside [-1, 1]^3 and are decomposed as if on its nearest face.
        let all = sphere(20_000, 13, |_| 1.0);
        let b = Aabb::new([-1.0; 3], [1.0; 3]);
        let outside = all.pos.iter().filter(|&&x| !b.contains(x)).count();
        assert!(outside > 5_000);
        let opts = OrbOptions {
            bounds: Some(b),
            ..OrbOptions::default()
        };
        let out = run(&all, 5, Start::RoundRobin, &opts);
        check_invariants(&all, &out, Some(b));
        let (w, _) = loads(&out, None);
        println!("P=5 bounds [-1,1]^3: work imbalance {:.2e}", imbalance(&w));
        // Many clamped particles share a face coordinate, so a cut can only
        // split them as a block: the tight bound does not apply, the brief's
        // 5% does.
        assert!(imbalance(&w) < 0.05);
    }

    #[test]
    fn second_decomposition_moves_almost_nothing() {
        // The second decomposition sees the same particles, so the same
        // W(c) and N(c): with unit work every sum is an exact integer and
        // the root finds retrace their steps exactly (nothing moves, the
        // tree is the same); with real-valued work the sums are folded in
        // another order and may differ in the last bit, which can flip only
        // a tie at a cut, one particle per cut: at most P - 1 particles,
        // far below the 0.1% (100 particles) allowed.
        for (p, all) in [
            (4usize, sphere(N, 21, |r| 1.0 + 1.0 / (r + 0.1))),
            (3, sphere(N, 22, |_| 1.0)),
        ] {
            let opts = OrbOptions::default();
            let out = ThreadsMdl::run(p, |mdl| {
                let mut local = initial(&all, p, mdl.rank().0, Start::AllOnZero);
                let first = decompose(mdl, &mut local, &opts).unwrap();
                let ids_first = local.id.clone();
                let second = decompose(mdl, &mut local, &opts).unwrap();
                (first, second, ids_first, local)
            });
            let mut owner_first = vec![usize::MAX; all.len()];
            for (r, o) in out.iter().enumerate() {
                for &id in &o.2 {
                    owner_first[id as usize] = r;
                }
            }
            let mut moved = 0u64;
            for (r, o) in out.iter().enumerate() {
                moved +=
                    o.3.id
                        .iter()
                        .filter(|&&id| owner_first[id as usize] != r)
                        .count() as u64;
            }
            let second = &out[0].1;
            println!("P={p}: second decomposition moved {moved} particles");
            assert_eq!(
                second.stats.moved, moved,
                "the tree's count of moved particles"
            );
            assert!((moved as usize) < p && moved as usize <= all.len() / 1000);
            if p == 3 {
                assert_eq!(out[0].0.nodes, second.nodes, "unit work: the same tree");
                assert_eq!(moved, 0);
            }
            let both: Vec<(DomainTree, Particles)> = out.into_iter().map(|o| (o.1, o.3)).collect();
            check_invariants(&all, &both, None);
        }
    }

    #[test]
    fn active_work_and_memory_balance_with_half_inactive() {
        let active = Rung(3);
        let opts = OrbOptions {
            active_rung: Some(active),
            ..OrbOptions::default()
        };
        // Inactive particles get a huge work value: it must be ignored.
        let mut mixed = sphere(N, 31, |_| 1.0);
        for i in 0..mixed.len() {
            if mixed.id[i] % 2 == 0 {
                mixed.rung[i] = active;
            } else {
                mixed.work[i] = 1e6;
            }
        }
        // Realistic segregation: the inner half (short time steps) active,
        // the outer half inactive.
        let mut radial = sphere(N, 32, |r| 1.0 + 1.0 / (r + 0.1));
        let mut r2: Vec<f64> = radial
            .pos
            .iter()
            .map(|x| x[0] * x[0] + x[1] * x[1] + x[2] * x[2])
            .collect();
        let mut sorted = r2.clone();
        sorted.sort_by(f64::total_cmp);
        let median = sorted[N / 2];
        for (i, r2) in r2.iter_mut().enumerate() {
            if *r2 < median {
                radial.rung[i] = active;
            }
        }
        for (name, all, w_max, p, start) in [
            ("mixed", &mixed, 1.0, 4usize, Start::RoundRobin),
            ("mixed", &mixed, 1.0, 3, Start::AllOnZero),
            ("radial", &radial, 11.0, 4, Start::AllOnZero),
        ] {
            let out = run(all, p, start, &opts);
            check_invariants(all, &out, None);
            let (w, n) = loads(&out, Some(active));
            let (wi, ni) = (imbalance(&w), imbalance(&n));
            println!("P={p} {name}: active work imbalance {wi:.2e}, count imbalance {ni:.2e}");
            assert!(wi < 0.05, "{name}: active work imbalance {wi}");
            assert_tight(&w, out[0].0.levels(), w_max, name);
            // Counts: active and inactive particles are interleaved in
            // space (randomly in "mixed"; in "radial" every cut passes near
            // the centre and halves the symmetric halo), so a work-balanced
            // cut leaves the inactive ones balanced to their Poisson noise,
            // ~sqrt(N/P)/(N/P) < 1%; the count phase can only improve on
            // that within the gap between two active particles.
            assert!(ni < 0.05, "{name}: count imbalance {ni}");
        }
    }

    /// Uniform points in the box `lo..hi`.
    fn cube(n: usize, lo: [f64; 3], hi: [f64; 3], rng: &mut Pcg64, first_id: u64) -> Particles {
        let mut p = Particles::new();
        for k in 0..n {
            let x = [0, 1, 2].map(|d| rng.random_range(lo[d]..hi[d]));
            p.push(Kind::Dark, first_id + k as u64, x, [0.0; 3], 1.0, 0.01);
        }
        p
    }

    fn concat(parts: &[Particles]) -> Particles {
        let recs: Vec<ParticleRecord> = parts.iter().flat_map(|p| p.to_records()).collect();
        Particles::from_records(&recs)
    }

    #[test]
    fn count_phase_balances_inactive_particles_in_the_work_gap() {
        // Active particles in two clumps, x in [-3,-2] and [2,3]; inactive
        // ones in a slab x in [-1.5, 1] between them. Any cut in (-2, 2)
        // balances the work exactly; only the count phase places it at the
        // slab's 4000th particle, giving 1000 + 4000 on each side. A cut
        // chosen by work alone (e.g. the work root find's first hit, near
        // x = 0) would leave 1000 + 4800 against 1000 + 3200.
        let mut rng = Pcg64::seed_from_u64(41);
        let mut parts = [
            cube(1000, [-3.0, 0.0, 0.0], [-2.0, 1.0, 1.0], &mut rng, 0),
            cube(1000, [2.0, 0.0, 0.0], [3.0, 1.0, 1.0], &mut rng, 1000),
            cube(8000, [-1.5, 0.0, 0.0], [1.0, 1.0, 1.0], &mut rng, 2000),
        ];
        for p in &mut parts[..2] {
            p.rung.iter_mut().for_each(|r| *r = Rung(2));
        }
        let all = concat(&parts);
        let opts = OrbOptions {
            active_rung: Some(Rung(1)),
            ..OrbOptions::default()
        };
        let out = run(&all, 2, Start::RoundRobin, &opts);
        check_invariants(&all, &out, None);
        let (w, n) = loads(&out, Some(Rung(1)));
        println!("slab P=2: active work {w:?}, counts {n:?}");
        assert_eq!(w, vec![1000.0, 1000.0]);
        // N_node = 10000 is even, so the count target 5000 is reachable.
        assert_eq!(n, vec![5000.0, 5000.0]);
        let cut = out[0].0.nodes[0].split_pos;
        assert!(cut > -2.0 && cut < 2.0);
    }

    #[test]
    fn tolerance_trades_work_balance_for_memory() {
        // 2000 active particles uniform in x in [-1, 1] and 2000 inactive
        // ones in x in [0, 0.1]. Exact work balance cuts near x = 0, which
        // leaves ~1000 particles on the left and ~3000 on the right. With a
        // tolerance of 10% of the mean work per rank (100 particles) the cut
        // may move up to x ~ 0.1, far enough: the count target 2000 is met
        // at x ~ 0.048, with ~48 extra active particles on the left.
        let mut rng = Pcg64::seed_from_u64(42);
        let mut parts = [
            cube(2000, [-1.0, 0.0, 0.0], [1.0, 0.5, 0.5], &mut rng, 0),
            cube(2000, [0.0, 0.0, 0.0], [0.1, 0.5, 0.5], &mut rng, 2000),
        ];
        parts[0].rung.iter_mut().for_each(|r| *r = Rung(1));
        let all = concat(&parts);
        for tolerance in [0.0, 0.1] {
            let opts = OrbOptions {
                active_rung: Some(Rung(1)),
                tolerance,
                ..OrbOptions::default()
            };
            let out = run(&all, 2, Start::AllOnZero, &opts);
            check_invariants(&all, &out, None);
            let (w, n) = loads(&out, Some(Rung(1)));
            println!("tolerance {tolerance}: active work {w:?}, counts {n:?}");
            // Half a particle at most beyond the tolerance band of
            // tolerance * 1000.
            assert!((w[0] - 1000.0).abs() <= tolerance * 1000.0 + 0.5);
            if tolerance == 0.0 {
                assert!(
                    n[0] < 1500.0,
                    "exact work balance cannot balance counts here"
                );
            } else {
                assert_eq!(n, vec![2000.0, 2000.0]);
            }
        }
    }

    #[test]
    fn degenerate_inputs_do_not_panic() {
        let opts = OrbOptions::default();

        // P = 1: no cut, nothing moves, the store is untouched.
        let all = sphere(1000, 51, |_| 1.0);
        let out = run(&all, 1, Start::AllOnZero, &opts);
        assert_eq!(format!("{:?}", out[0].1), format!("{all:?}"));
        assert_eq!(out[0].0.len(), 1);
        assert_eq!(out[0].0.stats.moved, 0);
        assert_eq!(out[0].0.rank_of_point([1e300, 0.0, -1e300]), Rank(0));
        check_invariants(&all, &out, None);

        // All particles at one point: no plane separates them, so one rank
        // holds them all; the others get empty domains of zero volume.
        let mut point = Particles::new();
        for i in 0..500 {
            point.push(Kind::Dark, i, [0.5, -0.25, 2.0], [0.0; 3], 1.0, 0.01);
        }
        for p in [2, 3, 7] {
            let out = run(&point, p, Start::RoundRobin, &opts);
            check_invariants(&point, &out, None);
            assert_eq!(out.iter().filter(|(_, s)| !s.is_empty()).count(), 1);
        }

        // No particles anywhere, with and without bounds.
        let none = Particles::new();
        for bounds in [None, Some(Aabb::new([0.0; 3], [1.0, 2.0, 3.0]))] {
            let o = OrbOptions { bounds, ..opts };
            let out = run(&none, 3, Start::AllOnZero, &o);
            check_invariants(&none, &out, bounds.or(Some(Aabb::new([0.0; 3], [0.0; 3]))));
        }

        // Fewer particles than ranks: each cut takes the nearer side of a
        // jump of one, so no rank gets two.
        let three = sphere(3, 52, |_| 1.0);
        let out = run(&three, 5, Start::AllOnZero, &opts);
        check_invariants(&three, &out, None);
        assert!(out.iter().all(|(_, s)| s.len() <= 1));

        // No iteration allowed: a poor but valid decomposition.
        let o = OrbOptions {
            max_iterations: 0,
            ..opts
        };
        let out = run(&all, 3, Start::RoundRobin, &o);
        check_invariants(&all, &out, None);
        assert!(out[0].0.stats.iterations.iter().all(|&it| it == 0));

        // Zero work everywhere (no particle on an active rung, and zero
        // work): balanced by count alone, to one particle per cut.
        for (active_rung, work) in [(Some(Rung(5)), 1.0), (None, 0.0)] {
            let mut idle = sphere(1000, 53, |_| work);
            idle.rung.iter_mut().for_each(|r| *r = Rung(1));
            let o = OrbOptions {
                active_rung,
                ..opts
            };
            let out = run(&idle, 5, Start::RoundRobin, &o);
            check_invariants(&idle, &out, None);
            let (w, n) = loads(&out, active_rung);
            assert!(w.iter().all(|&w| w == 0.0));
            assert_tight(&n, out[0].0.levels(), 1.0, "zero-work counts");
        }
    }

    #[test]
    fn bad_input_is_an_error_on_every_rank() {
        let all = sphere(300, 61, |_| 1.0);
        let opts = OrbOptions::default();
        let bad_pos = |i: usize, p: &mut Particles| p.pos[i][1] = f64::NAN;
        let bad_work = |i: usize, p: &mut Particles| p.work[i] = -1.0;
        for (k, spoil) in [bad_pos as fn(usize, &mut Particles), bad_work]
            .into_iter()
            .enumerate()
        {
            let errs = ThreadsMdl::run(3, |mdl| {
                let mut local = initial(&all, 3, mdl.rank().0, Start::RoundRobin);
                if mdl.rank().0 == 1 {
                    spoil(7, &mut local);
                }
                let before = local.clone();
                let e = decompose(mdl, &mut local, &opts).unwrap_err();
                // Nothing moved.
                assert_eq!(format!("{local:?}"), format!("{before:?}"));
                (e, before.id[7])
            });
            for (r, (e, id)) in errs.iter().enumerate() {
                if r == 1 {
                    let msg = e.to_string();
                    assert!(
                        msg.contains(&format!("id {id}")) && msg.contains("rank 1"),
                        "{msg}"
                    );
                    assert!(
                        msg.contains(if k == 0 { "position y" } else { "work" }),
                        "{msg}"
                    );
                } else {
                    assert_eq!(*e, DomainError::OtherRank { rank: Rank(1) });
                }
            }
        }
        let mut p = all.clone();
        let bounds = Some(Aabb::new([0.0; 3], [1.0, -1.0, 1.0]));
        let e = decompose(
            &ThreadsMdl::single(),
            &mut p,
            &OrbOptions { bounds, ..opts },
        );
        assert!(matches!(e, Err(DomainError::BadBounds { .. })));
        let e = decompose(
            &ThreadsMdl::single(),
            &mut p,
            &OrbOptions {
                tolerance: f64::NAN,
                ..opts
            },
        );
        assert!(e.unwrap_err().to_string().contains("tolerance"));
    }

    #[test]
    fn tree_shape_is_preorder_for_every_rank_count() {
        for p in 1..=9usize {
            let b = Aabb::new([-1.0, 0.0, 0.0], [3.0, 1.0, 2.0]);
            let t = DomainTree::uniform(p, b);
            assert_eq!(t.len(), 2 * p - 1);
            assert_eq!(
                t.levels(),
                p.next_power_of_two().trailing_zeros() as usize + 1
            );
            assert_eq!(t.nodes[0].ranks, [0, p as u32]);
            for i in 0..t.len() {
                let n = &t.nodes[i];
                if let Some([l, r]) = t.children(i) {
                    let n_left = n.num_ranks() / 2;
                    assert_eq!((l, r), (i + 1, i + 2 * n_left));
                    assert_eq!(t.nodes[l].ranks, [n.ranks[0], n.ranks[0] + n_left as u32]);
                    assert_eq!(t.nodes[r].ranks, [n.ranks[0] + n_left as u32, n.ranks[1]]);
                    assert_eq!((t.parent(l), t.parent(r)), (Some(i), Some(i)));
                    assert_eq!(t.nodes[l].depth, n.depth + 1);
                    // The box is cut along its longest axis at the rank
                    // fraction.
                    let a = n.bounds.longest_axis();
                    let f = n_left as f64 / n.num_ranks() as f64;
                    let expect = n.bounds.lo[a] + f * (n.bounds.hi[a] - n.bounds.lo[a]);
                    assert_eq!((n.split_axis, n.split_pos), (a, expect));
                } else {
                    assert_eq!(n.num_ranks(), 1);
                }
            }
            let leaves: Vec<usize> = t.leaves().collect();
            for (r, &leaf) in leaves.iter().enumerate() {
                assert_eq!(t.leaf_of_rank(Rank(r)), leaf);
                assert_eq!(t.nodes[leaf].ranks, [r as u32, r as u32 + 1]);
                let c = t.domain_bounds(Rank(r)).center();
                assert_eq!(t.rank_of_point(c), Rank(r));
                let anc: Vec<usize> = t.ancestors(leaf).collect();
                assert_eq!(anc.len(), t.nodes[leaf].depth as usize);
                assert_eq!(anc.last().copied().unwrap_or(0), 0);
            }
            // Bottom-up order visits every child before its parent.
            let mut seen = vec![false; t.len()];
            for i in t.bottom_up() {
                if let Some([l, r]) = t.children(i) {
                    assert!(seen[l] && seen[r]);
                }
                seen[i] = true;
            }
            let vol: f64 = leaves.iter().map(|&l| t.nodes[l].bounds.volume()).sum();
            assert!((vol - b.volume()).abs() <= 1e-12 * b.volume());
        }
    }

    #[test]
    fn aabb_helpers() {
        let mut b = Aabb::EMPTY;
        assert!(b.is_empty() && b.volume() == 0.0);
        b.extend([1.0, 2.0, 3.0]);
        b.extend([-1.0, 5.0, 3.5]);
        assert_eq!(b, Aabb::new([-1.0, 2.0, 3.0], [1.0, 5.0, 3.5]));
        assert_eq!(b.longest_axis(), 1);
        assert_eq!(b.volume(), 2.0 * 3.0 * 0.5);
        assert!(b.contains([1.0, 5.0, 3.0]) && !b.contains([1.0 + 1e-12, 5.0, 3.0]));
        assert_eq!(b.clamp([9.0, 0.0, 3.2]), [1.0, 2.0, 3.2]);
        let (l, u) = b.split(1, 4.0);
        assert_eq!(l.union(&u), b);
        assert_eq!(l.intersection(&u).volume(), 0.0);
        assert_eq!(Aabb::new([0.0; 3], [1.0; 3]).longest_axis(), 0);
    }
}
