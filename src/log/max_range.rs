//! Finding a log's "no return" value. Old-format CARMEN lines do not say what the laser
//! writes when a beam returns nothing; Intel writes 81.83 m, ACES 50.00 m. A reading of
//! exactly the log's largest value that occurs many times is that marker, not a wall.

use super::record::Scan;

/// What [`detect_no_return_range`] found.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct NoReturnMarker {
    /// The marker value, metres.
    pub range_m: f64,
    /// How many readings carry it.
    pub readings: u64,
    /// Share of all readings that carry it.
    pub share: f64,
}

/// The largest reading of the log, if it repeats often enough (at least 50 times and
/// 0.05 % of all readings) to be a "no return" marker rather than a measurement. Only
/// finite positive readings count.
pub fn detect_no_return_range(scans: &[Scan]) -> Option<NoReturnMarker> {
    let mut max = f64::NEG_INFINITY;
    let mut count = 0u64;
    let mut total = 0u64;
    for s in scans {
        for &r in &s.ranges {
            if !(r.is_finite() && r > 0.0) {
                continue;
            }
            total += 1;
            if r > max {
                max = r;
                count = 1;
            } else if r == max {
                count += 1;
            }
        }
    }
    if total == 0 {
        return None;
    }
    let share = count as f64 / total as f64;
    (count >= 50 && share >= 5.0e-4).then_some(NoReturnMarker {
        range_m: max,
        readings: count,
        share,
    })
}

/// Sets every scan's maximum range to `range_m`: readings at or beyond it become "no
/// return".
pub fn set_max_range(scans: &mut [Scan], range_m: f64) {
    for s in scans {
        s.geometry.max_range_m = range_m;
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::Pose2;

    fn scan(ranges: Vec<f64>) -> Scan {
        Scan::test_flaser(ranges, Pose2::IDENTITY, 0.0)
    }

    #[test]
    fn a_repeated_largest_reading_is_the_no_return_marker() {
        let mut scans: Vec<Scan> = (0..100)
            .map(|i| scan(vec![1.0 + i as f64 * 0.01, 50.0, 3.0]))
            .collect();
        let m = detect_no_return_range(&scans).unwrap();
        assert_eq!(m.range_m, 50.0);
        assert_eq!(m.readings, 100);
        set_max_range(&mut scans, m.range_m);
        assert!(!scans[0].is_return(50.0));
        assert!(scans[0].is_return(49.9));
    }

    #[test]
    fn a_log_without_a_repeated_maximum_has_no_marker() {
        let scans: Vec<Scan> = (0..100)
            .map(|i| scan(vec![1.0 + i as f64 * 0.01, 0.5, f64::NAN]))
            .collect();
        assert_eq!(detect_no_return_range(&scans), None);
        assert_eq!(detect_no_return_range(&[]), None);
    }
}
