//! The image being made, in memory: the film's per-pixel sums, the pixel filters, the light
//! passes and the ID mattes. Files are written by [`crate::output`].

pub mod cryptomatte;
pub mod film;
pub mod filter;
pub mod light_passes;
