//! A dense dual active-set QP solver for the branch-and-bound nodes, warm-started from the
//! parent's working set (docs/solver.md).
//!
//! Every node QP of one branch-and-bound solve has the same Hessian `P` and constraint matrix `A`;
//! only `q` (per solve) and the bounds (per solve, and the binaries' bounds per node) change. So all
//! the linear algebra that depends on `P` and `A` is done once, at set-up:
//!
//! - `P` may be singular (the walking cost has no curvature in the support-box widths, the
//!   swing-foot memories and the binaries), so a QP is solved by *proximal-point* iterations: each
//!   solves `min ½xᵀPx + qᵀx + ½(x − x̄)ᵀE(x − x̄)` (strictly convex) with `x̄` the previous
//!   iterate and `E = diag(ε_j)` the proximal weights (small on the jerks, [`EPS_BOXED`]).
//!   `P + E = L Lᵀ` is factored once (nalgebra).
//! - With `u = Lᵀx + v`, `v = L⁻¹(q − Ex̄)`, a proximal problem is the least-distance problem
//!   `min ½|u|²` s.t. `lower_i + M_i·v ≤ M_i·u ≤ upper_i + M_i·v`, `M_i = L⁻¹ a_i`, for every
//!   row `a_i` of `A` and every variable-bound row `e_j`. Stored once: the Gram matrix `M_i·M_j`
//!   and `D_i = L⁻ᵀ M_i = (P + E)⁻¹ a_iᵀ`, so an iteration does no dot product or triangular
//!   solve of length `n` beyond one `x` update. The `M_i` themselves are needed only at set-up:
//!   a target `M_i·v` is `a_i·y` with `y = L⁻ᵀ v`, once per proximal iteration.
//! - Each proximal problem is solved by a dual active-set method (Goldfarb–Idnani, in the
//!   least-distance form of DAQP): a working set `W` of linearly independent active rows whose
//!   multipliers have the right signs, and the Cholesky factor of `M_W M_Wᵀ`, updated on every
//!   addition and removal in O(|W|²). Phase 1 refits the multipliers to new data on `W` (new `q`,
//!   new bounds, a new proximal centre), dropping rows whose multiplier would change sign. Phase 2
//!   moves a violated row (the most violated, or a runner-up of the last scan that still is:
//!   [`DualActiveSet::next_violated`]) to its bound along the direction that keeps `W` fixed, taken on
//!   `x` directly from the violation measured in `x` (the least-distance targets are large on the
//!   walking problems, so tiny violations would be lost in their rounding), limited by the first multiplier
//!   that reaches zero (that row leaves). A dependent row is exchanged for the first row whose
//!   multiplier reaches zero; if none does, the node is reported infeasible.
//! - A fixed variable that `P` couples to no other (the binaries of the walking MIQP, once
//!   branching or propagation fixes them) is eliminated instead of being a working row: its
//!   `M_i`, `D_i` entries are `a_ij/√ε_j`, `a_ij/ε_j`, so the Gram matrix of the others loses
//!   `a_ij a_kj/ε_j`, the targets lose its part and `x_j` is held at its value
//!   ([`DualActiveSet::refresh_elimination`]). Such bounds are a large share of the working rows;
//!   without them the triangular solves are shorter, and a node QP needs fewer active-set
//!   iterations, each cheaper (docs/performance.md).
//! - In the directions where `P` is flat, `x` is `|u| · 1e-16 / √ε_j` away from the working rows;
//!   before a QP is declared solved those rows are made to hold exactly in `x`
//!   (`x += (P + E)⁻¹ A_Wᵀ G⁻¹ r` with `r` their residual).
//!
//! **Bound.** An exact proximal minimiser `x_k` (centre `x̄`, `d = x_k − x̄`) minimises
//! `f(x) + (Ed)ᵀx` over the node's feasible set `X`, so for every `x ∈ X`, with `z = x − x_k`,
//! `f(x) ≥ f(x_k) + ½zᵀPz − (Ed)ᵀz`. Split the variables into the *boxed* ones `B` (binaries and
//! every variable with two finite bounds) and the *free* ones `F`, on which `P` must be positive
//! definite ([`DualActiveSet::new`] refuses the problem otherwise). Minimising over `z_F` exactly
//! and dropping the Schur complement term `½z_Bᵀ(P_BB − P_BF P_FF⁻¹ P_FB)z_B ≥ 0` leaves a linear
//! function of `z_B` over the box, so
//! `f* ≥ f(x_k) − ½(Ed)_Fᵀ P_FF⁻¹ (Ed)_F − Σ_{j∈B} max(g_j(l_j − x_kj), g_j(u_j − x_kj))`
//! with `g = (Ed)_B − P_BF P_FF⁻¹ (Ed)_F`. This holds by construction (given an exact proximal step,
//! which the working-set solve gives up to rounding). A working row whose multiplier has the
//! wrong sign (within the rounding tolerance the solve accepts) is not a valid certificate row:
//! `x_k` then minimises `f + eᵀx` with `e = Ed − Σ μ_p a_p` over those rows, and `e` takes the
//! place of `Ed` above; multipliers beyond [`MAX_MULTIPLIER`] (nearly dependent rows, where the
//! rounding of `x_k` is not negligible) make the solve fail instead. The same holds in any coordinates `z = Tζ`
//! (`P → TᵀPT`, `Ed → TᵀEd`): for a declared *difference box* `l ≤ x_i − x_j ≤ u`
//! ([`DualActiveSet::set_difference_boxes`]) the pair enters as `(x_i + x_j)/2` (free) and
//! `x_i − x_j` (boxed), see [`Coord`]. On the walking MIQP the free coordinates are the jerks
//! (regularised) and the centres `(a + b)/2` of the support box (the balance cost), the boxed ones
//! the widths `a − b ∈ [0, span]`, the binaries and the swing-foot memories; without the
//! difference boxes, `a` and `b` use the wider boxes their event rows imply (`model`), which
//! needs several times the proximal iterations per node QP on the benchmark. The iterations stop
//! once that slack is below a tolerance (at least [`PROX_SLACK`]), or early (see [`DualActiveSet::solve`]) when the exact value cannot change
//! what branch-and-bound does with the node. The branch-and-bound does not take an infeasibility
//! report of this solver as a proof (ill-conditioned working sets meet certificates that are
//! rounding) and has clarabel decide; the random-QP test below and `tests/tests/node_solvers.rs`
//! cross-check it with clarabel.
//!
//! After [`DualActiveSet::new`] nothing here allocates. Memory: `(m + n)²` floats for the Gram
//! matrix (the largest part: megabytes for the shipped horizon), and `(m + n)·n` for the `D_i`
//! (the sparse copy of the few-nonzero `D_i` rows is small beside them).

use crate::CancelToken;

mod bound;
mod elimination;
mod factor;
mod prox;
mod setup;
mod steps;
#[cfg(test)]
mod tests;

use bound::Certificate;
use setup::DRows;

/// Proximal weights `ε_j`: the proximal term is `½(x − x̄)ᵀE(x − x̄)`, `E = diag(ε_j)`, with
/// [`EPS_BOXED`] on the variables with a finite box (binaries, support-box corners, swing-foot
/// memories) and [`EPS_FREE`] on the others (the jerks). Any positive weights give a strictly
/// convex proximal problem (`P` is positive semidefinite) and a valid bound; they decide how
/// fast the slack shrinks and how well the least-distance problem is conditioned.
///
/// The slack's free part is `½ e_Fᵀ P_FF⁻¹ e_F` with `e_F = ε_F d_F`, and the jerks' curvature
/// (their regulariser, through the condensed CoM) is ~1e-5 along the faces of the walking problems: with one
/// weight 1e-4 for all, successive proximal steps shrank only by `ε/(ε + λ)` ≈ 0.85, a region
/// QP far above the threshold ran whole proximal iterations before its bound could cut it, and a
/// smaller single weight conditioned the boxed coordinates worse (false infeasibility reports,
/// clarabel fallbacks). A larger weight on the boxed coordinates and a smaller one on the free
/// ones fixed both: among the pairs tried on the benchmark problems (`controller bench`, warm and
/// cold active-set iterations and clarabel solves; docs/performance.md) this one needs about the
/// fewest iterations and no clarabel solve warm, and roughly halves the proximal iterations of a
/// warm solve against one weight. `EPS_FREE` is 1e-5 rather than 1e-6 for the longer horizons
/// (`bench/scaling.sh`): with 1e-6 the 2.0 s horizon with 0.2 s slots leaves a tick uncertified
/// and its slowest tick is far slower. Earlier, with a single weight and before the difference
/// boxes, weights well below 1e-4 gave false infeasibility reports and very slow cold ticks.
const EPS_BOXED: f64 = 4e-4;

/// Proximal weight of the variables without a finite box (see [`EPS_BOXED`]).
const EPS_FREE: f64 = 1e-5;

/// Smallest bound slack (module docs) the proximal iterations are asked to reach.
const PROX_SLACK: f64 = 1e-10;

/// Ratios `ρ` of successive proximal steps between which the centre is extrapolated.
const EXTRAPOLATE_MIN_RHO: f64 = 0.3;

const EXTRAPOLATE_MAX_RHO: f64 = 0.99;

/// Proximal iterations per solve at most.
const MAX_OUTER: u32 = 60;

/// Largest multiplier of a solved node QP (larger: numerical trouble, clarabel answers).
/// Multipliers orders of magnitude above it, on nearly dependent working sets, let the bound
/// exceed the node's optimum (rarely, in the cross-check of `tests/tests/node_solvers.rs`).
const MAX_MULTIPLIER: f64 = 1e8;

/// Largest multiplier [`DualActiveSet::lagrangian_bound`] takes into account.
const MAX_CARRIED_MULTIPLIER: f64 = 1e6;

/// A row `D_i` with at most `n / SPARSE_D_FRACTION` nonzeros is also kept sparse.
const SPARSE_D_FRACTION: usize = 4;

/// Row violation accepted as feasible (row units).
const PRIMAL_TOL: f64 = 1e-9;

/// Runners-up a violation scan keeps ([`DualActiveSet::next_violated`]), and the part of the
/// scan's largest scaled violation a runner-up still needs when it is taken.
const PRICING_CANDIDATES: usize = 4;

const PRICING_FLOOR: f64 = 0.25;

/// A row whose component outside span(M_W) has squared norm below this fraction of `|M_k|²` is
/// linearly dependent on the working set.
const DEP_TOL: f64 = 1e-10;

/// Smallest Schur complement, relative to the full `|M_k|²`, of a row joining the working set
/// (see [`DualActiveSet::dependence_threshold`]).
const REDUCED_ROUNDING: f64 = 1e-13;

/// How a node QP ended.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum DualStatus {
    /// Solved: the bound is valid, and `x()` is feasible within [`PRIMAL_TOL`] unless the solve
    /// was cut short ([`DualResult::cut`]: then `x()` is an intermediate, infeasible iterate).
    Solved,
    /// Primal infeasible (a violated row no multiplier can absorb).
    Infeasible,
    /// Iteration limit or numerical trouble: use another solver for this node.
    Failed,
    /// The deadline passed (or shutdown was requested) during the solve.
    Interrupted,
}

/// Outcome of [`DualActiveSet::solve`].
#[derive(Clone, Copy, Debug)]
pub(crate) struct DualResult {
    pub(crate) status: DualStatus,
    /// Lower bound on the QP optimum (without the problem's constant `r`).
    pub(crate) bound: f64,
    /// Active-set iterations (additions, removals and exchanges) over all proximal iterations.
    pub(crate) iterations: u32,
    /// Proximal iterations.
    pub(crate) outer: u32,
    /// Whether the solve was cut short inside a proximal iteration: the Lagrangian bound of an
    /// intermediate working set already reached the threshold ([`DualActiveSet::solve`]).
    pub(crate) cut: bool,
}

/// Side of an active row.
const LOWER: i8 = 1;

const UPPER: i8 = -1;

const EQUAL: i8 = 0;

/// The dense dual active-set solver (see the [module docs](self)).
#[derive(Clone)]
pub(crate) struct DualActiveSet {
    n: usize,
    /// Rows of `A`; rows `m..m + n` are the variable bounds.
    m: usize,
    /// `L` of `P + E = L Lᵀ`, column-major (`l[i + j·n]`), and its transpose (constant after
    /// set-up, shared by clones like `gram`).
    l: std::sync::Arc<[f64]>,
    lt: std::sync::Arc<[f64]>,
    /// Upper triangle of `P`, dense column-major, for objective values (constant, shared).
    p: std::sync::Arc<[f64]>,
    /// `M_i · M_j`, row-major `total × total` (constant after set-up: shared by the clones of
    /// a parallel search, [`Self::clone`]; the largest allocation of the solver).
    gram: std::sync::Arc<[f64]>,
    /// `D_i = L⁻ᵀ M_i` for every row (constant, shared like `gram`).
    d_rows: std::sync::Arc<DRows>,
    /// `|M_i|²`.
    m_norm2: Vec<f64>,
    /// CSR copy of `A` for the feasibility check.
    row_ptr: Vec<usize>,
    col: Vec<usize>,
    val: Vec<f64>,
    /// `1/|M_i|` (the full row, before any elimination): a row's violation in `x` times this is
    /// the distance to it in the metric of the least-distance problem without eliminated
    /// variables, the score of the violation scans (0: an empty row). A row on eliminated
    /// binaries is scored lower than its reduced norm would give (scoring by the reduced norm
    /// saves few iterations, within noise, for a per-row cost in every scan: docs/solver.md).
    inv_mnorm: Vec<f64>,
    /// The runners-up of the last violation scan, and the scaled violation they need.
    runners_up: Vec<usize>,
    runner_up_floor: f64,
    q: Vec<f64>,
    lo: Vec<f64>,
    hi: Vec<f64>,
    /// Proximal weight of each variable ([`EPS_BOXED`], [`EPS_FREE`]): the diagonal of `E`.
    eps: Vec<f64>,
    /// Deadline of the current branch-and-bound solve.
    deadline: Option<std::time::Instant>,
    /// The search's cancel token, checked with the deadline.
    cancel: CancelToken,
    dep_tol: f64,
    /// The binary variables (for the early stop).
    binaries: Vec<usize>,
    /// The coordinates of the certified bound and what it needs of `P` (module docs).
    cert: Certificate,
    /// Which variables are binary (to rebuild `cert`).
    is_binary: Vec<bool>,
    /// Bound slack at which the proximal iterations stop.
    slack_tol: f64,
    /// The last proximal step `x − x̄`.
    d_prev: Vec<f64>,
    /// Working set: row, side, multiplier, target value `b` (in u-space) per position.
    w: Vec<usize>,
    side: Vec<i8>,
    mu: Vec<f64>,
    mu_star: Vec<f64>,
    bw: Vec<f64>,
    /// Cholesky factor of the reduced `M_W M_Wᵀ` (without the eliminated variables' part,
    /// [`Self::schur`]), lower, row-major with stride `n`.
    g: Vec<f64>,
    /// `1 / g[p][p]`: the triangular solves multiply instead of dividing on their dependency
    /// chain, which shortens it.
    ginv: Vec<f64>,
    /// Scratch.
    tmp: Vec<f64>,
    tmp2: Vec<f64>,
    v: Vec<f64>,
    /// `L⁻ᵀ v`.
    y: Vec<f64>,
    x: Vec<f64>,
    /// Primal step direction.
    dx: Vec<f64>,
    xbar: Vec<f64>,
    /// Scratch of [`Self::lagrangian_bound`] (point and gradient).
    lx: Vec<f64>,
    lg: Vec<f64>,
    max_iter: u32,
    /// Fixed-variable elimination (see [`Self::refresh_elimination`]): the variables `P` does
    /// not couple to any other (and in no difference box), which may be eliminated when fixed.
    can_eliminate: Vec<bool>,
    /// The variables `P` couples to no other (`can_eliminate` without the difference boxes).
    uncoupled: Vec<bool>,
    /// Per row (`A`'s, then the variable bounds): its entries on those variables, CSR.
    u_ptr: Vec<usize>,
    u_col: Vec<usize>,
    u_val: Vec<f64>,
    /// Per variable: the rows with an entry on it (its bound row included), CSC.
    uc_ptr: Vec<usize>,
    uc_row: Vec<usize>,
    uc_val: Vec<f64>,
    /// The eliminated variables (fixed by their bounds), as flags and as a list.
    elim: Vec<bool>,
    elim_list: Vec<usize>,
    /// Position of each row in the working set, or [`NOT_IN_W`] (the membership test too).
    pos: Vec<u32>,
    /// The entries of each row of `A` on the variables that are not eliminated, at
    /// `row_ptr[r]..free_end[r]` (in the row's own slot of the CSR layout), and each row's
    /// constant part on the eliminated ones, `Σ a_rj c_j`: the violation scan reads only these.
    free_end: Vec<usize>,
    free_col: Vec<usize>,
    free_val: Vec<f64>,
    row_const: Vec<f64>,
    /// Rows whose split is out of date (an eliminated variable of theirs changed), as flags and
    /// as a list.
    row_dirty: Vec<bool>,
    dirty_rows: Vec<usize>,
    /// Rows without a free entry that hold (within [`PRIMAL_TOL`]): the scan skips them.
    constant_ok: Vec<bool>,
    /// The values the eliminated variables are held at, and whether the row bounds changed
    /// since `constant_ok` was computed.
    elim_val: Vec<f64>,
    rows_stale: bool,
    /// Variables whose elimination changed since the factor was last built from the Gram matrix.
    factor_changes: usize,
    /// Changes of the eliminated set followed by rank-1 changes (tests).
    #[cfg(test)]
    factor_updates: u32,
    /// The variables that joined or left the eliminated set in the current
    /// [`Self::refresh_elimination`].
    elim_changes: Vec<usize>,
    /// Scratch of [`Self::rebuild_working_set`].
    rb_w: Vec<usize>,
    rb_side: Vec<i8>,
    rb_mu: Vec<f64>,
    /// The cut inside a proximal iteration ([`Self::solve`]): the threshold, the bound that
    /// reached it, the dual objective of the least-distance problem (kept up to date by the
    /// steps), the constant that turns it into the proximal objective, and the gap between the
    /// proximal objective and the bound at the last check.
    cut: f64,
    cut_bound: Option<f64>,
    /// A threshold other threads may lower while a solve runs (`f64` bits; a parallel search's
    /// current incumbent, [`Self::set_live_threshold`]).
    live: Option<std::sync::Arc<std::sync::atomic::AtomicU64>>,
    dual_value: f64,
    prox_offset: f64,
    last_gap: f64,
}

/// A change of the eliminated set is followed by rank-1 changes of the working set's factor
/// ([`DualActiveSet::update_factor`]) while the changed variables are at most `1/FACTOR_UPDATE_RATIO`
/// of the working rows, else the factor is rebuilt.
const FACTOR_UPDATE_RATIO: usize = 4;

/// Changed variables followed by rank-1 changes before the factor is built again from the Gram
/// matrix.
const MAX_FACTOR_UPDATES: usize = 32;

/// A downdated pivot below `−DOWNDATE_ROUNDING` times its old square is not rounding: the
/// factor is rebuilt instead.
const DOWNDATE_ROUNDING: f64 = 1e-10;

/// `DualActiveSet::pos` of a row outside the working set.
const NOT_IN_W: u32 = u32::MAX;

/// What the set-up found wrong (the caller keeps clarabel only).
#[derive(Clone, Debug, PartialEq)]
pub(crate) struct NotConvex;

impl DualActiveSet {
    /// Replaces `q`.
    pub(crate) fn set_q(&mut self, q: &[f64]) {
        self.q.copy_from_slice(q);
    }

    /// Replaces the row bounds of `A`.
    pub(crate) fn set_row_bounds(&mut self, lower: &[f64], upper: &[f64]) {
        self.lo[..self.m].copy_from_slice(lower);
        self.hi[..self.m].copy_from_slice(upper);
        self.rows_stale = true;
    }

    /// Sets the bounds of variable `j`.
    pub(crate) fn set_var_bounds(&mut self, j: usize, lo: f64, hi: f64) {
        self.lo[self.m + j] = lo;
        self.hi[self.m + j] = hi;
    }

    /// The rows of the current working set.
    pub(crate) fn working_set(&self) -> &[usize] {
        &self.w
    }

    /// The minimiser of the last solve.
    pub(crate) fn x(&self) -> &[f64] {
        &self.x
    }

    /// The sides (1 lower, −1 upper, 0 equality) and multipliers of the working set.
    pub(crate) fn working_state(&self) -> (&[i8], &[f64]) {
        (&self.side, &self.mu)
    }

    /// Replaces the working set by `rows` with their `sides` and multipliers `mus` (as returned
    /// by [`Self::working_set`] and [`Self::working_state`]; empty `mus` = all zero), factorised
    /// from scratch. Dependent rows and rows whose active bound no longer exists are left out;
    /// `solve` fixes the sides against the current bounds.
    pub(crate) fn load_working_set(&mut self, rows: &[usize], sides: &[i8], mus: &[f64]) {
        self.clear_working_set();
        self.refresh_elimination();
        for (i, &r) in rows.iter().enumerate() {
            if r >= self.lo.len()
                || self.in_working_set(r)
                || self.w.len() >= self.n
                || self.eliminated(r)
            {
                continue;
            }
            let side = sides.get(i).copied().unwrap_or(LOWER);
            let mu = mus.get(i).copied().unwrap_or(0.0);
            if self.schur(r) > self.dependence_threshold(r) {
                self.append(r, side, if mu.is_finite() { mu } else { 0.0 });
            }
        }
    }

    /// Like [`Self::load_working_set`], with each row's side named by its multiplier's sign
    /// (`μ > 0` lower, `μ < 0` upper, an equality either way; `μ = 0` the finite side, lower
    /// first), as [`Self::lagrangian_bound`] reads them.
    pub(crate) fn load_working_set_by_sign(&mut self, rows: &[usize], mus: &[f64]) {
        self.clear_working_set();
        self.refresh_elimination();
        for (&r, &mu) in rows.iter().zip(mus) {
            if r >= self.lo.len()
                || self.in_working_set(r)
                || self.w.len() >= self.n
                || !mu.is_finite()
                || self.eliminated(r)
            {
                continue;
            }
            let (lo, hi) = (self.lo[r], self.hi[r]);
            let side = if lo == hi {
                EQUAL
            } else if (mu > 0.0 || (mu == 0.0 && lo.is_finite())) && lo.is_finite() {
                LOWER
            } else if mu <= 0.0 && hi.is_finite() {
                UPPER
            } else {
                continue;
            };
            if self.schur(r) > self.dependence_threshold(r) {
                self.append(r, side, mu);
            }
        }
    }

    /// Empties the working set.
    pub(crate) fn clear_working_set(&mut self) {
        for &r in &self.w {
            self.pos[r] = NOT_IN_W;
        }
        self.factor_changes = 0;
        self.w.clear();
        self.side.clear();
        self.mu.clear();
        self.bw.clear();
    }

    /// The iteration limit, and every 32 iterations the deadline and the cancel token.
    fn stop(&self, iterations: u32) -> Option<DualStatus> {
        if iterations > self.max_iter {
            return Some(DualStatus::Failed);
        }
        if iterations.is_multiple_of(32)
            && (self.cancel.is_cancelled()
                || self
                    .deadline
                    .is_some_and(|d| std::time::Instant::now() >= d))
        {
            return Some(DualStatus::Interrupted);
        }
        None
    }

    /// Sets the deadline checked inside the iterations (`None`: none).
    /// The bound slack at which the proximal iterations stop (at least [`PROX_SLACK`]); the
    /// branch-and-bound sets it to a small fraction of its gap tolerance, below which a tighter
    /// bound changes nothing.
    pub(crate) fn set_slack_tolerance(&mut self, tol: f64) {
        self.slack_tol = if tol.is_finite() {
            tol.max(PROX_SLACK)
        } else {
            PROX_SLACK
        };
    }

    /// Shares a threshold (`f64` bits, in the units of [`Self::solve`]'s, without `r`) that
    /// another thread may lower during a solve: each cut test and proximal stop uses the
    /// smaller of it and the solve's own threshold. Any value is a valid threshold for the cut
    /// (a bound that reaches a lower threshold still prunes the node).
    pub(crate) fn set_live_threshold(
        &mut self,
        live: std::sync::Arc<std::sync::atomic::AtomicU64>,
    ) {
        self.live = Some(live);
    }

    /// The solve's threshold, lowered to the live one.
    fn current_threshold(&self, threshold: f64) -> f64 {
        match &self.live {
            Some(l) => threshold.min(f64::from_bits(l.load(std::sync::atomic::Ordering::Relaxed))),
            None => threshold,
        }
    }

    pub(crate) fn set_deadline(&mut self, deadline: Option<std::time::Instant>) {
        self.deadline = deadline;
    }

    /// Sets the cancel token checked with the deadline.
    pub(crate) fn set_cancel(&mut self, cancel: CancelToken) {
        self.cancel = cancel;
    }
}
