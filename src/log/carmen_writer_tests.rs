//! Tests of the CARMEN writer: what it writes, the reader reads back to the same records.

use super::*;
use crate::log::{CarmenReader, ReaderOptions, Record};
use proptest::prelude::*;
use std::io::Cursor;

fn read_back(bytes: &[u8]) -> (Vec<Record>, crate::log::LogStats) {
    let mut r = CarmenReader::new(
        Cursor::new(bytes.to_vec()),
        "written.clf",
        ReaderOptions::default(),
    );
    let records = r
        .by_ref()
        .collect::<Result<Vec<_>, _>>()
        .unwrap_or_else(|e| panic!("{e}\n{}", String::from_utf8_lossy(bytes)));
    (records, r.into_stats())
}

fn scans_of(records: &[Record]) -> Vec<Scan> {
    records
        .iter()
        .filter_map(|r| match r {
            Record::Scan(s) => Some(s.clone()),
            Record::Param(_) => None,
        })
        .collect()
}

fn write_scans(scans: &[Scan]) -> Vec<u8> {
    let mut w = CarmenWriter::new(Vec::new());
    w.write_header().unwrap();
    for s in scans {
        w.write_scan(s).unwrap();
    }
    w.into_inner()
}

/// Equal up to the line number, and the ROBOTLASER1 offset up to rounding (it is recovered
/// as `robot.between(robot ⊕ offset)`).
fn assert_same_scan(a: &Scan, b: &Scan) {
    let mut a = a.clone();
    let mut b = b.clone();
    a.line = 0;
    b.line = 0;
    if a.source == ScanSource::RobotLaser1 {
        let (p, q) = (a.laser_offset, b.laser_offset);
        assert!(
            (p.x - q.x).abs() < 1e-9 && (p.y - q.y).abs() < 1e-9,
            "{p:?} {q:?}"
        );
        assert!(
            crate::wrap_angle(p.theta - q.theta).abs() < 1e-9,
            "{p:?} {q:?}"
        );
        b.laser_offset = a.laser_offset;
    }
    // NaN != NaN: compare ranges bit by bit.
    let bits = |s: &Scan| s.ranges.iter().map(|r| r.to_bits()).collect::<Vec<_>>();
    assert_eq!(bits(&a), bits(&b));
    a.ranges = Default::default();
    b.ranges = Default::default();
    assert_eq!(a, b);
}

fn scan(source: ScanSource, n: usize) -> Scan {
    Scan {
        ranges: (0..n).map(|i| (100 + i * 7) as f64 / 100.0).collect(),
        geometry: LaserGeometry::for_old_format(n, 81.83),
        laser_offset: Pose2::IDENTITY,
        odometry: Pose2::new(1.5, -2.25, 0.75),
        timestamp_s: 976_053_845.237_58,
        logger_timestamp_s: 987.900_296,
        host: "nohost".into(),
        source,
        line: 0,
    }
}

#[test]
fn every_message_type_reads_back_to_the_same_scan() {
    let mut front = scan(ScanSource::Flaser, 180);
    front.laser_offset = Pose2::new(0.04, 0.0, 0.0);
    front.geometry.max_range_m = 50.0;
    let mut front_turned = scan(ScanSource::Flaser, 361);
    front_turned.laser_offset = Pose2::new(0.1, 0.2, 0.3);
    let rear = {
        let mut s = scan(ScanSource::Rlaser, 180);
        s.laser_offset = Pose2::new(-0.2, 0.0, std::f64::consts::PI);
        s
    };
    let mut robot = scan(ScanSource::RobotLaser1, 11);
    robot.geometry = LaserGeometry {
        start_angle_rad: -2.0,
        angle_increment_rad: 0.4,
        max_range_m: 30.0,
    };
    robot.laser_offset = Pose2::new(0.3, -0.05, 0.1);
    let mut raw = robot.clone();
    raw.source = ScanSource::RawLaser(3);
    raw.laser_offset = Pose2::IDENTITY;
    raw.odometry = Pose2::new(-7.0, 3.0, -3.0);
    let mut raw_no_beams = raw.clone();
    raw_no_beams.ranges = Default::default();
    raw_no_beams.source = ScanSource::RawLaser(4);
    let all = [front, front_turned, rear, robot, raw, raw_no_beams];
    let bytes = write_scans(&all);
    let (records, stats) = read_back(&bytes);
    let back = scans_of(&records);
    assert_eq!(back.len(), all.len());
    for (a, b) in all.iter().zip(&back) {
        assert_same_scan(a, b);
    }
    assert_eq!(stats.messages.odom, 2, "one ODOM per RAWLASER");
    assert!(stats.comments >= 5, "header is comments");
    assert_eq!(stats.bad_lines, 0);
}

#[test]
fn read_write_read_gives_identical_records() {
    let log = "\
# a log
PARAM robot_frontlaser_offset 0.04 nohost 0
PARAM robot_use_laser on nohost 0
ODOM 0 0 0 0.1 0 0 1 h 1.01
FLASER 4 1 2 81.83 nan 0.04 0 0 0 0 0 1.1 h 1.11
RAWLASER1 0 -1.5 3 0.5 30 0.01 0 3 1 2 3 0 1.5 h 1.51
ODOM 1 2 1 0.1 0 0 2 h 2.01
RLASER 2 3 4 0 0 3.14 0 0 0 2.1 h 2.11
ROBOTLASER1 0 -1.5 3 0.5 30 0.01 0 3 1 2 3 1 7 1.1 2 0.5 1 2 0.5 0.1 0.2 0 0 0 3 h 3.01
";
    let (first, _) = read_back(log.as_bytes());
    let mut w = CarmenWriter::new(Vec::new());
    w.write_header().unwrap();
    for r in &first {
        match r {
            Record::Scan(s) => w.write_scan(s).unwrap(),
            Record::Param(p) => w.write_param(p).unwrap(),
        }
    }
    let (second, _) = read_back(&w.into_inner());
    assert_eq!(first.len(), second.len());
    for (a, b) in first.iter().zip(&second) {
        match (a, b) {
            (Record::Scan(a), Record::Scan(b)) => assert_same_scan(a, b),
            (Record::Param(a), Record::Param(b)) => assert_eq!(a, b),
            _ => panic!("{a:?} vs {b:?}"),
        }
    }
    let raw = scans_of(&first)[1].clone();
    assert!(
        (raw.odometry.x - 0.5).abs() < 1e-12,
        "interpolated: {:?}",
        raw.odometry
    );
}

#[test]
fn odom_and_param_lines_read_back() {
    let mut w = CarmenWriter::new(Vec::new());
    w.write_param(&Param {
        name: "robot_rearlaser_offset".into(),
        value: "  -0.25 ".into(),
    })
    .unwrap();
    w.write_odom(Pose2::new(1.0, 2.0, 3.0), 0.5, 0.1, 0.0, 10.0, "bot", 10.5)
        .unwrap();
    let bytes = w.into_inner();
    let text = String::from_utf8(bytes.clone()).unwrap();
    assert_eq!(
        text,
        "PARAM robot_rearlaser_offset -0.25 0 nohost 0\nODOM 1 2 3 0.5 0.1 0 10 bot 10.5\n"
    );
    let (records, stats) = read_back(&bytes);
    assert_eq!(stats.messages.odom, 1);
    assert_eq!(
        records,
        vec![Record::Param(Param {
            name: "robot_rearlaser_offset".into(),
            value: "-0.25".into()
        })]
    );
}

#[test]
fn values_the_reader_would_reject_are_not_written() {
    let mut w = CarmenWriter::new(Vec::new());
    let mut s = scan(ScanSource::Flaser, 10);
    s.odometry.x = f64::NAN;
    assert!(w.write_scan(&s).is_err());
    let mut s = scan(ScanSource::Flaser, 10);
    s.host = "two words".into();
    assert!(w.write_scan(&s).is_err());
    let mut s = scan(ScanSource::Flaser, 10);
    s.geometry.start_angle_rad = -1.0;
    let err = w.write_scan(&s).unwrap_err();
    assert!(err.to_string().contains("ROBOTLASER1"), "{err}");
    let s = scan(ScanSource::RawLaser(5), 10);
    assert!(w.write_scan(&s).is_err());
    let p = Param {
        name: "a".into(),
        value: " ".into(),
    };
    assert!(w.write_param(&p).is_err());
    let p = Param {
        name: "robot_frontlaser_offset".into(),
        value: "far".into(),
    };
    assert!(w.write_param(&p).is_err());
    assert!(w.into_inner().is_empty(), "nothing half-written");
}

fn arb_range() -> impl Strategy<Value = f64> {
    prop_oneof![
        20 => (0u32..9000).prop_map(|cm| f64::from(cm) / 100.0),
        1 => Just(f64::NAN),
        1 => Just(f64::INFINITY),
        1 => Just(-1.0),
    ]
}

fn arb_pose(extent_m: f64) -> impl Strategy<Value = Pose2> {
    (
        -extent_m..extent_m,
        -extent_m..extent_m,
        -std::f64::consts::PI..std::f64::consts::PI,
    )
        .prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

fn arb_scan() -> impl Strategy<Value = Scan> {
    let source = prop_oneof![
        Just(ScanSource::Flaser),
        Just(ScanSource::Rlaser),
        Just(ScanSource::RobotLaser1),
        (1u8..=4).prop_map(ScanSource::RawLaser),
    ];
    (
        source,
        prop::collection::vec(arb_range(), 0..40),
        arb_pose(1000.0),
        prop_oneof![Just(Pose2::IDENTITY), arb_pose(0.5)],
        (
            -3.2f64..0.0,
            0.0f64..0.1,
            prop_oneof![Just(81.83), 1.0f64..100.0],
        ),
        (0.0f64..2e9, 0.0f64..1e4),
        "[a-z][a-z0-9_]{0,8}",
    )
        .prop_map(|(source, ranges, odometry, offset, geom, times, host)| {
            let (start, inc, max) = geom;
            let geometry = match source {
                ScanSource::Flaser | ScanSource::Rlaser => {
                    LaserGeometry::for_old_format(ranges.len(), max)
                }
                _ => LaserGeometry {
                    start_angle_rad: start,
                    angle_increment_rad: inc,
                    max_range_m: max,
                },
            };
            let laser_offset = match source {
                ScanSource::RawLaser(_) => Pose2::IDENTITY,
                _ => offset,
            };
            Scan {
                ranges: ranges.into(),
                geometry,
                laser_offset,
                odometry,
                timestamp_s: times.0,
                logger_timestamp_s: times.1,
                host,
                source,
                line: 0,
            }
        })
}

proptest! {
    #[test]
    fn random_scans_read_back_to_the_same_scans(scans in prop::collection::vec(arb_scan(), 1..12)) {
        let bytes = write_scans(&scans);
        let (records, stats) = read_back(&bytes);
        let back = scans_of(&records);
        prop_assert_eq!(back.len(), scans.len());
        for (a, b) in scans.iter().zip(&back) {
            assert_same_scan(a, b);
        }
        prop_assert_eq!(stats.bad_lines, 0);
    }
}
