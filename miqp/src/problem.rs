//! The generic MIQP data: a sparse matrix type and [`Problem`] with its validation.
//!
//! This file owns the problem *description* only; it knows nothing about solvers. Everything here
//! allocates freely (it is set-up code).

use std::fmt;

/// A sparse matrix in compressed sparse column (CSC) form.
///
/// Row indices are strictly increasing inside each column (duplicates are summed by the
/// constructors). Explicit zeros are kept: they are part of the sparsity pattern, which the solver
/// keeps fixed for the lifetime of a [`crate::BranchAndBound`].
#[derive(Clone, Debug, PartialEq)]
pub struct SparseMatrix {
    /// Number of rows.
    pub nrows: usize,
    /// Number of columns.
    pub ncols: usize,
    /// Column pointers, `ncols + 1` entries; column `j` holds entries `colptr[j]..colptr[j + 1]`.
    pub colptr: Vec<usize>,
    /// Row index of each stored entry.
    pub rowval: Vec<usize>,
    /// Value of each stored entry.
    pub nzval: Vec<f64>,
}

/// Which index of a triplet was wrong (used by [`SparseError`]).
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Axis {
    /// The row index.
    Row,
    /// The column index.
    Col,
}

impl Axis {
    /// `"rows"` or `"cols"`, the names of the COO arrays in instance files.
    pub fn coo_name(self) -> &'static str {
        match self {
            Axis::Row => "rows",
            Axis::Col => "cols",
        }
    }
}

/// Error building a [`SparseMatrix`] from COO triplets. `position` is the index into the
/// triplet arrays.
#[derive(Clone, Debug, PartialEq)]
pub enum SparseError {
    /// `rows`, `cols` and `vals` do not have the same length.
    LengthMismatch {
        /// Length of `rows`.
        rows: usize,
        /// Length of `cols`.
        cols: usize,
        /// Length of `vals`.
        vals: usize,
    },
    /// A row or column index is not below the dimension.
    IndexOutOfRange {
        /// Which array.
        axis: Axis,
        /// Position in the triplet arrays.
        position: usize,
        /// The offending index.
        value: usize,
        /// The dimension it must stay below.
        limit: usize,
    },
    /// An entry strictly below the diagonal of a matrix that must be upper triangular.
    BelowDiagonal {
        /// Position in the triplet arrays.
        position: usize,
        /// Row index.
        row: usize,
        /// Column index.
        col: usize,
    },
    /// A value is NaN or infinite.
    NotFinite {
        /// Position in the triplet arrays.
        position: usize,
        /// The value.
        value: f64,
    },
}

impl fmt::Display for SparseError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            SparseError::LengthMismatch { rows, cols, vals } => write!(
                f,
                "`rows`, `cols` and `vals` must have the same length (found {rows}, {cols}, {vals})"
            ),
            SparseError::IndexOutOfRange {
                axis,
                position,
                value,
                limit,
            } => write!(
                f,
                "`{}`[{position}] = {value} is out of range (must be < {limit})",
                axis.coo_name()
            ),
            SparseError::BelowDiagonal { position, row, col } => write!(
                f,
                "entry {position} at (row {row}, col {col}) is below the diagonal (give the upper triangle only)"
            ),
            SparseError::NotFinite { position, value } => {
                write!(f, "`vals`[{position}] = {value} is not finite")
            }
        }
    }
}

impl std::error::Error for SparseError {}

impl SparseMatrix {
    /// An `nrows × ncols` matrix with no stored entries.
    pub fn zeros(nrows: usize, ncols: usize) -> Self {
        SparseMatrix {
            nrows,
            ncols,
            colptr: vec![0; ncols + 1],
            rowval: Vec::new(),
            nzval: Vec::new(),
        }
    }

    /// Builds a CSC matrix from COO triplets. Duplicate `(row, col)` pairs are summed; entries
    /// may come in any order; explicit zeros are kept.
    pub fn from_triplets(
        nrows: usize,
        ncols: usize,
        rows: &[usize],
        cols: &[usize],
        vals: &[f64],
    ) -> Result<Self, SparseError> {
        if rows.len() != cols.len() || rows.len() != vals.len() {
            return Err(SparseError::LengthMismatch {
                rows: rows.len(),
                cols: cols.len(),
                vals: vals.len(),
            });
        }
        for (position, ((&r, &c), &v)) in rows.iter().zip(cols).zip(vals).enumerate() {
            if r >= nrows {
                return Err(SparseError::IndexOutOfRange {
                    axis: Axis::Row,
                    position,
                    value: r,
                    limit: nrows,
                });
            }
            if c >= ncols {
                return Err(SparseError::IndexOutOfRange {
                    axis: Axis::Col,
                    position,
                    value: c,
                    limit: ncols,
                });
            }
            if !v.is_finite() {
                return Err(SparseError::NotFinite { position, value: v });
            }
        }
        // Counting sort by column, then sort each column by row and merge duplicates.
        let mut order: Vec<usize> = (0..rows.len()).collect();
        order.sort_by_key(|&k| (cols[k], rows[k]));
        let mut colptr = vec![0usize; ncols + 1];
        let mut rowval = Vec::with_capacity(rows.len());
        let mut nzval = Vec::with_capacity(rows.len());
        let mut last: Option<(usize, usize)> = None;
        for &k in &order {
            let key = (cols[k], rows[k]);
            if last == Some(key) {
                *nzval.last_mut().expect("merged entry exists") += vals[k];
            } else {
                rowval.push(rows[k]);
                nzval.push(vals[k]);
                colptr[cols[k] + 1] += 1;
                last = Some(key);
            }
        }
        for j in 0..ncols {
            colptr[j + 1] += colptr[j];
        }
        Ok(SparseMatrix {
            nrows,
            ncols,
            colptr,
            rowval,
            nzval,
        })
    }

    /// Builds the upper triangle of a symmetric `n × n` matrix from COO triplets (duplicates are
    /// summed). Any entry strictly below the diagonal is an error: give the upper triangle only.
    pub fn upper_triangular_from_triplets(
        n: usize,
        rows: &[usize],
        cols: &[usize],
        vals: &[f64],
    ) -> Result<Self, SparseError> {
        let m = Self::from_triplets(n, n, rows, cols, vals)?;
        for (position, (&r, &c)) in rows.iter().zip(cols).enumerate() {
            if r > c {
                return Err(SparseError::BelowDiagonal {
                    position,
                    row: r,
                    col: c,
                });
            }
        }
        Ok(m)
    }

    /// Number of stored entries.
    pub fn nnz(&self) -> usize {
        self.nzval.len()
    }

    /// Iterates over the stored entries as `(row, col, value)`, column by column.
    pub fn triplets(&self) -> impl Iterator<Item = (usize, usize, f64)> + '_ {
        (0..self.ncols).flat_map(move |j| {
            (self.colptr[j]..self.colptr[j + 1]).map(move |k| (self.rowval[k], j, self.nzval[k]))
        })
    }

    /// `y += M x` (no allocation).
    pub fn mul_add(&self, x: &[f64], y: &mut [f64]) {
        for (j, &xj) in x.iter().enumerate().take(self.ncols) {
            for k in self.colptr[j]..self.colptr[j + 1] {
                y[self.rowval[k]] += self.nzval[k] * xj;
            }
        }
    }

    /// Checks the CSC invariants (used by [`Problem::validate`] since the fields are public).
    fn check_structure(&self, field: &'static str) -> Result<(), ProblemError> {
        let bad = |what: &'static str| ProblemError::BadSparse { field, what };
        if self.colptr.len() != self.ncols + 1 {
            return Err(bad("colptr must have ncols + 1 entries"));
        }
        if self.colptr[0] != 0 || self.colptr[self.ncols] != self.rowval.len() {
            return Err(bad(
                "colptr must start at 0 and end at the number of entries",
            ));
        }
        if self.rowval.len() != self.nzval.len() {
            return Err(bad("rowval and nzval must have the same length"));
        }
        for j in 0..self.ncols {
            let (s, e) = (self.colptr[j], self.colptr[j + 1]);
            if s > e || e > self.rowval.len() {
                return Err(bad("colptr must be non-decreasing"));
            }
            for k in s..e {
                if self.rowval[k] >= self.nrows {
                    return Err(ProblemError::IndexOutOfRange {
                        field,
                        index: k,
                        value: self.rowval[k],
                        limit: self.nrows,
                    });
                }
                if k > s && self.rowval[k] <= self.rowval[k - 1] {
                    return Err(bad(
                        "row indices must be strictly increasing in each column",
                    ));
                }
                if !self.nzval[k].is_finite() {
                    return Err(ProblemError::NotFinite {
                        field,
                        index: k,
                        value: self.nzval[k],
                    });
                }
            }
        }
        Ok(())
    }
}

/// A mixed-integer convex QP:
///
/// minimise ½ xᵀ P x + qᵀ x + r
/// subject to `lower ≤ A x ≤ upper`, `var_lower ≤ x ≤ var_upper`, `x_i ∈ {0, 1}` for `i ∈ binary`.
///
/// Bounds may be `±f64::INFINITY` (no bound). `P` holds the upper triangle only and must be
/// positive semidefinite (not checked: a non-convex `P` makes the QP relaxations fail).
///
/// Binary variables: infinite bounds mean the natural `[0, 1]`; finite bounds must lie in
/// `[0, 1]` and are rounded inwards (`var_lower = 0.3` forces the binary to 1).
#[derive(Clone, Debug, PartialEq)]
pub struct Problem {
    /// Number of variables.
    pub n: usize,
    /// Upper triangle of the Hessian, `n × n`.
    pub p: SparseMatrix,
    /// Linear cost, length `n`.
    pub q: Vec<f64>,
    /// Constant cost.
    pub r: f64,
    /// Constraint matrix, `m × n`.
    pub a: SparseMatrix,
    /// Row lower bounds, length `m` (`-INFINITY` = none).
    pub lower: Vec<f64>,
    /// Row upper bounds, length `m` (`INFINITY` = none).
    pub upper: Vec<f64>,
    /// Variable lower bounds, length `n`.
    pub var_lower: Vec<f64>,
    /// Variable upper bounds, length `n`.
    pub var_upper: Vec<f64>,
    /// Indices of the binary variables (each at most once).
    pub binary: Vec<usize>,
}

/// What is wrong with a [`Problem`]; every case names the field and, where there is one, the
/// index.
#[derive(Clone, Debug, PartialEq)]
pub enum ProblemError {
    /// A vector or matrix dimension does not match.
    DimensionMismatch {
        /// The field (`"q"`, `"A.ncols"`, ...).
        field: &'static str,
        /// The expected size.
        expected: usize,
        /// The size found.
        found: usize,
    },
    /// A value that must be finite is NaN or infinite.
    NotFinite {
        /// The field.
        field: &'static str,
        /// Index into the field.
        index: usize,
        /// The value.
        value: f64,
    },
    /// A bound is NaN, or a lower bound is `+INFINITY`, or an upper bound is `-INFINITY`.
    InvalidBound {
        /// The field.
        field: &'static str,
        /// Index into the field.
        index: usize,
        /// The value.
        value: f64,
    },
    /// `lower[index] > upper[index]` (or the same for the variable bounds).
    InvertedBounds {
        /// `"lower/upper"` or `"var_lower/var_upper"`.
        field: &'static str,
        /// The row or variable.
        index: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// An index stored in a field is out of range.
    IndexOutOfRange {
        /// The field.
        field: &'static str,
        /// Position in the field.
        index: usize,
        /// The offending value.
        value: usize,
        /// It must be below this.
        limit: usize,
    },
    /// A variable is listed twice in `binary`.
    DuplicateBinary {
        /// Position in `binary`.
        index: usize,
        /// The variable.
        variable: usize,
    },
    /// A binary variable has a finite bound outside `[0, 1]`.
    BinaryBounds {
        /// The variable.
        variable: usize,
        /// Its lower bound.
        lower: f64,
        /// Its upper bound.
        upper: f64,
    },
    /// `P` has an entry strictly below the diagonal.
    NotUpperTriangular {
        /// Row of the entry.
        row: usize,
        /// Column of the entry.
        col: usize,
    },
    /// A sparse matrix violates the CSC invariants.
    BadSparse {
        /// `"P"` or `"A"`.
        field: &'static str,
        /// What is wrong.
        what: &'static str,
    },
}

impl fmt::Display for ProblemError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            ProblemError::DimensionMismatch {
                field,
                expected,
                found,
            } => write!(f, "field `{field}` has size {found}, expected {expected}"),
            ProblemError::NotFinite {
                field,
                index,
                value,
            } => write!(f, "field `{field}`[{index}] = {value} is not finite"),
            ProblemError::InvalidBound {
                field,
                index,
                value,
            } => write!(f, "field `{field}`[{index}] = {value} is not a valid bound"),
            ProblemError::InvertedBounds {
                field,
                index,
                lower,
                upper,
            } => write!(
                f,
                "fields `{field}`[{index}]: lower {lower} > upper {upper}"
            ),
            ProblemError::IndexOutOfRange {
                field,
                index,
                value,
                limit,
            } => write!(
                f,
                "field `{field}`[{index}] = {value} is out of range (must be < {limit})"
            ),
            ProblemError::DuplicateBinary { index, variable } => write!(
                f,
                "field `binary`[{index}] = {variable} lists a variable a second time"
            ),
            ProblemError::BinaryBounds {
                variable,
                lower,
                upper,
            } => write!(
                f,
                "binary variable {variable} has bounds [{lower}, {upper}] outside [0, 1] \
                 (fields `var_lower`/`var_upper`)"
            ),
            ProblemError::NotUpperTriangular { row, col } => write!(
                f,
                "field `P` has an entry at (row {row}, col {col}) below the diagonal"
            ),
            ProblemError::BadSparse { field, what } => write!(f, "field `{field}`: {what}"),
        }
    }
}

impl std::error::Error for ProblemError {}

/// Tolerance used when rounding binary bounds inwards.
const BINARY_BOUND_TOL: f64 = 1e-9;

/// The integral bounds `[lo, hi] ⊂ {0, 1}` of a binary with the given (valid) bounds; `lo > hi`
/// means the binary cannot take any value.
pub(crate) fn binary_bounds(lower: f64, upper: f64) -> (u8, u8) {
    let lo = if lower > BINARY_BOUND_TOL { 1 } else { 0 };
    let hi = if upper < 1.0 - BINARY_BOUND_TOL { 0 } else { 1 };
    (lo, hi)
}

/// Checks one pair of bound vectors (shared by [`Problem::validate`] and the solver's updates).
pub(crate) fn check_bounds(
    lower: &[f64],
    upper: &[f64],
    lower_name: &'static str,
    upper_name: &'static str,
    pair_name: &'static str,
) -> Result<(), ProblemError> {
    for (i, (&l, &u)) in lower.iter().zip(upper).enumerate() {
        if l.is_nan() || l == f64::INFINITY {
            return Err(ProblemError::InvalidBound {
                field: lower_name,
                index: i,
                value: l,
            });
        }
        if u.is_nan() || u == f64::NEG_INFINITY {
            return Err(ProblemError::InvalidBound {
                field: upper_name,
                index: i,
                value: u,
            });
        }
        if l > u {
            return Err(ProblemError::InvertedBounds {
                field: pair_name,
                index: i,
                lower: l,
                upper: u,
            });
        }
    }
    Ok(())
}

/// Checks that finite bounds of a binary lie in `[0, 1]`.
pub(crate) fn check_binary_bounds(variable: usize, l: f64, u: f64) -> Result<(), ProblemError> {
    let ok = |v: f64| !v.is_finite() || (-BINARY_BOUND_TOL..=1.0 + BINARY_BOUND_TOL).contains(&v);
    if ok(l) && ok(u) {
        Ok(())
    } else {
        Err(ProblemError::BinaryBounds {
            variable,
            lower: l,
            upper: u,
        })
    }
}

impl Problem {
    /// Number of constraint rows of `A`.
    pub fn m(&self) -> usize {
        self.a.nrows
    }

    /// Checks dimensions, finiteness, bound order, the binary list and the sparse structure.
    pub fn validate(&self) -> Result<(), ProblemError> {
        let n = self.n;
        let dim = |field, expected, found| {
            if expected == found {
                Ok(())
            } else {
                Err(ProblemError::DimensionMismatch {
                    field,
                    expected,
                    found,
                })
            }
        };
        dim("P.nrows", n, self.p.nrows)?;
        dim("P.ncols", n, self.p.ncols)?;
        dim("q", n, self.q.len())?;
        dim("A.ncols", n, self.a.ncols)?;
        let m = self.a.nrows;
        dim("lower", m, self.lower.len())?;
        dim("upper", m, self.upper.len())?;
        dim("var_lower", n, self.var_lower.len())?;
        dim("var_upper", n, self.var_upper.len())?;
        self.p.check_structure("P")?;
        self.a.check_structure("A")?;
        for (r, c, _) in self.p.triplets() {
            if r > c {
                return Err(ProblemError::NotUpperTriangular { row: r, col: c });
            }
        }
        for (i, &v) in self.q.iter().enumerate() {
            if !v.is_finite() {
                return Err(ProblemError::NotFinite {
                    field: "q",
                    index: i,
                    value: v,
                });
            }
        }
        if !self.r.is_finite() {
            return Err(ProblemError::NotFinite {
                field: "r",
                index: 0,
                value: self.r,
            });
        }
        check_bounds(&self.lower, &self.upper, "lower", "upper", "lower/upper")?;
        check_bounds(
            &self.var_lower,
            &self.var_upper,
            "var_lower",
            "var_upper",
            "var_lower/var_upper",
        )?;
        let mut seen = vec![false; n];
        for (k, &b) in self.binary.iter().enumerate() {
            if b >= n {
                return Err(ProblemError::IndexOutOfRange {
                    field: "binary",
                    index: k,
                    value: b,
                    limit: n,
                });
            }
            if seen[b] {
                return Err(ProblemError::DuplicateBinary {
                    index: k,
                    variable: b,
                });
            }
            seen[b] = true;
            check_binary_bounds(b, self.var_lower[b], self.var_upper[b])?;
        }
        Ok(())
    }

    /// The objective ½ xᵀ P x + qᵀ x + r at `x` (P is the stored upper triangle).
    pub fn objective(&self, x: &[f64]) -> f64 {
        let mut v = self.r;
        for (i, j, p) in self.p.triplets() {
            v += if i == j {
                0.5 * p * x[i] * x[i]
            } else {
                p * x[i] * x[j]
            };
        }
        v + self.q.iter().zip(x).map(|(q, x)| q * x).sum::<f64>()
    }

    /// The largest violation of any row bound, variable bound or integrality at `x` (0 if `x` is
    /// feasible). Allocates one vector of length `m`.
    pub fn max_violation(&self, x: &[f64]) -> f64 {
        let mut ax = vec![0.0; self.m()];
        self.a.mul_add(x, &mut ax);
        let mut worst: f64 = 0.0;
        for ((&v, &l), &u) in ax.iter().zip(&self.lower).zip(&self.upper) {
            worst = worst.max(l - v).max(v - u);
        }
        for ((&v, &l), &u) in x.iter().zip(&self.var_lower).zip(&self.var_upper) {
            worst = worst.max(l - v).max(v - u);
        }
        for &b in &self.binary {
            worst = worst.max((x[b] - x[b].round()).abs());
        }
        worst
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn triplets_sum_duplicates_and_sort() {
        let m =
            SparseMatrix::from_triplets(3, 2, &[2, 0, 2, 1], &[0, 0, 0, 1], &[1.0, 2.0, 3.0, 4.0])
                .unwrap();
        assert_eq!(m.colptr, vec![0, 2, 3]);
        assert_eq!(m.rowval, vec![0, 2, 1]);
        assert_eq!(m.nzval, vec![2.0, 4.0, 4.0]);
    }

    #[test]
    fn upper_triangle_is_required() {
        let e = SparseMatrix::upper_triangular_from_triplets(2, &[0, 1], &[1, 0], &[1.0, 1.0]);
        assert_eq!(
            e,
            Err(SparseError::BelowDiagonal {
                position: 1,
                row: 1,
                col: 0
            })
        );
        let e = SparseMatrix::from_triplets(2, 2, &[0, 5], &[0, 0], &[1.0, 1.0]);
        assert!(matches!(
            e,
            Err(SparseError::IndexOutOfRange {
                axis: Axis::Row,
                position: 1,
                value: 5,
                ..
            })
        ));
    }

    fn small() -> Problem {
        Problem {
            n: 2,
            p: SparseMatrix::upper_triangular_from_triplets(2, &[0, 1], &[0, 1], &[1.0, 1.0])
                .unwrap(),
            q: vec![0.0, 0.0],
            r: 0.0,
            a: SparseMatrix::from_triplets(1, 2, &[0, 0], &[0, 1], &[1.0, 1.0]).unwrap(),
            lower: vec![1.0],
            upper: vec![f64::INFINITY],
            var_lower: vec![0.0, f64::NEG_INFINITY],
            var_upper: vec![1.0, f64::INFINITY],
            binary: vec![0],
        }
    }

    #[test]
    fn validate_names_the_field() {
        assert_eq!(small().validate(), Ok(()));
        let mut p = small();
        p.q.push(1.0);
        assert!(matches!(
            p.validate(),
            Err(ProblemError::DimensionMismatch { field: "q", .. })
        ));
        let mut p = small();
        p.lower[0] = f64::NAN;
        assert!(matches!(
            p.validate(),
            Err(ProblemError::InvalidBound {
                field: "lower",
                index: 0,
                ..
            })
        ));
        let mut p = small();
        p.var_lower[1] = 3.0;
        p.var_upper[1] = 2.0;
        assert!(matches!(
            p.validate(),
            Err(ProblemError::InvertedBounds { index: 1, .. })
        ));
        let mut p = small();
        p.binary = vec![2];
        assert!(matches!(
            p.validate(),
            Err(ProblemError::IndexOutOfRange {
                field: "binary",
                value: 2,
                ..
            })
        ));
        let mut p = small();
        p.var_upper[0] = 2.0;
        assert!(matches!(
            p.validate(),
            Err(ProblemError::BinaryBounds { variable: 0, .. })
        ));
        let mut p = small();
        p.binary = vec![0, 0];
        assert!(matches!(
            p.validate(),
            Err(ProblemError::DuplicateBinary { index: 1, .. })
        ));
        let mut p = small();
        p.p.rowval[1] = 0; // column 1 now holds (0, 1): still upper, fine
        assert_eq!(p.validate(), Ok(()));
        p.p.rowval[0] = 1; // column 0 holds (1, 0): below the diagonal
        assert!(p.validate().is_err());
    }

    #[test]
    fn objective_uses_symmetric_upper_triangle() {
        let p = Problem {
            p: SparseMatrix::upper_triangular_from_triplets(
                2,
                &[0, 0, 1],
                &[0, 1, 1],
                &[2.0, 1.0, 4.0],
            )
            .unwrap(),
            q: vec![1.0, -1.0],
            r: 0.5,
            ..small()
        };
        // ½ [1 2] [[2 1][1 4]] [1 2]ᵀ = ½ (2 + 4 + 16) = 11; + 1 − 2 + 0.5
        assert!((p.objective(&[1.0, 2.0]) - 10.5).abs() < 1e-12);
    }
}
