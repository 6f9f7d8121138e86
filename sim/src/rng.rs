//! The simulation's random numbers: a seeded SplitMix64 that is part of the saved state, so a
//! restored world draws the same numbers as the original.

use serde::{Deserialize, Serialize};

#[derive(Debug, Clone, PartialEq, Eq, Serialize, Deserialize)]
pub struct SimRng(u64);

impl SimRng {
    pub fn new(seed: u64) -> Self {
        Self(seed)
    }

    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// A stream of its own for `key` (say a tick, an entity and a call), drawn from this
    /// generator's state without advancing it: work that runs on any thread, in any order,
    /// draws the same numbers as long as each piece has its own key.
    pub fn fork(&self, key: [u64; 3]) -> Self {
        let mut seed = Self(self.0);
        for k in key {
            seed = Self(seed.next_u64() ^ k);
        }
        Self(seed.next_u64())
    }

    /// Uniform in [0, 1).
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.f64()
    }
}
