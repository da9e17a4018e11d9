//! The image being made, in memory: the film's per-pixel sums, the pixel filters, the light
//! passes, the ID mattes and the denoiser. Files are written by [`crate::output`].

pub mod cryptomatte;
pub mod denoise;
pub mod film;
pub mod filter;
pub mod light_passes;
