//! The CoP rows (paper, (2)) and the cost (13): balance, tracking and the regularisers, and the
//! cost's floor over the binaries.

use super::expr::Emit;
use super::terms::prev;
use super::{Expr, Family, TickParams, WalkingModel};

impl WalkingModel {
    /// The slot whose support holds over the period ending at continuous step `j`, `None` for
    /// the present (the first period).
    pub(super) fn interval_support(&self, j: usize) -> Option<usize> {
        (j >= 2).then(|| self.layout.slot_of(j - 1))
    }

    /// CoP (2) at continuous step `j`. With the jerk input: inside the box of the support that
    /// holds on the interval it closes and on the one it opens, so the support never changes
    /// under a CoP outside it. With the CoP input, the CoP of the period ending at `j` inside the
    /// box of the support over that period. In double support, off the box's empty corners too
    /// (`cuts`).
    pub(super) fn emit_cop<E: Emit>(&self, p: &TickParams, j: usize, em: &mut E) {
        let lay = self.layout;
        if self.k.cop_input {
            let support = self.interval_support(j);
            for axis in 0..2 {
                let cop = self.cop_expr(p, j, axis);
                let fh = self.k.foot_half[axis];
                em.le(
                    Family::Cop,
                    &cop.plus(&self.a_at(p, support, axis), -1.0),
                    fh,
                );
                em.ge(
                    Family::Cop,
                    &cop.plus(&self.b_at(p, support, axis), -1.0),
                    -fh,
                );
            }
            let cop = [self.cop_expr(p, j, 0), self.cop_expr(p, j, 1)];
            self.emit_support_cuts(p, [&cop[0], &cop[1]], support, em);
            return;
        }
        let s = lay.slot_of(j);
        let before = if j == lay.slot_start(s) {
            prev(s)
        } else {
            Some(s)
        };
        for axis in 0..2 {
            let cop = self.cop_expr(p, j, axis);
            let fh = self.k.foot_half[axis];
            let mut boxes = [Some(Some(s)), None];
            if before != Some(s) {
                boxes[1] = Some(before);
            }
            for slot in boxes.into_iter().flatten() {
                em.le(Family::Cop, &cop.plus(&self.a_at(p, slot, axis), -1.0), fh);
                em.ge(Family::Cop, &cop.plus(&self.b_at(p, slot, axis), -1.0), -fh);
            }
        }
        let cop = [self.cop_expr(p, j, 0), self.cop_expr(p, j, 1)];
        self.emit_support_cuts(p, [&cop[0], &cop[1]], Some(s), em);
        if before != Some(s) {
            self.emit_support_cuts(p, [&cop[0], &cop[1]], before, em);
        }
    }

    /// Cost (13): `ω_b J_b + ω_w J_w + q`.
    pub(super) fn emit_cost<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let lay = self.layout;
        let k = self.k;
        for j in 1..=lay.steps {
            let s = lay.slot_of(j);
            // The support the balance term measures against: the slot of step j (jerk input), or
            // the one under the CoP of the period ending at j (CoP input).
            let support = if k.cop_input {
                self.interval_support(j)
            } else {
                Some(s)
            };
            for axis in 0..2 {
                // J_b (11): CoP to the centre (a + b)/2 of the support.
                let mut e = self.cop_expr(p, j, axis);
                e.add_expr(&self.a_at(p, support, axis), -0.5);
                e.add_expr(&self.b_at(p, support, axis), -0.5);
                em.square(k.w_balance, &e);
                // J_w (12): S(ĥ − ĥ_ref); the position reference moves with the velocity one.
                let t = j as f64 * k.period;
                let refs = [p.pos_ref[axis] + p.vel_ref[axis] * t, p.vel_ref[axis], 0.0];
                let weights = [k.s_pos[axis], k.s_vel[axis], k.s_acc[axis]];
                for c in 0..3 {
                    if weights[c] > 0.0 {
                        let e = self
                            .com_expr(p, j, axis, c)
                            .plus(&Expr::konst(refs[c]), -1.0);
                        em.square(k.w_track * weights[c], &e);
                    }
                }
                // q: input regulariser, on the jerk or on the CoP's change (from the measured CoP
                // for the first period).
                if k.cop_input {
                    let mut e = Expr::var(lay.u(j, axis), 1.0);
                    if j == 1 {
                        e.add_const(-(p.com[axis][0] - p.com[axis][2] / k.omega2));
                    } else {
                        e.add(lay.u(j - 1, axis), -1.0);
                    }
                    em.square(k.w_cop_rate, &e);
                } else {
                    em.square(k.w_jerk, &Expr::var(lay.u(j, axis), 1.0));
                }
            }
            // q: preference for double support, per step in single support.
            em.linear(&Expr::konst(k.w_ss).plus(&self.gamma_at(p, Some(s)), -k.w_ss));
        }
        // With the CoP input and one slot per period, the last slot's support carries no CoP
        // (its period lies past the preview): J_b measures the capture point at the end against
        // its centre, so that every support has a balance term (and its centre curvature). With
        // coarser slots it only adds to the last support's balance term.
        if k.cop_input {
            let last = Some(lay.slots - 1);
            for axis in 0..2 {
                let mut e = self.terminal_dcm_expr(p, axis);
                e.add_expr(&self.a_at(p, last, axis), -0.5);
                e.add_expr(&self.b_at(p, last, axis), -0.5);
                em.square(k.w_balance, &e);
            }
        }
        // Mean velocity over the preview: w·N·(Δh/(N·T) − v_ref)².
        let horizon = lay.steps as f64 * k.period;
        for axis in 0..2 {
            if k.s_mean[axis] > 0.0 {
                let mut e = self.com_expr(p, lay.steps, axis, 0);
                e.add_const(-p.com[axis][0] - p.vel_ref[axis] * horizon);
                let w = k.w_track * k.s_mean[axis] * lay.steps as f64 / (horizon * horizon);
                em.square(w, &e);
            }
        }
        // q: a cost per contact change (no micro-steps).
        for s in 0..lay.slots {
            em.linear(&Expr::new().plus(&self.event(s), k.w_step));
        }
    }

    /// A constant `c₀` with `f(x) ≥ c₀ + Σ_j q_j x_j` over the binaries `j`, for every `x` within
    /// the variable bounds: the cost is a sum of weighted squares (≥ 0) free of binaries plus
    /// terms linear in the binaries, plus the terminal slacks' linear penalty (≥ 0, the slacks
    /// being ≥ 0), so `c₀` is the constant of the binaries' linear terms. `-∞` if the cost is not
    /// of that shape (checked at set-up: no negative weight, no binary in a square, nothing but
    /// binaries and slacks in a linear term). The branch-and-bound prunes nodes with it before any QP
    /// ([`miqp::BranchAndBound::update_objective_floor`]).
    pub fn objective_floor(&self) -> f64 {
        if self.floor_valid {
            self.r_linear
        } else {
            f64::NEG_INFINITY
        }
    }
}
