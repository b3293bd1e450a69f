//! Activity-based bound propagation that fixes binaries (no QP involved).
//!
//! For every row `lower_i ≤ Σ_j a_ij x_j ≤ upper_i` the minimum and maximum activity over the
//! current box (binaries free in {0, 1} or fixed, continuous variables within their bounds) are
//! computed. A row whose activity bound involves an unbounded variable gives no information on
//! that side. Then:
//! - `min activity > upper + tol` or `max activity < lower − tol` proves the node infeasible;
//! - a free binary whose other value would push the min activity above `upper + tol` (or the max
//!   activity below `lower − tol`) is fixed to the value that does not.
//!
//! Passes over all rows repeat until nothing changes or the pass limit is reached. Separately,
//! [`Propagator::fix_indifferent`] fixes the binaries without cost whose rows hold for either
//! value. The tolerance is
//! `tol = 1e-9 · (1 + |bound|)`. Works on a row-wise (CSR) copy of `A` built at set-up; nothing
//! here allocates after [`Propagator::new`].
//!
//! A branch-and-bound child differs from its parent, already propagated to a fixed point, by one
//! binary: [`Propagator::run_after`] visits only the rows of that binary, and then those of every
//! binary it fixes in turn, which reaches the same fixed point as the passes over all rows (the
//! fixing rules only ever add fixings) at a fraction of the cost.

use std::collections::VecDeque;

use crate::problem::SparseMatrix;
use crate::Bits;

/// Marker in `bin_pos` for a continuous variable.
const CONTINUOUS: u32 = u32::MAX;

/// Result of [`Propagator::run`].
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub(crate) enum Propagation {
    /// No contradiction found; `fixed` binaries were newly fixed.
    Feasible {
        /// Number of binaries fixed by this run.
        fixed: u32,
    },
    /// Some row cannot be satisfied within the box: prune.
    Infeasible,
}

/// Row-wise copy of `A` and the current bounds the propagation reasons with.
pub(crate) struct Propagator {
    /// Row bounds (kept in sync with the solver's updates).
    pub(crate) lower: Vec<f64>,
    pub(crate) upper: Vec<f64>,
    /// Variable bounds; only the continuous variables' entries are read. Changed through
    /// [`Self::set_var_bounds`], which keeps `cont_min`/`cont_max` in step.
    var_lower: Vec<f64>,
    var_upper: Vec<f64>,
    /// Per row, the smallest and largest activity of its continuous part over the variable
    /// bounds (±∞ when a needed bound is missing), and its binary entries (position in the
    /// binary list, coefficient), CSR: a row visit reads only those, far cheaper than reading
    /// every entry of the row (`Propagator::row` under `valgrind --tool=callgrind`).
    cont_min: Vec<f64>,
    cont_max: Vec<f64>,
    /// Per row, its nonzero continuous entries (column, coefficient) in row order, CSR: what
    /// `cont_min`/`cont_max` are summed over, without reading the binary and zero entries.
    cont_ptr: Vec<usize>,
    cont_j: Vec<u32>,
    cont_a: Vec<f64>,
    bin_ptr: Vec<usize>,
    bin_k: Vec<u32>,
    bin_a: Vec<f64>,
    max_passes: u32,
    /// The rows of each binary position: `bin_rows[bin_row_ptr[k]..bin_row_ptr[k + 1]]`.
    bin_row_ptr: Vec<usize>,
    bin_rows: Vec<u32>,
    /// Work list of [`Self::run_after`] (rows, and which are on it) and the binaries one row
    /// fixed.
    queue: VecDeque<u32>,
    queued: Vec<bool>,
    fixed_now: Vec<u32>,
    /// The last [`Self::run`] or [`Self::run_after`] reached a fixed point (no pass limit hit,
    /// no infeasible row).
    complete: bool,
}

fn tol(bound: f64) -> f64 {
    1e-9 * (1.0 + bound.abs())
}

impl Propagator {
    /// Builds the CSR copy of `a`. `binaries[k]` is the variable of binary position `k`.
    #[allow(clippy::too_many_arguments)]
    pub(crate) fn new(
        a: &SparseMatrix,
        binaries: &[usize],
        lower: &[f64],
        upper: &[f64],
        var_lower: &[f64],
        var_upper: &[f64],
        max_passes: u32,
    ) -> Self {
        let m = a.nrows;
        let mut row_ptr = vec![0usize; m + 1];
        for &r in &a.rowval {
            row_ptr[r + 1] += 1;
        }
        for i in 0..m {
            row_ptr[i + 1] += row_ptr[i];
        }
        let mut fill = row_ptr.clone();
        let mut col_idx = vec![0usize; a.nnz()];
        let mut vals = vec![0.0; a.nnz()];
        for (r, c, v) in a.triplets() {
            col_idx[fill[r]] = c;
            vals[fill[r]] = v;
            fill[r] += 1;
        }
        let mut bin_pos = vec![CONTINUOUS; a.ncols];
        for (k, &j) in binaries.iter().enumerate() {
            bin_pos[j] = k as u32;
        }
        let nb = binaries.len();
        let mut bin_row_ptr = vec![0usize; nb + 1];
        for &j in &col_idx {
            if bin_pos[j] != CONTINUOUS {
                bin_row_ptr[bin_pos[j] as usize + 1] += 1;
            }
        }
        for k in 0..nb {
            bin_row_ptr[k + 1] += bin_row_ptr[k];
        }
        let mut bin_rows = vec![0u32; bin_row_ptr[nb]];
        let mut at = bin_row_ptr.clone();
        for i in 0..m {
            for &j in &col_idx[row_ptr[i]..row_ptr[i + 1]] {
                if bin_pos[j] != CONTINUOUS {
                    let k = bin_pos[j] as usize;
                    bin_rows[at[k]] = i as u32;
                    at[k] += 1;
                }
            }
        }
        let (mut bin_ptr, mut bin_k, mut bin_a) = (vec![0usize; m + 1], Vec::new(), Vec::new());
        for i in 0..m {
            for k in row_ptr[i]..row_ptr[i + 1] {
                let pos = bin_pos[col_idx[k]];
                if pos != CONTINUOUS && vals[k] != 0.0 {
                    bin_k.push(pos);
                    bin_a.push(vals[k]);
                }
            }
            bin_ptr[i + 1] = bin_k.len();
        }
        let (mut cont_ptr, mut cont_j, mut cont_a) = (vec![0usize; m + 1], Vec::new(), Vec::new());
        for i in 0..m {
            for k in row_ptr[i]..row_ptr[i + 1] {
                // The entries `continuous_activities` sums: not zero (NaN included), continuous.
                if !(vals[k] == 0.0 || bin_pos[col_idx[k]] != CONTINUOUS) {
                    cont_j.push(col_idx[k] as u32);
                    cont_a.push(vals[k]);
                }
            }
            cont_ptr[i + 1] = cont_j.len();
        }
        let mut p = Propagator {
            lower: lower.to_vec(),
            upper: upper.to_vec(),
            var_lower: var_lower.to_vec(),
            var_upper: var_upper.to_vec(),
            cont_min: vec![0.0; m],
            cont_max: vec![0.0; m],
            cont_ptr,
            cont_j,
            cont_a,
            bin_ptr,
            bin_k,
            bin_a,
            max_passes: max_passes.max(1),
            bin_row_ptr,
            bin_rows,
            queue: VecDeque::with_capacity(m),
            queued: vec![false; m],
            fixed_now: Vec::with_capacity(nb),
            complete: false,
        };
        p.continuous_activities();
        p
    }

    /// Replaces the variable bounds (only the continuous variables' are read).
    pub(crate) fn set_var_bounds(&mut self, lower: &[f64], upper: &[f64]) {
        self.var_lower.copy_from_slice(lower);
        self.var_upper.copy_from_slice(upper);
        self.continuous_activities();
    }

    /// The bounds of variable `j`.
    pub(crate) fn var_bounds(&self, j: usize) -> (f64, f64) {
        (self.var_lower[j], self.var_upper[j])
    }

    /// Recomputes `cont_min` and `cont_max` from the variable bounds (O(nnz)).
    fn continuous_activities(&mut self) {
        for i in 0..self.lower.len() {
            let (mut lo, mut hi) = (0.0f64, 0.0f64);
            let entries = self.cont_ptr[i]..self.cont_ptr[i + 1];
            for (&j, &a) in self.cont_j[entries.clone()]
                .iter()
                .zip(&self.cont_a[entries])
            {
                let (l, u) = (self.var_lower[j as usize], self.var_upper[j as usize]);
                let (for_min, for_max) = if a > 0.0 { (l, u) } else { (u, l) };
                lo = if for_min.is_finite() {
                    lo + a * for_min
                } else {
                    f64::NEG_INFINITY
                };
                hi = if for_max.is_finite() {
                    hi + a * for_max
                } else {
                    f64::INFINITY
                };
            }
            self.cont_min[i] = lo;
            self.cont_max[i] = hi;
        }
    }

    /// Changes the pass limit (at least one pass).
    pub(crate) fn set_max_passes(&mut self, passes: u32) {
        self.max_passes = passes.max(1);
    }

    /// Propagates over all rows, fixing binaries in (`fixed`, `value`) in place. Binary `k` is
    /// fixed when bit `k` of `fixed` is set, to the value of bit `k` of `value`.
    pub(crate) fn run(&mut self, fixed: &mut Bits, value: &mut Bits) -> Propagation {
        let mut total = 0u32;
        let mut fixed_now = std::mem::take(&mut self.fixed_now);
        self.complete = false;
        let mut result = None;
        for _ in 0..self.max_passes {
            let mut changed = 0u32;
            for i in 0..self.lower.len() {
                fixed_now.clear();
                match self.row(i, fixed, value, &mut fixed_now) {
                    None => {
                        result = Some(Propagation::Infeasible);
                        break;
                    }
                    Some(c) => changed += c,
                }
            }
            if result.is_some() {
                break;
            }
            total += changed;
            if changed == 0 {
                self.complete = true;
                break;
            }
        }
        self.fixed_now = fixed_now;
        result.unwrap_or(Propagation::Feasible { fixed: total })
    }

    /// [`Self::run`] for a node whose parent's run was complete ([`Self::complete`]) and which
    /// differs from it by binary position `seed`, now fixed: only the rows of `seed` are
    /// visited, and then the rows of every binary fixed on the way, until none is left. Reaches
    /// the fixed point [`Self::run`] would (no pass limit applies).
    pub(crate) fn run_after(
        &mut self,
        seed: usize,
        fixed: &mut Bits,
        value: &mut Bits,
    ) -> Propagation {
        let mut queue = std::mem::take(&mut self.queue);
        let mut fixed_now = std::mem::take(&mut self.fixed_now);
        self.complete = false;
        self.enqueue(seed, &mut queue);
        let mut total = 0u32;
        let mut result = None;
        while let Some(i) = queue.pop_front() {
            let i = i as usize;
            self.queued[i] = false;
            fixed_now.clear();
            match self.row(i, fixed, value, &mut fixed_now) {
                None => {
                    result = Some(Propagation::Infeasible);
                    break;
                }
                Some(c) => total += c,
            }
            for &k in &fixed_now {
                self.enqueue(k as usize, &mut queue);
            }
        }
        for i in queue.drain(..) {
            self.queued[i as usize] = false;
        }
        self.complete = result.is_none();
        self.queue = queue;
        self.fixed_now = fixed_now;
        result.unwrap_or(Propagation::Feasible { fixed: total })
    }

    /// Whether the last [`Self::run`] or [`Self::run_after`] reached a fixed point: then a child
    /// of that node may be propagated with [`Self::run_after`].
    pub(crate) fn complete(&self) -> bool {
        self.complete
    }

    /// Fixes to 0 every free binary position of `indifferent` whose rows all hold over the
    /// current box whatever its value (activity bounds, as in [`Self::run`]), and returns how
    /// many it fixed. For a binary without cost or curvature (the caller's `indifferent`) this
    /// loses nothing: any point of the node with it at 1 is still feasible with it at 0, at the
    /// same objective. So both children of a branching on it would hold the same problem
    /// (measured on the walking MIQP, where the foot configuration δ of a slot without an event
    /// is such a binary: sibling subtrees with equal bounds node for node). A fixing makes no
    /// row imply anything new (its rows hold over the whole box), so a propagated fixed point
    /// stays one.
    pub(crate) fn fix_indifferent(
        &self,
        indifferent: &Bits,
        fixed: &mut Bits,
        value: &mut Bits,
    ) -> u32 {
        let mut count = 0;
        for k in 0..self.bin_row_ptr.len() - 1 {
            if !indifferent.get(k) || fixed.get(k) {
                continue;
            }
            let rows = &self.bin_rows[self.bin_row_ptr[k]..self.bin_row_ptr[k + 1]];
            if rows
                .iter()
                .all(|&i| self.row_holds(i as usize, fixed, value))
            {
                fixed.set(k, true);
                value.set(k, false);
                count += 1;
            }
        }
        count
    }

    /// The smallest and largest activity of row `i` over the current box (the continuous part
    /// from the cache, ±∞ without a needed bound; free binaries in {0, 1}), and how many of its
    /// binaries are free.
    fn activity(&self, i: usize, fixed: &Bits, value: &Bits) -> (f64, f64, u32) {
        let range = self.bin_ptr[i]..self.bin_ptr[i + 1];
        let (mut min_act, mut max_act) = (self.cont_min[i], self.cont_max[i]);
        let mut free_bins = 0u32;
        for (&p, &a) in self.bin_k[range.clone()].iter().zip(&self.bin_a[range]) {
            let p = p as usize;
            if fixed.get(p) {
                if value.get(p) {
                    min_act += a;
                    max_act += a;
                }
            } else {
                free_bins += 1;
                if a > 0.0 {
                    max_act += a;
                } else {
                    min_act += a;
                }
            }
        }
        (min_act, max_act, free_bins)
    }

    /// Whether row `i` holds at every point of the current box (its free binaries in {0, 1}).
    fn row_holds(&self, i: usize, fixed: &Bits, value: &Bits) -> bool {
        let (lo, up) = (self.lower[i], self.upper[i]);
        let (min_act, max_act, _) = self.activity(i, fixed, value);
        // Without tolerance: the binary at 0 is then exactly as feasible as at 1 (rounding can
        // only miss a fixing). An infinite activity (a missing variable bound) fails the
        // comparison with a finite row bound, as it should.
        (lo == f64::NEG_INFINITY || min_act >= lo) && (up == f64::INFINITY || max_act <= up)
    }

    /// Puts the rows of binary position `k` that are not on `queue` at its end. The queue never
    /// outgrows its capacity `m` (no allocation): a row is on it at most once.
    fn enqueue(&mut self, k: usize, queue: &mut VecDeque<u32>) {
        for &i in &self.bin_rows[self.bin_row_ptr[k]..self.bin_row_ptr[k + 1]] {
            if !self.queued[i as usize] {
                self.queued[i as usize] = true;
                queue.push_back(i);
            }
        }
    }

    /// Processes row `i`; `None` if it proves infeasibility, else the number of fixings, whose
    /// binary positions are appended to `fixed_now`.
    fn row(
        &self,
        i: usize,
        fixed: &mut Bits,
        value: &mut Bits,
        fixed_now: &mut Vec<u32>,
    ) -> Option<u32> {
        let (lo, up) = (self.lower[i], self.upper[i]);
        if lo == f64::NEG_INFINITY && up == f64::INFINITY {
            return Some(0);
        }
        let range = self.bin_ptr[i]..self.bin_ptr[i + 1];
        let (ks, avals) = (&self.bin_k[range.clone()], &self.bin_a[range]);
        let (min_act, max_act, free_bins) = self.activity(i, fixed, value);
        // Finite binary terms never turn an infinite continuous part finite.
        let (min_inf, max_inf) = (min_act == f64::NEG_INFINITY, max_act == f64::INFINITY);
        let up_active = up.is_finite() && !min_inf;
        let lo_active = lo.is_finite() && !max_inf;
        if up_active && min_act > up + tol(up) {
            return None;
        }
        if lo_active && max_act < lo - tol(lo) {
            return None;
        }
        if free_bins == 0 || !(up_active || lo_active) {
            return Some(0);
        }
        let mut fixings = 0u32;
        for (&p, &a) in ks.iter().zip(avals) {
            let p = p as usize;
            if fixed.get(p) {
                continue;
            }
            // The value giving the smallest / largest contribution of this binary.
            let (v_min, v_max) = if a > 0.0 {
                (false, true)
            } else {
                (true, false)
            };
            // Moving off v_min raises the min activity by |a|, off v_max lowers the max by |a|.
            let need_min = up_active && min_act + a.abs() > up + tol(up);
            let need_max = lo_active && max_act - a.abs() < lo - tol(lo);
            let v = match (need_min, need_max) {
                (false, false) => continue,
                (true, false) => v_min,
                (false, true) => v_max,
                (true, true) => return None,
            };
            fixed.set(p, true);
            value.set(p, v);
            fixed_now.push(p as u32);
            fixings += 1;
        }
        Some(fixings)
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn set_lower(p: &mut Propagator, j: usize, v: f64) {
        let (mut vl, vu) = (p.var_lower.clone(), p.var_upper.clone());
        vl[j] = v;
        p.set_var_bounds(&vl, &vu);
    }

    /// A row for the tests: its `(variable, coefficient)` entries, lower and upper bound.
    type Row<'a> = (&'a [(usize, f64)], f64, f64);
    type OwnedRow = (Vec<(usize, f64)>, f64, f64);

    fn prop(rows: &[Row], n: usize, binaries: &[usize]) -> Propagator {
        let mut ri = Vec::new();
        let mut ci = Vec::new();
        let mut vi = Vec::new();
        for (i, (entries, _, _)) in rows.iter().enumerate() {
            for &(j, v) in entries.iter() {
                ri.push(i);
                ci.push(j);
                vi.push(v);
            }
        }
        let a = SparseMatrix::from_triplets(rows.len(), n, &ri, &ci, &vi).unwrap();
        let lower: Vec<f64> = rows.iter().map(|r| r.1).collect();
        let upper: Vec<f64> = rows.iter().map(|r| r.2).collect();
        let mut vl = vec![f64::NEG_INFINITY; n];
        let mut vu = vec![f64::INFINITY; n];
        for &b in binaries {
            vl[b] = 0.0;
            vu[b] = 1.0;
        }
        Propagator::new(&a, binaries, &lower, &upper, &vl, &vu, 20)
    }

    const INF: f64 = f64::INFINITY;

    #[test]
    fn x_plus_y_equals_one_fixes_the_other() {
        // x0 + x1 = 1 with x0 fixed to 1 → x1 = 0.
        let mut p = prop(&[(&[(0, 1.0), (1, 1.0)], 1.0, 1.0)], 2, &[0, 1]);
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        f.set(0, true);
        v.set(0, true);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Feasible { fixed: 1 });
        assert!(f.get(1) && !v.get(1));
        // Both fixed to 1 → infeasible without any QP.
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        for k in 0..2 {
            f.set(k, true);
            v.set(k, true);
        }
        assert_eq!(p.run(&mut f, &mut v), Propagation::Infeasible);
    }

    #[test]
    fn binaries_whose_rows_hold_either_way_are_fixed_to_zero() {
        // Binaries g (0), d1 (1), d2 (2); continuous z ∈ [0, 1] (3), y free (4).
        // |d2 − d1| ≤ 1 − g (δ held through double support), z + d2 ≤ 2, y + d1 ≤ 5.
        let rows: [Row; 4] = [
            (&[(2, 1.0), (1, -1.0), (0, 1.0)], -INF, 1.0),
            (&[(1, 1.0), (2, -1.0), (0, 1.0)], -INF, 1.0),
            (&[(3, 1.0), (2, 1.0)], -INF, 2.0),
            (&[(4, 1.0), (1, 1.0)], -INF, 5.0),
        ];
        let mut p = prop(&rows, 5, &[0, 1, 2]);
        let (mut vl, mut vu) = (p.var_lower.clone(), p.var_upper.clone());
        (vl[3], vu[3]) = (0.0, 1.0);
        p.set_var_bounds(&vl, &vu);
        let mut indifferent = Bits::ZERO;
        indifferent.set(1, true);
        indifferent.set(2, true);
        // g free: g = 1 would tie d2 to d1, so neither is indifferent.
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        assert_eq!(p.fix_indifferent(&indifferent, &mut f, &mut v), 0);
        assert_eq!(f, Bits::ZERO);
        // g = 0: d2's rows hold either way (z + d2 ≤ 2 over z ∈ [0, 1]); d1's row with the
        // unbounded y does not.
        f.set(0, true);
        assert_eq!(p.fix_indifferent(&indifferent, &mut f, &mut v), 1);
        assert!(f.get(2) && !v.get(2) && !f.get(1));
        // A tighter row on d2 (z + d2 ≤ 1.5) binds at z = 1, d2 = 1: not fixed.
        let mut tight = rows;
        tight[2].2 = 1.5;
        let mut p = prop(&tight, 5, &[0, 1, 2]);
        p.set_var_bounds(&vl, &vu);
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        f.set(0, true);
        assert_eq!(p.fix_indifferent(&indifferent, &mut f, &mut v), 0);
        // Only the positions given are considered.
        let mut p = prop(&rows, 5, &[0, 1, 2]);
        p.set_var_bounds(&vl, &vu);
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        f.set(0, true);
        assert_eq!(p.fix_indifferent(&Bits::ZERO, &mut f, &mut v), 0);
    }

    #[test]
    fn cardinality_and_chains_reach_a_fixed_point() {
        // x0 + x1 + x2 ≥ 3 fixes all three to 1; then x2 − x3 ≤ 0 fixes x3 = 1 (second pass via
        // row order: the implication row comes first so a second pass is needed).
        let mut p = prop(
            &[
                (&[(2, 1.0), (3, -1.0)], -INF, 0.0),
                (&[(0, 1.0), (1, 1.0), (2, 1.0)], 3.0, INF),
            ],
            4,
            &[0, 1, 2, 3],
        );
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Feasible { fixed: 4 });
        for k in 0..4 {
            assert!(f.get(k) && v.get(k), "binary {k}");
        }
        // Σ ≤ 1 with x0 = 1 fixes the others to 0.
        let mut p = prop(
            &[(&[(0, 1.0), (1, 1.0), (2, 1.0)], -INF, 1.0)],
            3,
            &[0, 1, 2],
        );
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        f.set(0, true);
        v.set(0, true);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Feasible { fixed: 2 });
        assert!(f.get(1) && !v.get(1) && f.get(2) && !v.get(2));
    }

    #[test]
    fn continuous_variables_count_only_when_bounded() {
        // x0 (binary) + y (continuous) ≤ 0.5 with y unbounded: no information.
        let mut p = prop(&[(&[(0, 1.0), (1, 1.0)], -INF, 0.5)], 2, &[0]);
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Feasible { fixed: 0 });
        assert!(!f.get(0));
        // With y ≥ 0 the binary must be 0.
        set_lower(&mut p, 1, 0.0);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Feasible { fixed: 1 });
        assert!(f.get(0) && !v.get(0));
        // With y ≥ 1 the row is infeasible whatever the binary.
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        set_lower(&mut p, 1, 1.0);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Infeasible);
        // Big-M: y − 10 x0 ≤ 0 with y ≥ 0.5 forces x0 = 1.
        let mut p = prop(&[(&[(1, 1.0), (0, -10.0)], -INF, 0.0)], 2, &[0]);
        set_lower(&mut p, 1, 0.5);
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Feasible { fixed: 1 });
        assert!(f.get(0) && v.get(0));
    }

    #[test]
    fn propagating_from_the_branched_binary_reaches_the_full_fixed_point() {
        // Random rows over 12 binaries and 3 bounded continuous variables (cardinality,
        // implication and big-M shapes); parents propagated in full, then one more binary fixed.
        let mut seed = 0x2545_f491_4f6c_dd1du64;
        let mut next = move |k: u64| {
            seed ^= seed << 13;
            seed ^= seed >> 7;
            seed ^= seed << 17;
            seed % k
        };
        let (nb, n) = (12usize, 15usize);
        let binaries: Vec<usize> = (0..nb).collect();
        let (mut cascades, mut infeasible, mut checked) = (0, 0, 0);
        for _ in 0..2000 {
            let mut rows: Vec<OwnedRow> = Vec::new();
            for _ in 0..8 {
                let nb64 = nb as u64;
                let (x, y, z) = (
                    next(nb64) as usize,
                    next(nb64) as usize,
                    next(nb64) as usize,
                );
                let row = match next(5) {
                    // At most one of three.
                    0 => (vec![(x, 1.0), (y, 1.0), (z, 1.0)], -INF, 1.0),
                    // x implies y.
                    1 => (vec![(x, 1.0), (y, -1.0)], -INF, 0.0),
                    // At least one of three.
                    2 => (vec![(x, 1.0), (y, 1.0), (z, 1.0)], 1.0, INF),
                    // Exactly one of three.
                    3 => (vec![(x, 1.0), (y, 1.0), (z, 1.0)], 1.0, 1.0),
                    // Big-M, c − x + 2y ≤ 0 with c in [0.25, 0.5]: forces x = 1 and y = 0.
                    _ => (
                        vec![(nb + next(3) as usize, 1.0), (x, -1.0), (y, 2.0)],
                        -INF,
                        0.0,
                    ),
                };
                if row
                    .0
                    .iter()
                    .enumerate()
                    .all(|(i, e)| row.0[..i].iter().all(|f| f.0 != e.0))
                {
                    rows.push(row);
                }
            }
            let refs: Vec<Row> = rows
                .iter()
                .map(|(e, l, u)| (e.as_slice(), *l, *u))
                .collect();
            let mut p = prop(&refs, n, &binaries);
            let (mut vl, mut vu) = (p.var_lower.clone(), p.var_upper.clone());
            for j in nb..n {
                vl[j] = 0.25;
                vu[j] = 0.5;
            }
            p.set_var_bounds(&vl, &vu);
            let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
            for _ in 0..next(3) {
                let k = next(nb as u64) as usize;
                f.set(k, true);
                v.set(k, next(2) == 1);
            }
            if p.run(&mut f, &mut v) == Propagation::Infeasible || !p.complete() {
                continue;
            }
            let Some(k) = (0..nb).find(|&k| !f.get(k)) else {
                continue;
            };
            for val in [false, true] {
                let (mut f1, mut v1) = (f, v);
                f1.set(k, true);
                v1.set(k, val);
                let (mut f2, mut v2) = (f1, v1);
                let full = p.run(&mut f1, &mut v1);
                let incremental = p.run_after(k, &mut f2, &mut v2);
                checked += 1;
                match full {
                    Propagation::Infeasible => {
                        infeasible += 1;
                        assert_eq!(incremental, Propagation::Infeasible);
                    }
                    Propagation::Feasible { fixed } => {
                        assert_eq!(incremental, Propagation::Feasible { fixed });
                        assert_eq!((f1, v1), (f2, v2));
                        assert!(p.complete());
                        cascades += usize::from(fixed > 0);
                    }
                }
            }
        }
        // The instances exercise both outcomes and fixings beyond the branched binary.
        assert!(
            checked > 1000 && cascades > 300 && infeasible >= 10,
            "{checked} {cascades} {infeasible}"
        );
    }

    #[test]
    fn conflicting_sides_of_one_row_are_infeasible() {
        // 0.5 ≤ x0 ≤ 0.5 (a binary cannot be 0.5).
        let mut p = prop(&[(&[(0, 1.0)], 0.5, 0.5)], 1, &[0]);
        let (mut f, mut v) = (Bits::ZERO, Bits::ZERO);
        assert_eq!(p.run(&mut f, &mut v), Propagation::Infeasible);
    }
}
