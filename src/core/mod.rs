//! The bottom layer: what every other layer may use and that uses nothing of the crate.
//! Elementary math, hashing and sampling warps, rays, primitive classes with the visibility
//! table, checksums, the console macros, what a file or the memory can hold.

pub mod checksum;
pub mod color;
pub mod console;
pub mod exr_bounds;
pub mod file_check;
pub mod hash;
pub mod memory;
pub mod plain;
pub mod ray;
pub mod sampling;
pub mod trig;
pub mod visibility;
