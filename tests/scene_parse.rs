//! The scene file: the examples parse, every field lands where it should, and every bad input
//! gets a message that says what and where.

use std::path::{Path, PathBuf};

use glam::{Vec2, Vec3};
use lightdepth::core::visibility::PrimClass;
use lightdepth::map::{LightDepthMap, MapTransform, Up};
use lightdepth::scene::camera::Camera;
use lightdepth::scene::material::Material;
use lightdepth::scene::{Lighting, PixelFilter, Scene, SupportEstimator};

const ROOT: &str = env!("CARGO_MANIFEST_DIR");

fn tmp_dir(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("lightdepth-scene-{}-{name}", std::process::id()));
    std::fs::create_dir_all(&d).unwrap();
    d
}

fn parse(text: &str) -> Result<Scene, String> {
    Scene::from_toml_str(text, Path::new("/virtual/scene.toml")).map_err(|e| e.to_string())
}

fn err(text: &str) -> String {
    match parse(text) {
        Ok(_) => panic!("expected an error for:\n{text}"),
        Err(e) => e,
    }
}

fn has(e: &str, needles: &[&str]) {
    for n in needles {
        assert!(e.contains(n), "'{e}' should mention '{n}'");
    }
}

#[test]
fn every_example_scene_parses_and_its_map_loads() {
    let mut n = 0;
    // The validation scenes parse too; their maps are not all shipped (the validation room's is
    // captured by `make accuracy` and the validation test), so only the shipped scenes' maps load.
    let dirs = [(Path::new(ROOT).join("scenes"), true), (Path::new(ROOT).join("scenes/validation"), false)];
    for (dir, with_map) in dirs {
        for entry in std::fs::read_dir(&dir).unwrap() {
            let p = entry.unwrap().path();
            if p.extension().is_some_and(|e| e == "toml") {
                let s = Scene::load(&p).unwrap_or_else(|e| panic!("{e}"));
                assert!(!s.meshes.is_empty() && !s.cameras.is_empty(), "{}", p.display());
                if with_map {
                    s.load_map().unwrap_or_else(|e| panic!("{e}"));
                }
                n += 1;
            }
        }
    }
    assert!(n >= 6, "{n} scenes");
}

#[test]
fn the_example_scene_says_what_it_means() {
    let s = Scene::load(&Path::new(ROOT).join("scenes/example.toml")).unwrap();
    assert_eq!(s.settings.lighting, Lighting::LightDepth);
    assert_eq!(s.settings.support_estimator, SupportEstimator::ControlVariate);
    assert_eq!(s.settings.filter, PixelFilter::Gaussian { radius: 1.5 });
    assert_eq!((s.settings.width, s.settings.height, s.settings.spp, s.settings.seed), (640, 360, 64, 1));
    let spec = s.map.as_ref().unwrap();
    assert_eq!(spec.transform.origin, Vec3::new(0.4, 0.2, 1.5));
    assert_eq!(spec.transform.up, Up::Z);
    let floor = s.meshes.iter().find(|m| m.name == "floor").unwrap();
    assert_eq!(floor.class, PrimClass::Support);
    assert!(floor.positions.iter().all(|p| p.z == 0.0 && p.x.abs() <= 2.0 && p.y.abs() <= 1.6));
    let env = s.meshes.iter().filter(|m| m.class == PrimClass::Environment).count();
    assert_eq!(env, 5);
    // The walls face into the room: geometric normals point towards the map origin.
    for m in s.meshes.iter().filter(|m| m.class != PrimClass::Synthetic) {
        let [a, b, c] = m.indices[0].map(|i| m.positions[i as usize]);
        let ng = (b - a).cross(c - a);
        assert!(ng.dot(spec.transform.origin - a) > 0.0, "{} faces out of the room", m.name);
    }
    let gold = s.meshes.iter().find(|m| m.name == "gold-ball").unwrap();
    assert!(gold.positions.iter().all(|p| ((*p - Vec3::new(0.9, -0.4, 0.3)).length() - 0.3).abs() < 1e-5));
    assert!(gold.normals.as_ref().unwrap().iter().all(|n| (n.length() - 1.0).abs() < 1e-5));
    assert!(matches!(s.materials[gold.material as usize], Material::Conductor { roughness, .. } if roughness == 0.25));
    assert_eq!(s.engine_inputs(s.settings.lighting).len(), s.meshes.len());
    assert_eq!(s.camera(None).unwrap().name, "main");
    assert!(matches!(s.camera(Some("dome")).unwrap().camera, Camera::Fisheye { .. }));
}

#[test]
fn equirect_camera_at_the_map_origin_reproduces_the_map() {
    let s = Scene::load(&Path::new(ROOT).join("scenes/example.toml")).unwrap();
    let map = s.load_map().unwrap().unwrap();
    let cam = s.camera(Some("capture")).unwrap().camera;
    check_reproduces(&map, &cam);

    // Also for a rotated, Y-up map and a camera given the same rotation and up.
    let text = r#"
        [map]
        radiance = "maps/room_blender5.exr"
        origin = [1.0, -2.0, 0.5]
        rotation = [10.0, 70.0, -20.0]
        up = "+Y"
        [[camera]]
        type = "equirect"
        position = [1.0, -2.0, 0.5]
        rotation = [10.0, 70.0, -20.0]
        up = "+Y"
        [[mesh]]
        shape = "sphere"
    "#;
    let s = Scene::from_toml_str(text, &Path::new(ROOT).join("scenes/virtual.toml")).unwrap();
    let map = s.load_map().unwrap().unwrap();
    check_reproduces(&map, &s.camera(None).unwrap().camera);
}

fn check_reproduces(map: &LightDepthMap, cam: &Camera) {
    let (w, h) = (map.width(), map.height());
    for y in 0..h {
        for x in 0..w {
            let film = Vec2::new((x as f32 + 0.5) / w as f32, (y as f32 + 0.5) / h as f32);
            let ray = cam.generate_ray(film, w as f32 / h as f32).unwrap();
            assert_eq!(ray.org, map.transform().origin);
            assert_eq!(map.pixel_of_dir(ray.dir), (x, y));
            let want = map.pixel_radiance(x, y);
            assert_eq!(map.radiance_dir_nearest(ray.dir), want);
            let got = map.radiance_dir(ray.dir);
            assert!((got - want).abs().max_element() <= 1e-3 * want.max_element() + 1e-6, "({x},{y}): {got} vs {want}");
        }
    }
}

#[test]
fn toml_errors_have_line_and_column() {
    let e = err("[render]\nwidth = 100\nheight = \n");
    has(&e, &["/virtual/scene.toml:3:"]);
    let e = err("[render]\nwidth = \"big\"\n");
    has(&e, &["/virtual/scene.toml:2:9", "\"big\"", "expected u32"]);
    let e = err("[render]\nwidht = 100\n");
    has(&e, &["/virtual/scene.toml:2:1", "widht"]);
    let e = err("[render]\nlighting = \"cartoon\"\n");
    has(&e, &["scene.toml:2:12", "cartoon", "light-depth, directional, full"]);
    let e = err("[render]\nfilter = \"mitchell\"\n");
    has(&e, &["scene.toml:2:", "box, gaussian, blackman-harris"]);
    let e = err("[render]\nsampler = \"halton\"\n");
    has(&e, &["scene.toml:2:11", "halton", "sobol, independent"]);
    let e = err("[map]\nradiance = \"x.exr\"\nup = \"-X\"\n");
    has(&e, &["scene.toml:3:", "-X", "+Z"]);
}

#[test]
fn unknown_names_list_the_valid_ones() {
    let e = err("[[mesh]]\nshape = \"sphere\"\nclass = \"floor\"\n");
    has(&e, &["scene.toml:3:9", "floor", "synthetic, support, environment"]);
    let e = err("[materials.m]\ntype = \"plastic\"\n");
    has(&e, &["scene.toml:2:8", "plastic", "diffuse, conductor, dielectric, mirror, emissive"]);
    let e = err("[materials.m]\ntype = \"diffuse\"\nior = 1.5\n");
    has(&e, &["material 'm'", "'ior' does not apply", "albedo"]);
    let e = err("[materials.m]\ntype = \"conductor\"\npreset = \"brass\"\n");
    has(&e, &["scene.toml:3:", "brass", "gold, silver, copper, aluminium"]);
    let e = err(
        "[materials.red]\ntype = \"diffuse\"\n[materials.blue]\ntype = \"diffuse\"\n[[mesh]]\nshape = \"sphere\"\nmaterial = \"green\"\n",
    );
    has(&e, &["scene.toml:7:12", "green", "blue, red"]);
    let e = err("[[mesh]]\nshape = \"cone\"\n");
    has(&e, &["scene.toml:2:", "cone", "sphere, quad, rect, box, disk"]);
    let e = err("[[mesh]]\nshape = \"box\"\nradius = 2\nmin=[0,0,0]\nmax=[1,1,1]\n");
    has(&e, &["'radius' does not apply to a box"]);
    let e = err("[[camera]]\ntype = \"orthographic\"\n");
    has(&e, &["scene.toml:2:8", "orthographic", "perspective, equirect, fisheye"]);
    let e = err("[[camera]]\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,0,0]\n");
    has(&e, &["scene.toml:4:11", "look_at", "equals position"]);

    let s = parse("[[camera]]\nname = \"a\"\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [1,0,0]\n[[camera]]\nname = \"b\"\ntype = \"equirect\"\nposition = [0,0,0]\n").unwrap();
    let e = s.camera(Some("c")).unwrap_err().to_string();
    has(&e, &["scene.toml", "'c'", "a, b"]);
    let e = parse("").unwrap().camera(None).unwrap_err().to_string();
    has(&e, &["no [[camera]]"]);
}

#[test]
fn bad_meshes_name_the_mesh_and_the_first_bad_index() {
    let dir = tmp_dir("badmesh");
    std::fs::write(dir.join("nan.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv nan 1 0\nf 1 2 3\nf 2 4 3\n").unwrap();
    std::fs::write(
        dir.join("oob.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n3 0 2 7\n",
    )
    .unwrap();
    let file = dir.join("scene.toml");
    let load = |text: &str| {
        std::fs::write(&file, text).unwrap();
        Scene::load(&file).map(|_| ()).unwrap_err().to_string()
    };
    let e = load("[[mesh]]\nname = \"bad-obj\"\nfile = \"nan.obj\"\n");
    // An OBJ's is at its line and by the file's numbering (tobj renumbers the vertices).
    has(&e, &["mesh 'bad-obj'", "nan.obj:4: vertex 4 is not finite: [NaN, 1, 0]", "(mesh vertex 3)"]);
    let e = load("[[mesh]]\nname = \"bad-ply\"\nfile = \"oob.ply\"\n");
    // A PLY's is the face as written, at its line (ASCII).
    has(&e, &["mesh 'bad-ply'", "oob.ply:14: face 1: vertex index 7 is out of range: expected 0 to 2"]);
    // A double beyond f32 is reported as read (inf), before a transform turns it into NaNs.
    std::fs::write(
        dir.join("far.ply"),
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty double x\nproperty double y\nproperty double z\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0\n1e300 0 0\n0 1 0\n3 0 1 2\n",
    )
    .unwrap();
    let e = load("[[mesh]]\nname = \"far\"\nfile = \"far.ply\"\nrotate = [0, 0, 30]\n");
    has(&e, &["mesh 'far'", "vertex 1 is not finite: [inf, 0, 0] before the mesh's transform", "±3.4e38"]);
    // Meshes the ray engines would skip whole (every triangle degenerate) rendered as nothing.
    std::fs::write(dir.join("line.obj"), "v 0 0 0\nv 1 0 0\nv 2 0 0\nf 1 2 3\nf 1 1 2\n").unwrap();
    std::fs::write(dir.join("huge.obj"), "v 0 0 0\nv 1e38 0 0\nv 0 1e38 0\nf 1 2 3\n").unwrap();
    for (name, what) in [
        ("line", "file = \"line.obj\""),
        ("huge", "file = \"huge.obj\""),
        ("collinear", "shape = \"quad\"\ncorners = [[0,0,0],[1,0,0],[2,0,0],[3,0,0]]"),
        ("giant", "shape = \"sphere\"\nradius = 1e37"),
    ] {
        let e = load(&format!("[[mesh]]\nname = \"{name}\"\n{what}\n"));
        has(&e, &["scene.toml:1:1", &format!("mesh '{name}'"), "triangles are degenerate", "triangle 0"]);
    }
    // A negative side mirrored a quad to face away from its normal; a zero one flattened it.
    for size in ["[-1, 1]", "[2, 0]", "[inf, 1]", "[1, nan]"] {
        let e = load(&format!("[[mesh]]\nname = \"card\"\nshape = \"quad\"\nnormal = [0, 0, 1]\nsize = {size}\n"));
        has(&e, &["scene.toml:5:8", "mesh 'card'", "quad size = [", "width and height > 0"]);
    }
    let e = load("[[mesh]]\nname = \"nan-ball\"\nshape = \"sphere\"\ncenter = [nan, 0, 0]\n");
    has(&e, &["scene.toml:4:10", "mesh 'nan-ball'", "center = [NaN, 0, 0]", "finite"]);
    let e = load("[[mesh]]\nfile = \"meshes/missing.obj\"\n");
    has(
        &e,
        &["scene.toml:2:8", "meshes/missing.obj", "not found", &dir.join("meshes/missing.obj").display().to_string()],
    );
    // A folder in a file's place is called one (it was reported as "not found").
    std::fs::create_dir_all(dir.join("folder.obj")).unwrap();
    let e = load("[[mesh]]\nfile = \"folder.obj\"\n");
    has(
        &e,
        &[
            "scene.toml:2:8",
            "mesh file 'folder.obj' is a folder, not a file",
            &dir.join("folder.obj").display().to_string(),
        ],
    );
    std::fs::write(&file, "[map]\nradiance = \"folder.obj\"\n").unwrap();
    let e = Scene::load(&file).unwrap().load_map().unwrap_err().to_string();
    has(&e, &["scene.toml", "[map]", "map file 'folder.obj' is a folder, not a file"]);
    // Missing map files are reported when the map is loaded.
    std::fs::write(&file, "[map]\nradiance = \"maps/none.exr\"\n").unwrap();
    let s = Scene::load(&file).unwrap();
    let e = s.load_map().unwrap_err().to_string();
    has(&e, &["scene.toml", "[map]", "maps/none.exr", &dir.join("maps/none.exr").display().to_string()]);
    // The scene file itself.
    let e = Scene::load(&dir.join("nope.toml")).unwrap_err().to_string();
    has(&e, &["nope.toml", "cannot be read"]);
}

#[test]
fn procedural_segment_counts_are_bounded() {
    // A mistyped count (4294967295) used to try to allocate billions of vertices and abort the
    // process; counts below the shape's minimum were silently raised to it.
    for (shape, key, value) in [
        ("sphere", "segments", "0"),
        ("sphere", "segments", "4097"),
        ("sphere", "segments", "4294967295"),
        ("sphere", "rings", "1"),
        ("sphere", "rings", "4294967295"),
        ("disk", "segments", "2"),
        ("disk", "segments", "4294967295"),
    ] {
        let e = err(&format!("[[mesh]]\nname = \"m\"\nshape = \"{shape}\"\n{key} = {value}\n"));
        has(&e, &["scene.toml:4:", "mesh 'm'", &format!("{shape} {key} = {value}"), "to 4096"]);
    }
    // The bounds themselves are fine, and the default rings of a 3-segment sphere are 2.
    parse("[[mesh]]\nshape = \"sphere\"\nsegments = 3\n").unwrap();
    parse("[[mesh]]\nshape = \"sphere\"\nsegments = 4096\nrings = 2\n").unwrap();
    parse("[[mesh]]\nshape = \"disk\"\nsegments = 4096\n").unwrap();
}

#[test]
fn mesh_files_load_in_every_format() {
    let dir = tmp_dir("formats");
    // One quad (two triangles) in each format, z = 0, normal +Z, texture coordinates (x, y) in
    // OBJ's and Blender's convention (v up; glTF writes 1 − v, its origin being top-left).
    std::fs::write(
        dir.join("q.obj"),
        "v 0 0 0\nv 1 0 0\nv 1 1 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 1 1\nvt 0 1\nvn 0 0 1\nf 1/1/1 2/2/1 3/3/1 4/4/1\n",
    )
    .unwrap();
    let ply = "ply\nformat ascii 1.0\nelement vertex 4\nproperty float x\nproperty float y\nproperty float z\nproperty float nx\nproperty float ny\nproperty float nz\nproperty float s\nproperty float t\nelement face 1\nproperty list uchar int vertex_indices\nend_header\n0 0 0 0 0 1 0 0\n1 0 0 0 0 1 1 0\n1 1 0 0 0 1 1 1\n0 1 0 0 0 1 0 1\n4 0 1 2 3\n";
    std::fs::write(dir.join("q.ply"), ply).unwrap();
    {
        use std::io::Write;
        let f = std::fs::File::create(dir.join("q.ply.gz")).unwrap();
        let mut gz = flate2::write::GzEncoder::new(f, flate2::Compression::default());
        gz.write_all(ply.as_bytes()).unwrap();
        gz.finish().unwrap();
    }
    // glTF with an external buffer: 4 positions (48 bytes) + 6 u16 indices (12 bytes).
    let mut bin = Vec::new();
    for p in [[0f32, 0., 0.], [1., 0., 0.], [1., 1., 0.], [0., 1., 0.]] {
        for c in p {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    for i in [0u16, 1, 2, 0, 2, 3] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    for uv in [[0f32, 1.], [1., 1.], [1., 0.], [0., 0.]] {
        for c in uv {
            bin.extend_from_slice(&c.to_le_bytes());
        }
    }
    std::fs::write(dir.join("q.bin"), &bin).unwrap();
    let gltf = r#"{"asset":{"version":"2.0"},"scene":0,"scenes":[{"nodes":[0]}],
      "nodes":[{"mesh":0,"translation":[0,0,2]}],
      "meshes":[{"primitives":[{"attributes":{"POSITION":0,"TEXCOORD_0":2},"indices":1}]}],
      "buffers":[{"uri":"q.bin","byteLength":92}],
      "bufferViews":[{"buffer":0,"byteOffset":0,"byteLength":48},{"buffer":0,"byteOffset":48,"byteLength":12},
                     {"buffer":0,"byteOffset":60,"byteLength":32}],
      "accessors":[{"bufferView":0,"componentType":5126,"count":4,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
                   {"bufferView":1,"componentType":5123,"count":6,"type":"SCALAR"},
                   {"bufferView":2,"componentType":5126,"count":4,"type":"VEC2"}]}"#;
    std::fs::write(dir.join("q.gltf"), gltf).unwrap();
    let text = r#"
        [[mesh]]
        file = "q.obj"
        translate = [10, 0, 0]
        [[mesh]]
        file = "q.ply"
        class = "support"
        rotate = [0, 0, 90]
        [[mesh]]
        file = "q.ply.gz"
        scale = [2, 3, 1]
        [[mesh]]
        file = "q.gltf"
        class = "environment"
    "#;
    std::fs::write(dir.join("s.toml"), text).unwrap();
    let s = Scene::load(&dir.join("s.toml")).unwrap();
    assert_eq!(s.meshes.len(), 4);
    for m in &s.meshes {
        assert_eq!(m.indices.len(), 2, "{}", m.name);
        let [a, b, c] = m.indices[0].map(|i| m.positions[i as usize]);
        assert!((b - a).cross(c - a).z > 0.0, "{} winding", m.name);
    }
    assert_eq!(s.meshes[0].name, "q#0");
    assert!(s.meshes[0].positions.iter().all(|p| p.x >= 10.0 && p.x <= 11.0));
    assert!(s.meshes[0].normals.as_ref().unwrap().iter().all(|n| (*n - Vec3::Z).length() < 1e-6));
    // 90° about Z: (1, 0, 0) → (0, 1, 0).
    assert!(s.meshes[1].positions.iter().any(|p| (*p - Vec3::new(0.0, 1.0, 0.0)).length() < 1e-6));
    assert_eq!(s.meshes[1].class, PrimClass::Support);
    assert!(s.meshes[2].positions.iter().any(|p| (*p - Vec3::new(2.0, 3.0, 0.0)).length() < 1e-6));
    assert!(s.meshes[3].positions.iter().all(|p| p.z == 2.0), "glTF node translation");
    assert_eq!(s.meshes[3].class, PrimClass::Environment);
    // Every format's texture coordinates arrive as (x, y) of the untransformed quad.
    let untransformed: [fn(Vec3) -> (f32, f32); 4] =
        [|p| (p.x - 10.0, p.y), |p| (p.y, -p.x), |p| (p.x / 2.0, p.y / 3.0), |p| (p.x, p.y)];
    for (m, original) in s.meshes.iter().zip(untransformed) {
        let uvs = m.uvs.as_ref().unwrap_or_else(|| panic!("{}: no texture coordinates", m.name));
        for (p, uv) in m.positions.iter().zip(uvs) {
            let (x, y) = original(*p);
            assert!((uv.x - x).abs() < 1e-5 && (uv.y - y).abs() < 1e-5, "{}: uv {uv} at {p}", m.name);
        }
    }
    // Meshes without a material share an automatic grey "default".
    assert_eq!(s.material_names, vec!["default".to_string()]);
    assert!(s.meshes.iter().all(|m| m.material == 0));
}

#[test]
fn malformed_gltf_accessors_are_named_not_panicked_on() {
    let dir = tmp_dir("gltf-accessors");
    // One triangle: 3 positions (36 bytes) and 3 u16 indices (6 bytes, padded to 8).
    let mut bin = Vec::new();
    for c in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
        bin.extend_from_slice(&c.to_le_bytes());
    }
    for i in [0u16, 1, 2, 0] {
        bin.extend_from_slice(&i.to_le_bytes());
    }
    std::fs::write(dir.join("t.bin"), &bin).unwrap();
    // The file with `edit` applied to its JSON text: (what to replace, with what).
    let gltf = |edit: (&str, &str)| {
        r#"{"asset":{"version":"2.0"},"scenes":[{"nodes":[0]}],"nodes":[{"mesh":0}],
          "meshes":[{"primitives":[{"attributes":{"POSITION":0},"indices":1}]}],
          "buffers":[{"uri":"t.bin","byteLength":44}],
          "bufferViews":[{"buffer":0,"byteLength":36},{"buffer":0,"byteOffset":36,"byteLength":6}],
          "accessors":[{"bufferView":0,"componentType":5126,"count":3,"type":"VEC3","min":[0,0,0],"max":[1,1,0]},
                       {"bufferView":1,"componentType":5123,"count":3,"type":"SCALAR"}]}"#
            .replace(edit.0, edit.1)
    };
    let file = dir.join("scene.toml");
    let load = |name: &str, text: String| {
        std::fs::write(dir.join(name), text).unwrap();
        std::fs::write(&file, format!("[[mesh]]\nname = \"t\"\nfile = \"{name}\"\n")).unwrap();
        Scene::load(&file).map(|s| s.meshes[0].indices.len())
    };
    assert_eq!(load("ok.gltf", gltf(("", ""))).unwrap(), 1);
    // Each of these panicked inside the gltf crate (exit 101), was read silently as other
    // bytes, or was reported as a primitive "without positions".
    for (name, edit, needles) in [
        (
            "stride.gltf",
            (r#""byteLength":36}"#, r#""byteLength":36,"byteStride":4}"#),
            &["accessor 0 (POSITION)", "byteStride 4", "12-byte"][..],
        ),
        (
            "float-indices.gltf",
            (r#""componentType":5123"#, r#""componentType":5126"#),
            &["accessor 1 (indices)", "F32", "U16 or U32"][..],
        ),
        (
            "no-accessor.gltf",
            (r#""POSITION":0"#, r#""POSITION":9"#),
            &["attributes.POSITION", "accessor 9 does not exist"][..],
        ),
        (
            "index-count.gltf",
            (r#""count":3,"type":"SCALAR""#, r#""count":1000,"type":"SCALAR""#),
            &["accessor 1 (indices)", "1000 elements", "need 2000 bytes", "holds 6"][..],
        ),
        (
            "vec2.gltf",
            (r#""type":"VEC3""#, r#""type":"VEC2""#),
            &["accessor 0 (POSITION)", "Vec2 of F32", "expected Vec3 of F32"][..],
        ),
        (
            "count.gltf",
            (r#""count":3,"type":"VEC3""#, r#""count":30,"type":"VEC3""#),
            &["accessor 0 (POSITION)", "30 elements", "holds 36"][..],
        ),
        (
            "view.gltf",
            (r#""byteLength":36}"#, r#""byteLength":3600}"#),
            &["buffer view 0 ends at byte 3600", "buffer 0 (44 bytes)"][..],
        ),
    ] {
        let e = load(name, gltf(edit)).map(|_| ()).unwrap_err().to_string();
        has(&e, &["scene.toml:3:8", "mesh 't'", name]);
        has(&e, needles);
    }
    // The same triangle as a binary .glb (JSON chunk, then the buffer as the BIN chunk).
    let json = gltf((r#""uri":"t.bin","#, "")).into_bytes();
    let pad = |mut v: Vec<u8>, with: u8| {
        v.resize(v.len().div_ceil(4) * 4, with);
        v
    };
    let (json, blob) = (pad(json, b' '), pad(bin.clone(), 0));
    let mut glb = Vec::new();
    glb.extend_from_slice(b"glTF");
    glb.extend_from_slice(&2u32.to_le_bytes());
    glb.extend_from_slice(&(12 + 8 + json.len() as u32 + 8 + blob.len() as u32).to_le_bytes());
    for (kind, chunk) in [(b"JSON", &json), (b"BIN\0", &blob)] {
        glb.extend_from_slice(&(chunk.len() as u32).to_le_bytes());
        glb.extend_from_slice(kind);
        glb.extend_from_slice(chunk);
    }
    std::fs::write(dir.join("t.glb"), &glb).unwrap();
    std::fs::write(&file, "[[mesh]]\nfile = \"t.glb\"\n").unwrap();
    let s = Scene::load(&file).unwrap();
    assert_eq!((s.meshes[0].positions.len(), s.meshes[0].indices.len()), (3, 1));
}

#[test]
fn map_table_and_render_defaults() {
    let s = parse("[map]\nradiance = \"r.hdr\"\ndepth = \"d.exr\"\nscale = 2\nup = \"+Y\"\nfar = 50\nintensity = 0.5\nrotation = [0, 0, 90]\n").unwrap();
    let m = s.map.unwrap();
    assert_eq!(m.radiance, PathBuf::from("r.hdr"));
    assert_eq!(m.depth, Some(PathBuf::from("d.exr")));
    assert_eq!((m.far, m.intensity, m.transform.scale, m.transform.up), (Some(50.0), 0.5, 2.0, Up::Y));
    let t = MapTransform::new(Vec3::ZERO, Vec3::new(0.0, 0.0, 90.0), 2.0, Up::Y);
    assert!((m.transform.ltw_point(Vec3::X) - t.ltw_point(Vec3::X)).length() < 1e-6);
    let r = parse("").unwrap().settings;
    assert_eq!((r.max_bounces, r.rr_depth, r.clamp_indirect), (8, 3, None));
    let e = err("[map]\nradiance = \"r.exr\"\nscale = 0\n");
    has(&e, &["scale"]);
    // A NaN angle is reported as the angles written, not as the quaternion made from them.
    let e = err("[map]\nradiance = \"r.exr\"\nrotation = [nan, 0, 90]\n");
    has(&e, &["scene.toml", "[map] rotation = [NaN, 0, 90]", "Euler angles in degrees"]);
    let e = err("[[camera]]\nname = \"pano\"\ntype = \"equirect\"\nposition = [0, 0, 1]\nrotation = [0, inf, 0]\n");
    has(&e, &["scene.toml:5:12", "camera 'pano'", "rotation = [0, inf, 0]", "Euler angles in degrees"]);
    let e = err("[render]\nspp = 0\n");
    has(&e, &["spp"]);
    let r = parse("[render]\nfilter = \"blackman-harris\"\nfilter_radius = 2\nclamp_indirect = 20\naccel = \"bvh\"\n")
        .unwrap()
        .settings;
    assert_eq!(r.filter, PixelFilter::BlackmanHarris { radius: 2.0 });
    assert_eq!(r.clamp_indirect, Some(20.0));
    let frosted = parse("[materials.g]\ntype = \"dielectric\"\nior = 1.4\nroughness = 0.3\n").unwrap();
    assert!(frosted.materials.contains(&Material::Dielectric { ior: 1.4, roughness: 0.3 }));
    // A negative strength is refused as itself (it made radiance = 1 read as "radiance = -2",
    // and a negative radiance with it passed as positive).
    for (radiance, strength) in [("1", "-2"), ("-1", "-1"), ("0", "nan"), ("1", "inf")] {
        let e = err(&format!("[materials.l]\ntype = \"emissive\"\nradiance = {radiance}\nstrength = {strength}\n"));
        has(
            &e,
            &["scene.toml:4:12", "material 'l'", &format!("strength = {}", strength.replace("nan", "NaN")), ">= 0"],
        );
    }
    let e = err("[materials.l]\ntype = \"emissive\"\nradiance = 3e38\n");
    has(&e, &["material 'l'", "radiance = [3", "[0, 1e16]"]);
    let e = err("[materials.l]\ntype = \"emissive\"\nradiance = 1e10\nstrength = 1e10\n");
    has(&e, &["material 'l'", "radiance = [10000000000000000000", "[0, 1e16]"]);
    let e = err("[materials.g]\ntype = \"dielectric\"\nroughness = 2\n");
    has(&e, &["material 'g'", "roughness = 2", "[0, 1]"]);
    assert_eq!(parse("").unwrap().settings.passes, lightdepth::scene::Passes::All);
    assert_eq!(parse("[render]\npasses = \"beauty\"\n").unwrap().settings.passes, lightdepth::scene::Passes::Beauty);
    has(&err("[render]\npasses = \"rgb\"\n"), &["scene.toml:2:", "rgb", "all, beauty"]);
    assert_eq!(parse("").unwrap().settings.caustic_roughness, None);
    assert_eq!(parse("[render]\ncaustic_roughness = 0.5\n").unwrap().settings.caustic_roughness, Some(0.5));
    for bad in ["0", "-0.1", "1.5", "nan"] {
        let e = err(&format!("[render]\ncaustic_roughness = {bad}\n"));
        has(&e, &["caustic_roughness", "(0, 1]"]);
    }
    use lightdepth::scene::LightPatches;
    assert_eq!(parse("").unwrap().settings.light_patches, LightPatches::Surface);
    assert_eq!(parse("[render]\nlight_patches = \"facing\"\n").unwrap().settings.light_patches, LightPatches::Facing);
    has(&err("[render]\nlight_patches = \"flat\"\n"), &["scene.toml:2:", "flat", "surface, facing"]);
}

#[test]
fn truncated_and_garbled_files_give_errors_not_panics() {
    let text = std::fs::read_to_string(Path::new(ROOT).join("scenes/example.toml")).unwrap();
    let file = Path::new(ROOT).join("scenes/example.toml");
    let mut errors = 0;
    for cut in (0..text.len()).step_by(37) {
        if !text.is_char_boundary(cut) {
            continue;
        }
        match Scene::from_toml_str(&text[..cut], &file) {
            Ok(s) => {
                let _ = s.camera(None);
            }
            Err(e) => {
                errors += 1;
                assert!(e.to_string().contains("example.toml"), "{e}");
            }
        }
        // Swap a digit for a letter in the rest of the file.
        let garbled: String =
            text.chars().enumerate().map(|(i, c)| if i == cut && c.is_ascii_digit() { 'x' } else { c }).collect();
        let _ = Scene::from_toml_str(&garbled, &file);
    }
    assert!(errors > 0);
}

#[test]
fn camera_lenses_parse_and_bad_ones_are_named() {
    use lightdepth::scene::camera::{FovAxis, ThinLens};
    let cam = |extra: &str| {
        format!("[[camera]]\nname = \"shot\"\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,3,4]\n{extra}")
    };
    let parsed = |extra: &str| parse(&cam(extra)).unwrap().cameras[0].camera;
    // A 35 mm lens on a Super 35 back (24.89 mm) at f/2.8, scene in centimetres, focused on
    // look_at (5 units away) unless told otherwise.
    match parsed("focal_length = 35.0\nsensor_width = 24.89\nfstop = 2.8\nunit_scale = 0.01\n") {
        Camera::Perspective { fov_deg, fov_axis, lens: Some(ThinLens { radius, focus_distance }), .. } => {
            assert!((fov_deg - 2.0 * (24.89f32 / 70.0).atan().to_degrees()).abs() < 1e-4, "{fov_deg}");
            assert_eq!(fov_axis, FovAxis::Horizontal);
            assert!((radius - 35.0 / 5.6 * 0.1).abs() < 1e-5, "{radius}");
            assert_eq!(focus_distance, 5.0);
        }
        c => panic!("{c:?}"),
    }
    match parsed("fov = 40\nfov_axis = \"horizontal\"\naperture_radius = 0.02\nfocus_distance = 2.5\n") {
        Camera::Perspective { fov_deg: 40.0, fov_axis: FovAxis::Horizontal, lens: Some(l), .. } => {
            assert_eq!(l, ThinLens { radius: 0.02, focus_distance: 2.5 })
        }
        c => panic!("{c:?}"),
    }
    // A 36 mm back by default; aperture_radius = 0 is a pinhole that keeps its focus setting.
    match parsed("focal_length = 50\naperture_radius = 0\nfocus_distance = 3\n") {
        Camera::Perspective { fov_deg, lens: None, .. } => assert!((fov_deg - 39.5978).abs() < 1e-3),
        c => panic!("{c:?}"),
    }
    let bad = [
        ("fov = 40\nfocal_length = 50\n", "either fov or focal_length"),
        ("sensor_width = 36\n", "sensor_width, sensor_height and sensor_fit need focal_length"),
        ("sensor_fit = \"auto\"\n", "need focal_length"),
        ("focal_length = 50\nsensor_fit = \"vertical\"\nsensor_width = 36\n", "spans sensor_height"),
        ("focal_length = 50\nsensor_height = 24\n", "sensor_height goes with sensor_fit = \"vertical\""),
        ("focal_length = 50\nfov_axis = \"vertical\"\n", "fov_axis goes with fov"),
        ("fstop = 2\n", "fstop needs focal_length"),
        ("focal_length = 50\nfstop = 2\naperture_radius = 0.1\n", "either aperture_radius or fstop"),
        ("focus_distance = 2\n", "focus_distance needs an aperture"),
        ("unit_scale = 0.01\n", "unit_scale only converts fstop"),
        ("aperture_radius = -0.1\n", "aperture_radius = -0.1: expected a finite radius >= 0"),
        ("focal_length = 0\n", "focal_length = 0: expected a finite number > 0"),
        (
            "aperture_radius = 0.1\nfocus_distance = -1\n",
            "focus_distance = -1: expected a distance from 1e-6 to 1e10 scene units",
        ),
        ("focal_length = 50\nfstop = 0\n", "fstop = 0"),
        ("focal_length = 50\nfstop = 2\naperture_radius = 0\n", "either aperture_radius or fstop"),
        ("aperture_radius = 0.1\nunit_scale = 0.01\n", "aperture_radius is in scene units already"),
        ("focal_length = 1e-7\n", "gives a field of view of 180 degrees"),
    ];
    for (extra, needle) in bad {
        let e = err(&cam(extra));
        // At the field, written from line 6 on (camera_values_are_reported_at_their_line
        // checks the lines), not at the table on line 1.
        has(&e, &["scene.toml:", "camera 'shot'", needle]);
        assert!(!e.contains("scene.toml:1:"), "{e}");
    }
    // Blender's sensor fits: Auto spans the larger image dimension, Vertical the sensor height.
    match parsed("focal_length = 50\nsensor_fit = \"auto\"\n") {
        Camera::Perspective { fov_deg, fov_axis: FovAxis::Larger, .. } => assert!((fov_deg - 39.5978).abs() < 1e-3),
        c => panic!("{c:?}"),
    }
    match parsed("focal_length = 50\nsensor_fit = \"vertical\"\nsensor_height = 24\n") {
        Camera::Perspective { fov_deg, fov_axis: FovAxis::Vertical, .. } => {
            assert!((fov_deg - 2.0 * (12.0f32 / 50.0).atan().to_degrees()).abs() < 1e-3)
        }
        c => panic!("{c:?}"),
    }
    has(&err(&cam("focal_length = 50\nsensor_fit = \"diagonal\"\n")), &["scene.toml:7:14", "'diagonal'", "\"auto\""]);
    // A bad fov_axis is pointed at where it is written.
    has(
        &err(&cam("fov_axis = \"diagonal\"\n")),
        &["scene.toml:6:12", "'diagonal'", "expected \"vertical\" or \"horizontal\""],
    );
    let e = err("[[camera]]\ntype = \"fisheye\"\nposition = [0,0,0]\nlook_at = [0,0,1]\naperture_radius = 0.1\n");
    has(&e, &["'aperture_radius' does not apply to a fisheye camera"]);
    let e = err("[[camera]]\ntype = \"equirect\"\nposition = [0,0,0]\nfocal_length = 20\n");
    has(&e, &["'focal_length' does not apply to an equirect camera"]);
}

#[test]
fn albedo_textures_load_once_and_bad_ones_are_named() {
    let dir = tmp_dir("textures");
    image::RgbImage::from_raw(2, 1, vec![255, 128, 0, 10, 20, 30]).unwrap().save(dir.join("t.png")).unwrap();
    std::fs::write(dir.join("broken.png"), b"not an image").unwrap();
    let quad = "[[mesh]]\nshape = \"quad\"\ncorners = [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]\nmaterial = \"a\"\n";
    let load = |text: &str| {
        std::fs::write(dir.join("s.toml"), text).unwrap();
        Scene::load(&dir.join("s.toml")).map_err(|e| e.to_string())
    };
    let s = load(&format!(
        "[materials.a]\ntype = \"diffuse\"\nalbedo_texture = \"t.png\"\n[materials.b]\ntype = \"diffuse\"\nalbedo = 0.5\nalbedo_texture = \"t.png\"\n{quad}"
    ))
    .unwrap();
    assert_eq!(s.textures.len(), 1, "one file, loaded once");
    assert!(matches!(s.materials[0], Material::Diffuse { albedo, texture: Some(0) } if albedo == Vec3::ONE));
    assert!(matches!(s.materials[1], Material::Diffuse { albedo, texture: Some(0) } if albedo == Vec3::splat(0.5)));

    let e = load(&format!("[materials.a]\ntype = \"diffuse\"\nalbedo_texture = \"nope.png\"\n{quad}")).unwrap_err();
    has(&e, &["s.toml:3:18", "texture file 'nope.png' not found", "nope.png"]);
    let e = load(&format!("[materials.a]\ntype = \"diffuse\"\nalbedo_texture = \"broken.png\"\n{quad}")).unwrap_err();
    has(&e, &["s.toml:3:18", "material 'a'", "broken.png", "cannot"]);
    let e = load(&format!("[materials.a]\ntype = \"diffuse\"\nalbedo = 2\nalbedo_texture = \"t.png\"\n{quad}"))
        .unwrap_err();
    has(&e, &["material 'a'", "reaches 2", "≤ 1"]);
    let e = load("[materials.a]\ntype = \"mirror\"\nalbedo_texture = \"t.png\"\n").unwrap_err();
    has(&e, &["'albedo_texture' does not apply to type 'mirror'"]);
    // A mesh file without texture coordinates cannot take a texture.
    std::fs::write(dir.join("bare.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n").unwrap();
    let e = load("[materials.a]\ntype = \"diffuse\"\nalbedo_texture = \"t.png\"\n[[mesh]]\nname = \"bare\"\nfile = \"bare.obj\"\nmaterial = \"a\"\n")
        .unwrap_err();
    has(&e, &["s.toml:7:12", "mesh 'bare'", "material 'a'", "no texture coordinates"]);
    // One that has them, but not all finite, is told so (it used to read as having none).
    std::fs::write(dir.join("nan-uv.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt nan 0\nvt 0 1\nf 1/1 2/2 3/3\n")
        .unwrap();
    let e = load("[materials.a]\ntype = \"diffuse\"\nalbedo_texture = \"t.png\"\n[[mesh]]\nname = \"nan-uv\"\nfile = \"nan-uv.obj\"\nmaterial = \"a\"\n")
        .unwrap_err();
    has(
        &e,
        &[
            "s.toml:7:12",
            "mesh 'nan-uv'",
            "material 'a'",
            "texture coordinates are unusable",
            "texture coordinate 1 is not finite",
        ],
    );
    // Without a texture such coordinates are dropped, as before.
    let s = Scene::load(&{
        std::fs::write(dir.join("s2.toml"), "[[mesh]]\nfile = \"nan-uv.obj\"\n").unwrap();
        dir.join("s2.toml")
    })
    .unwrap();
    assert!(s.meshes[0].uvs.is_none());
}

#[test]
fn adaptive_sampling_settings() {
    use lightdepth::scene::AdaptiveSampling;
    assert_eq!(parse("").unwrap().settings.adaptive, None);
    let s = parse("[render]\nnoise_threshold = 0.01\n").unwrap();
    assert_eq!(s.settings.adaptive, Some(AdaptiveSampling { threshold: 0.01, min_spp: 16 }));
    let s = parse("[render]\nnoise_threshold = 0.005\nadaptive_min_spp = 4\n").unwrap();
    assert_eq!(s.settings.adaptive, Some(AdaptiveSampling { threshold: 0.005, min_spp: 4 }));
    has(&err("[render]\nnoise_threshold = -1\n"), &["scene.toml", "noise_threshold = -1", "> 0"]);
    has(&err("[render]\nnoise_threshold = 0.01\nadaptive_min_spp = 0\n"), &["adaptive_min_spp = 0"]);
    has(&err("[render]\nadaptive_min_spp = 8\n"), &["adaptive_min_spp needs noise_threshold"]);
}

#[test]
fn stereo_panoramas_parse_and_bad_ones_are_named() {
    use lightdepth::scene::camera::{Stereo, StereoLayout};
    let cam = |extra: &str| format!("[[camera]]\nname = \"vr\"\ntype = \"equirect\"\nposition = [0,0,1.6]\n{extra}");
    match parse(&cam("stereo = \"top-bottom\"\n")).unwrap().cameras[0].camera {
        Camera::Equirect { stereo: Some(s), .. } => {
            assert_eq!(
                s,
                Stereo { layout: StereoLayout::TopBottom, ipd: 0.064, pole_merge_from: 60.0, pole_merge_to: 75.0 }
            )
        }
        c => panic!("{c:?}"),
    }
    match parse(&cam("stereo = \"right\"\nipd = 6.4\npole_merge = [45, 80]\n")).unwrap().cameras[0].camera {
        Camera::Equirect { stereo: Some(s), .. } => {
            assert_eq!(s, Stereo { layout: StereoLayout::Right, ipd: 6.4, pole_merge_from: 45.0, pole_merge_to: 80.0 })
        }
        c => panic!("{c:?}"),
    }
    has(&err(&cam("stereo = \"side-by-side\"\n")), &["scene.toml:5:10", "'side-by-side'", "top-bottom"]);
    has(&err(&cam("ipd = 0.06\n")), &["camera 'vr'", "need stereo"]);
    has(&err(&cam("stereo = \"left\"\nipd = -1\n")), &["camera 'vr'", "ipd = -1"]);
    has(&err(&cam("stereo = \"left\"\npole_merge = [80, 70]\n")), &["camera 'vr'", "pole_merge = [80, 70]"]);
    has(
        &err("[[camera]]\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [1,0,0]\nstereo = \"left\"\n"),
        &["'stereo' does not apply to a perspective camera"],
    );
}

#[test]
fn duplicate_mesh_and_camera_names_are_refused() {
    // Two meshes of one name: `--camera`'s mesh counterparts (and messages) picked one silently.
    let ball = |name: &str| format!("[[mesh]]\nname = \"{name}\"\nshape = \"sphere\"\n");
    let e = err(&(ball("ball") + &ball("floor") + &ball("ball")));
    has(
        &e,
        &[
            "/virtual/scene.toml:8:8",
            "mesh 0 (line 2) and mesh 2 (line 8) are both named \"ball\": names must be unique",
        ],
    );
    // Cameras too: `--camera NAME` picked the first silently.
    let cam = |name: &str| format!("[[camera]]\nname = \"{name}\"\ntype = \"equirect\"\nposition = [0,0,0]\n");
    let e = err(&(cam("main") + &cam("main")));
    has(
        &e,
        &[
            "/virtual/scene.toml:6:8",
            "camera 0 (line 2) and camera 1 (line 6) are both named \"main\": names must be unique",
        ],
    );
    // A name that is another entry's default name (`<shape or file stem>#<index>`, `camera<index>`)
    // is a duplicate too, and the message says where the default comes from.
    let e = err(&(ball("sphere#1") + "[[mesh]]\nshape = \"sphere\"\n"));
    has(
        &e,
        &[
            "scene.toml:4:1",
            "mesh 0 (line 2) and mesh 1 (line 4) are both named \"sphere#1\"",
            "mesh 1 has no name and gets that one by default",
        ],
    );
    let e = err(&("[[camera]]\ntype = \"equirect\"\nposition = [0,0,0]\n".to_string() + &cam("camera0")));
    has(
        &e,
        &[
            "scene.toml:5:8",
            "camera 0 (line 1) and camera 1 (line 5) are both named \"camera0\"",
            "camera 0 has no name and gets that one by default",
        ],
    );
    // Unnamed meshes and cameras keep their distinct default names.
    let s = parse(
        &("[[mesh]]\nshape = \"sphere\"\n".repeat(3)
            + &"[[camera]]\ntype = \"equirect\"\nposition = [0,0,0]\n".repeat(2)),
    )
    .unwrap();
    assert_eq!(s.meshes.iter().map(|m| m.name.as_str()).collect::<Vec<_>>(), ["sphere#0", "sphere#1", "sphere#2"]);
    assert_eq!(s.cameras.iter().map(|c| c.name.as_str()).collect::<Vec<_>>(), ["camera0", "camera1"]);
    // Names differing only in case are different names.
    parse(&(ball("Ball") + &ball("ball"))).unwrap();
}

#[test]
fn obj_errors_name_the_line() {
    // tobj's errors carry no line; the loader finds it (on the error path only).
    let dir = tmp_dir("objlines");
    let file = dir.join("scene.toml");
    let load = |obj: &str| {
        std::fs::write(dir.join("m.obj"), obj).unwrap();
        std::fs::write(&file, "[[mesh]]\nname = \"m\"\nfile = \"m.obj\"\n").unwrap();
        Scene::load(&file).map(|_| ()).unwrap_err().to_string()
    };
    let obj = dir.join("m.obj").display().to_string();
    let at = |line: usize| format!("mesh 'm': {obj}:{line}: ");
    let tri = "# a triangle\nv 0 0 0\nv 1 0 0\n\nv 0 1 0\n";
    // A face index past the vertices: positive, relative (negative) and zero.
    let e = load(&format!("{tri}f 1 2 3\nf 1 2 99999\n"));
    has(&e, &[&at(7), "face vertex index out of bounds", "face index 99999 is past the 3 vertices read so far"]);
    let e = load(&format!("{tri}f -1 -2 -3\nf -1 -2 -4\n"));
    has(
        &e,
        &[
            &at(7),
            "face vertex index out of bounds",
            "face index -4 counts back past the first of the 3 vertices read so far",
        ],
    );
    let e = load(&format!("{tri}f 0 1 2\n"));
    has(&e, &[&at(6), "face index 0", "OBJ indices start at 1"]);
    // Line elements (`l`) are skipped, their references too; the lines keep their numbers.
    let e = load(&format!("{tri}l 1 7\nl 1 2 3\nf 1 2 3\nf 1 2 9\n"));
    has(&e, &[&at(9), "face index 9 is past the 3 vertices read so far"]);
    // A forward reference within an object is accepted (as tobj does), so the line blamed is
    // the one past every vertex, not the earlier forward one.
    let e = load("o a\nf 4 5 6\nv 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nv 1 0 1\nv 0 1 1\nf 1 2 9\n");
    has(&e, &[&at(9), "face index 9 is past the 6 vertices read so far"]);
    // Texture coordinate and normal indices.
    let e = load(&format!("{tri}vt 0 0\nf 1/1 2/1 3/5\n"));
    has(
        &e,
        &[
            &at(7),
            "face texcoord index out of bounds",
            "texture coordinate index 5 is past the 1 texture coordinates read so far",
        ],
    );
    let e = load(&format!("{tri}vn 0 0 1\nf 1//1 2//1 3//2\n"));
    has(&e, &[&at(7), "face normal index out of bounds", "normal index 2 is past the 1 normals read so far"]);
    // Malformed numbers on v, vt and vn lines, and a malformed face.
    let e = load(&format!("{tri}v 1 2 x\nf 1 2 3\n"));
    has(&e, &[&at(6), "position parse error", "'x' is not a number"]);
    let e = load(&format!("{tri}v 1 2\nf 1 2 3\n"));
    has(&e, &[&at(6), "position parse error", "a v line needs 3 coordinates (x y z), this one has 2"]);
    let e = load(&format!("v 0 0 0\nv 1,0 0 0\n{tri}"));
    has(&e, &[&at(2), "'1,0' is not a number"]);
    let e = load(&format!("{tri}vt 0.5 q\nf 1 2 3\n"));
    has(&e, &[&at(6), "texcoord parse error", "'q' is not a number"]);
    let e = load(&format!("{tri}vn 0 0 one\nf 1 2 3\n"));
    has(&e, &[&at(6), "normal parse error", "'one' is not a number"]);
    let e = load(&format!("{tri}f 1 2 3x\n"));
    has(&e, &[&at(6), "face parse error", "'3x' is not a vertex reference"]);
    // A face of fewer than 3 vertices: tobj makes it a degenerate triangle, which rendered as
    // nothing; it is an error now (with none, tobj's "invalid polygon").
    let e = load(&format!("{tri}f 1 2 3\nf 1 2\n"));
    has(&e, &[&at(7), "a face needs at least 3 vertices, this one has 2"]);
    let e = load(&format!("{tri}f 1 2 3\nf 3\n"));
    has(&e, &[&at(7), "a face needs at least 3 vertices, this one has 1"]);
    let e = load(&format!("{tri}f\nf 1 2 3\n"));
    has(&e, &[&at(6), "invalid polygon", "a face needs at least 3 vertices, this one has none"]);
    // A non-finite vertex is reported at its line, by the file's own numbering.
    let e = load(&format!("{tri}v 0 inf 0\nv 1e39 0 0\nf 1 2 3\nf 1 2 5\n"));
    has(&e, &[&at(7), "vertex 5 is not finite: [inf, 0, 0]", "±3.4e38"]);
    // Line elements stay accepted (tobj turns them into degenerate triangles the ray engines
    // skip), as do degenerate faces written with three vertices.
    std::fs::write(dir.join("m.obj"), format!("{tri}f 1 2 3\nl 1 2\nf 1 2 2\n")).unwrap();
    Scene::load(&file).unwrap();
}

#[test]
fn lens_values_are_bounded_and_the_range_is_stated() {
    use lightdepth::scene::camera::ThinLens;
    // look_at is 5 units away: the focus distance unless focus_distance says otherwise.
    let cam = |extra: &str| {
        format!("[[camera]]\nname = \"shot\"\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,3,4]\n{extra}")
    };
    let lens = |extra: &str| match parse(&cam(extra)).unwrap_or_else(|e| panic!("{extra}: {e}")).cameras[0].camera {
        Camera::Perspective { lens, .. } => lens,
        c => panic!("{c:?}"),
    };
    let bad = [
        // No lens in air is faster than f/0.5 (the fastest made are about f/0.7).
        ("focal_length = 50\nfstop = 1e-30\n", "fstop = 1e-30: expected an f-number from 0.5 to 10000"),
        ("focal_length = 50\nfstop = 0.3\n", "fstop = 0.3: expected an f-number from 0.5 to 10000"),
        ("focal_length = 50\nfstop = 1e30\n", "fstop = 1e30: expected an f-number from 0.5 to 10000"),
        ("focal_length = 50\nfstop = inf\n", "fstop = inf: expected an f-number from 0.5 to 10000"),
        ("focal_length = 50\nfstop = nan\n", "fstop = NaN: expected an f-number from 0.5 to 10000"),
        // An aperture wider than the focus distance: no lens focuses like that.
        (
            "aperture_radius = 1e30\n",
            "aperture_radius = 1e30: expected at most the focus distance, 5 scene units (the distance to look_at)",
        ),
        (
            "aperture_radius = 6\nfocus_distance = 5.5\n",
            "aperture_radius = 6: expected at most the focus distance, 5.5 scene units (focus_distance)",
        ),
        ("aperture_radius = inf\n", "aperture_radius = inf: expected a finite radius >= 0"),
        ("aperture_radius = -0.1\n", "aperture_radius = -0.1: expected a finite radius >= 0"),
        // f/0.5 at 50 mm in micrometre units: a radius of 50000 units, focused 5 units away.
        (
            "focal_length = 50\nfstop = 0.5\nunit_scale = 1e-6\n",
            "fstop = 0.5 gives an aperture radius of 50000 scene units (focal_length / (2 fstop), at unit_scale = 1e-6 m a unit): expected at most the focus distance, 5 scene units",
        ),
        (
            "focal_length = 50\nfstop = 2\nunit_scale = 1e38\n",
            "gives an aperture radius of 1.25e-40 scene units (focal_length / (2 fstop), at unit_scale = 1e38 m a unit): too small for 32-bit floats",
        ),
        (
            "aperture_radius = 0.1\nfocus_distance = 1e30\n",
            "focus_distance = 1e30: expected a distance from 1e-6 to 1e10 scene units",
        ),
        (
            "aperture_radius = 1e-9\nfocus_distance = 1e-30\n",
            "focus_distance = 1e-30: expected a distance from 1e-6 to 1e10 scene units",
        ),
        (
            "aperture_radius = 0\nfocus_distance = 1e30\n",
            "focus_distance = 1e30: expected a distance from 1e-6 to 1e10 scene units",
        ),
        // The field of view a focal length gives must be one the camera renders (it was clamped
        // to 0.001 degrees silently), as must `fov` itself.
        ("focal_length = 1e30\n", "focal_length = 1e30: gives a field of view of 2.06"),
        ("focal_length = 1e-7\n", "focal_length = 1e-7: gives a field of view of 180 degrees, expected 0.001 to 179.9"),
        ("fov = 1e-5\n", "fov = 0.00001: expected degrees from 0.001 to 179.9"),
        ("fov = 179.95\n", "fov = 179.95: expected degrees from 0.001 to 179.9"),
    ];
    for (extra, needle) in bad {
        let e = err(&cam(extra));
        // At the field, written from line 6 on (camera_values_are_reported_at_their_line
        // checks the lines), not at the table on line 1.
        has(&e, &["scene.toml:", "camera 'shot'", needle]);
        assert!(!e.contains("scene.toml:1:"), "{e}");
    }
    // The bounds themselves, and a legitimately extreme shallow focus, are fine.
    assert_eq!(
        lens("focal_length = 50\nfstop = 0.5\n").map(|l| l.radius),
        Some(ThinLens::radius_from_fstop(50.0, 0.5, 1.0))
    );
    assert!(lens("focal_length = 50\nfstop = 10000\n").is_some());
    assert_eq!(lens("aperture_radius = 5\n"), Some(ThinLens { radius: 5.0, focus_distance: 5.0 }));
    assert_eq!(
        lens("aperture_radius = 0.5\nfocus_distance = 1e10\n"),
        Some(ThinLens { radius: 0.5, focus_distance: 1e10 })
    );
    assert_eq!(
        lens("aperture_radius = 1e-7\nfocus_distance = 1e-6\n"),
        Some(ThinLens { radius: 1e-7, focus_distance: 1e-6 })
    );
    assert!(lens("fov = 0.001\n").is_none() && lens("fov = 179.9\n").is_none());
    // A fisheye's field of view is bounded below the same way.
    let e = err("[[camera]]\ntype = \"fisheye\"\nposition = [0,0,0]\nlook_at = [0,0,1]\nfov = 1e-5\n");
    has(&e, &["fov = 0.00001: expected degrees from 0.001 to 360"]);
}

/// A bad value in `[render]` or `[map]` is reported at its line and column, as a TOML error or
/// a mesh's is, so that an editor can jump to it.
#[test]
fn render_and_map_values_are_reported_at_their_line() {
    let cases: [(&str, &str, &[&str]); 13] = [
        ("[render]\nwidth = 0\n", "scene.toml:2:9:", &["width = 0"]),
        ("[render]\nspp = 4\nheight = 70000\n", "scene.toml:3:10:", &["height = 70000", "65536"]),
        ("[render]\n\nspp = 0\n", "scene.toml:3:7:", &["spp = 0"]),
        ("[render]\nclamp_indirect = -2\n", "scene.toml:2:18:", &["clamp_indirect = -2"]),
        ("[render]\ncaustic_roughness = 2\n", "scene.toml:2:21:", &["caustic_roughness = 2"]),
        ("[render]\nfilter_radius = 40\n", "scene.toml:2:17:", &["filter_radius = 40"]),
        ("[render]\nnoise_threshold = -1\n", "scene.toml:2:19:", &["noise_threshold = -1"]),
        ("[render]\nnoise_threshold = 0.1\nadaptive_min_spp = 0\n", "scene.toml:3:20:", &["adaptive_min_spp = 0"]),
        ("[render]\nadaptive_min_spp = 8\n", "scene.toml:2:20:", &["needs noise_threshold"]),
        ("[map]\nradiance = \"r.exr\"\nintensity = -1\n", "scene.toml:3:13:", &["intensity = -1"]),
        ("[map]\nradiance = \"r.exr\"\nfar = 0\n", "scene.toml:3:7:", &["far = 0"]),
        ("[map]\nradiance = \"r.exr\"\nscale = -3\n", "scene.toml:3:9:", &["scale = -3", "> 0"]),
        ("[map]\nradiance = \"r.exr\"\nrotation = [0, nan, 0]\n", "scene.toml:3:12:", &["rotation", "Euler"]),
    ];
    for (text, at, words) in cases {
        let e = err(text);
        has(&e, &[at]);
        has(&e, words);
    }
}

/// An OBJ's line elements (`l`, as CAD and scan tools write outlines and guides) are not
/// surfaces: they are skipped, where tobj read a polyline of three or more points as a filled
/// polygon and one of two as a degenerate triangle.
#[test]
fn obj_line_elements_are_not_rendered_as_faces() {
    let dir = tmp_dir("objpolyline");
    std::fs::write(dir.join("m.obj"), "v 0 0 0\nv 1 0 0\nv 0 1 0\nv 1 1 0\nf 1 2 3\nl 1 2 4 3 1\n  l 2 4\nl\t3 4\n")
        .unwrap();
    let file = dir.join("scene.toml");
    std::fs::write(&file, "[[mesh]]\nname = \"m\"\nfile = \"m.obj\"\n").unwrap();
    let scene = Scene::load(&file).unwrap();
    assert_eq!(scene.meshes[0].indices.len(), 1, "{:?}", scene.meshes[0].indices);
}

/// A bad value in a `[[camera]]` table is reported at its own line and column, as `[render]`
/// and `[map]` values are; a missing one at the table.
#[test]
fn camera_values_are_reported_at_their_line() {
    // Lines 1 to 5, after a blank line 1; what is added starts at line 6.
    let persp =
        |extra: &str| format!("\n[[camera]]\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,3,4]\n{extra}");
    let equi = |extra: &str| format!("\n[[camera]]\ntype = \"equirect\"\nposition = [0,0,0]\n{extra}");
    let cases: Vec<(String, &str, &[&str])> = vec![
        (persp("fov = 200\n"), "scene.toml:6:7:", &["fov = 200: expected degrees"]),
        (persp("\nfocal_length = 0\n"), "scene.toml:7:16:", &["focal_length = 0: expected a finite number > 0"]),
        (persp("focal_length = 1e-7\n"), "scene.toml:6:16:", &["gives a field of view of 180 degrees"]),
        (persp("focal_length = 50\nfov = 40\n"), "scene.toml:7:7:", &["either fov or focal_length"]),
        (persp("focal_length = 50\nfov_axis = \"vertical\"\n"), "scene.toml:7:12:", &["fov_axis goes with fov"]),
        (persp("\nsensor_width = 36\n"), "scene.toml:7:16:", &["need focal_length"]),
        (persp("focal_length = 50\nsensor_height = 24\n"), "scene.toml:7:17:", &["sensor_height goes with sensor_fit"]),
        (
            persp("focal_length = 50\nsensor_fit = \"vertical\"\nsensor_width = 36\n"),
            "scene.toml:8:16:",
            &["spans sensor_height"],
        ),
        (persp("fstop = 2\n"), "scene.toml:6:9:", &["fstop needs focal_length"]),
        (persp("focal_length = 50\n\nfstop = 0.3\n"), "scene.toml:8:9:", &["fstop = 0.3: expected an f-number"]),
        (
            persp("focal_length = 50\nfstop = 2\naperture_radius = 0.1\n"),
            "scene.toml:8:19:",
            &["either aperture_radius or fstop"],
        ),
        (
            persp("aperture_radius = -0.1\n"),
            "scene.toml:6:19:",
            &["aperture_radius = -0.1: expected a finite radius >= 0"],
        ),
        (
            persp("aperture_radius = 1e30\n"),
            "scene.toml:6:19:",
            &["aperture_radius = 1e30: expected at most the focus distance"],
        ),
        (
            persp("aperture_radius = 0.1\nfocus_distance = -1\n"),
            "scene.toml:7:18:",
            &["focus_distance = -1: expected a distance"],
        ),
        (persp("focus_distance = 2\n"), "scene.toml:6:18:", &["focus_distance needs an aperture"]),
        (persp("unit_scale = 0.01\n"), "scene.toml:6:14:", &["unit_scale only converts fstop"]),
        (persp("rotation = [0, 0, 0]\n"), "scene.toml:6:12:", &["'rotation' does not apply to a perspective camera"]),
        (persp("stereo = \"left\"\n"), "scene.toml:6:10:", &["'stereo' does not apply to a perspective camera"]),
        (persp("up = [0, 3, 4]\n"), "scene.toml:6:6:", &["is zero or parallel to the view direction"]),
        // The focus distance comes from look_at when none is given.
        (
            "\n[[camera]]\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,0,1e12]\naperture_radius = 0.1\n"
                .into(),
            "scene.toml:5:11:",
            &["the focus distance, the distance to look_at, 1e12: expected a distance"],
        ),
        (
            "\n[[camera]]\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,0,0]\n".into(),
            "scene.toml:5:11:",
            &["equals position"],
        ),
        (
            "\n[[camera]]\ntype = \"perspective\"\nposition = [nan,0,0]\nlook_at = [0,0,1]\n".into(),
            "scene.toml:4:12:",
            &["position, look_at and up must be finite"],
        ),
        (
            "\n[[camera]]\ntype = \"fisheye\"\nposition = [0,0,0]\nlook_at = [0,0,inf]\n".into(),
            "scene.toml:5:11:",
            &["position, look_at and up must be finite"],
        ),
        (
            "\n[[camera]]\ntype = \"fisheye\"\nposition = [0,0,0]\nlook_at = [0,0,1]\nfov = 400\n".into(),
            "scene.toml:6:7:",
            &["fov = 400: expected degrees from 0.001 to 360"],
        ),
        (
            "\n[[camera]]\ntype = \"fisheye\"\nposition = [0,0,0]\nlook_at = [0,0,1]\n\nfocal_length = 20\n".into(),
            "scene.toml:7:16:",
            &["'focal_length' does not apply to a fisheye camera"],
        ),
        (equi("look_at = [1, 0, 0]\n"), "scene.toml:5:11:", &["'look_at' does not apply to an equirect camera"]),
        (equi("fov = 90\n"), "scene.toml:5:7:", &["'fov' does not apply to an equirect camera"]),
        (
            equi("aperture_radius = 0.1\n"),
            "scene.toml:5:19:",
            &["'aperture_radius' does not apply to an equirect camera"],
        ),
        (equi("rotation = [0, nan, 0]\n"), "scene.toml:5:12:", &["rotation", "Euler"]),
        (equi("\npole_merge = [45, 80]\n"), "scene.toml:6:14:", &["ipd and pole_merge need stereo"]),
        (equi("stereo = \"left\"\nipd = -1\n"), "scene.toml:6:7:", &["ipd = -1: expected a finite distance >= 0"]),
        (equi("stereo = \"left\"\npole_merge = [80, 70]\n"), "scene.toml:6:14:", &["pole_merge = [80, 70]"]),
        (
            "\n[[camera]]\ntype = \"equirect\"\nposition = [0,-inf,0]\n".into(),
            "scene.toml:4:12:",
            &["position must be finite"],
        ),
        // A missing field is reported at the table.
        (
            "\n[[camera]]\ntype = \"fisheye\"\nlook_at = [1,0,0]\n".into(),
            "scene.toml:2:1:",
            &["a fisheye camera needs position = [x, y, z]"],
        ),
        (
            "\n[[camera]]\ntype = \"perspective\"\nposition = [1,0,0]\n".into(),
            "scene.toml:2:1:",
            &["a perspective camera needs look_at = [x, y, z]"],
        ),
    ];
    let mut wrong = Vec::new();
    for (text, at, words) in &cases {
        let e = err(text);
        has(&e, words);
        if !e.contains(at) {
            wrong.push(format!("{at} expected: {e}"));
        }
    }
    assert!(wrong.is_empty(), "{} of {} at the wrong place:\n{}", wrong.len(), cases.len(), wrong.join("\n"));
}

/// A texture coordinate or normal index of 0 in an OBJ face is an error at its line: OBJ
/// indices start at 1, and tobj took such a reference as absent, so the mesh silently lost its
/// texture coordinates or normals.
#[test]
fn obj_texcoord_and_normal_index_0_is_an_error_at_its_line() {
    let dir = tmp_dir("objzero");
    let file = dir.join("scene.toml");
    std::fs::write(&file, "[[mesh]]\nname = \"m\"\nfile = \"m.obj\"\n").unwrap();
    let load = |obj: &str| {
        std::fs::write(dir.join("m.obj"), obj).unwrap();
        Scene::load(&file).map_err(|e| e.to_string())
    };
    let obj = dir.join("m.obj").display().to_string();
    let at = |line: usize| format!("mesh 'm': {obj}:{line}: ");
    // Lines 1 to 6: three vertices, a texture coordinate, a normal.
    let tri = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\n\nvn 0 0 1\n";
    let vt0 = "texture coordinate index 0: expected a texture coordinate index from 1, or negative";
    let vn0 = "normal index 0: expected a normal index from 1, or negative";
    let cases: [(String, usize, &str); 7] = [
        (format!("{tri}f 1/0/0 2/0/0 3/0/0\n"), 7, vt0),
        (format!("{tri}f 1/1/1 2/1/1 3/1/1\nf 1/1/1 2/0/1 3/1/1\n"), 8, vt0),
        (format!("{tri}f 1/1/1 2/1/0 3/1/1\n"), 7, vn0),
        (format!("{tri}f 1//1 2//1 3//0\n"), 7, vn0),
        // Written otherwise, it is still 0.
        (format!("{tri}f 1/-0 2/1 3/1\n"), 7, vt0),
        (format!("{tri}f 1/1/1 2/1/1 3/1/+0\n"), 7, vn0),
        // In a file without texture coordinates, too.
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/0 2/0 3/0\n".into(), 4, vt0),
    ];
    let mut wrong = Vec::new();
    for (text, line, needle) in &cases {
        match load(text) {
            Ok(_) => wrong.push(format!("loaded: {text:?}")),
            Err(e) if !(e.contains(&at(*line)) && e.contains(needle) && e.contains("OBJ indices start at 1")) => {
                wrong.push(format!("{text:?}: {e}"))
            }
            Err(_) => {}
        }
    }
    assert!(wrong.is_empty(), "{} of {}:\n{}", wrong.len(), cases.len(), wrong.join("\n"));
    // Leading zeros are not 0: such a face loads, with its texture coordinates and normals.
    let s = load("v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\nf 1/01/001 2/02/1 3/03/01\n").unwrap();
    assert!(s.meshes[0].uvs.is_some() && s.meshes[0].normals.is_some());
    assert_eq!(s.meshes[0].uvs.as_ref().unwrap()[2], Vec2::new(0.0, 1.0));
}

/// An ASCII PLY line that does not read, or a face whose vertex index is out of range, is
/// reported at its line (`m.ply:14: …`), saying which element it is and what is wrong; in a
/// binary PLY, by the element's index.
#[test]
fn ply_errors_name_the_line_or_the_element() {
    use std::io::Write;
    let dir = tmp_dir("plylines");
    let file = dir.join("scene.toml");
    let load = |name: &str, bytes: &[u8]| {
        std::fs::write(dir.join(name), bytes).unwrap();
        std::fs::write(&file, format!("[[mesh]]\nname = \"m\"\nfile = \"{name}\"\n")).unwrap();
        Scene::load(&file).map(|_| ()).map_err(|e| e.to_string())
    };
    // 11 header lines; vertices on lines 12 to 14, faces on 15 and 16.
    let header = "ply\nformat ascii 1.0\ncomment made by hand\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                  property uchar red\nelement face 2\nproperty list uchar int vertex_indices\nend_header\n";
    let good = ["0 0 0 255", "1 0 0 0", "0 1 0 0", "3 0 1 2", "3 0 2 1"];
    let with = |line: usize, text: &str| {
        let mut lines = good.to_vec();
        lines[line - 12] = text;
        format!("{header}{}\n", lines.join("\n"))
    };
    assert!(load("m.ply", with(12, good[0]).as_bytes()).is_ok());
    let cases: Vec<(String, usize, &[&str])> = vec![
        (with(14, "0 1 x 0"), 14, &["cannot read PLY", "vertex 2", "'0 1 x 0'", "'x' is not a number"]),
        (with(13, "1 0"), 13, &["vertex 1", "'1 0'", "z: expected a float, but the line ends after 2 values"]),
        (with(12, "0 0 0 300"), 12, &["vertex 0", "red = 300: expected a uchar"]),
        (
            with(16, "3 0 1"),
            16,
            &["face 1", "vertex_indices: expected 3 values after the list's length, the line has 2"],
        ),
        (
            with(16, "3 0 2 5"),
            16,
            &["face 1", "vertex index 5 is out of range: expected 0 to 2 (the file has 3 vertices)"],
        ),
        (with(15, "3 0 -1 2"), 15, &["face 0", "vertex index -1 is out of range: expected 0 to 2"]),
        (
            format!("{header}{}\n", good[..4].join("\n")),
            15,
            &["the file ends after line 15", "before face 1 (the header declares 2 face elements)"],
        ),
    ];
    let mut wrong = Vec::new();
    for (text, line, needles) in &cases {
        let at = format!("m.ply:{line}: ");
        match load("m.ply", text.as_bytes()) {
            Ok(()) => wrong.push(format!("loaded: {text:?}")),
            Err(e) if !(e.contains(&at) && needles.iter().all(|n| e.contains(n)) && !e.contains('\n')) => {
                wrong.push(format!("{at} {needles:?}: {e}"))
            }
            Err(_) => {}
        }
    }
    // Compressed too.
    let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    gz.write_all(with(14, "0 1 x 0").as_bytes()).unwrap();
    match load("m.ply.gz", &gz.finish().unwrap()) {
        Err(e) if e.contains("m.ply.gz:14: ") && e.contains("'x' is not a number") => {}
        other => wrong.push(format!("m.ply.gz:14: {other:?}")),
    }
    // A binary file has no lines: the element is named by its index.
    let mut binary = b"ply\nformat binary_little_endian 1.0\nelement vertex 3\nproperty float x\nproperty float y\nproperty float z\n\
                       element face 1\nproperty list uchar int vertex_indices\nend_header\n"
        .to_vec();
    for v in [0f32, 0., 0., 1., 0., 0., 0., 1., 0.] {
        binary.extend(v.to_le_bytes());
    }
    binary.push(3);
    for i in [0i32, 1, 7] {
        binary.extend(i.to_le_bytes());
    }
    match load("b.ply", &binary) {
        Err(e) if e.contains("b.ply: face 0: vertex index 7 is out of range: expected 0 to 2") => {}
        other => wrong.push(format!("binary, index: {other:?}")),
    }
    match load("b.ply", &binary[..binary.len() - 2]) {
        Err(e) if e.contains("b.ply: cannot read PLY: face 0: ") && !e.contains("Line") && !e.contains('\n') => {}
        other => wrong.push(format!("binary, truncated: {other:?}")),
    }
    assert!(wrong.is_empty(), "{} of {}:\n{}", wrong.len(), cases.len() + 3, wrong.join("\n"));
}

/// A bad value in a `[[mesh]]` or `[materials.NAME]` table is reported at its own line and
/// column, as `[render]`, `[map]` and `[[camera]]` values are; a missing one at the table; of two
/// that cannot go together, the one written later.
#[test]
fn mesh_and_material_values_are_reported_at_their_line() {
    // Lines 1 to 4, after a blank line 1; what is added starts at line 5.
    let shape = |s: &str, extra: &str| format!("\n[[mesh]]\nname = \"m\"\nshape = \"{s}\"\n{extra}");
    // Lines 1 to 3; what is added starts at line 4.
    let mat = |ty: &str, extra: &str| format!("\n[materials.m]\ntype = \"{ty}\"\n{extra}");
    let corners = "corners = [[0,0,0],[1,0,0],[1,1,0],[0,1,0]]";
    let cases: Vec<(String, &str, &[&str])> = vec![
        (shape("sphere", "radius = -1\n"), "scene.toml:5:10:", &["mesh 'm': sphere radius = -1: expected > 0"]),
        (shape("sphere", "\nsegments = 2\n"), "scene.toml:6:12:", &["sphere segments = 2: expected 3 to 4096"]),
        (shape("sphere", "rings = 1\n"), "scene.toml:5:9:", &["sphere rings = 1: expected 2 to 4096"]),
        (shape("sphere", &format!("{corners}\n")), "scene.toml:5:11:", &["'corners' does not apply to a sphere"]),
        (
            shape("sphere", "file = \"m.obj\"\n"),
            "scene.toml:5:8:",
            &["give either file = ... or shape = ..., not both"],
        ),
        (
            "\n[[mesh]]\nfile = \"m.obj\"\nshape = \"disk\"\n".into(),
            "scene.toml:4:9:",
            &["give either file = ... or shape = ..., not both"],
        ),
        (
            "\n[[mesh]]\nfile = \"m.obj\"\n\nradius = 2\n".into(),
            "scene.toml:5:10:",
            &["'radius' does not apply to a mesh file"],
        ),
        (
            shape("quad", "corners = [[0,0,0],[1,0,0],[1,1,0]]\n"),
            "scene.toml:5:11:",
            &["a quad needs 4 corners, got 3"],
        ),
        (
            shape("quad", &format!("{corners}\ncenter = [0,0,0]\n")),
            "scene.toml:6:10:",
            &["either corners = [[..] x4] or center/size/normal, not both"],
        ),
        (
            shape("quad", &format!("normal = [0,0,1]\n{corners}\n")),
            "scene.toml:6:11:",
            &["either corners = [[..] x4] or center/size/normal, not both"],
        ),
        (
            shape("quad", "size = [-1, 1]\n"),
            "scene.toml:5:8:",
            &["quad size = [-1, 1]: expected a finite width and height > 0"],
        ),
        (shape("quad", "size = [1, 2, 3]\n"), "scene.toml:5:8:", &["a quad's size is [width, height], got 3 numbers"]),
        (
            shape("quad", "normal = [0, 0, 0]\n"),
            "scene.toml:5:10:",
            &["quad normal is zero or tangent is parallel to it"],
        ),
        (
            shape("quad", "normal = [0, 0, 1]\ntangent = [0, 0, 2]\n"),
            "scene.toml:6:11:",
            &["quad normal is zero or tangent is parallel to it"],
        ),
        (
            shape("box", "min = [0,0,0]\nmax = [1,1,1]\ncenter = [0,0,0]\n"),
            "scene.toml:7:10:",
            &["a box needs min and max, or center and size = [x, y, z]"],
        ),
        (
            shape("box", "size = [1, 1]\n"),
            "scene.toml:5:8:",
            &["a box needs min and max, or center and size = [x, y, z]"],
        ),
        (
            shape("box", "min = [1,1,1]\nmax = [0,2,2]\n"),
            "scene.toml:6:7:",
            &["box min [1, 1, 1] must be below max [0, 2, 2]"],
        ),
        (shape("disk", "radius = 0\n"), "scene.toml:5:10:", &["disk radius = 0: expected > 0"]),
        (shape("disk", "segments = 2\n"), "scene.toml:5:12:", &["disk segments = 2: expected 3 to 4096"]),
        (shape("disk", "normal = [0, 0, 0]\n"), "scene.toml:5:10:", &["disk normal is zero"]),
        (shape("disk", "inward = true\n"), "scene.toml:5:10:", &["'inward' does not apply to a disk"]),
        // Coordinates that are not finite in 32 bits, at their field (they surfaced as a vertex
        // of the mesh at the table, or as "min must be below max" at max, or "normal is zero").
        (
            shape("sphere", "radius = 1\ncenter = [nan, 0, 0]\n"),
            "scene.toml:6:10:",
            &["center = [NaN, 0, 0]: expected finite coordinates"],
        ),
        (
            shape("sphere", "center = [1e39, 0, 0]\n"),
            "scene.toml:5:10:",
            &["center = [inf, 0, 0]: expected finite coordinates"],
        ),
        (
            shape("box", "min = [nan, 0, 0]\nmax = [1, 1, 1]\n"),
            "scene.toml:5:7:",
            &["min = [NaN, 0, 0]: expected finite coordinates"],
        ),
        (
            shape("disk", "normal = [nan, 0, 1]\n"),
            "scene.toml:5:10:",
            &["normal = [NaN, 0, 1]: expected finite coordinates"],
        ),
        (
            shape("quad", "corners = [[nan, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]]\n"),
            "scene.toml:5:11:",
            &["corners: expected finite coordinates"],
        ),
        (shape("disk", "scale = [1, 0, 1]\n"), "scene.toml:5:9:", &["scale [1, 0, 1] must be finite and non-zero"]),
        (shape("disk", "translate = [nan, 0, 0]\n"), "scene.toml:5:13:", &["translate and rotate must be finite"]),
        (
            shape("disk", "translate = [1, 0, 0]\nrotate = [0, inf, 0]\n"),
            "scene.toml:6:10:",
            &["translate and rotate must be finite"],
        ),
        (mat("diffuse", "ior = 1.5\n"), "scene.toml:4:7:", &["material 'm': 'ior' does not apply to type 'diffuse'"]),
        (
            mat("diffuse", "albedo = 2\n"),
            "scene.toml:4:10:",
            &["material 'm': albedo = [2, 2, 2]: expected each component in [0, 1]"],
        ),
        (mat("mirror", "\nreflectance = -1\n"), "scene.toml:5:15:", &["reflectance = [-1, -1, -1]"]),
        (mat("dielectric", "ior = 0.5\n"), "scene.toml:4:7:", &["ior = 0.5: expected a finite value >= 1"]),
        (
            mat("dielectric", "ior = 1.5\nroughness = 2\n"),
            "scene.toml:5:13:",
            &["roughness = 2: expected a value in [0, 1]"],
        ),
        (mat("conductor", "eta = 0\nk = 1\n"), "scene.toml:4:7:", &["eta = [0, 0, 0]: expected finite components > 0"]),
        (
            mat("conductor", "preset = \"gold\"\nk = -1\n"),
            "scene.toml:5:5:",
            &["k = [-1, -1, -1]: expected finite components >= 0"],
        ),
        (
            mat("conductor", "preset = \"gold\"\nroughness = 3\n"),
            "scene.toml:5:13:",
            &["roughness = 3: expected a value in [0, 1]"],
        ),
        (mat("emissive", "radiance = -1\n"), "scene.toml:4:12:", &["radiance = [-1, -1, -1]"]),
        (
            mat("emissive", "radiance = 1\nstrength = -2\n"),
            "scene.toml:5:12:",
            &["strength = -2: expected a finite number >= 0"],
        ),
        (mat("emissive", "radiance = 1\nalbedo = 2\n"), "scene.toml:5:10:", &["albedo = [2, 2, 2]"]),
        (
            mat("emissive", "radiance = 1\n\nroughness = 0.5\n"),
            "scene.toml:6:13:",
            &["'roughness' does not apply to type 'emissive'"],
        ),
        // Only emitters have sides that shine; `two_sided` elsewhere was silently ignored.
        (
            mat("diffuse", "albedo = 0.5\ntwo_sided = false\n"),
            "scene.toml:5:13:",
            &["'two_sided' does not apply to type 'diffuse' (it takes: albedo, albedo_texture)"],
        ),
        // The camera's up vector is named with its camera, as its other messages are.
        (
            "\n[[camera]]\ntype = \"perspective\"\nposition = [0,0,0]\nlook_at = [0,3,4]\nup = \"+Z\"\n".into(),
            "scene.toml:6:6:",
            &["camera 'camera0': up: expected a vector [x, y, z]"],
        ),
        // A missing field is reported at the table.
        (
            "\n[[mesh]]\nname = \"m\"\n".into(),
            "scene.toml:2:1:",
            &["mesh 'm': needs file = \"path\" or shape = one of"],
        ),
        (
            shape("box", "center = [0,0,0]\n"),
            "scene.toml:2:1:",
            &["a box needs min and max, or center and size = [x, y, z]"],
        ),
        (mat("conductor", "eta = 1\n"), "scene.toml:2:1:", &["a conductor needs preset = \"gold\""]),
        (mat("emissive", "strength = 2\n"), "scene.toml:2:1:", &["an emissive material needs radiance = [r, g, b]"]),
    ];
    let mut wrong = Vec::new();
    for (text, at, words) in &cases {
        let e = err(text);
        if !(e.contains(at) && words.iter().all(|w| e.contains(w))) {
            wrong.push(format!("{at} {words:?} expected: {e}"));
        }
    }
    assert!(wrong.is_empty(), "{} of {} wrong:\n{}", wrong.len(), cases.len(), wrong.join("\n"));
}
