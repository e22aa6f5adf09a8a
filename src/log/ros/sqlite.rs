//! ROS 2 SQLite bags: `.db3` files (tables `topics` and `messages`), read with `rusqlite`
//! (SQLite bundled, no system library), read-only, one row at a time (SQLite reads the pages
//! it needs through its own page cache, so memory does not grow with the file).

use super::error::RosError;
use super::source::BagMessage;
use super::wire::Encoding;
use rusqlite::{Connection, OpenFlags};
use std::collections::HashMap;
use std::path::Path;

/// First bytes of an SQLite database.
pub const MAGIC: &[u8] = b"SQLite format 3\0";

/// Calls `visit` with every message of the `.db3` file at `path`, in insertion order (the
/// order recorded).
pub(crate) fn read<E: From<RosError>>(
    path: &Path,
    file: &str,
    visit: &mut dyn FnMut(BagMessage<'_>) -> Result<(), E>,
) -> Result<(), E> {
    let sql = |source| RosError::Sqlite {
        file: file.to_string(),
        source,
    };
    let db = Connection::open_with_flags(path, OpenFlags::SQLITE_OPEN_READ_ONLY).map_err(sql)?;
    // A file cut off short of its last pages may still answer queries that do not touch them.
    let pages: i64 = db
        .query_row("PRAGMA page_count", [], |r| r.get(0))
        .map_err(sql)?;
    let page_size: i64 = db
        .query_row("PRAGMA page_size", [], |r| r.get(0))
        .map_err(sql)?;
    let len = std::fs::metadata(path).map(|m| m.len()).unwrap_or(0);
    let want = u64::try_from(pages.saturating_mul(page_size)).unwrap_or(0);
    if len < want {
        return Err(RosError::Corrupt {
            file: file.to_string(),
            format: "SQLite bag",
            detail: format!("its header says {want} bytes but the file has {len}: it was cut off"),
        }
        .into());
    }
    let mut topics: HashMap<i64, (String, String, Encoding)> = HashMap::new();
    {
        let mut q = db
            .prepare("SELECT id, name, type, serialization_format FROM topics")
            .map_err(sql)?;
        let rows = q
            .query_map([], |r| {
                Ok((
                    r.get::<_, i64>(0)?,
                    r.get::<_, String>(1)?,
                    r.get(2)?,
                    r.get::<_, String>(3)?,
                ))
            })
            .map_err(sql)?;
        for row in rows {
            let (id, name, type_name, format) = row.map_err(sql)?;
            let encoding = if format == "ros1" {
                Encoding::Ros1
            } else {
                Encoding::Cdr
            };
            topics.insert(id, (name, type_name, encoding));
        }
    }
    let mut q = db
        .prepare("SELECT topic_id, timestamp, data FROM messages ORDER BY id")
        .map_err(sql)?;
    let mut rows = q.query([]).map_err(sql)?;
    while let Some(row) = rows.next().map_err(sql)? {
        let topic_id: i64 = row.get(0).map_err(sql)?;
        let time: i64 = row.get(1).map_err(sql)?;
        let data = row
            .get_ref(2)
            .map_err(sql)?
            .as_blob()
            .map_err(|e| sql(e.into()))?;
        let (topic, type_name, encoding) =
            topics.get(&topic_id).ok_or_else(|| RosError::Corrupt {
                file: file.to_string(),
                format: "SQLite bag",
                detail: format!("a message of topic id {topic_id}, which the topics table lacks"),
            })?;
        visit(BagMessage {
            topic,
            type_name,
            encoding: *encoding,
            log_time_ns: u64::try_from(time).unwrap_or(0),
            data,
        })?;
    }
    Ok(())
}
