//! Configuration documents: one file, the files it `extends`, and `--set role.key=value`
//! overrides, merged into one TOML table that remembers where each value came from.
//!
//! This module owns the overlay rules (see the parent module's documentation for the path rule):
//!
//! - `extends = "base.toml"` at the top of a file loads that file first (its path relative to
//!   the extending file's directory); the extending file's values then win. Tables merge key by
//!   key; any other value (a number, a string, an array, an array of tables such as
//!   `[[push]]`) replaces the base's value as a whole. A base may extend another base.
//! - An [`Override`] replaces one value after the files are merged.
//!
//! Deserialising and checking the merged table name the file a bad value came from (or the
//! `--set` argument that gave it), see [`Document::deserialize`] and [`Document::checker`].

use std::collections::BTreeMap;
use std::fmt;
use std::path::{Path, PathBuf};
use std::str::FromStr;

use super::{field_from_message, parse_toml, Checker, ConfigError};

/// The key that names a base file.
pub const EXTENDS: &str = "extends";

/// How many files an `extends` chain may hold (a guard against cycles through links).
const MAX_DEPTH: usize = 16;

/// Which configuration file an [`Override`] addresses.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Role {
    /// The robot file (`robot.…`).
    Robot,
    /// The controller file (`controller.…`).
    Controller,
    /// The scenario file (`scenario.…`, `sim-bridge` only).
    Scenario,
}

impl Role {
    /// The role's name, as written before the first dot of a `--set` key.
    pub fn name(self) -> &'static str {
        match self {
            Role::Robot => "robot",
            Role::Controller => "controller",
            Role::Scenario => "scenario",
        }
    }

    fn from_name(name: &str) -> Option<Role> {
        [Role::Robot, Role::Controller, Role::Scenario]
            .into_iter()
            .find(|r| r.name() == name)
    }
}

/// A `--set role.key=value` argument that could not be used.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct OverrideError {
    /// The argument as given.
    pub given: String,
    /// What is wrong.
    pub message: String,
}

impl fmt::Display for OverrideError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "--set {}: {}", self.given, self.message)
    }
}

impl std::error::Error for OverrideError {}

/// One `--set role.key=value`: replaces the value at the dotted `key` of the file of `role`.
#[derive(Clone, Debug, PartialEq)]
pub struct Override {
    /// The file addressed.
    pub role: Role,
    /// The dotted key inside that file (`solver.threads`).
    pub key: String,
    /// The value, parsed as a TOML value.
    pub value: toml::Value,
    /// The argument as given (`controller.solver.threads=1`), to name it in errors.
    pub given: String,
}

impl FromStr for Override {
    type Err = OverrideError;

    /// Parses `role.key=value`. The value is a TOML value (`3`, `0.25`, `true`, `"text"`,
    /// `[0.1, 0.0]`, `{ backend = "reduced" }`); a bare word that is no TOML value (`realtime`,
    /// `out/x.toml`) is taken as a string.
    fn from_str(given: &str) -> Result<Override, OverrideError> {
        let fail = |message: String| OverrideError {
            given: given.to_string(),
            message,
        };
        let (path, text) = given
            .split_once('=')
            .ok_or_else(|| fail("expected role.key=value".into()))?;
        let path = path.trim();
        let (role, key) = path.split_once('.').ok_or_else(|| {
            fail(match Role::from_name(path) {
                Some(_) => format!("`{path}` names no key: expected role.key=value"),
                None => format!(
                    "`{path}` names no role: expected role.key=value, the role controller, \
                     robot or scenario"
                ),
            })
        })?;
        let role = Role::from_name(role).ok_or_else(|| {
            fail(format!(
                "unknown role `{role}`: expected controller, robot or scenario"
            ))
        })?;
        let bare = |s: &str| {
            !s.is_empty()
                && s.chars()
                    .all(|c| c.is_ascii_alphanumeric() || c == '_' || c == '-')
        };
        if !key.split('.').all(bare) {
            return Err(fail(format!(
                "`{key}` is not a dotted key of letters, digits, `_` and `-`"
            )));
        }
        let value = parse_value(text.trim()).ok_or_else(|| {
            fail(format!(
                "`{}` is not a TOML value (write strings in quotes)",
                text.trim()
            ))
        })?;
        if key == EXTENDS {
            return Err(fail(format!(
                "`{EXTENDS}` cannot be set: give the other file instead"
            )));
        }
        Ok(Override {
            role,
            key: key.to_string(),
            value,
            given: given.to_string(),
        })
    }
}

/// A TOML value, or a bare word (letters, digits and `_-./:+`) taken as a string.
fn parse_value(text: &str) -> Option<toml::Value> {
    if let Ok(mut t) = format!("v = {text}").parse::<toml::Table>() {
        if t.len() == 1 {
            return t.remove("v");
        }
    }
    let word = !text.is_empty()
        && text
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || "_-./:+".contains(c));
    word.then(|| toml::Value::String(text.to_string()))
}

/// Refuses overrides whose role is not one of `allowed` (what a command line accepts).
pub fn check_roles(overrides: &[Override], allowed: &[Role]) -> Result<(), OverrideError> {
    match overrides.iter().find(|o| !allowed.contains(&o.role)) {
        None => Ok(()),
        Some(o) => {
            let names: Vec<String> = allowed.iter().map(|r| format!("{}.", r.name())).collect();
            Err(OverrideError {
                given: o.given.clone(),
                message: format!(
                    "this command sets no {} file (it accepts {})",
                    o.role.name(),
                    names.join(", ")
                ),
            })
        }
    }
}

/// Where a value of a [`Document`] came from.
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum Origin {
    /// A file (the top file or one it extends).
    File(PathBuf),
    /// A `--set` argument, as given.
    Set(String),
}

/// A configuration file merged with the files it extends and with overrides.
#[derive(Clone, Debug, PartialEq)]
pub struct Document {
    /// The file named on the command line (or in another file).
    top: PathBuf,
    /// The merged values, without `extends`.
    table: toml::Table,
    /// Origin of every value that is not a table, by dotted key.
    origins: BTreeMap<String, Origin>,
    /// The top file's text when nothing was merged into it (errors then give its line numbers).
    single: Option<String>,
}

impl Document {
    /// Reads `path` and the files it extends.
    pub fn load(path: &Path) -> Result<Document, ConfigError> {
        load_chain(path, &mut Vec::new())
    }

    /// Parses `text` as if read from `path` (to name the file in errors and to find the files
    /// it extends).
    pub fn parse(path: &Path, text: &str) -> Result<Document, ConfigError> {
        parse_chain(path, text, &mut Vec::new())
    }

    /// The file this document was loaded from.
    pub fn path(&self) -> &Path {
        &self.top
    }

    /// The merged values.
    pub fn table(&self) -> &toml::Table {
        &self.table
    }

    /// Applies the overrides of `role`, in order (the others are ignored).
    pub fn apply(&mut self, overrides: &[Override], role: Role) -> Result<(), ConfigError> {
        for o in overrides.iter().filter(|o| o.role == role) {
            self.set(o)?;
        }
        Ok(())
    }

    fn set(&mut self, o: &Override) -> Result<(), ConfigError> {
        let parts: Vec<&str> = o.key.split('.').collect();
        let (leaf, parents) = parts.split_last().expect("a key has one part at least");
        let mut table = &mut self.table;
        for (i, part) in parents.iter().enumerate() {
            let entry = table
                .entry(part.to_string())
                .or_insert_with(|| toml::Value::Table(toml::Table::new()));
            table = match entry {
                toml::Value::Table(t) => t,
                other => {
                    return Err(ConfigError {
                        file: self.top.clone(),
                        field: parts[..=i].join("."),
                        message: format!(
                            "is a {}, not a table: --set {} cannot set a key inside it",
                            other.type_str(),
                            o.given
                        ),
                    })
                }
            };
        }
        table.insert(leaf.to_string(), o.value.clone());
        record(
            &mut self.origins,
            &o.key,
            &o.value,
            &Origin::Set(o.given.clone()),
        );
        self.single = None;
        Ok(())
    }

    /// Deserialises the merged values. An error names the file the offending value came from
    /// (the top file when that cannot be told, e.g. for a missing key) and the field.
    pub fn deserialize<T: serde::de::DeserializeOwned>(&self) -> Result<T, ConfigError> {
        if let Some(text) = &self.single {
            // The file's own text gives the line; the field comes from the merged values
            // (toml's message names a key only for some errors: for a value of the wrong type
            // it quotes the value, `floating point `NaN``).
            return parse_toml(&self.top, text).map_err(|mut e| {
                if let Err(merged) = self.deserialize_merged::<T>() {
                    e.field = merged.field;
                }
                e
            });
        }
        self.deserialize_merged()
    }

    /// [`Document::deserialize`] of the merged values written out as TOML.
    fn deserialize_merged<T: serde::de::DeserializeOwned>(&self) -> Result<T, ConfigError> {
        let text = toml::to_string(&self.table).map_err(|e| ConfigError {
            file: self.top.clone(),
            field: String::new(),
            message: format!("cannot merge the files: {e}"),
        })?;
        toml::from_str(&text).map_err(|e: toml::de::Error| {
            let (at, header) = e.span().map(|s| key_at(&text, s.start)).unwrap_or_default();
            // toml points at the offending key, or at the table header for a missing key.
            let named = field_from_message(e.message());
            let field = if e.message().starts_with("missing field") && !named.is_empty() {
                if header {
                    join(&at, &named)
                } else {
                    named
                }
            } else {
                at
            };
            self.error(&field, e.message().to_string())
        })
    }

    /// A checker whose errors name the file (or `--set` argument) each field came from.
    pub fn checker(&self) -> Checker<'_> {
        Checker::for_document(self)
    }

    /// The error for `field`, naming where its value came from.
    pub(super) fn error(&self, field: &str, message: String) -> ConfigError {
        match self.origin(field) {
            Some(Origin::File(f)) => ConfigError {
                file: f.clone(),
                field: field.to_string(),
                message,
            },
            Some(Origin::Set(given)) => ConfigError {
                file: self.top.clone(),
                field: field.to_string(),
                message: format!("{message} (value given by --set {given})"),
            },
            None => ConfigError {
                file: self.top.clone(),
                field: field.to_string(),
                message,
            },
        }
    }

    /// Where the value at `field` came from (`push[1].start_s` and `foot.length_m` style keys):
    /// its own origin, else that of the array or value holding it, else the one origin shared
    /// by every value inside it; `None` when that cannot be told.
    pub fn origin(&self, field: &str) -> Option<&Origin> {
        let key = strip_indices(field);
        let mut prefix = key.as_str();
        loop {
            if let Some(o) = self.origins.get(prefix) {
                return Some(o);
            }
            match prefix.rfind('.') {
                Some(i) => prefix = &prefix[..i],
                None => break,
            }
        }
        let inside = format!("{key}.");
        let mut found = self
            .origins
            .iter()
            .filter(|(k, _)| k.starts_with(&inside))
            .map(|(_, o)| o);
        let first = found.next()?;
        found.all(|o| o == first).then_some(first)
    }

    /// A path read from the value at `key`: as it is when absolute; else relative to the
    /// directory of the file that set it, or to the working directory when `--set` gave it.
    pub fn resolve_path(&self, key: &str, path: &Path) -> PathBuf {
        if path.is_absolute() {
            return path.to_path_buf();
        }
        match self.origin(key) {
            Some(Origin::File(f)) => f.parent().unwrap_or(Path::new("")).join(path),
            Some(Origin::Set(_)) => path.to_path_buf(),
            None => self.top.parent().unwrap_or(Path::new("")).join(path),
        }
    }
}

fn load_chain(path: &Path, seen: &mut Vec<PathBuf>) -> Result<Document, ConfigError> {
    let text = std::fs::read_to_string(path).map_err(|e| ConfigError {
        file: path.to_path_buf(),
        field: String::new(),
        message: format!("cannot read file: {e}"),
    })?;
    parse_chain(path, &text, seen)
}

fn parse_chain(path: &Path, text: &str, seen: &mut Vec<PathBuf>) -> Result<Document, ConfigError> {
    let mut table: toml::Table = parse_toml(path, text)?;
    let here = Origin::File(path.to_path_buf());
    let Some(base) = table.remove(EXTENDS) else {
        let mut origins = BTreeMap::new();
        record_table(&mut origins, "", &table, &here);
        return Ok(Document {
            top: path.to_path_buf(),
            table,
            origins,
            single: Some(text.to_string()),
        });
    };
    let err = |message: String| ConfigError {
        file: path.to_path_buf(),
        field: EXTENDS.to_string(),
        message,
    };
    let base = match base {
        toml::Value::String(s) => PathBuf::from(s),
        other => {
            return Err(err(format!(
                "must be the path of another file, got a {}",
                other.type_str()
            )))
        }
    };
    let base = if base.is_absolute() {
        base
    } else {
        path.parent().unwrap_or(Path::new("")).join(base)
    };
    let id = std::fs::canonicalize(path).unwrap_or_else(|_| path.to_path_buf());
    if seen.contains(&id) {
        return Err(err("the files extend each other in a cycle".into()));
    }
    if seen.len() >= MAX_DEPTH {
        return Err(err(format!(
            "more than {MAX_DEPTH} files extend each other"
        )));
    }
    if !base.is_file() {
        return Err(err(format!(
            "no file {} (a path in a file is relative to its directory)",
            base.display()
        )));
    }
    seen.push(id);
    let mut doc = load_chain(&base, seen)?;
    merge(&mut doc.table, table, "", &here, &mut doc.origins);
    doc.top = path.to_path_buf();
    doc.single = None;
    Ok(doc)
}

/// Merges `over` into `base`: tables key by key, anything else replaced.
fn merge(
    base: &mut toml::Table,
    over: toml::Table,
    prefix: &str,
    origin: &Origin,
    origins: &mut BTreeMap<String, Origin>,
) {
    for (k, v) in over {
        let key = join(prefix, &k);
        match (base.get_mut(&k), v) {
            (Some(toml::Value::Table(b)), toml::Value::Table(o)) => {
                merge(b, o, &key, origin, origins);
            }
            (_, v) => {
                record(origins, &key, &v, origin);
                base.insert(k, v);
            }
        }
    }
}

/// Records `origin` for `value` at `key` (for each value inside it when it is a table),
/// forgetting what `key` held before.
fn record(origins: &mut BTreeMap<String, Origin>, key: &str, value: &toml::Value, origin: &Origin) {
    let inside = format!("{key}.");
    origins.retain(|k, _| k != key && !k.starts_with(&inside));
    match value {
        toml::Value::Table(t) => record_table(origins, key, t, origin),
        _ => {
            origins.insert(key.to_string(), origin.clone());
        }
    }
}

fn record_table(
    origins: &mut BTreeMap<String, Origin>,
    prefix: &str,
    table: &toml::Table,
    origin: &Origin,
) {
    for (k, v) in table {
        record(origins, &join(prefix, k), v, origin);
    }
}

fn join(prefix: &str, key: &str) -> String {
    if prefix.is_empty() {
        key.to_string()
    } else {
        format!("{prefix}.{key}")
    }
}

/// `push[1].start_s` → `push.start_s`.
fn strip_indices(field: &str) -> String {
    let mut out = String::with_capacity(field.len());
    let mut depth = 0;
    for c in field.chars() {
        match c {
            '[' => depth += 1,
            ']' => depth -= 1,
            _ if depth == 0 => out.push(c),
            _ => {}
        }
    }
    out
}

/// The dotted key at byte `pos` of TOML text written by `toml::to_string` (a `[table]` or
/// `[[array]]` header, or `key = value` under the last header), and whether it is a header.
fn key_at(text: &str, pos: usize) -> (String, bool) {
    let pos = pos.min(text.len());
    let line_start = text[..pos].rfind('\n').map_or(0, |i| i + 1);
    let line = text[line_start..].lines().next().unwrap_or("");
    let header_of = |l: &str| {
        let l = l.trim();
        l.starts_with('[')
            .then(|| l.trim_matches(|c| c == '[' || c == ']').trim().to_string())
    };
    if let Some(h) = header_of(line) {
        return (unquote(&h), true);
    }
    let header = text[..line_start]
        .lines()
        .rev()
        .find_map(header_of)
        .unwrap_or_default();
    let key = line.split('=').next().unwrap_or("").trim();
    (unquote(&join(&header, key)), false)
}

fn unquote(key: &str) -> String {
    key.replace('"', "")
}

#[cfg(test)]
mod tests {
    use super::*;

    fn scratch(name: &str) -> PathBuf {
        let d = std::env::temp_dir().join(format!("miqp-layers-{}-{name}", std::process::id()));
        let _ = std::fs::remove_dir_all(&d);
        std::fs::create_dir_all(&d).unwrap();
        d
    }

    #[test]
    fn overrides_parse_as_toml_values() {
        let o: Override = "controller.solver.threads=1".parse().unwrap();
        assert_eq!(
            (o.role, o.key.as_str()),
            (Role::Controller, "solver.threads")
        );
        assert_eq!(o.value, toml::Value::Integer(1));
        let v = |s: &str| s.parse::<Override>().unwrap().value;
        assert_eq!(
            v("robot.limits.max_step_length_m=0.25"),
            toml::Value::Float(0.25)
        );
        assert_eq!(
            v("scenario.clock=\"realtime\""),
            v("scenario.clock=realtime")
        );
        assert_eq!(
            v("x.y=true".replace("x.", "robot.").as_str()),
            toml::Value::Boolean(true)
        );
        let a = v("scenario.initial.com_vel=[0.1, 0.0]");
        assert_eq!(a.as_array().map(Vec::len), Some(2));
        let t = v("scenario.simulator={ backend = \"reduced\", dcm_gain = 1.0 }");
        assert!(t.is_table());
        for (bad, needle) in [
            ("solver.threads=1", "unknown role `solver`"),
            ("controller=1", "names no key"),
            ("threads=1", "names no role"),
            ("controller.solver.threads", "role.key=value"),
            ("controller.solver..threads=1", "dotted key"),
            ("controller.solver.threads=[1,", "not a TOML value"),
            ("controller.extends=\"x.toml\"", "cannot be set"),
        ] {
            let e = bad.parse::<Override>().unwrap_err().to_string();
            assert!(e.contains(bad) && e.contains(needle), "{bad}: {e}");
        }
        let sets = vec!["scenario.duration_s=3".parse().unwrap()];
        let e = check_roles(&sets, &[Role::Controller, Role::Robot]).unwrap_err();
        assert!(e.to_string().contains("no scenario file"), "{e}");
    }

    #[test]
    fn overlays_merge_tables_key_by_key_and_replace_the_rest() {
        let d = scratch("merge");
        std::fs::create_dir_all(d.join("sub")).unwrap();
        std::fs::write(
            d.join("base.toml"),
            "a = 1\nlist = [1, 2]\n[t]\nx = 1\ny = 2\n[[arr]]\nv = 1\n[[arr]]\nv = 2\n",
        )
        .unwrap();
        std::fs::write(
            d.join("sub/mid.toml"),
            "extends = \"../base.toml\"\n[t]\ny = 3\n",
        )
        .unwrap();
        let top = d.join("top.toml");
        std::fs::write(
            &top,
            "extends = \"sub/mid.toml\"\nlist = [9]\n[t]\nz = 4\n[[arr]]\nv = 7\n",
        )
        .unwrap();
        let doc = Document::load(&top).unwrap();
        let expected: toml::Table = "a = 1\nlist = [9]\n[t]\nx = 1\ny = 3\nz = 4\n[[arr]]\nv = 7\n"
            .parse()
            .unwrap();
        assert_eq!(doc.table(), &expected);
        let file = |o: Option<&Origin>| match o {
            Some(Origin::File(f)) => f.file_name().unwrap().to_string_lossy().into_owned(),
            other => format!("{other:?}"),
        };
        assert_eq!(file(doc.origin("a")), "base.toml");
        assert_eq!(file(doc.origin("t.x")), "base.toml");
        assert_eq!(file(doc.origin("t.y")), "mid.toml");
        assert_eq!(file(doc.origin("arr[0].v")), "top.toml");
        assert_eq!(
            doc.origin("t"),
            None,
            "the table holds values of three files"
        );
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn set_creates_tables_and_refuses_to_enter_values() {
        let d = scratch("set");
        let path = d.join("c.toml");
        std::fs::write(&path, "name = \"x\"\n").unwrap();
        let mut doc = Document::load(&path).unwrap();
        let sets: Vec<Override> = ["robot.foot.length_m=0.2", "controller.name=\"ignored\""]
            .iter()
            .map(|s| s.parse().unwrap())
            .collect();
        doc.apply(&sets, Role::Robot).unwrap();
        assert_eq!(doc.table()["foot"]["length_m"].as_float(), Some(0.2));
        assert_eq!(doc.table()["name"].as_str(), Some("x"));
        assert_eq!(
            doc.origin("foot.length_m"),
            Some(&Origin::Set("robot.foot.length_m=0.2".into()))
        );
        let bad: Override = "robot.name.first=1".parse().unwrap();
        let e = doc.apply(&[bad], Role::Robot).unwrap_err();
        assert_eq!(e.field, "name");
        assert!(e.to_string().contains("not a table"), "{e}");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn cycles_and_bad_extends_are_refused() {
        let d = scratch("cycle");
        std::fs::write(d.join("a.toml"), "extends = \"b.toml\"\n").unwrap();
        std::fs::write(d.join("b.toml"), "extends = \"a.toml\"\n").unwrap();
        let e = Document::load(&d.join("a.toml")).unwrap_err();
        assert!(e.to_string().contains("cycle"), "{e}");
        std::fs::write(d.join("c.toml"), "extends = 3\n").unwrap();
        let e = Document::load(&d.join("c.toml")).unwrap_err();
        assert_eq!(e.field, EXTENDS);
        std::fs::write(d.join("e.toml"), "extends = \"none.toml\"\n").unwrap();
        let e = Document::load(&d.join("e.toml")).unwrap_err();
        // The extending file and its field are named, with the file it names.
        assert_eq!(
            (e.file.as_path(), e.field.as_str()),
            (d.join("e.toml").as_path(), EXTENDS)
        );
        assert!(e.to_string().contains("none.toml"), "{e}");
        let _ = std::fs::remove_dir_all(d);
    }

    #[test]
    fn key_at_reads_headers_and_keys() {
        let text = "a = 1\n\n[t]\nx = 2\n\n[[arr]]\nv = 3\n";
        let at = |s: &str| key_at(text, text.find(s).unwrap());
        assert_eq!(at("a ="), ("a".into(), false));
        assert_eq!(at("x ="), ("t.x".into(), false));
        assert_eq!(at("[t]"), ("t".into(), true));
        assert_eq!(at("v ="), ("arr.v".into(), false));
        assert_eq!(strip_indices("push[10].start_s"), "push.start_s");
    }
}
