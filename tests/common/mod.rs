//! Shared helpers for the render tests: build a scene from TOML text, a map from pixels, and
//! render it on a chosen backend and thread count.
#![allow(dead_code)]

pub mod hard_cases;

use std::path::Path;

use glam::Vec3;
use lightdepth::accel::{self, AccelKind, RayEngine};
use lightdepth::core::visibility::PrimClass;
use lightdepth::image::film::{Film, PixelMean, Region};
use lightdepth::image::filter::FilterSampler;
use lightdepth::map::{LightDepthMap, MapTransform};
use lightdepth::method::integrator::{Counters, Integrator, Options, RoomTables};
use lightdepth::render::{RenderRequest, render_from};
use lightdepth::scene::camera::Camera;
use lightdepth::scene::{Lighting, Scene};

/// A grey room [-2, 2]² × [0, 3]: a support floor (material `grey`, albedo 0.5) and an inward
/// environment box whose floor lies 1 mm below it.
pub const GREY_ROOM: &str = r#"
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
name = "room"
class = "environment"
material = "grey"
shape = "box"
min = [-2.0, -2.0, -0.001]
max = [2.0, 2.0, 3.0]
inward = true
"#;

pub fn scene(toml: &str) -> Scene {
    Scene::from_toml_str(toml, Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/inline.toml").as_path())
        .unwrap_or_else(|e| panic!("test scene does not parse: {e}"))
}

/// A map of `w × h` pixels from a function of the pixel's light-space direction, with depth.
pub fn map_from_fn(w: usize, h: usize, origin: Vec3, mut f: impl FnMut(Vec3) -> (Vec3, f32)) -> LightDepthMap {
    let mut rad = Vec::with_capacity(w * h);
    let mut depth = Vec::with_capacity(w * h);
    for y in 0..h {
        for x in 0..w {
            let uv = lightdepth::map::equirect::pixel_center_uv(x, y, w, h);
            let d = lightdepth::map::equirect::uv_to_dir(uv);
            let (c, z) = f(d);
            rad.push(c);
            depth.push(z);
        }
    }
    LightDepthMap::from_pixels(w, h, rad, Some(depth), MapTransform::at(origin), None).expect("valid test map")
}

pub struct Setup {
    pub accel: AccelKind,
    pub threads: usize,
    pub spp: u32,
    pub size: (u32, u32),
    pub region: Option<Region>,
    pub opts: Options,
    pub seed: u64,
    pub sampler: lightdepth::shading::sampler::SamplerKind,
    /// Pixel filter; `None` is the default Gaussian of radius 1.5.
    pub filter: Option<FilterSampler>,
    pub passes: lightdepth::scene::Passes,
    pub adaptive: Option<lightdepth::scene::AdaptiveSampling>,
    /// Go on from this film (a resumed render); `None` starts afresh.
    pub start: Option<lightdepth::render::Start>,
    /// Count the samples per mesh for the ID mattes.
    pub cryptomatte: bool,
    /// Split the light by light pass (the film's `lights`).
    pub light_passes: bool,
}

impl Default for Setup {
    fn default() -> Setup {
        Setup {
            accel: AccelKind::Embree,
            threads: 2,
            spp: 16,
            size: (48, 32),
            region: None,
            opts: Options::default(),
            seed: 1,
            sampler: lightdepth::shading::sampler::SamplerKind::Sobol,
            filter: None,
            passes: lightdepth::scene::Passes::All,
            adaptive: None,
            start: None,
            cryptomatte: false,
            light_passes: false,
        }
    }
}

pub struct Rendered {
    pub film: Film,
    pub counters: Counters,
    /// Each pixel's ray queries (what a resumed render starts from with the film).
    pub rays: Vec<u32>,
}

impl Rendered {
    pub fn means(&self) -> Vec<PixelMean> {
        self.film.means()
    }
}

/// A render of the helpers below, for whichever engine [`accel::with_engine`] builds.
struct Job<'a> {
    scene: &'a Scene,
    map: Option<&'a LightDepthMap>,
    s: &'a Setup,
    camera: &'a Camera,
    filter: FilterSampler,
}

impl accel::EngineFn<Rendered> for Job<'_> {
    fn call<E: RayEngine>(self, engine: &E) -> Rendered {
        run(engine, self.scene, self.map, self.s, self.camera, self.filter)
    }
}

fn run<E: RayEngine>(
    engine: &E,
    scene: &Scene,
    map: Option<&LightDepthMap>,
    s: &Setup,
    camera: &Camera,
    filter: FilterSampler,
) -> Rendered {
    let integrator = Integrator::new(engine, scene, map, s.opts);
    let (w, h) = s.size;
    let req = RenderRequest {
        camera,
        width: w,
        height: h,
        region: s.region.unwrap_or(Region::full(w, h)),
        spp: s.spp,
        seed: s.seed,
        sampler: s.sampler,
        passes: s.passes,
        adaptive: s.adaptive,
        filter,
        time_limit: None,
        interrupt: None,
        progress: false,
        cryptomatte: s.cryptomatte,
        light_passes: s.light_passes,
    };
    let out = render_from(&integrator, &req, s.start.clone());
    Rendered { film: out.film, counters: out.counters, rays: out.rays }
}

/// Render `scene` lit by `map` (directional mode: pass a directional map) with setup `s`.
pub fn render_scene(scene: &Scene, map: Option<&LightDepthMap>, s: &Setup) -> Rendered {
    let camera = &scene.camera(None).expect("test scene has a camera").camera;
    render_with_camera(scene, map, s, camera, s.filter.clone().unwrap_or_else(|| FilterSampler::gaussian(1.5)))
}

/// [`render_scene`] through `camera` with pixel filter `filter`.
pub fn render_with_camera(
    scene: &Scene,
    map: Option<&LightDepthMap>,
    s: &Setup,
    camera: &Camera,
    filter: FilterSampler,
) -> Rendered {
    let inputs = scene.engine_inputs(s.opts.lighting);
    let pool = accel::thread_pool(s.threads).expect("thread pool");
    let job = Job { scene, map, s, camera, filter };
    pool.install(|| accel::with_engine(s.accel, &inputs, job)).expect("engine build")
}

/// Every pass of every pixel is finite.
pub fn assert_all_finite(r: &Rendered, what: &str) {
    for (i, p) in r.means().iter().enumerate() {
        let ok = p.radiance.is_finite()
            && p.alpha.is_finite()
            && p.depth.is_finite()
            && p.normal.is_finite()
            && p.albedo.is_finite()
            && p.shadow.is_finite()
            && p.plate.is_finite();
        assert!(ok, "{what}: pixel {i} has a non-finite pass: {p:?}");
    }
    for (i, (l, p)) in r.film.lights.iter().zip(&r.film.pixels).enumerate() {
        let m = l.mean(p.samples);
        assert!(m.0.iter().all(|v| v.is_finite()), "{what}: pixel {i} has a non-finite light pass: {m:?}");
    }
    assert_eq!(r.counters.non_finite, 0, "{what}: non-finite contributions were produced (and dropped)");
}

/// Capture the light-depth map of `scene` without its synthetic meshes, as `lightdepth capture
/// --without-synthetic` does: a full-mode equirect render at `at` (box filter, light space = world
/// axes), radial depth per pixel, misses infinitely far.
pub fn capture_map(scene: &Scene, at: Vec3, size: (u32, u32), spp: u32, seed: u64) -> LightDepthMap {
    let mut room = scene.clone();
    room.meshes.retain(|m| m.class != PrimClass::Synthetic);
    let mut opts = Options { lighting: Lighting::Full, ..Options::default() };
    opts.max_bounces = room.settings.max_bounces;
    opts.rr_depth = room.settings.rr_depth;
    let s = Setup { spp, size, opts, seed, ..Setup::default() };
    let camera = Camera::Equirect { position: at, orientation: glam::Quat::IDENTITY, stereo: None };
    let r = render_with_camera(&room, None, &s, &camera, FilterSampler::box_filter());
    let means = r.means();
    let radiance: Vec<Vec3> = means.iter().map(|p| p.radiance).collect();
    let depth: Vec<f32> = means
        .iter()
        .map(|p| if p.depth < lightdepth::image::film::MISS_DEPTH { p.depth } else { f32::INFINITY })
        .collect();
    LightDepthMap::from_pixels(size.0 as usize, size.1 as usize, radiance, Some(depth), MapTransform::at(at), None)
        .expect("captured map is valid")
}

/// Append to `scene` the map's depth surface where no mesh is modelled, as `lightdepth render`
/// does: the room's tables through an engine of the room alone, then the surface
/// ([`RoomTables::add_depth_surface`]). The surface's triangle count (0: nothing added).
pub fn add_depth_surface(scene: &mut Scene, map: &LightDepthMap) -> usize {
    struct Tables<'a> {
        scene: &'a Scene,
        map: &'a LightDepthMap,
    }
    impl accel::EngineFn<RoomTables> for Tables<'_> {
        fn call<E: RayEngine>(self, engine: &E) -> RoomTables {
            Integrator::new(engine, self.scene, Some(self.map), Options::default()).room_tables()
        }
    }
    let mut tables = {
        let inputs = scene.room_inputs(Lighting::LightDepth);
        accel::with_engine(AccelKind::Embree, &inputs, Tables { scene, map }).expect("engine build")
    };
    match tables.add_depth_surface(Some(map), Lighting::LightDepth) {
        Some(d) => {
            scene.meshes.push(d.to_mesh());
            d.indices.len()
        }
        None => 0,
    }
}

/// The seeds a test renders with: `default`, or those `LIGHTDEPTH_SEEDS` lists, comma-separated
/// (to re-measure a test's bounds over several seeds).
pub fn seeds(default: &[u64]) -> Vec<u64> {
    std::env::var("LIGHTDEPTH_SEEDS")
        .map(|s| s.split(',').map(|x| x.trim().parse().expect("LIGHTDEPTH_SEEDS: seeds, comma-separated")).collect())
        .unwrap_or_else(|_| default.to_vec())
}
