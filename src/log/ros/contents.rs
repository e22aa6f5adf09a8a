//! One pass over a bag: what topics it has, and the decoded laser scans, odometry and
//! transforms that mapping needs. Messages that do not decode are errors naming file, topic
//! and index, or, when skipping bad messages, counted and warned about.
//!
//! The scans are kept while they would take at most a budget as [`Scan`]s; beyond it they
//! are dropped and only their frames kept, and [`for_each_scan_message`] reads one topic's
//! scans again, numbered as the first pass numbered them.

use super::error::RosError;
use super::messages::{
    decode_laser_scan, decode_odometry, decode_tf_message, normalized_type, LaserScanMsg,
    MessageKind,
};
use super::source::{for_each_message, BagFormat, BagMessage};
use super::tf::TfTree;
use super::wire::WireError;
use super::BAG_HOST;
use crate::log::odometry::OdomSample;
use crate::log::record::Scan;
use crate::log::stats::LogStats;
use std::collections::{BTreeMap, BTreeSet};
use std::path::Path;

/// One topic of a bag.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct TopicSummary {
    /// The topic.
    pub topic: String,
    /// Its type, as `pkg/Name`.
    pub type_name: String,
    /// Messages on it.
    pub count: u64,
    /// Log time of its first message, s.
    pub first_s: f64,
    /// Log time of its last message, s.
    pub last_s: f64,
}

/// A laser scan message with where it was in the bag.
#[derive(Debug, Clone)]
pub(crate) struct ScanMessage {
    /// 1-based index on its topic.
    pub index: u64,
    /// Log time, ns.
    pub log_time_ns: u64,
    /// The message.
    pub msg: LaserScanMsg,
}

/// An odometry topic's samples and frames.
#[derive(Debug, Clone, Default)]
pub(crate) struct OdometryTopic {
    /// Pose samples at their header stamps.
    pub samples: Vec<OdomSample>,
    /// `header.frame_id -> child_frame_id` of its first message.
    pub frames: Option<(String, String)>,
}

/// What one pass over a bag found.
#[derive(Debug, Clone)]
pub(crate) struct BagContents {
    /// The storage format.
    pub format: BagFormat,
    /// Topics by name.
    pub topics: BTreeMap<String, TopicSummary>,
    /// LaserScan messages by topic (only the wanted topic when one was named); empty when
    /// they were dropped (`scans_dropped`).
    pub scans: BTreeMap<String, Vec<ScanMessage>>,
    /// True when the scans would have taken more than the budget and were not kept.
    pub scans_dropped: bool,
    /// The `header.frame_id` of each LaserScan topic's first decoded message, and every
    /// frame its messages name (kept whether or not the scans are).
    pub scan_frames: BTreeMap<String, (String, BTreeSet<String>)>,
    /// Odometry messages by topic.
    pub odometry: BTreeMap<String, OdometryTopic>,
    /// `/tf` and `/tf_static`.
    pub tf: TfTree,
}

impl BagContents {
    /// The topics of `kind`, comma separated (`none` if there are none).
    pub fn topics_of(&self, kind: MessageKind) -> String {
        let list: Vec<&str> = self
            .topics
            .values()
            .filter(|t| MessageKind::of(&t.type_name) == kind)
            .map(|t| t.topic.as_str())
            .collect();
        if list.is_empty() {
            "none".into()
        } else {
            list.join(", ")
        }
    }
}

fn is_tf_topic(topic: &str) -> Option<bool> {
    match topic.trim_start_matches('/') {
        "tf" => Some(false),
        "tf_static" => Some(true),
        _ => None,
    }
}

/// Bytes the scan of a LaserScan with `beams` ranges takes in memory (as the log module
/// counts a [`Scan`]).
fn scan_bytes(beams: usize) -> u64 {
    (beams * std::mem::size_of::<f64>() + BAG_HOST.len() + std::mem::size_of::<Scan>()) as u64
}

/// The error of a message that does not decode.
fn bad_message(file: &str, m: &BagMessage<'_>, index: u64, source: WireError) -> RosError {
    RosError::BadMessage {
        file: file.to_string(),
        topic: m.topic.to_string(),
        index,
        type_name: normalized_type(m.type_name),
        source,
    }
}

/// Reads the bag at `path` once. Only LaserScans of `scan_topic` are kept when it is given,
/// and only while their scans would take at most `scan_budget_bytes` (all of them or none).
/// Bad messages are errors unless `skip_bad`; then they are counted in `stats.bad_lines` and
/// warned about.
pub(crate) fn collect(
    path: &Path,
    scan_topic: Option<&str>,
    max_beams: usize,
    skip_bad: bool,
    scan_budget_bytes: u64,
    stats: &mut LogStats,
) -> Result<BagContents, RosError> {
    let file = path.display().to_string();
    let mut topics: BTreeMap<String, TopicSummary> = BTreeMap::new();
    let mut scans: BTreeMap<String, Vec<ScanMessage>> = BTreeMap::new();
    let mut scan_frames: BTreeMap<String, (String, BTreeSet<String>)> = BTreeMap::new();
    let mut scan_bytes_total = 0u64;
    let mut scans_dropped = false;
    let mut odometry: BTreeMap<String, OdometryTopic> = BTreeMap::new();
    let mut tf = TfTree::default();
    let mut visit = |m: BagMessage<'_>| -> Result<(), RosError> {
        let t_s = m.log_time_ns as f64 * 1e-9;
        let summary = topics
            .entry(m.topic.to_string())
            .or_insert_with(|| TopicSummary {
                topic: m.topic.to_string(),
                type_name: normalized_type(m.type_name),
                count: 0,
                first_s: t_s,
                last_s: t_s,
            });
        summary.count += 1;
        summary.first_s = summary.first_s.min(t_s);
        summary.last_s = summary.last_s.max(t_s);
        let index = summary.count;
        let result: Result<(), WireError> = match MessageKind::of(m.type_name) {
            MessageKind::LaserScan if scan_topic.is_none_or(|t| t == m.topic) => {
                decode_laser_scan(m.data, m.encoding, max_beams).map(|msg| {
                    let frame = &msg.header.frame_id;
                    match scan_frames.get_mut(m.topic) {
                        Some((_, all)) => {
                            if !all.contains(frame) {
                                all.insert(frame.clone());
                            }
                        }
                        None => {
                            let all = BTreeSet::from([frame.clone()]);
                            scan_frames.insert(m.topic.to_string(), (frame.clone(), all));
                        }
                    }
                    scan_bytes_total =
                        scan_bytes_total.saturating_add(scan_bytes(msg.ranges.len()));
                    if scan_bytes_total > scan_budget_bytes && !scans_dropped {
                        scans_dropped = true;
                        scans.clear();
                    }
                    if !scans_dropped {
                        scans
                            .entry(m.topic.to_string())
                            .or_default()
                            .push(ScanMessage {
                                index,
                                log_time_ns: m.log_time_ns,
                                msg,
                            })
                    }
                })
            }
            MessageKind::Odometry => decode_odometry(m.data, m.encoding).map(|o| {
                let topic = odometry.entry(m.topic.to_string()).or_default();
                topic
                    .frames
                    .get_or_insert_with(|| (o.header.frame_id.clone(), o.child_frame_id.clone()));
                topic.samples.push(OdomSample {
                    pose: o.pose,
                    time_s: o.header.stamp_s(),
                });
            }),
            MessageKind::TfMessage => match is_tf_topic(m.topic) {
                Some(is_static) => decode_tf_message(m.data, m.encoding).map(|ts| {
                    for t in ts {
                        tf.add(t, is_static);
                    }
                }),
                None => Ok(()),
            },
            _ => Ok(()),
        };
        match result {
            Ok(()) => Ok(()),
            Err(source) => {
                let err = bad_message(&file, &m, index, source);
                if skip_bad {
                    stats.bad_lines += 1;
                    stats.warn(format!("skipped: {err}"));
                    Ok(())
                } else {
                    Err(err)
                }
            }
        }
    };
    let format = for_each_message(path, &mut visit)?;
    Ok(BagContents {
        format,
        topics,
        scans,
        scans_dropped,
        scan_frames,
        odometry,
        tf,
    })
}

/// Reads the bag at `path` again and calls `visit` with each LaserScan of `topic`, numbered
/// on its topic as [`collect`] numbers them; returns how many messages the topic holds. A
/// message that does not decode is skipped when `skip_bad` (the first read counted it), else
/// an error.
pub(crate) fn for_each_scan_message<E: From<RosError>>(
    path: &Path,
    topic: &str,
    max_beams: usize,
    skip_bad: bool,
    visit: &mut dyn FnMut(ScanMessage) -> Result<(), E>,
) -> Result<u64, E> {
    let file = path.display().to_string();
    let mut index = 0u64;
    for_each_message(path, &mut |m: BagMessage<'_>| -> Result<(), E> {
        if m.topic != topic {
            return Ok(());
        }
        index += 1;
        if MessageKind::of(m.type_name) != MessageKind::LaserScan {
            return Ok(());
        }
        match decode_laser_scan(m.data, m.encoding, max_beams) {
            Ok(msg) => visit(ScanMessage {
                index,
                log_time_ns: m.log_time_ns,
                msg,
            }),
            Err(_) if skip_bad => Ok(()),
            Err(source) => Err(bad_message(&file, &m, index, source).into()),
        }
    })?;
    Ok(index)
}
