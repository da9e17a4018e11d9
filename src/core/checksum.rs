//! Checksums of loaded contents: what a resume file records of the meshes, materials, textures
//! and map it was rendered with, so that a render of changed inputs is refused.

use glam::Vec3;
use std::fmt::Write as _;

/// A CRC-32 of loaded contents: values are fed as their bytes (floats as their bits), and
/// `Debug` output streams in through [`std::fmt::Write`].
#[derive(Clone, Default)]
pub struct Digest {
    crc: crc32fast::Hasher,
    buf: Vec<u8>,
}

impl Digest {
    pub fn new() -> Digest {
        Digest { crc: crc32fast::Hasher::new(), buf: Vec::with_capacity(1 << 16) }
    }

    pub fn bytes(&mut self, b: &[u8]) {
        if self.buf.len() + b.len() > self.buf.capacity() {
            self.flush();
        }
        if b.len() > self.buf.capacity() {
            self.crc.update(b);
        } else {
            self.buf.extend_from_slice(b);
        }
    }

    pub fn u32(&mut self, v: u32) {
        self.bytes(&v.to_le_bytes());
    }

    pub fn f32(&mut self, v: f32) {
        self.u32(v.to_bits());
    }

    pub fn vec3s(&mut self, v: &[Vec3]) {
        self.u32(v.len() as u32);
        for p in v {
            self.f32(p.x);
            self.f32(p.y);
            self.f32(p.z);
        }
    }

    /// `x`'s `Debug` output (floats in it print exactly: the shortest text that reads back to
    /// the same value).
    pub fn debug(&mut self, x: &impl std::fmt::Debug) {
        let _ = write!(self, "{x:?}");
        self.u32(0);
    }

    fn flush(&mut self) {
        self.crc.update(&self.buf);
        self.buf.clear();
    }

    pub fn finish(mut self) -> u32 {
        self.flush();
        self.crc.finalize()
    }
}

impl std::fmt::Write for Digest {
    fn write_str(&mut self, s: &str) -> std::fmt::Result {
        self.bytes(s.as_bytes());
        Ok(())
    }
}
