//! GASOLINE's own force test (`gasoline-tests/forces/np`): 30,000 particles
//! of a cosmological box at z = 0, no softening, non-periodic; reference
//! accelerations by direct summation (`direct.acc`, blocked layout).

use crate::common::{Lambs, relative_errors, summary};
use benzine_tree::gravity::{GravityOptions, Precision, gravity};

fn lambs() -> Option<Lambs> {
    crate::common::lambs("np")
}

fn run(l: &Lambs, theta: f64, order: u8) -> ((f64, f64, f64), f64) {
    run_grouped(l, theta, order, GravityOptions::default().n_group)
}

/// [`run`] with walk groups of at most `n_group` particles (8: the walk
/// per bucket of before walk groups).
fn run_grouped(l: &Lambs, theta: f64, order: u8, n_group: usize) -> ((f64, f64, f64), f64) {
    let eps = vec![0.0; l.pos.len()];
    let opts = GravityOptions {
        theta,
        order,
        n_group,
        ..GravityOptions::default()
    };
    let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
    let e = summary(&relative_errors(&r.acc, &l.acc));
    let pot = summary(
        &r.pot
            .iter()
            .zip(&l.pot)
            .map(|(a, b)| ((a - b) / b).abs())
            .collect::<Vec<_>>(),
    )
    .0;
    eprintln!(
        "lambs np theta {theta} order {order} n_group {n_group}: rms {:.3e} p99 {:.3e} max {:.3e}; potential rms {pot:.3e}; {:.0} interactions/particle",
        e.0,
        e.1,
        e.2,
        (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64
    );
    (e, pot)
}

#[test]
fn lambs_hexadecapole_theta_07_meets_gasoline() {
    let Some(l) = lambs() else { return };
    let ((rms, p99, max), pot) = run(&l, 0.7, 4);
    // The bounds: RMS <= 2e-3, max <= 0.2 (GASOLINE measured here:
    // RMS 1.77e-3, p99 6.6e-3, max 4.2e-2).
    assert!(rms <= 2e-3, "rms {rms}");
    assert!(max <= 0.2, "max {max}");
    assert!(p99 <= 1e-2, "p99 {p99}");
    // Ours measured, walk groups of 64 (the default): RMS 3.368e-4, p99
    // 1.118e-3, max 2.270e-2, below GASOLINE's maximum; bounds 1.2 times.
    assert!(rms <= 4.05e-4 && p99 <= 1.35e-3, "rms {rms} p99 {p99}");
    // (The 1.2-times bound is below GASOLINE's 4.2e-2, so it holds too.)
    assert!(max <= 2.73e-2, "max {max}");
    // direct.pot is written with 7-8 significant digits, far below the tree
    // potential's error: measured rms 3.06e-5 (bound 1.2 times; 4.26e-5
    // per bucket, 1e-3 before).
    assert!(pot < 3.7e-5, "potential rms {pot}");
    // The walk per bucket (n_group 8, an option): measured RMS 9.04e-4,
    // p99 2.70e-3, max 7.37e-2 (1.46e-3 / 5.4e-3 / 9.5e-2 before accepted
    // buckets became pairs); the measured values plus 10-20 percent.
    let ((rms, p99, max), pot) = run_grouped(&l, 0.7, 4, 8);
    assert!(
        rms <= 1e-3 && p99 <= 3e-3,
        "per bucket: rms {rms} p99 {p99}"
    );
    assert!(max <= 8.8e-2, "per bucket: max {max}");
    assert!(pot < 5.1e-5, "per bucket: potential rms {pot}");
}

#[test]
#[ignore]
fn lambs_theta_scan() {
    let Some(l) = lambs() else { return };
    for t in [0.4, 0.5, 0.55, 0.6, 0.7] {
        run(&l, t, 4);
    }
}

/// Walk groups (`GravityOptions::n_group`) against theta at order 4: the
/// errors and interactions of each pair, and the CPU time of one force
/// calculation (docs/gravity.md, "Walk groups"). A measurement, not a check.
#[test]
#[ignore]
fn lambs_group_scan() {
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    for n_group in [8, 16, 32, 64] {
        for theta in [0.7, 0.75, 0.8, 0.85, 0.9] {
            let opts = GravityOptions {
                theta,
                n_group,
                ..GravityOptions::default()
            };
            let _ = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
            let t = std::time::Instant::now();
            let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
            let wall = t.elapsed().as_secs_f64();
            let e = summary(&relative_errors(&r.acc, &l.acc));
            let n = r.stats.targets as f64;
            eprintln!(
                "lambs np n_group {n_group} theta {theta}: rms {:.3e} p99 {:.3e} max {:.3e}; per particle {:.0} pp {:.0} pc; wall {wall:.4} s",
                e.0,
                e.1,
                e.2,
                r.stats.pp as f64 / n,
                r.stats.pc as f64 / n
            );
        }
    }
}

#[test]
fn lambs_errors_fall_with_order_and_theta() {
    let Some(l) = lambs() else { return };
    let o1 = run(&l, 0.7, 1).0.0;
    let o2 = run(&l, 0.7, 2).0.0;
    let o4 = run(&l, 0.7, 4).0.0;
    let o6 = run(&l, 0.7, 6).0.0;
    assert!(
        o1 > o2 && o2 > o4 && o4 > o6,
        "orders 1, 2, 4, 6: {o1} {o2} {o4} {o6}"
    );
    let t10 = run(&l, 1.0, 4).0.0;
    let t05 = run(&l, 0.5, 4).0.0;
    assert!(
        t10 > o4 && o4 > t05,
        "theta 1.0, 0.7, 0.5: {t10} {o4} {t05}"
    );
    // Each figure of docs/gravity.md's table, bounded at 1.2 times its
    // measurement (RMS, theta 0.7, walk groups of 64, the default): order
    // 1 9.370e-3, order 2 2.536e-3, order 4 3.368e-4 (the bound
    // 2e-3), order 6 5.385e-5 (so a regression of order 6 to order 5's or
    // 4's accuracy fails here). Per bucket (n_group 8) they were 1.788e-2,
    // 6.364e-3, 9.042e-4 and 1.125e-4.
    for (what, rms, bound) in [
        ("order 1", o1, 1.13e-2),
        ("order 2", o2, 3.05e-3),
        ("order 4", o4, 4.05e-4),
        ("order 6", o6, 6.5e-5),
        // Order 4 at theta 1.0: 3.405e-3; at theta 0.5: 3.791e-5 (per
        // bucket 7.580e-3 and 9.909e-5).
        ("theta 1.0", t10, 4.1e-3),
        ("theta 0.5", t05, 4.55e-5),
    ] {
        assert!(rms <= bound, "{what}: rms {rms} above {bound}");
    }
}

/// With the relative criterion in `opts`: a single calculation (its
/// previous accelerations from a first pass at theta alone), and one with
/// that result's accelerations as the previous ones, as in a run's later
/// steps.
fn relative_steady(
    l: &Lambs,
    eps: &[f64],
    opts: &GravityOptions,
) -> (
    benzine_tree::gravity::GravityResult,
    benzine_tree::gravity::GravityResult,
) {
    let first = gravity(&l.pos, &l.mass, eps, opts).unwrap();
    let mdl = benzine_mdl::threads::ThreadsMdl::single();
    let steady = benzine_tree::gravity::gravity_collective_from(
        &mdl,
        &l.pos,
        &l.mass,
        eps,
        None,
        Some(&first.acc),
        opts,
    )
    .unwrap();
    (first, steady)
}

/// The setting of issue 15's 65k step at lambs RMS no worse than 9e-4:
/// theta 1.0 with the relative criterion at 0.02, walk groups of 64, the
/// previous accelerations those of a force calculation with the same
/// options (a run's later steps). It is as accurate as theta 0.8 alone on
/// lambs for 12 percent fewer interactions (docs/gravity.md, "The relative
/// criterion with walk groups").
#[test]
fn lambs_relative_criterion_at_the_65k_steps_setting() {
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    let opts = GravityOptions {
        theta: 1.0,
        rel_tol: Some(0.02),
        ..GravityOptions::default()
    };
    let (_, r) = relative_steady(&l, &eps, &opts);
    let (rms, p99, max) = summary(&relative_errors(&r.acc, &l.acc));
    let n_rel = (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64;
    let plain = GravityOptions {
        theta: 0.8,
        ..GravityOptions::default()
    };
    let r08 = gravity(&l.pos, &l.mass, &eps, &plain).unwrap();
    let (rms08, p99_08, max08) = summary(&relative_errors(&r08.acc, &l.acc));
    let n08 = (r08.stats.pp + r08.stats.pc) as f64 / r08.stats.targets as f64;
    eprintln!(
        "lambs np theta 1.0 rel_tol 0.02: rms {rms:.3e} p99 {p99:.3e} max {max:.3e}, {n_rel:.1} interactions/particle; theta 0.8 alone: rms {rms08:.3e} p99 {p99_08:.3e} max {max08:.3e}, {n08:.1}"
    );
    // Measured: RMS 7.544e-4, p99 2.653e-3, max 3.005e-2, 399 interactions
    // per particle; theta 0.8 alone 8.29e-4 for 456. The RMS bound
    // is 9e-4 (the walk per bucket at theta 0.7), GASOLINE's maximum 4.2e-2;
    // the maximum's bound is the measured value plus 20 percent.
    assert!(rms <= 9.0e-4 && p99 <= 3.2e-3, "rms {rms} p99 {p99}");
    assert!(max <= 3.6e-2, "max {max}");
    assert!(rms <= rms08, "rms {rms} against theta 0.8's {rms08}");
    // The counts are deterministic: 399 against 456 measured (0.875).
    assert!(n_rel <= 0.9 * n08, "{n_rel} interactions against {n08}");
}

/// The relative criterion with walk groups (the default, 64) against
/// theta and the tolerance: errors and interactions, once with the
/// previous accelerations of a first pass at theta alone (a single
/// calculation) and once with those of that result (a run's later steps,
/// whose previous accelerations come from the same criterion). A
/// measurement, not a check (docs/gravity.md, "The relative criterion
/// with walk groups").
#[test]
#[ignore]
fn lambs_relative_group_scan() {
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    for theta in [0.7, 0.9, 1.0, 1.2] {
        for alpha in [0.002, 0.003, 0.005, 0.01, 0.02] {
            let opts = GravityOptions {
                theta,
                rel_tol: Some(alpha),
                ..GravityOptions::default()
            };
            let (first, r) = relative_steady(&l, &eps, &opts);
            for (name, r) in [("first", &first), ("steady", &r)] {
                let e = summary(&relative_errors(&r.acc, &l.acc));
                let n = r.stats.targets as f64;
                eprintln!(
                    "lambs np theta {theta} rel_tol {alpha} {name}: rms {:.3e} p99 {:.3e} max {:.3e}; per particle {:.0} pp + {:.0} pc",
                    e.0,
                    e.1,
                    e.2,
                    r.stats.pp as f64 / n,
                    r.stats.pc as f64 / n
                );
            }
        }
    }
}

/// GADGET's relative opening criterion on GASOLINE's lambs particles, its
/// previous accelerations from a first pass at theta alone (as on a run's
/// first step): far more accurate than theta 0.7 for the same number of
/// interactions, and as accurate as theta 0.5 for fewer.
#[test]
fn lambs_relative_criterion_beats_theta_at_equal_cost() {
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    let run_rel = |alpha: f64| {
        let opts = GravityOptions {
            theta: 1.0,
            rel_tol: Some(alpha),
            n_group: 8,
            ..GravityOptions::default()
        };
        let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
        let e = summary(&relative_errors(&r.acc, &l.acc));
        let n = (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64;
        eprintln!(
            "lambs np relative alpha {alpha} (theta 1.0): rms {:.3e} p99 {:.3e} max {:.3e}; {n:.0} interactions/particle, {:.0} pc",
            e.0,
            e.1,
            e.2,
            r.stats.pc as f64 / r.stats.targets as f64
        );
        (e, n)
    };
    let interactions = |theta: f64| {
        let opts = GravityOptions {
            theta,
            n_group: 8,
            ..GravityOptions::default()
        };
        let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
        (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64
    };
    // The walk per bucket (n_group 8), where these were measured: walk
    // groups change what theta costs (docs/gravity.md, "Walk groups").
    let (e07, n07) = (run_grouped(&l, 0.7, 4, 8).0, interactions(0.7));
    let (e05, n05) = (run_grouped(&l, 0.5, 4, 8).0, interactions(0.5));
    let (e1, n1) = run_rel(0.001);
    let (e2, n2) = run_rel(0.0005);
    // Measured (prototype, previous |a| from theta 0.7): alpha 0.001 rms
    // 1.8e-4 at 357 interactions per particle against theta 0.7's 9.0e-4
    // at 347; alpha 0.0005 9.9e-5 at 423 against theta 0.5's 9.9e-5 at 671.
    assert!(
        e1.0 < e07.0 / 3.0 && n1 < 1.1 * n07,
        "{e1:?} {n1} vs {e07:?} {n07}"
    );
    // Measured here: alpha 0.001 rms 1.792e-4 for 357 interactions, alpha
    // 0.0005 9.950e-5 for 423 (docs/gravity.md); bounds 1.2 times, the
    // counts 5 percent above.
    assert!(e1.0 <= 2.15e-4 && n1 <= 375.0, "alpha 0.001: {e1:?} {n1}");
    assert!(e2.0 <= 1.2e-4 && n2 <= 445.0, "alpha 0.0005: {e2:?} {n2}");
    assert!(
        e2.0 <= 1.05 * e05.0 && e2.2 < e05.2 && n2 < 0.75 * n05,
        "{e2:?} {n2} vs {e05:?} {n05}"
    );
}

/// Issue 15's worst particle. At theta 0.7 alone the largest error on
/// lambs (GASOLINE's is 4.2e-2) is one particle's, number 11544 of the
/// file, by a factor of 2 over the next: it sits in a tight clump whose
/// pulls cancel. Within 1e-3 of it 4 particles pull it by |a| ~ 112, the
/// 146 between 1e-3 and 1e-2 by ~111 the other way; the net is 10.2. Its
/// error, 0.75, is 0.7 percent of that gross pull, a typical theta-0.7
/// error of the cells accepted in the clump, but 7.4 percent of the
/// residual. The relative criterion opens exactly such cells: on top of
/// theta 0.7, at 0.01 of the first walk's |a| (only the buckets that
/// change are walked again, `walk::walk_refined`), the worst particle's
/// error falls 11 times and the RMS halves, for 2 percent more
/// interactions (docs/gravity.md, "The worst particle of lambs").
#[test]
fn lambs_worst_particle_and_the_relative_criterion() {
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    // The walk per bucket (n_group 8), where the figures below were
    // measured; walk groups at the end.
    let eval_grouped = |theta: f64, rel_tol: Option<f64>, n_group: usize| {
        let opts = GravityOptions {
            theta,
            rel_tol,
            n_group,
            ..GravityOptions::default()
        };
        let t = std::time::Instant::now();
        let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
        let seconds = t.elapsed().as_secs_f64();
        let e = relative_errors(&r.acc, &l.acc);
        let worst = (0..e.len()).max_by(|&i, &j| e[i].total_cmp(&e[j])).unwrap();
        let n = (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64;
        let (rms, p99, max) = summary(&e);
        // Net momentum change of the calculation, |sum m a| / sum m |a|.
        let mut sum = [0.0; 3];
        let mut gross = 0.0;
        for (a, m) in r.acc.iter().zip(&l.mass) {
            for d in 0..3 {
                sum[d] += m * a[d];
            }
            gross += m * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        }
        let net = (sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]).sqrt() / gross;
        eprintln!(
            "lambs np theta {theta}, rel_tol {rel_tol:?}: rms {rms:.3e} p99 {p99:.3e} max {max:.3e} (particle {worst}); net momentum {net:.2e}; {n:.1} interactions/particle; {} of {} buckets walked again; {:.3} s",
            r.stats.refined_buckets, r.stats.buckets, seconds
        );
        (rms, max, worst, n, net)
    };
    let eval = |theta: f64, rel_tol: Option<f64>| eval_grouped(theta, rel_tol, 8);
    let (rms0, max0, worst0, n0, net0) = eval(0.7, None);
    // Measured 7.365e-2 on particle 11544 (the next, 7353, 3.2e-2).
    assert_eq!(worst0, 11544, "the worst particle moved: max {max0}");
    assert!(max0 <= 8.8e-2, "theta 0.7 max {max0}");
    // Issue 15 asks the net momentum of one calculation for each walk: the
    // particle-cell walk is not antisymmetric (a pair's two forces come
    // from different expansions), measured 4.17e-6 here and 3.33e-6 with
    // the relative criterion (bound 1.2 times); direct sums give 1e-16.
    assert!(net0 <= 5.0e-6, "net momentum {net0}");
    let (rms1, max1, worst1, n1, net1) = eval(0.7, Some(0.01));
    // Measured (Python prototype, two full walks): rms 4.351e-4, max
    // 6.570e-3 (particle 28133), interactions +1.7 percent. Bounds: the
    // issue's, GASOLINE's maximum 4.2e-2; and 1.2 times the measurements,
    // 1.03 times the interactions.
    assert!(
        max1 <= 4.2e-2,
        "max {max1} (particle {worst1}) above GASOLINE's"
    );
    assert!(max1 <= 7.9e-3, "max {max1} (particle {worst1})");
    assert!(
        rms1 <= 5.2e-4 && rms1 < 0.6 * rms0,
        "rms {rms1} against {rms0}"
    );
    assert!(n1 <= 1.03 * n0, "interactions {n1} against {n0}");
    assert!(net1 <= 4.0e-6, "net momentum {net1}");
    // GADGET's way, a loose theta under a tight relative criterion
    // (`lambs_relative_criterion_beats_theta_at_equal_cost` has its RMS):
    // measured max 3.451e-3.
    let (_, max2, worst2, _, _) = eval(1.0, Some(0.001));
    assert!(max2 <= 4.1e-3, "max {max2} (particle {worst2})");
    // Walk groups of 64 (the default) at theta 0.7 alone: every bucket of
    // a group is opened against the group's box, which opens the cells
    // inside 11544's clump further. Measured max 2.270e-2 (now on
    // particle 14807), below GASOLINE's 4.2e-2; net momentum 1.94e-6.
    // Bounds 1.2 times.
    let (_, max3, worst3, _, net3) = eval_grouped(0.7, None, GravityOptions::default().n_group);
    // (The 1.2-times bound is below GASOLINE's 4.2e-2, so it holds too.)
    assert!(max3 <= 2.73e-2, "groups: max {max3} (particle {worst3})");
    assert!(net3 <= 2.35e-6, "groups: net momentum {net3}");
}

/// Issue 15's single-precision particle–cell kernels
/// ([`Precision::Mixed`]) on lambs at theta 0.7, orders 2 to 4, against
/// GASOLINE's direct sums: f32 rounding (about 1e-7 of each cell's term)
/// is far below the expansion's truncation error, so the accuracy is
/// Double's (docs/gravity.md, "Mixed precision").
#[test]
fn lambs_mixed_precision_keeps_the_accuracy() {
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    let eval = |order: u8, precision: Precision| {
        let opts = GravityOptions {
            order,
            precision,
            ..GravityOptions::default()
        };
        let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
        (summary(&relative_errors(&r.acc, &l.acc)), r)
    };
    // Measured RMS / max with walk groups of 64 (the default), Double and
    // Mixed the same to 5 digits: order 2 2.5360e-3 / 0.12303, order 3
    // 1.2027e-3 / 3.4476e-2, order 4 3.3679e-4 / 2.2695e-2; bounds 1.2
    // times, and the RMS bound 2e-3 at order 4. (Per bucket:
    // 6.3640e-3 / 0.42865, 3.2704e-3 / 0.21343, 9.0419e-4 / 7.3648e-2.)
    for (order, rms_bound, max_bound) in [
        (2, 3.05e-3, 0.148),
        (3, 1.45e-3, 4.14e-2),
        (4, 4.05e-4, 2.73e-2),
    ] {
        let ((rd, _, md), double) = eval(order, Precision::Double);
        let ((rm, pm, mm), mixed) = eval(order, Precision::Mixed);
        // How far the two are apart (the f32 rounding alone).
        let diff = summary(&relative_errors(&mixed.acc, &double.acc));
        eprintln!(
            "lambs np theta 0.7 order {order}: Double rms {rd:.4e} max {md:.4e}; Mixed rms {rm:.4e} p99 {pm:.4e} max {mm:.4e}; Mixed vs Double rms {:.2e} max {:.2e}",
            diff.0, diff.2
        );
        assert!(rm <= rms_bound, "order {order}: Mixed rms {rm}");
        assert!(mm <= max_bound, "order {order}: Mixed max {mm}");
        if order == 4 {
            assert!(rm <= 2e-3, "the issue's bound: rms {rm}");
        }
        // The f32 kernels' own error, the relative difference of the two:
        // measured with groups RMS 2.62e-8 / 2.73e-8 / 2.75e-8 and max
        // 5.4e-7 / 8.1e-7 / 6.1e-7 at orders 2 / 3 / 4 (per bucket 3.46e-8
        // / 3.62e-8 / 3.54e-8, max up to 1.05e-6); bounds 1.2 times the
        // largest.
        assert!(
            diff.0 <= 3.3e-8 && diff.2 <= 9.8e-7,
            "Mixed vs Double {diff:?}"
        );
    }
}

/// The cell-cell walk (`Walk::CellCell`, the fast multipole method) on
/// GASOLINE's lambs particles: its accuracy at theta 0.7 and at the theta
/// that matches the particle-cell walk's, and its net momentum (mutual
/// interactions: round-off) beside the particle-cell walk's.
#[test]
fn lambs_cell_cell_walk() {
    use benzine_tree::gravity::Walk;
    let Some(l) = lambs() else { return };
    let eps = vec![0.0; l.pos.len()];
    let eval = |theta: f64, walk: Walk| {
        let opts = GravityOptions {
            theta,
            walk,
            ..GravityOptions::default()
        };
        let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
        let e = summary(&relative_errors(&r.acc, &l.acc));
        let mut sum = [0.0; 3];
        let mut gross = 0.0;
        for (a, m) in r.acc.iter().zip(&l.mass) {
            for d in 0..3 {
                sum[d] += m * a[d];
            }
            gross += m * (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt();
        }
        let net = (sum[0] * sum[0] + sum[1] * sum[1] + sum[2] * sum[2]).sqrt() / gross;
        eprintln!(
            "lambs np {walk:?} theta {theta} order 4: rms {:.3e} p99 {:.3e} max {:.3e}; net momentum {net:.2e}; {:.0} pp + {:.0} pc per particle",
            e.0,
            e.1,
            e.2,
            r.stats.pp as f64 / r.stats.targets as f64,
            r.stats.pc as f64 / r.stats.targets as f64
        );
        (e, net)
    };
    let (e07, net07) = eval(0.7, Walk::CellCell);
    let (e055, net055) = eval(0.55, Walk::CellCell);
    let (e05, net05) = eval(0.5, Walk::CellCell);
    let (_, net_pc) = eval(0.7, Walk::ParticleCell);
    eprintln!("particle-cell net momentum {net_pc:.2e}");
    // Theta means less in the cell-cell criterion (r_A + r_B < theta d,
    // both cells' sizes) than in the particle-cell one: at theta 0.7 the
    // issue's RMS bound 2e-3 is NOT met (measured rms 3.61e-3, max
    // 9.68e-2); theta 0.55 meets it (1.19e-3, max 5.67e-2). Bounds 1.2
    // times the measurements.
    assert!(e07.0 <= 4.35e-3 && e07.2 <= 0.117, "theta 0.7: {e07:?}");
    assert!(e055.0 <= 1.43e-3 && e055.2 <= 0.068, "theta 0.55: {e055:?}");
    assert!(e055.0 <= 2e-3 && e055.2 <= 0.2, "theta 0.55: {e055:?}");
    // Theta 0.5: measured rms 7.10e-4, max 3.22e-2: more accurate than
    // the particle-cell walk per bucket at theta 0.7 (9.04e-4, max
    // 7.37e-2; with walk groups of 64, the default, 3.37e-4 and 2.27e-2),
    // and its worst particle below GASOLINE's 4.2e-2.
    assert!(e05.0 <= 8.5e-4 && e05.2 <= 3.9e-2, "theta 0.5: {e05:?}");
    // Mutual interactions: issue 15's bound 1e-13 on the net momentum
    // (measured 6.8e-17 to 2.0e-16; the particle-cell walk's 4.2e-6 per
    // bucket, 1.9e-6 with walk groups).
    for net in [net07, net055, net05] {
        assert!(net < 1e-13, "net momentum {net:e}");
    }
}
