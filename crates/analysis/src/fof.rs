//! Friends-of-friends groups (Davis, Efstathiou, Frenk & White 1985):
//! two particles are friends when closer than the linking length
//! `l = b * d`, `d` the mean interparticle spacing, and a group is a class
//! of the transitive closure of friendship.
//!
//! # Algorithm
//!
//! The fixed-radius pairs `r_ij < l` come from the tree's symmetric
//! neighbour gather ([`benzine_tree::gather::gather_pairs`] with the same
//! search radius `l` for every particle, over a geometry-only
//! [`GlobalTree`]), minimum-image in a periodic box, so no second spatial
//! index is built. Every pair met is merged into a lock-free union-find
//! (an array of atomic parent indices; a union links the larger root
//! under the smaller with a compare-and-swap, finds halve paths). Because
//! a root is only ever linked under a smaller one, the root of every class
//! is its smallest particle index, whatever order the threads merge in:
//! the partition and its labels do not depend on scheduling or on the
//! thread count.
//!
//! Groups with at least `min_members` particles are numbered by
//! decreasing particle count, ties by increasing smallest particle id
//! (for [`fof`], the input index). Their properties are summed
//! sequentially in particle-id order by one rank (the same bits every
//! time): mass, the centre of mass (in a periodic box each member's
//! separation from the group's smallest-id particle is folded to the
//! minimum image before averaging, so a group straddling a face gets its
//! true centre, wrapped back into `[0, L)`; this needs every member within
//! `L/2` of that particle along each axis, true of any group much smaller
//! than the box), the mass-weighted mean velocity, and the particle count.
//!
//! The test `r < l` is strict (a pair at exactly `l` is not linked).
//!
//! # Across ranks
//!
//! [`fof_on_ranks`] links particles spread over the ranks of any [`Mdl`]
//! (thread ranks or MPI): the gather finds pairs across domain boundaries
//! too (by global index); a class that crosses ranks is labelled by its
//! smallest particle id, found by rounds of reading the labels at the far
//! ends of cross-rank pairs until none changes; each group's sums are
//! taken by the rank that holds its smallest-id particle. The catalogue
//! and its bits do not depend on the rank count or the distribution.
//! [`fof`] is the one-rank case. Measured in `docs/analysis.md`.

use crate::error::{AnalysisError, check_box, check_particles};
use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{Mdl, MdlExt, Rank};
use benzine_tree::gather::gather_pairs;
use benzine_tree::global::{FrameOrigin, GlobalTree, TreeOptions};
use std::sync::atomic::{AtomicU32, Ordering};

/// The linking length in units of the mean interparticle spacing that
/// Davis et al. (1985) introduced and that most halo catalogues use.
pub const DEFAULT_B: f64 = 0.2;

/// The default least number of particles of a group that is kept.
pub const DEFAULT_MIN_MEMBERS: usize = 20;

/// Options of a friends-of-friends search.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct FofOptions {
    /// Linking length as a fraction of the mean interparticle spacing
    /// (default [`DEFAULT_B`] = 0.2); must be positive.
    pub b: f64,
    /// The mean interparticle spacing `d` (the positions' length unit). If
    /// `None`, `(L^3 / N)^(1/3)` of the periodic box; a search without a
    /// box needs it.
    pub mean_spacing: Option<f64>,
    /// Side `L` of a periodic cubic box (the positions' unit; the box is
    /// `[0, L)^3`, positions outside are wrapped), or `None` for open
    /// boundaries.
    pub periodic: Option<f64>,
    /// The least particle count of a group that is reported (default
    /// [`DEFAULT_MIN_MEMBERS`] = 20); at least 1.
    pub min_members: usize,
}

impl Default for FofOptions {
    fn default() -> Self {
        FofOptions {
            b: DEFAULT_B,
            mean_spacing: None,
            periodic: None,
            min_members: DEFAULT_MIN_MEMBERS,
        }
    }
}

impl FofOptions {
    /// The linking length `b d` for `n` particles (the positions' length
    /// unit), after checking every option.
    pub fn linking_length(&self, n: usize) -> Result<f64, AnalysisError> {
        if !(self.b.is_finite() && self.b > 0.0) {
            return Err(AnalysisError::bad(
                "fof b",
                self.b,
                "the linking length must be a positive fraction of the mean spacing",
            ));
        }
        if self.min_members == 0 {
            return Err(AnalysisError::bad(
                "min_members",
                0,
                "a group has at least one member",
            ));
        }
        if let Some(l) = self.periodic {
            check_box(l)?;
        }
        let d = match (self.mean_spacing, self.periodic) {
            (Some(d), _) => {
                if !(d.is_finite() && d > 0.0) {
                    return Err(AnalysisError::bad(
                        "mean_spacing",
                        d,
                        "the mean interparticle spacing must be positive and finite",
                    ));
                }
                d
            }
            (None, Some(l)) => l / (n.max(1) as f64).cbrt(),
            (None, None) => {
                return Err(AnalysisError::bad(
                    "mean_spacing",
                    "none",
                    "without a periodic box the mean interparticle spacing must be given",
                ));
            }
        };
        let ll = self.b * d;
        if let Some(l) = self.periodic
            && ll >= 0.5 * l
        {
            return Err(AnalysisError::bad(
                "fof b",
                self.b,
                "the linking length must be below half the periodic box",
            ));
        }
        Ok(ll)
    }
}

/// One group.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Halo {
    /// The group's number: 0 for the largest (see the module docs).
    pub id: usize,
    /// Particle count.
    pub n: usize,
    /// Total mass (the input's unit).
    pub mass: f64,
    /// Centre of mass (the positions' unit; in `[0, L)` when periodic).
    pub com: [f64; 3],
    /// Mass-weighted mean velocity (the velocities' unit; zero without
    /// velocities).
    pub vel: [f64; 3],
    /// The smallest particle id of its members: the smallest input index
    /// for [`fof`], the smallest of the given ids for [`fof_on_ranks`].
    pub first: usize,
}

/// The groups found.
#[derive(Clone, Debug, PartialEq)]
pub struct FofResult {
    /// Per particle (input order): its group's [`Halo::id`], or -1 if its
    /// class has fewer than `min_members` particles.
    pub group: Vec<i64>,
    /// The groups of at least `min_members`, by id.
    pub halos: Vec<Halo>,
    /// The linking length used (the positions' unit).
    pub linking_length: f64,
}

/// Friends-of-friends groups of the particles at `pos` with masses `mass`
/// and (optionally) velocities `vel`, all in input order, on one rank; see
/// the module docs. [`Halo::first`] is the smallest input index of a
/// group's particles. The same as [`fof_on_ranks`] on one rank with the
/// input indices as particle ids. Errors: non-finite positions, masses or
/// velocities, non-positive masses, arrays of different lengths, an option
/// out of range.
pub fn fof(
    pos: &[[f64; 3]],
    mass: &[f64],
    vel: Option<&[[f64; 3]]>,
    opts: &FofOptions,
) -> Result<FofResult, AnalysisError> {
    let ids: Vec<u64> = (0..pos.len() as u64).collect();
    fof_on_ranks(&ThreadsMdl::single(), pos, mass, vel, &ids, opts)
}

/// A class's label: its smallest particle id, where that particle lives
/// and its position (the reference of the periodic fold of the centre).
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Label {
    id: u64,
    rank: u64,
    index: u64,
    x0: [f64; 3],
}

/// One member's share of its group's sums, sent to the group's owner.
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct Share {
    group: u64,
    id: u64,
    m: f64,
    /// Separation from the group's reference particle (minimum image).
    dx: [f64; 3],
    v: [f64; 3],
}

/// A group as its owner sends it to every rank.
#[derive(Clone, Copy, Debug, bytemuck::Pod, bytemuck::Zeroable)]
#[repr(C)]
struct GroupRecord {
    n: u64,
    first: u64,
    mass: f64,
    com: [f64; 3],
    vel: [f64; 3],
}

/// Friends-of-friends groups over every rank's particles (collective):
/// each rank passes its own particles' positions, masses, velocities
/// (optionally) and particle ids (unique over all ranks), in any
/// distribution over the ranks (ORB domains keep the communication
/// small). Returns, on every rank, [`FofResult::group`] for this rank's
/// particles (input order) and the whole catalogue [`FofResult::halos`]
/// (the same on every rank); [`Halo::first`] is the smallest particle id
/// of a group. The mean spacing, when not given, comes from the total
/// count.
///
/// Classes, catalogue and numbering do not depend on the number of ranks
/// or threads, nor on how the particles are spread over the ranks; nor do
/// the properties' bits: each group's sums are taken by its owner (the
/// rank of its smallest id) over its members in particle-id order.
///
/// Algorithm: each rank links its particles over the global tree
/// ([`gather_pairs`] finds the pairs within the linking length on every
/// rank, by global index); pairs within the rank are merged into the local
/// union-find, pairs with another rank's particle are kept as edges. Each
/// local class is labelled by its smallest particle id; then, in rounds,
/// each rank reads the labels at the far ends of its edges (a read cache)
/// and lowers its classes' labels, until no rank changes one (one round
/// per rank boundary a class crosses, plus one). Member counts, then
/// members' shares, go to the owners (all-to-all), whose groups of at
/// least `min_members` are gathered by every rank and numbered.
///
/// Errors, on every rank (the rank at fault names the particle, the others
/// say another rank failed): as [`fof`], and a particle id that appears
/// twice.
pub fn fof_on_ranks<M: Mdl>(
    mdl: &M,
    pos: &[[f64; 3]],
    mass: &[f64],
    vel: Option<&[[f64; 3]]>,
    ids: &[u64],
    opts: &FofOptions,
) -> Result<FofResult, AnalysisError> {
    let n = pos.len();
    let check = check_particles(pos, Some(mass), vel).and_then(|()| {
        if ids.len() != n {
            Err(AnalysisError::LengthMismatch {
                field: "ids",
                expected: n,
                found: ids.len(),
            })
        } else if n > u32::MAX as usize / 2 {
            Err(AnalysisError::bad(
                "particles",
                n,
                "too many particles for one rank",
            ))
        } else {
            Ok(())
        }
    });
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(AnalysisError::OtherRank);
    }
    let n_total = mdl.sum_u64(n as u64);
    let ll = opts.linking_length(n_total as usize)?;
    check_unique_ids(mdl, ids)?;
    if n_total == 0 {
        return Ok(FofResult {
            group: Vec::new(),
            halos: Vec::new(),
            linking_length: ll,
        });
    }
    let labels = link(mdl, pos, mass, ids, ll, opts.periodic)?;
    groups(mdl, pos, mass, vel, ids, &labels, opts, ll)
}

/// Fail on every rank if a particle id appears twice on any rank: each id
/// is sent to rank `id mod P`, which sorts what it gets.
fn check_unique_ids<M: Mdl>(mdl: &M, ids: &[u64]) -> Result<(), AnalysisError> {
    let p = mdl.size() as u64;
    let mut send = vec![Vec::new(); mdl.size()];
    for &id in ids {
        send[(id % p) as usize].push(id);
    }
    let mut got: Vec<u64> = mdl.all_to_all_v(&send).into_iter().flatten().collect();
    got.sort_unstable();
    let dup = got.windows(2).find(|w| w[0] == w[1]).map(|w| w[0]);
    if !mdl.all_ok(dup.is_none()) {
        return Err(match dup {
            Some(id) => AnalysisError::DuplicateId { id },
            None => AnalysisError::OtherRank,
        });
    }
    Ok(())
}

/// The final label of every local particle's class (collective).
fn link<M: Mdl>(
    mdl: &M,
    pos: &[[f64; 3]],
    mass: &[f64],
    ids: &[u64],
    ll: f64,
    periodic: Option<f64>,
) -> Result<Vec<Label>, AnalysisError> {
    let n = pos.len();
    let zeros = vec![0.0; n];
    let tree_opts = TreeOptions {
        n_bucket: 16,
        periodic: periodic.map(|l| [l; 3]),
        origin: FrameOrigin::At([0.0; 3]),
        moments: false,
    };
    let tree = GlobalTree::build(mdl, pos, mass, &zeros, &tree_opts)?;
    let parent: Vec<AtomicU32> = (0..n as u32).map(AtomicU32::new).collect();
    let radius = vec![ll; n];
    let all = vec![true; n];
    let data = vec![0u8; n];
    let first = tree.first_global();
    let local = first..first + n as u64;
    // Pairs within this rank are merged at once; those with another
    // rank's particle come back as that particle's global index.
    let (remote, _) = gather_pairs(mdl, &tree, &radius, &all, &all, &data, |i, _, nb| {
        let mut far: Vec<u64> = Vec::new();
        for (hit, _) in nb.iter() {
            if local.contains(&hit.id) {
                let j = (hit.id - first) as u32;
                if j != i as u32 {
                    union(&parent, i as u32, j);
                }
            } else {
                far.push(hit.id);
            }
        }
        far
    })?;
    let root: Vec<u32> = (0..n as u32).map(|i| find(&parent, i)).collect();
    // Each local class's label: its smallest particle id.
    let me = mdl.rank().0 as u64;
    let mut best: Vec<Label> = (0..n)
        .map(|i| Label {
            id: ids[i],
            rank: me,
            index: i as u64,
            x0: pos[i],
        })
        .collect();
    for i in 0..n {
        let r = root[i] as usize;
        if ids[i] < best[r].id {
            best[r] = best[i];
        }
    }
    let mut labels: Vec<Label> = (0..n).map(|i| best[root[i] as usize]).collect();
    // Edges to other ranks' particles as (local index, rank, index).
    let offsets = &tree.rank_offsets;
    let edges: Vec<(usize, Rank, usize)> = remote
        .iter()
        .enumerate()
        .flat_map(|(i, far)| {
            far.iter().map(move |&g| {
                let r = offsets.partition_point(|&o| o <= g) - 1;
                (i, Rank(r), (g - offsets[r]) as usize)
            })
        })
        .collect();
    loop {
        let (far, _) = mdl.with_read_cache(&labels, 16, |c| {
            edges
                .iter()
                .map(|&(_, r, k)| c.get(r, k))
                .collect::<Vec<Label>>()
        });
        let mut changed = false;
        for (&(i, _, _), l) in edges.iter().zip(&far) {
            let r = root[i] as usize;
            if l.id < best[r].id {
                best[r] = *l;
                changed = true;
            }
        }
        if mdl.all_ok(!changed) {
            break;
        }
        for i in 0..n {
            labels[i] = best[root[i] as usize];
        }
    }
    Ok(labels)
}

/// Find (path halving) and union (larger root under the smaller) of the
/// lock-free union-find over one rank's particles.
fn find(parent: &[AtomicU32], mut x: u32) -> u32 {
    loop {
        let p = parent[x as usize].load(Ordering::Acquire);
        if p == x {
            return x;
        }
        let g = parent[p as usize].load(Ordering::Acquire);
        if g != p {
            // Path halving; a failure means another thread moved it
            // already (always further up), which is as good.
            let _ = parent[x as usize].compare_exchange(p, g, Ordering::AcqRel, Ordering::Acquire);
        }
        x = g;
    }
}

/// Merge the classes of `a` and `b`: the larger root goes under the
/// smaller, so roots stay the smallest index of their class.
fn union(parent: &[AtomicU32], a: u32, b: u32) {
    let (mut a, mut b) = (a, b);
    loop {
        a = find(parent, a);
        b = find(parent, b);
        if a == b {
            return;
        }
        let (hi, lo) = if a > b { (a, b) } else { (b, a) };
        if parent[hi as usize]
            .compare_exchange(hi, lo, Ordering::AcqRel, Ordering::Acquire)
            .is_ok()
        {
            return;
        }
        // `hi` got a parent meanwhile: retry from the new roots.
    }
}

/// Minimum-image fold of a separation `d` in a box of side `l`.
#[inline]
fn fold(d: f64, l: f64) -> f64 {
    d - l * (d / l).round()
}

/// The catalogue from every particle's final label (collective).
#[allow(clippy::too_many_arguments)]
fn groups<M: Mdl>(
    mdl: &M,
    pos: &[[f64; 3]],
    mass: &[f64],
    vel: Option<&[[f64; 3]]>,
    ids: &[u64],
    labels: &[Label],
    opts: &FofOptions,
    ll: f64,
) -> Result<FofResult, AnalysisError> {
    let n = pos.len();
    let size = mdl.size();
    // Member counts per class, to the class's owner.
    let mut counts: std::collections::BTreeMap<u64, (usize, u64)> = Default::default();
    for l in labels {
        counts.entry(l.id).or_insert((l.rank as usize, 0)).1 += 1;
    }
    let mut send = vec![Vec::new(); size];
    for (&id, &(owner, c)) in &counts {
        send[owner].push([id, c]);
    }
    let mut total: std::collections::BTreeMap<u64, u64> = Default::default();
    for [id, c] in mdl.all_to_all_v(&send).into_iter().flatten() {
        *total.entry(id).or_insert(0) += c;
    }
    let kept_here: Vec<u64> = total
        .iter()
        .filter(|&(_, &c)| c as usize >= opts.min_members)
        .map(|(&id, _)| id)
        .collect();
    let mut kept: Vec<u64> = mdl.all_gather(&kept_here).into_iter().flatten().collect();
    kept.sort_unstable();
    // Members' shares of the kept groups, to the owners.
    let mut send = vec![Vec::new(); size];
    for i in 0..n {
        let l = &labels[i];
        if kept.binary_search(&l.id).is_err() {
            continue;
        }
        let mut dx = [0.0; 3];
        for k in 0..3 {
            let d = pos[i][k] - l.x0[k];
            dx[k] = opts.periodic.map_or(d, |b| fold(d, b));
        }
        send[l.rank as usize].push(Share {
            group: l.id,
            id: ids[i],
            m: mass[i],
            dx,
            v: vel.map_or([0.0; 3], |v| v[i]),
        });
    }
    let mut shares: Vec<Share> = mdl.all_to_all_v(&send).into_iter().flatten().collect();
    shares.sort_unstable_by_key(|s| (s.group, s.id));
    // Each owned group summed in particle-id order: the same bits for any
    // distribution over ranks. The reference of the fold is the group's
    // smallest-id particle, which lives here.
    let reference: std::collections::BTreeMap<u64, [f64; 3]> = (0..n)
        .filter(|&i| labels[i].id == ids[i])
        .map(|i| (ids[i], labels[i].x0))
        .collect();
    let mut mine: Vec<GroupRecord> = Vec::new();
    // Sums of m, m dx and m v per group, turned into means below.
    let mut sums: Vec<(f64, [f64; 3], [f64; 3])> = Vec::new();
    for s in &shares {
        if mine.last().is_none_or(|g| g.first != s.group) {
            mine.push(GroupRecord {
                n: 0,
                first: s.group,
                mass: 0.0,
                com: [0.0; 3],
                vel: [0.0; 3],
            });
            sums.push((0.0, [0.0; 3], [0.0; 3]));
        }
        let g = mine.last_mut().expect("pushed above");
        let a = sums.last_mut().expect("pushed above");
        g.n += 1;
        a.0 += s.m;
        for k in 0..3 {
            a.1[k] += s.m * s.dx[k];
            if vel.is_some() {
                a.2[k] += s.m * s.v[k];
            }
        }
    }
    for (g, &(m, dx, mv)) in mine.iter_mut().zip(&sums) {
        let x0 = reference[&g.first];
        g.mass = m;
        for k in 0..3 {
            g.com[k] = x0[k] + dx[k] / m;
            if let Some(l) = opts.periodic {
                g.com[k] -= l * (g.com[k] / l).floor();
                // Rounding can give exactly l.
                if g.com[k] >= l {
                    g.com[k] -= l;
                }
            }
            g.vel[k] = mv[k] / m;
        }
    }
    let mut all: Vec<GroupRecord> = mdl.all_gather(&mine).into_iter().flatten().collect();
    all.sort_by(|a, b| b.n.cmp(&a.n).then(a.first.cmp(&b.first)));
    let halos: Vec<Halo> = all
        .iter()
        .enumerate()
        .map(|(id, g)| Halo {
            id,
            n: g.n as usize,
            mass: g.mass,
            com: g.com,
            vel: g.vel,
            first: g.first as usize,
        })
        .collect();
    // Group number by smallest id, for the per-particle ids.
    let mut id_of: Vec<(u64, i64)> = halos
        .iter()
        .map(|h| (h.first as u64, h.id as i64))
        .collect();
    id_of.sort_unstable();
    let group = labels
        .iter()
        .map(|l| match id_of.binary_search_by_key(&l.id, |&(f, _)| f) {
            Ok(k) => id_of[k].1,
            Err(_) => -1,
        })
        .collect();
    Ok(FofResult {
        group,
        halos,
        linking_length: ll,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    /// Brute-force linking: every pair tested, classes by repeated
    /// relabelling to the minimum (no tree, no union-find).
    fn brute_force(pos: &[[f64; 3]], ll: f64, periodic: Option<f64>) -> Vec<usize> {
        let n = pos.len();
        let mut label: Vec<usize> = (0..n).collect();
        let mut friends = vec![Vec::new(); n];
        for i in 0..n {
            for j in 0..i {
                let mut r2 = 0.0;
                for k in 0..3 {
                    let mut d = pos[i][k] - pos[j][k];
                    if let Some(l) = periodic {
                        d -= l * (d / l).round();
                    }
                    r2 += d * d;
                }
                if r2 < ll * ll {
                    friends[i].push(j);
                    friends[j].push(i);
                }
            }
        }
        let mut changed = true;
        while changed {
            changed = false;
            for i in 0..n {
                for &j in &friends[i] {
                    if label[j] < label[i] {
                        label[i] = label[j];
                        changed = true;
                    }
                }
            }
        }
        label
    }

    /// Clumps of points in a unit box (several straddling its faces) and a
    /// uniform background.
    fn clumpy(seed: u64, n_clumps: usize, per: usize, n_bg: usize) -> Vec<[f64; 3]> {
        let mut rng = rand_pcg::Pcg64::seed_from_u64(seed);
        let mut pos = Vec::new();
        for c in 0..n_clumps {
            let mut centre: [f64; 3] = [rng.random(), rng.random(), rng.random()];
            if c % 3 == 0 {
                centre[c % 2] = 0.005; // on a face
            }
            let size = rng.random_range(0.01..0.04);
            let count = per / (1 + c % 4);
            for _ in 0..count {
                let mut x = [0.0; 3];
                for k in 0..3 {
                    x[k] = (centre[k] + size * rng.random_range(-1.0..1.0)).rem_euclid(1.0);
                }
                pos.push(x);
            }
        }
        for _ in 0..n_bg {
            pos.push([rng.random(), rng.random(), rng.random()]);
        }
        pos
    }

    fn check_against_brute_force(periodic: Option<f64>) {
        let pos = clumpy(11, 12, 120, 1500);
        let n = pos.len();
        let mass: Vec<f64> = (0..n).map(|i| 1.0 + (i % 3) as f64).collect();
        let opts = FofOptions {
            b: 0.2,
            mean_spacing: Some(1.0 / (n as f64).cbrt()),
            periodic,
            min_members: 5,
        };
        let r = fof(&pos, &mass, None, &opts).unwrap();
        let label = brute_force(&pos, r.linking_length, periodic);
        // Same partition: particles in one class share one group id, and
        // each class of >= 5 has its own id.
        let mut count = vec![0usize; n];
        for &l in &label {
            count[l] += 1;
        }
        let mut id_of_label = std::collections::BTreeMap::new();
        for i in 0..n {
            let big = count[label[i]] >= 5;
            assert_eq!(r.group[i] >= 0, big, "particle {i}");
            if big {
                let id = *id_of_label.entry(label[i]).or_insert(r.group[i]);
                assert_eq!(id, r.group[i], "particle {i}");
            }
        }
        let distinct: std::collections::BTreeSet<_> = id_of_label.values().collect();
        assert_eq!(distinct.len(), id_of_label.len());
        assert_eq!(r.halos.len(), id_of_label.len());
        assert!(r.halos.len() >= 8, "only {} groups", r.halos.len());
        // Properties against direct sums over each group's members.
        for h in &r.halos {
            let members: Vec<usize> = (0..n).filter(|&i| r.group[i] == h.id as i64).collect();
            assert_eq!(h.n, members.len());
            assert_eq!(h.first, members[0]);
            let m: f64 = members.iter().map(|&i| mass[i]).sum();
            assert!((h.mass - m).abs() < 1e-12 * m);
            // The centre: unwrap every member next to the first one.
            for k in 0..3 {
                let x0 = pos[members[0]][k];
                let s: f64 = members
                    .iter()
                    .map(|&i| {
                        let mut d = pos[i][k] - x0;
                        if periodic.is_some() {
                            d -= d.round();
                        }
                        mass[i] * d
                    })
                    .sum();
                let mut c = x0 + s / m;
                if periodic.is_some() {
                    c = c.rem_euclid(1.0);
                }
                // Rounding of sums of ~100 terms of order 1.
                assert!((h.com[k] - c).abs() < 1e-12, "{} vs {c}", h.com[k]);
            }
        }
        // Numbering: by decreasing size, ties by first index.
        for w in r.halos.windows(2) {
            assert!(w[0].n > w[1].n || (w[0].n == w[1].n && w[0].first < w[1].first));
        }
    }

    #[test]
    fn open_groups_match_brute_force_linking() {
        check_against_brute_force(None);
    }

    #[test]
    fn periodic_groups_match_brute_force_linking() {
        check_against_brute_force(Some(1.0));
    }

    #[test]
    fn a_group_across_the_face_has_its_centre_inside_the_box() {
        // A straight chain through the face x = 0 of a unit box, spacing
        // 0.01 < l = 0.015, symmetric about x = 0.
        let pos: Vec<[f64; 3]> = (-10..=10)
            .map(|i| [(i as f64 * 0.01).rem_euclid(1.0), 0.5, 0.5])
            .collect();
        let vel = vec![[1.0, -2.0, 0.5]; pos.len()];
        let opts = FofOptions {
            b: 0.015,
            mean_spacing: Some(1.0),
            periodic: Some(1.0),
            min_members: 3,
        };
        let r = fof(&pos, &vec![1.0; pos.len()], Some(&vel), &opts).unwrap();
        assert_eq!(r.halos.len(), 1);
        let h = r.halos[0];
        assert_eq!(h.n, 21);
        let dx = fold(h.com[0], 1.0);
        assert!(dx.abs() < 1e-12, "centre {:?}", h.com);
        assert!((h.vel[1] + 2.0).abs() < 1e-14);
        // Open, the same chain splits in two at the face.
        let open = FofOptions {
            periodic: None,
            ..opts
        };
        let r = fof(&pos, &vec![1.0; pos.len()], None, &open).unwrap();
        assert_eq!(
            r.halos.iter().map(|h| h.n).collect::<Vec<_>>(),
            vec![11, 10]
        );
    }

    #[test]
    fn the_thread_count_does_not_change_the_groups() {
        let pos = clumpy(5, 20, 300, 20_000);
        let n = pos.len();
        let mass = vec![1.0; n];
        let opts = FofOptions {
            periodic: Some(1.0),
            ..FofOptions::default()
        };
        let run = |t: usize| benzine_mdl::on_threads(t, || fof(&pos, &mass, None, &opts).unwrap());
        let (a, b) = (run(1), run(3));
        assert_eq!(a.group, b.group);
        assert!(a.halos.len() > 5);
        for (x, y) in a.halos.iter().zip(&b.halos) {
            assert_eq!(x.mass.to_bits(), y.mass.to_bits());
            for k in 0..3 {
                assert_eq!(x.com[k].to_bits(), y.com[k].to_bits());
            }
        }
    }

    /// `pos[i]` etc. of the indices in `mine`, run on this rank.
    fn on_rank<M: Mdl>(
        mdl: &M,
        mine: &[usize],
        pos: &[[f64; 3]],
        mass: &[f64],
        vel: &[[f64; 3]],
        ids: &[u64],
        opts: &FofOptions,
    ) -> Result<FofResult, AnalysisError> {
        let p: Vec<[f64; 3]> = mine.iter().map(|&i| pos[i]).collect();
        let m: Vec<f64> = mine.iter().map(|&i| mass[i]).collect();
        let v: Vec<[f64; 3]> = mine.iter().map(|&i| vel[i]).collect();
        let id: Vec<u64> = mine.iter().map(|&i| ids[i]).collect();
        fof_on_ranks(mdl, &p, &m, Some(&v), &id, opts)
    }

    /// The particles of each of `ranks` ranks: slabs `[r/P, (r+1)/P)` in
    /// x (spatial domains, whose faces groups straddle), or dealt out in
    /// turn, or dealt out over all ranks but the last (which holds none).
    fn split(pos: &[[f64; 3]], ranks: usize, how: &str) -> Vec<Vec<usize>> {
        let mut parts = vec![Vec::new(); ranks];
        for (i, x) in pos.iter().enumerate() {
            let r = match how {
                "slabs" => ((x[0] * ranks as f64) as usize).min(ranks - 1),
                "dealt" => i % ranks,
                _ => i % (ranks - 1).max(1),
            };
            parts[r].push(i);
        }
        parts
    }

    #[test]
    fn the_catalogue_does_not_depend_on_the_rank_count() {
        let mut pos = clumpy(7, 16, 200, 3000);
        // Clumps on the slab faces of 2, 3 and 4 ranks.
        let mut rng = rand_pcg::Pcg64::seed_from_u64(8);
        for &x in &[0.25, 1.0 / 3.0, 0.5, 2.0 / 3.0, 0.75] {
            let c: [f64; 3] = [x, rng.random(), rng.random()];
            for _ in 0..60 {
                pos.push(
                    c.map(|v: f64| (v + 0.02 * rng.random_range(-1.0..1.0_f64)).rem_euclid(1.0)),
                );
            }
        }
        let n = pos.len();
        let mass: Vec<f64> = (0..n).map(|i| 1.0 + (i % 5) as f64 * 0.25).collect();
        let vel: Vec<[f64; 3]> = (0..n)
            .map(|_| [rng.random(), rng.random(), rng.random()])
            .collect();
        // Ids: a permutation of 10 * index, so they are neither the input
        // order nor the indices.
        let mut ids: Vec<u64> = (0..n as u64).map(|i| 10 * i + 3).collect();
        for i in (1..n).rev() {
            ids.swap(i, rng.random_range(0..=i));
        }
        let opts = FofOptions {
            periodic: Some(1.0),
            min_members: 5,
            ..FofOptions::default()
        };
        let all: Vec<usize> = (0..n).collect();
        let one = on_rank(&ThreadsMdl::single(), &all, &pos, &mass, &vel, &ids, &opts).unwrap();
        assert!(one.halos.len() >= 12, "only {} groups", one.halos.len());
        // The one-rank partition is the brute-force one (checked in full
        // above for `fof`); here, that `fof_on_ranks` agrees with `fof`.
        let plain = fof(&pos, &mass, Some(&vel), &opts).unwrap();
        for i in 0..n {
            for j in [0, i / 2, n - 1] {
                assert_eq!(
                    one.group[i] == one.group[j],
                    plain.group[i] == plain.group[j]
                );
            }
        }
        for ranks in 1..=4 {
            for how in ["slabs", "dealt", "last-empty"] {
                let parts = split(&pos, ranks, how);
                let got = ThreadsMdl::run(ranks, |mdl| {
                    on_rank(mdl, &parts[mdl.rank().0], &pos, &mass, &vel, &ids, &opts).unwrap()
                });
                let mut spanning = 0;
                for h in &one.halos {
                    let on: Vec<usize> = (0..ranks)
                        .filter(|&r| parts[r].iter().any(|&i| one.group[i] == h.id as i64))
                        .collect();
                    spanning += usize::from(on.len() > 1);
                }
                println!("{ranks} ranks, {how}: {spanning} groups span ranks");
                if parts.iter().filter(|p| !p.is_empty()).count() > 1 {
                    // Groups do straddle the ranks' boundaries.
                    assert!(spanning >= 3, "{ranks} {how}: {spanning} groups span ranks");
                }
                for (r, res) in got.iter().enumerate() {
                    // The same catalogue, to the bit (Halo's PartialEq
                    // compares the f64 values, none of them zero or NaN).
                    assert_eq!(res.halos, one.halos, "{ranks} ranks, {how}, rank {r}");
                    assert_eq!(res.linking_length, one.linking_length);
                    for (k, &i) in parts[r].iter().enumerate() {
                        assert_eq!(res.group[k], one.group[i], "{ranks} {how} particle {i}");
                    }
                }
            }
        }
    }

    #[test]
    fn a_ring_through_every_rank_and_the_wrap_is_one_group() {
        // 100 points along x through a unit box, spacing 0.01 < l = 0.015:
        // one ring through every slab and across the face x = 0. Ids rise
        // against x, so the smallest id is at the far end from rank 0.
        let n = 100;
        let pos: Vec<[f64; 3]> = (0..n)
            .map(|k| [k as f64 * 0.01 + 0.005, 0.5, 0.5])
            .collect();
        let mass = vec![1.0; n];
        let vel = vec![[0.0, 1.0, 0.0]; n];
        let ids: Vec<u64> = (0..n as u64).rev().collect();
        let opts = FofOptions {
            b: 0.015,
            mean_spacing: Some(1.0),
            periodic: Some(1.0),
            min_members: 3,
        };
        for ranks in 1..=4 {
            let parts = split(&pos, ranks, "slabs");
            let got = ThreadsMdl::run(ranks, |mdl| {
                on_rank(mdl, &parts[mdl.rank().0], &pos, &mass, &vel, &ids, &opts).unwrap()
            });
            for res in &got {
                assert_eq!(res.halos.len(), 1, "{ranks} ranks");
                assert_eq!(res.halos[0].n, n);
                assert_eq!(res.halos[0].first, 0);
                assert!(res.group.iter().all(|&g| g == 0));
            }
        }
    }

    #[test]
    fn a_particle_id_twice_is_an_error_on_every_rank() {
        let pos: Vec<[f64; 3]> = (0..40).map(|k| [k as f64 / 40.0, 0.5, 0.5]).collect();
        let mut ids: Vec<u64> = (0..40).collect();
        ids[37] = 2;
        let parts = split(&pos, 2, "slabs");
        let opts = FofOptions {
            periodic: Some(1.0),
            ..FofOptions::default()
        };
        let got = ThreadsMdl::run(2, |mdl| {
            let mine = &parts[mdl.rank().0];
            on_rank(mdl, mine, &pos, &[1.0; 40], &[[0.0; 3]; 40], &ids, &opts)
                .unwrap_err()
                .to_string()
        });
        assert!(
            got.iter().any(|e| e.contains("particle id 2 appears")),
            "{got:?}"
        );
        // A NaN on rank 1 ends rank 0 too.
        let mut bad = pos.clone();
        bad[39][2] = f64::NAN;
        let got = ThreadsMdl::run(2, |mdl| {
            let mine = &parts[mdl.rank().0];
            on_rank(mdl, mine, &bad, &[1.0; 40], &[[0.0; 3]; 40], &ids, &opts)
                .unwrap_err()
                .to_string()
        });
        assert!(got[0].contains("another rank"), "{}", got[0]);
        assert!(got[1].contains("position z"), "{}", got[1]);
    }

    #[test]
    fn bad_input_is_an_error_naming_it() {
        let mut pos = vec![[0.1, 0.2, 0.3]; 10];
        let mass = vec![1.0; 10];
        let per = FofOptions {
            periodic: Some(1.0),
            ..FofOptions::default()
        };
        pos[3][1] = f64::NAN;
        let e = fof(&pos, &mass, None, &per).unwrap_err().to_string();
        assert!(e.contains("particle 3") && e.contains("position y"), "{e}");
        pos[3][1] = 0.2;
        for (opts, word) in [
            (FofOptions { b: 0.0, ..per }, "fof b"),
            (FofOptions { b: f64::NAN, ..per }, "fof b"),
            (
                FofOptions {
                    periodic: Some(-1.0),
                    ..per
                },
                "box",
            ),
            (
                FofOptions {
                    periodic: Some(0.0),
                    ..per
                },
                "box",
            ),
            (
                FofOptions {
                    min_members: 0,
                    ..per
                },
                "min_members",
            ),
            (FofOptions::default(), "mean_spacing"),
            (FofOptions { b: 3.0, ..per }, "half the periodic box"),
        ] {
            let e = fof(&pos, &mass, None, &opts).unwrap_err().to_string();
            assert!(e.contains(word), "{e}");
        }
        let e = fof(&pos, &[1.0; 9], None, &per).unwrap_err().to_string();
        assert!(e.contains("mass has 9"), "{e}");
        let mut m = mass.clone();
        m[2] = -1.0;
        let e = fof(&pos, &m, None, &per).unwrap_err().to_string();
        assert!(e.contains("particle 2"), "{e}");
    }
}
