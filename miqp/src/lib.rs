//! Generic mixed-integer convex QP solver: branch-and-bound over QP relaxations, solved by a
//! dense dual active-set solver of our own (warm-started from the parent node) with clarabel as
//! its fallback and reference.
//!
//! This module owns the MIQP *solver* and nothing about walking: the problem description
//! ([`Problem`], [`SparseMatrix`]), the solver ([`BranchAndBound`], set up once from a problem and
//! then re-solved with new `q`, `r` and bounds every tick), its [`Settings`], the outcome
//! ([`Report`], [`Status`]) and the `miqp-instance/1` file format ([`instance`]).
//!
//! The split follows OpEn: a [`Problem`] is plain data; [`BranchAndBound::new`] does every
//! allocation (clarabel set-up, the dense solver's factorisations, the row-wise copy of `A` for
//! propagation, the node stack and the per-node warm-start pool, the solution buffers);
//! afterwards `update_*` and [`BranchAndBound::solve`] allocate nothing in our code. The one
//! allocation left per QP relaxation *solved by clarabel* is clarabel's own (its `Timers`
//! `HashMap` in `solve()`, DESIGN.md §3), so a solve allocates exactly
//! [`Report::clarabel_solves`] times.
//!
//! Algorithm (see [`BranchAndBound::solve`]): candidate incumbents first (e.g. the previous tick's
//! plan shifted by one step), then depth-first branch-and-bound with pure-binary bound
//! propagation before every node's QP, branching on the lowest-index fractional binary (those
//! named by [`BranchAndBound::set_branch_last`] after all others) and exploring first the child
//! nearer the relaxed value; once a dive ends (and an incumbent exists) the next one starts from
//! the open node with the lowest bound. Node QPs ([`NodeSolver`]): the dense dual
//! active-set solver continues from its parent's working set and multipliers (the nearer child
//! right after its parent, the other from a copy kept with the node), the root from the previous
//! solve's root; clarabel answers a node the dense solver gives up on, confirms every
//! infeasibility it reports, and re-solves an integral node whose dense solution is not within
//! the gap of its bound.
//!
//! Parallel search ([`Settings::threads`], `bnb.rs` and `threads.rs`): helper threads started at
//! set-up, each with its own node solvers, share the open nodes; a thread dives below the node
//! it solved last, and takes the open node with the lowest bound when its dive ends. Every
//! bound stays a proof (a bound taken against an older incumbent is still a lower bound), so
//! the certificate is the serial one; which of several optima within the gap is returned, and
//! the node counts, then depend on timing.
//!
//! Tree reuse across ticks (`tree.rs`, [`BranchAndBound::shift_tree`]): the regions a search
//! closes partition the binaries; moved one tick forward by a [`Shift`] (from the model) they
//! partition the next tick's binaries, and the next search starts from them instead of the root.
//! Each region first gets the Lagrangian bound of the multipliers carried with it, evaluated on
//! the new data (valid for any multipliers), which closes it without a QP when it reaches the
//! incumbent; otherwise it is solved and branched on as a node.

#![deny(missing_docs)]

mod cancel;
pub mod instance;
mod problem;
mod propagate;
mod relax;
mod search;

pub use cancel::CancelToken;
pub use problem::{Axis, Problem, ProblemError, SparseError, SparseMatrix};
pub use search::{BranchAndBound, ThreadSetup};

use std::fmt;
use std::time::Duration;

/// Largest number of binary variables a [`BranchAndBound`] accepts (node bitsets are `[u64; 4]`).
pub const MAX_BINARIES: usize = 256;

/// Capacity of the depth-first node stack on one thread. Depth-first search keeps at most one
/// unexplored sibling per level plus the two children just created, so `MAX_BINARIES + 2` always
/// suffices; best-bound backtracking starts a new dive only while another full one (the number
/// of binaries + 2 nodes) fits. A parallel search reserves room for one more dive per thread,
/// `(threads + 1)·(binaries + 2)`, when that is larger, and a thread starts a new dive only
/// while one per busy thread still fits.
pub const NODE_STACK_CAPACITY: usize = MAX_BINARIES + 2;

/// Largest [`Settings::threads`].
pub const MAX_THREADS: usize = 8;

/// A fixed-size set of binary positions (bit `k` = binary number `k` in sorted order).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Bits([u64; 4]);

impl Bits {
    pub(crate) const ZERO: Bits = Bits([0; 4]);

    #[inline]
    pub(crate) fn get(&self, k: usize) -> bool {
        self.0[k >> 6] >> (k & 63) & 1 == 1
    }

    /// Whether every binary in `self` is fixed in `fixed`, with the same value in `value` as
    /// in `own`.
    pub(crate) fn agrees(&self, own: &Bits, fixed: &Bits, value: &Bits) -> bool {
        (0..4).all(|i| self.0[i] & !fixed.0[i] == 0 && self.0[i] & (own.0[i] ^ value.0[i]) == 0)
    }

    #[inline]
    pub(crate) fn set(&mut self, k: usize, v: bool) {
        let mask = 1u64 << (k & 63);
        if v {
            self.0[k >> 6] |= mask;
        } else {
            self.0[k >> 6] &= !mask;
        }
    }
}

/// Solver settings (builder style: `Settings::default().rel_gap(1e-6).max_nodes(500)`).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Settings {
    /// Relative optimality gap: a node is pruned when its bound ≥ incumbent −
    /// max(`abs_gap`, `rel_gap` · |incumbent|). Default 1e-4.
    pub rel_gap: f64,
    /// Absolute optimality gap (see `rel_gap`). Default 1e-6.
    pub abs_gap: f64,
    /// A relaxed binary within `int_tol` of 0 or 1 counts as integral. Default 1e-6.
    pub int_tol: f64,
    /// Largest number of branch-and-bound nodes per solve (candidates do not count). Default
    /// 100 000.
    pub max_nodes: u32,
    /// Time limit per solve, measured from the start of [`BranchAndBound::solve`]; combined with
    /// the `deadline` argument (the earlier wins). Default none.
    pub time_limit: Option<Duration>,
    /// Run bound propagation before each node's QP. Default on.
    pub propagation: bool,
    /// Largest number of passes over the rows per propagation. Default 20.
    pub propagation_passes: u32,
    /// Which solver answers the node QPs. Default [`NodeSolver::DualActiveSet`].
    pub node_solver: NodeSolver,
    /// Threads searching the tree together, 1 to [`MAX_THREADS`]: the calling thread and
    /// `threads − 1` helper threads started at set-up, each with its own node solvers (see
    /// `bnb.rs`). Fixed at set-up. With one thread the search is deterministic; with more, the
    /// optimum is the same (within the gap) but which nodes are explored depends on timing.
    /// Default 1.
    pub threads: usize,
}

/// The solver of the QP relaxations (`[solver] node_solver` in the controller config).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Default, serde::Deserialize)]
#[serde(rename_all = "snake_case")]
pub enum NodeSolver {
    /// clarabel's interior-point method for every node (exact, ~6 ms per node on our ticks).
    Clarabel,
    /// The dense dual active-set solver, warm-started from the parent node's working set, with
    /// clarabel as the fallback of any node it cannot solve (iteration limit, numerical trouble,
    /// an infeasibility claim) and for problems whose `P` is not positive semidefinite.
    #[default]
    DualActiveSet,
}

impl Default for Settings {
    fn default() -> Self {
        Settings {
            rel_gap: 1e-4,
            abs_gap: 1e-6,
            int_tol: 1e-6,
            max_nodes: 100_000,
            time_limit: None,
            propagation: true,
            propagation_passes: 20,
            node_solver: NodeSolver::DualActiveSet,
            threads: 1,
        }
    }
}

impl Settings {
    /// Sets [`Settings::rel_gap`].
    pub fn rel_gap(mut self, v: f64) -> Self {
        self.rel_gap = v;
        self
    }
    /// Sets [`Settings::abs_gap`].
    pub fn abs_gap(mut self, v: f64) -> Self {
        self.abs_gap = v;
        self
    }
    /// Sets [`Settings::int_tol`].
    pub fn int_tol(mut self, v: f64) -> Self {
        self.int_tol = v;
        self
    }
    /// Sets [`Settings::max_nodes`].
    pub fn max_nodes(mut self, v: u32) -> Self {
        self.max_nodes = v;
        self
    }
    /// Sets [`Settings::time_limit`].
    pub fn time_limit(mut self, v: Option<Duration>) -> Self {
        self.time_limit = v;
        self
    }
    /// Sets [`Settings::propagation`].
    pub fn propagation(mut self, on: bool) -> Self {
        self.propagation = on;
        self
    }
    /// Sets [`Settings::node_solver`].
    pub fn node_solver(mut self, v: NodeSolver) -> Self {
        self.node_solver = v;
        self
    }
    /// Sets [`Settings::threads`].
    pub fn threads(mut self, v: usize) -> Self {
        self.threads = v;
        self
    }
    /// Sets [`Settings::propagation_passes`].
    pub fn propagation_passes(mut self, v: u32) -> Self {
        self.propagation_passes = v;
        self
    }

    fn validate(&self) -> Result<(), SetupError> {
        let bad = SetupError::InvalidSettings;
        if !(self.rel_gap >= 0.0 && self.rel_gap.is_finite()) {
            return Err(bad("rel_gap must be finite and ≥ 0"));
        }
        if !(self.abs_gap >= 0.0 && self.abs_gap.is_finite()) {
            return Err(bad("abs_gap must be finite and ≥ 0"));
        }
        if !(self.int_tol >= 0.0 && self.int_tol < 0.5) {
            return Err(bad("int_tol must be in [0, 0.5)"));
        }
        if !(1..=MAX_THREADS).contains(&self.threads) {
            return Err(bad("threads must be in 1..=8"));
        }
        Ok(())
    }
}

/// How a solve ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Status {
    /// The incumbent is optimal within the gap settings: the tree was fully explored (or every
    /// open node's bound was within the gap) and no node failed numerically.
    Optimal,
    /// An incumbent exists but optimality is not certified: the node limit or the deadline
    /// stopped the search, or some node's QP failed numerically, or the root QP failed after a
    /// candidate had given an incumbent.
    Feasible,
    /// Proven infeasible: every node was pruned by propagation or by an infeasible QP.
    Infeasible,
    /// The deadline expired before any incumbent was found.
    TimeLimit,
    /// The node limit was reached before any incumbent was found.
    NodeLimit,
    /// No incumbent and no proof: the root QP failed numerically (or nodes failed so that
    /// infeasibility could not be proven).
    Error,
}

impl Status {
    /// True if [`BranchAndBound::solution`] holds a usable point (Optimal or Feasible).
    pub fn has_solution(self) -> bool {
        matches!(self, Status::Optimal | Status::Feasible)
    }
}

/// An implied bound on the difference of two continuous variables, `lower ≤ x_i − x_j ≤ upper`
/// on the whole feasible set ([`BranchAndBound::set_difference_boxes`]).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct DifferenceBox {
    /// The first variable.
    pub i: usize,
    /// The second variable.
    pub j: usize,
    /// Lower bound of `x_i − x_j`.
    pub lower: f64,
    /// Upper bound of `x_i − x_j`.
    pub upper: f64,
}

/// How the variables and rows of one tick's MIQP reappear in the next tick's, one control period
/// later ([`BranchAndBound::set_shift`]): the map the previous tick's tree is carried over
/// by ([`BranchAndBound::shift_tree`]). The map only decides how good the carried bounds and warm
/// starts are, never whether a solve is correct: every carried bound is re-evaluated on the new
/// data, and the carried regions partition the binaries whatever the map.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Shift {
    /// Per variable of the old tick: its index in the new tick, or [`Shift::NONE`].
    pub var: Vec<usize>,
    /// Per constraint row of the old tick: its row in the new tick, or [`Shift::NONE`].
    pub row: Vec<usize>,
    /// Binaries (in ascending variable order) of the old tick that leave the preview: binary
    /// `k ≥ dropped` of the old tick becomes binary `k − dropped` of the new one.
    pub dropped: usize,
}

impl Shift {
    /// No counterpart in the new tick.
    pub const NONE: usize = usize::MAX;
}

/// Summary of one [`BranchAndBound::solve`].
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Report {
    /// How the solve ended.
    pub status: Status,
    /// Objective of the incumbent, including `r` (`INFINITY` without one).
    pub objective: f64,
    /// Best proven lower bound on the optimum, including `r` (`INFINITY` if infeasible,
    /// `-INFINITY` if nothing is known).
    pub bound: f64,
    /// Relative gap `(objective − bound) / max(|objective|, 1e-10)`, ≥ 0 (`INFINITY` without an
    /// incumbent). An Optimal status may also come from the absolute gap.
    pub gap: f64,
    /// Branch-and-bound nodes processed (candidates are not nodes).
    pub nodes: u32,
    /// QP relaxations solved (by either solver), candidates included; a node the dense solver
    /// gives up on and clarabel then solves counts twice.
    pub qp_solves: u32,
    /// Of those, the ones solved by clarabel (each allocates once, see the module docs).
    pub clarabel_solves: u32,
    /// Dense dual active-set solves that gave up (clarabel answered the node instead).
    pub dual_failures: u32,
    /// Dense solves repeated from an empty working set after the warm-started one gave up or
    /// reported infeasibility (each also counts as a QP solve).
    pub dual_retries: u32,
    /// Nodes the dense solver found infeasible; clarabel re-solves them (its answer counts).
    pub dual_infeasible: u32,
    /// Node QPs the dense solver cut short inside a proximal iteration, their bound already
    /// proving that the node is pruned.
    pub dual_cuts: u32,
    /// Binaries fixed at nodes because neither value matters: no cost, and their rows hold
    /// either way.
    pub indifferent_fixings: u32,
    /// Integral nodes whose dense solve stopped short of the optimum by more than the gap, so
    /// that clarabel solved them again.
    pub inexact_leaves: u32,
    /// Total iterations: clarabel's interior-point iterations plus the dense solver's
    /// active-set changes.
    pub qp_iterations: u32,
    /// Proximal-point iterations of the dense solver (each a QP with a new centre).
    pub prox_iterations: u32,
    /// Nodes pruned by propagation alone (no QP solved for them).
    pub propagated_prunes: u32,
    /// Nodes pruned by the objective floor alone (no QP solved for them; see
    /// [`BranchAndBound::update_objective_floor`]).
    pub floor_prunes: u32,
    /// Regions of the previous tick's tree the search started from ([`BranchAndBound::shift_tree`];
    /// 0 when it started from the root).
    pub reused_leaves: u32,
    /// Of those, the ones closed by the Lagrangian bound of their carried multipliers, without a
    /// QP.
    pub reuse_prunes: u32,
    /// QP solves that failed numerically (neither solved nor infeasible).
    pub qp_failures: u32,
    /// Candidates that became an incumbent.
    pub candidates_accepted: u32,
    /// Of [`Self::nodes`], those the helper threads explored ([`Settings::threads`] > 1).
    pub helper_nodes: u32,
    /// Wall time of the solve.
    pub solve_time: Duration,
}

/// Why [`BranchAndBound::new`] failed.
#[derive(Clone, Debug, PartialEq)]
pub enum SetupError {
    /// The problem is invalid.
    Problem(ProblemError),
    /// More binaries than [`MAX_BINARIES`].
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
    /// A [`Shift`] of the wrong lengths, with an index out of range or used twice, or whose
    /// binaries do not move by `dropped` positions.
    Shift(&'static str),
    /// A variable named as branched on last ([`BranchAndBound::set_branch_last`]) is not a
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
            UpdateError::Shift(what) => write!(f, "invalid tick shift: {what}"),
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

#[cfg(test)]
mod tests {
    use super::Bits;

    fn bits(set: &[usize]) -> Bits {
        let mut b = Bits::ZERO;
        for &k in set {
            b.set(k, true);
        }
        b
    }

    #[test]
    fn agrees_needs_every_binary_fixed_to_the_same_value() {
        // Region: binaries 3 and 200 decided, 3 = 1 and 200 = 0.
        let (region, own) = (bits(&[3, 200]), bits(&[3]));
        assert!(region.agrees(&own, &bits(&[3, 7, 200]), &bits(&[3, 7])));
        // 200 not fixed at the other node.
        assert!(!region.agrees(&own, &bits(&[3, 7]), &bits(&[3, 7])));
        // 200 fixed to 1 there.
        assert!(!region.agrees(&own, &bits(&[3, 200]), &bits(&[3, 200])));
        // Nothing decided: any node agrees.
        assert!(Bits::ZERO.agrees(&Bits::ZERO, &Bits::ZERO, &Bits::ZERO));
    }
}
