//! `gridslam map`: the particle filter on a log, with all outputs.

use super::config::{FilterFlags, RunFlags};
use super::input::InputFlags;
use super::memory::resident_bytes;
use super::progress::progress_bar;
use anyhow::{Context, Result};
use clap::Args;
use gridslam::backend::BackendStats;
use gridslam::check::CheckReport;
use gridslam::export::{poses_for_scans, read_tum};
use gridslam::export::{PreviewLink, CLOSURE_RGB, REJECTED_CLOSURE_RGB};
use gridslam::filter::{MapperConfig, StepStats};
use gridslam::log::{beam_stride, decimate_scans, LogStats, NoReturnMarker, ScanLog, Scans};
use gridslam::output::OutputDir;
use gridslam::slam::{check_trajectory, map_log_cancellable, SlamError, Timings};
use serde::Serialize;
use std::path::PathBuf;
use std::time::Instant;

/// Map a log: writes map.pgm, map.yaml, map.png, trajectory.tum, stats.json, config.toml.
#[derive(Debug, Args)]
pub struct MapArgs {
    /// CARMEN log (plain, .gz or .bz2), ROS 1 bag, ROS 2 MCAP or SQLite bag (file or bag
    /// directory); the format is told by the content, not the name.
    pub log: PathBuf,
    /// Output directory (created; an existing non-empty one needs --force).
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Overwrite gridslam's files in an existing output directory.
    #[arg(long)]
    pub force: bool,
    /// Cell size of the exported map, metres (default: the matching resolution).
    #[arg(long, value_name = "M")]
    pub map_resolution: Option<f64>,
    /// Worker threads (default: all cores). The result does not depend on it.
    #[arg(long, short = 'j')]
    pub threads: Option<usize>,
    /// No progress bar.
    #[arg(long, short = 'q')]
    pub quiet: bool,
    /// Do not map: check this TUM trajectory (any mapper's, matched to the scans by
    /// timestamp) against the map it implies. Writes map.pgm, map.yaml, map.png, check.json.
    #[arg(long, value_name = "TRAJECTORY.tum")]
    pub check_only: Option<PathBuf>,
    /// Draw the loop closures on map.png: accepted orange, rejected by the robust kernel
    /// teal, between the final poses of the two scans.
    #[arg(long)]
    pub draw_closures: bool,
    #[command(flatten)]
    pub input: InputFlags,
    #[command(flatten)]
    pub run: RunFlags,
    #[command(flatten)]
    pub filter: FilterFlags,
}

/// A resident-memory sample taken during the run.
#[derive(Debug, Serialize)]
struct MemorySample {
    scans_done: usize,
    rss_bytes: u64,
}

/// stats.json.
#[derive(Debug, Serialize)]
struct RunStats<'a> {
    gridslam_version: &'static str,
    log: String,
    scans: usize,
    processed_scans: usize,
    resampling_steps: usize,
    /// Processed scans where the wide search ran, where its match was taken, and where
    /// that overrode the odometry beyond the motion model's 3 sigma.
    wide_searches: usize,
    wide_taken: usize,
    odometry_overrides: usize,
    odometry_glitches: usize,
    /// The angle the filter's map frame was turned by from the odometry's, degrees
    /// (`align_to_walls`); the outputs are in the odometry's frame.
    map_rotation_deg: f64,
    /// Every n-th beam of the log's densest laser was mapped (`min_beam_spacing_deg`).
    beam_stride: usize,
    /// Processed scans where some particle's match was blind (`matcher.blind_score`) and
    /// it dead-reckoned.
    blind_scans: usize,
    /// The odometry's systematic error learnt from the sharp scans' corrections.
    odometry_bias: gridslam::filter::OdometryBiasEstimate,
    particles: usize,
    seed: u64,
    threads: usize,
    refined: bool,
    loop_closure: bool,
    /// False when the log's scans exceeded `scan_memory_mib` and each later stage read
    /// them again from the file.
    scans_in_memory: bool,
    backend: Option<&'a BackendStats>,
    no_return_marker_m: Option<f64>,
    timings: Timings,
    read_s: f64,
    write_s: f64,
    total_s: f64,
    peak_rss_bytes: Option<u64>,
    peak_map_bytes: u64,
    memory_samples: Vec<MemorySample>,
    log_stats: &'a LogStats,
    steps: &'a [StepStats],
    check: Option<&'a CheckReport>,
}

/// Beams closer than this (0.3°) make a biased map when every one is mapped: measured at
/// 0.17° (the 1 km loop 0.12 m off with every beam; README, "Known limitation: lasers with
/// many beams per degree").
const DENSE_LASER_INCREMENT_RAD: f64 = 0.3 * std::f64::consts::PI / 180.0;

/// The stride `min_beam_spacing_deg` gives the log's densest laser, and that laser's
/// angle increment, radians.
fn finest_beam_stride(stats: &LogStats, cfg: &MapperConfig) -> Option<(usize, f64)> {
    let increment = stats.finest_beam_increment_rad?;
    Some((
        beam_stride(increment, cfg.min_beam_spacing_rad()),
        increment,
    ))
}

/// The warning for a log whose laser is that dense and a run that maps its beams that
/// close (`--min-beam-spacing` turned down) and inserts every one.
fn dense_laser_warning(stats: &LogStats, cfg: &MapperConfig) -> Option<String> {
    let (stride, increment) = finest_beam_stride(stats, cfg)?;
    let mapped = increment * stride as f64;
    (mapped < DENSE_LASER_INCREMENT_RAD && cfg.insert_beam_spacing_cells == 0.0).then(|| {
        format!(
            "warning: the laser's beams are {:.2} deg apart and --min-beam-spacing {} maps \
             them {:.2} deg apart; mapping beams that close biases the map (README, 'Known \
             limitation: lasers with many beams per degree'): leave --min-beam-spacing at \
             its default (1)",
            increment.to_degrees(),
            cfg.min_beam_spacing_deg,
            mapped.to_degrees()
        )
    })
}

/// The warning when the scans overrode the odometry beyond the motion model's 3 sigma:
/// how often, and the largest correction.
fn override_warning(steps: &[StepStats]) -> Option<String> {
    let overrides: Vec<_> = steps
        .iter()
        .filter(|s| s.wide.beyond_motion_3_sigma)
        .filter_map(|s| s.wide.correction.map(|c| (s, c)))
        .collect();
    let (s, c) = overrides.iter().max_by(|a, b| {
        let size = |c: &gridslam::Pose2| c.translation_norm() + c.theta.abs();
        size(&a.1).total_cmp(&size(&b.1))
    })?;
    Some(format!(
        "warning: the scans overrode the odometry beyond the motion model's 3 sigma at {} of \
         {} processed scans; largest correction {:.2} m, {:.1} deg at scan {} (t {:.1} s); \
         stats.json 'wide' has each",
        overrides.len(),
        steps.len(),
        c.translation_norm(),
        c.theta.to_degrees(),
        s.scan_index,
        s.timestamp_s
    ))
}

/// The closures the back end found, as segments between the final poses of their scans.
fn closure_links(output: &gridslam::slam::SlamOutput) -> Vec<PreviewLink> {
    let Some(b) = &output.backend else {
        return Vec::new();
    };
    b.stats
        .closures
        .iter()
        .filter_map(|c| {
            let (from, to) = (output.poses.get(c.anchor_scan)?, output.poses.get(c.scan)?);
            Some(PreviewLink {
                from: from.translation(),
                to: to.translation(),
                rgb: if c.kept {
                    CLOSURE_RGB
                } else {
                    REJECTED_CLOSURE_RGB
                },
            })
        })
        .collect()
}

pub fn run(args: &MapArgs) -> Result<()> {
    let t_start = Instant::now();
    let cfg: MapperConfig = args.filter.build(Some(&args.run))?;
    let map_resolution = args.map_resolution.unwrap_or(cfg.resolution_m);
    anyhow::ensure!(
        map_resolution.is_finite() && map_resolution > 0.0 && map_resolution <= 10.0,
        "--map-resolution is {map_resolution}, must lie in (0, 10] metres"
    );
    let out = OutputDir::prepare(&args.output, args.force)?;
    if let Some(tum) = &args.check_only {
        return check_only(args, &cfg, map_resolution, tum, &out);
    }
    let mut log = args.input.load_within(&args.log, cfg.scan_memory_bytes())?;
    if let ScanLog::Memory(scans) = &mut log.scans {
        // Here and in place, so that a dense laser's log is not held twice
        // (`map_log_cancellable` decimates a copy).
        decimate_scans(scans, cfg.min_beam_spacing_rad());
    }
    if let Some(NoReturnMarker {
        range_m, readings, ..
    }) = log.marker
    {
        if !args.quiet {
            eprintln!(
                "no-return marker: {range_m} m ({readings} readings); override with --max-range"
            );
        }
    }
    if let (false, ScanLog::File(_)) = (args.quiet, &log.scans) {
        eprintln!(
            "the log's scans take more than {} MiB: each later stage reads them again from \
             the file (--scan-memory)",
            cfg.scan_memory_mib
        );
    }
    if let Some(w) = dense_laser_warning(&log.stats, &cfg) {
        eprintln!("{w}");
    }
    let read_s = t_start.elapsed().as_secs_f64();
    let bar = progress_bar(log.scans.len() as u64, "scans", args.quiet);
    let mut samples = Vec::new();
    let cancel = super::interrupt::flag();
    let output = map_log_cancellable(
        Scans::from(&log.scans),
        &cfg,
        map_resolution,
        &mut |done| {
            bar.set_position(done as u64);
            if done % 500 == 0 || done == log.scans.len() {
                if let Some((rss, _)) = resident_bytes() {
                    samples.push(MemorySample {
                        scans_done: done,
                        rss_bytes: rss,
                    });
                }
            }
        },
        cancel,
    )
    .map_err(|e| match e {
        SlamError::Cancelled(n) => anyhow::anyhow!(
            "interrupted after {n} of {} scans; nothing was written to '{}'",
            log.scans.len(),
            args.output.display()
        ),
        e => anyhow::Error::new(e).context(format!("mapping '{}'", args.log.display())),
    })?;
    bar.finish_and_clear();
    let t_write = Instant::now();
    let stamped = output.stamped_at(Scans::from(&log.scans));
    let image = output.map.to_image(10);
    out.write_trajectory(&stamped)?;
    let marked = output
        .check
        .as_ref()
        .map(CheckReport::stretch_ranges)
        .unwrap_or_default();
    let links = if args.draw_closures {
        closure_links(&output)
    } else {
        Vec::new()
    };
    out.write_map_overlaid(&image, &output.poses, &marked, &links)?;
    out.write_toml("config.toml", &cfg)?;
    let write_s = t_write.elapsed().as_secs_f64();
    let stats = RunStats {
        gridslam_version: env!("CARGO_PKG_VERSION"),
        log: args.log.display().to_string(),
        scans: log.scans.len(),
        processed_scans: output.processed.len(),
        resampling_steps: output.stats.iter().filter(|s| s.resampled).count(),
        wide_searches: output.stats.iter().filter(|s| s.wide.ran).count(),
        wide_taken: output.stats.iter().filter(|s| s.wide.applied).count(),
        odometry_overrides: output
            .stats
            .iter()
            .filter(|s| s.wide.beyond_motion_3_sigma)
            .count(),
        odometry_glitches: output.odometry_glitches,
        map_rotation_deg: output.frame_rotation_rad.to_degrees(),
        beam_stride: finest_beam_stride(&log.stats, &cfg).map_or(1, |(stride, _)| stride),
        blind_scans: output
            .stats
            .iter()
            .filter(|s| s.blind_particles > 0)
            .count(),
        odometry_bias: output.odometry_bias,
        particles: cfg.particles,
        seed: cfg.seed,
        threads: rayon::current_num_threads(),
        refined: cfg.refine.enabled,
        loop_closure: cfg.backend.enabled,
        scans_in_memory: matches!(log.scans, ScanLog::Memory(_)),
        backend: output.backend.as_ref().map(|b| &b.stats),
        no_return_marker_m: log.marker.map(|m| m.range_m),
        timings: output.timings,
        read_s,
        write_s,
        total_s: t_start.elapsed().as_secs_f64(),
        peak_rss_bytes: resident_bytes().map(|(_, peak)| peak),
        peak_map_bytes: output.peak_map_bytes(),
        memory_samples: samples,
        log_stats: &log.stats,
        steps: &output.stats,
        check: output.check.as_ref(),
    };
    out.write_json("stats.json", &stats)?;
    if let Some(w) = override_warning(&output.stats) {
        eprintln!("{w}");
    }
    if let (false, Some(b)) = (args.quiet, &output.backend) {
        let s = &b.stats;
        eprintln!(
            "back end: {} submaps, {} closures tried, {} found, {} accepted, {} rejected by \
             the robust kernel, cost {:.1} -> {:.1}, {:.2} s",
            s.submaps,
            s.closures_considered,
            s.closures_found,
            s.closures_accepted,
            s.rejected_by_kernel,
            s.cost_before,
            s.cost_after,
            s.total_s
        );
    }
    if !args.quiet {
        eprintln!(
            "mapped {} scans ({} processed, {} resampling steps) in {:.2} s -> {}",
            stats.scans,
            stats.processed_scans,
            stats.resampling_steps,
            stats.total_s,
            out.path().display()
        );
    }
    if let Some(check) = &output.check {
        // The check's one line is the result, not progress: printed even with --quiet.
        eprintln!("{check}");
    }
    Ok(())
}

/// `--check-only`: the check of a given trajectory, no mapping.
fn check_only(
    args: &MapArgs,
    cfg: &MapperConfig,
    map_resolution: f64,
    tum: &std::path::Path,
    out: &OutputDir,
) -> Result<()> {
    let log = args.input.load(&args.log)?;
    let trajectory = read_tum(tum)?;
    let total = log.scans.len();
    let (scans, poses) = poses_for_scans(log.scans, &trajectory);
    anyhow::ensure!(
        !scans.is_empty(),
        "no scan of '{}' has a pose in '{}' (poses are matched to scans by timestamp)",
        args.log.display(),
        tum.display()
    );
    let (map, report) = check_trajectory(&scans, &poses, cfg, map_resolution)
        .with_context(|| format!("checking '{}' on '{}'", tum.display(), args.log.display()))?;
    out.write_map_overlaid(&map.to_image(10), &poses, &report.stretch_ranges(), &[])?;
    out.write_json("check.json", &report)?;
    if !args.quiet && scans.len() < total {
        eprintln!(
            "{} of {total} scans have a pose in '{}'; the others are not checked",
            scans.len(),
            tum.display()
        );
    }
    eprintln!("{report}");
    Ok(())
}
