//! What a path vertex needs to scatter and to sample light: BSDFs, the sample generator, and
//! emissive triangles as lights.

pub mod bsdf;
pub mod emissive;
pub mod sampler;
