//! [`Bits`]: a fixed-size set of binary positions (the fixings and values of a node).

/// A fixed-size set of binary positions (bit `k` = binary number `k` in sorted order).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub(crate) struct Bits([u64; 4]);

impl Bits {
    pub(crate) const ZERO: Bits = Bits([0; 4]);

    #[inline]
    pub(crate) fn get(&self, k: usize) -> bool {
        self.0[k >> 6] >> (k & 63) & 1 == 1
    }

    /// Whether every binary in `self` is fixed in `fixed`, with the same value in `value` as
    /// in `own`.
    pub(crate) fn agrees(&self, own: &Bits, fixed: &Bits, value: &Bits) -> bool {
        (0..4).all(|i| self.0[i] & !fixed.0[i] == 0 && self.0[i] & (own.0[i] ^ value.0[i]) == 0)
    }

    #[inline]
    pub(crate) fn set(&mut self, k: usize, v: bool) {
        let mask = 1u64 << (k & 63);
        if v {
            self.0[k >> 6] |= mask;
        } else {
            self.0[k >> 6] &= !mask;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::Bits;

    fn bits(set: &[usize]) -> Bits {
        let mut b = Bits::ZERO;
        for &k in set {
            b.set(k, true);
        }
        b
    }

    #[test]
    fn agrees_needs_every_binary_fixed_to_the_same_value() {
        // Region: binaries 3 and 200 decided, 3 = 1 and 200 = 0.
        let (region, own) = (bits(&[3, 200]), bits(&[3]));
        assert!(region.agrees(&own, &bits(&[3, 7, 200]), &bits(&[3, 7])));
        // 200 not fixed at the other node.
        assert!(!region.agrees(&own, &bits(&[3, 7]), &bits(&[3, 7])));
        // 200 fixed to 1 there.
        assert!(!region.agrees(&own, &bits(&[3, 200]), &bits(&[3, 200])));
        // Nothing decided: any node agrees.
        assert!(Bits::ZERO.agrees(&Bits::ZERO, &Bits::ZERO, &Bits::ZERO));
    }
}
