//! The Embree backend: a safe RAII wrapper over `libembree3` (Embree 3, Debian 12) or
//! `libembree4` (Embree 4), whichever `build.rs` found or `LIGHTDEPTH_EMBREE=3|4` chose
//! (bindings generated from `ffi/embree.h`; Embree 4 builds have `cfg(embree4)`).
//!
//! Every `unsafe` block of the crate lives in this module and its two version modules: `v3` (Embree
//! 3's `RTCIntersectContext`) and `v4` (Embree 4's `RTCRayQueryContext` with
//! `RTCIntersectArguments` / `RTCOccludedArguments`), which is compiled decides the build. Only
//! the query calls and the occlusion filter's placement differ between them; everything here is
//! shared. A `Device` owns the Embree device,
//! turns its error callback into [`AccelError`]s and counts the bytes Embree allocates; an
//! [`EmbreeEngine`] owns a committed scene with one triangle geometry per input mesh (geometry id
//! = mesh index) plus the padded vertex and index copies Embree reads from. Occlusion applies the
//! visibility table either with an occlusion filter callback (the class of each geometry rides in
//! its user pointer, the ray's origin class in an extended query context) or with
//! geometry masks — [`OcclusionMode`] picks one at build time; both give the same answers.
//! Every geometry's mask is `1 << class` in both modes, so closest-hit queries can leave classes
//! out with a ray mask ([`RayEngine::intersect_among`]; the plate behind synthetic objects).
//! For a shot whose meshes move the scene is Embree's two-level one, and
//! [`EmbreeEngine::repose`] rewrites the moving meshes' vertices and rebuilds their trees only.

#![allow(unsafe_code)]

use std::ffi::{CStr, CString, c_char, c_void};
use std::sync::Mutex;
use std::sync::atomic::{AtomicIsize, AtomicU32, Ordering};
use std::time::Instant;

use glam::Vec3;

use super::{ALL_CLASSES, AccelError, BuildStats, MeshInput, PreparedMesh, RayEngine, prepare, ray_is_valid};
use crate::core::ray::{Hit, Ray};
use crate::core::visibility::{PrimClass, blocking_mask, blocks};

/// The generated bindings. Only this module sees them.
#[allow(non_camel_case_types, non_snake_case, non_upper_case_globals, dead_code, unsafe_op_in_unsafe_fn)]
#[allow(clippy::all)]
mod sys {
    include!(concat!(env!("OUT_DIR"), "/embree_bindings.rs"));
}

/// The query calls of the Embree major version this build links.
#[cfg_attr(embree4, path = "v4.rs")]
#[cfg_attr(not(embree4), path = "v3.rs")]
mod api;

/// The Embree major version this build links (3 or 4).
pub const MAJOR: u32 = api::MAJOR;

/// `RTC_DEVICE_PROPERTY_VERSION` of the last device made (e.g. 40400), 0 before the first.
static RUNTIME_VERSION: AtomicU32 = AtomicU32::new(0);

/// An Embree version as `rtcGetDeviceProperty(RTC_DEVICE_PROPERTY_VERSION)` encodes it
/// (`major * 10000 + minor * 100 + patch`).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub struct EmbreeVersion(pub u32);

impl EmbreeVersion {
    pub fn major(self) -> u32 {
        self.0 / 10000
    }
}

impl std::fmt::Display for EmbreeVersion {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(f, "{}.{}.{}", self.0 / 10000, self.0 / 100 % 100, self.0 % 100)
    }
}

/// The version of the Embree library this process runs with, as the library itself reports it
/// (a device is made to ask it if no engine has been built yet).
pub fn runtime_version() -> Result<EmbreeVersion, AccelError> {
    let cached = RUNTIME_VERSION.load(Ordering::Relaxed);
    if cached != 0 {
        return Ok(EmbreeVersion(cached));
    }
    Device::new("verbose=0")?;
    Ok(EmbreeVersion(RUNTIME_VERSION.load(Ordering::Relaxed)))
}

/// The version of the Embree headers this build was compiled against.
pub fn header_version() -> EmbreeVersion {
    // SAFETY: returns a constant of the headers; no state is touched.
    EmbreeVersion(u32::try_from(unsafe { sys::ld_rtc_header_version() }).unwrap_or(0))
}

/// How a frame's notes name this engine: the Embree version that runs and the instruction-set
/// cap, `embree 4.4.0 (avx2)`.
pub fn engine_label() -> String {
    let version = runtime_version().map_or_else(|_| format!("{MAJOR}.?"), |v| v.to_string());
    let isa = EmbreeIsa::from_env().map_or("?", EmbreeIsa::name);
    format!("embree {version} ({isa})")
}

/// How a resume file names this engine: `embree 4 (avx2)` on Embree 4. Embree 3 keeps the name
/// every earlier file has, `embree (avx2)`, so that their renders go on; a file of one major
/// version is not continued with the other (their hit points may differ in the last bits).
pub fn resume_label(isa: Option<EmbreeIsa>) -> String {
    let isa = isa.map_or("?", EmbreeIsa::name);
    match MAJOR {
        3 => format!("embree ({isa})"),
        m => format!("embree {m} ({isa})"),
    }
}

/// What `lightdepth --version` says about the Embree it runs with.
pub fn version_report() -> String {
    let runtime = match runtime_version() {
        Ok(v) => v.to_string(),
        Err(e) => format!("unavailable ({e})"),
    };
    format!("Embree {runtime} (libembree{MAJOR}; compiled against the Embree {} headers)", header_version())
}

/// `RTC_INVALID_GEOMETRY_ID` (a cast macro bindgen cannot translate).
const RTC_INVALID_ID: u32 = u32::MAX;

/// How occlusion queries apply the visibility table.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum OcclusionMode {
    /// An occlusion filter callback on support and environment geometries rejects the hits that
    /// pass for the ray's origin class (read from the extended query context). Synthetic
    /// geometries always block and get no callback.
    #[default]
    Filter,
    /// Each geometry's mask is `1 << class`; a shadow ray's mask is
    /// [`blocking_mask`]`(origin)`, so passing geometries are never even tested. No callback.
    Mask,
}

/// Embree's BVH build quality (`RTCBuildQuality`).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum BuildQuality {
    Low,
    #[default]
    Medium,
    High,
}

/// The widest instruction set Embree's kernels may use (its device's `max_isa`); a CPU without
/// it gets the best it has below.
///
/// The default is AVX2. On an Intel Xeon with AVX-512, capping Embree at AVX2 made the default
/// frame 5% and the Mitsuba comparison's scene 4% faster (paired, BENCHMARKS.md); on an AMD
/// EPYC, forcing AVX2 was within noise of AVX-512. `LIGHTDEPTH_EMBREE_ISA`
/// overrides it ([`EmbreeIsa::from_env`]). Hit points may differ between Embree's kernels in
/// their last bits, so images rendered with different caps differ by noise; the same cap on the
/// same CPU renders the same image.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub enum EmbreeIsa {
    Sse2,
    Sse42,
    Avx,
    #[default]
    Avx2,
    Avx512,
}

impl EmbreeIsa {
    /// The environment variable that overrides the default.
    pub const ENV: &'static str = "LIGHTDEPTH_EMBREE_ISA";
    pub const ALL: [EmbreeIsa; 5] =
        [EmbreeIsa::Sse2, EmbreeIsa::Sse42, EmbreeIsa::Avx, EmbreeIsa::Avx2, EmbreeIsa::Avx512];

    /// Embree's name for it in a device configuration (Embree 3 ignores names it does not know,
    /// so these are checked against a literal list in the tests).
    pub fn name(self) -> &'static str {
        match self {
            EmbreeIsa::Sse2 => "sse2",
            EmbreeIsa::Sse42 => "sse4.2",
            EmbreeIsa::Avx => "avx",
            EmbreeIsa::Avx2 => "avx2",
            EmbreeIsa::Avx512 => "avx512",
        }
    }

    /// Parse one of `sse2`, `sse4.2`, `avx`, `avx2`, `avx512` (case-insensitive, surrounding
    /// whitespace ignored).
    pub fn parse(text: &str) -> Option<EmbreeIsa> {
        let t = text.trim().to_ascii_lowercase();
        Self::ALL.into_iter().find(|i| i.name() == t)
    }

    /// The cap `LIGHTDEPTH_EMBREE_ISA` asks for ([`Self::from_value`] of its value).
    pub fn from_env() -> Result<EmbreeIsa, AccelError> {
        Self::from_value(std::env::var_os(Self::ENV).as_deref())
    }

    /// The cap a value of `LIGHTDEPTH_EMBREE_ISA` asks for: the default when it is unset, empty or
    /// blank; an error naming the variable, the value and the accepted names when it holds
    /// anything else (also when it is not UTF-8).
    pub fn from_value(value: Option<&std::ffi::OsStr>) -> Result<EmbreeIsa, AccelError> {
        let Some(v) = value else { return Ok(EmbreeIsa::default()) };
        let text = v.to_string_lossy();
        if text.trim().is_empty() {
            return Ok(EmbreeIsa::default());
        }
        v.to_str().and_then(Self::parse).ok_or_else(|| AccelError::BadSetting {
            name: Self::ENV,
            value: text.into_owned(),
            expected: Self::ALL.map(EmbreeIsa::name).join(", "),
        })
    }
}

/// Build options of an [`EmbreeEngine`].
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default)]
pub struct EmbreeOptions {
    pub occlusion: OcclusionMode,
    pub quality: BuildQuality,
    /// The widest instruction set Embree may use; `None`: the one `LIGHTDEPTH_EMBREE_ISA`
    /// names, or the default ([`EmbreeIsa::from_env`]).
    pub max_isa: Option<EmbreeIsa>,
    /// Threads Embree may use for the build (`threads=N` in the device config); 0 = Embree's
    /// default (all cores).
    pub build_threads: usize,
    /// Answer [`RayEngine::intersect_among`] by stepping past the hits of other classes even
    /// where Embree honours ray masks: the path an Embree built without `EMBREE_RAY_MASK` takes
    /// (for tests).
    pub no_ray_masks: bool,
}

/// Errors the device's error callback reported, newest last. Embree may call the callback from
/// its own worker threads, hence the mutex.
#[derive(Default)]
struct ErrorSink {
    messages: Mutex<Vec<String>>,
}

impl ErrorSink {
    fn take(&self) -> Vec<String> {
        match self.messages.lock() {
            Ok(mut m) => std::mem::take(&mut *m),
            Err(poisoned) => std::mem::take(&mut *poisoned.into_inner()),
        }
    }
}

/// Bytes Embree has allocated through this device (current and peak), fed by the memory monitor.
#[derive(Default)]
struct MemoryCounter {
    current: AtomicIsize,
    peak: AtomicIsize,
}

/// Called by Embree on every error of the device.
unsafe extern "C" fn on_error(user: *mut c_void, code: sys::RTCError, message: *const c_char) {
    if user.is_null() {
        return;
    }
    // SAFETY: `user` is the `ErrorSink` registered in `Device::new`, boxed and kept alive by the
    // `Device` until after `rtcReleaseDevice`; `message` is null or a NUL-terminated string that
    // Embree keeps valid for the duration of the call.
    let (sink, text) = unsafe {
        let sink = &*(user as *const ErrorSink);
        let text =
            if message.is_null() { String::new() } else { CStr::from_ptr(message).to_string_lossy().into_owned() };
        (sink, text)
    };
    let entry = format!("{} ({})", text, error_name(code));
    match sink.messages.lock() {
        Ok(mut m) => m.push(entry),
        Err(poisoned) => poisoned.into_inner().push(entry),
    }
}

/// Called by Embree once per allocation (`bytes > 0`, before it, `post == false`) and once per
/// release or failed allocation (`bytes < 0`, after it, `post == true`).
unsafe extern "C" fn on_memory(user: *mut c_void, bytes: isize, _post: bool) -> bool {
    if user.is_null() {
        return true;
    }
    // SAFETY: `user` is the `MemoryCounter` registered in `Device::new`, boxed and kept alive by
    // the `Device` until after `rtcReleaseDevice`. Only atomics are touched.
    let counter = unsafe { &*(user as *const MemoryCounter) };
    let now = counter.current.fetch_add(bytes, Ordering::Relaxed) + bytes;
    counter.peak.fetch_max(now, Ordering::Relaxed);
    true
}

fn error_name(code: sys::RTCError) -> &'static str {
    match code {
        sys::RTC_ERROR_NONE => "RTC_ERROR_NONE",
        sys::RTC_ERROR_UNKNOWN => "RTC_ERROR_UNKNOWN",
        sys::RTC_ERROR_INVALID_ARGUMENT => "RTC_ERROR_INVALID_ARGUMENT",
        sys::RTC_ERROR_INVALID_OPERATION => "RTC_ERROR_INVALID_OPERATION",
        sys::RTC_ERROR_OUT_OF_MEMORY => "RTC_ERROR_OUT_OF_MEMORY",
        sys::RTC_ERROR_UNSUPPORTED_CPU => "RTC_ERROR_UNSUPPORTED_CPU",
        sys::RTC_ERROR_CANCELLED => "RTC_ERROR_CANCELLED",
        _ => "unknown Embree error code",
    }
}

/// An Embree device with its error sink and memory counter.
struct Device {
    raw: sys::RTCDevice,
    // Boxed so their addresses, handed to Embree as callback user pointers, never move. They are
    // dropped after `raw` is released (Drop runs before the fields are dropped).
    errors: Box<ErrorSink>,
    memory: Box<MemoryCounter>,
}

impl Device {
    fn new(config: &str) -> Result<Device, AccelError> {
        let c_config = CString::new(config).map_err(|_| AccelError::Device {
            config: config.to_string(),
            message: "the configuration string contains a NUL byte".into(),
        })?;
        // SAFETY: `c_config` is a valid NUL-terminated string that outlives the call.
        let raw = unsafe { sys::rtcNewDevice(c_config.as_ptr()) };
        if raw.is_null() {
            // SAFETY: rtcGetDeviceError accepts a null device and returns the error of the last
            // failed device creation on this thread.
            let code = unsafe { sys::rtcGetDeviceError(std::ptr::null_mut()) };
            return Err(AccelError::Device { config: config.to_string(), message: error_name(code).to_string() });
        }
        let errors = Box::new(ErrorSink::default());
        let memory = Box::new(MemoryCounter::default());
        // SAFETY: `raw` is a live device; the user pointers point into boxes owned by the Device
        // we return, which releases the device before dropping them.
        unsafe {
            sys::rtcSetDeviceErrorFunction(raw, Some(on_error), &*errors as *const ErrorSink as *mut c_void);
            sys::rtcSetDeviceMemoryMonitorFunction(
                raw,
                Some(on_memory),
                &*memory as *const MemoryCounter as *mut c_void,
            );
        }
        let device = Device { raw, errors, memory };
        device.check("creating the device")?;
        // SAFETY: `device.raw` is a live device; the query only reads a property.
        let version = unsafe { sys::rtcGetDeviceProperty(device.raw, sys::RTC_DEVICE_PROPERTY_VERSION) };
        RUNTIME_VERSION.store(u32::try_from(version).unwrap_or(0), Ordering::Relaxed);
        Ok(device)
    }

    /// Turn a pending device error (and whatever the callback reported) into an `AccelError`.
    fn check(&self, during: &str) -> Result<(), AccelError> {
        // SAFETY: `self.raw` is a live device. rtcGetDeviceError reads and clears its error code.
        let code = unsafe { sys::rtcGetDeviceError(self.raw) };
        let messages = self.errors.take();
        if code == sys::RTC_ERROR_NONE && messages.is_empty() {
            return Ok(());
        }
        let message = if messages.is_empty() { "no message".to_string() } else { messages.join("; ") };
        Err(AccelError::Embree { code: error_name(code), during: during.to_string(), message })
    }
}

impl Drop for Device {
    fn drop(&mut self) {
        // SAFETY: `self.raw` is a live device whose last reference we hold; every scene and
        // geometry made from it holds its own reference, so Embree frees it only when those are
        // gone too. The callback boxes outlive this call.
        unsafe { sys::rtcReleaseDevice(self.raw) };
    }
}

/// The shared buffers Embree reads a geometry from; they must live as long as the scene.
struct GeomData {
    /// xyz triples plus 16 bytes of padding: Embree may load 16 bytes from the last vertex.
    vertices: Vec<f32>,
    /// Every input triangle, flattened, so Embree's primID is the input triangle index (no
    /// lookup, no cache miss on hits). Skipped (degenerate or repeated) triangles name the
    /// vertex one past the last, `[n, n, n]`: Embree leaves a triangle with an index out of
    /// range out of its BVH, so it is never tested (the padding makes even a read of it safe).
    /// A collapsed `[i0, i0, i0]` would be in the tree as a point, and a two-level build
    /// asserts on a group of refs that are all one point (the poles of a UV sphere).
    indices: Vec<u32>,
}

/// Embree's name for `q`.
fn build_quality(q: BuildQuality) -> sys::RTCBuildQuality {
    match q {
        BuildQuality::Low => sys::RTC_BUILD_QUALITY_LOW,
        BuildQuality::Medium => sys::RTC_BUILD_QUALITY_MEDIUM,
        BuildQuality::High => sys::RTC_BUILD_QUALITY_HIGH,
    }
}

impl GeomData {
    /// The buffers of `mesh` with the triangles `prep` keeps; `None` when it keeps none.
    fn of(mesh: &MeshInput, prep: &PreparedMesh) -> Option<GeomData> {
        if prep.kept.is_empty() {
            return None;
        }
        let mut vertices = Vec::with_capacity(mesh.positions.len() * 3 + 4);
        for p in mesh.positions {
            vertices.extend_from_slice(&[p.x, p.y, p.z]);
        }
        vertices.extend_from_slice(&[0.0; 4]);
        let mut indices = Vec::with_capacity(mesh.indices.len() * 3);
        let mut kept = prep.kept.iter().peekable();
        for (t, tri) in mesh.indices.iter().enumerate() {
            if kept.peek() == Some(&&(t as u32)) {
                kept.next();
                indices.extend_from_slice(tri);
            } else {
                indices.extend_from_slice(&[mesh.positions.len() as u32; 3]);
            }
        }
        Some(GeomData { vertices, indices })
    }
}

/// Does the visibility table let a shadow ray leaving a point of class `origin` (as an integer)
/// pass the geometry whose user pointer is `geometry_user`? The occlusion filters of `v3` and
/// `v4` reject a hit when it does.
#[inline]
fn passes(origin: u32, geometry_user: *mut c_void) -> bool {
    let origin = PrimClass::from_u32(origin).unwrap_or(PrimClass::Support);
    // The user pointer holds the geometry's class as an integer; it is never dereferenced.
    let hit_class = PrimClass::from_u32(geometry_user as usize as u32).unwrap_or(PrimClass::Synthetic);
    !blocks(origin, hit_class)
}

/// The device configuration string for `options` (the cap read from the environment when
/// `options.max_isa` is `None`).
fn device_config(options: &EmbreeOptions) -> Result<String, AccelError> {
    let isa = match options.max_isa {
        Some(isa) => isa,
        None => EmbreeIsa::from_env()?,
    };
    let mut config = format!("verbose=0,max_isa={}", isa.name());
    if options.build_threads > 0 {
        config.push_str(&format!(",threads={}", options.build_threads));
    }
    Ok(config)
}

/// Closest-hit and occlusion queries over one committed Embree scene.
pub struct EmbreeEngine {
    scene: sys::RTCScene,
    /// What every query passes to Embree besides the ray (a context, or Embree 4's arguments).
    queries: api::Queries,
    geoms: Vec<Option<GeomData>>,
    /// `1 << class` of each geometry id (0 for an empty mesh).
    class_bits: Vec<u32>,
    /// Does this Embree build honour ray masks (`EMBREE_RAY_MASK`)? Then every geometry's mask
    /// is `1 << class` and [`RayEngine::intersect_among`] is one query with a ray mask;
    /// otherwise it steps past the hits of other classes.
    ray_masks: bool,
    /// Does the device trace 16-ray packets natively (AVX-512 kernels)? Otherwise coherent
    /// batches go as 8-ray packets: under the AVX2 cap Embree split a 16-ray packet into 8-ray
    /// ones and asserted on an invalid ray in a lane the valid mask had switched off.
    packet16: bool,
    mode: OcclusionMode,
    stats: BuildStats,
    options: EmbreeOptions,
    /// The ids of the meshes [`EmbreeEngine::repose`] moves; empty for a still engine.
    moving: Vec<usize>,
    // Declared last: dropped after the scene is released (see Drop).
    device: Device,
}

// SAFETY: after commit the scene changes only in `repose`, which takes `&mut self`, so while it
// is shared it is immutable; Embree documents rtcIntersect1/rtcOccluded1 on a
// committed scene as thread-safe when each call has its own context and ray, which every query
// here makes on its stack. The owned buffers are only read.
unsafe impl Send for EmbreeEngine {}
// SAFETY: see `Send`; `&EmbreeEngine` only allows those thread-safe queries.
unsafe impl Sync for EmbreeEngine {}

impl EmbreeEngine {
    /// Build with the default options (filter-callback occlusion, medium quality, all cores,
    /// the instruction-set cap of `LIGHTDEPTH_EMBREE_ISA` or AVX2).
    pub fn new(meshes: &[MeshInput]) -> Result<EmbreeEngine, AccelError> {
        EmbreeEngine::with_options(meshes, EmbreeOptions::default())
    }

    /// Build with explicit options.
    pub fn with_options(meshes: &[MeshInput], options: EmbreeOptions) -> Result<EmbreeEngine, AccelError> {
        EmbreeEngine::for_shot(meshes, options, &[])
    }

    /// Build for a shot in which the meshes `moving` (ids into `meshes`) move between frames.
    /// With none, this is [`EmbreeEngine::with_options`]. Otherwise the scene is Embree's
    /// two-level one (scene build quality low, `RTC_SCENE_FLAG_DYNAMIC`): every mesh has a BVH of
    /// its own, built at `options.quality`, under a top-level BVH over their boxes, so that
    /// [`EmbreeEngine::repose`] rebuilds only the moving meshes' trees and the top one. The
    /// layout depends only on `moving`, so a frame rendered alone and the same frame reposed
    /// inside a range trace the same trees.
    pub fn for_shot(
        meshes: &[MeshInput],
        options: EmbreeOptions,
        moving: &[usize],
    ) -> Result<EmbreeEngine, AccelError> {
        let start = Instant::now();
        let prepared = prepare(meshes)?;
        let device = Device::new(&device_config(&options)?)?;

        // SAFETY: `device.raw` is a live device.
        let scene = unsafe { sys::rtcNewScene(device.raw) };
        if scene.is_null() {
            device.check("creating the scene")?;
            return Err(AccelError::Embree {
                code: "RTC_ERROR_UNKNOWN",
                during: "creating the scene".into(),
                message: "rtcNewScene returned null".into(),
            });
        }
        let quality = build_quality(options.quality);
        let two_level = !moving.is_empty();
        let (scene_quality, flags) = if two_level {
            (sys::RTC_BUILD_QUALITY_LOW, api::scene_flags(options.occlusion) | sys::RTC_SCENE_FLAG_DYNAMIC)
        } else {
            (quality, api::scene_flags(options.occlusion))
        };
        // SAFETY: `scene` is a live scene.
        unsafe {
            sys::rtcSetSceneBuildQuality(scene, scene_quality);
            sys::rtcSetSceneFlags(scene, flags);
        }
        // SAFETY: `device.raw` is a live device; the queries only read properties.
        let (masks_supported, packet16) = unsafe {
            (
                sys::rtcGetDeviceProperty(device.raw, sys::RTC_DEVICE_PROPERTY_RAY_MASK_SUPPORTED) != 0,
                sys::rtcGetDeviceProperty(device.raw, sys::RTC_DEVICE_PROPERTY_NATIVE_RAY16_SUPPORTED) != 0,
            )
        };
        if options.occlusion == OcclusionMode::Mask && !masks_supported {
            // SAFETY: `scene` is a live scene nothing else refers to.
            unsafe { sys::rtcReleaseScene(scene) };
            return Err(AccelError::Embree {
                code: "RTC_ERROR_UNSUPPORTED_FEATURE",
                during: "choosing the occlusion mode".into(),
                message: "this Embree build ignores ray masks (built without EMBREE_RAY_MASK), which the mask \
                          occlusion mode needs; the default filter mode works with any build"
                    .into(),
            });
        }
        // From here on the engine owns the scene, so an early return releases it.
        let mut engine = EmbreeEngine {
            scene,
            queries: api::Queries::new(options.occlusion),
            geoms: Vec::with_capacity(meshes.len()),
            class_bits: meshes.iter().map(|m| m.class.bit()).collect(),
            ray_masks: masks_supported && !options.no_ray_masks,
            packet16,
            mode: options.occlusion,
            stats: BuildStats::default(),
            options,
            moving: moving.to_vec(),
            device,
        };
        engine.device.check("creating the scene")?;

        for (id, (mesh, prep)) in meshes.iter().zip(&prepared.meshes).enumerate() {
            let data = GeomData::of(mesh, prep);
            if let Some(data) = &data {
                engine.attach(id as u32, mesh, data, two_level.then_some(quality))?;
            }
            engine.geoms.push(data);
        }

        // SAFETY: `engine.scene` is a live scene whose geometries' shared buffers are owned by
        // `engine.geoms` (heap allocations that do not move when the Vecs are moved).
        unsafe { sys::rtcCommitScene(engine.scene) };
        engine.device.check("committing the scene")?;

        engine.stats = BuildStats {
            triangles: prepared.triangles,
            degenerate_skipped: prepared.degenerate,
            duplicates_skipped: prepared.duplicates,
            build_seconds: start.elapsed().as_secs_f64(),
            bytes: engine.bytes(),
        };
        Ok(engine)
    }

    /// Bytes held now: Embree's allocations plus the geometry copies it reads.
    fn bytes(&self) -> usize {
        let own: usize = self.geoms.iter().flatten().map(|g| (g.vertices.capacity() + g.indices.capacity()) * 4).sum();
        self.device.memory.current.load(Ordering::Relaxed).max(0) as usize + own
    }

    /// Pose the moving meshes (those [`EmbreeEngine::for_shot`] named) as `meshes` holds them
    /// now; `meshes` is the build's list, the others unchanged. A mesh that keeps its vertex
    /// count and its kept triangles (rigid motion nearly always does) has its vertices
    /// rewritten in place; one whose kept triangles change (a sliver that rounds to zero area
    /// in one pose and not in the next) gets a new geometry under the same id. Either way only
    /// its own BVH is rebuilt, at the build quality, and the still meshes' trees are kept.
    /// Returns the seconds it took.
    pub fn repose(&mut self, meshes: &[MeshInput]) -> Result<f64, AccelError> {
        let start = Instant::now();
        let moved: Vec<MeshInput> = self.moving.iter().map(|&id| meshes[id]).collect();
        let prepared = prepare(&moved)?;
        let quality = build_quality(self.options.quality);
        for (k, &id) in self.moving.iter().enumerate() {
            let new = GeomData::of(&moved[k], &prepared.meshes[k]);
            let during = || format!("moving mesh '{}'", moved[k].name);
            match (self.geoms[id].as_mut(), new) {
                (Some(old), Some(new)) if old.indices == new.indices && old.vertices.len() == new.vertices.len() => {
                    old.vertices.copy_from_slice(&new.vertices);
                    // SAFETY: `self.scene` is a live scene and `id` one of its attached
                    // geometries (its mesh has triangles). No query runs while `&mut self` is
                    // held; the shared vertex buffer is the same allocation, the same length.
                    unsafe {
                        let geom = sys::rtcGetGeometry(self.scene, id as u32);
                        sys::rtcUpdateGeometryBuffer(geom, sys::RTC_BUFFER_TYPE_VERTEX, 0);
                        sys::rtcCommitGeometry(geom);
                    }
                }
                (old, new) => {
                    if old.is_some() {
                        // SAFETY: `id` is attached to the live scene; its buffers are freed
                        // only below, after the scene has let go of the geometry.
                        unsafe { sys::rtcDetachGeometry(self.scene, id as u32) };
                    }
                    if let Some(data) = &new {
                        self.attach(id as u32, &moved[k], data, Some(quality))?;
                    }
                    self.geoms[id] = new;
                }
            }
            self.device.check(&during())?;
        }
        // SAFETY: as in the build: the scene's shared buffers are owned by `self.geoms`.
        unsafe { sys::rtcCommitScene(self.scene) };
        self.device.check("committing the moved scene")?;
        self.stats.bytes = self.bytes();
        Ok(start.elapsed().as_secs_f64())
    }

    /// Create, fill, commit and attach the triangle geometry of mesh `id`; `quality`: its own
    /// BVH's build quality in a two-level scene.
    fn attach(
        &self,
        id: u32,
        mesh: &MeshInput,
        data: &GeomData,
        quality: Option<sys::RTCBuildQuality>,
    ) -> Result<(), AccelError> {
        let during = || format!("adding mesh '{}'", mesh.name);
        // SAFETY: `self.device.raw` is a live device.
        let geom = unsafe { sys::rtcNewGeometry(self.device.raw, sys::RTC_GEOMETRY_TYPE_TRIANGLE) };
        if geom.is_null() {
            self.device.check(&during())?;
            return Err(AccelError::Embree {
                code: "RTC_ERROR_UNKNOWN",
                during: during(),
                message: "rtcNewGeometry returned null".into(),
            });
        }
        let vertex_count = mesh.positions.len();
        let tri_count = data.indices.len() / 3;
        // SAFETY: `geom` is a live geometry. The shared buffers point into `data`'s Vecs, which the
        // caller stores in the engine for as long as the scene lives; the vertex buffer has 16
        // bytes of padding after the last vertex as Embree requires, and counts/strides match the
        // Vec lengths. The user pointer is an integer (the class), never dereferenced. The filter
        // filter is only called by Embree during the occlusion queries of this engine's scene.
        unsafe {
            sys::rtcSetSharedGeometryBuffer(
                geom,
                sys::RTC_BUFFER_TYPE_VERTEX,
                0,
                sys::RTC_FORMAT_FLOAT3,
                data.vertices.as_ptr() as *const c_void,
                0,
                12,
                vertex_count,
            );
            sys::rtcSetSharedGeometryBuffer(
                geom,
                sys::RTC_BUFFER_TYPE_INDEX,
                0,
                sys::RTC_FORMAT_UINT3,
                data.indices.as_ptr() as *const c_void,
                0,
                12,
                tri_count,
            );
            sys::rtcSetGeometryUserData(geom, mesh.class as u32 as usize as *mut c_void);
            // Closest-hit and filter-mode occlusion rays carry an all-ones mask, so the class
            // mask only ever narrows `intersect_among` and mask-mode shadow rays.
            sys::rtcSetGeometryMask(geom, mesh.class.bit());
            if self.mode == OcclusionMode::Filter && mesh.class != PrimClass::Synthetic {
                api::install_occlusion_filter(geom);
            }
            if let Some(q) = quality {
                sys::rtcSetGeometryBuildQuality(geom, q);
            }
            sys::rtcCommitGeometry(geom);
            sys::rtcAttachGeometryByID(self.scene, geom, id);
            // The scene holds its own reference now.
            sys::rtcReleaseGeometry(geom);
        }
        self.device.check(&during())
    }

    /// What the build produced.
    pub fn build_stats(&self) -> BuildStats {
        self.stats
    }

    /// How this engine applies the visibility table.
    pub fn occlusion_mode(&self) -> OcclusionMode {
        self.mode
    }

    /// Peak bytes Embree allocated through this engine's device (build scratch included).
    pub fn peak_embree_bytes(&self) -> usize {
        self.device.memory.peak.load(Ordering::Relaxed).max(0) as usize
    }

    #[inline]
    fn rtc_ray(ray: &Ray, mask: u32) -> sys::RTCRay {
        sys::RTCRay {
            org_x: ray.org.x,
            org_y: ray.org.y,
            org_z: ray.org.z,
            tnear: ray.tnear,
            dir_x: ray.dir.x,
            dir_y: ray.dir.y,
            dir_z: ray.dir.z,
            time: 0.0,
            tfar: ray.tfar,
            mask,
            id: 0,
            flags: 0,
        }
    }

    #[inline]
    fn empty_hit() -> sys::RTCHit {
        sys::RTCHit {
            geomID: RTC_INVALID_ID,
            primID: RTC_INVALID_ID,
            instID: [RTC_INVALID_ID; 1],
            ..Default::default()
        }
    }

    /// Benchmark hook: trace `rays` with bare `rtcIntersect1` calls (no hit conversion, no normal)
    /// and return (hits, sum of hit t), to measure the wrapper's overhead against.
    #[doc(hidden)]
    pub fn raw_intersect1_batch(&self, rays: &[Ray]) -> (usize, f64) {
        let mut hits = 0;
        let mut sum = 0.0;
        for ray in rays {
            if !ray_is_valid(ray) {
                continue;
            }
            let mut rh = sys::RTCRayHit { ray: Self::rtc_ray(ray, u32::MAX), hit: Self::empty_hit() };
            // SAFETY: committed scene and a 16-byte aligned RTCRayHit (the bindgen struct is
            // `align(16)`) on this stack frame.
            unsafe { self.queries.intersect1(self.scene, &mut rh) };
            if rh.hit.geomID != RTC_INVALID_ID {
                hits += 1;
                sum += rh.ray.tfar as f64;
            }
        }
        (hits, sum)
    }

    /// The hit an `RTCRayHit` holds after a closest-hit query, if any.
    #[inline]
    fn hit_of(rh: &sys::RTCRayHit) -> Option<Hit> {
        let h = &rh.hit;
        Self::hit_from(h.geomID, h.primID, rh.ray.tfar, h.u, h.v, Vec3::new(h.Ng_x, h.Ng_y, h.Ng_z))
    }

    /// A hit from Embree's result fields; `None` when no geometry was hit.
    #[inline]
    fn hit_from(geom_id: u32, prim_id: u32, t: f32, u: f32, v: f32, ng: Vec3) -> Option<Hit> {
        // Embree's Ng for triangles is (v1 - v0) × (v2 - v0), the project convention; it comes
        // from Embree's precomputed leaf data (already in cache), so it may differ from
        // `triangle_normal` by a few ulps of rounding.
        (geom_id != RTC_INVALID_ID).then_some(Hit { geom_id, prim_id, t, u, v, ng })
    }
}

/// The valid masks of 16- and 8-ray packets: Embree requires them aligned like the packets.
#[repr(C, align(64))]
struct Valid16([i32; 16]);
#[repr(C, align(32))]
struct Valid8([i32; 8]);

/// Trace `rays` as packets of `$w` lanes (`$packet` a bindgen `RTCRayHitN`, `$valid` its valid
/// mask type, `$call` the matching method of `api::Queries`). Lanes past the end and invalid rays are
/// masked off, and hold a harmless ray (finite, `tfar < tnear`), so that even a kernel that
/// reads them finds nothing to abort on.
macro_rules! trace_packets {
    ($self:ident, $rays:ident, $hits:ident, $mask:ident, $w:literal, $packet:ty, $valid:ident, $call:ident) => {{
        let mut packet = <$packet>::default();
        let mut valid = $valid([0; $w]);
        for (rays, hits) in $rays.chunks($w).zip($hits.chunks_mut($w)) {
            let (r, h) = (&mut packet.ray, &mut packet.hit);
            for i in 0..$w {
                let ray = rays.get(i).filter(|ray| ray_is_valid(ray));
                valid.0[i] = if ray.is_some() { -1 } else { 0 };
                let ray = ray.copied().unwrap_or(Ray { org: Vec3::ZERO, dir: Vec3::Z, tnear: 1.0, tfar: 0.0 });
                (r.org_x[i], r.org_y[i], r.org_z[i]) = (ray.org.x, ray.org.y, ray.org.z);
                (r.dir_x[i], r.dir_y[i], r.dir_z[i]) = (ray.dir.x, ray.dir.y, ray.dir.z);
                (r.tnear[i], r.tfar[i], r.time[i]) = (ray.tnear, ray.tfar, 0.0);
                (r.mask[i], r.id[i], r.flags[i]) = ($mask, 0, 0);
                (h.geomID[i], h.primID[i], h.instID[0][i]) = (RTC_INVALID_ID, RTC_INVALID_ID, RTC_INVALID_ID);
            }
            // SAFETY: committed, immutable scene; `valid` (aligned as Embree requires, one int per
            // lane) marks the lanes of `packet` (an aligned bindgen RTCRayHitN of the same width)
            // that hold rays to trace, and every lane holds initialized, finite data; `valid`
            // and `packet` live on this stack frame for the call.
            unsafe { $self.queries.$call(&valid, $self.scene, &mut packet) };
            for (i, hit) in hits.iter_mut().enumerate() {
                let h = &packet.hit;
                *hit = if valid.0[i] != 0 {
                    Self::hit_from(
                        h.geomID[i],
                        h.primID[i],
                        packet.ray.tfar[i],
                        h.u[i],
                        h.v[i],
                        Vec3::new(h.Ng_x[i], h.Ng_y[i], h.Ng_z[i]),
                    )
                } else {
                    None
                };
            }
        }
    }};
}

impl EmbreeEngine {
    /// Closest hit of `ray` among the geometries whose mask meets `mask`.
    #[inline]
    fn intersect_masked(&self, ray: &Ray, mask: u32) -> Option<Hit> {
        if !ray_is_valid(ray) {
            return None;
        }
        let mut rh = sys::RTCRayHit { ray: Self::rtc_ray(ray, mask), hit: Self::empty_hit() };
        // SAFETY: `self.scene` is committed and immutable; `rh` lives on this stack frame for the
        // duration of the call and is 16-byte aligned (bindgen's RTCRayHit is
        // `#[repr(C, align(16))]`). Embree only reads the shared buffers owned by `self`.
        unsafe { self.queries.intersect1(self.scene, &mut rh) };
        Self::hit_of(&rh)
    }

    /// Without ray masks: the closest hit among `classes`, stepping past the hits of other
    /// classes (at most 64 of them).
    fn intersect_stepping(&self, ray: &Ray, classes: u32) -> Option<Hit> {
        let mut r = *ray;
        for _ in 0..64 {
            let h = self.intersect_masked(&r, u32::MAX)?;
            if self.class_bits.get(h.geom_id as usize).is_some_and(|b| b & classes != 0) {
                return Some(h);
            }
            r.tnear = h.t * (1.0 + 1e-5) + 1e-5;
        }
        None
    }

    /// [`RayEngine::intersect_coherent`] with ray mask `mask` on every ray.
    fn coherent_masked(&self, rays: &[Ray], hits: &mut [Option<Hit>], mask: u32) {
        if rays.len() < 4 {
            for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
                *hit = self.intersect_masked(ray, mask);
            }
            return;
        }
        // Packets in SoA layout filled here, so that Embree traces them as they are, without the
        // stream API's repacking: 16 lanes where Embree's kernels are 16 wide, else 8.
        if self.packet16 {
            trace_packets!(self, rays, hits, mask, 16, sys::RTCRayHit16, Valid16, intersect16)
        } else {
            trace_packets!(self, rays, hits, mask, 8, sys::RTCRayHit8, Valid8, intersect8)
        }
    }
}

impl RayEngine for EmbreeEngine {
    #[inline]
    fn intersect(&self, ray: &Ray) -> Option<Hit> {
        self.intersect_masked(ray, u32::MAX)
    }

    fn intersect_coherent(&self, rays: &[Ray], hits: &mut [Option<Hit>]) {
        self.coherent_masked(rays, hits, u32::MAX)
    }

    fn intersect_among(&self, ray: &Ray, classes: u32) -> Option<Hit> {
        match classes & ALL_CLASSES {
            0 => None,
            ALL_CLASSES => self.intersect(ray),
            c if self.ray_masks => self.intersect_masked(ray, c),
            c => self.intersect_stepping(ray, c),
        }
    }

    fn intersect_coherent_among(&self, rays: &[Ray], hits: &mut [Option<Hit>], classes: u32) {
        match classes & ALL_CLASSES {
            ALL_CLASSES => self.intersect_coherent(rays, hits),
            c if c != 0 && self.ray_masks => self.coherent_masked(rays, hits, c),
            // No class, or no ray masks: ray by ray.
            _ => {
                for (ray, hit) in rays.iter().zip(hits.iter_mut()) {
                    *hit = self.intersect_among(ray, classes);
                }
            }
        }
    }

    #[inline]
    fn occluded(&self, ray: &Ray, origin: PrimClass) -> bool {
        if !ray_is_valid(ray) {
            return false;
        }
        match self.mode {
            OcclusionMode::Filter => {
                let mut r = Self::rtc_ray(ray, u32::MAX);
                // SAFETY: committed scene whose occlusion filters are the ones `api` installs;
                // `r` is an RTCRay on this stack frame for the call.
                unsafe { self.queries.occluded1_filtered(self.scene, &mut r, origin) };
                r.tfar == f32::NEG_INFINITY
            }
            OcclusionMode::Mask => {
                let mask = blocking_mask(origin);
                if mask == 0 {
                    return false;
                }
                let mut r = Self::rtc_ray(ray, mask);
                // SAFETY: committed scene; `r` lives on this stack frame for the call; no filter
                // is installed in mask mode.
                unsafe { self.queries.occluded1(self.scene, &mut r) };
                r.tfar == f32::NEG_INFINITY
            }
        }
    }
}

impl Drop for EmbreeEngine {
    fn drop(&mut self) {
        // SAFETY: `self.scene` is a live scene we hold the only reference to; releasing it before
        // the fields (geometry buffers, device) are dropped means Embree never reads freed
        // buffers.
        unsafe { sys::rtcReleaseScene(self.scene) };
    }
}

/// Set flush-to-zero and denormals-are-zero in the calling thread.
pub(crate) fn set_flush_denormals() {
    // SAFETY: only writes the calling thread's MXCSR control bits (a no-op off x86).
    unsafe { sys::ld_rtc_set_ftz_daz() }
}

/// Are flush-to-zero and denormals-are-zero set in the calling thread?
pub(crate) fn flush_denormals_enabled() -> bool {
    // SAFETY: only reads the calling thread's MXCSR.
    unsafe { sys::ld_rtc_ftz_daz_enabled() != 0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::ffi::OsStr;

    #[test]
    fn isa_names_are_embrees() {
        let names: Vec<&str> = EmbreeIsa::ALL.iter().map(|i| i.name()).collect();
        assert_eq!(names, ["sse2", "sse4.2", "avx", "avx2", "avx512"]);
        for isa in EmbreeIsa::ALL {
            assert_eq!(EmbreeIsa::parse(&format!(" {} ", isa.name().to_uppercase())), Some(isa));
        }
        assert_eq!(EmbreeIsa::parse("avx1024"), None);
        assert_eq!(EmbreeIsa::default(), EmbreeIsa::Avx2);
    }

    #[test]
    fn the_setting_takes_blank_for_the_default_and_rejects_the_rest() {
        assert_eq!(EmbreeIsa::from_value(None).unwrap(), EmbreeIsa::Avx2);
        assert_eq!(EmbreeIsa::from_value(Some(OsStr::new(""))).unwrap(), EmbreeIsa::Avx2);
        assert_eq!(EmbreeIsa::from_value(Some(OsStr::new("  "))).unwrap(), EmbreeIsa::Avx2);
        assert_eq!(EmbreeIsa::from_value(Some(OsStr::new("SSE4.2"))).unwrap(), EmbreeIsa::Sse42);
        let e = EmbreeIsa::from_value(Some(OsStr::new("avx1024"))).unwrap_err().to_string();
        assert!(
            e.contains("LIGHTDEPTH_EMBREE_ISA")
                && e.contains("\"avx1024\"")
                && e.contains("sse2, sse4.2, avx, avx2, avx512"),
            "{e}"
        );
        #[cfg(unix)]
        {
            use std::os::unix::ffi::OsStrExt;
            let e = EmbreeIsa::from_value(Some(OsStr::from_bytes(b"avx\xff"))).unwrap_err();
            assert!(matches!(e, AccelError::BadSetting { .. }), "{e}");
        }
    }

    #[test]
    fn the_device_configuration_carries_the_cap() {
        for isa in EmbreeIsa::ALL {
            let c = device_config(&EmbreeOptions { max_isa: Some(isa), ..Default::default() }).unwrap();
            assert_eq!(c, format!("verbose=0,max_isa={}", isa.name()));
        }
        let c =
            device_config(&EmbreeOptions { max_isa: Some(EmbreeIsa::Sse2), build_threads: 3, ..Default::default() })
                .unwrap();
        assert_eq!(c, "verbose=0,max_isa=sse2,threads=3");
    }
}
