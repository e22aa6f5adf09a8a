//! libFuzzer target: any bytes, as a ROS bag file (ROS 1, MCAP or SQLite, told by the magic
//! bytes), read by `read_log` with `skip_bad_lines` false and true. It must not panic; an error
//! must name the file; a successful read must count its scans; what a strict read gives, the
//! skipping read gives too. Seeds: the small bags in `tests/data/` (`tiny_*`).
#![no_main]

use gridslam::log::ros::BagOptions;
use gridslam::log::{read_log, ReaderOptions};
use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let dir = tempfile::tempdir().expect("temporary directory");
    let path = dir.path().join("fuzz.bag");
    std::fs::write(&path, data).expect("write the input");
    let mut results = Vec::new();
    for skip in [false, true] {
        let opts = ReaderOptions {
            skip_bad_lines: skip,
            ..ReaderOptions::default()
        };
        match read_log(&path, &opts, &BagOptions::default()) {
            Ok((scans, _, stats)) => {
                assert!(!scans.is_empty());
                assert_eq!(stats.scans, scans.len() as u64);
                results.push(Some(format!("{scans:?}")));
            }
            Err(e) => {
                assert!(e.to_string().contains("fuzz.bag"), "{e}");
                results.push(None);
            }
        }
    }
    if results[0].is_some() {
        assert_eq!(results[0], results[1], "skipping changed a successful read");
    }
});
