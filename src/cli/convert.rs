//! `gridslam convert`: a log of any format to a CARMEN log, or to a ROS 2 MCAP bag.

use super::input::InputFlags;
use super::say;
use anyhow::{Context, Result};
use clap::Args;
use gridslam::export::write_atomically;
use gridslam::export::write_bytes_atomically;
use gridslam::log::ros::write_mcap;
use gridslam::log::CarmenWriter;
use std::path::PathBuf;

#[derive(Debug, Args)]
pub struct ConvertArgs {
    /// Log to read: CARMEN (plain, gzip, bzip2), ROS 1 bag, ROS 2 MCAP or SQLite bag.
    pub log: PathBuf,
    /// Output file: `.mcap` writes a ROS 2 MCAP bag (/scan, /odom, /tf, /tf_static), any other
    /// name a CARMEN log (ODOM + ROBOTLASER1 lines for bag scans).
    #[arg(short, long, value_name = "FILE")]
    pub output: PathBuf,
    /// Replace the output file if it exists.
    #[arg(long)]
    pub force: bool,
    #[command(flatten)]
    pub input: InputFlags,
}

pub fn run(args: &ConvertArgs) -> Result<()> {
    let out = &args.output;
    anyhow::ensure!(
        args.force || !out.exists(),
        "'{}' exists; use --force to replace it",
        out.display()
    );
    let loaded = args.input.load(&args.log)?;
    let to_mcap = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    if to_mcap {
        let bytes = write_mcap(&loaded.scans).context("converting to MCAP")?;
        write_bytes_atomically(out, &bytes)?;
    } else {
        write_atomically(out, |w| {
            let mut writer = CarmenWriter::new(w);
            writer.write_header()?;
            for scan in &loaded.scans {
                writer.write_scan(scan)?;
            }
            writer.flush()
        })?;
    }
    say(format!(
        "wrote {} scans from '{}' to '{}' ({})",
        loaded.scans.len(),
        args.log.display(),
        out.display(),
        if to_mcap { "ROS 2 MCAP" } else { "CARMEN" }
    ))
}
