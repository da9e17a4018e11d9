//! Each scene the project ships renders what it rendered when its reference was made: a coarse
//! image check (64×36) of every `scenes/*.toml` against `tests/fixtures/shipped/NAME.exr`, a
//! 1024-spp render of the same size (regenerate after an intended change with
//! `lightdepth render scenes/NAME.toml --size 64x36 --spp 1024 --seed 100 --passes beauty -o
//! tests/fixtures/shipped/NAME.exr`, and say why in the commit). At 64 spp the frame's relMSE and
//! its mean's offset must stay within 1.5× the worst of seeds 1 to 3 (`LIGHTDEPTH_SEEDS=1,2,3
//! cargo test --release --test shipped_scenes -- --nocapture` re-measures them). A scene that
//! stops loading or shifts its exposure fails, and so does the default scene without its red
//! ball (relMSE 1.0e-2 against the bound 2.3e-3); a change of a few pixels at this size (the
//! default scene's small glass ball taken out) is within the noise and passes.

mod common;

use std::path::Path;

use common::seeds;
use std::process::Command;

use lightdepth::output::compare::{Image, metrics};

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// (scene, relMSE bound, |mean offset| bound).
const SCENES: [(&str, f64, f64); 5] = [
    ("default", 2.3e-3, 0.002),
    ("example", 3.9e-3, 0.0041),
    ("hotel_room", 1.2e-2, 0.0014),
    ("mitsuba_compare", 1.9e-2, 0.0068),
    ("shot", 1.7e-3, 0.0066),
];

#[test]
fn every_shipped_scene_matches_its_reference() {
    let dir = std::env::temp_dir().join(format!("ld-shipped-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    for (name, rel_bound, mean_bound) in SCENES {
        let reference = Image::load(&Path::new(ROOT).join(format!("tests/fixtures/shipped/{name}.exr"))).unwrap();
        for seed in seeds(&[1]) {
            let out = dir.join(format!("{name}-{seed}.exr"));
            let status = Command::new(BIN)
                .args(["render", &format!("{ROOT}/scenes/{name}.toml"), "--size", "64x36", "--spp", "64"])
                .args(["--seed", &seed.to_string(), "--passes", "beauty", "-q", "-o", out.to_str().unwrap()])
                .status()
                .expect("lightdepth runs");
            assert!(status.success(), "{name}: render failed");
            let img = Image::load(&out).unwrap();
            let all = vec![true; img.rgb.len()];
            let m = metrics(&img.rgb, &reference.rgb, &all);
            let offset = m.mean_test / m.mean_reference - 1.0;
            println!("{name}, seed {seed}: relMSE {:.3e}, mean {offset:+.4}", m.rel_mse);
            assert!(m.rel_mse <= rel_bound, "{name}, seed {seed}: relMSE {:.3e} over {rel_bound}", m.rel_mse);
            assert!(offset.abs() <= mean_bound, "{name}, seed {seed}: mean {offset:+.4}, beyond {mean_bound}");
        }
    }
}
