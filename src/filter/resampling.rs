//! Weight normalisation, effective sample size and low-variance resampling
//! (Grisetti et al. 2007, sec. IV-B, eq. (20) for Neff; Thrun, Burgard, Fox 2005,
//! table 4.4 for the low-variance sampler).

/// Normalised weights from accumulated log-weights, with GMapping's smoothing: the
/// log-weights are scaled by `1 / (ogain · N)` before exponentiation so that the filter
/// degenerates more slowly (GMapping `ParticleFilter::normalize`, `obsSigmaGain`).
pub fn normalized_weights(log_weights: &[f64], ogain: f64) -> Vec<f64> {
    let n = log_weights.len();
    if n == 0 {
        return Vec::new();
    }
    let gain = 1.0 / (ogain * n as f64);
    let lmax = log_weights
        .iter()
        .cloned()
        .fold(f64::NEG_INFINITY, f64::max);
    let mut w: Vec<f64> = log_weights
        .iter()
        .map(|&l| (gain * (l - lmax)).exp())
        .collect();
    let sum: f64 = w.iter().sum();
    if !(sum.is_finite() && sum > 0.0) {
        return vec![1.0 / n as f64; n];
    }
    for x in &mut w {
        *x /= sum;
    }
    w
}

/// Effective sample size `1 / Σ w²` of normalised weights.
pub fn neff(weights: &[f64]) -> f64 {
    let s: f64 = weights.iter().map(|w| w * w).sum();
    if s > 0.0 {
        1.0 / s
    } else {
        0.0
    }
}

/// Low-variance (systematic) resampling: `N` indices drawn with one random offset
/// `u0 ∈ [0, 1)`, particle `i` chosen `⌊N·w_i⌋` or `⌈N·w_i⌉` times. Indices are returned
/// in ascending order.
pub fn low_variance_resample(weights: &[f64], u0: f64) -> Vec<usize> {
    let n = weights.len();
    let mut out = Vec::with_capacity(n);
    if n == 0 {
        return out;
    }
    let step = 1.0 / n as f64;
    let mut u = u0.clamp(0.0, 1.0 - f64::EPSILON) * step;
    let mut c = weights[0];
    let mut i = 0;
    for _ in 0..n {
        while u > c && i + 1 < n {
            i += 1;
            c += weights[i];
        }
        out.push(i);
        u += step;
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn neff_of_uniform_weights_is_n_and_of_degenerate_weights_is_one() {
        assert!((neff(&[0.25; 4]) - 4.0).abs() < 1e-12);
        assert!((neff(&[0.0, 1.0, 0.0]) - 1.0).abs() < 1e-12);
    }

    #[test]
    fn low_variance_sampler_keeps_the_expected_counts() {
        let w = [0.1, 0.4, 0.05, 0.45];
        for u0 in [0.0, 0.1, 0.37, 0.5, 0.99] {
            let idx = low_variance_resample(&w, u0);
            assert_eq!(idx.len(), 4);
            let mut counts = [0usize; 4];
            for i in idx {
                counts[i] += 1;
            }
            for k in 0..4 {
                let e = w[k] * 4.0;
                assert!(
                    counts[k] as f64 >= e.floor() && counts[k] as f64 <= e.ceil(),
                    "u0 {u0}: particle {k} drawn {} times, expected {e}",
                    counts[k]
                );
            }
        }
        let idx = low_variance_resample(&[0.0, 0.0, 1.0], 0.5);
        assert_eq!(idx, vec![2, 2, 2]);
    }

    #[test]
    fn smoothing_flattens_the_weights() {
        let l = [0.0, -30.0, -60.0];
        let sharp = normalized_weights(&l, 1.0 / 3.0);
        let smooth = normalized_weights(&l, 3.0);
        assert!(neff(&smooth) > neff(&sharp));
        assert!((smooth.iter().sum::<f64>() - 1.0).abs() < 1e-12);
        assert_eq!(normalized_weights(&[f64::NAN, 1.0], 3.0), vec![0.5, 0.5]);
    }
}
