//! ROS bags as input: the fixtures under tests/data (made by tests/data/make_bags.py with the
//! independent writer `rosbags`) read to the same scans and map to the same trajectory as the
//! CARMEN log of the same data; CARMEN -> MCAP -> CARMEN keeps every range and pose; bad bags
//! give errors naming file, topic and message.

use gridslam::filter::MapperConfig;
use gridslam::log::ros::cdr_types as t;
use gridslam::log::ros::{write_mcap, BagOptions, RosError};
use gridslam::log::{read_all, read_log, LogError, ReaderOptions, Scan};
use gridslam::slam::map_scans;
use gridslam::Pose2;
use std::collections::BTreeMap;
use std::path::{Path, PathBuf};

fn data(name: &str) -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

fn read(path: &Path, bag: &BagOptions) -> Result<Vec<Scan>, Box<LogError>> {
    read_log(path, &ReaderOptions::default(), bag)
        .map(|(s, _, _)| s)
        .map_err(Box::new)
}

fn read_ok(path: &Path, bag: &BagOptions) -> Vec<Scan> {
    read(path, bag).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

fn err_text(path: &Path, bag: &BagOptions) -> String {
    match read(path, bag) {
        Ok(s) => panic!(
            "{} read {} scans, expected an error",
            path.display(),
            s.len()
        ),
        Err(e) => e.to_string(),
    }
}

fn close(a: Pose2, b: Pose2, tol: f64) -> bool {
    (a.x - b.x).abs() <= tol && (a.y - b.y).abs() <= tol && (a.theta - b.theta).abs() <= tol
}

/// Same beams bit for bit, same geometry, poses and stamps within `tol`.
fn assert_same_scans(got: &[Scan], want: &[Scan], tol: f64, what: &str) {
    assert_eq!(got.len(), want.len(), "{what}: scan count");
    for (i, (g, w)) in got.iter().zip(want).enumerate() {
        assert_eq!(g.ranges.len(), w.ranges.len(), "{what}: scan {i} beams");
        for (a, b) in g.ranges.iter().zip(&w.ranges) {
            assert!(
                a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan()),
                "{what}: scan {i}: {a} vs {b}"
            );
        }
        assert_eq!(g.geometry, w.geometry, "{what}: scan {i} geometry");
        assert!(
            close(g.odometry, w.odometry, tol),
            "{what}: scan {i} odometry {:?} vs {:?}",
            g.odometry,
            w.odometry
        );
        assert!(
            close(g.laser_offset, w.laser_offset, tol),
            "{what}: scan {i} mounting {:?} vs {:?}",
            g.laser_offset,
            w.laser_offset
        );
        assert!(
            (g.timestamp_s - w.timestamp_s).abs() < 1e-6,
            "{what}: scan {i} stamp"
        );
    }
}

#[test]
fn every_fixture_bag_reads_to_the_scans_of_its_carmen_log() {
    let (carmen, _, _) = read_all(&data("office_short.clf"), &ReaderOptions::default()).unwrap();
    assert_eq!(carmen.len(), 300);
    // 270 degree laser, mounted off-centre, odometry on /tf only.
    assert_eq!(carmen[0].ranges.len(), 270);
    assert!(carmen[0].laser_offset.translation_norm() > 0.2);
    for bag in [
        "office_tf.bag",
        "office_tf_mcap",
        "office_tf_db3",
        "office_tf_mcap/office_tf_mcap.mcap",
    ] {
        let scans = read_ok(&data(bag), &BagOptions::default());
        assert_same_scans(&scans, &carmen, 1e-12, bag);
    }
}

#[test]
fn a_fixture_bag_maps_to_the_trajectory_of_its_carmen_log() {
    let (carmen, _, _) = read_all(&data("office_short.clf"), &ReaderOptions::default()).unwrap();
    let bag = read_ok(&data("office_tf_mcap"), &BagOptions::default());
    let cfg = MapperConfig {
        particles: 8,
        ..MapperConfig::default()
    };
    let a = map_scans(&carmen, &cfg, 0.05, &mut |_| {}).unwrap();
    let b = map_scans(&bag, &cfg, 0.05, &mut |_| {}).unwrap();
    assert_eq!(a.poses.len(), b.poses.len());
    for (p, q) in a.poses.iter().zip(&b.poses) {
        assert!(close(*p, *q, 1e-9), "{p:?} vs {q:?}");
    }
}

#[test]
fn odometry_topic_and_lz4_chunks_read_like_tf_and_bz2() {
    let opts = BagOptions {
        scan_topic: Some("/scan".into()),
        odom_topic: Some("/odom".into()),
        ..BagOptions::default()
    };
    let from_odom = read_ok(&data("office_odom_lz4.bag"), &opts);
    let from_tf = read_ok(&data("office_tf.bag"), &BagOptions::default());
    assert_eq!(from_odom.len(), from_tf.len());
    for (a, b) in from_odom.iter().zip(&from_tf) {
        // 180 beams at base_link against the same beams padded to 270 and mounted.
        assert_eq!(
            a.ranges,
            b.ranges.iter().skip(45).take(180).collect::<Vec<f64>>()
        );
        assert_eq!(a.laser_offset, Pose2::IDENTITY);
        assert!(close(a.odometry, b.odometry, 1e-12));
        assert!((a.geometry.start_angle_rad - (-90f64).to_radians()).abs() < 1e-15);
    }
    let tiny = [
        "tiny_none.bag",
        "tiny_bz2.bag",
        "tiny_lz4.bag",
        "tiny_mcap",
        "tiny_db3",
    ];
    let first = read_ok(&data(tiny[0]), &BagOptions::default());
    assert_eq!(first.len(), 6);
    for name in &tiny[1..] {
        assert_same_scans(
            &read_ok(&data(name), &BagOptions::default()),
            &first,
            0.0,
            name,
        );
    }
}

#[test]
fn several_laser_topics_need_scan_topic_and_the_error_lists_them() {
    let msg = err_text(&data("office_odom_lz4.bag"), &BagOptions::default());
    assert!(
        msg.contains("/scan, /scan_rear") && msg.contains("--scan-topic"),
        "{msg}"
    );
    let opts = BagOptions {
        scan_topic: Some("/laser".into()),
        ..BagOptions::default()
    };
    let msg = err_text(&data("office_odom_lz4.bag"), &opts);
    assert!(
        msg.contains("no topic /laser") && msg.contains("/scan, /scan_rear"),
        "{msg}"
    );
}

#[test]
fn a_topic_of_the_wrong_type_is_an_error_naming_both_types() {
    let opts = BagOptions {
        scan_topic: Some("/odom".into()),
        ..BagOptions::default()
    };
    let msg = err_text(&data("office_odom_lz4.bag"), &opts);
    assert!(
        msg.contains("/odom is nav_msgs/Odometry") && msg.contains("sensor_msgs/LaserScan"),
        "{msg}"
    );
    let opts = BagOptions {
        odom_topic: Some("/tf".into()),
        ..BagOptions::default()
    };
    let msg = err_text(&data("office_tf.bag"), &opts);
    assert!(
        msg.contains("/tf is tf2_msgs/TFMessage") && msg.contains("--odom-topic"),
        "{msg}"
    );
}

#[test]
fn missing_transforms_are_errors_naming_frames_found_and_the_fix() {
    let opts = BagOptions {
        scan_topic: Some("/scan".into()),
        ..BagOptions::default()
    };
    let msg = err_text(&data("office_odom_lz4.bag"), &opts);
    assert!(
        msg.contains("no transform odom -> base_link on /tf")
            && msg.contains("--odom-topic")
            && msg.contains("/odom"),
        "{msg}"
    );
    let opts = BagOptions {
        base_frame: "base_footprint".into(),
        odom_frame: "odom".into(),
        ..BagOptions::default()
    };
    let msg = err_text(&data("office_tf.bag"), &opts);
    assert!(msg.contains("odom -> base_link (/tf, 300)"), "{msg}");
    // Odometry from a topic, but no mounting for the laser frame from this base frame.
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("no_mount.mcap");
    let (carmen, _, _) = read_all(&data("office_short.clf"), &ReaderOptions::default()).unwrap();
    std::fs::write(&mcap, write_mcap(&carmen[..5]).unwrap()).unwrap();
    let opts = BagOptions {
        odom_topic: Some("/odom".into()),
        base_frame: "robot".into(),
        ..BagOptions::default()
    };
    let msg = err_text(&mcap, &opts);
    assert!(
        msg.contains("no transform robot -> laser") && msg.contains("--laser-pose"),
        "{msg}"
    );
    let opts = BagOptions {
        laser_pose: Some(Pose2::new(0.5, 0.0, 0.0)),
        ..opts
    };
    let scans = read_ok(&mcap, &opts);
    assert_eq!(scans[0].laser_offset, Pose2::new(0.5, 0.0, 0.0));
}

#[test]
fn carmen_to_mcap_to_carmen_keeps_every_range_and_pose() {
    let office = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/office/log.clf.gz");
    let (carmen, _, _) = read_all(&office, &ReaderOptions::default()).unwrap();
    let dir = tempfile::tempdir().unwrap();
    let mcap = dir.path().join("office.mcap");
    std::fs::write(&mcap, write_mcap(&carmen).unwrap()).unwrap();
    let bag = read_ok(&mcap, &BagOptions::default());
    assert_eq!(bag.len(), carmen.len());
    for (b, c) in bag.iter().zip(&carmen) {
        // Ranges travel as float32: within its precision (the log's values carry 16 digits).
        for (x, y) in b.ranges.iter().zip(&c.ranges) {
            assert!((x - y).abs() <= 1e-7 * y.abs(), "{x} vs {y}");
        }
        assert_eq!(b.geometry, c.geometry);
        assert!(
            close(b.odometry, c.odometry, 1e-12) && close(b.laser_offset, c.laser_offset, 1e-12)
        );
        assert!((b.timestamp_s - c.timestamp_s).abs() < 1e-6);
    }
    // ... and back to CARMEN, bit for bit what the bag gave.
    let clf = dir.path().join("office.clf");
    let mut text = Vec::new();
    {
        let mut w = gridslam::log::CarmenWriter::new(&mut text);
        w.write_header().unwrap();
        for s in &bag {
            w.write_scan(s).unwrap();
        }
    }
    std::fs::write(&clf, text).unwrap();
    let (back, _, _) = read_all(&clf, &ReaderOptions::default()).unwrap();
    assert_same_scans(&back, &bag, 1e-12, "CARMEN from MCAP");
    // A log whose ranges have at most 7 digits (as the real logs) comes back exactly.
    let short = read_ok(&data("office_tf_mcap"), &BagOptions::default());
    std::fs::write(&mcap, write_mcap(&short).unwrap()).unwrap();
    assert_same_scans(
        &read_ok(&mcap, &BagOptions::default()),
        &short,
        1e-12,
        "fixture via MCAP",
    );
}

fn truncated_copy(src: &Path, dir: &Path, keep: f64) -> PathBuf {
    let bytes = std::fs::read(src).unwrap();
    let name = src.file_name().unwrap();
    let out = dir.join(name);
    std::fs::write(&out, &bytes[..(bytes.len() as f64 * keep) as usize]).unwrap();
    out
}

#[test]
fn truncated_bags_are_errors_naming_the_file() {
    let dir = tempfile::tempdir().unwrap();
    for src in [
        data("office_tf.bag"),
        data("office_odom_lz4.bag"),
        data("office_tf_mcap/office_tf_mcap.mcap"),
        data("office_tf_db3/office_tf_db3.db3"),
    ] {
        for keep in [0.02, 0.5, 0.999] {
            let cut = truncated_copy(&src, dir.path(), keep);
            let msg = err_text(&cut, &BagOptions::default());
            let name = cut.file_name().unwrap().to_string_lossy().to_string();
            assert!(msg.contains(&name), "{msg}");
        }
    }
}

#[test]
fn a_chunk_that_fails_to_decompress_is_an_error_naming_the_chunk() {
    let dir = tempfile::tempdir().unwrap();
    let mut bytes = std::fs::read(data("office_tf.bag")).unwrap();
    // Overwrite bz2 data in the middle of the first chunk (which starts near byte 4096).
    for b in &mut bytes[6000..6100] {
        *b = 0x55;
    }
    let path = dir.path().join("corrupt.bag");
    std::fs::write(&path, &bytes).unwrap();
    let msg = err_text(&path, &BagOptions::default());
    assert!(
        msg.contains("corrupt.bag") && msg.contains("chunk 1"),
        "{msg}"
    );
}

/// An MCAP file with one LaserScan channel: messages `scans`, `tf` transforms on /tf and one
/// base -> laser on /tf_static; message `bad` (0-based) of /scan replaced by garbage.
fn crafted_mcap(path: &Path, scan_times: &[f64], tf_times: &[f64], bad: Option<usize>) {
    let file = std::fs::File::create(path).unwrap();
    let mut w = mcap::Writer::new(std::io::BufWriter::new(file)).unwrap();
    let mut chan = |topic: &str, ty: &str| {
        let s = w.add_schema(ty, "ros2msg", b"").unwrap();
        w.add_channel(s, topic, "cdr", &BTreeMap::new()).unwrap()
    };
    let scan_ch = chan("/scan", "sensor_msgs/msg/LaserScan");
    let tf_ch = chan("/tf", "tf2_msgs/msg/TFMessage");
    let put = |w: &mut mcap::Writer<_>, ch, t: f64, data: &[u8]| {
        let h = mcap::records::MessageHeader {
            channel_id: ch,
            sequence: 0,
            log_time: (t * 1e9) as u64,
            publish_time: (t * 1e9) as u64,
        };
        w.write_to_known_channel(&h, data).unwrap();
    };
    for &tt in tf_times {
        let stamp = t::Time::from_seconds(tt).unwrap();
        let m = t::TfMessage {
            transforms: vec![t::transform(
                stamp,
                "odom",
                "base_link",
                Pose2::new(tt, 0.0, 0.0),
            )],
        };
        put(&mut w, tf_ch, tt, &t::to_cdr(&m).unwrap());
    }
    for (i, &st) in scan_times.iter().enumerate() {
        let scan = t::LaserScan {
            header: t::Header {
                stamp: t::Time::from_seconds(st).unwrap(),
                frame_id: "base_link".into(),
            },
            angle_min: -1.0,
            angle_max: 1.0,
            angle_increment: -0.5,
            time_increment: 0.0,
            scan_time: 0.0,
            range_min: 0.5,
            range_max: 10.0,
            ranges: vec![1.0, 0.2, f32::NAN, f32::INFINITY, 12.0],
            intensities: vec![],
        };
        let mut data = t::to_cdr(&scan).unwrap();
        if bad == Some(i) {
            data.truncate(20);
        }
        put(&mut w, scan_ch, st, &data);
    }
    w.finish().unwrap();
}

#[test]
fn a_message_not_matching_its_type_is_named_by_topic_and_index_or_skipped() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("bad_message.mcap");
    crafted_mcap(
        &path,
        &[1.0, 2.0, 3.0],
        &[0.75, 1.25, 1.75, 2.25, 2.75, 3.25],
        Some(1),
    );
    let msg = err_text(&path, &BagOptions::default());
    assert!(
        msg.contains("bad_message.mcap")
            && msg.contains("topic /scan message 2")
            && msg.contains("LaserScan"),
        "{msg}"
    );
    let lenient = ReaderOptions {
        skip_bad_lines: true,
        ..ReaderOptions::default()
    };
    let (scans, _, stats) = read_log(&path, &lenient, &BagOptions::default()).unwrap();
    assert_eq!(scans.len(), 2);
    assert_eq!(stats.bad_lines, 1);
    assert!(
        stats.warnings[0].contains("message 2"),
        "{:?}",
        stats.warnings
    );
}

#[test]
fn scans_without_odometry_nearby_are_skipped_and_counted_not_guessed() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("gaps.mcap");
    // Odometry at 1..2 s and 5..6 s; scans before, inside, in the gap and after.
    crafted_mcap(
        &path,
        &[0.5, 1.5, 3.5, 5.25, 7.0],
        &[1.0, 1.5, 2.0, 5.0, 5.5, 6.0],
        None,
    );
    let (scans, _, stats) =
        read_log(&path, &ReaderOptions::default(), &BagOptions::default()).unwrap();
    let stamps: Vec<f64> = scans.iter().map(|s| s.timestamp_s).collect();
    assert_eq!(stamps, vec![1.5, 5.25]);
    assert!((scans[0].odometry.x - 1.5).abs() < 1e-9 && (scans[1].odometry.x - 5.25).abs() < 1e-9);
    assert_eq!(stats.bag.as_ref().unwrap().scans_without_odometry, 3);
    // A longer gap limit lets the 3.5 s scan be interpolated over the 3 s gap.
    let wide = BagOptions {
        max_odometry_gap_s: 3.5,
        ..BagOptions::default()
    };
    assert_eq!(read_ok(&path, &wide).len(), 3);
}

#[test]
fn laser_scan_semantics_no_returns_and_negative_increment() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("semantics.mcap");
    crafted_mcap(&path, &[1.0], &[0.75, 1.25], None);
    let (scans, _, stats) =
        read_log(&path, &ReaderOptions::default(), &BagOptions::default()).unwrap();
    let s = &scans[0];
    // 1.0 is a hit; 0.2 (below range_min), NaN, inf and 12 (beyond range_max) never are.
    let hits: Vec<bool> = s.ranges.iter().map(|r| s.is_return(r)).collect();
    assert_eq!(hits, vec![true, false, false, false, false]);
    assert_eq!(stats.bag.as_ref().unwrap().readings_below_range_min, 1);
    // Negative increment: beam 1 points at -1.5 rad (an upside-down mount sweeps clockwise).
    assert!((s.geometry.beam_angle(1) - (-1.5)).abs() < 1e-6);
    assert_eq!(s.geometry.max_range_m, 10.0);
}

#[test]
fn a_file_that_is_no_bag_or_log_is_not_taken_for_one() {
    let dir = tempfile::tempdir().unwrap();
    let d = dir.path().join("not_a_bag");
    std::fs::create_dir(&d).unwrap();
    let msg = err_text(&d, &BagOptions::default());
    assert!(msg.contains("metadata.yaml"), "{msg}");
    std::fs::write(
        d.join("metadata.yaml"),
        "rosbag2_bagfile_information:\n  storage_identifier: rosbag_v1\n",
    )
    .unwrap();
    let msg = err_text(&d, &BagOptions::default());
    assert!(
        msg.contains("rosbag_v1") && msg.contains("sqlite3 and mcap"),
        "{msg}"
    );
    assert!(matches!(
        read(&d, &BagOptions::default()),
        Err(e) if matches!(&*e, LogError::Ros(r) if matches!(**r, RosError::Metadata { .. }))
    ));
}
