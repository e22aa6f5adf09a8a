//! ROS bags as logs: ROS 1 `.bag` (v2.0), ROS 2 MCAP and ROS 2 SQLite bags, read into the same
//! [`crate::log::Scan`] stream as CARMEN logs, and CARMEN logs written as MCAP.
//!
//! Layout: `source` tells the format and streams raw messages from `bag1`, `mcap` or
//! `sqlite` (each reads the file as it goes: a chunk or a row at a time); `wire` and
//! `messages` decode LaserScan, Odometry and TFMessage from ROS 1 or CDR bytes; `contents`
//! makes one pass collecting them (the scans only within a memory budget), `tf` holds the
//! transforms, and `bag_scans` turns it all into scans, in memory or, beyond the budget, as
//! [`BagScans`] read again for each pass. `mcap_writer` writes the other way, with the serde
//! types of `cdr_types`.

mod bag1;
mod bag_scans;
pub mod cdr_types;
mod contents;
mod error;
mod info;
mod mcap;
mod mcap_writer;
mod messages;
#[cfg(test)]
mod reader_tests;
mod source;
mod sqlite;
mod tf;
mod wire;

pub use bag_scans::{load_bag, read_bag, BagOptions, BagScans, BagStats, LoadedBag, BAG_HOST};
pub use contents::TopicSummary;
pub use error::RosError;
pub use info::{bag_info, BagInfo};
pub use mcap_writer::{write_mcap, McapWriter, ODOM_TOPIC, SCAN_TOPIC};
pub use messages::{
    decode_laser_scan, decode_odometry, decode_tf_message, LaserScanMsg, MessageKind, StampedPose,
};
pub use source::{bag_format, BagFormat};
pub use wire::{Encoding, Header, WireError};
