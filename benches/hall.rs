//! One processed scan in the large hall (`maps/hall`: 90 m × 64 m, 50 m laser, 181 beams,
//! scans 1.05 m apart), 30 particles: the per-scan cost that issue 12 is about.
//!
//! Run with `cargo bench --bench hall` (the warm-up takes about 20 s of CPU).
//!
//! - `hall/step_30_particles`: a `Mapper` with `MapperConfig` defaults (30 particles, seed
//!   0) is warmed up on the first 300 scans of `maps/hall/log.clf.gz` (the whole perimeter
//!   lap and the start of the second lap: every particle's map covers the hall) and brought
//!   to just before the next scan it processes. The timed part is `Mapper::process` of that
//!   scan, on a fresh `Mapper::clone()` of the warm filter made outside the timing, as
//!   `filter/step_30_particles` does for the office: predict, match (and the wide search if
//!   it triggers), weight, insert and update the field for every particle, normalise, maybe
//!   resample. The clone shares every tile with the warm filter, so every tile the step
//!   writes is copied first (the cost of a step right after a resampling); the fixture line
//!   printed before the bench says how much that is. Throughput: particles.
//!
//! It reads only `maps/hall` (shipped with the repository).

mod common;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use gridslam::filter::MapperConfig;
use gridslam::log::{detect_no_return_range, read_all, set_max_range, ReaderOptions};
use std::hint::black_box;
use std::path::Path;
use std::time::{Duration, Instant};

const WARM_UP_SCANS: usize = 300;

fn hall_step_bench(c: &mut Criterion) {
    let path = Path::new(env!("CARGO_MANIFEST_DIR")).join("maps/hall/log.clf.gz");
    let (mut scans, _, _) =
        read_all(&path, &ReaderOptions::default()).expect("maps/hall/log.clf.gz reads");
    // As `gridslam map` does: the log's repeated largest reading is "no return".
    if let Some(marker) = detect_no_return_range(&scans) {
        set_max_range(&mut scans, marker.range_m);
    }
    let cfg = MapperConfig::default();
    let particles = cfg.particles;
    let t0 = Instant::now();
    let (warm, next) = common::warm_mapper(cfg, &scans, WARM_UP_SCANS);
    let warm_s = t0.elapsed().as_secs_f64();
    let (step, grid_copies, field_copy_bytes) = common::copies_of_one_step(&warm, &scans[next]);
    eprintln!(
        "hall fixture: warm-up over {next} scans ({} processed) took {warm_s:.2} s; the timed \
         step is scan {next}: Neff {:.1}, resampled {}, wide search ran {}, {:.1} evaluations \
         per match, {:.1} MiB of maps; on a clone it copies {grid_copies} grid tiles and \
         {:.1} MiB of field tiles",
        warm.stats().len(),
        step.neff,
        step.resampled,
        step.wide.ran,
        step.mean_evaluations,
        warm.map_bytes() as f64 / (1024.0 * 1024.0),
        field_copy_bytes as f64 / (1024.0 * 1024.0)
    );

    let mut group = c.benchmark_group("hall");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_secs(1))
        .measurement_time(Duration::from_secs(7));
    group.throughput(Throughput::Elements(particles as u64));
    group.bench_function(format!("step_{particles}_particles"), |b| {
        b.iter_batched(
            || warm.clone(),
            |mut m| {
                let s = m.process(black_box(&scans[next]));
                debug_assert!(matches!(s, Ok(Some(_))));
                m // dropped outside the timing
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

criterion_group! {
    name = benches;
    config = common::criterion();
    targets = hall_step_bench
}
criterion_main!(benches);
