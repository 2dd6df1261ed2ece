//! Tree gravity against direct summation on softened halos, on every rank
//! count and thread count.

use crate::common::{relative_errors, summary};
use benzine_mdl::threads::ThreadsMdl;
use benzine_mdl::{Mdl, MdlExt};
use benzine_particles::Particles;
use benzine_particles::plummer::plummer;
use benzine_tree::direct::direct_gravity_rows;
use benzine_tree::domain::{OrbOptions, decompose};
use benzine_tree::gravity::{GravityOptions, Precision, gravity, gravity_collective};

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
    // The bounds are rms 2e-3, p99 1e-2, potential 1e-3. Measured
    // with walk groups of 64 (the default; docs/gravity.md): rms 1.351e-4,
    // p99 4.096e-4, max 2.05e-3, potential 3.627e-5 (per bucket 2.636e-4,
    // 9.631e-4, 2.93e-3, 4.072e-5); the bounds sit 1.2 times above, so a
    // regression of the walk fails long before the bounds would.
    assert!(rms <= 1.63e-4, "rms {rms}");
    assert!(p99 <= 4.92e-4, "p99 {p99}");
    assert!(pot_err <= 4.36e-5, "potential {pot_err}");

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
    // RMS error: measured 3.931e-6 per bucket (theta 0.7, order 4), the
    // bound 1.2 times that (1e-4 before); with walk groups of 64 (the
    // default) 4.433e-6, under it.
    assert!(net < 4.7e-6, "net force {net}");
}

#[test]
fn forces_do_not_depend_on_the_thread_count() {
    let p = plummer(30_000, 1.0, 1.0, 0.01, 9);
    // Mixed precision too: its f32 terms are summed in list order as well.
    for precision in [Precision::Double, Precision::Mixed] {
        let opts = GravityOptions {
            precision,
            ..GravityOptions::default()
        };
        let run = |threads: usize| {
            benzine_mdl::on_threads(threads, || gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap())
        };
        let (a, b, c) = (run(1), run(2), run(3));
        assert_eq!(a.acc, b.acc, "{precision:?}");
        assert_eq!(a.pot, b.pot, "{precision:?}");
        assert_eq!(a.acc, c.acc, "{precision:?}");
        assert_eq!(a.pot, c.pot, "{precision:?}");
        assert_eq!(a.interactions, b.interactions, "{precision:?}");
    }
}

/// A softened Hernquist halo (issue 15's accuracy cost of the
/// single-precision kernels): 5 x 10^4 particles, G = M = a = 1, eps 0.01,
/// truncated at 99 percent of the mass (199 a), theta 0.7, order 4, both
/// precisions against a direct sum over every 23rd particle. The cusp
/// puts a third of the particles within 0.3 a, a wide range of cell sizes
/// and distances for the f32 kernels.
#[test]
fn softened_hernquist_halo_in_both_precisions() {
    let p = benzine_ic::hernquist::Hernquist {
        n: 50_000,
        eps: 0.01,
        seed: 3,
        ..Default::default()
    }
    .generate()
    .unwrap();
    let rows = sample(p.len(), 23);
    let (acc_d, pot_d) = direct_gravity_rows(&rows, &p.pos, &p.mass, &p.eps, 1.0);
    let eval = |precision: Precision| {
        let opts = GravityOptions {
            precision,
            ..GravityOptions::default()
        };
        let r = gravity(&p.pos, &p.mass, &p.eps, &opts).unwrap();
        let acc_t: Vec<[f64; 3]> = rows.iter().map(|&i| r.acc[i]).collect();
        let (rms, p99, max) = summary(&relative_errors(&acc_t, &acc_d));
        let pot = rows
            .iter()
            .zip(&pot_d)
            .map(|(&i, d)| ((r.pot[i] - d) / d).abs())
            .fold(0.0, f64::max);
        eprintln!(
            "Hernquist 5e4, eps 0.01, theta 0.7, order 4, {precision:?}: rms {rms:.4e} p99 {p99:.4e} max {max:.4e}, max potential error {pot:.4e}"
        );
        (rms, p99, max, pot)
    };
    let (rd, pd, md, _) = eval(Precision::Double);
    let (rm, pm, mm, potm) = eval(Precision::Mixed);
    // The bounds (as for the Plummer halo): rms 2e-3, p99 1e-2,
    // potential 1e-3.
    assert!(
        rm <= 2e-3 && pm <= 1e-2 && potm <= 1e-3,
        "Mixed {rm} {pm} {potm}"
    );
    // Measured (Mixed, walk groups of 64, the default): rms 8.1332e-5, p99
    // 2.9182e-4, max 5.4061e-4, potential 2.6242e-5 (per bucket 1.8268e-4,
    // 6.5917e-4, 1.4697e-3, 4.6625e-5). Bounds 1.2 times.
    assert!(
        rm <= 9.8e-5 && pm <= 3.5e-4 && mm <= 6.5e-4,
        "Mixed {rm} {pm} {mm}"
    );
    assert!(potm <= 3.15e-5, "Mixed potential {potm}");
    // f32 rounding must not show in the statistics: Mixed's within 1
    // percent of Double's (measured: the same to 4 digits; Double rms
    // 8.1332e-5, p99 2.9181e-4, max 5.4061e-4).
    assert!(
        rm <= 1.01 * rd && pm <= 1.01 * pd && mm <= 1.01 * md,
        "Mixed {rm} {pm} {mm} vs Double {rd} {pd} {md}"
    );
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
            // Measured with walk groups of 64 (the default): order 4
            // 1.357e-4 / 1.291e-4 on 1 / 3 ranks, order 6 2.144e-5 /
            // 1.958e-5; bounds 1.2 times the larger. (Per bucket: 3.073e-4
            // / 3.077e-4 and 5.499e-5 / 4.832e-5; with the walk loosened to
            // theta 0.75 at order 6: 8.955e-5 on one rank.)
            let bound = if order == 6 { 2.6e-5 } else { 1.63e-4 };
            assert!(rms < bound, "order {order} on {ranks} ranks: rms {rms}");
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
        // The bounds: rms 2e-3, p99 1e-2, and the difference
        // within the tree error (2e-3). Measured with walk groups of 64
        // (the default) on 2 / 3 / 4 ranks: rms 1.302e-4 / 1.347e-4 /
        // 1.270e-4, p99 4.474e-4 / 4.845e-4 / 4.062e-4, against one rank
        // 7.873e-5 / 1.823e-4 / 1.687e-4 (per bucket 2.772e-4 / 2.846e-4 /
        // 2.729e-4, p99 up to 1.028e-3, against one rank up to 4.055e-4);
        // bounds 1.2 times the largest.
        assert!(
            rms <= 1.62e-4 && p99 <= 5.82e-4,
            "{ranks} ranks: rms {rms}, p99 {p99}"
        );
        assert!(
            rms_diff <= 2.19e-4,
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

/// GASOLINE's cubic-spline softened force factor, written here from the
/// M4 density and not from `benzine_tree::softening`: with `u = r / h`
/// and `h` half the kernel's support, the enclosed mass of a unit point
/// mass is `4 int_0^u w(s) s^2 ds` with `w = 1 - 3/2 s^2 + 3/4 s^3` below
/// 1 and `(2 - s)^3 / 4` to 2 (Hernquist & Katz 1989, eq. 2.19-2.22), and
/// the force is `M(<r) / r^2`. Returns `M(<r) / r^3`.
fn spline_force_over_r(r: f64, h: f64) -> f64 {
    if r >= 2.0 * h {
        return 1.0 / (r * r * r);
    }
    let u = r / h;
    // Antiderivatives of 4 w(s) s^2 on the two pieces.
    let inner = |s: f64| 4.0 * (s.powi(3) / 3.0 - 0.3 * s.powi(5) + 0.125 * s.powi(6));
    let outer = |s: f64| {
        let (s3, s4, s5, s6) = (s.powi(3), s.powi(4), s.powi(5), s.powi(6));
        // of 4 (2 - s)^3 s^2 / 4 = 8 s^2 - 12 s^3 + 6 s^4 - s^5
        8.0 * s3 / 3.0 - 3.0 * s4 + 1.2 * s5 - s6 / 6.0
    };
    let enclosed = if u < 1.0 {
        inner(u)
    } else {
        inner(1.0) + outer(u) - outer(1.0)
    };
    if r == 0.0 {
        // The centre, without 0 / 0: M(<r) -> 4 u^3 / 3.
        return 4.0 / 3.0 / (h * h * h);
    }
    enclosed / (r * r * r)
}

/// The tree and `direct_gravity` (which shares the tree's pair kernel)
/// against a softened direct sum written apart in plain loops, on 400
/// particles with softenings from 0.05 to 0.25 (pairs use the mean
/// softening, GASOLINE's rule, the kernel's support being their sum): a
/// shared kernel bug would pass the tree-against-direct tests and fail
/// here.
#[test]
fn tree_against_an_independent_softened_direct_sum() {
    let mut p = plummer(400, 1.0, 1.0, 0.03, 23);
    for (i, e) in p.eps.iter_mut().enumerate() {
        *e = 0.05 + 0.2 * ((i * 37) % 101) as f64 / 100.0;
    }
    let n = p.len();
    let mut want = vec![[0.0f64; 3]; n];
    let mut softened_pairs = 0usize;
    for i in 0..n {
        for j in 0..n {
            if i == j {
                continue;
            }
            let d = [0, 1, 2].map(|k| p.pos[i][k] - p.pos[j][k]);
            let r = (d[0] * d[0] + d[1] * d[1] + d[2] * d[2]).sqrt();
            let h = 0.5 * (p.eps[i] + p.eps[j]);
            if r < 2.0 * h {
                softened_pairs += 1;
            }
            let f = p.mass[j] * spline_force_over_r(r, h);
            for k in 0..3 {
                want[i][k] -= f * d[k];
            }
        }
    }
    let (direct, _) = benzine_tree::direct::direct_gravity(&p.pos, &p.mass, &p.eps, 1.0);
    let (d_rms, _, d_max) = summary(&relative_errors(&direct, &want));
    let tree = gravity(&p.pos, &p.mass, &p.eps, &GravityOptions::default()).unwrap();
    let (t_rms, t_p99, t_max) = summary(&relative_errors(&tree.acc, &want));
    eprintln!(
        "independent softened sum, {softened_pairs} of {} pairs softened: direct_gravity rms \
         {d_rms:.2e} max {d_max:.2e}; tree (theta 0.7, order 4) rms {t_rms:.3e} p99 {t_p99:.3e} \
         max {t_max:.3e}",
        n * (n - 1)
    );
    // Measured: 988 ordered pairs inside the kernel.
    assert!(softened_pairs > 800, "too few softened pairs");
    // Round-off only (the polynomials are evaluated differently): measured
    // rms 3.8e-16, max 2.1e-15; bounds at round-off on any machine.
    assert!(
        d_rms < 1e-14 && d_max < 1e-13,
        "direct_gravity {d_rms} {d_max}"
    );
    // The tree's own error on this small, softened halo: measured with
    // walk groups of 64 (the default) rms 1.262e-4, p99 4.770e-4, max
    // 1.153e-3 (per bucket 3.357e-4, 1.467e-3, 1.886e-3); bounds 1.2 times
    // (the bound for Plummer halos is rms 2e-3, p99 1e-2).
    assert!(
        t_rms < 1.52e-4 && t_p99 < 5.73e-4 && t_max < 1.39e-3,
        "tree {t_rms} {t_p99} {t_max}"
    );
}
