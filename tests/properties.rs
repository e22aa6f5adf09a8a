//! Property tests (proptest): `Pose2` algebra and angle wrapping, the tiled grid's
//! copy-on-write and growth invariants, and the CARMEN writer → reader round trip.

use gridslam::grid::{
    raw_to_log_odds, CellIndex, GridGeometry, LogOddsConfig, MapLimits, TileIndex, TiledGrid,
};
use gridslam::log::{
    CarmenReader, CarmenWriter, LaserGeometry, ReaderOptions, Record, Scan, ScanSource,
};
use gridslam::{wrap_angle, Point2, Pose2};
use proptest::prelude::*;
use std::collections::{HashMap, HashSet};
use std::f64::consts::PI;
use std::io::Cursor;

// ---------------------------------------------------------------------------------------------
// Pose2 algebra
// ---------------------------------------------------------------------------------------------

/// Poses within 1 km of the origin, any heading.
fn pose() -> impl Strategy<Value = Pose2> {
    (-1000.0..1000.0f64, -1000.0..1000.0f64, -10.0..10.0f64)
        .prop_map(|(x, y, t)| Pose2::new(x, y, t))
}

/// Translation agrees to 1e-9 m per km involved, heading to 1e-9 rad (on the circle).
fn assert_close(a: Pose2, b: Pose2, scale_m: f64) -> Result<(), TestCaseError> {
    let tol = 1e-12 * scale_m.max(1.0) * 1e3;
    prop_assert!(
        (a.x - b.x).abs() <= tol && (a.y - b.y).abs() <= tol,
        "{a:?} vs {b:?} (tol {tol})"
    );
    prop_assert!(
        wrap_angle(a.theta - b.theta).abs() <= 1e-9,
        "{a:?} vs {b:?}"
    );
    Ok(())
}

fn size(poses: &[Pose2]) -> f64 {
    poses.iter().map(|p| p.translation_norm()).sum()
}

proptest! {
    #[test]
    fn compose_is_associative(a in pose(), b in pose(), c in pose()) {
        assert_close(a.compose(b).compose(c), a.compose(b.compose(c)), size(&[a, b, c]))?;
    }

    #[test]
    fn inverse_composes_to_identity_both_ways_and_is_an_involution(a in pose()) {
        assert_close(a.compose(a.inverse()), Pose2::IDENTITY, size(&[a]))?;
        assert_close(a.inverse().compose(a), Pose2::IDENTITY, size(&[a]))?;
        assert_close(a.inverse().inverse(), a, size(&[a]))?;
    }

    #[test]
    fn between_recovers_the_composed_increment(a in pose(), d in pose()) {
        assert_close(a.between(a.compose(d)), d, size(&[a, d]))?;
    }

    #[test]
    fn between_is_inverse_then_compose(a in pose(), b in pose()) {
        assert_close(a.between(b), a.inverse().compose(b), size(&[a, b]))?;
        assert_close(a.compose(a.between(b)), b, size(&[a, b]))?;
    }

    #[test]
    fn transform_point_agrees_with_compose(a in pose(), x in -500.0..500.0f64, y in -500.0..500.0f64) {
        let p = a.transform_point(Point2::new(x, y));
        let q = a.compose(Pose2::new(x, y, 0.0));
        prop_assert!((p.x - q.x).abs() < 1e-9 && (p.y - q.y).abs() < 1e-9, "{p:?} vs {q:?}");
        // And the inverse brings it back.
        let back = a.inverse().transform_point(p);
        prop_assert!((back.x - x).abs() < 1e-9 && (back.y - y).abs() < 1e-9);
    }

    #[test]
    fn composed_and_constructed_headings_stay_wrapped(a in pose(), b in pose()) {
        for p in [a, b, a.compose(b), a.inverse(), a.between(b)] {
            prop_assert!(p.theta > -PI && p.theta <= PI, "{p:?}");
        }
    }

    #[test]
    fn wrap_angle_lands_in_half_open_interval_and_is_idempotent(x in -1e12..1e12f64) {
        let w = wrap_angle(x);
        prop_assert!(w > -PI && w <= PI, "wrap_angle({x}) = {w}");
        prop_assert_eq!(wrap_angle(w), w);
    }

    #[test]
    fn wrap_angle_keeps_the_direction(x in -1e4..1e4f64) {
        let w = wrap_angle(x);
        prop_assert!((w.sin() - x.sin()).abs() < 1e-9 && (w.cos() - x.cos()).abs() < 1e-9);
        let turns = (x - w) / (2.0 * PI);
        prop_assert!((turns - turns.round()).abs() < 1e-9, "{x} -> {w}");
    }

    #[test]
    fn wrap_angle_is_the_identity_inside_the_interval(x in -PI..=PI) {
        if x > -PI {
            prop_assert_eq!(wrap_angle(x), x);
        } else {
            prop_assert_eq!(wrap_angle(x), PI);
        }
    }
}

// ---------------------------------------------------------------------------------------------
// Tiled grid: copy-on-write and growth
// ---------------------------------------------------------------------------------------------

fn grid() -> TiledGrid {
    TiledGrid::new(
        GridGeometry::new(0.05).expect("valid resolution"),
        &LogOddsConfig::default(),
        MapLimits::default(),
    )
}

/// Writes of one log-odds value to one cell, cells within a few tiles of the origin; the
/// values in [-8, 8) on the cells' fixed-point step, so that a cell reads back exactly.
fn writes(max: usize, span: i32) -> impl Strategy<Value = Vec<(CellIndex, f32)>> {
    prop::collection::vec(
        ((-span..span), (-span..span), -8192i16..8192)
            .prop_map(|(x, y, raw)| (CellIndex::new(x, y), raw_to_log_odds(raw))),
        0..max,
    )
}

fn apply(g: &mut TiledGrid, ws: &[(CellIndex, f32)]) {
    for &(c, l) in ws {
        g.set_log_odds(c, l).expect("within the map limits");
    }
}

fn tile_set(g: &TiledGrid) -> Vec<TileIndex> {
    g.tiles().map(|(t, _)| t).collect()
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(128))]

    #[test]
    fn writes_into_a_clone_never_change_the_original(
        before in writes(200, 200),
        after in writes(200, 260),
    ) {
        let mut original = grid();
        apply(&mut original, &before);
        let probe: Vec<CellIndex> = before.iter().chain(&after).map(|w| w.0).collect();
        let snapshot: Vec<(f32, bool)> =
            probe.iter().map(|&c| (original.log_odds(c), original.is_known(c))).collect();
        let original_tiles = tile_set(&original);

        let mut copy = original.clone();
        for &t in &original_tiles {
            prop_assert!(copy.shares_tile_with(&original, t), "fresh clone copies tile {t:?}");
        }
        apply(&mut copy, &after);

        // The original reads exactly as before, and has the same tiles.
        for (&c, &(l, known)) in probe.iter().zip(&snapshot) {
            prop_assert_eq!(original.log_odds(c).to_bits(), l.to_bits(), "{:?}", c);
            prop_assert_eq!(original.is_known(c), known);
        }
        prop_assert_eq!(tile_set(&original), original_tiles.clone());

        // The copy holds the last value written to each cell, the original's elsewhere.
        let mut last: HashMap<CellIndex, f32> = HashMap::new();
        for &(c, l) in before.iter().chain(&after) {
            last.insert(c, l);
        }
        for (&c, &l) in &last {
            prop_assert_eq!(copy.log_odds(c).to_bits(), l.to_bits());
            prop_assert!(copy.is_known(c));
        }

        // Tiles the copy did not write stay shared; written ones were copied.
        let written: HashSet<TileIndex> = after.iter().map(|w| w.0.tile()).collect();
        for &t in &original_tiles {
            prop_assert_eq!(
                copy.shares_tile_with(&original, t),
                !written.contains(&t),
                "tile {:?}", t
            );
        }
    }

    #[test]
    fn writes_into_the_original_never_change_its_clone(
        before in writes(100, 200),
        after in writes(100, 200),
    ) {
        let mut original = grid();
        apply(&mut original, &before);
        let copy = original.clone();
        let snapshot: Vec<f32> = after.iter().map(|w| copy.log_odds(w.0)).collect();
        apply(&mut original, &after);
        for (w, &l) in after.iter().zip(&snapshot) {
            prop_assert_eq!(copy.log_odds(w.0).to_bits(), l.to_bits());
        }
    }

    #[test]
    fn a_grid_grown_in_random_directions_keeps_every_earlier_cell(
        steps in prop::collection::vec(
            ((-6000i32..6000), (-6000i32..6000), -8192i16..8192, any::<bool>()),
            1..60,
        ),
        probes in prop::collection::vec(((-7000i32..7000), (-7000i32..7000)), 20),
    ) {
        let mut g = grid();
        let mut expected: HashMap<CellIndex, f32> = HashMap::new();
        for (i, &(x, y, raw, hit)) in steps.iter().enumerate() {
            let c = CellIndex::new(x, y);
            let l = raw_to_log_odds(raw);
            if hit && i % 2 == 0 {
                // update_cell grows the map too; read back what it stored.
                g.update_cell(c, true).expect("within the map limits");
                expected.insert(c, g.log_odds(c));
            } else {
                g.set_log_odds(c, l).expect("within the map limits");
                expected.insert(c, l);
            }
            let (lo, w, h) = g.table_bounds();
            prop_assert!(lo.x <= c.tile().x && c.tile().x < lo.x + w as i32);
            prop_assert!(lo.y <= c.tile().y && c.tile().y < lo.y + h as i32);
            for (&e, &l) in &expected {
                prop_assert_eq!(g.log_odds(e).to_bits(), l.to_bits(), "lost {:?} at step {}", e, i);
                prop_assert!(g.is_known(e));
            }
        }
        for (x, y) in probes {
            let c = CellIndex::new(x, y);
            if !expected.contains_key(&c) {
                prop_assert!(!g.is_known(c), "{:?} known but never written", c);
                prop_assert_eq!(g.log_odds(c), 0.0);
            }
        }
    }
}

// ---------------------------------------------------------------------------------------------
// CARMEN writer -> reader round trip
// ---------------------------------------------------------------------------------------------

/// A range rounded to the centimetre, or one of the no-return values.
fn range(max_range_m: f64) -> impl Strategy<Value = f64> {
    prop_oneof![
        8 => (1u32..8000).prop_map(|cm| f64::from(cm) / 100.0),
        1 => Just(max_range_m),
        1 => Just(0.0),
        1 => prop_oneof![Just(f64::NAN), Just(f64::INFINITY), Just(-1.0), Just(max_range_m + 1.0)],
    ]
}

fn host() -> impl Strategy<Value = String> {
    "[a-z][a-z0-9_]{0,7}"
}

/// ipc timestamp and logger timestamp (a little later).
fn stamps() -> impl Strategy<Value = (f64, f64)> {
    (0.0..2e9f64, 0.0..1.0f64).prop_map(|(t, lag)| (t, t + lag))
}

/// A laser offset on the robot: usually the front/rear default or an x shift, sometimes general.
fn offset(rear: bool) -> impl Strategy<Value = Pose2> {
    let implied = if rear { PI } else { 0.0 };
    prop_oneof![
        Just(Pose2::new(0.0, 0.0, implied)),
        (-0.5..0.5f64).prop_map(move |x| Pose2::new(x, 0.0, implied)),
        (-0.5..0.5f64, -0.5..0.5f64, -PI..PI).prop_map(|(x, y, t)| Pose2::new(x, y, t)),
    ]
}

/// A scan of `n` beams with `geometry` from `source` (the rear laser's offset if `rear`),
/// with random ranges, offset, odometry, timestamps and host.
fn scan_with(
    n: usize,
    geometry: LaserGeometry,
    rear: bool,
    source: ScanSource,
) -> impl Strategy<Value = Scan> {
    (
        prop::collection::vec(range(geometry.max_range_m), n),
        offset(rear),
        pose(),
        stamps(),
        host(),
    )
        .prop_map(
            move |(ranges, laser_offset, odometry, (t, lt), host)| Scan {
                ranges: ranges.into(),
                geometry,
                laser_offset,
                odometry,
                timestamp_s: t,
                logger_timestamp_s: lt,
                host,
                source,
                line: 0,
            },
        )
}

fn old_format_scan() -> impl Strategy<Value = Scan> {
    (
        prop::sample::select(vec![180usize, 360]),
        prop::sample::select(vec![81.83, 50.0, 30.0, 81.9]),
        any::<bool>(),
    )
        .prop_flat_map(|(n, max_range_m, rear)| {
            let source = if rear {
                ScanSource::Rlaser
            } else {
                ScanSource::Flaser
            };
            scan_with(
                n,
                LaserGeometry::for_old_format(n, max_range_m),
                rear,
                source,
            )
        })
}

fn robotlaser_scan() -> impl Strategy<Value = Scan> {
    (1usize..400, -PI..0.0f64, 0.0005..0.02f64, 1.0..100.0f64).prop_flat_map(
        |(n, start, inc, max_range_m)| {
            let geometry = LaserGeometry {
                start_angle_rad: start,
                angle_increment_rad: inc,
                max_range_m,
            };
            scan_with(n, geometry, false, ScanSource::RobotLaser1)
        },
    )
}

/// Writes the scans (with the header) and reads them back with the default options.
fn round_trip(scans: &[Scan]) -> Result<Vec<Scan>, TestCaseError> {
    let mut w = CarmenWriter::new(Vec::new());
    w.write_header()
        .map_err(|e| TestCaseError::fail(e.to_string()))?;
    for s in scans {
        w.write_scan(s)
            .map_err(|e| TestCaseError::fail(format!("write: {e}")))?;
    }
    let bytes = w.into_inner();
    let reader = CarmenReader::new(
        Cursor::new(bytes),
        "round-trip.clf",
        ReaderOptions::default(),
    );
    let mut back = Vec::new();
    for record in reader {
        match record.map_err(|e| TestCaseError::fail(format!("read: {e}")))? {
            Record::Scan(s) => back.push(s),
            Record::Param(_) => {}
        }
    }
    Ok(back)
}

fn same_range(a: f64, b: f64) -> bool {
    a.to_bits() == b.to_bits() || (a.is_nan() && b.is_nan())
}

/// Everything but the line number agrees; the laser offset to `offset_tol` (ROBOTLASER1
/// recovers it as `robot.between(laser)`), all else exactly.
fn assert_same_scan(want: &Scan, got: &Scan, offset_tol: f64) -> Result<(), TestCaseError> {
    prop_assert_eq!(got.source, want.source);
    prop_assert_eq!(got.ranges.len(), want.ranges.len());
    for (i, (a, b)) in want.ranges.iter().zip(&got.ranges).enumerate() {
        prop_assert!(same_range(a, b), "range {}: wrote {}, read {}", i, a, b);
        prop_assert_eq!(want.is_return(a), got.is_return(b));
    }
    prop_assert_eq!(got.geometry, want.geometry);
    prop_assert_eq!(got.odometry, want.odometry);
    let (a, b) = (want.laser_offset, got.laser_offset);
    prop_assert!(
        (a.x - b.x).abs() <= offset_tol
            && (a.y - b.y).abs() <= offset_tol
            && wrap_angle(a.theta - b.theta).abs() <= offset_tol,
        "offset {:?} read back as {:?}",
        a,
        b
    );
    prop_assert_eq!(got.timestamp_s.to_bits(), want.timestamp_s.to_bits());
    prop_assert_eq!(
        got.logger_timestamp_s.to_bits(),
        want.logger_timestamp_s.to_bits()
    );
    prop_assert_eq!(&got.host, &want.host);
    Ok(())
}

proptest! {
    #![proptest_config(ProptestConfig::with_cases(64))]

    #[test]
    fn flaser_and_rlaser_scans_read_back_as_written(
        scans in prop::collection::vec(old_format_scan(), 1..8),
    ) {
        let back = round_trip(&scans)?;
        prop_assert_eq!(back.len(), scans.len());
        for (want, got) in scans.iter().zip(&back) {
            assert_same_scan(want, got, 0.0)?;
        }
    }

    #[test]
    fn robotlaser1_scans_read_back_as_written(
        scans in prop::collection::vec(robotlaser_scan(), 1..8),
    ) {
        let back = round_trip(&scans)?;
        prop_assert_eq!(back.len(), scans.len());
        for (want, got) in scans.iter().zip(&back) {
            // Rounding of odometry ⊕ offset and back, at poses up to ~1.4 km from the origin.
            assert_same_scan(want, got, 1e-9)?;
        }
    }

    #[test]
    fn mixed_old_format_and_robotlaser1_logs_keep_their_order(
        scans in prop::collection::vec(prop_oneof![old_format_scan(), robotlaser_scan()], 1..10),
    ) {
        let back = round_trip(&scans)?;
        let sources: Vec<ScanSource> = back.iter().map(|s| s.source).collect();
        let want: Vec<ScanSource> = scans.iter().map(|s| s.source).collect();
        prop_assert_eq!(sources, want);
        for (want, got) in scans.iter().zip(&back) {
            prop_assert_eq!(got.timestamp_s.to_bits(), want.timestamp_s.to_bits());
        }
    }
}
