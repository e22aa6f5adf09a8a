//! `gridslam convert`: a log of any format to a CARMEN log, or to a ROS 2 MCAP bag.

use super::input::InputFlags;
use super::say;
use anyhow::{Context, Result};
use clap::Args;
use gridslam::export::{write_atomically, write_seekable_atomically};
use gridslam::filter::MapperConfig;
use gridslam::log::ros::McapWriter;
use gridslam::log::{CarmenWriter, LogError, Scan, Scans};
use std::io;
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
    /// A log whose scans take more than this is not held in memory but read again from the
    /// file as the output is written (same output), MiB (default 256, as for `map`; 0: always
    /// read again).
    #[arg(long, value_name = "MIB")]
    pub scan_memory: Option<f64>,
    #[command(flatten)]
    pub input: InputFlags,
}

/// Why a conversion stopped: reading the log, or writing the output.
enum ConvertError {
    Log(Box<LogError>),
    Write(io::Error),
}

impl From<LogError> for ConvertError {
    fn from(e: LogError) -> Self {
        ConvertError::Log(Box::new(e))
    }
}

/// Calls `write` with every scan of `scans`, in log order (one pass: a log beyond the scan
/// memory is read again from its file as it goes). An error reading the log is kept in
/// `log_error` and ends the write.
fn each_scan(
    scans: Scans<'_>,
    log_error: &mut Option<LogError>,
    write: &mut dyn FnMut(&Scan) -> io::Result<()>,
) -> io::Result<()> {
    let pass = scans.for_each_chunk(&mut |_, chunk: &[Scan]| -> Result<(), ConvertError> {
        chunk
            .iter()
            .try_for_each(&mut *write)
            .map_err(ConvertError::Write)
    });
    match pass {
        Ok(()) => Ok(()),
        Err(ConvertError::Write(e)) => Err(e),
        Err(ConvertError::Log(e)) => {
            *log_error = Some(*e);
            Err(io::Error::other("reading the log failed"))
        }
    }
}

pub fn run(args: &ConvertArgs) -> Result<()> {
    let out = &args.output;
    anyhow::ensure!(
        args.force || !out.exists(),
        "'{}' exists; use --force to replace it",
        out.display()
    );
    // Held in memory up to the budget, else read again from the file as the output is
    // written: a log larger than memory converts too.
    let mut budget = MapperConfig::default();
    if let Some(mib) = args.scan_memory {
        anyhow::ensure!(
            mib.is_finite() && (0.0..=1.0e7).contains(&mib),
            "--scan-memory is {mib}, must lie in [0, 10000000] MiB"
        );
        budget.scan_memory_mib = mib;
    }
    let loaded = args
        .input
        .load_within(&args.log, budget.scan_memory_bytes())?;
    let scans = Scans::from(&loaded.scans);
    let to_mcap = out
        .extension()
        .is_some_and(|e| e.eq_ignore_ascii_case("mcap"));
    let mut log_error = None;
    let written = if to_mcap {
        write_seekable_atomically(out, |w| {
            let mut mcap = McapWriter::new(w)?;
            each_scan(scans, &mut log_error, &mut |s| mcap.write_scan(s))?;
            mcap.finish().map(drop)
        })
    } else {
        write_atomically(out, |w| {
            let mut writer = CarmenWriter::new(w);
            writer.write_header()?;
            each_scan(scans, &mut log_error, &mut |s| writer.write_scan(s))?;
            writer.flush()
        })
    };
    if let Some(e) = log_error {
        return Err(anyhow::Error::new(e).context(format!(
            "reading log '{}' (nothing was written to '{}')",
            args.log.display(),
            out.display()
        )));
    }
    written.with_context(|| {
        format!(
            "converting to {}",
            if to_mcap { "MCAP" } else { "a CARMEN log" }
        )
    })?;
    say(format!(
        "wrote {} scans from '{}' to '{}' ({})",
        loaded.scans.len(),
        args.log.display(),
        out.display(),
        if to_mcap { "ROS 2 MCAP" } else { "CARMEN" }
    ))
}
