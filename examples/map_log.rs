//! Maps a CARMEN log with the default configuration and writes the map and the trajectory.
//!
//! ```text
//! cargo run --release --example map_log -- LOG [OUT_DIR]
//! cargo run --release --example map_log -- ../shared/data/aces.clf.bz2 out/aces
//! ```
//!
//! `LOG` may be plain, gzip or bzip2 (told by its magic bytes). `OUT_DIR` (default `out`)
//! is created if needed and receives `map.pgm` + `map.yaml` (ROS map_server, 0.05 m cells)
//! and `trajectory.tum` (one pose per scan, ipc timestamps, readable by `evo`).

use gridslam::export::{save_map, write_tum};
use gridslam::filter::MapperConfig;
use gridslam::log::{detect_no_return_range, read_all, set_max_range, ReaderOptions};
use gridslam::slam::map_scans;
use std::error::Error;
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Instant;

/// Observed cells of margin around the exported map.
const MAP_MARGIN_CELLS: i32 = 10;

fn main() -> ExitCode {
    let mut args = std::env::args_os().skip(1);
    let Some(log_path) = args.next().map(PathBuf::from) else {
        eprintln!("usage: map_log LOG [OUT_DIR]   (LOG: a CARMEN log, plain, .gz or .bz2)");
        return ExitCode::from(2);
    };
    let out_dir = args
        .next()
        .map_or_else(|| PathBuf::from("out"), PathBuf::from);
    match run(log_path, out_dir) {
        Ok(()) => ExitCode::SUCCESS,
        Err(e) => {
            // gridslam's errors already include their cause in the message.
            eprintln!("error: {e}");
            ExitCode::FAILURE
        }
    }
}

fn run(log_path: PathBuf, out_dir: PathBuf) -> Result<(), Box<dyn Error>> {
    // Fail on a bad output directory before minutes of mapping.
    std::fs::create_dir_all(&out_dir).map_err(|e| {
        format!(
            "cannot create output directory '{}': {e}",
            out_dir.display()
        )
    })?;

    let t0 = Instant::now();
    let (mut scans, _params, stats) = read_all(&log_path, &ReaderOptions::default())?;
    // Old-format logs do not say what "no return" reads as (Intel 81.83 m, ACES 50 m):
    // take the log's largest reading if it repeats often.
    if let Some(marker) = detect_no_return_range(&scans) {
        set_max_range(&mut scans, marker.range_m);
    }
    println!(
        "read {}: {} scans from {} lines in {:.2} s",
        log_path.display(),
        scans.len(),
        stats.lines,
        t0.elapsed().as_secs_f64()
    );

    let cfg = MapperConfig::default();
    cfg.validate()?;
    let t1 = Instant::now();
    let out = map_scans(&scans, &cfg, cfg.resolution_m, &mut |_| {})?;
    let resampled = out.stats.iter().filter(|s| s.resampled).count();
    println!(
        "mapped with {} particles: {} processed scans, {} resamplings, {} odometry glitches \
         in {:.2} s (filter {:.2} s, refine {:.2} s, render {:.2} s)",
        cfg.particles,
        out.stats.len(),
        resampled,
        out.odometry_glitches,
        t1.elapsed().as_secs_f64(),
        out.timings.filter_s,
        out.timings.refine_s,
        out.timings.render_s
    );

    let image = out.map.to_image(MAP_MARGIN_CELLS);
    let (pgm, yaml, tum) = (
        out_dir.join("map.pgm"),
        out_dir.join("map.yaml"),
        out_dir.join("trajectory.tum"),
    );
    save_map(&image, &pgm, &yaml)?;
    let poses = out.stamped_poses(&scans);
    write_tum(&tum, &poses)?;
    println!(
        "wrote {} ({} × {} cells of {} m), {} and {} ({} poses)",
        pgm.display(),
        image.width,
        image.height,
        image.resolution_m,
        yaml.display(),
        tum.display(),
        poses.len()
    );
    Ok(())
}
