//! Deterministic random streams (docs/model.md §2.2): FNV-1a-64 seeds and SplitMix64.
//!
//! Every random number in prfit comes from a stream seeded by the data it
//! serves (structure name, parameter vector, purpose, indices), never from
//! global or thread-local state, so results are reproducible bit for bit.

/// FNV-1a 64-bit hasher over bytes, defined with the model identifier in `prfit-vocab`.
pub use prfit_vocab::Fnv1a64;

/// SplitMix64 generator (docs/model.md §2.2).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct SplitMix64 {
    state: u64,
}

impl SplitMix64 {
    /// A stream starting at `seed`.
    pub const fn new(seed: u64) -> Self {
        Self { state: seed }
    }

    /// The current state; [`SplitMix64::new`] of it continues the stream (checkpoints).
    pub const fn state(&self) -> u64 {
        self.state
    }

    /// One SplitMix64 mixing step applied to `z` (without advancing a stream).
    #[inline]
    pub const fn mix(mut z: u64) -> u64 {
        z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Derives a sub-stream: `z ← splitmix(z ⊕ v)` for each `v` (docs/model.md §2.2).
    pub fn derive(seed: u64, path: &[u64]) -> Self {
        let z = path.iter().fold(seed, |z, &v| Self::mix(z ^ v));
        Self::new(z)
    }

    /// Next 64 random bits.
    #[inline]
    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)`: `u = (z >> 11)·2⁻⁵³`.
    #[inline]
    pub fn next_f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 * (1.0 / (1u64 << 53) as f64)
    }

    /// Uniform in `[lo, hi)`.
    #[inline]
    pub fn uniform(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.next_f64()
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn known_vectors() {
        // FNV-1a-64 of "a" and SplitMix64(0) first output are published constants.
        assert_eq!(Fnv1a64::hash(b"a"), 0xaf63_dc4c_8601_ec8c);
        assert_eq!(SplitMix64::new(0).next_u64(), 0xe220_a839_7b1d_cdaf);
        assert_eq!(SplitMix64::mix(0), 0xe220_a839_7b1d_cdaf);
    }

    #[test]
    fn unit_interval() {
        let mut s = SplitMix64::new(42);
        for _ in 0..1000 {
            let u = s.next_f64();
            assert!((0.0..1.0).contains(&u));
        }
    }
}
