//! The stability condition (ours, not in the paper): the divergent component of motion (DCM,
//! capture point) `ξ = h + ḣ/ω` at the end of the preview lies inside the last support box,
//! shrunk by a margin, softened by an exact-penalty slack per axis.
//!
//! Without it the cheapest plan over a finite preview may leave the DCM outside every support
//! just past the horizon (walking sideways, the optimum let the CoM drift out over the stance
//! foot and the robot fell while every tick was certified). With it, the preview ends in a state
//! from which the robot can stop on its last support. The rows are, per axis,
//! `b_N − f + μ − σ ≤ ξ_N ≤ a_N + f − μ + σ` (`f` half the sole, `μ` the margin), and the cost
//! `w·(σ + σ²)`: with the linear part above the condition's multiplier the slack stays 0 whenever
//! the condition can hold, and a positive slack means that no plan of the model captures the
//! robot within the preview (docs/formulation.md).

use super::expr::Emit;
use super::expr::Terms;
use super::{Expr, Family, TickParams, WalkingModel};

impl WalkingModel {
    /// `ξ` of axis `axis` at the end of the preview.
    pub fn terminal_dcm_expr<T: Terms>(&self, p: &TickParams, axis: usize) -> Expr<T> {
        let n = self.layout.steps;
        let mut e = self.com_expr(p, n, axis, 0);
        e.add_expr(&self.com_expr(p, n, axis, 1), 1.0 / self.k.omega);
        e
    }

    /// The terminal DCM rows and the slacks' cost.
    pub(super) fn emit_terminal_dcm<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let lay = self.layout;
        let last = Some(lay.slots - 1);
        for axis in 0..2 {
            let xi = self.terminal_dcm_expr(p, axis);
            let slack = lay.slack(axis);
            let reach = self.k.foot_half[axis] - self.k.terminal_margin;
            let (hi, lo) = if self.k.terminal_centre {
                // The centre (a + b)/2 bounds both sides.
                let mut c = Expr::new();
                c.add_expr(&self.sum_at(p, last, axis), 0.5);
                (c.clone(), c)
            } else {
                (self.a_at(p, last, axis), self.b_at(p, last, axis))
            };
            let mut upper = xi.plus(&hi, -1.0);
            upper.add(slack, -1.0);
            em.le(Family::TerminalDcm, &upper, reach);
            let mut lower = xi.plus(&lo, -1.0);
            lower.add(slack, 1.0);
            em.ge(Family::TerminalDcm, &lower, -reach);
            em.linear(&Expr::var(slack, self.k.w_slack));
            em.square(self.k.w_slack, &Expr::var(slack, 1.0));
        }
    }

    /// The terminal slacks of a solution `x`, per axis (m); zeros without the condition.
    pub fn terminal_slack(&self, x: &[f64]) -> [f64; 2] {
        if self.layout.terminal {
            [x[self.layout.slack(0)], x[self.layout.slack(1)]]
        } else {
            [0.0; 2]
        }
    }
}
