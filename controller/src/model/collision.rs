//! Collision avoidance: lateral separation in double support, no crossing of the feet (through
//! the swing-foot memory) and, as an option, alternating feet.

use super::expr::Emit;
use super::terms::prev;
use super::{Bin, Expr, Family, TickParams, WalkingModel};

impl WalkingModel {
    /// Collision avoidance: separation in double support, no crossing, alternation.
    pub(super) fn emit_collision<E: Emit>(&self, p: &TickParams, s: usize, em: &mut E) {
        let lay = self.layout;
        // a_y − b_y ≥ sep·γ.
        let mut e = Expr::new();
        e.add(lay.a(s, 1), 1.0)
            .add(lay.b(s, 1), -1.0)
            .add(lay.bin(s, Bin::Gamma), -self.k.separation);
        em.ge(Family::Separation, &e, 0.0);
        let m = self.memory_at(Some(s));
        let m_prev = self.memory_at(prev(s));
        let lift = self.liftoff(p, s);
        let touch = self.touchdown(p, s);
        let one = Expr::konst(1.0);
        // m changes only at a lift-off: |m_s − m_{s−1}| ≤ L_s.
        em.abs_le(Family::NoCrossing, &m.plus(&m_prev, -1.0), &lift);
        // At a lift-off, m records the side that lifted: the left foot holds a_y, so lifting it
        // changes a_y (α₁ = 1). |m_s − α₁| ≤ 1 − L_s.
        let ay = self.bin_at(s, Bin::AlphaY);
        em.abs_le(
            Family::NoCrossing,
            &m.plus(&ay, -1.0),
            &one.plus(&lift, -1.0),
        );
        // At a touchdown the foot in the air lands on its own side: left ⇒ a_y rises (α₁ = 1).
        em.abs_le(
            Family::NoCrossing,
            &m.plus(&ay, -1.0),
            &one.plus(&touch, -1.0),
        );
        if self.k.alternate {
            // At a lift-off the other foot than last time lifts: |m_s + m_{s−1} − 1| ≤ 1 − L_s.
            let e = m.plus(&m_prev, 1.0).plus(&one, -1.0);
            em.abs_le(Family::AlternateFeet, &e, &one.plus(&lift, -1.0));
        }
    }
}
