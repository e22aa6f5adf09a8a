//! `gridslam info`: what a log holds; for a bag, its topics, types, counts, time span and
//! frames first, then what mapping it would read.

use super::input::InputFlags;
use super::say;
use anyhow::{Context, Result};
use gridslam::filter::MapperConfig;
use gridslam::log::ros::{bag_format, bag_info};
use gridslam::log::ReaderOptions;
use std::path::Path;

pub fn run(log: &Path, input: &InputFlags) -> Result<()> {
    let is_bag = bag_format(log)
        .with_context(|| format!("reading log '{}'", log.display()))?
        .is_some();
    if is_bag {
        let max_beams = ReaderOptions::default().max_beams;
        let info = bag_info(log, max_beams, input.skip_bad_lines)
            .with_context(|| format!("reading bag '{}'", log.display()))?;
        say(&info)?;
    }
    // Only the stats are shown: a log beyond the mapping default is not held in memory.
    match input.load_within(log, MapperConfig::default().scan_memory_bytes()) {
        Ok(loaded) => {
            say(&loaded.stats)?;
            if let Some(m) = loaded.marker {
                say(format!(
                    "no-return marker: {} m ({} readings, {:.2} %)",
                    m.range_m,
                    m.readings,
                    100.0 * m.share
                ))?;
            }
            Ok(())
        }
        Err(e) if is_bag => say(format!(
            "not mappable as read with these flags: {}",
            super::describe(&e)
        )),
        Err(e) => Err(e),
    }
}
