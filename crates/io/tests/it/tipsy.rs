//! Tipsy binary: the reference snapshots, round trips, malformed files
//! (made here from a synthetic file, so they need no reference data).

use benzine_io::IoError;
use benzine_io::tipsy::{
    Endian, GasHsmooth, StarFields, TemperatureUnits, TipsyReadOptions, TipsyWriteOptions,
    read_tipsy, read_tipsy_header, write_tipsy,
};
use benzine_particles::{Kind, Particles};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64;

use crate::common::{Scratch, be_f32, be_i32, reference, synthetic_tipsy};

const LAMBS: &str = "gasoline-tests/forces/lambs.00200_subsamp_30K";
const SOD: &str = "flatiron-tests/sod_shocktube/shocktube.std";
const EVRARD: &str = "flatiron-tests/evrardcollapse/evrardcollapse_28721.std";
const EVRARD_30: &str = "flatiron-tests/evrardcollapse/evrardcollapse_cheat.000030";
const GLASS: &str = "flatiron-tests/glass16/glass16.std";

fn read_default(path: &std::path::Path) -> benzine_io::tipsy::TipsySnapshot {
    read_tipsy(path, &TipsyReadOptions::default()).unwrap()
}

/// Check particle `i` of a store read from the big-endian file bytes `b`
/// against the bytes decoded by hand at the documented offsets.
fn check_against_bytes(p: &Particles, b: &[u8], nsph: usize, i: usize) {
    let (kind, start, rec) = if i < nsph {
        (Kind::Gas, 32 + 48 * i, 48)
    } else {
        (Kind::Dark, 32 + 48 * nsph + 36 * (i - nsph), 36)
    };
    assert_eq!(p.kind[i], kind);
    assert_eq!(p.id[i], i as u64);
    assert_eq!(p.mass[i], be_f32(b, start));
    for d in 0..3 {
        assert_eq!(p.pos[i][d], be_f32(b, start + 4 + 4 * d));
        assert_eq!(p.vel[i][d], be_f32(b, start + 16 + 4 * d));
    }
    assert_eq!(p.pot[i], be_f32(b, start + rec - 4));
    if kind == Kind::Gas {
        let g = p.gas.as_ref().unwrap();
        assert_eq!(g.rho[i], be_f32(b, start + 28));
        assert_eq!(g.h[i], be_f32(b, start + 36));
        assert_eq!(p.eps[i], be_f32(b, start + 36));
        assert_eq!(g.metals[i], be_f32(b, start + 40));
    } else {
        assert_eq!(p.eps[i], be_f32(b, start + 28));
    }
}

#[test]
fn lambs_30k_dark_matter() {
    let Some(f) = reference(LAMBS) else { return };
    let b = std::fs::read(&f).unwrap();
    let s = read_default(&f);
    let p = &s.particles;
    assert_eq!(s.endian, Endian::Big);
    assert_eq!(s.time, f64::from_be_bytes(b[..8].try_into().unwrap()));
    // z = 0: the expansion factor is 1 (to the last bits GASOLINE left).
    assert!((s.time - 1.0).abs() < 1e-12, "time {}", s.time);
    assert!(s.stars.is_none() && p.gas.is_none());
    assert_eq!(p.len(), 30_000);
    assert_eq!(p.count(Kind::Dark), 30_000);
    assert_eq!(p.count(Kind::Gas) + p.count(Kind::Star), 0);
    for (i, x) in p.pos.iter().enumerate() {
        assert!(
            x.iter().all(|&c| (-0.5..0.5).contains(&c)),
            "particle {i} at {x:?} is outside [-0.5, 0.5)^3"
        );
    }
    assert!(p.mass.iter().all(|&m| m > 0.0));
    // A LCDM box in GASOLINE's units (critical density 1, unit volume)
    // holds Omega_m ~ 0.3 of mass.
    let m = p.total_mass();
    assert!((0.25..0.35).contains(&m), "total mass {m}");
    for i in [0, 1, 777, 12_345, 29_999] {
        check_against_bytes(p, &b, 0, i);
    }
    let h = read_tipsy_header(&f).unwrap();
    assert_eq!(
        (h.nsph, h.ndark, h.nstar, h.header_bytes),
        (0, 30_000, 0, 32)
    );
}

#[test]
fn sod_shock_tube_gas() {
    let Some(f) = reference(SOD) else { return };
    let b = std::fs::read(&f).unwrap();
    // shocktube.param: dConstGamma 1.4, dGasConst 0.4, dMeanMolWeight 1.
    let units = TemperatureUnits {
        gas_const: 0.4,
        mean_molecular_weight: 1.0,
        gamma: 1.4,
    };
    let opts = TipsyReadOptions {
        temperature: units,
        ..Default::default()
    };
    let s = read_tipsy(&f, &opts).unwrap();
    let p = &s.particles;
    assert_eq!(s.time, f64::from_be_bytes(b[..8].try_into().unwrap()));
    assert_eq!(p.len(), 25_764);
    assert_eq!(p.count(Kind::Gas), 25_764);
    // dxPeriod 30, dyPeriod 2, dzPeriod 2, centred on the origin.
    let half = [15.0, 1.0, 1.0];
    for x in &p.pos {
        for d in 0..3 {
            assert!((-half[d]..half[d]).contains(&x[d]), "{x:?}");
        }
    }
    let g = p.gas.as_ref().unwrap();
    // Far from the interface the left state is rho = 1, P = 1: with
    // gamma = 1.4, P = (gamma - 1) rho u needs u = 2.5. The glass's SPH
    // density scatters by about 2 percent, hence the 3 percent on P.
    let mut left = 0;
    for i in 0..p.len() {
        let x = p.pos[i][0];
        if (-12.0..-3.0).contains(&x) {
            left += 1;
            assert!((g.u[i] - 2.5).abs() < 1e-6, "u {}", g.u[i]);
            let pressure = (units.gamma - 1.0) * g.rho[i] * g.u[i];
            assert!((pressure - 1.0).abs() < 0.03, "P {pressure}");
        }
    }
    assert!(left > 10_000, "only {left} particles in the left state");
    // Right state: density 1/4 of the left.
    let right: Vec<f64> = (0..p.len())
        .filter(|&i| (3.0..12.0).contains(&p.pos[i][0]))
        .map(|i| g.rho[i])
        .collect();
    let mean = right.iter().sum::<f64>() / right.len() as f64;
    assert!((mean - 0.25).abs() < 0.25 * 0.03, "right density {mean}");
    for i in [0, 1, 10_000, 25_763] {
        check_against_bytes(p, &b, 25_764, i);
        // Temperature at byte 32 of the record, converted as GASOLINE does.
        let t = be_f32(&b, 32 + 48 * i + 32);
        assert_eq!(g.u[i], t * 0.4 / ((1.4 - 1.0) * 1.0));
    }
}

#[test]
fn evrard_sphere_gas() {
    let Some(f) = reference(EVRARD) else { return };
    // evrardcollapse.param: dConstGamma 1.66667, dGasConst 0.66667, mu 1.
    let opts = TipsyReadOptions {
        temperature: TemperatureUnits {
            gas_const: 0.66667,
            mean_molecular_weight: 1.0,
            gamma: 1.66667,
        },
        ..Default::default()
    };
    let s = read_tipsy(&f, &opts).unwrap();
    let p = &s.particles;
    assert_eq!(s.time, 0.0);
    assert_eq!(p.count(Kind::Gas), 28_721);
    assert_eq!(p.len(), 28_721);
    // Evrard (1988): M = 1, R = 1, at rest, u = 0.05 G M / R.
    // The total is a sum of 28,721 f32-rounded masses: 1e-6 covers it.
    assert!((p.total_mass() - 1.0).abs() < 1e-6, "{}", p.total_mass());
    let g = p.gas.as_ref().unwrap();
    for i in 0..p.len() {
        let r2: f64 = p.pos[i].iter().map(|x| x * x).sum();
        assert!(r2 <= 1.0, "particle {i} at r = {}", r2.sqrt());
        assert_eq!(p.vel[i], [0.0; 3]);
        // T = 0.05 in f32, times 0.66667 / 0.66667: 1e-8 covers the f32.
        assert!((g.u[i] - 0.05).abs() < 1e-8, "u {}", g.u[i]);
    }
    // The same run after 30 steps of dDelta 0.0258: t = 0.774.
    let Some(f30) = reference(EVRARD_30) else {
        return;
    };
    let s30 = read_tipsy(&f30, &opts).unwrap();
    assert!((s30.time - 30.0 * 0.0258).abs() < 1e-9, "{}", s30.time);
    assert_eq!(s30.particles.len(), 28_721);
}

#[test]
fn glass16_gas() {
    let Some(f) = reference(GLASS) else { return };
    let s = read_default(&f);
    let p = &s.particles;
    assert_eq!(p.count(Kind::Gas), 4096);
    assert_eq!(p.len(), 16 * 16 * 16);
    // 4096 masses of 2^-12: exactly 1 in f64.
    assert_eq!(p.total_mass(), 1.0);
    for x in &p.pos {
        assert!(x.iter().all(|&c| (-0.5..0.5).contains(&c)), "{x:?}");
    }
    // Unit mass in a unit box: the SPH densities of a glass scatter
    // around 1 by a few percent.
    let g = p.gas.as_ref().unwrap();
    let mean = g.rho.iter().sum::<f64>() / 4096.0;
    assert!((mean - 1.0).abs() < 0.02, "mean density {mean}");
    let b = std::fs::read(&f).unwrap();
    for i in [0, 4095] {
        check_against_bytes(p, &b, 4096, i);
    }
}

#[test]
fn gas_softening_option_and_hsmooth_choice() {
    let Some(f) = reference(GLASS) else { return };
    let opts = TipsyReadOptions {
        gas_softening: Some(0.01),
        ..Default::default()
    };
    let s = read_tipsy(&f, &opts).unwrap();
    let p = &s.particles;
    assert!(p.eps.iter().all(|&e| e == 0.01));
    let h = f64::from(0.1f32);
    assert!(p.gas.as_ref().unwrap().h.iter().all(|&x| x == h));
    // Writing eps (the default) puts 0.01 in hsmooth; writing h puts 0.1.
    let dir = Scratch::new("hsmooth");
    let (a, b) = (dir.path("eps.std"), dir.path("h.std"));
    write_tipsy(&a, s.time, p, &TipsyWriteOptions::default()).unwrap();
    let wo = TipsyWriteOptions {
        gas_hsmooth: GasHsmooth::SmoothingLength,
        ..Default::default()
    };
    write_tipsy(&b, s.time, p, &wo).unwrap();
    let (ba, bb) = (std::fs::read(&a).unwrap(), std::fs::read(&b).unwrap());
    assert_eq!(be_f32(&ba, 32 + 36), f64::from(0.01f32));
    assert_eq!(be_f32(&bb, 32 + 36), h);
    // And the h file is the reference file again, byte for byte.
    assert_eq!(bb, std::fs::read(&f).unwrap());
    let bad = TipsyReadOptions {
        gas_softening: Some(-1.0),
        ..Default::default()
    };
    let err = read_tipsy(&f, &bad).unwrap_err();
    assert!(matches!(
        err,
        IoError::BadOption {
            name: "gas_softening",
            ..
        }
    ));
}

/// Read each reference file, write it big- and little-endian, read both
/// back: the big-endian file is the original byte for byte, the
/// little-endian one the same words reversed, and both read to the same
/// store.
#[test]
fn reference_files_round_trip_in_both_byte_orders() {
    let dir = Scratch::new("roundtrip");
    for rel in [LAMBS, SOD, EVRARD, GLASS, EVRARD_30] {
        let Some(f) = reference(rel) else { return };
        let orig = std::fs::read(&f).unwrap();
        let s = read_default(&f);
        let (be, le) = (dir.path("be.std"), dir.path("le.std"));
        write_tipsy(&be, s.time, &s.particles, &TipsyWriteOptions::default()).unwrap();
        let wo = TipsyWriteOptions {
            endian: Endian::Little,
            ..Default::default()
        };
        write_tipsy(&le, s.time, &s.particles, &wo).unwrap();
        let bytes_be = std::fs::read(&be).unwrap();
        assert!(bytes_be == orig, "{rel}: big-endian rewrite differs");
        let bytes_le = std::fs::read(&le).unwrap();
        assert_eq!(bytes_le.len(), orig.len());
        // The time is one 8-byte word, everything after it 4-byte words.
        let mut want = orig.clone();
        want[..8].reverse();
        for w in want[8..].chunks_exact_mut(4) {
            w.reverse();
        }
        assert!(
            bytes_le == want,
            "{rel}: little-endian file is not the byte swap"
        );
        for (file, endian) in [(&be, Endian::Big), (&le, Endian::Little)] {
            let back = read_default(file);
            assert_eq!(back.endian, endian, "{rel}");
            assert_eq!(back.time, s.time);
            assert!(
                back.particles == s.particles,
                "{rel}: store differs after {endian:?}"
            );
            assert_eq!(read_tipsy_header(file).unwrap().endian, endian);
        }
        assert_eq!(dir.listing(), ["be.std", "le.std"], "temporary files left");
    }
}

/// A random store of all three kinds in shuffled order, written and read:
/// grouped gas, dark, stars in store order, every value the f32 rounding
/// of the original.
#[test]
fn mixed_store_round_trips_to_f32_values() {
    let mut rng = Pcg64::seed_from_u64(20240611);
    let n = 500;
    let mut p = Particles::new();
    for k in 0..n {
        let kind = [Kind::Dark, Kind::Gas, Kind::Star][rng.random_range(0..3)];
        let mut v3 = |s: f64| [0; 3].map(|_| s * (rng.random::<f64>() - 0.5));
        let (x, v) = (v3(2.0), v3(10.0));
        let mass = 1e-3 * (1.0 + rng.random::<f64>());
        p.push(
            kind,
            1000 + 7 * k as u64,
            x,
            v,
            mass,
            0.01 * rng.random::<f64>(),
        );
    }
    let mut stars = StarFields {
        metals: vec![0.0; n],
        tform: vec![0.0; n],
    };
    {
        let g = p.gas.as_mut().unwrap();
        for i in 0..n {
            p.pot[i] = -rng.random::<f64>();
            if p.kind[i] == Kind::Gas {
                g.u[i] = 10.0 * rng.random::<f64>();
                g.rho[i] = 100.0 * rng.random::<f64>();
                g.h[i] = 0.1 * rng.random::<f64>();
                g.metals[i] = 0.02 * rng.random::<f64>();
            }
            if p.kind[i] == Kind::Star {
                stars.metals[i] = 0.03 * rng.random::<f64>();
                stars.tform[i] = 5.0 * rng.random::<f64>();
            }
        }
    }
    let units = TemperatureUnits {
        gas_const: 0.4,
        mean_molecular_weight: 0.6,
        gamma: 1.4,
    };
    let dir = Scratch::new("mixed");
    for endian in [Endian::Big, Endian::Little] {
        let f = dir.path("mixed.std");
        let wo = TipsyWriteOptions {
            endian,
            temperature: units,
            gas_hsmooth: GasHsmooth::SmoothingLength,
            stars: Some(&stars),
            gas_temperature: None,
        };
        write_tipsy(&f, 0.125, &p, &wo).unwrap();
        let ro = TipsyReadOptions {
            gas_softening: Some(0.005),
            temperature: units,
        };
        // By hand: T = u (gamma - 1) mu / k = u * 0.4 * 0.6 / 0.4 = 0.6 u,
        // in the first gas record (the file's first), byte 32.
        let b = std::fs::read(&f).unwrap();
        let i0 = (0..n).find(|&i| p.kind[i] == Kind::Gas).unwrap();
        let mut w: [u8; 4] = b[32 + 32..32 + 36].try_into().unwrap();
        if endian == Endian::Little {
            w.reverse();
        }
        let t0 = f64::from(f32::from_be_bytes(w));
        let u0 = p.gas.as_ref().unwrap().u[i0];
        assert!((t0 - 0.6 * u0).abs() <= 1e-7 * u0, "T {t0} for u {u0}");
        let s = read_tipsy(&f, &ro).unwrap();
        assert_eq!(s.endian, endian);
        assert_eq!(s.time, 0.125);
        let q = &s.particles;
        // The expected file order: stable grouping by kind.
        let order: Vec<usize> = [Kind::Gas, Kind::Dark, Kind::Star]
            .iter()
            .flat_map(|&k| {
                let kinds = &p.kind;
                (0..n).filter(move |&i| kinds[i] == k)
            })
            .collect();
        let r = |x: f64| f64::from(x as f32);
        let (g, gq) = (p.gas.as_ref().unwrap(), q.gas.as_ref().unwrap());
        let sq = s.stars.as_ref().unwrap();
        for (j, &i) in order.iter().enumerate() {
            assert_eq!(q.id[j], j as u64);
            assert_eq!(q.kind[j], p.kind[i]);
            assert_eq!(q.mass[j], r(p.mass[i]));
            assert_eq!(q.pos[j], p.pos[i].map(r));
            assert_eq!(q.vel[j], p.vel[i].map(r));
            assert_eq!(q.pot[j], r(p.pot[i]));
            match p.kind[i] {
                Kind::Gas => {
                    assert_eq!(q.eps[j], 0.005);
                    assert_eq!(gq.h[j], r(g.h[i]));
                    assert_eq!(gq.rho[j], r(g.rho[i]));
                    assert_eq!(gq.metals[j], r(g.metals[i]));
                    // The file holds T rounded to f32.
                    let t = r(units.temperature_from_u(g.u[i]));
                    assert_eq!(gq.u[j], units.u_from_temperature(t));
                    assert!((gq.u[j] - g.u[i]).abs() <= 1e-7 * g.u[i]);
                }
                Kind::Star => {
                    assert_eq!(q.eps[j], r(p.eps[i]));
                    assert_eq!(sq.metals[j], r(stars.metals[i]));
                    assert_eq!(sq.tform[j], r(stars.tform[i]));
                }
                Kind::Dark => assert_eq!(q.eps[j], r(p.eps[i])),
            }
        }
        // Non-stars carry zero star fields.
        assert!((0..n).all(|j| q.kind[j] == Kind::Star || sq.tform[j] == 0.0));
    }
}

fn copy_with(dir: &Scratch, name: &str, bytes: &[u8]) -> std::path::PathBuf {
    let f = dir.path(name);
    std::fs::write(&f, bytes).unwrap();
    f
}

#[test]
fn truncated_files_name_the_file_and_offset() {
    // 4096 gas particles (as glass16 holds).
    let orig = synthetic_tipsy(4096, 0);
    let dir = Scratch::new("truncated");
    let len = orig.len();
    let cuts = [
        0,
        1,
        7,
        27,
        28,
        31,
        32,
        33,
        80,
        32 + 48 * 100 + 17,
        len - 48,
        len - 4,
        len - 1,
    ];
    for cut in cuts {
        let g = copy_with(&dir, "gas-cut.std", &orig[..cut]);
        let err = read_tipsy(&g, &TipsyReadOptions::default()).unwrap_err();
        let msg = err.to_string();
        assert!(matches!(err, IoError::Truncated { .. }), "cut {cut}: {msg}");
        assert!(msg.contains("gas-cut.std"), "{msg}");
        assert!(msg.contains(&format!("byte offset {cut}")), "{msg}");
        assert!(read_tipsy_header(&g).is_err());
        if cut == 32 + 48 * 100 + 17 {
            // Byte 17 of a gas record lies in the x velocity (bytes 16..20).
            assert!(
                msg.contains("particle 100 (gas 100), field velocity x"),
                "{msg}"
            );
        }
        if cut == len - 48 {
            assert!(
                msg.contains("particle 4095 (gas 4095), field mass"),
                "{msg}"
            );
        }
    }
}

#[test]
fn headers_that_lie_are_refused() {
    // 30,000 dark matter particles (as the lambs file holds).
    let orig = synthetic_tipsy(0, 30_000);
    let dir = Scratch::new("headers");
    let set = |b: &mut Vec<u8>, offset: usize, x: i32| {
        b[offset..offset + 4].copy_from_slice(&x.to_be_bytes());
    };

    // One particle more than the file holds.
    let mut b = orig.clone();
    set(&mut b, 8, 30_001);
    set(&mut b, 20, 30_001);
    let g = copy_with(&dir, "more.std", &b);
    let err = read_tipsy(&g, &TipsyReadOptions::default()).unwrap_err();
    let msg = err.to_string();
    match err {
        IoError::Truncated { len, expected, .. } => {
            assert_eq!((len, expected), (1_080_032, 1_080_068));
        }
        _ => panic!("{msg}"),
    }
    assert!(
        msg.contains("more.std") && msg.contains("particle 30000 (dark 30000)"),
        "{msg}"
    );

    // Counts that do not add up.
    let mut b = orig.clone();
    set(&mut b, 8, 29_999);
    let g = copy_with(&dir, "sum.std", &b);
    let msg = read_tipsy(&g, &TipsyReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(
        msg.contains("sum.std") && msg.contains("don't add up"),
        "{msg}"
    );

    // A negative count.
    let mut b = orig.clone();
    set(&mut b, 8, 29_999);
    set(&mut b, 16, -1);
    let g = copy_with(&dir, "neg.std", &b);
    let msg = read_tipsy(&g, &TipsyReadOptions::default())
        .unwrap_err()
        .to_string();
    assert!(msg.contains("nsph = -1 is negative"), "{msg}");

    // ndim 2: neither byte order is Tipsy.
    let mut b = orig.clone();
    set(&mut b, 12, 2);
    let g = copy_with(&dir, "ndim.std", &b);
    let err = read_tipsy(&g, &TipsyReadOptions::default()).unwrap_err();
    assert!(matches!(err, IoError::BadHeader { .. }), "{err}");
    assert!(err.to_string().contains("ndim"), "{err}");

    // Fewer particles than the file holds: trailing bytes.
    let mut b = orig.clone();
    b.extend_from_slice(&[0; 8]);
    let g = copy_with(&dir, "long.std", &b);
    let err = read_tipsy(&g, &TipsyReadOptions::default()).unwrap_err();
    assert!(
        matches!(
            err,
            IoError::TrailingBytes {
                expected: 1_080_032,
                ..
            }
        ),
        "{err}"
    );

    // A missing file names itself.
    let err = read_tipsy(dir.path("absent.std"), &TipsyReadOptions::default()).unwrap_err();
    assert!(matches!(err, IoError::Io { .. }) && err.to_string().contains("absent.std"));
}

#[test]
fn bad_values_name_particle_field_and_offset() {
    let dir = Scratch::new("values");
    let gas = synthetic_tipsy(4096, 0);
    let dark = synthetic_tipsy(0, 30_000);
    // (kind, particle, byte in record, value, field, problem)
    let cases = [
        (Kind::Gas, 1234, 8, f32::NAN, "position y", "not finite"),
        (Kind::Gas, 0, 20, f32::INFINITY, "velocity y", "not finite"),
        (Kind::Gas, 4095, 0, 0.0, "mass", "mass must be positive"),
        (
            Kind::Gas,
            17,
            32,
            -1.0,
            "temperature",
            "must not be negative",
        ),
        (
            Kind::Dark,
            29_999,
            28,
            -1e-3,
            "softening",
            "must not be negative",
        ),
        (Kind::Dark, 5, 0, -1.0, "mass", "mass must be positive"),
        (
            Kind::Dark,
            6,
            32,
            f32::NEG_INFINITY,
            "potential",
            "not finite",
        ),
    ];
    for (kind, i, at, value, field, problem) in cases {
        let (src, rec) = match kind {
            Kind::Gas => (&gas, 48),
            _ => (&dark, 36),
        };
        let offset = 32 + rec * i + at;
        for endian in [Endian::Big, Endian::Little] {
            let mut b = src.to_vec();
            b[offset..offset + 4].copy_from_slice(&value.to_be_bytes());
            if endian == Endian::Little {
                b[..8].reverse();
                for w in b[8..].chunks_exact_mut(4) {
                    w.reverse();
                }
            }
            let g = copy_with(&dir, "bad.std", &b);
            let err = read_tipsy(&g, &TipsyReadOptions::default()).unwrap_err();
            let msg = err.to_string();
            assert!(
                matches!(err, IoError::BadValue { index, field: f, offset: o, .. }
                    if index == i && f == field && o == offset as u64),
                "{msg}"
            );
            for want in [
                "bad.std".to_string(),
                format!("particle {i} ({kind} {i})"),
                format!("{field} at byte offset {offset}"),
                problem.to_string(),
            ] {
                assert!(msg.contains(&want), "{msg:?} lacks {want:?}");
            }
        }
    }
}

#[test]
fn bad_stores_are_not_written() {
    let dir = Scratch::new("badwrite");
    let f = dir.path("snap.std");
    std::fs::write(&f, b"an older file").unwrap();
    let mut p = Particles::new();
    p.push(Kind::Dark, 3, [0.0; 3], [0.0; 3], 1.0, 0.1);
    p.push(Kind::Dark, 4, [0.0, f64::NAN, 0.0], [0.0; 3], 1.0, 0.1);
    let err = write_tipsy(&f, 0.0, &p, &TipsyWriteOptions::default()).unwrap_err();
    assert!(matches!(err, IoError::InvalidParticles { .. }), "{err}");
    assert!(err.to_string().contains("id 4") && err.to_string().contains("snap.std"));

    // Too large for f32: found while writing, so the temporary file must
    // be cleaned away and the older file left alone.
    p.pos[1] = [0.0, 1e39, 0.0];
    let err = write_tipsy(&f, 0.0, &p, &TipsyWriteOptions::default()).unwrap_err();
    let msg = err.to_string();
    assert!(
        matches!(
            err,
            IoError::Unwritable {
                index: 1,
                id: 4,
                field: "position y",
                ..
            }
        ),
        "{msg}"
    );
    // Mass below the smallest f32.
    p.pos[1] = [0.0; 3];
    p.mass[0] = 1e-50;
    let err = write_tipsy(&f, 0.0, &p, &TipsyWriteOptions::default()).unwrap_err();
    assert!(
        matches!(err, IoError::Unwritable { field: "mass", .. }),
        "{err}"
    );
    // A non-finite potential is rejected by the store's own validation.
    p.mass[0] = 1.0;
    p.pot[0] = f64::INFINITY;
    let err = write_tipsy(&f, 0.0, &p, &TipsyWriteOptions::default()).unwrap_err();
    assert!(
        matches!(
            &err,
            IoError::InvalidParticles {
                source: benzine_particles::ParticleError::NonFinite {
                    field: "potential",
                    ..
                },
                ..
            }
        ),
        "{err}"
    );
    p.pot[0] = 0.0;
    let err = write_tipsy(&f, f64::NAN, &p, &TipsyWriteOptions::default()).unwrap_err();
    assert!(matches!(err, IoError::CannotWrite { .. }), "{err}");
    // Star fields of the wrong length.
    let stars = StarFields::default();
    let wo = TipsyWriteOptions {
        stars: Some(&stars),
        ..Default::default()
    };
    let err = write_tipsy(&f, 0.0, &p, &wo).unwrap_err();
    assert!(
        err.to_string().contains("star metals has 0 entries"),
        "{err}"
    );

    assert_eq!(std::fs::read(&f).unwrap(), b"an older file");
    assert_eq!(dir.listing(), ["snap.std"]);

    // And a good store does replace it.
    write_tipsy(&f, 0.0, &p, &TipsyWriteOptions::default()).unwrap();
    assert_eq!(std::fs::metadata(&f).unwrap().len(), 32 + 2 * 36);
    assert_eq!(be_i32(&std::fs::read(&f).unwrap(), 20), 2);
    assert_eq!(dir.listing(), ["snap.std"]);
}

#[test]
fn empty_store_round_trips() {
    let dir = Scratch::new("empty");
    let f = dir.path("empty.std");
    write_tipsy(&f, 2.5, &Particles::new(), &TipsyWriteOptions::default()).unwrap();
    assert_eq!(std::fs::metadata(&f).unwrap().len(), 32);
    let s = read_default(&f);
    assert_eq!((s.time, s.particles.len()), (2.5, 0));
}
