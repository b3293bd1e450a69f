//! The active-set steps of one strictly convex QP: the primal point of a working set, the most
//! violated row, and adding or dropping rows until none is violated.

use super::factor::dot;
use super::{
    DualActiveSet, DualStatus, EQUAL, LOWER, MAX_MULTIPLIER, NOT_IN_W, PRICING_CANDIDATES,
    PRICING_FLOOR, PRIMAL_TOL, REDUCED_ROUNDING, UPPER,
};

impl DualActiveSet {
    /// The least-distance target `b` of row `r` on `side` (with the current `v`).
    pub(super) fn target(&self, r: usize, side: i8) -> f64 {
        let bound = if side == UPPER {
            self.hi[r]
        } else {
            self.lo[r]
        };
        // Eliminated variables: their part of the row is the constant a_rj·c_j (moved to the
        // bound), and their part of M_r·v (a_rj·y_j) is not in the reduced problem.
        bound - self.fixed_part(r) + self.free_row_at(r, &self.y)
    }

    /// `|M_r|²` without the eliminated variables.
    pub(super) fn mnorm2(&self, r: usize) -> f64 {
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
    pub(super) fn dependence_threshold(&self, r: usize) -> f64 {
        (self.dep_tol * self.mnorm2(r)).max(REDUCED_ROUNDING * self.m_norm2[r])
    }

    /// Whether row `r` is in the working set.
    pub(super) fn in_working_set(&self, r: usize) -> bool {
        self.pos[r] != NOT_IN_W
    }

    /// Value `a_r · x` of row `r` at `x` (its constant part on the eliminated variables, which
    /// `x` holds at their values, plus the rest).
    pub(super) fn row_value(&self, r: usize) -> f64 {
        if r < self.m {
            self.row_const[r] + self.free_row_at(r, &self.x)
        } else {
            self.x[r - self.m]
        }
    }

    /// `Σ a_rj z_j` over the variables that are not eliminated (rows `m..` are the variable
    /// bounds).
    pub(super) fn free_row_at(&self, r: usize, z: &[f64]) -> f64 {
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
    /// `L⁻ᵀ (u − v)` with an error of about `|u| · 1e-16 / √ε_j` (1e-8 on the walking problems, as large as the
    /// feasibility tolerance); the correction is computed from the small residual directly, so its
    /// own error is relative to it.
    pub(super) fn correct_x(&mut self) {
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
    pub(super) fn primal(&mut self) {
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
    /// method; re-evaluating a few rows costs a fraction of a scan over all of them. On the
    /// benchmark problems (active-set iterations, `valgrind --tool=callgrind` instructions and
    /// clarabel solves of `controller bench`; docs/performance.md) a few runners-up with a floor
    /// cut the instructions at about the same iterations, where runners-up kept across proximal
    /// iterations without a floor did worse: rows barely violated join the working set and some
    /// solves fail on nearly dependent rows, leaving the node to clarabel.
    pub(super) fn next_violated(&mut self) -> Option<(usize, i8, f64, f64)> {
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
    pub(super) fn side_towards(&self, i: usize, sigma: f64) -> i8 {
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
    pub(super) fn most_violated(&mut self) -> Option<(usize, i8, f64, f64)> {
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
    pub(super) fn scan(&self, top: &mut [(f64, usize)]) -> Option<(usize, i8, f64, f64)> {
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
    pub(super) fn inner(&mut self, iterations: &mut u32) -> DualStatus {
        if let Some(s) = self.fit_multipliers(iterations) {
            return s;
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
            let Some((k, side, sigma, viol)) = self.next_violated() else {
                // The steps are exact up to rounding relative to their size; clean the working
                // rows once and check again.
                self.correct_x();
                if self.most_violated().is_none() {
                    return self.final_status();
                }
                continue;
            };
            // A violated row on eliminated variables only is constant: no working set can move
            // it, the node is infeasible (an exact certificate: the fixed values violate it).
            if self.mnorm2(k) == 0.0 {
                return DualStatus::Infeasible;
            }
            match self.move_row(k, side, sigma, viol, iterations, &mut drift_fixes) {
                Ok(j) => joined = j,
                Err(s) => return s,
            }
        }
    }

    /// Phase 1 of [`Self::inner`]: the multipliers of the working set on the current data,
    /// dropping the rows whose multiplier would change sign. `Some` when the solve ends here.
    fn fit_multipliers(&mut self, iterations: &mut u32) -> Option<DualStatus> {
        let n = self.n;
        loop {
            *iterations += 1;
            if let Some(s) = self.stop(*iterations) {
                return Some(s);
            }
            let nw = self.w.len();
            Self::gram_solve(&self.g, &self.ginv, n, nw, &self.bw, &mut self.mu_star);
            if !self.mu_star[..nw].iter().all(|v| v.is_finite()) {
                return Some(DualStatus::Failed);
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
                    return None;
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
    }

    /// The status once no row is violated. The bound needs a dual-feasible working set: the
    /// ratio test ignores rounding-level coefficients and `correct_x` moves μ, so check the
    /// signs. Multipliers this large come from nearly dependent working rows, where the rounding
    /// of x is no longer negligible against the bound: clarabel answers.
    fn final_status(&self) -> DualStatus {
        let big = self.mu.iter().fold(1.0f64, |a, m| a.max(m.abs()));
        let wrong = (0..self.w.len())
            .any(|p| self.side[p] != EQUAL && -f64::from(self.side[p]) * self.mu[p] > 1e-9 * big);
        if wrong || big > MAX_MULTIPLIER {
            DualStatus::Failed
        } else {
            DualStatus::Solved
        }
    }

    /// Phase 2 of [`Self::inner`] for the violated row `k` (violation `viol`, direction
    /// `sigma`): steps until `k` joins the working set (`Ok(true)`), or the violation turns out
    /// to be the working rows' drift, corrected (`Ok(false)`); `Err` when the solve ends.
    fn move_row(
        &mut self,
        k: usize,
        side: i8,
        sigma: f64,
        mut viol: f64,
        iterations: &mut u32,
        drift_fixes: &mut u32,
    ) -> Result<bool, DualStatus> {
        let n = self.n;
        let mut mu_k = 0.0;
        loop {
            *iterations += 1;
            if let Some(s) = self.stop(*iterations) {
                return Err(s);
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
            let (block, t_part, pmax) = self.ratio_test(sigma);
            if !independent && block.is_none() {
                // Farkas certificate — unless the violation is only the drift of the working
                // rows.
                if self.farkas_margin(k, sigma) > 10.0 * PRIMAL_TOL * (1.0 + pmax) {
                    return Err(DualStatus::Infeasible);
                }
                if *drift_fixes >= 2 {
                    return Err(DualStatus::Failed);
                }
                *drift_fixes += 1;
                self.correct_x();
                return Ok(false);
            }
            let full = t_full <= t_part;
            let t = if full { t_full } else { t_part };
            if !t.is_finite() {
                return Err(DualStatus::Failed);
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
                return Ok(true);
            }
            let b = block.expect("a partial step has a blocking row");
            self.mu[b] = 0.0;
            self.remove(b);
        }
    }

    /// Ratio test on `μ_W − tσr` (`r` in `tmp2`), ignoring coefficients at rounding level; ties
    /// go to the largest coefficient (best-conditioned exchange). Returns the blocking position,
    /// the step to it and the largest coefficient.
    fn ratio_test(&self, sigma: f64) -> (Option<usize>, f64, f64) {
        let nw = self.w.len();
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
        (block, t_part, pmax)
    }

    /// How far row `k`'s bound (on side `sigma`) lies beyond the value the working rows imply
    /// for it with them at their bounds (`Σ r_j bound_j`, `r` in `tmp2`): positive, a Farkas
    /// certificate of infeasibility; else the violation is the working rows' drift.
    fn farkas_margin(&self, k: usize, sigma: f64) -> f64 {
        let mut implied = 0.0;
        for p in 0..self.w.len() {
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
        sigma * (bound_k - implied)
    }
}
