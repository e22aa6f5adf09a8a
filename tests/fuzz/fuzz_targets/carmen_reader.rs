//! libFuzzer target: any bytes, as a CARMEN log (plain, gzip or bzip2 by magic bytes), read to
//! the end by `CarmenReader` with `skip_bad_lines` false and true. It must not panic; the
//! records the strict reader gives before its error must be a prefix of the skipping reader's,
//! and with skipping plain text must never end in an error. Time and memory are bounded by
//! libFuzzer's `-timeout` and `-malloc_limit_mb` (see the README).
#![no_main]

use gridslam::log::{decompressing_reader, CarmenReader, ReaderOptions, Record};
use libfuzzer_sys::fuzz_target;
use std::io::Cursor;

/// `Debug` forms of the records read (so NaN ranges compare equal) and whether it ended in an
/// error.
fn read(data: &[u8], opts: &ReaderOptions) -> (Vec<String>, bool) {
    let (input, _) = decompressing_reader(Cursor::new(data.to_vec())).expect("in memory");
    let mut reader = CarmenReader::new(input, "fuzz.clf", opts.clone());
    let mut records = Vec::new();
    let mut failed = false;
    let mut scans = 0u64;
    for item in reader.by_ref() {
        match item {
            Ok(record) => {
                if let Record::Scan(s) = &record {
                    scans += 1;
                    assert!(s.ranges.len() <= opts.max_beams);
                }
                records.push(format!("{record:?}"));
            }
            Err(e) => {
                assert!(e.to_string().contains("fuzz.clf"), "{e}");
                failed = true;
                break;
            }
        }
    }
    if failed {
        assert!(
            reader.next().is_none(),
            "the iterator went on after an error"
        );
    }
    assert_eq!(reader.stats().scans, scans);
    (records, failed)
}

fuzz_target!(|data: &[u8]| {
    let plain = !data.starts_with(&[0x1f, 0x8b]) && !data.starts_with(b"BZh");
    let base = if data.len() % 4 == 0 {
        ReaderOptions {
            max_line_bytes: 300,
            max_beams: 50,
            ..ReaderOptions::default()
        }
    } else {
        ReaderOptions::default()
    };
    let (strict, _) = read(data, &base);
    let skip = ReaderOptions {
        skip_bad_lines: true,
        ..base
    };
    let (skipping, skip_failed) = read(data, &skip);
    assert!(
        !(plain && skip_failed),
        "skip_bad_lines failed on plain text"
    );
    assert!(
        skipping.len() >= strict.len() && skipping[..strict.len()] == strict[..],
        "strict records are not a prefix of the skipping reader's"
    );
});
