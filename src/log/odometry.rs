//! Odometry at a scan's time from timed odometry samples: the one interpolation every format
//! uses (CARMEN `RAWLASER` scans between `ODOM` lines, ROS scans between odometry messages or
//! `odom -> base` transforms).

use crate::geometry::{wrap_angle, Pose2};

/// A robot odometry pose with its time.
#[derive(Debug, Clone, Copy, PartialEq)]
pub(crate) struct OdomSample {
    /// Pose of the robot in the odometry frame.
    pub pose: Pose2,
    /// Its time, s.
    pub time_s: f64,
}

/// Odometry at `t` from the samples before and after it: linear in x, y and on the shortest
/// arc in theta when `t` lies between them, else the nearer one. The flag tells whether it
/// lay between (or on a sample).
pub(crate) fn odometry_at(
    t: f64,
    before: Option<OdomSample>,
    after: Option<OdomSample>,
) -> Option<(Pose2, bool)> {
    match (before, after) {
        (None, None) => None,
        (Some(s), None) | (None, Some(s)) => Some((s.pose, t == s.time_s)),
        (Some(a), Some(b)) => {
            if t == a.time_s {
                return Some((a.pose, true));
            }
            if t == b.time_s {
                return Some((b.pose, true));
            }
            let (lo, hi) = (a.time_s.min(b.time_s), a.time_s.max(b.time_s));
            if lo < t && t < hi {
                let f = (t - a.time_s) / (b.time_s - a.time_s);
                let (p, q) = (a.pose, b.pose);
                let pose = Pose2::new(
                    p.x + f * (q.x - p.x),
                    p.y + f * (q.y - p.y),
                    p.theta + f * wrap_angle(q.theta - p.theta),
                );
                Some((pose, true))
            } else if (t - a.time_s).abs() <= (t - b.time_s).abs() {
                Some((a.pose, false))
            } else {
                Some((b.pose, false))
            }
        }
    }
}

/// Odometry samples sorted by time, for lookups at arbitrary times.
#[derive(Debug, Clone, Default)]
pub(crate) struct OdometrySeries {
    samples: Vec<OdomSample>,
}

impl OdometrySeries {
    /// The series of `samples` in any order (sorted here, stable: equal times keep their order).
    pub fn new(mut samples: Vec<OdomSample>) -> Self {
        samples.retain(|s| s.time_s.is_finite());
        samples.sort_by(|a, b| a.time_s.total_cmp(&b.time_s));
        OdometrySeries { samples }
    }

    /// Number of samples.
    #[cfg(test)]
    pub fn len(&self) -> usize {
        self.samples.len()
    }

    /// Odometry at `t`, interpolated between the samples around it (a sample at exactly `t` is
    /// taken as it is) when they are at most `max_gap_s` apart; `None` when `t` is outside the
    /// samples or in a longer gap: such a scan has no odometry, and guessing would be worse.
    pub fn at(&self, t: f64, max_gap_s: f64) -> Option<Pose2> {
        let i = self.samples.partition_point(|s| s.time_s < t);
        let after = self.samples.get(i).copied();
        if let Some(a) = after.filter(|a| a.time_s == t) {
            return Some(a.pose);
        }
        let before = i.checked_sub(1).and_then(|j| self.samples.get(j)).copied();
        match (before, after) {
            (Some(b), Some(a)) if a.time_s - b.time_s <= max_gap_s => {
                odometry_at(t, Some(b), Some(a)).map(|(pose, _)| pose)
            }
            _ => None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    fn sample(x: f64, theta: f64, time_s: f64) -> OdomSample {
        OdomSample {
            pose: Pose2::new(x, 0.0, theta),
            time_s,
        }
    }

    #[test]
    fn series_interpolates_between_samples_on_the_shortest_arc() {
        let s = OdometrySeries::new(vec![sample(2.0, -3.0, 2.0), sample(0.0, 3.0, 1.0)]);
        let p = s.at(1.5, 1.0).unwrap();
        assert!((p.x - 1.0).abs() < 1e-12);
        // 3.0 -> -3.0 rad is 0.283 rad across pi, not 6 rad back through zero.
        assert!(
            (p.theta.abs() - std::f64::consts::PI).abs() < 1e-9,
            "{}",
            p.theta
        );
    }

    #[test]
    fn series_takes_a_sample_at_the_exact_time_as_it_is() {
        let s = OdometrySeries::new(vec![sample(0.0, 0.0, 1.0), sample(5.0, 0.1, 9.0)]);
        assert_eq!(s.at(9.0, 0.1), Some(Pose2::new(5.0, 0.0, 0.1)));
    }

    #[test]
    fn series_gives_nothing_outside_its_samples_or_across_a_long_gap() {
        let s = OdometrySeries::new(vec![sample(0.0, 0.0, 1.0), sample(1.0, 0.0, 3.0)]);
        assert_eq!(s.at(0.5, 10.0), None);
        assert_eq!(s.at(3.5, 10.0), None);
        assert_eq!(s.at(2.0, 1.0), None);
        assert!(s.at(2.0, 2.0).is_some());
    }
}
