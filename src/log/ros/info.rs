//! What a bag holds, for `gridslam info`: topics with types, counts and time spans, the
//! frames of its transforms and of its scans and odometry.

use super::contents::{collect, TopicSummary};
use super::error::RosError;
use super::source::BagFormat;
use super::tf::frame_name;
use crate::log::stats::LogStats;
use std::collections::BTreeSet;
use std::fmt;
use std::path::Path;

/// A bag's table of contents. `Display` prints it for people.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BagInfo {
    /// The bag, as given.
    pub file: String,
    /// Its storage format.
    pub format: BagFormat,
    /// Every topic.
    pub topics: Vec<TopicSummary>,
    /// Transforms as `parent -> child (/tf, N)` / `(/tf_static)`.
    pub transforms: Vec<String>,
    /// Frames of the LaserScans (`header.frame_id`) and Odometry (`frame -> child`) messages.
    pub message_frames: Vec<String>,
}

/// Reads the bag at `path` once and lists what it holds. A message that does not decode is
/// an error (as when mapping), unless `skip_bad`.
pub fn bag_info(path: &Path, max_beams: usize, skip_bad: bool) -> Result<BagInfo, RosError> {
    let mut stats = LogStats::default();
    // The scans themselves are not needed: their frames are kept either way.
    let c = collect(path, None, max_beams, skip_bad, 0, &mut stats)?;
    let mut frames = BTreeSet::new();
    for (topic, (_, all)) in &c.scan_frames {
        for f in all {
            frames.insert(format!("{topic}: {}", frame_name(f)));
        }
    }
    for (topic, o) in &c.odometry {
        if let Some((f, child)) = &o.frames {
            frames.insert(format!(
                "{topic}: {} -> {}",
                frame_name(f),
                frame_name(child)
            ));
        }
    }
    Ok(BagInfo {
        file: path.display().to_string(),
        format: c.format,
        topics: c.topics.into_values().collect(),
        transforms: c.tf.edges(),
        message_frames: frames.into_iter().collect(),
    })
}

impl fmt::Display for BagInfo {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let first = self
            .topics
            .iter()
            .map(|t| t.first_s)
            .fold(f64::INFINITY, f64::min);
        let last = self
            .topics
            .iter()
            .map(|t| t.last_s)
            .fold(f64::NEG_INFINITY, f64::max);
        let span = if first.is_finite() { last - first } else { 0.0 };
        writeln!(
            f,
            "bag '{}': {}, {} topics, {span:.1} s",
            self.file,
            self.format.name(),
            self.topics.len()
        )?;
        for t in &self.topics {
            writeln!(
                f,
                "  {:<24} {:<28} {:>7} messages  {:.3} .. {:.3} s",
                t.topic, t.type_name, t.count, t.first_s, t.last_s
            )?;
        }
        let list = |v: &[String]| {
            if v.is_empty() {
                "none".to_string()
            } else {
                v.join(", ")
            }
        };
        writeln!(f, "  transforms: {}", list(&self.transforms))?;
        write!(f, "  message frames: {}", list(&self.message_frames))
    }
}
