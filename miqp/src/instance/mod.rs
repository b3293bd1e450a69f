//! The `miqp-instance/1` JSON file format (docs/outputs.md) and the solve-result JSON.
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
//! started this solve's search from the previous search's tree, moved forward by this map
//! ([`crate::Shift`]: per variable and per row of the previous problem its index in this one,
//! `null` for none); a warm replay of consecutive files does the same
//! ([`crate::BranchAndBound::shift_tree`]), a cold solve ignores it.
//!
//! Loading checks every field and reports the file and the field, e.g.
//! `instance.json: field `A.rows`[17] = 40 is out of range (m = 30)`. This is set-up code: it
//! allocates freely.

//!
//! `parse.rs` reads and checks a file, `write.rs` writes instances and results.

mod parse;
#[cfg(test)]
mod tests;
mod write;

use std::fmt;
use std::path::Path;

pub use parse::parse;
pub use write::{result_json, save, status_name, to_json};

use crate::problem::{Problem, ProblemError};
use crate::{BranchAndBound, DifferenceBox, Shift, UpdateError};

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
    /// The instance's name (its `name` field), e.g. the tick it was dumped from.
    pub name: String,
    /// The MIQP the file describes.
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
    /// The `tick_shift` field, if present: the controller started this solve's search from the
    /// previous search's tree moved by this map.
    pub shift: Option<Shift>,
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

impl Instance {
    /// Gives `bnb` what the instance knows beyond the problem (the objective floor, the
    /// difference boxes and the binaries branched on last), as the controller gives it to its
    /// solver.
    pub fn apply_hints(&self, bnb: &mut BranchAndBound) -> Result<(), UpdateError> {
        bnb.update_objective_floor(self.objective_floor.unwrap_or(f64::NEG_INFINITY))?;
        bnb.set_difference_boxes(&self.difference_boxes)?;
        bnb.set_branch_last(&self.branch_last)
    }
}
