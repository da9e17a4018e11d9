//! Loading maps from files: channel conventions, separate depth files, HDR radiance, and the
//! error messages for every bad input.

use std::path::{Path, PathBuf};

use exr::prelude::{
    AnyChannel, AnyChannels, Encoding, FlatSamples, Image, Layer, LayerAttributes, SmallVec, WritableImage,
};
use half::f16;
use lightdepth::map::{LightDepthMap, MapSpec};

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lightdepth-map-load-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn write_exr(path: &Path, w: usize, h: usize, chans: Vec<(&str, Vec<f32>)>, half: bool) {
    let list: SmallVec<[AnyChannel<FlatSamples>; 4]> = chans
        .into_iter()
        .map(|(n, v)| {
            let data = if half {
                FlatSamples::F16(v.iter().map(|&x| f16::from_f32(x)).collect())
            } else {
                FlatSamples::F32(v)
            };
            AnyChannel::new(n, data)
        })
        .collect();
    let layer = Layer::new((w, h), LayerAttributes::default(), Encoding::FAST_LOSSLESS, AnyChannels::sort(list));
    Image::from_layer(layer).write().to_file(path).unwrap();
}

const W: usize = 8;
const H: usize = 4;

fn ramp(k: f32) -> Vec<f32> {
    (0..W * H).map(|i| 0.25 + k * i as f32 / (W * H) as f32).collect()
}

fn load(dir: &Path, spec: MapSpec) -> Result<LightDepthMap, String> {
    LightDepthMap::load(&spec, dir).map_err(|e| e.to_string())
}

#[test]
#[allow(clippy::needless_range_loop)]
fn rgb_plus_z_and_rgb_plus_depth() {
    let dir = tmp_dir("rgbz");
    let z = ramp(3.0);
    write_exr(
        &dir.join("z.exr"),
        W,
        H,
        vec![("R", ramp(1.0)), ("G", ramp(2.0)), ("B", ramp(0.5)), ("Z", z.clone())],
        false,
    );
    write_exr(
        &dir.join("depth.exr"),
        W,
        H,
        vec![("R", ramp(1.0)), ("G", ramp(2.0)), ("B", ramp(0.5)), ("depth", z.clone())],
        true,
    );
    for (file, tol) in [("z.exr", 1e-6), ("depth.exr", 2e-3)] {
        let m = load(&dir, MapSpec::new(file)).unwrap();
        assert!(m.has_depth(), "{file}");
        for i in 0..W * H {
            let t = m.texel(i % W, i / W);
            assert!((t.depth - z[i]).abs() <= tol * z[i], "{file} pixel {i}: {} vs {}", t.depth, z[i]);
            assert!((t.radiance.y - ramp(2.0)[i]).abs() <= tol * 2.0, "{file} pixel {i}");
        }
    }
}

#[test]
fn rgba_alpha_is_depth_unless_it_is_coverage() {
    let dir = tmp_dir("rgba");
    write_exr(
        &dir.join("ones.exr"),
        W,
        H,
        vec![("R", ramp(1.0)), ("G", ramp(1.0)), ("B", ramp(1.0)), ("A", vec![1.0; W * H])],
        true,
    );
    let m = load(&dir, MapSpec::new("ones.exr")).unwrap();
    assert!(!m.has_depth(), "alpha exactly 1 everywhere is coverage, not depth");
    let mut spec = MapSpec::new("ones.exr");
    spec.depth_channel = Some("A".into());
    let m = load(&dir, spec).unwrap();
    assert!(m.has_depth() && m.texel(3, 2).depth == 1.0);
    let mut spec = MapSpec::new("ones.exr");
    spec.depth_channel = Some("none".into());
    assert!(!load(&dir, spec).unwrap().has_depth());
    // Asking for Z in a file without one lists the channels it has.
    let mut spec = MapSpec::new("ones.exr");
    spec.depth_channel = Some("Z".into());
    let e = load(&dir, spec).unwrap_err();
    assert!(e.contains("ones.exr") && e.contains("A, B, G, R") && e.contains("Z"), "{e}");
}

#[test]
fn hdr_radiance_with_separate_depth() {
    let dir = tmp_dir("hdr");
    let rgb: Vec<image::Rgb<f32>> = (0..W * H).map(|i| image::Rgb([0.5 + i as f32, 1.0, 2.0])).collect();
    let f = std::fs::File::create(dir.join("pano.hdr")).unwrap();
    image::codecs::hdr::HdrEncoder::new(std::io::BufWriter::new(f)).encode(&rgb, W, H).unwrap();
    write_exr(&dir.join("d.exr"), W, H, vec![("Y", ramp(2.0))], false);
    let mut spec = MapSpec::new("pano.hdr");
    spec.depth = Some("d.exr".into());
    spec.intensity = 2.0;
    spec.far = Some(1.0);
    let m = load(&dir, spec).unwrap();
    assert_eq!((m.width(), m.height()), (W, H));
    for i in 0..W * H {
        let t = m.texel(i % W, i / W);
        let want = 2.0 * (0.5 + i as f32);
        assert!((t.radiance.x - want).abs() < 0.01 * want, "pixel {i}: {} vs {want}", t.radiance.x);
        let z = ramp(2.0)[i];
        if z <= 1.0 {
            assert!((t.depth - z).abs() < 1e-6);
        } else {
            assert!(t.position.is_none(), "beyond far");
        }
    }
    // Without the depth file it is a directional map.
    assert!(!load(&dir, MapSpec::new("pano.hdr")).unwrap().has_depth());
}

#[test]
fn bad_inputs_name_the_file_and_what_was_expected() {
    let dir = tmp_dir("bad");
    write_exr(&dir.join("rgb.exr"), W, H, vec![("R", ramp(1.0)), ("G", ramp(1.0)), ("B", ramp(1.0))], false);
    write_exr(&dir.join("two.exr"), W, H, vec![("X", ramp(1.0)), ("Y", ramp(1.0))], false);
    write_exr(&dir.join("small.exr"), 4, 2, vec![("Z", vec![1.0; 8])], false);
    write_exr(&dir.join("lum.exr"), W, H, vec![("Y", ramp(1.0))], false);
    let mut bad = ramp(1.0);
    bad[W + 3] = f32::NAN;
    write_exr(&dir.join("nan.exr"), W, H, vec![("R", ramp(1.0)), ("G", bad), ("B", ramp(1.0))], false);
    std::fs::write(dir.join("junk.exr"), b"not an exr").unwrap();
    std::fs::write(dir.join("pic.png"), b"whatever").unwrap();

    let check = |spec: MapSpec, needles: &[&str]| {
        let e = load(&dir, spec).unwrap_err();
        eprintln!("{e}");
        for n in needles {
            assert!(e.contains(n), "'{e}' should mention '{n}'");
        }
    };
    // Missing file: path as written and as resolved.
    check(MapSpec::new("maps/nope.exr"), &["maps/nope.exr", &dir.join("maps/nope.exr").display().to_string()]);
    // Depth file without a usable channel lists what it has.
    let mut s = MapSpec::new("rgb.exr");
    s.depth = Some("two.exr".into());
    check(s, &["two.exr", "X, Y", "Z, depth"]);
    // Depth file of the wrong size.
    let mut s = MapSpec::new("rgb.exr");
    s.depth = Some("small.exr".into());
    check(s, &["small.exr", "4x2", "8x4"]);
    // Depth must be EXR.
    let mut s = MapSpec::new("rgb.exr");
    s.depth = Some("pic.png".into());
    check(s, &["pic.png", "OpenEXR"]);
    // No RGB.
    check(MapSpec::new("lum.exr"), &["lum.exr", "R, G, B", "channels: Y"]);
    // NaN radiance: file, pixel, value.
    check(MapSpec::new("nan.exr"), &["nan.exr", "(3, 1)", "NaN"]);
    // Not an EXR at all.
    check(MapSpec::new("junk.exr"), &["junk.exr", "OpenEXR"]);
    // Unsupported format.
    check(MapSpec::new("pic.png"), &["pic.png", ".exr", ".hdr"]);
    // Bad intensity.
    let mut s = MapSpec::new("rgb.exr");
    s.intensity = f32::NAN;
    check(s, &["rgb.exr", "intensity"]);
    // An intensity that takes finite radiance to Inf says so (the message named only the
    // pixel's "inf", which the file does not hold).
    let rgb: Vec<image::Rgb<f32>> = (0..W * H).map(|i| image::Rgb([1.0, 0.5 + i as f32, 1.0])).collect();
    let f = std::fs::File::create(dir.join("pano.hdr")).unwrap();
    image::codecs::hdr::HdrEncoder::new(std::io::BufWriter::new(f)).encode(&rgb, W, H).unwrap();
    // Products beyond 1e16, finite or not, overflowed the map's sampling sums (its light was
    // dropped, or the pixel named as "inf").
    for (file, channel) in [("rgb.exr", "channel R is 0.25, and 7"), ("pano.hdr", "channel R is 1, and 3")] {
        let mut s = MapSpec::new(file);
        s.intensity = 3e38;
        check(s, &[file, "(0, 0)", channel, "after [map] intensity = 3000", "[0, 1e16]", "lower the intensity"]);
    }
    // A file's own radiance beyond the bound.
    let mut huge = ramp(1.0);
    huge[2] = 3e38;
    write_exr(&dir.join("huge.exr"), W, H, vec![("R", ramp(1.0)), ("G", ramp(1.0)), ("B", huge)], false);
    check(
        MapSpec::new("huge.exr"),
        &["huge.exr", "(2, 0)", "channel B is 300000000000000000000000000000000000000", "[0, 1e16]"],
    );
    // Named channel that is not there.
    let mut s = MapSpec::new("rgb.exr");
    s.depth_channel = Some("ViewLayer.Depth.Z".into());
    check(s, &["rgb.exr", "ViewLayer.Depth.Z", "B, G, R"]);
}

#[test]
fn only_depth_passes_count_as_depth() {
    let dir = tmp_dir("passes");
    let rgb = || vec![("R", ramp(1.0)), ("G", ramp(1.0)), ("B", ramp(1.0))];
    let mut c = rgb();
    c.push(("ViewLayer.Normal.Z", vec![0.5; W * H]));
    c.push(("ViewLayer.Mist.Z", vec![0.7; W * H]));
    write_exr(&dir.join("normal.exr"), W, H, c, false);
    assert!(!load(&dir, MapSpec::new("normal.exr")).unwrap().has_depth(), "Normal.Z / Mist.Z are not depth");
    let mut c = rgb();
    c.push(("ViewLayer.Mist.Z", vec![0.7; W * H]));
    c.push(("ViewLayer.Depth.Z", vec![2.5; W * H]));
    write_exr(&dir.join("depth.exr"), W, H, c, false);
    let m = load(&dir, MapSpec::new("depth.exr")).unwrap();
    assert_eq!(m.texel(1, 1).depth, 2.5);
    // Naming another pass explicitly is allowed.
    let mut s = MapSpec::new("depth.exr");
    s.depth_channel = Some("ViewLayer.Mist.Z".into());
    assert!((load(&dir, s).unwrap().texel(1, 1).depth - 0.7).abs() < 1e-6);
    // Intensity that overflows a finite value is caught too.
    let mut big = ramp(1.0);
    big[5] = 1e38;
    write_exr(&dir.join("big.exr"), W, H, vec![("R", big), ("G", ramp(1.0)), ("B", ramp(1.0))], false);
    let mut s = MapSpec::new("big.exr");
    s.intensity = 10.0;
    let e = load(&dir, s).unwrap_err();
    assert!(e.contains("big.exr") && e.contains("(5, 0)") && e.contains("inf"), "{e}");
}

#[test]
fn written_maps_read_back_unchanged() {
    use lightdepth::map::MapTransform;
    let dir = tmp_dir("write");
    let rad: Vec<glam::Vec3> = (0..W * H).map(|i| glam::Vec3::new(i as f32, 0.5, 1e6)).collect();
    let mut depth = ramp(2.0);
    depth[3] = -1.0; // directional
    let t = MapTransform::at(glam::Vec3::new(1.0, 2.0, 3.0));
    let m = LightDepthMap::from_pixels(W, H, rad.clone(), Some(depth), t, None).unwrap();
    m.write_exr(&dir.join("ld.exr")).unwrap();
    let mut spec = MapSpec::new("ld.exr");
    spec.transform = t;
    let back = LightDepthMap::load(&spec, &dir).unwrap();
    for y in 0..H {
        for x in 0..W {
            assert_eq!(back.texel(x, y), m.texel(x, y), "({x},{y})");
        }
    }
    let mut d = m.clone();
    d.make_directional();
    d.write_exr(&dir.join("env.exr")).unwrap();
    let back = LightDepthMap::load(&MapSpec::new("env.exr"), &dir).unwrap();
    assert!(!back.has_depth() && back.pixel_radiance(5, 2) == rad[2 * W + 5]);
}
