//! Endpoints on surfaces the robot's motion has just revealed, left out of the hill climb.
//!
//! A likelihood field is high next to the occupied cells the map has seen, whatever side
//! they were seen from. An endpoint on a surface the map has never seen (it lies in
//! unknown cells) therefore scores by its distance to the mapped structure next to it,
//! and the climb moves the scan to bring it closer: a pull that says nothing about where
//! the robot is. A laser that looks where the robot drives meets such surfaces only at the
//! far end of its beams, few of them. A laser that looks against the motion (a rear laser,
//! a robot driving in reverse) meets them right beside the robot: every metre driven
//! brings the side walls next to it into view, in unknown cells a metre from the wall the
//! last processed scan mapped, and the climb pulls the scan back onto it. On the bundled
//! office with its laser turned to look backwards that pull is 9.6 mm per processed scan
//! even with exact ranges and odometry, and the map comes out 4.5-5.8 % short (README,
//! "Known limitation: a laser that sees behind").
//!
//! The surfaces revealed by the motion are those a laser at the last processed position,
//! facing as it faces now, would not have had in its field of view. Whether an endpoint
//! lies there depends on its bearing only, not on its range noise (a test of unknown cells
//! would keep the noisy endpoints that fall short of a surface and drop the long ones, and
//! pull the scan towards the surface). The test is made only where the step since the
//! last processed scan carries the laser back from where it looks by at least half the
//! processing distance (`linear_update_m`): a scan processed for a turn, or a laser
//! looking where the robot drives, keeps every endpoint.
//!
//! By default ([`LeaveOutRevealed::RearLaser`]) the rule is made for lasers that look
//! backwards on the robot only. With a forward laser it would act where the robot backs up:
//! on FR079 (which does, for a few metres at a time) the relations median over seeds 0-4
//! went from 0.0365 to 0.0376 m (the filter alone's from 0.0362 to 0.0381 m), and
//! `maps/plain_corridor_loop` seed 1 from 0.046 to 0.056 m. `always` makes it for every
//! laser.

use crate::geometry::{Point2, Pose2};
use crate::log::Scan;
use serde::{Deserialize, Serialize};

/// When the endpoints the motion revealed are left out of the climb.
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "kebab-case")]
pub enum LeaveOutRevealed {
    /// Never: every climb uses every endpoint.
    Off,
    /// For a laser that looks backwards on the robot (its mount's heading plus the middle
    /// of its beams' span more than 90° from the robot's heading), while the robot drives
    /// forwards. Logs of lasers that look ahead are mapped as
    /// without the rule.
    RearLaser,
    /// Whenever the laser is carried back from where it looks, a forward laser on a robot
    /// driving in reverse included.
    Always,
}

impl LeaveOutRevealed {
    /// Whether the rule applies to the laser that took `scan`.
    pub fn applies_to(self, scan: &Scan) -> bool {
        match self {
            LeaveOutRevealed::Off => false,
            LeaveOutRevealed::RearLaser => {
                looking_direction(scan.laser_offset, beam_span(scan)).cos() < 0.0
            }
            LeaveOutRevealed::Always => true,
        }
    }
}

/// The beams' span in the laser frame, `(lo, hi)` with `lo <= hi` (radians, as the log
/// gives them: a span may start anywhere, not only within ±180°).
fn beam_span(scan: &Scan) -> (f64, f64) {
    let g = &scan.geometry;
    let first = g.start_angle_rad;
    let end = g.beam_angle(scan.ranges.len().saturating_sub(1));
    (first.min(end), first.max(end))
}

/// Where a laser mounted at `offset` with beams over `(lo, hi)` ([`beam_span`]) looks in the
/// robot frame: the mount's heading plus the middle of the span. A laser mounted facing
/// forwards whose beams run from 90° to 270° looks backwards as much as one mounted turned
/// by 180° with beams from −90° to 90°.
fn looking_direction(offset: Pose2, (lo, hi): (f64, f64)) -> f64 {
    offset.theta + 0.5 * (lo + hi)
}

/// Whether `bearing` (radians, any turn) lies in the span `lo..=hi`, taken round the
/// circle from `lo`.
fn within_span(bearing: f64, (lo, hi): (f64, f64)) -> bool {
    const EPS: f64 = 1e-9;
    let from_lo = (bearing - lo).rem_euclid(std::f64::consts::TAU);
    from_lo <= hi - lo + EPS || from_lo >= std::f64::consts::TAU - EPS
}

/// The endpoints `hits` (robot frame) of `scan`, taken at `pose`, that its laser at the
/// last processed position (`last`), turned as it is now, would also have had in its field
/// of view; `None` (keep them all) unless the step from `last` to `pose` carries the laser
/// back from its looking direction by at least `min_back_m`. A field of view of a full
/// turn keeps every endpoint.
pub fn seen_from_last_position(
    hits: &[[f32; 2]],
    scan: &Scan,
    last: Pose2,
    pose: Pose2,
    min_back_m: f64,
) -> Option<Vec<[f32; 2]>> {
    let (geometry, offset, beams) = (&scan.geometry, scan.laser_offset, scan.ranges.len());
    if beams == 0 {
        return None;
    }
    let span = beam_span(scan);
    let d = last.between(pose);
    // The laser's looking direction now, in the frame of the last processed pose.
    let (s, c) = (d.theta + looking_direction(offset, span)).sin_cos();
    if d.x * c + d.y * s > -min_back_m {
        return None;
    }
    if span.1 - span.0 + geometry.angle_increment_rad.abs() >= std::f64::consts::TAU - 1e-9 {
        return None;
    }
    // From the robot frame at `pose` into the frame of that laser at the last position.
    let there = Pose2::new(last.x, last.y, pose.theta).compose(offset);
    let to_there = there.inverse().compose(pose);
    Some(
        hits.iter()
            .copied()
            .filter(|&[x, y]| {
                let q = to_there.transform_point(Point2::new(x as f64, y as f64));
                within_span(q.y.atan2(q.x), span)
            })
            .collect(),
    )
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::log::LaserGeometry;
    use std::f64::consts::PI;

    /// A scan of 181 beams over 180° from a laser mounted at `offset`.
    fn half_turn(offset: Pose2) -> Scan {
        Scan {
            laser_offset: offset,
            ..Scan::test_flaser(vec![2.0; 181], Pose2::IDENTITY, 0.0)
        }
    }

    /// Endpoints 2 m from the laser every 10°, robot frame, for a laser on the origin
    /// turned by `theta`.
    fn ring(theta: f64) -> Vec<[f32; 2]> {
        (-9..=9)
            .map(|k| {
                let a = theta + (k as f64 * 10.0).to_radians();
                [(2.0 * a.cos()) as f32, (2.0 * a.sin()) as f32]
            })
            .collect()
    }

    #[test]
    fn a_laser_looking_back_while_the_robot_drives_on_loses_the_endpoints_beside_it() {
        // The laser looks backwards; the robot drove 1 m forwards since the last processed
        // scan. The endpoints at ±90° (beside the robot, now 1 m ahead of where the laser
        // was) were behind that laser's field of view; those further back were in it.
        let scan = half_turn(Pose2::new(0.0, 0.0, PI));
        let hits = ring(PI);
        let last = Pose2::new(0.0, 0.0, 0.0);
        let pose = Pose2::new(1.0, 0.0, 0.0);
        let kept = seen_from_last_position(&hits, &scan, last, pose, 0.5).unwrap();
        // Those within 60° of straight back (2 m · cos 60° = the 1 m driven), 11 to 13
        // with the two on the line.
        assert!((11..=13).contains(&kept.len()), "{}", kept.len());
        for [x, _] in &kept {
            // In the robot frame, the kept endpoints lie behind the last position's line.
            assert!((*x as f64) < -1.0 + 1e-6, "{x}");
        }
        for h in &hits {
            if !kept.contains(h) {
                assert!((h[0] as f64) > -1.0, "{h:?}");
            }
        }
    }

    #[test]
    fn a_laser_looking_back_by_its_beam_angles_is_a_rear_laser_too() {
        // Mounted facing forwards, its beams from 90° to 270°: it looks backwards as the
        // laser turned by 180° does, and its span lies past +180° in its own frame.
        let scan = Scan {
            geometry: LaserGeometry {
                start_angle_rad: PI / 2.0,
                angle_increment_rad: PI / 180.0,
                max_range_m: 30.0,
            },
            ..half_turn(Pose2::IDENTITY)
        };
        assert!(LeaveOutRevealed::RearLaser.applies_to(&scan));
        assert!(!LeaveOutRevealed::RearLaser.applies_to(&half_turn(Pose2::IDENTITY)));
        assert!(LeaveOutRevealed::RearLaser.applies_to(&half_turn(Pose2::new(0.0, 0.0, PI))));
        let hits = ring(PI);
        let last = Pose2::new(0.0, 0.0, 0.0);
        let pose = Pose2::new(1.0, 0.0, 0.0);
        let kept = seen_from_last_position(&hits, &scan, last, pose, 0.5).unwrap();
        // As for the laser turned on its mount: those within 60° of straight back.
        assert!((11..=13).contains(&kept.len()), "{}", kept.len());
        assert!(kept.iter().all(|[x, _]| (*x as f64) < -1.0 + 1e-6));
        // And backing up with it, nothing is revealed beside it.
        let backed = Pose2::new(-1.0, 0.0, 0.0);
        assert!(seen_from_last_position(&hits, &scan, last, backed, 0.5).is_none());
    }

    #[test]
    fn a_bearing_lies_in_a_span_taken_round_the_circle() {
        let span = (PI / 2.0, 1.5 * PI);
        assert!(within_span(PI, span));
        assert!(within_span(-0.9 * PI, span)); // 198°, as atan2 gives it
        assert!(within_span(PI / 2.0, span));
        assert!(!within_span(0.0, span));
        assert!(!within_span(-0.4 * PI, span)); // 288°
        let front = (-PI / 2.0, PI / 2.0);
        assert!(within_span(0.0, front) && within_span(-PI / 2.0, front));
        assert!(!within_span(PI, front) && !within_span(-0.6 * PI, front));
    }

    #[test]
    fn driving_where_the_laser_looks_turning_or_a_full_turn_keep_every_endpoint() {
        let back = half_turn(Pose2::new(0.0, 0.0, PI));
        let ahead = half_turn(Pose2::IDENTITY);
        let last = Pose2::new(0.0, 0.0, 0.0);
        // A forward laser, the robot 1 m on: nothing revealed beside it.
        let pose = Pose2::new(1.0, 0.0, 0.0);
        assert!(seen_from_last_position(&ring(0.0), &ahead, last, pose, 0.5).is_none());
        // A rear laser on a scan processed for a turn (0.1 m back only).
        let turned = Pose2::new(0.1, 0.0, 0.6);
        assert!(seen_from_last_position(&ring(PI), &back, last, turned, 0.5).is_none());
        // A full turn sees everything from anywhere.
        let full = Scan {
            geometry: LaserGeometry {
                start_angle_rad: -PI,
                angle_increment_rad: std::f64::consts::TAU / 360.0,
                max_range_m: 30.0,
            },
            ranges: vec![2.0; 360].into(),
            ..back.clone()
        };
        assert!(seen_from_last_position(&ring(0.0), &full, last, pose, 0.5).is_none());
        // A forward laser on a robot backing up 1 m: the rule applies, and the endpoints
        // beside it are the ones left out.
        let backed = Pose2::new(-1.0, 0.0, 0.0);
        let kept = seen_from_last_position(&ring(0.0), &ahead, last, backed, 0.5).unwrap();
        assert!((11..=13).contains(&kept.len()), "{}", kept.len());
        assert!(kept.iter().all(|[x, _]| (*x as f64) > 1.0 - 1e-6));
    }
}
