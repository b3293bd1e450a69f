//! Writing instance files and the solve-result JSON.

use std::path::Path;

use serde_json::{json, Value};

use super::{Instance, InstanceError, InstanceErrorKind, Reference, FORMAT};
use crate::problem::{Problem, SparseMatrix};
use crate::{Report, Shift, Status};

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

    /// Writes the instance file.
    pub fn save(&self, path: impl AsRef<Path>) -> Result<(), InstanceError> {
        write_json(path.as_ref(), &self.to_json())
    }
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

/// The result JSON of `controller solve` (docs/outputs.md): `status`, `objective`, `x`, `nodes`,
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
