//! The certified lower bound: the certificate coordinates, the bound slack, the cut test and
//! the Lagrangian bound of carried multipliers.

use nalgebra::DMatrix;

use super::factor::dot;
use super::{DualActiveSet, NotConvex, EQUAL, MAX_CARRIED_MULTIPLIER};
use crate::DifferenceBox;

impl DualActiveSet {
    /// The certified slack `f(x) − bound` of the exact proximal minimiser `x = x()` with centre
    /// `x̄` (module docs), in the coordinates `ζ` of [`Certificate`]:
    /// `½·e_Fᵀ P_FF⁻¹ e_F + Σ_B max(g_c(l_c − ζ_c), g_c(u_c − ζ_c))` with `e = Tᵀ(E(x − x̄) −
    /// Σ_wrong μ_p a_p)`, `g = e_B − P_BF P_FF⁻¹ e_F`. Infinite when a needed bound is missing.
    pub(super) fn bound_slack(&mut self) -> f64 {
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

    /// The cut test of [`Self::solve`] at an iterate whose working rows hold: the Lagrangian
    /// bound of the working set at `x`, if it reaches the threshold (`None` otherwise). It is
    /// computed only when a cheap estimate passes: `f(x)`, the proximal objective minus
    /// `½(x − x̄)ᵀE(x − x̄)`, less the gap between the two at the last test (the bound is at most
    /// `f(x)` when `x` is in the variable box; an estimate, so it may skip a cut that would
    /// succeed, which costs iterations, never validity).
    pub(super) fn cut_test(&mut self) -> Option<f64> {
        self.cut = self.current_threshold(self.cut);
        if !self.cut.is_finite() {
            return None;
        }
        let mut d2 = 0.0;
        for ((x, xbar), e) in self.x.iter().zip(&self.xbar).zip(&self.eps) {
            d2 += e * (x - xbar) * (x - xbar);
        }
        let f = self.dual_value + self.prox_offset - 0.5 * d2;
        // The dual objective is a running sum of very large terms on the walking problems, so
        // its rounding grows with its size: a relative margin.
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
}

/// A coordinate of the certified bound. With `z = T ζ`, `T` maps these coordinates back to the
/// variables; for a difference pair `(i, j)`, `z_i = ζ_mid + ζ_diff/2`, `z_j = ζ_mid − ζ_diff/2`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub(super) enum Coord {
    /// Variable `j` itself.
    Var(usize),
    /// `(x_i + x_j)/2` of a difference pair (free).
    Mid(usize, usize),
    /// `x_i − x_j` of a difference pair, within `[lo, hi]` (boxed).
    Diff(usize, usize, f64, f64),
}

impl Coord {
    /// `t_cᵀ v`: the coordinate's component of a vector of the dual kind (gradients, `x − x̄`).
    pub(super) fn dual(self, v: &[f64]) -> f64 {
        match self {
            Coord::Var(j) => v[j],
            Coord::Mid(i, j) => v[i] + v[j],
            Coord::Diff(i, j, ..) => 0.5 * (v[i] - v[j]),
        }
    }

    /// The coordinate's value at `x` (`(T⁻¹ x)_c`).
    pub(super) fn value(self, x: &[f64]) -> f64 {
        match self {
            Coord::Var(j) => x[j],
            Coord::Mid(i, j) => 0.5 * (x[i] + x[j]),
            Coord::Diff(i, j, ..) => x[i] - x[j],
        }
    }

    /// The column of `T`: at most two `(variable, coefficient)` entries.
    pub(super) fn column(self) -> [(usize, f64); 2] {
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
pub(super) struct Certificate {
    pub(super) free: Vec<Coord>,
    pub(super) boxed: Vec<Coord>,
    /// Cholesky factor of `P_FF`, column-major lower.
    pub(super) l_ff: Vec<f64>,
    /// `P_FB`, column-major (`p_fb[a + k·|F|]`).
    pub(super) p_fb: Vec<f64>,
    /// Scratch of length `|F|`.
    pub(super) d_f: Vec<f64>,
    pub(super) t_f: Vec<f64>,
}

impl Certificate {
    /// From the dense upper triangle `p` (column-major), the variable bounds (finite on both
    /// sides = boxed), the binaries (always boxed) and the difference pairs.
    pub(super) fn new(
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
    pub(super) fn slack(&mut self, e: &[f64], x: &[f64], var_lo: &[f64], var_hi: &[f64]) -> f64 {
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
