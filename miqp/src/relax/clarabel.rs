//! The clarabel wrapper: one [`DefaultSolver`] built once from a [`Problem`] and reused for every
//! QP relaxation afterwards, changing only `q` and `b`.
//!
//! Conversion to clarabel's form `A x + s = b, s ∈ K` (rows in this order):
//! - a row with `lower == upper` at set-up is an equality, one row of the zero cone, `b = lower`;
//! - otherwise a finite `upper` gives the row `A_i x ≤ u` (`b = u`) and a finite `lower` the row
//!   `−A_i x ≤ −l` (`b = −l`), both in the non-negative cone;
//! - each finite variable bound gives a row `x_j ≤ u` / `−x_j ≤ −l`; the two bound rows of every
//!   binary always exist (with `b` in {0, 1}) so that fixing a binary only changes `b`: fixed to 0
//!   is `x ≤ 0, −x ≤ 0`, fixed to 1 is `x ≤ 1, −x ≤ −1`.
//!
//! ±∞ never reaches clarabel: infinite bounds have no row, and a bound that is infinite at set-up
//! must stay infinite (checked by the caller). After [`QpWorkspace::new`] nothing here allocates;
//! the deadline reaches clarabel's iterations through a termination callback that reads an atomic,
//! installed once.

use std::iter::zip;
use std::sync::atomic::{AtomicU64, Ordering};
use std::sync::Arc;
use std::time::Instant;

use clarabel::algebra::CscMatrix;
use clarabel::solver::{
    DefaultSettingsBuilder, DefaultSolver, IPSolver, NonnegativeConeT, SolverStatus,
    SupportedConeT, ZeroConeT,
};

use crate::problem::{binary_bounds, Problem, SparseMatrix};
use crate::{CancelToken, SetupError};

/// Marker for "no clarabel row".
pub(crate) const NO_ROW: u32 = u32::MAX;

/// Where the bounds of one row of `A` live in clarabel's `b`.
#[derive(Clone, Copy, Debug)]
pub(crate) enum RowSlots {
    /// An equality row (zero cone) at this index.
    Equality(u32),
    /// Inequality rows: the index of `A x ≤ u` and of `−A x ≤ −l` ([`NO_ROW`] if infinite).
    Inequality {
        /// Index of the upper-bound row.
        upper: u32,
        /// Index of the lower-bound row.
        lower: u32,
    },
}

/// Where the bounds of one variable live in clarabel's `b` ([`NO_ROW`] if infinite).
#[derive(Clone, Copy, Debug)]
pub(crate) struct VarSlots {
    pub(crate) upper: u32,
    pub(crate) lower: u32,
}

/// How one QP solve ended.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(crate) enum QpStatus {
    /// Solved or AlmostSolved: `bound` and `objective` are valid, `x()` is the minimiser.
    Solved,
    /// PrimalInfeasible or AlmostPrimalInfeasible: the node can be pruned.
    Infeasible,
    /// Stopped by the deadline (termination callback) before an answer.
    Interrupted,
    /// Anything else (MaxIterations, NumericalError, InsufficientProgress, dual infeasible, ...).
    Failed(SolverStatus),
}

/// Outcome of [`QpWorkspace::solve`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct QpResult {
    pub(crate) status: QpStatus,
    /// Conservative lower bound `min(cost_primal, cost_dual)` (without the constant `r`).
    pub(crate) bound: f64,
    /// clarabel's interior-point iterations.
    pub(crate) iterations: u32,
}

/// The clarabel solver plus the bookkeeping to update its `b` and `q` in place.
///
/// clarabel is the fallback node solver (most nodes are the dense solver's), so a new problem's
/// `b` and `q` are only written here and sent to clarabel when it next solves
/// ([`QpWorkspace::flush`]): the tick before the solve does not pay clarabel's updates (its
/// equilibration scaling of both vectors) for every worker.
pub(crate) struct QpWorkspace {
    solver: DefaultSolver<f64>,
    /// Unscaled copy of clarabel's `b`: the values sent, or to be sent when `b_stale`.
    b: Vec<f64>,
    q: Vec<f64>,
    /// `b` (all of it) / `q` changed since they were last sent.
    b_stale: bool,
    q_stale: bool,
    rows: Vec<RowSlots>,
    vars: Vec<VarSlots>,
    /// Scratch for partial `b` updates (capacity fixed at set-up).
    idx: Vec<usize>,
    val: Vec<f64>,
    /// Deadline in nanoseconds since `epoch`, `u64::MAX` for none; read by the callback.
    deadline_ns: Arc<AtomicU64>,
    epoch: Instant,
}

fn slot(v: usize) -> u32 {
    u32::try_from(v).expect("clarabel row index fits in u32")
}

impl QpWorkspace {
    /// Builds clarabel's data from a validated problem. `is_binary[j]` tells the binaries; their
    /// bound rows start at the problem's (rounded) binary bounds.
    pub(crate) fn new(problem: &Problem, is_binary: &[bool]) -> Result<Self, SetupError> {
        let n = problem.n;
        let (rows, vars, n_eq, total) = Self::assign_rows(problem, is_binary);
        let a = Self::clarabel_a(problem, &rows, &vars, total)?;
        let p = CscMatrix::new(
            n,
            n,
            problem.p.colptr.clone(),
            problem.p.rowval.clone(),
            problem.p.nzval.clone(),
        );
        let ws_b = Self::initial_b(problem, is_binary, &rows, &vars, total);

        let mut cones: Vec<SupportedConeT<f64>> = Vec::new();
        if n_eq > 0 {
            cones.push(ZeroConeT(n_eq));
        }
        if total > n_eq {
            cones.push(NonnegativeConeT(total - n_eq));
        }
        let settings = DefaultSettingsBuilder::default()
            .presolve_enable(false)
            .input_sparse_dropzeros(false)
            .verbose(false)
            .build()
            .map_err(|e| SetupError::Clarabel(format!("clarabel settings: {e}")))?;
        let mut solver = DefaultSolver::new(&p, &problem.q, &a, &ws_b, &cones, settings)
            .map_err(|e| SetupError::Clarabel(format!("clarabel set-up: {e}")))?;
        let deadline_ns = Arc::new(AtomicU64::new(u64::MAX));
        let epoch = Instant::now();
        let cancel = CancelToken::new();
        Self::install_stop(&mut solver, &deadline_ns, epoch, &cancel);
        let n_bin = is_binary.iter().filter(|&&b| b).count();
        Ok(QpWorkspace {
            solver,
            b: ws_b,
            q: problem.q.clone(),
            b_stale: false,
            q_stale: false,
            rows,
            vars,
            idx: Vec::with_capacity(2 * n_bin),
            val: Vec::with_capacity(2 * n_bin),
            deadline_ns,
            epoch,
        })
    }

    /// Assigns clarabel rows: equalities first (zero cone), then the inequalities, then the
    /// variable bounds. Returns the slots of every row and variable, the number of equalities
    /// and the number of clarabel rows.
    fn assign_rows(
        problem: &Problem,
        is_binary: &[bool],
    ) -> (Vec<RowSlots>, Vec<VarSlots>, usize, usize) {
        let (n, m) = (problem.n, problem.m());
        let mut rows = Vec::with_capacity(m);
        let mut n_eq = 0usize;
        for i in 0..m {
            let (l, u) = (problem.lower[i], problem.upper[i]);
            if l == u {
                rows.push(RowSlots::Equality(slot(n_eq)));
                n_eq += 1;
            } else {
                rows.push(RowSlots::Inequality {
                    upper: NO_ROW,
                    lower: NO_ROW,
                });
            }
        }
        let mut next = n_eq;
        let mut take = || {
            let s = slot(next);
            next += 1;
            s
        };
        for (i, row) in rows.iter_mut().enumerate() {
            if let RowSlots::Inequality { .. } = *row {
                let upper = if problem.upper[i].is_finite() {
                    take()
                } else {
                    NO_ROW
                };
                let lower = if problem.lower[i].is_finite() {
                    take()
                } else {
                    NO_ROW
                };
                *row = RowSlots::Inequality { upper, lower };
            }
        }
        let mut vars = Vec::with_capacity(n);
        for (j, &bin) in is_binary.iter().enumerate() {
            let upper = if bin || problem.var_upper[j].is_finite() {
                take()
            } else {
                NO_ROW
            };
            let lower = if bin || problem.var_lower[j].is_finite() {
                take()
            } else {
                NO_ROW
            };
            vars.push(VarSlots { upper, lower });
        }
        let total = next;
        (rows, vars, n_eq, total)
    }

    /// clarabel's `A` (rows as [`Self::assign_rows`] numbered them).
    fn clarabel_a(
        problem: &Problem,
        rows: &[RowSlots],
        vars: &[VarSlots],
        total: usize,
    ) -> Result<CscMatrix<f64>, SetupError> {
        let n = problem.n;
        // Triplets of clarabel's A.
        let mut ti = Vec::new();
        let mut tj = Vec::new();
        let mut tv = Vec::new();
        for (i, j, v) in problem.a.triplets() {
            match rows[i] {
                RowSlots::Equality(s) => {
                    ti.push(s as usize);
                    tj.push(j);
                    tv.push(v);
                }
                RowSlots::Inequality { upper, lower } => {
                    if upper != NO_ROW {
                        ti.push(upper as usize);
                        tj.push(j);
                        tv.push(v);
                    }
                    if lower != NO_ROW {
                        ti.push(lower as usize);
                        tj.push(j);
                        tv.push(-v);
                    }
                }
            }
        }
        for (j, s) in vars.iter().enumerate() {
            if s.upper != NO_ROW {
                ti.push(s.upper as usize);
                tj.push(j);
                tv.push(1.0);
            }
            if s.lower != NO_ROW {
                ti.push(s.lower as usize);
                tj.push(j);
                tv.push(-1.0);
            }
        }
        let a = SparseMatrix::from_triplets(total, n, &ti, &tj, &tv)
            .map_err(|e| SetupError::Clarabel(format!("building clarabel's A: {e}")))?;
        Ok(CscMatrix::new(total, n, a.colptr, a.rowval, a.nzval))
    }

    /// clarabel's `b` for the problem's own bounds (a binary's rounded into {0, 1}).
    fn initial_b(
        problem: &Problem,
        is_binary: &[bool],
        rows: &[RowSlots],
        vars: &[VarSlots],
        total: usize,
    ) -> Vec<f64> {
        let mut ws_b = vec![0.0; total];
        Self::fill_row_b(rows, &problem.lower, &problem.upper, &mut ws_b);
        for j in 0..problem.n {
            let (l, u) = if is_binary[j] {
                let (lo, hi) = binary_bounds(problem.var_lower[j], problem.var_upper[j]);
                (f64::from(lo), f64::from(hi))
            } else {
                (problem.var_lower[j], problem.var_upper[j])
            };
            if vars[j].upper != NO_ROW {
                ws_b[vars[j].upper as usize] = u;
            }
            if vars[j].lower != NO_ROW {
                ws_b[vars[j].lower as usize] = -l;
            }
        }
        ws_b
    }

    /// Makes clarabel stop at its next iteration once the deadline has passed or `cancel` is
    /// cancelled (its termination callback; installing one allocates, checking it does not).
    fn install_stop(
        solver: &mut DefaultSolver<f64>,
        deadline_ns: &Arc<AtomicU64>,
        epoch: Instant,
        cancel: &CancelToken,
    ) {
        let deadline_ns = Arc::clone(deadline_ns);
        let cancel = cancel.clone();
        solver.set_termination_callback(move |_info| {
            let d = deadline_ns.load(Ordering::Relaxed);
            cancel.is_cancelled() || (d != u64::MAX && epoch.elapsed().as_nanos() >= u128::from(d))
        });
    }

    /// Replaces the cancel token the termination callback checks (allocates: between solves).
    pub(crate) fn set_cancel(&mut self, cancel: &CancelToken) {
        Self::install_stop(&mut self.solver, &self.deadline_ns, self.epoch, cancel);
    }

    fn fill_row_b(rows: &[RowSlots], lower: &[f64], upper: &[f64], b: &mut [f64]) {
        for (i, r) in rows.iter().enumerate() {
            match *r {
                RowSlots::Equality(s) => b[s as usize] = lower[i],
                RowSlots::Inequality {
                    upper: su,
                    lower: sl,
                } => {
                    if su != NO_ROW {
                        b[su as usize] = upper[i];
                    }
                    if sl != NO_ROW {
                        b[sl as usize] = -lower[i];
                    }
                }
            }
        }
    }

    /// The row slots (for the caller's update checks).
    pub(crate) fn row_slots(&self) -> &[RowSlots] {
        &self.rows
    }

    /// The variable slots (for the caller's update checks).
    pub(crate) fn var_slots(&self) -> &[VarSlots] {
        &self.vars
    }

    /// Number of rows clarabel sees.
    pub(crate) fn clarabel_rows(&self) -> usize {
        self.b.len()
    }

    /// Replaces `q` (already checked: same length, finite); sent at the next flush.
    pub(crate) fn set_q(&mut self, q: &[f64]) {
        self.q.copy_from_slice(q);
        self.q_stale = true;
    }

    /// Rewrites the `b` entries of all rows of `A` (bounds already checked against the slots);
    /// sent at the next flush.
    pub(crate) fn set_row_bounds(&mut self, lower: &[f64], upper: &[f64]) {
        Self::fill_row_b(&self.rows, lower, upper, &mut self.b);
        self.b_stale = true;
    }

    /// Rewrites the `b` entries of the continuous variables' bound rows (binaries are skipped:
    /// their rows are set per node through [`QpWorkspace::set_var_rows`]).
    pub(crate) fn set_continuous_bounds(
        &mut self,
        lower: &[f64],
        upper: &[f64],
        is_binary: &[bool],
    ) {
        for j in 0..self.vars.len() {
            if is_binary[j] {
                continue;
            }
            let s = self.vars[j];
            if s.upper != NO_ROW {
                self.b[s.upper as usize] = upper[j];
            }
            if s.lower != NO_ROW {
                self.b[s.lower as usize] = -lower[j];
            }
        }
        self.b_stale = true;
    }

    /// Queues new bounds `[lo, hi]` for the bound rows of variable `j` (both rows must exist,
    /// which holds for every binary). Call [`QpWorkspace::flush`] to send them.
    pub(crate) fn set_var_rows(&mut self, j: usize, lo: f64, hi: f64) {
        let s = self.vars[j];
        for (k, v) in [(s.upper, hi), (s.lower, -lo)] {
            let k = k as usize;
            if self.b[k] != v {
                self.b[k] = v;
                self.idx.push(k);
                self.val.push(v);
            }
        }
    }

    /// Sends what changed to clarabel: `q` and all of `b` when a new problem's data came since
    /// the last flush, else the queued bound changes as one partial update.
    pub(crate) fn flush(&mut self) {
        if self.q_stale {
            self.solver
                .update_q(&self.q)
                .expect("clarabel accepts q updates (presolve and dropzeros are off)");
            self.q_stale = false;
        }
        if self.b_stale {
            self.solver
                .update_b(&self.b)
                .expect("clarabel accepts b updates");
            self.b_stale = false;
            self.idx.clear();
            self.val.clear();
        } else if !self.idx.is_empty() {
            self.solver
                .update_b(&zip(self.idx.iter(), self.val.iter()))
                .expect("clarabel accepts partial b updates");
            self.idx.clear();
            self.val.clear();
        }
    }

    /// Sets the deadline checked inside clarabel's iterations.
    pub(crate) fn set_deadline(&self, deadline: Option<Instant>) {
        let ns = match deadline {
            None => u64::MAX,
            Some(d) => {
                let ns = d.saturating_duration_since(self.epoch).as_nanos();
                u64::try_from(ns).unwrap_or(u64::MAX - 1).min(u64::MAX - 1)
            }
        };
        self.deadline_ns.store(ns, Ordering::Relaxed);
    }

    /// Solves the QP with the current data (flushed first).
    pub(crate) fn solve(&mut self) -> QpResult {
        self.flush();
        self.solver.solve();
        let info = &self.solver.info;
        let status = match info.status {
            SolverStatus::Solved | SolverStatus::AlmostSolved => QpStatus::Solved,
            SolverStatus::PrimalInfeasible | SolverStatus::AlmostPrimalInfeasible => {
                QpStatus::Infeasible
            }
            SolverStatus::CallbackTerminated | SolverStatus::MaxTime => QpStatus::Interrupted,
            s => QpStatus::Failed(s),
        };
        let bound = info.cost_primal.min(info.cost_dual);
        QpResult {
            status,
            bound: if bound.is_nan() {
                f64::NEG_INFINITY
            } else {
                bound
            },
            iterations: info.iterations,
        }
    }

    /// The primal solution of the last solve.
    pub(crate) fn x(&self) -> &[f64] {
        &self.solver.solution.x
    }
}
