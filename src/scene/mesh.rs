//! Triangle meshes: file loaders (OBJ, PLY / PLY.gz, glTF 2.0), procedural shapes, transforms
//! and validation.
//!
//! Everything produces a [`RawMesh`] in its own object space; [`RawMesh::transform`] places it
//! in the world (scale, then rotate, then translate; normals by the inverse transpose; a mirroring
//! scale flips the winding so geometric and shading normals stay on the same side). Winding is
//! counter-clockwise seen from the front, the side the normals point to.

use std::fs::File;
use std::io::{BufRead, BufReader, Read};
use std::path::Path;

use glam::{Mat3, Mat4, Quat, Vec2, Vec3};

use super::mesh_error::FileError;

/// A mesh before it is placed in the scene.
#[derive(Clone, Debug, Default, PartialEq)]
pub struct RawMesh {
    pub positions: Vec<Vec3>,
    pub normals: Option<Vec<Vec3>>,
    pub uvs: Option<Vec<Vec2>>,
    pub indices: Vec<[u32; 3]>,
}

/// Scale, then rotate, then translate.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct MeshTransform {
    pub translate: Vec3,
    pub rotate: Quat,
    pub scale: Vec3,
}

impl Default for MeshTransform {
    fn default() -> Self {
        MeshTransform { translate: Vec3::ZERO, rotate: Quat::IDENTITY, scale: Vec3::ONE }
    }
}

impl RawMesh {
    /// Append `other`, offsetting its indices. Attributes present in only one side are dropped.
    pub fn append(&mut self, other: RawMesh) {
        let base = self.positions.len() as u32;
        let had = !self.positions.is_empty();
        let n_self = self.positions.len();
        let n_other = other.positions.len();
        self.normals = match (self.normals.take(), other.normals) {
            (Some(mut a), Some(b)) => {
                a.extend(b);
                Some(a)
            }
            (None, Some(b)) if !had => Some(b),
            (Some(a), None) if n_other == 0 => Some(a),
            _ => None,
        };
        self.uvs = match (self.uvs.take(), other.uvs) {
            (Some(mut a), Some(b)) => {
                a.extend(b);
                Some(a)
            }
            (None, Some(b)) if !had => Some(b),
            (Some(a), None) if n_other == 0 => Some(a),
            _ => None,
        };
        let _ = n_self;
        self.positions.extend(other.positions);
        self.indices.extend(other.indices.into_iter().map(|t| t.map(|i| i.wrapping_add(base))));
    }

    /// Reverse the winding and the normals.
    pub fn flip(&mut self) {
        for t in &mut self.indices {
            t.swap(1, 2);
        }
        if let Some(n) = &mut self.normals {
            for v in n {
                *v = -*v;
            }
        }
    }

    /// Place in the world.
    pub fn transform(&mut self, t: &MeshTransform) {
        let m = Mat4::from_scale_rotation_translation(t.scale, t.rotate, t.translate);
        self.transform_matrix(&m);
    }

    /// Apply an affine matrix (normals by the inverse transpose; mirroring flips the winding).
    pub fn transform_matrix(&mut self, m: &Mat4) {
        for p in &mut self.positions {
            *p = m.transform_point3(*p);
        }
        let m3 = Mat3::from_mat4(*m);
        let det = m3.determinant();
        if let Some(n) = &mut self.normals {
            let nm = m3.inverse().transpose();
            for v in n.iter_mut() {
                *v = (nm * *v).normalize_or_zero();
            }
        }
        if det < 0.0 {
            for t in &mut self.indices {
                t.swap(1, 2);
            }
        }
    }

    /// The first vertex with a coordinate that is not finite.
    pub fn non_finite_vertex(&self) -> Option<usize> {
        self.positions.iter().position(|p| !p.is_finite())
    }

    /// First problem, if any: a non-finite vertex, an index out of range, no triangles.
    /// Unusable normals (non-finite or zero) or uv/normal arrays of the wrong length drop that
    /// attribute instead (shading falls back to the geometric normal).
    pub fn validate(&mut self) -> Result<(), String> {
        if let Some(i) = self.non_finite_vertex() {
            return Err(format!("vertex {i} is not finite: {}", self.positions[i]));
        }
        let n = self.positions.len();
        if let Some(t) = self.indices.iter().position(|tri| tri.iter().any(|&i| i as usize >= n)) {
            return Err(format!("triangle {t} has vertex index out of range: {:?} with {n} vertices", self.indices[t]));
        }
        if self.indices.is_empty() {
            return Err("has no triangles".into());
        }
        // The ray engines skip degenerate triangles: a mesh of nothing else would be invisible.
        if self.indices.iter().all(|&t| crate::accel::is_degenerate(&self.positions, t)) {
            let [a, b, c] = self.indices[0].map(|i| self.positions[i as usize]);
            return Err(format!(
                "all {} triangles are degenerate (a repeated vertex, zero area, or an area too large for f32), \
                 nothing would render: triangle 0 is {:?} at {a}, {b}, {c}",
                self.indices.len(),
                self.indices[0]
            ));
        }
        if let Some(nrm) = &mut self.normals {
            if nrm.len() != n || nrm.iter().any(|v| !v.is_finite() || v.length_squared() < 1e-12) {
                self.normals = None;
            } else {
                for v in nrm.iter_mut() {
                    *v = v.normalize();
                }
            }
        }
        if self.uv_problem().is_some() {
            self.uvs = None;
        }
        Ok(())
    }

    /// Why the texture coordinates are unusable (a count other than the vertices', or a
    /// non-finite one), if the mesh has them and they are; [`Self::validate`] drops them then.
    pub fn uv_problem(&self) -> Option<String> {
        let uv = self.uvs.as_ref()?;
        if uv.len() != self.positions.len() {
            return Some(format!("{} texture coordinates for {} vertices", uv.len(), self.positions.len()));
        }
        let i = uv.iter().position(|v| !v.is_finite())?;
        Some(format!("texture coordinate {i} is not finite: {}", uv[i]))
    }
}

// ---------------------------------------------------------------------------------------------
// Procedural shapes.

/// UV sphere with `segments` around the axis (≥ 3) and `rings` from pole to pole (≥ 2), smooth
/// normals and latitude-longitude texture coordinates (u = φ / 2π around +Z from +X, v = 1 at
/// the +Z pole, 0 at the −Z pole, as Blender's UV sphere). No degenerate triangles at the poles.
pub fn sphere(center: Vec3, radius: f32, segments: u32, rings: u32) -> RawMesh {
    let (s, r) = (segments.max(3), rings.max(2));
    let mut m = RawMesh { normals: Some(Vec::new()), uvs: Some(Vec::new()), ..Default::default() };
    for i in 0..=r {
        let theta = std::f32::consts::PI * i as f32 / r as f32;
        for j in 0..=s {
            let phi = std::f32::consts::TAU * j as f32 / s as f32;
            let n = Vec3::new(theta.sin() * phi.cos(), theta.sin() * phi.sin(), theta.cos());
            m.positions.push(center + n * radius);
            m.normals.as_mut().unwrap().push(n);
            m.uvs.as_mut().unwrap().push(Vec2::new(j as f32 / s as f32, 1.0 - i as f32 / r as f32));
        }
    }
    let v = |i: u32, j: u32| i * (s + 1) + j;
    for i in 0..r {
        for j in 0..s {
            if i != r - 1 {
                m.indices.push([v(i, j), v(i + 1, j), v(i + 1, j + 1)]);
            }
            if i != 0 {
                m.indices.push([v(i, j), v(i + 1, j + 1), v(i, j + 1)]);
            }
        }
    }
    m
}

/// A planar quad from four corners, counter-clockwise seen from the front.
pub fn quad_corners(c: [Vec3; 4]) -> RawMesh {
    let n = (c[1] - c[0]).cross(c[2] - c[0]).normalize_or_zero();
    RawMesh {
        positions: c.to_vec(),
        normals: Some(vec![n; 4]),
        uvs: Some(vec![Vec2::new(0.0, 0.0), Vec2::new(1.0, 0.0), Vec2::new(1.0, 1.0), Vec2::new(0.0, 1.0)]),
        indices: vec![[0, 1, 2], [0, 2, 3]],
    }
}

/// Tangent frame (t, b) with `t × b = n`, `t` the projection of `tangent` (default: +X, or +Y
/// when `n` is along X) onto the plane.
pub fn plane_frame(n: Vec3, tangent: Option<Vec3>) -> Option<(Vec3, Vec3, Vec3)> {
    let n = n.try_normalize()?;
    let hint = tangent.unwrap_or(if n.x.abs() > 0.9 { Vec3::Y } else { Vec3::X });
    let t = (hint - n * hint.dot(n)).try_normalize()?;
    Some((t, n.cross(t), n))
}

/// A `size.x × size.y` rectangle centred at `center` facing `normal`.
pub fn quad(center: Vec3, size: Vec2, normal: Vec3, tangent: Option<Vec3>) -> Option<RawMesh> {
    let (t, b, _) = plane_frame(normal, tangent)?;
    let (hx, hy) = (t * size.x * 0.5, b * size.y * 0.5);
    Some(quad_corners([center - hx - hy, center + hx - hy, center + hx + hy, center - hx + hy]))
}

/// Axis-aligned box with flat-shaded faces facing out (or in, for a room seen from inside).
pub fn box_mesh(min: Vec3, max: Vec3, inward: bool) -> RawMesh {
    let c = (min + max) * 0.5;
    let e = max - min;
    let faces = [
        (Vec3::X, Vec3::Y, Vec2::new(e.y, e.z), e.x),
        (-Vec3::X, Vec3::Z, Vec2::new(e.z, e.y), e.x),
        (Vec3::Y, Vec3::Z, Vec2::new(e.z, e.x), e.y),
        (-Vec3::Y, Vec3::X, Vec2::new(e.x, e.z), e.y),
        (Vec3::Z, Vec3::X, Vec2::new(e.x, e.y), e.z),
        (-Vec3::Z, Vec3::Y, Vec2::new(e.y, e.x), e.z),
    ];
    let mut m = RawMesh::default();
    for (n, t, size, depth) in faces {
        let (t, b) = (t, n.cross(t));
        let (hx, hy) = (t * size.x * 0.5, b * size.y * 0.5);
        let fc = c + n * depth * 0.5;
        m.append(quad_corners([fc - hx - hy, fc + hx - hy, fc + hx + hy, fc - hx + hy]));
    }
    if inward {
        m.flip();
    }
    m
}

/// A disk of `radius` at `center` facing `normal`, as a fan of `segments` (≥ 3) triangles.
pub fn disk(center: Vec3, radius: f32, normal: Vec3, segments: u32) -> Option<RawMesh> {
    let (t, b, n) = plane_frame(normal, None)?;
    let s = segments.max(3);
    let mut m = RawMesh { normals: Some(Vec::new()), uvs: Some(Vec::new()), ..Default::default() };
    m.positions.push(center);
    m.uvs.as_mut()?.push(Vec2::splat(0.5));
    for j in 0..s {
        let a = std::f32::consts::TAU * j as f32 / s as f32;
        let (sa, ca) = a.sin_cos();
        m.positions.push(center + (t * ca + b * sa) * radius);
        m.uvs.as_mut()?.push(Vec2::new(0.5 + 0.5 * ca, 0.5 + 0.5 * sa));
    }
    m.normals = Some(vec![n; s as usize + 1]);
    for j in 0..s {
        m.indices.push([0, 1 + j, 1 + (j + 1) % s]);
    }
    Some(m)
}

// ---------------------------------------------------------------------------------------------
// Files.

/// Load a mesh file by extension: `.obj`, `.ply`, `.ply.gz`, `.gltf`, `.glb`. All objects /
/// primitives in the file are merged into one mesh (glTF node transforms applied; glTF is Y-up
/// and is not converted: rotate it by [90, 0, 0] to stand it in a Z-up world).
pub fn load_file(path: &Path) -> Result<RawMesh, FileError> {
    let name = path.file_name().and_then(|s| s.to_str()).unwrap_or("").to_ascii_lowercase();
    if name.ends_with(".obj") {
        load_obj(path)
    } else if name.ends_with(".ply.gz") {
        let open = || File::open(path).map(|f| BufReader::new(flate2::read::GzDecoder::new(f)));
        load_ply(open().map_err(|e| e.to_string())?, || open().ok())
    } else if name.ends_with(".ply") {
        let open = || File::open(path).map(BufReader::new);
        load_ply(open().map_err(|e| e.to_string())?, || open().ok())
    } else if name.ends_with(".gltf") || name.ends_with(".glb") {
        Ok(load_gltf(path)?)
    } else {
        Err("unsupported mesh format: expected .obj, .ply, .ply.gz, .gltf or .glb".to_string().into())
    }
}

/// An OBJ file as tobj is given it: each line element (a line whose first word is `l`) as an
/// empty line, so that the lines keep their numbers. On the way it notes a sign of a texture
/// coordinate or normal index of 0 in a face, which tobj takes as absent; and it keeps from tobj,
/// as an empty line, a face with a texture coordinate or normal reference that counts back past
/// the first one read so far or lies beyond 2⁶⁰: tobj would multiply it into an overflow (a panic
/// where overflow is checked, and an abort in the fuzz build), and the loader reports the line.
struct TobjInput<R> {
    inner: R,
    line: Vec<u8>,
    pos: usize,
    /// A face line holds a `/0` (or `/-0`, `/+0`): an index of 0, or one with a leading zero.
    maybe_zero_index: bool,
    /// `vt` and `vn` lines read so far.
    texcoords: u64,
    normals: u64,
    /// A face was kept from tobj for a reference it cannot take.
    bad_reference: bool,
}

impl<R: BufRead> TobjInput<R> {
    fn new(inner: R) -> Self {
        TobjInput {
            inner,
            line: Vec::new(),
            pos: 0,
            maybe_zero_index: false,
            texcoords: 0,
            normals: 0,
            bad_reference: false,
        }
    }
}

/// Does face line `line` hold a texture coordinate or normal reference that tobj's index
/// arithmetic would overflow on, with `texcoords` and `normals` read so far: one counting back
/// past the first, or a huge one? Only lines with a `-` or a long number are parsed.
fn overflowing_reference(line: &[u8], texcoords: u64, normals: u64) -> bool {
    if !line.contains(&b'-') && line.len() < 20 {
        return false;
    }
    let Ok(text) = std::str::from_utf8(line) else { return false };
    text.split_ascii_whitespace().skip(1).any(|vertex| {
        vertex.split('/').enumerate().skip(1).take(2).any(|(k, r)| {
            let count = if k == 1 { texcoords } else { normals };
            match r.parse::<i64>() {
                Ok(x) if x < 0 => x.unsigned_abs() > count,
                Ok(x) => x > 1 << 60,
                // Not a number: tobj's own face error.
                Err(_) => false,
            }
        })
    })
}

/// Does `line` hold a `/` followed by `0`, `-0` or `+0`? The good path reads every face line
/// through this, so a first pass that vectorizes (no early exit) looks for a `/` before `0`, `-`
/// or `+`, and only a line with one (also one with a negative reference) is looked at closer.
fn may_hold_index_0(line: &[u8]) -> bool {
    let Some(after) = line.get(1..) else { return false };
    let suspect = line
        .iter()
        .zip(after)
        .fold(0u8, |found, (&a, &b)| found | u8::from((a == b'/') & ((b == b'0') | (b == b'-') | (b == b'+'))));
    suspect != 0
        && line.iter().enumerate().any(|(i, &b)| {
            b == b'/'
                && match line.get(i + 1) {
                    Some(b'0') => true,
                    Some(b'-' | b'+') => line.get(i + 2) == Some(&b'0'),
                    _ => false,
                }
        })
}

impl<R: BufRead> Read for TobjInput<R> {
    fn read(&mut self, out: &mut [u8]) -> std::io::Result<usize> {
        if self.pos == self.line.len() {
            self.line.clear();
            self.pos = 0;
            if self.inner.read_until(b'\n', &mut self.line)? == 0 {
                return Ok(0);
            }
            let first = self.line.split(|b| b.is_ascii_whitespace()).find(|w| !w.is_empty());
            match first {
                Some(b"l") => {
                    self.line.clear();
                    self.line.push(b'\n');
                }
                Some(b"vt") => self.texcoords += 1,
                Some(b"vn") => self.normals += 1,
                Some(b"f") => {
                    if overflowing_reference(&self.line, self.texcoords, self.normals) {
                        self.bad_reference = true;
                        self.line.clear();
                        self.line.push(b'\n');
                    } else if !self.maybe_zero_index {
                        self.maybe_zero_index = may_hold_index_0(&self.line);
                    }
                }
                _ => {}
            }
        }
        let n = out.len().min(self.line.len() - self.pos);
        out[..n].copy_from_slice(&self.line[self.pos..self.pos + n]);
        self.pos += n;
        Ok(n)
    }
}

fn load_obj(path: &Path) -> Result<RawMesh, FileError> {
    use super::obj_lines::{self, Problem};
    // tobj's errors carry no line: the file is scanned for it then (and only then).
    let at_line = |problem: Problem, message: String| match obj_lines::find(path, problem) {
        Some((line, what)) if message.is_empty() => FileError { line: Some(line), message: what },
        Some((line, what)) => FileError { line: Some(line), message: format!("{message}: {what}") },
        None => FileError { line: None, message },
    };
    let opts = tobj::LoadOptions { single_index: true, triangulate: true, ..Default::default() };
    let file = File::open(path).map_err(|e| format!("cannot read OBJ: {e}"))?;
    // Line elements are skipped: tobj reads `l` like `f`, so a polyline of three or more points
    // became a filled polygon. Materials are the scene's, so `mtllib` files are not read.
    let mut reader = BufReader::new(TobjInput::new(BufReader::new(file)));
    let no_mtl = |_: &Path| -> tobj::MTLLoadResult { Err(tobj::LoadError::OpenFileFailed) };
    // tobj multiplies a texture coordinate or normal reference that points before the first
    // one (`f 2/-12` after four `vt`) into an overflow, a panic where overflow is checked (a
    // debug build; the fuzz build found it). `TobjInput` keeps such faces from it; a panic of
    // tobj's all the same is a reference error, which the scan then finds.
    let loaded =
        std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| tobj::load_obj_buf(&mut reader, &opts, no_mtl)));
    let loaded = match loaded {
        Ok(l) => l,
        Err(_) => {
            let message = "cannot read OBJ: a face refers to a vertex, texture coordinate or normal that is not there"
                .to_string();
            for p in [Problem::TexcoordIndex, Problem::NormalIndex, Problem::VertexIndex, Problem::ColorIndex] {
                if let Some((line, what)) = obj_lines::find(path, p) {
                    return Err(FileError { line: Some(line), message: what });
                }
            }
            return Err(message.into());
        }
    };
    if reader.get_ref().bad_reference {
        for p in [Problem::TexcoordIndex, Problem::NormalIndex] {
            if let Some((line, what)) = obj_lines::find(path, p) {
                return Err(FileError { line: Some(line), message: what });
            }
        }
        return Err("cannot read OBJ: a face refers to a texture coordinate or normal that is not there"
            .to_string()
            .into());
    }
    let (models, _materials) = loaded.map_err(|e| {
        let message = format!("cannot read OBJ: {e}");
        match Problem::of(&e) {
            Some(p) => at_line(p, message),
            None => message.into(),
        }
    })?;
    // tobj takes a texture coordinate or normal index of 0 as absent, and the mesh then lacks
    // them: a face that may hold one is looked for.
    if reader.get_ref().maybe_zero_index
        && let Some((line, message)) = obj_lines::find(path, Problem::ZeroIndex)
    {
        return Err(FileError { line: Some(line), message });
    }
    let mut out = RawMesh::default();
    for model in models {
        let m = model.mesh;
        let positions: Vec<Vec3> = m.positions.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect();
        let n = positions.len();
        let normals = (m.normals.len() == 3 * n && n > 0)
            .then(|| m.normals.chunks_exact(3).map(|c| Vec3::new(c[0], c[1], c[2])).collect());
        let uvs = (m.texcoords.len() == 2 * n && n > 0)
            .then(|| m.texcoords.chunks_exact(2).map(|c| Vec2::new(c[0], c[1])).collect());
        if m.indices.len() % 3 != 0 {
            return Err(
                format!("OBJ object '{}' has {} indices, not a multiple of 3", model.name, m.indices.len()).into()
            );
        }
        let indices = m.indices.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
        out.append(RawMesh { positions, normals, uvs, indices });
    }
    // tobj makes a face of one or two vertices a degenerate triangle [a, a, a] or [a, b, b], as
    // a face written `f 1 2 2` comes out: only a scan can tell the first kind, an error, from
    // the other.
    if out.indices.iter().any(|t| t[1] == t[2])
        && let Some((line, message)) = obj_lines::find(path, Problem::ShortFace)
    {
        return Err(FileError { line: Some(line), message });
    }
    // The scene checks every mesh's vertices too, but without the line (nor the file's own
    // numbering: tobj renumbers the vertices in the order the faces use them).
    if let Some(i) = out.non_finite_vertex() {
        let e = at_line(Problem::NonFinite, String::new());
        if e.line.is_some() {
            let message = format!("{} (mesh vertex {i}): expected coordinates within ±3.4e38", e.message);
            return Err(FileError { message, ..e });
        }
    }
    Ok(out)
}

/// Load a PLY from `r`; `again` opens the file once more, to read the line of an error
/// ([`super::ply_lines`]).
fn load_ply<R: BufRead, A: BufRead>(r: R, again: impl Fn() -> Option<A>) -> Result<RawMesh, FileError> {
    use super::ply_lines;
    use ply_rs_bw::parser::{Parser, Reader};
    use ply_rs_bw::ply::{DefaultElement, Property};
    let parser = Parser::<DefaultElement>::new();
    let mut reader = Reader::new(r);
    let header = parser.read_header(&mut reader).map_err(|e| match again().and_then(ply_lines::header_problem) {
        Some((line, why)) => FileError { line: Some(line), message: format!("cannot read PLY: {why}") },
        None => FileError { line: e.line(), message: format!("cannot read PLY: {}", ply_lines::flat(&e)) },
    })?;
    let places = ply_lines::Payload { header: &header, first: reader.line() };
    let payload = parser
        .read_payload(&mut reader, &header)
        .map_err(|e| places.error(&e, |line| again().and_then(|f| ply_lines::line_text(f, line))))?;
    let verts = payload.get("vertex").ok_or("PLY file has no 'vertex' element".to_string())?;
    let get = |e: &DefaultElement, k: &str| e.get(k).and_then(Property::to_f32_lossy);
    let mut m = RawMesh::default();
    let mut normals = Vec::new();
    let mut uvs = Vec::new();
    let (mut has_n, mut has_uv) = (true, true);
    for (i, v) in verts.iter().enumerate() {
        let (Some(x), Some(y), Some(z)) = (get(v, "x"), get(v, "y"), get(v, "z")) else {
            return Err(format!("PLY vertex {i} lacks x, y or z").into());
        };
        m.positions.push(Vec3::new(x, y, z));
        match (get(v, "nx"), get(v, "ny"), get(v, "nz")) {
            (Some(a), Some(b), Some(c)) => normals.push(Vec3::new(a, b, c)),
            _ => has_n = false,
        }
        let uv = match (get(v, "u"), get(v, "v")) {
            (Some(a), Some(b)) => Some((a, b)),
            _ => match (get(v, "s"), get(v, "t")) {
                (Some(a), Some(b)) => Some((a, b)),
                _ => None,
            },
        };
        match uv {
            Some((a, b)) => uvs.push(Vec2::new(a, b)),
            None => has_uv = false,
        }
    }
    if has_n && !m.positions.is_empty() {
        m.normals = Some(normals);
    }
    if has_uv && !m.positions.is_empty() {
        m.uvs = Some(uvs);
    }
    if let Some(faces) = payload.get("face") {
        let n = m.positions.len();
        for (fi, f) in faces.iter().enumerate() {
            let list = f
                .get("vertex_indices")
                .or_else(|| f.get("vertex_index"))
                .ok_or_else(|| format!("PLY face {fi} has no vertex_indices list"))?;
            // As written (a negative one too), to check against the vertices.
            let idx: Vec<i64> = match list {
                Property::ListChar(v) => v.iter().map(|&i| i64::from(i)).collect(),
                Property::ListUChar(v) => v.iter().map(|&i| i64::from(i)).collect(),
                Property::ListShort(v) => v.iter().map(|&i| i64::from(i)).collect(),
                Property::ListUShort(v) => v.iter().map(|&i| i64::from(i)).collect(),
                Property::ListInt(v) => v.iter().map(|&i| i64::from(i)).collect(),
                Property::ListUInt(v) => v.iter().map(|&i| i64::from(i)).collect(),
                _ => return Err(format!("PLY face {fi}: vertex_indices is not a list of integers").into()),
            };
            if let Some(&i) = idx.iter().find(|&&i| !(0..n as i64).contains(&i)) {
                let range = if n == 0 {
                    "none, the file has no vertices".to_string()
                } else {
                    format!("0 to {} (the file has {n} vertices)", n - 1)
                };
                let message = format!("face {fi}: vertex index {i} is out of range: expected {range}");
                return Err(FileError { line: places.line_of("face", fi), message });
            }
            for k in 1..idx.len().saturating_sub(1) {
                m.indices.push([idx[0] as u32, idx[k] as u32, idx[k + 1] as u32]);
            }
        }
    }
    Ok(m)
}

/// Can accessor `a` be read as `what` (`dims` of one of `types`) within its buffer view? The
/// gltf crate's readers assume a valid file: a byteStride shorter than an element panics in
/// them, an index accessor of floats reaches an `unreachable!`, a VEC2 position is read as VEC3
/// (other bytes), and an accessor that overruns its view reads as absent.
fn check_accessor(
    a: &gltf::Accessor,
    what: &str,
    dims: gltf::accessor::Dimensions,
    types: &[gltf::accessor::DataType],
) -> Result<(), String> {
    let at = format!("accessor {} ({what})", a.index());
    if a.dimensions() != dims || !types.contains(&a.data_type()) {
        let types: Vec<String> = types.iter().map(|t| format!("{t:?}")).collect();
        return Err(format!(
            "{at} holds {:?} of {:?}: expected {dims:?} of {}",
            a.dimensions(),
            a.data_type(),
            types.join(" or ")
        ));
    }
    if a.count() == 0 {
        return Err(format!("{at} has no elements"));
    }
    // The bytes `count` elements of `size` from `offset` need in `view`, as the reader takes them.
    let fits = |view: gltf::buffer::View, offset: usize, count: usize, size: usize, role: &str| -> Result<(), String> {
        let stride = view.stride().unwrap_or(size);
        if stride < size {
            return Err(format!(
                "{at}: {role}buffer view {} has byteStride {stride}, less than its {size}-byte elements",
                view.index()
            ));
        }
        let end = view.offset() as u128 + view.length() as u128;
        if end > view.buffer().length() as u128 {
            return Err(format!(
                "{at}: {role}buffer view {} ends at byte {end}, past the end of buffer {} ({} bytes)",
                view.index(),
                view.buffer().index(),
                view.buffer().length()
            ));
        }
        let need = (count as u128 - 1) * stride as u128 + offset as u128 + size as u128;
        if need > view.length() as u128 {
            return Err(format!(
                "{at}: {role}{count} elements from byte {offset} need {need} bytes of buffer view {}, which holds {}",
                view.index(),
                view.length()
            ));
        }
        Ok(())
    };
    if let Some(view) = a.view() {
        fits(view, a.offset(), a.count(), a.size(), "")?;
    }
    if let Some(sparse) = a.sparse() {
        let n = sparse.count();
        if n > 0 {
            fits(
                sparse.indices().view(),
                sparse.indices().offset(),
                n,
                sparse.indices().index_type().size(),
                "sparse indices: ",
            )?;
            fits(sparse.values().view(), sparse.values().offset(), n, a.size(), "sparse values: ")?;
        }
    }
    Ok(())
}

/// `uri` with its `%XX` escapes turned into the bytes they stand for (an escape that is not two
/// hex digits is kept as written), as a glTF loader decodes a relative URI.
fn percent_decoded(uri: &str) -> Vec<u8> {
    let b = uri.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let hex = |c: u8| (c as char).to_digit(16);
        match (b[i], b.get(i + 1).copied().and_then(hex), b.get(i + 2).copied().and_then(hex)) {
            (b'%', Some(h), Some(l)) => {
                out.push((h * 16 + l) as u8);
                i += 3;
            }
            (c, ..) => {
                out.push(c);
                i += 1;
            }
        }
    }
    out
}

fn load_gltf(path: &Path) -> Result<RawMesh, String> {
    // Parsed without validation first: the crate's validation indexes the accessor list with a
    // primitive's POSITION index unchecked (a panic on an index past the list).
    let bytes = std::fs::read(path).map_err(|e| format!("cannot read glTF: {e}"))?;
    // A binary glTF's header length is checked here: the crate subtracts the header's 12 bytes
    // from it unchecked (an overflow on a shorter length; found by fuzzing).
    if let (Some(b"glTF"), Some(length)) = (bytes.get(..4), bytes.get(8..12)) {
        let length = u32::from_le_bytes(length.try_into().expect("4 bytes")) as usize;
        if length < 12 || length > bytes.len() {
            return Err(format!(
                "cannot read glTF: the binary header gives the file's length as {length} bytes, expected 12 to {} (the file's size)",
                bytes.len()
            ));
        }
    }
    let gltf::Gltf { document, blob } =
        gltf::Gltf::from_slice_without_validation(&bytes).map_err(|e| format!("cannot read glTF: {e}"))?;
    let json = document.into_json();
    for (mi, mesh) in json.meshes.iter().enumerate() {
        for (pi, prim) in mesh.primitives.iter().enumerate() {
            for (semantic, index) in &prim.attributes {
                if index.value() >= json.accessors.len() {
                    return Err(format!(
                        "cannot read glTF: meshes[{mi}].primitives[{pi}].attributes.{}: accessor {} does not exist (the file has {})",
                        match semantic {
                            gltf::json::validation::Checked::Valid(s) => s.to_string(),
                            gltf::json::validation::Checked::Invalid => "?".into(),
                        },
                        index.value(),
                        json.accessors.len()
                    ));
                }
            }
        }
    }
    // A buffer's relative URI is percent-decoded by the crate with an unwrap: one that decodes
    // to bytes that are not UTF-8 (`%AA`) panicked (found by fuzzing).
    for (bi, buffer) in json.buffers.iter().enumerate() {
        if let Some(uri) = buffer.uri.as_deref().filter(|u| !u.contains(':'))
            && String::from_utf8(percent_decoded(uri)).is_err()
        {
            return Err(format!(
                "cannot read glTF: buffers[{bi}].uri '{}' does not decode to UTF-8 text (expected a file name, percent-encoded as UTF-8)",
                crate::core::plain::quote(uri, 80)
            ));
        }
    }
    let document = gltf::Document::from_json(json).map_err(|e| format!("cannot read glTF: {e}"))?;
    let g = gltf::Gltf { document, blob };
    let buffers = gltf::import_buffers(&g.document, path.parent(), g.blob.clone())
        .map_err(|e| format!("cannot read glTF buffers: {e}"))?;
    let mut out = RawMesh::default();
    let roots: Vec<gltf::Node> = match g.document.default_scene().or_else(|| g.document.scenes().next()) {
        Some(s) => s.nodes().collect(),
        None => g.document.nodes().collect(),
    };
    let mut stack: Vec<(gltf::Node, Mat4)> = roots.into_iter().map(|n| (n, Mat4::IDENTITY)).collect();
    let mut guard = 0usize;
    while let Some((node, parent)) = stack.pop() {
        guard += 1;
        if guard > 1_000_000 {
            return Err("glTF node hierarchy too deep or cyclic".into());
        }
        let m = parent * Mat4::from_cols_array_2d(&node.transform().matrix());
        if let Some(mesh) = node.mesh() {
            for prim in mesh.primitives() {
                if prim.mode() != gltf::mesh::Mode::Triangles {
                    return Err(format!(
                        "glTF mesh '{}' has a {:?} primitive: only triangles are supported",
                        mesh.name().unwrap_or("?"),
                        prim.mode()
                    ));
                }
                {
                    use gltf::Semantic;
                    use gltf::accessor::{DataType as T, Dimensions as D};
                    let mesh_at =
                        |e: String| format!("glTF mesh '{}' (mesh {}): {e}", mesh.name().unwrap_or("?"), mesh.index());
                    let position = prim.get(&Semantic::Positions);
                    for (accessor, what, dims, types) in [
                        (position, "POSITION", D::Vec3, &[T::F32][..]),
                        (prim.get(&Semantic::Normals), "NORMAL", D::Vec3, &[T::F32][..]),
                        (prim.get(&Semantic::TexCoords(0)), "TEXCOORD_0", D::Vec2, &[T::F32, T::U8, T::U16][..]),
                        (prim.indices(), "indices", D::Scalar, &[T::U8, T::U16, T::U32][..]),
                    ] {
                        if let Some(a) = accessor {
                            check_accessor(&a, what, dims, types).map_err(mesh_at)?;
                        }
                    }
                }
                let reader = prim.reader(|b| buffers.get(b.index()).map(|d| &d.0[..]));
                let positions: Vec<Vec3> = reader
                    .read_positions()
                    .ok_or_else(|| {
                        format!("glTF mesh '{}' has a primitive without positions", mesh.name().unwrap_or("?"))
                    })?
                    .map(Vec3::from)
                    .collect();
                let normals = reader.read_normals().map(|it| it.map(Vec3::from).collect());
                // glTF puts the texture origin at the image's top-left; lightdepth, as OBJ and
                // Blender, at its bottom-left.
                let uvs =
                    reader.read_tex_coords(0).map(|it| it.into_f32().map(|[u, v]| Vec2::new(u, 1.0 - v)).collect());
                let flat: Vec<u32> = match reader.read_indices() {
                    Some(it) => it.into_u32().collect(),
                    None => (0..positions.len() as u32).collect(),
                };
                let indices = flat.chunks_exact(3).map(|c| [c[0], c[1], c[2]]).collect();
                let mut rm = RawMesh { positions, normals, uvs, indices };
                rm.transform_matrix(&m);
                out.append(rm);
            }
        }
        for c in node.children() {
            stack.push((c, m));
        }
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn references_tobj_would_overflow_on_are_told() {
        use super::overflowing_reference as bad;
        assert!(bad(b"f 1/-5 2/1 3/1\n", 4, 0), "back past the first of 4");
        assert!(!bad(b"f 1/-4 2/1 3/1\n", 4, 0), "back to the first");
        assert!(bad(b"f 1//-2 2//1 3//1\n", 0, 1), "a normal back past the first");
        assert!(bad(b"f 1/2305843009213693953 2/1 3/1\n", 4, 0), "beyond 2^60");
        assert!(!bad(b"f -1 -2 -3\n", 0, 0), "positions are tobj's to check");
        assert!(!bad(b"f 1/x 2/1 3/1\n", 4, 0), "not a number: tobj's face error");
    }

    fn check_outward(m: &RawMesh, center: Vec3) {
        for t in &m.indices {
            let [a, b, c] = t.map(|i| m.positions[i as usize]);
            let ng = (b - a).cross(c - a);
            assert!(ng.length() > 0.0, "degenerate triangle {t:?}");
            let centroid = (a + b + c) / 3.0;
            assert!(ng.dot(centroid - center) > 0.0, "triangle {t:?} faces inward");
            if let Some(n) = &m.normals {
                assert!(ng.dot(n[t[0] as usize]) > 0.0, "shading normal on the other side");
            }
        }
    }

    /// A texture coordinate reference before the first one (`f 2/-12`: the fuzzer's crashes in
    /// `fuzz/crashes/obj/`, an overflow inside tobj) is an error at its line.
    #[test]
    fn an_obj_reference_before_the_first_texture_coordinate_is_refused() {
        let dir = std::env::temp_dir().join(format!("ld-obj-before-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.obj");
        std::fs::write(&p, "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nf 1/1 2/-12 3/2\n").unwrap();
        let e = load_obj(&p).unwrap_err();
        assert_eq!(e.line, Some(6), "{}", e.message);
        for f in std::fs::read_dir(Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/crashes/obj")).unwrap() {
            let f = f.unwrap().path();
            let e = load_obj(&f).unwrap_err();
            assert!(e.line.is_some(), "{}: {}", f.display(), e.message);
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A buffer URI whose percent escapes are not UTF-8 (the fuzzer's crash in
    /// `fuzz/crashes/gltf/`, an unwrap inside the gltf crate) is an error naming the buffer.
    #[test]
    fn a_gltf_buffer_uri_that_is_not_utf8_is_refused() {
        assert_eq!(percent_decoded("a%20b%zz%4"), b"a b%zz%4");
        let crash = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/crashes/gltf/crash_85e6c536cc0c9f9e");
        let dir = std::env::temp_dir().join(format!("ld-gltf-uri-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let p = dir.join("m.gltf");
        std::fs::copy(&crash, &p).unwrap();
        let e = load_gltf(&p).unwrap_err();
        assert!(e.contains("buffers[") && e.contains("UTF-8"), "{e}");
        let _ = std::fs::remove_dir_all(&dir);
    }

    /// A binary glTF whose header gives a length shorter than the header itself (the fuzzer's
    /// crash `fuzz/crashes/glb/`, an overflow inside the gltf crate) or longer than the file.
    #[test]
    fn a_glb_header_length_outside_the_file_is_refused() {
        let dir = std::env::temp_dir().join(format!("ld-glb-length-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        let crash = Path::new(env!("CARGO_MANIFEST_DIR")).join("fuzz/crashes/glb/crash_2883a210513f7726");
        let mut long = std::fs::read(&crash).unwrap();
        long[8..12].copy_from_slice(&1_000_000u32.to_le_bytes());
        for (name, bytes) in [("short.glb", std::fs::read(&crash).unwrap()), ("long.glb", long)] {
            let path = dir.join(name);
            std::fs::write(&path, &bytes).unwrap();
            let e = load_gltf(&path).unwrap_err();
            assert!(
                e.contains("binary header gives the file's length as") && e.contains(&bytes.len().to_string()),
                "{e}"
            );
        }
        let _ = std::fs::remove_dir_all(&dir);
    }

    #[test]
    fn shapes_face_outward() {
        let mut s = sphere(Vec3::new(1.0, 2.0, 3.0), 0.5, 16, 8);
        s.validate().unwrap();
        check_outward(&s, Vec3::new(1.0, 2.0, 3.0));
        for p in &s.positions {
            assert!(((*p - Vec3::new(1.0, 2.0, 3.0)).length() - 0.5).abs() < 1e-5);
        }
        let b = box_mesh(Vec3::new(-1.0, -2.0, 0.0), Vec3::new(1.0, 2.0, 3.0), false);
        assert_eq!(b.indices.len(), 12);
        check_outward(&b, Vec3::new(0.0, 0.0, 1.5));
        let q = quad(Vec3::ZERO, Vec2::new(2.0, 1.0), Vec3::new(0.0, 0.0, 1.0), None).unwrap();
        assert!(q.normals.as_ref().unwrap()[0].dot(Vec3::Z) > 0.999);
        let d = disk(Vec3::ZERO, 1.0, -Vec3::Y, 12).unwrap();
        check_outward(&d, Vec3::Y);
    }

    #[test]
    fn mirroring_transform_keeps_normals_consistent() {
        let mut b = box_mesh(Vec3::splat(-1.0), Vec3::splat(1.0), false);
        b.transform(&MeshTransform { scale: Vec3::new(-1.0, 2.0, 1.0), translate: Vec3::X, ..Default::default() });
        check_outward(&b, Vec3::X);
    }

    #[test]
    fn a_zero_index_is_suspected_where_one_may_be() {
        for line in ["f 1/0 2/1 3/1\n", "f 1//0", "f 1/2/-0 2/2/2", "f 1/+0/1", "f 1/05/1 2/1/1 3/1/1\n", "/0"] {
            assert!(may_hold_index_0(line.as_bytes()), "{line}");
        }
        for line in ["f 1/10 2/1 3/1\n", "f 1/-1/-2 2/+3/-10", "f 10 20 30", "f 1/", "f 1/-", "", "/", "f 1/2/3 0 0"] {
            assert!(!may_hold_index_0(line.as_bytes()), "{line}");
        }
    }
}
