//! Tests of the non-equilibrium species and their integration with u.

use super::*;
use crate::cooling::UvBackground;

fn hm(z: f64) -> Cooling {
    Cooling::new(z, Some(UvBackground::HaardtMadau2012)).unwrap()
}

const NEUTRAL: Species = Species {
    x_hi: 1.0,
    x_hii: 0.0,
    x_hei: 1.0,
    x_heii: 0.0,
    x_heiii: 0.0,
};

const IONISED: Species = Species {
    x_hi: 0.0,
    x_hii: 1.0,
    x_hei: 0.0,
    x_heii: 0.0,
    x_heiii: 1.0,
};

/// Held at fixed T and n_H, the backward-Euler species step relaxes to
/// the equilibrium of [`Cooling::equilibrium`], from a neutral and from a
/// fully ionised start, with and without the UV background. Each step is
/// the local relaxation time 1 / (sum of the rates), so the lagged n_e
/// converges without oscillating. Every fraction is within 1e-11 of
/// its equilibrium value relative to max(x, 1e-12): measured 2.1e-12, bound
/// 1e-11 (the equilibrium's n_e
/// is solved to 1e-12 in ln n_e).
#[test]
fn relaxes_to_the_equilibrium_at_fixed_temperature() {
    let mut worst: f64 = 0.0;
    for (c, label) in [
        (Cooling::new(0.0, None).unwrap(), "no UV"),
        (hm(3.0), "HM z=3"),
        (hm(0.0), "HM z=0"),
    ] {
        for n_h in [1e-5, 1e-2, 1.0] {
            for t in [8e3, 2e4, 6e4, 1.5e5, 1e6, 1e7] {
                let eq = Species::from_ionisation(&c.equilibrium(n_h, t).unwrap());
                let co = rates::coefficients(t);
                for start in [NEUTRAL, IONISED] {
                    let mut sp = start;
                    let mut converged = false;
                    for _ in 0..200_000 {
                        let r = c.level_rates(n_h, &co, &sp);
                        let total = r.a + r.b + r.i1 + r.r1 + r.i2 + r.r2;
                        let h = if total > 0.0 { 1.0 / total } else { 1e20 };
                        let next = c.advance_species(n_h, t, &sp, h).unwrap();
                        let same = next
                            .to_array()
                            .iter()
                            .zip(sp.to_array())
                            .all(|(a, b)| (a - b).abs() <= 1e-15 * a.abs().max(1e-12));
                        sp = next;
                        if same {
                            converged = true;
                            break;
                        }
                    }
                    // Without electrons or a background, neutral gas only
                    // ionises by atom impacts, too slowly below 2e4 K for
                    // a test; the ionised start covers those cases.
                    if !converged && start == NEUTRAL && c.photo.is_none() && t < 2e4 {
                        continue;
                    }
                    assert!(converged, "{label} n_H {n_h} T {t}: {sp:?}");
                    for (x, e) in sp.to_array().iter().zip(eq.to_array()) {
                        let d = (x - e).abs() / e.max(1e-12);
                        worst = worst.max(d);
                        assert!(d < 1e-11, "{label} n_H {n_h} T {t}: {sp:?} vs {eq:?}");
                    }
                }
            }
        }
    }
    eprintln!("largest relative deviation from the equilibrium: {worst:e}");
}

/// Whatever the step, the species stay a state: fractions in [0, 1],
/// each element summing to 1 within a few ulp (round-off of the
/// normalisation; bound 4e-16).
#[test]
fn nuclei_are_conserved_and_fractions_bounded() {
    let c = hm(2.0);
    let mut worst: f64 = 0.0;
    let mut sp = Species {
        x_hi: 0.3,
        x_hii: 0.7,
        x_hei: 0.2,
        x_heii: 0.5,
        x_heiii: 0.3,
    };
    for k in 0..400 {
        let t = 10f64.powf(1.0 + (k % 37) as f64 * 0.2);
        let n_h = 10f64.powf(-6.0 + (k % 11) as f64 * 0.6);
        let h = 10f64.powf(5.0 + (k % 13) as f64);
        sp = c.advance_species(n_h, t, &sp, h).unwrap();
        for x in sp.to_array() {
            assert!((0.0..=1.0).contains(&x), "{sp:?}");
        }
        worst = worst
            .max((sp.x_hi + sp.x_hii - 1.0).abs())
            .max((sp.x_hei + sp.x_heii + sp.x_heiii - 1.0).abs());
    }
    assert!(worst <= 4e-16, "{worst:e}");
}

/// An explicit reference: RK4 on u and the five fractions together, with
/// steps of 1e-2 of the fastest of u's and the species' time scales and
/// at most 0.1 of the fastest rate's inverse (RK4's stability). Returns
/// (u, species) at each time of `times`.
fn reference(c: &Cooling, n_h: f64, u0: f64, sp0: Species, times: &[f64]) -> Vec<(f64, Species)> {
    let deriv = |u: f64, s: &[f64; 5]| -> ([f64; 5], f64, f64) {
        let sp = Species::from_array(*s);
        let t = sp.temperature(u);
        let d = c.species_rates(n_h, t, &sp).unwrap();
        let du = c.du_dt_with_species(n_h, t, &sp).unwrap();
        let r = c.level_rates(n_h, &rates::coefficients(t), &sp);
        (d, du, r.a + r.b + r.i1 + r.r1 + r.i2 + r.r2)
    };
    let add = |s: &[f64; 5], d: &[f64; 5], f: f64| {
        let mut r = *s;
        for k in 0..5 {
            r[k] += f * d[k];
        }
        r
    };
    let mut out = Vec::new();
    let (mut u, mut s, mut time) = (u0, sp0.to_array(), 0.0);
    for &t_end in times {
        while time < t_end {
            let (d1, u1, fastest) = deriv(u, &s);
            let mut scale = u / u1.abs();
            for k in 0..5 {
                if s[k] > 1e-6 && d1[k] != 0.0 {
                    scale = scale.min(s[k] / d1[k].abs());
                }
            }
            let h = (1e-2 * scale).min(0.1 / fastest).min(t_end - time);
            let (d2, u2, _) = deriv(u + 0.5 * h * u1, &add(&s, &d1, 0.5 * h));
            let (d3, u3, _) = deriv(u + 0.5 * h * u2, &add(&s, &d2, 0.5 * h));
            let (d4, u4, _) = deriv(u + h * u3, &add(&s, &d3, h));
            for k in 0..5 {
                s[k] += h / 6.0 * (d1[k] + 2.0 * d2[k] + 2.0 * d3[k] + d4[k]);
            }
            u += h / 6.0 * (u1 + 2.0 * u2 + 2.0 * u3 + u4);
            time += h;
        }
        out.push((u, Species::from_array(s)));
    }
    out
}

/// The stiff solver, one call per interval of `times`, against the
/// explicit reference at the same times: the largest deviation of u and of
/// each fraction (relative to max(x, 1e-3)).
fn worst_against_reference(
    c: &Cooling,
    n_h: f64,
    u0: f64,
    sp0: Species,
    times: &[f64],
    opts: &NonEqOptions,
) -> f64 {
    let clock = std::time::Instant::now();
    let want = reference(c, n_h, u0, sp0, times);
    eprintln!("reference: {:?}", clock.elapsed());
    let clock = std::time::Instant::now();
    let (mut u, mut sp, mut t0) = (u0, sp0, 0.0);
    let mut worst: f64 = 0.0;
    for (k, &t1) in times.iter().enumerate() {
        let r = integrate_energy_species(c, n_h, u, &sp, 0.0, 0.0, t1 - t0, opts).unwrap();
        (u, sp, t0) = (r.u, r.species, t1);
        let (u_ref, sp_ref) = want[k];
        let mut d = (u / u_ref - 1.0).abs();
        for (x, e) in sp.to_array().iter().zip(sp_ref.to_array()) {
            d = d.max((x - e).abs() / e.max(1e-3));
        }
        eprintln!(
            "t = {t1:e} s: T {:.1} K (ref {:.1}), x_HI {:e} (ref {:e}), x_HeIII {:e} (ref {:e}), \
             substeps {}, worst {d:e}",
            sp.temperature(u),
            sp_ref.temperature(u_ref),
            sp.x_hi,
            sp_ref.x_hi,
            sp.x_heiii,
            sp_ref.x_heiii,
            r.substeps
        );
        worst = worst.max(d);
    }
    eprintln!("stiff solver: {:?}", clock.elapsed());
    worst
}

/// Neutral 100 K gas (n_H = 1e-3 cm^-3) in HM2012's z = 3 background,
/// switched on at t = 0: the ionisation front heats it past 1e4 K, then
/// it recombines and cools slowly. One call per interval (the first is a
/// few photoionisation times, the last thousands) against the explicit
/// reference: within 1 % (the brief's bound; measured in docs/cooling.md).
#[test]
fn photoionisation_front_against_an_explicit_reference() {
    let c = hm(3.0);
    let u0 = NEUTRAL.energy(100.0);
    let times = [1e12, 1e13, 1e14, 1e15, 3e15];
    let worst = worst_against_reference(&c, 1e-3, u0, NEUTRAL, &times, &NonEqOptions::default());
    eprintln!("front: worst {worst:e}");
    assert!(worst < 0.01, "{worst:e}");
}

/// The same for collisionally ionised gas cooling without a background
/// (n_H = 1, from equilibrium at 1e6 K) over 0.3, 1 and 3 cooling times,
/// one call each: recombination lags the cooling. Within 1 % (measured
/// 1.9e-3). Ignored in CI: the explicit reference takes some 100 s of CPU
/// (HI's collisional ionisation at 1e6 K is 1e6 times faster than the
/// cooling, and RK4 must resolve it); the front above is the cheap check.
#[test]
#[ignore = "about 100 s of CPU for the explicit reference; run with --ignored"]
fn cooling_gas_against_an_explicit_reference() {
    let c = Cooling::new(0.0, None).unwrap();
    let st = c.state(1.0, 1e6).unwrap();
    let sp0 = Species::from_ionisation(&st.ionisation);
    let t_cool = st.cooling_time;
    let times = [0.3 * t_cool, t_cool, 3.0 * t_cool];
    let opts = NonEqOptions {
        t_floor: 100.0,
        ..NonEqOptions::default()
    };
    let worst = worst_against_reference(&c, 1.0, st.u, sp0, &times, &opts);
    eprintln!("cooling: worst {worst:e}");
    assert!(worst < 0.01, "{worst:e}");
}

/// Bad input names the argument; a state that is not one is refused.
#[test]
fn bad_input_is_an_error() {
    let c = hm(0.0);
    let o = NonEqOptions::default();
    let e = integrate_energy_species(&c, 1.0, -1.0, &NEUTRAL, 0.0, 0.0, 1.0, &o).unwrap_err();
    assert!(e.to_string().contains("u0"), "{e}");
    let half = Species {
        x_hi: 0.5,
        ..NEUTRAL
    };
    let e = integrate_energy_species(&c, 1.0, 1e12, &half, 0.0, 0.0, 1.0, &o).unwrap_err();
    assert!(e.to_string().contains("x_HI + x_HII"), "{e}");
    let neg = Species {
        x_hi: -0.1,
        x_hii: 1.1,
        ..NEUTRAL
    };
    assert!(neg.validate().unwrap_err().to_string().contains("x_HI"));
    let e = integrate_energy_species(&c, 0.0, 1e12, &NEUTRAL, 0.0, 0.0, 1.0, &o).unwrap_err();
    assert!(e.to_string().contains("n_H"), "{e}");
}
