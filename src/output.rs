//! The output directory of a run: checked before the work starts, written file by file
//! atomically at the end (temp file + rename, see [`crate::export::atomic`]).

use crate::export::{
    save_map, save_preview_marked, write_bytes_atomically, write_tum, ExportError, OccupancyImage,
    StampedPose,
};
use crate::geometry::Pose2;
use std::path::{Path, PathBuf};

/// Errors of preparing an output directory.
#[derive(Debug, thiserror::Error)]
pub enum OutputError {
    /// The directory exists and holds files, and overwriting was not allowed.
    #[error(
        "output directory '{0}' already exists and is not empty; choose another with -o, \
         or pass --force to overwrite the files gridslam writes there"
    )]
    NotEmpty(PathBuf),
    /// The path exists but is not a directory.
    #[error("output path '{0}' exists and is not a directory")]
    NotADirectory(PathBuf),
    /// The directory could not be created or written.
    #[error("cannot write to output directory '{path}': {source}")]
    Io {
        /// The directory.
        path: PathBuf,
        /// What the system said.
        source: std::io::Error,
    },
    /// Writing a file failed.
    #[error(transparent)]
    Export(#[from] ExportError),
    /// Serialising a file failed.
    #[error("cannot serialise '{path}': {message}")]
    Serialise {
        /// The file.
        path: PathBuf,
        /// What went wrong.
        message: String,
    },
}

/// A checked, writable output directory.
#[derive(Debug, Clone)]
pub struct OutputDir {
    path: PathBuf,
}

impl OutputDir {
    /// Creates `path` if needed and checks that a file can be written there. An existing
    /// non-empty directory is refused unless `force` (then the files gridslam writes are
    /// replaced one by one, atomically; other files are left alone).
    pub fn prepare(path: &Path, force: bool) -> Result<OutputDir, OutputError> {
        let io = |source| OutputError::Io {
            path: path.to_path_buf(),
            source,
        };
        if path.exists() {
            if !path.is_dir() {
                return Err(OutputError::NotADirectory(path.to_path_buf()));
            }
            let non_empty = std::fs::read_dir(path).map_err(io)?.next().is_some();
            if non_empty && !force {
                return Err(OutputError::NotEmpty(path.to_path_buf()));
            }
        } else {
            std::fs::create_dir_all(path).map_err(io)?;
        }
        // Fail now, not after an hour of mapping, if the directory is not writable.
        let probe = tempfile::NamedTempFile::new_in(path).map_err(io)?;
        drop(probe);
        Ok(OutputDir {
            path: path.to_path_buf(),
        })
    }

    /// The directory.
    pub fn path(&self) -> &Path {
        &self.path
    }

    /// Path of a file in the directory.
    pub fn file(&self, name: &str) -> PathBuf {
        self.path.join(name)
    }

    /// Writes `map.pgm` + `map.yaml` (map_server) and the preview `map.png` with the
    /// trajectory drawn on it.
    pub fn write_map(&self, map: &OccupancyImage, trajectory: &[Pose2]) -> Result<(), OutputError> {
        self.write_map_marked(map, trajectory, &[])
    }

    /// [`OutputDir::write_map`] with the poses in `marked` (e.g. the stretches the map
    /// check found disagreeing) drawn in the preview's disagreement colour.
    pub fn write_map_marked(
        &self,
        map: &OccupancyImage,
        trajectory: &[Pose2],
        marked: &[std::ops::Range<usize>],
    ) -> Result<(), OutputError> {
        save_map(map, &self.file("map.pgm"), &self.file("map.yaml"))?;
        let scale = if map.width.max(map.height) < 800 {
            2
        } else {
            1
        };
        save_preview_marked(map, trajectory, marked, &self.file("map.png"), scale)?;
        Ok(())
    }

    /// Writes `trajectory.tum`.
    pub fn write_trajectory(&self, poses: &[StampedPose]) -> Result<(), OutputError> {
        write_tum(&self.file("trajectory.tum"), poses)?;
        Ok(())
    }

    /// Writes `name` as pretty JSON.
    pub fn write_json<T: serde::Serialize>(
        &self,
        name: &str,
        value: &T,
    ) -> Result<(), OutputError> {
        let path = self.file(name);
        let mut text = serde_json::to_string_pretty(value).map_err(|e| OutputError::Serialise {
            path: path.clone(),
            message: e.to_string(),
        })?;
        text.push('\n');
        write_bytes_atomically(&path, text.as_bytes())?;
        Ok(())
    }

    /// Writes `name` as TOML.
    pub fn write_toml<T: serde::Serialize>(
        &self,
        name: &str,
        value: &T,
    ) -> Result<(), OutputError> {
        let path = self.file(name);
        let text = toml::to_string(value).map_err(|e| OutputError::Serialise {
            path: path.clone(),
            message: e.to_string(),
        })?;
        write_bytes_atomically(&path, text.as_bytes())?;
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn non_empty_directory_is_refused_without_force() {
        let dir = tempfile::tempdir().unwrap();
        std::fs::write(dir.path().join("keep.txt"), "mine").unwrap();
        let err = OutputDir::prepare(dir.path(), false).unwrap_err();
        assert!(err.to_string().contains("--force"));
        assert!(OutputDir::prepare(dir.path(), true).is_ok());
        assert_eq!(
            std::fs::read_to_string(dir.path().join("keep.txt")).unwrap(),
            "mine"
        );
        let fresh = dir.path().join("a/b");
        assert!(OutputDir::prepare(&fresh, false).is_ok());
        assert!(fresh.is_dir());
    }

    #[test]
    fn a_file_in_the_way_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let f = dir.path().join("file");
        std::fs::write(&f, "x").unwrap();
        assert!(matches!(
            OutputDir::prepare(&f, true),
            Err(OutputError::NotADirectory(_))
        ));
    }
}
