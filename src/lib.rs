//! lightdepth: path-traces synthetic objects into captured 360° scenes lit by light-depth maps.
//!
//! A light-depth map is an HDR panorama with per-pixel distance, so each pixel is a positioned
//! light rather than one at infinity. The crate is layered, bottom to top; a module imports only
//! from its own layer or below (`tests/layering.rs` checks it; `docs/architecture.md` draws it):
//!
//! | layer | owns |
//! |---|---|
//! | [`core`] | math, hashing and sampling helpers, rays, primitive classes and the visibility table, checksums, console messages |
//! | [`accel`], [`map`] | the ray engines (Embree, the pure-Rust BVH); light-depth maps |
//! | [`scene`] | the scene file, settings, meshes, cameras, materials, textures |
//! | [`shading`] | BSDFs, the sampler, emissive triangles |
//! | [`image`] | film accumulation, pixel filters, light passes, ID mattes, the denoiser |
//! | [`method`] | the integrator (eq. 1–3), E0, support-light tables, support bounces, map surfaces |
//! | [`render`] | the pass, thread and interrupt driver |
//! | [`output`] | EXR and PNG files, atomic writes, resume files, stitching, which passes are denoised, comparison |
//! | [`cli`] | the command line: arguments and one module per command |
//!
//! `unsafe` is denied everywhere but at the Embree boundary (`accel::embree`) and the two Open
//! Image Denoise calls the safe `oidn` crate lacks (`image::denoise::ffi`).

#![deny(unsafe_code)]

pub mod core;

pub mod accel;
pub mod map;

pub mod scene;

pub mod shading;

pub mod image;

pub mod method;

pub mod render;

pub mod output;

pub mod cli;
