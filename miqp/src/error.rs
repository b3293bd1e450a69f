//! Why set-up ([`SetupError`]) or an update between solves ([`UpdateError`]) was refused.

use std::fmt;

use crate::ProblemError;

/// Why [`BranchAndBound::new`](crate::BranchAndBound::new) failed.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupError {
    /// The problem is invalid.
    Problem(ProblemError),
    /// More binaries than [`MAX_BINARIES`](crate::MAX_BINARIES).
    TooManyBinaries {
        /// Binaries in the problem.
        count: usize,
        /// The limit.
        max: usize,
    },
    /// A setting is out of range.
    InvalidSettings(&'static str),
    /// clarabel refused the problem.
    Clarabel(String),
    /// A helper thread could not be started.
    Thread(String),
}

impl fmt::Display for SetupError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            SetupError::Problem(e) => write!(f, "invalid problem: {e}"),
            SetupError::TooManyBinaries { count, max } => {
                write!(f, "{count} binaries, at most {max} are supported")
            }
            SetupError::InvalidSettings(s) => write!(f, "invalid settings: {s}"),
            SetupError::Clarabel(s) => write!(f, "{s}"),
            SetupError::Thread(s) => write!(f, "cannot start a solver helper thread: {s}"),
        }
    }
}

impl std::error::Error for SetupError {}

impl From<ProblemError> for SetupError {
    fn from(e: ProblemError) -> Self {
        SetupError::Problem(e)
    }
}

/// Why an `update_*` call was refused (the solver is left unchanged).
#[derive(Clone, Debug, PartialEq)]
pub enum UpdateError {
    /// A vector has the wrong length.
    LengthMismatch {
        /// The argument.
        field: &'static str,
        /// The length required.
        expected: usize,
        /// The length given.
        found: usize,
    },
    /// A value is NaN, a bound pair is inverted, or a binary's bound leaves `[0, 1]`.
    Invalid(ProblemError),
    /// A bound that was infinite at set-up became finite, or the reverse (the clarabel rows are
    /// fixed at set-up).
    FinitenessChanged {
        /// The argument.
        field: &'static str,
        /// Row or variable.
        index: usize,
        /// Whether the bound was finite at set-up.
        was_finite: bool,
    },
    /// An objective floor was given, but `P` has an entry on a binary.
    FloorWithCurvedBinaries,
    /// The difference boxes are invalid, or leave the dense solver's bound without curvature.
    DifferenceBoxes,
    /// A [`Shift`](crate::Shift) of the wrong lengths, with an index out of range or used twice, or whose
    /// binaries do not move by `dropped` positions.
    Shift(&'static str),
    /// A variable named as branched on last ([`BranchAndBound::set_branch_last`](crate::BranchAndBound::set_branch_last)) is not a
    /// binary.
    BranchLastNotBinary(usize),
    /// A row that was an equality at set-up (`lower == upper`) is given different bounds.
    EqualityBroken {
        /// The row.
        row: usize,
        /// The new lower bound.
        lower: f64,
        /// The new upper bound.
        upper: f64,
    },
}

impl fmt::Display for UpdateError {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match *self {
            UpdateError::LengthMismatch {
                field,
                expected,
                found,
            } => write!(f, "`{field}` has length {found}, expected {expected}"),
            UpdateError::Invalid(ref e) => write!(f, "{e}"),
            UpdateError::FinitenessChanged {
                field,
                index,
                was_finite,
            } => {
                let (a, b) = if was_finite {
                    ("finite", "infinite")
                } else {
                    ("infinite", "finite")
                };
                write!(
                    f,
                    "`{field}`[{index}] was {a} at set-up and cannot become {b}"
                )
            }
            UpdateError::DifferenceBoxes => write!(
                f,
                "invalid difference boxes (an index out of range or binary, a variable in two \
                 pairs, bounds not finite or inverted, or a free coordinate without curvature)"
            ),
            UpdateError::FloorWithCurvedBinaries => write!(
                f,
                "an objective floor needs a cost without quadratic terms on the binaries"
            ),
            UpdateError::Shift(what) => write!(f, "invalid shift: {what}"),
            UpdateError::BranchLastNotBinary(j) => write!(
                f,
                "variable {j} is not a binary, so it cannot be branched on last"
            ),
            UpdateError::EqualityBroken { row, lower, upper } => write!(
                f,
                "row {row} was an equality at set-up; new bounds [{lower}, {upper}] differ"
            ),
        }
    }
}

impl std::error::Error for UpdateError {}

impl From<ProblemError> for UpdateError {
    fn from(e: ProblemError) -> Self {
        UpdateError::Invalid(e)
    }
}
