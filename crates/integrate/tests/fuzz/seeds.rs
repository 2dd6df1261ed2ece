//! The seed files: small valid files of every format, made by benzine's
//! own writers (Tipsy, arrays, checkpoints, TOML) or written out by hand
//! (GASOLINE `.param`, as GASOLINE's test problems write them), each with
//! its structural boundaries.

use std::path::Path;

use benzine_integrate::checkpoint::{self, Checkpoint, CosmicEnergy};
use benzine_integrate::params::Params;
use benzine_io::tipsy::{
    Endian, HEADER_BYTES, StarFields, TipsyWriteOptions, record_bytes, write_tipsy,
};
use benzine_io::tipsy_array::{VectorLayout, write_scalar_array, write_vector_array};
use benzine_particles::{Kind, Particles, Rung};

use crate::mutate::Seed;

/// A store with `counts` gas, dark and star particles, every field set to
/// a distinct plausible value.
fn store(counts: [usize; 3]) -> Particles {
    let mut p = Particles::new();
    let mut id = 0u64;
    for (kind, n) in [Kind::Gas, Kind::Dark, Kind::Star].into_iter().zip(counts) {
        for k in 0..n {
            let x = 0.1 * (id as f64 + 1.0);
            p.push(
                kind,
                id,
                [x, -x, 0.5 * x],
                [0.01 * x, 0.0, -0.02],
                0.25 + x,
                0.01,
            );
            let i = p.len() - 1;
            p.pot[i] = -1.0 - x;
            p.acc[i] = [x, 2.0 * x, -x];
            p.rung[i] = Rung((k % 3) as u8);
            if let Some(g) = p.gas.as_mut()
                && kind == Kind::Gas
            {
                g.u[i] = 1.5 + x;
                g.rho[i] = 2.0 * x;
                g.h[i] = 0.05 + x;
                g.metals[i] = 0.02;
                g.u_pred[i] = g.u[i];
                g.vel_pred[i] = p.vel[i];
            }
            id += 1;
        }
    }
    p
}

/// The header and record boundaries of a Tipsy file with `counts`.
fn tipsy_boundaries(counts: [usize; 3], header: usize) -> Vec<usize> {
    let mut b: Vec<usize> = (0..=header).step_by(4).collect();
    let mut at = header;
    for (kind, n) in [Kind::Gas, Kind::Dark, Kind::Star].into_iter().zip(counts) {
        for _ in 0..n {
            at += record_bytes(kind) as usize;
            b.push(at);
        }
    }
    b
}

/// Tipsy snapshots: every kind, both byte orders, one kind at a time, no
/// particles, and the 28-byte header without its pad.
pub fn tipsy(dir: &Path) -> Vec<Seed> {
    let mut out = Vec::new();
    let cases: [([usize; 3], Endian); 6] = [
        ([3, 4, 2], Endian::Big),
        ([3, 4, 2], Endian::Little),
        ([0, 5, 0], Endian::Big),
        ([4, 0, 0], Endian::Little),
        ([0, 0, 3], Endian::Big),
        ([0, 0, 0], Endian::Big),
    ];
    for (counts, endian) in cases {
        let p = store(counts);
        let n = p.len();
        let stars = StarFields {
            metals: vec![0.01; n],
            tform: vec![0.5; n],
        };
        let file = dir.join("seed.std");
        let opts = TipsyWriteOptions {
            endian,
            stars: Some(&stars),
            ..TipsyWriteOptions::default()
        };
        write_tipsy(&file, 0.5, &p, &opts).expect("writing a Tipsy seed");
        let bytes = std::fs::read(&file).expect("reading a Tipsy seed back");
        let name = format!("tipsy {counts:?} {endian:?}");
        if counts == [3, 4, 2] && endian == Endian::Big {
            // The same file with the 28-byte header some 32-bit compilers wrote.
            let mut short = bytes.clone();
            short.drain(28..HEADER_BYTES as usize);
            out.push(Seed {
                name: format!("{name} unpadded"),
                bytes: short,
                boundaries: tipsy_boundaries(counts, 28),
            });
        }
        out.push(Seed {
            name,
            bytes,
            boundaries: tipsy_boundaries(counts, HEADER_BYTES as usize),
        });
    }
    out
}

/// Line starts of a text file: where cuts fall between lines.
fn line_starts(bytes: &[u8]) -> Vec<usize> {
    let mut b = vec![0];
    b.extend(
        bytes
            .iter()
            .enumerate()
            .filter(|&(_, &c)| c == b'\n')
            .map(|(i, _)| i + 1),
    );
    b
}

fn text_seed(name: impl Into<String>, bytes: Vec<u8>) -> Seed {
    Seed {
        name: name.into(),
        boundaries: line_starts(&bytes),
        bytes,
    }
}

/// Tipsy ASCII arrays: scalar, vector in both layouts, and empty.
pub fn arrays(dir: &Path) -> Vec<Seed> {
    let file = dir.join("seed.arr");
    let mut out = Vec::new();
    let scalars = [-8.096_999_991_602_22, 1.0e-30, 3.5, 0.0, 12345.678];
    write_scalar_array(&file, &scalars).expect("writing a scalar seed");
    out.push(text_seed("scalar array", std::fs::read(&file).unwrap()));
    let vectors = [[1.0, -2.0, 3.0e5], [0.5, 0.25, -0.125], [7.0, 8.0, 9.0]];
    for layout in [VectorLayout::Blocked, VectorLayout::Interleaved] {
        write_vector_array(&file, &vectors, layout).expect("writing a vector seed");
        out.push(text_seed(
            format!("vector array {layout:?}"),
            std::fs::read(&file).unwrap(),
        ));
    }
    out.push(text_seed("empty array", b"0\n".to_vec()));
    out
}

/// Checkpoints of constructed states: every kind on two ranks, dark
/// matter on one, and no particles.
pub fn checkpoints() -> Vec<Seed> {
    let mut out = Vec::new();
    for (counts, ranks) in [
        ([2, 3, 1], vec![4u64, 2]),
        ([0, 3, 0], vec![3]),
        ([0, 0, 0], vec![0]),
    ] {
        let mut params = Params::default();
        params.run.max_rung = 3;
        let p = store(counts);
        let c = Checkpoint {
            params,
            step: 7,
            time: 0.875,
            t_start: 0.0,
            dt: 0.125,
            cosmic: CosmicEnergy {
                integral: 0.5,
                a_prev: 0.25,
                u_prev: -1.0,
                thermal_from_work: 0.0625,
            },
            rank_counts: ranks,
            records: p.to_records(),
        };
        let bytes = checkpoint::encode(&c);
        // The fixed header's words (112 bytes, version 5), then the start of the particle
        // records and each record, then the checksum.
        let mut boundaries: Vec<usize> = (0..=112 + 8 * c.rank_counts.len()).step_by(4).collect();
        let rec = std::mem::size_of::<benzine_particles::ParticleRecord>();
        let records_at = bytes.len() - 8 - rec * c.records.len();
        boundaries.extend((0..=c.records.len()).map(|k| records_at + k * rec));
        boundaries.push(bytes.len() - 8);
        boundaries.push(bytes.len());
        out.push(Seed {
            name: format!("checkpoint {counts:?} on {} ranks", c.rank_counts.len()),
            bytes,
            boundaries,
        });
    }
    out
}

/// TOML parameter files: the writer's full file, the example's style, and
/// one with every table and optional value set.
pub fn toml() -> Vec<Seed> {
    let mut out = vec![text_seed(
        "toml defaults",
        Params::default().to_toml_string().into_bytes(),
    )];
    out.push(text_seed(
        "toml plummer",
        b"# A Plummer sphere\n[run]\ninput = \"plummer.std\"\noutput = \"plummer\"\n\
          n_steps = 240\ndt = 0.125\nmax_rung = 5\neta = 0.1\neps_acc_step = true\n\
          output_interval = 40\ncheckpoint_interval = 80\nlog_interval = 4\n\n\
          [gravity]\ntheta = 0.7\norder = 4\nsoftening = 0.01\n"
            .to_vec(),
    ));
    out.push(text_seed(
        "toml comoving gas",
        b"[run]\ninput = \"ic.std\"\nn_steps = 10\ndt = 0.01\nthreads = 2\n\n\
          [gravity]\ntheta = 0.5\nperiodic = 1.0\nn_replicas = 1\n\n\
          [cosmology]\ncomoving = true\nhubble0 = 2.894405\nomega_matter = 1.0\n\
          redshift_final = 0.0\n\n\
          [gas]\nenabled = true\nn_smooth = 64\ngamma = 1.4\ngas_const = 0.4\n\
          kernel = \"wendland_c2\"\n"
            .to_vec(),
    ));
    out.push(text_seed(
        "toml sph box",
        b"[run]\nn_steps = 0\n[gravity]\nenabled = false\n\
          [gas]\nenabled = true\nperiodic_box = [30.0, 2.0, 2.0]\n"
            .to_vec(),
    ));
    out
}

/// GASOLINE `.param` files in the style of its test problems.
pub fn gasoline() -> Vec<Seed> {
    vec![
        text_seed(
            "param shock tube",
            b"# a shock tube\nbPeriodic\t= 1\nbParaRead\t= 1\ndTheta\t\t= 0.55\n\
              nReplicas = 1\nachInFile\t= shocktube.std\nachOutName = shocktube\n\
              bViscosityLimiter = 1\ndConstAlpha = 2\nnSmooth = 64\nbKDK = 1\n\
              iMaxRung = 1\ndEta = 0.3\nbStandard = 1\nbDoGravity = 0\nbComove = 0\n\
              bCannonical = 1\niGasModel = 0\ndxPeriod = 30.0\ndyPeriod = 2.0\n\
              dzPeriod = 2.0\ndConstGamma = 1.4\ndGasConst = 0.4\ndMeanMolWeight = 1.0\n\
              nSteps = 400\ndDelta = 0.01\niOutInterval = 100\niLogInterval = 1\n"
                .to_vec(),
        ),
        text_seed(
            "param cosmology",
            b"achInFile = \"ic.std\"\nachOutName = \"cosmo\"  # quoted\nbComove = 1\n\
              dHubble0 = 2.894405\ndOmega0 = 1.0\ndRedTo = 0.0\nnSteps = 16\n\
              bPeriodic = 1\ndPeriod = 1.0\ndTheta = 0.7\niOrder = 4\ndSoft = 0.001\n\
              dMsolUnit = 1e15\ndKpcUnit = 1e5\nbDoGas = 1\niMaxRung = 5\n\
              bFastGas = 0\nbGasAdiabatic = 1\nnThreads = 2\n"
                .to_vec(),
        ),
        text_seed(
            "param gravity",
            b"achInFile = lambs.std\nnSteps = 0\ndDelta = 0\ndTheta = 0.8\n\
              bDoGas = 0\niCheckInterval = 10\nbOverwrite = 1\n"
                .to_vec(),
        ),
    ]
}

/// HDF5 snapshots in the GADGET/SWIFT layout (benzine's writer): every
/// kind with units and parameters, dark matter alone, gzip-compressed
/// chunks and plain ones. None on a build without the `hdf5` feature (the
/// test says so).
pub fn hdf5(dir: &Path) -> Vec<Seed> {
    use benzine_io::gadget_hdf5::{ENABLED, Hdf5WriteOptions, SnapshotHeader, write_hdf5_snapshot};
    use benzine_io::units::Units;
    if !ENABLED {
        return Vec::new();
    }
    let params = [("run.dt".to_string(), "0.01".to_string())];
    let mut out = Vec::new();
    for (counts, compression, comoving) in [
        ([3, 4, 2], 0u8, false),
        ([3, 4, 2], 4, true),
        ([0, 5, 0], 1, false),
    ] {
        let p = store(counts);
        let n = p.len();
        let stars = StarFields {
            metals: vec![0.01; n],
            tform: vec![0.5; n],
        };
        let header = SnapshotHeader {
            time: 0.5,
            comoving,
            box_size: 4.0,
            omega0: 0.3,
            omega_lambda: 0.7,
            hubble_param: 0.7,
        };
        let opts = Hdf5WriteOptions {
            units: Some(Units::gasoline(1e10, 1.0)),
            compression,
            parameters: &params,
            stars: Some(&stars),
            ..Hdf5WriteOptions::default()
        };
        let file = dir.join("seed.hdf5");
        write_hdf5_snapshot(&file, &header, &p, &opts).expect("writing an HDF5 seed");
        let bytes = std::fs::read(&file).expect("reading an HDF5 seed back");
        // HDF5's structure is a tree of objects at offsets the file states;
        // the superblock (its first 96 bytes or so) and every 512th byte
        // stand in for them.
        let boundaries: Vec<usize> = (0..96)
            .step_by(8)
            .chain((96..bytes.len()).step_by(512))
            .collect();
        out.push(Seed {
            name: format!("hdf5 {counts:?} gzip {compression} comoving {comoving}"),
            bytes,
            boundaries,
        });
    }
    out
}
