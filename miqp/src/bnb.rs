//! The branch-and-bound driver: set-up, data updates, candidates, depth-first search with
//! best-bound backtracking, on one thread or several ([`Settings::threads`]).
//!
//! Everything is allocated in [`BranchAndBound::new`]; `update_*` and `solve` only write into the
//! buffers made there (the node stack is a `Vec` that never grows past the capacity reserved
//! there, `Tree::cap`). clarabel's own per-solve allocation is the only one left.
//!
//! # Parts
//!
//! - `Core`: the problem data, settings and the previous tick's regions; every thread reads it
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
//! helper thread ([`super::threads`]) runs the same loop on its own worker: a worker dives below
//! the node it solved last, and once its dive ends takes the open node with the lowest bound
//! (or, without an incumbent, the top of the stack). A bound computed against an older, larger
//! incumbent is still a valid bound, so every prune stays exact; `settle` closes a node whose
//! bound the newer incumbent reaches instead of branching on it.

use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::{Arc, Condvar, Mutex, MutexGuard, PoisonError};
use std::time::{Duration, Instant};

use super::dual::{DualActiveSet, DualStatus};
use super::problem::{binary_bounds, check_binary_bounds, check_bounds, Problem, SparseMatrix};
use super::propagate::{Propagation, Propagator};
use super::qp::{QpStatus, QpWorkspace, RowSlots, NO_ROW};
use super::threads::{Helper, Lease};
use super::tree::Regions;
use super::{
    Bits, CancelToken, DifferenceBox, NodeSolver, Report, Settings, SetupError, Shift, Status,
    UpdateError, MAX_BINARIES, MAX_THREADS, NODE_STACK_CAPACITY,
};

/// Regions of one search kept for the next tick (`tree.rs`); more make the store incomplete and
/// the next tick starts from the root. Walking ticks of the shipped 1.0 s horizon close up to
/// ~300; the two stores (this search's and the previous one's) take 1.4 MB (1.1 MB of hints
/// and region records, 0.3 MB of centres for the shipped problem's 20 jerks).
const MAX_REGIONS: usize = 2048;
/// Working-set entries of all hints of a store together (6 bytes each; a hint has ~100 on the
/// shipped problem, so ~650 regions keep theirs; the others are solved without one).
const MAX_HINT_ENTRIES: usize = 65536;
/// `Node::region` of a node that is not a region of the previous tick.
const NO_REGION: u32 = u32::MAX;

/// `Search::first_region` and `Search::skip_region` when there is none.
const NO_INDEX: usize = usize::MAX;

/// Candidates remembered per solve to skip duplicates.
const MAX_TRIED_CANDIDATES: usize = 8;

/// Guard in the relative gap's denominator.
const GAP_EPS: f64 = 1e-10;

/// One open node: which binaries are fixed, to what, and the bound inherited from its parent.
#[derive(Clone, Copy, Debug)]
struct Node {
    fixed: Bits,
    value: Bits,
    /// The binaries fixed by branching (a subset of `fixed`: the region of the node, `tree.rs`).
    branched: Bits,
    bound: f64,
    /// Sequence number of the node solve that created this node (its parent).
    parent: u32,
    /// Index of the previous tick's region this node is, or [`NO_REGION`].
    region: u32,
    /// The binary branched on to make this node, when its parent's propagation was complete
    /// (`propagate.rs`: the node is then propagated from that binary only), else [`NO_SEED`].
    seed: u16,
}

/// `Node::seed` of a node that needs a full propagation.
const NO_SEED: u16 = u16::MAX;

/// Where a node's QP starts from.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Warm {
    /// The working set copied into the worker without sides and multipliers: the last root's
    /// (the root and the candidates). A candidate is centred at itself (copied to the worker's
    /// `x`): it is near the node's minimiser (the shifted previous solution), where the last
    /// root's minimiser is not (measured with `controller bench` on push_forward_040N before
    /// the sparse `D_i` rows: warm 73 → 47 active-set iterations per QP, p50 3.4 → 1.9 ms).
    Root,
    /// The parent's working set and multipliers taken with the node (or the parent itself,
    /// when the worker's dense solver still holds it).
    Taken,
    /// The hint of this region of the previous tick.
    Region(usize),
}

/// What a closed region keeps as its hint for the next tick.
#[derive(Clone, Copy, Debug, PartialEq)]
enum HintFrom {
    Nothing,
    /// The copy the worker took with the node (the parent's working set and multipliers).
    Taken,
    /// The hint of this region of the previous tick, carried on.
    Region(usize),
    /// The node QP the worker just solved (if its dense solver solved it).
    Solved,
}

/// How one node's QP relaxation ended, whichever solver answered.
#[derive(Clone, Copy, Debug, PartialEq)]
enum NodeQp {
    /// Solved; the lower bound (without `r`). The minimiser is in `Worker::node_x()`.
    Solved(f64),
    /// The dense solver stopped inside a proximal iteration once a valid bound (without `r`)
    /// reached the pruning threshold: the node is pruned, and there is no minimiser (the
    /// iterate is not feasible).
    Cut(f64),
    Infeasible,
    Interrupted,
    Failed,
}

/// Fraction of the gap tolerance down to which the dense solver tightens a node's bound.
const SLACK_FRACTION: f64 = 1e-2;

/// Why the search stopped early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
enum Stop {
    None,
    Time,
    Nodes,
    RootFailure,
    /// A worker panicked while evaluating a node (the panic is raised again by the solve).
    Failed,
}

/// Mutable state of one solve (in the [`Tree`]).
struct Search {
    incumbent: f64,
    /// Smallest bound of every subtree closed without an incumbent improvement (pruned by bound,
    /// integral relaxation, failed leaf).
    closed_bound: f64,
    /// Some leaf failed numerically (or a node could not be stored).
    uncertain: bool,
    /// The search started from the previous tick's regions; the next one not yet taken.
    reusing: bool,
    next_region: usize,
    /// The region taken before the others (the one holding the last candidate, which the
    /// calling thread's dense solver can continue from), until taken; and, once taken, the
    /// index `next_region` skips.
    first_region: usize,
    skip_region: usize,
    /// A region of the previous tick was taken and handed back unexplored at a stop (recorded
    /// as an open region of this search; its bound is unknown).
    region_handed_back: bool,
    stop: Stop,
    /// Workers evaluating a node now, and workers waiting for one of them.
    busy: usize,
    waiting: usize,
    report: Report,
}

impl Search {
    /// Whether some region of the previous tick (of `count`) has not been taken yet.
    fn regions_left(&self, count: usize) -> bool {
        self.reusing && (self.first_region != NO_INDEX || self.cursor() < count)
    }

    /// The next region in order, past the one taken first.
    fn cursor(&self) -> usize {
        if self.next_region == self.skip_region {
            self.next_region + 1
        } else {
            self.next_region
        }
    }

    fn new(reusing: bool) -> Self {
        Search {
            incumbent: f64::INFINITY,
            closed_bound: f64::INFINITY,
            uncertain: false,
            reusing,
            next_region: 0,
            first_region: NO_INDEX,
            skip_region: NO_INDEX,
            region_handed_back: false,
            stop: Stop::None,
            busy: 0,
            waiting: 0,
            report: Report {
                status: Status::Error,
                objective: f64::INFINITY,
                bound: f64::NEG_INFINITY,
                gap: f64::INFINITY,
                nodes: 0,
                qp_solves: 0,
                qp_iterations: 0,
                propagated_prunes: 0,
                floor_prunes: 0,
                reused_leaves: 0,
                reuse_prunes: 0,
                prox_iterations: 0,
                dual_retries: 0,
                dual_cuts: 0,
                indifferent_fixings: 0,
                qp_failures: 0,
                clarabel_solves: 0,
                dual_failures: 0,
                dual_infeasible: 0,
                inexact_leaves: 0,
                candidates_accepted: 0,
                helper_nodes: 0,
                solve_time: Duration::ZERO,
            },
        }
    }
}

/// The counters a worker adds up while it evaluates a node (outside the lock), added to the
/// report when the node is settled.
#[derive(Clone, Copy, Default)]
struct Counts {
    qp_solves: u32,
    qp_iterations: u32,
    prox_iterations: u32,
    dual_retries: u32,
    dual_cuts: u32,
    clarabel_solves: u32,
    dual_failures: u32,
    dual_infeasible: u32,
    propagated_prunes: u32,
    floor_prunes: u32,
    reuse_prunes: u32,
    indifferent_fixings: u32,
    inexact_leaves: u32,
    qp_failures: u32,
}

impl Counts {
    /// Adds the counts to `r` and resets them.
    fn drain_into(&mut self, r: &mut Report) {
        r.qp_solves += self.qp_solves;
        r.qp_iterations += self.qp_iterations;
        r.prox_iterations += self.prox_iterations;
        r.dual_retries += self.dual_retries;
        r.dual_cuts += self.dual_cuts;
        r.clarabel_solves += self.clarabel_solves;
        r.dual_failures += self.dual_failures;
        r.dual_infeasible += self.dual_infeasible;
        r.propagated_prunes += self.propagated_prunes;
        r.floor_prunes += self.floor_prunes;
        r.reuse_prunes += self.reuse_prunes;
        r.indifferent_fixings += self.indifferent_fixings;
        r.inexact_leaves += self.inexact_leaves;
        r.qp_failures += self.qp_failures;
        *self = Counts::default();
    }
}

/// Problem data and settings, read by every worker during a solve (see the module docs).
struct Core {
    settings: Settings,
    n: usize,
    m: usize,
    /// Variable index of each binary, ascending (binary position `k` ↔ variable `binaries[k]`).
    binaries: Vec<usize>,
    /// Positions (in `binaries`) branched on only once every other binary is integral.
    branch_last: Bits,
    /// Positions of the binaries without cost in `q` or `P` (this tick's `q`): the node fixes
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
    r: f64,
    /// `c₀` of [`BranchAndBound::update_objective_floor`] (`-∞`: none), and whether `P` leaves
    /// the binaries out (needed for a floor).
    floor: f64,
    binaries_linear: bool,
    /// Binaries fixed by their variable bounds, and the problem has a binary with no value left.
    root_fixed: Bits,
    root_value: Bits,
    root_conflict: bool,
    /// Tree reuse (`tree.rs`): how one tick maps onto the next, and the regions of the previous
    /// search (shifted) that the next one starts from.
    shift: Option<Shift>,
    prev_regions: Regions,
    /// The origin a hint's bound is taken around (clipped into the node's box; `tree.rs`).
    zero_x: Vec<f64>,
    /// The variables without a finite box at set-up (the jerks of the walking MIQP), whose
    /// values each region keeps as its centre (`tree.rs`), and where centre value `c` goes one
    /// tick later.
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

/// One node solver with its state (see the module docs); one per thread.
struct Worker {
    qp: QpWorkspace,
    prop: Propagator,
    /// The dense node solver (None: `P` is not positive semidefinite, clarabel only).
    dual: Option<DualActiveSet>,
    /// Whether the last node QP's point is the dense solver's (else clarabel's): its minimiser,
    /// or an infeasible intermediate iterate when that solve was cut short.
    x_from_dual: bool,
    /// The binaries fixed at the node the dense solver solved last, and their values.
    last_fixed: Bits,
    last_value: Bits,
    /// Sequence number of the state the dense solver holds, and of this worker's last node
    /// solve (its dive goes on below that node).
    dual_seq: u32,
    seq: u32,
    /// Runs on a helper thread (not the calling one).
    helper: bool,
    work_x: Vec<f64>,
    /// A hint converted for the dense solver.
    hint_rows: Vec<usize>,
    hint_mus: Vec<f64>,
    /// The proximal centre of a region's QP built from its centre.
    region_x: Vec<f64>,
    /// The warm start taken with the current node: a working set (`ws_len` entries), its sides
    /// and multipliers, and a point (the parent's minimiser, the last root's, or a candidate).
    ws: Vec<usize>,
    side: Vec<i8>,
    mu: Vec<f64>,
    ws_len: usize,
    x: Vec<f64>,
    counts: Counts,
}

/// The search state the workers share (see the module docs).
struct Tree {
    /// The open nodes, at most `cap` (reserved at set-up: [`NODE_STACK_CAPACITY`] on one
    /// thread, and room for one dive per thread plus one on more, `(threads + 1)·(nb + 2)`,
    /// when that is larger; pushing past it is refused, never a reallocation).
    stack: Vec<Node>,
    cap: usize,
    /// Per stack position: the working set and minimiser of the parent of the node stored there.
    ws_pool: Vec<usize>,
    side_pool: Vec<i8>,
    mu_pool: Vec<f64>,
    ws_len: Vec<usize>,
    x_pool: Vec<f64>,
    /// The regions this search closes (the next tick's `Core::prev_regions`).
    regions: Regions,
    best_x: Vec<f64>,
    /// The root's working set and minimiser of the last solve (warm start of the next one).
    root_ws: Vec<usize>,
    root_x: Vec<f64>,
    /// Sequence number of the last node solve handed out.
    seq: u32,
    search: Search,
}

impl Tree {
    /// Pushes an open node unless the stack is full (false).
    fn push(&mut self, node: Node) -> bool {
        if self.stack.len() < self.cap {
            self.stack.push(node);
            true
        } else {
            false
        }
    }
}

/// The tree and the condition variable idle workers wait on.
struct Shared {
    tree: Mutex<Tree>,
    idle: Condvar,
}

impl Shared {
    fn lock(&self) -> MutexGuard<'_, Tree> {
        // A panic while the lock is held fails the solve (the lease's drop raises a helper's
        // again); the next solve resets every field it reads.
        self.tree.lock().unwrap_or_else(PoisonError::into_inner)
    }
}

/// Armed while a worker evaluates a node without the lock; dropped only by a panic inside the
/// evaluation (`Core::work` forgets it otherwise): the node is lost, so the search stops, with
/// an incomplete tree and no proof, and the waiting workers are woken.
struct Busy<'a>(&'a Shared);

impl Drop for Busy<'_> {
    fn drop(&mut self) {
        let mut t = self.0.lock();
        t.search.busy -= 1;
        t.search.uncertain = true;
        t.search.stop = Stop::Failed;
        t.regions.lose();
        drop(t);
        self.0.idle.notify_all();
    }
}

/// What `Core::take` found for a worker (returned by value once per node, never stored;
/// boxing the task would allocate).
#[allow(clippy::large_enum_variant)]
enum Take {
    Task(Task),
    /// Nothing to take now, but another worker is busy (it may branch).
    Wait,
    /// The search is over (explored, or stopped).
    Done,
}

/// A node handed to a worker.
struct Task {
    /// The node, propagated by `evaluate`.
    node: Node,
    /// The node as taken (its region: what is closed when its carried bound prunes it).
    region_node: Node,
    inherited: HintFrom,
    is_root: bool,
    /// The incumbent when the node was taken.
    incumbent: f64,
    /// Sequence number of the node's solve (the `parent` of its children).
    seq: u32,
    /// The node's QP was the root's, solved by the dense solver: its working set and minimiser
    /// become the next root's warm start.
    save_root: bool,
}

/// What `Core::evaluate` decided for a node.
enum Outcome {
    /// Closed with this bound (None: infeasible, or pruned by propagation), recorded as a region
    /// (the taken node when `as_taken`) with the hint from `from`.
    Close {
        bound: Option<f64>,
        from: HintFrom,
        as_taken: bool,
        uncertain: bool,
    },
    /// Branch on binary `k`, the child `= 1` first when `one_first`.
    Branch {
        k: usize,
        one_first: bool,
        bound: f64,
    },
    /// An integral relaxation: the worker's `work_x` (objective `objective`) is offered as
    /// incumbent and the node closed with `bound`.
    Leaf {
        bound: f64,
        objective: f64,
        from: HintFrom,
        uncertain: bool,
    },
    /// The deadline interrupted the node's QP: the node goes back unexplored.
    Interrupted,
    /// The root's QP failed: the search ends.
    RootFailure,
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
    /// The next solve starts from the previous tick's regions ([`Self::shift_tree`]).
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
        let mut workers: Vec<Worker> = Vec::with_capacity(settings.threads);
        for i in 0..settings.threads {
            // The helpers' dense solvers are clones of the first: they share its constant
            // matrices (the Gram matrix of all rows, 5 MB on the shipped problem).
            let dual = match workers.first() {
                None => DualActiveSet::new(problem).ok(),
                Some(w) => w.dual.clone(),
            };
            let mut w = Worker::new(problem, &binaries, &is_binary, &settings, dual)?;
            w.helper = i > 0;
            if w.helper {
                // clarabel's first solve allocates once more than the later ones (its timer
                // map grows): done here, so that a helper's first clarabel node in the steady
                // state allocates only what every clarabel solve does. The controller's own
                // worker does it on its first tick, which is not steady state.
                let _ = w.qp.solve();
            }
            if let Some(d) = &mut w.dual {
                d.set_live_threshold(Arc::clone(&live));
                d.set_cancel(cancel.clone());
            }
            w.qp.set_cancel(&cancel);
            workers.push(w);
        }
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
        let nb = core.binaries.len();
        let cap = if settings.threads == 1 {
            NODE_STACK_CAPACITY
        } else {
            NODE_STACK_CAPACITY.max((settings.threads + 1) * (nb + 2))
        };
        let tree = Tree {
            stack: Vec::with_capacity(cap),
            cap,
            ws_pool: vec![0; cap * n],
            side_pool: vec![0; cap * n],
            mu_pool: vec![0.0; cap * n],
            ws_len: vec![0; cap],
            x_pool: vec![0.0; cap * n],
            regions: Regions::new(MAX_REGIONS, MAX_HINT_ENTRIES, nc),
            best_x: vec![f64::NAN; n],
            root_ws: Vec::with_capacity(n),
            root_x: vec![0.0; n],
            seq: 0,
            search: Search::new(false),
        };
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

    fn compute_root_fixings(&mut self) {
        let c = &mut self.core;
        c.root_fixed = Bits::ZERO;
        c.root_value = Bits::ZERO;
        c.root_conflict = false;
        for (k, &j) in c.binaries.iter().enumerate() {
            let (lo, hi) = self.workers[0].prop.var_bounds(j);
            let (lo, hi) = binary_bounds(lo, hi);
            if lo > hi {
                c.root_conflict = true;
            } else if lo == hi {
                c.root_fixed.set(k, true);
                c.root_value.set(k, lo == 1);
            }
        }
    }

    fn compute_indifferent(&mut self) {
        let c = &mut self.core;
        c.indifferent = Bits::ZERO;
        for (k, &j) in c.binaries.iter().enumerate() {
            if c.q[j] == 0.0 && !c.curved[j] {
                c.indifferent.set(k, true);
            }
        }
    }

    /// Replaces `q` (same length, finite entries).
    pub fn update_q(&mut self, q: &[f64]) -> Result<(), UpdateError> {
        if q.len() != self.core.n {
            return Err(UpdateError::LengthMismatch {
                field: "q",
                expected: self.core.n,
                found: q.len(),
            });
        }
        if let Some(i) = q.iter().position(|v| !v.is_finite()) {
            return Err(super::ProblemError::NotFinite {
                field: "q",
                index: i,
                value: q[i],
            }
            .into());
        }
        self.core.q.copy_from_slice(q);
        self.compute_indifferent();
        for w in &mut self.workers {
            w.qp.set_q(q);
            if let Some(d) = &mut w.dual {
                d.set_q(q);
            }
        }
        Ok(())
    }

    /// Replaces the constant term `r` (finite).
    pub fn update_r(&mut self, r: f64) -> Result<(), UpdateError> {
        if !r.is_finite() {
            return Err(super::ProblemError::NotFinite {
                field: "r",
                index: 0,
                value: r,
            }
            .into());
        }
        self.core.r = r;
        Ok(())
    }

    /// Sets the objective floor: a constant `c₀` such that every `x` (feasible or not) has
    /// `½xᵀPx + qᵀx + r ≥ c₀ + Σ_j q_j x_j`, the sum over the binaries `j` (with the current `q`).
    /// That holds when the objective is a sum of squares free of binaries plus terms linear in
    /// the binaries, `c₀` being those terms' constant (the walking model's
    /// [`crate::model::WalkingModel::objective_floor`]). A node whose floor
    /// `c₀ + Σ_fixed q_j v_j + Σ_free min(0, q_j)` reaches the pruning threshold is closed without
    /// a QP. `-∞` (the default) switches it off. The caller vouches for `c₀`; this solver only
    /// checks that `P` has no entry on a binary (otherwise no such `c₀` can hold for all `x`).
    pub fn update_objective_floor(&mut self, c0: f64) -> Result<(), UpdateError> {
        if c0.is_nan() || c0 == f64::INFINITY {
            return Err(super::ProblemError::NotFinite {
                field: "objective_floor",
                index: 0,
                value: c0,
            }
            .into());
        }
        if c0.is_finite() && !self.core.binaries_linear {
            return Err(UpdateError::FloorWithCurvedBinaries);
        }
        self.core.floor = c0;
        Ok(())
    }

    /// Declares implied bounds on differences of continuous variables (`lower ≤ x_i − x_j ≤
    /// upper` on the whole feasible set; the walking model's support widths `a − b`). Only the
    /// dense node solver's certified bound uses them: in the coordinates `(x_i + x_j)/2` and
    /// `x_i − x_j` it is much tighter when the boxes of `x_i`, `x_j` are wide and the difference
    /// is narrow, so fewer proximal iterations are needed. The caller vouches for the bounds.
    /// An invalid list (index out of range, a binary, a variable in two pairs, bounds not finite
    /// or inverted) or one that leaves a free coordinate without curvature changes nothing and
    /// is an error. Replaces any earlier list.
    pub fn set_difference_boxes(&mut self, pairs: &[DifferenceBox]) -> Result<(), UpdateError> {
        for w in &mut self.workers {
            if let Some(d) = &mut w.dual {
                // Every worker's solver is the same, so the first one decides for all.
                d.set_difference_boxes(pairs)
                    .map_err(|_| UpdateError::DifferenceBoxes)?;
            }
        }
        Ok(())
    }

    /// Names binaries (variable indices) to branch on only once every other binary is integral
    /// in a node's relaxation; among each group, the first fractional one in variable order is
    /// branched on. The branching order changes how many nodes a proof takes, not the answer.
    /// On the walking MIQP the foot-configuration binaries δ go last (`WalkingModel::branch_last`:
    /// push_forward_080N tick 11, cold, 617 → 83 nodes). An index that is not a binary is an
    /// error and changes nothing. Replaces any earlier list.
    pub fn set_branch_last(&mut self, vars: &[usize]) -> Result<(), UpdateError> {
        let mut last = Bits::ZERO;
        for &j in vars {
            let k = self
                .core
                .binaries
                .binary_search(&j)
                .map_err(|_| UpdateError::BranchLastNotBinary(j))?;
            last.set(k, true);
        }
        self.core.branch_last = last;
        Ok(())
    }

    /// Declares how this problem's variables and rows reappear one tick later ([`Shift`]),
    /// which [`Self::shift_tree`] needs. Checked: `var` has length `n` and `row` length `m`,
    /// every target is in range and used once, a variable keeps its kind (binary or not), and
    /// binary `k ≥ dropped` (ascending variable order) maps to binary `k − dropped`.
    pub fn set_shift(&mut self, shift: Shift) -> Result<(), UpdateError> {
        let c = &mut self.core;
        let (n, m) = (c.n, c.m);
        if shift.var.len() != n {
            return Err(UpdateError::LengthMismatch {
                field: "shift.var",
                expected: n,
                found: shift.var.len(),
            });
        }
        if shift.row.len() != m {
            return Err(UpdateError::LengthMismatch {
                field: "shift.row",
                expected: m,
                found: shift.row.len(),
            });
        }
        for (map, len, what) in [(&shift.var, n, "var"), (&shift.row, m, "row")] {
            let mut used = vec![false; len];
            for &t in map.iter().filter(|&&t| t != Shift::NONE) {
                if t >= len {
                    return Err(UpdateError::Shift(if what == "var" {
                        "a variable maps out of range"
                    } else {
                        "a row maps out of range"
                    }));
                }
                if std::mem::replace(&mut used[t], true) {
                    return Err(UpdateError::Shift(if what == "var" {
                        "two variables map to the same one"
                    } else {
                        "two rows map to the same one"
                    }));
                }
            }
        }
        for (j, &t) in shift.var.iter().enumerate() {
            if t != Shift::NONE && c.is_binary[j] != c.is_binary[t] {
                return Err(UpdateError::Shift(
                    "a variable changes kind (binary or not)",
                ));
            }
        }
        let nb = c.binaries.len();
        if shift.dropped > nb
            || (shift.dropped..nb)
                .any(|k| shift.var[c.binaries[k]] != c.binaries[k - shift.dropped])
        {
            return Err(UpdateError::Shift(
                "the binaries do not move down by `dropped` positions",
            ));
        }
        // Centre value c (variable centre_vars[c]) moves to the position of its variable's
        // image among the centre variables.
        for (i, &j) in c.centre_vars.iter().enumerate() {
            c.centre_shift[i] = match shift.var[j] {
                Shift::NONE => Shift::NONE,
                t => c.centre_vars.binary_search(&t).unwrap_or(Shift::NONE),
            };
        }
        c.shift = Some(shift);
        Ok(())
    }

    /// Makes the next [`Self::solve`] start from the regions of the last one, moved one tick
    /// forward by the [`Shift`] (tree reuse, see `tree.rs`): regions that agree with the last
    /// incumbent on the binaries leaving the preview, each first bounded by the Lagrangian bound
    /// of its carried multipliers on the new data, then, if that bound does not close it, solved
    /// as a node (from its carried working set, centred at its carried values of the variables
    /// without a box, see `solve_node`; a region without decisions is solved as the root).
    /// Returns false (the next solve starts
    /// from the root) without a tick shift, without an incumbent, or when the last search did
    /// not record all its regions. Call it after the `update_*` calls of the new tick or before: only the next
    /// `solve` uses it.
    pub fn shift_tree(&mut self) -> bool {
        self.reuse_next = false;
        let c = &mut self.core;
        let Some(shift) = &c.shift else {
            return false;
        };
        let tree = self
            .shared
            .tree
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner);
        // (A partition is never empty: an empty store is a search that did not run.)
        if !tree.regions.complete()
            || tree.regions.len() == 0
            || self.best_x.iter().any(|v| !v.is_finite())
        {
            return false;
        }
        let mut applied = Bits::ZERO;
        for (k, &j) in c.binaries.iter().enumerate().take(shift.dropped) {
            applied.set(k, self.best_x[j] >= 0.5);
        }
        c.prev_regions.shift_from(
            &tree.regions,
            shift,
            c.m,
            c.binaries.len(),
            &applied,
            &c.centre_shift,
        );
        // Both stores have the same capacity, so the shifted one is complete; a search from an
        // incomplete one would miss part of the binaries' space.
        self.reuse_next = c.prev_regions.complete();
        self.reuse_next
    }

    /// Replaces the row bounds. Which bounds are finite and which rows are equalities must be as
    /// at set-up.
    pub fn update_row_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<(), UpdateError> {
        let m = self.m();
        for (field, v) in [("lower", lower), ("upper", upper)] {
            if v.len() != m {
                return Err(UpdateError::LengthMismatch {
                    field,
                    expected: m,
                    found: v.len(),
                });
            }
        }
        check_bounds(lower, upper, "lower", "upper", "lower/upper")?;
        for (i, slots) in self.workers[0].qp.row_slots().iter().enumerate() {
            let (l, u) = (lower[i], upper[i]);
            match *slots {
                RowSlots::Equality(_) => {
                    if l != u {
                        return Err(UpdateError::EqualityBroken {
                            row: i,
                            lower: l,
                            upper: u,
                        });
                    }
                }
                RowSlots::Inequality {
                    upper: su,
                    lower: sl,
                } => {
                    finiteness("upper", i, su != NO_ROW, u)?;
                    finiteness("lower", i, sl != NO_ROW, l)?;
                }
            }
        }
        for w in &mut self.workers {
            w.prop.lower.copy_from_slice(lower);
            w.prop.upper.copy_from_slice(upper);
            w.qp.set_row_bounds(lower, upper);
            if let Some(d) = &mut w.dual {
                d.set_row_bounds(lower, upper);
            }
        }
        Ok(())
    }

    /// Replaces the variable bounds. A continuous variable's bounds must keep their finiteness;
    /// a binary's bounds may change freely within `[0, 1]` (or ±∞ for none).
    pub fn update_var_bounds(&mut self, lower: &[f64], upper: &[f64]) -> Result<(), UpdateError> {
        let n = self.core.n;
        for (field, v) in [("var_lower", lower), ("var_upper", upper)] {
            if v.len() != n {
                return Err(UpdateError::LengthMismatch {
                    field,
                    expected: n,
                    found: v.len(),
                });
            }
        }
        check_bounds(
            lower,
            upper,
            "var_lower",
            "var_upper",
            "var_lower/var_upper",
        )?;
        let is_binary = &self.core.is_binary;
        for (j, s) in self.workers[0].qp.var_slots().iter().enumerate() {
            if is_binary[j] {
                check_binary_bounds(j, lower[j], upper[j])?;
            } else {
                finiteness("var_upper", j, s.upper != NO_ROW, upper[j])?;
                finiteness("var_lower", j, s.lower != NO_ROW, lower[j])?;
            }
        }
        for w in &mut self.workers {
            w.prop.set_var_bounds(lower, upper);
            w.qp.set_continuous_bounds(lower, upper, is_binary);
            if let Some(d) = &mut w.dual {
                for j in (0..n).filter(|&j| !is_binary[j]) {
                    d.set_var_bounds(j, lower[j], upper[j]);
                }
            }
        }
        self.compute_root_fixings();
        Ok(())
    }

    /// Solves the MIQP.
    ///
    /// 1. Each candidate (a full `x` of length `n`; others are ignored) has its binaries rounded
    ///    and fixed; after propagation its QP is solved and, if feasible, it becomes the incumbent
    ///    when better. Duplicate candidates are skipped.
    /// 2. Depth-first branch-and-bound from the root, or, after [`Self::shift_tree`], below each
    ///    region of the previous tick in turn (each first bounded by its carried multipliers);
    ///    once a dive ends and an incumbent exists, the next dive starts from the open node with
    ///    the lowest bound. With [`Settings::threads`] > 1 the helper threads dive too (see the
    ///    module docs of `bnb.rs`).
    ///    Every closed node (and every open one at a stop) is recorded as a region for the next
    ///    tick. A node is pruned when its bound ≥ incumbent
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
            // The last tick's binaries are numbered differently: no node of it lies in a region.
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
            // No region was searched: the next tick must not start from an empty partition.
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

    fn run(&mut self, candidates: &[&[f64]], deadline: Option<Instant>) -> Stop {
        let core = &self.core;
        let root = core.root();
        let t = self
            .shared
            .tree
            .get_mut()
            .unwrap_or_else(PoisonError::into_inner);
        // The root first: a stop among the candidates leaves it open (and recorded as the one
        // region of this search), not an empty, "complete" tree.
        if !t.search.reusing {
            t.push(root);
        }
        let w = &mut self.workers[0];
        let mut tried: heapless::Vec<Bits, MAX_TRIED_CANDIDATES> = heapless::Vec::new();
        for cand in candidates {
            if core.expired(deadline) {
                return Stop::Time;
            }
            if cand.len() != core.n {
                continue;
            }
            let mut node = root;
            let mut ok = true;
            for (k, &j) in core.binaries.iter().enumerate() {
                let v = cand[j] >= 0.5;
                if !cand[j].is_finite() || (node.fixed.get(k) && node.value.get(k) != v) {
                    ok = false;
                    break;
                }
                node.fixed.set(k, true);
                node.value.set(k, v);
            }
            if !ok || tried.contains(&node.value) {
                continue;
            }
            let _ = tried.push(node.value);
            if core.settings.propagation
                && w.prop.run(&mut node.fixed, &mut node.value) == Propagation::Infeasible
            {
                continue;
            }
            core.apply_node(w, &node.fixed, &node.value);
            w.ws_len = t.root_ws.len();
            w.ws[..w.ws_len].copy_from_slice(&t.root_ws);
            w.x.copy_from_slice(cand);
            t.seq = t.seq.wrapping_add(1);
            let qp = core.solve_node(w, &node, Warm::Root, t.search.incumbent, t.seq);
            w.counts.drain_into(&mut t.search.report);
            match qp {
                NodeQp::Solved(_) => {
                    let obj = core.round_into_work(w);
                    if core.offer_incumbent(t, w, obj) {
                        t.search.report.candidates_accepted += 1;
                    }
                }
                NodeQp::Interrupted => return Stop::Time,
                NodeQp::Failed => t.search.report.qp_failures += 1,
                // It cannot beat the incumbent.
                NodeQp::Infeasible | NodeQp::Cut(_) => {}
            }
        }

        // With helpers, the region holding the last candidate first: the calling thread's dense
        // solver holds that candidate's solution and continues from it, where a helper would
        // start from the region's hint (measured on the 460 benchmark ticks with 2 threads:
        // ticks of 7–12 nodes 1.23 → 0.92 ms; alone it costs the serial search 2.6 % more
        // active-set iterations, so the serial order is kept).
        if !self.helpers.is_empty() && t.search.reusing && w.last_fixed != Bits::ZERO {
            t.search.first_region = (0..core.prev_regions.len())
                .find(|&i| {
                    let r = core.prev_regions.get(i);
                    r.branched.agrees(&r.value, &w.last_fixed, &w.last_value)
                })
                .unwrap_or(NO_INDEX);
        }
        let shared = &self.shared;
        let (own, rest) = self.workers.split_first_mut().expect("one worker at least");
        if self.helpers.is_empty() {
            core.work(shared, own, deadline, Some(&[]));
        } else {
            let mut jobs: heapless::Vec<_, MAX_THREADS> = rest
                .iter_mut()
                .map(|w| move || core.work(shared, w, deadline, None))
                .collect();
            let leases: heapless::Vec<Lease<'_>, MAX_THREADS> = self
                .helpers
                .iter()
                .zip(jobs.iter_mut())
                // SAFETY: `leases` is dropped below (or while unwinding), never leaked.
                .map(|(h, job)| unsafe { h.lend(job) })
                .collect();
            core.work(shared, own, deadline, Some(&leases));
            // Waits until every helper is done with its job.
            drop(leases);
        }
        self.tree().search.stop
    }
}

impl Worker {
    fn new(
        problem: &Problem,
        binaries: &[usize],
        is_binary: &[bool],
        settings: &Settings,
        dual: Option<DualActiveSet>,
    ) -> Result<Self, SetupError> {
        let n = problem.n;
        Ok(Worker {
            qp: QpWorkspace::new(problem, is_binary)?,
            prop: Propagator::new(
                &problem.a,
                binaries,
                &problem.lower,
                &problem.upper,
                &problem.var_lower,
                &problem.var_upper,
                settings.propagation_passes,
            ),
            dual,
            x_from_dual: false,
            last_fixed: Bits::ZERO,
            last_value: Bits::ZERO,
            dual_seq: u32::MAX,
            seq: u32::MAX,
            helper: false,
            work_x: vec![0.0; n],
            hint_rows: Vec::with_capacity(n),
            hint_mus: Vec::with_capacity(n),
            region_x: vec![0.0; n],
            ws: vec![0; n],
            side: vec![0; n],
            mu: vec![0.0; n],
            ws_len: 0,
            x: vec![0.0; n],
            counts: Counts::default(),
        })
    }

    /// The minimiser of the last node QP.
    fn node_x(&self) -> &[f64] {
        match &self.dual {
            Some(d) if self.x_from_dual => d.x(),
            _ => self.qp.x(),
        }
    }
}

impl Core {
    fn root(&self) -> Node {
        Node {
            fixed: self.root_fixed,
            value: self.root_value,
            branched: Bits::ZERO,
            bound: f64::NEG_INFINITY,
            parent: u32::MAX,
            region: NO_REGION,
            seed: NO_SEED,
        }
    }

    /// Whether the deadline has passed or the search was cancelled.
    fn expired(&self, deadline: Option<Instant>) -> bool {
        self.cancel.is_cancelled() || deadline.is_some_and(|d| Instant::now() >= d)
    }

    /// One worker's search loop: take a node, evaluate it without the lock, settle it; until
    /// the tree is explored or the search stops. The calling thread's worker (`leases`: the
    /// helpers' jobs) waits when nothing can be taken while a helper is busy, and starts the
    /// helpers whenever it leaves a node to take; a helper's worker returns instead of waiting
    /// (so that a helper is woken only when there is work to share, and never has to be woken
    /// for the search to end).
    fn work(
        &self,
        shared: &Shared,
        w: &mut Worker,
        deadline: Option<Instant>,
        leases: Option<&[Lease<'_>]>,
    ) {
        let main = leases.is_some();
        let mut t = shared.lock();
        loop {
            match self.take(&mut t, w, deadline) {
                Take::Task(mut task) => {
                    t.search.busy += 1;
                    let spare =
                        !t.stack.is_empty() || t.search.regions_left(self.prev_regions.len());
                    if spare && t.search.waiting > 0 {
                        shared.idle.notify_one();
                    }
                    drop(t);
                    // Should `evaluate` panic, the guard ends the search (the other workers
                    // would otherwise wait for this one forever) and the panic goes on.
                    let guard = Busy(shared);
                    if let (true, Some(leases)) = (spare, leases) {
                        for lease in leases {
                            lease.start();
                        }
                    }
                    let outcome = self.evaluate(w, &mut task);
                    std::mem::forget(guard);
                    t = shared.lock();
                    t.search.busy -= 1;
                    self.settle(&mut t, w, &task, outcome);
                    if t.search.waiting > 0 {
                        shared.idle.notify_all();
                    }
                }
                Take::Wait if !main => return,
                Take::Wait => {
                    t.search.waiting += 1;
                    t = shared.idle.wait(t).unwrap_or_else(PoisonError::into_inner);
                    t.search.waiting -= 1;
                }
                Take::Done => {
                    if t.search.waiting > 0 {
                        shared.idle.notify_all();
                    }
                    return;
                }
            }
        }
    }

    /// Picks the next node for `w` and copies its warm start into it; closes the nodes that
    /// need no QP on the way (bound, conflicting region).
    ///
    /// Best-bound backtracking: once a dive has ended (no open node is a child of the node `w`
    /// solved last) and an incumbent exists, the next dive starts from the open node with the
    /// lowest bound (the most recent of equal ones) instead of the deepest open sibling.
    /// Depth-first search finds the incumbents from which the proof prunes late when the first
    /// dive ends far from the optimum (walk_forward tick 0, cold: incumbents 0.257, 0.209,
    /// 0.202, 0.173, the optimum 0.167 at node 122 of 148, from the second child of a depth-1
    /// node). Measured on the 460 benchmark ticks (one thread): cold 39.6 → 36.7 nodes and
    /// 615 k → 586 k active-set iterations per tick, warm 17.4 → 16.8 nodes and 12.1 → 11.6
    /// QPs; the largest trees: walk_forward tick 0 148 → 70 nodes, push_recovery tick 11
    /// 125 → 74 (cold).
    fn take(&self, t: &mut Tree, w: &mut Worker, deadline: Option<Instant>) -> Take {
        let nb = self.binaries.len();
        loop {
            if t.search.stop != Stop::None {
                return Take::Done;
            }
            let len = t.stack.len();
            let (node, slot) = if len > 0 {
                // Its own dive first: the children of the node it solved last.
                let own = (0..len).rev().find(|&i| t.stack[i].parent == w.seq);
                let i = match own {
                    Some(i) => i,
                    None => {
                        // A new dive from the open node with the lowest bound (the most recent
                        // of equal ones), while one more dive per busy worker fits in the stack
                        // (each keeps at most one open node per depth plus the two children
                        // just made); else depth-first, or wait for the busy ones.
                        let room = len + (t.search.busy + 1) * (nb + 2) <= t.cap;
                        if !room && t.search.busy > 0 {
                            return Take::Wait;
                        }
                        if t.search.incumbent.is_finite() && room {
                            let mut best = len - 1;
                            for i in (0..len - 1).rev() {
                                if t.stack[i].bound < t.stack[best].bound {
                                    best = i;
                                }
                            }
                            best
                        } else {
                            len - 1
                        }
                    }
                };
                Self::move_to_top(t, i, self.n);
                let node = t.stack.pop().expect("a node was found");
                (node, len - 1)
            } else if t.search.regions_left(self.prev_regions.len())
                && (t.search.busy == 0 || len + (t.search.busy + 1) * (nb + 2) <= t.cap)
            {
                let i = if t.search.first_region != NO_INDEX {
                    let i = std::mem::replace(&mut t.search.first_region, NO_INDEX);
                    t.search.skip_region = i;
                    i
                } else {
                    let i = t.search.cursor();
                    t.search.next_region = i + 1;
                    i
                };
                t.search.report.reused_leaves += 1;
                let r = *self.prev_regions.get(i);
                let mut node = Node {
                    branched: r.branched,
                    region: i as u32,
                    seed: NO_SEED,
                    ..self.root()
                };
                let mut conflict = false;
                for k in 0..nb {
                    if r.branched.get(k) {
                        if node.fixed.get(k) && node.value.get(k) != r.value.get(k) {
                            conflict = true;
                        }
                        node.fixed.set(k, true);
                        node.value.set(k, r.value.get(k));
                    }
                }
                if conflict {
                    // Empty under this tick's variable bounds.
                    t.search.report.propagated_prunes += 1;
                    self.close(t, w, &node, HintFrom::Region(i));
                    continue;
                }
                (node, NO_INDEX)
            } else if t.search.busy > 0 {
                return Take::Wait;
            } else {
                return Take::Done;
            };
            // A carried region without decisions is the whole problem: solved as the root (from
            // the last root's working set, which it then replaces).
            let is_root = if t.search.reusing {
                node.branched == Bits::ZERO
            } else {
                t.search.report.nodes == 0
            };
            // What this node can hand on as a hint without a QP of its own.
            let inherited = if node.region != NO_REGION {
                HintFrom::Region(node.region as usize)
            } else if slot != NO_INDEX && !is_root {
                let n = self.n;
                let len = t.ws_len[slot];
                w.ws_len = len;
                w.ws[..len].copy_from_slice(&t.ws_pool[slot * n..slot * n + len]);
                w.side[..len].copy_from_slice(&t.side_pool[slot * n..slot * n + len]);
                w.mu[..len].copy_from_slice(&t.mu_pool[slot * n..slot * n + len]);
                w.x.copy_from_slice(&t.x_pool[slot * n..(slot + 1) * n]);
                HintFrom::Taken
            } else {
                HintFrom::Nothing
            };
            if node.bound >= self.threshold(t.search.incumbent) {
                t.search.closed_bound = t.search.closed_bound.min(node.bound);
                self.close(t, w, &node, inherited);
                continue;
            }
            if t.search.report.nodes >= self.settings.max_nodes {
                self.hand_back(t, w, node, inherited);
                t.search.stop = Stop::Nodes;
                return Take::Done;
            }
            if self.expired(deadline) {
                self.hand_back(t, w, node, inherited);
                t.search.stop = Stop::Time;
                return Take::Done;
            }
            t.search.report.nodes += 1;
            t.search.report.helper_nodes += u32::from(w.helper);
            if is_root {
                w.ws_len = t.root_ws.len();
                w.ws[..w.ws_len].copy_from_slice(&t.root_ws);
                w.x.copy_from_slice(&t.root_x);
            }
            t.seq = t.seq.wrapping_add(1);
            return Take::Task(Task {
                node,
                region_node: node,
                inherited,
                is_root,
                incumbent: t.search.incumbent,
                seq: t.seq,
                save_root: false,
            });
        }
    }

    /// Moves the node at stack position `i` to the top, with the copy kept at its position; the
    /// others keep their order.
    fn move_to_top(t: &mut Tree, i: usize, n: usize) {
        let top = t.stack.len() - 1;
        if i == top {
            return;
        }
        let node = t.stack.remove(i);
        t.stack.push(node);
        let range = i * n..(top + 1) * n;
        t.x_pool[range.clone()].rotate_left(n);
        t.ws_pool[range.clone()].rotate_left(n);
        t.side_pool[range.clone()].rotate_left(n);
        t.mu_pool[range].rotate_left(n);
        t.ws_len[i..=top].rotate_left(1);
    }

    /// Puts a node taken but not explored back when the search stops: a region of the previous
    /// tick is recorded as an open region of this search (its bound unknown), any other node
    /// goes back on the stack with the warm start taken with it.
    fn hand_back(&self, t: &mut Tree, w: &Worker, node: Node, taken: HintFrom) {
        if node.region != NO_REGION {
            t.search.report.reused_leaves -= 1;
            t.search.region_handed_back = true;
            t.regions
                .push_from(&self.prev_regions, node.region as usize);
            return;
        }
        let i = t.stack.len();
        if i < t.cap {
            let n = self.n;
            let len = if taken == HintFrom::Taken {
                w.ws_len
            } else {
                0
            };
            t.ws_pool[i * n..i * n + len].copy_from_slice(&w.ws[..len]);
            t.side_pool[i * n..i * n + len].copy_from_slice(&w.side[..len]);
            t.mu_pool[i * n..i * n + len].copy_from_slice(&w.mu[..len]);
            t.ws_len[i] = len;
            t.x_pool[i * n..(i + 1) * n].copy_from_slice(&w.x);
        }
        if !t.push(node) {
            t.search.uncertain = true;
            t.regions.lose();
        }
    }

    /// Propagation, objective floor, the carried region's bound and the node QP (without the
    /// lock; `task.incumbent` is the incumbent when the node was taken).
    fn evaluate(&self, w: &mut Worker, task: &mut Task) -> Outcome {
        #[cfg(test)]
        if w.helper && self.panic_in_helper.swap(false, Ordering::Relaxed) {
            panic!("injected helper panic (expected in this test)");
        }
        let inherited = task.inherited;
        let threshold = self.threshold(task.incumbent);
        let node = &mut task.node;
        let close = |bound, from, as_taken| Outcome::Close {
            bound,
            from,
            as_taken,
            uncertain: false,
        };
        if self.settings.propagation
            && match node.seed {
                NO_SEED => w.prop.run(&mut node.fixed, &mut node.value),
                k => w
                    .prop
                    .run_after(usize::from(k), &mut node.fixed, &mut node.value),
            } == Propagation::Infeasible
        {
            w.counts.propagated_prunes += 1;
            return close(None, inherited, false);
        }
        if self.settings.propagation {
            w.counts.indifferent_fixings +=
                w.prop
                    .fix_indifferent(&self.indifferent, &mut node.fixed, &mut node.value);
        }
        let floor = self.node_floor(&node.fixed, &node.value);
        if floor >= threshold {
            w.counts.floor_prunes += 1;
            return close(Some(floor), inherited, false);
        }
        self.apply_node(w, &node.fixed, &node.value);
        // A region of the previous tick: the Lagrangian bound of its carried multipliers on
        // this tick's data first (no QP).
        let mut warm = match inherited {
            _ if task.is_root => Warm::Root,
            HintFrom::Region(i) => {
                // Without a hint: from the solver's state, or an empty working set.
                w.hint_rows.clear();
                w.hint_mus.clear();
                Warm::Region(i)
            }
            HintFrom::Taken => Warm::Taken,
            _ => Warm::Root,
        };
        if let (HintFrom::Region(i), Some(d), NodeSolver::DualActiveSet) =
            (inherited, &mut w.dual, self.settings.node_solver)
        {
            if let Some(h) = self.prev_regions.hint(i) {
                w.hint_rows.clear();
                w.hint_rows.extend(h.rows.iter().map(|&r| r as usize));
                w.hint_mus.clear();
                w.hint_mus.extend(h.mus.iter().map(|&m| f64::from(m)));
                let lb = d.lagrangian_bound(&self.zero_x, &w.hint_rows, &w.hint_mus) + self.r;
                if lb >= threshold {
                    w.counts.reuse_prunes += 1;
                    return close(Some(lb), inherited, true);
                }
                node.bound = node.bound.max(lb);
                if !task.is_root {
                    warm = Warm::Region(i);
                }
            }
        }
        let node = *node;
        let qp = self.solve_node(w, &node, warm, task.incumbent, task.seq);
        task.save_root =
            task.is_root && w.x_from_dual && matches!(qp, NodeQp::Solved(_)) && w.dual.is_some();
        // Another worker may have found a better incumbent during the QP (the dense solver's
        // stops used it already).
        let threshold = self.live_threshold(task.incumbent);
        match qp {
            NodeQp::Infeasible => close(None, HintFrom::Nothing, false),
            // The working set and multipliers that gave the bound are the hint (measured:
            // the region's carried hint instead gives more QPs on the next ticks).
            NodeQp::Cut(qp_bound) => close(
                Some(node.bound.max(qp_bound + self.r)),
                HintFrom::Solved,
                false,
            ),
            NodeQp::Interrupted => Outcome::Interrupted,
            NodeQp::Solved(qp_bound) => {
                let bound = node.bound.max(qp_bound + self.r);
                if bound >= threshold {
                    return close(Some(bound), HintFrom::Solved, false);
                }
                if let Some((k, one_first)) = self.fractional(w, &node.fixed) {
                    return Outcome::Branch {
                        k,
                        one_first,
                        bound,
                    };
                }
                // Integral relaxation: the rounded minimiser solves this subtree — if the node
                // QP was solved exactly. The dense solver's proximal iterations may stop short
                // of the optimum; then clarabel solves the node again, exactly.
                let objective = self.round_into_work(w);
                if !(w.x_from_dual && objective - bound > self.gap_tolerance(objective)) {
                    return Outcome::Leaf {
                        bound,
                        objective,
                        from: HintFrom::Solved,
                        uncertain: false,
                    };
                }
                w.counts.inexact_leaves += 1;
                match self.clarabel_node(w) {
                    NodeQp::Solved(qp_bound) => {
                        let exact = bound.max(qp_bound + self.r);
                        if exact >= threshold {
                            return close(Some(exact), HintFrom::Nothing, false);
                        }
                        match self.fractional(w, &node.fixed) {
                            Some((k, one_first)) => Outcome::Branch {
                                k,
                                one_first,
                                bound: exact,
                            },
                            None => Outcome::Leaf {
                                bound: exact,
                                objective: self.round_into_work(w),
                                from: HintFrom::Nothing,
                                uncertain: false,
                            },
                        }
                    }
                    NodeQp::Interrupted => Outcome::Interrupted,
                    // The dense solver found a feasible point, so this is numerical trouble:
                    // keep the valid bound and the dense point (in `work_x`), lose the proof
                    // (clarabel never cuts a solve short).
                    NodeQp::Infeasible | NodeQp::Failed | NodeQp::Cut(_) => {
                        w.counts.qp_failures += 1;
                        Outcome::Leaf {
                            bound,
                            objective,
                            from: HintFrom::Nothing,
                            uncertain: true,
                        }
                    }
                }
            }
            NodeQp::Failed => {
                w.counts.qp_failures += 1;
                if task.is_root {
                    return Outcome::RootFailure;
                }
                // The first free binary, those of `branch_last` after all others.
                let first_free = (0..self.binaries.len())
                    .find(|&k| !node.fixed.get(k) && !self.branch_last.get(k))
                    .or_else(|| (0..self.binaries.len()).find(|&k| !node.fixed.get(k)));
                match first_free {
                    Some(k) => {
                        let x = w.node_x()[self.binaries[k]];
                        Outcome::Branch {
                            k,
                            one_first: x.is_finite() && x >= 0.5,
                            bound: node.bound,
                        }
                    }
                    None => Outcome::Close {
                        bound: Some(node.bound),
                        from: HintFrom::Nothing,
                        as_taken: false,
                        uncertain: true,
                    },
                }
            }
        }
    }

    /// Applies an evaluated node's outcome to the tree (under the lock).
    fn settle(&self, t: &mut Tree, w: &mut Worker, task: &Task, outcome: Outcome) {
        w.counts.drain_into(&mut t.search.report);
        if task.save_root {
            if let Some(d) = &w.dual {
                t.root_ws.clear();
                t.root_ws.extend_from_slice(d.working_set());
                t.root_x.copy_from_slice(d.x());
            }
        }
        let node = &task.node;
        match outcome {
            Outcome::Close {
                bound,
                from,
                as_taken,
                uncertain,
            } => {
                if let Some(b) = bound {
                    t.search.closed_bound = t.search.closed_bound.min(b);
                }
                t.search.uncertain |= uncertain;
                let closed = if as_taken { &task.region_node } else { node };
                self.close(t, w, closed, from);
            }
            Outcome::Branch {
                k,
                one_first,
                bound,
            } => {
                // Another worker's incumbent may prune it now.
                if t.search.incumbent < task.incumbent
                    && bound >= self.threshold(t.search.incumbent)
                {
                    t.search.closed_bound = t.search.closed_bound.min(bound);
                    self.close(t, w, node, HintFrom::Solved);
                } else {
                    self.branch(t, w, node, k, one_first, bound, task.seq);
                }
            }
            Outcome::Leaf {
                bound,
                objective,
                from,
                uncertain,
            } => {
                t.search.uncertain |= uncertain;
                t.search.closed_bound = t.search.closed_bound.min(bound);
                self.offer_incumbent(t, w, objective);
                self.close(t, w, node, from);
            }
            Outcome::Interrupted => {
                self.hand_back(t, w, task.region_node, task.inherited);
                // (Another worker may have stopped the search first, at the node limit.)
                if t.search.stop == Stop::None {
                    t.search.stop = Stop::Time;
                }
            }
            Outcome::RootFailure => {
                t.search.uncertain = true;
                t.search.closed_bound = t.search.closed_bound.min(node.bound);
                self.close(t, w, node, HintFrom::Nothing);
                t.search.stop = Stop::RootFailure;
            }
        }
    }

    /// Records `node` as a closed (or open, at a stop) region of this search, with its hint and
    /// centre.
    fn close(&self, t: &mut Tree, w: &Worker, node: &Node, from: HintFrom) {
        let centre_vars = &self.centre_vars[..];
        match from {
            HintFrom::Region(i) => {
                // Same origin: the region's own branching decisions are unchanged.
                t.regions.push_from(&self.prev_regions, i);
            }
            HintFrom::Taken => t.regions.push(
                node.branched,
                node.value,
                Some((&w.ws[..w.ws_len], &w.mu[..w.ws_len])),
                Some((centre_vars, &w.x)),
            ),
            HintFrom::Solved => match &w.dual {
                Some(d) if w.x_from_dual => {
                    let (_, mus) = d.working_state();
                    t.regions.push(
                        node.branched,
                        node.value,
                        Some((d.working_set(), mus)),
                        Some((centre_vars, d.x())),
                    );
                }
                _ => t.regions.push(node.branched, node.value, None, None),
            },
            HintFrom::Nothing => t.regions.push(node.branched, node.value, None, None),
        }
    }

    /// The objective floor of a node (see [`BranchAndBound::update_objective_floor`]).
    fn node_floor(&self, fixed: &Bits, value: &Bits) -> f64 {
        if self.floor == f64::NEG_INFINITY {
            return f64::NEG_INFINITY;
        }
        let mut lb = self.floor;
        for (k, &j) in self.binaries.iter().enumerate() {
            let c = self.q[j];
            if fixed.get(k) {
                if value.get(k) {
                    lb += c;
                }
            } else {
                lb += c.min(0.0);
            }
        }
        lb
    }

    /// Sends the node's binary bounds to the worker's QP solvers (for clarabel a partial `b`
    /// update of the changed entries).
    fn apply_node(&self, w: &mut Worker, fixed: &Bits, value: &Bits) {
        for (k, &j) in self.binaries.iter().enumerate() {
            let (lo, hi) = if fixed.get(k) {
                let v = if value.get(k) { 1.0 } else { 0.0 };
                (v, v)
            } else {
                (0.0, 1.0)
            };
            w.qp.set_var_rows(j, lo, hi);
            if let Some(d) = &mut w.dual {
                d.set_var_bounds(j, lo, hi);
            }
        }
        w.qp.flush();
    }

    /// Solves the relaxation of `node` (its binaries already applied) on worker `w`, as node
    /// solve number `seq`: the dense dual active-set solver first, warm-started as `warm` says
    /// (the parent's working set taken with the node, or the parent itself when the solver
    /// still holds it; the last root's working set for the root and the candidates, these
    /// centred at themselves; a carried region starts from its hint, and continues from the
    /// solver's state instead, when that is valid, without a hint or when the node solved last
    /// lies in the region), clarabel when the dense solver is off or fails, or when a cut bound
    /// falls short of the threshold by rounding.
    fn solve_node(
        &self,
        w: &mut Worker,
        node: &Node,
        warm: Warm,
        incumbent: f64,
        seq: u32,
    ) -> NodeQp {
        w.seq = seq;
        // The dense solver's early stop compares bounds without the constant `r`.
        let threshold = self.threshold(incumbent) - self.r;
        // A bound tighter than a small part of the gap tolerance changes nothing.
        let reference = if incumbent.is_finite() {
            incumbent
        } else {
            0.0
        };
        let slack_tol = SLACK_FRACTION * self.gap_tolerance(reference);
        if self.settings.node_solver == NodeSolver::DualActiveSet {
            if let Some(d) = &mut w.dual {
                // A region of the previous tick starts from its own hint, the working set and
                // multipliers it closed with. It continues from the state the solver holds
                // instead (when valid) if it has no hint, or if the node solved last lies in
                // the region (its binaries agree with the region's decisions: typically the
                // candidate, the shifted previous solution, solved just before). Measured on
                // the 460 benchmark ticks, warm, once the solves were cut short at the
                // threshold: continuing from the neighbour whenever possible, 346 k
                // active-set iterations (65 per region QP on walk_forward), 17.6 nodes and 12.5
                // QPs per tick; from the hint, 263 k (44), 17.4 and 12.1 (before that cut the
                // hint gave fewer iterations per region QP but larger trees); continuing also
                // when the last node lies in the region, 250 k (push_forward_020N: 49 → 33 per
                // QP).
                let continues = match warm {
                    Warm::Taken => node.parent == w.dual_seq,
                    Warm::Region(_) => {
                        w.dual_seq != u32::MAX
                            && (w.hint_rows.is_empty()
                                || node
                                    .branched
                                    .agrees(&node.value, &w.last_fixed, &w.last_value))
                    }
                    Warm::Root => false,
                };
                let x0: &[f64] = match warm {
                    _ if continues => &[],
                    Warm::Taken => {
                        let len = w.ws_len;
                        d.load_working_set(&w.ws[..len], &w.side[..len], &w.mu[..len]);
                        &w.x
                    }
                    // `hint_*` hold the region's hint (converted when its bound was taken).
                    // Centred at the region's carried centre on the variables without a box,
                    // at the origin elsewhere. Measured on the 460 benchmark ticks, warm:
                    // 250 k active-set iterations centred at the origin, 240 k at the region's
                    // whole carried point (but 19.4 instead of 16.8 nodes: iterates centred
                    // near the minimiser stop fractional more often), 260 k at the
                    // incumbent's values on the variables without a box, 210 k at the
                    // region's own (and 16.5 nodes). Before the cut, measured on walk_forward:
                    // 48 nodes per tick at the origin, 56 at the last root's minimiser.
                    Warm::Region(i) => {
                        d.load_working_set_by_sign(&w.hint_rows, &w.hint_mus);
                        match self.prev_regions.centre(i) {
                            Some(c) => {
                                w.region_x.fill(0.0);
                                for (&j, &v) in self.centre_vars.iter().zip(c) {
                                    w.region_x[j] = f64::from(v);
                                }
                                &w.region_x
                            }
                            None => &self.zero_x,
                        }
                    }
                    Warm::Root => {
                        d.load_working_set(&w.ws[..w.ws_len], &[], &[]);
                        &w.x
                    }
                };
                // Continuing from the parent: the proximal centre is the parent's minimiser,
                // which the solver holds.
                d.set_slack_tolerance(slack_tol);
                if continues {
                    w.work_x.copy_from_slice(d.x());
                } else {
                    w.work_x.copy_from_slice(x0);
                }
                let warm = !d.working_set().is_empty();
                let mut r = d.solve(&w.work_x, threshold, self.settings.int_tol);
                w.counts.qp_solves += 1;
                w.counts.qp_iterations += r.iterations;
                w.counts.prox_iterations += r.outer;
                // A warm working set can hold rows that are dependent in all but rounding, which
                // makes the solver give up or "prove" infeasibility; from an empty working set
                // it usually solves the node (measured: nearly every such report was false).
                if warm && matches!(r.status, DualStatus::Infeasible | DualStatus::Failed) {
                    d.clear_working_set();
                    r = d.solve(&w.work_x, threshold, self.settings.int_tol);
                    w.counts.qp_solves += 1;
                    w.counts.dual_retries += 1;
                    w.counts.qp_iterations += r.iterations;
                    w.counts.prox_iterations += r.outer;
                }
                w.dual_seq = seq;
                w.last_fixed = node.fixed;
                w.last_value = node.value;
                match r.status {
                    DualStatus::Solved => {
                        w.x_from_dual = true;
                        // The cut compared its bound without `r`: added back, it can fall short of
                        // the threshold by rounding, and then clarabel decides the node.
                        if r.cut && r.bound + self.r >= self.live_threshold(incumbent) {
                            w.counts.dual_cuts += 1;
                            return NodeQp::Cut(r.bound);
                        }
                        if !r.cut {
                            return NodeQp::Solved(r.bound);
                        }
                        w.dual_seq = u32::MAX;
                    }
                    // Not trusted as a proof: on ill-conditioned working sets the exchange
                    // test meets "certificates" that are rounding (measured: all of them on
                    // some walking ticks). clarabel decides.
                    DualStatus::Infeasible => {
                        w.counts.dual_infeasible += 1;
                        w.dual_seq = u32::MAX;
                    }
                    DualStatus::Failed => {
                        w.counts.dual_failures += 1;
                        w.dual_seq = u32::MAX;
                    }
                    DualStatus::Interrupted => {
                        w.dual_seq = u32::MAX;
                        return NodeQp::Interrupted;
                    }
                }
            }
        }
        self.clarabel_node(w)
    }

    /// Solves the worker's current node relaxation (binaries already applied) with clarabel.
    fn clarabel_node(&self, w: &mut Worker) -> NodeQp {
        w.x_from_dual = false;
        let r = w.qp.solve();
        w.counts.qp_solves += 1;
        w.counts.clarabel_solves += 1;
        w.counts.qp_iterations += r.iterations;
        match r.status {
            QpStatus::Solved => NodeQp::Solved(r.bound),
            QpStatus::Infeasible => NodeQp::Infeasible,
            QpStatus::Interrupted => NodeQp::Interrupted,
            QpStatus::Failed(_) => NodeQp::Failed,
        }
    }

    fn objective(&self, x: &[f64]) -> f64 {
        let mut v = self.r;
        for j in 0..self.n {
            for k in self.p.colptr[j]..self.p.colptr[j + 1] {
                let i = self.p.rowval[k];
                let p = self.p.nzval[k];
                v += if i == j {
                    0.5 * p * x[i] * x[i]
                } else {
                    p * x[i] * x[j]
                };
            }
            v += self.q[j] * x[j];
        }
        v
    }

    /// Copies the worker's QP solution with rounded binaries into its `work_x`; returns its
    /// objective.
    fn round_into_work(&self, w: &mut Worker) -> f64 {
        let x = match &w.dual {
            Some(d) if w.x_from_dual => d.x(),
            _ => w.qp.x(),
        };
        w.work_x.copy_from_slice(x);
        for &j in &self.binaries {
            w.work_x[j] = if w.work_x[j] >= 0.5 { 1.0 } else { 0.0 };
        }
        self.objective(&w.work_x)
    }

    /// Offers the worker's `work_x` (objective `obj`) as incumbent; true if accepted.
    fn offer_incumbent(&self, t: &mut Tree, w: &Worker, obj: f64) -> bool {
        if obj < t.search.incumbent {
            t.search.incumbent = obj;
            self.live_incumbent.store(obj.to_bits(), Ordering::Relaxed);
            self.live
                .store((self.threshold(obj) - self.r).to_bits(), Ordering::Relaxed);
            t.best_x.copy_from_slice(&w.work_x);
            true
        } else {
            false
        }
    }

    /// The gap allowed at objective value `v`: max(abs_gap, rel_gap · |v|).
    fn gap_tolerance(&self, v: f64) -> f64 {
        self.settings.abs_gap.max(self.settings.rel_gap * v.abs())
    }

    /// The pruning threshold of the better of `incumbent` (a worker's snapshot) and the current
    /// one, which another worker may have improved since.
    fn live_threshold(&self, incumbent: f64) -> f64 {
        let live = f64::from_bits(self.live_incumbent.load(Ordering::Relaxed));
        self.threshold(incumbent.min(live))
    }

    fn threshold(&self, incumbent: f64) -> f64 {
        if incumbent.is_finite() {
            incumbent
                - self
                    .settings
                    .abs_gap
                    .max(self.settings.rel_gap * incumbent.abs())
        } else {
            f64::INFINITY
        }
    }

    /// The first free binary whose relaxed value (the worker's last QP) is farther than
    /// `int_tol` from 0 and 1 (lowest index first: the model orders binaries by time; a
    /// tie-break is not needed because the first one wins), those of `branch_last` after all
    /// others, with whether the child `= 1` is nearer.
    fn fractional(&self, w: &Worker, fixed: &Bits) -> Option<(usize, bool)> {
        let x = w.node_x();
        // The binaries of `branch_last` only when every other one is integral.
        for last in [false, true] {
            for (k, &j) in self.binaries.iter().enumerate() {
                if fixed.get(k) || self.branch_last.get(k) != last {
                    continue;
                }
                let v = x[j];
                if !v.is_finite() {
                    return Some((k, false));
                }
                if (v - v.round()).abs() > self.settings.int_tol {
                    return Some((k, v >= 0.5));
                }
            }
        }
        None
    }

    /// Pushes the two children of `node` (solved as number `seq` by `w`) on binary `k`, the
    /// nearer one last (explored first), each with a copy of `w`'s working set and minimiser.
    #[allow(clippy::too_many_arguments)]
    fn branch(
        &self,
        t: &mut Tree,
        w: &Worker,
        node: &Node,
        k: usize,
        one_first: bool,
        bound: f64,
        seq: u32,
    ) {
        for v in [!one_first, one_first] {
            let mut child = *node;
            child.fixed.set(k, true);
            child.value.set(k, v);
            child.branched.set(k, true);
            child.bound = bound;
            child.parent = seq;
            child.region = NO_REGION;
            // The node was propagated just before its QP (nothing propagates in between).
            child.seed = if self.settings.propagation && w.prop.complete() && k < NO_SEED as usize {
                k as u16
            } else {
                NO_SEED
            };
            let i = t.stack.len();
            if i < t.cap {
                let n = self.n;
                t.x_pool[i * n..(i + 1) * n].copy_from_slice(w.node_x());
                let len = match &w.dual {
                    Some(d) if w.x_from_dual => {
                        let ws = d.working_set();
                        let (sides, mus) = d.working_state();
                        t.ws_pool[i * n..i * n + ws.len()].copy_from_slice(ws);
                        t.side_pool[i * n..i * n + ws.len()].copy_from_slice(sides);
                        t.mu_pool[i * n..i * n + ws.len()].copy_from_slice(mus);
                        ws.len()
                    }
                    _ => 0,
                };
                t.ws_len[i] = len;
            }
            if !t.push(child) {
                // Cannot happen (see `Tree::cap`: `take` keeps room for one dive per busy
                // worker); stay correct if it does.
                t.search.uncertain = true;
                t.regions.lose();
                t.search.closed_bound = t.search.closed_bound.min(bound);
            }
        }
    }

    /// After a stop: the open nodes and the regions of the previous tick not taken yet are
    /// regions of this search too (open ones).
    fn close_open(&self, t: &mut Tree) {
        for i in 0..t.stack.len() {
            let node = t.stack[i];
            let len = t.ws_len[i];
            let n = self.n;
            t.regions.push(
                node.branched,
                node.value,
                Some((
                    &t.ws_pool[i * n..i * n + len],
                    &t.mu_pool[i * n..i * n + len],
                )),
                Some((&self.centre_vars, &t.x_pool[i * n..(i + 1) * n])),
            );
        }
        if t.search.reusing {
            let first = t.search.first_region;
            if first != NO_INDEX {
                t.regions.push_from(&self.prev_regions, first);
            }
            for i in t.search.next_region..self.prev_regions.len() {
                if i != t.search.skip_region && i != first {
                    t.regions.push_from(&self.prev_regions, i);
                }
            }
        }
    }

    fn finish(&self, t: &mut Tree, stop: Stop, start: Instant) -> Report {
        let s = &mut t.search;
        let mut open = t
            .stack
            .iter()
            .fold(f64::INFINITY, |acc, node| acc.min(node.bound));
        if s.region_handed_back || s.regions_left(self.prev_regions.len()) {
            // Regions of the previous tick not looked at: nothing is known about them.
            open = f64::NEG_INFINITY;
        }
        t.stack.clear();
        let has_inc = s.incumbent.is_finite();
        let bound = s.incumbent.min(s.closed_bound).min(open);
        let tol = self
            .settings
            .abs_gap
            .max(self.settings.rel_gap * s.incumbent.abs());
        let certified = has_inc && !s.uncertain && s.incumbent - bound <= tol;
        let status = match stop {
            Stop::None => match (has_inc, s.uncertain) {
                (true, false) if certified => Status::Optimal,
                (true, false) => Status::Feasible,
                (true, true) => Status::Feasible,
                (false, false) => Status::Infeasible,
                (false, true) => Status::Error,
            },
            Stop::Time | Stop::Nodes if certified => Status::Optimal,
            _ if has_inc => Status::Feasible,
            Stop::Time => Status::TimeLimit,
            Stop::Nodes => Status::NodeLimit,
            Stop::RootFailure | Stop::Failed => Status::Error,
        };
        let r = &mut s.report;
        r.status = status;
        r.objective = s.incumbent;
        r.bound = if status == Status::Optimal {
            bound.min(s.incumbent)
        } else {
            bound
        };
        r.gap = if has_inc {
            ((s.incumbent - r.bound) / s.incumbent.abs().max(GAP_EPS)).max(0.0)
        } else {
            f64::INFINITY
        };
        r.solve_time = start.elapsed();
        *r
    }
}

fn finiteness(field: &'static str, index: usize, was: bool, v: f64) -> Result<(), UpdateError> {
    if was == v.is_finite() {
        Ok(())
    } else {
        Err(UpdateError::FinitenessChanged {
            field,
            index,
            was_finite: was,
        })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::ProblemError;

    const INF: f64 = f64::INFINITY;

    /// min Σ (x_i − t_i)² over binaries x_0..x_{nb−1} plus one continuous y with (y − 1)²,
    /// s.t. Σ x ≤ k and x_0 + y ≤ 1.5 (row 1) and the equality x_1 − x_2 = 0 (row 2, if nb ≥ 3).
    fn toy(targets: &[f64], k: f64) -> Problem {
        let nb = targets.len();
        let n = nb + 1;
        let y = nb;
        let diag: Vec<usize> = (0..n).collect();
        let p =
            SparseMatrix::upper_triangular_from_triplets(n, &diag, &diag, &vec![2.0; n]).unwrap();
        let mut q: Vec<f64> = targets.iter().map(|t| -2.0 * t).collect();
        q.push(-2.0);
        let r = targets.iter().map(|t| t * t).sum::<f64>() + 1.0;
        let (mut ri, mut ci, mut vi) = (vec![], vec![], vec![]);
        for j in 0..nb {
            ri.push(0);
            ci.push(j);
            vi.push(1.0);
        }
        ri.extend([1, 1]);
        ci.extend([0, y]);
        vi.extend([1.0, 1.0]);
        let mut lower = vec![-INF, -INF];
        let mut upper = vec![k, 1.5];
        if nb >= 3 {
            ri.extend([2, 2]);
            ci.extend([1, 2]);
            vi.extend([1.0, -1.0]);
            lower.push(0.0);
            upper.push(0.0);
        }
        let m = lower.len();
        let mut var_lower = vec![0.0; n];
        let mut var_upper = vec![1.0; n];
        var_lower[y] = -10.0;
        var_upper[y] = 10.0;
        Problem {
            n,
            p,
            q,
            r,
            a: SparseMatrix::from_triplets(m, n, &ri, &ci, &vi).unwrap(),
            lower,
            upper,
            var_lower,
            var_upper,
            binary: (0..nb).collect(),
        }
    }

    /// Shift of the 5-binary toy: binary 0 leaves, binaries 1.. move down, `y` stays.
    fn toy_shift(p: &Problem) -> Shift {
        let nb = p.binary.len();
        let mut var: Vec<usize> = (0..p.n).map(|j| j.wrapping_sub(1)).collect();
        var[0] = Shift::NONE;
        var[nb] = nb;
        // Row 0 (the sum of the binaries) stays; rows 1 and 2 involve the leaving binary.
        let mut row = vec![Shift::NONE; p.m()];
        row[0] = 0;
        Shift {
            var,
            row,
            dropped: 1,
        }
    }

    #[test]
    fn tick_shifts_are_checked() {
        let p = toy(&[0.9, 0.2, 0.7, 0.4, 0.6], 3.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        // Nothing solved yet: no tree to carry.
        assert!(!bnb.shift_tree());
        let good = toy_shift(&p);
        // Each broken map, with the length field it is refused for (None: `Shift`).
        type Breaking = fn(&mut Shift);
        let broken: [(Breaking, Option<&str>); 8] = [
            (
                |t| {
                    t.var.pop();
                },
                Some("shift.var"),
            ),
            (|t| t.row.push(0), Some("shift.row")),
            (|t| t.row[1] = 0, None),
            (|t| t.row[1] = 7, None),
            (|t| t.var[0] = 0, None),
            (|t| t.var.swap(4, 5), None),
            (|t| t.dropped = 2, None),
            (|t| t.var[1] = 99, None),
        ];
        for (k, (breaking, length_field)) in broken.into_iter().enumerate() {
            let mut bad = good.clone();
            breaking(&mut bad);
            let refused = bnb.set_shift(bad);
            let ok = match (length_field, &refused) {
                (Some(f), Err(UpdateError::LengthMismatch { field, .. })) => f == *field,
                (None, Err(UpdateError::Shift(_))) => true,
                _ => false,
            };
            assert!(ok, "case {k}: {refused:?}");
        }
        bnb.set_shift(good).unwrap();
        // A solve that found nothing (infeasible) leaves no tree either.
        let mut infeasible = toy(&[0.9, 0.2, 0.7, 0.4, 0.6], 3.0);
        infeasible.lower[0] = 6.0;
        infeasible.upper[0] = 6.0;
        let mut b = BranchAndBound::new(&infeasible, Settings::default()).unwrap();
        b.set_shift(toy_shift(&infeasible)).unwrap();
        assert_eq!(b.solve(&[], None).status, Status::Infeasible);
        assert!(!b.shift_tree());
    }

    /// Every assignment of the `nb` binaries lies in exactly one region of `r`.
    fn assert_partition(r: &Regions, nb: usize, what: &str) {
        for point in 0..1u32 << nb {
            let inside = (0..r.len())
                .filter(|&i| {
                    let g = r.get(i);
                    (0..nb).all(|k| !g.branched.get(k) || g.value.get(k) == (point >> k & 1 == 1))
                })
                .count();
            assert_eq!(inside, 1, "{what}: point {point:b} in {inside} regions");
        }
    }

    /// Starting from the carried regions solves the *new* data exactly, whatever it is: the
    /// regions partition the binaries (here the costs, a row bound and a binary's bounds change
    /// between the ticks), also when the search that recorded them stopped early (a node limit,
    /// a time limit during the candidates).
    #[test]
    fn a_carried_tree_solves_the_new_tick_exactly() {
        // A preview sliding along a sequence of targets, as the controller's does.
        let targets = [0.9, 0.2, 0.7, 0.4, 0.6, 0.3, 0.8, 0.45, 0.55, 0.1];
        let ticks: Vec<&[f64]> = (0..5).map(|t| &targets[t..t + 5]).collect();
        let (mut reused, mut prunes) = (0, 0);
        for k in [1.5, 2.5, 3.0] {
            for (node_solver, threads) in [
                (NodeSolver::DualActiveSet, 1),
                (NodeSolver::Clarabel, 1),
                (NodeSolver::DualActiveSet, 2),
            ] {
                // How the first tick ends: node limits (open nodes are regions too), a time limit
                // that expires before the first candidate, or a full search.
                for first in [Some(1), Some(3), None, Some(100)] {
                    let settings = Settings::default()
                        .node_solver(node_solver)
                        .threads(threads);
                    let p0 = toy(ticks[0], k);
                    let first_settings = match first {
                        Some(limit) => settings.max_nodes(limit),
                        None => settings.time_limit(Some(Duration::ZERO)),
                    };
                    let mut bnb = BranchAndBound::new(&p0, first_settings).unwrap();
                    bnb.set_shift(toy_shift(&p0)).unwrap();
                    let zeros = vec![0.0; p0.n];
                    let r0 = bnb.solve(&[&zeros], None);
                    assert_partition(&bnb.tree().regions, 5, "first tick");
                    bnb.set_settings(settings).unwrap();
                    if !r0.status.has_solution() {
                        // Nothing to carry over without an incumbent.
                        assert!(!bnb.shift_tree());
                        continue;
                    }
                    for (tick, t) in ticks[1..].iter().enumerate() {
                        let mut p = toy(t, k);
                        // The row bound moves; on one tick binary 3 is fixed to 1 by its
                        // bounds (which some carried regions contradict).
                        p.upper[0] = k + 0.5 * (tick % 2) as f64;
                        if tick == 2 {
                            p.var_lower[3] = 1.0;
                        }
                        bnb.update_q(&p.q).unwrap();
                        bnb.update_r(p.r).unwrap();
                        bnb.update_row_bounds(&p.lower, &p.upper).unwrap();
                        bnb.update_var_bounds(&p.var_lower, &p.var_upper).unwrap();
                        assert!(bnb.shift_tree());
                        assert_partition(&bnb.core.prev_regions, 5, "shifted");
                        let r = bnb.solve(&[], None);
                        assert_partition(&bnb.tree().regions, 5, "reused tick");
                        reused += r.reused_leaves;
                        prunes += r.reuse_prunes;
                        let fresh = BranchAndBound::new(&p, settings).unwrap().solve(&[], None);
                        assert_eq!(r.status, Status::Optimal, "{node_solver:?} {threads} {r:?}");
                        assert!(
                            (r.objective - fresh.objective).abs() < 1e-6,
                            "{node_solver:?} {threads} k {k}: {} vs {}",
                            r.objective,
                            fresh.objective
                        );
                        assert!(r.bound <= fresh.objective + 1e-6);
                    }
                }
            }
        }
        // (The toy's cost is curved in the binaries, which the Lagrangian bound's box step
        // ignores: its carried bounds close nothing here. `tests/tests/node_solvers.rs` checks
        // that they do on the walking MIQP, whose binaries are linear.)
        assert!(reused > 0, "{reused} regions reused, {prunes} closed");
    }

    /// Which open node `Core::take` hands a worker: its own dive's (the children of the node it
    /// solved last, wherever they are in the stack), else the lowest bound while another dive
    /// fits, else the top; the node's copy goes with it and the others keep their order.
    #[test]
    fn a_worker_takes_its_own_child_else_the_lowest_open_node_with_its_copy() {
        let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        let n = bnb.n();
        let nb = bnb.core.binaries.len();
        let BranchAndBound {
            core,
            workers,
            shared,
            ..
        } = &mut bnb;
        let t = shared.tree.get_mut().unwrap();
        let w = &mut workers[0];
        let fill = |t: &mut Tree, bounds: &[f64]| {
            t.stack.clear();
            t.search = Search::new(false);
            t.search.incumbent = 100.0;
            // Not the first node (the root).
            t.search.report.nodes = 1;
            for (i, &b) in bounds.iter().enumerate() {
                let node = Node {
                    fixed: Bits::ZERO,
                    value: Bits::ZERO,
                    branched: Bits::ZERO,
                    bound: b,
                    parent: 100 + i as u32,
                    region: NO_REGION,
                    seed: NO_SEED,
                };
                assert!(t.push(node));
                t.x_pool[i * n..(i + 1) * n].fill(i as f64);
                t.ws_pool[i * n] = i;
                t.side_pool[i * n] = i as i8;
                t.mu_pool[i * n] = -(i as f64);
                t.ws_len[i] = i % n + 1;
            }
        };
        let parents = |t: &Tree| t.stack.iter().map(|nd| nd.parent).collect::<Vec<_>>();
        let taken = |t: &mut Tree, w: &mut Worker| match core.take(t, w, None) {
            Take::Task(task) => task.node.parent,
            Take::Wait => 0,
            Take::Done => 1,
        };
        // A dive has ended (no open node is a child of the worker's last solve): the lowest
        // bound (the later of the two 1.0) is taken with its copy; the others keep their order.
        fill(t, &[2.0, 1.0, 3.0, 1.0, 5.0, 4.0]);
        w.seq = 7;
        assert_eq!(taken(t, w), 103);
        assert_eq!(parents(t), [100, 101, 102, 104, 105]);
        assert!(w.x.iter().all(|&v| v == 3.0));
        assert_eq!((w.ws_len, w.ws[0], w.side[0], w.mu[0]), (4, 3, 3, -3.0));
        for (pos, from) in [(3, 4), (4, 5)] {
            assert!(t.x_pool[pos * n..(pos + 1) * n]
                .iter()
                .all(|&v| v == from as f64));
            assert_eq!(t.ws_pool[pos * n], from);
            assert_eq!(t.side_pool[pos * n], from as i8);
            assert_eq!(t.mu_pool[pos * n], -(from as f64));
            assert_eq!(t.ws_len[pos], from % n + 1);
        }
        // Diving: the top is a child of the node solved last.
        fill(t, &[2.0, 1.0, 3.0]);
        w.seq = 102;
        assert_eq!(taken(t, w), 102);
        // Its own child below another worker's: still its own.
        fill(t, &[2.0, 1.0, 3.0]);
        w.seq = 100;
        assert_eq!(taken(t, w), 100);
        assert_eq!(parents(t), [101, 102]);
        // Without an incumbent: the top.
        fill(t, &[2.0, 1.0, 3.0]);
        t.search.incumbent = f64::INFINITY;
        w.seq = 7;
        assert_eq!(taken(t, w), 102);
        // No room for another dive: depth-first; with another worker busy, wait.
        let full: Vec<f64> = (0..NODE_STACK_CAPACITY - nb - 1)
            .map(|i| 10.0 - i as f64 * 1e-3)
            .collect();
        fill(t, &full);
        t.stack[0].bound = 0.0;
        assert_eq!(taken(t, w), 100 + full.len() as u32 - 1);
        assert_eq!(t.stack[0].bound, 0.0);
        fill(t, &full);
        t.search.busy = 1;
        assert_eq!(taken(t, w), 0, "waits");
        fill(t, &full[1..]);
        t.stack[0].bound = 0.0;
        assert_eq!(taken(t, w), 100);
        // One more dive fits, but not one per worker: wait for the busy one.
        fill(t, &full[1..]);
        t.search.busy = 1;
        assert_eq!(taken(t, w), 0, "waits");
        // A bound at the incumbent is closed, not handed out; an empty stack with nobody busy
        // ends the search.
        fill(t, &[100.0]);
        assert_eq!(taken(t, w), 1);
        assert_eq!(t.regions.len(), 1);
    }

    #[test]
    fn toy_problem_is_solved_to_optimality() {
        // Targets favour x = (1, 1, 1, 0) but Σ x ≤ 2 and x1 = x2: best is x0 = 0, x1 = x2 = 1
        // (cost 0.81 + 0.04 + 0.01 + 0.01 = 0.87, y = 1) vs x0 = 1, x1 = x2 = 0 (0.01 + 0.64 + 0.81
        // + 0.01 + 0.25 for y = 0.5).
        let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
        for propagation in [true, false] {
            let mut bnb =
                BranchAndBound::new(&p, Settings::default().propagation(propagation)).unwrap();
            let rep = bnb.solve(&[], None);
            assert_eq!(rep.status, Status::Optimal);
            assert_eq!(&bnb.solution()[..4], &[0.0, 1.0, 1.0, 0.0]);
            assert!((rep.objective - 0.87).abs() < 1e-6, "{rep:?}");
            assert!(rep.gap <= 1e-4 && rep.bound <= rep.objective);
            assert!(p.max_violation(bnb.solution()) < 1e-6);
        }
    }

    /// `min (x − 0.7)² + 0.1 g` s.t. `x ≤ g`, `d + g ≤ 1.5`: the optimum is g = 1, x = 0.7
    /// (0.1). Where g = 0 the binary d, which costs nothing, may take either value, and is fixed
    /// there; not once `q` gives it a cost (`update_q`). The optimum is the same either way and
    /// without propagation.
    #[test]
    fn binaries_without_cost_are_fixed_where_either_value_does() {
        let a =
            SparseMatrix::from_triplets(2, 3, &[0, 0, 1, 1], &[0, 1, 2, 1], &[1.0, -1.0, 1.0, 1.0])
                .unwrap();
        let p = Problem {
            n: 3,
            p: SparseMatrix::upper_triangular_from_triplets(3, &[0], &[0], &[2.0]).unwrap(),
            q: vec![-1.4, 0.1, 0.0],
            r: 0.49,
            a,
            lower: vec![-INF, -INF],
            upper: vec![0.0, 1.5],
            var_lower: vec![-INF, 0.0, 0.0],
            var_upper: vec![INF, 1.0, 1.0],
            binary: vec![1, 2],
        };
        for propagation in [true, false] {
            let mut bnb =
                BranchAndBound::new(&p, Settings::default().propagation(propagation)).unwrap();
            let rep = bnb.solve(&[], None);
            assert_eq!(rep.status, Status::Optimal, "{rep:?}");
            assert!((rep.objective - 0.1).abs() < 1e-6, "{rep:?}");
            assert_eq!(&bnb.solution()[1..], &[1.0, 0.0]);
            assert_eq!(rep.indifferent_fixings > 0, propagation, "{rep:?}");
            bnb.update_q(&[-1.4, 0.1, 0.05]).unwrap();
            let rep = bnb.solve(&[], None);
            assert!((rep.objective - 0.1).abs() < 1e-6, "{rep:?}");
            assert_eq!(rep.indifferent_fixings, 0, "{rep:?}");
        }
    }

    /// Random small MIQPs in which cost-free binaries `d` appear only in random logic rows with
    /// the costed binaries `g` (which also switch continuous bounds): the optimum is the same
    /// with and without propagation (which the indifferent fixing is part of), and the fixing
    /// does happen on some of them.
    #[test]
    fn indifferent_fixing_keeps_the_optimum_of_random_problems() {
        let mut state = 0x2545_f491_4f6c_dd1du64;
        let mut next = move || {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            (state >> 11) as f64 / (1u64 << 53) as f64
        };
        let (nc, ng, nd) = (3, 3, 4);
        let n = nc + ng + nd;
        let mut fixings = 0;
        for _ in 0..60 {
            let (mut ri, mut ci, mut vi, mut lower, mut upper) =
                (Vec::new(), Vec::new(), Vec::new(), Vec::new(), Vec::new());
            let mut row = |entries: &[(usize, f64)], lo: f64, hi: f64| {
                let i = lower.len();
                for &(j, v) in entries {
                    ri.push(i);
                    ci.push(j);
                    vi.push(v);
                }
                lower.push(lo);
                upper.push(hi);
            };
            // x_i ≤ 1 + 2 g_k: a costed binary opens a continuous bound.
            for i in 0..nc {
                let k = nc + (next() * ng as f64) as usize;
                row(&[(i, 1.0), (k, -2.0)], -INF, 1.0);
            }
            // Logic rows over two or three binaries with ±1 coefficients.
            for _ in 0..6 {
                let mut entries: Vec<(usize, f64)> = Vec::new();
                for _ in 0..2 + (next() * 2.0) as usize {
                    let j = nc + (next() * (ng + nd) as f64) as usize;
                    if entries.iter().all(|e| e.0 != j) {
                        entries.push((j, if next() < 0.5 { 1.0 } else { -1.0 }));
                    }
                }
                let neg = entries.iter().filter(|e| e.1 < 0.0).count() as f64;
                row(&entries, -INF, 1.0 - neg + (next() * 2.0).floor());
            }
            let mut q = vec![0.0; n];
            for (i, qi) in q.iter_mut().enumerate().take(nc) {
                *qi = -2.0 * (1.0 + 2.0 * next()) * if i % 2 == 0 { 1.0 } else { -1.0 };
            }
            for qg in &mut q[nc..nc + ng] {
                *qg = 0.2 + 0.6 * next();
            }
            let mut var_lower = vec![-INF; n];
            let mut var_upper = vec![INF; n];
            for j in nc..n {
                (var_lower[j], var_upper[j]) = (0.0, 1.0);
            }
            let p = Problem {
                n,
                p: SparseMatrix::upper_triangular_from_triplets(
                    n,
                    &[0, 1, 2],
                    &[0, 1, 2],
                    &[2.0; 3],
                )
                .unwrap(),
                q,
                r: 0.0,
                a: SparseMatrix::from_triplets(lower.len(), n, &ri, &ci, &vi).unwrap(),
                lower,
                upper,
                var_lower,
                var_upper,
                binary: (nc..n).collect(),
            };
            let solve = |propagation: bool| {
                let mut bnb =
                    BranchAndBound::new(&p, Settings::default().propagation(propagation)).unwrap();
                let rep = bnb.solve(&[], None);
                (rep, bnb.solution().to_vec())
            };
            let (with, x) = solve(true);
            let (without, _) = solve(false);
            assert_eq!(with.status, without.status, "{with:?} {without:?}");
            if with.status == Status::Optimal {
                let tol = 1e-6 + 1e-4 * without.objective.abs();
                assert!(
                    (with.objective - without.objective).abs() <= 2.0 * tol,
                    "{with:?} {without:?}"
                );
                assert!(p.max_violation(&x) < 1e-6);
            }
            fixings += with.indifferent_fixings;
        }
        assert!(fixings > 0, "no instance fixed an indifferent binary");
    }

    /// Binaries named by `set_branch_last` are branched on only once the others are integral:
    /// the binaries fixed in every closed region (the root's branching binary among them)
    /// include `x_0` by default and not once it is named; the optimum does not change. A variable that is not a binary is refused.
    #[test]
    fn branch_last_binaries_are_branched_on_after_the_others() {
        let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
        let root_branches = |last: &[usize]| {
            let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
            bnb.set_branch_last(last).unwrap();
            let rep = bnb.solve(&[], None);
            assert_eq!(rep.status, Status::Optimal);
            assert!((rep.objective - 0.87).abs() < 1e-6, "{rep:?}");
            let regions = &bnb.tree().regions;
            assert!(regions.len() > 1, "the root is branched on");
            (0..4)
                .filter(|&k| (0..regions.len()).all(|i| regions.get(i).branched.get(k)))
                .collect::<Vec<_>>()
        };
        assert!(root_branches(&[]).contains(&0));
        let later = root_branches(&[0]);
        assert!(!later.is_empty() && !later.contains(&0), "{later:?}");
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        assert_eq!(
            bnb.set_branch_last(&[4]),
            Err(UpdateError::BranchLastNotBinary(4))
        );
    }

    /// `min (y − 2.5)² + 0.3 Σ x_j` s.t. `y ≤ Σ x_j`, 8 binaries: two steps (0.85) beat three
    /// (0.9). The cost is a square free of binaries plus a linear binary cost, so `c₀ = 0`.
    fn steps_problem() -> Problem {
        let nb = 8;
        let n = nb + 1;
        let (mut ri, mut ci, mut vi) = (vec![0], vec![nb], vec![1.0]);
        for j in 0..nb {
            ri.push(0);
            ci.push(j);
            vi.push(-1.0);
        }
        let mut q = vec![0.3; n];
        q[nb] = -5.0;
        let mut var_lower = vec![0.0; n];
        let mut var_upper = vec![1.0; n];
        var_lower[nb] = -10.0;
        var_upper[nb] = 10.0;
        Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &[nb], &[nb], &[2.0]).unwrap(),
            q,
            r: 6.25,
            a: SparseMatrix::from_triplets(1, n, &ri, &ci, &vi).unwrap(),
            lower: vec![-INF],
            upper: vec![0.0],
            var_lower,
            var_upper,
            binary: (0..nb).collect(),
        }
    }

    #[test]
    fn objective_floor_prunes_without_changing_the_optimum() {
        let p = steps_problem();
        let mut plain = BranchAndBound::new(&p, Settings::default()).unwrap();
        let without = plain.solve(&[], None);
        let mut floored = BranchAndBound::new(&p, Settings::default()).unwrap();
        floored.update_objective_floor(0.0).unwrap();
        let with = floored.solve(&[], None);
        for rep in [&without, &with] {
            assert_eq!(rep.status, Status::Optimal, "{rep:?}");
            assert!((rep.objective - 0.85).abs() < 1e-6, "{rep:?}");
            assert!(rep.bound <= rep.objective);
        }
        assert_eq!(without.floor_prunes, 0);
        assert!(with.floor_prunes > 0, "{with:?}");
        assert!(
            with.qp_solves < without.qp_solves,
            "{with:?} vs {without:?}"
        );
        assert_eq!(floored.solution().iter().take(8).sum::<f64>(), 2.0);
        // Switched off again: no node is pruned by it.
        floored.update_objective_floor(f64::NEG_INFINITY).unwrap();
        assert_eq!(floored.solve(&[], None).floor_prunes, 0);
    }

    #[test]
    fn objective_floor_needs_binaries_without_curvature() {
        let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        assert_eq!(
            bnb.update_objective_floor(0.0),
            Err(UpdateError::FloorWithCurvedBinaries)
        );
        assert!(bnb.update_objective_floor(f64::NAN).is_err());
        assert!(bnb.update_objective_floor(f64::NEG_INFINITY).is_ok());
    }

    #[test]
    fn candidates_give_an_incumbent_before_the_first_node() {
        let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default().max_nodes(0)).unwrap();
        let cand = [1.0, 0.0, 0.0, 0.0, 0.3];
        let rep = bnb.solve(&[&cand], None);
        assert_eq!(rep.status, Status::Feasible);
        assert_eq!(
            (rep.nodes, rep.qp_solves, rep.candidates_accepted),
            (0, 1, 1)
        );
        assert!((rep.objective - 1.72).abs() < 1e-6, "{rep:?}");
        assert_eq!(&bnb.solution()[..4], &[1.0, 0.0, 0.0, 0.0]);
        // A candidate that breaks a pure-binary row is rejected by propagation without a QP;
        // a candidate of the wrong length and a duplicate are ignored.
        let bad = [1.0, 1.0, 1.0, 0.0, 0.0];
        let rep = bnb.solve(&[&bad, &cand[..3], &cand, &cand], None);
        assert_eq!((rep.qp_solves, rep.candidates_accepted), (1, 1));
        let rep = bnb.solve(&[&bad], None);
        assert_eq!((rep.status, rep.qp_solves), (Status::NodeLimit, 0));
        assert!(bnb.solution().iter().all(|v| v.is_nan()));
        // With the optimum as candidate the search still certifies it; every node is counted.
        bnb.set_settings(Settings::default()).unwrap();
        let best = [0.0, 1.0, 1.0, 0.0, 1.0];
        let rep = bnb.solve(&[&best], None);
        assert_eq!(rep.status, Status::Optimal);
        assert_eq!(rep.candidates_accepted, 1);
        assert_eq!(rep.qp_solves, rep.nodes - rep.propagated_prunes + 1);
        let cold = bnb.solve(&[], None);
        assert!(rep.nodes <= cold.nodes, "warm {rep:?} cold {cold:?}");
    }

    #[test]
    fn node_limit_without_incumbent() {
        let p = toy(&[0.5, 0.5, 0.5, 0.5], 2.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default().max_nodes(1)).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!((rep.status, rep.nodes), (Status::NodeLimit, 1));
        assert!(rep.bound.is_finite() && rep.objective == INF && rep.gap == INF);
    }

    #[test]
    fn infeasible_is_proven_by_propagation_or_qp() {
        // Σ x ≤ −1 with binaries: propagation proves it at the root.
        let p = toy(&[0.5, 0.5, 0.5], -1.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(
            (rep.status, rep.qp_solves, rep.propagated_prunes),
            (Status::Infeasible, 0, 1)
        );
        assert_eq!(rep.bound, INF);
        // Without propagation a QP proves it: clarabel's; the dense solver's report is not
        // taken as a proof, so clarabel confirms it.
        let clarabel = Settings::default()
            .propagation(false)
            .node_solver(NodeSolver::Clarabel);
        let mut bnb = BranchAndBound::new(&p, clarabel).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!((rep.status, rep.qp_solves), (Status::Infeasible, 1));
        let mut bnb = BranchAndBound::new(&p, Settings::default().propagation(false)).unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(
            (
                rep.status,
                rep.qp_solves,
                rep.clarabel_solves,
                rep.dual_infeasible
            ),
            (Status::Infeasible, 2, 1, 1)
        );
        // A binary whose bounds leave no value (0.3 ≤ x ≤ 0.7).
        let mut p = toy(&[0.5, 0.5, 0.5], 2.0);
        p.var_lower[0] = 0.3;
        p.var_upper[0] = 0.7;
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        assert_eq!(bnb.solve(&[], None).status, Status::Infeasible);
    }

    /// 40 binaries with cost Σ (x_i − ½)²: every assignment ties, the relaxation bound grows by ¼
    /// per level, so the tree cannot be pruned before its 2⁴⁰ leaves.
    fn endless() -> Problem {
        endless_n(40)
    }

    /// min Σ (x_j − ½)² over `n` binaries: every relaxation is fractional, the tree is complete.
    fn endless_n(n: usize) -> Problem {
        let diag: Vec<usize> = (0..n).collect();
        Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &diag, &diag, &vec![2.0; n])
                .unwrap(),
            q: vec![-1.0; n],
            r: 0.25 * n as f64,
            a: SparseMatrix::zeros(0, n),
            lower: vec![],
            upper: vec![],
            var_lower: vec![0.0; n],
            var_upper: vec![1.0; n],
            binary: (0..n).collect(),
        }
    }

    #[test]
    fn deadline_returns_feasible_or_time_limit() {
        let p = endless();
        for threads in [1, 2] {
            let settings = Settings::default().threads(threads);
            let mut bnb = BranchAndBound::new(&p, settings).unwrap();
            // Already expired: nothing is solved.
            let rep = bnb.solve(&[], Some(Instant::now()));
            assert_eq!(
                (rep.status, rep.nodes, rep.qp_solves),
                (Status::TimeLimit, 0, 0)
            );
            // Expiring during the search with a candidate incumbent.
            let cand = vec![1.0; 40];
            let budget = Duration::from_millis(30);
            let rep = bnb.solve(&[&cand], Some(Instant::now() + budget));
            assert_eq!(rep.status, Status::Feasible, "{threads}: {rep:?}");
            assert!((rep.objective - 10.0).abs() < 1e-6);
            assert!(rep.gap > 0.0 && rep.bound < rep.objective);
            assert!(
                rep.solve_time < budget + Duration::from_millis(50),
                "{rep:?}"
            );
            // (A helper may get no node here: the 40-binary dives soon fill the stack beyond
            // room for a second one, and then the calling thread searches alone.)
            assert!(rep.helper_nodes < rep.nodes && (threads > 1 || rep.helper_nodes == 0));
            // The same through Settings::time_limit, without a candidate: the first dive finds
            // one.
            bnb.set_settings(settings.time_limit(Some(budget))).unwrap();
            let rep = bnb.solve(&[], None);
            assert_eq!(rep.status, Status::Feasible, "{threads}: {rep:?}");
            assert!(rep.nodes > 1 && rep.solve_time < budget + Duration::from_millis(50));
        }
    }

    /// A panic while a helper evaluates a node ends the search and reaches the caller (it used
    /// to leave the calling thread waiting for the helper forever).
    #[test]
    fn a_panic_on_a_helper_reaches_the_caller() {
        let (tx, rx) = std::sync::mpsc::channel();
        std::thread::spawn(move || {
            // 20 binaries: the stack keeps room for a second dive, so the helper gets nodes
            // (with 40 it may not, see the deadline test); a solve whose nodes all went to the
            // calling thread is tried again.
            let mut bnb =
                BranchAndBound::new(&endless_n(20), Settings::default().threads(2)).unwrap();
            bnb.core.panic_in_helper.store(true, Ordering::Relaxed);
            for _ in 0..20 {
                let deadline = Instant::now() + Duration::from_millis(200);
                let r = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
                    bnb.solve(&[], Some(deadline))
                }));
                let armed = bnb.core.panic_in_helper.load(Ordering::Relaxed);
                if !armed {
                    let _ = tx.send((r.is_err(), armed));
                    return;
                }
            }
            let _ = tx.send((false, true));
        });
        let (panicked, still_armed) = rx
            .recv_timeout(Duration::from_secs(20))
            .expect("the solve hung after a helper panicked");
        assert!(!still_armed, "no helper evaluated a node");
        assert!(panicked, "the helper's panic was not raised");
    }

    #[test]
    fn pure_qp_and_problem_without_rows() {
        // min (x − 1)² + (y + 2)², no rows, no bounds, no binaries: one QP at the root.
        let diag = [0, 1];
        let p = Problem {
            n: 2,
            p: SparseMatrix::upper_triangular_from_triplets(2, &diag, &diag, &[2.0, 2.0]).unwrap(),
            q: vec![-2.0, 4.0],
            r: 5.0,
            a: SparseMatrix::zeros(0, 2),
            lower: vec![],
            upper: vec![],
            var_lower: vec![-INF; 2],
            var_upper: vec![INF; 2],
            binary: vec![],
        };
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        assert_eq!(bnb.clarabel_rows(), 0);
        let rep = bnb.solve(&[], None);
        assert_eq!(
            (rep.status, rep.nodes, rep.qp_solves),
            (Status::Optimal, 1, 1)
        );
        assert!(rep.objective.abs() < 1e-7, "{rep:?}");
        // What the solve certifies is the objective (here the squared distance to the minimiser
        // (1, −2)), not the point: the dense solver stops its proximal iterations once the bound
        // is within its slack, 1.1e-5 from the minimiser after one proximal step with the
        // jerk-sized weight 1e-5 on these free variables (`dual.rs`, `EPS_FREE`: the step stops
        // `ε/(2 + ε)` of the way short).
        let x = bnb.solution();
        let dist2 = (x[0] - 1.0).powi(2) + (x[1] + 2.0).powi(2);
        assert!((dist2 - rep.objective).abs() < 1e-12, "{x:?} {rep:?}");
        assert!(dist2.sqrt() < 2e-5, "{x:?}");
        assert!(rep.bound <= rep.objective, "{rep:?}");
        // Too many binaries is a set-up error.
        let n = MAX_BINARIES + 1;
        let big = Problem {
            n,
            p: SparseMatrix::zeros(n, n),
            q: vec![0.0; n],
            r: 0.0,
            a: SparseMatrix::zeros(0, n),
            lower: vec![],
            upper: vec![],
            var_lower: vec![0.0; n],
            var_upper: vec![1.0; n],
            binary: (0..n).collect(),
        };
        assert!(matches!(
            BranchAndBound::new(&big, Settings::default()),
            Err(SetupError::TooManyBinaries { .. })
        ));
        assert!(matches!(
            BranchAndBound::new(&p, Settings::default().rel_gap(-1.0)),
            Err(SetupError::InvalidSettings(_))
        ));
    }

    #[test]
    fn failed_root_relaxation_is_an_error() {
        // min −y with y free: the relaxation is unbounded (clarabel: dual infeasible), which is
        // neither solved nor infeasible, so nothing can be proven.
        let p = Problem {
            n: 2,
            p: SparseMatrix::upper_triangular_from_triplets(2, &[0], &[0], &[1.0]).unwrap(),
            q: vec![0.0, -1.0],
            r: 0.0,
            a: SparseMatrix::from_triplets(1, 2, &[0, 0], &[0, 1], &[1.0, 0.0]).unwrap(),
            lower: vec![-INF],
            upper: vec![1.0],
            var_lower: vec![0.0, -INF],
            var_upper: vec![1.0, INF],
            binary: vec![0],
        };
        for ns in [NodeSolver::Clarabel, NodeSolver::DualActiveSet] {
            let mut bnb = BranchAndBound::new(&p, Settings::default().node_solver(ns)).unwrap();
            let cand = [1.0, 0.0];
            let rep = bnb.solve(&[&cand], None);
            assert_eq!(rep.status, Status::Error, "{rep:?}");
            // The dense solver gives up on both QPs (unbounded) and clarabel fails on them.
            assert_eq!(
                (rep.nodes, rep.clarabel_solves, rep.qp_failures),
                (1, 2, 2),
                "{ns:?}"
            );
            assert_eq!(rep.bound, f64::NEG_INFINITY);
            assert!(!rep.status.has_solution());
        }
    }

    #[test]
    fn updates_are_checked_and_applied() {
        let p = toy(&[0.9, 0.8, 0.9, 0.1], 2.0);
        let mut bnb = BranchAndBound::new(&p, Settings::default()).unwrap();
        let (m, n) = (p.m(), p.n);
        assert!(matches!(
            bnb.update_q(&[0.0; 3]),
            Err(UpdateError::LengthMismatch {
                field: "q",
                expected: 5,
                found: 3
            })
        ));
        let mut q = p.q.clone();
        q[1] = f64::NAN;
        assert!(matches!(
            bnb.update_q(&q),
            Err(UpdateError::Invalid(ProblemError::NotFinite {
                field: "q",
                index: 1,
                ..
            }))
        ));
        assert!(bnb.update_r(INF).is_err());
        // Row 0 had an infinite lower bound; row 2 is an equality.
        let mut lo = p.lower.clone();
        let mut up = p.upper.clone();
        lo[0] = 0.0;
        assert_eq!(
            bnb.update_row_bounds(&lo, &up),
            Err(UpdateError::FinitenessChanged {
                field: "lower",
                index: 0,
                was_finite: false
            })
        );
        lo[0] = -INF;
        up[1] = INF;
        assert_eq!(
            bnb.update_row_bounds(&lo, &up),
            Err(UpdateError::FinitenessChanged {
                field: "upper",
                index: 1,
                was_finite: true
            })
        );
        up[1] = 1.5;
        up[2] = 1.0;
        assert!(matches!(
            bnb.update_row_bounds(&lo, &up),
            Err(UpdateError::EqualityBroken { row: 2, .. })
        ));
        up[2] = 0.0;
        up[0] = f64::NAN;
        assert!(matches!(
            bnb.update_row_bounds(&lo, &up),
            Err(UpdateError::Invalid(ProblemError::InvalidBound {
                field: "upper",
                index: 0,
                ..
            }))
        ));
        up[0] = 2.0;
        lo[1] = 1.0;
        assert!(matches!(
            bnb.update_row_bounds(&lo, &up),
            Err(UpdateError::FinitenessChanged {
                field: "lower",
                index: 1,
                ..
            })
        ));
        assert!(matches!(
            bnb.update_row_bounds(&lo[..m - 1], &up),
            Err(UpdateError::LengthMismatch { field: "lower", .. })
        ));
        let mut vl = p.var_lower.clone();
        let mut vu = p.var_upper.clone();
        vu[4] = INF;
        assert_eq!(
            bnb.update_var_bounds(&vl, &vu),
            Err(UpdateError::FinitenessChanged {
                field: "var_upper",
                index: 4,
                was_finite: true
            })
        );
        vu[4] = 10.0;
        vu[0] = 2.0;
        assert!(matches!(
            bnb.update_var_bounds(&vl, &vu),
            Err(UpdateError::Invalid(ProblemError::BinaryBounds {
                variable: 0,
                ..
            }))
        ));
        assert!(bnb.update_var_bounds(&vl[..n - 1], &vu).is_err());
        // A refused update leaves the solver as it was.
        let rep = bnb.solve(&[], None);
        assert_eq!(rep.status, Status::Optimal);
        assert!((rep.objective - 0.87).abs() < 1e-6);

        // Valid updates: fix x0 = 1 through its bounds → x = (1, 0, 0, 0), y = 0.5, cost 1.72.
        vu[0] = 1.0;
        vl[0] = 1.0;
        bnb.update_var_bounds(&vl, &vu).unwrap();
        let rep = bnb.solve(&[], None);
        assert!((rep.objective - 1.72).abs() < 1e-6, "{rep:?}");
        vl[0] = 0.0;
        bnb.update_var_bounds(&vl, &vu).unwrap();
        // Σ x ≤ 3 and equality x1 − x2 = 0 kept: x = (1, 1, 1, 0), y = 0.5: 0.01+0.04+0.01+0.01+0.25.
        let lo = p.lower.clone();
        let mut up = p.upper.clone();
        up[0] = 3.0;
        bnb.update_row_bounds(&lo, &up).unwrap();
        let rep = bnb.solve(&[], None);
        assert!((rep.objective - 0.32).abs() < 1e-6, "{rep:?}");
        // New targets through q and r: all zeros preferred.
        let targets = [0.1, 0.2, 0.1, 0.1];
        let mut q: Vec<f64> = targets.iter().map(|t| -2.0 * t).collect();
        q.push(-2.0);
        bnb.update_q(&q).unwrap();
        bnb.update_r(targets.iter().map(|t| t * t).sum::<f64>() + 1.0)
            .unwrap();
        let rep = bnb.solve(&[], None);
        assert_eq!(&bnb.solution()[..4], &[0.0; 4]);
        assert!((rep.objective - 0.07).abs() < 1e-6, "{rep:?}");
    }
}
