//! The ID mattes as a compositor reads them: a render with `--cryptomatte` has, for
//! `lightdepth.CryptoObject` and `lightdepth.CryptoMaterial`, the metadata the Cryptomatte 1.1 specification requires
//! and a manifest, and the mattes decoded from the file by the specification's rule (sum the
//! coverages of the ranks whose ID is the name's) agree with the rest of the frame: the
//! synthetic meshes' mattes add up to the alpha pass, a material used by one mesh has that
//! mesh's matte, and every pixel's coverages add up to 1 in the closed room.

use std::collections::HashMap;
use std::process::Command;

const BIN: &str = env!("CARGO_BIN_EXE_lightdepth");
const ROOT: &str = env!("CARGO_MANIFEST_DIR");

/// The file's channels and text attributes (as `lightdepth stitch` reads a part).
type Exr = lightdepth::output::stitch::Part;

/// Per Cryptomatte layer name: its manifest (name → ID) and the matte of a name.
fn manifest(e: &Exr, layer: &str) -> HashMap<String, f32> {
    let key = e
        .text
        .iter()
        .find(|(k, v)| k.ends_with("/name") && *v == layer)
        .map(|(k, _)| k.split('/').nth(1).unwrap().to_string());
    let key = key.unwrap_or_else(|| panic!("no metadata for {layer}: {:?}", e.text.keys()));
    assert_eq!(e.text[&format!("cryptomatte/{key}/hash")], "MurmurHash3_32");
    assert_eq!(e.text[&format!("cryptomatte/{key}/conversion")], "uint32_to_float32");
    assert_eq!(key.len(), 7);
    let m: HashMap<String, String> = serde_json::from_str(&e.text[&format!("cryptomatte/{key}/manifest")]).unwrap();
    m.into_iter().map(|(n, hex)| (n, f32::from_bits(u32::from_str_radix(&hex, 16).unwrap()))).collect()
}

fn matte(e: &Exr, layer: &str, id: f32) -> Vec<f32> {
    let n = e.channels["R"].len();
    let mut m = vec![0f32; n];
    for level in 0..3 {
        let ch = |c: &str| &e.channels[&format!("{layer}{level:02}.{c}")];
        for (rank_id, coverage) in [("R", "G"), ("B", "A")] {
            for (i, (&v, &c)) in ch(rank_id).iter().zip(ch(coverage)).enumerate() {
                if v == id {
                    m[i] += c;
                }
            }
        }
    }
    m
}

#[test]
fn id_mattes_decode_to_the_frames_own_coverage() {
    let dir = std::env::temp_dir().join(format!("ld-crypto-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    let out = dir.join("c.exr");
    let scene = format!("{ROOT}/scenes/default.toml");
    let status = Command::new(BIN)
        .args(["render", &scene, "--size", "96x54", "--spp", "16", "--cryptomatte", "-q", "-o", out.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(status.success());
    let e = lightdepth::output::stitch::read_part(&out).unwrap();
    // Blender keys the mattes only when the channels' names are the whole `layer.pass.channel`:
    // a part name would come before them.
    assert_eq!(e.part_name, None);
    let objects = manifest(&e, "lightdepth.CryptoObject");
    let materials = manifest(&e, "lightdepth.CryptoMaterial");
    for name in ["gold_ball", "mirror_ball", "glass_ball", "table_top", "floor", "carpet"] {
        assert!(objects.contains_key(name), "{name} not in the manifest: {objects:?}");
    }
    assert!(materials.contains_key("gold"));
    // Every camera ray in the closed room hits a mesh.
    let all: Vec<f32> = objects.values().fold(vec![0.0; e.channels["R"].len()], |acc, &id| {
        acc.iter().zip(matte(&e, "lightdepth.CryptoObject", id)).map(|(a, b)| a + b).collect()
    });
    assert!(
        all.iter().all(|&c| (c - 1.0).abs() < 1e-5),
        "coverage sums: {:?}",
        all.iter().copied().fold((f32::MAX, 0f32), |(lo, hi), c| (lo.min(c), hi.max(c)))
    );
    // The synthetic meshes' mattes add up to the alpha pass (synthetic coverage).
    let synthetic = ["mirror_ball", "glass_ball", "gold_ball", "red_ball", "blue_ball", "carpet"];
    let mut sum = vec![0f32; all.len()];
    for name in synthetic {
        for (s, m) in sum.iter_mut().zip(matte(&e, "lightdepth.CryptoObject", objects[name])) {
            *s += m;
        }
    }
    let alpha = &e.channels["A"];
    let worst = sum.iter().zip(alpha).map(|(s, a)| (s - a).abs()).fold(0f32, f32::max);
    assert!(worst < 1e-5, "synthetic mattes against alpha: worst {worst}");
    assert!(alpha.iter().filter(|&&a| a > 0.0 && a < 1.0).count() > 20, "the frame should have soft edges");
    // Gold is the gold ball's material only.
    assert_eq!(
        matte(&e, "lightdepth.CryptoMaterial", materials["gold"]),
        matte(&e, "lightdepth.CryptoObject", objects["gold_ball"])
    );
    assert!(matte(&e, "lightdepth.CryptoObject", objects["gold_ball"]).contains(&1.0));

    // The same render is the same file, byte for byte (the metadata's order included).
    let again = dir.join("again.exr");
    let status = Command::new(BIN)
        .args([
            "render",
            &scene,
            "--size",
            "96x54",
            "--spp",
            "16",
            "--cryptomatte",
            "-q",
            "-o",
            again.to_str().unwrap(),
        ])
        .status()
        .unwrap();
    assert!(status.success());
    assert!(
        std::fs::read(&out).unwrap() == std::fs::read(&again).unwrap(),
        "two renders of one frame with ID mattes differ"
    );

    // Without --cryptomatte the file has no ID layers.
    let plain = dir.join("p.exr");
    let status = Command::new(BIN)
        .args(["render", &scene, "--size", "16x9", "--spp", "1", "-q", "-o", plain.to_str().unwrap()])
        .status()
        .unwrap();
    assert!(status.success());
    let p = lightdepth::output::stitch::read_part(&plain).unwrap();
    assert!(
        !p.channels.keys().any(|c| c.starts_with("Crypto")) && !p.text.keys().any(|k| k.starts_with("cryptomatte/"))
    );
    let _ = std::fs::remove_dir_all(&dir);
}
