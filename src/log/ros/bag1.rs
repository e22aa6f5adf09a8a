//! ROS 1 bags (format 2.0; chunks uncompressed, bz2 or lz4), read with the `rosbag` crate.
//!
//! Before the crate sees the file, its record structure is checked here (the crate indexes its
//! memory map with the header's `index_pos` unchecked, and allocates a chunk's announced
//! decompressed size): every record must lie inside the file, the index must be where the
//! header says (a bag whose recording was cut off has `index_pos = 0`: `rosbag reindex`
//! repairs it), and a chunk may announce at most [`MAX_CHUNK_EXPANSION`] times its compressed
//! size plus 1 MiB.

use super::error::RosError;
use super::source::BagMessage;
use super::wire::Encoding;
use rosbag::{ChunkRecord, MessageRecord, RosBag};
use std::collections::HashMap;
use std::path::Path;

/// First bytes of a ROS 1 bag.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Largest decompressed chunk accepted, as a multiple of its compressed size (plus 1 MiB).
const MAX_CHUNK_EXPANSION: u64 = 100;

const OP_BAG_HEADER: u8 = 0x03;
const OP_CHUNK: u8 = 0x05;

fn corrupt(file: &str, detail: String) -> RosError {
    RosError::Corrupt {
        file: file.to_string(),
        format: "ROS 1 bag",
        detail,
    }
}

/// One record's header fields and data.
struct RawRecord<'a> {
    fields: Vec<(&'a [u8], &'a [u8])>,
    data_len: u64,
    end: u64,
}

fn u32_at(bytes: &[u8], pos: u64) -> Option<u32> {
    let p = usize::try_from(pos).ok()?;
    let b = bytes.get(p..p.checked_add(4)?)?;
    Some(u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
}

fn record_at(bytes: &[u8], pos: u64) -> Option<RawRecord<'_>> {
    let header_len = u64::from(u32_at(bytes, pos)?);
    let header_start = pos + 4;
    let header_end = header_start + header_len;
    let data_len = u64::from(u32_at(bytes, header_end)?);
    let end = header_end + 4 + data_len;
    if end > bytes.len() as u64 {
        return None;
    }
    let header = bytes.get(header_start as usize..header_end as usize)?;
    let mut fields = Vec::new();
    let mut p = 0u64;
    while p < header_len {
        let n = u64::from(u32_at(header, p)?);
        let field = header.get((p + 4) as usize..(p + 4 + n) as usize)?;
        let eq = field.iter().position(|&b| b == b'=')?;
        fields.push((&field[..eq], &field[eq + 1..]));
        p += 4 + n;
    }
    Some(RawRecord {
        fields,
        data_len,
        end,
    })
}

impl RawRecord<'_> {
    fn field(&self, name: &[u8]) -> Option<&[u8]> {
        self.fields
            .iter()
            .find(|(n, _)| *n == name)
            .map(|(_, v)| *v)
    }
    fn op(&self) -> Option<u8> {
        self.field(b"op").and_then(|v| v.first().copied())
    }
}

/// Checks what the `rosbag` crate takes on trust (see the module docs).
fn check_structure(file: &str, bytes: &[u8]) -> Result<(), RosError> {
    if !bytes.starts_with(MAGIC) {
        return Err(corrupt(file, "no '#ROSBAG V2.0' line at the start".into()));
    }
    let truncated = || corrupt(file, "the bag header record is truncated".into());
    let head = record_at(bytes, MAGIC.len() as u64).ok_or_else(truncated)?;
    if head.op() != Some(OP_BAG_HEADER) {
        return Err(corrupt(file, "the first record is not a bag header".into()));
    }
    let index_pos = head
        .field(b"index_pos")
        .and_then(|v| <[u8; 8]>::try_from(v).ok())
        .map(u64::from_le_bytes)
        .ok_or_else(truncated)?;
    let len = bytes.len() as u64;
    if index_pos == 0 {
        return Err(corrupt(
            file,
            "the bag has no index (its recording was probably cut off); repair it with \
             `rosbag reindex`"
                .into(),
        ));
    }
    if index_pos < head.end || index_pos > len {
        return Err(corrupt(
            file,
            format!(
                "the header puts the index at byte {index_pos} but the file has {len} bytes: \
                 the file is truncated (`rosbag reindex` may repair it)"
            ),
        ));
    }
    let mut pos = head.end;
    let mut chunk = 0u64;
    while pos < index_pos {
        let rec = record_at(bytes, pos).ok_or_else(|| {
            corrupt(
                file,
                format!("record at byte {pos} runs past the end of the file"),
            )
        })?;
        if rec.op() == Some(OP_CHUNK) {
            chunk += 1;
            let size = rec
                .field(b"size")
                .and_then(|v| <[u8; 4]>::try_from(v).ok())
                .map(u32::from_le_bytes)
                .unwrap_or(0);
            let limit = (1 << 20) + MAX_CHUNK_EXPANSION * rec.data_len;
            if u64::from(size) > limit {
                return Err(corrupt(
                    file,
                    format!(
                        "chunk {chunk} at byte {pos} announces {size} bytes decompressed from \
                         {}, more than {MAX_CHUNK_EXPANSION}x: its header is corrupt",
                        rec.data_len
                    ),
                ));
            }
        }
        pos = rec.end;
    }
    Ok(())
}

/// Calls `visit` with every message of the bag at `path`, in file order.
pub(crate) fn read(
    path: &Path,
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), RosError>,
) -> Result<(), RosError> {
    let open = |source| RosError::Open {
        file: file.to_string(),
        source,
    };
    let bytes = std::fs::read(path).map_err(open)?;
    check_structure(file, &bytes)?;
    drop(bytes);
    let bag = RosBag::new(path).map_err(open)?;
    for record in bag.index_records() {
        record.map_err(|e| {
            corrupt(
                file,
                format!("its index section (after the messages) is truncated or corrupt ({e}); `rosbag reindex` rebuilds it"),
            )
        })?;
    }
    let mut connections: HashMap<u32, (String, String)> = HashMap::new();
    for (chunk_no, record) in bag.chunk_records().enumerate() {
        let bad_chunk = |e: rosbag::Error| corrupt(file, format!("chunk {}: {e}", chunk_no + 1));
        let ChunkRecord::Chunk(chunk) = record.map_err(bad_chunk)? else {
            continue;
        };
        for msg in chunk.messages() {
            match msg.map_err(bad_chunk)? {
                MessageRecord::Connection(c) => {
                    connections.insert(c.id, (c.topic.to_string(), c.tp.to_string()));
                }
                MessageRecord::MessageData(m) => {
                    let (topic, type_name) = connections.get(&m.conn_id).ok_or_else(|| {
                        corrupt(
                            file,
                            format!(
                                "chunk {}: a message of connection {} that was never declared",
                                chunk_no + 1,
                                m.conn_id
                            ),
                        )
                    })?;
                    visit(BagMessage {
                        topic,
                        type_name,
                        encoding: Encoding::Ros1,
                        log_time_ns: m.time,
                        data: m.data,
                    })?;
                }
            }
        }
    }
    Ok(())
}
