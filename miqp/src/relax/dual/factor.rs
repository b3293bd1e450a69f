//! The factor of the working set's Gram matrix: appending and removing rows, low-rank updates,
//! refactorisation, and the triangular solves.

use super::{DualActiveSet, DOWNDATE_ROUNDING, FACTOR_UPDATE_RATIO, MAX_FACTOR_UPDATES, NOT_IN_W};

impl DualActiveSet {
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
    pub(super) fn update_factor(&mut self, changes: &[usize]) -> bool {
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
    pub(super) fn rank_one(&mut self, first: usize, sign: f64) -> bool {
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

    /// Factorises the working set again (the eliminated variables changed), leaving out the
    /// eliminated bound rows and the rows that became dependent.
    pub(super) fn rebuild_working_set(&mut self) {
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

    /// Squared norm of the part of `M_r` outside span(M_W); leaves `L_G⁻¹ M_W M_r` in `tmp`.
    pub(super) fn schur(&mut self, r: usize) -> f64 {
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
    pub(super) fn append(&mut self, r: usize, side: i8, mu: f64) {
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
    pub(super) fn remove(&mut self, p: usize) {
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

    /// Solves `M_W M_Wᵀ y = rhs` (both of length |W|) into `out`.
    pub(super) fn gram_solve(
        g: &[f64],
        ginv: &[f64],
        n: usize,
        nw: usize,
        rhs: &[f64],
        out: &mut [f64],
    ) {
        out[..nw].copy_from_slice(&rhs[..nw]);
        Self::gram_solve_in_place(g, ginv, n, nw, out);
    }

    /// [`Self::gram_solve`] with the right-hand side in `out`.
    pub(super) fn gram_solve_in_place(
        g: &[f64],
        ginv: &[f64],
        n: usize,
        nw: usize,
        out: &mut [f64],
    ) {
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
}

/// `a · b` over `a`'s length, in eight partial sums: independent add chains the compiler keeps
/// in vector registers, and slices it can see are long enough (no bounds check in the loop).
/// The triangular solves are made of these, so an active-set iteration is cheaper than with a
/// plain zipped loop (as `row_value` is).
pub(super) fn dot(a: &[f64], b: &[f64]) -> f64 {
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
pub(super) fn forward(lt: &[f64], n: usize, rhs: &[f64], out: &mut [f64]) {
    for i in 0..n {
        let row = &lt[i * n..i * n + i + 1];
        let s = rhs[i] - dot(&row[..i], &out[..i]);
        out[i] = s / row[i];
    }
}

/// Solves `Lᵀ x = rhs` with `l` = `L` column-major.
pub(super) fn backward(l: &[f64], n: usize, rhs: &[f64], out: &mut [f64]) {
    for i in (0..n).rev() {
        let col = &l[i * n..(i + 1) * n];
        let s = rhs[i] - dot(&col[i + 1..], &out[i + 1..]);
        out[i] = s / col[i];
    }
}
