//! Files: the EXR and its PNG preview, written atomically; resume files; stitching region
//! renders into a frame; which passes are denoised; comparing a render with a reference.

pub mod atomic;
pub mod compare;
pub mod denoise;
pub mod exr;
pub mod png;
pub mod resume;
pub mod stitch;
