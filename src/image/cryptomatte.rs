//! ID mattes in the Cryptomatte 1.1 format (the one Arnold, Cycles, RenderMan and Nuke share):
//! per pixel, the share of its camera samples whose first hit lies on each mesh and on each
//! material, written as ranked (ID, coverage) channels with a manifest of the names.
//!
//! During the render each pixel counts its samples per mesh in [`IdCounts`] (mesh index + 1,
//! up to [`SLOTS`] meshes a pixel; a further mesh's samples are not counted). The filter is
//! importance-sampled, so every sample weighs the same and a coverage is a count over the
//! pixel's samples. Samples that hit nothing count for no ID, so a pixel's coverages sum to its
//! share of samples that hit a mesh. The material layer is the mesh counts summed by material.
//!
//! IDs are MurmurHash3 (x86, 32 bits, seed 0) of the name's UTF-8 bytes, with the exponent
//! clamped to 1..254 so that the float is neither a NaN, an infinity nor a denormal; the
//! manifest gives each name's ID as 8 hex digits of the float's bits, and the metadata key is
//! the first 7 hex digits of the hash of the layer's name (as Blender writes it).

use std::io::Cursor;

/// The layers' names. The `lightdepth.` part is a layer name as Blender writes one
/// (`ViewLayer.CryptoObject`): Blender's Cryptomatte node keys a file only when its Cryptomatte
/// channels are named `layer.pass.channel`, and Nuke's gizmo reads such names (it maps the dot
/// to `_`, as Nuke's EXR reader does).
pub const OBJECT: &str = "lightdepth.CryptoObject";
pub const MATERIAL: &str = "lightdepth.CryptoMaterial";

/// Distinct meshes counted per pixel.
pub const SLOTS: usize = 8;
/// Ranks written per layer (the specification's suggested 6: three RGBA channel sets).
pub const LEVELS: usize = 6;

/// One pixel's sample counts per mesh: `ids[i]` is a mesh index + 1 (0: a free slot).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct IdCounts {
    pub ids: [u32; SLOTS],
    pub counts: [u32; SLOTS],
}

impl IdCounts {
    pub const EMPTY: IdCounts = IdCounts { ids: [0; SLOTS], counts: [0; SLOTS] };

    /// Count a sample whose first hit lies on mesh `mesh`.
    #[inline]
    pub fn add(&mut self, mesh: u32) {
        let id = mesh.saturating_add(1);
        for i in 0..SLOTS {
            if self.ids[i] == id {
                self.counts[i] += 1;
                return;
            }
            if self.ids[i] == 0 {
                self.ids[i] = id;
                self.counts[i] = 1;
                return;
            }
        }
    }
}

/// MurmurHash3 of `name` as a Cryptomatte ID's bits: the exponent clamped to 1..254.
pub fn id_bits(name: &str) -> u32 {
    let h = murmur3::murmur3_32(&mut Cursor::new(name.as_bytes()), 0).unwrap_or(0);
    let exponent = ((h >> 23) & 0xff).clamp(1, 254);
    (h & 0x807f_ffff) | (exponent << 23)
}

/// The metadata key of a layer named `layer`: the first 7 hex digits of its hash.
pub fn key(layer: &str) -> String {
    let h = murmur3::murmur3_32(&mut Cursor::new(layer.as_bytes()), 0).unwrap_or(0);
    format!("{h:08x}")[..7].to_string()
}

/// `s` as a JSON string, ASCII only (the EXR header's text is 8-bit): other characters as
/// `\u` escapes, which a JSON reader turns back into the same UTF-8 name.
fn json_string(s: &str) -> String {
    let mut out = String::with_capacity(s.len() + 2);
    out.push('"');
    for c in s.chars() {
        match c {
            '"' => out.push_str("\\\""),
            '\\' => out.push_str("\\\\"),
            ' '..='~' => out.push(c),
            _ => {
                let mut units = [0u16; 2];
                for u in c.encode_utf16(&mut units) {
                    out.push_str(&format!("\\u{u:04x}"));
                }
            }
        }
    }
    out.push('"');
    out
}

/// The names a frame's IDs stand for: each mesh's name and material.
#[derive(Clone, Debug)]
pub struct Names {
    pub meshes: Vec<String>,
    /// `material_of[m]` indexes `materials` for mesh `m`.
    pub material_of: Vec<u32>,
    pub materials: Vec<String>,
}

impl Names {
    pub fn of(scene: &crate::scene::Scene) -> Names {
        Names {
            meshes: scene.meshes.iter().map(|m| m.name.clone()).collect(),
            material_of: scene.meshes.iter().map(|m| m.material).collect(),
            materials: scene.material_names.clone(),
        }
    }
}

/// One Cryptomatte layer of a frame: its channels (`{name}00.R` …) and header attributes.
pub struct Layer {
    pub channels: Vec<(String, Vec<f32>)>,
    pub attributes: Vec<(String, String)>,
}

/// The two layers, `CryptoObject` (by mesh name) and `CryptoMaterial`, of the pixels `ids` whose
/// sample counts are `samples`.
pub fn layers(ids: &[IdCounts], samples: &[u32], names: &Names) -> Vec<Layer> {
    let mesh_bits: Vec<u32> = names.meshes.iter().map(|n| id_bits(n)).collect();
    let material_bits: Vec<u32> = names.materials.iter().map(|n| id_bits(n)).collect();
    let of_material =
        |mesh: usize| names.material_of.get(mesh).and_then(|&m| material_bits.get(m as usize)).copied().unwrap_or(0);
    let object = layer(
        OBJECT,
        ids,
        samples,
        |mesh| mesh_bits.get(mesh).copied().unwrap_or(0),
        names.meshes.iter().zip(&mesh_bits),
    );
    let used: Vec<bool> = (0..names.materials.len()).map(|m| names.material_of.contains(&(m as u32))).collect();
    let material = layer(
        MATERIAL,
        ids,
        samples,
        of_material,
        names.materials.iter().zip(&material_bits).zip(used).filter(|(_, u)| *u).map(|(p, _)| p),
    );
    vec![object, material]
}

fn layer<'n>(
    name: &str,
    ids: &[IdCounts],
    samples: &[u32],
    bits_of_mesh: impl Fn(usize) -> u32,
    manifest: impl Iterator<Item = (&'n String, &'n u32)>,
) -> Layer {
    let n = ids.len();
    let mut channels: Vec<Vec<f32>> = vec![vec![0.0; n]; LEVELS * 2];
    for (p, (c, &s)) in ids.iter().zip(samples).enumerate() {
        // Counts by ID (meshes with the same name or material share one), ranked by coverage,
        // ties by ID so that the order does not depend on the slots' order.
        let mut by_id: Vec<(u32, u32)> = Vec::with_capacity(SLOTS);
        for (&id, &count) in c.ids.iter().zip(&c.counts) {
            if id == 0 || count == 0 {
                continue;
            }
            let bits = bits_of_mesh(id as usize - 1);
            match by_id.iter_mut().find(|(b, _)| *b == bits) {
                Some(e) => e.1 += count,
                None => by_id.push((bits, count)),
            }
        }
        by_id.sort_by(|a, b| b.1.cmp(&a.1).then(a.0.cmp(&b.0)));
        let total = s.max(1) as f32;
        for (rank, &(bits, count)) in by_id.iter().take(LEVELS).enumerate() {
            channels[rank * 2][p] = f32::from_bits(bits);
            channels[rank * 2 + 1][p] = count as f32 / total;
        }
    }
    let suffix = ["R", "G", "B", "A"];
    let channels =
        channels.into_iter().enumerate().map(|(i, v)| (format!("{name}{:02}.{}", i / 4, suffix[i % 4]), v)).collect();
    let mut entries: Vec<(String, u32)> = manifest.map(|(n, &b)| (n.clone(), b)).collect();
    entries.sort();
    entries.dedup();
    let manifest = entries.iter().map(|(n, b)| format!("{}:\"{b:08x}\"", json_string(n))).collect::<Vec<_>>().join(",");
    let k = key(name);
    let attributes = vec![
        (format!("cryptomatte/{k}/name"), name.to_string()),
        (format!("cryptomatte/{k}/hash"), "MurmurHash3_32".to_string()),
        (format!("cryptomatte/{k}/conversion"), "uint32_to_float32".to_string()),
        (format!("cryptomatte/{k}/manifest"), format!("{{{manifest}}}")),
    ];
    Layer { channels, attributes }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// IDs and keys as the specification's example and Blender 5.0.1 give them: the
    /// specification's manifest has `"bunny":"13851a76"`; Blender's, for objects named `bunny`
    /// and `red_ball` with material `gold`, `"red_ball":"f3b5c783"` and `"gold":"f0666add"`, under
    /// the keys `542cafa` and `c7dbf5e` for its layers `ViewLayer.CryptoObject` and
    /// `ViewLayer.CryptoMaterial`.
    #[test]
    fn ids_and_keys_match_the_specification_and_blender() {
        assert_eq!(format!("{:08x}", id_bits("bunny")), "13851a76");
        assert_eq!(format!("{:08x}", id_bits("red_ball")), "f3b5c783");
        assert_eq!(format!("{:08x}", id_bits("gold")), "f0666add");
        assert_eq!(key("ViewLayer.CryptoObject"), "542cafa");
        assert_eq!(key("ViewLayer.CryptoMaterial"), "c7dbf5e");
        // Every ID is a finite, normal float, also for names whose hash has an extreme exponent.
        for i in 0..20000 {
            let f = f32::from_bits(id_bits(&format!("mesh{i}")));
            assert!(f.is_normal(), "mesh{i}: {f}");
        }
    }

    #[test]
    fn coverages_rank_by_samples_and_materials_sum_their_meshes() {
        let names = Names {
            meshes: vec!["floor".into(), "ball".into(), "cube".into(), "ball".into()],
            material_of: vec![0, 1, 1, 2],
            materials: vec!["grey".into(), "gold".into(), "glass".into(), "unused".into()],
        };
        let mut c = IdCounts::EMPTY;
        // 10 samples: 1 on the floor, 4 on the cube, 3 on mesh 1 and 1 on mesh 3 (both named
        // "ball"), 1 that hit nothing.
        for m in [0, 2, 2, 2, 2, 1, 1, 1, 3] {
            c.add(m);
        }
        let l = layers(&[c], &[10], &names);
        let ch = |l: &Layer, n: &str| l.channels.iter().find(|(c, _)| c == n).unwrap().1[0];
        let obj = &l[0];
        assert_eq!(ch(obj, "lightdepth.CryptoObject00.R").to_bits(), id_bits("ball"));
        assert_eq!(ch(obj, "lightdepth.CryptoObject00.G"), 0.4);
        assert_eq!(ch(obj, "lightdepth.CryptoObject00.B").to_bits(), id_bits("cube"));
        assert_eq!(ch(obj, "lightdepth.CryptoObject00.A"), 0.4);
        assert_eq!(ch(obj, "lightdepth.CryptoObject01.R").to_bits(), id_bits("floor"));
        assert_eq!(ch(obj, "lightdepth.CryptoObject01.G"), 0.1);
        assert_eq!((ch(obj, "lightdepth.CryptoObject01.B"), ch(obj, "lightdepth.CryptoObject02.A")), (0.0, 0.0));
        assert_eq!(obj.channels.len(), 12);
        let mat = &l[1];
        // gold: the cube's 4 and mesh 1's 3.
        assert_eq!(ch(mat, "lightdepth.CryptoMaterial00.R").to_bits(), id_bits("gold"));
        assert_eq!(ch(mat, "lightdepth.CryptoMaterial00.G"), 0.7);
        let manifest = &mat.attributes.iter().find(|(k, _)| k.ends_with("/manifest")).unwrap().1;
        assert!(manifest.contains("\"gold\":\"f0666add\"") && !manifest.contains("unused"), "{manifest}");
        let manifest = &obj.attributes.iter().find(|(k, _)| k.ends_with("/manifest")).unwrap().1;
        assert_eq!(manifest.matches("\"ball\"").count(), 1, "{manifest}");
        assert!(obj.attributes.iter().any(|(k, v)| k == &format!("cryptomatte/{}/name", key(OBJECT)) && v == OBJECT));
        // A ninth mesh in one pixel is not counted; the eight kept are.
        let mut full = IdCounts::EMPTY;
        (0..9).for_each(|m| full.add(m));
        assert_eq!(full.ids, [1, 2, 3, 4, 5, 6, 7, 8]);
    }

    #[test]
    fn names_are_json_in_ascii() {
        assert_eq!(json_string("a\"b\\c"), r#""a\"b\\c""#);
        assert_eq!(json_string("Küche 🪑"), r#""K\u00fcche \ud83e\ude91""#);
    }
}
