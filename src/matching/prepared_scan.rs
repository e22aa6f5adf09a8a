//! A scan's beam endpoints, computed once per scan so that no trigonometry runs in the
//! matcher's inner loop or the ray caster.

use crate::geometry::{Point2, Pose2};
use crate::grid::WorldBeam;
use crate::log::Scan;

/// Beam endpoints of one scan in the robot frame.
#[derive(Debug, Clone, PartialEq)]
pub struct PreparedScan {
    /// Pose of the laser on the robot.
    pub laser_offset: Pose2,
    /// Every beam used for insertion: endpoint in the robot frame, and whether it is a hit.
    /// Beams with no return are left out; returns past the usable range are cut to it and
    /// only clear.
    pub beams: Vec<(Point2, bool)>,
    /// Endpoints of the hit beams in the robot frame, `f32`, for the matcher.
    pub hits: Vec<[f32; 2]>,
    /// The beams the matcher would use if every one returned: the scan's beams over
    /// `match_beam_skip + 1`, returns or not (what a match's score is out of at most).
    pub matched_beams: usize,
}

impl PreparedScan {
    /// Prepares `scan`: readings that are no return (see [`Scan::is_return`]) are dropped,
    /// readings beyond `max_usable_range_m` are cut to it (clearing only). For matching,
    /// every `match_beam_skip + 1`-th hit beam is kept.
    pub fn new(scan: &Scan, max_usable_range_m: f64, match_beam_skip: usize) -> Self {
        Self::thinned(scan, max_usable_range_m, match_beam_skip, 0.0)
    }

    /// [`new`](Self::new), with the beams for insertion thinned to `insert_spacing_m`: a
    /// return is inserted only if, at the shorter of its range and the last inserted
    /// return's, it lies at least that far round the arc from that one (beam angle apart
    /// times range). The matcher's endpoints (`hits`) are all kept. 0 inserts every beam.
    ///
    /// Why: a laser whose neighbouring beams lie much closer than a cell at their range
    /// (0.17° apart, 1,081 beams: 5 cm at 17 m) sends, at a grazing wall, ray after ray
    /// through the cells around its neighbours' endpoints; the maps then come out 0.07 %
    /// long on the 1 km loop, where the same scans inserted one beam in six map it to
    /// millimetres (README, "Known limitation: lasers with many beams per degree").
    pub fn thinned(
        scan: &Scan,
        max_usable_range_m: f64,
        match_beam_skip: usize,
        insert_spacing_m: f64,
    ) -> Self {
        let mut last_inserted: Option<(f64, f64)> = None;
        let mut beams = Vec::with_capacity(scan.ranges.len());
        let mut hits = Vec::with_capacity(scan.ranges.len());
        let mut hit_count = 0usize;
        for (i, r) in scan.ranges.iter().enumerate() {
            if !scan.is_return(r) {
                continue;
            }
            let hit = r <= max_usable_range_m;
            let range = if hit { r } else { max_usable_range_m };
            let p = scan.endpoint_robot_frame(i, range);
            if hit && insert_spacing_m > 0.0 {
                let angle = scan.geometry.beam_angle(i);
                let apart = last_inserted.is_none_or(|(a, r): (f64, f64)| {
                    (angle - a).abs() * r.min(range) >= insert_spacing_m
                });
                if apart {
                    beams.push((p, hit));
                    last_inserted = Some((angle, range));
                }
            } else {
                beams.push((p, hit));
            }
            if hit {
                if hit_count.is_multiple_of(match_beam_skip + 1) {
                    hits.push([p.x as f32, p.y as f32]);
                }
                hit_count += 1;
            }
        }
        PreparedScan {
            laser_offset: scan.laser_offset,
            beams,
            hits,
            matched_beams: scan.ranges.len().div_ceil(match_beam_skip + 1),
        }
    }

    /// The laser's position and the beams in world coordinates for a robot at `pose`.
    pub fn world_beams(&self, pose: Pose2, out: &mut Vec<WorldBeam>) -> Point2 {
        out.clear();
        let to_world = pose.point_transform();
        out.extend(self.beams.iter().map(|&(p, hit)| WorldBeam {
            end: to_world(p),
            hit,
        }));
        pose.compose(self.laser_offset).translation()
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LaserGeometry;

    /// A scan of `n` beams over 180° whose ranges come from `range(i)`.
    fn scan(n: usize, range: impl Fn(usize) -> f64) -> Scan {
        let mut s = Scan::test_flaser((0..n).map(range).collect(), Pose2::IDENTITY, 0.0);
        s.geometry = LaserGeometry {
            start_angle_rad: -std::f64::consts::FRAC_PI_2,
            angle_increment_rad: std::f64::consts::PI / (n - 1) as f64,
            max_range_m: 81.83,
        };
        s
    }

    #[test]
    fn thinning_inserts_returns_a_spacing_apart_round_the_arc_and_keeps_every_endpoint_for_matching(
    ) {
        // 1,081 beams over 180° (0.17° apart: 0.3 cm at 1 m, 1.5 cm at 5 m), ranges from 1
        // to 5 m and back.
        let dense = scan(1081, |i| 1.0 + 4.0 * (i as f64 / 1080.0 * 3.0).sin().abs());
        let spacing = 0.05;
        let all = PreparedScan::new(&dense, 80.0, 0);
        let thin = PreparedScan::thinned(&dense, 80.0, 0, spacing);
        assert_eq!(thin.hits, all.hits, "the matcher keeps every endpoint");
        assert_eq!(all.beams.len(), 1081);
        assert!(
            thin.beams.len() < all.beams.len() / 3,
            "{} of {} beams inserted",
            thin.beams.len(),
            all.beams.len()
        );
        // Each inserted return is a spacing from the one before it, at the shorter range.
        let polar = |p: Point2| (p.y.atan2(p.x), p.x.hypot(p.y));
        for w in thin.beams.windows(2) {
            let ((a0, r0), (a1, r1)) = (polar(w[0].0), polar(w[1].0));
            assert!((a1 - a0).abs() * r0.min(r1) >= spacing - 1e-9, "{w:?}");
        }
        // None is left out that lies that far from the last one inserted.
        let inserted: Vec<Point2> = thin.beams.iter().map(|b| b.0).collect();
        let mut last = polar(inserted[0]);
        for b in &all.beams {
            let (a, r) = polar(b.0);
            if (a - last.0).abs() * r.min(last.1) >= spacing {
                assert!(inserted.contains(&b.0), "{b:?} was left out");
            }
            if inserted.contains(&b.0) {
                last = (a, r);
            }
        }
    }

    #[test]
    fn thinning_leaves_a_one_degree_laser_beyond_three_metres_and_cleared_beams_as_they_are() {
        // 1° apart, 3 m and more: 5.2 cm round the arc, over one 5 cm cell.
        let sparse = scan(181, |i| 3.0 + (i % 7) as f64);
        assert_eq!(
            PreparedScan::thinned(&sparse, 80.0, 0, 0.05),
            PreparedScan::new(&sparse, 80.0, 0)
        );
        // Returns beyond the usable range only clear; they are all inserted.
        let far = scan(1081, |_| 40.0);
        let cleared = PreparedScan::thinned(&far, 30.0, 0, 0.05);
        assert_eq!(cleared.beams.len(), 1081);
        assert!(cleared.beams.iter().all(|b| !b.1));
    }
}
