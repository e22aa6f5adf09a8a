//! The map check's cost against the work it follows: checking every scan of the simulated
//! office log against the map of its true poses, next to rendering that map from the same
//! poses (`slam::map_scans` renders the final map, then checks it).
//!
//! Run with `cargo bench --bench map_check`. The check casts one ray per beam through the
//! map, in parallel over the scans; rendering casts the same rays sequentially and writes
//! cells. On Intel the check adds 3–4 % to a run's CPU time (README, "Map check").

mod common;

use criterion::{criterion_group, criterion_main, Criterion, Throughput};
use gridslam::check::{check_map, CheckConfig};
use gridslam::filter::MapperConfig;
use gridslam::geometry::Pose2;
use gridslam::render::{render_map, RenderConfig};
use std::hint::black_box;

fn map_check_benches(c: &mut Criterion) {
    let log = common::office_log();
    let poses: Vec<Pose2> = log.truth.iter().map(|&(_, p)| p).collect();
    let cfg = MapperConfig::default();
    let render_cfg = RenderConfig::of_mapper(&cfg, common::RESOLUTION_M);
    let map = render_map(&log.scans, &poses, &render_cfg).expect("the true poses render");
    let mut group = c.benchmark_group("map_check");
    group.throughput(Throughput::Elements(log.scans.len() as u64));
    group.bench_function("render_every_scan", |b| {
        b.iter(|| render_map(black_box(&log.scans), &poses, &render_cfg).unwrap())
    });
    group.bench_function("check_every_scan", |b| {
        b.iter(|| {
            check_map(
                black_box(&log.scans),
                &poses,
                &map,
                cfg.max_usable_range_m,
                &CheckConfig::default(),
            )
            .unwrap()
        })
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = common::criterion();
    targets = map_check_benches
}
criterion_main!(benches);
