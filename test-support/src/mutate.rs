//! Mutated TOML text for the property tests of the file loaders (`controller/tests/fuzz_config.rs`,
//! `sim-bridge/tests/fuzz_scenario.rs`, docs/testing.md): a shipped file with a few of its
//! `key = value` lines deleted, duplicated or renamed, values replaced by NaN, infinities,
//! negative, zero, huge or tiny numbers, numbers scaled, values of the wrong type, table headers
//! renamed, random bytes inserted or the text cut short.
//!
//! [`Mutation::expected_field`] tells, for the mutations whose error has one definite field (a
//! value of the wrong type, an unknown key), which field that is.

use proptest::prelude::*;
use proptest::sample::select;

/// Values that replace a value: out of every range, or of the wrong type.
pub const VALUES: &[&str] = &[
    "nan",
    "-nan",
    "inf",
    "-inf",
    "-1.0",
    "-1",
    "0",
    "0.0",
    "-0.0",
    "1",
    "2",
    "0.5",
    "1e308",
    "-1e308",
    "1e-320",
    "1e30",
    "1e12",
    "99",
    "9223372036854775807",
    "-9223372036854775808",
    "\"text\"",
    "\"\"",
    "true",
    "[1.0, 2.0]",
    "[]",
    "[nan, 0.0]",
    "[1e308, -1e308]",
    "{}",
];

/// One change to the text.
#[derive(Clone, Debug)]
pub enum Mutation {
    /// Deletes the n-th `key = value` line (n modulo their number, as for every index here).
    Delete(usize),
    /// Replaces the n-th line's value by one of [`VALUES`].
    Replace(usize, &'static str),
    /// Multiplies the n-th line's value, when it is a number (or each number of an array).
    Scale(usize, f64),
    /// Appends `x` to the n-th line's key (an unknown key).
    Rename(usize),
    /// Writes the n-th line twice (a duplicate key).
    Duplicate(usize),
    /// Appends `s` to the n-th table header (an unknown table).
    RenameTable(usize),
    /// Inserts bytes at a position of the text.
    Insert(usize, Vec<u8>),
    /// Cuts the text at a position.
    Truncate(usize),
}

/// A strategy for one mutation.
pub fn mutation() -> impl Strategy<Value = Mutation> {
    let factor = select(vec![-1.0, 0.0, 1e-9, 0.5, 2.0, 10.0, 1e3, 1e9, 1e300]);
    prop_oneof![
        3 => any::<usize>().prop_map(Mutation::Delete),
        6 => (any::<usize>(), select(VALUES)).prop_map(|(i, v)| Mutation::Replace(i, v)),
        4 => (any::<usize>(), factor).prop_map(|(i, f)| Mutation::Scale(i, f)),
        1 => any::<usize>().prop_map(Mutation::Rename),
        1 => any::<usize>().prop_map(Mutation::Duplicate),
        1 => any::<usize>().prop_map(Mutation::RenameTable),
        1 => (any::<usize>(), prop::collection::vec(any::<u8>(), 1..4))
            .prop_map(|(i, b)| Mutation::Insert(i, b)),
        1 => any::<usize>().prop_map(Mutation::Truncate),
    ]
}

/// A strategy for 1 to `max` mutations.
pub fn mutations(max: usize) -> impl Strategy<Value = Vec<Mutation>> {
    prop::collection::vec(mutation(), 1..=max)
}

/// The indices of the `key = value` lines of `lines` (comments, headers and blank lines
/// excluded).
fn key_lines(lines: &[String]) -> Vec<usize> {
    (0..lines.len())
        .filter(|&i| {
            let l = lines[i].trim_start();
            !l.starts_with('#') && !l.starts_with('[') && l.contains('=')
        })
        .collect()
}

fn headers(lines: &[String]) -> Vec<usize> {
    (0..lines.len())
        .filter(|&i| lines[i].trim_start().starts_with('['))
        .collect()
}

/// The `key` and `value` of a `key = value` line (its comment dropped).
fn split(line: &str) -> (&str, &str) {
    let (k, v) = line.split_once('=').unwrap_or((line, ""));
    let v = match v.find(" #") {
        Some(i) => &v[..i],
        None => v,
    };
    (k.trim(), v.trim())
}

/// `v` scaled by `f`, when it is a number or an array of numbers.
fn scaled(v: &str, f: f64) -> Option<String> {
    let num = |s: &str| s.trim().parse::<f64>().ok().map(|x| toml_float(x * f));
    if let Some(inner) = v.strip_prefix('[').and_then(|s| s.strip_suffix(']')) {
        let parts: Option<Vec<String>> = inner.split(',').map(num).collect();
        return parts.map(|p| format!("[{}]", p.join(", ")));
    }
    num(v)
}

/// A float as TOML writes it (`nan`, `inf`, always with a decimal point or exponent).
fn toml_float(x: f64) -> String {
    if x.is_nan() {
        "nan".into()
    } else if x.is_infinite() {
        if x > 0.0 { "inf" } else { "-inf" }.into()
    } else {
        format!("{x:e}")
    }
}

impl Mutation {
    /// Applies the mutation to `text`.
    pub fn apply(&self, text: &str) -> String {
        let mut lines: Vec<String> = text.lines().map(str::to_string).collect();
        let keys = key_lines(&lines);
        let heads = headers(&lines);
        let pick = |i: &usize, from: &[usize]| (!from.is_empty()).then(|| from[i % from.len()]);
        match self {
            Mutation::Delete(i) => {
                if let Some(l) = pick(i, &keys) {
                    lines.remove(l);
                }
            }
            Mutation::Replace(i, v) => {
                if let Some(l) = pick(i, &keys) {
                    let (k, _) = split(&lines[l]);
                    lines[l] = format!("{k} = {v}");
                }
            }
            Mutation::Scale(i, f) => {
                if let Some(l) = pick(i, &keys) {
                    let (k, v) = split(&lines[l]);
                    if let Some(s) = scaled(v, *f) {
                        lines[l] = format!("{k} = {s}");
                    }
                }
            }
            Mutation::Rename(i) => {
                if let Some(l) = pick(i, &keys) {
                    let (k, v) = split(&lines[l]);
                    lines[l] = format!("{k}x = {v}");
                }
            }
            Mutation::Duplicate(i) => {
                if let Some(l) = pick(i, &keys) {
                    let line = lines[l].clone();
                    lines.insert(l, line);
                }
            }
            Mutation::RenameTable(i) => {
                if let Some(l) = pick(i, &heads) {
                    let h = lines[l].trim().trim_end_matches(']').to_string();
                    lines[l] = format!("{h}s]");
                }
            }
            Mutation::Insert(..) | Mutation::Truncate(_) => {}
        }
        let mut out = lines.join("\n");
        out.push('\n');
        match self {
            Mutation::Insert(i, bytes) => {
                let mut b = out.into_bytes();
                let at = i % (b.len() + 1);
                b.splice(at..at, bytes.iter().copied());
                String::from_utf8_lossy(&b).into_owned()
            }
            Mutation::Truncate(i) => {
                let mut at = i % (out.len() + 1);
                while !out.is_char_boundary(at) {
                    at -= 1;
                }
                out.truncate(at);
                out
            }
            _ => out,
        }
    }

    /// The dotted field an error about this mutation of `text` must name, when it has one
    /// definite field: a renamed key (unknown) or a value replaced by one of another TOML type.
    /// `None` for the others (a bad number may be refused under a field it is checked against).
    pub fn expected_field(&self, text: &str) -> Option<String> {
        let lines: Vec<String> = text.lines().map(str::to_string).collect();
        let keys = key_lines(&lines);
        let (i, renamed, value) = match self {
            Mutation::Rename(i) => (i, true, None),
            Mutation::Replace(i, v) => (i, false, Some(*v)),
            _ => return None,
        };
        if keys.is_empty() {
            return None;
        }
        let l = keys[i % keys.len()];
        let (k, old) = split(&lines[l]);
        if let Some(v) = value {
            if kind(v) == kind(old) || kind(old) == Kind::Other {
                return None;
            }
            // An integer where a float is expected is a float to TOML readers.
            if kind(old) == Kind::Number && kind(v) == Kind::Number {
                return None;
            }
        }
        let table = lines[..l]
            .iter()
            .rev()
            .find(|h| h.trim_start().starts_with('['))
            .map(|h| h.trim().trim_matches(|c| c == '[' || c == ']').to_string());
        let key = if renamed {
            format!("{k}x")
        } else {
            k.to_string()
        };
        Some(match table {
            Some(t) => format!("{t}.{key}"),
            None => key,
        })
    }
}

#[derive(PartialEq, Eq, Clone, Copy)]
enum Kind {
    Number,
    Str,
    Bool,
    Array,
    Table,
    Other,
}

fn kind(v: &str) -> Kind {
    let v = v.trim();
    match v.chars().next() {
        Some('"') => Kind::Str,
        Some('[') => Kind::Array,
        Some('{') => Kind::Table,
        _ if v == "true" || v == "false" => Kind::Bool,
        _ if v.parse::<f64>().is_ok() || ["nan", "-nan", "inf", "-inf"].contains(&v) => {
            Kind::Number
        }
        _ => Kind::Other,
    }
}

/// Applies every mutation in turn.
pub fn apply_all(text: &str, mutations: &[Mutation]) -> String {
    mutations.iter().fold(text.to_string(), |t, m| m.apply(&t))
}

#[cfg(test)]
mod tests {
    use super::*;

    const TEXT: &str = "name = \"x\"\n[a]\nv = 1.5 # c\nw = [1.0, 2.0]\n";

    #[test]
    fn mutations_change_what_they_say() {
        let m = Mutation::Replace(1, "\"text\"");
        assert!(m.apply(TEXT).contains("v = \"text\""));
        assert_eq!(m.expected_field(TEXT).as_deref(), Some("a.v"));
        assert_eq!(Mutation::Replace(1, "nan").expected_field(TEXT), None);
        let m = Mutation::Scale(2, -1.0);
        assert!(
            m.apply(TEXT).contains("w = [-1e0, -2e0]"),
            "{}",
            m.apply(TEXT)
        );
        let m = Mutation::Rename(0);
        assert!(m.apply(TEXT).starts_with("namex = \"x\""));
        assert_eq!(m.expected_field(TEXT).as_deref(), Some("namex"));
        assert!(!Mutation::Delete(1).apply(TEXT).contains("v ="));
    }
}
