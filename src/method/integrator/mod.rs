//! The light-depth path tracer: what each path vertex adds, by primitive class and lighting mode.
//!
//! * **Synthetic** vertices (eq. 1): next-event estimation on the map's positioned lights (shadow
//!   ray to the reconstructed light point, through the visibility table) and on emissive
//!   triangles, combined with BSDF sampling by MIS (power heuristic).
//! * **Environment** hits (eq. 2): the map looked up at WTL(q) — parallax-correct from any
//!   camera; in `directional` mode by ray direction (the traditional baseline).
//! * **Support** vertices (eq. 3): the BSDF is replaced by ES = M(p̂)/E0, with E0 from
//!   [`IrradianceCache`]; the estimator may be eq. 3 as written, the shared-sample ratio or the
//!   control variate. A support vertex contributes only as p1 or after a synthetic vertex; its
//!   path continues (Lambertian, albedo π·ES) only to reach synthetic objects (colour bleeding).
//! * `full` mode: every mesh is ordinary geometry lit by its emitters (ground truth, capture).
//!
//! Only what the scene calls for is simulated: without synthetic meshes a support point is
//! exactly M(p̂) (no E0, no shadow rays) and paths end at p1.

mod environment;
mod support;
mod synthetic;

use environment::{Sight, captured_m};
use synthetic::{bsdf_of, emission_of, mis};

use std::sync::Arc;

use glam::{Vec2, Vec3};

use crate::accel::RayEngine;
use crate::core::color::luminance;
use crate::core::ray::{Hit, Ray, interpolation_error, offset_origin};
use crate::core::visibility::PrimClass;
use crate::image::film::SampleValue;
use crate::image::light_passes::{LightPass, LightSums, Lobe, Route, pass_for};
use crate::map::{LightDepthMap, MapPoint};
use crate::method::depth_surface::DepthSurface;
use crate::method::irradiance::{CacheMesh, IrradianceCache};
use crate::method::map_surfaces::MapSurfaces;
use crate::method::support_bounce::SyntheticBounds;
use crate::method::support_lights::SupportLights;
use crate::scene::material::Material;
use crate::scene::texture::Texture;
use crate::scene::{Lighting, Scene, SupportEstimator};
use crate::shading::bsdf::{Bsdf, Frame};
use crate::shading::emissive::TriangleLights;
use crate::shading::sampler::Sampler;

/// Sampler dimension pairs reserved per path vertex.
const DIMS_PER_VERTEX: u32 = 8;
/// First dimension pair of the support estimator's extra light samples.
const SUPPORT_DIMS: u32 = 1 << 12;

/// Integrator settings (from the scene's `[render]` table and the command line).
#[derive(Clone, Copy, Debug)]
pub struct Options {
    pub lighting: Lighting,
    /// Scattering events after the first hit.
    pub max_bounces: u32,
    /// Vertex index from which Russian roulette applies.
    pub rr_depth: u32,
    /// Largest luminance an indirect contribution may add (None: no clamp).
    pub clamp_indirect: Option<f32>,
    /// GGX α to which specular lobes (mirrors, smooth conductors, glass) are regularized on
    /// paths that have already scattered diffusely ([`Bsdf::regularized`]); `None`: exact.
    pub caustic_alpha: Option<f32>,
    pub support_estimator: SupportEstimator,
    /// Light samples per support vertex.
    pub support_samples: u32,
    /// Relative margin by which shadow rays stop short of a reconstructed light point.
    pub shadow_margin: f32,
    /// Weight map lights by their true emitter cosines, with normals from the modelled room or
    /// the map's depth gradient ([`crate::method::map_surfaces`], the scene's `light_patches = "surface"`,
    /// the default) instead of the facing patch (docs/method.md §5). It gives the lamp its true share of E0, so that synthetic
    /// objects' shadows on support surfaces get their true depth (docs/accuracy.md).
    pub emitter_cosines: bool,
    /// Send support vertices' bounces towards the synthetic objects ([`SyntheticBounds`])
    /// rather than over the cosine hemisphere.
    pub guided_support_bounce: bool,
    /// Work out the whole `unseen` pass: also march camera rays for the space behind unmodelled
    /// pixels ([`Integrator::crosses_unseen`], the pass's one cost). Off when the film does not
    /// keep the pass (`passes = "beauty"`); the beauty is the same either way.
    pub unseen_pass: bool,
}

impl Options {
    /// The options a scene's `[render]` table asks for, in lighting mode `lighting`.
    pub fn from_settings(s: &crate::scene::RenderSettings, lighting: Lighting) -> Options {
        Options {
            lighting,
            max_bounces: s.max_bounces,
            rr_depth: s.rr_depth,
            clamp_indirect: s.clamp_indirect,
            caustic_alpha: s.caustic_roughness.map(|r| r * r),
            support_estimator: s.support_estimator,
            emitter_cosines: s.light_patches == crate::scene::LightPatches::Surface,
            guided_support_bounce: s.support_bounce == crate::scene::SupportBounce::Guided,
            ..Options::default()
        }
    }
}

impl Default for Options {
    fn default() -> Options {
        Options {
            lighting: Lighting::LightDepth,
            max_bounces: 8,
            rr_depth: 3,
            clamp_indirect: None,
            caustic_alpha: None,
            support_estimator: SupportEstimator::default(),
            support_samples: 1,
            shadow_margin: 1e-3,
            emitter_cosines: true,
            guided_support_bounce: true,
            unseen_pass: true,
        }
    }
}

/// Per-thread counters of the work a sample did.
#[derive(Clone, Copy, Debug, Default)]
pub struct Counters {
    pub closest_rays: u64,
    pub shadow_rays: u64,
    /// Contributions dropped because they were NaN or infinite.
    pub non_finite: u64,
}

impl std::ops::AddAssign for Counters {
    fn add_assign(&mut self, o: Counters) {
        self.closest_rays += o.closest_rays;
        self.shadow_rays += o.shadow_rays;
        self.non_finite += o.non_finite;
    }
}

/// The previous vertex of a path, as the next hit needs it for MIS and the path rules.
#[derive(Clone, Copy, Debug)]
enum Prev {
    Camera,
    /// A vertex shaded with its material (synthetic, or anything in full mode).
    Scatter {
        p: Vec3,
        pdf: f32,
        delta: bool,
    },
    /// A support vertex continuing towards synthetic objects.
    Support {
        p: Vec3,
        pdf: f32,
    },
}

/// A hit resolved to a shading point.
#[derive(Clone, Copy, Debug)]
struct Surf {
    p: Vec3,
    /// Per-coordinate bound on the rounding in `p` ([`interpolation_error`]), for offsetting
    /// the rays that leave it.
    p_err: Vec3,
    /// Unit geometric normal; for opaque surfaces flipped to face the incoming ray.
    ng: Vec3,
    /// Unit shading normal, on the same side as `ng`.
    ns: Vec3,
    mesh: u32,
    prim: u32,
    class: PrimClass,
    material: u32,
    /// The point as the map sees it (set by the path loop for room meshes in light-depth mode).
    view: Option<MapPoint>,
}

/// What an [`Integrator`] builds from the map and the modelled room: which map pixels lie on
/// which modelled surface, the support surfaces' unshadowed irradiance E0 and their light
/// sampling. Shared, as every frame of a shot has the same map and room.
#[derive(Clone, Default)]
pub struct RoomTables {
    surfaces: Option<Arc<MapSurfaces>>,
    /// The map's depth as geometry where nothing is modelled; the scene's meshes end with it
    /// (class captured) when it is `Some`.
    depth_surface: Option<Arc<DepthSurface>>,
    e0: Option<Arc<IrradianceCache>>,
    support_lights: Option<Arc<SupportLights>>,
}

impl RoomTables {
    /// Build the map's depth surface where nothing is modelled ([`DepthSurface`]) and keep it,
    /// for the caller to add to the scene as its last mesh ([`DepthSurface::to_mesh`]) and so to
    /// the ray engine before an integrator is made with these tables. `None` (and nothing kept)
    /// outside light-depth lighting, for a map without depth, or with nothing unmodelled to show.
    pub fn add_depth_surface(&mut self, map: Option<&LightDepthMap>, lighting: Lighting) -> Option<Arc<DepthSurface>> {
        let m = map.filter(|m| m.has_depth() && lighting == Lighting::LightDepth)?;
        let d = DepthSurface::build(m, self.surfaces.as_deref());
        self.depth_surface = (!d.is_empty()).then(|| Arc::new(d));
        self.depth_surface.clone()
    }
}

/// The path tracer for one scene, engine, map and lighting mode. Immutable and shared by all
/// render threads (the E0 cache fills itself deterministically).
///
/// What it builds from the map and the modelled room alone ([`RoomTables`]) can be built once
/// and shared ([`Integrator::room_tables`], [`Integrator::with_tables`]).
pub struct Integrator<'a, E: RayEngine> {
    engine: &'a E,
    scene: &'a Scene,
    map: Option<&'a LightDepthMap>,
    opts: Options,
    bsdfs: Vec<Bsdf>,
    /// Per material: the texture its albedo is multiplied by.
    albedo_textures: Vec<Option<&'a Texture>>,
    /// Per material: emitted radiance and whether both faces emit.
    emission: Vec<Option<(Vec3, bool)>>,
    tri_lights: TriangleLights,
    /// Probability that next-event estimation at a scattering vertex picks the map.
    map_select: f32,
    e0: Option<Arc<IrradianceCache>>,
    /// Light sampling for support points, per support plane ([`SupportLights`]); with `e0`.
    support_lights: Option<Arc<SupportLights>>,
    /// Where support vertices' bounces go: `Some` for guided bounces in a map-lit mode with
    /// synthetic and support meshes, else the cosine hemisphere.
    support_bounce: Option<SyntheticBounds>,
    has_synthetic: bool,
    /// The modelled surfaces the map's lights lie on (normals, support bits); `None` without
    /// synthetic objects, without modelled room meshes or outside light-depth mode.
    surfaces: Option<Arc<MapSurfaces>>,
    /// The map's depth surface ([`RoomTables::depth_surface`]): which map pixels stand on it.
    depth_surface: Option<Arc<DepthSurface>>,
    /// Light-depth mode with a positioned map and room meshes: room points the map cannot see
    /// ([`LightDepthMap::hides_point`]) are shaded with their material.
    hidden_fallback: bool,
}

impl<'a, E: RayEngine> Integrator<'a, E> {
    /// Set up for `scene` traced through `engine` (built from `scene.engine_inputs(..)` in order).
    /// `map` is required for the map-lit modes; in `directional` mode it must already be
    /// directional ([`LightDepthMap::make_directional`]).
    pub fn new(engine: &'a E, scene: &'a Scene, map: Option<&'a LightDepthMap>, opts: Options) -> Self {
        Self::with_tables(engine, scene, map, opts, None)
    }

    /// [`Integrator::new`] with the map's tables of the modelled room taken from `tables` (built
    /// by [`Integrator::room_tables`] for the same map, room meshes and options) rather than
    /// built again: every frame of a shot shares them.
    pub fn with_tables(
        engine: &'a E,
        scene: &'a Scene,
        map: Option<&'a LightDepthMap>,
        opts: Options,
        tables: Option<RoomTables>,
    ) -> Self {
        let full = opts.lighting == Lighting::Full;
        let map = if full { None } else { map };
        let bsdfs: Vec<Bsdf> = scene.materials.iter().map(bsdf_of).collect();
        let albedo_textures = scene
            .materials
            .iter()
            .map(|m| match *m {
                Material::Diffuse { texture: Some(t), .. } => scene.textures.get(t as usize).map(|t| &**t),
                _ => None,
            })
            .collect();
        let emission: Vec<Option<(Vec3, bool)>> = scene.materials.iter().map(emission_of).collect();
        // Emitters that are lights in this mode: all in full mode, synthetic ones otherwise
        // (the real lamps are in the map).
        let tri_lights = TriangleLights::build(scene.meshes.iter().map(|m| {
            let e = emission.get(m.material as usize).copied().flatten();
            let counts = full || m.class == PrimClass::Synthetic;
            (&m.positions[..], &m.indices[..], e.filter(|_| counts))
        }));
        let map_select = match (map.is_some(), tri_lights.is_empty()) {
            (true, true) => 1.0,
            (true, false) => 0.5,
            (false, _) => 0.0,
        };
        let has_synthetic = scene.meshes.iter().any(|m| m.class == PrimClass::Synthetic && !m.indices.is_empty());
        let has_support = scene.meshes.iter().any(|m| m.class == PrimClass::Support);
        let has_room = scene.meshes.iter().any(|m| m.class != PrimClass::Synthetic);
        let hidden_fallback = has_room && opts.lighting == Lighting::LightDepth && map.is_some_and(|m| m.has_depth());
        let RoomTables { surfaces, depth_surface, e0, support_lights } = match tables {
            Some(t) => t,
            None => {
                let surfaces = match map {
                    Some(m) if hidden_fallback => {
                        Some(Arc::new(MapSurfaces::scan(m, engine, |g| scene.meshes[g as usize].class)))
                    }
                    _ => None,
                };
                let e0 = match map {
                    Some(map) if has_support && has_synthetic => Some(Arc::new(IrradianceCache::new(
                        map,
                        scene.meshes.iter().map(|m| CacheMesh {
                            class: m.class,
                            positions: &m.positions,
                            indices: &m.indices,
                        }),
                        surfaces.as_deref().filter(|_| opts.emitter_cosines),
                    ))),
                    _ => None,
                };
                let support_lights = e0.as_ref().zip(map).map(|(c, m)| Arc::new(SupportLights::new(c, m)));
                // A scene that already holds the map's depth surface: the same surface again, for
                // the pixels it stands on (it is built from the map and the scan alone).
                let depth_surface = map
                    .filter(|_| scene.has_class(PrimClass::Captured))
                    .map(|m| Arc::new(DepthSurface::build(m, surfaces.as_deref())));
                RoomTables { surfaces, depth_surface, e0, support_lights }
            }
        };
        let support_bounce = (opts.guided_support_bounce && !full && has_support && has_synthetic)
            .then(|| {
                SyntheticBounds::new(
                    scene
                        .meshes
                        .iter()
                        .filter(|m| m.class == PrimClass::Synthetic && !m.indices.is_empty())
                        .map(|m| &m.positions[..]),
                )
            })
            .filter(|b| !b.is_empty());
        Integrator {
            engine,
            scene,
            map,
            opts,
            bsdfs,
            albedo_textures,
            emission,
            tri_lights,
            map_select,
            e0,
            support_lights,
            support_bounce,
            has_synthetic,
            surfaces,
            depth_surface,
            hidden_fallback,
        }
    }

    /// The tables of the map and the modelled room this integrator uses, to share with the
    /// integrators of other frames ([`Integrator::with_tables`]). Built through an engine
    /// that holds the room alone ([`crate::scene::Scene::room_inputs`]), they are the same
    /// whatever the synthetic objects are and wherever they stand.
    pub fn room_tables(&self) -> RoomTables {
        RoomTables {
            surfaces: self.surfaces.clone(),
            depth_surface: self.depth_surface.clone(),
            e0: self.e0.clone(),
            support_lights: self.support_lights.clone(),
        }
    }

    /// The ray engine this integrator traces through.
    pub fn engine(&self) -> &'a E {
        self.engine
    }

    pub fn options(&self) -> &Options {
        &self.opts
    }

    /// A warning for the user when the map's depths do not fit the modelled room (see
    /// [`crate::method::map_surfaces::DepthAgreement`]); `None` when they do, or without a room to test.
    pub fn map_depth_warning(&self) -> Option<String> {
        let s = self.surfaces.as_ref()?;
        s.agreement().warning(s.origin())
    }

    /// The class a mesh is shaded as in the current mode.
    #[inline]
    fn class_of(&self, mesh: u32) -> PrimClass {
        if self.opts.lighting == Lighting::Full { PrimClass::Synthetic } else { self.scene.meshes[mesh as usize].class }
    }

    #[inline(always)]
    fn surface(&self, ray: &Ray, hit: &Hit) -> Surf {
        let mesh = &self.scene.meshes[hit.geom_id as usize];
        let tri = mesh.indices[hit.prim_id as usize];
        let (v0, v1, v2) =
            (mesh.positions[tri[0] as usize], mesh.positions[tri[1] as usize], mesh.positions[tri[2] as usize]);
        let (u, v) = (hit.u, hit.v);
        let p = v0 * (1.0 - u - v) + v1 * u + v2 * v;
        let p_err = interpolation_error(v0, v1, v2, u, v);
        let mut ng = hit.ng.normalize_or_zero();
        if ng == Vec3::ZERO {
            ng = (v1 - v0).cross(v2 - v0).normalize_or(-ray.dir.normalize_or(Vec3::Z));
        }
        let mut ns = match &mesh.normals {
            Some(n) => {
                (n[tri[0] as usize] * (1.0 - u - v) + n[tri[1] as usize] * u + n[tri[2] as usize] * v).normalize_or(ng)
            }
            None => ng,
        };
        if ns.dot(ng) < 0.0 {
            ns = -ns;
        }
        let material = mesh.material;
        let class = self.class_of(hit.geom_id);
        let transmissive =
            class == PrimClass::Synthetic && self.bsdfs.get(material as usize).is_some_and(|b| b.is_transmissive());
        let wo = -ray.dir;
        // Flipping both normals leaves the product of their cosines with `wo` exactly as it was.
        let (cg, cs) = (ng.dot(wo), ns.dot(wo));
        if !transmissive && cg < 0.0 {
            ng = -ng;
            ns = -ns;
        }
        // A shading normal that puts the viewer below the surface falls back to the geometric one.
        if cs * cg <= 0.0 {
            ns = ng;
        }
        Surf { p, p_err, ng, ns, mesh: hit.geom_id, prim: hit.prim_id, class, material, view: None }
    }

    /// The texture coordinates at a hit (zero on a mesh without them; the scene loader makes
    /// sure a textured material's meshes have them).
    #[inline]
    fn texcoords(&self, hit: &Hit) -> Vec2 {
        let mesh = &self.scene.meshes[hit.geom_id as usize];
        let Some(uv) = &mesh.uvs else { return Vec2::ZERO };
        let tri = mesh.indices[hit.prim_id as usize];
        uv[tri[0] as usize] * (1.0 - hit.u - hit.v) + uv[tri[1] as usize] * hit.u + uv[tri[2] as usize] * hit.v
    }

    /// Shadow ray from surface point `s` (normal side `n_side`) to a light at `end` (`None`:
    /// direction `wi` to infinity).
    #[inline]
    fn shadow_ray(&self, s: &Surf, n_side: Vec3, wi: Vec3, end: Option<Vec3>, margin: f32) -> Ray {
        let org = offset_origin(s.p, n_side, s.p_err);
        match end {
            Some(x) => Ray::segment(org, x, margin),
            None => Ray::new(org, wi),
        }
    }

    /// A contribution after the indirect clamp (on the magnitude of its luminance); `None`, and
    /// counted, when it is not finite.
    #[inline]
    fn bounded(&self, contrib: Vec3, vertex: u32, c: &mut Counters) -> Option<Vec3> {
        if !contrib.is_finite() {
            c.non_finite += 1;
            return None;
        }
        Some(match self.opts.clamp_indirect {
            Some(max) if vertex >= 1 => {
                let y = luminance(contrib);
                if y.abs() > max { contrib * (max / y.abs()) } else { contrib }
            }
            _ => contrib,
        })
    }

    /// Follow the path of one camera ray (unit direction) whose closest hit the caller has
    /// already found (`first`, from [`RayEngine::intersect_coherent`] over a pixel's camera
    /// rays) and return what it brings to the film. When [`Self::wants_plate`]`(first)`,
    /// `behind` is the camera ray's closest hit among the real classes (from
    /// [`RayEngine::intersect_coherent_among`]); it is not read otherwise.
    #[inline]
    pub fn li_traced(
        &self,
        camera_ray: Ray,
        first: Option<Hit>,
        behind: Option<Hit>,
        sampler: &mut Sampler,
        c: &mut Counters,
    ) -> SampleValue {
        let mut unused = LightSums::EMPTY;
        self.trace::<false>(camera_ray, first, behind, sampler, c, &mut unused)
    }

    /// [`Self::li_traced`], also splitting the sample's light into `split` by light pass
    /// ([`crate::image::light_passes`]). The beauty is [`Self::li_traced`]'s bit for bit.
    #[inline]
    pub fn li_traced_split(
        &self,
        camera_ray: Ray,
        first: Option<Hit>,
        behind: Option<Hit>,
        sampler: &mut Sampler,
        c: &mut Counters,
        split: &mut LightSums,
    ) -> SampleValue {
        self.trace::<true>(camera_ray, first, behind, sampler, c, split)
    }

    /// Add a contribution whose light was gathered at path vertex `vertex` (0 = the first hit)
    /// to the beauty `l` and, with `SPLIT`, to light pass `pass`. Contributions from vertex 1 on
    /// are indirect and subject to the clamp; a non-finite one is dropped and counted. It is
    /// clamped at 0 unless `signed` (an estimate whose single samples may be negative though its
    /// mean is not: the support control variate).
    #[inline(always)]
    #[allow(clippy::too_many_arguments)]
    fn gather<const SPLIT: bool>(
        &self,
        l: &mut Vec3,
        split: &mut LightSums,
        pass: LightPass,
        contrib: Vec3,
        vertex: u32,
        signed: bool,
        c: &mut Counters,
    ) {
        if let Some(v) = self.bounded(contrib, vertex, c) {
            let v = if signed { v } else { v.max(Vec3::ZERO) };
            *l += v;
            if SPLIT {
                split.add_to(pass, v);
            }
        }
    }

    /// The path loop of [`Self::li_traced`] and [`Self::li_traced_split`]: without `SPLIT`,
    /// `split` and the route are never touched and compile away.
    #[inline(always)]
    fn trace<const SPLIT: bool>(
        &self,
        camera_ray: Ray,
        first: Option<Hit>,
        behind: Option<Hit>,
        sampler: &mut Sampler,
        c: &mut Counters,
        split: &mut LightSums,
    ) -> SampleValue {
        // Where the path's light goes (light passes only): set at the first vertex.
        let mut route = Route::Direct(LightPass::Environment);
        // Whether the first hit is a room point shaded with its material (its route is fixed).
        let mut room_first = false;
        let mut first = Some(first);
        let mut out = SampleValue::BLACK;
        let mut l = Vec3::ZERO;
        let mut beta = Vec3::ONE;
        let mut ray = camera_ray;
        let mut prev = Prev::Camera;
        let full = self.opts.lighting == Lighting::Full;
        // Without synthetic geometry a path ends at its first hit (real paths are in M), unless
        // that hit is a room point the map cannot see.
        let max_bounces = if self.has_synthetic || full || self.hidden_fallback { self.opts.max_bounces } else { 0 };
        let mut depth = 0u32;
        // Has the path scattered off a non-specular lobe yet (where caustics regularize)?
        let mut diffuse_seen = false;
        loop {
            sampler.set_dimension(2 + depth * DIMS_PER_VERTEX);
            c.closest_rays += 1;
            let found = match first.take() {
                Some(traced) => traced,
                None => self.engine.intersect(&ray),
            };
            let Some(hit) = found else {
                let (le, w) = match (prev, self.map) {
                    (Prev::Camera, m) => {
                        let le = self.escaped(ray.dir, true);
                        out.plate = le;
                        out.unseen = m.is_some_and(|m| !self.escape_seen(m, ray.org, ray.dir)) as u8 as f32;
                        (le, 1.0)
                    }
                    (Prev::Scatter { p, pdf, delta: false }, Some(m)) => {
                        let (le, lp) = self.escaped_map_light(m, p, ray.dir);
                        (le, mis(pdf, lp))
                    }
                    (Prev::Scatter { .. }, _) => (self.escaped(ray.dir, false), 1.0),
                    // A support vertex's escaped light is already in M.
                    (Prev::Support { .. }, _) => break,
                };
                let vertex = depth.saturating_sub(1);
                self.gather::<SPLIT>(&mut l, split, pass_for(route, vertex), beta * le * w, vertex, false, c);
                break;
            };
            // Support-to-room light is already in the support vertex's M: such a path ends
            // here, before any shading work.
            if matches!(prev, Prev::Support { .. }) && self.class_of(hit.geom_id) != PrimClass::Synthetic {
                break;
            }
            let mut s = self.surface(&ray, &hit);
            if s.class != PrimClass::Synthetic
                && let (Some(m), Lighting::LightDepth) = (self.map, self.opts.lighting)
            {
                s.view = Some(m.view_point(s.p));
            }
            // A room point hidden from the map origin by modelled geometry has no photograph of
            // its own (the map holds whatever is in front of it), so it is shaded like a
            // synthetic surface with its material: map lights, shadows from everything in the
            // way, bounce light from the room as captured.
            // The map's depth surface is the map's own view: never hidden from it. A camera
            // ray's first hit is asked even without the fallback, for the unseen pass.
            let sight = match self.map.zip(s.view.as_ref()) {
                Some((m, v))
                    if (self.hidden_fallback || depth == 0)
                        && s.class != PrimClass::Synthetic
                        && s.class != PrimClass::Captured =>
                {
                    self.map_sight(m, v, &s)
                }
                _ => Sight::Seen,
            };
            let reshaded = self.hidden_fallback && sight == Sight::Hidden;
            if depth == 0 && s.view.is_some() {
                // What the ray meets is a guess if it has no photograph, or if the ray passed
                // through space the capture never saw on the way (by a real object's unseen side).
                let guessed = sight != Sight::Seen
                    || (s.class != PrimClass::Synthetic
                        && self.opts.unseen_pass
                        && self.map.is_some_and(|m| self.crosses_unseen(m, ray.org, ray.dir, hit.t)));
                out.unseen = guessed as u8 as f32;
            }
            if reshaded {
                // Seen directly, it is still the room: all its light goes to its class's pass.
                if SPLIT && depth == 0 {
                    route = Route::Direct(if s.class == PrimClass::Support {
                        LightPass::Support
                    } else {
                        LightPass::Environment
                    });
                    room_first = true;
                }
                s.class = PrimClass::Synthetic;
            }
            let wo = -ray.dir;
            if depth == 0 {
                out.depth = hit.t * ray.dir.length();
                out.normal = s.ns;
                out.alpha = (self.scene.meshes[s.mesh as usize].class == PrimClass::Synthetic) as u8 as f32;
            }
            match s.class {
                PrimClass::Environment | PrimClass::Captured => {
                    let (le, w) = match prev {
                        Prev::Camera => {
                            let le = match (self.map, self.opts.lighting) {
                                (Some(m), Lighting::LightDepth) => self.m_of(m, &s),
                                (_, Lighting::LightDepth | Lighting::Directional | Lighting::Full) => {
                                    self.captured(s.p, s.view.as_ref(), ray.dir, true)
                                }
                            };
                            out.plate = le;
                            out.albedo = Vec3::ZERO;
                            (le, 1.0)
                        }
                        Prev::Scatter { delta: true, .. } => (self.captured(s.p, s.view.as_ref(), ray.dir, false), 1.0),
                        Prev::Scatter { p, pdf, delta: false } => {
                            let (le, lp) = self.map_light_at(p, s.p, s.view.as_ref(), ray.dir);
                            (le, mis(pdf, lp))
                        }
                        // Support to environment: that light is already in M.
                        Prev::Support { .. } => break,
                    };
                    let vertex = depth.saturating_sub(1);
                    self.gather::<SPLIT>(&mut l, split, pass_for(route, vertex), beta * le * w, vertex, false, c);
                    break;
                }
                PrimClass::Support => {
                    let w = match prev {
                        Prev::Camera => 1.0,
                        // Without the map's support pixels told apart (directional lights: the
                        // directional mode, or a map without depth), the light sample in this
                        // direction is a light at infinity behind this support surface, which
                        // blocks shadow rays from the synthetic point: light sampling never brings
                        // this light, so the BSDF ray takes it whole.
                        Prev::Scatter { delta: false, .. } if self.surfaces.is_none() => 1.0,
                        Prev::Scatter { p, pdf, delta } => {
                            if delta {
                                1.0
                            } else {
                                mis(pdf, self.map_light_at(p, s.p, s.view.as_ref(), ray.dir).1)
                            }
                        }
                        // Support to support: that light is already in M.
                        Prev::Support { .. } => break,
                    };
                    let (lo, shadow, rho, m) = self.support(&s, wo, depth, sampler, c);
                    if depth == 0 {
                        out.shadow = shadow;
                        out.plate = m;
                        out.albedo = rho;
                    }
                    // Met by a scattered ray, the support point's own light is the map's light
                    // there, gathered by the previous vertex as the map's lights are.
                    let pass = if depth == 0 { LightPass::Support } else { pass_for(route, depth - 1) };
                    self.gather::<SPLIT>(&mut l, split, pass, beta * lo * w, depth, true, c);
                    if SPLIT && depth == 0 {
                        route = Route::Support;
                    }
                    if depth >= max_bounces || !self.has_synthetic || rho == Vec3::ZERO {
                        break;
                    }
                    sampler.set_dimension(2 + depth * DIMS_PER_VERTEX + 4);
                    let n = s.ng;
                    // The bounce's cones are drawn from the ray's own origin, so that they hold
                    // every direction in which the ray can meet a synthetic object.
                    let org = offset_origin(s.p, n, s.p_err);
                    let e = self.support_emitters(&s, n, org, rho, sampler, c);
                    self.gather::<SPLIT>(&mut l, split, pass_for(route, depth), beta * e, depth, false, c);
                    // The sphere pick takes pair 3, which support vertices leave unused (pair 7 is
                    // where the previous vertex drew its Russian roulette: reusing it would tie
                    // the pick to the path's survival).
                    let pick_dim = 2 + depth * DIMS_PER_VERTEX + 3;
                    let Some((wi, pdf, weight)) = self.support_bounce(org, n, sampler, pick_dim) else { break };
                    beta *= rho * weight;
                    diffuse_seen = true;
                    prev = Prev::Support { p: s.p, pdf };
                    ray = Ray::new(org, wi);
                }
                PrimClass::Synthetic => {
                    if depth == 0 && !full {
                        // For a reshaded room point the plate stays what the capture holds there,
                        // so that plate + delta is still the beauty.
                        out.plate = match (reshaded, self.map) {
                            (true, Some(m)) => captured_m(m, s.p, s.view.as_ref()),
                            _ => self.plate(&ray, behind),
                        };
                    }
                    let emitted =
                        self.emission.get(s.material as usize).copied().flatten().filter(|&(_, two_sided)| {
                            // One-sided emitters shine from their front, the side of the unflipped normal.
                            two_sided || hit.ng.dot(wo) > 0.0
                        });
                    if let Some((le, _)) = emitted {
                        let w = match prev {
                            Prev::Camera => 1.0,
                            Prev::Scatter { p, pdf, delta } => {
                                let lp = (1.0 - self.map_select)
                                    * self.tri_lights.pdf(s.mesh, s.prim, p, s.p, ray.dir.normalize_or_zero());
                                if delta { 1.0 } else { mis(pdf, lp) }
                            }
                            Prev::Support { p, pdf } => {
                                mis(pdf, self.tri_lights.pdf(s.mesh, s.prim, p, s.p, ray.dir.normalize_or_zero()))
                            }
                        };
                        let pass = match depth {
                            0 if !room_first => LightPass::Emission,
                            _ => pass_for(route, depth.saturating_sub(1)),
                        };
                        self.gather::<SPLIT>(&mut l, split, pass, beta * le * w, depth.saturating_sub(1), false, c);
                    }
                    let mut bsdf = match self.opts.caustic_alpha {
                        Some(alpha) if diffuse_seen => self.bsdfs[s.material as usize].regularized(alpha),
                        _ => self.bsdfs[s.material as usize],
                    };
                    if let Some(t) = self.albedo_textures[s.material as usize] {
                        bsdf = bsdf.textured(t.sample(self.texcoords(&hit)));
                    }
                    if depth == 0 {
                        out.albedo = bsdf.albedo();
                    }
                    if depth >= max_bounces {
                        break;
                    }
                    let frame = Frame::from_normal(s.ns);
                    let wo_l = frame.to_local(wo);
                    // The light sample and the BSDF sample are drawn before the shadow ray is
                    // traced: the two are independent, and the CPU overlaps their arithmetic only
                    // when no opaque ray query sits between them.
                    let shadow = if bsdf.is_delta() { None } else { self.nee_sample(&s, &frame, wo_l, &bsdf, sampler) };
                    // Only a two-lobe model needs the lobe choice; the others skip its hash.
                    let uc = if bsdf.uses_lobe_choice() {
                        sampler.next_1d()
                    } else {
                        sampler.skip();
                        0.0
                    };
                    let sampled = bsdf.sample(wo_l, uc, sampler.next_2d());
                    if let Some((shadow_ray, d)) = shadow {
                        c.shadow_rays += 1;
                        if !self.engine.occluded(&shadow_ray, s.class) {
                            let pass = if depth == 0 && !room_first {
                                let lobe =
                                    Lobe::of(bsdf.is_lambertian(), bsdf.is_transmissive(), wo, shadow_ray.dir, s.ng);
                                pass_for(Route::Scattered(lobe), 0)
                            } else {
                                pass_for(route, depth)
                            };
                            self.gather::<SPLIT>(&mut l, split, pass, beta * d, depth, false, c);
                        }
                    }
                    let Some(bs) = sampled else { break };
                    // bs.wi is unit and the frame orthonormal: wi is unit to rounding.
                    let wi = frame.to_world(bs.wi);
                    let below = wi.dot(s.ng) < 0.0;
                    if !wi.is_finite() || wi == Vec3::ZERO || (!bsdf.is_transmissive() && below) {
                        break;
                    }
                    if SPLIT && depth == 0 && !room_first {
                        route = Route::Scattered(Lobe::of(bsdf.is_lambertian(), bsdf.is_transmissive(), wo, wi, s.ng));
                    }
                    beta *= bs.weight;
                    diffuse_seen |= !bs.delta;
                    prev = Prev::Scatter { p: s.p, pdf: bs.pdf, delta: bs.delta };
                    ray = Ray::new(offset_origin(s.p, if below { -s.ng } else { s.ng }, s.p_err), wi);
                }
            }
            depth += 1;
            if depth >= self.opts.rr_depth {
                let q = beta.max_element().clamp(0.05, 0.95);
                sampler.set_dimension(2 + depth * DIMS_PER_VERTEX + 7);
                if sampler.next_1d() >= q {
                    break;
                }
                beta /= q;
            }
            if !beta.is_finite() || beta == Vec3::ZERO {
                break;
            }
        }
        out.radiance = l;
        if !out.plate.is_finite() {
            out.plate = Vec3::ZERO;
        }
        out
    }
}

#[cfg(test)]
mod tests {
    use super::environment::surface_m;
    use super::*;

    /// The power heuristic, also where the pdfs' squares overflow (the weight of a huge pdf
    /// against a small one was 0 instead of 1).
    #[test]
    fn mis_weights_hold_beyond_the_squares_range() {
        assert_eq!(mis(1.0, 1.0), 0.5);
        assert_eq!(mis(3.0, 4.0), 9.0 / 25.0);
        assert_eq!(mis(2.0, 0.0), 1.0);
        assert_eq!(mis(0.0, 0.0), 1.0);
        assert_eq!(mis(0.0, 2.0), 0.0);
        assert_eq!(mis(1e30, 1.0), 1.0);
        assert!(mis(1.0, 1e30) < 1e-30);
        assert_eq!(mis(1e30, 1e30), 0.5);
        assert!((mis(3e30, 4e30) - 9.0 / 25.0).abs() < 1e-6);
        assert_eq!(mis(f32::INFINITY, 1.0), 1.0);
        assert_eq!(mis(1.0, f32::INFINITY), 0.0);
        assert_eq!(mis(f32::INFINITY, f32::INFINITY), 0.5);
        for (a, b) in [(f32::NAN, 1.0), (1.0, f32::NAN), (f32::NAN, f32::NAN), (f32::NAN, f32::INFINITY)] {
            let w = mis(a, b);
            assert!((0.0..=1.0).contains(&w), "mis({a}, {b}) = {w}");
        }
        // Complementary weights sum to one, across the range.
        for (a, b) in [(1e-20f32, 3e-20f32), (0.5, 7.0), (2e19, 5e19), (1e38, 2e37)] {
            assert!((mis(a, b) + mis(b, a) - 1.0).abs() < 1e-6, "{a}, {b}");
        }
    }

    /// An escaped BSDF ray pairs with light sampling as NEE draws: the pixel it finds has pdf 0
    /// when it lies on a support mesh (NEE never draws those, so the BSDF ray must take that
    /// light whole) and otherwise the map's pdf of it. A shadow catcher: a support floor and a
    /// ball beyond its edge, no walls, so rays from the ball escape downward in directions the
    /// map origin sees as floor.
    #[test]
    fn escaped_rays_pair_with_light_sampling_as_nee_draws() {
        let toml = r#"
[materials.grey]
type = "diffuse"
albedo = 0.5

[[mesh]]
name = "floor"
class = "support"
material = "grey"
shape = "quad"
corners = [[-2.0, -2.0, 0.0], [2.0, -2.0, 0.0], [2.0, 2.0, 0.0], [-2.0, 2.0, 0.0]]

[[mesh]]
name = "ball"
class = "synthetic"
material = "grey"
shape = "sphere"
center = [3.0, 0.0, 0.5]
radius = 0.2

[[camera]]
type = "perspective"
position = [0.0, -5.0, 1.0]
look_at = [0.0, 0.0, 0.5]
up = [0.0, 0.0, 1.0]
fov = 40.0
"#;
        let scene = Scene::from_toml_str(toml, std::path::Path::new("inline.toml")).unwrap();
        let origin = Vec3::new(0.0, 0.0, 1.0);
        let (w, h) = (64usize, 32usize);
        let (mut radiance, mut depth) = (Vec::new(), Vec::new());
        for y in 0..h {
            for x in 0..w {
                let d = crate::map::equirect::uv_to_dir(crate::map::equirect::pixel_center_uv(x, y, w, h));
                // The floor where the origin sees it (bright), the sky beyond (dim, at infinity).
                let t = if d.z < 0.0 { -origin.z / d.z } else { f32::INFINITY };
                let q = origin + d * t;
                let on_floor = t.is_finite() && q.x.abs() < 2.0 && q.y.abs() < 2.0;
                radiance.push(Vec3::splat(if on_floor { 2.0 } else { 0.3 }));
                depth.push(if on_floor { t } else { f32::INFINITY });
            }
        }
        let map = LightDepthMap::from_pixels(w, h, radiance, Some(depth), crate::map::MapTransform::at(origin), None)
            .unwrap();
        let engine = crate::accel::EmbreeEngine::new(&scene.engine_inputs(scene.settings.lighting)).unwrap();
        let it = Integrator::new(&engine, &scene, Some(&map), Options::default());
        let p = Vec3::new(3.0, 0.0, 0.28); // the ball's underside
        let (mut on_support, mut elsewhere) = (0, 0);
        for i in 0..2000 {
            // Directions over the lower hemisphere and a little above the horizon.
            let (a, b) = (i as f32 * 0.618_034 % 1.0, (i as f32 + 0.5) / 2000.0);
            let (sp, cp) = (a * std::f32::consts::TAU).sin_cos();
            let z = 0.2 - 1.2 * b;
            let r = (1.0 - z * z).max(0.0).sqrt();
            let dir = Vec3::new(r * cp, r * sp, z);
            let (lp, (x, y)) = map.pdf_dir_pixel(p, dir);
            let (le, pdf) = it.escaped_map_light(&map, p, dir);
            assert_eq!(le, map.pixel_radiance(x, y));
            if it.texel_on_support(x as u32, y as u32) {
                assert!(lp > 0.0, "the map alone would draw pixel ({x}, {y})");
                assert_eq!(pdf, 0.0, "pixel ({x}, {y}) lies on the floor, which NEE never draws, yet pdf {pdf}");
                on_support += 1;
            } else if lp > 0.0 {
                assert_eq!(pdf, it.map_select * lp, "pixel ({x}, {y})");
                elsewhere += 1;
            }
        }
        assert!(
            on_support > 200 && elsewhere > 200,
            "{on_support} directions onto floor pixels, {elsewhere} elsewhere"
        );
    }

    /// The one-surface fast path of [`MapSurfaces::showing`] gives [`surface_m`] exactly what
    /// the four-pixel evaluation gives (the same surfaces with no footprint marked uniform), for
    /// normals that match the pixels', that are near the 30° limit and that match none.
    #[test]
    fn surface_m_fast_path_equals_the_general_one() {
        let (w, h) = (9usize, 6usize);
        let surfaces = crate::method::map_surfaces::random_surfaces(w, h, 0x5851_f42d_4c95_7f2d);
        let general = surfaces.without_uniform();
        let radiance: Vec<Vec3> =
            (0..w * h).map(|i| Vec3::new(i as f32 * 0.37 % 1.0, (i * i) as f32 % 3.0, 0.5)).collect();
        let map = LightDepthMap::from_pixels(w, h, radiance, Some(vec![2.0; w * h]), Default::default(), None).unwrap();
        let mut rng = 0x2545_f491_4f6c_dd1du64;
        let mut next = || {
            rng = crate::core::hash::mix64(rng.wrapping_add(0x9e37_79b9_7f4a_7c15));
            (rng >> 40) as f32 / (1u64 << 24) as f32
        };
        let normals =
            [Vec3::Z, Vec3::new(0.6, 0.0, 0.8), Vec3::X, Vec3::new(0.0, 0.48, 0.877).normalize(), Vec3::NEG_Z];
        let (mut some, mut none, mut uniform) = (0, 0, 0);
        for _ in 0..4000 {
            let d = crate::map::equirect::uv_to_dir(glam::Vec2::new(next(), next()));
            let v = map.view_point(d * 2.0);
            let t = map.bilinear_taps(&v);
            uniform += surfaces.uniform_footprint(t[0].0 as u32, t[0].1 as u32) as u32;
            for n in normals {
                let (fast, slow) = (surface_m(&map, &surfaces, &v, n), surface_m(&map, &general, &v, n));
                assert_eq!(
                    fast.map(|c| c.to_array().map(f32::to_bits)),
                    slow.map(|c| c.to_array().map(f32::to_bits)),
                    "at {d}, normal {n}"
                );
                if fast.is_some() { some += 1 } else { none += 1 }
            }
        }
        assert!(
            some > 1000 && none > 1000 && uniform > 200,
            "{some} lookups with a value, {none} without, {uniform} points on uniform footprints"
        );
    }
}
