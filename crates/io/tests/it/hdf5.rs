//! HDF5 snapshots and GADGET initial conditions (feature `hdf5`).

use benzine_io::IoError;
use benzine_io::gadget_hdf5::{
    FilePart, GadgetIcOptions, Hdf5Input, Hdf5WriteOptions, SnapshotHeader, is_hdf5,
    read_gadget_ic, read_hdf5_input, read_hdf5_snapshot, set_file_name, write_hdf5_snapshot,
    write_hdf5_snapshot_part,
};
use benzine_io::hdf5 as h5;
use benzine_io::tipsy::{
    StarFields, TemperatureUnits, TipsyReadOptions, TipsyWriteOptions, read_tipsy, write_tipsy,
};
use benzine_io::units::{GASOLINE_GCGS, GASOLINE_KPCCM, GASOLINE_MSOLG, Units};
use benzine_particles::{Kind, Particles};
use rand::{Rng, SeedableRng};

use crate::common::Scratch;

/// A seeded store of every kind, with gas fields and star fields, whose
/// values are all f32-representable (as after reading Tipsy).
fn mixed_store(n_gas: usize, n_dark: usize, n_star: usize) -> (Particles, StarFields) {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(12);
    let n = n_gas + n_dark + n_star;
    let f = |x: f64| f64::from(x as f32);
    let mut p = Particles::new();
    // Interleave the kinds, so that the grouping by kind is exercised.
    for i in 0..n {
        let kind = match i % 3 {
            0 if p.count(Kind::Gas) < n_gas => Kind::Gas,
            1 if p.count(Kind::Star) < n_star => Kind::Star,
            _ if p.count(Kind::Dark) < n_dark => Kind::Dark,
            _ if p.count(Kind::Gas) < n_gas => Kind::Gas,
            _ => Kind::Star,
        };
        let x = [0; 3].map(|_| f(rng.random::<f64>() - 0.5));
        let v = [0; 3].map(|_| f(0.1 * (rng.random::<f64>() - 0.5)));
        p.push(kind, i as u64, x, v, f(1.0 + rng.random::<f64>()), 0.01);
        p.pot[i] = f(-rng.random::<f64>());
    }
    let mut s = StarFields {
        metals: vec![0.0; n],
        tform: vec![0.0; n],
    };
    for i in 0..n {
        if let Some(g) = p.gas.as_mut()
            && p.kind[i] == Kind::Gas
        {
            g.u[i] = f(1.0 + rng.random::<f64>());
            g.rho[i] = f(1.0 + rng.random::<f64>());
            g.h[i] = f(0.05);
            g.metals[i] = f(0.02 * rng.random::<f64>());
        }
        if p.kind[i] == Kind::Star {
            s.metals[i] = f(0.01 * rng.random::<f64>());
            s.tform[i] = f(rng.random::<f64>());
        }
    }
    (p, s)
}

fn header(time: f64, comoving: bool) -> SnapshotHeader {
    SnapshotHeader {
        time,
        comoving,
        box_size: 1.0,
        omega0: 0.3,
        omega_lambda: 0.7,
        hubble_param: 0.7,
    }
}

/// Tipsy -> HDF5 -> Tipsy gives the same bytes, and the store read from
/// HDF5 equals the one read from Tipsy field for field (`PartialEq` on
/// f64: bit for bit but for the sign of zero), for both compression
/// settings. Bit identity is the claim because HDF5 stores float64, which
/// holds every Tipsy float32 exactly.
#[test]
fn tipsy_hdf5_tipsy_is_bit_for_bit() {
    let dir = Scratch::new("h5-round");
    let (p0, s0) = mixed_store(40, 50, 30);
    let t = TemperatureUnits {
        gas_const: 0.3,
        mean_molecular_weight: 0.6,
        gamma: 5.0 / 3.0,
    };
    let tipsy = dir.path("in.std");
    write_tipsy(
        &tipsy,
        0.25,
        &p0,
        &TipsyWriteOptions {
            temperature: t,
            stars: Some(&s0),
            ..Default::default()
        },
    )
    .unwrap();
    let snap = read_tipsy(
        &tipsy,
        &TipsyReadOptions {
            temperature: t,
            ..Default::default()
        },
    )
    .unwrap();
    for level in [0u8, 4] {
        let h5 = dir.path(&format!("snap{level}.hdf5"));
        write_hdf5_snapshot(
            &h5,
            &header(snap.time, true),
            &snap.particles,
            &Hdf5WriteOptions {
                temperature: t,
                compression: level,
                stars: snap.stars.as_ref(),
                units: Some(Units::gasoline(1e10, 1.0)),
                ..Default::default()
            },
        )
        .unwrap();
        assert!(is_hdf5(&h5));
        let back = read_hdf5_snapshot(&h5).unwrap();
        assert_eq!(back.header.time.to_bits(), snap.time.to_bits());
        assert_eq!(back.particles, snap.particles, "level {level}");
        assert_eq!(back.stars, snap.stars);
        let again = dir.path(&format!("again{level}.std"));
        write_tipsy(
            &again,
            back.header.time,
            &back.particles,
            &TipsyWriteOptions {
                temperature: t,
                stars: back.stars.as_ref(),
                ..Default::default()
            },
        )
        .unwrap();
        assert_eq!(
            std::fs::read(&again).unwrap(),
            std::fs::read(&tipsy).unwrap(),
            "level {level}"
        );
    }
    assert!(!is_hdf5(&tipsy));
    // Only the two snapshots and the Tipsy files: no temporary file left.
    assert_eq!(
        dir.listing(),
        [
            "again0.std",
            "again4.std",
            "in.std",
            "snap0.hdf5",
            "snap4.hdf5"
        ]
    );
}

/// Layout, compression and the SWIFT unit attributes, read with the HDF5
/// library as h5py would. The cgs factors are checked against GASOLINE's
/// unit system computed here from its constants: time unit
/// sqrt(L^3 / (G M)); relative 1e-14 because powers are formed in another
/// order.
#[test]
fn layout_compression_and_units() {
    let dir = Scratch::new("h5-units");
    let (p, s) = mixed_store(10, 20, 5);
    let (msol, kpc) = (2.0e10, 3.0);
    let units = Units::gasoline(msol, kpc);
    let params = vec![
        ("run.n_steps".to_string(), "10".to_string()),
        ("gravity.theta".to_string(), "0.7".to_string()),
    ];
    let a = 0.5;
    for level in [0u8, 6] {
        let f = dir.path(&format!("u{level}.hdf5"));
        write_hdf5_snapshot(
            &f,
            &header(a, true),
            &p,
            &Hdf5WriteOptions {
                units: Some(units),
                compression: level,
                parameters: &params,
                stars: Some(&s),
                ..Default::default()
            },
        )
        .unwrap();
        let file = h5::File::open(&f).unwrap();
        let hdr = file.group("Header").unwrap();
        let counts: Vec<u64> = hdr.attr("NumPart_ThisFile").unwrap().read_raw().unwrap();
        assert_eq!(counts, [10, 20, 0, 0, 5, 0]);
        let total: Vec<u32> = hdr.attr("NumPart_Total").unwrap().read_raw().unwrap();
        assert_eq!(total, [10, 20, 0, 0, 5, 0]);
        let z: f64 = hdr.attr("Redshift").unwrap().read_scalar().unwrap();
        assert_eq!(z, 1.0);
        let l_cm = kpc * GASOLINE_KPCCM;
        let m_g = msol * GASOLINE_MSOLG;
        let t_s = (l_cm * l_cm * l_cm / (GASOLINE_GCGS * m_g)).sqrt();
        let ug = file.group("Units").unwrap();
        let got: f64 = ug
            .attr("Unit time in cgs (U_t)")
            .unwrap()
            .read_scalar()
            .unwrap();
        assert!((got / t_s - 1.0).abs() < 1e-14, "{got} {t_s}");
        let close = |x: f64, y: f64| (x / y - 1.0).abs() < 1e-14;
        for (ds, m, l, t, ascale, factor) in [
            (
                "PartType0/Density",
                1.0,
                -3.0,
                0.0,
                -3.0,
                m_g / l_cm.powi(3),
            ),
            ("PartType1/Velocities", 0.0, 1.0, -1.0, 1.0, l_cm / t_s),
            ("PartType1/Coordinates", 0.0, 1.0, 0.0, 1.0, l_cm),
            (
                "PartType0/InternalEnergy",
                0.0,
                2.0,
                -2.0,
                0.0,
                (l_cm / t_s).powi(2),
            ),
            ("PartType4/Masses", 1.0, 0.0, 0.0, 0.0, m_g),
        ] {
            let d = file.dataset(ds).unwrap();
            let attr = |n: &str| -> f64 { d.attr(n).unwrap().read_scalar().unwrap() };
            assert_eq!(attr("U_M exponent"), m, "{ds}");
            assert_eq!(attr("U_L exponent"), l, "{ds}");
            assert_eq!(attr("U_t exponent"), t, "{ds}");
            assert_eq!(attr("a-scale exponent"), ascale, "{ds}");
            assert_eq!(attr("h-scale exponent"), 0.0, "{ds}");
            let f0 = attr("Conversion factor to CGS (not including cosmological corrections)");
            let f1 = attr("Conversion factor to physical CGS (including cosmological corrections)");
            assert!(close(f0, factor), "{ds}: {f0} vs {factor}");
            assert!(close(f1, factor * a.powf(ascale)), "{ds}: {f1}");
            assert_eq!(d.is_chunked(), level > 0, "{ds}");
            assert_eq!(!d.filters().is_empty(), level > 0, "{ds}");
        }
        let t_attr: f64 = file
            .dataset("PartType0/Temperature")
            .unwrap()
            .attr("U_T exponent")
            .unwrap()
            .read_scalar()
            .unwrap();
        assert_eq!(t_attr, 1.0);
        let back = read_hdf5_snapshot(&f).unwrap();
        assert_eq!(back.units, Some(units));
        let mut got_params = back.parameters.clone();
        got_params.sort();
        let mut want = params.clone();
        want.sort();
        assert_eq!(got_params, want);
    }
}

/// `Code` is a fixed-length ASCII string (what yt's GADGET-HDF5 test can
/// decode: h5py gives it bytes); a file from before, with a
/// variable-length `Code`, still reads as benzine's; any other `Code` is
/// not benzine's. The GADGET names in `/Units` equal the SWIFT ones.
#[test]
fn code_attribute_fixed_length_and_the_old_form_reads() {
    let dir = Scratch::new("h5-code");
    let (p, s) = mixed_store(3, 4, 2);
    let f = dir.path("c.hdf5");
    let units = Units::gasoline(1e10, 1.0);
    let opts = Hdf5WriteOptions {
        units: Some(units),
        stars: Some(&s),
        ..Default::default()
    };
    write_hdf5_snapshot(&f, &header(1.0, false), &p, &opts).unwrap();
    {
        let file = h5::File::open(&f).unwrap();
        let code = file.group("Header").unwrap().attr("Code").unwrap();
        let td = code.dtype().unwrap().to_descriptor().unwrap();
        assert!(
            matches!(td, h5::types::TypeDescriptor::FixedAscii(_)),
            "{td:?}"
        );
        let ug = file.group("Units").unwrap();
        let get = |n: &str| -> f64 { ug.attr(n).unwrap().read_scalar().unwrap() };
        assert_eq!(get("UnitMass_in_g"), get("Unit mass in cgs (U_M)"));
        assert_eq!(get("UnitLength_in_cm"), get("Unit length in cgs (U_L)"));
        assert_eq!(get("UnitTime_in_s"), get("Unit time in cgs (U_t)"));
        assert_eq!(get("UnitVelocity_in_cm_per_s"), units.velocity_cm_s());
    }
    // (The store is interleaved, the file grouped by kind: other tests
    // compare the values; here the old form must read the same.)
    let first = read_hdf5_snapshot(&f).unwrap();
    assert_eq!(first.particles.len(), p.len());
    for (code, benzine) in [("benzine", true), ("SWIFT", false)] {
        {
            let file = h5::File::open_rw(&f).unwrap();
            let hdr = file.group("Header").unwrap();
            hdr.delete_attr("Code").unwrap();
            let v: h5::types::VarLenUnicode = code.parse().unwrap();
            hdr.new_attr::<h5::types::VarLenUnicode>()
                .create("Code")
                .unwrap()
                .write_scalar(&v)
                .unwrap();
        }
        let r = read_hdf5_snapshot(&f);
        assert_eq!(r.is_ok(), benzine, "{code}: {r:?}");
        if let Ok(back) = r {
            assert_eq!(back, first);
        }
    }
}

// ------------------------------------------------------- GADGET ICs (MUSIC)

/// Attributes of a GADGET header, as MUSIC writes them (counts uint32,
/// MassTable and the rest float64, NumFilesPerSnapshot int32).
struct IcHeader {
    this: [u32; 6],
    total: [u32; 6],
    mass_table: [f64; 6],
    a: f64,
    h: f64,
    box_kpc_h: f64,
    n_files: i32,
}

fn write_ic_header(file: &h5::File, h: &IcHeader) {
    let g = file.create_group("Header").unwrap();
    let arr = |name: &str, v: &[u32]| {
        g.new_attr_builder().with_data(v).create(name).unwrap();
    };
    arr("NumPart_ThisFile", &h.this);
    arr("NumPart_Total", &h.total);
    arr("NumPart_Total_HighWord", &[0u32; 6]);
    g.new_attr_builder()
        .with_data(&h.mass_table[..])
        .create("MassTable")
        .unwrap();
    for (name, x) in [
        ("Time", h.a),
        ("Redshift", 1.0 / h.a - 1.0),
        ("BoxSize", h.box_kpc_h),
        ("Omega0", 0.3),
        ("OmegaLambda", 0.7),
        ("HubbleParam", h.h),
    ] {
        g.new_attr::<f64>()
            .create(name)
            .unwrap()
            .write_scalar(&x)
            .unwrap();
    }
    for (name, x) in [
        ("NumFilesPerSnapshot", h.n_files),
        ("Flag_Entropy_ICs", 0),
        ("Flag_Sfr", 0),
        ("Flag_Cooling", 0),
        ("Flag_Feedback", 0),
    ] {
        g.new_attr::<i32>()
            .create(name)
            .unwrap()
            .write_scalar(&x)
            .unwrap();
    }
}

/// A MUSIC-like IC in GADGET units: gas (type 0, per-particle masses,
/// InternalEnergy) and dark matter (type 1, MassTable mass), float32
/// positions and velocities, uint32 ids.
struct MusicIc {
    gas_pos: Vec<[f32; 3]>,
    gas_vel: Vec<[f32; 3]>,
    gas_mass: Vec<f32>,
    gas_u: Vec<f32>,
    dm_pos: Vec<[f32; 3]>,
    dm_vel: Vec<[f32; 3]>,
    dm_mass: f64,
}

fn music_ic(n_gas: usize, n_dm: usize) -> MusicIc {
    let mut rng = rand_pcg::Pcg64::seed_from_u64(7);
    let mut v3 = |s: f64| [0; 3].map(|_| (s * rng.random::<f64>()) as f32);
    let gas_pos = (0..n_gas).map(|_| v3(100_000.0)).collect();
    let gas_vel = (0..n_gas).map(|_| v3(300.0)).collect();
    let dm_pos = (0..n_dm).map(|_| v3(100_000.0)).collect();
    let dm_vel = (0..n_dm).map(|_| v3(300.0)).collect();
    MusicIc {
        gas_pos,
        gas_vel,
        gas_mass: (0..n_gas).map(|i| 0.01 + 0.001 * i as f32).collect(),
        gas_u: (0..n_gas).map(|i| 10.0 + i as f32).collect(),
        dm_pos,
        dm_vel,
        dm_mass: 0.0625,
    }
}

/// Write particles `[lo, hi)` of each type (gas ids 1.., then dark) to
/// `path` as one file of a set of `n_files`.
fn write_music(path: &std::path::Path, ic: &MusicIc, part: (usize, usize), n_files: i32) {
    let (k, n) = part;
    let ng = ic.gas_pos.len();
    let nd = ic.dm_pos.len();
    let (g0, g1) = (ng * k / n, ng * (k + 1) / n);
    let (d0, d1) = (nd * k / n, nd * (k + 1) / n);
    let file = h5::File::create(path).unwrap();
    write_ic_header(
        &file,
        &IcHeader {
            this: [(g1 - g0) as u32, (d1 - d0) as u32, 0, 0, 0, 0],
            total: [ng as u32, nd as u32, 0, 0, 0, 0],
            mass_table: [0.0, ic.dm_mass, 0.0, 0.0, 0.0, 0.0],
            a: 0.02,
            h: 0.7,
            box_kpc_h: 100_000.0,
            n_files,
        },
    );
    let flat = |v: &[[f32; 3]]| ndarray::Array2::from_shape_fn((v.len(), 3), |(i, j)| v[i][j]);
    let g = file.create_group("PartType0").unwrap();
    let w = |g: &h5::Group, name: &str, a: ndarray::ArrayD<f32>| {
        g.new_dataset_builder().with_data(&a).create(name).unwrap();
    };
    w(&g, "Coordinates", flat(&ic.gas_pos[g0..g1]).into_dyn());
    w(&g, "Velocities", flat(&ic.gas_vel[g0..g1]).into_dyn());
    w(
        &g,
        "Masses",
        ndarray::Array1::from(ic.gas_mass[g0..g1].to_vec()).into_dyn(),
    );
    w(
        &g,
        "InternalEnergy",
        ndarray::Array1::from(ic.gas_u[g0..g1].to_vec()).into_dyn(),
    );
    let ids: Vec<u32> = (g0..g1).map(|i| i as u32 + 1).collect();
    g.new_dataset_builder()
        .with_data(&ids)
        .create("ParticleIDs")
        .unwrap();
    let g = file.create_group("PartType1").unwrap();
    w(&g, "Coordinates", flat(&ic.dm_pos[d0..d1]).into_dyn());
    w(&g, "Velocities", flat(&ic.dm_vel[d0..d1]).into_dyn());
    let ids: Vec<u32> = (d0..d1).map(|i| (ng + i) as u32 + 1).collect();
    g.new_dataset_builder()
        .with_data(&ids)
        .create("ParticleIDs")
        .unwrap();
}

fn ic_opts(msol: f64, kpc: f64) -> GadgetIcOptions {
    GadgetIcOptions {
        units: Units::gasoline(msol, kpc),
        msol_unit: msol,
        kpc_unit: kpc,
        softening: Some(0.5),
    }
}

/// A GADGET IC in MUSIC's conventions comes back in code units as computed
/// here by hand: x = X / h / kpc_unit; m = M 1e10 / h / msol_unit; the
/// peculiar velocity sqrt(a) V km/s over a is the comoving dx/dt, divided
/// by the code velocity L/T with T = sqrt(L^3 / (G M)) from GASOLINE's
/// constants; u = U (km/s)^2 / v_unit^2. Relative 1e-15 (a few ulps):
/// the same products taken in another order; ids, kinds and order exactly.
#[test]
fn gadget_ic_in_music_conventions() {
    let dir = Scratch::new("h5-ic");
    let ic = music_ic(20, 30);
    let f = dir.path("ic.hdf5");
    write_music(&f, &ic, (0, 1), 1);
    let (msol, kpc) = (1e10, 1000.0);
    let got = read_gadget_ic(&f, &ic_opts(msol, kpc)).unwrap();
    let (a, h) = (0.02f64, 0.7f64);
    let l_cm = kpc * 3.085678e21;
    let t_s = (l_cm.powi(3) / (6.67e-8 * msol * 1.99e33)).sqrt();
    let v_unit = l_cm / t_s;
    let p = &got.particles;
    assert_eq!(p.len(), 50);
    assert_eq!(got.a, a);
    let close = |x: f64, y: f64| x == y || ((x - y) / y).abs() < 1e-15;
    for i in 0..50 {
        let (kind, pos, vel, mass) = if i < 20 {
            (
                Kind::Gas,
                ic.gas_pos[i],
                ic.gas_vel[i],
                f64::from(ic.gas_mass[i]),
            )
        } else {
            (Kind::Dark, ic.dm_pos[i - 20], ic.dm_vel[i - 20], ic.dm_mass)
        };
        assert_eq!(p.kind[i], kind);
        assert_eq!(p.id[i], i as u64 + 1);
        for k in 0..3 {
            let x = f64::from(pos[k]) / h / kpc;
            let v = f64::from(vel[k]) * a.sqrt() * 1e5 / a / v_unit;
            assert!(close(p.pos[i][k], x), "{i} {k}: {} {x}", p.pos[i][k]);
            assert!(close(p.vel[i][k], v), "{i} {k}: {} {v}", p.vel[i][k]);
        }
        assert!(close(p.mass[i], mass * 1e10 / h / msol));
        assert_eq!(p.eps[i], 0.5);
        if kind == Kind::Gas {
            let u = f64::from(ic.gas_u[i]) * 1e10 / (v_unit * v_unit);
            assert!(close(p.gas.as_ref().unwrap().u[i], u));
        }
    }
    assert!(close(got.box_size, 100_000.0 / h / kpc));
    assert!(
        got.log.iter().any(|l| l.contains("velocities")),
        "{:?}",
        got.log
    );
    // run.input detection: the same file through read_hdf5_input.
    match read_hdf5_input(&f, Some(&ic_opts(msol, kpc))).unwrap() {
        Hdf5Input::Gadget(g) => assert_eq!(g, got),
        other => panic!("{other:?}"),
    }
}

/// A set of three files gives exactly (bit for bit) the particles of the
/// one-file IC; naming any file of the set reads the whole set.
#[test]
fn gadget_ic_multi_file() {
    let dir = Scratch::new("h5-ic-multi");
    let ic = music_ic(31, 47);
    let one = dir.path("one.hdf5");
    write_music(&one, &ic, (0, 1), 1);
    for k in 0..3 {
        write_music(&dir.path(&format!("ic.{k}.hdf5")), &ic, (k, 3), 3);
    }
    let want = read_gadget_ic(&one, &ic_opts(1e10, 1.0)).unwrap();
    for start in ["ic.0.hdf5", "ic.2.hdf5"] {
        let got = read_gadget_ic(dir.path(start), &ic_opts(1e10, 1.0)).unwrap();
        assert_eq!(got.particles, want.particles, "{start}");
    }
    // A missing member of the set is an error naming it.
    std::fs::remove_file(dir.path("ic.1.hdf5")).unwrap();
    let e = read_gadget_ic(dir.path("ic.0.hdf5"), &ic_opts(1e10, 1.0)).unwrap_err();
    assert!(e.to_string().contains("ic.1.hdf5"), "{e}");
}

/// `set_file_name` puts the file index before the extension, as GADGET
/// names its sets.
#[test]
fn set_file_names() {
    let n = |p: &str, k| set_file_name(p, k).to_string_lossy().into_owned();
    assert_eq!(n("out/s.000004.hdf5", 1), "out/s.000004.1.hdf5");
    assert_eq!(n("s.h5", 0), "s.0.h5");
    assert_eq!(n("snap_004", 2), "snap_004.2.hdf5");
}

/// A two-file set written by hand (the kinds split unevenly, every star in
/// file 0, each file's particles in reverse id order) reads, given either
/// file or the base name with or without `.hdf5`, as the one-file snapshot
/// of the same store (each kind in id order), bit for bit. A missing
/// file, inconsistent totals and a file of another snapshot are errors
/// naming the file.
#[test]
fn a_two_file_set_reads_as_the_one_file_snapshot() {
    let dir = Scratch::new("h5-set");
    let (p, s) = mixed_store(40, 50, 30);
    let params = [("run.dt".to_string(), "0.01".to_string())];
    fn opts<'a>(
        stars: Option<&'a StarFields>,
        parameters: &'a [(String, String)],
    ) -> Hdf5WriteOptions<'a> {
        Hdf5WriteOptions {
            stars,
            units: Some(Units::gasoline(1e10, 1.0)),
            parameters,
            ..Default::default()
        }
    }
    let h = header(0.5, true);
    write_hdf5_snapshot(dir.path("one.hdf5"), &h, &p, &opts(Some(&s), &params)).unwrap();
    let want = read_hdf5_snapshot(dir.path("one.hdf5")).unwrap();
    assert_eq!(want.particles.len(), 120);
    // File 0: the stars and every third other particle; file 1 the rest.
    let in_file0 = |i: usize| p.kind[i] == Kind::Star || i.is_multiple_of(3);
    let total = [40, 50, 0, 0, 30, 0];
    let write_part = |k: usize, files: usize, total: [u64; 6], h: &SnapshotHeader| {
        let idx: Vec<usize> = (0..p.len())
            .rev()
            .filter(|&i| in_file0(i) == (k == 0))
            .collect();
        let records: Vec<_> = idx.iter().map(|&i| p.record(i)).collect();
        let sub = Particles::from_records(&records);
        let stars = StarFields {
            metals: idx.iter().map(|&i| s.metals[i]).collect(),
            tform: idx.iter().map(|&i| s.tform[i]).collect(),
        };
        let part = FilePart {
            index: k,
            files,
            total,
        };
        let stars = (k == 0).then_some(&stars);
        write_hdf5_snapshot_part(
            dir.path(&format!("set.{k}.hdf5")),
            h,
            &sub,
            &opts(stars, &params),
            &part,
        )
    };
    for k in 0..2 {
        write_part(k, 2, total, &h).unwrap();
    }
    for name in ["set.0.hdf5", "set.1.hdf5", "set.hdf5", "set"] {
        assert!(is_hdf5(dir.path(name)), "{name}");
        let got = read_hdf5_snapshot(dir.path(name)).unwrap();
        assert_eq!(got, want, "{name}");
        match read_hdf5_input(dir.path(name), None).unwrap() {
            Hdf5Input::Snapshot(got) => assert_eq!(got, want, "{name}"),
            other => panic!("{other:?}"),
        }
    }
    let err = |name: &str| read_hdf5_snapshot(dir.path(name)).unwrap_err().to_string();

    // Another snapshot's file 1 (another time).
    write_part(1, 2, total, &header(0.25, true)).unwrap();
    let e = err("set.hdf5");
    assert!(e.contains("set.1.hdf5") && e.contains("header"), "{e}");
    // File 1 says the set has more gas than file 0 says.
    write_part(1, 2, [41, 50, 0, 0, 30, 0], &h).unwrap();
    let e = err("set.0.hdf5");
    assert!(
        e.contains("set.1.hdf5") && e.contains("NumPart_Total"),
        "{e}"
    );
    // Both say 41 gas particles; the files hold 40.
    write_part(0, 2, [41, 50, 0, 0, 30, 0], &h).unwrap();
    let e = err("set.1.hdf5");
    assert!(
        e.contains("set.0.hdf5") && e.contains("hold [40, 50, 0, 0, 30, 0]"),
        "{e}"
    );
    // A set of three of which two files exist.
    for k in 0..2 {
        write_part(k, 3, total, &h).unwrap();
    }
    let e = err("set");
    assert!(e.contains("set.2.hdf5") && e.contains("missing"), "{e}");
    // A single file whose totals exceed what it holds.
    write_part(0, 1, total, &h).unwrap();
    let e = err("set.0.hdf5");
    assert!(
        e.contains("set.0.hdf5") && e.contains("NumFilesPerSnapshot is 1"),
        "{e}"
    );
    // A writer's part that holds more than the set's total is refused.
    let e = write_part(0, 2, [0; 6], &h).unwrap_err().to_string();
    assert!(e.contains("more than the set's total"), "{e}");
}

// ------------------------------------------------------------ bad files

fn good_snapshot(dir: &Scratch) -> std::path::PathBuf {
    let (p, s) = mixed_store(10, 20, 5);
    let f = dir.path("good.hdf5");
    write_hdf5_snapshot(
        &f,
        &header(1.0, false),
        &p,
        &Hdf5WriteOptions {
            stars: Some(&s),
            ..Default::default()
        },
    )
    .unwrap();
    f
}

/// Truncated and corrupted files are errors naming the file (and, where
/// the library gets that far, the object); never a panic.
#[test]
fn truncated_and_corrupted_files_are_errors() {
    let dir = Scratch::new("h5-bad");
    let good = good_snapshot(&dir);
    let bytes = std::fs::read(&good).unwrap();
    for cut in [0, 7, 100, bytes.len() / 2, bytes.len() - 1] {
        let f = dir.path(&format!("cut{cut}.hdf5"));
        std::fs::write(&f, &bytes[..cut]).unwrap();
        let e = read_hdf5_snapshot(&f).unwrap_err();
        assert!(e.to_string().contains(&*f.to_string_lossy()), "{e}");
        assert!(
            matches!(e, IoError::Hdf5 { .. } | IoError::Layout { .. }),
            "{e:?}"
        );
    }
    // Flip bytes throughout the file (a seeded sample): an error or the
    // same particles back (a flipped byte in unused space), never a panic.
    let mut rng = rand_pcg::Pcg64::seed_from_u64(3);
    let mut errors = 0;
    for k in 0..200 {
        let mut b = bytes.clone();
        let at = rng.random_range(0..b.len());
        b[at] ^= 1 << rng.random_range(0..8);
        let f = dir.path(&format!("flip{k}.hdf5"));
        std::fs::write(&f, &b).unwrap();
        if let Err(e) = read_hdf5_snapshot(&f) {
            errors += 1;
            assert!(e.to_string().contains(&*f.to_string_lossy()), "{e}");
        }
        std::fs::remove_file(&f).unwrap();
    }
    eprintln!("{errors} of 200 single-bit flips were reported as errors");
    // Most flips land in data (changing a value) or unused bytes; some must
    // hit structure, and those are errors.
    assert!(errors > 0, "no flip of 200 was noticed");
}

/// Wrong layouts name the dataset or attribute.
#[test]
fn wrong_layouts_name_the_object() {
    let dir = Scratch::new("h5-layout");
    let good = good_snapshot(&dir);
    type Edit = fn(&h5::File);
    let cases: [(&str, Edit, &str); 6] = [
        (
            "huge-count",
            |f| {
                // A count no memory could hold: refused by the shape check,
                // before anything is allocated for it.
                let g = f.group("Header").unwrap();
                g.delete_attr("NumPart_ThisFile").unwrap();
                g.new_attr_builder()
                    .with_data(&[10u64, 1 << 40, 0, 0, 5, 0][..])
                    .create("NumPart_ThisFile")
                    .unwrap();
            },
            "/PartType1/ParticleIDs: shape [20], the header's counts need [1099511627776]",
        ),
        (
            "no-masses",
            |f| f.unlink("PartType1/Masses").unwrap(),
            "/PartType1/Masses: missing dataset",
        ),
        (
            "short-coords",
            |f| {
                f.unlink("PartType0/Coordinates").unwrap();
                let a = ndarray::Array2::<f64>::zeros((9, 3));
                f.group("PartType0")
                    .unwrap()
                    .new_dataset_builder()
                    .with_data(&a)
                    .create("Coordinates")
                    .unwrap();
            },
            "/PartType0/Coordinates: shape [9, 3]",
        ),
        (
            "nan-velocity",
            |f| {
                let d = f.dataset("PartType1/Velocities").unwrap();
                let mut v: ndarray::Array2<f64> = d.read_2d().unwrap();
                v[[4, 1]] = f64::NAN;
                d.write(&v).unwrap();
            },
            "/PartType1/Velocities: row 4: not finite",
        ),
        (
            "no-header",
            |f| f.unlink("Header").unwrap(),
            "/Header: missing group",
        ),
        (
            "negative-mass",
            |f| {
                let d = f.dataset("PartType4/Masses").unwrap();
                let mut v: ndarray::Array1<f64> = d.read_1d().unwrap();
                v[2] = -1.0;
                d.write(&v).unwrap();
            },
            "/PartType4/Masses: row 2: must be positive",
        ),
    ];
    for (name, edit, want) in cases {
        let f = dir.path(&format!("{name}.hdf5"));
        std::fs::copy(&good, &f).unwrap();
        {
            let file = h5::File::open_rw(&f).unwrap();
            edit(&file);
        }
        let e = read_hdf5_snapshot(&f).unwrap_err();
        let msg = e.to_string();
        assert!(msg.contains(want), "{name}: {msg}");
        assert!(msg.contains(&*f.to_string_lossy()), "{name}: {msg}");
    }
    // A GADGET IC is not a benzine snapshot, and without units cannot be
    // converted: both errors say so.
    let ic = dir.path("ic.hdf5");
    write_music(&ic, &music_ic(2, 2), (0, 1), 1);
    let e = read_hdf5_snapshot(&ic).unwrap_err().to_string();
    assert!(e.contains("not a benzine snapshot"), "{e}");
    let e = read_hdf5_input(&ic, None).unwrap_err().to_string();
    assert!(e.contains("unit system"), "{e}");
    // A Tipsy file is not HDF5.
    let t = dir.path("x.std");
    std::fs::write(&t, crate::common::synthetic_tipsy(2, 3)).unwrap();
    let e = read_hdf5_snapshot(&t).unwrap_err();
    assert!(matches!(e, IoError::Hdf5 { .. }), "{e:?}");
}
