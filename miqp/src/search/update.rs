//! The data of the next solve: `update_*` and `set_*` of [`BranchAndBound`] (checked, then
//! applied in place), and [`BranchAndBound::shift_tree`].

use std::sync::PoisonError;

use super::{Core, Worker};
use crate::problem::{binary_bounds, check_binary_bounds, check_bounds};
use crate::relax::clarabel::{RowSlots, NO_ROW};
use crate::{Bits, BranchAndBound, DifferenceBox, Shift, UpdateError};

impl BranchAndBound {
    pub(super) fn compute_root_fixings(&mut self) {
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

    pub(super) fn compute_indifferent(&mut self) {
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
            return Err(crate::ProblemError::NotFinite {
                field: "q",
                index: i,
                value: q[i],
            }
            .into());
        }
        self.core.q.copy_from_slice(q);
        self.compute_indifferent();
        let w = self.own_worker_and_stale_helpers();
        w.qp.set_q(q);
        if let Some(d) = &mut w.dual {
            d.set_q(q);
        }
        Ok(())
    }

    /// Replaces the constant term `r` (finite).
    pub fn update_r(&mut self, r: f64) -> Result<(), UpdateError> {
        if !r.is_finite() {
            return Err(crate::ProblemError::NotFinite {
                field: "r",
                index: 0,
                value: r,
            }
            .into());
        }
        self.core.r = r;
        Ok(())
    }

    /// Sets the objective floor: a constant `c₀` such that every `x` within the variable bounds
    /// (satisfying the rows or not) has `½xᵀPx + qᵀx + r ≥ c₀ + Σ_j q_j x_j`, the sum over the
    /// binaries `j` (with the current `q`). That holds when the objective is a sum of squares
    /// free of binaries plus terms linear in the binaries, `c₀` being those terms' constant, and
    /// plus nonnegative linear terms on continuous variables bounded below by 0 (e.g. the walking
    /// controller's objective floor, with its slacks). A node whose floor
    /// `c₀ + Σ_fixed q_j v_j + Σ_free min(0, q_j)` reaches the pruning threshold is closed without
    /// a QP. `-∞` (the default) switches it off. The caller vouches for `c₀`; this solver only
    /// checks that `P` has no entry on a binary (otherwise no such `c₀` can hold for all `x`).
    pub fn update_objective_floor(&mut self, c0: f64) -> Result<(), UpdateError> {
        if c0.is_nan() || c0 == f64::INFINITY {
            return Err(crate::ProblemError::NotFinite {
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
        self.sync_helpers();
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
    /// (The walking controller puts its foot-configuration binaries last: far fewer nodes on its
    /// hardest problems.) An index that is not a binary is an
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

    /// Declares how this problem's variables and rows reappear in the next one ([`Shift`]),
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

    /// Makes the next [`Self::solve`] start from the regions of the last one, moved forward by
    /// the [`Shift`] (tree reuse, see `search/regions.rs`): regions that agree with the last
    /// incumbent on the binaries leaving the preview, each first bounded by the Lagrangian bound
    /// of its carried multipliers on the new data, then, if that bound does not close it, solved
    /// as a node (from its carried working set, centred at its carried values of the variables
    /// without a box, see `solve_node`; a region without decisions is solved as the root).
    /// Returns false (the next solve starts from the root) without a shift, without an
    /// incumbent, or when the last search did not record all its regions. Call it before or
    /// after the `update_*` calls of the new problem: only the next `solve` uses it.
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
        self.core.row_lower.copy_from_slice(lower);
        self.core.row_upper.copy_from_slice(upper);
        let w = self.own_worker_and_stale_helpers();
        w.prop.lower.copy_from_slice(lower);
        w.prop.upper.copy_from_slice(upper);
        w.qp.set_row_bounds(lower, upper);
        if let Some(d) = &mut w.dual {
            d.set_row_bounds(lower, upper);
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
        self.core.var_lower.copy_from_slice(lower);
        self.core.var_upper.copy_from_slice(upper);
        let (first, rest) = self.workers.split_first_mut().expect("at least one worker");
        for w in rest {
            w.stale = true;
        }
        set_var_bounds(first, lower, upper, &self.core.is_binary);
        self.compute_root_fixings();
        Ok(())
    }
}

impl BranchAndBound {
    /// The calling thread's worker, after marking every helper's worker stale (it takes the
    /// new data over when it next runs, [`Core::sync_helper`]).
    fn own_worker_and_stale_helpers(&mut self) -> &mut Worker {
        let (first, rest) = self.workers.split_first_mut().expect("at least one worker");
        for w in rest {
            w.stale = true;
        }
        first
    }

    /// Brings every helper's worker up to date now (before changes that are not deferred).
    pub(super) fn sync_helpers(&mut self) {
        let (_, rest) = self.workers.split_first_mut().expect("at least one worker");
        for w in rest {
            self.core.sync_helper(w);
        }
    }
}

impl Core {
    /// Gives a helper's worker the problem's current bounds and `q` if it is stale (called on
    /// the helper's thread as its job starts, or between solves): what the `update_*` calls did
    /// to the calling thread's worker, with its own continuous activities.
    pub(super) fn sync_helper(&self, w: &mut Worker) {
        if !w.stale {
            return;
        }
        w.prop.lower.copy_from_slice(&self.row_lower);
        w.prop.upper.copy_from_slice(&self.row_upper);
        w.qp.set_row_bounds(&self.row_lower, &self.row_upper);
        if let Some(d) = &mut w.dual {
            d.set_row_bounds(&self.row_lower, &self.row_upper);
        }
        set_var_bounds(w, &self.var_lower, &self.var_upper, &self.is_binary);
        w.qp.set_q(&self.q);
        if let Some(d) = &mut w.dual {
            d.set_q(&self.q);
        }
        w.stale = false;
    }
}

/// A worker's variable bounds (checked already): its propagator's (with the continuous
/// activities), clarabel's bound rows of the continuous variables, the dense solver's.
fn set_var_bounds(w: &mut Worker, lower: &[f64], upper: &[f64], is_binary: &[bool]) {
    w.prop.set_var_bounds(lower, upper);
    w.qp.set_continuous_bounds(lower, upper, is_binary);
    if let Some(d) = &mut w.dual {
        for j in (0..lower.len()).filter(|&j| !is_binary[j]) {
            d.set_var_bounds(j, lower[j], upper[j]);
        }
    }
}

pub(super) fn finiteness(
    field: &'static str,
    index: usize,
    was: bool,
    v: f64,
) -> Result<(), UpdateError> {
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
mod tests;
