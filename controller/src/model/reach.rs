//! The CoM reach (ours): every CoM of the preview within `limits.max_com_offset_m` of its support,
//! per axis (docs/formulation.md, "CoM reach").
//!
//! The cart-table model has no legs: nothing in it stops a plan from carrying the CoM far past
//! the stance foot while the other one swings, as long as the step catches it in time. A body
//! with legs cannot: its hip stays within a leg's reach of the foot it stands on. The rows keep
//! the CoM at the end of every period within `r` of the box of the support that holds over the
//! period (the sole in single support), `b − f − r ≤ h_j ≤ a + f + r` per axis. With the terminal
//! condition on, they share its slacks `σ` (one per axis, an exact penalty), so the problem stays
//! feasible when a push has already put the CoM out of reach, and a plan that needs them reports
//! it the same way: within the model, the robot cannot be kept upright.

use super::expr::Emit;
use super::{Expr, Family, TickParams, WalkingModel};

impl WalkingModel {
    /// The CoM-reach rows, when the robot file bounds the reach.
    pub(super) fn emit_com_reach<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let Some(r) = self.k.com_reach else {
            return;
        };
        let lay = self.layout;
        for j in 1..=lay.steps {
            let support = if self.k.cop_input {
                self.interval_support(j)
            } else {
                Some(lay.slot_of(j))
            };
            for axis in 0..2 {
                let h: Expr<E::Terms> = self.com_expr(p, j, axis, 0);
                let bound = self.k.foot_half[axis] + r;
                let mut upper = h.plus(&self.a_at(p, support, axis), -1.0);
                let mut lower = h.plus(&self.b_at(p, support, axis), -1.0);
                if lay.terminal {
                    upper.add(lay.slack(axis), -1.0);
                    lower.add(lay.slack(axis), 1.0);
                }
                em.le(Family::ComReach, &upper, bound);
                em.ge(Family::ComReach, &lower, -bound);
            }
        }
    }
}
