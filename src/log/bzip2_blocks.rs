//! bzip2 decoded on several threads, block by block, in order.
//!
//! A bzip2 stream (`BZh` and a level digit `1`..`9`) is a run of blocks, each compressing up
//! to 100 kB × level of input on its own; each starts with the 48-bit magic `0x314159265359`
//! and its CRC, the stream ends with the magic `0x177245385090` and the CRC of all blocks,
//! and none of these is byte-aligned (Seward's format, as also described for pbzip2 and
//! lbzip2, which decode blocks in parallel the same way). Intel's log holds 19 blocks.
//!
//! [`BlockDecoder`] finds the magics bit by bit as it reads, copies each block into a stream
//! of its own (header, the block, an end marker with the block's CRC as the stream's) and
//! hands it to the `bzip2` crate in a task of rayon's pool, a few blocks ahead of the reader; the
//! reader gets the blocks' bytes in file order, so the output is the serial decoder's, byte
//! for byte. The crate checks each block's CRC; the reader checks each stream's combined
//! CRC. Concatenated streams (pbzip2's output) are read one after another, as
//! [`bzip2::read::MultiBzDecoder`] reads them; anything after a stream that is not another
//! stream is an error, as it is there.
//!
//! The block magic can also occur by chance inside a block's data (about once in 2^48 bit
//! positions): both halves then fail to decode, and the decoder retries them as one block
//! before it calls the data corrupt. Errors are `io::Error`s of kind `InvalidData` (corrupt)
//! or `UnexpectedEof` (cut short) naming the byte of the compressed file where the block
//! starts; the bytes of every earlier block have been returned by then, as the serial
//! decoder returns them.

use std::collections::VecDeque;
use std::io::{self, Read};
use std::sync::mpsc::{sync_channel, Receiver};
use std::sync::Arc;

const BLOCK_MAGIC: u64 = 0x3141_5926_5359;
const END_MAGIC: u64 = 0x1772_4538_5090;
/// Magic (48 bits) and CRC (32 bits) at the start of a block or of the end marker.
const MARKER_BITS: u64 = 80;
/// For each byte value, the starts a magic may have two bytes before a byte of that value:
/// bit `s` for a block magic starting `s` bits into that byte, bit `8 + s` for an end magic.
const PROBES: [u16; 256] = probe_table();

const fn probe_table() -> [u16; 256] {
    let mut table = [0u16; 256];
    let mut s = 0;
    while s < 8 {
        // The magic `s` bits into an 8-byte window: its byte 2 lies wholly inside it.
        let block = ((BLOCK_MAGIC << (16 - s)) >> 40) & 0xff;
        let end = ((END_MAGIC << (16 - s)) >> 40) & 0xff;
        table[block as usize] |= 1 << s;
        table[end as usize] |= 1 << (8 + s);
        s += 1;
    }
    table
}

/// Bytes read from the input at a time.
const READ_BYTES: usize = 1 << 16;

/// A block's bits after its magic and CRC, copied out so that the first is the most
/// significant bit of byte 0.
#[derive(Debug)]
struct Piece {
    bits: Vec<u8>,
    len_bits: u64,
    /// The CRC its header gives (the stream's combined CRC folds these).
    crc: u32,
    /// The stream's level digit (`b'1'..=b'9'`).
    level: u8,
    /// Byte of the compressed input where the block starts.
    at_byte: u64,
}

/// Bits appended most significant first, as bzip2 writes them.
#[derive(Debug, Default)]
struct BitWriter {
    bytes: Vec<u8>,
    len_bits: u64,
}

impl BitWriter {
    /// Appends the low `n` (at most 57) bits of `value`.
    fn push(&mut self, value: u64, n: u32) {
        for k in (0..n).rev() {
            let bit = ((value >> k) & 1) as u8;
            let byte = (self.len_bits / 8) as usize;
            if byte == self.bytes.len() {
                self.bytes.push(0);
            }
            self.bytes[byte] |= bit << (7 - (self.len_bits % 8));
            self.len_bits += 1;
        }
    }

    /// Appends the first `len_bits` bits of `bytes`.
    fn push_bits(&mut self, bytes: &[u8], len_bits: u64) {
        let whole = (len_bits / 8) as usize;
        if self.len_bits.is_multiple_of(8) {
            self.bytes.extend_from_slice(&bytes[..whole]);
            self.len_bits += 8 * whole as u64;
        } else {
            for &b in &bytes[..whole] {
                self.push(u64::from(b), 8);
            }
        }
        let rest = (len_bits % 8) as u32;
        if rest > 0 {
            self.push(u64::from(bytes[whole] >> (8 - rest)), rest);
        }
    }
}

impl Piece {
    /// The piece as a whole bzip2 stream of one block: its CRC is the stream's.
    fn as_stream(&self) -> Vec<u8> {
        let mut w = BitWriter::default();
        w.bytes.extend_from_slice(&[b'B', b'Z', b'h', self.level]);
        w.len_bits = 32;
        w.push(BLOCK_MAGIC, 48);
        w.push(u64::from(self.crc), 32);
        w.push_bits(&self.bits, self.len_bits);
        w.push(END_MAGIC, 48);
        w.push(u64::from(self.crc), 32);
        w.bytes
    }

    /// This piece followed by `next`, as one block (a block magic found by chance split it).
    fn joined(&self, next: &Piece) -> Piece {
        let mut w = BitWriter::default();
        w.push_bits(&self.bits, self.len_bits);
        w.push_bits(&next.bits, next.len_bits);
        Piece {
            bits: w.bytes,
            len_bits: w.len_bits,
            crc: self.crc,
            level: self.level,
            at_byte: self.at_byte,
        }
    }

    /// The block's bytes in `out` (emptied first; a buffer of an earlier block, so that a
    /// run reuses a few), or the `bzip2` crate's complaint.
    fn decode(&self, mut out: Vec<u8>) -> io::Result<Vec<u8>> {
        let stream = self.as_stream();
        out.clear();
        // A block holds up to 100 kB × level before bzip2's first run-length stage, which
        // mostly shrinks text: one allocation, not a run of doublings.
        out.reserve(100_000 * usize::from(self.level.saturating_sub(b'0')));
        bzip2::read::BzDecoder::new(stream.as_slice()).read_to_end(&mut out)?;
        Ok(out)
    }
}

/// A block's bytes, decoded or on their way.
enum Decoding {
    /// Decoded already (by the reader itself, inside a rayon task).
    Done(io::Result<Vec<u8>>),
    /// Being decoded by a task of rayon's pool.
    Waiting(Receiver<io::Result<Vec<u8>>>),
}

impl Decoding {
    /// Decodes `piece` into `buffer` on rayon's pool: its threads are the ones the filter
    /// allocates its maps on next, so the decoders' memory (libbz2 takes about 3.7 MB per
    /// 900 kB block) is reused there instead of adding to the run's peak in threads of its
    /// own (Intel's whole run peaked at 107-113 MB with a thread per block, 94 MB before).
    /// Inside a rayon task it decodes at once: a task blocked on another task of a
    /// saturated pool would never wake.
    fn start(piece: Arc<Piece>, buffer: Vec<u8>) -> Decoding {
        if rayon::current_thread_index().is_some() {
            return Decoding::Done(piece.decode(buffer));
        }
        let (tx, rx) = sync_channel(1);
        rayon::spawn(move || {
            // The reader may have been dropped; then nobody wants the bytes.
            let _ = tx.send(piece.decode(buffer));
        });
        Decoding::Waiting(rx)
    }

    /// The bytes, waiting for them if need be.
    fn finish(self) -> io::Result<Vec<u8>> {
        match self {
            Decoding::Done(r) => r,
            Decoding::Waiting(rx) => rx
                .recv()
                .unwrap_or_else(|_| Err(corrupt("a bzip2 worker failed".into()))),
        }
    }
}

/// What the reader takes next, in file order.
enum Item {
    /// A block being decoded on a worker.
    Block(Arc<Piece>, Decoding),
    /// The end of a stream with the combined CRC it gives, at that byte of the input.
    StreamEnd { crc: u32, at_byte: u64 },
}

/// Where the scan of the compressed input stands.
#[derive(Debug, Clone, Copy, PartialEq)]
enum Scan {
    /// At a byte boundary where a stream header may start (or the input end).
    Header,
    /// At a block's or the end marker's magic, in a stream of this level.
    Marker(u8),
    /// Past the last stream, or failed.
    Done,
}

/// A reader of bzip2 data that decodes up to `threads` blocks ahead on rayon's pool.
pub struct BlockDecoder<R> {
    input: R,
    /// Compressed bytes read and not yet dropped; `window[0]` is input byte `window_start`.
    window: Vec<u8>,
    window_start: u64,
    input_done: bool,
    /// The scan's position, a bit of the input.
    pos: u64,
    scan: Scan,
    /// Blocks found ahead of the reader, and stream ends.
    queue: VecDeque<Item>,
    ahead: usize,
    /// The combined CRC of the current stream's blocks returned so far.
    combined: u32,
    /// The combined CRC of the current stream's block headers scanned so far.
    scan_combined: u32,
    out: Vec<u8>,
    out_pos: usize,
    /// Buffers of blocks read, for the next blocks' bytes.
    spare: Vec<Vec<u8>>,
    /// An error of the scan, returned once the blocks before it are read.
    pending_error: Option<io::Error>,
    failed: bool,
}

fn corrupt(detail: String) -> io::Error {
    io::Error::new(io::ErrorKind::InvalidData, detail)
}

fn cut_short(detail: String) -> io::Error {
    io::Error::new(io::ErrorKind::UnexpectedEof, detail)
}

impl<R: Read> BlockDecoder<R> {
    /// Reads bzip2 data from `input`, decoding up to `threads` blocks (at least one) ahead.
    pub fn new(input: R, threads: usize) -> Self {
        BlockDecoder {
            input,
            window: Vec::new(),
            window_start: 0,
            input_done: false,
            pos: 0,
            scan: Scan::Header,
            queue: VecDeque::new(),
            ahead: threads.max(1),
            combined: 0,
            scan_combined: 0,
            out: Vec::new(),
            out_pos: 0,
            spare: Vec::new(),
            pending_error: None,
            failed: false,
        }
    }

    /// Input bytes available from the window's start; reads more until `end_byte` is
    /// covered or the input ends. False when it ended first.
    fn have(&mut self, end_byte: u64) -> io::Result<bool> {
        while self.window_start + self.window.len() as u64 <= end_byte.saturating_sub(1) {
            if self.input_done {
                return Ok(false);
            }
            let old = self.window.len();
            self.window.resize(old + READ_BYTES, 0);
            let n = loop {
                match self.input.read(&mut self.window[old..]) {
                    Ok(n) => break n,
                    Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                    Err(e) => {
                        self.window.truncate(old);
                        return Err(e);
                    }
                }
            };
            self.window.truncate(old + n);
            self.input_done = n == 0;
        }
        Ok(true)
    }

    /// `n` (at most 57) bits from input bit `at`, which [`have`](Self::have) covered.
    fn bits(&self, at: u64, n: u32) -> u64 {
        let first = (at / 8 - self.window_start) as usize;
        let skip = (at % 8) as u32;
        let mut v = 0u64;
        for k in 0..(skip + n).div_ceil(8) as usize {
            v = (v << 8) | u64::from(self.window.get(first + k).copied().unwrap_or(0));
        }
        let total = 8 * (skip + n).div_ceil(8);
        (v >> (total - skip - n)) & ((1u64 << n) - 1)
    }

    /// Bits `from..to` of the input as a piece's bytes (first bit most significant).
    fn copy_bits(&self, from: u64, to: u64) -> Vec<u8> {
        let first = (from / 8 - self.window_start) as usize;
        let last = (to.div_ceil(8) - self.window_start) as usize;
        let src = &self.window[first..last];
        let shift = (from % 8) as u32;
        let len = (to - from).div_ceil(8) as usize;
        let mut out: Vec<u8> = if shift == 0 {
            src[..len].to_vec()
        } else {
            (0..len)
                .map(|k| {
                    let hi = src[k] << shift;
                    let lo = src.get(k + 1).map_or(0, |&b| b >> (8 - shift));
                    hi | lo
                })
                .collect()
        };
        let rest = ((to - from) % 8) as u32;
        if let (Some(b), true) = (out.last_mut(), rest > 0) {
            *b &= 0xffu8 << (8 - rest);
        }
        out
    }

    /// Drops the window's bytes before the scan's position.
    fn compact(&mut self) {
        let keep_from = self.pos / 8;
        let drop = (keep_from - self.window_start) as usize;
        if drop >= READ_BYTES {
            self.window.drain(..drop);
            self.window_start = keep_from;
        }
    }

    /// The first bit at or after `from` where a block magic starts, or an end marker that
    /// is followed by the input's end or another stream; `None` at the input's end.
    fn next_marker(&mut self, from: u64, level: u8) -> io::Result<Option<u64>> {
        // No block is longer than its symbols at the format's longest code (20 bits) for
        // every input byte, plus its tables: past that, the data is not bzip2, and the
        // window does not grow with a corrupt file.
        let longest_bits = 20 * 100_000 * u64::from(level - b'0') + 8 * 100_000;
        // Each byte `p` is looked up in PROBES: a magic starting `s` bits into byte
        // `p - 2` would put a known value there, so only those starts are tested.
        let mut p = from / 8 + 2;
        loop {
            if 8 * p > from + longest_bits {
                return Err(corrupt(format!(
                    "no bzip2 block boundary within {} bytes after byte {}",
                    longest_bits / 8,
                    from / 8
                )));
            }
            if !self.have(p + 1)? {
                return Ok(None);
            }
            let available = self.window_start + self.window.len() as u64;
            let last = available.min(from / 8 + longest_bits / 8 + 3);
            while p < last {
                let mask = PROBES[usize::from(self.window[(p - self.window_start) as usize])];
                if mask != 0 {
                    if let Some(start) = self.marker_at_probe(p, mask, from)? {
                        return Ok(Some(start));
                    }
                }
                p += 1;
            }
        }
    }

    /// The first marker (see [`next_marker`](Self::next_marker)) among the starts in
    /// `8 * (p - 2) + s` for the `s` that `mask` names, at or after bit `from`.
    #[cold]
    fn marker_at_probe(&mut self, p: u64, mask: u16, from: u64) -> io::Result<Option<u64>> {
        for s in 0..8u64 {
            if mask & (0x101 << s) == 0 || 8 * (p - 2) + s < from {
                continue;
            }
            let start = 8 * (p - 2) + s;
            if !self.have((start + 48).div_ceil(8))? {
                return Ok(None);
            }
            let v = self.bits(start, 48);
            if v == BLOCK_MAGIC || (v == END_MAGIC && self.is_stream_end(start)?) {
                return Ok(Some(start));
            }
        }
        Ok(None)
    }

    /// Whether an end magic at bit `at` ends the stream: the CRC after it is the one the
    /// blocks' headers fold to, or, at the next byte boundary, the input ends or a stream
    /// header and a magic follow (a block magic found by chance adds a CRC to the fold).
    fn is_stream_end(&mut self, at: u64) -> io::Result<bool> {
        if !self.have((at + MARKER_BITS).div_ceil(8))? {
            return Ok(false);
        }
        if self.bits(at + 48, 32) as u32 == self.scan_combined {
            return Ok(true);
        }
        let next = (at + MARKER_BITS).div_ceil(8);
        if !self.have(next + 1)? {
            return Ok(true);
        }
        if !self.have(next + 10)? {
            return Ok(false);
        }
        let header = self.bits(8 * next, 32);
        let magic = self.bits(8 * next + 32, 48);
        let level = (header & 0xff) as u8;
        Ok(header >> 8 == 0x42_5a_68
            && (b'1'..=b'9').contains(&level)
            && (magic == BLOCK_MAGIC || magic == END_MAGIC))
    }

    /// Scans on until `ahead` blocks are in the queue, the input ends or an error is found
    /// (kept for the reader in `pending_error`).
    fn fill_queue(&mut self) {
        while self.pending_error.is_none()
            && self.scan != Scan::Done
            && self
                .queue
                .iter()
                .filter(|i| matches!(i, Item::Block(..)))
                .count()
                < self.ahead
        {
            if let Err(e) = self.scan_one() {
                self.pending_error = Some(e);
                self.scan = Scan::Done;
            }
        }
    }

    /// One step of the scan: a stream header, a block, or a stream's end.
    fn scan_one(&mut self) -> io::Result<()> {
        let at_byte = self.pos / 8;
        match self.scan {
            Scan::Done => Ok(()),
            Scan::Header => {
                if !self.have(at_byte + 1)? {
                    self.scan = Scan::Done;
                    return Ok(());
                }
                if !self.have(at_byte + 4)? {
                    return Err(cut_short(format!(
                        "bzip2 data ends inside a stream header at byte {at_byte}"
                    )));
                }
                let header = self.bits(self.pos, 32);
                let level = (header & 0xff) as u8;
                if header >> 8 != 0x42_5a_68 || !(b'1'..=b'9').contains(&level) {
                    return Err(corrupt(format!(
                        "bytes at {at_byte} of the bzip2 data are not a bzip2 stream header"
                    )));
                }
                self.pos += 32;
                self.scan = Scan::Marker(level);
                Ok(())
            }
            Scan::Marker(level) => {
                if !self.have((self.pos + MARKER_BITS).div_ceil(8))? {
                    return Err(cut_short(format!(
                        "bzip2 data ends at byte {} before its stream's end marker",
                        self.window_start + self.window.len() as u64
                    )));
                }
                let magic = self.bits(self.pos, 48);
                let crc = self.bits(self.pos + 48, 32) as u32;
                if magic == END_MAGIC {
                    self.scan_combined = 0;
                    self.queue.push_back(Item::StreamEnd { crc, at_byte });
                    self.pos = (self.pos + MARKER_BITS).div_ceil(8) * 8;
                    self.scan = Scan::Header;
                    self.compact();
                    return Ok(());
                }
                if magic != BLOCK_MAGIC {
                    return Err(corrupt(format!(
                        "no bzip2 block starts at byte {at_byte} where one should"
                    )));
                }
                let start = self.pos;
                self.scan_combined = self.scan_combined.rotate_left(1) ^ crc;
                let Some(end) = self.next_marker(start + MARKER_BITS, level)? else {
                    return Err(cut_short(format!(
                        "bzip2 data ends at byte {} inside the block that starts at byte \
                         {at_byte}",
                        self.window_start + self.window.len() as u64
                    )));
                };
                let piece = Arc::new(Piece {
                    bits: self.copy_bits(start + MARKER_BITS, end),
                    len_bits: end - start - MARKER_BITS,
                    crc,
                    level,
                    at_byte,
                });
                let buffer = self.spare.pop().unwrap_or_default();
                let decoding = Decoding::start(Arc::clone(&piece), buffer);
                self.queue.push_back(Item::Block(piece, decoding));
                self.pos = end;
                self.compact();
                Ok(())
            }
        }
    }

    /// The next block's bytes in file order, `None` after the last.
    fn next_block(&mut self) -> io::Result<Option<Vec<u8>>> {
        loop {
            self.fill_queue();
            let Some(item) = self.queue.pop_front() else {
                return match self.pending_error.take() {
                    Some(e) => Err(e),
                    None => Ok(None),
                };
            };
            match item {
                Item::StreamEnd { crc, at_byte } => {
                    let combined = std::mem::take(&mut self.combined);
                    if crc != combined {
                        return Err(corrupt(format!(
                            "the bzip2 stream ending at byte {at_byte} gives the CRC \
                             {crc:08x}, its blocks {combined:08x}"
                        )));
                    }
                }
                Item::Block(piece, decoding) => {
                    // Keep `ahead` blocks decoding while this one is read.
                    self.fill_queue();
                    let decoded = decoding.finish();
                    let bytes = match decoded {
                        Ok(bytes) => bytes,
                        Err(first) => self.retry_joined(&piece, first)?,
                    };
                    self.combined = self.combined.rotate_left(1) ^ piece.crc;
                    return Ok(Some(bytes));
                }
            }
        }
    }

    /// A block that did not decode, decoded again joined with the block after it (a block
    /// magic found by chance inside its data splits a block in two); else its own error.
    fn retry_joined(&mut self, piece: &Piece, error: io::Error) -> io::Result<Vec<u8>> {
        let describe = |e: io::Error| {
            io::Error::new(
                e.kind(),
                format!("bzip2 block at byte {} of the data: {e}", piece.at_byte),
            )
        };
        self.fill_queue();
        let Some(Item::Block(next, _)) = self.queue.front() else {
            return Err(describe(error));
        };
        let joined = piece.joined(next);
        match joined.decode(Vec::new()) {
            Ok(bytes) => {
                self.queue.pop_front();
                Ok(bytes)
            }
            Err(_) => Err(describe(error)),
        }
    }
}

impl<R: Read> Read for BlockDecoder<R> {
    fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
        while self.out_pos == self.out.len() {
            if self.failed {
                return Ok(0);
            }
            match self.next_block() {
                Ok(Some(bytes)) => {
                    let used = std::mem::replace(&mut self.out, bytes);
                    if used.capacity() > 0 {
                        self.spare.push(used);
                    }
                    self.out_pos = 0;
                }
                Ok(None) => return Ok(0),
                Err(e) => {
                    self.failed = true;
                    return Err(e);
                }
            }
        }
        let n = buf.len().min(self.out.len() - self.out_pos);
        buf[..n].copy_from_slice(&self.out[self.out_pos..self.out_pos + n]);
        self.out_pos += n;
        Ok(n)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    fn compress(bytes: &[u8], level: u32) -> Vec<u8> {
        let mut e = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::new(level));
        e.write_all(bytes).unwrap();
        e.finish().unwrap()
    }

    /// Text that compresses to many blocks at level 1 (100 kB each).
    fn text(lines: usize) -> Vec<u8> {
        (0..lines)
            .map(|i| {
                format!(
                    "FLASER 3 {} {} {} 0 0 0 {i}\n",
                    i % 97,
                    i * 31 % 1009,
                    i % 7
                )
            })
            .collect::<String>()
            .into_bytes()
    }

    fn decode_all(bytes: &[u8], threads: usize) -> io::Result<Vec<u8>> {
        let mut out = Vec::new();
        BlockDecoder::new(bytes, threads).read_to_end(&mut out)?;
        Ok(out)
    }

    fn serial(bytes: &[u8]) -> io::Result<Vec<u8>> {
        let mut out = Vec::new();
        bzip2::read::MultiBzDecoder::new(bytes).read_to_end(&mut out)?;
        Ok(out)
    }

    #[test]
    fn many_blocks_decode_to_the_serial_decoders_bytes_on_any_thread_count() {
        let plain = text(40_000);
        let bytes = compress(&plain, 1);
        assert!(bytes.len() > 100_000, "{} bytes", bytes.len());
        for threads in [1, 2, 5] {
            assert_eq!(
                decode_all(&bytes, threads).unwrap(),
                plain,
                "{threads} threads"
            );
        }
    }

    #[test]
    fn read_inside_a_one_thread_pool_the_blocks_are_decoded_in_place() {
        // A task waiting on another task of a one-thread pool would wait forever.
        let plain = text(20_000);
        let bytes = compress(&plain, 1);
        let pool = rayon::ThreadPoolBuilder::new()
            .num_threads(1)
            .build()
            .unwrap();
        assert_eq!(pool.install(|| decode_all(&bytes, 4)).unwrap(), plain);
    }

    #[test]
    fn small_reads_and_tiny_or_empty_streams_decode() {
        for plain in [Vec::new(), b"a".to_vec(), text(3)] {
            let bytes = compress(&plain, 9);
            let mut d = BlockDecoder::new(bytes.as_slice(), 2);
            let mut out = Vec::new();
            let mut buf = [0u8; 7];
            loop {
                let n = d.read(&mut buf).unwrap();
                if n == 0 {
                    break;
                }
                out.extend_from_slice(&buf[..n]);
            }
            assert_eq!(out, plain);
        }
    }

    #[test]
    fn concatenated_streams_of_different_levels_are_read_one_after_another() {
        let (a, b) = (text(20_000), text(500));
        let mut bytes = compress(&a, 1);
        bytes.extend(compress(&[], 5));
        bytes.extend(compress(&b, 9));
        let mut want = a;
        want.extend(b);
        assert_eq!(decode_all(&bytes, 2).unwrap(), want);
    }

    #[test]
    fn a_cut_stream_returns_its_whole_blocks_then_fails() {
        let plain = text(40_000);
        let bytes = compress(&plain, 1);
        let cut = &bytes[..bytes.len() * 2 / 3];
        let want = serial(cut).unwrap_err();
        let mut d = BlockDecoder::new(cut, 2);
        let mut out = Vec::new();
        let err = d.read_to_end(&mut out).unwrap_err();
        assert_eq!(
            err.kind(),
            io::ErrorKind::UnexpectedEof,
            "{err} (serial: {want})"
        );
        assert!(!out.is_empty() && out.len() < plain.len());
        assert!(plain.starts_with(&out));
        // The serial decoder returns the same whole blocks before its error.
        let mut serial_out = Vec::new();
        let _ = bzip2::read::MultiBzDecoder::new(cut).read_to_end(&mut serial_out);
        assert_eq!(out.len(), serial_out.len());
    }

    #[test]
    fn flipped_bits_in_a_block_or_a_crc_are_corrupt_data_naming_the_byte() {
        let plain = text(40_000);
        let bytes = compress(&plain, 1);
        let mut bad = bytes.clone();
        let mid = bad.len() / 2;
        bad[mid] ^= 0x10;
        let err = decode_all(&bad, 2).unwrap_err();
        assert!(serial(&bad).is_err());
        assert!(err.to_string().contains("bzip2 block at byte"), "{err}");
        // The combined CRC is the last 4 bits-unaligned bytes before the padding.
        let mut bad = bytes;
        let n = bad.len();
        bad[n - 2] ^= 0x01;
        let err = decode_all(&bad, 2).unwrap_err();
        assert!(serial(&bad).is_err());
        assert_eq!(err.kind(), io::ErrorKind::InvalidData, "{err}");
    }

    #[test]
    fn data_after_a_stream_that_is_not_a_stream_is_an_error_as_in_the_serial_decoder() {
        let plain = text(100);
        for tail in [&b"junk"[..], &[0u8; 10][..], &b"BZh"[..]] {
            let mut bytes = compress(&plain, 9);
            bytes.extend_from_slice(tail);
            assert!(serial(&bytes).is_err());
            let mut out = Vec::new();
            let err = BlockDecoder::new(bytes.as_slice(), 2)
                .read_to_end(&mut out)
                .unwrap_err();
            assert_eq!(out, plain, "{err}");
        }
    }

    #[test]
    fn a_block_split_by_a_chance_magic_is_decoded_whole() {
        // Split one real block into two pieces at an arbitrary bit, as a magic found by
        // chance in its data would, and check the retry joins them again.
        let plain = text(2_000);
        let bytes = compress(&plain, 9);
        let mut d = BlockDecoder::new(bytes.as_slice(), 1);
        d.have(u64::MAX).unwrap();
        let start = 32;
        let end = d.next_marker(start + MARKER_BITS, b'9').unwrap().unwrap();
        let split = start + MARKER_BITS + (end - start - MARKER_BITS) / 3;
        let piece = |from: u64, to: u64, crc: u32| Piece {
            bits: d.copy_bits(from, to),
            len_bits: to - from,
            crc,
            level: b'9',
            at_byte: from / 8,
        };
        let crc = d.bits(start + 48, 32) as u32;
        let (a, b) = (piece(start + MARKER_BITS, split, crc), piece(split, end, 0));
        assert!(a.decode(Vec::new()).is_err() && b.decode(Vec::new()).is_err());
        let whole = piece(start + MARKER_BITS, end, crc);
        assert_eq!(whole.decode(b"old bytes".to_vec()).unwrap(), plain);
        // The reader, handed the two halves as the scan would have found them, joins them
        // and checks the stream's CRC against the first half's only.
        let mut r = BlockDecoder::new(&[][..], 1);
        r.scan = Scan::Done;
        for p in [a, b] {
            let p = Arc::new(p);
            let decoding = Decoding::start(Arc::clone(&p), Vec::new());
            r.queue.push_back(Item::Block(p, decoding));
        }
        r.queue.push_back(Item::StreamEnd { crc, at_byte: 0 });
        let mut out = Vec::new();
        r.read_to_end(&mut out).unwrap();
        assert_eq!(out, plain);
    }

    #[test]
    fn a_block_that_never_ends_is_corrupt_within_a_bounded_window() {
        // A header and a block magic followed by 1 MB without another magic: at level 1
        // no block is that long.
        let mut w = BitWriter::default();
        w.bytes.extend_from_slice(b"BZh1");
        w.len_bits = 32;
        w.push(BLOCK_MAGIC, 48);
        w.push(0, 32);
        let mut bytes = w.bytes;
        bytes.extend(std::iter::repeat_n(0x55u8, 1_000_000));
        let mut d = BlockDecoder::new(bytes.as_slice(), 2);
        let err = d.read_to_end(&mut Vec::new()).unwrap_err();
        assert_eq!(err.kind(), io::ErrorKind::InvalidData, "{err}");
        assert!(err.to_string().contains("no bzip2 block boundary"), "{err}");
        assert!(d.window.len() < 500_000, "{} bytes held", d.window.len());
    }

    #[test]
    fn bit_writer_appends_unaligned_runs_exactly() {
        let mut w = BitWriter::default();
        w.push(0b101, 3);
        w.push_bits(&[0xff, 0x80], 9);
        w.push(0, 2);
        w.push(1, 1);
        assert_eq!(w.len_bits, 15);
        assert_eq!(w.bytes, vec![0b1011_1111, 0b1111_0010]);
    }
}
