//! The neighbours of SPH for one force calculation: every target's
//! smoothing length `h` (half the distance to its `n_smooth`-th nearest
//! source, itself counted) and its symmetric pair list — the sources `j`
//! with `r_ij < max(2 h_i, 2 h_j)` — found once and then iterated by as
//! many passes as the physics needs (density, then forces), with the
//! neighbours' data read from every rank.
//!
//! This is [`crate::neighbours::knn_on_tree`] and [`crate::gather`] fused
//! and done per *group* (the largest cells of at most
//! [`PairOptions::group_size`] particles) rather than per particle:
//!
//! 1. For each group, one descent of the global tree collects every source
//!    within `R_B` of the group's box, `R_B` the largest of its targets'
//!    guessed supports `2 h_guess (1 + margin)` (the previous force
//!    calculation's `h`). A target with at least `n_smooth` candidates
//!    within its own guessed support has its `n_smooth` nearest among
//!    them: its `h` is the `n_smooth`-th smallest distance over 2, to the
//!    bit what the per-particle search finds (the distances are computed
//!    alike, and ties change no distance). The others (no guess, or a
//!    guess too small) fall back to the per-particle search. The same
//!    scan marks, in one bit per candidate, those within the target's
//!    guessed support.
//! 2. With every `h` known (a collective step), each group adds the
//!    sources its descent did not reach whose own support reaches its box
//!    (cells whose largest support exceeds `R_B`: few, near steep `h`
//!    gradients), and a group whose targets' supports outgrew `R_B` is
//!    collected again.
//! 3. Each target keeps the candidates with `r_ij < max(2 h_i, 2 h_j)`, in
//!    the order the descent met them (the same for any thread count).
//!    When the guessed support it was marked at covers its own support,
//!    an unmarked collected candidate whose support is below that cutoff
//!    lies beyond both supports, so only the marked ones (about 1.5
//!    `n_smooth`, against ten times that in the group), those of larger
//!    support and the supplement's are tested; otherwise all are. The
//!    lists are the same either way, bit for bit and in order
//!    (`docs/sph.md`, "Speed", for the saving).
//!
//! [`PairLists::for_each`] then hands each target its neighbours with
//! their data, read from local arrays or through the MDL read cache.
//!
//! Memory: the candidates (40 bytes each, about ten per particle at
//! `n_smooth` 64 and groups of 32), 4 bytes per pair, and between steps 1
//! and 3 one bit per candidate and target (about 90 bytes per target).

use crate::TreeError;
use crate::gather::{Hit, Neighbours, Node, box_box_d2, top_ball, top_node};
use crate::global::GlobalTree;
use crate::kdtree::LEAF;
use crate::neighbours::{KnnSelect, Metric, NeighbourOptions, knn_on_tree};
use crate::walk::{Memo, TopTree};
use benzine_mdl::{CacheStats, Mdl, MdlExt, Pod, ReadCache, Zeroable};
use rayon::prelude::*;

/// Relative slack of the pruning distances (far above the rounding of a
/// few operations, far below any physical scale).
const PRUNE_SLACK: f64 = 1.0 + 1e-10;

/// Options of the neighbour phase.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PairOptions {
    /// Neighbours per smoothing sphere, the particle itself included.
    pub n_smooth: usize,
    /// The most sources or targets in a group (default 32). Counting
    /// those, not every particle, keeps a group's box the same size
    /// whatever else shares the tree (dark matter beside gas: docs/sph.md,
    /// "Groups of sources").
    pub group_size: usize,
    /// Relative margin on the guessed supports (default 0.15: `h` changes
    /// by less than that between force calculations in all but violent
    /// flows; a larger change costs a fallback, never a wrong answer).
    pub guess_margin: f64,
}

impl Default for PairOptions {
    fn default() -> Self {
        PairOptions {
            n_smooth: 64,
            group_size: 32,
            guess_margin: 0.15,
        }
    }
}

/// Counts of the neighbour phase (this rank).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct PairStats {
    /// Targets whose `h` came from the per-particle search.
    pub fallbacks: u64,
    /// Groups collected a second time (supports outgrew the guess).
    pub recollected: u64,
    /// Candidates over all groups.
    pub candidates: u64,
    /// Pairs over all targets (the target itself included).
    pub pairs: u64,
    /// Targets whose pair list took a scan of all their group's
    /// candidates; the others tested only those within their guessed
    /// support, marked by the collection (see [`PairLists::build`]).
    pub full_scans: u64,
}

/// A candidate neighbour of a group.
#[derive(Clone, Copy, Debug)]
struct Cand {
    pos: [f64; 3],
    /// Its support `2 h` (set once every `h` is known).
    radius: f64,
    /// Global index.
    id: u64,
    rank: u32,
    /// Tree position on its rank.
    index: u32,
}

/// One group: its targets, candidates and the targets' pair lists.
#[derive(Clone, Debug, Default)]
struct Group {
    cell: u32,
    reach: f64,
    cands: Vec<Cand>,
    /// Targets, tree positions.
    targets: Vec<u32>,
    /// CSR offsets of each target's list in `slots`.
    offsets: Vec<u32>,
    /// Candidate indices.
    slots: Vec<u32>,
    /// Candidates found by the collection (those after come from the
    /// supplement).
    n_collected: usize,
    /// Per target, `words` bits: which collected candidates lie within
    /// its guessed support (`r2 <= cutoff2`), set by the collection.
    within: Vec<u64>,
    /// Words of `within` per target.
    words: usize,
    /// Per target, the squared guessed support its bits were taken at
    /// (negative: no bits, the target's list needs the full scan).
    cutoff2: Vec<f64>,
}

/// A cell as the neighbour phase reads it: the gather's, `r_max` the
/// largest support `2h` of its sources (set once `h` is known).
type PairCell = crate::gather::BallCell;

/// A particle as the neighbour phase reads it (`Pod`).
#[derive(Clone, Copy, Debug, Default, PartialEq, Pod, Zeroable)]
#[repr(C)]
struct PairSource {
    pos: [f64; 3],
    /// Support `2h` (once known).
    radius: f64,
    /// Global index.
    id: u64,
    /// 1 if the particle counts as a neighbour.
    src: u64,
}

/// What a descent reads.
struct View<'a> {
    me: u32,
    cells: &'a [PairCell],
    parts: &'a [PairSource],
    top: &'a TopTree,
    /// `(r_max, n_src)` of each top cell.
    top_cells: &'a [(f64, u32)],
    remote: Option<(&'a dyn ReadCache<PairCell>, &'a dyn ReadCache<PairSource>)>,
    metric: Metric,
}

struct Scratch<'a> {
    stack: Vec<Node>,
    r2: Vec<f64>,
    keys: Vec<u64>,
    /// The collected candidates whose support exceeds a cutoff.
    big: Vec<u64>,
    soa: Soa,
    memo_cells: Memo<'a, PairCell>,
    memo_parts: Memo<'a, PairSource>,
}

/// A group's candidates' coordinates and supports, structure of arrays,
/// so the distance loops vectorise.
#[derive(Default)]
struct Soa {
    x: Vec<f64>,
    y: Vec<f64>,
    z: Vec<f64>,
    r: Vec<f64>,
}

impl Soa {
    fn fill(&mut self, cands: &[Cand]) {
        self.x.clear();
        self.y.clear();
        self.z.clear();
        self.r.clear();
        for c in cands {
            self.x.push(c.pos[0]);
            self.y.push(c.pos[1]);
            self.z.push(c.pos[2]);
            self.r.push(c.radius);
        }
    }

    /// Squared (minimum-image) distances from `q` to every candidate, as
    /// [`Metric::r2`] computes them (the same bits), into `out`.
    #[inline]
    fn r2_from<const P: bool>(&self, m: Metric, q: [f64; 3], out: &mut Vec<f64>) {
        out.clear();
        out.extend(
            self.x
                .iter()
                .zip(&self.y)
                .zip(&self.z)
                .map(|((&x, &y), &z)| {
                    let dx = m.fold::<P>(q[0] - x, 0);
                    let dy = m.fold::<P>(q[1] - y, 1);
                    let dz = m.fold::<P>(q[2] - z, 2);
                    dx * dx + dy * dy + dz * dz
                }),
        );
    }
}

impl Scratch<'_> {
    fn new(remote: bool) -> Self {
        Scratch {
            stack: Vec::with_capacity(128),
            r2: Vec::new(),
            keys: Vec::new(),
            big: Vec::new(),
            soa: Soa::default(),
            memo_cells: Memo::new(remote),
            memo_parts: Memo::new(remote),
        }
    }
}

/// The neighbours of one force calculation: every target's `h` and pair
/// list ([`PairLists::build`]), iterated by [`PairLists::for_each`].
pub struct PairLists {
    groups: Vec<Group>,
    /// `h` of every particle of this rank, the caller's order: fresh for
    /// the targets, the caller's `h_old` for the others (0 for
    /// non-sources that are not targets).
    pub h: Vec<f64>,
    /// Read-cache traffic of the build.
    pub cache: CacheStats,
    /// Counts of the build.
    pub stats: PairStats,
    metric: Metric,
}

/// The largest cells holding at most `size` particles that are sources
/// or targets (`used`, tree order), or leaves; preorder.
fn group_cells(cells: &[PairCell], used: &[bool], size: u32) -> Vec<u32> {
    let mut out = Vec::new();
    if cells.is_empty() {
        return out;
    }
    // Bottom-up counts: a child's index exceeds its parent's.
    let mut n_used = vec![0u32; cells.len()];
    for i in (0..cells.len()).rev() {
        let c = &cells[i];
        n_used[i] = if c.right == LEAF {
            used[c.first as usize..(c.first + c.count) as usize]
                .iter()
                .filter(|&&u| u)
                .count() as u32
        } else {
            n_used[i + 1] + n_used[c.right as usize]
        };
    }
    let mut stack = vec![0u32];
    while let Some(i) = stack.pop() {
        let c = &cells[i as usize];
        if n_used[i as usize] <= size || c.right == LEAF {
            out.push(i);
        } else {
            stack.push(c.right);
            stack.push(i + 1);
        }
    }
    out
}

/// Which sources a descent keeps: within `reach` of the group's box
/// (collection), or beyond it but within their own support (the
/// supplement).
#[derive(Clone, Copy, Debug, PartialEq)]
enum Want {
    Within(f64),
    Beyond(f64),
}

/// Append to `out` the sources of the descent `want` from the group box
/// `lo..hi`, in a fixed order (left child first).
fn descend<'a, const P: bool>(
    v: &View<'a>,
    s: &mut Scratch<'a>,
    lo: &[f64; 3],
    hi: &[f64; 3],
    want: Want,
    out: &mut Vec<Cand>,
) {
    s.stack.clear();
    if v.top.cells.is_empty() {
        return;
    }
    s.stack.push(top_node(v.top, 0));
    let m = v.metric;
    let reach_b = match want {
        Want::Within(r) | Want::Beyond(r) => r * PRUNE_SLACK,
    };
    // A cell may hold wanted sources if it lies within reach_b (Within),
    // or its largest support exceeds reach_b and reaches the box (Beyond).
    let cell_ok = |clo: &[f64; 3], chi: &[f64; 3], r_max: f64| match want {
        Want::Within(_) => box_box_d2::<P>(m, lo, hi, clo, chi) <= reach_b * reach_b,
        Want::Beyond(_) => {
            let r = r_max * PRUNE_SLACK;
            r > reach_b && box_box_d2::<P>(m, lo, hi, clo, chi) <= r * r
        }
    };
    while let Some(node) = s.stack.pop() {
        match node {
            Node::Top(i) => {
                let c = &v.top.cells[i as usize];
                let (r_max, n_src) = v.top_cells[i as usize];
                if n_src == 0 || !cell_ok(&c.lo, &c.hi, r_max) {
                    continue;
                }
                s.stack.push(top_node(v.top, c.right));
                s.stack.push(top_node(v.top, i + 1));
            }
            Node::Local(rank, i) => {
                let c = if rank == v.me {
                    v.cells[i as usize]
                } else {
                    let (rc, _) = v.remote.expect("remote cell without a cache");
                    s.memo_cells.get(rc, rank, i)
                };
                if c.n_src == 0 || !cell_ok(&c.lo, &c.hi, c.r_max) {
                    continue;
                }
                if c.right != LEAF {
                    s.stack.push(Node::Local(rank, c.right));
                    s.stack.push(Node::Local(rank, i + 1));
                    continue;
                }
                for t in c.first..c.first + c.count {
                    let p = if rank == v.me {
                        v.parts[t as usize]
                    } else {
                        let (_, rp) = v.remote.expect("remote particle without a cache");
                        s.memo_parts.get(rp, rank, t)
                    };
                    if p.src == 0 {
                        continue;
                    }
                    let d2 = m.box_d2::<P>(p.pos, lo, hi);
                    let within = d2 <= reach_b * reach_b;
                    let keep = match want {
                        Want::Within(_) => within,
                        Want::Beyond(_) => {
                            let r = p.radius * PRUNE_SLACK;
                            !within && d2 <= r * r
                        }
                    };
                    if keep {
                        out.push(Cand {
                            pos: p.pos,
                            radius: p.radius,
                            id: p.id,
                            rank,
                            index: t,
                        });
                    }
                }
            }
        }
    }
}

impl PairLists {
    /// The `h` and pair lists of the `targets` (this rank's particles,
    /// the caller's order) among the `sources` (every rank's) on `tree`:
    /// `h_old` (the caller's order) guesses the targets' `h` and is the
    /// `h` of every source that is not a target; `h_min` floors the
    /// targets' `h`; `mass` is the tree's masses (the caller's order).
    /// Collective.
    ///
    /// Errors: arrays of the wrong length, `n_smooth` larger than the
    /// sources or (periodic) than the sources within half the box's
    /// shortest side, a support reaching half that side.
    #[allow(clippy::too_many_arguments)]
    pub fn build<M: Mdl>(
        mdl: &M,
        tree: &GlobalTree,
        mass: &[f64],
        sources: &[bool],
        targets: &[bool],
        h_old: &[f64],
        h_min: &[f64],
        opts: &PairOptions,
    ) -> Result<PairLists, TreeError> {
        let n = tree.len();
        let mut check = Ok(());
        for (field, len) in [
            ("mass", mass.len()),
            ("sources", sources.len()),
            ("targets", targets.len()),
            ("previous h", h_old.len()),
            ("minimum h", h_min.len()),
        ] {
            if len != n && check.is_ok() {
                check = Err(TreeError::LengthMismatch {
                    field,
                    expected: n,
                    found: len,
                });
            }
        }
        if check.is_ok() && !(1..=1 << 16).contains(&opts.group_size) {
            check = Err(TreeError::BadOption {
                name: "group_size",
                value: opts.group_size.to_string(),
                reason: "a group holds 1 to 65536 particles",
            });
        }
        if !mdl.all_ok(check.is_ok()) {
            check?;
            return Err(TreeError::OtherRank);
        }
        let t = &tree.tree;
        let metric = Metric::new(tree.periodic);
        let k = opts.n_smooth;
        let mut cache = CacheStats::default();
        let mut stats = PairStats::default();

        // Tree-ordered sources, cells with their source counts.
        // The O(N) maps here run in parallel: done serially they were a
        // tenth of the default run's wall time on the main thread alone.
        let mut parts: Vec<PairSource> = t
            .sources
            .par_iter()
            .zip(&t.order)
            .map(|(s, &i)| PairSource {
                pos: s.pos,
                radius: 0.0,
                id: tree.first_global() + u64::from(i),
                src: u64::from(sources[i as usize]),
            })
            .collect();
        let mut cells: Vec<PairCell> = t.cells.par_iter().map(PairCell::of).collect();
        sweep(&mut cells, &parts);
        let root = |cells: &[PairCell]| cells.first().map_or((0.0, 0), |c| (c.r_max, c.n_src));
        let mut top = top_ball(mdl, &tree.top, Some(root(&cells)));

        // The groups holding targets, each with its targets' guesses.
        let target_t: Vec<bool> = t.order.par_iter().map(|&i| targets[i as usize]).collect();
        let used: Vec<bool> = t
            .order
            .par_iter()
            .map(|&i| targets[i as usize] || sources[i as usize])
            .collect();
        let mut groups: Vec<Group> = group_cells(&cells, &used, opts.group_size as u32)
            .into_par_iter()
            .filter_map(|g| {
                let c = &t.cells[g as usize];
                let ts: Vec<u32> = (c.first..c.first + c.count)
                    .filter(|&p| target_t[p as usize])
                    .collect();
                (!ts.is_empty()).then(|| Group {
                    cell: g,
                    targets: ts,
                    ..Group::default()
                })
            })
            .collect();
        let guess = |p: u32| {
            let h = h_old[t.order[p as usize] as usize];
            if h.is_finite() && h > 0.0 {
                2.0 * h * (1.0 + opts.guess_margin)
            } else {
                0.0
            }
        };

        // 1. Collect within the guessed reach; h of the targets that can.
        let mut h_t: Vec<f64> = vec![f64::NAN; n];
        let remote = mdl.size() > 1;
        let collect_phase = |view: &View<'_>, groups: &mut [Group]| -> Vec<(u32, f64)> {
            groups
                .par_iter_mut()
                .map_init(
                    || Scratch::new(remote),
                    |s, g| {
                        let c = &t.cells[g.cell as usize];
                        g.reach = g.targets.iter().map(|&p| guess(p)).fold(0.0, f64::max);
                        g.cands.clear();
                        if g.reach > 0.0 {
                            if metric.is_periodic() {
                                descend::<true>(
                                    view,
                                    s,
                                    &c.lo,
                                    &c.hi,
                                    Want::Within(g.reach),
                                    &mut g.cands,
                                );
                            } else {
                                descend::<false>(
                                    view,
                                    s,
                                    &c.lo,
                                    &c.hi,
                                    Want::Within(g.reach),
                                    &mut g.cands,
                                );
                            }
                        }
                        let mut found = Vec::with_capacity(g.targets.len());
                        s.soa.fill(&g.cands);
                        g.n_collected = g.cands.len();
                        g.words = g.cands.len().div_ceil(64);
                        g.within.clear();
                        g.within.resize(g.words * g.targets.len(), 0);
                        g.cutoff2.clear();
                        for (j, &p) in g.targets.iter().enumerate() {
                            let x = view.parts[p as usize].pos;
                            // Only the candidates within the guess can be
                            // among the k nearest when k of them are. The
                            // bits of a non-negative float order as it does.
                            let reach = guess(p);
                            let reach2 = reach * reach;
                            if metric.is_periodic() {
                                s.soa.r2_from::<true>(metric, x, &mut s.r2);
                            } else {
                                s.soa.r2_from::<false>(metric, x, &mut s.r2);
                            }
                            let bits = &mut g.within[j * g.words..(j + 1) * g.words];
                            mark_within(&s.r2, reach2, bits, &mut s.keys);
                            if s.keys.len() >= k && k > 0 {
                                let (_, &mut r2k, _) = s.keys.select_nth_unstable(k - 1);
                                found.push((p, 0.5 * f64::from_bits(r2k).sqrt()));
                                g.cutoff2.push(reach2);
                            } else {
                                g.cutoff2.push(-1.0);
                            }
                        }
                        found
                    },
                )
                .flatten()
                .collect()
        };
        let found = with_caches(mdl, &cells, &parts, &mut cache, |rem| {
            let view = View {
                me: tree.rank.0 as u32,
                cells: &cells,
                parts: &parts,
                top: &tree.top,
                top_cells: &top,
                remote: rem,
                metric,
            };
            collect_phase(&view, &mut groups)
        });
        for (p, h) in found {
            h_t[p as usize] = h;
        }

        // 2. The per-particle search for the rest (collective).
        let inv = tree.inverse_order();
        let fail: Vec<bool> = (0..n)
            .into_par_iter()
            .map(|i| targets[i] && h_t[inv[i] as usize].is_nan())
            .collect();
        stats.fallbacks = fail.iter().filter(|&&f| f).count() as u64;
        let total_fail = mdl.sum_u64(stats.fallbacks);
        let n_src = sources.iter().filter(|&&s| s).count() as u64;
        let total_src = mdl.sum_u64(n_src);
        if k as u64 > total_src {
            return Err(TreeError::BadOption {
                name: "n_smooth",
                value: format!("{k} (with {total_src} sources in all)"),
                reason: "there must be at least n_smooth particles to be neighbours",
            });
        }
        if total_fail > 0 {
            let nopts = NeighbourOptions {
                n_smooth: k,
                periodic: tree.periodic,
                lists: false,
                density: false,
                n_bucket: t.n_bucket,
                ..NeighbourOptions::default()
            };
            let select = KnnSelect {
                sources: Some(sources),
                targets: Some(&fail),
            };
            let r = knn_on_tree(mdl, tree, mass, &select, &nopts)?;
            cache.merge(&r.cache);
            for (tp, &i) in t.order.iter().enumerate() {
                if fail[i as usize] {
                    h_t[tp] = r.h[i as usize];
                }
            }
        }

        // Every h: the targets' (floored), the others' old.
        let h: Vec<f64> = (0..n)
            .into_par_iter()
            .map(|i| {
                if targets[i] {
                    h_t[inv[i] as usize].max(h_min[i])
                } else if sources[i] {
                    h_old[i]
                } else {
                    0.0
                }
            })
            .collect();
        let limit = tree
            .periodic
            .map_or(f64::INFINITY, |l| 0.5 * l[0].min(l[1]).min(l[2]));
        let bad =
            (0..n).find(|&i| (sources[i] || targets[i]) && (2.0 * h[i] >= limit || h[i].is_nan()));
        let check = match bad {
            Some(i) => Err(TreeError::BadOption {
                name: "n_smooth",
                value: format!("{k} (particle {i}: h = {})", h[i]),
                reason: "the smoothing sphere 2h must stay below half the periodic box's \
                         shortest side",
            }),
            None => Ok(()),
        };
        if !mdl.all_ok(check.is_ok()) {
            check?;
            return Err(TreeError::OtherRank);
        }
        parts
            .par_iter_mut()
            .zip(&t.order)
            .for_each(|(p, &i)| p.radius = 2.0 * h[i as usize]);
        sweep(&mut cells, &parts);
        top = top_ball(mdl, &tree.top, Some(root(&cells)));

        // 3. Supports known: recollect where they outgrew the guess, add
        // the sources whose support reaches a group from beyond its reach,
        // then each target's list.
        let finish = |view: &View<'_>, groups: &mut [Group]| -> (u64, u64, u64, u64) {
            groups
                .par_iter_mut()
                .map_init(
                    || Scratch::new(remote),
                    |s, g| {
                        let c = &t.cells[g.cell as usize];
                        let need = g
                            .targets
                            .iter()
                            .map(|&p| view.parts[p as usize].radius)
                            .fold(0.0, f64::max);
                        let mut again = 0;
                        if need > g.reach {
                            g.reach = need;
                            g.cands.clear();
                            // The bits were of the old candidates.
                            g.n_collected = 0;
                            g.cutoff2.iter_mut().for_each(|c| *c = -1.0);
                            again = 1;
                            if metric.is_periodic() {
                                descend::<true>(
                                    view,
                                    s,
                                    &c.lo,
                                    &c.hi,
                                    Want::Within(g.reach),
                                    &mut g.cands,
                                );
                            } else {
                                descend::<false>(
                                    view,
                                    s,
                                    &c.lo,
                                    &c.hi,
                                    Want::Within(g.reach),
                                    &mut g.cands,
                                );
                            }
                        } else {
                            // The candidates' supports, now known.
                            for cd in &mut g.cands {
                                cd.radius = if cd.rank == view.me {
                                    view.parts[cd.index as usize].radius
                                } else {
                                    let (_, rp) =
                                        view.remote.expect("remote particle without a cache");
                                    s.memo_parts.get(rp, cd.rank, cd.index).radius
                                };
                            }
                        }
                        if metric.is_periodic() {
                            descend::<true>(
                                view,
                                s,
                                &c.lo,
                                &c.hi,
                                Want::Beyond(g.reach),
                                &mut g.cands,
                            );
                        } else {
                            descend::<false>(
                                view,
                                s,
                                &c.lo,
                                &c.hi,
                                Want::Beyond(g.reach),
                                &mut g.cands,
                            );
                        }
                        g.offsets.clear();
                        g.slots.clear();
                        g.offsets.push(0);
                        s.soa.fill(&g.cands);
                        // A target whose bits were taken at a cutoff
                        // covering its own support finds every pair among
                        // its bits and the collected candidates whose
                        // support exceeds the smallest such cutoff (`big`):
                        // any other lies beyond both supports.
                        let usable = |j: usize| {
                            let c2 = g.cutoff2[j];
                            let r = view.parts[g.targets[j] as usize].radius;
                            c2 >= 0.0 && r * r <= c2
                        };
                        let c2_min = (0..g.targets.len())
                            .filter(|&j| usable(j))
                            .map(|j| g.cutoff2[j])
                            .fold(f64::INFINITY, f64::min);
                        s.big.clear();
                        s.big.resize(g.words, 0);
                        for (slot, &r) in s.soa.r[..g.n_collected].iter().enumerate() {
                            s.big[slot / 64] |= u64::from(r * r > c2_min) << (slot % 64);
                        }
                        let mut full = 0;
                        for (j, &p) in g.targets.iter().enumerate() {
                            let me = view.parts[p as usize];
                            if usable(j) {
                                let bits = &g.within[j * g.words..(j + 1) * g.words];
                                if metric.is_periodic() {
                                    pairs_from_bits::<true>(
                                        metric,
                                        me.pos,
                                        me.radius,
                                        bits,
                                        &s.big,
                                        &s.soa,
                                        g.n_collected,
                                        &mut g.slots,
                                    );
                                } else {
                                    pairs_from_bits::<false>(
                                        metric,
                                        me.pos,
                                        me.radius,
                                        bits,
                                        &s.big,
                                        &s.soa,
                                        g.n_collected,
                                        &mut g.slots,
                                    );
                                }
                            } else {
                                full += 1;
                                if metric.is_periodic() {
                                    s.soa.r2_from::<true>(metric, me.pos, &mut s.r2);
                                } else {
                                    s.soa.r2_from::<false>(metric, me.pos, &mut s.r2);
                                }
                                for (slot, (&r2, &rj)) in s.r2.iter().zip(&s.soa.r).enumerate() {
                                    let reach = me.radius.max(rj);
                                    if r2 < reach * reach {
                                        g.slots.push(slot as u32);
                                    }
                                }
                            }
                            g.offsets.push(g.slots.len() as u32);
                        }
                        g.within = Vec::new();
                        g.cutoff2 = Vec::new();
                        (again, g.cands.len() as u64, g.slots.len() as u64, full)
                    },
                )
                .reduce(
                    || (0, 0, 0, 0),
                    |a, b| (a.0 + b.0, a.1 + b.1, a.2 + b.2, a.3 + b.3),
                )
        };
        let (again, n_cands, n_pairs, full) = with_caches(mdl, &cells, &parts, &mut cache, |rem| {
            let view = View {
                me: tree.rank.0 as u32,
                cells: &cells,
                parts: &parts,
                top: &tree.top,
                top_cells: &top,
                remote: rem,
                metric,
            };
            finish(&view, &mut groups)
        });
        stats.recollected = again;
        stats.candidates = n_cands;
        stats.pairs = n_pairs;
        stats.full_scans = full;
        Ok(PairLists {
            groups,
            h,
            cache,
            stats,
            metric,
        })
    }

    /// Every particle of this rank (the caller's order) that is a
    /// neighbour of some target of the build, on any rank: GASOLINE's
    /// "neighbours of active" of its fast gas mode. Collective.
    pub fn neighbour_marks<M: Mdl>(&self, mdl: &M, tree: &GlobalTree) -> Vec<bool> {
        let t = &tree.tree;
        let me = tree.rank.0;
        let mut marked_t = vec![false; t.order.len()];
        let mut send: Vec<Vec<u32>> = vec![Vec::new(); mdl.size()];
        for g in &self.groups {
            for &slot in &g.slots {
                let c = &g.cands[slot as usize];
                if c.rank as usize == me {
                    marked_t[c.index as usize] = true;
                } else {
                    send[c.rank as usize].push(c.index);
                }
            }
        }
        for v in &mut send {
            v.sort_unstable();
            v.dedup();
        }
        for v in mdl.all_to_all_v(&send) {
            for p in v {
                marked_t[p as usize] = true;
            }
        }
        let mut out = vec![false; t.order.len()];
        for (p, &i) in t.order.iter().enumerate() {
            out[i as usize] = marked_t[p];
        }
        out
    }

    /// For every target in `mask` (the caller's order; `None`: every
    /// target of the build), `f(i, &data[i], neighbours)` with each
    /// neighbour's `data` (every rank's, the caller's order on each);
    /// results in the caller's order (`R::default()` elsewhere) and this
    /// rank's read-cache traffic. The neighbours come in the build's
    /// fixed order. Collective.
    pub fn for_each<M, T, R, F>(
        &self,
        mdl: &M,
        tree: &GlobalTree,
        data: &[T],
        mask: Option<&[bool]>,
        f: F,
    ) -> Result<(Vec<R>, CacheStats), TreeError>
    where
        M: Mdl,
        T: Pod + Send + Sync,
        R: Default + Clone + Send,
        F: Fn(usize, &T, &Neighbours<'_, T>) -> R + Sync,
    {
        let n = tree.len();
        let bad = data.len() != n || mask.is_some_and(|m| m.len() != n);
        if !mdl.all_ok(!bad) {
            return Err(if bad {
                TreeError::LengthMismatch {
                    field: "pair data or mask",
                    expected: n,
                    found: data.len(),
                }
            } else {
                TreeError::OtherRank
            });
        }
        let t = &tree.tree;
        let data_t: Vec<T> = t.order.par_iter().map(|&i| data[i as usize]).collect();
        let me = tree.rank.0 as u32;
        let metric = self.metric;
        let run = |remote: Option<&dyn ReadCache<T>>| -> Vec<Vec<(u32, R)>> {
            self.groups
                .par_iter()
                .map_init(
                    || {
                        (
                            Memo::<T>::new(remote.is_some()),
                            Vec::<T>::new(),
                            Vec::<Hit>::new(),
                        )
                    },
                    |(memo, cand_data, hits), g| {
                        let wanted = |p: u32| mask.is_none_or(|m| m[t.order[p as usize] as usize]);
                        if !g.targets.iter().any(|&p| wanted(p)) {
                            return Vec::new();
                        }
                        cand_data.clear();
                        for cd in &g.cands {
                            cand_data.push(if cd.rank == me {
                                data_t[cd.index as usize]
                            } else {
                                memo.get(
                                    remote.expect("remote data without a cache"),
                                    cd.rank,
                                    cd.index,
                                )
                            });
                        }
                        let mut out = Vec::with_capacity(g.targets.len());
                        for (j, &p) in g.targets.iter().enumerate() {
                            if !wanted(p) {
                                continue;
                            }
                            let x = t.sources[p as usize].pos;
                            hits.clear();
                            for &slot in &g.slots[g.offsets[j] as usize..g.offsets[j + 1] as usize]
                            {
                                let cd = &g.cands[slot as usize];
                                let dx = if metric.is_periodic() {
                                    metric.dx::<true>(x, cd.pos)
                                } else {
                                    metric.dx::<false>(x, cd.pos)
                                };
                                hits.push(Hit {
                                    dx,
                                    r2: dx[0] * dx[0] + dx[1] * dx[1] + dx[2] * dx[2],
                                    radius: cd.radius,
                                    id: cd.id,
                                    slot,
                                });
                            }
                            let nb = Neighbours::new(hits, cand_data);
                            out.push((
                                p,
                                f(t.order[p as usize] as usize, &data_t[p as usize], &nb),
                            ));
                        }
                        out
                    },
                )
                .collect()
        };
        let (per_group, cache) = if mdl.size() == 1 {
            (run(None), CacheStats::default())
        } else {
            mdl.with_read_cache(&data_t, 32, |rc| run(Some(rc)))
        };
        let mut out = vec![R::default(); n];
        for (p, r) in per_group.into_iter().flatten() {
            out[t.order[p as usize] as usize] = r;
        }
        Ok((out, cache))
    }
}

/// Set in `bits` the candidates with `r2 <= reach2` (bit `b` of word `w`:
/// candidate `64 w + b`) and put their squared distances' bits, in order,
/// in `keys`.
#[inline]
fn mark_within(r2: &[f64], reach2: f64, bits: &mut [u64], keys: &mut Vec<u64>) {
    keys.clear();
    for (word, chunk) in bits.iter_mut().zip(r2.chunks(64)) {
        let mut w = 0u64;
        for (b, &x) in chunk.iter().enumerate() {
            w |= u64::from(x <= reach2) << b;
        }
        *word = w;
        while w != 0 {
            keys.push(chunk[w.trailing_zeros() as usize].to_bits());
            w &= w - 1;
        }
    }
}

/// A target's pairs (`r2 < max(R_i, R_j)^2`) among the collected
/// candidates its `bits` or `big` mark, then among the supplement's
/// (`soa` from `n_collected` on, all tested), appended to `out` in
/// candidate order. The squared distances are computed as
/// [`Soa::r2_from`] does (the same bits).
#[allow(clippy::too_many_arguments)]
#[inline]
fn pairs_from_bits<const P: bool>(
    m: Metric,
    q: [f64; 3],
    radius: f64,
    bits: &[u64],
    big: &[u64],
    soa: &Soa,
    n_collected: usize,
    out: &mut Vec<u32>,
) {
    let pair = |slot: usize| {
        let dx = m.fold::<P>(q[0] - soa.x[slot], 0);
        let dy = m.fold::<P>(q[1] - soa.y[slot], 1);
        let dz = m.fold::<P>(q[2] - soa.z[slot], 2);
        let r2 = dx * dx + dy * dy + dz * dz;
        let reach = radius.max(soa.r[slot]);
        r2 < reach * reach
    };
    // Written without a branch on the test (it mispredicts often): every
    // tested slot is stored, and the cursor advances past the pairs.
    let start = out.len();
    let tested: usize = bits
        .iter()
        .zip(big)
        .map(|(a, b)| (a | b).count_ones() as usize)
        .sum();
    out.resize(start + tested + (soa.x.len() - n_collected), 0);
    let mut c = start;
    for (wi, (&word, &extra)) in bits.iter().zip(big).enumerate() {
        let mut w = word | extra;
        while w != 0 {
            let slot = wi * 64 + w.trailing_zeros() as usize;
            out[c] = slot as u32;
            c += usize::from(pair(slot));
            w &= w - 1;
        }
    }
    for slot in n_collected..soa.x.len() {
        out[c] = slot as u32;
        c += usize::from(pair(slot));
    }
    out.truncate(c);
}

/// Source counts and largest supports of every cell, bottom-up (children
/// follow their parent in preorder).
fn sweep(cells: &mut [PairCell], parts: &[PairSource]) {
    // The buckets in parallel (most of the work, and a max and a count
    // are the same in any order), then the cells above them.
    cells.par_iter_mut().for_each(|c| {
        if c.right == LEAF {
            (c.r_max, c.n_src) = parts[c.first as usize..(c.first + c.count) as usize]
                .iter()
                .filter(|p| p.src != 0)
                .fold((0.0f64, 0u32), |(r, k), p| (r.max(p.radius), k + 1));
        }
    });
    for i in (0..cells.len()).rev() {
        let c = cells[i];
        if c.right != LEAF {
            let (l, r) = (cells[i + 1], cells[c.right as usize]);
            cells[i].r_max = l.r_max.max(r.r_max);
            cells[i].n_src = l.n_src + r.n_src;
        }
    }
}

/// Run `f` with read caches over every rank's cells and sources (none on
/// one rank), adding their traffic to `cache`.
fn with_caches<M: Mdl, R>(
    mdl: &M,
    cells: &[PairCell],
    parts: &[PairSource],
    cache: &mut CacheStats,
    f: impl FnOnce(Option<(&dyn ReadCache<PairCell>, &dyn ReadCache<PairSource>)>) -> R,
) -> R {
    if mdl.size() == 1 {
        return f(None);
    }
    let ((out, sp), sc) = mdl.with_read_cache(cells, 16, |rc| {
        mdl.with_read_cache(parts, 32, |rp| f(Some((rc, rp))))
    });
    cache.merge(&sc);
    cache.merge(&sp);
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::global::{FrameOrigin, TreeOptions};
    use benzine_mdl::threads::ThreadsMdl;
    use benzine_particles::plummer::{plummer, uniform_cube};

    /// The h and sorted pair lists `(id, r2)` of every target.
    type Out = (Vec<f64>, Vec<Vec<(u64, f64)>>, PairStats);

    fn run<M: Mdl>(
        mdl: &M,
        pos: &[[f64; 3]],
        sources: &[bool],
        targets: &[bool],
        h_old: &[f64],
        periodic: Option<[f64; 3]>,
        k: usize,
    ) -> Out {
        let n = pos.len();
        let opts = TreeOptions {
            periodic,
            origin: FrameOrigin::At([0.0; 3]),
            moments: false,
            ..TreeOptions::default()
        };
        let mass = vec![1.0; n];
        let tree = GlobalTree::build(mdl, pos, &mass, &vec![0.0; n], &opts).unwrap();
        let popts = PairOptions {
            n_smooth: k,
            ..PairOptions::default()
        };
        let pl = PairLists::build(
            mdl,
            &tree,
            &mass,
            sources,
            targets,
            h_old,
            &vec![0.0; n],
            &popts,
        )
        .unwrap();
        let id0 = tree.first_global();
        let data: Vec<u64> = (0..n as u64).map(|i| id0 + i).collect();
        let (lists, _) = pl
            .for_each(mdl, &tree, &data, None, |i, d, nb| {
                assert_eq!(*d, id0 + i as u64);
                nb.iter()
                    .map(|(h, d)| {
                        assert_eq!(h.id, *d);
                        (h.id, h.r2)
                    })
                    .collect::<Vec<_>>()
            })
            .unwrap();
        (pl.h, lists, pl.stats)
    }

    fn sorted(mut v: Vec<(u64, f64)>) -> Vec<(u64, f64)> {
        v.sort_by_key(|x| x.0);
        v
    }

    /// h against the per-particle search (bit for bit), pair lists against
    /// brute force over the symmetric rule, for good, poor and no guesses.
    #[test]
    fn matches_the_search_and_brute_force() {
        let k = 24;
        let p = plummer(3000, 1.0, 1.0, 0.0, 17);
        let u = uniform_cube(2500, 1.0, 0.0, 2.0, 0.0, 18);
        for (name, pos, periodic) in [
            ("plummer open", &p.pos, None),
            ("uniform periodic", &u.pos, Some([2.0; 3])),
        ] {
            let n = pos.len();
            let sources: Vec<bool> = (0..n).map(|i| i % 5 != 2).collect();
            let targets: Vec<bool> = (0..n).map(|i| sources[i] && i % 3 != 1).collect();
            // The per-particle search's h among the sources.
            let mdl = ThreadsMdl::single();
            let nopts = NeighbourOptions {
                n_smooth: k,
                periodic,
                lists: false,
                density: false,
                ..NeighbourOptions::default()
            };
            let opts = TreeOptions {
                periodic,
                origin: FrameOrigin::At([0.0; 3]),
                moments: false,
                ..TreeOptions::default()
            };
            let tree = GlobalTree::build(&mdl, pos, &vec![1.0; n], &vec![0.0; n], &opts).unwrap();
            let want_h = knn_on_tree(
                &mdl,
                &tree,
                &vec![1.0; n],
                &KnnSelect {
                    sources: Some(&sources),
                    targets: None,
                },
                &nopts,
            )
            .unwrap()
            .h;
            // Guesses: exact, 30 percent small, doubled, none.
            for (g, scale) in [
                ("exact", 1.0),
                ("small", 0.7),
                ("large", 2.0),
                ("none", 0.0),
            ] {
                let h_old: Vec<f64> = want_h.iter().map(|h| h * scale).collect();
                let (h, lists, stats) = run(&mdl, pos, &sources, &targets, &h_old, periodic, k);
                for i in 0..n {
                    if targets[i] {
                        assert_eq!(h[i], want_h[i], "{name} {g}: h of {i}");
                    } else if sources[i] {
                        assert_eq!(h[i], h_old[i], "{name} {g}: old h of {i}");
                    }
                }
                if g == "exact" || g == "large" {
                    assert_eq!(stats.fallbacks, 0, "{name} {g}");
                }
                let n_targets = targets.iter().filter(|&&t| t).count() as u64;
                if g == "none" {
                    assert_eq!(stats.fallbacks, n_targets);
                }
                // Without bits (no guess, or a guess too small: every group
                // collected again) every list is a full scan; with a guess
                // that holds, none is, so the brute-force check below
                // covers both ways.
                if g == "none" || g == "small" {
                    assert_eq!(stats.full_scans, n_targets, "{name} {g}");
                } else {
                    assert_eq!(stats.full_scans, 0, "{name} {g}");
                }
                // Brute force: sources within max(2 h_i, 2 h_j).
                let m = Metric::new(periodic);
                for i in (0..n).filter(|&i| targets[i]).step_by(7) {
                    let want: Vec<(u64, f64)> = (0..n)
                        .filter(|&j| sources[j])
                        .filter_map(|j| {
                            let r2 = if periodic.is_some() {
                                m.r2::<true>(pos[i], pos[j])
                            } else {
                                m.r2::<false>(pos[i], pos[j])
                            };
                            let reach = 2.0 * h[i].max(h[j]);
                            (r2 < reach * reach).then_some((j as u64, r2))
                        })
                        .collect();
                    assert_eq!(sorted(lists[i].clone()), want, "{name} {g}: pairs of {i}");
                }
            }
        }
    }

    /// Groups are the largest cells of at most `group_size` sources or
    /// targets: particles that are neither (dark matter beside gas) do not
    /// shrink them. Every group is a leaf or within the size, and its
    /// parent (if any) is over it.
    #[test]
    fn groups_count_sources_and_targets_only() {
        let u = uniform_cube(6000, 1.0, 0.0, 1.0, 0.0, 29);
        let n = u.len();
        let opts = TreeOptions {
            origin: FrameOrigin::At([0.0; 3]),
            moments: false,
            ..TreeOptions::default()
        };
        let mdl = ThreadsMdl::single();
        let tree = GlobalTree::build(&mdl, &u.pos, &vec![1.0; n], &vec![0.0; n], &opts).unwrap();
        let t = &tree.tree;
        // Half the particles used, as gas among dark matter.
        let used: Vec<bool> = t.order.iter().map(|&i| i % 2 == 0).collect();
        let cells: Vec<PairCell> = t.cells.iter().map(PairCell::of).collect();
        let count = |c: &PairCell| {
            used[c.first as usize..(c.first + c.count) as usize]
                .iter()
                .filter(|&&u| u)
                .count()
        };
        let mut parent = vec![u32::MAX; cells.len()];
        for (i, c) in cells.iter().enumerate() {
            if c.right != LEAF {
                parent[i + 1] = i as u32;
                parent[c.right as usize] = i as u32;
            }
        }
        let size = 32;
        let groups = group_cells(&cells, &used, size as u32);
        let mut covered = 0;
        for &g in &groups {
            let c = &cells[g as usize];
            assert!(c.right == LEAF || count(c) <= size, "group {g}");
            if let Some(&p) = parent.get(g as usize).filter(|&&p| p != u32::MAX) {
                assert!(
                    count(&cells[p as usize]) > size,
                    "group {g} is not the largest"
                );
            }
            covered += c.count;
        }
        // The groups tile the particles, and hold about 2 x 32 particles
        // each (half used), not 32.
        assert_eq!(covered as usize, n);
        let mean = n as f64 / groups.len() as f64;
        assert!(mean > 32.0, "{mean} particles per group");
    }

    /// Three ranks find the same h and pair sets as one; one rank's lists
    /// are the same, in order, on one and three threads.
    #[test]
    fn ranks_and_threads_agree() {
        let k = 32;
        let u = uniform_cube(4000, 1.0, 0.0, 1.0, 0.0, 23);
        let n = u.len();
        let sources = vec![true; n];
        let targets = vec![true; n];
        let h_old = vec![0.08; n];
        let per = Some([1.0; 3]);
        let one = run(
            &ThreadsMdl::single(),
            &u.pos,
            &sources,
            &targets,
            &h_old,
            per,
            k,
        );
        let parts = ThreadsMdl::run(3, |mdl| {
            let r = mdl.rank().0;
            let (a, b) = (n * r / 3, n * (r + 1) / 3);
            run(
                mdl,
                &u.pos[a..b],
                &sources[a..b],
                &targets[a..b],
                &h_old[a..b],
                per,
                k,
            )
        });
        let h3: Vec<f64> = parts.iter().flat_map(|p| p.0.clone()).collect();
        let l3: Vec<Vec<(u64, f64)>> = parts.into_iter().flat_map(|p| p.1).collect();
        assert_eq!(h3, one.0);
        for i in 0..n {
            assert_eq!(
                sorted(l3[i].clone()),
                sorted(one.1[i].clone()),
                "particle {i}"
            );
        }
        for threads in [1, 3] {
            let again = benzine_mdl::on_threads(threads, || {
                run(
                    &ThreadsMdl::single(),
                    &u.pos,
                    &sources,
                    &targets,
                    &h_old,
                    per,
                    k,
                )
            });
            assert_eq!(again.0, one.0);
            assert_eq!(again.1, one.1, "{threads} threads");
        }
    }
}
