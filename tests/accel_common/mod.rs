//! Shared helpers of the `accel_*` tests: engines under test, small meshes, a tiny RNG.
#![allow(dead_code)]

use glam::Vec3;
use lightdepth::accel::{BvhEngine, EmbreeEngine, EmbreeOptions, MeshInput, OcclusionMode, RayEngine};
use lightdepth::core::visibility::PrimClass;

/// An owned mesh; `input()` borrows it as a `MeshInput`.
#[derive(Clone, Debug)]
pub struct Mesh {
    pub name: String,
    pub positions: Vec<Vec3>,
    pub indices: Vec<[u32; 3]>,
    pub class: PrimClass,
}

impl Mesh {
    pub fn new(name: &str, class: PrimClass) -> Mesh {
        Mesh { name: name.into(), positions: Vec::new(), indices: Vec::new(), class }
    }
    pub fn input(&self) -> MeshInput<'_> {
        MeshInput { name: &self.name, positions: &self.positions, indices: &self.indices, class: self.class }
    }
    pub fn tri(&mut self, a: Vec3, b: Vec3, c: Vec3) {
        let n = self.positions.len() as u32;
        self.positions.extend([a, b, c]);
        self.indices.push([n, n + 1, n + 2]);
    }
    /// Axis-aligned square at height `z`, half size `h`, centred on (cx, cy); normal +z.
    pub fn square_z(&mut self, cx: f32, cy: f32, z: f32, h: f32) {
        let n = self.positions.len() as u32;
        self.positions.extend([
            Vec3::new(cx - h, cy - h, z),
            Vec3::new(cx + h, cy - h, z),
            Vec3::new(cx + h, cy + h, z),
            Vec3::new(cx - h, cy + h, z),
        ]);
        self.indices.push([n, n + 1, n + 2]);
        self.indices.push([n, n + 2, n + 3]);
    }
}

pub fn inputs(meshes: &[Mesh]) -> Vec<MeshInput<'_>> {
    meshes.iter().map(Mesh::input).collect()
}

/// Every engine configuration under test, by name.
pub fn engines(meshes: &[Mesh]) -> Vec<(&'static str, Box<dyn RayEngine>)> {
    let inp = inputs(meshes);
    let mask = EmbreeOptions { occlusion: OcclusionMode::Mask, ..Default::default() };
    vec![
        ("embree-filter", Box::new(EmbreeEngine::new(&inp).expect("embree build")) as Box<dyn RayEngine>),
        ("embree-mask", Box::new(EmbreeEngine::with_options(&inp, mask).expect("embree mask build"))),
        ("bvh", Box::new(BvhEngine::new(&inp).expect("bvh build"))),
    ]
}

/// xorshift64* — deterministic, dependency-free.
pub struct Rng(pub u64);

impl Rng {
    pub fn next_u64(&mut self) -> u64 {
        self.0 ^= self.0 >> 12;
        self.0 ^= self.0 << 25;
        self.0 ^= self.0 >> 27;
        self.0.wrapping_mul(0x2545_F491_4F6C_DD1D)
    }
    /// Uniform in [0, 1).
    pub fn f(&mut self) -> f32 {
        (self.next_u64() >> 40) as f32 / (1u64 << 24) as f32
    }
    pub fn range(&mut self, a: f32, b: f32) -> f32 {
        a + (b - a) * self.f()
    }
    pub fn unit(&mut self) -> Vec3 {
        loop {
            let v = Vec3::new(self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0));
            let l = v.length_squared();
            if l > 1e-4 && l <= 1.0 {
                return v / l.sqrt();
            }
        }
    }
    pub fn in_ball(&mut self, r: f32) -> Vec3 {
        loop {
            let v = Vec3::new(self.range(-1.0, 1.0), self.range(-1.0, 1.0), self.range(-1.0, 1.0));
            if v.length_squared() <= 1.0 {
                return v * r;
            }
        }
    }
}
