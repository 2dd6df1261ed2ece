//! A counter-based random stream per particle: SplitMix64 (Steele, Lea &
//! Flood 2014) started from a mix of the seed and the particle's index, so
//! every particle's draws are a pure function of `(seed, index)` and a set
//! generated on any number of threads is the same bits.

/// SplitMix64's finaliser: a bijective mix of 64 bits.
fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// The random stream of one particle.
pub(crate) struct Stream {
    state: u64,
}

impl Stream {
    /// The stream of particle `index` of a set seeded by `seed`; `salt`
    /// tells apart independent sets made from one seed.
    pub(crate) fn new(seed: u64, salt: u64, index: u64) -> Stream {
        Stream {
            state: mix64(mix64(seed ^ mix64(salt)) ^ index),
        }
    }

    /// The next 64 random bits (SplitMix64's step).
    fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A uniform double in [0, 1) (the top 53 bits).
    pub(crate) fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// A point uniform on the unit sphere (z uniform in [-1, 1), azimuth
    /// uniform: Archimedes).
    pub(crate) fn unit_vector(&mut self) -> [f64; 3] {
        let z = 2.0 * self.uniform() - 1.0;
        let phi = std::f64::consts::TAU * self.uniform();
        let s = (1.0 - z * z).max(0.0).sqrt();
        [s * phi.cos(), s * phi.sin(), z]
    }
}
