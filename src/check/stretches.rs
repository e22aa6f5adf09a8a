//! Stretches that disagree: runs of consecutive scans whose agreement with the map drops
//! well below the run's own typical level.
//!
//! The typical level comes from the run itself, with robust statistics:
//! - every scan's agreement is smoothed by the running median over `window_scans` scans
//!   around it, so a few odd scans do not make a stretch;
//! - `level` = the median of the smoothed agreements over the run (robust to up to half
//!   the run being broken);
//! - a scan is low when its smoothed agreement is below `(1 - relative_drop) × level`:
//!   with the default 0.5, fewer than half as many of its beams agree as typically do;
//! - low scans at most `merge_gap_scans` apart form one stretch; stretches of fewer than
//!   `min_scans` low scans are dropped.
//!
//! Why a share of the median and not a number of MADs below it (Hampel's rule): a good
//! run's agreement is heavy-tailed for innocent reasons (people, glass, clutter), and a
//! broken run's MAD absorbs its breaks. Measured (README, "Map check"): Intel with the
//! defaults has a robust spread (1.4826 × MAD) of 0.014 around a level of 0.98 and
//! innocent dips to 0.80, 13 spreads below; FR079 with one particle and no refinement has
//! a spread of 0.27 around 0.71, so that its scans with no agreeing beam lie only 2.6
//! spreads below. Its breaks lie below half the level, and no innocent dip of the good
//! runs does.

use super::agreement::BeamCounts;
use super::CheckConfig;
use crate::geometry::Pose2;
use serde::{Deserialize, Serialize};

/// A stretch of scans that disagrees with the map.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Stretch {
    /// First scan (index into the checked scans, i.e. the trajectory's rows).
    pub first_scan: usize,
    /// Last scan, inclusive.
    pub last_scan: usize,
    /// Timestamp of the first scan, seconds.
    pub start_s: f64,
    /// Timestamp of the last scan, seconds.
    pub end_s: f64,
    /// Share of the stretch's beams that agree with the map.
    pub agreement: f64,
    /// Position of the stretch's worst scan (lowest smoothed agreement), metres.
    pub worst_x_m: f64,
    /// Same, y.
    pub worst_y_m: f64,
}

/// The run's typical agreement and how far below it a scan counts as low.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct Baseline {
    /// Median of the pooled per-scan agreements.
    pub level: f64,
    /// Robust spread (1.4826 × MAD, at least the binomial floor).
    pub spread: f64,
    /// Pooled agreements below this are low.
    pub threshold: f64,
}

/// Each scan's agreement, smoothed by the median over `window` scans centred on it (odd
/// single scans, up to half the window, do not move it).
pub fn smoothed_agreement(counts: &[BeamCounts], window: usize) -> Vec<f64> {
    let half = window / 2;
    let raw: Vec<f64> = counts.iter().map(BeamCounts::agreement).collect();
    let mut buf = Vec::with_capacity(window + 1);
    (0..raw.len())
        .map(|i| {
            let lo = i.saturating_sub(half);
            let hi = (i + half + 1).min(raw.len());
            buf.clear();
            buf.extend_from_slice(&raw[lo..hi]);
            median(&mut buf)
        })
        .collect()
}

fn median(v: &mut [f64]) -> f64 {
    if v.is_empty() {
        return 1.0;
    }
    v.sort_by(f64::total_cmp);
    let n = v.len();
    if n % 2 == 1 {
        v[n / 2]
    } else {
        0.5 * (v[n / 2 - 1] + v[n / 2])
    }
}

/// The run's baseline from the smoothed agreements.
pub fn baseline(smoothed: &[f64], cfg: &CheckConfig) -> Baseline {
    let mut v = smoothed.to_vec();
    let level = median(&mut v);
    let mut dev: Vec<f64> = smoothed.iter().map(|p| (p - level).abs()).collect();
    let spread = 1.4826 * median(&mut dev);
    Baseline {
        level,
        spread,
        threshold: (1.0 - cfg.relative_drop) * level,
    }
}

/// Finds the stretches of `counts` (one per scan, with its timestamp and pose) that lie
/// below the baseline.
pub fn find_stretches(
    counts: &[BeamCounts],
    timestamps_s: &[f64],
    poses: &[Pose2],
    cfg: &CheckConfig,
) -> (Baseline, Vec<f64>, Vec<Stretch>) {
    let pooled = smoothed_agreement(counts, cfg.window_scans);
    let base = baseline(&pooled, cfg);
    let low: Vec<usize> = (0..pooled.len())
        .filter(|&i| pooled[i] < base.threshold)
        .collect();
    let mut stretches = Vec::new();
    let mut group: Vec<usize> = Vec::new();
    let mut flush = |group: &mut Vec<usize>| {
        if group.len() >= cfg.min_scans.max(1) {
            let (first, last) = (group[0], group[group.len() - 1]);
            let worst = group
                .iter()
                .copied()
                .min_by(|&a, &b| pooled[a].total_cmp(&pooled[b]))
                .unwrap_or(first);
            let sum = counts[first..=last]
                .iter()
                .fold(BeamCounts::default(), |s, &c| s + c);
            stretches.push(Stretch {
                first_scan: first,
                last_scan: last,
                start_s: timestamps_s[first],
                end_s: timestamps_s[last],
                agreement: sum.agreement(),
                worst_x_m: poses[worst].x,
                worst_y_m: poses[worst].y,
            });
        }
        group.clear();
    };
    for &i in &low {
        if let Some(&prev) = group.last() {
            if i - prev > cfg.merge_gap_scans + 1 {
                flush(&mut group);
            }
        }
        group.push(i);
    }
    flush(&mut group);
    (base, pooled, stretches)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn counts(agreeing: u64) -> BeamCounts {
        BeamCounts {
            beams: 100,
            hits: 100,
            endpoints_on_wall: agreeing,
            through_wall: 0,
            agreeing,
        }
    }

    /// A noisy run around `base` % agreement with a dip to `dip` % over scans 400..460.
    fn run_with_dip(base: u64, dip: u64) -> Vec<BeamCounts> {
        (0..1000u64)
            .map(|i| {
                let noise = (i.wrapping_mul(2654435761) >> 13) % 5; // 0..4, deterministic
                if (400..460).contains(&i) {
                    counts(dip + noise)
                } else {
                    counts(base - 2 + noise)
                }
            })
            .collect()
    }

    fn stretches_of(c: &[BeamCounts]) -> Vec<Stretch> {
        let t: Vec<f64> = (0..c.len()).map(|i| i as f64 * 0.5).collect();
        let poses: Vec<Pose2> = (0..c.len())
            .map(|i| Pose2::new(i as f64, 0.0, 0.0))
            .collect();
        find_stretches(c, &t, &poses, &CheckConfig::default()).2
    }

    #[test]
    fn a_dip_below_half_the_runs_level_is_one_stretch_with_its_time_span() {
        let s = stretches_of(&run_with_dip(95, 30));
        assert_eq!(s.len(), 1, "{s:?}");
        let s = &s[0];
        assert!((395..=402).contains(&s.first_scan), "{s:?}");
        assert!((457..=464).contains(&s.last_scan), "{s:?}");
        assert!((s.start_s - s.first_scan as f64 * 0.5).abs() < 1e-9);
        assert!((400.0..460.0).contains(&s.worst_x_m), "{s:?}");
        assert!(s.agreement < 0.4, "{s:?}");
    }

    #[test]
    fn noise_and_dips_to_more_than_half_the_level_are_no_stretch() {
        assert!(stretches_of(&run_with_dip(95, 93)).is_empty());
        assert!(stretches_of(&run_with_dip(95, 60)).is_empty());
    }

    #[test]
    fn the_level_follows_the_log_not_a_constant() {
        // The same dip to 40 % is a stretch in a log whose beams agree 95 % of the time
        // and none in a cluttered one where they agree 70 % of the time.
        assert_eq!(stretches_of(&run_with_dip(95, 40)).len(), 1);
        assert!(stretches_of(&run_with_dip(70, 40)).is_empty());
        assert_eq!(stretches_of(&run_with_dip(70, 25)).len(), 1);
    }

    #[test]
    fn single_odd_scans_make_no_stretch() {
        let mut c = run_with_dip(95, 93);
        for i in [100, 300, 301, 700] {
            c[i] = counts(0);
        }
        assert!(stretches_of(&c).is_empty(), "{:?}", stretches_of(&c));
    }
}
