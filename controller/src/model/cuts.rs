//! The support cuts (ours): the CoP of a double support kept off the two corners of its bounding
//! box that have no foot under them (docs/formulation.md, "Support cuts").
//!
//! The support polygon of two equal axis-aligned soles centred at `c₁`, `c₂` is their convex
//! hull: the bounding box minus two corner triangles. δ says which two corners are empty (δ = 1:
//! the feet on the main diagonal, at `a` and `b`, the empty corners bottom-right and top-left;
//! δ = 0: the feet at `(a_x, b_y)` and `(b_x, a_y)`, the empty corners top-right and
//! bottom-left). For any direction `n`, every point of the hull satisfies
//! `n·p ≤ max(n·c₁, n·c₂) + σ(n)`, `σ(n) = |n_x| f_x + |n_y| f_y` (f: half the sole): the hull's
//! support function, exact on the hull's edge when `n` is its normal. The max is what makes the
//! true hull bilinear in the feet. It is linear when the sign of `n·(c₁ − c₂)` is the same for
//! every stance the model admits: in double support the model keeps the feet at least
//! `sep = min_lateral_separation_m` apart laterally and at most `span_x = max_step_length_m`
//! apart along x, so the stagger `|Δx| / Δy` is at most `t = span_x / sep`, and the normals
//! `(±1, ±t)` into the empty corners have a known winner: the cut through the corner of the
//! foot further along `n` (the larger `n·c`). So four rows per CoP sample, valid for every
//! admissible stance (none cuts the true hull), each for one value of δ and relaxed for the other by a big-M
//! (`span_x`, the most a row can exceed its bound on the box). They cut each empty triangle
//! along a line through a sole's corner, removing the fraction `(|Δx|/Δy)/t` of it: all of it at
//! the largest stagger, none with the feet side by side, where the box is the hull.
//!
//! On the present support the feet are known: its rows take the exact `max` (valid even for a
//! stance outside the limits). In single support `c₁ = c₂` and every row is redundant: the box is
//! the sole. Without collision avoidance nothing bounds the stagger and there are no cuts.

use super::expr::Emit;
use super::{Expr, Family, TickParams, WalkingModel};

/// One cut: the δ it holds for, the signs of its normal `(±1, ±t)`, and which bound each
/// coordinate of the foot it passes through takes (`true`: `a`, `false`: `b`).
struct Cut {
    delta: bool,
    sign: [f64; 2],
    at_a: [bool; 2],
}

/// The four cuts. δ = 1 (feet at `b` and `a`): bottom-right through the foot at `b`, top-left
/// through the foot at `a`. δ = 0 (feet at `(a_x, b_y)` and `(b_x, a_y)`): top-right through the
/// foot at `(b_x, a_y)`, bottom-left through the foot at `(a_x, b_y)`.
const CUTS: [Cut; 4] = [
    Cut {
        delta: true,
        sign: [1.0, -1.0],
        at_a: [false, false],
    },
    Cut {
        delta: true,
        sign: [-1.0, 1.0],
        at_a: [true, true],
    },
    Cut {
        delta: false,
        sign: [1.0, 1.0],
        at_a: [false, true],
    },
    Cut {
        delta: false,
        sign: [-1.0, -1.0],
        at_a: [true, false],
    },
];

/// The steepest slope the cuts are emitted with (the shipped robot's is 1.64).
pub const MAX_CUT_SLOPE: f64 = 20.0;

impl WalkingModel {
    /// The slope `t` of the cuts' normals `(±1, ±t)`: the largest stagger `|Δx|/Δy` of a double
    /// support the model admits, `None` when nothing bounds it (no collision avoidance) or when it
    /// is steeper than [`MAX_CUT_SLOPE`] (feet allowed almost side by side at a tiny separation:
    /// the normals are then nearly the box's own lateral bound, and their coefficients would
    /// only cost conditioning, up to overflow).
    pub(super) fn cut_slope(&self) -> Option<f64> {
        let k = &self.k;
        if !k.support_cuts || !k.collision || k.separation <= 0.0 {
            return None;
        }
        let t = k.span[0].min(k.leg_span - k.separation).max(0.0) / k.separation;
        (t <= MAX_CUT_SLOPE).then_some(t)
    }

    /// The support cuts on a CoP sample (`cop`: its x and y) bounded by the support of `slot`
    /// (`None`: the present one).
    pub(super) fn emit_support_cuts<E: Emit>(
        &self,
        p: &TickParams,
        cop: [&Expr<E::Terms>; 2],
        slot: Option<usize>,
        em: &mut E,
    ) {
        let Some(t) = self.cut_slope() else {
            return;
        };
        let fh = self.k.foot_half;
        let sigma = fh[0] + t * fh[1];
        let big_m = self.k.span[0];
        for cut in &CUTS {
            let n = [cut.sign[0], cut.sign[1] * t];
            let mut e: Expr<E::Terms> = Expr::new();
            e.add_expr(cop[0], n[0]).add_expr(cop[1], n[1]);
            for axis in 0..2 {
                let foot = if cut.at_a[axis] {
                    self.a_at(p, slot, axis)
                } else {
                    self.b_at(p, slot, axis)
                };
                e.add_expr(&foot, -n[axis]);
            }
            let bound = match slot {
                Some(s) => {
                    // Relaxed by big_m when δ_s is not the cut's.
                    let d = self.delta_at(p, Some(s));
                    if cut.delta {
                        e.add_expr(&d, big_m);
                        sigma + big_m
                    } else {
                        e.add_expr(&d, -big_m);
                        sigma
                    }
                }
                None => sigma + present_excess(p, cut, n),
            };
            em.le(Family::SupportCut, &e, bound);
        }
    }
}

/// On the present support (known feet): how far past `σ` the cut's row may go. For the present
/// δ, `max(0, n·(c_other − c_through))` (the exact support function, whatever the stance); for
/// the other δ, the present `Δx`, the most the row exceeds `σ` anywhere on the box (redundant).
fn present_excess(p: &TickParams, cut: &Cut, n: [f64; 2]) -> f64 {
    let dx = (p.a0[0] - p.b0[0]).max(0.0);
    if cut.delta != p.delta {
        return dx;
    }
    let pick = |at_a: [bool; 2]| {
        [
            if at_a[0] { p.a0[0] } else { p.b0[0] },
            if at_a[1] { p.a0[1] } else { p.b0[1] },
        ]
    };
    let through = pick(cut.at_a);
    let other = pick([!cut.at_a[0], !cut.at_a[1]]);
    let gap = n[0] * (other[0] - through[0]) + n[1] * (other[1] - through[1]);
    gap.max(0.0)
}
