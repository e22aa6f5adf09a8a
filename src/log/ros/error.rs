//! Errors of bag reading: each names the file and, where there is one, the topic and the
//! 1-based index of the message on its topic.

use super::wire::WireError;
use std::io;
use thiserror::Error;

/// Why reading a bag failed.
#[derive(Debug, Error)]
pub enum RosError {
    /// The file could not be opened or read.
    #[error("cannot open '{file}': {source}")]
    Open {
        /// The file.
        file: String,
        /// What the operating system said.
        #[source]
        source: io::Error,
    },
    /// The file starts like no bag format gridslam reads.
    #[error("'{file}' is not a ROS 1 bag, an MCAP file or an SQLite bag (its first bytes say)")]
    NotABag {
        /// The file.
        file: String,
    },
    /// The container is truncated or corrupt (a record, a chunk that does not decompress).
    #[error("{format} '{file}' is truncated or corrupt: {detail}")]
    Corrupt {
        /// The file.
        file: String,
        /// The container format.
        format: &'static str,
        /// What and where.
        detail: String,
    },
    /// A ROS 2 bag directory's `metadata.yaml` cannot be used.
    #[error("'{file}': {detail}")]
    Metadata {
        /// The metadata file.
        file: String,
        /// What is wrong.
        detail: String,
    },
    /// SQLite could not read the bag.
    #[error("SQLite bag '{file}' cannot be read: {source}")]
    Sqlite {
        /// The file.
        file: String,
        /// What SQLite said.
        #[source]
        source: rusqlite::Error,
    },
    /// A message does not decode as its topic's type.
    #[error(
        "'{file}' topic {topic} message {index} does not decode as {type_name}: {source}; \
         skip such messages with --skip-bad-lines"
    )]
    BadMessage {
        /// The file.
        file: String,
        /// The topic.
        topic: String,
        /// 1-based index of the message on its topic.
        index: u64,
        /// The topic's type.
        type_name: String,
        /// What is wrong with the bytes.
        #[source]
        source: WireError,
    },
    /// A laser scan decodes but cannot be used (its geometry or stamp).
    #[error(
        "'{file}' topic {topic} message {index}: {problem}; skip such scans with --skip-bad-lines"
    )]
    BadScan {
        /// The file.
        file: String,
        /// The topic.
        topic: String,
        /// 1-based index of the message on its topic.
        index: u64,
        /// What is wrong.
        problem: String,
    },
    /// No topic of type `sensor_msgs/LaserScan`.
    #[error("'{file}' has no sensor_msgs/LaserScan topic; its topics: {topics}")]
    NoLaserTopic {
        /// The file.
        file: String,
        /// Every topic with its type.
        topics: String,
    },
    /// Several LaserScan topics and no `--scan-topic`.
    #[error("'{file}' has several sensor_msgs/LaserScan topics ({candidates}); choose one with --scan-topic")]
    AmbiguousLaserTopic {
        /// The file.
        file: String,
        /// The LaserScan topics.
        candidates: String,
    },
    /// A topic asked for is not in the bag.
    #[error(
        "'{file}' has no topic {topic} (given by {flag}); its {expected} topics: {candidates}"
    )]
    TopicNotFound {
        /// The file.
        file: String,
        /// The topic asked for.
        topic: String,
        /// The flag that asked for it.
        flag: &'static str,
        /// The type it must have.
        expected: &'static str,
        /// Topics of that type.
        candidates: String,
    },
    /// A topic asked for has another type.
    #[error("'{file}' topic {topic} is {found}, but {flag} needs {expected}")]
    WrongTopicType {
        /// The file.
        file: String,
        /// The topic.
        topic: String,
        /// The flag that named it.
        flag: &'static str,
        /// Its type.
        found: String,
        /// The type needed.
        expected: &'static str,
    },
    /// No odometry: neither the topic asked for nor the transform.
    #[error("'{file}': no odometry: {detail}")]
    NoOdometry {
        /// The file.
        file: String,
        /// What was looked for and what was found.
        detail: String,
    },
    /// The laser's mounting is not in `/tf_static`.
    #[error(
        "'{file}': no transform {base} -> {laser} (the laser's mounting) on /tf_static; \
         transforms found: {found}; give the mounting with --laser-pose x,y,yaw or the \
         robot frame with --base-frame"
    )]
    NoLaserMount {
        /// The file.
        file: String,
        /// Robot frame.
        base: String,
        /// Laser frame (the scans' `header.frame_id`).
        laser: String,
        /// The transforms in the bag.
        found: String,
    },
    /// The laser topic gave no usable scan.
    #[error(
        "'{file}' topic {topic}: no usable scan ({without_odometry} had no odometry within \
         the gap limit around their stamp; check the odometry source or raise \
         --max-odometry-gap)"
    )]
    NoScans {
        /// The file.
        file: String,
        /// The laser topic.
        topic: String,
        /// Scans skipped for want of odometry.
        without_odometry: u64,
    },
}
