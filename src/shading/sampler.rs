//! Sample generation, a pure function of (pixel, sample index, dimension, seed): padded,
//! Owen-scrambled Sobol points by default, or independent uniform values (`sampler =
//! "independent"`).
//!
//! Each pair of dimensions uses the first two Sobol dimensions (van der Corput and its
//! Pascal-matrix partner) with the sample index shuffled and the outputs Owen-scrambled by a
//! hash seeded per pixel and per dimension pair (Burley 2020, "Practical Hash-based Owen
//! Scrambling"). No state is shared between pixels, so the image does not depend on how pixels
//! are spread over threads, and any region renders exactly as it does inside the full frame.
//!
//! The independent sampler hashes (pixel, index, seed) once per sample and then each dimension
//! pair with one 64-bit mix: about a tenth of the Sobol pair's work, with plain Monte Carlo
//! convergence. It is what Mitsuba's and pbrt's `independent` samplers give, and what the
//! comparison with Mitsuba uses so that both renderers draw the same kind of samples.

use glam::Vec2;

use crate::core::hash::mix64;

pub use crate::scene::SamplerKind;

/// A sampler for one camera sample of one pixel. Dimensions are handed out in order.
#[derive(Clone, Debug)]
pub struct Sampler {
    /// Sobol: the pixel's hash. Independent: the hash of pixel and sample index.
    pixel_seed: u64,
    /// Sobol: the sample index, bit-reversed once here rather than at every dimension.
    rev_index: u32,
    dim: u32,
    independent: bool,
}

/// Laine–Karras style permutation: a hash that only propagates bits upward.
#[inline]
fn lk_permute(mut x: u32, seed: u32) -> u32 {
    x = x.wrapping_add(seed);
    x ^= x.wrapping_mul(0x6c50_b47c);
    x ^= x.wrapping_mul(0xb82f_1e52);
    x ^= x.wrapping_mul(0xc7af_e638);
    x ^= x.wrapping_mul(0x8d22_f6e6);
    x
}

/// Nested uniform (Owen) scramble of a 32-bit fixed-point value.
#[cfg(test)]
fn owen_scramble(x: u32, seed: u32) -> u32 {
    lk_permute(x.reverse_bits(), seed).reverse_bits()
}

/// Sobol dimension 0 (van der Corput, base 2) as 32-bit fixed point.
#[cfg(test)]
fn sobol0(i: u32) -> u32 {
    i.reverse_bits()
}

/// Columns of the generator matrix of Sobol dimension 1: v₀ = 2³¹, vₖ₊₁ = vₖ ⊕ (vₖ ≫ 1).
const fn sobol1_columns() -> [u32; 32] {
    let mut v = [0u32; 32];
    v[0] = 1 << 31;
    let mut k = 1;
    while k < 32 {
        v[k] = v[k - 1] ^ (v[k - 1] >> 1);
        k += 1;
    }
    v
}

/// The matrix–vector product of dimension 1 by bytes, bit-reversed: `SOBOL1_REV[b][x]` is the
/// reversal of the XOR of the columns selected by the bits of byte `x` at byte position `b`
/// (reversal distributes over XOR, so the XOR of these is the reversed product).
static SOBOL1_REV: [[u32; 256]; 4] = {
    let v = sobol1_columns();
    let mut t = [[0u32; 256]; 4];
    let mut b = 0;
    while b < 4 {
        let mut x = 0;
        while x < 256 {
            let mut acc = 0u32;
            let mut j = 0;
            while j < 8 {
                if x & (1 << j) != 0 {
                    acc ^= v[8 * b + j];
                }
                j += 1;
            }
            t[b][x] = acc.reverse_bits();
            x += 1;
        }
        b += 1;
    }
    t
};

/// Sobol dimension 1 as 32-bit fixed point, bit-reversed.
#[inline]
fn sobol1_reversed(i: u32) -> u32 {
    let b = i.to_le_bytes();
    SOBOL1_REV[0][b[0] as usize]
        ^ SOBOL1_REV[1][b[1] as usize]
        ^ SOBOL1_REV[2][b[2] as usize]
        ^ SOBOL1_REV[3][b[3] as usize]
}

/// Sobol dimension 1 as 32-bit fixed point.
#[cfg(test)]
fn sobol1(i: u32) -> u32 {
    sobol1_reversed(i).reverse_bits()
}

/// 32-bit fixed point to a float in [0, 1).
#[inline]
fn to_unit(x: u32) -> f32 {
    // 24 bits: exactly representable and strictly below 1.
    (x >> 8) as f32 * (1.0 / (1u32 << 24) as f32)
}

impl Sampler {
    /// The Sobol sampler for sample `index` of the pixel with linear id `pixel` under `seed`.
    #[inline]
    pub fn new(pixel: u64, index: u32, seed: u64) -> Sampler {
        Sampler { pixel_seed: mix64(pixel ^ mix64(seed)), rev_index: index.reverse_bits(), dim: 0, independent: false }
    }

    /// The sampler of kind `kind` for sample `index` of pixel `pixel` under `seed`.
    #[inline]
    pub fn with_kind(kind: SamplerKind, pixel: u64, index: u32, seed: u64) -> Sampler {
        match kind {
            SamplerKind::Sobol => Sampler::new(pixel, index, seed),
            SamplerKind::Independent => {
                let pixel_seed = mix64(pixel ^ mix64(seed ^ 0x5851_f42d_4c95_7f2d));
                let sample_seed = mix64(pixel_seed ^ (index as u64).wrapping_mul(0xd134_2543_de82_ef95));
                Sampler { pixel_seed: sample_seed, rev_index: 0, dim: 0, independent: true }
            }
        }
    }

    /// Skip to dimension pair `dim` (used to give each path vertex fixed dimensions).
    #[inline]
    pub fn set_dimension(&mut self, dim: u32) {
        self.dim = dim;
    }

    /// Pass over the next dimension pair without computing it: what [`Sampler::next_1d`] would
    /// have returned is not needed, and later draws keep their dimensions.
    #[inline]
    pub fn skip(&mut self) {
        self.dim += 1;
    }

    #[inline]
    fn pair(&mut self) -> (u32, u32) {
        let d = self.dim as u64;
        self.dim += 1;
        if self.independent {
            // One 64-bit hash per pair (a counter-based generator: dimension d of this sample).
            let h = mix64(self.pixel_seed.wrapping_add(d.wrapping_mul(0x9e37_79b9_7f4a_7c15)));
            return (h as u32, (h >> 32) as u32);
        }
        // Three 32-bit seeds per dimension pair from two 64-bit hashes.
        let h1 = mix64(self.pixel_seed ^ d.wrapping_mul(0x9e37_79b9_7f4a_7c15));
        let h2 = mix64(h1 ^ 0xd6e8_feb8_6659_fd93);
        // owen_scramble(index, ·), owen_scramble(sobol0(shuffled), ·) and
        // owen_scramble(sobol1(shuffled), ·) with the bit reversals that cancel taken out: the
        // index is stored reversed, sobol0 is itself a reversal, and the reversed dimension-1
        // table gives sobol1's reversal directly (three reversals per pair instead of six).
        let shuffled = lk_permute(self.rev_index, h1 as u32).reverse_bits();
        let x = lk_permute(shuffled, (h1 >> 32) as u32).reverse_bits();
        let y = lk_permute(sobol1_reversed(shuffled), h2 as u32).reverse_bits();
        (x, y)
    }

    /// One value in [0, 1).
    #[inline]
    pub fn next_1d(&mut self) -> f32 {
        to_unit(self.pair().0)
    }

    /// Two values in [0, 1)², stratified together.
    #[inline]
    pub fn next_2d(&mut self) -> Vec2 {
        let (x, y) = self.pair();
        Vec2::new(to_unit(x), to_unit(y))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn deterministic_and_in_range() {
        let mut a = Sampler::new(17, 5, 3);
        let mut b = Sampler::new(17, 5, 3);
        for _ in 0..64 {
            let (x, y) = (a.next_2d(), b.next_2d());
            assert_eq!(x, y);
            assert!(x.x >= 0.0 && x.x < 1.0 && x.y >= 0.0 && x.y < 1.0);
        }
        let c = Sampler::new(18, 5, 3).next_2d();
        assert_ne!(c, Sampler::new(17, 5, 3).next_2d());
    }

    #[test]
    fn stratified_in_2d() {
        // 256 samples of one pixel: every 16x16 stratum holds exactly one point
        // (a (0,2)-sequence property that Owen scrambling preserves).
        let mut seen = [false; 256];
        for i in 0..256 {
            let mut s = Sampler::new(99, i, 7);
            s.set_dimension(4);
            let p = s.next_2d();
            let cell = (p.x * 16.0) as usize + 16 * (p.y * 16.0) as usize;
            assert!(!seen[cell], "stratum {cell} hit twice");
            seen[cell] = true;
        }
    }

    /// The pair the sampler hands out is the scrambled Sobol pair written with every bit
    /// reversal (the reference formula), bit for bit.
    #[test]
    fn pairs_match_the_reference_scramble() {
        for seed in [0u64, 1, 0xdead_beef] {
            for pixel in [0u64, 7, 123_456, u64::MAX] {
                for index in (0..300).chain([1 << 20, u32::MAX - 1, u32::MAX]) {
                    let mut s = Sampler::new(pixel, index, seed);
                    let pixel_seed = mix64(pixel ^ mix64(seed));
                    for d in 0..12u64 {
                        let h1 = mix64(pixel_seed ^ d.wrapping_mul(0x9e37_79b9_7f4a_7c15));
                        let h2 = mix64(h1 ^ 0xd6e8_feb8_6659_fd93);
                        let shuffled = owen_scramble(index, h1 as u32);
                        let want = (
                            owen_scramble(sobol0(shuffled), (h1 >> 32) as u32),
                            owen_scramble(sobol1(shuffled), h2 as u32),
                        );
                        assert_eq!(s.pair(), want, "seed {seed}, pixel {pixel}, index {index}, dimension {d}");
                    }
                }
            }
        }
    }

    #[test]
    fn sobol1_table_matches_the_bitwise_product() {
        let bitwise = |mut i: u32| {
            let (mut r, mut v) = (0u32, 1u32 << 31);
            while i != 0 {
                if i & 1 != 0 {
                    r ^= v;
                }
                i >>= 1;
                v ^= v >> 1;
            }
            r
        };
        for i in (0..1u32 << 16).chain([u32::MAX, 0xdead_beef, 1 << 31]) {
            assert_eq!(sobol1(i), bitwise(i), "index {i}");
        }
    }

    #[test]
    fn independent_is_deterministic_uniform_and_uncorrelated() {
        let k = SamplerKind::Independent;
        let a: Vec<Vec2> = (0..16).map(|_| Sampler::with_kind(k, 17, 5, 3)).map(|mut s| s.next_2d()).collect();
        assert!(a.windows(2).all(|w| w[0] == w[1]), "same pixel, index and seed give the same values");
        let mut s = Sampler::with_kind(k, 17, 5, 3);
        s.set_dimension(9);
        let d9 = s.next_2d();
        let mut t = Sampler::with_kind(k, 17, 5, 3);
        for _ in 0..9 {
            t.next_2d();
        }
        assert_eq!(t.next_2d(), d9, "set_dimension skips to the same values");
        // Uniform and independent across dimension pairs and samples: the mean, the variance
        // (1/12) and the correlation of neighbouring dimensions over 64k values.
        let (mut sum, mut sq, mut cross, mut n) = (0.0f64, 0.0f64, 0.0f64, 0.0f64);
        for px in 0..16u64 {
            for i in 0..1024 {
                let mut s = Sampler::with_kind(k, px, i, 0);
                let (x, y, z) = (s.next_1d() as f64, s.next_1d() as f64, s.next_2d().x as f64);
                assert!((0.0..1.0).contains(&x) && (0.0..1.0).contains(&z));
                sum += x + y + z;
                sq += x * x + y * y + z * z;
                cross += (x - 0.5) * (y - 0.5) + (y - 0.5) * (z - 0.5);
                n += 1.0;
            }
        }
        let mean = sum / (3.0 * n);
        let var = sq / (3.0 * n) - mean * mean;
        let corr = cross / (2.0 * n) * 12.0;
        assert!((mean - 0.5).abs() < 3e-3, "mean {mean}");
        assert!((var - 1.0 / 12.0).abs() < 2e-3, "variance {var}");
        assert!(corr.abs() < 0.02, "correlation {corr}");
        assert_ne!(Sampler::with_kind(k, 17, 5, 3).next_2d(), Sampler::new(17, 5, 3).next_2d());
    }

    #[test]
    fn mean_is_unbiased() {
        let n = 4096;
        let mut sum = 0.0f64;
        for px in 0..8u64 {
            for i in 0..n {
                let mut s = Sampler::new(px, i, 0);
                s.set_dimension(2);
                sum += s.next_1d() as f64;
            }
        }
        let mean = sum / (8 * n) as f64;
        assert!((mean - 0.5).abs() < 2e-3, "{mean}");
    }
}
