//! ROS 2 MCAP files (chunks uncompressed, zstd or lz4), read from a `Read + Seek` and framed
//! and decompressed by the `mcap` crate's sans-io `LinearReader`, which checks every record
//! length against its limit and decompresses chunks incrementally: memory is a read buffer and
//! a record (or a chunk's decompression window), never the file.
//!
//! The three record bodies gridslam needs (Schema, Channel, Message) are decoded here with
//! every length checked against the record: the crate's own record parser allocates a
//! string's announced length first (the fuzz harness found a 6 kB file costing 1.5 GB).
//! Other records (header, indexes, attachments, metadata, summary) are skipped unparsed.

use super::error::RosError;
use super::messages::MessageKind;
use super::source::BagMessage;
use super::wire::Encoding;
use crate::log::input::read_prefix as read_up_to;
use ::mcap::sans_io::{LinearReadEvent, LinearReader, LinearReaderOptions};
use std::collections::HashMap;
use std::io::{self, BufReader, Read, Seek, SeekFrom};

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

/// Read buffer of the file while reading the records.
const BUFFER_BYTES: usize = 1 << 16;

/// Read buffer while checking the chunks: record headers are small, and the data between
/// them is skipped.
const HEADER_BUFFER_BYTES: usize = 4096;

/// A little-endian `u64` at `at` in `b`.
fn u64_at(b: &[u8], at: usize) -> Option<u64> {
    let s = b.get(at..at.checked_add(8)?)?;
    let mut a = [0u8; 8];
    a.copy_from_slice(s);
    Some(u64::from_le_bytes(a))
}

/// Moves `r` to byte `pos`, keeping its buffer when it holds it.
fn seek_to<R: Read + Seek>(r: &mut BufReader<R>, pos: u64) -> io::Result<()> {
    let at = r.stream_position()?;
    match i64::try_from(pos.wrapping_sub(at)) {
        Ok(ahead) if pos >= at => r.seek_relative(ahead),
        _ => r.seek(SeekFrom::Start(pos)).map(drop),
    }
}

/// Checks that the records inside every uncompressed chunk end inside it (the crate's reader
/// underflows a counter on one that does not, found by the fuzz harness), reading only record
/// headers: the top-level records' opcodes and lengths, a chunk's header, and the headers of
/// an uncompressed chunk's records. Records that run past the file are left to the crate,
/// which reports them. `Ok(Err(detail))` is a corrupt file.
fn check_uncompressed_chunks<R: Read + Seek>(
    r: &mut BufReader<R>,
    len: u64,
) -> io::Result<Result<(), String>> {
    let mut pos = MAGIC.len() as u64;
    // opcode and length of a record, and (for a chunk) its header up to the records' length
    let mut head = [0u8; 9 + 32];
    loop {
        seek_to(r, pos)?;
        let got = read_up_to(r, &mut head[..9])?;
        let (Some(&op), Some(body_len)) = (head.first(), u64_at(&head[..got], 1)) else {
            return Ok(Ok(()));
        };
        let start = pos + 9;
        let Some(end) = start.checked_add(body_len).filter(|&e| e <= len) else {
            return Ok(Ok(()));
        };
        if op == OP_FOOTER {
            return Ok(Ok(()));
        }
        if op == OP_CHUNK {
            let bad = |what: &str| Ok(Err(format!("the chunk at byte {pos} {what}")));
            // start and end time, uncompressed size and CRC, then the compression's length
            let fixed = read_up_to(r, &mut head[9..9 + 32])?;
            let compression_len = head
                .get(9 + 28..9 + 32)
                .filter(|_| fixed == 32)
                .map(|b| u64::from(u32::from_le_bytes([b[0], b[1], b[2], b[3]])));
            let Some(compression_len) = compression_len.filter(|n| 32 + n + 8 <= body_len) else {
                return bad("has a header longer than itself");
            };
            let mut compression = vec![0u8; compression_len as usize];
            r.read_exact(&mut compression)?;
            let mut records_len = [0u8; 8];
            r.read_exact(&mut records_len)?;
            let records_len = u64::from_le_bytes(records_len);
            let records_start = start + 32 + compression_len + 8;
            let Some(records_end) = records_start.checked_add(records_len).filter(|&e| e <= end)
            else {
                return bad("has a header longer than itself");
            };
            if compression.is_empty() {
                let mut at = records_start;
                while at < records_end {
                    seek_to(r, at)?;
                    let mut inner = [0u8; 9];
                    let got = read_up_to(r, &mut inner)?;
                    let next = u64_at(&inner[..got], 1)
                        .and_then(|l| (at + 9).checked_add(l))
                        .filter(|&e| e <= records_end);
                    at = match next {
                        Some(e) => e,
                        None => {
                            return bad(&format!(
                                "holds a record at offset {} that runs past the chunk",
                                at - records_start
                            ))
                        }
                    };
                }
            }
        }
        pos = end;
    }
}

/// Calls `visit` with every message of the MCAP file `input` of `len` bytes, in file order,
/// naming it `file` in errors: one pass over the record headers, then one over the
/// records, a buffer's worth and one record (or one chunk's decompression window) in
/// memory at a time.
pub(crate) fn read_from<R: Read + Seek, E: From<RosError>>(
    input: R,
    len: u64,
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let corrupt = |detail: String| RosError::Corrupt {
        file: file.to_string(),
        format: "MCAP",
        detail,
    };
    let io = |source| RosError::Open {
        file: file.to_string(),
        source,
    };
    let mut r = BufReader::with_capacity(HEADER_BUFFER_BYTES, input);
    check_uncompressed_chunks(&mut r, len)
        .map_err(io)?
        .map_err(corrupt)?;
    let mut r = BufReader::with_capacity(BUFFER_BYTES, r.into_inner());
    r.seek(SeekFrom::Start(0)).map_err(io)?;
    let limit = record_length_limit(usize::try_from(len).unwrap_or(usize::MAX));
    let mut reader = LinearReader::new_with_options(
        LinearReaderOptions::default().with_record_length_limit(limit),
    );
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
                // A piece at a time: what a record announces is not allocated before it is read.
                let got = read_up_to(&mut r, reader.insert(need.min(BUFFER_BYTES))).map_err(io)?;
                reader.notify_read(got);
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
                        ))
                        .into())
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
