//! The ROS 2 message types gridslam writes, as serde structs in field order, serialized to CDR
//! with the `cdr` crate (only for writing: see `wire.rs` for why reading is hand-written).

use serde::ser::{Serialize, SerializeTuple, Serializer};

/// `builtin_interfaces/Time`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Time {
    /// Whole seconds.
    pub sec: i32,
    /// Nanoseconds.
    pub nanosec: u32,
}

impl Time {
    /// The time nearest `t_s` seconds, nanoseconds rounded; `None` outside `i32` seconds.
    pub fn from_seconds(t_s: f64) -> Option<Time> {
        let sec = t_s.floor();
        let mut nanosec = ((t_s - sec) * 1e9).round();
        let mut sec = sec;
        if nanosec >= 1e9 {
            sec += 1.0;
            nanosec -= 1e9;
        }
        let ok = sec.is_finite() && sec >= f64::from(i32::MIN) && sec <= f64::from(i32::MAX);
        ok.then_some(Time {
            sec: sec as i32,
            nanosec: nanosec as u32,
        })
    }

    /// Nanoseconds since the epoch (MCAP log time); 0 for times before it.
    pub fn as_nanos(self) -> u64 {
        u64::try_from(self.sec).unwrap_or(0) * 1_000_000_000 + u64::from(self.nanosec)
    }
}

/// `std_msgs/Header`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Header {
    /// Stamp.
    pub stamp: Time,
    /// Frame.
    pub frame_id: String,
}

/// `sensor_msgs/LaserScan`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct LaserScan {
    /// Stamp and laser frame.
    pub header: Header,
    /// First beam's angle, rad.
    pub angle_min: f32,
    /// Last beam's angle, rad.
    pub angle_max: f32,
    /// Angle between beams, rad.
    pub angle_increment: f32,
    /// Time between beams, s.
    pub time_increment: f32,
    /// Time between scans, s.
    pub scan_time: f32,
    /// Shortest valid range, m.
    pub range_min: f32,
    /// Longest valid range, m.
    pub range_max: f32,
    /// Ranges, m.
    pub ranges: Vec<f32>,
    /// Intensities (none written).
    pub intensities: Vec<f32>,
}

/// `geometry_msgs/Vector3` (and `Point`).
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Vector3 {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
}

/// `geometry_msgs/Quaternion`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Quaternion {
    /// x.
    pub x: f64,
    /// y.
    pub y: f64,
    /// z.
    pub z: f64,
    /// w.
    pub w: f64,
}

impl Quaternion {
    /// The rotation by `yaw` about z.
    pub fn from_yaw(yaw: f64) -> Quaternion {
        let (s, c) = (0.5 * yaw).sin_cos();
        Quaternion {
            x: 0.0,
            y: 0.0,
            z: s,
            w: c,
        }
    }
}

/// A `float64[36]` covariance (serde has no arrays beyond 32).
#[derive(Debug, Clone, Copy)]
pub struct Covariance(pub [f64; 36]);

impl Serialize for Covariance {
    fn serialize<S: Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        let mut t = s.serialize_tuple(36)?;
        for v in &self.0 {
            t.serialize_element(v)?;
        }
        t.end()
    }
}

/// `geometry_msgs/Pose`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Pose {
    /// Position.
    pub position: Vector3,
    /// Orientation.
    pub orientation: Quaternion,
}

/// `geometry_msgs/PoseWithCovariance`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct PoseWithCovariance {
    /// Pose.
    pub pose: Pose,
    /// Covariance (zeros written).
    pub covariance: Covariance,
}

/// `geometry_msgs/TwistWithCovariance`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct TwistWithCovariance {
    /// Linear velocity.
    pub linear: Vector3,
    /// Angular velocity.
    pub angular: Vector3,
    /// Covariance (zeros written).
    pub covariance: Covariance,
}

/// `nav_msgs/Odometry`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct Odometry {
    /// Stamp and odometry frame.
    pub header: Header,
    /// Robot frame.
    pub child_frame_id: String,
    /// Pose of the robot frame.
    pub pose: PoseWithCovariance,
    /// Velocity (zeros written).
    pub twist: TwistWithCovariance,
}

/// `geometry_msgs/Transform`.
#[derive(Debug, Clone, Copy, serde::Serialize)]
pub struct Transform {
    /// Translation.
    pub translation: Vector3,
    /// Rotation.
    pub rotation: Quaternion,
}

/// `geometry_msgs/TransformStamped`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TransformStamped {
    /// Stamp and parent frame.
    pub header: Header,
    /// Child frame.
    pub child_frame_id: String,
    /// Pose of the child in the parent.
    pub transform: Transform,
}

/// `tf2_msgs/TFMessage`.
#[derive(Debug, Clone, serde::Serialize)]
pub struct TfMessage {
    /// Transforms.
    pub transforms: Vec<TransformStamped>,
}

/// The planar `pose` as a 3D pose (z = 0, rotation about z).
pub fn pose3(pose: crate::geometry::Pose2) -> Pose {
    Pose {
        position: Vector3 {
            x: pose.x,
            y: pose.y,
            z: 0.0,
        },
        orientation: Quaternion::from_yaw(pose.theta),
    }
}

/// A transform of `child` in `parent` at `stamp`.
pub fn transform(
    stamp: Time,
    parent: &str,
    child: &str,
    pose: crate::geometry::Pose2,
) -> TransformStamped {
    let p = pose3(pose);
    TransformStamped {
        header: Header {
            stamp,
            frame_id: parent.to_string(),
        },
        child_frame_id: child.to_string(),
        transform: Transform {
            translation: p.position,
            rotation: p.orientation,
        },
    }
}

/// An odometry message: `child` at `pose` in `parent` at `stamp`, zero velocity and
/// covariances.
pub fn odometry(stamp: Time, parent: &str, child: &str, pose: crate::geometry::Pose2) -> Odometry {
    let zero = Vector3 {
        x: 0.0,
        y: 0.0,
        z: 0.0,
    };
    Odometry {
        header: Header {
            stamp,
            frame_id: parent.to_string(),
        },
        child_frame_id: child.to_string(),
        pose: PoseWithCovariance {
            pose: pose3(pose),
            covariance: Covariance([0.0; 36]),
        },
        twist: TwistWithCovariance {
            linear: zero,
            angular: zero,
            covariance: Covariance([0.0; 36]),
        },
    }
}

/// `value` as CDR, little endian, with its encapsulation header.
pub fn to_cdr<T: Serialize>(value: &T) -> Result<Vec<u8>, cdr::Error> {
    cdr::serialize::<_, _, cdr::CdrLe>(value, cdr::Infinite)
}
