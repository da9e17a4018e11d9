//! What the modelled room looks like from the map origin and from a camera, by rays through the
//! ray engine: the depth of every map pixel for `[map] depth = "meshes"` (a photographed
//! panorama has none of its own), and the outlines of the meshes (silhouettes and creases) over
//! the panorama or a camera's view, to see whether the model lines up with the photograph.
//!
//! **Depth.** Each map pixel is looked into by a ray from the map origin through its centre and
//! a grid of [`DEPTH_GRID`]² more across its solid angle, against the environment and support
//! meshes (the synthetic ones are what is inserted, not what was photographed). Where all of them
//! meet the room within [`HIDDEN_MARGIN`] of the nearest distance (one surface, or two meeting at
//! a crease such as the foot of a wall), the depth is the centre ray's: the pixel's light is then
//! placed on the surface itself, as the receiver-plane slab of E0 and the surface scan expect.
//! Where they do not (a **silhouette**: some rays pass the edge of a near surface and meet a
//! farther one, or nothing), the depth is the **nearest** surface's, as a capture's depth pass
//! records it (`Film` keeps the nearest depth of a pixel's samples). That is what the rest of the
//! method expects of a silhouette pixel: its radiance blends the near surface with what lies
//! behind the edge, so the surface behind must count as hidden there (the map cannot show it
//! cleanly), and `MapSurfaces` finds the mesh the depth lies on with rays through the same grid.
//! A pixel none of whose rays meets a mesh is infinitely far (a directional light: sky through a
//! window, or a room modelled only in part).

use glam::{Vec2, Vec3};
use rayon::prelude::*;

use crate::accel::{EngineFn, MeshInput, RayEngine};
use crate::core::ray::Ray;
use crate::core::visibility::PrimClass;
use crate::map::{HIDDEN_MARGIN, LightDepthMap, MapTransform, equirect};
use crate::scene::Scene;
use crate::scene::camera::Camera;

/// Rays per axis across a map pixel for its depth (16 rays a pixel): the grid `MapSurfaces` looks
/// through at silhouettes, so that it finds the surface the depth lies on.
pub const DEPTH_GRID: usize = 4;

/// Largest angle, in degrees, between the normals of neighbouring pixels on one mesh that is not
/// drawn as a crease: above the facets of a smooth mesh, below a room's corners.
pub const CREASE_ANGLE: f32 = 30.0;

/// A map pixel's depth from the meshes.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct PixelDepth {
    /// Distance from the map origin, in map (light space) units, along the pixel's centre ray
    /// where the pixel sees one surface, else to the nearest surface its rays meet;
    /// `INFINITY` where no ray meets a mesh.
    pub depth: f32,
    /// Share of the pixel's [`DEPTH_GRID`]² grid rays that meet that surface (the same mesh,
    /// within [`HIDDEN_MARGIN`] of that distance): 1 inside a surface, the covered fraction at a
    /// silhouette (to 1/(2·[`DEPTH_GRID`]) across it), less at a crease between two meshes, 0
    /// where no ray meets a mesh.
    pub coverage: f32,
}

impl Scene {
    /// The environment and support meshes as ray-engine input (what was photographed), with the
    /// index into [`Scene::meshes`] of each.
    pub fn modelled_inputs(&self) -> (Vec<MeshInput<'_>>, Vec<usize>) {
        self.meshes
            .iter()
            .enumerate()
            .filter(|(_, m)| m.class != PrimClass::Synthetic)
            .map(|(i, m)| {
                (MeshInput { name: &m.name, positions: &m.positions, indices: &m.indices, class: m.class }, i)
            })
            .unzip()
    }
}

/// The sub-pixel ray directions of map pixel `(x, y)` (world space), [`DEPTH_GRID`]² of them.
fn pixel_rays(transform: &MapTransform, x: usize, y: usize, w: usize, h: usize) -> impl Iterator<Item = Vec3> + '_ {
    (0..DEPTH_GRID * DEPTH_GRID).map(move |k| {
        let f = |i: usize| (i as f32 + 0.5) / DEPTH_GRID as f32;
        let uv = Vec2::new((x as f32 + f(k % DEPTH_GRID)) / w as f32, (y as f32 + f(k / DEPTH_GRID)) / h as f32);
        transform.ltw_dir(equirect::uv_to_dir(uv))
    })
}

/// The depth of every pixel of a `width × height` map placed by `transform`, from the meshes
/// `engine` holds (every mesh in it counts: build it from [`Scene::modelled_inputs`]); row-major,
/// row 0 the top. A pure function of each pixel, so the same for any thread count.
pub fn depth_from_meshes<E: RayEngine>(
    engine: &E,
    transform: &MapTransform,
    width: usize,
    height: usize,
) -> Vec<PixelDepth> {
    let origin = transform.origin;
    (0..width * height)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % width, i / width);
            let ray = |dir: Vec3| engine.intersect(&Ray::new(origin, dir)).filter(|h| h.t.is_finite() && h.t > 0.0);
            let mut hits = [None; DEPTH_GRID * DEPTH_GRID];
            for (hit, dir) in hits.iter_mut().zip(pixel_rays(transform, x, y, width, height)) {
                *hit = ray(dir);
            }
            let centre = ray(transform.ltw_dir(equirect::uv_to_dir(equirect::pixel_center_uv(x, y, width, height))));
            let all = || hits.iter().chain(std::iter::once(&centre));
            let Some(near) = all().flatten().min_by(|a, b| a.t.total_cmp(&b.t)).copied() else {
                return PixelDepth { depth: f32::INFINITY, coverage: 0.0 };
            };
            // A silhouette: a ray misses, or meets a surface beyond the nearest by the margin.
            let silhouette = all().any(|h| h.is_none_or(|h| h.t > near.t * (1.0 + HIDDEN_MARGIN)));
            let chosen = match centre {
                Some(c) if !silhouette => c,
                _ => near,
            };
            let same = hits
                .iter()
                .flatten()
                .filter(|h| h.geom_id == chosen.geom_id && (h.t - chosen.t).abs() <= chosen.t * HIDDEN_MARGIN)
                .count();
            PixelDepth { depth: chosen.t / transform.scale, coverage: same as f32 / hits.len() as f32 }
        })
        .collect()
}

/// [`depth_from_meshes`] as work for [`crate::accel::with_engine`].
pub struct DepthJob<'a> {
    pub transform: &'a MapTransform,
    pub width: usize,
    pub height: usize,
}

impl EngineFn<Vec<PixelDepth>> for DepthJob<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> Vec<PixelDepth> {
        depth_from_meshes(engine, self.transform, self.width, self.height)
    }
}

/// An image of the room as the model draws it: per pixel what the panorama shows there and, on
/// the meshes' outlines, the class of the mesh the line belongs to.
#[derive(Clone, Debug)]
pub struct Outline {
    pub width: usize,
    pub height: usize,
    /// Linear radiance from the map: what the photograph shows at each pixel.
    pub background: Vec<Vec3>,
    /// The class of the mesh whose silhouette or crease runs through the pixel, if one does.
    pub edge: Vec<Option<PrimClass>>,
}

/// What the centre ray of a pixel meets: the mesh (index into [`Scene::meshes`], as the
/// engine's geometry ids), its unit normal and distance.
type Seen = Option<(u32, Vec3, f32)>;

/// Does the surface seen at `a` end next to the one seen at `b`: one ray meets a mesh and the
/// other does not, they meet different meshes, the same mesh at normals more than
/// [`CREASE_ANGLE`] apart, or at distances more than [`HIDDEN_MARGIN`] apart? The line is drawn
/// on the nearer side, where the silhouette is.
fn edge_between(a: Seen, b: Seen) -> bool {
    let cos = CREASE_ANGLE.to_radians().cos();
    match (a, b) {
        (None, _) => false,
        (Some(_), None) => true,
        (Some((ia, na, ta)), Some((ib, nb, tb))) => {
            if ta > tb * (1.0 + HIDDEN_MARGIN) {
                // `a` lies behind: the edge is `b`'s.
                return false;
            }
            ia != ib || na.dot(nb).abs() < cos || tb > ta * (1.0 + HIDDEN_MARGIN)
        }
    }
}

/// The edge bits of a `w × h` image of centre-ray answers, by the neighbours in its row and
/// column (`wrap`: the columns wrap around, as in a panorama), with the class of the mesh.
fn edges(
    seen: &[Seen],
    w: usize,
    h: usize,
    wrap: bool,
    class_of: &(impl Fn(u32) -> PrimClass + Sync),
) -> Vec<Option<PrimClass>> {
    (0..w * h)
        .into_par_iter()
        .map(|i| {
            let (x, y) = (i % w, i / w);
            let mut n = Vec::with_capacity(4);
            if x + 1 < w || wrap {
                n.push(y * w + (x + 1) % w);
            }
            if x > 0 || wrap {
                n.push(y * w + (x + w - 1) % w);
            }
            if y + 1 < h {
                n.push(i + w);
            }
            if y > 0 {
                n.push(i - w);
            }
            let here = seen[i];
            n.iter().any(|&j| edge_between(here, seen[j])).then(|| here.map(|(g, _, _)| class_of(g))).flatten()
        })
        .collect()
}

/// The closest hit of `ray` on any mesh, and the point where it first meets a modelled one
/// (what the photograph shows there; `class_of` gives a geometry id's class).
fn cast<E: RayEngine>(engine: &E, ray: &Ray, class_of: &impl Fn(u32) -> PrimClass) -> (Seen, Option<Vec3>) {
    let any = engine.intersect(ray).filter(|h| h.t.is_finite());
    let real = match any {
        Some(h) if class_of(h.geom_id) != PrimClass::Synthetic => Some(h),
        Some(_) => engine
            .intersect_among(ray, crate::accel::class_bits(&[PrimClass::Support, PrimClass::Environment]))
            .filter(|h| h.t.is_finite()),
        None => None,
    };
    (any.map(|h| (h.geom_id, h.ng.normalize_or_zero(), h.t)), real.map(|h| ray.org + ray.dir * h.t))
}

/// The outlines of every mesh of `scene` (engine geometry ids = indices into its meshes, as
/// [`Scene::engine_inputs`] gives them) over the panorama itself, one pixel per map pixel: each
/// pixel's centre ray from the map origin.
pub fn outline_panorama<E: RayEngine>(engine: &E, scene: &Scene, map: &LightDepthMap) -> Outline {
    let (w, h) = (map.width(), map.height());
    let t = map.transform();
    let class_of = |g: u32| scene.meshes[g as usize].class;
    let seen: Vec<Seen> = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let dir = t.ltw_dir(equirect::uv_to_dir(equirect::pixel_center_uv(i % w, i / w, w, h)));
            cast(engine, &Ray::new(t.origin, dir), &class_of).0
        })
        .collect();
    let background = (0..w * h).map(|i| map.pixel_radiance(i % w, i / w)).collect();
    let edge = edges(&seen, w, h, true, &class_of);
    Outline { width: w, height: h, background, edge }
}

/// The outlines of every mesh of `scene` over a `w × h` view through `camera`: each pixel shows
/// the photograph where its centre ray meets the modelled room (the map looked up at that point,
/// as a render reads it) or, past the room, along its direction.
pub fn outline_camera<E: RayEngine>(
    engine: &E,
    scene: &Scene,
    map: &LightDepthMap,
    camera: &Camera,
    w: usize,
    h: usize,
) -> Outline {
    let cam = camera.prepare(w as f32 / h as f32);
    let class_of = |g: u32| scene.meshes[g as usize].class;
    let (seen, background): (Vec<Seen>, Vec<Vec3>) = (0..w * h)
        .into_par_iter()
        .map(|i| {
            let film = Vec2::new(((i % w) as f32 + 0.5) / w as f32, ((i / w) as f32 + 0.5) / h as f32);
            let Some(ray) = cam.generate_ray(film, Vec2::splat(0.5)) else { return (None, Vec3::ZERO) };
            let (seen, point) = cast(engine, &ray, &class_of);
            let c = match point {
                Some(q) => map.radiance_point(q),
                None => map.radiance_dir(ray.dir),
            };
            (seen, c)
        })
        .unzip();
    let edge = edges(&seen, w, h, false, &class_of);
    Outline { width: w, height: h, background, edge }
}

/// [`outline_panorama`] (no camera) or [`outline_camera`] as work for
/// [`crate::accel::with_engine`], over an engine built from [`Scene::engine_inputs`].
pub struct OutlineJob<'a> {
    pub scene: &'a Scene,
    pub map: &'a LightDepthMap,
    /// The camera and the view's size, or `None` for the panorama.
    pub camera: Option<(&'a Camera, usize, usize)>,
}

impl EngineFn<Outline> for OutlineJob<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> Outline {
        match self.camera {
            None => outline_panorama(engine, self.scene, self.map),
            Some((c, w, h)) => outline_camera(engine, self.scene, self.map, c, w, h),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn an_edge_is_drawn_on_the_near_side() {
        let floor = Some((0, Vec3::Z, 2.0));
        let wall = Some((1, Vec3::X, 2.05));
        let far = Some((1, Vec3::X, 3.0));
        let fold = Some((0, Vec3::X, 2.0));
        assert!(edge_between(floor, wall) && edge_between(wall, floor), "two meshes meet: both sides");
        assert!(edge_between(floor, far) && !edge_between(far, floor), "a silhouette: the near side only");
        assert!(edge_between(floor, fold), "a crease of one mesh");
        assert!(!edge_between(floor, floor) && !edge_between(None, floor) && edge_between(floor, None));
    }
}
