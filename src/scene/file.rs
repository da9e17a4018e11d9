//! The serde schema of the TOML scene file (see `docs/scene-format.md`).
//!
//! These are the raw tables as written: names are still strings, paths are not resolved, and
//! positions in the text are kept ([`toml::Spanned`]) so that [`super`] can report semantic
//! errors with a line and column. Unknown keys are errors everywhere (a typo must not be
//! silently ignored).

use std::collections::BTreeMap;
use std::fmt;
use std::marker::PhantomData;
use std::str::FromStr;

use serde::Deserialize;
use serde::de::{self, Deserializer, SeqAccess, Visitor};
use toml::Spanned;

/// A value written as a string and parsed with `FromStr`; a parse error becomes a TOML error at
/// that value.
#[derive(Clone, Debug, PartialEq)]
pub struct Parsed<T>(pub T);

impl<'de, T> Deserialize<'de> for Parsed<T>
where
    T: FromStr,
    T::Err: fmt::Display,
{
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let s = String::deserialize(d)?;
        s.parse().map(Parsed).map_err(de::Error::custom)
    }
}

/// An RGB colour: `[r, g, b]` or one number for grey.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Color(pub [f32; 3]);

impl<'de> Deserialize<'de> for Color {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        struct V(PhantomData<Color>);
        impl<'de> Visitor<'de> for V {
            type Value = Color;
            fn expecting(&self, f: &mut fmt::Formatter) -> fmt::Result {
                f.write_str("a colour: [r, g, b] or a single number for grey")
            }
            fn visit_f64<E: de::Error>(self, v: f64) -> Result<Color, E> {
                Ok(Color([v as f32; 3]))
            }
            fn visit_i64<E: de::Error>(self, v: i64) -> Result<Color, E> {
                Ok(Color([v as f32; 3]))
            }
            fn visit_u64<E: de::Error>(self, v: u64) -> Result<Color, E> {
                Ok(Color([v as f32; 3]))
            }
            fn visit_seq<A: SeqAccess<'de>>(self, mut seq: A) -> Result<Color, A::Error> {
                let mut c = [0f32; 3];
                for (i, slot) in c.iter_mut().enumerate() {
                    *slot = seq.next_element::<f32>()?.ok_or_else(|| de::Error::invalid_length(i, &self))?;
                }
                if seq.next_element::<f32>()?.is_some() {
                    return Err(de::Error::invalid_length(4, &self));
                }
                Ok(Color(c))
            }
        }
        d.deserialize_any(V(PhantomData))
    }
}

/// Uniform (`2.0`) or per-axis (`[1, 2, 1]`) scale.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Scale(pub [f32; 3]);

impl<'de> Deserialize<'de> for Scale {
    fn deserialize<D: Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        // Same shape as a colour: one number or three.
        Color::deserialize(d).map(|c| Scale(c.0)).map_err(|e: D::Error| {
            de::Error::custom(
                e.to_string()
                    .replace("a colour: [r, g, b] or a single number for grey", "a scale: one number or [x, y, z]"),
            )
        })
    }
}

/// The whole file.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct SceneFile {
    #[serde(default)]
    pub render: RenderTable,
    pub map: Option<MapTable>,
    #[serde(default)]
    pub materials: BTreeMap<String, Spanned<MaterialTable>>,
    #[serde(default)]
    pub mesh: Vec<Spanned<MeshTable>>,
    #[serde(default)]
    pub camera: Vec<Spanned<CameraTable>>,
    pub animation: Option<Spanned<AnimationTable>>,
}

/// `[animation]`: the shot's frame rate and frame range.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct AnimationTable {
    pub fps: Option<Spanned<f64>>,
    /// `[first, last]`, inclusive.
    pub frames: Option<Spanned<[i64; 2]>>,
}

/// `[[camera.key]]`: a camera's fields at a frame.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraKeyTable {
    pub frame: Option<Spanned<f64>>,
    pub position: Option<Spanned<[f32; 3]>>,
    pub look_at: Option<Spanned<[f32; 3]>>,
    pub up: Option<Spanned<[f32; 3]>>,
    pub fov: Option<Spanned<f32>>,
    pub focal_length: Option<Spanned<f32>>,
    pub focus_distance: Option<Spanned<f32>>,
    /// An equirect camera's XYZ Euler degrees.
    pub rotation: Option<Spanned<[f32; 3]>>,
}

/// `[[mesh.key]]`: a mesh's transform at a frame.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshKeyTable {
    pub frame: Option<Spanned<f64>>,
    pub translate: Option<Spanned<[f32; 3]>>,
    pub rotate: Option<Spanned<[f32; 3]>>,
    pub scale: Option<Spanned<Scale>>,
}

/// `[render]`: every field optional.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct RenderTable {
    pub width: Option<Spanned<u32>>,
    pub height: Option<Spanned<u32>>,
    pub spp: Option<Spanned<u32>>,
    pub max_bounces: Option<u32>,
    pub rr_depth: Option<u32>,
    pub seed: Option<u64>,
    pub clamp_indirect: Option<Spanned<f32>>,
    pub caustic_roughness: Option<Spanned<f32>>,
    pub lighting: Option<Parsed<super::Lighting>>,
    pub support_estimator: Option<Parsed<super::SupportEstimator>>,
    pub light_patches: Option<Parsed<super::LightPatches>>,
    pub support_bounce: Option<Parsed<super::SupportBounce>>,
    pub filter: Option<Parsed<super::PixelFilter>>,
    pub filter_radius: Option<Spanned<f32>>,
    pub sampler: Option<Parsed<super::SamplerKind>>,
    pub passes: Option<Parsed<super::Passes>>,
    pub cryptomatte: Option<bool>,
    pub half_float: Option<bool>,
    pub light_passes: Option<bool>,
    pub denoise: Option<bool>,
    pub exr_compression: Option<Parsed<super::ExrCompression>>,
    pub noise_threshold: Option<Spanned<f32>>,
    pub adaptive_min_spp: Option<Spanned<u32>>,
    pub accel: Option<Parsed<crate::accel::AccelKind>>,
}

/// `[map]`.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MapTable {
    pub radiance: String,
    pub depth: Option<String>,
    pub depth_channel: Option<String>,
    pub origin: Option<Spanned<[f32; 3]>>,
    pub rotation: Option<Spanned<[f32; 3]>>,
    pub scale: Option<Spanned<f32>>,
    pub up: Option<Parsed<crate::map::Up>>,
    pub far: Option<Spanned<f32>>,
    pub intensity: Option<Spanned<f32>>,
    pub depth_surface: Option<Spanned<bool>>,
}

/// `[materials.NAME]`: a `type` and the parameters of that type. Every field is kept with its
/// place, for the messages about it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MaterialTable {
    #[serde(rename = "type")]
    pub ty: Spanned<String>,
    pub albedo: Option<Spanned<Color>>,
    /// An image file whose colour multiplies `albedo` (diffuse).
    pub albedo_texture: Option<Spanned<String>>,
    pub preset: Option<Spanned<String>>,
    pub eta: Option<Spanned<Color>>,
    pub k: Option<Spanned<Color>>,
    pub roughness: Option<Spanned<f32>>,
    pub ior: Option<Spanned<f32>>,
    pub reflectance: Option<Spanned<Color>>,
    pub radiance: Option<Spanned<Color>>,
    pub strength: Option<Spanned<f32>>,
    pub two_sided: Option<Spanned<bool>>,
}

/// `[[mesh]]`: a file or a procedural shape, a class, a material and a transform. Every field is
/// kept with its place, for the messages about it.
#[derive(Debug, Default, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct MeshTable {
    /// Unique among the meshes (kept with its place, for the duplicate-name error).
    pub name: Option<Spanned<String>>,
    pub class: Option<Spanned<Parsed<crate::core::visibility::PrimClass>>>,
    pub material: Option<Spanned<String>>,
    pub file: Option<Spanned<String>>,
    pub shape: Option<Spanned<String>>,
    // Shape parameters.
    pub center: Option<Spanned<[f32; 3]>>,
    pub radius: Option<Spanned<f32>>,
    pub segments: Option<Spanned<u32>>,
    pub rings: Option<Spanned<u32>>,
    pub corners: Option<Spanned<Vec<[f32; 3]>>>,
    pub size: Option<Spanned<Vec<f32>>>,
    pub normal: Option<Spanned<[f32; 3]>>,
    pub tangent: Option<Spanned<[f32; 3]>>,
    pub min: Option<Spanned<[f32; 3]>>,
    pub max: Option<Spanned<[f32; 3]>>,
    pub inward: Option<Spanned<bool>>,
    // Any mesh.
    pub flip_normals: Option<Spanned<bool>>,
    pub smooth: Option<Spanned<bool>>,
    // Transform.
    pub translate: Option<Spanned<[f32; 3]>>,
    pub rotate: Option<Spanned<[f32; 3]>>,
    pub scale: Option<Spanned<Scale>>,
    // Animation.
    #[serde(default)]
    pub key: Vec<Spanned<MeshKeyTable>>,
    pub interpolation: Option<Spanned<String>>,
}

/// `[[camera]]`. Every field is kept with its place, for the messages about it.
#[derive(Debug, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct CameraTable {
    /// Unique among the cameras (kept with its place, for the duplicate-name error).
    pub name: Option<Spanned<String>>,
    #[serde(rename = "type")]
    pub ty: Spanned<String>,
    pub position: Option<Spanned<[f32; 3]>>,
    pub look_at: Option<Spanned<[f32; 3]>>,
    /// A vector for perspective/fisheye; `"+Z"`/`"+Y"` for equirect.
    pub up: Option<Spanned<toml::Value>>,
    pub fov: Option<Spanned<f32>>,
    /// `"vertical"` or `"horizontal"`: the image axis `fov` spans (perspective).
    pub fov_axis: Option<Spanned<String>>,
    /// Focal length in mm, instead of `fov` (perspective).
    pub focal_length: Option<Spanned<f32>>,
    /// Film back width in mm, with `focal_length` (perspective).
    pub sensor_width: Option<Spanned<f32>>,
    /// Film back height in mm, with `sensor_fit = "vertical"` (perspective).
    pub sensor_height: Option<Spanned<f32>>,
    /// `"horizontal"`, `"vertical"` or `"auto"`: the image axis the film back spans (perspective).
    pub sensor_fit: Option<Spanned<String>>,
    /// Thin-lens aperture radius in scene units (perspective).
    pub aperture_radius: Option<Spanned<f32>>,
    /// f-number, with `focal_length`, instead of `aperture_radius` (perspective).
    pub fstop: Option<Spanned<f32>>,
    /// Metres per scene unit, for `fstop` (Blender's Unit Scale).
    pub unit_scale: Option<Spanned<f32>>,
    /// Distance of the plane in focus along the view direction, in scene units (perspective).
    pub focus_distance: Option<Spanned<f32>>,
    pub rotation: Option<Spanned<[f32; 3]>>,
    /// `"top-bottom"`, `"left"` or `"right"`: omni-directional stereo (equirect).
    pub stereo: Option<Spanned<String>>,
    /// Interocular distance in scene units, with `stereo` (equirect).
    pub ipd: Option<Spanned<f32>>,
    /// `[from, to]` elevations in degrees over which the eyes merge towards the poles (equirect).
    pub pole_merge: Option<Spanned<[f32; 2]>>,
    // Animation.
    #[serde(default)]
    pub key: Vec<Spanned<CameraKeyTable>>,
    /// `"linear"` or `"smooth"` between the keys.
    pub interpolation: Option<Spanned<String>>,
    /// A Nuke `.chan` track (perspective).
    pub chan: Option<Spanned<String>>,
    /// The `.chan` file's rotation order (default `"zxy"`, Nuke's).
    pub chan_rotation_order: Option<Spanned<String>>,
    /// `"+Y"` (default: the scene is Y-up like the file) or `"+Z"`.
    pub chan_up: Option<Spanned<String>>,
}
