//! Scan-matching benches: keeping the likelihood field exact after one insertion, one
//! hill-climbing match, and one score evaluation.
//!
//! Run with `cargo bench --bench matching`. Input: the simulated office log (seed 1), a
//! particle's map built from 300 scans spread over the route at their true poses (0.05 m
//! cells), its likelihood field (default `FieldConfig`: sigma 0.05 m, cut-off 3 sigma), and the
//! odd-numbered scan (not in the map) with the most returns between 1 and 15 m.
//!
//! - `field_update_*`: the scan is inserted at its true pose; the timed part is
//!   `LikelihoodField::update` with the cells that flipped. `owned` has the field's tiles
//!   around those cells unshared beforehand (a value-preserving update against the old grid,
//!   untimed), so it measures the update alone; `after_clone` starts from a fresh clone of
//!   the field and so also pays for copying the shared tiles it writes (a particle right after
//!   resampling). Throughput: flipped cells.
//! - `hill_climb`: from the true pose moved 5 cm in x and 2° in heading. Throughput: beam
//!   evaluations (hit beams × score evaluations of the climb); matches/s is 1 / time.
//! - `scan_score`: one evaluation at the true pose. Throughput: hit beams.
//! - `branch_and_bound_1m_10deg`: the same scan against the map's likelihood field as a
//!   score patch (7 precomputed levels), from the true pose moved 0.6 m and 6°, over a
//!   ±1 m × ±10° window (a loop-closure search). `precompute_grids_7` builds the 7 levels
//!   for that patch. Throughput: hit beams.

mod common;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use gridslam::geometry::Pose2;
use gridslam::grid::InsertScratch;
use gridslam::matching::{
    branch_and_bound, hill_climb, scan_score, FieldConfig, LikelihoodField, MatcherConfig,
    PrecomputedGrids, PreparedScan, SearchWindow,
};
use std::hint::black_box;

fn field_benches(c: &mut Criterion) {
    let log = common::office_log();
    let before = common::office_map(&log);
    let field = LikelihoodField::from_grid(&before, &FieldConfig::default());
    let k = common::pick_scan(&log);
    let (origin, beams) =
        common::world_beams(&log.scans[k], log.truth[k].1, common::BENCH_USABLE_RANGE_M);
    let mut after = before.clone();
    let mut scratch = InsertScratch::default();
    after
        .insert_scan(origin, &beams, &mut scratch)
        .expect("the scan fits the map");
    let flipped = scratch.flipped.clone();
    eprintln!(
        "field fixture: {}; insertion flips {} cells; field of {} tiles, radius {} cells",
        common::describe_scan(&log, k),
        flipped.len(),
        field.tile_count(),
        field.radius_cells()
    );
    // Guard against a silently empty bench: the update must have work to do.
    assert!(!flipped.is_empty(), "the bench scan flips no cell");

    let mut group = c.benchmark_group("matching");
    group.throughput(Throughput::Elements(flipped.len() as u64));
    group.bench_function("field_update_owned", |b| {
        b.iter_batched(
            || {
                let mut f = field.clone();
                // Same values (the field is exact for `before`), but the tiles around the
                // flipped cells are now this clone's own.
                f.update(&before, &flipped);
                f
            },
            |mut f| {
                f.update(black_box(&after), black_box(&flipped));
                f
            },
            BatchSize::PerIteration,
        )
    });
    group.bench_function("field_update_after_clone", |b| {
        b.iter_batched(
            || field.clone(),
            |mut f| {
                f.update(black_box(&after), black_box(&flipped));
                f
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

fn matcher_benches(c: &mut Criterion) {
    let log = common::office_log();
    let map = common::office_map(&log);
    let field = LikelihoodField::from_grid(&map, &FieldConfig::default());
    let k = common::pick_scan(&log);
    let hits = PreparedScan::new(&log.scans[k], common::BENCH_USABLE_RANGE_M, 0).hits;
    let truth = log.truth[k].1;
    let start = Pose2::new(truth.x + 0.05, truth.y, truth.theta + 2f64.to_radians());
    let cfg = MatcherConfig::default();
    let m = hill_climb(&field, start, &hits, &cfg);
    let err = truth.between(m.pose);
    eprintln!(
        "matcher fixture: {} hit beams; climb from 5 cm / 2° off: {} evaluations, ends \
         {:.1} mm / {:.2}° from the truth (score {:.1}, accepted {})",
        hits.len(),
        m.evaluations,
        1000.0 * err.translation_norm(),
        err.theta.to_degrees().abs(),
        m.score,
        m.accepted
    );

    let mut group = c.benchmark_group("matching");
    group.throughput(Throughput::Elements(
        hits.len() as u64 * m.evaluations as u64,
    ));
    group.bench_function("hill_climb_5cm_2deg", |b| {
        b.iter(|| hill_climb(black_box(&field), black_box(start), black_box(&hits), &cfg))
    });
    group.throughput(Throughput::Elements(hits.len() as u64));
    group.bench_function("scan_score", |b| {
        b.iter(|| scan_score(black_box(&field), black_box(truth), black_box(&hits)))
    });
    group.finish();
}

fn branch_and_bound_benches(c: &mut Criterion) {
    let log = common::office_log();
    let map = common::office_map(&log);
    let field = LikelihoodField::from_grid(&map, &FieldConfig::default());
    let (lo, hi) = map.known_bounds().expect("the bench map is not empty");
    let patch = field.score_patch(lo, hi);
    let grids = PrecomputedGrids::new(&patch, 7);
    let k = common::pick_scan(&log);
    let hits = PreparedScan::new(&log.scans[k], common::BENCH_USABLE_RANGE_M, 0).hits;
    let truth = log.truth[k].1;
    let start = Pose2::new(
        truth.x + 0.6,
        truth.y - 0.3,
        truth.theta + 6f64.to_radians(),
    );
    let window = SearchWindow {
        linear_m: 1.0,
        angular_rad: 10f64.to_radians(),
    };
    let m =
        branch_and_bound(&grids, &hits, start, &window, 0.3).expect("the truth is in the window");
    let err = truth.between(m.pose);
    eprintln!(
        "branch-and-bound fixture: {}x{} patch, {} KiB of grids, {} hit beams; found the truth \
         within {:.1} mm / {:.2}° (score {:.3}) visiting {} nodes",
        patch.width,
        patch.height,
        grids.bytes() / 1024,
        hits.len(),
        1000.0 * err.translation_norm(),
        err.theta.to_degrees().abs(),
        m.score,
        m.nodes_visited
    );
    let mut group = c.benchmark_group("matching");
    group.throughput(Throughput::Elements(hits.len() as u64));
    group.bench_function("branch_and_bound_1m_10deg", |b| {
        b.iter(|| {
            branch_and_bound(
                black_box(&grids),
                black_box(&hits),
                black_box(start),
                &window,
                0.3,
            )
        })
    });
    group.bench_function("precompute_grids_7", |b| {
        b.iter(|| PrecomputedGrids::new(black_box(&patch), 7))
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = common::criterion();
    targets = field_benches, matcher_benches, branch_and_bound_benches
}
criterion_main!(benches);
