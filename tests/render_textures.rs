//! Albedo textures in renders: a textured quad that fills the frame shows its texture, the right
//! way up, in the albedo pass and in the beauty, on both backends.

mod common;

use common::*;
use glam::{Vec2, Vec3};
use lightdepth::accel::AccelKind;
use lightdepth::image::filter::FilterSampler;
use lightdepth::method::integrator::Options;
use lightdepth::scene::texture::{Texture, srgb_to_linear};

const N: u32 = 32;

/// A 4×4 texture of distinct colours, row 0 at the top, as an 8-bit PNG named `name` (a name per
/// test: the tests run in parallel threads of one process).
fn texture_file(name: &str) -> (std::path::PathBuf, Vec<[u8; 3]>) {
    let dir = std::env::temp_dir().join(format!("lightdepth-render-textures-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let texels: Vec<[u8; 3]> =
        (0..16u8).map(|i| [20 + 14 * (i % 4), 30 + 14 * (i / 4), if i % 2 == 0 { 200 } else { 60 }]).collect();
    let path = dir.join(name);
    image::RgbImage::from_raw(4, 4, texels.concat()).unwrap().save(&path).unwrap();
    (path, texels)
}

/// The quad x, z in [−1, 1] at y = 0 facing −Y, seen square-on from (0, −2, 0) with a field
/// of view that it fills exactly; its texture coordinates run with x and z.
fn quad_scene(texture: &std::path::Path) -> String {
    format!(
        r#"
[materials.tex]
type = "diffuse"
albedo_texture = "{}"

[[mesh]]
name = "card"
class = "synthetic"
material = "tex"
shape = "quad"
corners = [[-1.0, 0.0, -1.0], [1.0, 0.0, -1.0], [1.0, 0.0, 1.0], [-1.0, 0.0, 1.0]]

[[camera]]
type = "perspective"
position = [0.0, -2.0, 0.0]
look_at = [0.0, 0.0, 0.0]
fov = {}
"#,
        texture.display(),
        2.0 * 0.5f32.atan().to_degrees()
    )
}

#[test]
fn a_textured_card_shows_its_texture_the_right_way_up() {
    let (path, texels) = texture_file("card.png");
    let scene = scene(&quad_scene(&path));
    let texture = Texture::load(&path).unwrap();
    // Lit by a constant white map at infinite depth: an unoccluded Lambertian card's radiance
    // is its albedo.
    let map = map_from_fn(64, 32, Vec3::ZERO, |_| (Vec3::ONE, f32::INFINITY));
    for accel in [AccelKind::Embree, AccelKind::Bvh] {
        let s = Setup { spp: 64, size: (N, N), accel, filter: Some(FilterSampler::box_filter()), ..Setup::default() };
        let r = render_scene(&scene, Some(&map), &s);
        assert_all_finite(&r, "textured card");
        let means = r.means();
        let (mut worst_albedo, mut beauty_sum, mut albedo_sum) = (0.0f32, Vec3::ZERO, Vec3::ZERO);
        for y in 0..N {
            for x in 0..N {
                let p = means[(y * N + x) as usize];
                // The card is affine in the image: the pixel centre's texture coordinates, v up.
                let uv = Vec2::new((x as f32 + 0.5) / N as f32, 1.0 - (y as f32 + 0.5) / N as f32);
                let want = texture.sample(uv);
                worst_albedo = worst_albedo.max((p.albedo - want).abs().max_element());
                beauty_sum += p.radiance;
                albedo_sum += p.albedo;
            }
        }
        assert!(worst_albedo < 0.01, "{accel:?}: albedo pass off the texture by {worst_albedo}");
        let ratio = beauty_sum / albedo_sum;
        assert!((ratio - Vec3::ONE).abs().max_element() < 0.01, "{accel:?}: beauty / albedo = {ratio}");
        // Orientation: near each corner of the image the closest of the file's 16 texels
        // (decoded from sRGB) is the file's own corner texel, row 0 at the top.
        let decoded: Vec<Vec3> =
            texels.iter().map(|t| Vec3::from_array(t.map(|c| srgb_to_linear(c as f32 / 255.0)))).collect();
        for (texel, (x, y)) in [(0usize, (4u32, 4u32)), (3, (27, 4)), (12, (4, 27)), (15, (27, 27))] {
            let got = means[(y * N + x) as usize].albedo;
            let nearest =
                (0..16).min_by(|&a, &b| (decoded[a] - got).length().total_cmp(&(decoded[b] - got).length())).unwrap();
            assert_eq!(nearest, texel, "{accel:?}: pixel ({x}, {y}) is {got}, nearest to texel {nearest}");
        }
    }
}

#[test]
fn full_mode_shades_the_texture_too() {
    // The same card under a white emissive panel behind the camera, in full mode: brighter
    // texels give a brighter beauty, in proportion.
    let (path, _) = texture_file("full.png");
    let text = quad_scene(&path)
        + r#"
[materials.panel]
type = "emissive"
radiance = 2.0
two_sided = true

[[mesh]]
name = "panel"
class = "synthetic"
material = "panel"
shape = "quad"
corners = [[-4.0, -6.0, -4.0], [-4.0, -6.0, 4.0], [4.0, -6.0, 4.0], [4.0, -6.0, -4.0]]
"#;
    let scene = scene(&text);
    let opts = Options { lighting: lightdepth::scene::Lighting::Full, max_bounces: 1, ..Options::default() };
    let s = Setup { spp: 64, size: (N, N), opts, filter: Some(FilterSampler::box_filter()), ..Setup::default() };
    let r = render_scene(&scene, None, &s);
    assert_all_finite(&r, "textured card, full mode");
    // Per 8×8 texel block: the beauty over the albedo is the same irradiance factor everywhere
    // (the panel is far and wide, so the card is lit nearly evenly).
    let means = r.means();
    let mut factors = Vec::new();
    for by in 0..4 {
        for bx in 0..4 {
            let (mut l, mut a) = (Vec3::ZERO, Vec3::ZERO);
            for y in by * 8 + 2..by * 8 + 6 {
                for x in bx * 8 + 2..bx * 8 + 6 {
                    l += means[(y * N + x) as usize].radiance;
                    a += means[(y * N + x) as usize].albedo;
                }
            }
            factors.push(l / a);
        }
    }
    let mean = factors.iter().fold(Vec3::ZERO, |s, f| s + *f) / factors.len() as f32;
    assert!(mean.min_element() > 0.1, "the card is lit: {mean}");
    for f in &factors {
        assert!(((*f - mean) / mean).abs().max_element() < 0.05, "irradiance factor {f} against the mean {mean}");
    }
}

/// A JPEG albedo texture (a phone photograph's format): 4×4 blocks of distinct colours, 16×16
/// texels each, saved at quality 95. At the centre of each block the albedo pass is the block's
/// colour as written (decoded from sRGB, not read back through a JPEG decoder), within JPEG's
/// error; row 0 of the file is at the top of the card.
#[test]
fn a_jpeg_texture_shows_its_colours() {
    let dir = std::env::temp_dir().join(format!("lightdepth-render-textures-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let colours: Vec<[u8; 3]> =
        (0..16u8).map(|i| [30 + 13 * (i % 4), 40 + 13 * (i / 4), if i % 2 == 0 { 190 } else { 70 }]).collect();
    let img = image::RgbImage::from_fn(64, 64, |x, y| image::Rgb(colours[(y / 16 * 4 + x / 16) as usize]));
    let path = dir.join("blocks.jpg");
    let mut file = std::io::BufWriter::new(std::fs::File::create(&path).unwrap());
    image::codecs::jpeg::JpegEncoder::new_with_quality(&mut file, 95).encode_image(&img).unwrap();
    drop(file);
    let scene = scene(&quad_scene(&path));
    let map = map_from_fn(64, 32, Vec3::ZERO, |_| (Vec3::ONE, f32::INFINITY));
    let s = Setup { spp: 16, size: (N, N), filter: Some(FilterSampler::box_filter()), ..Setup::default() };
    let r = render_scene(&scene, Some(&map), &s);
    assert_all_finite(&r, "JPEG card");
    let means = r.means();
    let mut worst = 0.0f32;
    for by in 0..4u32 {
        for bx in 0..4u32 {
            // The pixel at the block's centre: 8 pixels a block across the 32-pixel frame.
            let (x, y) = (bx * 8 + 4, by * 8 + 4);
            let want = Vec3::from_array(colours[(by * 4 + bx) as usize].map(|c| srgb_to_linear(c as f32 / 255.0)));
            let got = means[(y * N + x) as usize].albedo;
            worst = worst.max((got - want).abs().max_element());
        }
    }
    println!("JPEG texture: worst block centre off by {worst:.4}");
    assert!(worst < 0.01, "the JPEG card's albedo is {worst} off its blocks' colours");
}
