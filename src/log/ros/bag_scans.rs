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

use super::contents::{collect, for_each_scan_message, BagContents, ScanMessage};
use super::error::RosError;
use super::messages::MessageKind;
use super::source::BagFormat;
use super::tf::frame_name;
use crate::geometry::Pose2;
use crate::log::odometry::OdometrySeries;
use crate::log::record::{LaserGeometry, Scan, ScanSource};
use crate::log::stats::{LogStats, PrevScan};
use crate::log::ReaderOptions;
use std::path::{Path, PathBuf};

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

/// How one topic's LaserScans become scans, chosen by a first read of the bag: the topic,
/// the odometry series and the laser's mounting, and the options that decide which scans are
/// skipped. The same conversion serves the first read and every later one, so each gives the
/// same scans.
#[derive(Debug, Clone)]
struct ScanConversion {
    file: String,
    topic: String,
    odometry: OdometrySeries,
    laser_pose: Pose2,
    max_odometry_gap_s: f64,
    skip_bad: bool,
    max_odometry_jump_m: f64,
}

/// What a conversion pass counts.
struct Tally {
    stats: LogStats,
    bag: BagStats,
    prev: Option<PrevScan>,
    scans: u64,
}

impl ScanConversion {
    /// The conversion the first read `contents` calls for, with the [`BagStats`] it starts.
    fn choose(
        contents: &BagContents,
        file: &str,
        opts: &ReaderOptions,
        bag: &BagOptions,
    ) -> Result<(ScanConversion, BagStats), RosError> {
        let topic = scan_topic(contents, bag, file)?;
        let (odometry, odometry_name) = odometry_source(contents, bag, file)?;
        let first_frame = contents.scan_frames.get(&topic).map(|(first, _)| first);
        let laser_frame = first_frame
            .map(|f| frame_name(f).to_string())
            .unwrap_or_default();
        let base = frame_name(&bag.base_frame);
        let laser_pose = match bag.laser_pose {
            Some(p) => p,
            None if laser_frame == base || first_frame.is_none() => Pose2::IDENTITY,
            None => contents.tf.static_pose(base, &laser_frame).ok_or_else(|| {
                RosError::NoLaserMount {
                    file: file.to_string(),
                    base: base.to_string(),
                    laser: laser_frame.clone(),
                    found: contents.tf.edges_text(),
                }
            })?,
        };
        let bag_stats = BagStats {
            format: contents.format,
            scan_topic: topic.clone(),
            odometry: odometry_name,
            laser_frame,
            laser_pose,
            scans_without_odometry: 0,
            readings_below_range_min: 0,
        };
        let conversion = ScanConversion {
            file: file.to_string(),
            topic,
            odometry,
            laser_pose,
            max_odometry_gap_s: bag.max_odometry_gap_s,
            skip_bad: opts.skip_bad_lines,
            max_odometry_jump_m: opts.max_odometry_jump_m,
        };
        Ok((conversion, bag_stats))
    }

    /// The scan of message `m`, or `None` when it is skipped (counted in `tally`).
    fn scan(&self, m: &ScanMessage, tally: &mut Tally) -> Result<Option<Scan>, RosError> {
        let (file, topic) = (&self.file, &self.topic);
        let geometry = match geometry(m) {
            Ok(g) => g,
            Err(problem) => {
                let err = RosError::BadScan {
                    file: file.clone(),
                    topic: topic.clone(),
                    index: m.index,
                    problem,
                };
                if self.skip_bad {
                    tally.stats.bad_lines += 1;
                    tally.stats.warn(format!("skipped: {err}"));
                    return Ok(None);
                }
                return Err(err);
            }
        };
        let stamp_s = m.msg.header.stamp_s();
        let Some(pose) = self.odometry.at(stamp_s, self.max_odometry_gap_s) else {
            tally.bag.scans_without_odometry += 1;
            tally.stats.warn(format!(
                "'{file}' topic {topic} message {}: no odometry within {} s of its stamp {stamp_s}; skipped",
                m.index, self.max_odometry_gap_s
            ));
            return Ok(None);
        };
        let range_min = widen(m.msg.range_min);
        let ranges = m
            .msg
            .ranges
            .iter()
            .map(|&r| {
                let r = widen(r);
                if r < range_min {
                    tally.bag.readings_below_range_min += 1;
                    f64::NAN
                } else {
                    r
                }
            })
            .collect();
        let scan = Scan {
            ranges,
            geometry,
            laser_offset: self.laser_pose,
            odometry: pose,
            timestamp_s: stamp_s,
            logger_timestamp_s: m.log_time_ns as f64 * 1e-9,
            host: BAG_HOST.to_string(),
            source: ScanSource::LaserScan,
            line: m.index,
        };
        let prev = tally.prev;
        tally.prev =
            Some(
                tally
                    .stats
                    .note_scan(&scan, prev, self.max_odometry_jump_m, file, "message"),
            );
        tally.scans += 1;
        Ok(Some(scan))
    }

    /// The stats of a pass that gave `tally`; no scan at all is [`RosError::NoScans`].
    fn finish(&self, tally: Tally) -> Result<LogStats, RosError> {
        if tally.scans == 0 {
            return Err(RosError::NoScans {
                file: self.file.clone(),
                topic: self.topic.clone(),
                without_odometry: tally.bag.scans_without_odometry,
            });
        }
        let mut stats = tally.stats;
        stats.bag = Some(tally.bag);
        Ok(stats)
    }
}

/// A bag whose scans are read again for each pass, with what its first read chose (topic,
/// odometry, mounting): each pass gives the scans of that read, in the same order.
#[derive(Debug, Clone)]
pub struct BagScans {
    path: PathBuf,
    max_beams: usize,
    conversion: ScanConversion,
    bag_stats: BagStats,
}

impl BagScans {
    /// The bag.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The LaserScan topic read.
    pub fn scan_topic(&self) -> &str {
        &self.conversion.topic
    }

    /// Reads the bag again and calls `visit` with each scan, in bag order, skipping the
    /// messages the first read skipped; returns how many messages the topic holds.
    pub fn for_each_scan<E: From<RosError>>(
        &self,
        visit: &mut dyn FnMut(Scan) -> Result<(), E>,
    ) -> Result<u64, E> {
        // The first read counted and warned; a later one only converts.
        let mut scratch = Tally {
            stats: LogStats::default(),
            bag: self.bag_stats.clone(),
            prev: None,
            scans: 0,
        };
        self.each_scan(&mut scratch, visit)
    }

    fn each_scan<E: From<RosError>>(
        &self,
        tally: &mut Tally,
        visit: &mut dyn FnMut(Scan) -> Result<(), E>,
    ) -> Result<u64, E> {
        let c = &self.conversion;
        for_each_scan_message(
            &self.path,
            &c.topic,
            self.max_beams,
            c.skip_bad,
            &mut |m: ScanMessage| match c.scan(&m, tally)? {
                Some(scan) => visit(scan),
                None => Ok(()),
            },
        )
    }
}

/// A bag's scans after its first read: in memory, or to be read again for each pass.
#[derive(Debug)]
pub enum LoadedBag {
    /// Every scan, ranges included.
    Memory(Vec<Scan>),
    /// The scans took more than the budget: read again for each pass.
    File(Box<BagScans>),
}

/// Reads the scans of the bag at `path` (a file or a ROS 2 bag directory), with odometry and
/// mounting, and what was seen. `opts.max_beams` and `opts.skip_bad_lines` apply to messages.
pub fn read_bag(
    path: &Path,
    opts: &ReaderOptions,
    bag: &BagOptions,
) -> Result<(Vec<Scan>, LogStats), RosError> {
    match load_bag(path, opts, bag, u64::MAX, &mut |_| {})? {
        (LoadedBag::Memory(scans), stats) => Ok((scans, stats)),
        (LoadedBag::File(_), _) => unreachable!("no budget is exceeded"),
    }
}

/// As [`read_bag`], but scans that would take more than `memory_bytes` are not kept: the bag
/// is then read a second time to convert and count them, and comes back as [`BagScans`] to
/// be read again for each later pass. Either way `seen` gets each scan once, in order, and
/// the stats are the same.
pub fn load_bag(
    path: &Path,
    opts: &ReaderOptions,
    bag: &BagOptions,
    memory_bytes: u64,
    seen: &mut dyn FnMut(&Scan),
) -> Result<(LoadedBag, LogStats), RosError> {
    let file = path.display().to_string();
    let mut stats = LogStats {
        file: file.clone(),
        ..LogStats::default()
    };
    let mut contents = collect(
        path,
        bag.scan_topic.as_deref(),
        opts.max_beams,
        opts.skip_bad_lines,
        memory_bytes,
        &mut stats,
    )?;
    let (conversion, bag_stats) = ScanConversion::choose(&contents, &file, opts, bag)?;
    let mut tally = Tally {
        stats,
        bag: bag_stats.clone(),
        prev: None,
        scans: 0,
    };
    if contents.scans_dropped {
        drop(contents);
        let source = BagScans {
            path: path.to_path_buf(),
            max_beams: opts.max_beams,
            conversion,
            bag_stats,
        };
        source.each_scan(&mut tally, &mut |scan| -> Result<(), RosError> {
            seen(&scan);
            Ok(())
        })?;
        let stats = source.conversion.finish(tally)?;
        return Ok((LoadedBag::File(Box::new(source)), stats));
    }
    let messages = contents.scans.remove(&conversion.topic).unwrap_or_default();
    drop(contents);
    let mut scans = Vec::with_capacity(messages.len());
    for m in &messages {
        if let Some(scan) = conversion.scan(m, &mut tally)? {
            seen(&scan);
            scans.push(scan);
        }
    }
    let stats = conversion.finish(tally)?;
    Ok((LoadedBag::Memory(scans), stats))
}
