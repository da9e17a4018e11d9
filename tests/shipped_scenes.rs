//! Each scene the project ships renders what it rendered when its reference was made: a coarse
//! image check (64×36) of every `scenes/*.toml` against `tests/fixtures/shipped/NAME.exr`, a
//! 1024-spp render of the same size (regenerate after an intended change with
//! `lightdepth render scenes/NAME.toml --size 64x36 --spp 1024 --seed 100 --passes beauty -o
//! tests/fixtures/shipped/NAME.exr`, and say why in the commit).
//!
//! At 64 spp (the default scene at 256: see [`SCENES`]) the frame's relMSE, its mean's offset,
//! and the worst relMSE of its 8×6-pixel tiles (48 of them) must stay within 1.5× the worst of
//! seeds 1 to 3: `LIGHTDEPTH_SEEDS=1,2,3 cargo test --release --test shipped_scenes --
//! --nocapture` prints them. The whole-frame figures catch a shifted exposure; the tiles catch a
//! change of a few pixels, which the whole frame dilutes into its noise.
//! [`removing_a_small_object_fails_the_check`] shows that the default scene without its small
//! glass ball (about 20 pixels at this size) fails it.

mod common;

use std::path::Path;

use common::seeds;
use std::process::Command;

use lightdepth::output::compare::{Image, metrics};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

const SIZE: (usize, usize) = (64, 36);
const TILE: (usize, usize) = (8, 6);

/// What one scene must meet, and at how many spp it is rendered.
struct Bounds {
    spp: u32,
    rel_mse: f64,
    mean_offset: f64,
    tile_rel_mse: f64,
}

/// The default scene at 256 spp: at 64, the noise of its glass ball's own pixels hides the ball
/// (the worst tile, the ball's, reads 2.9e-2 to 4.0e-2 over seeds 1 to 3, and 4.6e-2 without the
/// ball); at 256 the worst tile reads 6.2e-3 to 9.8e-3 with the ball and 4.6e-2 without (the
/// module's command prints them).
const SCENES: [(&str, Bounds); 5] = [
    ("default", Bounds { spp: 256, rel_mse: 6.8e-4, mean_offset: 0.0011, tile_rel_mse: 1.5e-2 }),
    ("example", Bounds { spp: 64, rel_mse: 3.9e-3, mean_offset: 0.0041, tile_rel_mse: 1.3e-1 }),
    ("hotel_room", Bounds { spp: 64, rel_mse: 1.2e-2, mean_offset: 0.0014, tile_rel_mse: 5.3e-1 }),
    ("mitsuba_compare", Bounds { spp: 64, rel_mse: 1.9e-2, mean_offset: 0.0068, tile_rel_mse: 3.5e-1 }),
    ("shot", Bounds { spp: 64, rel_mse: 1.7e-3, mean_offset: 0.0066, tile_rel_mse: 3.6e-2 }),
];

/// The figures of one render against its reference.
struct Figures {
    rel_mse: f64,
    mean_offset: f64,
    /// The worst tile's relMSE, and that tile's (column, row).
    tile_rel_mse: f64,
    tile: (usize, usize),
}

/// Render `scene` (a path) at `spp` with `seed` and measure it against `reference`.
fn measure(scene: &Path, spp: u32, seed: u64, reference: &Image, out: &Path) -> Figures {
    let status = Command::new(BIN)
        .arg("render")
        .arg(scene)
        .args(["--size", &format!("{}x{}", SIZE.0, SIZE.1), "--spp", &spp.to_string()])
        .args(["--seed", &seed.to_string(), "--passes", "beauty", "-q", "-o", out.to_str().unwrap()])
        .status()
        .expect("lightdepth runs");
    assert!(status.success(), "{}: render failed", scene.display());
    let img = Image::load(out).unwrap();
    assert_eq!((img.width, img.height), SIZE);
    assert_eq!((reference.width, reference.height), SIZE);
    let all = vec![true; img.rgb.len()];
    let m = metrics(&img.rgb, &reference.rgb, &all);
    let (mut tile_rel_mse, mut tile) = (0.0, (0, 0));
    for ty in 0..SIZE.1 / TILE.1 {
        for tx in 0..SIZE.0 / TILE.0 {
            let select: Vec<bool> =
                (0..img.rgb.len()).map(|i| (i % SIZE.0) / TILE.0 == tx && (i / SIZE.0) / TILE.1 == ty).collect();
            let t = metrics(&img.rgb, &reference.rgb, &select).rel_mse;
            if t > tile_rel_mse {
                (tile_rel_mse, tile) = (t, (tx, ty));
            }
        }
    }
    Figures { rel_mse: m.rel_mse, mean_offset: m.mean_test / m.mean_reference - 1.0, tile_rel_mse, tile }
}

fn reference(name: &str) -> Image {
    Image::load(&Path::new(ROOT).join(format!("tests/fixtures/shipped/{name}.exr"))).unwrap()
}

fn temp_dir() -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("ld-shipped-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    dir
}

/// The bounds `f` breaks, if any.
fn broken(f: &Figures, b: &Bounds) -> Vec<String> {
    let mut out = Vec::new();
    if f.rel_mse > b.rel_mse {
        out.push(format!("relMSE {:.3e} over {}", f.rel_mse, b.rel_mse));
    }
    if f.mean_offset.abs() > b.mean_offset {
        out.push(format!("mean {:+.4}, beyond {}", f.mean_offset, b.mean_offset));
    }
    if f.tile_rel_mse > b.tile_rel_mse {
        out.push(format!("tile {:?} relMSE {:.3e} over {}", f.tile, f.tile_rel_mse, b.tile_rel_mse));
    }
    out
}

fn print(what: &str, seed: u64, f: &Figures) {
    println!(
        "{what}, seed {seed}: relMSE {:.3e}, mean {:+.4}, worst tile {:?} relMSE {:.3e}",
        f.rel_mse, f.mean_offset, f.tile, f.tile_rel_mse
    );
}

#[test]
fn every_shipped_scene_matches_its_reference() {
    let dir = temp_dir();
    for (name, bounds) in &SCENES {
        let reference = reference(name);
        for seed in seeds(&[1]) {
            let scene = Path::new(ROOT).join(format!("scenes/{name}.toml"));
            let f = measure(&scene, bounds.spp, seed, &reference, &dir.join(format!("{name}-{seed}.exr")));
            print(name, seed, &f);
            let broken = broken(&f, bounds);
            assert!(broken.is_empty(), "{name}, seed {seed}: {}", broken.join("; "));
        }
    }
}

/// The check is sharp enough to see the default scene's small glass ball (radius 0.1 m, a few
/// pixels at 64×36) taken out.
#[test]
fn removing_a_small_object_fails_the_check() {
    let dir = temp_dir();
    let text = std::fs::read_to_string(Path::new(ROOT).join("scenes/default.toml")).unwrap();
    let ball = "[[mesh]]\nname = \"glass_ball\"";
    let start = text.find(ball).expect("the default scene has its glass ball");
    let end = start + text[start + ball.len()..].find("[[mesh]]").unwrap() + ball.len();
    let map = Path::new(ROOT).join("scenes/maps/room.exr");
    let without = text[..start].to_string() + &text[end..];
    let without = without.replace("\"maps/room.exr\"", &format!("{:?}", map.to_str().unwrap()));
    assert_ne!(without, text);
    let scene = dir.join("default-without-glass-ball.toml");
    std::fs::write(&scene, without).unwrap();
    let reference = reference("default");
    for seed in seeds(&[1]) {
        let spp = SCENES[0].1.spp;
        let f = measure(&scene, spp, seed, &reference, &dir.join(format!("without-glass-{seed}.exr")));
        print("default without its glass ball", seed, &f);
        assert!(!broken(&f, &SCENES[0].1).is_empty(), "seed {seed}: the default scene without its glass ball passes");
    }
}
