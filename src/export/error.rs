//! The error type of map, preview and trajectory export and of map_server import.
//!
//! Every variant names the file it is about, so a message printed on its own still tells the
//! user which file to look at.

use std::io;
use std::path::{Path, PathBuf};

/// What went wrong while writing or reading an exported file.
#[derive(Debug, thiserror::Error)]
pub enum ExportError {
    /// An I/O operation failed; `action` says which ("create a temporary file next to",
    /// "write", "read", ...).
    #[error("cannot {action} '{}': {source}", path.display())]
    Io {
        /// The file the operation was about.
        path: PathBuf,
        /// What was being done, as a verb phrase completing "cannot ... 'path'".
        action: &'static str,
        /// The underlying error.
        #[source]
        source: io::Error,
    },

    /// The disk (or quota) ran full; the destination was left as it was.
    #[error(
        "disk full while writing '{}': free some space or write elsewhere; \
         the previous file (if any) is unchanged",
        path.display()
    )]
    DiskFull {
        /// The file being written.
        path: PathBuf,
    },

    /// The directory a file should be written into does not exist.
    #[error(
        "cannot write '{}': directory '{}' does not exist; create it first",
        path.display(),
        dir.display()
    )]
    MissingDirectory {
        /// The file to be written.
        path: PathBuf,
        /// Its (missing) directory.
        dir: PathBuf,
    },

    /// The directory a file should be written into does not allow creating files.
    #[error(
        "cannot write '{}': directory '{}' is not writable (permission denied)",
        path.display(),
        dir.display()
    )]
    NotWritable {
        /// The file to be written.
        path: PathBuf,
        /// Its directory.
        dir: PathBuf,
    },

    /// A line of a text file (map YAML, TUM trajectory) could not be understood.
    #[error("'{}' line {line}: {message}", path.display())]
    Syntax {
        /// The file.
        path: PathBuf,
        /// 1-based line number.
        line: usize,
        /// What is wrong and what was expected.
        message: String,
    },

    /// A required key is missing from a map YAML file.
    #[error(
        "'{}': missing required key '{key}' (a map_server YAML needs image, resolution, \
         origin, occupied_thresh and free_thresh)",
        path.display()
    )]
    MissingKey {
        /// The YAML file.
        path: PathBuf,
        /// The missing key.
        key: &'static str,
    },

    /// A value is well-formed but not acceptable (e.g. a resolution of 0, thresholds out of
    /// order, a non-finite pose).
    #[error("'{}': {what}: {message}", path.display())]
    InvalidValue {
        /// The file the value belongs to (read from or to be written to).
        path: PathBuf,
        /// Which value (a YAML key, "pose 12", "scale", ...).
        what: String,
        /// Why it is rejected and what is accepted.
        message: String,
    },

    /// The map image named by a YAML file does not exist.
    #[error(
        "map image '{}' (named by 'image:' in '{}') does not exist",
        path.display(),
        yaml.display()
    )]
    MissingImage {
        /// The resolved image path.
        path: PathBuf,
        /// The YAML file that names it.
        yaml: PathBuf,
    },

    /// A map image is corrupt, truncated, too large or in an unsupported format.
    #[error("map image '{}': {message}", path.display())]
    BadImage {
        /// The image file.
        path: PathBuf,
        /// What is wrong with it.
        message: String,
    },
}

/// `e` is the operating system's "no space left on device" (ENOSPC on Unix,
/// ERROR_DISK_FULL / ERROR_HANDLE_DISK_FULL on Windows).
///
/// (`io::ErrorKind::StorageFull` is newer than the crate's minimum Rust version, so the raw
/// codes are checked; on current Rust both agree.)
pub(crate) fn is_disk_full(e: &io::Error) -> bool {
    #[cfg(unix)]
    const CODES: &[i32] = &[28]; // ENOSPC
    #[cfg(windows)]
    const CODES: &[i32] = &[39, 112]; // ERROR_HANDLE_DISK_FULL, ERROR_DISK_FULL
    #[cfg(not(any(unix, windows)))]
    const CODES: &[i32] = &[];
    e.raw_os_error().is_some_and(|c| CODES.contains(&c))
}

impl ExportError {
    /// An I/O error about `path`, turned into [`ExportError::DiskFull`] when it is one.
    pub(crate) fn io(path: &Path, action: &'static str, source: io::Error) -> Self {
        if is_disk_full(&source) {
            ExportError::DiskFull {
                path: path.to_path_buf(),
            }
        } else {
            ExportError::Io {
                path: path.to_path_buf(),
                action,
                source,
            }
        }
    }

    /// A [`ExportError::BadImage`] about `path`.
    pub(crate) fn bad_image(path: &Path, message: impl Into<String>) -> Self {
        ExportError::BadImage {
            path: path.to_path_buf(),
            message: message.into(),
        }
    }

    /// A [`ExportError::Syntax`] about `path` at 1-based `line`.
    pub(crate) fn syntax(path: &Path, line: usize, message: impl Into<String>) -> Self {
        ExportError::Syntax {
            path: path.to_path_buf(),
            line,
            message: message.into(),
        }
    }

    /// A [`ExportError::InvalidValue`] about `path`.
    pub(crate) fn invalid(
        path: &Path,
        what: impl Into<String>,
        message: impl Into<String>,
    ) -> Self {
        ExportError::InvalidValue {
            path: path.to_path_buf(),
            what: what.into(),
            message: message.into(),
        }
    }

    /// The file this error is about.
    pub fn path(&self) -> &Path {
        match self {
            ExportError::Io { path, .. }
            | ExportError::DiskFull { path }
            | ExportError::MissingDirectory { path, .. }
            | ExportError::NotWritable { path, .. }
            | ExportError::Syntax { path, .. }
            | ExportError::MissingKey { path, .. }
            | ExportError::InvalidValue { path, .. }
            | ExportError::MissingImage { path, .. }
            | ExportError::BadImage { path, .. } => path,
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn enospc_becomes_disk_full_naming_the_file() {
        #[cfg(unix)]
        let raw = 28;
        #[cfg(windows)]
        let raw = 112;
        #[cfg(any(unix, windows))]
        {
            let e = ExportError::io(
                Path::new("out/map.pgm"),
                "write",
                io::Error::from_raw_os_error(raw),
            );
            assert!(matches!(e, ExportError::DiskFull { .. }), "{e:?}");
            let msg = e.to_string();
            assert!(
                msg.contains("disk full while writing 'out/map.pgm'"),
                "{msg}"
            );
        }
        let other = ExportError::io(Path::new("a"), "write", io::Error::other("boom"));
        assert!(matches!(other, ExportError::Io { .. }));
        assert_eq!(other.path(), Path::new("a"));
    }
}
