//! The fuzz targets: one per loader of untrusted input, each taking the bytes of one file. Shared
//! by the AFL++ binary (`fuzz/src/main.rs`, `make fuzz`) and by the replay of their corpus and
//! crashes in `make test` (`tests/fuzz_corpus.rs`), so that what was fuzzed is what is replayed.
//! A target returns normally for any input, an error being a normal outcome; a panic or an abort
//! (an allocation beyond the fuzzer's memory limit included) is a crash.

use std::path::{Path, PathBuf};

/// Every target: its name (the corpus folder under `fuzz/corpus/`) and the file name its input is
/// written to (loaders go by the extension).
pub const TARGETS: &[(&str, &str)] = &[
    ("scene", "scene.toml"),
    ("obj", "mesh.obj"),
    ("ply", "mesh.ply"),
    ("gltf", "mesh.gltf"),
    ("glb", "mesh.glb"),
    ("exr_map", "map.exr"),
    ("hdr_map", "map.hdr"),
    ("png_texture", "texture.png"),
    ("jpeg_texture", "texture.jpg"),
    ("resume", "frame.resume"),
    ("stitch_part", "part.exr"),
    ("correspondences", "points.csv"),
];

/// The folder a process writes its inputs to, made once, with the files of `base` (the small
/// scene in `tests/fixtures/fuzz/base/`) in it, which a fuzzed scene may name.
pub fn workdir(target: &str, base: &Path) -> PathBuf {
    let dir = std::env::temp_dir().join(format!("lightdepth-fuzz-{target}-{}", std::process::id()));
    std::fs::create_dir_all(&dir).expect("a temporary folder");
    for entry in std::fs::read_dir(base).expect("the base fixtures").flatten() {
        std::fs::copy(entry.path(), dir.join(entry.file_name())).expect("a copy of a base fixture");
    }
    dir
}

/// Run `target` on `data`, written to its file in `dir` (from [`workdir`]): whether it loaded
/// (`false`: refused with an error).
pub fn run(target: &str, dir: &Path, data: &[u8]) -> bool {
    let (_, file) = TARGETS.iter().find(|(t, _)| *t == target).expect("a known target");
    let path = dir.join(file);
    if std::fs::write(&path, data).is_err() {
        return false;
    }
    match target {
        // The scene's meshes and map are the small base fixtures beside it, when it names them.
        "scene" => lightdepth::scene::Scene::load(&path).is_ok_and(|scene| scene.load_map().is_ok()),
        "obj" | "ply" | "gltf" | "glb" => lightdepth::scene::mesh::load_file(&path).is_ok(),
        "exr_map" | "hdr_map" => {
            lightdepth::map::LightDepthMap::load(&lightdepth::map::MapSpec::new(&path), dir).is_ok()
        }
        "png_texture" | "jpeg_texture" => lightdepth::scene::texture::Texture::load(&path).is_ok(),
        "resume" => lightdepth::output::resume::read(&path).is_ok_and(|saved| saved.is_some()),
        "stitch_part" => lightdepth::output::stitch::read_part(&path).is_ok(),
        "correspondences" => lightdepth::map::calibrate::read_correspondences(&path).is_ok(),
        _ => unreachable!("{target} is in TARGETS"),
    }
}
