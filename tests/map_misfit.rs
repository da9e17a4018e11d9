//! The misfit warning says which part of the map's placement is most likely off: the default
//! scene's captured map, placed right, gets no warning; with its scale, its origin or its
//! rotation deliberately mis-set, the warning names that part and what the depths fit.

use std::path::Path;

use glam::{Quat, Vec3};
use lightdepth::accel::BvhEngine;
use lightdepth::map::MapTransform;
use lightdepth::method::map_surfaces::{MapSurfaces, MisfitCause};
use lightdepth::scene::{Lighting, Scene};

fn scan(scene: &Scene, t: MapTransform) -> (Option<String>, Option<lightdepth::method::map_surfaces::Misfit>) {
    let mut spec = scene.map.clone().unwrap();
    spec.transform = t;
    let map = lightdepth::map::LightDepthMap::load(&spec, scene.base_dir()).unwrap();
    let inputs = scene.engine_inputs(Lighting::LightDepth);
    let engine = BvhEngine::new(&inputs).unwrap();
    let s = MapSurfaces::scan(&map, &engine, |g| scene.meshes[g as usize].class);
    let a = s.agreement();
    eprintln!("{t:?}: {} of {} agree, {:?}", a.agreeing, a.seen, a.misfit);
    let w = a.warning(t.origin);
    eprintln!("  warning: {w:?}");
    (w, a.misfit)
}

#[test]
fn the_warning_names_the_part_of_the_placement_that_is_off() {
    let scene = Scene::load(&Path::new(env!("CARGO_MANIFEST_DIR")).join("scenes/default.toml")).unwrap();
    let right = scene.map.as_ref().unwrap().transform;
    let (w, _) = scan(&scene, right);
    assert_eq!(w, None, "the capture fits its room");

    // The depth in other units, a little: scale 1.15 (the depths 15 % too long).
    let (w, m) = scan(&scene, MapTransform { scale: 1.15, ..right });
    let w = w.expect("a warning");
    let m = m.unwrap();
    assert_eq!(m.cause, MisfitCause::Scale, "{w}");
    assert!((m.scale - 1.0).abs() < 0.02, "the depths fit scale {}", m.scale);
    assert!(w.contains("most likely the scale is off") && w.contains("scale = 1.0"), "{w}");

    // The origin 25 cm off along +X.
    let off = Vec3::new(0.25, 0.0, 0.0);
    let (w, m) = scan(&scene, MapTransform { origin: right.origin + off, ..right });
    let w = w.expect("a warning");
    let m = m.unwrap();
    assert_eq!(m.cause, MisfitCause::Origin, "{w}");
    assert!((m.offset - off).length() < 0.06, "offset {}", m.offset);
    assert!(w.contains("most likely the origin is off") && w.contains("[0.4"), "{w}");

    // Turned by 6° about the vertical.
    let turned = MapTransform { rotation: Quat::from_rotation_z(6f32.to_radians()), ..right };
    let (w, m) = scan(&scene, turned);
    let w = w.expect("a warning");
    let m = m.unwrap();
    assert_eq!(m.cause, MisfitCause::Rotation, "{w}");
    assert!((m.rotation.length().to_degrees() - 6.0).abs() < 1.5, "{:?}", m.rotation);
    assert!(m.rotation.normalize().z.abs() > 0.9, "about the vertical: {:?}", m.rotation);
    assert!(w.contains("most likely the rotation is off"), "{w}");
}
