//! From a bag's messages to the one [`Scan`] stream: the laser topic, odometry at each scan's
//! `header.stamp` (from an Odometry topic or the `/tf` edge `odom -> base_link`, through the
//! shared interpolation of `log::odometry`), the laser's mounting (from `/tf_static` or given)
//! and the LaserScan's beam geometry.
//!
//! Decisions where ROS is silent or gridslam differs:
//! - Scans are delivered in bag order (the order they were written in: chunk by chunk, and in
//!   a chunk or an SQLite table in insertion order), as CARMEN scans stay in file order, even
//!   where clocks jump back (Intel's do 631 times); each keeps its own `header.stamp` as
//!   `timestamp_s` and its log time as `logger_timestamp_s`.
//! - Ranges are `float32`; each becomes the `f64` of its shortest decimal form (`2.34f32`
//!   becomes `2.34`, not `2.3399999141693115`), so a log converted to a bag maps exactly as
//!   the log does.
//! - Readings below `range_min` become NaN; NaN, inf and readings at or above `range_max` are
//!   no returns (never a hit, and they do not clear either, as CARMEN no-returns).
//! - A scan without odometry samples around its stamp at most `max_odometry_gap_s` apart is
//!   skipped and counted (`scans_without_odometry`), never extrapolated.

use super::contents::{collect, BagContents, ScanMessage};
use super::error::RosError;
use super::messages::MessageKind;
use super::source::BagFormat;
use super::tf::frame_name;
use crate::geometry::Pose2;
use crate::log::odometry::OdometrySeries;
use crate::log::record::{LaserGeometry, Scan, ScanSource};
use crate::log::stats::{LogStats, PrevScan};
use crate::log::ReaderOptions;
use std::path::Path;

/// The host name of scans from bags (CARMEN lines need one).
pub const BAG_HOST: &str = "ros";

/// How a bag becomes scans. `Default` gives the documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct BagOptions {
    /// The LaserScan topic (default: the bag's only one).
    pub scan_topic: Option<String>,
    /// A nav_msgs/Odometry topic to take odometry from (default: `/tf`).
    pub odom_topic: Option<String>,
    /// Odometry frame of the `/tf` edge (default `odom`).
    pub odom_frame: String,
    /// Robot frame (default `base_link`).
    pub base_frame: String,
    /// The laser's pose on the robot, overriding `/tf_static` (default: from `/tf_static`).
    pub laser_pose: Option<Pose2>,
    /// Longest gap between two odometry samples a scan may be interpolated in, s (default 0.5).
    pub max_odometry_gap_s: f64,
}

impl Default for BagOptions {
    fn default() -> Self {
        BagOptions {
            scan_topic: None,
            odom_topic: None,
            odom_frame: "odom".into(),
            base_frame: "base_link".into(),
            laser_pose: None,
            max_odometry_gap_s: 0.5,
        }
    }
}

/// What a bag read found, beyond [`LogStats`]'s counts.
#[derive(Debug, Clone, PartialEq, serde::Serialize)]
pub struct BagStats {
    /// The storage format.
    pub format: BagFormat,
    /// The LaserScan topic read.
    pub scan_topic: String,
    /// Where odometry came from: a topic, or `/tf odom -> base_link`.
    pub odometry: String,
    /// The scans' laser frame.
    pub laser_frame: String,
    /// The laser's pose on the robot used.
    pub laser_pose: Pose2,
    /// Scans skipped because no odometry was within the gap limit around their stamp.
    pub scans_without_odometry: u64,
    /// Readings below `range_min`, made no returns.
    pub readings_below_range_min: u64,
}

/// `v` as the `f64` of its shortest decimal form.
fn widen(v: f32) -> f64 {
    if v.is_finite() {
        ryu::Buffer::new()
            .format_finite(v)
            .parse()
            .unwrap_or(f64::from(v))
    } else {
        f64::from(v)
    }
}

/// The angle `v` as the `f64` that is a whole number of millidegrees when one rounds to `v`
/// (so `-pi/2` and `1°` stored as `float32` come back as `(-90f64).to_radians()` and
/// `1f64.to_radians()`, as CARMEN's geometry computes them), else as [`widen`] gives it.
fn widen_angle(v: f32) -> f64 {
    let millideg = (f64::from(v).to_degrees() * 1000.0).round();
    let snapped = (millideg / 1000.0).to_radians();
    if snapped as f32 == v {
        snapped
    } else {
        widen(v)
    }
}

/// The beam geometry of a LaserScan, or why it has none.
fn geometry(m: &ScanMessage) -> Result<LaserGeometry, String> {
    let s = &m.msg;
    let n = s.ranges.len();
    let inc = widen_angle(s.angle_increment);
    let start = widen_angle(s.angle_min);
    let max = widen(s.range_max);
    if n == 0 {
        return Err("the scan has no ranges".into());
    }
    if !(start.is_finite() && inc.is_finite() && inc != 0.0) {
        return Err(format!(
            "angle_min {start} / angle_increment {inc} must be finite, the increment non-zero"
        ));
    }
    let fov = inc.abs() * (n - 1) as f64;
    if fov > std::f64::consts::TAU + 1e-3 {
        return Err(format!(
            "{n} beams {inc} rad apart span {fov:.3} rad, more than a full turn"
        ));
    }
    if !(max.is_finite() && max > 0.0) {
        return Err(format!(
            "range_max is {max}, must be a positive number of metres"
        ));
    }
    if !m.msg.header.stamp_s().is_finite() {
        return Err("header.stamp is not a finite time".into());
    }
    Ok(LaserGeometry {
        start_angle_rad: start,
        angle_increment_rad: inc,
        max_range_m: max,
    })
}

/// Checks that `topic`, named by `flag`, is in the bag with messages of `kind`.
fn check_topic(
    c: &BagContents,
    topic: &str,
    flag: &'static str,
    kind: MessageKind,
    file: &str,
) -> Result<(), RosError> {
    let expected = match kind {
        MessageKind::LaserScan => "sensor_msgs/LaserScan",
        MessageKind::Odometry => "nav_msgs/Odometry",
        MessageKind::TfMessage => "tf2_msgs/TFMessage",
        MessageKind::Other => "a known type",
    };
    let Some(t) = c.topics.get(topic) else {
        return Err(RosError::TopicNotFound {
            file: file.into(),
            topic: topic.to_string(),
            flag,
            expected,
            candidates: c.topics_of(kind),
        });
    };
    if MessageKind::of(&t.type_name) != kind {
        return Err(RosError::WrongTopicType {
            file: file.into(),
            topic: topic.to_string(),
            flag,
            found: t.type_name.clone(),
            expected,
        });
    }
    Ok(())
}

fn odometry_source(
    c: &BagContents,
    opts: &BagOptions,
    file: &str,
) -> Result<(OdometrySeries, String), RosError> {
    if let Some(topic) = &opts.odom_topic {
        check_topic(c, topic, "--odom-topic", MessageKind::Odometry, file)?;
        let samples = c
            .odometry
            .get(topic)
            .map(|o| o.samples.clone())
            .unwrap_or_default();
        return Ok((OdometrySeries::new(samples), topic.clone()));
    }
    let (odom, base) = (frame_name(&opts.odom_frame), frame_name(&opts.base_frame));
    match c.tf.series(odom, base) {
        Some(s) => Ok((s, format!("/tf {odom} -> {base}"))),
        None => Err(RosError::NoOdometry {
            file: file.into(),
            detail: format!(
                "no transform {odom} -> {base} on /tf (transforms found: {}); name the frames \
                 with --odom-frame/--base-frame, or take nav_msgs/Odometry with --odom-topic \
                 (such topics: {})",
                c.tf.edges_text(),
                c.topics_of(MessageKind::Odometry)
            ),
        }),
    }
}

fn scan_topic(c: &BagContents, opts: &BagOptions, file: &str) -> Result<String, RosError> {
    if let Some(topic) = &opts.scan_topic {
        check_topic(c, topic, "--scan-topic", MessageKind::LaserScan, file)?;
        return Ok(topic.clone());
    }
    let candidates: Vec<&String> = c
        .topics
        .values()
        .filter(|t| MessageKind::of(&t.type_name) == MessageKind::LaserScan)
        .map(|t| &t.topic)
        .collect();
    match candidates.as_slice() {
        [one] => Ok((*one).clone()),
        [] => {
            let all: Vec<String> = c
                .topics
                .values()
                .map(|t| format!("{} ({})", t.topic, t.type_name))
                .collect();
            Err(RosError::NoLaserTopic {
                file: file.into(),
                topics: if all.is_empty() {
                    "none".into()
                } else {
                    all.join(", ")
                },
            })
        }
        _ => Err(RosError::AmbiguousLaserTopic {
            file: file.into(),
            candidates: c.topics_of(MessageKind::LaserScan),
        }),
    }
}

/// Reads the scans of the bag at `path` (a file or a ROS 2 bag directory), with odometry and
/// mounting, and what was seen. `opts.max_beams` and `opts.skip_bad_lines` apply to messages.
pub fn read_bag(
    path: &Path,
    opts: &ReaderOptions,
    bag: &BagOptions,
) -> Result<(Vec<Scan>, LogStats), RosError> {
    let file = path.display().to_string();
    let mut stats = LogStats {
        file: file.clone(),
        ..LogStats::default()
    };
    let contents = collect(
        path,
        bag.scan_topic.as_deref(),
        opts.max_beams,
        opts.skip_bad_lines,
        &mut stats,
    )?;
    let topic = scan_topic(&contents, bag, &file)?;
    let (odometry, odometry_name) = odometry_source(&contents, bag, &file)?;
    let messages: Vec<&ScanMessage> = contents.scans.get(&topic).into_iter().flatten().collect();
    let laser_frame = messages
        .first()
        .map(|m| frame_name(&m.msg.header.frame_id).to_string())
        .unwrap_or_default();
    let base = frame_name(&bag.base_frame);
    let laser_pose =
        match bag.laser_pose {
            Some(p) => p,
            None if laser_frame == base || messages.is_empty() => Pose2::IDENTITY,
            None => contents.tf.static_pose(base, &laser_frame).ok_or_else(|| {
                RosError::NoLaserMount {
                    file: file.clone(),
                    base: base.to_string(),
                    laser: laser_frame.clone(),
                    found: contents.tf.edges_text(),
                }
            })?,
        };
    let mut bag_stats = BagStats {
        format: contents.format,
        scan_topic: topic.clone(),
        odometry: odometry_name,
        laser_frame,
        laser_pose,
        scans_without_odometry: 0,
        readings_below_range_min: 0,
    };
    let mut scans = Vec::with_capacity(messages.len());
    let mut prev: Option<PrevScan> = None;
    for m in messages {
        let geometry = match geometry(m) {
            Ok(g) => g,
            Err(problem) => {
                let err = RosError::BadScan {
                    file: file.clone(),
                    topic: topic.clone(),
                    index: m.index,
                    problem,
                };
                if opts.skip_bad_lines {
                    stats.bad_lines += 1;
                    stats.warn(format!("skipped: {err}"));
                    continue;
                }
                return Err(err);
            }
        };
        let stamp_s = m.msg.header.stamp_s();
        let Some(pose) = odometry.at(stamp_s, bag.max_odometry_gap_s) else {
            bag_stats.scans_without_odometry += 1;
            stats.warn(format!(
                "'{file}' topic {topic} message {}: no odometry within {} s of its stamp {stamp_s}; skipped",
                m.index, bag.max_odometry_gap_s
            ));
            continue;
        };
        let range_min = widen(m.msg.range_min);
        let ranges = m
            .msg
            .ranges
            .iter()
            .map(|&r| {
                let r = widen(r);
                if r < range_min {
                    bag_stats.readings_below_range_min += 1;
                    f64::NAN
                } else {
                    r
                }
            })
            .collect();
        let scan = Scan {
            ranges,
            geometry,
            laser_offset: laser_pose,
            odometry: pose,
            timestamp_s: stamp_s,
            logger_timestamp_s: m.log_time_ns as f64 * 1e-9,
            host: BAG_HOST.to_string(),
            source: ScanSource::LaserScan,
            line: m.index,
        };
        prev = Some(stats.note_scan(&scan, prev, opts.max_odometry_jump_m, &file, "message"));
        scans.push(scan);
    }
    if scans.is_empty() {
        return Err(RosError::NoScans {
            file,
            topic,
            without_odometry: bag_stats.scans_without_odometry,
        });
    }
    stats.bag = Some(bag_stats);
    Ok((scans, stats))
}
