//! Where in a PLY file a problem is, and what it is: the error path of [`super::mesh`]'s PLY
//! loader.
//!
//! ply-rs-bw reads the payload one element after another in the header's order, an ASCII file
//! one element a line. Its errors carry a line number (in a binary file, the header's lines plus
//! the elements read), but not which element that is, and say what went wrong in several lines
//! of its parser's state. The element follows from the header's counts ([`Payload`]). In an
//! ASCII file the line is then read once more, here, and what is wrong with it is said by
//! ply-rs-bw's rules ([`line_problem`]): the values are numbers
//! (`[+-]digits[.digits][(e|E)[+-]digits]`: no `nan`, `inf` or `.5`) separated by spaces or tabs,
//! one for each scalar property in the header's order, and for a list its length and then that
//! many; values after the last property are ignored. A load without an error never comes here.

use std::io::{BufRead, ErrorKind};

use ply_rs_bw::parser::ParseError;
use ply_rs_bw::ply::{ElementDef, Encoding, Header, PropertyType, ScalarType};

use super::mesh_error::FileError;

/// Where the elements of a PLY payload are: in the header's order, from ply-rs-bw's line
/// `first` (the line after `end_header`).
pub(crate) struct Payload<'a> {
    pub header: &'a Header,
    pub first: usize,
}

impl Payload<'_> {
    /// The element at ply-rs-bw's line `line`: its definition, and its index among its kind.
    fn element_at(&self, line: usize) -> Option<(&ElementDef, usize)> {
        let mut offset = line.checked_sub(self.first)?;
        for def in self.header.elements.values() {
            if offset < def.count {
                return Some((def, offset));
            }
            offset -= def.count;
        }
        None
    }

    /// The line of element `index` of kind `name`, if the file is ASCII.
    pub fn line_of(&self, name: &str, index: usize) -> Option<usize> {
        if self.header.encoding != Encoding::Ascii {
            return None;
        }
        let mut line = self.first;
        for def in self.header.elements.values() {
            if def.name == name {
                return (index < def.count).then_some(line + index);
            }
            line += def.count;
        }
        None
    }

    /// ply-rs-bw's payload error `e` as a [`FileError`]: in an ASCII file at its line, saying
    /// what is wrong there (`reread` gives the text of a line); in a binary one with the
    /// element's index.
    pub fn error(&self, e: &ParseError, reread: impl FnOnce(usize) -> Option<String>) -> FileError {
        let ascii = self.header.encoding == Encoding::Ascii;
        let (Some(line), Some((def, index))) = (e.line(), e.line().and_then(|l| self.element_at(l))) else {
            return FileError { line: e.line().filter(|_| ascii), message: format!("cannot read PLY: {}", flat(e)) };
        };
        let (name, declared) = (&def.name, plural(def.count, &format!("{} element", def.name)));
        if !ascii {
            let what = match e.kind() {
                ErrorKind::UnexpectedEof => format!("the file ends within it (the header declares {declared})"),
                _ => flat(e),
            };
            return format!("cannot read PLY: {name} {index}: {what}").into();
        }
        match reread(line) {
            Some(text) => {
                let text = text.trim_end_matches(['\n', '\r']);
                let why = line_problem(def, text).unwrap_or_else(|| flat(e));
                let text = crate::core::plain::quote(text, 80);
                FileError { line: Some(line), message: format!("cannot read PLY: {name} {index}: '{text}': {why}") }
            }
            None => {
                let last = line - 1;
                let message = format!(
                    "cannot read PLY: the file ends after line {last}, before {name} {index} (the header declares {declared})"
                );
                FileError { line: Some(last), message }
            }
        }
    }
}

/// `n` and `what`, plural unless `n` is 1.
fn plural(n: usize, what: &str) -> String {
    if n == 1 { format!("1 {what}") } else { format!("{n} {what}s") }
}

/// A ply-rs-bw error's message on one line, without its line number (the caller places it).
pub(crate) fn flat(e: &ParseError) -> String {
    let text = e.to_string();
    let text = e.line().and_then(|l| text.strip_prefix(&format!("Line {l}: "))).unwrap_or(&text);
    let text = text.split(['\n', '\t']).map(str::trim).filter(|s| !s.is_empty()).collect::<Vec<_>>().join(" ");
    crate::core::plain::plain(&text)
}

/// What is wrong with a PLY header that ply-rs-bw refused, for the two faults its own message
/// gives in debug formatting: a first line that is not the magic `ply`, and a second `format`
/// line. The line (from 1) and the reason; `None` for other faults. Reads at most the header's
/// first 1000 lines, each up to 1 KiB.
pub(crate) fn header_problem(reader: impl BufRead) -> Option<(usize, String)> {
    let mut format: Option<(usize, String)> = None;
    for (i, line) in reader.split(b'\n').take(1000).enumerate() {
        let bytes = line.ok()?;
        let text = String::from_utf8_lossy(&bytes[..bytes.len().min(1024)]).trim_end_matches('\r').trim().to_string();
        let n = i + 1;
        if n == 1 {
            if text != "ply" {
                return Some((
                    1,
                    format!(
                        "the file does not start with the line 'ply' (the PLY magic number): line 1 is '{}'",
                        crate::core::plain::quote(&text, 60)
                    ),
                ));
            }
            continue;
        }
        if text == "end_header" {
            return None;
        }
        if text.split_whitespace().next() == Some("format") {
            if let Some((first, was)) = &format {
                return Some((
                    n,
                    format!(
                        "a second format line, '{}', after '{was}' on line {first}",
                        crate::core::plain::quote(&text, 60)
                    ),
                ));
            }
            format = Some((n, crate::core::plain::quote(&text, 60)));
        }
    }
    None
}

/// Line `line` (from 1) of `reader`, or `None` if it has fewer lines or cannot be read.
pub(crate) fn line_text(mut reader: impl BufRead, line: usize) -> Option<String> {
    let mut bytes = Vec::new();
    for _ in 0..line {
        bytes.clear();
        if reader.read_until(b'\n', &mut bytes).ok()? == 0 {
            return None;
        }
    }
    Some(String::from_utf8_lossy(&bytes).into_owned())
}

/// Why `text` (without its line break) does not read as an element `def`, by ply-rs-bw's rules.
fn line_problem(def: &ElementDef, text: &str) -> Option<String> {
    let values: Vec<&str> = text.split([' ', '\t']).filter(|v| !v.is_empty()).collect();
    if let Some(v) = values.iter().find(|v| !is_number(v)) {
        return Some(format!("'{}' is not a number", crate::core::plain::quote(v, 40)));
    }
    let ends = || format!("but the line ends after {}", plural(values.len(), "value"));
    let mut next = values.iter();
    for (name, p) in &def.properties {
        match &p.data_type {
            PropertyType::Scalar(t) => {
                let Some(v) = next.next() else { return Some(format!("{name}: expected {}, {}", expected(t), ends())) };
                if !reads_as(t, v) {
                    return Some(format!("{name} = {v}: expected {}", expected(t)));
                }
            }
            PropertyType::List(_, t) => {
                // ply-rs-bw reads a list's length as a usize, whatever the header's type.
                let Some(length) = next.next() else {
                    return Some(format!("{name}: expected a list's length, {}", ends()));
                };
                let Ok(n) = length.parse::<usize>() else {
                    return Some(format!("{name}: a list's length of {length}: expected a whole number >= 0"));
                };
                let items: Vec<&&str> = next.by_ref().take(n).collect();
                if items.len() < n {
                    return Some(format!(
                        "{name}: expected {n} values after the list's length, the line has {}",
                        items.len()
                    ));
                }
                if let Some(v) = items.iter().find(|v| !reads_as(t, v)) {
                    return Some(format!("{name}: {v}: expected {}", expected(t)));
                }
            }
        }
    }
    None
}

/// A number as ply-rs-bw's grammar has it: `[+-]digits[.digits][(e|E)[+-]digits]`.
fn is_number(v: &str) -> bool {
    fn unsigned(s: &str) -> &str {
        s.strip_prefix(['-', '+']).unwrap_or(s)
    }
    /// What follows the digits `s` starts with, if it starts with some.
    fn after_digits(s: &str) -> Option<&str> {
        let n = s.bytes().take_while(u8::is_ascii_digit).count();
        (n > 0).then(|| &s[n..])
    }
    let Some(mut rest) = after_digits(unsigned(v)) else { return false };
    if let Some(fraction) = rest.strip_prefix('.') {
        let Some(r) = after_digits(fraction) else { return false };
        rest = r;
    }
    if let Some(exponent) = rest.strip_prefix(['e', 'E']) {
        let Some(r) = after_digits(unsigned(exponent)) else { return false };
        rest = r;
    }
    rest.is_empty()
}

/// Does `v` (a number) read as a `t`, as ply-rs-bw parses it?
fn reads_as(t: &ScalarType, v: &str) -> bool {
    match t {
        ScalarType::Char => v.parse::<i8>().is_ok(),
        ScalarType::UChar => v.parse::<u8>().is_ok(),
        ScalarType::Short => v.parse::<i16>().is_ok(),
        ScalarType::UShort => v.parse::<u16>().is_ok(),
        ScalarType::Int => v.parse::<i32>().is_ok(),
        ScalarType::UInt => v.parse::<u32>().is_ok(),
        ScalarType::Float => v.parse::<f32>().is_ok(),
        ScalarType::Double => v.parse::<f64>().is_ok(),
    }
}

fn expected(t: &ScalarType) -> &'static str {
    match t {
        ScalarType::Char => "a char (a whole number from -128 to 127)",
        ScalarType::UChar => "a uchar (a whole number from 0 to 255)",
        ScalarType::Short => "a short (a whole number from -32768 to 32767)",
        ScalarType::UShort => "a ushort (a whole number from 0 to 65535)",
        ScalarType::Int => "an int (a 32-bit whole number)",
        ScalarType::UInt => "a uint (a 32-bit whole number >= 0)",
        ScalarType::Float => "a float",
        ScalarType::Double => "a double",
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn numbers_follow_the_grammar() {
        for v in ["0", "-1", "+2", "1.5", "1e5", "1.5E-3", "-0.25e+2", "007"] {
            assert!(is_number(v), "{v}");
        }
        for v in ["", "x", "nan", "inf", ".5", "5.", "1e", "1e+", "--1", "1.5.2", "1,5", "0x1f"] {
            assert!(!is_number(v), "{v}");
        }
    }

    #[test]
    fn a_line_is_explained_property_by_property() {
        let header = "ply\nformat ascii 1.0\nelement vertex 1\nproperty float x\nproperty char c\nproperty list uchar uint idx\nend_header\n";
        let header = ply_rs_bw::parser::Parser::<ply_rs_bw::ply::DefaultElement>::new()
            .read_ply_header(&mut header.as_bytes())
            .unwrap();
        let def = &header.elements["vertex"];
        let p = |text: &str| line_problem(def, text);
        assert_eq!(p("1.5 -3 2 7 8"), None);
        assert_eq!(p("1.5 -3 2 7 8 9 10"), None, "values after the last are ignored");
        assert_eq!(p("1.5\t-3  2 7 8"), None);
        assert_eq!(p("1.5 -3 2 7 x").unwrap(), "'x' is not a number");
        assert_eq!(
            p("1.5").unwrap(),
            "c: expected a char (a whole number from -128 to 127), but the line ends after 1 value"
        );
        assert_eq!(p("1.5 200 0").unwrap(), "c = 200: expected a char (a whole number from -128 to 127)");
        assert_eq!(p("1.5 1").unwrap(), "idx: expected a list's length, but the line ends after 2 values");
        assert_eq!(p("1.5 1 -2").unwrap(), "idx: a list's length of -2: expected a whole number >= 0");
        assert_eq!(p("1.5 1 2 7").unwrap(), "idx: expected 2 values after the list's length, the line has 1");
        assert_eq!(p("1.5 1 2 7 -8").unwrap(), "idx: -8: expected a uint (a 32-bit whole number >= 0)");
    }
}
