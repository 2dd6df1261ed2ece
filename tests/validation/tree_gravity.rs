//! Tree gravity against direct summation on softened halos, on every rank
//! count and thread count.

use crate::common::{relative_errors, summary};
use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{Mdl, MdlExt};
use benzine_particles::Particles;
use benzine_particles::plummer::plummer;
use benzine_tree::direct::direct_gravity_rows;
use benzine_tree::domain::{OrbOptions, decompose};
use benzine_tree::gravity::{GravityOptions, gravity, gravity_collective};

/// Every `stride`-th particle, for checking against a direct sum over all.
fn sample(n: usize, stride: usize) -> Vec<usize> {
    (0..n).step_by(stride).collect()
}

#[test]
fn softened_plummer_halo_against_direct_summation() {
    // 10^5 particles, eps = 1 percent of the scale radius (the test).
    let p = plummer(100_000, 1.0, 1.0, 0.01, 7);
    let r = gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default()).unwrap();
    let rows = sample(p.len(), 37);
    let (acc_d, pot_d) = direct_gravity_rows(&rows, &p.pos, &p.mass, &p.eps, 1.0);
    let acc_t: Vec<[f64; 3]> = rows.iter().map(|&i| r.acc[i]).collect();
    let (rms, p99, max) = summary(&relative_errors(&acc_t, &acc_d));
    let pot_err = rows
        .iter()
        .zip(&pot_d)
        .map(|(&i, d)| ((r.pot[i] - d) / d).abs())
        .fold(0.0, f64::max);
    eprintln!(
        "Plummer 1e5, eps 0.01, theta 0.7, order 4: rms {rms:.3e} p99 {p99:.3e} max {max:.3e}, max potential error {pot_err:.3e}, {:.0} interactions/particle, tree {:.0} B/particle",
        (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64,
        r.tree_bytes_per_particle
    );
    // The bounds.
    assert!(rms <= 2e-3, "rms {rms}");
    assert!(p99 <= 1e-2, "p99 {p99}");
    assert!(pot_err <= 1e-3, "potential {pot_err}");

    // Momentum: sum m a over all particles against the typical m |a| scale.
    let mut f = [0.0f64; 3];
    let mut scale = 0.0;
    for i in 0..p.len() {
        for k in 0..3 {
            f[k] += p.mass[i] * r.acc[i][k];
        }
        scale +=
            p.mass[i] * (r.acc[i][0].powi(2) + r.acc[i][1].powi(2) + r.acc[i][2].powi(2)).sqrt();
    }
    let net = (f[0] * f[0] + f[1] * f[1] + f[2] * f[2]).sqrt() / scale;
    eprintln!("net force / sum m|a| = {net:.3e}");
    // Multipole forces are not pairwise antisymmetric, so the net force is
    // the size of the force error averaged over the system, well below the
    // RMS error: measured 3.9e-6 (theta 0.7, order 4).
    assert!(net < 1e-4, "net force {net}");
}

#[test]
fn forces_do_not_depend_on_the_thread_count() {
    let p = plummer(30_000, 1.0, 1.0, 0.01, 9);
    let run = |threads: usize| {
        rayon::ThreadPoolBuilder::new()
            .num_threads(threads)
            .build()
            .unwrap()
            .install(|| gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default()).unwrap())
    };
    let (a, b, c) = (run(1), run(2), run(3));
    assert_eq!(a.acc, b.acc);
    assert_eq!(a.pot, b.pot);
    assert_eq!(a.acc, c.acc);
    assert_eq!(a.interactions, b.interactions);
}

/// Decompose `all` over `ranks` threads-backend ranks and compute forces;
/// returns (id, acc, pot) of every particle, sorted by id.
fn forces_on_ranks(all: &Particles, ranks: usize) -> Vec<(u64, [f64; 3], f64)> {
    forces_on_ranks_with(all, ranks, &GravityOptions::default())
}

/// [`forces_on_ranks`] with the given options.
fn forces_on_ranks_with(
    all: &Particles,
    ranks: usize,
    opts: &GravityOptions,
) -> Vec<(u64, [f64; 3], f64)> {
    let per_rank = ThreadsMdl::run(ranks, |mdl| {
        let mut mine = Particles::new();
        for i in (mdl.rank().0..all.len()).step_by(mdl.size()) {
            mine.push_record(&all.record(i));
        }
        decompose(mdl, &mut mine, &OrbOptions::default()).unwrap();
        let r = gravity_collective(mdl, &mine.pos, &mine.mass, &mine.eps, None, opts).unwrap();
        // Cross-rank reads really happened when there is more than one rank.
        let reads = mdl.sum_u64(r.cache.requests);
        assert!(mdl.size() == 1 || reads > 0);
        (0..mine.len())
            .map(|i| (mine.id[i], r.acc[i], r.pot[i]))
            .collect::<Vec<_>>()
    });
    let mut out: Vec<_> = per_rank.into_iter().flatten().collect();
    out.sort_by_key(|x| x.0);
    out
}

/// Order 6 on 1 and 3 ranks: the order-5/6 moments of other ranks' cells
/// come through their own read cache, and the top tree's are combined from
/// every rank's root. Both must meet order 6's accuracy against direct
/// summation (a missing or misplaced high moment would leave order 4's).
#[test]
fn ranks_agree_at_order_6() {
    let all = plummer(20_000, 1.0, 1.0, 0.01, 17);
    let rows = sample(all.len(), 10);
    let (acc_d, _) = direct_gravity_rows(&rows, &all.pos, &all.mass, &all.eps, 1.0);
    let opts = GravityOptions {
        order: 6,
        ..GravityOptions::default()
    };
    for ranks in [1, 3] {
        for (order, o) in [(4, GravityOptions::default()), (6, opts)] {
            let f = forces_on_ranks_with(&all, ranks, &o);
            let at: Vec<[f64; 3]> = rows.iter().map(|&i| f[i].1).collect();
            let (rms, p99, _) = summary(&relative_errors(&at, &acc_d));
            eprintln!("order {order}, {ranks} ranks: rms vs direct {rms:.3e}, p99 {p99:.3e}");
            // Measured: order 4 3.1e-4 on 1 and 3 ranks, order 6 5.5e-5 and
            // 4.8e-5. The bound, twice order 6's, is well below order 4's.
            if order == 6 {
                assert!(rms < 1.1e-4, "order 6 on {ranks} ranks: rms {rms}");
            }
        }
    }
}

#[test]
fn ranks_agree_within_the_tree_error() {
    let all = plummer(40_000, 1.0, 1.0, 0.01, 13);
    let one = forces_on_ranks(&all, 1);
    assert_eq!(one.len(), all.len());
    let rows = sample(all.len(), 20);
    let (acc_d, _) = direct_gravity_rows(&rows, &all.pos, &all.mass, &all.eps, 1.0);
    for ranks in [2, 3, 4] {
        let many = forces_on_ranks(&all, ranks);
        assert_eq!(many.len(), all.len());
        assert!(
            many.iter().zip(&one).all(|(a, b)| a.0 == b.0),
            "ids differ on {ranks} ranks"
        );
        // The local trees below the domain cuts differ from the single tree,
        // so forces differ by the tree's own error (not bitwise): each is
        // checked against direct summation with the single-rank bound, and
        // against each other with the same bound.
        let a1: Vec<[f64; 3]> = one.iter().map(|x| x.1).collect();
        let an: Vec<[f64; 3]> = many.iter().map(|x| x.1).collect();
        let (rms_diff, _, _) = summary(&relative_errors(&an, &a1));
        let at: Vec<[f64; 3]> = rows.iter().map(|&i| an[i]).collect();
        let (rms, p99, _) = summary(&relative_errors(&at, &acc_d));
        eprintln!(
            "{ranks} ranks: rms vs direct {rms:.3e}, p99 {p99:.3e}; rms vs 1 rank {rms_diff:.3e}"
        );
        assert!(
            rms <= 2e-3 && p99 <= 1e-2,
            "{ranks} ranks: rms {rms}, p99 {p99}"
        );
        assert!(
            rms_diff <= 2e-3,
            "{ranks} ranks differ from one by {rms_diff}"
        );
    }
}

#[test]
fn same_domains_give_the_same_forces_bitwise_on_any_rank_count_repeat() {
    // Repeating a multi-rank calculation gives the same bits (no dependence
    // on message timing or rayon scheduling).
    let all = plummer(20_000, 1.0, 1.0, 0.02, 5);
    let a = forces_on_ranks(&all, 3);
    let b = forces_on_ranks(&all, 3);
    assert_eq!(a, b);
}
