//! Fixed-variable elimination: the variables a node fixes and `P` couples to no other leave the
//! factorisation; rows are split into their free part and a constant.

use super::{DualActiveSet, EQUAL, LOWER, PRIMAL_TOL, UPPER};

impl DualActiveSet {
    /// After a bound change: equalities become free-sign, sides whose bound vanished are dropped.
    pub(super) fn fix_sides(&mut self) {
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

    /// The fixed part `Σ a_rj c_j` of row `r` on the eliminated variables.
    pub(super) fn fixed_part(&self, r: usize) -> f64 {
        if r < self.m {
            self.row_const[r]
        } else {
            // Bound rows of eliminated variables are never used.
            0.0
        }
    }

    /// Whether `r` is the bound row of an eliminated variable.
    pub(super) fn eliminated(&self, r: usize) -> bool {
        r >= self.m && self.elim[r - self.m]
    }

    /// Fixed-variable elimination (module docs). A variable that `P` couples to no other has
    /// `M_i = a_ij/√ε_j`, `D_i = a_ij/ε_j` on it, so when its bounds fix it at `c_j` it can leave
    /// the least-distance problem: its row of the working set goes, the Gram matrix loses
    /// `a_ij a_kj/ε_j` ([`Self::schur`]), the targets lose its part ([`Self::target`]) and `x_j`
    /// is held at `c_j`. The walking MIQP's binaries are such variables, and their bounds are a
    /// large share of the working rows at a typical node. Recomputes the set from the current
    /// bounds; when it changed, the working set's factor follows it by rank-1 changes
    /// ([`Self::update_factor`]: cheaper than refactorising, with the same nodes up to rounding),
    /// or is factorised again without those rows ([`Self::rebuild_working_set`]). Only the rows
    /// with an entry on a variable whose elimination or value changed are split again (cheaper
    /// than splitting every row; docs/performance.md says how such changes are measured).
    pub(super) fn refresh_elimination(&mut self) {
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

    /// Splits row `r` of `A` into its entries on the free variables and its constant part on
    /// the eliminated ones.
    pub(super) fn split_row(&mut self, r: usize) {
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
    pub(super) fn constant_holds(&self, r: usize) -> bool {
        let c = self.row_const[r];
        self.free_end[r] == self.row_ptr[r]
            && c >= self.lo[r] - PRIMAL_TOL
            && c <= self.hi[r] + PRIMAL_TOL
    }

    /// Holds the eliminated variables at their values.
    pub(super) fn pin_eliminated(&mut self) {
        for &j in &self.elim_list {
            self.x[j] = self.lo[self.m + j];
        }
    }
}
