//! The hash of the read caches' line maps, keyed by `(rank, line)`.
//!
//! The standard library's default (SipHash, randomly keyed) guards against
//! keys an adversary chooses; these keys are small integers the walk
//! makes, so a multiply-rotate hash does (FxHash's recipe). The SipHash
//! look-ups were 2 % of a rank's samples in the 10^6 Plummer walk on 2
//! ranks (docs/parallel.md, "Sums in registers").
//! The hash decides only where a line sits in a map, never a value, so
//! results are the same bits.

use std::hash::{BuildHasherDefault, Hasher};

/// A multiply-rotate [`Hasher`] for integer keys.
#[derive(Default)]
pub(crate) struct LineHasher(u64);

/// FxHash's multiplier (an odd constant with well-mixed bits).
const K: u64 = 0x51_7c_c1_b7_27_22_0a_95;

impl LineHasher {
    #[inline]
    fn add(&mut self, x: u64) {
        self.0 = (self.0.rotate_left(5) ^ x).wrapping_mul(K);
    }
}

impl Hasher for LineHasher {
    #[inline]
    fn finish(&self) -> u64 {
        self.0
    }

    #[inline]
    fn write(&mut self, bytes: &[u8]) {
        for chunk in bytes.chunks(8) {
            let mut b = [0u8; 8];
            b[..chunk.len()].copy_from_slice(chunk);
            self.add(u64::from_le_bytes(b));
        }
    }

    #[inline]
    fn write_usize(&mut self, x: usize) {
        self.add(x as u64);
    }

    #[inline]
    fn write_u64(&mut self, x: u64) {
        self.add(x);
    }
}

/// A `HashMap` keyed by `(rank, line)` with [`LineHasher`].
pub(crate) type LineHashMap<V> =
    std::collections::HashMap<(usize, usize), V, BuildHasherDefault<LineHasher>>;

#[cfg(test)]
mod tests {
    use super::*;
    use std::hash::BuildHasher;

    /// Neighbouring lines of one rank, and one line of neighbouring ranks,
    /// hash apart (in the top 7 bits too, which the map's control bytes
    /// use), and the map finds what it holds.
    #[test]
    fn spreads_neighbouring_keys() {
        let b = BuildHasherDefault::<LineHasher>::default();
        let mut seen = std::collections::HashSet::new();
        let mut top = std::collections::HashSet::new();
        for rank in 0..4usize {
            for line in 0..256usize {
                let h = b.hash_one((rank, line));
                assert!(seen.insert(h), "({rank}, {line}) collides");
                top.insert(h >> 57);
            }
        }
        // 1024 keys over 128 values of the top 7 bits: all of them used.
        assert_eq!(top.len(), 128);
        let mut m: LineHashMap<usize> = LineHashMap::default();
        for k in 0..1000 {
            m.insert((k % 3, k), k);
        }
        assert!((0..1000).all(|k| m.get(&(k % 3, k)) == Some(&k)));
    }
}
