//! Tests of the CARMEN reader. Inputs are built here; none read /work/shared.

use super::*;
use std::f64::consts::PI;
use std::io::{Cursor, Write};

fn opts() -> ReaderOptions {
    ReaderOptions::default()
}

fn skipping() -> ReaderOptions {
    ReaderOptions {
        skip_bad_lines: true,
        ..ReaderOptions::default()
    }
}

fn reader(text: &str, opts: ReaderOptions) -> CarmenReader<Cursor<Vec<u8>>> {
    CarmenReader::new(Cursor::new(text.as_bytes().to_vec()), "test.clf", opts)
}

/// Reads everything, stopping at the first error.
fn read(text: &str, opts: ReaderOptions) -> (Vec<Record>, LogStats, Option<LogError>) {
    let mut r = reader(text, opts);
    let mut records = Vec::new();
    let mut error = None;
    for item in r.by_ref() {
        match item {
            Ok(rec) => records.push(rec),
            Err(e) => {
                error = Some(e);
                break;
            }
        }
    }
    (records, r.into_stats(), error)
}

fn scans(text: &str) -> Vec<Scan> {
    let (records, _, err) = read(text, opts());
    assert!(err.is_none(), "unexpected error: {}", err.unwrap());
    records
        .into_iter()
        .filter_map(|r| match r {
            Record::Scan(s) => Some(s),
            Record::Param(_) => None,
        })
        .collect()
}

fn error(text: &str) -> LogError {
    match read(text, opts()).2 {
        Some(e) => e,
        None => panic!("expected an error reading {text:?}"),
    }
}

fn ranges_text(n: usize) -> String {
    (0..n)
        .map(|i| format!(" {}", (100 + i) as f64 / 100.0))
        .collect()
}

/// A `FLASER` line with `n` ranges 1.00, 1.01, ..., odometry `(x, 2, 0.5)` and ipc time `t`.
fn flaser(n: usize, x: f64, t: f64) -> String {
    format!(
        "FLASER {n}{} {x} 2 0.5 {x} 2 0.5 {t} myhost {}\n",
        ranges_text(n),
        t + 0.25
    )
}

fn odom(x: f64, y: f64, theta: f64, t: f64) -> String {
    format!("ODOM {x} {y} {theta} 0 0 0 {t} h {t}\n")
}

fn rawlaser(t: f64) -> String {
    format!("RAWLASER1 0 -1.5 3 0.5 30 0.01 0 7 1 2 3 4 5 6 7 0 {t} h {t}\n")
}

fn assert_line_error(err: &LogError, line: u64, words: &[&str]) {
    let msg = err.to_string();
    assert_eq!(err.line(), Some(line), "{msg}");
    assert!(msg.contains("test.clf"), "no file name in: {msg}");
    for w in words {
        assert!(msg.contains(w), "'{w}' not in: {msg}");
    }
}

#[test]
fn flaser_gives_scan_with_old_geometry_odometry_and_both_timestamps() {
    let s = scans(&format!("# c\n{}", flaser(180, 3.0, 100.5)));
    assert_eq!(s.len(), 1);
    let s = &s[0];
    assert_eq!(s.source, ScanSource::Flaser);
    assert_eq!(s.ranges.len(), 180);
    assert_eq!(s.ranges.get(4), 1.04);
    // Printed to the centimetre: held as counts, a quarter of the bytes.
    assert!(s.ranges.is_compact());
    assert_eq!(s.geometry, LaserGeometry::for_old_format(180, 81.83));
    assert_eq!(s.odometry, Pose2::new(3.0, 2.0, 0.5));
    assert_eq!(s.laser_offset, Pose2::IDENTITY);
    assert_eq!(s.timestamp_s, 100.5);
    assert_eq!(s.logger_timestamp_s, 100.75);
    assert_eq!(s.host, "myhost");
    assert_eq!(s.line, 2);
}

#[test]
fn rlaser_looks_backwards_from_the_rear_offset() {
    let text = format!(
        "PARAM robot_rearlaser_offset -0.2 nohost 0\n{}",
        flaser(361, 0.0, 1.0).replace("FLASER", "RLASER")
    );
    let s = scans(&text);
    assert_eq!(s[0].source, ScanSource::Rlaser);
    assert_eq!(s[0].laser_offset, Pose2::new(-0.2, 0.0, PI));
    assert_eq!(s[0].geometry.angle_increment_rad, 0.5f64.to_radians());
}

#[test]
fn frontlaser_offset_param_is_yielded_and_applied_to_later_scans() {
    let text = format!(
        "{}PARAM robot_frontlaser_offset 0.04 nohost 0\n{}",
        flaser(180, 0.0, 1.0),
        flaser(180, 0.0, 2.0)
    );
    let (records, stats, err) = read(&text, opts());
    assert!(err.is_none());
    assert_eq!(stats.messages.param, 1);
    match &records[..] {
        [Record::Scan(a), Record::Param(p), Record::Scan(b)] => {
            assert_eq!(a.laser_offset, Pose2::IDENTITY);
            assert_eq!(p.name, "robot_frontlaser_offset");
            assert_eq!(p.value, "0.04");
            assert_eq!(b.laser_offset, Pose2::new(0.04, 0.0, 0.0));
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn max_range_param_sets_old_format_max_range() {
    let text = format!(
        "PARAM robot_front_laser_max 50 nohost 0\n{}",
        flaser(180, 0.0, 1.0)
    );
    assert_eq!(scans(&text)[0].geometry.max_range_m, 50.0);
    let custom = ReaderOptions {
        default_max_range_m: 40.0,
        ..opts()
    };
    let (records, _, _) = read(&flaser(180, 0.0, 1.0), custom);
    match &records[0] {
        Record::Scan(s) => assert_eq!(s.geometry.max_range_m, 40.0),
        other => panic!("{other:?}"),
    }
}

#[test]
fn bad_laser_param_is_an_error_naming_the_line() {
    let err = error("PARAM robot_frontlaser_offset abc nohost 0\n");
    assert_line_error(&err, 1, &["line 1:", "robot_frontlaser_offset", "'abc'"]);
}

#[test]
fn robotlaser1_takes_geometry_and_offset_from_the_line() {
    let line = "ROBOTLASER1 0 -1.5 3 0.5 30 0.01 0 7 1 2 3 4 5 6 7 2 9 9 \
                1.1 2 0.5 1 2 0.5 0.1 0.2 0 0 0 12.5 robot 12.75\n";
    let s = &scans(line)[0];
    assert_eq!(s.source, ScanSource::RobotLaser1);
    assert_eq!(s.ranges, vec![1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0]);
    assert_eq!(
        s.geometry,
        LaserGeometry {
            start_angle_rad: -1.5,
            angle_increment_rad: 0.5,
            max_range_m: 30.0
        }
    );
    assert_eq!(s.odometry, Pose2::new(1.0, 2.0, 0.5));
    let want = Pose2::new(1.0, 2.0, 0.5).between(Pose2::new(1.1, 2.0, 0.5));
    assert_eq!(s.laser_offset, want);
    assert!((s.laser_offset.x - 0.1 * 0.5f64.cos()).abs() < 1e-12);
    assert_eq!((s.timestamp_s, s.logger_timestamp_s), (12.5, 12.75));
    assert_eq!(s.host, "robot");
}

#[test]
fn rawlaser_odometry_is_interpolated_at_a_known_midpoint() {
    let text = format!(
        "{}{}{}",
        odom(0.0, 0.0, 0.0, 1.0),
        rawlaser(1.5),
        odom(2.0, 4.0, 1.0, 2.0)
    );
    let s = &scans(&text)[0];
    assert_eq!(s.source, ScanSource::RawLaser(1));
    assert!((s.odometry.x - 1.0).abs() < 1e-12);
    assert!((s.odometry.y - 2.0).abs() < 1e-12);
    assert!((s.odometry.theta - 0.5).abs() < 1e-12);
    assert_eq!(s.line, 2);
    assert_eq!(s.laser_offset, Pose2::IDENTITY);
}

#[test]
fn rawlaser_heading_is_interpolated_on_the_shortest_arc() {
    let text = format!(
        "{}{}{}",
        odom(0.0, 0.0, 3.0, 1.0),
        rawlaser(1.5),
        odom(0.0, 0.0, -3.0, 2.0)
    );
    let theta = scans(&text)[0].odometry.theta;
    assert!((theta.abs() - PI).abs() < 1e-9, "{theta}");
}

#[test]
fn rawlaser_outside_the_odom_times_takes_the_nearest_and_is_counted() {
    // Before the first ODOM in time (but after it in the file), then after the last one.
    let text = format!(
        "{}{}{}{}",
        odom(1.0, 0.0, 0.0, 10.0),
        rawlaser(9.0),
        odom(5.0, 0.0, 0.0, 20.0),
        rawlaser(30.0)
    );
    let (records, stats, err) = read(&text, opts());
    assert!(err.is_none());
    let xs: Vec<f64> = records
        .iter()
        .filter_map(|r| match r {
            Record::Scan(s) => Some(s.odometry.x),
            _ => None,
        })
        .collect();
    assert_eq!(xs, vec![1.0, 5.0]);
    assert_eq!(stats.raw_scans_with_nearest_odometry, 2);
}

#[test]
fn rawlaser_before_any_odom_takes_the_next_one() {
    let text = format!("{}{}", rawlaser(1.0), odom(7.0, 0.0, 0.0, 2.0));
    assert_eq!(scans(&text)[0].odometry.x, 7.0);
}

#[test]
fn rawlaser_without_any_odom_is_an_error_naming_its_line() {
    let text = format!("# c\n{}", rawlaser(1.0));
    let err = error(&text);
    assert_line_error(&err, 2, &["line 2:", "RAWLASER1", "without odometry"]);
    let (records, stats, err) = read(&text, skipping());
    assert!(err.is_none() && records.is_empty());
    assert_eq!(stats.bad_lines, 1);
    assert!(stats.warnings[0].contains("without odometry"));
}

#[test]
fn records_behind_a_waiting_rawlaser_keep_file_order() {
    let text = format!(
        "{}{}PARAM a b nohost 0\n{}{}",
        odom(0.0, 0.0, 0.0, 1.0),
        rawlaser(1.5),
        flaser(180, 9.0, 1.6),
        odom(2.0, 0.0, 0.0, 2.0)
    );
    let (records, _, err) = read(&text, opts());
    assert!(err.is_none());
    match &records[..] {
        [Record::Scan(raw), Record::Param(_), Record::Scan(f)] => {
            assert_eq!(raw.source, ScanSource::RawLaser(1));
            assert!((raw.odometry.x - 1.0).abs() < 1e-12);
            assert_eq!(f.source, ScanSource::Flaser);
        }
        other => panic!("{other:?}"),
    }
}

#[test]
fn comments_empty_lines_and_other_messages_are_counted_not_fatal() {
    let text = format!(
        "# one\n\n   \n  # two\nTRUEPOS 1 2 3 1 2 3 5 h 5\nSYNC tag 5 h 5\nSYNC x 5 h 5\n\
         NMEA-GGA 1 2 3\n{}{}",
        odom(0.0, 0.0, 0.0, 1.0),
        flaser(180, 0.0, 1.0)
    );
    let (records, stats, err) = read(&text, opts());
    assert!(err.is_none());
    assert_eq!(records.len(), 1);
    assert_eq!(stats.lines, 10);
    assert_eq!(stats.comments, 2);
    assert_eq!(stats.empty_lines, 2);
    assert_eq!(stats.messages.odom, 1);
    assert_eq!(stats.messages.flaser, 1);
    assert_eq!(stats.skipped_messages.get("SYNC"), Some(&2));
    assert_eq!(stats.skipped_messages.get("TRUEPOS"), Some(&1));
    assert_eq!(stats.skipped_messages.get("NMEA-GGA"), Some(&1));
    assert!(stats.to_string().contains("SYNC 2"));
}

#[test]
fn crlf_line_endings_are_accepted() {
    let text = format!("# c\r\n{}{}", flaser(180, 1.0, 1.0), flaser(180, 2.0, 2.0))
        .replace('\n', "\r\n")
        .replace("\r\r", "\r");
    let s = scans(&text);
    assert_eq!(s.len(), 2);
    assert_eq!(s[1].logger_timestamp_s, 2.25);
    assert_eq!(s[1].line, 3);
}

#[test]
fn flaser_with_a_word_for_a_range_is_rejected_with_field_and_line() {
    let bad = flaser(180, 0.0, 2.0).replace(" 1.04 ", " abc ");
    let err = error(&format!("{}{bad}", flaser(180, 0.0, 1.0)));
    assert_line_error(
        &err,
        2,
        &["line 2: FLASER field 7 (range 5) is 'abc', expected a number"],
    );
}

#[test]
fn flaser_with_missing_ranges_is_rejected_with_line_number() {
    let short = flaser(175, 0.0, 1.0).replace("FLASER 175", "FLASER 180");
    let err = error(&short);
    assert_line_error(
        &err,
        1,
        &["line 1: FLASER has 180 ranges but 175 numbers follow"],
    );
    let long = flaser(182, 0.0, 1.0).replace("FLASER 182", "FLASER 180");
    assert_line_error(&error(&long), 1, &["has 180 ranges but 182 numbers follow"]);
}

#[test]
fn robotlaser1_with_missing_ranges_is_rejected() {
    let line = "ROBOTLASER1 0 -1.5 3 0.5 30 0.01 0 9 1 2 3 4 5 6 7 0 \
                1 2 0.5 1 2 0.5 0.1 0.2 0 0 0 12.5 robot 12.75\n";
    let err = error(line);
    assert_line_error(&err, 1, &["ROBOTLASER1 has 9 ranges but 7 numbers follow"]);
}

#[test]
fn count_of_five_million_is_rejected_before_allocating() {
    let err = error("FLASER 5000000 1 2 3 0 0 0 0 0 0 1 h 1\n");
    assert_line_error(&err, 1, &["5000000", "max_beams"]);
    assert!(matches!(
        err,
        LogError::BadLine {
            problem: LineProblem::TooManyBeams {
                announced: 5_000_000,
                ..
            },
            ..
        }
    ));
    let raw = "RAWLASER2 0 -1.5 3 0.5 30 0.01 0 2 1 2 5000000 1 h 1\n";
    assert_line_error(&error(raw), 1, &["5000000 remissions"]);
}

#[test]
fn negative_or_fractional_count_is_rejected() {
    assert_line_error(&error("FLASER -3 1 h 1\n"), 1, &["field 2", "'-3'"]);
    assert_line_error(&error("FLASER 1.5 1 h 1\n"), 1, &["non-negative integer"]);
}

#[test]
fn unparsable_last_line_without_newline_looks_truncated() {
    let cut = flaser(180, 0.0, 2.0);
    let cut = &cut[..cut.len() / 2];
    let err = error(&format!("{}{cut}", flaser(180, 0.0, 1.0)));
    assert!(matches!(err, LogError::TruncatedLine { line: 2, .. }));
    assert_line_error(&err, 2, &["looks truncated"]);
}

#[test]
fn complete_last_line_without_newline_is_accepted() {
    let text = flaser(180, 0.0, 1.0);
    assert_eq!(scans(text.trim_end()).len(), 1);
}

#[test]
fn non_utf8_line_is_an_error_or_a_skipped_bad_line() {
    let mut bytes = flaser(180, 0.0, 1.0).into_bytes();
    bytes.extend_from_slice(b"FLASER \xff\xfe\n");
    bytes.extend_from_slice(flaser(180, 0.0, 2.0).as_bytes());
    let mut r = CarmenReader::new(Cursor::new(bytes.clone()), "test.clf", opts());
    assert!(r.next().unwrap().is_ok());
    let err = r.next().unwrap().unwrap_err();
    assert_line_error(&err, 2, &["not UTF-8", "column 8"]);
    assert!(r.next().is_none(), "the iterator ends after an error");
    let mut r = CarmenReader::new(Cursor::new(bytes), "test.clf", skipping());
    assert_eq!(r.by_ref().filter(|x| x.is_ok()).count(), 2);
    assert_eq!(r.stats().bad_lines, 1);
}

#[test]
fn nan_odometry_is_an_error_but_nan_ranges_are_no_returns() {
    let bad = flaser(180, 0.0, 1.0).replace(" 0 2 0.5 1 ", " nan 2 0.5 1 ");
    assert!(bad.contains("nan"));
    let err = error(&bad);
    assert_line_error(&err, 1, &["odom x", "'nan'", "finite"]);
    let err = error(&odom(0.0, f64::INFINITY, 0.0, 1.0));
    assert_line_error(&err, 1, &["ODOM field 3 (y) is 'inf'"]);

    let odd = flaser(180, 0.0, 1.0).replace(
        " 1 1.01 1.02 1.03 1.04 1.05 1.06",
        " NaN inf -inf -1 0 81.83 90",
    );
    assert!(odd.contains("NaN inf"));
    let (records, stats, err) = read(&odd, opts());
    assert!(err.is_none(), "{err:?}");
    let Record::Scan(s) = &records[0] else {
        panic!()
    };
    assert!(s.ranges.get(0).is_nan() && s.ranges.get(2) == f64::NEG_INFINITY);
    assert!(!s.is_return(s.ranges.get(5)) && s.is_return(s.ranges.get(7)));
    let n = &stats.no_return_readings;
    assert_eq!((n.nan, n.inf, n.negative, n.zero), (1, 2, 1, 1));
    assert_eq!(n.at_or_above_max_range, 2);
    assert_eq!(stats.readings, 180);
}

#[test]
fn skipped_bad_lines_are_counted_and_warned_and_reading_goes_on() {
    let text = format!(
        "{}FLASER 3 1 2\n{}ODOM 1 2\n{}",
        flaser(180, 0.0, 1.0),
        flaser(180, 0.0, 2.0),
        flaser(180, 0.0, 3.0)
    );
    let (records, stats, err) = read(&text, skipping());
    assert!(err.is_none());
    assert_eq!(records.len(), 3);
    assert_eq!(stats.bad_lines, 2);
    assert_eq!(stats.warnings.len(), 2);
    assert!(
        stats.warnings[0].contains("line 2:"),
        "{}",
        stats.warnings[0]
    );
    assert!(stats.warnings[1].contains("ODOM has 3 fields, expected 10"));
    let err = error(&text);
    assert_line_error(&err, 2, &["FLASER has 3 ranges but 0 numbers follow"]);
}

#[test]
fn backwards_and_duplicated_timestamps_are_counted_in_file_order() {
    let text = format!(
        "{}{}{}{}",
        flaser(180, 0.0, 5.0),
        flaser(180, 0.0, 4.0),
        flaser(180, 0.0, 4.0),
        flaser(180, 0.0, 6.0)
    );
    let (records, stats, _) = read(&text, opts());
    assert_eq!(records.len(), 4);
    assert_eq!(stats.timestamps_backwards, 1);
    assert_eq!(stats.timestamps_duplicated, 1);
    assert_eq!(stats.first_scan_time_s, Some(5.0));
    assert_eq!(stats.last_scan_time_s, Some(6.0));
}

#[test]
fn odometry_jumps_are_counted_and_warned_not_errors() {
    let text = format!(
        "{}{}{}",
        flaser(180, 0.0, 1.0),
        flaser(180, 25.0, 2.0),
        flaser(180, 26.0, 3.0)
    );
    let (records, stats, err) = read(&text, opts());
    assert!(err.is_none());
    assert_eq!(records.len(), 3);
    assert_eq!(stats.odometry_jumps, 1);
    assert!(
        stats.warnings[0].contains("line 2"),
        "{}",
        stats.warnings[0]
    );
    assert!(stats.warnings[0].contains("25.00 m"));
}

#[test]
fn overlong_line_is_an_error_not_an_allocation() {
    let small = ReaderOptions {
        max_line_bytes: 200,
        ..opts()
    };
    let text = format!("# c\n{}{}", "x".repeat(5000) + "\n", flaser(10, 0.0, 1.0));
    let (_, _, err) = read(&text, small.clone());
    assert_line_error(&err.unwrap(), 2, &["longer than 200 bytes"]);
    let (records, stats, err) = read(
        &text,
        ReaderOptions {
            skip_bad_lines: true,
            ..small
        },
    );
    assert!(err.is_none());
    assert_eq!(records.len(), 1);
    assert_eq!(stats.bad_lines, 1);
    let Record::Scan(s) = &records[0] else {
        panic!()
    };
    assert_eq!(s.line, 3);
}

#[test]
fn a_line_of_exactly_the_limit_is_accepted() {
    let line = flaser(10, 0.0, 1.0);
    let exact = ReaderOptions {
        max_line_bytes: line.len() - 1,
        ..opts()
    };
    let (records, _, err) = read(&line, exact);
    assert!(err.is_none(), "{err:?}");
    assert_eq!(records.len(), 1);
}

fn log_text(lines: usize) -> String {
    let mut text = String::from("# test log\n");
    for i in 0..lines {
        text.push_str(&odom(i as f64 * 0.01, 0.0, 0.0, i as f64));
        text.push_str(&flaser(180, i as f64 * 0.01, i as f64));
    }
    text
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

fn bzip2(bytes: &[u8]) -> Vec<u8> {
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

/// bzip2 with 100 kB blocks, so that half a stream holds complete blocks.
fn bzip2_fast(bytes: &[u8]) -> Vec<u8> {
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
    e.write_all(bytes).unwrap();
    e.finish().unwrap()
}

#[test]
fn gzip_and_bzip2_logs_read_like_the_plain_one() {
    let text = log_text(50);
    let dir = tempfile::tempdir().unwrap();
    let mut results = Vec::new();
    for (name, bytes) in [
        ("a.clf", text.clone().into_bytes()),
        ("b.clf", gzip(text.as_bytes())),
        ("c.log", bzip2(text.as_bytes())),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, bytes).unwrap();
        let (scans, params, stats) = read_all(&path, &opts()).unwrap();
        assert_eq!(scans.len(), 50);
        assert!(params.is_empty());
        assert_eq!(stats.messages.odom, 50);
        results.push(scans);
    }
    assert_eq!(results[0], results[1]);
    assert_eq!(results[0], results[2]);
}

#[test]
fn truncated_compressed_logs_fail_naming_file_and_last_good_line() {
    // Random-looking ranges so the compressed stream is long enough to cut in the middle.
    let text: String = (0..400)
        .map(|i| {
            let r: String = (0..180)
                .map(|k| format!(" {}", ((i * 7919 + k * 104_729) % 8000) as f64 / 100.0))
                .collect();
            format!("FLASER 180{r} 0 0 0 0 0 0 {i} h {i}\n")
        })
        .collect();
    let dir = tempfile::tempdir().unwrap();
    for (name, format, bytes) in [
        ("cut.clf.gz", "gzip", gzip(text.as_bytes())),
        ("cut.clf.bz2", "bzip2", bzip2_fast(text.as_bytes())),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, &bytes[..bytes.len() / 2]).unwrap();
        let err = read_all(&path, &opts()).unwrap_err();
        let msg = err.to_string();
        assert!(msg.contains(name), "{msg}");
        match &err {
            LogError::CorruptStream {
                format: f, line, ..
            } => {
                assert_eq!(*f, format);
                assert!(*line > 10 && *line < 400, "{msg}");
                assert!(msg.contains(&format!(
                    "{format} stream of '{}' is truncated or corrupt after line {line}",
                    path.display()
                )));
            }
            other => panic!("unexpected error {other}"),
        }
    }
}

#[test]
fn garbage_after_a_gzip_magic_is_a_corrupt_stream_error() {
    let dir = tempfile::tempdir().unwrap();
    let path = dir.path().join("junk.gz");
    std::fs::write(
        &path,
        [0x1f, 0x8b, 0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12],
    )
    .unwrap();
    let err = read_all(&path, &opts()).unwrap_err();
    assert!(
        matches!(err, LogError::CorruptStream { line: 0, .. }),
        "{err}"
    );
}

#[test]
fn empty_file_or_one_without_scans_is_no_scans() {
    let dir = tempfile::tempdir().unwrap();
    for (name, text) in [
        ("empty.clf", ""),
        ("params.clf", "# x\nPARAM a 1 nohost 0\n"),
    ] {
        let path = dir.path().join(name);
        std::fs::write(&path, text).unwrap();
        let err = read_all(&path, &opts()).unwrap_err();
        assert!(matches!(err, LogError::NoScans { .. }));
        let msg = err.to_string();
        assert!(msg.contains(name), "{msg}");
        assert!(msg.contains("no laser scans found"), "{msg}");
        assert!(
            msg.contains("expected FLASER/ROBOTLASER1/RAWLASER lines"),
            "{msg}"
        );
    }
    // The iterator itself just ends.
    assert!(reader("", opts()).next().is_none());
}

#[test]
fn many_rawlaser_scans_waiting_for_odom_keep_memory_bounded() {
    let mut text = odom(3.0, 0.0, 0.0, 0.0);
    for i in 0..MAX_PENDING_RAW_SCANS + 50 {
        text.push_str(&rawlaser(1.0 + i as f64));
    }
    let mut r = reader(&text, opts());
    let mut n = 0;
    while let Some(item) = r.next() {
        let Record::Scan(s) = item.unwrap() else {
            panic!()
        };
        assert_eq!(s.odometry.x, 3.0);
        n += 1;
        assert!(r.queue.len() <= MAX_PENDING_RAW_SCANS + 2);
    }
    assert_eq!(n, MAX_PENDING_RAW_SCANS + 50);
}

/// Measures a real log: `GRIDSLAM_LOG=/path/to/log cargo test --release --lib log:: --
/// --ignored --nocapture`.
#[test]
#[ignore]
fn measure_log_from_env() {
    let Ok(path) = std::env::var("GRIDSLAM_LOG") else {
        eprintln!("set GRIDSLAM_LOG to a log file");
        return;
    };
    let start = std::time::Instant::now();
    let (scans, params, stats) = read_all(Path::new(&path), &opts()).unwrap();
    let elapsed = start.elapsed();
    println!("{stats}");
    println!(
        "{} scans, {} params, read in {:.3} s",
        scans.len(),
        params.len(),
        elapsed.as_secs_f64()
    );
}
