//! Exact ray casting against the occupied cells of a world.
//!
//! A ray walks the cells it crosses in order with the incremental traversal of Amanatides &
//! Woo ("A fast voxel traversal algorithm for ray tracing", Eurographics 1987): at every step
//! it crosses whichever cell boundary (vertical or horizontal) comes first along the ray. The
//! distance reported is the distance from the ray's origin to the point where it enters the
//! first occupied cell, so a wall whose face lies on a cell boundary is measured exactly.

use crate::export::{CellState, OccupancyImage};
use crate::geometry::{Point2, Pose2};
use crate::log::LaserGeometry;
use serde::{Deserialize, Serialize};

use super::{require_positive, SimError};

/// The simulated laser scanner.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct LaserConfig {
    /// Number of beams; 180 gives Intel's 1° steps over 180° from -90°
    /// ([`LaserGeometry::for_old_format`]).
    pub n_beams: usize,
    /// The value written for "no return", metres (81.83 in the Intel log).
    pub max_range_m: f64,
    /// The sensor's real range: beyond it nothing comes back, metres (SICK LMS: ~30 m).
    pub sensor_range_m: f64,
    /// Field of view, degrees, centred on the robot's heading. Unset: the `FLASER` old
    /// format's 180°, implied by `n_beams`. Set (a Hokuyo's 240° or 270°, a 360° scanner
    /// such as a TurtleBot's), the scans are written as `ROBOTLASER1`, which carries the
    /// geometry; a full 360° spaces the beams `360° / n_beams` apart (the first and the last
    /// do not coincide), a narrower field `fov / (n_beams - 1)`.
    pub field_of_view_deg: Option<f64>,
    /// Where the laser sits on the robot: `[x, y, theta]` in the robot frame (metres,
    /// metres, radians; a laser 0.25 m ahead of the wheel axle is `[0.25, 0, 0]`). Scans
    /// with an offset are written as `ROBOTLASER1`, which carries the laser's pose and the
    /// robot's.
    pub offset: [f64; 3],
}

impl Default for LaserConfig {
    fn default() -> Self {
        LaserConfig {
            n_beams: 180,
            max_range_m: 81.83,
            sensor_range_m: 30.0,
            field_of_view_deg: None,
            offset: [0.0; 3],
        }
    }
}

impl LaserConfig {
    /// Checks every field (beam count 1..=100000, positive ranges, sensor range below the
    /// no-return value).
    pub fn validate(&self) -> Result<(), SimError> {
        if self.n_beams == 0 || self.n_beams > 100_000 {
            return Err(SimError::InvalidConfig {
                field: "laser.n_beams",
                value: self.n_beams as f64,
                reason: "must be between 1 and 100000",
            });
        }
        require_positive("laser.max_range_m", self.max_range_m)?;
        require_positive("laser.sensor_range_m", self.sensor_range_m)?;
        if self.sensor_range_m >= self.max_range_m {
            return Err(SimError::InvalidConfig {
                field: "laser.sensor_range_m",
                value: self.sensor_range_m,
                reason: "must be smaller than laser.max_range_m (the no-return value)",
            });
        }
        if let Some(&v) = self
            .offset
            .iter()
            .find(|v| !v.is_finite() || v.abs() > 100.0)
        {
            return Err(SimError::InvalidConfig {
                field: "laser.offset",
                value: v,
                reason: "must be finite and within 100 (m, m, rad)",
            });
        }
        if let Some(fov) = self.field_of_view_deg {
            if !(fov.is_finite() && fov > 0.0 && fov <= 360.0) || (fov < 360.0 && self.n_beams < 2)
            {
                return Err(SimError::InvalidConfig {
                    field: "laser.field_of_view_deg",
                    value: fov,
                    reason: "must lie in (0, 360], with at least 2 beams below 360",
                });
            }
        }
        Ok(())
    }

    /// The beam geometry of the scans: the `FLASER` old format's with `n_beams` beams, or
    /// `field_of_view_deg` centred on the heading.
    pub fn geometry(&self) -> LaserGeometry {
        match self.field_of_view_deg {
            None => LaserGeometry::for_old_format(self.n_beams, self.max_range_m),
            Some(fov) => {
                let gaps = if fov >= 360.0 {
                    self.n_beams
                } else {
                    self.n_beams - 1
                };
                LaserGeometry {
                    start_angle_rad: (-0.5 * fov).to_radians(),
                    angle_increment_rad: (fov / gaps.max(1) as f64).to_radians(),
                    max_range_m: self.max_range_m,
                }
            }
        }
    }

    /// How the scans are written: `FLASER` when the old format implies the geometry and
    /// the laser sits on the robot's origin, `ROBOTLASER1` otherwise.
    pub fn source(&self) -> crate::log::ScanSource {
        if self.field_of_view_deg.is_none() && self.offset == [0.0; 3] {
            crate::log::ScanSource::Flaser
        } else {
            crate::log::ScanSource::RobotLaser1
        }
    }

    /// The laser's pose on the robot.
    pub fn offset_pose(&self) -> Pose2 {
        let [x, y, theta] = self.offset;
        Pose2::new(x, y, theta)
    }
}

/// Casts one scan from the laser at `pose` (world frame) and returns one true range per beam,
/// in metres: the distance to the first occupied cell, or `geometry.max_range_m` when no
/// occupied cell lies within `sensor_range_m` (or the ray leaves the map).
///
/// Beam `i` points at `pose.theta + geometry.beam_angle(i)`. A laser standing inside an
/// occupied cell measures 0 on every beam.
pub fn cast_scan(
    world: &OccupancyImage,
    pose: Pose2,
    geometry: &LaserGeometry,
    n_beams: usize,
    sensor_range_m: f64,
) -> Vec<f64> {
    let origin = pose.translation();
    (0..n_beams)
        .map(|i| {
            let angle = pose.theta + geometry.beam_angle(i);
            cast_ray(world, origin, angle, sensor_range_m).unwrap_or(geometry.max_range_m)
        })
        .collect()
}

/// Distance in metres from `origin` along the direction `angle_rad` (world frame) to the
/// entry point of the first occupied cell, if one lies within `max_distance_m`.
pub fn cast_ray(
    world: &OccupancyImage,
    origin: Point2,
    angle_rad: f64,
    max_distance_m: f64,
) -> Option<f64> {
    first_cell_where(world, origin, angle_rad, max_distance_m, |s| {
        s == CellState::Occupied
    })
}

/// Walks the cells along a ray from `origin` in direction `angle_rad` and returns the distance
/// to the entry point of the first cell inside the map for which `stop` is true (0 when the
/// origin's own cell qualifies), if it lies within `max_distance_m`. Cells outside the map
/// never stop the ray. A ray starting outside the map is clipped to the map first.
pub(crate) fn first_cell_where(
    world: &OccupancyImage,
    origin: Point2,
    angle_rad: f64,
    max_distance_m: f64,
    stop: impl Fn(CellState) -> bool,
) -> Option<f64> {
    let res = world.resolution_m;
    let usable = res > 0.0
        && max_distance_m >= 0.0
        && origin.x.is_finite()
        && origin.y.is_finite()
        && angle_rad.is_finite();
    if !usable {
        return None;
    }
    let (dy, dx) = angle_rad.sin_cos();
    let (x0, y0) = (origin.x, origin.y);
    let (min_x, min_y) = (world.origin_x_m, world.origin_y_m);
    let (max_x, max_y) = (
        min_x + world.width as f64 * res,
        min_y + world.height as f64 * res,
    );
    // Clip the ray to the map box (slab method): [t_enter, t_exit].
    let mut t_enter = 0.0f64;
    let mut t_exit = max_distance_m;
    for (o, d, lo, hi) in [(x0, dx, min_x, max_x), (y0, dy, min_y, max_y)] {
        if d == 0.0 {
            if o < lo || o >= hi {
                return None;
            }
        } else {
            let (a, b) = ((lo - o) / d, (hi - o) / d);
            t_enter = t_enter.max(a.min(b));
            t_exit = t_exit.min(a.max(b));
        }
    }
    if t_enter > t_exit {
        return None;
    }
    // The starting cell: the one holding the (clipped) start point, clamped into the map
    // because a point on the far boundary rounds to one past the last cell.
    let start_x = x0 + t_enter * dx;
    let start_y = y0 + t_enter * dy;
    let last_col = world.width as i64 - 1;
    let last_row = world.height as i64 - 1;
    let mut col = (((start_x - min_x) / res).floor() as i64).clamp(0, last_col);
    let mut row = (((start_y - min_y) / res).floor() as i64).clamp(0, last_row);
    if world.get(col, row).is_some_and(&stop) {
        return Some(t_enter);
    }
    let step_col: i64 = if dx > 0.0 { 1 } else { -1 };
    let step_row: i64 = if dy > 0.0 { 1 } else { -1 };
    // Distance along the ray to the next vertical / horizontal cell boundary, computed from
    // the boundary's index each time (no accumulated rounding).
    let next_t = |index: i64, step: i64, o: f64, d: f64, lo: f64| -> f64 {
        if d == 0.0 {
            return f64::INFINITY;
        }
        let boundary = if step > 0 { index + 1 } else { index };
        (lo + boundary as f64 * res - o) / d
    };
    let mut t_col = next_t(col, step_col, x0, dx, min_x);
    let mut t_row = next_t(row, step_row, y0, dy, min_y);
    loop {
        let t = if t_col < t_row {
            col += step_col;
            let t = t_col;
            t_col = next_t(col, step_col, x0, dx, min_x);
            t
        } else {
            row += step_row;
            let t = t_row;
            t_row = next_t(row, step_row, y0, dy, min_y);
            t
        };
        if t > t_exit {
            return None;
        }
        match world.get(col, row) {
            Some(state) if stop(state) => return Some(t.max(0.0)),
            Some(_) => {}
            None => return None,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::PI;

    /// A 10 m × 10 m free world at 0.05 m with origin (0, 0) and a vertical wall filling the
    /// cells x in [6.0, 6.15).
    fn wall_world() -> OccupancyImage {
        let mut img = OccupancyImage::new(200, 200, 0.05, 0.0, 0.0, CellState::Free);
        for row in 0..200 {
            for col in 120..123 {
                img.set(col, row, CellState::Occupied);
            }
        }
        img
    }

    #[test]
    fn ray_hits_wall_face_exactly_from_several_angles() {
        let img = wall_world();
        let origin = Point2::new(2.013, 4.987);
        for deg in [-45.0f64, -30.0, -20.0, -1.0, 0.0, 7.5, 30.0, 44.0] {
            let a = deg.to_radians();
            let expected = (6.0 - origin.x) / a.cos();
            let got = cast_ray(&img, origin, a, 30.0).unwrap();
            assert!(
                (got - expected).abs() < 1e-9,
                "angle {deg}°: got {got}, expected {expected}"
            );
        }
    }

    #[test]
    fn scan_beams_measure_the_wall_at_their_own_angles() {
        let img = wall_world();
        let pose = Pose2::new(1.0, 5.0, 0.3);
        let geometry = LaserGeometry::for_old_format(180, 81.83);
        let ranges = cast_scan(&img, pose, &geometry, 180, 30.0);
        let mut checked = 0;
        for (i, &r) in ranges.iter().enumerate() {
            let a = pose.theta + geometry.beam_angle(i);
            let expected = 5.0 / a.cos();
            let hit_y = pose.y + expected * a.sin();
            // Beams that reach the wall face inside the map, away from its top and bottom.
            if a.cos() > 0.0 && hit_y > 0.1 && hit_y < 9.9 && expected < 30.0 {
                assert!((r - expected).abs() < 1e-9, "beam {i}: {r} vs {expected}");
                checked += 1;
            }
        }
        assert!(checked > 50, "only {checked} beams checked");
    }

    #[test]
    fn wall_inside_a_cell_is_measured_within_one_cell() {
        // A wall surface at x = 6.02 m is rasterised into the cell [6.0, 6.05).
        let img = wall_world();
        let origin = Point2::new(2.0, 5.0);
        for deg in [-40.0f64, 0.0, 25.0] {
            let a = deg.to_radians();
            let true_range = (6.02 - origin.x) / a.cos();
            let got = cast_ray(&img, origin, a, 30.0).unwrap();
            assert!((got - true_range).abs() <= 0.05 / a.cos(), "{deg}°: {got}");
        }
    }

    #[test]
    fn a_field_of_view_spreads_the_beams_centred_on_the_heading() {
        let full = LaserConfig {
            n_beams: 360,
            field_of_view_deg: Some(360.0),
            ..LaserConfig::default()
        };
        full.validate().unwrap();
        let g = full.geometry();
        // A full turn: 1° apart, from straight behind, the last one short of it again.
        assert!((g.beam_angle(0).to_degrees() + 180.0).abs() < 1e-9);
        assert!((g.angle_increment_rad.to_degrees() - 1.0).abs() < 1e-12);
        assert!((g.beam_angle(359).to_degrees() - 179.0).abs() < 1e-9);
        assert_eq!(full.source(), crate::log::ScanSource::RobotLaser1);
        // A Hokuyo's 270° with 1081 beams: a quarter degree apart, both ends included.
        let hokuyo = LaserConfig {
            n_beams: 1081,
            field_of_view_deg: Some(270.0),
            ..LaserConfig::default()
        };
        let g = hokuyo.geometry();
        assert!((g.beam_angle(0).to_degrees() + 135.0).abs() < 1e-9);
        assert!((g.beam_angle(1080).to_degrees() - 135.0).abs() < 1e-9);
        // Unset, the old format's geometry and line, as before.
        let old = LaserConfig::default();
        assert_eq!(old.geometry(), LaserGeometry::for_old_format(180, 81.83));
        assert_eq!(old.source(), crate::log::ScanSource::Flaser);
    }

    #[test]
    fn a_field_of_view_outside_a_full_turn_is_an_error_naming_it() {
        for (fov, beams) in [
            (0.0, 180),
            (-90.0, 180),
            (361.0, 180),
            (f64::NAN, 180),
            (180.0, 1),
        ] {
            let cfg = LaserConfig {
                n_beams: beams,
                field_of_view_deg: Some(fov),
                ..LaserConfig::default()
            };
            let err = cfg.validate().unwrap_err().to_string();
            assert!(
                err.contains("laser.field_of_view_deg"),
                "{fov} {beams}: {err}"
            );
        }
        // One beam over a full turn is a valid (if useless) laser.
        let one = LaserConfig {
            n_beams: 1,
            field_of_view_deg: Some(360.0),
            ..LaserConfig::default()
        };
        one.validate().unwrap();
    }

    #[test]
    fn ray_away_from_wall_returns_no_hit() {
        let img = wall_world();
        assert_eq!(cast_ray(&img, Point2::new(2.0, 5.0), PI, 30.0), None);
        let geometry = LaserGeometry::for_old_format(180, 81.83);
        let ranges = cast_scan(&img, Pose2::new(2.0, 5.0, PI), &geometry, 180, 30.0);
        assert!(ranges.iter().all(|&r| r == 81.83));
    }

    #[test]
    fn hit_beyond_sensor_range_is_no_return() {
        let img = wall_world();
        assert_eq!(cast_ray(&img, Point2::new(2.0, 5.0), 0.0, 3.9), None);
        assert!((cast_ray(&img, Point2::new(2.0, 5.0), 0.0, 4.1).unwrap() - 4.0).abs() < 1e-9);
    }

    #[test]
    fn ray_from_the_far_side_hits_the_back_face() {
        let img = wall_world();
        let got = cast_ray(&img, Point2::new(9.0, 3.0), PI, 30.0).unwrap();
        assert!((got - (9.0 - 6.15)).abs() < 1e-9, "{got}");
    }

    #[test]
    fn ray_starting_outside_the_map_is_clipped_and_still_hits() {
        let img = wall_world();
        let got = cast_ray(&img, Point2::new(-3.0, 5.0), 0.0, 30.0).unwrap();
        assert!((got - 9.0).abs() < 1e-9, "{got}");
        assert_eq!(cast_ray(&img, Point2::new(-3.0, 5.0), PI, 30.0), None);
    }

    #[test]
    fn ray_inside_occupied_cell_measures_zero() {
        let img = wall_world();
        assert_eq!(cast_ray(&img, Point2::new(6.07, 5.0), 1.0, 30.0), Some(0.0));
    }

    #[test]
    fn axis_aligned_rays_hit_horizontal_walls() {
        let mut img = OccupancyImage::new(100, 100, 0.05, -2.5, -2.5, CellState::Free);
        for col in 0..100 {
            img.set(col, 80, CellState::Occupied); // y in [1.5, 1.55)
        }
        let up = cast_ray(&img, Point2::new(0.3, -1.0), PI / 2.0, 30.0).unwrap();
        assert!((up - 2.5).abs() < 1e-9, "{up}");
        assert_eq!(
            cast_ray(&img, Point2::new(0.3, -1.0), -PI / 2.0, 30.0),
            None
        );
    }
}
