//! Opening a log file, plain or compressed: the compression is told by the file's first bytes
//! (gzip `1f 8b`, bzip2 `BZh`), never by its name.

use super::bzip2_blocks::BlockDecoder;
use super::carmen::{read_all, CarmenReader, ReaderOptions};
use super::error::LogError;
use super::record::{Param, Scan};
use super::ros::{bag_format, read_bag, BagOptions};
use super::stats::LogStats;
use std::fs::File;
use std::io::{self, BufRead, BufReader, Cursor, Read};
use std::path::Path;

/// Read buffer size for files and decoders.
const BUFFER_BYTES: usize = 1 << 16;

/// How a log file is compressed.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum Compression {
    /// Plain text.
    Plain,
    /// gzip (one or more concatenated members).
    Gzip,
    /// bzip2 (one or more concatenated streams).
    Bzip2,
}

impl Compression {
    /// Tells the compression from a file's first bytes (up to 3 are looked at).
    pub fn detect(magic: &[u8]) -> Compression {
        if magic.starts_with(&[0x1f, 0x8b]) {
            Compression::Gzip
        } else if magic.starts_with(b"BZh") {
            Compression::Bzip2
        } else {
            Compression::Plain
        }
    }

    /// Name used in messages: `"plain"`, `"gzip"`, `"bzip2"`.
    pub fn name(self) -> &'static str {
        match self {
            Compression::Plain => "plain",
            Compression::Gzip => "gzip",
            Compression::Bzip2 => "bzip2",
        }
    }
}

/// Reads up to `buf.len()` bytes, fewer only at end of input; how many were read.
pub(crate) fn read_prefix(r: &mut impl Read, buf: &mut [u8]) -> io::Result<usize> {
    let mut filled = 0;
    while filled < buf.len() {
        match r.read(&mut buf[filled..]) {
            Ok(0) => break,
            Ok(n) => filled += n,
            Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
            Err(e) => return Err(e),
        }
    }
    Ok(filled)
}

/// Wraps `input` (whose first bytes are not consumed yet) in the decoder its magic bytes call
/// for. Works on pipes too: the peeked bytes are put back in front.
pub fn decompressing_reader<R: Read + Send + 'static>(
    mut input: R,
) -> io::Result<(Box<dyn BufRead + Send>, Compression)> {
    let mut magic = [0u8; 3];
    let n = read_prefix(&mut input, &mut magic)?;
    let head = magic.get(..n).unwrap_or(&[]).to_vec();
    let compression = Compression::detect(&head);
    let whole = Cursor::new(head).chain(input);
    let reader: Box<dyn BufRead + Send> = match compression {
        Compression::Plain => Box::new(BufReader::with_capacity(BUFFER_BYTES, whole)),
        Compression::Gzip => Box::new(BufReader::with_capacity(
            BUFFER_BYTES,
            flate2::read::MultiGzDecoder::new(whole),
        )),
        // Blocks decoded on as many threads as the run's pool has, ahead of the reader.
        Compression::Bzip2 => Box::new(BufReader::with_capacity(
            BUFFER_BYTES,
            BlockDecoder::new(whole, rayon::current_num_threads()),
        )),
    };
    Ok((reader, compression))
}

/// Opens a CARMEN log, plain, gzip or bzip2 (told by its magic bytes), for streaming reading.
/// Errors name the file as `path` displays.
pub fn open_log(
    path: &Path,
    opts: &ReaderOptions,
) -> Result<CarmenReader<Box<dyn BufRead + Send>>, LogError> {
    let name = path.display().to_string();
    let open_error = |source| LogError::Open {
        file: name.clone(),
        source,
    };
    let file = File::open(path).map_err(open_error)?;
    let (reader, compression) = decompressing_reader(file).map_err(open_error)?;
    Ok(CarmenReader::new(reader, name.clone(), opts.clone()).with_compression(compression))
}

/// Reads a whole log of any format: a CARMEN log (plain, gzip or bzip2), a ROS 1 bag, a ROS 2
/// MCAP or SQLite bag, or a ROS 2 bag directory, told by the first bytes (a directory by its
/// `metadata.yaml`), never by the name. `bag` says how a bag becomes scans; CARMEN logs
/// ignore it. A log without any scan is an error.
pub fn read_log(
    path: &Path,
    opts: &ReaderOptions,
    bag: &BagOptions,
) -> Result<(Vec<Scan>, Vec<Param>, LogStats), LogError> {
    match bag_format(path)? {
        Some(_) => {
            let (scans, stats) = read_bag(path, opts, bag)?;
            Ok((scans, Vec::new(), stats))
        }
        None => read_all(path, opts),
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::Write;

    const TEXT: &str = "# a comment\nPARAM a 1 0 nohost 0\n";

    fn all_text(mut r: Box<dyn BufRead + Send>) -> String {
        let mut s = String::new();
        r.read_to_string(&mut s).unwrap();
        s
    }

    #[test]
    fn compression_is_told_by_magic_bytes() {
        assert_eq!(Compression::detect(&[0x1f, 0x8b, 8]), Compression::Gzip);
        assert_eq!(Compression::detect(b"BZh9"), Compression::Bzip2);
        assert_eq!(Compression::detect(b"FLA"), Compression::Plain);
        assert_eq!(Compression::detect(b"B"), Compression::Plain);
        assert_eq!(Compression::detect(b""), Compression::Plain);
    }

    #[test]
    fn plain_gzip_and_bzip2_inputs_give_the_same_text() {
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        gz.write_all(TEXT.as_bytes()).unwrap();
        let gz = gz.finish().unwrap();
        let mut bz = bzip2::write::BzEncoder::new(Vec::new(), bzip2::Compression::default());
        bz.write_all(TEXT.as_bytes()).unwrap();
        let bz = bz.finish().unwrap();
        for (bytes, want) in [
            (TEXT.as_bytes().to_vec(), Compression::Plain),
            (gz, Compression::Gzip),
            (bz, Compression::Bzip2),
        ] {
            let (r, c) = decompressing_reader(Cursor::new(bytes)).unwrap();
            assert_eq!(c, want);
            assert_eq!(all_text(r), TEXT);
        }
    }

    #[test]
    fn concatenated_gzip_members_are_all_read() {
        let mut bytes = Vec::new();
        for part in ["a\n", "b\n"] {
            let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::fast());
            gz.write_all(part.as_bytes()).unwrap();
            bytes.extend(gz.finish().unwrap());
        }
        let (r, _) = decompressing_reader(Cursor::new(bytes)).unwrap();
        assert_eq!(all_text(r), "a\nb\n");
    }

    #[test]
    fn tiny_files_shorter_than_the_magic_are_plain() {
        let (r, c) = decompressing_reader(Cursor::new(b"a".to_vec())).unwrap();
        assert_eq!(c, Compression::Plain);
        assert_eq!(all_text(r), "a");
    }

    #[test]
    fn a_gzip_file_named_clf_is_still_decompressed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("plain-name.clf");
        let mut gz = flate2::write::GzEncoder::new(Vec::new(), flate2::Compression::default());
        gz.write_all(TEXT.as_bytes()).unwrap();
        std::fs::write(&path, gz.finish().unwrap()).unwrap();
        let r = open_log(&path, &ReaderOptions::default()).unwrap();
        assert_eq!(r.compression(), Compression::Gzip);
    }

    #[test]
    fn a_missing_file_is_an_open_error_naming_it() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("nope.clf");
        let err = open_log(&path, &ReaderOptions::default()).err().unwrap();
        assert!(matches!(err, LogError::Open { .. }));
        assert!(err.to_string().contains("nope.clf"), "{err}");
    }
}
