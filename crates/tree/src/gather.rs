//! The symmetric neighbour gather of SPH: for every target particle `i`,
//! every source `j` with
//!
//! ```text
//! r_ij < max(R_i, R_j)
//! ```
//!
//! `R` a per-particle search radius (SPH: the kernel's support `2h`), over
//! the global tree of a force calculation ([`GlobalTree`]), other ranks'
//! cells and particles read through the MDL read-only cache.
//!
//! This is the pair set of GASOLINE's symmetric smoothing (Wadsley,
//! Stadel & Quinn 2004, sec. 2.3): a pair interacts when either particle's
//! kernel reaches the other, i.e. `j` is among `i`'s `n_smooth` nearest or
//! `i` among `j`'s (with `R = 2h` and `h` from the `n_smooth`-th
//! neighbour, the `n_smooth`-th itself sits at `r = R`, where every kernel
//! and its gradient vanish). GASOLINE forms these sums by scattering each
//! particle's share into its neighbours through a combiner cache; here
//! every target gathers both shares itself, so a force calculation needs
//! only read caches, no particle's sum depends on the order in which other
//! threads or ranks deliver contributions, and the bits do not depend on
//! the thread count.
//!
//! # Algorithm
//!
//! Cells carry the largest `R` of their sources (the particles that count
//! as neighbours; others are skipped) like GADGET's `hmax`. For each bucket
//! holding targets, one descent of the global tree collects the
//! candidates: every cell whose box lies within `max(R_B, R_C)` of the
//! bucket's box is opened (`R_B` the largest `R` of the bucket's targets,
//! `R_C` the cell's), and every source of an opened bucket within
//! `max(R_B, R_j)` of the bucket's box is copied with its data. Each
//! target then keeps the candidates with `r_ij < max(R_i, R_j)` exactly,
//! in the order the (deterministic) descent met them, and the caller's
//! function is called with them. Pruning uses conservative box distances
//! with a relative slack of `1e-10`, so it can only admit more candidates;
//! membership is decided by the exact pair test alone.
//!
//! Distances are minimum-image ones in the tree's periodic box, so every
//! radius must be below half the box's shortest side (else a pair could
//! meet through two images).

use crate::TreeError;
use crate::global::GlobalTree;
use crate::kdtree::LEAF;
use crate::neighbours::Metric;
use crate::walk::{Memo, TopTree};
use benzine_mdl::{CacheStats, Mdl, MdlExt, Pod, ReadCache, Zeroable};
use rayon::prelude::*;

/// Relative slack of the pruning distances (far above the rounding of a
/// few operations, far below any physical scale).
const PRUNE_SLACK: f64 = 1.0 + 1e-10;

/// One neighbour `j` of a target `i`, as [`gather_pairs`] hands it to the
/// caller's function.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Hit {
    /// `x_i - x_j`, minimum-image in a periodic box (code length).
    pub dx: [f64; 3],
    /// `|dx|^2`.
    pub r2: f64,
    /// `j`'s search radius `R_j`.
    pub radius: f64,
    /// `j`'s global index ([`GlobalTree::rank_offsets`]).
    pub id: u64,
    /// Index of `j`'s data among the bucket's candidates.
    pub(crate) slot: u32,
}

/// The neighbours of one target: hits and each one's data.
pub struct Neighbours<'a, T> {
    hits: &'a [Hit],
    data: &'a [T],
}

impl<'a, T> Neighbours<'a, T> {
    /// Hits whose slots index `data`.
    pub(crate) fn new(hits: &'a [Hit], data: &'a [T]) -> Self {
        Neighbours { hits, data }
    }

    /// The number of neighbours (the target itself among them when it is a
    /// source).
    #[must_use]
    pub fn len(&self) -> usize {
        self.hits.len()
    }

    /// Whether there are none.
    #[must_use]
    pub fn is_empty(&self) -> bool {
        self.hits.is_empty()
    }

    /// The neighbours in the order of the descent, each with its data.
    pub fn iter(&self) -> impl Iterator<Item = (&'a Hit, &'a T)> + '_ {
        let data = self.data;
        self.hits.iter().map(move |h| (h, &data[h.slot as usize]))
    }
}

/// A cell as the gather and the pair search read it (`Pod`, through the
/// MDL cache).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
pub(crate) struct BallCell {
    pub(crate) lo: [f64; 3],
    pub(crate) hi: [f64; 3],
    /// Largest search radius (support) of the cell's sources (0 without
    /// sources).
    pub(crate) r_max: f64,
    pub(crate) first: u32,
    pub(crate) count: u32,
    pub(crate) right: u32,
    /// Sources in the cell.
    pub(crate) n_src: u32,
}

impl BallCell {
    /// A tree cell's geometry, before radii and sources are counted.
    pub(crate) fn of(c: &crate::kdtree::Cell) -> BallCell {
        BallCell {
            lo: c.lo,
            hi: c.hi,
            r_max: 0.0,
            first: c.first,
            count: c.count,
            right: c.right,
            n_src: 0,
        }
    }
}

/// A particle as the gather reads it (`Pod`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct BallSource {
    pos: [f64; 3],
    radius: f64,
    id: u64,
    /// 1 if the particle counts as a neighbour.
    src: u64,
}

/// A candidate neighbour of a bucket.
#[derive(Clone, Copy, Debug)]
struct Cand {
    pos: [f64; 3],
    radius: f64,
    id: u64,
}

/// What the gather reads: local arrays and the caches of other ranks'.
struct Sources<'a, T: Pod> {
    me: u32,
    cells: &'a [BallCell],
    parts: &'a [BallSource],
    data: &'a [T],
    /// Tree position to input index.
    order: &'a [u32],
    top: &'a TopTree,
    /// `(r_max, n_src)` of each top-tree cell.
    top_ball: &'a [(f64, u32)],
    remote: Option<Remote<'a, T>>,
    metric: Metric,
}

struct Remote<'a, T: Pod> {
    cells: &'a dyn ReadCache<BallCell>,
    parts: &'a dyn ReadCache<BallSource>,
    data: &'a dyn ReadCache<T>,
}

/// Scratch space of one worker.
struct Workspace<'a, T: Pod> {
    stack: Vec<Node>,
    cands: Vec<Cand>,
    cand_data: Vec<T>,
    hits: Vec<Hit>,
    memo_cells: Memo<'a, BallCell>,
    memo_parts: Memo<'a, BallSource>,
    memo_data: Memo<'a, T>,
}

/// A node of the descent: a top-tree cell, or (rank, cell) of a rank's
/// local tree.
#[derive(Clone, Copy, Debug)]
pub(crate) enum Node {
    Top(u32),
    Local(u32, u32),
}

/// For every target (this rank's particles marked in `targets`, input
/// order), the sources `j` (marked in `sources`, on any rank) with `r_ij <
/// max(R_i, R_j)`, `R = radius` (code length, the tree's frame; input
/// order), handed to `f(i, &data[i], neighbours)` together with each
/// neighbour's `data`; returns `f`'s results in input order (`R::default()`
/// for non-targets) and this rank's read-cache statistics. The target
/// itself is among its neighbours when it is a source (`r2 = 0`).
///
/// `f` is called from rayon tasks, for targets in an order that depends on
/// scheduling; each call's neighbours come in a fixed order (the same for
/// any thread count, and between backends at the same rank count).
/// Collective.
///
/// Errors (on every rank): arrays of the wrong length, a radius that is
/// negative or not finite, or (periodic) not below half the box's shortest
/// side.
#[allow(clippy::too_many_arguments)]
pub fn gather_pairs<M, T, R, F>(
    mdl: &M,
    tree: &GlobalTree,
    radius: &[f64],
    sources: &[bool],
    targets: &[bool],
    data: &[T],
    f: F,
) -> Result<(Vec<R>, CacheStats), TreeError>
where
    M: Mdl,
    T: Pod + Send + Sync,
    R: Default + Clone + Send,
    F: Fn(usize, &T, &Neighbours<'_, T>) -> R + Sync,
{
    let n = tree.len();
    let check = check_input(tree, radius, sources, targets, data.len());
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(TreeError::OtherRank);
    }
    let t = &tree.tree;
    let id0 = tree.first_global();
    let parts: Vec<BallSource> = t
        .sources
        .par_iter()
        .zip(&t.order)
        .map(|(s, &i)| {
            let i = i as usize;
            BallSource {
                pos: s.pos,
                radius: radius[i],
                id: id0 + i as u64,
                src: u64::from(sources[i]),
            }
        })
        .collect();
    let data_t: Vec<T> = t.order.par_iter().map(|&i| data[i as usize]).collect();
    let mut cells: Vec<BallCell> = t.cells.par_iter().map(BallCell::of).collect();
    for i in (0..cells.len()).rev() {
        let c = cells[i];
        let (r_max, n_src) = if c.right == LEAF {
            parts[c.first as usize..(c.first + c.count) as usize]
                .iter()
                .filter(|p| p.src != 0)
                .fold((0.0f64, 0u32), |(r, k), p| (r.max(p.radius), k + 1))
        } else {
            let (l, r) = (cells[i + 1], cells[c.right as usize]);
            (l.r_max.max(r.r_max), l.n_src + r.n_src)
        };
        cells[i].r_max = r_max;
        cells[i].n_src = n_src;
    }
    let top_ball = top_ball(mdl, &tree.top, cells.first().map(|c| (c.r_max, c.n_src)));
    // The buckets holding targets, in tree order.
    let target_t: Vec<bool> = t.order.iter().map(|&i| targets[i as usize]).collect();
    let buckets: Vec<u32> = (0..cells.len() as u32)
        .filter(|&c| {
            let c = &cells[c as usize];
            c.right == LEAF
                && target_t[c.first as usize..(c.first + c.count) as usize].contains(&true)
        })
        .collect();

    let metric = Metric::new(tree.periodic);
    let run = |remote: Option<Remote<'_, T>>| {
        let src = Sources {
            me: tree.rank.0 as u32,
            cells: &cells,
            parts: &parts,
            data: &data_t,
            order: &t.order,
            top: &tree.top,
            top_ball: &top_ball,
            remote,
            metric,
        };
        let per_bucket: Vec<Vec<(u32, R)>> = buckets
            .par_iter()
            .map_init(
                || Workspace::<T> {
                    stack: Vec::with_capacity(128),
                    cands: Vec::new(),
                    cand_data: Vec::new(),
                    hits: Vec::new(),
                    memo_cells: Memo::new(src.remote.is_some()),
                    memo_parts: Memo::new(src.remote.is_some()),
                    memo_data: Memo::new(src.remote.is_some()),
                },
                |ws, &b| {
                    if metric.is_periodic() {
                        bucket::<true, T, R, F>(&src, ws, b, &target_t, &f)
                    } else {
                        bucket::<false, T, R, F>(&src, ws, b, &target_t, &f)
                    }
                },
            )
            .collect();
        per_bucket
    };
    let (per_bucket, cache) = if mdl.size() == 1 {
        (run(None), CacheStats::default())
    } else {
        // Lines of 16 cells and 32 particles, as the k-nearest search.
        let (((out, sd), sp), sc) = mdl.with_read_cache(&cells, 16, |rc| {
            mdl.with_read_cache(&parts, 32, |rp| {
                mdl.with_read_cache(&data_t, 32, |rd| {
                    run(Some(Remote {
                        cells: rc,
                        parts: rp,
                        data: rd,
                    }))
                })
            })
        });
        let mut c = sc;
        c.merge(&sp);
        c.merge(&sd);
        (out, c)
    };
    let mut out = vec![R::default(); n];
    for (tpos, r) in per_bucket.into_iter().flatten() {
        out[t.order[tpos as usize] as usize] = r;
    }
    Ok((out, cache))
}

fn check_input(
    tree: &GlobalTree,
    radius: &[f64],
    sources: &[bool],
    targets: &[bool],
    n_data: usize,
) -> Result<(), TreeError> {
    let n = tree.len();
    for (field, len) in [
        ("radius", radius.len()),
        ("sources", sources.len()),
        ("targets", targets.len()),
        ("data", n_data),
    ] {
        if len != n {
            return Err(TreeError::LengthMismatch {
                field,
                expected: n,
                found: len,
            });
        }
    }
    let limit = tree
        .periodic
        .map_or(f64::INFINITY, |l| 0.5 * l[0].min(l[1]).min(l[2]));
    for (i, &r) in radius.iter().enumerate() {
        if !(sources[i] || targets[i]) {
            continue;
        }
        if !(r.is_finite() && r >= 0.0) {
            return Err(TreeError::NonFinite {
                index: i,
                field: "search radius",
                value: r,
            });
        }
        if r >= limit {
            return Err(TreeError::BadOption {
                name: "search radius",
                value: format!("{r} (particle {i})"),
                reason: "a search radius must be below half the periodic box's shortest side",
            });
        }
    }
    Ok(())
}

/// `(r_max, n_src)` of every top-tree cell from each rank's root
/// (collective; every rank computes the same).
pub(crate) fn top_ball<M: Mdl>(
    mdl: &M,
    top: &TopTree,
    root: Option<(f64, u32)>,
) -> Vec<(f64, u32)> {
    let (r, k) = root.unwrap_or((0.0, 0));
    let roots: Vec<(f64, u32)> = mdl
        .all_gather(&[r])
        .into_iter()
        .zip(mdl.all_gather(&[k]))
        .map(|(r, k)| {
            (
                r.first().copied().unwrap_or(0.0),
                k.first().copied().unwrap_or(0),
            )
        })
        .collect();
    let mut out = vec![(0.0, 0u32); top.cells.len()];
    for i in (0..top.cells.len()).rev() {
        let c = &top.cells[i];
        out[i] = if c.is_leaf() {
            roots[top.rank[i] as usize]
        } else {
            let (l, r) = (out[i + 1], out[c.right as usize]);
            (l.0.max(r.0), l.1 + r.1)
        };
    }
    out
}

/// Squared minimum-image distance between the boxes `a` and `b`, never more
/// than that of any two points inside them (up to rounding, covered by the
/// pruning slack).
#[inline(always)]
pub(crate) fn box_box_d2<const P: bool>(
    m: Metric,
    alo: &[f64; 3],
    ahi: &[f64; 3],
    blo: &[f64; 3],
    bhi: &[f64; 3],
) -> f64 {
    let mut d2 = 0.0;
    for k in 0..3 {
        let g = if P {
            let ca = 0.5 * (alo[k] + ahi[k]);
            let cb = 0.5 * (blo[k] + bhi[k]);
            let w = 0.5 * (ahi[k] - alo[k]) + 0.5 * (bhi[k] - blo[k]);
            m.fold::<P>(cb - ca, k).abs() - w
        } else {
            let below = blo[k] - ahi[k];
            let above = alo[k] - bhi[k];
            if below > above { below } else { above }
        };
        if g > 0.0 {
            d2 += g * g;
        }
    }
    d2
}

/// One target bucket: collect its candidates, then call `f` for each of
/// its targets with the neighbours among them.
fn bucket<'a, const P: bool, T, R, F>(
    src: &Sources<'a, T>,
    ws: &mut Workspace<'a, T>,
    b: u32,
    target_t: &[bool],
    f: &F,
) -> Vec<(u32, R)>
where
    T: Pod,
    F: Fn(usize, &T, &Neighbours<'_, T>) -> R,
{
    let bc = src.cells[b as usize];
    let range = bc.first as usize..(bc.first + bc.count) as usize;
    let r_b = range
        .clone()
        .filter(|&t| target_t[t])
        .map(|t| src.parts[t].radius)
        .fold(0.0, f64::max);
    collect::<P, T>(src, ws, &bc, r_b);
    let mut out = Vec::new();
    for t in range {
        if !target_t[t] {
            continue;
        }
        let me = src.parts[t];
        ws.hits.clear();
        for (slot, c) in ws.cands.iter().enumerate() {
            let dx = src.metric.dx::<P>(me.pos, c.pos);
            let r2 = dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2];
            let reach = me.radius.max(c.radius);
            if r2 < reach * reach {
                ws.hits.push(Hit {
                    dx,
                    r2,
                    radius: c.radius,
                    id: c.id,
                    slot: slot as u32,
                });
            }
        }
        let nb = Neighbours {
            hits: &ws.hits,
            data: &ws.cand_data,
        };
        out.push((t as u32, f(src.order[t] as usize, &src.data[t], &nb)));
    }
    out
}

/// The candidates of a bucket `bc` whose targets reach `r_b`: every source
/// within `max(r_b, R_j)` of the bucket's box, with its data.
fn collect<'a, const P: bool, T: Pod>(
    src: &Sources<'a, T>,
    ws: &mut Workspace<'a, T>,
    bc: &BallCell,
    r_b: f64,
) {
    ws.cands.clear();
    ws.cand_data.clear();
    ws.stack.clear();
    if src.top.cells.is_empty() {
        return;
    }
    ws.stack.push(top_node(src.top, 0));
    let m = src.metric;
    let reaches = |lo: &[f64; 3], hi: &[f64; 3], r_max: f64| {
        let reach = r_b.max(r_max) * PRUNE_SLACK;
        box_box_d2::<P>(m, &bc.lo, &bc.hi, lo, hi) <= reach * reach
    };
    while let Some(node) = ws.stack.pop() {
        match node {
            Node::Top(i) => {
                let c = &src.top.cells[i as usize];
                let (r_max, n_src) = src.top_ball[i as usize];
                if n_src == 0 || !reaches(&c.lo, &c.hi, r_max) {
                    continue;
                }
                // Right first, so the left child is visited first.
                ws.stack.push(top_node(src.top, c.right));
                ws.stack.push(top_node(src.top, i + 1));
            }
            Node::Local(rank, i) => {
                let c = if rank == src.me {
                    src.cells[i as usize]
                } else {
                    let r = src.remote.as_ref().expect("remote cell without a cache");
                    ws.memo_cells.get(r.cells, rank, i)
                };
                if c.n_src == 0 || !reaches(&c.lo, &c.hi, c.r_max) {
                    continue;
                }
                if c.right != LEAF {
                    ws.stack.push(Node::Local(rank, c.right));
                    ws.stack.push(Node::Local(rank, i + 1));
                    continue;
                }
                for t in c.first..c.first + c.count {
                    let (p, d) = if rank == src.me {
                        (src.parts[t as usize], None)
                    } else {
                        let r = src
                            .remote
                            .as_ref()
                            .expect("remote particle without a cache");
                        (ws.memo_parts.get(r.parts, rank, t), Some(()))
                    };
                    if p.src == 0 {
                        continue;
                    }
                    let reach = r_b.max(p.radius) * PRUNE_SLACK;
                    if m.box_d2::<P>(p.pos, &bc.lo, &bc.hi) > reach * reach {
                        continue;
                    }
                    let data = match d {
                        None => src.data[t as usize],
                        Some(()) => {
                            let r = src.remote.as_ref().expect("remote data without a cache");
                            ws.memo_data.get(r.data, rank, t)
                        }
                    };
                    ws.cands.push(Cand {
                        pos: p.pos,
                        radius: p.radius,
                        id: p.id,
                    });
                    ws.cand_data.push(data);
                }
            }
        }
    }
}

/// The node for top-tree cell `i`: a leaf of the top tree is its rank's
/// local root.
#[inline]
pub(crate) fn top_node(top: &TopTree, i: u32) -> Node {
    if top.cells[i as usize].is_leaf() {
        Node::Local(top.rank[i as usize], 0)
    } else {
        Node::Top(i)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::global::{FrameOrigin, TreeOptions};
    use benzine_mdl::threads::ThreadsMdl;
    use benzine_particles::plummer::uniform_cube;

    /// A particle set with radii from 0.05 to 0.25 box units, sources and
    /// targets each a pseudo-random subset.
    fn setup(n: usize, seed: u64) -> (Vec<[f64; 3]>, Vec<f64>, Vec<bool>, Vec<bool>) {
        let p = uniform_cube(n, 1.0, 0.0, 1.0, 0.0, seed);
        let radius: Vec<f64> = (0..n)
            .map(|i| 0.05 + 0.2 * ((i * 7919 + 13) % 1000) as f64 / 1000.0)
            .collect();
        let sources: Vec<bool> = (0..n).map(|i| i % 4 != 1).collect();
        let targets: Vec<bool> = (0..n).map(|i| i % 3 != 2).collect();
        (p.pos, radius, sources, targets)
    }

    /// Brute force: the sources within `max(R_i, R_j)` of each target, as
    /// `(id, r2)` sorted by id.
    fn brute(
        pos: &[[f64; 3]],
        radius: &[f64],
        sources: &[bool],
        targets: &[bool],
        periodic: Option<[f64; 3]>,
    ) -> Vec<Vec<(u64, f64)>> {
        (0..pos.len())
            .map(|i| {
                if !targets[i] {
                    return Vec::new();
                }
                (0..pos.len())
                    .filter(|&j| sources[j])
                    .filter_map(|j| {
                        let mut r2 = 0.0;
                        for a in 0..3 {
                            let mut d = pos[i][a] - pos[j][a];
                            if let Some(l) = periodic {
                                d -= l[a] * (d / l[a]).round();
                            }
                            r2 += d * d;
                        }
                        let reach = radius[i].max(radius[j]);
                        (r2 < reach * reach).then_some((j as u64, r2))
                    })
                    .collect()
            })
            .collect()
    }

    fn gather_ids<M: Mdl>(
        mdl: &M,
        pos: &[[f64; 3]],
        radius: &[f64],
        sources: &[bool],
        targets: &[bool],
        periodic: Option<[f64; 3]>,
    ) -> Vec<Vec<(u64, f64)>> {
        let n = pos.len();
        let opts = TreeOptions {
            periodic,
            origin: FrameOrigin::At([0.0; 3]),
            moments: false,
            ..TreeOptions::default()
        };
        let tree = GlobalTree::build(mdl, pos, &vec![1.0; n], &vec![0.0; n], &opts).unwrap();
        // The data each neighbour carries: its global index, as a check.
        let id0 = tree.first_global();
        let data: Vec<u64> = (0..n as u64).map(|i| id0 + i).collect();
        let (out, _) = gather_pairs(mdl, &tree, radius, sources, targets, &data, |i, di, nb| {
            assert_eq!(*di, id0 + i as u64);
            nb.iter()
                .map(|(h, d)| {
                    assert_eq!(h.id, *d);
                    (h.id, h.r2)
                })
                .collect::<Vec<_>>()
        })
        .unwrap();
        out
    }

    fn sorted(mut v: Vec<(u64, f64)>) -> Vec<(u64, f64)> {
        v.sort_by_key(|x| x.0);
        v
    }

    #[test]
    fn matches_brute_force_open_periodic_and_rectangular() {
        let (pos, radius, sources, targets) = setup(2000, 5);
        let rect: Vec<[f64; 3]> = pos.iter().map(|x| [3.0 * x[0], x[1], 1.2 * x[2]]).collect();
        for (name, pos, periodic) in [
            ("open", &pos, None),
            ("cube", &pos, Some([1.0; 3])),
            ("rectangular", &rect, Some([3.0, 1.0, 1.2])),
        ] {
            let got = gather_ids(
                &ThreadsMdl::single(),
                pos,
                &radius,
                &sources,
                &targets,
                periodic,
            );
            let want = brute(pos, &radius, &sources, &targets, periodic);
            let mut total = 0;
            for i in 0..pos.len() {
                let g = sorted(got[i].clone());
                assert_eq!(g.len(), want[i].len(), "{name}: particle {i}");
                for (a, b) in g.iter().zip(&want[i]) {
                    assert_eq!(a.0, b.0, "{name}: particle {i}");
                    assert!((a.1 - b.1).abs() <= 1e-14, "{name}: particle {i}");
                }
                total += g.len();
            }
            // Enough pairs that the test means something.
            assert!(total > 8 * pos.len(), "{name}: {total} pairs");
        }
    }

    /// Three ranks holding consecutive pieces find the same neighbour sets
    /// as one rank; one rank's lists are the same, in the same order, on
    /// one and three rayon threads.
    #[test]
    fn ranks_and_threads_give_the_same_neighbours() {
        let (pos, radius, sources, targets) = setup(3000, 9);
        let one = gather_ids(
            &ThreadsMdl::single(),
            &pos,
            &radius,
            &sources,
            &targets,
            Some([1.0; 3]),
        );
        let n = pos.len();
        let parts = ThreadsMdl::run(3, |mdl| {
            let r = mdl.rank().0;
            let (a, b) = (n * r / 3, n * (r + 1) / 3);
            gather_ids(
                mdl,
                &pos[a..b],
                &radius[a..b],
                &sources[a..b],
                &targets[a..b],
                Some([1.0; 3]),
            )
        });
        let three: Vec<Vec<(u64, f64)>> = parts.into_iter().flatten().collect();
        for i in 0..n {
            let (a, b) = (sorted(one[i].clone()), sorted(three[i].clone()));
            assert_eq!(a.len(), b.len(), "particle {i}");
            for (x, y) in a.iter().zip(&b) {
                assert_eq!(x.0, y.0);
                assert!((x.1 - y.1).abs() <= 1e-14);
            }
        }
        for threads in [1, 3] {
            let again = benzine_mdl::on_threads(threads, || {
                gather_ids(
                    &ThreadsMdl::single(),
                    &pos,
                    &radius,
                    &sources,
                    &targets,
                    Some([1.0; 3]),
                )
            });
            assert_eq!(again, one, "{threads} threads");
        }
    }

    #[test]
    fn bad_radii_are_errors() {
        let (pos, mut radius, sources, targets) = setup(200, 3);
        let n = pos.len();
        let opts = TreeOptions {
            periodic: Some([1.0; 3]),
            origin: FrameOrigin::At([0.0; 3]),
            ..TreeOptions::default()
        };
        let mdl = ThreadsMdl::single();
        let tree = GlobalTree::build(&mdl, &pos, &vec![1.0; n], &vec![0.0; n], &opts).unwrap();
        let data = vec![0u64; n];
        let f = |_: usize, _: &u64, _: &Neighbours<'_, u64>| 0u8;
        radius[4] = 0.6;
        let e = gather_pairs(&mdl, &tree, &radius, &sources, &targets, &data, f).unwrap_err();
        assert!(e.to_string().contains("particle 4"), "{e}");
        radius[4] = f64::NAN;
        let e = gather_pairs(&mdl, &tree, &radius, &sources, &targets, &data, f).unwrap_err();
        assert!(matches!(e, TreeError::NonFinite { index: 4, .. }));
        let e = gather_pairs(&mdl, &tree, &radius[1..], &sources, &targets, &data, f).unwrap_err();
        assert!(matches!(
            e,
            TreeError::LengthMismatch {
                field: "radius",
                ..
            }
        ));
    }
}
