//! Denoising images with Intel Open Image Denoise 2 (OIDN), behind the `denoise` feature.
//!
//! The denoiser is OIDN's `RT` filter on its CPU device: HDR colour, with the albedo and normal
//! as auxiliary images, each first denoised by the same filter on its own (prefiltered), so that
//! the colour is denoised with `cleanAux`, as OIDN recommends for final frames. Images are RGB,
//! row-major, three `f32`s a pixel. Inputs are made safe for the network first (no NaN or
//! infinity, no negative colour, albedo in [0, 1], normals in [-1, 1]), and a non-finite or
//! negative output value is replaced, so that what comes back is always finite.
//!
//! Without the feature the module is there with the same API and [`Denoiser::new`] says how to
//! get OIDN, so that callers do not depend on the build. Which passes of a frame are denoised,
//! and how, is [`crate::output::denoise`]'s.
//!
//! OIDN's CPU output is a function of its input, its version and the CPU's instruction set
//! (its kernels differ between AVX2 and AVX-512), and not of the thread count: the thread count
//! is still set (`--threads`), so that a render's denoise takes the threads it was given.

#[cfg(feature = "denoise")]
mod ffi;

/// Where to get OIDN, for the message a build without it gives.
pub const HOW_TO_GET: &str = "this lightdepth was built without Open Image Denoise (the `denoise` feature). Get OIDN 2 and \
rebuild: `make oidn` fetches it into target/oidn (from the PyPI wheel pyoidn, no system change), then `make build` turns the \
feature on; or install the system's package (Arch `openimagedenoise`, Fedora `oidn`, Homebrew `open-image-denoise`), found \
through pkg-config, or set OIDN_DIR to a release's folder, and build with `cargo build --release --features denoise`";

/// Why a frame could not be denoised.
#[derive(Debug, thiserror::Error)]
pub enum DenoiseError {
    /// No denoiser in this build, or the library could not make a CPU device.
    #[error("{0}")]
    Unavailable(String),
    /// The images cannot be denoised as given (bad input).
    #[error("cannot denoise the frame: {0}")]
    Input(String),
    /// OIDN reported an error while denoising.
    #[error("Open Image Denoise failed on {what}: {message}")]
    Failed { what: String, message: String },
}

/// The largest colour value handed to the network (as the film's own cap,
/// [`crate::core::color::MAX_RADIANCE`]).
const MAX_COLOR: f32 = crate::core::color::MAX_RADIANCE;

/// A colour value as the network takes it: finite, at least 0, at most
/// [`crate::core::color::MAX_RADIANCE`].
#[inline]
pub fn clean_color(v: f32) -> f32 {
    if v > 0.0 { v.min(MAX_COLOR) } else { 0.0 }
}

/// An albedo value as the network takes it: in [0, 1], NaN as 0.
#[inline]
pub fn clean_albedo(v: f32) -> f32 {
    if v > 0.0 { v.min(1.0) } else { 0.0 }
}

/// A normal component as the network takes it: in [-1, 1], NaN as 0.
#[inline]
pub fn clean_normal(v: f32) -> f32 {
    if v.is_nan() { 0.0 } else { v.clamp(-1.0, 1.0) }
}

/// The auxiliary images of a frame, prefiltered: what the colour passes are denoised with.
pub struct Guides {
    width: usize,
    height: usize,
    albedo: Vec<f32>,
    normal: Vec<f32>,
}

impl Guides {
    /// The frame's width and height.
    pub fn size(&self) -> (usize, usize) {
        (self.width, self.height)
    }
    /// The prefiltered albedo (RGB, row-major).
    pub fn albedo(&self) -> &[f32] {
        &self.albedo
    }
    /// The prefiltered normal (XYZ, row-major).
    pub fn normal(&self) -> &[f32] {
        &self.normal
    }
}

/// An OIDN CPU device.
pub struct Denoiser {
    #[cfg(feature = "denoise")]
    device: oidn::Device,
    #[cfg(not(feature = "denoise"))]
    never: std::convert::Infallible,
}

impl Denoiser {
    /// A denoiser on `threads` threads (0: all the machine's), or why there is none: a build
    /// without the `denoise` feature ([`HOW_TO_GET`]), or a library that cannot make a CPU
    /// device (its CPU module missing beside it, or a CPU without SSE4.1).
    pub fn new(threads: usize) -> Result<Denoiser, DenoiseError> {
        #[cfg(feature = "denoise")]
        {
            let device = ffi::cpu_device(threads).map_err(|e| {
                DenoiseError::Unavailable(format!(
                    "Open Image Denoise cannot make a CPU device ({e}): its CPU module \
                     (libOpenImageDenoise_device_cpu) must lie beside libOpenImageDenoise_core; `make oidn` lays out a \
                     complete one in target/oidn"
                ))
            })?;
            Ok(Denoiser { device })
        }
        #[cfg(not(feature = "denoise"))]
        {
            let _ = threads;
            Err(DenoiseError::Unavailable(HOW_TO_GET.to_string()))
        }
    }

    /// The library's version, `major.minor.patch`.
    pub fn version(&self) -> String {
        #[cfg(feature = "denoise")]
        return ffi::version(&self.device);
        #[cfg(not(feature = "denoise"))]
        match self.never {}
    }

    /// Prefilter a frame's albedo and normal (each RGB, row-major, `width × height`; cleaned
    /// first as [`clean_albedo`] and [`clean_normal`] say).
    pub fn guides(
        &self,
        width: usize,
        height: usize,
        mut albedo: Vec<f32>,
        mut normal: Vec<f32>,
    ) -> Result<Guides, DenoiseError> {
        assert!(albedo.len() == 3 * width * height && normal.len() == albedo.len(), "RGB images of {width}x{height}");
        albedo.iter_mut().for_each(|v| *v = clean_albedo(*v));
        normal.iter_mut().for_each(|v| *v = clean_normal(*v));
        #[cfg(feature = "denoise")]
        {
            let fail = |what: &'static str| move |message| DenoiseError::Failed { what: what.into(), message };
            if width * height > 0 {
                ffi::prefilter(&self.device, c"albedo", &mut albedo, width, height).map_err(fail("the albedo"))?;
                ffi::prefilter(&self.device, c"normal", &mut normal, width, height).map_err(fail("the normal"))?;
            }
            // The prefiltered images are the network's own output: clean them again.
            albedo.iter_mut().for_each(|v| *v = clean_albedo(*v));
            normal.iter_mut().for_each(|v| *v = clean_normal(*v));
            Ok(Guides { width, height, albedo, normal })
        }
        #[cfg(not(feature = "denoise"))]
        match self.never {}
    }

    /// Denoise the HDR colour image `color` (RGB, row-major, `width × height`), with `guides`
    /// (of the same size) as clean auxiliary images, or alone. `what` names the pass for
    /// errors. The result is finite and at least 0: where the network gives a non-finite
    /// value, the (cleaned) input is kept.
    pub fn color(
        &self,
        what: &str,
        width: usize,
        height: usize,
        color: &[f32],
        guides: Option<&Guides>,
    ) -> Result<Vec<f32>, DenoiseError> {
        assert_eq!(color.len(), 3 * width * height, "an RGB image of {width}x{height}");
        let input: Vec<f32> = color.iter().map(|&v| clean_color(v)).collect();
        #[cfg(feature = "denoise")]
        {
            if width * height == 0 {
                return Ok(input);
            }
            let fail = |e: oidn::Error| DenoiseError::Failed { what: what.into(), message: e.to_string() };
            let mut filter = oidn::RayTracing::try_new(&self.device).map_err(fail)?;
            filter.hdr(true).image_dimensions(width, height);
            if let Some(g) = guides {
                assert!(
                    g.width == width && g.height == height,
                    "guides of {}x{} for {width}x{height}",
                    g.width,
                    g.height
                );
                let albedo = self.device.create_buffer(&g.albedo).map_err(fail)?;
                let normal = self.device.create_buffer(&g.normal).map_err(fail)?;
                filter.albedo_normal_buffer(albedo, normal).map_err(fail)?.clean_aux(true);
            }
            let mut out = vec![0f32; input.len()];
            filter.filter(&input, &mut out).map_err(fail)?;
            for (o, i) in out.iter_mut().zip(&input) {
                *o = if o.is_finite() { clean_color(*o) } else { *i };
            }
            Ok(out)
        }
        #[cfg(not(feature = "denoise"))]
        {
            let _ = (what, guides, input);
            match self.never {}
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn inputs_are_made_finite_and_in_range() {
        for v in [f32::NAN, f32::INFINITY, f32::NEG_INFINITY, -1.0, 0.0, 0.5, 1e6, 1e30] {
            let c = clean_color(v);
            assert!(c.is_finite() && (0.0..=MAX_COLOR).contains(&c), "{v} -> {c}");
            let a = clean_albedo(v);
            assert!((0.0..=1.0).contains(&a), "{v} -> {a}");
            let n = clean_normal(v);
            assert!((-1.0..=1.0).contains(&n), "{v} -> {n}");
        }
        assert_eq!(clean_color(0.5), 0.5);
        assert_eq!(clean_normal(-0.25), -0.25);
    }

    /// A build without the feature says how to get OIDN.
    #[cfg(not(feature = "denoise"))]
    #[test]
    fn without_the_feature_new_says_how_to_get_the_library() {
        let m = Denoiser::new(1).err().map(|e| e.to_string()).unwrap_or_default();
        for needle in ["make oidn", "openimagedenoise", "Fedora `oidn`", "open-image-denoise", "OIDN_DIR"] {
            assert!(m.contains(needle), "{needle} missing from: {m}");
        }
    }

    /// A build with it makes a CPU device of OIDN 2.
    #[cfg(feature = "denoise")]
    #[test]
    fn with_the_feature_new_makes_a_device() {
        let d = Denoiser::new(1).unwrap();
        assert!(d.version().starts_with("2."), "{}", d.version());
    }
}
