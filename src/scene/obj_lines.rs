//! Where in an OBJ file a problem is: the error path of [`super::mesh`]'s OBJ loader.
//!
//! tobj's errors say what went wrong ("face vertex index out of bounds") but not where. When it
//! fails, or when the loaded mesh shows a problem tobj lets through (a face of one or two
//! vertices, which it makes a degenerate triangle; a vertex that is not finite), the file is read
//! once more, here, line by line, following tobj 4's rules, to find the first line with that
//! problem. A load without such signs never comes here; one whose mesh holds a triangle with
//! a repeated vertex (`[a, b, b]`: also what tobj makes of a face written `f 1 2 2`, which is
//! accepted) reads the file once more to tell it from a short face, and one with a face line
//! holding a `/0` (also the start of an index written with a leading zero, `1/05`) to tell a
//! texture coordinate or normal index of 0 ([`Problem::ZeroIndex`]). Line elements (`l`) are
//! skipped by the loader, and here.
//!
//! tobj's rules, from its source: a `v` line is `x y z`, `x y z w` (divided by w, which must not
//! be 0) or `x y z r g b`; `vt` takes the first 2 numbers, `vn` 3; an `f` line lists
//! `v`, `v/vt`, `v/vt/vn` or `v//vn` references, positive from 1 or negative counting back from
//! the last read. The references are resolved when an object ends (at `o`, `g` or the end of the
//! file; also at some `usemtl`, which this scan does not follow), against everything read by
//! then; a texture coordinate or normal reference is checked only if the file has some, and a
//! `vt`/`vn` reference that comes out as 0 (written 0, or −1 back) counts as absent. One written
//! 0 is an error here all the same, with or without `vt`/`vn` lines in the file: OBJ indices
//! start at 1, and tobj's mesh would silently lack its texture coordinates or normals.

use std::collections::HashMap;
use std::io::{BufRead, BufReader};
use std::path::Path;

use glam::Vec3;

/// A kind of problem, matching the tobj error that reports it (or our own check).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub(crate) enum Problem {
    /// Not UTF-8 (tobj: read error).
    Encoding,
    /// A `v` line tobj cannot parse (position parse, scaling by zero, colour parse).
    Position,
    Texcoord,
    Normal,
    /// An `f` line whose references do not parse (face parse error).
    Face,
    /// An `f` line with no references (invalid polygon).
    EmptyFace,
    /// An `f` line of one or two vertices (tobj makes it a degenerate triangle).
    ShortFace,
    VertexIndex,
    TexcoordIndex,
    NormalIndex,
    /// A vertex without a colour in a file where earlier ones have one.
    ColorIndex,
    /// A `usemtl` without a name (tobj: material parse error).
    Usemtl,
    /// A vertex a face uses that is not finite once read into `f32`.
    NonFinite,
    /// A texture coordinate or normal reference written 0 (tobj takes it as absent).
    ZeroIndex,
}

impl Problem {
    /// The kind of problem a tobj error reports, if it is one a line can be found for.
    pub(crate) fn of(e: &tobj::LoadError) -> Option<Problem> {
        use tobj::LoadError as E;
        Some(match e {
            E::ReadError => Problem::Encoding,
            E::PositionParseError | E::ScalingByZeroError | E::ColorParseError => Problem::Position,
            E::TexcoordParseError => Problem::Texcoord,
            E::NormalParseError => Problem::Normal,
            E::FaceParseError => Problem::Face,
            E::InvalidPolygon => Problem::EmptyFace,
            E::FaceVertexOutOfBounds => Problem::VertexIndex,
            E::FaceTexCoordOutOfBounds => Problem::TexcoordIndex,
            E::FaceNormalOutOfBounds => Problem::NormalIndex,
            E::FaceColorOutOfBounds => Problem::ColorIndex,
            E::MaterialParseError => Problem::Usemtl,
            _ => return None,
        })
    }
}

/// The first line (1-based) of `path` with `problem`, and what is wrong there; `None` if the
/// file cannot be read or no line shows it. Called when tobj has reported `problem`: if no line
/// has it by tobj's rules as followed here, the first line that has it by the counts read so
/// far stands in (a reference past an object that tobj ended at a `usemtl`).
pub(crate) fn find(path: &Path, problem: Problem) -> Option<(usize, String)> {
    let mut scan = scan(BufReader::new(std::fs::File::open(path).ok()?), problem)?;
    scan.found.remove(&problem).or_else(|| scan.so_far.remove(&problem))
}

/// Scan `reader` up to the first line with `problem` (or to the end).
fn scan(mut reader: impl BufRead, problem: Problem) -> Option<Scan> {
    let mut scan = Scan { want: Some(problem), ..Scan::default() };
    let mut bytes = Vec::new();
    let mut line = 0;
    loop {
        bytes.clear();
        if reader.read_until(b'\n', &mut bytes).ok()? == 0 {
            break;
        }
        line += 1;
        let text = match std::str::from_utf8(&bytes) {
            Ok(t) => std::borrow::Cow::Borrowed(t),
            Err(e) => {
                scan.note(Problem::Encoding, line, format!("not UTF-8 (byte {} of the line)", e.valid_up_to() + 1));
                String::from_utf8_lossy(&bytes)
            }
        };
        scan.line(line, &text);
        if scan.found.contains_key(&problem) {
            return Some(scan);
        }
    }
    scan.end_object();
    Some(scan)
}

/// What a face reference points at.
#[derive(Clone, Copy, PartialEq)]
enum Target {
    Vertex,
    Texcoord,
    Normal,
}

impl Target {
    fn words(self) -> (&'static str, &'static str) {
        match self {
            Target::Vertex => ("face index", "vertices"),
            Target::Texcoord => ("texture coordinate index", "texture coordinates"),
            Target::Normal => ("normal index", "normals"),
        }
    }

    fn problem(self) -> Problem {
        match self {
            Target::Vertex => Problem::VertexIndex,
            Target::Texcoord => Problem::TexcoordIndex,
            Target::Normal => Problem::NormalIndex,
        }
    }
}

/// A reference past what was read when its line was: bad unless the rest of the object reads
/// enough (tobj resolves references when the object ends).
struct Forward {
    line: usize,
    target: Target,
    /// 0-based.
    index: usize,
    /// As written, and how many of its kind had been read at its line (the message is made
    /// only if it is reported: a file written faces first has one of these per reference).
    written: isize,
    read: usize,
}

impl Forward {
    fn message(&self) -> String {
        let (what, many) = self.target.words();
        format!("{what} {} is past the {} {many} read so far", self.written, self.read)
    }
}

#[derive(Default)]
struct Scan {
    /// The problem looked for.
    want: Option<Problem>,
    positions: usize,
    texcoords: usize,
    normals: usize,
    /// Colour components read (tobj keeps them apart from the positions).
    colors: usize,
    /// `v` lines whose position is not finite: 0-based index → (line, position).
    non_finite: HashMap<usize, (usize, Vec3)>,
    /// The current object's references past what had been read.
    forward: Vec<Forward>,
    /// The current object's vertex references (line, 0-based index), kept only when looking
    /// for [`Problem::ColorIndex`]: tobj checks the colours when the object ends.
    vertex_refs: Vec<(usize, usize)>,
    /// The first line of each problem, as tobj would see it.
    found: HashMap<Problem, (usize, String)>,
    /// The first line of each problem by the count read so far (forward references included):
    /// for files where tobj ended an object at a `usemtl`, which the scan does not follow.
    so_far: HashMap<Problem, (usize, String)>,
}

impl Scan {
    fn note(&mut self, problem: Problem, line: usize, message: String) {
        self.found.entry(problem).or_insert((line, message));
    }

    fn line(&mut self, line: usize, text: &str) {
        let mut words = text.split_whitespace();
        match words.next() {
            Some("v") => self.vertex(line, words),
            Some("vt") => {
                if let Err(m) = numbers(&mut words, 2, "a vt line", "(u v)") {
                    self.note(Problem::Texcoord, line, m);
                }
                self.texcoords += 1;
            }
            Some("vn") => {
                if let Err(m) = numbers(&mut words, 3, "a vn line", "(x y z)") {
                    self.note(Problem::Normal, line, m);
                }
                self.normals += 1;
            }
            // Line elements are skipped by the loader (see `mesh::load_obj`).
            Some("f") => self.face(line, words),
            Some("o" | "g") => self.end_object(),
            Some("usemtl") if text.split_once(' ').is_none_or(|(_, n)| n.trim().is_empty()) => {
                self.note(Problem::Usemtl, line, "usemtl needs a material name".into());
            }
            _ => {}
        }
    }

    fn vertex<'a>(&mut self, line: usize, mut words: impl Iterator<Item = &'a str>) {
        let index = self.positions;
        self.positions += 1;
        let mut p = match numbers(&mut words, 3, "a v line", "(x y z)") {
            Ok(p) => Vec3::new(p[0], p[1], p[2]),
            Err(m) => return self.note(Problem::Position, line, m),
        };
        let rest: Vec<&str> = words.collect();
        match rest[..] {
            [] => {}
            [w] => match w.parse::<f32>() {
                Ok(0.0) => {
                    return self.note(Problem::Position, line, "its weight w is 0 (x y z are divided by it)".into());
                }
                Ok(w) => p /= w,
                Err(_) => {
                    return self.note(
                        Problem::Position,
                        line,
                        format!("'{}' is not a number (the weight w after x y z)", crate::core::plain::quote(w, 40)),
                    );
                }
            },
            [_, _, _] => {
                // tobj keeps the components up to the first that does not parse.
                self.colors += rest.iter().take_while(|c| c.parse::<f32>().is_ok()).count();
            }
            _ => {
                let n = 3 + rest.len();
                return self.note(
                    Problem::Position,
                    line,
                    format!("a v line is x y z, x y z w or x y z r g b: this one has {n} values"),
                );
            }
        }
        if !p.is_finite() {
            self.non_finite.insert(index, (line, p));
        }
    }

    fn face<'a>(&mut self, line: usize, words: impl Iterator<Item = &'a str>) {
        let mut n = 0;
        for word in words {
            n += 1;
            let parts: Vec<&str> = word.split('/').collect();
            let numbers: Option<Vec<Option<isize>>> =
                parts.iter().map(|p| if p.is_empty() { Some(None) } else { p.parse().ok().map(Some) }).collect();
            let refs = match numbers {
                Some(r) if r.len() <= 3 => r,
                _ => {
                    let m = format!(
                        "'{}' is not a vertex reference (v, v/vt, v/vt/vn or v//vn, each a whole number)",
                        crate::core::plain::quote(word, 40)
                    );
                    return self.note(Problem::Face, line, m);
                }
            };
            let Some(v) = refs[0] else {
                self.note(
                    Problem::VertexIndex,
                    line,
                    format!("'{}' has no vertex index", crate::core::plain::quote(word, 40)),
                );
                continue;
            };
            self.reference(line, Target::Vertex, v);
            for (target, r) in [(Target::Texcoord, refs.get(1)), (Target::Normal, refs.get(2))] {
                if let Some(&Some(r)) = r {
                    self.reference(line, target, r);
                }
            }
        }
        match n {
            0 => self.note(Problem::EmptyFace, line, "a face needs at least 3 vertices, this one has none".into()),
            1 | 2 => {
                let m = format!("a face needs at least 3 vertices, this one has {n} (a line is written `l`)");
                self.note(Problem::ShortFace, line, m);
            }
            _ => {}
        }
    }

    /// One written reference `r` (1-based, or negative counting back) to a `target`.
    fn reference(&mut self, line: usize, target: Target, r: isize) {
        let (what, many) = target.words();
        let read = match target {
            Target::Vertex => self.positions,
            Target::Texcoord => self.texcoords,
            Target::Normal => self.normals,
        };
        if r == 0 {
            // tobj reports a vertex index of 0 and takes a texture coordinate or normal index
            // of 0 as absent.
            let problem = if target == Target::Vertex { Problem::VertexIndex } else { Problem::ZeroIndex };
            let m = format!(
                "{what} 0: expected a {what} from 1, or negative to count back from the last read (OBJ indices start at 1)"
            );
            return self.note(problem, line, m);
        }
        let resolved = if r < 0 { read as isize + r } else { r - 1 };
        // tobj takes a texture coordinate or normal reference that comes out at −1 as absent.
        if resolved == -1 && target != Target::Vertex {
            return;
        }
        if resolved < 0 {
            return self.note(
                target.problem(),
                line,
                format!("{what} {r} counts back past the first of the {read} {many} read so far"),
            );
        }
        let index = resolved as usize;
        if target == Target::Vertex {
            self.non_finite_use(index);
            if self.want == Some(Problem::ColorIndex) {
                self.vertex_refs.push((line, index));
            }
        }
        if index >= read {
            let f = Forward { line, target, index, written: r, read };
            self.so_far.entry(target.problem()).or_insert_with(|| (line, f.message()));
            self.forward.push(f);
        }
    }

    /// A face uses vertex `index` (0-based): is it one that is not finite?
    fn non_finite_use(&mut self, index: usize) {
        if let Some(&(at, p)) = self.non_finite.get(&index) {
            self.note(
                Problem::NonFinite,
                at,
                format!("vertex {} is not finite: {p} as read into 32-bit floats", index + 1),
            );
        }
    }

    /// The end of an object: tobj resolves its references against everything read by now.
    fn end_object(&mut self) {
        for f in std::mem::take(&mut self.forward) {
            let (read, checked) = match f.target {
                Target::Vertex => (self.positions, true),
                Target::Texcoord => (self.texcoords, self.texcoords > 0),
                Target::Normal => (self.normals, self.normals > 0),
            };
            if checked && f.index >= read {
                self.note(f.target.problem(), f.line, f.message());
            } else if f.target == Target::Vertex {
                self.non_finite_use(f.index);
            }
        }
        // tobj's colours are a list apart, as long as the coloured `v` lines: a vertex past it
        // has none.
        for (line, index) in std::mem::take(&mut self.vertex_refs) {
            if self.colors > 0 && index < self.positions && index.saturating_mul(3).saturating_add(2) >= self.colors {
                let m = format!(
                    "vertex {} has no colour, but {} of the `v` lines have one (r g b after x y z): give every vertex a colour or none",
                    index + 1,
                    self.colors / 3
                );
                self.note(Problem::ColorIndex, line, m);
            }
        }
    }
}

/// Parse `n` numbers from `words` as tobj does (`f32`, extra words ignored), or say why not.
fn numbers<'a>(
    words: &mut impl Iterator<Item = &'a str>,
    n: usize,
    what: &str,
    names: &str,
) -> Result<Vec<f32>, String> {
    let mut out = Vec::with_capacity(n);
    for w in words.take(n) {
        out.push(w.parse::<f32>().map_err(|_| format!("'{}' is not a number", crate::core::plain::quote(w, 40)))?);
    }
    if out.len() < n {
        return Err(format!("{what} needs {n} coordinates {names}, this one has {}", out.len()));
    }
    Ok(out)
}

#[cfg(test)]
mod tests {
    use super::*;

    /// The first line with `problem` by tobj's rules (not the stand-in of [`find`]).
    fn first(text: impl AsRef<[u8]>, problem: Problem) -> Option<(usize, String)> {
        scan(text.as_ref(), problem).unwrap().found.remove(&problem)
    }

    #[test]
    fn references_resolve_when_the_object_ends() {
        // Forward within the object: fine; past the object's end: not.
        assert_eq!(first("f 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", Problem::VertexIndex), None);
        // When no line breaks tobj's rules as followed here (tobj also ends an object at some
        // `usemtl`), `find` blames the first reference past what was read so far.
        let dir = std::env::temp_dir().join(format!("lightdepth-obj-lines-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        std::fs::write(dir.join("forward.obj"), "\nf 1 2 3\nv 0 0 0\nv 1 0 0\nv 0 1 0\n").unwrap();
        let (line, m) = find(&dir.join("forward.obj"), Problem::VertexIndex).unwrap();
        assert_eq!((line, m.as_str()), (2, "face index 1 is past the 0 vertices read so far"));
        let (line, m) = first("o a\nf 1 2 3\no b\nv 0 0 0\nv 1 0 0\nv 0 1 0\n", Problem::VertexIndex).unwrap();
        assert_eq!((line, m.as_str()), (2, "face index 1 is past the 0 vertices read so far"));
        // A texture coordinate reference in a file without any is not checked (tobj ignores it).
        assert_eq!(first("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1/9 2/9 3/9\n", Problem::TexcoordIndex), None);
        // Nor is one that comes out as absent (0, or −1 back), but 0 is a problem of its own.
        let zero = "v 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nf 1/-2 2/1 3/1\nf 1/0 2/-2 3/1\n";
        assert_eq!(first(zero, Problem::TexcoordIndex), None);
        let (line, m) = first(zero, Problem::ZeroIndex).unwrap();
        assert_eq!(line, 6, "{m}");
        assert!(
            m.starts_with("texture coordinate index 0: expected a texture coordinate index from 1, or negative"),
            "{m}"
        );
    }

    #[test]
    fn vertex_lines_follow_tobj() {
        let p = |t: &str| first(t, Problem::Position).map(|(l, m)| format!("{l}: {m}"));
        assert_eq!(p("v 1 2 3\nv 1 2 3 0.5\nv 1 2 3 1 0 0\n"), None);
        assert_eq!(p("v 1 2 3 0\n").unwrap(), "1: its weight w is 0 (x y z are divided by it)");
        assert_eq!(
            p("\nv 1 2 3 1 0\n").unwrap(),
            "2: a v line is x y z, x y z w or x y z r g b: this one has 5 values"
        );
        assert_eq!(p("v 1 2 3 w\n").unwrap(), "1: 'w' is not a number (the weight w after x y z)");
        let (line, m) = first("v 1 2 3 1e-45\nf 1 1 1\n", Problem::NonFinite).unwrap();
        assert_eq!((line, m.as_str()), (1, "vertex 1 is not finite: [inf, inf, inf] as read into 32-bit floats"));
        let (line, m) = first("v 0 0 0 1 1 1\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", Problem::ColorIndex).unwrap();
        assert_eq!(line, 4, "{m}");
        assert!(m.contains("vertex 2 has no colour, but 1 of the `v` lines have one"), "{m}");
        // Coloured vertices read after the face still count (tobj checks when the object ends).
        assert_eq!(first("v 0 0 0 1 1 1\nv 1 0 0\nf 1 2 2\nv 0 1 0 1 1 1\n", Problem::ColorIndex), None);
        let (line, m) = first(b"v 0 0 0\n\xff\n", Problem::Encoding).unwrap();
        assert_eq!((line, m.as_str()), (2, "not UTF-8 (byte 1 of the line)"));
    }
}
