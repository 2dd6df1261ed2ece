//! The k-d tree of one rank's particles.
//!
//! A binary spatial tree: a cell's particles are split in two at the
//! midpoint of the longest axis of their (tight) bounding box, recursively,
//! until a cell holds at most `n_bucket` particles (a *bucket*). Particles
//! are reordered so that every cell is a contiguous range of the tree's
//! particle arrays; the tree keeps the permutation back to the caller's
//! order. Cells are stored in depth-first preorder: a cell's left child is
//! the next cell, its right child is at `Cell::right`, so a reverse sweep
//! over the cells meets every child before its parent (used to build the
//! moments bottom-up).
//!
//! Splitting at the bounding-box midpoint (as PKDGRAV does) keeps cells
//! compact, which is what the opening criterion rewards; the tight box
//! guarantees both children are non-empty. Coincident particles (a box of
//! zero extent) are split by index instead, so the depth stays finite.
//! The build is O(N log N) for any distribution of bounded density
//! contrast per level and linear in memory: about N / n_bucket * 2 cells.
//!
//! Each cell carries its mass, centre of mass, bounding box, `b_max` (the
//! radius about the centre of mass of a sphere holding every particle),
//! the largest softening inside, and its trace-free multipole moments about
//! its centre of mass ([`crate::moments`]). A parent's moments are its
//! children's shifted to the parent's centre of mass, not recomputed from
//! particles.

use crate::moments::{HighMoments, Moments};
use bytemuck::{Pod, Zeroable};
use rayon::prelude::*;

/// Factor by which every `b_max` is rounded up (a few ulps of relative
/// slack, far below any physical scale).
const B_MAX_ROUND_UP: f64 = 1.0 + 1e-12;

/// Marks a bucket (a leaf) in [`Cell::right`].
pub const LEAF: u32 = u32::MAX;

/// A bucket size option (gravity's and the neighbour search's) must lie
/// in 1..=256.
pub(crate) fn check_n_bucket(n_bucket: usize) -> Result<(), crate::TreeError> {
    if (1..=256).contains(&n_bucket) {
        Ok(())
    } else {
        Err(crate::TreeError::BadOption {
            name: "n_bucket",
            value: n_bucket.to_string(),
            reason: "the bucket size must be between 1 and 256",
        })
    }
}

/// One cell of the tree. `Pod`, so other ranks can read it through the MDL
/// cache.
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Cell {
    /// Lower corner of the bounding box of the cell's particles, code length.
    pub lo: [f64; 3],
    /// Upper corner of the bounding box.
    pub hi: [f64; 3],
    /// Centre of mass, code length.
    pub com: [f64; 3],
    /// Radius about `com` of a sphere containing every particle of the cell.
    pub b_max: f64,
    /// Largest softening eps of the cell's particles, code length.
    pub eps_max: f64,
    /// Index of the first particle of the cell in tree order.
    pub first: u32,
    /// Number of particles.
    pub count: u32,
    /// Index of the right child ([`LEAF`] for a bucket); the left child is
    /// the next cell.
    pub right: u32,
    /// Depth below the root (0 at the root).
    pub depth: u32,
    /// Mass and trace-free moments about `com`.
    pub moments: Moments,
}

impl Cell {
    /// Whether the cell is a bucket.
    #[inline]
    pub fn is_leaf(&self) -> bool {
        self.right == LEAF
    }

    /// Index of the left child (valid when not a leaf).
    #[inline]
    pub fn left(&self, me: u32) -> u32 {
        me + 1
    }

    /// Squared distance from `x` to the cell's bounding box (0 inside).
    #[inline]
    pub fn dist2_to_box(&self, x: [f64; 3]) -> f64 {
        let mut d2 = 0.0;
        for k in 0..3 {
            let d = (self.lo[k] - x[k]).max(0.0).max(x[k] - self.hi[k]);
            d2 += d * d;
        }
        d2
    }
}

/// The source data of one particle as the walk reads it (`Pod`, so other
/// ranks can read it through the MDL cache).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub struct Source {
    /// Position, code length.
    pub pos: [f64; 3],
    /// Mass.
    pub mass: f64,
    /// Softening eps.
    pub eps: f64,
}

/// The tree of one rank.
#[derive(Clone, Debug, Default)]
pub struct Tree {
    /// Cells in depth-first preorder; cell 0 is the root.
    pub cells: Vec<Cell>,
    /// Particles in tree order.
    pub sources: Vec<Source>,
    /// `order[k]` is the caller's index of tree particle `k`.
    pub order: Vec<u32>,
    /// The bucket size the tree was built with.
    pub n_bucket: usize,
}

/// A dropped tree gives its arrays back for the next build of the same
/// size ([`benzine_mdl::memory::recycle`]): a step's tree then reuses the
/// last step's memory instead of fresh pages the kernel must zero first.
impl Drop for Tree {
    fn drop(&mut self) {
        benzine_mdl::memory::recycle(std::mem::take(&mut self.cells));
        benzine_mdl::memory::recycle(std::mem::take(&mut self.sources));
        benzine_mdl::memory::recycle(std::mem::take(&mut self.order));
    }
}

impl Tree {
    /// Build the tree of `pos`, `mass`, `eps` (all the same length, already
    /// checked finite and positive by the caller) with buckets of at most
    /// `n_bucket` particles. An empty input gives a tree with no cells.
    pub fn build(pos: &[[f64; 3]], mass: &[f64], eps: &[f64], n_bucket: usize) -> Tree {
        Tree::build_with(pos, mass, eps, n_bucket, true)
    }

    /// [`Tree::build`], with the multipole moments left zero unless
    /// `moments` (a geometry-only build for neighbour searches: boxes,
    /// masses, centres of mass, `b_max` and softenings are still set).
    pub fn build_with(
        pos: &[[f64; 3]],
        mass: &[f64],
        eps: &[f64],
        n_bucket: usize,
        moments: bool,
    ) -> Tree {
        let n = pos.len();
        assert!(
            mass.len() == n && eps.len() == n,
            "Tree::build: arrays differ in length"
        );
        assert!(
            n <= u32::MAX as usize / 2,
            "Tree::build: too many particles for one rank"
        );
        let n_bucket = n_bucket.max(1);
        // In parallel: at 10^6 particles the serial top of the build kept
        // it from scaling (docs/gravity.md, "Against pytreegrav at equal
        // accuracy"); a collect keeps the order, so the same arrays.
        // The large arrays on huge pages where the kernel allows
        // ([`benzine_mdl::memory::large_vec`]): the same values, fewer page
        // faults.
        let mut sources: Vec<Source> = benzine_mdl::memory::large_vec(n);
        (0..n)
            .into_par_iter()
            .map(|i| Source {
                pos: pos[i],
                mass: mass[i],
                eps: eps[i],
            })
            .collect_into_vec(&mut sources);
        let mut order: Vec<u32> = benzine_mdl::memory::large_vec(n);
        (0..n as u32).into_par_iter().collect_into_vec(&mut order);
        if n == 0 {
            return Tree {
                cells: Vec::new(),
                sources,
                order,
                n_bucket,
            };
        }
        let cells = match build_piece(&mut sources, &mut order, 0, 0, n_bucket) {
            Piece::Serial(cells) => cells.iter().map(Geometry::cell).collect(),
            piece => {
                // `place` overwrites every cell, so the values it is
                // handed (zeros, or a dropped tree's cells) do not matter.
                let mut cells: Vec<Cell> =
                    benzine_mdl::memory::large_vec_for_overwrite(piece.len());
                place(piece, &mut cells, 0);
                cells
            }
        };
        let mut tree = Tree {
            cells,
            sources,
            order,
            n_bucket,
        };
        tree.compute_moments(moments);
        tree
    }

    /// Bytes of memory the tree holds per particle (cells, sources and the
    /// permutation).
    pub fn bytes_per_particle(&self) -> f64 {
        let bytes = self.cells.capacity() * std::mem::size_of::<Cell>()
            + self.sources.capacity() * std::mem::size_of::<Source>()
            + self.order.capacity() * std::mem::size_of::<u32>();
        bytes as f64 / self.sources.len().max(1) as f64
    }

    /// The number of buckets.
    pub fn bucket_count(&self) -> usize {
        self.cells.iter().filter(|c| c.is_leaf()).count()
    }

    /// The deepest cell's depth.
    pub fn max_depth(&self) -> u32 {
        self.cells.iter().map(|c| c.depth).max().unwrap_or(0)
    }

    /// The order-5 and order-6 moments of every cell (indexed as
    /// [`Tree::cells`]) about its centre of mass: buckets from their
    /// particles, parents from their children shifted (as for
    /// [`Cell::moments`]). Only a walk beyond hexadecapole order needs them,
    /// so the build leaves them out. Deterministic: the same bits whatever
    /// the thread count.
    pub fn high_moments(&self) -> Vec<HighMoments> {
        let mut out = vec![HighMoments::ZERO; self.cells.len()];
        if !out.is_empty() {
            self.high_subtree(0, &mut out);
        }
        out
    }

    /// [`Tree::high_moments`] of the subtree of cell `i`, whose cells are
    /// `out` (contiguous in preorder, `out[0]` is cell `i`).
    fn high_subtree(&self, i: usize, out: &mut [HighMoments]) {
        let c = &self.cells[i];
        if c.is_leaf() {
            let ps = &self.sources[c.first as usize..(c.first + c.count) as usize];
            let pos: Vec<[f64; 3]> = ps.iter().map(|p| p.pos).collect();
            let mass: Vec<f64> = ps.iter().map(|p| p.mass).collect();
            out[0] = HighMoments::from_particles(c.com, &pos, &mass);
            return;
        }
        let r = c.right as usize;
        let (head, rest) = out.split_at_mut(1);
        let (left, right) = rest.split_at_mut(r - i - 1);
        if c.count as usize >= PARALLEL_BUILD {
            rayon::join(
                || self.high_subtree(i + 1, left),
                || self.high_subtree(r, right),
            );
        } else {
            self.high_subtree(i + 1, left);
            self.high_subtree(r, right);
        }
        head[0] = combine_high(
            &[(&self.cells[i + 1], &left[0]), (&self.cells[r], &right[0])],
            c.com,
        );
    }

    /// Mass, centre of mass, `b_max`, softening and (if `moments`) the
    /// multipole moments, bottom-up.
    fn compute_moments(&mut self, moments: bool) {
        // Buckets from their particles, in parallel (independent).
        let sources = &self.sources;
        self.cells
            .par_iter_mut()
            .filter(|c| c.is_leaf())
            .for_each(|c| {
                let ps = &sources[c.first as usize..(c.first + c.count) as usize];
                let m: f64 = ps.iter().map(|p| p.mass).sum();
                let mut com = [0.0; 3];
                for p in ps {
                    for k in 0..3 {
                        com[k] += p.mass * p.pos[k];
                    }
                }
                for v in &mut com {
                    *v /= m;
                }
                // The centre of mass can round outside a box of zero width.
                for k in 0..3 {
                    com[k] = com[k].clamp(c.lo[k], c.hi[k]);
                }
                c.com = com;
                if moments {
                    c.moments = Moments::from_points(com, ps.iter().map(|p| (p.pos, p.mass)));
                }
                c.moments.m = m;
                // Rounded up by a few ulps so that b_max stays a true upper bound
                // after rounding (the walk relies on it to open a bucket's own
                // ancestors).
                c.b_max = ps.iter().map(|p| dist(p.pos, com)).fold(0.0, f64::max) * B_MAX_ROUND_UP;
                c.eps_max = ps.iter().map(|p| p.eps).fold(0.0, f64::max);
            });
        // Parents from children, big subtrees in parallel: each parent is
        // computed from its two finished children alone, so the bits do
        // not depend on the order (or the thread count).
        if !self.cells.is_empty() {
            combine_subtree(&mut self.cells, 0, moments);
        }
    }
}

/// The parents of the subtree whose cells are `cells` (contiguous in
/// preorder; `cells[0]` is cell `i0` of the tree), from their children,
/// bottom-up.
fn combine_subtree(cells: &mut [Cell], i0: usize, moments: bool) {
    if cells[0].is_leaf() {
        return;
    }
    let r = cells[0].right as usize - i0;
    let (head, rest) = cells.split_at_mut(1);
    let (left, right) = rest.split_at_mut(r - 1);
    if head[0].count as usize >= PARALLEL_COMBINE {
        rayon::join(
            || combine_subtree(left, i0 + 1, moments),
            || combine_subtree(right, i0 + r, moments),
        );
    } else {
        combine_subtree(left, i0 + 1, moments);
        combine_subtree(right, i0 + r, moments);
    }
    let (l, rc) = (&left[0], &right[0]);
    let (com, shifted, b_max) = if moments {
        combine_children(&[l, rc], &head[0])
    } else {
        combine_geometry(&[l, rc], &head[0])
    };
    let c = &mut head[0];
    c.com = com;
    c.moments = shifted;
    c.b_max = b_max;
    c.eps_max = l.eps_max.max(rc.eps_max);
}

/// The centre of mass, moments about it and `b_max` of a cell made of
/// `children`; `bounds` supplies the cell's bounding box (for the corner
/// bound on `b_max` and to keep the centre of mass inside it).
pub fn combine_children(children: &[&Cell], bounds: &Cell) -> ([f64; 3], Moments, f64) {
    let m: f64 = children.iter().map(|c| c.moments.m).sum();
    let mut com = [0.0; 3];
    for c in children {
        for k in 0..3 {
            com[k] += c.moments.m * c.com[k];
        }
    }
    for k in 0..3 {
        com[k] = (com[k] / m).clamp(bounds.lo[k], bounds.hi[k]);
    }
    let mut moments = Moments {
        m: 0.0,
        ..Moments::default()
    };
    for c in children {
        let d = [c.com[0] - com[0], c.com[1] - com[1], c.com[2] - com[2]];
        moments.add(&c.moments.shift_to(d));
    }
    moments.m = m;
    // Two upper bounds on the radius of the particles about com: through
    // each child's sphere, and the farthest corner of the box. Take the
    // smaller.
    let through_children = children
        .iter()
        .map(|c| dist(c.com, com) + c.b_max)
        .fold(0.0, f64::max);
    let mut corner2 = 0.0;
    for k in 0..3 {
        let d = (com[k] - bounds.lo[k])
            .abs()
            .max((bounds.hi[k] - com[k]).abs());
        corner2 += d * d;
    }
    (
        com,
        moments,
        through_children.min(corner2.sqrt()) * B_MAX_ROUND_UP,
    )
}

/// [`combine_children`] without the multipole moments (left zero but for
/// the mass): a geometry-only build's parents.
fn combine_geometry(children: &[&Cell], bounds: &Cell) -> ([f64; 3], Moments, f64) {
    let m: f64 = children.iter().map(|c| c.moments.m).sum();
    let mut com = [0.0; 3];
    for c in children {
        for k in 0..3 {
            com[k] += c.moments.m * c.com[k];
        }
    }
    for k in 0..3 {
        com[k] = (com[k] / m).clamp(bounds.lo[k], bounds.hi[k]);
    }
    let b_max = children
        .iter()
        .map(|c| dist(c.com, com) + c.b_max)
        .fold(0.0, f64::max)
        * B_MAX_ROUND_UP;
    (
        com,
        Moments {
            m,
            ..Moments::default()
        },
        b_max,
    )
}

/// The order-5 and order-6 moments about `com` of a cell made of
/// `children` (each a cell and its own high moments).
pub fn combine_high(children: &[(&Cell, &HighMoments)], com: [f64; 3]) -> HighMoments {
    let mut out = HighMoments::ZERO;
    for (c, h) in children {
        let d = [c.com[0] - com[0], c.com[1] - com[1], c.com[2] - com[2]];
        out.add(&c.moments.shift_high_to(h, d));
    }
    out
}

#[inline]
fn dist(a: [f64; 3], b: [f64; 3]) -> f64 {
    let d = [a[0] - b[0], a[1] - b[1], a[2] - b[2]];
    (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt()
}

fn bounding_box(s: &[Source]) -> ([f64; 3], [f64; 3]) {
    let mut lo = [f64::INFINITY; 3];
    let mut hi = [f64::NEG_INFINITY; 3];
    for p in s {
        for k in 0..3 {
            lo[k] = lo[k].min(p.pos[k]);
            hi[k] = hi[k].max(p.pos[k]);
        }
    }
    (lo, hi)
}

/// [`bounding_box`] over chunks in parallel: min and max are exact, so the
/// same box.
fn par_bounding_box(s: &[Source]) -> ([f64; 3], [f64; 3]) {
    s.par_chunks(4096).map(bounding_box).reduce(
        || ([f64::INFINITY; 3], [f64::NEG_INFINITY; 3]),
        |(lo_a, hi_a), (lo_b, hi_b)| {
            (
                std::array::from_fn(|k| lo_a[k].min(lo_b[k])),
                std::array::from_fn(|k| hi_a[k].max(hi_b[k])),
            )
        },
    )
}

/// Subtrees this large are built in parallel with `rayon::join`; the
/// result does not depend on it (the same cells in the same order).
const PARALLEL_BUILD: usize = 1 << 14;

/// Subtrees this large have their parents' moments combined in parallel
/// (the same bits either way).
const PARALLEL_COMBINE: usize = 1 << 12;

/// What the build itself decides of a cell: its box, particle range, links
/// and depth. The build's pieces hold these, 64 bytes each, rather than
/// whole [`Cell`]s of 360 (the moments are computed after, in the tree's
/// array): at 10^6 particles the pieces' pages were a quarter of the
/// build's page faults (docs/gravity.md, "Copies, page faults and serial tails").
#[derive(Clone, Copy, Debug)]
struct Geometry {
    lo: [f64; 3],
    hi: [f64; 3],
    first: u32,
    count: u32,
    right: u32,
    depth: u32,
}

impl Geometry {
    /// The cell with this geometry, its mass and moments still zero.
    fn cell(&self) -> Cell {
        Cell {
            lo: self.lo,
            hi: self.hi,
            first: self.first,
            count: self.count,
            right: self.right,
            depth: self.depth,
            ..Cell::default()
        }
    }
}

/// A built subtree: its cells in preorder, with `right` indices relative
/// to its first cell. Subtrees under [`PARALLEL_BUILD`] particles are one
/// vector, written in place by [`build_into`]; a larger one is its root
/// cell over two pieces built in parallel. [`place`] then copies every
/// cell once into the tree's array, in parallel, where copying each
/// parallel level's vectors into its parent's copied every cell once per
/// level above it, the root's copy on one thread, into freshly faulted
/// pages each time (docs/gravity.md, "Against pytreegrav at equal
/// accuracy"). The same
/// cells in the same order either way.
enum Piece {
    Serial(Vec<Geometry>),
    Split {
        cell: Box<Geometry>,
        left: Box<Piece>,
        right: Box<Piece>,
        len: usize,
    },
}

impl Piece {
    /// Cells in the subtree.
    fn len(&self) -> usize {
        match self {
            Piece::Serial(cells) => cells.len(),
            Piece::Split { len, .. } => *len,
        }
    }
}

/// The cells of `sources` (tree positions `first..first+len`) as a
/// [`Piece`].
fn build_piece(
    sources: &mut [Source],
    order: &mut [u32],
    first: u32,
    depth: u32,
    n_bucket: usize,
) -> Piece {
    let n = sources.len();
    if n < PARALLEL_BUILD {
        // About 2 n / n_bucket to 4 n / n_bucket cells (buckets full to
        // half full); the vector grows if needed.
        let mut cells = Vec::with_capacity(2 * n / n_bucket + 1);
        build_into(&mut cells, sources, order, first, depth, n_bucket);
        return Piece::Serial(cells);
    }
    let (cell, n_left) = split_cell(sources, order, first, depth, n_bucket);
    let Some(n_left) = n_left else {
        return Piece::Serial(vec![cell]);
    };
    let (s_l, s_r) = sources.split_at_mut(n_left);
    let (o_l, o_r) = order.split_at_mut(n_left);
    let first_r = first + n_left as u32;
    let (left, right) = rayon::join(
        || build_piece(s_l, o_l, first, depth + 1, n_bucket),
        || build_piece(s_r, o_r, first_r, depth + 1, n_bucket),
    );
    let len = 1 + left.len() + right.len();
    Piece::Split {
        cell: Box::new(cell),
        left: Box::new(left),
        right: Box::new(right),
        len,
    }
}

/// Write `piece` into `out` (its length), its first cell at tree index
/// `offset`; the halves of a split in parallel.
fn place(piece: Piece, out: &mut [Cell], offset: u32) {
    match piece {
        Piece::Serial(cells) => {
            for (o, mut c) in out.iter_mut().zip(cells) {
                if c.right != LEAF {
                    c.right += offset;
                }
                *o = c.cell();
            }
        }
        Piece::Split {
            cell, left, right, ..
        } => {
            let mut cell = *cell;
            let n_left = left.len();
            let offset_r = offset + 1 + n_left as u32;
            cell.right = offset_r;
            let (head, rest) = out.split_at_mut(1);
            head[0] = cell.cell();
            let (out_l, out_r) = rest.split_at_mut(n_left);
            rayon::join(
                || place(*left, out_l, offset + 1),
                || place(*right, out_r, offset_r),
            );
        }
    }
}

/// The cell of `sources` (right index [`LEAF`]) and, unless it is a
/// bucket, the count of its left child's particles, which the partition
/// has put first.
fn split_cell(
    sources: &mut [Source],
    order: &mut [u32],
    first: u32,
    depth: u32,
    n_bucket: usize,
) -> (Geometry, Option<usize>) {
    let n = sources.len();
    let (lo, hi) = if n >= PARALLEL_BUILD {
        par_bounding_box(sources)
    } else {
        bounding_box(sources)
    };
    let cell = Geometry {
        lo,
        hi,
        first,
        count: n as u32,
        right: LEAF,
        depth,
    };
    if n <= n_bucket {
        return (cell, None);
    }
    let mut axis = 0;
    for k in 1..3 {
        if hi[k] - lo[k] > hi[axis] - lo[axis] {
            axis = k;
        }
    }
    let mid = 0.5 * (lo[axis] + hi[axis]);
    let n_left = if hi[axis] > lo[axis] {
        partition(sources, order, axis, mid)
    } else {
        n / 2
    };
    // A tight box has particles on both of its faces, so both sides are
    // non-empty unless rounding put `mid` on a face; fall back to halves.
    let n_left = if n_left == 0 || n_left == n {
        n / 2
    } else {
        n_left
    };
    (cell, Some(n_left))
}

/// Append the cells of `sources` to `cells` in preorder, with indices
/// into `cells`, written in place, serially ([`build_piece`] uses it for
/// subtrees under [`PARALLEL_BUILD`] particles).
fn build_into(
    cells: &mut Vec<Geometry>,
    sources: &mut [Source],
    order: &mut [u32],
    first: u32,
    depth: u32,
    n_bucket: usize,
) {
    let me = cells.len();
    let (cell, n_left) = split_cell(sources, order, first, depth, n_bucket);
    cells.push(cell);
    let Some(n_left) = n_left else {
        return;
    };
    let (s_l, s_r) = sources.split_at_mut(n_left);
    let (o_l, o_r) = order.split_at_mut(n_left);
    build_into(cells, s_l, o_l, first, depth + 1, n_bucket);
    cells[me].right = cells.len() as u32;
    build_into(cells, s_r, o_r, first + n_left as u32, depth + 1, n_bucket);
}

/// Hoare-style partition: particles with `pos[axis] < mid` first; returns
/// their count. Deterministic (no randomness, no thread dependence).
fn partition(sources: &mut [Source], order: &mut [u32], axis: usize, mid: f64) -> usize {
    let mut i = 0;
    let mut j = sources.len();
    loop {
        while i < j && sources[i].pos[axis] < mid {
            i += 1;
        }
        while i < j && sources[j - 1].pos[axis] >= mid {
            j -= 1;
        }
        if i >= j {
            return i;
        }
        sources.swap(i, j - 1);
        order.swap(i, j - 1);
        i += 1;
        j -= 1;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use benzine_particles::plummer::plummer;

    fn plummer_tree(n: usize, n_bucket: usize) -> (benzine_particles::Particles, Tree) {
        let p = plummer(n, 1.0, 1.0, 0.01, 3);
        let t = Tree::build(&p.pos, &p.mass, &p.eps, n_bucket);
        (p, t)
    }

    #[test]
    fn every_cell_is_a_contiguous_range_of_its_box() {
        let (p, t) = plummer_tree(20_000, 8);
        assert_eq!(t.sources.len(), p.len());
        // The permutation is a permutation and the sources follow it.
        let mut seen = vec![false; p.len()];
        for (k, &i) in t.order.iter().enumerate() {
            assert!(!seen[i as usize]);
            seen[i as usize] = true;
            assert_eq!(t.sources[k].pos, p.pos[i as usize]);
        }
        for (ci, c) in t.cells.iter().enumerate() {
            let ps = &t.sources[c.first as usize..(c.first + c.count) as usize];
            for s in ps {
                for k in 0..3 {
                    assert!(s.pos[k] >= c.lo[k] && s.pos[k] <= c.hi[k]);
                }
                assert!(dist(s.pos, c.com) <= c.b_max * (1.0 + 1e-12) + 1e-300);
            }
            if c.is_leaf() {
                assert!(c.count as usize <= 8 && c.count > 0);
            } else {
                let l = t.cells[ci + 1];
                let r = t.cells[c.right as usize];
                assert_eq!(l.first, c.first);
                assert_eq!(r.first, l.first + l.count);
                assert_eq!(l.count + r.count, c.count);
            }
        }
        assert_eq!(
            t.cells
                .iter()
                .filter(|c| c.is_leaf())
                .map(|c| c.count)
                .sum::<u32>() as usize,
            p.len()
        );
    }

    /// The build in parallel pieces, assembled by `place`, makes the same
    /// cells in the same order as one serial `build_into` over all.
    #[test]
    fn parallel_pieces_give_the_serial_builds_cells() {
        // 70,000 particles: three levels of parallel pieces (70,000,
        // 35,000, 17,500 >= PARALLEL_BUILD) above the serial subtrees.
        let p = plummer(70_000, 1.0, 1.0, 0.01, 5);
        let t = Tree::build_with(&p.pos, &p.mass, &p.eps, 8, false);
        let mut sources: Vec<Source> = (0..p.len())
            .map(|i| Source {
                pos: p.pos[i],
                mass: p.mass[i],
                eps: p.eps[i],
            })
            .collect();
        let mut order: Vec<u32> = (0..p.len() as u32).collect();
        let mut serial = Vec::new();
        build_into(&mut serial, &mut sources, &mut order, 0, 0, 8);
        assert!(t.max_depth() > 3);
        assert_eq!(t.order, order);
        assert_eq!(t.cells.len(), serial.len());
        for (i, (x, y)) in t.cells.iter().zip(&serial).enumerate() {
            // Geometry and links (the moments are computed after).
            assert_eq!(
                (x.lo, x.hi, x.first, x.count, x.right, x.depth),
                (y.lo, y.hi, y.first, y.count, y.right, y.depth),
                "cell {i}"
            );
        }
    }

    /// The parents' moments are combined in parallel subtrees: the cells
    /// are the same bits on 1 and 3 threads.
    #[test]
    fn tree_does_not_depend_on_thread_count() {
        let p = plummer(20_000, 1.0, 1.0, 0.01, 3);
        let build = |threads: usize| {
            benzine_mdl::on_threads(threads, || Tree::build(&p.pos, &p.mass, &p.eps, 8))
        };
        let (a, b) = (build(1), build(3));
        assert_eq!(a.order, b.order);
        assert_eq!(a.cells.len(), b.cells.len());
        for (x, y) in a.cells.iter().zip(&b.cells) {
            assert_eq!(bytemuck::bytes_of(x), bytemuck::bytes_of(y));
        }
    }

    #[test]
    fn parent_moments_match_moments_from_particles() {
        let (_, t) = plummer_tree(5_000, 8);
        for c in t.cells.iter().filter(|c| c.count > 200).take(20) {
            let ps = &t.sources[c.first as usize..(c.first + c.count) as usize];
            let pos: Vec<_> = ps.iter().map(|p| p.pos).collect();
            let mass: Vec<_> = ps.iter().map(|p| p.mass).collect();
            let direct = Moments::from_particles(c.com, &pos, &mass);
            let scale = c.moments.m * c.b_max.powi(4);
            for (a, b) in c.moments.q4.iter().zip(&direct.q4) {
                // Shifted moments agree with direct ones to round-off,
                // relative to the natural scale m b_max^4.
                assert!((a - b).abs() < 1e-10 * scale, "{a} vs {b}");
            }
            for (a, b) in c.moments.q2.iter().zip(&direct.q2) {
                assert!((a - b).abs() < 1e-10 * scale / c.b_max.powi(2));
            }
            // The dipole about the centre of mass vanishes.
            let mut dip = [0.0; 3];
            for p in ps {
                for k in 0..3 {
                    dip[k] += p.mass * (p.pos[k] - c.com[k]);
                }
            }
            for d in dip {
                assert!(d.abs() < 1e-10 * c.moments.m * c.b_max);
            }
        }
    }

    #[test]
    fn coincident_particles_and_tiny_inputs_build() {
        let pos = vec![[0.5; 3]; 100];
        let t = Tree::build(&pos, &[1.0; 100], &[0.0; 100], 8);
        assert!(t.max_depth() < 10);
        assert_eq!(t.cells[0].b_max, 0.0);
        let t = Tree::build(&[[1.0, 2.0, 3.0]], &[2.0], &[0.1], 8);
        assert_eq!(t.cells.len(), 1);
        assert_eq!(t.cells[0].com, [1.0, 2.0, 3.0]);
        let t = Tree::build(&[], &[], &[], 8);
        assert!(t.cells.is_empty());
    }

    #[test]
    fn memory_is_linear() {
        let (_, t1) = plummer_tree(10_000, 8);
        let (_, t2) = plummer_tree(80_000, 8);
        let (b1, b2) = (t1.bytes_per_particle(), t2.bytes_per_particle());
        assert!(
            (b1 - b2).abs() < 0.1 * b1,
            "{b1} vs {b2} bytes per particle"
        );
    }
}
