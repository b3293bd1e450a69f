//! The model as a problem of the generic solver, and a point checked against it (violated rows,
//! objective).

use super::{Family, WalkingModel};

impl WalkingModel {
    /// The MIQP with the current numbers, in the solver's generic form (allocates: set-up and
    /// `--dump-miqp` only).
    pub fn problem(&self) -> miqp::Problem {
        self.try_problem()
            .expect("the model's numbers are finite (Mpc::new checks them)")
    }

    /// [`WalkingModel::problem`], or the error of a matrix whose numbers are not finite (values
    /// of the configuration so large or so small that the model overflows).
    pub fn try_problem(&self) -> Result<miqp::Problem, miqp::SparseError> {
        use miqp::SparseMatrix;
        let n = self.layout.n;
        let m = self.rows();
        let split = |t: &[(usize, usize, f64)]| {
            let rows: Vec<usize> = t.iter().map(|e| e.0).collect();
            let cols: Vec<usize> = t.iter().map(|e| e.1).collect();
            let vals: Vec<f64> = t.iter().map(|e| e.2).collect();
            (rows, cols, vals)
        };
        let (pr, pc, pv) = split(&self.structure.p);
        let (ar, ac, av) = split(&self.structure.a);
        Ok(miqp::Problem {
            n,
            p: SparseMatrix::upper_triangular_from_triplets(n, &pr, &pc, &pv)?,
            q: self.q.clone(),
            r: self.r,
            a: SparseMatrix::from_triplets(m, n, &ar, &ac, &av)?,
            lower: self.lower.clone(),
            upper: self.upper.clone(),
            var_lower: self.var_lower.clone(),
            var_upper: self.var_upper.clone(),
            binary: self.layout.binaries().collect(),
        })
    }

    /// Rows of `x` that are violated by more than `tol`, with their family.
    pub fn violations(&self, x: &[f64], tol: f64) -> Vec<(usize, Family, f64)> {
        let mut act = vec![0.0; self.rows()];
        for &(r, c, v) in &self.structure.a {
            act[r] += v * x[c];
        }
        let mut out = Vec::new();
        for (r, &v) in act.iter().enumerate() {
            let viol = (self.lower[r] - v).max(v - self.upper[r]);
            if viol > tol {
                out.push((r, self.structure.family[r], viol));
            }
        }
        for (i, &xi) in x.iter().enumerate() {
            let viol = (self.var_lower[i] - xi).max(xi - self.var_upper[i]);
            if viol > tol {
                out.push((usize::MAX - i, Family::MinDuration, viol));
            }
        }
        out
    }

    /// Objective `½xᵀPx + qᵀx + r` at `x`.
    pub fn objective(&self, x: &[f64]) -> f64 {
        let mut v = self.r;
        for (i, &qi) in self.q.iter().enumerate() {
            v += qi * x[i];
        }
        for &(r, c, p) in &self.structure.p {
            v += if r == c {
                0.5 * p * x[r] * x[r]
            } else {
                p * x[r] * x[c]
            };
        }
        v
    }
}
