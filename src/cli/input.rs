//! Reading a log for a subcommand, with the user's range and bad-line choices.

use anyhow::{Context, Result};
use clap::Args;
use gridslam::log::{
    detect_no_return_range, read_all, set_max_range, LogStats, NoReturnMarker, ReaderOptions, Scan,
};
use std::path::Path;

/// How to read the log.
#[derive(Debug, Args, Default, Clone)]
pub struct InputFlags {
    /// The laser's "no return" value, metres: readings at or above it never mark a hit.
    /// Default: a PARAM of the log, else the log's largest reading if it repeats often
    /// (Intel: 81.83, ACES: 50.00), else 81.83.
    #[arg(long, value_name = "M")]
    pub max_range: Option<f64>,
    /// Skip malformed lines (counted and reported) instead of stopping at the first one.
    #[arg(long)]
    pub skip_bad_lines: bool,
}

/// A log in memory.
pub struct LoadedLog {
    pub scans: Vec<Scan>,
    pub stats: LogStats,
    pub marker: Option<NoReturnMarker>,
}

impl InputFlags {
    pub fn load(&self, path: &Path) -> Result<LoadedLog> {
        if let Some(m) = self.max_range {
            anyhow::ensure!(
                m.is_finite() && m > 0.0,
                "--max-range is {m}, must be a positive number of metres"
            );
        }
        let opts = ReaderOptions {
            skip_bad_lines: self.skip_bad_lines,
            ..ReaderOptions::default()
        };
        let (mut scans, _params, stats) =
            read_all(path, &opts).with_context(|| format!("reading log '{}'", path.display()))?;
        let mut marker = None;
        if let Some(m) = self.max_range {
            set_max_range(&mut scans, m);
        } else if let Some(found) = detect_no_return_range(&scans) {
            if scans.iter().any(|s| found.range_m < s.geometry.max_range_m) {
                set_max_range(&mut scans, found.range_m);
                marker = Some(found);
            }
        }
        Ok(LoadedLog {
            scans,
            stats,
            marker,
        })
    }
}
