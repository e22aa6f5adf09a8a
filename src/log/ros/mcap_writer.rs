//! Writing scans as a ROS 2 MCAP bag (zstd chunks, CDR messages, `ros2msg` schemas): each scan
//! becomes a `sensor_msgs/LaserScan` on [`SCAN_TOPIC`], its odometry a `nav_msgs/Odometry` on
//! [`ODOM_TOPIC`] and a `/tf` transform `odom -> base_link`, and the laser's mounting a
//! `/tf_static` transform `base_link -> laser` (again whenever it changes).
//!
//! Each message is stamped with the scan's ipc time; its log time is the scan's logger time,
//! raised where needed so that log times never go backwards (players such as `ros2 bag play`
//! sort by log time, and the scans must come in the order written). Ranges are written as `float32`; a reading with
//! at most 7 significant digits reads back exactly (see `bag_scans`).

use super::cdr_types::{self as t, to_cdr, Time};
use crate::geometry::Pose2;
use crate::log::record::Scan;
use std::collections::BTreeMap;
use std::io::{self, Seek, Write};

/// Topic of the laser scans written.
pub const SCAN_TOPIC: &str = "/scan";
/// Topic of the odometry written.
pub const ODOM_TOPIC: &str = "/odom";
const ODOM_FRAME: &str = "odom";
const BASE_FRAME: &str = "base_link";
const LASER_FRAME: &str = "laser";

const SEP: &str =
    "\n================================================================================\n";
const HEADER_DEF: &str = "MSG: std_msgs/Header\nbuiltin_interfaces/Time stamp\nstring frame_id";
const TIME_DEF: &str = "MSG: builtin_interfaces/Time\nint32 sec\nuint32 nanosec";
const VECTOR3_DEF: &str = "MSG: geometry_msgs/Vector3\nfloat64 x\nfloat64 y\nfloat64 z";
const POINT_DEF: &str = "MSG: geometry_msgs/Point\nfloat64 x\nfloat64 y\nfloat64 z";
const QUATERNION_DEF: &str =
    "MSG: geometry_msgs/Quaternion\nfloat64 x\nfloat64 y\nfloat64 z\nfloat64 w";

fn definition(parts: &[&str]) -> String {
    parts.join(SEP)
}

fn laser_scan_def() -> String {
    definition(&[
        "std_msgs/Header header\nfloat32 angle_min\nfloat32 angle_max\nfloat32 angle_increment\n\
         float32 time_increment\nfloat32 scan_time\nfloat32 range_min\nfloat32 range_max\n\
         float32[] ranges\nfloat32[] intensities",
        HEADER_DEF,
        TIME_DEF,
    ])
}

fn odometry_def() -> String {
    definition(&[
        "std_msgs/Header header\nstring child_frame_id\ngeometry_msgs/PoseWithCovariance pose\n\
         geometry_msgs/TwistWithCovariance twist",
        HEADER_DEF,
        TIME_DEF,
        "MSG: geometry_msgs/PoseWithCovariance\ngeometry_msgs/Pose pose\nfloat64[36] covariance",
        "MSG: geometry_msgs/Pose\ngeometry_msgs/Point position\ngeometry_msgs/Quaternion orientation",
        POINT_DEF,
        QUATERNION_DEF,
        "MSG: geometry_msgs/TwistWithCovariance\ngeometry_msgs/Twist twist\nfloat64[36] covariance",
        "MSG: geometry_msgs/Twist\ngeometry_msgs/Vector3 linear\ngeometry_msgs/Vector3 angular",
        VECTOR3_DEF,
    ])
}

fn tf_message_def() -> String {
    definition(&[
        "geometry_msgs/TransformStamped[] transforms",
        "MSG: geometry_msgs/TransformStamped\nstd_msgs/Header header\nstring child_frame_id\n\
         geometry_msgs/Transform transform",
        HEADER_DEF,
        TIME_DEF,
        "MSG: geometry_msgs/Transform\ngeometry_msgs/Vector3 translation\ngeometry_msgs/Quaternion rotation",
        VECTOR3_DEF,
        QUATERNION_DEF,
    ])
}

fn io_error(e: impl std::fmt::Display) -> io::Error {
    io::Error::other(format!("writing MCAP: {e}"))
}

fn invalid(msg: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidInput, msg)
}

/// Writes scans as a ROS 2 MCAP bag; call [`McapWriter::finish`] at the end (the summary
/// and footer are written then).
pub struct McapWriter<W: Write + Seek> {
    w: mcap::Writer<W>,
    channels: [u16; 4],
    sequence: u32,
    last_log_ns: u64,
    mount: Option<Pose2>,
}

impl<W: Write + Seek> McapWriter<W> {
    /// A writer into `w`, with the four channels declared.
    pub fn new(w: W) -> io::Result<Self> {
        let mut w = mcap::WriteOptions::new()
            .compression(Some(mcap::Compression::Zstd))
            .profile("ros2")
            .library("gridslam")
            .create(w)
            .map_err(io_error)?;
        let mut channel = |topic: &str, type_name: &str, def: String| -> io::Result<u16> {
            let schema = w
                .add_schema(type_name, "ros2msg", def.as_bytes())
                .map_err(io_error)?;
            w.add_channel(schema, topic, "cdr", &BTreeMap::new())
                .map_err(io_error)
        };
        let tf = tf_message_def();
        let channels = [
            channel(SCAN_TOPIC, "sensor_msgs/msg/LaserScan", laser_scan_def())?,
            channel(ODOM_TOPIC, "nav_msgs/msg/Odometry", odometry_def())?,
            channel("/tf", "tf2_msgs/msg/TFMessage", tf.clone())?,
            channel("/tf_static", "tf2_msgs/msg/TFMessage", tf)?,
        ];
        Ok(McapWriter {
            w,
            channels,
            sequence: 0,
            last_log_ns: 0,
            mount: None,
        })
    }

    fn put(&mut self, channel: usize, log_ns: u64, publish_ns: u64, data: &[u8]) -> io::Result<()> {
        self.sequence = self.sequence.wrapping_add(1);
        let header = mcap::records::MessageHeader {
            channel_id: self.channels[channel],
            sequence: self.sequence,
            log_time: log_ns,
            publish_time: publish_ns,
        };
        self.w
            .write_to_known_channel(&header, data)
            .map_err(io_error)
    }

    /// Writes one scan with its odometry (and the mounting, if it is new).
    pub fn write_scan(&mut self, scan: &Scan) -> io::Result<()> {
        let stamp = Time::from_seconds(scan.timestamp_s).ok_or_else(|| {
            invalid(format!(
                "scan time {} s is not a ROS time",
                scan.timestamp_s
            ))
        })?;
        let log_ns = Time::from_seconds(scan.logger_timestamp_s)
            .map_or(stamp.as_nanos(), Time::as_nanos)
            .max(self.last_log_ns);
        self.last_log_ns = log_ns;
        let publish_ns = stamp.as_nanos();
        if self.mount != Some(scan.laser_offset) {
            let m = t::TfMessage {
                transforms: vec![t::transform(
                    stamp,
                    BASE_FRAME,
                    LASER_FRAME,
                    scan.laser_offset,
                )],
            };
            self.put(3, log_ns, publish_ns, &to_cdr(&m).map_err(io_error)?)?;
            self.mount = Some(scan.laser_offset);
        }
        let odom = t::TfMessage {
            transforms: vec![t::transform(stamp, ODOM_FRAME, BASE_FRAME, scan.odometry)],
        };
        self.put(2, log_ns, publish_ns, &to_cdr(&odom).map_err(io_error)?)?;
        let odometry = t::odometry(stamp, ODOM_FRAME, BASE_FRAME, scan.odometry);
        self.put(1, log_ns, publish_ns, &to_cdr(&odometry).map_err(io_error)?)?;
        let g = scan.geometry;
        let n = scan.ranges.len();
        let laser = t::LaserScan {
            header: t::Header {
                stamp,
                frame_id: LASER_FRAME.into(),
            },
            angle_min: g.start_angle_rad as f32,
            angle_max: g.beam_angle(n.saturating_sub(1)) as f32,
            angle_increment: g.angle_increment_rad as f32,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: 0.0,
            range_max: g.max_range_m as f32,
            ranges: scan.ranges.iter().map(|r| r as f32).collect(),
            intensities: Vec::new(),
        };
        self.put(0, log_ns, publish_ns, &to_cdr(&laser).map_err(io_error)?)
    }

    /// Writes the summary and footer; returns the inner writer.
    pub fn finish(mut self) -> io::Result<W> {
        self.w.finish().map_err(io_error)?;
        Ok(self.w.into_inner())
    }
}

/// `scans` as the bytes of a ROS 2 MCAP bag (see [`McapWriter`]).
pub fn write_mcap(scans: &[Scan]) -> io::Result<Vec<u8>> {
    let mut w = McapWriter::new(io::Cursor::new(Vec::new()))?;
    for s in scans {
        w.write_scan(s)?;
    }
    Ok(w.finish()?.into_inner())
}
