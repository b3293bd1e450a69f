//! What the model tells the branch-and-bound beyond the problem data: the boxes of the support
//! widths (for the node solver's certified bound), the binaries to branch on last, and how a tick's
//! variables and rows reappear one control period later (for tree reuse).

use super::{Bin, WalkingModel, BINS_PER_SLOT};

impl WalkingModel {
    /// The support widths `a − b` of every slot and axis lie in `[0, span]`: (17) gives `b ≤ a`,
    /// (20) `a − b ≤ span·γ`. For the node solver's certified bound
    /// ([`miqp::BranchAndBound::set_difference_boxes`]).
    pub fn difference_boxes(&self) -> Vec<miqp::DifferenceBox> {
        let lay = self.layout;
        let mut out = Vec::with_capacity(2 * lay.slots);
        for s in 0..lay.slots {
            for axis in 0..2 {
                out.push(miqp::DifferenceBox {
                    i: lay.a(s, axis),
                    j: lay.b(s, axis),
                    lower: 0.0,
                    upper: self.k.span[axis],
                });
            }
        }
        out
    }

    /// The foot-configuration binaries δ of every slot, for the branch-and-bound to branch on
    /// only once the contact binaries (γ, α, β) are integral
    /// ([`miqp::BranchAndBound::set_branch_last`]). The relaxation leaves δ fractional
    /// early in the preview while the timing is still open; branching on it there splits the
    /// tree into halves of nearly the same bound, whereas with the timing fixed δ is mostly
    /// integral already: on the benchmark's hardest ticks this order needs far fewer nodes
    /// (docs/performance.md).
    pub fn branch_last(&self) -> Vec<usize> {
        (0..self.layout.slots)
            .map(|s| self.layout.bin(s, Bin::Delta))
            .collect()
    }

    /// How this tick's variables and rows reappear one control period later, for the
    /// branch-and-bound's tree reuse ([`miqp::BranchAndBound::shift_tree`]); `None`
    /// unless the binaries live on the control grid (`ratio == 1`: only then does the next tick
    /// see the same slots, one earlier).
    ///
    /// Variables: the jerk of step `j ≥ 2` becomes that of step `j − 1`; the support bounds,
    /// swing-foot memory and binaries of slot `s ≥ 1` those of slot `s − 1`; the memory of slot
    /// 0 becomes the memory before the preview; the terminal slacks stay; step 1 and slot 0
    /// leave. Rows: a row maps to the
    /// row of the same family whose coefficients on the shifted variables are the same (the
    /// condensed CoM makes the CoP rows time-invariant in the jerks), when that row is unique;
    /// terms on leaving variables become constants of the new row. The map is a hint (see
    /// [`miqp::Shift`]): a row without a match simply carries no multiplier over.
    pub fn tick_shift(&self) -> Option<miqp::Shift> {
        use miqp::Shift;
        use std::collections::HashMap;
        let lay = self.layout;
        if lay.ratio != 1 {
            return None;
        }
        let mut var = vec![Shift::NONE; lay.n];
        for j in 2..=lay.steps {
            for axis in 0..2 {
                var[lay.u(j, axis)] = lay.u(j - 1, axis);
            }
        }
        for s in 1..lay.slots {
            for axis in 0..2 {
                var[lay.a(s, axis)] = lay.a(s - 1, axis);
                var[lay.b(s, axis)] = lay.b(s - 1, axis);
            }
            if lay.memory {
                var[lay.m(s)] = lay.m(s - 1);
            }
            for k in 0..BINS_PER_SLOT {
                var[lay.bin_base + BINS_PER_SLOT * s + k] =
                    lay.bin_base + BINS_PER_SLOT * (s - 1) + k;
            }
        }
        if lay.memory && lay.slots > 0 {
            var[lay.m(0)] = lay.m_init();
        }
        if lay.terminal {
            for axis in 0..2 {
                var[lay.slack(axis)] = lay.slack(axis);
            }
        }
        let mut has_source = vec![false; lay.n];
        for &t in var.iter().filter(|&&t| t != Shift::NONE) {
            has_source[t] = true;
        }
        // Row signatures: family and the quantised coefficients on the variables both ticks
        // share (old rows in new indices).
        let rows = self.rows();
        let mut terms: Vec<Vec<(usize, i64)>> = vec![Vec::new(); rows];
        let mut old_terms: Vec<Vec<(usize, i64)>> = vec![Vec::new(); rows];
        let quantise = |c: f64| (c * 1e12).round().clamp(-9e18, 9e18) as i64;
        for &(r, v, c) in &self.structure.a {
            if c == 0.0 {
                continue;
            }
            if has_source[v] {
                terms[r].push((v, quantise(c)));
            }
            if var[v] != Shift::NONE {
                old_terms[r].push((var[v], quantise(c)));
            }
        }
        let mut by_key: HashMap<(u8, Vec<(usize, i64)>), usize> = HashMap::new();
        for (r, mut t) in terms.into_iter().enumerate() {
            t.sort_unstable();
            if t.is_empty() {
                continue;
            }
            let key = (self.structure.family[r] as u8, t);
            // Ambiguous signatures map nowhere.
            by_key
                .entry(key)
                .and_modify(|e| *e = Shift::NONE)
                .or_insert(r);
        }
        let mut row = vec![Shift::NONE; rows];
        let mut taken = vec![false; rows];
        for (r, mut t) in old_terms.into_iter().enumerate() {
            t.sort_unstable();
            if t.is_empty() {
                continue;
            }
            if let Some(&to) = by_key.get(&(self.structure.family[r] as u8, t)) {
                if to != Shift::NONE && !std::mem::replace(&mut taken[to], true) {
                    row[r] = to;
                }
            }
        }
        Some(Shift {
            var,
            row,
            dropped: BINS_PER_SLOT,
        })
    }
}
