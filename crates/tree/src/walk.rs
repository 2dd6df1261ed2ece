//! The gravity walk: interaction lists per bucket, evaluated in tight loops.
//!
//! For every target group B (a cell of the local tree of at most
//! [`WalkParams::n_group`] particles, at least half of them active, or a
//! bucket: [`walk_groups`]; docs/gravity.md, "Walk groups") the walk
//! descends the global tree — the top tree over
//! ranks ([`TopTree`]), then each rank's local tree, reading other ranks'
//! cells and particles through the MDL read-only cache (a worker keeps
//! several groups in flight and goes on with another when one needs a
//! line still on its way: [`ReadCache::try_get`]; docs/parallel.md,
//! "Groups in flight") — and sorts every cell C it meets into one of three
//! bins:
//!
//! - **accepted** (particle–cell list): C is far enough that its multipole
//!   expansion is used for every particle of B (below, "bucket" B means
//!   the group);
//! - **opened**: C's children are visited instead;
//! - **particle–particle list**: C is an opened bucket; its particles
//!   interact with B's directly, softened.
//!
//! # Opening criterion (exact statement)
//!
//! Let `d` be the distance from C's centre of mass to the nearest point of
//! B's bounding box (0 if inside), `b` C's `b_max` (a sphere about the centre
//! of mass of radius `b` holds all of C's particles), and `eps_B`, `eps_C`
//! the largest softenings in B and C. C is accepted if and only if
//!
//! ```text
//! d >= r_open = max(k b / theta, b + eps_B + eps_C)    and    d > b,
//! k = 2 / sqrt(3)
//! ```
//!
//! The first term is the `b_max / theta` criterion with PKDGRAV's bucket
//! box, calibrated by `k` so that for a cube of side `s` with its centre of
//! mass at its centre (`b = sqrt(3) s / 2`) it is Barnes & Hut's (1986)
//! `s / d < theta`: a given theta then means what it means in GASOLINE and
//! the classical literature. (Measured on GASOLINE's lambs force test: with
//! `k = 1`, theta 0.7 gives RMS 4.5e-3; with `k = 2/sqrt(3)`, 1.6e-3,
//! matching GASOLINE's own 1.8e-3 at its theta 0.7.) The second guarantees that every pair
//! (i in B, j in C) is at least `eps_i + eps_j` apart — outside the
//! softening kernel's support (see [`crate::softening`]) — so no cell is
//! ever evaluated as a Newtonian multipole where the kernel is not
//! Newtonian, and the pairs of accepted small cells (below) are summed with
//! the Newtonian kernel alone, without the spline's branches. The third keeps the expansion convergent when theta >= 1.
//!
//! Two refinements, both measured on GASOLINE's lambs particles (the
//! figures in docs/gravity.md):
//!
//! - An accepted cell of at most [`SMALL_CELL_ORDER4`] particles (order 4)
//!   is evaluated particle by particle, exactly. A hexadecapole of a
//!   bucket's few particles, most of them near its `b_max`, is the least
//!   accurate expansion the walk makes (its error is close to the full
//!   `(b/d)^5` bound, where a big cell's mass sits well inside `b_max`),
//!   and these are the nearest, strongest cells: they carried 1.0e-3 of the
//!   lambs RMS error of 1.4e-3 at theta 0.7. As pairs they cost about 5
//!   percent more flops and the RMS falls to 9e-4.
//! - In a periodic walk, a cell of a *replica* with `b > L` times
//!   [`REPLICA_BIG_CELL`] is accepted only at `theta` at most
//!   [`REPLICA_BIG_THETA`]. The biggest cells of the 26 nearest replicas sit
//!   about one box away, at the edge of acceptance, and their errors are
//!   coherent over the whole box: they were most of the periodic error
//!   (1.7e-3 of lambs' 1.9e-3; 3.6e-3 of 3.7e-3 for a clustered box),
//!   while the Ewald part contributes 1e-8. With the rule: 1.24e-3 and
//!   1.1e-3, for 40 percent more flops on lambs.
//!
//! # The relative criterion
//!
//! With [`WalkParams::rel_tol`] (GADGET's `ErrTolForceAcc`, Springel
//! 2005), a cell that passes the criterion above is accepted only if also
//! [`relative_ok`]: its first neglected term, `m (b/d)^(p+1) / d^2` at order
//! `p`, is at most `rel_tol` times the smallest previous `|a|` of the
//! bucket's targets. Theta then sets the loosest opening allowed. It opens
//! where a particle's force is small against the cell's pull, which is
//! where the relative error is made. Measured at theta 0.7 plus 0.01: the
//! uniform periodic box falls from 7.2e-3 to 1.7e-3 (for 467 pp + 444 pc
//! per particle against 297 + 259), the clustered one from 1.1e-3 to
//! 6.4e-4 (2 percent more interactions). On lambs, theta 1.0 plus 0.001
//! gives 1.8e-4 for the interactions theta 0.7 spends on 9.0e-4.
//!
//! # Orders 5 and 6
//!
//! At `order` 5 or 6 every accepted cell also carries its order-5 and
//! order-6 moments ([`HighSources`], built only then), and accepted cells
//! of up to [`SMALL_CELL_HIGH`] particles are summed as pairs. The
//! opening criterion is the same. Order 6 removes the term that dominates
//! the error on nearly uniform particles, whose forces are small residuals
//! of large pulls (uniform periodic box at theta 0.7: RMS 7.2e-3 at order
//! 4, 5.3e-3 with the order-5 term alone, 1.5e-3 at order 6, for 2.3-2.8
//! times the time; docs/gravity.md).
//!
//! # Determinism
//!
//! Each target's sum runs over its lists in the order the (deterministic)
//! traversal built them, so the result does not depend on how rayon
//! schedules buckets: the bits are the same for any thread count.

use crate::kdtree::{Cell, LEAF, Source, Tree, combine_children, combine_high};
use crate::moments::{
    HighMoments, Moments, ScaledMoments32, m2p_high_terms, m2p_order, m2p_order_f32,
};
use crate::softening::{p2p_select, pair_eps};
use benzine_mdl::{Line, Mdl, Rank, ReadCache};
use rayon::prelude::*;

/// `k` of the opening criterion (see the module docs): 2 / sqrt(3).
pub const OPENING_CALIBRATION: f64 = 1.154_700_538_379_251_5;

/// Replica cells with `b_max` above this fraction of the box side are
/// accepted only at theta [`REPLICA_BIG_THETA`] or smaller (see the module
/// docs). 0.4 L reaches the cells of an eighth of the box and bigger.
pub const REPLICA_BIG_CELL: f64 = 0.4;

/// The largest theta at which a big replica cell (see [`REPLICA_BIG_CELL`])
/// is accepted.
pub const REPLICA_BIG_THETA: f64 = 0.55;

/// A node of the global tree.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Node {
    /// A node of the top tree (index into [`TopTree::cells`]).
    Top(u32),
    /// A cell of rank `.0`'s local tree.
    Local(u32, u32),
}

/// The top of the global tree: a balanced binary tree over the ranks, as
/// ORB builds its domains (a node of ranks `lo..hi` splits into
/// `lo..lo+n/2` and `lo+n/2..hi`), whose leaves are the ranks' local roots.
/// Every rank holds the same top tree.
#[derive(Clone, Debug, Default)]
pub struct TopTree {
    /// Cells in depth-first preorder: `right` is the right child's index,
    /// the left child is the next cell; leaves have `right == LEAF`.
    pub cells: Vec<Cell>,
    /// For each cell, the rank whose local root it is (leaves), else `u32::MAX`.
    pub rank: Vec<u32>,
}

impl TopTree {
    /// The top tree over every rank's local root (`tree`'s on this rank),
    /// gathered from all ranks. Collective.
    pub fn gather<M: Mdl>(mdl: &M, tree: &Tree) -> TopTree {
        let root: Vec<Cell> = tree.cells.first().copied().into_iter().collect();
        let roots: Vec<Option<Cell>> = mdl
            .all_gather(&root)
            .into_iter()
            .map(|v| v.first().copied())
            .collect();
        TopTree::build(&roots)
    }

    /// The order-5 and order-6 moments of every top cell (indexed as
    /// [`TopTree::cells`]), from each rank's root cell's (`roots[r]`, `None`
    /// for a rank with no particles), combined as the top tree combines
    /// the roots. Every rank computes the same bits.
    pub fn high_moments(&self, roots: &[Option<HighMoments>]) -> Vec<HighMoments> {
        let mut out = vec![HighMoments::ZERO; self.cells.len()];
        for i in (0..self.cells.len()).rev() {
            let c = &self.cells[i];
            out[i] = if c.is_leaf() {
                roots[self.rank[i] as usize].unwrap_or_default()
            } else {
                let r = c.right as usize;
                combine_high(
                    &[(&self.cells[i + 1], &out[i + 1]), (&self.cells[r], &out[r])],
                    c.com,
                )
            };
        }
        out
    }

    /// [`TopTree::high_moments`] from every rank's local tree's high
    /// moments (`local`, indexed as its cells). Collective.
    pub fn gather_high<M: Mdl>(&self, mdl: &M, local: &[HighMoments]) -> Vec<HighMoments> {
        let root: Vec<HighMoments> = local.first().copied().into_iter().collect();
        let roots: Vec<Option<HighMoments>> = mdl
            .all_gather(&root)
            .into_iter()
            .map(|v| v.first().copied())
            .collect();
        self.high_moments(&roots)
    }

    /// The top tree over `roots` (rank r's local root cell, `None` for a rank
    /// with no particles).
    pub fn build(roots: &[Option<Cell>]) -> TopTree {
        let mut t = TopTree::default();
        if !roots.is_empty() {
            t.node(roots, 0, roots.len());
        }
        t
    }

    fn node(&mut self, roots: &[Option<Cell>], lo: usize, hi: usize) -> Option<u32> {
        if hi - lo == 1 {
            let root = roots[lo]?;
            self.cells.push(Cell {
                right: LEAF,
                ..root
            });
            self.rank.push(lo as u32);
            return Some(self.cells.len() as u32 - 1);
        }
        let me = self.cells.len();
        self.cells.push(Cell::default());
        self.rank.push(u32::MAX);
        let mid = lo + (hi - lo) / 2;
        let left = self.node(roots, lo, mid);
        let right_start = self.cells.len() as u32;
        let right = self.node(roots, mid, hi);
        match (left, right) {
            (None, None) => {
                self.cells.pop();
                self.rank.pop();
                None
            }
            // One empty side: this node is its other child; drop the
            // placeholder by moving the child's subtree up one slot.
            (Some(_), None) | (None, Some(_)) => {
                self.cells.remove(me);
                self.rank.remove(me);
                for c in &mut self.cells[me..] {
                    if c.right != LEAF {
                        c.right -= 1;
                    }
                }
                Some(me as u32)
            }
            (Some(l), Some(r)) => {
                debug_assert_eq!(l as usize, me + 1);
                debug_assert_eq!(r, right_start);
                let (lc, rc) = (self.cells[l as usize], self.cells[r as usize]);
                let mut bounds = Cell::default();
                for k in 0..3 {
                    bounds.lo[k] = lc.lo[k].min(rc.lo[k]);
                    bounds.hi[k] = lc.hi[k].max(rc.hi[k]);
                }
                let (com, moments, b_max) = combine_children(&[&lc, &rc], &bounds);
                self.cells[me] = Cell {
                    lo: bounds.lo,
                    hi: bounds.hi,
                    com,
                    b_max,
                    eps_max: lc.eps_max.max(rc.eps_max),
                    first: 0,
                    count: lc.count + rc.count,
                    right: r,
                    depth: 0,
                    moments,
                };
                Some(me as u32)
            }
        }
    }
}

/// Where a walk beyond hexadecapole order reads the cells' order-5 and
/// order-6 moments (indexed as the cells they belong to).
#[derive(Clone, Copy)]
pub struct HighSources<'a> {
    /// This rank's tree's ([`Tree::high_moments`]).
    pub local: &'a [HighMoments],
    /// The top tree's ([`TopTree::high_moments`]).
    pub top: &'a [HighMoments],
    /// Other ranks' (`None` on one rank).
    pub remote: Option<&'a dyn ReadCache<HighMoments>>,
}

/// The arithmetic of the particle–cell kernels.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Precision {
    /// Everything in f64 (the default until issue 15; the reference of
    /// the mixed-precision tests).
    Double,
    /// Particle–cell interactions at orders 1 to 4 in f32: the offset of
    /// each target from the cell's centre of mass is formed in f64 and
    /// scaled by the cell's distance from the bucket, the expansion is
    /// evaluated in f32 on moments scaled the same way
    /// ([`ScaledMoments32`], [`m2p_order_f32`]), and each term is added
    /// to the f64 sums. Particle–particle interactions, orders 5 and 6
    /// and the Ewald part stay f64. Its accuracy cost and speed:
    /// docs/gravity.md, "Mixed precision". The default: on lambs and
    /// the softened halos its errors are Double's to 4-5 digits, and a
    /// force calculation takes about 0.83 times the CPU time.
    #[default]
    Mixed,
}

/// Options of one walk.
#[derive(Clone, Copy, Debug)]
pub struct WalkParams {
    /// Opening angle theta.
    pub theta: f64,
    /// Multipole order, 1 (monopole) to 6; orders 5 and 6 need
    /// [`WalkSources::high`].
    pub order: u8,
    /// Also find each target's largest `(m_i + m_j) / r_ij^3` over its
    /// particle–particle interactions (for GravStep).
    pub grav_step: bool,
    /// GADGET's relative opening criterion on top of theta's (see
    /// [`relative_ok`]): the tolerance `alpha`, with
    /// [`WalkSources::a_old`] the previous accelerations. `None`: theta's
    /// criterion alone.
    pub rel_tol: Option<f64>,
    /// The particle–cell kernels' arithmetic.
    pub precision: Precision,
    /// The most particles in a walk group: one traversal serves every
    /// bucket of a cell of at most this many particles (see
    /// [`walk_groups`]); at or below the tree's bucket size each bucket is
    /// its own group.
    pub n_group: usize,
}

/// What the walk produces per target particle, in local tree order.
#[derive(Clone, Copy, Debug, Default, PartialEq, bytemuck::Zeroable)]
pub struct Interaction {
    /// Acceleration with G = 1.
    pub acc: [f64; 3],
    /// Potential with G = 1.
    pub pot: f64,
    /// Particle–particle interactions.
    pub n_pp: u32,
    /// Particle–cell interactions.
    pub n_pc: u32,
    /// Largest `(m_i + m_j) / r_ij^3` over the particle–particle
    /// interactions (mass / length^3, G = 1); 0 when not requested or when
    /// there were none.
    pub pair_rho_max: f64,
}

/// Walk statistics summed over targets.
#[derive(Clone, Copy, Debug, Default, PartialEq)]
pub struct WalkStats {
    /// Active target particles.
    pub targets: u64,
    /// Particle–particle interactions.
    pub pp: u64,
    /// Of `pp`, the pairs with particles of accepted small cells, summed
    /// with the Newtonian kernel alone (the rest are softened pairs of
    /// opened buckets).
    pub pp_far: u64,
    /// Particle–cell interactions.
    pub pc: u64,
    /// Cells examined by the opening test.
    pub cells_opened: u64,
    /// Target groups walked (buckets when [`WalkParams::n_group`] is at
    /// most the bucket size).
    pub buckets: u64,
    /// Of those, the groups walked a second time by [`walk_refined`] (0
    /// otherwise).
    pub refined_buckets: u64,
}

impl WalkStats {
    /// Add another walk's statistics.
    pub fn merge(&mut self, o: &WalkStats) {
        self.targets += o.targets;
        self.pp += o.pp;
        self.pp_far += o.pp_far;
        self.pc += o.pc;
        self.cells_opened += o.cells_opened;
        self.buckets += o.buckets;
        self.refined_buckets += o.refined_buckets;
    }
}

/// Where the walk reads cells and particles.
#[derive(Clone, Copy)]
pub struct WalkSources<'a> {
    /// This rank.
    pub me: Rank,
    /// This rank's tree.
    pub local: &'a Tree,
    /// The top tree (shared by all ranks).
    pub top: &'a TopTree,
    /// Other ranks' cells (`None` on one rank).
    pub remote_cells: Option<&'a dyn ReadCache<Cell>>,
    /// Other ranks' particles (`None` on one rank).
    pub remote_sources: Option<&'a dyn ReadCache<Source>>,
    /// Periodic replicas: the whole global tree is visited once per offset
    /// (code length, e.g. `n L` for `n` in `[-1, 1]^3`, see
    /// [`crate::ewald::EwaldParams::replica_offsets`]), its cells and
    /// particles shifted by it; a target skips itself only at the zero
    /// offset. Empty for a non-periodic walk (the tree once, unshifted).
    pub replicas: &'a [[f64; 3]],
    /// The periodic box side `L` the replicas are offset by (it sets which
    /// replica cells count as big, see [`REPLICA_BIG_CELL`]); unused when
    /// `replicas` is empty.
    pub box_size: f64,
    /// The cells' order-5 and order-6 moments, for a walk at order 5 or 6
    /// (`None` otherwise).
    pub high: Option<HighSources<'a>>,
    /// For the relative criterion ([`WalkParams::rel_tol`]): each local
    /// tree particle's previous `|a|` divided by G (mass / length^2, in
    /// tree order).
    pub a_old: Option<&'a [f64]>,
    /// For the mixed-precision walk ([`Precision::Mixed`], order 4 or
    /// below): each local cell's [`ScaledMoments32`] with `h` its `b_max`,
    /// as [`scaled_moments32`] makes them (or empty: the walk then scales
    /// each accepted cell's moments itself, to the same bits).
    pub scaled32: &'a [ScaledMoments32],
}

impl WalkSources<'_> {
    /// Start the remote fetches the walk has asked for ([`ReadCache::flush`]
    /// on each remote cache).
    fn flush(&self) {
        if let Some(c) = self.remote_cells {
            c.flush();
        }
        if let Some(c) = self.remote_sources {
            c.flush();
        }
        if let Some(c) = self.high.as_ref().and_then(|h| h.remote) {
            c.flush();
        }
    }
}

/// The [`WalkSources::scaled32`] of `tree` for a walk with `params`: empty
/// unless the walk is mixed-precision at order 4 or below. A cell of
/// coincident particles (`b_max` 0) gets zeros there and is scaled by the
/// walk. Computed once per force calculation, in parallel: scaling each
/// accepted cell's moments as the walk listed it was 5 percent of a
/// 10^6-particle calculation (docs/gravity.md, "Copies, page faults and
/// serial tails").
pub fn scaled_moments32(tree: &Tree, params: &WalkParams) -> Vec<ScaledMoments32> {
    let mut out = Vec::new();
    if params.precision == Precision::Mixed && params.order <= 4 {
        out = benzine_mdl::memory::large_vec(tree.cells.len());
        tree.cells
            .par_iter()
            .map(|c| {
                if c.b_max > 0.0 {
                    ScaledMoments32::new(&c.moments, c.b_max)
                } else {
                    ScaledMoments32::default()
                }
            })
            .collect_into_vec(&mut out);
    }
    out
}

/// GADGET's relative opening criterion (Springel 2005), at expansion order
/// `p`: a cell of mass `m` and radius `b` at distance `d` (squared: `d2`)
/// is accepted only if its first neglected term, of order
/// `m (b/d)^(p+1) / d^2`, is at most `alpha |a_old|`, `|a_old|` (over G)
/// being the smallest previous acceleration of the bucket's targets. With
/// `|a_old| = 0` nothing passes (the walk then sums that bucket's forces
/// directly).
#[inline]
pub fn relative_ok(m: f64, b: f64, d2: f64, order: u8, alpha: f64, a_old: f64) -> bool {
    m * neglected_ratio(b, d2, order) <= alpha * a_old * d2
}

/// `(b/d)^(p+1)` at order `p`, from `d2 = d^2`: the relative criterion's
/// factor.
#[inline]
fn neglected_ratio(b: f64, d2: f64, order: u8) -> f64 {
    let q = b * b / d2;
    let k = i32::from(order) + 1;
    // The products `powi` forms by squaring (the same bits), without its
    // library call, for the orders there are (1 to 6).
    let half = match k / 2 {
        1 => q,
        2 => q * q,
        3 => q * (q * q),
        n => q.powi(n),
    };
    if k % 2 == 0 { half } else { half * q.sqrt() }
}

/// A small direct-mapped memo of remote lines in front of the MDL read
/// cache, private to one rayon worker: the buckets a worker walks in turn
/// read mostly the same remote cells, and a memo hit costs a compare
/// instead of the shared cache's lock and hash look-up. It keeps whole
/// lines ([`Line`]: the cache's own copy, shared, not copied again), so one
/// entry serves every element of a line (docs/parallel.md, "Lines, not
/// elements, in the walk's memo"). It only ever holds the owner's data, so
/// results do not change.
pub(crate) struct Memo<'a, T> {
    keys: Vec<u64>,
    lines: Vec<Option<Line<'a, T>>>,
    /// The cache's line length, taken at the first read (0 before).
    line_len: u32,
}

/// The slot of `key` in a direct-mapped table of `2^bits` entries
/// (Fibonacci hashing).
#[inline]
fn memo_slot(key: u64, bits: u32) -> usize {
    (key.wrapping_mul(0x9E37_79B9_7F4A_7C15) >> (64 - bits)) as usize
}

/// log2 of the entries of a [`Memo`].
const MEMO_BITS: u32 = 12;

impl<'a, T: bytemuck::Pod> Memo<'a, T> {
    /// A memo, empty (no storage) when there is nothing remote to read.
    pub(crate) fn new(enabled: bool) -> Self {
        let n = if enabled { 1usize << MEMO_BITS } else { 0 };
        let mut lines = Vec::new();
        lines.resize_with(n, || None);
        Memo {
            keys: vec![u64::MAX; n],
            lines,
            line_len: 0,
        }
    }

    /// The key of the line holding element `index` of rank `rank`, and its
    /// slot (Fibonacci hashing of the key onto the table).
    #[inline]
    fn key_slot(&self, rank: u32, index: u32) -> (u64, usize) {
        // A shift for the usual power-of-two lines (a division costs
        // several times more, on every visit of a remote cell).
        let line = if self.line_len.is_power_of_two() {
            index >> self.line_len.trailing_zeros()
        } else {
            index / self.line_len.max(1)
        };
        let key = (u64::from(rank) << 32) | u64::from(line);
        (key, memo_slot(key, MEMO_BITS))
    }

    /// Take the cache's line length at the first read.
    #[inline]
    fn learn(&mut self, cache: &dyn ReadCache<T>) {
        if self.line_len == 0 {
            self.line_len = u32::try_from(cache.line_len().max(1)).unwrap_or(u32::MAX);
        }
    }

    /// The element of a line the memo holds.
    #[inline]
    fn element<'l>(line: &'l Line<'a, T>, index: u32) -> &'l T {
        line.get(index as usize)
            .expect("a read cache's line holds the elements of its number")
    }

    /// Element `index` of rank `rank`, through the memo (which must have
    /// been made enabled).
    #[inline]
    pub(crate) fn get(&mut self, cache: &'a dyn ReadCache<T>, rank: u32, index: u32) -> T {
        *self.get_ref(cache, rank, index)
    }

    /// Whether the memo holds element `index` of rank `rank`.
    #[inline]
    pub(crate) fn contains(&self, rank: u32, index: u32) -> bool {
        if self.line_len == 0 {
            return false;
        }
        let (key, slot) = self.key_slot(rank, index);
        self.keys[slot] == key
    }

    /// As [`Memo::get`], borrowing the line's element: a remote cell is
    /// about 370 bytes, and copying it out on every visit was 9 % of a
    /// rank's CPU time in the 10^6 Plummer walk on 2 ranks
    /// (docs/parallel.md).
    #[inline]
    pub(crate) fn get_ref(&mut self, cache: &'a dyn ReadCache<T>, rank: u32, index: u32) -> &T {
        self.learn(cache);
        let (key, slot) = self.key_slot(rank, index);
        if self.keys[slot] != key {
            self.lines[slot] = Some(cache.line(Rank(rank as usize), index as usize));
            self.keys[slot] = key;
        }
        Self::element(
            self.lines[slot]
                .as_ref()
                .expect("a keyed slot holds its line"),
            index,
        )
    }

    /// The line holding element `index` of rank `rank` if it can be read
    /// without waiting ([`ReadCache::try_line`]); otherwise `None`, the
    /// line on its way.
    #[inline(always)]
    fn try_line(
        &mut self,
        cache: &'a dyn ReadCache<T>,
        rank: u32,
        index: u32,
    ) -> Option<&Line<'a, T>> {
        self.learn(cache);
        let (key, slot) = self.key_slot(rank, index);
        if self.keys[slot] != key {
            self.lines[slot] = Some(cache.try_line(Rank(rank as usize), index as usize)?);
            self.keys[slot] = key;
        }
        self.lines[slot].as_ref()
    }

    /// As [`Memo::get_ref`] if the element can be read without waiting
    /// ([`ReadCache::try_line`]); otherwise `None`, its line on its way.
    #[inline(always)]
    pub(crate) fn try_get_ref(
        &mut self,
        cache: &'a dyn ReadCache<T>,
        rank: u32,
        index: u32,
    ) -> Option<&T> {
        let line = self.try_line(cache, rank, index)?;
        Some(Self::element(line, index))
    }

    /// Append elements `first..end` of rank `rank` to `out`, a line at a
    /// time, if they can all be read without waiting; otherwise leave `out`
    /// as it was and return the first missing index (its line on its way).
    pub(crate) fn try_extend(
        &mut self,
        cache: &'a dyn ReadCache<T>,
        rank: u32,
        (first, end): (u32, u32),
        out: &mut Vec<T>,
    ) -> Result<(), u32> {
        let start = out.len();
        let mut k = first;
        while k < end {
            let Some(line) = self.try_line(cache, rank, k) else {
                out.truncate(start);
                return Err(k);
            };
            let data = line.as_slice();
            let from = k as usize - line.first();
            let to = (end as usize - line.first()).min(data.len());
            assert!(
                from < to,
                "a read cache's line holds the elements of its number"
            );
            out.extend_from_slice(&data[from..to]);
            k += (to - from) as u32;
        }
        Ok(())
    }
}

/// Remote cells' f32 moments, as [`scaled_moments32`] makes the local
/// ones, kept per worker: a remote cell is accepted by many groups, and
/// scaling its moments again at each acceptance was 1 % of a rank's
/// profile on 2 ranks (docs/parallel.md, "Lines, not elements, in the
/// walk's memo"). Direct-mapped as [`Memo`]; the same bits as scaling
/// each time.
struct ScaledMemo {
    keys: Vec<u64>,
    /// Per slot, the cells of one run of [`SCALED_RUN`] consecutive
    /// indices, side by side (siblings are visited together).
    values: Vec<[ScaledMoments32; SCALED_RUN]>,
    /// Per slot, which of its cells have been made (bit `index % SCALED_RUN`).
    made: Vec<u8>,
}

/// Consecutive cells a [`ScaledMemo`] slot holds.
const SCALED_RUN: usize = 8;

impl ScaledMemo {
    /// A memo, empty (no storage) when there is nothing remote to read.
    fn new(enabled: bool) -> Self {
        let n = if enabled {
            (1usize << MEMO_BITS) / SCALED_RUN
        } else {
            0
        };
        ScaledMemo {
            keys: vec![u64::MAX; n],
            values: vec![[ScaledMoments32::default(); SCALED_RUN]; n],
            made: vec![0; n],
        }
    }

    /// The scaled moments of cell `index` of rank `rank`, `c` (whose
    /// `b_max` must be positive), made at the first call.
    #[inline]
    fn get(&mut self, rank: u32, index: u32, c: &Cell) -> &ScaledMoments32 {
        debug_assert!(c.b_max > 0.0, "coincident cells are scaled by distance");
        let run = index as usize / SCALED_RUN;
        let key = (u64::from(rank) << 32) | run as u64;
        let slot = memo_slot(key, MEMO_BITS - SCALED_RUN.trailing_zeros());
        let k = index as usize % SCALED_RUN;
        if self.keys[slot] != key {
            self.keys[slot] = key;
            self.made[slot] = 0;
        }
        if self.made[slot] & (1 << k) == 0 {
            self.values[slot][k] = ScaledMoments32::new(&c.moments, c.b_max);
            self.made[slot] |= 1 << k;
        }
        &self.values[slot][k]
    }
}

/// What one worker keeps from group to group: its memos of remote
/// elements and the evaluation's target list.
struct Worker<'a> {
    /// This worker's memo of remote cells and particles (see [`Memo`]).
    memo_cells: Memo<'a, Cell>,
    memo_sources: Memo<'a, Source>,
    /// Its remote cells' f32 moments (see [`ScaledMemo`]).
    scaled_remote: ScaledMemo,
    /// The group's active targets, as offsets from its first particle.
    targets: Vec<u32>,
}

impl Worker<'_> {
    /// The memos get storage only when there is something remote to read
    /// (`remote`): rayon makes a worker per split of the group list, and
    /// two zeroed 4096-entry memos each time were 87 percent of a
    /// two-body step (docs/gravity.md, "Per-step overhead").
    fn new(remote: bool) -> Self {
        Worker {
            memo_cells: Memo::new(remote),
            memo_sources: Memo::new(remote),
            scaled_remote: ScaledMemo::new(remote),
            targets: Vec::new(),
        }
    }
}

/// A remote element a group's traversal stopped at, its line not yet
/// arrived: (rank, index).
#[derive(Clone, Copy, Debug)]
enum Wait {
    Cell(u32, u32),
    Source(u32, u32),
    High(u32, u32),
}

/// One group's walk, resumable: its traversal stack and interaction
/// lists, reused from group to group. The traversal may stop at a remote
/// element that has not arrived ([`GroupWalk::traverse`]) and go on later
/// from the same node, so the lists, and the bits, are those of one
/// uninterrupted walk.
#[derive(Default)]
struct GroupWalk {
    /// The group's cell.
    bucket: u32,
    /// Nodes to visit, each with the index of its replica offset, its bit
    /// [`NO_GRAV`] set when the pairs found below it do not count for
    /// GravStep (see [`GroupWalk::traverse`]).
    stack: Vec<(Node, u32)>,
    /// Particles of opened buckets (softened pairs; the group's own
    /// particles among them).
    pp: Vec<Source>,
    /// Particles of accepted small cells: the opening criterion puts every
    /// such pair at least `eps_i + eps_j` apart, outside the softening
    /// kernel, so they are summed with the Newtonian kernel alone.
    pp_far: Vec<Source>,
    /// With GravStep and the relative criterion: 1 for each particle of
    /// `pp` and `pp_far` whose pairs count for GravStep, 0 for the others
    /// (empty otherwise: all count).
    pp_grav: Vec<f64>,
    pp_far_grav: Vec<f64>,
    pc_com: Vec<[f64; 3]>,
    pc_mom: Vec<Moments>,
    /// Order-5 and order-6 moments of the accepted cells (at order 5 and
    /// 6 only), parallel to `pc_mom`.
    pc_high: Vec<HighMoments>,
    /// [`Precision::Mixed`] (in place of `pc_mom`): the accepted cells'
    /// scaled f32 moments and, per cell, `[1/h, m/h, m/h^2]`, `h` the
    /// cell's `b_max` (see [`push_scaled`]), parallel to `pc_com`.
    pc_mom32: Vec<ScaledMoments32>,
    pc_scale: Vec<[f64; 3]>,
    /// Where the group's own particles start in `pp` (self-pairs are
    /// skipped there), `usize::MAX` until its first bucket is opened.
    own_start: usize,
    /// The relative criterion's `(alpha, smallest previous |a|)`.
    rel: Option<(f64, f64)>,
    stats: WalkStats,
    /// With tracking: the largest `m (b/d)^(p+1) / d^2` over the cells
    /// theta accepted (0 otherwise).
    term_max: f64,
    /// What the traversal stopped at, if it did.
    waiting: Option<Wait>,
}

/// Walk every bucket of `src.local` that holds a target (`active[k]` for
/// tree position k, or all when `None`) and return the interactions of
/// every tree particle (zero for non-targets), in tree order.
pub fn walk(
    src: &WalkSources<'_>,
    params: &WalkParams,
    active: Option<&[bool]>,
) -> (Vec<Interaction>, WalkStats) {
    let groups = walk_groups(src.local, active, params.n_group);
    let per_bucket = walk_list::<false>(src, params, active, &groups);
    assemble(src.local, per_bucket)
}

/// The relative criterion ([`WalkParams::rel_tol`], `alpha`) without
/// previous accelerations, as GADGET starts a run: a first walk at theta
/// alone gives each target's `|a|` (over G) through `a_first`, which the
/// caller computes from the first walk's interactions (adding, say, the
/// Ewald correction); then only the buckets where some cell theta accepted
/// fails the relative criterion at those `|a|` are walked again with it.
/// Every other bucket's lists would come out the same, so the result is
/// the same bits as a second walk of every bucket with
/// `WalkSources::a_old` = the first walk's `|a|`, for a fraction of its
/// cost (docs/gravity.md, "The worst particle of lambs"). The statistics
/// are those of that full second walk, plus [`WalkStats::refined_buckets`].
pub fn walk_refined(
    src: &WalkSources<'_>,
    params: &WalkParams,
    active: Option<&[bool]>,
    a_first: &dyn Fn(&[Interaction]) -> Vec<f64>,
) -> (Vec<Interaction>, WalkStats) {
    let Some(alpha) = params.rel_tol else {
        return walk(src, params, active);
    };
    let tree = src.local;
    let buckets = walk_groups(tree, active, params.n_group);
    let theta_only = WalkParams {
        rel_tol: None,
        ..*params
    };
    let mut per_bucket = walk_list::<true>(src, &theta_only, active, &buckets);
    let first = in_tree_order(tree, &per_bucket);
    let a_old = a_first(&first);
    assert_eq!(a_old.len(), tree.sources.len(), "one |a| per tree particle");
    // A bucket whose largest accepted term passes at its smallest |a| keeps
    // its first walk. The margin (far above the few ulps by which the
    // quotient can differ from `relative_ok`'s product form) only ever
    // walks a bucket again that would not change: the flag is never missed.
    let again: Vec<usize> = per_bucket
        .iter()
        .enumerate()
        .filter(|(_, w)| {
            let c = &tree.cells[w.bucket as usize];
            let a_min = (c.first as usize..(c.first + c.count) as usize)
                .filter(|&k| active.is_none_or(|act| act[k]))
                .map(|k| a_old[k])
                .fold(f64::INFINITY, f64::min);
            w.term_max > alpha * a_min * (1.0 - 1e-12)
        })
        .map(|(i, _)| i)
        .collect();
    let src2 = WalkSources {
        a_old: Some(&a_old),
        ..*src
    };
    let redo: Vec<u32> = again.iter().map(|&i| per_bucket[i].bucket).collect();
    let second = walk_list::<false>(&src2, params, active, &redo);
    for (i, w) in again.into_iter().zip(second) {
        per_bucket[i] = BucketWalk {
            stats: WalkStats {
                refined_buckets: 1,
                ..w.stats
            },
            ..w
        };
    }
    assemble(tree, per_bucket)
}

/// One group's walk.
struct BucketWalk {
    /// The group's cell.
    bucket: u32,
    /// Its particles' interactions.
    out: Vec<Interaction>,
    stats: WalkStats,
    /// With tracking: the largest `m (b/d)^(p+1) / d^2` over the cells
    /// theta accepted (0 otherwise).
    term_max: f64,
}

/// The walk groups of `tree` holding at least one target, in tree order:
/// the highest cells of at most `n_group` particles at least half of
/// them targets, else buckets. One traversal, opened against the group's
/// bounding box, serves all of a group's targets (as PKDGRAV and GADGET-4
/// walk per group): the criterion then holds for every one of its
/// buckets, so the forces are at least as accurate as per bucket, with
/// fewer traversals and longer lists (docs/gravity.md, "Walk groups").
/// A cell with fewer targets is split further, so that a few active
/// particles do not pay a big group's longer lists. With `n_group` at
/// most the bucket size every bucket is a group: the walk per bucket.
pub fn walk_groups(tree: &Tree, active: Option<&[bool]>, n_group: usize) -> Vec<u32> {
    let mut groups = Vec::new();
    let mut stack: Vec<u32> = if tree.cells.is_empty() {
        Vec::new()
    } else {
        vec![0]
    };
    // Preorder (left child first), so the groups come out in tree order.
    while let Some(i) = stack.pop() {
        let c = &tree.cells[i as usize];
        let targets = || match active {
            None => c.count as usize,
            Some(a) => a[c.first as usize..(c.first + c.count) as usize]
                .iter()
                .filter(|&&x| x)
                .count(),
        };
        if c.is_leaf() {
            if targets() > 0 {
                groups.push(i);
            }
        } else if c.count as usize <= n_group && 2 * targets() >= c.count as usize {
            groups.push(i);
        } else {
            stack.push(c.right);
            stack.push(i + 1);
        }
    }
    groups
}

/// Groups one worker keeps in flight when the walk reads other ranks'
/// elements: when every one of them waits for a line, the worker blocks on
/// the oldest's. A group's own work is 40-60 us at 10^6 particles, a round
/// trip 140-200 us, and a group near the domain's edge descends through
/// several remote lines in turn; neighbouring groups wait on the same
/// lines. Measured on 10^6 Plummer, 2 ranks x 1 thread: blocked reads per
/// rank 4,900-5,100 (0.78-0.96 s) walking one group at a time, 900-1,400
/// with 8 in flight, 170-280 (0.03-0.09 s) with 64 (docs/parallel.md).
const IN_FLIGHT: usize = 64;

/// The most groups per rayon task of a walk that reads other ranks'
/// elements: the groups in flight are drawn from one task's, so each
/// task's end drains them (with 128 per task and 32 in flight, 900-1,000
/// reads per rank still blocked; with 1024, 270-460).
const GROUPS_PER_TASK_MAX: usize = 1024;

/// How far [`GroupWalk::traverse`] went.
enum Step {
    /// The traversal is complete.
    Done,
    /// It stopped at a remote element not yet arrived (`moved`: after
    /// visiting at least one node).
    Stalled { moved: bool },
}

/// Walk `buckets` in parallel (`TRACK`: also find each one's largest
/// accepted term, for [`walk_refined`]; only without the relative
/// criterion), in their order.
fn walk_list<const TRACK: bool>(
    src: &WalkSources<'_>,
    params: &WalkParams,
    active: Option<&[bool]>,
    buckets: &[u32],
) -> Vec<BucketWalk> {
    let remote = src.remote_cells.is_some() || src.remote_sources.is_some();
    if !remote {
        return buckets
            .par_iter()
            .map_init(
                || (Worker::new(false), GroupWalk::default()),
                |(w, g), &b| {
                    g.start(src, params, active, b);
                    let done = matches!(g.step::<TRACK>(src, params, w), Step::Done);
                    debug_assert!(done, "a walk with nothing remote never waits");
                    g.finish(src, params, active, w)
                },
            )
            .collect();
    }
    // Big tasks, but at least 8 per thread for the balance.
    let per_task =
        (buckets.len() / (8 * rayon::current_num_threads())).clamp(IN_FLIGHT, GROUPS_PER_TASK_MAX);
    buckets
        .par_chunks(per_task)
        .map_init(
            || (Worker::new(true), Vec::new()),
            |(w, pool), chunk| walk_in_flight::<TRACK>(src, params, active, chunk, w, pool),
        )
        .flatten_iter()
        .collect()
}

/// Walk `groups` on one worker with up to [`IN_FLIGHT`] in progress: each
/// traversal runs until it would wait for a remote line, then the next
/// one runs; when none can go on, the worker waits for the oldest's line.
/// Each group's traversal visits its nodes in the order of an
/// uninterrupted walk, so the results are the same bits. `pool` keeps the
/// groups' list storage from task to task.
fn walk_in_flight<'a, const TRACK: bool>(
    src: &WalkSources<'a>,
    params: &WalkParams,
    active: Option<&[bool]>,
    groups: &[u32],
    w: &mut Worker<'a>,
    pool: &mut Vec<GroupWalk>,
) -> Vec<BucketWalk> {
    let mut done: Vec<Option<BucketWalk>> = Vec::new();
    done.resize_with(groups.len(), || None);
    // (position in `groups`, walk), oldest first.
    let mut flight: Vec<(usize, GroupWalk)> = Vec::with_capacity(IN_FLIGHT);
    let mut next = 0;
    loop {
        while flight.len() < IN_FLIGHT && next < groups.len() {
            let mut g = pool.pop().unwrap_or_default();
            g.start(src, params, active, groups[next]);
            flight.push((next, g));
            next += 1;
        }
        if flight.is_empty() {
            break;
        }
        let mut moved = false;
        let mut j = 0;
        while j < flight.len() {
            match flight[j].1.step::<TRACK>(src, params, w) {
                Step::Done => {
                    let (k, mut g) = flight.remove(j);
                    done[k] = Some(g.finish(src, params, active, w));
                    pool.push(g);
                    moved = true;
                }
                Step::Stalled { moved: m } => {
                    moved |= m;
                    j += 1;
                }
            }
        }
        // The lines this sweep asked for leave together, and the caches
        // answer what other ranks asked of this one meanwhile.
        src.flush();
        if !moved {
            // Every group waits: block on the line asked for longest ago.
            flight[0].1.wait(src, w);
        }
    }
    done.into_iter()
        .map(|d| d.expect("every group of the task was walked"))
        .collect()
}

/// Every tree particle's interactions (zero for non-targets) and the
/// summed statistics, in bucket order.
fn assemble(tree: &Tree, per_bucket: Vec<BucketWalk>) -> (Vec<Interaction>, WalkStats) {
    let result = in_tree_order(tree, &per_bucket);
    let mut stats = WalkStats::default();
    for w in &per_bucket {
        stats.merge(&w.stats);
    }
    (result, stats)
}

/// The groups' interactions (`groups` in tree order, as [`walk_groups`]
/// gives them) at their particles' tree positions, zero elsewhere. Written
/// in parallel (the copy on one thread was 2 percent of a 10^6-particle
/// force calculation on 2 threads); each value is copied, so the same bits.
fn in_tree_order(tree: &Tree, groups: &[BucketWalk]) -> Vec<Interaction> {
    // Zero bits are `Interaction::default()`, the non-targets' value.
    let mut out = benzine_mdl::memory::large_zeroed_vec(tree.sources.len());
    place_groups(tree, &mut out, 0, groups);
    out
}

/// [`in_tree_order`] for the tree positions `first..first + out.len()`,
/// which hold every particle of `groups` (in tree order): halves of the
/// groups in parallel, down to runs of [`PLACE_RUN`].
fn place_groups(tree: &Tree, out: &mut [Interaction], first: usize, groups: &[BucketWalk]) {
    if groups.len() <= PLACE_RUN {
        for w in groups {
            let c = &tree.cells[w.bucket as usize];
            let start = c.first as usize - first;
            out[start..start + c.count as usize].copy_from_slice(&w.out);
        }
        return;
    }
    let (lo, hi) = groups.split_at(groups.len() / 2);
    let split = tree.cells[hi[0].bucket as usize].first as usize - first;
    let (out_lo, out_hi) = out.split_at_mut(split);
    rayon::join(
        || place_groups(tree, out_lo, first, lo),
        || place_groups(tree, out_hi, first + split, hi),
    );
}

/// Groups copied by one task of [`place_groups`] (a few thousand particles).
const PLACE_RUN: usize = 64;

impl GroupWalk {
    /// Start the walk of group `bucket` (a cell of the local tree), from
    /// the top of the tree once per replica offset.
    fn start(
        &mut self,
        src: &WalkSources<'_>,
        params: &WalkParams,
        active: Option<&[bool]>,
        bucket: u32,
    ) {
        let b = &src.local.cells[bucket as usize];
        self.bucket = bucket;
        // The relative criterion: the group's smallest previous |a| over
        // its targets.
        self.rel = params.rel_tol.map(|alpha| {
            let a = src
                .a_old
                .expect("the relative criterion without previous accelerations");
            let range = b.first as usize..(b.first + b.count) as usize;
            let a_min = range
                .filter(|&k| active.is_none_or(|act| act[k]))
                .map(|k| a[k])
                .fold(f64::INFINITY, f64::min);
            (alpha, a_min)
        });
        self.stack.clear();
        self.pp.clear();
        self.pp_far.clear();
        self.pp_grav.clear();
        self.pp_far_grav.clear();
        self.pc_com.clear();
        self.pc_mom.clear();
        self.pc_high.clear();
        self.pc_mom32.clear();
        self.pc_scale.clear();
        self.own_start = usize::MAX;
        self.stats = WalkStats {
            buckets: 1,
            ..WalkStats::default()
        };
        self.term_max = 0.0;
        self.waiting = None;
        if !src.top.cells.is_empty() {
            // Pushed in reverse, so the replicas are walked in list order.
            for oi in (0..src.replicas.len().max(1) as u32).rev() {
                self.stack.push((Node::Top(0), oi));
            }
        }
    }

    /// [`GroupWalk::traverse`], monomorphised on the relative criterion,
    /// so that a walk without it pays nothing for it (measured: 10 percent
    /// of the 65,536-particle step when it was a run-time test).
    #[inline]
    fn step<'a, const TRACK: bool>(
        &mut self,
        src: &WalkSources<'a>,
        params: &WalkParams,
        w: &mut Worker<'a>,
    ) -> Step {
        if params.rel_tol.is_some() {
            self.traverse::<true, false>(src, params, w)
        } else {
            self.traverse::<false, TRACK>(src, params, w)
        }
    }

    /// Go on with the traversal until it is complete, or until the next
    /// node needs a remote element whose line has not arrived (then
    /// [`GroupWalk::waiting`] names it, the node stays on the stack and
    /// nothing of it has been listed).
    fn traverse<'a, const REL: bool, const TRACK: bool>(
        &mut self,
        src: &WalkSources<'a>,
        params: &WalkParams,
        w: &mut Worker<'a>,
    ) -> Step {
        let me = src.me.0 as u32;
        let tree = src.local;
        let b = &tree.cells[self.bucket as usize];
        let inv_theta = OPENING_CALIBRATION / params.theta;
        let inv_theta_big = OPENING_CALIBRATION / params.theta.min(REPLICA_BIG_THETA);
        let big_cell = REPLICA_BIG_CELL * src.box_size;
        let rel = self.rel.filter(|_| REL);
        let mixed = params.precision == Precision::Mixed && params.order <= 4;
        let high = if params.order > 4 {
            Some(
                src.high
                    .expect("a walk beyond order 4 without high moments"),
            )
        } else {
            None
        };
        let group_end = b.first + b.count;
        let offsets: &[[f64; 3]] = if src.replicas.is_empty() {
            &[[0.0; 3]]
        } else {
            src.replicas
        };
        // GravStep's closest pairs must not depend on the relative
        // criterion (whose previous accelerations a restart does not have):
        // they are those theta alone would give. A cell theta accepts but
        // the relative criterion opens would be a multipole under theta
        // alone, so the pairs below it do not count; one theta would sum as
        // pairs (a small cell) still counts.
        let grav_weights = REL && params.grav_step;
        let Worker {
            memo_cells,
            memo_sources,
            scaled_remote,
            ..
        } = w;
        let mut moved = false;
        while let Some(&(node, tagged)) = self.stack.last() {
            let (oi, grav) = (tagged & !NO_GRAV, tagged & NO_GRAV == 0);
            // Unshifted (the non-periodic walk's bits) unless o is a replica.
            let o = &offsets[oi as usize];
            let shifted = *o != [0.0; 3];
            let c = match node {
                Node::Top(i) => &src.top.cells[i as usize],
                Node::Local(r, i) if r == me => &tree.cells[i as usize],
                Node::Local(r, i) => {
                    let cache = src.remote_cells.expect("remote cell without a cache");
                    match memo_cells.try_get_ref(cache, r, i) {
                        Some(c) => c,
                        None => {
                            self.waiting = Some(Wait::Cell(r, i));
                            return Step::Stalled { moved };
                        }
                    }
                }
            };
            let com = if shifted {
                [c.com[0] + o[0], c.com[1] + o[1], c.com[2] + o[2]]
            } else {
                c.com
            };
            let d2 = b.dist2_to_box(com);
            let inv = if shifted && c.b_max > big_cell {
                inv_theta_big
            } else {
                inv_theta
            };
            let r_open = (c.b_max * inv).max(c.b_max + b.eps_max + c.eps_max);
            let theta_accepts = d2 >= r_open * r_open && d2 > c.b_max * c.b_max;
            let as_pairs = matches!(node, Node::Local(..)) && c.count <= small_cell(params.order);
            if TRACK && theta_accepts {
                // A maximum: the same if a stalled node is visited again.
                self.term_max = self
                    .term_max
                    .max(c.moments.m * neglected_ratio(c.b_max, d2, params.order) / d2);
            }
            if theta_accepts
                && (!REL
                    || rel.is_none_or(|(alpha, a_min)| {
                        relative_ok(c.moments.m, c.b_max, d2, params.order, alpha, a_min)
                    }))
            {
                match node {
                    // A cell of a few particles costs less as particle–particle
                    // interactions than as one multipole (and is then exact).
                    Node::Local(r, _) if as_pairs => {
                        if let Err(k) = push_particles(
                            src,
                            memo_sources,
                            &mut self.pp_far,
                            r,
                            c,
                            shifted.then_some(o),
                        ) {
                            self.waiting = Some(Wait::Source(r, k));
                            return Step::Stalled { moved };
                        }
                        if grav_weights {
                            let w = if grav { 1.0 } else { 0.0 };
                            self.pp_far_grav.resize(self.pp_far.len(), w);
                        }
                    }
                    _ => {
                        // The one read here that may wait comes first.
                        let hm = match &high {
                            None => None,
                            Some(h) => Some(match node {
                                Node::Top(i) => h.top[i as usize],
                                Node::Local(r, i) if r == me => h.local[i as usize],
                                Node::Local(r, i) => {
                                    let cache =
                                        h.remote.expect("remote high moments without a cache");
                                    match cache.try_get(Rank(r as usize), i as usize) {
                                        Some(v) => v,
                                        None => {
                                            self.waiting = Some(Wait::High(r, i));
                                            return Step::Stalled { moved };
                                        }
                                    }
                                }
                            }),
                        };
                        self.pc_com.push(com);
                        if mixed {
                            // The local cells' f32 moments were made before
                            // the walk, the remote ones at their first
                            // acceptance here (the same values push_scaled
                            // would make).
                            let made = match node {
                                Node::Local(r, i) if r == me => src.scaled32.get(i as usize),
                                Node::Local(r, i) if c.b_max > 0.0 => {
                                    Some(scaled_remote.get(r, i, c))
                                }
                                _ => None,
                            };
                            push_scaled(
                                &mut self.pc_mom32,
                                &mut self.pc_scale,
                                &c.moments,
                                (c.b_max, d2),
                                made,
                            );
                        } else {
                            self.pc_mom.push(c.moments);
                        }
                        if let Some(hm) = hm {
                            self.pc_high.push(hm);
                        }
                    }
                }
                self.stack.pop();
                self.stats.cells_opened += 1;
                moved = true;
                continue;
            }
            // Opened: by theta, or by the relative criterion alone.
            let grav = !REL || (grav && (as_pairs || !theta_accepts));
            let oi = if grav { oi } else { oi | NO_GRAV };
            match node {
                Node::Top(i) => {
                    self.stack.pop();
                    if c.is_leaf() {
                        self.stack
                            .push((Node::Local(src.top.rank[i as usize], 0), oi));
                    } else {
                        self.stack.push((Node::Top(c.right), oi));
                        self.stack.push((Node::Top(i + 1), oi));
                    }
                }
                Node::Local(r, i) => {
                    if c.is_leaf() {
                        if r == me
                            && !shifted
                            && c.first >= b.first
                            && c.first < group_end
                            && self.own_start == usize::MAX
                        {
                            debug_assert_eq!(c.first, b.first, "a group's first bucket first");
                            self.own_start = self.pp.len();
                        }
                        if let Err(k) = push_particles(
                            src,
                            memo_sources,
                            &mut self.pp,
                            r,
                            c,
                            shifted.then_some(o),
                        ) {
                            self.waiting = Some(Wait::Source(r, k));
                            return Step::Stalled { moved };
                        }
                        if grav_weights {
                            let w = if grav { 1.0 } else { 0.0 };
                            self.pp_grav.resize(self.pp.len(), w);
                        }
                        self.stack.pop();
                    } else {
                        let (right, first, count) = (c.right, c.first, c.count);
                        self.stack.pop();
                        self.stack.push((Node::Local(r, right), oi));
                        self.stack.push((Node::Local(r, i + 1), oi));
                        if r != me {
                            prefetch_below(src, memo_cells, memo_sources, r, right, first, count);
                        } else {
                            // The children's fields and f32 moments are
                            // the walk's first loads of each, and its
                            // hottest (docs/parallel.md, "Sums in
                            // registers", the prefetching).
                            if let Some(c) = tree.cells.get(right as usize) {
                                benzine_mdl::memory::prefetch(c, 3);
                            }
                            if mixed {
                                for k in [i + 1, right] {
                                    if let Some(m) = src.scaled32.get(k as usize) {
                                        benzine_mdl::memory::prefetch(m, 2);
                                    }
                                }
                            }
                        }
                    }
                }
            }
            self.stats.cells_opened += 1;
            moved = true;
        }
        self.waiting = None;
        Step::Done
    }

    /// Block until the element [`GroupWalk::traverse`] stopped at has
    /// arrived (it is then in the worker's memo or the cache).
    fn wait<'a>(&self, src: &WalkSources<'a>, w: &mut Worker<'a>) {
        match self
            .waiting
            .expect("a stalled group names what it waits for")
        {
            Wait::Cell(r, i) => {
                let cache = src.remote_cells.expect("remote cell without a cache");
                w.memo_cells.get_ref(cache, r, i);
            }
            Wait::Source(r, k) => {
                let cache = src.remote_sources.expect("remote particle without a cache");
                w.memo_sources.get_ref(cache, r, k);
            }
            Wait::High(r, i) => {
                let cache = src
                    .high
                    .and_then(|h| h.remote)
                    .expect("remote high moments without a cache");
                cache.get(Rank(r as usize), i as usize);
            }
        }
    }

    /// Evaluate the group's lists at its active targets (the traversal is
    /// complete) and hand over its interactions.
    fn finish(
        &mut self,
        src: &WalkSources<'_>,
        params: &WalkParams,
        active: Option<&[bool]>,
        w: &mut Worker<'_>,
    ) -> BucketWalk {
        let tree = src.local;
        let b = &tree.cells[self.bucket as usize];
        let own_start = self.own_start;
        let mixed = params.precision == Precision::Mixed && params.order <= 4;
        debug_assert!(own_start != usize::MAX, "a group always opens itself");
        debug_assert!(
            self.pp.len() >= own_start + b.count as usize
                && self.pp[own_start..own_start + b.count as usize]
                    == tree.sources[b.first as usize..(b.first + b.count) as usize],
            "a group's particles are contiguous in its pp list"
        );
        let mut stats = self.stats;
        let mut out = vec![Interaction::default(); b.count as usize];
        let n_pp = (self.pp.len() - 1 + self.pp_far.len()) as u32;
        let n_pc = self.pc_com.len() as u32;
        let targets = &mut w.targets;
        targets.clear();
        targets.extend((0..b.count).filter(|&k| active.is_none_or(|a| a[(b.first + k) as usize])));
        // The active targets in chunks of LANES: each lane is one target
        // particle, so the lane loops below are independent per lane (no
        // reassociated sums) and vectorise; the bits do not depend on the
        // vector width, nor on which other targets share the chunk. The
        // f32 particle–cell kernel takes two chunks at once where there
        // are two (16 f32 lanes fill an AVX-512 vector; each target's
        // arithmetic is the same, so the same bits).
        let load = |chunk: usize| {
            let n = (targets.len() - chunk).min(LANES);
            let mut t = Lanes::default();
            let mut skip = [0usize; LANES];
            for l in 0..LANES {
                // Padding lanes repeat the chunk's last particle; their
                // results are discarded.
                let k = targets[chunk + l.min(n - 1)] as usize;
                skip[l] = own_start + k;
                let s = &tree.sources[b.first as usize + k];
                t.x[l] = s.pos[0];
                t.y[l] = s.pos[1];
                t.z[l] = s.pos[2];
                t.eps[l] = s.eps;
                t.m[l] = s.mass;
            }
            (t, skip, n)
        };
        let pp = |t: &Lanes, skip: &[usize; LANES], acc: &mut Accumulators| {
            if params.grav_step {
                eval_pp::<true>(t, &self.pp, &self.pp_grav, skip, acc);
                eval_pp_far::<true>(t, &self.pp_far, &self.pp_far_grav, acc);
            } else {
                eval_pp::<false>(t, &self.pp, &[], skip, acc);
                eval_pp_far::<false>(t, &self.pp_far, &[], acc);
            }
        };
        let (com, m32, sc) = (&self.pc_com, &self.pc_mom32, &self.pc_scale);
        let mut chunk = 0;
        while chunk < targets.len() {
            // How many chunks share one pass of the f32 kernel: two (16
            // lanes) where two remain. (Four, 32 lanes, were 1.5 times
            // slower: their offsets were compiled to gathers, and the
            // kernel ran its two vectors one after the other anyway.)
            let width = if mixed && targets.len() - chunk > LANES {
                2
            } else {
                1
            };
            let mut ts: [Lanes; 2] = Default::default();
            let mut accs: [Accumulators; 2] = Default::default();
            let mut ns = [0usize; 2];
            for h in 0..width {
                let (t, skip, n) = load(chunk + h * LANES);
                pp(&t, &skip, &mut accs[h]);
                ts[h] = t;
                ns[h] = n;
            }
            match (width, params.order) {
                (2, 1) => eval_pc_mixed_wide::<1, 2, 16>(&ts, com, m32, sc, &mut accs),
                (2, 2) => eval_pc_mixed_wide::<2, 2, 16>(&ts, com, m32, sc, &mut accs),
                (2, 3) => eval_pc_mixed_wide::<3, 2, 16>(&ts, com, m32, sc, &mut accs),
                (2, _) => eval_pc_mixed_wide::<4, 2, 16>(&ts, com, m32, sc, &mut accs),
                _ => {
                    let (t, acc) = (&ts[0], &mut accs[0]);
                    match params.order {
                        1 if mixed => eval_pc_mixed::<1>(t, com, m32, sc, acc),
                        2 if mixed => eval_pc_mixed::<2>(t, com, m32, sc, acc),
                        3 if mixed => eval_pc_mixed::<3>(t, com, m32, sc, acc),
                        4 if mixed => eval_pc_mixed::<4>(t, com, m32, sc, acc),
                        1 => eval_pc::<1>(t, com, &self.pc_mom, acc),
                        2 => eval_pc::<2>(t, com, &self.pc_mom, acc),
                        3 => eval_pc::<3>(t, com, &self.pc_mom, acc),
                        4 => eval_pc::<4>(t, com, &self.pc_mom, acc),
                        5 => eval_pc_high::<5>(t, com, &self.pc_mom, &self.pc_high, acc),
                        _ => eval_pc_high::<6>(t, com, &self.pc_mom, &self.pc_high, acc),
                    }
                }
            }
            for h in 0..width {
                let (start, n, acc) = (chunk + h * LANES, ns[h], &accs[h]);
                for l in 0..n {
                    let k = targets[start + l] as usize;
                    out[k] = Interaction {
                        acc: [
                            acc.pp_x[l] + acc.pc_x[l],
                            acc.pp_y[l] + acc.pc_y[l],
                            acc.pp_z[l] + acc.pc_z[l],
                        ],
                        pot: acc.pp_phi[l] + acc.pc_phi[l],
                        n_pp,
                        n_pc,
                        pair_rho_max: acc.pp_rho[l],
                    };
                    stats.targets += 1;
                    stats.pp += u64::from(n_pp);
                    stats.pp_far += self.pp_far.len() as u64;
                    stats.pc += u64::from(n_pc);
                }
            }
            chunk += width * LANES;
        }
        BucketWalk {
            bucket: self.bucket,
            out,
            stats,
            term_max: self.term_max,
        }
    }
}

/// Accepted cells with at most this many particles are evaluated particle
/// by particle: at order 1 to 3 where the pairs cost less than the
/// multipole (a softened pair costs about 45 flops), at order 4 up to
/// [`SMALL_CELL_ORDER4`] for accuracy (see the module docs), at orders 5
/// and 6 up to [`SMALL_CELL_HIGH`].
#[inline]
fn small_cell(order: u8) -> u32 {
    match order {
        1 => 1,
        2 => 2,
        3 => 3,
        4 => SMALL_CELL_ORDER4,
        _ => SMALL_CELL_HIGH,
    }
}

/// The largest accepted cell evaluated as particle–particle interactions
/// at order 4. A hexadecapole costs about 220 flops and a softened pair
/// about 45, so pairs are cheaper below about 4 particles; at 8 (a full
/// bucket) they cost 5 percent more flops in all and cut the lambs RMS
/// error from 1.46e-3 to 9.0e-4 (at 16: 40 percent more time, 5.1e-4).
/// Measured on GASOLINE's lambs particles and the 65,536-particle Plummer
/// sphere at theta 0.7 (0.29 s -> 0.31 s, within the machine's noise).
pub const SMALL_CELL_ORDER4: u32 = 8;

/// The largest accepted cell evaluated as particle–particle interactions
/// at orders 5 and 6, where one multipole costs 400 to 700 flops. Measured
/// on 10^5 uniform periodic particles at theta 0.7, order 6: 16 takes the
/// same time as 8 (310 pp + 306 pc per particle become 538 pp + 287 pc)
/// and cuts the RMS error of the uniform and clustered test boxes by 10
/// to 20 percent (1.63e-3 -> 1.46e-3, 1.86e-4 -> 1.57e-4); 32 is 3 percent
/// slower.
pub const SMALL_CELL_HIGH: u32 = 16;

/// Remote cells of at most this many particles have their particles
/// prefetched when the walk opens them: below such a cell every child
/// either is opened down to its buckets or is a small cell summed as pairs,
/// so its particles are read soon. The lines of its first and last
/// particles are asked for (with the particle cache's lines of 32, a line
/// in between, when 64 particles straddle three, is left to the read that
/// needs it). Measured on the 10^6 Plummer sphere on 2 ranks, with the
/// right children prefetched in both cases: the demand misses (a round
/// trip each, the walk waiting) fell from about 3,270 to 500 per rank, for
/// 2.3 percent more bytes (docs/parallel.md, "Where two ranks lose").
const PREFETCH_PARTICLES_MAX: u32 = 64;

/// Start fetching, without waiting (see [`ReadCache::prefetch`]), what the
/// walk will read below the remote cell of rank `r` it just opened (right
/// child `right`, particles `first..first + count`): the line of the right
/// child, which is visited only after the whole left subtree, so the round
/// trip overlaps that walk; and, for a cell of at most
/// [`PREFETCH_PARTICLES_MAX`] particles, the lines of its first and last
/// particles. Elements the memos hold are skipped (their lines were
/// fetched already), which keeps the cache's lock and hash lookup off the
/// common path. Results do not change: the cache only ever returns exact
/// copies.
#[inline]
fn prefetch_below(
    src: &WalkSources<'_>,
    memo_cells: &Memo<Cell>,
    memo_sources: &Memo<Source>,
    r: u32,
    right: u32,
    first: u32,
    count: u32,
) {
    if !memo_cells.contains(r, right)
        && let Some(cache) = src.remote_cells
    {
        cache.prefetch(Rank(r as usize), right as usize);
    }
    let last = first + count - 1;
    if count <= PREFETCH_PARTICLES_MAX
        && !memo_sources.contains(r, last)
        && let Some(cache) = src.remote_sources
    {
        cache.prefetch(Rank(r as usize), first as usize);
        cache.prefetch(Rank(r as usize), last as usize);
    }
}

/// Append the particles of cell `c` of rank `r` to `pp`, shifted by the
/// replica offset if there is one; or, if a remote particle has not
/// arrived, leave `pp` as it was and return its index (its line is then on
/// its way).
#[inline]
fn push_particles<'a>(
    src: &WalkSources<'a>,
    memo: &mut Memo<'a, Source>,
    pp: &mut Vec<Source>,
    r: u32,
    c: &Cell,
    offset: Option<&[f64; 3]>,
) -> Result<(), u32> {
    let start = pp.len();
    if r as usize == src.me.0 {
        pp.extend_from_slice(&src.local.sources[c.first as usize..(c.first + c.count) as usize]);
    } else {
        let cache = src.remote_sources.expect("remote particle without a cache");
        memo.try_extend(cache, r, (c.first, c.first + c.count), pp)?;
    }
    if let Some(o) = offset {
        for s in &mut pp[start..] {
            for k in 0..3 {
                s.pos[k] += o[k];
            }
        }
    }
    Ok(())
}

/// Set in a stack entry's replica index when the pairs below the node do
/// not count for GravStep (replica indices are far below it).
const NO_GRAV: u32 = 1 << 31;

/// Target particles per evaluation chunk: one AVX-512 vector of f64, and
/// the default bucket size.
const LANES: usize = 8;

/// A chunk of target particles, one per lane.
#[derive(Default)]
struct Lanes {
    x: [f64; LANES],
    y: [f64; LANES],
    z: [f64; LANES],
    eps: [f64; LANES],
    m: [f64; LANES],
}

/// Per-lane sums, kept apart for particle–particle and particle–cell terms
/// so each is summed in list order. Each kernel adds into a local copy
/// and writes it back once: through the caller's `&mut` every term was
/// stored to memory and reloaded (docs/parallel.md, "Sums in registers").
#[derive(Clone, Copy, Default)]
struct Accumulators {
    pp_x: [f64; LANES],
    pp_y: [f64; LANES],
    pp_z: [f64; LANES],
    pp_phi: [f64; LANES],
    pp_rho: [f64; LANES],
    pc_x: [f64; LANES],
    pc_y: [f64; LANES],
    pc_z: [f64; LANES],
    pc_phi: [f64; LANES],
}

/// Particle–particle sums over `pp` for every lane; the pair
/// `(lane l, pp[skip[l]])` is the target itself and is masked out. With
/// `GRAV`, also the largest `(m_i + m_j) / r^3` per lane, over the sources
/// whose `grav_w` is 1 (all of them when `grav_w` is empty).
// Not inlined into the walk: compiled on its own, the lane loop keeps its
// vector code generation whatever the walk around it grows into.
#[inline(never)]
fn eval_pp<const GRAV: bool>(
    t: &Lanes,
    pp: &[Source],
    grav_w: &[f64],
    skip: &[usize; LANES],
    out: &mut Accumulators,
) {
    // A local copy of the sums (see [`Accumulators`]).
    let mut sums = *out;
    let acc = &mut sums;
    for (j, s) in pp.iter().enumerate() {
        let gw = grav_w.get(j).copied().unwrap_or(1.0);
        let (mut dx, mut dy, mut dz) = ([0.0; LANES], [0.0; LANES], [0.0; LANES]);
        let (mut r2, mut eps) = ([0.0; LANES], [0.0; LANES]);
        let mut far = 1u32;
        for l in 0..LANES {
            dx[l] = t.x[l] - s.pos[0];
            dy[l] = t.y[l] - s.pos[1];
            dz[l] = t.z[l] - s.pos[2];
            r2[l] = dx[l] * dx[l] + dy[l] * dy[l] + dz[l] * dz[l];
            eps[l] = pair_eps(t.eps[l], s.eps);
            // As `p2p_select` tests it (a NaN is not far).
            far &= u32::from(r2[l] >= 4.0 * eps[l] * eps[l]);
        }
        // Most opened buckets' particles are outside every lane's kernel
        // (2 eps): then `p2p_select` would return its Newtonian branch, so
        // that branch alone, computed as there, gives the same bits without
        // the spline's two polynomials and division (docs/gravity.md,
        // "The pair kernels"). Two lane loops on purpose: one loop with the
        // branch inside was not unswitched and took 1.5x the 65k step.
        if far == 1 {
            for l in 0..LANES {
                let rinv = if r2[l] > 0.0 { 1.0 / r2[l].sqrt() } else { 0.0 };
                let mr = s.mass * rinv;
                let (p, g) = (-mr, mr * rinv * rinv);
                let w = if j == skip[l] { 0.0 } else { 1.0 };
                add_pair::<GRAV>(
                    acc,
                    l,
                    w,
                    (p, g),
                    [dx[l], dy[l], dz[l]],
                    gw * w * (t.m[l] + s.mass),
                    rinv,
                );
            }
            continue;
        }
        for l in 0..LANES {
            let (p, g) = p2p_select(r2[l], s.mass, eps[l]);
            // A mask, not a branch, so the lane loop stays straight-line.
            let w = if j == skip[l] { 0.0 } else { 1.0 };
            // Coincident particles (r = 0) give no time-step limit here:
            // their softened force is finite.
            let rinv = if GRAV && r2[l] > 0.0 {
                1.0 / r2[l].sqrt()
            } else {
                0.0
            };
            add_pair::<GRAV>(
                acc,
                l,
                w,
                (p, g),
                [dx[l], dy[l], dz[l]],
                gw * w * (t.m[l] + s.mass),
                rinv,
            );
        }
    }
    *out = sums;
}

/// Add lane `l`'s pair term `(p, g)` at offset `d`, masked by `w`, to the
/// sums; with `GRAV` also `rho_w / r^3` (`rinv = 1 / r`) to its largest.
#[inline(always)]
fn add_pair<const GRAV: bool>(
    acc: &mut Accumulators,
    l: usize,
    w: f64,
    (p, g): (f64, f64),
    d: [f64; 3],
    rho_w: f64,
    rinv: f64,
) {
    acc.pp_phi[l] += w * p;
    acc.pp_x[l] -= w * g * d[0];
    acc.pp_y[l] -= w * g * d[1];
    acc.pp_z[l] -= w * g * d[2];
    if GRAV {
        acc.pp_rho[l] = acc.pp_rho[l].max(rho_w * rinv * rinv * rinv);
    }
}

/// Newtonian particle–particle sums over `pp` (particles of accepted
/// cells, all outside every lane's softening kernel, none the target
/// itself) for every lane; with `GRAV`, also the largest
/// `(m_i + m_j) / r^3`. Added to the same accumulators as [`eval_pp`],
/// after it, so each lane's sum runs in a fixed order.
#[inline(never)]
fn eval_pp_far<const GRAV: bool>(t: &Lanes, pp: &[Source], grav_w: &[f64], out: &mut Accumulators) {
    // A local copy of the sums (see [`Accumulators`]).
    let mut sums = *out;
    let acc = &mut sums;
    for (j, s) in pp.iter().enumerate() {
        let gw = grav_w.get(j).copied().unwrap_or(1.0);
        for l in 0..LANES {
            let dx = t.x[l] - s.pos[0];
            let dy = t.y[l] - s.pos[1];
            let dz = t.z[l] - s.pos[2];
            let r2 = dx * dx + dy * dy + dz * dz;
            // r2 > 0: the criterion keeps these pairs at least b_max apart
            // from the cell's centre of mass plus the softenings.
            let rinv = 1.0 / r2.sqrt();
            let mr = s.mass * rinv;
            let g = mr * rinv * rinv;
            acc.pp_phi[l] -= mr;
            acc.pp_x[l] -= g * dx;
            acc.pp_y[l] -= g * dy;
            acc.pp_z[l] -= g * dz;
            if GRAV {
                let rho = gw * (t.m[l] + s.mass) * rinv * rinv * rinv;
                acc.pp_rho[l] = acc.pp_rho[l].max(rho);
            }
        }
    }
    *out = sums;
}

/// Particle–cell sums for every lane at a fixed multipole order.
#[inline(never)]
fn eval_pc<const ORDER: u8>(t: &Lanes, com: &[[f64; 3]], mom: &[Moments], out: &mut Accumulators) {
    // A local copy of the sums (see [`Accumulators`]).
    let mut sums = *out;
    let acc = &mut sums;
    for (c, m) in com.iter().zip(mom) {
        for l in 0..LANES {
            let r = [t.x[l] - c[0], t.y[l] - c[1], t.z[l] - c[2]];
            let (p, a) = m2p_order::<ORDER>(r, m);
            acc.pc_phi[l] += p;
            acc.pc_x[l] += a[0];
            acc.pc_y[l] += a[1];
            acc.pc_z[l] += a[2];
        }
    }
    *out = sums;
}

/// [`eval_pc`] at order 5 or 6, with the cells' high moments: orders up
/// to 4 lane by lane as there, then the high terms for all lanes at once
/// ([`m2p_high_terms`]), each cell's in that order.
#[inline(never)]
fn eval_pc_high<const ORDER: u8>(
    t: &Lanes,
    com: &[[f64; 3]],
    mom: &[Moments],
    high: &[HighMoments],
    out: &mut Accumulators,
) {
    // A local copy of the sums (see [`Accumulators`]).
    let mut sums = *out;
    let acc = &mut sums;
    for ((c, m), h) in com.iter().zip(mom).zip(high) {
        let mut r = [[0.0; LANES]; 3];
        let mut phi = [0.0; LANES];
        let mut a = [[0.0; LANES]; 3];
        for l in 0..LANES {
            let rl = [t.x[l] - c[0], t.y[l] - c[1], t.z[l] - c[2]];
            let (p, al) = m2p_order::<4>(rl, m);
            for k in 0..3 {
                r[k][l] = rl[k];
                a[k][l] = al[k];
            }
            phi[l] = p;
        }
        m2p_high_terms::<ORDER, LANES>(&r, h, &mut phi, &mut a);
        for l in 0..LANES {
            acc.pc_phi[l] += phi[l];
            acc.pc_x[l] += a[0][l];
            acc.pc_y[l] += a[1][l];
            acc.pc_z[l] += a[2][l];
        }
    }
    *out = sums;
}

/// [`Precision::Mixed`]: an accepted cell's moments as the f32 kernel
/// reads them, scaled by `h` = its `b_max`, so the offsets `r / h` are
/// above 1 (the criterion accepts only `d > b_max`) and the scaled moments
/// at most about 1 ([`ScaledMoments32`]); a cell of coincident particles
/// (`b_max` 0: a point mass, its moments zero) takes its distance `d`
/// from the bucket (`d2`, positive). Stored beside them: `[1/h, m/h,
/// m/h^2]`. `made`: the cell's moments as [`scaled_moments32`] made them
/// before the walk (local cells), taken as they are when `b_max` > 0.
#[inline]
fn push_scaled(
    mom32: &mut Vec<ScaledMoments32>,
    scale: &mut Vec<[f64; 3]>,
    m: &Moments,
    (b_max, d2): (f64, f64),
    made: Option<&ScaledMoments32>,
) {
    let h = if b_max > 0.0 { b_max } else { d2.sqrt() };
    let ih = 1.0 / h;
    mom32.push(match made {
        // Made with h = b_max ([`scaled_moments32`]); a cell of coincident
        // particles is scaled by its distance here.
        Some(sm) if b_max > 0.0 => *sm,
        _ => ScaledMoments32::new(m, h),
    });
    scale.push([ih, m.m * ih, m.m * ih * ih]);
}

/// [`eval_pc`] in mixed precision ([`Precision::Mixed`]): the offset in
/// f64, scaled and rounded to f32, the expansion in f32
/// ([`m2p_order_f32`]), each term scaled back and added in f64 in list
/// order (so the bits do not depend on the thread count either). Three
/// lane loops per cell, so the f32 one has no f64 in it and vectorises at
/// f32's width (8 lanes per AVX2 vector; one loop mixing f64 and f32 was
/// vectorised 4 lanes wide, at f64's, and was slower than Double).
#[inline(never)]
fn eval_pc_mixed<const ORDER: u8>(
    t: &Lanes,
    com: &[[f64; 3]],
    mom: &[ScaledMoments32],
    scale: &[[f64; 3]],
    out: &mut Accumulators,
) {
    // A local copy of the sums (see [`Accumulators`]).
    let mut sums = *out;
    let acc = &mut sums;
    for ((c, m), &[ih, sp, sa]) in com.iter().zip(mom).zip(scale) {
        let mut r = [[0.0f32; LANES]; 3];
        for l in 0..LANES {
            r[0][l] = ((t.x[l] - c[0]) * ih) as f32;
            r[1][l] = ((t.y[l] - c[1]) * ih) as f32;
            r[2][l] = ((t.z[l] - c[2]) * ih) as f32;
        }
        let mut phi = [0.0f32; LANES];
        let mut a = [[0.0f32; LANES]; 3];
        for l in 0..LANES {
            let (p, al) = m2p_order_f32::<ORDER>([r[0][l], r[1][l], r[2][l]], m);
            phi[l] = p;
            a[0][l] = al[0];
            a[1][l] = al[1];
            a[2][l] = al[2];
        }
        for l in 0..LANES {
            acc.pc_phi[l] += sp * f64::from(phi[l]);
            acc.pc_x[l] += sa * f64::from(a[0][l]);
            acc.pc_y[l] += sa * f64::from(a[1][l]);
            acc.pc_z[l] += sa * f64::from(a[2][l]);
        }
    }
    *out = sums;
}

/// [`eval_pc_mixed`] for `K` chunks of targets at once (`t[..K]`,
/// `acc[..K]`), `W = K * LANES` f32 lanes: 16 (`K` 2) fill one AVX-512
/// vector (the f64 offsets and sums stay per chunk). Each lane does exactly what [`eval_pc_mixed`] does for its
/// target, so the same bits. Measured: docs/gravity.md, "Sixteen f32
/// lanes".
#[inline(never)]
fn eval_pc_mixed_wide<const ORDER: u8, const K: usize, const W: usize>(
    t: &[Lanes],
    com: &[[f64; 3]],
    mom: &[ScaledMoments32],
    scale: &[[f64; 3]],
    out: &mut [Accumulators],
) {
    debug_assert!(W == K * LANES && t.len() >= K && out.len() >= K);
    // A local copy of the sums (see [`Accumulators`]).
    let mut sums: [Accumulators; K] = std::array::from_fn(|h| out[h]);
    let acc = &mut sums[..];
    for ((c, m), &[ih, sp, sa]) in com.iter().zip(mom).zip(scale) {
        // Each chunk's offsets as in [`eval_pc_mixed`] (8 f64 lanes, one
        // vector), then placed side by side: indexing the wide array
        // directly from the chunk loop was compiled lane by lane, in
        // scalar f64 (three times the kernel's own instructions).
        let mut r = [[0.0f32; W]; 3];
        for (h, t) in t[..K].iter().enumerate() {
            let mut d = [[0.0f32; LANES]; 3];
            for l in 0..LANES {
                d[0][l] = ((t.x[l] - c[0]) * ih) as f32;
                d[1][l] = ((t.y[l] - c[1]) * ih) as f32;
                d[2][l] = ((t.z[l] - c[2]) * ih) as f32;
            }
            for (rk, dk) in r.iter_mut().zip(&d) {
                rk[h * LANES..(h + 1) * LANES].copy_from_slice(dk);
            }
        }
        let mut phi = [0.0f32; W];
        let mut a = [[0.0f32; W]; 3];
        for l in 0..W {
            let (p, al) = m2p_order_f32::<ORDER>([r[0][l], r[1][l], r[2][l]], m);
            phi[l] = p;
            a[0][l] = al[0];
            a[1][l] = al[1];
            a[2][l] = al[2];
        }
        for (h, acc) in acc[..K].iter_mut().enumerate() {
            for l in 0..LANES {
                acc.pc_phi[l] += sp * f64::from(phi[h * LANES + l]);
                acc.pc_x[l] += sa * f64::from(a[0][h * LANES + l]);
                acc.pc_y[l] += sa * f64::from(a[1][h * LANES + l]);
                acc.pc_z[l] += sa * f64::from(a[2][h * LANES + l]);
            }
        }
    }
    out[..K].copy_from_slice(&sums);
}

#[cfg(test)]
mod tests {
    use super::*;
    use benzine_mdl::CacheStats;
    use benzine_particles::plummer::plummer;
    use std::collections::HashSet;
    use std::sync::Mutex;
    use std::sync::atomic::{AtomicU64, Ordering};

    /// Two ranks' data read in place, in lines of [`TEST_LINE`] elements
    /// (a length the walk's memo must divide by, not shift); with `shy`,
    /// the first `try_get` of each element, and the first `try_line` of
    /// each line, say it has not arrived (as the MPI backend does for a
    /// line on its way), the next one and any `get` read it.
    struct Slices<'a, T> {
        data: [&'a [T]; 2],
        shy: bool,
        asked: Mutex<HashSet<(usize, usize)>>,
        nones: AtomicU64,
    }

    impl<'a, T> Slices<'a, T> {
        fn new(data: [&'a [T]; 2], shy: bool) -> Self {
            Slices {
                data,
                shy,
                asked: Mutex::new(HashSet::new()),
                nones: AtomicU64::new(0),
            }
        }
    }

    impl<T: bytemuck::Pod + Sync> ReadCache<T> for Slices<'_, T> {
        fn get(&self, rank: Rank, index: usize) -> T {
            self.asked.lock().unwrap().insert((rank.0, index));
            self.data[rank.0][index]
        }
        fn try_get(&self, rank: Rank, index: usize) -> Option<T> {
            if self.shy && self.asked.lock().unwrap().insert((rank.0, index)) {
                self.nones.fetch_add(1, Ordering::Relaxed);
                return None;
            }
            Some(self.data[rank.0][index])
        }
        fn line_len(&self) -> usize {
            TEST_LINE
        }
        fn line(&self, rank: Rank, index: usize) -> Line<'_, T> {
            let first = index / TEST_LINE * TEST_LINE;
            self.asked.lock().unwrap().insert((rank.0, first));
            let d = self.data[rank.0];
            Line::borrowed(first, &d[first..(first + TEST_LINE).min(d.len())])
        }
        fn try_line(&self, rank: Rank, index: usize) -> Option<Line<'_, T>> {
            let first = index / TEST_LINE * TEST_LINE;
            if self.shy && self.asked.lock().unwrap().insert((rank.0, first)) {
                self.nones.fetch_add(1, Ordering::Relaxed);
                return None;
            }
            Some(self.line(rank, index))
        }
        fn len_of(&self, rank: Rank) -> usize {
            self.data[rank.0].len()
        }
        fn stats(&self) -> CacheStats {
            CacheStats::default()
        }
    }

    /// The line length of [`Slices`].
    const TEST_LINE: usize = 5;

    /// The f32 kernel on two and on four chunks at once (the walk uses
    /// two) gives each target the bits of the kernel on one chunk, at
    /// orders 1 to 4.
    #[test]
    fn wide_f32_kernels_give_the_bits_of_eight_lanes() {
        let p = plummer(3000, 1.0, 1.0, 0.01, 5);
        let tree = Tree::build(&p.pos, &p.mass, &p.eps, 8);
        let mut t: [Lanes; 4] = Default::default();
        for (h, t) in t.iter_mut().enumerate() {
            for l in 0..LANES {
                let s = &tree.sources[37 * (h * LANES + l)];
                (t.x[l], t.y[l], t.z[l]) = (s.pos[0], s.pos[1], s.pos[2]);
            }
        }
        // Cells at least twice their b_max from every target.
        let far = |c: &Cell| {
            t.iter().all(|t| {
                (0..LANES).all(|l| {
                    let d = [t.x[l] - c.com[0], t.y[l] - c.com[1], t.z[l] - c.com[2]];
                    d.iter().map(|x| x * x).sum::<f64>() > 4.0 * c.b_max * c.b_max
                })
            })
        };
        let (mut com, mut m32, mut sc) = (Vec::new(), Vec::new(), Vec::new());
        for c in tree.cells.iter().filter(|c| c.b_max > 0.0 && far(c)) {
            com.push(c.com);
            push_scaled(&mut m32, &mut sc, &c.moments, (c.b_max, 1.0), None);
        }
        assert!(com.len() > 100, "{} cells", com.len());
        let bits =
            |a: &Accumulators| [a.pc_x, a.pc_y, a.pc_z, a.pc_phi].map(|v| v.map(f64::to_bits));
        for order in 1..=4u8 {
            let mut one: [Accumulators; 4] = Default::default();
            for h in 0..4 {
                match order {
                    1 => eval_pc_mixed::<1>(&t[h], &com, &m32, &sc, &mut one[h]),
                    2 => eval_pc_mixed::<2>(&t[h], &com, &m32, &sc, &mut one[h]),
                    3 => eval_pc_mixed::<3>(&t[h], &com, &m32, &sc, &mut one[h]),
                    _ => eval_pc_mixed::<4>(&t[h], &com, &m32, &sc, &mut one[h]),
                }
                assert!(
                    one[h].pc_phi.iter().all(|&x| x < 0.0),
                    "order {order}: potentials"
                );
            }
            let mut two: [Accumulators; 4] = Default::default();
            let mut four: [Accumulators; 4] = Default::default();
            for pair in 0..2 {
                let (t, a) = (&t[2 * pair..], &mut two[2 * pair..]);
                match order {
                    1 => eval_pc_mixed_wide::<1, 2, 16>(t, &com, &m32, &sc, a),
                    2 => eval_pc_mixed_wide::<2, 2, 16>(t, &com, &m32, &sc, a),
                    3 => eval_pc_mixed_wide::<3, 2, 16>(t, &com, &m32, &sc, a),
                    _ => eval_pc_mixed_wide::<4, 2, 16>(t, &com, &m32, &sc, a),
                }
            }
            match order {
                1 => eval_pc_mixed_wide::<1, 4, 32>(&t, &com, &m32, &sc, &mut four),
                2 => eval_pc_mixed_wide::<2, 4, 32>(&t, &com, &m32, &sc, &mut four),
                3 => eval_pc_mixed_wide::<3, 4, 32>(&t, &com, &m32, &sc, &mut four),
                _ => eval_pc_mixed_wide::<4, 4, 32>(&t, &com, &m32, &sc, &mut four),
            }
            for h in 0..4 {
                assert_eq!(
                    bits(&one[h]),
                    bits(&two[h]),
                    "order {order}, chunk {h} of 2"
                );
                assert_eq!(
                    bits(&one[h]),
                    bits(&four[h]),
                    "order {order}, chunk {h} of 4"
                );
            }
        }
    }

    /// A walk that stops at every remote element not yet there and goes on
    /// with other groups gives the bits of one that never waits, at every
    /// order (the high moments' reads too) and with GravStep; and its
    /// forces agree with a direct sum over both ranks' particles.
    #[test]
    fn groups_in_flight_give_the_bits_of_an_uninterrupted_walk() {
        let p = plummer(6000, 1.0, 1.0, 0.01, 7);
        // Rank 0 holds x < 0, rank 1 the rest (as ORB would cut once).
        let (mut a, mut b) = (Vec::new(), Vec::new());
        for i in 0..p.len() {
            if p.pos[i][0] < 0.0 { &mut a } else { &mut b }.push(i);
        }
        let pick = |ix: &[usize]| {
            let pos: Vec<_> = ix.iter().map(|&i| p.pos[i]).collect();
            let mass: Vec<_> = ix.iter().map(|&i| p.mass[i]).collect();
            let eps: Vec<_> = ix.iter().map(|&i| p.eps[i]).collect();
            Tree::build(&pos, &mass, &eps, 8)
        };
        let trees = [pick(&a), pick(&b)];
        let top = TopTree::build(&[Some(trees[0].cells[0]), Some(trees[1].cells[0])]);
        let highs = [trees[0].high_moments(), trees[1].high_moments()];
        let high_top = top.high_moments(&[Some(highs[0][0]), Some(highs[1][0])]);
        let (want, _) = crate::direct::direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        for (order, grav_step) in [(4, false), (4, true), (5, false), (6, false)] {
            let params = WalkParams {
                theta: 0.7,
                order,
                grav_step,
                rel_tol: None,
                precision: Precision::Mixed,
                n_group: 64,
            };
            let mut runs = Vec::new();
            for shy in [false, true] {
                let cells = Slices::new([&trees[0].cells[..], &trees[1].cells[..]], shy);
                let sources = Slices::new([&trees[0].sources[..], &trees[1].sources[..]], shy);
                let high = Slices::new([&highs[0][..], &highs[1][..]], shy);
                let scaled32 = scaled_moments32(&trees[0], &params);
                let src = WalkSources {
                    me: Rank(0),
                    local: &trees[0],
                    top: &top,
                    remote_cells: Some(&cells),
                    remote_sources: Some(&sources),
                    replicas: &[],
                    box_size: 0.0,
                    high: (order > 4).then_some(HighSources {
                        local: &highs[0],
                        top: &high_top,
                        remote: Some(&high),
                    }),
                    a_old: None,
                    scaled32: &scaled32,
                };
                let (out, stats) = walk(&src, &params, None);
                let stalls =
                    [&cells.nones, &sources.nones, &high.nones].map(|n| n.load(Ordering::Relaxed));
                runs.push((out, stats, stalls));
            }
            let ((plain, s0, none0), (shy, s1, stalls)) = (&runs[0], &runs[1]);
            assert_eq!(*none0, [0; 3]);
            // Every kind of remote read stopped a traversal somewhere.
            assert!(
                stalls[0] > 0 && stalls[1] > 0,
                "order {order}: stalls {stalls:?}"
            );
            assert_eq!(stalls[2] > 0, order > 4, "order {order}: stalls {stalls:?}");
            assert_eq!(s0, s1, "order {order}: statistics");
            let bits = |v: &[Interaction]| -> Vec<[u64; 5]> {
                v.iter()
                    .map(|x| {
                        let [ax, ay, az] = x.acc.map(f64::to_bits);
                        [ax, ay, az, x.pot.to_bits(), x.pair_rho_max.to_bits()]
                    })
                    .collect()
            };
            assert_eq!(
                bits(plain),
                bits(shy),
                "order {order}, grav_step {grav_step}"
            );
            // The walk itself is right: RMS relative error against the
            // direct sum, rank 0's particles. Bound from the single-rank
            // Plummer tests at theta 0.7 (RMS 1e-4 to 5e-4 there).
            let mut sum = 0.0;
            for (k, &j) in trees[0].order.iter().enumerate() {
                let w = want[a[j as usize]];
                let d: f64 = (0..3).map(|c| (plain[k].acc[c] - w[c]).powi(2)).sum();
                sum += d / (0..3).map(|c| w[c] * w[c]).sum::<f64>();
            }
            let rms = (sum / a.len() as f64).sqrt();
            assert!(rms < 2e-3, "order {order}: RMS {rms:.3e}");
        }
    }
}
