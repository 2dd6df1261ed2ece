//! Turbulent diffusion of metals and heat against the diffusion equation's
//! exact solution.
//!
//! A 6 x 6 x 40 lattice of unit spacing in a periodic box (uniform gas,
//! every particle's neighbourhood the same), a step in `z` of the metal
//! mass fraction (shear form) or of the internal energy (velocity-
//! difference form), and the helical shear flow
//!
//! ```text
//! v = V (sin kz, cos kz, 0),   k = 2 pi / 40
//! ```
//!
//! an exact steady solution of the Euler equations (divergence-free, `(v .
//! grad) v = 0`) whose shear is uniform, `|S| = V k / sqrt 2`, and which
//! moves every `z`-plane rigidly, so it carries nothing across the step.
//! The velocity field and the positions are held fixed (only the diffused
//! scalar is integrated, forward Euler with the particles' own diffusion
//! step), so `D` stays the same through the run and the profile must follow
//! the periodic erf solution of `dA/dt = D d^2A/dz^2` for that `D`:
//!
//! ```text
//! A(z, t) = A_lo + (A_hi - A_lo) sum_n [erf((z - z_1 + n L) / (2 sqrt(D t)))
//!                                      - erf((z - z_2 + n L) / (2 sqrt(D t)))] / 2
//! ```
//!
//! with the step's edges `z_1 = 0` and `z_2 = 20` and `L = 40`.

use benzine_mdl::threads::ThreadsMdl;
use benzine_sph::{DiffusionForm, Expansion, GasInput, Kernel, SphOptions, SphResult, sph_forces};
use benzine_tree::global::{FrameOrigin, GlobalTree, TreeOptions};

const NX: usize = 6;
const NZ: usize = 40;
const LZ: f64 = NZ as f64;
/// The flow's amplitude (code velocity).
const V: f64 = 10.0;

/// erf to about 1e-15 absolute: the series `2/sqrt(pi) e^(-x^2) sum 2^n
/// x^(2n+1) / (2n+1)!!` (positive terms) below 6, 1 beyond (erfc(6) =
/// 2e-17).
fn erf(x: f64) -> f64 {
    if x < 0.0 {
        return -erf(-x);
    }
    if x >= 6.0 {
        return 1.0;
    }
    let (mut t, mut s, mut n) = (x, x, 0.0);
    while t > 1e-17 * s {
        n += 1.0;
        t *= 2.0 * x * x / (2.0 * n + 1.0);
        s += t;
    }
    2.0 / std::f64::consts::PI.sqrt() * (-x * x).exp() * s
}

/// The periodic step's exact profile (fraction of the way from the low
/// value to the high one) at `z` after diffusing for `dt_d = D t`.
fn exact(z: f64, dt_d: f64) -> f64 {
    let w = 2.0 * dt_d.sqrt();
    (-3..=3)
        .map(|n| {
            let s = f64::from(n) * LZ;
            0.5 * (erf((z + s) / w) - erf((z - 0.5 * LZ + s) / w))
        })
        .sum()
}

struct Box {
    pos: Vec<[f64; 3]>,
    vel: Vec<[f64; 3]>,
    mass: Vec<f64>,
    tree: GlobalTree,
    mdl: ThreadsMdl,
}

fn lattice() -> Box {
    let n = NX * NX * NZ;
    let pos: Vec<[f64; 3]> = (0..n)
        .map(|i| {
            [
                (i % NX) as f64 + 0.5,
                ((i / NX) % NX) as f64 + 0.5,
                (i / (NX * NX)) as f64 + 0.5,
            ]
        })
        .collect();
    let k = 2.0 * std::f64::consts::PI / LZ;
    let vel = pos
        .iter()
        .map(|x| [V * (k * x[2]).sin(), V * (k * x[2]).cos(), 0.0])
        .collect();
    let mass = vec![1.0; n];
    let mdl = ThreadsMdl::single();
    let opts = TreeOptions {
        n_bucket: 16,
        periodic: Some([NX as f64, NX as f64, LZ]),
        origin: FrameOrigin::At([0.0; 3]),
        moments: false,
    };
    let tree = GlobalTree::build(&mdl, &pos, &mass, &vec![0.0; n], &opts).unwrap();
    Box {
        pos,
        vel,
        mass,
        tree,
        mdl,
    }
}

fn forces(b: &Box, u: &[f64], metals: &[f64], opts: &SphOptions) -> SphResult {
    let n = b.pos.len();
    let is_gas = vec![true; n];
    let zeros = vec![0.0; n];
    let gas = GasInput {
        pos: &b.pos,
        mass: &b.mass,
        eps: &zeros,
        is_gas: &is_gas,
        vel: &b.vel,
        u,
        dt: None,
        h_old: None,
        rho_old: None,
        metals: Some(metals),
    };
    sph_forces(&b.mdl, &b.tree, &gas, &is_gas, opts, &Expansion::PHYSICAL).unwrap()
}

/// The lattice's effective diffusivity along `z` from the pair sum itself:
/// for `A(z)`, `dA_i/dt = sum_j m_j K_ij (A_i - A_j) gbar_ij = D_eff A''`
/// to second order with `D_eff = -1/2 sum_j m_j K_ij dz^2 gbar_ij`
/// (the first-order term cancels between mirror neighbours), summed here
/// by brute force over the lattice around a particle with the run's `h`
/// and `rho` and the pair coefficient `k(dz)`.
fn lattice_diffusivity(h: f64, k: impl Fn(f64) -> f64) -> f64 {
    let m = 3i32;
    let mut d = 0.0;
    for i in -m..=m {
        for j in -m..=m {
            for l in -m..=m {
                let r = f64::from(i * i + j * j + l * l).sqrt();
                if r == 0.0 {
                    continue;
                }
                let dz = f64::from(l);
                let gbar = Kernel::CubicSpline.grad_r(r, h);
                d -= 0.5 * k(dz) * dz * dz * gbar;
            }
        }
    }
    d
}

/// The test's SPH options: 32 neighbours (`2h` = 2 spacings, within half
/// the 6-spacing box), and the step set by diffusion alone at `eta_D` =
/// 0.25 (the Courant step of this gas, 0.2, would only add steps: the
/// positions are fixed). Forward Euler's error in the effective `D` is
/// about `dt / 8t`, below 1e-3 at the times judged.
fn options() -> SphOptions {
    SphOptions {
        n_smooth: 32,
        eta_courant: 1e6,
        step_limiter: None,
        eta_diffusion: 0.25,
        ..SphOptions::default()
    }
}

/// Plane means of `a` (the lattice's 40 planes of `z`, in order).
fn planes(a: &[f64]) -> Vec<f64> {
    let per = (NX * NX) as f64;
    (0..NZ)
        .map(|p| a[p * NX * NX..(p + 1) * NX * NX].iter().sum::<f64>() / per)
        .collect()
}

/// Largest deviation of the plane means of `a` (step from `lo` to `hi`)
/// from the exact profile for `D t`, in units of the step.
fn profile_error(a: &[f64], lo: f64, hi: f64, dt_d: f64) -> f64 {
    planes(a)
        .iter()
        .enumerate()
        .map(|(p, &x)| {
            let z = p as f64 + 0.5;
            ((x - lo) / (hi - lo) - exact(z, dt_d)).abs()
        })
        .fold(0.0, f64::max)
}

/// The `D` whose exact profile fits the plane means best (least squares,
/// golden section on `[0.5, 2] D_guess`).
fn fitted_diffusivity(a: &[f64], lo: f64, hi: f64, t: f64, d_guess: f64) -> f64 {
    let p = planes(a);
    let cost = |d: f64| {
        p.iter()
            .enumerate()
            .map(|(i, &x)| ((x - lo) / (hi - lo) - exact(i as f64 + 0.5, d * t)).powi(2))
            .sum::<f64>()
    };
    let g = (5f64.sqrt() - 1.0) / 2.0;
    let (mut a0, mut b0) = (0.5 * d_guess, 2.0 * d_guess);
    for _ in 0..80 {
        let c = b0 - g * (b0 - a0);
        let d = a0 + g * (b0 - a0);
        if cost(c) < cost(d) {
            b0 = d;
        } else {
            a0 = c;
        }
    }
    0.5 * (a0 + b0)
}

/// Integrate the step of `field` (0: metals, 1: u) with forward Euler at
/// the particles' own (diffusion-limited) step until `D t` passes each of
/// `marks`; the profile's worst error and the fitted `D` at each, and
/// the largest relative drift of the field's total `sum m A`.
fn run(
    b: &Box,
    opts: &SphOptions,
    field: usize,
    lo: f64,
    hi: f64,
    d: f64,
    marks: &[f64],
) -> (Vec<(f64, f64, f64)>, f64) {
    let n = b.pos.len();
    let start: Vec<f64> = b
        .pos
        .iter()
        .map(|x| if x[2] < 0.5 * LZ { hi } else { lo })
        .collect();
    let (mut u, mut z) = (vec![1.0; n], vec![0.0; n]);
    if field == 0 {
        z = start;
    } else {
        u = start;
    }
    let total = |a: &[f64]| a.iter().zip(&b.mass).map(|(x, m)| x * m).sum::<f64>();
    let total0 = total(if field == 0 { &z } else { &u });
    let mut drift = 0.0f64;
    let mut t = 0.0;
    let mut out = Vec::new();
    for &mark in marks {
        while d * t < mark {
            let r = forces(b, &u, &z, opts);
            let dt = r.dt.iter().cloned().fold(f64::INFINITY, f64::min);
            let dt = dt.min((mark / d - t) * (1.0 + 1e-12));
            for i in 0..n {
                if field == 0 {
                    z[i] += r.dmetals_dt[i] * dt;
                } else {
                    u[i] += r.du_dt[i] * dt;
                }
            }
            t += dt;
            let now = total(if field == 0 { &z } else { &u });
            drift = drift.max(((now - total0) / total0).abs());
        }
        let a = if field == 0 { &z } else { &u };
        let err = profile_error(a, lo, hi, d * t);
        let fit = fitted_diffusivity(a, lo, hi, t, d);
        println!(
            "  D t = {:.2}: worst profile error {:.4} of the step, fitted D / measured D = {:.4}",
            d * t,
            err,
            fit / d
        );
        out.push((d * t, err, fit / d));
    }
    (out, drift)
}

/// Metals by the shear form. `D = C |S| h^2` measured from the particles
/// (uniform on the lattice: the spread is checked). Bounds: the profile
/// within 5 percent of the step (the issue's bound) at `D t` = 4 and 16
/// (fronts 4 and 8 spacings wide), the fitted `D` within 5 percent of the
/// measured one, and `sum m Z` conserved to 1e-12 (round-off: the pair
/// exchanges cancel to 1e-16 each, some 300 steps of 1440 terms).
/// Measured: profile errors 0.0008 and 0.0026 of the step, fitted `D` 1.006
/// and 1.017 times `C |S| h^2` (the SPH operator's own second moment is
/// 1.020 times it on this lattice: the estimate of `|S|` and the pair sum
/// share the kernel's lattice moment), metal mass drift 4.7e-14.
#[test]
fn metal_step_diffuses_as_the_erf_solution_for_the_measured_shear_diffusivity() {
    let b = lattice();
    let c = 0.05;
    let opts = SphOptions {
        metal_diffusion: c,
        ..options()
    };
    let n = b.pos.len();
    let r0 = forces(&b, &vec![1.0; n], &vec![0.0; n], &opts);
    let ds: Vec<f64> = (0..n)
        .map(|i| c * r0.shear[i] * r0.h[i] * r0.h[i])
        .collect();
    let d = ds.iter().sum::<f64>() / n as f64;
    let spread = ds.iter().map(|x| (x / d - 1.0).abs()).fold(0.0, f64::max);
    let k = 2.0 * std::f64::consts::PI / LZ;
    let s_exact = V * k / 2f64.sqrt();
    let h = r0.h[0];
    let rho = r0.rho[0];
    // K = C (D_i + D_j) / rho_bar = 2 D / rho on the uniform lattice.
    let d_eff = lattice_diffusivity(h, |_| 2.0 * d / rho);
    println!(
        "shear form: |S| = {:.5} (flow {s_exact:.5}), h = {h:.4}, D = C |S| h^2 = {d:.5} \
         (spread {spread:.1e}); the lattice's own second moment gives {:.5}",
        r0.shear[0], d_eff
    );
    assert!(spread < 1e-10, "D not uniform: {spread}");
    let (marks, drift) = run(&b, &opts, 0, 0.0, 0.02, d, &[4.0, 16.0]);
    println!("  metal mass drift {drift:.1e}");
    for (dt_d, err, ratio) in marks {
        assert!(err < 0.05, "D t = {dt_d}: profile off by {err}");
        assert!(
            (ratio - 1.0).abs() < 0.05,
            "D t = {dt_d}: fitted D / D = {ratio}"
        );
    }
    assert!(drift < 1e-12, "metal mass drifted by {drift}");
}

/// Heat by the velocity-difference form: `K_ij = C |v_i - v_j| (h_i +
/// h_j) / (rho_i + rho_j)`, with `|v_i - v_j| = 2 V |sin(k dz / 2)|` in
/// this flow. Its `D` is the pair sum's second moment `-1/2 sum_j m_j
/// K_ij dz^2 gbar` ([`lattice_diffusivity`]) with the particles' `h`,
/// `rho` and velocities. Viscosity off (alpha = beta = 0) and the flow
/// divergence-free on the lattice, so the `P dV` work is zero to
/// round-off (checked: below 1e-12 of the diffusion rate) and `du/dt` is
/// the diffusion alone. Bounds as for the metals; `sum m u` conserved to
/// 1e-12. Measured: profile errors 0.0020 and 0.0005 of the step, fitted
/// `D` 0.986 and 0.997 times the second moment, energy drift 1.6e-14.
#[test]
fn temperature_step_diffuses_as_the_erf_solution_for_the_velocity_difference_form() {
    let b = lattice();
    let c = 0.05;
    let opts = SphOptions {
        thermal_diffusion: c,
        thermal_diffusion_form: DiffusionForm::VelocityDifference,
        alpha: 0.0,
        beta: 0.0,
        ..options()
    };
    let n = b.pos.len();
    let (lo, hi) = (1.0, 2.0);
    let step: Vec<f64> = b
        .pos
        .iter()
        .map(|x| if x[2] < 0.5 * LZ { hi } else { lo })
        .collect();
    let off = SphOptions {
        thermal_diffusion: 0.0,
        ..opts
    };
    let r_off = forces(&b, &step, &vec![0.0; n], &off);
    let r_on = forces(&b, &step, &vec![0.0; n], &opts);
    let work = r_off.du_dt.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let rate = r_on.du_dt.iter().map(|x| x.abs()).fold(0.0, f64::max);
    let (h, rho) = (r_on.h[0], r_on.rho[0]);
    // One neighbourhood for every particle: one h and rho (to round-off
    // of the sums' order).
    assert!(r_on.h.iter().all(|&x| (x / h - 1.0).abs() < 1e-12));
    assert!(r_on.rho.iter().all(|&x| (x / rho - 1.0).abs() < 1e-12));
    let k = 2.0 * std::f64::consts::PI / LZ;
    let d = lattice_diffusivity(h, |dz| {
        let dv = 2.0 * V * (0.5 * k * dz).sin().abs();
        c * dv * (h + h) / (rho + rho)
    });
    println!(
        "velocity-difference form: h = {h:.4}, D (second moment) = {d:.5}, C V h = {:.5}; \
         P dV work {work:.1e} against diffusion {rate:.1e}",
        c * V * h
    );
    assert!(work < 1e-12 * rate, "{work} {rate}");
    let (marks, drift) = run(&b, &opts, 1, lo, hi, d, &[4.0, 16.0]);
    println!("  thermal energy drift {drift:.1e}");
    for (dt_d, err, ratio) in marks {
        assert!(err < 0.05, "D t = {dt_d}: profile off by {err}");
        assert!(
            (ratio - 1.0).abs() < 0.05,
            "D t = {dt_d}: fitted D / D = {ratio}"
        );
    }
    assert!(drift < 1e-12, "thermal energy drifted by {drift}");
}

/// Diffusion's rates and steps are the same bits on 1, 2 and 3 rayon
/// threads (every sum runs over a particle's neighbours in the tree's
/// order): a jittered lattice with random velocities, metals and `u`
/// (seeded), both coefficients on, each thermal form.
#[test]
fn diffusion_does_not_depend_on_the_thread_count() {
    let mut b = lattice();
    let n = b.pos.len();
    let mut seed = 0x2545_f491_4f6c_dd1du64;
    let mut next = move || {
        seed ^= seed << 13;
        seed ^= seed >> 7;
        seed ^= seed << 17;
        (seed >> 11) as f64 / (1u64 << 53) as f64
    };
    for i in 0..n {
        for k in 0..3 {
            b.pos[i][k] += 0.3 * (next() - 0.5);
            b.vel[i][k] = next() - 0.5;
        }
    }
    let u: Vec<f64> = (0..n).map(|_| 1.0 + next()).collect();
    let z: Vec<f64> = (0..n).map(|_| 0.02 * next()).collect();
    let opts = TreeOptions {
        n_bucket: 16,
        periodic: Some([NX as f64, NX as f64, LZ]),
        origin: FrameOrigin::At([0.0; 3]),
        moments: false,
    };
    b.tree = GlobalTree::build(&b.mdl, &b.pos, &b.mass, &vec![0.0; n], &opts).unwrap();
    for form in [DiffusionForm::Shear, DiffusionForm::VelocityDifference] {
        let sph = SphOptions {
            thermal_diffusion: 0.03,
            thermal_diffusion_form: form,
            metal_diffusion: 0.03,
            ..options()
        };
        let bits = |threads: usize| {
            let r = benzine_mdl::on_threads(threads, || forces(&b, &u, &z, &sph));
            let mut v: Vec<u64> = r.du_dt.iter().map(|x| x.to_bits()).collect();
            v.extend(r.dmetals_dt.iter().map(|x| x.to_bits()));
            v.extend(r.dt.iter().map(|x| x.to_bits()));
            v
        };
        let one = bits(1);
        assert!(one.iter().any(|&x| x != 0));
        for t in [2, 3] {
            assert!(one == bits(t), "{form:?}: {t} threads differ from 1");
        }
    }
}
