//! Reading an instance file: every field checked, errors naming the file and the field.

use serde_json::{Map, Value};

use super::{Instance, InstanceError, InstanceErrorKind, Reference, FORMAT};
use crate::problem::{Axis, Problem, SparseError, SparseMatrix};
use crate::{DifferenceBox, Shift};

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
    let problem = rd.problem(obj)?;
    let (n, m) = (problem.n, problem.m());
    let optimum = rd.optimum(obj, n)?;
    let warm_start = rd.warm_start(obj, n)?;
    let objective_floor = match obj.get("objective_floor") {
        None | Some(Value::Null) => None,
        Some(v) => Some(rd.f64(v, "`objective_floor`".to_string())?),
    };
    let difference_boxes = rd.difference_boxes(obj, n)?;
    let branch_last = rd.branch_last(obj, &problem.binary)?;
    let shift = rd.shift(obj, n, m)?;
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

/// The optional fields of an instance, and its problem (not validated yet).
impl Reader<'_> {
    /// The problem's fields (`n`, `m`, `P`, `A`, `q`, `r`, the bounds, `binary`), each checked
    /// on its own.
    fn problem(&self, obj: &Map<String, Value>) -> Result<Problem, InstanceError> {
        let n = self.usize(self.get(obj, "n")?, "`n`".to_string())?;
        let m = self.usize(self.get(obj, "m")?, "`m`".to_string())?;
        // The arrays of length n and m first: they bound the sizes by the file's own length
        // before anything is allocated by them (a huge `n` with few entries is a size error,
        // not an allocation failure).
        let q = self.f64s(self.get(obj, "q")?, "q")?;
        if q.len() != n {
            return Err(self.err(InstanceErrorKind::Length {
                field: "`q`".to_string(),
                expected: n,
                found: q.len(),
            }));
        }
        let r = match obj.get("r") {
            None | Some(Value::Null) => 0.0,
            Some(v) => self.f64(v, "`r`".to_string())?,
        };
        let lower = self.bounds(self.get(obj, "lower")?, "lower", m, f64::NEG_INFINITY)?;
        let upper = self.bounds(self.get(obj, "upper")?, "upper", m, f64::INFINITY)?;
        let var_lower = self.bounds(
            self.get(obj, "var_lower")?,
            "var_lower",
            n,
            f64::NEG_INFINITY,
        )?;
        let var_upper = self.bounds(self.get(obj, "var_upper")?, "var_upper", n, f64::INFINITY)?;
        let p = self.coo(self.get(obj, "P")?, "P", n, "n", n, true)?;
        let a = self.coo(self.get(obj, "A")?, "A", m, "m", n, false)?;
        let binary = self.usizes(self.get(obj, "binary")?, "binary")?;
        for (i, &b) in binary.iter().enumerate() {
            if b >= n {
                return Err(self.err(InstanceErrorKind::OutOfRange {
                    field: format!("`binary`[{i}]"),
                    value: b,
                    limit_name: "n",
                    limit: n,
                }));
            }
        }
        Ok(Problem {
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
        })
    }

    /// `optimum`, if present.
    fn optimum(
        &self,
        obj: &Map<String, Value>,
        n: usize,
    ) -> Result<Option<Reference>, InstanceError> {
        Ok(match obj.get("optimum") {
            None | Some(Value::Null) => None,
            Some(v) => {
                let o = v
                    .as_object()
                    .ok_or_else(|| self.wrong("`optimum`".to_string(), "an object"))?;
                let objective = self.f64(
                    o.get("objective").ok_or_else(|| {
                        self.err(InstanceErrorKind::Missing("optimum.objective".into()))
                    })?,
                    "`optimum.objective`".to_string(),
                )?;
                let x = match o.get("x") {
                    None | Some(Value::Null) => None,
                    Some(x) => {
                        let x = self.f64s(x, "optimum.x")?;
                        if x.len() != n {
                            return Err(self.err(InstanceErrorKind::Length {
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
                    Some(_) => return Err(self.wrong("`optimum.solver`".to_string(), "a string")),
                };
                Some(Reference {
                    objective,
                    x,
                    solver,
                })
            }
        })
    }

    /// `warm_start`: the candidates, none if absent.
    fn warm_start(
        &self,
        obj: &Map<String, Value>,
        n: usize,
    ) -> Result<Vec<Vec<f64>>, InstanceError> {
        Ok(match obj.get("warm_start") {
            None | Some(Value::Null) => Vec::new(),
            Some(v) => {
                let list = self.array(v, "warm_start")?;
                let mut out = Vec::with_capacity(list.len());
                for (i, c) in list.iter().enumerate() {
                    let field = format!("warm_start[{i}]");
                    let x = self.f64s(c, &field)?;
                    if x.len() != n {
                        return Err(self.err(InstanceErrorKind::Length {
                            field: format!("`{field}`"),
                            expected: n,
                            found: x.len(),
                        }));
                    }
                    out.push(x);
                }
                out
            }
        })
    }

    /// `difference_boxes`, none if absent.
    fn difference_boxes(
        &self,
        obj: &Map<String, Value>,
        n: usize,
    ) -> Result<Vec<DifferenceBox>, InstanceError> {
        Ok(match obj.get("difference_boxes") {
            None | Some(Value::Null) => Vec::new(),
            Some(v) => {
                let list = self.array(v, "difference_boxes")?;
                let mut out = Vec::with_capacity(list.len());
                for (k, row) in list.iter().enumerate() {
                    let field = format!("difference_boxes[{k}]");
                    let vals = self.f64s(row, &field)?;
                    let index = |v: f64| v >= 0.0 && v.fract() == 0.0 && v < n as f64;
                    let &[i, j, lower, upper] = vals.as_slice() else {
                        return Err(self.wrong(format!("`{field}`"), DIFFERENCE_BOX));
                    };
                    if !(index(i) && index(j)) {
                        return Err(self.wrong(format!("`{field}`"), DIFFERENCE_BOX));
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
        })
    }

    /// `branch_last`, none if absent; every entry must be one of `binary`.
    fn branch_last(
        &self,
        obj: &Map<String, Value>,
        binary: &[usize],
    ) -> Result<Vec<usize>, InstanceError> {
        Ok(match obj.get("branch_last") {
            None | Some(Value::Null) => Vec::new(),
            Some(v) => {
                let list = self.usizes(v, "branch_last")?;
                for (i, j) in list.iter().enumerate() {
                    if !binary.contains(j) {
                        return Err(
                            self.wrong(format!("`branch_last`[{i}] = {j}"), "an index in `binary`")
                        );
                    }
                }
                list
            }
        })
    }

    /// `tick_shift` (the file keeps the key; a [`Shift`] from the previous solve), if present.
    fn shift(
        &self,
        obj: &Map<String, Value>,
        n: usize,
        m: usize,
    ) -> Result<Option<Shift>, InstanceError> {
        Ok(match obj.get("tick_shift") {
            None | Some(Value::Null) => None,
            Some(v) => {
                let t = v
                    .as_object()
                    .ok_or_else(|| self.wrong("`tick_shift`".to_string(), "an object"))?;
                let map = |key: &str, len: usize| -> Result<Vec<usize>, InstanceError> {
                    let field = format!("tick_shift.{key}");
                    let list = self.array(self.get(t, key)?, &field)?;
                    self.length(format!("`{field}`"), len, list.len())?;
                    list.iter()
                        .enumerate()
                        .map(|(i, e)| match e {
                            Value::Null => Ok(Shift::NONE),
                            e => match self.usize(e, format!("`{field}`[{i}]"))? {
                                k if k < len => Ok(k),
                                _ => Err(self.wrong(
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
                    dropped: self
                        .usize(self.get(t, "dropped")?, "`tick_shift.dropped`".to_string())?,
                })
            }
        })
    }
}

/// What a `difference_boxes` entry must be.
const DIFFERENCE_BOX: &str = "[i, j, lower, upper] with variable indices below n";
