//! The bottom layer: what every other layer may use and that uses nothing of the crate.
//! Elementary math, hashing and sampling warps, rays, primitive classes with the visibility
//! table, checksums, and the console macros.

pub mod checksum;
pub mod color;
pub mod console;
pub mod file_check;
pub mod hash;
pub mod plain;
pub mod ray;
pub mod sampling;
pub mod trig;
pub mod visibility;
