//! `gridslam render`: the map a given trajectory implies.

use super::input::InputFlags;
use anyhow::{Context, Result};
use clap::Args;
use gridslam::export::{poses_for_scans, read_tum};
use gridslam::filter::MapperConfig;
use gridslam::output::OutputDir;
use gridslam::render::{render_map, RenderConfig};
use std::path::PathBuf;

/// Render the map of a log with known poses (e.g. ground truth or another tool's result).
#[derive(Debug, Args)]
pub struct RenderArgs {
    /// CARMEN log.
    pub log: PathBuf,
    /// TUM trajectory: a pose per scan, matched to the scans by timestamp.
    #[arg(long, value_name = "TUM")]
    pub poses: PathBuf,
    /// Output directory.
    #[arg(short, long, value_name = "DIR")]
    pub output: PathBuf,
    /// Cell size of the map, metres.
    #[arg(long, default_value_t = 0.05, value_name = "M")]
    pub resolution: f64,
    /// Returns beyond this are cut and only clear, metres.
    #[arg(long, default_value_t = 80.0, value_name = "M")]
    pub max_usable_range: f64,
    /// Insert returns only this many cells apart round the arc at least, as `map
    /// --insert-beam-spacing` does (0: every return).
    #[arg(long, default_value_t = 0.0, value_name = "CELLS")]
    pub insert_beam_spacing: f64,
    /// Render every n-th beam only, n the largest that keeps those beams at most this far
    /// apart, degrees, as `map --min-beam-spacing` does (0: every beam).
    #[arg(long, default_value_t = 1.0, value_name = "DEG")]
    pub min_beam_spacing: f64,
    /// Overwrite gridslam's files in an existing output directory.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub input: InputFlags,
}

pub fn run(args: &RenderArgs) -> Result<()> {
    anyhow::ensure!(
        args.resolution.is_finite() && args.resolution > 0.0 && args.resolution <= 10.0,
        "--resolution is {}, must lie in (0, 10] metres",
        args.resolution
    );
    anyhow::ensure!(
        args.max_usable_range.is_finite() && args.max_usable_range > 0.0,
        "--max-usable-range is {}, must be a positive number of metres",
        args.max_usable_range
    );
    anyhow::ensure!(
        args.min_beam_spacing.is_finite() && (0.0..=90.0).contains(&args.min_beam_spacing),
        "--min-beam-spacing is {}, must lie in [0, 90] degrees",
        args.min_beam_spacing
    );
    let out = OutputDir::prepare(&args.output, args.force)?;
    let log = args.input.load(&args.log)?;
    let trajectory = read_tum(&args.poses)?;
    let total_scans = log.scans.len();
    let (mut scans, poses) = poses_for_scans(log.scans, &trajectory);
    gridslam::log::decimate_scans(&mut scans, args.min_beam_spacing.to_radians());
    anyhow::ensure!(
        !scans.is_empty(),
        "no scan of '{}' has a pose in '{}' (poses are matched to scans by timestamp)",
        args.log.display(),
        args.poses.display()
    );
    anyhow::ensure!(
        args.insert_beam_spacing.is_finite() && (0.0..=100.0).contains(&args.insert_beam_spacing),
        "--insert-beam-spacing is {}, must lie in [0, 100] cells",
        args.insert_beam_spacing
    );
    let base = MapperConfig::default();
    let cfg = RenderConfig {
        resolution_m: args.resolution,
        max_usable_range_m: args.max_usable_range,
        insert_beam_spacing_cells: args.insert_beam_spacing,
        sensor: base.sensor,
        limits: base.limits,
    };
    let grid = render_map(&scans, &poses, &cfg).context("rendering the map")?;
    out.write_map(&grid.to_image(10), &poses)?;
    eprintln!(
        "rendered {} scans ({} of the log had no pose) -> {}",
        scans.len(),
        total_scans - scans.len(),
        out.path().display()
    );
    Ok(())
}
