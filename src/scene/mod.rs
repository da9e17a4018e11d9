//! The scene: what a TOML scene file describes, loaded and checked.
//!
//! A scene is the light-depth map ([`crate::map::MapSpec`], loaded on demand), the meshes (each
//! with a [`PrimClass`] and a material, already in world space), the materials, the named
//! cameras and the render settings. [`Scene::load`] parses the file ([`mod@file`] is its serde
//! schema), resolves relative paths against the file's folder, loads mesh files ([`mesh`]) and
//! validates everything, so the renderer never sees a NaN vertex, a dangling index or an unknown
//! name. Every [`SceneError`] names the file and, where the problem is in the text, its line and
//! column. The format is documented in `docs/scene-format.md`.

// NaN-rejecting comparisons (`!(x > 0.0)`) are deliberate throughout.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod animation;
pub mod camera;
pub mod chan;
pub mod file;
pub mod material;
pub mod mesh;
pub mod mesh_error;
pub mod model_view;
mod obj_lines;
mod ply_lines;
pub mod settings;
pub mod texture;
pub mod track;

use std::collections::HashMap;
use std::ops::Range;
use std::path::{Path, PathBuf};
use std::sync::Arc;

use glam::{Vec2, Vec3};
use toml::Spanned;

use crate::accel::MeshInput;
use crate::core::visibility::PrimClass;
use crate::map::{LightDepthMap, MapError, MapSpec, MapTransform, Up, euler_xyz_deg};
use crate::scene::camera::{
    Camera, CameraPart, FovAxis, MAX_PERSPECTIVE_FOV, MIN_FOV, NamedCamera, Stereo, StereoLayout, ThinLens,
    fov_from_focal_length,
};
use crate::scene::material::{ConductorPreset, Material};
use crate::scene::texture::Texture;

pub use mesh::{MeshTransform, RawMesh};
pub use mesh_error::FileError;
pub use settings::{
    AdaptiveSampling, ExrCompression, LightPatches, Lighting, MAX_FRAME_SIDE, MAX_SPP, Passes, PixelFilter,
    RenderSettings, SamplerKind, SupportBounce, SupportEstimator,
};

/// A triangle mesh in world space.
#[derive(Clone, Debug, PartialEq)]
pub struct Mesh {
    pub name: String,
    pub class: PrimClass,
    /// Index into [`Scene::materials`].
    pub material: u32,
    pub positions: Vec<Vec3>,
    /// Unit per-vertex shading normals, if the source had usable ones.
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    pub indices: Vec<[u32; 3]>,
}

/// A loaded, validated scene.
#[derive(Clone, Debug)]
pub struct Scene {
    /// The scene file (relative paths in it resolve against its folder).
    pub path: PathBuf,
    pub meshes: Vec<Mesh>,
    pub materials: Vec<Material>,
    /// `material_names[i]` names `materials[i]`.
    pub material_names: Vec<String>,
    pub cameras: Vec<NamedCamera>,
    pub map: Option<MapSpec>,
    pub settings: RenderSettings,
    /// The image textures the materials refer to (each file loaded once).
    pub textures: Vec<Arc<Texture>>,
    /// What moves from frame to frame ([`Scene::pose`]); nothing in a still.
    pub animation: animation::Animation,
}

/// Everything that can be wrong with a scene file.
#[derive(Debug, thiserror::Error)]
pub enum SceneError {
    /// The scene file itself cannot be read.
    #[error("scene file '{written}' cannot be read (resolved to '{}'): {message}", resolved.display())]
    Read { written: String, resolved: PathBuf, message: String },
    /// TOML syntax error, or a value of the wrong type / unknown key / bad name.
    #[error("{}:{line}:{col}: {message}", file.display())]
    Syntax { file: PathBuf, line: usize, col: usize, message: String },
    /// A semantic problem; `location` is `file:line:col` (or just the file).
    #[error("{location}: {message}")]
    Invalid { location: String, message: String },
    /// A file the scene refers to is not a readable file: `problem` says what it is instead
    /// ([`crate::core::file_check::not_a_file`]).
    #[error("{location}: {what} file '{written}' {problem} (resolved to '{}')", resolved.display())]
    MissingFile { location: String, what: &'static str, written: String, resolved: PathBuf, problem: String },
    /// The map could not be loaded.
    /// (The map error is part of the message, not a `source`, so that error chains do not
    /// print it twice.)
    #[error("{}: [map]: {error}", file.display())]
    Map { file: PathBuf, error: MapError },
    /// [`Scene::camera`] was asked for a name the scene does not define.
    #[error("{}: unknown camera '{name}': {available}", file.display())]
    UnknownCamera { file: PathBuf, name: String, available: String },
}

/// 1-based line and column (in characters) of byte `offset` in `text`.
pub fn line_col(text: &str, offset: usize) -> (usize, usize) {
    let mut off = offset.min(text.len());
    while !text.is_char_boundary(off) {
        off -= 1;
    }
    let before = &text[..off];
    let line = before.matches('\n').count() + 1;
    let col = before.rsplit('\n').next().map_or(0, |l| l.chars().count()) + 1;
    (line, col)
}

struct Ctx<'a> {
    text: &'a str,
    file: &'a Path,
    base: &'a Path,
}

impl Ctx<'_> {
    fn at(&self, span: std::ops::Range<usize>) -> String {
        let (l, c) = line_col(self.text, span.start);
        format!("{}:{l}:{c}", self.file.display())
    }

    fn err<T>(&self, span: std::ops::Range<usize>, message: impl Into<String>) -> Result<T, SceneError> {
        Err(SceneError::Invalid { location: self.at(span), message: message.into() })
    }

    /// [`Self::err`] at `span` where the value is written, else at the file.
    fn err_at<T>(&self, span: Option<std::ops::Range<usize>>, message: impl Into<String>) -> Result<T, SceneError> {
        match span {
            Some(span) => self.err(span, message),
            None => self.err_file(message),
        }
    }

    /// An error about a field of the table at `table`, for the thing `what` it defines ("mesh
    /// 'floor'"): at the field (`Some`: where it is written), or at the table (`None`: a field
    /// that is missing, or the table as a whole).
    fn field_error(
        &self,
        what: &str,
        table: &Range<usize>,
        field: Option<Range<usize>>,
        message: String,
    ) -> SceneError {
        SceneError::Invalid {
            location: self.at(field.unwrap_or_else(|| table.clone())),
            message: format!("{what}: {message}"),
        }
    }

    fn err_file<T>(&self, message: impl Into<String>) -> Result<T, SceneError> {
        Err(SceneError::Invalid { location: self.file.display().to_string(), message: message.into() })
    }

    fn resolve(&self, written: &str) -> PathBuf {
        let p = Path::new(written);
        if p.is_absolute() { p.to_path_buf() } else { self.base.join(p) }
    }

    /// The file `written` names, resolved; a [`SceneError::MissingFile`] pointing at where it
    /// is written if there is no such file.
    fn existing_file(&self, written: &Spanned<String>, what: &'static str) -> Result<PathBuf, SceneError> {
        let resolved = self.resolve(written.get_ref());
        if let Some(problem) = crate::core::file_check::not_a_file(&resolved) {
            return Err(SceneError::MissingFile {
                location: self.at(written.span()),
                what,
                written: written.get_ref().clone(),
                resolved,
                problem,
            });
        }
        Ok(resolved)
    }
}

fn v3(a: [f32; 3]) -> Vec3 {
    Vec3::from_array(a)
}

impl Scene {
    /// Read and validate the scene file at `path`.
    pub fn load(path: &Path) -> Result<Scene, SceneError> {
        let text = std::fs::read_to_string(path).map_err(|e| SceneError::Read {
            written: path.display().to_string(),
            resolved: std::path::absolute(path).unwrap_or_else(|_| path.to_path_buf()),
            message: e.to_string(),
        })?;
        Scene::from_toml_str(&text, path)
    }

    /// Parse scene text as if it were the file `file` (used for messages and to resolve relative
    /// paths against `file`'s folder).
    pub fn from_toml_str(text: &str, file: &Path) -> Result<Scene, SceneError> {
        let raw: file::SceneFile = toml::from_str(text).map_err(|e| {
            let (line, col) = e.span().map(|s| line_col(text, s.start)).unwrap_or((0, 0));
            SceneError::Syntax {
                file: file.to_path_buf(),
                line,
                col,
                message: crate::core::plain::plain(e.message().trim()),
            }
        })?;
        let base = file.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let ctx = Ctx { text, file, base };

        let settings = render_settings(&ctx, raw.render)?;
        let map = raw.map.map(|m| map_spec(&ctx, m)).transpose()?;

        let mut materials = Vec::new();
        let mut material_names = Vec::new();
        let mut textures = Textures::default();
        for (name, m) in raw.materials {
            let table = m.span();
            let mat = material(&ctx, &name, m.into_inner(), table, &mut textures)?;
            materials.push(mat);
            material_names.push(name);
        }

        // Names first, so that a duplicate is reported before any mesh file is read.
        let named = |name: String, written: &Option<Spanned<String>>, table| Named {
            name,
            written: written.as_ref().map(|n| n.span()),
            table,
        };
        let mesh_names: Vec<_> = raw
            .mesh
            .iter()
            .enumerate()
            .map(|(i, m)| named(mesh_name(m.get_ref(), i), &m.get_ref().name, m.span()))
            .collect();
        unique_names(&ctx, "mesh", &mesh_names)?;
        let camera_names: Vec<_> = raw
            .camera
            .iter()
            .enumerate()
            .map(|(i, c)| named(camera_name(c.get_ref(), i), &c.get_ref().name, c.span()))
            .collect();
        unique_names(&ctx, "camera", &camera_names)?;

        let (fps, frames) = animation::animation_table(&ctx, raw.animation)?;
        let mut meshes = Vec::new();
        let mut moving = Vec::new();
        for (i, m) in raw.mesh.into_iter().enumerate() {
            let table = m.span();
            let (mesh, motion) = build_mesh(&ctx, i, m.into_inner(), table, &mut materials, &mut material_names)?;
            meshes.push(mesh);
            moving.extend(motion);
        }

        let mut cameras = Vec::new();
        let mut moving_cameras = Vec::new();
        for (i, c) in raw.camera.into_iter().enumerate() {
            let span = c.span();
            let (cam, motion) = animated_camera(&ctx, i, c.into_inner(), span)?;
            cameras.push(cam);
            if let Some(m) = motion {
                moving_cameras.push((i, m));
            }
        }
        let frames = frames.or_else(|| animation::key_range(&moving_cameras, &moving));
        let animation = animation::Animation { fps, frames, cameras: moving_cameras, meshes: moving };

        let mut scene = Scene {
            path: file.to_path_buf(),
            meshes,
            materials,
            material_names,
            cameras,
            map,
            settings,
            textures: textures.list,
            animation,
        };
        // Every command sees an animated scene as it is at its first frame (a keyed mesh's
        // still transform is not where it ever is); `render --frame` poses it again.
        if let Some((first, _)) = scene.animation.frames.filter(|_| scene.animation.is_animated()) {
            scene.pose(first)?;
        }
        Ok(scene)
    }

    /// Place the cameras and move the meshes as they are at `frame` (a still scene is the same
    /// at every frame). Only synthetic meshes move, so the map and everything computed from the
    /// room stay valid. The error says which mesh cannot be placed at that frame.
    pub fn pose(&mut self, frame: i64) -> Result<(), SceneError> {
        let f = frame as f64;
        for m in &self.animation.meshes {
            let raw = m.posed(f).map_err(|e| SceneError::Invalid {
                location: self.path.display().to_string(),
                message: format!("mesh '{}' at frame {frame}: {e}", self.meshes[m.mesh].name),
            })?;
            let mesh = &mut self.meshes[m.mesh];
            mesh.positions = raw.positions;
            mesh.normals = raw.normals;
            mesh.uvs = raw.uvs;
            mesh.indices = raw.indices;
        }
        // Every animated field is set from its track, so posing the camera posed last is the
        // same as posing the still one.
        for (i, m) in &self.animation.cameras {
            let c = &mut self.cameras[*i].camera;
            *c = m.apply(c, f);
        }
        Ok(())
    }

    /// The folder relative paths resolve against.
    pub fn base_dir(&self) -> &Path {
        self.path.parent().filter(|p| !p.as_os_str().is_empty()).unwrap_or(Path::new("."))
    }

    /// Load the `[map]`, if the scene has one. (Directional lighting is the caller's choice:
    /// call [`LightDepthMap::make_directional`] for [`Lighting::Directional`].)
    ///
    /// With `depth = "meshes"` the depth is computed from the modelled meshes through the
    /// default ray engine; [`Scene::load_map_with`] names the engine.
    pub fn load_map(&self) -> Result<Option<LightDepthMap>, SceneError> {
        self.load_map_with(crate::accel::AccelKind::default())
    }

    /// [`Scene::load_map`], computing a `depth = "meshes"` map's depth with the ray engine
    /// `accel` names ([`model_view::depth_from_meshes`]).
    pub fn load_map_with(&self, accel: crate::accel::AccelKind) -> Result<Option<LightDepthMap>, SceneError> {
        let Some(spec) = &self.map else { return Ok(None) };
        let map_err = |error| SceneError::Map { file: self.path.clone(), error };
        let map = LightDepthMap::load(spec, self.base_dir()).map_err(map_err)?;
        if !spec.from_meshes {
            return Ok(Some(map));
        }
        let depth = self.depth_from_meshes(&map, accel)?;
        let depth = depth.into_iter().map(|p| p.depth).collect();
        map.with_depth(depth, spec.far).map(Some).map_err(map_err)
    }

    /// The depth of every pixel of `map` (as placed by its transform) from this scene's
    /// environment and support meshes, with the coverage of each pixel's nearest surface
    /// ([`model_view::depth_from_meshes`]). Refused when the scene has no such mesh, or when no
    /// map pixel sees one (an origin outside the modelled room).
    pub fn depth_from_meshes(
        &self,
        map: &LightDepthMap,
        accel: crate::accel::AccelKind,
    ) -> Result<Vec<model_view::PixelDepth>, SceneError> {
        let invalid = |message: String| SceneError::Invalid {
            location: self.path.display().to_string(),
            message: format!("[map] depth = \"meshes\": {message}"),
        };
        let (inputs, _) = self.modelled_inputs();
        if inputs.is_empty() {
            return Err(invalid(
                "the scene has no environment or support mesh to take the depth from: model the room (floor, walls, \
                 ceiling) as meshes of class \"environment\" or \"support\""
                    .into(),
            ));
        }
        let t = map.transform();
        let job = model_view::DepthJob { transform: t, width: map.width(), height: map.height() };
        let depth = crate::accel::with_engine(accel, &inputs, job).map_err(|e| invalid(e.to_string()))?;
        if depth.iter().all(|p| !p.depth.is_finite()) {
            let o = t.origin;
            return Err(invalid(format!(
                "no map pixel sees a modelled mesh from the map origin [{}, {}, {}]: check [map] origin (the \
                 capture point, in the scene's units), up and rotation",
                o.x, o.y, o.z
            )));
        }
        Ok(depth)
    }

    /// The camera called `name`, or the first one for `None`.
    pub fn camera(&self, name: Option<&str>) -> Result<&NamedCamera, SceneError> {
        let available = || {
            if self.cameras.is_empty() {
                "the scene defines no [[camera]]".to_string()
            } else {
                format!(
                    "available cameras: {}",
                    self.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>().join(", ")
                )
            }
        };
        match name {
            None => self.cameras.first().ok_or_else(|| SceneError::UnknownCamera {
                file: self.path.clone(),
                name: "(first)".into(),
                available: available(),
            }),
            Some(n) => self.cameras.iter().find(|c| c.name == n).ok_or_else(|| SceneError::UnknownCamera {
                file: self.path.clone(),
                name: n.to_string(),
                available: available(),
            }),
        }
    }

    /// The meshes as ray-engine input for a render in `lighting` (geometry id = index into
    /// [`Scene::meshes`]). In full lighting every mesh is ordinary geometry that blocks light, so
    /// each is synthetic there, whatever its class in the file; the map-lit modes keep the
    /// classes, which the engine's occlusion table reads.
    pub fn engine_inputs(&self, lighting: Lighting) -> Vec<MeshInput<'_>> {
        self.meshes
            .iter()
            .map(|m| {
                let class = match lighting {
                    Lighting::Full => PrimClass::Synthetic,
                    Lighting::LightDepth | Lighting::Directional => m.class,
                };
                MeshInput { name: &m.name, positions: &m.positions, indices: &m.indices, class }
            })
            .collect()
    }

    /// [`Scene::engine_inputs`] with the synthetic meshes left empty (their ids kept): the
    /// modelled room alone, as the map captured it, to build what depends on the room only.
    pub fn room_inputs(&self, lighting: Lighting) -> Vec<MeshInput<'_>> {
        let mut inputs = self.engine_inputs(lighting);
        for (i, m) in inputs.iter_mut().enumerate() {
            if self.meshes[i].class == PrimClass::Synthetic {
                m.positions = &[];
                m.indices = &[];
            }
        }
        inputs
    }

    /// Is any mesh of class `c` present?
    pub fn has_class(&self, c: PrimClass) -> bool {
        self.meshes.iter().any(|m| m.class == c)
    }
}

fn render_settings(ctx: &Ctx<'_>, r: file::RenderTable) -> Result<RenderSettings, SceneError> {
    let d = RenderSettings::default();
    let mut s = RenderSettings {
        width: value(&r.width).unwrap_or(d.width),
        height: value(&r.height).unwrap_or(d.height),
        spp: value(&r.spp).unwrap_or(d.spp),
        max_bounces: r.max_bounces.unwrap_or(d.max_bounces),
        rr_depth: r.rr_depth.unwrap_or(d.rr_depth),
        seed: r.seed.unwrap_or(d.seed),
        clamp_indirect: value(&r.clamp_indirect),
        caustic_roughness: value(&r.caustic_roughness),
        lighting: r.lighting.map_or(d.lighting, |p| p.0),
        support_estimator: r.support_estimator.map_or(d.support_estimator, |p| p.0),
        light_patches: r.light_patches.map_or(d.light_patches, |p| p.0),
        support_bounce: r.support_bounce.map_or(d.support_bounce, |p| p.0),
        filter: r.filter.map_or(d.filter, |p| p.0),
        sampler: r.sampler.map_or(d.sampler, |p| p.0),
        passes: r.passes.map_or(d.passes, |p| p.0),
        cryptomatte: r.cryptomatte.unwrap_or(d.cryptomatte),
        half_float: r.half_float.unwrap_or(d.half_float),
        light_passes: r.light_passes.unwrap_or(d.light_passes),
        denoise: r.denoise.unwrap_or(d.denoise),
        exr_compression: r.exr_compression.map_or(d.exr_compression, |c| c.0),
        adaptive: None,
        accel: r.accel.map_or(d.accel, |p| p.0),
    };
    // Each message is at the value it is about (`file:line:column`).
    let (threshold, min) = (&r.noise_threshold, &r.adaptive_min_spp);
    match (value(threshold), value(min)) {
        (Some(t), _) if !(t.is_finite() && t > 0.0) => {
            return ctx.err_at(span(threshold), format!("[render] noise_threshold = {t}: expected a finite number > 0 (omit it to take spp samples everywhere)"));
        }
        (Some(threshold), min_spp) => {
            let min_spp = min_spp.unwrap_or(AdaptiveSampling::DEFAULT_MIN_SPP);
            if min_spp == 0 {
                return ctx.err_at(span(min), "[render] adaptive_min_spp = 0: expected at least 1 sample");
            }
            s.adaptive = Some(AdaptiveSampling { threshold, min_spp });
        }
        (None, Some(_)) => {
            return ctx.err_at(
                span(min),
                "[render] adaptive_min_spp needs noise_threshold (adaptive sampling is off without it)",
            );
        }
        (None, None) => {}
    }
    for (name, v, got) in [("width", &r.width, s.width), ("height", &r.height, s.height), ("spp", &r.spp, s.spp)] {
        if got == 0 {
            return ctx.err_at(span(v), format!("[render] {name} = 0: expected at least 1"));
        }
        if name != "spp" && got > MAX_FRAME_SIDE {
            return ctx.err_at(span(v), format!("[render] {name} = {got}: expected at most {MAX_FRAME_SIDE} pixels"));
        }
        if name == "spp" && got > MAX_SPP {
            return ctx.err_at(span(v), format!("[render] spp = {got}: expected at most {MAX_SPP} samples per pixel"));
        }
    }
    if let Some(c) = s.clamp_indirect
        && !(c.is_finite() && c > 0.0)
    {
        return ctx.err_at(
            span(&r.clamp_indirect),
            format!("[render] clamp_indirect = {c}: expected a finite number > 0 (omit it for no clamp)"),
        );
    }
    if let Some(c) = s.caustic_roughness
        && !(c.is_finite() && c > 0.0 && c <= 1.0)
    {
        return ctx.err_at(
            span(&r.caustic_roughness),
            format!(
                "[render] caustic_roughness = {c}: expected a roughness in (0, 1] (omit it for exact specular caustics)"
            ),
        );
    }
    if let Some(rad) = value(&r.filter_radius) {
        if !(rad.is_finite() && (0.5..=16.0).contains(&rad)) {
            return ctx.err_at(
                span(&r.filter_radius),
                format!("[render] filter_radius = {rad}: expected pixels in [0.5, 16]"),
            );
        }
        s.filter = s.filter.with_radius(rad);
    }
    Ok(s)
}

/// The value of an optional field kept with its place in the text.
fn value<T: Copy>(v: &Option<Spanned<T>>) -> Option<T> {
    v.as_ref().map(|v| *v.get_ref())
}

/// Where an optional field is written, if it is.
fn span<T>(v: &Option<Spanned<T>>) -> Option<std::ops::Range<usize>> {
    v.as_ref().map(|v| v.span())
}

/// A `rotation` as written (XYZ Euler degrees), checked before it becomes a quaternion (whose
/// NaNs would be all the message could show).
fn euler_degrees(rotation: Option<[f32; 3]>) -> Result<Vec3, String> {
    let r = v3(rotation.unwrap_or([0.0; 3]));
    if !r.is_finite() {
        return Err(format!("rotation = {r}: expected finite XYZ Euler angles in degrees"));
    }
    Ok(r)
}

fn map_spec(ctx: &Ctx<'_>, m: file::MapTable) -> Result<MapSpec, SceneError> {
    // Only a written value can be bad, so each message is at its `file:line:column`.
    let rotation = match euler_degrees(value(&m.rotation)) {
        Ok(r) => r,
        Err(e) => return ctx.err_at(span(&m.rotation), format!("[map] {e}")),
    };
    let origin = v3(value(&m.origin).unwrap_or([0.0; 3]));
    if !origin.is_finite() {
        return ctx.err_at(span(&m.origin), format!("[map] origin = {origin}: expected a finite point"));
    }
    let scale = value(&m.scale).unwrap_or(1.0);
    if !(scale.is_finite() && scale > 0.0) {
        return ctx.err_at(
            span(&m.scale),
            format!("[map] scale = {scale}: expected a finite number > 0 (world units per map unit)"),
        );
    }
    let transform = MapTransform::new(origin, rotation, scale, m.up.map_or(Up::Z, |u| u.0));
    transform
        .validate()
        .map_err(|e| SceneError::Invalid { location: ctx.file.display().to_string(), message: format!("[map] {e}") })?;
    let far = value(&m.far);
    if let Some(f) = far
        && !(f > 0.0)
    {
        return ctx.err_at(span(&m.far), format!("[map] far = {f}: expected a distance > 0 (map units)"));
    }
    let intensity = value(&m.intensity).unwrap_or(1.0);
    if !(intensity.is_finite() && intensity >= 0.0) {
        return ctx.err_at(span(&m.intensity), format!("[map] intensity = {intensity}: expected a finite number >= 0"));
    }
    // `depth = "meshes"`: the distance to the modelled meshes (a file of that name is written
    // "./meshes").
    let from_meshes = m.depth.as_deref() == Some("meshes");
    if from_meshes && let Some(c) = &m.depth_channel {
        return ctx.err_file(format!(
            "[map] depth_channel = \"{c}\" with depth = \"meshes\": the depth is taken from the meshes, not from a \
             channel; remove one of them"
        ));
    }
    Ok(MapSpec {
        radiance: PathBuf::from(m.radiance),
        depth: m.depth.filter(|_| !from_meshes).map(PathBuf::from),
        depth_channel: m.depth_channel,
        transform,
        far,
        intensity,
        from_meshes,
        depth_surface: value(&m.depth_surface).unwrap_or(true),
    })
}

/// The textures loaded so far, each file once.
#[derive(Default)]
struct Textures {
    list: Vec<Arc<Texture>>,
    by_path: HashMap<PathBuf, u32>,
}

impl Textures {
    /// The index of the texture `written` (a path as the scene file gives it), loading it on
    /// first use. `albedo` is the factor it will be multiplied by, to check the product is a
    /// reflectance.
    fn albedo(
        &mut self,
        ctx: &Ctx<'_>,
        material: &str,
        written: &Spanned<String>,
        albedo: Vec3,
    ) -> Result<u32, SceneError> {
        let resolved = ctx.existing_file(written, "texture")?;
        let index = match self.by_path.get(&resolved) {
            Some(&i) => i,
            None => {
                let t = Texture::load(&resolved).or_else(|e| {
                    ctx.err(
                        written.span(),
                        format!("material '{name}': albedo_texture '{}': {e}", resolved.display(), name = material),
                    )
                })?;
                self.list.push(Arc::new(t));
                self.by_path.insert(resolved.clone(), self.list.len() as u32 - 1);
                self.list.len() as u32 - 1
            }
        };
        let peak = self.list[index as usize].max_value() * albedo.max_element();
        if peak > 1.0 {
            return ctx.err(
                written.span(),
                format!(
                    "material '{material}': albedo_texture '{}' times albedo reaches {peak}: a reflectance must stay ≤ 1 \
                     (scale the texture down with albedo = [r, g, b])",
                    resolved.display()
                ),
            );
        }
        Ok(index)
    }
}

fn material(
    ctx: &Ctx<'_>,
    name: &str,
    m: file::MaterialTable,
    table: Range<usize>,
    textures: &mut Textures,
) -> Result<Material, SceneError> {
    // Each message is at the field it is about (`file:line:column`), one about a missing field
    // at the table.
    let what = format!("material '{name}'");
    let bad = |field: Option<Range<usize>>, message: String| ctx.field_error(&what, &table, field, message);
    let written: [(&str, Option<Range<usize>>); 11] = [
        ("albedo", span(&m.albedo)),
        ("albedo_texture", span(&m.albedo_texture)),
        ("preset", span(&m.preset)),
        ("eta", span(&m.eta)),
        ("k", span(&m.k)),
        ("roughness", span(&m.roughness)),
        ("ior", span(&m.ior)),
        ("reflectance", span(&m.reflectance)),
        ("radiance", span(&m.radiance)),
        ("strength", span(&m.strength)),
        ("two_sided", span(&m.two_sided)),
    ];
    let ty = m.ty.get_ref().as_str();
    let allowed: &[&str] = match ty {
        "diffuse" => &["albedo", "albedo_texture"],
        "conductor" => &["preset", "eta", "k", "roughness"],
        "dielectric" => &["ior", "roughness"],
        "mirror" => &["reflectance"],
        "emissive" => &["radiance", "strength", "albedo", "two_sided"],
        _ => {
            return Err(bad(
                Some(m.ty.span()),
                format!("unknown type '{ty}': expected one of {}", Material::TYPES.join(", ")),
            ));
        }
    };
    if let Some((field, at)) = first_not_taken(&written, allowed) {
        return Err(bad(
            Some(at),
            format!("'{field}' does not apply to type '{ty}' (it takes: {})", allowed.join(", ")),
        ));
    }
    let c = |x: &Option<Spanned<file::Color>>, d: f32| value(x).map_or(Vec3::splat(d), |c| v3(c.0));
    let mat = match ty {
        "diffuse" => match &m.albedo_texture {
            None => Material::Diffuse { albedo: c(&m.albedo, 0.8), texture: None },
            Some(t) => {
                // A texture stands for the colour: the albedo only scales it (1 unless given).
                let albedo = c(&m.albedo, 1.0);
                Material::Diffuse { albedo, texture: Some(textures.albedo(ctx, name, t, albedo)?) }
            }
        },
        "conductor" => {
            let (eta, k) = match &m.preset {
                Some(p) => {
                    let preset: ConductorPreset = p.get_ref().parse().map_err(|e: String| bad(Some(p.span()), e))?;
                    preset.eta_k()
                }
                None => match (value(&m.eta), value(&m.k)) {
                    (Some(e), Some(k)) => (v3(e.0), v3(k.0)),
                    _ => {
                        return Err(bad(
                            None,
                            "a conductor needs preset = \"gold\" (or silver, copper, aluminium) or both eta and k"
                                .into(),
                        ));
                    }
                },
            };
            let eta = value(&m.eta).map_or(eta, |e| v3(e.0));
            let k = value(&m.k).map_or(k, |x| v3(x.0));
            Material::Conductor { eta, k, roughness: value(&m.roughness).unwrap_or(0.0) }
        }
        "dielectric" => {
            Material::Dielectric { ior: value(&m.ior).unwrap_or(1.5), roughness: value(&m.roughness).unwrap_or(0.0) }
        }
        "mirror" => Material::Mirror { reflectance: c(&m.reflectance, 1.0) },
        _ => {
            let Some(r) = value(&m.radiance) else {
                return Err(bad(None, "an emissive material needs radiance = [r, g, b]".into()));
            };
            let strength = value(&m.strength).unwrap_or(1.0);
            if !(strength.is_finite() && strength >= 0.0) {
                return Err(bad(span(&m.strength), format!("strength = {strength}: expected a finite number >= 0")));
            }
            Material::Emissive {
                radiance: v3(r.0) * strength,
                albedo: c(&m.albedo, 0.0),
                two_sided: value(&m.two_sided).unwrap_or(true),
            }
        }
    };
    // At the parameter that is bad; a default one (a preset's eta with a k given) at the table.
    mat.check().map_err(|(part, e)| bad(written.iter().find(|(f, _)| *f == part).and_then(|(_, at)| at.clone()), e))?;
    Ok(mat)
}

/// Mesh `index`'s name: its `name`, or `<file stem or shape>#<index>`.
fn mesh_name(m: &file::MeshTable, index: usize) -> String {
    if let Some(n) = &m.name {
        return n.get_ref().clone();
    }
    let default_name = match (&m.file, &m.shape) {
        (Some(f), _) => Path::new(f.get_ref()).file_stem().and_then(|s| s.to_str()).unwrap_or("mesh").to_string(),
        (None, Some(s)) => s.get_ref().clone(),
        _ => "mesh".into(),
    };
    format!("{default_name}#{index}")
}

/// Camera `index`'s name: its `name`, or `camera<index>`.
fn camera_name(c: &file::CameraTable, index: usize) -> String {
    c.name.as_ref().map_or_else(|| format!("camera{index}"), |n| n.get_ref().clone())
}

/// A `[[mesh]]` or `[[camera]]` table's name, for [`unique_names`].
struct Named {
    name: String,
    /// Where its `name` is written; `None`: it has none, and `name` is its default.
    written: Option<std::ops::Range<usize>>,
    /// The table.
    table: std::ops::Range<usize>,
}

impl Named {
    fn at(&self) -> std::ops::Range<usize> {
        self.written.clone().unwrap_or_else(|| self.table.clone())
    }
}

/// The names of the `[[mesh]]` or `[[camera]]` tables (`kind`) must be unique: `--camera NAME`
/// and the messages would otherwise pick one of two silently. The error is at the second entry
/// and names both, by index (from 0, as the default names count) and line.
fn unique_names(ctx: &Ctx<'_>, kind: &str, entries: &[Named]) -> Result<(), SceneError> {
    let line = |i: usize| line_col(ctx.text, entries[i].at().start).0;
    let mut first: HashMap<&str, usize> = HashMap::new();
    for (i, e) in entries.iter().enumerate() {
        let Some(&j) = first.get(e.name.as_str()) else {
            first.insert(&e.name, i);
            continue;
        };
        // A default name can only collide with a written one (the defaults hold the index).
        let unnamed = [j, i].into_iter().find(|&k| entries[k].written.is_none());
        let why = unnamed.map_or(String::new(), |k| format!(" ({kind} {k} has no name and gets that one by default)"));
        return ctx.err(
            e.at(),
            format!(
                "{kind} {j} (line {}) and {kind} {i} (line {}) are both named \"{}\"{why}: names must be unique",
                line(j),
                line(i),
                e.name
            ),
        );
    }
    Ok(())
}

const SHAPES: [&str; 5] = ["sphere", "quad", "rect", "box", "disk"];

/// The most `segments` (or `rings`) a procedural sphere or disk takes: 4096 × 2048 is a sphere
/// of 17 million triangles already, and a mistyped count must not try to allocate the machine
/// away before anything is rendered.
pub const MAX_SEGMENTS: u32 = 4096;

fn build_mesh(
    ctx: &Ctx<'_>,
    index: usize,
    mut m: file::MeshTable,
    table: Range<usize>,
    materials: &mut Vec<Material>,
    names: &mut Vec<String>,
) -> Result<(Mesh, Option<animation::MeshMotion>), SceneError> {
    let name = mesh_name(&m, index);
    let keys = std::mem::take(&mut m.key);
    // Each message is at the field it is about (`file:line:column`); one about a missing field,
    // or about the mesh as a whole (its triangles), at the table.
    let what = format!("mesh '{name}'");
    let bad = |field: Option<Range<usize>>, message: String| ctx.field_error(&what, &table, field, message);

    let class = m.class.as_ref().map_or(PrimClass::Synthetic, |c| c.get_ref().0);

    // Shape parameters written, for "does not apply" checks.
    let params: [(&str, Option<Range<usize>>); 11] = [
        ("center", span(&m.center)),
        ("radius", span(&m.radius)),
        ("segments", span(&m.segments)),
        ("rings", span(&m.rings)),
        ("corners", span(&m.corners)),
        ("size", span(&m.size)),
        ("normal", span(&m.normal)),
        ("tangent", span(&m.tangent)),
        ("min", span(&m.min)),
        ("max", span(&m.max)),
        ("inward", span(&m.inward)),
    ];
    let check_params = |what: &str, allowed: &[&str]| -> Result<(), SceneError> {
        if let Some((p, at)) = first_not_taken(&params, allowed) {
            let takes = if allowed.is_empty() { "no shape parameters".to_string() } else { allowed.join(", ") };
            return Err(bad(Some(at), format!("'{p}' does not apply to {what} (it takes: {takes})")));
        }
        Ok(())
    };
    let size = m.size.as_ref().map(|s| s.get_ref().as_slice());

    let mut raw = match (&m.file, &m.shape) {
        (Some(_), Some(_)) => {
            return Err(bad(
                last_written([span(&m.file), span(&m.shape)]),
                "give either file = ... or shape = ..., not both".into(),
            ));
        }
        (None, None) => {
            return Err(bad(None, format!("needs file = \"path\" or shape = one of {}", SHAPES.join(", "))));
        }
        (Some(f), None) => {
            check_params("a mesh file", &[])?;
            let resolved = ctx.existing_file(f, "mesh")?;
            // The file's own problem is at its line in it; here, at the `file` that names it.
            mesh::load_file(&resolved).map_err(|e| bad(Some(f.span()), e.at(&resolved)))?
        }
        (None, Some(shape)) => {
            let s = shape.get_ref().as_str();
            // Coordinates must be finite as read into 32-bit floats (1e39 is infinite there); a
            // NaN would otherwise surface as a vertex of the mesh, or fail a later check ("must
            // be below max", "normal is zero") that names something else. (A quad's size has its
            // own check.)
            let vectors = [
                ("center", &m.center),
                ("normal", &m.normal),
                ("tangent", &m.tangent),
                ("min", &m.min),
                ("max", &m.max),
            ];
            for (field, v) in vectors {
                if let Some(v) = v.as_ref().filter(|v| !v3(*v.get_ref()).is_finite()) {
                    return Err(bad(
                        Some(v.span()),
                        format!("{field} = {}: expected finite coordinates (within ±3.4e38)", v3(*v.get_ref())),
                    ));
                }
            }
            if let Some(c) = m.corners.as_ref().filter(|c| !c.get_ref().iter().flatten().all(|x| x.is_finite())) {
                return Err(bad(Some(c.span()), "corners: expected finite coordinates (within ±3.4e38)".into()));
            }
            let center = v3(value(&m.center).unwrap_or([0.0; 3]));
            match s {
                "sphere" => {
                    check_params("a sphere", &["center", "radius", "segments", "rings"])?;
                    let r = value(&m.radius).unwrap_or(1.0);
                    if !(r.is_finite() && r > 0.0) {
                        return Err(bad(span(&m.radius), format!("sphere radius = {r}: expected > 0")));
                    }
                    let seg = value(&m.segments).unwrap_or(64);
                    if !(3..=MAX_SEGMENTS).contains(&seg) {
                        return Err(bad(
                            span(&m.segments),
                            format!("sphere segments = {seg}: expected 3 to {MAX_SEGMENTS}"),
                        ));
                    }
                    let rings = value(&m.rings).unwrap_or((seg / 2).max(2));
                    if !(2..=MAX_SEGMENTS).contains(&rings) {
                        return Err(bad(
                            span(&m.rings),
                            format!("sphere rings = {rings}: expected 2 to {MAX_SEGMENTS}"),
                        ));
                    }
                    mesh::sphere(center, r, seg, rings)
                }
                "quad" | "rect" => {
                    check_params("a quad", &["corners", "center", "size", "normal", "tangent"])?;
                    if let Some(c) = &m.corners {
                        let placed = first_written([span(&m.center), span(&m.size), span(&m.normal), span(&m.tangent)]);
                        if placed.is_some() {
                            return Err(bad(
                                last_written([Some(c.span()), placed]),
                                "give a quad either corners = [[..] x4] or center/size/normal, not both".into(),
                            ));
                        }
                        let c = c.get_ref();
                        if c.len() != 4 {
                            return Err(bad(span(&m.corners), format!("a quad needs 4 corners, got {}", c.len())));
                        }
                        mesh::quad_corners([v3(c[0]), v3(c[1]), v3(c[2]), v3(c[3])])
                    } else {
                        let size = match size {
                            None => Vec2::ONE,
                            Some([w, h]) if *w > 0.0 && *h > 0.0 && w.is_finite() && h.is_finite() => Vec2::new(*w, *h),
                            // A negative side mirrored the quad: it faced away from its normal.
                            Some([w, h]) => {
                                return Err(bad(
                                    span(&m.size),
                                    format!("quad size = [{w}, {h}]: expected a finite width and height > 0"),
                                ));
                            }
                            Some(other) => {
                                return Err(bad(
                                    span(&m.size),
                                    format!("a quad's size is [width, height], got {} numbers", other.len()),
                                ));
                            }
                        };
                        let n = v3(value(&m.normal).unwrap_or([0.0, 0.0, 1.0]));
                        match mesh::quad(center, size, n, value(&m.tangent).map(v3)) {
                            Some(q) => q,
                            // A zero normal is written (the default is +Z); else the tangent is.
                            None => {
                                let at = if n == Vec3::ZERO || m.tangent.is_none() {
                                    span(&m.normal)
                                } else {
                                    span(&m.tangent)
                                };
                                return Err(bad(at, "quad normal is zero or tangent is parallel to it".into()));
                            }
                        }
                    }
                }
                "box" => {
                    check_params("a box", &["min", "max", "center", "size", "inward"])?;
                    let (mn, mx) = match (value(&m.min), value(&m.max), size) {
                        (Some(a), Some(b), None) if m.center.is_none() => (v3(a), v3(b)),
                        (None, None, Some([x, y, z])) => {
                            let h = Vec3::new(*x, *y, *z) * 0.5;
                            (center - h, center + h)
                        }
                        _ => {
                            // Both ways given: at the later of the two; a size of other than
                            // three numbers: at it; else one is incomplete, at the table.
                            let corners = first_written([span(&m.min), span(&m.max)]);
                            let centred = first_written([span(&m.center), span(&m.size)]);
                            let at = match (&corners, &centred, size) {
                                (Some(_), Some(_), _) => last_written([corners, centred]),
                                (None, _, Some(s)) if s.len() != 3 => span(&m.size),
                                _ => None,
                            };
                            return Err(bad(at, "a box needs min and max, or center and size = [x, y, z]".into()));
                        }
                    };
                    if !(mx.cmpgt(mn).all()) {
                        return Err(bad(
                            last_written([span(&m.min), span(&m.max)]),
                            format!("box min {mn} must be below max {mx} on every axis"),
                        ));
                    }
                    mesh::box_mesh(mn, mx, value(&m.inward).unwrap_or(false))
                }
                "disk" => {
                    check_params("a disk", &["center", "radius", "normal", "segments"])?;
                    let r = value(&m.radius).unwrap_or(1.0);
                    if !(r.is_finite() && r > 0.0) {
                        return Err(bad(span(&m.radius), format!("disk radius = {r}: expected > 0")));
                    }
                    let seg = value(&m.segments).unwrap_or(64);
                    if !(3..=MAX_SEGMENTS).contains(&seg) {
                        return Err(bad(
                            span(&m.segments),
                            format!("disk segments = {seg}: expected 3 to {MAX_SEGMENTS}"),
                        ));
                    }
                    match mesh::disk(center, r, v3(value(&m.normal).unwrap_or([0.0, 0.0, 1.0])), seg) {
                        Some(d) => d,
                        None => return Err(bad(span(&m.normal), "disk normal is zero".into())),
                    }
                }
                other => {
                    return Err(bad(
                        Some(shape.span()),
                        format!("unknown shape '{other}': expected one of {}", SHAPES.join(", ")),
                    ));
                }
            }
        }
    };

    // Transform.
    let scale = value(&m.scale).map_or(Vec3::ONE, |s| v3(s.0));
    if !(scale.is_finite() && scale.abs().min_element() > 0.0) {
        return Err(bad(span(&m.scale), format!("scale {scale} must be finite and non-zero on every axis")));
    }
    let (translate, rotate) = (v3(value(&m.translate).unwrap_or([0.0; 3])), v3(value(&m.rotate).unwrap_or([0.0; 3])));
    if !translate.is_finite() {
        return Err(bad(span(&m.translate), "translate and rotate must be finite".into()));
    }
    let t = MeshTransform { translate, rotate: euler_xyz_deg(rotate), scale };
    if !(rotate.is_finite() && t.rotate.is_finite()) {
        return Err(bad(span(&m.rotate), "translate and rotate must be finite".into()));
    }
    // The file's own coordinates first, so that one beyond f32 (a PLY double of 1e300, read as
    // inf) is reported as read, not as the NaN the transform makes of it.
    if let Some(i) = raw.non_finite_vertex() {
        return Err(bad(
            None,
            format!(
                "vertex {i} is not finite: {} before the mesh's transform (as read into 32-bit floats): expected coordinates within ±3.4e38",
                raw.positions[i]
            ),
        ));
    }
    let local = (!keys.is_empty()).then(|| raw.clone());
    raw.transform(&t);
    if value(&m.flip_normals).unwrap_or(false) {
        raw.flip();
    }
    if value(&m.smooth) == Some(false) {
        raw.normals = None;
    }
    let uv_problem = raw.uv_problem();
    raw.validate().map_err(|e| bad(None, e))?;

    // Material.
    let material = match &m.material {
        Some(mname) => match names.iter().position(|n| n == mname.get_ref()) {
            Some(i) => i as u32,
            None => {
                let defined = if names.is_empty() {
                    "no materials are defined".to_string()
                } else {
                    format!("defined materials: {}", names.join(", "))
                };
                return Err(bad(Some(mname.span()), format!("unknown material '{}': {defined}", mname.get_ref())));
            }
        },
        None => match names.iter().position(|n| n == "default") {
            Some(i) => i as u32,
            None => {
                materials.push(Material::default());
                names.push("default".into());
                (materials.len() - 1) as u32
            }
        },
    };

    if matches!(materials[material as usize], Material::Diffuse { texture: Some(_), .. }) && raw.uvs.is_none() {
        // A texture needs the coordinates; say why a mesh that had some cannot use them.
        let why = match uv_problem {
            Some(p) => format!("the mesh's texture coordinates are unusable ({p})"),
            None => "the mesh has no texture coordinates".to_string(),
        };
        // At the `material` that gives the texture (the default material has none).
        return Err(bad(
            span(&m.material),
            format!("material '{}' has an albedo_texture, but {why}", names[material as usize]),
        ));
    }

    let motion = match local {
        Some(local) => animation::mesh_motion(
            ctx,
            &name,
            index,
            class,
            &m.interpolation,
            keys,
            local,
            (translate, rotate, scale),
            value(&m.flip_normals).unwrap_or(false),
            value(&m.smooth) != Some(false),
        )?,
        None => {
            if let Some(at) = span(&m.interpolation) {
                return Err(bad(
                    Some(at),
                    "interpolation goes with [[mesh.key]] tables, and this mesh has none".into(),
                ));
            }
            None
        }
    };
    let mesh = Mesh {
        name,
        class,
        material,
        positions: raw.positions,
        normals: raw.normals,
        uvs: raw.uvs,
        indices: raw.indices,
    };
    Ok((mesh, motion))
}

/// Camera `index` with its motion: its `[[camera.key]]` tables and `.chan` track. A camera with
/// a track needs no `position` or `look_at` of its own: the track's first frame gives them.
fn animated_camera(
    ctx: &Ctx<'_>,
    index: usize,
    mut c: file::CameraTable,
    table: Range<usize>,
) -> Result<(NamedCamera, Option<animation::CameraMotion>), SceneError> {
    let keys = std::mem::take(&mut c.key);
    let name = camera_name(&c, index);
    let what = format!("camera '{name}'");
    let chan = match &c.chan {
        None => {
            let fields = [span(&c.chan_rotation_order), span(&c.chan_up)];
            if let Some(at) = first_written(fields) {
                return ctx.err(at, format!("{what}: chan_rotation_order and chan_up go with chan = \"FILE.chan\""));
            }
            None
        }
        Some(file) => {
            if c.ty.get_ref() != "perspective" {
                return ctx.err(
                    file.span(),
                    format!("{what}: a chan track moves a perspective camera, not a {} one", c.ty.get_ref()),
                );
            }
            let order = match &c.chan_rotation_order {
                None => chan::RotationOrder::ZXY,
                Some(o) => o.get_ref().parse().map_err(|e: String| {
                    ctx.err::<()>(o.span(), format!("{what}: chan_rotation_order: {e}")).unwrap_err()
                })?,
            };
            let z_up = match c.chan_up.as_ref().map(|u| (u.get_ref().as_str(), u.span())) {
                None | Some(("+Y", _)) => false,
                Some(("+Z", _)) => true,
                Some((other, at)) => {
                    return ctx.err(at, format!("{what}: chan_up '{other}': expected \"+Y\" (the scene is Y-up, as the file) or \"+Z\" (turn the file's Y-up world into a Z-up scene)"));
                }
            };
            let path = ctx.existing_file(file, "chan")?;
            let track = chan::load(&path, order, z_up)
                .map_err(|e| SceneError::Invalid { location: ctx.at(file.span()), message: format!("{what}: {e}") })?;
            for (field, s) in [
                ("position", span(&c.position)),
                ("look_at", span(&c.look_at)),
                ("up", span(&c.up)),
                ("rotation", span(&c.rotation)),
            ] {
                if let Some(at) = s {
                    return ctx.err(at, format!("{what}: '{field}' and a chan track both place the camera: give one"));
                }
            }
            if track.vfov.is_some()
                && let Some(at) = first_written([span(&c.fov), span(&c.focal_length), span(&c.fov_axis)])
            {
                return ctx.err(at, format!("{what}: the chan track gives the field of view (its eighth column): leave out fov, focal_length and fov_axis"));
            }
            // The camera as the track's first frame places it.
            let first = track.position.frames()[0];
            let p = track.position.at(first);
            let q = track.orientation.rotation_at(first);
            let at = file.span();
            c.position = Some(Spanned::new(at.clone(), p.to_array()));
            c.look_at = Some(Spanned::new(at.clone(), (p + q * Vec3::NEG_Z).to_array()));
            c.up = Some(Spanned::new(
                at.clone(),
                toml::Value::Array((q * Vec3::Y).to_array().iter().map(|&x| toml::Value::Float(x as f64)).collect()),
            ));
            if let Some(v) = &track.vfov {
                c.fov = Some(Spanned::new(at.clone(), v.at(first)));
                c.fov_axis = Some(Spanned::new(at, "vertical".to_string()));
            }
            Some(track)
        }
    };
    if let Some(at) = span(&c.interpolation).filter(|_| keys.is_empty()) {
        return ctx.err(at, format!("{what}: interpolation goes with [[camera.key]] tables, and this camera has none"));
    }
    let cam = camera(ctx, index, &c, table.clone())?;
    if keys.is_empty() && chan.is_none() {
        return Ok((cam, None));
    }
    let motion = animation::camera_motion(ctx, &c, &cam, keys, chan, &table)?;
    Ok((cam, Some(motion)))
}

/// A perspective or fisheye camera's `up`: the vector written, or a default away from `view`.
/// `bad` makes the error about it.
fn up_vector(up: &Option<Spanned<toml::Value>>, view: Vec3, bad: &CameraError<'_>) -> Result<Vec3, SceneError> {
    match up {
        None => {
            // +Z unless looking straight up or down, then +Y.
            let v = view.normalize_or_zero();
            Ok(if v.cross(Vec3::Z).length() < 1e-3 { Vec3::Y } else { Vec3::Z })
        }
        Some(s) => {
            let arr: Option<[f32; 3]> = match s.get_ref() {
                toml::Value::Array(a) if a.len() == 3 => {
                    let f: Vec<f32> = a
                        .iter()
                        .filter_map(|v| v.as_float().map(|x| x as f32).or_else(|| v.as_integer().map(|i| i as f32)))
                        .collect();
                    (f.len() == 3).then(|| [f[0], f[1], f[2]])
                }
                _ => None,
            };
            arr.map(v3).ok_or_else(|| bad(Some(s.span()), "up: expected a vector [x, y, z]".into()))
        }
    }
}

/// The first of `spans` written in the text, if any is.
fn first_written<const N: usize>(spans: [Option<Range<usize>>; N]) -> Option<Range<usize>> {
    spans.into_iter().flatten().min_by_key(|s| s.start)
}

/// Of the `written` fields (name, where written if it is), the first in the text that is not
/// among those `taken`.
fn first_not_taken<'n>(written: &[(&'n str, Option<Range<usize>>)], taken: &[&str]) -> Option<(&'n str, Range<usize>)> {
    written
        .iter()
        .filter(|(f, _)| !taken.contains(f))
        .filter_map(|(f, at)| Some((*f, at.clone()?)))
        .min_by_key(|(_, at)| at.start)
}

/// The last of `spans` written in the text, if any is: of two fields that cannot go together,
/// the one added to the other.
fn last_written<const N: usize>(spans: [Option<Range<usize>>; N]) -> Option<Range<usize>> {
    spans.into_iter().flatten().max_by_key(|s| s.start)
}

/// A [`SceneError`] about a camera: at the field it is about (`Some`: where that is written),
/// or at the camera's table (`None`: a field that is missing).
type CameraError<'a> = dyn Fn(Option<Range<usize>>, String) -> SceneError + 'a;

fn camera(ctx: &Ctx<'_>, index: usize, c: &file::CameraTable, table: Range<usize>) -> Result<NamedCamera, SceneError> {
    let name = camera_name(&c, index);
    let ty = c.ty.get_ref().as_str();
    // Each message is at the field it is about (`file:line:column`), one about a missing field
    // at the table.
    let what = format!("camera '{name}'");
    let bad = |field: Option<Range<usize>>, message: String| ctx.field_error(&what, &table, field, message);
    let need = |v: &Option<Spanned<[f32; 3]>>, field: &str| -> Result<Vec3, SceneError> {
        value(v).map(v3).ok_or_else(|| bad(None, format!("a {ty} camera needs {field} = [x, y, z]")))
    };
    let not_for = |field: &str, written: Option<Range<usize>>| -> Result<(), SceneError> {
        match written {
            Some(at) => {
                let article = if ty.starts_with(['a', 'e', 'i', 'o', 'u']) { "an" } else { "a" };
                Err(bad(Some(at), format!("'{field}' does not apply to {article} {ty} camera")))
            }
            None => Ok(()),
        }
    };
    if ty != "equirect" {
        for (field, written) in
            [("stereo", span(&c.stereo)), ("ipd", span(&c.ipd)), ("pole_merge", span(&c.pole_merge))]
        {
            not_for(field, written)?;
        }
    }
    if ty != "perspective" {
        let lens_keys = [
            ("fov_axis", span(&c.fov_axis)),
            ("focal_length", span(&c.focal_length)),
            ("sensor_width", span(&c.sensor_width)),
            ("sensor_height", span(&c.sensor_height)),
            ("sensor_fit", span(&c.sensor_fit)),
            ("aperture_radius", span(&c.aperture_radius)),
            ("fstop", span(&c.fstop)),
            ("unit_scale", span(&c.unit_scale)),
            ("focus_distance", span(&c.focus_distance)),
        ];
        for (field, written) in lens_keys {
            not_for(field, written)?;
        }
    }
    let camera = match ty {
        "perspective" => {
            not_for("rotation", span(&c.rotation))?;
            let position = need(&c.position, "position")?;
            let look_at = need(&c.look_at, "look_at")?;
            let up = up_vector(&c.up, look_at - position, &bad)?;
            let (fov_deg, fov_axis, lens) = perspective_lens(&c, (look_at - position).length(), &bad)?;
            Camera::Perspective { position, look_at, up, fov_deg, fov_axis, lens }
        }
        "fisheye" => {
            not_for("rotation", span(&c.rotation))?;
            let position = need(&c.position, "position")?;
            let look_at = need(&c.look_at, "look_at")?;
            let up = up_vector(&c.up, look_at - position, &bad)?;
            Camera::Fisheye { position, look_at, up, fov_deg: value(&c.fov).unwrap_or(180.0) }
        }
        "equirect" => {
            not_for("look_at", span(&c.look_at))?;
            not_for("fov", span(&c.fov))?;
            let position = need(&c.position, "position")?;
            let up = match &c.up {
                None => Up::Z,
                Some(s) => match s.get_ref().as_str().map(str::parse::<Up>) {
                    Some(Ok(u)) => u,
                    Some(Err(e)) => return Err(bad(Some(s.span()), e.to_string())),
                    None => {
                        return Err(bad(
                            Some(s.span()),
                            "an equirect camera's up is \"+Z\" or \"+Y\" (like [map] up)".into(),
                        ));
                    }
                },
            };
            let rotation = euler_degrees(value(&c.rotation)).map_err(|e| bad(span(&c.rotation), e))?;
            let orientation = euler_xyz_deg(rotation) * up.to_world();
            let stereo = match &c.stereo {
                None => {
                    if c.ipd.is_some() || c.pole_merge.is_some() {
                        return Err(bad(
                            first_written([span(&c.ipd), span(&c.pole_merge)]),
                            "ipd and pole_merge need stereo = \"top-bottom\", \"left\" or \"right\"".into(),
                        ));
                    }
                    None
                }
                Some(s) => {
                    let layout = match s.get_ref().as_str() {
                        "top-bottom" => StereoLayout::TopBottom,
                        "left" => StereoLayout::Left,
                        "right" => StereoLayout::Right,
                        other => {
                            return Err(bad(
                                Some(s.span()),
                                format!(
                                    "stereo '{other}': expected \"top-bottom\" (left eye above), \"left\" or \"right\""
                                ),
                            ));
                        }
                    };
                    let [pole_merge_from, pole_merge_to] = value(&c.pole_merge).unwrap_or(Stereo::DEFAULT_POLE_MERGE);
                    Some(Stereo {
                        layout,
                        ipd: value(&c.ipd).unwrap_or(Stereo::DEFAULT_IPD),
                        pole_merge_from,
                        pole_merge_to,
                    })
                }
            };
            Camera::Equirect { position, orientation, stereo }
        }
        other => {
            return Err(bad(
                Some(c.ty.span()),
                format!("unknown type '{other}': expected one of {}", Camera::TYPES.join(", ")),
            ));
        }
    };
    camera.check().map_err(|(part, e)| {
        // The field that sets that part; a default is at the table.
        let field = match part {
            CameraPart::Position => span(&c.position),
            CameraPart::LookAt => span(&c.look_at),
            CameraPart::Up => span(&c.up),
            CameraPart::Fov => first_written([span(&c.fov), span(&c.focal_length)]),
            CameraPart::Lens => first_written([span(&c.aperture_radius), span(&c.fstop), span(&c.focus_distance)]),
            CameraPart::Orientation => first_written([span(&c.up), span(&c.rotation)]),
            CameraPart::Ipd => span(&c.ipd),
            CameraPart::PoleMerge => span(&c.pole_merge),
        };
        bad(field, e)
    })?;
    Ok(NamedCamera { name, camera })
}

/// A perspective camera's field of view and lens from its table: `fov` (and `fov_axis`) or
/// `focal_length` on `sensor_width`; a thin lens from `aperture_radius`, or from `fstop` with
/// `focal_length` (and `unit_scale`), focused at `focus_distance` or else on `look_at`
/// (`look_distance` away). `bad` makes the error about a field.
fn perspective_lens(
    c: &file::CameraTable,
    look_distance: f32,
    bad: &CameraError<'_>,
) -> Result<(f32, FovAxis, Option<ThinLens>), SceneError> {
    let positive = |field: &str, v: &Option<Spanned<f32>>| -> Result<Option<f32>, SceneError> {
        match value(v) {
            Some(x) if !(x > 0.0 && x.is_finite()) => {
                Err(bad(span(v), format!("{field} = {x}: expected a finite number > 0")))
            }
            x => Ok(x),
        }
    };
    let focal = positive("focal_length", &c.focal_length)?;
    let sensor = positive("sensor_width", &c.sensor_width)?;
    let sensor_height = positive("sensor_height", &c.sensor_height)?;
    let (fov_deg, fov_axis) = match (value(&c.fov), focal) {
        (Some(_), Some(_)) => {
            return Err(bad(
                last_written([span(&c.fov), span(&c.focal_length)]),
                "give either fov or focal_length, not both".into(),
            ));
        }
        (None, Some(f)) => {
            if c.fov_axis.is_some() {
                return Err(bad(
                    span(&c.fov_axis),
                    "fov_axis goes with fov; with focal_length the film back's axis is sensor_fit".into(),
                ));
            }
            // Blender's three fits: the width across the image's width, or across its larger
            // dimension; or the height down its height.
            let fit = c.sensor_fit.as_ref().map(|s| (s.get_ref().as_str(), s.span()));
            match fit {
                None | Some(("horizontal" | "auto", _)) => {
                    if sensor_height.is_some() {
                        return Err(bad(
                            span(&c.sensor_height),
                            "sensor_height goes with sensor_fit = \"vertical\" (the other fits use sensor_width)"
                                .into(),
                        ));
                    }
                    let axis =
                        if fit.is_some_and(|(f, _)| f == "auto") { FovAxis::Larger } else { FovAxis::Horizontal };
                    (fov_from_focal_length(f, sensor.unwrap_or(36.0)), axis)
                }
                Some(("vertical", _)) => {
                    if sensor.is_some() {
                        return Err(bad(
                            span(&c.sensor_width),
                            "sensor_fit = \"vertical\" spans sensor_height (24 mm unless given), not sensor_width"
                                .into(),
                        ));
                    }
                    (fov_from_focal_length(f, sensor_height.unwrap_or(24.0)), FovAxis::Vertical)
                }
                Some((other, at)) => {
                    return Err(bad(
                        Some(at),
                        format!("sensor_fit '{other}': expected \"horizontal\", \"vertical\" or \"auto\""),
                    ));
                }
            }
        }
        (fov, None) => {
            if sensor.is_some() || sensor_height.is_some() || c.sensor_fit.is_some() {
                return Err(bad(
                    first_written([span(&c.sensor_width), span(&c.sensor_height), span(&c.sensor_fit)]),
                    "sensor_width, sensor_height and sensor_fit need focal_length".into(),
                ));
            }
            let axis = match c.fov_axis.as_ref().map(|s| s.get_ref().as_str()) {
                None | Some("vertical") => FovAxis::Vertical,
                Some("horizontal") => FovAxis::Horizontal,
                Some(other) => {
                    return Err(bad(
                        span(&c.fov_axis),
                        format!("fov_axis '{other}': expected \"vertical\" or \"horizontal\""),
                    ));
                }
            };
            (fov.unwrap_or(50.0), axis)
        }
    };
    if let Some(f) = focal
        && !(MIN_FOV..=MAX_PERSPECTIVE_FOV).contains(&fov_deg)
    {
        return Err(bad(
            span(&c.focal_length),
            format!(
                "focal_length = {}: gives a field of view of {} degrees, expected {MIN_FOV} to {MAX_PERSPECTIVE_FOV}",
                num(f),
                num(fov_deg)
            ),
        ));
    }
    let unit_scale = positive("unit_scale", &c.unit_scale)?;
    let (aperture, fstop) = (value(&c.aperture_radius), value(&c.fstop));
    if aperture.is_some() && fstop.is_some() {
        return Err(bad(
            last_written([span(&c.aperture_radius), span(&c.fstop)]),
            "give either aperture_radius or fstop, not both".into(),
        ));
    }
    if unit_scale.is_some() && fstop.is_none() {
        return Err(bad(
            span(&c.unit_scale),
            "unit_scale only converts fstop's aperture to scene units; aperture_radius is in scene units already"
                .into(),
        ));
    }
    if let Some(r) = aperture.filter(|r| !(*r >= 0.0 && r.is_finite())) {
        return Err(bad(
            span(&c.aperture_radius),
            format!("aperture_radius = {}: expected a finite radius >= 0 (0: a pinhole)", num(r)),
        ));
    }
    if let Some(n) = fstop.filter(|n| !(ThinLens::MIN_FSTOP..=ThinLens::MAX_FSTOP).contains(n)) {
        return Err(bad(
            span(&c.fstop),
            format!(
                "fstop = {}: expected an f-number from {} to {} (f/0.5 is the limit of a lens in air; for a pinhole leave the aperture out)",
                num(n),
                ThinLens::MIN_FSTOP,
                ThinLens::MAX_FSTOP
            ),
        ));
    }
    // The focus distance given, or else the distance to look_at, which it is and where.
    let (focus, focus_from, focus_at) = match value(&c.focus_distance) {
        Some(d) => (d, "focus_distance", span(&c.focus_distance)),
        None => (look_distance, "the distance to look_at", span(&c.look_at)),
    };
    let check_focus = || -> Result<(), SceneError> {
        if !(ThinLens::MIN_FOCUS..=ThinLens::MAX_FOCUS).contains(&focus) {
            let what = if c.focus_distance.is_some() {
                format!("focus_distance = {}", num(focus))
            } else {
                format!("the focus distance, {focus_from}, {}", num(focus))
            };
            return Err(bad(focus_at.clone(), format!("{what}: expected a distance from 1e-6 to 1e10 scene units")));
        }
        Ok(())
    };
    // At most one of the two is given (above); `aperture_radius = 0` is a pinhole.
    let radius = match (aperture.filter(|&r| r != 0.0), fstop) {
        (Some(r), _) => Some((r, format!("aperture_radius = {}", num(r)), span(&c.aperture_radius))),
        (None, Some(n)) => match focal {
            Some(f) => {
                let u = unit_scale.unwrap_or(1.0);
                let r = ThinLens::radius_from_fstop(f, n, u);
                let what = format!(
                    "fstop = {} gives an aperture radius of {} scene units (focal_length / (2 fstop), at unit_scale = {} m a unit)",
                    num(n),
                    num(r),
                    num(u)
                );
                if !(r >= f32::MIN_POSITIVE) {
                    return Err(bad(
                        span(&c.fstop),
                        format!("{what}: too small for 32-bit floats; check unit_scale and the film back"),
                    ));
                }
                Some((r, what, span(&c.fstop)))
            }
            None => {
                return Err(bad(
                    span(&c.fstop),
                    "fstop needs focal_length (the aperture is focal_length / fstop across)".into(),
                ));
            }
        },
        (None, None) => None,
    };
    let lens = match radius {
        Some((radius, what, at)) => {
            check_focus()?;
            // No lens has a wider aperture than its focus distance: see ThinLens::problem.
            if radius > focus {
                return Err(bad(
                    at,
                    format!("{what}: expected at most the focus distance, {} scene units ({focus_from})", num(focus)),
                ));
            }
            Some(ThinLens { radius, focus_distance: focus })
        }
        // `aperture_radius = 0` turns a lens off and keeps its focus setting.
        None if aperture.is_some() => {
            if c.focus_distance.is_some() {
                check_focus()?;
            }
            None
        }
        None if c.focus_distance.is_some() => {
            return Err(bad(
                span(&c.focus_distance),
                "focus_distance needs an aperture (aperture_radius or fstop); this camera is a pinhole".into(),
            ));
        }
        None => None,
    };
    Ok((fov_deg, fov_axis, lens))
}

/// `x` for a message: as written for everyday magnitudes, in exponent form (`1e30`) for others.
fn num(x: f32) -> String {
    if x != 0.0 && !(x.abs() >= 1e-4 && x.abs() < 1e6) && !x.is_nan() { format!("{x:e}") } else { format!("{x}") }
}

/// Every mesh name → index, for callers that look meshes up by name.
pub fn mesh_index(scene: &Scene) -> HashMap<&str, usize> {
    scene.meshes.iter().enumerate().map(|(i, m)| (m.name.as_str(), i)).collect()
}
