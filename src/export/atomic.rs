//! Atomic file output: write to a temporary file in the destination's directory, flush, sync,
//! then rename it onto the destination.
//!
//! An interrupted or failed write never leaves a half-written file: the destination either
//! keeps its previous contents (or stays absent) or holds the complete new contents. The
//! temporary file is removed on every error path (and by its destructor if the writer panics).

use super::error::ExportError;
use std::fs;
use std::io::{self, BufWriter, Write};
use std::path::{Path, PathBuf};

/// Writes `path` atomically: `f` writes the contents into a buffered temporary file created in
/// the same directory, which is then flushed, synced to disk and renamed onto `path`.
///
/// On any error (from `f`, from the disk, or from the rename) the temporary file is removed
/// and `path` is untouched. When `path` already exists its permissions are carried over to the
/// new file; a new file gets the usual permissions (`0o666` less the umask on Unix).
///
/// Errors name `path`: a missing or non-writable directory, a full disk
/// ([`ExportError::DiskFull`]) and any other I/O failure each get their own variant.
///
/// ```
/// use std::io::Write;
/// let dir = tempfile::tempdir().unwrap();
/// let path = dir.path().join("hello.txt");
/// gridslam::export::write_atomically(&path, |w| writeln!(w, "hello")).unwrap();
/// assert_eq!(std::fs::read_to_string(&path).unwrap(), "hello\n");
/// ```
pub fn write_atomically(
    path: &Path,
    f: impl FnOnce(&mut dyn Write) -> io::Result<()>,
) -> Result<(), ExportError> {
    write_seekable_atomically(path, |w| f(w))
}

/// As [`write_atomically`], for writers that seek back over what they wrote (the MCAP
/// writer fills in each chunk's header after its messages): `f` gets the buffered temporary
/// file itself.
pub fn write_seekable_atomically(
    path: &Path,
    f: impl FnOnce(&mut BufWriter<&mut fs::File>) -> io::Result<()>,
) -> Result<(), ExportError> {
    let file_name = path
        .file_name()
        .ok_or_else(|| ExportError::invalid(path, "path", "it does not end in a file name"))?;
    if path.is_dir() {
        return Err(ExportError::invalid(
            path,
            "path",
            "it is a directory; give a file name inside it",
        ));
    }
    let dir = directory_of(path);
    if dir.exists() && !dir.is_dir() {
        return Err(ExportError::invalid(
            path,
            "path",
            format!("'{}' is not a directory", dir.display()),
        ));
    }

    let mut prefix = std::ffi::OsString::from(".");
    prefix.push(file_name);
    prefix.push(".");
    let mut builder = tempfile::Builder::new();
    builder.prefix(&prefix).suffix(".tmp");
    #[cfg(unix)]
    let default_permissions = {
        use std::os::unix::fs::PermissionsExt;
        fs::Permissions::from_mode(0o666)
    };
    #[cfg(unix)]
    builder.permissions(default_permissions);
    let mut tmp = builder
        .tempfile_in(&dir)
        .map_err(|e| temp_create_error(path, &dir, e))?;

    // Keep the permissions of a file we replace (best effort: a failure here only means the
    // new file has the default permissions).
    if let Ok(meta) = fs::metadata(path) {
        let _ = tmp.as_file().set_permissions(meta.permissions());
    }

    {
        let mut w = BufWriter::new(tmp.as_file_mut());
        f(&mut w).map_err(|e| ExportError::io(path, "write", e))?;
        w.flush().map_err(|e| ExportError::io(path, "write", e))?;
    }
    tmp.as_file()
        .sync_all()
        .map_err(|e| ExportError::io(path, "sync to disk", e))?;
    // On failure `PersistError` hands the temporary file back; dropping it deletes it.
    tmp.persist(path)
        .map_err(|e| ExportError::io(path, "rename the temporary file onto", e.error))?;
    sync_directory(&dir);
    Ok(())
}

/// Writes `bytes` to `path` atomically (see [`write_atomically`]).
pub fn write_bytes_atomically(path: &Path, bytes: &[u8]) -> Result<(), ExportError> {
    write_atomically(path, |w| w.write_all(bytes))
}

/// The directory `path` lives in (`.` for a bare file name).
pub(crate) fn directory_of(path: &Path) -> PathBuf {
    match path.parent() {
        Some(p) if !p.as_os_str().is_empty() => p.to_path_buf(),
        _ => PathBuf::from("."),
    }
}

fn temp_create_error(path: &Path, dir: &Path, e: io::Error) -> ExportError {
    match e.kind() {
        io::ErrorKind::NotFound => ExportError::MissingDirectory {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
        },
        io::ErrorKind::PermissionDenied => ExportError::NotWritable {
            path: path.to_path_buf(),
            dir: dir.to_path_buf(),
        },
        _ => ExportError::io(path, "create a temporary file next to", e),
    }
}

/// Makes the rename durable (Unix: fsync the directory). Best effort: the data itself is
/// already synced, and some file systems refuse to sync directories.
fn sync_directory(dir: &Path) {
    #[cfg(unix)]
    if let Ok(d) = fs::File::open(dir) {
        let _ = d.sync_all();
    }
    #[cfg(not(unix))]
    let _ = dir;
}

#[cfg(test)]
mod tests {
    use super::*;

    fn entries(dir: &Path) -> Vec<String> {
        let mut v: Vec<String> = fs::read_dir(dir)
            .unwrap()
            .map(|e| e.unwrap().file_name().to_string_lossy().into_owned())
            .collect();
        v.sort();
        v
    }

    #[test]
    fn new_file_gets_the_written_contents() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        write_atomically(&path, |w| {
            w.write_all(b"first ")?;
            w.write_all(b"second")
        })
        .unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"first second");
        assert_eq!(entries(dir.path()), vec!["out.txt"]);
    }

    #[test]
    fn existing_file_is_replaced() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("out.txt");
        fs::write(&path, b"old contents that are longer").unwrap();
        write_bytes_atomically(&path, b"new").unwrap();
        assert_eq!(fs::read(&path).unwrap(), b"new");
        assert_eq!(entries(dir.path()), vec!["out.txt"]);
    }

    #[test]
    fn failing_writer_leaves_existing_file_unchanged_and_no_temp_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.pgm");
        fs::write(&path, b"old").unwrap();
        let err = write_atomically(&path, |w| {
            w.write_all(&[b'x'; 100_000])?; // more than the buffer: reaches the temp file
            Err(io::Error::other("encoder gave up"))
        })
        .unwrap_err();
        assert!(matches!(err, ExportError::Io { .. }), "{err:?}");
        let msg = err.to_string();
        assert!(
            msg.contains("map.pgm") && msg.contains("encoder gave up"),
            "{msg}"
        );
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(entries(dir.path()), vec!["map.pgm"]);
    }

    #[cfg(unix)]
    #[test]
    fn disk_full_while_writing_is_reported_as_such_and_keeps_old_file() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("map.pgm");
        fs::write(&path, b"old").unwrap();
        let err = write_atomically(&path, |w| {
            w.write_all(b"partial")?;
            Err(io::Error::from_raw_os_error(28)) // ENOSPC, as a full disk reports it
        })
        .unwrap_err();
        assert!(matches!(err, ExportError::DiskFull { .. }), "{err:?}");
        assert!(err.to_string().contains("disk full while writing"), "{err}");
        assert_eq!(fs::read(&path).unwrap(), b"old");
        assert_eq!(entries(dir.path()), vec!["map.pgm"]);
    }

    #[test]
    fn failing_writer_creates_no_file_when_none_existed() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("new.txt");
        assert!(write_atomically(&path, |_| Err(io::Error::other("no"))).is_err());
        assert!(entries(dir.path()).is_empty());
    }

    #[test]
    fn missing_directory_is_a_clear_error() {
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("no_such_dir").join("map.yaml");
        let err = write_bytes_atomically(&path, b"x").unwrap_err();
        assert!(
            matches!(err, ExportError::MissingDirectory { .. }),
            "{err:?}"
        );
        let msg = err.to_string();
        assert!(
            msg.contains("map.yaml") && msg.contains("does not exist"),
            "{msg}"
        );
        assert!(!dir.path().join("no_such_dir").exists());
    }

    #[test]
    fn directory_as_destination_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let err = write_bytes_atomically(dir.path(), b"x").unwrap_err();
        assert!(err.to_string().contains("is a directory"), "{err}");
    }

    #[test]
    fn file_as_parent_directory_is_rejected() {
        let dir = tempfile::tempdir().unwrap();
        let file = dir.path().join("plain");
        fs::write(&file, b"").unwrap();
        let err = write_bytes_atomically(&file.join("x.txt"), b"x").unwrap_err();
        assert!(err.to_string().contains("is not a directory"), "{err}");
    }

    #[cfg(unix)]
    #[test]
    fn replaced_file_keeps_its_permissions() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let path = dir.path().join("p.txt");
        fs::write(&path, b"old").unwrap();
        fs::set_permissions(&path, fs::Permissions::from_mode(0o640)).unwrap();
        write_bytes_atomically(&path, b"new").unwrap();
        let mode = fs::metadata(&path).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode, 0o640);
    }

    #[cfg(unix)]
    #[test]
    fn new_file_gets_the_permissions_of_a_plainly_created_file() {
        use std::os::unix::fs::PermissionsExt;
        let dir = tempfile::tempdir().unwrap();
        let plain = dir.path().join("plain.txt");
        fs::File::create(&plain).unwrap(); // 0o666 less the umask
        let path = dir.path().join("p.txt");
        write_bytes_atomically(&path, b"new").unwrap();
        let mode = |p: &Path| fs::metadata(p).unwrap().permissions().mode() & 0o777;
        assert_eq!(mode(&path), mode(&plain));
    }
}
