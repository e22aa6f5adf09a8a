//! Particle-filter benches: one full filter step at 30 particles, and resampling.
//!
//! Run with `cargo bench --bench filter`.
//!
//! - `step_30_particles`: a `Mapper` with `MapperConfig` defaults (30 particles, seed 0) is
//!   warmed up on the first 200 scans of the simulated office log (seed 1) and then fed the
//!   scans up to, not including, the next scan it processes. The timed part is
//!   `Mapper::process` of that scan: predict, match, weight, insert and update the field for
//!   every particle (in parallel on rayon's pool), normalise, maybe resample. Each iteration
//!   runs on a fresh `Mapper::clone()` of the warm filter, made outside the timing (the
//!   filter's randomness is derived from (seed, scan, particle), so every iteration does the
//!   very same work). A clone shares every tile with the warm filter, so every tile the step
//!   writes is copied first: this is the cost of a step right after a resampling, when the
//!   particles share their tiles anyway; a step on tiles a particle owns alone is cheaper by
//!   that copying. The fixture line printed before the bench says how much is copied (at
//!   the default scan: ~14 grid and ~14 field tiles per particle, ~13 MiB in all); the copy
//!   runs from and into memory that is not in cache, so it costs far more per tile than
//!   `grid/insert_scan_into_fresh_clone` (which copies the same few tiles, hot, every
//!   iteration) suggests. Throughput: particles.
//! - `step_30_particles_replayed`: the same step, but each iteration's filter is rebuilt by
//!   replaying the log from its first scan (untimed), so its tiles are shared exactly as in
//!   a real run and the figure carries no extra copying. Fewer samples (the replay takes
//!   about 20 steps' time).
//! - `resample_{30,1000}`: `normalized_weights` (ogain 3) then `low_variance_resample` on
//!   seeded random log-weights spread over 200 nats. Throughput: particles.

mod common;

use criterion::{criterion_group, criterion_main, BatchSize, Criterion, Throughput};
use gridslam::filter::{low_variance_resample, normalized_weights, Mapper, MapperConfig};
use rand::{Rng, SeedableRng};
use std::hint::black_box;
use std::time::{Duration, Instant};

const WARM_UP_SCANS: usize = 200;

fn step_bench(c: &mut Criterion) {
    let log = common::office_log();
    let cfg = MapperConfig::default();
    let particles = cfg.particles;
    let t0 = Instant::now();
    let (warm, next) = common::warm_mapper(cfg, &log.scans, WARM_UP_SCANS);
    let warm_s = t0.elapsed().as_secs_f64();
    let (step, grid_copies, field_copy_bytes) = common::copies_of_one_step(&warm, &log.scans[next]);
    eprintln!(
        "filter fixture: warm-up over {next} scans ({} processed) took {warm_s:.2} s; the \
         timed step is scan {next}: Neff {:.1}, resampled {}, {:.1} evaluations per match, \
         {:.1} MiB of maps; on a clone it copies {grid_copies} grid tiles and {:.1} MiB of \
         field tiles",
        warm.stats().len(),
        step.neff,
        step.resampled,
        step.mean_evaluations,
        warm.map_bytes() as f64 / (1024.0 * 1024.0),
        field_copy_bytes as f64 / (1024.0 * 1024.0)
    );

    let mut group = c.benchmark_group("filter");
    group.throughput(Throughput::Elements(particles as u64));
    group.bench_function(format!("step_{particles}_particles"), |b| {
        b.iter_batched(
            || warm.clone(),
            |mut m| {
                let s = m.process(black_box(&log.scans[next]));
                debug_assert!(matches!(s, Ok(Some(_))));
                m // dropped outside the timing
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();

    // The same step on a filter replayed from the first scan (untimed), so that its tiles
    // are shared exactly as in a real run. The replay costs ~20 steps, hence the short
    // measurement.
    let replay = || {
        let mut m = Mapper::new(warm.config().clone()).expect("the configuration is valid");
        for scan in &log.scans[..next] {
            m.process(scan).expect("the simulated log maps");
        }
        m
    };
    let mut group = c.benchmark_group("filter");
    group
        .sample_size(10)
        .warm_up_time(Duration::from_millis(500))
        .measurement_time(Duration::from_millis(300));
    group.throughput(Throughput::Elements(particles as u64));
    group.bench_function(format!("step_{particles}_particles_replayed"), |b| {
        b.iter_batched(
            replay,
            |mut m| {
                let s = m.process(black_box(&log.scans[next]));
                debug_assert!(matches!(s, Ok(Some(_))));
                m
            },
            BatchSize::PerIteration,
        )
    });
    group.finish();
}

fn resampling_bench(c: &mut Criterion) {
    let mut group = c.benchmark_group("filter");
    let mut rng = rand_pcg::Pcg64Mcg::seed_from_u64(5);
    for n in [30usize, 1000] {
        let log_weights: Vec<f64> = (0..n).map(|_| rng.gen_range(-200.0..0.0)).collect();
        let u0: f64 = rng.gen();
        group.throughput(Throughput::Elements(n as u64));
        group.bench_function(format!("resample_{n}"), |b| {
            b.iter(|| {
                let w = normalized_weights(black_box(&log_weights), 3.0);
                low_variance_resample(&w, black_box(u0))
            })
        });
    }
    group.finish();
}

criterion_group! {
    name = benches;
    config = common::criterion();
    targets = step_bench, resampling_bench
}
criterion_main!(benches);
