//! The CoM preview (paper, eq. 9): the transition matrices and the CoM state and CoP at each
//! preview step as affine expressions of the inputs: the jerks of the paper's triple integrator,
//! or the CoPs of the linear inverted pendulum (`horizon.input = "cop"`).

use super::expr::Terms;
use super::{Expr, TickParams, WalkingModel};

impl WalkingModel {
    /// Component `c` (0 position, 1 velocity, 2 acceleration) of the CoM state of axis `axis` at
    /// continuous step `j` (0 = now).
    pub fn com_expr<T: Terms>(
        &self,
        params: &TickParams,
        j: usize,
        axis: usize,
        c: usize,
    ) -> Expr<T> {
        let x0 = &params.com[axis];
        let phi = &self.phi[j];
        let mut e = Expr::konst(phi[c][0] * x0[0] + phi[c][1] * x0[1] + phi[c][2] * x0[2]);
        let n = self.layout.steps;
        if T::KEPT {
            for l in 1..=j {
                e.add(self.layout.u(l, axis), self.gam[(j - 1) * n + (l - 1)][c]);
            }
        }
        e
    }

    /// CoP `p = h − ḧ/ω²` of axis `axis` at continuous step `j`.
    pub fn cop_expr<T: Terms>(&self, params: &TickParams, j: usize, axis: usize) -> Expr<T> {
        let mut e = self.com_expr(params, j, axis, 0);
        e.add_expr(&self.com_expr(params, j, axis, 2), -1.0 / self.k.omega2);
        e
    }
}

/// The preview with the CoP as input (`horizon.input = "cop"`): the same tables as
/// [`transition`], for the state `(h, ḣ, ḧ)` of the linear inverted pendulum `ḧ = ω²(h − p)`
/// with `p` constant over each period: `(h, ḣ)` evolves exactly by `A = [[ch, sh/ω], [ω·sh, ch]]`,
/// `B = [1 − ch, −ω·sh]` (`ch = cosh ωT`, `sh = sinh ωT`), and the acceleration at the end of
/// period `j` is `ω²(h_j − p_j)` (so the CoP expression `h − ḧ/ω²` of step `j` is `p_j`). The
/// measured acceleration of the present state drives nothing.
pub(super) fn transition_cop(
    t: f64,
    steps: usize,
    omega: f64,
) -> (Vec<[[f64; 3]; 3]>, Vec<[f64; 3]>) {
    let (ch, sh) = ((omega * t).cosh(), (omega * t).sinh());
    let a = [
        [ch, sh / omega, 0.0],
        [omega * sh, ch, 0.0],
        [0.0, 0.0, 0.0],
    ];
    let b = [1.0 - ch, -omega * sh, 0.0];
    let w2 = omega * omega;
    // Powers of A on (h, ḣ); the acceleration row is ω² times the position row.
    let mut pow = vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]];
    for j in 1..=steps {
        pow.push(mat_mul(&a, &pow[j - 1]));
    }
    let mut phi = pow.clone();
    for row in phi.iter_mut().skip(1) {
        row[2] = [w2 * row[0][0], w2 * row[0][1], 0.0];
    }
    let mut gam = vec![[0.0; 3]; steps * steps];
    for j in 1..=steps {
        for l in 1..=j {
            let mut g = mat_vec(&pow[j - l], &b);
            g[2] = w2 * g[0] - if l == j { w2 } else { 0.0 };
            gam[(j - 1) * steps + (l - 1)] = g;
        }
    }
    (phi, gam)
}

/// `A^j` for j = 0..=N and `A^(j−l) B` for 1 ≤ l ≤ j ≤ N (at `(j−1)·N + (l−1)`) of the triple
/// integrator with period `t`, eq. (6).
pub(super) fn transition(t: f64, steps: usize) -> (Vec<[[f64; 3]; 3]>, Vec<[f64; 3]>) {
    let a_h = [[1.0, t, t * t / 2.0], [0.0, 1.0, t], [0.0, 0.0, 1.0]];
    let b_h = [t * t * t / 6.0, t * t / 2.0, t];
    let mut phi = vec![[[1.0, 0.0, 0.0], [0.0, 1.0, 0.0], [0.0, 0.0, 1.0]]];
    for j in 1..=steps {
        phi.push(mat_mul(&a_h, &phi[j - 1]));
    }
    let mut gam = vec![[0.0; 3]; steps * steps];
    for j in 1..=steps {
        for l in 1..=j {
            gam[(j - 1) * steps + (l - 1)] = mat_vec(&phi[j - l], &b_h);
        }
    }
    (phi, gam)
}

fn mat_mul(a: &[[f64; 3]; 3], b: &[[f64; 3]; 3]) -> [[f64; 3]; 3] {
    let mut c = [[0.0; 3]; 3];
    for i in 0..3 {
        for j in 0..3 {
            c[i][j] = (0..3).map(|k| a[i][k] * b[k][j]).sum();
        }
    }
    c
}

fn mat_vec(a: &[[f64; 3]; 3], v: &[f64; 3]) -> [f64; 3] {
    let mut out = [0.0; 3];
    for i in 0..3 {
        out[i] = (0..3).map(|k| a[i][k] * v[k]).sum();
    }
    out
}
