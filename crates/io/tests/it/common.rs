//! Helpers shared by the integration tests.

use std::path::PathBuf;
use std::sync::atomic::{AtomicU64, Ordering};

/// The reference file `rel`, or `None` when the reference data is absent
/// outside CI (the skip is recorded; under CI, or with the folder present
/// but the file not, the test fails): see [`benzine_testdata`].
pub fn reference(rel: &str) -> Option<PathBuf> {
    benzine_testdata::reference(rel)
}

/// The bytes of a valid standard (big-endian) Tipsy file of `n_gas` gas
/// particles then `n_dark` dark ones, seeded: the base that the tests of
/// bad input break, made here so that they need no reference data.
pub fn synthetic_tipsy(n_gas: usize, n_dark: usize) -> Vec<u8> {
    use benzine_io::tipsy::{TipsyWriteOptions, write_tipsy};
    use benzine_particles::{Kind, Particles};
    use rand::{Rng, SeedableRng};
    let mut rng = rand_pcg::Pcg64::seed_from_u64(20260716);
    let mut p = Particles::new();
    for i in 0..n_gas + n_dark {
        let kind = if i < n_gas { Kind::Gas } else { Kind::Dark };
        let x = [0; 3].map(|_| rng.random::<f64>() - 0.5);
        let v = [0; 3].map(|_| 0.1 * (rng.random::<f64>() - 0.5));
        p.push(kind, i as u64, x, v, 1.0 / (n_gas + n_dark) as f64, 0.01);
    }
    if let Some(g) = p.gas.as_mut() {
        for i in 0..n_gas {
            g.u[i] = 1.0 + rng.random::<f64>();
            g.rho[i] = 1.0 + rng.random::<f64>();
            g.h[i] = 0.05;
            g.metals[i] = 0.02;
        }
    }
    let dir = Scratch::new("synthetic");
    let f = dir.path("synthetic.std");
    write_tipsy(&f, 0.5, &p, &TipsyWriteOptions::default()).unwrap();
    let b = std::fs::read(&f).unwrap();
    assert_eq!(b.len(), 32 + 48 * n_gas + 36 * n_dark);
    b
}

static SCRATCH: AtomicU64 = AtomicU64::new(0);

/// A fresh directory under the system temp dir, removed on drop.
pub struct Scratch(pub PathBuf);

impl Scratch {
    pub fn new(name: &str) -> Scratch {
        let n = SCRATCH.fetch_add(1, Ordering::Relaxed);
        let d =
            std::env::temp_dir().join(format!("benzine-io-it-{}-{name}-{n}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        Scratch(d)
    }

    pub fn path(&self, file: &str) -> PathBuf {
        self.0.join(file)
    }

    /// The names of the files in the directory, sorted.
    pub fn listing(&self) -> Vec<String> {
        let mut v: Vec<String> = std::fs::read_dir(&self.0)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }
}

impl Drop for Scratch {
    fn drop(&mut self) {
        let _ = std::fs::remove_dir_all(&self.0);
    }
}

/// The big-endian f32 at byte `offset` of `b`, decoded by hand.
pub fn be_f32(b: &[u8], offset: usize) -> f64 {
    f64::from(f32::from_be_bytes(
        b[offset..offset + 4].try_into().unwrap(),
    ))
}

/// The big-endian i32 at byte `offset` of `b`.
pub fn be_i32(b: &[u8], offset: usize) -> i32 {
    i32::from_be_bytes(b[offset..offset + 4].try_into().unwrap())
}
