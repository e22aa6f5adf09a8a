//! ROS 1 bags (format 2.0; chunks uncompressed, bz2 or lz4), read from a `Read + Seek` one
//! chunk at a time: memory is one chunk (compressed and decompressed), never the file.
//!
//! A bag is a sequence of records, each a header (`name=value` fields, `op` saying which
//! record it is) and a data block, both length-prefixed. After the bag header come the chunks
//! (each followed by its index data records), then, at the header's `index_pos`, the index
//! section (connections and chunk infos).
//!
//! Before the first message is handed over, the whole structure is checked by reading the
//! record headers only: every record must lie inside the file, the index must be where the
//! header says (a bag whose recording was cut off has `index_pos = 0`: `rosbag reindex`
//! repairs it), the index section's records must be well formed, and a chunk may announce at
//! most [`MAX_CHUNK_EXPANSION`] times its compressed size plus 1 MiB decompressed (checked
//! before anything of that size is allocated). Then the chunks are read in file order.

use super::error::RosError;
use super::source::BagMessage;
use super::wire::Encoding;
use std::collections::HashMap;
use std::io::{self, BufReader, Read, Seek, SeekFrom};

/// First bytes of a ROS 1 bag.
pub const MAGIC: &[u8] = b"#ROSBAG V2.0\n";

/// Largest decompressed chunk accepted, as a multiple of its compressed size (plus 1 MiB).
const MAX_CHUNK_EXPANSION: u64 = 100;

/// Read buffer of the file while reading the chunks.
const BUFFER_BYTES: usize = 1 << 16;

/// Read buffer while checking the structure: record headers are small, and the data between
/// them is skipped.
const HEADER_BUFFER_BYTES: usize = 4096;

const OP_MESSAGE_DATA: u8 = 0x02;
const OP_BAG_HEADER: u8 = 0x03;
const OP_INDEX_DATA: u8 = 0x04;
const OP_CHUNK: u8 = 0x05;
const OP_CHUNK_INFO: u8 = 0x06;
const OP_CONNECTION: u8 = 0x07;

fn corrupt(file: &str, detail: String) -> RosError {
    RosError::Corrupt {
        file: file.to_string(),
        format: "ROS 1 bag",
        detail,
    }
}

/// `name=value` fields of a record header or a connection header, as they come. `None` when
/// a field runs past the bytes or has no `=` after a printable name.
fn fields(mut bytes: &[u8]) -> Option<Vec<(&[u8], &[u8])>> {
    let mut out = Vec::new();
    while !bytes.is_empty() {
        let n = usize::try_from(u32::from_le_bytes(bytes.get(..4)?.try_into().ok()?)).ok()?;
        let field = bytes.get(4..4usize.checked_add(n)?)?;
        bytes = &bytes[4 + n..];
        let eq = field.iter().position(|&b| b == b'=')?;
        if eq == 0 || !field[..eq].iter().all(|b| (0x20..=0x7e).contains(b)) {
            return None;
        }
        out.push((&field[..eq], &field[eq + 1..]));
    }
    Some(out)
}

/// The one field called `name` (`None` if missing or repeated).
fn field<'a>(fields: &[(&[u8], &'a [u8])], name: &[u8]) -> Option<&'a [u8]> {
    let mut found = fields.iter().filter(|(n, _)| *n == name).map(|(_, v)| *v);
    let first = found.next()?;
    found.next().is_none().then_some(first)
}

fn u32_field(fields: &[(&[u8], &[u8])], name: &[u8]) -> Option<u32> {
    field(fields, name)
        .and_then(|v| <[u8; 4]>::try_from(v).ok())
        .map(u32::from_le_bytes)
}

fn u64_field(fields: &[(&[u8], &[u8])], name: &[u8]) -> Option<u64> {
    field(fields, name)
        .and_then(|v| <[u8; 8]>::try_from(v).ok())
        .map(u64::from_le_bytes)
}

/// A ROS time field (`u32` seconds, `u32` nanoseconds) in ns.
fn time_field(fields: &[(&[u8], &[u8])], name: &[u8]) -> Option<u64> {
    let v = <[u8; 8]>::try_from(field(fields, name)?).ok()?;
    let sec = u64::from(u32::from_le_bytes([v[0], v[1], v[2], v[3]]));
    let nsec = u64::from(u32::from_le_bytes([v[4], v[5], v[6], v[7]]));
    Some(sec * 1_000_000_000 + nsec)
}

fn op_of(fields: &[(&[u8], &[u8])]) -> Option<u8> {
    match field(fields, b"op") {
        Some([op]) => Some(*op),
        _ => None,
    }
}

/// One record's header bytes and where its data lies in the file.
struct RecordHead {
    header: Vec<u8>,
    data_start: u64,
    data_len: u64,
}

impl RecordHead {
    fn end(&self) -> u64 {
        self.data_start + self.data_len
    }
}

/// A little-endian `u32` from `r`, `None` at end of input.
fn read_u32(r: &mut impl Read) -> io::Result<Option<u32>> {
    let mut b = [0u8; 4];
    match r.read_exact(&mut b) {
        Ok(()) => Ok(Some(u32::from_le_bytes(b))),
        Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => Ok(None),
        Err(e) => Err(e),
    }
}

/// The bag being read: the buffered input, its length and its name for errors.
struct Bag<R: Read + Seek> {
    r: BufReader<R>,
    len: u64,
    file: String,
}

impl<R: Read + Seek> Bag<R> {
    fn io(&self, e: io::Error) -> RosError {
        RosError::Open {
            file: self.file.clone(),
            source: e,
        }
    }

    /// Moves to byte `pos`, keeping the buffer when it holds it.
    fn seek(&mut self, pos: u64) -> Result<(), RosError> {
        let at = self.r.stream_position().map_err(|e| self.io(e))?;
        match i64::try_from(pos.wrapping_sub(at)) {
            Ok(ahead) if pos >= at => self.r.seek_relative(ahead),
            _ => self.r.seek(SeekFrom::Start(pos)).map(drop),
        }
        .map_err(|e| self.io(e))
    }

    /// The header of the record at `pos` (the input is left at its data), `None` when the
    /// record does not lie inside the file.
    fn head_at(&mut self, pos: u64) -> Result<Option<RecordHead>, RosError> {
        self.seek(pos)?;
        let Some(header_len) = read_u32(&mut self.r).map_err(|e| self.io(e))? else {
            return Ok(None);
        };
        let header_len = u64::from(header_len);
        if pos + 4 + header_len + 4 > self.len {
            return Ok(None);
        }
        let mut header = vec![0u8; header_len as usize];
        self.r.read_exact(&mut header).map_err(|e| self.io(e))?;
        let Some(data_len) = read_u32(&mut self.r).map_err(|e| self.io(e))? else {
            return Ok(None);
        };
        let head = RecordHead {
            header,
            data_start: pos + 4 + header_len + 4,
            data_len: u64::from(data_len),
        };
        Ok((head.end() <= self.len).then_some(head))
    }

    /// The data of `head` (the input must be at its start).
    fn data(&mut self, head: &RecordHead) -> Result<Vec<u8>, RosError> {
        let mut data = vec![0u8; head.data_len as usize];
        self.r.read_exact(&mut data).map_err(|e| self.io(e))?;
        Ok(data)
    }
}

/// Where the chunks lie: from the end of the bag header to `index_pos`.
struct Layout {
    chunks_start: u64,
    index_pos: u64,
}

/// Checks the bag header and every record's place and size (see the module docs).
fn check_structure<R: Read + Seek>(bag: &mut Bag<R>) -> Result<Layout, RosError> {
    let file = bag.file.clone();
    let no_magic = || corrupt(&file, "no '#ROSBAG V2.0' line at the start".into());
    let mut magic = vec![0u8; MAGIC.len()];
    match bag.r.read_exact(&mut magic) {
        Ok(()) if magic == MAGIC => {}
        Ok(()) => return Err(no_magic()),
        Err(e) if e.kind() == io::ErrorKind::UnexpectedEof => return Err(no_magic()),
        Err(e) => return Err(bag.io(e)),
    }
    let truncated = || corrupt(&file, "the bag header record is truncated".into());
    let head = bag.head_at(MAGIC.len() as u64)?.ok_or_else(truncated)?;
    let f = fields(&head.header).ok_or_else(truncated)?;
    if op_of(&f) != Some(OP_BAG_HEADER) {
        return Err(corrupt(
            &file,
            "the first record is not a bag header".into(),
        ));
    }
    let index_pos = u64_field(&f, b"index_pos").ok_or_else(truncated)?;
    if u32_field(&f, b"conn_count").is_none() || u32_field(&f, b"chunk_count").is_none() {
        return Err(corrupt(
            &file,
            "the bag header lacks its conn_count or chunk_count field".into(),
        ));
    }
    let len = bag.len;
    if index_pos == 0 {
        return Err(corrupt(
            &file,
            "the bag has no index (its recording was probably cut off); repair it with \
             `rosbag reindex`"
                .into(),
        ));
    }
    let chunks_start = head.end();
    if index_pos < chunks_start || index_pos > len {
        return Err(corrupt(
            &file,
            format!(
                "the header puts the index at byte {index_pos} but the file has {len} bytes: \
                 the file is truncated (`rosbag reindex` may repair it)"
            ),
        ));
    }
    let mut pos = chunks_start;
    let mut chunk = 0u64;
    while pos < index_pos {
        let past_end = || {
            corrupt(
                &file,
                format!("record at byte {pos} runs past the end of the file"),
            )
        };
        let rec = bag.head_at(pos)?.ok_or_else(past_end)?;
        let f = fields(&rec.header).ok_or_else(past_end)?;
        if op_of(&f) == Some(OP_CHUNK) {
            chunk += 1;
            let size = u32_field(&f, b"size").unwrap_or(0);
            let limit = (1 << 20) + MAX_CHUNK_EXPANSION * rec.data_len;
            if u64::from(size) > limit {
                return Err(corrupt(
                    &file,
                    format!(
                        "chunk {chunk} at byte {pos} announces {size} bytes decompressed from \
                         {}, more than {MAX_CHUNK_EXPANSION}x: its header is corrupt",
                        rec.data_len
                    ),
                ));
            }
        }
        if let Some(problem) = index_problem(&f, rec.data_len) {
            return Err(corrupt(&file, format!("{problem} at byte {pos}")));
        }
        pos = rec.end();
    }
    check_index(bag, index_pos)?;
    Ok(Layout {
        chunks_start,
        index_pos,
    })
}

/// What is wrong with an index data or chunk info record (header fields `f`, `data_len`
/// bytes of data), if anything; `None` for other records.
fn index_problem(f: &[(&[u8], &[u8])], data_len: u64) -> Option<String> {
    let count_matches = |entry_bytes: u64| {
        u32_field(f, b"count").is_some_and(|n| u64::from(n) * entry_bytes == data_len)
    };
    match op_of(f) {
        Some(OP_INDEX_DATA) => (u32_field(f, b"ver") != Some(1)
            || u32_field(f, b"conn").is_none()
            || !count_matches(12))
        .then(|| "an index data record is malformed".into()),
        Some(OP_CHUNK_INFO) => (u64_field(f, b"chunk_pos").is_none() || !count_matches(8))
            .then(|| "a chunk info record is malformed".into()),
        _ => None,
    }
}

/// Checks every record of the index section (connections, chunk infos, index data).
fn check_index<R: Read + Seek>(bag: &mut Bag<R>, index_pos: u64) -> Result<(), RosError> {
    let file = bag.file.clone();
    let bad = |what: String| {
        corrupt(
            &file,
            format!(
                "its index section (after the messages) is truncated or corrupt ({what}); \
                 `rosbag reindex` rebuilds it"
            ),
        )
    };
    let mut pos = index_pos;
    while pos < bag.len {
        let rec = bag
            .head_at(pos)?
            .ok_or_else(|| bad(format!("the record at byte {pos} runs past the end")))?;
        let f = fields(&rec.header)
            .ok_or_else(|| bad(format!("the record header at byte {pos} is malformed")))?;
        let problem = match op_of(&f) {
            Some(OP_CONNECTION) => {
                let data = bag.data(&rec)?;
                (u32_field(&f, b"conn").is_none() || connection_names(&data).is_none())
                    .then(|| "a connection record is malformed".to_string())
            }
            Some(OP_CHUNK_INFO | OP_INDEX_DATA) => index_problem(&f, rec.data_len),
            Some(op) => Some(format!("a record of op {op:#04x} does not belong there")),
            None => Some("a record has no op".into()),
        };
        if let Some(problem) = problem {
            return Err(bad(format!("{problem} at byte {pos}")));
        }
        pos = rec.end();
    }
    Ok(())
}

/// The topic and type of a connection record's data (its connection header), `None` when
/// malformed or missing the fields every ROS 1 connection has.
fn connection_names(data: &[u8]) -> Option<(String, String)> {
    let f = fields(data)?;
    let text = |name: &[u8]| std::str::from_utf8(field(&f, name)?).ok();
    let topic = text(b"topic")?;
    let type_name = text(b"type")?;
    text(b"message_definition")?;
    field(&f, b"md5sum").filter(|m| m.len() == 32)?;
    Some((topic.to_string(), type_name.to_string()))
}

/// The decompressed records of a chunk whose header `f` announces `size` bytes.
fn decompress(f: &[(&[u8], &[u8])], data: Vec<u8>, size: u32) -> Result<Vec<u8>, String> {
    let size = size as usize;
    let limit = size as u64 + 1;
    let inflate = |r: &mut dyn Read| -> io::Result<Vec<u8>> {
        let mut out = Vec::with_capacity(size);
        r.take(limit).read_to_end(&mut out)?;
        Ok(out)
    };
    let out = match field(f, b"compression") {
        Some(b"none") => Ok(data),
        Some(b"bz2") => inflate(&mut bzip2::read::BzDecoder::new(&data[..]))
            .map_err(|e| format!("its bz2 data does not decompress ({e})")),
        Some(b"lz4") => lz4::Decoder::new(&data[..])
            .and_then(|mut d| inflate(&mut d))
            .map_err(|e| format!("its lz4 data does not decompress ({e})")),
        Some(other) => Err(format!(
            "its compression is '{}'; gridslam reads none, bz2 and lz4",
            String::from_utf8_lossy(other)
        )),
        None => Err("its header has no compression field".into()),
    }?;
    if out.len() != size {
        return Err(format!(
            "it decompresses to {}{} bytes but its header says {size}",
            out.len().min(size + 1),
            if out.len() > size { " or more" } else { "" }
        ));
    }
    Ok(out)
}

/// The length-prefixed block at the start of `rest`, which moves past it.
fn take<'a>(rest: &mut &'a [u8]) -> Option<&'a [u8]> {
    let n = u32::from_le_bytes(rest.get(..4)?.try_into().ok()?) as usize;
    let b = rest.get(4..4usize.checked_add(n)?)?;
    *rest = &rest[4 + n..];
    Some(b)
}

/// Calls `visit` with every message of the records of one decompressed chunk.
fn chunk_messages<E: From<RosError>>(
    records: &[u8],
    connections: &mut HashMap<u32, (String, String)>,
    bad: &dyn Fn(String) -> RosError,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let mut rest = records;
    while !rest.is_empty() {
        let offset = records.len() - rest.len();
        let malformed = || bad(format!("the record at offset {offset} is malformed"));
        let header = take(&mut rest).ok_or_else(malformed)?;
        let data = take(&mut rest).ok_or_else(malformed)?;
        let f = fields(header).ok_or_else(malformed)?;
        match op_of(&f) {
            Some(OP_CONNECTION) => {
                let id = u32_field(&f, b"conn").ok_or_else(malformed)?;
                let names = connection_names(data).ok_or_else(malformed)?;
                connections.insert(id, names);
            }
            Some(OP_MESSAGE_DATA) => {
                let id = u32_field(&f, b"conn").ok_or_else(malformed)?;
                let time = time_field(&f, b"time").ok_or_else(malformed)?;
                let (topic, type_name) = connections.get(&id).ok_or_else(|| {
                    bad(format!(
                        "a message of connection {id} that was never declared"
                    ))
                })?;
                visit(BagMessage {
                    topic,
                    type_name,
                    encoding: Encoding::Ros1,
                    log_time_ns: time,
                    data,
                })?;
            }
            _ => return Err(malformed().into()),
        }
    }
    Ok(())
}

/// Calls `visit` with every message of the bag `input` of `len` bytes, in file order; errors
/// name it as `file`.
pub(crate) fn read_from<R: Read + Seek, E: From<RosError>>(
    input: R,
    len: u64,
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let mut bag = Bag {
        r: BufReader::with_capacity(HEADER_BUFFER_BYTES, input),
        len,
        file: file.to_string(),
    };
    let layout = check_structure(&mut bag)?;
    let mut bag = Bag {
        r: BufReader::with_capacity(BUFFER_BYTES, bag.r.into_inner()),
        ..bag
    };
    let mut connections: HashMap<u32, (String, String)> = HashMap::new();
    let mut pos = layout.chunks_start;
    let mut chunk = 0u64;
    while pos < layout.index_pos {
        let past_end = || {
            corrupt(
                file,
                format!("record at byte {pos} runs past the end of the file"),
            )
        };
        let rec = bag.head_at(pos)?.ok_or_else(past_end)?;
        let f = fields(&rec.header).ok_or_else(past_end)?;
        match op_of(&f) {
            Some(OP_CHUNK) => {
                chunk += 1;
                let bad = |detail: String| {
                    corrupt(file, format!("chunk {chunk} at byte {pos}: {detail}"))
                };
                let size = u32_field(&f, b"size")
                    .ok_or_else(|| bad("its header has no size field".into()))?;
                let data = bag.data(&rec)?;
                let records = decompress(&f, data, size).map_err(bad)?;
                chunk_messages(&records, &mut connections, &bad, visit)?;
            }
            Some(OP_INDEX_DATA) => {}
            _ => {
                return Err(corrupt(
                    file,
                    format!(
                        "the record at byte {pos}, among the chunks, is neither a chunk nor \
                         index data"
                    ),
                )
                .into())
            }
        }
        pos = rec.end();
    }
    Ok(())
}
