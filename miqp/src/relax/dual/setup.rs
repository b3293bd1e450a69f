//! Set-up of the dense dual active-set solver: checks, the Gram matrix, the factors and the
//! rows `D_i` (all allocation happens here).

use nalgebra::DMatrix;

use super::factor::{backward, dot, forward};
use super::{
    Certificate, DualActiveSet, NotConvex, DEP_TOL, EPS_BOXED, EPS_FREE, NOT_IN_W,
    PRICING_CANDIDATES, PROX_SLACK, SPARSE_D_FRACTION,
};
use crate::{CancelToken, Problem};

impl DualActiveSet {
    /// Factors `P + E` and computes every `M_i`. Fails if `P + E` is not positive definite
    /// (`P` not positive semidefinite), or if `P` is not positive definite on the variables
    /// without a finite box (no certified bound: see the module docs).
    pub(crate) fn new(problem: &Problem) -> Result<Self, NotConvex> {
        let n = problem.n;
        let m = problem.m();
        let total = m + n;
        let mut is_binary = vec![false; n];
        for &b in &problem.binary {
            is_binary[b] = true;
        }
        let ProximalFactor { p, eps, l, lt } = ProximalFactor::new(problem, &is_binary)?;
        let (row_ptr, col, val) = csr_of_a(problem);
        let (mt, m_norm2) = row_images(&lt, n, m, &row_ptr, &col, &val);
        // Scores by the least-distance metric rather than by `|a_i|` (Euclidean in `x`): the
        // jerks' rows are far longer there, and the order picks fewer rows that leave again
        // (fewer active-set iterations, and nodes, on the benchmark problems).
        let inv_mnorm: Vec<f64> = m_norm2
            .iter()
            .map(|&s| if s > 0.0 { 1.0 / s.sqrt() } else { 0.0 })
            .collect();
        let (gram, d_rows) = gram_and_d_rows(&mt, &l, n, total);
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
        let (lo, hi) = row_boxes(problem);
        let EliminationRows {
            can_eliminate,
            u_ptr,
            u_col,
            u_val,
            uc_ptr,
            uc_row,
            uc_val,
        } = EliminationRows::new(&p, n, m, &row_ptr, &col, &val);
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
}

/// `P` (dense, column-major), the proximal weights `E` and the Cholesky factor `L` of `P + E`
/// (column-major) with its transpose.
struct ProximalFactor {
    p: Vec<f64>,
    eps: Vec<f64>,
    l: Vec<f64>,
    lt: Vec<f64>,
}

impl ProximalFactor {
    /// Fails if `P + E` is not positive definite (`P` not positive semidefinite).
    fn new(problem: &Problem, is_binary: &[bool]) -> Result<Self, NotConvex> {
        let n = problem.n;
        let mut h = DMatrix::<f64>::zeros(n, n);
        let mut p = vec![0.0; n * n];
        for (i, j, v) in problem.p.triplets() {
            h[(i, j)] += v;
            if i != j {
                h[(j, i)] += v;
            }
            p[i + j * n] += v;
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
        Ok(ProximalFactor { p, eps, l, lt })
    }
}

/// `A` by rows (CSR): row pointers, columns, values.
fn csr_of_a(problem: &Problem) -> (Vec<usize>, Vec<usize>, Vec<f64>) {
    let m = problem.m();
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
    (row_ptr, col, val)
}

/// `M_i = L⁻¹ a_i` of every row (`A`'s, then the variable bounds), by forward substitution,
/// row after row, and their squared norms.
fn row_images(
    lt: &[f64],
    n: usize,
    m: usize,
    row_ptr: &[usize],
    col: &[usize],
    val: &[f64],
) -> (Vec<f64>, Vec<f64>) {
    let total = m + n;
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
        forward(lt, n, &rhs, out);
        m_norm2[i] = out.iter().map(|v| v * v).sum();
    }
    (mt, m_norm2)
}

/// The Gram matrix of all rows (`M_i · M_j = a_i (P + E)⁻¹ a_jᵀ`) and the rows
/// `D_i = L⁻ᵀ M_i = (P + E)⁻¹ a_iᵀ`: an iteration then needs no dot product or triangular solve
/// of length n.
fn gram_and_d_rows(mt: &[f64], l: &[f64], n: usize, total: usize) -> (Vec<f64>, DRows) {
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
        backward(l, n, src, dst);
    }
    (gram, DRows::new(dmat, n))
}

/// The bounds of every row (`A`'s, then the variables'), a binary's clipped into `[0, 1]`.
fn row_boxes(problem: &Problem) -> (Vec<f64>, Vec<f64>) {
    let (n, m) = (problem.n, problem.m());
    let total = m + n;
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
    (lo, hi)
}

/// What fixed-variable elimination needs (see [`DualActiveSet::refresh_elimination`]): the
/// variables `P` does not couple (their column of `P` is zero, so that `L` has `√ε_j e_j` there
/// and `M_i`, `D_i` are `a_ij/√ε_j`, `a_ij/ε_j` on them), and every row's entries on them by
/// rows (`u_*`, CSR) and by columns (`uc_*`, CSC).
struct EliminationRows {
    can_eliminate: Vec<bool>,
    u_ptr: Vec<usize>,
    u_col: Vec<usize>,
    u_val: Vec<f64>,
    uc_ptr: Vec<usize>,
    uc_row: Vec<usize>,
    uc_val: Vec<f64>,
}

impl EliminationRows {
    fn new(p: &[f64], n: usize, m: usize, row_ptr: &[usize], col: &[usize], val: &[f64]) -> Self {
        let total = m + n;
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
        EliminationRows {
            can_eliminate,
            u_ptr,
            u_col,
            u_val,
            uc_ptr,
            uc_row,
            uc_val,
        }
    }
}

/// The rows `D_i = (P + E)⁻¹ a_iᵀ`, dense, and sparse as well where they have few nonzeros.
/// A row on variables that `P` does not couple to the others (the binaries: the walking cost has
/// no curvature in them, so `D_i = a_iᵀ/ε_j` on them) has exact zeros elsewhere (the Cholesky
/// factor has exact zeros there), so the steps that add up `D_i` of the working rows touch only
/// those entries for such rows (`controller bench`: the same trees, in less time).
#[derive(Clone)]
pub(super) struct DRows {
    pub(super) n: usize,
    /// Row `i` at `dense[i·n..(i + 1)·n]`.
    pub(super) dense: Vec<f64>,
    /// Per row, its nonzeros `idx[a..b]`, `val[a..b]`, or `None` when it is dense.
    pub(super) sparse: Vec<Option<(usize, usize)>>,
    pub(super) idx: Vec<usize>,
    pub(super) val: Vec<f64>,
}

impl DRows {
    pub(super) fn new(dense: Vec<f64>, n: usize) -> Self {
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
    pub(super) fn row(&self, r: usize) -> &[f64] {
        &self.dense[r * self.n..(r + 1) * self.n]
    }

    /// `out += c · D_r`.
    pub(super) fn add_scaled(&self, r: usize, c: f64, out: &mut [f64]) {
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
    pub(super) fn sparse_rows(&self) -> usize {
        self.sparse.iter().filter(|s| s.is_some()).count()
    }
}
