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
        let mut beams = Vec::with_capacity(scan.ranges.len());
        let mut hits = Vec::with_capacity(scan.ranges.len());
        let mut hit_count = 0usize;
        for (i, &r) in scan.ranges.iter().enumerate() {
            if !scan.is_return(r) {
                continue;
            }
            let hit = r <= max_usable_range_m;
            let range = if hit { r } else { max_usable_range_m };
            let p = scan.endpoint_robot_frame(i, range);
            beams.push((p, hit));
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
