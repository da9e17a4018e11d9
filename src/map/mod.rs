//! The light-depth map: loading, lookup, light reconstruction and importance sampling.
//!
//! A map pixel holds the radiance seen from the capture point (the map origin) in one direction
//! and `z`, the distance to the surface that emitted it. Each pixel with a finite depth is a small
//! emitting patch at `x = LTW(z·ω)` that faces the receiver; pixels without one (no depth, z ≤ 0,
//! NaN, +Inf, beyond `far` or [`MAX_LIGHT_DISTANCE`]) are directional lights. The map owns the
//! equirect convention ([`equirect`]), its placement in the world ([`transform`]), the sampling tables
//! ([`distribution`]) and the file formats ([`load`]); the integrator only sees
//! [`LightDepthMap`]'s lookups, samples and pdfs.
//!
//! Sampling draws a pixel with probability ∝ luminance × pixel solid angle (the solid angle of
//! a row is `∫ sin θ dθ dφ` over it, i.e. pbrt's luminance × sin θ weighting integrated exactly),
//! then a direction uniform in solid angle inside the pixel. The pdf at the origin is therefore
//! constant per pixel, `q = P(pixel) / Ω(pixel)`; seen from a point `p` a positioned pixel has
//! pdf `q · |x − p|² / (z·scale)²`.
//!
//! Memory: radiance 12 B + depth 4 B + conditional CDF 4 B per pixel (≈ 20 B/pixel).

// NaN-rejecting comparisons (`!(x > 0.0)`) are deliberate throughout.
#![allow(clippy::neg_cmp_op_on_partial_ord)]

pub mod calibrate;
pub mod distribution;
pub mod equirect;
pub mod load;
pub mod transform;

use std::path::{Path, PathBuf};

use glam::{DVec3, Vec2, Vec3};
use rayon::prelude::*;
use std::f64::consts::PI as PI64;

use crate::core::color::{MAX_RADIANCE, luminance};
use crate::core::trig;
use distribution::Distribution2D;
pub use transform::{MapTransform, Up, euler_xyz_deg};

/// A pixel's weight in the map's own distribution: luminance × the pixel's solid angle.
#[inline]
fn sampling_weight(radiance: Vec3, solid_angle: f64) -> f64 {
    luminance(radiance) as f64 * solid_angle
}

/// Can a map pixel have this radiance component? In [0, [`MAX_RADIANCE`]]
/// (the emitters' bound): larger finite values overflowed the `f32` sums of the sampling
/// distribution, and the light they stood for was dropped.
#[inline]
pub(crate) fn usable_radiance(v: f32) -> bool {
    (0.0..=MAX_RADIANCE).contains(&v)
}

/// Everything that can go wrong building or loading a map. Every message names the file (or
/// the in-memory source) and what was expected.
#[derive(Debug, thiserror::Error)]
pub enum MapError {
    #[error("light-depth map file '{written}' {problem} (resolved to '{}')", resolved.display())]
    NotFound { written: String, resolved: PathBuf, problem: String },
    #[error("{}: cannot read: {message}", path.display())]
    Read { path: PathBuf, message: String },
    #[error("{}: unsupported map format '{ext}': expected an OpenEXR (.exr) or Radiance HDR (.hdr) file{extra}", path.display())]
    UnsupportedFormat { path: PathBuf, ext: String, extra: &'static str },
    #[error("{}: no RGB radiance channels: expected R, G, B (or <layer>.R/.G/.B, e.g. ViewLayer.Combined.R); the file has channels: {channels}", path.display())]
    NoRadianceChannels { path: PathBuf, channels: String },
    #[error("{}: no usable depth channel{wanted}: expected Z, depth (or <layer>.Z, e.g. ViewLayer.Depth.Z){alpha}; the file has channels: {channels}", path.display())]
    NoDepthChannel { path: PathBuf, wanted: String, alpha: &'static str, channels: String },
    #[error("{}: channel '{channel}' uses subsampling {sampling:?}; expected full-resolution channels", path.display())]
    Subsampled { path: PathBuf, channel: String, sampling: (usize, usize) },
    #[error("{source_name}: size mismatch: {what} is {got_w}x{got_h}, expected {want_w}x{want_h}")]
    SizeMismatch { source_name: String, what: String, got_w: usize, got_h: usize, want_w: usize, want_h: usize },
    #[error(
        "{source_name}: radiance at pixel ({x}, {y}) channel {channel} is {value}: expected a value in [0, {:e}]",
        MAX_RADIANCE
    )]
    BadRadiance { source_name: String, x: usize, y: usize, channel: char, value: f32 },
    #[error("{source_name}: invalid map: {message}")]
    Invalid { source_name: String, message: String },
}

/// The `[map]` table of a scene file, resolved to types (paths still as written).
#[derive(Clone, Debug, PartialEq)]
pub struct MapSpec {
    /// Radiance file: OpenEXR (RGB/RGBA, single- or multi-part) or Radiance `.hdr`.
    pub radiance: PathBuf,
    /// Optional separate one-channel depth EXR (overrides any depth in the radiance file).
    pub depth: Option<PathBuf>,
    /// Which channel holds depth: `None` = auto (a `Z`/`depth` channel, else the alpha of an
    /// RGBA file unless it is exactly 1 everywhere); `"A"`, `"Z"`, a channel name or suffix, or
    /// `"none"` to ignore depth.
    pub depth_channel: Option<String>,
    pub transform: MapTransform,
    /// Depths beyond this (map units) are infinitely far.
    pub far: Option<f32>,
    /// Radiance multiplier (default 1).
    pub intensity: f32,
    /// `depth = "meshes"`: the depth is not in a file but the distance from the map origin to
    /// the modelled meshes, which the scene computes ([`LightDepthMap::with_depth`]); the file's
    /// own depth, if any, is ignored.
    pub from_meshes: bool,
    /// Make the map's depth geometry where no mesh is modelled (`[map] depth_surface`, default
    /// true; `crate::method::depth_surface`), so that real things nobody modelled keep their
    /// place from any camera.
    pub depth_surface: bool,
}

impl MapSpec {
    /// A spec for `radiance` with defaults for everything else.
    pub fn new(radiance: impl Into<PathBuf>) -> MapSpec {
        MapSpec {
            radiance: radiance.into(),
            depth: None,
            depth_channel: None,
            transform: MapTransform::default(),
            far: None,
            intensity: 1.0,
            from_meshes: false,
            depth_surface: true,
        }
    }
}

/// A light sample drawn from the map for a receiving point `p`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MapLightSample {
    /// Unit world direction from `p` towards the light.
    pub wi: Vec3,
    /// Radiance arriving along `wi` (the pixel's value).
    pub radiance: Vec3,
    /// Solid-angle pdf at `p` (> 0, finite).
    pub pdf: f32,
    /// World position of the light; `None` for a directional pixel.
    pub position: Option<Vec3>,
    /// `|position − p|`, `INFINITY` if directional.
    pub distance: f32,
    /// Area of the emitting patch, `Ω·(z·scale)²` for the pixel's solid angle `Ω` at the origin
    /// (world units²); 0 for a directional pixel. Lets a receiver bound the patch's solid angle.
    pub patch_area: f32,
    /// The map pixel `(x, y)` the sample was drawn in.
    pub pixel: (u32, u32),
}

/// One pixel of the map as a light, for exact sums over the map.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Texel {
    pub radiance: Vec3,
    /// Unit world direction of the pixel centre seen from the origin.
    pub dir_world: Vec3,
    /// Solid angle of the pixel at the origin (sr).
    pub solid_angle: f32,
    /// World position of the pixel-centre light; `None` if directional.
    pub position: Option<Vec3>,
    /// Depth in world units (`z · scale`), `INFINITY` if directional.
    pub depth: f32,
}

/// The farthest a positioned map light may be, in world units (depth · scale); a pixel deeper
/// than this is directional. This is Blender's depth for the background, and at it the parallax
/// across a scene a kilometre wide is 10⁻⁷ rad, below what an `f32` direction resolves: a light
/// there already is a light at infinity. Beyond about 7·10¹², the cube of the distance in the
/// support irradiance's `f32` terms overflowed, E0 became 0 and the shadows on support surfaces
/// vanished without a word.
pub const MAX_LIGHT_DISTANCE: f32 = 1e10;

/// Relative distance by which a point must lie beyond the map's recorded depth to count as
/// hidden from the map origin ([`Occlusion::Behind`]): above half-float depth precision
/// (1e-3) and the change of a surface's depth between neighbouring pixels down to grazing angles
/// of ~7° at 512×256, far below the depth ratio of an occluder and what it hides.
pub const HIDDEN_MARGIN: f32 = 0.1;

/// How much farther than the farthest of its 2×2 pixels a point must lie to be behind them
/// ([`LightDepthMap::behind_pixel`]): above the depth's rounding and a smooth surface's change
/// across one footprint, below a real object's depth (30 cm at 3 m is 10%).
pub const BEHIND_MARGIN: f32 = 0.02;

/// How the map sees one side of a surface at a point ([`LightDepthMap::hides_point`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Occlusion {
    /// The map sees that side of the point (as far as its depth tells).
    Visible,
    /// The map origin lies behind that side: the map sees the surface's other face (a table's
    /// underside from a capture point above the table).
    BackFacing,
    /// The point is farther, by [`HIDDEN_MARGIN`], than pixel `pixel`, the nearest of the 2×2
    /// pixels its bilinear lookup blends: something in front of it fills the map there (the
    /// floor under the table, or a floor point beside the table's silhouette whose lookup blends
    /// in the table top). The margin is above the few percent a surface's depth changes from one
    /// pixel to the next at grazing angles, and far below an occluder's depth jump.
    Behind { pixel: (usize, usize) },
}

/// A world point as the map sees it: its light-space offset from the map origin and the image
/// position of that direction. Computed once ([`LightDepthMap::view_point`]), it serves every
/// lookup of the same point (hidden test, bilinear radiance, nearest pixel and pdf) with one
/// direction-to-pixel conversion.
#[derive(Clone, Copy, Debug)]
pub struct MapPoint {
    l: Vec3,
    uv: Vec2,
}

/// An HDR panorama with per-pixel radial depth, placed in the world, ready to be sampled.
#[derive(Clone, Debug)]
pub struct LightDepthMap {
    width: usize,
    height: usize,
    /// Row-major, row 0 = top (+Z).
    radiance: Vec<Vec3>,
    /// Light-space depth, `INFINITY` = directional; empty when the map has no depth.
    depth: Vec<f32>,
    transform: MapTransform,
    dist: Distribution2D,
    /// Solid angle of one pixel of each row.
    row_omega: Vec<f64>,
    /// `cos θ` of each row edge (`height + 1`).
    row_cos: Vec<f64>,
    /// `(sin θ, cos θ)` at each row's centre and `(sin φ, cos φ)` at each column's centre: pixel
    /// centre directions without trigonometry per lookup.
    row_centre: Vec<(f32, f32)>,
    col_centre: Vec<(f32, f32)>,
    /// What the user should know about the file the map came from (an 8-bit panorama's clipped
    /// highlights), for the command line to print.
    warning: Option<String>,
}

impl LightDepthMap {
    /// Build from pixels: `radiance` (and `depth`, light-space units) row-major, row 0 = top.
    /// Depth values z ≤ 0, NaN, +Inf, > `far` or farther than [`MAX_LIGHT_DISTANCE`] in world
    /// units become directional. Radiance must be finite and
    /// non-negative (infinite radiance is rejected: no estimator of it is finite).
    pub fn from_pixels(
        width: usize,
        height: usize,
        radiance: Vec<Vec3>,
        depth: Option<Vec<f32>>,
        transform: MapTransform,
        far: Option<f32>,
    ) -> Result<Self, MapError> {
        Self::build("pixels given to LightDepthMap::from_pixels", width, height, radiance, depth, transform, far, false)
    }

    /// Load the map a scene's `[map]` table describes; relative paths resolve against `base_dir`.
    pub fn load(spec: &MapSpec, base_dir: &Path) -> Result<Self, MapError> {
        load::load(spec, base_dir)
    }

    #[allow(clippy::too_many_arguments)]
    pub(crate) fn build(
        source_name: &str,
        width: usize,
        height: usize,
        radiance: Vec<Vec3>,
        depth: Option<Vec<f32>>,
        transform: MapTransform,
        far: Option<f32>,
        radiance_checked: bool,
    ) -> Result<Self, MapError> {
        let invalid = |message: String| MapError::Invalid { source_name: source_name.to_string(), message };
        if width == 0 || height == 0 {
            return Err(invalid(format!("size {width}x{height}: expected at least 1x1 pixels")));
        }
        let n = width
            .checked_mul(height)
            .filter(|&n| n <= u32::MAX as usize)
            .ok_or_else(|| invalid(format!("size {width}x{height} is too large")))?;
        if radiance.len() != n {
            return Err(invalid(format!("{} radiance values for {width}x{height} = {n} pixels", radiance.len())));
        }
        transform.validate().map_err(invalid)?;
        if let Some(f) = far
            && !(f > 0.0)
        {
            return Err(invalid(format!("far = {f}: expected a number > 0")));
        }
        // Radiance: first bad pixel in row-major order.
        let first_bad = if radiance_checked {
            None
        } else {
            radiance.par_iter().position_first(|c| !c.to_array().into_iter().all(usable_radiance))
        };
        if let Some(i) = first_bad {
            let c = radiance[i];
            let (channel, value) = [('R', c.x), ('G', c.y), ('B', c.z)]
                .into_iter()
                .find(|&(_, v)| !usable_radiance(v))
                .unwrap_or(('R', c.x));
            return Err(MapError::BadRadiance {
                source_name: source_name.to_string(),
                x: i % width,
                y: i / width,
                channel,
                value,
            });
        }
        let depth = match depth {
            None => Vec::new(),
            Some(mut d) => {
                if d.len() != n {
                    return Err(invalid(format!("{} depth values for {width}x{height} = {n} pixels", d.len())));
                }
                let far = far.unwrap_or(f32::INFINITY).min(MAX_LIGHT_DISTANCE / transform.scale);
                d.par_iter_mut().for_each(|z| {
                    if !(*z > 0.0 && z.is_finite() && *z <= far) {
                        *z = f32::INFINITY;
                    }
                });
                d
            }
        };
        let row_cos: Vec<f64> = (0..=height).map(|y| equirect::row_edge_cos(y, height)).collect();
        let row_omega: Vec<f64> = (0..height).map(|y| equirect::pixel_solid_angle(y, width, height)).collect();
        let dist = Distribution2D::build(width, height, |x, y| sampling_weight(radiance[y * width + x], row_omega[y]));
        let row_centre = (0..height)
            .map(|y| {
                let theta = PI64 * (y as f64 + 0.5) / height as f64;
                (theta.sin() as f32, theta.cos() as f32)
            })
            .collect();
        let col_centre = (0..width)
            .map(|x| {
                let phi = (0.5 - (x as f64 + 0.5) / width as f64) * 2.0 * PI64;
                (phi.sin() as f32, phi.cos() as f32)
            })
            .collect();
        Ok(LightDepthMap {
            width,
            height,
            radiance,
            depth,
            transform,
            dist,
            row_omega,
            row_cos,
            row_centre,
            col_centre,
            warning: None,
        })
    }

    /// The same map with `depth` (light-space units, row-major, `INFINITY` where a pixel is
    /// directional) in place of its own, under the depth rules of [`LightDepthMap::from_pixels`]
    /// (`far` included): the depth computed from the modelled meshes for `depth = "meshes"`.
    pub fn with_depth(self, depth: Vec<f32>, far: Option<f32>) -> Result<Self, MapError> {
        let warning = self.warning.clone();
        let mut map = Self::build(
            "depth from the modelled meshes",
            self.width,
            self.height,
            self.radiance,
            Some(depth),
            self.transform,
            far,
            true,
        )?;
        map.warning = warning;
        Ok(map)
    }

    /// A warning about the file the map was loaded from, if there is one: an 8-bit (PNG or
    /// JPEG) panorama clips its highlights, so its lamps and windows light the scene too weakly.
    pub fn warning(&self) -> Option<&str> {
        self.warning.as_deref()
    }

    pub(crate) fn set_warning(&mut self, w: String) {
        self.warning = Some(w);
    }

    /// Write the map as a light-depth EXR (float, ZIP): RGBA with the light-space depth in A
    /// (directional pixels as +Inf), or RGB when the map has no depth. [`LightDepthMap::load`]
    /// reads it back unchanged (with the same transform in the spec).
    pub fn write_exr(&self, path: &Path) -> Result<(), MapError> {
        load::write_exr(self, path)
    }

    /// Light-space depth of every pixel (row-major; `INFINITY` = directional); empty when the
    /// map has no depth.
    pub fn depth_light(&self) -> &[f32] {
        &self.depth
    }

    /// Radiance of every pixel, row-major, row 0 = top.
    pub fn radiance(&self) -> &[Vec3] {
        &self.radiance
    }

    pub fn width(&self) -> usize {
        self.width
    }

    pub fn height(&self) -> usize {
        self.height
    }

    /// Does any pixel carry a usable depth (a positioned light)?
    pub fn has_depth(&self) -> bool {
        !self.depth.is_empty()
    }

    pub fn transform(&self) -> &MapTransform {
        &self.transform
    }

    /// Ignore depth from now on: every pixel becomes a directional light (the classic
    /// environment-map baseline).
    pub fn make_directional(&mut self) {
        self.depth = Vec::new();
    }

    /// Feed what the map's lighting depends on (size, radiance, depth, transform) to `d`.
    pub fn digest(&self, d: &mut crate::core::checksum::Digest) {
        d.u32(self.width as u32);
        d.u32(self.height as u32);
        d.vec3s(&self.radiance);
        d.u32(self.depth.len() as u32);
        self.depth.iter().for_each(|&z| d.f32(z));
        d.debug(&self.transform);
    }

    /// Heap bytes held (radiance, depth, sampling tables).
    pub fn heap_bytes(&self) -> usize {
        self.radiance.capacity() * std::mem::size_of::<Vec3>()
            + self.depth.capacity() * 4
            + self.dist.heap_bytes()
            + (self.row_omega.capacity() + self.row_cos.capacity()) * 8
            + (self.row_centre.capacity() + self.col_centre.capacity()) * 8
    }

    /// Light-space depth of pixel `(x, y)`; `INFINITY` if directional.
    #[inline]
    fn z(&self, x: usize, y: usize) -> f32 {
        if self.depth.is_empty() { f32::INFINITY } else { self.depth[y * self.width + x] }
    }

    /// The pixel seen from the origin along light-space direction `l`.
    #[inline]
    fn pixel_of_light_dir(&self, l: Vec3) -> (usize, usize) {
        equirect::uv_to_pixel(equirect::dir_to_uv(l), self.width, self.height)
    }

    /// The pixel seen from the origin along world direction `world_dir`.
    pub fn pixel_of_dir(&self, world_dir: Vec3) -> (usize, usize) {
        self.pixel_of_light_dir(self.transform.wtl_dir(world_dir))
    }

    /// Solid angle of one pixel of row `y` (clamped into range).
    #[inline]
    pub fn row_solid_angle(&self, y: usize) -> f64 {
        self.row_omega[y.min(self.height - 1)]
    }

    /// Radiance of pixel `(x, y)` (clamped into range).
    #[inline]
    pub fn pixel_radiance(&self, x: usize, y: usize) -> Vec3 {
        let (x, y) = (x.min(self.width - 1), y.min(self.height - 1));
        self.radiance[y * self.width + x]
    }

    /// The four pixels a bilinear lookup of `v` blends, with their weights (summing to 1):
    /// `(x0, y0)`, `(x1, y0)`, `(x0, y1)`, `(x1, y1)`.
    #[inline]
    pub fn bilinear_taps(&self, v: &MapPoint) -> [(usize, usize, f32); 4] {
        let (x0, x1, y0, y1, tx, ty) = self.bilinear_footprint(v.uv);
        [(x0, y0, (1.0 - tx) * (1.0 - ty)), (x1, y0, tx * (1.0 - ty)), (x0, y1, (1.0 - tx) * ty), (x1, y1, tx * ty)]
    }

    /// The four pixels `(x0, x1) × (y0, y1)` a bilinear lookup along light-space `l` blends, with
    /// the weights `(tx, ty)` of `x1` and `y1`.
    #[inline]
    fn bilinear_footprint(&self, uv: Vec2) -> (usize, usize, usize, usize, f32, f32) {
        let fx = uv.x * self.width as f32 - 0.5;
        let fy = (uv.y * self.height as f32 - 0.5).clamp(0.0, (self.height - 1) as f32);
        let x0f = trig::floor(fx);
        let tx = fx - x0f;
        let w = self.width as i64;
        // u in [0, 1) puts x0 in [-1, w): one wrap at most, without an integer division. Any
        // other value (NaN casts to 0) takes the general wrap.
        let x0i = x0f as i64;
        let x0 = if (-1..w).contains(&x0i) {
            (x0i + if x0i < 0 { w } else { 0 }) as usize
        } else {
            x0i.rem_euclid(w) as usize
        };
        let x1 = if x0 + 1 == self.width { 0 } else { x0 + 1 };
        let y0 = (trig::floor(fy) as usize).min(self.height - 1);
        let y1 = (y0 + 1).min(self.height - 1);
        let ty = fy - y0 as f32;
        (x0, x1, y0, y1, tx, ty)
    }

    fn bilinear_light(&self, l: Vec3) -> Vec3 {
        self.bilinear_uv(equirect::dir_to_uv(l))
    }

    #[inline]
    fn bilinear_uv(&self, uv: Vec2) -> Vec3 {
        let (x0, x1, y0, y1, tx, ty) = self.bilinear_footprint(uv);
        let p = |x: usize, y: usize| self.radiance[y * self.width + x];
        let top = p(x0, y0) * (1.0 - tx) + p(x1, y0) * tx;
        let bot = p(x0, y1) * (1.0 - tx) + p(x1, y1) * tx;
        let c = top * (1.0 - ty) + bot * ty;
        if c.is_finite() { c } else { Vec3::ZERO }
    }

    /// Bilinearly filtered radiance seen from the map origin along world direction `world_dir`
    /// (rotation only; position-independent — the directional lookup).
    pub fn radiance_dir(&self, world_dir: Vec3) -> Vec3 {
        self.bilinear_light(self.transform.wtl_dir(world_dir))
    }

    /// Unfiltered radiance of the pixel seen along `world_dir`: the piecewise-constant function
    /// that [`sample`](Self::sample), [`texel`](Self::texel) and the pdfs describe.
    pub fn radiance_dir_nearest(&self, world_dir: Vec3) -> Vec3 {
        let (x, y) = self.pixel_of_dir(world_dir);
        self.radiance[y * self.width + x]
    }

    /// Eq. 2: radiance of the map in direction `WTL(p)/|WTL(p)|` (bilinear). At the origin
    /// itself the direction is undefined and some pixel's (finite) value is returned.
    pub fn radiance_point(&self, world_p: Vec3) -> Vec3 {
        self.bilinear_light(self.transform.wtl_point(world_p))
    }

    /// [`radiance_point`](Self::radiance_point) of a point viewed as `v`.
    #[inline]
    pub fn radiance_at(&self, v: &MapPoint) -> Vec3 {
        self.bilinear_uv(v.uv)
    }

    /// Is the side of a surface at world point `q` facing `n` (unit, or zero for no side) hidden
    /// from the map's origin? See [`Occlusion`]. [`Occlusion::Visible`] without depth, at the
    /// origin, or where all four pixels are directional.
    pub fn hides_point(&self, q: Vec3, n: Vec3) -> Occlusion {
        self.hides(&self.view_point(q), q, n)
    }

    /// World point `q` as the map sees it.
    #[inline]
    pub fn view_point(&self, q: Vec3) -> MapPoint {
        let l = self.transform.wtl_point(q);
        MapPoint { l, uv: equirect::dir_to_uv(l) }
    }

    /// The farthest of the 2×2 pixels `v`'s bilinear look-up blends, when `v` is farther from the
    /// origin than that pixel's depth by [`BEHIND_MARGIN`]: a point in the space behind what the
    /// map shows there. `None` in front of it, along directional pixels, or without depth. For
    /// points in free space; surface points, whose own pixels may be nearer than the farthest at
    /// grazing angles, are [`Self::hides`]' to judge.
    #[inline]
    pub fn behind_pixel(&self, v: &MapPoint) -> Option<(usize, usize)> {
        if self.depth.is_empty() {
            return None;
        }
        let (x0, x1, y0, y1, _, _) = self.bilinear_footprint(v.uv);
        let mut farthest = (0.0f32, (x0, y0));
        for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
            let z = self.depth[y * self.width + x];
            if z > farthest.0 {
                farthest = (z, (x, y));
            }
        }
        let z = farthest.0 * (1.0 + BEHIND_MARGIN);
        (z.is_finite() && v.l.length_squared() > z * z).then_some(farthest.1)
    }

    /// Does the segment from world point `a` to `b` pass behind a pixel for which `counts(x, y)`
    /// holds ([`Self::behind_pixel`])? Tested at the middles of `steps` equal parts, in light
    /// space (the segment is transformed once).
    pub fn segment_behind(&self, a: Vec3, b: Vec3, steps: u32, counts: impl Fn(usize, usize) -> bool) -> bool {
        if self.depth.is_empty() {
            return false;
        }
        let (la, lb) = (self.transform.wtl_point(a), self.transform.wtl_point(b));
        (0..steps).any(|k| {
            let l = la + (lb - la) * ((k as f32 + 0.5) / steps as f32);
            let v = MapPoint { l, uv: equirect::dir_to_uv(l) };
            self.behind_pixel(&v).is_some_and(|(x, y)| counts(x, y))
        })
    }

    /// [`hides_point`](Self::hides_point) for `q` viewed as `v`.
    pub fn hides(&self, v: &MapPoint, q: Vec3, n: Vec3) -> Occlusion {
        if self.depth.is_empty() {
            return Occlusion::Visible;
        }
        // Both tests compare squares, without a square root: cos < −1e-4 between the side and the
        // origin, and the point's distance against the nearest pixel's depth.
        let to_origin = self.transform.origin - q;
        let c = to_origin.dot(n);
        if c < 0.0 && c * c > 1e-8 * to_origin.length_squared() {
            return Occlusion::BackFacing;
        }
        let r2 = v.l.length_squared();
        if !(r2 > 0.0 && r2.is_finite()) {
            return Occlusion::Visible;
        }
        let (x0, x1, y0, y1, _, _) = self.bilinear_footprint(v.uv);
        let mut nearest = (f32::INFINITY, (x0, y0));
        for (x, y) in [(x0, y0), (x1, y0), (x0, y1), (x1, y1)] {
            let z = self.depth[y * self.width + x];
            if z < nearest.0 {
                nearest = (z, (x, y));
            }
        }
        let z = nearest.0 * (1.0 + HIDDEN_MARGIN);
        if r2 > z * z { Occlusion::Behind { pixel: nearest.1 } } else { Occlusion::Visible }
    }

    /// Unfiltered version of [`radiance_point`](Self::radiance_point).
    pub fn radiance_point_nearest(&self, world_p: Vec3) -> Vec3 {
        let (x, y) = self.pixel_of_light_dir(self.transform.wtl_point(world_p));
        self.radiance[y * self.width + x]
    }

    /// Solid-angle pdf at the origin of sampling any direction inside pixel `(x, y)`.
    #[inline]
    pub fn pdf_texel(&self, x: usize, y: usize) -> f32 {
        if x >= self.width || y >= self.height {
            return 0.0;
        }
        let q = self.dist.prob(x, y) / self.row_omega[y];
        if q.is_finite() && q > 0.0 { q as f32 } else { 0.0 }
    }

    /// Convert the origin pdf `q` of light-space direction `omega` (unit) in a pixel of depth
    /// `z` to the receiver `p`. Returns (light position, distance, wi, pdf at p).
    #[inline]
    fn positioned(&self, q: f64, z: f32, omega: Vec3, p: Vec3) -> Option<(Vec3, f32, Vec3, f32)> {
        let x = self.transform.ltw_point(omega * z);
        let v = x.as_dvec3() - p.as_dvec3();
        let d2 = v.length_squared();
        let zw = z as f64 * self.transform.scale as f64;
        // With x and p finite (the callers check p and z), d2 and zw are finite too: f32 inputs
        // cannot overflow an f64 square. x − x is zero exactly when x is finite.
        #[allow(clippy::eq_op)] // x − x: one test for all three components' finiteness
        let x_finite = (x - x).cmpeq(Vec3::ZERO).all();
        if !(d2 > 0.0 && zw > 0.0 && x_finite) {
            return None;
        }
        let pdf = q * d2 / (zw * zw);
        if !(pdf > 0.0 && pdf < f32::MAX as f64) {
            return None;
        }
        let d = d2.sqrt();
        let wi: DVec3 = v * (1.0 / d);
        let (wi, pdf, d) = (wi.as_vec3(), pdf as f32, d as f32);
        if !(wi.is_finite() && pdf > 0.0 && d.is_finite()) {
            return None;
        }
        Some((x, d, wi, pdf))
    }

    /// Draw a light for receiver `p` from two uniform numbers. `None` when the map is black, or
    /// the drawn light cannot give a finite positive pdf at `p` (p on the light, z → 0, …).
    pub fn sample(&self, u: Vec2, p: Vec3) -> Option<MapLightSample> {
        if !p.is_finite() {
            return None;
        }
        let c = self.dist.sample(u)?;
        self.sample_in_cell(&c, c.prob, p)
    }

    /// The weight by which the map's own distribution draws pixel `(x, y)` (clamped into
    /// range): its luminance × solid angle.
    #[inline]
    pub fn sampling_weight(&self, x: usize, y: usize) -> f64 {
        sampling_weight(self.pixel_radiance(x, y), self.row_solid_angle(y))
    }

    /// The light of pixel `(c.x, c.y)` at `c.frac` within it (the second half of
    /// [`sample`](Self::sample)), for a pixel drawn with probability `prob` by any distribution
    /// over the map's pixels: the returned pdf is that of the drawn direction at `p`. `None` when
    /// the pixel is out of range or no finite positive pdf results.
    pub fn sample_in_cell(&self, c: &distribution::CellSample, prob: f64, p: Vec3) -> Option<MapLightSample> {
        if c.x >= self.width || c.y >= self.height || !p.is_finite() {
            return None;
        }
        let q = prob / self.row_omega[c.y];
        if !(q.is_finite() && q > 0.0) {
            return None;
        }
        let (c0, c1) = (self.row_cos[c.y], self.row_cos[c.y + 1]);
        let cos_theta = (c0 - c.frac.y as f64 * (c0 - c1)) as f32;
        let uu = (c.x as f32 + c.frac.x) / self.width as f32;
        let omega = equirect::dir_from_cos_theta(cos_theta, uu);
        let radiance = self.radiance[c.y * self.width + c.x];
        let z = self.z(c.x, c.y);
        if z.is_finite() {
            let (x, distance, wi, pdf) = self.positioned(q, z, omega, p)?;
            let zw = z as f64 * self.transform.scale as f64;
            let patch_area = (self.row_omega[c.y] * zw * zw) as f32;
            let pixel = (c.x as u32, c.y as u32);
            Some(MapLightSample { wi, radiance, pdf, position: Some(x), distance, patch_area, pixel })
        } else {
            let wi = self.transform.ltw_dir(omega);
            if wi == Vec3::ZERO {
                return None;
            }
            Some(MapLightSample {
                wi,
                radiance,
                pdf: q as f32,
                position: None,
                distance: f32::INFINITY,
                patch_area: 0.0,
                pixel: (c.x as u32, c.y as u32),
            })
        }
    }

    fn pdf_light_dir(&self, p: Vec3, omega: Vec3) -> f32 {
        self.pdf_light_dir_in(p, omega, self.pixel_of_light_dir(omega))
    }

    /// [`Self::pdf_light_dir`] with the pixel of `omega` already known.
    #[inline]
    fn pdf_light_dir_in(&self, p: Vec3, omega: Vec3, (x, y): (usize, usize)) -> f32 {
        if omega == Vec3::ZERO || !p.is_finite() {
            return 0.0;
        }
        let q = self.pdf_texel(x, y);
        if q <= 0.0 {
            return 0.0;
        }
        let z = self.z(x, y);
        if z.is_finite() { self.positioned(q as f64, z, omega, p).map(|r| r.3).unwrap_or(0.0) } else { q }
    }

    /// Pdf (solid angle at `p`) with which [`sample`](Self::sample) produces the pixel seen
    /// from the ORIGIN along `world_dir`, converted to `p` if that pixel is positioned.
    /// For MIS of BSDF rays that escape.
    pub fn pdf_dir(&self, p: Vec3, world_dir: Vec3) -> f32 {
        self.pdf_light_dir(p, self.transform.wtl_dir(world_dir))
    }

    /// [`pdf_dir`](Self::pdf_dir) and the pixel it is the pdf of, whose
    /// [`pixel_radiance`](Self::pixel_radiance) is
    /// [`radiance_dir_nearest`](Self::radiance_dir_nearest)`(world_dir)`.
    pub fn pdf_dir_pixel(&self, p: Vec3, world_dir: Vec3) -> (f32, (usize, usize)) {
        let omega = self.transform.wtl_dir(world_dir);
        let pixel = self.pixel_of_light_dir(omega);
        (self.pdf_light_dir_in(p, omega, pixel), pixel)
    }

    /// Pdf (solid angle at `p`) of the pixel in direction `WTL(q)`, converted to `p` as in
    /// [`sample`](Self::sample) (the light is the reconstructed `LTW(z·ω)`, not `q`). For MIS
    /// when a BSDF ray hits an environment mesh at `q`. `pdf_point(p, s.position)` equals
    /// `s.pdf` for a positioned sample `s`.
    pub fn pdf_point(&self, p: Vec3, q: Vec3) -> f32 {
        self.pdf_point_pixel(p, q).0
    }

    /// [`pdf_point`](Self::pdf_point) and the pixel it is the pdf of — the pixel seen from the
    /// origin toward `q`, whose [`pixel_radiance`](Self::pixel_radiance) is
    /// [`radiance_point_nearest`](Self::radiance_point_nearest)`(q)`: one direction-to-pixel
    /// conversion for both.
    pub fn pdf_point_pixel(&self, p: Vec3, q: Vec3) -> (f32, (usize, usize)) {
        self.pdf_at(p, &self.view_point(q))
    }

    /// [`pdf_point_pixel`](Self::pdf_point_pixel) for a point viewed as `v`.
    #[inline]
    pub fn pdf_at(&self, p: Vec3, v: &MapPoint) -> (f32, (usize, usize)) {
        let omega = equirect::safe_normalize(v.l).unwrap_or(Vec3::ZERO);
        let pixel = equirect::uv_to_pixel(v.uv, self.width, self.height);
        (self.pdf_light_dir_in(p, omega, pixel), pixel)
    }

    /// Pixel `(x, y)` (clamped into range) as a light.
    /// Unit light-space direction of the centre of pixel `(x, y)` (in range).
    #[inline]
    fn centre_dir(&self, x: usize, y: usize) -> Vec3 {
        let ((st, ct), (sp, cp)) = (self.row_centre[y], self.col_centre[x]);
        Vec3::new(st * cp, st * sp, ct)
    }

    pub fn texel(&self, x: usize, y: usize) -> Texel {
        let (x, y) = (x.min(self.width - 1), y.min(self.height - 1));
        let l = self.centre_dir(x, y);
        let z = self.z(x, y);
        let (position, depth) = match z.is_finite().then(|| (self.transform.ltw_point(l * z), z * self.transform.scale))
        {
            Some((x, d)) if x.is_finite() && d.is_finite() => (Some(x), d),
            _ => (None, f32::INFINITY),
        };
        Texel {
            radiance: self.radiance[y * self.width + x],
            dir_world: self.transform.ltw_dir(l),
            solid_angle: self.row_omega[y] as f32,
            position,
            depth,
        }
    }

    /// Unoccluded irradiance at `p` with normal `n` from every texel, each a patch facing the
    /// receiver (solid angle `Ω·(z·scale)²/|x − p|²`; directional texels `Ω`). O(pixels).
    pub fn irradiance(&self, p: Vec3, n: Vec3) -> Vec3 {
        let Some(n) = equirect::safe_normalize(n) else { return Vec3::ZERO };
        if !p.is_finite() {
            return Vec3::ZERO;
        }
        let s: DVec3 = (0..self.height)
            .into_par_iter()
            .map(|y| {
                let mut acc = DVec3::ZERO;
                for x in 0..self.width {
                    let t = self.texel(x, y);
                    let (wi, omega) = match t.position {
                        Some(xp) => {
                            let v = xp.as_dvec3() - p.as_dvec3();
                            let d2 = v.length_squared();
                            if !(d2 > 0.0) {
                                continue;
                            }
                            let zw = t.depth as f64;
                            (v / d2.sqrt(), t.solid_angle as f64 * zw * zw / d2)
                        }
                        None => (t.dir_world.as_dvec3(), t.solid_angle as f64),
                    };
                    let c = wi.dot(n.as_dvec3());
                    if c > 0.0 {
                        acc += t.radiance.as_dvec3() * (c * omega);
                    }
                }
                acc
            })
            .sum();
        let e = s.as_vec3();
        if e.is_finite() { e } else { Vec3::splat(f32::MAX).min(e.max(Vec3::ZERO)) }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The footprint's column wrap (one conditional step for u in [0, 1)) gives the columns of
    /// the general modular wrap, for u in range, at its ends, outside it and for NaN.
    #[test]
    fn bilinear_columns_wrap_like_rem_euclid() {
        for width in [1usize, 2, 3, 512] {
            let map = LightDepthMap::from_pixels(
                width,
                4,
                vec![Vec3::ONE; width * 4],
                None,
                MapTransform::at(Vec3::ZERO),
                None,
            )
            .expect("valid map");
            let mut us: Vec<f32> = (0..=4000).map(|i| i as f32 / 4000.0).collect();
            us.extend([-1e-9, -0.3, 1.0 - f32::EPSILON / 2.0, 1.2, -7.5, 123.4, 1e9, -1e9, f32::NAN]);
            for u in us {
                let (x0, x1, ..) = map.bilinear_footprint(Vec2::new(u, 0.5));
                let x0f = (u * width as f32 - 0.5).floor();
                let want0 = (x0f as i64).rem_euclid(width as i64) as usize;
                assert_eq!((x0, x1), (want0, (want0 + 1) % width), "width {width}, u {u}");
            }
        }
    }
}
