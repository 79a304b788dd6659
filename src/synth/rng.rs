//! Small deterministic random numbers: a SplitMix64 stream for scene generation and a stateless
//! hash for per-pixel noise, so every render is a pure function of (seed, frame, pixel).

/// SplitMix64 generator: fast, 64-bit state, good enough for procedural content.
#[derive(Debug, Clone)]
pub struct Rng(u64);

impl Rng {
    /// A generator for `seed`.
    pub fn new(seed: u64) -> Self {
        Self(seed ^ 0x9E37_79B9_7F4A_7C15)
    }

    /// Next raw 64-bit value.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        mix64(self.0)
    }

    /// Uniform in [0, 1).
    pub fn unit(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in [lo, hi).
    pub fn range(&mut self, lo: f64, hi: f64) -> f64 {
        lo + (hi - lo) * self.unit()
    }

    /// Uniform integer in [0, n).
    pub fn below(&mut self, n: usize) -> usize {
        ((self.unit() * n as f64) as usize).min(n.saturating_sub(1))
    }

    /// True with probability `p`.
    pub fn chance(&mut self, p: f64) -> bool {
        self.unit() < p
    }

    /// A random RGB colour with components in [lo, hi].
    pub fn colour(&mut self, lo: f64, hi: f64) -> [f32; 3] {
        [
            self.range(lo, hi) as f32,
            self.range(lo, hi) as f32,
            self.range(lo, hi) as f32,
        ]
    }
}

/// The SplitMix64 finaliser: a strong 64-bit mixing function.
pub fn mix64(mut z: u64) -> u64 {
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Stateless hash of three integers to [0, 1) (one mixing round: this runs per texel).
pub fn hash3(a: u64, b: u64, c: u64) -> f32 {
    let h = mix64(
        a.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ c.wrapping_mul(0x1656_67B1_9E37_79F9),
    );
    (h >> 40) as f32 / (1u64 << 24) as f32
}

/// Approximately standard-normal value from one hash: the sum of its four 16-bit quarters
/// (Irwin–Hall, variance-corrected).
pub fn gauss3(a: u64, b: u64, c: u64) -> f32 {
    let h = mix64(
        a.wrapping_mul(0x9E37_79B9_7F4A_7C15)
            ^ b.wrapping_mul(0xC2B2_AE3D_27D4_EB4F)
            ^ c.wrapping_mul(0x1656_67B1_9E37_79F9),
    );
    let s: u64 = (0..4).map(|k| (h >> (16 * k)) & 0xFFFF).sum();
    (s as f32 / 65536.0 - 2.0) * 1.732_050_8
}
