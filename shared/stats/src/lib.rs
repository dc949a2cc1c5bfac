//! The one quantile definition of the stack, so that a p90 in a benchmark, a report and an
//! evaluation table means the same thing. Allocation-free: callers sort (or keep sorted) their
//! samples, which lets the perception service reuse one scratch buffer.

/// The nearest-rank q-quantile (q in [0, 1], clamped) of `sorted`, ascending: the smallest
/// sample with at least a fraction q of the samples at or below it. None when empty.
pub fn nearest_rank<T: Copy>(sorted: &[T], q: f64) -> Option<T> {
    if sorted.is_empty() {
        return None;
    }
    let q = if q.is_nan() { 1.0 } else { q.clamp(0.0, 1.0) };
    let rank = ((q * sorted.len() as f64).ceil() as usize).clamp(1, sorted.len());
    Some(sorted[rank - 1])
}

/// The median of `sorted`, ascending: the middle sample, or the mean of the middle two for an
/// even count. None when empty.
pub fn median(sorted: &[f64]) -> Option<f64> {
    let n = sorted.len();
    match n {
        0 => None,
        _ if n % 2 == 1 => Some(sorted[n / 2]),
        _ => Some((sorted[n / 2 - 1] + sorted[n / 2]) / 2.0),
    }
}

/// `samples` sorted ascending by total order (NaN last), for [`median`] and [`nearest_rank`].
pub fn sorted(mut samples: Vec<f64>) -> Vec<f64> {
    samples.sort_by(f64::total_cmp);
    samples
}

/// The Wilson score interval at 95% for `successes` of `trials` (Wilson, J. Am. Stat. Assoc.
/// 22, 1927): unlike the normal approximation it stays inside [0, 1] and is not empty at 0 or
/// all successes, which at 12 trials a cell is the common case. None without trials.
pub fn wilson_95(successes: u64, trials: u64) -> Option<(f64, f64)> {
    if trials == 0 || successes > trials {
        return None;
    }
    const Z: f64 = 1.959_963_984_540_054;
    let n = trials as f64;
    let p = successes as f64 / n;
    let z2 = Z * Z;
    let denominator = 1.0 + z2 / n;
    let centre = (p + z2 / (2.0 * n)) / denominator;
    let half = Z * (p * (1.0 - p) / n + z2 / (4.0 * n * n)).sqrt() / denominator;
    Some(((centre - half).max(0.0), (centre + half).min(1.0)))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn wilson_intervals_match_the_formula_and_stay_in_range() {
        let close =
            |(a, b): (f64, f64), (x, y): (f64, f64)| (a - x).abs() < 1e-4 && (b - y).abs() < 1e-4;
        assert!(close(wilson_95(0, 12).unwrap(), (0.0, 0.2425)));
        assert!(close(wilson_95(12, 12).unwrap(), (0.7575, 1.0)));
        assert!(close(wilson_95(6, 12).unwrap(), (0.2538, 0.7462)));
        assert!(close(wilson_95(41, 60).unwrap(), (0.5577, 0.7869)));
        assert_eq!(wilson_95(0, 0), None);
        assert_eq!(wilson_95(3, 2), None);
    }

    #[test]
    fn nearest_rank_picks_a_sample() {
        let ten: Vec<u32> = (1..=10).collect();
        assert_eq!(nearest_rank(&ten, 0.9), Some(9));
        assert_eq!(nearest_rank(&ten, 0.91), Some(10));
        assert_eq!(nearest_rank(&ten, 0.0), Some(1));
        assert_eq!(nearest_rank(&ten, 1.0), Some(10));
        assert_eq!(nearest_rank(&ten, 7.0), Some(10));
        assert_eq!(nearest_rank::<u32>(&[], 0.5), None);
        assert_eq!(nearest_rank(&[301.5, 314.0, 352.0], 0.9), Some(352.0));
    }

    #[test]
    fn median_of_odd_and_even_counts() {
        assert_eq!(median(&[1.0, 2.0, 9.0]), Some(2.0));
        assert_eq!(median(&[1.0, 2.0, 3.0, 4.0]), Some(2.5));
        assert_eq!(median(&[]), None);
        assert_eq!(median(&sorted(vec![3.0, 1.0, 2.0])), Some(2.0));
    }
}
