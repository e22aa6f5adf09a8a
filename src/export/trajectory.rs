//! Trajectories in the TUM format read by `evo`: one pose per line,
//! `timestamp tx ty tz qx qy qz qw`, single spaces, `#` comments.
//!
//! A planar pose is written with `tz = qx = qy = 0`, `qz = sin(θ/2)`, `qw = cos(θ/2)`.
//! Precision: timestamps with 6 decimals (the CARMEN logs' microseconds), positions with
//! 6 decimals (1 µm), quaternion components with 9 decimals (≈ 1e-9 rad). Reading accepts
//! general quaternions and keeps their yaw; `tz` and roll/pitch are dropped.

use super::atomic::write_atomically;
use super::error::ExportError;
use crate::geometry::Pose2;
use serde::{Deserialize, Serialize};
use std::fs::File;
use std::io::{self, BufRead, BufReader, Write};
use std::path::Path;

/// The header line [`format_tum`] writes first.
pub const TUM_HEADER: &str = "# gridslam trajectory: timestamp tx ty tz qx qy qz qw";

/// A pose with the time it was taken at.
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
pub struct StampedPose {
    /// Time in seconds (for CARMEN logs: the scan's ipc timestamp).
    pub timestamp_s: f64,
    /// The robot's pose at that time.
    pub pose: Pose2,
}

/// Pairs each scan with its pose in `trajectory`, matched by timestamp (to the
/// microsecond, as the logs write them; the first pose with a timestamp wins). Scans
/// without a pose are left out; returns the kept scans and their poses.
pub fn poses_for_scans(
    scans: Vec<crate::log::Scan>,
    trajectory: &[StampedPose],
) -> (Vec<crate::log::Scan>, Vec<Pose2>) {
    let key = |t: f64| (t * 1e6).round() as i64;
    let mut by_time = std::collections::HashMap::new();
    for p in trajectory {
        by_time.entry(key(p.timestamp_s)).or_insert(p.pose);
    }
    scans
        .into_iter()
        .filter_map(|s| {
            let pose = *by_time.get(&key(s.timestamp_s))?;
            Some((s, pose))
        })
        .unzip()
}

/// The index and a description of the first pose with a non-finite value.
fn first_non_finite(poses: &[StampedPose]) -> Option<(usize, String)> {
    poses
        .iter()
        .position(|p| !(p.timestamp_s.is_finite() && p.pose.is_finite()))
        .map(|i| {
            let p = poses[i];
            (
                i,
                format!(
                    "has a non-finite value (t = {}, x = {}, y = {}, theta = {}); TUM files \
                     hold numbers only",
                    p.timestamp_s, p.pose.x, p.pose.y, p.pose.theta
                ),
            )
        })
}

/// Writes `poses` as TUM text to `w`: the [`TUM_HEADER`] line, then one line per pose.
///
/// Fails with `InvalidInput` (writing nothing) when a pose or timestamp is not finite.
pub fn format_tum(w: &mut dyn Write, poses: &[StampedPose]) -> io::Result<()> {
    if let Some((i, why)) = first_non_finite(poses) {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            format!("pose {i} {why}"),
        ));
    }
    writeln!(w, "{TUM_HEADER}")?;
    for p in poses {
        let (qz, qw) = (p.pose.theta / 2.0).sin_cos();
        // `+ 0.0` turns -0.0 into 0.0 so no "-0.000000" appears for an exact zero.
        writeln!(
            w,
            "{:.6} {:.6} {:.6} 0 0 0 {:.9} {:.9}",
            p.timestamp_s + 0.0,
            p.pose.x + 0.0,
            p.pose.y + 0.0,
            qz + 0.0,
            qw + 0.0
        )?;
    }
    Ok(())
}

/// Writes `poses` to `path` in TUM format (see [`format_tum`]), atomically.
pub fn write_tum(path: &Path, poses: &[StampedPose]) -> Result<(), ExportError> {
    if let Some((i, why)) = first_non_finite(poses) {
        return Err(ExportError::invalid(path, format!("pose {i}"), why));
    }
    write_atomically(path, |w| format_tum(w, poses))
}

/// Reads a TUM trajectory file. Blank lines and `#` comments (whole-line or trailing) are
/// skipped; fields may be separated by any whitespace. Errors name the file and line.
pub fn read_tum(path: &Path) -> Result<Vec<StampedPose>, ExportError> {
    let file = File::open(path).map_err(|e| ExportError::io(path, "open", e))?;
    parse_tum(BufReader::new(file), path)
}

/// Parses TUM text from `r`; `path` is used in error messages only.
pub fn parse_tum(r: impl BufRead, path: &Path) -> Result<Vec<StampedPose>, ExportError> {
    const NAMES: [&str; 8] = ["timestamp", "tx", "ty", "tz", "qx", "qy", "qz", "qw"];
    let mut poses = Vec::new();
    for (i, line) in r.lines().enumerate() {
        let line_no = i + 1;
        let line = line.map_err(|e| {
            if e.kind() == io::ErrorKind::InvalidData {
                ExportError::syntax(path, line_no, "not UTF-8 text")
            } else {
                ExportError::io(path, "read", e)
            }
        })?;
        let content = line.split('#').next().unwrap_or("").trim();
        if content.is_empty() {
            continue;
        }
        let fields: Vec<&str> = content.split_whitespace().collect();
        if fields.len() != 8 {
            return Err(ExportError::syntax(
                path,
                line_no,
                format!(
                    "expected 8 numbers (timestamp tx ty tz qx qy qz qw), found {} field(s)",
                    fields.len()
                ),
            ));
        }
        let mut v = [0.0f64; 8];
        for (k, (slot, field)) in v.iter_mut().zip(&fields).enumerate() {
            *slot = field
                .parse::<f64>()
                .ok()
                .filter(|x| x.is_finite())
                .ok_or_else(|| {
                    ExportError::syntax(
                        path,
                        line_no,
                        format!(
                            "{} (field {}) is not a finite number: '{field}'",
                            NAMES[k],
                            k + 1
                        ),
                    )
                })?;
        }
        let [t, x, y, _z, qx, qy, qz, qw] = v;
        let norm = (qx * qx + qy * qy + qz * qz + qw * qw).sqrt();
        if norm < 1e-9 {
            return Err(ExportError::syntax(
                path,
                line_no,
                "the quaternion (qx qy qz qw) has zero length",
            ));
        }
        let (qx, qy, qz, qw) = (qx / norm, qy / norm, qz / norm, qw / norm);
        let yaw = (2.0 * (qw * qz + qx * qy)).atan2(1.0 - 2.0 * (qy * qy + qz * qz));
        poses.push(StampedPose {
            timestamp_s: t,
            pose: Pose2::new(x, y, yaw),
        });
    }
    Ok(poses)
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::geometry::wrap_angle;
    use std::f64::consts::PI;
    use std::fs;

    fn sample() -> Vec<StampedPose> {
        [
            (976052857.151545, 0.0, 0.0, 0.0),
            (976052857.352001, 1.234_567_4, -2.5, PI),
            (976052857.552, -1e3 / 7.0, 33.333_333_3, -PI + 1e-7),
            (976052858.0, 5.0, 6.0, -1.2345678),
            (976052858.2, 1e-9, -1e-9, 3.0),
        ]
        .into_iter()
        .map(|(t, x, y, th)| StampedPose {
            timestamp_s: t,
            pose: Pose2::new(x, y, th),
        })
        .collect()
    }

    #[test]
    fn written_trajectory_reads_back_within_a_micrometre_and_microradian() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.tum");
        let poses = sample();
        write_tum(&path, &poses).unwrap();
        let back = read_tum(&path).unwrap();
        assert_eq!(back.len(), poses.len());
        for (a, b) in poses.iter().zip(&back) {
            assert!((a.timestamp_s - b.timestamp_s).abs() < 1e-6, "{a:?} {b:?}");
            assert!((a.pose.x - b.pose.x).abs() <= 1e-6, "{a:?} {b:?}");
            assert!((a.pose.y - b.pose.y).abs() <= 1e-6, "{a:?} {b:?}");
            assert!(
                wrap_angle(a.pose.theta - b.pose.theta).abs() <= 1e-6,
                "{a:?} {b:?}"
            );
        }
    }

    #[test]
    fn lines_follow_tum_layout_with_planar_quaternion() {
        let mut out = Vec::new();
        let p = StampedPose {
            timestamp_s: 12.5,
            pose: Pose2::new(1.0, -2.0, std::f64::consts::FRAC_PI_2),
        };
        format_tum(&mut out, &[p]).unwrap();
        let text = String::from_utf8(out).unwrap();
        let mut lines = text.lines();
        assert_eq!(lines.next(), Some(TUM_HEADER));
        assert_eq!(
            lines.next(),
            Some("12.500000 1.000000 -2.000000 0 0 0 0.707106781 0.707106781")
        );
        assert_eq!(lines.next(), None);
    }

    #[test]
    fn general_quaternions_comments_and_spacing_are_accepted() {
        // Yaw 0.8 combined with a small roll: yaw survives.
        let (r, y) = (0.1f64, 0.8f64);
        let (sr, cr) = (r / 2.0).sin_cos();
        let (sy, cy) = (y / 2.0).sin_cos();
        let (qw, qx, qy, qz) = (cr * cy, sr * cy, sr * sy, cr * sy); // q_yaw * q_roll
        let text = format!(
            "# header\n\n  1.0\t2.0  3.0 0.5 {qx} {qy} {qz} {qw}  # trailing\n2 0 0 0 0 0 0 2\n"
        );
        let poses = parse_tum(text.as_bytes(), Path::new("x.tum")).unwrap();
        assert_eq!(poses.len(), 2);
        assert!((poses[0].pose.theta - 0.8).abs() < 1e-12, "{:?}", poses[0]);
        assert_eq!((poses[0].pose.x, poses[0].pose.y), (2.0, 3.0));
        assert_eq!(poses[1].pose, Pose2::new(0.0, 0.0, 0.0)); // unnormalised identity
    }

    #[test]
    fn malformed_line_is_rejected_with_file_and_line_number() {
        let text = "# c\n1 0 0 0 0 0 0 1\n2 0 0 0 0 0 1\n";
        let msg = parse_tum(text.as_bytes(), Path::new("run/t.tum"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("'run/t.tum' line 3") && msg.contains("found 7"),
            "{msg}"
        );
        let text = "1 0 0 0 0 0 0 1\n2 0 abc 0 0 0 0 1\n";
        let msg = parse_tum(text.as_bytes(), Path::new("t.tum"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("line 2") && msg.contains("ty") && msg.contains("abc"),
            "{msg}"
        );
        let text = "1 0 0 0 0 0 0 0\n";
        let msg = parse_tum(text.as_bytes(), Path::new("t.tum"))
            .unwrap_err()
            .to_string();
        assert!(
            msg.contains("line 1") && msg.contains("zero length"),
            "{msg}"
        );
        let text = "1 nan 0 0 0 0 0 1\n";
        assert!(parse_tum(text.as_bytes(), Path::new("t.tum")).is_err());
    }

    #[test]
    fn non_finite_pose_is_refused_and_nothing_is_written() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("t.tum");
        let mut poses = sample();
        poses[2].pose.x = f64::NAN;
        let msg = write_tum(&path, &poses).unwrap_err().to_string();
        assert!(msg.contains("pose 2") && msg.contains("t.tum"), "{msg}");
        assert!(!path.exists());
        let mut out = Vec::new();
        assert!(format_tum(&mut out, &poses).is_err());
        assert!(out.is_empty());
    }

    #[test]
    fn missing_file_error_names_it() {
        let dir = tempfile::tempdir().unwrap();
        let msg = read_tum(&dir.path().join("none.tum"))
            .unwrap_err()
            .to_string();
        assert!(msg.contains("none.tum"), "{msg}");
        fs::write(dir.path().join("empty.tum"), "").unwrap();
        assert!(read_tum(&dir.path().join("empty.tum")).unwrap().is_empty());
    }
}
