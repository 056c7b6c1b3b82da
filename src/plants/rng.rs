//! The generators' random stream: SplitMix64, so a seed gives the same
//! plant on every machine and thread count.

/// A sequential random stream.
#[derive(Clone, Debug)]
pub struct Rng {
    state: u64,
}

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng {
            state: seed ^ 0x05EE_D0F7_BEE5_u64,
        }
    }

    pub fn next_u64(&mut self) -> u64 {
        self.state = self.state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }

    /// Uniform in [-1, 1): the paper's `rand(-1, 1)` variations.
    pub fn signed(&mut self) -> f32 {
        2.0 * self.unit() - 1.0
    }

    /// `value + rand(-1, 1) * variation`.
    pub fn vary(&mut self, value: f32, variation: f32) -> f32 {
        if variation == 0.0 {
            return value;
        }
        value + self.signed() * variation
    }
}

/// Whether card `index` survives thinning to `keep` (a hash of the index,
/// so coarser levels keep a nested subset).
pub fn keeps_card(index: u64, keep: f32) -> bool {
    if keep >= 1.0 {
        return true;
    }
    let mut r = Rng::new(index.wrapping_mul(0x6C65_6166));
    r.unit() < keep
}
