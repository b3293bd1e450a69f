//! The variable bounds of a tick: binaries in [0, 1] tightened by the contact history, the
//! boxes of the support bounds, the swing-foot memory before the preview.

use super::{Bin, TickParams, WalkingModel};

impl WalkingModel {
    /// Variable bounds: binaries in [0, 1], tightened by the history (minimum durations that
    /// started before the preview, isolated events, δ held through the current double support);
    /// the memory before the preview fixed to the last swing foot when known.
    pub(super) fn update_var_bounds(&mut self, p: &TickParams) {
        let lay = self.layout;
        self.var_lower
            .iter_mut()
            .for_each(|v| *v = f64::NEG_INFINITY);
        self.var_upper.iter_mut().for_each(|v| *v = f64::INFINITY);
        for i in lay.binaries() {
            self.var_lower[i] = 0.0;
            self.var_upper[i] = 1.0;
        }
        // The bounds a, b move by at most `span` per event (15), and with one slot per step the
        // events of a bound are isolated (15), so slots 0..=s hold at most ⌈(s + 1)/2⌉ of them
        // (else s + 1). These boxes are implied by the rows (the feasible set is the same); they
        // make every variable without curvature bounded, which the node solver's certified
        // bound needs, and the narrower they are the tighter that bound (`miqp::dual`).
        for s in 0..lay.slots {
            let events = if lay.ratio == 1 { s / 2 + 1 } else { s + 1 };
            for axis in 0..2 {
                let reach = events as f64 * self.k.span[axis];
                let (a, b) = (lay.a(s, axis), lay.b(s, axis));
                self.var_lower[a] = p.a0[axis] - reach;
                self.var_upper[a] = p.a0[axis] + reach;
                self.var_lower[b] = p.b0[axis] - reach;
                self.var_upper[b] = p.b0[axis] + reach;
            }
        }
        if lay.terminal {
            for axis in 0..2 {
                self.var_lower[lay.slack(axis)] = 0.0;
            }
        }
        if lay.memory {
            for s in 0..lay.slots {
                self.var_lower[lay.m(s)] = 0.0;
                self.var_upper[lay.m(s)] = 1.0;
            }
            let (lo, hi) = match p.last_swing_left {
                Some(true) => (1.0, 1.0),
                Some(false) => (0.0, 0.0),
                None => (0.0, 1.0),
            };
            self.var_lower[lay.m_init()] = lo;
            self.var_upper[lay.m_init()] = hi;
        }
        if p.phase_steps != u32::MAX {
            let n = p.phase_steps as usize;
            for s in 0..lay.slots {
                // The current phase would end at slot s after n + j_s steps.
                let len = n + lay.slot_start(s);
                let g = lay.bin(s, Bin::Gamma);
                if !p.double_support && len < self.k.min_ss {
                    self.var_upper[g] = 0.0;
                }
                if p.double_support && len < self.k.min_ds {
                    self.var_lower[g] = 1.0;
                }
            }
            // Slot 0's events happen one step after this instant, whatever the slot length.
            if n == 0 {
                let bins = [Bin::AlphaX, Bin::AlphaY, Bin::BetaX, Bin::BetaY];
                for (i, b) in bins.into_iter().enumerate() {
                    if p.last_event[i] {
                        self.var_upper[lay.bin(0, b)] = 0.0;
                    }
                }
            }
        }
    }
}
