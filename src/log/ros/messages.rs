//! The three message types gridslam reads from bags, decoded from either wire format:
//! `sensor_msgs/LaserScan`, `nav_msgs/Odometry` and `tf2_msgs/TFMessage`.

use super::wire::{Encoding, Header, Wire, WireError};
use crate::geometry::Pose2;

/// The message types gridslam understands, by their type names (ROS 1 `pkg/Name` or ROS 2
/// `pkg/msg/Name`).
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum MessageKind {
    /// `sensor_msgs/LaserScan`.
    LaserScan,
    /// `nav_msgs/Odometry`.
    Odometry,
    /// `tf2_msgs/TFMessage`.
    TfMessage,
    /// Anything else (counted, not decoded).
    Other,
}

impl MessageKind {
    /// The kind of a type name.
    pub fn of(type_name: &str) -> MessageKind {
        match normalized_type(type_name).as_str() {
            "sensor_msgs/LaserScan" => MessageKind::LaserScan,
            "nav_msgs/Odometry" => MessageKind::Odometry,
            "tf2_msgs/TFMessage" => MessageKind::TfMessage,
            _ => MessageKind::Other,
        }
    }
}

/// `pkg/msg/Name` as `pkg/Name`; other names unchanged.
pub fn normalized_type(type_name: &str) -> String {
    match type_name.split('/').collect::<Vec<_>>().as_slice() {
        [pkg, "msg", name] => format!("{pkg}/{name}"),
        _ => type_name.to_string(),
    }
}

/// A `sensor_msgs/LaserScan` without its intensities (ignored), time increment and scan time.
#[derive(Debug, Clone, PartialEq)]
pub struct LaserScanMsg {
    /// Stamp (time of the first beam) and laser frame.
    pub header: Header,
    /// Angle of the first beam, rad.
    pub angle_min: f32,
    /// Angle of the last beam, rad.
    pub angle_max: f32,
    /// Angle between beams, rad (negative for an upside-down laser).
    pub angle_increment: f32,
    /// Shortest valid range, m.
    pub range_min: f32,
    /// Longest valid range, m.
    pub range_max: f32,
    /// The ranges, m.
    pub ranges: Vec<f32>,
}

/// A stamped planar pose: a `nav_msgs/Odometry`'s pose or one transform of a `TFMessage`.
#[derive(Debug, Clone, PartialEq)]
pub struct StampedPose {
    /// Stamp and parent frame.
    pub header: Header,
    /// The frame whose pose it is.
    pub child_frame_id: String,
    /// x, y and the yaw of the quaternion (roll and pitch are dropped: the maps are planar).
    pub pose: Pose2,
}

/// Yaw of the quaternion `(x, y, z, w)`, rad.
pub fn yaw_of_quaternion(x: f64, y: f64, z: f64, w: f64) -> f64 {
    (2.0 * (w * z + x * y)).atan2(1.0 - 2.0 * (y * y + z * z))
}

fn planar_pose(w: &mut Wire<'_>, what: [&'static str; 2]) -> Result<Pose2, WireError> {
    let x = w.f64(what[0])?;
    let y = w.f64(what[0])?;
    w.f64(what[0])?;
    let (qx, qy, qz, qw) = (
        w.f64(what[1])?,
        w.f64(what[1])?,
        w.f64(what[1])?,
        w.f64(what[1])?,
    );
    Ok(Pose2::new(x, y, yaw_of_quaternion(qx, qy, qz, qw)))
}

/// Decodes a `LaserScan`; more than `max_beams` ranges is an error before any allocation.
pub fn decode_laser_scan(
    data: &[u8],
    encoding: Encoding,
    max_beams: usize,
) -> Result<LaserScanMsg, WireError> {
    let mut w = Wire::new(data, encoding)?;
    let header = w.header()?;
    let angle_min = w.f32("angle_min")?;
    let angle_max = w.f32("angle_max")?;
    let angle_increment = w.f32("angle_increment")?;
    w.f32("time_increment")?;
    w.f32("scan_time")?;
    let range_min = w.f32("range_min")?;
    let range_max = w.f32("range_max")?;
    let ranges = w.f32_array(max_beams as u64, "ranges")?;
    w.skip_f32_array("intensities")?;
    Ok(LaserScanMsg {
        header,
        angle_min,
        angle_max,
        angle_increment,
        range_min,
        range_max,
        ranges,
    })
}

/// Decodes a `nav_msgs/Odometry` (its pose; covariances and twist are skipped).
pub fn decode_odometry(data: &[u8], encoding: Encoding) -> Result<StampedPose, WireError> {
    let mut w = Wire::new(data, encoding)?;
    let header = w.header()?;
    let child_frame_id = w.string("child_frame_id")?;
    let pose = planar_pose(&mut w, ["pose.position", "pose.orientation"])?;
    w.skip_f64s(36, "pose.covariance")?;
    w.skip_f64s(6 + 36, "twist")?;
    Ok(StampedPose {
        header,
        child_frame_id,
        pose,
    })
}

/// Smallest encoding of one `geometry_msgs/TransformStamped`, bytes (bounds the count).
const MIN_TRANSFORM_BYTES: usize = 4 + 4 + 4 + 4 + 7 * 8;

/// Decodes a `tf2_msgs/TFMessage` into its transforms (parent = `header.frame_id`).
pub fn decode_tf_message(data: &[u8], encoding: Encoding) -> Result<Vec<StampedPose>, WireError> {
    let mut w = Wire::new(data, encoding)?;
    let n = w.count(MIN_TRANSFORM_BYTES, u64::MAX, "transforms")?;
    (0..n)
        .map(|_| {
            let header = w.header()?;
            let child_frame_id = w.string("child_frame_id")?;
            let pose = planar_pose(&mut w, ["transform.translation", "transform.rotation"])?;
            Ok(StampedPose {
                header,
                child_frame_id,
                pose,
            })
        })
        .collect()
}

#[cfg(test)]
#[path = "messages_tests.rs"]
mod tests;
