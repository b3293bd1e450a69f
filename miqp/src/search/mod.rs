//! The branch-and-bound driver: set-up, data updates, candidates, depth-first search with
//! best-bound backtracking, on one thread or several ([`Settings::threads`]).
//!
//! Everything is allocated in [`BranchAndBound::new`]; `update_*` and `solve` only write into the
//! buffers made there (the node stack is a `Vec` that never grows past the capacity reserved
//! there, `Tree::cap`). clarabel's own per-solve allocation is the only one left.
//!
//! # Parts
//!
//! - `Core`: the problem data, settings and the previous search's regions; every thread reads it
//!   during a solve, only `&mut self` methods (between solves) write it.
//! - `Worker`: one node solver (the dense dual active-set solver, clarabel, the propagation)
//!   with its state; one per thread.
//! - `Tree`: the open nodes with their warm-start copies, the incumbent, the regions this search
//!   closes and the report; shared by the threads behind one mutex.
//!
//! A node goes through three steps: `Core::take` (under the lock: pick an open node, copy its
//! warm start into the worker), `Core::evaluate` (without the lock: propagation, floor, the
//! carried region's Lagrangian bound, the node QP) and `Core::settle` (under the lock: close,
//! branch or offer the incumbent). With one thread this is the serial search. With more, each
//! helper thread (`threads.rs`) runs the same loop on its own worker: a worker dives below
//! the node it solved last, and once its dive ends takes the open node with the lowest bound
//! (or, without an incumbent, the top of the stack). A bound computed against an older, larger
//! incumbent is still a valid bound, so every prune stays exact; `settle` closes a node whose
//! bound the newer incumbent reaches instead of branching on it.
//!
//! # Files
//!
//! - `mod.rs`: [`BranchAndBound`], its set-up and the solve entry point; `update.rs`: the data
//!   updates between solves;
//! - `nodes.rs`: the tree and its open nodes; `worker.rs`: a worker's node solvers;
//! - `run.rs`: candidates and the workers' loop; `take.rs`: node selection; `evaluate.rs` and
//!   `node_qp.rs`: node evaluation and its QP; `branch.rs`: closing and branching;
//!   `incumbent.rs`: incumbent, gap and report;
//! - `threads.rs`: the helper threads; `regions.rs`: the regions carried to the next solve.

mod branch;
mod evaluate;
mod incumbent;
mod node_qp;
mod nodes;
pub(crate) mod regions;
mod run;
mod take;
#[cfg(test)]
mod tests;
pub(crate) mod threads;
mod update;
mod worker;

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, PoisonError};
use std::time::Instant;

use crate::problem::{Problem, SparseMatrix};
use crate::{Bits, CancelToken, NodeSolver, Report, Settings, SetupError, Shift, MAX_BINARIES};
use nodes::{Search, Shared, Stop, Tree};
use regions::Regions;
use threads::Helper;
use worker::Worker;

/// Regions of one search kept for the next solve (`regions.rs`); more make the store incomplete
/// and the next solve starts from the root. Sized with a wide margin over what the walking
/// problems close; the two stores (this search's and the previous one's) are allocated at
/// set-up (docs/performance.md lists the memory).
const MAX_REGIONS: usize = 2048;

/// Working-set entries of all hints of a store together (6 bytes each): room for the hints of
/// fewer regions than [`MAX_REGIONS`] at the shipped problem's hint sizes (docs/performance.md
/// lists the memory); the regions beyond it are solved without one.
const MAX_HINT_ENTRIES: usize = 65536;

/// `Node::region` of a node that is not a region of the previous search.
const NO_REGION: u32 = u32::MAX;

/// `Search::first_region` and `Search::skip_region` when there is none.
const NO_INDEX: usize = usize::MAX;

/// Problem data and settings, read by every worker during a solve (see the module docs).
struct Core {
    settings: Settings,
    n: usize,
    m: usize,
    /// Variable index of each binary, ascending (binary position `k` ↔ variable `binaries[k]`).
    binaries: Vec<usize>,
    /// Positions (in `binaries`) branched on only once every other binary is integral.
    branch_last: Bits,
    /// Positions of the binaries without cost in `q` or `P` (this solve's `q`): the node fixes
    /// those whose rows hold either way ([`Propagator::fix_indifferent`]; with
    /// [`Settings::propagation`] only).
    indifferent: Bits,
    /// Variables with a nonzero entry in `P`.
    curved: Vec<bool>,
    is_binary: Vec<bool>,
    p: SparseMatrix,
    /// `A` as given (to recognise problems with the same matrices).
    a: SparseMatrix,
    q: Vec<f64>,
    /// The current row and variable bounds, which a helper's worker takes over when it first
    /// runs in a solve (`Worker::stale`, [`Core::sync_helper`]).
    row_lower: Vec<f64>,
    row_upper: Vec<f64>,
    var_lower: Vec<f64>,
    var_upper: Vec<f64>,
    r: f64,
    /// `c₀` of [`BranchAndBound::update_objective_floor`] (`-∞`: none), and whether `P` leaves
    /// the binaries out (needed for a floor).
    floor: f64,
    binaries_linear: bool,
    /// Binaries fixed by their variable bounds, and the problem has a binary with no value left.
    root_fixed: Bits,
    root_value: Bits,
    root_conflict: bool,
    /// Tree reuse (`regions.rs`): how one problem maps onto the next, and the regions of the previous
    /// search (shifted) that the next one starts from.
    shift: Option<Shift>,
    prev_regions: Regions,
    /// The origin a hint's bound is taken around (clipped into the node's box; `regions.rs`).
    zero_x: Vec<f64>,
    /// The variables without a finite box at set-up (the jerks of the walking MIQP), whose
    /// values each region keeps as its centre (`regions.rs`), and where centre value `c` goes in the
    /// next problem.
    centre_vars: Vec<usize>,
    centre_shift: Vec<usize>,
    /// The pruning threshold of the current incumbent without `r` (`f64` bits), which every
    /// worker's dense solver reads during its solves (`DualActiveSet::set_live_threshold`): a
    /// node QP another worker's incumbent has made prunable stops at its next cut test.
    live: Arc<AtomicU64>,
    /// The current incumbent (`f64` bits), for the same purpose in the prune tests.
    live_incumbent: AtomicU64,
    /// Stops the search when cancelled ([`BranchAndBound::set_cancel_token`]); every worker's
    /// node solvers hold a clone.
    cancel: CancelToken,
    /// Test hook: the next node a helper evaluates panics.
    #[cfg(test)]
    panic_in_helper: std::sync::atomic::AtomicBool,
}

/// Branch-and-bound MIQP solver over one reusable clarabel QP (see the [module docs](super)).
///
/// ```
/// use miqp::{BranchAndBound, Problem, Settings, SparseMatrix, Status};
/// // min (x0 − 0.7)² + (x1 − 0.2)² with x0 binary and x0 + x1 ≥ 1.
/// let problem = Problem {
///     n: 2,
///     p: SparseMatrix::upper_triangular_from_triplets(2, &[0, 1], &[0, 1], &[2.0, 2.0]).unwrap(),
///     q: vec![-1.4, -0.4],
///     r: 0.53,
///     a: SparseMatrix::from_triplets(1, 2, &[0, 0], &[0, 1], &[1.0, 1.0]).unwrap(),
///     lower: vec![1.0],
///     upper: vec![f64::INFINITY],
///     var_lower: vec![0.0, f64::NEG_INFINITY],
///     var_upper: vec![1.0, f64::INFINITY],
///     binary: vec![0],
/// };
/// let mut bnb = BranchAndBound::new(&problem, Settings::default()).unwrap();
/// let report = bnb.solve(&[], None);
/// assert_eq!(report.status, Status::Optimal);
/// assert_eq!(bnb.solution()[0], 1.0);
/// assert!((report.objective - 0.09).abs() < 1e-6);
/// ```
pub struct BranchAndBound {
    core: Core,
    /// Worker 0 runs on the calling thread, worker `i ≥ 1` on helper `i − 1`.
    workers: Vec<Worker>,
    helpers: Vec<Helper>,
    shared: Shared,
    /// The incumbent of the last solve (copied from the tree when it ends).
    best_x: Vec<f64>,
    /// The next solve starts from the previous search's regions ([`Self::shift_tree`]).
    reuse_next: bool,
}

/// Code a helper thread runs first (real-time priority, CPU affinity; see
/// [`BranchAndBound::with_thread_setup`]).
pub type ThreadSetup = Arc<dyn Fn() + Send + Sync>;

impl BranchAndBound {
    /// Validates the problem and settings and does all allocation: clarabel set-up (one
    /// `DefaultSolver` per thread, presolve and zero-dropping off), the propagation copy of `A`,
    /// buffers, and the [`Settings::threads`]` − 1` helper threads.
    pub fn new(problem: &Problem, settings: Settings) -> Result<Self, SetupError> {
        Self::with_thread_setup(problem, settings, None)
    }

    /// [`Self::new`], with `setup` run first on each helper thread.
    pub fn with_thread_setup(
        problem: &Problem,
        settings: Settings,
        setup: Option<ThreadSetup>,
    ) -> Result<Self, SetupError> {
        problem.validate()?;
        settings.validate()?;
        if problem.binary.len() > MAX_BINARIES {
            return Err(SetupError::TooManyBinaries {
                count: problem.binary.len(),
                max: MAX_BINARIES,
            });
        }
        let n = problem.n;
        let mut binaries = problem.binary.clone();
        binaries.sort_unstable();
        let mut is_binary = vec![false; n];
        for &b in &binaries {
            is_binary[b] = true;
        }
        let binaries_linear = problem
            .p
            .triplets()
            .all(|(i, j, _)| !is_binary[i] && !is_binary[j]);
        let mut curved = vec![false; n];
        for (i, j, v) in problem.p.triplets() {
            if v != 0.0 {
                curved[i] = true;
                curved[j] = true;
            }
        }
        let live = Arc::new(AtomicU64::new(f64::INFINITY.to_bits()));
        let cancel = CancelToken::new();
        let workers = Worker::all(problem, &binaries, &is_binary, &settings, &live, &cancel)?;
        if workers[0].dual.is_none() && settings.node_solver == NodeSolver::DualActiveSet {
            tracing::warn!(
                "the dense node solver cannot certify this problem (P not positive definite on \
                 the variables without a finite box); every node is solved by clarabel"
            );
        }
        let centre_vars: Vec<usize> = (0..n)
            .filter(|&j| !(problem.var_lower[j].is_finite() && problem.var_upper[j].is_finite()))
            .collect();
        let nc = centre_vars.len();
        let mut helpers = Vec::with_capacity(settings.threads - 1);
        for i in 1..settings.threads {
            let helper = Helper::spawn(&format!("miqp-helper-{i}"), setup.clone())
                .map_err(|e| SetupError::Thread(e.to_string()))?;
            helpers.push(helper);
        }
        let core = Core {
            settings,
            n,
            m: problem.lower.len(),
            binaries,
            branch_last: Bits::ZERO,
            indifferent: Bits::ZERO,
            curved,
            is_binary,
            p: problem.p.clone(),
            a: problem.a.clone(),
            q: problem.q.clone(),
            row_lower: problem.lower.clone(),
            row_upper: problem.upper.clone(),
            var_lower: problem.var_lower.clone(),
            var_upper: problem.var_upper.clone(),
            r: problem.r,
            floor: f64::NEG_INFINITY,
            binaries_linear,
            root_fixed: Bits::ZERO,
            root_value: Bits::ZERO,
            root_conflict: false,
            shift: None,
            prev_regions: Regions::new(MAX_REGIONS, MAX_HINT_ENTRIES, nc),
            zero_x: vec![0.0; n],
            centre_vars,
            centre_shift: vec![Shift::NONE; nc],
            live,
            live_incumbent: AtomicU64::new(f64::INFINITY.to_bits()),
            cancel,
            #[cfg(test)]
            panic_in_helper: std::sync::atomic::AtomicBool::new(false),
        };
        let tree = Tree::new(settings.threads, core.binaries.len(), n, nc);
        let mut bnb = BranchAndBound {
            core,
            workers,
            helpers,
            shared: Shared {
                tree: Mutex::new(tree),
                idle: Condvar::new(),
            },
            best_x: vec![f64::NAN; n],
            reuse_next: false,
        };
        bnb.compute_root_fixings();
        bnb.compute_indifferent();
        Ok(bnb)
    }

    /// The token that stops this solver's solves (a clone: cancelling it stops them). Each
    /// solver starts with a token of its own; [`Self::set_cancel_token`] replaces it.
    pub fn cancel_token(&self) -> CancelToken {
        self.core.cancel.clone()
    }

    /// Makes `token` the one that stops this solver's solves, on every thread of the search
    /// (e.g. one token for every solver a signal handler must stop). Call it between solves
    /// (it re-installs clarabel's termination callbacks, which allocates); a token cancelled
    /// already makes every later solve stop at once.
    pub fn set_cancel_token(&mut self, token: CancelToken) {
        for w in &mut self.workers {
            if let Some(d) = &mut w.dual {
                d.set_cancel(token.clone());
            }
            w.qp.set_cancel(&token);
        }
        self.core.cancel = token;
    }

    /// Number of variables.
    pub fn n(&self) -> usize {
        self.core.n
    }

    /// Number of constraint rows of `A`.
    pub fn m(&self) -> usize {
        self.core.m
    }

    /// Rows of clarabel's conic form (equalities, finite row bounds, finite variable bounds and
    /// the two bound rows of every binary).
    pub fn clarabel_rows(&self) -> usize {
        self.workers[0].qp.clarabel_rows()
    }

    /// Whether `problem` has the matrices (`P`, `A`) and the binaries this solver was set up
    /// with, so that it can be solved through `update_*` instead of a new set-up.
    pub fn same_matrices(&self, problem: &Problem) -> bool {
        let mut binary = problem.binary.clone();
        binary.sort_unstable();
        self.core.p == problem.p && self.core.a == problem.a && self.core.binaries == binary
    }

    /// The settings in use.
    pub fn settings(&self) -> &Settings {
        &self.core.settings
    }

    /// Replaces the settings (no re-allocation). [`Settings::threads`] is fixed at set-up: a
    /// different count is an error.
    pub fn set_settings(&mut self, settings: Settings) -> Result<(), SetupError> {
        settings.validate()?;
        if settings.threads != self.workers.len() {
            return Err(SetupError::InvalidSettings(
                "threads is fixed at set-up (make a new solver for another count)",
            ));
        }
        self.core.settings = settings;
        for w in &mut self.workers {
            w.prop.set_max_passes(settings.propagation_passes);
        }
        Ok(())
    }

    /// The incumbent of the last solve (binaries exactly 0.0 or 1.0); all NaN when the last solve
    /// found none (its status has no solution).
    pub fn solution(&self) -> &[f64] {
        &self.best_x
    }

    /// Solves the MIQP.
    ///
    /// 1. Each candidate (a full `x` of length `n`; others are ignored) has its binaries rounded
    ///    and fixed; after propagation its QP is solved and, if feasible, it becomes the incumbent
    ///    when better. Duplicate candidates are skipped.
    /// 2. Depth-first branch-and-bound from the root, or, after [`Self::shift_tree`], below each
    ///    region of the previous search in turn (each first bounded by its carried multipliers);
    ///    once a dive ends and an incumbent exists, the next dive starts from the open node with
    ///    the lowest bound. With [`Settings::threads`] > 1 the helper threads dive too (see
    ///    `search/mod.rs`).
    ///    Every closed node (and every open one at a stop) is recorded as a region for the next
    ///    solve. A node is pruned when its bound ≥ incumbent
    ///    − max(abs_gap, rel_gap · |incumbent|), when propagation proves it infeasible, or when
    ///    its QP is (almost) primal infeasible. After its propagation, a node fixes to 0 the
    ///    binaries without cost whose rows hold for either value (`propagate.rs`).
    ///    A node whose QP fails numerically is branched on
    ///    its first free binary (`branch_last` ones after the others) with the parent's bound; a failed leaf prevents Optimal. A failed
    ///    root QP ends the search (Error, or Feasible with a candidate incumbent).
    /// 3. The deadline (the earlier of `deadline` and `Settings::time_limit`) is checked between
    ///    nodes and inside the node QPs; on expiry the incumbent is returned (Feasible)
    ///    or TimeLimit.
    pub fn solve(&mut self, candidates: &[&[f64]], deadline: Option<Instant>) -> Report {
        let start = Instant::now();
        let deadline = match (deadline, self.core.settings.time_limit) {
            (d, None) => d,
            (None, Some(t)) => Some(start + t),
            (Some(d), Some(t)) => Some(d.min(start + t)),
        };
        for w in &mut self.workers {
            w.qp.set_deadline(deadline);
            if let Some(d) = &mut w.dual {
                d.set_deadline(deadline);
            }
            // The last solve's binaries are numbered differently: no node of it lies in a region.
            w.last_fixed = Bits::ZERO;
            w.last_value = Bits::ZERO;
        }
        let reusing = std::mem::take(&mut self.reuse_next);
        for live in [&*self.core.live, &self.core.live_incumbent] {
            live.store(f64::INFINITY.to_bits(), Ordering::Relaxed);
        }
        {
            let t = self
                .shared
                .tree
                .get_mut()
                .unwrap_or_else(PoisonError::into_inner);
            t.best_x.fill(f64::NAN);
            t.stack.clear();
            t.regions.clear();
            t.search = Search::new(reusing);
        }
        let stop = if self.core.root_conflict {
            // No region was searched: the next solve must not start from an empty partition.
            self.tree().regions.lose();
            Stop::None
        } else {
            self.run(candidates, deadline)
        };
        for w in &mut self.workers {
            w.qp.set_deadline(None);
        }
        let core = &self.core;
        let t = self
            .shared
            .tree
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner);
        if stop != Stop::None {
            core.close_open(t);
        }
        self.best_x.copy_from_slice(&t.best_x);
        core.finish(t, stop, start)
    }

    fn tree(&mut self) -> &mut Tree {
        self.shared
            .tree
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner)
    }
}
