//! What a reader saw in a log: message counts, odd readings, oddities of time and odometry.

use super::record::Scan;
use crate::geometry::Pose2;
use serde::Serialize;
use std::collections::BTreeMap;
use std::fmt;

/// How many warnings [`LogStats::warnings`] keeps; later ones are only counted.
pub const MAX_KEPT_WARNINGS: usize = 20;

/// How many distinct skipped message names are kept; further names count under `(other)`.
pub(crate) const MAX_SKIPPED_NAMES: usize = 64;

/// Messages read, by type (lines that parsed).
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct MessageCounts {
    /// `FLASER` lines.
    pub flaser: u64,
    /// `RLASER` lines.
    pub rlaser: u64,
    /// `ROBOTLASER1` lines.
    pub robotlaser1: u64,
    /// `RAWLASER1`..`RAWLASER4` lines, index 0 = `RAWLASER1`.
    pub rawlaser: [u64; 4],
    /// `ODOM` lines.
    pub odom: u64,
    /// `PARAM` lines.
    pub param: u64,
}

/// Range readings that are "no return" (they never mark a hit), by kind. The reader keeps
/// them in [`crate::log::Scan::ranges`] as written; [`crate::log::Scan::is_return`] is false
/// for every one of them.
#[derive(Debug, Clone, Default, PartialEq, Eq, Serialize)]
pub struct NoReturnCounts {
    /// NaN readings.
    pub nan: u64,
    /// Positive or negative infinity.
    pub inf: u64,
    /// Negative readings.
    pub negative: u64,
    /// Zero readings.
    pub zero: u64,
    /// Finite readings at or above the scan's maximum range.
    pub at_or_above_max_range: u64,
}

impl NoReturnCounts {
    /// All no-return readings.
    pub fn total(&self) -> u64 {
        self.nan + self.inf + self.negative + self.zero + self.at_or_above_max_range
    }

    /// Counts one reading against `max_range_m`.
    pub(crate) fn count(&mut self, r: f64, max_range_m: f64) {
        if r.is_nan() {
            self.nan += 1;
        } else if r.is_infinite() {
            self.inf += 1;
        } else if r < 0.0 {
            self.negative += 1;
        } else if r == 0.0 {
            self.zero += 1;
        } else if r >= max_range_m {
            self.at_or_above_max_range += 1;
        }
    }
}

/// A summary of one read of a log. `Display` prints it for people; serde for machines.
#[derive(Debug, Clone, Default, PartialEq, Serialize)]
pub struct LogStats {
    /// The log's name, as given to the reader.
    pub file: String,
    /// Lines read (every line, comments and empty ones included).
    pub lines: u64,
    /// Comment lines (first non-blank character `#`).
    pub comments: u64,
    /// Empty or blank lines.
    pub empty_lines: u64,
    /// Messages read, by type.
    pub messages: MessageCounts,
    /// Lines of other message types, skipped, by message name.
    pub skipped_messages: BTreeMap<String, u64>,
    /// Scans delivered.
    pub scans: u64,
    /// Range readings delivered.
    pub readings: u64,
    /// No-return readings among them, by kind.
    pub no_return_readings: NoReturnCounts,
    /// `RAWLASER` scans whose time was not between two `ODOM` lines, given the nearest one's
    /// pose instead of an interpolated one.
    pub raw_scans_with_nearest_odometry: u64,
    /// Malformed lines skipped (only with `ReaderOptions::skip_bad_lines`).
    pub bad_lines: u64,
    /// The first [`MAX_KEPT_WARNINGS`] warnings (bad lines skipped, odometry jumps).
    pub warnings: Vec<String>,
    /// Warnings beyond those kept.
    pub warnings_not_kept: u64,
    /// Scans whose ipc timestamp is earlier than the previous scan's.
    pub timestamps_backwards: u64,
    /// Scans whose ipc timestamp equals the previous scan's.
    pub timestamps_duplicated: u64,
    /// Consecutive scans whose odometry moved more than `ReaderOptions::max_odometry_jump_m`.
    pub odometry_jumps: u64,
    /// ipc timestamp of the first scan, s.
    pub first_scan_time_s: Option<f64>,
    /// ipc timestamp of the last scan, s.
    pub last_scan_time_s: Option<f64>,
    /// The smallest angle between neighbouring beams of any scan, radians.
    pub finest_beam_increment_rad: Option<f64>,
    /// What a bag read found (`None` for CARMEN logs).
    #[serde(skip_serializing_if = "Option::is_none")]
    pub bag: Option<super::ros::BagStats>,
}

/// The previous scan as [`LogStats::note_scan`] remembers it.
#[derive(Debug, Clone, Copy)]
pub(crate) struct PrevScan {
    time_s: f64,
    odometry: Pose2,
    line: u64,
}

impl LogStats {
    /// Counts a scan on its way out of a reader: readings, time order, odometry jumps (more
    /// than `max_jump_m` since `prev`, warned naming `file` and the scan's `unit`, "line" or
    /// "message"). Returns what the next call needs as `prev`.
    pub(crate) fn note_scan(
        &mut self,
        scan: &Scan,
        prev: Option<PrevScan>,
        max_jump_m: f64,
        file: &str,
        unit: &str,
    ) -> PrevScan {
        self.scans += 1;
        self.readings += scan.ranges.len() as u64;
        for r in &scan.ranges {
            self.no_return_readings.count(r, scan.geometry.max_range_m);
        }
        let t = scan.timestamp_s;
        if self.first_scan_time_s.is_none() {
            self.first_scan_time_s = Some(t);
        }
        self.last_scan_time_s = Some(t);
        let increment = scan.geometry.angle_increment_rad.abs();
        if scan.ranges.len() > 1 && increment.is_finite() && increment > 0.0 {
            self.finest_beam_increment_rad = Some(
                self.finest_beam_increment_rad
                    .map_or(increment, |f| f.min(increment)),
            );
        }
        if let Some(p) = prev {
            if t < p.time_s {
                self.timestamps_backwards += 1;
            } else if t == p.time_s {
                self.timestamps_duplicated += 1;
            }
            let jump_m = p.odometry.between(scan.odometry).translation_norm();
            if jump_m > max_jump_m {
                self.odometry_jumps += 1;
                self.warn(format!(
                    "'{file}' {unit} {}: odometry jumped {jump_m:.2} m since the scan on {unit} {}",
                    scan.line, p.line
                ));
            }
        }
        PrevScan {
            time_s: t,
            odometry: scan.odometry,
            line: scan.line,
        }
    }

    /// Keeps a warning if there is room, counts it otherwise.
    pub(crate) fn warn(&mut self, message: String) {
        if self.warnings.len() < MAX_KEPT_WARNINGS {
            self.warnings.push(message);
        } else {
            self.warnings_not_kept += 1;
        }
    }

    /// Counts a skipped line of message type `name`.
    pub(crate) fn skip_message(&mut self, name: &str) {
        if let Some(n) = self.skipped_messages.get_mut(name) {
            *n += 1;
        } else if self.skipped_messages.len() < MAX_SKIPPED_NAMES {
            let name: String = name.chars().take(40).collect();
            *self.skipped_messages.entry(name).or_insert(0) += 1;
        } else {
            *self
                .skipped_messages
                .entry("(other)".to_string())
                .or_insert(0) += 1;
        }
    }

    /// Seconds between the first and the last scan (0 without scans).
    pub fn duration_s(&self) -> f64 {
        match (self.first_scan_time_s, self.last_scan_time_s) {
            (Some(a), Some(b)) => b - a,
            _ => 0.0,
        }
    }
}

impl fmt::Display for LogStats {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let m = &self.messages;
        if let Some(b) = &self.bag {
            let p = b.laser_pose;
            writeln!(
                f,
                "log '{}': {}, scans from {} (frame {}, mounted at x {} m, y {} m, yaw {} rad), \
                 odometry from {}",
                self.file,
                b.format.name(),
                b.scan_topic,
                b.laser_frame,
                p.x,
                p.y,
                p.theta,
                b.odometry
            )?;
            writeln!(
                f,
                "  scans without odometry (skipped): {}, readings below range_min: {}",
                b.scans_without_odometry, b.readings_below_range_min
            )?;
        } else {
            writeln!(
                f,
                "log '{}': {} lines ({} comments, {} empty)",
                self.file, self.lines, self.comments, self.empty_lines
            )?;
            write!(
                f,
                "  messages: FLASER {}, RLASER {}, ROBOTLASER1 {}",
                m.flaser, m.rlaser, m.robotlaser1
            )?;
            for (i, n) in m.rawlaser.iter().enumerate() {
                if *n > 0 {
                    write!(f, ", RAWLASER{} {}", i + 1, n)?;
                }
            }
            writeln!(f, ", ODOM {}, PARAM {}", m.odom, m.param)?;
        }
        if !self.skipped_messages.is_empty() {
            let list: Vec<String> = self
                .skipped_messages
                .iter()
                .map(|(k, v)| format!("{k} {v}"))
                .collect();
            writeln!(f, "  skipped: {}", list.join(", "))?;
        }
        writeln!(
            f,
            "  scans: {} over {:.1} s, {} readings, {} no return (nan {}, inf {}, negative {}, \
             zero {}, at/above max range {})",
            self.scans,
            self.duration_s(),
            self.readings,
            self.no_return_readings.total(),
            self.no_return_readings.nan,
            self.no_return_readings.inf,
            self.no_return_readings.negative,
            self.no_return_readings.zero,
            self.no_return_readings.at_or_above_max_range
        )?;
        writeln!(
            f,
            "  timestamps: {} backwards, {} duplicated; odometry jumps: {}",
            self.timestamps_backwards, self.timestamps_duplicated, self.odometry_jumps
        )?;
        if self.raw_scans_with_nearest_odometry > 0 {
            writeln!(
                f,
                "  RAWLASER scans given the nearest ODOM (not between two): {}",
                self.raw_scans_with_nearest_odometry
            )?;
        }
        write!(f, "  bad lines skipped: {}", self.bad_lines)?;
        for w in &self.warnings {
            write!(f, "\n  warning: {w}")?;
        }
        if self.warnings_not_kept > 0 {
            write!(f, "\n  ... and {} more warnings", self.warnings_not_kept)?;
        }
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn no_return_readings_are_counted_by_kind() {
        let mut c = NoReturnCounts::default();
        for r in [
            f64::NAN,
            f64::INFINITY,
            f64::NEG_INFINITY,
            -1.0,
            0.0,
            81.83,
            90.0,
            5.0,
        ] {
            c.count(r, 81.83);
        }
        assert_eq!(
            c,
            NoReturnCounts {
                nan: 1,
                inf: 2,
                negative: 1,
                zero: 1,
                at_or_above_max_range: 2
            }
        );
        assert_eq!(c.total(), 7);
    }

    #[test]
    fn warnings_beyond_the_limit_are_only_counted() {
        let mut s = LogStats::default();
        for i in 0..MAX_KEPT_WARNINGS + 5 {
            s.warn(format!("w{i}"));
        }
        assert_eq!(s.warnings.len(), MAX_KEPT_WARNINGS);
        assert_eq!(s.warnings_not_kept, 5);
        assert!(s.to_string().contains("and 5 more warnings"));
    }

    #[test]
    fn skipped_message_names_are_bounded() {
        let mut s = LogStats::default();
        for i in 0..MAX_SKIPPED_NAMES + 10 {
            s.skip_message(&format!("T{i}"));
        }
        s.skip_message("T0");
        assert_eq!(s.skipped_messages.len(), MAX_SKIPPED_NAMES + 1);
        assert_eq!(s.skipped_messages["(other)"], 10);
        assert_eq!(s.skipped_messages["T0"], 2);
    }
}
