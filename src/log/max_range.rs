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
    let mut counter = NoReturnCounter::default();
    scans.iter().for_each(|s| counter.add(s));
    counter.marker()
}

/// [`detect_no_return_range`] one scan at a time, for a log that is not held in memory.
#[derive(Debug, Clone, Copy)]
pub struct NoReturnCounter {
    max: f64,
    count: u64,
    total: u64,
    largest_max_range_m: f64,
}

impl Default for NoReturnCounter {
    fn default() -> Self {
        NoReturnCounter {
            max: f64::NEG_INFINITY,
            count: 0,
            total: 0,
            largest_max_range_m: f64::NEG_INFINITY,
        }
    }
}

impl NoReturnCounter {
    /// Counts the readings of `scan`.
    pub fn add(&mut self, scan: &Scan) {
        self.largest_max_range_m = self.largest_max_range_m.max(scan.geometry.max_range_m);
        for r in &scan.ranges {
            if !(r.is_finite() && r > 0.0) {
                continue;
            }
            self.total += 1;
            if r > self.max {
                self.max = r;
                self.count = 1;
            } else if r == self.max {
                self.count += 1;
            }
        }
    }

    /// The marker of the scans counted so far, if there is one.
    pub fn marker(&self) -> Option<NoReturnMarker> {
        if self.total == 0 {
            return None;
        }
        let share = self.count as f64 / self.total as f64;
        (self.count >= 50 && share >= 5.0e-4).then_some(NoReturnMarker {
            range_m: self.max,
            readings: self.count,
            share,
        })
    }

    /// The largest maximum range of the scans counted (their own, before any marker).
    pub fn largest_max_range_m(&self) -> f64 {
        self.largest_max_range_m
    }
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
