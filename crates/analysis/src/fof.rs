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
//! decreasing particle count, ties by increasing smallest particle index
//! (both independent of the thread count). Their properties are summed
//! sequentially in particle order (the same bits every time): mass, the
//! centre of mass (in a periodic box each member's separation from the
//! group's first particle is folded to the minimum image before averaging,
//! so a group straddling a face gets its true centre, wrapped back into
//! `[0, L)`; this needs every member within `L/2` of the first along each
//! axis, true of any group much smaller than the box), the mass-weighted
//! mean velocity, and the particle count.
//!
//! The test `r < l` is strict (a pair at exactly `l` is not linked).
//! One rank: the search runs on one threads-backend rank with rayon
//! inside it. Cross-rank linking (merging classes that touch across a
//! domain boundary) is not done; see `docs/analysis.md`.

use crate::error::{AnalysisError, check_box, check_particles};
use benzine_mdl::threads::ThreadsMdl;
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
    /// The smallest index of its particles.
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
/// and (optionally) velocities `vel`, all in input order; see the module
/// docs. Errors: non-finite positions, masses or velocities, non-positive
/// masses, arrays of different lengths, an option out of range.
pub fn fof(
    pos: &[[f64; 3]],
    mass: &[f64],
    vel: Option<&[[f64; 3]]>,
    opts: &FofOptions,
) -> Result<FofResult, AnalysisError> {
    check_particles(pos, Some(mass), vel)?;
    let n = pos.len();
    let ll = opts.linking_length(n)?;
    if n > u32::MAX as usize / 2 {
        return Err(AnalysisError::bad(
            "particles",
            n,
            "too many particles for one rank",
        ));
    }
    let root = link(pos, mass, ll, opts.periodic)?;
    Ok(groups(pos, mass, vel, &root, opts, ll))
}

/// The class label (smallest member index) of every particle.
fn link(
    pos: &[[f64; 3]],
    mass: &[f64],
    ll: f64,
    periodic: Option<f64>,
) -> Result<Vec<u32>, AnalysisError> {
    let n = pos.len();
    if n == 0 {
        return Ok(Vec::new());
    }
    let mdl = ThreadsMdl::single();
    let zeros = vec![0.0; n];
    let tree_opts = TreeOptions {
        n_bucket: 16,
        periodic: periodic.map(|l| [l; 3]),
        origin: FrameOrigin::At([0.0; 3]),
        moments: false,
    };
    let tree = GlobalTree::build(&mdl, pos, mass, &zeros, &tree_opts)?;
    let parent: Vec<AtomicU32> = (0..n as u32).map(AtomicU32::new).collect();
    let radius = vec![ll; n];
    let all = vec![true; n];
    let data = vec![0u8; n];
    let first = tree.first_global();
    gather_pairs(&mdl, &tree, &radius, &all, &all, &data, |i, _, nb| {
        for (hit, _) in nb.iter() {
            let j = (hit.id - first) as u32;
            if j != i as u32 {
                union(&parent, i as u32, j);
            }
        }
    })?;
    Ok((0..n as u32).map(|i| find(&parent, i)).collect())
}

/// The root of `x`, halving the path on the way.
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

fn groups(
    pos: &[[f64; 3]],
    mass: &[f64],
    vel: Option<&[[f64; 3]]>,
    root: &[u32],
    opts: &FofOptions,
    ll: f64,
) -> FofResult {
    let n = pos.len();
    let mut count = vec![0u32; n];
    for &r in root {
        count[r as usize] += 1;
    }
    // Accumulators of the kept classes, by root.
    const NONE: u32 = u32::MAX;
    let mut slot = vec![NONE; n];
    let mut acc: Vec<(usize, f64, [f64; 3], [f64; 3])> = Vec::new();
    for (r, &c) in count.iter().enumerate() {
        if c as usize >= opts.min_members {
            slot[r] = acc.len() as u32;
            acc.push((r, 0.0, [0.0; 3], [0.0; 3]));
        }
    }
    for i in 0..n {
        let s = slot[root[i] as usize];
        if s == NONE {
            continue;
        }
        let a = &mut acc[s as usize];
        let x0 = pos[a.0];
        let m = mass[i];
        a.1 += m;
        for k in 0..3 {
            let d = pos[i][k] - x0[k];
            let d = opts.periodic.map_or(d, |l| fold(d, l));
            a.2[k] += m * d;
            if let Some(v) = vel {
                a.3[k] += m * v[i][k];
            }
        }
    }
    let mut halos: Vec<Halo> = acc
        .iter()
        .map(|&(first, m, dx, mv)| {
            let mut com = [0.0; 3];
            let mut v = [0.0; 3];
            for k in 0..3 {
                com[k] = pos[first][k] + dx[k] / m;
                if let Some(l) = opts.periodic {
                    com[k] -= l * (com[k] / l).floor();
                    // Rounding can give exactly l.
                    if com[k] >= l {
                        com[k] -= l;
                    }
                }
                v[k] = mv[k] / m;
            }
            Halo {
                id: 0,
                n: count[first] as usize,
                mass: m,
                com,
                vel: v,
                first,
            }
        })
        .collect();
    halos.sort_by(|a, b| b.n.cmp(&a.n).then(a.first.cmp(&b.first)));
    let mut id_of_root = vec![-1i64; n];
    for (id, h) in halos.iter_mut().enumerate() {
        h.id = id;
        id_of_root[h.first] = id as i64;
    }
    let group = root.iter().map(|&r| id_of_root[r as usize]).collect();
    FofResult {
        group,
        halos,
        linking_length: ll,
    }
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
        let run = |t: usize| {
            rayon::ThreadPoolBuilder::new()
                .num_threads(t)
                .build()
                .unwrap()
                .install(|| fof(&pos, &mass, None, &opts).unwrap())
        };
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
