//! Occupancy-grid benches: inserting one scan, cloning a particle's map, and inserting into a
//! fresh clone (the copy-on-write cost a resampled particle pays).
//!
//! Run with `cargo bench --bench grid`. Input: the simulated office log (seed 1), a particle's
//! map built from 300 scans spread over the whole route at their true poses (0.05 m cells),
//! and the odd-numbered scan (not in the map) with the most returns between 1 and 15 m,
//! inserted at its true pose with the usable range cut at 15 m.
//!
//! Throughput: for insertion, cell visits of the ray caster (the sum of the Bresenham lengths
//! of the beams); for cloning, tiles.
//!
//! `insert_scan_into_fresh_clone` copies the same dozen tiles every iteration, so source and
//! destination are in cache: it is the lower bound of the copy-on-write cost. Spread over 30
//! particles' maps the copies miss the cache (see the `filter` bench).

mod common;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use gridslam::grid::{InsertScratch, Tile};
use std::hint::black_box;

fn grid_benches(c: &mut Criterion) {
    let log = common::office_log();
    let map = common::office_map(&log);
    let k = common::pick_scan(&log);
    let (origin, beams) =
        common::world_beams(&log.scans[k], log.truth[k].1, common::BENCH_USABLE_RANGE_M);
    let cells = common::cells_touched(&map, origin, &beams);
    let tiles = map.tile_count();

    // How many tiles one insertion copies in a clone.
    let mut probe = map.clone();
    probe
        .insert_scan(origin, &beams, &mut InsertScratch::default())
        .expect("the scan fits the map");
    let copied = probe
        .tiles()
        .filter(|(t, _)| !probe.shares_tile_with(&map, *t))
        .count();
    eprintln!(
        "grid fixture: {}; {} beams inserted, {cells} cell visits; map of {tiles} tiles \
         ({} KiB each); one insertion into a clone copies {copied} tiles",
        common::describe_scan(&log, k),
        beams.len(),
        Tile::BYTES / 1024,
    );

    let mut group = c.benchmark_group("grid");

    group.throughput(Throughput::Elements(cells));
    // A second, identical map that shares no tile with `map`: the loop measures insertion
    // into a map owned alone (no copy-on-write).
    let mut owned = common::office_map(&log);
    let mut scratch = InsertScratch::default();
    group.bench_function("insert_scan_into_owned_map", |b| {
        b.iter(|| {
            owned
                .insert_scan(black_box(origin), black_box(&beams), &mut scratch)
                .expect("the scan fits the map")
        })
    });

    let mut scratch = InsertScratch::default();
    group.bench_function("insert_scan_into_fresh_clone", |b| {
        b.iter_batched(
            || map.clone(),
            |mut g| {
                g.insert_scan(black_box(origin), black_box(&beams), &mut scratch)
                    .expect("the scan fits the map");
                g // dropped outside the timing
            },
            BatchSize::PerIteration,
        )
    });

    group.throughput(Throughput::Elements(tiles as u64));
    group.bench_function("clone_particle_map", |b| {
        b.iter_with_large_drop(|| black_box(&map).clone())
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = common::criterion();
    targets = grid_benches
}
criterion_main!(benches);
