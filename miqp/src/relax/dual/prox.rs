//! The proximal-point iteration: one node QP as a sequence of strictly convex QPs with moving
//! centres, stopped when the certified bound is tight enough or proves the node pruned.

use super::factor::{backward, forward};
use super::{
    DualActiveSet, DualResult, DualStatus, EXTRAPOLATE_MAX_RHO, EXTRAPOLATE_MIN_RHO, MAX_OUTER,
};

impl DualActiveSet {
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
    /// The cut saves both instructions and active-set iterations, warm and cold, on the benchmark
    /// problems (measured with `valgrind --tool=callgrind` on `controller bench`, as
    /// docs/performance.md describes).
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

    /// The next proximal centre. With the working set settled, the proximal iterates converge
    /// linearly, `d_{k+1} ≈ ρ d_k`, `ρ = ε/(ε + λ)` for the direction of smallest curvature `λ`
    /// along the face relative to its weight `ε` (close to 1 on walking problems with one weight
    /// for all variables: the jerk regulariser is tiny; see [`EPS_BOXED`]), so after a plain step the
    /// centre is extrapolated to the limit of that geometric sequence, `x + ρ/(1 − ρ)·d`
    /// (Aitken). Any centre gives a valid bound, so this only changes how fast the slack
    /// shrinks.
    pub(super) fn next_centre(&mut self, plain_last: &mut bool) {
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
    pub(super) fn prox_offset(&self) -> f64 {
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

    /// `½xᵀPx + qᵀx` at `x()`.
    pub(super) fn objective(&self) -> f64 {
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
}
