//! Which kind of bag a path is, and one stream of messages from any of them: ROS 1 `.bag`,
//! ROS 2 MCAP, ROS 2 SQLite (`.db3`), or a ROS 2 bag directory whose `metadata.yaml` names
//! its storage and files. The kind is told by the file's first bytes, never by its name.

use super::error::RosError;
use super::wire::Encoding;
use super::{bag1, mcap, sqlite};
use std::io::Read;
use std::path::{Path, PathBuf};

/// A bag's storage format.
#[derive(Debug, Clone, Copy, PartialEq, Eq, serde::Serialize)]
pub enum BagFormat {
    /// ROS 1 bag, format 2.0.
    Ros1,
    /// ROS 2 MCAP.
    Mcap,
    /// ROS 2 SQLite.
    Sqlite,
}

impl BagFormat {
    /// The format of a file whose first bytes are `magic` (16 are enough), if it is a bag.
    pub fn detect(magic: &[u8]) -> Option<BagFormat> {
        if magic.starts_with(bag1::MAGIC) {
            Some(BagFormat::Ros1)
        } else if magic.starts_with(mcap::MAGIC) {
            Some(BagFormat::Mcap)
        } else if magic.starts_with(sqlite::MAGIC) {
            Some(BagFormat::Sqlite)
        } else {
            None
        }
    }

    /// Its name in messages.
    pub fn name(self) -> &'static str {
        match self {
            BagFormat::Ros1 => "ROS 1 bag",
            BagFormat::Mcap => "ROS 2 MCAP",
            BagFormat::Sqlite => "ROS 2 SQLite",
        }
    }
}

/// One message as the bag holds it.
pub(crate) struct BagMessage<'a> {
    /// Its topic.
    pub topic: &'a str,
    /// Its type name, as the bag spells it.
    pub type_name: &'a str,
    /// Its wire format.
    pub encoding: Encoding,
    /// When it was recorded, ns.
    pub log_time_ns: u64,
    /// Its serialized bytes.
    pub data: &'a [u8],
}

/// The bag format of the file at `path` (`None` for a file that is not a bag, like a CARMEN
/// log); a directory is a ROS 2 bag directory and takes its format from `metadata.yaml`.
pub fn bag_format(path: &Path) -> Result<Option<BagFormat>, RosError> {
    let name = path.display().to_string();
    if path.is_dir() {
        return Ok(Some(bag_directory(path, &name)?.0));
    }
    let open = |source| RosError::Open {
        file: name.clone(),
        source,
    };
    let mut magic = Vec::with_capacity(16);
    std::fs::File::open(path)
        .map_err(open)?
        .take(16)
        .read_to_end(&mut magic)
        .map_err(open)?;
    Ok(BagFormat::detect(&magic))
}

/// The storage format and files of a ROS 2 bag directory, from its `metadata.yaml`.
fn bag_directory(dir: &Path, name: &str) -> Result<(BagFormat, Vec<PathBuf>), RosError> {
    let meta = dir.join("metadata.yaml");
    let bad = |detail: String| RosError::Metadata {
        file: meta.display().to_string(),
        detail,
    };
    let text = std::fs::read_to_string(&meta).map_err(|source| RosError::Open {
        file: format!(
            "{} (a ROS 2 bag directory needs metadata.yaml)",
            meta.display()
        ),
        source,
    })?;
    let docs = yaml_rust2::YamlLoader::load_from_str(&text).map_err(|e| bad(e.to_string()))?;
    let info =
        &docs.first().ok_or_else(|| bad("it is empty".into()))?["rosbag2_bagfile_information"];
    let storage = info["storage_identifier"]
        .as_str()
        .ok_or_else(|| bad("no rosbag2_bagfile_information.storage_identifier".into()))?;
    let format = match storage {
        "sqlite3" => BagFormat::Sqlite,
        "mcap" => BagFormat::Mcap,
        other => {
            return Err(bad(format!(
                "storage '{other}'; gridslam reads sqlite3 and mcap"
            )))
        }
    };
    let files: Vec<PathBuf> = info["relative_file_paths"]
        .as_vec()
        .map(|v| {
            v.iter()
                .filter_map(|f| f.as_str())
                .map(|f| dir.join(f))
                .collect()
        })
        .unwrap_or_default();
    if files.is_empty() {
        return Err(bad(format!(
            "no rosbag2_bagfile_information.relative_file_paths in the bag '{name}'"
        )));
    }
    if info["compression_format"]
        .as_str()
        .is_some_and(|c| !c.is_empty())
    {
        return Err(bad(
            "the bag is compressed file by file (compression_format); decompress it with \
             `ros2 bag decompress` first"
                .into(),
        ));
    }
    Ok((format, files))
}

/// The bag file at `path` opened, and its length; errors name it as `file`.
fn open_with_len(path: &Path, file: &str) -> Result<(std::fs::File, u64), RosError> {
    let open = |source| RosError::Open {
        file: file.to_string(),
        source,
    };
    let f = std::fs::File::open(path).map_err(open)?;
    let len = f.metadata().map_err(open)?.len();
    Ok((f, len))
}

/// Calls `visit` with every message of the bag at `path` (a file or a ROS 2 bag directory), in
/// file order; an error of `visit` ends the read and is returned.
pub(crate) fn for_each_message<E: From<RosError>>(
    path: &Path,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), E>,
) -> Result<BagFormat, E> {
    let name = path.display().to_string();
    let (format, files) = if path.is_dir() {
        bag_directory(path, &name)?
    } else {
        let format = bag_format(path)?.ok_or_else(|| RosError::NotABag { file: name.clone() })?;
        (format, vec![path.to_path_buf()])
    };
    for f in &files {
        let file = f.display().to_string();
        match format {
            BagFormat::Ros1 => {
                let (input, len) = open_with_len(f, &file)?;
                bag1::read_from(input, len, &file, visit)?
            }
            BagFormat::Mcap => {
                let (input, len) = open_with_len(f, &file)?;
                mcap::read_from(input, len, &file, visit)?
            }
            BagFormat::Sqlite => sqlite::read(f, &file, visit)?,
        }
    }
    Ok(format)
}
