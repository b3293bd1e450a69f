//! The closed regions of one branch-and-bound search, kept to start the next solve's search from
//! (the tree reuse of Marcucci & Tedrake, 2021, "Warm start of mixed-integer programs for model
//! predictive control of hybrid systems").
//!
//! Every node a search closes (pruned by its bound, by propagation or by the objective floor,
//! infeasible, integral) and every node still open when it stops is a *region* of the binaries:
//! the values its branching decisions fixed. Propagated fixings are not part of it (they hold
//! only under that solve's data). Because branching splits a region into two that cover it, the
//! regions of a search partition `{0,1}^p` whatever the data. One solve later the binaries of the
//! first slot have left the preview and the others have moved forward by one slot: the regions
//! that agree on the leaving binaries with the plan that was applied (any fixed values would do),
//! with the rest of their decisions shifted, again partition the new problem's binaries, so a search
//! that starts from them instead of the root is complete ([`Regions::shift_from`]).
//!
//! A region also keeps a *hint*: the working set and multipliers of the last QP solved in it
//! (multipliers in `f32`: a hint decides how tight a bound is, never whether it is valid). The
//! new problem first evaluates the Lagrangian bound of the shifted multipliers on the new data
//! (valid for any multipliers, `dual.rs`), which closes a large share of the regions of a steady
//! gait without a QP. Keeping each region's minimiser too, as the point the bound is taken
//! around, closed no larger share of the regions on `walk_forward` for much more memory per
//! store (docs/solver.md); the bound is taken around the origin clipped into the node's box
//! instead.
//!
//! What a region does keep of its last point is its *centre*: the values of the variables
//! without a finite box (the walking MIQP's jerks), in `f32`, moved forward like the
//! hint. The region's QP takes them (and zero elsewhere) as its first proximal centre
//! (`bnb.rs`, [`Regions::centre`]).
//!
//! All storage is allocated by [`Regions::new`]; a search that closes more regions than fit
//! marks its store incomplete, and the next solve starts from the root.

use crate::{Bits, Shift};

/// `Region::hint` of a region without a hint.
const NO_HINT: u32 = u32::MAX;

/// One closed region: the branching decisions and where its hint is.
#[derive(Clone, Copy, Debug)]
pub(crate) struct Region {
    /// The binaries its branching decisions fixed, and their values.
    pub(crate) branched: Bits,
    pub(crate) value: Bits,
    hint: u32,
    len: u32,
}

/// A hint of one region: working rows (`A`'s rows, then `m + j` for variable bounds) and their
/// multipliers.
pub(crate) struct Hint<'a> {
    pub(crate) rows: &'a [u16],
    pub(crate) mus: &'a [f32],
}

/// The regions of one search (see the [module docs](self)).
pub(crate) struct Regions {
    regions: Vec<Region>,
    rows: Vec<u16>,
    mus: Vec<f32>,
    /// The centre of region `i` at `centres[i·centre_len..(i + 1)·centre_len]` (NaN: none).
    centres: Vec<f32>,
    centre_len: usize,
    /// Every region of the search was recorded.
    complete: bool,
}

impl Regions {
    /// Room for `capacity` regions, `hint_entries` working-set entries in all (row indices
    /// up to `u16::MAX`: a hint with a larger one is not kept) and a centre of `centre_len`
    /// values per region.
    pub(crate) fn new(capacity: usize, hint_entries: usize, centre_len: usize) -> Self {
        Regions {
            regions: Vec::with_capacity(capacity),
            rows: Vec::with_capacity(hint_entries),
            mus: Vec::with_capacity(hint_entries),
            centres: Vec::with_capacity(capacity * centre_len),
            centre_len,
            complete: true,
        }
    }

    /// Forgets every region (an empty, complete store: a search records into it from scratch).
    pub(crate) fn clear(&mut self) {
        self.regions.clear();
        self.rows.clear();
        self.mus.clear();
        self.centres.clear();
        self.complete = true;
    }

    /// Marks the store as missing a region (the next solve must start from the root).
    pub(crate) fn lose(&mut self) {
        self.complete = false;
    }

    /// Whether every region of the search is recorded.
    pub(crate) fn complete(&self) -> bool {
        self.complete
    }

    pub(crate) fn len(&self) -> usize {
        self.regions.len()
    }

    pub(crate) fn get(&self, i: usize) -> &Region {
        &self.regions[i]
    }

    /// The hint of region `i`, if it has one.
    pub(crate) fn hint(&self, i: usize) -> Option<Hint<'_>> {
        let r = &self.regions[i];
        if r.hint == NO_HINT {
            return None;
        }
        let (a, b) = (r.hint as usize, (r.hint + r.len) as usize);
        Some(Hint {
            rows: &self.rows[a..b],
            mus: &self.mus[a..b],
        })
    }

    /// The centre of region `i` (the values of the centre variables), if it has one.
    pub(crate) fn centre(&self, i: usize) -> Option<&[f32]> {
        let c = &self.centres[i * self.centre_len..(i + 1) * self.centre_len];
        (!c.iter().any(|v| v.is_nan())).then_some(c)
    }

    /// Appends a centre: `x[vars[c]]` for each centre variable `c`, or NaN without `x`.
    fn push_centre(&mut self, centre: Option<(&[usize], &[f64])>) {
        match centre {
            Some((vars, x)) => {
                debug_assert_eq!(vars.len(), self.centre_len);
                self.centres.extend(vars.iter().map(|&j| x[j] as f32));
            }
            None => self
                .centres
                .extend(std::iter::repeat_n(f32::NAN, self.centre_len)),
        }
    }

    /// Whether a new region fits; marks the store incomplete if not.
    fn room(&mut self) -> bool {
        let fits = self.regions.len() < self.regions.capacity();
        self.complete &= fits;
        fits
    }

    /// Records a region with an optional hint (`rows`, `mus`) and centre (the centre
    /// variables, and the point to take their values from); a hint that does not fit is
    /// dropped, a region that does not fit makes the store incomplete.
    pub(crate) fn push(
        &mut self,
        branched: Bits,
        value: Bits,
        hint: Option<(&[usize], &[f64])>,
        centre: Option<(&[usize], &[f64])>,
    ) {
        if !self.room() {
            return;
        }
        self.push_centre(centre);
        let mut region = Region {
            branched,
            value,
            hint: NO_HINT,
            len: 0,
        };
        if let Some((rows, mus)) = hint {
            let small = rows.iter().all(|&r| r <= usize::from(u16::MAX));
            if small && rows.len() <= self.rows.capacity() - self.rows.len() {
                region.hint = self.rows.len() as u32;
                region.len = rows.len() as u32;
                self.rows.extend(rows.iter().map(|&r| r as u16));
                self.mus.extend(mus.iter().map(|&m| m as f32));
            }
        }
        self.regions.push(region);
    }

    /// Records region `i` of `other`, with its hint and centre.
    pub(crate) fn push_from(&mut self, other: &Regions, i: usize) {
        if !self.room() {
            return;
        }
        let l = self.centre_len;
        debug_assert_eq!(l, other.centre_len);
        self.centres
            .extend_from_slice(&other.centres[i * l..(i + 1) * l]);
        let mut region = Region {
            hint: NO_HINT,
            len: 0,
            ..other.regions[i]
        };
        if let Some(h) = other.hint(i) {
            if h.rows.len() <= self.rows.capacity() - self.rows.len() {
                region.hint = self.rows.len() as u32;
                region.len = h.rows.len() as u32;
                self.rows.extend_from_slice(h.rows);
                self.mus.extend_from_slice(h.mus);
            }
        }
        self.regions.push(region);
    }

    /// Replaces this store by the regions of `old` moved forward: a region whose
    /// decisions on the leaving binaries (positions `< shift.dropped`) differ from `applied` is
    /// left out; the other decisions move down by `shift.dropped` positions; hint rows follow
    /// `shift` (`m` rows of `A`; rows without a counterpart leave the hint); centre value `c`
    /// becomes value `centre_shift[c]` (`Shift::NONE`: it leaves), a value without a
    /// predecessor is 0. The rows at the end of the new preview (that nothing maps to) get no
    /// multipliers: giving them those their index had in the old problem closed far fewer
    /// regions by their bound on `walk_forward`.
    pub(crate) fn shift_from(
        &mut self,
        old: &Regions,
        shift: &Shift,
        m: usize,
        binaries: usize,
        applied: &Bits,
        centre_shift: &[usize],
    ) {
        self.clear();
        debug_assert_eq!(self.centre_len, old.centre_len);
        debug_assert_eq!(centre_shift.len(), self.centre_len);
        self.complete = old.complete;
        let drop = shift.dropped;
        for (i, r) in old.regions.iter().enumerate() {
            let agrees = (0..drop.min(binaries))
                .all(|k| !r.branched.get(k) || r.value.get(k) == applied.get(k));
            if !agrees || !self.room() {
                continue;
            }
            let mut out = Region {
                branched: Bits::ZERO,
                value: Bits::ZERO,
                hint: NO_HINT,
                len: 0,
            };
            for k in drop..binaries {
                if r.branched.get(k) {
                    out.branched.set(k - drop, true);
                    out.value.set(k - drop, r.value.get(k));
                }
            }
            if let Some(h) = old.hint(i) {
                if h.rows.len() <= self.rows.capacity() - self.rows.len() {
                    out.hint = self.rows.len() as u32;
                    for (&row, &mu) in h.rows.iter().zip(h.mus) {
                        let row = usize::from(row);
                        let to = if row < m {
                            shift.row[row]
                        } else {
                            match shift.var[row - m] {
                                Shift::NONE => Shift::NONE,
                                j => m + j,
                            }
                        };
                        if to <= usize::from(u16::MAX) {
                            self.rows.push(to as u16);
                            self.mus.push(mu);
                        }
                    }
                    out.len = self.rows.len() as u32 - out.hint;
                }
            }
            self.regions.push(out);
            let l = self.centre_len;
            let at = self.centres.len();
            match old.centre(i) {
                None => self.centres.extend(std::iter::repeat_n(f32::NAN, l)),
                Some(old_centre) => {
                    self.centres.extend(std::iter::repeat_n(0.0, l));
                    for (&v, &to) in old_centre.iter().zip(centre_shift) {
                        if to != Shift::NONE {
                            self.centres[at + to] = v;
                        }
                    }
                }
            }
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn bits(set: &[(usize, bool)]) -> (Bits, Bits) {
        let (mut b, mut v) = (Bits::ZERO, Bits::ZERO);
        for &(k, val) in set {
            b.set(k, true);
            v.set(k, val);
        }
        (b, v)
    }

    #[test]
    fn shift_keeps_the_agreeing_regions_and_moves_their_decisions() {
        // 3 variables, all binary; 2 rows. One binary leaves per solve.
        // Centres of two values, taken from variables 2 and 0 of a point.
        let mut old = Regions::new(8, 32, 2);
        let (b0, v0) = bits(&[(0, true), (1, false)]);
        let (b1, v1) = bits(&[(0, false)]);
        let (b2, v2) = bits(&[(2, true)]);
        let vars = [2, 0];
        old.push(
            b0,
            v0,
            Some((&[1, 2 + 1], &[0.5, -2.0])),
            Some((&vars, &[7.0, 8.0, 9.0])),
        );
        old.push(b1, v1, None, Some((&vars, &[1.0, 1.0, 1.0])));
        old.push(b2, v2, Some((&[0], &[3.0])), None);
        assert_eq!(old.centre(0), Some(&[9.0f32, 7.0][..]));
        assert_eq!(old.centre(2), None);
        let shift = Shift {
            var: vec![Shift::NONE, 0, 1],
            row: vec![Shift::NONE, 0],
            dropped: 1,
        };
        let (_, applied) = bits(&[(0, true)]);
        let mut r = Regions::new(8, 32, 2);
        // Centre value 0 moves to position 1, value 1 leaves (position 0 has no predecessor).
        let centre_shift = [1, Shift::NONE];
        r.shift_from(&old, &shift, 2, 3, &applied, &centre_shift);
        // Region 1 fixed binary 0 to the other value: gone.
        assert_eq!(r.len(), 2);
        assert!(r.complete());
        let (b, v) = bits(&[(0, false)]);
        assert_eq!((r.get(0).branched, r.get(0).value), (b, v));
        let h = r.hint(0).unwrap();
        // Row 1 → row 0; variable-bound row 2 + 1 → 2 + 0.
        assert_eq!(h.rows, &[0, 2]);
        assert_eq!(h.mus, &[0.5, -2.0]);
        assert_eq!(r.centre(0), Some(&[0.0f32, 9.0][..]));
        assert_eq!(r.centre(1), None);
        let (b, v) = bits(&[(1, true)]);
        assert_eq!((r.get(1).branched, r.get(1).value), (b, v));
        // Row 0 has no counterpart: an empty hint.
        assert!(r.hint(1).unwrap().rows.is_empty());
        // An incomplete store stays incomplete.
        old.lose();
        r.shift_from(&old, &shift, 2, 3, &applied, &centre_shift);
        assert!(!r.complete());
    }

    #[test]
    fn a_full_store_is_incomplete_and_drops_hints_that_do_not_fit() {
        let mut r = Regions::new(3, 1, 1);
        let centre = Some((&[0][..], &[5.0][..]));
        r.push(Bits::ZERO, Bits::ZERO, Some((&[0], &[1.0])), centre);
        r.push(Bits::ZERO, Bits::ZERO, Some((&[0], &[1.0])), centre);
        // A row index beyond u16: no hint.
        r.push(Bits::ZERO, Bits::ZERO, Some((&[70_000], &[1.0])), None);
        assert!(r.complete());
        assert!(r.hint(0).is_some() && r.hint(1).is_none() && r.hint(2).is_none());
        // The centre stays with its region when the hint does not fit.
        assert_eq!(r.centre(1), Some(&[5.0f32][..]));
        r.push(Bits::ZERO, Bits::ZERO, None, centre);
        assert!(!r.complete());
        assert_eq!(r.len(), 3);
        // A copy keeps the centre.
        let mut c = Regions::new(3, 4, 1);
        c.push_from(&r, 1);
        assert_eq!(c.centre(0), Some(&[5.0f32][..]));
        r.clear();
        assert!(r.complete() && r.len() == 0);
    }
}
