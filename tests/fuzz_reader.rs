//! A self-contained mutation fuzzer for the CARMEN log reader and the map_server loader that
//! runs on the stable toolchain inside `cargo test`.
//!
//! Seeds are the small logs in `tests/fuzz_corpus/` (plain, gzip, bzip2), map_server maps
//! built in this file, and the small ROS bags of `tests/data/` (ROS 1 uncompressed, bz2 and
//! lz4 chunks; MCAP from `rosbags` and zstd-chunked from gridslam's writer; SQLite). A seeded PCG generator stacks byte and token mutations on a seed (bit
//! flips, inserted and deleted bytes, duplicated, swapped and spliced lines, numbers replaced
//! by huge/negative/NaN/inf/garbage values, truncation; compressed seeds are mutated either
//! as text and re-compressed or as raw compressed bytes) and every input is run to the end on
//! a worker thread. An input fails the test when it
//! - panics (caught with `catch_unwind`),
//! - does not finish within the time bound ([`INPUT_TIMEOUT`]),
//! - has a peak of live heap bytes on the worker thread above [`MAX_PEAK_BYTES`] (measured by
//!   the counting global allocator of this test binary), or
//! - breaks one of the reader's contracts (see [`check_log_input`]).
//!
//! The failing input is written to `<target>/tmp/fuzz-failures/` and its path printed;
//! `GRIDSLAM_FUZZ_REPLAY=<that file> cargo test --test fuzz_reader fuzz_` runs it alone.
//!
//! Environment: `GRIDSLAM_FUZZ_SECONDS` (default 3) is how long each fuzz loop runs,
//! `GRIDSLAM_FUZZ_SEED` (default 1) seeds the generator. `GRIDSLAM_FUZZ_SECONDS=600 cargo test
//! --test fuzz_reader -- --nocapture --test-threads 1` is the ten-minute run.

use gridslam::export::{load_map, MapYaml};
use gridslam::log::ros::{write_mcap, BagOptions};
use gridslam::log::{decompressing_reader, read_log, CarmenReader, ReaderOptions, Record};
use rand::{Rng, SeedableRng};
use rand_pcg::Pcg64Mcg;
use std::alloc::{GlobalAlloc, Layout, System};
use std::cell::Cell;
use std::io::{Cursor, Read, Write};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::{Path, PathBuf};
use std::sync::mpsc;
use std::time::{Duration, Instant};

// ---------------------------------------------------------------------------------------------
// Counting allocator: live and peak heap bytes of the threads that ask for it.
// ---------------------------------------------------------------------------------------------

/// The largest peak of live heap bytes one input may reach.
const MAX_PEAK_BYTES: i64 = 64 << 20;
/// Beyond this many live bytes a tracked thread's allocations fail (the process aborts with
/// "memory allocation failed") instead of taking the machine's memory.
const HARD_CAP_BYTES: i64 = 2 << 30;
/// How long one input may take.
const INPUT_TIMEOUT: Duration = Duration::from_secs(2);
/// Inputs are cut to this size so one input stays quick.
const MAX_INPUT_BYTES: usize = 64 << 10;

struct CountingAllocator;

thread_local! {
    static TRACKING: Cell<bool> = const { Cell::new(false) };
    static LIVE: Cell<i64> = const { Cell::new(0) };
    static PEAK: Cell<i64> = const { Cell::new(0) };
}

/// Adds `delta` bytes to this thread's live count if it is tracked; false if that passes the
/// hard cap (the allocation is then refused).
fn account(delta: i64) -> bool {
    let tracked = TRACKING.try_with(Cell::get).unwrap_or(false);
    if !tracked {
        return true;
    }
    let live = LIVE.try_with(|l| {
        let v = l.get() + delta;
        l.set(v);
        v
    });
    match live {
        Ok(v) => {
            let _ = PEAK.try_with(|p| p.set(p.get().max(v)));
            v <= HARD_CAP_BYTES
        }
        Err(_) => true,
    }
}

unsafe impl GlobalAlloc for CountingAllocator {
    unsafe fn alloc(&self, layout: Layout) -> *mut u8 {
        if !account(layout.size() as i64) {
            account(-(layout.size() as i64));
            return std::ptr::null_mut();
        }
        System.alloc(layout)
    }

    unsafe fn alloc_zeroed(&self, layout: Layout) -> *mut u8 {
        if !account(layout.size() as i64) {
            account(-(layout.size() as i64));
            return std::ptr::null_mut();
        }
        System.alloc_zeroed(layout)
    }

    unsafe fn dealloc(&self, ptr: *mut u8, layout: Layout) {
        account(-(layout.size() as i64));
        System.dealloc(ptr, layout)
    }

    unsafe fn realloc(&self, ptr: *mut u8, layout: Layout, new_size: usize) -> *mut u8 {
        let delta = new_size as i64 - layout.size() as i64;
        if !account(delta) {
            account(-delta);
            return std::ptr::null_mut();
        }
        System.realloc(ptr, layout, new_size)
    }
}

#[global_allocator]
static ALLOCATOR: CountingAllocator = CountingAllocator;

/// Runs `f` with this thread's allocations counted; returns its result and the peak of live
/// bytes it reached (allocations made before and freed inside count negative, so the peak is
/// what `f` added).
fn with_peak<T>(f: impl FnOnce() -> T) -> (T, i64) {
    LIVE.with(|l| l.set(0));
    PEAK.with(|p| p.set(0));
    TRACKING.with(|t| t.set(true));
    let out = f();
    TRACKING.with(|t| t.set(false));
    (out, PEAK.with(Cell::get))
}

// ---------------------------------------------------------------------------------------------
// The driver: a worker thread runs each input under catch_unwind; the caller enforces the
// time and memory bounds.
// ---------------------------------------------------------------------------------------------

/// What running one input gave.
struct Outcome {
    /// The panic message, if it panicked; the contract violation, if one was found.
    failure: Option<String>,
    /// Peak live heap bytes while it ran.
    peak_bytes: i64,
}

/// A worker thread that runs `check` on inputs sent to it.
struct Worker {
    inputs: mpsc::Sender<Vec<u8>>,
    outcomes: mpsc::Receiver<Outcome>,
}

impl Worker {
    fn new(check: fn(&[u8]) -> Result<(), String>) -> Worker {
        let (in_tx, in_rx) = mpsc::channel::<Vec<u8>>();
        let (out_tx, out_rx) = mpsc::channel();
        std::thread::Builder::new()
            .name("fuzz-worker".into())
            .spawn(move || {
                for input in in_rx {
                    let (result, peak_bytes) =
                        with_peak(|| catch_unwind(AssertUnwindSafe(|| check(&input))));
                    let failure = match result {
                        Ok(Ok(())) => None,
                        Ok(Err(violation)) => Some(format!("contract violated: {violation}")),
                        Err(payload) => Some(format!("panicked: {}", panic_message(&payload))),
                    };
                    if out_tx
                        .send(Outcome {
                            failure,
                            peak_bytes,
                        })
                        .is_err()
                    {
                        return;
                    }
                }
            })
            .expect("spawn the fuzz worker");
        Worker {
            inputs: in_tx,
            outcomes: out_rx,
        }
    }

    /// Runs one input; panics (failing the test) with the saved input's path when it breaks a
    /// bound. Returns its peak heap bytes.
    fn run(&self, target: &str, input: &[u8]) -> i64 {
        self.inputs.send(input.to_vec()).expect("worker alive");
        let outcome = match self.outcomes.recv_timeout(INPUT_TIMEOUT) {
            Ok(o) => o,
            Err(_) => {
                let path = save_failure(target, input);
                panic!(
                    "{target}: input did not finish within {INPUT_TIMEOUT:?} (hang?); saved to {}",
                    path.display()
                );
            }
        };
        if let Some(failure) = outcome.failure {
            let path = save_failure(target, input);
            panic!("{target}: input {failure}; saved to {}", path.display());
        }
        if outcome.peak_bytes > MAX_PEAK_BYTES {
            let path = save_failure(target, input);
            panic!(
                "{target}: input of {} bytes reached {} MiB of live heap (limit {} MiB); saved to {}",
                input.len(),
                outcome.peak_bytes >> 20,
                MAX_PEAK_BYTES >> 20,
                path.display()
            );
        }
        outcome.peak_bytes
    }
}

fn panic_message(payload: &Box<dyn std::any::Any + Send>) -> String {
    if let Some(s) = payload.downcast_ref::<&str>() {
        s.to_string()
    } else if let Some(s) = payload.downcast_ref::<String>() {
        s.clone()
    } else {
        "(non-string panic payload)".to_string()
    }
}

/// Target name of the driver's own tests.
const SELF_TEST: &str = "self_test";

/// Writes a failing input under the target directory and returns its path.
fn save_failure(target: &str, input: &[u8]) -> PathBuf {
    let dir = Path::new(env!("CARGO_TARGET_TMPDIR")).join("fuzz-failures");
    let _ = std::fs::create_dir_all(&dir);
    let stamp = std::time::SystemTime::now()
        .duration_since(std::time::UNIX_EPOCH)
        .map_or(0, |d| d.as_nanos());
    let path = dir.join(format!("{target}-{stamp}.bin"));
    if target == SELF_TEST {
        return path; // the driver's own tests fail on purpose: keep nothing
    }
    if let Err(e) = std::fs::write(&path, input) {
        eprintln!(
            "could not save the failing input to {}: {e}",
            path.display()
        );
    }
    path
}

fn fuzz_seconds() -> f64 {
    std::env::var("GRIDSLAM_FUZZ_SECONDS")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(3.0)
}

fn fuzz_seed() -> u64 {
    std::env::var("GRIDSLAM_FUZZ_SEED")
        .ok()
        .and_then(|s| s.parse().ok())
        .unwrap_or(1)
}

/// With `GRIDSLAM_FUZZ_REPLAY=<file>` set, runs that one saved input if its name starts with
/// `target` and returns true (the fuzz loop is then skipped).
fn replay(target: &str, worker: &Worker) -> bool {
    let Some(path) = std::env::var_os("GRIDSLAM_FUZZ_REPLAY").map(PathBuf::from) else {
        return false;
    };
    let name = path.file_name().map(|n| n.to_string_lossy().into_owned());
    if !name.is_some_and(|n| n.starts_with(target)) {
        return true;
    }
    let input = std::fs::read(&path).expect("GRIDSLAM_FUZZ_REPLAY names a readable file");
    let peak = worker.run(target, &input);
    println!(
        "{target}: {} passes (peak heap {} KiB)",
        path.display(),
        peak >> 10
    );
    true
}

/// Runs `make_input` / `worker.run` until the time is up; returns (inputs run, largest peak).
fn fuzz_loop(
    target: &str,
    seconds: f64,
    worker: &Worker,
    mut make_input: impl FnMut(&mut Pcg64Mcg) -> Vec<u8>,
) -> (u64, i64) {
    let seed = fuzz_seed();
    let mut rng = Pcg64Mcg::seed_from_u64(seed);
    let start = Instant::now();
    let deadline = start + Duration::from_secs_f64(seconds);
    let (mut count, mut max_peak) = (0u64, 0i64);
    let mut next_report = start + Duration::from_secs(60);
    while Instant::now() < deadline {
        let input = make_input(&mut rng);
        max_peak = max_peak.max(worker.run(target, &input));
        count += 1;
        if Instant::now() >= next_report {
            println!(
                "{target}: {count} inputs in {:.0} s, largest peak heap {} KiB",
                start.elapsed().as_secs_f64(),
                max_peak >> 10
            );
            next_report += Duration::from_secs(60);
        }
    }
    println!(
        "{target}: seed {seed}, {count} inputs in {:.1} s, no failure; largest peak heap {} KiB",
        start.elapsed().as_secs_f64(),
        max_peak >> 10
    );
    (count, max_peak)
}

// ---------------------------------------------------------------------------------------------
// Mutations.
// ---------------------------------------------------------------------------------------------

/// Values a number is replaced with.
const NASTY_NUMBERS: &[&str] = &[
    "1e308",
    "-1e308",
    "1e400",
    "-1e400",
    "1e-400",
    "NaN",
    "nan",
    "-nan",
    "inf",
    "-inf",
    "infinity",
    "-0",
    "0",
    "-1",
    "1",
    "2",
    "180",
    "361",
    "99999",
    "100000",
    "100001",
    "2147483647",
    "2147483648",
    "4294967295",
    "4294967296",
    "18446744073709551615",
    "18446744073709551616",
    "9999999999999999999999999999",
    "0x10",
    "1..2",
    "--1",
    "+5",
    "1e",
    "e5",
    ".",
    "-",
    "1,5",
    "١٢",
    "\u{0}",
    "",
];

/// Message names a line's first word is replaced with.
const KEYWORDS: &[&str] = &[
    "FLASER",
    "RLASER",
    "ROBOTLASER1",
    "ROBOTLASER2",
    "RAWLASER1",
    "RAWLASER4",
    "RAWLASER0",
    "RAWLASER5",
    "ODOM",
    "PARAM",
    "#",
    "TRUEPOS",
    "flaser",
];

/// PARAM lines the reader interprets, spliced into inputs.
const PARAM_LINES: &[&str] = &[
    "PARAM robot_frontlaser_offset 0.04 nohost 0",
    "PARAM robot_frontlaser_offset 0.1 0.2 3.0 nohost 0",
    "PARAM robot_rearlaser_offset -0.2 nohost 0",
    "PARAM robot_front_laser_max 50 nohost 0",
    "PARAM laser_front_laser_max_range 0 nohost 0",
    "PARAM robot_rear_laser_max nan nohost 0",
    "PARAM laser_rear_laser_max_range -5 nohost 0",
    "PARAM robot_frontlaser_offset nohost 0",
];

/// Bytes inserted at random: what the tokenizer cares about.
const INTERESTING_BYTES: &[u8] = b" \t\r\n\x00\x0b\x0c#-+.e0123456789naifNAIF\xff\xc3";

fn line_spans(data: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = 0;
    for (i, &b) in data.iter().enumerate() {
        if b == b'\n' {
            spans.push((start, i + 1));
            start = i + 1;
        }
    }
    if start < data.len() {
        spans.push((start, data.len()));
    }
    spans
}

/// Spans of whitespace-separated tokens.
fn token_spans(data: &[u8]) -> Vec<(usize, usize)> {
    let mut spans = Vec::new();
    let mut start = None;
    for (i, &b) in data.iter().enumerate() {
        let ws = b.is_ascii_whitespace();
        match (start, ws) {
            (None, false) => start = Some(i),
            (Some(s), true) => {
                spans.push((s, i));
                start = None;
            }
            _ => {}
        }
    }
    if let Some(s) = start {
        spans.push((s, data.len()));
    }
    spans
}

fn pick<'a, T>(rng: &mut Pcg64Mcg, items: &'a [T]) -> &'a T {
    &items[rng.gen_range(0..items.len())]
}

fn random_line(rng: &mut Pcg64Mcg, data: &[u8]) -> Option<(usize, usize)> {
    let spans = line_spans(data);
    (!spans.is_empty()).then(|| *pick(rng, &spans))
}

/// Applies one random mutation to `data`. `others` are lines to splice from.
fn mutate_once(rng: &mut Pcg64Mcg, data: &mut Vec<u8>, others: &[Vec<u8>]) {
    let len = data.len();
    match rng.gen_range(0..16) {
        // Flip one bit.
        0 if len > 0 => {
            let i = rng.gen_range(0..len);
            data[i] ^= 1 << rng.gen_range(0..8);
        }
        // Overwrite a byte with an interesting one.
        1 if len > 0 => {
            let i = rng.gen_range(0..len);
            data[i] = *pick(rng, INTERESTING_BYTES);
        }
        // Insert a few bytes.
        2 => {
            let at = rng.gen_range(0..=len);
            let n = rng.gen_range(1..=8);
            let bytes: Vec<u8> = (0..n).map(|_| *pick(rng, INTERESTING_BYTES)).collect();
            data.splice(at..at, bytes);
        }
        // Delete a range.
        3 if len > 0 => {
            let at = rng.gen_range(0..len);
            let n = rng.gen_range(1..=64.min(len - at));
            data.drain(at..at + n);
        }
        // Duplicate a line, possibly many times.
        4 => {
            if let Some((s, e)) = random_line(rng, data) {
                let line = data[s..e].to_vec();
                let times = if rng.gen_bool(0.2) {
                    rng.gen_range(2..64)
                } else {
                    1
                };
                for _ in 0..times {
                    data.splice(e..e, line.iter().copied());
                }
            }
        }
        // Splice a line from another seed (or a PARAM line) in at a line boundary.
        5 => {
            let line: Vec<u8> = if rng.gen_bool(0.3) || others.is_empty() {
                format!("{}\n", pick(rng, PARAM_LINES)).into_bytes()
            } else {
                let other = pick(rng, others);
                match random_line(rng, other) {
                    Some((s, e)) => other[s..e].to_vec(),
                    None => return,
                }
            };
            let at = random_line(rng, data).map_or(0, |(s, e)| if rng.gen() { s } else { e });
            data.splice(at..at, line);
        }
        // Replace a token (usually a number) by a nasty value.
        6..=8 => {
            let spans = token_spans(data);
            if spans.is_empty() {
                return;
            }
            let (s, e) = *pick(rng, &spans);
            let value = if rng.gen_bool(0.2) {
                format!("{}", rng.gen::<i64>() >> rng.gen_range(0..63))
            } else {
                pick(rng, NASTY_NUMBERS).to_string()
            };
            data.splice(s..e, value.into_bytes());
        }
        // Truncate.
        9 if len > 0 => {
            data.truncate(rng.gen_range(0..len));
        }
        // Swap two lines.
        10 => {
            let spans = line_spans(data);
            if spans.len() >= 2 {
                let (a, b) = (*pick(rng, &spans), *pick(rng, &spans));
                let (a, b) = if a.0 <= b.0 { (a, b) } else { (b, a) };
                if a != b {
                    let mut out = data[..a.0].to_vec();
                    out.extend_from_slice(&data[b.0..b.1]);
                    out.extend_from_slice(&data[a.1..b.0]);
                    out.extend_from_slice(&data[a.0..a.1]);
                    out.extend_from_slice(&data[b.1..]);
                    *data = out;
                }
            }
        }
        // Delete a line.
        11 => {
            if let Some((s, e)) = random_line(rng, data) {
                data.drain(s..e);
            }
        }
        // Change a line's message name.
        12 => {
            if let Some((s, e)) = random_line(rng, data) {
                let line = &data[s..e];
                let word_end = line
                    .iter()
                    .position(u8::is_ascii_whitespace)
                    .unwrap_or(line.len());
                data.splice(s..s + word_end, pick(rng, KEYWORDS).bytes());
            }
        }
        // Cut the end off a line (drop its last few tokens).
        13 => {
            if let Some((s, e)) = random_line(rng, data) {
                let tokens = token_spans(&data[s..e]);
                if tokens.len() > 1 {
                    let keep = rng.gen_range(1..tokens.len());
                    let cut = s + tokens[keep].0;
                    let end = if data[e - 1] == b'\n' { e - 1 } else { e };
                    data.drain(cut..end);
                }
            }
        }
        // A very long token or line.
        14 => {
            let at = rng.gen_range(0..=len);
            let n = rng.gen_range(100..4000);
            let byte = *pick(rng, b"9 .1\t");
            data.splice(at..at, std::iter::repeat_n(byte, n));
        }
        // Change line endings.
        _ => {
            if let Some((_, e)) = random_line(rng, data) {
                if data[e - 1] == b'\n' {
                    const ENDINGS: [&[u8]; 5] = [b"\r\n", b"\r", b"", b"\n\n", b"\x00\n"];
                    let ending = *pick(rng, &ENDINGS);
                    data.splice(e - 1..e, ending.iter().copied());
                }
            }
        }
    }
}

/// Stacks 1..=4 mutations (sometimes more) on a copy of `seed`, keeping it under the size cap.
fn mutate(rng: &mut Pcg64Mcg, seed: &[u8], others: &[Vec<u8>]) -> Vec<u8> {
    let mut data = seed.to_vec();
    let n = if rng.gen_bool(0.1) {
        rng.gen_range(5..20)
    } else {
        rng.gen_range(1..=4)
    };
    for _ in 0..n {
        mutate_once(rng, &mut data, others);
        data.truncate(MAX_INPUT_BYTES);
    }
    data
}

// ---------------------------------------------------------------------------------------------
// The CARMEN reader target.
// ---------------------------------------------------------------------------------------------

fn corpus_dir() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/fuzz_corpus")
}

/// The seed files, sorted by name: (name, bytes).
fn corpus() -> Vec<(String, Vec<u8>)> {
    let mut seeds: Vec<(String, Vec<u8>)> = std::fs::read_dir(corpus_dir())
        .expect("tests/fuzz_corpus exists")
        .map(|e| {
            let path = e.expect("corpus entry").path();
            let name = path.file_name().unwrap().to_string_lossy().into_owned();
            (name, std::fs::read(&path).expect("read seed"))
        })
        .collect();
    seeds.sort();
    assert!(
        seeds.len() >= 5,
        "expected the seed corpus in {:?}",
        corpus_dir()
    );
    seeds
}

fn decompress(bytes: &[u8]) -> Vec<u8> {
    let (mut r, _) = decompressing_reader(Cursor::new(bytes.to_vec())).expect("in memory");
    let mut out = Vec::new();
    r.read_to_end(&mut out).expect("seed decompresses");
    out
}

fn gzip(bytes: &[u8]) -> Vec<u8> {
    let mut e = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
    e.write_all(bytes).expect("in memory");
    e.finish().expect("in memory")
}

fn bzip2(bytes: &[u8]) -> Vec<u8> {
    let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::fast());
    e.write_all(bytes).expect("in memory");
    e.finish().expect("in memory")
}

/// What reading an input to the end gave.
struct Reading {
    /// `Debug` forms of the records, in order (so NaN ranges compare equal).
    records: Vec<String>,
    /// The error the iterator ended with, if any.
    error: Option<String>,
}

/// Reads `bytes` (any compression) to the end with `opts`, checking the iterator's own
/// contracts on the way.
fn read_to_end(bytes: &[u8], opts: &ReaderOptions) -> Result<Reading, String> {
    let (input, _) = decompressing_reader(Cursor::new(bytes.to_vec()))
        .map_err(|e| format!("decompressing_reader failed on an in-memory input: {e}"))?;
    let mut reader = CarmenReader::new(input, "fuzz.clf", opts.clone());
    let mut records = Vec::new();
    let mut error = None;
    let mut scans = 0u64;
    for item in reader.by_ref() {
        match item {
            Ok(record) => {
                if let Record::Scan(s) = &record {
                    scans += 1;
                    if s.ranges.len() > opts.max_beams {
                        return Err(format!(
                            "a scan has {} ranges, above max_beams {}",
                            s.ranges.len(),
                            opts.max_beams
                        ));
                    }
                }
                records.push(format!("{record:?}"));
            }
            Err(e) => {
                let msg = e.to_string();
                if !msg.contains("fuzz.clf") {
                    return Err(format!("error message does not name the file: {msg}"));
                }
                error = Some(msg);
                break;
            }
        }
    }
    if error.is_some() {
        if let Some(more) = reader.next() {
            return Err(format!("the iterator went on after an error: {more:?}"));
        }
    }
    if reader.stats().scans != scans {
        return Err(format!(
            "stats count {} scans but {scans} were yielded",
            reader.stats().scans
        ));
    }
    Ok(Reading { records, error })
}

/// Runs one input through the reader with `skip_bad_lines` false and true (default limits,
/// and every fourth input also tight limits) and checks:
/// - with skipping, plain text never ends in an error;
/// - without skipping, the records before the error are a prefix of the skipping reader's;
/// - every error names the file; the iterator ends after an error;
/// - `stats().scans` is the number of scans yielded; no scan has more than `max_beams` ranges;
/// - every eighth plain input reads the same when gzip-compressed.
fn check_log_input(bytes: &[u8]) -> Result<(), String> {
    let plain = !bytes.starts_with(&[0x1f, 0x8b]) && !bytes.starts_with(b"BZh");
    let tight = bytes.len().is_multiple_of(4);
    let base = if tight {
        ReaderOptions {
            max_line_bytes: 300,
            max_beams: 50,
            ..ReaderOptions::default()
        }
    } else {
        ReaderOptions::default()
    };
    let strict = read_to_end(bytes, &base)?;
    let skip_opts = ReaderOptions {
        skip_bad_lines: true,
        ..base.clone()
    };
    let skipping = read_to_end(bytes, &skip_opts)?;
    if plain {
        if let Some(e) = &skipping.error {
            return Err(format!("skip_bad_lines still failed on plain text: {e}"));
        }
    }
    let n = strict.records.len();
    if skipping.records.len() < n || skipping.records[..n] != strict.records[..] {
        return Err(format!(
            "the strict reader's {n} records are not a prefix of the skipping reader's {}",
            skipping.records.len()
        ));
    }
    if plain && bytes.len() % 8 == 3 {
        let gz = read_to_end(&gzip(bytes), &base)?;
        if gz.records != strict.records || gz.error.is_some() != strict.error.is_some() {
            return Err(format!(
                "gzip-compressed input read differently: {} vs {} records, error {:?} vs {:?}",
                gz.records.len(),
                n,
                gz.error,
                strict.error
            ));
        }
    }
    Ok(())
}

/// Makes one reader input from the corpus.
fn log_input(rng: &mut Pcg64Mcg, seeds: &[(String, Vec<u8>)], texts: &[Vec<u8>]) -> Vec<u8> {
    let i = rng.gen_range(0..seeds.len());
    let (name, bytes) = &seeds[i];
    let text = &texts[i];
    if name.ends_with(".gz") || name.ends_with(".bz2") {
        let recompress = if name.ends_with(".gz") { gzip } else { bzip2 };
        match rng.gen_range(0..4) {
            // Mutated text in a valid stream.
            0 | 1 => recompress(&mutate(rng, text, texts)),
            // Corrupt stream bytes (header, blocks, checksums, truncation).
            2 => {
                let mut data = bytes.clone();
                for _ in 0..rng.gen_range(1..=3) {
                    let len = data.len();
                    match rng.gen_range(0..3) {
                        0 if len > 0 => {
                            let at = rng.gen_range(0..len);
                            data[at] ^= 1 << rng.gen_range(0..8);
                        }
                        1 if len > 0 => data.truncate(rng.gen_range(0..len)),
                        _ => {
                            let at = rng.gen_range(0..=len);
                            data.insert(at, rng.gen());
                        }
                    }
                }
                data
            }
            // Two streams back to back, or a stream followed by garbage.
            _ => {
                let mut data = bytes.clone();
                if rng.gen() {
                    data.extend(recompress(&mutate(rng, text, texts)));
                } else {
                    data.extend_from_slice(&text[..text.len().min(100)]);
                }
                data
            }
        }
    } else {
        mutate(rng, text, texts)
    }
}

#[test]
fn every_seed_reads_without_error_and_has_records() {
    for (name, bytes) in corpus() {
        let reading = read_to_end(&bytes, &ReaderOptions::default()).unwrap();
        assert!(reading.error.is_none(), "{name}: {:?}", reading.error);
        assert!(
            reading.records.iter().any(|r| r.starts_with("Scan")),
            "{name} has no scan"
        );
        assert!(bytes.len() <= 8 << 10, "{name} is not small");
    }
}

#[test]
fn seeds_cover_every_message_type_and_compression() {
    let seeds = corpus();
    let texts: Vec<String> = seeds
        .iter()
        .map(|(_, b)| String::from_utf8(decompress(b)).unwrap())
        .collect();
    for word in [
        "FLASER ",
        "RLASER ",
        "ROBOTLASER1 ",
        "RAWLASER1 ",
        "ODOM ",
        "PARAM ",
        "#",
    ] {
        assert!(texts.iter().any(|t| t.contains(word)), "no seed has {word}");
    }
    assert!(seeds.iter().any(|(n, _)| n.ends_with(".gz")));
    assert!(seeds.iter().any(|(n, _)| n.ends_with(".bz2")));
}

#[test]
fn fuzz_carmen_reader_finds_no_panic_hang_or_runaway_allocation() {
    let seeds = corpus();
    let texts: Vec<Vec<u8>> = seeds.iter().map(|(_, b)| decompress(b)).collect();
    let worker = Worker::new(check_log_input);
    if replay("carmen_reader", &worker) {
        return;
    }
    // The seeds themselves first.
    for (_, bytes) in &seeds {
        worker.run("carmen_reader", bytes);
    }
    let (count, _) = fuzz_loop("carmen_reader", fuzz_seconds(), &worker, |rng| {
        log_input(rng, &seeds, &texts)
    });
    assert!(count > 0);
}

#[test]
fn the_allocation_bound_catches_a_large_allocation() {
    fn allocate(_: &[u8]) -> Result<(), String> {
        let v = vec![1u8; (MAX_PEAK_BYTES + 1) as usize];
        std::hint::black_box(&v);
        Ok(())
    }
    let worker = Worker::new(allocate);
    let result = catch_unwind(AssertUnwindSafe(|| worker.run(SELF_TEST, b"x")));
    let msg = panic_message(&result.unwrap_err());
    assert!(msg.contains("MiB of live heap"), "{msg}");
}

#[test]
fn the_driver_reports_a_panicking_input() {
    fn boom(input: &[u8]) -> Result<(), String> {
        assert!(input.is_empty(), "boom");
        Ok(())
    }
    let worker = Worker::new(boom);
    worker.run(SELF_TEST, b"");
    let result = catch_unwind(AssertUnwindSafe(|| worker.run(SELF_TEST, b"x")));
    let msg = panic_message(&result.unwrap_err());
    assert!(
        msg.contains("panicked: boom") && msg.contains("saved to"),
        "{msg}"
    );
}

// ---------------------------------------------------------------------------------------------
// The map_server loader target: an input is a YAML text and an image, joined by a separator.
// ---------------------------------------------------------------------------------------------

const MAP_SEPARATOR: &[u8] = b"\n=====IMAGE=====\n";

const MAP_YAML: &str = "image: map.pgm\nresolution: 0.05\norigin: [-1.25, 3.5, 0.0]\n\
                        negate: 0\noccupied_thresh: 0.65\nfree_thresh: 0.196\nmode: trinary\n";

/// Seeds: (YAML, image) pairs covering P5, P2, P6, 16-bit P5 and PNG.
fn map_seeds() -> Vec<(Vec<u8>, Vec<u8>)> {
    let mut p5 = b"P5\n# a comment\n8 6\n255\n".to_vec();
    p5.extend((0..48u32).map(|i| [0u8, 205, 254][(i % 3) as usize]));
    let p2 = b"P2\n4 2\n255\n0 205 254 255\n10 100 200 250\n".to_vec();
    let mut p6 = b"P6 3 2 255\n".to_vec();
    p6.extend((0..18u8).map(|i| i.wrapping_mul(37)));
    let mut p5_16 = b"P5 2 2 65535\n".to_vec();
    p5_16.extend([0, 0, 255, 255, 128, 0, 0, 1]);
    let png = {
        let img = image::GrayImage::from_raw(4, 3, (0..12).map(|i| (i * 21) as u8).collect())
            .expect("4x3 grey");
        let mut bytes = Vec::new();
        img.write_to(&mut Cursor::new(&mut bytes), image::ImageFormat::Png)
            .expect("png in memory");
        bytes
    };
    let yaml = MAP_YAML.as_bytes().to_vec();
    let png_yaml = MAP_YAML.replace("map.pgm", "map.png").into_bytes();
    let raw_yaml = MAP_YAML
        .replace("trinary", "raw")
        .replace("negate: 0", "negate: 1")
        .into_bytes();
    vec![
        (yaml.clone(), p5),
        (yaml.clone(), p2),
        (raw_yaml, p6),
        (yaml, p5_16),
        (png_yaml, png),
    ]
}

/// Writes the YAML and image of a map input (joined by [`MAP_SEPARATOR`]) into a fresh
/// temporary directory, the image as both `map.pgm` and `map.png`; returns the YAML's path.
fn write_map_input(input: &[u8]) -> Result<(tempfile::TempDir, PathBuf), String> {
    let split = input
        .windows(MAP_SEPARATOR.len())
        .position(|w| w == MAP_SEPARATOR)
        .unwrap_or(input.len());
    let yaml = &input[..split];
    let image = input.get(split + MAP_SEPARATOR.len()..).unwrap_or(&[]);
    let dir = tempfile::tempdir().map_err(|e| format!("tempdir: {e}"))?;
    let yaml_path = dir.path().join("map.yaml");
    std::fs::write(&yaml_path, yaml).map_err(|e| e.to_string())?;
    for name in ["map.pgm", "map.png"] {
        std::fs::write(dir.path().join(name), image).map_err(|e| e.to_string())?;
    }
    Ok((dir, yaml_path))
}

fn join_map_input(yaml: &[u8], image: &[u8]) -> Vec<u8> {
    let mut input = yaml.to_vec();
    input.extend_from_slice(MAP_SEPARATOR);
    input.extend_from_slice(image);
    input
}

/// Loads a map input and checks that a loaded map is consistent (cells = width × height,
/// both positive, a positive finite resolution) and that an error names one of the files.
fn check_map_input(input: &[u8]) -> Result<(), String> {
    let (_dir, yaml_path) = write_map_input(input)?;
    match load_map(&yaml_path) {
        Ok(map) => {
            if map.width == 0 || map.height == 0 || map.cells.len() != map.width * map.height {
                return Err(format!(
                    "loaded a {}×{} map holding {} cells",
                    map.width,
                    map.height,
                    map.cells.len()
                ));
            }
            if !(map.resolution_m.is_finite() && map.resolution_m > 0.0) {
                return Err(format!("loaded a map with resolution {}", map.resolution_m));
            }
            Ok(())
        }
        Err(e) => {
            // The error names the YAML, or the image the YAML points to.
            let msg = e.to_string();
            let dir = yaml_path.parent().unwrap_or(Path::new(""));
            let names_ours = msg.contains(&dir.display().to_string());
            let names_image = std::fs::read_to_string(&yaml_path)
                .ok()
                .and_then(|text| MapYaml::parse(&text, &yaml_path).ok())
                .is_some_and(|y| msg.contains(&y.image_path(&yaml_path).display().to_string()));
            if !names_ours && !names_image {
                return Err(format!("error names neither the YAML nor its image: {msg}"));
            }
            Ok(())
        }
    }
}

/// A PGM/PPM header with nasty dimensions and little or no pixel data.
fn nasty_pnm_header(rng: &mut Pcg64Mcg) -> Vec<u8> {
    let dims = [
        "0",
        "1",
        "2",
        "7",
        "65535",
        "65536",
        "10000",
        "100000000",
        "4294967295",
        "4294967296",
        "-1",
        "3e2",
        "x",
    ];
    let magic = pick(rng, &["P5", "P2", "P6", "P3", "P4", "P1", "P7", "p5"]);
    let mut out = format!(
        "{magic} {} {} {}\n",
        pick(rng, &dims),
        pick(rng, &dims),
        pick(rng, &["255", "65535", "0", "1", "65536", "256"])
    )
    .into_bytes();
    let n = rng.gen_range(0..64);
    out.extend((0..n).map(|_| rng.gen::<u8>()));
    out
}

fn map_input(rng: &mut Pcg64Mcg, seeds: &[(Vec<u8>, Vec<u8>)]) -> Vec<u8> {
    let (yaml, image) = pick(rng, seeds);
    let yamls: Vec<Vec<u8>> = seeds.iter().map(|(y, _)| y.clone()).collect();
    let (mut yaml, mut image) = (yaml.clone(), image.clone());
    match rng.gen_range(0..4) {
        0 => yaml = mutate(rng, &yaml, &yamls),
        1 => image = mutate(rng, &image, &[]),
        2 => image = nasty_pnm_header(rng),
        _ => {
            yaml = mutate(rng, &yaml, &yamls);
            image = mutate(rng, &image, &[]);
        }
    }
    join_map_input(&yaml, &image)
}

#[test]
fn every_map_seed_loads() {
    for (yaml, image) in map_seeds() {
        let (_dir, yaml_path) = write_map_input(&join_map_input(&yaml, &image)).unwrap();
        let map = load_map(&yaml_path).unwrap();
        assert!(map.width > 0 && map.height > 0);
    }
}

#[test]
fn fuzz_map_server_loader_finds_no_panic_hang_or_runaway_allocation() {
    let seeds = map_seeds();
    let worker = Worker::new(check_map_input);
    if replay("load_map", &worker) {
        return;
    }
    let (count, _) = fuzz_loop("load_map", fuzz_seconds(), &worker, |rng| {
        map_input(rng, &seeds)
    });
    assert!(count > 0);
}

#[test]
fn short_pgm_claiming_a_huge_raster_allocates_little() {
    // Regression: `load_map` allocated what the header claimed before reading the pixels: a
    // 25-byte file could cost 95 MiB (P5 1×1e8) or 700 MB (P6 1e8×1, 16-bit).
    for header in [
        &b"P5 1 100000000 65535\n\x01\x02"[..],
        b"P6 100000000 1 65535\n",
        b"P2 10000 10000 255\n0 1 2",
    ] {
        let (_dir, yaml) = write_map_input(&join_map_input(MAP_YAML.as_bytes(), header)).unwrap();
        let (result, peak) = with_peak(|| load_map(&yaml).map(|m| m.cells.len()));
        let msg = result.unwrap_err().to_string();
        assert!(msg.contains("truncated"), "{msg}");
        assert!(peak < 1 << 20, "{}: peak heap {peak} bytes", msg);
    }
}

// Named corrupt-map cases the export module's own tests do not spell out.

fn load_pair(yaml: &str, image: &[u8]) -> Result<gridslam::export::OccupancyImage, String> {
    let (_dir, path) = write_map_input(&join_map_input(yaml.as_bytes(), image)).unwrap();
    load_map(&path).map_err(|e| e.to_string())
}

const ONE_PIXEL: &[u8] = b"P5 1 1 255\n\x00";

#[test]
fn load_map_rejects_non_finite_resolution_and_origin() {
    for (from, to, key) in [
        ("resolution: 0.05", "resolution: nan", "resolution"),
        ("resolution: 0.05", "resolution: .inf", "resolution"),
        ("resolution: 0.05", "resolution: 1e400", "resolution"),
        ("[-1.25, 3.5, 0.0]", "[nan, 3.5, 0.0]", "origin"),
        ("[-1.25, 3.5, 0.0]", "[-1.25, -inf, 0.0]", "origin"),
        ("[-1.25, 3.5, 0.0]", "[-1.25, 3.5]", "origin"),
        ("[-1.25, 3.5, 0.0]", "[-1.25, 3.5, 0.0", "origin"),
    ] {
        let msg = load_pair(&MAP_YAML.replace(from, to), ONE_PIXEL).unwrap_err();
        assert!(msg.contains(key) && msg.contains("map.yaml"), "{to}: {msg}");
    }
}

#[test]
fn load_map_rejects_negative_or_garbage_pgm_dimensions() {
    for header in [
        &b"P5 -3 2 255\n\x00"[..],
        b"P5 3 2.5 255\n\x00",
        b"P5 3 2 -255\n\x00",
        b"P5\n",
    ] {
        let msg = load_pair(MAP_YAML, header).unwrap_err();
        assert!(msg.contains("map.pgm"), "{header:?}: {msg}");
    }
}

#[test]
fn load_map_of_an_image_path_that_is_a_directory_names_it() {
    let msg = load_pair(&MAP_YAML.replace("image: map.pgm", "image: ."), ONE_PIXEL).unwrap_err();
    assert!(msg.contains("/."), "{msg}");
}

#[test]
fn load_map_ignores_bytes_after_the_raster() {
    let mut pgm = ONE_PIXEL.to_vec();
    pgm.extend_from_slice(b"trailing garbage");
    let map = load_pair(MAP_YAML, &pgm).unwrap();
    assert_eq!((map.width, map.height), (1, 1));
}

// ---------------------------------------------------------------------------------------------
// The ROS bag readers.
// ---------------------------------------------------------------------------------------------

fn bag_seeds() -> Vec<Vec<u8>> {
    let data = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data");
    let mut seeds: Vec<Vec<u8>> = [
        "tiny_none.bag",
        "tiny_bz2.bag",
        "tiny_lz4.bag",
        "tiny_mcap/tiny_mcap.mcap",
        "tiny_db3/tiny_db3.db3",
    ]
    .iter()
    .map(|f| std::fs::read(data.join(f)).expect("bag seed"))
    .collect();
    let (scans, _, _) = read_log(
        &data.join("tiny_mcap"),
        &ReaderOptions::default(),
        &BagOptions::default(),
    )
    .expect("tiny MCAP reads");
    seeds.push(write_mcap(&scans[..3]).expect("MCAP written"));
    seeds
}

/// Reads `bytes` as a bag file, strictly and skipping bad messages. Contracts: a read that
/// succeeds has scans and counts them; an error names the file; what the strict read gives,
/// the skipping read gives too.
fn check_bag_input(bytes: &[u8]) -> Result<(), String> {
    let dir = tempfile::tempdir().map_err(|e| e.to_string())?;
    let path = dir.path().join("input.bag");
    std::fs::write(&path, bytes).map_err(|e| e.to_string())?;
    let mut results = Vec::new();
    for skip in [false, true] {
        let opts = ReaderOptions {
            skip_bad_lines: skip,
            ..ReaderOptions::default()
        };
        let r = read_log(&path, &opts, &BagOptions::default());
        match &r {
            Ok((scans, _, stats)) => {
                if scans.is_empty() || stats.scans != scans.len() as u64 {
                    return Err(format!(
                        "{} scans but stats say {}",
                        scans.len(),
                        stats.scans
                    ));
                }
            }
            Err(e) => {
                if !e.to_string().contains("input.bag") {
                    return Err(format!("error does not name the file: {e}"));
                }
            }
        }
        // Compared as text: NaN ranges are equal there.
        results.push(r.map(|(scans, _, _)| format!("{scans:?}")).ok());
    }
    if let (Some(strict), skipping) = (&results[0], &results[1]) {
        if skipping.as_ref() != Some(strict) {
            return Err("the skipping read differs from a successful strict read".into());
        }
    }
    Ok(())
}

#[test]
fn every_bag_seed_reads() {
    for seed in bag_seeds() {
        check_bag_input(&seed).unwrap();
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("seed.bag");
        std::fs::write(&path, &seed).unwrap();
        let (scans, _, _) =
            read_log(&path, &ReaderOptions::default(), &BagOptions::default()).unwrap();
        assert!(scans.len() >= 3);
    }
}

#[test]
fn fuzz_bag_readers_find_no_panic_hang_or_runaway_allocation() {
    let seeds = bag_seeds();
    let worker = Worker::new(check_bag_input);
    if replay("bag_reader", &worker) {
        return;
    }
    let (count, _) = fuzz_loop("bag_reader", fuzz_seconds(), &worker, |rng| {
        let seed = pick(rng, &seeds);
        if rng.gen_bool(0.1) {
            let mut cut = seed.clone();
            cut.truncate(rng.gen_range(0..seed.len()));
            cut
        } else {
            mutate(rng, seed, &[])
        }
    });
    assert!(count > 0);
}

#[test]
fn mcap_inputs_the_fuzzer_found_are_errors_not_gigabytes_or_panics() {
    // Regressions: a 6 kB MCAP whose record announced a string of ~1.5 GB (the mcap crate's
    // parser allocated it), and one whose uncompressed chunk held a record running past the
    // chunk (the crate's reader underflowed a counter and panicked in a debug build).
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fuzz_regressions");
    for name in [
        "mcap_huge_string_length.mcap",
        "mcap_record_past_its_chunk.mcap",
    ] {
        let bytes = std::fs::read(dir.join(name)).unwrap();
        let (result, peak) = with_peak(|| check_bag_input(&bytes));
        result.unwrap();
        assert!(peak < MAX_PEAK_BYTES, "{name}: {} MiB", peak >> 20);
        let err = read_log(
            &dir.join(name),
            &ReaderOptions::default(),
            &BagOptions::default(),
        );
        assert!(err.is_err(), "{name} read as a bag");
    }
}
