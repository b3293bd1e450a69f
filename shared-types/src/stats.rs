//! Statistics shared by the controller's benchmark and the bridge's run summary, written once so
//! that both report the same numbers for the same data. Nothing here allocates.

/// Nearest-rank percentile `p` (0 < p ≤ 100) of `sorted` (ascending): the smallest value with at
/// least `p` % of the values at or below it; `None` when empty. A `p` outside (0, 100] is clamped
/// to the first or the last value (a NaN `p` gives the first).
pub fn percentile<T: Copy>(sorted: &[T], p: f64) -> Option<T> {
    let n = sorted.len();
    if n == 0 {
        return None;
    }
    // The small guard keeps an exact rank (p · n / 100 integral) from rounding up.
    let rank = ((p * n as f64 / 100.0 - 1e-9).ceil().clamp(1.0, n as f64) as usize).max(1);
    Some(sorted[rank - 1])
}

#[cfg(test)]
mod tests {
    use super::percentile;

    #[test]
    fn nearest_rank_percentiles() {
        let v: Vec<u64> = (1..=10).collect();
        assert_eq!(percentile(&v, 50.0), Some(5));
        assert_eq!(percentile(&v, 90.0), Some(9));
        assert_eq!(percentile(&v, 91.0), Some(10));
        assert_eq!(percentile(&v, 99.0), Some(10));
        assert_eq!(percentile(&v, 100.0), Some(10));
        assert_eq!(percentile(&v, 1.0), Some(1));
        let w = [15, 20, 35, 40, 50];
        assert_eq!(percentile(&w, 30.0), Some(20));
        assert_eq!(percentile(&w, 40.0), Some(20));
        assert_eq!(percentile(&w, 50.0), Some(35));
        assert_eq!(percentile(&w, 100.0), Some(50));
        let h: Vec<u64> = (1..=100).collect();
        assert_eq!(percentile(&h, 99.0), Some(99));
        assert_eq!(percentile(&h, 90.0), Some(90));
        assert_eq!(percentile(&[7.5], 50.0), Some(7.5));
        assert_eq!(percentile(&[1, 2, 3], 50.0), Some(2));
        assert_eq!(percentile(&[1, 2, 3, 4], 50.0), Some(2));
        assert_eq!(percentile::<u32>(&[], 50.0), None);
    }

    #[test]
    fn out_of_range_ranks_are_clamped() {
        let v = [3, 1_000];
        assert_eq!(percentile(&v, 0.0), Some(3));
        assert_eq!(percentile(&v, -5.0), Some(3));
        assert_eq!(percentile(&v, 250.0), Some(1_000));
        assert_eq!(percentile(&v, f64::NAN), Some(3));
    }
}
