//! A dense dual active-set QP solver for the branch-and-bound nodes, warm-started from the
//! parent's working set (DESIGN.md §4).
//!
//! Every node QP of one branch-and-bound solve has the same Hessian `P` and constraint matrix `A`;
//! only `q` (per tick) and the bounds (per tick, and the binaries' bounds per node) change. So all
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
//!   `x` directly from the violation measured in `x` (the least-distance targets are ~1e6 on our
//!   ticks, so tiny violations would be lost in their rounding), limited by the first multiplier
//!   that reaches zero (that row leaves). A dependent row is exchanged for the first row whose
//!   multiplier reaches zero; if none does, the node is reported infeasible.
//! - A fixed variable that `P` couples to no other (the binaries of the walking MIQP, once
//!   branching or propagation fixes them) is eliminated instead of being a working row: its
//!   `M_i`, `D_i` entries are `a_ij/√ε_j`, `a_ij/ε_j`, so the Gram matrix of the others loses
//!   `a_ij a_kj/ε_j`, the targets lose its part and `x_j` is held at its value
//!   ([`DualActiveSet::refresh_elimination`]). A quarter of the working rows were such bounds;
//!   without them the triangular solves are half as long (460 benchmark dumps: warm total 4.9 →
//!   3.8 s, active-set iterations −11 %, 10.5 → 9.1 µs each).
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
//! needs 5.8 instead of 2.0 proximal iterations per node QP on the benchmark. The iterations stop
//! once that slack is below a tolerance (at least [`PROX_SLACK`]), or early (see [`DualActiveSet::solve`]) when the exact value cannot change
//! what branch-and-bound does with the node. The branch-and-bound does not take an infeasibility
//! report of this solver as a proof (ill-conditioned working sets meet certificates that are
//! rounding) and has clarabel decide; the random-QP test below and `tests/tests/node_solvers.rs`
//! cross-check it with clarabel.
//!
//! After [`DualActiveSet::new`] nothing here allocates. Memory: `(m + n)²` floats for the Gram
//! matrix (5.0 MB for the shipped 1.0 s horizon), and `(m + n)·n` for the `D_i` (0.8 MB; the
//! sparse copy of the few-nonzero `D_i` rows is a few kB).

use nalgebra::DMatrix;

use super::problem::Problem;
use super::{CancelToken, DifferenceBox};

/// Proximal weights `ε_j`: the proximal term is `½(x − x̄)ᵀE(x − x̄)`, `E = diag(ε_j)`, with
/// [`EPS_BOXED`] on the variables with a finite box (binaries, support-box corners, swing-foot
/// memories) and [`EPS_FREE`] on the others (the jerks). Any positive weights give a strictly
/// convex proximal problem (`P` is positive semidefinite) and a valid bound; they decide how
/// fast the slack shrinks and how well the least-distance problem is conditioned.
///
/// The slack's free part is `½ e_Fᵀ P_FF⁻¹ e_F` with `e_F = ε_F d_F`, and the jerks' curvature
/// (their regulariser, through the condensed CoM) is ~1e-5 along the faces of our ticks: with one
/// weight 1e-4 for all, successive proximal steps shrank only by `ε/(ε + λ)` ≈ 0.85, a region
/// QP far above the threshold ran whole proximal iterations before its bound could cut it, and a
/// smaller single weight conditioned the boxed coordinates worse (false infeasibility reports,
/// clarabel fallbacks). Measured on the 460 benchmark ticks (`controller bench`, warm / cold
/// active-set iterations, clarabel solves):
///
/// | `EPS_BOXED` | `EPS_FREE` | iterations | clarabel |
/// |---|---|---|---|
/// | 1e-4 | 1e-4 (one weight) | 208 k / 579 k | 1 / 6 |
/// | 1e-4 | 1e-5 | 155 k / 486 k | 0 / 14 |
/// | 1e-4 | 1e-6 | 157 k / 498 k | 0 / 4 |
/// | 1e-4 | 0 | 160 k / 508 k | 1 / 15 |
/// | 5e-5 | 1e-6 | 157 k / 499 k | 0 / 8 |
/// | 2e-4 | 1e-6 | 159 k / 482 k | 0 / 1 |
/// | 4e-4 | 1e-6 | 153 k / 484 k | 0 / 0 |
/// | 1e-3 | 1e-6 | 161 k / 509 k | 0 / 3 |
/// | 4e-4 | 1e-7 | 157 k / 489 k | 0 / 0 |
/// | **4e-4** | **1e-5** | **152 k / 474 k** | **0 / 6** |
///
/// Proximal iterations per warm tick went from 26.8 to about 14. 1e-5 rather than 1e-6 on the
/// jerks for the longer horizons: the 2.0 s horizon with 0.2 s slots (`bench/scaling.sh`), walk
/// in closed loop, has 80/80 ticks certified and a 0.55 s maximum at 1e-5 (one weight 1e-4:
/// 80/80, 0.71 s), but 79/80 and 1.24 s at 1e-6 (a leaf where clarabel failed too). Earlier,
/// with one weight (before the difference boxes, `bench/README.md`): 1e-4: p50 9.6 ms, p99
/// 453 ms, 8 clarabel solves in all; 3e-5 and below: cold ticks up to 2.8 s (false
/// infeasibility reports).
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
/// Measured: multipliers of 1e10–1e11 on nearly dependent working sets let the bound exceed the
/// node's optimum by 1e-6 relative (2 of 16 000 node QPs of `tests/tests/node_solvers.rs`).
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
    /// a parallel search, [`Self::clone`]; 5 MB on the shipped problem).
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
    /// binaries is scored lower than its reduced norm would give (measured: scoring by the
    /// reduced norm saves 2 % more iterations, for a per-row cost in every scan).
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
    /// chain (walk_forward cold: 14.9 → 14.2 s).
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
    /// Factors `P + E` and computes every `M_i`. Fails if `P + E` is not positive definite
    /// (`P` not positive semidefinite), or if `P` is not positive definite on the variables
    /// without a finite box (no certified bound: see the module docs).
    pub(crate) fn new(problem: &Problem) -> Result<Self, NotConvex> {
        let n = problem.n;
        let m = problem.m();
        let total = m + n;
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut p = vec![0.0; n * n];
        for (i, j, v) in problem.p.triplets() {
            h[(i, j)] += v;
            if i != j {
                h[(j, i)] += v;
            }
            p[i + j * n] += v;
        }
        let mut is_binary = vec![false; n];
        for &b in &problem.binary {
            is_binary[b] = true;
        }
        // Boxed as in the certificate: a binary (whatever bounds it was given, it lies in
        // [0, 1]) or two finite bounds.
        let eps: Vec<f64> = (0..n)
            .map(|j| {
                let boxed = is_binary[j]
                    || (problem.var_lower[j].is_finite() && problem.var_upper[j].is_finite());
                if boxed {
                    EPS_BOXED
                } else {
                    EPS_FREE
                }
            })
            .collect();
        for i in 0..n {
            h[(i, i)] += eps[i];
        }
        let chol = nalgebra::Cholesky::new(h).ok_or(NotConvex)?;
        let lmat = chol.l();
        let l: Vec<f64> = lmat.as_slice().to_vec();
        let lt: Vec<f64> = lmat.transpose().as_slice().to_vec();

        // CSR of A.
        let mut counts = vec![0usize; m + 1];
        for (i, _, _) in problem.a.triplets() {
            counts[i + 1] += 1;
        }
        for i in 0..m {
            counts[i + 1] += counts[i];
        }
        let row_ptr = counts.clone();
        let nnz = row_ptr[m];
        let mut fill = row_ptr.clone();
        let mut col = vec![0usize; nnz];
        let mut val = vec![0.0; nnz];
        for (i, j, v) in problem.a.triplets() {
            col[fill[i]] = j;
            val[fill[i]] = v;
            fill[i] += 1;
        }
        // M_i = L⁻¹ a_i by forward substitution.
        let mut mt = vec![0.0; total * n];
        let mut m_norm2 = vec![0.0; total];
        let mut rhs = vec![0.0; n];
        for i in 0..total {
            rhs.fill(0.0);
            if i < m {
                for k in row_ptr[i]..row_ptr[i + 1] {
                    rhs[col[k]] = val[k];
                }
            } else {
                rhs[i - m] = 1.0;
            }
            let out = &mut mt[i * n..(i + 1) * n];
            forward(&lt, n, &rhs, out);
            m_norm2[i] = out.iter().map(|v| v * v).sum();
        }
        // Scores by the least-distance metric rather than by `|a_i|` (Euclidean in `x`): the
        // jerks' rows are far longer there, and the order picks fewer rows that leave again.
        // Measured on the 460 benchmark ticks: active-set iterations warm 152 k → 148 k, cold
        // 474 k → 460 k, nodes 7 427 → 7 400 warm and 13 430 → 13 416 cold in all.
        let inv_mnorm: Vec<f64> = m_norm2
            .iter()
            .map(|&s| if s > 0.0 { 1.0 / s.sqrt() } else { 0.0 })
            .collect();

        // Gram matrix of all rows (M_i · M_j = a_i (P + E)⁻¹ a_jᵀ) and D_i = L⁻ᵀ M_i =
        // (P + E)⁻¹ a_iᵀ: an iteration then needs no dot product or triangular solve of length n.
        let mut gram = vec![0.0; total * total];
        for i in 0..total {
            for j in i..total {
                let g = dot(&mt[i * n..(i + 1) * n], &mt[j * n..(j + 1) * n]);
                gram[i * total + j] = g;
                gram[j * total + i] = g;
            }
        }
        let mut dmat = vec![0.0; total * n];
        for i in 0..total {
            let (src, dst) = (&mt[i * n..(i + 1) * n], &mut dmat[i * n..(i + 1) * n]);
            backward(&l, n, src, dst);
        }
        let d_rows = DRows::new(dmat, n);

        // The certified bound (module docs) needs P positive definite on the variables without
        // a finite box.
        let cert = Certificate::new(
            &p,
            n,
            &problem.var_lower,
            &problem.var_upper,
            &is_binary,
            &[],
        )?;

        let mut lo = vec![f64::NEG_INFINITY; total];
        let mut hi = vec![f64::INFINITY; total];
        lo[..m].copy_from_slice(&problem.lower);
        hi[..m].copy_from_slice(&problem.upper);
        lo[m..].copy_from_slice(&problem.var_lower);
        hi[m..].copy_from_slice(&problem.var_upper);
        for &b in &problem.binary {
            lo[m + b] = lo[m + b].max(0.0);
            hi[m + b] = hi[m + b].min(1.0);
        }
        // Variables P does not couple: their column of P is zero, so that L has √ε_j e_j there and
        // M_i, D_i are a_ij/√ε_j, a_ij/ε_j on them (fixed-variable elimination).
        let mut can_eliminate = vec![true; n];
        for j in 0..n {
            for i in 0..n {
                let v = if i <= j { p[i + j * n] } else { p[j + i * n] };
                if v != 0.0 {
                    can_eliminate[j] = false;
                    can_eliminate[i] = false;
                }
            }
        }
        let (mut u_ptr, mut u_col, mut u_val) = (vec![0usize; total + 1], Vec::new(), Vec::new());
        for r in 0..total {
            if r < m {
                for k in row_ptr[r]..row_ptr[r + 1] {
                    if can_eliminate[col[k]] {
                        u_col.push(col[k]);
                        u_val.push(val[k]);
                    }
                }
            } else if can_eliminate[r - m] {
                u_col.push(r - m);
                u_val.push(1.0);
            }
            u_ptr[r + 1] = u_col.len();
        }
        let mut uc_ptr = vec![0usize; n + 1];
        for &j in &u_col {
            uc_ptr[j + 1] += 1;
        }
        for j in 0..n {
            uc_ptr[j + 1] += uc_ptr[j];
        }
        let (mut uc_row, mut uc_val) = (vec![0usize; u_col.len()], vec![0.0; u_col.len()]);
        let mut at = uc_ptr.clone();
        for r in 0..total {
            for k in u_ptr[r]..u_ptr[r + 1] {
                let j = u_col[k];
                uc_row[at[j]] = r;
                uc_val[at[j]] = u_val[k];
                at[j] += 1;
            }
        }
        let (free_end, free_col, free_val) = (row_ptr[1..].to_vec(), col.clone(), val.clone());
        Ok(DualActiveSet {
            n,
            m,
            l: l.into(),
            lt: lt.into(),
            p: p.into(),
            gram: gram.into(),
            d_rows: std::sync::Arc::new(d_rows),
            m_norm2,
            row_ptr,
            col,
            val,
            inv_mnorm,
            runners_up: Vec::with_capacity(PRICING_CANDIDATES),
            runner_up_floor: f64::INFINITY,
            q: problem.q.clone(),
            lo,
            hi,
            binaries: problem.binary.clone(),
            d_prev: vec![0.0; n],
            slack_tol: PROX_SLACK,
            cert,
            is_binary,
            eps,
            deadline: None,
            cancel: CancelToken::new(),
            dep_tol: DEP_TOL,
            w: Vec::with_capacity(n),
            side: Vec::with_capacity(n),
            mu: Vec::with_capacity(n),
            mu_star: vec![0.0; n],
            bw: Vec::with_capacity(n),
            g: vec![0.0; n * n],
            ginv: vec![0.0; n],
            tmp: vec![0.0; n],
            tmp2: vec![0.0; n],
            v: vec![0.0; n],
            y: vec![0.0; n],
            x: vec![0.0; n],
            dx: vec![0.0; n],
            xbar: vec![0.0; n],
            lx: vec![0.0; n],
            lg: vec![0.0; n],
            max_iter: (10 * (total + n)) as u32,
            uncoupled: can_eliminate.clone(),
            can_eliminate,
            u_ptr,
            u_col,
            u_val,
            uc_ptr,
            uc_row,
            uc_val,
            elim: vec![false; n],
            elim_list: Vec::with_capacity(n),
            pos: vec![NOT_IN_W; total],
            free_end,
            free_col,
            free_val,
            row_dirty: vec![false; m],
            dirty_rows: Vec::with_capacity(m),
            row_const: vec![0.0; m],
            constant_ok: vec![false; m],
            elim_val: vec![0.0; n],
            rows_stale: false,
            elim_changes: Vec::with_capacity(n),
            factor_changes: 0,
            #[cfg(test)]
            factor_updates: 0,
            rb_w: Vec::with_capacity(n),
            rb_side: Vec::with_capacity(n),
            rb_mu: Vec::with_capacity(n),
            cut: f64::INFINITY,
            cut_bound: None,
            live: None,
            dual_value: 0.0,
            prox_offset: 0.0,
            last_gap: 0.0,
        })
    }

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

    /// Solves the QP with the current data, from the current working set and multipliers, with
    /// `x0` as the first proximal centre.
    ///
    /// The proximal iterations stop early, with the valid bound of the current iterate, when that
    /// bound already reaches `threshold` (the node will be pruned), or when the iterate is
    /// feasible with an objective below `threshold` and a binary farther than `int_tol` from 0
    /// and 1 (the node cannot be pruned, whatever the exact optimum: it will be branched on).
    /// Integral iterates are converged, since they may close their subtree. An `x0` with a
    /// non-finite entry is replaced by the origin (any centre gives a valid bound).
    ///
    /// The solve is also *cut* inside a proximal iteration (`cut` in the result), when the
    /// Lagrangian bound of an intermediate working set already reaches `threshold`. After each
    /// row that joins the working set, the iterate `x` minimises the proximal objective with
    /// the working rows as equalities, so its proximal objective is the dual objective of the
    /// least-distance problem, which the steps keep up to date at O(1) cost; the bound
    /// ([`Self::lagrangian_bound`] of the working set at `x`, O(n²)) is computed only when that
    /// objective minus `½(x − x̄)ᵀE(x − x̄)` and minus the gap of the last check reaches the threshold.
    /// Measured on walk_forward and push_forward_080N (`valgrind --tool=callgrind`, the
    /// branch-and-bound solves of `controller bench`, cold and warm): 81.1 → 73.8 G
    /// instructions, active-set iterations on the 460 benchmark ticks 411 k → 346 k warm,
    /// 691 k → 615 k cold.
    pub(crate) fn solve(&mut self, x0: &[f64], threshold: f64, int_tol: f64) -> DualResult {
        let mut res = DualResult {
            status: DualStatus::Failed,
            bound: f64::NEG_INFINITY,
            iterations: 0,
            outer: 0,
            cut: false,
        };
        if x0.iter().all(|v| v.is_finite()) {
            self.xbar.copy_from_slice(x0);
        } else {
            self.xbar.fill(0.0);
        }
        self.refresh_elimination();
        self.fix_sides();
        self.cut = threshold;
        self.cut_bound = None;
        let n = self.n;
        let mut plain_last = false;
        loop {
            res.outer += 1;
            // v = L⁻¹ (q − E x̄).
            for j in 0..n {
                self.tmp[j] = self.q[j] - self.eps[j] * self.xbar[j];
            }
            forward(&self.lt, n, &self.tmp, &mut self.v);
            // y = L⁻ᵀ v = (P + E)⁻¹ (q − E x̄), so that M_r·v = a_r·y (sparse) in the targets.
            backward(&self.l, n, &self.v, &mut self.y);
            for p in 0..self.w.len() {
                self.bw[p] = self.target(self.w[p], self.side[p]);
            }
            self.prox_offset = self.prox_offset();
            match self.inner(&mut res.iterations) {
                DualStatus::Solved if self.cut_bound.is_some() => {
                    res.status = DualStatus::Solved;
                    res.cut = true;
                    res.bound = self.cut_bound.unwrap_or(f64::NEG_INFINITY);
                    return res;
                }
                DualStatus::Solved => {}
                s => {
                    res.status = s;
                    return res;
                }
            }
            let slack = self.bound_slack();
            let f = self.objective();
            if !f.is_finite() || !slack.is_finite() {
                return res;
            }
            let threshold = self.current_threshold(threshold);
            let fractional = || {
                self.binaries
                    .iter()
                    .any(|&j| (self.x[j] - self.x[j].round()).abs() > int_tol)
            };
            if slack <= self.slack_tol
                || res.outer >= MAX_OUTER
                || f - slack >= threshold
                || (f < threshold && fractional())
            {
                res.status = DualStatus::Solved;
                res.bound = f - slack;
                return res;
            }
            self.next_centre(&mut plain_last);
        }
    }

    /// The certified slack `f(x) − bound` of the exact proximal minimiser `x = x()` with centre
    /// `x̄` (module docs), in the coordinates `ζ` of [`Certificate`]:
    /// `½·e_Fᵀ P_FF⁻¹ e_F + Σ_B max(g_c(l_c − ζ_c), g_c(u_c − ζ_c))` with `e = Tᵀ(E(x − x̄) −
    /// Σ_wrong μ_p a_p)`, `g = e_B − P_BF P_FF⁻¹ e_F`. Infinite when a needed bound is missing.
    fn bound_slack(&mut self) -> f64 {
        // e = E(x − x̄) − Σ μ_p a_p over the working rows whose multiplier has the wrong sign
        // (within the tolerance `inner` accepts): x minimises f + eᵀx over the node's set
        // exactly, with the remaining multipliers, so e takes the place of Ed (module docs).
        for j in 0..self.n {
            self.tmp[j] = self.eps[j] * (self.x[j] - self.xbar[j]);
        }
        for p in 0..self.w.len() {
            let mu = self.mu[p];
            if self.side[p] == EQUAL || f64::from(self.side[p]) * mu >= 0.0 {
                continue;
            }
            let r = self.w[p];
            if r < self.m {
                for k in self.row_ptr[r]..self.row_ptr[r + 1] {
                    self.tmp[self.col[k]] -= mu * self.val[k];
                }
            } else {
                self.tmp[r - self.m] -= mu;
            }
        }
        let m = self.m;
        self.cert
            .slack(&self.tmp, &self.x, &self.lo[m..], &self.hi[m..])
    }

    /// A lower bound on the current node QP's optimum (current `q` and bounds; without `r`)
    /// from any multipliers: weak duality, `f* ≥ min_{x in the box} f(x) − Σ_p μ_p (a_p·x − c_p)`
    /// with `c_p` the bound of row `p` on the side its multiplier's sign names (`μ > 0`: lower,
    /// `μ < 0`: upper; either on an equality; a multiplier whose bound does not exist is left
    /// out). The minimum is bounded from below as in the certified bound (module docs), around
    /// `xbar` with its boxed coordinates clipped into the node's box: exact over the free
    /// coordinates, linear over the boxed ones. Valid for every `rows`, `mus` and `xbar`; tight
    /// when they are the node's own multipliers and minimiser. `rows` index `A`'s rows and then
    /// the variable bounds (`m + j`), as the working set does. Does not touch the solver's state.
    pub(crate) fn lagrangian_bound(&mut self, xbar: &[f64], rows: &[usize], mus: &[f64]) -> f64 {
        let (n, m) = (self.n, self.m);
        let x = &mut self.lx;
        for j in 0..n {
            let v = if xbar[j].is_finite() { xbar[j] } else { 0.0 };
            let (lo, hi) = (self.lo[m + j], self.hi[m + j]);
            x[j] = if lo.is_finite() && hi.is_finite() {
                v.clamp(lo, hi)
            } else {
                v
            };
        }
        // grad = P x + q (P: dense upper triangle, column-major).
        let grad = &mut self.lg;
        grad.copy_from_slice(&self.q);
        let mut quad = 0.0;
        for j in 0..n {
            let colp = &self.p[j * n..j * n + j + 1];
            let mut s = 0.0;
            for i in 0..j {
                s += colp[i] * x[i];
                grad[i] += colp[i] * x[j];
            }
            grad[j] += s + colp[j] * x[j];
            quad += x[j] * (s + 0.5 * colp[j] * x[j]);
        }
        let mut lag = quad + dot(&self.q, x);
        // Size of the terms that cancel in `lag`, for the rounding margin below.
        let mut scale = lag.abs();
        for (&r, &mu) in rows.iter().zip(mus) {
            // Multipliers this large come from nearly dependent rows: their terms would cancel
            // to well beyond the gap's precision (leaving one out is always valid).
            if r >= m + n || mu == 0.0 || !mu.is_finite() || mu.abs() > MAX_CARRIED_MULTIPLIER {
                continue;
            }
            let (lo, hi) = (self.lo[r], self.hi[r]);
            let c = if lo == hi || (mu > 0.0 && lo.is_finite()) {
                lo
            } else if mu < 0.0 && hi.is_finite() {
                hi
            } else {
                continue;
            };
            if r < m {
                let mut v = 0.0;
                for k in self.row_ptr[r]..self.row_ptr[r + 1] {
                    v += self.val[k] * x[self.col[k]];
                    grad[self.col[k]] -= mu * self.val[k];
                }
                lag -= mu * (v - c);
                scale += (mu * v).abs() + (mu * c).abs();
            } else {
                lag -= mu * (x[r - m] - c);
                scale += (mu * x[r - m]).abs() + (mu * c).abs();
                grad[r - m] -= mu;
            }
        }
        // min_z L(x + z) ≥ L(x) − slack(e = −∇L(x)).
        for g in grad.iter_mut() {
            *g = -*g;
        }
        let slack = self.cert.slack(grad, x, &self.lo[m..], &self.hi[m..]);
        if lag.is_finite() && slack.is_finite() {
            // Rounding: a few ulps of every term summed.
            lag - slack - 1e-13 * (scale + slack)
        } else {
            f64::NEG_INFINITY
        }
    }

    /// Declares implied bounds on differences of variables, `lower ≤ x_i − x_j ≤ upper` for
    /// every feasible `x`: the certified bound then works in the coordinates
    /// `(x_i + x_j)/2` (free, with the curvature `P` gives it) and `x_i − x_j` (in its box)
    /// instead of `x_i`, `x_j` in their boxes, which is much tighter when the boxes of `x_i`
    /// and `x_j` are wide and their difference is not. The caller vouches for the bounds.
    /// Fails (the previous coordinates are kept) if `P` is not positive definite on the free
    /// coordinates.
    pub(crate) fn set_difference_boxes(
        &mut self,
        pairs: &[DifferenceBox],
    ) -> Result<(), NotConvex> {
        let cert = Certificate::new(
            &self.p,
            self.n,
            &self.lo[self.m..],
            &self.hi[self.m..],
            &self.is_binary,
            pairs,
        )?;
        self.cert = cert;
        self.can_eliminate.copy_from_slice(&self.uncoupled);
        for b in pairs {
            for j in [b.i, b.j] {
                if j < self.n {
                    self.can_eliminate[j] = false;
                }
            }
        }
        Ok(())
    }

    /// The next proximal centre. With the working set settled, the proximal iterates converge
    /// linearly, `d_{k+1} ≈ ρ d_k`, `ρ = ε/(ε + λ)` for the direction of smallest curvature `λ`
    /// along the face relative to its weight `ε` (≈ 0.85 on walking ticks with one weight 1e-4
    /// for all variables: the jerk regulariser is tiny; see [`EPS_BOXED`]), so after a plain step the
    /// centre is extrapolated to the limit of that geometric sequence, `x + ρ/(1 − ρ)·d`
    /// (Aitken). Any centre gives a valid bound, so this only changes how fast the slack
    /// shrinks.
    fn next_centre(&mut self, plain_last: &mut bool) {
        let n = self.n;
        let (mut num, mut den) = (0.0, 0.0);
        for j in 0..n {
            let d = self.x[j] - self.xbar[j];
            num += d * self.d_prev[j];
            den += self.d_prev[j] * self.d_prev[j];
            self.d_prev[j] = d;
        }
        let rho = if *plain_last && den > 0.0 {
            num / den
        } else {
            0.0
        };
        if (EXTRAPOLATE_MIN_RHO..EXTRAPOLATE_MAX_RHO).contains(&rho) {
            let omega = rho / (1.0 - rho);
            for j in 0..n {
                self.xbar[j] = self.x[j] + omega * self.d_prev[j];
            }
            *plain_last = false;
        } else {
            self.xbar.copy_from_slice(&self.x);
            *plain_last = true;
        }
    }

    /// The proximal objective `½xᵀPx + qᵀx + ½(x − x̄)ᵀE(x − x̄)` of an `x` whose least-distance
    /// point is `u` is `½|u|² + c` with this `c` (current `v` and `x̄`): on the free variables
    /// `½|u|² = ½xᵀ(P + E)x + (q − Ex̄)ᵀx + ½|v|²`, and an eliminated variable (uncoupled, at
    /// `c_j`) adds `q_j c_j + ε_j/2·(c_j − x̄_j)²`.
    fn prox_offset(&self) -> f64 {
        let mut c = 0.0;
        for j in 0..self.n {
            if self.elim[j] {
                let cj = self.lo[self.m + j];
                c += self.q[j] * cj + 0.5 * self.eps[j] * (cj - self.xbar[j]).powi(2);
            } else {
                c += 0.5 * (self.eps[j] * self.xbar[j] * self.xbar[j] - self.v[j] * self.v[j]);
            }
        }
        c
    }

    /// The cut test of [`Self::solve`] at an iterate whose working rows hold: the Lagrangian
    /// bound of the working set at `x`, if it reaches the threshold (`None` otherwise). It is
    /// computed only when a cheap estimate passes: `f(x)`, the proximal objective minus
    /// `½(x − x̄)ᵀE(x − x̄)`, less the gap between the two at the last test (the bound is at most
    /// `f(x)` when `x` is in the variable box; an estimate, so it may skip a cut that would
    /// succeed, which costs iterations, never validity).
    fn cut_test(&mut self) -> Option<f64> {
        self.cut = self.current_threshold(self.cut);
        if !self.cut.is_finite() {
            return None;
        }
        let mut d2 = 0.0;
        for ((x, xbar), e) in self.x.iter().zip(&self.xbar).zip(&self.eps) {
            d2 += e * (x - xbar) * (x - xbar);
        }
        let f = self.dual_value + self.prox_offset - 0.5 * d2;
        // The dual objective is a running sum of terms ~1e12 on our ticks: a relative margin.
        let margin = 1e-9 * (self.dual_value.abs() + self.prox_offset.abs());
        if f - self.last_gap < self.cut - margin {
            return None;
        }
        // `lagrangian_bound` reads the point and the rows from its arguments; the working set
        // is lent to it (moving the vectors allocates nothing).
        let (x, w, mu) = (
            std::mem::take(&mut self.x),
            std::mem::take(&mut self.w),
            std::mem::take(&mut self.mu),
        );
        let lb = self.lagrangian_bound(&x, &w, &mu);
        (self.x, self.w, self.mu) = (x, w, mu);
        // Until the proximal objective has risen by as much again, the next test would fail too.
        self.last_gap = (f - lb).max(0.0);
        (lb >= self.cut).then_some(lb)
    }

    /// `½xᵀPx + qᵀx` at `x()`.
    fn objective(&self) -> f64 {
        let n = self.n;
        let x = &self.x;
        let mut f = 0.0;
        for j in 0..n {
            let colp = &self.p[j * n..j * n + j + 1];
            let mut s = 0.5 * colp[j] * x[j];
            for i in 0..j {
                s += colp[i] * x[i];
            }
            f += x[j] * s + self.q[j] * x[j];
        }
        f
    }

    /// After a bound change: equalities become free-sign, sides whose bound vanished are dropped.
    fn fix_sides(&mut self) {
        let mut p = 0;
        while p < self.w.len() {
            let r = self.w[p];
            let (lo, hi) = (self.lo[r], self.hi[r]);
            let side = if lo == hi {
                EQUAL
            } else {
                match self.side[p] {
                    LOWER if lo.is_finite() => LOWER,
                    UPPER if hi.is_finite() => UPPER,
                    _ => {
                        // A former equality, or a bound that vanished: pick by the multiplier.
                        if self.mu[p] > 0.0 && lo.is_finite() {
                            LOWER
                        } else if self.mu[p] < 0.0 && hi.is_finite() {
                            UPPER
                        } else if self.mu[p] == 0.0 && lo.is_finite() {
                            LOWER
                        } else if self.mu[p] == 0.0 && hi.is_finite() {
                            UPPER
                        } else {
                            self.mu[p] = 0.0;
                            self.remove(p);
                            continue;
                        }
                    }
                }
            };
            self.side[p] = side;
            p += 1;
        }
    }

    /// The least-distance target `b` of row `r` on `side` (with the current `v`).
    fn target(&self, r: usize, side: i8) -> f64 {
        let bound = if side == UPPER {
            self.hi[r]
        } else {
            self.lo[r]
        };
        // Eliminated variables: their part of the row is the constant a_rj·c_j (moved to the
        // bound), and their part of M_r·v (a_rj·y_j) is not in the reduced problem.
        bound - self.fixed_part(r) + self.free_row_at(r, &self.y)
    }

    /// The fixed part `Σ a_rj c_j` of row `r` on the eliminated variables.
    fn fixed_part(&self, r: usize) -> f64 {
        if r < self.m {
            self.row_const[r]
        } else {
            // Bound rows of eliminated variables are never used.
            0.0
        }
    }

    /// `|M_r|²` without the eliminated variables.
    fn mnorm2(&self, r: usize) -> f64 {
        // A row on eliminated variables only is constant: exactly no norm (the subtraction
        // below would leave rounding, and such a row must never join the working set).
        let constant = if r < self.m {
            self.free_end[r] == self.row_ptr[r]
        } else {
            self.elim[r - self.m]
        };
        if constant {
            return 0.0;
        }
        let mut s = self.m_norm2[r];
        for k in self.u_ptr[r]..self.u_ptr[r + 1] {
            if self.elim[self.u_col[k]] {
                s -= self.u_val[k] * self.u_val[k] / self.eps[self.u_col[k]];
            }
        }
        s.max(0.0)
    }

    /// The Schur complement a row needs to join the working set: [`DEP_TOL`] of its norm
    /// without the eliminated variables, and at least a rounding margin of its full norm (the
    /// reduced Gram entries are differences of the full ones, exact only to their rounding).
    fn dependence_threshold(&self, r: usize) -> f64 {
        (self.dep_tol * self.mnorm2(r)).max(REDUCED_ROUNDING * self.m_norm2[r])
    }

    /// Whether row `r` is in the working set.
    fn in_working_set(&self, r: usize) -> bool {
        self.pos[r] != NOT_IN_W
    }

    /// Whether `r` is the bound row of an eliminated variable.
    fn eliminated(&self, r: usize) -> bool {
        r >= self.m && self.elim[r - self.m]
    }

    /// Fixed-variable elimination (module docs). A variable that `P` couples to no other has
    /// `M_i = a_ij/√ε_j`, `D_i = a_ij/ε_j` on it, so when its bounds fix it at `c_j` it can leave
    /// the least-distance problem: its row of the working set goes, the Gram matrix loses
    /// `a_ij a_kj/ε_j` ([`Self::schur`]), the targets lose its part ([`Self::target`]) and `x_j`
    /// is held at `c_j`. The walking MIQP's binaries are such variables: at an average node a
    /// quarter of the working rows were their bounds. Recomputes the set from the current
    /// bounds; when it changed, the working set's factor follows it by rank-1 changes
    /// ([`Self::update_factor`]; walk_forward, callgrind: `refresh_elimination` 2.4 → 1.3 G
    /// instructions, `BranchAndBound::solve` 23.2 → 21.9 G; on the 460 benchmark ticks the same
    /// warm nodes, 7 more cold of 13 416, iterations +0.3 %: rounding), or is
    /// factorised again without those rows ([`Self::rebuild_working_set`]). Only the
    /// rows with an entry on a variable whose elimination or value changed are split again
    /// (walk_forward, callgrind: `refresh_elimination` without the refactorisation 1.8 → 0.7 G
    /// instructions against splitting every row, `BranchAndBound::solve` 44.2 → 41.9 G).
    fn refresh_elimination(&mut self) {
        let m = self.m;
        let mut changed = false;
        for j in 0..self.n {
            let fixed = self.can_eliminate[j] && self.lo[m + j] == self.hi[m + j];
            let moved = fixed && self.elim_val[j] != self.lo[m + j];
            if fixed == self.elim[j] && !moved {
                continue;
            }
            if fixed != self.elim[j] {
                changed = true;
                self.elim_changes.push(j);
            }
            self.elim[j] = fixed;
            if fixed {
                self.elim_val[j] = self.lo[m + j];
            }
            for c in self.uc_ptr[j]..self.uc_ptr[j + 1] {
                let r = self.uc_row[c];
                if r < m && !self.row_dirty[r] {
                    self.row_dirty[r] = true;
                    self.dirty_rows.push(r);
                }
            }
        }
        if changed {
            self.elim_list.clear();
            for j in 0..self.n {
                if self.elim[j] {
                    self.elim_list.push(j);
                }
            }
        }
        let mut dirty = std::mem::take(&mut self.dirty_rows);
        for &r in &dirty {
            self.row_dirty[r] = false;
            self.split_row(r);
        }
        dirty.clear();
        self.dirty_rows = dirty;
        if std::mem::take(&mut self.rows_stale) {
            for r in 0..m {
                self.constant_ok[r] = self.constant_holds(r);
            }
        }
        let mut changes = std::mem::take(&mut self.elim_changes);
        if changed && !self.w.is_empty() {
            if self.update_factor(&changes) {
                #[cfg(test)]
                {
                    self.factor_updates += 1;
                }
            } else {
                self.rebuild_working_set();
            }
        }
        changes.clear();
        self.elim_changes = changes;
    }

    /// Follows a change of the eliminated set in the working set's factor by rank-1 changes
    /// instead of a refactorisation: a variable `j` that left the set adds `c cᵀ/ε_j` to the
    /// reduced Gram matrix of the working rows (`c_p = a_{w_p j}`), one that joined drops its
    /// bound row (if working) and subtracts `c cᵀ/ε_j`. Each costs O(|W|²) from the first
    /// working row on `j`, against O(|W|³) for [`Self::rebuild_working_set`]. Rows that become
    /// constant or dependent leave the working set ([`Self::rank_one`]), as the refactorisation
    /// drops them. Returns false (the factor is then to be rebuilt) when there are too many
    /// changes for that to pay, when [`MAX_FACTOR_UPDATES`] variables have changed since the
    /// factor was last built (rounding accumulates over a dive), or when a pivot comes out
    /// negative beyond rounding.
    fn update_factor(&mut self, changes: &[usize]) -> bool {
        self.factor_changes += changes.len();
        if changes.len() * FACTOR_UPDATE_RATIO > self.w.len()
            || self.factor_changes > MAX_FACTOR_UPDATES
        {
            return false;
        }
        let m = self.m;
        // Rows left on eliminated variables only are constant: they leave, as the
        // refactorisation drops them (no Schur complement).
        let mut p = 0;
        while p < self.w.len() {
            let r = self.w[p];
            if r < m && self.free_end[r] == self.row_ptr[r] {
                self.remove(p);
            } else {
                p += 1;
            }
        }
        // Updates first (they keep the factor positive definite), then the downdates.
        for pass in [false, true] {
            for &j in changes {
                if self.elim[j] != pass {
                    continue;
                }
                if pass {
                    let p = self.pos[m + j];
                    if p != NOT_IN_W {
                        self.remove(p as usize);
                    }
                }
                let scale = 1.0 / self.eps[j].sqrt();
                let nw = self.w.len();
                self.tmp[..nw].fill(0.0);
                let mut first = nw;
                for c in self.uc_ptr[j]..self.uc_ptr[j + 1] {
                    let p = self.pos[self.uc_row[c]];
                    if p != NOT_IN_W {
                        let p = p as usize;
                        self.tmp[p] = self.uc_val[c] * scale;
                        first = first.min(p);
                    }
                }
                if !self.rank_one(first, if pass { -1.0 } else { 1.0 }) {
                    return false;
                }
            }
        }
        true
    }

    /// `G_W ± v vᵀ` in the factor of the working set, `v` in `tmp` (zero before `first`;
    /// overwritten). A working row whose pivot falls to its [`Self::dependence_threshold`]
    /// (dependent on the rows before it once the change is made: the two sides of a big-M pair
    /// whose binary became fixed) leaves the working set, as the refactorisation would drop it;
    /// the update goes on in the factor without it (deleting the row and restoring the
    /// triangle by rotations of the later columns, [`Self::remove`], leaves the rest of the
    /// update the same). False when a pivot is negative beyond rounding (the factor is then to
    /// be rebuilt).
    fn rank_one(&mut self, first: usize, sign: f64) -> bool {
        let n = self.n;
        let mut k = first;
        while k < self.w.len() {
            let nw = self.w.len();
            let vk = self.tmp[k];
            if vk == 0.0 {
                k += 1;
                continue;
            }
            let lkk = self.g[k * n + k];
            let r2 = lkk * lkk + sign * vk * vk;
            if r2.is_nan() {
                return false;
            }
            if r2 <= self.dependence_threshold(self.w[k]) {
                if r2 < -DOWNDATE_ROUNDING * lkk * lkk {
                    return false;
                }
                self.remove(k);
                self.tmp.copy_within(k + 1..nw, k);
                continue;
            }
            let r = r2.sqrt();
            let (c, s) = (r / lkk, vk / lkk);
            self.g[k * n + k] = r;
            self.ginv[k] = 1.0 / r;
            for i in k + 1..nw {
                let l = (self.g[i * n + k] + sign * s * self.tmp[i]) / c;
                self.g[i * n + k] = l;
                self.tmp[i] = c * self.tmp[i] - s * l;
            }
            k += 1;
        }
        true
    }

    /// Splits row `r` of `A` into its entries on the free variables and its constant part on
    /// the eliminated ones.
    fn split_row(&mut self, r: usize) {
        let m = self.m;
        let (a, b) = (self.row_ptr[r], self.row_ptr[r + 1]);
        let mut end = a;
        let mut c = 0.0;
        for k in a..b {
            let j = self.col[k];
            if self.elim[j] {
                c += self.val[k] * self.lo[m + j];
            } else {
                self.free_col[end] = j;
                self.free_val[end] = self.val[k];
                end += 1;
            }
        }
        self.row_const[r] = c;
        self.free_end[r] = end;
        self.constant_ok[r] = self.constant_holds(r);
    }

    /// Whether row `r` has no free entry and its constant part is within its bounds.
    fn constant_holds(&self, r: usize) -> bool {
        let c = self.row_const[r];
        self.free_end[r] == self.row_ptr[r]
            && c >= self.lo[r] - PRIMAL_TOL
            && c <= self.hi[r] + PRIMAL_TOL
    }

    /// Factorises the working set again (the eliminated variables changed), leaving out the
    /// eliminated bound rows and the rows that became dependent.
    fn rebuild_working_set(&mut self) {
        let mut rb_w = std::mem::take(&mut self.rb_w);
        let mut rb_side = std::mem::take(&mut self.rb_side);
        let mut rb_mu = std::mem::take(&mut self.rb_mu);
        rb_w.clear();
        rb_side.clear();
        rb_mu.clear();
        rb_w.extend_from_slice(&self.w);
        rb_side.extend_from_slice(&self.side);
        rb_mu.extend_from_slice(&self.mu);
        self.clear_working_set();
        for i in 0..rb_w.len() {
            let r = rb_w[i];
            if self.eliminated(r) {
                continue;
            }
            if self.schur(r) > self.dependence_threshold(r) {
                self.append(r, rb_side[i], rb_mu[i]);
            }
        }
        self.rb_w = rb_w;
        self.rb_side = rb_side;
        self.rb_mu = rb_mu;
    }

    /// Holds the eliminated variables at their values.
    fn pin_eliminated(&mut self) {
        for &j in &self.elim_list {
            self.x[j] = self.lo[self.m + j];
        }
    }

    /// Squared norm of the part of `M_r` outside span(M_W); leaves `L_G⁻¹ M_W M_r` in `tmp`.
    fn schur(&mut self, r: usize) -> f64 {
        let n = self.n;
        let nw = self.w.len();
        let total = self.lo.len();
        let grow = &self.gram[r * total..(r + 1) * total];
        for p in 0..nw {
            self.tmp2[p] = grow[self.w[p]];
        }
        // The reduced Gram matrix: without a_rj a_wj/ε_j of the eliminated variables.
        for k in self.u_ptr[r]..self.u_ptr[r + 1] {
            let j = self.u_col[k];
            if !self.elim[j] {
                continue;
            }
            let a = self.u_val[k] / self.eps[j];
            for c in self.uc_ptr[j]..self.uc_ptr[j + 1] {
                let p = self.pos[self.uc_row[c]];
                if p != NOT_IN_W {
                    self.tmp2[p as usize] -= a * self.uc_val[c];
                }
            }
        }
        // Forward solve with the row-major lower factor.
        for p in 0..nw {
            let row = &self.g[p * n..p * n + p];
            let s = self.tmp2[p] - dot(row, &self.tmp[..p]);
            self.tmp[p] = s * self.ginv[p];
        }
        self.mnorm2(r) - dot(&self.tmp[..nw], &self.tmp[..nw])
    }

    /// Appends row `r` (its `schur` was just computed and is `s2 > 0`).
    fn append(&mut self, r: usize, side: i8, mu: f64) {
        let n = self.n;
        let nw = self.w.len();
        let s2 = self.mnorm2(r) - dot(&self.tmp[..nw], &self.tmp[..nw]);
        self.g[nw * n..nw * n + nw].copy_from_slice(&self.tmp[..nw]);
        self.g[nw * n + nw] = s2.max(f64::MIN_POSITIVE).sqrt();
        self.ginv[nw] = 1.0 / self.g[nw * n + nw];
        self.pos[r] = nw as u32;
        self.w.push(r);
        self.side.push(side);
        self.mu.push(mu);
        let b = self.target(r, side);
        self.bw.push(b);
    }

    /// Removes position `p` from the working set (Givens re-triangularisation, O(|W|²)).
    fn remove(&mut self, p: usize) {
        let n = self.n;
        let nw = self.w.len();
        for r in p + 1..nw {
            let (dst, src) = ((r - 1) * n, r * n);
            self.g.copy_within(src..src + r + 1, dst);
        }
        for c in p..nw.saturating_sub(1) {
            let a = self.g[c * n + c];
            let b = self.g[c * n + c + 1];
            // Factor entries are at most |M_i| ≤ |a_i|/√min_j ε_j, far from overflow: no `hypot`
            // (a libm call, 1 % of the solve time).
            let h = (a * a + b * b).sqrt();
            let (cs, sn) = if h > 0.0 { (a / h, b / h) } else { (1.0, 0.0) };
            for row in c..nw - 1 {
                let x = self.g[row * n + c];
                let y = self.g[row * n + c + 1];
                self.g[row * n + c] = cs * x + sn * y;
                self.g[row * n + c + 1] = -sn * x + cs * y;
            }
            if self.g[c * n + c] < 0.0 {
                for row in c..nw - 1 {
                    self.g[row * n + c] = -self.g[row * n + c];
                }
            }
            self.ginv[c] = 1.0 / self.g[c * n + c];
        }
        self.pos[self.w[p]] = NOT_IN_W;
        for &r in &self.w[p + 1..] {
            self.pos[r] -= 1;
        }
        self.w.remove(p);
        self.side.remove(p);
        self.mu.remove(p);
        self.bw.remove(p);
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

    /// Solves `M_W M_Wᵀ y = rhs` (both of length |W|) into `out`.
    fn gram_solve(g: &[f64], ginv: &[f64], n: usize, nw: usize, rhs: &[f64], out: &mut [f64]) {
        out[..nw].copy_from_slice(&rhs[..nw]);
        Self::gram_solve_in_place(g, ginv, n, nw, out);
    }

    /// [`Self::gram_solve`] with the right-hand side in `out`.
    fn gram_solve_in_place(g: &[f64], ginv: &[f64], n: usize, nw: usize, out: &mut [f64]) {
        for p in 0..nw {
            let row = &g[p * n..p * n + p];
            let s = out[p] - dot(row, &out[..p]);
            out[p] = s * ginv[p];
        }
        // Lᵀ y = z, by rows of L (contiguous) rather than by its columns.
        for r in (0..nw).rev() {
            let row = &g[r * n..r * n + r];
            let y = out[r] * ginv[r];
            out[r] = y;
            for (o, l) in out[..r].iter_mut().zip(&row[..r]) {
                *o -= l * y;
            }
        }
    }

    /// Value `a_r · x` of row `r` at `x` (its constant part on the eliminated variables, which
    /// `x` holds at their values, plus the rest).
    fn row_value(&self, r: usize) -> f64 {
        if r < self.m {
            self.row_const[r] + self.free_row_at(r, &self.x)
        } else {
            self.x[r - self.m]
        }
    }

    /// `Σ a_rj z_j` over the variables that are not eliminated (rows `m..` are the variable
    /// bounds).
    fn free_row_at(&self, r: usize, z: &[f64]) -> f64 {
        if r < self.m {
            let (a, b) = (self.row_ptr[r], self.free_end[r]);
            let mut s = 0.0;
            for (&v, &c) in self.free_val[a..b].iter().zip(&self.free_col[a..b]) {
                s += v * z[c];
            }
            s
        } else {
            z[r - self.m]
        }
    }

    /// Makes the working rows hold exactly in `x`: `x += L⁻ᵀ M_Wᵀ G⁻¹ r` with `r` their residual
    /// in `x`, and `μ += G⁻¹ r`. In the directions where `P` is flat, `x` comes out of
    /// `L⁻ᵀ (u − v)` with an error of about `|u| · 1e-16 / √ε_j` (1e-8 on our ticks, as large as the
    /// feasibility tolerance); the correction is computed from the small residual directly, so its
    /// own error is relative to it.
    fn correct_x(&mut self) {
        let n = self.n;
        let nw = self.w.len();
        let mut worst = 0.0f64;
        for p in 0..nw {
            let r = self.w[p];
            let bound = if self.side[p] == UPPER {
                self.hi[r]
            } else {
                self.lo[r]
            };
            let res = bound - self.row_value(r);
            self.tmp[p] = res;
            worst = worst.max(res.abs());
        }
        if worst <= 1e-13 {
            return;
        }
        Self::gram_solve_in_place(&self.g, &self.ginv, n, nw, &mut self.tmp);
        for p in 0..nw {
            let r = self.w[p];
            let c = self.tmp[p];
            self.mu[p] += c;
            self.d_rows.add_scaled(r, c, &mut self.x);
        }
        self.pin_eliminated();
    }

    /// `u = M_Wᵀ μ` and `x = L⁻ᵀ (u − v)`.
    fn primal(&mut self) {
        let n = self.n;
        for j in 0..n {
            self.x[j] = -self.y[j];
        }
        for p in 0..self.w.len() {
            let mu = self.mu[p];
            if mu != 0.0 {
                let r = self.w[p];
                self.d_rows.add_scaled(r, mu, &mut self.x);
            }
        }
        self.pin_eliminated();
    }

    /// The violated row to add next: a runner-up of the last scan that is still violated by at
    /// least [`PRICING_FLOOR`] of that scan's largest scaled violation (the most violated of
    /// them), else the result of a new scan ([`Self::most_violated`]), which keeps its
    /// [`PRICING_CANDIDATES`] runners-up. Any violated row is a valid next row for the dual
    /// method; re-evaluating a few rows costs a fraction of a scan over all of them. Measured on
    /// the 460 benchmark ticks and with `valgrind --tool=callgrind` (`BranchAndBound::solve`,
    /// `controller bench` over walk_forward and push_forward_080N):
    ///
    /// | runners-up, floor | iterations warm / cold | instructions walk / push | clarabel solves warm / cold |
    /// |---|---|---|---|
    /// | none | 207 k / 579 k | 37.2 / 6.34 G | 0 / 6 |
    /// | 2, 0 | 208 k / 572 k | 36.8 / 5.95 G | 0 / 5 |
    /// | 4, 0 | 218 k / 584 k | 34.7 / 6.04 G | 2 / 4 |
    /// | 4, 0.25 | 208 k / 579 k | 33.4 / 5.55 G | 1 / 6 |
    ///
    /// (The first three rows kept the runners-up across proximal iterations. Without the floor,
    /// rows barely violated join the working set and some solves fail on nearly dependent rows,
    /// leaving the node to clarabel.)
    fn next_violated(&mut self) -> Option<(usize, i8, f64, f64)> {
        let mut best: Option<(usize, usize, f64, f64)> = None;
        let mut best_score = self.runner_up_floor;
        for (c, &i) in self.runners_up.iter().enumerate() {
            if self.pos[i] != NOT_IN_W {
                continue;
            }
            let ax = self.row_value(i);
            let (viol, sigma) = if ax < self.lo[i] - PRIMAL_TOL {
                (self.lo[i] - ax, 1.0)
            } else if ax > self.hi[i] + PRIMAL_TOL {
                (ax - self.hi[i], -1.0)
            } else {
                continue;
            };
            let score = if self.inv_mnorm[i] > 0.0 {
                viol * self.inv_mnorm[i]
            } else {
                f64::INFINITY
            };
            if score >= best_score {
                best_score = score;
                best = Some((c, i, viol, sigma));
            }
        }
        let Some((c, i, viol, sigma)) = best else {
            return self.most_violated();
        };
        self.runners_up.swap_remove(c);
        Some((i, self.side_towards(i, sigma), sigma, viol))
    }

    /// The side of row `i` a move in direction `sigma` makes active.
    fn side_towards(&self, i: usize, sigma: f64) -> i8 {
        if self.lo[i] == self.hi[i] {
            EQUAL
        } else if sigma > 0.0 {
            LOWER
        } else {
            UPPER
        }
    }

    /// The most violated row outside the working set: (row, side, direction σ = ±1 towards the
    /// violated bound, violation), or None; the next [`PRICING_CANDIDATES`] rows by scaled
    /// violation become the runners-up. The rows of `A` are read on their free entries only
    /// (plus their constant part), the bound rows straight from `x`; the rows without a free
    /// entry that hold are skipped.
    fn most_violated(&mut self) -> Option<(usize, i8, f64, f64)> {
        // (scaled violation, row), best first; the first entry is the most violated row.
        let mut top = [(0.0f64, usize::MAX); PRICING_CANDIDATES + 1];
        let found = self.scan(&mut top);
        self.runners_up.clear();
        self.runners_up
            .extend(top[1..].iter().filter(|t| t.1 != usize::MAX).map(|t| t.1));
        self.runner_up_floor = PRICING_FLOOR * top[0].0;
        found
    }

    /// The scan of [`Self::most_violated`], keeping the rows of the largest scaled violations in
    /// `top` (sorted, best first).
    fn scan(&self, top: &mut [(f64, usize)]) -> Option<(usize, i8, f64, f64)> {
        let (m, n) = (self.m, self.n);
        let x = &self.x[..n];
        let (lo, hi) = (&self.lo[..m + n], &self.hi[..m + n]);
        let (pos, inv_mnorm) = (&self.pos[..m + n], &self.inv_mnorm[..m + n]);
        // (row, violation, σ) of the best score so far.
        let mut best = (usize::MAX, 0.0, 0.0);
        let mut best_score = 0.0;
        let mut consider = |i: usize, ax: f64| {
            let (viol, sigma) = if ax < lo[i] - PRIMAL_TOL {
                (lo[i] - ax, 1.0)
            } else if ax > hi[i] + PRIMAL_TOL {
                (ax - hi[i], -1.0)
            } else {
                return;
            };
            // A violated empty row proves infeasibility (the exchange finds no blocking row).
            let score = if inv_mnorm[i] > 0.0 {
                viol * inv_mnorm[i]
            } else {
                f64::INFINITY
            };
            if score > best_score {
                best_score = score;
                best = (i, viol, sigma);
            }
            let last = top.len() - 1;
            if score > top[last].0 {
                top[last] = (score, i);
                let mut q = last;
                while q > 0 && top[q - 1].0 < top[q].0 {
                    top.swap(q - 1, q);
                    q -= 1;
                }
            }
        };
        let (ptr, end) = (&self.row_ptr[..m], &self.free_end[..m]);
        let (cols, vals) = (&self.free_col, &self.free_val);
        let (row_const, constant_ok) = (&self.row_const[..m], &self.constant_ok[..m]);
        for i in 0..m {
            if pos[i] != NOT_IN_W || constant_ok[i] {
                continue;
            }
            let (a, b) = (ptr[i], end[i]);
            let mut ax = 0.0;
            for (&v, &c) in vals[a..b].iter().zip(&cols[a..b]) {
                ax += v * x[c];
            }
            consider(i, row_const[i] + ax);
        }
        for (j, &xj) in x.iter().enumerate() {
            if pos[m + j] == NOT_IN_W {
                consider(m + j, xj);
            }
        }
        let (i, viol, sigma) = best;
        if i == usize::MAX {
            return None;
        }
        Some((i, self.side_towards(i, sigma), sigma, viol))
    }

    /// Dual active-set iterations on the current least-distance problem.
    ///
    /// Phase 1 fits the multipliers to the current data on the working set (removing rows whose
    /// multiplier would change sign), then `x` is computed once. Phase 2 is Goldfarb–Idnani:
    /// a violated row `k` ([`Self::next_violated`]) is moved towards its bound along the direction that keeps the
    /// working rows fixed, the step limited by the first multiplier reaching zero (that row
    /// leaves) or by the violation (then `k` joins). Steps are taken on `x` directly, from the
    /// violation measured in `x`, so tiny violations are resolved exactly instead of being lost
    /// in the rounding of the least-distance targets.
    fn inner(&mut self, iterations: &mut u32) -> DualStatus {
        let n = self.n;
        loop {
            *iterations += 1;
            if let Some(s) = self.stop(*iterations) {
                return s;
            }
            let nw = self.w.len();
            Self::gram_solve(&self.g, &self.ginv, n, nw, &self.bw, &mut self.mu_star);
            if !self.mu_star[..nw].iter().all(|v| v.is_finite()) {
                return DualStatus::Failed;
            }
            let mut block: Option<usize> = None;
            let mut t_min = f64::INFINITY;
            for p in 0..nw {
                let s = f64::from(self.side[p]);
                if self.side[p] != EQUAL && s * self.mu_star[p] < 0.0 {
                    let den = self.mu[p] - self.mu_star[p];
                    let t = if den != 0.0 { self.mu[p] / den } else { 0.0 };
                    if t < t_min {
                        t_min = t;
                        block = Some(p);
                    }
                }
            }
            match block {
                None => {
                    self.mu[..nw].copy_from_slice(&self.mu_star[..nw]);
                    break;
                }
                Some(b) => {
                    let t = t_min.clamp(0.0, 1.0);
                    for p in 0..nw {
                        self.mu[p] += t * (self.mu_star[p] - self.mu[p]);
                    }
                    self.mu[b] = 0.0;
                    self.remove(b);
                }
            }
        }
        // With the working rows at their bounds, the dual objective of the least-distance
        // problem is ½|u|² = ½ μ·b.
        let nw = self.w.len();
        self.dual_value = 0.5 * dot(&self.mu[..nw], &self.bw[..nw]);
        self.last_gap = 0.0;
        self.primal();
        self.correct_x();

        let mut drift_fixes = 0;
        let mut joined = false;
        // Runners-up of a scan at another iterate or on other data are not kept.
        self.runners_up.clear();
        loop {
            if std::mem::take(&mut joined) {
                if let Some(lb) = self.cut_test() {
                    self.cut_bound = Some(lb);
                    return DualStatus::Solved;
                }
            }
            let Some((k, side, sigma, mut viol)) = self.next_violated() else {
                // The steps are exact up to rounding relative to their size; clean the working
                // rows once and check again.
                self.correct_x();
                if self.most_violated().is_none() {
                    // The bound needs a dual-feasible working set: the ratio test ignores
                    // rounding-level coefficients and `correct_x` moves μ, so check the signs.
                    // Multipliers this large come from nearly dependent working rows, where the
                    // rounding of x is no longer negligible against the bound: clarabel answers.
                    let big = self.mu.iter().fold(1.0f64, |a, m| a.max(m.abs()));
                    let wrong = (0..self.w.len()).any(|p| {
                        self.side[p] != EQUAL && -f64::from(self.side[p]) * self.mu[p] > 1e-9 * big
                    });
                    return if wrong || big > MAX_MULTIPLIER {
                        DualStatus::Failed
                    } else {
                        DualStatus::Solved
                    };
                }
                continue;
            };
            // A violated row on eliminated variables only is constant: no working set can move
            // it, the node is infeasible (an exact certificate: the fixed values violate it).
            if self.mnorm2(k) == 0.0 {
                return DualStatus::Infeasible;
            }
            let mut mu_k = 0.0;
            loop {
                *iterations += 1;
                if let Some(s) = self.stop(*iterations) {
                    return s;
                }
                let nw = self.w.len();
                let s2 = self.schur(k);
                // r = G⁻¹ M_W M_k: M_k's coordinates on the working rows (tmp holds L_G⁻¹ g).
                self.tmp2[..nw].copy_from_slice(&self.tmp[..nw]);
                for r in (0..nw).rev() {
                    let row = &self.g[r * n..r * n + r];
                    let y = self.tmp2[r] * self.ginv[r];
                    self.tmp2[r] = y;
                    for (o, l) in self.tmp2[..r].iter_mut().zip(&row[..r]) {
                        *o -= l * y;
                    }
                }
                let independent = nw < n && s2 > self.dependence_threshold(k);
                let t_full = if independent {
                    viol / s2
                } else {
                    f64::INFINITY
                };
                // Ratio test on μ_W − tσr, ignoring coefficients at rounding level; ties go to
                // the largest coefficient (best-conditioned exchange).
                let pmax = self.tmp2[..nw].iter().fold(0.0f64, |a, v| a.max(v.abs()));
                let noise = 1e-9 * pmax;
                let mut block: Option<usize> = None;
                let mut t_part = f64::INFINITY;
                let mut p_best = 0.0;
                for p in 0..nw {
                    if self.side[p] == EQUAL {
                        continue;
                    }
                    let dp = sigma * self.tmp2[p];
                    if f64::from(self.side[p]) * dp > noise {
                        let t = (self.mu[p] / dp).max(0.0);
                        let tie = (t - t_part).abs() <= 1e-12 * t_part.abs().max(1e-12);
                        if (t < t_part && !tie) || (tie && dp.abs() > p_best) {
                            t_part = t.min(t_part);
                            p_best = dp.abs();
                            block = Some(p);
                        }
                    }
                }
                if !independent && block.is_none() {
                    // Farkas certificate — unless the violation is only the drift of the working
                    // rows: with them at their bounds, row k would be at Σ r_j bound_j.
                    let mut implied = 0.0;
                    for p in 0..nw {
                        let r = self.w[p];
                        let b = if self.side[p] == UPPER {
                            self.hi[r]
                        } else {
                            self.lo[r]
                        };
                        implied += self.tmp2[p] * (b - self.fixed_part(r));
                    }
                    implied += self.fixed_part(k);
                    let bound_k = if sigma > 0.0 { self.lo[k] } else { self.hi[k] };
                    let margin = sigma * (bound_k - implied);
                    if margin > 10.0 * PRIMAL_TOL * (1.0 + pmax) {
                        return DualStatus::Infeasible;
                    }
                    if drift_fixes >= 2 {
                        return DualStatus::Failed;
                    }
                    drift_fixes += 1;
                    self.correct_x();
                    break;
                }
                let full = t_full <= t_part;
                let t = if full { t_full } else { t_part };
                if !t.is_finite() {
                    return DualStatus::Failed;
                }
                if independent && t > 0.0 {
                    // Primal step x += tσ (D_k − Σ r_p D_p), D_i = L⁻ᵀ M_i.
                    self.dx.copy_from_slice(self.d_rows.row(k));
                    for p in 0..nw {
                        let c = self.tmp2[p];
                        let r = self.w[p];
                        self.d_rows.add_scaled(r, -c, &mut self.dx);
                    }
                    let step = t * sigma;
                    for j in 0..n {
                        self.x[j] += step * self.dx[j];
                    }
                    self.pin_eliminated();
                    // The dual objective rises by ∫ (violation) dt along the step.
                    self.dual_value += t * viol - 0.5 * t * t * s2;
                    viol -= t * s2;
                } else {
                    self.dual_value += t * viol;
                }
                for p in 0..nw {
                    self.mu[p] -= t * sigma * self.tmp2[p];
                }
                mu_k += t * sigma;
                if full {
                    let side = if side == EQUAL {
                        EQUAL
                    } else if sigma > 0.0 {
                        LOWER
                    } else {
                        UPPER
                    };
                    // `tmp` still holds this iteration's L_G⁻¹ M_W M_k, as `append` needs.
                    self.append(k, side, mu_k);
                    joined = true;
                    break;
                }
                let b = block.expect("a partial step has a blocking row");
                self.mu[b] = 0.0;
                self.remove(b);
            }
        }
    }
}

/// The rows `D_i = (P + E)⁻¹ a_iᵀ`, dense, and sparse as well where they have few nonzeros.
/// A row on variables that `P` does not couple to the others (the binaries: the walking cost has
/// no curvature in them, so `D_i = a_iᵀ/ε_j` on them) has exact zeros elsewhere (the Cholesky
/// factor has exact zeros there), so the steps that add up `D_i` of the working rows touch only
/// those entries for such rows (`controller bench` on walk_forward: the same trees, cold solve
/// time 16.3 → 14.9 s over the 80 ticks).
#[derive(Clone)]
struct DRows {
    n: usize,
    /// Row `i` at `dense[i·n..(i + 1)·n]`.
    dense: Vec<f64>,
    /// Per row, its nonzeros `idx[a..b]`, `val[a..b]`, or `None` when it is dense.
    sparse: Vec<Option<(usize, usize)>>,
    idx: Vec<usize>,
    val: Vec<f64>,
}

impl DRows {
    fn new(dense: Vec<f64>, n: usize) -> Self {
        let rows = dense.len() / n.max(1);
        let (mut idx, mut val) = (Vec::new(), Vec::new());
        let mut sparse = Vec::with_capacity(rows);
        for row in dense.chunks_exact(n.max(1)) {
            let nnz = row.iter().filter(|v| **v != 0.0).count();
            if nnz <= n / SPARSE_D_FRACTION {
                let a = idx.len();
                for (j, &v) in row.iter().enumerate().filter(|(_, v)| **v != 0.0) {
                    idx.push(j);
                    val.push(v);
                }
                sparse.push(Some((a, idx.len())));
            } else {
                sparse.push(None);
            }
        }
        DRows {
            n,
            dense,
            sparse,
            idx,
            val,
        }
    }

    /// Row `r`, dense.
    fn row(&self, r: usize) -> &[f64] {
        &self.dense[r * self.n..(r + 1) * self.n]
    }

    /// `out += c · D_r`.
    fn add_scaled(&self, r: usize, c: f64, out: &mut [f64]) {
        match self.sparse[r] {
            Some((a, b)) => {
                for (&j, &v) in self.idx[a..b].iter().zip(&self.val[a..b]) {
                    out[j] += c * v;
                }
            }
            None => {
                for (o, d) in out.iter_mut().zip(self.row(r)) {
                    *o += c * d;
                }
            }
        }
    }

    /// How many rows are kept sparse.
    #[cfg(test)]
    fn sparse_rows(&self) -> usize {
        self.sparse.iter().filter(|s| s.is_some()).count()
    }
}

/// A coordinate of the certified bound. With `z = T ζ`, `T` maps these coordinates back to the
/// variables; for a difference pair `(i, j)`, `z_i = ζ_mid + ζ_diff/2`, `z_j = ζ_mid − ζ_diff/2`.
#[derive(Clone, Copy, Debug, PartialEq)]
enum Coord {
    /// Variable `j` itself.
    Var(usize),
    /// `(x_i + x_j)/2` of a difference pair (free).
    Mid(usize, usize),
    /// `x_i − x_j` of a difference pair, within `[lo, hi]` (boxed).
    Diff(usize, usize, f64, f64),
}

impl Coord {
    /// `t_cᵀ v`: the coordinate's component of a vector of the dual kind (gradients, `x − x̄`).
    fn dual(self, v: &[f64]) -> f64 {
        match self {
            Coord::Var(j) => v[j],
            Coord::Mid(i, j) => v[i] + v[j],
            Coord::Diff(i, j, ..) => 0.5 * (v[i] - v[j]),
        }
    }

    /// The coordinate's value at `x` (`(T⁻¹ x)_c`).
    fn value(self, x: &[f64]) -> f64 {
        match self {
            Coord::Var(j) => x[j],
            Coord::Mid(i, j) => 0.5 * (x[i] + x[j]),
            Coord::Diff(i, j, ..) => x[i] - x[j],
        }
    }

    /// The column of `T`: at most two `(variable, coefficient)` entries.
    fn column(self) -> [(usize, f64); 2] {
        match self {
            Coord::Var(j) => [(j, 1.0), (j, 0.0)],
            Coord::Mid(i, j) => [(i, 1.0), (j, 1.0)],
            Coord::Diff(i, j, ..) => [(i, 0.5), (j, -0.5)],
        }
    }
}

/// What the certified bound needs, set up once: the free coordinates `F` (no box; `P` must be
/// positive definite on them), the boxed ones `B`, the factor of `P_FF = (TᵀPT)_FF` and
/// `P_FB = (TᵀPT)_FB`.
#[derive(Clone)]
struct Certificate {
    free: Vec<Coord>,
    boxed: Vec<Coord>,
    /// Cholesky factor of `P_FF`, column-major lower.
    l_ff: Vec<f64>,
    /// `P_FB`, column-major (`p_fb[a + k·|F|]`).
    p_fb: Vec<f64>,
    /// Scratch of length `|F|`.
    d_f: Vec<f64>,
    t_f: Vec<f64>,
}

impl Certificate {
    /// From the dense upper triangle `p` (column-major), the variable bounds (finite on both
    /// sides = boxed), the binaries (always boxed) and the difference pairs.
    fn new(
        p: &[f64],
        n: usize,
        var_lower: &[f64],
        var_upper: &[f64],
        is_binary: &[bool],
        pairs: &[DifferenceBox],
    ) -> Result<Self, NotConvex> {
        let mut paired = vec![false; n];
        let (mut free, mut boxed) = (Vec::new(), Vec::new());
        for d in pairs {
            let ok = d.i < n
                && d.j < n
                && d.i != d.j
                && !is_binary[d.i]
                && !is_binary[d.j]
                && !paired[d.i]
                && !paired[d.j]
                && d.lower.is_finite()
                && d.upper.is_finite()
                && d.lower <= d.upper;
            if !ok {
                return Err(NotConvex);
            }
            paired[d.i] = true;
            paired[d.j] = true;
            free.push(Coord::Mid(d.i, d.j));
            boxed.push(Coord::Diff(d.i, d.j, d.lower, d.upper));
        }
        for j in (0..n).filter(|&j| !paired[j]) {
            if is_binary[j] || (var_lower[j].is_finite() && var_upper[j].is_finite()) {
                boxed.push(Coord::Var(j));
            } else {
                free.push(Coord::Var(j));
            }
        }
        let pij = |a: usize, b: usize| {
            let (r, c) = if a <= b { (a, b) } else { (b, a) };
            p[r + c * n]
        };
        let entry = |c: Coord, d: Coord| {
            let mut s = 0.0;
            for (a, x) in c.column() {
                for (b, y) in d.column() {
                    if x != 0.0 && y != 0.0 {
                        s += x * y * pij(a, b);
                    }
                }
            }
            s
        };
        let nf = free.len();
        let mut pff = DMatrix::<f64>::zeros(nf, nf);
        for (a, &c) in free.iter().enumerate() {
            for (b, &d) in free.iter().enumerate() {
                pff[(a, b)] = entry(c, d);
            }
        }
        let max_diag = (0..nf).map(|a| pff[(a, a)]).fold(0.0, f64::max);
        let l_ff: Vec<f64> = if nf == 0 {
            Vec::new()
        } else {
            let c = nalgebra::Cholesky::new(pff).ok_or(NotConvex)?;
            c.l().as_slice().to_vec()
        };
        // A factor with a pivot this small is singular in all but rounding.
        if (0..nf).any(|a| l_ff[a + a * nf].powi(2) <= 1e-12 * max_diag) {
            return Err(NotConvex);
        }
        let mut p_fb = vec![0.0; nf * boxed.len()];
        for (k, &d) in boxed.iter().enumerate() {
            for (a, &c) in free.iter().enumerate() {
                p_fb[a + k * nf] = entry(c, d);
            }
        }
        Ok(Certificate {
            d_f: vec![0.0; nf],
            t_f: vec![0.0; nf],
            free,
            boxed,
            l_ff,
            p_fb,
        })
    }
}

impl Certificate {
    /// An upper bound on `max_z eᵀz − ½zᵀPz` over the `z` with `x + z` in the box (variable
    /// bounds `var_lo`, `var_hi` and the difference boxes), in the coordinates `ζ`:
    /// `½·e_Fᵀ P_FF⁻¹ e_F + Σ_B max(g_c(l_c − ζ_c), g_c(u_c − ζ_c), 0)` with `e` in those
    /// coordinates and `g = e_B − P_BF P_FF⁻¹ e_F`. Infinite when a needed bound is missing.
    fn slack(&mut self, e: &[f64], x: &[f64], var_lo: &[f64], var_hi: &[f64]) -> f64 {
        let nf = self.free.len();
        for (a, co) in self.free.iter().enumerate() {
            self.d_f[a] = co.dual(e);
        }
        // t = P_FF⁻¹ d_F through the factor; |L⁻¹ d_F|² = d_Fᵀ P_FF⁻¹ d_F.
        let mut quad = 0.0;
        for i in 0..nf {
            let mut s = self.d_f[i];
            for k in 0..i {
                s -= self.l_ff[i + k * nf] * self.t_f[k];
            }
            self.t_f[i] = s / self.l_ff[i + i * nf];
            quad += self.t_f[i] * self.t_f[i];
        }
        for i in (0..nf).rev() {
            let mut s = self.t_f[i];
            for k in i + 1..nf {
                s -= self.l_ff[k + i * nf] * self.t_f[k];
            }
            self.t_f[i] = s / self.l_ff[i + i * nf];
        }
        let mut lin = 0.0;
        for (k, co) in self.boxed.iter().enumerate() {
            let coupling = dot(&self.p_fb[k * nf..(k + 1) * nf], &self.t_f);
            let g = co.dual(e) - coupling;
            let value = co.value(x);
            let (lo, hi) = match *co {
                Coord::Var(j) => (var_lo[j], var_hi[j]),
                Coord::Diff(_, _, lo, hi) => (lo, hi),
                Coord::Mid(..) => (f64::NEG_INFINITY, f64::INFINITY),
            };
            let term = if g > 0.0 {
                g * (hi - value)
            } else if g < 0.0 {
                g * (lo - value)
            } else {
                0.0
            };
            // A missing bound in the direction of g: no finite bound (NaN from ∞·0 cannot occur:
            // g ≠ 0 here).
            lin += term.max(0.0);
            if !term.is_finite() {
                return f64::INFINITY;
            }
        }
        0.5 * quad + lin
    }
}

/// `a · b` over `a`'s length, in eight partial sums: independent add chains the compiler keeps
/// in vector registers, and slices it can see are long enough (no bounds check in the loop).
/// The triangular solves are made of these (walk_forward and push_forward_080N: 12.0 → 11.3 µs
/// per active-set iteration warm, 13.3 → 12.2 cold, with the zipped `row_value`).
fn dot(a: &[f64], b: &[f64]) -> f64 {
    let b = &b[..a.len()];
    let (ac, ar) = a.split_at(a.len() - a.len() % 8);
    let (bc, br) = b.split_at(ac.len());
    let mut s = [0.0f64; 8];
    for (x, y) in ac.chunks_exact(8).zip(bc.chunks_exact(8)) {
        for k in 0..8 {
            s[k] += x[k] * y[k];
        }
    }
    let mut t = ((s[0] + s[4]) + (s[1] + s[5])) + ((s[2] + s[6]) + (s[3] + s[7]));
    for (x, y) in ar.iter().zip(br) {
        t += x * y;
    }
    t
}

/// Solves `L y = rhs` with `lt` = `Lᵀ` column-major (= `L` row-major).
fn forward(lt: &[f64], n: usize, rhs: &[f64], out: &mut [f64]) {
    for i in 0..n {
        let row = &lt[i * n..i * n + i + 1];
        let s = rhs[i] - dot(&row[..i], &out[..i]);
        out[i] = s / row[i];
    }
}

/// Solves `Lᵀ x = rhs` with `l` = `L` column-major.
fn backward(l: &[f64], n: usize, rhs: &[f64], out: &mut [f64]) {
    for i in (0..n).rev() {
        let col = &l[i * n..(i + 1) * n];
        let s = rhs[i] - dot(&col[i + 1..], &out[i + 1..]);
        out[i] = s / col[i];
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::problem::SparseMatrix;
    use crate::qp::{QpResult, QpStatus, QpWorkspace};

    struct Rng(u64);
    impl Rng {
        fn next(&mut self) -> f64 {
            self.0 = self
                .0
                .wrapping_mul(6364136223846793005)
                .wrapping_add(1442695040888963407);
            ((self.0 >> 11) as f64) / ((1u64 << 53) as f64)
        }
        fn range(&mut self, a: f64, b: f64) -> f64 {
            a + (b - a) * self.next()
        }
    }

    /// A random convex QP with a rank-deficient `P`, redundant and dependent rows, equalities,
    /// one-sided rows and variable bounds; feasible around a planted point unless `infeasible`.
    /// The entries `(i, j, v)` of `P` (upper triangle) mapped by `f` (`None` drops one).
    fn p_entries(
        p: &Problem,
        f: impl Fn(usize, usize, f64) -> Option<f64>,
    ) -> Vec<(usize, usize, f64)> {
        p.p.triplets()
            .filter_map(|(i, j, v)| f(i, j, v).map(|w| (i, j, w)))
            .collect()
    }

    /// Replaces `P` by the upper-triangular `entries`.
    fn set_p(p: &mut Problem, entries: &[(usize, usize, f64)]) {
        let pi: Vec<usize> = entries.iter().map(|e| e.0).collect();
        let pj: Vec<usize> = entries.iter().map(|e| e.1).collect();
        let pv: Vec<f64> = entries.iter().map(|e| e.2).collect();
        p.p = SparseMatrix::upper_triangular_from_triplets(p.n, &pi, &pj, &pv).unwrap();
    }

    /// `(x₀ + x₁)²` as upper-triangular entries of `P` (`½zᵀPz = ½(z₀ + z₁)²`).
    const SUM_SQUARED_01: [(usize, usize, f64); 3] = [(0, 0, 1.0), (0, 1, 1.0), (1, 1, 1.0)];

    fn random_qp(seed: u64, infeasible: bool) -> Problem {
        let mut rng = Rng(seed.wrapping_mul(0x9E3779B97F4A7C15) | 1);
        let n = 4 + (rng.next() * 14.0) as usize;
        let rank = 1 + (rng.next() * n as f64) as usize;
        let mut b = vec![0.0; rank * n];
        for v in b.iter_mut() {
            *v = rng.range(-1.0, 1.0);
        }
        let (mut pi, mut pj, mut pv) = (vec![], vec![], vec![]);
        for i in 0..n {
            for j in i..n {
                let s: f64 = (0..rank).map(|r| b[r * n + i] * b[r * n + j]).sum();
                pi.push(i);
                pj.push(j);
                pv.push(s);
            }
        }
        let x0: Vec<f64> = (0..n).map(|_| rng.range(-1.0, 1.0)).collect();
        let m_base = 2 + (rng.next() * 2.0 * n as f64) as usize;
        let mut rows: Vec<Vec<f64>> = Vec::new();
        for _ in 0..m_base {
            let mut r = vec![0.0; n];
            for v in r.iter_mut() {
                if rng.next() < 0.5 {
                    *v = rng.range(-2.0, 2.0);
                }
            }
            rows.push(r);
        }
        // Duplicates, negations and sums of rows (dependent rows).
        for _ in 0..m_base / 2 {
            let a = (rng.next() * rows.len() as f64) as usize;
            let c = (rng.next() * rows.len() as f64) as usize;
            let kind = rng.next();
            let r: Vec<f64> = if kind < 0.3 {
                rows[a].clone()
            } else if kind < 0.5 {
                rows[a].iter().map(|v| -v).collect()
            } else {
                rows[a].iter().zip(&rows[c]).map(|(x, y)| x + y).collect()
            };
            rows.push(r);
        }
        let m = rows.len();
        let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
        let mut lower = vec![];
        let mut upper = vec![];
        for (i, r) in rows.iter().enumerate() {
            for (j, &v) in r.iter().enumerate() {
                if v != 0.0 {
                    ai.push(i);
                    aj.push(j);
                    av.push(v);
                }
            }
            let ax: f64 = r.iter().zip(&x0).map(|(a, x)| a * x).sum();
            let kind = if i < m_base {
                rng.next()
            } else {
                rng.range(0.1, 1.0)
            };
            let (l, u) = if kind < 0.1 {
                (ax, ax)
            } else if kind < 0.4 {
                (ax - rng.range(0.0, 0.5), f64::INFINITY)
            } else if kind < 0.7 {
                (f64::NEG_INFINITY, ax + rng.range(0.0, 0.5))
            } else {
                (ax - rng.range(0.0, 0.5), ax + rng.range(0.0, 0.5))
            };
            lower.push(l);
            upper.push(u);
        }
        if infeasible {
            // Two copies of the first row with disjoint ranges.
            let r = rows[0].clone();
            let ax: f64 = r.iter().zip(&x0).map(|(a, x)| a * x).sum();
            for (k, (l, u)) in [(ax + 1.0, f64::INFINITY), (f64::NEG_INFINITY, ax - 1.0)]
                .into_iter()
                .enumerate()
            {
                for (j, &v) in r.iter().enumerate() {
                    if v != 0.0 {
                        ai.push(m + k);
                        aj.push(j);
                        av.push(v);
                    }
                }
                lower.push(l);
                upper.push(u);
            }
        }
        let mr = lower.len();
        let mut var_lower = vec![f64::NEG_INFINITY; n];
        let mut var_upper = vec![f64::INFINITY; n];
        for j in 0..n {
            // Keep every QP bounded: a box around the planted point.
            var_lower[j] = x0[j] - rng.range(0.0, 2.0);
            var_upper[j] = x0[j] + rng.range(0.0, 2.0);
        }
        Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &pi, &pj, &pv).unwrap(),
            q: (0..n).map(|_| rng.range(-3.0, 3.0)).collect(),
            r: 0.0,
            a: SparseMatrix::from_triplets(mr, n, &ai, &aj, &av).unwrap(),
            lower,
            upper,
            var_lower,
            var_upper,
            binary: vec![],
        }
    }

    /// Solves `p` with the dense solver from an empty working set and checks it against
    /// clarabel's answer `c`: the same status, the same bound and a feasible `x` when solved.
    /// Returns whether it was solved. `d` is left holding the solve.
    fn assert_agrees_with_clarabel(
        seed: u64,
        p: &Problem,
        c: &QpResult,
        d: &mut DualActiveSet,
    ) -> bool {
        let r = d.solve(&vec![0.0; p.n], f64::INFINITY, 0.0);
        match c.status {
            QpStatus::Solved => {
                assert_eq!(r.status, DualStatus::Solved, "seed {seed}: {r:?} vs {c:?}");
                let tol = 1e-6 * (1.0 + c.bound.abs());
                assert!(
                    (r.bound - c.bound).abs() < tol,
                    "seed {seed}: dual {} clarabel {}",
                    r.bound,
                    c.bound
                );
                assert!(
                    p.max_violation(d.x()) < 1e-7,
                    "seed {seed}: viol {:e} {r:?}",
                    p.max_violation(d.x())
                );
                true
            }
            QpStatus::Infeasible => {
                assert_eq!(r.status, DualStatus::Infeasible, "seed {seed}: {r:?}");
                false
            }
            s => panic!("seed {seed}: clarabel {s:?}"),
        }
    }

    #[test]
    fn agrees_with_clarabel_on_random_degenerate_qps() {
        let mut solved = 0;
        for seed in 0..400u64 {
            let infeasible = seed % 5 == 4;
            let p = random_qp(seed, infeasible);
            let c = QpWorkspace::new(&p, &vec![false; p.n]).unwrap().solve();
            let mut d = DualActiveSet::new(&p).unwrap();
            if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                solved += 1;
            }
        }
        assert!(solved > 250, "{solved}");
    }

    /// A variable with neither a box nor curvature: no certified bound exists, so the solver
    /// refuses the problem (the branch-and-bound then uses clarabel).
    #[test]
    fn refuses_a_free_variable_without_curvature() {
        let mut p = random_qp(3, false);
        p.var_lower[0] = f64::NEG_INFINITY;
        p.var_upper[0] = f64::INFINITY;
        // P with no entry touching variable 0.
        let entries = p_entries(&p, |i, j, v| (i != 0 && j != 0).then_some(v));
        set_p(&mut p, &entries);
        assert!(DualActiveSet::new(&p).is_err());
    }

    /// The random QP of `seed` with its first half of the variables unboxed and given curvature
    /// (next to boxed, possibly flat ones), and clarabel's solution; None if clarabel does not
    /// solve it.
    fn half_free_qp(seed: u64) -> Option<(Problem, QpResult)> {
        let mut p = random_qp(seed, false);
        let nf = p.n / 2;
        let entries = p_entries(&p, |i, j, v| {
            Some(v + if i == j && i < nf { 0.5 } else { 0.0 })
        });
        set_p(&mut p, &entries);
        for j in 0..nf {
            p.var_lower[j] = f64::NEG_INFINITY;
            p.var_upper[j] = f64::INFINITY;
        }
        let c = QpWorkspace::new(&p, &vec![false; p.n]).unwrap().solve();
        (c.status == QpStatus::Solved).then_some((p, c))
    }

    /// Variables that `P` does not couple to the others (as the binaries of the walking MIQP)
    /// make the `D_i` of their bound rows, and of rows on them only, sparse ([`DRows`]); the
    /// solves that add those rows up sparsely agree with clarabel.
    #[test]
    fn agrees_with_clarabel_with_uncoupled_variables() {
        let mut solved = 0;
        for seed in 0..300u64 {
            let (p, nu) = uncoupled_qp(seed);
            let n = p.n;
            let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
            let mut d = DualActiveSet::new(&p).unwrap();
            // The bound rows of the uncoupled variables, and the two rows on them where two
            // nonzeros are few enough to be kept sparse.
            let extra = if 2 <= n / SPARSE_D_FRACTION { 2 } else { 0 };
            assert!(d.d_rows.sparse_rows() >= nu + extra, "seed {seed}");
            if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                solved += 1;
            }
        }
        assert!(solved > 120, "{solved}");
    }

    #[test]
    fn binaries_and_boxed_variables_get_the_boxed_weight() {
        // A binary lies in [0, 1] whatever bounds the problem gives it: boxed, as in the
        // certificate. Only the variables without a box (and not binary) get the small weight.
        let mut p = random_qp(3, false);
        let n = p.n;
        p.var_lower[0] = f64::NEG_INFINITY;
        p.var_upper[0] = f64::INFINITY;
        p.binary = vec![0];
        p.var_lower[1] = f64::NEG_INFINITY;
        p.var_upper[1] = f64::INFINITY;
        p.var_lower[2] = -1.0;
        p.var_upper[2] = 1.0;
        let d = DualActiveSet::new(&p).expect("convex on its free variables");
        assert_eq!(d.eps.len(), n);
        assert_eq!(
            (d.eps[0], d.eps[1], d.eps[2]),
            (EPS_BOXED, EPS_FREE, EPS_BOXED)
        );
    }

    #[test]
    fn eliminated_set_changes_update_the_factor_exactly() {
        // Solve, then fix and free a few uncoupled variables with the working set kept: the
        // factor must stay that of the reduced Gram matrix of the working rows (without
        // `a_ij a_kj/ε_j` of the eliminated variables), with no constant or eliminated row left
        // in it, whether the rank-1 changes or a refactorisation made it; and the next solve must
        // agree with clarabel on the changed bounds.
        let (mut updated, mut solved) = (0, 0);
        for seed in 0..200u64 {
            let (mut p, nu) = uncoupled_qp(seed);
            let (n, m) = (p.n, p.m());
            let mut d = DualActiveSet::new(&p).unwrap();
            let first = d.solve(&vec![0.0; n], f64::INFINITY, 0.0);
            if first.status != DualStatus::Solved {
                continue;
            }
            let (lo0, hi0) = (p.var_lower.clone(), p.var_upper.clone());
            let mut rng = Rng(seed + 101);
            for round in 0..4 {
                // One or two uncoupled variables change: fixed inside their box, or freed.
                for _ in 0..1 + round % 2 {
                    let j = n - nu + (rng.range(0.0, nu as f64) as usize).min(nu - 1);
                    if p.var_lower[j] == p.var_upper[j] {
                        (p.var_lower[j], p.var_upper[j]) = (lo0[j], hi0[j]);
                    } else {
                        let v = rng.range(lo0[j], hi0[j]);
                        (p.var_lower[j], p.var_upper[j]) = (v, v);
                    }
                    d.set_var_bounds(j, p.var_lower[j], p.var_upper[j]);
                }
                let before = d.factor_updates;
                d.refresh_elimination();
                updated += d.factor_updates - before;
                let nw = d.w.len();
                let total = m + n;
                for a in 0..nw {
                    let ra = d.w[a];
                    assert!(!d.eliminated(ra), "seed {seed}: eliminated row {ra} in W");
                    assert!(d.mnorm2(ra) > 0.0, "seed {seed}: constant row {ra} in W");
                    for b in 0..=a {
                        let rb = d.w[b];
                        let mut want = d.gram[ra * total + rb];
                        for j in 0..n {
                            if d.elim[j] {
                                let coef = |r: usize| {
                                    if r >= m {
                                        f64::from(u8::from(r - m == j))
                                    } else {
                                        (d.row_ptr[r]..d.row_ptr[r + 1])
                                            .find(|&k| d.col[k] == j)
                                            .map_or(0.0, |k| d.val[k])
                                    }
                                };
                                want -= coef(ra) * coef(rb) / d.eps[j];
                            }
                        }
                        let got: f64 = (0..=b).map(|c| d.g[a * n + c] * d.g[b * n + c]).sum();
                        let scale = (d.m_norm2[ra] * d.m_norm2[rb]).sqrt();
                        assert!(
                            (got - want).abs() <= 1e-9 * scale,
                            "seed {seed} round {round}: G[{ra}][{rb}] {got} against {want}"
                        );
                    }
                }
                let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
                if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                    solved += 1;
                }
            }
        }
        assert!(updated > 150, "the rank-1 path ran {updated} times");
        assert!(solved > 100, "{solved}");
    }

    /// A random QP whose last `nu` variables `P` does not couple (returned with `nu`), with
    /// two extra rows on two of them around the middle of their boxes.
    fn uncoupled_qp(seed: u64) -> (Problem, usize) {
        let mut p = random_qp(seed, seed % 5 == 4);
        let n = p.n;
        let nu = (n / 3).max(2);
        let coupled = n - nu;
        let entries = p_entries(&p, |i, j, v| (i < coupled && j < coupled).then_some(v));
        set_p(&mut p, &entries);
        let mut t: Vec<(usize, usize, f64)> = p.a.triplets().collect();
        let m = p.m();
        for (k, sign) in [(0, 1.0), (1, -1.0)] {
            let mut mid = 0.0;
            for (j, c) in [(coupled, 1.0), (coupled + 1, sign)] {
                t.push((m + k, j, c));
                mid += c * 0.5 * (p.var_lower[j] + p.var_upper[j]);
            }
            p.lower.push(mid - 0.2);
            p.upper.push(mid + 0.2);
        }
        let ai: Vec<usize> = t.iter().map(|e| e.0).collect();
        let aj: Vec<usize> = t.iter().map(|e| e.1).collect();
        let av: Vec<f64> = t.iter().map(|e| e.2).collect();
        p.a = SparseMatrix::from_triplets(m + 2, n, &ai, &aj, &av).unwrap();
        (p, nu)
    }

    #[test]
    fn a_violated_row_on_eliminated_variables_only_is_infeasible() {
        // 1.2·x_a + 0.7·x_b ≤ c on two uncoupled variables, both fixed, violated by 5e-9 (more
        // than the feasibility tolerance): no working set can absorb a constant row, so the node
        // is infeasible; it must not be reported solved with the row in the working set, nor
        // fail on a rounding-level pivot.
        let mut checked = 0;
        for seed in 0..40u64 {
            let (mut p, nu) = uncoupled_qp(seed);
            let n = p.n;
            let (a, b) = (n - nu, n - nu + 1);
            let (va, vb) = (
                0.5 * (p.var_lower[a] + p.var_upper[a]),
                0.5 * (p.var_lower[b] + p.var_upper[b]),
            );
            let mut t: Vec<(usize, usize, f64)> = p.a.triplets().collect();
            let m = p.m();
            t.push((m, a, 1.2));
            t.push((m, b, 0.7));
            p.lower.push(f64::NEG_INFINITY);
            p.upper.push(1.2 * va + 0.7 * vb - 5e-9);
            let ai: Vec<usize> = t.iter().map(|e| e.0).collect();
            let aj: Vec<usize> = t.iter().map(|e| e.1).collect();
            let av: Vec<f64> = t.iter().map(|e| e.2).collect();
            p.a = SparseMatrix::from_triplets(m + 1, n, &ai, &aj, &av).unwrap();
            let mut d = DualActiveSet::new(&p).unwrap();
            // Solved first with the row slack (its bound relaxed), then with both fixed.
            let mut lower = p.lower.clone();
            let mut upper = p.upper.clone();
            upper[m] = f64::INFINITY;
            d.set_row_bounds(&lower, &upper);
            if d.solve(&vec![0.0; n], f64::INFINITY, 0.0).status != DualStatus::Solved {
                continue;
            }
            upper[m] = p.upper[m];
            lower[m] = p.lower[m];
            d.set_row_bounds(&lower, &upper);
            d.set_var_bounds(a, va, va);
            d.set_var_bounds(b, vb, vb);
            let r = d.solve(&vec![0.0; n], f64::INFINITY, 0.0);
            assert_eq!(r.status, DualStatus::Infeasible, "seed {seed}: {r:?}");
            checked += 1;
        }
        assert!(checked > 10, "{checked}");
    }

    #[test]
    fn fixed_uncoupled_variables_are_eliminated_and_agree_with_clarabel() {
        // Fix some uncoupled variables (as branching fixes binaries) after a first solve, so
        // that the working set carried over is factorised again without them, then free them
        // again; every solve is compared with clarabel on the same bounds.
        let (mut solved, mut eliminated) = (0, 0);
        for seed in 0..200u64 {
            let (mut p, nu) = uncoupled_qp(seed);
            let n = p.n;
            let mut d = DualActiveSet::new(&p).unwrap();
            let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
            if !assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                continue;
            }
            let optimum = d.x().to_vec();
            let original = (p.var_lower.clone(), p.var_upper.clone());
            for round in 0..4u64 {
                for k in 0..nu {
                    let j = n - nu + k;
                    let (lo, hi) = (original.0[j], original.1[j]);
                    // Round 0 fixes two thirds of them at the optimum (the same optimum), round
                    // 1 moves them, still fixed, inside their box (the split rows must follow
                    // the values), round 2 fixes the other third inside their box (often
                    // infeasible), round 3 frees them all.
                    let (l, u) = match (round, (k as u64 + seed) % 3) {
                        (0, 0 | 1) => (optimum[j], optimum[j]),
                        (1, 0 | 1) => {
                            let v = lo + 0.6 * (hi - lo);
                            (v, v)
                        }
                        (2, 2) => {
                            let v = lo + 0.3 * (hi - lo);
                            (v, v)
                        }
                        _ => (lo, hi),
                    };
                    p.var_lower[j] = l;
                    p.var_upper[j] = u;
                    d.set_var_bounds(j, l, u);
                }
                let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
                eliminated += d.elim_list.len();
                if assert_agrees_with_clarabel(seed, &p, &c, &mut d) {
                    solved += 1;
                    for &j in &d.elim_list {
                        assert_eq!(d.x()[j], p.var_lower[j], "seed {seed}: x_{j} held");
                    }
                }
            }
        }
        assert!(solved > 200 && eliminated > 250, "{solved} {eliminated}");
    }

    /// The cut inside a proximal iteration: a solve cut short reports a bound that reaches the
    /// threshold and is below the optimum (so a threshold above the optimum never cuts), and
    /// the dual objective kept up to date by the steps is the proximal objective of the
    /// iterate, with some uncoupled variables eliminated (a wrong constant, or a step's
    /// increment left out, fails the comparison or leaves the gate shut: no cuts).
    #[test]
    fn cuts_are_valid_bounds_that_reach_the_threshold() {
        let (mut cuts, mut checked) = (0, 0);
        for seed in 0..200u64 {
            let (mut p, nu) = uncoupled_qp(seed);
            let n = p.n;
            for k in (0..nu).step_by(3) {
                let j = n - nu + k;
                let v = p.var_lower[j] + 0.4 * (p.var_upper[j] - p.var_lower[j]);
                (p.var_lower[j], p.var_upper[j]) = (v, v);
            }
            let c = QpWorkspace::new(&p, &vec![false; n]).unwrap().solve();
            if c.status != QpStatus::Solved {
                continue;
            }
            let opt = c.bound;
            let tol = 1e-6 * (1.0 + opt.abs());
            let far: Vec<f64> = (0..n).map(|j| 2.0 * (j as f64 % 3.0 - 1.0)).collect();
            for delta in [-1e-3, 1e-3, 1e-2, 1e-1] {
                let threshold = opt - delta * (1.0 + opt.abs());
                let mut d = DualActiveSet::new(&p).unwrap();
                let r = d.solve(&far, threshold, 0.0);
                assert_eq!(r.status, DualStatus::Solved, "seed {seed} δ {delta}");
                assert!(r.bound <= opt + tol, "seed {seed}: {} > {opt}", r.bound);
                if r.cut {
                    assert!(delta > 0.0, "seed {seed}: cut above the optimum");
                    assert!(
                        r.bound >= threshold,
                        "seed {seed}: {} < {threshold}",
                        r.bound
                    );
                    cuts += 1;
                } else {
                    let d2: f64 = (0..n)
                        .map(|j| d.eps[j] * (d.x[j] - d.xbar[j]).powi(2))
                        .sum();
                    let prox = d.objective() + 0.5 * d2;
                    let tracked = d.dual_value + d.prox_offset;
                    let scale = 1e-8 * (1.0 + d.dual_value.abs() + d.prox_offset.abs());
                    assert!(
                        (prox - tracked).abs() <= scale,
                        "seed {seed}: proximal objective {prox}, tracked {tracked}"
                    );
                }
                checked += 1;
            }
        }
        assert!(
            checked > 120 && cuts > 30,
            "{cuts} cuts in {checked} solves"
        );
    }

    /// With unboxed, strongly convex variables next to boxed flat ones, every early (inexact)
    /// proximal bound is below the exact optimum, and the converged one equals it.
    #[test]
    fn early_bounds_are_below_the_optimum() {
        let mut checked = 0;
        for seed in 0..200u64 {
            let Some((p, c)) = half_free_qp(seed) else {
                continue;
            };
            let mut d = DualActiveSet::new(&p).unwrap();
            let exact = d.solve(&vec![0.0; p.n], f64::INFINITY, 0.0);
            assert_eq!(exact.status, DualStatus::Solved, "seed {seed}");
            let tol = 1e-6 * (1.0 + c.bound.abs());
            assert!((exact.bound - c.bound).abs() < tol, "seed {seed}");
            // One proximal iteration from far away: a threshold below every value stops it
            // at the first iterate (the bound cannot prune, the iterate is not fractional, so
            // force the stop with threshold = -inf: f − slack ≥ −∞).
            let mut d = DualActiveSet::new(&p).unwrap();
            let far: Vec<f64> = (0..p.n).map(|j| 3.0 * (j as f64 % 3.0 - 1.0)).collect();
            let early = d.solve(&far, f64::NEG_INFINITY, 0.0);
            assert_eq!(early.status, DualStatus::Solved, "seed {seed}");
            assert_eq!(early.outer, 1, "seed {seed}");
            assert!(
                early.bound <= c.bound + tol,
                "seed {seed}: {} > {}",
                early.bound,
                c.bound
            );
            checked += 1;
        }
        assert!(checked > 100, "{checked}");
    }

    /// The Lagrangian bound of arbitrary multipliers and points is below the optimum (weak
    /// duality, whatever they are), and with the solver's own multipliers and minimiser it is
    /// the optimum: a wrong sign convention or a missing term fails one of the two.
    #[test]
    fn lagrangian_bounds_are_valid_and_tight_at_the_solution() {
        let mut rng = Rng(7);
        let (mut checked, mut tight) = (0, 0);
        for seed in 0..200u64 {
            let Some((p, c)) = half_free_qp(seed) else {
                continue;
            };
            let tol = 1e-6 * (1.0 + c.bound.abs());
            let mut d = DualActiveSet::new(&p).unwrap();
            let exact = d.solve(&vec![0.0; p.n], f64::INFINITY, 0.0);
            assert_eq!(exact.status, DualStatus::Solved, "seed {seed}");
            let (rows, x) = (d.working_set().to_vec(), d.x().to_vec());
            let mus = d.working_state().1.to_vec();
            let at_solution = d.lagrangian_bound(&x, &rows, &mus);
            assert!(
                at_solution <= c.bound + tol,
                "seed {seed}: {at_solution} > {}",
                c.bound
            );
            if at_solution >= c.bound - 1e-4 * (1.0 + c.bound.abs()) {
                tight += 1;
            }
            // Random rows, multipliers of both signs, a random point: still a lower bound.
            let total = p.m() + p.n;
            for _ in 0..20 {
                let k = 1 + (rng.next() * 6.0) as usize;
                let rows: Vec<usize> = (0..k)
                    .map(|_| (rng.next() * total as f64) as usize)
                    .collect();
                let mus: Vec<f64> = (0..k).map(|_| rng.range(-5.0, 5.0)).collect();
                let xbar: Vec<f64> = (0..p.n).map(|_| rng.range(-3.0, 3.0)).collect();
                let lb = d.lagrangian_bound(&xbar, &rows, &mus);
                assert!(lb <= c.bound + tol, "seed {seed}: {lb} > {}", c.bound);
            }
            checked += 1;
        }
        assert!(checked > 100, "{checked}");
        assert!(tight * 10 >= checked * 9, "tight on {tight} of {checked}");
    }

    /// Two free variables with curvature only on their sum and an implied box on their
    /// difference (a row): certifiable only in the coordinates (mid, difference), and there
    /// every early bound is below the optimum.
    #[test]
    fn difference_boxes_certify_flat_differences() {
        let mut checked = 0;
        for seed in 0..200u64 {
            let mut p = random_qp(seed, false);
            let mut entries = SUM_SQUARED_01.to_vec();
            entries.extend(p_entries(&p, |i, j, v| (i > 1 && j > 1).then_some(v)));
            set_p(&mut p, &entries);
            // x0 − x1 ∈ [lo, lo + 1] as a row; both variables unboxed.
            let lo = p.var_lower[0] - p.var_upper[1];
            let (mut ai, mut aj, mut av) = (vec![], vec![], vec![]);
            for (i, j, v) in p.a.triplets() {
                ai.push(i);
                aj.push(j);
                av.push(v);
            }
            let m = p.m();
            ai.extend([m, m]);
            aj.extend([0, 1]);
            av.extend([1.0, -1.0]);
            p.a = SparseMatrix::from_triplets(m + 1, p.n, &ai, &aj, &av).unwrap();
            p.lower.push(lo);
            p.upper.push(lo + 1.0);
            for j in 0..2 {
                p.var_lower[j] = f64::NEG_INFINITY;
                p.var_upper[j] = f64::INFINITY;
            }
            assert!(
                DualActiveSet::new(&p).is_err(),
                "seed {seed}: x0 − x1 is flat and free"
            );
            let mut qp = QpWorkspace::new(&p, &vec![false; p.n]).unwrap();
            let c = qp.solve();
            if c.status != QpStatus::Solved {
                continue;
            }
            let pair = [DifferenceBox {
                i: 0,
                j: 1,
                lower: lo,
                upper: lo + 1.0,
            }];
            // Not through new(): the problem itself has no certificate without the pair.
            let mut q = p.clone();
            q.var_lower[0] = -1e3;
            q.var_upper[0] = 1e3;
            let mut d = DualActiveSet::new(&q).unwrap();
            d.set_var_bounds(0, f64::NEG_INFINITY, f64::INFINITY);
            d.set_difference_boxes(&pair).unwrap();
            let far: Vec<f64> = (0..p.n).map(|j| 3.0 * (j as f64 % 3.0 - 1.0)).collect();
            let early = d.solve(&far, f64::NEG_INFINITY, 0.0);
            let tol = 1e-6 * (1.0 + c.bound.abs());
            assert_eq!(early.status, DualStatus::Solved, "seed {seed}");
            assert!(
                early.bound <= c.bound + tol,
                "seed {seed}: {} > {}",
                early.bound,
                c.bound
            );
            let exact = d.solve(d.x().to_vec().as_slice(), f64::INFINITY, 0.0);
            assert_eq!(exact.status, DualStatus::Solved, "seed {seed}");
            assert!(
                (exact.bound - c.bound).abs() < tol,
                "seed {seed}: {} vs {}",
                exact.bound,
                c.bound
            );
            checked += 1;
        }
        assert!(checked > 100, "{checked}");
    }

    /// The slack against its definition: `−slack` must be at most the minimum of
    /// `½zᵀPz − (Ed)ᵀz` over the shifted boxes (solved by clarabel), and equal to it when `P` has
    /// no coupling between the free and the boxed coordinates (the dropped Schur term is then
    /// zero on a separable, linear boxed part). Random `x`, `x̄`, with a difference pair.
    #[test]
    fn slack_matches_its_definition() {
        let mut checked = [0, 0];
        for separable in [false, true] {
            for seed in 0..300u64 {
                let mut p = random_qp(seed, false);
                let nf = p.n / 2;
                // Curvature on x0 + x1 (the pair's centre), the free half 2..nf, and (unless
                // separable) the rest of the random P.
                let mut entries = SUM_SQUARED_01.to_vec();
                entries.extend(p_entries(&p, |i, j, v| {
                    let keep = i > 1 && j > 1 && (!separable || (i < nf && j < nf));
                    keep.then_some(v + if i == j && i < nf { 0.5 } else { 0.0 })
                }));
                for j in 2..nf.max(2) {
                    if !entries.iter().any(|&(a, b, _)| a == j && b == j) {
                        entries.push((j, j, 0.5));
                    }
                }
                set_p(&mut p, &entries);
                for j in 2..nf {
                    p.var_lower[j] = f64::NEG_INFINITY;
                    p.var_upper[j] = f64::INFINITY;
                }
                let (lo, hi) = (-0.3, 0.7);
                let Ok(mut d) = DualActiveSet::new(&p) else {
                    continue;
                };
                let pair = [DifferenceBox {
                    i: 0,
                    j: 1,
                    lower: lo,
                    upper: hi,
                }];
                if d.set_difference_boxes(&pair).is_err() {
                    continue;
                }
                let mut rng = Rng(seed + 17);
                let n = p.n;
                for j in 0..n {
                    d.x[j] = rng.range(-1.0, 1.0);
                    d.xbar[j] = d.x[j] + rng.range(-30.0, 30.0);
                }
                for j in nf.max(2)..n {
                    d.x[j] = rng.range(p.var_lower[j], p.var_upper[j]);
                }
                let w01 = rng.range(lo, hi);
                d.x[0] = d.x[1] + w01;
                let slack = d.bound_slack();
                // min ½zᵀPz − (Ed)ᵀz, z = x' − x over the boxes of x' and lo ≤ x'0 − x'1 ≤ hi.
                let mut zq = p.clone();
                zq.q = (0..n).map(|j| -d.eps[j] * (d.x[j] - d.xbar[j])).collect();
                zq.r = 0.0;
                zq.a = SparseMatrix::from_triplets(1, n, &[0, 0], &[0, 1], &[1.0, -1.0]).unwrap();
                zq.lower = vec![lo - w01];
                zq.upper = vec![hi - w01];
                for j in 0..n {
                    // The pair's own boxes are not used by the bound: only its difference box.
                    let (l, u) = if j < 2 {
                        (f64::NEG_INFINITY, f64::INFINITY)
                    } else {
                        (p.var_lower[j], p.var_upper[j])
                    };
                    zq.var_lower[j] = l - d.x[j];
                    zq.var_upper[j] = u - d.x[j];
                }
                let mut qp = QpWorkspace::new(&zq, &vec![false; n]).unwrap();
                if qp.solve().status != QpStatus::Solved {
                    continue;
                }
                let v = zq.objective(qp.x());
                let tol = 1e-7 * (1.0 + slack.abs());
                assert!(
                    v >= -slack - tol,
                    "seed {seed}: min {v} < −slack {}",
                    -slack
                );
                if separable {
                    assert!(
                        (v + slack).abs() <= 1e-5 * (1.0 + slack.abs()),
                        "seed {seed}: min {v}, −slack {}",
                        -slack
                    );
                }
                checked[usize::from(separable)] += 1;
            }
        }
        assert!(checked[0] > 200 && checked[1] > 200, "{checked:?}");
    }
}
