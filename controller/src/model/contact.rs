//! The contact-state constraint families: the shape of the support box (paper, (15)–(19)), its
//! admissibility (20)–(24) and the leg span (4).

use super::expr::Emit;
use super::terms::prev;
use super::{Bin, Expr, Family, TickParams, WalkingModel};

impl WalkingModel {
    /// Shape constraints (15)–(19).
    pub(super) fn emit_shape<E: Emit>(&self, p: &TickParams, s: usize, em: &mut E) {
        let lay = self.layout;
        for axis in 0..2 {
            let (alpha, beta) = if axis == 0 {
                (Bin::AlphaX, Bin::BetaX)
            } else {
                (Bin::AlphaY, Bin::BetaY)
            };
            // (15) a changes only at its event: |a_s − a_{s−1}| ≤ M α_s; the largest change of a
            // bound at one event is the largest distance between the feet on that axis.
            let m = self.k.span[axis];
            let da = self
                .a_at(p, Some(s), axis)
                .plus(&self.a_at(p, prev(s), axis), -1.0);
            em.abs_le(Family::ShapeEvent, &da, &Expr::var(lay.bin(s, alpha), m));
            let db = self
                .b_at(p, Some(s), axis)
                .plus(&self.b_at(p, prev(s), axis), -1.0);
            em.abs_le(Family::ShapeEvent, &db, &Expr::var(lay.bin(s, beta), m));
            // (15) events are isolated: no event of the same bound at two adjacent instants.
            if s + 1 < lay.slots && lay.ratio == 1 {
                em.le(
                    Family::ShapeEvent,
                    &self.bin_at(s, alpha).plus(&self.bin_at(s + 1, alpha), 1.0),
                    1.0,
                );
                em.le(
                    Family::ShapeEvent,
                    &self.bin_at(s, beta).plus(&self.bin_at(s + 1, beta), 1.0),
                    1.0,
                );
            }
            // (17) b ≤ a.
            em.ge(
                Family::ShapeOrder,
                &self
                    .a_at(p, Some(s), axis)
                    .plus(&self.b_at(p, Some(s), axis), -1.0),
                0.0,
            );
            // (18) only one of a_i, b_i changes at a time.
            em.le(
                Family::ShapeExclusive,
                &self.bin_at(s, alpha).plus(&self.bin_at(s, beta), 1.0),
                1.0,
            );
        }
        // (19) α₀ + β₀ = α₁ + β₁.
        let mut e = self.event(s);
        e.add_expr(&self.bin_at(s, Bin::AlphaY), -1.0);
        e.add_expr(&self.bin_at(s, Bin::BetaY), -1.0);
        em.eq(Family::ShapeBothDirections, &e, 0.0);
    }

    /// Admissibility constraints (20)–(24).
    pub(super) fn emit_admissibility<E: Emit>(&self, p: &TickParams, s: usize, em: &mut E) {
        let g = self.gamma_at(p, Some(s));
        let g_prev = self.gamma_at(p, prev(s));
        // (20) single support ⇒ a = b: a_i − b_i ≤ M_i γ.
        for axis in 0..2 {
            let mut e = self
                .a_at(p, Some(s), axis)
                .plus(&self.b_at(p, Some(s), axis), -1.0);
            e.add_expr(&g, -self.k.span[axis]);
            em.le(Family::SingleSupport, &e, 0.0);
        }
        // (21)–(22) γ_s = γ_{s−1} XOR e_s.
        let ev = self.event(s);
        em.le(
            Family::Alternation,
            &g.plus(&g_prev, -1.0).plus(&ev, -1.0),
            0.0,
        );
        em.ge(
            Family::Alternation,
            &g.plus(&g_prev, -1.0).plus(&ev, 1.0),
            0.0,
        );
        em.ge(
            Family::Alternation,
            &g.plus(&g_prev, 1.0).plus(&ev, -1.0),
            0.0,
        );
        em.le(
            Family::Alternation,
            &g.plus(&g_prev, 1.0).plus(&ev, 1.0),
            2.0,
        );
        // (23) γ_{s−1} = 1 ⇒ δ_s = δ_{s−1}: |δ_s − δ_{s−1}| ≤ 1 − γ_{s−1}.
        let dd = self
            .delta_at(p, Some(s))
            .plus(&self.delta_at(p, prev(s)), -1.0);
        let slack = Expr::konst(1.0).plus(&g_prev, -1.0);
        em.abs_le(Family::DeltaHold, &dd, &slack);
        // (24) δ = 1 ⇒ α₀ = α₁, β₀ = β₁; δ = 0 ⇒ α₀ = β₁, β₀ = α₁.
        let d = self.delta_at(p, Some(s));
        let not_d = Expr::konst(1.0).plus(&d, -1.0);
        let pairs_same = [(Bin::AlphaX, Bin::AlphaY), (Bin::BetaX, Bin::BetaY)];
        let pairs_cross = [(Bin::AlphaX, Bin::BetaY), (Bin::BetaX, Bin::AlphaY)];
        for (x, y) in pairs_same {
            let diff = self.bin_at(s, x).plus(&self.bin_at(s, y), -1.0);
            em.abs_le(Family::DeltaCoupling, &diff, &not_d);
        }
        for (x, y) in pairs_cross {
            let diff = self.bin_at(s, x).plus(&self.bin_at(s, y), -1.0);
            em.abs_le(Family::DeltaCoupling, &diff, &d);
        }
    }

    /// Leg span (4): `(a_x − b_x) + (a_y − b_y) ≤ span·γ` (the per-axis limits are in (20)).
    pub(super) fn emit_leg_span<E: Emit>(&self, s: usize, em: &mut E) {
        let lay = self.layout;
        let mut e = Expr::new();
        for axis in 0..2 {
            e.add(lay.a(s, axis), 1.0).add(lay.b(s, axis), -1.0);
        }
        e.add(lay.bin(s, Bin::Gamma), -self.k.leg_span);
        em.le(Family::LegSpan, &e, 0.0);
    }
}
