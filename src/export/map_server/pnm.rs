//! A small netpbm reader (PGM P2/P5, PPM P3/P6; 8- and 16-bit) and the PGM P5 writer.
//!
//! The reader streams the raster in bounded chunks and classifies each pixel as it goes; the
//! result grows as pixels arrive, so memory follows the pixel data the file really holds, not
//! the size its header claims (a 20-byte file saying 1×100 000 000 pixels allocates nothing
//! large). The header is also checked against [`MAX_MAP_CELLS`].

use super::{MAX_MAP_CELLS, PGM_FREE, PGM_OCCUPIED, PGM_UNKNOWN};
use crate::export::error::ExportError;
use crate::export::{CellState, OccupancyImage};
use std::io::{self, BufRead, Write};
use std::path::Path;

/// Binary raster is read in chunks of at most this many bytes.
const CHUNK_BYTES: usize = 1 << 16;
/// The result vector starts with room for this many cells and grows as pixels arrive.
const INITIAL_CELLS: usize = 1 << 16;

/// The netpbm variants the reader understands.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
enum Kind {
    /// `P2`/`P3`: samples as decimal text.
    Ascii,
    /// `P5`/`P6`: samples as bytes (two big-endian bytes each when maxval > 255).
    Binary,
}

/// `true` when `magic` (the file's first bytes) is a netpbm format [`read_pnm`] accepts.
pub(super) fn is_pnm(magic: &[u8]) -> bool {
    matches!(magic, [b'P', b'2' | b'3' | b'5' | b'6', ..])
}

/// Reads a PGM/PPM image and classifies every pixel with `classify(grey)`, where `grey` is the
/// pixel's value (the mean of R, G, B for PPM) scaled to 0..=255. Returns
/// `(width, height, cells)` with `cells` in [`OccupancyImage`] order (bottom row first).
pub(super) fn read_pnm<R: BufRead>(
    r: &mut R,
    path: &Path,
    classify: impl Fn(f64) -> CellState,
) -> Result<(usize, usize, Vec<CellState>), ExportError> {
    let bad = |m: String| ExportError::bad_image(path, m);
    let mut src = Source { r, path };
    let mut magic = [0u8; 2];
    let n = src.fill(&mut magic)?;
    let (kind, channels) = match &magic[..n] {
        b"P2" => (Kind::Ascii, 1usize),
        b"P5" => (Kind::Binary, 1),
        b"P3" => (Kind::Ascii, 3),
        b"P6" => (Kind::Binary, 3),
        other => {
            return Err(bad(format!(
                "not a PGM/PPM file: expected magic P2, P3, P5 or P6, found {:?}",
                String::from_utf8_lossy(other)
            )))
        }
    };
    let width = src.header_number("width")?;
    let height = src.header_number("height")?;
    let maxval = src.header_number("maxval")?;
    if width == 0 || height == 0 {
        return Err(bad(format!(
            "the header says {width}×{height} pixels: no pixels"
        )));
    }
    let cells = (width as usize)
        .checked_mul(height as usize)
        .filter(|&c| c <= MAX_MAP_CELLS)
        .ok_or_else(|| {
            bad(format!(
                "the header says {width}×{height} pixels, more than the limit of \
                 {MAX_MAP_CELLS} cells (corrupt header, or a map too large to load)"
            ))
        })?;
    if !(1..=65535).contains(&maxval) {
        return Err(bad(format!("maxval {maxval} is outside 1..=65535")));
    }
    let (w, h) = (width as usize, height as usize);
    let scale = 255.0 / f64::from(maxval);
    // The result grows as pixels arrive (file order, top row first), so a short file with a
    // huge header costs memory for the pixels it has, not for the ones it claims.
    let mut out = Vec::with_capacity(cells.min(INITIAL_CELLS));
    let mut sample = [0u32; 3];
    let check = |v: u32, col: usize, row: usize| -> Result<u32, ExportError> {
        if v > maxval {
            Err(ExportError::bad_image(
                path,
                format!("pixel ({col}, {row}) from the top has value {v} above maxval {maxval}"),
            ))
        } else {
            Ok(v)
        }
    };
    match kind {
        Kind::Binary => {
            let bytes_per_sample = if maxval > 255 { 2 } else { 1 };
            let pixel_len = channels * bytes_per_sample;
            let chunk_pixels = (CHUNK_BYTES / pixel_len).min(cells);
            let mut buf = vec![0u8; chunk_pixels * pixel_len];
            while out.len() < cells {
                let want = (cells - out.len()).min(chunk_pixels) * pixel_len;
                let chunk = buf.get_mut(..want).unwrap_or_default();
                let got = src.fill(chunk)?;
                if got < want {
                    let total = cells as u64 * pixel_len as u64;
                    let have = out.len() as u64 * pixel_len as u64 + got as u64;
                    return Err(bad(format!(
                        "truncated: the header says {w}×{h} pixels ({total} bytes of pixel \
                         data) but the file has only {have}"
                    )));
                }
                for px in chunk.chunks_exact(pixel_len) {
                    let (i, j) = (out.len() % w, out.len() / w);
                    for (c, s) in px.chunks_exact(bytes_per_sample).enumerate().take(3) {
                        let v = match s {
                            [b] => u32::from(*b),
                            [hi, lo] => u32::from(*hi) << 8 | u32::from(*lo),
                            _ => 0,
                        };
                        sample[c] = check(v, i, j)?;
                    }
                    out.push(classify(grey(&sample[..channels], scale)));
                }
            }
        }
        Kind::Ascii => {
            let total = cells as u64 * channels as u64;
            let mut read = 0u64;
            while out.len() < cells {
                let (i, j) = (out.len() % w, out.len() / w);
                for s in sample.iter_mut().take(channels) {
                    let v = src.number()?.ok_or_else(|| {
                        bad(format!(
                            "truncated: the header says {w}×{h} pixels ({total} samples) \
                             but the file has only {read}"
                        ))
                    })?;
                    *s = check(v, i, j)?;
                    read += 1;
                }
                out.push(classify(grey(&sample[..channels], scale)));
            }
        }
    }
    // File rows are top first; our row 0 is the bottom.
    flip_rows(&mut out, w);
    Ok((w, h, out))
}

/// Reverses the order of the rows of `w` cells in `cells`, in place.
fn flip_rows(cells: &mut [CellState], w: usize) {
    let h = cells.len().checked_div(w).unwrap_or(0);
    for j in 0..h / 2 {
        let (top, bottom) = cells.split_at_mut((h - 1 - j) * w);
        if let (Some(a), Some(b)) = (top.get_mut(j * w..(j + 1) * w), bottom.get_mut(..w)) {
            a.swap_with_slice(b);
        }
    }
}

/// Mean of the samples, scaled to 0..=255.
fn grey(samples: &[u32], scale: f64) -> f64 {
    let sum: u32 = samples.iter().sum();
    f64::from(sum) / samples.len().max(1) as f64 * scale
}

/// The header and ASCII-raster tokenizer over a buffered reader.
struct Source<'a, R> {
    r: &'a mut R,
    path: &'a Path,
}

impl<R: BufRead> Source<'_, R> {
    fn io_err(&self, e: io::Error) -> ExportError {
        ExportError::io(self.path, "read", e)
    }

    /// Reads until `buf` is full or the input ends; returns the number of bytes read.
    fn fill(&mut self, buf: &mut [u8]) -> Result<usize, ExportError> {
        let mut n = 0;
        while n < buf.len() {
            match self.r.read(&mut buf[n..]) {
                Ok(0) => break,
                Ok(k) => n += k,
                Err(e) if e.kind() == io::ErrorKind::Interrupted => {}
                Err(e) => return Err(self.io_err(e)),
            }
        }
        Ok(n)
    }

    fn next_byte(&mut self) -> Result<Option<u8>, ExportError> {
        let mut b = [0u8; 1];
        Ok((self.fill(&mut b)? == 1).then_some(b[0]))
    }

    /// The next decimal number, skipping whitespace and `#` comments; `None` at the end of
    /// the input. The byte after the digits (whitespace, or the end) is consumed.
    fn number(&mut self) -> Result<Option<u32>, ExportError> {
        let first = loop {
            match self.next_byte()? {
                None => return Ok(None),
                Some(b'#') => {
                    while !matches!(self.next_byte()?, None | Some(b'\n') | Some(b'\r')) {}
                }
                Some(b) if b.is_ascii_whitespace() => {}
                Some(b) => break b,
            }
        };
        if !first.is_ascii_digit() {
            return Err(ExportError::bad_image(
                self.path,
                format!("expected a number, found {:?}", char::from(first)),
            ));
        }
        let mut v = u64::from(first - b'0');
        loop {
            match self.next_byte()? {
                Some(b) if b.is_ascii_digit() => {
                    v = v * 10 + u64::from(b - b'0');
                    if v > u64::from(u32::MAX) {
                        return Err(ExportError::bad_image(self.path, "number too large"));
                    }
                }
                None => break,
                Some(b) if b.is_ascii_whitespace() => break,
                Some(b) => {
                    return Err(ExportError::bad_image(
                        self.path,
                        format!("unexpected {:?} after a number", char::from(b)),
                    ))
                }
            }
        }
        Ok(Some(v as u32))
    }

    fn header_number(&mut self, what: &str) -> Result<u32, ExportError> {
        self.number()
            .map_err(|e| match e {
                ExportError::BadImage { path, message } => ExportError::BadImage {
                    path,
                    message: format!("bad header {what}: {message}"),
                },
                other => other,
            })?
            .ok_or_else(|| {
                ExportError::bad_image(
                    self.path,
                    format!("the file ends in the header, before the {what}"),
                )
            })
    }
}

/// Writes `image` as PGM P5 (maxval 255, top row first): 254 free, 0 occupied, 205 unknown.
pub(super) fn write_pgm(w: &mut dyn Write, image: &OccupancyImage) -> io::Result<()> {
    if image.width == 0 || image.cells.len() != image.width * image.height {
        return Err(io::Error::new(
            io::ErrorKind::InvalidInput,
            "image size does not match its cells",
        ));
    }
    write!(
        w,
        "P5\n# gridslam occupancy map, {} m/cell: {PGM_FREE} free, {PGM_OCCUPIED} occupied, \
         {PGM_UNKNOWN} unknown\n{} {}\n255\n",
        image.resolution_m, image.width, image.height
    )?;
    let mut row_bytes = vec![0u8; image.width];
    for row in image.cells.chunks_exact(image.width).rev() {
        for (b, c) in row_bytes.iter_mut().zip(row) {
            *b = match c {
                CellState::Free => PGM_FREE,
                CellState::Occupied => PGM_OCCUPIED,
                CellState::Unknown => PGM_UNKNOWN,
            };
        }
        w.write_all(&row_bytes)?;
    }
    Ok(())
}

#[cfg(test)]
mod tests {
    use super::*;

    fn read(bytes: &[u8]) -> Result<(usize, usize, Vec<u8>), ExportError> {
        let (w, h, cells) = read_pnm(&mut &bytes[..], Path::new("m.pgm"), |g| {
            if g < 100.0 {
                CellState::Occupied
            } else if g > 250.0 {
                CellState::Free
            } else {
                CellState::Unknown
            }
        })?;
        let code = cells
            .iter()
            .map(|c| match c {
                CellState::Free => b'.',
                CellState::Occupied => b'#',
                CellState::Unknown => b'?',
            })
            .collect();
        Ok((w, h, code))
    }

    #[test]
    fn p5_rows_are_flipped_to_bottom_first_and_comments_skipped() {
        let mut f = b"P5\n# c1\n3 # c2\n2\n255\n".to_vec();
        f.extend([0, 254, 205, 254, 254, 254]); // top row, then bottom row
        let (w, h, cells) = read(&f).unwrap();
        assert_eq!((w, h), (3, 2));
        assert_eq!(cells, b"...#.?");
    }

    #[test]
    fn p2_ascii_and_16_bit_p5_and_p6_are_read() {
        let (_, _, cells) = read(b"P2 2 1 15\n0 15").unwrap();
        assert_eq!(cells, b"#.");
        let mut f = b"P5 2 1 65535\n".to_vec();
        f.extend([0xff, 0xff, 0x00, 0x10]);
        assert_eq!(read(&f).unwrap().2, b".#");
        let mut f = b"P6 1 1 255\n".to_vec();
        f.extend([255, 0, 0]); // mean 85
        assert_eq!(read(&f).unwrap().2, b"#");
        assert_eq!(read(b"P3 1 1 255 255 255 252").unwrap().2, b".");
    }

    #[test]
    fn bad_magic_is_rejected() {
        for f in [&b"P4 1 1\n\0"[..], b"GIF89a", b"", b"P"] {
            let msg = read(f).unwrap_err().to_string();
            assert!(msg.contains("magic") && msg.contains("m.pgm"), "{msg}");
        }
    }

    #[test]
    fn huge_or_overflowing_header_is_rejected_before_allocating() {
        for f in [
            &b"P5 4294967295 4294967295 255\n"[..],
            b"P5 20000 20000 255\n",
        ] {
            let msg = read(f).unwrap_err().to_string();
            assert!(msg.contains("limit"), "{msg}");
        }
        let msg = read(b"P5 99999999999 1 255\n").unwrap_err().to_string();
        assert!(msg.contains("too large"), "{msg}");
    }

    #[test]
    fn truncated_raster_is_rejected_with_byte_counts() {
        let mut f = b"P5 4 3 255\n".to_vec();
        f.extend([254; 7]);
        let msg = read(&f).unwrap_err().to_string();
        assert!(
            msg.contains("truncated") && msg.contains("12 bytes") && msg.contains("only 7"),
            "{msg}"
        );
        let msg = read(b"P2 2 2 255\n1 2 3").unwrap_err().to_string();
        assert!(msg.contains("truncated") && msg.contains("only 3"), "{msg}");
        let msg = read(b"P5 2 2").unwrap_err().to_string();
        assert!(msg.contains("ends in the header"), "{msg}");
    }

    #[test]
    fn bad_header_values_and_samples_are_rejected() {
        assert!(read(b"P5 0 3 255\n")
            .unwrap_err()
            .to_string()
            .contains("no pixels"));
        assert!(read(b"P5 1 1 0\n\0")
            .unwrap_err()
            .to_string()
            .contains("maxval"));
        assert!(read(b"P5 1 1 70000\n\0")
            .unwrap_err()
            .to_string()
            .contains("maxval"));
        assert!(read(b"P5 x 1 255\n")
            .unwrap_err()
            .to_string()
            .contains("width"));
        let msg = read(b"P2 1 1 15\n16").unwrap_err().to_string();
        assert!(msg.contains("above maxval"), "{msg}");
        let mut f = b"P5 1 1 100\n".to_vec();
        f.push(200);
        assert!(read(&f).unwrap_err().to_string().contains("above maxval"));
    }

    #[test]
    fn raster_larger_than_one_chunk_keeps_every_pixel_in_place() {
        // 16-bit P6 rows of 300 pixels, 75 rows (odd): 135 000 bytes, three read chunks.
        let (w, h) = (300usize, 75usize);
        let mut f = format!("P6 {w} {h} 65535\n").into_bytes();
        let grey_of = |col: usize, row: usize| -> u8 {
            match (col * 7 + row * 13) % 3 {
                0 => 0,
                1 => 255,
                _ => 180,
            }
        };
        for row in 0..h {
            for col in 0..w {
                let g = grey_of(col, row);
                f.extend([g, g, g, g, g, g]);
            }
        }
        let (rw, rh, cells) = read(&f).unwrap();
        assert_eq!((rw, rh), (w, h));
        for row in 0..h {
            for col in 0..w {
                let want = match grey_of(col, row) {
                    0 => b'#',
                    255 => b'.',
                    _ => b'?',
                };
                // Result row 0 is the file's last row.
                assert_eq!(cells[(h - 1 - row) * w + col], want, "({col}, {row})");
            }
        }
    }

    #[test]
    fn short_file_with_huge_header_is_reported_truncated() {
        // Regression: these headers made the reader allocate the claimed size (95 MiB for the
        // result, 600 MB for the P6 row buffer) before finding the data missing.
        let msg = read(b"P5 1 100000000 65535\n\x01\x02\x03")
            .unwrap_err()
            .to_string();
        assert!(msg.contains("truncated") && msg.contains("only 3"), "{msg}");
        let msg = read(b"P6 100000000 1 65535\n").unwrap_err().to_string();
        assert!(
            msg.contains("truncated") && msg.contains("600000000 bytes"),
            "{msg}"
        );
        let msg = read(b"P3 10000 10000 255\n1 2").unwrap_err().to_string();
        assert!(msg.contains("truncated") && msg.contains("only 2"), "{msg}");
    }

    #[test]
    fn written_pgm_has_header_and_top_row_first() {
        let mut img = OccupancyImage::new(2, 2, 0.05, 0.0, 0.0, CellState::Unknown);
        img.set(0, 1, CellState::Occupied); // top-left
        img.set(1, 0, CellState::Free); // bottom-right
        let mut out = Vec::new();
        write_pgm(&mut out, &img).unwrap();
        let text = String::from_utf8_lossy(&out);
        assert!(text.starts_with("P5\n#"), "{text}");
        assert!(out.ends_with(b"2 2\n255\n\x00\xcd\xcd\xfe"), "{out:?}");
    }
}
