//! Render settings: the `[render]` table of a scene file, as types.
//!
//! Every enum parses from the name the scene file uses (`FromStr`), prints it back
//! (`Display`), and has the default documented in `docs/scene-format.md`.

use std::fmt;
use std::str::FromStr;

use crate::accel::AccelKind;

/// How the map lights the scene.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum Lighting {
    /// The method: positioned lights from depth, support/environment classes (`"light-depth"`).
    #[default]
    LightDepth,
    /// Baseline: the map as a plain environment map, every pixel directional (`"directional"`).
    Directional,
    /// Ground truth: every mesh shaded with its own material, no class rules (`"full"`).
    Full,
}

/// Estimator of the support-surface term (eq. 3 and its variants, docs/method.md §6).
///
/// The default is the control variate: it is exactly M wherever nothing synthetic blocks and, on
/// the validation room, eq. 3's noise constant is 1.9× its own (docs/accuracy.md).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum SupportEstimator {
    /// Eq. 3 as written: ES = M / E0 times the light estimate (`"eq3"`).
    Eq3,
    /// Ratio with shared samples, M · Σ V w / Σ w (`"ratio"`).
    Ratio,
    /// Control variate M · (1 − Σ (1 − V) w / (N · E0)) (`"control-variate"`).
    #[default]
    ControlVariate,
}

/// What a map pixel's light is as a patch (see [`crate::method::map_surfaces`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum LightPatches {
    /// A patch on the surface the pixel's light lies on, seen from each receiver at its true
    /// angle (`"surface"`): the modelled environment or support mesh's, else the surface the
    /// map's depths describe; pixels with neither normal (silhouettes, poles) as `Facing`.
    #[default]
    Surface,
    /// Every pixel a patch facing the receiver (`"facing"`; docs/method.md §5).
    Facing,
}

/// Where a support vertex's bounce (colour bleeding from synthetic objects) is sent.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum SupportBounce {
    /// Towards the synthetic objects' bounding spheres (`"guided"`): a bounce that finds the
    /// room brings nothing, so the rays go where the light they carry can come from.
    #[default]
    Guided,
    /// The cosine hemisphere (`"cosine"`), as a Lambertian BRDF is usually sampled.
    Cosine,
}

/// How sample values are generated (see [`crate::shading::sampler`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum SamplerKind {
    /// Owen-scrambled Sobol points, stratified per dimension pair (`"sobol"`).
    #[default]
    Sobol,
    /// Independent uniform values from a counter-based hash (`"independent"`): cheaper per
    /// value, noisier; Mitsuba's and pbrt's `independent` sampler.
    Independent,
}

/// Which passes the film accumulates and the EXR holds.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum Passes {
    /// Beauty and alpha, depth, normal, albedo, shadow ratio, delta and plate (`"all"`).
    #[default]
    All,
    /// Beauty and alpha only (`"beauty"`): a quarter of the EXR, and none of the other passes'
    /// work in the render.
    Beauty,
}

/// How the EXR's pixels are compressed (OpenEXR's methods, by the names its tools use).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, Hash)]
pub enum ExrCompression {
    /// Uncompressed (`"none"`): the largest files, the fastest to write and read.
    None,
    /// Run-length encoding (`"rle"`): lossless, fast, for flat images.
    Rle,
    /// Zlib one scanline at a time (`"zips"`): lossless.
    Zips,
    /// Zlib in blocks of 16 scanlines (`"zip"`, the default): lossless, small.
    #[default]
    Zip,
    /// Wavelet (`"piz"`): lossless, smallest for grainy images.
    Piz,
    /// 32-bit floats rounded to 24 bits, then zlib (`"pxr24"`): lossy for 32-bit channels (about
    /// 3e-5 relative), lossless for 16-bit ones.
    Pxr24,
    /// 4×4 blocks of 16-bit channels in 14 bytes (`"b44"`), flat blocks in 3 (`"b44a"`): lossy
    /// for 16-bit channels (use with `half_float`), 32-bit ones are stored as they are.
    B44,
    B44a,
    /// DCT of the colour channels in blocks of 32 (`"dwaa"`) or 256 (`"dwab"`) scanlines, at
    /// OpenEXR's default level: lossy, the smallest files, for review and dailies.
    Dwaa,
    Dwab,
}

impl ExrCompression {
    /// Whether it changes 32-bit values (and so would break the ID mattes' bit patterns).
    pub fn changes_32_bit(self) -> bool {
        matches!(self, ExrCompression::Pxr24 | ExrCompression::Dwaa | ExrCompression::Dwab)
    }

    /// Why it cannot store ID mattes (`None` if it can): what `render`, the EXR writer and
    /// `stitch` say when one is asked for with them.
    pub fn refused_with_ids(self) -> Option<String> {
        self.changes_32_bit().then(|| {
            format!(
                "{self} compression would change the ID mattes' IDs, which are bit patterns: choose a lossless compression \
                 (none, rle, zips, zip, piz) or b44/b44a, which leave 32-bit channels as they are"
            )
        })
    }

    /// Whether it changes any value at all.
    pub fn is_lossy(self) -> bool {
        self.changes_32_bit() || matches!(self, ExrCompression::B44 | ExrCompression::B44a)
    }
}

/// Pixel reconstruction filter. Radii in pixels.
#[derive(Clone, Copy, Debug, PartialEq)]
pub enum PixelFilter {
    /// Box of radius 0.5 (one pixel).
    Box,
    /// Gaussian with σ = radius / 3, truncated at `radius` (pbrt's default is radius 1.5).
    Gaussian { radius: f32 },
    /// Blackman–Harris window of half-width `radius`.
    BlackmanHarris { radius: f32 },
}

impl Default for PixelFilter {
    fn default() -> Self {
        PixelFilter::Gaussian { radius: 1.5 }
    }
}

impl PixelFilter {
    pub const NAMES: [&'static str; 3] = ["box", "gaussian", "blackman-harris"];

    /// Support radius in pixels.
    pub fn radius(&self) -> f32 {
        match *self {
            PixelFilter::Box => 0.5,
            PixelFilter::Gaussian { radius } | PixelFilter::BlackmanHarris { radius } => radius,
        }
    }

    /// The same filter type with another radius (ignored for box).
    pub fn with_radius(self, radius: f32) -> PixelFilter {
        match self {
            PixelFilter::Box => PixelFilter::Box,
            PixelFilter::Gaussian { .. } => PixelFilter::Gaussian { radius },
            PixelFilter::BlackmanHarris { .. } => PixelFilter::BlackmanHarris { radius },
        }
    }

    pub fn name(&self) -> &'static str {
        match self {
            PixelFilter::Box => "box",
            PixelFilter::Gaussian { .. } => "gaussian",
            PixelFilter::BlackmanHarris { .. } => "blackman-harris",
        }
    }
}

macro_rules! named_enum {
    ($t:ty, $what:literal, [$($v:expr => $n:literal),+ $(,)?]) => {
        impl $t {
            /// The names a scene file accepts.
            pub const NAMES: &'static [&'static str] = &[$($n),+];
            /// Every value, in the order of [`Self::NAMES`].
            pub const ALL: &'static [Self] = &[$($v),+];
            pub fn name(&self) -> &'static str {
                match self { $(x if *x == $v => $n,)+ _ => unreachable!() }
            }
        }
        impl fmt::Display for $t {
            fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
                f.write_str(self.name())
            }
        }
        impl FromStr for $t {
            type Err = String;
            fn from_str(s: &str) -> Result<Self, String> {
                match s {
                    $($n => Ok($v),)+
                    _ => Err(format!(concat!("unknown ", $what, " '{}': expected one of {}"), s, Self::NAMES.join(", "))),
                }
            }
        }
    };
}

named_enum!(Lighting, "lighting mode", [Lighting::LightDepth => "light-depth", Lighting::Directional => "directional", Lighting::Full => "full"]);
named_enum!(SupportEstimator, "support estimator", [
    SupportEstimator::Eq3 => "eq3",
    SupportEstimator::Ratio => "ratio",
    SupportEstimator::ControlVariate => "control-variate",
]);
named_enum!(LightPatches, "light patch model", [LightPatches::Surface => "surface", LightPatches::Facing => "facing"]);
named_enum!(SupportBounce, "support bounce", [SupportBounce::Guided => "guided", SupportBounce::Cosine => "cosine"]);
named_enum!(SamplerKind, "sampler", [SamplerKind::Sobol => "sobol", SamplerKind::Independent => "independent"]);
named_enum!(Passes, "pass set", [Passes::All => "all", Passes::Beauty => "beauty"]);
named_enum!(ExrCompression, "EXR compression", [
    ExrCompression::None => "none",
    ExrCompression::Rle => "rle",
    ExrCompression::Zips => "zips",
    ExrCompression::Zip => "zip",
    ExrCompression::Piz => "piz",
    ExrCompression::Pxr24 => "pxr24",
    ExrCompression::B44 => "b44",
    ExrCompression::B44a => "b44a",
    ExrCompression::Dwaa => "dwaa",
    ExrCompression::Dwab => "dwab",
]);

impl fmt::Display for PixelFilter {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            PixelFilter::Box => f.write_str("box"),
            _ => write!(f, "{}:{}", self.name(), self.radius()),
        }
    }
}

/// `"box"`, `"gaussian"`, `"blackman-harris"`, optionally with `:radius` (e.g. `"gaussian:2"`).
impl FromStr for PixelFilter {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, String> {
        let (name, radius) = match s.split_once(':') {
            Some((n, r)) => {
                let r: f32 = r
                    .trim()
                    .parse()
                    .map_err(|_| format!("bad filter radius '{r}' in '{s}': expected a number of pixels"))?;
                (n.trim(), Some(r))
            }
            None => (s.trim(), None),
        };
        let f = match name {
            "box" => PixelFilter::Box,
            "gaussian" => PixelFilter::Gaussian { radius: 1.5 },
            "blackman-harris" => PixelFilter::BlackmanHarris { radius: 1.5 },
            _ => {
                return Err(format!("unknown pixel filter '{s}': expected one of {}", PixelFilter::NAMES.join(", ")));
            }
        };
        match radius {
            Some(r) if !(r.is_finite() && (0.5..=16.0).contains(&r)) => {
                Err(format!("filter radius {r} in '{s}': expected pixels in [0.5, 16]"))
            }
            Some(r) => Ok(f.with_radius(r)),
            None => Ok(f),
        }
    }
}

/// Adaptive sampling: a pixel stops taking samples once its noise is below `threshold`.
///
/// The noise of a pixel is the standard error of its mean luminance over the square root of
/// that luminance (floored at 10⁻⁴), the measure Cycles' adaptive threshold uses, so 0.01 means
/// what it means there for display-referred values around 1. The test runs before each pass of
/// the render (1, 1, 2, 4, … samples) on the pixel's own samples only, once it has at least
/// `min_spp` of them: the image still does not depend on the thread count, and regions stitch
/// exactly.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct AdaptiveSampling {
    pub threshold: f32,
    pub min_spp: u32,
}

impl AdaptiveSampling {
    /// Samples a pixel takes before its noise is first tested, unless the scene says otherwise.
    pub const DEFAULT_MIN_SPP: u32 = 16;
}

/// The largest frame side, in pixels, that a scene file or the command line may ask for.
pub const MAX_FRAME_SIDE: u32 = 65536;

/// The most samples per pixel a render takes (2^24): far past any converged frame, and a bound
/// on the render's pass plan, which holds a few bytes per pass of at most 16 samples.
pub const MAX_SPP: u32 = 1 << 24;

/// The `[render]` table.
#[derive(Clone, Debug, PartialEq)]
pub struct RenderSettings {
    pub width: u32,
    pub height: u32,
    /// Samples per pixel.
    pub spp: u32,
    /// Maximum path length in bounces (default 8).
    pub max_bounces: u32,
    /// Bounce from which Russian roulette starts (default 3).
    pub rr_depth: u32,
    pub seed: u64,
    /// Clamp on the luminance of indirect contributions; `None` = no clamp.
    pub clamp_indirect: Option<f32>,
    /// Roughness (as materials give it; GGX α = roughness²) that mirrors, smooth conductors and
    /// glass take on paths that have already scattered diffusely
    /// ([`crate::shading::bsdf::Bsdf::regularized`]); `None` = exact specular caustics.
    pub caustic_roughness: Option<f32>,
    pub lighting: Lighting,
    pub support_estimator: SupportEstimator,
    /// The patch model of the map's lights.
    pub light_patches: LightPatches,
    /// How support vertices sample their bounce.
    pub support_bounce: SupportBounce,
    pub filter: PixelFilter,
    pub sampler: SamplerKind,
    pub passes: Passes,
    /// ID mattes (Cryptomatte layers by mesh and by material) in the EXR.
    pub cryptomatte: bool,
    /// The EXR's image passes as 16-bit floats.
    pub half_float: bool,
    /// Light passes (the beauty split by lobe and by direct and indirect light) in the EXR.
    pub light_passes: bool,
    /// Denoise the frame with Open Image Denoise as it is written (`--denoise`).
    pub denoise: bool,
    /// How the EXR's pixels are compressed.
    pub exr_compression: ExrCompression,
    /// Adaptive sampling; `None` gives every pixel `spp` samples.
    pub adaptive: Option<AdaptiveSampling>,
    /// Ray-engine backend.
    pub accel: AccelKind,
}

impl Default for RenderSettings {
    fn default() -> Self {
        RenderSettings {
            width: 640,
            height: 360,
            spp: 64,
            max_bounces: 8,
            rr_depth: 3,
            seed: 0,
            clamp_indirect: None,
            caustic_roughness: None,
            lighting: Lighting::default(),
            support_estimator: SupportEstimator::default(),
            light_patches: LightPatches::default(),
            support_bounce: SupportBounce::default(),
            filter: PixelFilter::default(),
            sampler: SamplerKind::default(),
            passes: Passes::default(),
            cryptomatte: false,
            half_float: false,
            light_passes: false,
            denoise: false,
            exr_compression: ExrCompression::Zip,
            adaptive: None,
            accel: AccelKind::default(),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip() {
        for l in [Lighting::LightDepth, Lighting::Directional, Lighting::Full] {
            assert_eq!(l.to_string().parse::<Lighting>().unwrap(), l);
        }
        for e in [SupportEstimator::Eq3, SupportEstimator::Ratio, SupportEstimator::ControlVariate] {
            assert_eq!(e.to_string().parse::<SupportEstimator>().unwrap(), e);
        }
        for b in [SupportBounce::Guided, SupportBounce::Cosine] {
            assert_eq!(b.to_string().parse::<SupportBounce>().unwrap(), b);
        }
        for k in [SamplerKind::Sobol, SamplerKind::Independent] {
            assert_eq!(k.to_string().parse::<SamplerKind>().unwrap(), k);
        }
        assert!("halton".parse::<SamplerKind>().unwrap_err().contains("sobol, independent"));
        for f in [PixelFilter::Box, PixelFilter::Gaussian { radius: 2.0 }, PixelFilter::BlackmanHarris { radius: 1.5 }]
        {
            assert_eq!(f.to_string().parse::<PixelFilter>().unwrap(), f);
        }
        let e = "cartoon".parse::<Lighting>().unwrap_err();
        assert!(e.contains("light-depth, directional, full"), "{e}");
        assert!("mitchell".parse::<PixelFilter>().unwrap_err().contains("box, gaussian, blackman-harris"));
        assert!("gaussian:0.1".parse::<PixelFilter>().is_err());
    }
}
