//! ROS map_server maps: a PGM image plus a YAML file describing its geometry and how to read
//! its pixels.
//!
//! Writing follows `map_saver`: PGM P5, maxval 255, top row (largest y) first, 254 free,
//! 0 occupied, 205 unknown, and a YAML with `image`, `resolution`, `origin: [x, y, yaw]` (the
//! lower-left corner of the lower-left pixel), `negate: 0`, `occupied_thresh: 0.65`,
//! `free_thresh: 0.196` and `mode: trinary`.
//!
//! Reading follows map_server's classification (see [`MapYaml::classify`]) for PGM/PPM
//! (P2, P3, P5, P6, 8 or 16 bit) and PNG (grey, grey+alpha, RGB, RGBA; 8 or 16 bit) images.
//! gridslam keeps three cell states, so `scale` mode reads like `trinary`, and `raw` mode's
//! values 0..=100 are thresholded the same way.

mod pnm;
mod yaml;

use super::atomic::write_atomically;
use super::error::ExportError;
use super::{CellState, OccupancyImage};
use std::fs::File;
use std::io::{self, BufReader, Read};
use std::path::{Component, Path, PathBuf};

/// PGM value `map_saver` writes for a free cell.
pub const PGM_FREE: u8 = 254;
/// PGM value `map_saver` writes for an occupied cell.
pub const PGM_OCCUPIED: u8 = 0;
/// PGM value `map_saver` writes for an unknown cell.
pub const PGM_UNKNOWN: u8 = 205;
/// `occupied_thresh` gridslam writes (map_saver's).
pub const DEFAULT_OCCUPIED_THRESH: f64 = 0.65;
/// `free_thresh` gridslam writes (map_saver's).
pub const DEFAULT_FREE_THRESH: f64 = 0.196;
/// The largest image [`load_map`] accepts, in cells (a guard against corrupt headers; a
/// 500 m × 500 m map at 5 cm is 1e8 cells).
pub const MAX_MAP_CELLS: usize = 100_000_000;
/// The largest YAML file [`MapYaml::read`] accepts, in bytes.
const MAX_YAML_BYTES: u64 = 1 << 20;

/// How map_server turns pixel values into occupancy (`mode:` in the YAML).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum MapMode {
    /// Thresholded into free / occupied / unknown (the default when `mode` is absent).
    #[default]
    Trinary,
    /// map_server: intermediate values become occupancy 1..99. gridslam keeps three states,
    /// so it reads like [`MapMode::Trinary`].
    Scale,
    /// map_server: the pixel value is the occupancy 0..=100 itself, other values unknown.
    Raw,
}

impl MapMode {
    /// The YAML spelling: `trinary`, `scale` or `raw`.
    pub fn as_str(self) -> &'static str {
        match self {
            MapMode::Trinary => "trinary",
            MapMode::Scale => "scale",
            MapMode::Raw => "raw",
        }
    }
}

/// The contents of a map_server YAML file.
#[derive(Debug, Clone, PartialEq)]
pub struct MapYaml {
    /// The image file, relative to the YAML file's directory unless absolute.
    pub image: String,
    /// Cell size, metres (`resolution`).
    pub resolution_m: f64,
    /// `[x_m, y_m, yaw_rad]` of the lower-left corner of the lower-left pixel (`origin`).
    pub origin: [f64; 3],
    /// Whether white means occupied (`negate`; optional when reading, default 0).
    pub negate: bool,
    /// Occupancy probability above which a pixel is occupied (`occupied_thresh`).
    pub occupied_thresh: f64,
    /// Occupancy probability below which a pixel is free (`free_thresh`).
    pub free_thresh: f64,
    /// Pixel interpretation (`mode`; optional, default trinary).
    pub mode: MapMode,
}

impl MapYaml {
    /// The YAML gridslam writes for `map`, naming `image` as its picture.
    pub fn for_map(map: &OccupancyImage, image: impl Into<String>) -> Self {
        MapYaml {
            image: image.into(),
            resolution_m: map.resolution_m,
            origin: [map.origin_x_m, map.origin_y_m, map.origin_yaw_rad],
            negate: false,
            occupied_thresh: DEFAULT_OCCUPIED_THRESH,
            free_thresh: DEFAULT_FREE_THRESH,
            mode: MapMode::Trinary,
        }
    }

    /// Reads and validates a map YAML file.
    ///
    /// Required keys: `image`, `resolution`, `origin`, `occupied_thresh`, `free_thresh`;
    /// optional: `negate` (0/1/true/false, default 0), `mode` (default trinary); other keys
    /// are ignored. Errors name the file, and the line where there is one.
    pub fn read(path: &Path) -> Result<Self, ExportError> {
        let file = File::open(path).map_err(|e| ExportError::io(path, "open", e))?;
        let mut bytes = Vec::new();
        file.take(MAX_YAML_BYTES + 1)
            .read_to_end(&mut bytes)
            .map_err(|e| ExportError::io(path, "read", e))?;
        if bytes.len() as u64 > MAX_YAML_BYTES {
            return Err(ExportError::invalid(
                path,
                "file",
                format!(
                    "larger than {MAX_YAML_BYTES} bytes: not a map YAML (pass the .yaml file, \
                     not the image)"
                ),
            ));
        }
        let text = String::from_utf8(bytes).map_err(|_| {
            ExportError::invalid(
                path,
                "file",
                "not UTF-8 text: not a map YAML (pass the .yaml file, not the image)",
            )
        })?;
        Self::parse(&text, path)
    }

    /// Parses and validates map YAML text; `path` is only used in error messages.
    pub fn parse(text: &str, path: &Path) -> Result<Self, ExportError> {
        yaml::parse(text, path)
    }

    /// The YAML text (shortest round-trip decimal forms for all numbers).
    pub fn to_yaml(&self) -> String {
        yaml::render(self)
    }

    /// Checks the values: resolution finite and > 0, origin finite, both thresholds in
    /// [0, 1] with `free_thresh < occupied_thresh`. `path` names the file in the error.
    pub fn validate(&self, path: &Path) -> Result<(), ExportError> {
        if !(self.resolution_m.is_finite() && self.resolution_m > 0.0) {
            return Err(ExportError::invalid(
                path,
                "resolution",
                format!(
                    "must be a positive number of metres per cell, found {}",
                    self.resolution_m
                ),
            ));
        }
        if !self.origin.iter().all(|v| v.is_finite()) {
            return Err(ExportError::invalid(
                path,
                "origin",
                format!("must be three finite numbers, found {:?}", self.origin),
            ));
        }
        for (key, v) in [
            ("occupied_thresh", self.occupied_thresh),
            ("free_thresh", self.free_thresh),
        ] {
            if !(0.0..=1.0).contains(&v) {
                return Err(ExportError::invalid(
                    path,
                    key,
                    format!("must be a probability in [0, 1], found {v}"),
                ));
            }
        }
        if self.free_thresh >= self.occupied_thresh {
            return Err(ExportError::invalid(
                path,
                "free_thresh",
                format!(
                    "must be below occupied_thresh, found free_thresh {} >= occupied_thresh {}",
                    self.free_thresh, self.occupied_thresh
                ),
            ));
        }
        Ok(())
    }

    /// Where the image is: [`MapYaml::image`] resolved against the directory of `yaml_path`
    /// unless it is absolute.
    pub fn image_path(&self, yaml_path: &Path) -> PathBuf {
        let image = Path::new(&self.image);
        if image.is_absolute() {
            image.to_path_buf()
        } else {
            yaml_path.parent().unwrap_or(Path::new("")).join(image)
        }
    }

    /// The state of a pixel whose colour channels average `grey` (0..=255), as map_server
    /// reads it:
    ///
    /// - `v = 255 - grey` if `negate`, else `grey`;
    /// - trinary and scale: `p = (255 - v) / 255`; `p > occupied_thresh` → occupied,
    ///   `p < free_thresh` → free, else unknown (scale's intermediate levels are unknown
    ///   here since gridslam keeps three states);
    /// - raw: `v` is the occupancy in percent: `v > 100` (map_server's 255 = -1) → unknown,
    ///   else `p = v / 100` is thresholded with the same strict comparisons as trinary;
    /// - a fully `transparent` pixel (alpha 0) is unknown in every mode. (map_server only
    ///   looks at alpha for scale mode's intermediate levels; a transparent pixel is "no data"
    ///   to image editors, so gridslam treats it so.)
    pub fn classify(&self, grey: f64, transparent: bool) -> CellState {
        if transparent {
            return CellState::Unknown;
        }
        let v = if self.negate { 255.0 - grey } else { grey };
        let p = match self.mode {
            MapMode::Trinary | MapMode::Scale => (255.0 - v) / 255.0,
            MapMode::Raw if v > 100.0 => return CellState::Unknown,
            MapMode::Raw => v / 100.0,
        };
        if p > self.occupied_thresh {
            CellState::Occupied
        } else if p < self.free_thresh {
            CellState::Free
        } else {
            CellState::Unknown
        }
    }
}

/// Writes `image` as a map_server map: `pgm_path` (PGM P5) then `yaml_path`, each atomically,
/// so the YAML never names a missing or half-written image.
///
/// The YAML's `image:` is the PGM's path relative to the YAML's directory when the PGM lies
/// in or below it (normally just `map.pgm`), else the PGM's absolute path.
pub fn save_map(
    image: &OccupancyImage,
    pgm_path: &Path,
    yaml_path: &Path,
) -> Result<(), ExportError> {
    check_image(image, pgm_path)?;
    if pgm_path == yaml_path {
        return Err(ExportError::invalid(
            yaml_path,
            "path",
            "the PGM and the YAML need different file names",
        ));
    }
    let yaml = MapYaml::for_map(image, image_field(pgm_path, yaml_path)?);
    yaml.validate(yaml_path)?;
    write_atomically(pgm_path, |w| pnm::write_pgm(w, image))?;
    let text = yaml.to_yaml();
    write_atomically(yaml_path, |w| w.write_all(text.as_bytes()))
}

/// Loads a map_server map from its YAML file: the image (PGM/PPM or PNG) classified per
/// [`MapYaml::classify`], with resolution and origin from the YAML.
///
/// Corrupt input gives an error naming the file: bad magic, an image larger than
/// [`MAX_MAP_CELLS`] (checked before allocating), truncated pixel data, a missing image.
pub fn load_map(yaml_path: &Path) -> Result<OccupancyImage, ExportError> {
    let yaml = MapYaml::read(yaml_path)?;
    let image_path = yaml.image_path(yaml_path);
    let file = File::open(&image_path).map_err(|e| {
        if e.kind() == io::ErrorKind::NotFound {
            ExportError::MissingImage {
                path: image_path.clone(),
                yaml: yaml_path.to_path_buf(),
            }
        } else {
            ExportError::io(&image_path, "open", e)
        }
    })?;
    let mut reader = BufReader::new(file);
    let magic = {
        use std::io::BufRead;
        let buf = reader
            .fill_buf()
            .map_err(|e| ExportError::io(&image_path, "read", e))?;
        buf.get(..8).unwrap_or(buf).to_vec()
    };
    let (width, height, cells) = if pnm::is_pnm(&magic) {
        pnm::read_pnm(&mut reader, &image_path, |g| yaml.classify(g, false))?
    } else if magic.starts_with(b"\x89PNG\r\n\x1a\n") {
        drop(reader);
        read_png(&image_path, &yaml)?
    } else {
        return Err(ExportError::bad_image(
            &image_path,
            "unsupported format: expected a PGM/PPM (P2, P3, P5, P6) or PNG file",
        ));
    };
    let [origin_x_m, origin_y_m, origin_yaw_rad] = yaml.origin;
    Ok(OccupancyImage {
        width,
        height,
        resolution_m: yaml.resolution_m,
        origin_x_m,
        origin_y_m,
        origin_yaw_rad,
        cells,
    })
}

/// Decodes a PNG and classifies its pixels (bottom row first in the result).
fn read_png(path: &Path, yaml: &MapYaml) -> Result<(usize, usize, Vec<CellState>), ExportError> {
    let bad = |e: image::ImageError| ExportError::bad_image(path, e.to_string());
    let (w, h) = image::image_dimensions(path).map_err(bad)?;
    let (w, h) = (w as usize, h as usize);
    let n = w
        .checked_mul(h)
        .filter(|&n| n > 0 && n <= MAX_MAP_CELLS)
        .ok_or_else(|| {
            ExportError::bad_image(
                path,
                format!("{w}×{h} pixels: outside 1..={MAX_MAP_CELLS} cells"),
            )
        })?;
    // Deflate expands at most 1032:1, so a real PNG cannot decode to more than about
    // 1100 times its size: a tiny file whose header claims a huge raster is refused before
    // the decoder allocates it.
    let file_len = std::fs::metadata(path)
        .map_err(|e| ExportError::io(path, "read", e))?
        .len();
    let mut limits = image::Limits::default();
    limits.max_alloc = Some(file_len.saturating_mul(1100).max(1 << 20));
    let mut reader = image::ImageReader::open(path)
        .map_err(|e| ExportError::io(path, "open", e))?
        .with_guessed_format()
        .map_err(|e| ExportError::io(path, "read", e))?;
    reader.limits(limits);
    let img = reader.decode().map_err(bad)?;
    let colour = img.color();
    let channels = usize::from(colour.channel_count());
    let colour_channels = if colour.has_alpha() {
        channels - 1
    } else {
        channels
    };
    let mut cells = vec![CellState::Unknown; n];
    let rows = cells.chunks_exact_mut(w).rev(); // image rows are top first
    let eight_bit = usize::from(colour.bytes_per_pixel()) == channels;
    if eight_bit {
        let bytes = img.as_bytes();
        for (row, src) in rows.zip(bytes.chunks_exact(w * channels)) {
            for (cell, px) in row.iter_mut().zip(src.chunks_exact(channels)) {
                let sum: u32 = px.iter().take(colour_channels).map(|&b| u32::from(b)).sum();
                let grey = f64::from(sum) / colour_channels as f64;
                let transparent = colour.has_alpha() && px.last() == Some(&0);
                *cell = yaml.classify(grey, transparent);
            }
        }
    } else {
        let rgba = img.into_rgba16();
        for (row, src) in rows.zip(rgba.as_raw().chunks_exact(w * 4)) {
            for (cell, px) in row.iter_mut().zip(src.chunks_exact(4)) {
                let sum: u32 = px.iter().take(3).map(|&v| u32::from(v)).sum();
                let grey = f64::from(sum) / 3.0 * 255.0 / 65535.0;
                *cell = yaml.classify(grey, px.get(3) == Some(&0));
            }
        }
    }
    Ok((w, h, cells))
}

/// The image must be consistent and have a usable geometry before it is written.
fn check_image(image: &OccupancyImage, path: &Path) -> Result<(), ExportError> {
    if image.width == 0 || image.height == 0 {
        return Err(ExportError::invalid(
            path,
            "map",
            format!(
                "has {}×{} cells: nothing to write",
                image.width, image.height
            ),
        ));
    }
    check_cell_count(image, path)?;
    if !(image.origin_x_m.is_finite()
        && image.origin_y_m.is_finite()
        && image.origin_yaw_rad.is_finite())
    {
        return Err(ExportError::invalid(path, "map origin", "is not finite"));
    }
    Ok(())
}

/// The YAML's `image:` value for a PGM at `pgm_path`.
fn image_field(pgm_path: &Path, yaml_path: &Path) -> Result<String, ExportError> {
    let yaml_dir = yaml_path.parent().unwrap_or(Path::new(""));
    let relative = if yaml_dir.as_os_str().is_empty() {
        pgm_path.is_relative().then_some(pgm_path)
    } else {
        pgm_path.strip_prefix(yaml_dir).ok()
    }
    .filter(|r| r.components().all(|c| matches!(c, Component::Normal(_))));
    let chosen = match relative {
        Some(r) => r.to_path_buf(),
        None => std::path::absolute(pgm_path)
            .map_err(|e| ExportError::io(pgm_path, "resolve the absolute path of", e))?,
    };
    let parts: Option<Vec<&str>> = if relative.is_some() {
        // Relative names use '/' on every platform, as map files are shared.
        chosen
            .components()
            .map(|c| c.as_os_str().to_str())
            .collect()
    } else {
        chosen.to_str().map(|s| vec![s])
    };
    parts.map(|p| p.join("/")).ok_or_else(|| {
        ExportError::invalid(
            pgm_path,
            "path",
            "is not valid UTF-8, which YAML cannot hold",
        )
    })
}

/// The error for a map whose `cells` do not number `width × height`.
pub(crate) fn check_cell_count(image: &OccupancyImage, path: &Path) -> Result<(), ExportError> {
    if image.width.checked_mul(image.height) == Some(image.cells.len()) {
        return Ok(());
    }
    Err(ExportError::invalid(
        path,
        "map",
        format!(
            "is {}×{} but holds {} cells",
            image.width,
            image.height,
            image.cells.len()
        ),
    ))
}

#[cfg(test)]
mod tests;
