//! The families that bound phases in time (paper, (4)–(5)): the minimum single and double support
//! durations and the swing-foot velocity.

use super::expr::Emit;
use super::terms::prev;
use super::{Expr, Family, TickParams, WalkingModel};

impl WalkingModel {
    /// Minimum single and double support durations (4), inside the preview, in the aggregated
    /// form of minimum up/down times in unit commitment: for every slot `s2`, the lift-offs of the
    /// slots `s` whose single support would still hold at `s2` (`(s2 − s)·ratio < min_ss`) are at
    /// most one, and then `γ_{s2} = 0`: `Σ_s L_s + γ_{s2} ≤ 1` (likewise `Σ_s D_s ≤ γ_{s2}` for
    /// the touchdowns and double support). Two lift-offs in such a window would need a double
    /// support between them inside the first one's single support, so the rows hold for every
    /// gait. They imply the pairwise form `L_s + γ_{s2} ≤ 1` (every `L_s ≥ 0` by (21)–(22)) and
    /// cut off the relaxation's half-steps that it lets through (fewer nodes on the benchmark,
    /// docs/performance.md); the pairwise rows stay for the propagation. Windows reaching into the history become variable bounds (see
    /// `update_var_bounds`).
    pub(super) fn emit_min_durations<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let lay = self.layout;
        for s2 in 0..lay.slots {
            let g2 = self.gamma_at(p, Some(s2));
            // The slots before s2 whose phase (single: min_ss, double: min_ds) covers s2.
            let first = |min: usize| (0..s2).find(|&s| (s2 - s) * lay.ratio < min);
            if let Some(first) = first(self.k.min_ss) {
                let mut e = g2.clone();
                for s in first..=s2 {
                    e.add_expr(&self.liftoff(p, s), 1.0);
                }
                em.le(Family::MinDuration, &e, 1.0);
            }
            if let Some(first) = first(self.k.min_ds) {
                let mut e = Expr::new().plus(&g2, -1.0);
                for s in first..=s2 {
                    e.add_expr(&self.touchdown(p, s), 1.0);
                }
                em.le(Family::MinDuration, &e, 0.0);
            }
        }
        // The pairwise form too, `L_s + γ_{s2} ≤ 1` and `D_s ≤ γ_{s2}`: implied by the rows above
        // in the relaxation, but the propagation (activity bounds, row by row) fixes γ_{s2} from
        // a known lift-off only with it, since in the aggregated row the γ's telescope away
        // (without it, standing ticks solve more node QPs).
        for s in 0..lay.slots {
            for s2 in s + 1..lay.slots {
                let gap = (s2 - s) * lay.ratio;
                let g2 = self.gamma_at(p, Some(s2));
                if gap < self.k.min_ss {
                    em.le(Family::MinDuration, &self.liftoff(p, s).plus(&g2, 1.0), 1.0);
                }
                if gap < self.k.min_ds {
                    em.le(
                        Family::MinDuration,
                        &self.touchdown(p, s).plus(&g2, -1.0),
                        0.0,
                    );
                }
            }
        }
    }

    /// Longest single support (ours, when the robot file bounds it): no `K + 1` steps of single
    /// support in a row. Inside the preview, every window of `⌊K/ratio⌋ + 1` slots holds a double
    /// support, `Σ γ_s ≥ 1`. For the present single support, `n` steps old, the foot in the air
    /// lands at a slot whose phase length `n + j_s` is at most `K`: `Σ_{s ≤ k} γ_s ≥ 1` for the
    /// last such slot `k`, or at slot 0 if there is none. Those rows exist for every `k`; a tick
    /// makes the one it needs bind and leaves the others at 0 (redundant), and they bind
    /// nothing when the phase may legally last past the preview.
    pub(super) fn emit_max_single_support<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let Some(max_ss) = self.k.max_ss else {
            return;
        };
        let lay = self.layout;
        let window = max_ss / lay.ratio + 1;
        for s0 in 0..lay.slots.saturating_sub(window - 1) {
            let mut e = Expr::new();
            for s in s0..s0 + window {
                e.add_expr(&self.gamma_at(p, Some(s)), 1.0);
            }
            em.ge(Family::MaxSingleSupport, &e, 1.0);
        }
        // The present single support: the last slot it may still end at.
        let binding = (!p.double_support && p.phase_steps != u32::MAX).then(|| {
            let n = p.phase_steps as usize;
            let fits = |s: usize| n + lay.slot_start(s) <= max_ss;
            let past_preview = (0..lay.slots).all(fits);
            (!past_preview).then(|| (0..lay.slots).rev().find(|&s| fits(s)).unwrap_or(0))
        });
        let mut e = Expr::new();
        for k in 0..lay.slots {
            e.add_expr(&self.gamma_at(p, Some(k)), 1.0);
            let lo = if binding == Some(Some(k)) { 1.0 } else { 0.0 };
            em.ge(Family::MaxSingleSupport, &e, lo);
        }
    }

    /// Swing-foot velocity (4)–(5): the swing foot moves `(a + b)` by its displacement between
    /// the last double support before a lift-off and the touchdown; it must not exceed
    /// `v̄ × single-support time`. Pairs (lift-off, touchdown) inside the preview, and the current
    /// single support (lift-off in the history) against each touchdown in the preview.
    pub(super) fn emit_swing_velocity<E: Emit>(&self, p: &TickParams, em: &mut E) {
        let lay = self.layout;
        let k = self.k;
        for axis in 0..2 {
            let m_axis = k.span[axis];
            let max_disp = 2.0 * m_axis;
            // Inside the preview: lift-off at s1, touchdown at s2, no touchdown in between.
            for s1 in 0..lay.slots {
                for s2 in s1 + 1..lay.slots {
                    let d = (s2 - s1) * lay.ratio;
                    let allowed = k.swing_vel * d as f64 * k.period;
                    if d < k.min_ss || allowed >= max_disp {
                        continue;
                    }
                    // |Δ(a+b)| over slots s1−1..s2 is at most (s2 − s1 + 1) events × m_axis.
                    let big_m = (s2 - s1 + 1) as f64 * m_axis;
                    let disp = self
                        .sum_at(p, Some(s2), axis)
                        .plus(&self.sum_at(p, prev(s1), axis), -1.0);
                    // allowed + big_m·(2 − L_{s1} − D_{s2} + Σ D between).
                    let mut rhs = Expr::konst(allowed + 2.0 * big_m);
                    rhs.add_expr(&self.liftoff(p, s1), -big_m);
                    rhs.add_expr(&self.touchdown(p, s2), -big_m);
                    for s3 in s1 + 1..s2 {
                        rhs.add_expr(&self.touchdown(p, s3), big_m);
                    }
                    em.abs_le(Family::SwingVelocity, &disp, &rhs);
                }
            }
            // Current single support (lift-off `phase_steps` ago) against each touchdown.
            for s in 0..lay.slots {
                let big_m = (s + 2) as f64 * m_axis;
                let in_ss = !p.double_support && p.phase_steps != u32::MAX;
                let elapsed = if in_ss {
                    (p.phase_steps as usize + lay.slot_start(s)) as f64 * k.period
                } else {
                    f64::INFINITY
                };
                let allowed = (k.swing_vel * elapsed).min(2.0 * big_m);
                // Outside single support the origin is meaningless: keep it out of the row.
                let origin = if in_ss { p.swing_origin_sum[axis] } else { 0.0 };
                let disp = self
                    .sum_at(p, Some(s), axis)
                    .plus(&Expr::konst(origin), -1.0);
                let mut rhs = Expr::konst(allowed + big_m);
                rhs.add_expr(&self.touchdown(p, s), -big_m);
                for s3 in 0..s {
                    rhs.add_expr(&self.touchdown(p, s3), big_m);
                }
                em.abs_le(Family::SwingVelocity, &disp, &rhs);
            }
        }
    }
}
