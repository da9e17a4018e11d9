//! The crate's layering, read from its source: every `crate::` and `super::` path in `src/`
//! (outside comments and string literals) is an edge from the module whose file it is in to
//! the module it names. The test fails on an edge to a higher layer, on a cycle between modules
//! (edges of `#[cfg(test)]` code left out, since a test may reach a sibling's fixtures), and on
//! a module file that does not open with a `//!` line saying what it owns.
//! `docs/architecture.md` draws the layers.

use std::collections::{BTreeMap, BTreeSet};
use std::path::{Path, PathBuf};

/// The layers, bottom to top: a module may use its own layer and those below.
const LAYERS: &[(&str, u32)] = &[
    ("core", 0),
    ("accel", 1),
    ("map", 1),
    ("scene", 2),
    ("shading", 3),
    ("image", 4),
    ("method", 5),
    ("render", 6),
    ("output", 7),
    ("cli", 8),
];

/// Macros exported at the crate root (`crate::say!`) and the module that defines them.
const ROOT_MACROS: &[(&str, &str)] = &[("say", "core::console"), ("out", "core::console")];

fn layer_of(module: &str) -> Option<u32> {
    let top = module.split("::").next()?;
    LAYERS.iter().find(|(name, _)| *name == top).map(|&(_, l)| l)
}

/// Every `.rs` file of the library (not the binaries under `src/bin` or `src/main.rs`) with its
/// module path (`method::integrator::support` for `src/method/integrator/support.rs`).
fn library_files(src: &Path) -> Vec<(PathBuf, String)> {
    fn walk(dir: &Path, out: &mut Vec<PathBuf>) {
        for e in std::fs::read_dir(dir).unwrap() {
            let p = e.unwrap().path();
            if p.is_dir() {
                walk(&p, out);
            } else if p.extension().is_some_and(|x| x == "rs") {
                out.push(p);
            }
        }
    }
    let mut files = Vec::new();
    walk(src, &mut files);
    files.sort();
    files
        .into_iter()
        .filter_map(|p| {
            let rel = p.strip_prefix(src).unwrap().with_extension("");
            let parts: Vec<String> = rel.iter().map(|c| c.to_string_lossy().into_owned()).collect();
            if parts[0] == "bin" || parts == ["main"] {
                return None;
            }
            let mut parts = parts;
            if parts.last().is_some_and(|l| l == "mod" || l == "lib") {
                parts.pop();
            }
            Some((p, parts.join("::")))
        })
        .collect()
}

/// Code with comments and the contents of string and char literals blanked out (lengths kept),
/// so that paths in documentation and messages are not read as edges.
fn code_only(src: &str) -> String {
    let b = src.as_bytes();
    let mut out = Vec::with_capacity(b.len());
    let mut i = 0;
    while i < b.len() {
        let rest = &b[i..];
        if rest.starts_with(b"//") {
            while i < b.len() && b[i] != b'\n' {
                out.push(b' ');
                i += 1;
            }
        } else if rest.starts_with(b"/*") {
            let mut depth = 0;
            while i < b.len() {
                if b[i..].starts_with(b"/*") {
                    depth += 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                } else if b[i..].starts_with(b"*/") {
                    depth -= 1;
                    out.extend_from_slice(b"  ");
                    i += 2;
                    if depth == 0 {
                        break;
                    }
                } else {
                    out.push(if b[i] == b'\n' { b'\n' } else { b' ' });
                    i += 1;
                }
            }
        } else if (rest.starts_with(b"r\"") || rest.starts_with(b"r#"))
            && (i == 0 || !(b[i - 1].is_ascii_alphanumeric() || b[i - 1] == b'_'))
        {
            // A raw string: r"…", r#"…"#, r##"…"##.
            let hashes = rest[1..].iter().take_while(|&&c| c == b'#').count();
            if rest.get(1 + hashes) != Some(&b'"') {
                out.push(b[i]);
                i += 1;
                continue;
            }
            let close: Vec<u8> = std::iter::once(b'"').chain(std::iter::repeat_n(b'#', hashes)).collect();
            out.extend(std::iter::repeat_n(b' ', 2 + hashes));
            i += 2 + hashes;
            while i < b.len() && !b[i..].starts_with(&close) {
                out.push(if b[i] == b'\n' { b'\n' } else { b' ' });
                i += 1;
            }
            out.extend(std::iter::repeat_n(b' ', close.len().min(b.len() - i)));
            i += close.len();
        } else if b[i] == b'"' {
            out.push(b' ');
            i += 1;
            while i < b.len() && b[i] != b'"' {
                let n = if b[i] == b'\\' { 2 } else { 1 };
                for _ in 0..n.min(b.len() - i) {
                    out.push(if b[i] == b'\n' { b'\n' } else { b' ' });
                    i += 1;
                }
            }
            out.push(b' ');
            i += 1;
        } else if b[i] == b'\'' {
            // A char literal ('x', '\n', '\''), else a lifetime ('a): left as it is.
            let len = if rest.get(1) == Some(&b'\\') {
                rest[2..].iter().position(|&c| c == b'\'').map(|p| p + 3)
            } else {
                let ch = std::str::from_utf8(&rest[1..rest.len().min(6)])
                    .ok()
                    .or_else(|| (2..6).rev().find_map(|k| std::str::from_utf8(&rest[1..rest.len().min(k)]).ok()));
                ch.and_then(|s| s.chars().next())
                    .map(|c| c.len_utf8())
                    .filter(|&n| rest.get(1 + n) == Some(&b'\''))
                    .map(|n| n + 2)
            };
            match len {
                Some(n) => {
                    out.extend(std::iter::repeat_n(b' ', n));
                    i += n;
                }
                None => {
                    out.push(b'\'');
                    i += 1;
                }
            }
        } else {
            out.push(b[i]);
            i += 1;
        }
    }
    String::from_utf8_lossy(&out).into_owned()
}

/// The byte ranges of `#[cfg(test)]` items (the attribute to the item's closing brace).
fn test_ranges(code: &str) -> Vec<(usize, usize)> {
    let b = code.as_bytes();
    let mut ranges = Vec::new();
    let mut from = 0;
    while let Some(p) = code[from..].find("#[cfg(test)]") {
        let start = from + p;
        let Some(open) = code[start..].find('{').map(|o| start + o) else { break };
        // An item ending in `;` before any brace (`#[cfg(test)] mod tests;`, a `use`) has no body.
        if code[start..open].contains(';') {
            let end = start + code[start..].find(';').unwrap();
            ranges.push((start, end));
            from = end;
            continue;
        }
        let mut depth = 0usize;
        let mut end = b.len();
        for (k, &c) in b.iter().enumerate().skip(open) {
            match c {
                b'{' => depth += 1,
                b'}' => {
                    depth -= 1;
                    if depth == 0 {
                        end = k;
                        break;
                    }
                }
                _ => {}
            }
        }
        ranges.push((start, end));
        from = end;
    }
    ranges
}

/// The paths a use tree or path expression starting at `s` names: `a::b`, `a::{b, c::d}`,
/// `{a, b::c}`, each expanded in full (`a::b`, `a::c::d`).
fn paths(s: &str) -> Vec<String> {
    fn ident(s: &str) -> (&str, &str) {
        let s = s.trim_start();
        let n = s.find(|c: char| !(c.is_alphanumeric() || c == '_')).unwrap_or(s.len());
        (&s[..n], &s[n..])
    }
    /// Parse one tree at `s` under `prefix`; returns the rest of the text.
    fn tree<'a>(s: &'a str, prefix: &str, out: &mut Vec<String>) -> &'a str {
        let s = s.trim_start();
        if let Some(inner) = s.strip_prefix('{') {
            let mut rest = inner;
            loop {
                rest = rest.trim_start();
                if let Some(r) = rest.strip_prefix('}') {
                    return r;
                }
                if let Some(r) = rest.strip_prefix(',') {
                    rest = r;
                    continue;
                }
                let before = rest.len();
                rest = tree(rest, prefix, out);
                if rest.len() == before {
                    return rest;
                }
            }
        }
        let (id, rest) = ident(s);
        if id.is_empty() {
            if let Some(rest) = s.strip_prefix('*') {
                out.push(prefix.to_string());
                return rest;
            }
            return s;
        }
        let path = if prefix.is_empty() { id.to_string() } else { format!("{prefix}::{id}") };
        let r = rest.trim_start();
        if let Some(r) = r.strip_prefix("::") {
            let before = r.len();
            let after = tree(r, &path, out);
            if after.len() == before {
                out.push(path);
            }
            after
        } else {
            out.push(path);
            rest
        }
    }
    let mut out = Vec::new();
    tree(s, "", &mut out);
    out
}

/// Where `path` (from the crate root) lands among `modules`: the longest module it starts with.
fn target_module(path: &str, modules: &BTreeSet<String>) -> Option<String> {
    let first = path.split("::").next().unwrap_or("");
    if let Some(&(_, m)) = ROOT_MACROS.iter().find(|(name, _)| *name == first) {
        return Some(m.to_string());
    }
    let parts: Vec<&str> = path.split("::").collect();
    (1..=parts.len()).rev().map(|k| parts[..k].join("::")).find(|p| modules.contains(p))
}

struct Edge {
    from: String,
    to: String,
    in_test: bool,
    line: usize,
}

fn edges(src: &Path) -> (Vec<Edge>, BTreeSet<String>, Vec<String>) {
    let files = library_files(src);
    let modules: BTreeSet<String> = files.iter().map(|(_, m)| m.clone()).filter(|m| !m.is_empty()).collect();
    let mut edges = Vec::new();
    let mut undocumented = Vec::new();
    for (path, module) in &files {
        let text = std::fs::read_to_string(path).unwrap();
        if !text.trim_start().starts_with("//!") {
            undocumented.push(path.display().to_string());
        }
        let code = code_only(&text);
        let tests = test_ranges(&code);
        let bytes = code.as_bytes();
        for (kw, base) in [("crate::", String::new()), ("super::", String::new())] {
            let mut from = 0;
            while let Some(p) = code[from..].find(kw) {
                let at = from + p;
                from = at + kw.len();
                // A whole word: not `$crate::`, `my_crate::` or `self::super::`.
                if at > 0 && (bytes[at - 1].is_ascii_alphanumeric() || bytes[at - 1] == b'_' || bytes[at - 1] == b'$') {
                    continue;
                }
                let prefix = if kw == "crate::" {
                    base.clone()
                } else {
                    // `super::` from module `a::b::c` (file a/b/c.rs or a/b/c/mod.rs) is `a::b`;
                    // inside an inline `mod tests` it is the file's own module.
                    let inline = tests.iter().any(|&(s, e)| s <= at && at <= e);
                    if inline {
                        module.clone()
                    } else {
                        module.rsplit_once("::").map_or(String::new(), |(p, _)| p.to_string())
                    }
                };
                let in_test = tests.iter().any(|&(s, e)| s <= at && at <= e);
                let line = code[..at].matches('\n').count() + 1;
                for p in paths(&code[from..]) {
                    let full = if prefix.is_empty() { p } else { format!("{prefix}::{p}") };
                    if let Some(to) = target_module(&full, &modules)
                        && to != *module
                    {
                        edges.push(Edge { from: module.clone(), to, in_test, line });
                    }
                }
            }
        }
    }
    (edges, modules, undocumented)
}

fn src_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("src")
}

#[test]
fn no_module_uses_a_higher_layer() {
    let (edges, modules, _) = edges(&src_dir());
    assert!(edges.len() > 100, "only {} edges read: the reader is broken", edges.len());
    for m in &modules {
        assert!(layer_of(m).is_some(), "module {m} is in no layer: add its folder to LAYERS and docs/architecture.md");
    }
    let upward: Vec<String> = edges
        .iter()
        .filter(|e| layer_of(&e.to) > layer_of(&e.from))
        .map(|e| format!("{} (line {}) uses {}", e.from, e.line, e.to))
        .collect();
    assert!(upward.is_empty(), "edges to a higher layer:\n  {}", upward.join("\n  "));
}

#[test]
fn modules_form_no_cycle() {
    let (edges, modules, _) = edges(&src_dir());
    // A module and its own submodules may use each other (a parent's types, a child's items).
    let related = |a: &str, b: &str| a.starts_with(&format!("{b}::")) || b.starts_with(&format!("{a}::"));
    let mut graph: BTreeMap<&str, BTreeSet<&str>> = modules.iter().map(|m| (m.as_str(), BTreeSet::new())).collect();
    for e in edges.iter().filter(|e| !e.in_test && !related(&e.from, &e.to)) {
        graph.get_mut(e.from.as_str()).unwrap().insert(e.to.as_str());
    }
    // Depth-first search for a back edge; the cycle is the path from its target.
    fn visit<'a>(
        m: &'a str,
        graph: &BTreeMap<&'a str, BTreeSet<&'a str>>,
        state: &mut BTreeMap<&'a str, u8>,
        stack: &mut Vec<&'a str>,
    ) -> Option<Vec<&'a str>> {
        state.insert(m, 1);
        stack.push(m);
        for &n in &graph[m] {
            match state.get(n).copied().unwrap_or(0) {
                1 => {
                    let at = stack.iter().position(|&s| s == n).unwrap();
                    let mut cycle = stack[at..].to_vec();
                    cycle.push(n);
                    return Some(cycle);
                }
                0 => {
                    if let Some(c) = visit(n, graph, state, stack) {
                        return Some(c);
                    }
                }
                _ => {}
            }
        }
        stack.pop();
        state.insert(m, 2);
        None
    }
    let mut state = BTreeMap::new();
    for &m in graph.keys() {
        if state.get(m).copied().unwrap_or(0) == 0
            && let Some(cycle) = visit(m, &graph, &mut state, &mut Vec::new())
        {
            panic!("a cycle between modules: {}", cycle.join(" -> "));
        }
    }
}

#[test]
fn every_module_says_what_it_owns() {
    let (_, _, undocumented) = edges(&src_dir());
    assert!(undocumented.is_empty(), "files without a leading //! line: {undocumented:?}");
}

/// The reader itself, on text whose edges are known: paths in comments and strings are not
/// edges, nested use trees expand in full, `super::` resolves against the file's module.
#[test]
fn the_reader_finds_exactly_the_paths_in_code() {
    let text = r##"//! doc naming crate::cli
use crate::{core::ray::Ray, map::{self, equirect}};
use super::sibling::Thing;
// crate::render in a comment
/* crate::output in a block */
fn f() -> &'static str { let _c = 'x'; let _q = '\''; "crate::cli in a string" }
fn g<'a>(x: &'a str) -> &'a str { let _r = r#"crate::cli"#; crate::scene::Scene::load; x }
#[cfg(test)]
mod tests {
    use super::*;
    use crate::method::integrator;
}
"##;
    let code = code_only(text);
    assert!(!code.contains("crate::cli") && !code.contains("crate::render") && !code.contains("crate::output"));
    assert_eq!(paths(" {core::ray::Ray, map::{self, equirect}};"), ["core::ray::Ray", "map::self", "map::equirect"]);
    let dir = std::env::temp_dir().join(format!("ld-layering-{}", std::process::id()));
    std::fs::create_dir_all(dir.join("shading")).unwrap();
    for m in ["core/ray", "map/equirect", "scene", "method/integrator", "shading/sibling"] {
        let p = dir.join(format!("{m}.rs"));
        std::fs::create_dir_all(p.parent().unwrap()).unwrap();
        std::fs::write(&p, "//! x\n").unwrap();
    }
    std::fs::write(dir.join("map.rs"), "//! x\n").unwrap();
    std::fs::write(dir.join("shading/probe.rs"), text).unwrap();
    let (edges, _, _) = edges(&dir);
    let mut found: Vec<(String, bool)> =
        edges.iter().filter(|e| e.from == "shading::probe").map(|e| (e.to.clone(), e.in_test)).collect();
    found.sort();
    std::fs::remove_dir_all(&dir).unwrap();
    let expect = [
        ("core::ray", false),
        ("map", false),
        ("map::equirect", false),
        ("method::integrator", true),
        ("scene", false),
        ("shading::sibling", false),
    ];
    assert_eq!(found, expect.map(|(m, t)| (m.to_string(), t)));
    assert!(layer_of("method::integrator") > layer_of("shading::probe"));
}
