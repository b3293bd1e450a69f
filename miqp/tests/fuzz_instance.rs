//! Property test of `miqp-instance/1` loading (docs/testing.md): corrupted instance files —
//! fields deleted, numbers replaced by huge, negative, fractional or out-of-range values, wrong
//! JSON types, arrays shortened or lengthened so that the sizes disagree, and raw text damage
//! (bytes inserted, the text cut short, `NaN` and `1e400` tokens that JSON does not allow) —
//! into [`instance::parse`]. Never a panic; an error names the file and, when the JSON is
//! readable, the field; an instance that loads is solved (a few nodes, a short deadline) without
//! a panic, and a solution it reports is finite and, for well-scaled data, within its bounds.
//!
//! The number of cases is `PROPTEST_CASES` (default [`CASES`], the CI budget).

use std::time::{Duration, Instant};

use miqp::instance::{self, InstanceErrorKind};
use miqp::{BranchAndBound, Settings};
use proptest::prelude::*;
use proptest::sample::Index;
use serde_json::{json, Value};

mod random_miqp;

/// Cases per run unless `PROPTEST_CASES` says otherwise (a few seconds in CI).
const CASES: u32 = 4000;

/// `PROPTEST_CASES` if set (the long local runs), else [`CASES`]. (`ProptestConfig::with_cases`
/// alone would ignore the variable.)
fn cases() -> u32 {
    std::env::var("PROPTEST_CASES")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(CASES)
}

/// The file name given to the parser, which every error must repeat.
const FILE: &str = "fuzzed.json";

/// A hand-written instance with every optional field (pick one of three levels, see
/// `tests/instance_files.rs`), so that mutations reach the optional fields' checks too.
fn with_every_field() -> Value {
    json!({
        "format": "miqp-instance/1", "name": "pick-a-level", "n": 4, "m": 3,
        "P": {"rows": [3], "cols": [3], "vals": [2.0]},
        "q": [0.0, 0.1, 0.0, -4.8], "r": 5.76,
        "A": {"rows": [0, 0, 0, 1, 1, 1, 1, 2, 2], "cols": [0, 1, 2, 3, 0, 1, 2, 0, 3],
              "vals": [1, 1, 1, 1, -1, -2, -3, 1, 1]},
        "lower": [1, 0, null], "upper": [1, 0, 10],
        "var_lower": [0, 0, 0, null], "var_upper": [1, 1, 1, null],
        "binary": [0, 1, 2],
        "optimum": {"objective": 0.26, "x": [0, 1, 0, 2], "solver": "hand"},
        "warm_start": [[1, 0, 0, 1], [0, 1, 0, 2]],
        "objective_floor": -10.0,
        "difference_boxes": [[3, 0, 0.0, 3.0]],
        "branch_last": [2],
        "tick_shift": {"var": [0, 1, 2, null], "row": [null, 1, 2], "dropped": 1}
    })
}

/// The instances mutated: the hand-written one and three random MIQPs of the brute-force
/// comparison, written by `instance::to_json`.
fn bases() -> Vec<Value> {
    let mut out = vec![with_every_field()];
    for seed in [3, 17, 41] {
        let case = random_miqp::random_case(seed);
        out.push(instance::to_json(
            &format!("random {seed}"),
            &case.problem(),
            None,
        ));
    }
    out
}

/// Replacement values: wrong types, numbers out of every range the format has.
fn replacements() -> Vec<Value> {
    vec![
        Value::Null,
        json!(true),
        json!("text"),
        json!([]),
        json!({}),
        json!([[1]]),
        json!(0),
        json!(-1),
        json!(-0.0),
        json!(1.5),
        json!(1e308),
        json!(-1e308),
        json!(5e-324),
        json!(9007199254740993u64),
        json!(u64::MAX),
        json!(i64::MIN),
        json!(1_000_000_000u64),
        json!(4),
        json!(3),
    ]
}

/// One change to the JSON tree.
#[derive(Clone, Debug)]
enum Mutation {
    /// Removes the value at the path (an object key or an array entry).
    Delete(Index),
    /// Replaces the value at the path by a replacement value.
    Replace(Index, Index),
    /// Multiplies the number at the path (else replaces it by the factor).
    Scale(Index, f64),
    /// Appends a copy of an array's last entry (sizes that disagree).
    Grow(Index),
    /// Wraps the value in an array.
    Wrap(Index),
}

/// Damage to the text after the tree mutations.
#[derive(Clone, Debug)]
enum TextDamage {
    None,
    /// Cuts the text at a position.
    Truncate(Index),
    /// Inserts bytes at a position.
    Insert(Index, Vec<u8>),
    /// Replaces the number starting at or after a position by a token JSON does not allow.
    BadNumber(Index, &'static str),
}

fn mutation() -> impl Strategy<Value = Mutation> {
    let factor = prop_oneof![
        Just(-1.0),
        Just(1e300),
        Just(-1e300),
        Just(1e-300),
        Just(0.0),
        Just(2.0),
        Just(0.5),
        any::<f64>().prop_filter("finite", |f| f.is_finite()),
    ];
    prop_oneof![
        any::<Index>().prop_map(Mutation::Delete),
        (any::<Index>(), any::<Index>()).prop_map(|(p, v)| Mutation::Replace(p, v)),
        (any::<Index>(), factor).prop_map(|(p, f)| Mutation::Scale(p, f)),
        any::<Index>().prop_map(Mutation::Grow),
        any::<Index>().prop_map(Mutation::Wrap),
    ]
}

fn damage() -> impl Strategy<Value = TextDamage> {
    prop_oneof![
        6 => Just(TextDamage::None),
        1 => any::<Index>().prop_map(TextDamage::Truncate),
        1 => (any::<Index>(), prop::collection::vec(any::<u8>(), 1..4))
            .prop_map(|(i, b)| TextDamage::Insert(i, b)),
        1 => (
            any::<Index>(),
            prop::sample::select(vec!["NaN", "Infinity", "-inf", "1e400", "-1e999", "0x10"])
        )
            .prop_map(|(i, t)| TextDamage::BadNumber(i, t)),
    ]
}

/// Every path in `v` (object keys and array indices), the root excluded.
fn paths(v: &Value, prefix: &mut Vec<PathPart>, out: &mut Vec<Vec<PathPart>>) {
    match v {
        Value::Object(o) => {
            for (k, x) in o {
                prefix.push(PathPart::Key(k.clone()));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        Value::Array(a) => {
            for (i, x) in a.iter().enumerate() {
                prefix.push(PathPart::At(i));
                out.push(prefix.clone());
                paths(x, prefix, out);
                prefix.pop();
            }
        }
        _ => {}
    }
}

#[derive(Clone, Debug)]
enum PathPart {
    Key(String),
    At(usize),
}

/// The parent of the value at `path` and the value's key in it.
fn parent<'v>(root: &'v mut Value, path: &[PathPart]) -> (&'v mut Value, PathPart) {
    let (last, init) = path.split_last().expect("paths are not empty");
    let mut v = root;
    for p in init {
        v = match p {
            PathPart::Key(k) => &mut v[k.as_str()],
            PathPart::At(i) => &mut v[*i],
        };
    }
    (v, last.clone())
}

fn apply(root: &mut Value, m: &Mutation) {
    let mut all = Vec::new();
    paths(root, &mut Vec::new(), &mut all);
    if all.is_empty() {
        return;
    }
    let pick = |i: &Index| all[i.index(all.len())].clone();
    let (path, mutation) = match m {
        Mutation::Delete(i)
        | Mutation::Replace(i, _)
        | Mutation::Scale(i, _)
        | Mutation::Grow(i)
        | Mutation::Wrap(i) => (pick(i), m),
    };
    let (holder, key) = parent(root, &path);
    if let Mutation::Delete(_) = mutation {
        match (holder, key) {
            (Value::Object(o), PathPart::Key(k)) => {
                o.remove(&k);
            }
            (Value::Array(a), PathPart::At(i)) => {
                a.remove(i);
            }
            _ => unreachable!("a path's parent holds it"),
        }
        return;
    }
    let slot = match key {
        PathPart::Key(k) => &mut holder[k.as_str()],
        PathPart::At(i) => &mut holder[i],
    };
    match mutation {
        Mutation::Replace(_, v) => {
            let r = replacements();
            *slot = r[v.index(r.len())].clone();
        }
        Mutation::Scale(_, f) => {
            *slot = match slot.as_f64() {
                // `json!` writes a non-finite product as null.
                Some(x) => json!(x * f),
                None => json!(f),
            };
        }
        Mutation::Grow(_) => match slot {
            Value::Array(a) if !a.is_empty() => a.push(a[a.len() - 1].clone()),
            other => *other = json!([other.clone(), other.clone()]),
        },
        Mutation::Wrap(_) => *slot = json!([slot.clone()]),
        Mutation::Delete(_) => unreachable!("handled above"),
    }
}

fn damage_text(text: String, d: &TextDamage) -> Vec<u8> {
    let mut bytes = text.into_bytes();
    match d {
        TextDamage::None => {}
        TextDamage::Truncate(i) => bytes.truncate(i.index(bytes.len())),
        TextDamage::Insert(i, b) => {
            let at = i.index(bytes.len());
            bytes.splice(at..at, b.iter().copied());
        }
        TextDamage::BadNumber(i, token) => {
            let from = i.index(bytes.len());
            if let Some(start) = bytes[from..]
                .iter()
                .position(|c| c.is_ascii_digit())
                .map(|p| p + from)
            {
                let end = bytes[start..]
                    .iter()
                    .position(|c| !(c.is_ascii_digit() || b".eE+-".contains(c)))
                    .map_or(bytes.len(), |p| p + start);
                bytes.splice(start..end, token.bytes());
            }
        }
    }
    bytes
}

/// An error must name the file, and the field unless the text is no JSON (then the line).
fn check_error(e: &instance::InstanceError) -> Result<(), TestCaseError> {
    let shown = e.to_string();
    prop_assert!(shown.starts_with(&format!("{FILE}: ")), "{shown}");
    let named = match &e.kind {
        InstanceErrorKind::Json(_) => shown.contains("invalid JSON") && shown.contains("line"),
        InstanceErrorKind::Format(_) => shown.contains("`format`"),
        InstanceErrorKind::Io(_) => false,
        // Every other kind names the field in backquotes (or the top level).
        _ => shown.contains('`') || shown.contains("(top level)"),
    };
    prop_assert!(named, "the error names no field: {shown}");
    Ok(())
}

/// Largest magnitude of the data of an instance whose solution is held to its bounds (see
/// [`solve`]).
const MAX_WELL_SCALED: f64 = 1e9;

/// The largest magnitude among the matrices' entries, `q` and the finite bounds.
fn scale(p: &miqp::Problem) -> f64 {
    let m = p.p.triplets().chain(p.a.triplets()).map(|t| t.2.abs());
    let bounds = [&p.lower, &p.upper, &p.var_lower, &p.var_upper];
    let b = bounds
        .into_iter()
        .flatten()
        .filter(|v| v.is_finite())
        .map(|v| v.abs());
    m.chain(p.q.iter().map(|v| v.abs()))
        .chain(b)
        .fold(0.0, f64::max)
}

/// Solves a loaded instance briefly: no panic; a reported solution is finite, and within its
/// variable bounds (to 1e-6, relative) when the data is at most [`MAX_WELL_SCALED`] in
/// magnitude. (Beyond, the relaxations' tolerances scale with the data: with a row coefficient
/// of −9.2e18 the fuzzing found a "feasible" point 3e-4 below a variable's lower bound.)
fn solve(inst: &instance::Instance) -> Result<(), TestCaseError> {
    let settings = Settings::default().max_nodes(60).threads(1);
    let Ok(mut bnb) = BranchAndBound::new(&inst.problem, settings) else {
        return Ok(());
    };
    if inst.apply_hints(&mut bnb).is_err() {
        return Ok(());
    }
    if let Some(shift) = inst.shift.clone() {
        let _ = bnb.set_shift(shift);
    }
    let candidates: Vec<&[f64]> = inst.warm_start.iter().map(Vec::as_slice).collect();
    let report = bnb.solve(
        &candidates,
        Some(Instant::now() + Duration::from_millis(200)),
    );
    if report.status.has_solution() {
        let x = bnb.solution();
        let p = &inst.problem;
        prop_assert_eq!(x.len(), p.n);
        prop_assert!(x.iter().all(|v| v.is_finite()), "{x:?}");
        if scale(p) > MAX_WELL_SCALED {
            return Ok(());
        }
        for (j, &v) in x.iter().enumerate() {
            let tol = 1e-6 * (1.0 + v.abs());
            prop_assert!(
                v >= p.var_lower[j] - tol && v <= p.var_upper[j] + tol,
                "x[{j}] = {v} outside [{}, {}] ({:?}) in {}",
                p.var_lower[j],
                p.var_upper[j],
                report.status,
                instance::to_json("failing", p, None)
            );
        }
    }
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(cases()))]

    #[test]
    fn corrupted_instances_are_refused_clearly_or_solved(
        base in any::<Index>(),
        mutations in prop::collection::vec(mutation(), 0..4),
        text_damage in damage(),
    ) {
        let bases = bases();
        let mut v = bases[base.index(bases.len())].clone();
        for m in &mutations {
            apply(&mut v, m);
        }
        let bytes = damage_text(serde_json::to_string(&v).unwrap(), &text_damage);
        // The file reader takes text: damage that breaks UTF-8 is refused before parsing.
        let Ok(text) = String::from_utf8(bytes) else {
            return Ok(());
        };
        match instance::parse(&text, FILE) {
            Err(e) => check_error(&e)?,
            Ok(inst) => solve(&inst)?,
        }
    }
}

/// The unmutated bases load and solve: the property above starts from valid files.
#[test]
fn the_bases_load() {
    for b in bases() {
        let inst = instance::parse(&b.to_string(), FILE).unwrap();
        solve(&inst).unwrap();
    }
}
