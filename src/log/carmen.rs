//! Streaming reader of CARMEN logs (`FLASER`, `RLASER`, `ROBOTLASER1`, `RAWLASER1..4` with
//! `ODOM`, `PARAM`), one line at a time, never the whole file in memory.
//!
//! Decisions where the format is silent:
//! - Old-format scans (`FLASER`/`RLASER`) take their beam geometry from
//!   [`LaserGeometry::for_old_format`], their maximum range from the last `PARAM
//!   robot_front_laser_max` / `laser_front_laser_max_range` (rear: `robot_rear_laser_max` /
//!   `laser_rear_laser_max_range`) read so far, else [`ReaderOptions::default_max_range_m`]
//!   (81.83 m, Intel's no-return value). Their laser offset comes from `PARAM
//!   robot_frontlaser_offset` (`x`, or `x y theta`), default zero; the rear laser's from
//!   `robot_rearlaser_offset`, `x` meaning `(x, 0, pi)`, default `(0, 0, pi)`. The laser pose
//!   written on the line is checked to be finite but not used.
//! - No-return readings (NaN, inf, negative, zero, at or above the maximum range) are kept in
//!   [`Scan::ranges`] as written and counted in [`LogStats::no_return_readings`];
//!   [`Scan::is_return`] is false for all of them.
//! - `RAWLASERn` scans get the odometry interpolated at their ipc time between the `ODOM` lines
//!   before and after them in file order; see [`CarmenReader`].
//! - After an error the iterator ends (returns `None`).

use super::carmen_parse::{parse_line, LaserParams, Message, Stamp};
use super::error::{LineProblem, LogError};
use super::input::{open_log, Compression};
use super::odometry::{odometry_at, OdomSample};
use super::record::{LaserGeometry, Param, Record, Scan, ScanSource};
use super::stats::{LogStats, PrevScan};
use crate::geometry::Pose2;
use std::collections::VecDeque;
use std::io::{BufRead, Read};
use std::path::Path;

pub use super::carmen_parse::DEFAULT_OLD_FORMAT_MAX_RANGE_M;

/// At most this many `RAWLASER` scans wait for the next `ODOM` line; beyond it the oldest is
/// given the last `ODOM` pose (as at end of file), so memory stays bounded.
const MAX_PENDING_RAW_SCANS: usize = 10_000;

/// How a log is read. `Default` gives the documented defaults.
#[derive(Debug, Clone, PartialEq)]
pub struct ReaderOptions {
    /// Longest line accepted, bytes (default 1 MiB); a longer one is an error, never an
    /// allocation.
    pub max_line_bytes: usize,
    /// Largest range or remission count accepted on a line (default 100 000); checked before
    /// anything is allocated for it.
    pub max_beams: usize,
    /// Skip malformed lines (counted in [`LogStats::bad_lines`], the first few kept as
    /// warnings) instead of failing (default false).
    pub skip_bad_lines: bool,
    /// Odometry moving more than this between consecutive scans is counted and warned about
    /// (default 10 m).
    pub max_odometry_jump_m: f64,
    /// Maximum range of old-format scans when no `PARAM` gives one (default 81.83 m).
    pub default_max_range_m: f64,
}

impl Default for ReaderOptions {
    fn default() -> Self {
        ReaderOptions {
            max_line_bytes: 1 << 20,
            max_beams: 100_000,
            skip_bad_lines: false,
            max_odometry_jump_m: 10.0,
            default_max_range_m: DEFAULT_OLD_FORMAT_MAX_RANGE_M,
        }
    }
}

/// A record ready to go, or a `RAWLASER` scan waiting for the `ODOM` after it.
enum Slot {
    Ready(Record),
    Raw {
        scan: Scan,
        before: Option<OdomSample>,
    },
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum State {
    Reading,
    AtEnd,
    Done,
}

/// Reads a CARMEN log as an iterator of [`Record`]s in file order.
///
/// `RAWLASERn` scans carry no pose: each waits until the next `ODOM` line arrives and gets the
/// odometry interpolated at its ipc time (linear in x, y, shortest arc in theta) when that
/// time lies between the two `ODOM`s around it, the nearer one's pose otherwise; at end of
/// file the last `ODOM`. Records after a waiting scan wait with it, so the order stays the
/// file's. A `RAWLASER` with no `ODOM` before or after it is a "scan without odometry" error.
pub struct CarmenReader<R> {
    reader: R,
    name: String,
    opts: ReaderOptions,
    compression: Compression,
    buf: Vec<u8>,
    line_no: u64,
    params: LaserParams,
    queue: VecDeque<Slot>,
    pending_raw: usize,
    last_odom: Option<OdomSample>,
    prev_scan: Option<PrevScan>,
    stats: LogStats,
    state: State,
}

impl<R: BufRead> CarmenReader<R> {
    /// A reader of `reader`, named `name` in errors and stats (usually the file's path).
    pub fn new(reader: R, name: impl Into<String>, opts: ReaderOptions) -> Self {
        let name = name.into();
        CarmenReader {
            reader,
            params: LaserParams::new(opts.default_max_range_m),
            opts,
            compression: Compression::Plain,
            buf: Vec::new(),
            line_no: 0,
            queue: VecDeque::new(),
            pending_raw: 0,
            last_odom: None,
            prev_scan: None,
            stats: LogStats {
                file: name.clone(),
                ..LogStats::default()
            },
            name,
            state: State::Reading,
        }
    }

    /// Records that the input is decompressed from `compression` (it changes the wording of
    /// read errors).
    pub(crate) fn with_compression(mut self, compression: Compression) -> Self {
        self.compression = compression;
        self
    }

    /// How the input is compressed (`Plain` unless opened by [`open_log`]).
    pub fn compression(&self) -> Compression {
        self.compression
    }

    /// The name used in errors.
    pub fn name(&self) -> &str {
        &self.name
    }

    /// What has been read so far (complete once the iterator has ended).
    pub fn stats(&self) -> &LogStats {
        &self.stats
    }

    /// The statistics, consuming the reader.
    pub fn into_stats(self) -> LogStats {
        self.stats
    }

    fn read_error(&self, source: std::io::Error) -> LogError {
        match self.compression {
            Compression::Plain => LogError::Io {
                file: self.name.clone(),
                line: self.line_no,
                source,
            },
            c => LogError::CorruptStream {
                file: self.name.clone(),
                format: c.name(),
                line: self.line_no,
                source,
            },
        }
    }

    fn bad_line(&self, line: u64, problem: LineProblem, truncated: bool) -> LogError {
        let file = self.name.clone();
        if truncated {
            LogError::TruncatedLine {
                file,
                line,
                problem,
            }
        } else {
            LogError::BadLine {
                file,
                line,
                problem,
            }
        }
    }

    /// Fails with `err`, or with `skip_bad_lines` counts it and goes on.
    fn reject(&mut self, err: LogError) -> Result<(), LogError> {
        if self.opts.skip_bad_lines {
            self.stats.bad_lines += 1;
            self.stats.warn(format!("skipped: {err}"));
            Ok(())
        } else {
            Err(err)
        }
    }

    /// Discards input up to and including the next newline.
    fn skip_rest_of_line(&mut self) -> Result<(), LogError> {
        loop {
            let (used, done) = match self.reader.fill_buf() {
                Ok([]) => return Ok(()),
                Ok(avail) => match avail.iter().position(|&b| b == b'\n') {
                    Some(pos) => (pos + 1, true),
                    None => (avail.len(), false),
                },
                Err(e) if e.kind() == std::io::ErrorKind::Interrupted => continue,
                Err(e) => return Err(self.read_error(e)),
            };
            self.reader.consume(used);
            if done {
                return Ok(());
            }
        }
    }

    /// Reads and handles one line; `Ok(false)` at end of input.
    fn step(&mut self) -> Result<bool, LogError> {
        self.buf.clear();
        let limit = (self.opts.max_line_bytes as u64).saturating_add(1); // + the newline
        let got = (&mut self.reader)
            .take(limit)
            .read_until(b'\n', &mut self.buf)
            .map_err(|e| self.read_error(e))?;
        if got == 0 {
            return Ok(false);
        }
        self.line_no += 1;
        self.stats.lines += 1;
        let line = self.line_no;
        let has_newline = self.buf.last() == Some(&b'\n');
        if !has_newline && got as u64 >= limit {
            self.skip_rest_of_line()?;
            let limit = self.opts.max_line_bytes;
            let err = self.bad_line(line, LineProblem::LineTooLong { limit }, false);
            self.reject(err)?;
            return Ok(true);
        }
        let buf = std::mem::take(&mut self.buf);
        let result = self.handle_line(&buf, line);
        self.buf = buf;
        if let Err(problem) = result {
            let err = self.bad_line(line, problem, !has_newline);
            self.reject(err)?;
        }
        Ok(true)
    }

    fn handle_line(&mut self, bytes: &[u8], line: u64) -> Result<(), LineProblem> {
        let text = std::str::from_utf8(bytes).map_err(|e| LineProblem::NotUtf8 {
            column: e.valid_up_to() + 1,
        })?;
        let trimmed = text.trim_start();
        if trimmed.trim_end().is_empty() {
            self.stats.empty_lines += 1;
            return Ok(());
        }
        if trimmed.starts_with('#') {
            self.stats.comments += 1;
            return Ok(());
        }
        let message = parse_line(trimmed, self.opts.max_beams)?;
        let counts = &mut self.stats.messages;
        match message {
            Message::OldLaser {
                rear,
                ranges,
                odometry,
                stamp,
            } => {
                let (source, offset, max_range_m) = if rear {
                    counts.rlaser += 1;
                    let p = &self.params;
                    (ScanSource::Rlaser, p.rear_offset, p.rear_max_range_m)
                } else {
                    counts.flaser += 1;
                    let p = &self.params;
                    (ScanSource::Flaser, p.front_offset, p.front_max_range_m)
                };
                let geometry = LaserGeometry::for_old_format(ranges.len(), max_range_m);
                let scan = make_scan(ranges, geometry, offset, odometry, stamp, source, line);
                self.queue.push_back(Slot::Ready(Record::Scan(scan)));
            }
            Message::RobotLaser {
                ranges,
                geometry,
                laser,
                robot,
                stamp,
            } => {
                counts.robotlaser1 += 1;
                let offset = robot.between(laser);
                let source = ScanSource::RobotLaser1;
                let scan = make_scan(ranges, geometry, offset, robot, stamp, source, line);
                self.queue.push_back(Slot::Ready(Record::Scan(scan)));
            }
            Message::RawLaser {
                number,
                ranges,
                geometry,
                stamp,
            } => {
                if let Some(c) = counts
                    .rawlaser
                    .get_mut(usize::from(number).saturating_sub(1))
                {
                    *c += 1;
                }
                let source = ScanSource::RawLaser(number);
                let mut scan = make_scan(
                    ranges,
                    geometry,
                    Pose2::IDENTITY,
                    Pose2::IDENTITY,
                    stamp,
                    source,
                    line,
                );
                match self.last_odom {
                    // At the time of the last ODOM: nothing later can change the answer.
                    Some(o) if o.time_s == scan.timestamp_s => {
                        scan.odometry = o.pose;
                        self.queue.push_back(Slot::Ready(Record::Scan(scan)));
                    }
                    before => {
                        self.queue.push_back(Slot::Raw { scan, before });
                        self.pending_raw += 1;
                    }
                }
            }
            Message::Odom { pose, stamp } => {
                counts.odom += 1;
                let sample = OdomSample {
                    pose,
                    time_s: stamp.ipc_s,
                };
                self.resolve_waiting(sample);
                self.last_odom = Some(sample);
            }
            Message::Param(param) => {
                counts.param += 1;
                self.params.apply(&param)?;
                self.queue.push_back(Slot::Ready(Record::Param(param)));
            }
            Message::Other(name) => self.stats.skip_message(name),
        }
        Ok(())
    }

    /// Gives every waiting `RAWLASER` scan its odometry, now that `after` has arrived.
    fn resolve_waiting(&mut self, after: OdomSample) {
        if self.pending_raw == 0 {
            return;
        }
        let mut nearest = 0;
        for slot in self.queue.iter_mut() {
            if let Slot::Raw { scan, before } = slot {
                let mut scan = std::mem::replace(scan, empty_scan());
                if let Some((pose, between)) = odometry_at(scan.timestamp_s, *before, Some(after)) {
                    scan.odometry = pose;
                    nearest += u64::from(!between);
                }
                *slot = Slot::Ready(Record::Scan(scan));
            }
        }
        self.stats.raw_scans_with_nearest_odometry += nearest;
        self.pending_raw = 0;
    }

    /// Gives the front waiting scan the odometry before it (at end of file, or when too many
    /// wait); a scan with none is "scan without odometry".
    fn resolve_front_without_after(&mut self) -> Result<(), LogError> {
        let Some(Slot::Raw { scan, before }) = self.queue.pop_front() else {
            return Ok(());
        };
        self.pending_raw = self.pending_raw.saturating_sub(1);
        let mut scan = scan;
        match odometry_at(scan.timestamp_s, before, None) {
            Some((pose, between)) => {
                scan.odometry = pose;
                self.stats.raw_scans_with_nearest_odometry += u64::from(!between);
                self.queue.push_front(Slot::Ready(Record::Scan(scan)));
                Ok(())
            }
            None => {
                let message = match scan.source {
                    ScanSource::RawLaser(n) => format!("RAWLASER{n}"),
                    _ => "RAWLASER".to_string(),
                };
                let err = self.bad_line(
                    scan.line,
                    LineProblem::ScanWithoutOdometry { message },
                    false,
                );
                self.reject(err)
            }
        }
    }

    /// Counts a scan on its way out: readings, time order, odometry jumps.
    fn note_scan(&mut self, scan: &Scan) {
        let prev = self.prev_scan;
        let jump = self.opts.max_odometry_jump_m;
        self.prev_scan = Some(self.stats.note_scan(scan, prev, jump, &self.name, "line"));
    }
}

fn make_scan(
    ranges: Vec<f64>,
    geometry: LaserGeometry,
    laser_offset: Pose2,
    odometry: Pose2,
    stamp: Stamp<'_>,
    source: ScanSource,
    line: u64,
) -> Scan {
    Scan {
        ranges: ranges.into(),
        geometry,
        laser_offset,
        odometry,
        timestamp_s: stamp.ipc_s,
        logger_timestamp_s: stamp.logger_s,
        host: stamp.host.to_string(),
        source,
        line,
    }
}

fn empty_scan() -> Scan {
    Scan {
        ranges: Vec::new().into(),
        geometry: LaserGeometry::for_old_format(0, 0.0),
        laser_offset: Pose2::IDENTITY,
        odometry: Pose2::IDENTITY,
        timestamp_s: 0.0,
        logger_timestamp_s: 0.0,
        host: String::new(),
        source: ScanSource::Flaser,
        line: 0,
    }
}

impl<R: BufRead> Iterator for CarmenReader<R> {
    type Item = Result<Record, LogError>;

    fn next(&mut self) -> Option<Self::Item> {
        loop {
            if let Some(Slot::Ready(_)) = self.queue.front() {
                if let Some(Slot::Ready(record)) = self.queue.pop_front() {
                    if let Record::Scan(scan) = &record {
                        self.note_scan(scan);
                    }
                    return Some(Ok(record));
                }
            }
            let result = match self.state {
                State::Done => return None,
                State::AtEnd if self.queue.is_empty() => {
                    self.state = State::Done;
                    return None;
                }
                State::AtEnd => self.resolve_front_without_after(),
                State::Reading if self.pending_raw > MAX_PENDING_RAW_SCANS => {
                    self.resolve_front_without_after()
                }
                State::Reading => match self.step() {
                    Ok(true) => Ok(()),
                    Ok(false) => {
                        self.state = State::AtEnd;
                        Ok(())
                    }
                    Err(e) => Err(e),
                },
            };
            if let Err(e) = result {
                self.state = State::Done;
                self.queue.clear();
                return Some(Err(e));
            }
        }
    }
}

/// Reads a whole log file (plain, gzip or bzip2): its scans, its parameters and what was seen.
/// A log without any scan is [`LogError::NoScans`].
pub fn read_all(
    path: &Path,
    opts: &ReaderOptions,
) -> Result<(Vec<Scan>, Vec<Param>, LogStats), LogError> {
    let mut reader = open_log(path, opts)?;
    let mut scans = Vec::new();
    let mut params = Vec::new();
    for record in reader.by_ref() {
        match record? {
            Record::Scan(s) => scans.push(s),
            Record::Param(p) => params.push(p),
        }
    }
    if scans.is_empty() {
        return Err(LogError::NoScans {
            file: reader.name().to_string(),
        });
    }
    Ok((scans, params, reader.into_stats()))
}

#[cfg(test)]
#[path = "carmen_tests.rs"]
mod tests;
