//! # miqp: a branch-and-bound solver for mixed-integer convex QPs
//!
//! Solves
//!
//! ```text
//! minimise    ½ xᵀ P x + qᵀ x + r
//! subject to  lower ≤ A x ≤ upper,  var_lower ≤ x ≤ var_upper,  x_j ∈ {0, 1} for j in binary
//! ```
//!
//! with `P` positive semidefinite, by branch-and-bound over QP relaxations. It is built for a
//! sequence of similar problems solved one after the other under a deadline (model predictive
//! control: the walking controller of this workspace solves one per control period), but knows
//! nothing about walking: a [`Problem`] is plain data.
//!
//! ```
//! use miqp::{BranchAndBound, Problem, Settings, SparseMatrix, Status};
//! // min (x0 − 0.7)² + (x1 − 0.2)² with x0 binary and x0 + x1 ≥ 1.
//! let problem = Problem {
//!     n: 2,
//!     p: SparseMatrix::upper_triangular_from_triplets(2, &[0, 1], &[0, 1], &[2.0, 2.0]).unwrap(),
//!     q: vec![-1.4, -0.4],
//!     r: 0.53,
//!     a: SparseMatrix::from_triplets(1, 2, &[0, 0], &[0, 1], &[1.0, 1.0]).unwrap(),
//!     lower: vec![1.0],
//!     upper: vec![f64::INFINITY],
//!     var_lower: vec![0.0, f64::NEG_INFINITY],
//!     var_upper: vec![1.0, f64::INFINITY],
//!     binary: vec![0],
//! };
//! let mut bnb = BranchAndBound::new(&problem, Settings::default()).unwrap();
//! let report = bnb.solve(&[], None);
//! assert_eq!(report.status, Status::Optimal);
//! assert_eq!(bnb.solution()[0], 1.0);
//! ```
//!
//! `examples/solve_instance.rs` solves a problem stored in a `miqp-instance/1` file
//! ([`instance`]; the format is described in `docs/outputs.md`).
//!
//! ## Set up once, solve many times
//!
//! [`BranchAndBound::new`] does every allocation (clarabel's set-up, the dense solver's
//! factorisations, the row-wise copy of `A` for propagation, the node stack with its per-node
//! warm-start pool, the solution buffers, the helper threads). Between solves the caller
//! changes `q`, `r` and the bounds (`update_*`); the matrices stay. After set-up, updates and
//! [`BranchAndBound::solve`] allocate nothing in this crate: the one allocation left per QP
//! relaxation *solved by clarabel* is clarabel's own (a timer map in its `solve`), so a solve
//! allocates exactly [`Report::clarabel_solves`] times. A [`CancelToken`] stops a solve from
//! another thread (e.g. a signal handler), as a passed deadline does.
//!
//! ## Algorithm
//!
//! See `docs/solver.md` for the reasoning and the measurements behind these choices.
//!
//! - **Candidates first** ([`BranchAndBound::solve`]): points the caller offers (e.g. the
//!   previous solution shifted by one step) are solved with their binaries fixed and give the
//!   first incumbent.
//! - **Search** (`search/`): depth-first, with pure-binary bound propagation before every node's
//!   QP, branching on the lowest-index fractional binary (those named by
//!   [`BranchAndBound::set_branch_last`] after all others) and exploring first the child nearer
//!   the relaxed value; once a dive ends (and an incumbent exists) the next one starts from the
//!   open node with the lowest bound.
//! - **Node QPs** (`relax/`, [`NodeSolver`]): a dense dual active-set solver of our own
//!   continues from its parent's working set and multipliers (the nearer child right after its
//!   parent, the other from a copy kept with the node), the root from the previous solve's
//!   root. Its proximal-point iterations end with a certified lower bound, so a node can be
//!   pruned before its QP is solved exactly. clarabel answers a node the dense solver gives up
//!   on, confirms every infeasibility it reports, and re-solves an integral node whose dense
//!   solution is not within the gap of its bound.
//! - **Tree reuse across solves** (`search/regions.rs`, [`BranchAndBound::shift_tree`]): the
//!   regions a search closes partition the binaries; moved forward by a [`Shift`] (given by the
//!   caller, who knows how successive problems relate) they partition the next problem's
//!   binaries, and the next search starts from them instead of the root. Each region first gets
//!   the Lagrangian bound of the multipliers carried with it, evaluated on the new data (valid
//!   for any multipliers), which closes it without a QP when it reaches the incumbent;
//!   otherwise it is solved and branched on as a node.
//! - **Parallel search** ([`Settings::threads`], `search/threads.rs`): helper threads started at
//!   set-up, each with its own node solvers, share the open nodes; a thread dives below the node
//!   it solved last, and takes the open node with the lowest bound when its dive ends. Every
//!   bound stays a proof (a bound taken against an older incumbent is still a lower bound), so
//!   the certificate is the serial one; which of several optima within the gap is returned, and
//!   the node counts, then depend on timing. With one thread a solve is deterministic.
//!
//! ## Modules
//!
//! - [`Problem`] and [`SparseMatrix`] (`problem.rs`); [`Settings`] (`settings.rs`); [`Report`]
//!   and [`Status`] (`report.rs`); [`SetupError`] and [`UpdateError`] (`error.rs`);
//!   [`DifferenceBox`] and [`Shift`] (`hints.rs`); [`CancelToken`] (`cancel.rs`);
//! - `search/`: the branch-and-bound ([`BranchAndBound`]);
//! - `relax/`: the node QP solvers (the dense dual active-set solver, the clarabel wrapper);
//! - `propagate.rs`: bound propagation on the binaries;
//! - [`instance`]: the `miqp-instance/1` file format and the solve-result JSON.

mod bits;
mod cancel;
mod error;
mod hints;
pub mod instance;
mod problem;
mod propagate;
mod relax;
mod report;
mod search;
mod settings;

pub(crate) use bits::Bits;
pub use cancel::CancelToken;
pub use error::{SetupError, UpdateError};
pub use hints::{DifferenceBox, Shift};
pub use problem::{Axis, Problem, ProblemError, SparseError, SparseMatrix};
pub use report::{Report, Status};
pub use search::{BranchAndBound, ThreadSetup};
pub use settings::{NodeSolver, Settings};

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
