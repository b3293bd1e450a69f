//! The contact-state quantities the constraint families are written in: the support bounds, the
//! binaries, the event, lift-off and touchdown indicators and the swing-foot memory of a slot,
//! with slot −1 (`None`) standing for the present, known from the tick's parameters.

use super::expr::Terms;
use super::{Bin, Expr, TickParams, WalkingModel};

impl WalkingModel {
    /// `a` of slot `s` on `axis` (slot −1, i.e. `s == None`, is the current state).
    pub(super) fn a_at<T: Terms>(&self, p: &TickParams, s: Option<usize>, axis: usize) -> Expr<T> {
        match s {
            Some(s) => Expr::var(self.layout.a(s, axis), 1.0),
            None => Expr::konst(p.a0[axis]),
        }
    }

    /// `b` of slot `s` on `axis` (the current state for `None`).
    pub(super) fn b_at<T: Terms>(&self, p: &TickParams, s: Option<usize>, axis: usize) -> Expr<T> {
        match s {
            Some(s) => Expr::var(self.layout.b(s, axis), 1.0),
            None => Expr::konst(p.b0[axis]),
        }
    }

    /// Binary `which` of slot `s`.
    pub(super) fn bin_at<T: Terms>(&self, s: usize, which: Bin) -> Expr<T> {
        Expr::var(self.layout.bin(s, which), 1.0)
    }

    /// γ of slot `s`, or the current γ for `None`.
    pub(super) fn gamma_at<T: Terms>(&self, p: &TickParams, s: Option<usize>) -> Expr<T> {
        match s {
            Some(s) => self.bin_at(s, Bin::Gamma),
            None => Expr::konst(f64::from(u8::from(p.double_support))),
        }
    }

    /// δ of slot `s`, or the current δ for `None`.
    pub(super) fn delta_at<T: Terms>(&self, p: &TickParams, s: Option<usize>) -> Expr<T> {
        match s {
            Some(s) => self.bin_at(s, Bin::Delta),
            None => Expr::konst(f64::from(u8::from(p.delta))),
        }
    }

    /// `e_s = α₀ + β₀`: an event occurs at slot `s`.
    pub(super) fn event<T: Terms>(&self, s: usize) -> Expr<T> {
        self.bin_at(s, Bin::AlphaX)
            .plus(&self.bin_at(s, Bin::BetaX), 1.0)
    }

    /// Lift-off indicator `L_s = (e_s + γ_{s−1} − γ_s)/2`.
    pub(super) fn liftoff<T: Terms>(&self, p: &TickParams, s: usize) -> Expr<T> {
        let mut e = Expr::new();
        e.add_expr(&self.event(s), 0.5);
        e.add_expr(&self.gamma_at(p, prev(s)), 0.5);
        e.add_expr(&self.gamma_at(p, Some(s)), -0.5);
        e
    }

    /// Touchdown indicator `D_s = (e_s − γ_{s−1} + γ_s)/2`.
    pub(super) fn touchdown<T: Terms>(&self, p: &TickParams, s: usize) -> Expr<T> {
        let mut e = Expr::new();
        e.add_expr(&self.event(s), 0.5);
        e.add_expr(&self.gamma_at(p, prev(s)), -0.5);
        e.add_expr(&self.gamma_at(p, Some(s)), 0.5);
        e
    }

    /// Swing-foot memory of slot `s`, or the one before the preview for `None`.
    pub(super) fn memory_at<T: Terms>(&self, s: Option<usize>) -> Expr<T> {
        match s {
            Some(s) => Expr::var(self.layout.m(s), 1.0),
            None => Expr::var(self.layout.m_init(), 1.0),
        }
    }

    /// `a + b` of slot `s` (or now) on `axis`.
    pub(super) fn sum_at<T: Terms>(
        &self,
        p: &TickParams,
        s: Option<usize>,
        axis: usize,
    ) -> Expr<T> {
        self.a_at(p, s, axis).plus(&self.b_at(p, s, axis), 1.0)
    }
}

/// The slot before `s`; `None` (the present) for slot 0.
pub(super) fn prev(s: usize) -> Option<usize> {
    s.checked_sub(1)
}
