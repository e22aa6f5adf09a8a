//! The simulator: a route through a world becomes scans with noisy odometry plus the truth.

use crate::export::{CellState, OccupancyImage};
use crate::geometry::Pose2;
use crate::log::Scan;
use rand::SeedableRng;
use rand_pcg::Pcg64Mcg;
use serde::{Deserialize, Serialize};

use super::faults::{FaultEvent, FaultsConfig, OdometryStep};
use super::laser::{cast_scan, first_cell_where, LaserConfig};
use super::noise::{OdometryNoiseConfig, RangeNoiseConfig};
use super::route::{follow_route, MotionConfig, Route};
use super::SimError;

/// Everything the simulator needs besides the world and the route.
#[derive(Debug, Clone, PartialEq, Serialize, Deserialize)]
#[serde(default, deny_unknown_fields)]
pub struct SimConfig {
    /// Seed of all randomness: the same seed gives the same log on every platform.
    pub seed: u64,
    /// ipc timestamp of the first scan, s (the logger timestamp starts at 0).
    pub start_time_s: f64,
    /// How the robot moves and how often it scans.
    pub motion: MotionConfig,
    /// The laser scanner.
    pub laser: LaserConfig,
    /// Range noise.
    pub range_noise: RangeNoiseConfig,
    /// Odometry noise.
    pub odometry_noise: OdometryNoiseConfig,
    /// Odometry faults (none by default).
    pub faults: FaultsConfig,
}

impl Default for SimConfig {
    fn default() -> Self {
        SimConfig {
            seed: 1,
            start_time_s: 1_000_000_000.0,
            motion: MotionConfig::default(),
            laser: LaserConfig::default(),
            range_noise: RangeNoiseConfig::default(),
            odometry_noise: OdometryNoiseConfig::default(),
            faults: FaultsConfig::default(),
        }
    }
}

impl SimConfig {
    /// Checks every field of every part.
    pub fn validate(&self) -> Result<(), SimError> {
        if !self.start_time_s.is_finite() {
            return Err(SimError::InvalidConfig {
                field: "start_time_s",
                value: self.start_time_s,
                reason: "must be a finite number of seconds",
            });
        }
        self.motion.validate()?;
        self.laser.validate()?;
        self.range_noise.validate()?;
        self.faults.validate()?;
        self.odometry_noise.validate()
    }
}

/// A simulated log with its ground truth.
#[derive(Debug, Clone, PartialEq)]
pub struct SimOutput {
    /// The scans, in time order: `FLASER`, laser at the robot's origin, noisy odometry.
    pub scans: Vec<Scan>,
    /// `(ipc timestamp in s, true robot pose)` for every scan, same order.
    pub truth: Vec<(f64, Pose2)>,
    /// The odometry faults injected (see [`FaultsConfig`]).
    pub faults: Vec<FaultEvent>,
}

/// How far raw odometry drifts from the truth (both start at the same pose).
#[derive(Debug, Clone, Copy, PartialEq, Serialize, Deserialize)]
pub struct DriftStats {
    /// Length of the true path, metres.
    pub path_length_m: f64,
    /// Duration of the log, seconds.
    pub duration_s: f64,
    /// Distance between the last odometry position and the last true position, metres.
    pub end_point_error_m: f64,
    /// Heading error at the end, radians (wrapped, absolute).
    pub end_heading_error_rad: f64,
    /// Absolute trajectory error: RMS position error over all scans, no alignment (the
    /// frames coincide at the first scan), metres.
    pub ate_rmse_m: f64,
    /// Largest position error over all scans, metres.
    pub max_position_error_m: f64,
}

impl SimOutput {
    /// Drift of the raw odometry against the truth.
    pub fn odometry_drift(&self) -> DriftStats {
        let mut path_length_m = 0.0;
        let mut sum_sq = 0.0;
        let mut max_err: f64 = 0.0;
        for (k, (scan, (_, truth))) in self.scans.iter().zip(&self.truth).enumerate() {
            let e = (scan.odometry.x - truth.x).hypot(scan.odometry.y - truth.y);
            sum_sq += e * e;
            max_err = max_err.max(e);
            if k > 0 {
                let prev = self.truth[k - 1].1;
                path_length_m += prev.between(*truth).translation_norm();
            }
        }
        let n = self.scans.len().min(self.truth.len());
        let (end_point_error_m, end_heading_error_rad) =
            match (self.scans.last(), self.truth.last()) {
                (Some(s), Some((_, t))) => (
                    (s.odometry.x - t.x).hypot(s.odometry.y - t.y),
                    crate::geometry::wrap_angle(s.odometry.theta - t.theta).abs(),
                ),
                _ => (0.0, 0.0),
            };
        let duration_s = match (self.truth.first(), self.truth.last()) {
            (Some(a), Some(b)) => b.0 - a.0,
            _ => 0.0,
        };
        DriftStats {
            path_length_m,
            duration_s,
            end_point_error_m,
            end_heading_error_rad,
            ate_rmse_m: if n > 0 {
                (sum_sq / n as f64).sqrt()
            } else {
                0.0
            },
            max_position_error_m: max_err,
        }
    }
}

/// Seeds of the independent random streams, so that changing one noise model leaves the
/// other's draws unchanged.
const RANGE_STREAM: u64 = 0x7261_6e67_6573_0001;
const ODOMETRY_STREAM: u64 = 0x6f64_6f6d_6574_0002;
const FAULT_STREAM: u64 = 0x6661_756c_7473_0003;

/// Checks that every waypoint lies in free space and every leg stays in free space.
pub(crate) fn check_route(world: &OccupancyImage, route: &Route) -> Result<(), SimError> {
    for (index, p) in route.waypoints.iter().enumerate() {
        let state = world.state_at(p.x, p.y);
        if state != CellState::Free {
            return Err(SimError::WaypointNotFree {
                index,
                x: p.x,
                y: p.y,
                state,
            });
        }
    }
    for (from_index, w) in route.waypoints.windows(2).enumerate() {
        let (a, b) = (w[0], w[1]);
        let length = (b.x - a.x).hypot(b.y - a.y);
        if length == 0.0 {
            continue;
        }
        let angle = (b.y - a.y).atan2(b.x - a.x);
        if let Some(t) = first_cell_where(world, a, angle, length, |s| s != CellState::Free) {
            return Err(SimError::PathBlocked {
                from_index,
                to_index: from_index + 1,
                x: a.x + t * angle.cos(),
                y: a.y + t * angle.sin(),
            });
        }
    }
    Ok(())
}

/// Drives `route` through `world` and records a scan at every scan time.
///
/// The robot's true pose follows [`follow_route`]; ranges are cast against the world's
/// occupied cells ([`cast_scan`]) and corrupted by [`RangeNoiseConfig`]; the odometry starts
/// at the true first pose and integrates the true motion corrupted by
/// [`OdometryNoiseConfig`]. Fails when the config is invalid, a waypoint is not in a free
/// cell, or a leg between waypoints crosses a wall or unknown space.
pub fn simulate(
    world: &OccupancyImage,
    route: &Route,
    cfg: &SimConfig,
) -> Result<SimOutput, SimError> {
    cfg.validate()?;
    check_route(world, route)?;
    let route_poses = follow_route(route, &cfg.motion);
    let mut fault_rng = Pcg64Mcg::seed_from_u64(cfg.seed ^ FAULT_STREAM);
    let (truth_poses, odometry_steps, faults) = cfg.faults.inject(
        &mut fault_rng,
        &route_poses,
        cfg.motion.speed_mps / cfg.motion.scan_rate_hz,
        1.0 / cfg.motion.scan_rate_hz,
    );
    let geometry = cfg.laser.geometry();
    let mut range_rng = Pcg64Mcg::seed_from_u64(cfg.seed ^ RANGE_STREAM);
    let mut odometry_rng = Pcg64Mcg::seed_from_u64(cfg.seed ^ ODOMETRY_STREAM);
    let mut scans = Vec::with_capacity(truth_poses.len());
    let mut truth = Vec::with_capacity(truth_poses.len());
    let mut odometry = truth_poses.first().copied().unwrap_or_default();
    for (k, &pose) in truth_poses.iter().enumerate() {
        if k > 0 {
            let d = truth_poses[k - 1].between(pose);
            let noise = &cfg.odometry_noise;
            let step = match odometry_steps[k] {
                OdometryStep::Normal => noise.corrupt(&mut odometry_rng, d),
                OdometryStep::Reversed => {
                    noise.corrupt(&mut odometry_rng, Pose2::new(d.x.abs(), d.y, d.theta))
                }
                OdometryStep::Frozen => Pose2::IDENTITY,
                OdometryStep::Slipping(s) => noise.corrupt(&mut odometry_rng, s),
                OdometryStep::Glitch(g) => noise.corrupt(&mut odometry_rng, d).compose(g),
            };
            odometry = odometry.compose(step);
        }
        let mut ranges = cast_scan(
            world,
            pose.compose(cfg.laser.offset_pose()),
            &geometry,
            cfg.laser.n_beams,
            cfg.laser.sensor_range_m,
        );
        cfg.range_noise.apply(
            &mut range_rng,
            &mut ranges,
            geometry.angle_increment_rad,
            cfg.laser.sensor_range_m,
            geometry.max_range_m,
        );
        let logger_timestamp_s = k as f64 / cfg.motion.scan_rate_hz;
        let timestamp_s = cfg.start_time_s + logger_timestamp_s;
        scans.push(Scan {
            ranges: ranges.into(),
            geometry,
            laser_offset: cfg.laser.offset_pose(),
            odometry,
            timestamp_s,
            logger_timestamp_s,
            host: "sim".to_string(),
            source: cfg.laser.source(),
            line: 0,
        });
        truth.push((timestamp_s, pose));
    }
    Ok(SimOutput {
        scans,
        truth,
        faults,
    })
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::{wrap_angle, Point2};
    use crate::log::ScanSource;
    use crate::sim::{office_route, office_world};

    fn quick_cfg(seed: u64) -> SimConfig {
        SimConfig {
            seed,
            ..SimConfig::default()
        }
    }

    fn small_world() -> (OccupancyImage, Route) {
        // A 6 m × 4 m room with a wall across it at x = 3 except for a door at y in [1, 2].
        let mut img = OccupancyImage::new(140, 100, 0.05, -0.5, -0.5, CellState::Free);
        crate::sim::world::draw_rect_walls(&mut img, Point2::new(0.0, 0.0), Point2::new(6.0, 4.0));
        crate::sim::world::draw_wall(&mut img, Point2::new(3.0, 2.0), Point2::new(3.0, 4.0), 0.12);
        let route = Route::new(vec![
            Point2::new(1.0, 1.5),
            Point2::new(5.0, 1.5),
            Point2::new(5.0, 3.0),
            Point2::new(5.0, 1.5),
            Point2::new(1.0, 1.5),
        ])
        .unwrap();
        (img, route)
    }

    #[test]
    fn same_seed_gives_identical_output() {
        let (world, route) = small_world();
        let a = simulate(&world, &route, &quick_cfg(7)).unwrap();
        let b = simulate(&world, &route, &quick_cfg(7)).unwrap();
        assert_eq!(a, b);
    }

    #[test]
    fn different_seeds_give_different_noise_on_the_same_truth() {
        let (world, route) = small_world();
        let a = simulate(&world, &route, &quick_cfg(7)).unwrap();
        let b = simulate(&world, &route, &quick_cfg(8)).unwrap();
        assert_eq!(a.truth, b.truth);
        assert_ne!(a.scans[5].ranges, b.scans[5].ranges);
        assert_ne!(
            a.scans.last().unwrap().odometry,
            b.scans.last().unwrap().odometry
        );
    }

    #[test]
    fn scans_carry_flaser_metadata_and_timestamps() {
        let (world, route) = small_world();
        let cfg = quick_cfg(1);
        let out = simulate(&world, &route, &cfg).unwrap();
        assert_eq!(out.scans.len(), out.truth.len());
        for (k, (scan, (t, _))) in out.scans.iter().zip(&out.truth).enumerate() {
            assert_eq!(scan.source, ScanSource::Flaser);
            assert_eq!(scan.ranges.len(), 180);
            assert_eq!(scan.laser_offset, Pose2::IDENTITY);
            assert_eq!(scan.host, "sim");
            assert_eq!(scan.line, 0);
            assert!((scan.logger_timestamp_s - k as f64 / 5.0).abs() < 1e-9);
            assert!((scan.timestamp_s - (1e9 + k as f64 / 5.0)).abs() < 1e-6);
            assert_eq!(*t, scan.timestamp_s);
            assert_eq!(scan.geometry, LaserConfig::default().geometry());
        }
        assert_eq!(out.scans[0].odometry, out.truth[0].1);
    }

    /// `scans` written as CARMEN (each one a `ROBOTLASER1` line) and read back.
    fn written_as_robotlaser1_and_read_back(scans: &[Scan]) -> Vec<Scan> {
        let mut w = crate::log::CarmenWriter::new(Vec::new());
        w.write_header().unwrap();
        for s in scans {
            assert_eq!(s.source, ScanSource::RobotLaser1);
            w.write_scan(s).unwrap();
        }
        crate::log::CarmenReader::new(
            std::io::Cursor::new(w.into_inner()),
            "sim.clf",
            crate::log::ReaderOptions::default(),
        )
        .filter_map(|r| match r.unwrap() {
            crate::log::Record::Scan(s) => Some(s),
            crate::log::Record::Param(_) => None,
        })
        .collect()
    }

    /// The share of the ranges of `scans` within 6 cm of a laser cast from `laser_pose` of
    /// each scan's true pose, in `world`, with the beams of `laser`.
    fn share_within_6cm(
        world: &OccupancyImage,
        scans: &[Scan],
        truth: &[(f64, Pose2)],
        laser: &LaserConfig,
        laser_pose: impl Fn(Pose2) -> Pose2,
    ) -> f64 {
        let geometry = laser.geometry();
        let (mut close, mut total) = (0usize, 0usize);
        for (scan, (_, pose)) in scans.iter().zip(truth) {
            let cast = cast_scan(
                world,
                laser_pose(*pose),
                &geometry,
                laser.n_beams,
                laser.sensor_range_m,
            );
            for (m, t) in scan.ranges.iter().zip(&cast) {
                close += ((m - t).abs() < 0.06) as usize;
                total += 1;
            }
        }
        close as f64 / total.max(1) as f64
    }

    #[test]
    fn a_full_turn_laser_is_written_as_robotlaser1_and_read_back_with_its_geometry() {
        let (world, route) = small_world();
        let mut cfg = quick_cfg(4);
        cfg.laser.n_beams = 360;
        cfg.laser.field_of_view_deg = Some(360.0);
        let out = simulate(&world, &route, &cfg).unwrap();
        let read = written_as_robotlaser1_and_read_back(&out.scans);
        assert_eq!(read.len(), out.scans.len());
        for (a, b) in out.scans.iter().zip(&read) {
            assert_eq!(b.ranges.len(), 360);
            assert!((a.geometry.start_angle_rad - b.geometry.start_angle_rad).abs() < 1e-12);
            assert!(
                (a.geometry.angle_increment_rad - b.geometry.angle_increment_rad).abs() < 1e-12
            );
            assert_eq!(a.ranges, b.ranges);
        }
        // Every beam, those behind the robot included, measures the world at its own angle.
        let close = share_within_6cm(&world, &read, &out.truth, &cfg.laser, |p| p);
        assert!(close > 0.98, "{close}");
    }

    #[test]
    fn a_laser_off_the_robots_origin_is_written_with_its_pose_and_read_back() {
        let (world, route) = small_world();
        let mut cfg = quick_cfg(5);
        cfg.laser.offset = [0.25, -0.05, 0.3];
        let out = simulate(&world, &route, &cfg).unwrap();
        let read = written_as_robotlaser1_and_read_back(&out.scans);
        assert_eq!(read.len(), out.scans.len());
        for (a, b) in out.scans.iter().zip(&read) {
            let (p, q) = (a.laser_offset, b.laser_offset);
            assert!(
                (p.x - 0.25).abs() < 1e-9 && (p.y + 0.05).abs() < 1e-9,
                "{p:?}"
            );
            assert!(
                (q.x - p.x).abs() < 1e-9 && (q.y - p.y).abs() < 1e-9,
                "{q:?}"
            );
            assert!(wrap_angle(q.theta - p.theta).abs() < 1e-9, "{q:?}");
            assert!(wrap_angle(b.odometry.theta - a.odometry.theta).abs() < 1e-9);
            assert!((b.odometry.x - a.odometry.x).abs() < 1e-9);
        }
        // The ranges are the laser's own: cast from the robot's pose composed with the
        // offset, not from the robot's origin.
        let offset = cfg.laser.offset_pose();
        let close = share_within_6cm(&world, &out.scans, &out.truth, &cfg.laser, |p| {
            p.compose(offset)
        });
        let close_origin = share_within_6cm(&world, &out.scans, &out.truth, &cfg.laser, |p| p);
        assert!(close > 0.98, "{close}");
        assert!(close_origin < 0.5, "{close_origin}");
        let mut bad = cfg.clone();
        bad.laser.offset = [0.0, f64::NAN, 0.0];
        let err = simulate(&world, &route, &bad).unwrap_err().to_string();
        assert!(err.contains("laser.offset"), "{err}");
    }

    #[test]
    fn measured_ranges_match_the_truth_up_to_noise() {
        let (world, route) = small_world();
        let out = simulate(&world, &route, &quick_cfg(3)).unwrap();
        let geometry = LaserConfig::default().geometry();
        let (mut close, mut total) = (0usize, 0usize);
        for (scan, (_, pose)) in out.scans.iter().zip(&out.truth) {
            let truth = cast_scan(&world, *pose, &geometry, 180, 30.0);
            for (m, t) in scan.ranges.iter().zip(&truth) {
                assert!(m <= t + 0.1, "measured {m} longer than true {t}");
                close += ((m - t).abs() < 0.06) as usize;
                total += 1;
            }
        }
        assert!(close as f64 > 0.98 * total as f64, "{close} of {total}");
    }

    #[test]
    fn waypoint_inside_a_wall_is_rejected_with_its_index() {
        let (world, mut route) = small_world();
        route.waypoints[2] = Point2::new(3.0, 3.0);
        let err = simulate(&world, &route, &quick_cfg(1)).unwrap_err();
        assert!(
            matches!(
                err,
                SimError::WaypointNotFree {
                    index: 2,
                    state: CellState::Occupied,
                    ..
                }
            ),
            "{err}"
        );
        route.waypoints[2] = Point2::new(50.0, 3.0);
        let err = simulate(&world, &route, &quick_cfg(1)).unwrap_err();
        assert!(
            matches!(err, SimError::WaypointNotFree { index: 2, .. }),
            "{err}"
        );
    }

    #[test]
    fn path_through_a_wall_is_rejected_with_its_leg() {
        let (world, mut route) = small_world();
        route.waypoints[3] = Point2::new(1.0, 3.0); // from (5, 3) west through the wall
        let err = simulate(&world, &route, &quick_cfg(1)).unwrap_err();
        match err {
            SimError::PathBlocked {
                from_index: 2,
                to_index: 3,
                x,
                ..
            } => assert!((x - 3.05).abs() < 0.051, "{x}"),
            other => panic!("{other}"),
        }
    }

    #[test]
    fn invalid_config_is_rejected_with_field_name() {
        let (world, route) = small_world();
        let mut cfg = quick_cfg(1);
        cfg.motion.scan_rate_hz = 0.0;
        let err = simulate(&world, &route, &cfg).unwrap_err();
        assert!(err.to_string().contains("motion.scan_rate_hz"), "{err}");
    }

    #[test]
    fn config_reads_from_partial_toml_and_rejects_unknown_fields() {
        let cfg: SimConfig = toml::from_str("seed = 9\n[motion]\nspeed_mps = 0.3\n").unwrap();
        assert_eq!(cfg.seed, 9);
        assert_eq!(cfg.motion.speed_mps, 0.3);
        assert_eq!(cfg.laser, LaserConfig::default());
        assert!(toml::from_str::<SimConfig>("[motion]\nspeed = 0.3\n").is_err());
        let back: SimConfig = toml::from_str(&toml::to_string(&cfg).unwrap()).unwrap();
        assert_eq!(back, cfg);
    }

    #[test]
    fn office_odometry_drifts_by_metres_while_per_step_noise_is_small() {
        let out = simulate(
            &office_world(),
            &Route::new(office_route()).unwrap(),
            &quick_cfg(1),
        )
        .unwrap();
        let drift = out.odometry_drift();
        assert!(drift.end_point_error_m >= 1.0, "{drift:?}");
        // Per-step error of the odometry increments, after removing the systematic scale.
        let noise = OdometryNoiseConfig::default();
        let (mut sum_sq_x, mut sum_x, mut n) = (0.0, 0.0, 0usize);
        let mut max_dtheta_err: f64 = 0.0;
        for k in 1..out.scans.len() {
            let truth = out.truth[k - 1].1.between(out.truth[k].1);
            let odom = out.scans[k - 1].odometry.between(out.scans[k].odometry);
            let s = truth.translation_norm();
            if s > 0.05 {
                let e = odom.x - noise.translation_scale * truth.x;
                sum_x += e;
                sum_sq_x += e * e;
                n += 1;
            }
            let bias = (noise.rotation_scale - 1.0) * truth.theta + noise.heading_drift_radpm * s;
            max_dtheta_err = max_dtheta_err.max(wrap_angle(odom.theta - truth.theta - bias).abs());
        }
        let mean = sum_x / n as f64;
        let sd = (sum_sq_x / n as f64 - mean * mean).sqrt();
        // 2 % of 0.08 m per step is 1.6 mm.
        assert!(mean.abs() < 2e-4, "mean {mean}");
        assert!((sd - 0.0016).abs() < 3e-4, "sd {sd}");
        assert!(max_dtheta_err < 0.02, "{max_dtheta_err}");
    }
}

#[cfg(test)]
mod drift_report {
    use super::*;
    use crate::sim::{loop_route, loop_world, office_route, office_world};

    /// Runs both default routes with the default config and prints the drift figures
    /// (`cargo test --lib drift_report -- --nocapture`).
    #[test]
    fn default_routes_drift_by_metres() {
        let cases = [
            ("office", office_world(), office_route()),
            ("loop", loop_world(), loop_route()),
        ];
        for (name, world, waypoints) in cases {
            let route = Route::new(waypoints).unwrap();
            let out = simulate(&world, &route, &SimConfig::default()).unwrap();
            let d = out.odometry_drift();
            eprintln!(
                "{name}: {} scans, {:.1} s, path {:.1} m, odometry end-point error {:.2} m, \
                 end heading error {:.1}°, ATE {:.2} m, max error {:.2} m",
                out.scans.len(),
                d.duration_s,
                d.path_length_m,
                d.end_point_error_m,
                d.end_heading_error_rad.to_degrees(),
                d.ate_rmse_m,
                d.max_position_error_m
            );
            assert!(d.end_point_error_m >= 1.0, "{name}: {d:?}");
        }
    }
}
