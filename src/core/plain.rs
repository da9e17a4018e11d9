//! Messages in plain words. Libraries underneath (serde, ply-rs) sometimes put Rust's debug
//! formatting into their errors: `Some(Version { major: 1, minor: 0 })`, a string quoted with
//! escapes such as `"\u{202e}\0x"`. These helpers turn such fragments into what a user reads,
//! and shorten quotes of user text, which may be a whole line of a 100 MB file.

/// At most `max` characters of `text`, with "…" and the full length when cut.
pub fn quote(text: &str, max: usize) -> String {
    let n = text.chars().count();
    if n <= max {
        return text.to_string();
    }
    let head: String = text.chars().take(max).collect();
    format!("{head}… ({n} characters)")
}

/// `s` with Rust debug fragments of version numbers and quoted strings in plain words.
pub fn plain(s: &str) -> String {
    let s = versions(s);
    let s = options(&s);
    debug_strings(&s)
}

/// `DWAA(None)` as `DWAA` and `DWAA(Some(45.0))` as `DWAA (45.0)`: an upper-case name with an
/// optional parameter, as the EXR reader names compression methods.
fn options(s: &str) -> String {
    let mut out = String::with_capacity(s.len());
    let mut rest = s;
    while let Some(i) = rest.find("(None)").into_iter().chain(rest.find("(Some(")).min() {
        let name_start =
            rest[..i].rfind(|c: char| !(c.is_ascii_uppercase() || c.is_ascii_digit())).map_or(0, |k| k + 1);
        let name = &rest[name_start..i];
        if name.len() < 2 || !name.starts_with(|c: char| c.is_ascii_uppercase()) {
            out.push_str(&rest[..i + 1]);
            rest = &rest[i + 1..];
            continue;
        }
        out.push_str(&rest[..i]);
        let after = &rest[i..];
        if let Some(r) = after.strip_prefix("(None)") {
            rest = r;
        } else if let Some((value, r)) = after["(Some(".len()..].split_once("))") {
            out.push_str(&format!(" ({value})"));
            rest = r;
        } else {
            out.push_str(after);
            return out;
        }
    }
    out.push_str(rest);
    out
}

/// `Some(Version { major: 1, minor: 0 })` and `Version { major: 1, minor: 0 }` as `1.0`.
fn versions(s: &str) -> String {
    let mut out = s.to_string();
    while let Some(i) = out.find("Version { major: ") {
        let rest = &out[i + "Version { major: ".len()..];
        let Some((major, rest)) = rest.split_once(", minor: ") else { break };
        let Some((minor, _)) = rest.split_once(" }") else { break };
        if !(major.chars().all(|c| c.is_ascii_digit()) && minor.chars().all(|c| c.is_ascii_digit())) {
            break;
        }
        let whole = format!("Version {{ major: {major}, minor: {minor} }}");
        let (start, mut end) = (i, i + whole.len());
        let mut start = start;
        if out[..start].ends_with("Some(") && out[end..].starts_with(')') {
            start -= "Some(".len();
            end += 1;
        }
        out.replace_range(start..end, &format!("{major}.{minor}"));
    }
    out
}

/// Each `string "…"` in serde's wording (a debug-quoted string) as the string itself in double
/// quotes (cut short), or, where it holds control or invisible characters (which could also rewrite the terminal
/// line), as their code points.
fn debug_strings(s: &str) -> String {
    let key = "string \"";
    let mut out = String::new();
    let mut rest = s;
    while let Some(i) = rest.find(key) {
        out.push_str(&rest[..i]);
        let body = &rest[i + key.len()..];
        let Some((text, used)) = undebug(body) else {
            out.push_str(&rest[i..]);
            return out;
        };
        let odd: Vec<String> = text
            .chars()
            .filter(|c| c.is_control() || matches!(*c, '\u{200b}'..='\u{200f}' | '\u{202a}'..='\u{202e}' | '\u{2066}'..='\u{2069}' | '\u{feff}'))
            .map(|c| format!("U+{:04X}", c as u32))
            .collect();
        if odd.is_empty() {
            out.push_str(&format!("string \"{}\"", quote(&text, 80)));
        } else {
            out.push_str(&format!(
                "string of {} characters with control or invisible ones ({})",
                text.chars().count(),
                odd.join(", ")
            ));
        }
        rest = &body[used..];
    }
    out.push_str(rest);
    out
}

/// The string a Rust debug quote starting after its opening `"` stands for, and the bytes of
/// `body` it took (through the closing `"`).
fn undebug(body: &str) -> Option<(String, usize)> {
    let mut text = String::new();
    let mut chars = body.char_indices();
    while let Some((i, c)) = chars.next() {
        match c {
            '"' => return Some((text, i + 1)),
            '\\' => match chars.next()?.1 {
                'n' => text.push('\n'),
                't' => text.push('\t'),
                'r' => text.push('\r'),
                '0' => text.push('\0'),
                '\\' => text.push('\\'),
                '"' => text.push('"'),
                '\'' => text.push('\''),
                'u' => {
                    if chars.next()?.1 != '{' {
                        return None;
                    }
                    let mut hex = String::new();
                    for (_, h) in chars.by_ref() {
                        if h == '}' {
                            break;
                        }
                        hex.push(h);
                    }
                    text.push(char::from_u32(u32::from_str_radix(&hex, 16).ok()?)?);
                }
                _ => return None,
            },
            c => text.push(c),
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn debug_fragments_become_plain_words() {
        assert_eq!(
            plain("Encoding: Ascii, Version: Some(Version { major: 1, minor: 0 }) and Version { major: 2, minor: 10 }"),
            "Encoding: Ascii, Version: 1.0 and 2.10"
        );
        assert_eq!(
            plain(r#"invalid type: string "\u{202e}\0x", expected f32"#),
            "invalid type: string of 3 characters with control or invisible ones (U+202E, U+0000), expected f32"
        );
        assert_eq!(plain(r#"invalid type: string "red", expected f32"#), r#"invalid type: string "red", expected f32"#);
        assert_eq!(plain(r#"unknown variant "a\"b", expected"#), r#"unknown variant "a\"b", expected"#);
        assert_eq!(plain("nothing to change"), "nothing to change");
        assert_eq!(
            plain("invalid: compressed DWAA(None) data, PIZ and DWAB(Some(45.0)) and Some(x) (None)"),
            "invalid: compressed DWAA data, PIZ and DWAB (45.0) and Some(x) (None)"
        );
        // An unterminated quote is left as it is.
        assert_eq!(plain(r#"string "abc"#), r#"string "abc"#);
        assert_eq!(quote("abcdef", 4), "abcd… (6 characters)");
        assert_eq!(quote("abc", 4), "abc");
    }
}
