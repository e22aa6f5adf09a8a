//! A log's scans for a mapping run, held in memory or read again from the file for each
//! pass, so that a log larger than memory can be mapped: memory is then bounded by the
//! maps and a few bytes per scan, not by the ranges.
//!
//! [`load_scans`] reads the log once: it keeps the scans while their ranges stay within a
//! budget, and otherwise only a [`ScanStamp`] per scan (odometry, timestamp, line). Each
//! later pass over a [`LogFile`] re-reads the file with the same options and checks every
//! scan against its stamp, so a file that changed between passes is an error naming the
//! file and line, never a different map.
//!
//! A CARMEN log is read once to find out; a bag beyond the budget is read twice before the
//! first pass (once for its topics, odometry and transforms, keeping no scan; once to
//! convert and count the scans with what the first read chose: [`BagScans`]), and each
//! later pass converts them the same way again.

use super::carmen::ReaderOptions;
use super::error::LogError;
use super::input::open_log;
use super::max_range::{NoReturnCounter, NoReturnMarker};
use super::record::{Record, Scan};
use super::ros::{bag_format, load_bag, BagOptions, BagScans, LoadedBag, RosError};
use super::stats::LogStats;
use crate::geometry::Pose2;
use std::path::{Path, PathBuf};

/// Scans handed to a pass at a time when re-reading a file: with 1,081 beams, 2,048 scans
/// hold 18 MB of ranges.
pub const PASS_CHUNK_SCANS: usize = 2048;

/// What a pass calls with each run of consecutive scans and the index of the first.
pub type ChunkVisitor<'v, E> = dyn FnMut(usize, &[Scan]) -> Result<(), E> + 'v;

/// What later stages need of a scan whose ranges are not kept.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ScanStamp {
    /// Odometry pose of the robot.
    pub odometry: Pose2,
    /// ipc timestamp, s.
    pub timestamp_s: f64,
    /// Line (or message index) in the log.
    pub line: u64,
}

impl ScanStamp {
    /// The stamp of `scan`.
    pub fn of(scan: &Scan) -> ScanStamp {
        ScanStamp {
            odometry: scan.odometry,
            timestamp_s: scan.timestamp_s,
            line: scan.line,
        }
    }

    /// Bit for bit the same as `other` (a re-read must give the same numbers).
    fn same_as(&self, other: &ScanStamp) -> bool {
        let bits = |s: &ScanStamp| {
            [
                s.odometry.x.to_bits(),
                s.odometry.y.to_bits(),
                s.odometry.theta.to_bits(),
                s.timestamp_s.to_bits(),
                s.line,
            ]
        };
        bits(self) == bits(other)
    }
}

/// What a [`LogFile`] reads its scans with.
#[derive(Debug, Clone)]
enum Source {
    /// A CARMEN log, with the reader options of its first read.
    Carmen(ReaderOptions),
    /// A bag, with what its first read chose.
    Bag(Box<BagScans>),
}

/// A log file (CARMEN or bag) read again for every pass, with the stamps of its first read.
#[derive(Debug, Clone)]
pub struct LogFile {
    path: PathBuf,
    source: Source,
    max_range_m: Option<f64>,
    stamps: Vec<ScanStamp>,
    /// Each scan read is handed on with every n-th beam only, n its
    /// [`LaserGeometry::stride_for_spacing`](super::LaserGeometry::stride_for_spacing) of
    /// this, radians (0: every beam).
    decimate_to_rad: f64,
}

/// A pass under way: the scans of the re-read are checked against the stamps and handed to
/// the visitor in chunks.
struct Pass<'p, 'v, E> {
    file: &'p LogFile,
    unit: &'static str,
    chunk: usize,
    buf: Vec<Scan>,
    first: usize,
    next: usize,
    visit: &'p mut ChunkVisitor<'v, E>,
}

impl<E: From<LogError>> Pass<'_, '_, E> {
    fn changed(&self, index: usize, line: u64, detail: String) -> LogError {
        LogError::ChangedBetweenPasses {
            file: self.file.path.display().to_string(),
            unit: self.unit,
            line,
            index,
            detail,
        }
    }

    /// Checks the next scan of the re-read against its stamp and passes it on.
    fn take(&mut self, mut scan: Scan) -> Result<(), E> {
        let next = self.next;
        let now = ScanStamp::of(&scan);
        let Some(before) = self.file.stamps.get(next) else {
            return Err(self
                .changed(
                    next,
                    scan.line,
                    format!("it now holds more than the {} scans first read", next),
                )
                .into());
        };
        if !now.same_as(before) {
            let unit = self.unit;
            return Err(self
                .changed(
                    next,
                    scan.line,
                    format!(
                        "scan {next} was at {unit} {} with time {} s and odometry {:?}, now it \
                         is at {unit} {} with time {} s and odometry {:?}",
                        before.line,
                        before.timestamp_s,
                        before.odometry,
                        now.line,
                        now.timestamp_s,
                        now.odometry
                    ),
                )
                .into());
        }
        if let Some(m) = self.file.max_range_m {
            scan.geometry.max_range_m = m;
        }
        if let Some(d) = scan.decimated_to(self.file.decimate_to_rad) {
            scan = d;
        }
        self.buf.push(scan);
        self.next += 1;
        if self.buf.len() >= self.chunk.max(1) {
            (self.visit)(self.first, &self.buf)?;
            self.first = self.next;
            self.buf.clear();
        }
        Ok(())
    }

    /// Ends the pass at `line` (the last line or message index read).
    fn finish(mut self, line: u64) -> Result<(), E> {
        let next = self.next;
        if next < self.file.stamps.len() {
            let detail = format!(
                "it now ends after {next} of the {} scans first read",
                self.file.stamps.len()
            );
            return Err(self.changed(next, line, detail).into());
        }
        if !self.buf.is_empty() {
            (self.visit)(self.first, &self.buf)?;
            self.buf.clear();
        }
        Ok(())
    }
}

/// An error of a bag pass: the bag's, or the visitor's.
enum BagPassError<E> {
    Read(RosError),
    Visit(E),
}

impl<E> From<RosError> for BagPassError<E> {
    fn from(e: RosError) -> Self {
        BagPassError::Read(e)
    }
}

impl LogFile {
    /// Every scan's stamp, in log order.
    pub fn stamps(&self) -> &[ScanStamp] {
        &self.stamps
    }

    /// The file.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// The same file, its scans handed on by every pass with every n-th beam only, n the
    /// largest that keeps them at most `spacing_rad` apart ([`Scan::decimated`]).
    pub fn decimating(&self, spacing_rad: f64) -> LogFile {
        LogFile {
            decimate_to_rad: spacing_rad,
            ..self.clone()
        }
    }

    /// Reads the file again and calls `visit` with each run of up to `chunk` consecutive
    /// scans and the index of the first. A scan that differs from the first read, or a
    /// different number of scans, is [`LogError::ChangedBetweenPasses`].
    pub fn for_each_chunk<E: From<LogError>>(
        &self,
        chunk: usize,
        visit: &mut ChunkVisitor<'_, E>,
    ) -> Result<(), E> {
        let mut pass = Pass {
            file: self,
            unit: "line",
            chunk,
            buf: Vec::with_capacity(chunk.min(self.stamps.len())),
            first: 0,
            next: 0,
            visit,
        };
        match &self.source {
            Source::Carmen(opts) => {
                let mut reader = open_log(&self.path, opts)?;
                for record in reader.by_ref() {
                    let Record::Scan(scan) = record? else {
                        continue;
                    };
                    pass.take(scan)?;
                }
                let line = reader.stats().lines;
                pass.finish(line)
            }
            Source::Bag(bag) => {
                pass.unit = "message";
                let read =
                    bag.for_each_scan(&mut |scan| pass.take(scan).map_err(BagPassError::Visit));
                match read {
                    Ok(messages) => pass.finish(messages),
                    Err(BagPassError::Visit(e)) => Err(e),
                    Err(BagPassError::Read(e)) => Err(LogError::from(e).into()),
                }
            }
        }
    }
}

/// A log's scans: in memory, or a file read again for each pass.
#[derive(Debug, Clone)]
pub enum ScanLog {
    /// Every scan, ranges included.
    Memory(Vec<Scan>),
    /// Only the stamps; the ranges are read again from the file.
    File(LogFile),
}

impl ScanLog {
    /// Number of scans.
    pub fn len(&self) -> usize {
        Scans::from(self).len()
    }

    /// True when there are no scans (never, for a loaded log).
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }
}

/// A log as [`load_scans`] read it.
#[derive(Debug, Clone)]
pub struct LoadedScans {
    /// The scans.
    pub scans: ScanLog,
    /// What the read found.
    pub stats: LogStats,
    /// The "no return" value found in the log and applied, when `max_range_m` was not given.
    pub marker: Option<NoReturnMarker>,
}

/// Reads the log at `path` (any format [`super::input::read_log`] reads) once. `max_range_m` overrides
/// every scan's maximum range; without it the log's repeated largest reading, when there
/// is one below the scans' own maximum, becomes it ([`super::detect_no_return_range`]).
/// A log (CARMEN or bag) whose ranges take more than `memory_bytes` is kept as a
/// [`LogFile`].
pub fn load_scans(
    path: &Path,
    opts: &ReaderOptions,
    bag: &BagOptions,
    max_range_m: Option<f64>,
    memory_bytes: u64,
) -> Result<LoadedScans, LogError> {
    if bag_format(path)?.is_some() {
        let mut counter = NoReturnCounter::default();
        let mut stamps = Vec::new();
        let (loaded, stats) = load_bag(path, opts, bag, memory_bytes, &mut |s| {
            counter.add(s);
            stamps.push(ScanStamp::of(s));
        })?;
        let scans = match loaded {
            LoadedBag::Memory(v) => ScanLog::Memory(v),
            LoadedBag::File(b) => ScanLog::File(LogFile {
                path: path.to_path_buf(),
                source: Source::Bag(b),
                max_range_m: None,
                stamps,
                decimate_to_rad: 0.0,
            }),
        };
        return Ok(finish(scans, stats, counter, max_range_m));
    }
    let mut reader = open_log(path, opts)?;
    let mut counter = NoReturnCounter::default();
    let mut kept: Option<Vec<Scan>> = Some(Vec::new());
    let mut kept_bytes = 0u64;
    let mut stamps = Vec::new();
    for record in reader.by_ref() {
        let Record::Scan(scan) = record? else {
            continue;
        };
        counter.add(&scan);
        stamps.push(ScanStamp::of(&scan));
        if let Some(v) = &mut kept {
            kept_bytes += scan_bytes(&scan);
            if kept_bytes > memory_bytes {
                kept = None;
            } else {
                v.push(scan);
            }
        }
    }
    if stamps.is_empty() {
        return Err(LogError::NoScans {
            file: reader.name().to_string(),
        });
    }
    let stats = reader.into_stats();
    let scans = match kept {
        Some(v) => ScanLog::Memory(v),
        None => ScanLog::File(LogFile {
            path: path.to_path_buf(),
            source: Source::Carmen(opts.clone()),
            max_range_m: None,
            stamps,
            decimate_to_rad: 0.0,
        }),
    };
    Ok(finish(scans, stats, counter, max_range_m))
}

/// Bytes a scan takes in memory.
fn scan_bytes(scan: &Scan) -> u64 {
    let ranges = scan.ranges.heap_bytes();
    (ranges + scan.host.capacity() + std::mem::size_of::<Scan>()) as u64
}

/// Applies the maximum range (given, or the marker found) to `scans`.
fn finish(
    mut scans: ScanLog,
    stats: LogStats,
    counter: NoReturnCounter,
    max_range_m: Option<f64>,
) -> LoadedScans {
    let mut marker = None;
    let apply = max_range_m.or_else(|| {
        let found = counter.marker()?;
        (found.range_m < counter.largest_max_range_m()).then(|| {
            marker = Some(found);
            found.range_m
        })
    });
    if let Some(m) = apply {
        match &mut scans {
            ScanLog::Memory(v) => super::set_max_range(v, m),
            ScanLog::File(f) => f.max_range_m = Some(m),
        }
    }
    LoadedScans {
        scans,
        stats,
        marker,
    }
}

/// The scans a mapping run passes over: borrowed from memory, or a file read again for
/// each pass. A pass over memory hands all scans over at once.
#[derive(Debug, Clone, Copy)]
pub enum Scans<'a> {
    /// Scans in memory.
    Memory(&'a [Scan]),
    /// A file read again for each pass.
    File(&'a LogFile),
}

impl<'a> From<&'a ScanLog> for Scans<'a> {
    fn from(log: &'a ScanLog) -> Self {
        match log {
            ScanLog::Memory(v) => Scans::Memory(v),
            ScanLog::File(f) => Scans::File(f),
        }
    }
}

impl Scans<'_> {
    /// Number of scans.
    pub fn len(&self) -> usize {
        match self {
            Scans::Memory(s) => s.len(),
            Scans::File(f) => f.stamps.len(),
        }
    }

    /// True when there are no scans.
    pub fn is_empty(&self) -> bool {
        self.len() == 0
    }

    /// True when each pass re-reads a file.
    pub fn is_file(&self) -> bool {
        matches!(self, Scans::File(_))
    }

    /// Every scan's odometry pose, in log order.
    pub fn odometry(&self) -> Vec<Pose2> {
        match self {
            Scans::Memory(s) => s.iter().map(|s| s.odometry).collect(),
            Scans::File(f) => f.stamps.iter().map(|s| s.odometry).collect(),
        }
    }

    /// Every scan's ipc timestamp, in log order.
    pub fn timestamps(&self) -> Vec<f64> {
        match self {
            Scans::Memory(s) => s.iter().map(|s| s.timestamp_s).collect(),
            Scans::File(f) => f.stamps.iter().map(|s| s.timestamp_s).collect(),
        }
    }

    /// One pass: `visit` gets runs of consecutive scans with the index of the first, in
    /// log order (all at once from memory, [`PASS_CHUNK_SCANS`] at a time from a file).
    pub fn for_each_chunk<E: From<LogError>>(
        &self,
        visit: &mut ChunkVisitor<'_, E>,
    ) -> Result<(), E> {
        match self {
            Scans::Memory(s) => visit(0, s),
            Scans::File(f) => f.for_each_chunk(PASS_CHUNK_SCANS, visit),
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    /// `n` FLASER lines with 3 beams, the robot moving 0.1 m per scan; the largest
    /// reading (9.5) repeats on every line, so it is the no-return marker.
    fn log_text(n: usize) -> String {
        (0..n)
            .map(|i| {
                let x = i as f64 / 10.0;
                format!("FLASER 3 1.5 2.5 9.5 {x} 0 0 {x} 0 0 {i}.5 h {i}.5\n")
            })
            .collect()
    }

    fn load(path: &Path, memory_bytes: u64) -> LoadedScans {
        let opts = ReaderOptions::default();
        load_scans(path, &opts, &BagOptions::default(), None, memory_bytes).unwrap()
    }

    fn read_again(file: &LogFile, chunk: usize) -> Result<Vec<(usize, Scan)>, LogError> {
        let mut got = Vec::new();
        file.for_each_chunk(chunk, &mut |first,
                                         scans: &[Scan]|
         -> Result<(), LogError> {
            got.extend(
                scans
                    .iter()
                    .cloned()
                    .enumerate()
                    .map(|(k, s)| (first + k, s)),
            );
            Ok(())
        })?;
        Ok(got)
    }

    #[test]
    fn a_log_beyond_the_memory_budget_reads_again_as_the_one_held_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.clf");
        std::fs::write(&path, log_text(120)).unwrap();
        let memory = load(&path, u64::MAX);
        let ScanLog::Memory(held) = &memory.scans else {
            panic!("a small log stays in memory");
        };
        let streamed = load(&path, 0);
        let ScanLog::File(file) = &streamed.scans else {
            panic!("a log beyond the budget is read again");
        };
        assert_eq!(memory.marker, streamed.marker);
        assert_eq!(memory.marker.map(|m| m.range_m), Some(9.5));
        assert_eq!(memory.stats, streamed.stats);
        assert_eq!(file.stamps().len(), 120);
        for chunk in [1, 7, 120, 1000] {
            let again = read_again(file, chunk).unwrap();
            assert_eq!(again.len(), 120, "chunk {chunk}");
            for (k, (i, s)) in again.iter().enumerate() {
                assert_eq!(*i, k);
                assert_eq!(
                    s, &held[k],
                    "chunk {chunk}, scan {k}: the marker applies too"
                );
            }
        }
    }

    #[test]
    fn a_log_that_changed_between_passes_is_an_error_naming_file_and_line() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("log.clf");
        let text = log_text(60);
        std::fs::write(&path, &text).unwrap();
        let ScanLog::File(file) = load(&path, 0).scans else {
            panic!("a budget of 0 always reads again");
        };
        // A different odometry on line 31.
        let edited = text.replacen(
            "FLASER 3 1.5 2.5 9.5 3 0 0 3 0",
            "FLASER 3 1.5 2.5 9.5 3 0 0 3.5 0",
            1,
        );
        assert_ne!(edited, text);
        std::fs::write(&path, &edited).unwrap();
        let err = read_again(&file, 16).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                LogError::ChangedBetweenPasses {
                    line: 31,
                    index: 30,
                    ..
                }
            ),
            "{msg}"
        );
        assert!(
            msg.contains(&format!("'{}' line 31", path.display())),
            "{msg}"
        );
        assert!(msg.contains("changed while it was being mapped"), "{msg}");
        // Cut short, or grown.
        std::fs::write(&path, log_text(40)).unwrap();
        let msg = read_again(&file, 16).unwrap_err().to_string();
        assert!(msg.contains("ends after 40 of the 60 scans"), "{msg}");
        std::fs::write(&path, log_text(61)).unwrap();
        let msg = read_again(&file, 16).unwrap_err().to_string();
        assert!(
            msg.contains("line 61") && msg.contains("more than the 60"),
            "{msg}"
        );
        // A line that no longer parses keeps the reader's own error, with its line.
        std::fs::write(&path, text.replacen("FLASER 3 1.5", "FLASER 3 x.5", 1)).unwrap();
        let err = read_again(&file, 16).unwrap_err();
        assert!(matches!(err, LogError::BadLine { line: 1, .. }), "{err}");
        // Gone.
        std::fs::remove_file(&path).unwrap();
        assert!(matches!(read_again(&file, 16), Err(LogError::Open { .. })));
    }

    fn fixture(name: &str) -> PathBuf {
        Path::new(env!("CARGO_MANIFEST_DIR"))
            .join("tests/data")
            .join(name)
    }

    /// Scans compared as text: NaN ranges (readings below `range_min`) are equal there.
    fn text(scans: &[Scan]) -> Vec<String> {
        scans.iter().map(|s| format!("{s:?}")).collect()
    }

    /// `log_text(n)` as an MCAP bag, odometry on `/tf`.
    fn mcap_of(dir: &Path, n: usize, name: &str) -> PathBuf {
        let clf = dir.join(format!("{name}.clf"));
        std::fs::write(&clf, log_text(n)).unwrap();
        let ScanLog::Memory(scans) = load(&clf, u64::MAX).scans else {
            panic!("a small log stays in memory");
        };
        let path = dir.join(format!("{name}.mcap"));
        std::fs::write(&path, crate::log::ros::write_mcap(&scans).unwrap()).unwrap();
        path
    }

    #[test]
    fn a_bag_beyond_the_memory_budget_reads_again_as_the_one_held_in_memory() {
        let dir = tempfile::tempdir().unwrap();
        let bags = [
            fixture("office_tf.bag"),
            fixture("office_odom_lz4.bag"),
            fixture("office_tf_mcap"),
            fixture("office_tf_db3"),
            mcap_of(dir.path(), 120, "log"),
        ];
        for path in &bags {
            let bag = BagOptions {
                // the lz4 bag has two laser topics and odometry on /odom only
                scan_topic: path
                    .to_string_lossy()
                    .contains("lz4")
                    .then(|| "/scan".to_string()),
                odom_topic: path
                    .to_string_lossy()
                    .contains("lz4")
                    .then(|| "/odom".to_string()),
                ..BagOptions::default()
            };
            let opts = ReaderOptions::default();
            let memory = load_scans(path, &opts, &bag, None, u64::MAX).unwrap();
            let ScanLog::Memory(held) = &memory.scans else {
                panic!("{}: a small bag stays in memory", path.display());
            };
            let streamed = load_scans(path, &opts, &bag, None, 0).unwrap();
            let ScanLog::File(file) = &streamed.scans else {
                panic!("{}: a bag beyond the budget is read again", path.display());
            };
            assert_eq!(memory.stats, streamed.stats, "{}", path.display());
            assert_eq!(memory.marker, streamed.marker, "{}", path.display());
            assert_eq!(file.stamps().len(), held.len());
            for chunk in [1, 7, 1000] {
                let again: Vec<Scan> = read_again(file, chunk)
                    .unwrap()
                    .into_iter()
                    .enumerate()
                    .map(|(k, (i, s))| {
                        assert_eq!(i, k);
                        s
                    })
                    .collect();
                assert_eq!(
                    text(&again),
                    text(held),
                    "{}, chunk {chunk}",
                    path.display()
                );
            }
        }
    }

    #[test]
    fn a_bag_whose_bad_scans_are_skipped_reads_again_without_them_counted_once() {
        let dir = tempfile::tempdir().unwrap();
        let clf = dir.path().join("log.clf");
        std::fs::write(&clf, log_text(60)).unwrap();
        let ScanLog::Memory(mut scans) = load(&clf, u64::MAX).scans else {
            panic!("a small log stays in memory");
        };
        scans[10].geometry.max_range_m = 0.0;
        scans[20].geometry.angle_increment_rad = 0.0;
        let path = dir.path().join("bad.mcap");
        std::fs::write(&path, crate::log::ros::write_mcap(&scans).unwrap()).unwrap();
        let bag = BagOptions::default();
        let strict = ReaderOptions::default();
        for budget in [u64::MAX, 0] {
            let err = load_scans(&path, &strict, &bag, None, budget).unwrap_err();
            assert!(err.to_string().contains("message 11: range_max"), "{err}");
        }
        let skip = ReaderOptions {
            skip_bad_lines: true,
            ..ReaderOptions::default()
        };
        let memory = load_scans(&path, &skip, &bag, None, u64::MAX).unwrap();
        let ScanLog::Memory(held) = &memory.scans else {
            panic!("a small bag stays in memory");
        };
        let streamed = load_scans(&path, &skip, &bag, None, 0).unwrap();
        let ScanLog::File(file) = &streamed.scans else {
            panic!("a budget of 0 always reads again");
        };
        assert_eq!(held.len(), 58);
        assert_eq!(memory.stats.bad_lines, 2);
        assert_eq!(memory.stats, streamed.stats);
        let again: Vec<Scan> = read_again(file, 16)
            .unwrap()
            .into_iter()
            .map(|(_, s)| s)
            .collect();
        assert_eq!(text(&again), text(held));
        assert_eq!(again[10].line, 12, "message 11 is skipped");
    }

    #[test]
    fn a_bag_that_changed_between_passes_is_an_error_naming_file_and_message() {
        let dir = tempfile::tempdir().unwrap();
        let path = mcap_of(dir.path(), 60, "log");
        let opts = ReaderOptions::default();
        let bag = BagOptions::default();
        let ScanLog::File(file) = load_scans(&path, &opts, &bag, None, 0).unwrap().scans else {
            panic!("a budget of 0 always reads again");
        };
        assert_eq!(read_again(&file, 16).unwrap().len(), 60);
        // The same bag with scan 31 stamped a quarter second later (a bag's odometry is the
        // first read's, interpolated at each scan's stamp: the stamps are what is checked).
        let clf = dir.path().join("edited.clf");
        let edited = log_text(60).replacen(" 30.5 h 30.5", " 30.75 h 30.5", 1);
        assert_ne!(edited, log_text(60));
        std::fs::write(&clf, edited).unwrap();
        let ScanLog::Memory(scans) = load(&clf, u64::MAX).scans else {
            panic!("a small log stays in memory");
        };
        std::fs::write(&path, crate::log::ros::write_mcap(&scans).unwrap()).unwrap();
        // The first read's odometry has no sample within 0.5 s of 30.75 s, so the re-read
        // skips that scan: scan 30 is now message 32.
        let err = read_again(&file, 16).unwrap_err();
        let msg = err.to_string();
        assert!(
            matches!(
                err,
                LogError::ChangedBetweenPasses {
                    line: 32,
                    index: 30,
                    ..
                }
            ),
            "{msg}"
        );
        assert!(
            msg.contains(&format!("'{}' message 32", path.display()))
                && msg.contains("scan 30 was at message 31 with time 30.5 s"),
            "{msg}"
        );
        assert!(msg.contains("changed while it was being mapped"), "{msg}");
        // Cut short: fewer scans, or no bag at all any more.
        let short = mcap_of(dir.path(), 40, "short");
        std::fs::rename(&short, &path).unwrap();
        let msg = read_again(&file, 16).unwrap_err().to_string();
        assert!(msg.contains("ends after 40 of the 60 scans"), "{msg}");
        std::fs::write(&path, b"not a bag any more").unwrap();
        let msg = read_again(&file, 16).unwrap_err().to_string();
        assert!(msg.contains(&path.display().to_string()), "{msg}");
    }
}
