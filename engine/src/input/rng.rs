//! SplitMix64: the one small deterministic generator the project uses for
//! test data, benchmarks and reproducible sampling, so nothing needs an RNG
//! crate and every run sees the same numbers.

/// Steele, Lea and Flood's SplitMix64.
#[derive(Clone, Debug)]
pub struct SplitMix64(u64);

impl SplitMix64 {
    /// A generator whose state starts at `seed`.
    pub fn new(seed: u64) -> Self {
        SplitMix64(seed)
    }

    /// The next 64 uniformly distributed bits.
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }

    /// Uniform in `[0, 1)` (53 random bits).
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }

    /// Uniform in `0..n` (`n > 0`).
    pub fn below(&mut self, n: usize) -> usize {
        (self.next_u64() % n as u64) as usize
    }

    /// A uniform point of the padded grid.
    pub fn vertex(&mut self, lattice: &crate::wavelet::lattice::Lattice) -> [u32; 3] {
        [0, 1, 2].map(|i| self.below(lattice.padded[i]) as u32)
    }

    /// A uniform vertex of level ≤ `level` (rejection on the stride-`h`
    /// grid of `level`'s octave, which holds every such vertex).
    pub fn vertex_up_to(
        &mut self,
        lattice: &crate::wavelet::lattice::Lattice,
        level: u32,
    ) -> [u32; 3] {
        let stride = if level == 0 {
            1usize << lattice.octaves
        } else {
            lattice.level_step(level).half_stride() as usize
        };
        loop {
            let p = [0, 1, 2]
                .map(|i| (self.below((lattice.padded[i] - 1) / stride + 1) * stride) as u32);
            if lattice.level_of(p) <= level {
                return p;
            }
        }
    }

    /// Fisher–Yates shuffle.
    pub fn shuffle<T>(&mut self, v: &mut [T]) {
        for i in (1..v.len()).rev() {
            v.swap(i, self.below(i + 1));
        }
    }
}
