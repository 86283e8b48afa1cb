//! Scalar truncated least squares by adaptive voting (SPEC §5 step 6): the estimator behind
//! both the scale and the translation of TEASER.
//!
//! Given measurements `x_k` with ranges `r_k`, every interval `[x_k − r_k, x_k + r_k]`
//! contributes an *enter* and a *leave* event. Sweeping the events in ascending order keeps
//! the consensus set `C` of open intervals and running sums; after each event the candidate
//! is the weighted mean `x̂ = Σ_C w x / Σ_C w` (`w = 1/r²`) with the cost
//! `Σ_C (x − x̂)² + Σ_{k∉C} r_k`, as TEASER++ computes it (squared residuals against
//! unsquared ranges, reproduced as is). The estimate is the candidate of lowest cost (the
//! earliest among equals); the inliers are the `k` with `|x_k − x̂| ≤ r_k`.
//!
//! Departures from TEASER++: events at the same position are ordered enters first, then by
//! index (TEASER++ leaves the order of equal keys to `std::sort`); an empty consensus set is
//! no candidate (TEASER++ computes 0/0 there); the sums run on values shifted by their mean,
//! which changes nothing mathematically and keeps the cost's cancellation small when the
//! values are far from zero.

use rayon::prelude::*;

/// What [`scalar_tls`] found.
#[derive(Debug, Clone, PartialEq)]
pub struct ScalarTls {
    /// The estimate `x̂`.
    pub estimate: f64,
    /// `inliers[k]`: whether `|x_k − x̂| ≤ r_k`.
    pub inliers: Vec<bool>,
}

/// Measurements above which the events are sorted in parallel.
const PARALLEL_SORT: usize = 1 << 16;

/// The scalar TLS estimate of `values` with per-value `ranges` (same length, ranges positive
/// and finite, values finite); `None` for no values.
pub fn scalar_tls(values: &[f64], ranges: &[f64]) -> Option<ScalarTls> {
    let n = values.len().min(ranges.len());
    if n == 0 {
        return None;
    }
    let shift = values[..n].iter().sum::<f64>() / n as f64;
    // (position, tag): tag 2k enters k, 2k + 1 leaves k, so equal positions sort enters
    // first and by index.
    let mut events: Vec<(f64, u64)> = Vec::with_capacity(2 * n);
    for k in 0..n {
        let x = values[k] - shift;
        events.push((x - ranges[k], 2 * k as u64));
        events.push((x + ranges[k], 2 * k as u64 + 1));
    }
    let by_key = |a: &(f64, u64), b: &(f64, u64)| a.0.total_cmp(&b.0).then(a.1.cmp(&b.1));
    if events.len() > PARALLEL_SORT {
        events.par_sort_unstable_by(by_key);
    } else {
        events.sort_unstable_by(by_key);
    }

    let mut outside_ranges: f64 = ranges[..n].iter().sum();
    let (mut count, mut sum_w, mut sum_wx, mut sum_x, mut sum_x2) = (0i64, 0.0, 0.0, 0.0, 0.0);
    let mut best: Option<(f64, f64)> = None;
    for &(_, tag) in &events {
        let k = (tag / 2) as usize;
        let sign = if tag % 2 == 0 { 1.0 } else { -1.0 };
        let x = values[k] - shift;
        let w = 1.0 / (ranges[k] * ranges[k]);
        count += if tag % 2 == 0 { 1 } else { -1 };
        sum_w += sign * w;
        sum_wx += sign * w * x;
        sum_x += sign * x;
        sum_x2 += sign * x * x;
        outside_ranges -= sign * ranges[k];
        if count <= 0 {
            continue;
        }
        let estimate = sum_wx / sum_w;
        let residual = count as f64 * estimate * estimate + sum_x2 - 2.0 * sum_x * estimate;
        let cost = residual + outside_ranges;
        if best.is_none_or(|(c, _)| cost < c) {
            best = Some((cost, estimate));
        }
    }
    let (_, estimate) = best?;
    let inliers = (0..n).map(|k| (values[k] - shift - estimate).abs() <= ranges[k]).collect();
    Some(ScalarTls { estimate: estimate + shift, inliers })
}

#[cfg(test)]
mod tests {
    use super::*;

    /// TEASER++'s older "tiled" formulation (SPEC §5 step 6): the same cost evaluated at the
    /// midpoints between consecutive sorted boundaries.
    fn tiled(values: &[f64], ranges: &[f64]) -> f64 {
        let mut bounds: Vec<f64> =
            values.iter().zip(ranges).flat_map(|(x, r)| [x - r, x + r]).collect();
        bounds.sort_by(f64::total_cmp);
        let mut best = (f64::INFINITY, 0.0);
        for w in bounds.windows(2) {
            let mid = 0.5 * (w[0] + w[1]);
            let inside: Vec<usize> =
                (0..values.len()).filter(|&k| (values[k] - mid).abs() <= ranges[k]).collect();
            if inside.is_empty() {
                continue;
            }
            let sum_w: f64 = inside.iter().map(|&k| 1.0 / (ranges[k] * ranges[k])).sum();
            let est =
                inside.iter().map(|&k| values[k] / (ranges[k] * ranges[k])).sum::<f64>() / sum_w;
            let cost: f64 = inside.iter().map(|&k| (values[k] - est).powi(2)).sum::<f64>()
                + (0..values.len()).filter(|k| !inside.contains(k)).map(|k| ranges[k]).sum::<f64>();
            if cost < best.0 {
                best = (cost, est);
            }
        }
        best.1
    }

    #[test]
    fn votes_for_the_largest_consistent_group() {
        let values = [1.0, 1.02, 0.98, 1.01, 5.0, -3.0, 7.5];
        let ranges = [0.1; 7];
        let tls = scalar_tls(&values, &ranges).unwrap();
        assert!((tls.estimate - 1.0025).abs() < 1e-12, "{}", tls.estimate);
        assert_eq!(tls.inliers, [true, true, true, true, false, false, false]);
        assert!((tls.estimate - tiled(&values, &ranges)).abs() < 1e-12);
    }

    #[test]
    fn agrees_with_the_tiled_version_and_survives_large_offsets() {
        let values: Vec<f64> = (0..40).map(|k| ((k * 37) % 23) as f64 * 0.05).collect();
        let ranges: Vec<f64> = (0..40).map(|k| 0.05 + 0.01 * (k % 5) as f64).collect();
        let fast = scalar_tls(&values, &ranges).unwrap();
        assert!((fast.estimate - tiled(&values, &ranges)).abs() < 1e-9);
        let far: Vec<f64> = values.iter().map(|v| v + 1e6).collect();
        let moved = scalar_tls(&far, &ranges).unwrap();
        assert!((moved.estimate - 1e6 - fast.estimate).abs() < 1e-6);
        assert_eq!(moved.inliers, fast.inliers);
        assert!(scalar_tls(&[], &[]).is_none());
        assert_eq!(scalar_tls(&[3.0], &[0.1]).unwrap().estimate, 3.0);
    }
}
