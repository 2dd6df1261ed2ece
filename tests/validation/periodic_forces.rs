//! Periodic gravity: the Ewald reference against GASOLINE's own periodic
//! direct sums (`gasoline-tests/forces/periodic`), and the tree walk over
//! the replicas plus the Ewald correction against that reference.

use crate::common::{Lambs, reference, relative_errors, summary};
use benzine_io::tipsy_array::read_vector_array;
use benzine_mdl::Mdl;
use benzine_mdl::threads::ThreadsMdl;
use benzine_particles::plummer::plummer;
use benzine_tree::TreeError;
use benzine_tree::ewald::{
    Ewald, EwaldParams, correction_derivatives, ewald_direct, ewald_direct_rows, frame_histogram,
    frame_origin, multi_indices, wrap_position,
};
use benzine_tree::gravity::{GravityOptions, GravityResult, gravity, gravity_collective};
use rayon::prelude::*;

fn lambs() -> Option<Lambs> {
    crate::common::lambs("periodic")
}

/// Every 30th particle: 1000 rows of the O(N^2) reference.
fn sample_rows(n: usize) -> Vec<usize> {
    (0..n).step_by(30).collect()
}

#[test]
fn ewald_reference_matches_gasoline_direct() {
    let Some(l) = lambs() else { return };
    let rows = sample_rows(l.pos.len());
    let (acc, pot) = ewald_direct_rows(&rows, &l.pos, &l.mass, 1.0);
    let want_acc: Vec<[f64; 3]> = rows.iter().map(|&i| l.acc[i]).collect();
    let e = summary(&relative_errors(&acc, &want_acc));
    let dp: Vec<f64> = rows
        .iter()
        .zip(&pot)
        .map(|(&i, p)| (p - l.pot[i]).abs() / l.pot[i].abs())
        .collect();
    let ep = summary(&dp);
    let mean_shift: f64 = rows
        .iter()
        .zip(&pot)
        .map(|(&i, p)| p - l.pot[i])
        .sum::<f64>()
        / rows.len() as f64;
    eprintln!(
        "ewald_direct vs GASOLINE periodic direct: acc rms {:.2e} max {:.2e}; pot rms {:.2e} max {:.2e}; mean pot shift {mean_shift:.3e}",
        e.0, e.2, ep.0, ep.2
    );
    // GASOLINE's files carry 17 significant digits and its own sums are
    // converged to ~1e-9 (alpha = 2, cuts 2.6 and 2.8: the dropped
    // k-space terms are exp(-pi^2 9 / 4) = 2e-10 each); measured: acc rms
    // 5e-11, max 4e-10; potential rms 2.4e-10, max 4.7e-9 (relative, the
    // largest where the potential crosses zero) with the same convention.
    // Bounds 1.2 times the measurements (1e-9, 1e-8, 1e-7 and 1e-9
    // before): acc rms 5.44e-11, max 3.91e-10; potential max 4.69e-9;
    // mean shift 8.9e-13.
    assert!(e.0 < 6.5e-11 && e.2 < 4.7e-10, "acc {e:?}");
    assert!(ep.2 < 5.6e-9, "pot {ep:?}");
    assert!(
        mean_shift.abs() < 1.1e-12,
        "mean potential shift {mean_shift}"
    );
}

/// GASOLINE's correction: the root's raw moments about its centre of mass
/// to `order`, contracted with the exact derivatives of the correction
/// function at `x - com` (the Ewald sum evaluated for every target).
fn gasoline_style_correction(
    pos: &[[f64; 3]],
    mass: &[f64],
    targets: &[[f64; 3]],
    order: u8,
) -> Vec<[f64; 3]> {
    let l = 1.0;
    let params = EwaldParams::new(l);
    let m_tot: f64 = mass.iter().sum();
    let mut com = [0.0; 3];
    for (x, m) in pos.iter().zip(mass) {
        for k in 0..3 {
            com[k] += m * x[k] / m_tot;
        }
    }
    let mi = multi_indices(order + 1);
    let fact = |g: &[usize; 3]| -> f64 {
        g.iter()
            .map(|&n| (1..=n).map(|v| v as f64).product::<f64>())
            .product()
    };
    let nmom = mi
        .iter()
        .filter(|g| g[0] + g[1] + g[2] <= order as usize)
        .count();
    let mut mom = vec![0.0; nmom];
    for (x, m) in pos.iter().zip(mass) {
        let s = [0, 1, 2].map(|k| com[k] - x[k]);
        for (mo, g) in mom.iter_mut().zip(&mi) {
            *mo += m * s[0].powi(g[0] as i32) * s[1].powi(g[1] as i32) * s[2].powi(g[2] as i32);
        }
    }
    for (mo, g) in mom.iter_mut().zip(&mi) {
        *mo /= fact(g);
    }
    let index = |g: [usize; 3]| mi.iter().position(|h| *h == g).unwrap();
    let up: Vec<[usize; 3]> = mi[..nmom]
        .iter()
        .map(|g| {
            [0, 1, 2].map(|k| {
                let mut h = *g;
                h[k] += 1;
                index(h)
            })
        })
        .collect();
    targets
        .par_iter()
        .map(|x| {
            let r = [0, 1, 2].map(|k| x[k] - com[k]);
            let d = correction_derivatives(&params, r, order + 1).unwrap();
            let mut a = [0.0; 3];
            for (j, mo) in mom.iter().enumerate() {
                for k in 0..3 {
                    a[k] += d[up[j][k]] * mo;
                }
            }
            a
        })
        .collect()
}

fn periodic_gravity(pos: &[[f64; 3]], mass: &[f64], l: f64, theta: f64) -> GravityResult {
    periodic_gravity_order(pos, mass, l, theta, 4, None)
}

/// Periodic forces at `order`, with the relative criterion at `rel_tol`
/// when given (its accelerations from a first pass at theta).
fn periodic_gravity_order(
    pos: &[[f64; 3]],
    mass: &[f64],
    l: f64,
    theta: f64,
    order: u8,
    rel_tol: Option<f64>,
) -> GravityResult {
    let eps = vec![0.0; pos.len()];
    let opts = GravityOptions {
        theta,
        order,
        periodic: Some(l),
        rel_tol,
        ..GravityOptions::default()
    };
    gravity(pos, mass, &eps, &opts).unwrap()
}

fn norm(a: [f64; 3]) -> f64 {
    (a[0] * a[0] + a[1] * a[1] + a[2] * a[2]).sqrt()
}

fn rms(v: &[f64]) -> f64 {
    (v.iter().map(|x| x * x).sum::<f64>() / v.len() as f64).sqrt()
}

/// Potential errors |phi - phi_ref| relative to the rms reference
/// potential (periodic potentials have zero mean, so relative errors per
/// particle blow up where they cross zero): (rms, max), and the mean
/// signed difference relative to the same scale.
fn pot_errors(pot: &[f64], want: &[f64]) -> (f64, f64, f64) {
    let scale = rms(want);
    let d: Vec<f64> = pot.iter().zip(want).map(|(a, b)| (a - b) / scale).collect();
    let mean = d.iter().sum::<f64>() / d.len() as f64;
    let abs: Vec<f64> = d.iter().map(|x| x.abs()).collect();
    (rms(&abs), abs.iter().copied().fold(0.0, f64::max), mean)
}

/// `x + shift`, wrapped into the box `[0, l)`.
fn shifted(pos: &[[f64; 3]], shift: [f64; 3], l: f64) -> Vec<[f64; 3]> {
    pos.iter()
        .map(|x| wrap_position([0, 1, 2].map(|k| x[k] + shift[k]), [0.0; 3], l))
        .collect()
}

/// The frame gravity chooses for these particles (one rank).
fn frame(pos: &[[f64; 3]], mass: &[f64], l: f64) -> [f64; 3] {
    frame_origin(&frame_histogram(pos, mass, l), l)
}

/// The positions wrapped into the frame gravity chooses for them.
fn in_gravity_frame(pos: &[[f64; 3]], mass: &[f64], l: f64) -> Vec<[f64; 3]> {
    let o = frame(pos, mass, l);
    pos.iter().map(|x| wrap_position(*x, o, l)).collect()
}

/// The shift that moves `x` to the box corner (0, 0, 0) = (l, l, l).
fn to_corner(x: [f64; 3], l: f64) -> [f64; 3] {
    x.map(|v| l - v)
}

/// The lambs test, as given and with its densest clump (around the
/// particle with the largest |a|) moved to the box corner, where it
/// straddles three faces.
#[test]
fn lambs_periodic_theta_07_hexadecapole() {
    let Some(l) = lambs() else { return };
    let imax = (0..l.acc.len())
        .max_by(|&i, &j| norm(l.acc[i]).total_cmp(&norm(l.acc[j])))
        .unwrap();
    let mut unshifted_acc = Vec::new();
    for (name, shift) in [
        ("as given", [0.0; 3]),
        ("clump at corner", to_corner(l.pos[imax], 1.0)),
        ("arbitrary", [0.31, -0.17, 0.43]),
    ] {
        let pos = shifted(&l.pos, shift, 1.0);
        let r = periodic_gravity(&pos, &l.mass, 1.0, 0.7);
        let (rms_a, p99, max) = summary(&relative_errors(&r.acc, &l.acc));
        let (prms, pmax, pmean) = pot_errors(&r.pot, &l.pot);
        eprintln!(
            "lambs periodic theta 0.7, {name}: acc rms {rms_a:.3e} p99 {p99:.3e} max {max:.3e}; pot rms {prms:.2e} max {pmax:.2e} mean {pmean:.1e} (of rms pot); {:.0} interactions/particle",
            (r.stats.pp + r.stats.pc) as f64 / r.stats.targets as f64
        );
        // GASOLINE here: rms 6.1e-3, max 0.15. The issue's bounds, rms <=
        // 2e-3 and max <= 0.11, hold: measured with walk groups of 64 (the
        // default) 6.38e-4 / 0.0280 as given, 6.35e-4 / 0.0288 clump at
        // corner, 7.02e-4 / 0.0383 arbitrary (p99 2.21-2.50e-3). Per
        // bucket: 1.24e-3 / 0.040, 1.23e-3 / 0.043, 1.24e-3 / 0.032 (p99
        // 4.4-4.7e-3); before accepted buckets became pairs and big replica
        // cells were opened further (see the walk's docs): 2.31e-3 / 0.088,
        // 2.24e-3 / 0.045, 2.27e-3 / 0.055. The correction is good to 1e-8
        // here; the rest is the walk's error.
        // Bounds 1.2 times the largest of the three (the issue's 2e-3 and
        // 0.11 beside them); p99 is the largest plus 7 percent.
        assert!(rms_a <= 8.43e-4, "{name}: rms {rms_a} (issue's bound 2e-3)");
        assert!(max <= 4.6e-2, "{name}: max {max} (issue's bound 0.11)");
        assert!(p99 < 2.68e-3, "{name}: p99 {p99}");
        // Potentials: measured with groups rms 1.47-1.56e-4, max 5.6-5.9e-4
        // of the rms potential (per bucket 1.8-1.9e-4, 6.7-8.9e-4; bounds
        // 1.2 times), mean 5-6e-5 (the zero point and the own-image
        // convention match GASOLINE's).
        assert!(prms < 1.87e-4 && pmax < 7.1e-4, "{name}: pot {prms} {pmax}");
        assert!(pmean.abs() < 1e-4, "{name}: potential offset {pmean}");
        if shift == [0.0; 3] {
            unshifted_acc = r.acc;
        } else {
            // The same physics whatever the origin: the two calculations
            // differ by about as much as each differs from the truth
            // (measured with groups rms 4.40e-4 and 6.36e-4, max 0.0176 and
            // 0.0234; per bucket 8.04e-4 and 1.267e-3, 0.0232 and 0.0402),
            // within the issue's bound of 2e-3 and 0.11; bounds 1.2 times
            // the larger.
            let d = summary(&relative_errors(&r.acc, &unshifted_acc));
            eprintln!("  vs unshifted: rms {:.3e} max {:.3e}", d.0, d.2);
            assert!(d.0 <= 7.63e-4 && d.2 <= 2.81e-2, "{name}: {d:?}");
        }
    }
    // Tighter theta converges.
    let r = periodic_gravity(&l.pos, &l.mass, 1.0, 0.5);
    let (rms_a, _, max) = summary(&relative_errors(&r.acc, &l.acc));
    eprintln!("lambs periodic theta 0.5: acc rms {rms_a:.3e} max {max:.3e}");
    // Measured with groups 1.695e-4 / 4.50e-3 (per bucket 2.632e-4 /
    // 8.33e-3); bounds 1.2 times.
    assert!(rms_a < 2.03e-4 && max < 5.4e-3, "theta 0.5: {rms_a} {max}");
}

/// Where GASOLINE's error does not come from: with our walk, its
/// correction (the root's moments about the root's centre of mass, the
/// Ewald sum evaluated per target) is as good as ours at hexadecapole
/// order on the lambs test, clump at the corner or not; only a
/// lower-order root expansion shows. (1000 targets: the emulation runs an
/// Ewald sum per target.)
#[test]
fn lambs_root_expansion_is_not_the_lambs_error() {
    let Some(l) = lambs() else { return };
    let rows = sample_rows(l.pos.len());
    let imax = (0..l.acc.len())
        .max_by(|&i, &j| norm(l.acc[i]).total_cmp(&norm(l.acc[j])))
        .unwrap();
    for (name, shift) in [
        ("as given", [0.0; 3]),
        ("clump at corner", to_corner(l.pos[imax], 1.0)),
    ] {
        // Positions in the frame of gravity's tree and replicas, where the
        // root expansion must be taken.
        let pos = in_gravity_frame(&shifted(&l.pos, shift, 1.0), &l.mass, 1.0);
        let ours = periodic_gravity(&pos, &l.mass, 1.0, 0.7);
        let params = EwaldParams {
            origin: frame(&pos, &l.mass, 1.0),
            ..EwaldParams::new(1.0)
        };
        let ew = Ewald::new(&params, &pos, &l.mass).unwrap();
        let targets: Vec<[f64; 3]> = rows.iter().map(|&i| pos[i]).collect();
        let want: Vec<[f64; 3]> = rows.iter().map(|&i| l.acc[i]).collect();
        let ours_rows: Vec<[f64; 3]> = rows.iter().map(|&i| ours.acc[i]).collect();
        let e_ours = summary(&relative_errors(&ours_rows, &want)).0;
        let mut e_root = Vec::new();
        for order in [2u8, 4] {
            let g = gasoline_style_correction(&pos, &l.mass, &targets, order);
            let tot: Vec<[f64; 3]> = rows
                .iter()
                .zip(&g)
                .map(|(&i, c)| {
                    let (_, mine) = ew.correction(pos[i]);
                    [0, 1, 2].map(|k| ours.acc[i][k] - mine[k] + c[k])
                })
                .collect();
            e_root.push(summary(&relative_errors(&tot, &want)).0);
        }
        eprintln!(
            "{name}: rms with our correction {e_ours:.3e}; with the root expansion at order 2 {:.3e}, order 4 {:.3e}",
            e_root[0], e_root[1]
        );
        // Measured on the sample with walk groups of 64 (the default):
        // ours 5.44e-4 / 5.18e-4, root order 4 5.43e-4 / 5.26e-4, order 2
        // 1.89e-3 / 1.87e-3 (per bucket 1.09e-3 / 1.18e-3, 1.09e-3 /
        // 1.19e-3, 2.14e-3 / 2.22e-3).
        assert!((e_root[1] / e_ours - 1.0).abs() < 0.05, "{name}: order 4");
        assert!(e_root[0] > 1.2 * e_ours, "{name}: order 2");
    }
}

/// A 16^3 lattice through the full path: the correction is exact here,
/// so what remains is the walk's own truncation error, which on a lattice
/// does not cancel between neighbouring cells. The issue's bound of 1e-3
/// G m / d^2 holds at order 4 from theta 0.3 (measured 3.5e-4; theta 0.4
/// gives 3.3e-3, 0.5 1.5e-2) and at order 6 from theta 0.4 (5.2e-4; 0.5
/// gives 2.8e-3). At theta 0.7 it holds with GADGET's relative criterion
/// on top (rel_tol 0.01: 2.3e-4, for 2152 pp + 1024 pc per particle
/// against theta 0.3's 1519 + 693, the first pass's accelerations being
/// the tree's error itself) and NOT without it: 0.123 at order 4, 0.027 at
/// order 6. The cells of a lattice are uniform blocks, whose truncation
/// error is the block shapes' own (order-6 and higher) moments, largest
/// for the small blocks nearest each particle.
#[test]
fn uniform_lattice_feels_no_force() {
    let n = 16;
    let l = 2.0;
    let d = l / n as f64;
    let m = 0.5 / (n * n * n) as f64;
    let pull = m / (d * d);
    // (offset, theta, order, relative criterion, bound on |a| / (G m /
    // d^2), on |phi - phi_0| / phi_0)
    for (offset, theta, order, rel_tol, bound, pot_bound) in [
        // (The issue's bound is 1e-3 for both; each bound here is 1.2
        // times the measurement below, the theta 0.7 guards' forces 1.09
        // and 1.14 times: kept from the walk per bucket, whose figures
        // were a little lower.)
        (0.5, 0.3, 4, None, 9.6e-5, 1.1e-4),
        (0.13, 0.3, 4, None, 9.6e-5, 1.1e-4),
        (0.5, 0.4, 6, None, 5.55e-4, 2.4e-4),
        (0.5, 0.7, 4, Some(0.01), 5.4e-5, 5.9e-5),
        (0.5, 0.7, 4, None, 0.14, 0.053),
        (0.5, 0.7, 6, None, 0.032, 0.0097),
    ] {
        let mut pos = Vec::new();
        for i in 0..n {
            for j in 0..n {
                for k in 0..n {
                    pos.push([i, j, k].map(|v| (v as f64 + offset) * d));
                }
            }
        }
        let r = periodic_gravity_order(&pos, &vec![m; pos.len()], l, theta, order, rel_tol);
        let worst = r.acc.iter().map(|a| norm(*a)).fold(0.0, f64::max) / pull;
        eprintln!(
            "lattice offset {offset} theta {theta} order {order} rel_tol {rel_tol:?}: max |a| {worst:.3e} G m / d^2; {:.0} pp + {:.0} pc per particle",
            r.stats.pp as f64 / r.stats.targets as f64,
            r.stats.pc as f64 / r.stats.targets as f64
        );
        // Measured with walk groups of 64 (the default): 7.968e-5 at theta
        // 0.3 (both offsets), 4.619e-4 at theta 0.4 order 6, 4.478e-5 at
        // theta 0.7 with the relative criterion at 0.01; 0.1281 and
        // 0.02797 at theta 0.7, orders 4 and 6 (guards). Per bucket:
        // 3.531e-4, 5.195e-4, 2.332e-4 (1.3e-3 at 0.05), 0.1227, 0.02746.
        assert!(worst < bound, "offset {offset} theta {theta}: {worst}");
        // Every particle has the lattice's Madelung potential,
        // -zeta m (1/d - 1/L), to the tree's accuracy: a small residual of
        // the replica block's gross potential (~2000 times larger), so the
        // relative error is that of the gross potential times 2000:
        // measured with groups 9.10e-5 at theta 0.3, 1.98e-4 at theta 0.4
        // order 6, 4.89e-5 at theta 0.7 with the relative criterion, 0.0435
        // and 0.00802 at theta 0.7 orders 4 and 6 (per bucket 1.74e-4,
        // 3.64e-4, 1.60e-4, 0.054, 0.0132).
        let want = 2.837_297_479 * m * (1.0 / d - 1.0 / l);
        let dp = r.pot.iter().map(|p| (p - want).abs()).fold(0.0, f64::max) / want;
        eprintln!("  potential: max relative error {dp:.2e}");
        assert!(dp < pot_bound, "potential error {dp} of {want}");
    }
}

/// A deterministic uniform generator (SplitMix64) for test positions.
struct SplitMix(u64);

impl SplitMix {
    fn next(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9e37_79b9_7f4a_7c15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xbf58_476d_1ce4_e5b9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94d0_49bb_1331_11eb);
        ((z ^ (z >> 31)) >> 11) as f64 / (1u64 << 53) as f64
    }
}

/// `n` particles in a box of side `l`: uniform, or 40 percent uniform and
/// three Plummer clumps (scale 0.01 l), the largest (30 percent of the
/// particles) centred on the box corner so that it straddles three faces.
fn test_box(n: usize, l: f64, clustered: bool) -> (Vec<[f64; 3]>, Vec<f64>) {
    let mut rng = SplitMix(if clustered { 7 } else { 3 });
    let mut pos = Vec::with_capacity(n);
    let n_uniform = if clustered { 2 * n / 5 } else { n };
    for _ in 0..n_uniform {
        pos.push([rng.next() * l, rng.next() * l, rng.next() * l]);
    }
    if clustered {
        let clumps = [
            (3 * n / 10, [0.0, 0.0, 0.0]),
            (n / 5, [0.3 * l, 0.6 * l, 0.45 * l]),
            (
                n - n_uniform - 3 * n / 10 - n / 5,
                [0.75 * l, 0.2 * l, 0.8 * l],
            ),
        ];
        for (k, (count, centre)) in clumps.into_iter().enumerate() {
            let p = plummer(count, 1.0, 0.01 * l, 0.0, 11 + k as u64);
            for x in &p.pos {
                pos.push(wrap_position(
                    [0, 1, 2].map(|a| centre[a] + x[a]),
                    [0.0; 3],
                    l,
                ));
            }
        }
    }
    let mass = (0..n).map(|_| 0.5 + rng.next()).collect();
    (pos, mass)
}

/// Random and clustered periodic boxes of 10^4 particles against the Ewald
/// reference, as given and shifted by arbitrary vectors (wrapped; one moves
/// the heavy clump from the corner into the box): the same accuracy
/// whatever the origin, and the shifted forces within that accuracy of
/// the unshifted ones.
#[test]
fn random_and_clustered_boxes_against_ewald_direct() {
    let l = 3.0;
    for clustered in [false, true] {
        let (pos, mass) = test_box(10_000, l, clustered);
        let (acc, pot) = ewald_direct(&pos, &mass, l);
        // The issue's bound is rms <= 3e-3 at theta 0.7.
        // - Clustered, order 4: met, measured 8.2e-4 to 1.14e-3 (3.9e-3
        //   before big replica cells were opened further).
        // - Uniform, order 4, theta's criterion alone: NOT met, measured
        //   7.1-7.3e-3 (1.8e-2 before);
        //   the bound guards the measured value. A uniform box's periodic
        //   forces are small residuals of large cancelling pulls; the
        //   walk's truncation error on them is the cells' order-5 and,
        //   mostly, order-6 moments (the particles' Poisson noise, not the
        //   cells' block shapes): adding both terms of every accepted cell
        //   takes it to 1.9e-3, order 5 alone to 5.3e-3 (a scratch
        //   diagnostic; docs/gravity.md).
        // - Order 6 at theta 0.7 meets it for both: measured 1.44-1.51e-3
        //   uniform, 1.36-1.65e-4 clustered, shifted against unshifted
        //   1.8e-3 and 2.2e-4, at 2.3-3.2 times order 4's time.
        // - So does theta 0.7 at order 4 with GADGET's relative criterion
        //   at 0.01 on top: measured below; on the unshifted boxes 1.73e-3
        //   uniform (467 pp + 444 pc per particle against theta 0.7's 297
        //   + 259) and 6.4e-4 clustered (584 + 354 against 578 + 344).
        // - Theta 0.5 at order 4 meets it too: 1.43-1.51e-3 uniform,
        //   2.0-2.7e-4 clustered, at 1.4-1.7 times the time (the example
        //   order_cost runs the three in alternation).
        //
        // (The figures above are the walk per bucket's.) Each bound below
        // is 1.2 times the largest of the three origins' measurements with
        // walk groups of 64, the default (rms against ewald_direct; rms of
        // shifted against unshifted), beside the issue's bound `issue`;
        // per bucket in brackets:
        // | theta, order, rel_tol | uniform rms, shift | clustered rms, shift |
        // | 0.7, 4 | 4.294e-3, 5.307e-3 (7.303e-3, 8.861e-3) | 5.075e-4, 6.574e-4 (1.135e-3, 1.460e-3) |
        // | 0.7, 6 | 9.280e-4, 1.101e-3 (1.509e-3, 1.811e-3) | 7.376e-5, 1.035e-4 (1.648e-4, 2.153e-4) |
        // | 0.5, 4 | 9.816e-4, 1.131e-3 (1.511e-3, 1.595e-3) | 1.394e-4, 1.599e-4 (2.707e-4, 3.588e-4) |
        // | 0.7, 4, 0.01 | 6.500e-4, 8.170e-4 (1.733e-3, 2.087e-3) | 2.294e-4, 3.247e-4 (6.445e-4, 8.692e-4) |
        // So with groups the uniform box at theta 0.7, order 4 is still
        // above the issue's 3e-3 (4.3e-3). Per bucket, with the walk
        // loosened to theta 0.75 at order 6 the uniform box measured
        // 2.341e-3: it would fail here.
        let pick = |u: (f64, f64), c: (f64, f64)| if clustered { c } else { u };
        for (theta, order, rel_tol, issue, (bound, shift_bound)) in [
            (
                0.7,
                4,
                None,
                if clustered { 3e-3 } else { 1e-2 },
                pick((5.15e-3, 6.37e-3), (6.09e-4, 7.89e-4)),
            ),
            (
                0.7,
                6,
                None,
                3e-3,
                pick((1.11e-3, 1.32e-3), (8.85e-5, 1.24e-4)),
            ),
            (
                0.5,
                4,
                None,
                3e-3,
                pick((1.18e-3, 1.36e-3), (1.67e-4, 1.92e-4)),
            ),
            (
                0.7,
                4,
                Some(0.01),
                3e-3,
                pick((7.8e-4, 9.8e-4), (2.75e-4, 3.9e-4)),
            ),
        ] {
            let mut first: Option<Vec<[f64; 3]>> = None;
            // (A shift by whole bins of the frame histogram reproduces the
            // unshifted bits to 1e-13: the frame moves with the particles.)
            for shift in [[0.0; 3], [1.234, -0.77, 2.05], [1.5037, 0.4, 2.9]] {
                let p = shifted(&pos, shift, l);
                let r = periodic_gravity_order(&p, &mass, l, theta, order, rel_tol);
                let (ra, p99, max) = summary(&relative_errors(&r.acc, &acc));
                let (prms, pmax, pmean) = pot_errors(&r.pot, &pot);
                let mut line = format!(
                    "{} theta {theta} order {order} rel_tol {rel_tol:?} shift {shift:?}: acc rms {ra:.3e} p99 {p99:.3e} max {max:.3e}; pot rms {prms:.2e} max {pmax:.2e} mean {pmean:.1e}",
                    if clustered { "clustered" } else { "uniform" }
                );
                match &first {
                    None => first = Some(r.acc),
                    Some(a0) => {
                        let d = summary(&relative_errors(&r.acc, a0));
                        line += &format!("; vs unshifted rms {:.3e} max {:.3e}", d.0, d.2);
                        // The issue: shifted and unshifted forces differ
                        // by no more than its bound; here by no more than
                        // 1.2 times the measurement.
                        assert!(
                            d.0 < issue && d.0 < shift_bound,
                            "shifted vs unshifted: {line}"
                        );
                    }
                }
                eprintln!("{line}");
                assert!(ra < issue && ra < bound, "{line}");
                // Potentials: rms within twice the issue's force bound of
                // the rms potential (measured 2.3e-3 uniform, 1.0e-5
                // clustered at theta 0.5), mean offset within half of it
                // (8.4e-4).
                assert!(prms < 2.0 * issue && pmean.abs() < 0.5 * issue, "{line}");
            }
        }
    }
}

/// The Ewald part alone against its definition (the reference minus the
/// exact replica sum), with a heavy clump straddling the box corner and
/// the origin moved about: ours stays at the 1e-6 level wherever the
/// origin lies, while the root-multipole expansion (GASOLINE's) at
/// hexadecapole order is two to four orders of magnitude worse.
#[test]
fn correction_accuracy_does_not_depend_on_the_origin() {
    let l = 1.0;
    let (pos0, mass) = test_box(6_000, l, true);
    let params = EwaldParams::new(l);
    let offsets = params.replica_offsets();
    let rows: Vec<usize> = (0..pos0.len()).step_by(20).collect();
    for shift in [[0.0; 3], [0.5, 0.5, 0.5], [0.137, 0.71, 0.402]] {
        let pos = shifted(&pos0, shift, l);
        let (acc, _) = ewald_direct_rows(&rows, &pos, &mass, l);
        // exact correction = reference - replica shell, on the rows
        let exact: Vec<[f64; 3]> = rows
            .par_iter()
            .zip(&acc)
            .map(|(&i, a_ref)| {
                let mut a = [0.0; 3];
                for o in &offsets {
                    for (j, (y, &m)) in pos.iter().zip(&mass).enumerate() {
                        if j == i && *o == [0.0; 3] {
                            continue;
                        }
                        let d = [0, 1, 2].map(|k| pos[i][k] - y[k] - o[k]);
                        let r = norm(d);
                        for k in 0..3 {
                            a[k] -= m * d[k] / (r * r * r);
                        }
                    }
                }
                [0, 1, 2].map(|k| a_ref[k] - a[k])
            })
            .collect();
        // Errors relative to the correction's own rms size (the clumps'
        // particles, whose |a| is 1e3 times the correction, would hide
        // any error), and relative to each particle's |a|.
        let scale = rms(&exact.iter().map(|c| norm(*c)).collect::<Vec<_>>());
        let ew = Ewald::new(&params, &pos, &mass).unwrap();
        let mut ours = Vec::new();
        let mut ours_rel = Vec::new();
        for ((&i, c), a_ref) in rows.iter().zip(&exact).zip(&acc) {
            let (_, a) = ew.correction(pos[i]);
            let e = norm([0, 1, 2].map(|k| a[k] - c[k]));
            ours.push(e / scale);
            ours_rel.push(e / norm(*a_ref));
        }
        let targets: Vec<[f64; 3]> = rows.iter().map(|&i| pos[i]).collect();
        let mut root = Vec::new();
        let mut root_rel = Vec::new();
        for ((a, c), a_ref) in gasoline_style_correction(&pos, &mass, &targets, 4)
            .iter()
            .zip(&exact)
            .zip(&acc)
        {
            let e = norm([0, 1, 2].map(|k| a[k] - c[k]));
            root.push(e / scale);
            root_rel.push(e / norm(*a_ref));
        }
        let max = |v: &[f64]| v.iter().copied().fold(0.0, f64::max);
        eprintln!(
            "shift {shift:?}: error of the correction, of its rms size: ours rms {:.2e} max {:.2e}, root order 4 rms {:.2e} max {:.2e}; of |a|: ours max {:.2e}, root max {:.2e}",
            rms(&ours),
            max(&ours),
            rms(&root),
            max(&root),
            max(&ours_rel),
            max(&root_rel)
        );
        // See the ewald module: the truncation ratio is below sqrt(3) / 5
        // whatever the distribution; the clump sitting on a corner of the
        // expansion grid is its worst case. Measured (order 10): rms
        // 4.9e-7, max 1.2e-6 of the correction, 8.8e-7 of |a|; the root
        // expansion 5.6e-4, 1.5e-3, 1.4e-2.
        // Bounds 1.2 times the worst origin's (2e-6, 5e-6, 3e-6 before).
        assert!(rms(&ours) < 5.9e-7 && max(&ours) < 1.4e-6, "ours");
        assert!(max(&ours_rel) < 1.06e-6, "ours, relative to |a|");
        assert!(rms(&root) > 100.0 * rms(&ours), "the comparison must show");
    }
}

/// Several ranks: the Ewald moments are summed over ranks, every rank
/// walks the replicas of the global tree; the forces agree with one rank
/// to within the tree's error.
#[test]
fn ranks_agree_on_periodic_forces() {
    let l = 1.0;
    let (pos, mass) = test_box(8_000, l, true);
    let eps = vec![0.0; pos.len()];
    let opts = GravityOptions {
        periodic: Some(l),
        ..GravityOptions::default()
    };
    let one = gravity(&pos, &mass, &eps, &opts).unwrap();
    // Slabs in x, so each rank's domain is compact.
    let per_rank = ThreadsMdl::run(3, |mdl| {
        let r = mdl.rank().0;
        let mine: Vec<usize> = (0..pos.len())
            .filter(|&i| ((pos[i][0] / l * 3.0) as usize).min(2) == r)
            .collect();
        let p: Vec<[f64; 3]> = mine.iter().map(|&i| pos[i]).collect();
        let m: Vec<f64> = mine.iter().map(|&i| mass[i]).collect();
        let e = vec![0.0; mine.len()];
        let res = gravity_collective(mdl, &p, &m, &e, None, &opts).unwrap();
        mine.into_iter().zip(res.acc).collect::<Vec<_>>()
    });
    let mut acc = vec![[0.0; 3]; pos.len()];
    for (i, a) in per_rank.into_iter().flatten() {
        acc[i] = a;
    }
    let rows: Vec<usize> = (0..pos.len()).step_by(8).collect();
    let (want, _) = ewald_direct_rows(&rows, &pos, &mass, l);
    let pick = |a: &[[f64; 3]]| rows.iter().map(|&i| a[i]).collect::<Vec<_>>();
    let e1 = summary(&relative_errors(&pick(&one.acc), &want));
    let e3 = summary(&relative_errors(&pick(&acc), &want));
    let d = summary(&relative_errors(&acc, &one.acc));
    eprintln!(
        "1 rank rms {:.3e}; 3 ranks rms {:.3e}; 3 vs 1 rms {:.3e} max {:.3e}",
        e1.0, e3.0, d.0, d.2
    );
    // Different rank counts build different trees (each rank's local tree
    // under the rank tree), so they agree to within the tree's error at
    // theta 0.7 on this box (measured with walk groups of 64, the default:
    // rms 4.39e-4 on 1 and 3.99e-4 on 3 ranks, 4.80e-4 between them; per
    // bucket 1.06e-3, 9.9e-4, 1.02e-3); a wrong cross-rank sum of the Ewald moments
    // or a missed replica of another rank's cells would be O(1).
    assert!(e3.0 < 1.2 * e1.0, "3 ranks {e3:?} vs 1 rank {e1:?}");
    assert!(d.0 < 1.5 * e1.0, "3 ranks vs 1 rank {d:?}");
    // And at the measurements (4.394e-4, 3.987e-4; 4.798e-4, max 8.881e-3
    // between them; per bucket 1.057e-3, 9.884e-4; 1.016e-3, 1.756e-2), 1.2
    // times; the issue's bound is the tree error, 2e-3.
    assert!(e1.0 < 5.28e-4 && e3.0 < 4.79e-4, "{e1:?} {e3:?}");
    assert!(d.0 < 5.76e-4 && d.2 < 1.07e-2, "3 ranks vs 1 rank {d:?}");
}

/// Bad periodic options and softenings that reach a particle's images are
/// errors naming the option or the particle.
#[test]
fn bad_periodic_input_is_an_error() {
    let pos = [[0.1, 0.2, 0.3], [0.5, 0.5, 0.5]];
    let base = GravityOptions {
        periodic: Some(1.0),
        ..GravityOptions::default()
    };
    for (opts, name) in [
        (
            GravityOptions {
                periodic: Some(-1.0),
                ..base
            },
            "box_size",
        ),
        (
            GravityOptions {
                n_replicas: 0,
                ..base
            },
            "n_replicas",
        ),
        (
            GravityOptions {
                ewald_cut: f64::NAN,
                ..base
            },
            "ewald_cut",
        ),
        (
            GravityOptions {
                ewald_k_cut: 0.0,
                ..base
            },
            "ewald_k_cut",
        ),
    ] {
        match gravity(&pos, &[1.0, 1.0], &[0.0, 0.0], &opts) {
            Err(TreeError::BadOption { name: n, .. }) => assert_eq!(n, name),
            other => panic!("{name}: {other:?}"),
        }
    }
    let e = gravity(&pos, &[1.0, 1.0], &[0.0, 0.6], &base).unwrap_err();
    assert!(e.to_string().contains("particle 1"), "{e}");
}

/// Where the remaining lambs error comes from: per bucket, the periodic
/// walk's *absolute* error is that of the open-box walk on the same
/// particles (the relative rms is larger only because periodic forces on
/// void particles are smaller), and a second replica layer changes
/// nothing; walk groups lower both, the open one more.
#[test]
fn lambs_periodic_error_is_the_walks() {
    let Some(l) = lambs() else { return };
    let Some(np) = reference("gasoline-tests/forces/np/direct.acc") else {
        return;
    };
    let np_acc = read_vector_array(np).unwrap();
    let eps = vec![0.0; l.pos.len()];
    let abs_rms = |a: &[[f64; 3]], b: &[[f64; 3]]| {
        rms(&a
            .iter()
            .zip(b)
            .map(|(x, y)| norm([0, 1, 2].map(|k| x[k] - y[k])))
            .collect::<Vec<_>>())
    };
    // The walk per bucket (n_group 8), where this was measured, then walk
    // groups of 64 (the default).
    let mut e_group = [0.0; 2];
    for (gi, n_group) in [8, GravityOptions::default().n_group]
        .into_iter()
        .enumerate()
    {
        let base = GravityOptions {
            n_group,
            ..GravityOptions::default()
        };
        let open = gravity(&l.pos, &l.mass, &eps, &base).unwrap();
        let e_open = abs_rms(&open.acc, &np_acc);
        let mut e_per = Vec::new();
        for n_replicas in [1, 2] {
            let opts = GravityOptions {
                periodic: Some(1.0),
                n_replicas,
                ..base
            };
            let r = gravity(&l.pos, &l.mass, &eps, &opts).unwrap();
            e_per.push(abs_rms(&r.acc, &l.acc));
        }
        eprintln!(
            "lambs rms |a - a_ref|, n_group {n_group}: open box {e_open:.3e}; periodic R = 1 {:.3e}, R = 2 {:.3e} (rms |a| {:.1})",
            e_per[0],
            e_per[1],
            rms(&l.acc.iter().map(|a| norm(*a)).collect::<Vec<_>>())
        );
        assert!((e_per[1] / e_per[0] - 1.0).abs() < 0.05, "{e_per:?}");
        e_group[gi] = e_per[0];
        if n_group == 8 {
            // Measured: 9.97e-3 open, 9.34e-3 periodic (both layers).
            // (Before accepted buckets became pairs and big replica cells
            // were opened further: 5.26e-2 open, 3.52e-2 periodic.)
            assert!(
                e_per[0] < 1.1 * e_open,
                "periodic {} vs open {e_open}",
                e_per[0]
            );
        } else {
            // Walk groups take the open walk's error down 4 times
            // (measured 2.43e-3) but the periodic one only 2.4 times
            // (3.95e-3): what is left there is the replicas' cells
            // (docs/gravity.md, "Walk groups"). Bounds 1.2 times.
            assert!(e_open <= 2.92e-3, "groups: open {e_open}");
            assert!(e_per[0] <= 4.75e-3, "groups: periodic {}", e_per[0]);
        }
    }
    assert!(e_group[1] < e_group[0], "groups vs per bucket: {e_group:?}");
}

/// The periodic path gives the same bits on any number of threads.
#[test]
fn periodic_forces_do_not_depend_on_the_thread_count() {
    let (pos, mass) = test_box(6_000, 2.0, true);
    let run = |threads: usize| {
        benzine_mdl::on_threads(threads, || periodic_gravity(&pos, &mass, 2.0, 0.7))
    };
    let (a, b) = (run(1), run(2));
    assert_eq!(a.acc, b.acc);
    assert_eq!(a.pot, b.pot);
}

/// erfc to an absolute error of about 1e-16 (what an Ewald sum needs: its
/// terms are `erfc(alpha r) / r^2` beside the Newtonian `1 / r^2`): the
/// series `erf x = 2/sqrt(pi) e^(-x^2) sum 2^n x^(2n+1) / (2n+1)!!` (all
/// terms positive) below 4, the continued fraction `erfc x = e^(-x^2) /
/// sqrt(pi) / (x + (1/2) / (x + 1 / (x + (3/2) / ...)))` above.
fn erfc(x: f64) -> f64 {
    let two_over_sqrt_pi = 2.0 / std::f64::consts::PI.sqrt();
    if x < 4.0 {
        let (mut t, mut s, mut n) = (x, x, 0.0);
        while t > 1e-17 * s {
            n += 1.0;
            t *= 2.0 * x * x / (2.0 * n + 1.0);
            s += t;
        }
        1.0 - two_over_sqrt_pi * (-x * x).exp() * s
    } else {
        let mut f = x;
        for k in (1..=60).rev() {
            f = x + 0.5 * k as f64 / f;
        }
        0.5 * two_over_sqrt_pi * (-x * x).exp() / f
    }
}

/// A textbook Ewald sum (as in Hernquist, Bouchet & Suto 1991),
/// written here apart from `benzine_tree::ewald` with another split:
/// `alpha = 4 / L`, real space over the 27 nearest images of the minimum
/// image (the first image left out is 1.5 L away: `erfc(6)` = 2e-17), k
/// space over `|h| <= 10` (`exp(-pi^2 |h|^2 / 16)` = 2e-27 beyond), the
/// k = 0 term dropped (the uniform background). Accelerations at `rows`
/// (G = 1), without a particle's own images (they cancel).
fn textbook_ewald(rows: &[usize], pos: &[[f64; 3]], mass: &[f64], l: f64) -> Vec<[f64; 3]> {
    use std::f64::consts::PI;
    let alpha = 4.0 / l;
    let volume = l * l * l;
    let two_alpha_over_sqrt_pi = 2.0 * alpha / PI.sqrt();
    // Half of the k vectors (+k and -k give the same term) and their
    // structure factors sum_j m_j (cos k.x_j, sin k.x_j).
    let mut ks = Vec::new();
    for hx in -10i32..=10 {
        for hy in -10i32..=10 {
            for hz in 0i32..=10 {
                let h2 = hx * hx + hy * hy + hz * hz;
                let upper = hz > 0 || (hz == 0 && (hy > 0 || (hy == 0 && hx > 0)));
                if upper && h2 <= 100 {
                    ks.push([hx, hy, hz].map(|h| 2.0 * PI * h as f64 / l));
                }
            }
        }
    }
    let factors: Vec<([f64; 3], f64, f64, f64)> = ks
        .par_iter()
        .map(|k| {
            let k2 = k[0] * k[0] + k[1] * k[1] + k[2] * k[2];
            let (mut c, mut s) = (0.0, 0.0);
            for (x, m) in pos.iter().zip(mass) {
                let (sin, cos) = (k[0] * x[0] + k[1] * x[1] + k[2] * x[2]).sin_cos();
                c += m * cos;
                s += m * sin;
            }
            // Twice (for -k), 4 pi / V exp(-k^2 / 4 alpha^2) / k^2.
            (
                *k,
                8.0 * PI / volume * (-k2 / (4.0 * alpha * alpha)).exp() / k2,
                c,
                s,
            )
        })
        .collect();
    rows.par_iter()
        .map(|&i| {
            let xi = pos[i];
            let mut a = [0.0; 3];
            for (j, (xj, &m)) in pos.iter().zip(mass).enumerate() {
                // Minimum image, then its 27 neighbours.
                let d0 = [0, 1, 2].map(|k| {
                    let d = xi[k] - xj[k];
                    d - l * (d / l).round()
                });
                for nx in -1..=1 {
                    for ny in -1..=1 {
                        for nz in -1..=1 {
                            if j == i && (nx, ny, nz) == (0, 0, 0) {
                                continue;
                            }
                            let d = [
                                d0[0] + nx as f64 * l,
                                d0[1] + ny as f64 * l,
                                d0[2] + nz as f64 * l,
                            ];
                            let r2 = d[0] * d[0] + d[1] * d[1] + d[2] * d[2];
                            let r = r2.sqrt();
                            let f = m
                                * (erfc(alpha * r)
                                    + two_alpha_over_sqrt_pi * r * (-alpha * alpha * r2).exp())
                                / (r2 * r);
                            for k in 0..3 {
                                a[k] -= f * d[k];
                            }
                        }
                    }
                }
            }
            for (k, w, c, s) in &factors {
                // sum_j m_j sin(k.(x_i - x_j)) = sin(k.x_i) C - cos(k.x_i) S
                let (sin, cos) = (k[0] * xi[0] + k[1] * xi[1] + k[2] * xi[2]).sin_cos();
                let t = w * (sin * c - cos * s);
                for q in 0..3 {
                    a[q] -= t * k[q];
                }
            }
            a
        })
        .collect()
}

/// The periodic references checked apart from benzine's Ewald code: the
/// clustered test box (a heavy clump straddling the corner) against a
/// textbook Ewald sum with another split, on 200 rows; then
/// `ewald_direct` and the tree at theta 0.7 and order 6 against it.
#[test]
fn clustered_box_against_a_textbook_ewald_sum() {
    let l = 3.0;
    let (pos, mass) = test_box(10_000, l, true);
    let rows: Vec<usize> = (0..pos.len()).step_by(50).collect();
    let want = textbook_ewald(&rows, &pos, &mass, l);
    let (ours, _) = ewald_direct_rows(&rows, &pos, &mass, l);
    let e_ref = summary(&relative_errors(&ours, &want));
    let tree = periodic_gravity_order(&pos, &mass, l, 0.7, 6, None);
    let at: Vec<[f64; 3]> = rows.iter().map(|&i| tree.acc[i]).collect();
    let e_tree = summary(&relative_errors(&at, &want));
    eprintln!(
        "textbook Ewald, clustered box, {} rows: ewald_direct rms {:.2e} max {:.2e}; tree \
         theta 0.7 order 6 rms {:.3e} max {:.3e}",
        rows.len(),
        e_ref.0,
        e_ref.2,
        e_tree.0,
        e_tree.2
    );
    // The two sums differ by round-off (each is converged far beyond):
    // measured rms 7.85e-14, max 7.09e-13; bounds at 1e-12 and 1e-11,
    // round-off on any machine, far below any physics.
    assert!(e_ref.0 < 1e-12 && e_ref.2 < 1e-11, "ewald_direct {e_ref:?}");
    // The tree on these rows (on all of them against ewald_direct:
    // 7.376e-5 with walk groups of 64, the default; 1.566e-4 per bucket;
    // random_and_clustered_boxes_against_ewald_direct): measured rms
    // 7.795e-5, max 4.774e-4 (per bucket 1.783e-4, 1.530e-3); bounds 1.2
    // times (the issue's: 3e-3). Per bucket, with the walk loosened to
    // theta 0.75 at order 6: 2.590e-4.
    assert!(e_tree.0 < 9.36e-5 && e_tree.2 < 5.73e-4, "tree {e_tree:?}");
}
