//! The MCAP and ROS 1 readers read from a `Read + Seek` as they go: the first message comes
//! after a small part of the file has been read, and the whole read takes the file about
//! once (record headers checked first, then the records), not a copy of it in memory.

use super::source::BagMessage;
use super::{bag1, mcap, McapWriter, RosError};
use crate::geometry::Pose2;
use crate::log::record::{LaserGeometry, Scan, ScanSource};
use std::cell::Cell;
use std::io::{self, Cursor, Read, Seek, SeekFrom};
use std::rc::Rc;

/// A reader over bytes that counts what was read through it (seeks read nothing).
struct Counting {
    inner: Cursor<Vec<u8>>,
    read: Rc<Cell<u64>>,
}

impl Read for Counting {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        let n = self.inner.read(buf)?;
        self.read.set(self.read.get() + n as u64);
        Ok(n)
    }
}

impl Seek for Counting {
    fn seek(&mut self, pos: SeekFrom) -> io::Result<u64> {
        self.inner.seek(pos)
    }
}

/// A reader's `read_from`, on counted bytes.
type ReadFrom = fn(
    Counting,
    u64,
    &str,
    &mut dyn FnMut(BagMessage<'_>) -> Result<(), RosError>,
) -> Result<(), RosError>;

/// Reads `bytes` with `read_from`; the bytes read when the first message came, the bytes
/// read in all, and the number of messages.
fn read_counting(bytes: Vec<u8>, read_from: ReadFrom) -> (u64, u64, u64) {
    let read = Rc::new(Cell::new(0));
    let len = bytes.len() as u64;
    let input = Counting {
        inner: Cursor::new(bytes),
        read: Rc::clone(&read),
    };
    let mut at_first = None;
    let mut messages = 0;
    read_from(input, len, "counted", &mut |_m| {
        at_first.get_or_insert(read.get());
        messages += 1;
        Ok(())
    })
    .unwrap();
    (at_first.unwrap_or(u64::MAX), read.get(), messages)
}

/// A scan of 1,081 beams whose ranges differ from scan to scan (so chunks compress little).
fn scan(i: usize) -> Scan {
    let mut state = (i as u64 + 1).wrapping_mul(0x9e37_79b9_7f4a_7c15);
    let ranges = (0..1081)
        .map(|_| {
            state ^= state << 13;
            state ^= state >> 7;
            state ^= state << 17;
            0.5 + (state % 10_000) as f64 / 1000.0
        })
        .collect();
    Scan {
        ranges,
        geometry: LaserGeometry {
            start_angle_rad: -std::f64::consts::FRAC_PI_2,
            angle_increment_rad: std::f64::consts::PI / 1080.0,
            max_range_m: 30.0,
        },
        laser_offset: Pose2::IDENTITY,
        odometry: Pose2::new(i as f64 * 0.01, 0.0, 0.0),
        timestamp_s: 100.0 + i as f64 * 0.025,
        logger_timestamp_s: 100.0 + i as f64 * 0.025,
        host: "h".into(),
        source: ScanSource::LaserScan,
        line: i as u64 + 1,
    }
}

#[test]
fn mcap_reading_takes_the_file_as_it_goes_not_whole() {
    let mut w = McapWriter::new(Cursor::new(Vec::new())).unwrap();
    for i in 0..2000 {
        w.write_scan(&scan(i)).unwrap();
    }
    let bytes = w.finish().unwrap().into_inner();
    let len = bytes.len() as u64;
    assert!(len > 4 << 20, "the test needs several chunks: {len} bytes");
    let (at_first, total, messages) = read_counting(bytes, mcap::read_from);
    // A scan, its odometry and its /tf transform, and one /tf_static.
    assert_eq!(messages, 3 * 2000 + 1);
    assert!(
        at_first < len / 3,
        "{at_first} of {len} bytes read before the first message"
    );
    assert!(
        total < len + len / 2,
        "{total} bytes read for a file of {len}"
    );
}

/// ROS 1 `name=value` fields, each length-prefixed.
fn fields(fields: &[(&str, &[u8])]) -> Vec<u8> {
    let mut out = Vec::new();
    for (name, value) in fields {
        let field = [name.as_bytes(), b"=", value].concat();
        out.extend((field.len() as u32).to_le_bytes());
        out.extend(field);
    }
    out
}

/// One ROS 1 record: header fields, then data.
fn record(header: &[(&str, &[u8])], data: &[u8]) -> Vec<u8> {
    let header = fields(header);
    let mut out = (header.len() as u32).to_le_bytes().to_vec();
    out.extend(header);
    out.extend((data.len() as u32).to_le_bytes());
    out.extend(data);
    out
}

/// A ROS 1 bag of `chunks` uncompressed chunks of `per_chunk` messages of `size` bytes each,
/// on one connection.
fn ros1_bag(chunks: usize, per_chunk: usize, size: usize) -> Vec<u8> {
    let conn = 0u32.to_le_bytes();
    let connection = record(
        &[("op", &[0x07]), ("conn", &conn), ("topic", b"/data")],
        &fields(&[
            ("topic", b"/data"),
            ("type", b"std_msgs/ByteMultiArray"),
            ("md5sum", b"70ea476cbcfd65ac2f68f3cda1e891fe"),
            ("message_definition", b"uint8[] data"),
        ]),
    );
    let header_len = 4096;
    let mut body = Vec::new();
    let mut chunk_info = Vec::new();
    for c in 0..chunks {
        let mut records = connection.clone();
        for m in 0..per_chunk {
            let mut time = ((c * per_chunk + m) as u32).to_le_bytes().to_vec();
            time.extend(0u32.to_le_bytes());
            let data: Vec<u8> = (0..size).map(|k| (k * 31 + m) as u8).collect();
            records.extend(record(
                &[("op", &[0x02]), ("conn", &conn), ("time", &time)],
                &data,
            ));
        }
        let pos = (bag1::MAGIC.len() + header_len + body.len()) as u64;
        body.extend(record(
            &[
                ("op", &[0x05]),
                ("compression", b"none"),
                ("size", &(records.len() as u32).to_le_bytes()),
            ],
            &records,
        ));
        body.extend(record(
            &[
                ("op", &[0x04]),
                ("ver", &1u32.to_le_bytes()),
                ("conn", &conn),
                ("count", &0u32.to_le_bytes()),
            ],
            &[],
        ));
        let time = [0u8; 8];
        chunk_info.extend(record(
            &[
                ("op", &[0x06]),
                ("ver", &1u32.to_le_bytes()),
                ("chunk_pos", &pos.to_le_bytes()),
                ("start_time", &time),
                ("end_time", &time),
                ("count", &1u32.to_le_bytes()),
            ],
            &[conn, (per_chunk as u32).to_le_bytes()].concat(),
        ));
    }
    let index_pos = (bag1::MAGIC.len() + header_len + body.len()) as u64;
    let mut head = record(
        &[
            ("op", &[0x03]),
            ("index_pos", &index_pos.to_le_bytes()),
            ("conn_count", &1u32.to_le_bytes()),
            ("chunk_count", &(chunks as u32).to_le_bytes()),
        ],
        &[],
    );
    // The bag header is padded to 4096 bytes, as rosbag writes it.
    let pad = header_len - head.len();
    head.truncate(head.len() - 4);
    head.extend((pad as u32).to_le_bytes());
    head.extend(vec![b' '; pad]);
    let mut bag = bag1::MAGIC.to_vec();
    bag.extend(head);
    bag.extend(body);
    bag.extend(connection);
    bag.extend(chunk_info);
    bag
}

#[test]
fn ros1_reading_takes_the_file_chunk_by_chunk_not_whole() {
    let bytes = ros1_bag(20, 50, 4000);
    let len = bytes.len() as u64;
    let (at_first, total, messages) = read_counting(bytes.clone(), bag1::read_from);
    assert_eq!(messages, 20 * 50);
    assert!(
        at_first < len / 5,
        "{at_first} of {len} bytes read before the first message"
    );
    assert!(
        total < len + len / 2,
        "{total} bytes read for a file of {len}"
    );
    // The hand-made bag is one the checks accept; cut it and they do not.
    let cut = bytes[..bytes.len() - 10].to_vec();
    let err = bag1::read_from(Cursor::new(cut), len - 10, "cut.bag", &mut |_m| {
        Ok::<(), RosError>(())
    })
    .unwrap_err();
    assert!(err.to_string().contains("cut.bag"), "{err}");
}
