//! ROS 2 MCAP files (chunks uncompressed, zstd or lz4), framed and decompressed by the `mcap`
//! crate's sans-io `LinearReader`, which checks every record length against its limit and
//! decompresses chunks incrementally.
//!
//! The three record bodies gridslam needs (Schema, Channel, Message) are decoded here with
//! every length checked against the record: the crate's own record parser allocates a
//! string's announced length first (the fuzz harness found a 6 kB file costing 1.5 GB).
//! Other records (header, indexes, attachments, metadata, summary) are skipped unparsed.

use super::error::RosError;
use super::messages::MessageKind;
use super::source::BagMessage;
use super::wire::Encoding;
use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::path::Path;

/// First bytes of an MCAP file.
pub const MAGIC: &[u8] = b"\x89MCAP0\r\n";

const OP_FOOTER: u8 = 0x02;
const OP_SCHEMA: u8 = 0x03;
const OP_CHUNK: u8 = 0x06;
const OP_CHANNEL: u8 = 0x04;
const OP_MESSAGE: u8 = 0x05;

/// Longest record accepted (decompressed chunks included): 100 times the file, at least 16 MiB.
fn record_length_limit(file_len: usize) -> usize {
    file_len.saturating_mul(100).max(16 << 20)
}

/// A bounds-checked cursor over one record body (little endian).
struct Body<'a> {
    data: &'a [u8],
    pos: usize,
}

impl<'a> Body<'a> {
    fn bytes(&mut self, n: usize) -> Option<&'a [u8]> {
        let end = self.pos.checked_add(n)?;
        let b = self.data.get(self.pos..end)?;
        self.pos = end;
        Some(b)
    }
    fn u16(&mut self) -> Option<u16> {
        self.bytes(2).map(|b| u16::from_le_bytes([b[0], b[1]]))
    }
    fn u32(&mut self) -> Option<u32> {
        self.bytes(4)
            .map(|b| u32::from_le_bytes([b[0], b[1], b[2], b[3]]))
    }
    fn u64(&mut self) -> Option<u64> {
        let b = self.bytes(8)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(b);
        Some(u64::from_le_bytes(a))
    }
    fn string(&mut self) -> Option<String> {
        let n = self.u32()? as usize;
        std::str::from_utf8(self.bytes(n)?).ok().map(str::to_string)
    }
    fn rest(&mut self) -> &'a [u8] {
        let r = self.data.get(self.pos..).unwrap_or(&[]);
        self.pos = self.data.len();
        r
    }
}

struct Channel {
    topic: String,
    type_name: String,
    encoding: Option<Encoding>,
    encoding_name: String,
}

/// Checks that the records inside every uncompressed chunk end inside it (the crate's reader
/// underflows a counter on one that does not, found by the fuzz harness). Records that run
/// past the file are left to the crate, which reports them.
fn check_uncompressed_chunks(bytes: &[u8]) -> Result<(), String> {
    let u64_at = |b: &[u8], at: usize| -> Option<u64> {
        let s = b.get(at..at.checked_add(8)?)?;
        let mut a = [0u8; 8];
        a.copy_from_slice(s);
        Some(u64::from_le_bytes(a))
    };
    let mut pos = MAGIC.len();
    while let (Some(&op), Some(len)) = (bytes.get(pos), u64_at(bytes, pos + 1)) {
        let start = pos + 9;
        let Some(body) = usize::try_from(len)
            .ok()
            .and_then(|l| start.checked_add(l))
            .and_then(|end| bytes.get(start..end))
        else {
            return Ok(());
        };
        if op == OP_FOOTER {
            return Ok(());
        }
        if op == OP_CHUNK {
            let bad = |what: &str| format!("the chunk at byte {pos} {what}");
            let mut b = Body {
                data: body,
                pos: 28,
            };
            let compression = b.u32().and_then(|n| b.bytes(n as usize));
            let records = b.u64().and_then(|n| b.bytes(usize::try_from(n).ok()?));
            let (Some(compression), Some(records)) = (compression, records) else {
                return Err(bad("has a header longer than itself"));
            };
            if compression.is_empty() {
                let mut at = 0usize;
                while at < records.len() {
                    let inner = u64_at(records, at + 1)
                        .and_then(|l| usize::try_from(l).ok())
                        .and_then(|l| (at + 9).checked_add(l))
                        .filter(|&end| end <= records.len());
                    at = inner.ok_or_else(|| {
                        bad(&format!(
                            "holds a record at offset {at} that runs past the chunk"
                        ))
                    })?;
                }
            }
        }
        pos = start + body.len();
    }
    Ok(())
}

/// Calls `visit` with every message of the MCAP file at `path`, in file order.
pub(crate) fn read(
    path: &Path,
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), RosError>,
) -> Result<(), RosError> {
    let bytes = std::fs::read(path).map_err(|source| RosError::Open {
        file: file.to_string(),
        source,
    })?;
    read_bytes(&bytes, file, visit)
}

/// As [`read`], from the file's bytes.
pub(crate) fn read_bytes(
    bytes: &[u8],
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), RosError>,
) -> Result<(), RosError> {
    let corrupt = |detail: String| RosError::Corrupt {
        file: file.to_string(),
        format: "MCAP",
        detail,
    };
    check_uncompressed_chunks(bytes).map_err(corrupt)?;
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default().with_record_length_limit(record_length_limit(bytes.len())),
    );
    let mut rest = bytes;
    let mut schemas: HashMap<u16, String> = HashMap::new();
    let mut channels: HashMap<u16, Channel> = HashMap::new();
    let mut n = 0u64;
    while let Some(event) = reader.next_event() {
        let event = event.map_err(|e| {
            corrupt(format!(
                "after {n} messages: {e} (a file cut off during recording ends like this; \
                 `mcap recover` can repair it)"
            ))
        })?;
        let (opcode, data) = match event {
            LinearReadEvent::ReadRequest(need) => {
                let len = need.min(rest.len());
                reader.insert(len).copy_from_slice(&rest[..len]);
                reader.notify_read(len);
                rest = &rest[len..];
                continue;
            }
            LinearReadEvent::Record { opcode, data } => (opcode, data),
        };
        let mut body = Body { data, pos: 0 };
        let bad = |what: &str| corrupt(format!("a {what} record after message {n} is malformed"));
        match opcode {
            OP_SCHEMA => {
                let id = body.u16().ok_or_else(|| bad("schema"))?;
                let name = body.string().ok_or_else(|| bad("schema"))?;
                schemas.insert(id, name);
            }
            OP_CHANNEL => {
                let parse = |b: &mut Body<'_>| Some((b.u16()?, b.u16()?, b.string()?, b.string()?));
                let (id, schema_id, topic, encoding_name) =
                    parse(&mut body).ok_or_else(|| bad("channel"))?;
                let type_name = schemas.get(&schema_id).cloned().unwrap_or_default();
                let encoding = match encoding_name.as_str() {
                    "cdr" => Some(Encoding::Cdr),
                    "ros1" => Some(Encoding::Ros1),
                    _ => None,
                };
                channels.insert(
                    id,
                    Channel {
                        topic,
                        type_name,
                        encoding,
                        encoding_name,
                    },
                );
            }
            OP_MESSAGE => {
                let parse = |b: &mut Body<'_>| Some((b.u16()?, b.u32()?, b.u64()?, b.u64()?));
                let (channel_id, _sequence, log_time, _publish) =
                    parse(&mut body).ok_or_else(|| bad("message"))?;
                n += 1;
                let c = channels.get(&channel_id).ok_or_else(|| {
                    corrupt(format!(
                        "message {n} is on channel {channel_id}, which was never declared"
                    ))
                })?;
                let encoding = match c.encoding {
                    Some(e) => e,
                    None if MessageKind::of(&c.type_name) == MessageKind::Other => Encoding::Cdr,
                    None => {
                        return Err(corrupt(format!(
                            "topic '{}' has message encoding '{}'; gridslam reads 'cdr' and 'ros1'",
                            c.topic, c.encoding_name
                        )))
                    }
                };
                visit(BagMessage {
                    topic: &c.topic,
                    type_name: &c.type_name,
                    encoding,
                    log_time_ns: log_time,
                    data: body.rest(),
                })?;
            }
            _ => {}
        }
    }
    Ok(())
}
