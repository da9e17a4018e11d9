//! Animation: keyframed cameras and meshes, and the scene posed at a frame.
//!
//! A shot is the scene's `[animation]` (frames per second and a frame range) and the keys on its
//! cameras (`[[camera.key]]`, or a Nuke `.chan` track: [`super::chan`]) and on its synthetic
//! meshes (`[[mesh.key]]`). Every animated field is a [`Track`]: values at increasing frames,
//! held before the first key and after the last, interpolated linearly or smoothly (Catmull-Rom
//! tangents) in between; rotations are quaternions, slerped. [`super::Scene::pose`] places the
//! cameras and moves the meshes for a frame. The map, the classes and the materials are the same
//! in every frame: only synthetic meshes move (the map, captured once, shows the room still).

use std::ops::Range;

use glam::{Quat, Vec3};
use toml::Spanned;

use super::camera::{Camera, NamedCamera, fov_from_focal_length};
use super::mesh::{MeshTransform, RawMesh};
pub use super::track::{Interpolation, MAX_FRAME, Track};
use super::{Ctx, SceneError, file, span, v3, value};
use crate::map::euler_xyz_deg;

fn parse_interpolation(written: &Option<Spanned<String>>, ctx: &Ctx<'_>) -> Result<Interpolation, SceneError> {
    match written.as_ref().map(|s| (s.get_ref().as_str(), s.span())) {
        None | Some(("smooth", _)) => Ok(Interpolation::Smooth),
        Some(("linear", _)) => Ok(Interpolation::Linear),
        Some((other, at)) => {
            ctx.err(at, format!("interpolation '{other}': expected \"linear\" or \"smooth\" (Catmull-Rom)"))
        }
    }
}

/// A field of view track: in degrees, or as focal lengths on the camera's film back.
#[derive(Clone, Debug, PartialEq)]
pub enum FovTrack {
    Degrees(Track<f32>),
    /// Focal lengths in mm, turned into degrees across `sensor_mm` after interpolating (a zoom
    /// is keyed and eased in focal length).
    FocalLength {
        mm: Track<f32>,
        sensor_mm: f32,
    },
}

impl FovTrack {
    fn at(&self, frame: f64) -> f32 {
        match self {
            FovTrack::Degrees(t) => t.at(frame),
            FovTrack::FocalLength { mm, sensor_mm } => fov_from_focal_length(mm.at(frame), *sensor_mm),
        }
    }
}

/// A camera's animated fields; the others keep the camera's own values.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct CameraMotion {
    pub position: Option<Track<Vec3>>,
    pub look_at: Option<Track<Vec3>>,
    pub up: Option<Track<Vec3>>,
    /// A full orientation (a `.chan` track's, looking along its −Z with +Y up; an equirect
    /// camera's `rotation` keys, with its `up` convention applied).
    pub orientation: Option<Track<Quat>>,
    pub fov: Option<FovTrack>,
    pub focus_distance: Option<Track<f32>>,
}

impl CameraMotion {
    /// Every key frame of every track.
    fn key_frames(&self) -> Vec<f64> {
        let mut f = Vec::new();
        let mut add = |k: &[f64]| f.extend_from_slice(k);
        if let Some(t) = &self.position {
            add(t.frames());
        }
        if let Some(t) = &self.look_at {
            add(t.frames());
        }
        if let Some(t) = &self.up {
            add(t.frames());
        }
        if let Some(t) = &self.orientation {
            add(t.frames());
        }
        match &self.fov {
            Some(FovTrack::Degrees(t)) => add(t.frames()),
            Some(FovTrack::FocalLength { mm, .. }) => add(mm.frames()),
            None => {}
        }
        if let Some(t) = &self.focus_distance {
            add(t.frames());
        }
        f
    }

    /// `still` as it is at `frame`.
    pub fn apply(&self, still: &Camera, frame: f64) -> Camera {
        let mut c = *still;
        match &mut c {
            Camera::Perspective { position, look_at, up, fov_deg, lens, .. } => {
                self.place(position, look_at, up, frame);
                if let Some(f) = &self.fov {
                    *fov_deg = f.at(frame);
                }
                if let (Some(l), Some(t)) = (lens.as_mut(), &self.focus_distance) {
                    l.focus_distance = t.at(frame);
                }
            }
            Camera::Fisheye { position, look_at, up, fov_deg } => {
                self.place(position, look_at, up, frame);
                if let Some(f) = &self.fov {
                    *fov_deg = f.at(frame);
                }
            }
            Camera::Equirect { position, orientation, .. } => {
                if let Some(t) = &self.position {
                    *position = t.at(frame);
                }
                if let Some(t) = &self.orientation {
                    *orientation = t.rotation_at(frame);
                }
            }
        }
        c
    }

    fn place(&self, position: &mut Vec3, look_at: &mut Vec3, up: &mut Vec3, frame: f64) {
        if let Some(t) = &self.position {
            *position = t.at(frame);
        }
        match &self.orientation {
            Some(q) => {
                let q = q.rotation_at(frame);
                *look_at = *position + q * Vec3::NEG_Z;
                *up = q * Vec3::Y;
            }
            None => {
                if let Some(t) = &self.look_at {
                    *look_at = t.at(frame);
                }
                if let Some(t) = &self.up {
                    *up = t.at(frame);
                }
            }
        }
    }
}

/// A moving mesh: its own coordinates (as its file or shape gives them) and the tracks of its
/// transform, which replace the static `translate`, `rotate` and `scale` they animate.
#[derive(Clone, Debug, PartialEq)]
pub struct MeshMotion {
    /// Index into [`super::Scene::meshes`].
    pub mesh: usize,
    pub local: RawMesh,
    pub flip_normals: bool,
    pub smooth: bool,
    pub translate: Track<Vec3>,
    pub rotate: Track<Quat>,
    pub scale: Track<Vec3>,
}

impl MeshMotion {
    /// The transform at `frame`.
    pub fn transform_at(&self, frame: f64) -> MeshTransform {
        MeshTransform {
            translate: self.translate.at(frame),
            rotate: self.rotate.rotation_at(frame),
            scale: self.scale.at(frame),
        }
    }

    /// The mesh in the world at `frame`, as the scene loader places a still one.
    pub fn posed(&self, frame: f64) -> Result<RawMesh, String> {
        let mut raw = self.local.clone();
        raw.transform(&self.transform_at(frame));
        if self.flip_normals {
            raw.flip();
        }
        if !self.smooth {
            raw.normals = None;
        }
        raw.validate()?;
        Ok(raw)
    }

    fn key_frames(&self) -> Vec<f64> {
        [self.translate.frames(), self.rotate.frames(), self.scale.frames()].concat()
    }
}

/// The scene's `[animation]` and its moving cameras and meshes.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct Animation {
    /// Frames per second, written in each frame's notes: 24 unless given.
    pub fps: f64,
    /// The shot's frames, first and last inclusive: `[animation] frames`, else from the first
    /// key to the last, else `None` (a still).
    pub frames: Option<(i64, i64)>,
    /// `(index into Scene::cameras, motion)`.
    pub cameras: Vec<(usize, CameraMotion)>,
    pub meshes: Vec<MeshMotion>,
}

impl Animation {
    /// Does anything move?
    pub fn is_animated(&self) -> bool {
        !self.cameras.is_empty() || !self.meshes.is_empty()
    }

    /// Do any meshes move (so that the ray engine is rebuilt between frames)?
    pub fn meshes_move(&self) -> bool {
        !self.meshes.is_empty()
    }
}

/// The sampler seed of `frame` in a shot whose scene seed is `seed`: every frame its own noise,
/// and a frame rendered alone the same as inside a range.
pub fn frame_seed(seed: u64, frame: i64) -> u64 {
    crate::core::hash::mix64(seed ^ crate::core::hash::mix64(frame as u64 ^ 0x6672_616d_655f_7365))
}

/// The checked frame of a key.
fn key_frame(ctx: &Ctx<'_>, what: &str, frame: &Option<Spanned<f64>>, table: &Range<usize>) -> Result<f64, SceneError> {
    let Some(f) = frame else {
        return ctx.err(table.clone(), format!("{what}: a key needs frame = N"));
    };
    let v = *f.get_ref();
    if !(v.is_finite() && v.abs() <= MAX_FRAME as f64) {
        return ctx.err(f.span(), format!("{what}: frame = {v}: expected a finite frame number within ±{MAX_FRAME}"));
    }
    Ok(v)
}

/// Keys must be in increasing frame order, one per frame.
fn check_order(ctx: &Ctx<'_>, what: &str, frames: &[(f64, Range<usize>)]) -> Result<(), SceneError> {
    for w in frames.windows(2) {
        let ((a, _), (b, at)) = (&w[0], &w[1]);
        if b == a {
            return ctx.err(at.clone(), format!("{what}: two keys at frame {b}: expected one key per frame"));
        }
        if b < a {
            return ctx.err(
                at.clone(),
                format!("{what}: the key at frame {b} comes after the key at frame {a}: keys must be in increasing frame order"),
            );
        }
    }
    Ok(())
}

/// The keys with their frames (`frame` reads a key's), each checked ([`key_frame`]) and in
/// increasing order ([`check_order`]).
fn checked_keys<K>(
    ctx: &Ctx<'_>,
    what: &str,
    keys: Vec<Spanned<K>>,
    frame: impl Fn(&K) -> &Option<Spanned<f64>>,
) -> Result<Vec<(f64, K)>, SceneError> {
    let mut checked = Vec::with_capacity(keys.len());
    let mut order = Vec::with_capacity(keys.len());
    for k in keys {
        let at = k.span();
        let k = k.into_inner();
        let f = key_frame(ctx, what, frame(&k), &at)?;
        order.push((f, frame(&k).as_ref().map_or(at.clone(), |s| s.span())));
        checked.push((f, k));
    }
    check_order(ctx, what, &order)?;
    Ok(checked)
}

/// A track of the keys that set one field (`get` reads it, `check` says why a value is unusable),
/// or `None` when no key sets it.
fn track<K, T: Copy>(
    ctx: &Ctx<'_>,
    what: &str,
    keys: &[(f64, K)],
    interpolation: Interpolation,
    get: impl Fn(&K) -> Option<(T, Range<usize>)>,
    check: impl Fn(T) -> Option<String>,
) -> Result<Option<Track<T>>, SceneError> {
    let mut out = Vec::new();
    for (f, k) in keys {
        if let Some((v, at)) = get(k) {
            if let Some(problem) = check(v) {
                return ctx.err(at, format!("{what}: key at frame {f}: {problem}"));
            }
            out.push((*f, v));
        }
    }
    Ok((!out.is_empty()).then(|| Track::new(out, interpolation)))
}

fn finite3(v: Vec3) -> Option<String> {
    (!v.is_finite()).then(|| format!("{v} is not finite"))
}

fn get3(v: &Option<Spanned<[f32; 3]>>) -> Option<(Vec3, Range<usize>)> {
    v.as_ref().map(|s| (v3(*s.get_ref()), s.span()))
}

fn get1(v: &Option<Spanned<f32>>) -> Option<(f32, Range<usize>)> {
    v.as_ref().map(|s| (*s.get_ref(), s.span()))
}

fn positive(x: f32) -> Option<String> {
    (!(x > 0.0 && x.is_finite())).then(|| format!("{x}: expected a finite number > 0"))
}

/// What a camera's film back is, for `focal_length` keys: the width (or with
/// `sensor_fit = "vertical"` the height) in mm its focal lengths are measured on.
fn sensor_mm(c: &file::CameraTable) -> f32 {
    match c.sensor_fit.as_ref().map(|s| s.get_ref().as_str()) {
        Some("vertical") => value(&c.sensor_height).unwrap_or(24.0),
        _ => value(&c.sensor_width).unwrap_or(36.0),
    }
}

/// The motion of camera `cam` from its `[[camera.key]]` tables and its `.chan` track (`chan`,
/// already read: frames, positions and orientations in the scene's axes, vertical fields of view).
pub(super) fn camera_motion(
    ctx: &Ctx<'_>,
    c: &file::CameraTable,
    cam: &NamedCamera,
    keys: Vec<Spanned<file::CameraKeyTable>>,
    chan: Option<super::chan::ChanTrack>,
    table: &Range<usize>,
) -> Result<CameraMotion, SceneError> {
    let what = format!("camera '{}'", cam.name);
    let interpolation = parse_interpolation(&c.interpolation, ctx)?;
    let checked = checked_keys(ctx, &what, keys, |k| &k.frame)?;
    let ty = cam.camera.type_name();
    // Fields a camera type does not have are refused where a key writes them.
    let refuse = |field: &str, written: Option<Range<usize>>| -> Result<(), SceneError> {
        match written {
            Some(at) => ctx.err(at, format!("{what}: '{field}' keys do not apply to a {ty} camera")),
            None => Ok(()),
        }
    };
    for (_, k) in &checked {
        match cam.camera {
            Camera::Equirect { .. } => {
                for (field, s) in [("look_at", span(&k.look_at)), ("up", span(&k.up))] {
                    refuse(field, s)?;
                }
                for (field, s) in [
                    ("fov", span(&k.fov)),
                    ("focal_length", span(&k.focal_length)),
                    ("focus_distance", span(&k.focus_distance)),
                ] {
                    refuse(field, s)?;
                }
            }
            Camera::Fisheye { .. } => {
                refuse("rotation", span(&k.rotation))?;
                refuse("focal_length", span(&k.focal_length))?;
                refuse("focus_distance", span(&k.focus_distance))?;
            }
            Camera::Perspective { lens, .. } => {
                refuse("rotation", span(&k.rotation))?;
                // A key sets the field the camera gives its view with: a focal length is on the
                // camera's film back and its fit, a fov across its fov_axis.
                let by_focal = c.focal_length.is_some();
                if let Some(at) = span(if by_focal { &k.fov } else { &k.focal_length }) {
                    let (key, has) = if by_focal { ("fov", "focal_length") } else { ("focal_length", "fov") };
                    return ctx.err(at, format!("{what}: '{key}' keys on a camera given by {has}: key {has}"));
                }
                if k.fov.is_some() && k.focal_length.is_some() {
                    return ctx.err(
                        span(&k.focal_length).unwrap(),
                        format!("{what}: give a key either fov or focal_length, not both"),
                    );
                }
                if lens.is_none()
                    && let Some(at) = span(&k.focus_distance)
                {
                    return ctx
                        .err(at, format!("{what}: focus_distance keys need a thin lens (aperture_radius or fstop)"));
                }
            }
        }
        if chan.is_some() {
            let moved = [("position", span(&k.position)), ("look_at", span(&k.look_at)), ("up", span(&k.up))];
            let lens = [("fov", span(&k.fov)), ("focal_length", span(&k.focal_length))];
            for (field, s) in moved.into_iter().chain(if chan.as_ref().is_some_and(|t| t.vfov.is_some()) {
                lens.to_vec()
            } else {
                vec![]
            }) {
                if let Some(at) = s {
                    return ctx
                        .err(at, format!("{what}: '{field}' keys and a chan track both move the camera: give one"));
                }
            }
        }
    }
    let mut m = CameraMotion {
        position: track(ctx, &what, &checked, interpolation, |k| get3(&k.position), finite3)?,
        look_at: track(ctx, &what, &checked, interpolation, |k| get3(&k.look_at), finite3)?,
        up: track(ctx, &what, &checked, interpolation, |k| get3(&k.up), finite3)?,
        orientation: None,
        fov: None,
        focus_distance: track(ctx, &what, &checked, interpolation, |k| get1(&k.focus_distance), positive)?,
    };
    let degrees = track(ctx, &what, &checked, interpolation, |k| get1(&k.fov), positive)?;
    let focal = track(ctx, &what, &checked, interpolation, |k| get1(&k.focal_length), positive)?;
    m.fov = match (degrees, focal) {
        (Some(_), Some(_)) => {
            return ctx.err(table.clone(), format!("{what}: keys give both fov and focal_length: key one of them"));
        }
        (Some(d), None) => Some(FovTrack::Degrees(d)),
        (None, Some(mm)) => Some(FovTrack::FocalLength { mm, sensor_mm: sensor_mm(c) }),
        (None, None) => None,
    };
    if let Camera::Equirect { orientation, .. } = cam.camera {
        // The keys' rotations in the camera's own up convention: its still orientation with
        // the still rotation taken out.
        let up_world = euler_xyz_deg(v3(value(&c.rotation).unwrap_or([0.0; 3]))).inverse() * orientation;
        m.orientation = track(
            ctx,
            &what,
            &checked,
            interpolation,
            |k| get3(&k.rotation),
            |r| finite3(r).map(|p| format!("rotation {p}")),
        )?
        .map(|t| t.map(|r| euler_xyz_deg(r) * up_world));
    }
    if let Some(ch) = chan {
        m.position = Some(ch.position);
        m.orientation = Some(ch.orientation);
        if let Some(v) = ch.vfov {
            m.fov = Some(FovTrack::Degrees(v));
        }
    }
    // Every frame from the first key to the last must give a usable camera.
    let frames = m.key_frames();
    if let (Some(lo), Some(hi)) = (frames.iter().copied().reduce(f64::min), frames.iter().copied().reduce(f64::max)) {
        let mut f = lo.floor();
        while f <= hi.ceil() {
            if let Err(e) = m.apply(&cam.camera, f).validate() {
                return ctx.err(table.clone(), format!("{what}: at frame {f} the keys give an unusable camera: {e}"));
            }
            f += 1.0;
        }
    }
    Ok(m)
}

/// The motion of mesh `index` from its `[[mesh.key]]` tables: `local` is the mesh in its own
/// coordinates, `still` its static transform (what a key leaves out).
#[allow(clippy::too_many_arguments)]
pub(super) fn mesh_motion(
    ctx: &Ctx<'_>,
    name: &str,
    index: usize,
    class: crate::core::visibility::PrimClass,
    interpolation: &Option<Spanned<String>>,
    keys: Vec<Spanned<file::MeshKeyTable>>,
    local: RawMesh,
    still: (Vec3, Vec3, Vec3),
    flip_normals: bool,
    smooth: bool,
) -> Result<Option<MeshMotion>, SceneError> {
    let what = format!("mesh '{name}'");
    let Some(first) = keys.first().map(|k| k.span()) else { return Ok(None) };
    if class != crate::core::visibility::PrimClass::Synthetic {
        return ctx.err(
            first.clone(),
            format!(
                "{what}: only synthetic meshes can move; this one is {class}, part of the captured room the map shows still"
            ),
        );
    }
    let interpolation = parse_interpolation(interpolation, ctx)?;
    let checked = checked_keys(ctx, &what, keys, |k| &k.frame)?;
    let (t0, r0, s0) = still;
    let still_track = |v: Vec3| Track::new(vec![(checked[0].0, v)], interpolation);
    let translate =
        track(ctx, &what, &checked, interpolation, |k| get3(&k.translate), finite3)?.unwrap_or_else(|| still_track(t0));
    let scale_ok = |s: Vec3| {
        (!(s.is_finite() && s.abs().min_element() > 0.0))
            .then(|| format!("scale {s} must be finite and non-zero on every axis"))
    };
    let scale = track(
        ctx,
        &what,
        &checked,
        interpolation,
        |k| k.scale.as_ref().map(|s| (v3(s.get_ref().0), s.span())),
        scale_ok,
    )?
    .unwrap_or_else(|| still_track(s0));
    // A scale whose sign changes between keys would pass through zero (a flat mesh) and turn
    // the mesh inside out.
    let signs = |v: Vec3| [v.x > 0.0, v.y > 0.0, v.z > 0.0];
    if scale.values().iter().any(|&s| signs(s) != signs(scale.values()[0])) {
        return ctx.err(
            first.clone(),
            format!("{what}: the keys' scale changes sign on an axis: a mesh cannot be scaled through zero"),
        );
    }
    let rotate =
        track(ctx, &what, &checked, interpolation, |k| get3(&k.rotate), |r| finite3(r).map(|p| format!("rotate {p}")))?
            .map(|t| t.map(euler_xyz_deg))
            .unwrap_or_else(|| Track::new(vec![(checked[0].0, euler_xyz_deg(r0))], interpolation));
    let motion = MeshMotion { mesh: index, local, flip_normals, smooth, translate, rotate, scale };
    for f in motion.key_frames() {
        if let Err(e) = motion.posed(f) {
            return ctx.err(first.clone(), format!("{what}: at frame {f}: {e}"));
        }
    }
    Ok(Some(motion))
}

/// `[animation]`: `fps` and `frames = [first, last]`.
pub(super) fn animation_table(
    ctx: &Ctx<'_>,
    t: Option<Spanned<file::AnimationTable>>,
) -> Result<(f64, Option<(i64, i64)>), SceneError> {
    let Some(t) = t else { return Ok((24.0, None)) };
    let t = t.into_inner();
    let fps = match &t.fps {
        None => 24.0,
        Some(f) if *f.get_ref() > 0.0 && *f.get_ref() <= 1000.0 => *f.get_ref(),
        Some(f) => {
            return ctx.err(f.span(), format!("[animation] fps = {}: expected a number in (0, 1000]", f.get_ref()));
        }
    };
    let frames = match &t.frames {
        None => None,
        Some(r) => {
            let [a, b] = *r.get_ref();
            if a > b || a.abs() > MAX_FRAME || b.abs() > MAX_FRAME {
                return ctx.err(
                    r.span(),
                    format!("[animation] frames = [{a}, {b}]: expected [first, last] with first <= last, within ±{MAX_FRAME}"),
                );
            }
            Some((a, b))
        }
    };
    Ok((fps, frames))
}

/// The shot's frame range when `[animation]` gives none: from the first key to the last.
pub(super) fn key_range(cameras: &[(usize, CameraMotion)], meshes: &[MeshMotion]) -> Option<(i64, i64)> {
    let all: Vec<f64> = cameras
        .iter()
        .flat_map(|(_, m)| m.key_frames())
        .chain(meshes.iter().flat_map(MeshMotion::key_frames))
        .collect();
    let lo = all.iter().copied().reduce(f64::min)?;
    let hi = all.iter().copied().reduce(f64::max)?;
    Some((lo.floor() as i64, hi.ceil() as i64))
}
