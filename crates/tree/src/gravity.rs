//! Entry points of the gravity calculation.
//!
//! - [`gravity`]: plain arrays in, accelerations and potentials out, in the
//!   input order, on one rank (rayon threads inside). This is what other
//!   crates, the CLI's `forces` command and Python's `benzine.gravity` call.
//! - [`gravity_collective`]: the same on every rank of an [`Mdl`] world:
//!   each rank passes its own particles (normally its ORB domain) and gets
//!   their forces; other ranks' cells and particles are read through the
//!   MDL read-only cache.
//!
//! Conventions: `acc` is the acceleration (G m / r^2 towards the source for
//! a Newtonian pair); `pot` the potential per unit mass, zero at infinity,
//! excluding the particle's own self-energy (as GASOLINE's `direct.pot`).
//! Softening is pairwise symmetrised (see [`crate::softening::pair_eps`]).
//!
//! Periodic boxes ([`GravityOptions::periodic`]): the walk visits the
//! replicas `n L`, `n` in `[-R, R]^3`, of the whole tree and every target
//! adds the Ewald correction for the other images ([`crate::ewald`]). The
//! calculation runs on copies of the positions wrapped into a frame
//! `[o, o + L)^3` whose faces cut the least mass
//! ([`crate::ewald::frame_origin`], chosen from every rank's particles):
//! the caller's positions are not modified, any image of a particle may
//! be passed, and the accuracy does not depend on where the caller's
//! origin lies. (Ranks' domains are best cut in that frame too; a domain
//! it splits stays correct, with its local root less compact.) The
//! potential is the zero-mean periodic one (uniform neutralising
//! background), excluding the particle's own images, as GASOLINE's
//! periodic `direct.pot`.

use crate::TreeError;
use crate::ewald::{Ewald, EwaldParams, own_images_potential};
use crate::global::{FrameOrigin, GlobalTree, TreeOptions};
use crate::kdtree::check_n_bucket;
use crate::moments::{HighMoments, MAX_HIGH_ORDER};
/// The particle–cell kernels' arithmetic (re-exported from [`crate::walk`]).
pub use crate::walk::Precision;
use crate::walk::{
    HighSources, Interaction, WalkParams, WalkSources, WalkStats, scaled_moments32, walk,
    walk_refined,
};
use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{CacheStats, Mdl, MdlExt, ReadCache, ReduceOp};
use rayon::prelude::*;

/// Options of a gravity calculation.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct GravityOptions {
    /// Opening angle theta (0 < theta <= 1.5; 0.7 GASOLINE's default).
    pub theta: f64,
    /// Multipole order: 1 monopole, 2 quadrupole, 3 octupole, 4
    /// hexadecapole (default), 5 and 6 beyond (GASOLINE, PKDGRAV3 and
    /// GADGET-4 stop at 4). Order 6 costs 2.3-3.2 times order 4's time and
    /// removes the error term that dominates in nearly uniform particle
    /// sets (see docs/gravity.md).
    pub order: u8,
    /// Gravitational constant in code units (1 by default).
    pub g: f64,
    /// Bucket size: the most particles in a leaf cell (default 8).
    pub n_bucket: usize,
    /// Side `L` of a cubic periodic box (code length, the positions' frame:
    /// comoving for cosmology), or `None` (default) for vacuum boundaries.
    pub periodic: Option<f64>,
    /// Periodic only: replica layers `R` walked, `n L` for `n` in `[-R,
    /// R]^3` (default 1: 27 images; 1 to 3).
    pub n_replicas: usize,
    /// Periodic only: Ewald real-space cut-off in units of `L` (default
    /// 2.6, GASOLINE's).
    pub ewald_cut: f64,
    /// Periodic only: Ewald k-space cut-off in units of `2 pi / L`
    /// (default 2.8, GASOLINE's).
    pub ewald_k_cut: f64,
    /// Also return each particle's smallest `r^3 / (m_i + m_j)` over its
    /// particle–particle interactions ([`GravityResult::min_r3_over_m`]),
    /// for GravStep; off by default (it costs a little in the pair loop).
    pub grav_step: bool,
    /// GADGET's relative opening criterion (its `ErrTolForceAcc`, `alpha`),
    /// on top of theta's, which becomes the loosest opening allowed: a
    /// cell is accepted only if also its first neglected term is at most
    /// `alpha` times the previous `|a|` of the bucket's targets
    /// ([`crate::walk::relative_ok`]). The previous accelerations come
    /// from the caller ([`gravity_collective_from`]) or, without them,
    /// from a first pass at theta alone. `None` (default): theta alone.
    /// On GASOLINE's lambs particles, `alpha = 0.001` with theta 1.0
    /// gives 5 times theta 0.7's accuracy for about its cost
    /// (docs/gravity.md).
    pub rel_tol: Option<f64>,
    /// The particle–cell kernels' arithmetic: [`Precision::Mixed`]
    /// (default: f32 expansions at orders 1 to 4, as accurate as f64 to 4-5
    /// digits and about 0.83 times the CPU time) or [`Precision::Double`]
    /// (docs/gravity.md, "Mixed precision").
    pub precision: Precision,
    /// Which tree walk computes the forces: the particle-cell walk
    /// (default) or the cell-cell walk ([`Walk::CellCell`], open
    /// boundaries on one rank only).
    pub walk: Walk,
    /// The particle-cell walk's group size: one traversal serves every
    /// bucket of a cell of at most this many particles, opened against
    /// the group's box ([`crate::walk::walk_groups`]; 1 to 4096). At or
    /// below `n_bucket` each bucket walks alone (the walk of before).
    /// Default [`DEFAULT_N_GROUP`] (docs/gravity.md, "Walk groups").
    pub n_group: usize,
}

/// The default [`GravityOptions::n_group`].
pub const DEFAULT_N_GROUP: usize = 64;

/// The tree walk of a gravity calculation.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Walk {
    /// Each bucket walks the tree, with multipole-to-particle evaluation
    /// ([`crate::walk`]); the default, and the reference of the tests.
    #[default]
    ParticleCell,
    /// A dual-tree walk with cell-cell interactions and local expansions
    /// (the fast multipole method, [`crate::fmm`]). Its own acceptance
    /// criterion on both cells' sizes, `r_A + r_B < theta d`; open
    /// boundaries on one rank, without the relative criterion (refused
    /// otherwise). Orders 1 to 6.
    CellCell,
}

impl Default for GravityOptions {
    fn default() -> Self {
        GravityOptions {
            theta: 0.7,
            order: 4,
            g: 1.0,
            n_bucket: 8,
            periodic: None,
            n_replicas: 1,
            ewald_cut: 2.6,
            ewald_k_cut: 2.8,
            grav_step: false,
            rel_tol: None,
            precision: Precision::Mixed,
            walk: Walk::ParticleCell,
            n_group: DEFAULT_N_GROUP,
        }
    }
}

impl GravityOptions {
    /// Check every option's range.
    pub fn validate(&self) -> Result<(), TreeError> {
        if !(self.theta > 0.0 && self.theta <= 1.5) {
            return Err(TreeError::BadOption {
                name: "theta",
                value: self.theta.to_string(),
                reason: "the opening angle must lie in (0, 1.5]",
            });
        }
        if !(1..=MAX_HIGH_ORDER).contains(&self.order) {
            return Err(TreeError::BadOption {
                name: "order",
                value: self.order.to_string(),
                reason: "the multipole order must be 1 to 6",
            });
        }
        if let Some(a) = self.rel_tol
            && !(a.is_finite() && a > 0.0)
        {
            return Err(TreeError::BadOption {
                name: "rel_tol",
                value: a.to_string(),
                reason: "the relative opening tolerance must be positive and finite",
            });
        }
        if !(self.g.is_finite() && self.g > 0.0) {
            return Err(TreeError::BadOption {
                name: "G",
                value: self.g.to_string(),
                reason: "the gravitational constant must be positive and finite",
            });
        }
        check_n_bucket(self.n_bucket)?;
        if !(1..=4096).contains(&self.n_group) {
            return Err(TreeError::BadOption {
                name: "n_group",
                value: self.n_group.to_string(),
                reason: "the walk group size must be between 1 and 4096 particles",
            });
        }
        if self.walk == Walk::CellCell {
            if let Some(l) = self.periodic {
                return Err(TreeError::BadOption {
                    name: "walk",
                    value: format!("cell-cell (fmm) with a periodic box of side {l}"),
                    reason: "the cell-cell walk has open boundaries only; use the particle-cell walk for periodic boxes",
                });
            }
            if let Some(a) = self.rel_tol {
                return Err(TreeError::BadOption {
                    name: "walk",
                    value: format!("cell-cell (fmm) with rel_tol {a}"),
                    reason: "the cell-cell walk has no relative opening criterion; unset rel_tol or use the particle-cell walk",
                });
            }
        }
        if let Some(p) = self.ewald_params() {
            p.validate()?;
        }
        Ok(())
    }

    /// The Ewald options of a periodic calculation (`None` without a box):
    /// the box, replicas and cut-offs from these options, the correction's
    /// expansion order and grid at [`EwaldParams::new`]'s defaults.
    #[must_use]
    pub fn ewald_params(&self) -> Option<EwaldParams> {
        self.periodic.map(|l| EwaldParams {
            n_replicas: self.n_replicas,
            ewald_cut: self.ewald_cut,
            ewald_k_cut: self.ewald_k_cut,
            ..EwaldParams::new(l)
        })
    }
}

/// Forces on a set of particles, in the caller's order.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct GravityResult {
    /// Acceleration, code units.
    pub acc: Vec<[f64; 3]>,
    /// Potential per unit mass, code units (zero at infinity; in a periodic
    /// box, the zero-mean periodic potential, see the module docs).
    pub pot: Vec<f64>,
    /// Interactions (particle–particle plus particle–cell) of each particle:
    /// the work weight for ORB. Zero for inactive particles.
    pub interactions: Vec<f64>,
    /// With [`GravityOptions::grav_step`]: each particle's smallest
    /// `r_ij^3 / (m_i + m_j)` over its particle–particle interactions
    /// (length^3 / mass, for GASOLINE's GravStep `eta sqrt(r^3 / (G (m_i +
    /// m_j)))`); infinite where it had none. Empty otherwise.
    pub min_r3_over_m: Vec<f64>,
    /// Walk statistics of this rank.
    pub stats: WalkStats,
    /// Read-cache statistics of this rank (cells and particles together).
    pub cache: CacheStats,
    /// Bytes of tree memory per particle on this rank.
    pub tree_bytes_per_particle: f64,
}

/// Check positions, masses and softenings; errors name the particle.
pub fn validate_input(pos: &[[f64; 3]], mass: &[f64], eps: &[f64]) -> Result<(), TreeError> {
    let n = pos.len();
    for (field, len) in [("mass", mass.len()), ("softening", eps.len())] {
        if len != n {
            return Err(TreeError::LengthMismatch {
                field,
                expected: n,
                found: len,
            });
        }
    }
    const AXES: [&str; 3] = ["position x", "position y", "position z"];
    for i in 0..n {
        for k in 0..3 {
            if !pos[i][k].is_finite() {
                return Err(TreeError::NonFinite {
                    index: i,
                    field: AXES[k],
                    value: pos[i][k],
                });
            }
        }
        if !mass[i].is_finite() {
            return Err(TreeError::NonFinite {
                index: i,
                field: "mass",
                value: mass[i],
            });
        }
        if mass[i] <= 0.0 {
            return Err(TreeError::NonPositiveMass {
                index: i,
                value: mass[i],
            });
        }
        if !eps[i].is_finite() {
            return Err(TreeError::NonFinite {
                index: i,
                field: "softening",
                value: eps[i],
            });
        }
        if eps[i] < 0.0 {
            return Err(TreeError::NegativeSoftening {
                index: i,
                value: eps[i],
            });
        }
    }
    Ok(())
}

/// Tree gravity on one rank: accelerations and potentials of `pos` (code
/// length), `mass`, `eps` (per-particle softening; 0 for Newtonian), in the
/// input order.
pub fn gravity(
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    opts: &GravityOptions,
) -> Result<GravityResult, TreeError> {
    gravity_collective(&ThreadsMdl::single(), pos, mass, eps, None, opts)
}

/// Tree gravity, collective over the ranks of `mdl`: each rank passes its
/// own particles and gets their forces, in its input order. `active`, when
/// given, marks the particles that need forces (all particles are sources
/// either way). Bad input on any rank makes every rank return an error
/// (the rank that found it returns the precise one).
pub fn gravity_collective<M: Mdl>(
    mdl: &M,
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    active: Option<&[bool]>,
    opts: &GravityOptions,
) -> Result<GravityResult, TreeError> {
    gravity_collective_from(mdl, pos, mass, eps, active, None, opts)
}

/// [`gravity_collective`] with each particle's previous acceleration
/// `acc_old` (code units, input order), which the relative opening
/// criterion ([`GravityOptions::rel_tol`]) needs; ignored without it.
/// With the criterion and no `acc_old`, the forces are first computed at
/// theta alone and their accelerations used (as GADGET does on its first
/// step); the result's statistics are then the second pass's.
pub fn gravity_collective_from<M: Mdl>(
    mdl: &M,
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    active: Option<&[bool]>,
    acc_old: Option<&[[f64; 3]]>,
    opts: &GravityOptions,
) -> Result<GravityResult, TreeError> {
    // The options first: a bad one must not cost a tree build.
    let check = check_forces_input(pos.len(), eps, active, opts)
        .and_then(|_| check_acc_old(pos.len(), opts, acc_old));
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(TreeError::OtherRank);
    }
    let tree = GlobalTree::build(mdl, pos, mass, eps, &tree_options(opts))?;
    gravity_on_tree(mdl, &tree, pos, mass, eps, active, acc_old, opts)
}

/// The relative criterion's previous accelerations, when given: one per
/// particle, finite.
fn check_acc_old(
    n: usize,
    opts: &GravityOptions,
    acc_old: Option<&[[f64; 3]]>,
) -> Result<(), TreeError> {
    let (Some(_), Some(a)) = (opts.rel_tol, acc_old) else {
        return Ok(());
    };
    if a.len() != n {
        return Err(TreeError::LengthMismatch {
            field: "previous acceleration",
            expected: n,
            found: a.len(),
        });
    }
    if let Some(i) = a.iter().position(|v| !v.iter().all(|x| x.is_finite())) {
        return Err(TreeError::NonFinite {
            index: i,
            field: "previous acceleration",
            value: a[i]
                .iter()
                .copied()
                .find(|x| !x.is_finite())
                .unwrap_or(f64::NAN),
        });
    }
    Ok(())
}

fn norm(v: [f64; 3]) -> f64 {
    (v[0] * v[0] + v[1] * v[1] + v[2] * v[2]).sqrt()
}

/// The options' checks that involve the particles: the active mask's
/// length, and softenings below half the periodic box side.
fn check_forces_input(
    n: usize,
    eps: &[f64],
    active: Option<&[bool]>,
    opts: &GravityOptions,
) -> Result<(), TreeError> {
    opts.validate()?;
    if let Some(a) = active
        && a.len() != n
    {
        return Err(TreeError::LengthMismatch {
            field: "active",
            expected: n,
            found: a.len(),
        });
    }
    if let Some(p) = opts.ewald_params()
        && let Some(i) = eps.iter().position(|&e| 2.0 * e >= p.box_size)
    {
        // The correction treats every image beyond the replicas as a
        // Newtonian point, and no softening may reach a particle's images.
        return Err(TreeError::BadOption {
            name: "softening",
            value: format!("{} (particle {i})", eps[i]),
            reason: "a softening must be below half the periodic box side",
        });
    }
    Ok(())
}

/// The tree build gravity makes for itself: its bucket size, its periodic
/// cube with the least-cut frame, and the moments.
#[must_use]
pub fn tree_options(opts: &GravityOptions) -> TreeOptions {
    TreeOptions {
        n_bucket: opts.n_bucket,
        periodic: opts.periodic.map(|l| [l; 3]),
        origin: FrameOrigin::LeastCut,
        moments: true,
    }
}

/// Tree gravity on a [`GlobalTree`] built by the caller (with moments, and
/// with the periodic cube of `opts` in the least-cut frame: see
/// [`tree_options`]), for the particles `pos`, `mass` it was built from
/// and `eps` (this rank's, input order). `active` and `acc_old` as for
/// [`gravity_collective_from`]. Collective. The same bits as
/// [`gravity_collective_from`], which builds the same tree itself.
#[allow(clippy::too_many_arguments)]
pub fn gravity_on_tree<M: Mdl>(
    mdl: &M,
    tree: &GlobalTree,
    pos: &[[f64; 3]],
    mass: &[f64],
    eps: &[f64],
    active: Option<&[bool]>,
    acc_old: Option<&[[f64; 3]]>,
    opts: &GravityOptions,
) -> Result<GravityResult, TreeError> {
    let mut check = check_forces_input(pos.len(), eps, active, opts)
        .and_then(|_| check_acc_old(pos.len(), opts, acc_old));
    let want = tree_options(opts);
    if check.is_ok()
        && (pos.len() != tree.len() || mass.len() != tree.len() || eps.len() != tree.len())
    {
        check = Err(TreeError::LengthMismatch {
            field: "positions (against the tree's)",
            expected: tree.len(),
            found: pos.len(),
        });
    }
    if check.is_ok() && opts.walk == Walk::CellCell && mdl.size() > 1 {
        check = Err(TreeError::BadOption {
            name: "walk",
            value: format!("cell-cell (fmm) on {} ranks", mdl.size()),
            reason: "the cell-cell walk runs on one rank only (no remote cache); use the particle-cell walk with several ranks",
        });
    }
    if check.is_ok() && (!tree.moments || tree.periodic != want.periodic) {
        check = Err(TreeError::BadOption {
            name: "tree",
            value: format!("periodic {:?}, moments {}", tree.periodic, tree.moments),
            reason: "gravity needs a tree built with moments and its own periodic box",
        });
    }
    if !mdl.all_ok(check.is_ok()) {
        check?;
        return Err(TreeError::OtherRank);
    }
    // Without previous accelerations the relative criterion takes a first
    // walk's, and walks again only the buckets they change
    // ([`crate::walk::walk_refined`]).
    let a_old: Option<Vec<f64>> = match (opts.rel_tol, acc_old) {
        (Some(_), Some(a)) => Some(a.iter().map(|v| norm(*v)).collect()),
        _ => None,
    };
    forces_on_tree(mdl, tree, pos, mass, active, a_old.as_deref(), opts)
}

/// The walk and the Ewald correction on a built tree (inputs checked).
fn forces_on_tree<M: Mdl>(
    mdl: &M,
    global: &GlobalTree,
    pos: &[[f64; 3]],
    mass: &[f64],
    active: Option<&[bool]>,
    a_old: Option<&[f64]>,
    opts: &GravityOptions,
) -> Result<GravityResult, TreeError> {
    let ewald_params = opts.ewald_params().map(|p| EwaldParams {
        origin: global.origin,
        ..p
    });
    let pos = global.positions(pos);
    let tree = &global.tree;
    // The Ewald grid moments of every rank's particles, summed in rank order.
    let ewald = match ewald_params {
        Some(p) => {
            let mut moments = Ewald::source_moments(&p, pos, mass)?;
            mdl.all_reduce(&mut moments, ReduceOp::Sum);
            // Only the cubes where this rank's targets are: the cube-to-cube
            // sum is the fixed cost of every periodic force calculation
            // (docs/gravity.md, "Ewald: the cubes a calculation needs").
            let mut needed = vec![false; p.grid.pow(3)];
            for (k, s) in global.tree.sources.iter().enumerate() {
                if active.is_none_or(|a| a[global.tree.order[k] as usize]) {
                    needed[p.cube_index(s.pos)] = true;
                }
            }
            Some(Ewald::from_moments_for(&p, &moments, Some(&needed))?)
        }
        None => None,
    };
    let replicas = ewald_params
        .map(|p| p.replica_offsets())
        .unwrap_or_default();
    let top = &global.top;
    // Beyond hexadecapole: the cells' order-5 and order-6 moments.
    let (high_local, high_top) = if opts.order > 4 {
        let local = tree.high_moments();
        let top_high = top.gather_high(mdl, &local);
        (local, top_high)
    } else {
        (Vec::new(), Vec::new())
    };
    let params = WalkParams {
        theta: opts.theta,
        order: opts.order,
        grav_step: opts.grav_step,
        rel_tol: opts.rel_tol,
        precision: opts.precision,
        n_group: opts.n_group,
    };
    // |a_old| / G in tree order, for the relative criterion.
    let a_old_tree: Option<Vec<f64>> = opts
        .rel_tol
        .and(a_old)
        .map(|a| tree.order.iter().map(|&i| a[i as usize] / opts.g).collect());
    let active_tree: Option<Vec<bool>> =
        active.map(|a| tree.order.iter().map(|&i| a[i as usize]).collect());
    // Periodic: every target adds the images beyond the replicas (in tree
    // order), less its own images' potential (excluded by convention).
    let correction: Option<Vec<(f64, [f64; 3])>> = ewald.as_ref().map(|ew| {
        let own = own_images_potential(ew.box_size());
        tree.sources
            .par_iter()
            .enumerate()
            .map(|(k, s)| match &active_tree {
                Some(a) if !a[k] => (0.0, [0.0; 3]),
                _ => {
                    let (p, a) = ew.correction(s.pos);
                    (p - s.mass * own, a)
                }
            })
            .collect()
    });

    // The relative criterion without previous accelerations: the first
    // walk's |a| / G, as the result below would give it.
    let refine = opts.rel_tol.is_some() && a_old.is_none();
    let a_first = |inter: &[Interaction]| -> Vec<f64> {
        inter
            .iter()
            .enumerate()
            .map(|(k, it)| {
                let mut a = it.acc;
                if let Some(c) = &correction {
                    for d in 0..3 {
                        a[d] += c[k].1[d];
                    }
                }
                norm([opts.g * a[0], opts.g * a[1], opts.g * a[2]]) / opts.g
            })
            .collect()
    };
    let run_walk = |src: &WalkSources<'_>| {
        if refine {
            walk_refined(src, &params, active_tree.as_deref(), &a_first)
        } else {
            walk(src, &params, active_tree.as_deref())
        }
    };
    let me = mdl.rank();
    // The mixed-precision walk's f32 moments of the local cells, once per
    // force calculation rather than once per list entry.
    let scaled32 = if opts.walk == Walk::ParticleCell {
        scaled_moments32(tree, &params)
    } else {
        Vec::new()
    };
    let (inter, stats, cache) = if opts.walk == Walk::CellCell {
        // One rank, open boundaries, theta alone (checked above).
        let (i, s) = crate::fmm::fmm(
            tree,
            &high_local,
            opts.theta,
            opts.order,
            opts.grav_step,
            active_tree.as_deref(),
        );
        (i, s, CacheStats::default())
    } else if mdl.size() == 1 {
        let src = WalkSources {
            me,
            local: tree,
            top,
            remote_cells: None,
            remote_sources: None,
            replicas: &replicas,
            box_size: ewald_params.map_or(0.0, |p| p.box_size),
            high: high_sources(opts.order, &high_local, &high_top, None),
            a_old: a_old_tree.as_deref(),
            scaled32: &scaled32,
        };
        let (i, s) = run_walk(&src);
        (i, s, CacheStats::default())
    } else {
        // Lines of 8 cells (about 3 KB) and 32 particles (1.3 KB): siblings
        // and their subtrees are contiguous in preorder, so a line fetched
        // for one cell serves the next few the walk opens.
        // (The high moments' cache is opened on every rank, empty below
        // order 5: opening a cache is collective.)
        let ((((i, s), hc), sc), cc) = mdl.with_read_cache(&tree.cells, 8, |cells| {
            mdl.with_read_cache(&tree.sources, 32, |sources| {
                mdl.with_read_cache(&high_local, 8, |highs| {
                    let src = WalkSources {
                        me,
                        local: tree,
                        top,
                        remote_cells: Some(cells),
                        remote_sources: Some(sources),
                        replicas: &replicas,
                        box_size: ewald_params.map_or(0.0, |p| p.box_size),
                        high: high_sources(opts.order, &high_local, &high_top, Some(highs)),
                        a_old: a_old_tree.as_deref(),
                        scaled32: &scaled32,
                    };
                    run_walk(&src)
                })
            })
        });
        let mut c = cc;
        c.merge(&sc);
        c.merge(&hc);
        (i, s, c)
    };

    // In the caller's order, in parallel (on one thread this was 2 percent
    // of a 10^6-particle force calculation on 2 threads): particle `i` is
    // tree position `at[i]`; each value is computed as before, so the same
    // bits.
    let n = pos.len();
    // Every entry is written (`order` is a permutation of 0..n).
    let mut at: Vec<u32> = benzine_mdl::memory::large_vec_for_overwrite(n);
    for (k, &i) in tree.order.iter().enumerate() {
        at[i as usize] = k as u32;
    }
    let scaled = |k: usize| {
        let Interaction {
            acc: mut a,
            pot: mut p,
            ..
        } = inter[k];
        if let Some(c) = &correction {
            p += c[k].0;
            for d in 0..3 {
                a[d] += c[k].1[d];
            }
        }
        ([opts.g * a[0], opts.g * a[1], opts.g * a[2]], opts.g * p)
    };
    let mut acc = benzine_mdl::memory::large_vec(n);
    let mut pot = benzine_mdl::memory::large_vec(n);
    at.par_iter()
        .map(|&k| scaled(k as usize))
        .unzip_into_vecs(&mut acc, &mut pot);
    let interactions: Vec<f64> = at
        .par_iter()
        .map(|&k| {
            let it = &inter[k as usize];
            f64::from(it.n_pp) + f64::from(it.n_pc)
        })
        .collect();
    let min_r3_over_m: Vec<f64> = if opts.grav_step {
        at.par_iter()
            .map(|&k| 1.0 / inter[k as usize].pair_rho_max)
            .collect()
    } else {
        Vec::new()
    };
    let result = GravityResult {
        acc,
        pot,
        interactions,
        min_r3_over_m,
        stats,
        cache,
        tree_bytes_per_particle: tree.bytes_per_particle(),
    };
    // For the next calculation's arrays of these sizes (see
    // [`benzine_mdl::memory::recycle`]).
    benzine_mdl::memory::recycle(inter);
    benzine_mdl::memory::recycle(scaled32);
    benzine_mdl::memory::recycle(at);
    Ok(result)
}

/// The walk's view of the high moments, at order 5 and 6 only.
fn high_sources<'a>(
    order: u8,
    local: &'a [HighMoments],
    top: &'a [HighMoments],
    remote: Option<&'a dyn ReadCache<HighMoments>>,
) -> Option<HighSources<'a>> {
    (order > 4).then_some(HighSources { local, top, remote })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::direct::direct_gravity;
    use benzine_particles::plummer::plummer;

    /// RMS and maximum relative acceleration error of `a` against `b`.
    fn errors(a: &[[f64; 3]], b: &[[f64; 3]]) -> (f64, f64) {
        let mut s = 0.0;
        let mut mx: f64 = 0.0;
        for (x, y) in a.iter().zip(b) {
            let d = ((x[0] - y[0]).powi(2) + (x[1] - y[1]).powi(2) + (x[2] - y[2]).powi(2)).sqrt();
            let e = d / (y[0] * y[0] + y[1] * y[1] + y[2] * y[2]).sqrt();
            s += e * e;
            mx = mx.max(e);
        }
        ((s / a.len() as f64).sqrt(), mx)
    }

    /// Largest relative potential error of `pot` against `want`.
    fn max_pot_error(pot: &[f64], want: &[f64]) -> f64 {
        pot.iter()
            .zip(want)
            .map(|(a, b)| ((a - b) / b).abs())
            .fold(0.0, f64::max)
    }

    /// The arrays a calculation takes from a dropped tree or an earlier
    /// calculation ([`benzine_mdl::memory::recycle`]) hold that one's
    /// values: the result must not depend on them. A calculation after
    /// one of another, slightly larger sphere (its arrays fit the next
    /// one's requests) gives the bits of the first calculation of the
    /// process. Above the pool's 4 MiB: 120k sources are 4.8 MB.
    #[test]
    fn kept_arrays_do_not_change_the_bits() {
        let b = plummer(116_000, 1.0, 1.0, 0.01, 31);
        let a = plummer(120_000, 1.0, 1.0, 0.01, 32);
        let bits = |r: &GravityResult| {
            let acc: Vec<[u64; 3]> = r.acc.iter().map(|v| v.map(f64::to_bits)).collect();
            let pot: Vec<u64> = r.pot.iter().map(|x| x.to_bits()).collect();
            (acc, pot)
        };
        // Every particle, then one in three (the others' results are zero,
        // whatever the kept arrays held).
        let third: Vec<bool> = (0..b.pos.len()).map(|i| i % 3 == 0).collect();
        let mdl = ThreadsMdl::single();
        for (opts, active) in [
            (GravityOptions::default(), None),
            (GravityOptions::default(), Some(&third[..])),
            (
                GravityOptions {
                    order: 6,
                    ..GravityOptions::default()
                },
                None,
            ),
        ] {
            let run = |p: &benzine_particles::Particles, active| {
                gravity_collective_from(&mdl, &p.pos, &p.mass, &p.eps, active, None, &opts).unwrap()
            };
            benzine_mdl::memory::release_spare();
            let fresh = bits(&run(&b, active));
            // Only the other sphere's arrays are kept for the next run.
            benzine_mdl::memory::release_spare();
            let _ = run(&a, None);
            let again = bits(&run(&b, active));
            assert!(
                fresh == again,
                "order {}, active {}: bits changed",
                opts.order,
                active.is_some()
            );
        }
    }

    #[test]
    fn plummer_against_direct_summation_every_order() {
        let p = plummer(4000, 1.0, 1.0, 0.01, 11);
        let (acc_d, pot_d) = direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        let mut last = f64::INFINITY;
        for order in [1, 2, 3, 4, 5, 6] {
            let opts = GravityOptions {
                order,
                ..GravityOptions::default()
            };
            let r = gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap();
            let (rms, max) = errors(&r.acc, &acc_d);
            let pot_err = max_pot_error(&r.pot, &pot_d);
            eprintln!("order {order}: rms {rms:.3e} max {max:.3e} pot {pot_err:.3e}");
            // Each order must improve on the last (pytreegrav's lesson).
            assert!(rms < last, "order {order}: rms {rms} not below {last}");
            last = rms;
            if order == 4 {
                // theta 0.7 hexadecapole on a small (4000-particle) sphere,
                // walk groups of 64 (the default): measured rms 1.72e-4,
                // max 2.94e-3, potential 5.09e-5 (per bucket 4.9e-4,
                // 1.05e-2, 1.2e-4; 2.6e-3, 4.6e-2, 4.5e-4 before accepted
                // cells of up to 8 particles were summed as pairs). The
                // bounds leave 15 percent over that.
                assert!(
                    rms < 1.98e-4 && max < 3.4e-3 && pot_err < 5.9e-5,
                    "rms {rms} max {max} pot {pot_err}"
                );
            }
            if order == 6 {
                // Measured with groups rms 2.88e-5, max 9.6e-4 (order 5:
                // 6.2e-5; per bucket 1.05e-4, 2.0e-3, order 5 2.1e-4): each
                // order takes off the next term of the series. Bound 15
                // percent over.
                assert!(
                    rms < 3.3e-5 && max < 1.11e-3,
                    "order 6: rms {rms} max {max}"
                );
            }
        }
    }

    /// Softenings larger than the interparticle spacing and unequal, so the
    /// `b + eps_B + eps_C` term of the opening criterion decides most
    /// acceptances: the pairs of accepted small cells, summed with the
    /// Newtonian kernel alone, must all lie outside the softening kernel,
    /// and the forces must match the softened direct sum to tree accuracy.
    #[test]
    fn large_unequal_softenings_against_direct_summation() {
        let mut p = plummer(3000, 1.0, 1.0, 0.0, 5);
        for (i, e) in p.eps.iter_mut().enumerate() {
            *e = 0.05 + 0.25 * ((i * 7919) % 1000) as f64 / 1000.0;
        }
        let (acc_d, pot_d) = direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        let r = gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default()).unwrap();
        let (rms, max) = errors(&r.acc, &acc_d);
        let pot_err = max_pot_error(&r.pot, &pot_d);
        eprintln!("eps 0.05-0.30: rms {rms:.3e} max {max:.3e} pot {pot_err:.3e}");
        // Measured with walk groups of 64 (the default) rms 5.9e-5, max
        // 4.7e-4, potential 4.6e-5 (per bucket 1.3e-4, 8.4e-4, 8.7e-5: the
        // multipole error only); bounds 1.2 times. Without the softening
        // term in the criterion (pairs inside the kernel summed as
        // Newtonian) it was rms 2.1e-2, max 0.47.
        assert!(
            rms < 7.1e-5 && max < 5.7e-4 && pot_err < 5.6e-5,
            "rms {rms} max {max} pot {pot_err}"
        );
    }

    #[test]
    fn grav_step_finds_the_closest_pair() {
        // Three particles: the pair (0, 1) at distance 0.01 is the tightest
        // for both of them; particle 2 is 1 away from particle 1.
        let pos = [[0.0, 0.0, 0.0], [0.01, 0.0, 0.0], [1.01, 0.0, 0.0]];
        let mass = [1.0, 2.0, 3.0];
        let opts = GravityOptions {
            grav_step: true,
            ..GravityOptions::default()
        };
        let r = gravity(&pos, &mass, &[0.0; 3], &opts).unwrap();
        let close = 0.01f64.powi(3) / 3.0;
        assert!((r.min_r3_over_m[0] - close).abs() < 1e-12 * close);
        assert!((r.min_r3_over_m[1] - close).abs() < 1e-12 * close);
        // Particle 2: to 1 at distance 1 (mass 5) or to 0 at 1.01 (mass 4).
        assert!((r.min_r3_over_m[2] - 1.0 / 5.0).abs() < 1e-12);
        // The forces do not change when it is requested.
        let plain = gravity(&pos, &mass, &[0.0; 3], &GravityOptions::default()).unwrap();
        assert_eq!(plain.acc, r.acc);
        assert!(plain.min_r3_over_m.is_empty());
    }

    /// GravStep's closest pairs are theta's, whatever the relative
    /// criterion opens besides (a restart, without the previous
    /// accelerations, must find the same). Usually the largest
    /// `(m_i + m_j) / r^3` is a near pair, which theta sums directly anyway;
    /// here a heavy particle (mass 30 against 1/3000) sits in a clump
    /// beside a Plummer sphere, in cells theta accepts but the relative
    /// criterion opens, where it would be the largest for many targets.
    #[test]
    fn grav_step_pairs_do_not_depend_on_the_relative_criterion() {
        let mut p = plummer(3000, 1.0, 1.0, 0.01, 21);
        let clump = plummer(40, 0.01, 0.3, 0.01, 22);
        for (k, x) in clump.pos.iter().enumerate() {
            p.pos.push([x[0] + 2.5, x[1], x[2]]);
            p.mass.push(if k == 0 { 30.0 } else { clump.mass[k] });
            p.eps.push(0.01);
        }
        for periodic in [None, Some(8.0)] {
            let opts = GravityOptions {
                grav_step: true,
                periodic,
                ..GravityOptions::default()
            };
            let plain = gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap();
            let rel = GravityOptions {
                rel_tol: Some(0.001),
                ..opts
            };
            let r = gravity(&p.pos, &p.mass, &p.eps, &rel).unwrap();
            // The relative criterion did open more (more pairs)...
            assert!(
                r.stats.pp > plain.stats.pp,
                "{} vs {}",
                r.stats.pp,
                plain.stats.pp
            );
            // ...but the closest pairs are theta's, to the bit.
            let differ = r
                .min_r3_over_m
                .iter()
                .zip(&plain.min_r3_over_m)
                .filter(|(a, b)| a != b)
                .count();
            assert_eq!(
                differ, 0,
                "periodic {periodic:?}: {differ} particles differ"
            );
        }
    }

    /// The relative criterion without previous accelerations walks again
    /// only the buckets a first walk's |a| changes: the same bits as two
    /// full walks (the second with the first's accelerations), open and
    /// periodic, all active or some, on 1 and 3 threads.
    #[test]
    fn relative_criterion_without_previous_accelerations_is_two_full_walks() {
        let mut p = plummer(3000, 1.0, 1.0, 0.0, 21);
        // A clump whose pulls nearly cancel on some particles: where the
        // relative criterion opens most.
        let clump = plummer(300, 0.3, 0.02, 0.0, 22);
        for x in &clump.pos {
            p.pos.push([x[0] + 0.3, x[1], x[2]]);
            p.mass.push(clump.mass[0]);
            p.eps.push(0.0);
        }
        let n = p.pos.len();
        let some: Vec<bool> = (0..n).map(|i| i % 3 == 0).collect();
        for periodic in [None, Some(8.0)] {
            for active in [None, Some(&some[..])] {
                let theta = GravityOptions {
                    periodic,
                    grav_step: true,
                    ..GravityOptions::default()
                };
                let rel = GravityOptions {
                    rel_tol: Some(0.005),
                    ..theta
                };
                let mdl = ThreadsMdl::single();
                let run = |threads: usize, acc_old: Option<&[[f64; 3]]>, o: &GravityOptions| {
                    benzine_mdl::on_threads(threads, || {
                        gravity_collective_from(&mdl, &p.pos, &p.mass, &p.eps, active, acc_old, o)
                            .unwrap()
                    })
                };
                let first = run(2, None, &theta);
                let full = run(2, Some(&first.acc), &rel);
                for threads in [1, 3] {
                    let refined = run(threads, None, &rel);
                    assert_eq!(refined.acc, full.acc, "{periodic:?} {}", active.is_some());
                    assert_eq!(refined.pot, full.pot);
                    assert_eq!(refined.min_r3_over_m, full.min_r3_over_m);
                    assert_eq!(refined.interactions, full.interactions);
                    assert_eq!(refined.stats.pp, full.stats.pp);
                    assert_eq!(refined.stats.pc, full.stats.pc);
                    assert_eq!(refined.stats.cells_opened, full.stats.cells_opened);
                    // It did refine some buckets, not all.
                    let r = refined.stats.refined_buckets;
                    assert!(r > 0 && r < (n / 4) as u64, "{r} buckets walked again");
                }
                // And the criterion changed something.
                assert_ne!(full.acc, first.acc);
            }
        }
    }

    /// Walk groups ([`GravityOptions::n_group`]): against the direct sum,
    /// at least as accurate as the walk per bucket (a group's criterion
    /// holds for each of its buckets), open and periodic, all active or
    /// some; the same bits on 1 and 3 threads; and at a group size at most
    /// the bucket's, the walk per bucket to the bit.
    #[test]
    fn walk_groups_against_direct_summation_and_the_bucket_walk() {
        let mut p = plummer(3000, 1.0, 1.0, 0.01, 31);
        for (i, e) in p.eps.iter_mut().enumerate() {
            *e = 0.005 + 0.02 * ((i * 7919) % 1000) as f64 / 1000.0;
        }
        let (acc_d, _) = direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
        let n = p.pos.len();
        let some: Vec<bool> = (0..n).map(|i| i % 5 != 0 || i % 7 == 0).collect();
        let sparse: Vec<bool> = (0..n).map(|i| i % 11 == 0).collect();
        let mdl = ThreadsMdl::single();
        let run = |threads: usize, o: &GravityOptions, active: Option<&[bool]>| {
            benzine_mdl::on_threads(threads, || {
                gravity_collective_from(&mdl, &p.pos, &p.mass, &p.eps, active, None, o).unwrap()
            })
        };
        let per_bucket = GravityOptions {
            n_group: 8,
            ..GravityOptions::default()
        };
        let plain = run(2, &per_bucket, None);
        for n_group in [1, 4] {
            let r = run(
                2,
                &GravityOptions {
                    n_group,
                    ..per_bucket
                },
                None,
            );
            assert_eq!(r.acc, plain.acc, "n_group {n_group}");
            assert_eq!(r.pot, plain.pot);
        }
        let (rms_b, max_b) = errors(&plain.acc, &acc_d);
        for n_group in [32, 64] {
            let grouped = GravityOptions {
                n_group,
                grav_step: true,
                ..GravityOptions::default()
            };
            let r = run(2, &grouped, None);
            let (rms, max) = errors(&r.acc, &acc_d);
            eprintln!(
                "n_group {n_group}: rms {rms:.3e} max {max:.3e}; per bucket rms {rms_b:.3e} max {max_b:.3e}"
            );
            // Every cell a group accepts its buckets accept: the group's
            // lists refine the bucket's, so the errors do not grow.
            assert!(rms <= rms_b && max <= max_b, "n_group {n_group}");
            assert!(r.stats.buckets < plain.stats.buckets);
            // GravStep's pairs: the closest pair per particle, at least
            // the per-bucket walk's (whose pairs are a subset).
            for periodic in [None, Some(8.0)] {
                for active in [None, Some(&some[..]), Some(&sparse[..])] {
                    let o = GravityOptions {
                        periodic,
                        ..grouped
                    };
                    let two = run(2, &o, active);
                    for threads in [1, 3] {
                        let other = run(threads, &o, active);
                        assert_eq!(other.acc, two.acc, "{periodic:?} {threads} threads");
                        assert_eq!(other.pot, two.pot);
                        assert_eq!(other.min_r3_over_m, two.min_r3_over_m);
                    }
                    if periodic.is_none()
                        && let Some(a) = active
                    {
                        // Only targets get forces, and theirs are as
                        // accurate as all-active ones.
                        let pick = |v: &[[f64; 3]]| -> Vec<[f64; 3]> {
                            (0..n).filter(|&i| a[i]).map(|i| v[i]).collect()
                        };
                        let (rms_a, _) = errors(&pick(&two.acc), &pick(&acc_d));
                        let (rms_ab, _) = errors(&pick(&plain.acc), &pick(&acc_d));
                        assert!(rms_a <= rms_ab, "active: {rms_a} vs {rms_ab}");
                        assert!((0..n).all(|i| a[i] || two.acc[i] == [0.0; 3]));
                    }
                }
            }
        }
        let bad = GravityOptions {
            n_group: 0,
            ..GravityOptions::default()
        };
        let e = gravity(&p.pos, &p.mass, &p.eps, &bad).unwrap_err();
        assert!(matches!(
            e,
            TreeError::BadOption {
                name: "n_group",
                ..
            }
        ));
    }

    #[test]
    fn bad_input_is_an_error_naming_the_particle() {
        let pos = [[0.0; 3], [1.0, f64::NAN, 0.0]];
        let e = gravity(&pos, &[1.0, 1.0], &[0.0, 0.0], &GravityOptions::default()).unwrap_err();
        assert!(matches!(
            e,
            TreeError::NonFinite {
                index: 1,
                field: "position y",
                ..
            }
        ));
        assert!(e.to_string().contains("particle 1") && e.to_string().contains("position y"));
        let pos = [[0.0; 3], [1.0, 0.0, 0.0]];
        let e = gravity(&pos, &[1.0, -1.0], &[0.0, 0.0], &GravityOptions::default()).unwrap_err();
        assert!(matches!(e, TreeError::NonPositiveMass { index: 1, .. }));
        let e = gravity(&pos, &[1.0, 1.0], &[0.0, -0.1], &GravityOptions::default()).unwrap_err();
        assert!(matches!(e, TreeError::NegativeSoftening { index: 1, .. }));
        let e = gravity(&pos, &[1.0], &[0.0, 0.0], &GravityOptions::default()).unwrap_err();
        assert!(matches!(e, TreeError::LengthMismatch { field: "mass", .. }));
        // The relative criterion's previous accelerations: checked too.
        let rel = GravityOptions {
            rel_tol: Some(0.01),
            ..GravityOptions::default()
        };
        let mdl = ThreadsMdl::single();
        let e = gravity_collective_from(
            &mdl,
            &pos,
            &[1.0, 1.0],
            &[0.0, 0.0],
            None,
            Some(&[[0.0; 3], [f64::NAN, 0.0, 0.0]]),
            &rel,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            TreeError::NonFinite {
                index: 1,
                field: "previous acceleration",
                ..
            }
        ));
        let e = gravity_collective_from(
            &mdl,
            &pos,
            &[1.0, 1.0],
            &[0.0, 0.0],
            None,
            Some(&[[0.0; 3]]),
            &rel,
        )
        .unwrap_err();
        assert!(matches!(
            e,
            TreeError::LengthMismatch {
                field: "previous acceleration",
                ..
            }
        ));
        let e = gravity(
            &pos,
            &[1.0, 1.0],
            &[0.0, 0.0],
            &GravityOptions {
                rel_tol: Some(-1.0),
                ..GravityOptions::default()
            },
        )
        .unwrap_err();
        assert!(matches!(
            e,
            TreeError::BadOption {
                name: "rel_tol",
                ..
            }
        ));
        let bad = GravityOptions {
            order: 7,
            ..GravityOptions::default()
        };
        assert!(matches!(
            gravity(&pos, &[1.0, 1.0], &[0.0, 0.0], &bad),
            Err(TreeError::BadOption { name: "order", .. })
        ));
    }
}
