use super::super::cdr_types as t;
use super::*;
use crate::geometry::Pose2;

/// ROS 1 serialization, written by hand for the tests (little endian, no alignment).
#[derive(Default)]
struct Ros1(Vec<u8>);

impl Ros1 {
    fn u32(mut self, v: u32) -> Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f32(mut self, v: f32) -> Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn f64(mut self, v: f64) -> Self {
        self.0.extend(v.to_le_bytes());
        self
    }
    fn string(mut self, s: &str) -> Self {
        self = self.u32(s.len() as u32);
        self.0.extend(s.as_bytes());
        self
    }
    fn header(self, sec: u32, nsec: u32, frame: &str) -> Self {
        self.u32(7).u32(sec).u32(nsec).string(frame)
    }
    fn pose(self, x: f64, y: f64, yaw: f64) -> Self {
        let q = t::Quaternion::from_yaw(yaw);
        self.f64(x)
            .f64(y)
            .f64(0.0)
            .f64(q.x)
            .f64(q.y)
            .f64(q.z)
            .f64(q.w)
    }
}

fn ros1_scan(ranges: &[f32]) -> Vec<u8> {
    let mut b = Ros1::default().header(100, 250_000_000, "laser");
    for v in [-2.0f32, 2.0, 0.5, 0.0, 0.1, 0.02, 30.0] {
        b = b.f32(v);
    }
    b = b.u32(ranges.len() as u32);
    for &r in ranges {
        b = b.f32(r);
    }
    b.u32(1).f32(99.0).0
}

fn cdr_scan() -> t::LaserScan {
    t::LaserScan {
        header: t::Header {
            stamp: t::Time {
                sec: 100,
                nanosec: 250_000_000,
            },
            frame_id: "laser".into(),
        },
        angle_min: -2.0,
        angle_max: 2.0,
        angle_increment: 0.5,
        time_increment: 0.0,
        scan_time: 0.1,
        range_min: 0.02,
        range_max: 30.0,
        ranges: vec![1.5, f32::NAN, f32::INFINITY],
        intensities: vec![3.0],
    }
}

fn check_scan(m: &LaserScanMsg) {
    assert_eq!(m.header.frame_id, "laser");
    assert!((m.header.stamp_s() - 100.25).abs() < 1e-9);
    assert_eq!((m.angle_min, m.angle_increment), (-2.0, 0.5));
    assert_eq!((m.range_min, m.range_max), (0.02, 30.0));
    assert_eq!(m.ranges.len(), 3);
    assert_eq!(m.ranges[0], 1.5);
    assert!(m.ranges[1].is_nan() && m.ranges[2].is_infinite());
}

#[test]
fn laser_scan_decodes_from_ros1_and_both_cdr_endiannesses() {
    let ros1 = ros1_scan(&[1.5, f32::NAN, f32::INFINITY]);
    check_scan(&decode_laser_scan(&ros1, Encoding::Ros1, 100).unwrap());
    let le = t::to_cdr(&cdr_scan()).unwrap();
    check_scan(&decode_laser_scan(&le, Encoding::Cdr, 100).unwrap());
    let be = cdr::serialize::<_, _, cdr::CdrBe>(&cdr_scan(), cdr::Infinite).unwrap();
    assert_eq!(be[1], 0, "big-endian encapsulation");
    check_scan(&decode_laser_scan(&be, Encoding::Cdr, 100).unwrap());
}

#[test]
fn laser_scan_with_more_beams_than_the_limit_is_rejected_before_allocating() {
    let mut bytes = ros1_scan(&[]);
    // Announce four billion ranges in a message of a few dozen bytes.
    let count_at = bytes.len() - 12;
    bytes[count_at..count_at + 4].copy_from_slice(&u32::MAX.to_le_bytes());
    let err = decode_laser_scan(&bytes, Encoding::Ros1, 100_000).unwrap_err();
    assert!(
        matches!(
            err,
            WireError::TooLong {
                field: "ranges",
                ..
            }
        ),
        "{err}"
    );
    let three = ros1_scan(&[1.0, 2.0, 3.0]);
    let err = decode_laser_scan(&three, Encoding::Ros1, 2).unwrap_err();
    assert!(err.to_string().contains("ranges announces 3"), "{err}");
}

#[test]
fn truncated_laser_scan_names_the_field_it_ends_in() {
    let bytes = ros1_scan(&[1.0, 2.0]);
    let err = decode_laser_scan(&bytes[..30], Encoding::Ros1, 100).unwrap_err();
    assert!(matches!(err, WireError::Truncated { .. }), "{err}");
    let err = decode_laser_scan(&[0, 7, 0, 0], Encoding::Cdr, 100).unwrap_err();
    assert_eq!(err, WireError::Encapsulation(0, 7));
}

#[test]
fn odometry_decodes_pose_and_frames_from_ros1_and_cdr() {
    let ros1 = Ros1::default()
        .header(5, 0, "odom")
        .string("base_link")
        .pose(1.0, 2.0, 0.5);
    let mut ros1 = ros1.0;
    ros1.extend(vec![0u8; (36 + 6 + 36) * 8]);
    let m = decode_odometry(&ros1, Encoding::Ros1).unwrap();
    assert_eq!(
        (m.header.frame_id.as_str(), m.child_frame_id.as_str()),
        ("odom", "base_link")
    );
    assert!((m.pose.x - 1.0).abs() + (m.pose.y - 2.0).abs() + (m.pose.theta - 0.5).abs() < 1e-12);
    let stamp = t::Time { sec: 5, nanosec: 0 };
    let cdr = t::odometry(stamp, "odom", "base_link", Pose2::new(1.0, 2.0, 0.5));
    let m2 = decode_odometry(&t::to_cdr(&cdr).unwrap(), Encoding::Cdr).unwrap();
    assert_eq!(m2, m);
    let err = decode_odometry(&ros1[..ros1.len() - 8], Encoding::Ros1).unwrap_err();
    assert!(err.to_string().contains("twist"), "{err}");
}

#[test]
fn tf_message_decodes_every_transform_from_ros1_and_cdr() {
    let ros1 = Ros1::default()
        .u32(2)
        .header(1, 0, "odom")
        .string("base_link")
        .pose(1.0, 0.0, 0.1)
        .header(1, 0, "base_link")
        .string("laser")
        .pose(0.2, -0.1, 3.0);
    let m = decode_tf_message(&ros1.0, Encoding::Ros1).unwrap();
    assert_eq!(m.len(), 2);
    assert_eq!(m[1].child_frame_id, "laser");
    assert!((m[1].pose.theta - 3.0).abs() < 1e-12 && (m[1].pose.y + 0.1).abs() < 1e-12);
    let stamp = t::Time { sec: 1, nanosec: 0 };
    let cdr = t::TfMessage {
        transforms: vec![
            t::transform(stamp, "odom", "base_link", Pose2::new(1.0, 0.0, 0.1)),
            t::transform(stamp, "base_link", "laser", Pose2::new(0.2, -0.1, 3.0)),
        ],
    };
    assert_eq!(
        decode_tf_message(&t::to_cdr(&cdr).unwrap(), Encoding::Cdr).unwrap(),
        m
    );
    // A count of a million transforms in 8 bytes is refused, not allocated.
    let err = decode_tf_message(&Ros1::default().u32(1_000_000).u32(0).0, Encoding::Ros1);
    assert!(matches!(err, Err(WireError::TooLong { .. })), "{err:?}");
}

#[test]
fn type_names_of_ros1_and_ros2_give_the_same_kind() {
    assert_eq!(
        MessageKind::of("sensor_msgs/LaserScan"),
        MessageKind::LaserScan
    );
    assert_eq!(
        MessageKind::of("sensor_msgs/msg/LaserScan"),
        MessageKind::LaserScan
    );
    assert_eq!(
        MessageKind::of("nav_msgs/msg/Odometry"),
        MessageKind::Odometry
    );
    assert_eq!(
        MessageKind::of("tf2_msgs/TFMessage"),
        MessageKind::TfMessage
    );
    assert_eq!(MessageKind::of("std_msgs/msg/String"), MessageKind::Other);
}
