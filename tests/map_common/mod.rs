//! Helpers for the map tests: a deterministic RNG and small synthetic maps. (Kept apart from
//! `tests/common`, which holds the render-test helpers.)
#![allow(dead_code)]

use glam::{Vec2, Vec3};

/// SplitMix64: deterministic, good enough for Monte Carlo checks.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    /// Uniform in [0, 1).
    pub fn f32(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn f64(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn vec2(&mut self) -> Vec2 {
        Vec2::new(self.f32(), self.f32())
    }
    /// Uniform on the unit sphere.
    pub fn sphere(&mut self) -> Vec3 {
        let z = 1.0 - 2.0 * self.f64();
        let phi = 2.0 * std::f64::consts::PI * self.f64();
        let r = (1.0 - z * z).max(0.0).sqrt();
        Vec3::new((r * phi.cos()) as f32, (r * phi.sin()) as f32, z as f32)
    }
}

/// A `w × h` map of smoothly varying coloured radiance with some contrast.
pub fn test_radiance(w: usize, h: usize, seed: u64) -> Vec<Vec3> {
    let mut rng = Rng(seed);
    (0..w * h)
        .map(|i| {
            let (x, y) = ((i % w) as f32 / w as f32, (i / w) as f32 / h as f32);
            let base = 0.2 + (6.0 * x).sin().abs() * (3.0 * y).cos().abs() * 3.0;
            Vec3::new(base * (0.5 + rng.f32()), base * (0.5 + rng.f32()), base * (0.5 + rng.f32()))
        })
        .collect()
}
