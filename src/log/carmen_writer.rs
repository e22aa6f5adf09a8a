//! Writing CARMEN logs that [`crate::log::CarmenReader`] reads back to the same scans.
//!
//! Numbers are written with Rust's shortest round-trip formatting (`{}`), so a value read back
//! is bit-identical. What the writer does so that reading gives back what was written:
//! - `FLASER`/`RLASER` carry no offset or maximum range on the line: when a scan's differ from
//!   what the reader would assume at that point, a `PARAM robot_frontlaser_offset` /
//!   `robot_rearlaser_offset` / `robot_front_laser_max` / `robot_rear_laser_max` line is written
//!   first. Their beam geometry must be [`LaserGeometry::for_old_format`]'s (else an error:
//!   write such a scan as `ROBOTLASER1`). The laser pose on the line is odometry ⊕ offset.
//! - `ROBOTLASER1` writes the laser pose odometry ⊕ offset; the reader recovers the offset as
//!   `robot.between(laser)`, equal up to rounding (~1e-15), exactly for a zero offset.
//!   Type, accuracy, remission mode, remissions, velocities and safety fields are written 0.
//! - `RAWLASERn` is preceded by an `ODOM` line at the scan's own ipc time with the scan's
//!   odometry, which the reader then gives the scan exactly.
//!
//! Errors are `std::io::Error`s; values the reader would reject (non-finite poses or
//! timestamps, host names with spaces, empty parameter values) are `InvalidInput`.

use super::carmen_parse::{
    offset_param_value, LaserParams, DEFAULT_OLD_FORMAT_MAX_RANGE_M, FRONT_MAX_RANGE_PARAMS,
    FRONT_OFFSET_PARAM, REAR_MAX_RANGE_PARAMS, REAR_OFFSET_PARAM,
};
use super::ranges::Ranges;
use super::record::{LaserGeometry, Param, Scan, ScanSource};
use crate::geometry::Pose2;
use std::f64::consts::PI;
use std::io::{self, Write};

const HEADER: &str = "\
# CARMEN log written by gridslam
# message_name [message contents] ipc_timestamp ipc_hostname logger_timestamp
# message formats defined: PARAM ODOM FLASER RLASER ROBOTLASER1 RAWLASER1 RAWLASER2 RAWLASER3 RAWLASER4
# PARAM param_name param_value
# ODOM x y theta tv rv accel
# FLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta
# RLASER num_readings [range_readings] x y theta odom_x odom_y odom_theta
# ROBOTLASER1 laser_type start_angle field_of_view angular_resolution maximum_range accuracy remission_mode num_readings [range_readings] num_remissions [remission_values] laser_pose_x laser_pose_y laser_pose_theta robot_pose_x robot_pose_y robot_pose_theta laser_tv laser_rv forward_safety_dist side_safety_dist turn_axis
# RAWLASER1..4 laser_type start_angle field_of_view angular_resolution maximum_range accuracy remission_mode num_readings [range_readings] num_remissions [remission_values]
";

fn invalid(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

fn check_finite(what: &str, values: &[f64]) -> io::Result<()> {
    if values.iter().all(|v| v.is_finite()) {
        Ok(())
    } else {
        Err(invalid(format!(
            "cannot write {what} {values:?}: it must be finite"
        )))
    }
}

fn check_token(what: &str, s: &str) -> io::Result<()> {
    if s.is_empty() || s.chars().any(char::is_whitespace) {
        Err(invalid(format!(
            "cannot write {what} '{s}': it must be one word without spaces"
        )))
    } else {
        Ok(())
    }
}

/// Writes CARMEN log lines to `W` (wrap a file in a `BufWriter`).
pub struct CarmenWriter<W: Write> {
    w: W,
    params: LaserParams,
}

impl<W: Write> CarmenWriter<W> {
    /// A writer that assumes what a reader with default options assumes at the start of a log
    /// (zero laser offsets, 81.83 m maximum range).
    pub fn new(w: W) -> Self {
        CarmenWriter {
            w,
            params: LaserParams::new(DEFAULT_OLD_FORMAT_MAX_RANGE_M),
        }
    }

    /// Comment lines describing the message formats.
    pub fn write_header(&mut self) -> io::Result<()> {
        self.w.write_all(HEADER.as_bytes())
    }

    /// A `# text` comment line per line of `text`.
    pub fn write_comment(&mut self, text: &str) -> io::Result<()> {
        for line in text.lines() {
            writeln!(self.w, "# {line}")?;
        }
        Ok(())
    }

    /// `PARAM name value 0 nohost 0`; the value's words are joined by one space. A laser
    /// setting also changes how later old-format scans are written (as the reader reads them).
    pub fn write_param(&mut self, param: &Param) -> io::Result<()> {
        check_token("a parameter name", &param.name)?;
        let value: Vec<&str> = param.value.split_whitespace().collect();
        if value.is_empty() {
            return Err(invalid(format!(
                "cannot write PARAM {}: its value is empty",
                param.name
            )));
        }
        let param = Param {
            name: param.name.clone(),
            value: value.join(" "),
        };
        self.params
            .apply(&param)
            .map_err(|e| invalid(format!("cannot write {e}")))?;
        writeln!(self.w, "PARAM {} {} 0 nohost 0", param.name, param.value)
    }

    /// `ODOM x y theta tv rv accel ipc_ts host logger_ts`.
    #[allow(clippy::too_many_arguments)]
    pub fn write_odom(
        &mut self,
        pose: Pose2,
        tv: f64,
        rv: f64,
        accel: f64,
        ipc_timestamp_s: f64,
        host: &str,
        logger_timestamp_s: f64,
    ) -> io::Result<()> {
        check_finite("an ODOM pose", &[pose.x, pose.y, pose.theta])?;
        check_finite("ODOM timestamps", &[ipc_timestamp_s, logger_timestamp_s])?;
        check_token("a host name", host)?;
        writeln!(
            self.w,
            "ODOM {} {} {} {} {} {} {} {} {}",
            pose.x, pose.y, pose.theta, tv, rv, accel, ipc_timestamp_s, host, logger_timestamp_s
        )
    }

    /// One scan in its own format (see the module docs for what comes with it).
    pub fn write_scan(&mut self, scan: &Scan) -> io::Result<()> {
        let o = scan.odometry;
        let l = scan.laser_offset;
        let g = scan.geometry;
        check_finite("a scan's odometry", &[o.x, o.y, o.theta])?;
        check_finite("a scan's laser offset", &[l.x, l.y, l.theta])?;
        check_finite(
            "a scan's timestamps",
            &[scan.timestamp_s, scan.logger_timestamp_s],
        )?;
        check_finite(
            "a scan's geometry",
            &[g.start_angle_rad, g.angle_increment_rad, g.max_range_m],
        )?;
        check_token("a host name", &scan.host)?;
        match scan.source {
            ScanSource::Flaser => self.write_old(scan, false),
            ScanSource::Rlaser => self.write_old(scan, true),
            ScanSource::RobotLaser1 | ScanSource::LaserScan => {
                self.w.write_all(b"ROBOTLASER1")?;
                self.write_beams(scan)?;
                let laser = o.compose(l);
                write!(self.w, " {} {} {}", laser.x, laser.y, laser.theta)?;
                write!(self.w, " {} {} {} 0 0 0 0 0", o.x, o.y, o.theta)?;
                self.write_stamp(scan)
            }
            ScanSource::RawLaser(n @ 1..=4) => {
                let (t, host, lt) = (scan.timestamp_s, &scan.host, scan.logger_timestamp_s);
                self.write_odom(o, 0.0, 0.0, 0.0, t, host, lt)?;
                write!(self.w, "RAWLASER{n}")?;
                self.write_beams(scan)?;
                self.write_stamp(scan)
            }
            ScanSource::RawLaser(n) => Err(invalid(format!(
                "cannot write RAWLASER{n}: CARMEN has RAWLASER1..4"
            ))),
        }
    }

    /// `FLASER`/`RLASER`, preceded by the `PARAM`s that make the reader see this scan's offset
    /// and maximum range.
    fn write_old(&mut self, scan: &Scan, rear: bool) -> io::Result<()> {
        let n = scan.ranges.len();
        let g = scan.geometry;
        let old = LaserGeometry::for_old_format(n, g.max_range_m);
        let name = if rear { "RLASER" } else { "FLASER" };
        if g.start_angle_rad != old.start_angle_rad
            || g.angle_increment_rad != old.angle_increment_rad
        {
            return Err(invalid(format!(
                "cannot write a scan with {n} beams from {} rad in steps of {} rad as {name}: \
                 the old format implies its geometry; write it as ROBOTLASER1",
                g.start_angle_rad, g.angle_increment_rad
            )));
        }
        if g.max_range_m <= 0.0 {
            return Err(invalid(format!(
                "cannot write {name} with maximum range {} m: it must be positive",
                g.max_range_m
            )));
        }
        let (offset_name, max_name, implied_theta, offset, max_range_m) = if rear {
            let p = &self.params;
            let (o, m) = (p.rear_offset, p.rear_max_range_m);
            (REAR_OFFSET_PARAM, REAR_MAX_RANGE_PARAMS[0], PI, o, m)
        } else {
            let p = &self.params;
            let (o, m) = (p.front_offset, p.front_max_range_m);
            (FRONT_OFFSET_PARAM, FRONT_MAX_RANGE_PARAMS[0], 0.0, o, m)
        };
        if offset != scan.laser_offset {
            self.write_param(&Param {
                name: offset_name.to_string(),
                value: offset_param_value(scan.laser_offset, implied_theta),
            })?;
        }
        if max_range_m != g.max_range_m {
            self.write_param(&Param {
                name: max_name.to_string(),
                value: format!("{}", g.max_range_m),
            })?;
        }
        write!(self.w, "{name} {n}")?;
        self.write_ranges(&scan.ranges)?;
        let laser = scan.laser_odometry_pose();
        let o = scan.odometry;
        write!(self.w, " {} {} {}", laser.x, laser.y, laser.theta)?;
        write!(self.w, " {} {} {}", o.x, o.y, o.theta)?;
        self.write_stamp(scan)
    }

    /// ` type start fov resolution max accuracy mode n ranges... 0` (no remissions).
    fn write_beams(&mut self, scan: &Scan) -> io::Result<()> {
        let g = scan.geometry;
        let n = scan.ranges.len();
        let fov = g.angle_increment_rad * n.saturating_sub(1) as f64;
        write!(
            self.w,
            " 0 {} {} {} {} 0 0 {}",
            g.start_angle_rad, fov, g.angle_increment_rad, g.max_range_m, n
        )?;
        self.write_ranges(&scan.ranges)?;
        self.w.write_all(b" 0")
    }

    fn write_ranges(&mut self, ranges: &Ranges) -> io::Result<()> {
        for r in ranges {
            write!(self.w, " {r}")?;
        }
        Ok(())
    }

    fn write_stamp(&mut self, scan: &Scan) -> io::Result<()> {
        writeln!(
            self.w,
            " {} {} {}",
            scan.timestamp_s, scan.host, scan.logger_timestamp_s
        )
    }

    /// Flushes the underlying writer.
    pub fn flush(&mut self) -> io::Result<()> {
        self.w.flush()
    }

    /// The underlying writer (not flushed: call [`CarmenWriter::flush`] first if it buffers).
    pub fn into_inner(self) -> W {
        self.w
    }
}

#[cfg(test)]
#[path = "carmen_writer_tests.rs"]
mod tests;
