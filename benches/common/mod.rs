//! Fixtures shared by the benches: one simulated office log (deterministic, seed 1) and the
//! maps built from it at the true poses.
//!
//! Not every bench uses every helper, hence the `dead_code` allowance.
#![allow(dead_code)]

use criterion::Criterion;
use gridslam::geometry::{Point2, Pose2};
use gridslam::grid::{
    for_each_cell_on_line, GridGeometry, InsertScratch, LogOddsConfig, MapLimits, TiledGrid,
    WorldBeam,
};
use gridslam::log::Scan;
use gridslam::matching::PreparedScan;
use gridslam::sim::{office_route, office_world, simulate, Route, SimConfig, SimOutput};
use std::time::Duration;

/// Cell size of the particles' maps (MapperConfig's default), metres.
pub const RESOLUTION_M: f64 = 0.05;
/// Returns past this are cut to it and only clear, metres: the benches insert "realistic
/// indoor" scans with ranges of 1–15 m.
pub const BENCH_USABLE_RANGE_M: f64 = 15.0;
/// Number of scans inserted to build "a particle's map".
pub const MAP_SCANS: usize = 300;

/// Criterion settings that keep `cargo bench` within a few minutes on 2 shared cores.
pub fn criterion() -> Criterion {
    Criterion::default()
        .sample_size(20)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(3))
}

/// The office log: default simulator settings (0.4 m/s, 5 Hz, 180 beams, 30 m sensor).
pub fn office_log() -> SimOutput {
    let route = Route::new(office_route()).expect("the built-in office route is valid");
    simulate(&office_world(), &route, &SimConfig::default())
        .expect("the built-in office world and route simulate")
}

/// An empty grid with the mapper's default cell size and sensor model.
pub fn empty_grid() -> TiledGrid {
    TiledGrid::new(
        GridGeometry::new(RESOLUTION_M).expect("positive resolution"),
        &LogOddsConfig::default(),
        MapLimits::default(),
    )
}

/// World beams and laser origin of `scan` for a robot at `pose`.
pub fn world_beams(scan: &Scan, pose: Pose2, usable_range_m: f64) -> (Point2, Vec<WorldBeam>) {
    let prepared = PreparedScan::new(scan, usable_range_m, 0);
    let mut beams = Vec::new();
    let origin = prepared.world_beams(pose, &mut beams);
    (origin, beams)
}

/// Inserts the scans `indices` of `log` at their true poses into `grid`.
pub fn insert_true(grid: &mut TiledGrid, log: &SimOutput, indices: impl Iterator<Item = usize>) {
    let mut scratch = InsertScratch::default();
    for k in indices {
        let (origin, beams) = world_beams(&log.scans[k], log.truth[k].1, BENCH_USABLE_RANGE_M);
        grid.insert_scan(origin, &beams, &mut scratch)
            .expect("true poses stay inside the map limits");
    }
}

/// `count` scan indices spread evenly over the whole log, all even, so that odd scans are
/// never in the map built from them.
pub fn spread_indices(log: &SimOutput, count: usize) -> Vec<usize> {
    let n = log.scans.len();
    (0..count).map(|i| (i * n / count) & !1).collect()
}

/// "A particle's map": [`MAP_SCANS`] scans spread over the whole office route, inserted at
/// their true poses. It covers the whole building, as a particle's map does at the end of
/// the run.
pub fn office_map(log: &SimOutput) -> TiledGrid {
    let mut g = empty_grid();
    insert_true(&mut g, log, spread_indices(log, MAP_SCANS).into_iter());
    g
}

/// Number of cell visits the ray caster makes for these beams: the sum of the Bresenham
/// lengths `max(|dx|, |dy|) + 1` from the origin cell to each endpoint cell (cells crossed
/// by several beams are counted once per beam, as the traversal visits them).
pub fn cells_touched(grid: &TiledGrid, origin: Point2, beams: &[WorldBeam]) -> u64 {
    let g = grid.geometry();
    let o = g.cell_of(origin);
    let mut n = 0u64;
    for b in beams {
        for_each_cell_on_line(o, g.cell_of(b.end), |_| n += 1);
    }
    n
}

/// The odd scan (so not in [`office_map`]) with the most returns between 1 and 15 m: a
/// "realistic indoor scan" for the insertion and matching benches.
pub fn pick_scan(log: &SimOutput) -> usize {
    let in_band = |s: &Scan| {
        s.ranges
            .iter()
            .filter(|&r| s.is_return(r) && (1.0..=BENCH_USABLE_RANGE_M).contains(&r))
            .count()
    };
    (1..log.scans.len())
        .step_by(2)
        .max_by_key(|&k| (in_band(&log.scans[k]), usize::MAX - k))
        .expect("the office log has scans")
}

/// One line describing a scan's ranges, printed by the benches so the figures can be read
/// against the input.
pub fn describe_scan(log: &SimOutput, k: usize) -> String {
    let s = &log.scans[k];
    let returns: Vec<f64> = s.ranges.iter().filter(|&r| s.is_return(r)).collect();
    let (lo, hi) = returns
        .iter()
        .fold((f64::INFINITY, 0.0f64), |(a, b), &r| (a.min(r), b.max(r)));
    let mean = returns.iter().sum::<f64>() / returns.len().max(1) as f64;
    format!(
        "scan {k} of {}: {} beams, {} returns, range {lo:.2}–{hi:.2} m (mean {mean:.2} m), usable range cut at {BENCH_USABLE_RANGE_M} m",
        log.scans.len(),
        s.ranges.len(),
        returns.len()
    )
}

/// A mapper with `cfg` warmed on `scans[..warm_up]` and brought to just before the next
/// scan it processes (the scans in between only move the particles), and that scan's index.
pub fn warm_mapper(
    cfg: gridslam::filter::MapperConfig,
    scans: &[Scan],
    warm_up: usize,
) -> (gridslam::filter::Mapper, usize) {
    let mut warm = gridslam::filter::Mapper::new(cfg).expect("the configuration is valid");
    for scan in &scans[..warm_up] {
        warm.process(scan).expect("the log maps");
    }
    // Find the next processed scan on a throw-away clone.
    let mut probe = warm.clone();
    let next = (warm_up..scans.len())
        .find(|&k| probe.process(&scans[k]).expect("the log maps").is_some())
        .expect("the log goes on past the warm-up");
    for scan in &scans[warm_up..next] {
        warm.process(scan).expect("the log maps");
    }
    (warm, next)
}

/// The statistics of processing `scan` on a clone of `warm`, and the grid tiles and field
/// bytes that step copies (all particles together, each copy counted once).
pub fn copies_of_one_step(
    warm: &gridslam::filter::Mapper,
    scan: &Scan,
) -> (gridslam::filter::StepStats, usize, u64) {
    let mut m = warm.clone();
    let step = m
        .process(scan)
        .expect("the log maps")
        .expect("the scan is a processed one");
    let mut grid_copies = 0;
    for (before, after) in warm.particles().iter().zip(m.particles()) {
        grid_copies += after
            .grid
            .tiles()
            .filter(|(t, _)| !after.grid.shares_tile_with(&before.grid, *t))
            .count();
    }
    let mut seen = std::collections::HashSet::new();
    for p in warm.particles() {
        p.field.unique_bytes(&mut seen);
    }
    let field_bytes = m
        .particles()
        .iter()
        .map(|p| p.field.unique_bytes(&mut seen))
        .sum();
    (step, grid_copies, field_bytes)
}
