//! What a log holds, independent of its file format: laser scans with their geometry and
//! odometry, and parameters.

use super::ranges::Ranges;
use crate::geometry::{Point2, Pose2};
use serde::{Deserialize, Serialize};

/// Which message a scan came from (kept so a writer can reproduce it).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Serialize, Deserialize)]
pub enum ScanSource {
    /// Old-style `FLASER` (front laser) line.
    Flaser,
    /// Old-style `RLASER` (rear laser) line.
    Rlaser,
    /// `ROBOTLASER1` line (geometry and poses on the line).
    RobotLaser1,
    /// `RAWLASER1..4` line, the number given; odometry interpolated from `ODOM` lines.
    RawLaser(u8),
    /// A ROS `sensor_msgs/LaserScan` message from a bag (written to CARMEN as `ROBOTLASER1`).
    LaserScan,
}

/// Beam geometry of a laser scan.
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct LaserGeometry {
    /// Angle of the first beam in the laser frame, radians.
    pub start_angle_rad: f64,
    /// Angle between consecutive beams, radians.
    pub angle_increment_rad: f64,
    /// Largest range the sensor reports; readings at or beyond it are "no return", metres.
    pub max_range_m: f64,
}

impl LaserGeometry {
    /// Geometry of an old-style `FLASER`/`RLASER` line with `n` beams: 180/181 beams are 1°
    /// steps over 180° from -90°, 360/361 are 0.5° steps (DESIGN.md). Other counts are spread
    /// evenly over 180° from -90°.
    pub fn for_old_format(n: usize, max_range_m: f64) -> Self {
        let step_deg = match n {
            180 | 181 => 1.0,
            360 | 361 => 0.5,
            0 | 1 => 1.0,
            n => 180.0 / (n as f64 - 1.0),
        };
        LaserGeometry {
            start_angle_rad: (-90.0f64).to_radians(),
            angle_increment_rad: step_deg.to_radians(),
            max_range_m,
        }
    }

    /// Angle of beam `i` in the laser frame, radians.
    #[inline]
    pub fn beam_angle(&self, i: usize) -> f64 {
        self.start_angle_rad + self.angle_increment_rad * i as f64
    }

    /// [`beam_stride`] of this laser's beams.
    pub fn stride_for_spacing(&self, spacing_rad: f64) -> usize {
        beam_stride(self.angle_increment_rad, spacing_rad)
    }
}

/// Each of `scans` [`decimated_to`](Scan::decimated_to) `spacing_rad`, in place.
pub fn decimate_scans(scans: &mut [Scan], spacing_rad: f64) {
    for scan in scans {
        if let Some(d) = scan.decimated_to(spacing_rad) {
            *scan = d;
        }
    }
}

/// Copies of `scans` [`decimated_to`](Scan::decimated_to) `spacing_rad`, or `None` when
/// no scan loses a beam.
pub fn decimated_scans(scans: &[Scan], spacing_rad: f64) -> Option<Vec<Scan>> {
    let needed = |s: &Scan| s.geometry.stride_for_spacing(spacing_rad) > 1;
    scans.iter().any(needed).then(|| {
        scans
            .iter()
            .map(|s| s.decimated_to(spacing_rad).unwrap_or_else(|| s.clone()))
            .collect()
    })
}

/// The largest `n` such that every `n`-th of beams `increment_rad` apart lies at most
/// `spacing_rad` apart: 1 where the beams already lie that far apart (or `spacing_rad` is
/// 0), 6 for beams 1/6° apart at 1°.
pub fn beam_stride(increment_rad: f64, spacing_rad: f64) -> usize {
    let step = increment_rad.abs();
    if !(spacing_rad > 0.0 && step > 0.0) {
        return 1;
    }
    // The tolerance keeps 1,081 beams over 180° (1/6° apart, in floating point a hair
    // over) at exactly 6.
    // `as` saturates: a spacing far beyond the increment gives usize::MAX, every scan
    // then keeps its first beam only.
    ((spacing_rad / step * (1.0 + 1e-9)).floor() as usize).max(1)
}

/// One laser scan with the odometry at its time.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Scan {
    /// Ranges in metres, one per beam. Non-finite, zero, negative or `>= max_range_m` readings
    /// are "no return" (see [`Scan::is_return`]).
    pub ranges: Ranges,
    /// Beam geometry.
    pub geometry: LaserGeometry,
    /// Pose of the laser on the robot (robot frame).
    pub laser_offset: Pose2,
    /// Odometry pose of the robot at the scan time.
    pub odometry: Pose2,
    /// The ipc timestamp (third field from the end): the one the benchmark's relations use, s.
    pub timestamp_s: f64,
    /// The logger timestamp (last field), s.
    pub logger_timestamp_s: f64,
    /// Host name field.
    pub host: String,
    /// The message it came from.
    pub source: ScanSource,
    /// 1-based line number in the log it was read from (0 if not read from a file); for a
    /// scan from a bag, the 1-based index of its message on its topic.
    pub line: u64,
}

impl Scan {
    /// True when reading `r` is a real return (it marks a hit).
    #[inline]
    pub fn is_return(&self, r: f64) -> bool {
        r.is_finite() && r > 0.0 && r < self.geometry.max_range_m
    }

    /// Pose of the laser in the odometry frame.
    pub fn laser_odometry_pose(&self) -> Pose2 {
        self.odometry.compose(self.laser_offset)
    }

    /// The scan with every `stride`-th beam only, from the first: as the same laser with
    /// `stride` times its angle increment would have measured it. `stride` 0 or 1 gives
    /// the scan as it is.
    pub fn decimated(&self, stride: usize) -> Scan {
        let stride = stride.max(1);
        Scan {
            ranges: self.ranges.step_by(stride),
            geometry: LaserGeometry {
                angle_increment_rad: self.geometry.angle_increment_rad * stride as f64,
                ..self.geometry
            },
            host: self.host.clone(),
            ..*self
        }
    }

    /// The scan [`decimated`](Self::decimated) by its stride for `spacing_rad`
    /// ([`LaserGeometry::stride_for_spacing`]), or `None` when that keeps every beam.
    pub fn decimated_to(&self, spacing_rad: f64) -> Option<Scan> {
        let stride = self.geometry.stride_for_spacing(spacing_rad);
        (stride > 1).then(|| self.decimated(stride))
    }

    /// Endpoint of beam `i` at `range_m` in the robot frame.
    pub fn endpoint_robot_frame(&self, i: usize, range_m: f64) -> Point2 {
        let a = self.geometry.beam_angle(i);
        self.laser_offset
            .transform_point(Point2::new(range_m * a.cos(), range_m * a.sin()))
    }
}

#[cfg(test)]
impl Scan {
    /// A 180-beam FLASER scan (1° steps from -90°, 81.83 m for no return) for tests.
    pub(crate) fn test_flaser(ranges: Vec<f64>, odometry: Pose2, timestamp_s: f64) -> Scan {
        Scan {
            geometry: LaserGeometry::for_old_format(ranges.len(), 81.83),
            ranges: ranges.into(),
            laser_offset: Pose2::IDENTITY,
            odometry,
            timestamp_s,
            logger_timestamp_s: timestamp_s,
            host: String::new(),
            source: ScanSource::Flaser,
            line: 0,
        }
    }
}

/// A `PARAM name value` line.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
pub struct Param {
    /// Parameter name.
    pub name: String,
    /// Its value, as written.
    pub value: String,
}

/// One item of a log, in log order.
#[derive(Debug, Clone, PartialEq)]
pub enum Record {
    /// A laser scan.
    Scan(Scan),
    /// A parameter.
    Param(Param),
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_stride_keeps_the_beams_at_most_the_spacing_apart() {
        let deg = |d: f64| d.to_radians();
        // 1,081 beams over 180° as the old format spreads them: exactly 6 at 1°.
        let dense = LaserGeometry::for_old_format(1081, 81.83);
        assert_eq!(dense.stride_for_spacing(deg(1.0)), 6);
        assert_eq!(beam_stride(deg(0.25), deg(1.0)), 4);
        assert_eq!(beam_stride(deg(0.5), deg(1.0)), 2);
        assert_eq!(beam_stride(deg(1.0 / 3.0), deg(1.0)), 3);
        // A hair over: still at most the spacing.
        assert_eq!(beam_stride(deg(0.34), deg(1.0)), 2);
        // Beams already that far apart, or farther, and no spacing asked: every beam.
        assert_eq!(beam_stride(deg(1.0), deg(1.0)), 1);
        assert_eq!(beam_stride(deg(0.7), deg(1.0)), 1);
        assert_eq!(beam_stride(deg(2.0), deg(1.0)), 1);
        assert_eq!(beam_stride(deg(0.25), 0.0), 1);
        assert_eq!(beam_stride(0.0, deg(1.0)), 1);
        // A laser turning the other way counts by the size of its increment.
        assert_eq!(beam_stride(-deg(0.25), deg(1.0)), 4);
    }

    #[test]
    fn a_decimated_scan_is_the_same_laser_with_every_nth_beam() {
        let mut scan = Scan::test_flaser(
            (0..1081).map(|i| 1.0 + i as f64 * 0.001).collect(),
            Pose2::new(1.0, 2.0, 0.3),
            5.0,
        );
        scan.line = 7;
        let d = scan.decimated(6);
        assert_eq!(d.ranges.len(), 181);
        for (j, r) in d.ranges.iter().enumerate() {
            assert_eq!(r, scan.ranges.get(6 * j));
            let (a, b) = (d.geometry.beam_angle(j), scan.geometry.beam_angle(6 * j));
            assert!((a - b).abs() < 1e-12, "beam {j}: {a} against {b}");
        }
        assert_eq!(d.geometry.max_range_m, scan.geometry.max_range_m);
        assert_eq!(
            (d.odometry, d.timestamp_s, d.line, d.source),
            (scan.odometry, scan.timestamp_s, scan.line, scan.source)
        );
        assert_eq!(scan.decimated(1), scan);
        assert_eq!(scan.decimated(0), scan);
    }
}
