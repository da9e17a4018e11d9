//! Scene and map builders for the numerical hard cases (the ideas of `tests/render_hard_cases.rs`,
//! shared with `tests/stability.rs`): a grey room box [-2,2]²×[0,3] with a support floor, an
//! environment box and a white synthetic ball, optionally shifted; a perspective camera; maps of
//! that room with half-float depth.
#![allow(dead_code)]

use glam::Vec3;
use lightdepth::map::LightDepthMap;

/// The room scene text, every coordinate shifted by `offset`, plus `extra` TOML.
pub fn room(extra: &str, offset: Vec3) -> String {
    let t = |v: [f32; 3]| format!("[{}, {}, {}]", v[0] + offset.x, v[1] + offset.y, v[2] + offset.z);
    format!(
        r#"
[materials.grey]
type = "diffuse"
albedo = 0.5

[materials.white]
type = "diffuse"
albedo = 0.9

[[mesh]]
name = "floor"
class = "support"
material = "grey"
shape = "quad"
corners = [{}, {}, {}, {}]

[[mesh]]
name = "room"
class = "environment"
material = "grey"
shape = "box"
min = {}
max = {}
inward = true

[[mesh]]
name = "ball"
class = "synthetic"
material = "white"
shape = "sphere"
center = {}
radius = 0.25
{extra}"#,
        t([-2.0, -2.0, 0.0]),
        t([2.0, -2.0, 0.0]),
        t([2.0, 2.0, 0.0]),
        t([-2.0, 2.0, 0.0]),
        // 1 cm below the floor: 10 float steps even 1e4 units from the origin (1 mm would be one
        // step there, and the two planes would tie for camera rays).
        t([-2.0, -2.0, -0.01]),
        t([2.0, 2.0, 3.0]),
        t([0.3, 0.2, 0.26]),
    )
}

/// A perspective camera table (fov 60°, Z up).
pub fn camera(pos: Vec3, at: Vec3) -> String {
    format!(
        "[[camera]]\ntype = \"perspective\"\nposition = [{}, {}, {}]\nlook_at = [{}, {}, {}]\nup = [0.0, 0.0, 1.0]\nfov = 60.0\n",
        pos.x, pos.y, pos.z, at.x, at.y, at.z
    )
}

/// Distance from `o` along unit `d` to the inside of the box [-2,2]²×[0,3].
pub fn box_depth(o: Vec3, d: Vec3) -> f32 {
    let (lo, hi) = (Vec3::new(-2.0, -2.0, 0.0), Vec3::new(2.0, 2.0, 3.0));
    let mut t = f32::INFINITY;
    for k in 0..3 {
        if d[k] > 1e-6 {
            t = t.min((hi[k] - o[k]) / d[k]);
        } else if d[k] < -1e-6 {
            t = t.min((lo[k] - o[k]) / d[k]);
        }
    }
    t
}

/// The 256×128 map of the box room seen from (0.3, 0.2, 1.5): radiance `rest` everywhere but a
/// square ceiling lamp of radiance `lamp`, centred over `(x, y)` with half-width `half`.
pub fn ceiling_lamp_map((x, y): (f32, f32), half: f32, lamp: f32, rest: f32) -> LightDepthMap {
    let o = Vec3::new(0.3, 0.2, 1.5);
    super::map_from_fn(256, 128, o, |d| {
        let z = box_depth(o, d);
        let q = o + d * z;
        let on = q.z > 2.99 && (q.x - x).abs() < half && (q.y - y).abs() < half;
        (Vec3::splat(if on { lamp } else { rest }), z)
    })
}

/// The room map (128×64) seen from `o` (placed at `o + shift` in world), depth quantized to half
/// float as Blender's RGBA-with-depth-in-alpha files store it, radiance `shade(room point)`.
pub fn room_map(o: Vec3, shift: Vec3, shade: impl Fn(Vec3) -> Vec3) -> LightDepthMap {
    super::map_from_fn(128, 64, o + shift, |d| {
        let z = box_depth(o, d);
        let zq = half::f16::from_f32(z).to_f32();
        (shade(o + d * z), zq)
    })
}

/// Grey room with a bright window on the +X wall.
pub fn plain(x: Vec3) -> Vec3 {
    if x.x > 1.99 && x.y.abs() < 0.5 && (x.z - 2.0).abs() < 0.5 { Vec3::splat(40.0) } else { Vec3::splat(0.3) }
}

/// The 128×64 map seen from `o` with [`degenerate_depth`]s, radiance 0.5 and one pixel of 1e6
/// near the zenith.
pub fn degenerate_map(o: Vec3) -> LightDepthMap {
    let w = 128usize;
    let mut i = 0usize;
    super::map_from_fn(w, 64, o, |d| {
        i += 1;
        let c = if i == 2 * w + 10 { Vec3::splat(1e6) } else { Vec3::splat(0.5) };
        (c, degenerate_depth(i, o, d))
    })
}

/// The depth of the `i`-th map pixel (counted from 1) in direction `d` for the degenerate-depth
/// hard case: every seventh pixel 0, +Inf, NaN or negative in turn, the others the room's depth.
pub fn degenerate_depth(i: usize, o: Vec3, d: Vec3) -> f32 {
    match i % 7 {
        0 => 0.0,
        1 => f32::INFINITY,
        2 => f32::NAN,
        3 => -1.0,
        _ => box_depth(o, d),
    }
}
