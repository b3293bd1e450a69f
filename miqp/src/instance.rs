//! The `miqp-instance/1` JSON file format (DESIGN.md §5) and the solve-result JSON.
//!
//! ```text
//! { "format": "miqp-instance/1", "name": "...", "n": <vars>, "m": <rows>,
//!   "P": {"rows": [...], "cols": [...], "vals": [...]},   // upper triangle, COO
//!   "q": [...], "r": 0.0,
//!   "A": {"rows": [...], "cols": [...], "vals": [...]},   // COO
//!   "lower": [...], "upper": [...], "var_lower": [...], "var_upper": [...],  // null = unbounded
//!   "binary": [...],
//!   "optimum": {"objective": ..., "x": [...], "solver": "..."},              // optional
//!   "warm_start": [[x0...], [x1...]],                                        // optional
//!   "objective_floor": c0,                                                    // optional
//!   "difference_boxes": [[i, j, lower, upper], ...],                          // optional
//!   "branch_last": [j, ...],                                                  // optional
//!   "tick_shift": {"var": [...], "row": [...], "dropped": k} }                // optional
//! ```
//!
//! `warm_start` holds the candidate incumbents the controller offered the solver at that tick
//! (full-length `x` vectors, `n` numbers each, in the order given to
//! [`crate::BranchAndBound::solve`]): with them a file replays exactly the warm-started solve of
//! the tick, without them only the cold one. `--dump-miqp` writes it; files without it load with
//! no candidates.
//!
//! `objective_floor` is what the model knows about its cost: `f(x) ≥ c₀ + Σ_j q_j x_j` over the
//! binaries `j`, for every `x` ([`crate::BranchAndBound::update_objective_floor`]). Other solvers
//! may ignore it; ours prunes with it, as the controller does. `difference_boxes` are implied
//! bounds `lower ≤ x_i − x_j ≤ upper` that tighten our node solver's certified bound
//! ([`crate::BranchAndBound::set_difference_boxes`]). `branch_last` names binaries our solver
//! branches on only once all others are integral ([`crate::BranchAndBound::set_branch_last`]).
//! [`Instance::apply_hints`] gives a solver all three. `tick_shift` says that the controller
//! started this tick's search from the previous tick's tree, moved one tick forward by this map
//! ([`crate::Shift`]: per variable and per row of the previous tick its index in this one,
//! `null` for none); a warm replay of consecutive files does the same
//! ([`crate::BranchAndBound::shift_tree`]), a cold solve ignores it.
//!
//! Loading checks every field and reports the file and the field, e.g.
//! `instance.json: field `A.rows`[17] = 40 is out of range (m = 30)`. This is set-up code: it
//! allocates freely.

use std::fmt;
use std::path::Path;

use serde_json::{json, Map, Value};

use crate::problem::{Axis, Problem, ProblemError, SparseError, SparseMatrix};
use crate::{BranchAndBound, DifferenceBox, Report, Shift, Status, UpdateError};

/// The `format` string of instance files.
pub const FORMAT: &str = "miqp-instance/1";

/// A reference solution stored with an instance (`optimum`).
#[derive(Clone, Debug, PartialEq)]
pub struct Reference {
    /// Optimal objective, including `r`.
    pub objective: f64,
    /// An optimal point, if stored.
    pub x: Option<Vec<f64>>,
    /// Which solver produced it, if stored.
    pub solver: Option<String>,
}

/// A loaded instance file.
#[derive(Clone, Debug, PartialEq)]
pub struct Instance {
    /// The `name` field.
    pub name: String,
    /// The problem.
    pub problem: Problem,
    /// The `optimum` field, if present.
    pub optimum: Option<Reference>,
    /// The `warm_start` field: candidate incumbents (each of length `problem.n`), in the order
    /// they are offered to the solver; empty when absent.
    pub warm_start: Vec<Vec<f64>>,
    /// The `objective_floor` field, if present (finite).
    pub objective_floor: Option<f64>,
    /// The `difference_boxes` field (`[[i, j, lower, upper], ...]`), empty if absent.
    pub difference_boxes: Vec<DifferenceBox>,
    /// The `branch_last` field (binary variable indices), empty if absent.
    pub branch_last: Vec<usize>,
    /// The `tick_shift` field, if present: the controller started this tick's search from the
    /// previous tick's tree moved by this map.
    pub shift: Option<Shift>,
}

impl Instance {
    /// The instance as a JSON value (the problem must be valid for the file to load back; the
    /// warm start must hold finite numbers). `warm_start` is written only when not empty.
    pub fn to_json(&self) -> Value {
        let mut v = to_json(&self.name, &self.problem, self.optimum.as_ref());
        if !self.warm_start.is_empty() {
            v["warm_start"] = json!(self.warm_start);
        }
        if let Some(c0) = self.objective_floor {
            v["objective_floor"] = json!(c0);
        }
        if !self.difference_boxes.is_empty() {
            let rows: Vec<Value> = self
                .difference_boxes
                .iter()
                .map(|d| json!([d.i, d.j, d.lower, d.upper]))
                .collect();
            v["difference_boxes"] = Value::Array(rows);
        }
        if !self.branch_last.is_empty() {
            v["branch_last"] = json!(self.branch_last);
        }
        if let Some(t) = &self.shift {
            let list = |m: &[usize]| -> Vec<Value> {
                m.iter()
                    .map(|&i| {
                        if i == Shift::NONE {
                            Value::Null
                        } else {
                            json!(i)
                        }
                    })
                    .collect()
            };
            v["tick_shift"] = json!({
                "var": list(&t.var),
                "row": list(&t.row),
                "dropped": t.dropped,
            });
        }
        v
    }

    /// Gives `bnb` what the instance knows beyond the problem (the objective floor, the
    /// difference boxes and the binaries branched on last), as the controller gives it to its
    /// solver.
    pub fn apply_hints(&self, bnb: &mut BranchAndBound) -> Result<(), UpdateError> {
        bnb.update_objective_floor(self.objective_floor.unwrap_or(f64::NEG_INFINITY))?;
        bnb.set_difference_boxes(&self.difference_boxes)?;
        bnb.set_branch_last(&self.branch_last)
    }

    /// Writes the instance file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), InstanceError> {
        write_json(path.as_ref(), &self.to_json())
    }
}

/// What is wrong with an instance file.
#[derive(Debug)]
pub enum InstanceErrorKind {
    /// Reading or writing the file failed.
    Io(std::io::Error),
    /// The file is not valid JSON.
    Json(serde_json::Error),
    /// `format` is not [`FORMAT`].
    Format(String),
    /// A required field is missing.
    Missing(String),
    /// A field has the wrong JSON type.
    WrongType {
        /// The field, e.g. `` `A.rows`[3] ``.
        field: String,
        /// What was expected.
        expected: &'static str,
    },
    /// An index is out of range.
    OutOfRange {
        /// The field.
        field: String,
        /// The index found.
        value: usize,
        /// Name of the limit (`n` or `m`).
        limit_name: &'static str,
        /// The limit.
        limit: usize,
    },
    /// An array has the wrong length.
    Length {
        /// The field.
        field: String,
        /// The length required.
        expected: usize,
        /// The length found.
        found: usize,
    },
    /// An entry of `P` below the diagonal.
    BelowDiagonal {
        /// The entry's position in the COO arrays.
        position: usize,
        /// Its row.
        row: usize,
        /// Its column.
        col: usize,
    },
    /// The assembled problem fails [`Problem::validate`].
    Invalid(ProblemError),
}

/// An error loading or saving an instance file: the file and what is wrong.
#[derive(Debug)]
pub struct InstanceError {
    /// The file, as given.
    pub file: String,
    /// What is wrong.
    pub kind: InstanceErrorKind,
}

impl fmt::Display for InstanceError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "{}: ", self.file)?;
        match &self.kind {
            InstanceErrorKind::Io(e) => write!(f, "{e}"),
            InstanceErrorKind::Json(e) => write!(f, "invalid JSON: {e}"),
            InstanceErrorKind::Format(s) => {
                write!(f, "field `format` is {s:?}, expected {FORMAT:?}")
            }
            InstanceErrorKind::Missing(s) => write!(f, "field `{s}` is missing"),
            InstanceErrorKind::WrongType { field, expected } => {
                write!(f, "field {field} must be {expected}")
            }
            InstanceErrorKind::OutOfRange {
                field,
                value,
                limit_name,
                limit,
            } => write!(
                f,
                "field {field} = {value} is out of range ({limit_name} = {limit})"
            ),
            InstanceErrorKind::Length {
                field,
                expected,
                found,
            } => write!(f, "field {field} has {found} entries, expected {expected}"),
            InstanceErrorKind::BelowDiagonal { position, row, col } => write!(
                f,
                "field `P` entry {position} at (row {row}, col {col}) is below the diagonal \
                 (give the upper triangle only)"
            ),
            InstanceErrorKind::Invalid(e) => write!(f, "{e}"),
        }
    }
}

impl std::error::Error for InstanceError {}

struct Reader<'a> {
    file: &'a str,
}

impl Reader<'_> {
    fn err(&self, kind: InstanceErrorKind) -> InstanceError {
        InstanceError {
            file: self.file.to_string(),
            kind,
        }
    }

    /// `found` must equal `expected` (the length of `field`, already quoted).
    fn length(&self, field: String, expected: usize, found: usize) -> Result<(), InstanceError> {
        if found == expected {
            Ok(())
        } else {
            Err(self.err(InstanceErrorKind::Length {
                field,
                expected,
                found,
            }))
        }
    }

    fn wrong(&self, field: String, expected: &'static str) -> InstanceError {
        self.err(InstanceErrorKind::WrongType { field, expected })
    }

    fn get<'v>(&self, obj: &'v Map<String, Value>, key: &str) -> Result<&'v Value, InstanceError> {
        obj.get(key)
            .ok_or_else(|| self.err(InstanceErrorKind::Missing(key.to_string())))
    }

    fn usize(&self, v: &Value, field: String) -> Result<usize, InstanceError> {
        v.as_u64()
            .and_then(|u| usize::try_from(u).ok())
            .ok_or_else(|| self.wrong(field, "a non-negative integer"))
    }

    fn f64(&self, v: &Value, field: String) -> Result<f64, InstanceError> {
        v.as_f64().ok_or_else(|| self.wrong(field, "a number"))
    }

    fn array<'v>(&self, v: &'v Value, field: &str) -> Result<&'v Vec<Value>, InstanceError> {
        v.as_array()
            .ok_or_else(|| self.wrong(format!("`{field}`"), "an array"))
    }

    fn f64s(&self, v: &Value, field: &str) -> Result<Vec<f64>, InstanceError> {
        self.array(v, field)?
            .iter()
            .enumerate()
            .map(|(i, e)| self.f64(e, format!("`{field}`[{i}]")))
            .collect()
    }

    fn usizes(&self, v: &Value, field: &str) -> Result<Vec<usize>, InstanceError> {
        self.array(v, field)?
            .iter()
            .enumerate()
            .map(|(i, e)| self.usize(e, format!("`{field}`[{i}]")))
            .collect()
    }

    /// Bounds: numbers, `null` = `none` (±∞).
    fn bounds(
        &self,
        v: &Value,
        field: &str,
        len: usize,
        none: f64,
    ) -> Result<Vec<f64>, InstanceError> {
        let a = self.array(v, field)?;
        self.length(format!("`{field}`"), len, a.len())?;
        a.iter()
            .enumerate()
            .map(|(i, e)| {
                if e.is_null() {
                    Ok(none)
                } else {
                    e.as_f64()
                        .ok_or_else(|| self.wrong(format!("`{field}`[{i}]"), "a number or null"))
                }
            })
            .collect()
    }

    fn coo(
        &self,
        v: &Value,
        field: &str,
        nrows: usize,
        row_limit: &'static str,
        ncols: usize,
        upper: bool,
    ) -> Result<SparseMatrix, InstanceError> {
        let obj = v
            .as_object()
            .ok_or_else(|| self.wrong(format!("`{field}`"), "an object with rows, cols, vals"))?;
        let sub = |k: &str| format!("{field}.{k}");
        let get = |k: &str| {
            obj.get(k)
                .ok_or_else(|| self.err(InstanceErrorKind::Missing(sub(k))))
        };
        let rows = self.usizes(get("rows")?, &sub("rows"))?;
        let cols = self.usizes(get("cols")?, &sub("cols"))?;
        let vals = self.f64s(get("vals")?, &sub("vals"))?;
        for (name, len) in [("cols", cols.len()), ("vals", vals.len())] {
            if len != rows.len() {
                return Err(self.err(InstanceErrorKind::Length {
                    field: format!("`{}`", sub(name)),
                    expected: rows.len(),
                    found: len,
                }));
            }
        }
        let built = if upper {
            SparseMatrix::upper_triangular_from_triplets(nrows, &rows, &cols, &vals)
        } else {
            SparseMatrix::from_triplets(nrows, ncols, &rows, &cols, &vals)
        };
        built.map_err(|e| match e {
            SparseError::IndexOutOfRange {
                axis,
                position,
                value,
                limit,
            } => self.err(InstanceErrorKind::OutOfRange {
                field: format!("`{}`[{position}]", sub(axis.coo_name())),
                value,
                limit_name: if axis == Axis::Row { row_limit } else { "n" },
                limit,
            }),
            SparseError::BelowDiagonal { position, row, col } => {
                self.err(InstanceErrorKind::BelowDiagonal { position, row, col })
            }
            SparseError::NotFinite { position, .. } => {
                self.wrong(format!("`{}`[{position}]", sub("vals")), "a finite number")
            }
            SparseError::LengthMismatch { .. } => {
                self.wrong(format!("`{field}`"), "COO arrays of one length")
            }
        })
    }
}

/// Parses an instance from JSON text; `file` names the source in errors.
pub fn parse(text: &str, file: &str) -> Result<Instance, InstanceError> {
    let rd = Reader { file };
    let root: Value = serde_json::from_str(text).map_err(|e| rd.err(InstanceErrorKind::Json(e)))?;
    let obj = root
        .as_object()
        .ok_or_else(|| rd.wrong("(top level)".to_string(), "an object"))?;
    let format = rd.get(obj, "format")?;
    match format.as_str() {
        Some(FORMAT) => {}
        Some(s) => return Err(rd.err(InstanceErrorKind::Format(s.to_string()))),
        None => return Err(rd.wrong("`format`".to_string(), "a string")),
    }
    let name = match obj.get("name") {
        None | Some(Value::Null) => String::new(),
        Some(Value::String(s)) => s.clone(),
        Some(_) => return Err(rd.wrong("`name`".to_string(), "a string")),
    };
    let n = rd.usize(rd.get(obj, "n")?, "`n`".to_string())?;
    let m = rd.usize(rd.get(obj, "m")?, "`m`".to_string())?;
    let p = rd.coo(rd.get(obj, "P")?, "P", n, "n", n, true)?;
    let a = rd.coo(rd.get(obj, "A")?, "A", m, "m", n, false)?;
    let q = rd.f64s(rd.get(obj, "q")?, "q")?;
    if q.len() != n {
        return Err(rd.err(InstanceErrorKind::Length {
            field: "`q`".to_string(),
            expected: n,
            found: q.len(),
        }));
    }
    let r = match obj.get("r") {
        None | Some(Value::Null) => 0.0,
        Some(v) => rd.f64(v, "`r`".to_string())?,
    };
    let lower = rd.bounds(rd.get(obj, "lower")?, "lower", m, f64::NEG_INFINITY)?;
    let upper = rd.bounds(rd.get(obj, "upper")?, "upper", m, f64::INFINITY)?;
    let var_lower = rd.bounds(rd.get(obj, "var_lower")?, "var_lower", n, f64::NEG_INFINITY)?;
    let var_upper = rd.bounds(rd.get(obj, "var_upper")?, "var_upper", n, f64::INFINITY)?;
    let binary = rd.usizes(rd.get(obj, "binary")?, "binary")?;
    for (i, &b) in binary.iter().enumerate() {
        if b >= n {
            return Err(rd.err(InstanceErrorKind::OutOfRange {
                field: format!("`binary`[{i}]"),
                value: b,
                limit_name: "n",
                limit: n,
            }));
        }
    }
    let optimum = match obj.get("optimum") {
        None | Some(Value::Null) => None,
        Some(v) => {
            let o = v
                .as_object()
                .ok_or_else(|| rd.wrong("`optimum`".to_string(), "an object"))?;
            let objective = rd.f64(
                o.get("objective").ok_or_else(|| {
                    rd.err(InstanceErrorKind::Missing("optimum.objective".into()))
                })?,
                "`optimum.objective`".to_string(),
            )?;
            let x = match o.get("x") {
                None | Some(Value::Null) => None,
                Some(x) => {
                    let x = rd.f64s(x, "optimum.x")?;
                    if x.len() != n {
                        return Err(rd.err(InstanceErrorKind::Length {
                            field: "`optimum.x`".to_string(),
                            expected: n,
                            found: x.len(),
                        }));
                    }
                    Some(x)
                }
            };
            let solver = match o.get("solver") {
                None | Some(Value::Null) => None,
                Some(Value::String(s)) => Some(s.clone()),
                Some(_) => return Err(rd.wrong("`optimum.solver`".to_string(), "a string")),
            };
            Some(Reference {
                objective,
                x,
                solver,
            })
        }
    };
    let warm_start = match obj.get("warm_start") {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => {
            let list = rd.array(v, "warm_start")?;
            let mut out = Vec::with_capacity(list.len());
            for (i, c) in list.iter().enumerate() {
                let field = format!("warm_start[{i}]");
                let x = rd.f64s(c, &field)?;
                if x.len() != n {
                    return Err(rd.err(InstanceErrorKind::Length {
                        field: format!("`{field}`"),
                        expected: n,
                        found: x.len(),
                    }));
                }
                out.push(x);
            }
            out
        }
    };
    let objective_floor = match obj.get("objective_floor") {
        None | Some(Value::Null) => None,
        Some(v) => Some(rd.f64(v, "`objective_floor`".to_string())?),
    };
    let difference_boxes = match obj.get("difference_boxes") {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => {
            let list = rd.array(v, "difference_boxes")?;
            let mut out = Vec::with_capacity(list.len());
            for (k, row) in list.iter().enumerate() {
                let field = format!("difference_boxes[{k}]");
                let vals = rd.f64s(row, &field)?;
                let index = |v: f64| v >= 0.0 && v.fract() == 0.0 && v < n as f64;
                let &[i, j, lower, upper] = vals.as_slice() else {
                    return Err(rd.wrong(format!("`{field}`"), DIFFERENCE_BOX));
                };
                if !(index(i) && index(j)) {
                    return Err(rd.wrong(format!("`{field}`"), DIFFERENCE_BOX));
                }
                out.push(DifferenceBox {
                    i: i as usize,
                    j: j as usize,
                    lower,
                    upper,
                });
            }
            out
        }
    };
    let branch_last = match obj.get("branch_last") {
        None | Some(Value::Null) => Vec::new(),
        Some(v) => {
            let list = rd.usizes(v, "branch_last")?;
            for (i, j) in list.iter().enumerate() {
                if !binary.contains(j) {
                    return Err(
                        rd.wrong(format!("`branch_last`[{i}] = {j}"), "an index in `binary`")
                    );
                }
            }
            list
        }
    };
    let shift = match obj.get("tick_shift") {
        None | Some(Value::Null) => None,
        Some(v) => {
            let t = v
                .as_object()
                .ok_or_else(|| rd.wrong("`tick_shift`".to_string(), "an object"))?;
            let map = |key: &str, len: usize| -> Result<Vec<usize>, InstanceError> {
                let field = format!("tick_shift.{key}");
                let list = rd.array(rd.get(t, key)?, &field)?;
                rd.length(format!("`{field}`"), len, list.len())?;
                list.iter()
                    .enumerate()
                    .map(|(i, e)| match e {
                        Value::Null => Ok(Shift::NONE),
                        e => match rd.usize(e, format!("`{field}`[{i}]"))? {
                            k if k < len => Ok(k),
                            _ => Err(rd.wrong(
                                format!("`{field}`[{i}]"),
                                "null or an index below its length",
                            )),
                        },
                    })
                    .collect()
            };
            Some(Shift {
                var: map("var", n)?,
                row: map("row", m)?,
                dropped: rd.usize(rd.get(t, "dropped")?, "`tick_shift.dropped`".to_string())?,
            })
        }
    };
    let problem = Problem {
        n,
        p,
        q,
        r,
        a,
        lower,
        upper,
        var_lower,
        var_upper,
        binary,
    };
    problem
        .validate()
        .map_err(|e| rd.err(InstanceErrorKind::Invalid(e)))?;
    Ok(Instance {
        name,
        problem,
        optimum,
        warm_start,
        objective_floor,
        difference_boxes,
        branch_last,
        shift,
    })
}

/// What a `difference_boxes` entry must be.
const DIFFERENCE_BOX: &str = "[i, j, lower, upper] with variable indices below n";

/// Reads an instance file with its name.
pub fn read(path: impl AsRef<Path>) -> Result<Instance, InstanceError> {
    let path = path.as_ref();
    let file = path.display().to_string();
    let text = std::fs::read_to_string(path).map_err(|e| InstanceError {
        file: file.clone(),
        kind: InstanceErrorKind::Io(e),
    })?;
    parse(&text, &file)
}

/// Loads an instance file: the problem and its reference optimum, if any.
pub fn load(path: impl AsRef<Path>) -> Result<(Problem, Option<Reference>), InstanceError> {
    read(path).map(|i| (i.problem, i.optimum))
}

fn bound_json(v: &[f64]) -> Value {
    Value::Array(
        v.iter()
            .map(|&b| if b.is_finite() { json!(b) } else { Value::Null })
            .collect(),
    )
}

fn coo_json(m: &SparseMatrix) -> Value {
    let (mut rows, mut cols, mut vals) = (Vec::new(), Vec::new(), Vec::new());
    for (r, c, v) in m.triplets() {
        rows.push(r);
        cols.push(c);
        vals.push(v);
    }
    json!({ "rows": rows, "cols": cols, "vals": vals })
}

/// The instance as a JSON value, without a warm start (the problem must be valid for the file
/// to load back).
pub fn to_json(name: &str, problem: &Problem, optimum: Option<&Reference>) -> Value {
    let mut v = json!({
        "format": FORMAT,
        "name": name,
        "n": problem.n,
        "m": problem.m(),
        "P": coo_json(&problem.p),
        "q": problem.q,
        "r": problem.r,
        "A": coo_json(&problem.a),
        "lower": bound_json(&problem.lower),
        "upper": bound_json(&problem.upper),
        "var_lower": bound_json(&problem.var_lower),
        "var_upper": bound_json(&problem.var_upper),
        "binary": problem.binary,
    });
    if let Some(o) = optimum {
        v["optimum"] = json!({ "objective": o.objective, "x": o.x, "solver": o.solver });
    }
    v
}

/// Writes an instance file without a warm start (see [`Instance::save`] for one with it).
pub fn save(
    path: impl AsRef<Path>,
    name: &str,
    problem: &Problem,
    optimum: Option<&Reference>,
) -> Result<(), InstanceError> {
    write_json(path.as_ref(), &to_json(name, problem, optimum))
}

fn write_json(path: &Path, v: &Value) -> Result<(), InstanceError> {
    let mut text = v.to_string();
    text.push('\n');
    std::fs::write(path, text).map_err(|e| InstanceError {
        file: path.display().to_string(),
        kind: InstanceErrorKind::Io(e),
    })
}

/// The `status` string of the result JSON: optimal | feasible | infeasible | time_limit | error.
/// A node limit without an incumbent is reported as `time_limit` (the contract has no separate
/// value), with `"limit": "nodes"` in [`result_json`].
pub fn status_name(status: Status) -> &'static str {
    match status {
        Status::Optimal => "optimal",
        Status::Feasible => "feasible",
        Status::Infeasible => "infeasible",
        Status::TimeLimit | Status::NodeLimit => "time_limit",
        Status::Error => "error",
    }
}

/// The result JSON of `controller solve` (DESIGN.md §5): `status`, `objective`, `x`, `nodes`,
/// `qp_solves`, `solve_time_us`, `gap`, plus `bound`, `limit`, `qp_iterations`,
/// `propagated_prunes`, `qp_failures`. Non-finite numbers and a missing solution are `null`;
/// `x` is the solver's solution (pass [`crate::BranchAndBound::solution`]).
pub fn result_json(report: &Report, x: &[f64]) -> Value {
    let num = |v: f64| if v.is_finite() { json!(v) } else { Value::Null };
    let x = if report.status.has_solution() {
        json!(x)
    } else {
        Value::Null
    };
    let limit = match report.status {
        Status::NodeLimit => json!("nodes"),
        Status::TimeLimit => json!("time"),
        _ => Value::Null,
    };
    json!({
        "status": status_name(report.status),
        "objective": num(report.objective),
        "x": x,
        "nodes": report.nodes,
        "qp_solves": report.qp_solves,
        "solve_time_us": u64::try_from(report.solve_time.as_micros()).unwrap_or(u64::MAX),
        "gap": num(report.gap),
        "bound": num(report.bound),
        "limit": limit,
        "qp_iterations": report.qp_iterations,
        "prox_iterations": report.prox_iterations,
        "propagated_prunes": report.propagated_prunes,
        "floor_prunes": report.floor_prunes,
        "reused_leaves": report.reused_leaves,
        "reuse_prunes": report.reuse_prunes,
        "clarabel_solves": report.clarabel_solves,
        "dual_failures": report.dual_failures,
        "dual_retries": report.dual_retries,
        "dual_infeasible": report.dual_infeasible,
        "dual_cuts": report.dual_cuts,
        "indifferent_fixings": report.indifferent_fixings,
        "inexact_leaves": report.inexact_leaves,
        "qp_failures": report.qp_failures,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::{BranchAndBound, Settings};

    fn sample() -> Problem {
        Problem {
            n: 3,
            p: SparseMatrix::upper_triangular_from_triplets(
                3,
                &[0, 0, 1, 2],
                &[0, 1, 1, 2],
                &[2.0, 0.5, 1.0, 3.0],
            )
            .unwrap(),
            q: vec![-1.0, 0.25, -2.0],
            r: 1.5,
            a: SparseMatrix::from_triplets(
                2,
                3,
                &[0, 0, 1, 1],
                &[0, 2, 1, 2],
                &[1.0, 1.0, 1.0, -1.0],
            )
            .unwrap(),
            lower: vec![1.0, f64::NEG_INFINITY],
            upper: vec![1.0, 0.5],
            var_lower: vec![0.0, f64::NEG_INFINITY, -2.0],
            var_upper: vec![1.0, f64::INFINITY, f64::INFINITY],
            binary: vec![0],
        }
    }

    fn tmp(name: &str) -> std::path::PathBuf {
        let dir = std::env::temp_dir().join(format!("miqp-instance-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        dir.join(name)
    }

    #[test]
    fn save_then_load_round_trips() {
        let p = sample();
        let reference = Reference {
            objective: 1.25,
            x: Some(vec![1.0, 0.0, 0.0]),
            solver: Some("hand".into()),
        };
        let path = tmp("round_trip.json");
        save(&path, "round trip", &p, Some(&reference)).unwrap();
        let inst = read(&path).unwrap();
        assert_eq!(inst.name, "round trip");
        assert_eq!(inst.problem, p);
        assert_eq!(inst.optimum, Some(reference));
        let (p2, opt) = load(&path).unwrap();
        assert_eq!(p2, p);
        assert!(opt.is_some());
        save(&path, "no optimum", &p, None).unwrap();
        assert_eq!(load(&path).unwrap().1, None);
    }

    #[test]
    fn warm_start_round_trips_and_is_optional() {
        let inst = Instance {
            name: "warm".into(),
            problem: sample(),
            optimum: None,
            warm_start: vec![vec![1.0, 0.5, -0.25], vec![0.0, 0.0, 0.0]],
            objective_floor: Some(-0.5),
            difference_boxes: vec![DifferenceBox {
                i: 1,
                j: 2,
                lower: 0.0,
                upper: 0.5,
            }],
            branch_last: vec![0],
            shift: Some(Shift {
                var: vec![Shift::NONE, 0, 1],
                row: (0..sample().m()).rev().collect(),
                dropped: 1,
            }),
        };
        let path = tmp("warm_start.json");
        inst.save(&path).unwrap();
        assert_eq!(read(&path).unwrap(), inst);
        // Without candidates the field is not written, and a file without it loads with none.
        let cold = Instance {
            warm_start: Vec::new(),
            ..inst.clone()
        };
        assert!(cold.to_json().get("warm_start").is_none());
        cold.save(&path).unwrap();
        assert_eq!(read(&path).unwrap().warm_start, Vec::<Vec<f64>>::new());
        let mut v = inst.to_json();
        v["warm_start"] = Value::Null;
        assert!(parse(&v.to_string(), "null.json")
            .unwrap()
            .warm_start
            .is_empty());
    }

    fn broken(edit: impl FnOnce(&mut Value)) -> String {
        let mut v = to_json("broken", &sample(), None);
        edit(&mut v);
        let path = tmp("instance.json");
        std::fs::write(&path, v.to_string()).unwrap();
        let e = load(&path).unwrap_err();
        let msg = e.to_string();
        assert!(msg.starts_with(&path.display().to_string()), "{msg}");
        msg
    }

    #[test]
    fn malformed_files_name_the_field() {
        let msg = broken(|v| v["A"]["rows"][2] = json!(40));
        assert!(
            msg.ends_with("field `A.rows`[2] = 40 is out of range (m = 2)"),
            "{msg}"
        );
        let msg = broken(|v| v["P"]["cols"][1] = json!(7));
        assert!(
            msg.contains("`P.cols`[1] = 7 is out of range (n = 3)"),
            "{msg}"
        );
        let msg = broken(|v| v["lower"][0] = json!("x"));
        assert!(
            msg.contains("field `lower`[0] must be a number or null"),
            "{msg}"
        );
        let msg = broken(|v| v["var_upper"] = json!([1.0]));
        assert!(
            msg.contains("field `var_upper` has 1 entries, expected 3"),
            "{msg}"
        );
        let msg = broken(|v| {
            v.as_object_mut().unwrap().remove("q");
        });
        assert!(msg.contains("field `q` is missing"), "{msg}");
        let msg = broken(|v| v["format"] = json!("miqp-instance/0"));
        assert!(msg.contains("field `format`"), "{msg}");
        let msg = broken(|v| {
            v["P"]["rows"][1] = json!(1);
            v["P"]["cols"][1] = json!(0);
        });
        assert!(msg.contains("below the diagonal"), "{msg}");
        let msg = broken(|v| v["binary"][0] = json!(5));
        assert!(
            msg.contains("field `binary`[0] = 5 is out of range (n = 3)"),
            "{msg}"
        );
        let msg = broken(|v| v["warm_start"] = json!([[1.0, 0.0, 0.0], [1.0, 0.0]]));
        assert!(
            msg.ends_with("field `warm_start[1]` has 2 entries, expected 3"),
            "{msg}"
        );
        let msg = broken(|v| v["warm_start"] = json!([[1.0, "a", 0.0]]));
        assert!(
            msg.ends_with("field `warm_start[0]`[1] must be a number"),
            "{msg}"
        );
        let msg = broken(|v| v["warm_start"] = json!([1.0, 0.0, 0.0]));
        assert!(
            msg.ends_with("field `warm_start[0]` must be an array"),
            "{msg}"
        );
        let msg = broken(|v| v["warm_start"] = json!({"x": 1}));
        assert!(
            msg.ends_with("field `warm_start` must be an array"),
            "{msg}"
        );
        let msg = broken(|v| v["optimum"] = json!({"objective": 1.0, "x": [1.0, 0.0]}));
        assert!(
            msg.ends_with("field `optimum.x` has 2 entries, expected 3"),
            "{msg}"
        );
        let msg = broken(|v| v["difference_boxes"] = json!([[0, 3, 0.0, 1.0]]));
        assert!(
            msg.ends_with(
                "field `difference_boxes[0]` must be [i, j, lower, upper] with variable indices \
                 below n"
            ),
            "{msg}"
        );
        let msg = broken(|v| v["branch_last"] = json!([1]));
        assert!(
            msg.ends_with("field `branch_last`[0] = 1 must be an index in `binary`"),
            "{msg}"
        );
        let msg = broken(|v| v["branch_last"] = json!([0, -1]));
        assert!(msg.contains("field `branch_last`[1]"), "{msg}");
        let msg = broken(|v| v["objective_floor"] = json!("low"));
        assert!(
            msg.ends_with("field `objective_floor` must be a number"),
            "{msg}"
        );
        let msg = broken(|v| v["binary"][0] = json!(2)); // var_lower[2] = -2
        assert!(
            msg.contains("binary variable 2 has bounds [-2, inf]"),
            "{msg}"
        );
    }

    #[test]
    fn result_json_has_the_contract_fields() {
        let p = sample();
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        let report = bnb.solve(&[], None);
        let v = result_json(&report, bnb.solution());
        for k in [
            "status",
            "objective",
            "x",
            "nodes",
            "qp_solves",
            "solve_time_us",
            "gap",
        ] {
            assert!(v.get(k).is_some(), "missing {k}");
        }
        assert_eq!(v["status"], "optimal");
        assert_eq!(v["x"].as_array().unwrap().len(), 3);
    }
}
